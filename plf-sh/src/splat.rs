//! Any field as Gaussian-splatting splats (SH degree <= 3, display values), so that 3DGS viewers
//! show the view-dependent colour (CONVENTIONS 8). Every Gaussian-splatting viewer
//! treats SH colour as display values: an SH field of order <= 3 in display values converts
//! exactly ([`to_splats`]); any other field (linear light, a higher order, SVD) is first
//! refitted to degree-3 SH in display values from its own reconstruction ([`refit_display_sh3`]).
//!
//! Per point: the coefficients are converted to RGB, rotated from the local frame to world axes
//! ([`crate::ShRotation`], exact), then to the 3DGS convention: their real basis carries
//! (-1)^m, their direction points from the camera to the point, their colour is 0.5 + sum; so
//! c' = (-1)^(l+m) c, f_dc = c'_0 - 0.5 / C0, and f_rest is channel-major (R for coefficients 1 to
//! 15, then G, then B), zero-padded to degree 3.

use std::any::Any;

use plf_color::{ColorEncoding, ColorSpace};
use plf_core::glam::{Quat, Vec3};
use plf_core::{
    Error, LocalFrame, PointCloud, Reconstructor, Representation, Result, SampleSetBuilder,
};

use crate::{ShField, ShFit, ShFitter, ShParams, ShRotation, sh_count};

/// The zeroth 3DGS SH constant, 1 / (2 sqrt(pi)).
pub const C0: f64 = 0.282_094_791_773_878_14;

/// One exported Gaussian.
#[derive(Debug, Clone, PartialEq)]
pub struct Splat {
    /// Position.
    pub position: Vec3,
    /// Normal.
    pub normal: Vec3,
    /// f_dc_0..2.
    pub f_dc: [f32; 3],
    /// f_rest_0..44, channel-major.
    pub f_rest: [f32; 45],
    /// Opacity (logit).
    pub opacity: f32,
    /// Log scales (standard deviations): [`to_splats`] gives every Gaussian half the cloud's
    /// typical spacing ([`plf_core::point_spacing`]) along the tangent plane and a twentieth
    /// across it; `plf-eval export` sizes each from its own point's neighbourhood instead.
    pub scale: [f32; 3],
    /// Rotation quaternion (w, x, y, z).
    pub rot: [f32; 4],
}

/// Convert an SH field (order <= 3) to Gaussians.
///
/// # Errors
/// [`Error::InvalidParameter`] `order` when the field's order exceeds 3 (the 3DGS format's
/// limit).
pub fn to_splats(field: &ShField, points: &PointCloud) -> Result<Vec<Splat>> {
    let order = field.max_order();
    if order > 3 {
        return Err(Error::InvalidParameter {
            name: "order",
            reason: format!("3DGS stores SH degree <= 3; this field has order {order}"),
        });
    }
    let rot = ShRotation::new(3);
    let nc = sh_count(3);
    let space = field.plan().space();
    let m = space.to_rgb_matrix();
    let spacing = points.spacing();
    let mut out = Vec::with_capacity(points.len());
    for p in 0..points.len() {
        // Plan space, zero-padded to order 3, then RGB.
        let mut plan = [[0.0f64; 16]; 3];
        for (c, row) in plan.iter_mut().enumerate() {
            for (i, v) in field.point_channel(p, c).iter().enumerate() {
                row[i] = f64::from(*v);
            }
        }
        let rgb: Vec<Vec<f64>> = (0..3)
            .map(|r| {
                (0..nc)
                    .map(|i| (0..3).map(|c| f64::from(m[r][c]) * plan[c][i]).sum())
                    .collect()
            })
            .collect();
        let frame = LocalFrame::from_unit_normal(points.normals()[p]);
        let to_local = |d: [f64; 3]| {
            let t = frame.t.as_dvec3();
            let b = frame.b.as_dvec3();
            let n = frame.n.as_dvec3();
            let v = plf_core::glam::DVec3::from_array(d);
            [v.dot(t), v.dot(b), v.dot(n)]
        };
        let world: Vec<Vec<f64>> = rgb.iter().map(|c| rot.rotate(c, to_local)).collect();
        let conv = |i: usize| {
            let l = (i as f64).sqrt() as usize;
            let mm = i as i64 - (l * l + l) as i64;
            if (l as i64 + mm).rem_euclid(2) == 0 {
                1.0
            } else {
                -1.0
            }
        };
        let mut f_rest = [0.0f32; 45];
        for (c, w) in world.iter().enumerate() {
            for i in 1..nc {
                f_rest[c * 15 + i - 1] = (conv(i) * w[i]) as f32;
            }
        }
        let f_dc = [0, 1, 2].map(|c| (world[c][0] - 0.5 / C0) as f32);
        let n = points.normals()[p];
        let q = Quat::from_rotation_arc(Vec3::Z, n);
        out.push(Splat {
            position: points.positions()[p],
            normal: n,
            f_dc,
            f_rest,
            opacity: 8.0,
            scale: [
                (0.5 * spacing).ln(),
                (0.5 * spacing).ln(),
                (0.05 * spacing).ln(),
            ],
            rot: [q.w, q.x, q.y, q.z],
        });
    }
    Ok(out)
}

