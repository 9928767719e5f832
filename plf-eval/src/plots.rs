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
    let (x0, x1) = (xmin * 0.8, xmax * 1.25);
    let (ticks, grid) = log_ticks(x0, x1);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(
            (x0..x1)
                .log_scale()
                .with_key_points(ticks)
                .with_light_points(grid),
            // Room below the lowest row for the legend, so that it hides none.
            (ymin - 0.5 - 0.25 * (ymax - ymin))..(ymax + 0.5),
        )
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("held-out PSNR (dB)")
        .x_label_formatter(&|v| tick_label(*v))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    // Paper-row labels that would overprint one already drawn are left out (the tables name
    // every row): boxes in pixels, from the font's size.
    let mut placed: Vec<[i32; 4]> = Vec::new();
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
            let (px, py) = chart.backend_coord(&(cost(r), r.psnr_heldout_db));
            // About 5.5 pixels a character at 10 points, 11 a line; tried at the point, then
            // a line above and a line below it.
            let width = (r.label.chars().count() as f64 * 5.5).ceil() as i32;
            let free = [0, -12, 12].into_iter().map(|dy| {
                let (x, y) = (px + 6, py - 5 + dy);
                [x, y, x + width, y + 11]
            });
            let spot = free
                .into_iter()
                .find(|b| placed.iter().all(|p| !overlaps(b, p)));
            if let Some(b) = spot {
                placed.push(b);
                chart
                    .draw_series(std::iter::once(
                        EmptyElement::at((cost(r), r.psnr_heldout_db))
                            + Text::new(
                                r.label.clone(),
                                (b[0] - px, b[1] - py),
                                ("sans-serif", 10).into_font().color(&BLACK.mix(0.8)),
                            ),
                    ))
                    .map_err(e)?;
            }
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
        // An empty series: its legend entry only.
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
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

/// `image` with each caption's lines drawn on it in white, 12-point sans-serif, from its top
/// left corner (pixels) down: the labels of a sheet of renders.
///
/// # Errors
/// The drawing backend's error, as text.
pub(crate) fn captioned(
    image: &image::RgbaImage,
    captions: &[((i32, i32), Vec<String>)],
) -> Result<image::RgbaImage, String> {
    register_font();
    let size = image.dimensions();
    let mut rgb = image::DynamicImage::ImageRgba8(image.clone())
        .to_rgb8()
        .into_raw();
    {
        let area = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        let style = ("sans-serif", 12).into_font().color(&WHITE);
        for ((x, y), lines) in captions {
            for (i, line) in lines.iter().enumerate() {
                area.draw(&Text::new(line.as_str(), (*x, *y + 15 * i as i32), &style))
                    .map_err(|e| e.to_string())?;
            }
        }
        area.present().map_err(|e| e.to_string())?;
    }
    let rgb = image::RgbImage::from_raw(size.0, size.1, rgb)
        .ok_or_else(|| "caption buffer of the wrong size".to_owned())?;
    Ok(image::DynamicImage::ImageRgb8(rgb).to_rgba8())
}

/// The labelled ticks (1, 2 and 5 times the powers of ten) and the grid lines (every integer
/// multiple of each power of ten) of a log axis over `lo..hi` (both > 0), the two ends
/// labelled too where the range holds fewer than two such ticks.
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let (mut ticks, mut grid) = (Vec::new(), Vec::new());
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return (ticks, grid);
    }
    let mut decade = 10f64.powf(lo.log10().floor());
    // (A power of ten below f64's range is zero: no grid, the ends labelled.)
    while decade > 0.0 && decade <= hi {
        for m in 1..10 {
            let v = decade * f64::from(m);
            if (lo..=hi).contains(&v) {
                grid.push(v);
                if matches!(m, 1 | 2 | 5) {
                    ticks.push(v);
                }
            }
        }
        decade *= 10.0;
    }
    if ticks.len() < 2 {
        ticks.insert(0, lo);
        ticks.push(hi);
        ticks.dedup();
    }
    (ticks, grid)
}

/// A log axis's tick to three significant digits, without trailing zeros (`200`, `1000`,
/// `0.5`, `0.02`, `1.1`).
fn tick_label(v: f64) -> String {
    let digits = (2.0 - v.abs().log10().floor()).clamp(0.0, 6.0) as usize;
    let text = format!("{v:.digits$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        text
    }
}

/// Whether two pixel boxes `[x0, y0, x1, y1]` share any area.
fn overlaps(a: &[i32; 4], b: &[i32; 4]) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_are_one_two_five_and_label_without_spurious_decimals() {
        let (ticks, grid) = log_ticks(30.0, 2500.0);
        assert_eq!(ticks, vec![50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0]);
        assert_eq!(grid.first(), Some(&30.0));
        assert_eq!(grid.last(), Some(&2000.0));
        assert_eq!(grid.len(), 7 + 9 + 2);
        let (ticks, _) = log_ticks(0.7, 60.0);
        assert_eq!(ticks, vec![1.0, 2.0, 5.0, 10.0, 20.0, 50.0]);
        // No tick inside: the ends.
        assert_eq!(log_ticks(1.1, 1.9).0, vec![1.1, 1.9]);
        assert_eq!(log_ticks(0.8, 1.25).0, vec![0.8, 1.0, 1.25]);
        assert!(log_ticks(0.0, 1.0).0.is_empty());
        assert_eq!(log_ticks(5e-324, 1e-323).0, vec![5e-324, 1e-323]);
        assert_eq!(tick_label(1000.0), "1000");
        assert_eq!(tick_label(0.5), "0.5");
        assert_eq!(tick_label(0.02), "0.02");
        assert_eq!(tick_label(0.1 * 3.0), "0.3");
        assert_eq!(tick_label(1.1), "1.1");
        assert_eq!(tick_label(2500.0), "2500");
    }

    #[test]
    fn label_boxes_overlap_only_when_they_share_area() {
        assert!(overlaps(&[0, 0, 10, 10], &[5, 5, 15, 15]));
        assert!(!overlaps(&[0, 0, 10, 10], &[10, 0, 20, 10]));
        assert!(!overlaps(&[0, 0, 10, 10], &[0, 12, 10, 22]));
    }
}
