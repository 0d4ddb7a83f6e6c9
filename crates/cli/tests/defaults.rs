//! The shipped default parameter sets are what their documented reference gives.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_io::{ParamModel, read_params};
use std::path::PathBuf;

#[test]
fn default_sets_match_their_reference() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../params/default.toml");
    let file = read_params(&path).unwrap();
    // docs/default-parameters.md: E = 0.00233 MPa, L0 = 10 mm, k = 0.01 N/mm.
    let lambda = (0.01f64 * 10.0 / 0.00233).sqrt();
    for (name, contact_radius) in [("needle", 0.1), ("finger", 5.0)] {
        let (_, set) = file.set(Some(name)).unwrap();
        assert_eq!(set.indenter, name);
        let ParamModel::Continuum {
            lambda_mm,
            contact_radius_mm,
        } = set.model
        else {
            panic!("{name}: expected the continuum model");
        };
        // The fit recovers the material's decay length, and one pressed element of 0.5 mm
        // acts as a disk of 0.2 h; the 5 mm punch as a slightly smaller disk (its edge
        // elements are the grid's).
        assert!(
            (lambda_mm - lambda).abs() < 0.005 * lambda,
            "{name}: λ {lambda_mm}"
        );
        assert!(
            (contact_radius_mm - contact_radius).abs() < 0.05 * contact_radius,
            "{name}: a {contact_radius_mm}"
        );
        assert!(set.rmse.unwrap() < 0.005, "{name}: rmse {:?}", set.rmse);
    }
}
