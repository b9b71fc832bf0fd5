//! The accuracy of the single-precision law (`nh3d_generated::single`):
//! every number of docs/f32.md, and its figure.
//!
//! `cargo run --release -p nh3d-bench --bin f32_map [-- --svg docs/f32-error.svg]`
//!
//! Prints (1) the region and the bound, (2) for each test set of the
//! conformance test (`tests/tests/single.rs`, the same seeded sets) how many
//! answers lie inside and their worst error, (3) the worst error of the
//! unchecked f32 core by decade of `|tan zeta|` with the region's other
//! bounds held, which shows where the region's `zeta` edge comes from, (4) how
//! many of the certification's default 10,000 seeded initial conditions
//! (crates/certify/src/sampling.rs) lie inside, per stratum. With `--svg`
//! it writes the figure: the worst error over `(tan zeta, rho)` cells.

use std::collections::BTreeMap;
use std::path::PathBuf;

use nh3d_certify::{draw_sample, Config};
use nh3d_conformance::single::{
    checked, dense_sweep, raw_error, tally, test_sets, to_f32, SweepKind,
};
use nh3d_generated::single::{self, ERROR_BOUND, ERROR_FLOOR, REGION};
use nh3d_report::{register_fonts, write_atomic, FONT};
use plotters::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Inside the region's bounds other than `zeta` (for the decade table).
fn inside_but_zeta(s: [f64; 5], g: [f64; 5]) -> bool {
    let (s32, g32) = to_f32(s, g);
    let wide = single::F32Region {
        zeta_max: core::f32::consts::FRAC_PI_2,
        ..REGION
    };
    let [k1, k2, k3, k4, k5] = g32;
    wide.check(
        &single::Spherical::from_array(s32),
        &single::Gains { k1, k2, k3, k4, k5 },
    )
    .is_ok()
}

fn decade_table() {
    println!("worst error of the unchecked f32 core by |tan zeta| decade (other bounds of the region held;");
    println!("dense sweep, 1,200,000 points, seed 0x5eed_da7a):");
    type Worst = (f64, usize, Option<(SweepKind, [f64; 5], [f64; 5])>);
    let mut worst: BTreeMap<i32, Worst> = BTreeMap::new();
    let mut worst_in_region: Worst = (0.0, 0, None);
    for (kind, s, g) in dense_sweep(1_200_000, 0x5eed_da7a) {
        if !inside_but_zeta(s, g) {
            continue;
        }
        let Some(e) = raw_error(s, g) else { continue };
        #[allow(clippy::cast_possible_truncation)]
        let decade = s[3].tan().abs().log10().floor() as i32;
        let w = worst.entry(decade).or_insert((0.0, 0, None));
        if e > w.0 {
            *w = (e, w.1, Some((kind, s, g)));
        }
        w.1 += 1;
        let (s32, g32) = to_f32(s, g);
        if checked(s32, g32).is_ok() {
            worst_in_region.1 += 1;
            if e > worst_in_region.0 {
                worst_in_region = (e, worst_in_region.1, Some((kind, s, g)));
            }
        }
    }
    for (d, (e, n, at)) in &worst {
        if (-4..=7).contains(d) {
            println!(
                "  |tan zeta| in [1e{d}, 1e{}): {n:>7} points, worst {e:.3e} ({:?})",
                d + 1,
                at.map(|a| a.0)
            );
        }
    }
    println!(
        "  inside the region: {} points, worst {:.3e} at {:?}",
        worst_in_region.1, worst_in_region.0, worst_in_region.2
    );
}

