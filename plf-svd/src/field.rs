//! The fitted SVD field: struct of arrays over all points, and its reconstruction.

use plf_color::ChannelPlan;
use plf_core::glam::Vec3;
use plf_core::lanes::{
    BlockViews, LANES, Lane, for_each_view_block_ahead_by, mat3_lanes, prefetch,
};
use plf_core::wide::f32x8;
use plf_core::{Budget, Error, PointCloud, Reconstructor, Representation, Result};
use serde::{Deserialize, Serialize};

use crate::grid::{MAX_GRID_SIDE, bilinear_cells, nearest_cell};
use crate::params::{Lookup, SvdQuantize, Truncation};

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
    /// The stored floats followed by [`LANES`] zeros (derived padding, not stored), so that a
    /// lookup reads a whole lane vector from any block start.
    pub(crate) data: Vec<f32>,
    /// Per block of [`LANES`] points, the index of its first point's first kept triplet over
    /// the field (the sum of K before it; derived, not stored; see [`SvdField::first`]). One
    /// per block rather than per point: a batch adds the K of the block's earlier points as
    /// it goes, and reads an eighth of the bytes.
    pub(crate) firsts: Vec<usize>,
    /// Per block of [`LANES`] points, bit k set when its point k has a rank above zero
    /// (derived, not stored): a batch skips the points and blocks that need only their mean
    /// without reading their ranks.
    pub(crate) ranked: Vec<u8>,
    /// Channels whose SVD did not converge and kept the mean only (derived from the fit, stored
    /// so that `inspect` can show it).
    pub(crate) fallbacks: u32,
    /// The coded forms (`quantize=q8|q6|q5|q4`): then `data` holds only its padding, and the
    /// factors are here.
    pub(crate) coded: Option<CodedFactors>,
    /// The per-point budget rule the ranks were chosen by (recorded for `inspect`; the ranks
    /// themselves are stored).
    pub(crate) budget: Budget,
    /// The conversion from the plan's space to RGB (none for an RGB plan, whose kernels
    /// then skip it).
    rgb: Option<[[f32; 3]; 3]>,
}

/// The factors of a coded field (`quantize=q8|q6|q5|q4`): `codes` in the layout of
/// [`SvdField`]'s `data` (one byte per value, the signed code q held as q + 127 whatever the
/// form's width, so that one kernel reads every form), and per point, per kept triplet t (in
/// the block's order: R's, then G's, then B's), the weight w_t by which the product of the two
/// codes is one term of the cell's value. Both padded with [`LANES`] values (not stored).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CodedFactors {
    pub(crate) form: SvdQuantize,
    pub(crate) codes: Vec<u8>,
    pub(crate) weights: Vec<f32>,
}

/// The zero of a code as a field holds it (and as the `q8` form stores it).
const Q8_ZERO: u8 = 127;

/// The serialised form of [`SvdField`] (format version 4 on): what is stored, without derived
/// data.
#[derive(Serialize, Deserialize)]
pub(crate) struct SvdFieldData {
    rows: u32,
    cols: u32,
    truncation: Truncation,
    lookup: Lookup,
    plan: ChannelPlan,
    fallbacks: u32,
    means: Vec<[f32; 3]>,
    ranks: Vec<[u16; 3]>,
    budget: Budget,
    factors: StoredFactors,
}

/// How the factors are stored.
#[derive(Serialize, Deserialize)]
enum StoredFactors {
    /// The values as f32.
    F32(Vec<f32>),
    /// The weights, then the codes (q + 127).
    Q8 { weights: Vec<f32>, codes: Vec<u8> },
    /// Codes of `bits` bits (6, 5 or 4): the weights, then the codes (q + Z, with
    /// Z = 2^(bits - 1) - 1) packed `bits` each from the lowest bit of the first byte up.
    Packed {
        bits: u8,
        weights: Vec<f32>,
        codes: Vec<u8>,
    },
}

impl StoredFactors {
    /// The stored form of the codes and weights of a field of form `form` (`codes` held as
    /// q + 127, without padding).
    fn of_codes(form: SvdQuantize, weights: Vec<f32>, codes: Vec<u8>) -> Self {
        let (Some(bits), Some(z)) = (form.bits(), form.peak_code()) else {
            unreachable!("a coded field's form is never f32");
        };
        if bits == 8 {
            return Self::Q8 { weights, codes };
        }
        let mut w = plf_core::bits::BitWriter::default();
        for &c in &codes {
            w.push(u32::from(c) + z - u32::from(Q8_ZERO), bits);
        }
        Self::Packed {
            bits: bits as u8,
            weights,
            codes: w.finish(),
        }
    }
}

/// The serialised form of versions 1 to 3: f32 factors only.
#[derive(Serialize, Deserialize)]
pub(crate) struct SvdFieldDataV3 {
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

/// `v` without its last [`LANES`] values (the padding).
fn unpadded<T>(mut v: Vec<T>) -> Vec<T> {
    v.truncate(v.len() - LANES);
    v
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
            budget: f.budget,
            factors: match f.coded {
                None => StoredFactors::F32(unpadded(f.data)),
                Some(q) => StoredFactors::of_codes(q.form, unpadded(q.weights), unpadded(q.codes)),
            },
        }
    }
}

impl TryFrom<SvdFieldData> for SvdField {
    type Error = Error;
    fn try_from(d: SvdFieldData) -> Result<Self> {
        d.budget
            .check()
            .map_err(|e| Error::Layout(format!("svd: stored budget: {e}")))?;
        let field = SvdField::from_factors(
            d.rows,
            d.cols,
            d.truncation,
            d.lookup,
            d.plan,
            d.means,
            d.ranks,
            d.factors,
            d.fallbacks,
        )?;
        Ok(field.with_budget(d.budget))
    }
}

impl TryFrom<SvdFieldDataV3> for SvdField {
    type Error = Error;
    fn try_from(d: SvdFieldDataV3) -> Result<Self> {
        SvdField::try_from(SvdFieldData {
            rows: d.rows,
            cols: d.cols,
            truncation: d.truncation,
            lookup: d.lookup,
            plan: d.plan,
            fallbacks: d.fallbacks,
            means: d.means,
            ranks: d.ranks,
            budget: Budget::Full,
            factors: StoredFactors::F32(d.data),
        })
    }
}

