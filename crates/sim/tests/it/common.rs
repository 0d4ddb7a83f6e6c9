//! Fixtures shared by clem-sim's tests, each built once per test binary.

use clem_scene::Scene;
use std::sync::OnceLock;

/// The built-in phantom's scene (clem-anatomy `builtin_scene`), built on first use and shared by
/// every test in the binary; a test that needs its own copies it (the meshes are shared, so a
/// copy costs reference counts).
pub fn phantom() -> &'static Scene {
    static SCENE: OnceLock<Scene> = OnceLock::new();
    SCENE.get_or_init(|| clem_anatomy::builtin_scene().expect("the built-in phantom builds"))
}
