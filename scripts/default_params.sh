#!/usr/bin/env bash
# Rebuilds clem's default parameter sets (params/default.toml) and their fit pictures
# (docs/fit-needle.png, docs/fit-finger.png) from a documented reference: the discrete Long
# Element Method of an infraclavicular skin patch, pressed by an 18 G needle and by a fingertip.
# Each set carries the shape (the fitted profile) and the force (the LEM's reaction per mm of
# depth, `stiffness_n_per_mm`) of ONE material, which it records (young_mpa, length_mm,
# tension_n_per_mm). THESE ARE NOT A MEASUREMENT OF REAL SKIN: they stand in until a scan pair
# with a measured force is fitted (`clem fit ... --force-n F`).
#
# Material (N, mm; see docs/default-parameters.md for the sources and the choices):
#   E = 20 kPa effective over L0 = 10 mm of skin and subcutis; k = 0.085 N/mm, so that
#   λ = sqrt(k L0 / E) = 6.52 mm.
# Grid: 321 × 321 elements at 0.25 mm (±40 mm, six decay lengths; the needle's disk spans
# 21 elements), no incompressibility (the paper's C-LEM assumption).
# Needle: an 18 G needle (outer diameter 1.27 mm, ISO 9626), a disk of radius 0.635 mm pressed
# 3 mm. Finger: a flat 5 mm-radius indenter (a fingertip pad) pressed 3 mm.
set -euo pipefail
cd "$(dirname "$0")/.."
# CLEM_BIN=path/to/clem uses that binary instead of building the release one.
if [ -z "${CLEM_BIN:-}" ]; then
  cargo build --release -q -p clem
fi
clem=${CLEM_BIN:-target/release/clem}
work=$(mktemp -d)
young=0.02 length=10 tension=0.085
material=(--nx 321 --ny 321 --spacing 0.25 --young $young --length $length --tension $tension
  --press 160,160 --depth 3)
record=(--young $young --length $length --tension $tension)
force_of() { sed -E 's/.*"force_n":([^,}]*).*/\1/'; }
needle_force=$("$clem" lem "${material[@]}" --press-radius 0.635 --profile-out "$work/needle.csv" --json | force_of)
finger_force=$("$clem" lem "${material[@]}" --press-radius 5 --profile-out "$work/finger.csv" --json | force_of)
rm -f params/default.toml
"$clem" fit --profile "$work/needle.csv" --model all --radius 15 --indenter needle --set needle \
  --force-n "$needle_force" "${record[@]}" \
  --source "discrete LEM reference: 18 G needle (0.635 mm radius disk) pressed 3 mm" \
  --save params/default.toml --plot docs/fit-needle.png
"$clem" fit --profile "$work/finger.csv" --model all --radius 20 --indenter finger --set finger \
  --force-n "$finger_force" "${record[@]}" \
  --source "discrete LEM reference: fingertip, flat 5 mm-radius indenter pressed 3 mm" \
  --save params/default.toml --plot docs/fit-finger.png
rm -rf "$work"
