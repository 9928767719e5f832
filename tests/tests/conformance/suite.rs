//! The conformance suite: the same checks against every registered backend.
//!
//! Mounted once per backend (rustls-style): a test file defines `mod backend` with the items
//! below and mounts this file with `#[path]`. The suite uses only:
//! - `backend::REGISTRATION`: the backend's `const` registration;
//! - `backend::fitter(space)`: a fitter of moderate resolution for a colour space;
//! - `backend::SMOOTH_TOLERANCE`: the largest error allowed on a smooth, low-frequency field
//!   at the training directions (resolution dependent).

use plf_color::ColorSpace;
use plf_core::glam::Vec3;
use plf_core::{
    Error, Fitter, PointCloud, Reconstructor, Registry, Representation, SampleSet,
    SampleSetBuilder, encode,
};
use plf_tests::{max_diff, sphere_samples};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;

use super::backend;

fn fit(set: &SampleSet, space: ColorSpace) -> Box<dyn Representation> {
    let f = backend::fitter(space);
    let (repr, report) = encode(set, &f, &|_| {}).expect("encode");
    assert_eq!(report.points, set.point_count());
    Box::new(repr)
}

fn spaces() -> [ColorSpace; 2] {
    [ColorSpace::Rgb, ColorSpace::Yiq]
}

/// A smooth view-dependent colour: affine in the world direction, plus a per-point offset.
fn smooth(i: usize, d: Vec3) -> [f32; 3] {
    let o = (i % 7) as f32 * 0.05;
    [
        0.4 + 0.2 * d.x + o,
        0.5 - 0.15 * d.y,
        0.3 + 0.1 * d.z + 0.05 * d.x,
    ]
}

#[test]
fn kind_is_a_stable_lowercase_tag() {
    let kind = backend::REGISTRATION.kind;
    assert!(
        !kind.is_empty() && kind.bytes().all(|b| b.is_ascii_lowercase()),
        "{kind}"
    );
    let set = sphere_samples(4, 40, smooth);
    assert_eq!(fit(&set, ColorSpace::Rgb).kind(), kind);
}

proptest! {
    // Integration tests have no lib.rs for proptest to place its regression file beside, so it
    // is named here, relative to the package root (where cargo runs tests); commit it.
    #![proptest_config(ProptestConfig {
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/conformance.txt"))),
        ..ProptestConfig::with_cases(12)
    })]

    #[test]
    fn constant_colour_is_reproduced_in_every_direction(
        r in 0.0f32..1.0, g in 0.0f32..1.0, b in 0.0f32..1.0,
        yiq in any::<bool>(), dx in -1.0f32..1.0, dy in -1.0f32..1.0,
    ) {
        let set = sphere_samples(6, 60, |_, _| [r, g, b]);
        let space = if yiq { ColorSpace::Yiq } else { ColorSpace::Rgb };
        let repr = fit(&set, space);
        let d = Vec3::new(dx, dy, 0.5).normalize();
        for p in 0..6 {
            let c = repr.reconstruct_direction(set.points(), p, d).unwrap();
            prop_assert!(max_diff(c, [r, g, b]) <= 8.0 * f32::EPSILON, "{:?} vs {:?}", c, [r, g, b]);
        }
    }

    #[test]
    fn batch_calls_agree_with_the_single_direction_call(
        ex in -5.0f32..5.0, ey in -5.0f32..5.0, ez in -5.0f32..5.0,
    ) {
        let set = sphere_samples(40, 60, smooth);
        let repr = fit(&set, ColorSpace::Rgb);
        let cloud = set.points();
        let eye = Vec3::new(ex, ey, ez);
        let n = repr.point_count();
        let mut all = vec![[0.0f32; 3]; n];
        repr.reconstruct_all(cloud, eye, &mut all).unwrap();
        let mut par = vec![[0.0f32; 3]; n];
        repr.par_reconstruct_all(cloud, eye, &mut par).unwrap();
        prop_assert_eq!(&all, &par);
        let idx: Vec<u32> = (0..n as u32).rev().step_by(3).collect();
        let mut some = vec![[0.0f32; 3]; idx.len()];
        repr.reconstruct_indices(cloud, eye, &idx, &mut some).unwrap();
        for (k, &i) in idx.iter().enumerate() {
            prop_assert_eq!(some[k], all[i as usize]);
            let p = cloud.positions()[i as usize];
            let single = repr.reconstruct_direction(cloud, i as usize, eye - p).unwrap();
            prop_assert_eq!(single, all[i as usize]);
        }
    }
}

