//! Procedure scripts: `Script::parse` on any text, and planning a parsed script against a
//! small scene (a closed box of skin with landmarks). A parsed script has at least one step
//! with finite, in-range speeds, depths and offsets; a plan is finite at every time.
#![no_main]

use clem_scene::{Scene, Tissue, TissueRole};
use clem_geom::{DVec3, TriMesh};
use clem_sim::Script;
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

fn scene() -> &'static Scene {
    static SCENE: OnceLock<Scene> = OnceLock::new();
    SCENE.get_or_init(|| {
        let p = (0..8)
            .map(|c| {
                DVec3::new((c & 1) as f64, ((c >> 1) & 1) as f64, ((c >> 2) & 1) as f64) * 100.0
            })
            .collect();
        let t = vec![
            [0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
            [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5],
        ];
        let mesh = TriMesh::new(p, t).expect("a valid box");
        Scene {
            name: "box".to_owned(),
            tissues: vec![Tissue::new("skin", TissueRole::Skin, mesh)],
            landmarks: vec![
                ("insertion_site".to_owned(), DVec3::new(50.0, 0.0, 50.0)),
                ("vein_target".to_owned(), DVec3::new(50.0, 30.0, 50.0)),
            ],
        }
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let script = match Script::parse(text) {
        Ok(s) => s,
        Err(e) => {
            let m = e.to_string();
            assert!(!m.contains('\n'), "not one line: {m:?}");
            return;
        }
    };
    assert!(!script.steps.is_empty());
    for s in &script.steps {
        assert!(s.speed_mm_s.is_none_or(|v| v.is_finite() && v > 0.0));
        assert!(s.depth_mm.is_none_or(|v| v.is_finite() && v > 0.0));
    }
    match script.plan(scene()) {
        Ok(plan) => {
            let d = plan.duration_s();
            assert!(d.is_finite() && d >= 0.0, "duration {d}");
            for k in 0..=16 {
                let t = plan.at(d * f64::from(k) / 16.0);
                assert!(t.position_mm.is_finite() && t.orientation.is_finite());
            }
        }
        Err(e) => assert!(!e.to_string().contains('\n')),
    }
});
