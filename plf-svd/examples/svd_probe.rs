//! The SVD batch kernel alone, for counting its instructions (deterministic where timings on a
//! shared machine are not) and for a quick timing.
//!
//! `svd_probe f32|q8 ROUNDS [sparse [POINTS]]`: fits a 4,096-point `svd:40x40:20%` RGB field (a sphere,
//! 16 samples per point, as the `svd_fit` bench; ranks 3.2 per point on average, in every
//! point), then reconstructs all of it toward one eye `10 * ROUNDS` times on the lanes
//! `dispatch` picks (`PLF_SIMD=portable` for the portable ones) and prints the fastest round's
//! ns per point (`PLF_PROBE_LOOKUP=bilinear`: with the bilinear lookup instead of the
//! nearest). With `sparse`, the field has the ranks of the fitted sphere that `plf-eval
//! bench` tiles instead: about two points in three of rank zero (mean only), the others of
//! rank 2 or 3 in one to three channels, in runs as there (see `sparse`), with made-up factors
//! (before the commit after dafaa5f: one point in five ranked, scattered, in every channel,
//! which was not that field's mix); `sparse POINTS` makes it POINTS points
//! (1000000 for the bench's size, where the field no longer fits in any cache) and times
//! `ROUNDS` single reconstructions of all of it, the fastest of which is steadier on a shared
//! machine than the bench's median; `PLF_PROBE_MEANS=1` gives that field's points rank zero
//! (their means only), so that the difference of the two times is what the ranked points
//! cost. Instructions per point: the difference of
//! the counts of `ROUNDS` 2 and 0 over `20 * 4096`, as in plf-sh's `kernel_probe` (with
//! `sparse` after each for the sparse field):
//!
//! ```text
//! cargo build --release -p plf-svd --example svd_probe
//! RAYON_NUM_THREADS=1 valgrind --tool=cachegrind --cache-sim=no \
//!     target/release/examples/svd_probe q8 0
//! RAYON_NUM_THREADS=1 valgrind --tool=cachegrind --cache-sim=no \
//!     target/release/examples/svd_probe q8 2
//! ```
//!
//! The same two runs under `valgrind --tool=callgrind --dump-instr=yes
//! --callgrind-out-file=FILE` and `tools/instr-classes.py FILE0 FILE2 81920` split those
//! instructions by how often each runs a point (once a block, once a ranked point, ...).
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../benches/common/mod.rs"]
mod common;

use std::hint::black_box;

use plf_color::{ChannelPlan, ColorSpace};
use plf_core::glam::Vec3;
use plf_core::{PointCloud, Reconstructor, encode};
use plf_svd::{Lookup, SvdField, SvdFitter, SvdParams, SvdQuantize, Truncation};

const BATCH: usize = 4096;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: svd_probe f32|q8 ROUNDS [sparse [POINTS]]";
    let quantize = match args.get(1).map(String::as_str) {
        Some("f32") => SvdQuantize::F32,
        Some("q8") => SvdQuantize::Q8,
        _ => panic!("{usage}"),
    };
    let rounds: usize = args.get(2).and_then(|a| a.parse().ok()).expect(usage);
    let (field, cloud, repeats) = match args.get(3).map(String::as_str) {
        None => {
            let set = common::sphere_samples(BATCH);
            let mut params = SvdParams::paper(40, 40, 20.0, ColorSpace::Rgb);
            params.quantize = quantize;
            let fitter = SvdFitter::new(params.check().unwrap()).unwrap();
            let (field, _) = encode(&set, &fitter, &|_| {}).unwrap();
            (field, set.points().clone(), 10)
        }
        Some("sparse") => {
            let points = args.get(4).map_or(BATCH, |a| a.parse().expect(usage));
            let repeats = if points > BATCH { 1 } else { 10 };
            (sparse(quantize, points), sphere(points), repeats)
        }
        _ => panic!("{usage}"),
    };
    // PLF_PROBE_LOOKUP=bilinear: the same field with the bilinear lookup.
    let mut field = field;
    if std::env::var("PLF_PROBE_LOOKUP").as_deref() == Ok("bilinear") {
        field.set_lookup(Lookup::Bilinear);
    }
    let n = cloud.len();
    let mut out = vec![[0.0f32; 3]; n];
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let t = std::time::Instant::now();
        for _ in 0..repeats {
            let eye = black_box(Vec3::new(3.0, 2.0, 1.0));
            field.reconstruct_range(&cloud, eye, 0, &mut out).unwrap();
            black_box(&out);
        }
        best = best.min(t.elapsed().as_nanos() as f64 / (repeats * n) as f64);
    }
    if rounds > 0 {
        println!("{best:.2} ns/pt");
    }
}

/// `points` points on the unit sphere, as the sample set's (normals outward).
fn sphere(points: usize) -> PointCloud {
    let positions: Vec<Vec3> = (0..points)
        .map(|i| common::sphere_point(i, points))
        .collect();
    PointCloud::new(positions.clone(), positions).unwrap()
}

/// The ranks of the points of rank above zero in the field `plf-eval bench` tiles (the
/// 4,902-point `svd:40x40:20%` fit of the sphere scene, f32 and q8 alike; `cargo run --release
/// -p plf-eval --example svd_rank_mix` prints its mix), with how many in a hundred have each:
/// K = k_R + k_G + k_B is 2 to 7, so one lane vector holds every point's terms.
const RANKED: [([u16; 3], u32); 6] = [
    ([2, 0, 0], 44),
    ([3, 0, 0], 5),
    ([2, 2, 0], 37),
    ([3, 2, 0], 4),
    ([2, 2, 2], 8),
    ([3, 2, 2], 2),
];

/// A 40 x 40 field of `points` points with the bench sphere's mix of ranks: 35 % of the points
/// ranked ([`RANKED`], the channels rotated by a hash of the index), in runs as there, where a
/// lit region holds them and 27 % of the blocks of eight hold none: here the ranked points lie
/// on the 73 % of the sphere with z > -0.46, about every other one of them (by the hash).
fn sparse(quantize: SvdQuantize, points: usize) -> SvdField {
    let hash = |p: usize| (p as u32).wrapping_mul(2_654_435_761) >> 8;
    let means_only = std::env::var_os("PLF_PROBE_MEANS").is_some();
    let ranks: Vec<[u16; 3]> = (0..points)
        .map(|p| {
            let h = hash(p);
            if means_only || common::sphere_point(p, points).z <= -0.46 || h % 100 >= 48 {
                return [0; 3];
            }
            let mut pick = (h >> 8) % 100;
            let mut ranks = RANKED[RANKED.len() - 1].0;
            for &(r, share) in &RANKED {
                if pick < share {
                    ranks = r;
                    break;
                }
                pick -= share;
            }
            ranks.rotate_right(((h >> 16) % 3) as usize);
            ranks
        })
        .collect();
    let floats: usize = ranks
        .iter()
        .map(|r| 80 * r.iter().map(|&k| usize::from(k)).sum::<usize>())
        .sum();
    let data = (0..floats)
        .map(|i| ((i * 31) % 97) as f32 / 97.0 - 0.5)
        .collect();
    let means = (0..points)
        .map(|p| [0.5, 0.4, 0.1 + 1e-4 * p as f32])
        .collect();
    let field = SvdField::from_parts(
        40,
        40,
        Truncation::Threshold { tau: 0.2 },
        Lookup::Nearest,
        ChannelPlan::rgb(u32::MAX),
        means,
        ranks,
        data,
        0,
    )
    .unwrap();
    field.quantized(quantize).unwrap()
}
