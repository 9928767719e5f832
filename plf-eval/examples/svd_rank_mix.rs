//! The mix of ranks of the SVD fields `plf-eval bench` tiles (the sphere scene fitted with each
//! bench configuration of the SVD backend), which `plf-svd`'s `svd_probe sparse` copies: how
//! many points have a rank above zero in some channel, how many blocks of eight have none (the
//! nearest batch skips their view directions), and how many points have each
//! K = k_R + k_G + k_B.
//!
//! `cargo run --release -p plf-eval --example svd_rank_mix`
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;

use plf_core::lanes::LANES;
use plf_eval::bench::parse_bench_spec;

fn main() {
    let scene = plf_eval::scene::sphere_scene(None).unwrap();
    let sim = plf_eval::simulate::simulate(&scene, true).unwrap();
    let specs = plf_svd::BACKEND.bench_specs;
    for spec in specs {
        let (repr, _) = parse_bench_spec(spec)
            .unwrap()
            .encode(&sim.samples, &|_| {})
            .unwrap();
        let any: &dyn std::any::Any = repr.as_ref();
        let field = any
            .downcast_ref::<plf_svd::SvdField>()
            .expect("an SVD field");
        let totals: Vec<usize> = field
            .ranks()
            .iter()
            .map(|r| r.iter().map(|&k| usize::from(k)).sum())
            .collect();
        let n = totals.len();
        let ranked = totals.iter().filter(|&&k| k > 0).count();
        let blocks = totals.chunks(LANES);
        let empty = blocks.clone().filter(|b| b.iter().all(|&k| k == 0)).count();
        let mut by_k = BTreeMap::new();
        for &k in &totals {
            *by_k.entry(k).or_insert(0usize) += 1;
        }
        println!(
            "{spec}: {n} points, {ranked} ranked ({:.1} %), {empty} of {} blocks of {LANES} without one ({:.1} %); points by K: {by_k:?}",
            100.0 * ranked as f64 / n as f64,
            blocks.len(),
            100.0 * empty as f64 / blocks.len() as f64
        );
    }
}
