//! Real spherical harmonics of any order, by a normalised recurrence on (x, y, z).
//!
//! Convention (CONVENTIONS 4): orthonormal over the whole sphere, no Condon-Shortley phase,
//! index i = l^2 + l + m, so Y00 = 1/(2 sqrt(pi)), (Y1,-1, Y1,0, Y1,1) = sqrt(3/(4 pi)) (y, z, x).
//!
//! # Method
//! With C_m + i S_m = (x + i y)^m (so C_m = sin^m(theta) cos(m phi), S_m = sin^m(theta) sin(m phi),
//! by the complex-multiplication recurrence, no trigonometric call and no division), the real
//! harmonics are Y_l^{+-m} = q_l^m(z) {C_m, S_m} with q the fully normalised associated Legendre
//! factor (times sqrt 2 for m > 0). The diagonal q_m^m = q_{m-1}^{m-1} sqrt((2m+1)/(2m)) grows only
//! like m^(1/4), and the band recurrence
//! Y_l^m = a_lm z Y_{l-1}^m - b_lm Y_{l-2}^m,
//! a_lm = sqrt((4l^2 - 1)/(l^2 - m^2)), b_lm = sqrt(((l-1)^2 - m^2)(2l+1)/((2l-3)(l^2 - m^2))),
//! is stable upward in l; nothing overflows or underflows except sin^m(theta) itself, which is
//! genuinely tiny near the poles. Orders 0 to 4 use closed-form polynomials, which are faster.

use std::ops::{Add, Mul, Sub};

/// The floating-point types the basis is evaluated in (`f32` and `f64`).
pub trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Send + Sync
{
    /// Zero.
    const ZERO: Self;
    /// Conversion from a table value (rounding for `f32`).
    fn from_f64(x: f64) -> Self;
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    #[inline]
    fn from_f64(x: f64) -> Self {
        x as f32
    }
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    #[inline]
    fn from_f64(x: f64) -> Self {
        x
    }
}

/// Eight directions at once, one per lane (the batch reconstruction's fast path): the same IEEE
/// operations per lane as `f32`, so the values are bit-identical to the scalar basis.
impl Real for plf_core::wide::f32x8 {
    const ZERO: Self = plf_core::wide::f32x8::ZERO;
    #[inline]
    fn from_f64(x: f64) -> Self {
        plf_core::wide::f32x8::splat(x as f32)
    }
}

/// The arithmetic the closed-form basis and the kernels' dot products are written in: every
/// [`Real`], and lanes that exist only with a CPU feature's token ([`plf_core::lanes::V3Lanes`]),
/// so whose constants are made from a value at hand rather than from nothing.
pub(crate) trait Arith:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self>
{
    /// The constant `x` as a value of the kind of `self` (rounded as [`Real::from_f64`]).
    fn konst(self, x: f64) -> Self;
}

impl<T: Real> Arith for T {
    #[inline(always)]
    fn konst(self, x: f64) -> Self {
        T::from_f64(x)
    }
}

#[cfg(target_arch = "x86_64")]
impl Arith for plf_core::lanes::V3Lanes {
    #[inline(always)]
    fn konst(self, x: f64) -> Self {
        use plf_core::lanes::Lane;
        Self::splat(self.isa(), x as f32)
    }
}

/// Number of coefficients of order L: (L + 1)^2.
#[inline]
pub const fn sh_count(order: usize) -> usize {
    (order + 1) * (order + 1)
}

/// Index of (l, m), |m| <= l: l^2 + l + m.
#[inline]
pub const fn sh_index(l: usize, m: i64) -> usize {
    ((l * l + l) as i64 + m) as usize
}

/// Highest order with a closed form.
pub(crate) const CLOSED_FORM_MAX_ORDER: usize = 4;

/// Precomputed recurrence coefficients for evaluating the basis up to a fixed order.
///
/// Build once per order ([`ShBasis::new`]), then evaluate as many directions as needed with no
/// allocation: this is the fast path for batches and renderers. [`eval_basis`] is the one-call
/// convenience.
#[derive(Debug, Clone, PartialEq)]
pub struct ShBasis<T> {
    order: usize,
    /// q_m^m (times sqrt 2 for m > 0), m = 0..=L.
    diag: Vec<T>,
    /// sqrt(2m + 3), m = 0..L.
    sub: Vec<T>,
    /// a_lm for m = 0 ..= L - 2, l = m + 2 ..= L, column after column (orders up to
    /// [`COLUMN_MAX_ORDER`]), or for l = 2 ..= L, m = 0 ..= l - 2, band after band (above it).
    a: Vec<T>,
    /// b_lm, laid out as `a`.
    b: Vec<T>,
}

