//! The library call a renderer makes, for scoring outside this program: read a field with
//! `read_field`, then `reconstruct_all` for the eye of every frame of a transforms file, and
//! write the colours (display values, f32 little endian, frame-major, then point, then R, G, B)
//! to a file. `tools/independent_score.py` scores them against the photographs, point i against
//! the capture's point i, so a field written in another order (`--order morton`) is refused.
//!
//! ```sh
//! cargo run --release -p plf-eval --example reconstruct_views -- FIELD.plf transforms_test.json OUT.f32
//! ```

use std::io::Write;
use std::process::ExitCode;

fn run(args: &[String]) -> Result<(), String> {
    let [_, field, cameras, out] = args else {
        return Err("usage: reconstruct_views FIELD.plf TRANSFORMS.json OUT.f32".into());
    };
    let f = plf_io::read_field(field.as_ref(), &plf_eval::backends::registry())
        .map_err(|e| e.to_string())?;
    // The scorer pairs point i's colours with the capture's point i.
    let order = plf_io::plf::read_header(field.as_ref())
        .map_err(|e| e.to_string())?
        .order;
    if order != plf_core::PointOrder::Input {
        return Err(format!(
            "{field}: its points are in {order} order, not the capture's, so their colours could not be paired with the photographs' points: encode it with `--order input` (`plf-eval score` puts such a field back itself)"
        ));
    }
    let t = plf_io::capture::Transforms::read(cameras.as_ref()).map_err(|e| e.to_string())?;
    let mut bytes = Vec::with_capacity(t.frames.len() * f.points.len() * 12);
    let mut colours = vec![[0.0f32; 3]; f.points.len()];
    for (i, frame) in t.frames.iter().enumerate() {
        let (eye, _) = frame.axes(i, cameras.as_ref()).map_err(|e| e.to_string())?;
        f.representation
            .reconstruct_all(&f.points, eye, &mut colours)
            .map_err(|e| e.to_string())?;
        for c in &colours {
            for v in f.encoding.to_display(*c) {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    std::fs::File::create(out)
        .and_then(|mut o| o.write_all(&bytes))
        .map_err(|e| format!("{out}: {e}"))?;
    eprintln!(
        "{} frames x {} points ({} values) written to {out}",
        t.frames.len(),
        f.points.len(),
        f.encoding
    );
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
