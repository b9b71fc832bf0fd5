//! `summary.json`, `report.html` and the SVG figures, written atomically.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nh3d_report::{html_escape as esc, register_fonts, OutputError, OutputSet, FONT};

use plotters::prelude::*;
use serde_json::Value;

use crate::config::CertifyError;
use crate::run::{SampleRecord, Summary, Timing};
use crate::sampling::{Stratum, SAMPLING_DESIGN};

/// The SVG figures referenced by `report.html`, in this order: histogram of
/// the max bound ratio, settle time vs `|tan zeta0|`, `V(t)/V(0)` envelopes.
pub const FIGURE_FILES: [&str; 3] = [
    "bound_ratio_hist.svg",
    "settle_vs_tanzeta.svg",
    "v_envelopes.svg",
];

/// One-line verdict, e.g. `"0 bound violations, 0 barrier violations, 0
/// integration failures, 0 not converged over 10000 samples"`. For a
/// bounded variant, to which the GES bound does not apply, the checks that
/// do: `"GES bound not applicable (bounded variant), 0 input violations, 0
/// V increases, 0 barrier violations, ..."`.
#[must_use]
pub fn verdict(s: &Summary) -> String {
    let not_conv = s
        .records
        .iter()
        .filter(|r| r.failure.is_none() && !r.converged)
        .count();
    let checked = match s.bound_violations {
        Some(b) => format!("{b} bound violations"),
        None => format!(
            "GES bound not applicable (bounded variant), {} input violations, {} V increases",
            s.input_violations, s.v_increases
        ),
    };
    format!(
        "{checked}, {} barrier violations, {} integration failures, {} not converged over {} samples",
        s.barrier_violations, s.failures, not_conv, s.samples
    )
}

/// `x` formatted by `f`, or `n/a` where the GES bound does not apply.
fn or_na<T>(x: Option<T>, f: impl Fn(T) -> String) -> String {
    x.map_or_else(|| "n/a".to_owned(), f)
}

fn opt(t: Option<f64>) -> String {
    t.map_or_else(|| "&ndash;".to_owned(), |t| format!("{t:.3}"))
}

fn replay(r: &SampleRecord) -> String {
    let [a, b, c, d, e] = r.ic;
    format!("nh3d simulate --ic sph:{a},{b},{c},{d},{e}")
}

fn plot_err(figure: &'static str) -> impl Fn(String) -> CertifyError {
    move |reason| CertifyError::Plot { figure, reason }
}

fn hist_svg(s: &Summary) -> Result<String, CertifyError> {
    let e = plot_err(FIGURE_FILES[0]);
    let vals: Vec<f64> = s
        .records
        .iter()
        .map(|r| r.max_bound_ratio)
        .filter(|v| v.is_finite())
        .collect();
    let lo = vals.iter().copied().fold(1.0, f64::min).min(0.99);
    let hi = vals.iter().copied().fold(1.0, f64::max) * (1.0 + 1e-9);
    let bins = 40usize;
    let w = (hi - lo) / bins as f64;
    let mut counts = vec![0usize; bins];
    for v in &vals {
        // Truncation intended: the bin index of a value in [lo, hi).
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let k = (((v - lo) / w) as usize).min(bins - 1);
        counts[k] += 1;
    }
    let ymax = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (720, 400)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        let mut ch = ChartBuilder::on(&root)
            .caption(
                "max over t of V(t) / (V(0) exp(-2ct)) per sample",
                (FONT, 18),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(lo..hi, 0.0..ymax)
            .map_err(|x| e(x.to_string()))?;
        ch.configure_mesh()
            .x_desc("max bound ratio (1 = the bound of eq. Vdot_bound)")
            .y_desc("samples")
            .draw()
            .map_err(|x| e(x.to_string()))?;
        ch.draw_series(counts.iter().enumerate().map(|(k, &c)| {
            let x0 = lo + k as f64 * w;
            Rectangle::new([(x0, 0.0), (x0 + w, c as f64)], BLUE.mix(0.6).filled())
        }))
        .map_err(|x| e(x.to_string()))?;
        let lim = 1.0 + s.config.bound_tol;
        ch.draw_series(LineSeries::new(
            [(lim, 0.0), (lim, ymax)],
            RED.stroke_width(2),
        ))
        .map_err(|x| e(x.to_string()))?
        .label("1 + bound_tol")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED));
        ch.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|x| e(x.to_string()))?;
        root.present().map_err(|x| e(x.to_string()))?;
    }
    Ok(out)
}

