//! The accuracy, size and time matrix of the paper's Figure 3, over every backend combination.

use std::time::Instant;

use plf_color::{ColorEncoding, ColorSpace};
use plf_core::glam::Vec3;
use plf_core::{EncodeReport, Representation};
use plf_io::plf::{Field, to_bytes};
use plf_sh::{BandWindow, ShFit};
use plf_svd::{GridFill, Lookup};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::metrics::ErrorSums;
use crate::simulate::HeldOut;
use crate::spec::{BackendSpec, SpecOptions};

/// One row of a matrix file (`MATRIX.toml`: `[[rows]]` tables with these fields).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RowSpec {
    /// Backend specification (`svd:40x40:20%`, `svd:40x40:k=3`, `sh:4:2560`).
    pub backend: String,
    /// `rgb` or `yiq` (the paper's plan: I and Q mean only).
    pub color: ColorSpace,
    /// SVD lookup: `nearest` (default) or `bilinear`.
    #[serde(default)]
    pub lookup: Option<Lookup>,
    /// SH fit: `samples` (the default, as `encode`'s), `projection` (the paper), `quadrature`
    /// or `least-squares`.
    #[serde(default)]
    pub fit: Option<String>,
    /// SH damping of `least-squares` or `samples` (default 1e-4 for both).
    #[serde(default)]
    pub damping: Option<f64>,
    /// SH `samples` fit: weight of the resampled sphere in samples' worth (default 4; 0 is ridge least
    /// squares on the samples).
    #[serde(default)]
    pub prior: Option<f64>,
    /// SH band window: `none` (default), `hann`, `lanczos`.
    #[serde(default)]
    pub window: Option<BandWindow>,
    /// A budget per channel, `Y:4,I:1,Q:1` or `R:3,G:3,B:3` (replaces `color`'s paper plan):
    /// SVD rank caps, or SH orders whose largest is the backend's L.
    #[serde(default)]
    pub plan: Option<String>,
    /// SVD grid fill: `least-squares` (the default, as `encode`'s) or `delaunay` (the paper).
    #[serde(default)]
    pub fill: Option<String>,
    /// SVD least-squares fill: the membrane weight (default 3e-4).
    #[serde(default)]
    pub smoothing: Option<f64>,
    /// A label for the table instead of the generated one.
    #[serde(default)]
    pub name: Option<String>,
    /// Whether the row is a baseline (drawn as the baseline line on the plots).
    #[serde(default)]
    pub baseline: bool,
}

/// A matrix file: the rows to run.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MatrixFile {
    /// The rows.
    pub rows: Vec<RowSpec>,
}

impl RowSpec {
    /// A row of `backend` in `color` with every option at its default.
    pub fn new(backend: &str, color: ColorSpace) -> Self {
        Self {
            backend: backend.into(),
            color,
            lookup: None,
            fit: None,
            damping: None,
            prior: None,
            window: None,
            plan: None,
            fill: None,
            smoothing: None,
            name: None,
            baseline: false,
        }
    }
}

fn row(backend: &str, color: ColorSpace) -> RowSpec {
    RowSpec::new(backend, color)
}

/// The paper's Figure 3 sizes in KB for the sphere (4,902 points, 144 viewpoints), by row.
pub fn paper_kb(spec: &RowSpec) -> Option<f64> {
    if !spec.is_paper() {
        return None;
    }
    let rgb = spec.color == ColorSpace::Rgb;
    let kb = match spec.backend.as_str() {
        "svd:20x20:10%" => {
            if rgb {
                6166.0
            } else {
                2454.0
            }
        }
        "svd:20x20:20%" => {
            if rgb {
                4827.0
            } else {
                1700.0
            }
        }
        "svd:20x20:30%" => {
            if rgb {
                3709.0
            } else {
                1366.0
            }
        }
        "svd:30x30:10%" => {
            if rgb {
                10844.0
            } else {
                3530.0
            }
        }
        "svd:30x30:20%" => {
            if rgb {
                7045.0
            } else {
                2384.0
            }
        }
        "svd:30x30:30%" => {
            if rgb {
                5380.0
            } else {
                1878.0
            }
        }
        "svd:40x40:20%" => {
            if rgb {
                9272.0
            } else {
                3064.0
            }
        }
        "sh:2:320" | "sh:2:2560" if rgb => 805.0,
        "sh:3:320" if rgb => 1207.0,
        "sh:4:2560" if rgb => 1724.0,
        _ => return None,
    };
    Some(kb)
}

