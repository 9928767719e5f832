//! Tests: the truncated SVD against its mathematical properties, faer-style: seeded random matrices
//! from 1 x 1 to 64 x 64, tall and wide, plus zero, constant, rank one and magnitude extremes.

use crate::truncated::keep_count;
use crate::{SvdWorkspace, TruncatedSvd, Truncation};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;

/// SplitMix64: a seeded generator for test matrices (ten lines, no crate needed).
struct SplitMix(u64);
impl SplitMix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

fn random(m: usize, n: usize, seed: u64) -> Vec<f64> {
    let mut r = SplitMix(seed);
    (0..m * n).map(|_| r.next()).collect()
}

fn fit(a: &[f64], m: usize, n: usize, t: Truncation) -> TruncatedSvd {
    let mut ws = SvdWorkspace::new(m, n);
    TruncatedSvd::fit(a, m, n, t, usize::MAX, &mut ws)
}

fn frob_err(a: &[f64], f: &TruncatedSvd) -> f64 {
    let mut e = 0.0;
    for i in 0..f.rows {
        for j in 0..f.cols {
            let d = a[i * f.cols + j] - f.value(i, j);
            e += d * d;
        }
    }
    e.sqrt()
}

fn frob(a: &[f64]) -> f64 {
    a.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// faer's test tolerance, eps * sqrt(8 max(m, n)), relative to the matrix norm.
fn tol(m: usize, n: usize, scale: f64) -> f64 {
    f64::EPSILON * (8.0 * m.max(n) as f64).sqrt() * scale * 16.0
}

const ALL: Truncation = Truncation::Threshold { tau: 0.0 };

#[test]
fn full_rank_reproduces_the_grid_tall_wide_and_square() {
    let shapes = [
        (1, 1),
        (1, 7),
        (7, 1),
        (2, 2),
        (3, 5),
        (5, 3),
        (20, 20),
        (40, 40),
        (17, 64),
        (64, 17),
        (60, 60),
    ];
    for (s, &(m, n)) in shapes.iter().enumerate() {
        let a = random(m, n, s as u64 + 1);
        let f = fit(&a, m, n, ALL);
        let err = frob_err(&a, &f);
        assert!(err <= tol(m, n, frob(&a)), "{m}x{n}: error {err:e}");
        assert!(
            f.singular_values.windows(2).all(|w| w[0] >= w[1]),
            "descending"
        );
        if m > 1 && n > 1 {
            // Mean removal lowers the rank by at most one.
            assert!(f.k + 1 >= m.min(n), "{m}x{n}: k = {}", f.k);
        }
    }
}

#[test]
fn singular_vectors_are_orthonormal() {
    let (m, n) = (30, 20);
    let a = random(m, n, 99);
    let f = fit(&a, m, n, ALL);
    let k = f.k;
    for r in 0..k {
        for q in 0..k {
            let d: f64 = (0..m).map(|i| f.u[i * k + r] * f.u[i * k + q]).sum();
            let want = if r == q { 1.0 } else { 0.0 };
            assert!((d - want).abs() < 1e-12, "U^T U [{r},{q}] = {d}");
        }
    }
}

proptest! {
    // Integration tests have no lib.rs for proptest to place its regression file beside, so it
    // is named here, relative to the package root (where cargo runs tests); commit it.
    #![proptest_config(ProptestConfig {
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/truncated_svd.txt"))),
        ..ProptestConfig::with_cases(48)
    })]

    /// Eckart-Young: the Frobenius error of the rank-k truncation is the norm of the dropped
    /// singular values.
    #[test]
    fn truncation_error_is_the_dropped_singular_values(
        m in 1usize..24, n in 1usize..24, seed in any::<u64>(), tau in 0.0f64..=1.0,
    ) {
        let a = random(m, n, seed);
        let f = fit(&a, m, n, Truncation::Threshold { tau });
        let err = frob_err(&a, &f);
        let want = f.dropped_norm();
        prop_assert!((err - want).abs() <= tol(m, n, frob(&a)), "{err:e} vs {want:e}");
        // And the rule itself: every kept value passes the threshold.
        if let Some(&s1) = f.singular_values.first() {
            for s in &f.singular_values[..f.k] {
                prop_assert!(*s >= tau * s1 * (1.0 - 1e-12));
            }
        }
    }

    #[test]
    fn fixed_k_keeps_exactly_k_when_available(m in 2usize..16, n in 2usize..16, seed in any::<u64>(), k in 0u32..20) {
        let a = random(m, n, seed);
        let f = fit(&a, m, n, Truncation::Fixed { k });
        let nonzero = keep_count(&f.singular_values, f.noise_floor, ALL);
        prop_assert_eq!(f.k, (k as usize).min(nonzero));
    }
}

#[test]
fn rank_one_fields_give_k_1() {
    let (m, n) = (20, 30);
    let mut r = SplitMix(5);
    let a: Vec<f64> = (0..m).map(|_| r.next()).collect();
    let b: Vec<f64> = (0..n).map(|_| r.next()).collect();
    // Zero-mean factors, so the outer product minus its mean stays rank one.
    let ma = a.iter().sum::<f64>() / m as f64;
    let grid: Vec<f64> = (0..m * n)
        .map(|x| 3.0 + (a[x / n] - ma) * b[x % n])
        .collect();
    let f = fit(&grid, m, n, ALL);
    assert_eq!(f.k, 1, "sigma = {:?}", &f.singular_values[..3]);
    assert!(frob_err(&grid, &f) <= tol(m, n, frob(&grid)));
}

