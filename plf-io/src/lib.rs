//! Everything that crosses the program's edge: PLY point clouds and meshes, atomic writes (and,
//! to come, the `.plf` file and captures).
#![warn(missing_docs)]

mod atomic;
mod error;
pub mod ply;

pub use atomic::write_atomically;
pub use error::{IoError, Result};
