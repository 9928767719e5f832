//! Local frames (t, b, n) built from a normal, and the tangent-plane projection.

use glam::Vec3;

use crate::{Error, Result};

/// An orthonormal, right-handed frame (t, b, n) at a point, built from its unit normal n.
///
/// The construction is the branchless one of Duff et al., "Building an Orthonormal Basis,
/// Revisited" (JCGT 6(1), 2017), which is exact to rounding for every normal including
/// (0, 0, -1), and deterministic: the same normal always gives the same frame, bit for bit, so
/// frames are never stored (CONVENTIONS 1).
///
/// Local coordinates of a direction d are x = d.t, y = d.b, z = d.n; the tangent-plane
/// position is (u, v) = (x, y).
///
/// *See also* [`LocalFrame::try_new`] for a checked constructor that normalises its input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    /// First tangent, t.
    pub t: Vec3,
    /// Second tangent, b = n x t.
    pub b: Vec3,
    /// Unit normal, n.
    pub n: Vec3,
}

impl LocalFrame {
    /// Frame of a normal that is already unit length (not checked; see [`LocalFrame::try_new`]).
    ///
    /// The sign of `n.z` is taken with `copysign`, so `-0.0` counts as negative; both choices are
    /// exact, and the rule makes the function branchless and deterministic.
    #[inline]
    pub fn from_unit_normal(n: Vec3) -> Self {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let c = n.x * n.y * a;
        let t = Vec3::new(1.0 + sign * n.x * n.x * a, sign * c, -sign * n.x);
        let b = Vec3::new(c, sign + n.y * n.y * a, -n.y);
        Self { t, b, n }
    }

    /// Frame of a normal of any non-zero finite length, normalised first.
    ///
    /// # Errors
    /// [`Error::InvalidNormal`] naming `point` when the normal is zero, too short to normalise,
    /// or not finite.
    pub fn try_new(point: usize, normal: Vec3) -> Result<Self> {
        let n = unit_normal(point, normal)?;
        Ok(Self::from_unit_normal(n))
    }

    /// Local coordinates (x, y, z) = (d.t, d.b, d.n) of a world direction.
    #[inline]
    pub fn to_local(&self, d: Vec3) -> Vec3 {
        Vec3::new(d.dot(self.t), d.dot(self.b), d.dot(self.n))
    }

    /// World direction of local coordinates (x, y, z).
    #[inline]
    pub fn to_world(&self, local: Vec3) -> Vec3 {
        self.t * local.x + self.b * local.y + self.n * local.z
    }
}

/// The normalised normal of `point`, or [`Error::InvalidNormal`].
///
/// # Errors
/// When the normal is zero, has a length that does not normalise to a finite unit vector, or
/// has a NaN or infinite component.
///
/// A normal that is already unit length to rounding (|n|^2 within 4 eps of 1) is returned as it
/// is, so that normalising is idempotent: a cloud written to a file and read back has bit-identical
/// normals, frames and reconstructions.
pub fn unit_normal(point: usize, normal: Vec3) -> Result<Vec3> {
    let len2 = normal.length_squared();
    if normal.is_finite() && (len2 - 1.0).abs() <= 4.0 * f32::EPSILON {
        return Ok(normal);
    }
    normal.try_normalize().ok_or(Error::InvalidNormal {
        point,
        normal: normal.to_array(),
    })
}

/// The unit local view direction used for reconstruction (CONVENTIONS 2) of a local direction
/// `local` of any length, always with z >= 0.
///
/// Above the horizon (z > 0) it is `local` normalised; its tangent-plane position is
/// (u, v) = (x, y). At or below the horizon it is the horizon point in the same azimuth,
/// (x, y, 0) / |(x, y)|; for the one direction with no azimuth (straight down, x = y = 0) it is
/// (1, 0, 0), the t axis on the horizon. A zero input (the eye exactly at the point) gives
/// (0, 0, 1), the view along the normal. The result's (x, y) lies in the closed unit disk.
///
/// Both cases are one normalisation of (x, y, max(z, 0)), as glam's `try_normalize` does it
/// (`r = 1 / sqrt(x x + y y + z z)`, then each coordinate times `r`): one square root and one
/// division, the arithmetic the batch lanes do ([`crate::lanes::ViewLanes`]), so that a
/// direction below the horizon costs no more than one above it. A direction whose squared
/// length overflows (longer than about 1.8e19), underflows to zero (shorter than about 4e-23)
/// or is not finite has no normalisation: it counts as zero, except that a direction below the
/// horizon whose (x, y) has no length still gives (1, 0, 0).
#[inline]
pub fn view_direction(local: Vec3) -> Vec3 {
    let z = if local.z > 0.0 { local.z } else { 0.0 };
    let rcp = 1.0 / (local.x * local.x + local.y * local.y + z * z).sqrt();
    if rcp.is_finite() && rcp > 0.0 {
        Vec3::new(local.x * rcp, local.y * rcp, z * rcp)
    } else if rcp > 0.0 && local.z < 0.0 {
        // rcp is infinite: no azimuth, below the horizon.
        Vec3::X
    } else {
        Vec3::Z
    }
}

