//! Eight points at a time: local view directions of a block of points as SIMD lanes, and the
//! batch driver the backends' fast paths are built on.
//!
//! Points are grouped in blocks of [`LANES`]: block `b` holds points `b * LANES ..
//! (b + 1) * LANES`. A backend stores its per-point data lane-interleaved within a block (value
//! `j` of the eight points of a block side by side), so that a batch reads each block as one
//! contiguous run and evaluates eight points with one vector instruction per step.
//!
//! The lane arithmetic is [`wide::f32x8`]: portable, compiled to AVX when the build enables it
//! (`-C target-cpu=native`) and to two SSE halves otherwise. The view directions it computes are
//! bit-identical to the scalar path ([`crate::frame`]): the same IEEE operations in the same order,
//! with the branches of the horizon rule turned into lane selects.

use glam::Vec3;
use wide::{f32x4, f32x8};

use crate::Result;
use crate::points::PointCloud;

/// Points per block (the width of [`f32x8`]).
pub const LANES: usize = 8;

/// Number of blocks that hold `n` points.
#[inline]
pub const fn block_count(n: usize) -> usize {
    n.div_ceil(LANES)
}

/// Local view directions (unit, z >= 0, as [`view_direction`] returns) of the points of one
/// block, one lane per point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewLanes {
    /// Tangent coordinate.
    pub x: f32x8,
    /// Bitangent coordinate.
    pub y: f32x8,
    /// Normal coordinate.
    pub z: f32x8,
}

impl ViewLanes {
    /// The local view directions of eight points (positions and unit normals, one per lane)
    /// toward `eye`: per lane exactly what the scalar path computes (direction to the eye, the
    /// point's frame, the horizon rule; the view along the normal when the eye is at the point).
    #[inline(always)]
    pub fn compute(positions: [Vec3; LANES], normals: [Vec3; LANES], eye: Vec3) -> Self {
        let [px, py, pz] = gather(&positions);
        let e = |v: f32| f32x8::splat(v);
        Self::from_parts(
            [e(eye.x) - px, e(eye.y) - py, e(eye.z) - pz],
            gather(&normals),
        )
    }

    /// As [`ViewLanes::compute`], from the unnormalised eye directions `eye - position` and the
    /// unit normals, as lanes.
    #[inline(always)]
    pub fn from_parts([dx, dy, dz]: [f32x8; 3], [nx, ny, nz]: [f32x8; 3]) -> Self {
        let one = f32x8::ONE;
        let zero = f32x8::ZERO;
        // glam's try_normalize: rcp = 1 / sqrt(d.d); valid when finite and positive.
        let rcp = one / (dx * dx + dy * dy + dz * dz).sqrt();
        let valid = rcp.is_finite() & rcp.simd_gt(zero);
        let (dx, dy, dz) = (dx * rcp, dy * rcp, dz * rcp);
        // LocalFrame::from_unit_normal (Duff et al.).
        let sign = one.copysign(nz);
        let a = -one / (sign + nz);
        let c = nx * ny * a;
        let (tx, ty, tz) = (one + sign * nx * nx * a, sign * c, -sign * nx);
        let (bx, by, bz) = (c, sign + ny * ny * a, -ny);
        let x = dx * tx + dy * ty + dz * tz;
        let y = dx * bx + dy * by + dz * bz;
        let z = dx * nx + dy * ny + dz * nz;
        // The horizon rule: above it as is; below, the horizon direction of the same azimuth;
        // straight down, +x; the view along the normal when the eye is at the point.
        let above = z.simd_gt(zero);
        // Most blocks face the eye whole: then the horizon rule selects nothing, and its
        // square root and divisions are skipped (the same lanes either way).
        let (x, y, z) = if above.all() {
            (x, y, z)
        } else {
            let r = (x * x + y * y).sqrt();
            let has_azimuth = r.simd_gt(zero);
            let down = z.simd_lt(zero);
            let hx = has_azimuth.select(x / r, down.select(one, zero));
            let hy = has_azimuth.select(y / r, zero);
            let hz = (has_azimuth | down).select(zero, one);
            (
                above.select(x, hx),
                above.select(y, hy),
                above.select(z, hz),
            )
        };
        if valid.all() {
            return Self { x, y, z };
        }
        Self {
            x: valid.select(x, zero),
            y: valid.select(y, zero),
            z: valid.select(z, one),
        }
    }

