//! `plf-eval score`.

use std::path::PathBuf;

use crate::backends::registry;
use crate::error::{Context, Error, Result};
use crate::input::{DatasetArgs, Input};
use crate::metrics::{ErrorSums, ImageScore, finite_or_null, mean_of};
use crate::output::into_display;
use crate::render::{SplatParams, render_points, truth_colours};
use crate::scene::Camera;

/// Score a field against ground truth: per-point PSNR and RMSE over every (point, view) pair of
/// a split where the point is seen (from the simulator for a scene, from the photographs for a
/// dataset, the held-out eighth of a samples file), and image PSNR and SSIM of rendered views
/// within the foreground, with the share of the foreground each render covers; JSON on stdout.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The .plf file.
    pub field: PathBuf,
    /// The scene file, dataset folder or samples file the field was encoded from.
    pub input: PathBuf,
    /// The split: test (held-out) or train.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// How a dataset folder is read.
    #[command(flatten)]
    pub dataset_args: DatasetArgs,
}

/// Run it.
///
/// # Errors
/// The field's or the input's error, or a field that does not match the input.
pub fn run(a: Args) -> Result<()> {
    let (field, split) = (&a.field, a.split.as_str());
    let mut f = plf_io::read_field(field, &registry())?;
    let order = plf_io::plf::read_header(field)?.order;
    if f.points.is_empty() {
        return Err(Error::input(format!(
            "{}: the field has no points, so there is nothing to score",
            field.display()
        )));
    }
    // The ground truth in the field's encoding: pairs compare like with like, and the
    // headline is taken on display values whatever the field holds.
    let input = Input::new(Some(&a.input), &a.dataset_args);
    let (eval, scene) = input.evaluation(split, true, f.encoding)?;
    if eval.samples.point_count() != f.points.len() {
        return Err(Error::input(format!(
            "{}: {} points, but {input} has {}",
            field.display(),
            f.points.len(),
            eval.samples.point_count()
        )));
    }
    // A field written in another order (`--order morton`) is put back in the input's, the
    // permutation its writer applied found again from the input's points; then every point
    // must be the input's.
    if let Some(perm) = order.permutation(eval.samples.points()) {
        let mut back = vec![0; perm.len()];
        for (i, &p) in perm.iter().enumerate() {
            back[p] = i;
        }
        f.representation = f.representation.reordered(&back).ok_or_else(|| {
            Error::input(format!(
                "{}: a `{}` field in {order} order cannot be put back in the input's",
                field.display(),
                f.representation.kind()
            ))
        })?;
        f.points = f.points.reordered(&back);
    }
    check_same_points(&f.points, eval.samples.points()).map_err(|m| {
        Error::input(format!(
            "{}: {m} of {input}: the field was not encoded from it",
            field.display()
        ))
    })?;
    let mut per_point = Vec::with_capacity(f.points.len());
    let mut total = ErrorSums::new(f.encoding);
    for p in 0..f.points.len() {
        let (d, v) = if split == "train" {
            eval.samples.point_samples(p)
        } else {
            eval.heldout.point(p)
        };
        let mut s = ErrorSums::new(f.encoding);
        for (d, v) in d.iter().zip(v) {
            s.add(
                f.representation.reconstruct_direction(&f.points, p, *d)?,
                *v,
            );
        }
        total.merge(&s);
        per_point.push(serde_json::json!({"point": p, "pairs": s.n / 3, "psnr_db": finite_or_null(s.psnr_db()), "psnr_linear_db": finite_or_null(s.psnr_linear_db()), "rmse": finite_or_null(s.rmse())}));
    }
    // Image PSNR (display values, within the foreground) and SSIM of rendered views against
    // the photographs (dataset) or the exact colours rendered alike (scene).
    let mut images = Vec::new();
    let params = SplatParams::for_cloud(&f.points);
    let mut colours = vec![[0.0f32; 3]; f.points.len()];
    let mut render = |cam: &Camera| -> Result<image::RgbaImage> {
        f.representation
            .par_reconstruct_all(&f.points, cam.position, &mut colours)?;
        into_display(f.encoding, &mut colours);
        Ok(render_points(&f.points, &colours, cam, &params))
    };
    if let Input::Dataset(..) = &input {
        // The split's photographs and cameras as the evaluation loaded them (the renders
        // use the field's own normals).
        for v in &eval.photographs {
            let cam = Camera {
                position: v.position,
                right: v.axes[0],
                up: v.axes[1],
                forward: -v.axes[2],
                fov_x: 2.0 * (0.5 * v.image.width() as f32 / v.focal[0]).atan(),
                width: v.image.width(),
                height: v.image.height(),
            };
            let img = render(&cam)?;
            images.push(ImageScore::new(
                v.path.display().to_string(),
                &img,
                &v.image,
            ));
        }
    } else if let Some(s) = &scene {
        let cams = if split == "train" {
            &s.cameras
        } else {
            &s.test_cameras
        };
        for (i, c) in cams.iter().enumerate() {
            let img = render(c)?;
            let truth = render_points(&f.points, &truth_colours(s, c.position), c, &params);
            images.push(ImageScore::new(format!("camera {i}"), &img, &truth));
        }
    }
    let v = serde_json::json!({
        "field": field.display().to_string(),
        "input": input.to_string(),
        "split": split,
        "color_space": f.encoding.name(),
        "pairs": total.n / 3,
        "psnr_db": finite_or_null(total.psnr_db()),
        "psnr_linear_db": finite_or_null(total.psnr_linear_db()),
        "rmse": finite_or_null(total.rmse()),
        "image_psnr_db_mean": mean_of(&images, |s| s.psnr_db),
        "image_ssim_mean": mean_of(&images, |s| s.ssim),
        "image_coverage_mean": mean_of(&images, |s| s.coverage),
        "images": images,
        "points": per_point,
    });
    println!(
        "{}",
        serde_json::to_string_pretty(&v).input_at("the score")?
    );
    Ok(())
}

/// `Err` naming the first point of `field` that is not where `input`'s is: farther on an axis
/// than the compact point form's step (the box's extent / 65535) and a few ulps.
fn check_same_points(
    field: &plf_core::PointCloud,
    input: &plf_core::PointCloud,
) -> std::result::Result<(), String> {
    let (lo, hi) = input.positions().iter().fold(
        (
            plf_core::glam::Vec3::INFINITY,
            plf_core::glam::Vec3::NEG_INFINITY,
        ),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let extent = hi - lo;
    let scale = lo.abs().max(hi.abs());
    let tol = extent / 65535.0 + scale * 4.0 * f32::EPSILON;
    for (k, (a, b)) in field.positions().iter().zip(input.positions()).enumerate() {
        if (*a - *b).abs().cmple(tol).all() {
            continue;
        }
        return Err(format!(
            "point {k} is at {:?}, not at {:?} as point {k}",
            a.to_array(),
            b.to_array()
        ));
    }
    Ok(())
}
