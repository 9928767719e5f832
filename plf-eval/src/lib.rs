//! The evaluation side of the point light field workspace: scenes and the simulator (the
//! ground truth), the dataset writer, the matrix and the bench, and the `plf-eval` commands.
//!
//! Backends are never named here except in [`backends`], the one list of what is linked.
#![warn(missing_docs)]

pub mod backends;
pub mod bench;
pub mod commands;
pub mod dataset;
pub mod error;
pub mod export;
pub mod input;
pub mod matrix;
pub mod metrics;
pub mod output;
pub mod plots;
pub mod progress;
pub mod render;
pub mod scene;
pub mod simulate;
pub mod view;