#[test]
fn smooth_field_is_reconstructed_at_the_training_directions() {
    let set = sphere_samples(20, 144, smooth);
    for space in spaces() {
        let repr = fit(&set, space);
        let mut worst = 0.0f32;
        for p in 0..set.point_count() {
            let (dirs, vals) = set.point_samples(p);
            for (d, v) in dirs.iter().zip(vals) {
                // Skip grazing views, where the tangent-plane grid is coarsest.
                if d.dot(set.points().normals()[p]) < 0.3 {
                    continue;
                }
                let c = repr.reconstruct_direction(set.points(), p, *d).unwrap();
                // Only the luminance survives a paper YIQ fit, so compare luminance there.
                let err = match space {
                    ColorSpace::Rgb => max_diff(c, *v),
                    ColorSpace::Yiq => {
                        (plf_color::rgb_to_yiq(c)[0] - plf_color::rgb_to_yiq(*v)[0]).abs()
                    }
                };
                worst = worst.max(err);
            }
        }
        println!(
            "{space}: worst error {worst} (tolerance {})",
            backend::SMOOTH_TOLERANCE
        );
        assert!(
            worst <= backend::SMOOTH_TOLERANCE,
            "{space}: worst error {worst}"
        );
    }
}

#[test]
fn eye_exactly_at_the_point_views_along_the_normal() {
    let set = sphere_samples(8, 80, smooth);
    let repr = fit(&set, ColorSpace::Rgb);
    let cloud = set.points();
    let p = 3;
    let at = cloud.positions()[p];
    let mut out = [[0.0f32; 3]];
    repr.reconstruct_indices(cloud, at, &[p as u32], &mut out)
        .unwrap();
    let along_normal = repr
        .reconstruct_direction(cloud, p, cloud.normals()[p])
        .unwrap();
    assert_eq!(out[0], along_normal);
    assert!(out[0].iter().all(|c| c.is_finite()));
}

#[test]
fn eye_below_the_horizon_uses_the_horizon_point_in_the_same_azimuth() {
    let set = sphere_samples(8, 80, smooth);
    let repr = fit(&set, ColorSpace::Rgb);
    let cloud = set.points();
    let p = 5;
    let f = cloud.frame(p);
    let below = f.to_world(Vec3::new(0.6, 0.0, -0.8));
    let horizon = f.to_world(Vec3::new(1.0, 0.0, 0.0));
    // The same local direction to rounding (the two world directions' trip through the frame
    // and back rounds each by a few epsilon), so the same colour to a few epsilon of a smooth
    // field's.
    let (a, b) = (
        repr.reconstruct_direction(cloud, p, below).unwrap(),
        repr.reconstruct_direction(cloud, p, horizon).unwrap(),
    );
    assert!(max_diff(a, b) <= 16.0 * f32::EPSILON, "{a:?} against {b:?}");
}

/// Points with no sample, one sample, two, collinear ones and grazing ones, in one field.
fn degenerate_set() -> SampleSet {
    let mut b = SampleSetBuilder::new();
    // 0: no samples.
    b.push_point(Vec3::ZERO, Vec3::Z);
    // 1: one sample.
    b.push_point(Vec3::X, Vec3::Z);
    b.push_sample(Vec3::new(0.1, 0.2, 1.0), [0.3, 0.6, 0.9]);
    // 2: two samples.
    b.push_point(Vec3::Y, Vec3::Z);
    b.push_sample(Vec3::new(-0.5, 0.0, 1.0), [0.0, 0.0, 0.0]);
    b.push_sample(Vec3::new(0.5, 0.0, 1.0), [1.0, 1.0, 1.0]);
    // 3: collinear samples (one great circle through the normal).
    b.push_point(Vec3::NEG_X, Vec3::Z);
    for s in 0..9 {
        let a = -1.2 + 0.3 * s as f32;
        b.push_sample(
            Vec3::new(a.sin(), 0.0, a.cos()),
            [0.5 + 0.4 * a.sin(), 0.2, 0.7],
        );
    }
    // 4: all samples at grazing angles (z ~ 1e-6), and duplicates of each.
    b.push_point(Vec3::NEG_Y, Vec3::Z);
    for s in 0..12 {
        let a = s as f32 * std::f32::consts::TAU / 12.0;
        for _ in 0..2 {
            b.push_sample(
                Vec3::new(a.cos(), a.sin(), 1e-6),
                [0.5 + 0.3 * a.cos(), 0.4, 0.1],
            );
        }
    }
    // 5: samples below the horizon only.
    b.push_point(Vec3::ONE, Vec3::Z);
    b.push_sample(Vec3::new(0.0, 0.3, -1.0), [1.0; 3]);
    b.build().unwrap()
}

