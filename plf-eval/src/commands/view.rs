//! `plf-eval view`.

use std::path::PathBuf;

use crate::error::{Error, Result};
use crate::view::{THREE_MODULES, Viewer, load_fields, parse_up, serve};

/// Orbit a field in the browser: a local web server with one page that draws the points as
/// splats (three.js, embedded in this binary; nothing is loaded from the network) and asks for
/// every point's colour, reconstructed here by the batch kernel, at each new eye. Two files are
/// shown side by side at the same eye, to compare backends or budgets.
///
/// Drag to orbit, right-drag or shift-drag to pan, scroll to zoom. The panel shows the
/// backend, bytes per point, the last frame's reconstruction time and latency, the eye, and a
/// toggle to the view-independent mean colour.
///
/// The server listens on loopback unless --bind says otherwise; it serves its page and the
/// fields it was given, nothing else.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The .plf file to show, and optionally a second one beside it.
    #[arg(required = true, num_args = 1..=2)]
    pub fields: Vec<PathBuf>,
    /// The port (0: any free port; the address is printed).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// The address to listen on. Anything but loopback exposes the fields to the network.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: String,
    /// Open the page in the desktop's browser (xdg-open / open).
    #[arg(long)]
    pub open: bool,
    /// Repeat each field to this many points (positions shifted per copy, as `bench` does),
    /// to feel the latency of a large field.
    #[arg(long, value_name = "POINTS")]
    pub tile: Option<usize>,
    /// The world axis kept up on screen (the capture layout's is z; a scene of another
    /// convention may want y or -z).
    #[arg(long, default_value = "z", allow_hyphen_values = true)]
    pub up: String,
    /// Threads answering requests (the reconstruction itself uses every core).
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
}

/// Run it: serve until interrupted.
///
/// # Errors
/// A field's error, or the address's when it cannot be bound.
pub fn run(a: Args) -> Result<()> {
    if THREE_MODULES.is_empty() {
        return Err(Error::usage(
            "this plf-eval was built without the viewer's three.js: run `npm ci --prefix plf-eval/viewer`, then rebuild (cargo build --release -p plf-eval)",
        ));
    }
    if a.tile == Some(0) {
        return Err(Error::usage("--tile: at least 1 point"));
    }
    let up = parse_up(&a.up)?;
    let fields = load_fields(&a.fields, a.tile)?;
    for f in &fields {
        eprintln!(
            "{}: {} points, {} ({:.1} B/point)",
            f.name,
            f.field.points.len(),
            f.field.representation.describe(),
            f.file_bytes as f64 / f.field.points.len().max(1) as f64
        );
    }
    let running = serve(
        Viewer::new(fields).with_up(up),
        &format!("{}:{}", a.bind, a.port),
        a.workers,
    )?;
    let url = format!("http://{}/", running.addr);
    // The one line a script waits for (the e2e test reads it).
    println!("listening on {url}");
    if a.open {
        let opener = if cfg!(target_os = "macos") {
            "open"
        } else {
            "xdg-open"
        };
        if let Err(e) = std::process::Command::new(opener).arg(&url).spawn() {
            eprintln!("warning: could not start {opener}: {e}; open {url} yourself");
        }
    }
    running.join();
    Ok(())
}
