//! The SH batch kernel alone, for counting its instructions (deterministic where timings on a
//! shared machine are not) and for a quick timing.
//!
//! `kernel_probe ORDER FORM ROUNDS`: fits the 4,096-point field of the `sh_reconstruct_rgb`
//! criterion bench at `ORDER` (RGB, `FORM` one of `f32`, `f16`, `q8`, `q4`, or `cbN`: the bands
//! above the mean as the index of one of N codebook entries), then reconstructs
//! all of it toward one eye `10 * ROUNDS` times and prints the fastest round's ns per point.
//! The instructions per point of the kernel are the difference of two counts over
//! `10 * ROUNDS * 4096` (the fit runs single-threaded, so the counts repeat exactly):
//!
//! ```text
//! cargo build --release -p plf-sh --example kernel_probe
//! RAYON_NUM_THREADS=1 valgrind --tool=cachegrind --cache-sim=no \
//!     target/release/examples/kernel_probe 2 q8 0    # the fit alone
//! RAYON_NUM_THREADS=1 valgrind --tool=cachegrind --cache-sim=no \
//!     target/release/examples/kernel_probe 2 q8 2    # the fit and 20 batches
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../benches/common/mod.rs"]
mod common;

use std::hint::black_box;

use plf_color::ColorSpace;
use plf_core::glam::Vec3;
use plf_core::{Reconstructor, encode};
use plf_sh::{ShFitter, ShParams, ShQuantize};

const BATCH: usize = 4096;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: kernel_probe ORDER f32|f16|q8|q4|cbN ROUNDS";
    let order: u32 = args.get(1).and_then(|a| a.parse().ok()).expect(usage);
    let (quantize, codebook) = match args.get(2).map(String::as_str) {
        Some("f32") => (ShQuantize::F32, None),
        Some("f16") => (ShQuantize::F16, None),
        Some("q8") => (ShQuantize::Q8, None),
        Some("q4") => (ShQuantize::Q4, None),
        Some(cb) if cb.starts_with("cb") => (ShQuantize::F32, Some(cb[2..].parse().expect(usage))),
        _ => panic!("{usage}"),
    };
    let rounds: usize = args.get(3).and_then(|a| a.parse().ok()).expect(usage);
    let set = common::sphere_samples(BATCH);
    let mut p = ShParams::paper(order, 320, ColorSpace::Rgb);
    p.quantize = quantize;
    p.codebook = codebook;
    let fitter = ShFitter::new(p.check().unwrap()).unwrap();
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
