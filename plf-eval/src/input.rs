//! What a command reads: a scene file (simulated), a dataset folder (captured), a samples file
//! (`.plfs`) or, for `matrix`, the embedded default scene. Every command dispatches on the one
//! [`Input`].

use std::path::{Path, PathBuf};

use plf_color::ColorEncoding;
use plf_core::glam::Vec3;
use plf_core::{EncodeReport, Encoder, SampleSet, SampleSetBuilder};
use plf_io::capture::{CAPTURE_ENCODING, CaptureOptions, Dataset, Sampling};
use plf_io::part::Part;
use plf_io::plf::{Compression, Field, PointForm, WriteOptions};

use crate::error::{Context, Error, Result};
use crate::matrix::Evaluation;
use crate::scene::{GeometrySpec, Scene, SceneFile, default_scene};
use crate::simulate::{HeldOut, SIMULATION_ENCODING, simulate, simulate_chunks};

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
    /// Turn each point's normal toward the training cameras that see it, where more of them
    /// see it from behind than in front (with a mesh, by its ray test; without, by a depth
    /// map splatted from every point): for normals estimated without a sign, or a mesh whose
    /// patches face inward. Every split (the held-out truth too) is oriented by the same
    /// training cameras; pass it to every command that reads the dataset (encode, matrix,
    /// score) so the field and its truth agree.
    #[arg(long)]
    pub orient_normals: bool,
}

impl DatasetArgs {
    /// The capture options these flags ask for.
    pub fn options(&self) -> CaptureOptions {
        CaptureOptions {
            require_manifest: !self.no_manifest,
            allow_outside: self.allow_outside,
            orient_normals: self.orient_normals,
        }
    }
}

/// Tell what [`CaptureOptions::orient_normals`] did to `d`'s normals, unless `quiet`.
fn report_orientation(d: &Dataset, quiet: bool) {
    if let (Some(o), false) = (d.orientation, quiet) {
        eprintln!("{}: {o}", d.transforms.display());
    }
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

/// How a command lays out the `.plf` files it writes (or, for `matrix`, measures): the form of
/// the points and the compression of what follows the header (`docs/FORMAT.md`).
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct LayoutArgs {
    /// How the points are stored: `f32` (exact, 24 bytes a point) or `compact` (positions on
    /// 3 x 16 bits of the bounding box, normals octahedral on 2 x 16 bits: 10 bytes a point;
    /// positions within half a step, extent / 131070 per axis, normals within 1e-4 rad). A
    /// compact file's field is evaluated on the points it reads back as.
    #[arg(long = "points", value_enum, default_value = "f32")]
    pub points: PointsArg,
    /// Lossless compression of everything after the header: `none`, or `zstd` (one Zstandard
    /// frame, level 19).
    #[arg(long = "compress", value_enum, default_value = "none")]
    pub compress: CompressArg,
    /// The order of the points in the file: `input` (as they came: point i is input point i)
    /// or `morton` (sorted along the Morton curve of their bounding box, so that neighbours,
    /// whose colours are alike, lie side by side and compress together under `--compress
    /// zstd`). Every point keeps its colours bit for bit; only its index changes.
    #[arg(long = "order", value_enum, default_value = "input")]
    pub order: OrderArg,
}

/// `--order`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum OrderArg {
    /// As the points came.
    #[default]
    Input,
    /// Along the Morton (Z-order) curve.
    Morton,
}

/// `--points`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum PointsArg {
    /// Positions and normals as f32 (exact).
    #[default]
    F32,
    /// Positions on 16 bits of the bounding box, normals octahedral on 2 x 16 bits.
    Compact,
}

/// `--compress`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum CompressArg {
    /// Stored as it is.
    #[default]
    None,
    /// One Zstandard frame.
    Zstd,
}

