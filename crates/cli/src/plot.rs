//! Line plots as SVG (plotters, SVG backend: no font library needed).

use std::path::Path;

use plotters::prelude::*;

use crate::error::{CliResult, failure};

/// One named curve of a plot.
pub struct Series<'a> {
    /// Legend label.
    pub label: &'a str,
    /// Points `(x, y)`; non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// A shaded x-interval of a plot, with its legend label (the HIC windows of `impact`).
pub struct Shade<'a> {
    /// Start and end of the interval, in x units.
    pub from: f64,
    /// End of the interval.
    pub to: f64,
    /// Legend label.
    pub label: &'a str,
}

/// How a plot is framed: its size, whether the y range includes zero, the shaded intervals.
pub struct Frame<'a> {
    /// Width and height in pixels.
    pub size: (u32, u32),
    /// Whether the y range reaches zero (magnitudes and signed components read from zero).
    pub with_zero: bool,
    /// Intervals shaded behind the curves.
    pub shade: &'a [Shade<'a>],
}

/// The frame of [`line_plot`]: 800×500, the y range of the data alone, nothing shaded.
pub const PLAIN: Frame<'static> = Frame {
    size: (800, 500),
    with_zero: false,
    shade: &[],
};

/// Writes a line plot of `series` to `path` as an 800×500 SVG.
pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> CliResult {
    let svg = svg_text(title, x_label, y_label, series, &PLAIN)?;
    // Written only once drawn, and atomically: a failed plot leaves an earlier one in place.
    crate::output::write_all(&crate::output::Outputs::none(), path, svg.as_bytes())
}

/// A line plot of `series` in `frame` as SVG text; non-finite points are skipped, and a plot
/// without a finite point is an error naming its title.
pub fn svg_text(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    frame: &Frame,
) -> CliResult<String> {
    let finite = || {
        series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|p| p.0.is_finite() && p.1.is_finite())
    };
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut y0, mut y1) = if frame.with_zero {
        (0.0f64, 0.0f64)
    } else {
        (f64::INFINITY, f64::NEG_INFINITY)
    };
    for &(x, y) in finite() {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return Err(failure(format!("nothing to plot in '{title}'")));
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = if y1 > y0 {
        0.05 * (y1 - y0)
    } else {
        y0.abs().max(1.0) * 0.05
    };
    let (y0, y1) = (y0 - pad, y1 + pad);
    let mut svg = String::new();
    let draw = |svg: &mut String| -> Result<(), Box<dyn std::error::Error>> {
        let root = SVGBackend::with_string(svg, frame.size).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()?;
        for (k, s) in frame.shade.iter().enumerate() {
            let color = [RGBColor(255, 200, 120), RGBColor(170, 200, 255)][k % 2];
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(s.from, y0), (s.to, y1)],
                    color.mix(0.35).filled(),
                )))?
                .label(s.label)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.mix(0.35).filled())
                });
        }
        for (k, s) in series.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let pts = s
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite());
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
                .label(s.label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
        Ok(())
    };
    draw(&mut svg).map_err(|e| failure(format!("cannot draw '{title}': {e}")))?;
    Ok(svg)
}