    /// Lane `k` as a vector.
    ///
    /// # Panics
    /// When `k >= LANES`.
    #[inline]
    pub fn lane(&self, k: usize) -> Vec3 {
        Vec3::new(
            self.x.as_array()[k],
            self.y.as_array()[k],
            self.z.as_array()[k],
        )
    }
}

/// The x, y and z coordinates of the eight vectors `v[base .. base + LANES]` as three lane
/// vectors, by whole-vector loads and two 4x4 transposes instead of 24 scalar inserts; `None`
/// when `v` holds no vector past them (a load reads one float past each vector).
#[inline(always)]
fn gather_block(v: &[Vec3], base: usize) -> Option<[f32x8; 3]> {
    let c = wide::bytemuck::cast_slice::<Vec3, f32>(v)
        .get(3 * base..)?
        .first_chunk::<{ 3 * LANES + 1 }>()?;
    let load = |o: usize| f32x4::new([c[o], c[o + 1], c[o + 2], c[o + 3]]);
    let [x0, y0, z0, _] = f32x4::transpose([load(0), load(3), load(6), load(9)]);
    let [x1, y1, z1, _] = f32x4::transpose([load(12), load(15), load(18), load(21)]);
    let join = |lo: f32x4, hi: f32x4| wide::bytemuck::cast::<[f32x4; 2], f32x8>([lo, hi]);
    Some([join(x0, x1), join(y0, y1), join(z0, z1)])
}

/// The x, y and z coordinates of eight vectors as three lane vectors.
#[inline(always)]
fn gather(v: &[Vec3; LANES]) -> [f32x8; 3] {
    [
        f32x8::new(std::array::from_fn(|k| v[k].x)),
        f32x8::new(std::array::from_fn(|k| v[k].y)),
        f32x8::new(std::array::from_fn(|k| v[k].z)),
    ]
}

/// Eight bytes as eight floats (0 to 255), zero-extended in the vector unit (two unpacks and
/// a conversion, not eight scalar ones): the decoding of 8-bit codes in a lane kernel.
#[inline(always)]
pub fn byte_lanes(q: [u8; LANES]) -> f32x8 {
    use wide::{bytemuck::cast, i16x8, i32x8, u8x16, u64x2};
    let v = u64x2::new([u64::from_le_bytes(q), 0]);
    f32x8::from_i32x8(i32x8::from_i16x8(i16x8::from_u8x16_low(cast::<_, u8x16>(
        v,
    ))))
}

/// `m c` for a 3x3 matrix (rows) and a colour of lanes: the colour-space conversion of a block,
/// with the operations of `plf_color::apply3` per lane.
#[inline(always)]
pub fn mat3_lanes(m: &[[f32; 3]; 3], c: [f32x8; 3]) -> [f32x8; 3] {
    let s = |v: f32| f32x8::splat(v);
    let row = |r: &[f32; 3]| s(r[0]) * c[0] + s(r[1]) * c[1] + s(r[2]) * c[2];
    [row(&m[0]), row(&m[1]), row(&m[2])]
}

