//! Compact forms of an SH field's coefficients (`quantize=f32|f16|q8|q6|q5|q4`): how they are
//! rounded, stored, held in memory as lane blocks and decoded in the lanes.
//!
//! - `f16`: every coefficient as an IEEE binary16, rounded to nearest (ties to even); a
//!   magnitude below 2^-14 (the smallest normal f16) becomes 0, so the kernel never meets a
//!   subnormal, and a magnitude the format cannot hold (above 65504) is an encode error.
//! - `qB` (B = 8, 6, 5, 4): per channel and band l, a step s = (max over the field of |c| in
//!   that band) / z with z = 2^(B-1) - 1 (z = 32767 for the band l = 0, which is stored on 16 bits
//!   whatever B is: it is the mean colour, three numbers a point); a coefficient c is stored as
//!   the code q = round(c / s) + z (round half away from zero) clamped to 0..=2z, and reads as
//!   (q - z) s in `f32`, so 0 reads as exactly 0 and the error is at most s / 2.
//!
//! In memory the codes stay codes: the batch kernel reads them from lane blocks (16-bit lanes
//! for f16 and the band-0 codes, 8-bit lanes for q8 to q5, two 4-bit codes a byte for q4) and
//! decodes them with the lanes' own arithmetic, the single-point path with the same IEEE
//! operations on one lane, so the two agree bit for bit and a field costs in memory about what it
//! costs on disk.

use plf_core::bits::{BitReader, BitWriter};
use plf_core::lanes::{LANES, Lane, block_count, f16_bits, f16_scalar};
use plf_core::wide::f32x8;
use plf_core::{Error, Result};

use crate::basis::Arith;
use serde::{Deserialize, Serialize};

/// How an SH field stores its coefficients.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ShQuantize {
    /// 32-bit floats (the fit as it is).
    #[default]
    F32,
    /// IEEE half floats.
    F16,
    /// 8-bit codes per coefficient above band 0, with per-band steps.
    Q8,
    /// 6-bit codes.
    Q6,
    /// 5-bit codes.
    Q5,
    /// 4-bit codes.
    Q4,
}

impl ShQuantize {
    /// Every form, in the order of [`ShQuantize::NAMES`].
    pub const ALL: [ShQuantize; 6] = [
        ShQuantize::F32,
        ShQuantize::F16,
        ShQuantize::Q8,
        ShQuantize::Q6,
        ShQuantize::Q5,
        ShQuantize::Q4,
    ];
    /// The option values, as `quantize=` takes them.
    pub const NAMES: [&'static str; 6] = ["f32", "f16", "q8", "q6", "q5", "q4"];

    /// The option value of this form.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// Bits per coefficient above band 0.
    pub fn bits(self) -> u32 {
        [32, 16, 8, 6, 5, 4][self as usize]
    }

    /// The code form of `bits` bits (8, 6, 5 or 4).
    fn of_bits(bits: u8) -> Option<Self> {
        match bits {
            8 => Some(Self::Q8),
            6 => Some(Self::Q6),
            5 => Some(Self::Q5),
            4 => Some(Self::Q4),
            _ => None,
        }
    }

    /// The zero code z of a band: codes run 0..=2z and read as (q - z) step.
    pub(crate) fn zero(self, band: usize) -> u32 {
        if band == 0 {
            32767
        } else {
            (1 << (self.bits() - 1)) - 1
        }
    }
}

/// The stored coefficients, after the field's parameters (`docs/FORMAT.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) enum StoredCoeffs {
    /// Point after point, channel after channel, (L_c + 1)^2 each.
    F32(Vec<f32>),
    /// The same order, two little-endian bytes per coefficient.
    F16(Vec<u8>),
    /// Codes of `bits` bits.
    Q {
        /// 8, 6, 5 or 4.
        bits: u8,
        /// Per channel, per band l = 0..=L_c, the step.
        steps: Vec<f32>,
        /// Per point, per channel, the band-0 code as two little-endian bytes.
        dc: Vec<u8>,
        /// Per point, per channel, the codes of the coefficients above band 0, `bits` each,
        /// packed from the lowest bit of the first byte up; the last byte's unused bits are 0.
        ac: Vec<u8>,
    },
    /// Band 0 as 16-bit codes, the bands above it as the index of a codebook entry.
    Codebook {
        /// Bits per index, 1 to 16.
        bits: u8,
        /// Per channel, the step of its band-0 codes.
        steps: Vec<f32>,
        /// The entries: each the coefficients above band 0 of every channel, in point order
        /// (stride - 3 each).
        entries: Vec<f32>,
        /// Per point, per channel, the band-0 code as two little-endian bytes.
        dc: Vec<u8>,
        /// Per point its entry's index, `bits` each, packed as the codes of `Q`.
        index: Vec<u8>,
    },
}

/// A codebook of the bands above band 0.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Codebook {
    /// The entries, `dim` coefficients each.
    pub(crate) entries: Vec<f32>,
    /// Coefficients above band 0 per point (stride - 3).
    pub(crate) dim: usize,
    /// Bits per stored index.
    bits: u8,
}

