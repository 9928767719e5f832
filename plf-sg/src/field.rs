//! The fitted SG field: struct of arrays over all points, and its lane batch kernel.

use plf_color::ChannelPlan;
use plf_core::glam::Vec3;
use plf_core::lanes::{
    LANES, Lane, ViewLanes, block_count, for_each_view_block_ahead_on, mat3_lanes, prefetch,
};
use plf_core::wide::f32x8;
use plf_core::{Budget, Error, PointCloud, Reconstructor, Representation, Result};
use serde::{Deserialize, Serialize};

use crate::params::{LobeRule, MAX_LOBES, MIN_SHARPNESS, Quantize, SHARPNESS_LIMIT, SgFit};
use crate::quant::{
    CodeLanes, Coded, CodedData, HalfData, LaneCode, LaneCodes, PackedData, dequantize,
    dequantize_half,
};

/// The stable kind tag of this backend.
pub const KIND: &str = "sg";

/// A lobe's axis may differ from unit length by this much in a file (it is stored as three
/// `f32` after normalisation in `f64`).
pub const AXIS_TOLERANCE: f32 = 1e-4;

/// The smallest argument of the exponential: below it a lobe's value is zero (above it, at least
/// e^-40, about 4e-18 of its amplitude, so the cut is invisible beside any colour), the kernel
/// skips a slot whose eight lanes are all below it, and the exponential and its products with
/// the amplitudes stay clear of subnormal numbers, whose arithmetic is a hundred times slower on
/// x86 ([`exp_lanes`]).
const MIN_EXP_ARG: f32 = -40.0;

/// exp(x) on eight lanes for x in [[`MIN_EXP_ARG`], 0] (arguments are clamped to it): range
/// reduction x = n ln 2 + r with n = round(x log2 e) by the 1.5 * 2^23 rounding constant and
/// |r| <= ln 2 / 2 (ln 2 in two parts, so r is exact to rounding), a degree-6 Taylor polynomial
/// of e^r by Estrin's scheme (truncation below 1.2e-7 relative), and 2^n built in the exponent bits from the same
/// rounded sum. Only adds, multiplies, a clamp and integer shifts, so it is fast on every x86-64
/// (no rounding instruction needed). Every lane's result depends on its own argument only, by
/// the same IEEE operations in every call, so the batch and the single-point path agree bit for
/// bit; within 3e-7 relative of the exact value (tested), never subnormal, infinite or NaN.
#[inline(always)]
pub(crate) fn exp_lanes<L: Lane>(x: L) -> L {
    const LOG2_E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5 * 2^23: adding it rounds to an integer, held in the low mantissa bits.
    const ROUND: f32 = 12_582_912.0;
    let isa = x.isa();
    let s = |v: f32| L::splat(isa, v);
    // Arguments are s (d . x - 1) <= 0 up to rounding (at most about 1e-2 above 0 at the
    // sharpness limit): only the lower end needs the clamp.
    let x = x.max(s(MIN_EXP_ARG));
    let t = x * s(LOG2_E) + s(ROUND);
    let n = t - s(ROUND);
    let r = x - n * s(LN2_HI) - n * s(LN2_LO);
    // e^r = sum r^k / k!, k <= 6, by Estrin's scheme: a short dependency chain (the kernel's
    // latency), the same operations in every call.
    let r2 = r * r;
    let r4 = r2 * r2;
    let lo = (s(1.0) + r) + r2 * (s(0.5) + r * s(1.0 / 6.0));
    let hi = (s(1.0 / 24.0) + r * s(1.0 / 120.0)) + r2 * s(1.0 / 720.0);
    let p = lo + r4 * hi;
    p * t.pow2_of_rounded(ROUND)
}

/// Vectors per lobe slot in a lane block: sharpness times the axis (x, y, z), the sharpness,
/// and the amplitude per channel.
const SLOT: usize = 7;

/// The offset of a padding lane's lobe (see [`SgField::assemble`]): its argument, negated.
const PAD_OFFSET: f32 = 1e4;

/// Vectors per lobe slot of a quantised field's blocks: the geometry only (its amplitudes are
/// codes beside it).
const GEO: usize = 4;

/// One lobe: G(d) = amplitude exp(sharpness (d . axis - 1)), per channel of the plan.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Lobe {
    /// Unit axis in the point's local frame.
    pub axis: [f32; 3],
    /// Sharpness s > 0 (the lobe falls to 1/e at an angle of about sqrt(2 / s)).
    pub sharpness: f32,
    /// Amplitude per channel of the plan's colour space (0 where the plan gives the channel
    /// fewer lobes).
    pub amplitude: [f32; 3],
}

/// One point's fit: its mean colour in the plan's colour space and its lobes.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PointSg {
    /// The colour away from every lobe, per channel of the plan.
    pub mean: [f32; 3],
    /// The lobes, at most the plan's largest budget.
    pub lobes: Vec<Lobe>,
}

