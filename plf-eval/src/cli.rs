//! The `matrix`, `render` and `score` subcommands (the others are in `main.rs`).

use std::path::{Path, PathBuf};

use image::RgbaImage;
use indicatif::{ProgressBar, ProgressStyle};
use plf_color::ColorEncoding;
use plf_core::PointCloud;
use plf_core::glam::Vec3;

use crate::matrix::{
    Evaluation, FittedRow, MatrixFile, RowSpec, default_rows, mark_pareto, run_row, to_csv,
    to_markdown,
};
use crate::render::{SplatParams, error_image, render_points};
use crate::scene::{Camera, DEFAULT_SCENE, Scene, SceneFile};
use crate::simulate::{HeldOut, SIMULATION_ENCODING, simulate};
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

/// `--color-space`: which values a field is fitted, stored and scored in (CONVENTIONS 5).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum EncodingArg {
    /// The source's display values (8-bit sRGB mapped to [0, 1], no linearisation), as
    /// photographs store them and as image-based methods fit them (the default; a simulated
    /// scene is sRGB-encoded where its images would be written).
    #[default]
    Display,
    /// Linear light: photographs are linearised through the sRGB decoding, a simulated scene
    /// keeps its radiance. For HDR sources.
    Linear,
}

impl From<EncodingArg> for ColorEncoding {
    fn from(a: EncodingArg) -> Self {
        match a {
            EncodingArg::Display => Self::Display,
            EncodingArg::Linear => Self::Linear,
        }
    }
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
/// ground truth) or a dataset folder (train split captured; `split` captured as ground truth),
/// with every colour in `encoding`.
fn load_input(
    input: Option<&Path>,
    split: &str,
    quiet: bool,
    dataset_args: &DatasetArgs,
    encoding: ColorEncoding,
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
            from_scene(s, quiet, encoding)
        }
        Some(p) if p.is_dir() => {
            let opts = dataset_args.options();
            let train = plf_io::capture::Dataset::load_with(p, "train", &opts)
                .map_err(|e| e.to_string())?;
            let from = plf_io::capture::CAPTURE_ENCODING;
            let (samples, _, r) = train.capture().map_err(|e| e.to_string())?;
            let samples = samples
                .map_values(|v| from.convert(encoding, v))
                .map_err(|e| err(p, e))?;
            for w in r.warnings() {
                eprintln!("warning: {} (train): {w}", p.display());
            }
            let mut test =
                plf_io::capture::Dataset::load_with(p, split, &opts).map_err(|e| e.to_string())?;
            test.sampling = plf_io::capture::Sampling::GroundTruth;
            let (truth, views, _) = test.capture().map_err(|e| e.to_string())?;
            let mut heldout = HeldOut {
                offsets: vec![0],
                views,
                ..HeldOut::default()
            };
            for pt in 0..truth.point_count() {
                let (d, v) = truth.point_samples(pt);
                heldout.directions.extend_from_slice(d);
                heldout.values.extend_from_slice(v);
                heldout.offsets.push(heldout.directions.len());
            }
            if heldout.views.len() != heldout.directions.len() {
                // A sample dropped at the horizon after capture: views no longer line up, so
                // the held-out PSNR is pooled over directions instead of averaged over views.
                heldout.views.clear();
            }
            Ok((
                Evaluation {
                    name: p.display().to_string(),
                    samples,
                    heldout: heldout.into_encoding(from, encoding),
                    encoding,
                },
                None,
            ))
        }
        Some(p) => from_scene(load_scene(p, usize::MAX)?, quiet, encoding),
    }
}

fn from_scene(
    s: Scene,
    quiet: bool,
    encoding: ColorEncoding,
) -> Result<(Evaluation, Option<Scene>), String> {
    let sim = simulate(&s, quiet)
        .and_then(|sim| sim.into_encoding(encoding))
        .map_err(|e| format!("scene `{}`: {e}", s.file.name))?;
    for w in &sim.report.warnings {
        eprintln!("warning: {w}");
    }
    Ok((
        Evaluation {
            name: s.file.name.clone(),
            samples: sim.samples,
            heldout: sim.heldout,
            encoding,
        },
        Some(s),
    ))
}