/// Highest order evaluated column by column (values carried in registers along l); above it
/// the recurrence runs band by band over slices, which vectorises and wins for long bands.
/// Measured with `cargo bench -p plf-sh --bench sh_basis`: columns are faster up to order 16,
/// bands at 32.
pub(crate) const COLUMN_MAX_ORDER: usize = 16;

impl<T: Real> ShBasis<T> {
    /// Tables for order `order` (any order; memory grows as order^2 / 2 pairs).
    pub fn new(order: usize) -> Self {
        let inv_sqrt_4pi = 0.5 / std::f64::consts::PI.sqrt();
        let mut diag = Vec::with_capacity(order + 1);
        let mut q = inv_sqrt_4pi;
        for m in 0..=order {
            if m > 0 {
                q *= ((2 * m + 1) as f64 / (2 * m) as f64).sqrt();
            }
            let scale = if m > 0 { std::f64::consts::SQRT_2 } else { 1.0 };
            diag.push(T::from_f64(q * scale));
        }
        let sub = (0..order)
            .map(|m| T::from_f64(((2 * m + 3) as f64).sqrt()))
            .collect();
        let mut a_tab = Vec::with_capacity(order * order / 2 + 1);
        let mut b_tab = Vec::with_capacity(order * order / 2 + 1);
        let pairs: Vec<(usize, usize)> = if order <= COLUMN_MAX_ORDER {
            (0..order.saturating_sub(1))
                .flat_map(|m| (m + 2..=order).map(move |l| (l, m)))
                .collect()
        } else {
            (2..=order)
                .flat_map(|l| (0..=l - 2).map(move |m| (l, m)))
                .collect()
        };
        {
            for (l, m) in pairs {
                let lf = l as f64;
                let mf = m as f64;
                let d = lf * lf - mf * mf;
                let a = ((4.0 * lf * lf - 1.0) / d).sqrt();
                let b = (((lf - 1.0) * (lf - 1.0) - mf * mf) * (2.0 * lf + 1.0)
                    / ((2.0 * lf - 3.0) * d))
                    .sqrt();
                a_tab.push(T::from_f64(a));
                b_tab.push(T::from_f64(b));
            }
        }
        Self {
            order,
            diag,
            sub,
            a: a_tab,
            b: b_tab,
        }
    }

    /// The order L.
    pub fn order(&self) -> usize {
        self.order
    }

    /// Number of basis values, (L + 1)^2.
    pub fn len(&self) -> usize {
        sh_count(self.order)
    }

    /// Always false: order 0 has one function.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The (L + 1)^2 real SH values of unit direction `dir` into `out[..(L + 1)^2]`.
    ///
    /// # Panics
    /// When `out` is shorter than (L + 1)^2.
    #[inline]
    pub fn eval(&self, dir: [T; 3], out: &mut [T]) {
        let n = sh_count(self.order);
        assert!(
            out.len() >= n,
            "basis buffer holds {} values, order {} needs {n}",
            out.len(),
            self.order
        );
        if self.order <= CLOSED_FORM_MAX_ORDER {
            closed_form(self.order, dir, out);
        } else {
            self.recurrence(dir, &mut out[..n]);
        }
    }