#[test]
fn degenerate_points_have_defined_finite_colours() {
    let set = degenerate_set();
    assert_eq!(set.total_dropped_below_horizon(), 1);
    for space in spaces() {
        let f = backend::fitter(space);
        let (repr, report) = encode(&set, &f, &|_| {}).unwrap();
        assert_eq!(
            report.points_without_samples, 2,
            "no samples, and below-horizon only"
        );
        assert_eq!(report.points_single_site, 1);
        assert_eq!(
            report.points_collinear, 2,
            "two samples, and collinear ones"
        );
        assert_eq!(report.duplicates_merged, 12);
        let cloud = set.points();
        for p in 0..set.point_count() {
            for d in [
                Vec3::Z,
                Vec3::new(0.7, -0.7, 0.1),
                Vec3::new(-1.0, 0.2, 0.0),
            ] {
                let c = repr.reconstruct_direction(cloud, p, d).unwrap();
                assert!(c.iter().all(|x| x.is_finite()), "{space} point {p}: {c:?}");
            }
        }
        let zero = repr.reconstruct_direction(cloud, 0, Vec3::Z).unwrap();
        assert!(
            max_diff(zero, [0.0; 3]) < 1e-6,
            "no samples: zero, {zero:?}"
        );
        let one = repr
            .reconstruct_direction(cloud, 1, Vec3::new(-0.5, 0.1, 0.5))
            .unwrap();
        if space == ColorSpace::Rgb {
            assert!(
                max_diff(one, [0.3, 0.6, 0.9]) < 1e-5,
                "one sample: constant, {one:?}"
            );
        }
    }
}

#[test]
fn round_trip_through_the_registry_is_bit_identical() {
    let set = sphere_samples(30, 100, smooth);
    let registry = Registry::with(&[backend::REGISTRATION]).unwrap();
    for space in spaces() {
        let repr = fit(&set, space);
        let bytes = postcard::to_allocvec::<dyn Representation>(repr.as_ref()).unwrap();
        let mut de = postcard::Deserializer::from_bytes(&bytes);
        let mut erased = <dyn plf_core::erased_serde::Deserializer<'_>>::erase(&mut de);
        let back = registry.deserialize(repr.kind(), &mut erased).unwrap();
        assert_eq!(back.kind(), repr.kind());
        assert_eq!(back.stored_bytes(), repr.stored_bytes());
        assert_eq!(back.describe(), repr.describe());
        let again = postcard::to_allocvec::<dyn Representation>(back.as_ref()).unwrap();
        assert_eq!(bytes, again, "serialised bytes are identical");
        let eye = Vec3::new(2.0, -3.0, 1.5);
        let mut a = vec![[0.0f32; 3]; set.point_count()];
        let mut b = a.clone();
        repr.reconstruct_all(set.points(), eye, &mut a).unwrap();
        back.reconstruct_all(set.points(), eye, &mut b).unwrap();
        let bits = |v: &[[f32; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b));
    }
}

#[test]
fn truncated_payload_is_an_error_not_a_panic() {
    let set = sphere_samples(5, 60, smooth);
    let registry = Registry::with(&[backend::REGISTRATION]).unwrap();
    let repr = fit(&set, ColorSpace::Rgb);
    let bytes = postcard::to_allocvec::<dyn Representation>(repr.as_ref()).unwrap();
    for cut in (0..bytes.len()).step_by(7) {
        let mut de = postcard::Deserializer::from_bytes(&bytes[..cut]);
        let mut erased = <dyn plf_core::erased_serde::Deserializer<'_>>::erase(&mut de);
        assert!(
            registry.deserialize(repr.kind(), &mut erased).is_err(),
            "cut at {cut}"
        );
    }
}

