//! Everything that crosses the program's edge: the `.plf` file (versioned, checksummed, read
//! with every length checked), PLY point clouds and meshes, atomic writes.
//!
//! plf-io knows backends only through a [`plf_core::Registry`]: a program registers the
//! backends it links, and a file of another kind is a clear error.
#![warn(missing_docs)]

mod atomic;
pub mod capture;
mod error;
pub mod files;
pub mod manifest;
pub mod plf;
pub mod ply;
pub mod samples;

pub use atomic::write_atomically;
pub use error::{IoError, Result};
pub use plf::{Field, PlfError, PlfHeader, read_field, read_header, write_field};
