//! This backend's side of the backend contract ([`plf_core::Backend`]): the specification
//! `sh:L` or `sh:L:N` with its options, the encoder, and its rows of the default matrix.

use plf_color::{COLOR_OPTIONS, ChannelPlan, color_options};
use plf_core::{
    BUDGET_OPTION, Backend, Budget, Encoder, Error, MatrixRow, OptionDoc, Result, SpecOptions,
};

use crate::field::KIND;
use crate::{BandWindow, ShFit, ShFitter, ShParams, ShQuantize, ValidShParams};

/// The sphere directions of `sh:L` without `:N`.
const DEFAULT_DIRECTIONS: usize = 2562;

const FORMS: &str =
    "sh:L:N e.g. sh:4:2560 (order L, about N sphere directions; sh:L alone is 2562)";

const FITS: [&str; 4] = ["samples", "projection", "quadrature", "least-squares"];
const WINDOWS: [&str; 3] = ["none", "hann", "lanczos"];

/// This backend's options besides `color` and `plan`.
const OPTIONS: [OptionDoc; 7] = [
    OptionDoc {
        name: "fit",
        values: "samples|projection|quadrature|least-squares",
        default: "samples",
        help: "samples: least squares on the samples with the resampled sphere as a prior (measured best on the development capture); projection: the paper",
    },
    OptionDoc {
        name: "damping",
        values: "a number >= 0",
        default: "1e-4",
        help: "Laplacian damping of least-squares and samples",
    },
    OptionDoc {
        name: "prior",
        values: "a number >= 0",
        default: "4",
        help: "samples fit: weight of the resampled sphere in samples' worth (0 is ridge least squares on the samples alone)",
    },
    OptionDoc {
        name: "window",
        values: "none|hann|lanczos",
        default: "none",
        help: "band window applied after the fit",
    },
    OptionDoc {
        name: "quantize",
        values: "f32|f16|q8|q6|q5|q4",
        default: "f32",
        help: "how the coefficients are stored and read: half floats, or codes of 8 to 4 bits above band 0 with a step per channel and band (band 0 on 16 bits); decoded in the batch kernel's lanes",
    },
    BUDGET_OPTION,
    OptionDoc {
        name: "codebook",
        values: "N, 2 to 65536",
        default: "none",
        help: "the bands above the mean as the index of the nearest of N entries (k-means over the points' coefficients, which is the error over the sphere; indices of ceil(log2 N) bits), band 0 in 16-bit codes; with the f32 form and the full budget",
    },
];

fn bad(spec: &str, reason: impl Into<String>) -> Error {
    Error::InvalidSpec {
        spec: spec.to_owned(),
        reason: format!("{} (forms: {FORMS})", reason.into()),
    }
}

/// Parse `sh:L[:N]` with its options.
///
/// # Errors
/// [`Error::InvalidSpec`] naming the specification and what is wrong.
pub fn parse(spec: &str, options: &SpecOptions) -> Result<ValidShParams> {
    options.only_documented(&[&OPTIONS, &COLOR_OPTIONS], spec)?;
    let parts: Vec<&str> = spec.split(':').collect();
    let (order, directions) = match parts.as_slice() {
        ["sh", l] => (*l, None),
        ["sh", l, n] => (*l, Some(*n)),
        _ => return Err(bad(spec, "unknown form")),
    };
    let l: u32 = order
        .parse()
        .map_err(|_| bad(spec, "order is not a number"))?;
    let n: usize = match directions {
        Some(n) => n
            .parse()
            .map_err(|_| bad(spec, "direction count is not a number"))?,
        None => DEFAULT_DIRECTIONS,
    };
    let (space, plan) = color_options(options, spec)?;
    let mut p = ShParams::paper(l, n, space);
    if let Some(plan) = plan {
        let top = plan.budgets().into_iter().max().unwrap_or(0);
        if top != l {
            return Err(bad(
                spec,
                format!(
                    "the plan {} has largest order {top}, not the specification's {l}",
                    plan.to_plan_string()
                ),
            ));
        }
        p.plan = plan;
    }
    let damping = |default| options.parse_or("damping", default, spec);
    p.fit = match options.choice("fit", &FITS, 0, spec)? {
        0 => ShFit::Samples {
            damping: damping(ShFit::DEFAULT_SAMPLE_DAMPING)?,
            prior: options.parse_or("prior", ShFit::DEFAULT_PRIOR, spec)?,
        },
        1 => ShFit::Projection,
        2 => ShFit::Quadrature,
        _ => ShFit::LeastSquares {
            damping: damping(ShFit::DEFAULT_DAMPING)?,
        },
    };
    p.window = [BandWindow::None, BandWindow::Hann, BandWindow::Lanczos]
        [options.choice("window", &WINDOWS, 0, spec)?];
    p.quantize = ShQuantize::ALL[options.choice("quantize", &ShQuantize::NAMES, 0, spec)?];
    if let Some(n) = options.get("codebook") {
        p.codebook = Some(
            n.parse()
                .map_err(|_| bad(spec, format!("option `codebook={n}`: not a whole number")))?,
        );
    }
    if let Some(b) = options.get("budget") {
        p.budget = Budget::parse(b).map_err(|e| bad(spec, e.to_string()))?;
    }
    p.check().map_err(|e| bad(spec, e.to_string()))
}

