//! The coded stored forms of a field (`quantize=q8|q6|q5|q4`): means as 8-bit steps of their
//! per-channel ranges over the field, amplitudes as steps of b = 8, 6, 5 or 4 bits of theirs,
//! axes in the octahedral encoding on two 16-bit integers, sharpness as 8-bit steps of its
//! logarithm. A lobe takes 5 + its amplitudes' b bits (8 bytes in RGB at q8) instead of 28
//! bytes, a mean 3 instead of 12. The in-memory field is the dequantised one, the same after
//! the fit and after reading the file; the kernel reads every width's codes as bytes.
//!
//! Rounding: a value v of range [lo, hi] is stored as q = round((v - lo) / step) clamped to
//! 0..=L with L = 2^b - 1 and step = (hi - lo) / L (q = 0 when hi = lo), and read as
//! lo + q step (f32). The error is at most step / 2: for display values in [0, 1], half a step.
//!
//! The `f16` form ([`HalfData`]) stores the means and amplitudes as IEEE half floats instead
//! ([`plf_core::lanes::f16_bits`]: nearest, ties to even, a magnitude below 2^-14 as 0), whose
//! error is relative (at most 2^-11 of the value), so that one bright highlight does not widen
//! every other point's steps as it widens a field's range; the axes as in `q8`, the sharpness in
//! 16-bit steps of its logarithm. Its kernel reads the half floats in the lanes.

use plf_core::lanes::{LANES, Lane, f16_bits, f16_scalar};
use plf_core::octahedral::{decode as decode_axis, encode as encode_axis};
use plf_core::wide::f32x8;
use plf_core::{Error, Result};
use serde::{Deserialize, Serialize};

use crate::field::{Lobe, PointSg, active};
use crate::params::MIN_SHARPNESS;

/// The quantised payload (the `q8` form as it is stored; the narrower amplitudes are stored
/// as [`PackedData`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct CodedData {
    /// Bits per amplitude code, 8, 6, 5 or 4 (not stored in the `q8` form, which is 8).
    #[serde(skip, default = "eight")]
    pub(crate) amp_bits: u8,
    /// Per channel, the [lo, hi] range of the means.
    mean_range: [[f32; 2]; 3],
    /// Per channel, the [lo, hi] range of the amplitudes.
    amp_range: [[f32; 2]; 3],
    /// Three per point.
    means: Vec<u8>,
    /// Four per lobe: the octahedral u, v as little-endian u16 (raw bytes, where postcard
    /// would spend up to three on a varint u16).
    axes: Vec<u8>,
    /// One per lobe.
    sharpness: Vec<u8>,
    /// One per lobe and channel the plan gives that lobe.
    amps: Vec<u8>,
}

fn eight() -> u8 {
    8
}

/// The stored form of amplitude codes narrower than 8 bits: [`CodedData`] with its `amps`
/// packed `amp_bits` each from the lowest bit of the first byte up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct PackedData {
    amp_bits: u8,
    mean_range: [[f32; 2]; 3],
    amp_range: [[f32; 2]; 3],
    means: Vec<u8>,
    axes: Vec<u8>,
    sharpness: Vec<u8>,
    amps: Vec<u8>,
}

impl From<CodedData> for PackedData {
    fn from(q: CodedData) -> Self {
        let mut w = plf_core::bits::BitWriter::default();
        for &a in &q.amps {
            w.push(u32::from(a), u32::from(q.amp_bits));
        }
        Self {
            amp_bits: q.amp_bits,
            mean_range: q.mean_range,
            amp_range: q.amp_range,
            means: q.means,
            axes: q.axes,
            sharpness: q.sharpness,
            amps: w.finish(),
        }
    }
}

impl PackedData {
    /// The codes unpacked, for a field whose lobes take `amps` amplitudes.
    ///
    /// # Errors
    /// [`Error::Layout`] for a width other than 6, 5 or 4, a packed length that disagrees
    /// with `amps`, or set bits after the last code.
    pub(crate) fn unpacked(self, amps: usize) -> Result<CodedData> {
        let bad = |what: String| Err(Error::Layout(format!("sg: packed payload: {what}")));
        let bits = u32::from(self.amp_bits);
        if !(4..=6).contains(&bits) {
            return bad(format!(
                "amplitude codes of {bits} bits (they are 6, 5 or 4; 8-bit codes are stored unpacked)"
            ));
        }
        let need = (amps * bits as usize).div_ceil(8);
        if self.amps.len() != need {
            return bad(format!(
                "{amps} amplitudes of {bits} bits need {need} bytes, not {}",
                self.amps.len()
            ));
        }
        let mut r = plf_core::bits::BitReader::new(&self.amps);
        let codes = (0..amps).map(|_| r.take(bits) as u8).collect();
        if r.rest() != 0 {
            return bad(format!(
                "the unused bits of the last amplitude byte are {:#b}, not 0",
                r.rest()
            ));
        }
        Ok(CodedData {
            amp_bits: self.amp_bits,
            mean_range: self.mean_range,
            amp_range: self.amp_range,
            means: self.means,
            axes: self.axes,
            sharpness: self.sharpness,
            amps: codes,
        })
    }
}

