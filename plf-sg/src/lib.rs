//! The spherical-Gaussian backend of the point light field workspace: per point, a mean colour
//! and up to K lobes G(d) = a exp(s (d . x - 1)) (axis x in the point's local frame, sharpness
//! s, amplitude a per channel of the plan), fitted to the samples themselves.
//!
//! A linear basis pays for a sharp highlight with coefficients on every point; one lobe holds
//! it in seven numbers, and a flat point holds none.
//!
//! - [`SgFitter`]: the fit (a global start over axes and a sharpness ladder, lobes added
//!   greedily, a joint Levenberg-Marquardt refinement on nalgebra's fixed-size matrices; a lobe
//!   kept only if it earns its place on the point's own samples).
//! - [`SgField`]: the fitted field, lane blocks of eight points, one dot product and one
//!   exponential per lobe slot, bit-identical between the batch and the single-point path.
//! - [`BACKEND`]: this backend for a program's backend list: `sg:K` with its options
//!   (`fit=refined|greedy`, `max_sharpness`, `lobes=auto:M`, and the common `color` and `plan`).
#![warn(missing_docs)]

mod backend;
mod field;
mod fit;
mod params;
mod quant;

pub use backend::{BACKEND, parse as parse_spec};
pub use field::{AXIS_TOLERANCE, KIND, Lobe, PointSg, SgField};
pub use fit::{CANDIDATE_AXES, MIN_SUPPORT, RIDGE, SgFitter, SgScratch};
pub use params::{
    DEFAULT_MAX_SHARPNESS, LobeRule, MAX_LOBES, MIN_SHARPNESS, Quantize, SHARPNESS_LIMIT, SgFit,
    SgParams, ValidSgParams,
};

use plf_core::Registration;

/// The registration of this backend, kind `"sg"`.
pub const REGISTRATION: Registration = Registration {
    kind: KIND,
    description: "spherical Gaussian lobes fitted to the samples",
    deserialize: plf_core::deserialize_validated::<field::SgFieldData, SgField>,
    legacy: &[plf_core::Legacy {
        through_version: 3,
        deserialize: plf_core::deserialize_validated::<field::SgFieldDataV3, SgField>,
    }],
};