impl Encoder for ValidShParams {
    fn kind(&self) -> &'static str {
        KIND
    }

    fn is_paper(&self) -> bool {
        let plan = self.plan();
        let top = plan.budgets().into_iter().max().unwrap_or(0);
        self.fit() == ShFit::Projection
            && self.window() == BandWindow::None
            && plan == ChannelPlan::paper(plan.space(), top)
    }

    plf_core::encodes_by_fitter!(|p: &Self| ShFitter::new(*p));
}

fn parse_boxed(spec: &str, options: &SpecOptions) -> Result<Box<dyn Encoder>> {
    Ok(Box::new(parse(spec, options)?))
}

/// The baselines (mean colour, ridge least squares of orders 2 to 4 on the samples), the paper's
/// Figure 3 rows (sizes in KB from the paper), every fit at orders 2 to 8, YIQ with the
/// paper's plan and with chroma budgets, and the compact forms of the default fit.
fn matrix_rows() -> Vec<MatrixRow> {
    let mut rows = Vec::new();
    for l in [0, 2, 3, 4] {
        let mut r = MatrixRow::new(&format!("sh:{l}:2560"), "fit=samples,prior=0");
        r.name = Some(if l == 0 {
            "baseline: mean colour".to_owned()
        } else {
            format!("baseline: least-squares SH l={l} on the samples")
        });
        r.baseline = true;
        rows.push(r);
    }
    for (spec, kb) in [
        ("sh:2:320", 805.0),
        ("sh:2:2560", 805.0),
        ("sh:3:320", 1207.0),
        ("sh:4:2560", 1724.0),
    ] {
        let mut r = MatrixRow::new(spec, "fit=projection");
        r.paper_kb = Some(kb);
        rows.push(r);
    }
    for l in 2..=8 {
        for fit in FITS {
            if fit == "projection" && (l == 2 || l == 4) {
                continue; // a paper row already
            }
            let options = if fit == "samples" {
                String::new()
            } else {
                format!("fit={fit}")
            };
            rows.push(MatrixRow::new(&format!("sh:{l}:2560"), &options));
        }
    }
    for l in [2, 4, 8] {
        rows.push(MatrixRow::new(
            &format!("sh:{l}:2560"),
            "fit=projection,color=yiq",
        ));
    }
    // The luminance order where the view dependence is, a little for the chroma (the paper's
    // mean-only chroma loses coloured highlights).
    for l in [4, 6, 8] {
        rows.push(MatrixRow::new(
            &format!("sh:{l}:2560"),
            &format!("plan=Y:{l},I:2,Q:2"),
        ));
    }
    // The compact forms of the default fit (the best SH rows on the development capture).
    for form in ["f16", "q8", "q6", "q5", "q4"] {
        rows.push(MatrixRow::new("sh:4:2560", &format!("quantize={form}")));
    }
    rows.push(MatrixRow::new("sh:2:2560", "quantize=q8"));
    // Codebooks of the bands above the mean (8- and 10-bit indices; larger ones pay on larger
    // fields than the development capture's 6,000 points).
    for n in [256, 1024] {
        rows.push(MatrixRow::new("sh:4:2560", &format!("codebook={n}")));
    }
    // Adaptive budgets: each point at the lowest order within the loss of the full order.
    for db in ["0.1", "0.5"] {
        rows.push(MatrixRow::new("sh:4:2560", &format!("budget=auto:{db}dB")));
        rows.push(MatrixRow::new(
            "sh:4:2560",
            &format!("budget=auto:{db}dB,quantize=q8"),
        ));
    }
    rows.push(MatrixRow::new("sh:4:2560", "plan=Y:4,I:2,Q:2,quantize=q8"));
    rows
}

/// This backend, kind `"sh"`, for the backend list of a program.
pub const BACKEND: Backend = Backend {
    registration: crate::REGISTRATION,
    forms: FORMS,
    options: &OPTIONS,
    paper_options: "fit=projection",
    parse: parse_boxed,
    matrix_rows,
    bench_specs: &[
        "sh:2:2560",
        "sh:2:2560 quantize=f16",
        "sh:2:2560 quantize=q8",
        "sh:2:2560 quantize=q4",
        "sh:3:2560",
        "sh:4:2560",
        "sh:4:2560 quantize=f16",
        "sh:4:2560 quantize=q8",
        "sh:4:2560 quantize=q4",
        "sh:8:2560",
    ],
    paper_ns_per_point: Some(24_000.0),
};
