//! Fixtures shared by clem-app's tests, each built once per test binary.

use crate::scene_cache::{builtin_scene, default_cache_root};
use clem_scene::Scene;
use std::sync::OnceLock;

/// The built-in phantom's scene as the trainer opens it (from the user's scene cache, built
/// there on first use), shared by every test in the binary; the meshes are shared, so a copy
/// costs reference counts.
pub fn phantom() -> &'static Scene {
    static SCENE: OnceLock<Scene> = OnceLock::new();
    SCENE.get_or_init(|| {
        builtin_scene(default_cache_root().as_deref())
            .expect("the built-in phantom builds")
            .0
    })
}
