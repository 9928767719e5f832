//! Truncated SVD of one channel's mean-removed grid, on faer, in `f64`.

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::svd::{ComputeSvdVectors, SvdError, svd, svd_scratch};
use faer::{Mat, Par, Spec};

use crate::params::Truncation;

/// Reusable buffers for [`TruncatedSvd::fit`]: one per worker, so fitting a point allocates
/// nothing inside faer (its scratch comes from a [`MemBuffer`] sized once by `svd_scratch`).
pub struct SvdWorkspace {
    rows: usize,
    cols: usize,
    a: Mat<f64>,
    u: Mat<f64>,
    v: Mat<f64>,
    s: Diag<f64>,
    mem: MemBuffer,
}

impl std::fmt::Debug for SvdWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SvdWorkspace")
            .field("rows", &self.rows)
            .field("cols", &self.cols)
            .finish_non_exhaustive()
    }
}

impl SvdWorkspace {
    /// Buffers for `rows` x `cols` grids (both >= 1).
    pub fn new(rows: usize, cols: usize) -> Self {
        let k = rows.min(cols);
        let mem = MemBuffer::new(svd_scratch::<f64>(
            rows,
            cols,
            ComputeSvdVectors::Thin,
            ComputeSvdVectors::Thin,
            Par::Seq,
            Spec::default(),
        ));
        Self {
            rows,
            cols,
            a: Mat::zeros(rows, cols),
            u: Mat::zeros(rows, k),
            v: Mat::zeros(cols, k),
            s: Diag::zeros(k),
            mem,
        }
    }
}

/// The truncated SVD of an m x n grid A (row-major), in `f64`:
/// A ~ mu + U_k (Sigma V^T)_k, where mu is the mean of all m n entries.
///
/// Singular values are computed on (A - mu) / s with s = max |A - mu| and scaled back, so grids
/// of any magnitude representable in `f64` (1e-30 and 1e30 included) are handled alike.
///
/// **Fallback**: when faer reports `NoConvergence` (or returns a non-finite result), the fit keeps
/// the mean only (k = 0) and sets [`TruncatedSvd::fallback`]; it never panics. The field counts
/// such channels so a report can show them.
#[derive(Debug, Clone, PartialEq)]
pub struct TruncatedSvd {
    /// Rows m.
    pub rows: usize,
    /// Columns n.
    pub cols: usize,
    /// The mean mu of all entries.
    pub mean: f64,
    /// Every singular value of A - mu, descending; empty after a fallback, and when A - mu as a
    /// whole lies below the noise floor (its Frobenius norm, which bounds every singular value,
    /// is at most half the floor), where the decomposition is skipped: k = 0 either way.
    pub singular_values: Vec<f64>,
    /// Triplets kept.
    pub k: usize,
    /// U_k, m x k, row-major: row i is `u[i * k .. (i + 1) * k]`.
    pub u: Vec<f64>,
    /// (Sigma V^T)_k, k x n, stored by column: column j is `svt[j * k .. (j + 1) * k]`.
    pub svt: Vec<f64>,
    /// Singular values at or below this are rounding noise and count as zero:
    /// eps * max(m, n) * max(sigma_1, max|A| sqrt(m n)), an absolute-and-relative tolerance in
    /// the manner of faer's pseudo-inverse cutoff. It makes a constant grid whose interpolation
    /// left 1e-17 wiggles rank zero, as it should be.
    pub noise_floor: f64,
    /// True when faer did not converge and the fit fell back to the mean only.
    pub fallback: bool,
}

impl TruncatedSvd {
    /// Keep only the first `k` triplets (no change when `k` is at least the kept count): the
    /// rank-`k` approximation, since the triplets are in descending order of their singular
    /// values.
    pub fn truncate(&mut self, k: usize) {
        if k >= self.k {
            return;
        }
        let old = self.k;
        self.u = self
            .u
            .chunks_exact(old)
            .flat_map(|row| row[..k].iter().copied())
            .collect();
        self.svt = self
            .svt
            .chunks_exact(old)
            .flat_map(|col| col[..k].iter().copied())
            .collect();
        self.k = k;
    }

