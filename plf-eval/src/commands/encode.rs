//! `plf-eval encode`.

use std::path::PathBuf;
use std::time::Instant;

use plf_color::ColorSpace;
use plf_core::SpecOptions;
use plf_io::files::check_output_file;

use crate::backends::{parse_spec, spec_help, split_spec};
use crate::error::{Context, Error, Result};
use crate::input::{CompressArg, DatasetArgs, EncodingArg, Input, LayoutArgs, PointsArg};

/// The options of a specification from the command line: each `-O key=value,...` in order, then
/// the options given by their own flags (`--color`, `--plan`, `--quantize`, `--codebook`,
/// `--budget`: `(option, value)`, unset ones `None`) on top.
///
/// # Errors
/// A usage error naming the malformed option.
pub fn spec_options(options: &[String], flags: &[(&str, Option<String>)]) -> Result<SpecOptions> {
    let mut o = SpecOptions::default();
    for text in options {
        o = o.with(&text.parse()?);
    }
    for (key, value) in flags {
        if let Some(v) = value {
            o.set(key, v);
        }
    }
    Ok(o)
}

/// Encode samples into a .plf file with one backend.
#[derive(Debug, clap::Args)]
#[command(after_long_help = spec_help())]
pub struct Args {
    /// A scene file (.toml, simulated on the fly), a dataset folder (its train split is
    /// captured) or a samples file (.plfs, from `capture`).
    pub input: PathBuf,
    /// The backend specification: svd:MxN:T% (e.g. svd:40x40:20%), svd:MxN:k=K, sh:L:N
    /// (order L, about N sphere directions) or sg:K; see --help for every form. Options may
    /// follow it after a space, as a matrix row's `spec` writes them (`"sg:2 quantize=q8"`);
    /// -O and the option flags override them.
    #[arg(long)]
    pub backend: String,
    /// The backend's options, key=value separated by commas (repeatable): for example
    /// `-O lookup=bilinear,k_max=3` or `-O fit=projection` (the paper's pipeline); --help lists
    /// every backend's.
    #[arg(short = 'O', long = "options", value_name = "KEY=VALUE,...")]
    pub options: Vec<String>,
    /// Colour model (the `color` option): rgb, or yiq (the paper's plan: the budget for Y, the
    /// mean for I and Q).
    #[arg(long)]
    pub color: Option<ColorSpace>,
    /// A budget per channel instead of --color's plan (the `plan` option): `Y:4,I:1,Q:1` or
    /// `R:3,G:3,B:3` (SVD rank caps under the threshold; SH orders, the largest being L).
    #[arg(long)]
    pub plan: Option<String>,
    /// How the coefficients are stored (the `quantize` option): SH and SG
    /// `f32|f16|q8|q6|q5|q4`, SVD `f32|q8|q6|q5|q4` (`docs/FORMAT.md`; q8 keeps the PSNR of the
    /// development capture within 0.01 dB at a third to a quarter of the bytes; f16's error is
    /// relative to each value, for linear-light fields whose highlights widen q8's ranges).
    #[arg(long, value_name = "FORM")]
    pub quantize: Option<String>,
    /// SH only (the `codebook` option): the bands above the mean of every point as the index of
    /// one of N k-means entries.
    #[arg(long, value_name = "N")]
    pub codebook: Option<u32>,
    /// Per-point budgets (the `budget` option): `full`, or `auto:0.5dB` (each point the smallest
    /// order, rank or lobe count whose error on its own samples is within 0.5 dB of the full
    /// budget's).
    #[arg(long, value_name = "RULE")]
    pub budget: Option<String>,
    /// Which values the field is fitted and stored in (recorded in the file).
    #[arg(long = "color-space", value_enum, default_value = "display")]
    pub color_space: EncodingArg,
    /// The .plf file to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Points simulated or captured and fitted at a time: memory holds one chunk's samples,
    /// whatever the number of points times views.
    #[arg(long, default_value_t = 65_536, value_parser = clap::value_parser!(u64).range(1..))]
    pub chunk_points: u64,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// How a dataset folder is read.
    #[command(flatten)]
    pub dataset_args: DatasetArgs,
    /// How the file is laid out.
    #[command(flatten)]
    pub layout: LayoutArgs,
    /// Encode only shard I of N (`--shard 2/8`, I from 0): the I-th of N contiguous point
    /// ranges, the same split on every machine. The output is then a part file (.plfpart)
    /// holding the shard's fits, its range, the input's identity (digests of its points, its
    /// cameras and its description) and the backend's parameters; `plf-eval merge` of every
    /// shard writes the file this command writes without --shard, byte for byte. Only the
    /// shard's points are simulated or captured and fitted; a capture still reads every image.
    /// --points and --compress belong to merge.
    #[arg(long, value_name = "I/N", allow_hyphen_values = true)]
    pub shard: Option<String>,
}