/// Unit direction from `position` toward `eye`, with the eye-at-the-point case defined.
///
/// Returns the normalised `eye - position`, or `None` when the eye is exactly at the point (or so
/// close that the difference does not normalise); callers then use the view along the normal.
#[inline]
pub fn direction_to_eye(position: Vec3, eye: Vec3) -> Option<Vec3> {
    (eye - position).try_normalize()
}

/// The local coordinates (d.t, d.b, d.n) of a world direction `d` in the frame of the unit
/// `normal` ([`LocalFrame::from_unit_normal`]), times 1 + |n.z| (a factor from 1 to 2): the
/// frame's coordinates without the frame's one division, for a caller that normalises them
/// next, as [`local_view`] does (a positive factor changes neither the direction nor which
/// side of the horizon it lies on).
///
/// With s the sign of n.z, e = 1 + |n.z| = s (s + n.z) and w = n.x d.x + n.y d.y, the frame's
/// a = -1 / (s + n.z) is -s / e, and its coordinates work out to
/// e x = e d.x - n.x g, e y = s (e d.y - n.y g), e z = e (w + n.z d.z), where
/// g = w + (s + n.z) d.z: nineteen operations and no division, where building the frame and
/// taking three dot products takes twenty-eight and one (the division's latency, in a batch's
/// chain of a square root and a division after it, measured 0.1 ns a point of SH l = 2 q8 in
/// cache: BENCHMARKS.md, "The view chain in two steps").
#[inline]
pub fn scaled_local(normal: Vec3, d: Vec3) -> Vec3 {
    let (nx, ny, nz) = (normal.x, normal.y, normal.z);
    let s = 1.0f32.copysign(nz);
    // The frame's sign + n.z, and its magnitude 1 + |n.z| (a product by +-1: exact).
    let se = s + nz;
    let e = s * se;
    let w = nx * d.x + ny * d.y;
    let g = w + se * d.z;
    Vec3::new(e * d.x - nx * g, s * (e * d.y - ny * g), e * (w + nz * d.z))
}