/// The coefficients of the points in lane blocks.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Lanes {
    F32(Vec<f32x8>),
    F16(Vec<[u16; LANES]>),
    /// Band-0 codes (three per block, one per channel) and the codes above band 0 as z - q
    /// ([`Ac`]: `stride - 3` bytes a block, or the pairs of 4-bit codes of [`nibble_pairs`]).
    Q {
        dc: Vec<[u16; LANES]>,
        ac: Ac,
    },
    /// Band-0 codes (three per block) and each point's codebook index (one per block).
    Codebook {
        dc: Vec<[u16; LANES]>,
        index: Vec<[u16; LANES]>,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Ac {
    /// Codes of 5 to 8 bits as their distance below the zero code, z - q (-128 to 127 for 8
    /// bits, whose zero code is 127), so that the kernel reads them as values with nothing to
    /// subtract; the padding lanes hold 0.
    Bytes(Vec<[i8; LANES]>),
    /// 4-bit codes as z - q too (-7 to 7; zero code 7), two coefficients of a channel in one
    /// signed byte per point ([`nibble_pairs`]): coefficients 2i and 2i + 1 above band 0 of a
    /// channel, l and h, as 16 h + l in the channel's entry i (h = 0 past an odd count), so
    /// that one load and sign extension decode both ([`Lane::from_low_i4s`],
    /// [`Lane::from_high_i4s`]). With where each channel's entries start within a block's,
    /// and a block's entries ([`nibble_pairs`], worked out once).
    Nibbles {
        pairs: Vec<[i8; LANES]>,
        from: [usize; 3],
        per_block: usize,
    },
    /// Codes of 5 to 8 bits as z - q, as [`Ac::Bytes`], of a field whose three channels all
    /// have one order from 1 to [`PAIRED_MAX_ORDER`], held in pairs for the kernel that
    /// multiplies them in integers: per block and channel, `per_channel` entries
    /// ([`paired_layout`]), entry k holding the channel's coefficients 2k and 2k + 1 above
    /// band 0 side by side for each point (bytes 2 lane and 2 lane + 1), 0 past the channel's
    /// count.
    Pairs {
        pairs: Vec<[i8; 2 * LANES]>,
        per_channel: usize,
    },
}

/// The largest order whose byte codes are held in pairs ([`Ac::Pairs`]): that of the closed
/// forms, into which the kernel folds its weights' scale. Their values times 2^15
/// ([`PAIR_WEIGHT_SCALE`]) fit 16-bit integers (|Y| <= 0.85 up to order 4; tested), as they
/// would not from order 6 on (its zonal value at the pole is 1.02).
pub(crate) const PAIRED_MAX_ORDER: usize = 4;

/// The scale of the paired kernel's weights, 2^15: a basis value Y is multiplied as the
/// integer round(Y 2^15), and each band's exact integer sum times 2^-15 (folded into its step).
pub(crate) const PAIR_WEIGHT_SCALE: f32 = 32768.0;

/// The entries per block and channel of codes held in pairs ([`Ac::Pairs`]), for channels of
/// `counts` coefficients: where all three have one order from 1 to [`PAIRED_MAX_ORDER`],
/// ceil((count - 1) / 2); otherwise none (the codes are held one a coefficient).
pub(crate) fn paired_layout(counts: [usize; 3]) -> Option<usize> {
    let n = counts[0];
    let root = n.isqrt();
    let paired = counts.iter().all(|&c| c == n)
        && root * root == n
        && (2..=PAIRED_MAX_ORDER + 1).contains(&root);
    paired.then(|| (n - 1).div_ceil(2))
}

/// The coefficients of a field: the codes in lane blocks with what decodes them.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Store {
    pub(crate) form: ShQuantize,
    pub(crate) lanes: Lanes,
    /// Per channel, per band, the step (code forms only).
    steps: Vec<f32>,
    /// Per channel and band, the step as the kernel multiplies by it (code forms only): for
    /// codes held as z - q ([`Ac::Bytes`]), those of the bands above band 0 negated.
    kernel_steps: Vec<f32>,
    /// [`Store::kernel_steps`] as lanes.
    pub(crate) step_lanes: Vec<f32x8>,
    /// Per coefficient index j, the index of its band's step.
    slots: Vec<usize>,
    /// Per coefficient index j, its band l.
    bands: Vec<usize>,
    /// Coefficients per point of each channel.
    counts: [usize; 3],
    /// Coefficients per point.
    stride: usize,
    /// The codebook of the bands above band 0, when they are stored as its indices.
    pub(crate) codebook: Option<Codebook>,
}

/// The band of every coefficient index of a point whose channels have `counts` coefficients.
fn bands_of(counts: [usize; 3]) -> Vec<usize> {
    counts
        .iter()
        .flat_map(|&n| (0..n).map(|i| (i as f64).sqrt() as usize))
        .collect()
}

/// Where each channel's pairs of 4-bit codes above band 0 start within a block's entries of
/// [`Ac::Nibbles`], and the block's entries: ceil((count - 1) / 2) per channel.
pub(crate) fn nibble_pairs(counts: [usize; 3]) -> ([usize; 3], usize) {
    let mut from = [0; 3];
    let mut at = 0;
    for (c, &n) in counts.iter().enumerate() {
        from[c] = at;
        at += n.saturating_sub(1).div_ceil(2);
    }
    (from, at)
}

/// The index of a band's step in the per-channel, per-band step list.
fn band_slots(counts: [usize; 3]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut first = 0;
    for &n in &counts {
        let order = (n as f64).sqrt() as usize - 1;
        out.extend((0..n).map(|i| first + (i as f64).sqrt() as usize));
        first += order + 1;
    }
    out
}

/// The lanes the SH kernels run on ([`plf_core::lanes::dispatch`]): the arithmetic and the
/// decodings of the stored forms of [`Lane`], with the arithmetic of the basis ([`Arith`]).
pub(crate) trait ShLane: Lane + Arith {}

impl<L: Lane + Arith> ShLane for L {}

impl Store {
    /// f32 coefficients, point after point (`stride` each), in lane blocks.
    pub(crate) fn from_f32(counts: [usize; 3], coeffs: &[f32]) -> Self {
        let stride: usize = counts.iter().sum();
        let points = coeffs.len() / stride;
        let mut blocks = vec![f32x8::ZERO; block_count(points) * stride];
        for (p, point) in coeffs.chunks_exact(stride).enumerate() {
            let (b, lane) = (p / LANES, p % LANES);
            for (slot, &c) in blocks[b * stride..(b + 1) * stride].iter_mut().zip(point) {
                slot.as_mut_array()[lane] = c;
            }
        }
        Self {
            form: ShQuantize::F32,
            lanes: Lanes::F32(blocks),
            steps: Vec::new(),
            kernel_steps: Vec::new(),
            step_lanes: Vec::new(),
            slots: band_slots(counts),
            bands: bands_of(counts),
            counts,
            stride,
            codebook: None,
        }
    }

