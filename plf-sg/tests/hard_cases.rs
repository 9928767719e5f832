//! The SG backend's hard cases, each by name, and its property test: a single lobe is recovered.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use plf_color::ColorSpace;
use plf_core::glam::Vec3;
use plf_core::{Error, Reconstructor, SampleSet, SampleSetBuilder, encode};
use plf_sg::{LobeRule, SgField, SgFit, SgFitter, SgParams};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;

/// `n` directions over the upper hemisphere (a Fibonacci set), z >= 0.01.
fn hemisphere(n: usize) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let z = 1.0 - 0.99 * (i as f32 + 0.5) / n as f32;
            let a = i as f32 * 2.399_963;
            let r = (1.0 - z * z).sqrt();
            Vec3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

fn lobe(d: Vec3, axis: Vec3, s: f32, a: [f32; 3], mean: [f32; 3]) -> [f32; 3] {
    let g = (s * (d.dot(axis.normalize()) - 1.0)).exp();
    [0, 1, 2].map(|c| mean[c] + a[c] * g)
}

/// One point at the origin with normal +Z (local = world) and these samples.
fn one_point(samples: &[(Vec3, [f32; 3])]) -> SampleSet {
    let mut b = SampleSetBuilder::new();
    b.push_point(Vec3::ZERO, Vec3::Z);
    for (d, v) in samples {
        b.push_sample(*d, *v);
    }
    b.build().unwrap()
}

fn fit_with(set: &SampleSet, params: SgParams) -> SgField {
    let f = SgFitter::new(params.check().unwrap()).unwrap();
    encode(set, &f, &|_| {}).unwrap().0
}

fn fit(set: &SampleSet, lobes: u32) -> SgField {
    fit_with(set, SgParams::new(lobes, ColorSpace::Rgb))
}

/// The fraction by which the fit's amplitude ridge ([`plf_sg::RIDGE`] per sample) shrinks a
/// lobe of `axis` and sharpness `s` seen at these directions: ridge / (sum (g - mean g)^2 +
/// ridge), amplitudes in units of the point's largest value. The recovery tests allow the
/// bias this predicts, and no more (doubled, plus 2e-3 for the fit's own error).
fn ridge_tolerance(dirs: &[Vec3], axis: Vec3, s: f32, largest: f32, amplitude: f32) -> f32 {
    let g: Vec<f32> = dirs
        .iter()
        .map(|d| (s * (d.dot(axis.normalize()) - 1.0)).exp())
        .collect();
    let mean = g.iter().sum::<f32>() / g.len() as f32;
    let gg: f32 = g.iter().map(|x| (x - mean).powi(2)).sum();
    let ridge = plf_sg::RIDGE as f32 * dirs.len() as f32 * (largest / amplitude).powi(2);
    2.0 * amplitude * ridge / (gg + ridge) + 2e-3
}

fn worst_at_samples(field: &SgField, samples: &[(Vec3, [f32; 3])]) -> f32 {
    samples
        .iter()
        .map(|(d, v)| {
            let c = field.reconstruct_local(0, *d);
            (0..3).map(|k| (c[k] - v[k]).abs()).fold(0.0, f32::max)
        })
        .fold(0.0, f32::max)
}

#[test]
fn a_point_without_samples_is_black_with_no_lobes() {
    let field = fit(&one_point(&[]), 2);
    assert!(field.point(0).lobes.is_empty());
    assert_eq!(field.reconstruct_local(0, Vec3::Z), [0.0; 3]);
}

#[test]
fn one_sample_gives_its_colour_everywhere_and_no_lobe() {
    let field = fit(
        &one_point(&[(Vec3::new(0.3, 0.1, 0.9), [0.2, 0.5, 0.7])]),
        3,
    );
    assert!(field.point(0).lobes.is_empty());
    for d in hemisphere(20) {
        assert_eq!(field.reconstruct_local(0, d), [0.2, 0.5, 0.7]);
    }
}

