//! `summary.json`, `report.html` and the SVG figures, written atomically.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nh3d_report::{
    html_escape as esc, log_tick, num, num_opt, register_fonts, sig, Figure, OutputError,
    OutputSet, Report, Section, FONT,
};

use plotters::prelude::*;
use serde_json::Value;

use crate::config::CertifyError;
use crate::run::{SampleRecord, Summary, Timing};
use nh3d_sim::Method;

/// How the report names the nominal law's integration method (whatever
/// [`nh3d_loop::Policy::method`] chooses for a smooth controller in
/// continuous time): the parameter-table entry, the method paragraph, and
/// the caveat of the tolerance argument.
fn nominal_method() -> (&'static str, &'static str, &'static str) {
    match nh3d_loop::Policy::method(nh3d_loop::Timing::Continuous, true) {
        Method::AutoRadau5 => (
            "Method::AutoRadau5 (DOP853, switching to Radau IIA of order 5 when stiff)",
            "DOP853, switching to the L-stable implicit Runge-Kutta method Radau IIA of order 5 (radau5.f: simplified Newton, Jacobian and LUs reused across steps) when stiffness is detected",
            " (after the stiffness switch Radau IIA controls its order-3 error estimate at radau5.f's rtol' = 0.1 rtol<sup>2/3</sup>, its order-5 solution tracking rtol; measured on the near-singular starts: global error at most 8 (atol + rtol |y|), crates/bench stiff_bench)",
        ),
        Method::Auto => (
            "Method::Auto (DOP853, switching to Rodas4 when stiff)",
            "DOP853, switching to the L-stable Rosenbrock method Rodas4 when stiffness is detected",
            "",
        ),
        Method::Rodas4 => ("Method::Rodas4", "the L-stable Rosenbrock method Rodas4", ""),
        Method::Radau5 => (
            "Method::Radau5",
            "the L-stable implicit Runge-Kutta method Radau IIA of order 5",
            " (Radau IIA controls its order-3 error estimate at radau5.f's rtol' = 0.1 rtol<sup>2/3</sup>)",
        ),
        Method::Dop853 => ("Method::Dop853", "DOP853", ""),
        Method::Dopri5 => ("Method::Dopri5", "DOPRI5", ""),
    }
}
use crate::sampling::{Stratum, SAMPLING_DESIGN};