    /// Codes of `form`, point after point (`stride` each: f16 bits, or codes), in lane blocks.
    fn from_codes(form: ShQuantize, counts: [usize; 3], steps: Vec<f32>, codes: &[u32]) -> Self {
        let stride: usize = counts.iter().sum();
        let points = codes.len() / stride;
        let blocks = block_count(points);
        let bands = bands_of(counts);
        let slots = band_slots(counts);
        // The steps of the bands above band 0 negated where those codes are held as z - q
        // (f16 has no steps).
        let mut kernel_steps = steps.clone();
        if Self::holds_signed(form) {
            for (&slot, &band) in slots.iter().zip(&bands) {
                if band > 0 {
                    kernel_steps[slot] = -steps[slot];
                }
            }
        }
        let step_lanes = kernel_steps.iter().map(|&s| f32x8::splat(s)).collect();
        let lanes = match form {
            ShQuantize::F32 => unreachable!("f32 coefficients are not codes"),
            ShQuantize::F16 => {
                let mut v = vec![[0u16; LANES]; blocks * stride];
                for (i, &q) in codes.iter().enumerate() {
                    let (p, j) = (i / stride, i % stride);
                    v[(p / LANES) * stride + j][p % LANES] = q as u16;
                }
                Lanes::F16(v)
            }
            _ => {
                let ac_stride = stride - 3;
                let z = form.zero(1) as u8;
                // Padding lanes hold the zero code: they read as 0.
                let mut dc = vec![[32767u16; LANES]; blocks * 3];
                let mut bytes = vec![[z; LANES]; blocks * ac_stride];
                for (i, &q) in codes.iter().enumerate() {
                    let (p, j) = (i / stride, i % stride);
                    let (b, lane) = (p / LANES, p % LANES);
                    let c = channel_of(counts, j);
                    if bands[j] == 0 {
                        dc[b * 3 + c][lane] = q as u16;
                    } else {
                        bytes[b * ac_stride + j - c - 1][lane] = q as u8;
                    }
                }
                let z = i16::from(z);
                let signed = |l: &[u8; LANES]| l.map(|q| (z - i16::from(q)) as i8);
                let ac = if form == ShQuantize::Q4 {
                    let (from, per_block) = nibble_pairs(counts);
                    let mut pairs = vec![[0i8; LANES]; blocks * per_block];
                    for b in 0..blocks {
                        let mut a = b * ac_stride;
                        for (c, &n) in counts.iter().enumerate() {
                            for i in 0..n - 1 {
                                let r = signed(&bytes[a + i]);
                                let entry = &mut pairs[b * per_block + from[c] + i / 2];
                                // |r| <= 7: 16 h + l lies in -119..=119.
                                let weight = if i.is_multiple_of(2) { 1 } else { 16 };
                                for (e, r) in entry.iter_mut().zip(r) {
                                    *e += weight * r;
                                }
                            }
                            a += n - 1;
                        }
                    }
                    Ac::Nibbles {
                        pairs,
                        from,
                        per_block,
                    }
                } else if let Some(per_channel) = paired_layout(counts) {
                    let mut pairs = vec![[0i8; 2 * LANES]; blocks * 3 * per_channel];
                    for b in 0..blocks {
                        let mut a = b * ac_stride;
                        for (c, &n) in counts.iter().enumerate() {
                            for i in 0..n - 1 {
                                let entry = &mut pairs[(b * 3 + c) * per_channel + i / 2];
                                for (lane, r) in signed(&bytes[a + i]).into_iter().enumerate() {
                                    entry[2 * lane + i % 2] = r;
                                }
                            }
                            a += n - 1;
                        }
                    }
                    Ac::Pairs { pairs, per_channel }
                } else {
                    Ac::Bytes(bytes.iter().map(signed).collect())
                };
                Lanes::Q { dc, ac }
            }
        };
        Self {
            form,
            lanes,
            steps,
            kernel_steps,
            step_lanes,
            slots,
            bands,
            counts,
            stride,
            codebook: None,
        }
    }

    /// A codebook store: band 0 as 16-bit codes with a step per channel, and per point the
    /// index of its codebook entry (codes point after point: band-0 codes, and the index at
    /// every coefficient above band 0).
    fn from_codebook_codes(
        counts: [usize; 3],
        steps: Vec<f32>,
        codes: &[u32],
        codebook: Codebook,
    ) -> Self {
        let stride: usize = counts.iter().sum();
        let points = codes.len() / stride;
        let blocks = block_count(points);
        let bands = bands_of(counts);
        let mut dc = vec![[32767u16; LANES]; blocks * 3];
        let mut index = vec![[0u16; LANES]; blocks];
        for (i, &q) in codes.iter().enumerate() {
            let (p, j) = (i / stride, i % stride);
            let (b, lane) = (p / LANES, p % LANES);
            if bands[j] == 0 {
                dc[b * 3 + channel_of(counts, j)][lane] = q as u16;
            } else {
                index[b][lane] = q as u16;
            }
        }
        Self {
            form: ShQuantize::F32,
            lanes: Lanes::Codebook { dc, index },
            step_lanes: steps.iter().map(|&s| f32x8::splat(s)).collect(),
            kernel_steps: steps.clone(),
            steps,
            slots: band_slots(counts),
            bands,
            counts,
            stride,
            codebook: Some(codebook),
        }
    }

    /// Band 0 in 16-bit codes and the bands above it as the nearest of at most `entries`
    /// codebook entries (k-means, [`crate::codebook`]).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming `codebook` when the entries are not 2 to 65536, or
    /// the plan has no band above 0.
    pub(crate) fn with_codebook(
        counts: [usize; 3],
        coeffs: &[f32],
        entries: usize,
    ) -> Result<Self> {
        let stride: usize = counts.iter().sum();
        let dim = stride - 3;
        if dim == 0 || !(2..=crate::codebook::MAX_ENTRIES).contains(&entries) {
            return Err(Error::InvalidParameter {
                name: "codebook",
                reason: format!(
                    "{entries} entries for {dim} coefficients above band 0: a codebook needs 2 \
                     to {} entries and a plan of order 1 or more",
                    crate::codebook::MAX_ENTRIES
                ),
            });
        }
        let bands = bands_of(counts);
        let slots = band_slots(counts);
        let mut steps = vec![0.0f32; slots.last().map_or(0, |s| s + 1)];
        let mut ac = Vec::with_capacity(coeffs.len() / stride * dim);
        for point in coeffs.chunks_exact(stride) {
            for (j, &c) in point.iter().enumerate() {
                if bands[j] == 0 {
                    steps[slots[j]] = steps[slots[j]].max(c.abs());
                } else {
                    ac.push(c);
                }
            }
        }
        for s in &mut steps {
            *s /= 32767.0;
        }
        let (table, index) = crate::codebook::kmeans(&ac, dim, entries);
        let bits = (usize::BITS - (entries - 1).leading_zeros()).max(1) as u8;
        let codes: Vec<u32> = coeffs
            .iter()
            .enumerate()
            .map(|(i, &c)| {
                let j = i % stride;
                if bands[j] == 0 {
                    let step = steps[slots[j]];
                    if step > 0.0 {
                        ((c / step).round() + 32767.0).clamp(0.0, 65534.0) as u32
                    } else {
                        32767
                    }
                } else {
                    index[i / stride]
                }
            })
            .collect();
        let codebook = Codebook {
            entries: table,
            dim,
            bits,
        };
        Ok(Self::from_codebook_codes(counts, steps, &codes, codebook))
    }

