//! The `matrix`, `render` and `score` subcommands (the others are in `main.rs`).

use std::path::{Path, PathBuf};

use image::RgbaImage;
use indicatif::{ProgressBar, ProgressStyle};
use plf_core::PointCloud;
use plf_core::glam::Vec3;

use crate::matrix::{
    Evaluation, FittedRow, MatrixFile, RowSpec, default_rows, mark_pareto, run_row, to_csv,
    to_markdown,
};
use crate::render::{SplatParams, error_image, render_points};
use crate::scene::{Camera, DEFAULT_SCENE, Scene, SceneFile};
use crate::simulate::{HeldOut, simulate};
use crate::spec::registry;

fn err(path: &Path, e: impl std::fmt::Display) -> String {
    format!("{}: {e}", path.display())
}

/// How a dataset folder is read, for every command that reads one.
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct DatasetArgs {
    /// Accept a dataset without plf-manifest.json (a hand-made one, such as real photographs).
    /// Image sizes are still checked against the transforms file.
    #[arg(long)]
    pub no_manifest: bool,
    /// Accept a `file_path` in a transforms file that leaves the dataset folder (absolute, or
    /// through `..`).
    #[arg(long)]
    pub allow_outside: bool,
}

impl DatasetArgs {
    /// The capture options these flags ask for.
    pub fn options(&self) -> plf_io::capture::CaptureOptions {
        plf_io::capture::CaptureOptions {
            require_manifest: !self.no_manifest,
            allow_outside: self.allow_outside,
        }
    }
}

/// The files a command reading `input` (a dataset folder, a scene file or any other file) may
/// read, so that an output can be refused when it is one of them: a dataset's files, a scene
/// and its mesh, or the file itself.
pub fn input_files(input: &Path) -> Vec<PathBuf> {
    if input.is_dir() {
        return plf_io::capture::dataset_files(input);
    }
    let mut files = vec![input.to_path_buf()];
    if input.extension().is_some_and(|e| e == "toml")
        && let Ok(f) = SceneFile::load(input)
        && let crate::scene::GeometrySpec::Mesh { path, .. } = &f.geometry
    {
        files.push(input.parent().unwrap_or(Path::new(".")).join(path));
    }
    files
}

/// Load a scene file to be simulated `chunk` points at a time (`usize::MAX`: all at once),
/// refusing one whose memory estimate for that exceeds the budget before anything is built.
///
/// # Errors
/// The scene's error, naming the file, the field and its line.
pub fn load_scene(path: &Path, chunk: usize) -> Result<Scene, String> {
    let f = SceneFile::load(path).map_err(|e| e.to_string())?;
    f.check_memory(path, chunk).map_err(|e| e.to_string())?;
    Scene::build(f, path.parent().unwrap_or(Path::new(".")), path).map_err(|e| e.to_string())
}

/// Load what a matrix or score runs on: a scene (simulated: training samples and held-out
/// ground truth) or a dataset folder (train split captured; `split` captured as ground truth).
fn load_input(
    input: Option<&Path>,
    split: &str,
    quiet: bool,
    dataset_args: &DatasetArgs,
) -> Result<(Evaluation, Option<Scene>), String> {
    match input {
        None => {
            let f = SceneFile::parse(DEFAULT_SCENE, Path::new("scenes/sphere.toml (embedded)"))
                .map_err(|e| e.to_string())?;
            let s = Scene::build(
                f,
                Path::new("."),
                Path::new("scenes/sphere.toml (embedded)"),
            )
            .map_err(|e| e.to_string())?;
            from_scene(s, quiet)
        }
        Some(p) if p.is_dir() => {
            let opts = dataset_args.options();
            let train = plf_io::capture::Dataset::load_with(p, "train", &opts)
                .map_err(|e| e.to_string())?;
            let (samples, _, r) = train.capture().map_err(|e| e.to_string())?;
            for w in r.warnings() {
                eprintln!("warning: {} (train): {w}", p.display());
            }
            let test =
                plf_io::capture::Dataset::load_with(p, split, &opts).map_err(|e| e.to_string())?;
            let (truth, _, _) = test.capture().map_err(|e| e.to_string())?;
            let mut heldout = HeldOut {
                offsets: vec![0],
                ..HeldOut::default()
            };
            for pt in 0..truth.point_count() {
                let (d, v) = truth.point_samples(pt);
                heldout.directions.extend_from_slice(d);
                heldout.values.extend_from_slice(v);
                heldout.offsets.push(heldout.directions.len());
            }
            Ok((
                Evaluation {
                    name: p.display().to_string(),
                    samples,
                    heldout,
                },
                None,
            ))
        }
        Some(p) => from_scene(load_scene(p, usize::MAX)?, quiet),
    }
}

