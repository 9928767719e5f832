//! The SVD field end to end through the shared encode pipeline.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use plf_color::{ChannelPlan, ColorSpace};
use plf_core::glam::Vec3;
use plf_core::{Reconstructor, Representation, SampleSet, SampleSetBuilder, encode};
use plf_svd::{Lookup, SvdField, SvdFitter, SvdParams, Truncation, cell_centre};

fn samples(colour: impl Fn(Vec3) -> [f32; 3]) -> SampleSet {
    // Three points with different normals, 200 view directions on the upper hemisphere of each.
    let mut b = SampleSetBuilder::new();
    for (p, n) in [
        (Vec3::ZERO, Vec3::Z),
        (Vec3::X, Vec3::new(0.3, -0.5, 0.8)),
        (Vec3::Y, Vec3::new(0.0, 0.0, -1.0)),
    ] {
        b.push_point(p, n);
        let frame = plf_core::LocalFrame::try_new(0, n).unwrap();
        for s in 0..200 {
            let z = 0.05 + 0.95 * (s as f32 + 0.5) / 200.0;
            let a = s as f32 * 2.399_963;
            let r = (1.0 - z * z).sqrt();
            let local = Vec3::new(r * a.cos(), r * a.sin(), z);
            b.push_sample(frame.to_world(local), colour(local));
        }
    }
    b.build().unwrap()
}

fn fit(set: &SampleSet, p: SvdParams) -> SvdField {
    let f = SvdFitter::new(p.check().unwrap()).unwrap();
    encode(set, &f, &|_| {}).unwrap().0
}

#[test]
fn constant_colour_gives_rank_zero_and_the_colour_everywhere() {
    let set = samples(|_| [0.2, 0.4, 0.6]);
    for space in [ColorSpace::Rgb, ColorSpace::Yiq] {
        let field = fit(&set, SvdParams::paper(20, 20, 10.0, space));
        assert!(field.ranks().iter().all(|r| *r == [0, 0, 0]));
        for p in 0..3 {
            let c = field.reconstruct_local(p, Vec3::new(0.3, 0.2, 0.93));
            for (x, y) in c.iter().zip([0.2, 0.4, 0.6]) {
                assert!((x - y).abs() < 1e-6, "{space}: {c:?}");
            }
        }
    }
}

#[test]
fn paper_yiq_keeps_the_mean_only_for_i_and_q() {
    let set = samples(|l| [l.x * 0.5 + 0.5, l.y * 0.5 + 0.5, l.z]);
    let field = fit(&set, SvdParams::paper(30, 30, 10.0, ColorSpace::Yiq));
    assert!(
        field
            .ranks()
            .iter()
            .all(|r| r[0] > 0 && r[1] == 0 && r[2] == 0)
    );
    let rgb = fit(&set, SvdParams::paper(30, 30, 10.0, ColorSpace::Rgb));
    assert!(field.stored_bytes() < rgb.stored_bytes());
}

#[test]
fn full_rank_nearest_lookup_returns_the_resampled_grid() {
    // An affine function of (u, v) is reproduced exactly by the interpolant inside the hull and
    // by the full-rank SVD at every cell; check at the cell centres inside the hull.
    let f = |l: Vec3| {
        [
            0.5 + 0.3 * l.x,
            0.5 - 0.2 * l.y,
            0.1 + 0.1 * l.x + 0.2 * l.y,
        ]
    };
    let set = samples(f);
    let mut p = SvdParams::paper(10, 10, 0.0, ColorSpace::Rgb);
    p.truncation = Truncation::Threshold { tau: 0.0 };
    let field = fit(&set, p);
    for i in 0..10 {
        for j in 0..10 {
            let (u, v) = (cell_centre(j, 10) as f32, cell_centre(i, 10) as f32);
            if u * u + v * v > 0.8 {
                continue;
            }
            let local = Vec3::new(u, v, (1.0 - u * u - v * v).sqrt());
            let got = field.reconstruct_local(0, local);
            let want = f(local);
            for (x, y) in got.iter().zip(want) {
                assert!((x - y).abs() < 1e-5, "cell ({i},{j}): {got:?} vs {want:?}");
            }
        }
    }
}

#[test]
fn bilinear_is_an_option_and_agrees_with_nearest_at_cell_centres() {
    let set = samples(|l| [l.x * l.x, l.y, 0.3]);
    let mut p = SvdParams::paper(16, 16, 10.0, ColorSpace::Rgb);
    assert_eq!(p.lookup, Lookup::Nearest, "nearest is the default");
    p.lookup = Lookup::Bilinear;
    let bil = fit(&set, p);
    let mut near = bil.clone();
    near.set_lookup(Lookup::Nearest);
    let (u, v) = (cell_centre(9, 16) as f32, cell_centre(5, 16) as f32);
    let l = Vec3::new(u, v, (1.0 - u * u - v * v).sqrt());
    let a = bil.reconstruct_local(0, l);
    let b = near.reconstruct_local(0, l);
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6));
    // Between centres bilinear is continuous where nearest jumps.
    let x0 = cell_centre(8, 16) as f32 + 0.0625 - 1e-4;
    let x1 = x0 + 2e-4;
    let at = |fld: &SvdField, x: f32| fld.reconstruct_local(0, Vec3::new(x, v, 0.5))[0];
    assert!((at(&bil, x0) - at(&bil, x1)).abs() < 1e-3);
}