fn stratum_color(st: Stratum) -> RGBColor {
    match st {
        Stratum::Cartesian => RGBColor(31, 119, 180),
        Stratum::Spherical => RGBColor(255, 127, 14),
        Stratum::Unwound => RGBColor(44, 160, 44),
        Stratum::Shell10 => RGBColor(214, 39, 40),
        Stratum::Shell100 => RGBColor(148, 103, 189),
        Stratum::Shell1000 => RGBColor(140, 86, 75),
        Stratum::RandomGains => RGBColor(127, 127, 127),
    }
}

fn scatter_svg(s: &Summary) -> Result<String, CertifyError> {
    let e = plot_err(FIGURE_FILES[1]);
    let t_end = s.config.t_end;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (720, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        let mut ch = ChartBuilder::on(&root)
            .caption(
                format!(
                    "time to V <= {:e} V(0) vs |tan zeta0| (unsettled / failed at top)",
                    s.config.settle_ratio
                ),
                (FONT, 16),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d((1e-6f64..2e3f64).log_scale(), 0.0..t_end * 1.08)
            .map_err(|x| e(x.to_string()))?;
        ch.configure_mesh()
            .x_desc("|tan zeta0|")
            .y_desc("settle time [s]")
            .draw()
            .map_err(|x| e(x.to_string()))?;
        for (st, _) in crate::sampling::STRATA {
            let col = stratum_color(st);
            ch.draw_series(s.records.iter().filter(|r| r.stratum == st).map(|r| {
                let x = r.tan_zeta0.clamp(1e-6, 2e3);
                match r.t_settle {
                    Some(t) => Circle::new((x, t), 2, col.filled()).into_dyn(),
                    None => Cross::new((x, t_end * 1.04), 3, col.stroke_width(1)).into_dyn(),
                }
            }))
            .map_err(|x| e(x.to_string()))?
            .label(st.name())
            .legend(move |(x, y)| Circle::new((x + 5, y), 3, col.filled()));
        }
        ch.configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|x| e(x.to_string()))?;
        root.present().map_err(|x| e(x.to_string()))?;
    }
    Ok(out)
}

fn envelope_svg(s: &Summary) -> Result<String, CertifyError> {
    let e = plot_err(FIGURE_FILES[2]);
    let t_end = s.config.t_end;
    let floor = (s.config.v_stop * 1e-2).max(1e-300);
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (720, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        let mut ch = ChartBuilder::on(&root)
            .caption(
                "V(t)/V(0) of sampled trajectories against exp(-2ct)",
                (FONT, 18),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(65)
            .build_cartesian_2d(0.0..t_end, (floor..2.0).log_scale())
            .map_err(|x| e(x.to_string()))?;
        ch.configure_mesh()
            .x_desc("t [s]")
            .y_desc("V(t)/V(0)")
            .draw()
            .map_err(|x| e(x.to_string()))?;
        for env in &s.envelopes {
            let col = stratum_color(env.stratum);
            ch.draw_series(LineSeries::new(
                env.points
                    .iter()
                    .filter(|p| p.1.is_finite())
                    .map(|&(t, v)| (t, v.max(floor))),
                col.stroke_width(1),
            ))
            .map_err(|x| e(x.to_string()))?;
            let n = 200;
            let bound: Vec<(f64, f64)> = (0..=n)
                .map(|k| {
                    let t = t_end * f64::from(k) / f64::from(n);
                    (t, (-2.0 * env.c * t).exp().max(floor))
                })
                .collect();
            ch.draw_series(LineSeries::new(bound, col.mix(0.5).stroke_width(1)))
                .map_err(|x| e(x.to_string()))?;
        }
        let n = 200;
        let bound: Vec<(f64, f64)> = (0..=n)
            .map(|k| {
                let t = t_end * f64::from(k) / f64::from(n);
                (t, (-2.0 * s.c * t).exp().max(floor))
            })
            .collect();
        ch.draw_series(LineSeries::new(bound, BLACK.stroke_width(3)))
            .map_err(|x| e(x.to_string()))?
            .label(format!("exp(-2ct), c = {}", s.c))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.stroke_width(3)));
        ch.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|x| e(x.to_string()))?;
        root.present().map_err(|x| e(x.to_string()))?;
    }
    Ok(out)
}

