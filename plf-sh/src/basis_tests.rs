//! Tests: the real SH basis against independent formulas, to order 128: closed forms for l <= 4, an
//! independent slow evaluation (trigonometric angles, unnormalised Legendre recurrence with
//! exponent tracking, log-factorial normalisation), orthonormality by a Gauss-Legendre x uniform
//! quadrature exact to the order tested, and stability a hair from the poles.

use crate::basis::{COLUMN_MAX_ORDER, closed_form};
use crate::rotate::gauss_legendre;
use crate::{ShBasis, eval_basis, eval_basis_batch, sh_count, sh_index};
use proptest::prelude::*;
use proptest::test_runner::FileFailurePersistence;

const PI: f64 = std::f64::consts::PI;

fn unit(z: f64, phi: f64) -> [f64; 3] {
    let r = (1.0 - z * z).max(0.0).sqrt();
    [r * phi.cos(), r * phi.sin(), z]
}

/// ln k! by summation.
fn ln_fact(k: usize) -> f64 {
    (2..=k).map(|i| (i as f64).ln()).sum()
}

/// Independent evaluation of every real SH of order `order` at `d`.
fn slow(order: usize, d: [f64; 3]) -> Vec<f64> {
    let z = d[2].clamp(-1.0, 1.0);
    let sin_t = (d[0] * d[0] + d[1] * d[1]).sqrt();
    let phi = d[1].atan2(d[0]);
    let mut out = vec![0.0; sh_count(order)];
    for m in 0..=order {
        // P_m^m = (2m-1)!! sin^m(theta) = exp(e) * p, carried with an exponent e.
        let mut e = ln_fact(2 * m) - (m as f64) * 2f64.ln() - ln_fact(m); // ln (2m-1)!!
        let mut sign = 1.0;
        if m > 0 {
            if sin_t == 0.0 {
                continue; // every m > 0 function vanishes on the axis
            }
            e += m as f64 * sin_t.ln();
        }
        let (mut p_prev, mut p) = (0.0f64, 1.0f64); // P_{l-1}, P_l relative to exp(e)
        for l in m..=order {
            if l > m {
                let next =
                    ((2 * l - 1) as f64 * z * p - (l + m - 1) as f64 * p_prev) / (l - m) as f64;
                p_prev = p;
                p = next;
            }
            if p.abs() > 1e150 {
                p /= 1e150;
                p_prev /= 1e150;
                e += 150.0 * 10f64.ln();
            }
            let ln_n = 0.5
                * (((2 * l + 1) as f64).ln() - (4.0 * PI).ln() + ln_fact(l - m) - ln_fact(l + m));
            sign = p.signum();
            let mag = (ln_n + e + p.abs().ln()).exp();
            let v = sign * mag;
            if m == 0 {
                out[sh_index(l, 0)] = v;
            } else {
                let s2 = std::f64::consts::SQRT_2;
                out[sh_index(l, m as i64)] = s2 * v * (m as f64 * phi).cos();
                out[sh_index(l, -(m as i64))] = s2 * v * (m as f64 * phi).sin();
            }
        }
        let _ = sign;
    }
    out
}