/// The largest code of `bits` bits.
fn levels(bits: u8) -> f32 {
    f32::from((1u16 << bits) - 1)
}

fn step(r: [f32; 2], bits: u8) -> f32 {
    (r[1] - r[0]) / levels(bits)
}

/// The codes of a quantised field as the batch kernel reads them (`C`: 8-bit codes of range
/// steps, or f16 bits): per block its points' mean codes and, per lobe slot, the amplitude
/// codes side by side (the axes and sharpness stay f32 lanes beside them: decoding them per
/// view would cost more than they weigh).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CodeLanes<C> {
    /// Per block, three: the mean codes per channel.
    pub(crate) means: Vec<[C; LANES]>,
    /// Per lobe slot of each block (the blocks' slots in order), three: the amplitude codes per
    /// channel (0 where the plan gives the channel no amplitude or the point no lobe there).
    pub(crate) amps: Vec<[C; LANES]>,
    /// Per channel, lo and step of the means, as lanes: a code q reads lo + q step (unused by
    /// f16 bits, which read as they are).
    pub(crate) mean_decode: [[f32x8; 2]; 3],
    /// Per channel, lo and step of the amplitudes, as lanes.
    pub(crate) amp_decode: [[f32x8; 2]; 3],
}

/// A code the kernel reads in the lanes: by the operations of the stored form's reading, so
/// that the kernel's values are the field's as it reads back.
pub(crate) trait LaneCode: Copy + Default {
    /// Eight codes as lanes, `lo_step` the code's range decoding where it has one.
    fn read<L: Lane>(isa: L::Isa, code: [Self; LANES], lo_step: &[f32x8; 2]) -> L;
}

impl LaneCode for u8 {
    /// lo + q step.
    #[inline(always)]
    fn read<L: Lane>(isa: L::Isa, code: [u8; LANES], [lo, step]: &[f32x8; 2]) -> L {
        L::from_wide(isa, *lo) + L::from_bytes(isa, code) * L::from_wide(isa, *step)
    }
}

impl LaneCode for u16 {
    /// The half float (exact).
    #[inline(always)]
    fn read<L: Lane>(isa: L::Isa, code: [u16; LANES], _: &[f32x8; 2]) -> L {
        L::from_f16s(isa, code)
    }
}

/// The codes of a field's stored form as its kernel reads them.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum LaneCodes {
    /// The forms of range steps (`q8` to `q4`), each code a byte.
    Steps(CodeLanes<u8>),
    /// The `f16` form.
    Half(CodeLanes<u16>),
}

impl LaneCodes {
    /// The bytes of codes a point's block holds, per point.
    pub(crate) fn bytes_per_point(&self) -> usize {
        match self {
            Self::Steps(q) => q.means.len() + q.amps.len(),
            Self::Half(q) => 2 * (q.means.len() + q.amps.len()),
        }
    }
}

/// A quantised field's stored form.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Coded {
    /// Range steps of 8, 6, 5 or 4 bits.
    Steps(CodedData),
    /// Half floats.
    Half(HalfData),
}

impl Coded {
    /// The same stored form for the points `order` (see [`CodedData::gathered`]).
    pub(crate) fn gathered(&self, counts: &[u8], budgets: [usize; 3], order: &[usize]) -> Self {
        match self {
            Self::Steps(q) => Self::Steps(q.gathered(counts, budgets, order)),
            Self::Half(h) => Self::Half(h.gathered(counts, budgets, order)),
        }
    }

    /// The codes in lane blocks (see [`CodedData::lanes`]).
    pub(crate) fn lanes(&self, counts: &[u8], budgets: [usize; 3], slots: &[usize]) -> LaneCodes {
        match self {
            Self::Steps(q) => LaneCodes::Steps(q.lanes(counts, budgets, slots)),
            Self::Half(h) => LaneCodes::Half(h.lanes(counts, budgets, slots)),
        }
    }
}