#[test]
fn a_constant_colour_gets_zero_lobes_in_either_rule() {
    let samples: Vec<_> = hemisphere(80)
        .into_iter()
        .map(|d| (d, [0.25, 0.5, 0.75]))
        .collect();
    for rule in [LobeRule::Fixed, LobeRule::Auto { margin: 0.05 }] {
        let field = fit_with(
            &one_point(&samples),
            SgParams {
                lobes: rule,
                ..SgParams::new(4, ColorSpace::Rgb)
            },
        );
        assert!(field.point(0).lobes.is_empty(), "{rule:?}");
        assert!(worst_at_samples(&field, &samples) <= 4.0 * f32::EPSILON);
    }
}

#[test]
fn lobes_exactly_at_the_pole_and_at_the_horizon_are_recovered() {
    for axis in [Vec3::Z, Vec3::X, Vec3::new(0.0, -1.0, 0.0)] {
        let dirs = hemisphere(200);
        let samples: Vec<_> = dirs
            .iter()
            .map(|&d| (d, lobe(d, axis, 20.0, [0.6, 0.4, 0.2], [0.1, 0.1, 0.1])))
            .collect();
        let field = fit(&one_point(&samples), 1);
        let p = field.point(0);
        assert_eq!(p.lobes.len(), 1, "{axis}");
        let got = Vec3::from_array(p.lobes[0].axis);
        assert!(got.dot(axis) > 0.999, "{axis}: {got}");
        let err = worst_at_samples(&field, &samples);
        let tol = ridge_tolerance(&dirs, axis, 20.0, 0.7, 0.6);
        assert!(err < tol, "{axis}: worst {err}, tolerance {tol}");
    }
}

#[test]
fn sharpness_at_its_cap_neither_overflows_nor_underflows() {
    let cap = 256.0;
    let axis = Vec3::new(0.3, 0.2, 0.93).normalize();
    let samples: Vec<_> = hemisphere(400)
        .into_iter()
        .map(|d| (d, lobe(d, axis, 2.0 * cap, [0.9, 0.9, 0.9], [0.05; 3])))
        .collect();
    let field = fit(&one_point(&samples), 1);
    for l in &field.point(0).lobes {
        assert!(l.sharpness <= cap && l.sharpness > 0.0, "{l:?}");
    }
    // Far from the axis exp(s (d.x - 1)) is about exp(-2 s): clamped, finite, about the mean.
    for d in [-axis, Vec3::X, Vec3::new(-1.0, 0.0, 1e-3).normalize()] {
        let c = field.reconstruct_local(0, d);
        assert!(
            c.iter().all(|v| v.is_finite() && (v - 0.05).abs() < 0.05),
            "{d}: {c:?}"
        );
    }
}

#[test]
fn two_lobes_on_one_highlight_are_merged_or_separated_never_singular() {
    let axis = Vec3::new(-0.2, 0.4, 0.89).normalize();
    let dirs = hemisphere(150);
    let samples: Vec<_> = dirs
        .iter()
        .map(|&d| (d, lobe(d, axis, 12.0, [0.5, 0.3, 0.1], [0.2, 0.2, 0.2])))
        .collect();
    for fit_kind in [SgFit::Greedy, SgFit::Refined] {
        let field = fit_with(
            &one_point(&samples),
            SgParams {
                fit: fit_kind,
                ..SgParams::new(2, ColorSpace::Rgb)
            },
        );
        let p = field.point(0);
        assert!(
            !p.lobes.is_empty() && p.lobes.len() <= 2,
            "{fit_kind:?}: {p:?}"
        );
        if let [a, b] = p.lobes.as_slice() {
            let dot = Vec3::from_array(a.axis).dot(Vec3::from_array(b.axis));
            assert!(
                dot <= 0.9995 || (a.sharpness / b.sharpness - 1.0).abs() >= 0.1,
                "{p:?}"
            );
        }
        let err = worst_at_samples(&field, &samples);
        // The greedy start is a grid of axes and sharpness; only the refinement converges.
        let tol = match fit_kind {
            SgFit::Refined => ridge_tolerance(&dirs, axis, 12.0, 0.7, 0.5),
            SgFit::Greedy => 0.1,
        };
        assert!(err < tol, "{fit_kind:?}: worst {err}, tolerance {tol}");
    }
}

