//! The grid fills of the SVD backend (`docs/CONVENTIONS.md` section 3): the paper's Delaunay
//! fill, and a regularised least-squares fit of the grid to the samples (the default of
//! `encode`).

use faer::linalg::solvers::SolveCore;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, Mat, Side};
use plf_core::glam::Vec3;
use plf_core::{Error, Result, Value3};
use serde::{Deserialize, Serialize};

use crate::grid::bilinear_cells;

/// How the tangent-plane grid of each point is filled before the SVD.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GridFill {
    /// The paper: the Delaunay interpolant of the samples at each cell centre, the value at the
    /// closest hull point outside the hull.
    Delaunay,
    /// The grid as the unknowns of a least-squares fit to the samples: minimise
    /// (1/n) sum_s (f_s - g(u_s, v_s))^2 + smoothing * sum over neighbouring cells (G_a - G_b)^2,
    /// with g the bilinear interpolation of the grid (cell centres) and the second term the
    /// membrane energy, which approximates the integral of |grad g|^2 over [-1, 1]^2 at any grid
    /// size. Noise is averaged instead of interpolated, and the grid outside the samples is the
    /// smooth (harmonic) extension of what they show instead of the hull's stripes, so neither
    /// turns into rank. A point without samples is zero, as with the Delaunay fill.
    LeastSquares {
        /// The membrane weight, > 0.
        smoothing: f64,
    },
}

impl GridFill {
    /// The default smoothing of [`GridFill::LeastSquares`].
    pub const DEFAULT_SMOOTHING: f64 = 3e-4;

    /// A short name for reports (`delaunay`, `least-squares`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Delaunay => "delaunay",
            Self::LeastSquares { .. } => "least-squares",
        }
    }
}

/// The fixed part of a least-squares fill for one grid size: the sparsity pattern of the normal
/// matrix (the lower triangle of a 9-point stencil, which holds both the bilinear data term and
/// the 5-point membrane), its symbolic Cholesky factorisation (shared by every point), and the
/// membrane's values.
#[derive(Debug, Clone)]
pub struct LsqFill {
    rows: usize,
    cols: usize,
    smoothing: f64,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    /// The same pattern as a faer matrix structure, built once.
    pattern: SymbolicSparseColMat<usize>,
    membrane: Vec<f64>,
    symbolic: SymbolicLlt<usize>,
}

impl LsqFill {
    /// The fill of an `rows` x `cols` grid.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `smoothing` when it is not finite and > 0; an error
    /// of the symbolic factorisation (out of memory).
    pub fn new(rows: usize, cols: usize, smoothing: f64) -> Result<Self> {
        if !(smoothing.is_finite() && smoothing > 0.0) {
            return Err(Error::InvalidParameter {
                name: "smoothing",
                reason: format!("{smoothing} is not a finite value > 0"),
            });
        }
        let n = rows * cols;
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::with_capacity(5 * n);
        col_ptr.push(0);
        for q in 0..n {
            let (i, j) = (q / cols, q % cols);
            // Rows r >= q of the 3 x 3 neighbourhood, ascending.
            row_idx.push(q);
            if j + 1 < cols {
                row_idx.push(q + 1);
            }
            if i + 1 < rows {
                if j > 0 {
                    row_idx.push(q + cols - 1);
                }
                row_idx.push(q + cols);
                if j + 1 < cols {
                    row_idx.push(q + cols + 1);
                }
            }
            col_ptr.push(row_idx.len());
        }
        let pattern =
            SymbolicSparseColMat::new_checked(n, n, col_ptr.clone(), None, row_idx.clone());
        let symbolic = SymbolicLlt::try_new(pattern.as_ref(), Side::Lower).map_err(|e| {
            Error::InvalidParameter {
                name: "grid",
                reason: format!("{rows} x {cols}: the least-squares fill cannot be set up ({e:?})"),
            }
        })?;
        let mut fill = Self {
            rows,
            cols,
            smoothing,
            membrane: vec![0.0; row_idx.len()],
            pattern,
            symbolic,
            col_ptr,
            row_idx,
        };
        for q in 0..n {
            let (i, j) = (q / cols, q % cols);
            for (ok, r) in [(j + 1 < cols, q + 1), (i + 1 < rows, q + cols)] {
                if ok {
                    let (qq, rq, rr) = (fill.at(q, q), fill.at(r, q), fill.at(r, r));
                    fill.membrane[qq] += smoothing;
                    fill.membrane[rr] += smoothing;
                    fill.membrane[rq] -= smoothing;
                }
            }
        }
        Ok(fill)
    }

    /// Position of entry (r, q), r >= q, in the values array.
    fn at(&self, r: usize, q: usize) -> usize {
        let col = &self.row_idx[self.col_ptr[q]..self.col_ptr[q + 1]];
        // The pattern holds every pair of cells a sample or an edge couples (the 3 x 3
        // neighbourhood), so the search always finds the entry.
        let k = col.iter().position(|&x| x == r);
        debug_assert!(k.is_some(), "entry ({r}, {q}) outside the fill's pattern");
        self.col_ptr[q] + k.unwrap_or(0)
    }

