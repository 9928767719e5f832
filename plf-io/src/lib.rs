//! Everything that crosses the program's edge: the `.plf` file (versioned, checksummed, read
//! with every length checked), samples files, PLY point clouds and meshes, dataset manifests,
//! atomic writes, and (feature `capture`, on by default) captures from photographs.
//!
//! plf-io knows backends only through a [`plf_core::Registry`]: a program registers the
//! backends it links, and a file of another kind is a clear error. A renderer that only reads
//! `.plf` files depends on it with `default-features = false`: no image decoder, no ray caster.
#![warn(missing_docs)]

mod atomic;
#[cfg(feature = "capture")]
pub mod capture;
mod error;
pub mod files;
mod framed;
pub mod manifest;
pub mod part;
pub mod plf;
pub mod ply;
pub mod samples;

pub use atomic::write_atomically;
pub use error::{IoError, Result};
pub use plf::{Field, PlfError, PlfHeader, read_field, read_header, write_field};