    /// Quantise f32 coefficients (point after point) to `form`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when f16 cannot hold a coefficient (naming the point).
    pub(crate) fn quantize(form: ShQuantize, counts: [usize; 3], coeffs: &[f32]) -> Result<Self> {
        let stride: usize = counts.iter().sum();
        match form {
            ShQuantize::F32 => Ok(Self::from_f32(counts, coeffs)),
            ShQuantize::F16 => {
                let codes = coeffs
                    .iter()
                    .enumerate()
                    .map(|(i, &c)| {
                        f16_bits(c)
                            .map(u32::from)
                            .ok_or_else(|| Error::InvalidParameter {
                                name: "quantize",
                                reason: format!(
                                    "sh: coefficient {} of point {} is {c}, beyond f16's range \
                                 (65504): use q8 or f32",
                                    i % stride,
                                    i / stride
                                ),
                            })
                    })
                    .collect::<Result<Vec<u32>>>()?;
                Ok(Self::from_codes(form, counts, Vec::new(), &codes))
            }
            _ => {
                let bands = bands_of(counts);
                let slots = band_slots(counts);
                let mut scale = vec![0.0f32; slots.last().map_or(0, |s| s + 1)];
                for point in coeffs.chunks_exact(stride) {
                    for (j, &c) in point.iter().enumerate() {
                        scale[slots[j]] = scale[slots[j]].max(c.abs());
                    }
                }
                // The band of a step slot: slots run over the bands of each channel in turn.
                let slot_band: Vec<usize> = counts
                    .iter()
                    .flat_map(|&n| 0..(n as f64).sqrt() as usize)
                    .collect();
                let steps: Vec<f32> = scale
                    .iter()
                    .zip(&slot_band)
                    .map(|(&s, &l)| s / form.zero(l) as f32)
                    .collect();
                let codes: Vec<u32> = coeffs
                    .iter()
                    .enumerate()
                    .map(|(i, &c)| {
                        let j = i % stride;
                        let z = form.zero(bands[j]);
                        let step = steps[slots[j]];
                        if step > 0.0 {
                            ((c / step).round() + z as f32).clamp(0.0, (2 * z) as f32) as u32
                        } else {
                            z
                        }
                    })
                    .collect();
                Ok(Self::from_codes(form, counts, steps, &codes))
            }
        }
    }

    /// The step of channel `c`'s band 0, as lanes. (Inlined: the batch kernels take it once
    /// a channel and a block, and a call from one is compiled without its instructions.)
    #[inline(always)]
    pub(crate) fn dc_step_lanes(&self, c: usize) -> f32x8 {
        self.step_lanes[self.dc_slot(c)]
    }

    /// The step slot of channel `c`'s band 0.
    #[inline(always)]
    fn dc_slot(&self, c: usize) -> usize {
        let first: usize = self.counts[..c].iter().sum();
        self.slots[first]
    }

    /// Whether the codes above band 0 of `form` are held as z - q ([`Ac::Bytes`],
    /// [`Ac::Nibbles`]: every code form), so that the kernel reads them with its steps of those
    /// bands negated ([`Store::kernel_steps`]).
    pub(crate) fn holds_signed(form: ShQuantize) -> bool {
        !matches!(form, ShQuantize::F32 | ShQuantize::F16)
    }

    /// Per channel and band, the step as the kernel multiplies by it: [`Store::steps`], with
    /// those of the bands above band 0 negated where the codes are held as z - q.
    pub(crate) fn kernel_steps(&self) -> &[f32] {
        &self.kernel_steps
    }

    /// Coefficients per point.
    pub(crate) fn stride(&self) -> usize {
        self.stride
    }

    /// Code (or f32 or f16 bits) of coefficient `j` of point `p`.
    pub(crate) fn code(&self, p: usize, j: usize) -> u32 {
        let (b, lane) = (p / LANES, p % LANES);
        let st = self.stride;
        match &self.lanes {
            Lanes::F32(v) => v[b * st + j].as_array()[lane].to_bits(),
            Lanes::F16(v) => u32::from(v[b * st + j][lane]),
            Lanes::Q { dc, ac } => {
                let c = channel_of(self.counts, j);
                if self.bands[j] == 0 {
                    u32::from(dc[b * 3 + c][lane])
                } else {
                    let at = b * (st - 3) + j - c - 1;
                    match ac {
                        Ac::Bytes(a) => (self.form.zero(1) as i32 - i32::from(a[at][lane])) as u32,
                        Ac::Nibbles {
                            pairs,
                            from,
                            per_block,
                        } => {
                            let first: usize = self.counts[..c].iter().sum();
                            let i = j - first - 1;
                            let e = i32::from(pairs[b * per_block + from[c] + i / 2][lane]);
                            // 16 h + l with h and l in -7..=7.
                            let r = if i.is_multiple_of(2) {
                                ((e + 8) & 15) - 8
                            } else {
                                (e + 8) >> 4
                            };
                            (self.form.zero(1) as i32 - r) as u32
                        }
                        Ac::Pairs { pairs, per_channel } => {
                            // (Paired channels all hold counts[0] coefficients.)
                            let i = j - c * self.counts[0] - 1;
                            let e = pairs[(b * 3 + c) * per_channel + i / 2][2 * lane + i % 2];
                            (self.form.zero(1) as i32 - i32::from(e)) as u32
                        }
                    }
                }
            }
            Lanes::Codebook { dc, index } => {
                if self.bands[j] == 0 {
                    u32::from(dc[b * 3 + channel_of(self.counts, j)][lane])
                } else {
                    u32::from(index[b][lane])
                }
            }
        }
    }

