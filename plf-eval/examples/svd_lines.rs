//! How many bytes the SVD batch of `plf-eval bench` must move, counted in the cache lines a
//! memory moves rather than in the bytes the batch uses.
//!
//! `plf-eval bench` counts, per point, the bytes a nearest-lookup batch reads (its
//! `bytes_read_per_point`): the streams (position and normal, mean, ranks, the block's mask and
//! first triplet, the weights of a coded form) and, per ranked point, its row of U and column
//! of Sigma V^T, K values each. Those two runs lie about (m + n) K values apart from the next
//! point's, so each is a line (or two, when it straddles one) of its own, of which a lookup
//! uses K values. This example fits the bench's SVD fields (the sphere scene with each bench
//! configuration), tiles them to the bench's 1,000,000 points, works out every point's cell
//! toward the bench's eye with `plf_core::frame::local_view` and `plf_svd::nearest_cell` (the
//! lookup's own rules), and counts the distinct 64-byte lines of the factor array those runs
//! fall in (offsets from the array's start: where the allocation starts moves which runs
//! straddle a line, not how many do over a million points). It prints the bench's count, the
//! count with the runs as whole lines and their ratio, and both over this machine's streaming
//! bandwidth (measured as the bench measures it) beside the 1.5x budget of `plf-eval bench`'s
//! rule. The batch loads more than the runs: a window of eight values from each run's start
//! (the lanes past K masked), whose lines it prefetches and waits for; the last columns count
//! those windows' lines the same way.
//!
//! `cargo run --release -p plf-eval --example svd_lines`
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::HashSet;

use plf_core::Reconstructor;
use plf_eval::bench::{EYE, bytes_touched, parse_bench_spec, probe_bytes, stream_bandwidth, tile};

/// The bench's default point count.
const POINTS: usize = 1_000_000;
const LINE: usize = 64;

fn main() {
    let scene = plf_eval::scene::sphere_scene(None).unwrap();
    let sim = plf_eval::simulate::simulate(&scene, true).unwrap();
    let mut fields = Vec::new();
    for spec in plf_svd::BACKEND.bench_specs {
        let (repr, _) = parse_bench_spec(spec)
            .unwrap()
            .encode(&sim.samples, &|_| {})
            .unwrap();
        let (cloud, tiled) = tile(sim.samples.points(), repr.as_ref(), POINTS).unwrap();
        fields.push((spec, cloud, tiled));
    }
    let (stream, _) = stream_bandwidth(probe_bytes(POINTS as f64 * 160.0));
    println!("streaming read bandwidth, one thread: {stream:.1} GB/s\n");
    println!(
        "| row | ranked points | mean K of a ranked point | bytes/pt (bench) | of them, the row and column runs | lines of those runs a point | bytes/pt with the runs as lines | over the bench's bytes | rule's budget (1.5 x bench bytes / stream), ns | the lines' bytes / stream, ns | lines of the windows a point | bytes/pt with the windows as lines | over the bench's bytes |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (spec, cloud, repr) in &fields {
        let any: &dyn std::any::Any = repr.as_ref();
        let field = any
            .downcast_ref::<plf_svd::SvdField>()
            .expect("an SVD field");
        let (m, n) = (field.rows(), field.cols());
        // Bytes a value of the factors takes in memory (a code is a byte at every width).
        let value = if field.quantize() == plf_svd::SvdQuantize::F32 {
            4
        } else {
            1
        };
        let (mut lines, mut window_lines) = (HashSet::new(), HashSet::new());
        let (mut ranked, mut runs, mut first) = (0usize, 0usize, 0usize);
        for p in 0..field.point_count() {
            let k: usize = field.ranks()[p].iter().map(|&k| usize::from(k)).sum();
            if k == 0 {
                continue;
            }
            ranked += 1;
            let local = plf_core::frame::local_view(cloud.positions()[p], cloud.normals()[p], EYE);
            let (i, j) = (
                plf_svd::nearest_cell(local.y, m),
                plf_svd::nearest_cell(local.x, n),
            );
            let base = first * (m + n);
            for start in [base + i * k, base + (m + j) * k] {
                let (a, b) = (start * value, (start + k) * value - 1);
                for line in a / LINE..=b / LINE {
                    lines.insert(line);
                }
                let end = (start + plf_core::lanes::LANES) * value - 1;
                for line in a / LINE..=end / LINE {
                    window_lines.insert(line);
                }
            }
            runs += 2 * k * value;
            first += k;
        }
        let points = field.point_count() as f64;
        let bench = bytes_touched(field);
        let per_runs = runs as f64 / points;
        let per_lines = lines.len() as f64 / points;
        let with_lines = bench - per_runs + per_lines * LINE as f64;
        let per_windows = window_lines.len() as f64 / points;
        let with_windows = bench - per_runs + per_windows * LINE as f64;
        println!(
            "| {spec} | {:.1} % | {:.2} | {bench:.1} | {per_runs:.1} | {per_lines:.2} | {with_lines:.1} | {:.2} | {:.2} | {:.2} | {per_windows:.2} | {with_windows:.1} | {:.2} |",
            100.0 * ranked as f64 / points,
            (first as f64) / (ranked.max(1) as f64),
            with_lines / bench,
            1.5 * bench / stream,
            with_lines / stream,
            with_windows / bench,
        );
    }
}
