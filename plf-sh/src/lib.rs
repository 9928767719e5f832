//! The spherical-harmonics backend of the point light field workspace: real SH of any order.
//!
//! - [`eval_basis`], [`eval_basis_batch`], [`ShBasis`]: the real SH basis (CONVENTIONS 4)
//!   in `f32` or `f64`, by a normalised recurrence with no trigonometric call, closed forms up to
//!   order 4; usable on its own by any renderer.
//! - [`SphereSampling`]: near-uniform directions from a subdivided icosahedron (vertices, or face
//!   centres = the dual dodecahedral subdivision) with exact cell areas.
//! - [`ShFitter`]: resampling by the mirror rule and the fits `projection` (the paper),
//!   `quadrature` and damped `least-squares`, with an optional band window.
//! - [`ShField`]: the fitted field, struct of arrays, with batch reconstruction.
//! - [`splat`]: any field as Gaussian-splatting splats (SH degree 3, display values).
//! - [`BACKEND`]: this backend for a program's backend list: `sh:L:N` with its options
//!   (`fit=samples|projection|quadrature|least-squares`, `damping`, `prior`, `window`, and the
//!   common `color` and `plan`), the encoder and its matrix rows.
#![warn(missing_docs)]

mod backend;
mod basis;
mod codebook;
mod field;
mod fitter;
mod params;
mod quant;
mod rotate;
mod sphere;
pub mod splat;

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod basis_tests;

pub use backend::{BACKEND, parse as parse_spec};
pub use basis::{Real, ShBasis, eval_basis, eval_basis_batch, sh_count, sh_index};
pub use field::{KIND, ShField};
pub use fitter::{PointSh, ShFitter, ShScratch, SphereResampler};
pub use params::{BandWindow, MAX_DAMPING_TERM, MAX_FIELD_ORDER, ShFit, ShParams, ValidShParams};
pub use quant::ShQuantize;
pub use rotate::ShRotation;
pub use sphere::{MAX_LEVEL, SphereLayout, SphereSampling, spherical_triangle_area};

use plf_core::Registration;

/// The registration of this backend, kind `"sh"`.
pub const REGISTRATION: Registration = Registration {
    kind: KIND,
    description: "real spherical harmonics of any order (paper section 3.2)",
    deserialize: plf_core::deserialize_validated::<field::ShFieldData, ShField>,
    legacy: &[plf_core::Legacy {
        through_version: 2,
        deserialize: plf_core::deserialize_validated::<field::ShFieldDataV2, ShField>,
    }],
};
