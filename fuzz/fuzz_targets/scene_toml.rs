//! `scene.toml`: `SceneFile::parse` on any text. A file that parses has unique, non-empty
//! tissue names, mesh paths inside the folder, colours and opacities within 0..1 and finite
//! landmarks, and reads back the same after `to_toml`.
#![no_main]

use clem_scene::SceneFile;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let file = match SceneFile::parse(text) {
        Ok(f) => f,
        Err(e) => {
            let m = e.to_string();
            assert!(!m.contains('\n') && !m.is_empty(), "not one line: {m:?}");
            return;
        }
    };
    let mut names = std::collections::BTreeSet::new();
    for t in &file.tissues {
        assert!(!t.name.trim().is_empty());
        assert!(names.insert(t.name.clone()), "duplicate {:?}", t.name);
        // Inside the folder: only normal components (a name like "lung..ply" is fine).
        assert!(!t.mesh.is_empty());
        assert!(
            std::path::Path::new(&t.mesh).components().all(|c| matches!(
                c,
                std::path::Component::Normal(_) | std::path::Component::CurDir
            )),
            "mesh path {:?} leaves the folder",
            t.mesh
        );
        assert!(t.colour.is_none_or(|c| c.iter().all(|v| (0.0..=1.0).contains(v))));
        assert!(t.opacity.is_none_or(|o| (0.0..=1.0).contains(&o)));
    }
    assert!(file.landmarks.values().all(|p| p.iter().all(|v| v.is_finite())));
    let again = SceneFile::parse(&file.to_toml()).expect("a parsed scene file reads back");
    assert_eq!(again, file, "scene.toml changed in a write/read round trip");
});