    /// The recurrence path, for every order (the closed forms are checked against it).
    ///
    /// # Panics
    /// When `out` holds fewer than (L + 1)^2 values.
    pub fn recurrence(&self, [x, y, z]: [T; 3], out: &mut [T]) {
        let order = self.order;
        // Diagonal and first sub-diagonal of every m, with C_m, S_m by complex multiplication.
        let (mut c, mut s) = (T::from_f64(1.0), T::ZERO);
        for m in 0..=order {
            let d = self.diag[m];
            let lmm = m * m + 2 * m; // index of (m, m)
            out[lmm] = d * c;
            if m > 0 {
                out[m * m] = d * s; // (m, -m)
            }
            if m < order {
                let l1 = (m + 1) * (m + 1) + (m + 1); // centre of band m + 1
                let f = self.sub[m] * z;
                out[l1 + m] = f * out[lmm];
                if m > 0 {
                    out[l1 - m] = f * out[m * m];
                }
            }
            let cn = x * c - y * s;
            s = x * s + y * c;
            c = cn;
        }
        if order > COLUMN_MAX_ORDER {
            self.bands(z, out);
            return;
        }
        // Columns m, l = m + 2 ..= L: the band recurrence carried in registers, for the cosine
        // and sine halves together (C_m and S_m are constant along a column, so the stored
        // products obey the same recurrence as q). Coefficients are stored column by column.
        let mut k = 0;
        for m in 0..order.saturating_sub(1) {
            let (mut c2, mut c1) = (out[m * m + 2 * m], out[(m + 1) * (m + 1) + 2 * m + 1]);
            let (mut s2, mut s1) = if m > 0 {
                (out[m * m], out[(m + 1) * (m + 1) + 1])
            } else {
                (T::ZERO, T::ZERO)
            };
            for l in m + 2..=order {
                let (a, b) = (self.a[k], self.b[k]);
                k += 1;
                let az = a * z;
                let c0 = az * c1 - b * c2;
                let centre = l * l + l;
                out[centre + m] = c0;
                c2 = c1;
                c1 = c0;
                if m > 0 {
                    let s0 = az * s1 - b * s2;
                    out[centre - m] = s0;
                    s2 = s1;
                    s1 = s0;
                }
            }
        }
    }

    fn bands(&self, z: T, out: &mut [T]) {
        let order = self.order;
        // Bands l >= 2, m <= l - 2: upward recurrence on the stored values themselves (C_m and
        // S_m are constant along a column, so the stored products obey the same recurrence).
        // Band l is out[l^2 .. (l+1)^2] with (l, m) at offset l + m; working on band slices lets
        // the compiler drop bounds checks and vectorise the positive-m half.
        for l in 2..=order {
            let (head, rest) = out.split_at_mut(l * l);
            let cur = &mut rest[..2 * l + 1];
            let prev1 = &head[(l - 1) * (l - 1)..];
            let prev2 = &head[(l - 2) * (l - 2)..(l - 1) * (l - 1)];
            let start = (l - 2) * (l - 1) / 2;
            let a = &self.a[start..start + l - 1];
            let b = &self.b[start..start + l - 1];
            // m = 0 ..= l - 2 at offsets l + m, (l - 1) + m, (l - 2) + m.
            for ((((c, p1), p2), &am), &bm) in cur[l..=2 * l - 2]
                .iter_mut()
                .zip(&prev1[l - 1..=2 * l - 3])
                .zip(&prev2[l - 2..=2 * l - 4])
                .zip(a)
                .zip(b)
            {
                *c = am * z * *p1 - bm * *p2;
            }
            // m = 1 ..= l - 2 at offsets l - m, (l - 1) - m, (l - 2) - m.
            for ((((c, p1), p2), &am), &bm) in cur[2..l]
                .iter_mut()
                .rev()
                .zip(prev1[1..l - 1].iter().rev())
                .zip(prev2[..l - 2].iter().rev())
                .zip(&a[1..])
                .zip(&b[1..])
            {
                *c = am * z * *p1 - bm * *p2;
            }
        }
    }
}

/// Closed forms for orders 0 to 4 (the usual table of real spherical harmonics, r = 1).
///
/// # Panics
/// When `order > 4` or `out` is too short.
#[cfg_attr(not(plf_unoptimized), inline(always))]
pub(crate) fn closed_form<T: Arith>(order: usize, dir: [T; 3], out: &mut [T]) {
    closed_form_scaled(order, dir, out, 1.0);
}

