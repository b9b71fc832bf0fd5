//! Figures of the study (PNG and SVG, plotters), drawn as in
//! `crates/cli/src/plot.rs`: text is rendered with plotters' `ab_glyph`
//! feature from DejaVu Sans embedded in the binary (crate `dejavu`); the
//! fonts are registered before anything is drawn.

use std::error::Error;

use plotters::coord::Shift;
use plotters::prelude::*;

use nh3d_report::{color, log_tick, register_fonts, OutputSet, FONT};

type Res = Result<(), Box<dyn Error>>;

/// A named polyline (or point set).
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Draw as a line (else as markers).
    pub line: bool,
}

/// A figure: one or more panels with a shared title.
#[derive(Clone, Debug)]
pub struct Figure {
    /// File stem.
    pub name: String,
    /// Figure title.
    pub title: String,
    /// `(panel title, series)`.
    pub panels: Vec<(String, Vec<Series>)>,
    /// x axis label.
    pub x_desc: String,
    /// y axis label.
    pub y_desc: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis (else linear, for signed data such as inputs).
    pub log_y: bool,
}

/// Whether a point can be drawn on the axes.
fn drawable(x: f64, y: f64, log_x: bool, log_y: bool) -> bool {
    x.is_finite() && y.is_finite() && (!log_y || y > 0.0) && (!log_x || x > 0.0)
}

fn bounds(panels: &[(String, Vec<Series>)], log_x: bool, log_y: bool) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (_, ss) in panels {
        for s in ss {
            for &(x, y) in &s.points {
                if drawable(x, y, log_x, log_y) {
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
            }
        }
    }
    if !(x0.is_finite() && x1 > x0) {
        (x0, x1) = (if log_x { 1e-3 } else { 0.0 }, 1.0);
    }
    if !log_y {
        if !(y0.is_finite() && y1 > y0) {
            (y0, y1) = (-1.0, 1.0);
        }
        let pad = 0.08 * (y1 - y0);
        return ((x0, x1), (y0 - pad, y1 + pad));
    }
    if !(y0.is_finite() && y1 > y0) {
        (y0, y1) = (1e-12, 1.0);
    }
    let (x0, x1) = if log_x {
        (x0 / 1.5, x1 * 1.5)
    } else {
        (x0, x1)
    };
    ((x0, x1), ((y0 / 3.0).max(1e-300), y1 * 3.0))
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> Res
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let root = root.titled(&fig.title, (FONT, 22))?;
    let areas = root.split_evenly((fig.panels.len().max(1), 1));
    let ((x0, x1), (y0, y1)) = bounds(&fig.panels, fig.log_x, fig.log_y);
    for (k, ((ptitle, series), area)) in fig.panels.iter().zip(areas.iter()).enumerate() {
        let last = k + 1 == fig.panels.len();
        if fig.log_x {
            let mut chart = ChartBuilder::on(area)
                .caption(ptitle, (FONT, 16))
                .margin(8)
                .margin_right(24)
                .x_label_area_size(40)
                .y_label_area_size(80)
                .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
            chart
                .configure_mesh()
                .x_desc(&fig.x_desc)
                .y_desc(&fig.y_desc)
                .x_label_formatter(&|v| log_tick(*v))
                .y_label_formatter(&|v| log_tick(*v))
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 14))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            draw_series(&mut chart, series, SeriesLabelPosition::UpperLeft, true)?;
        } else if fig.log_y {
            let mut chart = ChartBuilder::on(area)
                .caption(ptitle, (FONT, 16))
                .margin(8)
                .margin_right(24)
                .x_label_area_size(if last { 40 } else { 28 })
                .y_label_area_size(80)
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())?;
            let mut mesh = chart.configure_mesh();
            mesh.y_desc(&fig.y_desc)
                .y_label_formatter(&|v| log_tick(*v))
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 14))
                .light_line_style(RGBColor(235, 235, 235));
            if last {
                mesh.x_desc(&fig.x_desc);
            }
            mesh.draw()?;
            draw_series(&mut chart, series, SeriesLabelPosition::UpperRight, true)?;
        } else {
            let mut chart = ChartBuilder::on(area)
                .caption(ptitle, (FONT, 16))
                .margin(8)
                .margin_right(24)
                .x_label_area_size(if last { 40 } else { 28 })
                .y_label_area_size(80)
                .build_cartesian_2d(x0..x1, y0..y1)?;
            let mut mesh = chart.configure_mesh();
            mesh.y_desc(&fig.y_desc)
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 14))
                .light_line_style(RGBColor(235, 235, 235));
            if last {
                mesh.x_desc(&fig.x_desc);
            }
            mesh.draw()?;
            draw_series(&mut chart, series, SeriesLabelPosition::UpperRight, false)?;
        }
    }
    Ok(())
}

fn draw_series<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    series: &[Series],
    legend: SeriesLabelPosition,
    log_y: bool,
) -> Res
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    for (i, s) in series.iter().enumerate() {
        let col = color(i);
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|&(x, y)| drawable(x, y, false, log_y))
            .collect();
        if s.line {
            chart
                .draw_series(LineSeries::new(pts, col.stroke_width(2)))?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], col.stroke_width(2)));
        } else {
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, col.filled())))?
                .label(s.label.clone())
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, col.filled()));
        }
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(legend)
        .draw()?;
    Ok(())
}

/// Renders `fig` as `<name>.png` and `<name>.svg` into the output set
/// (staged; they appear with the rest of the study's files); returns the
/// SVG text (for inlining in the report).
///
/// # Errors
/// A message naming the file that could not be drawn or written.
pub fn render(set: &mut OutputSet, fig: &Figure) -> Result<String, String> {
    register_fonts();
    let h = 60 + 300 * u32::try_from(fig.panels.len().max(1)).unwrap_or(1);
    let size = (900, h);
    let png_name = format!("{}.png", fig.name);
    let png = set.staged_path(&png_name).map_err(|e| e.to_string())?;
    let res = (|| -> Res {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw(&root, fig)?;
        root.present()?;
        Ok(())
    })();
    res.map_err(|e| format!("cannot draw {}: {e}", set.final_path(&png_name).display()))?;
    let svg_name = format!("{}.svg", fig.name);
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw(&root, fig)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| format!("cannot draw {}: {e}", set.final_path(&svg_name).display()))?;
    }
    set.write(&svg_name, text.as_bytes())
        .map_err(|e| e.to_string())?;
    Ok(text)
}