fn certification_fraction() {
    let cfg = Config::default();
    let mut by_stratum: BTreeMap<&'static str, (usize, usize)> = BTreeMap::new();
    let (mut inside, mut total) = (0, 0);
    for i in 0..cfg.samples {
        let Ok(sample) = draw_sample(&cfg, i) else {
            println!("  sample {i}: could not be drawn");
            continue;
        };
        let (s, g) = to_f32(sample.ic, sample.gains);
        let ok = checked(s, g).is_ok();
        let e = by_stratum.entry(sample.stratum.name()).or_insert((0, 0));
        e.0 += usize::from(ok);
        e.1 += 1;
        inside += usize::from(ok);
        total += 1;
    }
    println!(
        "certification sample set (Config::default(): {} samples, seed {}): initial conditions inside the f32 region: {inside} of {total} ({:.1}%)",
        cfg.samples,
        cfg.seed,
        100.0 * inside as f64 / total as f64
    );
    for (name, (k, n)) in by_stratum {
        println!("  {name:<14} {k:>5} of {n:>5}");
    }
}

/// Cells of the figure: `log10 |tan zeta|` in [-3, 6], `log10 rho` in [-6, 6].
const TAN_DECADES: (f64, f64) = (-3.0, 6.0);
const RHO_DECADES: (f64, f64) = (-6.0, 6.0);
const CELLS: (usize, usize) = (36, 48);
const POINTS_PER_CELL: usize = 200;

/// Worst error of the unchecked f32 core in each cell; the other variables
/// random (angles uniform in [-20, 20], gains paper or log-uniform in [0.1, 10]).
fn error_map() -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_00f1);
    let mut map = vec![vec![0.0f64; CELLS.1]; CELLS.0];
    for (i, row) in map.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            for _ in 0..POINTS_PER_CELL {
                let t = TAN_DECADES.0
                    + (TAN_DECADES.1 - TAN_DECADES.0) * (i as f64 + rng.random_range(0.0..1.0))
                        / CELLS.0 as f64;
                let r = RHO_DECADES.0
                    + (RHO_DECADES.1 - RHO_DECADES.0) * (j as f64 + rng.random_range(0.0..1.0))
                        / CELLS.1 as f64;
                let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                let zeta = sign * 10f64.powf(t).atan();
                let gains = if rng.random_bool(0.5) {
                    core::array::from_fn(|_| 10f64.powf(rng.random_range(-1.0..1.0)))
                } else {
                    nh3d_conformance::PAPER_GAINS
                };
                let s = [
                    10f64.powf(r),
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-20.0..20.0),
                    zeta,
                    rng.random_range(-20.0..20.0),
                ];
                if let Some(e) = raw_error(s, gains) {
                    *cell = cell.max(e);
                }
            }
        }
    }
    map
}

/// Colour of `log10(error)` on [-7, 0]: blue (accurate) through yellow
/// (the bound, -3) to red.
fn heat(log_err: f64) -> RGBColor {
    let x = ((log_err + 7.0) / 7.0).clamp(0.0, 1.0);
    let lerp = |a: (u8, u8, u8), b: (u8, u8, u8), t: f64| {
        let f = |p: u8, q: u8| (f64::from(p) + (f64::from(q) - f64::from(p)) * t).round() as u8;
        RGBColor(f(a.0, b.0), f(a.1, b.1), f(a.2, b.2))
    };
    let (blue, yellow, red) = ((49, 54, 149), (254, 224, 144), (165, 0, 38));
    // The bound 1e-3 sits at x = 4/7.
    let mid = 4.0 / 7.0;
    if x < mid {
        lerp(blue, yellow, x / mid)
    } else {
        lerp(yellow, red, (x - mid) / (1.0 - mid))
    }
}

