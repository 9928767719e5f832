//! Fuzz the PLY reader (`plf_io::ply::ply_from_bytes`): the header's element counts are checked
//! against the body and then `ply-rs-bw` parses ascii or binary bodies, after which the vertex
//! and face checks run. Seeds (`seeds/read_ply/`): small ascii and binary little-endian files
//! of points with normals and of a mesh. Run: `cargo fuzz run read_ply corpus/read_ply` from
//! this folder.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(ply) = plf_io::ply::ply_from_bytes(data, Path::new("fuzz.ply")) {
        for f in &ply.faces {
            assert!(f.iter().all(|&k| (k as usize) < ply.positions.len()));
        }
    }
});