/// A whole field of spherical Gaussian lobes: per point a mean colour and 0 to K lobes, in the
/// plan's colour space (channel c has amplitudes for its first `budget_c` lobes).
///
/// In memory the points are grouped in blocks of [`LANES`]; a block holds its means and, per
/// lobe slot up to the block's largest count, the axis, sharpness and amplitudes of its eight
/// points side by side (a point with fewer lobes has zero amplitude there). The batch kernel
/// evaluates one dot product and one exponential per slot for eight points at once; the
/// single-point path runs the same kernel on the point's block, so the two agree bit for bit.
/// The stored form is point after point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SgFieldData", into = "SgFieldData")]
pub struct SgField {
    plan: ChannelPlan,
    fit: SgFit,
    rule: LobeRule,
    max_sharpness: f32,
    counts: Vec<u8>,
    points: Vec<PointSg>,
    /// The quantised stored form, when the field is quantised (its `points` are what it reads
    /// back as).
    coded: Option<Coded>,
    /// The per-point budget rule the lobe counts were chosen by (recorded for `inspect`; the
    /// counts themselves are stored).
    budget: Budget,
    // Derived.
    /// The f32 form: per block the means (three vectors); empty for a quantised field.
    block_means: Vec<f32x8>,
    /// Where each block's lobe slots start in `block_lobes` (and, over the slot size, which
    /// slot it starts at).
    block_start: Vec<usize>,
    /// Per lobe slot of each block: s x, s y, s z, s, then (f32 form) the three amplitudes.
    block_lobes: Vec<f32x8>,
    /// The quantised form's codes, which its kernel reads (amplitudes and means decoded in
    /// the lanes).
    codes: Option<LaneCodes>,
    rgb: [[f32; 3]; 3],
    identity: bool,
}

/// The stored form (format version 4 on).
#[derive(Serialize, Deserialize)]
pub(crate) struct SgFieldData {
    plan: ChannelPlan,
    fit: SgFit,
    rule: LobeRule,
    max_sharpness: f32,
    budget: Budget,
    counts: Vec<u8>,
    payload: Payload,
}

/// The stored form of versions 1 to 3: no budget (read as `full`).
#[derive(Serialize, Deserialize)]
pub(crate) struct SgFieldDataV3 {
    plan: ChannelPlan,
    fit: SgFit,
    rule: LobeRule,
    max_sharpness: f32,
    counts: Vec<u8>,
    payload: Payload,
}

impl TryFrom<SgFieldDataV3> for SgField {
    type Error = Error;
    fn try_from(d: SgFieldDataV3) -> Result<Self> {
        SgField::try_from(SgFieldData {
            plan: d.plan,
            fit: d.fit,
            rule: d.rule,
            max_sharpness: d.max_sharpness,
            budget: Budget::Full,
            counts: d.counts,
            payload: d.payload,
        })
    }
}

/// The stored numbers: f32, or a coded form of [`crate::quant`] (the narrower amplitudes
/// packed, format version 5 on; half floats, version 6 on).
#[derive(Serialize, Deserialize)]
enum Payload {
    F32 { means: Vec<f32>, lobes: Vec<f32> },
    Q8(CodedData),
    Packed(PackedData),
    Half(HalfData),
}

/// The channels of the plan that have an amplitude for lobe `j`.
pub(crate) fn active(budgets: [usize; 3], j: usize) -> impl Iterator<Item = usize> {
    (0..3).filter(move |&c| j < budgets[c])
}

impl From<SgField> for SgFieldData {
    fn from(f: SgField) -> Self {
        let budgets = f.budgets();
        let payload = match f.coded {
            Some(Coded::Steps(q)) if q.amp_bits == 8 => Payload::Q8(q),
            Some(Coded::Steps(q)) => Payload::Packed(q.into()),
            Some(Coded::Half(h)) => Payload::Half(h),
            None => {
                let mut means = Vec::with_capacity(3 * f.points.len());
                let mut lobes = Vec::new();
                for p in &f.points {
                    means.extend_from_slice(&p.mean);
                    for (j, l) in p.lobes.iter().enumerate() {
                        lobes.extend_from_slice(&l.axis);
                        lobes.push(l.sharpness);
                        lobes.extend(active(budgets, j).map(|c| l.amplitude[c]));
                    }
                }
                Payload::F32 { means, lobes }
            }
        };
        Self {
            plan: f.plan,
            fit: f.fit,
            rule: f.rule,
            max_sharpness: f.max_sharpness,
            budget: f.budget,
            counts: f.counts,
            payload,
        }
    }
}

