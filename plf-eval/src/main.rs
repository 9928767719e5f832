//! `plf-eval`: simulate scenes, capture datasets, encode, inspect and export point light fields.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use plf_color::ColorEncoding;
use plf_color::ColorSpace;
use plf_core::SampleSet;
use plf_eval::cli::{DatasetArgs, EncodingArg, input_files, load_scene};
use plf_eval::dataset::write_dataset;
use plf_eval::export::write_splats;
use plf_eval::simulate::{SIMULATION_ENCODING, simulate, simulate_chunks};
use plf_eval::spec::{BackendSpec, SpecOptions, registry};
use plf_io::capture::{CAPTURE_ENCODING, Dataset, dataset_files};
use plf_io::files::{check_output_dir, check_output_file, escape_control};
use plf_io::plf::Field;
use plf_io::samples::{read_samples, write_samples};
use plf_sh::{BandWindow, ShFit};
use plf_svd::Lookup;

/// Point light fields: per-point, view-dependent colour for point renderers.
///
/// A typical path: simulate a scene (or photograph one), encode it with a backend, inspect the
/// file, export it.
///
///   plf-eval simulate scenes/bunny.toml -o /tmp/b
///   plf-eval encode /tmp/b --backend svd:40x40:20% --color rgb -o /tmp/b.plf
///   plf-eval inspect /tmp/b.plf
#[derive(Parser)]
#[command(name = "plf-eval", version, about, verbatim_doc_comment)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum ColorArg {
    /// R, G and B with the same budget.
    Rgb,
    /// The paper's YIQ: the budget for Y, the mean (k = 0, L = 0) for I and Q.
    Yiq,
}

#[derive(Clone, Copy, ValueEnum)]
enum FitArg {
    /// The paper: C = sum W f Y with W = 4 pi / n.
    Projection,
    /// Projection with each direction's cell area as its weight.
    Quadrature,
    /// Damped least squares of the resampled sphere (see --damping).
    LeastSquares,
    /// Regularised least squares of the samples themselves, with a weak pull toward the
    /// resampled sphere where samples are sparse or absent (see --damping, --prior).
    Samples,
}

#[derive(Clone, Copy, ValueEnum)]
enum FillArg {
    /// The paper: the Delaunay interpolant at each cell centre.
    Delaunay,
    /// The grid fitted to the samples by least squares with a membrane penalty (see
    /// --smoothing): noise and hull extrapolation do not turn into rank.
    LeastSquares,
}

#[derive(Clone, Copy, ValueEnum)]
enum WindowArg {
    None,
    Hann,
    Lanczos,
}

#[derive(Clone, Copy, ValueEnum)]
enum LookupArg {
    /// The paper: snap to the nearest grid cell.
    Nearest,
    /// Bilinear between the four nearest cells.
    Bilinear,
}