/// Exact colours of every point toward an eye, from the scene's radiance function, as display
/// values (for images).
fn truth_colours(scene: &Scene, eye: Vec3) -> Vec<[f32; 3]> {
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

/// Reconstructed colours in `encoding` as display values, in place (for images).
pub fn into_display(encoding: ColorEncoding, colours: &mut [[f32; 3]]) {
    if encoding != ColorEncoding::Display {
        for c in colours {
            *c = encoding.to_display(*c);
        }
    }
}

fn comparison(
    dir: &Path,
    scene: &Scene,
    cloud: &PointCloud,
    fitted: &[FittedRow],
    encoding: ColorEncoding,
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
        into_display(encoding, &mut colours);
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
    encoding: ColorEncoding,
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
    // The baselines run in every matrix, first, so that a reader sees whether a row earns its
    // bytes (a spec that lists one of them already keeps its own).
    let mut rows = rows;
    let labels: Vec<String> = rows.iter().map(RowSpec::label).collect();
    let missing: Vec<RowSpec> = crate::matrix::baseline_rows()
        .into_iter()
        .filter(|b| !labels.contains(&b.label()))
        .collect();
    rows.splice(0..0, missing);
    for r in &rows {
        r.spec()?;
    }
    std::fs::create_dir_all(out).map_err(|e| err(out, e))?;
    let t0 = std::time::Instant::now();
    let (eval, scene) = load_input(input, "test", quiet, dataset_args, encoding)?;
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
        "color_space": eval.encoding.name(),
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
        files.extend(comparison(out, s, &cloud, &fitted, eval.encoding)?);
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

/// One rendered view scored against its photograph: PSNR of display values within the
/// foreground both cover, and SSIM over the whole image (both composited over black).
#[derive(Debug, Clone, serde::Serialize)]
pub struct ImageScore {
    /// The photograph (or, for a scene, the camera index).
    pub image: String,
    /// PSNR, display values, peak 1, dB (`None` when no pixel is covered by both).
    pub psnr_db: Option<f64>,
    /// SSIM (`None` when the image is smaller than the 11 x 11 window).
    pub ssim: Option<f64>,
}

impl ImageScore {
    /// Score `render` against `truth` (same size).
    pub fn new(image: String, render: &RgbaImage, truth: &RgbaImage) -> Self {
        let (_, psnr) = error_image(render, truth, 1.0);
        Self {
            image,
            psnr_db: psnr.is_finite().then_some(psnr),
            ssim: crate::metrics::ssim(render, truth),
        }
    }
}

/// A Markdown table of image scores with their means.
pub fn image_table(scores: &[ImageScore]) -> String {
    let mut t = String::from("| image | PSNR dB (display) | SSIM |\n|---|---:|---:|\n");
    let f = |v: Option<f64>, d: usize| v.map_or_else(|| "-".into(), |v| format!("{v:.d$}"));
    for s in scores {
        t.push_str(&format!(
            "| {} | {} | {} |\n",
            s.image,
            f(s.psnr_db, 2),
            f(s.ssim, 4)
        ));
    }
    t.push_str(&format!(
        "| mean | {} | {} |\n",
        f(mean_of(scores, |s| s.psnr_db), 2),
        f(mean_of(scores, |s| s.ssim), 4)
    ));
    t
}

/// `plf-eval render`: one PNG per frame; when a frame's photograph is beside the transforms
/// file (a dataset's split) and has the rendered size, the render is scored against it and a
/// table of PSNR and SSIM is printed.
///
/// # Errors
/// A message naming the field, the transforms file, the size or the output that failed.
pub fn render(field: &Path, cameras: &Path, size: &str, out: &Path) -> Result<(), String> {
    let (w, h) = size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .filter(|&(w, h)| w > 0 && h > 0 && w <= 8192 && h <= 8192)
        .ok_or_else(|| format!("--size `{size}`: expected WxH, each 1..=8192"))?;
    // The same validation as capture: frames, intrinsics, finite non-degenerate poses.
    let t = plf_io::capture::Transforms::read(cameras).map_err(|e| e.to_string())?;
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
    let mut inputs = vec![field.to_path_buf(), cameras.to_path_buf()];
    inputs.extend(photos.iter().flatten().cloned());
    plf_io::files::check_output_dir(out, &inputs).map_err(|e| e.to_string())?;
    let f = plf_io::read_field(field, &registry()).map_err(|e| e.to_string())?;
    let fov = t
        .fov_x(t.w.unwrap_or(w))
        .ok_or_else(|| err(cameras, "neither fl_x nor camera_angle_x"))?;
    std::fs::create_dir_all(out).map_err(|e| err(out, e))?;
    let params = SplatParams::for_cloud(&f.points);
    let mut colours = vec![[0.0f32; 3]; f.points.len()];
    let mut scores = Vec::new();
    for (fr, photo) in t.frames.iter().zip(&photos) {
        let cam = Camera::from_transform(fr.transform_matrix, fov, w, h);
        f.representation
            .par_reconstruct_all(&f.points, cam.position, &mut colours)
            .map_err(|e| e.to_string())?;
        into_display(f.encoding, &mut colours);
        let img = render_points(&f.points, &colours, &cam, params);
        let name = Path::new(&fr.file_path)
            .file_name()
            .map_or_else(|| "frame".into(), |n| n.to_string_lossy().into_owned());
        let name = if name.ends_with(".png") {
            name
        } else {
            format!("{name}.png")
        };
        let out_path = out.join(&name);
        save_png(&out_path, &img)?;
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
    // The ground truth in the field's encoding: pairs compare like with like, and the
    // headline is taken on display values whatever the field holds.
    let (eval, scene) = load_input(Some(input), split, true, dataset_args, f.encoding)?;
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
    let mut total = crate::metrics::ErrorSums::new(f.encoding);
    for p in 0..f.points.len() {
        let (d, v) = if use_train {
            eval.samples.point_samples(p)
        } else {
            eval.heldout.point(p)
        };
        let mut s = crate::metrics::ErrorSums::new(f.encoding);
        for (d, v) in d.iter().zip(v) {
            let c = f
                .representation
                .reconstruct_direction(&f.points, p, *d)
                .map_err(|e| e.to_string())?;
            s.add(c, *v);
        }
        total.merge(&s);
        per_point.push(serde_json::json!({"point": p, "pairs": s.n / 3, "psnr_db": finite_or_null(s.psnr_db()), "psnr_linear_db": finite_or_null(s.psnr_linear_db()), "rmse": finite_or_null(s.rmse())}));
    }
    // Image PSNR (display values, within the foreground) and SSIM of rendered views against
    // the photographs (dataset) or the exact colours rendered alike (scene).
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
            into_display(f.encoding, &mut colours);
            let img = render_points(&f.points, &colours, &cam, params);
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
        let mut colours = vec![[0.0f32; 3]; f.points.len()];
        for (i, c) in cams.iter().enumerate() {
            f.representation
                .par_reconstruct_all(&f.points, c.position, &mut colours)
                .map_err(|e| e.to_string())?;
            into_display(f.encoding, &mut colours);
            let img = render_points(&f.points, &colours, c, params);
            let truth = render_points(&f.points, &truth_colours(s, c.position), c, params);
            images.push(ImageScore::new(format!("camera {i}"), &img, &truth));
        }
    }
    let v = serde_json::json!({
        "field": field.display().to_string(),
        "input": input.display().to_string(),
        "split": split,
        "color_space": f.encoding.name(),
        "pairs": total.n / 3,
        "psnr_db": finite_or_null(total.psnr_db()),
        "psnr_linear_db": finite_or_null(total.psnr_linear_db()),
        "rmse": finite_or_null(total.rmse()),
        "image_psnr_db_mean": mean_of(&images, |s| s.psnr_db),
        "image_ssim_mean": mean_of(&images, |s| s.ssim),
        "images": images,
        "points": per_point,
    });
    println!(
        "{}",
        serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?
    );
    Ok(())
}

fn mean_of(scores: &[ImageScore], f: impl Fn(&ImageScore) -> Option<f64>) -> Option<f64> {
    let v: Vec<f64> = scores.iter().filter_map(f).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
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