/// The points of an f32 payload, for the lobe `counts` of the file.
fn read_f32(
    counts: &[u8],
    means: &[f32],
    lobes: &[f32],
    budgets: [usize; 3],
) -> Result<Vec<PointSg>> {
    let bad = |what: String| Error::Layout(format!("sg: {what}"));
    if means.len() != 3 * counts.len() {
        return Err(bad(format!(
            "{} means for {} points",
            means.len(),
            counts.len()
        )));
    }
    let mut at = 0usize;
    let mut points = Vec::with_capacity(counts.len());
    for (p, (&count, mean)) in counts.iter().zip(means.chunks_exact(3)).enumerate() {
        let mut out = Vec::with_capacity(count as usize);
        for j in 0..count as usize {
            let n = 4 + active(budgets, j).count();
            let v = lobes
                .get(at..at + n)
                .ok_or_else(|| bad(format!("point {p}: lobe {j} is missing")))?;
            at += n;
            let mut amplitude = [0.0f32; 3];
            for (c, &a) in active(budgets, j).zip(&v[4..]) {
                amplitude[c] = a;
            }
            out.push(Lobe {
                axis: [v[0], v[1], v[2]],
                sharpness: v[3],
                amplitude,
            });
        }
        points.push(PointSg {
            mean: [mean[0], mean[1], mean[2]],
            lobes: out,
        });
    }
    if at != lobes.len() {
        return Err(bad(format!(
            "{} lobe values stored, {at} used by the counts",
            lobes.len()
        )));
    }
    Ok(points)
}

impl TryFrom<SgFieldData> for SgField {
    type Error = Error;
    fn try_from(d: SgFieldData) -> Result<Self> {
        let bad = |what: String| Error::Layout(format!("sg: {what}"));
        let budgets = d.plan.budgets().map(|b| b as usize);
        let k = budgets.into_iter().max().unwrap_or(0);
        if k > MAX_LOBES {
            return Err(bad(format!("{k} lobes exceed {MAX_LOBES}")));
        }
        let s_max = d.max_sharpness;
        if !(s_max.is_finite()
            && f64::from(s_max) >= MIN_SHARPNESS
            && f64::from(s_max) <= SHARPNESS_LIMIT)
        {
            return Err(bad(format!("stored sharpness cap {s_max} is out of range")));
        }
        if let Some((p, &count)) = d.counts.iter().enumerate().find(|(_, c)| **c as usize > k) {
            return Err(bad(format!(
                "point {p}: {count} lobes, the plan allows {k}"
            )));
        }
        let (points, coded) = match d.payload {
            Payload::F32 { means, lobes } => (read_f32(&d.counts, &means, &lobes, budgets)?, None),
            Payload::Q8(q) => (
                dequantize(&q, &d.counts, budgets, s_max)?,
                Some(Coded::Steps(q)),
            ),
            Payload::Packed(p) => {
                let q = p.unpacked(CodedData::amplitude_count(&d.counts, budgets))?;
                (
                    dequantize(&q, &d.counts, budgets, s_max)?,
                    Some(Coded::Steps(q)),
                )
            }
            Payload::Half(h) => (
                dequantize_half(&h, &d.counts, budgets, s_max)?,
                Some(Coded::Half(h)),
            ),
        };
        for (p, point) in points.iter().enumerate() {
            if let Some(m) = point.mean.iter().find(|m| !m.is_finite()) {
                return Err(bad(format!("point {p}: mean {m} is not finite")));
            }
            for (j, l) in point.lobes.iter().enumerate() {
                let values = l.axis.iter().chain([&l.sharpness]).chain(&l.amplitude);
                if let Some(x) = values.into_iter().find(|x| !x.is_finite()) {
                    return Err(bad(format!("point {p}, lobe {j}: {x} is not finite")));
                }
                let len = Vec3::from_array(l.axis).length();
                if (len - 1.0).abs() > AXIS_TOLERANCE {
                    return Err(bad(format!(
                        "point {p}, lobe {j}: axis {:?} is not a unit vector (length {len})",
                        l.axis
                    )));
                }
                let s = l.sharpness;
                if !(f64::from(s) >= MIN_SHARPNESS * (1.0 - 1e-6) && s <= s_max * (1.0 + 1e-6)) {
                    return Err(bad(format!(
                        "point {p}, lobe {j}: sharpness {s} is outside [{MIN_SHARPNESS}, {s_max}]"
                    )));
                }
            }
        }
        d.budget
            .check()
            .map_err(|e| bad(format!("stored budget: {e}")))?;
        Ok(Self::assemble(d.plan, d.fit, d.rule, s_max, points, coded).with_budget(d.budget))
    }
}