#[test]
fn samples_in_a_narrow_cone_give_no_runaway_lobe() {
    // Thirty samples within 5 degrees of the normal, with a gradient across the cone.
    let samples: Vec<_> = (0..30)
        .map(|i| {
            let a = i as f32 * 2.399_963;
            let r = 0.087 * ((i as f32 + 0.5) / 30.0).sqrt();
            let d = Vec3::new(r * a.cos(), r * a.sin(), 1.0).normalize();
            (d, [0.4 + 2.0 * d.x, 0.5, 0.3 - 1.5 * d.y])
        })
        .collect();
    let field = fit(&one_point(&samples), 2);
    let (lo, hi) = samples
        .iter()
        .flat_map(|(_, v)| *v)
        .fold((f32::MAX, f32::MIN), |(a, b), v| (a.min(v), b.max(v)));
    // Away from the cone the colour stays within the samples' range, widened by their spread.
    let spread = hi - lo;
    for d in hemisphere(100) {
        let c = field.reconstruct_local(0, d);
        for v in c {
            assert!(
                v.is_finite() && v >= lo - spread && v <= hi + spread,
                "{d}: {c:?}"
            );
        }
    }
}

#[test]
fn a_nan_sample_is_an_error_naming_the_point() {
    let mut b = SampleSetBuilder::new();
    b.push_point(Vec3::ZERO, Vec3::Z);
    b.push_sample(Vec3::Z, [0.1; 3]);
    b.push_point(Vec3::X, Vec3::Z);
    b.push_sample(Vec3::Z, [f32::NAN, 0.1, 0.1]);
    let err = b.build().unwrap_err();
    assert!(
        matches!(err, Error::NonFiniteValue { point: 1, .. }),
        "{err}"
    );
}

#[test]
fn yiq_plans_give_the_lobes_luma_only_or_luma_and_chroma() {
    let axis = Vec3::new(0.1, 0.3, 0.95).normalize();
    let samples: Vec<_> = hemisphere(150)
        .into_iter()
        .map(|d| (d, lobe(d, axis, 15.0, [0.6, 0.2, 0.1], [0.2, 0.2, 0.2])))
        .collect();
    let set = one_point(&samples);
    // The paper-style plan: lobes on Y, I and Q mean only, so a coloured highlight is grey.
    let luma = fit_with(&set, SgParams::new(1, ColorSpace::Yiq));
    for l in &luma.point(0).lobes {
        assert_eq!((l.amplitude[1], l.amplitude[2]), (0.0, 0.0));
    }
    let chroma = fit_with(
        &set,
        SgParams {
            plan: "Y:1,I:1,Q:1".parse().unwrap(),
            ..SgParams::new(1, ColorSpace::Yiq)
        },
    );
    let (l, c) = (
        worst_at_samples(&luma, &samples),
        worst_at_samples(&chroma, &samples),
    );
    assert!(l > 2.0 * c, "luma-only lobes {l}, with chroma {c}");
}

proptest! {
    #![proptest_config(ProptestConfig {
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/hard_cases.txt"))),
        ..ProptestConfig::with_cases(24)
    })]

    #[test]
    fn a_single_lobe_is_recovered(
        theta in 0.0f32..1.45, phi in 0.0f32..std::f32::consts::TAU, s in 2.0f32..100.0,
        a in 0.1f32..0.8, m in 0.0f32..0.4,
    ) {
        let axis = Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
        let dirs = hemisphere(300);
        let samples: Vec<_> = dirs
            .iter()
            .map(|&d| (d, lobe(d, axis, s, [a, 0.7 * a, 0.4 * a], [m, m, m])))
            .collect();
        let field = fit(&one_point(&samples), 1);
        let err = worst_at_samples(&field, &samples);
        let tol = ridge_tolerance(&dirs, axis, s, a + m, a);
        prop_assert!(err < tol, "worst {} > {} for {:?}", err, tol, field.point(0));
    }
}