fn figure(map: &[Vec<f64>]) -> Result<String, Box<dyn std::error::Error>> {
    register_fonts();
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, (900, 640)).into_drawing_area();
        root.fill(&WHITE)?;
        let (plot, bar) = root.split_horizontally(780);
        let mut chart = ChartBuilder::on(&plot)
            .caption(
                "f32 law: worst error over (tan zeta, rho) cells",
                (FONT, 22),
            )
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(TAN_DECADES.0..TAN_DECADES.1, RHO_DECADES.0..RHO_DECADES.1)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("log10 |tan zeta|")
            .y_desc("log10 rho")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 15))
            .draw()?;
        let dx = (TAN_DECADES.1 - TAN_DECADES.0) / CELLS.0 as f64;
        let dy = (RHO_DECADES.1 - RHO_DECADES.0) / CELLS.1 as f64;
        chart.draw_series(map.iter().enumerate().flat_map(|(i, row)| {
            row.iter().enumerate().map(move |(j, e)| {
                let x0 = TAN_DECADES.0 + i as f64 * dx;
                let y0 = RHO_DECADES.0 + j as f64 * dy;
                Rectangle::new(
                    [(x0, y0), (x0 + dx, y0 + dy)],
                    heat(e.max(1e-12).log10()).filled(),
                )
            })
        }))?;
        // The region's edges in this plane: |tan zeta| <= 150, rho <= 1e4.
        let t_max = f64::from(REGION.zeta_max).tan().log10();
        let r_max = f64::from(REGION.rho_max).log10();
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![
                    (TAN_DECADES.0, r_max),
                    (t_max, r_max),
                    (t_max, RHO_DECADES.0),
                ],
                BLACK.stroke_width(3),
            )))?
            .label("f32 region (|tan zeta| <= 150, rho <= 1e4)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(3)));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        // Colour bar: log10 error from -7 to 0.
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(50)
            .margin_bottom(60)
            .margin_right(10)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..1.0, -7.0..0.0)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc("log10 error")
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .draw()?;
        cb.draw_series((0..140).map(|k| {
            let y0 = -7.0 + f64::from(k) * 0.05;
            Rectangle::new([(0.0, y0), (1.0, y0 + 0.05)], heat(y0 + 0.025).filled())
        }))?;
        cb.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, ERROR_BOUND.log10()), (1.0, ERROR_BOUND.log10())],
            BLACK.stroke_width(2),
        )))?;
        root.present()?;
    }
    Ok(text)
}

fn main() {
    let mut svg: Option<PathBuf> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match (a.as_str(), args.next()) {
            ("--svg", Some(p)) => svg = Some(PathBuf::from(p)),
            _ => {
                eprintln!("usage: f32_map [--svg FILE.svg]");
                std::process::exit(2);
            }
        }
    }
    println!(
        "f32 region: |zeta| <= {} (|tan zeta| <= {:.1}), rho <= {:e}, |delta| <= {}, |gamma|, |theta| <= {}, gains in [{:e}, {:e}]",
        REGION.zeta_max,
        f64::from(REGION.zeta_max).tan(),
        REGION.rho_max,
        REGION.delta_max,
        REGION.angle_max,
        REGION.gain_min,
        REGION.gain_max
    );
    println!(
        "error bound {ERROR_BOUND:e} (max |u32 - u| / max(max |u|, {ERROR_FLOOR:e} * accuracy_scale), u = f64 law at the f32 inputs)"
    );
    println!();
    let (mut inside, mut total, mut worst) = (0usize, 0usize, 0.0f64);
    for (name, points) in test_sets() {
        let t = tally(&points, checked);
        println!(
            "{name:<30} {:>7} points, {:>7} inside, worst error inside {:.3e}",
            points.len(),
            t.ok,
            t.worst
        );
        inside += t.ok;
        total += points.len();
        worst = worst.max(t.worst);
    }
    println!("all test sets: {inside} of {total} inside, worst error inside {worst:.3e}");
    println!();
    decade_table();
    println!();
    certification_fraction();
    if let Some(path) = svg {
        let map = error_map();
        match figure(&map)
            .map_err(|e| e.to_string())
            .and_then(|text| write_atomic(&path, text.as_bytes()).map_err(|e| e.to_string()))
        {
            Ok(()) => println!("\nwrote {}", path.display()),
            Err(e) => {
                eprintln!("f32_map: could not write {}: {e}", path.display());
                std::process::exit(1);
            }
        }
    }
}
