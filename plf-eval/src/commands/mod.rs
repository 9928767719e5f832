//! One module per subcommand: its clap arguments and its `run`.

pub mod bench;
pub mod capture;
pub mod encode;
pub mod export;
pub mod inspect;
pub mod matrix;
pub mod merge;
pub mod reconstruct;
pub mod render;
pub mod score;
pub mod simulate;
pub mod view;
