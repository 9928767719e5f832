//! Fuzz scene files: the text is parsed and validated (`SceneFile::parse`), and a scene small
//! enough to simulate in a moment (at most 64 points, 16 cameras, 8 held-out directions and
//! cameras, 16 cup segments) is built and simulated, so that a value the validation lets
//! through must give samples or an error naming it, never a panic. Mesh paths resolve against
//! `seeds/read_ply/`, so a scene can name `tetra_ascii.ply`. Seeds (`seeds/simulate_scene/`):
//! the three scenes of `scenes/` with their counts cut down. Run:
//! `cargo fuzz run simulate_scene corpus/simulate_scene` from this folder.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use plf_eval::scene::{GeometrySpec, Scene, SceneFile};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.toml");
    let Ok(file) = SceneFile::parse(text, path) else {
        return;
    };
    let segments = match file.geometry {
        GeometrySpec::Cup { segments, .. } => segments,
        _ => 0,
    };
    if file.point_count() > 64
        || file.cameras.count > 16
        || file.heldout.directions > 8
        || file.heldout.cameras > 8
        || segments > 16
    {
        return;
    }
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("seeds/read_ply");
    let Ok(scene) = Scene::build(file, &base, path) else {
        return;
    };
    let _ = plf_eval::simulate::simulate(&scene, true);
});
