//! The SH fits: band-limited reproduction, projection of a basis function, rotation invariance,
//! orders 0, 1 and >= 64, and the horizon.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use plf_color::{ChannelPlan, ColorSpace};
use plf_core::glam::Vec3;
use plf_core::{Fitter, Reconstructor, Representation, SampleSetBuilder, Value3, encode};
use plf_sh::{BandWindow, ShBasis, ShField, ShFit, ShFitter, ShParams, sh_count, sh_index};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;

fn fitter(order: u32, dirs: usize, fit: ShFit) -> ShFitter {
    let mut p = ShParams::paper(order, dirs, ColorSpace::Rgb);
    p.fit = fit;
    ShFitter::new(p.check().unwrap()).unwrap()
}

/// Fit values given per target (upper-hemisphere direction with the target's (u, v)).
fn fit_function(f: &ShFitter, g: impl Fn([f64; 3]) -> f64) -> ShField {
    let targets = plf_core::Resampler::targets(f.sphere());
    let vals: Vec<Value3> = targets
        .iter()
        .map(|&[u, v]| {
            let z = (1.0 - u * u - v * v).max(0.0).sqrt();
            [g([u, v, z]); 3]
        })
        .collect();
    let mut scratch = f.new_scratch();
    let input = plf_core::PointInput {
        resampled: &vals,
        local: &[],
        values: &[],
    };
    let one = f.fit_point(0, &input, &mut scratch).unwrap();
    f.assemble(vec![one]).unwrap()
}

/// An even-in-z band-limited function (only l + m even), as the mirror rule produces.
fn even_coeffs(order: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..sh_count(order))
        .map(|i| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let l = (i as f64).sqrt() as usize;
            let m = i as i64 - (l * l + l) as i64;
            if (l as i64 + m) % 2 == 0 {
                ((s >> 33) as f64 / (1u64 << 31) as f64) - 0.5
            } else {
                0.0
            }
        })
        .collect()
}

fn eval_sum(order: usize, c: &[f64], d: [f64; 3]) -> f64 {
    let mut y = vec![0.0; sh_count(order)];
    ShBasis::<f64>::new(order).recurrence(d, &mut y);
    y.iter().zip(c).map(|(a, b)| a * b).sum()
}

proptest! {
    // Integration tests have no lib.rs for proptest to place its regression file beside, so it
    // is named here, relative to the package root (where cargo runs tests); commit it.
    #![proptest_config(ProptestConfig {
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/fit.txt"))),
        ..ProptestConfig::with_cases(16)
    })]

    /// A band-limited function of order L is reproduced by an undamped least-squares fit of
    /// order L' >= L, to f32 storage precision.
    #[test]
    fn band_limited_function_is_reproduced(l in 0usize..=5, extra in 0usize..=2, seed in any::<u64>()) {
        let c = even_coeffs(l, seed);
        let fit_order = l + extra;
        let f = fitter(fit_order as u32, 642, ShFit::LeastSquares { damping: 0.0 });
        let field = fit_function(&f, |d| eval_sum(l, &c, d));
        let got = field.point_channel(0, 0);
        let scale = c.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-3);
        let tol = 64.0 * f64::from(f32::EPSILON) * scale * (sh_count(fit_order) as f64).sqrt();
        for (i, g) in got.iter().enumerate() {
            let want = c.get(i).copied().unwrap_or(0.0);
            prop_assert!((f64::from(*g) - want).abs() <= tol, "coefficient {}: {} vs {}", i, g, want);
        }
    }
}

#[test]
fn projection_of_a_basis_function_is_its_unit_vector() {
    // Y_i with l + m even is its own mirror image, so the fit of Y_i must be e_i: exactly for
    // least squares; up to the quadrature error of the weights for the projections.
    for (fit, tol) in [
        (ShFit::LeastSquares { damping: 0.0 }, 1e-6),
        // Cell-area weights on 2562 directions: measured worst 5.4e-4 at order 4.
        (ShFit::Quadrature, 2e-3),
        // The paper's equal weights alias Y(2,-2) into Y(4,-4) by 0.027 on 2562 directions of
        // the subdivided icosahedron (its cells vary in area by about 20 %).
        (ShFit::Projection, 3e-2),
    ] {
        let order = 4usize;
        let f = fitter(order as u32, 2562, fit);
        let mut worst = 0.0f64;
        for (l, m) in [
            (0usize, 0i64),
            (1, 1),
            (2, -2),
            (2, 0),
            (3, 1),
            (4, 4),
            (4, -2),
        ] {
            let i = sh_index(l, m);
            let mut e = vec![0.0; sh_count(order)];
            e[i] = 1.0;
            let field = fit_function(&f, |d| eval_sum(order, &e, d));
            for (k, g) in field.point_channel(0, 0).iter().enumerate() {
                let want = if k == i { 1.0 } else { 0.0 };
                worst = worst.max((f64::from(*g) - want).abs());
            }
        }
        println!("{}: worst |fit(Y_i) - e_i| = {worst:.2e}", fit.name());
        assert!(worst <= tol, "{fit:?}: {worst}");
    }
}