#[test]
fn stored_bytes_count_every_stored_number() {
    let set = samples(|l| [l.x, l.y * l.x, l.z]);
    let field = fit(&set, SvdParams::paper(20, 30, 20.0, ColorSpace::Rgb));
    let floats: usize = field
        .ranks()
        .iter()
        .map(|r| r.iter().map(|&k| (20 + 30) * k as usize).sum::<usize>())
        .sum();
    // Exactly the payload's encoding...
    let encoded = postcard::to_allocvec::<dyn Representation>(&field).unwrap();
    assert_eq!(field.stored_bytes(), encoded.len() as u64);
    // ...which holds every float at 4 bytes, 3 means per point, and small varint overheads
    // (ranks, lengths, parameters).
    let numbers = 4 * (floats as u64 + 3 * 3);
    assert!(
        field.stored_bytes() >= numbers,
        "{} < {numbers}",
        field.stored_bytes()
    );
    assert!(
        field.stored_bytes() <= numbers + 3 * 3 + 64,
        "{} vs {numbers}",
        field.stored_bytes()
    );
}

#[test]
fn size_grows_with_the_grid_and_falls_with_the_threshold() {
    let set = samples(|l| [l.x.powi(3), (4.0 * l.y).sin(), l.z.powi(8)]);
    let bytes = |m, t| fit(&set, SvdParams::paper(m, m, t, ColorSpace::Rgb)).stored_bytes();
    assert!(bytes(20, 10.0) < bytes(40, 10.0));
    assert!(bytes(30, 10.0) >= bytes(30, 20.0));
    assert!(bytes(30, 20.0) >= bytes(30, 30.0));
}

#[test]
fn threshold_outside_0_to_100_percent_names_tau() {
    let err = SvdParams::paper(20, 20, -1.0, ColorSpace::Rgb)
        .check()
        .unwrap_err();
    assert!(err.to_string().contains("tau"), "{err}");
    let mut p = SvdParams::paper(20, 20, 10.0, ColorSpace::Rgb);
    p.truncation = Truncation::Threshold { tau: f64::NAN };
    assert!(p.check().is_err());
}

#[test]
fn k_max_and_plan_budgets_cap_the_rank() {
    let set = samples(|l| [l.x.powi(3), (4.0 * l.y).sin(), (3.0 * l.x * l.y).cos()]);
    let mut p = SvdParams::paper(20, 20, 0.0, ColorSpace::Rgb);
    p.k_max = Some(2);
    p.plan = ChannelPlan::new(ColorSpace::Rgb, [ChannelPlan::UNLIMITED, 1, 0]);
    let field = fit(&set, p);
    for r in field.ranks() {
        assert!(r[0] <= 2 && r[1] <= 1 && r[2] == 0, "{r:?}");
    }
}

#[test]
fn an_adaptive_budget_drops_the_ranks_a_point_does_not_need() {
    // R: a rank-1 function of the view (separable), G: constant, B: rank 2 at least.
    let set = samples(|d| {
        [
            0.5 + 0.4 * d.x * d.y,
            0.6,
            0.3 + 0.3 * d.x * d.x + 0.2 * d.y,
        ]
    });
    let mut p = SvdParams::paper(16, 16, 1.0, ColorSpace::Rgb);
    let full = fit(&set, p);
    p.budget = plf_core::Budget::parse("auto:0.5dB").unwrap();
    let auto = fit(&set, p);
    for (f, a) in full.ranks().iter().zip(auto.ranks()) {
        for c in 0..3 {
            assert!(a[c] <= f[c], "ranks {a:?} above {f:?}");
        }
        assert_eq!(a[1], 0, "a constant channel keeps its mean only");
        assert!(a[0] >= 1 && a[2] >= 1, "{a:?}");
    }
    let (sum_full, sum_auto) = (
        full.ranks()
            .iter()
            .flatten()
            .map(|&r| u32::from(r))
            .sum::<u32>(),
        auto.ranks()
            .iter()
            .flatten()
            .map(|&r| u32::from(r))
            .sum::<u32>(),
    );
    assert!(
        sum_auto < sum_full,
        "{sum_auto} triplets against {sum_full}"
    );
    assert!(auto.stored_bytes() < full.stored_bytes());
    // Within the loss on the samples (each channel's error within 0.5 dB of the full rank's).
    let err = |f: &SvdField| {
        let mut e = 0.0f64;
        for p in 0..set.point_count() {
            let (dirs, vals) = set.point_samples(p);
            for (d, v) in dirs.iter().zip(vals) {
                let c = f.reconstruct_direction(set.points(), p, *d).unwrap();
                e += (0..3).map(|k| f64::from(c[k] - v[k]).powi(2)).sum::<f64>();
            }
        }
        e
    };
    assert!(
        err(&auto) <= err(&full) * 10f64.powf(0.05) + 1e-9,
        "{} vs {}",
        err(&auto),
        err(&full)
    );
    let parse = plf_svd::parse_spec("svd:16x16:1%", &"budget=auto:x".parse().unwrap());
    assert!(parse.unwrap_err().to_string().contains("budget"));
}