/// The `f16` stored form (format version 6 on): little-endian pairs of bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct HalfData {
    /// Six per point: the f16 bits of the mean per channel.
    means: Vec<u8>,
    /// Four per lobe: the octahedral u, v, as in [`CodedData`].
    axes: Vec<u8>,
    /// Two per lobe: the 16-bit step of the sharpness's logarithm.
    sharpness: Vec<u8>,
    /// Two per amplitude (one per lobe and channel the plan gives that lobe): its f16 bits.
    amps: Vec<u8>,
}

/// Where each point's lobes and amplitudes start (one past the last at the end), for lobe
/// `counts` under the plan's `budgets`.
fn starts(counts: &[u8], budgets: [usize; 3]) -> (Vec<usize>, Vec<usize>) {
    let (mut lobe_at, mut amp_at) = (
        Vec::with_capacity(counts.len() + 1),
        Vec::with_capacity(counts.len() + 1),
    );
    let (mut l, mut a) = (0usize, 0usize);
    for &c in counts {
        lobe_at.push(l);
        amp_at.push(a);
        l += usize::from(c);
        a += (0..usize::from(c))
            .map(|j| active(budgets, j).count())
            .sum::<usize>();
    }
    lobe_at.push(l);
    amp_at.push(a);
    (lobe_at, amp_at)
}

/// Codes in lane blocks: `means` three per point, `amps` in stored order, for points with
/// lobe `counts`, `slots[b]` lobe slots in block b.
fn code_lanes<C: Copy + Default>(
    means: &[C],
    amps: &[C],
    counts: &[u8],
    budgets: [usize; 3],
    slots: &[usize],
    decode: [[[f32x8; 2]; 3]; 2],
) -> CodeLanes<C> {
    let nb = slots.len();
    let mut out = CodeLanes {
        means: vec![[C::default(); LANES]; 3 * nb],
        amps: vec![[C::default(); LANES]; 3 * slots.iter().sum::<usize>()],
        mean_decode: decode[0],
        amp_decode: decode[1],
    };
    let (mut at_amp, mut slot_base) = (0usize, 0usize);
    for (b, &n) in slots.iter().enumerate() {
        for lane in 0..LANES {
            let p = b * LANES + lane;
            let Some(&count) = counts.get(p) else { break };
            for c in 0..3 {
                out.means[3 * b + c][lane] = means[3 * p + c];
            }
            for j in 0..usize::from(count) {
                for c in active(budgets, j) {
                    out.amps[3 * (slot_base + j) + c][lane] = amps[at_amp];
                    at_amp += 1;
                }
            }
        }
        slot_base += n;
    }
    out
}

/// Little-endian pairs of bytes as u16.
fn pairs(b: &[u8]) -> Vec<u16> {
    b.chunks_exact(2)
        .map(|p| u16::from_le_bytes([p[0], p[1]]))
        .collect()
}

impl HalfData {
    /// The same values for the points `order` (lobe `counts` as stored).
    pub(crate) fn gathered(&self, counts: &[u8], budgets: [usize; 3], order: &[usize]) -> Self {
        let (lobe_at, amp_at) = starts(counts, budgets);
        let mut out = Self {
            means: Vec::with_capacity(self.means.len()),
            axes: Vec::with_capacity(self.axes.len()),
            sharpness: Vec::with_capacity(self.sharpness.len()),
            amps: Vec::with_capacity(self.amps.len()),
        };
        for &p in order {
            out.means.extend_from_slice(&self.means[6 * p..6 * p + 6]);
            out.axes
                .extend_from_slice(&self.axes[4 * lobe_at[p]..4 * lobe_at[p + 1]]);
            out.sharpness
                .extend_from_slice(&self.sharpness[2 * lobe_at[p]..2 * lobe_at[p + 1]]);
            out.amps
                .extend_from_slice(&self.amps[2 * amp_at[p]..2 * amp_at[p + 1]]);
        }
        out
    }

    /// The half floats in lane blocks (see [`CodedData::lanes`]).
    pub(crate) fn lanes(
        &self,
        counts: &[u8],
        budgets: [usize; 3],
        slots: &[usize],
    ) -> CodeLanes<u16> {
        let unused = [[f32x8::ZERO; 2]; 3];
        code_lanes(
            &pairs(&self.means),
            &pairs(&self.amps),
            counts,
            budgets,
            slots,
            [unused, unused],
        )
    }
}