    /// Fit a row-major `rows` x `cols` grid, keeping at most `cap` triplets.
    ///
    /// # Panics
    /// When `values.len() != rows * cols` or the workspace was made for another shape.
    pub fn fit(
        values: &[f64],
        rows: usize,
        cols: usize,
        truncation: Truncation,
        cap: usize,
        ws: &mut SvdWorkspace,
    ) -> Self {
        Self::fit_with(values, rows, cols, truncation, cap, ws, faer_svd)
    }

    pub(crate) fn fit_with(
        values: &[f64],
        rows: usize,
        cols: usize,
        truncation: Truncation,
        cap: usize,
        ws: &mut SvdWorkspace,
        decompose: fn(&mut SvdWorkspace) -> Result<(), SvdError>,
    ) -> Self {
        assert_eq!(values.len(), rows * cols, "grid length");
        assert_eq!((ws.rows, ws.cols), (rows, cols), "workspace shape");
        let n_entries = (rows * cols) as f64;
        // The mean by compensated (Neumaier) summation: a plain sum of 1,600 equal values
        // drifts by ~1e-14 relative, which made a constant grid a spurious rank-1 matrix above
        // the noise floor (test `grids_below_the_noise_floor_skip_...`); compensated, the mean
        // is within an ulp or two.
        let mean = neumaier_sum(values) / n_entries;
        let scale = values.iter().fold(0.0f64, |m, &x| m.max((x - mean).abs()));
        let mut out = Self {
            rows,
            cols,
            mean,
            singular_values: vec![0.0; rows.min(cols)],
            k: 0,
            u: Vec::new(),
            svt: Vec::new(),
            noise_floor: 0.0,
            fallback: false,
        };
        if scale == 0.0 || !scale.is_finite() {
            // Constant grid: zero matrix after the mean, sigma_1 = 0, k = 0.
            return out;
        }
        // Below the noise floor as a whole: every singular value is at most the Frobenius
        // norm of A - mu, and the floor is at least eps max(m, n) max|A| sqrt(m n); with a
        // factor 2 to spare for rounding (so that faer's sigma_1 would not be above the floor
        // either), the decomposition would keep nothing, and is not computed. This is the
        // common case of unlit or diffuse points (a constant grid with interpolation noise).
        let amax = values.iter().fold(0.0f64, |m, &x| m.max(x.abs()));
        let floor_bound = f64::EPSILON * rows.max(cols) as f64 * amax * n_entries.sqrt();
        let frob = values
            .iter()
            .map(|&x| ((x - mean) * (1.0 / scale)).powi(2))
            .sum::<f64>()
            .sqrt()
            * scale;
        if 2.0 * frob <= floor_bound {
            out.singular_values.clear();
            out.noise_floor = floor_bound;
            return out;
        }
        let inv = 1.0 / scale;
        for i in 0..rows {
            for j in 0..cols {
                ws.a[(i, j)] = (values[i * cols + j] - mean) * inv;
            }
        }
        let ok = decompose(ws).is_ok()
            && (0..ws.s.dim()).all(|r| ws.s[r].is_finite())
            && ws.u.col_iter().all(|c| c.iter().all(|x| x.is_finite()))
            && ws.v.col_iter().all(|c| c.iter().all(|x| x.is_finite()));
        if !ok {
            out.singular_values.clear();
            out.fallback = true;
            return out;
        }
        // faer returns singular values in non-increasing order; sort defensively by index so
        // the truncation below is right even if that ever changed.
        let full = rows.min(cols);
        let mut order: Vec<usize> = (0..full).collect();
        order.sort_by(|&a, &b| ws.s[b].total_cmp(&ws.s[a]));
        out.singular_values = order.iter().map(|&r| ws.s[r] * scale).collect();
        let s1 = out.singular_values.first().copied().unwrap_or(0.0);
        out.noise_floor = f64::EPSILON * rows.max(cols) as f64 * s1.max(amax * n_entries.sqrt());
        let k = keep_count(&out.singular_values, out.noise_floor, truncation).min(cap);
        out.k = k;
        out.u = Vec::with_capacity(rows * k);
        for i in 0..rows {
            out.u.extend(order[..k].iter().map(|&r| ws.u[(i, r)]));
        }
        out.svt = Vec::with_capacity(cols * k);
        for j in 0..cols {
            out.svt
                .extend(order[..k].iter().map(|&r| ws.s[r] * scale * ws.v[(j, r)]));
        }
        out
    }