fn worst_table(h: &mut String, title: &str, rows: &[SampleRecord], paper: [f64; 5]) {
    let _ = writeln!(h, "<h3>{}</h3>\n<table><tr><th>#</th><th>stratum</th><th>max bound ratio (t)</th><th>K (t)</th><th>settle [s]</th><th>V(t_final)/V(0)</th><th>failure</th><th>peak |q|</th><th>replay</th></tr>", esc(title));
    for r in rows {
        let gains = if r.gains == paper {
            String::new()
        } else {
            format!("<br><small>gains {:?}</small>", r.gains)
        };
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{:.12} ({:.3})</td><td>{:.4} ({:.3})</td><td>{}</td><td>{:.3e}</td><td>{}</td><td>{:.3e}</td><td><code>{}</code>{}</td></tr>",
            r.index,
            r.stratum.name(),
            r.max_bound_ratio,
            r.t_max_bound_ratio,
            r.max_k,
            r.t_max_k,
            opt(r.t_settle),
            r.final_ratio,
            r.failure.as_ref().map_or_else(String::new, |f| esc(&format!("{} at t = {:.3e}", f.reason, f.t))),
            r.peak_q,
            esc(&replay(r)),
            gains
        );
    }
    h.push_str("</table>\n");
}

fn obligations_html(h: &mut String, cert: Option<&str>) -> Result<(), CertifyError> {
    h.push_str("<h2>Proof obligations (docs/certificate.json)</h2>\n");
    let Some(text) = cert else {
        h.push_str("<p>No certificate was given.</p>\n");
        return Ok(());
    };
    let v: Value =
        serde_json::from_str(text).map_err(|e| CertifyError::Certificate(e.to_string()))?;
    let obligations = v
        .get("obligations")
        .and_then(Value::as_array)
        .ok_or_else(|| CertifyError::Certificate("no `obligations` array".into()))?;
    let st = |x: Option<&Value>| x.and_then(Value::as_str).unwrap_or("?").to_owned();
    let _ = writeln!(
        h,
        "<p>{} &mdash; all proved: <b>{}</b>; sources sha256 <code>{}</code></p>",
        esc(&st(v.get("certificate"))),
        v.get("all_proved")
            .map_or("?".to_owned(), ToString::to_string),
        esc(&st(v.get("sources_sha256")))
    );
    h.push_str("<table class=\"obligations\"><tr><th>id</th><th>title</th><th>status</th><th>equations</th><th>checks</th></tr>\n");
    let mut findings = Vec::new();
    for o in obligations {
        let eqs = o
            .get("equations")
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(Value::as_str)
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .unwrap_or_default();
        let checks = o
            .get("checks")
            .and_then(Value::as_array)
            .map_or(0, Vec::len);
        let status = st(o.get("status"));
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td class=\"{}\">{}</td><td><code>{}</code></td><td>{}</td></tr>",
            esc(&st(o.get("id"))),
            esc(&st(o.get("title"))),
            if status == "proved" { "ok" } else { "bad" },
            esc(&status),
            esc(&eqs),
            checks
        );
        if let Some(fs) = o.get("findings").and_then(Value::as_array) {
            for f in fs {
                findings.push((st(o.get("id")), f.clone()));
            }
        }
    }
    h.push_str("</table>\n<h3>Findings</h3>\n");
    if findings.is_empty() {
        h.push_str("<p>None.</p>\n");
    } else {
        h.push_str("<table><tr><th>id</th><th>obligation</th><th>equation</th><th>statement</th><th>corrected</th></tr>\n");
        for (oid, f) in findings {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{}</td><td><code>{}</code></td><td>{}</td><td>{}</td></tr>",
                esc(&st(f.get("id"))),
                esc(&oid),
                esc(&st(f.get("equation"))),
                esc(&st(f.get("statement"))),
                esc(&st(f.get("corrected")))
            );
        }
        h.push_str("</table>\n");
    }
    Ok(())
}