fn eval(order: usize, d: [f64; 3]) -> Vec<f64> {
    let mut out = vec![0.0; sh_count(order)];
    ShBasis::<f64>::new(order).recurrence(d, &mut out);
    out
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn design_convention_values() {
    let d = [0.36, 0.48, 0.8];
    let y = eval(2, d);
    let c1 = (3.0 / (4.0 * PI)).sqrt();
    assert!((y[0] - 0.5 / PI.sqrt()).abs() < 1e-16);
    assert!((y[1] - c1 * d[1]).abs() < 1e-15, "Y1,-1 = c y");
    assert!((y[2] - c1 * d[2]).abs() < 1e-15, "Y1,0 = c z");
    assert!((y[3] - c1 * d[0]).abs() < 1e-15, "Y1,1 = c x");
    assert!(
        (y[4] - 0.5 * (15.0 / PI).sqrt() * d[0] * d[1]).abs() < 1e-15,
        "Y2,-2"
    );
    assert!(
        (y[8] - 0.25 * (15.0 / PI).sqrt() * (d[0] * d[0] - d[1] * d[1])).abs() < 1e-15,
        "Y2,2"
    );
    assert_eq!(sh_index(3, -3), 9);
    assert_eq!(sh_index(3, 3), 15);
}

proptest! {
    // The regression file is named here, relative to the package root (where cargo runs
    // tests), where it has always been; commit it.
    #![proptest_config(ProptestConfig {
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct("proptest-regressions/basis.txt"))),
        ..ProptestConfig::with_cases(256)
    })]

    #[test]
    fn closed_forms_match_the_recurrence(z in -1.0f64..=1.0, phi in 0.0f64..6.3) {
        let d = unit(z, phi);
        for order in 0..=4 {
            let mut c = vec![0.0; sh_count(order)];
            closed_form(order, d, &mut c);
            let r = eval(order, d);
            prop_assert!(max_abs_diff(&c, &r) < 1e-14, "order {}: {:?} vs {:?}", order, c, r);
        }
    }

    /// The paired byte kernel's weights, the closed forms in f32 times 2^15 rounded to
    /// integers, fit 16-bit integers for every unit direction up to the order it takes
    /// (`quant::PAIRED_MAX_ORDER`); and the closed forms with that factor in their leading
    /// constants are the plain ones times it, bit for bit.
    #[test]
    fn paired_weights_fit_sixteen_bits_for_every_unit_direction(z in -1.0f64..=1.0, phi in 0.0f64..6.3) {
        let d = unit(z, phi).map(|c| c as f32);
        let order = crate::quant::PAIRED_MAX_ORDER;
        let (mut plain, mut folded) = (vec![0.0f32; sh_count(order)], vec![0.0f32; sh_count(order)]);
        closed_form(order, d, &mut plain);
        crate::basis::closed_form_scaled(order, d, &mut folded, f64::from(crate::quant::PAIR_WEIGHT_SCALE));
        for (j, (&y, &w)) in plain.iter().zip(&folded).enumerate() {
            let scaled = y * crate::quant::PAIR_WEIGHT_SCALE;
            prop_assert!(
                scaled.to_bits() == w.to_bits() || (scaled.abs() < 0.5 && w.abs() < 0.5),
                "basis {}: {} times 2^15 is {}, folded {}", j, y, scaled, w
            );
            let weight = w.round_ties_even();
            prop_assert!(weight.abs() <= f32::from(i16::MAX), "basis {}: weight {}", j, weight);
        }
    }

    #[test]
    fn recurrence_matches_the_independent_evaluation_to_order_32(z in -1.0f64..=1.0, phi in 0.0f64..6.3) {
        let d = unit(z, phi);
        let err = max_abs_diff(&eval(32, d), &slow(32, d));
        prop_assert!(err < 1e-12, "max error {:e}", err);
    }

    #[test]
    fn f32_agrees_with_f64(z in -1.0f64..=1.0, phi in 0.0f64..6.3) {
        let d = unit(z, phi);
        let mut a = vec![0.0f32; sh_count(32)];
        ShBasis::<f32>::new(32).eval(d.map(|c| c as f32), &mut a);
        let b = eval(32, d);
        // Rounding in f32 grows about linearly with the order along the recurrence.
        for (x, y) in a.iter().zip(&b) {
            let tol = 8.0 * f64::from(f32::EPSILON) * 32.0 * y.abs().max(1.0);
            prop_assert!((f64::from(*x) - y).abs() < tol, "{} vs {}", x, y);
        }
    }
}

#[test]
fn both_recurrence_layouts_match_around_the_switch_order() {
    // Orders up to COLUMN_MAX_ORDER run column by column, higher ones band by band.
    for order in 5..=COLUMN_MAX_ORDER + 4 {
        for i in 0..20 {
            let d = unit(-0.95 + 0.1 * i as f64, 1.3 * i as f64);
            let err = max_abs_diff(&eval(order, d), &slow(order, d));
            assert!(err < 1e-13, "order {order}: {err:e}");
        }
    }
}