impl SgField {
    /// A field from every point's fit, in point order (validated by the fit: unit axes,
    /// sharpness in range, counts within the plan).
    pub(crate) fn assemble(
        plan: ChannelPlan,
        fit: SgFit,
        rule: LobeRule,
        max_sharpness: f32,
        points: Vec<PointSg>,
        coded: Option<Coded>,
    ) -> Self {
        let counts: Vec<u8> = points.iter().map(|p| p.lobes.len() as u8).collect();
        let nb = block_count(points.len());
        // A quantised field's kernel reads the codes: its blocks hold the geometry only.
        let width = if coded.is_some() { GEO } else { SLOT };
        let mut block_means = vec![f32x8::ZERO; if coded.is_some() { 0 } else { 3 * nb }];
        let mut block_start = Vec::with_capacity(nb + 1);
        let mut block_lobes = Vec::new();
        let mut block_slots = Vec::with_capacity(nb);
        block_start.push(0);
        for b in 0..nb {
            let members = &points[b * LANES..((b + 1) * LANES).min(points.len())];
            let slots = members.iter().map(|p| p.lobes.len()).max().unwrap_or(0);
            block_slots.push(slots);
            let base = block_lobes.len();
            // Padding: a lobe no direction reaches (zero axis term, offset 1e4: its argument
            // is -1e4 for every direction, below the floor of -40, so the kernel's live mask
            // drops the lane) with zero amplitude.
            let pad = [
                f32x8::ZERO,
                f32x8::ZERO,
                f32x8::ZERO,
                f32x8::splat(PAD_OFFSET),
                f32x8::ZERO,
                f32x8::ZERO,
                f32x8::ZERO,
            ];
            for _ in 0..slots {
                block_lobes.extend_from_slice(&pad[..width]);
            }
            for (lane, p) in members.iter().enumerate() {
                if coded.is_none() {
                    for c in 0..3 {
                        // + 0.0 turns a -0 into +0, so that no sum in the kernel is -0.
                        block_means[3 * b + c].as_mut_array()[lane] = p.mean[c] + 0.0;
                    }
                }
                for (j, l) in p.lobes.iter().enumerate() {
                    let slot = &mut block_lobes[base + width * j..base + width * (j + 1)];
                    let s = l.sharpness;
                    let vals = [
                        s * l.axis[0],
                        s * l.axis[1],
                        s * l.axis[2],
                        s,
                        l.amplitude[0],
                        l.amplitude[1],
                        l.amplitude[2],
                    ];
                    for (v, x) in slot.iter_mut().zip(vals) {
                        v.as_mut_array()[lane] = x;
                    }
                }
            }
            block_start.push(block_lobes.len());
        }
        let codes = coded
            .as_ref()
            .map(|q| q.lanes(&counts, plan.budgets().map(|b| b as usize), &block_slots));
        Self {
            plan,
            fit,
            rule,
            max_sharpness,
            counts,
            points,
            coded,
            budget: Budget::Full,
            block_means,
            block_start,
            block_lobes,
            codes,
            rgb: plan.space().to_rgb_matrix(),
            identity: plan.space() == plf_color::ColorSpace::Rgb,
        }
    }

    /// This field, recorded as fitted under `budget` (the rule its lobe counts were chosen by).
    pub fn with_budget(mut self, budget: Budget) -> Self {
        self.budget = budget;
        self
    }

    /// The per-point budget rule the lobe counts were chosen by.
    pub fn budget(&self) -> Budget {
        self.budget
    }

    /// The channel plan (colour space and lobes per channel).
    pub fn plan(&self) -> ChannelPlan {
        self.plan
    }
    /// The lobes each channel has amplitudes for.
    pub fn budgets(&self) -> [usize; 3] {
        self.plan.budgets().map(|b| b as usize)
    }
    /// The fit used.
    pub fn fit(&self) -> SgFit {
        self.fit
    }
    /// The lobe rule used.
    pub fn rule(&self) -> LobeRule {
        self.rule
    }
    /// The sharpness cap.
    pub fn max_sharpness(&self) -> f32 {
        self.max_sharpness
    }
    /// Point `p`'s mean and lobes.
    ///
    /// # Panics
    /// When `p` is out of range.
    pub fn point(&self, p: usize) -> &PointSg {
        &self.points[p]
    }
    /// How the field's numbers are stored.
    pub fn quantize(&self) -> Quantize {
        match &self.coded {
            None => Quantize::F32,
            Some(Coded::Half(_)) => Quantize::F16,
            Some(Coded::Steps(q)) => match q.amp_bits {
                6 => Quantize::Q6,
                5 => Quantize::Q5,
                4 => Quantize::Q4,
                _ => Quantize::Q8,
            },
        }
    }
    /// The number of lobes of every point.
    pub fn lobe_counts(&self) -> &[u8] {
        &self.counts
    }

    /// The kernel: the eight points of block `b` toward the local view directions (x, y, z),
    /// on lanes `L` (the same operations on every kind, so the same bits).
    #[inline(always)]
    fn eval_block<L: Lane>(&self, b: usize, x: L, y: L, z: L) -> [L; 3] {
        match &self.codes {
            Some(LaneCodes::Steps(q)) => self.eval_block_codes(q, b, x, y, z),
            Some(LaneCodes::Half(q)) => self.eval_block_codes(q, b, x, y, z),
            None => self.eval_block_f32(b, x, y, z),
        }
    }

    /// [`SgField::eval_block`] of a field stored in f32 (no codes).
    #[inline(always)]
    fn eval_block_f32<L: Lane>(&self, b: usize, x: L, y: L, z: L) -> [L; 3] {
        let isa = x.isa();
        let w = |v: f32x8| L::from_wide(isa, v);
        let m = &self.block_means[3 * b..3 * b + 3];
        let mut c = [w(m[0]), w(m[1]), w(m[2])];
        let lobes = &self.block_lobes[self.block_start[b]..self.block_start[b + 1]];
        let floor = L::splat(isa, MIN_EXP_ARG);
        for l in lobes.chunks_exact(SLOT) {
            // s (d . x - 1) as (s x) . d - s. Below the floor a lobe's value is zero: when it is
            // for all eight points the slot adds nothing (the common case for a sharp lobe seen
            // away from its axis), so it is skipped, which leaves every sum as it is (no sum is
            // -0: the means are stored as +0 at worst), and the single-point path, whose lanes
            // skip differently, still agrees bit for bit.
            let arg = x * w(l[0]) + y * w(l[1]) + z * w(l[2]) - w(l[3]);
            let live = arg.simd_ge(floor);
            if !live.any() {
                continue;
            }
            let e = live.select(exp_lanes(arg), L::zero(isa));
            c[0] = c[0] + w(l[4]) * e;
            c[1] = c[1] + w(l[5]) * e;
            c[2] = c[2] + w(l[6]) * e;
        }
        if self.identity {
            c
        } else {
            mat3_lanes(&self.rgb, c)
        }
    }
}