/// The block batch driver a backend's fast [`crate::Reconstructor::reconstruct_range`] calls:
/// checks the query, then for every block overlapping `start .. start + out.len()` computes the
/// local view directions of its points ([`ViewLanes`]) and stores the lanes in range of
/// `kernel(block, views)` (red, green, blue lanes, RGB) into `out`.
///
/// Lanes outside the range (at its two ends, and past the last point) get the view along the
/// normal; their results are discarded, so a backend pads its last block with any finite data.
/// Generic over the kernel, so it is inlined and monomorphised per backend.
///
/// # Errors
/// [`crate::Error::NonFiniteQuery`] for a non-finite eye; [`crate::Error::IndexOutOfRange`] when the range
/// passes `n` (the field's point count) or the cloud's end.
#[inline]
pub fn for_each_view_block<K>(
    cloud: &PointCloud,
    n: usize,
    eye: Vec3,
    start: usize,
    out: &mut [[f32; 3]],
    mut kernel: K,
) -> Result<()>
where
    K: FnMut(usize, ViewLanes) -> [f32x8; 3],
{
    crate::representation::check_range(cloud, n, eye, start, out.len())?;
    let end = start + out.len();
    if start == end {
        return Ok(());
    }
    for block in start / LANES..block_count(end) {
        let views = block_views(cloud, eye, start, end, block);
        store(out, start, block, kernel(block, views));
    }
    Ok(())
}

/// Blocks by which [`for_each_view_block_ahead`]'s first stage runs ahead of its second.
pub const AHEAD: usize = 2;

/// Like [`for_each_view_block`], in two stages [`AHEAD`] blocks apart, for kernels whose reads
/// depend on the view (a table lookup): `prepare(block, views)` runs for block `b + AHEAD` (it
/// works out what that block will read and [`prefetch`]es it) before `kernel(block, &prepared)`
/// runs for block `b`, so that the cache misses of later blocks overlap the arithmetic of
/// earlier ones.
///
/// # Errors
/// As [`for_each_view_block`].
#[inline]
pub fn for_each_view_block_ahead<S, P, K>(
    cloud: &PointCloud,
    n: usize,
    eye: Vec3,
    start: usize,
    out: &mut [[f32; 3]],
    mut prepare: P,
    mut kernel: K,
) -> Result<()>
where
    P: FnMut(usize, ViewLanes) -> S,
    K: FnMut(usize, &S) -> [f32x8; 3],
{
    crate::representation::check_range(cloud, n, eye, start, out.len())?;
    let end = start + out.len();
    if start == end {
        return Ok(());
    }
    let (first, last) = (start / LANES, block_count(end));
    let mut stage = |block: usize| prepare(block, block_views(cloud, eye, start, end, block));
    let mut ring: [Option<S>; AHEAD] = std::array::from_fn(|_| None);
    for (k, slot) in ring.iter_mut().enumerate() {
        if first + k < last {
            *slot = Some(stage(first + k));
        }
    }
    for block in first..last {
        let slot = &mut ring[(block - first) % AHEAD];
        if let Some(ready) = slot.take() {
            store(out, start, block, kernel(block, &ready));
        }
        if block + AHEAD < last {
            *slot = Some(stage(block + AHEAD));
        }
    }
    Ok(())
}

/// Hint that the cache line holding `value` will be read soon (a no-op where the target has no
/// prefetch instruction). Never faults and changes no value; only timing.
#[inline(always)]
pub fn prefetch<T>(value: &T) {
    #[cfg(all(
        any(target_arch = "x86", target_arch = "x86_64"),
        target_feature = "sse"
    ))]
    safe_arch::prefetch_t0(value);
    #[cfg(not(all(
        any(target_arch = "x86", target_arch = "x86_64"),
        target_feature = "sse"
    )))]
    let _ = value;
}

