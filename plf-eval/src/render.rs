//! A CPU point renderer with the paper's pipeline (section 4.3): visibility splatting into a
//! depth buffer at an epsilon offset, blending of the splats within epsilon of the visible
//! surface, and normalisation by the accumulated weights.

use image::RgbaImage;
use plf_core::PointCloud;
use plf_core::glam::Vec3;
use rayon::prelude::*;
use rstar::RTree;

use crate::scene::{Camera, Scene};
use crate::simulate::SIMULATION_ENCODING;

/// Neighbours whose distance sizes a point's splat ([`SplatParams::for_cloud`]).
pub const SPLAT_NEIGHBOURS: usize = 6;

/// A splat's radius over the distance to its [`SPLAT_NEIGHBOURS`]-th nearest neighbour.
pub const SPLAT_RADIUS_SCALE: f32 = 0.7;

/// Splat sizes and blending depth.
#[derive(Debug, Clone, PartialEq)]
pub struct SplatParams {
    /// Splat radius of each point, world units.
    pub radii: Vec<f32>,
    /// Depth offset of the visibility pass and blending range, world units.
    pub epsilon: f32,
}

impl SplatParams {
    /// Each point's radius from its own neighbourhood: [`SPLAT_RADIUS_SCALE`] times the distance
    /// to its [`SPLAT_NEIGHBOURS`]-th nearest neighbour, kept within 1/4 and 4 times the cloud's
    /// typical spacing ([`PointCloud::spacing`]). Points sampled at random (by area, as captures
    /// sample a mesh) leave gaps a single radius shows as holes, or closes only by blurring the
    /// dense parts; a radius from the local spacing covers both. Epsilon is 1.5 typical
    /// spacings.
    pub fn for_cloud(cloud: &PointCloud) -> Self {
        let spacing = cloud.spacing();
        let radii = local_spacings(cloud.positions(), SPLAT_NEIGHBOURS)
            .into_iter()
            .map(|d| (SPLAT_RADIUS_SCALE * d).clamp(0.25 * spacing, 4.0 * spacing))
            .collect();
        Self {
            radii,
            epsilon: 1.5 * spacing,
        }
    }
}

/// The distance from each point to its `k`-th nearest other point (`k` >= 1; an R*-tree's
/// nearest neighbours, in parallel), or `f32::INFINITY` for a point with fewer than `k`
/// others. A point repeated counts once per copy, so a copy's distance to the other is 0.
pub fn local_spacings(positions: &[Vec3], k: usize) -> Vec<f32> {
    let tree = RTree::bulk_load(positions.iter().map(|p| p.to_array()).collect());
    positions
        .par_iter()
        .map(|p| {
            tree.nearest_neighbor_iter_with_distance_2(p.to_array())
                .nth(k)
                .map_or(f32::INFINITY, |(_, d2)| d2.sqrt())
        })
        .collect()
}

