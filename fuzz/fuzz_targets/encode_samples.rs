//! Fuzz the encoders on small sample sets of awkward geometry: the first byte picks a row of
//! every backend's default matrix rows (their specifications and options, so every fit,
//! lookup, colour plan, stored form and budget rule the matrix runs), the rest makes up to
//! four points through `plf_tests::awkward_samples`: each point a normal and a count of
//! samples, each sample a direction of three signed bytes (so that coincident, collinear and
//! grazing directions are common: the hard cases of DESIGN.md section 6) and a colour.
//! Anything must be an error naming what is wrong, or a field whose reconstruction from every
//! eye is finite and the same bits in the batch (the lane kernels) as point by point (the
//! scalar path), and which writes a `.plf` file that reads back to the same bits: never a
//! panic, never a silent NaN. Seeds (`seeds/encode_samples/`): one
//! point seen from a ring; two seen along one line and from one direction ten times.
//! Run: `cargo fuzz run encode_samples corpus/encode_samples` from this folder.
#![no_main]

use libfuzzer_sys::fuzz_target;
use plf_core::MatrixRow;

fn rows() -> &'static [MatrixRow] {
    static ROWS: std::sync::OnceLock<Vec<MatrixRow>> = std::sync::OnceLock::new();
    ROWS.get_or_init(|| {
        plf_eval::backends::BACKENDS
            .iter()
            .flat_map(|b| (b.matrix_rows)())
            .collect()
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let row = &rows()[usize::from(pick) % rows().len()];
    let Ok(encoder) = plf_eval::backends::parse_spec(&row.spec, &row.options) else {
        panic!("matrix row {} does not parse", row.spec)
    };
    let Some(set) = plf_tests::awkward_samples(rest) else {
        return;
    };
    let Ok((field, _)) = encoder.encode(&set, &|_| {}) else {
        return;
    };
    if let Err(e) = plf_tests::check_batch_against_single_points(
        &*field,
        set.points(),
        &plf_tests::AWKWARD_EYES,
    ) {
        panic!("{} {:?}: {e}", row.spec, row.options);
    }
    let registry = plf_eval::backends::registry();
    let eyes = &plf_tests::AWKWARD_EYES;
    if let Err(e) = plf_tests::check_file_round_trip(field, set.points(), &registry, eyes) {
        panic!("{} {:?}: {e}", row.spec, row.options);
    }
});