#[test]
fn rotating_the_input_about_the_normal_keeps_the_band_energies() {
    let order = 5usize;
    let c = even_coeffs(order, 42);
    let f = fitter(order as u32, 2562, ShFit::LeastSquares { damping: 0.0 });
    let a = fit_function(&f, |d| eval_sum(order, &c, d));
    let t = 0.83f64;
    let rot = |d: [f64; 3]| {
        [
            t.cos() * d[0] - t.sin() * d[1],
            t.sin() * d[0] + t.cos() * d[1],
            d[2],
        ]
    };
    let b = fit_function(&f, |d| eval_sum(order, &c, rot(d)));
    for l in 0..=order {
        let band = |fl: &ShField| {
            fl.point_channel(0, 0)[l * l..(l + 1) * (l + 1)]
                .iter()
                .map(|x| f64::from(*x).powi(2))
                .sum::<f64>()
        };
        assert!(
            (band(&a) - band(&b)).abs() < 1e-5,
            "band {l}: {} vs {}",
            band(&a),
            band(&b)
        );
    }
}

fn smooth_samples() -> plf_core::SampleSet {
    let mut b = SampleSetBuilder::new();
    b.push_point(Vec3::ZERO, Vec3::Z);
    for s in 0..300 {
        let z = 0.02 + 0.98 * (s as f32 + 0.5) / 300.0;
        let a = s as f32 * 2.399_963;
        let r = (1.0 - z * z).sqrt();
        let d = Vec3::new(r * a.cos(), r * a.sin(), z);
        b.push_sample(d, [0.5 + 0.3 * d.x, 0.4 + 0.2 * d.y * d.x, 0.6]);
    }
    b.build().unwrap()
}

#[test]
fn order_0_is_the_mean_and_order_1_is_linear() {
    let set = smooth_samples();
    let f0 = ShFitter::new(ShParams::paper(0, 642, ColorSpace::Rgb).check().unwrap()).unwrap();
    let (field, _) = encode(&set, &f0, &|_| {}).unwrap();
    assert_eq!(field.stride(), 3);
    let a = field.reconstruct_local(0, Vec3::Z);
    let b = field.reconstruct_local(0, Vec3::new(0.8, 0.0, 0.6));
    assert_eq!(a, b, "order 0 does not depend on the direction");
    let f1 = ShFitter::new(ShParams::paper(1, 642, ColorSpace::Rgb).check().unwrap()).unwrap();
    let (field, _) = encode(&set, &f1, &|_| {}).unwrap();
    assert_eq!(field.stride(), 12);
    // Blue is constant: order 1 keeps it constant.
    let c = field.reconstruct_local(0, Vec3::new(0.0, 0.6, 0.8));
    assert!((c[2] - 0.6).abs() < 1e-5, "{c:?}");
}

#[test]
fn high_order_64_fits_and_reconstructs_finite_values() {
    let set = smooth_samples();
    let mut p = ShParams::paper(64, 10242, ColorSpace::Yiq);
    p.fit = ShFit::Quadrature;
    p.window = BandWindow::Lanczos;
    let f = ShFitter::new(p.check().unwrap()).unwrap();
    let (field, _) = encode(&set, &f, &|_| {}).unwrap();
    assert_eq!(field.max_order(), 64);
    assert_eq!(
        field.stride(),
        sh_count(64) + 2,
        "paper YIQ: I and Q at order 0"
    );
    for d in [
        Vec3::Z,
        Vec3::new(0.6, 0.0, 0.8),
        Vec3::new(-0.99, 0.1, 0.05),
    ] {
        let c = field.reconstruct_local(0, d.normalize());
        assert!(c.iter().all(|x| x.is_finite()), "{c:?}");
        // A smooth field stays close to its samples even at order 64 (windowed).
        let want = [
            0.5 + 0.3 * d.normalize().x,
            0.4 + 0.2 * d.normalize().y * d.normalize().x,
            0.6,
        ];
        let y = |v: [f32; 3]| plf_color::rgb_to_yiq(v)[0];
        assert!((y(c) - y(want)).abs() < 0.05, "{c:?} vs {want:?}");
    }
}