/// The SVG figures referenced by `report.html`, in this order: histogram of
/// the decay margin at the last checked time, settle time vs `|tan zeta0|`,
/// `V(t)/V(0)` envelopes.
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
    let nominal = s.variant.name == "nominal";
    let checked = match (s.bound_violations, &s.config.sensing) {
        (Some(b), _) => format!("{b} bound violations"),
        (None, None) => format!(
            "GES bound not applicable (bounded variant), {} input violations, {} V increases",
            s.input_violations, s.v_increases
        ),
        // A sensed loop: the theorem's bound is not claimed; V rising under
        // noise is a measurement, not a violation.
        (None, Some(sensing)) => format!(
            "sensed loop ({}): GES bound not applicable, {}{} {}",
            sensing.describe(s.config.seed),
            if nominal {
                String::new()
            } else {
                format!("{} input violations, ", s.input_violations)
            },
            s.v_increases,
            if sensing.is_exact() {
                "V increases"
            } else {
                "trajectories with V of the true state rising (measured under noise/delay, not a check)"
            }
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
    num_opt(t)
}

fn replay(r: &SampleRecord) -> String {
    let [a, b, c, d, e] = r.ic;
    format!("nh3d simulate --ic sph:{a},{b},{c},{d},{e}")
}

fn plot_err(figure: &'static str) -> impl Fn(String) -> CertifyError {
    move |reason| CertifyError::Plot { figure, reason }
}

/// `log10` of the bound ratio `V(t_f) / (V(0) e^{-2c t_f})` at the last
/// checked time `t_f` (eq. Vdot_bound): how many decades below the bound the
/// trajectory ends (`0` = on the bound). The max of the ratio over `t` is 1
/// at `t = 0` by definition, so its histogram is one bar; this margin is
/// what differs between samples. Computed in logs, so `e^{-2c t_f}` never
/// underflows. `None` for a sample without a positive, finite `V(t_f)`.
fn decay_margin(r: &SampleRecord) -> Option<f64> {
    (r.final_ratio > 0.0 && r.final_ratio.is_finite() && r.t_final.is_finite())
        .then(|| r.final_ratio.log10() + 2.0 * r.c * r.t_final / std::f64::consts::LN_10)
}

/// Samples whose max bound ratio exceeds 1 somewhere after `t = 0`.
fn tight_after_start(s: &Summary) -> usize {
    s.records
        .iter()
        .filter(|r| r.max_bound_ratio > 1.0 && r.t_max_bound_ratio > 0.0)
        .count()
}

fn hist_svg(s: &Summary) -> Result<String, CertifyError> {
    let e = plot_err(FIGURE_FILES[0]);
    let vals: Vec<f64> = s.records.iter().filter_map(decay_margin).collect();
    let lim = (1.0 + s.config.bound_tol).log10();
    let lo = vals.iter().copied().fold(lim, f64::min);
    let hi = vals.iter().copied().fold(lim, f64::max);
    let pad = ((hi - lo) * 0.04).max(0.05);
    let (lo, hi) = (lo - pad, hi + pad);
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
                "decay margin at the last checked time: V(t_f) / (V(0) exp(-2c t_f))",
                (FONT, 17),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(lo..hi, 0.0..ymax)
            .map_err(|x| e(x.to_string()))?;
        ch.configure_mesh()
            .x_desc("V(t_f) / (V(0) exp(-2c t_f)), log axis (1 = on the bound of eq. Vdot_bound)")
            .y_desc("samples")
            .x_label_formatter(&|v| log_tick(10f64.powf(*v)))
            // Counts: integer ticks only.
            .y_label_formatter(&|v| {
                if (v - v.round()).abs() < 1e-9 {
                    num(v.round())
                } else {
                    String::new()
                }
            })
            .light_line_style(RGBColor(238, 238, 238))
            .draw()
            .map_err(|x| e(x.to_string()))?;
        ch.draw_series(counts.iter().enumerate().map(|(k, &c)| {
            let x0 = lo + k as f64 * w;
            Rectangle::new([(x0, 0.0), (x0 + w, c as f64)], BLUE.mix(0.6).filled())
        }))
        .map_err(|x| e(x.to_string()))?;
        ch.draw_series(LineSeries::new(
            [(lim, 0.0), (lim, ymax)],
            RED.stroke_width(2),
        ))
        .map_err(|x| e(x.to_string()))?
        .label("bound: 1 + bound_tol")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED.stroke_width(2)));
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
                    "time to V <= {} V(0) vs |tan zeta0| (unsettled / failed at top)",
                    num(s.config.settle_ratio)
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
            .x_label_formatter(&|v| log_tick(*v))
            .light_line_style(RGBColor(238, 238, 238))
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
            .y_label_formatter(&|v| log_tick(*v))
            .light_line_style(RGBColor(238, 238, 238))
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
            .label(format!("exp(-2ct), c = {}", num(s.c)))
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
            // Replayable gains: full precision.
            let [a, b, c, d, e] = r.gains;
            format!("<br><small>gains {a},{b},{c},{d},{e}</small>")
        };
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{} ({})</td><td>{} ({})</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td><code>{}</code>{}</td></tr>",
            r.index,
            r.stratum.name(),
            sig(r.max_bound_ratio, 10),
            num(r.t_max_bound_ratio),
            sig(r.max_k, 5),
            num(r.t_max_k),
            opt(r.t_settle),
            num(r.final_ratio),
            r.failure.as_ref().map_or_else(String::new, |f| esc(&format!("{} at t = {}", f.reason, num(f.t)))),
            num(r.peak_q),
            esc(&replay(r)),
            gains
        );
    }
    h.push_str("</table>\n");
}

/// The proof obligations of `docs/certificate.json`, parsed.
struct Obligations {
    certificate: String,
    all_proved: String,
    sources_sha256: String,
    /// `(id, title, status, equations, number of checks)`.
    rows: Vec<(String, String, String, String, usize)>,
    /// `(obligation id, finding)`.
    findings: Vec<(String, Value)>,
}

fn str_of(x: Option<&Value>) -> String {
    x.and_then(Value::as_str).unwrap_or("?").to_owned()
}

fn parse_obligations(text: &str) -> Result<Obligations, CertifyError> {
    let v: Value =
        serde_json::from_str(text).map_err(|e| CertifyError::Certificate(e.to_string()))?;
    let obligations = v
        .get("obligations")
        .and_then(Value::as_array)
        .ok_or_else(|| CertifyError::Certificate("no `obligations` array".into()))?;
    let mut rows = Vec::new();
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
        rows.push((
            str_of(o.get("id")),
            str_of(o.get("title")),
            str_of(o.get("status")),
            eqs,
            checks,
        ));
        if let Some(fs) = o.get("findings").and_then(Value::as_array) {
            for f in fs {
                findings.push((str_of(o.get("id")), f.clone()));
            }
        }
    }
    Ok(Obligations {
        certificate: str_of(v.get("certificate")),
        all_proved: v
            .get("all_proved")
            .map_or("?".to_owned(), ToString::to_string),
        sources_sha256: str_of(v.get("sources_sha256")),
        rows,
        findings,
    })
}

