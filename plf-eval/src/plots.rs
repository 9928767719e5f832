//! Plots of the matrix (plotters, PNG and SVG): held-out PSNR against reconstruction time ("what
//! accuracy costs in time") and against bytes per point, Pareto fronts marked, the baselines as
//! a line, paper rows labelled.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::backends::BACKENDS;
use crate::matrix::RowResult;

const FONT: &[u8] = include_bytes!("../../data/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

type Cost = fn(&RowResult) -> f64;
type OnFront = fn(&RowResult) -> bool;
/// File stem, cost, Pareto flag, x-axis label, title.
type PlotSpec = (&'static str, Cost, OnFront, &'static str, &'static str);

fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rows: &[RowResult],
    cost: Cost,
    on_front: OnFront,
    x_label: &str,
    title: &str,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    area.fill(&WHITE).map_err(e)?;
    let finite: Vec<&RowResult> = rows
        .iter()
        .filter(|r| r.psnr_heldout_db.is_finite() && cost(r) > 0.0)
        .collect();
    if finite.is_empty() {
        return Ok(());
    }
    let (xmin, xmax) = finite.iter().fold((f64::MAX, f64::MIN), |(a, b), r| {
        (a.min(cost(r)), b.max(cost(r)))
    });
    let (ymin, ymax) = finite.iter().fold((f64::MAX, f64::MIN), |(a, b), r| {
        (a.min(r.psnr_heldout_db), b.max(r.psnr_heldout_db))
    });
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(
            (xmin * 0.8..xmax * 1.25).log_scale(),
            (ymin - 0.5)..(ymax + 0.5),
        )
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("held-out PSNR (dB)")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    // One colour per backend, in the backend list's order.
    const PALETTE: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(140, 86, 75),
    ];
    let colour_of = |kind: &str| {
        let i = BACKENDS.iter().position(|b| b.kind() == kind).unwrap_or(0);
        PALETTE[i % PALETTE.len()]
    };
    let grey = RGBColor(90, 90, 90);
    // The baselines: one line through them, so a row above it earns its cost.
    let mut base: Vec<&RowResult> = finite
        .iter()
        .copied()
        .filter(|r| r.role == "baseline")
        .collect();
    base.sort_by(|a, b| cost(a).total_cmp(&cost(b)));
    if !base.is_empty() {
        chart
            .draw_series(LineSeries::new(
                base.iter().map(|r| (cost(r), r.psnr_heldout_db)),
                grey.stroke_width(2),
            ))
            .map_err(e)?
            .label("baselines: mean colour, least-squares SH l = 2, 3, 4 on the samples")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], grey.stroke_width(2))
            });
        for r in &base {
            let short = r
                .label
                .trim_start_matches("baseline: ")
                .replace("least-squares SH ", "LS ")
                .replace(" on the samples", "");
            chart
                .draw_series([EmptyElement::at((cost(r), r.psnr_heldout_db))
                    + Rectangle::new([(-4, -4), (4, 4)], grey.filled())
                    + Text::new(short, (6, 4), ("sans-serif", 11).into_font().color(&grey))])
                .map_err(e)?;
        }
    }
    for r in finite.iter().filter(|r| r.role != "baseline") {
        let c = colour_of(&r.backend);
        let style = if r.color == "yiq" {
            c.mix(0.45).filled()
        } else {
            c.filled()
        };
        chart
            .draw_series(std::iter::once(Circle::new(
                (cost(r), r.psnr_heldout_db),
                4,
                style,
            )))
            .map_err(e)?;
        if r.paper_kb.is_some() {
            chart
                .draw_series(std::iter::once(Text::new(
                    r.label.clone(),
                    (cost(r), r.psnr_heldout_db),
                    ("sans-serif", 10).into_font().color(&BLACK.mix(0.8)),
                )))
                .map_err(e)?;
        }
    }
    let mut front: Vec<&RowResult> = finite.iter().copied().filter(|r| on_front(r)).collect();
    front.sort_by(|a, b| cost(a).total_cmp(&cost(b)));
    chart
        .draw_series(LineSeries::new(
            front.iter().map(|r| (cost(r), r.psnr_heldout_db)),
            BLACK.stroke_width(2),
        ))
        .map_err(e)?
        .label("Pareto front")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(2)));
    for b in BACKENDS {
        let c = colour_of(b.kind());
        chart
            .draw_series(std::iter::once(Circle::new((xmin, ymin), 0, c.filled())))
            .map_err(e)?
            .label(format!("{} (pale: YIQ)", b.kind()))
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, c.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    area.present().map_err(e)?;
    Ok(())
}

/// Write `psnr_vs_time.{png,svg}` and `psnr_vs_size.{png,svg}` into `dir`; returns the paths.
///
/// # Errors
/// An error naming the file that could not be drawn or written.
pub fn write_plots(
    dir: &Path,
    rows: &[RowResult],
) -> crate::error::Result<Vec<std::path::PathBuf>> {
    use crate::error::Error;
    register_font();
    let mut written = Vec::new();
    let plots: [PlotSpec; 2] = [
        (
            "psnr_vs_time",
            |r| r.reconstruct_ns_per_point,
            |r| r.pareto_time,
            "batch reconstruction, ns per point (one thread, log)",
            "What accuracy costs in time",
        ),
        (
            "psnr_vs_size",
            |r| r.bytes_per_point,
            |r| r.pareto_size,
            "file bytes per point (log)",
            "What accuracy costs in bytes",
        ),
    ];
    // Drawn in memory, then written atomically (never through a FIFO or a device at the path).
    const SIZE: (u32, u32) = (1100, 720);
    for (name, cost, front, xl, title) in plots {
        let png = dir.join(format!("{name}.png"));
        let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
        {
            let area = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
            draw(&area, rows, cost, front, xl, title)
                .map_err(|e| Error::input(format!("{}: {e}", png.display())))?;
        }
        let img = image::RgbImage::from_raw(SIZE.0, SIZE.1, rgb).ok_or_else(|| {
            Error::input(format!("{}: plot buffer of the wrong size", png.display()))
        })?;
        crate::output::save_image(&png, &image::DynamicImage::ImageRgb8(img).to_rgba8())?;
        let svg = dir.join(format!("{name}.svg"));
        let mut text = String::new();
        {
            let area = SVGBackend::with_string(&mut text, SIZE).into_drawing_area();
            draw(&area, rows, cost, front, xl, title)
                .map_err(|e| Error::input(format!("{}: {e}", svg.display())))?;
        }
        crate::output::save_text(&svg, &text)?;
        written.push(png);
        written.push(svg);
    }
    Ok(written)
}
