//! This backend's side of the backend contract ([`plf_core::Backend`]): the specification `sg:K`
//! with its options, the encoder, and its rows of the default matrix.

use plf_color::{COLOR_OPTIONS, color_options};
use plf_core::{
    BUDGET_OPTION, Backend, Budget, Encoder, Error, MatrixRow, OptionDoc, Result, SpecOptions,
};

use crate::field::KIND;
use crate::fit::SgFitter;
use crate::params::{DEFAULT_MAX_SHARPNESS, LobeRule, Quantize, SgFit, SgParams, ValidSgParams};

const FORMS: &str = "sg:K e.g. sg:2 (a mean colour and up to K lobes per point, K <= 4)";

/// The margin of `lobes=auto` without a value.
const DEFAULT_AUTO_MARGIN: f64 = 0.2;

/// This backend's options besides `color` and `plan`.
const OPTIONS: [OptionDoc; 5] = [
    OptionDoc {
        name: "fit",
        values: "refined|greedy",
        default: "refined",
        help: "greedy: the global start alone (axes x sharpness ladder, linear least squares); refined: then a joint Levenberg-Marquardt refinement of every lobe",
    },
    OptionDoc {
        name: "max_sharpness",
        values: "a number in [0.25, 1e5]",
        default: "256",
        help: "the sharpest lobe allowed (half-width about sqrt(1.4 / s) rad)",
    },
    OptionDoc {
        name: "lobes",
        values: "fixed|auto|auto:M",
        default: "fixed",
        help: "fixed: up to K lobes, each kept if it lowers the point's error at all; auto:M: only if it lowers it by the fraction M (default 0.2), so points get the lobes their samples call for",
    },
    OptionDoc {
        name: "quantize",
        values: "f32|f16|q8|q6|q5|q4",
        default: "f32",
        help: "f16: means and amplitudes as half floats (error relative to each value, so a bright highlight costs no dim point its precision, as it widens the ranges of q8 to q4), axes octahedral in 2 x 16 bits, sharpness in 16-bit log steps (6 + 6 + 6 bytes for a mean and an RGB lobe); q8: means and amplitudes in 8-bit steps of their ranges over the field, axes octahedral in 2 x 16 bits, sharpness in 8-bit log steps (3 + 3 + 5 bytes for a mean and an RGB lobe, against 12 + 28); q6, q5, q4: the amplitudes in 6-, 5- or 4-bit steps, packed, the rest as q8",
    },
    BUDGET_OPTION,
];

fn bad(spec: &str, reason: impl Into<String>) -> Error {
    Error::InvalidSpec {
        spec: spec.to_owned(),
        reason: format!("{} (forms: {FORMS})", reason.into()),
    }
}

/// Parse `sg:K` with its options.
///
/// # Errors
/// [`Error::InvalidSpec`] naming the specification and what is wrong.
pub fn parse(spec: &str, options: &SpecOptions) -> Result<ValidSgParams> {
    options.only_documented(&[&OPTIONS, &COLOR_OPTIONS], spec)?;
    let ["sg", k] = spec.split(':').collect::<Vec<_>>()[..] else {
        return Err(bad(spec, "unknown form"));
    };
    let k: u32 = k
        .parse()
        .map_err(|_| bad(spec, "the lobe count is not a number"))?;
    let (space, plan) = color_options(options, spec)?;
    let mut p = SgParams::new(k, space);
    if let Some(plan) = plan {
        let top = plan.budgets().into_iter().max().unwrap_or(0);
        if top != k {
            return Err(bad(
                spec,
                format!(
                    "the plan {} has at most {top} lobes, not the specification's {k}",
                    plan.to_plan_string()
                ),
            ));
        }
        p.plan = plan;
    }
    p.fit =
        [SgFit::Refined, SgFit::Greedy][options.choice("fit", &["refined", "greedy"], 0, spec)?];
    p.max_sharpness = options.parse_or("max_sharpness", DEFAULT_MAX_SHARPNESS, spec)?;
    p.quantize = Quantize::ALL[options.choice("quantize", &Quantize::NAMES, 0, spec)?];
    if let Some(b) = options.get("budget") {
        p.budget = Budget::parse(b).map_err(|e| bad(spec, e.to_string()))?;
    }
    p.lobes = match options.get("lobes") {
        None | Some("fixed") => LobeRule::Fixed,
        Some("auto") => LobeRule::Auto {
            margin: DEFAULT_AUTO_MARGIN,
        },
        Some(v) => match v.strip_prefix("auto:").map(str::parse::<f64>) {
            Some(Ok(margin)) => LobeRule::Auto { margin },
            _ => {
                return Err(bad(
                    spec,
                    format!("option `lobes={v}`: not fixed, auto or auto:M"),
                ));
            }
        },
    };
    p.check().map_err(|e| bad(spec, e.to_string()))
}

impl Encoder for ValidSgParams {
    fn kind(&self) -> &'static str {
        KIND
    }

    fn is_paper(&self) -> bool {
        // The paper has no lobes.
        false
    }

    plf_core::encodes_by_fitter!(|p: &Self| SgFitter::new(*p));
}

fn parse_boxed(spec: &str, options: &SpecOptions) -> Result<Box<dyn Encoder>> {
    Ok(Box::new(parse(spec, options)?))
}

/// One to four lobes in RGB; YIQ with the lobes on the luminance only and with a lobe of chroma;
/// the greedy start alone; adaptive lobe counts; the 8-bit form of one to three lobes, and the
/// half floats of two.
fn matrix_rows() -> Vec<MatrixRow> {
    let mut rows: Vec<MatrixRow> = (1..=4)
        .map(|k| MatrixRow::new(&format!("sg:{k}"), ""))
        .collect();
    for k in [2, 3] {
        rows.push(MatrixRow::new(&format!("sg:{k}"), "color=yiq"));
        rows.push(MatrixRow::new(
            &format!("sg:{k}"),
            &format!("plan=Y:{k},I:1,Q:1"),
        ));
    }
    rows.push(MatrixRow::new("sg:2", "fit=greedy"));
    rows.push(MatrixRow::new("sg:4", "lobes=auto"));
    // The compact forms of the best rows per byte.
    for k in [1, 2, 3] {
        rows.push(MatrixRow::new(&format!("sg:{k}"), "quantize=q8"));
    }
    rows.push(MatrixRow::new("sg:2", "plan=Y:2,I:1,Q:1,quantize=q8"));
    rows.push(MatrixRow::new("sg:3", "budget=auto:0.5dB,quantize=q8"));
    rows.push(MatrixRow::new("sg:2", "quantize=f16"));
    rows
}

/// This backend, kind `"sg"`, for the backend list of a program.
pub const BACKEND: Backend = Backend {
    registration: crate::REGISTRATION,
    forms: FORMS,
    options: &OPTIONS,
    paper_options: "",
    parse: parse_boxed,
    matrix_rows,
    bench_specs: &[
        "sg:1",
        "sg:1 quantize=q8",
        "sg:2",
        "sg:2 quantize=q8",
        "sg:2 quantize=f16",
    ],
    paper_ns_per_point: None,
};