impl From<LayoutArgs> for WriteOptions {
    fn from(a: LayoutArgs) -> Self {
        WriteOptions {
            points: match a.points {
                PointsArg::F32 => PointForm::F32,
                PointsArg::Compact => PointForm::Compact,
            },
            compression: match a.compress {
                CompressArg::None => Compression::None,
                CompressArg::Zstd => Compression::Zstd,
            },
            order: match a.order {
                OrderArg::Input => plf_core::PointOrder::Input,
                OrderArg::Morton => plf_core::PointOrder::Morton,
            },
        }
    }
}

/// A command's input, told apart by its path: a folder is a dataset, `.toml` a scene file,
/// anything else a samples file; no path is the embedded default scene (scenes/sphere.toml).
#[derive(Debug, Clone)]
pub enum Input {
    /// The embedded reference sphere.
    Embedded,
    /// A scene file, simulated.
    Scene(PathBuf),
    /// A dataset folder (NeRF-synthetic layout), captured.
    Dataset(PathBuf, CaptureOptions),
    /// A samples file written by `capture`.
    Samples(PathBuf),
}

/// Every eighth sample of each point in a samples file is held out when a matrix or a score
/// needs ground truth the fit did not see.
pub const SAMPLES_HOLDOUT_EVERY: usize = 8;

impl Input {
    /// The input at `path` (or the embedded scene).
    pub fn new(path: Option<&Path>, dataset: &DatasetArgs) -> Self {
        match path {
            None => Self::Embedded,
            Some(p) if p.is_dir() => Self::Dataset(p.to_path_buf(), dataset.options()),
            Some(p) if p.extension().is_some_and(|e| e == "toml") => Self::Scene(p.to_path_buf()),
            Some(p) => Self::Samples(p.to_path_buf()),
        }
    }

    /// The files reading this input may read, so that an output can be refused when it is one
    /// of them: a dataset's files, a scene and its mesh, or the samples file.
    pub fn files(&self) -> Vec<PathBuf> {
        match self {
            Self::Embedded => Vec::new(),
            Self::Dataset(p, _) => plf_io::capture::dataset_files(p),
            Self::Samples(p) => vec![p.clone()],
            Self::Scene(p) => {
                let mut files = vec![p.clone()];
                if let Ok(f) = SceneFile::load(p)
                    && let GeometrySpec::Mesh { path, .. } = &f.geometry
                {
                    files.push(p.parent().unwrap_or(Path::new(".")).join(path));
                }
                files
            }
        }
    }

    /// The scene this input simulates, checked for memory when simulated `chunk` points at a
    /// time (`usize::MAX`: at once); `None` for a dataset or samples file.
    ///
    /// # Errors
    /// The scene's error, naming the file, the field and its line.
    pub fn scene(&self, chunk: usize) -> Result<Option<Scene>> {
        Ok(match self {
            Self::Embedded => Some(default_scene()?),
            Self::Scene(p) => Some(load_scene(p, chunk)?),
            _ => None,
        })
    }

    /// The scene of a scene input (as [`Input::scene`]), or a usage error naming the input.
    fn simulated(&self, chunk: usize) -> Result<Scene> {
        self.scene(chunk)?
            .ok_or_else(|| Error::usage(format!("{self}: not a scene file (.toml)")))
    }