/// `I/N` with `I < N`, `N >= 1`.
///
/// # Errors
/// A usage error naming the value.
pub fn parse_shard(text: &str) -> Result<(u32, u32)> {
    let bad = || {
        Error::usage(format!(
            "--shard `{text}`: expected I/N with 0 <= I < N (e.g. 2/8)"
        ))
    };
    let (i, n) = text.split_once('/').ok_or_else(bad)?;
    let (i, n): (u32, u32) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// Run it.
///
/// # Errors
/// The specification's, the input's, the encode's or the output's error.
pub fn run(a: Args) -> Result<()> {
    let input = Input::new(Some(&a.input), &a.dataset_args);
    check_output_file(&a.output, &input.files())?;
    // The specification's own options first (`--backend "sg:2 quantize=q8"`, as the matrix's
    // `spec` column writes a row), then -O and the flags on top of them.
    let (backend, own) = split_spec(&a.backend);
    let given: Vec<String> = std::iter::once(own)
        .chain(a.options.iter().cloned())
        .collect();
    let options = spec_options(
        &given,
        &[
            ("color", a.color.map(|c| c.to_string())),
            ("plan", a.plan.clone()),
            ("quantize", a.quantize.clone()),
            ("codebook", a.codebook.map(|n| n.to_string())),
            ("budget", a.budget.clone()),
        ],
    )?;
    let encoder = parse_spec(backend, &options)?;
    let t = Instant::now();
    let chunk = usize::try_from(a.chunk_points).unwrap_or(usize::MAX);
    if let Some(shard) = &a.shard {
        let shard = parse_shard(shard)?;
        if a.layout.points != PointsArg::F32 || a.layout.compress != CompressArg::None {
            return Err(Error::usage(
                "--points and --compress lay out the merged file: give them to `plf-eval merge`, not to a shard",
            ));
        }
        let part = input.encode_shard(
            encoder.as_ref(),
            backend,
            &options,
            shard,
            chunk,
            a.quiet,
            a.color_space.into(),
        )?;
        plf_io::part::write_part(&a.output, &part)?;
        let bytes = std::fs::metadata(&a.output)
            .io_at(a.output.display())?
            .len();
        eprintln!(
            "encoded shard {} of {} (points {}..{} of {}) in {:.2} s: {} = {bytes} bytes",
            part.index,
            part.shards,
            part.start,
            part.end,
            part.total_points,
            t.elapsed().as_secs_f64(),
            a.output.display()
        );
        return Ok(());
    }
    let (field, report) = input.encode(encoder.as_ref(), chunk, a.quiet, a.color_space.into())?;
    let secs = t.elapsed().as_secs_f64();
    plf_io::plf::write_field_with(&a.output, &field, &a.layout.into())?;
    let bytes = std::fs::metadata(&a.output)
        .io_at(a.output.display())?
        .len();
    eprintln!(
        "encoded {} points ({} samples, {} dropped below the horizon, {} without samples) in {secs:.2} s, read and fitted in chunks of {} points, in {} values: {} = {bytes} bytes ({:.1} KiB, {:.1} B/point)",
        report.points,
        report.samples,
        report.dropped_below_horizon,
        report.points_without_samples,
        a.chunk_points,
        field.encoding,
        field.representation.describe(),
        bytes as f64 / 1024.0,
        bytes as f64 / report.points.max(1) as f64
    );
    Ok(())
}
