//! Eight points at a time: local view directions of a block of points as SIMD lanes, and the
//! batch driver the backends' fast paths are built on.
//!
//! Points are grouped in blocks of [`LANES`]: block `b` holds points `b * LANES ..
//! (b + 1) * LANES`. A backend stores its per-point data lane-interleaved within a block (value
//! `j` of the eight points of a block side by side), so that a batch reads each block as one
//! contiguous run and evaluates eight points with one vector instruction per step.
//!
//! The lane arithmetic is the trait [`Lane`], with two kinds: [`wide::f32x8`], portable (compiled
//! to AVX when the build enables it, `-C target-cpu=native`, and to two SSE halves otherwise), and
//! on x86-64 [`V3Lanes`], one AVX register per operation, which [`dispatch`] picks at run time
//! when the CPU has AVX2 (`PLF_SIMD=portable` turns that off). A kernel written over [`Lane`] is
//! built for both. The view directions either computes are bit-identical to the scalar path
//! ([`crate::frame`]): the same IEEE operations in the same order (no fused multiply-adds), with
//! the cases of the horizon rule turned into lane selects.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Sub};

use glam::Vec3;
use wide::bytemuck::cast;
use wide::{f32x4, f32x8, i8x16, i16x8, i16x16, i32x8, u8x16, u16x8, u64x2};

use crate::Result;
use crate::points::PointCloud;

/// Points per block (the width of [`f32x8`]).
pub const LANES: usize = 8;

/// Number of blocks that hold `n` points.
#[inline]
pub const fn block_count(n: usize) -> usize {
    n.div_ceil(LANES)
}

/// The arithmetic of eight lanes that the batch kernels are written in, so that each kernel is
/// built once per kind of lanes: on [`wide::f32x8`] (portable) and, on x86-64, on [`V3Lanes`]
/// (AVX2, chosen at run time by [`dispatch`]). Every operation is the IEEE operation of `f32`
/// per lane, so every kind agrees bit for bit with the scalar path. Masks are lanes of all ones
/// or all zeros.
///
/// Lanes are made from an [`Lane::Isa`]: nothing for the portable lanes, the proof that the CPU
/// has the instructions for lanes that need them (so no value of such lanes exists on a CPU
/// without them). [`Lane::isa`] gives it back from any lanes at hand.
pub trait Lane:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + BitAnd<Output = Self>
    + BitOr<Output = Self>
    + Send
    + Sync
    + 'static
{
    /// What making lanes of this kind takes.
    type Isa: Copy + Send + Sync;
    /// The [`Lane::Isa`] these lanes were made with.
    fn isa(self) -> Self::Isa;
    /// `v` in every lane.
    fn splat(isa: Self::Isa, v: f32) -> Self;
    /// Zero in every lane.
    #[inline(always)]
    fn zero(isa: Self::Isa) -> Self {
        Self::splat(isa, 0.0)
    }
    /// One in every lane.
    #[inline(always)]
    fn one(isa: Self::Isa) -> Self {
        Self::splat(isa, 1.0)
    }
    /// The lanes from an array.
    fn new(isa: Self::Isa, v: [f32; LANES]) -> Self;
    /// The lanes as an array.
    fn to_array(self) -> [f32; LANES];
    /// The same lanes from a [`wide::f32x8`] (how fields store their lane blocks).
    fn from_wide(isa: Self::Isa, v: f32x8) -> Self;
    /// The same lanes as a [`wide::f32x8`].
    fn to_wide(self) -> f32x8;
    /// Correctly rounded square root per lane.
    fn sqrt(self) -> Self;
    /// The mask of `self > other`.
    fn simd_gt(self, other: Self) -> Self;
    /// The mask of `self < other`.
    fn simd_lt(self, other: Self) -> Self;
    /// With `self` a mask: `if_true` where it is set, `if_false` elsewhere.
    fn select(self, if_true: Self, if_false: Self) -> Self;
    /// With `self` a mask: whether every lane is set.
    fn all(self) -> bool;
    /// With `self` a mask: whether any lane is set.
    fn any(self) -> bool;
    /// The sums of the eight lanes of each of three vectors, each in one order on every kind
    /// of lanes and every build: ((v0 + v1) + (v2 + v3)) + ((v4 + v5) + (v6 + v7)).
    #[inline(always)]
    fn sum_lanes3(v: [Self; 3]) -> [f32; 3] {
        v.map(|v| {
            let v = v.to_array();
            ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]))
        })
    }
    /// The mask of `self >= other`.
    fn simd_ge(self, other: Self) -> Self;
    /// 2^n per lane, where `self` is n + `round` held in its low mantissa bits (a sum
    /// x + `round` with `round` = 1.5 * 2^23, as an exp's range reduction rounds): the float
    /// whose exponent bits are (bits(self) - bits(round)) + 127, for n within -126 ..= 127.
    fn pow2_of_rounded(self, round: f32) -> Self;
    /// The magnitude of `self` with the sign of `sign`.
    fn copysign(self, sign: Self) -> Self;
    /// The mask of the finite lanes.
    fn is_finite(self) -> Self;
    /// The larger of the two per lane (for lanes that are not NaN).
    fn max(self, other: Self) -> Self;
    /// The smaller of the two per lane (for lanes that are not NaN).
    fn min(self, other: Self) -> Self;
    /// Each lane rounded toward zero to an integer (for lanes within the range of `i32`).
    fn trunc_to_i32s(self) -> [i32; LANES];
    /// Bytes as floats (0 to 255), the decoding of 8-bit codes.
    fn from_bytes(isa: Self::Isa, q: [u8; LANES]) -> Self;
    /// Signed bytes as floats (-128 to 127): the decoding of codes held as their distance
    /// from the zero code.
    fn from_i8s(isa: Self::Isa, q: [i8; LANES]) -> Self;
    /// 16-bit codes as floats (0 to 65535).
    fn from_u16s(isa: Self::Isa, q: [u16; LANES]) -> Self;
    /// Of two integers h and l in -7..=7 held as one signed byte e = 16 h + l per lane, l, as
    /// floats: the low four bits of e as a two's complement integer (-8 to 7 for any byte).
    fn from_low_i4s(isa: Self::Isa, e: [i8; LANES]) -> Self;
    /// Of two integers h and l in -7..=7 held as one signed byte e = 16 h + l per lane, h, as
    /// floats: (e + 8) >> 4 (arithmetic; -8 to 8 for any byte). With [`Lane::from_low_i4s`] of
    /// the same bytes, one load and sign extension (the compiler shares them) and two integer
    /// operations each.
    fn from_high_i4s(isa: Self::Isa, e: [i8; LANES]) -> Self;
    /// IEEE half-precision bits as floats, for normal numbers and zeros (the only ones the
    /// fields store; see [`f16_scalar`]): [`Lane::from_f16s_scaled_down`] times
    /// [`F16_SCALE`].
    #[inline(always)]
    fn from_f16s(isa: Self::Isa, h: [u16; LANES]) -> Self {
        Self::from_f16s_scaled_down(isa, h) * Self::splat(isa, F16_SCALE)
    }
    /// [`Lane::from_f16s`] without its last multiply: the half floats times 2^-112, exactly
    /// (a normal f32 for every normal half float, a subnormal one for a subnormal). Its
    /// product with a value times [`F16_SCALE`] is the half float's product with the value
    /// itself, bit for bit: both factors differ from those by powers of two, exactly, so
    /// their exact product is the same number and rounds the same way, for any value below
    /// 2^16 in magnitude (which the scaling cannot carry past the largest float). A kernel
    /// that scales the values its half floats multiply once (a basis three channels share)
    /// saves a multiply per half float this way.
    fn from_f16s_scaled_down(isa: Self::Isa, h: [u16; LANES]) -> Self;
    /// Integer lanes, the first step of integer arithmetic: each lane rounded to the nearest
    /// integer (ties to even, [`f32::round_ties_even`]), held as the bits of an `i32` in the
    /// lane, for lanes within the range of `i32` (the kernels' are within 2^15).
    fn round_to_i32_bits(self) -> Self;
    /// Lanes holding `i32` bits as floats, rounded to nearest (ties to even): `i as f32`.
    fn i32_bits_to_f32(self) -> Self;
    /// Lanes holding `i32` bits: the lanes' sums as `i32` bits (wrapping; the kernels' sums
    /// stay far inside the range).
    fn add_i32(self, other: Self) -> Self;
    /// From lanes `lo` and `hi` holding `i32` bits, the lanes holding per lane the pair of
    /// 16-bit integers (the low 16 bits of `lo`, the low 16 bits of `hi`): the weights of
    /// [`Lane::madd_i8_pairs`].
    fn i16_pairs(lo: Self, hi: Self) -> Self;
    /// With `self` holding per lane k a pair of 16-bit integer weights (w0, w1)
    /// ([`Lane::i16_pairs`]) and `q` the byte pairs of the eight lanes (q\[2k\], q\[2k + 1\]):
    /// per lane the `i32` w0 q\[2k\] + w1 q\[2k + 1\], exact, as `i32` bits (one AVX2
    /// `vpmaddwd` and the sign extension of the bytes).
    fn madd_i8_pairs(self, q: [i8; 2 * LANES]) -> Self;
    /// The 8 x 8 matrix whose rows are `rows` transposed: lane j of row i becomes lane i of
    /// row j, exactly (values are moved, never computed). How a batch reads eight points'
    /// values that lie along each point's own run (a codebook entry a point) as lanes: eight
    /// whole-vector loads and the shuffles of one transpose, not 64 loads and inserts.
    fn transpose8(rows: [Self; LANES]) -> [Self; LANES];
    /// The x, y and z coordinates of the eight vectors `c` (x, y, z, x, ...) as three lanes:
    /// whole-vector loads and shuffles, not 24 inserts.
    #[inline(always)]
    fn from_xyz(isa: Self::Isa, c: &[f32; 3 * LANES]) -> [Self; 3] {
        let load = |o: usize| f32x4::new([c[o], c[o + 1], c[o + 2], c[o + 3]]);
        // The last vector ends the block: its fourth value (never used) repeats its third.
        let last = f32x4::new([c[21], c[22], c[23], c[23]]);
        let [x0, y0, z0, _] = f32x4::transpose([load(0), load(3), load(6), load(9)]);
        let [x1, y1, z1, _] = f32x4::transpose([load(12), load(15), load(18), last]);
        let join = |lo: f32x4, hi: f32x4| Self::from_wide(isa, cast::<[f32x4; 2], f32x8>([lo, hi]));
        [join(x0, x1), join(y0, y1), join(z0, z1)]
    }
    /// The inverse of [`Lane::from_xyz`]: `v` as eight vectors into `c`.
    #[inline(always)]
    fn to_xyz(v: [Self; 3], c: &mut [f32; 3 * LANES]) {
        let halves = |v: Self| cast::<f32x8, [f32x4; 2]>(v.to_wide());
        let ([r0, r1], [g0, g1], [b0, b1]) = (halves(v[0]), halves(v[1]), halves(v[2]));
        let lo = f32x4::transpose([r0, g0, b0, f32x4::ZERO]);
        let hi = f32x4::transpose([r1, g1, b1, f32x4::ZERO]);
        // Seven overlapping whole-vector stores, each writing one float into the next
        // vector's place, which the next store overwrites; the last one's three floats.
        for (k, v) in lo.iter().chain(&hi[..3]).enumerate() {
            c[3 * k..3 * k + 4].copy_from_slice(v.as_array());
        }
        c[21..].copy_from_slice(&hi[3].as_array()[..3]);
    }
}