fn status_class(status: &str) -> &'static str {
    if status == "proved" {
        "ok"
    } else {
        "bad"
    }
}

/// The evidence index: one line per obligation status (badges), the
/// findings, the violation count and the commands to reproduce.
fn evidence_html(s: &Summary, ob: Option<&Obligations>) -> String {
    let mut h = String::from("<table class=\"evidence\">\n");
    match ob {
        Some(ob) => {
            let proved = ob.rows.iter().filter(|r| r.2 == "proved").count();
            let _ = write!(
                h,
                "<tr><th>proof obligations</th><td><b class=\"{}\">{proved} / {} proved</b> ({}): ",
                if proved == ob.rows.len() { "ok" } else { "bad" },
                ob.rows.len(),
                esc(&ob.certificate)
            );
            for (id, title, status, _, _) in &ob.rows {
                let _ = write!(
                    h,
                    "<span class=\"badge {}\" title=\"{}\">{} {}</span>",
                    status_class(status),
                    esc(title),
                    esc(id),
                    esc(status)
                );
            }
            h.push_str(
                " <a href=\"#obligations\">table</a></td></tr>\n<tr><th>findings (paper)</th><td>",
            );
            if ob.findings.is_empty() {
                h.push_str("none");
            } else {
                let parts: Vec<String> = ob
                    .findings
                    .iter()
                    .map(|(oid, f)| {
                        format!(
                            "<b>{}</b> ({}, <code>{}</code>): {}",
                            esc(&str_of(f.get("id"))),
                            esc(oid),
                            esc(&str_of(f.get("equation"))),
                            esc(&first_sentence(&str_of(f.get("corrected"))))
                        )
                    })
                    .collect();
                h.push_str(&parts.join("<br>"));
            }
            h.push_str(" <a href=\"#findings\">details</a></td></tr>\n");
        }
        None => {
            h.push_str("<tr><th>proof obligations</th><td>no certificate was given</td></tr>\n")
        }
    }
    let checked = match s.bound_violations {
        Some(b) => format!("{b} bound and {} barrier violations", s.barrier_violations),
        None => format!(
            "GES bound not applicable (bounded variant); {} input violations, {} V increases and {} barrier violations",
            s.input_violations, s.v_increases, s.barrier_violations
        ),
    };
    let _ = writeln!(
        h,
        "<tr><th>Monte Carlo checks</th><td>{checked}, {} integration failures over {} samples <a href=\"#violations\">violations</a> &middot; <a href=\"#worst-cases\">worst cases</a> &middot; <a href=\"#per-stratum\">per stratum</a></td></tr>",
        s.failures, s.samples
    );
    let _ = writeln!(
        h,
        "<tr><th>reproduce</th><td><code>{}</code> (the whole run) &middot; <code>nh3d simulate --ic sph:RHO,DELTA,GAMMA,ZETA,THETA</code> (one start; each worst case lists its own) &middot; data: <a href=\"summary.json\">summary.json</a></td></tr>\n</table>",
        esc(&reproduce(s))
    );
    h
}

/// The first sentence of `text` (at most 160 characters, then an
/// ellipsis): the evidence index names a finding, the details table states it.
fn first_sentence(text: &str) -> String {
    let end = text.find(". ").map_or(text.len(), |k| k + 1);
    let s = &text[..end];
    match s.char_indices().nth(160) {
        Some((k, _)) => format!("{}\u{2026}", &s[..k]),
        None => s.to_owned(),
    }
}

/// The `nh3d certify` command that reruns this certification (exact
/// numbers in their shortest form, `nh3d_report::exact`).
fn reproduce(s: &Summary) -> String {
    let c = &s.config;
    let [a, b, cc, d, e] = c.gains;
    let x = nh3d_report::exact;
    let mut cmd = format!(
        "nh3d certify --samples {} --seed {} --gains {},{},{},{},{} --t-end {} --rtol {} --max-steps {}",
        c.samples,
        c.seed,
        x(a),
        x(b),
        x(cc),
        x(d),
        x(e),
        x(c.t_end),
        x(c.rtol),
        c.max_steps
    );
    if let Some(sn) = &c.sensing {
        if s.variant.name != "nominal" {
            let _ = write!(cmd, " --variant {}", s.variant.name);
        }
        let _ = write!(cmd, " --rate {}", x(sn.rate));
        if !(sn.noise_pos == 0.0 && sn.noise_ang == 0.0) {
            let _ = write!(
                cmd,
                " --noise pos={},ang={}",
                x(sn.noise_pos),
                x(sn.noise_ang)
            );
        }
        if sn.delay > 0 {
            let _ = write!(cmd, " --delay {}", sn.delay);
        }
    } else if s.variant.name != "nominal" {
        let _ = write!(cmd, " --variant {}", s.variant.name);
        match c.control_rate {
            Some(hz) => {
                let _ = write!(cmd, " --control-rate {}", x(hz));
            }
            None => cmd.push_str(" --control-rate continuous"),
        }
    }
    cmd
}