/// The local view direction of a point at `position` with unit `normal` seen from `eye`:
/// `eye - position` in the point's frame ([`scaled_local`], unnormalised and scaled by a
/// positive factor), under the horizon rule and normalised there ([`view_direction`]); the
/// view along the normal when the eye is at the point. The one definition every
/// reconstruction path uses (the batch driver, the lane kernels' reference). As the scale is
/// 1 to 2, a direction counts as too long or too short to normalise from about half the
/// lengths [`view_direction`] states.
#[inline]
pub fn local_view(position: Vec3, normal: Vec3, eye: Vec3) -> Vec3 {
    view_direction(scaled_local(normal, eye - position))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn check_frame(f: &LocalFrame) {
        let tol = 8.0 * f32::EPSILON;
        assert!((f.t.length() - 1.0).abs() < tol, "{f:?}");
        assert!((f.b.length() - 1.0).abs() < tol, "{f:?}");
        assert!(f.t.dot(f.b).abs() < tol, "{f:?}");
        assert!(f.t.dot(f.n).abs() < tol, "{f:?}");
        assert!(f.b.dot(f.n).abs() < tol, "{f:?}");
        // Right-handed: t x b = n.
        assert!((f.t.cross(f.b) - f.n).length() < tol, "{f:?}");
    }

    /// A unit vector from z in [-1, 1] and an angle: valid by construction, so shrinking stays valid.
    fn unit_vector() -> impl Strategy<Value = Vec3> {
        (-1.0f64..=1.0, 0.0f64..std::f64::consts::TAU).prop_map(|(z, phi)| {
            let r = (1.0 - z * z).max(0.0).sqrt();
            Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32).normalize()
        })
    }

    proptest! {
        #[test]
        fn frame_is_orthonormal_and_right_handed(n in unit_vector()) {
            check_frame(&LocalFrame::from_unit_normal(n));
        }

        #[test]
        fn frame_is_deterministic(n in unit_vector()) {
            let a = LocalFrame::from_unit_normal(n);
            let b = LocalFrame::from_unit_normal(n);
            prop_assert_eq!(a.t.to_array().map(f32::to_bits), b.t.to_array().map(f32::to_bits));
            prop_assert_eq!(a.b.to_array().map(f32::to_bits), b.b.to_array().map(f32::to_bits));
        }

        /// The coordinates without the frame's division are the frame's, times 1 + |n.z|, to
        /// rounding (a few operations' worth of epsilon of |d|), and the view directions of
        /// the two agree to rounding (relative to the length normalised).
        #[test]
        fn scaled_local_is_the_frames_coordinates_times_one_plus_abs_nz(
            n in unit_vector(),
            d in unit_vector(),
            len in 1e-3f32..1e3,
        ) {
            let d = d * len;
            let f = LocalFrame::from_unit_normal(n);
            let want = f.to_local(d) * (1.0 + n.z.abs());
            let got = scaled_local(n, d);
            let tol = 16.0 * f32::EPSILON * d.length();
            prop_assert!((got - want).abs().max_element() <= tol, "{got} against {want}");
            // The normalised directions' rounding grows as the length normalised shrinks
            // against |d| (a view near straight down, whose horizon point is (x, y) / |(x, y)|).
            let l = f.to_local(d);
            let kept = Vec3::new(l.x, l.y, l.z.max(0.0)).length();
            let (a, b) = (view_direction(got), view_direction(l));
            let tol = 32.0 * f32::EPSILON * d.length() / kept;
            prop_assert!((a - b).abs().max_element() <= tol, "{a} against {b}");
        }

        #[test]
        fn local_world_round_trip(n in unit_vector(), d in unit_vector()) {
            let f = LocalFrame::from_unit_normal(n);
            let back = f.to_world(f.to_local(d));
            prop_assert!((back - d).length() < 16.0 * f32::EPSILON);
        }
    }

    #[test]
    fn frame_of_south_pole_and_hair_away() {
        for n in [
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.0, 0.0, -0.0),
            Vec3::new(1e-7, 0.0, -1.0).normalize(),
            Vec3::new(0.0, -1e-7, -1.0).normalize(),
            Vec3::new(3e-4, 2e-4, -1.0).normalize(),
            Vec3::new(1e-20, 1e-20, -1.0).normalize(),
            Vec3::X,
            Vec3::NEG_Y,
        ] {
            if n.z == 0.0 && n.x == 0.0 && n.y == 0.0 {
                continue;
            }
            check_frame(&LocalFrame::from_unit_normal(n));
        }
    }

    #[test]
    fn frame_matches_duff_and_glam() {
        // glam implements the same construction; the two must agree, so the binding rule of
        // CONVENTIONS 1 is pinned against an independent implementation.
        for n in [
            Vec3::new(0.3, -0.4, 0.866).normalize(),
            Vec3::new(-0.2, 0.1, -0.97).normalize(),
        ] {
            let f = LocalFrame::from_unit_normal(n);
            let (t, b) = n.any_orthonormal_pair();
            assert!((f.t - t).length() < 4.0 * f32::EPSILON);
            assert!((f.b - b).length() < 4.0 * f32::EPSILON);
        }
        let up = LocalFrame::from_unit_normal(Vec3::Z);
        assert_eq!((up.t, up.b), (Vec3::X, Vec3::Y));
    }

    #[test]
    fn zero_or_non_finite_normal_is_an_error_naming_the_point() {
        for bad in [
            Vec3::ZERO,
            Vec3::new(f32::NAN, 0.0, 1.0),
            Vec3::new(0.0, f32::INFINITY, 0.0),
        ] {
            let err = LocalFrame::try_new(17, bad).unwrap_err();
            assert!(
                matches!(err, Error::InvalidNormal { point: 17, .. }),
                "{err}"
            );
            assert!(err.to_string().contains("point 17"));
        }
        let ok = LocalFrame::try_new(0, Vec3::new(0.0, 0.0, 5.0)).unwrap();
        assert_eq!(ok.n, Vec3::Z);
    }

    proptest! {
        #[test]
        fn normalising_is_idempotent(n in unit_vector(), scale in 0.01f32..100.0) {
            let once = unit_normal(0, n * scale).unwrap();
            prop_assert_eq!(unit_normal(0, once).unwrap(), once);
        }
    }

    #[test]
    fn eye_exactly_at_the_point_views_along_the_normal() {
        assert!(direction_to_eye(Vec3::ONE, Vec3::ONE).is_none());
        assert_eq!(view_direction(Vec3::ZERO), Vec3::Z);
    }

    #[test]
    fn below_horizon_reconstruction_uses_the_horizon_point() {
        assert_eq!(view_direction(Vec3::new(0.6, 0.0, -0.8)), Vec3::X);
        assert_eq!(view_direction(Vec3::new(0.0, -0.3, -0.95)), Vec3::NEG_Y);
        assert_eq!(view_direction(Vec3::new(0.0, 0.0, -1.0)), Vec3::X);
        let d = view_direction(Vec3::new(0.6, 0.8, 0.0));
        assert!((d - Vec3::new(0.6, 0.8, 0.0)).length() < 1e-6);
        let up = Vec3::new(0.1, 0.2, 0.97);
        assert_eq!(view_direction(up), up.normalize());
        // Any length: the same directions, and below the horizon the same horizon point.
        assert_eq!(view_direction(Vec3::new(0.0, -3.0, -9.5)), Vec3::NEG_Y);
        assert_eq!(view_direction(Vec3::new(0.0, 0.0, -1e-30)), Vec3::X);
        let far = view_direction(Vec3::new(6.0, 8.0, -2.0));
        assert!((far - Vec3::new(0.6, 0.8, 0.0)).length() < 1e-6);
    }
}
