#!/usr/bin/env bash
# Rebuilds clem's default parameter sets (params/default.toml) and their fit pictures
# (docs/fit-needle.png, docs/fit-finger.png) from a documented reference: the discrete Long
# Element Method of an infraclavicular skin patch, pressed by a needle tip and by a fingertip.
# THESE ARE NOT A MEASUREMENT OF REAL SKIN: they stand in until a scan pair is fitted.
#
# Material (N, mm; see docs/default-parameters.md for the sources and the choices):
#   dermis 1.5 mm of E = 35 kPa and hypodermis 8.5 mm of E = 2 kPa (Pailler-Mattei et al. 2008)
#   in series: L0 = 10 mm, E_eff = 10 / (1.5/0.035 + 8.5/0.002) = 0.00233 MPa;
#   surface tension k = 0.01 N/mm (chosen; λ = sqrt(k L0 / E) = 6.5 mm).
# Grid: 161 × 161 elements at 0.5 mm (±40 mm, six decay lengths), no incompressibility (the
# paper's C-LEM assumption). Needle: one element pressed 3 mm. Finger: a flat 5 mm-radius
# indenter pressed 3 mm.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p clem
clem=target/release/clem
work=$(mktemp -d)
material=(--nx 161 --ny 161 --spacing 0.5 --young 0.00233 --length 10 --tension 0.01 --press 80,80 --depth 3)
"$clem" lem "${material[@]}" --profile-out "$work/needle.csv" --json
"$clem" lem "${material[@]}" --press-radius 5 --profile-out "$work/finger.csv" --json
rm -f params/default.toml
"$clem" fit --profile "$work/needle.csv" --model all --radius 15 --indenter needle --set needle \
  --source "discrete LEM reference: needle, one 0.5 mm element pressed 3 mm" \
  --save params/default.toml --plot docs/fit-needle.png
"$clem" fit --profile "$work/finger.csv" --model all --radius 20 --indenter finger --set finger \
  --source "discrete LEM reference: fingertip, flat 5 mm-radius indenter pressed 3 mm" \
  --save params/default.toml --plot docs/fit-finger.png
rm -rf "$work"