/// The paper's row of a backend specification: the projection fit (SH) or the Delaunay fill
/// (SVD), asked for by name.
pub fn paper_row(backend: &str, color: ColorSpace) -> RowSpec {
    let mut r = RowSpec::new(backend, color);
    if backend.starts_with("sh") {
        r.fit = Some("projection".into());
    } else {
        r.fill = Some("delaunay".into());
    }
    r
}

/// The baselines every matrix carries, so that a reader sees whether a row earns its bytes: the
/// per-point mean colour (view-independent) and ridge least squares of SH orders 2, 3 and 4
/// fitted to the samples themselves (the sample fit with no prior).
pub fn baseline_rows() -> Vec<RowSpec> {
    let mut rows = Vec::new();
    for (l, name) in [
        (0, "baseline: mean colour".to_owned()),
        (
            2,
            "baseline: least-squares SH l=2 on the samples".to_owned(),
        ),
        (
            3,
            "baseline: least-squares SH l=3 on the samples".to_owned(),
        ),
        (
            4,
            "baseline: least-squares SH l=4 on the samples".to_owned(),
        ),
    ] {
        let mut r = RowSpec::new(&format!("sh:{l}:2560"), ColorSpace::Rgb);
        r.fit = Some("samples".into());
        r.prior = Some(0.0);
        r.name = Some(name);
        r.baseline = true;
        rows.push(r);
    }
    rows
}

/// The default matrix: the baselines; every row of the paper's Figure 3 as the paper computes
/// it, then SVD 60x60 and 80x80 (the paper's bunny) and bilinear SVD; the same configurations
/// with the sample-faithful fits (the defaults of `encode`: the SH sample fit, the SVD
/// least-squares fill); SH orders 2 to 8 with each fit; and YIQ, with the paper's plan (chroma
/// mean only) and with chroma budgets.
pub fn default_rows() -> Vec<RowSpec> {
    use ColorSpace::{Rgb, Yiq};
    let mut rows = baseline_rows();
    let figure3 = [
        (20, 10),
        (20, 20),
        (20, 30),
        (30, 10),
        (30, 20),
        (30, 30),
        (40, 20),
    ];
    for (g, t) in figure3 {
        for c in [Rgb, Yiq] {
            rows.push(paper_row(&format!("svd:{g}x{g}:{t}%"), c));
        }
    }
    for s in ["sh:2:320", "sh:2:2560", "sh:3:320", "sh:4:2560"] {
        rows.push(paper_row(s, Rgb));
    }
    for g in [60, 80] {
        for c in [Rgb, Yiq] {
            rows.push(paper_row(&format!("svd:{g}x{g}:10%"), c));
        }
    }
    for c in [Rgb, Yiq] {
        rows.push(RowSpec {
            lookup: Some(Lookup::Bilinear),
            ..paper_row("svd:40x40:20%", c)
        });
    }
    // The sample-faithful fits of the same configurations.
    for (g, t) in figure3 {
        for c in [Rgb, Yiq] {
            rows.push(row(&format!("svd:{g}x{g}:{t}%"), c));
        }
    }
    for c in [Rgb, Yiq] {
        rows.push(RowSpec {
            lookup: Some(Lookup::Bilinear),
            ..row("svd:40x40:20%", c)
        });
    }
    for l in 2..=8 {
        for fit in ["samples", "projection", "quadrature", "least-squares"] {
            if fit == "projection" && (l == 2 || l == 4) {
                continue; // already a paper row
            }
            let mut r = row(&format!("sh:{l}:2560"), Rgb);
            if fit != "samples" {
                r.fit = Some(fit.into());
            }
            rows.push(r);
        }
    }
    for l in [2, 4, 8] {
        rows.push(paper_row(&format!("sh:{l}:2560"), Yiq));
    }
    // YIQ with chroma budgets: the luminance order or rank where the view dependence is, a
    // little for the chroma (the paper's mean-only chroma loses coloured highlights).
    for plan in ["Y:4,I:2,Q:2", "Y:6,I:2,Q:2", "Y:8,I:2,Q:2"] {
        let top = plan[2..3].to_owned();
        rows.push(RowSpec {
            plan: Some(plan.into()),
            ..row(&format!("sh:{top}:2560"), Yiq)
        });
    }
    for plan in ["Y:40,I:1,Q:1", "Y:40,I:2,Q:2"] {
        rows.push(RowSpec {
            plan: Some(plan.into()),
            ..row("svd:40x40:20%", Yiq)
        });
    }
    rows
}

