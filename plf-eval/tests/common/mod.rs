//! Helpers shared by the plf-eval integration tests.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::Path;

use plf_eval::scene::{GeometrySpec, Scene, SceneFile};

/// The reference scenes' folder.
pub fn scenes_dir() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes"))
}

/// A reference scene with `points` points and `cameras` cameras, after `edit` changes anything
/// else in its file.
pub fn reduced(
    name: &str,
    points: usize,
    cameras: usize,
    edit: impl FnOnce(&mut SceneFile),
) -> Scene {
    let path = scenes_dir().join(format!("{name}.toml"));
    let mut f = SceneFile::load(&path).unwrap();
    match &mut f.geometry {
        GeometrySpec::Sphere { points: p, .. }
        | GeometrySpec::Mesh { points: p, .. }
        | GeometrySpec::Cup { points: p, .. } => *p = points,
    }
    f.cameras.count = cameras;
    edit(&mut f);
    Scene::build(f, scenes_dir(), &path).unwrap()
}