#[test]
fn sphere_directions_exactly_on_the_horizon_are_resampled_once() {
    let f = fitter(2, 642, ShFit::Projection);
    let dirs = f.sphere().sampling().directions();
    let on = dirs.iter().filter(|d| d[2] == 0.0).count();
    assert!(on > 0);
    let targets = plf_core::Resampler::targets(f.sphere()).len();
    assert_eq!(
        targets,
        (dirs.len() + on) / 2,
        "mirrored pairs share a target"
    );
}

#[test]
fn parameters_are_checked_by_name() {
    let e = ShParams::paper(300, 642, ColorSpace::Rgb)
        .check()
        .unwrap_err();
    assert!(e.to_string().contains("order"), "{e}");
    let e = ShParams::paper(2, 0, ColorSpace::Rgb).check().unwrap_err();
    assert!(e.to_string().contains("directions"), "{e}");
    let mut p = ShParams::paper(8, 42, ColorSpace::Rgb);
    p.fit = ShFit::LeastSquares { damping: 0.0 };
    let e = p.check().unwrap_err();
    assert!(e.to_string().contains("directions"), "{e}");
    p.fit = ShFit::LeastSquares { damping: -1.0 };
    assert!(p.check().unwrap_err().to_string().contains("damping"));
    let mut p = ShParams::paper(2, 642, ColorSpace::Rgb);
    p.plan = ChannelPlan::rgb(ChannelPlan::UNLIMITED);
    assert!(p.check().is_err(), "SH needs an explicit order");
}

#[test]
fn size_does_not_depend_on_the_resampling_and_grows_as_l_plus_1_squared() {
    let set = smooth_samples();
    let bytes = |l: u32, n: usize| {
        let f = ShFitter::new(ShParams::paper(l, n, ColorSpace::Rgb).check().unwrap()).unwrap();
        encode(&set, &f, &|_| {}).unwrap().0.stored_bytes()
    };
    assert_eq!(bytes(2, 320), bytes(2, 2560));
    // Bytes minus 12 (l + 1)^2 (three channels of f32) is the same fixed overhead for every order.
    let overhead: Vec<u64> = (0..=4u32)
        .map(|l| bytes(l, 320) - 12 * u64::from((l + 1) * (l + 1)))
        .collect();
    assert!(overhead.windows(2).all(|w| w[0] == w[1]), "{overhead:?}");
    assert!(overhead[0] < 64);
}

#[test]
fn rotation_to_another_frame_is_exact() {
    use plf_sh::ShRotation;
    let order = 3usize;
    let c: Vec<f64> = (0..sh_count(order))
        .map(|i| ((i * 37) % 11) as f64 / 11.0 - 0.4)
        .collect();
    // A frame: t, b, n orthonormal.
    let frame = plf_core::LocalFrame::try_new(0, Vec3::new(0.3, -0.5, 0.8)).unwrap();
    let to_local = |d: [f64; 3]| {
        let v = Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32);
        let l = frame.to_local(v);
        [f64::from(l.x), f64::from(l.y), f64::from(l.z)]
    };
    let world = ShRotation::new(order).rotate(&c, to_local);
    for k in 0..50 {
        let d = plf_core::glam::Vec3::new(
            (k as f32 * 0.7).cos(),
            (k as f32 * 1.3).sin(),
            0.3 - k as f32 * 0.01,
        )
        .normalize();
        let dd = [f64::from(d.x), f64::from(d.y), f64::from(d.z)];
        let a = eval_sum(order, &world, dd);
        let b = eval_sum(order, &c, to_local(dd));
        assert!((a - b).abs() < 1e-6, "{a} vs {b}");
    }
}

/// One point at the origin with normal +z and the given (local direction, value) samples.
fn one_point(samples: &[(Vec3, [f32; 3])]) -> plf_core::SampleSet {
    let mut b = SampleSetBuilder::new();
    b.push_point(Vec3::ZERO, Vec3::Z);
    for (d, v) in samples {
        b.push_sample(*d, *v);
    }
    b.build().unwrap()
}