    /// Coefficient `j` of point `p` as the kernel reads it.
    pub(crate) fn value(&self, p: usize, j: usize) -> f32 {
        let q = self.code(p, j);
        if let Some(cb) = &self.codebook {
            return if self.bands[j] == 0 {
                (q as f32 - 32767.0) * self.steps[self.slots[j]]
            } else {
                cb.entries[q as usize * cb.dim + j - channel_of(self.counts, j) - 1]
            };
        }
        match self.form {
            ShQuantize::F32 => f32::from_bits(q),
            ShQuantize::F16 => f16_scalar(q as u16),
            form => (q as f32 - form.zero(self.bands[j]) as f32) * self.steps[self.slots[j]],
        }
    }

    /// The codes of every point, point after point.
    fn codes(&self, points: usize) -> Vec<u32> {
        (0..points * self.stride)
            .map(|i| self.code(i / self.stride, i % self.stride))
            .collect()
    }

    /// The coefficients read back as f32, point after point.
    pub(crate) fn values(&self, points: usize) -> Vec<f32> {
        (0..points * self.stride)
            .map(|i| self.value(i / self.stride, i % self.stride))
            .collect()
    }

    /// The same codes for `n` points: point i is point i mod `points` of this store.
    /// The store whose point i is this store's (of `points` points) point `order[i]`.
    pub(crate) fn gathered(&self, points: usize, order: &[usize]) -> Self {
        let codes = self.codes(points);
        let st = self.stride;
        let tiled: Vec<u32> = order
            .iter()
            .flat_map(|&p| codes[p * st..(p + 1) * st].iter().copied())
            .collect();
        let counts = self.counts;
        if let Some(cb) = &self.codebook {
            return Self::from_codebook_codes(counts, self.steps.clone(), &tiled, cb.clone());
        }
        match self.form {
            ShQuantize::F32 => {
                let values: Vec<f32> = tiled.into_iter().map(f32::from_bits).collect();
                Self::from_f32(counts, &values)
            }
            form => Self::from_codes(form, counts, self.steps.clone(), &tiled),
        }
    }

    /// Bytes the kernel reads per point.
    pub(crate) fn bytes_per_point(&self) -> f64 {
        let st = self.stride as f64;
        if self.codebook.is_some() {
            // Band 0 and the index; the entries are shared (and cached).
            return 8.0;
        }
        match (self.form, self.nibble_layout()) {
            (ShQuantize::F32, _) => 4.0 * st,
            (ShQuantize::F16, _) => 2.0 * st,
            (_, Some((_, per_block))) => 6.0 + per_block as f64,
            _ => match self.pair_layout() {
                Some(per_channel) => 6.0 + (6 * per_channel) as f64,
                None => 6.0 + (st - 3.0),
            },
        }
    }

    /// The entries per block and channel of codes held in pairs ([`Ac::Pairs`]), when they
    /// are held so.
    pub(crate) fn pair_layout(&self) -> Option<usize> {
        match &self.lanes {
            Lanes::Q {
                ac: Ac::Pairs { per_channel, .. },
                ..
            } => Some(*per_channel),
            _ => None,
        }
    }

    /// Where each channel's pairs of 4-bit codes start within a block's entries, and a block's
    /// entries ([`nibble_pairs`]), when the codes are held so ([`Ac::Nibbles`]).
    pub(crate) fn nibble_layout(&self) -> Option<([usize; 3], usize)> {
        match &self.lanes {
            Lanes::Q {
                ac: Ac::Nibbles {
                    from, per_block, ..
                },
                ..
            } => Some((*from, *per_block)),
            _ => None,
        }
    }

    /// The stored form: of each point only the bands up to its order (`orders[p]`; every band
    /// when `orders` is empty).
    pub(crate) fn stored(&self, points: usize, orders: &[u8]) -> StoredCoeffs {
        if let Some(cb) = &self.codebook {
            let codes = self.codes(points);
            let mut dc = Vec::with_capacity(points * 6);
            let mut index = BitWriter::default();
            for point in codes.chunks_exact(self.stride) {
                for (j, &q) in point.iter().enumerate() {
                    if self.bands[j] == 0 {
                        dc.extend_from_slice(&(q as u16).to_le_bytes());
                    }
                }
                if let Some(j) = self.bands.iter().position(|&l| l > 0) {
                    index.push(point[j], u32::from(cb.bits));
                }
            }
            return StoredCoeffs::Codebook {
                bits: cb.bits,
                steps: (0..3).map(|c| self.steps[self.dc_slot(c)]).collect(),
                entries: cb.entries.clone(),
                dc,
                index: index.finish(),
            };
        }
        let kept: Vec<(usize, u32)> = self
            .codes(points)
            .into_iter()
            .enumerate()
            .filter(|&(i, _)| keeps(orders, &self.bands, self.stride, i))
            .map(|(i, q)| (i % self.stride, q))
            .collect();
        match self.form {
            ShQuantize::F32 => {
                StoredCoeffs::F32(kept.iter().map(|&(_, q)| f32::from_bits(q)).collect())
            }
            ShQuantize::F16 => StoredCoeffs::F16(
                kept.iter()
                    .flat_map(|&(_, q)| (q as u16).to_le_bytes())
                    .collect(),
            ),
            form => {
                let mut dc = Vec::with_capacity(points * 6);
                let mut ac = BitWriter::default();
                for &(j, q) in &kept {
                    if self.bands[j] == 0 {
                        dc.extend_from_slice(&(q as u16).to_le_bytes());
                    } else {
                        ac.push(q, form.bits());
                    }
                }
                StoredCoeffs::Q {
                    bits: form.bits() as u8,
                    steps: self.steps.clone(),
                    dc,
                    ac: ac.finish(),
                }
            }
        }
    }