    /// Encode this input with `encoder` into a field in `encoding`, `chunk` points at a time
    /// (one chunk's samples in memory; a samples file is read whole): a dataset's train split
    /// captured, a scene simulated. Every colour is converted from the source's encoding.
    ///
    /// # Errors
    /// The input's error or the encode's, naming the file and the point.
    pub fn encode(
        &self,
        encoder: &dyn Encoder,
        chunk: usize,
        quiet: bool,
        encoding: ColorEncoding,
    ) -> Result<(Field, EncodeReport)> {
        let at = self.to_string();
        let encode = |chunks: &mut dyn Iterator<Item = plf_core::Result<SampleSet>>,
                      points: usize,
                      source: String,
                      from: ColorEncoding| {
            encode_sample_chunks(encoder, chunks, points, source, from, encoding, quiet)
                .input_at(&at)
        };
        if let Self::Dataset(p, opts) = self {
            let d = Dataset::load_with(p, "train", opts)?;
            report_orientation(&d, quiet);
            let mut chunks = d.capture_chunks(chunk);
            let mut failed = None;
            let source = capture_source(p, "train");
            let out = encode(
                &mut sets_until_error(&mut chunks, &mut failed),
                d.positions.len(),
                source,
                CAPTURE_ENCODING,
            )?;
            if let Some(e) = failed {
                return Err(e.into());
            }
            let r = chunks.report();
            for w in r.warnings() {
                eprintln!("warning: {}: {w}", p.display());
            }
            if !quiet {
                eprintln!(
                    "captured {} samples ({} facing, {} frame, {} alpha, {} depth removed)",
                    r.samples, r.facing, r.frame, r.alpha, r.depth
                );
            }
            Ok(out)
        } else if let Self::Samples(p) = self {
            let file = plf_io::samples::read_samples(p)?;
            let n = file.set.point_count();
            encode(
                &mut std::iter::once(Ok(file.set)),
                n,
                file.source,
                file.encoding,
            )
        } else {
            let s = self.simulated(chunk)?;
            let mut chunks = simulate_chunks(&s, chunk, quiet);
            let source = simulation_source(&s, self);
            let mut samples = chunks.by_ref().map(|c| c.map(|c| c.samples));
            let out = encode(&mut samples, s.len(), source, SIMULATION_ENCODING)?;
            for w in &chunks.report().warnings {
                eprintln!("warning: {w}");
            }
            Ok(out)
        }
    }

    /// Encode shard `index` of `shards` of this input's points (contiguous ranges,
    /// [`plf_io::part::shard_range`]) with `encoder` (parsed from `spec` and `options`) into a
    /// part: the fits of the shard's points, the input's identity ([`scene_identity`],
    /// [`dataset_identity`] or [`samples_identity`]) and everything a merge checks. Only the
    /// shard's points are simulated, captured or fitted (a capture still reads every image: any
    /// camera may see them).
    ///
    /// # Errors
    /// The input's error or the encode's, naming the file and the point (in the whole input).
    #[allow(clippy::too_many_arguments)]
    pub fn encode_shard(
        &self,
        encoder: &dyn Encoder,
        spec: &str,
        options: &plf_core::SpecOptions,
        (index, shards): (u32, u32),
        chunk: usize,
        quiet: bool,
        encoding: ColorEncoding,
    ) -> Result<Part> {
        let at = self.to_string();
        let fit = |chunks: &mut dyn Iterator<Item = plf_core::Result<SampleSet>>,
                   range: std::ops::Range<usize>,
                   from: ColorEncoding| {
            let b = crate::progress::bar("encode", "points", range.len(), quiet);
            let mut converted =
                chunks.map(|c| c.and_then(|s| s.map_values(|v| from.convert(encoding, v))));
            let out = encoder
                .encode_fits(&mut converted, range.start, &|k| b.inc(k as u64))
                .input_at(&at);
            b.finish_and_clear();
            out
        };
        let (total, source, input, (fits, cloud, report)) = if let Self::Dataset(p, opts) = self {
            let d = Dataset::load_with(p, "train", opts)?;
            report_orientation(&d, quiet);
            let n = d.positions.len();
            let range = plf_io::part::shard_range(index, shards, n);
            let mut chunks = d.capture_chunks_in(range.clone(), chunk);
            let mut failed = None;
            let out = fit(
                &mut sets_until_error(&mut chunks, &mut failed),
                range,
                CAPTURE_ENCODING,
            )?;
            if let Some(e) = failed {
                return Err(e.into());
            }
            (n, capture_source(p, "train"), dataset_identity(&d), out)
        } else if let Self::Samples(p) = self {
            let file = plf_io::samples::read_samples(p)?;
            let n = file.set.point_count();
            let range = plf_io::part::shard_range(index, shards, n);
            let id = samples_identity(&file.set, &file.source);
            let out = fit(
                &mut std::iter::once(Ok(file.set.range(range.clone()))),
                range,
                file.encoding,
            )?;
            (n, file.source, id, out)
        } else {
            let s = self.simulated(chunk)?;
            let n = s.len();
            let range = plf_io::part::shard_range(index, shards, n);
            let mut chunks = crate::simulate::simulate_chunks_in(&s, range.clone(), chunk, quiet);
            let mut samples = chunks.by_ref().map(|c| c.map(|c| c.samples));
            let out = fit(&mut samples, range, SIMULATION_ENCODING)?;
            (n, simulation_source(&s, self), scene_identity(&s), out)
        };
        let range = plf_io::part::shard_range(index, shards, total);
        Ok(Part {
            kind: encoder.kind().to_owned(),
            spec: spec.to_owned(),
            options: options.to_string(),
            encoding,
            source,
            input,
            total_points: total as u64,
            index,
            shards,
            start: range.start as u64,
            end: range.end as u64,
            report: Part::report_fields(&report),
            positions: cloud.positions().iter().map(|p| p.to_array()).collect(),
            normals: cloud.normals().iter().map(|p| p.to_array()).collect(),
            fits,
        })
    }

