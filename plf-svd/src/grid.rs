//! The m x n tangent-plane grid of the SVD backend (CONVENTIONS 3).

use plf_core::{Error, Resampler, Result};

/// Largest grid side accepted: far beyond the paper's 80 x 80, small enough that a grid fits in
/// memory per worker and indexes in `u32`.
pub const MAX_GRID_SIDE: usize = 1024;

/// m rows (v axis) by n columns (u axis) at the cell centres of [-1, 1]^2:
/// u_j = -1 + (2j + 1)/n, v_i = -1 + (2i + 1)/m. Targets are row-major: index i * n + j.
#[derive(Debug, Clone, PartialEq)]
pub struct GridResampler {
    rows: usize,
    cols: usize,
    targets: Vec<[f64; 2]>,
}

impl GridResampler {
    /// A grid of `rows` x `cols` cells.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] unless 1 <= rows, cols <= [`MAX_GRID_SIDE`].
    pub fn new(rows: usize, cols: usize) -> Result<Self> {
        for (name, v) in [("rows", rows), ("cols", cols)] {
            if v == 0 || v > MAX_GRID_SIDE {
                return Err(Error::InvalidParameter {
                    name,
                    reason: format!("{v} is outside 1..={MAX_GRID_SIDE}"),
                });
            }
        }
        let mut targets = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            for j in 0..cols {
                targets.push([cell_centre(j, cols), cell_centre(i, rows)]);
            }
        }
        Ok(Self {
            rows,
            cols,
            targets,
        })
    }

    /// Rows m (along v).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns n (along u).
    pub fn cols(&self) -> usize {
        self.cols
    }
}

impl Resampler for GridResampler {
    fn targets(&self) -> &[[f64; 2]] {
        &self.targets
    }
}

/// Centre of cell `idx` of `count` cells on [-1, 1]: -1 + (2 idx + 1) / count.
#[inline]
pub fn cell_centre(idx: usize, count: usize) -> f64 {
    -1.0 + (2 * idx + 1) as f64 / count as f64
}

/// Index of the cell whose centre is nearest to `x` in [-1, 1] (clamped outside).
#[inline]
pub fn nearest_cell(x: f32, count: usize) -> usize {
    let f = (x + 1.0) * 0.5 * count as f32;
    // `as usize` saturates negatives and NaN to 0.
    (f as usize).min(count - 1)
}

/// The two cells around `x` and the weight of the second, for bilinear lookup between centres.
#[inline]
pub fn bilinear_cells(x: f32, count: usize) -> (usize, usize, f32) {
    let f = (x + 1.0) * 0.5 * count as f32 - 0.5;
    let f = f.clamp(0.0, (count - 1) as f32);
    let i0 = f as usize;
    let i1 = (i0 + 1).min(count - 1);
    (i0, i1, f - i0 as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centres_follow_the_design_formula() {
        let g = GridResampler::new(2, 4).unwrap();
        let t = g.targets();
        assert_eq!(t.len(), 8);
        assert_eq!(t[0], [-0.75, -0.5]);
        assert_eq!(t[3], [0.75, -0.5]);
        assert_eq!(t[4], [-0.75, 0.5]);
    }

    #[test]
    fn grid_1x1_has_the_origin() {
        let g = GridResampler::new(1, 1).unwrap();
        assert_eq!(g.targets(), &[[0.0, 0.0]]);
        assert_eq!(nearest_cell(0.99, 1), 0);
        assert_eq!(bilinear_cells(0.5, 1), (0, 0, 0.0));
    }

    #[test]
    fn nearest_cell_snaps_to_the_closest_centre() {
        for n in [1usize, 2, 3, 20, 40] {
            for s in 0..=200 {
                let x = -1.0 + s as f32 / 100.0;
                let j = nearest_cell(x, n);
                let best = (0..n)
                    .min_by(|&a, &b| {
                        let da = (cell_centre(a, n) - f64::from(x)).abs();
                        let db = (cell_centre(b, n) - f64::from(x)).abs();
                        da.total_cmp(&db)
                    })
                    .unwrap();
                let dj = (cell_centre(j, n) - f64::from(x)).abs();
                let db = (cell_centre(best, n) - f64::from(x)).abs();
                assert!(dj <= db + 1e-6, "n={n} x={x}: {j} vs {best}");
            }
        }
        assert_eq!(nearest_cell(f32::NAN, 5), 0);
        assert_eq!(nearest_cell(-3.0, 5), 0);
        assert_eq!(nearest_cell(3.0, 5), 4);
    }

    #[test]
    fn zero_or_oversized_grid_is_refused_naming_the_side() {
        let e = GridResampler::new(0, 3).unwrap_err();
        assert!(e.to_string().contains("rows"), "{e}");
        let e = GridResampler::new(3, MAX_GRID_SIDE + 1).unwrap_err();
        assert!(e.to_string().contains("cols"), "{e}");
    }
}