    /// Validate a stored form for channels of `counts` coefficients, each point holding the
    /// bands up to its order (`orders[p]`, or every band when `orders` is empty); returns the
    /// store (the bands a point does not hold read as 0) and the point count.
    ///
    /// # Errors
    /// [`Error::Layout`] naming what is wrong: a length that is not a whole number of points or
    /// disagrees with the others or with the orders, a value that is not finite (or an f16
    /// that is subnormal, infinite or NaN), a step that is not finite and >= 0, a code above
    /// its band's largest, an unknown code width, or padding bits that are not 0.
    pub(crate) fn from_stored(
        counts: [usize; 3],
        stored: StoredCoeffs,
        orders: &[u8],
    ) -> Result<(Self, usize)> {
        let stride: usize = counts.iter().sum();
        let bands = bands_of(counts);
        let layout = |m: String| Error::Layout(format!("sh: {m}"));
        // Coefficients a point of order o holds.
        let held = |o: usize| -> usize { bands.iter().filter(|&&l| l <= o).count() };
        let held_ac = |o: usize| held(o) - 3;
        // The point count of `len` stored coefficients: the orders' when given (and then the
        // coefficients they hold), else whole points of `stride`.
        let points_of = |len: usize, what: &str| -> Result<usize> {
            if !orders.is_empty() {
                let want: usize = orders.iter().map(|&o| held(o.into())).sum();
                if len != want {
                    return Err(layout(format!(
                        "{len} {what} for {} points of the stored orders ({want})",
                        orders.len()
                    )));
                }
                Ok(orders.len())
            } else if len.is_multiple_of(stride) {
                Ok(len / stride)
            } else {
                Err(layout(format!(
                    "{len} {what} is not a whole number of points of {stride}"
                )))
            }
        };
        // The point and coefficient of the i-th held value (for messages).
        let whose = |i: usize| -> (usize, usize) {
            let mut left = i;
            for p in 0.. {
                let n = if orders.is_empty() {
                    stride
                } else {
                    orders.get(p).map_or(stride, |&o| held(o.into()))
                };
                if left < n {
                    return (p, left);
                }
                left -= n;
            }
            (0, 0)
        };
        // The codes of every point in full (padding what a point does not hold), from the
        // held ones in order.
        let expand = |points: usize, held: &[u32], pad: &dyn Fn(usize) -> u32| -> Vec<u32> {
            let mut it = held.iter();
            (0..points * stride)
                .map(|i| {
                    if keeps(orders, &bands, stride, i) {
                        it.next().copied().unwrap_or(0)
                    } else {
                        pad(i % stride)
                    }
                })
                .collect()
        };
        match stored {
            StoredCoeffs::F32(coeffs) => {
                let points = points_of(coeffs.len(), "coefficients")?;
                if let Some(i) = coeffs.iter().position(|c| !c.is_finite()) {
                    let (p, k) = whose(i);
                    return Err(layout(format!("coefficient {k} (point {p}) is not finite")));
                }
                let bits: Vec<u32> = coeffs.iter().map(|c| c.to_bits()).collect();
                let values: Vec<f32> = expand(points, &bits, &|_| 0)
                    .into_iter()
                    .map(f32::from_bits)
                    .collect();
                Ok((Self::from_f32(counts, &values), points))
            }
            StoredCoeffs::F16(bytes) => {
                if !bytes.len().is_multiple_of(2) {
                    return Err(layout(format!(
                        "{} f16 coefficient bytes is not a whole number of coefficients",
                        bytes.len()
                    )));
                }
                let points = points_of(bytes.len() / 2, "f16 coefficients")?;
                let codes: Vec<u32> = bytes
                    .chunks_exact(2)
                    .map(|b| u32::from(u16::from_le_bytes([b[0], b[1]])))
                    .collect();
                if let Some(i) = codes.iter().position(|&h| {
                    let e = (h >> 10) & 31;
                    e == 31 || (e == 0 && h & 0x3ff != 0)
                }) {
                    let (p, k) = whose(i);
                    return Err(layout(format!(
                        "f16 coefficient {k} (point {p}) is 0x{:04x}: infinite, NaN or \
                         subnormal, which a field never stores",
                        codes[i]
                    )));
                }
                let codes = expand(points, &codes, &|_| 0);
                Ok((
                    Self::from_codes(ShQuantize::F16, counts, Vec::new(), &codes),
                    points,
                ))
            }
            StoredCoeffs::Codebook {
                bits,
                steps,
                entries,
                dc,
                index,
            } => {
                if !orders.is_empty() {
                    return Err(layout(
                        "a codebook field stores no per-point orders".to_owned(),
                    ));
                }
                let dim = stride - 3;
                if !(1..=16).contains(&bits) || dim == 0 {
                    return Err(layout(format!(
                        "a codebook of {bits}-bit indices for {dim} coefficients above band 0 \
                         (1 to 16 bits, and a plan of order 1 or more)"
                    )));
                }
                if steps.len() != 3 {
                    return Err(layout(format!("{} band-0 steps, not 3", steps.len())));
                }
                if let Some((c, st)) = steps
                    .iter()
                    .enumerate()
                    .find(|(_, s)| !(s.is_finite() && **s >= 0.0))
                {
                    return Err(layout(format!(
                        "band-0 step of channel {c} is {st}, not a finite value >= 0"
                    )));
                }
                // A field of no points has an empty codebook (k-means of nothing); a point of a
                // field with none is refused below, by its index past the entries.
                if !entries.len().is_multiple_of(dim) {
                    return Err(layout(format!(
                        "{} codebook values is not a whole number of entries of {dim}",
                        entries.len()
                    )));
                }
                let count = entries.len() / dim;
                if count > 1 << bits {
                    return Err(layout(format!(
                        "{count} codebook entries do not fit {bits}-bit indices"
                    )));
                }
                if let Some(i) = entries.iter().position(|v| !v.is_finite()) {
                    return Err(layout(format!(
                        "codebook entry {} value {} is not finite",
                        i / dim,
                        i % dim
                    )));
                }
                if !dc.len().is_multiple_of(6) {
                    return Err(layout(format!(
                        "{} band-0 code bytes is not a whole number of points of 6",
                        dc.len()
                    )));
                }
                let points = dc.len() / 6;
                if index.len() != (points * bits as usize).div_ceil(8) {
                    return Err(layout(format!(
                        "{} index bytes for {points} points of {bits} bits",
                        index.len()
                    )));
                }
                let mut reader = BitReader::new(&index);
                let mut codes = Vec::with_capacity(points * stride);
                for (p, d) in dc.chunks_exact(6).enumerate() {
                    let k = reader.take(u32::from(bits));
                    if k as usize >= count {
                        return Err(layout(format!(
                            "point {p}'s codebook index {k} is past the {count} entries"
                        )));
                    }
                    for (j, &l) in bands.iter().enumerate() {
                        if l == 0 {
                            let c = channel_of(counts, j);
                            let q = u32::from(u16::from_le_bytes([d[2 * c], d[2 * c + 1]]));
                            if q > 65534 {
                                return Err(layout(format!(
                                    "band-0 code {q} of point {p} is above the largest, 65534"
                                )));
                            }
                            codes.push(q);
                        } else {
                            codes.push(k);
                        }
                    }
                }
                if reader.rest() != 0 {
                    return Err(layout("the index bytes' padding bits are not 0".to_owned()));
                }
                let slots = band_slots(counts);
                let mut full = vec![0.0f32; slots.last().map_or(0, |s| s + 1)];
                let mut first = 0;
                for (c, &n) in counts.iter().enumerate() {
                    full[slots[first]] = steps[c];
                    first += n;
                }
                let codebook = Codebook { entries, dim, bits };
                Ok((
                    Self::from_codebook_codes(counts, full, &codes, codebook),
                    points,
                ))
            }
            StoredCoeffs::Q {
                bits,
                steps,
                dc,
                ac,
            } => {
                let form = ShQuantize::of_bits(bits)
                    .ok_or_else(|| layout(format!("code width {bits} is not 8, 6, 5 or 4")))?;
                let slots = band_slots(counts);
                let want = slots.last().map_or(0, |s| s + 1);
                if steps.len() != want {
                    return Err(layout(format!(
                        "{} steps for {want} bands of the plan",
                        steps.len()
                    )));
                }
                if let Some((i, s)) = steps
                    .iter()
                    .enumerate()
                    .find(|(_, s)| !(s.is_finite() && **s >= 0.0))
                {
                    return Err(layout(format!("step {i} is {s}, not a finite value >= 0")));
                }
                if !dc.len().is_multiple_of(6) {
                    return Err(layout(format!(
                        "{} band-0 code bytes is not a whole number of points of 6",
                        dc.len()
                    )));
                }
                let points = dc.len() / 6;
                if !orders.is_empty() && orders.len() != points {
                    return Err(layout(format!(
                        "{points} points of band-0 codes, {} stored orders",
                        orders.len()
                    )));
                }
                let ac_count: usize = if orders.is_empty() {
                    points * (stride - 3)
                } else {
                    orders.iter().map(|&o| held_ac(o.into())).sum()
                };
                let ac_bytes = (ac_count * bits as usize).div_ceil(8);
                if ac.len() != ac_bytes {
                    return Err(layout(format!(
                        "{} code bytes for {points} points holding {ac_count} codes of {bits} \
                         bits ({ac_bytes} bytes)",
                        ac.len()
                    )));
                }
                let mut reader = BitReader::new(&ac);
                let mut held_codes = Vec::with_capacity(points * stride);
                let mut dcs = dc.chunks_exact(2);
                for i in (0..points * stride).filter(|&i| keeps(orders, &bands, stride, i)) {
                    let j = i % stride;
                    let q = if bands[j] == 0 {
                        let b = dcs.next().unwrap_or(&[0, 0]);
                        u32::from(u16::from_le_bytes([b[0], b[1]]))
                    } else {
                        reader.take(u32::from(bits))
                    };
                    let top = 2 * form.zero(bands[j]);
                    if q > top {
                        return Err(layout(format!(
                            "code {q} of coefficient {j} of point {} is above its band's \
                             largest, {top}",
                            i / stride
                        )));
                    }
                    held_codes.push(q);
                }
                if reader.rest() != 0 {
                    return Err(layout("the code bytes' padding bits are not 0".to_owned()));
                }
                let codes = expand(points, &held_codes, &|j| form.zero(bands[j]));
                Ok((Self::from_codes(form, counts, steps, &codes), points))
            }
        }
    }
}