#[test]
fn order_128_matches_the_independent_evaluation() {
    let mut worst = 0.0f64;
    for i in 0..200 {
        let z = -1.0 + (2.0 * i as f64 + 1.0) / 200.0;
        let d = unit(z, 0.7 + 2.3 * i as f64);
        worst = worst.max(max_abs_diff(&eval(128, d), &slow(128, d)));
    }
    println!("order 128: max |recurrence - independent| = {worst:e}");
    assert!(worst < 1e-10, "order 128 max error {worst:e}");
}

#[test]
fn stable_a_hair_from_the_poles() {
    for eps in [1e-300f64, 1e-150, 1e-30, 1e-12, 1e-6] {
        for sz in [1.0f64, -1.0] {
            let d = [eps, eps * 0.5, sz * (1.0 - 1.25 * eps * eps).sqrt()];
            let y = eval(128, d);
            assert!(y.iter().all(|v| v.is_finite()), "eps {eps:e}");
            let pole = eval(128, [0.0, 0.0, sz]);
            // Near the pole only m = 0 survives, and it is continuous.
            let err = max_abs_diff(&y, &pole);
            assert!(err < 1e-9 + 1e3 * eps, "eps {eps:e}: {err:e}");
            let s = slow(128, d);
            assert!(max_abs_diff(&y, &s) < 1e-10, "eps {eps:e}");
        }
    }
    // Exactly at the poles: m = 0 values are sqrt((2l+1)/(4 pi)) (+-1)^l, all others zero.
    let y = eval(64, [0.0, 0.0, -1.0]);
    for l in 0..=64usize {
        let want = ((2 * l + 1) as f64 / (4.0 * PI)).sqrt() * if l % 2 == 0 { 1.0 } else { -1.0 };
        assert!((y[sh_index(l, 0)] - want).abs() < 1e-12 * want.abs());
    }
}

/// A product rule exact for polynomials of degree 2 * order on the sphere.
fn sphere_quadrature(order: usize) -> Vec<([f64; 3], f64)> {
    let (zs, wz) = gauss_legendre(order + 1);
    let nphi = 2 * order + 2;
    let mut q = Vec::new();
    for (z, w) in zs.iter().zip(&wz) {
        for j in 0..nphi {
            let phi = 2.0 * PI * (j as f64 + 0.5) / nphi as f64;
            q.push((unit(*z, phi), w * 2.0 * PI / nphi as f64));
        }
    }
    q
}

#[test]
fn orthonormal_by_exact_quadrature_to_order_16() {
    let order = 16;
    let n = sh_count(order);
    let mut gram = vec![0.0; n * n];
    for (d, w) in sphere_quadrature(order) {
        let y = eval(order, d);
        for i in 0..n {
            for j in 0..n {
                gram[i * n + j] += w * y[i] * y[j];
            }
        }
    }
    for i in 0..n {
        for j in 0..n {
            let want = if i == j { 1.0 } else { 0.0 };
            assert!(
                (gram[i * n + j] - want).abs() < 1e-12,
                "<{i},{j}> = {}",
                gram[i * n + j]
            );
        }
    }
}

