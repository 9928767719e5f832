//! Point orders: the points of a field sorted along a space-filling curve, so that neighbouring
//! points (whose colours are alike) lie side by side in a file and compress together.

use glam::Vec3;

use crate::points::PointCloud;

/// The order of a field's points in a file (`docs/FORMAT.md`, `--order`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum PointOrder {
    /// As the points came (the input point cloud's order): point i of the file is input point
    /// i.
    #[default]
    Input,
    /// Sorted along the Morton (Z-order) curve of the points' bounding box ([`morton_order`]).
    Morton,
}

impl PointOrder {
    /// Every order, in the order of [`PointOrder::NAMES`].
    pub const ALL: [PointOrder; 2] = [PointOrder::Input, PointOrder::Morton];
    /// The names files and command lines use.
    pub const NAMES: [&'static str; 2] = ["input", "morton"];

    /// The order's name (`input`, `morton`).
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// The permutation this order applies to `cloud`: point i of the ordered field is point
    /// `permutation[i]` of the cloud. `None` for [`PointOrder::Input`] (nothing moves).
    pub fn permutation(self, cloud: &PointCloud) -> Option<Vec<usize>> {
        match self {
            PointOrder::Input => None,
            PointOrder::Morton => Some(morton_order(cloud.positions())),
        }
    }
}

impl std::str::FromStr for PointOrder {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|o| o.name() == s)
            .ok_or_else(|| {
                format!(
                    "point order {s:?} is not one of: {}",
                    Self::NAMES.join(", ")
                )
            })
    }
}

impl std::fmt::Display for PointOrder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Bits per axis of the Morton key (3 x 21 = 63 bits).
const BITS: u32 = 21;

/// The indices of `positions` sorted by their Morton keys: each coordinate mapped to 21 bits
/// over the bounding box of the finite positions (`floor((p - lo) / (hi - lo) * (2^21 - 1))`, in
/// f64; 0 on an axis of zero extent or for a non-finite coordinate), the three interleaved (x in
/// the lowest bit). Ties keep their input order, so the result is deterministic and sorting
/// sorted points again moves nothing.
pub fn morton_order(positions: &[Vec3]) -> Vec<usize> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in positions {
        for (a, v) in p.to_array().into_iter().enumerate() {
            let v = f64::from(v);
            if v.is_finite() {
                lo[a] = lo[a].min(v);
                hi[a] = hi[a].max(v);
            }
        }
    }
    let top = f64::from((1u32 << BITS) - 1);
    let cell = |a: usize, v: f32| -> u64 {
        let extent = hi[a] - lo[a];
        let v = f64::from(v);
        if extent <= 0.0 || !v.is_finite() {
            return 0;
        }
        // In 0..=top for any v in the box (the cast saturates, and clamps rounding at the top).
        (((v - lo[a]) / extent) * top).floor().clamp(0.0, top) as u64
    };
    let mut keyed: Vec<(u64, usize)> = positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let key = spread(cell(0, p.x)) | spread(cell(1, p.y)) << 1 | spread(cell(2, p.z)) << 2;
            (key, i)
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// The low 21 bits of `v` moved to every third bit (bit k to bit 3k).
fn spread(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | x << 32) & 0x001f_0000_0000_ffff;
    x = (x | x << 16) & 0x001f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn spread_moves_bit_k_to_bit_3k() {
        for k in 0..BITS {
            assert_eq!(spread(1 << k), 1 << (3 * k), "bit {k}");
        }
        assert_eq!(spread(u64::MAX), 0x1249_2492_4924_9249);
    }

    #[test]
    fn the_corners_of_a_cube_follow_the_z_curve() {
        // Corner (x, y, z) has key x | y << 1 | z << 2 at the top bit of each axis.
        let corners: Vec<Vec3> = (0..8u32)
            .rev()
            .map(|k| Vec3::new((k & 1) as f32, (k >> 1 & 1) as f32, (k >> 2 & 1) as f32))
            .collect();
        let order = morton_order(&corners);
        assert_eq!(order, vec![7, 6, 5, 4, 3, 2, 1, 0]);
    }

    #[test]
    fn degenerate_clouds_keep_their_order() {
        // No points, one, all at one place, NaN coordinates (a cloud never holds them, the key
        // does not depend on it).
        assert!(morton_order(&[]).is_empty());
        assert_eq!(morton_order(&[Vec3::ONE]), vec![0]);
        assert_eq!(morton_order(&[Vec3::ONE; 5]), vec![0, 1, 2, 3, 4]);
        assert_eq!(morton_order(&[Vec3::NAN, Vec3::NAN]), vec![0, 1]);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn the_order_is_a_permutation_and_sorting_again_moves_nothing(
            p in proptest::collection::vec(proptest::array::uniform3(-1e3f32..1e3), 0..200),
        ) {
            let positions: Vec<Vec3> = p.into_iter().map(Vec3::from).collect();
            let order = morton_order(&positions);
            let mut seen = order.clone();
            seen.sort_unstable();
            prop_assert_eq!(seen, (0..positions.len()).collect::<Vec<_>>());
            let sorted: Vec<Vec3> = order.iter().map(|&i| positions[i]).collect();
            prop_assert_eq!(morton_order(&sorted), (0..positions.len()).collect::<Vec<_>>());
        }
    }
}
