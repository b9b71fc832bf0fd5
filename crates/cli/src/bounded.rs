//! The "Bounded redesign" section of `nh3d report`: the nominal law, the
//! saturated CLF-QP filter and the clipped baseline side by side, from one
//! near-singular start (figures and a table from the simulated rows) and on
//! the same seeded certification starts (a small `run_variant` per variant).
//!
//! Every number printed comes from the runs; nothing is hard-coded.

use std::error::Error;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nh3d_certify::{run_variant, Bounds, Certification, Config, HtmlSection, Variant, V_MONO_TOL};
use nh3d_generated::Gains;
use plotters::coord::Shift;
use plotters::prelude::*;

use nh3d_report::{color, log_tick, num, register_fonts, Figure, OutputSet, Report, Section, FONT};

use crate::simulate::{parse_ic, simulate_one, Outcome, Plant, Row, Setup, Trajectory};
use crate::CliError;

/// The near-singular start: 0.1 m off the vertical through the target at
/// 1 m height (`tan zeta0 = 10`).
pub const NEAR_SINGULAR_IC: &str = "cart:0.1,0,1,0,0";
/// Horizon of the near-singular runs (s).
pub const T_END: f64 = 60.0;
/// Output period of the near-singular runs (s).
pub const DT_OUT: f64 = 0.01;
/// Convergence level of the table.
pub const V_CONV: f64 = 1e-6;
/// Samples of the side-by-side certification.
pub const CERT_SAMPLES: usize = 12;
/// Step budget per trajectory of the side-by-side certification.
pub const CERT_MAX_STEPS: u64 = 20_000;

/// One variant from the near-singular start.
pub struct VariantRun {
    /// The variant.
    pub variant: Variant,
    /// The simulated trajectory.
    pub traj: Trajectory,
    /// First output time with `V <= V_CONV`.
    pub t_conv: Option<f64>,
    /// Peak `|v|, |q|, |r|` over the output rows.
    pub peak: [f64; 3],
    /// Output rows outside the box (for the nominal law: the same box it ignores).
    pub violations: usize,
    /// Largest excess over the box.
    pub max_excess: f64,
    /// Consecutive rows with `V(t_{k+1}) > V(t_k) (1 + V_MONO_TOL)`.
    pub v_increases: usize,
    /// Final V.
    pub final_v: f64,
}

/// Everything the section shows.
pub struct Bounded {
    /// The box of the bounded variants.
    pub bounds: Bounds,
    /// `|tan zeta0|` of the near-singular start.
    pub tan_zeta0: f64,
    /// Nominal, saturated, clipped from the near-singular start.
    pub runs: Vec<VariantRun>,
    /// Nominal, saturated, clipped certifications (same starts).
    pub cert: Vec<Certification>,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Control rate of the bounded variants (`None`: continuous time).
    pub control_rate: Option<f64>,
}

fn measure(variant: Variant, traj: Trajectory, b: &Bounds) -> VariantRun {
    let mut peak = [0.0f64; 3];
    let mut violations = 0;
    let mut max_excess = f64::NEG_INFINITY;
    let mut t_conv = None;
    for r in &traj.rows {
        for (p, u) in peak.iter_mut().zip(r.applied) {
            *p = p.max(u.abs());
        }
        // A non-finite input counts as infinitely outside the box.
        let e = b.excess(r.input(), r.sph[4].cos());
        let e = if e.is_nan() { f64::INFINITY } else { e };
        max_excess = max_excess.max(e);
        if e > nh3d_certify::INPUT_TOL {
            violations += 1;
        }
        if t_conv.is_none() && r.lyapunov <= V_CONV {
            t_conv = Some(r.t);
        }
    }
    let v_increases = traj
        .rows
        .windows(2)
        .filter(|w| w[1].lyapunov > w[0].lyapunov * (1.0 + V_MONO_TOL))
        .count();
    let final_v = traj.rows.last().map_or(f64::NAN, |r| r.lyapunov);
    VariantRun {
        variant,
        traj,
        t_conv,
        peak,
        violations,
        max_excess,
        v_increases,
        final_v,
    }
}

/// The three variants with the default box and filter.
fn variants() -> Result<[Variant; 3], CliError> {
    let b = Bounds::DEFAULT;
    let sat = Variant::saturated(b, None).map_err(|e| CliError::Failure(e.to_string()))?;
    Ok([Variant::Nominal, sat, Variant::Clipped { bounds: b }])
}

