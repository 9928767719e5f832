//! `plf-eval`: simulate scenes, capture datasets, encode, inspect and export point light fields.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use plf_eval::commands::{
    bench, capture, encode, export, inspect, matrix, merge, reconstruct, render, score, simulate,
    view,
};
use plf_io::files::escape_control;

/// Point light fields: per-point, view-dependent colour for point renderers.
///
/// A typical path: simulate a scene (or photograph one), encode it with a backend, inspect the
/// file, export it.
///
///   plf-eval simulate scenes/bunny.toml -o /tmp/b
///   plf-eval encode /tmp/b --backend svd:40x40:20% --color rgb -o /tmp/b.plf
///   plf-eval inspect /tmp/b.plf
///   plf-eval view /tmp/b.plf --open          # orbit it in the browser
///
/// Exit status: 0 success, 2 usage (a malformed flag, specification or output path), 3 input
/// (an invalid scene, dataset, file or data), 4 I/O (the system refused a read or write).
#[derive(Parser)]
#[command(name = "plf-eval", version, about, verbatim_doc_comment)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    Simulate(simulate::Args),
    Capture(capture::Args),
    Encode(encode::Args),
    Inspect(inspect::Args),
    Matrix(matrix::Args),
    Merge(merge::Args),
    Reconstruct(reconstruct::Args),
    Render(render::Args),
    Score(score::Args),
    Bench(bench::Args),
    Export(export::Args),
    View(view::Args),
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Simulate(a) => simulate::run(a),
        Command::Capture(a) => capture::run(a),
        Command::Encode(a) => encode::run(a),
        Command::Inspect(a) => inspect::run(a),
        Command::Matrix(a) => matrix::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Reconstruct(a) => reconstruct::run(a),
        Command::Render(a) => render::run(a),
        Command::Score(a) => score::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Export(a) => export::run(a),
        Command::View(a) => view::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Messages may quote untrusted text (file names, strings from files): control
            // characters are shown escaped, never sent to the terminal.
            eprintln!("error: {}", escape_control(&e.report(), true));
            ExitCode::from(e.exit_code())
        }
    }
}