#[test]
fn threshold_0_percent_keeps_every_nonzero_singular_value() {
    // A rank-3 zero-mean matrix: exactly three numerically non-zero singular values.
    let (m, n) = (12, 10);
    let mut g = vec![0.0; m * n];
    for r in 0..3 {
        let a = random(m, 1, 10 + r);
        let b = random(1, n, 20 + r);
        let mb = b.iter().sum::<f64>() / n as f64;
        for i in 0..m {
            for j in 0..n {
                g[i * n + j] += a[i] * (b[j] - mb);
            }
        }
    }
    let f = fit(&g, m, n, Truncation::Threshold { tau: 0.0 });
    assert_eq!(f.k, 3, "sigma = {:?}", f.singular_values);
}

#[test]
fn threshold_100_percent_keeps_only_sigma_1_and_ties() {
    let a = random(8, 8, 3);
    assert_eq!(fit(&a, 8, 8, Truncation::Threshold { tau: 1.0 }).k, 1);
    // [[1, 0], [0, -1]] has mean 0 and singular values 1, 1: a tie, both kept.
    let tie = [1.0, 0.0, 0.0, -1.0];
    let f = fit(&tie, 2, 2, Truncation::Threshold { tau: 1.0 });
    assert_eq!(f.k, 2, "{:?}", f.singular_values);
}

#[test]
fn constant_colour_is_a_zero_matrix_after_the_mean() {
    let f = fit(&[0.75; 40 * 40], 40, 40, Truncation::Threshold { tau: 0.1 });
    assert_eq!(f.k, 0);
    assert_eq!(f.mean, 0.75);
    assert_eq!(f.value(13, 7), 0.75);
}

#[test]
fn zero_matrix_has_sigma_1_zero_and_k_0() {
    let f = fit(&[0.0; 6], 2, 3, ALL);
    assert_eq!((f.k, f.mean), (0, 0.0));
    assert!(f.singular_values.iter().all(|&s| s == 0.0));
}

#[test]
fn grid_1x1_keeps_the_mean_only() {
    let f = fit(&[0.4], 1, 1, ALL);
    assert_eq!(f.k, 0);
    assert_eq!(f.value(0, 0), 0.4);
}

#[test]
fn tiny_and_huge_magnitudes_keep_relative_accuracy() {
    for scale in [1e-30, 1e30, 1e-300, 1e300] {
        let a: Vec<f64> = random(9, 11, 7).iter().map(|x| x * scale).collect();
        let f = fit(&a, 9, 11, ALL);
        assert!(f.singular_values.iter().all(|s| s.is_finite()));
        // Compare in units of the scale, so squares neither underflow nor overflow.
        let mut err = 0.0f64;
        for i in 0..9 {
            for j in 0..11 {
                err = err.max((a[i * 11 + j] / scale - f.value(i, j) / scale).abs());
            }
        }
        assert!(err <= tol(9, 11, 11.0), "scale {scale:e}: {err:e}");
        let s1 = f.singular_values[0] / scale;
        let s1_unit = fit(&random(9, 11, 7), 9, 11, ALL).singular_values[0];
        assert!(
            (s1 - s1_unit).abs() <= 1e-12 * s1_unit,
            "sigma_1 scales linearly"
        );
        let unit = fit(&random(9, 11, 7), 9, 11, ALL);
        assert_eq!(f.k, unit.k, "rank does not depend on scale");
    }
}

#[test]
fn grids_below_the_noise_floor_skip_the_decomposition_and_keep_the_mean() {
    // A constant grid plus interpolation-sized wiggles (1e-15): rank zero without calling the
    // SVD, exactly as the SVD would conclude; a wiggle well above the floor is still fitted.
    let (m, n) = (40usize, 40usize);
    let mut r = SplitMix(11);
    let wiggly: Vec<f64> = (0..m * n).map(|_| 0.7 + 1e-15 * r.next()).collect();
    let f = fit(&wiggly, m, n, Truncation::Threshold { tau: 0.0 });
    assert_eq!(f.k, 0);
    assert!(f.singular_values.is_empty() && !f.fallback);
    assert!((f.mean - 0.7).abs() <= 4.0 * f64::EPSILON);
    // What the decomposition would have said: every singular value at or below the floor.
    let centred = faer::Mat::from_fn(m, n, |i, j| wiggly[i * n + j] - f.mean);
    let sigma = centred.singular_values().unwrap();
    assert!(
        sigma.iter().all(|&s| s <= f.noise_floor),
        "sigma_1 {:e} vs floor {:e}",
        sigma[0],
        f.noise_floor
    );
    let bumped: Vec<f64> = wiggly
        .iter()
        .enumerate()
        .map(|(i, &x)| if i == 17 { x + 1e-9 } else { x })
        .collect();
    // One cell 1e-9 higher: after the mean, a spike and a constant offset of -1e-9 / 1600,
    // both far above the floor (rank 2); the wiggles stay below it.
    assert_eq!(fit(&bumped, m, n, Truncation::Threshold { tau: 0.0 }).k, 2);
}

#[test]
fn the_mean_of_a_constant_grid_is_exact_so_it_is_rank_zero() {
    // A plain sum of 1,600 copies of 0.7 drifts by 2e-14 relative, enough to look like a
    // rank-1 matrix above the noise floor; the compensated mean does not.
    for v in [0.7f64, 1.0 / 3.0, 1e-30, 12345.678] {
        let f = fit(&vec![v; 1600], 40, 40, Truncation::Threshold { tau: 0.0 });
        assert_eq!(f.k, 0, "{v}");
        assert!(
            (f.mean - v).abs() <= f64::EPSILON * v,
            "{v}: mean {}",
            f.mean
        );
    }
}