/// Whether flat coefficient index `i` (point i / stride, coefficient i % stride) is one its
/// point holds: every one when `orders` is empty, else those of bands up to the point's order.
fn keeps(orders: &[u8], bands: &[usize], stride: usize, i: usize) -> bool {
    orders.is_empty() || bands[i % stride] <= usize::from(orders[i / stride])
}

/// The channel of coefficient index `j`.
fn channel_of(counts: [usize; 3], j: usize) -> usize {
    if j < counts[0] {
        0
    } else if j < counts[0] + counts[1] {
        1
    } else {
        2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Coefficients of `points` points with channels of `counts`.
    fn coeffs(counts: [usize; 3], points: usize, seed: u32) -> Vec<f32> {
        let stride: usize = counts.iter().sum();
        (0..points * stride)
            .map(|i| {
                let h = (i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed);
                (h % 20_001) as f32 / 10_000.0 - 1.0
            })
            .collect()
    }

    /// An edit of the code form's bits, steps, band-0 codes and codes above band 0.
    type Edit<'a> = &'a dyn Fn(&mut u8, &mut Vec<f32>, &mut Vec<u8>, &mut Vec<u8>);

    fn refused(stored: StoredCoeffs, needle: &str) {
        let e = Store::from_stored([4, 4, 1], stored, &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{e} does not say {needle:?}");
    }

    #[test]
    fn an_empty_codebook_reads_for_no_points_and_is_refused_for_one() {
        let stored = |dc: Vec<u8>, index: Vec<u8>| StoredCoeffs::Codebook {
            bits: 1,
            steps: vec![0.0; 3],
            entries: Vec::new(),
            dc,
            index,
        };
        let (_, points) =
            Store::from_stored([4, 4, 1], stored(Vec::new(), Vec::new()), &[]).unwrap();
        assert_eq!(points, 0);
        refused(
            stored(vec![0; 6], vec![0]),
            "point 0's codebook index 0 is past the 0 entries",
        );
    }

    #[test]
    fn damaged_stored_codes_are_refused_by_name() {
        let counts = [4, 4, 1];
        // 3 points of 6 codes above band 0, 5 bits: 90 bits, so the last byte has padding.
        let q = Store::quantize(ShQuantize::Q5, counts, &coeffs(counts, 3, 1)).unwrap();
        let StoredCoeffs::Q {
            bits,
            steps,
            dc,
            ac,
        } = q.stored(3, &[])
        else {
            panic!("a code form")
        };
        let with = |edit: Edit<'_>| {
            let (mut b, mut s, mut d, mut a) = (bits, steps.clone(), dc.clone(), ac.clone());
            edit(&mut b, &mut s, &mut d, &mut a);
            StoredCoeffs::Q {
                bits: b,
                steps: s,
                dc: d,
                ac: a,
            }
        };
        assert!(Store::from_stored(counts, with(&|_, _, _, _| {}), &[]).is_ok());
        refused(with(&|b, _, _, _| *b = 7), "code width 7");
        refused(with(&|_, s, _, _| s[1] = f32::NAN), "step 1 is NaN");
        refused(with(&|_, s, _, _| s[0] = -1.0), "step 0 is -1");
        refused(with(&|_, s, _, _| s.pop().map_or((), drop)), "steps for");
        refused(with(&|_, _, d, _| d.push(0)), "band-0 code bytes");
        refused(with(&|_, _, _, a| a.push(0)), "code bytes for 3 points");
        refused(
            with(&|_, _, _, a| *a.last_mut().unwrap() |= 0x80),
            "padding bits",
        );
        // 31 is above q5's largest code, 30.
        refused(with(&|_, _, _, a| a[0] |= 0x1f), "above its band's largest");
        refused(
            with(&|_, _, d, _| d[..2].copy_from_slice(&u16::MAX.to_le_bytes())),
            "above its band's largest",
        );
        // Half floats that are infinite, NaN or subnormal.
        for bad in [0x7c00u16, 0x7e00, 0x0001] {
            let mut b = vec![0u8; 2 * 9];
            b[..2].copy_from_slice(&bad.to_le_bytes());
            refused(StoredCoeffs::F16(b), "f16 coefficient 0 (point 0)");
        }
        refused(StoredCoeffs::F16(vec![0; 3]), "not a whole number");
        refused(StoredCoeffs::F32(vec![f32::INFINITY; 9]), "not finite");
    }

    #[test]
    fn f16_refuses_what_it_cannot_hold_and_flushes_what_it_need_not() {
        let e = Store::quantize(ShQuantize::F16, [1, 1, 1], &[0.5, 1e6, 0.0]).unwrap_err();
        assert!(e.to_string().contains("point 0"), "{e}");
        let s = Store::quantize(ShQuantize::F16, [1, 1, 1], &[1e-6, -1e-6, 1.0]).unwrap();
        assert_eq!(s.values(1), vec![0.0, 0.0, 1.0]);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Every code form reads back within half a step of each coefficient (plus rounding),
        /// round trips through its stored form to the same codes, and tiles to the same codes.
        #[test]
        fn codes_read_within_half_a_step_and_round_trip(
            orders in proptest::array::uniform3(0usize..5),
            points in 1usize..20,
            seed in any::<u32>(),
            form in 1usize..6,
        ) {
            let form = ShQuantize::ALL[form];
            let counts = orders.map(|o| (o + 1) * (o + 1));
            let c = coeffs(counts, points, seed);
            let q = Store::quantize(form, counts, &c).unwrap();
            let back = q.values(points);
            let stride: usize = counts.iter().sum();
            for (i, (&v, &b)) in c.iter().zip(&back).enumerate() {
                let j = i % stride;
                let half_step = match form {
                    // Half an f16 unit in the last place, or the flush below 2^-14.
                    ShQuantize::F16 => (v.abs() * 2f32.powi(-11)).max(2f32.powi(-14)),
                    _ => q.steps[q.slots[j]] / 2.0,
                };
                prop_assert!(
                    (v - b).abs() <= half_step * (1.0 + 1e-5) + 4.0 * f32::EPSILON * v.abs(),
                    "{form:?} coefficient {j} of point {}: {v} read as {b}",
                    i / stride
                );
            }
            let (again, n) = Store::from_stored(counts, q.stored(points, &[]), &[]).unwrap();
            prop_assert_eq!(n, points);
            prop_assert_eq!(again.codes(points), q.codes(points));
            // With per-point orders: the held bands round trip, the others read as 0.
            let top = orders.iter().copied().max().unwrap_or(0);
            let per_point: Vec<u8> = (0..points).map(|p| ((p * 7 + seed as usize) % (top + 1)) as u8).collect();
            let (cut, n) = Store::from_stored(counts, q.stored(points, &per_point), &per_point).unwrap();
            prop_assert_eq!(n, points);
            let bands = bands_of(counts);
            for i in 0..points * stride {
                let (p, j) = (i / stride, i % stride);
                let want = if bands[j] <= usize::from(per_point[p]) { q.value(p, j) } else { 0.0 };
                prop_assert_eq!(cut.value(p, j).to_bits(), want.to_bits(), "{:?} point {} coefficient {}", form, p, j);
            }
            let order: Vec<usize> = (0..2 * points + 3).map(|i| (i * 5 + 1) % points).collect();
            let moved = q.gathered(points, &order);
            let codes = moved.codes(order.len());
            let before = q.codes(points);
            for (i, &p) in order.iter().enumerate() {
                prop_assert_eq!(&codes[i * stride..(i + 1) * stride], &before[p * stride..(p + 1) * stride]);
            }
        }
    }

    #[test]
    fn the_lane_f16_decoding_is_exact_for_every_value_a_field_stores() {
        // Every finite f16, subnormals too (a field stores none, but a file may hold them).
        for h in 0..=u16::MAX {
            if (h >> 10) & 31 == 31 {
                continue;
            }
            let want = half::f16::from_bits(h).to_f32();
            let lanes = <f32x8 as Lane>::from_f16s((), [h; LANES]);
            assert_eq!(lanes.as_array()[3].to_bits(), want.to_bits(), "0x{h:04x}");
            assert_eq!(f16_scalar(h).to_bits(), want.to_bits(), "0x{h:04x}");
        }
    }

    #[test]
    fn bands_and_counts_agree() {
        let counts = [9, 4, 1];
        assert_eq!(
            bands_of(counts),
            vec![0, 1, 1, 1, 2, 2, 2, 2, 2, 0, 1, 1, 1, 0]
        );
        let channels: Vec<usize> = (0..14).map(|j| channel_of(counts, j)).collect();
        assert_eq!(channels, [vec![0; 9], vec![1; 4], vec![2]].concat());
        assert_eq!(
            band_slots(counts),
            vec![0, 1, 1, 1, 2, 2, 2, 2, 2, 3, 4, 4, 4, 5]
        );
    }
}