/// Render `colours` (display values, one per point; blended in display values, as splatting
/// renderers blend) of a point cloud from a camera. Background
/// pixels have alpha 0. Only points facing the camera are drawn, each as a disc of its radius
/// in `params` ([`SplatParams::for_cloud`]).
///
/// # Panics
/// When `colours` or `params.radii` has fewer entries than the cloud has points.
pub fn render_points(
    cloud: &PointCloud,
    colours: &[[f32; 3]],
    cam: &Camera,
    params: &SplatParams,
) -> RgbaImage {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let f = cam.focal();
    let mut depth = vec![f32::INFINITY; w * h];
    let splat = |k: usize, visit: &mut dyn FnMut(usize, f32, f32)| {
        let p = cloud.positions()[k];
        let Some((x, y)) = cam.project(p) else { return };
        let d = (p - cam.position).dot(cam.forward);
        let r = (f * params.radii[k] / d).max(0.5);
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
        splat(k, &mut |px, d, _| {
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
        splat(k, &mut |px, d, q| {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Points at random on the square [-1, 1]^2 of the plane z = 0, facing +Z (splitmix64).
    fn random_square(n: usize) -> PointCloud {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        let positions = (0..n).map(|_| Vec3::new(next(), next(), 0.0)).collect();
        PointCloud::new(positions, vec![Vec3::Z; n]).unwrap()
    }

    /// Share of the pixels within the projection of [-0.8, 0.8]^2 that a render covers.
    fn inner_coverage(cloud: &PointCloud, params: &SplatParams) -> f64 {
        let cam = Camera::look_at(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, 0.8, 160, 160);
        let img = render_points(cloud, &vec![[0.5; 3]; cloud.len()], &cam, params);
        let (a, b) = (
            cam.project(Vec3::new(-0.8, -0.8, 0.0)).unwrap(),
            cam.project(Vec3::new(0.8, 0.8, 0.0)).unwrap(),
        );
        let (x0, x1) = (a.0.min(b.0).ceil() as u32, a.0.max(b.0).floor() as u32);
        let (y0, y1) = (a.1.min(b.1).ceil() as u32, a.1.max(b.1).floor() as u32);
        let (mut all, mut covered) = (0u32, 0u32);
        for y in y0..y1 {
            for x in x0..x1 {
                all += 1;
                covered += u32::from(img.get_pixel(x, y).0[3] == 255);
            }
        }
        f64::from(covered) / f64::from(all)
    }

    #[test]
    fn local_spacings_of_a_square_grid_are_its_neighbour_distances() {
        let h = 0.1f32;
        let positions: Vec<Vec3> = (0..100)
            .map(|i| Vec3::new((i % 10) as f32 * h, (i / 10) as f32 * h, 0.0))
            .collect();
        let (d4, d6) = (local_spacings(&positions, 4), local_spacings(&positions, 6));
        // An interior point has 4 neighbours at h and 4 at h sqrt(2).
        for i in (0..100).filter(|i| (1..9).contains(&(i % 10)) && (1..9).contains(&(i / 10))) {
            assert!(
                (d4[i] - h).abs() <= 4.0 * f32::EPSILON,
                "point {i}: {}",
                d4[i]
            );
            let diag = h * std::f32::consts::SQRT_2;
            assert!(
                (d6[i] - diag).abs() <= 4.0 * f32::EPSILON,
                "point {i}: {}",
                d6[i]
            );
        }
    }

    #[test]
    fn a_cloud_smaller_than_the_neighbourhood_gets_finite_splats() {
        let positions = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
        assert!(
            local_spacings(&positions, 6)
                .iter()
                .all(|d| d.is_infinite())
        );
        let cloud = PointCloud::new(positions, vec![Vec3::Z; 3]).unwrap();
        let params = SplatParams::for_cloud(&cloud);
        let spacing = cloud.spacing();
        assert!(
            params.radii.iter().all(|r| *r == 4.0 * spacing),
            "{params:?}"
        );
    }

    #[test]
    fn points_at_random_render_without_holes() {
        let cloud = random_square(4000);
        let params = SplatParams::for_cloud(&cloud);
        let local = inner_coverage(&cloud, &params);
        // One radius for every point, at the same mean radius, leaves the random gaps open.
        let mean = params.radii.iter().sum::<f32>() / params.radii.len() as f32;
        let one = SplatParams {
            radii: vec![mean; cloud.len()],
            ..params
        };
        let single = inner_coverage(&cloud, &one);
        eprintln!("covered: local radii {local:.4}, one radius {single:.4}");
        // Measured: 0.981 against 0.944 (a fixed pseudo-random set, so the same on every run).
        assert!(local >= 0.975, "local radii cover {local}");
        assert!(
            1.0 - local <= 0.5 * (1.0 - single),
            "holes: {} with local radii against {} with one",
            1.0 - local,
            1.0 - single
        );
    }
}
