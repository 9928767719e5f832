//! Fuzz the .plf reader: any bytes give a field or an error, never a panic or a huge allocation.
//! Run: `cargo fuzz run read_plf` from this folder (cargo-fuzz; needs a nightly-capable rustc).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let registry = plf_eval::backends::registry();
    if let Ok(field) = plf_io::plf::from_bytes(data, &registry) {
        let mut out = vec![[0.0f32; 3]; field.points.len()];
        let _ = field.representation.reconstruct_all(
            &field.points,
            plf_core::glam::Vec3::new(1.0, 2.0, 3.0),
            &mut out,
        );
    }
});