    /// What a matrix or a score runs on, every colour in `encoding`: a scene simulated
    /// (training samples and held-out truth), a dataset's train split captured with `split`
    /// captured as the truth (at the nearest pixel), or a samples file with every
    /// [`SAMPLES_HOLDOUT_EVERY`]th sample of each point held out. Returns the scene too, for
    /// images.
    ///
    /// # Errors
    /// The input's error, naming the file.
    pub fn evaluation(
        &self,
        split: &str,
        quiet: bool,
        encoding: ColorEncoding,
    ) -> Result<(Evaluation, Option<Scene>)> {
        let name = self.to_string();
        match self {
            Self::Dataset(p, opts) => {
                let train = Dataset::load_with(p, "train", opts)?;
                report_orientation(&train, quiet);
                let (samples, _, r) = train.capture()?;
                let samples = samples
                    .map_values(|v| CAPTURE_ENCODING.convert(encoding, v))
                    .input_at(&name)?;
                for w in r.warnings() {
                    eprintln!("warning: {name} (train): {w}");
                }
                // The same points, oriented (if asked) by the same training cameras: the
                // train split's normals, not a second orientation.
                let given = CaptureOptions {
                    orient_normals: false,
                    ..*opts
                };
                let mut test = Dataset::load_with(p, split, &given)?;
                if opts.orient_normals {
                    test.normals.clone_from(&train.normals);
                    test.orientation = train.orientation;
                }
                test.sampling = Sampling::GroundTruth;
                let (truth, views, _) = test.capture()?;
                let heldout = heldout_of(&truth, views).into_encoding(CAPTURE_ENCODING, encoding);
                let e = Evaluation {
                    name,
                    samples,
                    heldout,
                    encoding,
                    photographs: test.views,
                };
                Ok((e, None))
            }
            Self::Samples(p) => {
                let file = plf_io::samples::read_samples(p)?;
                let set = file
                    .set
                    .map_values(|v| file.encoding.convert(encoding, v))
                    .input_at(&name)?;
                let (samples, truth) = hold_out(&set).input_at(&name)?;
                let e = Evaluation {
                    name,
                    samples,
                    heldout: heldout_of(&truth, Vec::new()),
                    encoding,
                    photographs: Vec::new(),
                };
                Ok((e, None))
            }
            _ => {
                let s = self.simulated(usize::MAX)?;
                let sim = simulate(&s, quiet)
                    .and_then(|sim| sim.into_encoding(encoding))
                    .input_at(format!("scene `{}`", s.file.name))?;
                for w in &sim.report.warnings {
                    eprintln!("warning: {w}");
                }
                let e = Evaluation {
                    name: s.file.name.clone(),
                    samples: sim.samples,
                    heldout: sim.heldout,
                    encoding,
                    photographs: Vec::new(),
                };
                Ok((e, Some(s)))
            }
        }
    }
}

