//! `plf-eval matrix`.

use std::path::{Path, PathBuf};

use image::RgbaImage;
use plf_color::ColorEncoding;
use plf_core::PointCloud;
use plf_core::glam::Vec3;
use plf_io::capture::View;
use plf_io::plf::WriteOptions;

use crate::backends::BACKENDS;
use crate::error::{Context, Result};
use crate::input::{DatasetArgs, EncodingArg, Input, LayoutArgs};
use crate::matrix::{
    FittedRow, MatrixFile, RowSpec, baseline_rows, default_rows, mark_pareto, run_row, to_csv,
    to_markdown,
};
use crate::metrics::coverage;
use crate::output::{into_display, save_image, save_text};
use crate::render::{SplatParams, error_image, render_points, truth_colours};
use crate::scene::{Camera, Scene};

/// The accuracy, size and time matrix (the paper's Figure 3 with accuracy and time added) over
/// every backend combination. Writes matrix.md, matrix.csv, matrix.json, the plots
/// psnr_vs_time and psnr_vs_size (PNG and SVG) and, for a scene or a dataset, comparison images
/// from a held-out camera (against the exact colours, or the held-out photograph); prints the
/// Markdown table.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A scene file (.toml), a dataset folder (train split fitted, test split scored) or a
    /// samples file (.plfs: every eighth sample of each point held out). Without it, the
    /// embedded reference sphere (scenes/sphere.toml).
    pub input: Option<PathBuf>,
    /// A MATRIX.toml choosing other rows: `[[rows]]` backend = "svd:40x40:20%", and optionally
    /// options = "color=yiq,lookup=bilinear" (the backend's, as `encode -O`), name, baseline.
    #[arg(long)]
    pub spec: Option<PathBuf>,
    /// Output folder.
    #[arg(short, long, default_value = "out/matrix")]
    pub output: PathBuf,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Which values every row is fitted and stored in (the headline PSNR is on display values
    /// either way).
    #[arg(long = "color-space", value_enum, default_value = "display")]
    pub color_space: EncodingArg,
    /// How a dataset folder is read.
    #[command(flatten)]
    pub dataset_args: DatasetArgs,
    /// The layout every row's file is sized in (and whose points every row is scored on).
    #[command(flatten)]
    pub layout: LayoutArgs,
}