impl CodedData {
    /// The number of amplitude codes a field with lobe `counts` holds.
    pub(crate) fn amplitude_count(counts: &[u8], budgets: [usize; 3]) -> usize {
        counts
            .iter()
            .map(|&c| {
                (0..c as usize)
                    .map(|j| active(budgets, j).count())
                    .sum::<usize>()
            })
            .sum()
    }

    /// The same codes for the points `order`: point i is the field's point `order[i]` (lobe
    /// `counts` as stored).
    pub(crate) fn gathered(&self, counts: &[u8], budgets: [usize; 3], order: &[usize]) -> Self {
        let (lobe_at, amp_at) = starts(counts, budgets);
        let mut out = Self {
            amp_bits: self.amp_bits,
            mean_range: self.mean_range,
            amp_range: self.amp_range,
            means: Vec::new(),
            axes: Vec::new(),
            sharpness: Vec::new(),
            amps: Vec::new(),
        };
        for &p in order {
            out.means.extend_from_slice(&self.means[3 * p..3 * p + 3]);
            out.axes
                .extend_from_slice(&self.axes[4 * lobe_at[p]..4 * lobe_at[p + 1]]);
            out.sharpness
                .extend_from_slice(&self.sharpness[lobe_at[p]..lobe_at[p + 1]]);
            out.amps
                .extend_from_slice(&self.amps[amp_at[p]..amp_at[p + 1]]);
        }
        out
    }

    /// The codes in lane blocks for points with these lobe `counts`, `slots[b]` lobe slots in
    /// block b.
    pub(crate) fn lanes(
        &self,
        counts: &[u8],
        budgets: [usize; 3],
        slots: &[usize],
    ) -> CodeLanes<u8> {
        code_lanes(
            &self.means,
            &self.amps,
            counts,
            budgets,
            slots,
            [
                self.mean_range
                    .map(|r| [f32x8::splat(r[0]), f32x8::splat(step(r, 8))]),
                self.amp_range
                    .map(|r| [f32x8::splat(r[0]), f32x8::splat(step(r, self.amp_bits))]),
            ],
        )
    }
}

/// The code of `v` in range `r` at `bits` bits.
fn code(v: f32, r: [f32; 2], bits: u8) -> u8 {
    let s = step(r, bits);
    if s > 0.0 {
        ((v - r[0]) / s).round().clamp(0.0, levels(bits)) as u8
    } else {
        0
    }
}

/// The value of code `q` in range `r` at `bits` bits.
fn decode(q: u8, r: [f32; 2], bits: u8) -> f32 {
    r[0] + f32::from(q) * step(r, bits)
}

/// The largest sharpness code of `bits` bits (8 or 16), as f64.
fn sharpness_top(bits: u32) -> f64 {
    f64::from((1u32 << bits) - 1)
}

/// The `bits`-bit step (8 or 16) of the logarithm of `s` over [`MIN_SHARPNESS`]..`max`.
fn encode_sharpness(s: f32, max: f32, bits: u32) -> u16 {
    let (lo, hi) = (MIN_SHARPNESS.ln(), f64::from(max).ln());
    if hi <= lo {
        return 0;
    }
    let top = sharpness_top(bits);
    ((f64::from(s).ln() - lo) / (hi - lo) * top)
        .round()
        .clamp(0.0, top) as u16
}

/// The sharpness of a `bits`-bit code `q`, within [`MIN_SHARPNESS`]..`max`.
fn decode_sharpness(q: u16, max: f32, bits: u32) -> f32 {
    let (lo, hi) = (MIN_SHARPNESS.ln(), f64::from(max).ln());
    let s = (lo + f64::from(q) / sharpness_top(bits) * (hi - lo).max(0.0)).exp() as f32;
    s.clamp(MIN_SHARPNESS as f32, max)
}

/// The range of `values`, [0, 0] when there is none.
fn range(values: impl Iterator<Item = f32>) -> [f32; 2] {
    let (lo, hi) = values.fold((f32::MAX, f32::MIN), |(a, b), v| (a.min(v), b.max(v)));
    if lo <= hi { [lo, hi] } else { [0.0, 0.0] }
}

