//! The Gaussian-splatting PLY writer for the splats of [`crate::backends::gaussian_splatting`].

use std::io::Write;
use std::path::Path;

use plf_core::PointCloud;
use plf_io::{IoError, write_atomically};

use crate::backends::gaussian_splatting::Splat;

/// A Gaussian's standard deviation along the tangent plane over its point's splat radius
/// ([`crate::render::SplatParams::for_cloud`]); across it, a tenth of that.
pub const SIGMA_OVER_RADIUS: f32 = 0.6;

/// Size each Gaussian from its own point's neighbourhood, as the CPU renderer sizes its discs:
/// standard deviations [`SIGMA_OVER_RADIUS`] times the point's splat radius along the tangent
/// plane and a tenth of that across it (log scales, as 3DGS stores them). A single size from
/// the cloud's bounding box leaves the gaps of points sampled at random open.
///
/// # Panics
/// When `splats` and `cloud` differ in length.
pub fn size_splats(splats: &mut [Splat], cloud: &PointCloud) {
    assert_eq!(
        splats.len(),
        cloud.len(),
        "size_splats: one splat per point"
    );
    let radii = crate::render::SplatParams::for_cloud(cloud).radii;
    for (s, r) in splats.iter_mut().zip(radii) {
        let sigma = SIGMA_OVER_RADIUS * r;
        s.scale = [sigma.ln(), sigma.ln(), (0.1 * sigma).ln()];
    }
}

/// Write splats as a binary little-endian Gaussian-splatting PLY, atomically.
///
/// # Errors
/// [`IoError`] naming the file.
pub fn write_splats(path: &Path, splats: &[Splat]) -> Result<(), IoError> {
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\n",
        splats.len()
    );
    let mut names: Vec<String> = ["x", "y", "z", "nx", "ny", "nz"]
        .iter()
        .map(|s| (*s).to_owned())
        .collect();
    names.extend((0..3).map(|i| format!("f_dc_{i}")));
    names.extend((0..45).map(|i| format!("f_rest_{i}")));
    names.push("opacity".into());
    names.extend((0..3).map(|i| format!("scale_{i}")));
    names.extend((0..4).map(|i| format!("rot_{i}")));
    for n in &names {
        header.push_str(&format!("property float {n}\n"));
    }
    header.push_str("end_header\n");
    let mut bytes = header.into_bytes();
    for s in splats {
        let vals = s
            .position
            .to_array()
            .into_iter()
            .chain(s.normal.to_array())
            .chain(s.f_dc)
            .chain(s.f_rest)
            .chain([s.opacity])
            .chain(s.scale)
            .chain(s.rot);
        for v in vals {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    write_atomically(path, |w: &mut dyn Write| {
        w.write_all(&bytes).map_err(|e| IoError::io(path, e))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use plf_core::glam::Vec3;

    #[test]
    fn each_gaussian_is_sized_from_its_points_neighbourhood() {
        // A row of points whose gaps double: each Gaussian follows its own.
        let positions: Vec<Vec3> = (0..12)
            .map(|i| Vec3::new(0.01 * (2f32.powf(i as f32 / 2.0)), 0.0, 0.0))
            .collect();
        let cloud = PointCloud::new(positions, vec![Vec3::Z; 12]).unwrap();
        let splat = Splat {
            position: Vec3::ZERO,
            normal: Vec3::Z,
            f_dc: [0.0; 3],
            f_rest: [0.0; 45],
            opacity: 8.0,
            scale: [0.0; 3],
            rot: [1.0, 0.0, 0.0, 0.0],
        };
        let mut splats = vec![splat; 12];
        size_splats(&mut splats, &cloud);
        let radii = crate::render::SplatParams::for_cloud(&cloud).radii;
        for (s, r) in splats.iter().zip(&radii) {
            let sigma = SIGMA_OVER_RADIUS * r;
            assert_eq!(s.scale, [sigma.ln(), sigma.ln(), (0.1 * sigma).ln()]);
        }
        assert!(splats[11].scale[0] > splats[0].scale[0], "{splats:?}");
    }
}