/// The views of block `block`, lanes outside `start .. end` looking along the normal.
#[inline(always)]
fn block_views(cloud: &PointCloud, eye: Vec3, start: usize, end: usize, block: usize) -> ViewLanes {
    let positions = cloud.positions();
    let normals = cloud.normals();
    let base = block * LANES;
    if base >= start && base + LANES <= end {
        if let (Some([px, py, pz]), Some(n)) =
            (gather_block(positions, base), gather_block(normals, base))
        {
            let e = |v: f32| f32x8::splat(v);
            return ViewLanes::from_parts([e(eye.x) - px, e(eye.y) - py, e(eye.z) - pz], n);
        }
        let p = std::array::from_fn(|k| positions[base + k]);
        let q = std::array::from_fn(|k| normals[base + k]);
        ViewLanes::compute(p, q, eye)
    } else {
        let inside = |k: usize| (start..end).contains(&(base + k));
        ViewLanes::compute(
            std::array::from_fn(|k| {
                if inside(k) {
                    positions[base + k]
                } else {
                    eye - Vec3::Z
                }
            }),
            std::array::from_fn(|k| {
                if inside(k) {
                    normals[base + k]
                } else {
                    Vec3::Z
                }
            }),
            eye,
        )
    }
}

/// Store the lanes of block `block` that fall in `out` (which starts at point `start`).
#[inline(always)]
fn store(out: &mut [[f32; 3]], start: usize, block: usize, [r, g, b]: [f32x8; 3]) {
    let base = block * LANES;
    // A whole block with a slot after it: two 4x4 transposes and eight overlapping whole-vector
    // stores (each writes one float into the next slot, which the next store overwrites).
    if let Some(c) = base
        .checked_sub(start)
        .and_then(|at| wide::bytemuck::cast_slice_mut::<[f32; 3], f32>(out).get_mut(3 * at..))
        .and_then(|s| s.first_chunk_mut::<{ 3 * LANES + 1 }>())
    {
        let halves = |v: f32x8| wide::bytemuck::cast::<f32x8, [f32x4; 2]>(v);
        let ([r0, r1], [g0, g1], [b0, b1]) = (halves(r), halves(g), halves(b));
        let lo = f32x4::transpose([r0, g0, b0, f32x4::ZERO]);
        let hi = f32x4::transpose([r1, g1, b1, f32x4::ZERO]);
        for (k, v) in lo.iter().chain(&hi).enumerate() {
            c[3 * k..3 * k + 4].copy_from_slice(v.as_array());
        }
        return;
    }
    let (r, g, b) = (r.to_array(), g.to_array(), b.to_array());
    let lo = start.max(base);
    let hi = (start + out.len()).min(base + LANES);
    for (i, slot) in (lo..hi).zip(&mut out[lo - start..hi - start]) {
        let k = i - base;
        *slot = [r[k], g[k], b[k]];
    }
}

