//! The evaluation side of the point light field workspace: scenes and the simulator (the
//! ground truth), the dataset writer, and the `plf-eval` command line.
#![warn(missing_docs)]

pub mod bench;
pub mod cli;
pub mod dataset;
pub mod export;
pub mod matrix;
pub mod metrics;
pub mod plots;
pub mod render;
pub mod scene;
pub mod simulate;
pub mod spec;