/// Runs the comparison and writes `dir/{inputs,lyapunov}.{svg,png}` and
/// `dir/report.html`. `base` provides seed, gains and horizon of the
/// side-by-side certification.
pub fn run(dir: &Path, base: &Config) -> Result<Bounded, CliError> {
    let failure = |e: nh3d_report::OutputError| CliError::Failure(e.to_string());
    // The figures and the page appear together (staged, then moved in).
    let mut set = OutputSet::new(dir).map_err(failure)?;
    let bounds = Bounds::DEFAULT;
    let g = base.gains;
    let gains = Gains::new(g[0], g[1], g[2], g[3], g[4])
        .map_err(|e| CliError::Failure(format!("gains: {e:?}")))?;
    let ic = parse_ic(NEAR_SINGULAR_IC).map_err(CliError::Failure)?;
    let tan_zeta0 = ic.sph.zeta.tan().abs();
    let vs = variants()?;
    let runs: Vec<VariantRun> = vs
        .iter()
        .map(|v| {
            let setup = Setup {
                gains,
                t_end: T_END,
                dt_out: DT_OUT,
                plant: Plant::Spherical,
                // The bounded variants as flown: sampled at the certified
                // control rate (the nominal law in continuous time).
                sampling: base
                    .control_rate
                    .filter(|_| !matches!(v, Variant::Nominal))
                    .map(nh3d_loop::Sensing::exact),
                variant: *v,
            };
            measure(*v, simulate_one(&ic, &setup), &bounds)
        })
        .collect();
    let mut cert = Vec::new();
    for v in &vs {
        let cfg = Config {
            samples: CERT_SAMPLES,
            max_steps: CERT_MAX_STEPS,
            rtol: if matches!(v, Variant::Nominal) {
                Config::default().rtol
            } else {
                crate::args::BOUNDED_RTOL
            },
            ..*base
        };
        cert.push(run_variant(&cfg, v, &|_| {}).map_err(|e| CliError::Failure(e.to_string()))?);
    }
    render(&mut set, &runs, &bounds)?;
    let mut out = Bounded {
        bounds,
        tan_zeta0,
        runs,
        cert,
        files: Vec::new(),
        control_rate: base.control_rate,
    };
    let page = standalone_page(&out).map_err(failure)?;
    set.write("report.html", page.as_bytes()).map_err(failure)?;
    out.files = set.commit().map_err(failure)?;
    Ok(out)
}

/// The section for the certification report (figures under `../bounded/`).
#[must_use]
pub fn section(b: &Bounded) -> HtmlSection {
    HtmlSection {
        id: "bounded-redesign".to_owned(),
        title: "Bounded redesign".to_owned(),
        html: format!(
            "{}<p>Standalone page: <a href=\"../bounded/report.html\">../bounded/report.html</a>.</p>\n",
            section_html(b, "../bounded/")
        ),
    }
}

fn rate_text(rate: Option<f64>) -> String {
    rate.map_or_else(
        || "in continuous time".to_owned(),
        |hz| format!("sampled at {hz} Hz with the input held (as flown)"),
    )
}

fn fmt_t(t: Option<f64>) -> String {
    t.map_or_else(|| "not reached".to_owned(), |t| format!("{} s", num(t)))
}

fn outcome(tr: &Trajectory) -> String {
    match &tr.outcome {
        Outcome::End => format!("reached t = {T_END} s"),
        Outcome::Converged(t) => format!("V &lt; 1e-12 at t = {} s", num(*t)),
        Outcome::Failed(m) => format!("failed: {}", m.replace('<', "&lt;")),
    }
}

fn box_text(b: &Bounds) -> String {
    format!(
        "v &isin; [{}, {}], |q| &le; {}, |r| &le; {}",
        num(b.v_min()),
        num(b.v_max()),
        num(b.q_max()),
        num(b.r_max())
    )
}

