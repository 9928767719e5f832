//! Writing a simulated scene as a capture dataset in the NeRF-synthetic layout (CONVENTIONS 9):
//! `points.ply`, `mesh.ply` where there is one, `transforms_{train,test}.json` and 8-bit sRGB
//! RGBA PNG images rendered by casting a ray per pixel and shading with the scene's radiance.

use std::io::Write;
use std::path::Path;

use image::{ImageEncoder, RgbaImage};
use plf_io::capture::{FrameJson, Transforms};
use plf_io::ply::{PlyData, PlyEncoding, write_ply};
use plf_io::{IoError, write_atomically};
use rayon::prelude::*;

use crate::scene::{Camera, Occluder, Scene};

/// Where a simulated colour becomes an image value: the sRGB encoding of the linear radiance
/// (clamped to [0, 1]), rounded to 8 bits. [`crate::simulate`] applies the same encoding,
/// without the rounding, when a scene is encoded directly in display values.
pub fn radiance_to_u8(c: f32) -> u8 {
    plf_color::display_to_u8(plf_color::linear_to_srgb(c))
}

/// Render one camera's image: per pixel, the first hit of the ray through its centre, shaded by
/// [`Scene::radiance`]; background pixels have alpha 0.
pub fn render_truth(scene: &Scene, cam: &Camera) -> RgbaImage {
    let (w, h) = (cam.width, cam.height);
    let far = 4.0 * (cam.position.length() + 2.0);
    let mut img = RgbaImage::new(w, h);
    for (y, row) in img.rows_mut().enumerate() {
        for (x, px) in row.enumerate() {
            let dir = cam.ray(x as f32 + 0.5, y as f32 + 0.5);
            let Some(hit) = scene.occluder.first_hit(cam.position, dir, far) else {
                continue;
            };
            let p = cam.position + dir * hit.t;
            let (n, geo) = match (&scene.occluder, &scene.mesh, hit.face) {
                (Occluder::Sphere { center, .. }, _, _) => {
                    let n = (p - *center).normalize();
                    (n, n)
                }
                (_, Some(mesh), Some(f)) => {
                    let n = mesh.normal_at(f, p);
                    let g = mesh.face_normal(f);
                    (n, if g.dot(n) < 0.0 { -g } else { g })
                }
                _ => (-dir, -dir),
            };
            let c = scene.radiance(p, n, geo, -dir);
            px.0 = [
                radiance_to_u8(c[0]),
                radiance_to_u8(c[1]),
                radiance_to_u8(c[2]),
                255,
            ];
        }
    }
    img
}

/// Write an RGBA image as PNG, atomically (an existing FIFO or device at `path` is refused).
///
/// # Errors
/// [`IoError`] naming the file.
pub fn write_png(path: &Path, img: &RgbaImage) -> Result<(), IoError> {
    write_atomically(path, |w: &mut dyn Write| {
        image::codecs::png::PngEncoder::new(w)
            .write_image(
                img.as_raw(),
                img.width(),
                img.height(),
                image::ExtendedColorType::Rgba8,
            )
            .map_err(|e| IoError::format(path, e.to_string()))
    })
}

/// Write one split's images and transforms file into `dir`; returns the files written,
/// relative to `dir`.
fn write_split(
    scene: &Scene,
    dir: &Path,
    split: &str,
    cams: &[Camera],
) -> Result<Vec<String>, IoError> {
    let sub = dir.join(split);
    std::fs::create_dir_all(&sub).map_err(|e| IoError::io(&sub, e))?;
    cams.par_iter().enumerate().try_for_each(|(i, cam)| {
        let img = render_truth(scene, cam);
        write_png(&sub.join(format!("r_{i:03}.png")), &img)
    })?;
    let t = Transforms {
        camera_angle_x: Some(scene.file.cameras.fov_deg.to_radians()),
        fl_x: None,
        fl_y: None,
        cx: None,
        cy: None,
        w: None,
        h: None,
        frames: (0..cams.len())
            .map(|i| FrameJson {
                file_path: format!("./{split}/r_{i:03}"),
                transform_matrix: cams[i].transform_matrix(),
            })
            .collect(),
    };
    let name = format!("transforms_{split}.json");
    let path = dir.join(&name);
    write_atomically(&path, |w: &mut dyn Write| {
        serde_json::to_writer_pretty(&mut *w, &t).map_err(|e| IoError::format(&path, e.to_string()))
    })?;
    let mut files: Vec<String> = (0..cams.len())
        .map(|i| format!("{split}/r_{i:03}.png"))
        .collect();
    files.push(name);
    Ok(files)
}

/// Write the scene as a dataset folder, as a unit: every file goes into a temporary folder
/// beside `dir`, a manifest (`plf-manifest.json`, every file with its size and CRC-32) is
/// written last, and the folder then takes `dir`'s place ([`plf_io::manifest::write_folder_as_unit`]).
/// A killed run leaves no half-written dataset that capture would accept.
///
/// # Errors
/// [`IoError`] naming the file that could not be written, or [`IoError::Output`] when `dir`
/// exists and is not an empty folder or a dataset this program wrote.
pub fn write_dataset(scene: &Scene, dir: &Path) -> Result<(), IoError> {
    plf_io::manifest::write_folder_as_unit(dir, |tmp| {
        let points = PlyData {
            positions: scene.positions.clone(),
            normals: Some(scene.normals.clone()),
            faces: Vec::new(),
        };
        write_ply(
            &tmp.join("points.ply"),
            &points,
            PlyEncoding::BinaryLittleEndian,
        )?;
        let mut files = vec!["points.ply".to_owned()];
        if let Some(m) = &scene.mesh {
            let mesh = PlyData {
                positions: m.vertices.clone(),
                normals: Some(m.normals.clone()),
                faces: m.faces.clone(),
            };
            write_ply(
                &tmp.join("mesh.ply"),
                &mesh,
                PlyEncoding::BinaryLittleEndian,
            )?;
            files.push("mesh.ply".into());
        }
        files.extend(write_split(scene, tmp, "train", &scene.cameras)?);
        files.extend(write_split(scene, tmp, "test", &scene.test_cameras)?);
        Ok(files)
    })
}