fn obligations_table(ob: Option<&Obligations>) -> String {
    let Some(ob) = ob else {
        return "<p>No certificate was given.</p>\n".to_owned();
    };
    let mut h = String::new();
    let _ = writeln!(
        h,
        "<p>{} &mdash; all proved: <b>{}</b>; sources sha256 <code>{}</code></p>",
        esc(&ob.certificate),
        esc(&ob.all_proved),
        esc(&ob.sources_sha256)
    );
    h.push_str("<table class=\"obligations\"><tr><th>id</th><th>title</th><th>status</th><th>equations</th><th>checks</th></tr>\n");
    for (id, title, status, eqs, checks) in &ob.rows {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td class=\"{}\">{}</td><td><code>{}</code></td><td>{}</td></tr>",
            esc(id),
            esc(title),
            status_class(status),
            esc(status),
            esc(eqs),
            checks
        );
    }
    h.push_str("</table>\n<h3 id=\"findings\">Findings</h3>\n");
    if ob.findings.is_empty() {
        h.push_str("<p>None.</p>\n");
    } else {
        h.push_str("<table><tr><th>id</th><th>obligation</th><th>equation</th><th>statement</th><th>corrected</th></tr>\n");
        for (oid, f) in &ob.findings {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{}</td><td><code>{}</code></td><td>{}</td><td>{}</td></tr>",
                esc(&str_of(f.get("id"))),
                esc(oid),
                esc(&str_of(f.get("equation"))),
                esc(&str_of(f.get("statement"))),
                esc(&str_of(f.get("corrected")))
            );
        }
        h.push_str("</table>\n");
    }
    h
}

/// The captions of [`FIGURE_FILES`], each saying what to look for.
fn key_figures(s: &Summary) -> Vec<Figure> {
    let tight = tight_after_start(s);
    let mut figures = Vec::new();
    // The decay-margin histogram only where the GES bound applies (the
    // nominal law); for a bounded variant it would measure nothing proved.
    if let Some(max_ratio) = s.max_bound_ratio {
        figures.push(Figure::new(
            FIGURE_FILES[0],
            "histogram of the decay margin at the last checked time",
            &format!(
                "Decay margin: every bar left of the red line ends below the bound V(0) e^(-2ct) of eq. Vdot_bound; a bar right of it is a violation. \
                 ({tight} of {} samples exceed ratio 1 somewhere after t = 0; the largest ratio over all t is {}.)",
                s.samples,
                sig(max_ratio, 10)
            ),
        ));
    }
    figures.extend([
        Figure::new(
            FIGURE_FILES[2],
            "V(t)/V(0) envelopes against exp(-2ct)",
            "V(t)/V(0) of the worst samples per stratum (thin) under their bounds exp(-2ct) (faded) and the paper-gain bound (black): a thin line above its faded line is a bound violation.",
        ),
        Figure::new(
            FIGURE_FILES[1],
            "settle time vs |tan zeta0|",
            "Settle time against |tan zeta0| per stratum: look for the growth towards the singular set (right) and for crosses at the top (not settled or failed).",
        ),
    ]);
    figures
}