/// [`closed_form`] times `scale`, a power of two, folded into each value's leading constant:
/// every value is its leading constant times a product or sum the scale does not enter, so
/// each comes out as [`closed_form`]'s times `scale` exactly (a power of two moves no bit)
/// wherever that product is not subnormal, at no multiply of its own.
///
/// # Panics
/// When `order > 4` or `out` is too short.
#[cfg_attr(not(plf_unoptimized), inline(always))]
pub(crate) fn closed_form_scaled<T: Arith>(
    order: usize,
    [x, y, z]: [T; 3],
    out: &mut [T],
    scale: f64,
) {
    assert!(order <= CLOSED_FORM_MAX_ORDER);
    let k = |v: f64| x.konst(v);
    // A value's leading constant.
    let c = |v: f64| x.konst(v * scale);
    out[0] = c(0.282_094_791_773_878_14);
    if order == 0 {
        return;
    }
    let c1 = c(0.488_602_511_902_919_9);
    out[1] = c1 * y;
    out[2] = c1 * z;
    out[3] = c1 * x;
    if order == 1 {
        return;
    }
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, yz, xz) = (x * y, y * z, x * z);
    let one = k(1.0);
    let c2 = c(1.092_548_430_592_079_2);
    out[4] = c2 * xy;
    out[5] = c2 * yz;
    out[6] = c(0.315_391_565_252_520_05) * (k(3.0) * zz - one);
    out[7] = c2 * xz;
    out[8] = c(0.546_274_215_296_039_6) * (xx - yy);
    if order == 2 {
        return;
    }
    let five_zz_1 = k(5.0) * zz - one;
    out[9] = c(0.590_043_589_926_643_5) * y * (k(3.0) * xx - yy);
    out[10] = c(2.890_611_442_640_554) * xy * z;
    out[11] = c(0.457_045_799_464_465_8) * y * five_zz_1;
    out[12] = c(0.373_176_332_590_115_4) * z * (k(5.0) * zz - k(3.0));
    out[13] = c(0.457_045_799_464_465_8) * x * five_zz_1;
    out[14] = c(1.445_305_721_320_277) * z * (xx - yy);
    out[15] = c(0.590_043_589_926_643_5) * x * (xx - k(3.0) * yy);
    if order == 3 {
        return;
    }
    let seven_zz_1 = k(7.0) * zz - one;
    let seven_zz_3 = k(7.0) * zz - k(3.0);
    out[16] = c(2.503_342_941_796_704_6) * xy * (xx - yy);
    out[17] = c(1.770_130_769_779_930_4) * yz * (k(3.0) * xx - yy);
    out[18] = c(0.946_174_695_757_560_1) * xy * seven_zz_1;
    out[19] = c(0.669_046_543_557_289_2) * yz * seven_zz_3;
    out[20] = c(0.105_785_546_915_204_31) * (k(35.0) * zz * zz - k(30.0) * zz + k(3.0));
    out[21] = c(0.669_046_543_557_289_2) * xz * seven_zz_3;
    out[22] = c(0.473_087_347_878_780_04) * (xx - yy) * seven_zz_1;
    out[23] = c(1.770_130_769_779_930_4) * xz * (xx - k(3.0) * yy);
    out[24] = c(0.625_835_735_449_176_1) * (xx * (xx - k(3.0) * yy) - yy * (k(3.0) * xx - yy));
}

/// The (order + 1)^2 real SH values of a unit direction, into `out` (one call; builds the
/// recurrence tables for orders above 4, so prefer [`ShBasis`] for many directions).
///
/// `dir` may be an array or a glam vector (`Vec3` for `f32`, `DVec3` for `f64`). It must be unit
/// length; it is not normalised here.
///
/// ```
/// let mut out = [0.0f64; 9];
/// plf_sh::eval_basis(2, [0.0, 0.0, 1.0], &mut out);
/// assert!((out[0] - 0.28209479177387814).abs() < 1e-15);
/// assert!((out[2] - (3.0 / (4.0 * std::f64::consts::PI)).sqrt()).abs() < 1e-15);
/// ```
///
/// # Panics
/// When `out` holds fewer than (order + 1)^2 values.
pub fn eval_basis<T: Real>(order: usize, dir: impl Into<[T; 3]>, out: &mut [T]) {
    let dir = dir.into();
    if order <= CLOSED_FORM_MAX_ORDER {
        assert!(
            out.len() >= sh_count(order),
            "basis buffer too short for order {order}"
        );
        closed_form(order, dir, out);
    } else {
        ShBasis::new(order).eval(dir, out);
    }
}

/// The basis for many directions: `out` holds (order + 1)^2 values per direction, direction
/// after direction (`out.len() == dirs.len() * (order + 1)^2`).
///
/// # Panics
/// When `out` has the wrong length.
pub fn eval_basis_batch<T: Real>(order: usize, dirs: &[[T; 3]], out: &mut [T]) {
    let n = sh_count(order);
    assert_eq!(out.len(), dirs.len() * n, "batch buffer length");
    let basis = ShBasis::<T>::new(order);
    for (d, o) in dirs.iter().zip(out.chunks_exact_mut(n)) {
        basis.eval(*d, o);
    }
}