impl RowSpec {
    /// The backend specification with its options.
    ///
    /// # Errors
    /// A message naming the row's backend and what is wrong.
    pub fn spec(&self) -> Result<BackendSpec, String> {
        let fit = match self.fit.as_deref() {
            None | Some("samples") => ShFit::Samples {
                damping: self.damping.unwrap_or(ShFit::DEFAULT_SAMPLE_DAMPING),
                prior: self.prior.unwrap_or(ShFit::DEFAULT_PRIOR),
            },
            Some("projection") => ShFit::Projection,
            Some("quadrature") => ShFit::Quadrature,
            Some("least-squares") => ShFit::LeastSquares {
                damping: self.damping.unwrap_or(ShFit::DEFAULT_DAMPING),
            },
            Some(other) => {
                return Err(format!(
                    "row `{}`: fit `{other}` is not projection, quadrature, least-squares or samples",
                    self.backend
                ));
            }
        };
        let plan = match &self.plan {
            Some(p) => Some(
                p.parse::<plf_color::ChannelPlan>()
                    .map_err(|e| format!("row `{}`: {e}", self.backend))?,
            ),
            None => None,
        };
        let fill = match self.fill.as_deref() {
            Some("delaunay") => GridFill::Delaunay,
            None | Some("least-squares") => GridFill::LeastSquares {
                smoothing: self.smoothing.unwrap_or(GridFill::DEFAULT_SMOOTHING),
            },
            Some(other) => {
                return Err(format!(
                    "row `{}`: fill `{other}` is not delaunay or least-squares",
                    self.backend
                ));
            }
        };
        let opts = SpecOptions {
            lookup: self.lookup.unwrap_or(Lookup::Nearest),
            k_max: None,
            fit,
            window: self.window.unwrap_or(BandWindow::None),
            plan,
            fill,
        };
        BackendSpec::parse(&self.backend, self.color, opts)
    }

    /// Whether the row is the paper's pipeline: nearest lookup, no window, the colour space's
    /// paper plan, and the projection fit (SH) or the Delaunay fill (SVD), asked for by name.
    pub fn is_paper(&self) -> bool {
        let plain = self.lookup.is_none_or(|l| l == Lookup::Nearest)
            && self.window.is_none_or(|w| w == BandWindow::None)
            && self.plan.is_none();
        let method = if self.backend.starts_with("sh") {
            self.fit.as_deref() == Some("projection")
        } else {
            self.fill.as_deref() == Some("delaunay")
        };
        plain && method && !self.baseline
    }

