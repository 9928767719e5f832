//! Core of the point light field workspace: types, local frames, tangent-plane interpolation,
//! the backend traits and the registry.
//!
//! A *point light field* is the outgoing radiance of one surface point as a function of the view
//! direction over the hemisphere above its tangent plane (Subr, Gopi, Pajarola, Sainz,
//! UCI-ICS-03-28). This crate holds what every backend shares:
//!
//! - [`LocalFrame`]: the (t, b, n) frame of a normal (Duff et al. 2017), never stored;
//! - [`PointCloud`] and [`SampleSet`]: validated inputs, struct of arrays;
//! - [`TangentInterpolant`]: Delaunay interpolation on the tangent plane with defined results for
//!   every degenerate input;
//! - the traits [`Resampler`], [`Fitter`], [`Representation`] and [`Reconstructor`], and
//!   [`encode`], the parallel per-point pipeline;
//! - [`Registry`]: kind tag -> deserializer, filled from each backend's `const` [`Registration`];
//! - [`Backend`]: the one `const` a backend exports (registration, specification parser with its
//!   options, [`Encoder`], matrix rows), so that tools never name a backend.
//!
//! Conventions (directions, frames, the horizon rule) are those of `docs/CONVENTIONS.md` sections 1 and 2.
#![warn(missing_docs)]

mod backend;
pub mod bits;
mod budget;
mod encode;
mod error;
pub mod frame;
mod interpolant;
pub mod lanes;
pub mod octahedral;
mod order;
mod points;
mod registry;
mod representation;
mod samples;

pub use backend::{
    Backend, Encoder, MatrixRow, OptionDoc, ParseFn, SpecOptions, backend_of, parse_spec,
};
pub use budget::{BUDGET_OPTION, Budget};
pub use encode::{
    EncodeReport, Fitter, PointInput, assemble_fits, encode, encode_chunks, encode_fits,
};
pub use error::{Error, Result};
pub use frame::LocalFrame;
pub use interpolant::{InterpolantShape, TangentInterpolant, TargetIndex, Value3};
pub use lanes::{LANES, ViewLanes, for_each_view_block};
pub use order::{PointOrder, morton_order};
pub use points::{PointCloud, point_spacing};
pub use registry::{
    DeserializeFn, Legacy, Registration, Registry, deserialize_validated, is_valid_kind,
};
pub use representation::{
    ChannelSummary, PAR_CHUNK, Reconstructor, Representation, Resampler, for_each_view, par_chunk,
    payload_bytes,
};
pub use samples::{MAX_VALUE_MAGNITUDE, SampleSet, SampleSetBuilder};

/// Re-exported so backends and callers use the same version.
pub use erased_serde;
/// Re-exported so backends and callers use the same version.
pub use glam;
/// Re-exported so backends use the same version (the CPU-feature tokens of [`lanes::dispatch`]).
pub use pulp;
/// Re-exported so backends and callers use the same version (the lane type of [`lanes`]).
pub use wide;
