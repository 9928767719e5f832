//! The field the SH reconstruction benches and `examples/kernel_probe.rs` fit: points of a
//! Fibonacci sphere, each its own normal, with 12 samples of a smooth view-dependent colour.

use plf_core::glam::Vec3;
use plf_core::{SampleSet, SampleSetBuilder};
use plf_sh::Real;

/// `n` directions of a Fibonacci sphere.
pub fn directions<T: Real>(n: usize) -> Vec<[T; 3]> {
    let golden = std::f64::consts::PI * (3.0 - 5.0f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let a = golden * i as f64;
            [
                T::from_f64(r * a.cos()),
                T::from_f64(r * a.sin()),
                T::from_f64(z),
            ]
        })
        .collect()
}

/// A point at each of `n` Fibonacci directions on the unit sphere, with 12 samples each.
///
/// # Panics
/// Never for `n >= 1` (the samples are finite and unit).
#[allow(clippy::unwrap_used)]
pub fn sphere_samples(n: usize) -> SampleSet {
    let mut b = SampleSetBuilder::new();
    for d in directions::<f32>(n) {
        let p = Vec3::from_array(d);
        b.push_point(p, p);
        for s in 0..12 {
            let a = s as f32 * 0.52;
            let v = (p + 0.6 * Vec3::new(a.cos(), a.sin(), 0.2)).normalize();
            b.push_sample(v, [0.4 + 0.3 * v.x, 0.5, 0.3 + 0.2 * v.y]);
        }
    }
    b.build().unwrap()
}
