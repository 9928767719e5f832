//! The SVD backend of the point light field workspace, exactly as the paper describes it.
//!
//! Each point's samples are resampled on an m x n grid of the tangent plane ([`GridResampler`]);
//! per colour channel the grid minus its mean is decomposed by a thin SVD (faer) and truncated
//! at a threshold relative to sigma_1 ([`TruncatedSvd`]); the field stores mu, U_k and
//! (Sigma V^T)_k in `f32`, struct of arrays ([`SvdField`]). Reconstruction snaps the view to the
//! nearest cell (the paper) or interpolates bilinearly (an option). Besides the paper's Delaunay
//! fill of the grid, [`GridFill::LeastSquares`] fits the grid to the samples themselves.
//!
//! Tools list [`BACKEND`] (the specification `svd:MxN:T%` with its options, the encoder, the
//! matrix rows). A renderer links plf-core and this crate, registers [`REGISTRATION`], and calls the batch
//! reconstruction of [`plf_core::Reconstructor`] each frame.
#![warn(missing_docs)]

mod backend;
mod field;
mod fill;
mod fitter;
mod grid;
mod params;
mod truncated;

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod truncated_tests;

pub use backend::{BACKEND, parse as parse_spec};
pub use field::{KIND, SvdField};
pub use fill::{GridFill, LsqFill};
pub use fitter::{PointSvd, SvdFitter, SvdScratch};
pub use grid::{GridResampler, MAX_GRID_SIDE, bilinear_cells, cell_centre, nearest_cell};
pub use params::{Lookup, SvdParams, SvdQuantize, Truncation, ValidSvdParams};
pub use truncated::{SvdWorkspace, TruncatedSvd};

use plf_core::Registration;

/// The registration of this backend, kind `"svd"`.
pub const REGISTRATION: Registration = Registration {
    kind: KIND,
    description: "truncated SVD of a tangent-plane grid (paper section 3.1)",
    deserialize: plf_core::deserialize_validated::<field::SvdFieldData, SvdField>,
    legacy: &[plf_core::Legacy {
        through_version: 3,
        deserialize: plf_core::deserialize_validated::<field::SvdFieldDataV3, SvdField>,
    }],
};
