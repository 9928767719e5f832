//! Criterion benches of the SVD backend: the fit of one point's grid per channel (the paper's
//! 20 x 20 to 60 x 60), and batch reconstruction.
//!
//! Run: `cargo bench -p plf-svd --bench svd_fit`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use plf_color::ColorSpace;
use plf_core::glam::Vec3;
use plf_core::{PointCloud, Reconstructor, encode};
use plf_svd::{SvdFitter, SvdParams, SvdWorkspace, TruncatedSvd, Truncation, cell_centre};

/// A diffuse term plus a Blinn-Phong lobe, sampled at the grid's cell centres.
fn specular_grid(m: usize, n: usize) -> Vec<f64> {
    let h = [0.3f64, -0.2];
    let mut g = Vec::with_capacity(m * n);
    for i in 0..m {
        for j in 0..n {
            let (u, v) = (cell_centre(j, n), cell_centre(i, m));
            let d2 = (u - h[0]).powi(2) + (v - h[1]).powi(2);
            g.push(0.4 + 0.1 * u + 0.8 * (-d2 * 30.0).exp());
        }
    }
    g
}

fn fit_one_channel(c: &mut Criterion) {
    let mut group = c.benchmark_group("svd_fit_one_channel");
    for side in [20usize, 30, 40, 60] {
        let grid = specular_grid(side, side);
        let mut ws = SvdWorkspace::new(side, side);
        group.bench_with_input(
            BenchmarkId::new("tau20", format!("{side}x{side}")),
            &grid,
            |b, g| {
                b.iter(|| {
                    let f = TruncatedSvd::fit(
                        black_box(g),
                        side,
                        side,
                        Truncation::Threshold { tau: 0.2 },
                        usize::MAX,
                        &mut ws,
                    );
                    black_box(f.k)
                })
            },
        );
    }
    group.finish();
}

fn reconstruct_batch(c: &mut Criterion) {
    let points = 20_000usize;
    let set = common::sphere_samples(points);
    let fitter = SvdFitter::new(
        SvdParams::paper(40, 40, 20.0, ColorSpace::Rgb)
            .check()
            .unwrap(),
    )
    .unwrap();
    let (field, _) = encode(&set, &fitter, &|_| {}).unwrap();
    let cloud: &PointCloud = set.points();
    let mut out = vec![[0.0f32; 3]; points];
    let mut group = c.benchmark_group("svd_reconstruct_batch");
    group.throughput(Throughput::Elements(points as u64));
    group.bench_function("40x40_tau20_rgb_one_thread", |bch| {
        bch.iter(|| field.reconstruct_all(cloud, black_box(Vec3::new(3.0, 2.0, 1.0)), &mut out))
    });
    group.finish();
}

criterion_group!(benches, fit_one_channel, reconstruct_batch);
criterion_main!(benches);