/// Quantise a field's points; returns the stored form and the points as they read back.
///
/// # Errors
/// As [`dequantize`], when a value is not finite (a fit never gives one).
pub(crate) fn quantize(
    points: &[PointSg],
    budgets: [usize; 3],
    max: f32,
    amp_bits: u8,
) -> Result<(CodedData, Vec<PointSg>)> {
    let mean_range = [0, 1, 2].map(|c| range(points.iter().map(|p| p.mean[c])));
    let amp_range = [0, 1, 2].map(|c| {
        range(points.iter().flat_map(|p| {
            p.lobes
                .iter()
                .enumerate()
                .filter(move |(j, _)| *j < budgets[c])
                .map(move |(_, l)| l.amplitude[c])
        }))
    });
    let mut q = CodedData {
        amp_bits,
        mean_range,
        amp_range,
        means: Vec::with_capacity(3 * points.len()),
        axes: Vec::new(),
        sharpness: Vec::new(),
        amps: Vec::new(),
    };
    for p in points {
        q.means
            .extend((0..3).map(|c| code(p.mean[c], mean_range[c], 8)));
        for (j, l) in p.lobes.iter().enumerate() {
            q.axes
                .extend(encode_axis(l.axis).iter().flat_map(|v| v.to_le_bytes()));
            q.sharpness
                .push(encode_sharpness(l.sharpness, max, 8) as u8);
            q.amps
                .extend(active(budgets, j).map(|c| code(l.amplitude[c], amp_range[c], amp_bits)));
        }
    }
    let counts: Vec<u8> = points.iter().map(|p| p.lobes.len() as u8).collect();
    let back = dequantize(&q, &counts, budgets, max)?;
    Ok((q, back))
}

/// The points a quantised payload holds, for the lobe `counts` of the file.
///
/// # Errors
/// [`Error::Layout`] when a range is not finite or reversed, or a length disagrees with the
/// counts.
pub(crate) fn dequantize(
    q: &CodedData,
    counts: &[u8],
    budgets: [usize; 3],
    max: f32,
) -> Result<Vec<PointSg>> {
    let bad = |what: String| Error::Layout(format!("sg: quantised payload: {what}"));
    for (name, ranges) in [("mean", &q.mean_range), ("amplitude", &q.amp_range)] {
        if let Some(r) = ranges
            .iter()
            .find(|r| !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]))
        {
            return Err(bad(format!("{name} range {r:?} is not a finite [lo, hi]")));
        }
    }
    let lobes: usize = counts.iter().map(|&c| c as usize).sum();
    let amps = CodedData::amplitude_count(counts, budgets);
    let want = [
        ("means", q.means.len(), 3 * counts.len()),
        ("axis bytes", q.axes.len(), 4 * lobes),
        ("sharpness values", q.sharpness.len(), lobes),
        ("amplitudes", q.amps.len(), amps),
    ];
    if let Some((name, got, need)) = want.into_iter().find(|(_, got, need)| got != need) {
        return Err(bad(format!("{got} {name} for {need}")));
    }
    let top = levels(q.amp_bits);
    if let Some(i) = q.amps.iter().position(|&a| f32::from(a) > top) {
        return Err(bad(format!(
            "amplitude code {i} is {} (codes of {} bits are 0 to {top})",
            q.amps[i], q.amp_bits
        )));
    }
    let (mut at_lobe, mut at_amp) = (0usize, 0usize);
    let mut points = Vec::with_capacity(counts.len());
    for (p, &count) in counts.iter().enumerate() {
        let mean = [0, 1, 2].map(|c| decode(q.means[3 * p + c], q.mean_range[c], 8));
        let mut lobes = Vec::with_capacity(count as usize);
        for j in 0..count as usize {
            let b = &q.axes[4 * at_lobe..4 * at_lobe + 4];
            let axis = decode_axis([
                u16::from_le_bytes([b[0], b[1]]),
                u16::from_le_bytes([b[2], b[3]]),
            ]);
            let sharpness = decode_sharpness(q.sharpness[at_lobe].into(), max, 8);
            at_lobe += 1;
            let mut amplitude = [0.0f32; 3];
            for c in active(budgets, j) {
                amplitude[c] = decode(q.amps[at_amp], q.amp_range[c], q.amp_bits);
                at_amp += 1;
            }
            lobes.push(Lobe {
                axis,
                sharpness,
                amplitude,
            });
        }
        points.push(PointSg { mean, lobes });
    }
    Ok(points)
}

