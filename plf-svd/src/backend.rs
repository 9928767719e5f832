//! This backend's side of the backend contract ([`plf_core::Backend`]): the specifications
//! `svd:MxN:T%` and `svd:MxN:k=K` with their options, the encoder, and its rows of the default
//! matrix.

use plf_color::{COLOR_OPTIONS, ChannelPlan, color_options};
use plf_core::{
    BUDGET_OPTION, Backend, Budget, Encoder, Error, MatrixRow, OptionDoc, Result, SpecOptions,
};

use crate::field::KIND;
use crate::{GridFill, Lookup, SvdFitter, SvdParams, SvdQuantize, Truncation, ValidSvdParams};

const FORMS: &str =
    "svd:MxN:T% e.g. svd:40x40:20% (grid, threshold relative to sigma_1), svd:MxN:k=K (fixed rank)";

const LOOKUPS: [&str; 2] = ["nearest", "bilinear"];
const FILLS: [&str; 2] = ["least-squares", "delaunay"];

/// This backend's options besides `color` and `plan`.
const OPTIONS: [OptionDoc; 6] = [
    OptionDoc {
        name: "lookup",
        values: "nearest|bilinear",
        default: "nearest",
        help: "reconstruction: snap to the nearest cell (the paper) or bilinear between four",
    },
    OptionDoc {
        name: "k_max",
        values: "a whole number",
        default: "none",
        help: "cap the rank of every channel",
    },
    OptionDoc {
        name: "fill",
        values: "least-squares|delaunay",
        default: "least-squares",
        help: "the grid fitted to the samples with a membrane penalty (measured best on the development capture), or the paper's Delaunay interpolant at each cell",
    },
    OptionDoc {
        name: "smoothing",
        values: "a number > 0",
        default: "3e-4",
        help: "least-squares fill: the membrane weight (about the integral of |grad g|^2)",
    },
    BUDGET_OPTION,
    OptionDoc {
        name: "quantize",
        values: "f32|q8|q6|q5|q4",
        default: "f32",
        help: "how the factors are stored: f32, or q8, q6, q5, q4 (each kept triplet's column of U and row of Sigma V^T as signed codes of 8, 6, 5 or 4 bits with one f32 weight: about a quarter of the file's factor bytes at q8, an eighth at q4; the batch reads every coded form's codes as bytes)",
    },
];

fn bad(spec: &str, reason: impl Into<String>) -> Error {
    Error::InvalidSpec {
        spec: spec.to_owned(),
        reason: format!("{} (forms: {FORMS})", reason.into()),
    }
}

/// Parse `svd:MxN:T%` or `svd:MxN:k=K` with its options.
///
/// # Errors
/// [`Error::InvalidSpec`] naming the specification and what is wrong.
pub fn parse(spec: &str, options: &SpecOptions) -> Result<ValidSvdParams> {
    options.only_documented(&[&OPTIONS, &COLOR_OPTIONS], spec)?;
    let ["svd", grid, rule] = spec.split(':').collect::<Vec<_>>()[..] else {
        return Err(bad(spec, "unknown form"));
    };
    let (m, n) = grid
        .split_once('x')
        .ok_or_else(|| bad(spec, "grid must be MxN"))?;
    let rows: usize = m
        .parse()
        .map_err(|_| bad(spec, "grid rows are not a number"))?;
    let cols: usize = n
        .parse()
        .map_err(|_| bad(spec, "grid columns are not a number"))?;
    let truncation = if let Some(k) = rule.strip_prefix("k=") {
        Truncation::Fixed {
            k: k.parse().map_err(|_| bad(spec, "k is not a number"))?,
        }
    } else {
        let t = rule
            .strip_suffix('%')
            .ok_or_else(|| bad(spec, "threshold must end in %"))?;
        let t: f64 = t
            .parse()
            .map_err(|_| bad(spec, "threshold is not a number"))?;
        Truncation::Threshold { tau: t / 100.0 }
    };
    let (space, plan) = color_options(options, spec)?;
    let k_max = options
        .get("k_max")
        .map(|k| {
            k.parse::<u32>()
                .map_err(|_| bad(spec, format!("option `k_max={k}`: not a whole number")))
        })
        .transpose()?;
    let fill = match options.choice("fill", &FILLS, 0, spec)? {
        0 => GridFill::LeastSquares {
            smoothing: options.parse_or("smoothing", GridFill::DEFAULT_SMOOTHING, spec)?,
        },
        _ => GridFill::Delaunay,
    };
    let p = SvdParams {
        rows,
        cols,
        truncation,
        k_max,
        lookup: [Lookup::Nearest, Lookup::Bilinear][options.choice("lookup", &LOOKUPS, 0, spec)?],
        plan: plan.unwrap_or(ChannelPlan::paper(space, ChannelPlan::UNLIMITED)),
        fill,
        budget: options
            .get("budget")
            .map(Budget::parse)
            .transpose()
            .map_err(|e| bad(spec, e.to_string()))?
            .unwrap_or_default(),
        quantize: SvdQuantize::ALL[options.choice("quantize", &SvdQuantize::NAMES, 0, spec)?],
    };
    p.check().map_err(|e| bad(spec, e.to_string()))
}