impl std::fmt::Display for Input {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Embedded => f.write_str("scenes/sphere.toml (embedded)"),
            Self::Scene(p) | Self::Dataset(p, _) | Self::Samples(p) => {
                write!(f, "{}", p.display())
            }
        }
    }
}

/// Encode chunks of samples (`points` in all, for the progress bar) whose colours are in `from`
/// into a field in `to` with `encoder`, recording `source` in the field: the one encode path of
/// `encode`, the matrix-free commands and the language bindings, so that the same samples give
/// the same file whichever calls it.
///
/// # Errors
/// The first chunk's error or the encode's, naming the point.
pub fn encode_sample_chunks(
    encoder: &dyn Encoder,
    chunks: &mut dyn Iterator<Item = plf_core::Result<SampleSet>>,
    points: usize,
    source: String,
    from: ColorEncoding,
    to: ColorEncoding,
    quiet: bool,
) -> plf_core::Result<(Field, EncodeReport)> {
    let b = crate::progress::bar("encode", "points", points, quiet);
    let mut converted = chunks.map(|c| c.and_then(|s| s.map_values(|v| from.convert(to, v))));
    let (representation, points, report) =
        encoder.encode_chunks(&mut converted, &|k| b.inc(k as u64))?;
    b.finish_and_clear();
    let field = Field {
        points,
        representation,
        source,
        encoding: to,
    };
    Ok((field, report))
}

/// The sample sets of capture chunks, ending at the first error, which is kept in `failed`
/// (an I/O or format error of the dataset, returned as it is once the encode has stopped).
fn sets_until_error<'a>(
    chunks: &'a mut plf_io::capture::CaptureChunks<'_>,
    failed: &'a mut Option<plf_io::IoError>,
) -> impl Iterator<Item = plf_core::Result<SampleSet>> + 'a {
    chunks.map_while(move |c| match c {
        Ok((set, _)) => Some(Ok(set)),
        Err(e) => {
            *failed = Some(e);
            None
        }
    })
}

/// CRC-32 of the bits of vectors, in order.
fn vec3_digest(h: &mut crc32fast::Hasher, v: &[Vec3]) {
    for p in v {
        for c in p.to_array() {
            h.update(&c.to_le_bytes());
        }
    }
}

