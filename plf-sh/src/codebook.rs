//! A codebook of the bands above the mean (`codebook=N`): k-means over the points' coefficient
//! vectors above band 0, each point storing its entry's index.
//!
//! The basis is orthonormal, so the squared distance between two coefficient vectors is the
//! squared difference of their functions integrated over the sphere: k-means in coefficient
//! space minimises the field's error, not a proxy of it. Lloyd's iterations from a k-means++
//! start (a fixed-seed generator: the same field gives the same codebook on every machine),
//! trained on at most [`TRAINING_POINTS`] evenly spaced points, then every point assigned to
//! its nearest entry.

/// Points the codebook is trained on at most (evenly spaced over the field); every point is
/// then assigned to its nearest entry.
pub const TRAINING_POINTS: usize = 16_384;

/// Lloyd iterations after the k-means++ start.
pub const ITERATIONS: usize = 12;

/// Entries a codebook may have (indices are 16 bits at most).
pub const MAX_ENTRIES: usize = 1 << 16;

/// A splitmix64 step: the start's random choices, the same everywhere.
fn next(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

fn distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum()
}

/// The nearest entry of `centres` (`dim` each) to `v`, and its squared distance.
fn nearest(centres: &[f32], dim: usize, v: &[f32]) -> (usize, f64) {
    centres
        .chunks_exact(dim)
        .enumerate()
        .map(|(k, c)| (k, distance(c, v)))
        .fold(
            (0, f64::INFINITY),
            |best, x| if x.1 < best.1 { x } else { best },
        )
}

/// At most `k` entries for the vectors `data` (`dim` each) and each vector's entry. Fewer
/// entries when there are fewer distinct vectors; `dim` must be > 0.
pub fn kmeans(data: &[f32], dim: usize, k: usize) -> (Vec<f32>, Vec<u32>) {
    let n = data.len() / dim;
    if n == 0 {
        return (Vec::new(), Vec::new());
    }
    let step = n.div_ceil(TRAINING_POINTS).max(1);
    let train: Vec<&[f32]> = data.chunks_exact(dim).step_by(step).collect();
    // k-means++: the first centre at random, each next with probability by squared distance.
    let mut state = 0x5eed_u64;
    let first = (next(&mut state) * train.len() as f64) as usize % train.len();
    let mut centres: Vec<f32> = train[first].to_vec();
    let mut d2: Vec<f64> = train.iter().map(|v| distance(v, train[first])).collect();
    while centres.len() / dim < k {
        let total: f64 = d2.iter().sum();
        if total <= 0.0 {
            break; // every training vector is a centre already
        }
        let mut target = next(&mut state) * total;
        let pick = d2
            .iter()
            .position(|&d| {
                target -= d;
                target < 0.0
            })
            .unwrap_or(train.len() - 1);
        centres.extend_from_slice(train[pick]);
        let c = &centres[centres.len() - dim..];
        for (d, v) in d2.iter_mut().zip(&train) {
            *d = d.min(distance(v, c));
        }
    }
    let kk = centres.len() / dim;
    for _ in 0..ITERATIONS {
        let mut sums = vec![0.0f64; kk * dim];
        let mut counts = vec![0usize; kk];
        for v in &train {
            let (c, _) = nearest(&centres, dim, v);
            counts[c] += 1;
            for (s, &x) in sums[c * dim..(c + 1) * dim].iter_mut().zip(*v) {
                *s += f64::from(x);
            }
        }
        for c in 0..kk {
            // An entry that lost every vector keeps its place.
            if counts[c] > 0 {
                for (e, s) in centres[c * dim..(c + 1) * dim]
                    .iter_mut()
                    .zip(&sums[c * dim..(c + 1) * dim])
                {
                    *e = (s / counts[c] as f64) as f32;
                }
            }
        }
    }
    let index = data
        .chunks_exact(dim)
        .map(|v| nearest(&centres, dim, v).0 as u32)
        .collect();
    (centres, index)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kmeans_finds_well_separated_clusters_and_is_deterministic() {
        // Three clusters of 2-vectors.
        let centre = [[0.0f32, 0.0], [5.0, 5.0], [-5.0, 4.0]];
        let data: Vec<f32> = (0..300)
            .flat_map(|i| {
                let c = centre[i % 3];
                let e = ((i * 37) % 11) as f32 / 11.0 - 0.5;
                [c[0] + 0.1 * e, c[1] - 0.1 * e]
            })
            .collect();
        let (entries, index) = kmeans(&data, 2, 3);
        assert_eq!(entries.len(), 6);
        for (i, &k) in index.iter().enumerate() {
            let e = &entries[k as usize * 2..k as usize * 2 + 2];
            let c = centre[i % 3];
            assert!(
                (e[0] - c[0]).abs() < 0.1 && (e[1] - c[1]).abs() < 0.1,
                "{e:?} {c:?}"
            );
        }
        assert_eq!(kmeans(&data, 2, 3), (entries, index));
        // More entries than distinct vectors: as many as there are.
        let (few, _) = kmeans(&[1.0, 1.0, 1.0, 1.0], 2, 8);
        assert_eq!(few, vec![1.0, 1.0]);
    }
}
