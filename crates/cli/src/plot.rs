//! Figures of `nh3d simulate` (PNG and SVG, plotters).
//!
//! Text is rendered with plotters' `ab_glyph` feature from DejaVu Sans
//! embedded in the binary (crate `dejavu`), so no system font is needed.

use std::error::Error;
use std::f64::consts::FRAC_PI_2;
use std::path::PathBuf;

use plotters::coord::Shift;
use plotters::prelude::*;

use nh3d_report::{
    color, linear_tick, log_tick, num, register_fonts, thin_for_pixels, OutputError, OutputSet,
    FONT, MIN_SEGMENT_PX,
};

use crate::traj::{Row, Trajectory};

type Res = Result<(), Box<dyn Error>>;

/// The figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Fig {
    Paths3d,
    Inputs,
    SphericalStates,
    CartesianStates,
    Lyapunov,
}

impl Fig {
    const ALL: [Fig; 5] = [
        Fig::Paths3d,
        Fig::Inputs,
        Fig::SphericalStates,
        Fig::CartesianStates,
        Fig::Lyapunov,
    ];

    fn name(self) -> &'static str {
        match self {
            Fig::Paths3d => "paths_3d",
            Fig::Inputs => "inputs",
            Fig::SphericalStates => "spherical_states",
            Fig::CartesianStates => "cartesian_states",
            Fig::Lyapunov => "lyapunov",
        }
    }

    fn size(self) -> (u32, u32) {
        match self {
            Fig::Paths3d => (900, 800),
            Fig::Inputs => (1000, 900),
            Fig::SphericalStates | Fig::CartesianStates => (1000, 1250),
            Fig::Lyapunov => (900, 600),
        }
    }
}

/// Renders every figure as `<name>.png` and `<name>.svg` into the output
/// set (staged; they appear with the rest of the command's files); returns
/// the paths they will have. `sensing` (how the controller saw the plant)
/// is a footnote of every figure.
pub fn render_all(
    set: &mut OutputSet,
    trajs: &[Trajectory],
    c: f64,
    sensing: &str,
) -> Result<Vec<PathBuf>, String> {
    register_fonts();
    let mut out = Vec::new();
    for fig in Fig::ALL {
        let png_name = format!("{}.png", fig.name());
        let png = set.staged_path(&png_name).map_err(|e| e.to_string())?;
        let res = (|| -> Res {
            let root = BitMapBackend::new(&png, fig.size()).into_drawing_area();
            draw(fig, &root, trajs, c, sensing)?;
            root.present()?;
            Ok(())
        })();
        res.map_err(|e| format!("cannot draw {}: {e}", set.final_path(&png_name).display()))?;
        out.push(set.final_path(&png_name));

        let svg_name = format!("{}.svg", fig.name());
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, fig.size()).into_drawing_area();
            draw(fig, &root, trajs, c, sensing)
                .and_then(|()| root.present().map_err(Into::into))
                .map_err(|e| format!("cannot draw {}: {e}", set.final_path(&svg_name).display()))?;
        }
        out.push(
            set.write(&svg_name, text.as_bytes())
                .map_err(|e: OutputError| e.to_string())?,
        );
    }
    Ok(out)
}

fn draw<DB: DrawingBackend>(
    fig: Fig,
    root: &DrawingArea<DB, Shift>,
    trajs: &[Trajectory],
    c: f64,
    sensing: &str,
) -> Res
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    // The footnote: the figures of a noisy run are not the paper's.
    let (_, height) = root.dim_in_pixel();
    let (root, foot) = root.split_vertically(height.saturating_sub(24));
    foot.draw(&Text::new(
        format!("sensing: {sensing}; states and V of the true plant"),
        (12, 4),
        (FONT, 15),
    ))?;
    let root = &root;
    match fig {
        Fig::Paths3d => paths_3d(root, trajs),
        Fig::Inputs => panels(
            root,
            trajs,
            "Control inputs",
            &[
                ("v [m/s]", &|r: &Row| r.applied[0], &[]),
                ("q [rad/s]", &|r: &Row| r.applied[1], &[]),
                ("r [rad/s]", &|r: &Row| r.applied[2], &[]),
            ],
        ),
        Fig::SphericalStates => panels(
            root,
            trajs,
            "Spherical states",
            &[
                ("rho [m]", &|r: &Row| r.sph[0], &[]),
                ("delta [rad]", &|r: &Row| r.sph[1], &[]),
                ("gamma [rad]", &|r: &Row| r.sph[2], &[]),
                (
                    "zeta [rad] (barrier ±pi/2)",
                    &|r: &Row| r.sph[3],
                    &[-FRAC_PI_2, FRAC_PI_2],
                ),
                ("theta [rad]", &|r: &Row| r.sph[4], &[]),
            ],
        ),
        Fig::CartesianStates => panels(
            root,
            trajs,
            "Cartesian states",
            &[
                ("x [m]", &|r: &Row| r.cart[0], &[]),
                ("y [m]", &|r: &Row| r.cart[1], &[]),
                ("z [m]", &|r: &Row| r.cart[2], &[]),
                ("psi [rad]", &|r: &Row| r.cart[3], &[]),
                ("theta [rad]", &|r: &Row| r.cart[4], &[]),
            ],
        ),
        Fig::Lyapunov => lyapunov(root, trajs, c),
    }
}