impl SgField {
    /// The kernel of a quantised field: the same lobes, with the means and amplitudes decoded
    /// from their codes in the lanes (lo + q step, or the half float, the operations of the
    /// stored form's reading), so its colours are those of the f32 kernel on the field as it
    /// reads back.
    #[inline(always)]
    fn eval_block_codes<L: Lane, C: LaneCode>(
        &self,
        q: &CodeLanes<C>,
        b: usize,
        x: L,
        y: L,
        z: L,
    ) -> [L; 3] {
        let isa = x.isa();
        let w = |v: f32x8| L::from_wide(isa, v);
        let decode = |code: [C; LANES], lo_step: &[f32x8; 2]| C::read::<L>(isa, code, lo_step);
        // + 0.0: no mean is -0, so no sum is (as in the f32 form).
        let zero = L::zero(isa);
        let mut c = [
            decode(q.means[3 * b], &q.mean_decode[0]) + zero,
            decode(q.means[3 * b + 1], &q.mean_decode[1]) + zero,
            decode(q.means[3 * b + 2], &q.mean_decode[2]) + zero,
        ];
        let lobes = &self.block_lobes[self.block_start[b]..self.block_start[b + 1]];
        let first_slot = self.block_start[b] / GEO;
        let budgets = self.budgets();
        let floor = L::splat(isa, MIN_EXP_ARG);
        for (j, l) in lobes.chunks_exact(GEO).enumerate() {
            let arg = x * w(l[0]) + y * w(l[1]) + z * w(l[2]) - w(l[3]);
            let live = arg.simd_ge(floor);
            if !live.any() {
                continue;
            }
            // A lane whose point has no lobe j (padding) is never live: it adds exactly 0.
            let e = live.select(exp_lanes(arg), zero);
            let amps = &q.amps[3 * (first_slot + j)..3 * (first_slot + j) + 3];
            // (A plain loop: an iterator adapter may be left as a call in the kernel.)
            for ch in 0..3 {
                if j < budgets[ch] {
                    c[ch] = c[ch] + decode(amps[ch], &q.amp_decode[ch]) * e;
                }
            }
        }
        if self.identity {
            c
        } else {
            mat3_lanes(&self.rgb, c)
        }
    }
}

/// The ids of the stored forms, one batch task each ([`SgField::dispatch_batch`]).
const F32_ID: u8 = 0;
const STEPS_ID: u8 = 1;
const HALF_ID: u8 = 2;

plf_core::range_batch! {
    /// One batch of [`SgField::reconstruct_range`], run by [`plf_core::lanes::dispatch_on`] on
    /// the best lanes of the CPU, for a field whose stored form has the id `FORM` (`F32_ID`,
    /// `STEPS_ID` or `HALF_ID`): a task of its own per stored form, so that each form's kernel
    /// is compiled in a function of its own.
    struct Batch<const FORM: u8> for SgField;
    kind(field) = field.form_id();
    kinds [F32_ID, STEPS_ID] else HALF_ID;
}

impl<const FORM: u8> Batch<'_, FORM> {
    /// The batch on lanes `L` for the stored form `FORM`, fixed outside its loop (a kernel
    /// closure per form, so that only that form's kernel is compiled into it): a block's lobes
    /// and means prefetched two blocks ahead of its kernel.
    #[inline(always)]
    fn run_on<L: Lane>(self, isa: L::Isa) -> Result<()> {
        let Self {
            field,
            cloud,
            eye,
            start,
            out,
        } = self;
        macro_rules! with_kernel {
            ($means:expr, |$b:ident, $v:ident| $kernel:expr) => {
                for_each_view_block_ahead_on(
                    isa,
                    cloud,
                    field.point_count(),
                    eye,
                    start,
                    out,
                    ViewLanes::zero(isa),
                    #[inline(always)]
                    |b, v: ViewLanes<L>, state: &mut ViewLanes<L>| {
                        // The block's lobes, a cache line (two vectors) at a time.
                        let lobes =
                            &field.block_lobes[field.block_start[b]..field.block_start[b + 1]];
                        let mut i = 0;
                        while i < lobes.len() {
                            prefetch(&lobes[i]);
                            i += 2;
                        }
                        prefetch(&$means[3 * b]);
                        *state = v;
                    },
                    #[inline(always)]
                    |$b, $v: &ViewLanes<L>| $kernel,
                )
            };
        }
        match &field.codes {
            None if FORM == F32_ID => with_kernel!(field.block_means, |b, v| field
                .eval_block_f32::<L>(b, v.x, v.y, v.z)),
            Some(LaneCodes::Steps(q)) if FORM == STEPS_ID => with_kernel!(q.means, |b, v| field
                .eval_block_codes::<L, _>(q, b, v.x, v.y, v.z)),
            Some(LaneCodes::Half(q)) if FORM == HALF_ID => with_kernel!(q.means, |b, v| field
                .eval_block_codes::<L, _>(q, b, v.x, v.y, v.z)),
            // (`dispatch_batch` picks FORM by the field's codes.)
            _ => Err(Error::Layout(format!(
                "sg: a batch for stored form {FORM} run on a field of form {}",
                field.form_id()
            ))),
        }
    }
}