fn html(
    s: &Summary,
    cert: Option<&str>,
    extra: &[LinkedFigure],
    sections: &[HtmlSection],
) -> Result<String, CertifyError> {
    let c = &s.config;
    let mut h = String::new();
    let clean = s.bound_violations.unwrap_or(0) == 0
        && s.barrier_violations == 0
        && s.input_violations == 0
        && s.v_increases == 0;
    let _ = writeln!(
        h,
        "<p class=\"verdict {}\">{}</p>",
        if clean { "ok" } else { "bad" },
        esc(&verdict(s))
    );
    let ges = match (s.max_bound_ratio, s.k_estimate, s.k_estimate_index) {
        (Some(ratio), Some(k), Some(i)) => {
            format!("Max bound ratio {ratio:.12}. Estimate of K in eq. ges_bound: <b>{k:.6}</b> (sample {i}).")
        }
        _ => "The exponential bound of Theorem 1 (eq. Vdot_bound) and its constant K (eq. ges_bound) are \
              <b>not applicable</b> to a bounded variant (no rate is proved for it): neither is checked nor reported. \
              The checks that apply are listed below."
            .to_owned(),
    };
    let _ = writeln!(
        h,
        "<p>Converged: {} / {}; reached the stop level V &le; {:e} V(0) before t_end: {}. {ges} \
         Field evaluations: {} total, median {} per trajectory. \
         Wall-clock timing is kept out of this page and of summary.json (the same configuration gives the same bytes): \
         nh3d certify writes it to timing.json.</p>",
        s.converged, s.samples, c.v_stop, s.reached_stop, s.total_field_evals, s.median_field_evals
    );
    h.push_str("<h2>Configuration</h2>\n<table>");
    let rows: [(&str, String); 12] = [
        ("samples", c.samples.to_string()),
        ("seed", c.seed.to_string()),
        ("gains k1..k5", format!("{:?}", c.gains)),
        (
            "c = min{k1, k1k2, k1k3, k4, k5} (x rate_scale)",
            format!("{} (rate_scale {})", s.c, c.rate_scale),
        ),
        ("t_end [s]", c.t_end.to_string()),
        ("rtol (atol = 1e-3 rtol)", format!("{:e}", c.rtol)),
        ("v_stop (relative)", format!("{:e}", c.v_stop)),
        ("settle_ratio", format!("{:e}", c.settle_ratio)),
        ("bound_tol", format!("{:e}", c.bound_tol)),
        ("dt_out [s]", c.dt_out.to_string()),
        ("max_steps per trajectory", c.max_steps.to_string()),
        (
            "integrator",
            match c.control_rate {
                Some(hz) => format!(
                    "nominal law: nh3d_sim::solve, Method::Auto (DOP853, switching to Rodas4 when stiff), continuous time; \
                     bounded variants: sampled-data loop at {hz} Hz (nh3d_sim::simulate_zoh: input computed from the sampled state and held, |r~| <= r_max while held; plant DOPRI5), \
                     horizon t_end + ({} + |delta0|) rho0 / v_max; dense output",
                    crate::run::HORIZON_PER_RANGE
                ),
                None => format!(
                    "nh3d_sim::solve: nominal law Method::Auto (DOP853, switching to Rodas4 when stiff); bounded variants DOPRI5 in continuous time, \
                     horizon t_end + ({} + |delta0|) rho0 / v_max; dense output",
                    crate::run::HORIZON_PER_RANGE
                ),
            },
        ),
    ];
    for (k, v) in rows {
        let _ = write!(h, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(&v));
    }
    h.push_str("</table>\n<h2>Sampling design</h2>\n<ul>\n");
    for part in SAMPLING_DESIGN.split(". ").filter(|p| !p.trim().is_empty()) {
        let _ = writeln!(h, "<li>{}.</li>", esc(part.trim().trim_end_matches('.')));
    }
    h.push_str("</ul>\n<h2>Method: integration</h2>\n");
    let _ = writeln!(h, "<p>The nominal closed loop dTheta/dt = f(Theta) is integrated in continuous time with DOP853, switching to the L-stable Rosenbrock method Rodas4 when stiffness is detected (starts near the singular set are stiff: Jacobian entries up to ~1e14); the bounded variants with DOPRI5, as a sampled-data loop at the control rate unless run in continuous time. The error control is rtol = {:e}, atol = 1e-3 rtol. A run stops at t_end or at the terminal event V &le; v_stop V(0); every check below is evaluated at the integrator's accepted steps and output points (spacing dt_out).</p>", c.rtol);
    h.push_str("<h2>Checks and tolerance argument</h2>\n<table class=\"checks\"><tr><th>check</th><th>applies</th><th>violating trajectories</th><th>what</th></tr>\n");
    for k in &s.checks {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&k.name),
            if k.applies { "yes" } else { "no" },
            or_na(k.violations, |v| v.to_string()),
            esc(&k.statement)
        );
    }
    h.push_str("</table>\n");
    if s.bound_violations.is_some() {
        h.push_str("<ul>\n");
        let _ = writeln!(h, "<li>(a) exponential bound: V(t) &le; V(0) e<sup>-2ct</sup> (1 + bound_tol) (eq. Vdot_bound), checked at the initial state, at every accepted integrator step end and at every output sample (dense output, spacing dt_out).</li>");
        h.push_str("<li>(b) barrier: |zeta(t)| &lt; pi/2 at the same points; the law also refuses any state outside D, which would end the run as a failure.</li>\n");
        h.push_str("<li>(c) convergence: V reaches v_stop V(0) (terminal event located on the dense output), or V(t_end)/V(0) &le; e<sup>-2c t_end</sup> (1 + bound_tol).</li>\n");
        h.push_str("<li>(d) K of eq. ges_bound: max over checked t of |Theta(t)|<sub>D</sub> / (|Theta(0)|<sub>D</sub> e<sup>-ct</sup>), |Theta|<sub>D</sub> = rho + |delta| + |gamma| + |tan zeta| + |theta| (eq. metricD). This is a lower estimate of the true K over D (a sup over sampled starts and checked times).</li>\n");
        let ts = &s.tolerance_study;
        let _ = writeln!(
        h,
        "<li>Why bound_tol = {:e} is enough and not too generous: the integrator keeps the local error per step below rtol = {:e} relative (atol = 1e-3 rtol); the measured global error of nh3d-sim's Dormand-Prince is 5-10 rtol over long horizons (crates/sim README), so the computed V, quadratic in the state, carries a relative error of order 10<sup>-8</sup>, two orders below bound_tol. This is measured, not assumed: the {} worst bound-ratio cases were re-integrated at rtol = {:e}; the max bound ratio changed by at most {:.3e} (K by at most {:.3e}). A defect in the law or in the proof (c too large) shows up as an O(1) excess; the companion test with c doubled produces violations.</li>",
        c.bound_tol, c.rtol, ts.cases.len(), ts.rtol_fine, ts.max_abs_diff, ts.max_k_diff
    );
        h.push_str("</ul>\n");
    }
    h.push_str("<h2>Per stratum</h2>\n<table><tr><th>stratum</th><th>n</th><th>failures</th><th>bound viol.</th><th>barrier viol.</th><th>converged</th><th>reached stop</th><th>settled</th><th>median / max settle [s]</th><th>max bound ratio</th><th>max K</th><th>median V(t_f)/V(0)</th><th>peak |v|</th><th>peak |q|</th><th>peak |r|</th><th>median / max field evals</th></tr>\n");
    for st in &s.strata {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{} / {}</td><td>{}</td><td>{}</td><td>{:.2e}</td><td>{:.3e}</td><td>{:.3e}</td><td>{:.3e}</td><td>{} / {}</td></tr>",
            st.stratum.name(), st.count, st.failures, or_na(st.bound_violations, |b| b.to_string()), st.barrier_violations, st.converged,
            st.reached_stop, st.settled, opt(st.median_settle), opt(st.max_settle),
            or_na(st.max_bound_ratio, |r| format!("{r:.12}")), or_na(st.max_k, |k| format!("{k:.4}")),
            st.median_final_ratio, st.peak_v, st.peak_q, st.peak_r, st.median_field_evals, st.max_field_evals
        );
    }
    // Integration counters per stratum (issue 13 item 2): where the field
    // evaluations, Jacobians and LU factorisations go.
    h.push_str("</table>\n<h3>Integration cost per stratum</h3>\n<table><tr><th>stratum</th><th>n</th><th>field evals (incl. Jacobians)</th><th>Jacobians</th><th>LU factorisations</th><th>accepted steps</th><th>rejected steps</th></tr>\n");
    for st in &s.strata {
        let c = &st.cost;
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            st.stratum.name(), st.count, c.field_evals, c.jacobian_evals, c.lu_decompositions,
            c.accepted_steps, c.rejected_steps
        );
    }
    h.push_str("</table>\n<p>Peak inputs are the nominal law's |v|, |q|, |r| at the initial state and every accepted step end. Near-singular starts (large |tan zeta0|) demand pitch and yaw rates growing roughly like tan<sup>4</sup>(zeta0): this is what the bounded redesign is for. A failure <code>too-many-steps</code> means the trajectory exhausted the integration budget (max_steps) while resolving that fast motion; it is counted, not certified, and never silently dropped.</p>\n");
    h.push_str("<h2>Violations</h2>\n");
    if s.violations.is_empty() {
        h.push_str("<p class=\"ok\">None.</p>\n");
    } else {
        h.push_str("<table><tr><th>kind</th><th>#</th><th>stratum</th><th>t</th><th>value</th><th>detail</th><th>replay</th></tr>\n");
        for v in &s.violations {
            let [a, b, cc, d, e] = v.ic;
            let _ = writeln!(
                h,
                "<tr><td>{:?}</td><td>{}</td><td>{}</td><td>{:.6e}</td><td>{:.9e}</td><td>{}</td><td><code>nh3d simulate --ic sph:{a},{b},{cc},{d},{e}</code></td></tr>",
                v.kind, v.index, v.stratum.name(), v.t, v.value, esc(&v.detail)
            );
        }
        h.push_str("</table>\n");
    }
    h.push_str("<h2>Worst cases</h2>\n<p>Replay a case with the command in the last column (initial state in spherical coordinates rho, delta, gamma, zeta, theta; values printed to full precision). Cases with non-default gains list them.</p>\n");
    if s.bound_violations.is_some() {
        worst_table(
            &mut h,
            "By bound ratio V(t)/(V(0) e^-2ct)",
            &s.worst_bound,
            c.gains,
        );
        worst_table(&mut h, "By K", &s.worst_k, c.gains);
    } else {
        h.push_str("<p>No ranking by bound ratio or by K: the GES bound does not apply to a bounded variant.</p>\n");
    }
    worst_table(
        &mut h,
        "By settle time (unsettled or failed first)",
        &s.worst_settle,
        c.gains,
    );
    h.push_str("<h2>Figures</h2>\n");
    for (f, alt) in FIGURE_FILES.iter().zip([
        "histogram of the max bound ratio",
        "settle time vs |tan zeta0|",
        "V(t)/V(0) envelopes against exp(-2ct)",
    ]) {
        if *f == FIGURE_FILES[0] && s.bound_violations.is_none() {
            h.push_str("<p>(The histogram of the bound ratio is not shown: the GES bound does not apply to a bounded variant.)</p>\n");
            continue;
        }
        let _ = writeln!(h, "<p><img src=\"{f}\" alt=\"{alt}\"></p>");
    }
    if !extra.is_empty() {
        h.push_str("<h2>Paper figures (nh3d simulate)</h2>\n");
        for f in extra {
            let (href, cap) = (esc(&f.href), esc(&f.caption));
            let _ = writeln!(
                h,
                "<figure><a href=\"{href}\"><img src=\"{href}\" alt=\"{cap}\" style=\"max-width:100%\"></a><figcaption>{cap}</figcaption></figure>"
            );
        }
    }
    for sec in sections {
        let _ = writeln!(h, "<h2 id=\"{}\">{}</h2>", esc(&sec.id), esc(&sec.title));
        h.push_str(&sec.html);
        h.push('\n');
    }
    obligations_html(&mut h, cert)?;
    h.push_str("<p><small>Generated by nh3d-certify. Full per-sample data: <a href=\"summary.json\">summary.json</a>.</small></p>\n");
    nh3d_report::page(
        "nh3d certification report",
        "nh3d: Monte Carlo certification of Theorem 1",
        &h,
    )
    .map_err(|e| CertifyError::Io {
        path: PathBuf::from("report.html"),
        message: e.to_string(),
    })
}

