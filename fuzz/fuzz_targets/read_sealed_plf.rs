//! Fuzz the .plf reader behind its checksum: the input's last four bytes are made the CRC-32
//! of the rest before it is read, so that every mutation reaches the header, the decompression,
//! the point forms and orders and the payloads of every format version (which `read_plf`'s
//! mutations rarely do: almost all of them fail the checksum). Seeds: the golden files of every
//! version (`tests/golden/*.plf`). Run: `cargo fuzz run read_sealed_plf` from this folder.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 4 {
        return;
    }
    let mut sealed = data.to_vec();
    let end = sealed.len() - 4;
    let crc = crc32fast::hash(&sealed[..end]);
    sealed[end..].copy_from_slice(&crc.to_le_bytes());
    let registry = plf_eval::backends::registry();
    if let Ok(field) = plf_io::plf::from_bytes(&sealed, &registry) {
        let mut out = vec![[0.0f32; 3]; field.points.len()];
        let _ = field.representation.reconstruct_all(
            &field.points,
            plf_core::glam::Vec3::new(1.0, 2.0, 3.0),
            &mut out,
        );
    }
});