/// 2^112: moves an f16 exponent's bias (15) to an f32's (127); the factor between
/// [`Lane::from_f16s`] and [`Lane::from_f16s_scaled_down`].
pub const F16_SCALE: f32 = 5.192_297e33;

/// The IEEE binary16 bits every f16 form stores for `v` (nearest, ties to even; the inverse of
/// [`f16_scalar`] on what it returns): 0 for a magnitude below 2^-14, the smallest normal f16
/// (so that a field holds no subnormal, though [`Lane::from_f16s`] reads them exactly), and
/// `None` for a value f16 cannot hold (a magnitude that rounds beyond 65504, or not finite).
pub fn f16_bits(v: f32) -> Option<u16> {
    let h = half::f16::from_f32(v);
    if !h.is_finite() {
        None
    } else if v.abs() < f32::from(half::f16::MIN_POSITIVE) {
        Some(0)
    } else {
        Some(h.to_bits())
    }
}

/// Kept of a sign-extended half float shifted 13 bits left: the sign (bit 31, where the shift
/// puts it) and the exponent and mantissa (bits 13 to 27); bits 28 to 30 hold copies of the
/// sign, and are cleared.
const F16_KEEP: u32 = 0x8fff_ffff;

/// One lane of [`Lane::from_f16s`], by the same operations: the half float sign-extended, its
/// exponent and mantissa moved into an f32's place beside its sign, and the whole scaled by
/// 2^112 (exact for every finite f16, subnormals included, since Rust's floats keep
/// subnormals; the product carries the sign). Four operations a lane, where putting the sign
/// back after the scale took seven, to the same bits.
#[inline]
pub fn f16_scalar(h: u16) -> f32 {
    let bits = (i32::from(h.cast_signed()) << 13).cast_unsigned() & F16_KEEP;
    f32::from_bits(bits) * F16_SCALE
}

impl Lane for f32x8 {
    type Isa = ();
    #[inline(always)]
    fn isa(self) {}
    #[inline(always)]
    fn splat((): (), v: f32) -> Self {
        f32x8::splat(v)
    }
    #[inline(always)]
    fn new((): (), v: [f32; LANES]) -> Self {
        f32x8::new(v)
    }
    #[inline(always)]
    fn to_array(self) -> [f32; LANES] {
        f32x8::to_array(self)
    }
    #[inline(always)]
    fn from_wide((): (), v: f32x8) -> Self {
        v
    }
    #[inline(always)]
    fn to_wide(self) -> f32x8 {
        self
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f32x8::sqrt(self)
    }
    #[inline(always)]
    fn simd_gt(self, other: Self) -> Self {
        f32x8::simd_gt(self, other)
    }
    #[inline(always)]
    fn simd_lt(self, other: Self) -> Self {
        f32x8::simd_lt(self, other)
    }
    #[inline(always)]
    fn select(self, if_true: Self, if_false: Self) -> Self {
        f32x8::select(self, if_true, if_false)
    }
    #[inline(always)]
    fn all(self) -> bool {
        f32x8::all(self)
    }
    #[inline(always)]
    fn any(self) -> bool {
        f32x8::any(self)
    }
    #[inline(always)]
    fn simd_ge(self, other: Self) -> Self {
        f32x8::simd_ge(self, other)
    }
    #[inline(always)]
    fn pow2_of_rounded(self, round: f32) -> Self {
        let k = cast::<_, i32x8>(self) - i32x8::splat(round.to_bits() as i32);
        cast::<_, f32x8>((k + i32x8::splat(127)) << 23)
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        f32x8::copysign(self, sign)
    }
    #[inline(always)]
    fn is_finite(self) -> Self {
        f32x8::is_finite(self)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        f32x8::max(self, other)
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        f32x8::min(self, other)
    }
    #[inline(always)]
    fn trunc_to_i32s(self) -> [i32; LANES] {
        self.trunc_int().to_array()
    }
    #[inline(always)]
    fn transpose8(rows: [Self; LANES]) -> [Self; LANES] {
        f32x8::transpose(rows)
    }
    #[inline(always)]
    fn from_bytes((): (), q: [u8; LANES]) -> Self {
        byte_lanes(q)
    }
    #[inline(always)]
    fn from_i8s((): (), q: [i8; LANES]) -> Self {
        // r + 128 as an unsigned byte (r with its sign bit flipped), less 128: exact.
        byte_lanes(q.map(|r| r.cast_unsigned() ^ 0x80)) - f32x8::splat(128.0)
    }
    #[inline(always)]
    fn from_u16s((): (), q: [u16; LANES]) -> Self {
        f32x8::from_i32x8(i32x8::from_u16x8(u16x8::new(q)))
    }
    #[inline(always)]
    fn from_low_i4s((): (), e: [i8; LANES]) -> Self {
        Self::from_i8s((), e.map(|e| e.wrapping_shl(4) >> 4))
    }
    #[inline(always)]
    fn from_high_i4s((): (), e: [i8; LANES]) -> Self {
        Self::from_i8s((), e.map(|e| ((i16::from(e) + 8) >> 4) as i8))
    }
    #[inline(always)]
    fn from_f16s_scaled_down((): (), h: [u16; LANES]) -> Self {
        let h = i32x8::from_i16x8(i16x8::new(h.map(u16::cast_signed)));
        cast::<_, f32x8>((h << 13) & i32x8::splat(F16_KEEP.cast_signed()))
    }
    #[inline(always)]
    fn round_to_i32_bits(self) -> Self {
        // Rounded in floats, so the integers are exact whatever the target's conversion does.
        cast(self.round_ties_even().trunc_int())
    }
    #[inline(always)]
    fn i32_bits_to_f32(self) -> Self {
        f32x8::from_i32x8(cast(self))
    }
    #[inline(always)]
    fn add_i32(self, other: Self) -> Self {
        cast(cast::<_, i32x8>(self) + cast::<_, i32x8>(other))
    }
    #[inline(always)]
    fn i16_pairs(lo: Self, hi: Self) -> Self {
        let (lo, hi) = (cast::<_, i32x8>(lo), cast::<_, i32x8>(hi));
        cast((lo & i32x8::splat(0xffff)) | (hi << 16u32))
    }
    #[inline(always)]
    fn madd_i8_pairs(self, q: [i8; 2 * LANES]) -> Self {
        let q = i16x16::from_i8x16(i8x16::new(q));
        cast(q.dot(cast::<_, i16x16>(self)))
    }
}

#[cfg(target_arch = "x86_64")]
pub use v3::V3Lanes;