fn from_scene(s: Scene, quiet: bool) -> Result<(Evaluation, Option<Scene>), String> {
    let sim = simulate(&s, quiet).map_err(|e| format!("scene `{}`: {e}", s.file.name))?;
    for w in &sim.report.warnings {
        eprintln!("warning: {w}");
    }
    Ok((
        Evaluation {
            name: s.file.name.clone(),
            samples: sim.samples,
            heldout: sim.heldout,
        },
        Some(s),
    ))
}

/// Exact colours of every point toward an eye, from the scene's radiance function.
fn truth_colours(scene: &Scene, eye: Vec3) -> Vec<[f32; 3]> {
    (0..scene.len())
        .map(|p| {
            let v = (eye - scene.positions[p]).normalize_or_zero();
            scene.radiance(
                scene.positions[p],
                scene.normals[p],
                scene.offset_normals[p],
                v,
            )
        })
        .collect()
}

fn save_png(path: &Path, img: &RgbaImage) -> Result<(), String> {
    save_image(path, img)
}

/// Write an RGBA image as PNG, atomically (an existing FIFO or device at `path` is refused).
///
/// # Errors
/// A message naming the file.
pub fn save_image(path: &Path, img: &RgbaImage) -> Result<(), String> {
    crate::dataset::write_png(path, img).map_err(|e| e.to_string())
}

/// Write text atomically (an existing FIFO or device at `path` is refused).
///
/// # Errors
/// A message naming the file.
pub fn save_text(path: &Path, text: &str) -> Result<(), String> {
    plf_io::write_atomically(path, |w| {
        w.write_all(text.as_bytes())
            .map_err(|e| plf_io::IoError::io(path, e))
    })
    .map_err(|e| e.to_string())
}

fn comparison(
    dir: &Path,
    scene: &Scene,
    cloud: &PointCloud,
    fitted: &[FittedRow],
) -> Result<Vec<PathBuf>, String> {
    let Some(cam) = scene.test_cameras.first().map(|c| Camera {
        width: 320,
        height: 320,
        ..*c
    }) else {
        return Ok(vec![]);
    };
    let params = SplatParams::for_cloud(cloud);
    let truth = render_points(cloud, &truth_colours(scene, cam.position), &cam, params);
    let picks = [
        ("sh:4:2560 rgb", "sh_l4"),
        ("svd:40x40:20% rgb", "svd_rgb_40x40_20"),
        ("svd:40x40:20% yiq", "svd_yiq_40x40_20"),
    ];
    let mut panels = vec![truth.clone()];
    let mut errors = vec![RgbaImage::from_pixel(
        cam.width,
        cam.height,
        image::Rgba([0, 0, 0, 255]),
    )];
    let mut written = Vec::new();
    let p = dir.join("truth.png");
    save_png(&p, &truth)?;
    written.push(p);
    for (label, name) in picks {
        let Some(row) = fitted.iter().find(|r| r.result.label == label) else {
            continue;
        };
        let mut colours = vec![[0.0f32; 3]; cloud.len()];
        row.representation
            .reconstruct_all(cloud, cam.position, &mut colours)
            .map_err(|e| e.to_string())?;
        let img = render_points(cloud, &colours, &cam, params);
        let (e, psnr) = error_image(&img, &truth, 4.0);
        eprintln!("comparison {label}: image PSNR {psnr:.2} dB against the exact colours");
        for (img, suffix) in [(&img, ""), (&e, "_error")] {
            let p = dir.join(format!("{name}{suffix}.png"));
            save_png(&p, img)?;
            written.push(p);
        }
        panels.push(img);
        errors.push(e);
    }
    // One sheet: the renders on top, their error images (x4) below.
    let (w, h) = (cam.width, cam.height);
    let mut sheet = RgbaImage::from_pixel(
        w * panels.len() as u32,
        2 * h,
        image::Rgba([32, 32, 32, 255]),
    );
    for (i, (a, b)) in panels.iter().zip(&errors).enumerate() {
        image::imageops::overlay(&mut sheet, a, i64::from(w) * i as i64, 0);
        image::imageops::overlay(&mut sheet, b, i64::from(w) * i as i64, i64::from(h));
    }
    let p = dir.join("comparison.png");
    save_png(&p, &sheet)?;
    written.push(p);
    Ok(written)
}