#[derive(Clone, Copy, ValueEnum)]
enum FormatArg {
    /// Gaussian-splatting PLY in display values: SH fields of order <= 3 in display values
    /// exactly, any other field refitted to degree-3 SH from its reconstruction.
    #[value(name = "3dgs")]
    Gs,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scene file: per point and camera, the colour seen, computing only the effects
    /// the scene lists. Prints the per-effect report; with -o, also writes the scene as a capture
    /// dataset (points.ply, mesh.ply, transforms_*.json, images).
    Simulate {
        /// The scene file (TOML; see scenes/README.md).
        scene: PathBuf,
        /// Write the dataset into this folder (NeRF-synthetic layout).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Print the report as JSON instead of a Markdown table.
        #[arg(long)]
        json: bool,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Capture samples from a dataset folder (NeRF-synthetic layout): per point and camera,
    /// projection, facing, alpha and depth tests, bilinear sample. Prints what each test removed.
    Capture {
        /// The dataset folder.
        dataset: PathBuf,
        /// Which transforms file: train, val or test.
        #[arg(long, default_value = "train")]
        split: String,
        /// The samples file to write (.plfs), for `encode`.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        dataset_args: DatasetArgs,
    },
    /// Encode samples into a .plf file with one backend.
    Encode {
        /// A scene file (.toml, simulated on the fly), a dataset folder (its train split is
        /// captured) or a samples file (.plfs, from `capture`).
        input: PathBuf,
        /// svd:MxN:T% (e.g. svd:40x40:20%), svd:MxN:k=K, or sh:L:N (order L, about N sphere
        /// directions; the nearest subdivision level is used).
        #[arg(long)]
        backend: String,
        /// Colour model.
        #[arg(long, value_enum, default_value = "rgb")]
        color: ColorArg,
        /// SVD reconstruction lookup.
        #[arg(long, value_enum, default_value = "nearest")]
        lookup: LookupArg,
        /// SVD: cap the rank of every channel.
        #[arg(long)]
        k_max: Option<u32>,
        /// SVD grid fill (the paper's is delaunay; least-squares measured better on the
        /// development capture, see BENCHMARKS.md).
        #[arg(long, value_enum, default_value = "least-squares")]
        fill: FillArg,
        /// SVD least-squares fill: the membrane weight (about the integral of |grad g|^2).
        #[arg(long, default_value_t = plf_svd::GridFill::DEFAULT_SMOOTHING)]
        smoothing: f64,
        /// SH fit (the paper's is projection; samples measured better on the development
        /// capture, see BENCHMARKS.md).
        #[arg(long, value_enum, default_value = "samples")]
        fit: FitArg,
        /// SH Laplacian damping of least-squares and samples (default 1e-4).
        #[arg(long)]
        damping: Option<f64>,
        /// SH samples fit: weight of the resampled sphere, in samples' worth (0 is ridge least
        /// squares on the samples alone).
        #[arg(long, default_value_t = ShFit::DEFAULT_PRIOR)]
        prior: f64,
        /// A budget per channel instead of --color's plan: `Y:4,I:1,Q:1` or `R:3,G:3,B:3` (SVD
        /// rank caps under the threshold; SH orders, the largest being the backend's L).
        #[arg(long)]
        plan: Option<String>,
        /// SH band window.
        #[arg(long, value_enum, default_value = "none")]
        window: WindowArg,
        /// Which values the field is fitted and stored in (recorded in the file).
        #[arg(long = "color-space", value_enum, default_value = "display")]
        color_space: EncodingArg,
        /// The .plf file to write.
        #[arg(short, long)]
        output: PathBuf,
        /// Points simulated or captured and fitted at a time: memory holds one chunk's
        /// samples, whatever the number of points times views.
        #[arg(long, default_value_t = 65_536, value_parser = clap::value_parser!(u64).range(1..))]
        chunk_points: u64,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
        #[command(flatten)]
        dataset_args: DatasetArgs,
    },
    /// Show a .plf file: header, kind, parameters, size, and per-channel rank or order.
    Inspect {
        /// The .plf file.
        field: PathBuf,
        /// JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// The accuracy, size and time matrix (the paper's Figure 3 with accuracy and time added)
    /// over every backend combination. Writes matrix.md, matrix.csv, matrix.json, the plots
    /// psnr_vs_time and psnr_vs_size (PNG and SVG) and, for a scene, comparison images from a
    /// held-out camera; prints the Markdown table.
    Matrix {
        /// A scene file (.toml) or a dataset folder (train split fitted, test split scored).
        /// Without it, the embedded reference sphere (scenes/sphere.toml).
        input: Option<PathBuf>,
        /// A MATRIX.toml choosing other rows ([[rows]] backend = "svd:40x40:20%", color = "rgb",
        /// and optionally lookup, fit, damping, window).
        #[arg(long)]
        spec: Option<PathBuf>,
        /// Output folder.
        #[arg(short, long, default_value = "out/matrix")]
        output: PathBuf,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
        /// Which values every row is fitted and stored in (the headline PSNR is on display
        /// values either way).
        #[arg(long = "color-space", value_enum, default_value = "display")]
        color_space: EncodingArg,
        #[command(flatten)]
        dataset_args: DatasetArgs,
    },
    /// Render a field with the CPU point renderer (visibility splatting, blending within
    /// epsilon, normalisation) for every camera of a transforms file; one PNG per frame, named
    /// after the frame's file_path.
    Render {
        /// The .plf file.
        field: PathBuf,
        /// A transforms_*.json (camera_angle_x and frames of camera-to-world matrices).
        #[arg(long)]
        cameras: PathBuf,
        /// Image size, WxH.
        #[arg(long, default_value = "256x256")]
        size: String,
        /// Output folder.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Score a field against ground truth: per-point PSNR and RMSE over every (point, view) pair
    /// of a split where the point is seen (from the simulator for a scene, from the photographs
    /// for a dataset), and image PSNR of rendered views within the foreground; JSON on stdout.
    Score {
        /// The .plf file.
        field: PathBuf,
        /// The scene file or dataset folder the field was encoded from.
        input: PathBuf,
        /// The split: test (held-out) or train.
        #[arg(long, default_value = "test")]
        split: String,
        #[command(flatten)]
        dataset_args: DatasetArgs,
    },
    /// Batch reconstruction at scale: fields of N points (a fitted sphere tiled) for SH l = 2,
    /// 3, 4, 8 and SVD 40x40 20 % (RGB); one thread and all threads, median of repeated runs
    /// after a warm-up, beside this machine's streaming read bandwidth. With --scale: the sphere
    /// scene simulated and encoded (SH l = 2, in chunks of 65,536 points) at 100,000, 300,000
    /// and 1,000,000 points, with time and peak memory of each (each size in its own process).
    Bench {
        /// Points per field (at least 1).
        #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u64).range(1..))]
        points: u64,
        /// JSON instead of a Markdown table.
        #[arg(long)]
        json: bool,
        /// Run the end-to-end scale bench instead.
        #[arg(long)]
        scale: bool,
        /// Internal: one size of the scale bench, in this process.
        #[arg(long, hide = true)]
        scale_one: Option<usize>,
        /// Backends to time instead of the default five (repeatable), in `encode --backend`
        /// syntax: `sh:L:N`, `svd:MxN:T%`, `svd:MxN:k=K`.
        #[arg(long = "spec", value_name = "SPEC")]
        specs: Vec<String>,
    },
    /// Export a field for other tools.
    Export {
        /// The .plf file.
        field: PathBuf,
        /// Output format.
        #[arg(long, value_enum)]
        format: FormatArg,
        /// The file to write.
        #[arg(short, long)]
        output: PathBuf,
    },
}

/// Encode an input chunk by chunk: a dataset's train split captured, or a scene simulated,
/// `chunk` points at a time (one chunk's samples in memory), or a samples file read whole.
/// Every colour is converted from the source's encoding (a dataset's display values, a scene's
/// linear radiance, a samples file's recorded encoding) to `encoding`, the field's.
/// Returns the field, its cloud, the encode report and a description of the source.
fn encode_input(
    input: &Path,
    spec: &BackendSpec,
    chunk: usize,
    quiet: bool,
    dataset_args: &DatasetArgs,
    encoding: ColorEncoding,
) -> Result<(Field, plf_core::EncodeReport), String> {
    let encode = |chunks: &mut dyn Iterator<Item = plf_core::Result<SampleSet>>,
                  points: usize,
                  source: String,
                  from: ColorEncoding| {
        let b = bar(points, quiet);
        let mut converted =
            chunks.map(|c| c.and_then(|s| s.map_values(|v| from.convert(encoding, v))));
        let (repr, cloud, report) = spec
            .encode_chunks(&mut converted, &|k| b.inc(k as u64))
            .map_err(|e| format!("{}: {e}", input.display()))?;
        b.finish_and_clear();
        let field = Field {
            points: cloud,
            representation: repr,
            source,
            encoding,
        };
        Ok::<_, String>((field, report))
    };
    if input.is_dir() {
        let d = Dataset::load_with(input, "train", &dataset_args.options())
            .map_err(|e| e.to_string())?;
        let mut chunks = d.capture_chunks(chunk);
        let mut failed = None;
        let mut samples = chunks.by_ref().map_while(|c| match c {
            Ok((set, _)) => Some(Ok(set)),
            Err(e) => {
                failed = Some(e);
                None
            }
        });
        let source = format!("dataset {} (train)", input.display());
        let out = encode(&mut samples, d.positions.len(), source, CAPTURE_ENCODING)?;
        if let Some(e) = failed {
            return Err(e.to_string());
        }
        let r = chunks.report();
        for w in r.warnings() {
            eprintln!("warning: {}: {w}", input.display());
        }
        if !quiet {
            eprintln!(
                "captured {} samples ({} facing, {} frame, {} alpha, {} depth removed)",
                r.samples, r.facing, r.frame, r.alpha, r.depth
            );
        }
        Ok(out)
    } else if input.extension().is_some_and(|e| e == "toml") {
        let s = load_scene(input, chunk)?;
        let mut chunks = simulate_chunks(&s, chunk, true);
        let source = format!("scene {} ({})", s.file.name, input.display());
        let mut samples = chunks.by_ref().map(|c| c.map(|c| c.samples));
        let out = encode(&mut samples, s.len(), source, SIMULATION_ENCODING)?;
        for w in &chunks.report().warnings {
            eprintln!("warning: {w}");
        }
        Ok(out)
    } else {
        let file = read_samples(input).map_err(|e| e.to_string())?;
        let n = file.set.point_count();
        encode(
            &mut std::iter::once(Ok(file.set)),
            n,
            file.source,
            file.encoding,
        )
    }
}

fn bar(len: usize, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len as u64);
    if let Ok(s) =
        ProgressStyle::with_template("encode [{bar:40}] {pos}/{len} points {elapsed} (eta {eta})")
    {
        b.set_style(s.progress_chars("=> "));
    }
    b
}

fn inspect(path: &Path, json: bool) -> Result<(), String> {
    let head = plf_io::read_header(path).map_err(|e| e.to_string())?;
    let field = plf_io::read_field(path, &registry()).map_err(|e| e.to_string())?;
    let repr = field.representation.as_ref();
    // Each channel's figures as the backend reports them (ranks, orders), integers as such.
    let channels: Vec<serde_json::Value> = repr
        .channel_summary()
        .iter()
        .map(|c| {
            let mut o = serde_json::Map::new();
            o.insert("channel".into(), c.channel.into());
            for (name, v) in &c.figures {
                let v = if v.fract() == 0.0 && v.abs() < 1e15 {
                    serde_json::json!(*v as i64)
                } else {
                    serde_json::json!(v)
                };
                o.insert((*name).into(), v);
            }
            serde_json::Value::Object(o)
        })
        .collect();
    let n = head.points.max(1);
    let v = serde_json::json!({
        "file": path.display().to_string(),
        "format_version": head.version,
        "kind": head.kind,
        "parameters": head.parameters,
        "source": head.source,
        "color_space": head.encoding.name(),
        "points": head.points,
        "file_bytes": head.file_bytes,
        "file_kib": head.file_bytes as f64 / 1024.0,
        "bytes_per_point": head.file_bytes as f64 / n as f64,
        "payload_bytes": head.payload_bytes,
        "channels": channels,
    });
    if json {
        let text = serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?;
        println!("{}", plf_io::files::escape_json_for_terminal(&text));
    } else {
        // The strings come from the file: shown with control characters escaped.
        println!(
            "{}: .plf version {}, kind `{}`",
            escape_control(&path.display().to_string(), false),
            head.version,
            head.kind
        );
        println!("  parameters: {}", escape_control(&head.parameters, false));
        println!("  source:     {}", escape_control(&head.source, false));
        println!(
            "  values:     {} ({})",
            head.encoding,
            match head.encoding {
                ColorEncoding::Display => "sRGB-encoded display values, shown as they are",
                ColorEncoding::Linear => "linear light, sRGB-encoded for display",
            }
        );
        println!("  points:     {}", head.points);
        println!(
            "  size:       {} bytes = {:.1} KiB, {:.1} bytes per point (payload {} bytes)",
            head.file_bytes,
            head.file_bytes as f64 / 1024.0,
            head.file_bytes as f64 / n as f64,
            head.payload_bytes
        );
        for c in &channels {
            println!("  channel:    {c}");
        }
    }
    Ok(())
}

fn bench_cmd(
    points: usize,
    json: bool,
    scale: bool,
    scale_one: Option<usize>,
    specs: &[String],
) -> Result<(), String> {
    use plf_eval::bench;
    if let Some(n) = scale_one {
        let t = Instant::now();
        let (sim_s, enc_s, samples) = bench::scale_once(n)?;
        let v = serde_json::json!({"points": n, "samples": samples, "simulate_s": sim_s, "encode_s": enc_s, "total_s": t.elapsed().as_secs_f64(), "peak_rss_bytes": bench::peak_rss_bytes()});
        println!("{v}");
        return Ok(());
    }
    if scale {
        let exe = std::env::current_exe().map_err(|e| e.to_string())?;
        let mut rows = Vec::new();
        for n in [100_000usize, 300_000, 1_000_000] {
            let out = std::process::Command::new(&exe)
                .args(["bench", "--scale-one", &n.to_string()])
                .output()
                .map_err(|e| e.to_string())?;
            if !out.status.success() {
                return Err(format!(
                    "scale run at {n} points failed: {}",
                    String::from_utf8_lossy(&out.stderr)
                ));
            }
            let v: serde_json::Value =
                serde_json::from_slice(&out.stdout).map_err(|e| e.to_string())?;
            rows.push(v);
        }
        if json {
            println!(
                "{}",
                serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?
            );
        } else {
            println!(
                "| points | samples | simulate s | encode s | total s | peak RSS MiB |\n|---:|---:|---:|---:|---:|---:|"
            );
            for r in &rows {
                println!(
                    "| {} | {} | {:.1} | {:.1} | {:.1} | {:.0} |",
                    r["points"],
                    r["samples"],
                    r["simulate_s"].as_f64().unwrap_or(f64::NAN),
                    r["encode_s"].as_f64().unwrap_or(f64::NAN),
                    r["total_s"].as_f64().unwrap_or(f64::NAN),
                    r["peak_rss_bytes"].as_f64().unwrap_or(f64::NAN) / 1048576.0
                );
            }
        }
        return Ok(());
    }
    let specs: Vec<&str> = if specs.is_empty() {
        bench::DEFAULT_SPECS.to_vec()
    } else {
        specs.iter().map(String::as_str).collect()
    };
    let (rows, stream) = bench::bench(points, &specs)?;
    if json {
        let v = serde_json::json!({"threads": rayon::current_num_threads(), "stream_gb_s_1t": stream.0, "stream_gb_s_all": stream.1, "rows": rows});
        println!(
            "{}",
            serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?
        );
    } else {
        print!(
            "{}",
            bench::to_markdown(&rows, stream, rayon::current_num_threads())
        );
    }
    Ok(())
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::Simulate {
            scene,
            output,
            json,
            quiet,
        } => {
            if let Some(dir) = &output {
                check_output_dir(dir, &input_files(&scene)).map_err(|e| e.to_string())?;
            }
            // The whole scene is simulated at once here: its memory is checked for that.
            let s = load_scene(&scene, usize::MAX)?;
            let sim = simulate(&s, quiet).map_err(|e| format!("{}: {e}", scene.display()))?;
            for w in &sim.report.warnings {
                eprintln!("warning: {w}");
            }
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&sim.report).map_err(|e| e.to_string())?
                );
            } else {
                print!("{}", sim.report.to_markdown());
            }
            if let Some(dir) = output {
                let t = Instant::now();
                write_dataset(&s, &dir).map_err(|e| e.to_string())?;
                eprintln!(
                    "wrote {} ({} train and {} test images) in {:.2} s",
                    dir.display(),
                    s.cameras.len(),
                    s.test_cameras.len(),
                    t.elapsed().as_secs_f64()
                );
            }
            Ok(())
        }
        Command::Capture {
            dataset,
            split,
            output,
            dataset_args,
        } => {
            check_output_file(&output, &dataset_files(&dataset)).map_err(|e| e.to_string())?;
            let d = Dataset::load_with(&dataset, &split, &dataset_args.options())
                .map_err(|e| e.to_string())?;
            let (set, _, r) = d.capture().map_err(|e| e.to_string())?;
            for w in r.warnings() {
                eprintln!("warning: {}: {w}", dataset.display());
            }
            println!(
                "{}",
                serde_json::to_string_pretty(&r).map_err(|e| e.to_string())?
            );
            write_samples(
                &output,
                &set,
                &format!("dataset {} ({split})", dataset.display()),
                CAPTURE_ENCODING,
            )
            .map_err(|e| e.to_string())
        }
        Command::Encode {
            input,
            backend,
            color,
            lookup,
            k_max,
            fill,
            smoothing,
            fit,
            damping,
            prior,
            plan,
            window,
            color_space,
            output,
            chunk_points,
            quiet,
            dataset_args,
        } => {
            check_output_file(&output, &input_files(&input)).map_err(|e| e.to_string())?;
            let space = match color {
                ColorArg::Rgb => ColorSpace::Rgb,
                ColorArg::Yiq => ColorSpace::Yiq,
            };
            let opts = SpecOptions {
                lookup: match lookup {
                    LookupArg::Nearest => Lookup::Nearest,
                    LookupArg::Bilinear => Lookup::Bilinear,
                },
                k_max,
                fit: match fit {
                    FitArg::Projection => ShFit::Projection,
                    FitArg::Quadrature => ShFit::Quadrature,
                    FitArg::LeastSquares => ShFit::LeastSquares {
                        damping: damping.unwrap_or(ShFit::DEFAULT_DAMPING),
                    },
                    FitArg::Samples => ShFit::Samples {
                        damping: damping.unwrap_or(ShFit::DEFAULT_SAMPLE_DAMPING),
                        prior,
                    },
                },
                fill: match fill {
                    FillArg::Delaunay => plf_svd::GridFill::Delaunay,
                    FillArg::LeastSquares => plf_svd::GridFill::LeastSquares { smoothing },
                },
                plan: plan
                    .as_deref()
                    .map(str::parse::<plf_color::ChannelPlan>)
                    .transpose()
                    .map_err(|e| e.to_string())?,
                window: match window {
                    WindowArg::None => BandWindow::None,
                    WindowArg::Hann => BandWindow::Hann,
                    WindowArg::Lanczos => BandWindow::Lanczos,
                },
            };
            let spec = BackendSpec::parse(&backend, space, opts)?;
            let t = Instant::now();
            let (field, report) = encode_input(
                &input,
                &spec,
                usize::try_from(chunk_points).unwrap_or(usize::MAX),
                quiet,
                &dataset_args,
                color_space.into(),
            )?;
            let secs = t.elapsed().as_secs_f64();
            plf_io::write_field(&output, &field).map_err(|e| e.to_string())?;
            let bytes = std::fs::metadata(&output).map_err(|e| e.to_string())?.len();
            eprintln!(
                "encoded {} points ({} samples, {} dropped below the horizon, {} without samples) in {secs:.2} s, read and fitted in chunks of {chunk_points} points, in {} values: {} = {bytes} bytes ({:.1} KiB, {:.1} B/point)",
                report.points,
                report.samples,
                report.dropped_below_horizon,
                report.points_without_samples,
                field.encoding,
                field.representation.describe(),
                bytes as f64 / 1024.0,
                bytes as f64 / report.points.max(1) as f64
            );
            Ok(())
        }
        Command::Inspect { field, json } => inspect(&field, json),
        Command::Bench {
            points,
            json,
            scale,
            scale_one,
            specs,
        } => bench_cmd(points as usize, json, scale, scale_one, &specs),
        Command::Matrix {
            input,
            spec,
            output,
            quiet,
            color_space,
            dataset_args,
        } => plf_eval::cli::matrix(
            input.as_deref(),
            spec.as_deref(),
            &output,
            quiet,
            &dataset_args,
            color_space.into(),
        ),
        Command::Render {
            field,
            cameras,
            size,
            output,
        } => plf_eval::cli::render(&field, &cameras, &size, &output),
        Command::Score {
            field,
            input,
            split,
            dataset_args,
        } => plf_eval::cli::score(&field, &input, &split, &dataset_args),
        Command::Export {
            field,
            format,
            output,
        } => {
            check_output_file(&output, &[&field]).map_err(|e| e.to_string())?;
            let f = plf_io::read_field(&field, &registry()).map_err(|e| e.to_string())?;
            match format {
                FormatArg::Gs => {
                    let (splats, method) = plf_eval::export::export_3dgs(&f)
                        .map_err(|e| format!("{}: {e}", field.display()))?;
                    write_splats(&output, &splats).map_err(|e| e.to_string())?;
                    match method {
                        plf_eval::export::ExportMethod::Exact => eprintln!(
                            "wrote {} Gaussians to {}: the field's SH coefficients, converted exactly (display values)",
                            splats.len(),
                            output.display()
                        ),
                        plf_eval::export::ExportMethod::Refitted { reason, rms } => eprintln!(
                            "wrote {} Gaussians to {}: {reason}, so refitted to degree-3 SH in display values from its reconstruction at {} directions per point (RMS refit error {rms:.4})",
                            splats.len(),
                            output.display(),
                            plf_eval::export::REFIT_DIRECTIONS
                        ),
                    }
                }
            }
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Messages may quote untrusted text (file names, strings from files): control
            // characters are shown escaped, never sent to the terminal.
            eprintln!("error: {}", escape_control(&e, true));
            ExitCode::FAILURE
        }
    }
}