fn html(
    s: &Summary,
    cert: Option<&str>,
    extra: &[LinkedFigure],
    sections: &[HtmlSection],
) -> Result<String, CertifyError> {
    let c = &s.config;
    let ob = cert.map(parse_obligations).transpose()?;
    let clean = s.clean();
    let ges = match (s.max_bound_ratio, s.k_estimate, s.k_estimate_index) {
        (Some(ratio), Some(k), Some(i)) => format!(
            "Max bound ratio {}; estimate of K in eq. ges_bound <b>{}</b> (sample {i}); rate c = {}.",
            sig(ratio, 10),
            sig(k, 5),
            num(s.c)
        ),
        _ if s.config.sensing.is_some() => "The exponential bound of Theorem 1 (eq. Vdot_bound) and its constant K (eq. ges_bound) are \
              <b>not applicable</b>: the theorem is about continuous-time exact state feedback, and this loop is sampled \
              with the sensing stated in <a href=\"#sensing\">Sensing</a>; neither is checked nor reported; \
              the checks that apply are in <a href=\"#method\">Method and checks</a>."
            .to_owned(),
        _ => "The exponential bound of Theorem 1 (eq. Vdot_bound) and its constant K (eq. ges_bound) are \
              <b>not applicable</b> to a bounded variant (no rate is proved for it): neither is checked nor reported; \
              the checks that apply are in <a href=\"#method\">Method and checks</a>."
            .to_owned(),
    };
    let lead = format!(
        "<p>Converged {} / {}; reached the stop level V &le; {} V(0) before t_end: {}. {ges}</p>",
        s.converged,
        s.samples,
        num(c.v_stop),
        s.reached_stop,
    );
    let mut key = key_figures(s);
    // A bounded-redesign section brings its inputs figure to the top: it is
    // what the redesign is for.
    if let Some(sec) = sections.iter().find(|x| x.id == "bounded-redesign") {
        if sec.html.contains("../bounded/inputs.svg") {
            key.push(Figure::new(
                "../bounded/inputs.svg",
                "inputs of the nominal, saturated and clipped laws",
                "Bounded redesign, near-singular start: the nominal inputs (blue) leave the box (dashed); the saturated and clipped inputs stay inside it.",
            ));
        }
    }
    let mut details = Vec::new();
    if let Some(sensing) = &c.sensing {
        details.push(Section::new("sensing", "Sensing", sensing_html(s, sensing)));
    }
    for sec in sections {
        details.push(Section::new(&sec.id, &sec.title, sec.html.clone()));
    }
    details.push(Section::new("per-stratum", "Per stratum", strata_html(s)));
    details.push(Section::new("violations", "Violations", violations_html(s)));
    let mut worst = String::from("<p>Replay a case with the command in the last column (initial state in spherical coordinates rho, delta, gamma, zeta, theta; values printed to full precision). Cases with non-default gains list them.</p>\n");
    if s.bound_violations.is_some() {
        worst_table(
            &mut worst,
            "By bound ratio V(t)/(V(0) e^-2ct)",
            &s.worst_bound,
            c.gains,
        );
        worst_table(&mut worst, "By K", &s.worst_k, c.gains);
    } else {
        worst.push_str("<p>No ranking by bound ratio or by K: the GES bound does not apply (a bounded variant, or a sampled loop).</p>\n");
    }
    worst_table(
        &mut worst,
        "By settle time (unsettled or failed first)",
        &s.worst_settle,
        c.gains,
    );
    details.push(Section::new("worst-cases", "Worst cases", worst));
    if !extra.is_empty() {
        let mut h = String::new();
        for f in extra {
            h.push_str(
                &Figure::new(
                    &f.href,
                    &f.caption,
                    &format!("{} (nh3d simulate; click for full size).", f.caption),
                )
                .html(),
            );
            h.push('\n');
        }
        details.push(Section::new(
            "paper-figures",
            "Paper figures (nh3d simulate)",
            h,
        ));
    }
    details.push(Section::new(
        "configuration",
        "Configuration",
        configuration_html(s),
    ));
    details.push(Section::new("method", "Method and checks", method_html(s)));
    details.push(Section::new(
        "obligations",
        "Proof obligations (docs/certificate.json)",
        obligations_table(ob.as_ref()),
    ));
    let report = Report {
        title: "nh3d certification report".into(),
        heading: "nh3d: Monte Carlo certification of Theorem 1".into(),
        verdict: verdict(s),
        verdict_ok: clean,
        lead_html: lead,
        key_figures: key,
        evidence: vec![Section::new(
            "evidence",
            "Evidence index",
            evidence_html(s, ob.as_ref()),
        )],
        details,
    };
    report.render().map_err(|e| CertifyError::Io {
        path: PathBuf::from("report.html"),
        message: e.to_string(),
    })
}

fn strata_html(s: &Summary) -> String {
    let mut h = String::from("<table><tr><th>stratum</th><th>n</th><th>failures</th><th>bound viol.</th><th>barrier viol.</th><th>converged</th><th>reached stop</th><th>settled</th><th>median / max settle [s]</th><th>max bound ratio</th><th>max K</th><th>median V(t_f)/V(0)</th><th>peak |v|</th><th>peak |q|</th><th>peak |r|</th><th>median / max field evals</th></tr>\n");
    for st in &s.strata {
        if st.count == 0 {
            // An empty stratum has no maxima or medians (summary.json: null).
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>0</td><td colspan=\"14\">no samples</td></tr>",
                st.stratum.name()
            );
            continue;
        }
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{} / {}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{} / {}</td></tr>",
            st.stratum.name(), st.count, st.failures, or_na(st.bound_violations, |b| b.to_string()), st.barrier_violations, st.converged,
            st.reached_stop, st.settled, opt(st.median_settle), opt(st.max_settle),
            or_na(st.max_bound_ratio, |r| sig(r, 10)), or_na(st.max_k, |k| sig(k, 5)),
            num(st.median_final_ratio), num(st.peak_v), num(st.peak_q), num(st.peak_r), st.median_field_evals, st.max_field_evals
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
    h
}