#[test]
fn unknown_kind_and_duplicate_registration_are_errors() {
    let mut registry = Registry::new();
    registry.register(backend::REGISTRATION).unwrap();
    assert!(matches!(
        registry.register(backend::REGISTRATION),
        Err(Error::DuplicateKind(_))
    ));
    let bytes = [0u8; 4];
    let mut de = postcard::Deserializer::from_bytes(&bytes);
    let mut erased = <dyn plf_core::erased_serde::Deserializer<'_>>::erase(&mut de);
    let err = registry
        .deserialize("no-such-kind", &mut erased)
        .unwrap_err();
    assert!(
        matches!(err, Error::UnknownKind(ref k) if k == "no-such-kind"),
        "{err}"
    );
}

#[test]
fn bad_queries_are_errors_not_panics() {
    let set = sphere_samples(10, 60, smooth);
    let repr = fit(&set, ColorSpace::Rgb);
    let cloud = set.points();
    let mut short = vec![[0.0f32; 3]; 3];
    assert!(matches!(
        repr.reconstruct_all(cloud, Vec3::ONE, &mut short),
        Err(Error::BufferLength {
            expected: 10,
            got: 3
        })
    ));
    let mut out = vec![[0.0f32; 3]; 10];
    assert!(matches!(
        repr.reconstruct_all(cloud, Vec3::new(f32::NAN, 0.0, 0.0), &mut out),
        Err(Error::NonFiniteQuery { .. })
    ));
    let mut one = [[0.0f32; 3]];
    assert!(matches!(
        repr.reconstruct_indices(cloud, Vec3::ONE, &[10], &mut one),
        Err(Error::IndexOutOfRange { index: 10, len: 10 })
    ));
    assert!(
        repr.reconstruct_direction(cloud, 0, Vec3::new(0.0, f32::INFINITY, 0.0))
            .is_err()
    );
    let small = PointCloud::new(vec![Vec3::ZERO], vec![Vec3::Z]).unwrap();
    assert!(
        repr.reconstruct_all(&small, Vec3::ONE, &mut out).is_err(),
        "cloud too small"
    );
}

#[test]
fn nan_sample_is_an_error_naming_the_point() {
    let mut b = SampleSetBuilder::new();
    b.push_point(Vec3::ZERO, Vec3::Z);
    b.push_sample(Vec3::Z, [0.1; 3]);
    b.push_point(Vec3::X, Vec3::Z);
    b.push_sample(Vec3::Z, [0.1, f32::NAN, 0.1]);
    let err = b.build().unwrap_err();
    assert!(err.to_string().contains("point 1, sample 0"), "{err}");
}

#[test]
fn huge_and_tiny_magnitudes_stay_finite_and_relative() {
    for scale in [1e-30f32, 1e30] {
        let set = sphere_samples(6, 80, |i, d| smooth(i, d).map(|c| c * scale));
        let repr = fit(&set, ColorSpace::Rgb);
        let reference = fit(&sphere_samples(6, 80, smooth), ColorSpace::Rgb);
        for p in 0..6 {
            let d = Vec3::new(0.2, 0.1, 1.0);
            let a = repr.reconstruct_direction(set.points(), p, d).unwrap();
            let b = reference.reconstruct_direction(set.points(), p, d).unwrap();
            for (x, y) in a.iter().zip(b) {
                assert!(x.is_finite());
                assert!(
                    (x / scale - y).abs() <= 1e-4 * y.abs().max(1.0),
                    "{scale:e}: {x} vs {y}"
                );
            }
        }
    }
}

#[test]
fn stored_bytes_grow_linearly_with_the_point_count() {
    let a = fit(&sphere_samples(10, 60, |_, _| [0.5; 3]), ColorSpace::Rgb).stored_bytes();
    let b = fit(&sphere_samples(20, 60, |_, _| [0.5; 3]), ColorSpace::Rgb).stored_bytes();
    let c = fit(&sphere_samples(30, 60, |_, _| [0.5; 3]), ColorSpace::Rgb).stored_bytes();
    assert!(a > 0 && b > a);
    // The same per point, up to the byte a varint length gains when it passes 2^7 or 2^14
    // (a payload has a few such lengths).
    assert!(
        (c - b).abs_diff(b - a) <= 4,
        "a constant field costs the same per point: {a}, {b}, {c} bytes for 10, 20, 30 points"
    );
}

/// The fitter type is the backend's own; the suite only needs it to be a [`Fitter`].
#[allow(dead_code)]
fn fitter_is_a_fitter() -> impl Fitter {
    backend::fitter(ColorSpace::Rgb)
}
