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

use plf_core::octahedral::{decode as decode_axis, encode as encode_axis};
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

/// The 8-bit codes of a quantised field as the batch kernel reads them: per block its points'
/// mean codes and, per lobe slot, the amplitude codes side by side (the axes and
/// sharpness stay f32 lanes beside them: decoding them per view would cost more than they
/// weigh).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CodeLanes {
    /// Per block, three: the mean codes per channel.
    pub(crate) means: Vec<[u8; 8]>,
    /// Per lobe slot of each block (the blocks' slots in order), three: the amplitude codes per
    /// channel (0 where the plan gives the channel no amplitude or the point no lobe there).
    pub(crate) amps: Vec<[u8; 8]>,
    /// Per channel, lo and step of the means, as lanes: a code q reads lo + q step.
    pub(crate) mean_decode: [[plf_core::wide::f32x8; 2]; 3],
    /// Per channel, lo and step of the amplitudes, as lanes.
    pub(crate) amp_decode: [[plf_core::wide::f32x8; 2]; 3],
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
        let base = counts.len();
        // Where each point's lobes and amplitudes start.
        let (mut lobe_at, mut amp_at) =
            (Vec::with_capacity(base + 1), Vec::with_capacity(base + 1));
        let (mut l, mut a) = (0usize, 0usize);
        for &c in counts {
            lobe_at.push(l);
            amp_at.push(a);
            l += usize::from(c);
            a += (0..usize::from(c))
                .map(|j| crate::field::active(budgets, j).count())
                .sum::<usize>();
        }
        lobe_at.push(l);
        amp_at.push(a);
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
    pub(crate) fn lanes(&self, counts: &[u8], budgets: [usize; 3], slots: &[usize]) -> CodeLanes {
        use plf_core::lanes::LANES;
        use plf_core::wide::f32x8;
        let nb = slots.len();
        let mut out = CodeLanes {
            means: vec![[0; LANES]; 3 * nb],
            amps: vec![[0; LANES]; 3 * slots.iter().sum::<usize>()],
            mean_decode: self
                .mean_range
                .map(|r| [f32x8::splat(r[0]), f32x8::splat(step(r, 8))]),
            amp_decode: self
                .amp_range
                .map(|r| [f32x8::splat(r[0]), f32x8::splat(step(r, self.amp_bits))]),
        };
        let (mut at_amp, mut slot_base) = (0usize, 0usize);
        for (b, &n) in slots.iter().enumerate() {
            for lane in 0..LANES {
                let p = b * LANES + lane;
                let Some(&count) = counts.get(p) else { break };
                for c in 0..3 {
                    out.means[3 * b + c][lane] = self.means[3 * p + c];
                }
                for j in 0..usize::from(count) {
                    for c in crate::field::active(budgets, j) {
                        out.amps[3 * (slot_base + j) + c][lane] = self.amps[at_amp];
                        at_amp += 1;
                    }
                }
            }
            slot_base += n;
        }
        out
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

fn encode_sharpness(s: f32, max: f32) -> u8 {
    let (lo, hi) = (MIN_SHARPNESS.ln(), f64::from(max).ln());
    if hi <= lo {
        return 0;
    }
    ((f64::from(s).ln() - lo) / (hi - lo) * 255.0)
        .round()
        .clamp(0.0, 255.0) as u8
}

fn decode_sharpness(q: u8, max: f32) -> f32 {
    let (lo, hi) = (MIN_SHARPNESS.ln(), f64::from(max).ln());
    let s = (lo + f64::from(q) / 255.0 * (hi - lo).max(0.0)).exp() as f32;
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
            q.sharpness.push(encode_sharpness(l.sharpness, max));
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
            let sharpness = decode_sharpness(q.sharpness[at_lobe], max);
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

#[cfg(test)]
mod tests {
    use super::*;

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
            let back = decode_sharpness(encode_sharpness(s, 256.0), 256.0);
            assert!(
                (back / s - 1.0).abs() < 0.018 && (0.25..=256.0).contains(&back),
                "{s}: {back}"
            );
        }
    }
}
