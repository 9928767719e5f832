//! The fitted SVD field: struct of arrays over all points, and its reconstruction.

use std::any::Any;

use plf_color::ChannelPlan;
use plf_core::glam::Vec3;
use plf_core::{Error, PointCloud, Reconstructor, Representation, Result, for_each_view};
use serde::{Deserialize, Serialize};

use crate::grid::{MAX_GRID_SIDE, bilinear_cells, nearest_cell};
use crate::params::{Lookup, Truncation};

/// The stable kind tag of this backend.
pub const KIND: &str = "svd";

/// A whole field of truncated SVDs, struct of arrays.
///
/// Per point p and channel c (in the plan's colour space): the mean `means[p][c]`, the rank
/// `ranks[p][c]` = k_c, and in `data`, at the point's offset, one channel-interleaved block of
/// `(m + n) K` `f32` with K = k_R + k_G + k_B: for each row i, U_k[i, :] of R, then G, then B
/// (K floats); then for each column j, (Sigma V^T)_k[:, j] of R, then G, then B (K floats). A
/// lookup of cell (i, j) reads two runs of K contiguous floats for all three channels, so a
/// batch touches about two cache lines per point instead of six.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SvdFieldData", into = "SvdFieldData")]
pub struct SvdField {
    pub(crate) rows: u32,
    pub(crate) cols: u32,
    pub(crate) truncation: Truncation,
    pub(crate) lookup: Lookup,
    pub(crate) plan: ChannelPlan,
    pub(crate) means: Vec<[f32; 3]>,
    pub(crate) ranks: Vec<[u16; 3]>,
    pub(crate) data: Vec<f32>,
    /// Start of each point's block in `data` (derived, not stored).
    pub(crate) offsets: Vec<usize>,
    /// Channels whose SVD did not converge and kept the mean only (derived from the fit, stored
    /// so that `inspect` can show it).
    pub(crate) fallbacks: u32,
    rgb: [[f32; 3]; 3],
}

/// The serialised form of [`SvdField`]: what is stored, without derived data.
#[derive(Serialize, Deserialize)]
struct SvdFieldData {
    rows: u32,
    cols: u32,
    truncation: Truncation,
    lookup: Lookup,
    plan: ChannelPlan,
    fallbacks: u32,
    means: Vec<[f32; 3]>,
    ranks: Vec<[u16; 3]>,
    data: Vec<f32>,
}

impl From<SvdField> for SvdFieldData {
    fn from(f: SvdField) -> Self {
        Self {
            rows: f.rows,
            cols: f.cols,
            truncation: f.truncation,
            lookup: f.lookup,
            plan: f.plan,
            fallbacks: f.fallbacks,
            means: f.means,
            ranks: f.ranks,
            data: f.data,
        }
    }
}

impl TryFrom<SvdFieldData> for SvdField {
    type Error = Error;
    fn try_from(d: SvdFieldData) -> Result<Self> {
        SvdField::from_parts(
            d.rows,
            d.cols,
            d.truncation,
            d.lookup,
            d.plan,
            d.means,
            d.ranks,
            d.data,
            d.fallbacks,
        )
    }
}

impl SvdField {
    /// Assemble and validate a field from its stored arrays (used by the fitter and the reader).
    ///
    /// # Errors
    /// [`Error::Layout`] when the grid is out of range, a rank exceeds min(m, n), the arrays
    /// disagree in length, or a stored number is not finite.
    #[allow(clippy::too_many_arguments)]
    pub fn from_parts(
        rows: u32,
        cols: u32,
        truncation: Truncation,
        lookup: Lookup,
        plan: ChannelPlan,
        means: Vec<[f32; 3]>,
        ranks: Vec<[u16; 3]>,
        data: Vec<f32>,
        fallbacks: u32,
    ) -> Result<Self> {
        let (m, n) = (rows as usize, cols as usize);
        if m == 0 || n == 0 || m > MAX_GRID_SIDE || n > MAX_GRID_SIDE {
            return Err(Error::Layout(format!("svd grid {m}x{n} is out of range")));
        }
        if means.len() != ranks.len() {
            return Err(Error::Layout(format!(
                "svd: {} means but {} rank triples",
                means.len(),
                ranks.len()
            )));
        }
        let full = m.min(n);
        let mut offsets = Vec::with_capacity(ranks.len());
        let mut at = 0usize;
        for (p, r) in ranks.iter().enumerate() {
            offsets.push(at);
            for &k in r {
                if k as usize > full {
                    return Err(Error::Layout(format!(
                        "svd: point {p} has rank {k} > min(m, n) = {full}"
                    )));
                }
                at += (m + n) * k as usize;
            }
        }
        if at != data.len() {
            return Err(Error::Layout(format!(
                "svd: ranks need {at} floats but the payload has {}",
                data.len()
            )));
        }
        if let Some(p) = means.iter().position(|v| v.iter().any(|c| !c.is_finite())) {
            return Err(Error::Layout(format!(
                "svd: point {p} has a non-finite mean"
            )));
        }
        if let Some(i) = data.iter().position(|x| !x.is_finite()) {
            return Err(Error::Layout(format!(
                "svd: payload float {i} is not finite"
            )));
        }
        if let Truncation::Threshold { tau } = truncation
            && !(0.0..=1.0).contains(&tau)
        {
            return Err(Error::Layout(format!(
                "svd: threshold {tau} is outside [0, 1]"
            )));
        }
        Ok(Self {
            rows,
            cols,
            truncation,
            lookup,
            plan,
            means,
            ranks,
            data,
            offsets,
            fallbacks,
            rgb: plan.space().to_rgb_matrix(),
        })
    }