#[cfg(target_arch = "x86_64")]
mod v3 {
    use std::arch::x86_64::{__m128i, __m256, __m256i};
    use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Sub};

    use pulp::x86::V3;
    use wide::bytemuck::cast;
    use wide::f32x8;

    use super::{F16_KEEP, LANES, Lane};

    /// Eight lanes in one AVX register, every operation one AVX or AVX2 instruction through
    /// the token of x86-64-v3 it carries ([`pulp::x86::V3`], which exists only on a CPU that
    /// has those instructions, so no `unsafe` is needed here). The kernels run on these inside
    /// the function compiled for that level that [`super::dispatch`] calls, where every
    /// operation inlines to its instruction.
    #[derive(Debug, Clone, Copy)]
    pub struct V3Lanes {
        v: __m256,
        simd: V3,
    }

    impl V3Lanes {
        #[inline(always)]
        fn of(&self, v: __m256) -> Self {
            Self { v, simd: self.simd }
        }
        #[inline(always)]
        fn ints(simd: V3, v: __m256i) -> Self {
            Self {
                v: simd.avx._mm256_cvtepi32_ps(v),
                simd,
            }
        }
        #[inline(always)]
        fn bits(&self) -> __m256i {
            self.simd.avx._mm256_castps_si256(self.v)
        }
        #[inline(always)]
        fn from_bits(simd: V3, v: __m256i) -> Self {
            Self {
                v: simd.avx._mm256_castsi256_ps(v),
                simd,
            }
        }
    }

    macro_rules! v3_op {
        ($tr:ident, $f:ident, $op:ident) => {
            impl $tr for V3Lanes {
                type Output = Self;
                #[inline(always)]
                fn $f(self, o: Self) -> Self {
                    self.of(self.simd.avx.$op(self.v, o.v))
                }
            }
        };
    }
    v3_op!(Add, add, _mm256_add_ps);
    v3_op!(Sub, sub, _mm256_sub_ps);
    v3_op!(Mul, mul, _mm256_mul_ps);
    v3_op!(Div, div, _mm256_div_ps);
    v3_op!(BitAnd, bitand, _mm256_and_ps);
    v3_op!(BitOr, bitor, _mm256_or_ps);

    impl Neg for V3Lanes {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            let sign = self.simd.avx._mm256_set1_ps(-0.0);
            self.of(self.simd.avx._mm256_xor_ps(self.v, sign))
        }
    }

    impl Lane for V3Lanes {
        type Isa = V3;
        #[inline(always)]
        fn isa(self) -> V3 {
            self.simd
        }
        #[inline(always)]
        fn splat(simd: V3, v: f32) -> Self {
            Self {
                v: simd.avx._mm256_set1_ps(v),
                simd,
            }
        }
        #[inline(always)]
        fn new(simd: V3, v: [f32; LANES]) -> Self {
            Self { v: cast(v), simd }
        }
        #[inline(always)]
        fn to_array(self) -> [f32; LANES] {
            cast(self.v)
        }
        #[inline(always)]
        fn from_wide(simd: V3, v: f32x8) -> Self {
            Self { v: cast(v), simd }
        }
        #[inline(always)]
        fn to_wide(self) -> f32x8 {
            cast(self.v)
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            self.of(self.simd.avx._mm256_sqrt_ps(self.v))
        }
        #[inline(always)]
        fn simd_gt(self, other: Self) -> Self {
            // Ordered, quiet: false where either is NaN, as `>` per lane.
            self.of(self.simd.avx._mm256_cmp_ps::<30>(self.v, other.v))
        }
        #[inline(always)]
        fn simd_lt(self, other: Self) -> Self {
            self.of(self.simd.avx._mm256_cmp_ps::<17>(self.v, other.v))
        }
        #[inline(always)]
        fn select(self, if_true: Self, if_false: Self) -> Self {
            self.of(self
                .simd
                .avx
                ._mm256_blendv_ps(if_false.v, if_true.v, self.v))
        }
        #[inline(always)]
        fn all(self) -> bool {
            self.simd.avx._mm256_movemask_ps(self.v) == 0xff
        }
        #[inline(always)]
        fn any(self) -> bool {
            self.simd.avx._mm256_movemask_ps(self.v) != 0
        }
        #[inline(always)]
        fn simd_ge(self, other: Self) -> Self {
            // Ordered, quiet: false where either is NaN, as `>=` per lane.
            self.of(self.simd.avx._mm256_cmp_ps::<29>(self.v, other.v))
        }
        #[inline(always)]
        fn sum_lanes3([a, b, c]: [Self; 3]) -> [f32; 3] {
            let avx = a.simd.avx;
            // Pairs of neighbours (a0 + a1, a2 + a3, b0 + b1, b2 + b3 in each half), then
            // pairs of pairs (each half: its four lanes' sum of a, of b and of c), then the
            // two halves: three sums for one horizontal sum's instructions.
            let ab = avx._mm256_hadd_ps(a.v, b.v);
            let cc = avx._mm256_hadd_ps(c.v, c.v);
            let x = avx._mm256_hadd_ps(ab, cc);
            let s = a.simd.sse._mm_add_ps(
                avx._mm256_castps256_ps128(x),
                avx._mm256_extractf128_ps::<1>(x),
            );
            let s: [f32; 4] = cast(s);
            [s[0], s[1], s[2]]
        }
        #[inline(always)]
        fn pow2_of_rounded(self, round: f32) -> Self {
            let (avx, avx2) = (self.simd.avx, self.simd.avx2);
            let k =
                avx2._mm256_sub_epi32(self.bits(), avx._mm256_set1_epi32(round.to_bits() as i32));
            let e =
                avx2._mm256_slli_epi32::<23>(avx2._mm256_add_epi32(k, avx._mm256_set1_epi32(127)));
            Self::from_bits(self.simd, e)
        }
        #[inline(always)]
        fn copysign(self, sign: Self) -> Self {
            let avx = self.simd.avx;
            let s = avx._mm256_set1_ps(-0.0);
            self.of(avx._mm256_or_ps(
                avx._mm256_andnot_ps(s, self.v),
                avx._mm256_and_ps(s, sign.v),
            ))
        }
        #[inline(always)]
        fn is_finite(self) -> Self {
            // |x| < infinity: false for the infinities and (ordered) for NaN.
            let avx = self.simd.avx;
            let magnitude = avx._mm256_andnot_ps(avx._mm256_set1_ps(-0.0), self.v);
            self.of(avx._mm256_cmp_ps::<17>(magnitude, avx._mm256_set1_ps(f32::INFINITY)))
        }
        #[inline(always)]
        fn max(self, other: Self) -> Self {
            self.of(self.simd.avx._mm256_max_ps(self.v, other.v))
        }
        #[inline(always)]
        fn min(self, other: Self) -> Self {
            self.of(self.simd.avx._mm256_min_ps(self.v, other.v))
        }
        #[inline(always)]
        fn trunc_to_i32s(self) -> [i32; LANES] {
            cast(self.simd.avx._mm256_cvttps_epi32(self.v))
        }
        #[inline(always)]
        fn transpose8(rows: [Self; LANES]) -> [Self; LANES] {
            let avx = rows[0].simd.avx;
            let mut r = [avx._mm256_setzero_ps(); LANES];
            // (Plain loops and no closures: either may be left as a call in a kernel.)
            for (r, row) in r.iter_mut().zip(rows) {
                *r = row.v;
            }
            // Rows interleaved in pairs (rows 2p and 2p + 1: lanes 0, 1, 4, 5 of each, then
            // lanes 2, 3, 6, 7), those in pairs of pairs, then the halves exchanged: lane i of
            // row j ends in lane j of row i.
            let mut a = r;
            for p in 0..LANES / 2 {
                a[2 * p] = avx._mm256_unpacklo_ps(r[2 * p], r[2 * p + 1]);
                a[2 * p + 1] = avx._mm256_unpackhi_ps(r[2 * p], r[2 * p + 1]);
            }
            let mut b = a;
            for q in [0, 4] {
                for h in 0..2 {
                    let (x, y) = (a[q + h], a[q + h + 2]);
                    b[q + 2 * h] = avx._mm256_shuffle_ps::<0x44>(x, y);
                    b[q + 2 * h + 1] = avx._mm256_shuffle_ps::<0xee>(x, y);
                }
            }
            let mut out = rows;
            for k in 0..LANES / 2 {
                out[k].v = avx._mm256_permute2f128_ps::<0x20>(b[k], b[k + 4]);
                out[k + 4].v = avx._mm256_permute2f128_ps::<0x31>(b[k], b[k + 4]);
            }
            out
        }
        #[inline(always)]
        fn from_bytes(simd: V3, q: [u8; LANES]) -> Self {
            let q: __m128i = cast([u64::from_le_bytes(q), 0]);
            Self::ints(simd, simd.avx2._mm256_cvtepu8_epi32(q))
        }
        #[inline(always)]
        fn from_i8s(simd: V3, q: [i8; LANES]) -> Self {
            let q: __m128i = cast([u64::from_le_bytes(q.map(i8::cast_unsigned)), 0]);
            Self::ints(simd, simd.avx2._mm256_cvtepi8_epi32(q))
        }
        #[inline(always)]
        fn from_u16s(simd: V3, q: [u16; LANES]) -> Self {
            Self::ints(simd, simd.avx2._mm256_cvtepu16_epi32(cast(q)))
        }
        #[inline(always)]
        fn from_low_i4s(simd: V3, e: [i8; LANES]) -> Self {
            // The bytes sign-extended, their low four bits moved to the top and back
            // arithmetically.
            let e: __m128i = cast([u64::from_le_bytes(e.map(i8::cast_unsigned)), 0]);
            let x = simd.avx2._mm256_cvtepi8_epi32(e);
            let x = simd.avx2._mm256_slli_epi32::<28>(x);
            Self::ints(simd, simd.avx2._mm256_srai_epi32::<28>(x))
        }
        #[inline(always)]
        fn from_high_i4s(simd: V3, e: [i8; LANES]) -> Self {
            // The bytes sign-extended, plus 8 (then 16 h + l + 8 with l + 8 in 1..=15), shifted
            // arithmetically by four. (The addition in 32 bits also keeps the compiler from
            // narrowing the shift to bytes, which x86 has no instruction for.)
            let e: __m128i = cast([u64::from_le_bytes(e.map(i8::cast_unsigned)), 0]);
            let x = simd.avx2._mm256_cvtepi8_epi32(e);
            let x = simd.avx2._mm256_add_epi32(x, simd.avx._mm256_set1_epi32(8));
            Self::ints(simd, simd.avx2._mm256_srai_epi32::<4>(x))
        }
        #[inline(always)]
        fn from_xyz(simd: V3, c: &[f32; 3 * LANES]) -> [Self; 3] {
            let avx = simd.avx;
            let load = |o: usize| -> __m256 {
                let mut v = [0.0f32; LANES];
                v.copy_from_slice(&c[o..o + LANES]);
                cast(v)
            };
            let (a, b, c) = (load(0), load(8), load(16));
            // Each coordinate's eight values sit in the three loads at positions k = 0..8,
            // one per position: two blends gather them into one register (in the order
            // [0, 3, 6, 1, 4, 7, 2, 5] of the points for x, and likewise for y and z), one
            // permute puts them in point order.
            let x = avx._mm256_blend_ps::<0x24>(avx._mm256_blend_ps::<0x92>(a, b), c);
            let y = avx._mm256_blend_ps::<0x49>(avx._mm256_blend_ps::<0x24>(a, b), c);
            let z = avx._mm256_blend_ps::<0x92>(avx._mm256_blend_ps::<0x49>(a, b), c);
            let p = |v: __m256, i: [i32; LANES]| Self {
                v: simd.avx2._mm256_permutevar8x32_ps(v, cast(i)),
                simd,
            };
            [
                p(x, [0, 3, 6, 1, 4, 7, 2, 5]),
                p(y, [1, 4, 7, 2, 5, 0, 3, 6]),
                p(z, [2, 5, 0, 3, 6, 1, 4, 7]),
            ]
        }
        #[inline(always)]
        fn to_xyz([x, y, z]: [Self; 3], c: &mut [f32; 3 * LANES]) {
            let (avx, avx2) = (x.simd.avx, x.simd.avx2);
            // The inverse of from_xyz: each coordinate permuted to its places in the three
            // stores, then two blends per store.
            let p = |v: Self, i: [i32; LANES]| avx2._mm256_permutevar8x32_ps(v.v, cast(i));
            let tx = p(x, [0, 3, 6, 1, 4, 7, 2, 5]);
            let ty = p(y, [5, 0, 3, 6, 1, 4, 7, 2]);
            let tz = p(z, [2, 5, 0, 3, 6, 1, 4, 7]);
            let a = avx._mm256_blend_ps::<0x24>(avx._mm256_blend_ps::<0x92>(tx, ty), tz);
            let b = avx._mm256_blend_ps::<0x49>(avx._mm256_blend_ps::<0x24>(tx, ty), tz);
            let d = avx._mm256_blend_ps::<0x92>(avx._mm256_blend_ps::<0x49>(tx, ty), tz);
            for (k, v) in [a, b, d].into_iter().enumerate() {
                c[8 * k..8 * k + 8].copy_from_slice(&cast::<__m256, [f32; LANES]>(v));
            }
        }
        #[inline(always)]
        fn from_f16s_scaled_down(simd: V3, h: [u16; LANES]) -> Self {
            let (avx, avx2) = (simd.avx, simd.avx2);
            let h = avx2._mm256_slli_epi32::<13>(avx2._mm256_cvtepi16_epi32(cast(h)));
            let bits = avx2._mm256_and_si256(h, avx._mm256_set1_epi32(F16_KEEP.cast_signed()));
            Self::from_bits(simd, bits)
        }
        #[inline(always)]
        fn round_to_i32_bits(self) -> Self {
            // (The rounding mode is the default, to nearest with ties to even.)
            Self::from_bits(self.simd, self.simd.avx._mm256_cvtps_epi32(self.v))
        }
        #[inline(always)]
        fn i32_bits_to_f32(self) -> Self {
            Self::ints(self.simd, self.bits())
        }
        #[inline(always)]
        fn add_i32(self, other: Self) -> Self {
            Self::from_bits(
                self.simd,
                self.simd.avx2._mm256_add_epi32(self.bits(), other.bits()),
            )
        }
        #[inline(always)]
        fn i16_pairs(lo: Self, hi: Self) -> Self {
            let avx2 = lo.simd.avx2;
            // The odd 16-bit halves from `hi` moved up (blend mask 0b1010_1010).
            let up = avx2._mm256_slli_epi32::<16>(hi.bits());
            Self::from_bits(lo.simd, avx2._mm256_blend_epi16::<0xaa>(lo.bits(), up))
        }
        #[inline(always)]
        fn madd_i8_pairs(self, q: [i8; 2 * LANES]) -> Self {
            let avx2 = self.simd.avx2;
            let q = avx2._mm256_cvtepi8_epi16(cast::<_, __m128i>(q));
            Self::from_bits(self.simd, avx2._mm256_madd_epi16(q, self.bits()))
        }
    }
}

