//! The built-in scene's cache: built once, then read back exactly; a stale cache (another
//! phantom's landmarks) rebuilt; the phantom's folder round trip through clem-io.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::scene_cache::{builtin_scene, builtin_scene_dir, builtin_scene_is_cached};
use clem_io::{read_scene, write_scene};
use clem_scene::landmark;

#[test]
fn builtin_scene_is_cached_and_read_back() {
    let dir = tempfile::tempdir().unwrap();
    assert!(!builtin_scene_is_cached(Some(dir.path())));
    let (built, cached) = builtin_scene(Some(dir.path())).unwrap();
    assert!(!cached);
    assert!(builtin_scene_is_cached(Some(dir.path())));
    let (again, cached) = builtin_scene(Some(dir.path())).unwrap();
    assert!(cached, "second start reads the cache");
    assert_eq!(built.tissues.len(), again.tissues.len());
    for (a, b) in built.tissues.iter().zip(&again.tissues) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.role, b.role);
        assert_eq!(a.mesh.positions(), b.mesh.positions());
        assert_eq!(a.mesh.triangles(), b.mesh.triangles());
        assert!(a.mesh.triangle_count() <= 150_000);
    }
    assert_eq!(built.landmarks.len(), again.landmarks.len());

    // A cache with another phantom's landmarks is rebuilt, not used.
    let cache = builtin_scene_dir(dir.path());
    let mut stale = again.clone();
    let moved = stale.landmark(landmark::VEIN_TARGET).unwrap() + glam::DVec3::X;
    stale.set_landmark(landmark::VEIN_TARGET, moved);
    std::fs::remove_dir_all(&cache).unwrap();
    write_scene(&stale, &cache).unwrap();
    let (rebuilt, cached) = builtin_scene(Some(dir.path())).unwrap();
    assert!(!cached, "a stale cache is rebuilt");
    assert_eq!(
        rebuilt.landmark(landmark::VEIN_TARGET),
        built.landmark(landmark::VEIN_TARGET)
    );
    let read = read_scene(&cache).unwrap();
    assert_eq!(
        read.landmark(landmark::VEIN_TARGET),
        built.landmark(landmark::VEIN_TARGET)
    );
}
