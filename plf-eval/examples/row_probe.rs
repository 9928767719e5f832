//! One row of `plf-eval bench` in cache: the bench's own field (the sphere scene fitted with
//! the row's configuration), tiled to a few thousand points, reconstructed toward the bench's
//! eye. For counting a row's instructions a point (deterministic where timings on a shared
//! machine are not) and for a quick timing, for any backend: `plf-sh`'s `kernel_probe` and
//! `plf-svd`'s `svd_probe` do the same on fields of their own, with options of their own.
//!
//! `row_probe SPEC ROUNDS [POINTS]`: `SPEC` as `plf-eval bench --spec` takes it (`"sg:2
//! quantize=q8"`), `POINTS` 4,096 unless given. It reconstructs the field `10 * ROUNDS` times
//! and prints the fastest round's ns a point; with `PLF_PROBE_CHUNK=N`, it writes the colours
//! of each N points in turn into one buffer of N (in cache for a few thousand), so that at a
//! million points (`POINTS` 1000000) the time is that of the field's reads without the colours'
//! writes to memory. The instructions a point are the difference of
//! two counts over `10 * ROUNDS * POINTS` points (the simulation and fit run single-threaded,
//! so the counts repeat exactly):
//!
//! ```text
//! cargo build --release -p plf-eval --example row_probe
//! RAYON_NUM_THREADS=1 valgrind --tool=cachegrind --cache-sim=no \
//!     target/release/examples/row_probe "sg:2 quantize=q8" 0    # simulation and fit alone
//! RAYON_NUM_THREADS=1 valgrind --tool=cachegrind --cache-sim=no \
//!     target/release/examples/row_probe "sg:2 quantize=q8" 2    # and 20 batches
//! ```
//!
//! (The second count less the first, over 81,920 points; `tools/instr-classes.py` splits it
//! by how often each instruction runs, from `--tool=callgrind --dump-instr=yes` outputs.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use plf_eval::bench::{EYE, parse_bench_spec, tile};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: row_probe SPEC ROUNDS [POINTS]";
    let spec = args.get(1).expect(usage);
    let rounds: usize = args.get(2).and_then(|a| a.parse().ok()).expect(usage);
    let points: usize = args.get(3).map_or(4096, |a| a.parse().expect(usage));
    let scene = plf_eval::scene::sphere_scene(None).unwrap();
    let sim = plf_eval::simulate::simulate(&scene, true).unwrap();
    let (repr, _) = parse_bench_spec(spec)
        .unwrap()
        .encode(&sim.samples, &|_| {})
        .unwrap();
    let (cloud, field) = tile(sim.samples.points(), repr.as_ref(), points).unwrap();
    // With `PLF_PROBE_CHUNK=N`, the colours of each N points in turn into one buffer of N
    // (in cache for a few thousand), so that a large field's time is its reads' alone.
    let chunk = std::env::var("PLF_PROBE_CHUNK")
        .ok()
        .map_or(points, |c| {
            c.parse::<usize>().expect("PLF_PROBE_CHUNK: a count")
        })
        .clamp(1, points.max(1));
    let mut out = vec![[0.0f32; 3]; chunk];
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let t = std::time::Instant::now();
        for _ in 0..10 {
            for start in (0..points).step_by(chunk) {
                let len = chunk.min(points - start);
                field
                    .reconstruct_range(&cloud, black_box(EYE), start, &mut out[..len])
                    .unwrap();
                black_box(&out);
            }
        }
        best = best.min(t.elapsed().as_nanos() as f64 / (10 * points) as f64);
    }
    if rounds > 0 {
        println!("{}: {best:.2} ns/pt", field.describe());
    }
}