impl SgField {
    /// The id of the field's stored form, as [`Batch`] takes it.
    fn form_id(&self) -> u8 {
        match &self.codes {
            None => F32_ID,
            Some(LaneCodes::Steps(_)) => STEPS_ID,
            Some(LaneCodes::Half(_)) => HALF_ID,
        }
    }
}

impl Reconstructor for SgField {
    fn point_count(&self) -> usize {
        self.points.len()
    }

    fn reconstruct_local(&self, point: usize, local: Vec3) -> [f32; 3] {
        // The batch kernel on the point's block, with every lane toward `local`: the same
        // operations as the batch path, so the same bits.
        let s = f32x8::splat;
        let rgb = self.eval_block::<f32x8>(point / LANES, s(local.x), s(local.y), s(local.z));
        rgb.map(|c| c.as_array()[point % LANES])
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

/// Figure names of the lobe-count histogram, by count.
const HISTOGRAM: [&str; MAX_LOBES + 1] = [
    "points_with_0_lobes",
    "points_with_1_lobe",
    "points_with_2_lobes",
    "points_with_3_lobes",
    "points_with_4_lobes",
];

impl Representation for SgField {
    fn kind(&self) -> &'static str {
        KIND
    }

    fn stored_bytes(&self) -> u64 {
        plf_core::payload_bytes(self)
    }

    fn describe(&self) -> String {
        let rule = match self.rule {
            LobeRule::Fixed => String::new(),
            LobeRule::Auto { margin } => format!(" lobes=auto:{margin}"),
        };
        let q = match self.quantize() {
            Quantize::F32 => String::new(),
            form => format!(" {}", form.name()),
        };
        let budget = match self.budget {
            Budget::Full => String::new(),
            b => format!(" budget={}", b.name()),
        };
        format!(
            "sg K={} {} max_sharpness={}{rule}{q}{budget}, plan {}",
            self.budgets().into_iter().max().unwrap_or(0),
            self.fit.name(),
            self.max_sharpness,
            self.plan
        )
    }

    fn channel_summary(&self) -> Vec<plf_core::ChannelSummary> {
        let names = self.plan.space().channel_names();
        let n = self.counts.len().max(1) as f64;
        names
            .iter()
            .zip(self.budgets())
            .map(|(&channel, budget)| {
                let mut hist = [0usize; MAX_LOBES + 1];
                for &k in &self.counts {
                    hist[(k as usize).min(budget)] += 1;
                }
                let mean = hist.iter().enumerate().map(|(k, &h)| k * h).sum::<usize>() as f64 / n;
                let mut figures = vec![("lobes", budget as f64), ("mean_lobes", mean)];
                figures.extend((0..=budget).map(|k| (HISTOGRAM[k], hist[k] as f64)));
                plf_core::ChannelSummary { channel, figures }
            })
            .collect()
    }

    fn reordered(&self, order: &[usize]) -> Option<Box<dyn Representation>> {
        let points = order.iter().map(|&p| self.points[p].clone()).collect();
        // The same stored form: a quantised field moves its codes.
        let coded = self
            .coded
            .as_ref()
            .map(|q| q.gathered(&self.counts, self.budgets(), order));
        Some(Box::new(
            Self::assemble(
                self.plan,
                self.fit,
                self.rule,
                self.max_sharpness,
                points,
                coded,
            )
            .with_budget(self.budget),
        ))
    }

    fn bytes_read_per_point(&self) -> Option<f64> {
        // The means and every lobe slot of the point's block (padded lanes included): f32
        // vectors, and the codes of a quantised field.
        let vectors = self.block_means.len() + self.block_lobes.len();
        let codes = self
            .codes
            .as_ref()
            .map_or(0, |q| q.bytes_per_point() * LANES);
        Some((vectors * LANES * 4 + codes) as f64 / self.points.len().max(1) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two points: one mean-only, one with two RGB lobes.
    fn data() -> SgFieldData {
        SgFieldData {
            plan: ChannelPlan::rgb(2),
            fit: SgFit::Refined,
            rule: LobeRule::Fixed,
            max_sharpness: 256.0,
            budget: Budget::Full,
            counts: vec![0, 2],
            payload: Payload::F32 {
                means: vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
                lobes: vec![
                    0.0, 0.0, 1.0, 10.0, 0.5, 0.4, 0.3, //
                    0.6, 0.0, 0.8, 100.0, 0.2, 0.1, 0.0,
                ],
            },
        }
    }

    fn lobes(d: &mut SgFieldData) -> &mut Vec<f32> {
        match &mut d.payload {
            Payload::F32 { lobes, .. } => lobes,
            Payload::Q8(_) | Payload::Packed(_) | Payload::Half(_) => panic!("an f32 payload"),
        }
    }

    fn means(d: &mut SgFieldData) -> &mut Vec<f32> {
        match &mut d.payload {
            Payload::F32 { means, .. } => means,
            Payload::Q8(_) | Payload::Packed(_) | Payload::Half(_) => panic!("an f32 payload"),
        }
    }

    fn refused(edit: impl FnOnce(&mut SgFieldData), needle: &str) {
        let mut d = data();
        edit(&mut d);
        let e = SgField::try_from(d).unwrap_err().to_string();
        assert!(e.contains(needle), "`{needle}` not in: {e}");
    }

    #[test]
    fn every_stored_value_is_validated_on_read() {
        let f = SgField::try_from(data()).unwrap();
        assert_eq!(f.lobe_counts(), &[0, 2]);
        refused(|d| lobes(d)[2] = 0.9, "not a unit vector");
        refused(|d| lobes(d)[10] = 300.0, "sharpness 300");
        refused(|d| lobes(d)[3] = 0.0, "sharpness 0");
        refused(|d| lobes(d)[4] = f32::NAN, "not finite");
        refused(|d| means(d)[0] = f32::INFINITY, "mean inf");
        refused(|d| d.counts[1] = 3, "3 lobes, the plan allows 2");
        refused(|d| d.counts[0] = 1, "lobe 1 is missing");
        refused(|d| lobes(d).push(0.0), "15 lobe values stored, 14 used");
        refused(
            |d| means(d).pop().map(|_| ()).unwrap_or(()),
            "5 means for 2 points",
        );
        refused(|d| d.max_sharpness = f32::NAN, "sharpness cap");
        refused(|d| d.budget = Budget::Auto { db: -1.0 }, "stored budget");
        refused(|d| d.plan = ChannelPlan::rgb(5), "5 lobes exceed 4");
    }

    #[test]
    fn the_budget_rule_is_recorded_and_version_3_payloads_read_as_full() {
        let auto = Budget::Auto { db: 0.5 };
        let f = SgField::try_from(data()).unwrap().with_budget(auto);
        assert!(
            f.describe().contains(" budget=auto:0.5dB"),
            "{}",
            f.describe()
        );
        let bytes = postcard::to_allocvec(&f).unwrap();
        assert_eq!(postcard::from_bytes::<SgField>(&bytes).unwrap(), f);
        let moved = f.reordered(&[1, 0]).unwrap();
        assert!(moved.describe().contains(" budget=auto:0.5dB"));
        // The stored form of versions 1 to 3 has no budget.
        let d = SgFieldData::from(f.clone());
        let v3 = SgFieldDataV3 {
            plan: d.plan,
            fit: d.fit,
            rule: d.rule,
            max_sharpness: d.max_sharpness,
            counts: d.counts,
            payload: d.payload,
        };
        let old: SgFieldDataV3 =
            postcard::from_bytes(&postcard::to_allocvec(&v3).unwrap()).unwrap();
        let g = SgField::try_from(old).unwrap();
        assert_eq!(g.budget(), Budget::Full);
        assert_eq!(g.with_budget(auto), f);
    }

    #[test]
    fn the_stored_form_round_trips_and_luma_only_lobes_store_one_amplitude() {
        let f = SgField::try_from(data()).unwrap();
        let back = SgField::try_from(SgFieldData::from(f.clone())).unwrap();
        assert_eq!(f, back);
        // A YIQ plan with lobes on Y only stores one amplitude per lobe.
        let mut d = data();
        d.plan = ChannelPlan::paper_yiq(2);
        *lobes(&mut d) = vec![0.0, 0.0, 1.0, 10.0, 0.5, 0.6, 0.0, 0.8, 100.0, 0.2];
        let f = SgField::try_from(d).unwrap();
        assert_eq!(f.point(1).lobes[1].amplitude, [0.2, 0.0, 0.0]);
    }

    #[test]
    fn the_lane_exponential_is_accurate_and_never_subnormal_or_infinite() {
        let mut worst = 0.0f64;
        for i in 0..=200_000 {
            let x = MIN_EXP_ARG * i as f32 / 200_000.0;
            let got = f64::from(exp_lanes(f32x8::splat(x)).as_array()[0]);
            let want = f64::from(x).exp();
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst < 3e-7, "worst relative error {worst:e}");
        // Clamped below MIN_EXP_ARG: the sharpness at its cap cannot underflow; the rounding
        // excess above 0 stays near 1.
        for x in [-1e30f32, -1e5, -81.0, 1e-3, 1e-2] {
            let e = exp_lanes(f32x8::splat(x)).as_array()[0];
            assert!(e.is_normal() && e <= 1.011, "{x}: {e}");
        }
        assert_eq!(exp_lanes(f32x8::ZERO).as_array()[0], 1.0);
    }

    #[test]
    fn every_coded_kernel_reads_the_codes_and_equals_the_f32_kernel_on_every_kind_of_lanes() {
        // 37 points (a partial last block) of 0 to 3 lobes, RGB and luma-only YIQ lobes, every
        // coded form: half floats and the amplitudes at every width.
        for (plan, form) in [
            ChannelPlan::rgb(3),
            ChannelPlan::paper(plf_color::ColorSpace::Yiq, 3),
        ]
        .into_iter()
        .flat_map(|p| Quantize::ALL[1..].iter().map(move |&f| (p, f)))
        {
            let budgets = plan.budgets().map(|b| b as usize);
            let points: Vec<PointSg> = (0..37)
                .map(|p| {
                    let t = p as f32 * 0.61;
                    PointSg {
                        mean: [0.2 + 0.01 * t.sin(), 0.3, -0.05 + 0.1 * t.cos()],
                        lobes: (0..p % 4)
                            .map(|j| {
                                let a = t + j as f32;
                                let axis = Vec3::new(0.4 * a.cos(), 0.4 * a.sin(), 0.9).normalize();
                                Lobe {
                                    axis: axis.to_array(),
                                    sharpness: 2.0 + 30.0 * (j as f32 + 0.5),
                                    amplitude: std::array::from_fn(|c| {
                                        if j < budgets[c] {
                                            0.3 - 0.1 * c as f32 + 0.05 * a.sin()
                                        } else {
                                            0.0
                                        }
                                    }),
                                }
                            })
                            .collect(),
                    }
                })
                .collect();
            let (q, back) = match form.amplitude_bits() {
                Some(bits) => {
                    let (q, back) = crate::quant::quantize(&points, budgets, 256.0, bits).unwrap();
                    (Coded::Steps(q), back)
                }
                None => {
                    let (h, back) = crate::quant::quantize_half(&points, budgets, 256.0).unwrap();
                    (Coded::Half(h), back)
                }
            };
            let coded = SgField::assemble(
                plan,
                SgFit::Refined,
                LobeRule::Fixed,
                256.0,
                back.clone(),
                Some(q),
            );
            let plain = SgField::assemble(plan, SgFit::Refined, LobeRule::Fixed, 256.0, back, None);
            assert!(coded.codes.is_some() && coded.block_means.is_empty());
            assert_eq!(coded.quantize(), form);
            let name = format!(" {}", form.name());
            assert!(coded.describe().contains(&name), "{}", coded.describe());
            // The stored form (packed below 8 bits) reads back as the same field.
            let stored = postcard::to_allocvec(&coded).unwrap();
            let read: SgField = postcard::from_bytes(&stored).unwrap();
            assert_eq!(read, coded, "{form:?}");
            assert!(coded.bytes_read_per_point() < plain.bytes_read_per_point());
            let cloud = PointCloud::new(
                (0..37)
                    .map(|p| Vec3::new(p as f32 * 0.1, 0.0, 0.0))
                    .collect(),
                (0..37).map(|_| Vec3::Z).collect(),
            )
            .unwrap();
            for eye in [
                Vec3::new(0.3, 0.2, 3.0),
                Vec3::new(-2.0, 1.0, 0.5),
                Vec3::new(1.7, 0.0, 1.0),
            ] {
                let mut a = vec![[0.0f32; 3]; 37];
                let mut b = vec![[0.0f32; 3]; 37];
                coded.reconstruct_all(&cloud, eye, &mut a).unwrap();
                plain.reconstruct_all(&cloud, eye, &mut b).unwrap();
                for p in 0..37 {
                    assert_eq!(
                        a[p].map(f32::to_bits),
                        b[p].map(f32::to_bits),
                        "point {p}, eye {eye}"
                    );
                    let local = plf_core::frame::local_view(cloud.positions()[p], Vec3::Z, eye);
                    let one = coded.reconstruct_local(p, local);
                    assert_eq!(
                        one.map(f32::to_bits),
                        a[p].map(f32::to_bits),
                        "point {p} alone"
                    );
                }
            }
            // Tiled, the codes stay codes.
            let (tc, tp) = (coded.tiled(80).unwrap(), plain.tiled(80).unwrap());
            assert!(tc.bytes_read_per_point() < tp.bytes_read_per_point());
            // Both kinds of lanes, both forms, a range starting and ending inside blocks.
            for f in [&coded, &plain] {
                for eye in [Vec3::new(0.3, 0.2, 3.0), Vec3::new(-2.0, 1.0, -0.5)] {
                    let run = |isa| {
                        let mut out = vec![[f32::NAN; 3]; 31];
                        f.dispatch_batch(isa, &cloud, eye, 3, &mut out).unwrap();
                        out.iter()
                            .flatten()
                            .map(|v| v.to_bits())
                            .collect::<Vec<_>>()
                    };
                    assert_eq!(
                        run(plf_core::lanes::LaneIsa::Portable),
                        run(plf_core::lanes::LaneIsa::X86V3),
                        "{}, eye {eye}",
                        f.describe()
                    );
                }
            }
        }
    }
}
