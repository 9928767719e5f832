//! `plf-eval inspect`.

use std::path::PathBuf;

use plf_color::ColorEncoding;
use plf_io::files::{escape_control, escape_json_for_terminal};
use plf_io::plf::{Compression, PointForm};

use crate::backends::registry;
use crate::error::{Context, Result};

/// Show a .plf file: header, kind, parameters, size, and per-channel rank or order.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The .plf file.
    pub field: PathBuf,
    /// JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Run it.
///
/// # Errors
/// The file's error.
pub fn run(a: Args) -> Result<()> {
    let path = &a.field;
    let head = plf_io::read_header(path)?;
    let field = plf_io::read_field(path, &registry())?;
    // Each channel's figures as the backend reports them (ranks, orders), integers as such.
    let channels: Vec<serde_json::Value> = field
        .representation
        .channel_summary()
        .iter()
        .map(|c| {
            let mut o = serde_json::Map::new();
            o.insert("channel".into(), c.channel.into());
            for (name, v) in &c.figures {
                let v = if v.fract() == 0.0 && v.abs() < 1e15 {
                    serde_json::json!(*v as i64)
                } else {
                    serde_json::json!(v)
                };
                o.insert((*name).into(), v);
            }
            serde_json::Value::Object(o)
        })
        .collect();
    let n = head.points.max(1);
    if a.json {
        let v = serde_json::json!({
            "file": path.display().to_string(),
            "format_version": head.version,
            "kind": head.kind,
            "parameters": head.parameters,
            "source": head.source,
            "color_space": head.encoding.name(),
            "point_form": head.point_form.name(),
            "compression": head.compression.name(),
            "point_order": head.order.name(),
            "points": head.points,
            "file_bytes": head.file_bytes,
            "file_kib": head.file_bytes as f64 / 1024.0,
            "bytes_per_point": head.file_bytes as f64 / n as f64,
            "payload_bytes": head.payload_bytes,
            "channels": channels,
        });
        let text = serde_json::to_string_pretty(&v).input_at(path.display())?;
        println!("{}", escape_json_for_terminal(&text));
        return Ok(());
    }
    // The strings come from the file: shown with control characters escaped.
    let shown = |s: &str| escape_control(s, false);
    println!(
        "{}: .plf version {}, kind `{}`",
        shown(&path.display().to_string()),
        head.version,
        head.kind
    );
    println!("  parameters: {}", shown(&head.parameters));
    println!("  source:     {}", shown(&head.source));
    println!(
        "  values:     {} ({})",
        head.encoding,
        match head.encoding {
            ColorEncoding::Display => "sRGB-encoded display values, shown as they are",
            ColorEncoding::Linear => "linear light, sRGB-encoded for display",
        }
    );
    println!(
        "  points:     {} ({}, {}, {})",
        head.points,
        match head.point_form {
            PointForm::F32 => "positions and normals as f32",
            PointForm::Compact => "compact: 16-bit positions, octahedral normals",
        },
        match head.compression {
            Compression::None => "not compressed",
            Compression::Zstd => "zstd-compressed",
        },
        match head.order {
            plf_core::PointOrder::Input => "in input order",
            plf_core::PointOrder::Morton => "in Morton order",
        }
    );
    println!(
        "  size:       {} bytes = {:.1} KiB, {:.1} bytes per point (payload {} bytes)",
        head.file_bytes,
        head.file_bytes as f64 / 1024.0,
        head.file_bytes as f64 / n as f64,
        head.payload_bytes
    );
    for c in &channels {
        println!("  channel:    {c}");
    }
    Ok(())
}