    /// A short label: the row's name, or backend, colour (or plan) and any non-default option.
    pub fn label(&self) -> String {
        if let Some(n) = &self.name {
            return n.clone();
        }
        let mut s = match &self.plan {
            Some(p) => format!("{} {p}", self.backend),
            None => format!("{} {}", self.backend, self.color),
        };
        if let Some(Lookup::Bilinear) = self.lookup {
            s.push_str(" bilinear");
        }
        if self.is_paper() {
            s.push_str(" paper");
            return s;
        }
        if let Some(f) = &self.fit {
            s.push(' ');
            s.push_str(f);
        }
        if let Some(d) = self.damping {
            s.push_str(&format!(" damping={d}"));
        }
        if let Some(p) = self.prior {
            s.push_str(&format!(" prior={p}"));
        }
        if let Some(f) = &self.fill {
            s.push_str(&format!(" fill={f}"));
        }
        if let Some(x) = self.smoothing {
            s.push_str(&format!(" smoothing={x}"));
        }
        if let Some(w) = self.window.filter(|w| *w != BandWindow::None) {
            s.push_str(&format!(" {w:?}").to_lowercase());
        }
        s
    }
}

/// One row's measurements.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RowResult {
    /// Short label.
    pub label: String,
    /// Backend kind (`svd`, `sh`).
    pub backend: String,
    /// The specification as given.
    pub spec: String,
    /// The representation's parameters.
    pub parameters: String,
    /// Colour model (`rgb`, `yiq`).
    pub color: String,
    /// What the row is: `baseline`, `paper` (the paper's pipeline) or `option`.
    pub role: String,
    /// Resampling targets actually used: grid cells (SVD) or sphere directions (SH).
    pub resampling_count: usize,
    /// Bytes of the `.plf` file.
    pub file_bytes: u64,
    /// KiB of the `.plf` file.
    pub file_kib: f64,
    /// File bytes per point.
    pub bytes_per_point: f64,
    /// Mean rank over points and channels (SVD).
    pub mean_rank: Option<f64>,
    /// Largest rank (SVD).
    pub max_rank: Option<u16>,
    /// Wall time of the encode (resample and fit every point, all threads), seconds.
    pub encode_s: f64,
    /// Batch reconstruction of every point for one eye, one thread: median ns per point.
    pub reconstruct_ns_per_point: f64,
    /// The same on every thread of the pool.
    pub reconstruct_ns_per_point_all_threads: f64,
    /// The headline: PSNR at held-out directions on display values (peak 1, clamped), dB: the
    /// mean over held-out views of each view's PSNR when the ground truth comes in views (a
    /// dataset's test split, as image-based papers average over test images), else pooled.
    pub psnr_heldout_db: f64,
    /// PSNR on display values pooled over every held-out direction, dB.
    pub psnr_heldout_pooled_db: f64,
    /// Held-out views averaged in the headline (0: pooled over directions).
    pub heldout_views: usize,
    /// PSNR at held-out directions on linear values (peak 1, clamped), dB.
    pub psnr_heldout_linear_db: f64,
    /// RMSE at held-out directions of the field's values (unclamped).
    pub rmse_heldout: f64,
    /// PSNR at the training directions on display values, dB.
    pub psnr_train_db: f64,
    /// RMSE at the training directions.
    pub rmse_train: f64,
    /// RMSE at held-out directions of the worst point.
    pub worst_point_rmse_heldout: f64,
    /// Index of that point.
    pub worst_point: usize,
    /// The paper's size for this row (Figure 3, sphere only), KB.
    pub paper_kb: Option<f64>,
    /// Our KiB over the paper's KB.
    pub ratio_to_paper: Option<f64>,
    /// On the Pareto front of held-out PSNR against reconstruction time.
    pub pareto_time: bool,
    /// On the Pareto front of held-out PSNR against bytes per point.
    pub pareto_size: bool,
}

/// Median seconds of repeated batch reconstructions over several eyes, after a warm-up.
fn time_batch(
    repr: &dyn Representation,
    cloud: &plf_core::PointCloud,
    eyes: &[Vec3],
    parallel: bool,
) -> plf_core::Result<f64> {
    let mut out = vec![[0.0f32; 3]; cloud.len()];
    let mut run = |eye: Vec3| {
        if parallel {
            repr.par_reconstruct_all(cloud, eye, &mut out)
        } else {
            repr.reconstruct_all(cloud, eye, &mut out)
        }
    };
    // With no eye given, one from outside the unit ball.
    let fallback = [Vec3::new(3.0, 2.0, 4.0)];
    let eyes = if eyes.is_empty() { &fallback[..] } else { eyes };
    for e in eyes {
        run(*e)?;
    }
    let mut times = Vec::new();
    for _ in 0..5 {
        for e in eyes {
            let t = Instant::now();
            run(*e)?;
            times.push(t.elapsed().as_secs_f64());
        }
    }
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}