impl SvdField {
    /// Assemble and validate a field from its stored arrays (used by the fitter and the reader).
    ///
    /// # Errors
    /// [`Error::Layout`] when the grid is out of range, a rank exceeds min(m, n), the arrays
    /// disagree in length, a stored number is not finite, or the stored truncation is out of
    /// range (a threshold outside [0, 1] or NaN).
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
        let factors = StoredFactors::F32(data);
        Self::from_factors(
            rows, cols, truncation, lookup, plan, means, ranks, factors, fallbacks,
        )
    }

    /// As [`SvdField::from_parts`], with the factors in either stored form.
    ///
    /// # Errors
    /// As [`SvdField::from_parts`]; for the 8-bit form, [`Error::Layout`] when the codes or the
    /// weights disagree with the ranks in length, a code is 255 (codes are 0..=254), or a
    /// weight is not a finite value >= 0.
    #[allow(clippy::too_many_arguments)]
    fn from_factors(
        rows: u32,
        cols: u32,
        truncation: Truncation,
        lookup: Lookup,
        plan: ChannelPlan,
        means: Vec<[f32; 3]>,
        ranks: Vec<[u16; 3]>,
        factors: StoredFactors,
        fallbacks: u32,
    ) -> Result<Self> {
        let (firsts, at) = Self::check_layout(rows, cols, truncation, &means, &ranks)?;
        let ranked = ranks
            .chunks(LANES)
            .map(|block| {
                let mut bits = 0u8;
                for (k, r) in block.iter().enumerate() {
                    bits |= u8::from(r.iter().any(|&k| k != 0)) << k;
                }
                bits
            })
            .collect();
        let bad = |what: String| Err(Error::Layout(format!("svd: {what}")));
        let (data, coded) = match factors {
            StoredFactors::F32(mut data) => {
                if at != data.len() {
                    return bad(format!(
                        "ranks need {at} floats but the payload has {}",
                        data.len()
                    ));
                }
                if let Some(i) = data.iter().position(|x| !x.is_finite()) {
                    return bad(format!("payload float {i} is not finite"));
                }
                data.extend_from_slice(&[0.0; LANES]);
                (data, None)
            }
            StoredFactors::Q8 { weights, codes } => {
                if at != codes.len() {
                    return bad(format!(
                        "ranks need {at} codes but the payload has {}",
                        codes.len()
                    ));
                }
                if let Some(i) = codes.iter().position(|&c| c > 2 * Q8_ZERO) {
                    return bad(format!(
                        "code {i} is {} (codes are 0 to {})",
                        codes[i],
                        2 * Q8_ZERO
                    ));
                }
                let coded = Self::check_weights(&ranks, SvdQuantize::Q8, weights, codes)?;
                (vec![0.0; LANES], Some(coded))
            }
            StoredFactors::Packed {
                bits,
                weights,
                codes: packed,
            } => {
                let form = match SvdQuantize::of_bits(u32::from(bits)) {
                    Some(f) if bits < 8 => f,
                    _ => {
                        return bad(format!(
                            "packed codes of {bits} bits (they are 6, 5 or 4; 8-bit codes are stored unpacked)"
                        ));
                    }
                };
                let (bits, z) = (u32::from(bits), form.peak_code().unwrap_or(0));
                let need = (at * bits as usize).div_ceil(8);
                if packed.len() != need {
                    return bad(format!(
                        "ranks need {at} codes of {bits} bits ({need} bytes) but the payload has {} bytes",
                        packed.len()
                    ));
                }
                let mut reader = plf_core::bits::BitReader::new(&packed);
                let mut codes = Vec::with_capacity(at + LANES);
                for i in 0..at {
                    let c = reader.take(bits);
                    if c > 2 * z {
                        return bad(format!(
                            "code {i} is {c} (codes of {bits} bits are 0 to {})",
                            2 * z
                        ));
                    }
                    codes.push((c + u32::from(Q8_ZERO) - z) as u8);
                }
                if reader.rest() != 0 {
                    return bad(format!(
                        "the unused bits of the last code byte are {:#b}, not 0",
                        reader.rest()
                    ));
                }
                let coded = Self::check_weights(&ranks, form, weights, codes)?;
                (vec![0.0; LANES], Some(coded))
            }
        };
        Ok(Self {
            rows,
            cols,
            truncation,
            lookup,
            plan,
            means,
            ranks,
            data,
            firsts,
            ranked,
            fallbacks,
            coded,
            budget: Budget::Full,
            rgb: (plan.space() != plf_color::ColorSpace::Rgb).then(|| plan.space().to_rgb_matrix()),
        })
    }

    /// The weights of codes `codes` (held as q + 127, checked) of form `form`, checked against
    /// the ranks, with both padded.
    fn check_weights(
        ranks: &[[u16; 3]],
        form: SvdQuantize,
        mut weights: Vec<f32>,
        mut codes: Vec<u8>,
    ) -> Result<CodedFactors> {
        let bad = |what: String| Err(Error::Layout(format!("svd: {what}")));
        let triplets: usize = ranks
            .iter()
            .map(|r| r.iter().map(|&k| k as usize).sum::<usize>())
            .sum();
        if triplets != weights.len() {
            return bad(format!(
                "ranks need {triplets} weights but the payload has {}",
                weights.len()
            ));
        }
        if let Some(i) = weights.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
            return bad(format!(
                "weight {i} is {} (weights are finite and >= 0)",
                weights[i]
            ));
        }
        codes.extend_from_slice(&[Q8_ZERO; LANES]);
        weights.extend_from_slice(&[0.0; LANES]);
        Ok(CodedFactors {
            form,
            codes,
            weights,
        })
    }

    /// The checks both forms share; the offset of each point's block and their total length.
    fn check_layout(
        rows: u32,
        cols: u32,
        truncation: Truncation,
        means: &[[f32; 3]],
        ranks: &[[u16; 3]],
    ) -> Result<(Vec<usize>, usize)> {
        let (m, n) = (rows as usize, cols as usize);
        if m == 0 || n == 0 || m > MAX_GRID_SIDE || n > MAX_GRID_SIDE {
            return Err(Error::Layout(format!("svd grid {m}x{n} is out of range")));
        }
        match truncation {
            Truncation::Threshold { tau } if !(0.0..=1.0).contains(&tau) => {
                return Err(Error::Layout(format!(
                    "svd: stored threshold {tau} is not a finite value in [0, 1]"
                )));
            }
            _ => {}
        }
        if means.len() != ranks.len() {
            return Err(Error::Layout(format!(
                "svd: {} means but {} rank triples",
                means.len(),
                ranks.len()
            )));
        }
        let full = m.min(n);
        let mut firsts = Vec::with_capacity(ranks.len().div_ceil(LANES));
        let mut at = 0usize;
        for (p, r) in ranks.iter().enumerate() {
            if p % LANES == 0 {
                firsts.push(at / (m + n));
            }
            for &k in r {
                if k as usize > full {
                    return Err(Error::Layout(format!(
                        "svd: point {p} has rank {k} > min(m, n) = {full}"
                    )));
                }
                at += (m + n) * k as usize;
            }
        }
        if let Some(p) = means.iter().position(|v| v.iter().any(|c| !c.is_finite())) {
            return Err(Error::Layout(format!(
                "svd: point {p} has a non-finite mean"
            )));
        }
        if let Truncation::Threshold { tau } = truncation
            && !(0.0..=1.0).contains(&tau)
        {
            return Err(Error::Layout(format!(
                "svd: threshold {tau} is outside [0, 1]"
            )));
        }
        Ok((firsts, at))
    }

    /// This field with its factors stored as `form` (`docs/FORMAT.md`). For a coded form of
    /// b bits, with Z = 2^(b - 1) - 1 (127, 31, 15, 7): per point, channel and kept triplet t,
    /// the column u of U and the row v of Sigma V^T each coded as q = round(Z x / max|x|) (half
    /// away from zero; 0 where max|x| = 0), and the weight w_t = (max|u| / Z) (max|v| / Z) (in
    /// f64, rounded to f32): a cell's value is the mean plus the sum over t of q_u q_v w_t,
    /// within (max|u| max|v|) / Z (1 + 1/(2Z)) per triplet of the f32 form. A field already in
    /// `form` is returned as it is.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `quantize` when the field's factors are already codes
    /// of another form (codes are made from the f32 factors of a fit, never from other codes).
    pub fn quantized(&self, form: SvdQuantize) -> Result<SvdField> {
        if form == self.quantize() {
            return Ok(self.clone());
        }
        let Some(z) = form.peak_code().filter(|_| self.coded.is_none()) else {
            return Err(Error::InvalidParameter {
                name: "quantize",
                reason: format!(
                    "the field's factors are already {} codes, not f32 ones to store as {}",
                    self.quantize().name(),
                    form.name()
                ),
            });
        };
        let zf = f64::from(z);
        let m = self.rows as usize;
        let n = self.cols as usize;
        let data = self.data();
        let mut codes = vec![Q8_ZERO; data.len()];
        let mut weights = Vec::new();
        for p in 0..self.ranks.len() {
            let base = self.first(p) * (m + n);
            let k = self.total(p);
            for t in 0..k {
                let u = |i: usize| base + i * k + t;
                let v = |j: usize| base + (m + j) * k + t;
                let peak = |at: &dyn Fn(usize) -> usize, len: usize| {
                    (0..len).map(|i| data[at(i)].abs()).fold(0.0f32, f32::max)
                };
                let (pu, pv) = (peak(&u, m), peak(&v, n));
                let mut code = |at: &dyn Fn(usize) -> usize, len: usize, top: f32| {
                    for i in 0..len {
                        let q = if top > 0.0 {
                            (f64::from(data[at(i)]) / f64::from(top) * zf)
                                .round()
                                .clamp(-zf, zf) as i32
                        } else {
                            0
                        };
                        codes[at(i)] = (q + i32::from(Q8_ZERO)) as u8;
                    }
                };
                code(&u, m, pu);
                code(&v, n, pv);
                weights.push((f64::from(pu) / zf * (f64::from(pv) / zf)) as f32);
            }
        }
        Ok(Self::from_factors(
            self.rows,
            self.cols,
            self.truncation,
            self.lookup,
            self.plan,
            self.means.clone(),
            self.ranks.clone(),
            StoredFactors::of_codes(form, weights, codes),
            self.fallbacks,
        )
        .expect("codes and weights of a valid field are valid")
        .with_budget(self.budget))
    }

    /// This field, recorded as fitted under `budget` (the rule its ranks were chosen by).
    pub fn with_budget(mut self, budget: Budget) -> Self {
        self.budget = budget;
        self
    }

    /// The per-point budget rule the ranks were chosen by.
    pub fn budget(&self) -> Budget {
        self.budget
    }

    /// How the factors are stored.
    pub fn quantize(&self) -> SvdQuantize {
        self.coded.as_ref().map_or(SvdQuantize::F32, |q| q.form)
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
    /// The per-point blocks of U_k and (Sigma V^T)_k, point after point (see the type's docs);
    /// empty for a coded field (`quantize=q8|q6|q5|q4`), whose factors are codes.
    pub fn data(&self) -> &[f32] {
        &self.data[..self.data.len() - LANES]
    }
    /// Channels whose SVD fell back to the mean only (faer `NoConvergence`).
    pub fn fallbacks(&self) -> u32 {
        self.fallbacks
    }

    /// Value of point `p` at grid cell (i, j) in the plan's colour space (not converted to RGB).
    ///
    /// # Panics
    /// When an index is out of range (`p` past the last point, `i` past the last row, `j` past
    /// the last column).
    ///
    /// Without a data-dependent branch for the usual ranks (K = k_R + k_G + k_B <= 8): the
    /// K products of the row and the column are formed in one lane vector (lanes past K masked
    /// to zero) and summed per channel under lane masks, so that points of different ranks do
    /// not mispredict and the loads of neighbouring points overlap.
    #[inline]
    pub fn cell_value(&self, p: usize, i: usize, j: usize) -> [f32; 3] {
        assert!(
            i < self.rows as usize && j < self.cols as usize,
            "cell ({i}, {j}) of a {} x {} grid",
            self.rows,
            self.cols
        );
        let first = self.first(p);
        let terms = self.terms_of(p);
        let (row, col) = self.cell_offsets(terms, first, i, j);
        self.value_at(p, terms, row, col, first)
    }

    /// The index of point `p`'s first kept triplet over the field (the sum of K before it):
    /// its block starts at (m + n) times it in `data` (or the codes), its weights at it.
    #[inline(always)]
    fn first(&self, p: usize) -> usize {
        let block = p - p % LANES;
        let mut first = self.firsts[p / LANES];
        for q in block..p {
            first += self.total(q);
        }
        first
    }

    /// K = k_R + k_G + k_B of point `p`.
    #[inline(always)]
    fn total(&self, p: usize) -> usize {
        let r = self.ranks[p];
        r[0] as usize + r[1] as usize + r[2] as usize
    }

    /// Point `p`'s terms per channel: where its G and B terms start and how many it has.
    #[inline(always)]
    fn terms_of(&self, p: usize) -> Terms {
        // (No overflow: each rank is at most the grid's side, `check_layout`.)
        let r = self.ranks[p];
        let b = r[0] + r[1];
        Terms {
            g: r[0],
            b,
            total: b + r[2],
        }
    }

    /// Where the row `i` of U and the column `j` of Sigma V^T of a point of `terms` (whose
    /// first triplet is `first`) start in `data`.
    #[inline(always)]
    fn cell_offsets(&self, terms: Terms, first: usize, i: usize, j: usize) -> (usize, usize) {
        let m = self.rows as usize;
        let base = first * (m + self.cols as usize);
        (base + i * terms.total(), base + (m + j) * terms.total())
    }

    /// The value of point `p` (of `terms`) from its row and column at those offsets and its
    /// first triplet (see `cell_value`): [`cell_on`] on the portable lanes, as the bilinear
    /// batch takes each of its cells.
    #[inline(always)]
    fn value_at(&self, p: usize, terms: Terms, row: usize, col: usize, first: usize) -> [f32; 3] {
        let (mean, at) = (self.means[p], (row, col, first));
        match &self.coded {
            None => cell_on::<f32x8, _>((), Floats(&self.data), mean, terms, at),
            Some(q) => cell_on::<f32x8, _>((), q, mean, terms, at),
        }
    }

    #[inline]
    fn to_rgb(&self, c: [f32; 3]) -> [f32; 3] {
        match &self.rgb {
            Some(m) => plf_color::apply3(m, c),
            None => c,
        }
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

/// How a point's K = k_R + k_G + k_B terms divide among the channels: R's are its terms
/// 0..g, G's g..b, B's b..total (the block's order).
/// (16 bits each: K is at most three times the grid's side.)
#[derive(Clone, Copy, Debug, Default)]
struct Terms {
    g: u16,
    b: u16,
    total: u16,
}

impl Terms {
    /// K.
    #[inline(always)]
    fn total(self) -> usize {
        usize::from(self.total)
    }
}

/// `SPANS[a][b]`: the mask of lanes a..b (empty where b <= a), as float bits.
static SPANS: [[[f32; LANES]; LANES + 1]; LANES + 1] = {
    let set = f32::from_bits(u32::MAX);
    let mut spans = [[[0.0f32; LANES]; LANES + 1]; LANES + 1];
    let mut a = 0;
    while a <= LANES {
        let mut b = a;
        while b <= LANES {
            let mut k = a;
            while k < b {
                spans[a][b][k] = set;
                k += 1;
            }
            b += 1;
        }
        a += 1;
    }
    spans
};

/// The mask of the lanes a..b of the eight terms from the `t`-th of a point, for the terms
/// a..b of the point counted from its first (lanes past the eight or before zero left out).
#[inline(always)]
fn span<L: Lane>(isa: L::Isa, a: usize, b: usize, t: usize) -> L {
    L::new(
        isa,
        SPANS[a.saturating_sub(t).min(LANES)][b.saturating_sub(t).min(LANES)],
    )
}

/// A point's terms (of `terms`, from `factors`) summed per channel on lanes `L`, eight at a
/// time from its row's values at `row`, its column's at `col` and its weights from `first`
/// (the first eight from `windows`, those of these offsets): each eight masked to each
/// channel's lanes (a table of masks, [`SPANS`]), summed by [`Lane::sum_lanes3`] and, past the
/// first eight, added to the channel's sum, so that every kind of lanes gives the same bits.
#[inline(always)]
fn sums_on<L: Lane, F: Factors>(
    isa: L::Isa,
    factors: F,
    terms: Terms,
    windows: F::Windows,
    (row, col, first): (usize, usize, usize),
) -> [f32; 3] {
    if terms.total == 0 {
        return [0.0; 3];
    }
    // (No closure for the eight terms: one may be left as a call, compiled without the
    // kernel's instructions.)
    let mut sum = eight_terms::<L, F>(isa, terms, windows, 0);
    let mut t = LANES;
    while t < terms.total() {
        let windows = factors.windows(row + t, col + t, first + t);
        let part = eight_terms::<L, F>(isa, terms, windows, t);
        for (s, part) in sum.iter_mut().zip(part) {
            *s += part;
        }
        t += LANES;
    }
    sum
}

/// The sums per channel of the eight terms in `windows`, from the `t`-th of a point of
/// `terms` (of [`sums_on`]).
#[inline(always)]
fn eight_terms<L: Lane, F: Factors>(
    isa: L::Isa,
    Terms { g, b, total }: Terms,
    windows: F::Windows,
    t: usize,
) -> [f32; 3] {
    let (g, b, total) = (usize::from(g), usize::from(b), usize::from(total));
    let prod = F::terms::<L>(isa, windows);
    L::sum_lanes3([
        span::<L>(isa, 0, g, t) & prod,
        span::<L>(isa, g, b, t) & prod,
        span::<L>(isa, b, total, t) & prod,
    ])
}

/// The value of one cell of a point of `mean` and `terms` whose row, column and first triplet
/// are at `at`: its mean plus [`sums_on`] on lanes `L`.
#[inline(always)]
fn cell_on<L: Lane, F: Factors>(
    isa: L::Isa,
    factors: F,
    mean: [f32; 3],
    terms: Terms,
    at: (usize, usize, usize),
) -> [f32; 3] {
    let windows = factors.windows(at.0, at.1, at.2);
    let sum = sums_on::<L, F>(isa, factors, terms, windows, at);
    [mean[0] + sum[0], mean[1] + sum[1], mean[2] + sum[2]]
}

/// Lane `k` of three channel rows := `c`.
#[inline(always)]
fn set_lane(out: &mut [[f32; LANES]; 3], k: usize, c: [f32; 3]) {
    for (row, v) in out.iter_mut().zip(c) {
        row[k] = v;
    }
}

/// Blocks by which the nearest-lookup batch prefetches a block's rows and columns before it
/// reads them: at 1,000,000 points they come from memory, and two blocks (as the SH batch's
/// views) left the kernel waiting for them (`svd_probe q8 15 sparse 1000000`).
const PREFETCH_AHEAD: usize = 4;

/// What the first stage of a nearest-lookup batch hands the second for one block.
#[derive(Clone)]
struct Prepared<W> {
    /// Bit k set when lane k has a non-zero rank.
    ranked: u32,
    /// Per ranked lane, the windows its first eight terms are read from ([`Factors::windows`]:
    /// checked here, read without checks in the second stage); the offsets of its row of U
    /// and its column of Sigma V^T and its first triplet (where its weights start), from
    /// which any terms past eight are read; and its terms per channel (the ranks are read
    /// once a point).
    cells: [(W, (usize, usize, usize), Terms); LANES],
}

/// What the first stage of a bilinear-lookup batch hands the second for one block.
#[derive(Clone)]
struct PreparedBilinear<L> {
    /// Bit k set when lane k has a non-zero rank.
    ranked: u32,
    /// Per ranked lane, the offsets of its row i0 of U and its column j0 of Sigma V^T (its
    /// first triplet the second stage adds up again, as it goes through the block).
    cells: [(usize, usize); LANES],
    /// Per ranked lane, 1 when its row i1 is the next one (i1 = i0 + 1, not the last row
    /// again), plus 2 when its column j1 is: its row i1 and column j1 lie as many runs of K
    /// values on. (Offsets of all four would make the hand-over too large to be moved without
    /// a call to `memcpy`.)
    steps: [u8; LANES],
    /// Per lane, the weights of its second column and of its second row.
    weights: [L; 2],
}

/// A field's factors as its lookups read them, one type per stored form, so that a kernel is
/// made for each form with no test of the form inside it.
trait Factors: Copy {
    /// The windows of [`LANES`] values that eight terms of a point are read from, checked
    /// against the data's end when they are made and read without a check after.
    type Windows: Copy;

    /// The windows of eight terms of one point: from its row's values at `row`, its column's
    /// at `col` and (coded forms) its weights from `first` (its first triplet, plus how many
    /// of its terms come before these eight).
    ///
    /// # Panics
    /// As [`window`], when a window passes the end of the data, which a lookup of a cell in
    /// the grid never asks for.
    fn windows(self, row: usize, col: usize, first: usize) -> Self::Windows;

    /// The eight terms in `windows` on lanes `L`; lanes past the point's terms hold whatever
    /// follows, for the caller to mask.
    fn terms<L: Lane>(isa: L::Isa, windows: Self::Windows) -> L;

    /// [`prefetch`] the lines of `windows` (the first and the last value of each, as a window
    /// may straddle two lines; the lanes past a point's terms too, since the load of a window
    /// waits for all of its lines), the weights' only where `weights` is set: a lookup that
    /// reads two rows and columns of a point with the same weights (bilinear) prefetches its
    /// weights with one pair only.
    fn prefetch(windows: Self::Windows, weights: bool);
}

/// The f32 factors (`data`).
#[derive(Clone, Copy)]
struct Floats<'a>(&'a [f32]);

impl<'a> Factors for Floats<'a> {
    type Windows = (&'a [f32; LANES], &'a [f32; LANES]);

    #[inline(always)]
    fn windows(self, row: usize, col: usize, _first: usize) -> Self::Windows {
        (window(self.0, row), window(self.0, col))
    }

    #[inline(always)]
    fn terms<L: Lane>(isa: L::Isa, (row, col): Self::Windows) -> L {
        L::new(isa, *row) * L::new(isa, *col)
    }

    #[inline(always)]
    fn prefetch((row, col): Self::Windows, _weights: bool) {
        prefetch_window(row);
        prefetch_window(col);
    }
}

impl<'a> Factors for &'a CodedFactors {
    type Windows = (&'a [u8; LANES], &'a [u8; LANES], &'a [f32; LANES]);

    #[inline(always)]
    fn windows(self, row: usize, col: usize, first: usize) -> Self::Windows {
        (
            window(&self.codes, row),
            window(&self.codes, col),
            window(&self.weights, first),
        )
    }

    #[inline(always)]
    fn terms<L: Lane>(isa: L::Isa, (row, col, weights): Self::Windows) -> L {
        let z = L::splat(isa, f32::from(Q8_ZERO));
        let a = L::from_bytes(isa, *row) - z;
        let b = L::from_bytes(isa, *col) - z;
        // The product of the codes is exact (|q_u q_v| <= 127^2), then weighted.
        (a * b) * L::new(isa, *weights)
    }

    #[inline(always)]
    fn prefetch((row, col, weights): Self::Windows, with_weights: bool) {
        prefetch_window(row);
        prefetch_window(col);
        if with_weights {
            prefetch_window(weights);
        }
    }
}

/// The window of [`LANES`] values of `data` from `at`.
///
/// # Panics
/// When fewer than eight follow `at`, which a lookup of a cell in the grid never asks for: a
/// point's runs lie within the data, whose last run is followed by [`LANES`] values of
/// padding, and a run of K values is read eight at a time from its start while fewer than K
/// have been read.
#[inline(always)]
fn window<T>(data: &[T], at: usize) -> &[T; LANES] {
    // (A range that overflows is empty, so refused too.)
    match data
        .get(at..at.wrapping_add(LANES))
        .and_then(|w| <&[T; LANES]>::try_from(w).ok())
    {
        Some(window) => window,
        None => panic!("a window of {LANES} values from {at} of {}", data.len()),
    }
}

/// [`prefetch`] the lines of `window`: its first and its last value's.
#[inline(always)]
fn prefetch_window<T>(window: &[T; LANES]) {
    prefetch(&window[0]);
    prefetch(&window[LANES - 1]);
}

/// [`nearest_cell`] of eight coordinates, with the same arithmetic per lane (`x` in [-1, 1], so
/// `f` >= 0 and truncation equals the scalar conversion).
#[inline(always)]
fn nearest_cells<L: Lane>(x: L, count: u32) -> [usize; LANES] {
    let isa = x.isa();
    let f = (x + L::one(isa)) * L::splat(isa, 0.5) * L::splat(isa, count as f32);
    let top = L::splat(isa, (count - 1) as f32);
    let cells = f.max(L::zero(isa)).min(top).trunc_to_i32s();
    // (A plain loop: `map` may be left as a call in the kernel.)
    let mut out = [0usize; LANES];
    for (o, c) in out.iter_mut().zip(cells) {
        *o = c as usize;
    }
    out
}

/// [`bilinear_cells`] of eight coordinates, with the same arithmetic per lane (`x` finite):
/// each lane's first and second cell, and the second's weight.
#[inline(always)]
fn bilinear_cells_lanes<L: Lane>(x: L, count: u32) -> ([usize; LANES], [usize; LANES], L) {
    let isa = x.isa();
    let half = L::splat(isa, 0.5);
    let f = (x + L::one(isa)) * half * L::splat(isa, count as f32) - half;
    // As `f32::clamp`: below zero zero, above the top the top, else itself (so -0 stays -0).
    let (zero, top) = (L::zero(isa), L::splat(isa, (count - 1) as f32));
    let f = f.simd_lt(zero).select(zero, f);
    let f = f.simd_gt(top).select(top, f);
    let cells = f.trunc_to_i32s();
    let last = count as usize - 1;
    let (mut first, mut second, mut at) = ([0usize; LANES], [0usize; LANES], [0.0f32; LANES]);
    // (A plain loop: `map` may be left as a call in the kernel.)
    for k in 0..LANES {
        first[k] = cells[k] as usize;
        second[k] = (first[k] + 1).min(last);
        at[k] = first[k] as f32;
    }
    (first, second, f - L::new(isa, at))
}

impl SvdField {
    /// The first stage of the nearest-lookup batch for block `b`, into `prepared`: the lanes
    /// of non-zero rank (a bit mask), their cell offsets (the other lanes' left as they were),
    /// and a prefetch of the row and the column each will read. Lanes of rank zero need only
    /// their mean, and a block of only those no views.
    #[inline(always)]
    fn prepare_block_nearest<L: Lane, F: Factors>(
        &self,
        factors: F,
        b: usize,
        views: BlockViews<'_, L>,
        prepared: &mut Prepared<F::Windows>,
    ) {
        let base = b * LANES;
        let ranked = u32::from(self.ranked.get(b).copied().unwrap_or(0));
        prepared.ranked = ranked;
        let cells = &mut prepared.cells;
        if ranked != 0 {
            // A block without a ranked point needs no view directions.
            let v = views.get();
            let (i, j) = (nearest_cells(v.y, self.rows), nearest_cells(v.x, self.cols));
            // The points of rank zero add nothing to the block's count of triplets.
            let mut first = self.firsts[b];
            let mut todo = ranked;
            while todo != 0 {
                let k = todo.trailing_zeros() as usize;
                todo &= todo - 1;
                let terms = self.terms_of(base + k);
                let (row, col) = self.cell_offsets(terms, first, i[k], j[k]);
                let windows = factors.windows(row, col, first);
                F::prefetch(windows, true);
                cells[k] = (windows, (row, col, first), terms);
                first += terms.total();
            }
        }
    }

    /// The means of block `b`'s points as lanes (zeros past the last point).
    #[inline(always)]
    fn mean_lanes<L: Lane>(&self, isa: L::Isa, b: usize) -> [L; 3] {
        let at = 3 * LANES * b;
        let flat = self.means.as_flattened();
        match flat.get(at..at + 3 * LANES).and_then(|m| m.try_into().ok()) {
            Some(block) => L::from_xyz(isa, block),
            None => {
                let mut block = [0.0f32; 3 * LANES];
                let rest = &flat[at.min(flat.len())..];
                block[..rest.len()].copy_from_slice(rest);
                L::from_xyz(isa, &block)
            }
        }
    }

    /// The second stage: the eight points of block `b` from their prepared offsets, each
    /// point's sums by the scalar path's arithmetic on lanes `L` and added to the block's
    /// means, so that the batch and the single-point call agree bit for bit.
    #[inline(always)]
    fn eval_block_nearest<L: Lane, F: Factors>(
        &self,
        isa: L::Isa,
        factors: F,
        b: usize,
        prepared: &Prepared<F::Windows>,
    ) -> [L; 3] {
        let mean = self.mean_lanes::<L>(isa, b);
        let mut sums = [[0.0f32; LANES]; 3];
        let mut todo = prepared.ranked;
        while todo != 0 {
            let k = todo.trailing_zeros() as usize;
            todo &= todo - 1;
            let (windows, at, terms) = prepared.cells[k];
            set_lane(
                &mut sums,
                k,
                sums_on::<L, F>(isa, factors, terms, windows, at),
            );
        }
        let [r, g, bl] = [0, 1, 2].map(|c| mean[c] + L::new(isa, sums[c]));
        match &self.rgb {
            Some(m) => mat3_lanes(m, [r, g, bl]),
            None => [r, g, bl],
        }
    }

    /// The first stage of the bilinear-lookup batch for block `b`, into `prepared`: its
    /// lanes' two columns and two rows and their weights, and for its ranked lanes the
    /// offsets of those rows and columns, prefetched (the other lanes' left as they were).
    /// Every lane needs its weights, so every block its views.
    #[inline(always)]
    fn prepare_block_bilinear<L: Lane, F: Factors>(
        &self,
        factors: F,
        b: usize,
        views: BlockViews<'_, L>,
        prepared: &mut PreparedBilinear<L>,
    ) {
        let v = views.get();
        let (j0, j1, wu) = bilinear_cells_lanes(v.x, self.cols);
        let (i0, i1, wv) = bilinear_cells_lanes(v.y, self.rows);
        let base = b * LANES;
        let ranked = u32::from(self.ranked.get(b).copied().unwrap_or(0));
        prepared.ranked = ranked;
        prepared.weights = [wu, wv];
        let (cells, steps) = (&mut prepared.cells, &mut prepared.steps);
        if ranked != 0 {
            let mut first = self.firsts[b];
            let mut todo = ranked;
            while todo != 0 {
                let k = todo.trailing_zeros() as usize;
                todo &= todo - 1;
                let terms = self.terms_of(base + k);
                let total = terms.total();
                let (row0, col0) = self.cell_offsets(terms, first, i0[k], j0[k]);
                let (di, dj) = (i1[k] - i0[k], j1[k] - j0[k]);
                let (row1, col1) = (row0 + di * total, col0 + dj * total);
                F::prefetch(factors.windows(row0, col0, first), true);
                F::prefetch(factors.windows(row1, col1, first), false);
                cells[k] = (row0, col0);
                steps[k] = (di + 2 * dj) as u8;
                first += total;
            }
        }
    }

    /// The second stage: the four cells of each point of block `b` (its mean plus, for a
    /// ranked point, [`sums_on`] at each), mixed by its weights in the lanes: the
    /// scalar path's operations lane by lane, so the batch and the single-point call agree
    /// bit for bit.
    #[inline(always)]
    fn eval_block_bilinear<L: Lane, F: Factors>(
        &self,
        isa: L::Isa,
        factors: F,
        b: usize,
        prepared: &PreparedBilinear<L>,
    ) -> [L; 3] {
        let mean = self.mean_lanes::<L>(isa, b);
        let [wu, wv] = prepared.weights;
        let one = L::one(isa);
        let (nu, nv) = (one - wu, one - wv);
        // Every lane as a point of rank zero first: its four cells its mean plus the zeros
        // `sums_on` gives such a point. (Plain loops: `map` may be left as a call in the
        // kernel.)
        let zero = L::zero(isa);
        let mut mixed = mean;
        for (mixed, &mean) in mixed.iter_mut().zip(&mean) {
            let m = mean + zero;
            *mixed = (m * nu + m * wu) * nv + (m * nu + m * wu) * wv;
        }
        let mut todo = prepared.ranked;
        if todo != 0 {
            // Then each ranked lane from its cells (i0, j0), (i0, j1), (i1, j0), (i1, j1),
            // mixed by the same operations one lane at a time.
            let mut lanes = [[0.0f32; LANES]; 3];
            for (lanes, mixed) in lanes.iter_mut().zip(&mixed) {
                *lanes = mixed.to_array();
            }
            let (wu, wv) = (wu.to_array(), wv.to_array());
            // The points of rank zero add nothing to the block's count of triplets.
            let mut first = self.firsts[b];
            while todo != 0 {
                let k = todo.trailing_zeros() as usize;
                todo &= todo - 1;
                let p = b * LANES + k;
                let terms = self.terms_of(p);
                let total = terms.total();
                let ((row0, col0), step) = (prepared.cells[k], usize::from(prepared.steps[k]));
                let (row1, col1) = (row0 + (step & 1) * total, col0 + (step >> 1) * total);
                let mean = self.means[p];
                // (No closure for a cell: one may be left as a call, compiled without the
                // kernel's instructions, which made this batch several times slower.)
                let a = cell_on::<L, F>(isa, factors, mean, terms, (row0, col0, first));
                let bb = cell_on::<L, F>(isa, factors, mean, terms, (row0, col1, first));
                let c = cell_on::<L, F>(isa, factors, mean, terms, (row1, col0, first));
                let d = cell_on::<L, F>(isa, factors, mean, terms, (row1, col1, first));
                let (u, v) = (wu[k], wv[k]);
                for (ch, lanes) in lanes.iter_mut().enumerate() {
                    lanes[k] = (a[ch] * (1.0 - u) + bb[ch] * u) * (1.0 - v)
                        + (c[ch] * (1.0 - u) + d[ch] * u) * v;
                }
                first += total;
            }
            for (mixed, lanes) in mixed.iter_mut().zip(lanes) {
                *mixed = L::new(isa, lanes);
            }
        }
        match &self.rgb {
            Some(m) => mat3_lanes(m, mixed),
            None => mixed,
        }
    }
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
        self.dispatch_batch(plf_core::lanes::lane_isa(), cloud, eye, start, out)
    }
}

plf_core::range_batch! {
    /// One batch of [`SvdField::reconstruct_range`], run by [`plf_core::lanes::dispatch_on`]
    /// on the best lanes of the CPU: of the bilinear lookup when `BILINEAR`, else of the
    /// nearest. A task of its own per lookup, so that each lookup's kernels are compiled apart
    /// (the nearest one lost registers to the bilinear one's beside it).
    struct Batch<const BILINEAR: bool> for SvdField;
    kind(field) = field.lookup == Lookup::Bilinear;
    kinds [false] else true;
}

impl<const BILINEAR: bool> Batch<'_, BILINEAR> {
    /// The batch on lanes `L`; the stored form is chosen once per batch, so each kernel is
    /// monomorphised on its own.
    #[inline(always)]
    fn run_on<L: Lane>(self, isa: L::Isa) -> Result<()> {
        let Self {
            field,
            cloud,
            eye,
            start,
            out,
        } = self;
        /// The nearest-lookup batch on the factors of one stored form.
        #[inline(always)]
        fn nearest<L: Lane, F: Factors>(
            field: &SvdField,
            factors: F,
            isa: L::Isa,
            cloud: &PointCloud,
            (eye, start): (Vec3, usize),
            out: &mut [[f32; 3]],
        ) -> Result<()> {
            for_each_view_block_ahead_by::<PREFETCH_AHEAD, L, _, _, _>(
                isa,
                cloud,
                field.means.len(),
                eye,
                start,
                out,
                Prepared {
                    ranked: 0,
                    // (Any windows: only ranked lanes' are read, each made first.)
                    cells: [(factors.windows(0, 0, 0), (0, 0, 0), Terms::default()); LANES],
                },
                #[inline(always)]
                |b, views: BlockViews<'_, L>, prepared: &mut Prepared<F::Windows>| {
                    field.prepare_block_nearest(factors, b, views, prepared);
                },
                #[inline(always)]
                |b, cells| field.eval_block_nearest(isa, factors, b, cells),
            )
        }
        /// The bilinear-lookup batch on the factors of one stored form.
        #[inline(always)]
        fn bilinear<L: Lane, F: Factors>(
            field: &SvdField,
            factors: F,
            isa: L::Isa,
            cloud: &PointCloud,
            (eye, start): (Vec3, usize),
            out: &mut [[f32; 3]],
        ) -> Result<()> {
            for_each_view_block_ahead_by::<PREFETCH_AHEAD, L, _, _, _>(
                isa,
                cloud,
                field.means.len(),
                eye,
                start,
                out,
                PreparedBilinear {
                    ranked: 0,
                    cells: [(0, 0); LANES],
                    steps: [0; LANES],
                    weights: [L::zero(isa); 2],
                },
                #[inline(always)]
                |b, views: BlockViews<'_, L>, prepared: &mut PreparedBilinear<L>| {
                    field.prepare_block_bilinear(factors, b, views, prepared);
                },
                #[inline(always)]
                |b, prepared| field.eval_block_bilinear(isa, factors, b, prepared),
            )
        }
        match (BILINEAR, &field.coded) {
            (false, None) => {
                nearest::<L, _>(field, Floats(&field.data), isa, cloud, (eye, start), out)
            }
            (false, Some(q)) => nearest::<L, _>(field, q, isa, cloud, (eye, start), out),
            (true, None) => {
                bilinear::<L, _>(field, Floats(&field.data), isa, cloud, (eye, start), out)
            }
            (true, Some(q)) => bilinear::<L, _>(field, q, isa, cloud, (eye, start), out),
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
        let mut q = match self.quantize() {
            SvdQuantize::F32 => String::new(),
            form => format!(" {}", form.name()),
        };
        if self.budget != Budget::Full {
            q += &format!(" budget={}", self.budget.name());
        }
        format!(
            "svd {}x{} {t} {} lookup{q}, plan {}",
            self.rows, self.cols, self.lookup, self.plan
        )
    }

    fn channel_summary(&self) -> Vec<plf_core::ChannelSummary> {
        let names = self.plan().space().channel_names();
        names
            .iter()
            .enumerate()
            .map(|(c, &channel)| {
                let ranks = self.ranks().iter().map(|r| r[c]);
                let n = self.ranks().len().max(1) as f64;
                let mean = ranks.clone().map(f64::from).sum::<f64>() / n;
                let max = ranks.clone().max().unwrap_or(0);
                let at = |k: u16| ranks.clone().filter(|&r| r == k).count() as f64;
                plf_core::ChannelSummary {
                    channel,
                    figures: vec![
                        ("mean_rank", mean),
                        ("max_rank", f64::from(max)),
                        ("points_at_rank_0", at(0)),
                        ("points_at_rank_1", at(1)),
                        ("points_at_rank_2", at(2)),
                        (
                            "points_above_rank_2",
                            self.ranks().len() as f64 - at(0) - at(1) - at(2),
                        ),
                    ],
                }
            })
            .collect()
    }

    fn resampling_count(&self) -> Option<usize> {
        Some(self.rows() * self.cols())
    }

    fn reordered(&self, order: &[usize]) -> Option<Box<dyn Representation>> {
        let base = self.ranks().len();
        let (m, cols) = (self.rows(), self.cols());
        let mut starts = Vec::with_capacity(base + 1);
        starts.push(0usize);
        for r in self.ranks() {
            let len: usize = r.iter().map(|&k| (m + cols) * k as usize).sum();
            starts.push(starts[starts.len() - 1] + len);
        }
        let means = order.iter().map(|&p| self.means()[p]).collect();
        let ranks = order.iter().map(|&p| self.ranks()[p]).collect();
        // The count of channels that kept their mean is the field's when every point is kept
        // once; of a selection (a tiling) it is not known.
        let mut seen = vec![false; base];
        let permutation = order.len() == base
            && order
                .iter()
                .all(|&p| !std::mem::replace(&mut seen[p], true));
        let fallbacks = if permutation { self.fallbacks() } else { 0 };
        let (t, lookup, plan) = (self.truncation(), self.lookup(), self.plan());
        let (rows, n) = (m as u32, cols as u32);
        let field = match &self.coded {
            None => {
                let mut data = Vec::new();
                for &p in order {
                    data.extend_from_slice(&self.data()[starts[p]..starts[p + 1]]);
                }
                SvdField::from_parts(rows, n, t, lookup, plan, means, ranks, data, fallbacks)
            }
            Some(q) => {
                let (mut codes, mut weights) = (Vec::new(), Vec::new());
                let per = m + cols;
                for &p in order {
                    codes.extend_from_slice(&q.codes[starts[p]..starts[p + 1]]);
                    weights.extend_from_slice(&q.weights[starts[p] / per..starts[p + 1] / per]);
                }
                let q = StoredFactors::of_codes(q.form, weights, codes);
                SvdField::from_factors(rows, n, t, lookup, plan, means, ranks, q, fallbacks)
            }
        }
        .ok()?;
        Some(Box::new(field.with_budget(self.budget)))
    }

    fn bytes_read_per_point(&self) -> Option<f64> {
        let n = self.ranks().len().max(1) as f64;
        let (mut ranked, mut k) = (0.0, 0.0);
        for r in self.ranks() {
            let total = f64::from(r[0]) + f64::from(r[1]) + f64::from(r[2]);
            ranked += f64::from(u8::from(total > 0.0));
            k += total;
        }
        // Every point's mean (12) and, per block of eight, its mask of ranked points (1) and
        // its first triplet (8); a ranked point's ranks (6), and its rows of U and columns of
        // Sigma V^T, one of each for the nearest lookup and two for bilinear (2 K or 4 K
        // floats; in a coded form as many codes, a byte each in memory whatever the form's
        // width, and K weights).
        let runs = match self.lookup {
            Lookup::Nearest => 2.0,
            Lookup::Bilinear => 4.0,
        };
        let factors = if self.coded.is_some() {
            runs + 4.0
        } else {
            4.0 * runs
        };
        Some(12.0 + 9.0 / LANES as f64 + (6.0 * ranked + factors * k) / n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plf_color::ColorSpace;

    /// A field of `points` points with ranks 0 to 4 per channel (K up to 12, so the lane loop
    /// runs more than once), its second block of eight of rank zero only (a block whose views
    /// the nearest batch skips), a partial last block, and its cloud.
    fn field(points: usize, lookup: Lookup) -> (SvdField, PointCloud) {
        field_in(points, lookup, ColorSpace::Yiq)
    }

    /// [`field`] with its channels in `space` (RGB: kernels without a colour matrix).
    fn field_in(points: usize, lookup: Lookup, space: ColorSpace) -> (SvdField, PointCloud) {
        let (m, n) = (6usize, 5usize);
        let ranks: Vec<[u16; 3]> = (0..points)
            .map(|p| match p {
                8..16 => [0; 3],
                _ => [(p % 5) as u16, ((p / 2) % 3) as u16, ((p * 7) % 5) as u16],
            })
            .collect();
        let floats: usize = ranks
            .iter()
            .map(|r| (m + n) * r.iter().map(|&k| k as usize).sum::<usize>())
            .sum();
        let data = (0..floats)
            .map(|i| ((i * 31) % 97) as f32 / 97.0 - 0.5)
            .collect();
        let means = (0..points)
            .map(|p| [p as f32 * 0.01, -0.0, 0.5 - p as f32 * 0.02])
            .collect();
        let f = SvdField::from_parts(
            m as u32,
            n as u32,
            Truncation::Fixed { k: 4 },
            lookup,
            ChannelPlan::new(space, [4, 3, 4]),
            means,
            ranks,
            data,
            0,
        )
        .unwrap();
        let positions = (0..points)
            .map(|p| {
                let t = p as f32 * 0.7;
                Vec3::new(t.cos(), t.sin(), 0.1 * t - 1.0)
            })
            .collect();
        let normals = (0..points)
            .map(|p| {
                let t = p as f32 * 1.3;
                Vec3::new(t.sin(), 0.5, t.cos())
            })
            .collect();
        (f, PointCloud::new(positions, normals).unwrap())
    }

    /// Both lookups, each on a field in YIQ (a colour matrix) and in RGB (none).
    fn lookups_and_spaces() -> impl Iterator<Item = (Lookup, ColorSpace)> {
        [Lookup::Nearest, Lookup::Bilinear]
            .into_iter()
            .flat_map(|l| [ColorSpace::Yiq, ColorSpace::Rgb].map(|s| (l, s)))
    }

    #[test]
    fn both_kinds_of_lanes_give_the_same_bits() {
        use plf_core::lanes::LaneIsa;
        for (lookup, space) in lookups_and_spaces() {
            let (f32_field, cloud) = field_in(37, lookup, space);
            for f in SvdQuantize::ALL.map(|q| f32_field.quantized(q).unwrap()) {
                for eye in [Vec3::new(3.0, 2.0, 1.0), Vec3::new(-0.2, 0.1, -4.0)] {
                    let run = |isa| {
                        let mut out = vec![[f32::NAN; 3]; 33];
                        f.dispatch_batch(isa, &cloud, eye, 3, &mut out).unwrap();
                        out.iter()
                            .flatten()
                            .map(|v| v.to_bits())
                            .collect::<Vec<_>>()
                    };
                    assert_eq!(
                        run(LaneIsa::Portable),
                        run(LaneIsa::X86V3),
                        "{lookup:?}, {space:?}, {}",
                        f.describe()
                    );
                }
            }
        }
    }

    #[test]
    fn lane_kernels_equal_the_scalar_path_bit_for_bit_for_every_range() {
        for (lookup, space) in lookups_and_spaces() {
            let (f, cloud) = field_in(37, lookup, space);
            for eye in [
                Vec3::new(3.0, 2.0, 1.0),
                Vec3::new(-0.2, 0.1, -4.0),
                Vec3::ZERO,
            ] {
                let want: Vec<[u32; 3]> = (0..37)
                    .map(|p| {
                        let d = eye - cloud.positions()[p];
                        f.reconstruct_direction(&cloud, p, d)
                            .unwrap()
                            .map(f32::to_bits)
                    })
                    .collect();
                // Unaligned starts and ends, single points, the whole field.
                for (start, len) in [(0, 37), (3, 9), (8, 8), (13, 1), (30, 7), (36, 1)] {
                    let mut out = vec![[0.0f32; 3]; len];
                    f.reconstruct_range(&cloud, eye, start, &mut out).unwrap();
                    for (k, c) in out.iter().enumerate() {
                        assert_eq!(
                            c.map(f32::to_bits),
                            want[start + k],
                            "{lookup:?}, {space:?}, eye {eye}, range {start}+{len}, point {}",
                            start + k
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn every_coded_form_keeps_the_kernels_bit_identical_and_each_cell_within_its_bound() {
        for (lookup, form) in [Lookup::Nearest, Lookup::Bilinear]
            .into_iter()
            .flat_map(|l| SvdQuantize::ALL[1..].iter().map(move |&q| (l, q)))
        {
            let (f32_field, cloud) = field(37, lookup);
            let f = f32_field.quantized(form).unwrap();
            assert_eq!(f.quantize(), form);
            let name = format!(" {}", form.name());
            assert!(f.describe().contains(&name), "{}", f.describe());
            let z = f64::from(form.peak_code().unwrap());
            for eye in [Vec3::new(3.0, 2.0, 1.0), Vec3::new(-0.2, 0.1, -4.0)] {
                let want: Vec<[u32; 3]> = (0..37)
                    .map(|p| {
                        let d = eye - cloud.positions()[p];
                        f.reconstruct_direction(&cloud, p, d)
                            .unwrap()
                            .map(f32::to_bits)
                    })
                    .collect();
                for (start, len) in [(0, 37), (3, 9), (13, 1), (30, 7)] {
                    let mut out = vec![[0.0f32; 3]; len];
                    f.reconstruct_range(&cloud, eye, start, &mut out).unwrap();
                    for (k, c) in out.iter().enumerate() {
                        assert_eq!(
                            c.map(f32::to_bits),
                            want[start + k],
                            "{lookup:?} {form:?} point {}",
                            start + k
                        );
                    }
                }
            }
            // Each cell within the sum over its triplets of (max|u| max|v|) / Z (1 + 1/(2Z)),
            // plus the rounding of the sums.
            let (m, n) = (f.rows(), f.cols());
            for p in 0..37 {
                let k = f.total(p);
                let base = f32_field.first(p) * (m + n);
                let d = f32_field.data();
                let ranks = f.ranks()[p];
                for i in 0..m {
                    for j in 0..n {
                        let (a, b) = (f32_field.cell_value(p, i, j), f.cell_value(p, i, j));
                        let mut bound = [0.0f64; 3];
                        let mut scale = [0.0f64; 3];
                        for t in 0..k {
                            let c = if t < ranks[0] as usize {
                                0
                            } else if t < (ranks[0] + ranks[1]) as usize {
                                1
                            } else {
                                2
                            };
                            let pu = (0..m)
                                .map(|r| d[base + r * k + t].abs())
                                .fold(0.0f32, f32::max);
                            let pv = (0..n)
                                .map(|r| d[base + (m + r) * k + t].abs())
                                .fold(0.0f32, f32::max);
                            bound[c] += f64::from(pu) * f64::from(pv) / z * (1.0 + 1.0 / (2.0 * z));
                            scale[c] += f64::from(pu) * f64::from(pv);
                        }
                        for c in 0..3 {
                            let slack =
                                16.0 * f64::from(f32::EPSILON) * (scale[c] + f64::from(a[c].abs()));
                            let err = (f64::from(a[c]) - f64::from(b[c])).abs();
                            assert!(
                                err <= bound[c] + slack,
                                "{form:?} point {p} cell ({i}, {j}) channel {c}: {err} > {}",
                                bound[c]
                            );
                        }
                    }
                }
            }
            // The stored form round trips, and quantising again changes nothing.
            let back: SvdField = postcard::from_bytes(&postcard::to_allocvec(&f).unwrap()).unwrap();
            assert_eq!(back, f);
            assert_eq!(f.quantized(form).unwrap(), f);
            assert!(f.stored_bytes() * 2 < f32_field.stored_bytes());
            // Codes are made from f32 factors only.
            let other = SvdQuantize::ALL[1..].iter().find(|&&q| q != form).unwrap();
            let e = f.quantized(*other).unwrap_err().to_string();
            assert!(e.contains("already") && e.contains(form.name()), "{e}");
            assert!(f.quantized(SvdQuantize::F32).is_err());
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]

        /// Every coded form of any field: each cell within its bound of the f32 form, the
        /// stored form read back as the same field, and quantising again a no-op.
        #[test]
        fn every_coded_form_of_any_field_keeps_its_bound_and_round_trips(
            m in 1usize..7,
            n in 1usize..7,
            points in 1usize..12,
            seed in proptest::prelude::any::<u64>(),
            scale in proptest::prop_oneof![proptest::strategy::Just(1e-3f32), proptest::strategy::Just(1.0), proptest::strategy::Just(1e3)],
            form in proptest::sample::select(SvdQuantize::ALL[1..].to_vec()),
        ) {
            let mut state = seed | 1;
            let mut next = move || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64
            };
            let full = m.min(n) as u16;
            let ranks: Vec<[u16; 3]> = (0..points)
                .map(|_| std::array::from_fn(|_| (next() * f64::from(full + 1)) as u16 % (full + 1)))
                .collect();
            let values: usize = ranks.iter().map(|r| r.iter().map(|&k| k as usize).sum::<usize>()).sum();
            // Some values exactly 0, the rest spread over [-scale, scale].
            let data: Vec<f32> = (0..values * (m + n))
                .map(|_| if next() < 0.1 { 0.0 } else { (2.0 * next() - 1.0) as f32 * scale })
                .collect();
            let f32_field = SvdField::from_parts(
                m as u32,
                n as u32,
                Truncation::Fixed { k: u32::from(full) },
                Lookup::Nearest,
                ChannelPlan::rgb(u32::MAX),
                vec![[0.25; 3]; points],
                ranks.clone(),
                data,
                0,
            )
            .unwrap();
            let f = f32_field.quantized(form).unwrap();
            let z = f64::from(form.peak_code().unwrap());
            let d = f32_field.data();
            for (p, r) in ranks.iter().enumerate() {
                let k = f.total(p);
                let base = f32_field.first(p) * (m + n);
                for i in 0..m {
                    for j in 0..n {
                        let (a, b) = (f32_field.cell_value(p, i, j), f.cell_value(p, i, j));
                        let (mut bound, mut size) = ([0.0f64; 3], [0.0f64; 3]);
                        for t in 0..k {
                            let c = usize::from(t >= r[0] as usize)
                                + usize::from(t >= (r[0] + r[1]) as usize);
                            let peak = |at: &dyn Fn(usize) -> usize, len: usize| {
                                (0..len).map(|r| f64::from(d[at(r)].abs())).fold(0.0, f64::max)
                            };
                            let pu = peak(&|r| base + r * k + t, m);
                            let pv = peak(&|r| base + (m + r) * k + t, n);
                            bound[c] += pu * pv / z * (1.0 + 1.0 / (2.0 * z));
                            size[c] += pu * pv;
                        }
                        for c in 0..3 {
                            // The f32 sums' rounding, on the scale of the terms.
                            let slack = 16.0 * f64::from(f32::EPSILON) * (size[c] + f64::from(a[c].abs()));
                            let err = (f64::from(a[c]) - f64::from(b[c])).abs();
                            proptest::prop_assert!(
                                err <= bound[c] + slack,
                                "{:?} point {} cell ({}, {}) channel {}: {} > {}", form, p, i, j, c, err, bound[c]
                            );
                        }
                    }
                }
            }
            let back: SvdField = postcard::from_bytes(&postcard::to_allocvec(&f).unwrap()).unwrap();
            proptest::prop_assert_eq!(&back, &f);
            proptest::prop_assert_eq!(&f.quantized(form).unwrap(), &f);
        }
    }

    #[test]
    fn damaged_8_bit_factors_are_refused_by_name() {
        let (f, _) = field(11, Lookup::Nearest);
        let q = f.quantized(SvdQuantize::Q8).unwrap();
        // The stored form as a reader gets it, edited.
        let read = |edit: &dyn Fn(&mut Vec<f32>, &mut Vec<u8>)| {
            let mut d = SvdFieldData::from(q.clone());
            let StoredFactors::Q8 { weights, codes } = &mut d.factors else {
                panic!("an 8-bit field");
            };
            edit(weights, codes);
            SvdField::try_from(d)
        };
        let refused = |edit: &dyn Fn(&mut Vec<f32>, &mut Vec<u8>)| {
            read(edit).map(|_| ()).unwrap_err().to_string()
        };
        assert!(refused(&|_, c| c[3] = 255).contains("code 3 is 255"));
        assert!(refused(&|w, _| w[2] = f32::NAN).contains("weight 2 is NaN"));
        assert!(refused(&|w, _| w[0] = -1.0).contains("weight 0 is -1"));
        assert!(
            refused(&|_, c| {
                c.pop();
            })
            .contains("codes")
        );
        assert!(refused(&|w, _| w.push(0.0)).contains("weights"));
        // A weight of 0 is a triplet that adds nothing: valid.
        let zero = read(&|w, _| w.iter_mut().for_each(|w| *w = 0.0)).unwrap();
        assert_eq!(zero.cell_value(1, 2, 3), zero.means()[1]);
        assert_eq!(read(&|_, _| {}).unwrap(), q);
    }

    #[test]
    fn damaged_packed_factors_are_refused_by_name() {
        let (f, cloud) = field(11, Lookup::Nearest);
        let q = f.quantized(SvdQuantize::Q5).unwrap();
        let read = |edit: &dyn Fn(&mut u8, &mut Vec<u8>)| {
            let mut d = SvdFieldData::from(q.clone());
            let StoredFactors::Packed { bits, codes, .. } = &mut d.factors else {
                panic!("a packed field");
            };
            edit(bits, codes);
            SvdField::try_from(d)
        };
        let refused =
            |edit: &dyn Fn(&mut u8, &mut Vec<u8>)| read(edit).map(|_| ()).unwrap_err().to_string();
        let all_ones = |_: &mut u8, c: &mut Vec<u8>| c[0] |= 0x1f;
        assert!(refused(&all_ones).contains("code 0 is 31 (codes of 5 bits are 0 to 30)"));
        let e = refused(&|_, c| {
            c.pop();
        });
        assert!(e.contains("codes of 5 bits") && e.contains("bytes"), "{e}");
        for bits in [0, 3, 7, 8, 9] {
            let e = refused(&|b, _| *b = bits);
            assert!(e.contains(&format!("packed codes of {bits} bits")), "{e}");
        }
        // The codes end mid-byte, and the bits after them must be 0.
        let codes = SvdFieldData::from(q.clone());
        let StoredFactors::Packed { codes, .. } = codes.factors else {
            panic!("a packed field");
        };
        let used = q.coded.as_ref().unwrap().codes.len() - LANES;
        assert_ne!(
            used * 5 % 8,
            0,
            "a field whose last code byte has unused bits"
        );
        let e = refused(&|_, c| *c.last_mut().unwrap() |= 0x80);
        assert!(e.contains("unused bits"), "{e}");
        assert_eq!(codes.len(), (used * 5).div_ceil(8));
        // Undamaged, it reads back to the same field and the same colours.
        let back = read(&|_, _| {}).unwrap();
        assert_eq!(back, q);
        let eye = Vec3::new(3.0, 2.0, 1.0);
        let (mut a, mut b) = (vec![[0.0; 3]; 11], vec![[0.0; 3]; 11]);
        q.reconstruct_range(&cloud, eye, 0, &mut a).unwrap();
        back.reconstruct_range(&cloud, eye, 0, &mut b).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn the_budget_rule_is_recorded_kept_and_validated() {
        let (f, _) = field(11, Lookup::Nearest);
        let auto = Budget::Auto { db: 0.5 };
        let f = f.with_budget(auto);
        assert!(
            f.describe().contains("budget=auto:0.5dB"),
            "{}",
            f.describe()
        );
        let moved = f.reordered(&[3, 1, 2]).unwrap();
        let any: &dyn std::any::Any = moved.as_ref();
        for g in [
            f.quantized(SvdQuantize::Q4).unwrap(),
            any.downcast_ref::<SvdField>().unwrap().clone(),
        ] {
            assert_eq!(g.budget(), auto);
        }
        let bytes = postcard::to_allocvec(&f).unwrap();
        let back: SvdField = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(back.budget(), auto);
        // A stored loss of NaN is refused by name.
        let mut bad = f.clone();
        bad.budget = Budget::Auto { db: f64::NAN };
        let e = SvdField::try_from(SvdFieldData::from(bad))
            .unwrap_err()
            .to_string();
        assert!(e.contains("stored budget"), "{e}");
    }

    #[test]
    #[should_panic(expected = "cell (6, 0) of a 6 x 5 grid")]
    fn a_cell_outside_the_grid_is_refused_not_read_from_another_point() {
        let (f, _) = field(37, Lookup::Nearest);
        // Point 3's row 6 would start inside point 4's block.
        f.cell_value(3, 6, 0);
    }

    #[test]
    fn bytes_read_per_point_count_what_each_lookup_reads() {
        let ranks = vec![
            [2, 0, 1],
            [0; 3],
            [0; 3],
            [0; 3],
            [0, 0, 1],
            [0; 3],
            [0; 3],
            [0; 3],
        ];
        let data = vec![0.25; (4 + 3) * 4];
        let f = SvdField::from_parts(
            4,
            3,
            Truncation::Fixed { k: 2 },
            Lookup::Nearest,
            ChannelPlan::rgb(2),
            vec![[0.5; 3]; 8],
            ranks,
            data,
            0,
        )
        .unwrap();
        // Means 8 x 12, the block's mask and first triplet 9, the two ranked points' ranks
        // 2 x 6, their rows and columns (K = 3 and 1): 2 x 4 floats, or 2 x 4 codes and 4
        // weights.
        let f32_bytes = (8.0 * 12.0 + 9.0 + 12.0 + 2.0 * 4.0 * 4.0) / 8.0;
        assert_eq!(f.bytes_read_per_point(), Some(f32_bytes));
        let q8_bytes = (8.0 * 12.0 + 9.0 + 12.0 + 4.0 * (2.0 + 4.0)) / 8.0;
        for q in &SvdQuantize::ALL[1..] {
            let g = f.quantized(*q).unwrap();
            assert_eq!(g.bytes_read_per_point(), Some(q8_bytes), "{q:?}");
        }
        // Bilinear: two rows and two columns, 2 x 8 floats, or 2 x 8 codes and 4 weights.
        let mut f = f;
        f.set_lookup(Lookup::Bilinear);
        let f32_bytes = (8.0 * 12.0 + 9.0 + 12.0 + 2.0 * 8.0 * 4.0) / 8.0;
        assert_eq!(f.bytes_read_per_point(), Some(f32_bytes));
        let q8_bytes = (8.0 * 12.0 + 9.0 + 12.0 + 2.0 * 8.0 + 4.0 * 4.0) / 8.0;
        for q in &SvdQuantize::ALL[1..] {
            let g = f.quantized(*q).unwrap();
            assert_eq!(g.bytes_read_per_point(), Some(q8_bytes), "{q:?}");
        }
    }

    #[test]
    fn padding_is_not_stored() {
        let (f, _) = field(11, Lookup::Nearest);
        let bytes = postcard::to_allocvec(&f).unwrap();
        let back: SvdField = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(back, f);
        assert_eq!(back.data().len() + LANES, f.data.len());
    }
}
