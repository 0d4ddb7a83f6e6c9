//! The examples that end each command's `--help` (as cargo's and ripgrep's do). Every one is
//! a real command: run from the repository root, each works as written, the later ones of a
//! command using the files the earlier ones (and the commands listed before it) wrote. The
//! test `help_examples` runs them.

/// `clem profile --help`.
pub const PROFILE: &str = "\
Examples:
  # The shipped needle profile w(r), as CSV
  clem profile --params params/default.toml --set needle
  # The paper's C-LEM exponential with your own parameters, 1 mm steps
  clem profile --model clem --alpha -0.0005 --c1 0.25 --c2 0 --radius 15 --step 1
  # The continuum profile of a fingertip, as JSON
  clem profile --model continuum --lambda 6.5 --contact-radius 4.9 --radius 20 --json";

/// `clem lem --help`.
pub const LEM: &str = "\
Examples:
  # A 3 mm press on 200 x 200 elements of 0.5 mm, E = 50 kPa, L0 = 10 mm, k = 0.045 N/mm
  clem lem --nx 200 --ny 200 --spacing 0.5 --young 0.05 --length 10 --tension 0.045 --press 100,100 --depth 3 --incompressible --json
  # The radial profile of a smaller press, for `clem fit --profile lem.csv`
  clem lem --nx 61 --ny 61 --spacing 0.5 --young 0.05 --length 10 --tension 0.045 --press 30,30 --depth 3 --profile-out lem.csv";

/// `clem deform --help`.
pub const DEFORM: &str = "\
Examples:
  # A fingertip 5 mm into the phantom's skin at its insertion site (skin.obj: see clem mesh --help)
  clem deform --mesh skin.obj --contact -64.7,4.9,-18.6 --tool -64.7,9.9,-18.6 --params params/default.toml --set finger --out dented.obj
  # The same with the paper's C-LEM exponential, as JSON
  clem deform --mesh skin.obj --contact -64.7,4.9,-18.6 --tool -64.7,9.9,-18.6 --model clem --alpha -0.0005 --c1 0.25 --c2 0 --out dented-clem.obj --json";

/// `clem fit --help`.
pub const FIT: &str = "\
Examples:
  # Both models fitted to a profile table (lem.csv: see clem lem --help), ranked by RMSE
  clem fit --profile lem.csv
  # The continuum model saved as a parameter set, with a plot of the fit
  clem fit --profile lem.csv --model continuum --save my-params.toml --set finger --indenter finger --plot fit.png
  # From two scans: the phantom's skin at rest and dented (see clem deform --help)
  clem fit --rest skin.obj --pressed dented.obj --contact -64.7,4.9,-18.6 --radial --radius 20";

/// `clem mesh --help`.
pub const MESH: &str = "\
Examples:
  # The skin of the synthetic phantom (phantom.nii.gz: see clem phantom --help)
  clem mesh --ct phantom.nii.gz --iso -300 --skin --out skin.obj
  # The bones of a DICOM series (a folder), smoothed
  clem mesh --ct ../shared/data/ct/popi-thorax-00 --iso 200 --smooth 10 --out bone.ply
  # A scene folder for the trainer from a contrast CT, with its insertion site on the skin
  clem mesh --ct ../shared/data/ct/chest-contrast-crop/ct.nii.gz --scene crop --landmark insertion_site=40,-150,785.6";

/// `clem bench --help`.
pub const BENCH: &str = "\
Examples:
  # Every figure on smaller inputs
  clem bench --quick
  # The full figures as one JSON object
  clem bench --json";

/// `clem phantom --help`.
pub const PHANTOM: &str = "\
Examples:
  # The synthetic chest CT (HU) and its label map
  clem phantom --out phantom.nii.gz --labels labels.nii.gz
  # Its scene folder (the trainer's built-in scene) at 2 mm voxels, as JSON
  clem phantom --scene phantom-scene --voxel 2 --json";

/// `clem sim --help`.
pub const SIM: &str = "\
Examples:
  # A scripted insertion without a window, its log and result kept in run/
  clem sim --headless --script examples/infraclavicular.toml --out run
  # The recorded session recomputed from its log
  clem sim --replay run
  # The same session on a simulated clock, as fast as the CPU allows, as JSON
  clem sim --headless --fast --script examples/artery.toml --json";

/// `clem render --help`.
pub const RENDER: &str = "\
Examples:
  # The built-in phantom from the front, the skin at 0.3 opacity to show the vessels
  clem render --out front.png --skin-opacity 0.3
  # A fingertip pressing the skin 8 mm at the insertion site, from an oblique view
  clem render --out press.png --contact -65,-10,-19 --depth 8 --view oblique
  # Red-cyan anaglyph stereo, 640 x 360
  clem render --out anaglyph.png --stereo anaglyph --size 640x360";
