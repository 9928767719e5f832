//! A CPU point renderer with the paper's pipeline (section 4.3): visibility splatting into a
//! depth buffer at an epsilon offset, blending of the splats within epsilon of the visible
//! surface, and normalisation by the accumulated weights.

use image::RgbaImage;
use plf_core::PointCloud;
use plf_core::glam::Vec3;

use crate::scene::{Camera, Scene};
use crate::simulate::SIMULATION_ENCODING;

/// Splat size and blending depth, relative to the point spacing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplatParams {
    /// Splat radius in world units.
    pub radius: f32,
    /// Depth offset of the visibility pass and blending range, world units.
    pub epsilon: f32,
}

impl SplatParams {
    /// Radius from the cloud's spacing (bounding-box diagonal over sqrt(points)), epsilon twice
    /// the radius.
    pub fn for_cloud(cloud: &PointCloud) -> Self {
        let spacing = cloud.spacing();
        Self {
            radius: 0.75 * spacing,
            epsilon: 1.5 * spacing,
        }
    }
}

/// Render `colours` (display values, one per point; blended in display values, as splatting
/// renderers blend) of a point cloud from a camera. Background
/// pixels have alpha 0. Only points facing the camera are drawn.
pub fn render_points(
    cloud: &PointCloud,
    colours: &[[f32; 3]],
    cam: &Camera,
    params: SplatParams,
) -> RgbaImage {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let f = cam.focal();
    let mut depth = vec![f32::INFINITY; w * h];
    let splat = |p: Vec3, visit: &mut dyn FnMut(usize, f32, f32)| {
        let Some((x, y)) = cam.project(p) else { return };
        let d = (p - cam.position).dot(cam.forward);
        let r = (f * params.radius / d).max(0.5);
        let (x0, x1) = (
            (x - r).floor().max(0.0) as usize,
            ((x + r).ceil().max(0.0) as usize).min(w),
        );
        let (y0, y1) = (
            (y - r).floor().max(0.0) as usize,
            ((y + r).ceil().max(0.0) as usize).min(h),
        );
        for j in y0..y1 {
            for i in x0..x1 {
                let (dx, dy) = ((i as f32 + 0.5 - x) / r, (j as f32 + 0.5 - y) / r);
                let q = dx * dx + dy * dy;
                if q <= 1.0 {
                    visit(j * w + i, d, q);
                }
            }
        }
    };
    let facing = |k: usize| cloud.normals()[k].dot(cam.position - cloud.positions()[k]) > 0.0;
    // 1. Visibility splatting at an epsilon offset.
    for k in (0..cloud.len()).filter(|&k| facing(k)) {
        splat(cloud.positions()[k], &mut |px, d, _| {
            let z = d + params.epsilon;
            if z < depth[px] {
                depth[px] = z;
            }
        });
    }
    // 2. Blending of the splats that pass the depth test, with a Gaussian weight.
    let mut acc = vec![[0.0f32; 4]; w * h];
    for k in (0..cloud.len()).filter(|&k| facing(k)) {
        let c = colours[k];
        splat(cloud.positions()[k], &mut |px, d, q| {
            if d <= depth[px] {
                let wgt = (-2.0 * q).exp();
                let a = &mut acc[px];
                a[0] += wgt * c[0];
                a[1] += wgt * c[1];
                a[2] += wgt * c[2];
                a[3] += wgt;
            }
        });
    }
    // 3. Normalisation.
    let mut img = RgbaImage::new(cam.width, cam.height);
    for (px, a) in img.pixels_mut().zip(&acc) {
        if a[3] > 0.0 {
            let s = |v: f32| plf_color::display_to_u8(v / a[3]);
            px.0 = [s(a[0]), s(a[1]), s(a[2]), 255];
        }
    }
    img
}

/// Per-pixel error image: |a - b| of display values over the union of foregrounds, amplified by
/// `gain`, as grey; returns it with the PSNR (display values, peak 1) over the pixels both
/// cover.
pub fn error_image(a: &RgbaImage, b: &RgbaImage, gain: f32) -> (RgbaImage, f64) {
    let disp = plf_color::display_from_u8;
    let mut out = RgbaImage::new(a.width(), a.height());
    let (mut se, mut n) = (0.0f64, 0u64);
    for ((pa, pb), po) in a.pixels().zip(b.pixels()).zip(out.pixels_mut()) {
        if pa.0[3] < 128 && pb.0[3] < 128 {
            continue;
        }
        let e = (0..3)
            .map(|k| (disp(pa.0[k]) - disp(pb.0[k])).abs())
            .fold(0.0f32, f32::max);
        if pa.0[3] >= 128 && pb.0[3] >= 128 {
            for k in 0..3 {
                let d = f64::from(disp(pa.0[k]) - disp(pb.0[k]));
                se += d * d;
            }
            n += 3;
        }
        let g = (255.0 * (e * gain).min(1.0)) as u8;
        po.0 = [g, g, g, 255];
    }
    (out, crate::metrics::psnr_from_mse(se / n.max(1) as f64))
}

/// Exact colours of every point toward an eye, from the scene's radiance function, as display
/// values (for images).
pub fn truth_colours(scene: &Scene, eye: Vec3) -> Vec<[f32; 3]> {
    (0..scene.len())
        .map(|p| {
            let v = (eye - scene.positions[p]).normalize_or_zero();
            SIMULATION_ENCODING.to_display(scene.radiance(
                scene.positions[p],
                scene.normals[p],
                scene.offset_normals[p],
                v,
            ))
        })
        .collect()
}
