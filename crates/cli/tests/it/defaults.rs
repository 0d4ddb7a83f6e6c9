//! The shipped default parameter sets are what their documented reference gives: the shape
//! and the force of one material (docs/default-parameters.md), re-measured here with
//! `clem lem` on the material each set records.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_io::{ParamModel, read_params};
use clem_model::ContinuumProfile;
use common::{clem, json};
use std::path::PathBuf;

/// The documented reference: a 321 × 321 grid at 0.25 mm, the indenter's disk at its centre
/// pressed 3 mm; the 18 G needle's radius (outer diameter 1.27 mm, ISO 9626) and a 5 mm
/// fingertip pad.
const INDENTERS: [(&str, f64); 2] = [("needle", 0.635), ("finger", 5.0)];

#[test]
fn default_sets_are_one_material_for_shape_and_force() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../params/default.toml");
    let file = read_params(&path).unwrap();
    for (name, indenter_radius_mm) in INDENTERS {
        let (_, set) = file.set(Some(name)).unwrap();
        assert_eq!(set.indenter, name);
        let material = set.material.expect("the set records its material");
        let stiffness = set
            .stiffness_n_per_mm
            .expect("the set carries its stiffness");
        // The force: the discrete LEM's reaction per mm of depth for the recorded material.
        let run = clem(&[
            "lem",
            "--nx",
            "321",
            "--ny",
            "321",
            "--spacing",
            "0.25",
            "--young",
            &material.young_mpa.to_string(),
            "--length",
            &material.length_mm.to_string(),
            "--tension",
            &material.tension_n_per_mm.to_string(),
            "--press",
            "160,160",
            "--press-radius",
            &indenter_radius_mm.to_string(),
            "--depth",
            "3",
            "--json",
        ]);
        let lem = json(&run);
        let reaction = lem["force_n"].as_f64().unwrap() / 3.0;
        assert!(
            (stiffness - reaction).abs() < 0.02 * reaction,
            "{name}: shipped {stiffness} N/mm, LEM {reaction} N/mm"
        );
        // The shape: the fit recovers the material's decay length and the indenter's radius
        // (the discrete disk acts as a slightly smaller continuum disk: within 0.1 mm).
        let ParamModel::Continuum {
            lambda_mm,
            contact_radius_mm,
        } = set.model
        else {
            panic!("{name}: expected the continuum model");
        };
        let lambda = (material.tension_n_per_mm * material.length_mm / material.young_mpa).sqrt();
        assert!(
            (lambda_mm - lambda).abs() < 0.005 * lambda,
            "{name}: λ {lambda_mm}, material {lambda}"
        );
        assert!(
            (contact_radius_mm - indenter_radius_mm).abs() < 0.1,
            "{name}: a {contact_radius_mm}"
        );
        assert!(set.rmse.unwrap() < 0.005, "{name}: rmse {:?}", set.rmse);
        // Shape and force agree: the continuum solution of the fitted shape on this material's
        // foundation E/L0 gives the LEM's stiffness within 3 %.
        let profile = ContinuumProfile::new(lambda_mm, contact_radius_mm, set.radius_mm).unwrap();
        let continuum = profile.stiffness_n_per_mm(material.young_mpa / material.length_mm);
        assert!(
            (continuum - reaction).abs() < 0.03 * reaction,
            "{name}: continuum {continuum} N/mm, LEM {reaction} N/mm"
        );
    }
}