fn t_max(trajs: &[Trajectory]) -> f64 {
    let t = trajs
        .iter()
        .filter_map(|tr| tr.rows.last().map(|r| r.t))
        .fold(0.0f64, f64::max);
    if t > 0.0 {
        t
    } else {
        1.0
    }
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) || lo > hi {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * (1.0 + lo.abs().max(hi.abs())) {
        return (lo - 1.0, hi + 1.0);
    }
    (lo - 0.06 * span, hi + 0.06 * span)
}

fn label(i: usize, tr: &Trajectory) -> String {
    let _ = tr;
    format!("IC {}", i + 1)
}

type Getter<'a> = &'a dyn Fn(&Row) -> f64;

fn panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    trajs: &[Trajectory],
    title: &str,
    spec: &[(&str, Getter<'_>, &[f64])],
) -> Res
where
    DB::ErrorType: 'static,
{
    let root = root.titled(title, (FONT, 26))?;
    let areas = root.split_evenly((spec.len(), 1));
    let tm = t_max(trajs);
    for (k, ((name, get, hlines), area)) in spec.iter().zip(areas.iter()).enumerate() {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for tr in trajs {
            for r in &tr.rows {
                let v = get(r);
                if v.is_finite() {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
        }
        for &h in *hlines {
            lo = lo.min(h);
            hi = hi.max(h);
        }
        let (lo, hi) = padded(lo, hi);
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .margin_right(28)
            .x_label_area_size(if k + 1 == spec.len() { 40 } else { 24 })
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..tm, lo..hi)?;
        let y_tick = move |v: &f64| linear_tick(*v, hi - lo);
        let x_tick = move |v: &f64| linear_tick(*v, tm);
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(*name)
            .y_label_formatter(&y_tick)
            .x_label_formatter(&x_tick)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 15))
            .light_line_style(RGBColor(240, 240, 240))
            .max_light_lines(1);
        if k + 1 == spec.len() {
            mesh.x_desc("t [s]");
        }
        mesh.draw()?;
        for &h in *hlines {
            chart.draw_series(DashedLineSeries::new(
                [(0.0, h), (tm, h)],
                8,
                5,
                BLACK.stroke_width(1),
            ))?;
        }
        for (i, tr) in trajs.iter().enumerate() {
            let col = color(i);
            let pts = thin_for_pixels(
                tr.rows.iter().map(|r| (r.t, get(r))),
                |p| chart.backend_coord(p),
                MIN_SEGMENT_PX,
                |p| p.1.is_finite(),
            );
            chart
                .draw_series(LineSeries::new(pts, col.stroke_width(2)))?
                .label(label(i, tr))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], col.stroke_width(2)));
        }
        if k == 0 {
            chart
                .configure_series_labels()
                .label_font((FONT, 14))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()?;
        }
    }
    Ok(())
}