/// `plf-eval matrix`.
///
/// # Errors
/// A message naming the input, the matrix file or the output that failed.
pub fn matrix(
    input: Option<&Path>,
    spec: Option<&Path>,
    out: &Path,
    quiet: bool,
    dataset_args: &DatasetArgs,
) -> Result<(), String> {
    let mut inputs = input.map(input_files).unwrap_or_default();
    inputs.extend(spec.map(Path::to_path_buf));
    plf_io::files::check_output_dir(out, &inputs).map_err(|e| e.to_string())?;
    let rows: Vec<RowSpec> = match spec {
        Some(p) => {
            let text = plf_io::files::read_regular_text(p, plf_io::files::MAX_TEXT_BYTES)
                .map_err(|e| e.to_string())?;
            toml::from_str::<MatrixFile>(&text)
                .map_err(|e| err(p, e))?
                .rows
        }
        None => default_rows(),
    };
    for r in &rows {
        r.spec()?;
    }
    std::fs::create_dir_all(out).map_err(|e| err(out, e))?;
    let t0 = std::time::Instant::now();
    let (eval, scene) = load_input(input, "test", quiet, dataset_args)?;
    let cloud = eval.samples.points().clone();
    let eyes: Vec<Vec3> = match &scene {
        Some(s) => s.test_cameras.iter().take(4).map(|c| c.position).collect(),
        None => vec![Vec3::new(4.0, 1.0, 2.0), Vec3::new(-3.0, 3.0, 1.0)],
    };
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(rows.len() as u64)
    };
    if let Ok(s) = ProgressStyle::with_template(
        "matrix [{bar:40}] {pos}/{len} rows {elapsed} (eta {eta}) {msg}",
    ) {
        bar.set_style(s.progress_chars("=> "));
    }
    let mut fitted = Vec::with_capacity(rows.len());
    for r in &rows {
        bar.set_message(r.label());
        fitted.push(run_row(r, &eval, &eyes)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let mut results: Vec<_> = fitted.iter().map(|f| f.result.clone()).collect();
    mark_pareto(&mut results);
    let md = to_markdown(&results);
    let json = serde_json::json!({
        "input": eval.name,
        "points": cloud.len(),
        "samples": eval.samples.sample_count(),
        "heldout_directions": eval.heldout.directions.len(),
        "threads": rayon::current_num_threads(),
        "seconds": t0.elapsed().as_secs_f64(),
        "rows": results,
    });
    let write = |name: &str, text: &str| -> Result<(), String> { save_text(&out.join(name), text) };
    write("matrix.md", &md)?;
    write("matrix.csv", &to_csv(&results))?;
    write(
        "matrix.json",
        &serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?,
    )?;
    let mut files = crate::plots::write_plots(out, &results)?;
    if let Some(s) = &scene {
        files.extend(comparison(out, s, &cloud, &fitted)?);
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

/// `plf-eval render`.
///
/// # Errors
/// A message naming the field, the transforms file, the size or the output that failed.
pub fn render(field: &Path, cameras: &Path, size: &str, out: &Path) -> Result<(), String> {
    let (w, h) = size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .filter(|&(w, h)| w > 0 && h > 0 && w <= 8192 && h <= 8192)
        .ok_or_else(|| format!("--size `{size}`: expected WxH, each 1..=8192"))?;
    plf_io::files::check_output_dir(out, &[field, cameras]).map_err(|e| e.to_string())?;
    let f = plf_io::read_field(field, &registry()).map_err(|e| e.to_string())?;
    // The same validation as capture: frames, intrinsics, finite non-degenerate poses.
    let t = plf_io::capture::Transforms::read(cameras).map_err(|e| e.to_string())?;
    let fov = t
        .fov_x(t.w.unwrap_or(w))
        .ok_or_else(|| err(cameras, "neither fl_x nor camera_angle_x"))?;
    std::fs::create_dir_all(out).map_err(|e| err(out, e))?;
    let params = SplatParams::for_cloud(&f.points);
    let mut colours = vec![[0.0f32; 3]; f.points.len()];
    for fr in &t.frames {
        let cam = Camera::from_transform(fr.transform_matrix, fov, w, h);
        f.representation
            .par_reconstruct_all(&f.points, cam.position, &mut colours)
            .map_err(|e| e.to_string())?;
        let img = render_points(&f.points, &colours, &cam, params);
        let name = Path::new(&fr.file_path)
            .file_name()
            .map_or_else(|| "frame".into(), |n| n.to_string_lossy().into_owned());
        let name = if name.ends_with(".png") {
            name
        } else {
            format!("{name}.png")
        };
        save_png(&out.join(name), &img)?;
    }
    eprintln!("rendered {} frames into {}", t.frames.len(), out.display());
    Ok(())
}

/// `plf-eval score`.
///
/// # Errors
/// A message naming the field or the input that failed.
pub fn score(
    field: &Path,
    input: &Path,
    split: &str,
    dataset_args: &DatasetArgs,
) -> Result<(), String> {
    let f = plf_io::read_field(field, &registry()).map_err(|e| e.to_string())?;
    if f.points.is_empty() {
        return Err(format!(
            "{}: the field has no points, so there is nothing to score",
            field.display()
        ));
    }
    let (eval, scene) = load_input(Some(input), split, true, dataset_args)?;
    if eval.samples.point_count() != f.points.len() {
        return Err(format!(
            "{}: {} points, but {} has {}",
            field.display(),
            f.points.len(),
            input.display(),
            eval.samples.point_count()
        ));
    }
    let use_train = split == "train";
    let mut per_point = Vec::with_capacity(f.points.len());
    let mut total = crate::metrics::ErrorSums::default();
    for p in 0..f.points.len() {
        let (d, v) = if use_train {
            eval.samples.point_samples(p)
        } else {
            eval.heldout.point(p)
        };
        let mut s = crate::metrics::ErrorSums::default();
        for (d, v) in d.iter().zip(v) {
            let c = f
                .representation
                .reconstruct_direction(&f.points, p, *d)
                .map_err(|e| e.to_string())?;
            s.add(c, *v);
        }
        total.merge(&s);
        per_point.push(serde_json::json!({"point": p, "pairs": s.n / 3, "psnr_db": finite_or_null(s.psnr_db()), "rmse": finite_or_null(s.rmse())}));
    }
    // Image PSNR of rendered views against the photographs (dataset) or the exact colours
    // (scene), within the foreground.
    let mut images = Vec::new();
    let params = SplatParams::for_cloud(&f.points);
    if input.is_dir() {
        let d = plf_io::capture::Dataset::load_with(input, split, &dataset_args.options())
            .map_err(|e| e.to_string())?;
        let mut colours = vec![[0.0f32; 3]; f.points.len()];
        for v in &d.views {
            let cam = Camera {
                position: v.position,
                right: v.axes[0],
                up: v.axes[1],
                forward: -v.axes[2],
                fov_x: 2.0 * (0.5 * v.image.width() as f32 / v.focal[0]).atan(),
                width: v.image.width(),
                height: v.image.height(),
            };
            f.representation
                .par_reconstruct_all(&f.points, cam.position, &mut colours)
                .map_err(|e| e.to_string())?;
            let img = render_points(&f.points, &colours, &cam, params);
            let (_, psnr) = error_image(&img, &v.image, 1.0);
            images.push(serde_json::json!({"image": v.path.display().to_string(), "psnr_db": finite_or_null(psnr)}));
        }
    } else if let Some(s) = &scene {
        let cams = if split == "train" {
            &s.cameras
        } else {
            &s.test_cameras
        };
        let mut colours = vec![[0.0f32; 3]; f.points.len()];
        for (i, c) in cams.iter().enumerate() {
            f.representation
                .par_reconstruct_all(&f.points, c.position, &mut colours)
                .map_err(|e| e.to_string())?;
            let img = render_points(&f.points, &colours, c, params);
            let truth = render_points(&f.points, &truth_colours(s, c.position), c, params);
            let (_, psnr) = error_image(&img, &truth, 1.0);
            images.push(serde_json::json!({"camera": i, "psnr_db": finite_or_null(psnr)}));
        }
    }
    let v = serde_json::json!({
        "field": field.display().to_string(),
        "input": input.display().to_string(),
        "split": split,
        "pairs": total.n / 3,
        "psnr_db": finite_or_null(total.psnr_db()),
        "rmse": finite_or_null(total.rmse()),
        "images": images,
        "points": per_point,
    });
    println!(
        "{}",
        serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?
    );
    Ok(())
}

fn finite_or_null(x: f64) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else if x == f64::INFINITY {
        serde_json::json!("inf")
    } else {
        serde_json::Value::Null
    }
}