fn violations_html(s: &Summary) -> String {
    if s.violations.is_empty() {
        return "<p class=\"ok\">None.</p>\n".to_owned();
    }
    let mut h = String::from("<table><tr><th>kind</th><th>#</th><th>stratum</th><th>t</th><th>value</th><th>detail</th><th>replay</th></tr>\n");
    for v in &s.violations {
        let [a, b, cc, d, e] = v.ic;
        let _ = writeln!(
            h,
            "<tr><td>{:?}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td><code>nh3d simulate --ic sph:{a},{b},{cc},{d},{e}</code></td></tr>",
            v.kind, v.index, v.stratum.name(), sig(v.t, 6), sig(v.value, 10), esc(&v.detail)
        );
    }
    h.push_str("</table>\n");
    h
}

fn configuration_html(s: &Summary) -> String {
    let c = &s.config;
    let mut h = String::from("<table>");
    let rows: [(&str, String); 13] = [
        ("samples", c.samples.to_string()),
        ("seed", c.seed.to_string()),
        (
            "gains k1..k5",
            c.gains.map(|g| g.to_string()).join(", "),
        ),
        (
            "c = min{k1, k1k2, k1k3, k4, k5} (x rate_scale)",
            format!("{} (rate_scale {})", num(s.c), num(c.rate_scale)),
        ),
        ("t_end [s]", num(c.t_end)),
        ("rtol (atol = 1e-3 rtol)", num(c.rtol)),
        ("v_stop (relative)", num(c.v_stop)),
        ("settle_ratio", num(c.settle_ratio)),
        ("bound_tol", num(c.bound_tol)),
        ("dt_out [s]", num(c.dt_out)),
        ("max_steps per trajectory", c.max_steps.to_string()),
        (
            "integrator",
            match c.control_rate {
                Some(hz) => format!(
                    "nominal law: nh3d_sim::solve, {}, continuous time; \
                     bounded variants: sampled-data loop at {} Hz (nh3d_sim::simulate_zoh: input computed from the sampled state and held, |r~| <= r_max while held; plant DOPRI5), \
                     horizon t_end + ({} + |delta0|) rho0 / v_max; dense output",
                    nominal_method().0,
                    num(hz),
                    crate::run::HORIZON_PER_RANGE
                ),
                None => format!(
                    "nh3d_sim::solve: nominal law {}; bounded variants DOPRI5 in continuous time, \
                     horizon t_end + ({} + |delta0|) rho0 / v_max; dense output",
                    nominal_method().0,
                    crate::run::HORIZON_PER_RANGE
                ),
            },
        ),
        (
            "sensing",
            c.sensing.as_ref().map_or_else(
                || "exact state feedback (the controller sees the true state)".to_owned(),
                |sn| {
                    format!(
                        "{} for every variant (this replaces the integrator row's rates: every variant \
                         is a sampled-data loop at this rate; see Sensing)",
                        sn.describe(c.seed)
                    )
                },
            ),
        ),
    ];
    for (k, v) in rows {
        let _ = write!(h, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(&v));
    }
    let _ = writeln!(
        h,
        "</table>\n<p>Field evaluations: {} total, median {} per trajectory. Wall-clock timing is kept out of this page and of summary.json (the same configuration gives the same bytes): nh3d certify writes it to timing.json.</p>",
        s.total_field_evals,
        s.median_field_evals
    );
    h.push_str("<h3>Sampling design</h3>\n<ul>\n");
    for part in SAMPLING_DESIGN.split(". ").filter(|p| !p.trim().is_empty()) {
        let _ = writeln!(h, "<li>{}.</li>", esc(part.trim().trim_end_matches('.')));
    }
    h.push_str("</ul>\n");
    h
}

