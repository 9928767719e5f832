//! The 8-bit stored form of a field (`quantize=q8`): means and amplitudes as 8-bit steps of
//! their per-channel ranges over the field, axes in the octahedral encoding on two 16-bit
//! integers, sharpness as 8-bit steps of its logarithm. A lobe takes 3 + its amplitudes bytes
//! (8 in RGB) instead of 28, a mean 3 instead of 12. The in-memory field is the dequantised
//! one, the same after the fit and after reading the file.
//!
//! Rounding: a value v of range [lo, hi] is stored as q = round((v - lo) / step) clamped to
//! 0..=255 with step = (hi - lo) / 255 (q = 0 when hi = lo), and read as lo + q step (f32).
//! The error is at most step / 2: for display values in [0, 1], half an 8-bit step.

use plf_core::octahedral::{decode as decode_axis, encode as encode_axis};
use plf_core::{Error, Result};
use serde::{Deserialize, Serialize};

use crate::field::{Lobe, PointSg, active};
use crate::params::MIN_SHARPNESS;

/// The quantised payload.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Q8Data {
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

fn step(r: [f32; 2]) -> f32 {
    (r[1] - r[0]) / 255.0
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

impl Q8Data {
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
                .map(|r| [f32x8::splat(r[0]), f32x8::splat(step(r))]),
            amp_decode: self
                .amp_range
                .map(|r| [f32x8::splat(r[0]), f32x8::splat(step(r))]),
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

fn q8(v: f32, r: [f32; 2]) -> u8 {
    let s = step(r);
    if s > 0.0 {
        ((v - r[0]) / s).round().clamp(0.0, 255.0) as u8
    } else {
        0
    }
}

fn dq8(q: u8, r: [f32; 2]) -> f32 {
    r[0] + f32::from(q) * step(r)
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
) -> Result<(Q8Data, Vec<PointSg>)> {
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
    let mut q = Q8Data {
        mean_range,
        amp_range,
        means: Vec::with_capacity(3 * points.len()),
        axes: Vec::new(),
        sharpness: Vec::new(),
        amps: Vec::new(),
    };
    for p in points {
        q.means.extend((0..3).map(|c| q8(p.mean[c], mean_range[c])));
        for (j, l) in p.lobes.iter().enumerate() {
            q.axes
                .extend(encode_axis(l.axis).iter().flat_map(|v| v.to_le_bytes()));
            q.sharpness.push(encode_sharpness(l.sharpness, max));
            q.amps
                .extend(active(budgets, j).map(|c| q8(l.amplitude[c], amp_range[c])));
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
    q: &Q8Data,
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
    let amps: usize = counts
        .iter()
        .map(|&c| {
            (0..c as usize)
                .map(|j| active(budgets, j).count())
                .sum::<usize>()
        })
        .sum();
    let want = [
        ("means", q.means.len(), 3 * counts.len()),
        ("axis bytes", q.axes.len(), 4 * lobes),
        ("sharpness values", q.sharpness.len(), lobes),
        ("amplitudes", q.amps.len(), amps),
    ];
    if let Some((name, got, need)) = want.into_iter().find(|(_, got, need)| got != need) {
        return Err(bad(format!("{got} {name} for {need}")));
    }
    let (mut at_lobe, mut at_amp) = (0usize, 0usize);
    let mut points = Vec::with_capacity(counts.len());
    for (p, &count) in counts.iter().enumerate() {
        let mean = [0, 1, 2].map(|c| dq8(q.means[3 * p + c], q.mean_range[c]));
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
                amplitude[c] = dq8(q.amps[at_amp], q.amp_range[c]);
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
        let (q, _) = quantize(&[point.clone(), point], [1; 3], 256.0).unwrap();
        let ok = |q: &Q8Data| dequantize(q, &[1, 1], [1; 3], 256.0);
        assert!(ok(&q).is_ok());
        for edit in [
            (|q: &mut Q8Data| q.mean_range[1][0] = f32::NAN) as fn(&mut Q8Data),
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
    fn values_round_to_within_half_a_step_and_sharpness_stays_in_range() {
        let r = [-0.25f32, 1.5];
        for i in 0..=1000 {
            let v = r[0] + (r[1] - r[0]) * i as f32 / 1000.0;
            assert!((dq8(q8(v, r), r) - v).abs() <= 0.5 * step(r) * 1.0001);
        }
        assert_eq!(dq8(q8(0.3, [0.3, 0.3]), [0.3, 0.3]), 0.3);
        for s in [0.25f32, 1.0, 37.0, 256.0] {
            let back = decode_sharpness(encode_sharpness(s, 256.0), 256.0);
            assert!(
                (back / s - 1.0).abs() < 0.018 && (0.25..=256.0).contains(&back),
                "{s}: {back}"
            );
        }
    }
}