/// The two figures of the near-singular start, under `prefix`.
fn figures(prefix: &str) -> [Figure; 2] {
    let png = |name: &str| format!(" PNG: <a href=\"{prefix}{name}.png\">{name}.png</a>.");
    [
        Figure {
            src: format!("{prefix}inputs.svg"),
            alt: "inputs of the three variants".into(),
            caption_html: format!(
                "Inputs v, q, r from {NEAR_SINGULAR_IC}, log |value| axis: look for the nominal peaks far above the dashed bound and the saturated and clipped inputs staying under it \
                 (one axis for all variants per panel; values more than 12 decades below the panel's peak are not drawn).{}",
                png("inputs")
            ),
        },
        Figure {
            src: format!("{prefix}lyapunov.svg"),
            alt: "V(t) of the three variants".into(),
            caption_html: format!(
                "V(t) of the three variants, log axis: look for how much later the bounded variants cross the dashed V = 1e-6 (each run stops at V &lt; 1e-12).{}",
                png("lyapunov")
            ),
        },
    ]
}

/// The one-line verdict of the bounded comparison, from the runs.
fn bounded_verdict(b: &Bounded) -> (String, bool) {
    let mut parts = Vec::new();
    let mut ok = true;
    for r in &b.runs {
        let name = r.variant.name();
        let conv = r.t_conv.map_or("V <= 1e-6 not reached".to_owned(), |t| {
            format!("V <= 1e-6 at {} s", num(t))
        });
        if name != "nominal" && r.violations > 0 {
            ok = false;
        }
        parts.push(format!(
            "{name}: {} of {} rows outside the box, {conv}",
            r.violations,
            r.traj.rows.len()
        ));
    }
    (parts.join("; "), ok)
}

/// `out/bounded/report.html`: the bounded comparison in the report layout.
fn standalone_page(b: &Bounded) -> Result<String, nh3d_report::OutputError> {
    let (verdict, ok) = bounded_verdict(b);
    let evidence = format!(
        "<p>{}</p>\n<p>Reproduce: <code>nh3d report</code> (this page and the certification report); one variant: \
         <code>nh3d simulate --ic {NEAR_SINGULAR_IC} --variant saturated --t-end {T_END}</code>. \
         Certification report: <a href=\"../certify/report.html\">../certify/report.html</a>.</p>",
        findings(b)
    );
    Report {
        title: "nh3d: bounded redesign".into(),
        heading: "Bounded redesign: nominal, saturated and clipped laws".into(),
        verdict,
        verdict_ok: ok,
        lead_html: String::new(),
        key_figures: figures("").to_vec(),
        evidence: vec![Section::new(
            "findings",
            "Findings and reproduction",
            evidence,
        )],
        details: vec![
            Section::new(
                "near-singular",
                "Near-singular start",
                near_singular_html(b),
            ),
            Section::new("certification", "Side-by-side certification", cert_html(b)),
        ],
    }
    .render()
}

fn section_html(b: &Bounded, prefix: &str) -> String {
    let mut h = near_singular_html(b);
    for f in figures(prefix) {
        h.push_str(&f.html());
        h.push('\n');
    }
    h.push_str("<h3>Side-by-side certification</h3>\n");
    h.push_str(&cert_html(b));
    let _ = writeln!(h, "<h3>Findings</h3>\n<p>{}</p>", findings(b));
    h
}

fn near_singular_html(b: &Bounded) -> String {
    let mut h = String::new();
    let bx = box_text(&b.bounds);
    let _ = writeln!(
        h,
        "<p>Nominal law of Theorem 1 (unbounded), the saturated CLF-QP filter (nh3d-saturate) and the clipped baseline (nominal inputs clamped), \
         all with the box {bx}. Start <code>{NEAR_SINGULAR_IC}</code> (0.1 m off the vertical through the target at 1 m height, |tan &zeta;<sub>0</sub>| = {}), \
         spherical plant, nominal law in continuous time, bounded variants {}, t<sub>end</sub> = {T_END} s, rows every {DT_OUT} s. \
         Table columns are measured on those rows: bound violations count the rows with an input outside the box (the nominal law is measured against the same box, which it ignores); \
         V increases count consecutive rows with V(t<sub>k+1</sub>) &gt; V(t<sub>k</sub>)(1 + {V_MONO_TOL:e}).</p>",
        num(b.tan_zeta0),
        rate_text(b.control_rate)
    );
    h.push_str("<table><tr><th>variant</th><th>time to V &le; 1e-6</th><th>peak |v| [m/s]</th><th>peak |q| [rad/s]</th><th>peak |r| [rad/s]</th><th>bound violations (rows)</th><th>max excess over box</th><th>V increases (rows)</th><th>final V</th><th>end</th></tr>\n");
    for r in &b.runs {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{} / {}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            r.variant.name(),
            fmt_t(r.t_conv),
            num(r.peak[0]),
            num(r.peak[1]),
            num(r.peak[2]),
            r.violations,
            r.traj.rows.len(),
            num(r.max_excess),
            r.v_increases,
            num(r.final_v),
            outcome(&r.traj)
        );
    }
    h.push_str("</table>\n");
    h
}