/// A batch written once over [`Lane`], that [`dispatch`] runs on the best lanes the CPU has:
/// each method runs it on one kind of lanes (typically `self.run::<f32x8>(())` and
/// `self.run::<V3Lanes>(simd)` of the task's own generic function, which may ask more of its
/// lanes than [`Lane`]).
pub trait LaneTask {
    /// What the batch returns.
    type Output;
    /// The batch on [`wide::f32x8`].
    fn run_wide(self) -> Self::Output;
    /// The batch on [`V3Lanes`] (called inside a function compiled for x86-64-v3).
    #[cfg(target_arch = "x86_64")]
    fn run_v3(self, simd: pulp::x86::V3) -> Self::Output;
}

/// The lane arithmetic [`dispatch`] chose for this process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LaneIsa {
    /// [`wide::f32x8`] as this build compiled it (SSE2 halves on a baseline x86-64 build).
    Portable,
    /// [`V3Lanes`] in functions compiled for x86-64-v3 (AVX2), found on this CPU at run time.
    X86V3,
}

/// The lane arithmetic of this process: [`LaneIsa::X86V3`] when the CPU has AVX2 (and FMA,
/// BMI and the rest of x86-64-v3), unless the environment variable `PLF_SIMD` is `portable`;
/// otherwise [`LaneIsa::Portable`]. Decided once.
pub fn lane_isa() -> LaneIsa {
    static ISA: std::sync::OnceLock<LaneIsa> = std::sync::OnceLock::new();
    *ISA.get_or_init(|| {
        let portable = std::env::var_os("PLF_SIMD").is_some_and(|v| v == "portable");
        #[cfg(target_arch = "x86_64")]
        if !portable && pulp::x86::V3::is_available() {
            return LaneIsa::X86V3;
        }
        let _ = portable;
        LaneIsa::Portable
    })
}

/// Runs `task` on the lanes of [`lane_isa`]: on x86-64-v3, as [`V3Lanes`] inside a function
/// compiled for it (the CPU's features detected at run time, so one build serves every x86-64
/// machine at its best); elsewhere on [`wide::f32x8`]. The results are the same bits either way.
#[inline(always)]
pub fn dispatch<T: LaneTask>(task: T) -> T::Output {
    dispatch_on(lane_isa(), task)
}

/// [`dispatch`] on lanes of `isa` (for tests and benchmarks that compare the kinds): portable
/// where `isa` is not available on this CPU.
#[inline(always)]
pub fn dispatch_on<T: LaneTask>(isa: LaneIsa, task: T) -> T::Output {
    #[cfg(target_arch = "x86_64")]
    if isa == LaneIsa::X86V3
        && let Some(simd) = pulp::x86::V3::try_new()
    {
        return simd.vectorize(
            #[inline(always)]
            || task.run_v3(simd),
        );
    }
    let _ = isa;
    task.run_wide()
}

/// Declares a backend's batch task, one per kind of kernel, and the field's method that runs
/// it: the struct `$name<'a, const K: T>` holding one range of
/// [`Reconstructor::reconstruct_range`](crate::Reconstructor::reconstruct_range) (`field`,
/// `cloud`, `eye`, `start`, `out`), [`LaneTask`] for it (running the struct's own
/// `run_on::<L>(isa)`, which the backend writes, on [`wide::f32x8`] and on [`V3Lanes`]), and
/// the field's private method `dispatch_batch(&self, isa, cloud, eye, start, out)`, which
/// works out the field's kind by `kind(field) = ...;` and runs that kind's task on lanes `isa`
/// by [`dispatch_on`]. The kinds are listed, the last after `else` taken for any other value:
/// each kind's kernel is compiled in a function of its own, its registers not shared with the
/// other kinds' code.
///
/// ```
/// use plf_core::glam::Vec3;
/// use plf_core::lanes::{Lane, lane_isa};
/// use plf_core::{PointCloud, Result};
///
/// /// A field of one colour everywhere, dimmed or not: two kinds of kernel.
/// struct Flat {
///     rgb: [f32; 3],
///     dim: bool,
/// }
///
/// plf_core::range_batch! {
///     /// One batch of a `Flat` field, dimmed when `DIM`.
///     struct Batch<const DIM: bool> for Flat;
///     kind(field) = field.dim;
///     kinds [false] else true;
/// }
///
/// impl<const DIM: bool> Batch<'_, DIM> {
///     fn run_on<L: Lane>(self, _isa: L::Isa) -> Result<()> {
///         let scale = if DIM { 0.5 } else { 1.0 };
///         let _ = (self.cloud, self.eye, self.start);
///         for c in self.out.iter_mut() {
///             *c = self.field.rgb.map(|v| v * scale);
///         }
///         Ok(())
///     }
/// }
///
/// let cloud = PointCloud::new(vec![Vec3::ZERO, Vec3::X], vec![Vec3::Z; 2])?;
/// let mut out = [[0.0; 3]; 2];
/// let field = Flat { rgb: [1.0, 0.5, 0.25], dim: true };
/// field.dispatch_batch(lane_isa(), &cloud, Vec3::ONE, 0, &mut out)?;
/// assert_eq!(out, [[0.5, 0.25, 0.125]; 2]);
/// # Ok::<(), plf_core::Error>(())
/// ```
#[macro_export]
macro_rules! range_batch {
    (
        $(#[$meta:meta])*
        struct $name:ident<const $k:ident: $kt:ty> for $field:ty;
        kind($f:ident) = $kind:expr;
        kinds [$($known:expr),* $(,)?] else $default:expr;
    ) => {
        $(#[$meta])*
        struct $name<'a, const $k: $kt> {
            field: &'a $field,
            cloud: &'a $crate::PointCloud,
            eye: $crate::glam::Vec3,
            start: usize,
            out: &'a mut [[f32; 3]],
        }

        impl<const $k: $kt> $crate::lanes::LaneTask for $name<'_, $k> {
            type Output = $crate::Result<()>;

            #[inline(always)]
            fn run_wide(self) -> $crate::Result<()> {
                self.run_on::<$crate::wide::f32x8>(())
            }

            #[cfg(target_arch = "x86_64")]
            #[inline(always)]
            fn run_v3(self, simd: $crate::pulp::x86::V3) -> $crate::Result<()> {
                self.run_on::<$crate::lanes::V3Lanes>(simd)
            }
        }

        impl $field {
            /// `reconstruct_range` on lanes `isa`, by the batch task of this field's kind.
            fn dispatch_batch(
                &self,
                isa: $crate::lanes::LaneIsa,
                cloud: &$crate::PointCloud,
                eye: $crate::glam::Vec3,
                start: usize,
                out: &mut [[f32; 3]],
            ) -> $crate::Result<()> {
                let $f = self;
                let kind: $kt = $kind;
                $(
                    if kind == $known {
                        return $crate::lanes::dispatch_on(
                            isa,
                            $name::<{ $known }> { field: self, cloud, eye, start, out },
                        );
                    }
                )*
                $crate::lanes::dispatch_on(
                    isa,
                    $name::<{ $default }> { field: self, cloud, eye, start, out },
                )
            }
        }
    };
}