/// Run it.
///
/// # Errors
/// The input's, the matrix file's, a row's or the output's error.
pub fn run(a: Args) -> Result<()> {
    let input = Input::new(a.input.as_deref(), &a.dataset_args);
    let out = a.output.as_path();
    let mut inputs = input.files();
    inputs.extend(a.spec.clone());
    plf_io::files::check_output_dir(out, &inputs)?;
    let mut rows: Vec<RowSpec> = match &a.spec {
        Some(p) => {
            let text = plf_io::files::read_regular_text(p, plf_io::files::MAX_TEXT_BYTES)?;
            toml::from_str::<MatrixFile>(&text)
                .input_at(p.display())?
                .rows
        }
        None => default_rows(),
    };
    // The baselines run in every matrix, first, so that a reader sees whether a row earns its
    // bytes (a spec that lists one of them already keeps its own).
    let labels: Vec<String> = rows.iter().map(RowSpec::label).collect();
    let missing: Vec<RowSpec> = baseline_rows()
        .into_iter()
        .filter(|b| !labels.contains(&b.label()))
        .collect();
    rows.splice(0..0, missing);
    for r in &rows {
        r.encoder()?;
    }
    std::fs::create_dir_all(out).io_at(out.display())?;
    let t0 = std::time::Instant::now();
    let encoding: ColorEncoding = a.color_space.into();
    let (mut eval, scene) = input.evaluation("test", a.quiet, encoding)?;
    // The comparison sheet is drawn against the first photograph only: the others are not
    // held for the matrix's whole run.
    eval.photographs.truncate(1);
    eval.photographs.shrink_to_fit();
    let layout: WriteOptions = a.layout.into();
    // Every row is sized as this layout writes it and scored on the points it reads back.
    let cloud = layout
        .points
        .apply(eval.samples.points())
        .input_at("the points")?;
    let eyes: Vec<Vec3> = match &scene {
        Some(s) => s.test_cameras.iter().take(4).map(|c| c.position).collect(),
        None => vec![Vec3::new(4.0, 1.0, 2.0), Vec3::new(-3.0, 3.0, 1.0)],
    };
    let bar = crate::progress::bar("matrix", "rows", rows.len(), a.quiet);
    let mut fitted = Vec::with_capacity(rows.len());
    for r in &rows {
        bar.set_message(r.label());
        fitted.push(run_row(r, &eval, &eyes, &layout, &cloud)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let mut results: Vec<_> = fitted.iter().map(|f| f.result.clone()).collect();
    mark_pareto(&mut results);
    let md = to_markdown(&results);
    let json = serde_json::json!({
        "input": eval.name,
        "color_space": eval.encoding.name(),
        "point_form": layout.points.name(),
        "compression": layout.compression.name(),
        "point_order": layout.order.name(),
        "points": cloud.len(),
        "samples": eval.samples.sample_count(),
        "heldout_directions": eval.heldout.directions.len(),
        "threads": rayon::current_num_threads(),
        "seconds": t0.elapsed().as_secs_f64(),
        "rows": results,
    });
    save_text(&out.join("matrix.md"), &md)?;
    save_text(&out.join("matrix.csv"), &to_csv(&results))?;
    let text = serde_json::to_string_pretty(&json).input_at("matrix.json")?;
    save_text(&out.join("matrix.json"), &text)?;
    let mut files = crate::plots::write_plots(out, &results)?;
    if let Some(s) = &scene {
        files.extend(comparison(out, s, &cloud, &fitted, eval.encoding)?);
    } else if let Some(view) = eval.photographs.first() {
        files.extend(photo_comparison(out, view, &cloud, &fitted, eval.encoding)?);
    }
    println!("{md}");
    eprintln!(
        "{} rows on `{}` ({} points, {} samples, {} held-out directions, {} threads) in {:.1} s; wrote matrix.md, matrix.csv, matrix.json and {} images in {}",
        results.len(),
        eval.name,
        cloud.len(),
        eval.samples.sample_count(),
        eval.heldout.directions.len(),
        rayon::current_num_threads(),
        t0.elapsed().as_secs_f64(),
        files.len(),
        out.display()
    );
    Ok(())
}

/// For each backend, its best row (highest held-out PSNR, baselines aside).
fn best_per_backend(fitted: &[FittedRow]) -> Vec<&FittedRow> {
    BACKENDS
        .iter()
        .filter_map(|b| {
            fitted
                .iter()
                .filter(|r| r.result.backend == b.kind() && r.result.role != "baseline")
                .max_by(|x, y| {
                    x.result
                        .psnr_heldout_db
                        .total_cmp(&y.result.psnr_heldout_db)
                })
        })
        .collect()
}

/// From the first held-out camera: the exact colours, each backend's best row and their error
/// images (x4), singly (`truth.png`, `best_KIND.png`, `best_KIND_error.png`) and on one sheet
/// (`comparison.png`).
fn comparison(
    dir: &Path,
    scene: &Scene,
    cloud: &PointCloud,
    fitted: &[FittedRow],
    encoding: ColorEncoding,
) -> Result<Vec<PathBuf>> {
    let Some(cam) = scene.test_cameras.first().map(|c| Camera {
        width: 320,
        height: 320,
        ..*c
    }) else {
        return Ok(vec![]);
    };
    let params = SplatParams::for_cloud(cloud);
    let truth = render_points(cloud, &truth_colours(scene, cam.position), &cam, &params);
    let caption = vec!["exact colours".to_owned(), "(held-out camera 1)".to_owned()];
    let reference = Reference {
        image: &truth,
        caption,
        noun: "the exact colours",
        rendered: true,
    };
    sheet(dir, &reference, &cam, &params, cloud, fitted, encoding)
}

/// From the first held-out view of a dataset: its photograph, each backend's best row rendered
/// from the photograph's camera at its size, and their error images (x4) against it, as
/// [`comparison`] writes them.
fn photo_comparison(
    dir: &Path,
    view: &View,
    cloud: &PointCloud,
    fitted: &[FittedRow],
    encoding: ColorEncoding,
) -> Result<Vec<PathBuf>> {
    let (width, height) = view.image.dimensions();
    let cam = Camera {
        position: view.position,
        right: view.axes[0],
        up: view.axes[1],
        forward: -view.axes[2],
        fov_x: 2.0 * (0.5 * width as f32 / view.focal[0]).atan(),
        width,
        height,
    };
    let name = view
        .path
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let caption = vec![
        "held-out photograph".to_owned(),
        fit_caption(&plf_io::files::escape_control(&name, false), 46),
    ];
    let reference = Reference {
        image: &view.image,
        caption,
        noun: "the held-out photograph",
        rendered: false,
    };
    let params = SplatParams::for_cloud(cloud);
    sheet(dir, &reference, &cam, &params, cloud, fitted, encoding)
}

/// What a comparison sheet's renders are set against.
struct Reference<'a> {
    /// The image, of the camera's size.
    image: &'a RgbaImage,
    /// Its panel's caption.
    caption: Vec<String>,
    /// What it is, in a sentence ("the exact colours").
    noun: &'static str,
    /// Whether it is itself rendered from these points, so that every render covers its
    /// foreground exactly and the coverage tells nothing.
    rendered: bool,
}

/// The reference, each backend's best row rendered from `cam` (with `params`) and their error
/// images (x4), singly (`truth.png`, `best_KIND.png`, `best_KIND_error.png`) and on one
/// captioned sheet (`comparison.png`).
fn sheet(
    dir: &Path,
    reference: &Reference<'_>,
    cam: &Camera,
    params: &SplatParams,
    cloud: &PointCloud,
    fitted: &[FittedRow],
    encoding: ColorEncoding,
) -> Result<Vec<PathBuf>> {
    let truth = reference.image;
    let mut panels = vec![truth.clone()];
    let black = image::Rgba([0, 0, 0, 255]);
    let mut errors = vec![RgbaImage::from_pixel(cam.width, cam.height, black)];
    // Each panel's caption: what it shows, and how close it is.
    let mut captions = vec![
        reference.caption.clone(),
        vec!["error x4 below each render".to_owned()],
    ];
    let mut written = Vec::new();
    let p = dir.join("truth.png");
    save_image(&p, truth)?;
    written.push(p);
    for row in best_per_backend(fitted) {
        let mut colours = vec![[0.0f32; 3]; cloud.len()];
        row.representation
            .reconstruct_all(cloud, cam.position, &mut colours)?;
        into_display(encoding, &mut colours);
        let img = render_points(cloud, &colours, cam, params);
        let (e, psnr) = error_image(&img, truth, 4.0);
        let covered = (!reference.rendered).then(|| {
            format!(
                "covers {:.1} % of the foreground",
                100.0 * coverage(&img, truth).unwrap_or(0.0)
            )
        });
        let label = &row.result.label;
        eprintln!(
            "comparison {label}: image PSNR {psnr:.2} dB against {}{}",
            reference.noun,
            covered
                .as_ref()
                .map_or_else(String::new, |c| format!(", {c}"))
        );
        for (img, suffix) in [(&img, ""), (&e, "_error")] {
            let p = dir.join(format!("best_{}{suffix}.png", row.result.backend));
            save_image(&p, img)?;
            written.push(p);
        }
        panels.push(img);
        errors.push(e);
        captions.push(vec![
            fit_caption(label, 46),
            format!("{:.2} dB held-out PSNR", row.result.psnr_heldout_db),
        ]);
        captions.push(
            std::iter::once(format!("error x4, image PSNR {psnr:.2} dB"))
                .chain(covered)
                .collect(),
        );
    }
    // One sheet: the renders on top, their error images (x4) below.
    let (w, h) = (cam.width, cam.height);
    let grey = image::Rgba([32, 32, 32, 255]);
    let mut sheet = RgbaImage::from_pixel(w * panels.len() as u32, 2 * h, grey);
    for (i, (a, b)) in panels.iter().zip(&errors).enumerate() {
        image::imageops::overlay(&mut sheet, a, i64::from(w) * i as i64, 0);
        image::imageops::overlay(&mut sheet, b, i64::from(w) * i as i64, i64::from(h));
    }
    let at = |i: usize, row: u32| (w as i32 * i as i32 + 6, (row * h) as i32 + 4);
    let captions: Vec<_> = captions
        .into_iter()
        .enumerate()
        .map(|(k, lines)| (at(k / 2, (k % 2) as u32), lines))
        .collect();
    let p = dir.join("comparison.png");
    let sheet = crate::plots::captioned(&sheet, &captions)
        .map_err(|e| crate::error::Error::input(format!("{}: {e}", p.display())))?;
    save_image(&p, &sheet)?;
    written.push(p);
    Ok(written)
}

/// `text` cut to at most `max` characters, its end replaced by an ellipsis when cut.
fn fit_caption(text: &str, max: usize) -> String {
    if text.chars().count() <= max {
        return text.to_owned();
    }
    let kept: String = text.chars().take(max.saturating_sub(1)).collect();
    format!("{kept}\u{2026}")
}
