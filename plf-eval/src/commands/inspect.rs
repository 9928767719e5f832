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
    print!("{}", channel_text(&field.representation.channel_summary()));
    Ok(())
}

/// One of a channel's histogram figures (`points_at_order_3`, `points_above_rank_2`,
/// `points_with_1_lobe`) as a bin's label (`order 3`, `rank > 2`, `1 lobe`); `None` for a
/// figure of another kind.
fn histogram_bin(name: &str) -> Option<String> {
    let rest = name.strip_prefix("points_")?;
    let (how, rest) = rest.split_once('_')?;
    match how {
        "at" | "above" => {
            let (what, k) = rest.rsplit_once('_')?;
            k.parse::<u64>().ok()?;
            let op = if how == "at" { "" } else { "> " };
            Some(format!("{} {op}{k}", what.replace('_', " ")))
        }
        "with" => {
            let (k, what) = rest.split_once('_')?;
            k.parse::<u64>().ok()?;
            Some(format!("{k} {}", what.replace('_', " ")))
        }
        _ => None,
    }
}

/// A figure as text: whole numbers without decimals, others to two.
fn figure_text(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v:.2}")
    }
}

/// A histogram's bins: each one's label and how many points it holds.
type Bins = Vec<(String, f64)>;

/// The text form of a field's channel summaries: each channel's figures on a line, then the
/// histogram of its per-point budgets (points at each rank, order or lobe count) with bars,
/// once for all the channels that share it.
fn channel_text(channels: &[plf_core::ChannelSummary]) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    // (channel names, bins) of each distinct histogram, in the channels' order.
    let mut histograms: Vec<(Vec<&str>, Bins)> = Vec::new();
    for (i, c) in channels.iter().enumerate() {
        let (bins, rest): (Vec<_>, Vec<_>) = c
            .figures
            .iter()
            .partition(|(name, _)| histogram_bin(name).is_some());
        let figures: Vec<String> = rest
            .iter()
            .map(|(name, v)| format!("{} {}", name.replace('_', " "), figure_text(*v)))
            .collect();
        let head = if i == 0 {
            "  channels:   "
        } else {
            "              "
        };
        let line = format!("{head}{}: {}", c.channel, figures.join(", "));
        let _ = writeln!(out, "{}", line.trim_end());
        let bins: Bins = bins
            .iter()
            .filter_map(|(name, v)| Some((histogram_bin(name)?, *v)))
            .collect();
        if bins.is_empty() {
            continue;
        }
        match histograms.iter_mut().find(|(_, b)| *b == bins) {
            Some((names, _)) => names.push(c.channel),
            None => histograms.push((vec![c.channel], bins)),
        }
    }
    for (names, bins) in &histograms {
        let total: f64 = bins.iter().map(|(_, v)| v).sum();
        let top = bins.iter().map(|(_, v)| *v).fold(0.0, f64::max);
        let _ = writeln!(out, "  per-point budgets of {}:", names.join(", "));
        let width = bins
            .iter()
            .map(|(l, _)| l.chars().count())
            .max()
            .unwrap_or(0);
        let digits = figure_text(top).len();
        for (label, v) in bins {
            let share = if total > 0.0 { 100.0 * v / total } else { 0.0 };
            let bar = if top > 0.0 {
                "#".repeat((30.0 * v / top).round() as usize)
            } else {
                String::new()
            };
            let line = format!(
                "    {label:<width$}  {:>digits$}  {share:5.1} %  {bar}",
                figure_text(*v)
            );
            let _ = writeln!(out, "{}", line.trim_end());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use plf_core::ChannelSummary;

    #[test]
    fn histogram_figures_are_read_as_bins_and_others_are_not() {
        assert_eq!(
            histogram_bin("points_at_order_3").as_deref(),
            Some("order 3")
        );
        assert_eq!(
            histogram_bin("points_above_rank_2").as_deref(),
            Some("rank > 2")
        );
        assert_eq!(
            histogram_bin("points_with_1_lobe").as_deref(),
            Some("1 lobe")
        );
        assert_eq!(histogram_bin("mean_rank"), None);
        assert_eq!(histogram_bin("points_at_order_x"), None);
        assert_eq!(histogram_bin("points"), None);
    }

    #[test]
    fn channels_sharing_a_histogram_show_it_once_with_bars() {
        let summary = |channel, low: f64| ChannelSummary {
            channel,
            figures: vec![
                ("order", 2.0),
                ("mean_order", 1.5),
                ("points_at_order_0", low),
                ("points_at_order_1", 0.0),
                ("points_at_order_2", 10.0 - low),
            ],
        };
        let text = channel_text(&[summary("R", 5.0), summary("G", 5.0), summary("B", 2.0)]);
        assert!(text.contains("R: order 2, mean order 1.50"), "{text}");
        assert!(text.contains("per-point budgets of R, G:"), "{text}");
        assert!(text.contains("per-point budgets of B:"), "{text}");
        // B's order 2 holds 8 of 10 points, the longest bar.
        let line = text
            .lines()
            .skip_while(|l| !l.contains("of B:"))
            .find(|l| l.contains("order 2"))
            .unwrap();
        assert!(line.contains(" 80.0 %"), "{line}");
        assert!(line.ends_with(&"#".repeat(30)), "{line}");
        // No figures: no histogram, no panic.
        let bare = ChannelSummary {
            channel: "Y",
            figures: vec![],
        };
        assert_eq!(channel_text(&[bare]), "  channels:   Y:\n");
    }
}
