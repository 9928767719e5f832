//! The sample set and the sphere points the SVD batch bench and `svd_probe` share.

use plf_core::glam::Vec3;
use plf_core::{SampleSet, SampleSetBuilder};

/// `points` points spread evenly over the unit sphere (a golden-angle spiral, normals outward),
/// each with 16 samples of a smooth view-dependent colour.
pub fn sphere_samples(points: usize) -> SampleSet {
    let mut b = SampleSetBuilder::new();
    for i in 0..points {
        let p = sphere_point(i, points);
        b.push_point(p, p);
        for s in 0..16 {
            let a = s as f32 * 0.9;
            let d = (p + Vec3::new(a.cos(), a.sin(), 0.3 * a) * 0.5).normalize();
            b.push_sample(d, [0.5 + 0.3 * d.x, 0.4, 0.2 + 0.2 * d.y]);
        }
    }
    b.build().unwrap()
}

/// Point `i` of `points` spread evenly over the unit sphere (a golden-angle spiral; the point
/// is also its outward normal).
pub fn sphere_point(i: usize, points: usize) -> Vec3 {
    let golden = std::f32::consts::PI * (3.0 - 5.0f32.sqrt());
    let z = 1.0 - (2.0 * i as f32 + 1.0) / points as f32;
    let r = (1.0 - z * z).sqrt();
    let a = golden * i as f32;
    Vec3::new(r * a.cos(), r * a.sin(), z)
}