/// Quantise a field's points to the `f16` form; returns it and the points as they read back.
///
/// # Errors
/// [`Error::InvalidParameter`] naming the point, lobe and channel of a mean or amplitude beyond
/// f16's range (a magnitude above 65504).
pub(crate) fn quantize_half(
    points: &[PointSg],
    budgets: [usize; 3],
    max: f32,
) -> Result<(HalfData, Vec<PointSg>)> {
    let half = |v: f32, what: &dyn Fn() -> String| {
        f16_bits(v)
            .map(u16::to_le_bytes)
            .ok_or_else(|| Error::InvalidParameter {
                name: "quantize",
                reason: format!(
                    "sg: {} is {v}, beyond f16's range (65504): use q8 or f32",
                    what()
                ),
            })
    };
    let mut h = HalfData {
        means: Vec::with_capacity(6 * points.len()),
        axes: Vec::new(),
        sharpness: Vec::new(),
        amps: Vec::new(),
    };
    for (p, point) in points.iter().enumerate() {
        for (c, &m) in point.mean.iter().enumerate() {
            h.means
                .extend(half(m, &|| format!("the mean of point {p}, channel {c},"))?);
        }
        for (j, l) in point.lobes.iter().enumerate() {
            h.axes
                .extend(encode_axis(l.axis).iter().flat_map(|v| v.to_le_bytes()));
            h.sharpness
                .extend(encode_sharpness(l.sharpness, max, 16).to_le_bytes());
            for c in active(budgets, j) {
                h.amps.extend(half(l.amplitude[c], &|| {
                    format!("the amplitude of point {p}, lobe {j}, channel {c},")
                })?);
            }
        }
    }
    let counts: Vec<u8> = points.iter().map(|p| p.lobes.len() as u8).collect();
    let back = dequantize_half(&h, &counts, budgets, max)?;
    Ok((h, back))
}