#[test]
fn sharp_lobes_skipped_for_a_whole_block_agree_bit_for_bit_with_the_single_point_path() {
    // Forty points on a sphere, each with a sharp highlight toward its own axis: for most eyes
    // whole blocks of lobes are below the exponential's floor and skipped in the batch.
    let mut b = SampleSetBuilder::new();
    let dirs = hemisphere(120);
    for p in 0..40 {
        let a = p as f32 * 0.7;
        let n = Vec3::new(a.cos() * 0.6, a.sin() * 0.6, 0.53).normalize();
        b.push_point(n * 2.0, n);
        let frame = plf_core::LocalFrame::from_unit_normal(n);
        let axis = Vec3::new(0.3 * a.sin(), 0.2, 0.93).normalize();
        for d in &dirs {
            b.push_sample(
                frame.to_world(*d),
                lobe(*d, axis, 200.0, [0.8, 0.6, 0.4], [0.1; 3]),
            );
        }
    }
    let set = b.build().unwrap();
    let field = fit(&set, 2);
    let cloud = set.points();
    for eye in [
        Vec3::new(9.0, 1.0, 3.0),
        Vec3::new(-4.0, 6.0, 2.0),
        Vec3::new(0.5, 0.2, 9.0),
    ] {
        let mut all = vec![[0.0f32; 3]; cloud.len()];
        field.reconstruct_all(cloud, eye, &mut all).unwrap();
        for (p, c) in all.iter().enumerate() {
            let one = field
                .reconstruct_direction(cloud, p, eye - cloud.positions()[p])
                .unwrap();
            assert_eq!(
                c.map(f32::to_bits),
                one.map(f32::to_bits),
                "point {p}, eye {eye}"
            );
        }
    }
}

#[test]
fn an_adaptive_budget_keeps_the_fewest_lobes_within_the_loss() {
    // A highlight and a faint broad second lobe under noise: the full rule keeps the second
    // (it lowers the error at all), a budget of 2 dB does not (it lowers it by less).
    let axis = Vec3::new(0.3, -0.2, 0.93);
    let dirs = hemisphere(400);
    let samples: Vec<(Vec3, [f32; 3])> = dirs
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            let noise = ((i * 7919) % 101) as f32 / 101.0 - 0.5;
            let v = lobe(d, axis, 40.0, [0.5, 0.4, 0.3], [0.2, 0.25, 0.3]);
            let faint = lobe(d, Vec3::new(-0.6, 0.5, 0.62), 3.0, [0.02; 3], [0.0; 3]);
            (d, [0, 1, 2].map(|c| v[c] + faint[c] + 0.05 * noise))
        })
        .collect();
    let set = one_point(&samples);
    let mut p = SgParams::new(3, ColorSpace::Rgb);
    let full = fit_with(&set, p);
    p.budget = plf_core::Budget::parse("auto:2dB").unwrap();
    let auto = fit_with(&set, p);
    assert_eq!(auto.lobe_counts(), &[1]);
    assert!(full.lobe_counts()[0] >= 2, "{:?}", full.lobe_counts());
    // The single lobe is the highlight.
    let l = auto.point(0).lobes[0];
    let got = Vec3::from(l.axis);
    assert!(got.angle_between(axis.normalize()) < 0.02, "{got}");
    // A constant colour keeps its mean only.
    let flat: Vec<(Vec3, [f32; 3])> = dirs.iter().map(|&d| (d, [0.4, 0.5, 0.6])).collect();
    assert_eq!(fit_with(&one_point(&flat), p).lobe_counts(), &[0]);
}