/// What a matrix runs on: training samples and ground truth at held-out directions.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Name (the scene's, or the dataset folder's).
    pub name: String,
    /// Training samples.
    pub samples: plf_core::SampleSet,
    /// Held-out ground truth, per point.
    pub heldout: HeldOut,
    /// The encoding of the samples and the ground truth, and so of every field fitted.
    pub encoding: ColorEncoding,
}

/// Accuracy of a representation: at held-out directions (pooled, and per held-out view when
/// the ground truth comes in views), at the training directions, and the worst point.
struct Accuracy {
    heldout: ErrorSums,
    per_view: Vec<ErrorSums>,
    train: ErrorSums,
    worst_rmse: f64,
    worst_point: usize,
}

impl Accuracy {
    /// The headline held-out PSNR (display values): the mean over held-out views of each
    /// view's PSNR over the points it sees, as image-based papers average over test images;
    /// pooled over every held-out direction when the truth is not in views (a scene).
    fn headline(&self) -> f64 {
        let views: Vec<f64> = self
            .per_view
            .iter()
            .filter(|s| s.n > 0)
            .map(ErrorSums::psnr_db)
            .collect();
        if views.is_empty() {
            self.heldout.psnr_db()
        } else {
            views.iter().sum::<f64>() / views.len() as f64
        }
    }
}

fn accuracy(repr: &dyn Representation, sim: &Evaluation) -> plf_core::Result<Accuracy> {
    let cloud = sim.samples.points();
    let nv = sim.heldout.view_count();
    let e = sim.encoding;
    /// One point's held-out and training sums, and its held-out pairs by view.
    type PointSums = (ErrorSums, ErrorSums, Vec<(u32, ErrorSums)>);
    let per_point: Vec<PointSums> = (0..cloud.len())
        .into_par_iter()
        .map(|p| {
            let (mut h, mut t) = (ErrorSums::new(e), ErrorSums::new(e));
            let mut views: Vec<(u32, ErrorSums)> = Vec::new();
            let (hd, hv) = sim.heldout.point(p);
            let hviews = sim.heldout.point_views(p);
            for (k, (d, v)) in hd.iter().zip(hv).enumerate() {
                let c = repr.reconstruct_direction(cloud, p, *d)?;
                h.add(c, *v);
                if let Some(&view) = hviews.get(k) {
                    let mut one = ErrorSums::new(e);
                    one.add(c, *v);
                    views.push((view, one));
                }
            }
            let (td, tv) = sim.samples.point_samples(p);
            for (d, v) in td.iter().zip(tv) {
                t.add(repr.reconstruct_direction(cloud, p, *d)?, *v);
            }
            Ok((h, t, views))
        })
        .collect::<plf_core::Result<_>>()?;
    let mut acc = Accuracy {
        heldout: ErrorSums::new(e),
        per_view: vec![ErrorSums::new(e); nv],
        train: ErrorSums::new(e),
        worst_rmse: 0.0,
        worst_point: 0,
    };
    for (p, (ph, pt, views)) in per_point.iter().enumerate() {
        acc.heldout.merge(ph);
        acc.train.merge(pt);
        for (v, s) in views {
            acc.per_view[*v as usize].merge(s);
        }
        let r = ph.rmse();
        if r.is_finite() && r > acc.worst_rmse {
            acc.worst_rmse = r;
            acc.worst_point = p;
        }
    }
    Ok(acc)
}

/// A fitted row: its measurements and its field (kept for the comparison images).
pub struct FittedRow {
    /// Measurements.
    pub result: RowResult,
    /// The fitted representation.
    pub representation: Box<dyn Representation>,
    /// What the encode saw.
    pub report: EncodeReport,
}