#[allow(clippy::too_many_lines)]
fn cert_html(b: &Bounded) -> String {
    let mut h = String::new();
    let c0 = b.cert.first().map(|c| &c.summary.config);
    let _ = writeln!(
        h,
        "<p>The same {} seeded starts (seed {}, every stratum including the near-singular shells) for each variant, \
         t<sub>end</sub> = {} s (bounded variants: + ({} + |&delta;<sub>0</sub>|) &rho;<sub>0</sub>/v<sub>max</sub>, {}), at most {CERT_MAX_STEPS} attempted steps per trajectory (sampled runs: on top of two per sample) (nh3d-certify <code>run_variant</code>). \
         Input violations and V increases are checked at every accepted step end (bounded variants only: the nominal law has no box). \
         &ldquo;Peak outside box&rdquo; counts the trajectories whose peak |v|, |q| or |r| exceeds the box limit (all variants).</p>",
        c0.map_or(0, |c| c.samples),
        c0.map_or(0, |c| c.seed),
        c0.map_or(f64::NAN, |c| c.t_end),
        nh3d_certify::HORIZON_PER_RANGE,
        rate_text(b.control_rate)
    );
    h.push_str("<table><tr><th>variant</th><th>converged</th><th>failures</th><th>barrier violations</th><th>input-violating trajectories (steps)</th><th>V-increase trajectories</th><th>peak outside box</th><th>max peak |v|, |q|, |r|</th><th>median / max time to V &le; 1e-6 (converged)</th><th>wall [s]</th></tr>\n");
    for c in &b.cert {
        let s = &c.summary;
        let nominal = s.variant.name == "nominal";
        let outside = s
            .records
            .iter()
            .filter(|r| {
                r.peak_v > b.bounds.v_max() + nh3d_certify::INPUT_TOL
                    || r.peak_q > b.bounds.q_max() + nh3d_certify::INPUT_TOL
                    || r.peak_r > b.bounds.r_max() + nh3d_certify::INPUT_TOL
            })
            .count();
        let mx = |f: fn(&nh3d_certify::SampleRecord) -> f64| {
            s.records
                .iter()
                .map(f)
                .fold(0.0f64, |a, x| if x.is_nan() { a } else { a.max(x) })
        };
        let mut stops: Vec<f64> = s.records.iter().filter_map(|r| r.t_stop).collect();
        stops.sort_by(f64::total_cmp);
        let stop_txt = if stops.is_empty() {
            "&ndash;".to_owned()
        } else {
            format!(
                "{} / {} s",
                num(stops[stops.len() / 2]),
                num(stops[stops.len() - 1])
            )
        };
        let mut reasons: Vec<String> = s
            .records
            .iter()
            .filter_map(|r| r.failure.as_ref().map(|f| f.reason.to_string()))
            .collect();
        reasons.sort();
        reasons.dedup();
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{} / {}</td><td>{}{}</td><td>{}</td><td>{}</td><td>{}</td><td>{} / {}</td><td>{}, {}, {}</td><td>{}</td><td>{}</td></tr>",
            s.variant.name,
            s.converged,
            s.samples,
            s.failures,
            if reasons.is_empty() {
                String::new()
            } else {
                format!(" ({})", reasons.join(", "))
            },
            s.barrier_violations,
            if nominal {
                "n/a".to_owned()
            } else {
                format!("{} ({})", s.input_violations, s.input_violation_steps)
            },
            if nominal {
                "n/a".to_owned()
            } else {
                s.v_increases.to_string()
            },
            outside,
            s.samples,
            num(mx(|r| r.peak_v)),
            num(mx(|r| r.peak_q)),
            num(mx(|r| r.peak_r)),
            if nominal {
                "stop level relative to V(0)".to_owned()
            } else {
                stop_txt
            },
            num(c.timing.wall_s)
        );
    }
    h.push_str("</table>\n");
    h
}

fn by_name<'a>(b: &'a Bounded, name: &str) -> Option<&'a VariantRun> {
    b.runs.iter().find(|r| r.variant.name() == name)
}