/// What a certification under sensing is, and what it is not.
fn sensing_html(s: &Summary, sensing: &crate::config::SensingConfig) -> String {
    let mut h = String::new();
    let _ = writeln!(
        h,
        "<p><b>{}</b>.</p>",
        esc(&sensing.describe(s.config.seed))
    );
    h.push_str(
        "<p>Every variant runs as a sampled-data loop at this rate (nh3d_loop::Timing::Sampled): at each control \
         instant the controller is given the measured pose, the true Cartesian pose x, y, z, psi, theta plus \
         independent zero-mean Gaussian errors (the stated standard deviations on each of x, y, z and on each of \
         psi, theta), mapped to spherical coordinates by its own tracker; its command enters a delay line of the \
         stated number of periods (zero input until the first command arrives) and is held until the next \
         instant. Each sample draws its noise from its own ChaCha8 stream, seeded from the run's seed and the \
         sample index, so the same configuration gives the same bytes, and a sharded run merges into exactly \
         the single run's result. Every check and every count in this report is of the <b>true</b> state.</p>\n",
    );
    if sensing.is_exact() {
        h.push_str(
            "<p>No noise and no delay: the controller sees the true state at each instant; only the \
             sampling separates this loop from the theorem's. Theorem 1 is a continuous-time result, so the \
             exponential bound is not checked; V non-increasing between accepted steps is.</p>\n",
        );
    } else {
        let _ = writeln!(
            h,
            "<p>What this certification is <b>not</b>: a check of Theorem 1. The theorem assumes exact, \
             continuous state feedback; with a noisy or delayed measurement the controller acts on a state \
             that is not the plant's, and nothing proved keeps V of the true state decreasing. Near the target \
             the spherical angles are ill-conditioned (a millimetre of position noise turns the bearings by \
             large angles when rho is millimetres) and the nominal law's rates grow with them (a bounded \
             variant's stay in its box, but it still turns after the noisy bearings), so V of the \
             true state rises at times and does not reach the exact-feedback convergence levels. The \
             exponential bound and its K are therefore not checked; V rising between accepted steps is \
             reported as a measured count ({} trajectories here, not a violation); convergence is a measured \
             count. What stays a check: the barrier |zeta| &lt; pi/2 of the true state{}. A failure of the law \
             on a measured state (for example a noisy pose on the vertical axis) is an integration failure \
             of the run, not a barrier violation of the plant.</p>",
            s.v_increases,
            if s.variant.name == "nominal" {
                ""
            } else {
                ", and the applied (held, delayed) input inside the box at every accepted step, which the \
                 bounded variants keep by construction whatever state they are given"
            }
        );
    }
    h
}