    /// Grid rows m.
    pub fn rows(&self) -> usize {
        self.rows as usize
    }
    /// Grid columns n.
    pub fn cols(&self) -> usize {
        self.cols as usize
    }
    /// The truncation rule the field was fitted with.
    pub fn truncation(&self) -> Truncation {
        self.truncation
    }
    /// The reconstruction lookup.
    pub fn lookup(&self) -> Lookup {
        self.lookup
    }
    /// Change the reconstruction lookup (the fitted data serve both).
    pub fn set_lookup(&mut self, lookup: Lookup) {
        self.lookup = lookup;
    }
    /// The channel plan (colour space and rank caps).
    pub fn plan(&self) -> ChannelPlan {
        self.plan
    }
    /// Per point, the rank kept in each channel.
    pub fn ranks(&self) -> &[[u16; 3]] {
        &self.ranks
    }
    /// Per point, the mean of each channel (plan space).
    pub fn means(&self) -> &[[f32; 3]] {
        &self.means
    }
    /// The per-point blocks of U_k and (Sigma V^T)_k, point after point (see the type's docs).
    pub fn data(&self) -> &[f32] {
        &self.data
    }
    /// Channels whose SVD fell back to the mean only (faer `NoConvergence`).
    pub fn fallbacks(&self) -> u32 {
        self.fallbacks
    }

    /// Value of point `p` at grid cell (i, j) in the plan's colour space (not converted to RGB).
    ///
    /// # Panics
    /// When an index is out of range.
    #[inline]
    pub fn cell_value(&self, p: usize, i: usize, j: usize) -> [f32; 3] {
        let m = self.rows as usize;
        let r = self.ranks[p];
        let total = r[0] as usize + r[1] as usize + r[2] as usize;
        let mut out = self.means[p];
        if total == 0 {
            return out;
        }
        let base = self.offsets[p];
        let row = &self.data[base + i * total..base + (i + 1) * total];
        let col = &self.data[base + (m + j) * total..base + (m + j + 1) * total];
        let mut at = 0;
        for (c, &k) in r.iter().enumerate() {
            let k = k as usize;
            out[c] += dot(&row[at..at + k], &col[at..at + k]);
            at += k;
        }
        out
    }

    #[inline]
    fn to_rgb(&self, c: [f32; 3]) -> [f32; 3] {
        plf_color::apply3(&self.rgb, c)
    }

    #[inline]
    fn eval_nearest(&self, p: usize, local: Vec3) -> [f32; 3] {
        let j = nearest_cell(local.x, self.cols as usize);
        let i = nearest_cell(local.y, self.rows as usize);
        self.to_rgb(self.cell_value(p, i, j))
    }

    #[inline]
    fn eval_bilinear(&self, p: usize, local: Vec3) -> [f32; 3] {
        let (j0, j1, wu) = bilinear_cells(local.x, self.cols as usize);
        let (i0, i1, wv) = bilinear_cells(local.y, self.rows as usize);
        let a = self.cell_value(p, i0, j0);
        let b = self.cell_value(p, i0, j1);
        let c = self.cell_value(p, i1, j0);
        let d = self.cell_value(p, i1, j1);
        let mix = |x: f32, y: f32, z: f32, w: f32| {
            (x * (1.0 - wu) + y * wu) * (1.0 - wv) + (z * (1.0 - wu) + w * wu) * wv
        };
        self.to_rgb([0, 1, 2].map(|ch| mix(a[ch], b[ch], c[ch], d[ch])))
    }
}

#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Reconstructor for SvdField {
    fn point_count(&self) -> usize {
        self.means.len()
    }

    fn reconstruct_local(&self, point: usize, local: Vec3) -> [f32; 3] {
        match self.lookup {
            Lookup::Nearest => self.eval_nearest(point, local),
            Lookup::Bilinear => self.eval_bilinear(point, local),
        }
    }

    fn reconstruct_range(
        &self,
        cloud: &PointCloud,
        eye: Vec3,
        start: usize,
        out: &mut [[f32; 3]],
    ) -> Result<()> {
        let n = self.means.len();
        // The lookup is chosen once per batch, so each kernel is monomorphised on its own.
        match self.lookup {
            Lookup::Nearest => {
                for_each_view(cloud, n, eye, start, out, |p, l| self.eval_nearest(p, l))
            }
            Lookup::Bilinear => {
                for_each_view(cloud, n, eye, start, out, |p, l| self.eval_bilinear(p, l))
            }
        }
    }
}

impl Representation for SvdField {
    fn kind(&self) -> &'static str {
        KIND
    }

    fn stored_bytes(&self) -> u64 {
        plf_core::payload_bytes(self)
    }

    fn describe(&self) -> String {
        let t = match self.truncation {
            Truncation::Threshold { tau } => format!("tau={}%", tau * 100.0),
            Truncation::Fixed { k } => format!("k={k}"),
        };
        format!(
            "svd {}x{} {t} {} lookup, plan {}",
            self.rows, self.cols, self.lookup, self.plan
        )
    }

    fn as_any(&self) -> &dyn Any {
        self
    }
}