/// The findings paragraph, stated from the measured numbers.
fn findings(b: &Bounded) -> String {
    let mut f = String::new();
    let bx = b.bounds;
    if let Some(n) = by_name(b, "nominal") {
        let _ = write!(
            f,
            "From |tan &zeta;<sub>0</sub>| = {} the nominal law peaks at |v| = {} m/s, |q| = {} rad/s, |r| = {} rad/s \
             ({}, {} and {} times the limits {}, {}, {}); {} of {} rows are outside the box; V &le; 1e-6 {}. ",
            num(b.tan_zeta0),
            num(n.peak[0]),
            num(n.peak[1]),
            num(n.peak[2]),
            num(n.peak[0] / bx.v_max()),
            num(n.peak[1] / bx.q_max()),
            num(n.peak[2] / bx.r_max()),
            bx.v_max(),
            bx.q_max(),
            bx.r_max(),
            n.violations,
            n.traj.rows.len(),
            n.t_conv
                .map_or("is not reached".to_owned(), |t| format!("at t = {} s", num(t)))
        );
    }
    for name in ["saturated", "clipped"] {
        if let Some(r) = by_name(b, name) {
            let _ = write!(
                f,
                "The {name} variant {} (max excess {}), V increases at {} rows, and V &le; 1e-6 {}{}. ",
                if r.violations == 0 {
                    "stays inside the box at every row".to_owned()
                } else {
                    format!("leaves the box at {} rows", r.violations)
                },
                num(r.max_excess),
                r.v_increases,
                r.t_conv
                    .map_or("is not reached".to_owned(), |t| format!("at t = {} s", num(t))),
                if r.t_conv.is_none() {
                    format!(" (final V = {})", num(r.final_v))
                } else {
                    String::new()
                }
            );
        }
    }
    if let (Some(n), Some(s)) = (by_name(b, "nominal"), by_name(b, "saturated")) {
        if let (Some(tn), Some(ts)) = (n.t_conv, s.t_conv) {
            let _ = write!(
                f,
                "Respecting the box costs the saturated variant {} s ({}x the nominal time to V &le; 1e-6). ",
                num(ts - tn),
                num(if tn > 0.0 { ts / tn } else { f64::NAN })
            );
        }
    }
    let _ = write!(
        f,
        "On the {} shared certification starts:",
        b.cert.first().map_or(0, |c| c.summary.samples)
    );
    for s in b.cert.iter().map(|c| &c.summary) {
        let nominal = s.variant.name == "nominal";
        let _ = write!(
            f,
            " {} converged {}/{} ({} failures, {} neither failed nor reached convergence by t_end) with {} barrier violations{};",
            s.variant.name,
            s.converged,
            s.samples,
            s.failures,
            s.records
                .iter()
                .filter(|r| r.failure.is_none() && !r.converged)
                .count(),
            s.barrier_violations,
            if nominal {
                String::new()
            } else {
                format!(
                    ", {} trajectories with an input outside the box and {} with an increase of V",
                    s.input_violations, s.v_increases
                )
            }
        );
    }
    if f.ends_with(';') {
        f.pop();
        f.push('.');
    }
    f
}

type Res = Result<(), Box<dyn Error>>;
type Get<'a> = &'a dyn Fn(&Row) -> f64;

