//! Fuzz the samples file (`.plfs`) reader behind its frame: the input's length field is made
//! the payload's length and its last four bytes the CRC-32 of the rest before it is read, so
//! that every mutation reaches the postcard payload and the sample set's checks (offsets,
//! directions, values) of both versions. Seeds: the golden samples files of versions 1 and 2
//! (`tests/golden/*.plfs`). Run: `cargo fuzz run read_samples` from this folder.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 24 {
        return;
    }
    let mut sealed = data.to_vec();
    let end = sealed.len() - 4;
    let len = (end - 20) as u64;
    sealed[12..20].copy_from_slice(&len.to_le_bytes());
    let crc = crc32fast::hash(&sealed[..end]);
    sealed[end..].copy_from_slice(&crc.to_le_bytes());
    if let Ok(file) = plf_io::samples::samples_from_bytes(&sealed, Path::new("fuzz.plfs")) {
        let set = &file.set;
        for p in 0..set.point_count() {
            let (dirs, values) = set.point_samples(p);
            assert_eq!(dirs.len(), values.len());
        }
    }
});