/// The largest distance of any reconstruction over the upper hemisphere (down to the horizon)
/// from the range of the sample values.
fn overshoot(field: &ShField, set: &plf_core::SampleSet) -> f32 {
    let (_, vals) = set.point_samples(0);
    let lo = vals.iter().flatten().fold(f32::MAX, |a, &b| a.min(b));
    let hi = vals.iter().flatten().fold(f32::MIN, |a, &b| a.max(b));
    let mut worst = 0.0f32;
    // The field's own sums below the horizon (a renderer uses the horizon value there, but an
    // exported SH evaluates them as they are), then the reconstruction above it.
    let order = field.max_order();
    let mut y = vec![0.0f64; sh_count(order)];
    for i in 1..=40 {
        let z = -(i as f64) / 40.0;
        for k in 0..48 {
            let a = k as f64 * std::f64::consts::TAU / 48.0;
            let r = (1.0 - z * z).max(0.0).sqrt();
            ShBasis::<f64>::new(order).recurrence([r * a.cos(), r * a.sin(), z], &mut y);
            for c in 0..3 {
                let co = field.point_channel(0, c);
                let x: f64 = co.iter().zip(&y).map(|(a, b)| f64::from(*a) * b).sum();
                worst = worst.max(lo - x as f32).max(x as f32 - hi);
            }
        }
    }
    for i in 0..=40 {
        let z = i as f32 / 40.0;
        for k in 0..48 {
            let a = k as f32 * std::f32::consts::TAU / 48.0;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let d = Vec3::new(r * a.cos(), r * a.sin(), z);
            let c = field.reconstruct_direction(set.points(), 0, d).unwrap();
            for x in c {
                worst = worst.max(lo - x).max(x - hi);
            }
        }
    }
    worst
}

#[test]
fn the_sample_fit_stays_bounded_where_samples_are_sparse_and_at_the_horizon() {
    // CONVENTIONS 10, hard case: six noisy samples in a cap of 20 degrees around the normal, order 6.
    // Least squares on the samples alone has 49 unknowns per channel and six equations: only
    // the damping holds the rest of the sphere, and the fit runs far outside what the cameras
    // saw. The sample fit's prior (the Delaunay interpolant over the upper hemisphere: the hull
    // values carried outward) keeps every direction near the range of the samples, above the
    // horizon and below it.
    let mut samples = Vec::new();
    for k in 0..6 {
        let a = k as f32 * 1.1;
        let t = 0.35 * ((k * 7 % 5) as f32 / 5.0);
        let d = Vec3::new(t * a.cos(), t * a.sin(), 1.0).normalize();
        let v = 0.3 + 0.4 * ((k * 3 % 6) as f32 / 5.0);
        samples.push((d, [v, 1.0 - v, 0.5]));
    }
    let set = one_point(&samples);
    let fit = |fit: ShFit| {
        let f = fitter(6, 642, fit);
        encode(&set, &f, &|_| {}).unwrap().0
    };
    let bounded = overshoot(&fit(ShFit::samples()), &set);
    let ridge_only = overshoot(
        &fit(ShFit::Samples {
            damping: ShFit::DEFAULT_SAMPLE_DAMPING,
            prior: 0.0,
        }),
        &set,
    );
    println!("overshoot: sample fit {bounded}, ridge least squares {ridge_only}");
    // Measured: 0.080 with the default prior, 0.467 without it.
    assert!(
        bounded < 0.12,
        "the sample fit leaves the samples' range by {bounded}"
    );
    assert!(
        ridge_only > 2.0 * bounded,
        "without the prior the fit should run off ({ridge_only} vs {bounded}): the check would not see a blow-up"
    );
}

#[test]
fn the_sample_fit_reproduces_a_band_limited_function_from_enough_samples() {
    // A function of order 2 in the local frame, sampled at 200 upper-hemisphere directions:
    // the data term pins it and one sample's worth of prior moves it by little. (The default
    // damping, tuned on noisy photographs, shrinks band 2 by a few per cent on purpose; a
    // small damping shows the fit itself.)
    let c = [0.5f64, 0.1, 0.2, -0.1, 0.05, 0.0, 0.1, 0.0, -0.05];
    let mut samples = Vec::new();
    for k in 0..200 {
        let z = 0.05 + 0.95 * ((k * 37 % 200) as f64 / 200.0);
        let a = k as f64 * 2.399_963;
        let r = (1.0 - z * z).sqrt();
        let d = [r * a.cos(), r * a.sin(), z];
        let v = eval_sum(2, &c, d) as f32;
        samples.push((Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32), [v, v, v]));
    }
    let set = one_point(&samples);
    let f = fitter(
        2,
        642,
        ShFit::Samples {
            damping: 1e-7,
            prior: ShFit::DEFAULT_PRIOR,
        },
    );
    let (field, _) = encode(&set, &f, &|_| {}).unwrap();
    let mut worst = 0.0f32;
    for (d, v) in &samples {
        let got = field.reconstruct_direction(set.points(), 0, *d).unwrap();
        worst = worst.max((got[0] - v[0]).abs());
    }
    println!("worst error {worst}");
    assert!(worst < 2e-3, "{worst}");
}

