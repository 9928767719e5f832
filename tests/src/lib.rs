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

/// Up to four points of awkward sample geometry made from bytes, as the `encode_samples` fuzz
/// target makes them (its seeds and crash inputs are read back through this in the tests).
///
/// Each point takes four bytes, a normal (three signed bytes; all zero means +z) and a sample
/// count (the fourth byte modulo 48), then six bytes a sample: a direction (three signed
/// bytes, so coincident, collinear and grazing directions are common) and a colour (three
/// bytes over [0, 1]). Points sit one apart along x. Samples past the end of the bytes are not
/// made. `None` when the set is refused ([`SampleSetBuilder::build`]: a zero direction, say).
pub fn awkward_samples(mut bytes: &[u8]) -> Option<SampleSet> {
    let vec3 = |b: &[u8]| {
        Vec3::new(
            f32::from(b[0] as i8),
            f32::from(b[1] as i8),
            f32::from(b[2] as i8),
        )
    };
    let mut builder = SampleSetBuilder::new();
    let mut points = 0u8;
    while bytes.len() >= 4 && points < 4 {
        let (head, tail) = bytes.split_at(4);
        let n = vec3(head);
        let normal = if n == Vec3::ZERO { Vec3::Z } else { n };
        builder.push_point(Vec3::new(f32::from(points), 0.0, 0.0), normal);
        points += 1;
        bytes = tail;
        for _ in 0..head[3] % 48 {
            if bytes.len() < 6 {
                break;
            }
            let (s, tail) = bytes.split_at(6);
            builder.push_sample(vec3(s), [s[3], s[4], s[5]].map(|c| f32::from(c) / 255.0));
            bytes = tail;
        }
    }
    builder.build().ok()
}

/// The eyes [`check_batch_against_single_points`] looks from in the fuzz-input checks: above,
/// to one side and low, and exactly at the second point of [`awkward_samples`].
pub const AWKWARD_EYES: [Vec3; 3] = [
    Vec3::new(0.0, 0.0, 5.0),
    Vec3::new(3.0, -4.0, 0.5),
    Vec3::new(1.0, 0.0, 0.0),
];

/// Reconstruct every point of `field` from each eye in the batch (`reconstruct_all`, the lane
/// kernels) and point by point (`reconstruct_indices`, the scalar path); `Err` describes the
/// first colour that is not finite or whose bits differ between the two, or a call that failed.
pub fn check_batch_against_single_points(
    field: &dyn plf_core::Reconstructor,
    cloud: &plf_core::PointCloud,
    eyes: &[Vec3],
) -> Result<(), String> {
    let n = field.point_count();
    let indices: Vec<u32> = (0..n as u32).collect();
    let (mut batch, mut single) = (vec![[0.0f32; 3]; n], vec![[0.0f32; 3]; n]);
    for &eye in eyes {
        field
            .reconstruct_all(cloud, eye, &mut batch)
            .map_err(|e| format!("batch from {eye}: {e}"))?;
        field
            .reconstruct_indices(cloud, eye, &indices, &mut single)
            .map_err(|e| format!("single points from {eye}: {e}"))?;
        for (p, (b, s)) in batch.iter().zip(&single).enumerate() {
            if !b.iter().all(|v| v.is_finite()) {
                return Err(format!("point {p} from {eye} reconstructs to {b:?}"));
            }
            if b.map(f32::to_bits) != s.map(f32::to_bits) {
                return Err(format!(
                    "point {p} from {eye}: batch {b:?}, single point {s:?}"
                ));
            }
        }
    }
    Ok(())
}

/// Write `representation` with the points of `cloud` to `.plf` bytes (exact points, no
/// compression), read them back through `registry`, and reconstruct both from each eye: `Err`
/// describes a field that does not write, bytes that do not read, or the first colour whose
/// bits differ between the field and its file.
pub fn check_file_round_trip(
    representation: Box<dyn plf_core::Representation>,
    cloud: &plf_core::PointCloud,
    registry: &plf_core::Registry,
    eyes: &[Vec3],
) -> Result<(), String> {
    let path = std::path::Path::new("round-trip.plf");
    let field = plf_io::plf::Field {
        points: cloud.clone(),
        representation,
        source: "plf-tests".into(),
        encoding: plf_color::ColorEncoding::Display,
    };
    let bytes = plf_io::plf::to_bytes(&field, path).map_err(|e| format!("write: {e}"))?;
    let read = plf_io::plf::from_bytes(&bytes, registry).map_err(|e| format!("read: {e}"))?;
    let n = cloud.len();
    let (mut before, mut after) = (vec![[0.0f32; 3]; n], vec![[0.0f32; 3]; n]);
    for &eye in eyes {
        let from = |f: &plf_io::plf::Field, out: &mut [[f32; 3]]| {
            f.representation
                .reconstruct_all(&f.points, eye, out)
                .map_err(|e| format!("from {eye}: {e}"))
        };
        from(&field, &mut before)?;
        from(&read, &mut after)?;
        if let Some(p) = (0..n).find(|&p| before[p].map(f32::to_bits) != after[p].map(f32::to_bits))
        {
            return Err(format!(
                "point {p} from {eye}: the field gives {:?}, its file {:?}",
                before[p], after[p]
            ));
        }
    }
    Ok(())
}