/// Run one row.
///
/// # Errors
/// A message naming the row when its specification is invalid or the encode fails.
pub fn run_row(spec: &RowSpec, sim: &Evaluation, eyes: &[Vec3]) -> Result<FittedRow, String> {
    let scene_name = sim.name.as_str();
    let backend = spec.spec()?;
    let t = Instant::now();
    let (repr, report) = backend
        .encode(&sim.samples, &|_| {})
        .map_err(|e| format!("row `{}`: {e}", spec.label()))?;
    let encode_s = t.elapsed().as_secs_f64();
    let cloud = sim.samples.points();
    let field = Field {
        points: cloud.clone(),
        representation: repr,
        source: format!("scene {scene_name}"),
        encoding: sim.encoding,
    };
    let file_bytes = to_bytes(&field, "matrix.plf".as_ref())
        .map_err(|e| e.to_string())?
        .len() as u64;
    let repr = field.representation;
    let n = cloud.len().max(1);
    // Ranks where the backend reports them (SVD), over points and channels.
    let summary = repr.channel_summary();
    let means: Vec<f64> = summary
        .iter()
        .filter_map(|c| c.figure("mean_rank"))
        .collect();
    let mean_rank = (!means.is_empty()).then(|| means.iter().sum::<f64>() / means.len() as f64);
    let max_rank = summary
        .iter()
        .filter_map(|c| c.figure("max_rank"))
        .reduce(f64::max)
        .map(|k| k as u16);
    let resampling_count = repr.resampling_count().unwrap_or(0);
    let failed = |e: plf_core::Error| format!("row `{}`: {e}", spec.label());
    let one = time_batch(repr.as_ref(), cloud, eyes, false).map_err(failed)?;
    let all = time_batch(repr.as_ref(), cloud, eyes, true).map_err(failed)?;
    let acc = accuracy(repr.as_ref(), sim).map_err(failed)?;
    let (h, tr) = (&acc.heldout, &acc.train);
    let paper = if scene_name == "sphere" {
        paper_kb(spec)
    } else {
        None
    };
    let kib = file_bytes as f64 / 1024.0;
    Ok(FittedRow {
        result: RowResult {
            label: spec.label(),
            backend: repr.kind().to_owned(),
            spec: spec.backend.clone(),
            parameters: repr.describe(),
            color: spec.color.to_string(),
            role: if spec.baseline {
                "baseline"
            } else if spec.is_paper() {
                "paper"
            } else {
                "option"
            }
            .to_owned(),
            resampling_count,
            file_bytes,
            file_kib: kib,
            bytes_per_point: file_bytes as f64 / n as f64,
            mean_rank,
            max_rank,
            encode_s,
            reconstruct_ns_per_point: one * 1e9 / n as f64,
            reconstruct_ns_per_point_all_threads: all * 1e9 / n as f64,
            psnr_heldout_db: acc.headline(),
            psnr_heldout_pooled_db: h.psnr_db(),
            heldout_views: acc.per_view.iter().filter(|s| s.n > 0).count(),
            psnr_heldout_linear_db: h.psnr_linear_db(),
            rmse_heldout: h.rmse(),
            psnr_train_db: tr.psnr_db(),
            rmse_train: tr.rmse(),
            worst_point_rmse_heldout: acc.worst_rmse,
            worst_point: acc.worst_point,
            paper_kb: paper,
            ratio_to_paper: paper.map(|p| kib / p),
            pareto_time: false,
            pareto_size: false,
        },
        representation: repr,
        report,
    })
}