pub(crate) fn output_err(e: OutputError) -> CertifyError {
    match e {
        OutputError::Io { path, message } => CertifyError::Io { path, message },
        OutputError::Blocked { ref path } => CertifyError::Io {
            path: path.clone(),
            message: e.to_string(),
        },
        other => CertifyError::Io {
            path: PathBuf::new(),
            message: other.to_string(),
        },
    }
}

/// Writes `summary.json`, `report.html` and the three SVG figures
/// ([`FIGURE_FILES`]) into `out_dir` (created if missing).
///
/// `certificate_json` is the text of `docs/certificate.json` (its
/// obligations and findings become a table); `None` omits the table.
/// Everything is rendered in memory first, then written as one
/// `nh3d_report::OutputSet`: the five files appear together or not at all,
/// never half-written. Returns the written paths.
///
/// # Errors
/// [`CertifyError::Certificate`] for an unparsable certificate,
/// [`CertifyError::Json`], [`CertifyError::Plot`], [`CertifyError::Io`].
pub fn write_report(
    summary: &Summary,
    certificate_json: Option<&str>,
    out_dir: &Path,
) -> Result<Vec<PathBuf>, CertifyError> {
    write_report_with_figures(summary, certificate_json, out_dir, &[])
}

/// A figure made elsewhere (for example by `nh3d simulate`) that the report
/// shows in its own section, by reference: `href` is relative to the report
/// directory (or absolute), the file is not copied.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkedFigure {
    /// Link target and image source, e.g. `../simulate/fig_states.svg`.
    pub href: String,
    /// Caption.
    pub caption: String,
}