fn method_html(s: &Summary) -> String {
    let c = &s.config;
    let mut h = String::new();
    let _ = writeln!(h, "<h3>Integration</h3>\n<p>The nominal closed loop dTheta/dt = f(Theta) is integrated in continuous time with {} (starts near the singular set are stiff: Jacobian entries up to ~1e14); the bounded variants with DOPRI5, as a sampled-data loop at the control rate unless run in continuous time. The error control is rtol = {}, atol = 1e-3 rtol. A run stops at t_end or at the terminal event V &le; v_stop V(0); every check below is evaluated at the integrator's accepted steps and output points (spacing dt_out).</p>", nominal_method().1, num(c.rtol));
    if let Some(sn) = &c.sensing {
        let _ = writeln!(
            h,
            "<p><b>This run</b> is a sampled-data loop for every variant, the nominal law included: {} (<a href=\"#sensing\">Sensing</a>); the plant between instants is integrated by DOPRI5.</p>",
            esc(&sn.describe(c.seed))
        );
    }
    h.push_str("<h3>Checks and tolerance argument</h3>\n<table class=\"checks\"><tr><th>check</th><th>applies</th><th>violating trajectories</th><th>what</th></tr>\n");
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
    if s.bound_violations.is_none() {
        return h;
    }
    h.push_str("<ul>\n");
    let _ = writeln!(h, "<li>(a) exponential bound: V(t) &le; V(0) e<sup>-2ct</sup> (1 + bound_tol) (eq. Vdot_bound), checked at the initial state, at every accepted integrator step end and at every output sample (dense output, spacing dt_out).</li>");
    h.push_str("<li>(b) barrier: |zeta(t)| &lt; pi/2 at the same points; the law also refuses any state outside D, which would end the run as a failure.</li>\n");
    h.push_str("<li>(c) convergence: V reaches v_stop V(0) (terminal event located on the dense output), or V(t_end)/V(0) &le; e<sup>-2c t_end</sup> (1 + bound_tol).</li>\n");
    h.push_str("<li>(d) K of eq. ges_bound: max over checked t of |Theta(t)|<sub>D</sub> / (|Theta(0)|<sub>D</sub> e<sup>-ct</sup>), |Theta|<sub>D</sub> = rho + |delta| + |gamma| + |tan zeta| + |theta| (eq. metricD). This is a lower estimate of the true K over D (a sup over sampled starts and checked times).</li>\n");
    let ts = &s.tolerance_study;
    let _ = writeln!(
        h,
        "<li>Why bound_tol = {} is enough and not too generous: the integrator keeps the local error per step below rtol = {} relative (atol = 1e-3 rtol){}; the measured global error of nh3d-sim's Dormand-Prince is 5-10 rtol over long horizons (crates/sim README), so the computed V, quadratic in the state, carries a relative error of order 10<sup>-8</sup>, two orders below bound_tol. This is measured, not assumed: the {} worst bound-ratio cases were re-integrated at rtol = {}; the max bound ratio changed by at most {} (K by at most {}). A defect in the law or in the proof (c too large) shows up as an O(1) excess; the companion test with c doubled produces violations.</li>",
        num(c.bound_tol), num(c.rtol), nominal_method().2, ts.cases.len(), num(ts.rtol_fine), num(ts.max_abs_diff), num(ts.max_k_diff)
    );
    h.push_str("</ul>\n");
    h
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Config;

    /// `nh3d report --samples 5 --t-end 5` in miniature: 5 samples over 7
    /// strata leave some strata empty.
    fn tiny() -> Summary {
        let cfg = Config {
            samples: 5,
            t_end: 5.0,
            max_steps: 20_000,
            ..Config::default()
        };
        crate::run(&cfg, &|_| {}).unwrap().summary
    }

    fn written(s: &Summary) -> (tempfile::TempDir, String) {
        let d = tempfile::tempdir().unwrap();
        write_report(s, None, d.path()).unwrap();
        let page = std::fs::read_to_string(d.path().join("report.html")).unwrap();
        (d, page)
    }

    /// The text drawn in an SVG (`<text ...>LABEL</text>`).
    fn svg_texts(svg: &str) -> Vec<String> {
        svg.split("<text")
            .skip(1)
            .filter_map(|t| {
                let body = &t[t.find('>')? + 1..];
                Some(body[..body.find("</text>")?].to_owned())
            })
            .collect()
    }

    #[test]
    fn empty_strata_say_no_samples_instead_of_inf_or_nan() {
        let s = tiny();
        assert!(s.strata.iter().any(|st| st.count == 0), "no empty stratum");
        let (_d, page) = written(&s);
        for bad in ["-inf", "NaN", ">inf<", "-0<", "-0.000"] {
            assert!(!page.contains(bad), "{bad} in the page");
        }
        assert!(page.contains("no samples"));
    }

    #[test]
    fn the_histogram_spreads_the_samples_over_several_bars() {
        let s = tiny();
        let (d, _) = written(&s);
        let svg = std::fs::read_to_string(d.path().join(FIGURE_FILES[0])).unwrap();
        // Bars are the filled rectangles of non-zero height.
        let bars = svg
            .split("<rect")
            .skip(1)
            .filter(|r| r.contains("opacity=\"0.6\"") && !r.contains("height=\"0\""))
            .count();
        assert!(bars >= 2, "{bars} bar(s): all samples in one bar");
        let margins: Vec<f64> = s.records.iter().filter_map(decay_margin).collect();
        assert!(margins.iter().all(|m| *m < 0.0), "{margins:?}");
    }

    #[test]
    fn log_axes_label_powers_of_ten() {
        let s = tiny();
        let (d, _) = written(&s);
        for f in [FIGURE_FILES[1], FIGURE_FILES[2]] {
            let svg = std::fs::read_to_string(d.path().join(f)).unwrap();
            let texts = svg_texts(&svg);
            assert!(texts.iter().any(|t| t.contains("e-")), "{f}: {texts:?}");
            for t in &texts {
                assert!(
                    !t.contains("99999") && !t.contains("00000"),
                    "{f}: tick {t}"
                );
            }
        }
    }

    #[test]
    fn the_page_puts_verdict_figures_and_evidence_before_details() {
        let s = tiny();
        let cert = include_str!("../../../docs/certificate.json");
        let d = tempfile::tempdir().unwrap();
        write_report(&s, Some(cert), d.path()).unwrap();
        let page = std::fs::read_to_string(d.path().join("report.html")).unwrap();
        let at = |x: &str| page.find(x).unwrap_or_else(|| panic!("{x} missing"));
        assert!(at("class=\"verdict") < at("id=\"key-figures\""));
        assert!(at("id=\"key-figures\"") < at("id=\"evidence\""));
        assert!(at("id=\"evidence\"") < at("id=\"details\""));
        assert!(at("11 / 11 proved") < at("id=\"details\""));
        assert!(at("nh3d certify --samples 5 --seed") < at("id=\"details\""));
        assert_eq!(
            nh3d_report::page_problems(&page, d.path()),
            Vec::<String>::new()
        );
    }
}
