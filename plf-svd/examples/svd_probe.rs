//! The SVD batch kernel alone, for counting its instructions (deterministic where timings on a
//! shared machine are not) and for a quick timing.
//!
//! `svd_probe f32|q8 ROUNDS`: fits a 4,096-point `svd:40x40:20%` RGB field (a sphere, 16
//! samples per point, as the `svd_fit` bench), then reconstructs all of it toward one eye
//! `10 * ROUNDS` times on the lanes `dispatch` picks (`PLF_SIMD=portable` for the portable
//! ones) and prints the fastest round's ns per point. Instructions per point: the difference of
//! the counts of `ROUNDS` 2 and 0 over `20 * 4096`, as in plf-sh's `kernel_probe`:
//!
//! ```text
//! cargo build --release -p plf-svd --example svd_probe
//! RAYON_NUM_THREADS=1 valgrind --tool=cachegrind --cache-sim=no \
//!     target/release/examples/svd_probe q8 0
//! RAYON_NUM_THREADS=1 valgrind --tool=cachegrind --cache-sim=no \
//!     target/release/examples/svd_probe q8 2
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../benches/common/mod.rs"]
mod common;

use std::hint::black_box;

use plf_color::ColorSpace;
use plf_core::glam::Vec3;
use plf_core::{Reconstructor, encode};
use plf_svd::{SvdFitter, SvdParams, SvdQuantize};

const BATCH: usize = 4096;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: svd_probe f32|q8 ROUNDS";
    let quantize = match args.get(1).map(String::as_str) {
        Some("f32") => SvdQuantize::F32,
        Some("q8") => SvdQuantize::Q8,
        _ => panic!("{usage}"),
    };
    let rounds: usize = args.get(2).and_then(|a| a.parse().ok()).expect(usage);
    let set = common::sphere_samples(BATCH);
    let mut params = SvdParams::paper(40, 40, 20.0, ColorSpace::Rgb);
    params.quantize = quantize;
    let fitter = SvdFitter::new(params.check().unwrap()).unwrap();
    let (field, _) = encode(&set, &fitter, &|_| {}).unwrap();
    let mut out = vec![[0.0f32; 3]; BATCH];
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let t = std::time::Instant::now();
        for _ in 0..10 {
            let eye = black_box(Vec3::new(3.0, 2.0, 1.0));
            field
                .reconstruct_range(set.points(), eye, 0, &mut out)
                .unwrap();
            black_box(&out);
        }
        best = best.min(t.elapsed().as_nanos() as f64 / (10 * BATCH) as f64);
    }
    if rounds > 0 {
        println!("{best:.2} ns/pt");
    }
}
