//! Unit vectors on two 16-bit integers: the octahedral encoding (Meyer et al., "On
//! floating-point normal vectors", 2010), used for compact normals and lobe axes.
//!
//! A unit vector is divided by its L1 norm (a point of the octahedron |x| + |y| + |z| = 1); the
//! upper half is kept as (x, y), the lower half folded over the diagonals; u and v in [-1, 1]
//! are stored as round((t / 2 + 1 / 2) 65535). Decoding unfolds and normalises in `f64`. The
//! angular error is below 1e-4 rad everywhere (tested over 20,000 directions).

fn sign(x: f64) -> f64 {
    if x < 0.0 { -1.0 } else { 1.0 }
}

/// Encode a unit vector (any non-zero vector: it is its direction that is stored).
pub fn encode(a: [f32; 3]) -> [u16; 2] {
    let [x, y, z] = a.map(f64::from);
    let l1 = (x.abs() + y.abs() + z.abs()).max(f64::MIN_POSITIVE);
    let (mut u, mut v) = (x / l1, y / l1);
    if z < 0.0 {
        (u, v) = ((1.0 - v.abs()) * sign(u), (1.0 - u.abs()) * sign(v));
    }
    [u, v].map(|t| ((t * 0.5 + 0.5) * 65535.0).round().clamp(0.0, 65535.0) as u16)
}

/// Decode to a unit vector (length 1 to `f32` rounding). Every pair of integers decodes to one.
pub fn decode(q: [u16; 2]) -> [f32; 3] {
    let [mut u, mut v] = q.map(|t| f64::from(t) / 65535.0 * 2.0 - 1.0);
    let z = 1.0 - u.abs() - v.abs();
    if z < 0.0 {
        (u, v) = ((1.0 - v.abs()) * sign(u), (1.0 - u.abs()) * sign(v));
    }
    let l = (u * u + v * v + z * z).sqrt();
    [u / l, v / l, z / l].map(|c| c as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_octahedral_encoding_is_unit_and_within_1e4_rad_everywhere() {
        let mut worst = 0.0f64;
        for i in 0..20_000 {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / 20_000.0;
            let a = i as f64 * 2.399_963;
            let r = (1.0 - z * z).sqrt();
            let d = [r * a.cos(), r * a.sin(), z].map(|c| c as f32);
            let back = decode(encode(d));
            let len = back
                .iter()
                .map(|c| f64::from(*c).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!((len - 1.0).abs() < 1e-6);
            // The angle as 2 asin(|a - b| / 2), accurate for small angles (acos of the dot
            // product is not).
            let chord: f64 = d
                .iter()
                .zip(back)
                .map(|(a, b)| (f64::from(*a) - f64::from(b)).powi(2))
                .sum::<f64>()
                .sqrt();
            worst = worst.max(2.0 * (chord / 2.0).asin());
        }
        assert!(worst < 1e-4, "worst angular error {worst:e} rad");
        // The poles and the equator's corners.
        for d in [
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0f32],
        ] {
            let back = decode(encode(d));
            assert!(
                d.iter().zip(back).all(|(a, b)| (a - b).abs() < 1e-4),
                "{d:?} {back:?}"
            );
        }
    }

    #[test]
    fn every_code_decodes_to_a_unit_vector() {
        for u in (0..=65535u16).step_by(257) {
            for v in (0..=65535u16).step_by(263) {
                let d = decode([u, v]);
                let len = d.iter().map(|c| c * c).sum::<f32>().sqrt();
                assert!((len - 1.0).abs() < 1e-6, "{u} {v}: {d:?}");
            }
        }
    }
}