    /// The approximation at cell (i, j): mu + U[i, :] . (Sigma V^T)[:, j].
    ///
    /// # Panics
    /// When `i >= rows` or `j >= cols`.
    pub fn value(&self, i: usize, j: usize) -> f64 {
        assert!(i < self.rows && j < self.cols);
        let k = self.k;
        let u = &self.u[i * k..(i + 1) * k];
        let s = &self.svt[j * k..(j + 1) * k];
        self.mean + u.iter().zip(s).map(|(a, b)| a * b).sum::<f64>()
    }

    /// sqrt of the sum of the squares of the dropped singular values: by Eckart-Young, the
    /// Frobenius norm of the truncation error.
    pub fn dropped_norm(&self) -> f64 {
        self.singular_values
            .iter()
            .skip(self.k)
            .map(|s| s * s)
            .sum::<f64>()
            .sqrt()
    }
}

/// Sum with Neumaier's compensation (error independent of the length, to first order).
fn neumaier_sum(values: &[f64]) -> f64 {
    let (mut sum, mut c) = (0.0f64, 0.0f64);
    for &x in values {
        let t = sum + x;
        c += if sum.abs() >= x.abs() {
            (sum - t) + x
        } else {
            (x - t) + sum
        };
        sum = t;
    }
    sum + c
}

fn faer_svd(ws: &mut SvdWorkspace) -> Result<(), SvdError> {
    let stack = MemStack::new(&mut ws.mem);
    svd(
        ws.a.as_ref(),
        ws.s.as_mut(),
        Some(ws.u.as_mut()),
        Some(ws.v.as_mut()),
        Par::Seq,
        stack,
        Spec::default(),
    )
}

/// How many of the descending singular values `s` a rule keeps (before any cap).
///
/// Values at or below `noise_floor` count as zero ([`TruncatedSvd::noise_floor`]); the same
/// slack makes a singular value tie with sigma_1 at the 100 % threshold.
pub(crate) fn keep_count(s: &[f64], noise_floor: f64, truncation: Truncation) -> usize {
    let Some(&s1) = s.first() else { return 0 };
    if s1 <= noise_floor {
        return 0;
    }
    let nonzero = s.iter().take_while(|&&x| x > noise_floor).count();
    match truncation {
        Truncation::Threshold { tau } => {
            let cutoff = tau * s1 - noise_floor;
            s[..nonzero].iter().take_while(|&&x| x >= cutoff).count()
        }
        Truncation::Fixed { k } => nonzero.min(k as usize),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_convergence_falls_back_to_the_mean_without_panicking() {
        let vals: Vec<f64> = (0..12).map(|x| (x as f64).sin()).collect();
        let mut ws = SvdWorkspace::new(3, 4);
        let fit = TruncatedSvd::fit_with(
            &vals,
            3,
            4,
            Truncation::Threshold { tau: 0.1 },
            usize::MAX,
            &mut ws,
            |_| Err(SvdError::NoConvergence),
        );
        assert!(fit.fallback);
        assert_eq!(fit.k, 0);
        let mean = vals.iter().sum::<f64>() / 12.0;
        assert!((fit.value(1, 2) - mean).abs() < 1e-15);
    }
}