/// [`write_report`] plus a section showing `extra` figures (linked, not copied).
///
/// # Errors
/// As [`write_report`].
pub fn write_report_with_figures(
    summary: &Summary,
    certificate_json: Option<&str>,
    out_dir: &Path,
    extra: &[LinkedFigure],
) -> Result<Vec<PathBuf>, CertifyError> {
    write_report_with_sections(summary, certificate_json, out_dir, extra, &[], None)
}

/// A section of HTML made elsewhere (for example the bounded-redesign
/// comparison of `nh3d report`), inserted after the figures under an
/// `<h2 id="ID">TITLE</h2>` heading. `html` is inserted verbatim: the
/// caller escapes its own text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HtmlSection {
    /// Anchor id of the heading.
    pub id: String,
    /// Heading text (escaped here).
    pub title: String,
    /// Body (inserted verbatim).
    pub html: String,
}

/// [`write_report_with_figures`] plus extra HTML `sections`, and with
/// `timing` given, `timing.json` in the same set (the wall-clock times,
/// kept out of `summary.json` and `report.html` so that those two are the
/// same bytes for the same configuration).
///
/// # Errors
/// As [`write_report`].
pub fn write_report_with_sections(
    summary: &Summary,
    certificate_json: Option<&str>,
    out_dir: &Path,
    extra: &[LinkedFigure],
    sections: &[HtmlSection],
    timing: Option<&Timing>,
) -> Result<Vec<PathBuf>, CertifyError> {
    let json = serde_json::to_vec_pretty(summary).map_err(|e| CertifyError::Json(e.to_string()))?;
    let timing_json = timing
        .map(serde_json::to_vec_pretty)
        .transpose()
        .map_err(|e| CertifyError::Json(e.to_string()))?;
    let page = html(summary, certificate_json, extra, sections)?;
    register_fonts();
    let figs = [
        hist_svg(summary)?,
        scatter_svg(summary)?,
        envelope_svg(summary)?,
    ];
    // All five files appear together or not at all (nh3d_report::OutputSet).
    let mut set = OutputSet::new(out_dir).map_err(output_err)?;
    set.write("summary.json", &json).map_err(output_err)?;
    for (name, svg) in FIGURE_FILES.iter().zip(figs) {
        set.write(name, svg.as_bytes()).map_err(output_err)?;
    }
    set.write("report.html", page.as_bytes())
        .map_err(output_err)?;
    if let Some(t) = timing_json {
        set.write("timing.json", &t).map_err(output_err)?;
    }
    set.commit().map_err(output_err)
}
