//! The accuracy, size and time matrix of the paper's Figure 3, over every backend combination:
//! the rows (each backend's own, from its [`plf_core::Backend::matrix_rows`], baselines first),
//! and one row's run: encode, size, time, accuracy at held-out directions.

mod table;

use std::time::Instant;

use plf_color::ColorEncoding;
use plf_core::glam::Vec3;
use plf_core::{EncodeReport, Encoder, PointCloud, Representation, SpecOptions};
use plf_io::plf::{Field, WriteOptions, to_bytes_with};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use table::{RowResult, mark_pareto, to_csv, to_markdown};

use crate::backends::{BACKENDS, parse_spec};
use crate::error::{Context, Result};
use crate::metrics::ErrorSums;
use crate::simulate::HeldOut;

/// One row of a matrix file (`MATRIX.toml`: `[[rows]]` tables with these fields).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RowSpec {
    /// Backend specification (`svd:40x40:20%`, `svd:40x40:k=3`, `sh:4:2560`).
    pub backend: String,
    /// The backend's options, `key=value` separated by commas (`color=yiq,lookup=bilinear`,
    /// `fit=projection`, `plan=Y:4,I:1,Q:1`); `plf-eval encode --help` lists them.
    #[serde(default)]
    pub options: String,
    /// A label for the table instead of the generated one.
    #[serde(default)]
    pub name: Option<String>,
    /// Whether the row is a baseline (drawn as the baseline line on the plots).
    #[serde(default)]
    pub baseline: bool,
    /// The paper's size of this row on the sphere (Figure 3), KB.
    #[serde(default)]
    pub paper_kb: Option<f64>,
}

/// A matrix file: the rows to run.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MatrixFile {
    /// The rows.
    pub rows: Vec<RowSpec>,
}

impl RowSpec {
    /// A row of `backend` with `options` (`key=value,...`).
    pub fn new(backend: &str, options: &str) -> Self {
        Self {
            backend: backend.into(),
            options: options.into(),
            name: None,
            baseline: false,
            paper_kb: None,
        }
    }

    /// The row's options, parsed.
    ///
    /// # Errors
    /// A usage error naming the row and the option.
    pub fn options(&self) -> Result<SpecOptions> {
        Ok(self.options.parse::<SpecOptions>()?)
    }

    /// The row's encoder.
    ///
    /// # Errors
    /// A usage error naming the row's backend and what is wrong.
    pub fn encoder(&self) -> Result<Box<dyn Encoder>> {
        Ok(parse_spec(&self.backend, &self.options()?)?)
    }

    /// Whether the row is the paper's pipeline (and not a baseline).
    pub fn is_paper(&self) -> bool {
        !self.baseline && self.encoder().is_ok_and(|e| e.is_paper())
    }

    /// The colour model of the row (`rgb`, `yiq`: its `color` option, or its plan's).
    pub fn color(&self) -> String {
        let o = self.options().unwrap_or_default();
        plf_color::color_options(&o, &self.backend)
            .map_or_else(|_| "rgb".to_owned(), |(space, _)| space.to_string())
    }

    /// The row as one specification with its options (`sg:2 quantize=q8,color=rgb`), which
    /// `encode --backend` takes as it is to write the row's file.
    pub fn full_spec(&self) -> String {
        let options = self
            .options()
            .map_or_else(|_| self.options.trim().to_owned(), |o| o.to_string());
        if options.is_empty() {
            self.backend.trim().to_owned()
        } else {
            format!("{} {options}", self.backend.trim())
        }
    }

    /// A short label: the row's name, or backend, colour (or plan), `paper` for the paper's
    /// pipeline, else every other option.
    pub fn label(&self) -> String {
        if let Some(n) = &self.name {
            return n.clone();
        }
        let o = self.options().unwrap_or_default();
        let mut s = match o.get("plan") {
            Some(p) => format!("{} {p}", self.backend),
            None => format!("{} {}", self.backend, self.color()),
        };
        if self.is_paper() {
            s.push_str(" paper");
            return s;
        }
        for (k, v) in o.iter() {
            if k != "color" && k != "plan" {
                s.push_str(&format!(" {k}={v}"));
            }
        }
        s
    }
}

