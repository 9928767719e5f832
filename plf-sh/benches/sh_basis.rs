//! Criterion benches of the SH backend: basis evaluation per direction (batches of 4096, one
//! thread, f32 and f64, orders 2 to 32) and full reconstruction (basis + three channels).
//!
//! Run: `cargo bench -p plf-sh --bench sh_basis`. `benches/compare_sphericart.py` runs the f64
//! group beside sphericart on the same machine and prints the ratios.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

mod common;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use plf_color::ColorSpace;
use plf_core::glam::Vec3;
use plf_core::{PointCloud, Reconstructor, encode};
use plf_sh::{Real, ShBasis, ShFitter, ShParams, ShQuantize, sh_count};

const BATCH: usize = 4096;
const ORDERS: [usize; 6] = [2, 3, 4, 8, 16, 32];

fn basis_group<T: Real + Default>(c: &mut Criterion, name: &str) {
    let dirs = common::directions::<T>(BATCH);
    let mut group = c.benchmark_group(name);
    group.throughput(Throughput::Elements(BATCH as u64));
    for order in ORDERS {
        let basis = ShBasis::<T>::new(order);
        let n = sh_count(order);
        let mut out = vec![T::default(); BATCH * n];
        group.bench_function(BenchmarkId::from_parameter(order), |b| {
            b.iter(|| {
                for (d, o) in dirs.iter().zip(out.chunks_exact_mut(n)) {
                    basis.eval(black_box(*d), o);
                }
                black_box(&out);
            })
        });
    }
    group.finish();
}

fn basis_f64(c: &mut Criterion) {
    basis_group::<f64>(c, "sh_basis_f64");
}

fn basis_f32(c: &mut Criterion) {
    basis_group::<f32>(c, "sh_basis_f32");
}

fn reconstruct(c: &mut Criterion) {
    let set = common::sphere_samples(BATCH);
    let cloud: &PointCloud = set.points();
    let mut group = c.benchmark_group("sh_reconstruct_rgb");
    group.throughput(Throughput::Elements(BATCH as u64));
    // The f32 coefficients and the 8-bit codes (`quantize=q8`) of each order; order 0 times the
    // batch driver itself (view directions, colour conversion, stores).
    for (order, quantize, id) in [
        (0u32, ShQuantize::F32, "0"),
        (2, ShQuantize::F32, "2"),
        (2, ShQuantize::Q8, "2-q8"),
        (4, ShQuantize::F32, "4"),
        (4, ShQuantize::Q8, "4-q8"),
    ] {
        let mut p = ShParams::paper(order, 320, ColorSpace::Rgb);
        p.quantize = quantize;
        let f = ShFitter::new(p.check().unwrap()).unwrap();
        let (field, _) = encode(&set, &f, &|_| {}).unwrap();
        let mut out = vec![[0.0f32; 3]; BATCH];
        group.bench_function(BenchmarkId::from_parameter(id), |bch| {
            bch.iter(|| field.reconstruct_all(cloud, black_box(Vec3::new(3.0, 2.0, 1.0)), &mut out))
        });
    }
    group.finish();
}

criterion_group!(benches, basis_f64, basis_f32, reconstruct);
criterion_main!(benches);