fn render(set: &mut OutputSet, runs: &[VariantRun], b: &Bounds) -> Result<(), CliError> {
    register_fonts();
    let failure = |e: nh3d_report::OutputError| CliError::Failure(e.to_string());
    let figs: [(&str, (u32, u32)); 2] = [("inputs", (1000, 900)), ("lyapunov", (900, 600))];
    for (name, size) in figs {
        let png_name = format!("{name}.png");
        let png = set.staged_path(&png_name).map_err(failure)?;
        let res = (|| -> Res {
            let root = BitMapBackend::new(&png, size).into_drawing_area();
            draw(name, &root, runs, b)?;
            root.present()?;
            Ok(())
        })();
        res.map_err(|e| {
            CliError::Failure(format!(
                "cannot draw {}: {e}",
                set.final_path(&png_name).display()
            ))
        })?;
        let svg_name = format!("{name}.svg");
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
            draw(name, &root, runs, b)
                .and_then(|()| root.present().map_err(Into::into))
                .map_err(|e| {
                    CliError::Failure(format!(
                        "cannot draw {}: {e}",
                        set.final_path(&svg_name).display()
                    ))
                })?;
        }
        set.write(&svg_name, text.as_bytes()).map_err(failure)?;
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(
    name: &str,
    root: &DrawingArea<DB, Shift>,
    runs: &[VariantRun],
    b: &Bounds,
) -> Res
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let tm = runs
        .iter()
        .filter_map(|r| r.traj.rows.last().map(|x| x.t))
        .fold(0.0f64, f64::max)
        .max(1e-3);
    if name == "lyapunov" {
        let get: &dyn Fn(&Row) -> f64 = &|r: &Row| r.lyapunov;
        return log_panel(
            root,
            runs,
            tm,
            "V(t) from the near-singular start (log axis; dashed: V = 1e-6)",
            "V",
            get,
            Some(V_CONV),
            true,
        );
    }
    let root = root.titled(
        "Inputs from the near-singular start: log |value| axis (dashed: bound)",
        (FONT, 22),
    )?;
    let areas = root.split_evenly((3, 1));
    let spec: [(&str, f64, Get<'_>); 3] = [
        ("|v| [m/s]", b.v_max(), &|r: &Row| r.applied[0].abs()),
        ("|q| [rad/s]", b.q_max(), &|r: &Row| r.applied[1].abs()),
        ("|r| [rad/s]", b.r_max(), &|r: &Row| r.applied[2].abs()),
    ];
    for (k, ((label, bound, get), area)) in spec.iter().zip(areas.iter()).enumerate() {
        log_panel(area, runs, tm, "", label, *get, Some(*bound), k == 0)?;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn log_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[VariantRun],
    tm: f64,
    caption: &str,
    y_desc: &str,
    get: &dyn Fn(&Row) -> f64,
    hline: Option<f64>,
    legend: bool,
) -> Res
where
    DB::ErrorType: 'static,
{
    let mut hi = hline.unwrap_or(0.0);
    let mut lo = f64::INFINITY;
    for r in runs {
        for row in &r.traj.rows {
            let v = get(row);
            if v.is_finite() && v > 0.0 {
                hi = hi.max(v);
                lo = lo.min(v);
            }
        }
    }
    if hi <= 0.0 {
        hi = 1.0;
    }
    // Floor: at most 12 decades below the peak.
    let lo = lo.max(hi * 1e-12).min(hline.unwrap_or(hi) / 10.0);
    let (lo, hi) = (lo / 2.0, hi * 2.0);
    let mut b = ChartBuilder::on(area);
    b.margin(8)
        .margin_right(28)
        .x_label_area_size(36)
        .y_label_area_size(80);
    if !caption.is_empty() {
        b.caption(caption, (FONT, 20));
    }
    let mut chart = b.build_cartesian_2d(0.0..tm, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(y_desc)
        .y_label_formatter(&|v| log_tick(*v))
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    if let Some(h) = hline {
        chart.draw_series(DashedLineSeries::new(
            [(0.0, h), (tm, h)],
            6,
            4,
            BLACK.stroke_width(1),
        ))?;
    }
    for (i, r) in runs.iter().enumerate() {
        let col = color(i);
        chart
            .draw_series(LineSeries::new(
                r.traj
                    .rows
                    .iter()
                    .take_while(|row| get(row).is_finite())
                    .filter(|row| get(row) >= lo)
                    .map(|row| (row.t, get(row))),
                col.stroke_width(2),
            ))?
            .label(r.variant.name())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    if legend {
        chart
            .configure_series_labels()
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(())
}

/// One line for stdout: per variant from the near-singular start.
#[must_use]
pub fn summary_line(b: &Bounded) -> String {
    let mut s = String::new();
    for r in &b.runs {
        let _ = write!(
            s,
            "{}: V <= 1e-6 {}, peak |v| {} |q| {} |r| {}, {} rows outside the box, {} V increases; ",
            r.variant.name(),
            r.t_conv
                .map_or("not reached".to_owned(), |t| format!("at {} s", num(t))),
            num(r.peak[0]),
            num(r.peak[1]),
            num(r.peak[2]),
            r.violations,
            r.v_increases
        );
    }
    for c in b.cert.iter().map(|c| &c.summary) {
        let _ = write!(
            s,
            "certify {}: {}/{} converged, {} failures, {} input-violating, {} V-increase trajectories; ",
            c.variant.name, c.converged, c.samples, c.failures, c.input_violations, c.v_increases
        );
    }
    let _ = write!(s, "{} files in bounded/", b.files.len());
    s
}