/// Mark the rows on the Pareto front (higher held-out PSNR for no more cost) of a cost.
pub fn mark_pareto(rows: &mut [RowResult]) {
    let front = |rows: &[RowResult], cost: &dyn Fn(&RowResult) -> f64| -> Vec<bool> {
        rows.iter()
            .map(|r| {
                !rows.iter().any(|o| {
                    cost(o) <= cost(r)
                        && o.psnr_heldout_db >= r.psnr_heldout_db
                        && (cost(o) < cost(r) || o.psnr_heldout_db > r.psnr_heldout_db)
                })
            })
            .collect()
    };
    let t = front(rows, &|r| r.reconstruct_ns_per_point);
    let s = front(rows, &|r| r.bytes_per_point);
    for (i, r) in rows.iter_mut().enumerate() {
        r.pareto_time = t[i];
        r.pareto_size = s[i];
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or(String::new(), |x| format!("{x:.digits$}"))
}

/// The Markdown table: the headline (PSNR at held-out directions on display values) and the
/// size first, then the other accuracy figures, then time.
pub fn to_markdown(rows: &[RowResult]) -> String {
    let mut s = String::from(
        "| row | PSNR held-out dB (display) | B/point | file KiB | PSNR held-out dB (linear) | RMSE held-out | PSNR train dB | worst point RMSE | resampled | mean rank | max rank | encode s | recon ns/pt (1 thread) | recon ns/pt (all) | paper KB | ours/paper | Pareto (time, size) |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for r in rows {
        let pareto = match (r.pareto_time, r.pareto_size) {
            (true, true) => "time, size",
            (true, false) => "time",
            (false, true) => "size",
            (false, false) => "",
        };
        s.push_str(&format!(
            "| {} | {:.2} | {:.1} | {:.1} | {:.2} | {:.4} | {:.2} | {:.4} | {} | {} | {} | {:.2} | {:.1} | {:.1} | {} | {} | {} |\n",
            r.label,
            r.psnr_heldout_db,
            r.bytes_per_point,
            r.file_kib,
            r.psnr_heldout_linear_db,
            r.rmse_heldout,
            r.psnr_train_db,
            r.worst_point_rmse_heldout,
            r.resampling_count,
            opt(r.mean_rank, 2),
            r.max_rank.map_or(String::new(), |k| k.to_string()),
            r.encode_s,
            r.reconstruct_ns_per_point,
            r.reconstruct_ns_per_point_all_threads,
            opt(r.paper_kb, 0),
            opt(r.ratio_to_paper, 2),
            pareto
        ));
    }
    s
}

/// The CSV table (one row per line, the JSON field names as header).
pub fn to_csv(rows: &[RowResult]) -> String {
    let mut s = String::from(
        "label,backend,spec,parameters,color,resampling_count,file_bytes,file_kib,bytes_per_point,mean_rank,max_rank,encode_s,reconstruct_ns_per_point,reconstruct_ns_per_point_all_threads,psnr_heldout_db,psnr_heldout_pooled_db,heldout_views,psnr_heldout_linear_db,rmse_heldout,psnr_train_db,rmse_train,worst_point_rmse_heldout,worst_point,paper_kb,ratio_to_paper,pareto_time,pareto_size\n",
    );
    let q = |t: &str| format!("\"{}\"", t.replace('"', "\"\""));
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{:.3},{:.3},{},{},{:.4},{:.3},{:.3},{:.4},{:.4},{},{:.4},{:.6},{:.4},{:.6},{:.6},{},{},{},{},{}\n",
            q(&r.label),
            r.backend,
            q(&r.spec),
            q(&r.parameters),
            r.color,
            r.resampling_count,
            r.file_bytes,
            r.file_kib,
            r.bytes_per_point,
            opt(r.mean_rank, 4),
            r.max_rank.map_or(String::new(), |k| k.to_string()),
            r.encode_s,
            r.reconstruct_ns_per_point,
            r.reconstruct_ns_per_point_all_threads,
            r.psnr_heldout_db,
            r.psnr_heldout_pooled_db,
            r.heldout_views,
            r.psnr_heldout_linear_db,
            r.rmse_heldout,
            r.psnr_train_db,
            r.rmse_train,
            r.worst_point_rmse_heldout,
            r.worst_point,
            opt(r.paper_kb, 0),
            opt(r.ratio_to_paper, 4),
            r.pareto_time,
            r.pareto_size
        ));
    }
    s
}
