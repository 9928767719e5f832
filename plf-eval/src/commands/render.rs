//! `plf-eval render`.

use std::path::{Path, PathBuf};

use crate::backends::registry;
use crate::error::{Context, Error, Result};
use crate::metrics::{ImageScore, image_table};
use crate::output::{into_display, save_image};
use crate::render::{SplatParams, render_points};
use crate::scene::Camera;

/// Render a field with the CPU point renderer (visibility splatting, blending within epsilon,
/// normalisation) for every camera of a transforms file; one PNG per frame, named after the
/// frame's file_path. When a frame's photograph is beside the transforms file (a dataset's
/// split) and has the rendered size, the render is scored against it and a table of PSNR and
/// SSIM is printed.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The .plf file.
    pub field: PathBuf,
    /// A transforms_*.json (camera_angle_x and frames of camera-to-world matrices).
    #[arg(long)]
    pub cameras: PathBuf,
    /// Image size, WxH.
    #[arg(long, default_value = "256x256")]
    pub size: String,
    /// Output folder.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// `WxH`, each 1..=8192.
///
/// # Errors
/// A usage error naming the value.
pub fn parse_size(size: &str) -> Result<(u32, u32)> {
    size.split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .filter(|&(w, h)| w > 0 && h > 0 && w <= 8192 && h <= 8192)
        .ok_or_else(|| Error::usage(format!("--size `{size}`: expected WxH, each 1..=8192")))
}

/// Run it.
///
/// # Errors
/// The field's, the transforms file's, the size's or the output's error.
pub fn run(a: Args) -> Result<()> {
    let (w, h) = parse_size(&a.size)?;
    let (field, cameras, out) = (&a.field, &a.cameras, &a.output);
    // The same validation as capture: frames, intrinsics, finite non-degenerate poses.
    let t = plf_io::capture::Transforms::read(cameras)?;
    let dir = cameras.parent().unwrap_or(Path::new("."));
    // The photographs a render is scored against are inputs too: never overwritten.
    let photos: Vec<Option<PathBuf>> = t
        .frames
        .iter()
        .map(|fr| {
            plf_io::manifest::stays_inside(Path::new(&fr.file_path))
                .then(|| plf_io::capture::find_image(dir, &fr.file_path))
        })
        .collect();
    let mut inputs = vec![field.clone(), cameras.clone()];
    inputs.extend(photos.iter().flatten().cloned());
    plf_io::files::check_output_dir(out, &inputs)?;
    let f = plf_io::read_field(field, &registry())?;
    let fov = t.fov_x(t.w.unwrap_or(w)).ok_or_else(|| {
        Error::input(format!(
            "{}: neither fl_x nor camera_angle_x",
            cameras.display()
        ))
    })?;
    std::fs::create_dir_all(out).io_at(out.display())?;
    let params = SplatParams::for_cloud(&f.points);
    let mut colours = vec![[0.0f32; 3]; f.points.len()];
    let mut scores = Vec::new();
    for (fr, photo) in t.frames.iter().zip(&photos) {
        let cam = Camera::from_transform(fr.transform_matrix, fov, w, h);
        f.representation
            .par_reconstruct_all(&f.points, cam.position, &mut colours)?;
        into_display(f.encoding, &mut colours);
        let img = render_points(&f.points, &colours, &cam, &params);
        let name = Path::new(&fr.file_path)
            .file_name()
            .map_or_else(|| "frame".into(), |n| n.to_string_lossy().into_owned());
        let name = if name.ends_with(".png") {
            name
        } else {
            format!("{name}.png")
        };
        save_image(&out.join(&name), &img)?;
        // A photograph inside the dataset folder, of the rendered size, is scored.
        if let Some(photo) = photo
            && photo.is_file()
            && let Ok(truth) = plf_io::capture::open_image(photo)
            && truth.dimensions() == img.dimensions()
        {
            scores.push(ImageScore::new(fr.file_path.clone(), &img, &truth));
        }
    }
    eprintln!("rendered {} frames into {}", t.frames.len(), out.display());
    if !scores.is_empty() {
        println!("{}", image_table(&scores));
    }
    Ok(())
}