fn identity(parts: &[(&str, u32, usize)]) -> String {
    parts
        .iter()
        .map(|(what, crc, n)| format!("{what} {n} crc32 {crc:08x}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The identity of a scene input, the same on every machine: CRC-32s of its points
/// (positions and normals), of its cameras (centres and axes) and of its description (the
/// parsed scene file: geometry, material, lights, camera layout).
pub fn scene_identity(s: &Scene) -> String {
    let mut pts = crc32fast::Hasher::new();
    vec3_digest(&mut pts, &s.positions);
    vec3_digest(&mut pts, &s.normals);
    let mut cams = crc32fast::Hasher::new();
    for c in &s.cameras {
        vec3_digest(&mut cams, &[c.position, c.right, c.up, c.forward]);
        cams.update(&c.fov_x.to_le_bytes());
    }
    let desc = crc32fast::hash(format!("{:?}", s.file).as_bytes());
    identity(&[
        ("points", pts.finalize(), s.positions.len()),
        ("cameras", cams.finalize(), s.cameras.len()),
        ("scene", desc, 1),
    ])
}

/// The identity of a dataset input: CRC-32s of its points, of its train cameras (centres, axes,
/// intrinsics) and of its images' pixels.
pub fn dataset_identity(d: &Dataset) -> String {
    let mut pts = crc32fast::Hasher::new();
    vec3_digest(&mut pts, &d.positions);
    vec3_digest(&mut pts, &d.normals);
    let (mut cams, mut pixels) = (crc32fast::Hasher::new(), crc32fast::Hasher::new());
    for v in &d.views {
        vec3_digest(&mut cams, &[v.position, v.axes[0], v.axes[1], v.axes[2]]);
        for f in v.focal.iter().chain(&v.centre) {
            cams.update(&f.to_le_bytes());
        }
        pixels.update(v.image.as_raw());
    }
    identity(&[
        ("points", pts.finalize(), d.positions.len()),
        ("cameras", cams.finalize(), d.views.len()),
        ("images", pixels.finalize(), d.views.len()),
    ])
}

/// The identity of a samples file's set: CRC-32s of its points and of its samples.
pub fn samples_identity(set: &SampleSet, source: &str) -> String {
    let mut pts = crc32fast::Hasher::new();
    vec3_digest(&mut pts, set.points().positions());
    vec3_digest(&mut pts, set.points().normals());
    let mut smp = crc32fast::Hasher::new();
    for i in 0..set.point_count() {
        let (d, v) = set.point_samples(i);
        vec3_digest(&mut smp, d);
        for c in v.iter().flatten() {
            smp.update(&c.to_le_bytes());
        }
        smp.update(&(d.len() as u64).to_le_bytes());
    }
    identity(&[
        ("points", pts.finalize(), set.point_count()),
        ("samples", smp.finalize(), set.sample_count()),
        ("source", crc32fast::hash(source.as_bytes()), 1),
    ])
}

/// The source a field encoded from a dataset's `split` records: `dataset <folder> (<split>)`.
pub fn capture_source(dir: &Path, split: &str) -> String {
    format!("dataset {} ({split})", dir.display())
}

/// The source a field simulated from `input`'s scene records: `scene <name> (<input>)`.
pub fn simulation_source(scene: &Scene, input: &Input) -> String {
    format!("scene {} ({input})", scene.file.name)
}

/// Load a scene file to be simulated `chunk` points at a time (`usize::MAX`: all at once),
/// refusing one whose memory estimate for that exceeds the budget before anything is built.
///
/// # Errors
/// The scene's error, naming the file, the field and its line.
pub fn load_scene(path: &Path, chunk: usize) -> Result<Scene> {
    let f = SceneFile::load(path)?;
    f.check_memory(path, chunk)?;
    Ok(Scene::build(
        f,
        path.parent().unwrap_or(Path::new(".")),
        path,
    )?)
}

/// Held-out truth from captured samples, grouped by `views` when they line up one per sample.
fn heldout_of(truth: &SampleSet, mut views: Vec<u32>) -> HeldOut {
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
    if views.len() != heldout.directions.len() {
        // A sample dropped at the horizon after capture: views no longer line up, so the
        // held-out PSNR is pooled over directions instead of averaged over views.
        views.clear();
    }
    heldout.views = views;
    heldout
}

/// Split each point's samples: every [`SAMPLES_HOLDOUT_EVERY`]th one held out, the rest kept.
fn hold_out(set: &SampleSet) -> plf_core::Result<(SampleSet, SampleSet)> {
    let (mut keep, mut out) = (SampleSetBuilder::new(), SampleSetBuilder::new());
    let cloud = set.points();
    for p in 0..set.point_count() {
        for b in [&mut keep, &mut out] {
            b.push_point(cloud.positions()[p], cloud.normals()[p]);
        }
        let (d, v) = set.point_samples(p);
        for (k, (d, v)) in d.iter().zip(v).enumerate() {
            let b = if k % SAMPLES_HOLDOUT_EVERY == SAMPLES_HOLDOUT_EVERY - 1 {
                &mut out
            } else {
                &mut keep
            };
            b.push_sample(*d, *v);
        }
    }
    Ok((keep.build()?, out.build()?))
}