/// Local view directions (unit, z >= 0, as [`crate::frame::view_direction`] returns) of the points of one
/// block, one lane per point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewLanes<L = f32x8> {
    /// Tangent coordinate.
    pub x: L,
    /// Bitangent coordinate.
    pub y: L,
    /// Normal coordinate.
    pub z: L,
}

impl ViewLanes {
    /// The local view directions of eight points (positions and unit normals, one per lane)
    /// toward `eye`: per lane exactly what the scalar path computes (direction to the eye, the
    /// point's frame, the horizon rule; the view along the normal when the eye is at the point).
    #[inline(always)]
    pub fn compute(positions: [Vec3; LANES], normals: [Vec3; LANES], eye: Vec3) -> Self {
        Self::compute_on((), positions, normals, eye)
    }
}

impl<L: Lane> ViewLanes<L> {
    /// Zero in every lane: a state for [`for_each_view_block_ahead_on`] to start from (its
    /// first stage overwrites it before any kernel reads it).
    #[inline(always)]
    pub fn zero(isa: L::Isa) -> Self {
        let zero = L::zero(isa);
        Self {
            x: zero,
            y: zero,
            z: zero,
        }
    }

    /// [`ViewLanes::compute`] on lanes `L`.
    #[inline(always)]
    pub fn compute_on(
        isa: L::Isa,
        positions: [Vec3; LANES],
        normals: [Vec3; LANES],
        eye: Vec3,
    ) -> Self {
        let [px, py, pz] = gather(isa, &positions);
        let e = |v: f32| L::splat(isa, v);
        Self::from_parts(
            [e(eye.x) - px, e(eye.y) - py, e(eye.z) - pz],
            gather(isa, &normals),
        )
    }

    /// As [`ViewLanes::compute`], from the unnormalised eye directions `eye - position` and the
    /// unit normals, as lanes.
    #[inline(always)]
    pub fn from_parts(d: [L; 3], n: [L; 3]) -> Self {
        RawViews::new(d, n).finish()
    }

    /// Lane `k` as a vector.
    ///
    /// # Panics
    /// When `k >= LANES`.
    #[inline]
    pub fn lane(&self, k: usize) -> Vec3 {
        Vec3::new(
            self.x.to_array()[k],
            self.y.to_array()[k],
            self.z.to_array()[k],
        )
    }
}

/// A block's local view directions before their normalisation: the first of its two steps
/// ([`RawViews::new`], then [`RawViews::finish`]), which the pairs driver takes a pair of
/// blocks apart, so that neither's chain of dependent operations outlasts what the core can
/// overlap with it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RawViews<L> {
    x: L,
    y: L,
    z: L,
    up: L,
    /// |(x, y, max(z, 0))|.
    len: L,
}

impl<L: Lane> RawViews<L> {
    /// From the unnormalised eye directions `eye - position` and the unit normals, as lanes.
    #[inline(always)]
    pub(crate) fn new([dx, dy, dz]: [L; 3], [nx, ny, nz]: [L; 3]) -> Self {
        let one = L::one(dx.isa());
        let zero = L::zero(dx.isa());
        // The unnormalised direction's local coordinates in the frame of Duff et al., times
        // 1 + |nz| (frame::scaled_local, the same operations), and the length of
        // (x, y, max(z, 0)) that `finish` divides them by under the horizon rule
        // (frame::view_direction), so that a block below the horizon takes the same square
        // root and division as one above it.
        let s = one.copysign(nz);
        let se = s + nz;
        let e = s * se;
        let w = nx * dx + ny * dy;
        let g = w + se * dz;
        let x = e * dx - nx * g;
        let y = s * (e * dy - ny * g);
        let z = e * (w + nz * dz);
        let up = z.simd_gt(zero).select(z, zero);
        let len = (x * x + y * y + up * up).sqrt();
        Self { x, y, z, up, len }
    }

    /// The normalised directions.
    #[inline(always)]
    pub(crate) fn finish(self) -> ViewLanes<L> {
        let Self { x, y, z, up, len } = self;
        let one = L::one(x.isa());
        let zero = L::zero(x.isa());
        let rcp = one / len;
        let valid = rcp.is_finite() & rcp.simd_gt(zero);
        let (vx, vy, vz) = (x * rcp, y * rcp, up * rcp);
        if valid.all() {
            return ViewLanes {
                x: vx,
                y: vy,
                z: vz,
            };
        }
        // No normalisation: straight down (rcp infinite, below the horizon) is +x, anything
        // else (the eye at the point, a length out of range) the view along the normal.
        let down = z.simd_lt(zero) & rcp.simd_gt(zero);
        ViewLanes {
            x: valid.select(vx, down.select(one, zero)),
            y: valid.select(vy, zero),
            z: valid.select(vz, down.select(zero, one)),
        }
    }
}

/// The x, y and z coordinates of eight vectors as three lane vectors.
#[inline(always)]
fn gather<L: Lane>(isa: L::Isa, v: &[Vec3; LANES]) -> [L; 3] {
    [
        L::new(isa, std::array::from_fn(|k| v[k].x)),
        L::new(isa, std::array::from_fn(|k| v[k].y)),
        L::new(isa, std::array::from_fn(|k| v[k].z)),
    ]
}

/// Eight bytes as eight floats (0 to 255), zero-extended in the vector unit (two unpacks and
/// a conversion, not eight scalar ones): the decoding of 8-bit codes in a lane kernel.
#[inline(always)]
pub fn byte_lanes(q: [u8; LANES]) -> f32x8 {
    let v = u64x2::new([u64::from_le_bytes(q), 0]);
    f32x8::from_i32x8(i32x8::from_i16x8(i16x8::from_u8x16_low(cast::<_, u8x16>(
        v,
    ))))
}

/// `m c` for a 3x3 matrix (rows) and a colour of lanes: the colour-space conversion of a block,
/// with the operations of `plf_color::apply3` per lane.
#[inline(always)]
pub fn mat3_lanes<L: Lane>(m: &[[f32; 3]; 3], c: [L; 3]) -> [L; 3] {
    let s = |v: f32| L::splat(c[0].isa(), v);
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
    kernel: K,
) -> Result<()>
where
    K: FnMut(usize, ViewLanes) -> [f32x8; 3],
{
    for_each_view_block_on((), cloud, n, eye, start, out, kernel)
}

/// [`for_each_view_block`] on lanes `L` (made with `isa`).
///
/// # Errors
/// As [`for_each_view_block`].
#[inline(always)]
pub fn for_each_view_block_on<L: Lane, K>(
    isa: L::Isa,
    cloud: &PointCloud,
    n: usize,
    eye: Vec3,
    start: usize,
    out: &mut [[f32; 3]],
    mut kernel: K,
) -> Result<()>
where
    K: FnMut(usize, ViewLanes<L>) -> [L; 3],
{
    crate::representation::check_range(cloud, n, eye, start, out.len())?;
    let end = start + out.len();
    let blocks = Blocks::new(isa, cloud, eye, start, end);
    let mut out = Outputs::new(out, start, &blocks);
    // One call of the kernel per block (it is inlined wherever it is called).
    for block in blocks.first..blocks.last {
        out.put(block, kernel(block, blocks.views(block)));
    }
    Ok(())
}

/// Blocks by which [`for_each_view_block_ahead`]'s first stage runs ahead of its second.
pub const AHEAD: usize = 2;

/// Like [`for_each_view_block`], in two stages [`AHEAD`] blocks apart, for kernels whose reads
/// depend on the view (a table lookup): `prepare(block, views)` runs for block `b + AHEAD` (it
/// works out what that block will read and [`prefetch`]es it) before `kernel(block, &prepared)`
/// runs for block `b`, so that the cache misses of later blocks overlap the arithmetic of
/// earlier ones. With `prepare` returning the views as they are, it overlaps a block's view
/// directions (a chain of square roots and divisions) with an earlier block's kernel, which
/// the processor's reorder window cannot reach across a long kernel on its own.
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
    prepare: P,
    kernel: K,
) -> Result<()>
where
    P: FnMut(usize, ViewLanes) -> S,
    K: FnMut(usize, &S) -> [f32x8; 3],
{
    let (mut prepare, mut kernel) = (prepare, kernel);
    two_stages::<AHEAD, true, f32x8, Option<S>, _, _>(
        (),
        cloud,
        n,
        eye,
        start,
        out,
        || None,
        |block, views: BlockViews<'_, f32x8>, slot: &mut Option<S>| {
            *slot = Some(prepare(block, views.get()));
        },
        |block, ready: &Option<S>| match ready {
            Some(ready) => kernel(block, ready),
            // (Never: the driver prepares every block before its kernel.)
            None => [f32x8::ZERO; 3],
        },
    )
}

/// [`for_each_view_block_ahead`] on lanes `L` (made with `isa`), its first stage writing each
/// block's state in place, `prepare(block, views, &mut state)`, into one of [`AHEAD`] states
/// that start as clones of `init` (a state returned would be moved into the driver's ring).
///
/// The blocks go two a step: the kernels of blocks b and b + 1, then the views of b + AHEAD
/// and b + AHEAD + 1 one after the other, so that the two blocks' chains of square roots and
/// divisions overlap each other (one chain at a time stalled the SH kernels, whose block and
/// chain together did not fit in the processor's reorder window). Those views are finished
/// (a division and the normalisation) from a first step taken a pair earlier (the local
/// coordinates and their length, to its square root), so that neither half of the chain
/// holds up the blocks after it: SH l = 2 q8 in cache 3.74 -> 3.48 ns a point (medians),
/// for 3.5 instructions a point more (BENCHMARKS.md, "The view chain in two steps"). Each
/// stage still runs once per block, in the order of the blocks.
///
/// # Errors
/// As [`for_each_view_block`].
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the driver's inputs and its two stages
pub fn for_each_view_block_ahead_on<L: Lane, S: Clone, P, K>(
    isa: L::Isa,
    cloud: &PointCloud,
    n: usize,
    eye: Vec3,
    start: usize,
    out: &mut [[f32; 3]],
    init: S,
    prepare: P,
    kernel: K,
) -> Result<()>
where
    P: FnMut(usize, ViewLanes<L>, &mut S),
    K: FnMut(usize, &S) -> [L; 3],
{
    let mut prepare = prepare;
    two_stages::<AHEAD, true, L, S, _, K>(
        isa,
        cloud,
        n,
        eye,
        start,
        out,
        || init.clone(),
        #[inline(always)]
        |block, views: BlockViews<'_, L>, state: &mut S| prepare(block, views.get(), state),
        kernel,
    )
}