    /// Fill the grid of one point from its samples (local directions and values, already in
    /// the fit's colour space): `out[c]` receives channel c, row-major m x n.
    ///
    /// # Errors
    /// [`Error::Numerical`] naming `point` when the factorisation fails.
    pub fn fill(
        &self,
        point: usize,
        local: &[Vec3],
        values: &[Value3],
        out: &mut [Vec<f64>; 3],
    ) -> Result<()> {
        let n = self.rows * self.cols;
        for o in out.iter_mut() {
            o.clear();
            o.resize(n, 0.0);
        }
        if local.is_empty() {
            return Ok(());
        }
        let mut vals = self.membrane.clone();
        let mut rhs = Mat::<f64>::zeros(n, 3);
        let w = 1.0 / local.len() as f64;
        for (d, v) in local.iter().zip(values) {
            let (j0, j1, tu) = bilinear_cells(d.x, self.cols);
            let (i0, i1, tv) = bilinear_cells(d.y, self.rows);
            let (tu, tv) = (f64::from(tu), f64::from(tv));
            let cells = [
                (i0 * self.cols + j0, (1.0 - tu) * (1.0 - tv)),
                (i0 * self.cols + j1, tu * (1.0 - tv)),
                (i1 * self.cols + j0, (1.0 - tu) * tv),
                (i1 * self.cols + j1, tu * tv),
            ];
            for &(a, wa) in &cells {
                if wa == 0.0 {
                    continue;
                }
                for c in 0..3 {
                    rhs[(a, c)] += w * wa * v[c];
                }
                for &(b, wb) in &cells {
                    if b <= a && wb != 0.0 {
                        let k = self.at(a, b);
                        vals[k] += w * wa * wb;
                    }
                }
            }
        }
        let mat = SparseColMatRef::new(self.pattern.as_ref(), &vals);
        let llt = Llt::try_new_with_symbolic(self.symbolic.clone(), mat, Side::Lower).map_err(
            |e| Error::Numerical {
                point,
                reason: format!(
                    "the least-squares grid fill ({} x {}, {} samples) is not positive definite ({e:?})",
                    self.rows,
                    self.cols,
                    local.len()
                ),
            },
        )?;
        llt.solve_in_place_with_conj(Conj::No, rhs.as_mut());
        for (c, o) in out.iter_mut().enumerate() {
            for (q, x) in o.iter_mut().enumerate() {
                *x = rhs[(q, c)];
            }
        }
        Ok(())
    }

    /// The membrane weight.
    pub fn smoothing(&self) -> f64 {
        self.smoothing
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disk_samples(
        n: usize,
        radius: f32,
        f: impl Fn(f32, f32) -> f64,
    ) -> (Vec<Vec3>, Vec<Value3>) {
        let mut local = Vec::new();
        let mut values = Vec::new();
        for k in 0..n {
            let r = radius * ((k as f32 + 0.5) / n as f32).sqrt();
            let a = k as f32 * 2.399_963;
            let (u, v) = (r * a.cos(), r * a.sin());
            local.push(Vec3::new(u, v, (1.0 - u * u - v * v).sqrt()));
            values.push([f(u, v); 3]);
        }
        (local, values)
    }

    #[test]
    fn a_linear_field_is_reproduced_where_the_samples_are() {
        let fill = LsqFill::new(20, 20, GridFill::DEFAULT_SMOOTHING).unwrap();
        let f = |u: f32, v: f32| 0.3 + 0.2 * f64::from(u) - 0.1 * f64::from(v);
        let (local, values) = disk_samples(300, 0.6, f);
        let mut out: [Vec<f64>; 3] = Default::default();
        fill.fill(0, &local, &values, &mut out).unwrap();
        let mut worst = 0.0f64;
        for i in 0..20 {
            for j in 0..20 {
                let (u, v) = (
                    crate::grid::cell_centre(j, 20) as f32,
                    crate::grid::cell_centre(i, 20) as f32,
                );
                if u * u + v * v < 0.5 * 0.5 {
                    worst = worst.max((out[0][i * 20 + j] - f(u, v)).abs());
                }
            }
        }
        assert!(worst < 5e-3, "{worst}");
    }

    #[test]
    fn outside_the_samples_the_grid_stays_within_their_range() {
        // The membrane's minimiser away from data is harmonic, and harmonic functions take
        // their extremes on the data: no overshoot toward the corners, unlike an extrapolation.
        let fill = LsqFill::new(30, 30, GridFill::DEFAULT_SMOOTHING).unwrap();
        let (local, values) = disk_samples(40, 0.3, |u, v| {
            0.5 + 0.3 * (7.0 * f64::from(u)).sin() * (5.0 * f64::from(v)).cos()
        });
        let lo = values.iter().map(|v| v[0]).fold(f64::MAX, f64::min);
        let hi = values.iter().map(|v| v[0]).fold(f64::MIN, f64::max);
        let mut out: [Vec<f64>; 3] = Default::default();
        fill.fill(0, &local, &values, &mut out).unwrap();
        for x in &out[0] {
            assert!(
                *x >= lo - 0.02 && *x <= hi + 0.02,
                "{x} outside [{lo}, {hi}]"
            );
        }
    }

    #[test]
    fn no_samples_fill_zero_and_a_bad_smoothing_is_refused_by_name() {
        let fill = LsqFill::new(4, 6, 1e-3).unwrap();
        let mut out: [Vec<f64>; 3] = Default::default();
        fill.fill(0, &[], &[], &mut out).unwrap();
        assert!(
            out.iter()
                .all(|c| c.len() == 24 && c.iter().all(|&x| x == 0.0))
        );
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = LsqFill::new(4, 4, bad).unwrap_err().to_string();
            assert!(e.contains("smoothing"), "{e}");
        }
    }
}