impl From<plf_core::MatrixRow> for RowSpec {
    fn from(r: plf_core::MatrixRow) -> Self {
        Self {
            backend: r.spec,
            options: r.options.to_string(),
            name: r.name,
            baseline: r.baseline,
            paper_kb: r.paper_kb,
        }
    }
}

/// The baselines every matrix carries, so that a reader sees whether a row earns its bytes
/// (each backend's rows marked baseline: the per-point mean colour, ridge least squares of SH
/// orders 2 to 4 on the samples).
pub fn baseline_rows() -> Vec<RowSpec> {
    default_rows().into_iter().filter(|r| r.baseline).collect()
}

/// The default matrix: the baselines, then every backend's rows in the list's order (the
/// paper's Figure 3 as the paper computes it, the sample-faithful fits, other options).
pub fn default_rows() -> Vec<RowSpec> {
    let rows: Vec<RowSpec> = BACKENDS
        .iter()
        .flat_map(|b| (b.matrix_rows)())
        .map(RowSpec::from)
        .collect();
    let (mut base, rest): (Vec<_>, Vec<_>) = rows.into_iter().partition(|r| r.baseline);
    base.extend(rest);
    base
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
    /// A dataset's views of the evaluated split (photographs and poses), in the split's
    /// order: `score` renders the field from each, and `matrix` draws its comparison sheet
    /// against the first; empty for a scene or a samples file.
    pub photographs: Vec<plf_io::capture::View>,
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

fn accuracy(
    repr: &dyn Representation,
    cloud: &PointCloud,
    sim: &Evaluation,
) -> plf_core::Result<Accuracy> {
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

/// Run one row: encode, size the file as `layout` writes it, and time and score the field on
/// `cloud`, the points as that file reads them back.
///
/// # Errors
/// An error naming the row when its specification is invalid or the encode fails.
pub fn run_row(
    spec: &RowSpec,
    sim: &Evaluation,
    eyes: &[Vec3],
    layout: &WriteOptions,
    cloud: &PointCloud,
) -> Result<FittedRow> {
    let scene_name = sim.name.as_str();
    let label = spec.label();
    let encoder = spec.encoder().usage_at(format!("row `{label}`"))?;
    let failed = format!("row `{label}`");
    let t = Instant::now();
    let (repr, report) = encoder.encode(&sim.samples, &|_| {}).input_at(&failed)?;
    let encode_s = t.elapsed().as_secs_f64();
    let field = Field {
        points: cloud.clone(),
        representation: repr,
        source: format!("scene {scene_name}"),
        encoding: sim.encoding,
    };
    let file_bytes = to_bytes_with(&field, "matrix.plf".as_ref(), layout)?.len() as u64;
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
    let one = time_batch(repr.as_ref(), cloud, eyes, false).input_at(&failed)?;
    let all = time_batch(repr.as_ref(), cloud, eyes, true).input_at(&failed)?;
    let acc = accuracy(repr.as_ref(), cloud, sim).input_at(&failed)?;
    let (h, tr) = (&acc.heldout, &acc.train);
    let is_paper = !spec.baseline && encoder.is_paper();
    let paper = spec.paper_kb.filter(|_| scene_name == "sphere" && is_paper);
    let kib = file_bytes as f64 / 1024.0;
    Ok(FittedRow {
        result: RowResult {
            label,
            backend: repr.kind().to_owned(),
            spec: spec.full_spec(),
            parameters: repr.describe(),
            color: spec.color(),
            role: if spec.baseline {
                "baseline"
            } else if is_paper {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backends::split_spec;

    #[test]
    fn every_default_row_spec_names_its_encoder_whole() {
        let rows = default_rows();
        assert!(rows.iter().any(|r| !r.options.is_empty()));
        for row in rows {
            let full = row.full_spec();
            let (spec, options) = split_spec(&full);
            let got = parse_spec(spec, &options.parse().unwrap()).unwrap();
            assert_eq!(
                format!("{got:?}"),
                format!("{:?}", row.encoder().unwrap()),
                "row `{}`: `{full}`",
                row.label()
            );
        }
        // A row without options is its backend's specification alone.
        assert_eq!(RowSpec::new("sg:2", "").full_spec(), "sg:2");
        assert_eq!(
            RowSpec::new("sh:4:2560", "plan=Y:4,I:1,Q:1, quantize=q8").full_spec(),
            "sh:4:2560 plan=Y:4,I:1,Q:1,quantize=q8"
        );
    }
}