fn paths_3d<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, trajs: &[Trajectory]) -> Res
where
    DB::ErrorType: 'static,
{
    // Plotters' 3D "y" axis is vertical: plot (x, z, y).
    let mut lo = [0.0f64; 3];
    let mut hi = [0.0f64; 3];
    for tr in trajs {
        for r in &tr.rows {
            for d in 0..3 {
                if r.cart[d].is_finite() {
                    lo[d] = lo[d].min(r.cart[d]);
                    hi[d] = hi[d].max(r.cart[d]);
                }
            }
        }
    }
    let r = |d: usize| {
        let (a, b) = padded(lo[d], hi[d]);
        a..b
    };
    let span = [0, 1, 2].map(|d| r(d).end - r(d).start);
    let mut chart = ChartBuilder::on(root)
        .caption(
            "Closed-loop paths (x, y horizontal; z vertical); o start, x target",
            (FONT, 22),
        )
        .margin(20)
        .build_cartesian_3d(r(0), r(2), r(1))?;
    chart.with_projection(|mut p| {
        p.yaw = 0.7;
        p.pitch = 0.35;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .x_formatter(&|v| linear_tick(*v, span[0]))
        .y_formatter(&|v| linear_tick(*v, span[2]))
        .z_formatter(&|v| linear_tick(*v, span[1]))
        .label_style((FONT, 13))
        .light_grid_style(RGBColor(230, 230, 230))
        .max_light_lines(3)
        .draw()?;
    // The chart's projection applied to the axis coordinates in f64 (one
    // rounding, at the end), for the data paths.
    let spec = chart.as_coord_spec();
    let proj = *spec.projection();
    let ranges = [r(0), r(2), r(1)];
    let size = spec.map_3d(&ranges[0].end, &ranges[1].end, &ranges[2].end);
    let size = [size.0, size.1, size.2].map(f64::from);
    let project = |p: &(f64, f64, f64)| -> (i32, i32) {
        let f =
            |k: usize, v: f64| (v - ranges[k].start) / (ranges[k].end - ranges[k].start) * size[k];
        proj * (f(0, p.0), f(1, p.1), f(2, p.2))
    };
    for (i, tr) in trajs.iter().enumerate() {
        let col = color(i);
        // Projected in f64 (`project`) and thinned in pixel space
        // (thin_for_pixels): plotters' own 3D translate rounds every axis
        // to an integer and truncates the projection again, which draws a
        // saw-tooth through 3000 rows.
        let pts = thin_for_pixels(
            tr.rows
                .iter()
                .filter(|r| r.cart[..3].iter().all(|v| v.is_finite()))
                .map(|r| project(&(r.cart[0], r.cart[2], r.cart[1]))),
            |p| *p,
            MIN_SEGMENT_PX,
            |_| true,
        );
        root.draw(&PathElement::new(pts, col.stroke_width(2)))?;
        let start =
            |d: usize| linear_tick(tr.rows.first().map_or(f64::NAN, |r| r.cart[d]), span[d]);
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64, f64)>>())?
            .label(format!(
                "{} (start x = {}, y = {}, z = {})",
                label(i, tr),
                start(0),
                start(1),
                start(2)
            ))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], col.stroke_width(2)));
        if let Some(r0) = tr.rows.first() {
            chart.draw_series(std::iter::once(Circle::new(
                (r0.cart[0], r0.cart[2], r0.cart[1]),
                6,
                col.filled(),
            )))?;
        }
    }
    chart.draw_series(std::iter::once(Cross::new(
        (0.0, 0.0, 0.0),
        8,
        BLACK.stroke_width(3),
    )))?;
    chart
        .configure_series_labels()
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    Ok(())
}

fn lyapunov<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, trajs: &[Trajectory], c: f64) -> Res
where
    DB::ErrorType: 'static,
{
    let tm = t_max(trajs);
    let mut lo = f64::INFINITY;
    let mut hi = 0.0f64;
    for tr in trajs {
        for r in &tr.rows {
            if r.lyapunov.is_finite() && r.lyapunov > 0.0 {
                lo = lo.min(r.lyapunov);
                hi = hi.max(r.lyapunov);
            }
        }
    }
    if !(lo.is_finite() && hi > 0.0) {
        lo = 1e-12;
        hi = 1.0;
    }
    let (lo, hi) = (lo / 3.0, hi * 3.0);
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!(
                "Lyapunov function V(t); dashed: V(0) exp(-2ct), c = {}",
                num(c)
            ),
            (FONT, 22),
        )
        .margin(12)
        .margin_right(28)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..tm, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("V")
        .y_label_formatter(&|v| log_tick(*v))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for (i, tr) in trajs.iter().enumerate() {
        let col = color(i);
        let v0 = tr.rows.first().map_or(f64::NAN, |r| r.lyapunov);
        let t_end = tr.rows.last().map_or(0.0, |r| r.t);
        let n = 200;
        let bound: Vec<(f64, f64)> = (0..=n)
            .map(|k| {
                let t = t_end * f64::from(k) / f64::from(n);
                (t, v0 * (-2.0 * c * t).exp())
            })
            .filter(|&(_, b)| b >= lo)
            .collect();
        chart.draw_series(DashedLineSeries::new(bound, 10, 6, col.stroke_width(1)))?;
        let pts = thin_for_pixels(
            tr.rows
                .iter()
                .filter(|r| r.lyapunov > 0.0 && r.lyapunov.is_finite())
                .map(|r| (r.t, r.lyapunov)),
            |p| chart.backend_coord(p),
            MIN_SEGMENT_PX,
            |_| true,
        );
        chart
            .draw_series(LineSeries::new(pts, col.stroke_width(2)))?
            .label(label(i, tr))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}
