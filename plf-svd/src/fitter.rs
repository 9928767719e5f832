//! The SVD backend's [`Fitter`]: per point and channel, a [`TruncatedSvd`] of the grid.

use plf_core::glam::Vec3;
use plf_core::{Budget, Fitter, PointInput, Resampler, Result};

use crate::field::SvdField;
use crate::fill::{GridFill, LsqFill};
use crate::grid::{GridResampler, nearest_cell};
use crate::params::{SvdQuantize, ValidSvdParams};
use crate::truncated::{SvdWorkspace, TruncatedSvd};

/// Fits an [`SvdField`] from resampled grids.
///
/// ```
/// use plf_core::{encode, glam::Vec3, SampleSetBuilder};
/// use plf_svd::{SvdFitter, SvdParams};
/// use plf_color::ColorSpace;
///
/// let mut b = SampleSetBuilder::new();
/// b.push_point(Vec3::ZERO, Vec3::Z);
/// for (x, y) in [(0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (-0.4, -0.4)] {
///     b.push_sample(Vec3::new(x, y, 1.0), [x + 0.5, 0.5, y + 0.5]);
/// }
/// let samples = b.build().unwrap();
/// let fitter = SvdFitter::new(SvdParams::paper(20, 20, 10.0, ColorSpace::Rgb).check().unwrap()).unwrap();
/// let (field, report) = encode(&samples, &fitter, &|_| {}).unwrap();
/// assert_eq!(report.points, 1);
/// assert_eq!(field.rows(), 20);
/// ```
#[derive(Debug, Clone)]
pub struct SvdFitter {
    params: ValidSvdParams,
    grid: GridResampler,
    lsq: Option<LsqFill>,
}

impl SvdFitter {
    /// A fitter for checked parameters.
    ///
    /// # Errors
    /// As [`GridResampler::new`] and [`LsqFill::new`] (cannot fail for checked parameters).
    pub fn new(params: ValidSvdParams) -> Result<Self> {
        let grid = GridResampler::new(params.rows(), params.cols())?;
        let lsq = match params.fill() {
            GridFill::Delaunay => None,
            GridFill::LeastSquares { smoothing } => {
                Some(LsqFill::new(params.rows(), params.cols(), smoothing)?)
            }
        };
        Ok(Self { params, grid, lsq })
    }

    /// The parameters.
    pub fn params(&self) -> &ValidSvdParams {
        &self.params
    }
}

/// Per-worker scratch of the SVD fitter.
#[derive(Debug)]
pub struct SvdScratch {
    ws: SvdWorkspace,
    channel: Vec<f64>,
    /// Least-squares fill: the three channel grids, and the samples in the fit's space.
    grids: [Vec<f64>; 3],
    values: Vec<[f64; 3]>,
}

/// One point's fit.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct PointSvd {
    mean: [f32; 3],
    ranks: [u16; 3],
    data: Vec<f32>,
    fallbacks: u32,
}

/// The squared error on the samples (local directions, values in the fit's colour space) of
/// channel `c` of `fit` at every rank 0 ..= k, each sample reading its nearest grid cell.
fn rank_errors(fit: &TruncatedSvd, local: &[Vec3], values: &[[f64; 3]], c: usize) -> Vec<f64> {
    let (m, n, k) = (fit.rows, fit.cols, fit.k);
    let mut err = vec![0.0; k + 1];
    for (d, v) in local.iter().zip(values) {
        let (i, j) = (nearest_cell(d.y, m), nearest_cell(d.x, n));
        let mut value = fit.mean;
        let mut r = v[c] - value;
        err[0] += r * r;
        for t in 0..k {
            value += fit.u[i * k + t] * fit.svt[j * k + t];
            r = v[c] - value;
            err[t + 1] += r * r;
        }
    }
    err
}

impl Fitter for SvdFitter {
    type Output = SvdField;
    type Scratch = SvdScratch;
    type PointFit = PointSvd;

    fn resampler(&self) -> &dyn Resampler {
        &self.grid
    }

    fn new_scratch(&self) -> SvdScratch {
        SvdScratch {
            ws: SvdWorkspace::new(self.params.rows(), self.params.cols()),
            channel: Vec::with_capacity(self.params.rows() * self.params.cols()),
            grids: Default::default(),
            values: Vec::new(),
        }
    }

    fn fit_point(
        &self,
        point: usize,
        input: &PointInput<'_>,
        s: &mut SvdScratch,
    ) -> Result<PointSvd> {
        let resampled = input.resampled;
        let adaptive = self.params.budget() != Budget::Full;
        if self.lsq.is_some() || adaptive {
            // The samples in the fit's colour space.
            let space = self.params.plan().space();
            s.values.clear();
            s.values
                .extend(input.values.iter().map(|v| space.from_rgb(*v)));
        }
        if let Some(lsq) = &self.lsq {
            lsq.fill(point, input.local, &s.values, &mut s.grids)?;
        }
        let (m, n) = (self.params.rows(), self.params.cols());
        let space = self.params.plan().space();
        let caps = self.params.caps();
        let mut out = PointSvd {
            mean: [0.0; 3],
            ranks: [0; 3],
            data: Vec::new(),
            fallbacks: 0,
        };
        let mut fits = Vec::with_capacity(3);
        for (c, &cap) in caps.iter().enumerate() {
            s.channel.clear();
            if self.lsq.is_some() {
                s.channel.extend_from_slice(&s.grids[c]);
            } else {
                space.push_channel(resampled, c, &mut s.channel);
            }
            let mut fit =
                TruncatedSvd::fit(&s.channel, m, n, self.params.truncation(), cap, &mut s.ws);
            if adaptive && fit.k > 0 {
                let errors = rank_errors(&fit, input.local, &s.values, c);
                fit.truncate(self.params.budget().choose(&errors));
            }
            out.mean[c] = fit.mean as f32;
            // k <= min(m, n) <= 1024 fits u16.
            out.ranks[c] = fit.k as u16;
            out.fallbacks += u32::from(fit.fallback);
            fits.push(fit);
        }
        // Channel-interleaved block (SvdField docs): row i of U for R, G, B together, then
        // column j of (Sigma V^T) for R, G, B together.
        let total: usize = fits.iter().map(|f| f.k).sum();
        out.data.reserve((m + n) * total);
        for i in 0..m {
            for f in &fits {
                out.data
                    .extend(f.u[i * f.k..(i + 1) * f.k].iter().map(|&x| x as f32));
            }
        }
        for j in 0..n {
            for f in &fits {
                out.data
                    .extend(f.svt[j * f.k..(j + 1) * f.k].iter().map(|&x| x as f32));
            }
        }
        Ok(out)
    }

    fn assemble(&self, fits: Vec<PointSvd>) -> Result<SvdField> {
        let total: usize = fits.iter().map(|f| f.data.len()).sum();
        let mut means = Vec::with_capacity(fits.len());
        let mut ranks = Vec::with_capacity(fits.len());
        let mut data = Vec::with_capacity(total);
        let mut fallbacks = 0u32;
        for f in fits {
            means.push(f.mean);
            ranks.push(f.ranks);
            data.extend_from_slice(&f.data);
            fallbacks = fallbacks.saturating_add(f.fallbacks);
        }
        let field = SvdField::from_parts(
            self.params.rows() as u32,
            self.params.cols() as u32,
            self.params.truncation(),
            self.params.lookup(),
            self.params.plan(),
            means,
            ranks,
            data,
            fallbacks,
        )?
        .with_budget(self.params.budget());
        match self.params.quantize() {
            SvdQuantize::F32 => Ok(field),
            form => field.quantized(form),
        }
    }
}