/// The view directions of one block, worked out when [`BlockViews::get`] asks for them: the
/// first stage of [`for_each_view_block_ahead_by`] gets them so, and a kernel that needs only
/// some blocks' views (a field whose points there need only their mean) skips the others'.
#[derive(Clone, Copy)]
pub struct BlockViews<'a, L: Lane> {
    blocks: &'a Blocks<'a, L>,
    block: usize,
    /// Their first step, where a driver has taken it already.
    raw: Option<RawViews<L>>,
}

impl<L: Lane> BlockViews<'_, L> {
    /// The block's local view directions ([`ViewLanes`], as [`for_each_view_block`] hands a
    /// kernel).
    #[inline(always)]
    pub fn get(self) -> ViewLanes<L> {
        match self.raw {
            Some(raw) => raw.finish(),
            None => self.blocks.views(self.block),
        }
    }
}

/// [`for_each_view_block_ahead_on`] with its two stages `D` blocks apart instead of
/// [`AHEAD`] (at least 1): farther for a kernel whose first stage prefetches lines that come
/// from memory rather than from a cache, so that they arrive before the second stage reads
/// them. Its first stage gets a block's views as [`BlockViews`], to work out only if it needs
/// them, and writes the block's state in place, `prepare(block, views, &mut state)`, into
/// one of `D` states that start as clones of `init`: a state it returned would be moved into
/// the driver's ring (twice, for the SVD lookups' 200 bytes a block), and a state it writes
/// need not set what its kernel will not read. It goes one block a step (the SVD lookups,
/// which run on it, were slower two a step: `BENCHMARKS.md`).
///
/// # Errors
/// As [`for_each_view_block`].
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the driver's inputs and its two stages
pub fn for_each_view_block_ahead_by<const D: usize, L: Lane, S: Clone, P, K>(
    isa: L::Isa,
    cloud: &PointCloud,
    n: usize,
    eye: Vec3,
    start: usize,
    out: &mut [[f32; 3]],
    init: S,
    prepare: P,
    kernel: K,
) -> Result<()>
where
    P: FnMut(usize, BlockViews<'_, L>, &mut S),
    K: FnMut(usize, &S) -> [L; 3],
{
    two_stages::<D, false, L, S, P, K>(
        isa,
        cloud,
        n,
        eye,
        start,
        out,
        || init.clone(),
        prepare,
        kernel,
    )
}

/// The two-stage driver, `D` blocks apart, one block a step or (`PAIRS`) two: the kernels of
/// blocks b and b + 1, then the first stages of b + D and b + D + 1 one after the other, so
/// that two blocks' chains of square roots and divisions overlap each other, from their
/// views' first steps ([`RawViews`]) taken a pair before, and then the first steps of
/// b + D + 2 and b + D + 3. Each stage runs once per block, in the order of the blocks,
/// either way; the first writes its block's state in place into a ring of `D` states, each
/// made by `fresh` to start with, and every block's kernel reads the state its own first
/// stage wrote.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the driver's inputs and its two stages
fn two_stages<const D: usize, const PAIRS: bool, L: Lane, S, P, K>(
    isa: L::Isa,
    cloud: &PointCloud,
    n: usize,
    eye: Vec3,
    start: usize,
    out: &mut [[f32; 3]],
    fresh: impl Fn() -> S,
    mut prepare: P,
    mut kernel: K,
) -> Result<()>
where
    P: FnMut(usize, BlockViews<'_, L>, &mut S),
    K: FnMut(usize, &S) -> [L; 3],
{
    // (Two a step refill two slots of the ring at once, so they need two.)
    const {
        assert!(
            D >= if PAIRS { 2 } else { 1 },
            "the stages must be at least one block apart, two for pairs"
        )
    };
    crate::representation::check_range(cloud, n, eye, start, out.len())?;
    let end = start + out.len();
    let blocks = Blocks::new(isa, cloud, eye, start, end);
    let mut out = Outputs::new(out, start, &blocks);
    let (first, last) = (blocks.first, blocks.last);
    let mut ring: [S; D] = std::array::from_fn(|_| fresh());
    for (k, slot) in ring.iter_mut().enumerate() {
        if first + k < last {
            let block = first + k;
            prepare(block, blocks.lazy(block), slot);
        }
    }
    // (Pairs: the first steps of the views of the two blocks after the ring's.)
    let mut raw: [Option<RawViews<L>>; 2] = [None, None];
    if PAIRS {
        for (k, slot) in raw.iter_mut().enumerate() {
            if first + D + k < last {
                *slot = Some(blocks.raw(first + D + k));
            }
        }
    }
    for block in first..last {
        let at = (block - first) % D;
        // Read in place and then overwritten in place: no copy of a block's state into the
        // ring or out of it. (Every block of the range was prepared, D blocks before.)
        out.put(block, kernel(block, &ring[at]));
        if !PAIRS {
            if block + D < last {
                prepare(block + D, blocks.lazy(block + D), &mut ring[at]);
            }
        } else if (block - first) % 2 == 1 {
            // The second block of a pair: the first stages of the two blocks D on from the
            // pair, one after the other (with one copy of the kernel in the loop, not two),
            // from their views' first steps, taken a pair earlier; then those of the two blocks
            // after them.
            for b in [block - 1, block] {
                if b + D < last {
                    let mut views = blocks.lazy(b + D);
                    views.raw = raw[(b - first) % 2].take();
                    prepare(b + D, views, &mut ring[(b - first) % D]);
                }
            }
            for b in [block - 1, block] {
                if b + D + 2 < last {
                    raw[(b - first) % 2] = Some(blocks.raw(b + D + 2));
                }
            }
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

/// Blocks ahead of the one it computes by which a streaming kernel [`prefetch_run`]s its own
/// data (the fields' lane blocks): far enough that a block's cache misses overlap the arithmetic
/// of the blocks before it. The positions and normals need no help (two steady streams the
/// hardware's prefetcher follows; prefetching them measured slower).
pub const STREAM_AHEAD: usize = 4;

/// The longest run a streaming kernel prefetches per block ([`prefetch_short_run`]), bytes:
/// sixteen cache lines. A block's longer run streams at the pace of the hardware's
/// prefetcher, which software prefetches of its every line only slow: at a million points,
/// SH l = 4 f16 (1,200 bytes a block) took 8.9 to 9.1 ns a point without them and 10.1 to
/// 11.6 with them, where SH l = 2 f16 (432 bytes) took 4.6 to 4.8 with them and 5.6 to 5.8
/// without, and SH l = 4 q8 (576 bytes) 7.6 to 7.9 with them and 8.0 to 9.4 without
/// (BENCHMARKS.md, "Prefetches for runs of up to 1 KiB a block").
pub const PREFETCH_RUN_MAX_BYTES: usize = 1024;

/// [`prefetch_run`] for a run of at most [`PREFETCH_RUN_MAX_BYTES`]; nothing for a longer one.
#[inline(always)]
pub fn prefetch_short_run<T>(v: &[T], start: usize, len: usize) {
    if len * std::mem::size_of::<T>() <= PREFETCH_RUN_MAX_BYTES {
        prefetch_run(v, start, len);
    }
}

/// [`prefetch`] the cache lines of `v[start .. start + len]` from the one holding `v[start]`
/// on, one per 64 bytes, when the run lies wholly in `v` (nothing otherwise: the last runs of
/// a stream, whose lines the runs before it have partly brought in). The last line of a run
/// that does not start on a line may be left out: it is the first of the next run, which a
/// stream of consecutive runs (a kernel's blocks) prefetches a block later.
#[inline(always)]
pub fn prefetch_run<T>(v: &[T], start: usize, len: usize) {
    let step = (64 / std::mem::size_of::<T>().max(1)).max(1);
    // One bounds check for the run; within it, for a length the compiler knows, a few
    // prefetches in a row with none (a plain loop: an iterator adapter may be left as a call
    // in a large kernel).
    if let Some(run) = v.get(start..).and_then(|v| v.get(..len)) {
        let mut k = 0;
        while k < len {
            prefetch(&run[k]);
            k += step;
        }
    }
}

/// The blocks of a batch over points `start .. end`, and the views of each.
struct Blocks<'a, L: Lane> {
    isa: L::Isa,
    eye: Vec3,
    /// The eye's coordinates as lanes.
    eye_lanes: [L; 3],
    positions: &'a [Vec3],
    normals: &'a [Vec3],
    start: usize,
    end: usize,
    /// The blocks overlapping `start .. end`: `first .. last`.
    first: usize,
    last: usize,
    /// The first block whose eight points all lie in `start .. end`.
    lo: usize,
    /// The positions and normals of the whole blocks from `lo` on, 24 floats each.
    pos: &'a [[f32; 3 * LANES]],
    nrm: &'a [[f32; 3 * LANES]],
}

impl<'a, L: Lane> Blocks<'a, L> {
    /// The blocks of `start .. end` (`end` at most the cloud's length).
    #[inline(always)]
    fn new(isa: L::Isa, cloud: &'a PointCloud, eye: Vec3, start: usize, end: usize) -> Self {
        let (lo, hi) = (start.div_ceil(LANES), end / LANES);
        let hi = hi.max(lo);
        // (Empty when there is no whole block, `lo * LANES` then possibly past the cloud.)
        let whole = |v: &'a [Vec3]| {
            wide::bytemuck::cast_slice::<Vec3, f32>(v.get(lo * LANES..hi * LANES).unwrap_or(&[]))
                .as_chunks::<{ 3 * LANES }>()
                .0
        };
        let (positions, normals) = (cloud.positions(), cloud.normals());
        Self {
            isa,
            eye,
            eye_lanes: [
                L::splat(isa, eye.x),
                L::splat(isa, eye.y),
                L::splat(isa, eye.z),
            ],
            positions,
            normals,
            start,
            end,
            first: start / LANES,
            // (No block for an empty range, which may start inside one.)
            last: if end > start {
                block_count(end)
            } else {
                start / LANES
            },
            lo,
            pos: whole(positions),
            nrm: whole(normals),
        }
    }

    /// The views of a whole block from its positions and normals.
    #[inline(always)]
    fn views_of(&self, p: &[f32; 3 * LANES], q: &[f32; 3 * LANES]) -> RawViews<L> {
        let [px, py, pz] = L::from_xyz(self.isa, p);
        let [ex, ey, ez] = self.eye_lanes;
        RawViews::new([ex - px, ey - py, ez - pz], L::from_xyz(self.isa, q))
    }

    /// The views of block `block`: a whole block's from its chunks; a block at an end of the
    /// range from its points in range and, in the other lanes, a point below the eye with its
    /// normal toward it (their views look along the normal), gathered out of line.
    #[inline(always)]
    fn views(&self, block: usize) -> ViewLanes<L> {
        let at = block.wrapping_sub(self.lo);
        // (Each branch finishes its own: one merge of three vectors after them, not of five.)
        if let (Some(p), Some(q)) = (self.pos.get(at), self.nrm.get(at)) {
            return self.views_of(p, q).finish();
        }
        self.edge_views(block).finish()
    }

    /// The first step of [`Blocks::views`].
    #[inline(always)]
    fn raw(&self, block: usize) -> RawViews<L> {
        let at = block.wrapping_sub(self.lo);
        if let (Some(p), Some(q)) = (self.pos.get(at), self.nrm.get(at)) {
            return self.views_of(p, q);
        }
        self.edge_views(block)
    }

    /// The first step of the views of a block at an end of the range.
    #[inline(always)]
    fn edge_views(&self, block: usize) -> RawViews<L> {
        let (p, q) = edge_block(
            self.positions,
            self.normals,
            self.eye,
            self.start..self.end,
            block,
        );
        self.views_of(&p, &q)
    }

    /// The views of block `block`, to be worked out later.
    #[inline(always)]
    fn lazy(&'a self, block: usize) -> BlockViews<'a, L> {
        BlockViews {
            blocks: self,
            block,
            raw: None,
        }
    }
}

/// The positions and normals of block `block` as [`Blocks::views`] takes them at the ends of
/// a range.
#[cold]
#[inline(never)]
fn edge_block(
    positions: &[Vec3],
    normals: &[Vec3],
    eye: Vec3,
    range: std::ops::Range<usize>,
    block: usize,
) -> ([f32; 3 * LANES], [f32; 3 * LANES]) {
    let (mut p, mut q) = ([0.0; 3 * LANES], [0.0; 3 * LANES]);
    for k in 0..LANES {
        let i = block * LANES + k;
        let (pk, qk) = if range.contains(&i) {
            (positions[i], normals[i])
        } else {
            (eye - Vec3::Z, Vec3::Z)
        };
        p[3 * k..3 * k + 3].copy_from_slice(&pk.to_array());
        q[3 * k..3 * k + 3].copy_from_slice(&qk.to_array());
    }
    (p, q)
}

/// A batch's output `out[i]` = colour of point `start + i`, in three: the points before the
/// first whole block, the whole blocks as chunks of 24 floats, the points after them.
struct Outputs<'o> {
    head: &'o mut [[f32; 3]],
    whole: &'o mut [[f32; 3 * LANES]],
    tail: &'o mut [[f32; 3]],
    start: usize,
    tail_start: usize,
    lo: usize,
}

impl<'o> Outputs<'o> {
    #[inline(always)]
    fn new<L: Lane>(out: &'o mut [[f32; 3]], start: usize, blocks: &Blocks<'_, L>) -> Self {
        let end = start + out.len();
        let (lo, hi) = (blocks.lo, blocks.lo + blocks.pos.len());
        let split = |block: usize| (block * LANES).clamp(start, end) - start;
        let (head, rest) = out.split_at_mut(split(lo));
        let (whole, tail) = rest.split_at_mut(split(hi) - split(lo));
        let whole = wide::bytemuck::cast_slice_mut::<[f32; 3], f32>(whole)
            .as_chunks_mut::<{ 3 * LANES }>()
            .0;
        Self {
            head,
            whole,
            tail,
            start,
            tail_start: start + split(hi),
            lo,
        }
    }

    /// Store the colour lanes of block `block` (red, green, blue) where its points lie.
    #[inline(always)]
    fn put<L: Lane>(&mut self, block: usize, colour: [L; 3]) {
        if let Some(o) = self.whole.get_mut(block.wrapping_sub(self.lo)) {
            L::to_xyz(colour, o);
            return;
        }
        let mut c = [0.0; 3 * LANES];
        L::to_xyz(colour, &mut c);
        if block < self.lo {
            store(self.head, self.start, block, &c);
        } else {
            store(self.tail, self.tail_start, block, &c);
        }
    }
}

/// Store the colours `c` (eight, as x, y, z, ...) of block `block` that fall in `out` (which
/// starts at point `start`).
#[cold]
#[inline(never)]
fn store(out: &mut [[f32; 3]], start: usize, block: usize, c: &[f32; 3 * LANES]) {
    let base = block * LANES;
    let lo = start.max(base);
    let hi = (start + out.len()).min(base + LANES);
    for (i, slot) in (lo..hi).zip(&mut out[lo - start..hi - start]) {
        let k = 3 * (i - base);
        *slot = [c[k], c[k + 1], c[k + 2]];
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

    /// Every kind of lanes this CPU has against the scalar path.
    fn check(positions: [Vec3; LANES], normals: [Vec3; LANES], eye: Vec3) {
        check_on::<f32x8>((), positions, normals, eye);
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = pulp::x86::V3::try_new() {
            check_on::<V3Lanes>(simd, positions, normals, eye);
        }
    }

    fn check_on<L: Lane>(isa: L::Isa, positions: [Vec3; LANES], normals: [Vec3; LANES], eye: Vec3) {
        let v = ViewLanes::<L>::compute_on(isa, positions, normals, eye);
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
    fn prefetch_runs_anywhere_in_or_out_of_range_without_a_panic() {
        // (A prefetch changes no value, and `v` is borrowed shared: what can fail is a panic.)
        let v = [7u32; 100];
        for start in [0, 1, 50, 99, 100, 101, usize::MAX] {
            for len in [0, 1, 16, 17, 100, 101, usize::MAX] {
                prefetch_run(&v, start, len);
            }
        }
    }

    #[test]
    fn every_pair_of_4_bit_values_decodes_back_on_every_kind_of_lanes() {
        fn on<L: Lane>(isa: L::Isa) {
            // Every h and l in -7..=7: l from -7 to 0, then from 0 to 7.
            for (h, first) in (-7i8..=7).flat_map(|h| [(h, -7i8), (h, 0)]) {
                let l: [i8; LANES] = std::array::from_fn(|k| first + k as i8);
                let e = l.map(|l| 16 * h + l);
                assert_eq!(L::from_high_i4s(isa, e).to_array(), [f32::from(h); LANES]);
                assert_eq!(L::from_low_i4s(isa, e).to_array(), l.map(f32::from));
            }
        }
        on::<f32x8>(());
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = pulp::x86::V3::try_new() {
            on::<V3Lanes>(simd);
        }
    }

    #[test]
    fn transpose8_moves_lane_j_of_row_i_to_lane_i_of_row_j_on_every_kind_of_lanes() {
        fn on<L: Lane>(isa: L::Isa) {
            // Distinct bit patterns in every place, -0 and a NaN's payload among them: the
            // transpose moves bits, so every one must arrive unchanged.
            let bits = |i: usize, j: usize| 0x3f80_0000u32 + (i * LANES + j) as u32;
            let mut m = [[0.0f32; LANES]; LANES];
            for (i, row) in m.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = f32::from_bits(bits(i, j));
                }
            }
            m[2][5] = -0.0;
            m[6][1] = f32::from_bits(0x7fc0_1234);
            let rows = m.map(|r| L::new(isa, r));
            let t = L::transpose8(rows);
            for (j, row) in t.iter().enumerate() {
                let got = row.to_array().map(f32::to_bits);
                let want: [u32; LANES] = std::array::from_fn(|i| m[i][j].to_bits());
                assert_eq!(got, want, "row {j} of the transpose");
            }
            // Its own inverse.
            let back = L::transpose8(t).map(|r| r.to_array().map(f32::to_bits));
            assert_eq!(back, m.map(|r| r.map(f32::to_bits)));
        }
        on::<f32x8>(());
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = pulp::x86::V3::try_new() {
            on::<V3Lanes>(simd);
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
        // Every lane above its horizon, then one lane below it.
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
                #[allow(unused_mut)]
                let mut again = out.clone();
                #[cfg(target_arch = "x86_64")]
                if let Some(simd) = pulp::x86::V3::try_new() {
                    again.fill([f32::NAN; 3]);
                    for_each_view_block_on::<V3Lanes, _>(
                        simd,
                        &cloud,
                        n,
                        eye,
                        start,
                        &mut again,
                        |_, v| [v.x, v.y, v.z],
                    )
                    .unwrap();
                }
                assert_eq!(
                    out.iter()
                        .flatten()
                        .map(|v| v.to_bits())
                        .collect::<Vec<_>>(),
                    again
                        .iter()
                        .flatten()
                        .map(|v| v.to_bits())
                        .collect::<Vec<_>>(),
                    "range {start}..{}: the two kinds of lanes",
                    start + len
                );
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

    /// The two-stage driver at both distances the backends use, a block a step and two, and
    /// at the least distance (one block) a block a step, over every range of a cloud of 37
    /// points (odd and even counts of blocks, ranges starting and ending inside blocks): each
    /// block of the range prepared once and in order, each kernel handed its own block's
    /// state once and in order, and the outputs the one-stage driver's.
    #[test]
    fn the_two_stage_driver_hands_each_block_its_own_state_once_in_order() {
        fn run<const D: usize, const PAIRS: bool>(
            cloud: &PointCloud,
            eye: Vec3,
            start: usize,
            len: usize,
        ) {
            let n = cloud.len();
            let mut want = vec![[f32::NAN; 3]; len];
            for_each_view_block(cloud, n, eye, start, &mut want, |_, v| [v.x, v.y, v.z]).unwrap();
            let (mut prepared, mut computed) = (Vec::new(), Vec::new());
            let mut out = vec![[f32::NAN; 3]; len];
            two_stages::<D, PAIRS, f32x8, _, _, _>(
                (),
                cloud,
                n,
                eye,
                start,
                &mut out,
                || (usize::MAX, ViewLanes::zero(())),
                |b, views: BlockViews<'_, f32x8>, state: &mut (usize, ViewLanes)| {
                    prepared.push(b);
                    *state = (b, views.get());
                },
                |b, (own, v): &(usize, ViewLanes)| {
                    assert_eq!(*own, b, "block {b} given block {own}'s state (D = {D})");
                    computed.push(b);
                    [v.x, v.y, v.z]
                },
            )
            .unwrap();
            // The blocks the range overlaps (none for an empty one).
            let blocks: Vec<usize> = (start / LANES..block_count(start + len))
                .filter(|_| len > 0)
                .collect();
            let range = format!("range {start}..{} (D = {D}, pairs {PAIRS})", start + len);
            assert_eq!(prepared, blocks, "{range}: the blocks prepared");
            assert_eq!(computed, blocks, "{range}: the blocks computed");
            let bits = |v: &[[f32; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&out), bits(&want), "{range}: the outputs");
        }
        fn for_both<const D: usize>(cloud: &PointCloud, eye: Vec3, start: usize, len: usize) {
            run::<D, false>(cloud, eye, start, len);
            run::<D, true>(cloud, eye, start, len);
        }
        let n = 37;
        let positions = (0..n)
            .map(|p| {
                Vec3::new(
                    (p as f32 * 0.7).cos(),
                    (p as f32 * 0.7).sin(),
                    0.1 * p as f32,
                )
            })
            .collect();
        let normals = (0..n)
            .map(|p| {
                unit(Vec3::new(
                    (p as f32 * 1.3).sin(),
                    0.5,
                    (p as f32 * 1.3).cos(),
                ))
            })
            .collect();
        let cloud = PointCloud::new(positions, normals).unwrap();
        let eye = Vec3::new(3.0, 2.0, 1.0);
        for start in 0..n {
            for len in 0..=n - start {
                run::<1, false>(&cloud, eye, start, len);
                for_both::<AHEAD>(&cloud, eye, start, len);
                for_both::<4>(&cloud, eye, start, len);
            }
        }
    }

    /// The integer operations of the paired SH kernel against their definitions per lane, on
    /// every kind of lanes: rounding ties to even (halves of both signs), the conversion back
    /// where it rounds (above 2^24), wrapping sums, the 16-bit pairs, and the pair products at
    /// the extremes of the weights and of the codes.
    #[test]
    fn integer_lane_operations_match_their_definitions_on_every_kind_of_lanes() {
        fn on<L: Lane>(isa: L::Isa) {
            let ints = |v: L| v.to_array().map(|x| x.to_bits().cast_signed());
            let of_ints =
                |i: [i32; LANES]| L::new(isa, i.map(|i| f32::from_bits(i.cast_unsigned())));
            let values = [
                [-2.5, -1.5, -0.5, 0.5, 1.5, 2.5, -0.0, 3.49],
                [
                    27_749.5, -27_750.5, 32_767.4, -32_768.6, 1e9, -1e9, 0.0, 7.0e-3,
                ],
            ];
            for v in values {
                assert_eq!(
                    ints(L::new(isa, v).round_to_i32_bits()),
                    v.map(|x: f32| x.round_ties_even() as i32),
                    "{v:?}"
                );
            }
            let big = [
                16_777_217,
                -16_777_219,
                33_554_435,
                i32::MAX,
                i32::MIN,
                -1,
                0,
                5,
            ];
            assert_eq!(
                of_ints(big).i32_bits_to_f32().to_array().map(f32::to_bits),
                big.map(|i| (i as f32).to_bits())
            );
            let a = [i32::MAX, -7, 1 << 20, -(1 << 24), 3, 0, -1, 12_345];
            assert_eq!(
                ints(of_ints(big).add_i32(of_ints(a))),
                std::array::from_fn(|k| big[k].wrapping_add(a[k]))
            );
            let lo = [-32_768, 32_767, -1, 0, 27_750, -27_750, 65_535 + 9, 1];
            let hi = [32_767, -32_768, 0, -1, -3, 4, 2, -65_536 - 2];
            let w = L::i16_pairs(of_ints(lo), of_ints(hi));
            assert_eq!(
                ints(w),
                std::array::from_fn(|k| {
                    ((lo[k].cast_unsigned() & 0xffff) | (hi[k].cast_unsigned() << 16)).cast_signed()
                })
            );
            let q: [i8; 2 * LANES] = std::array::from_fn(|i| match i % 4 {
                0 => -128,
                1 => 127,
                2 => -(i as i8),
                _ => i as i8 * 5,
            });
            let want: [i32; LANES] = std::array::from_fn(|k| {
                let (w0, w1) = (i32::from(lo[k] as i16), i32::from(hi[k] as i16));
                w0 * i32::from(q[2 * k]) + w1 * i32::from(q[2 * k + 1])
            });
            assert_eq!(ints(w.madd_i8_pairs(q)), want);
        }
        on::<f32x8>(());
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = pulp::x86::V3::try_new() {
            on::<V3Lanes>(simd);
        }
    }

    /// The decodings of stored codes, every kind of lanes against the scalar reading, over
    /// every value a lane can hold; and the three-way sum on every kind.
    #[test]
    fn code_decodings_and_sums_agree_on_every_kind_of_lanes() {
        fn on<L: Lane>(isa: L::Isa) {
            for base in (0..=u16::MAX).step_by(LANES) {
                let q: [u16; LANES] = std::array::from_fn(|k| base + k as u16);
                let bits = |v: L| v.to_array().map(f32::to_bits);
                assert_eq!(
                    bits(L::from_u16s(isa, q)),
                    q.map(|q| f32::from(q).to_bits())
                );
                // Half floats: every bit pattern, the same operations on every kind of lanes.
                let want = q.map(|h| f16_scalar(h).to_bits());
                assert_eq!(bits(L::from_f16s(isa, q)), want, "f16 from {base:#x}");
                let b: [u8; LANES] =
                    std::array::from_fn(|k| (base as u8).wrapping_add(k as u8 * 31));
                assert_eq!(
                    bits(L::from_bytes(isa, b)),
                    b.map(|b| f32::from(b).to_bits())
                );
                let r = b.map(u8::cast_signed);
                assert_eq!(
                    bits(L::from_i8s(isa, r)),
                    r.map(|r| f32::from(r).to_bits()),
                    "signed bytes {r:?}"
                );
                // Pairs 16 h + l: the low four bits in two's complement, and (e + 8) >> 4.
                let low = |e: i8| f32::from(((e.cast_unsigned() & 15).cast_signed() ^ 8) - 8);
                let high = |e: i8| f32::from((i16::from(e) + 8) >> 4);
                assert_eq!(
                    bits(L::from_low_i4s(isa, r)),
                    r.map(|e| low(e).to_bits()),
                    "low halves of {r:?}"
                );
                assert_eq!(
                    bits(L::from_high_i4s(isa, r)),
                    r.map(|e| high(e).to_bits()),
                    "high halves of {r:?}"
                );
            }
            // Three sums, of values whose sum depends on the order of the additions.
            let v: [L; 3] = std::array::from_fn(|c| {
                L::new(
                    isa,
                    std::array::from_fn(|k| (1.0 + k as f32 * 0.37).powi(7 * (c as i32 + 1))),
                )
            });
            let tree =
                |v: [f32; LANES]| ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]));
            assert_eq!(
                L::sum_lanes3(v).map(f32::to_bits),
                v.map(|v| tree(v.to_array()).to_bits())
            );
            // (Which another order would not give: the values are a test of the order.)
            let along = |v: [f32; LANES]| v.iter().fold(0.0f32, |s, &x| s + x);
            assert_ne!(
                v.map(|v| along(v.to_array()).to_bits()),
                v.map(|v| tree(v.to_array()).to_bits())
            );
        }
        on::<f32x8>(());
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = pulp::x86::V3::try_new() {
            on::<V3Lanes>(simd);
        }
    }
    /// The half floats read without their factor, times values scaled by it, give the half
    /// floats' own products bit for bit: for every finite half float (subnormals too), against
    /// values from the smallest normal float to 2^16, of either sign, on every kind of lanes.
    #[test]
    fn scaled_down_half_floats_times_scaled_values_are_the_half_floats_products() {
        fn on<L: Lane>(isa: L::Isa) {
            let values = [
                f32::MIN_POSITIVE,
                1.0e-30,
                1.0e-7,
                0.282_094_8,
                -0.488_602_5,
                1.0,
                -std::f32::consts::PI,
                1234.567,
                65535.99,
                0.0,
                -0.0,
            ];
            for base in (0..=u16::MAX).step_by(LANES) {
                let h: [u16; LANES] = std::array::from_fn(|k| base + k as u16);
                if h.iter().any(|&h| h & 0x7c00 == 0x7c00) {
                    continue; // infinities and NaNs: no field holds them
                }
                let small = L::from_f16s_scaled_down(isa, h);
                for &y in &values {
                    let got = (small * L::splat(isa, y * F16_SCALE)).to_array();
                    for (k, &h) in h.iter().enumerate() {
                        let want = f16_scalar(h) * y;
                        assert_eq!(got[k].to_bits(), want.to_bits(), "0x{h:04x} times {y}");
                    }
                }
            }
        }
        on::<f32x8>(());
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = pulp::x86::V3::try_new() {
            on::<V3Lanes>(simd);
        }
    }
}
