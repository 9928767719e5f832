//! Fuzz the merge's assembly of per-point fits (`Encoder::assemble`, what `plf-eval merge` runs
//! on the fits inside part files, behind their checksum): the first byte picks a backend of
//! `plf_eval::backends::BACKENDS` (0 `svd`, 1 `sh`, 2 `sg`), the rest is one shard's fits for
//! `svd:20x20:20%`, `sh:2:2560` or `sg:2`. Anything must be an error or a field whose points
//! reconstruct, never a panic. Run: `cargo fuzz run assemble_fits` from this folder.
#![no_main]

use libfuzzer_sys::fuzz_target;

const SPECS: [&str; 3] = ["svd:20x20:20%", "sh:2:2560", "sg:2"];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, fits)) = data.split_first() else {
        return;
    };
    let spec = SPECS[usize::from(pick) % SPECS.len()];
    let Ok(encoder) = plf_eval::backends::parse_spec(spec, &Default::default()) else {
        return;
    };
    if let Ok(repr) = encoder.assemble(&[fits]) {
        for p in 0..repr.point_count().min(64) {
            let _ = repr.reconstruct_local(p, plf_core::glam::Vec3::new(0.3, 0.4, 0.866));
        }
    }
});