impl Encoder for ValidSvdParams {
    fn kind(&self) -> &'static str {
        KIND
    }

    fn is_paper(&self) -> bool {
        self.fill() == GridFill::Delaunay
            && self.lookup() == Lookup::Nearest
            && self.k_max().is_none()
            && self.plan() == ChannelPlan::paper(self.plan().space(), ChannelPlan::UNLIMITED)
    }

    plf_core::encodes_by_fitter!(|p: &Self| SvdFitter::new(*p));
}

fn parse_boxed(spec: &str, options: &SpecOptions) -> Result<Box<dyn Encoder>> {
    Ok(Box::new(parse(spec, options)?))
}

/// The paper's Figure 3 rows (sizes in KB from the paper, RGB then YIQ), 60x60 and 80x80 (the
/// paper's bunny), bilinear lookup; the same with the least-squares fill; YIQ with chroma ranks.
fn matrix_rows() -> Vec<MatrixRow> {
    // (grid, threshold %, paper KB in RGB, in YIQ).
    let figure3 = [
        (20, 10, 6166.0, 2454.0),
        (20, 20, 4827.0, 1700.0),
        (20, 30, 3709.0, 1366.0),
        (30, 10, 10844.0, 3530.0),
        (30, 20, 7045.0, 2384.0),
        (30, 30, 5380.0, 1878.0),
        (40, 20, 9272.0, 3064.0),
    ];
    let mut rows = Vec::new();
    for (g, t, rgb, yiq) in figure3 {
        for (color, kb) in [("rgb", rgb), ("yiq", yiq)] {
            let mut r = MatrixRow::new(
                &format!("svd:{g}x{g}:{t}%"),
                &format!("fill=delaunay,color={color}"),
            );
            r.paper_kb = Some(kb);
            rows.push(r);
        }
    }
    for g in [60, 80] {
        for color in ["rgb", "yiq"] {
            rows.push(MatrixRow::new(
                &format!("svd:{g}x{g}:10%"),
                &format!("fill=delaunay,color={color}"),
            ));
        }
    }
    for color in ["rgb", "yiq"] {
        rows.push(MatrixRow::new(
            "svd:40x40:20%",
            &format!("fill=delaunay,lookup=bilinear,color={color}"),
        ));
    }
    for (g, t, _, _) in figure3 {
        for color in ["rgb", "yiq"] {
            rows.push(MatrixRow::new(
                &format!("svd:{g}x{g}:{t}%"),
                &format!("color={color}"),
            ));
        }
    }
    for color in ["rgb", "yiq"] {
        rows.push(MatrixRow::new(
            "svd:40x40:20%",
            &format!("lookup=bilinear,color={color}"),
        ));
    }
    // Adaptive budgets: each channel of each point at the smallest rank within the loss.
    for db in ["0.1", "0.5"] {
        rows.push(MatrixRow::new(
            "svd:20x20:20%",
            &format!("budget=auto:{db}dB"),
        ));
    }
    for plan in ["Y:40,I:1,Q:1", "Y:40,I:2,Q:2"] {
        rows.push(MatrixRow::new("svd:40x40:20%", &format!("plan={plan}")));
    }
    // The compact form of the best rows.
    for (spec, options) in [
        ("svd:20x20:20%", "quantize=q8"),
        ("svd:20x20:20%", "quantize=q4"),
        ("svd:40x40:20%", "quantize=q8"),
        ("svd:40x40:20%", "plan=Y:40,I:1,Q:1,quantize=q8"),
    ] {
        rows.push(MatrixRow::new(spec, options));
    }
    rows
}

/// This backend, kind `"svd"`, for the backend list of a program.
pub const BACKEND: Backend = Backend {
    registration: crate::REGISTRATION,
    forms: FORMS,
    options: &OPTIONS,
    paper_options: "fill=delaunay",
    parse: parse_boxed,
    matrix_rows,
    bench_specs: &["svd:40x40:20%", "svd:40x40:20% quantize=q8"],
    paper_ns_per_point: Some(6_000.0),
};