#[test]
fn orthonormal_to_order_128_norms_and_legendre_columns() {
    let order = 128;
    let n = sh_count(order);
    let (zs, wz) = gauss_legendre(order + 1);
    // Every function's norm: the phi integral of cos^2 or sin^2 (m > 0) is exact on 2L + 2
    // uniform angles, so accumulate the full 2-D rule for the diagonal.
    let mut norms = vec![0.0; n];
    let nphi = 2 * order + 2;
    let basis = ShBasis::<f64>::new(order);
    let mut y = vec![0.0; n];
    for (z, w) in zs.iter().zip(&wz) {
        for j in 0..nphi {
            let phi = 2.0 * PI * (j as f64 + 0.5) / nphi as f64;
            basis.recurrence(unit(*z, phi), &mut y);
            let wq = w * 2.0 * PI / nphi as f64;
            for (acc, v) in norms.iter_mut().zip(&y) {
                *acc += wq * v * v;
            }
        }
    }
    let worst_norm = norms.iter().map(|v| (v - 1.0).abs()).fold(0.0, f64::max);
    assert!(worst_norm < 1e-11, "worst |norm - 1| = {worst_norm:e}");
    // Functions of different m are orthogonal through the exact phi rule; within one m, the
    // Legendre factors of different l must be orthogonal in z. Check every such pair at phi = 0.
    let mut worst = 0.0f64;
    for m in (0..=order).step_by(1) {
        let ls: Vec<usize> = (m..=order).collect();
        let mut cols = vec![vec![0.0; ls.len()]; zs.len()];
        for (k, z) in zs.iter().enumerate() {
            basis.recurrence(unit(*z, 0.0), &mut y);
            for (c, &l) in ls.iter().enumerate() {
                cols[k][c] = y[sh_index(l, m as i64)];
            }
        }
        for a in 0..ls.len() {
            for b in a + 1..ls.len() {
                let dotp: f64 = (0..zs.len()).map(|k| wz[k] * cols[k][a] * cols[k][b]).sum();
                worst = worst.max(dotp.abs());
            }
        }
    }
    assert!(worst < 1e-11, "worst Legendre inner product {worst:e}");
}

#[test]
fn rotation_about_any_axis_preserves_band_energy() {
    // f = sum of random coefficients up to order 6; f o R^T is band-limited too, and the band
    // energies sum_m c_lm^2 are invariant. An exact quadrature computes both coefficient sets.
    let order = 6;
    let n = sh_count(order);
    let coeffs: Vec<f64> = (0..n)
        .map(|i| ((i * 7919) % 13) as f64 / 13.0 - 0.5)
        .collect();
    let (a, b, c) = (0.3f64, 1.1f64, -0.7f64);
    let rz = |t: f64, v: [f64; 3]| {
        [
            t.cos() * v[0] - t.sin() * v[1],
            t.sin() * v[0] + t.cos() * v[1],
            v[2],
        ]
    };
    let ry = |t: f64, v: [f64; 3]| {
        [
            t.cos() * v[0] + t.sin() * v[2],
            v[1],
            -t.sin() * v[0] + t.cos() * v[2],
        ]
    };
    let rot = |v: [f64; 3]| rz(c, ry(b, rz(a, v)));
    let f = |d: [f64; 3]| {
        eval(order, d)
            .iter()
            .zip(&coeffs)
            .map(|(y, c)| y * c)
            .sum::<f64>()
    };
    let mut c_rot = vec![0.0; n];
    for (d, w) in sphere_quadrature(order) {
        let v = f(rot(d));
        for (acc, y) in c_rot.iter_mut().zip(eval(order, d)) {
            *acc += w * v * y;
        }
    }
    for l in 0..=order {
        let band = |c: &[f64]| (l * l..(l + 1) * (l + 1)).map(|i| c[i] * c[i]).sum::<f64>();
        let (e0, e1) = (band(&coeffs), band(&c_rot));
        assert!((e0 - e1).abs() < 1e-12, "band {l}: {e0} vs {e1}");
    }
}

#[test]
fn batch_and_glam_forms_agree_with_single_calls() {
    let dirs: Vec<[f32; 3]> = (0..50)
        .map(|i| unit(-1.0 + i as f64 / 25.0, i as f64).map(|c| c as f32))
        .collect();
    let n = sh_count(8);
    let mut batch = vec![0.0f32; dirs.len() * n];
    eval_basis_batch(8, &dirs, &mut batch);
    for (k, d) in dirs.iter().enumerate() {
        let mut one = vec![0.0f32; n];
        eval_basis(8, plf_core::glam::Vec3::from_array(*d), &mut one);
        assert_eq!(&batch[k * n..(k + 1) * n], &one[..]);
    }
    let mut d64 = vec![0.0f64; 4];
    eval_basis(1, plf_core::glam::DVec3::new(0.0, 0.0, 1.0), &mut d64);
    assert!((d64[2] - (3.0 / (4.0 * PI)).sqrt()).abs() < 1e-15);
}