/// Local directions at which a field is read back for the refit: a Fibonacci set over the
/// upper hemisphere (z from 1 down to about 0.004), the same for every point.
pub const REFIT_DIRECTIONS: usize = 256;

/// Points refitted at a time (memory holds one chunk's read-back samples).
const REFIT_CHUNK: usize = 16_384;

/// How [`export_3dgs`] produced its Gaussians.
#[derive(Debug, Clone, PartialEq)]
pub enum ExportMethod {
    /// The field's own coefficients, converted exactly.
    Exact,
    /// Refitted to degree-3 SH in display values from the field's reconstruction.
    Refitted {
        /// Why the field could not convert exactly.
        reason: String,
        /// RMS difference (display values) between the refit and the field at the read-back
        /// directions.
        rms: f64,
    },
}

/// The degree-3 SH field in display values that best fits `field`'s reconstruction, read back
/// at [`REFIT_DIRECTIONS`] upper-hemisphere directions per point and converted to display
/// values, fitted by the SH sample fit (its prior keeps the unseen lower hemisphere bounded).
/// Returns the field and the RMS refit error in display values.
///
/// # Errors
/// The error of a reconstruction or of the fit, naming the point.
pub fn refit_display_sh3(
    repr: &dyn Representation,
    cloud: &PointCloud,
    encoding: ColorEncoding,
) -> Result<(ShField, f64)> {
    let dirs: Vec<Vec3> = (0..REFIT_DIRECTIONS)
        .map(|i| {
            let z = 1.0 - (i as f32 + 0.5) / REFIT_DIRECTIONS as f32;
            let a = i as f32 * std::f32::consts::PI * (3.0 - 5.0f32.sqrt());
            let r = (1.0 - z * z).max(0.0).sqrt();
            Vec3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect();
    let read_back = |range: std::ops::Range<usize>| -> Result<plf_core::SampleSet> {
        let mut b = SampleSetBuilder::new();
        for p in range {
            let frame = cloud.frame(p);
            b.push_point(cloud.positions()[p], cloud.normals()[p]);
            for d in &dirs {
                let w = frame.to_world(*d);
                let c = repr.reconstruct_direction(cloud, p, w)?;
                b.push_sample(w, encoding.to_display(c));
            }
        }
        b.build()
    };
    let mut p = ShParams::paper(3, 642, ColorSpace::Rgb);
    p.fit = ShFit::samples();
    let fitter = ShFitter::new(p.check()?)?;
    let n = cloud.len();
    let chunks = (0..n.div_ceil(REFIT_CHUNK))
        .map(|k| read_back(k * REFIT_CHUNK..((k + 1) * REFIT_CHUNK).min(n)));
    let (sh, _, _) = plf_core::encode_chunks(chunks, &fitter, &|_| {})?;
    // The refit's error at the read-back directions, on a subset of points.
    let (mut se, mut count) = (0.0f64, 0usize);
    for p in (0..n).step_by((n / 2000).max(1)) {
        let frame = cloud.frame(p);
        for d in dirs.iter().step_by(4) {
            let w = frame.to_world(*d);
            let want = encoding.to_display(repr.reconstruct_direction(cloud, p, w)?);
            let got = sh.reconstruct_direction(cloud, p, w)?;
            for (g, t) in got.iter().zip(want) {
                se += (f64::from(*g) - f64::from(t)).powi(2);
                count += 1;
            }
        }
    }
    let rms = if count == 0 {
        0.0
    } else {
        (se / count as f64).sqrt()
    };
    Ok((sh, rms))
}

/// Export any field as Gaussians in display values: exactly when it is an SH field of order
/// <= 3 in display values, else through [`refit_display_sh3`]; says which.
///
/// # Errors
/// The conversion's or the refit's error.
pub fn export_3dgs(
    repr: &dyn Representation,
    points: &PointCloud,
    encoding: ColorEncoding,
) -> Result<(Vec<Splat>, ExportMethod)> {
    let any: &dyn Any = repr;
    let sh = any.downcast_ref::<ShField>();
    if let Some(sh) = sh.filter(|sh| sh.max_order() <= 3 && encoding == ColorEncoding::Display) {
        return Ok((to_splats(sh, points)?, ExportMethod::Exact));
    }
    let reason = match sh {
        Some(sh) if sh.max_order() > 3 => format!(
            "an SH field of order {} (3DGS stores degree <= 3)",
            sh.max_order()
        ),
        Some(_) => format!("an SH field in {encoding} values (3DGS colours are display values)"),
        None => format!("a `{}` field in {encoding} values", repr.kind()),
    };
    let (sh, rms) = refit_display_sh3(repr, points, encoding)?;
    Ok((
        to_splats(&sh, points)?,
        ExportMethod::Refitted { reason, rms },
    ))
}

/// The 3DGS colour of a splat toward a world view direction `dir` (camera to point), from the
/// published constants of the Gaussian-splatting reference implementation, evaluated in `f64`
/// on the exported `f32` values (so that it serves as a reference).
pub fn gaussian_splatting_colour(s: &Splat, dir: Vec3) -> [f32; 3] {
    const C1: f64 = 0.488_602_511_902_919_9;
    const C2: [f64; 5] = [
        1.092_548_430_592_079_2,
        -1.092_548_430_592_079_2,
        0.315_391_565_252_520_05,
        -1.092_548_430_592_079_2,
        0.546_274_215_296_039_6,
    ];
    const C3: [f64; 7] = [
        -0.590_043_589_926_643_5,
        2.890_611_442_640_554,
        -0.457_045_799_464_465_8,
        0.373_176_332_590_115_4,
        -0.457_045_799_464_465_8,
        1.445_305_721_320_277,
        -0.590_043_589_926_643_5,
    ];
    let d = dir.as_dvec3().normalize();
    let (x, y, z) = (d.x, d.y, d.z);
    let (xx, yy, zz, xy, yz, xz) = (x * x, y * y, z * z, x * y, y * z, x * z);
    let mut out = [0.0f32; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let sh = |i: usize| {
            f64::from(if i == 0 {
                s.f_dc[c]
            } else {
                s.f_rest[c * 15 + i - 1]
            })
        };
        let mut r = C0 * sh(0);
        r += -C1 * y * sh(1) + C1 * z * sh(2) - C1 * x * sh(3);
        r += C2[0] * xy * sh(4)
            + C2[1] * yz * sh(5)
            + C2[2] * (2.0 * zz - xx - yy) * sh(6)
            + C2[3] * xz * sh(7)
            + C2[4] * (xx - yy) * sh(8);
        r += C3[0] * y * (3.0 * xx - yy) * sh(9)
            + C3[1] * xy * z * sh(10)
            + C3[2] * y * (4.0 * zz - xx - yy) * sh(11)
            + C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy) * sh(12)
            + C3[4] * x * (4.0 * zz - xx - yy) * sh(13)
            + C3[5] * z * (xx - yy) * sh(14)
            + C3[6] * x * (xx - 3.0 * yy) * sh(15);
        *o = (r + 0.5) as f32;
    }
    out
}