/// The points an `f16` payload holds, for the lobe `counts` of the file.
///
/// # Errors
/// [`Error::Layout`] when a length disagrees with the counts or a half float is infinite, NaN
/// or subnormal (never written: [`f16_bits`] writes 0 below the smallest normal).
pub(crate) fn dequantize_half(
    h: &HalfData,
    counts: &[u8],
    budgets: [usize; 3],
    max: f32,
) -> Result<Vec<PointSg>> {
    let bad = |what: String| Error::Layout(format!("sg: f16 payload: {what}"));
    let (lobe_at, amp_at) = starts(counts, budgets);
    let (lobes, amps) = (lobe_at[counts.len()], amp_at[counts.len()]);
    let want = [
        ("mean bytes", h.means.len(), 6 * counts.len()),
        ("axis bytes", h.axes.len(), 4 * lobes),
        ("sharpness bytes", h.sharpness.len(), 2 * lobes),
        ("amplitude bytes", h.amps.len(), 2 * amps),
    ];
    if let Some((name, got, need)) = want.into_iter().find(|(_, got, need)| got != need) {
        return Err(bad(format!("{got} {name} for {need}")));
    }
    let (means, amps) = (pairs(&h.means), pairs(&h.amps));
    for (name, values, is_mean) in [("mean", &means, true), ("amplitude", &amps, false)] {
        // A normal number or a zero: the exponent neither all ones (infinite, NaN) nor zero
        // under a mantissa that is not (subnormal).
        let invalid = |&v: &u16| {
            let (e, m) = (v & 0x7c00, v & 0x03ff);
            e == 0x7c00 || (e == 0 && m != 0)
        };
        if let Some(i) = values.iter().position(invalid) {
            let at = if is_mean {
                format!("{name} of point {}, channel {}", i / 3, i % 3)
            } else {
                format!("{name} {i}")
            };
            return Err(bad(format!(
                "{at} is 0x{:04x}: infinite, NaN or subnormal",
                values[i]
            )));
        }
    }
    let sharpness = pairs(&h.sharpness);
    let mut points = Vec::with_capacity(counts.len());
    let mut at_amp = 0usize;
    for (p, &count) in counts.iter().enumerate() {
        let mean = [0, 1, 2].map(|c| f16_scalar(means[3 * p + c]));
        let mut out = Vec::with_capacity(count as usize);
        for j in 0..usize::from(count) {
            let l = lobe_at[p] + j;
            let b = &h.axes[4 * l..4 * l + 4];
            let axis = decode_axis([
                u16::from_le_bytes([b[0], b[1]]),
                u16::from_le_bytes([b[2], b[3]]),
            ]);
            let mut amplitude = [0.0f32; 3];
            for c in active(budgets, j) {
                amplitude[c] = f16_scalar(amps[at_amp]);
                at_amp += 1;
            }
            out.push(Lobe {
                axis,
                sharpness: decode_sharpness(sharpness[l], max, 16),
                amplitude,
            });
        }
        points.push(PointSg { mean, lobes: out });
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;
    use plf_core::glam::Vec3;

    #[test]
    fn a_range_of_nan_or_reversed_and_lengths_that_disagree_are_refused() {
        let point = PointSg {
            mean: [0.1, 0.2, 0.3],
            lobes: vec![Lobe {
                axis: [0.0, 0.0, 1.0],
                sharpness: 8.0,
                amplitude: [0.5, 0.4, 0.3],
            }],
        };
        let (q, _) = quantize(&[point.clone(), point], [1; 3], 256.0, 8).unwrap();
        let ok = |q: &CodedData| dequantize(q, &[1, 1], [1; 3], 256.0);
        assert!(ok(&q).is_ok());
        for edit in [
            (|q: &mut CodedData| q.mean_range[1][0] = f32::NAN) as fn(&mut CodedData),
            |q| q.amp_range[2] = [1.0, 0.0],
            |q| q.amp_range[0][1] = f32::INFINITY,
            |q| {
                q.means.pop();
            },
            |q| q.axes.push(0),
            |q| {
                q.sharpness.pop();
            },
            |q| q.amps.push(0),
        ] {
            let mut bad = q.clone();
            edit(&mut bad);
            let e = ok(&bad).unwrap_err().to_string();
            assert!(e.contains("quantised payload"), "{e}");
        }
        assert!(dequantize(&q, &[1, 2], [2; 3], 256.0).is_err());
    }

    #[test]
    fn packed_amplitudes_round_trip_and_damage_is_refused_by_name() {
        let points: Vec<PointSg> = (0..5)
            .map(|i| PointSg {
                mean: [0.1, 0.2, 0.3],
                lobes: vec![Lobe {
                    axis: [0.0, 0.0, 1.0],
                    sharpness: 8.0,
                    amplitude: [0.1 * i as f32, 0.4, -0.3 * i as f32],
                }],
            })
            .collect();
        let (q, back) = quantize(&points, [1; 3], 256.0, 5).unwrap();
        let packed = PackedData::from(q.clone());
        // 15 codes of 5 bits: 10 bytes, the last with five unused bits.
        assert_eq!(packed.amps.len(), 10);
        assert_eq!(packed.clone().unpacked(15).unwrap(), q);
        assert_eq!(dequantize(&q, &[1; 5], [1; 3], 256.0).unwrap(), back);
        let refused = |edit: fn(&mut PackedData), amps: usize| {
            let mut p = packed.clone();
            edit(&mut p);
            p.unpacked(amps).unwrap_err().to_string()
        };
        assert!(refused(|p| p.amp_bits = 8, 15).contains("codes of 8 bits"));
        assert!(refused(|p| p.amp_bits = 3, 15).contains("codes of 3 bits"));
        assert!(
            refused(
                |p| {
                    p.amps.pop();
                },
                15
            )
            .contains("need 10 bytes, not 9")
        );
        assert!(refused(|p| p.amps[9] |= 0x80, 15).contains("unused bits"));
        // A code above the width's largest is refused when the field is read.
        let mut wide = q.clone();
        wide.amps[2] = 32;
        let e = dequantize(&wide, &[1; 5], [1; 3], 256.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("amplitude code 2 is 32 (codes of 5 bits are 0 to 31)"),
            "{e}"
        );
    }

    /// A point with a mean and two RGB lobes, amplitudes scaled by `gain`.
    fn point(gain: f32) -> PointSg {
        PointSg {
            mean: [0.01 * gain, 0.2, -0.3],
            lobes: vec![
                Lobe {
                    axis: [0.0, 0.0, 1.0],
                    sharpness: 8.0,
                    amplitude: [0.5 * gain, 0.004, -0.3],
                },
                Lobe {
                    axis: [0.6, 0.0, 0.8],
                    sharpness: 200.0,
                    amplitude: [0.02 * gain, 0.4, 1e-6],
                },
            ],
        }
    }

    #[test]
    fn half_floats_keep_every_value_to_its_own_precision_beside_a_highlight() {
        // A dim point beside one 2,000 times as bright (linear light under a strong light):
        // q8's ranges widen to the highlight, f16's error stays relative to each value.
        let points = [point(1.0), point(2000.0)];
        let (h, back) = quantize_half(&points, [2; 3], 256.0).unwrap();
        let (_, back8) = quantize(&points, [2; 3], 256.0, 8).unwrap();
        let err = |a: f32, b: f32| (a - b).abs();
        for (want, got) in points.iter().zip(&back) {
            for c in 0..3 {
                // Half a unit in the last place (2^-11 relative), or the flush below 2^-14.
                let tol = |v: f32| (v.abs() * 2f32.powi(-11)).max(2f32.powi(-14));
                assert!(err(want.mean[c], got.mean[c]) <= tol(want.mean[c]));
                for (lw, lg) in want.lobes.iter().zip(&got.lobes) {
                    let (a, b) = (lw.amplitude[c], lg.amplitude[c]);
                    assert!(err(a, b) <= tol(a), "{a} read as {b}");
                    assert!((lg.sharpness / lw.sharpness - 1.0).abs() < 1e-4);
                    let (aw, ag) = (Vec3::from_array(lw.axis), Vec3::from_array(lg.axis));
                    assert!(aw.cross(ag).length() < 1e-4, "{aw} read as {ag}");
                }
            }
        }
        // The dim point's red amplitude (0.5) in q8: steps of about 1000 / 255.
        let dim8 = err(
            points[0].lobes[0].amplitude[0],
            back8[0].lobes[0].amplitude[0],
        );
        let dim16 = err(
            points[0].lobes[0].amplitude[0],
            back[0].lobes[0].amplitude[0],
        );
        assert!(dim8 > 0.1 && dim16 < 1e-3, "q8 {dim8}, f16 {dim16}");
        // It reads back as it was written, in any order of the points.
        assert_eq!(dequantize_half(&h, &[2, 2], [2; 3], 256.0).unwrap(), back);
        let swapped = h.gathered(&[2, 2], [2; 3], &[1, 0]);
        let again = dequantize_half(&swapped, &[2, 2], [2; 3], 256.0).unwrap();
        assert_eq!(again, vec![back[1].clone(), back[0].clone()]);
    }

    #[test]
    fn half_floats_refuse_what_they_cannot_hold_and_damage_by_name() {
        let e = quantize_half(&[point(1.0), point(2e5)], [2; 3], 256.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("the amplitude of point 1, lobe 0, channel 0, is 100000")
                && e.contains("beyond f16's range"),
            "{e}"
        );
        let (h, _) = quantize_half(&[point(1.0)], [2; 3], 256.0).unwrap();
        let refused = |edit: fn(&mut HalfData), needle: &str| {
            let mut bad = h.clone();
            edit(&mut bad);
            let e = dequantize_half(&bad, &[2], [2; 3], 256.0)
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{e} does not say {needle:?}");
        };
        refused(|h| h.means.truncate(5), "5 mean bytes for 6");
        refused(|h| h.axes.push(0), "9 axis bytes for 8");
        refused(
            |h| h.sharpness.pop().map(drop).unwrap_or(()),
            "3 sharpness bytes for 4",
        );
        refused(|h| h.amps.truncate(10), "10 amplitude bytes for 12");
        // NaN, infinity and a subnormal (never written) in a mean and an amplitude.
        refused(
            |h| h.means[2..4].copy_from_slice(&0x7e00u16.to_le_bytes()),
            "mean of point 0, channel 1 is 0x7e00",
        );
        refused(
            |h| h.amps[4..6].copy_from_slice(&0xfc00u16.to_le_bytes()),
            "amplitude 2 is 0xfc00",
        );
        refused(
            |h| h.amps[0..2].copy_from_slice(&0x0001u16.to_le_bytes()),
            "amplitude 0 is 0x0001: infinite, NaN or subnormal",
        );
    }

    #[test]
    fn values_round_to_within_half_a_step_and_sharpness_stays_in_range() {
        let r = [-0.25f32, 1.5];
        for bits in [8, 6, 5, 4] {
            for i in 0..=1000 {
                let v = r[0] + (r[1] - r[0]) * i as f32 / 1000.0;
                let q = code(v, r, bits);
                assert!(f32::from(q) <= levels(bits));
                assert!((decode(q, r, bits) - v).abs() <= 0.5 * step(r, bits) * 1.0001);
            }
            assert_eq!(decode(code(0.3, [0.3, 0.3], bits), [0.3, 0.3], bits), 0.3);
        }
        for s in [0.25f32, 1.0, 37.0, 256.0] {
            let back = decode_sharpness(encode_sharpness(s, 256.0, 8), 256.0, 8);
            assert!(
                (back / s - 1.0).abs() < 0.018 && (0.25..=256.0).contains(&back),
                "{s}: {back}"
            );
        }
    }
}
