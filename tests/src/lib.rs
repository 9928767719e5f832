//! Shared support for the workspace tests: synthetic sample sets with a known colour function.
#![allow(missing_docs, clippy::expect_used)]

/// The README's examples, run as doctests.
#[doc = include_str!("../../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;

use plf_core::glam::Vec3;
use plf_core::{SampleSet, SampleSetBuilder};

/// `n` near-uniform unit vectors on the sphere (Fibonacci lattice).
pub fn fibonacci_sphere(n: usize) -> Vec<Vec3> {
    let golden = std::f64::consts::PI * (3.0 - 5.0f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = golden * i as f64;
            Vec3::new((r * a.cos()) as f32, (r * a.sin()) as f32, z as f32)
        })
        .collect()
}

/// A sample set of `points` points on the unit sphere (normal = position), each seen from
/// `cameras` camera directions on a sphere (those above its horizon), with colour
/// `colour(point_index, local-independent world direction)`.
pub fn sphere_samples(
    points: usize,
    cameras: usize,
    colour: impl Fn(usize, Vec3) -> [f32; 3],
) -> SampleSet {
    let pts = fibonacci_sphere(points);
    let cams: Vec<Vec3> = fibonacci_sphere(cameras).iter().map(|c| *c * 4.0).collect();
    let mut b = SampleSetBuilder::new();
    for (i, p) in pts.iter().enumerate() {
        b.push_point(*p, *p);
        for c in &cams {
            let d = (*c - *p).normalize();
            b.push_sample(d, colour(i, d));
        }
    }
    b.build().expect("synthetic samples are valid")
}

/// Maximum absolute difference over three channels.
pub fn max_diff(a: [f32; 3], b: [f32; 3]) -> f32 {
    a.iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}