/// The scalar reference of [`ViewLanes::compute`] for one point (what
/// [`crate::for_each_view`] computes), for tests of lane kernels.
#[inline]
pub fn scalar_view(position: Vec3, normal: Vec3, eye: Vec3) -> Vec3 {
    crate::frame::local_view(position, normal, eye)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn unit(v: Vec3) -> Vec3 {
        v.try_normalize().unwrap_or(Vec3::Z)
    }

    fn check(positions: [Vec3; LANES], normals: [Vec3; LANES], eye: Vec3) {
        let v = ViewLanes::compute(positions, normals, eye);
        for k in 0..LANES {
            let want = scalar_view(positions[k], normals[k], eye);
            let got = v.lane(k);
            assert_eq!(
                got.to_array().map(f32::to_bits),
                want.to_array().map(f32::to_bits),
                "lane {k}: {got} vs {want} (p {}, n {}, eye {eye})",
                positions[k],
                normals[k]
            );
        }
    }

    #[test]
    fn byte_lanes_are_the_bytes_as_floats() {
        for start in (0..=255u8).step_by(8) {
            let q: [u8; LANES] = std::array::from_fn(|k| start.wrapping_add(k as u8 * 31));
            assert_eq!(byte_lanes(q).to_array(), q.map(f32::from));
        }
    }

    #[test]
    fn hard_cases_match_the_scalar_path_bit_for_bit() {
        let eye = Vec3::new(0.0, 0.0, 2.0);
        // Eye at the point, straight below, grazing, below the horizon, -z normals (the other
        // branch of Duff's frame), tiny offsets.
        let positions = [
            eye,
            Vec3::new(0.0, 0.0, 3.0),
            Vec3::new(1.0, 0.0, 2.0),
            Vec3::new(0.3, -0.2, 2.5),
            Vec3::ZERO,
            Vec3::new(0.0, 0.0, 2.0 - 1e-6),
            Vec3::new(1e-30, 0.0, 0.0),
            Vec3::new(-5.0, 4.0, -3.0),
        ];
        let normals = [
            Vec3::Z,
            Vec3::Z,
            Vec3::Z,
            unit(Vec3::new(0.1, 0.2, 1.0)),
            -Vec3::Z,
            unit(Vec3::new(1.0, 1.0, -1.0)),
            Vec3::X,
            unit(Vec3::new(-0.0, 1e-7, -1.0)),
        ];
        check(positions, normals, eye);
    }

    #[test]
    fn a_block_facing_the_eye_whole_matches_the_scalar_path_bit_for_bit() {
        // Every lane above its horizon (the horizon rule is skipped), then one lane below it.
        let eye = Vec3::new(0.3, -0.2, 9.0);
        let mut positions: [Vec3; LANES] =
            std::array::from_fn(|k| Vec3::new(k as f32 * 0.1, 0.05 * k as f32, -0.01 * k as f32));
        let mut normals: [Vec3; LANES] =
            std::array::from_fn(|k| unit(Vec3::new(0.1 * k as f32 - 0.3, 0.2, 1.0)));
        check(positions, normals, eye);
        normals[5] = -Vec3::Z;
        check(positions, normals, eye);
        // And one lane with the eye at the point (not valid: the view along the normal).
        normals[5] = Vec3::Z;
        positions[2] = eye;
        check(positions, normals, eye);
    }

    #[test]
    fn the_driver_gives_every_range_the_views_of_the_scalar_path() {
        // 37 points: whole blocks with and without a point after them, a partial last block,
        // ranges starting and ending inside blocks (the whole-vector loads and stores and
        // their fallbacks).
        let n = 37;
        let positions: Vec<Vec3> = (0..n)
            .map(|p| {
                let t = p as f32;
                Vec3::new((t * 0.7).cos(), (t * 0.7).sin(), 0.1 * t - 1.0)
            })
            .collect();
        let normals: Vec<Vec3> = (0..n)
            .map(|p| {
                let t = p as f32 * 1.3;
                unit(Vec3::new(t.sin(), 0.5, t.cos()))
            })
            .collect();
        let cloud = PointCloud::new(positions.clone(), normals.clone()).unwrap();
        let eye = Vec3::new(3.0, 2.0, 1.0);
        for start in 0..n {
            for len in 0..=n - start {
                let mut out = vec![[f32::NAN; 3]; len];
                for_each_view_block(&cloud, n, eye, start, &mut out, |_, v| [v.x, v.y, v.z])
                    .unwrap();
                for (k, got) in out.iter().enumerate() {
                    let p = start + k;
                    let want = scalar_view(positions[p], normals[p], eye).to_array();
                    assert_eq!(
                        got.map(f32::to_bits),
                        want.map(f32::to_bits),
                        "range {start}..{}, point {p}",
                        start + len
                    );
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn random_points_match_the_scalar_path_bit_for_bit(
            p in proptest::collection::vec(proptest::array::uniform3(-10.0f32..10.0), LANES),
            n in proptest::collection::vec(proptest::array::uniform3(-1.0f32..1.0), LANES),
            eye in proptest::array::uniform3(-10.0f32..10.0),
        ) {
            let positions = std::array::from_fn(|k| Vec3::from(p[k]));
            let normals = std::array::from_fn(|k| unit(Vec3::from(n[k])));
            check(positions, normals, Vec3::from(eye));
        }
    }
}