#[test]
fn sample_fit_parameters_are_checked_by_name() {
    let check = |fit: ShFit| {
        let mut p = ShParams::paper(3, 320, ColorSpace::Rgb);
        p.fit = fit;
        p.check().map(|_| ()).unwrap_err().to_string()
    };
    let e = check(ShFit::Samples {
        damping: 0.0,
        prior: 0.0,
    });
    assert!(e.contains("damping") && e.contains("prior"), "{e}");
    let e = check(ShFit::Samples {
        damping: 1e-4,
        prior: f64::NAN,
    });
    assert!(e.contains("prior"), "{e}");
    let e = check(ShFit::Samples {
        damping: -1.0,
        prior: 0.1,
    });
    assert!(e.contains("damping"), "{e}");
}

#[test]
fn an_adaptive_budget_keeps_only_the_mean_where_the_colour_does_not_depend_on_the_view() {
    // Eight points of one colour from every side, eight whose colour follows the view.
    let mut b = SampleSetBuilder::new();
    for p in 0..16 {
        b.push_point(Vec3::new(p as f32, 0.0, 0.0), Vec3::Z);
        for k in 0..60 {
            let z = 0.05 + 0.95 * (k as f32 + 0.5) / 60.0;
            let a = k as f32 * 2.399_963;
            let r = (1.0 - z * z).sqrt();
            let d = Vec3::new(r * a.cos(), r * a.sin(), z);
            let c = if p < 8 {
                [0.3, 0.5, 0.7]
            } else {
                [
                    0.4 + 0.3 * d.x,
                    0.5 + 0.2 * d.y * d.x,
                    0.3 + 0.4 * d.z * d.z,
                ]
            };
            b.push_sample(d, c);
        }
    }
    let set = b.build().unwrap();
    let fit = |budget: &str| {
        let mut p = ShParams::paper(4, 642, ColorSpace::Rgb);
        p.fit = ShFit::samples();
        p.budget = plf_core::Budget::parse(budget).unwrap();
        encode(&set, &ShFitter::new(p.check().unwrap()).unwrap(), &|_| {})
            .unwrap()
            .0
    };
    let full = fit("full");
    let auto = fit("auto:0.5dB");
    for p in 0..16 {
        let o = auto.point_order(p);
        if p < 8 {
            assert_eq!(o, 0, "point {p}: a constant colour needs its mean only");
        } else {
            assert!(
                o >= 2,
                "point {p}: a quadratic colour needs order 2, kept {o}"
            );
        }
        assert_eq!(full.point_order(p), 4);
    }
    assert!(
        auto.stored_bytes() * 10 < full.stored_bytes() * 7,
        "{} bytes against {}",
        auto.stored_bytes(),
        full.stored_bytes()
    );
    // Within the allowed loss on the samples themselves.
    let mse = |f: &ShField| {
        let mut e = 0.0f64;
        for p in 0..16 {
            let (dirs, vals) = set.point_samples(p);
            for (d, v) in dirs.iter().zip(vals) {
                let c = f.reconstruct_local(p, *d);
                e += (0..3).map(|k| f64::from(c[k] - v[k]).powi(2)).sum::<f64>();
            }
        }
        e
    };
    assert!(mse(&auto) <= mse(&full) * 10f64.powf(0.05) + 1e-9);
    // The budget is stored and read back with the orders.
    let bytes = postcard::to_allocvec(&auto).unwrap();
    let back: ShField = postcard::from_bytes(&bytes).unwrap();
    assert_eq!(back, auto);
    assert!(
        auto.describe().contains("budget=auto:0.5dB"),
        "{}",
        auto.describe()
    );
    let hist: f64 = auto.channel_summary()[0]
        .figures
        .iter()
        .filter(|(n, _)| n.starts_with("points_at_order_"))
        .map(|(_, v)| v)
        .sum();
    assert_eq!(hist, 16.0);
}
