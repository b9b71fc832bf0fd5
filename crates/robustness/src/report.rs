//! CSV tables, figures and the self-contained HTML report of the study.

use std::fmt::Write as _;
use std::path::Path;

use nh3d_report::{html_escape as esc, OutputSet};

use crate::plot::{self, Figure, Series};
use crate::{Config, Group, Outcome, RunResult, ARRIVE_TOL, GAINS, PAPER_ICS};

/// CSV: full precision (shortest round-trip form), `never` for none.
fn csv_opt(x: Option<f64>) -> String {
    x.map_or_else(|| "never".into(), |t| t.to_string())
}

/// Prose: [`nh3d_report::num`], `never` for none.
fn opt(x: Option<f64>) -> String {
    x.map_or_else(|| "never".into(), nh3d_report::num)
}

fn rate_str(r: &RunResult) -> String {
    r.spec
        .rate_hz
        .map_or_else(|| "continuous".into(), |h| format!("{h}"))
}

/// `runs.csv`: one row per run.
pub fn runs_csv(runs: &[RunResult]) -> String {
    let mut s = String::from(
        "group,ic,rate_hz,sigma_pos_m,sigma_ang_rad,seed,delay_periods,outcome,t_last_s,final_p_m,final_v,t_reach_s,t_settle_s,tail5s_max_p_m,peak_v_mps,peak_q_radps,peak_r_radps\n",
    );
    for r in runs {
        let m = &r.metrics;
        let _ = writeln!(
            s,
            "{},{},{},{:e},{:e},{},{},{},{},{:e},{:e},{},{},{:e},{:e},{:e},{:e}",
            r.spec.group.name(),
            r.spec.ic + 1,
            rate_str(r),
            r.spec.sigma_pos,
            r.spec.sigma_ang,
            r.spec.seed,
            r.spec.delay,
            r.outcome.name(),
            m.t_last,
            m.final_p,
            m.final_v,
            csv_opt(m.t_reach),
            csv_opt(m.t_settle),
            m.tail_p_max,
            m.peak_v,
            m.peak_q,
            m.peak_r
        );
    }
    s
}

/// Runs of one condition (all ICs and seeds), with aggregates.
#[derive(Clone, Debug)]
pub struct Condition {
    /// Group.
    pub group: Group,
    /// Short description (`"100 Hz, sigma 1e-2"`).
    pub label: String,
    /// Number of runs.
    pub n: usize,
    /// Runs that reached `t_end`.
    pub completed: usize,
    /// Runs stopped on the singular axis.
    pub singular: usize,
    /// Runs stopped by another tracker / law error.
    pub other_errors: usize,
    /// Runs stopped by an integrator failure (e.g. step budget exhausted).
    pub sim_failed: usize,
    /// Median final `|p|`.
    pub median_final_p: f64,
    /// Largest final `|p|`.
    pub max_final_p: f64,
    /// Largest final `V`.
    pub max_final_v: f64,
    /// Runs that never reached `|p| <= ARRIVE_TOL`.
    pub never_reached: usize,
    /// Latest arrival time among the runs that arrived.
    pub max_t_reach: Option<f64>,
    /// Runs that settled (stayed within `ARRIVE_TOL` to the end).
    pub settled: usize,
    /// Largest tail (last 5 s) `|p|`.
    pub max_tail_p: f64,
    /// Largest `|q|`.
    pub max_peak_q: f64,
    /// Largest `|r|`.
    pub max_peak_r: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn maxf(it: impl Iterator<Item = f64>) -> f64 {
    it.fold(
        f64::NEG_INFINITY,
        |a, b| if b.is_nan() { a } else { a.max(b) },
    )
}

fn condition_label(r: &RunResult) -> String {
    match r.spec.group {
        Group::Continuous => "continuous".into(),
        Group::Zoh => format!("ZOH {} Hz", rate_str(r)),
        Group::Noise => format!(
            "{} Hz, sigma {:.0e} m / {:.0e} rad",
            rate_str(r),
            r.spec.sigma_pos,
            r.spec.sigma_ang
        ),
        Group::Delay => format!("{} Hz, delay {} periods", rate_str(r), r.spec.delay),
    }
}

/// Groups the runs by condition (in first-appearance order).
pub fn conditions(runs: &[RunResult]) -> Vec<Condition> {
    let mut labels: Vec<(Group, String)> = Vec::new();
    for r in runs {
        let l = (r.spec.group, condition_label(r));
        if !labels.contains(&l) {
            labels.push(l);
        }
    }
    let mut out: Vec<Condition> = labels
        .into_iter()
        .map(|(group, label)| {
            let rs: Vec<&RunResult> = runs
                .iter()
                .filter(|r| condition_label(r) == label)
                .collect();
            let count = |f: &dyn Fn(&RunResult) -> bool| rs.iter().filter(|r| f(r)).count();
            Condition {
                group,
                n: rs.len(),
                completed: count(&|r| r.outcome == Outcome::Completed),
                singular: count(&|r| matches!(r.outcome, Outcome::SingularAxis { .. })),
                other_errors: count(&|r| {
                    matches!(
                        r.outcome,
                        Outcome::TrackerError { .. } | Outcome::LawError { .. }
                    )
                }),
                sim_failed: count(&|r| matches!(r.outcome, Outcome::SimFailed { .. })),
                median_final_p: median(rs.iter().map(|r| r.metrics.final_p).collect()),
                max_final_p: maxf(rs.iter().map(|r| r.metrics.final_p)),
                max_final_v: maxf(rs.iter().map(|r| r.metrics.final_v)),
                never_reached: count(&|r| r.metrics.t_reach.is_none()),
                max_t_reach: rs.iter().filter_map(|r| r.metrics.t_reach).reduce(f64::max),
                settled: count(&|r| r.metrics.t_settle.is_some()),
                max_tail_p: maxf(rs.iter().map(|r| r.metrics.tail_p_max)),
                max_peak_q: maxf(rs.iter().map(|r| r.metrics.peak_q)),
                max_peak_r: maxf(rs.iter().map(|r| r.metrics.peak_r)),
                label,
            }
        })
        .collect();
    out.sort_by_key(|c| match c.group {
        Group::Continuous => 0,
        Group::Zoh => 1,
        Group::Noise => 2,
        Group::Delay => 3,
    });
    out
}

/// `summary.csv`: one row per condition.
pub fn summary_csv(cs: &[Condition]) -> String {
    let mut s = String::from(
        "group,condition,runs,completed,singular_axis,other_errors,sim_failed,median_final_p_m,max_final_p_m,max_final_v,never_reached,max_t_reach_s,settled,max_tail5s_p_m,max_peak_q_radps,max_peak_r_radps\n",
    );
    for c in cs {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{:e},{:e},{:e},{},{},{},{:e},{:e},{:e}",
            c.group.name(),
            c.label,
            c.n,
            c.completed,
            c.singular,
            c.other_errors,
            c.sim_failed,
            c.median_final_p,
            c.max_final_p,
            c.max_final_v,
            c.never_reached,
            csv_opt(c.max_t_reach),
            c.settled,
            c.max_tail_p,
            c.max_peak_q,
            c.max_peak_r
        );
    }
    s
}

fn v_series(r: &RunResult, label: String) -> Series {
    Series {
        label,
        points: r.trace.iter().map(|&(t, _, v)| (t, v)).collect(),
        line: true,
    }
}

/// The three figures.
pub fn figures(cfg: &Config, runs: &[RunResult]) -> Vec<Figure> {
    let of = |ic: usize, g: Group| {
        runs.iter()
            .filter(move |r| r.spec.ic == ic && r.spec.group == g)
    };
    let mut zoh = Vec::new();
    let mut delay = Vec::new();
    for &ic in &cfg.ics {
        let mut ss: Vec<Series> = of(ic, Group::Continuous)
            .map(|r| v_series(r, "continuous".into()))
            .collect();
        ss.extend(of(ic, Group::Zoh).map(|r| v_series(r, format!("ZOH {} Hz", rate_str(r)))));
        zoh.push((format!("IC {}", ic + 1), ss));
        let mut ds: Vec<Series> = of(ic, Group::Zoh)
            .filter(|r| r.spec.rate_hz == Some(cfg.delay_rate))
            .map(|r| v_series(r, "no delay".into()))
            .collect();
        ds.extend(of(ic, Group::Delay).map(|r| {
            v_series(
                r,
                format!(
                    "delay {} ({} ms)",
                    r.spec.delay,
                    1e3 * r.spec.delay as f64 / cfg.delay_rate
                ),
            )
        }));
        delay.push((format!("IC {}", ic + 1), ds));
    }
    let noise: Vec<Series> = cfg
        .ics
        .iter()
        .map(|&ic| Series {
            label: format!("IC {}", ic + 1),
            points: of(ic, Group::Noise)
                .map(|r| (r.spec.sigma_pos, r.metrics.final_p))
                .collect(),
            line: false,
        })
        .chain(std::iter::once(Series {
            label: "|p| = sigma".into(),
            points: cfg.noise_levels.iter().map(|&(s, _)| (s, s)).collect(),
            line: true,
        }))
        .collect();
    vec![
        Figure {
            name: "zoh_lyapunov".into(),
            title: "V(t) of the true state: zero-order hold vs continuous time".into(),
            panels: zoh,
            x_desc: "t [s]".into(),
            y_desc: "V".into(),
            log_x: false,
        },
        Figure {
            name: "noise_final_error".into(),
            title: format!(
                "Final position error |p({})| vs measurement noise ({} Hz, {} seeds)",
                cfg.t_end,
                cfg.noise_rate,
                cfg.seeds.len()
            ),
            panels: vec![("sigma_ang [rad] = sigma_pos [m]".into(), noise)],
            x_desc: "sigma_pos [m]".into(),
            y_desc: "|p(t_end)| [m]".into(),
            log_x: true,
        },
        Figure {
            name: "delay_lyapunov".into(),
            title: format!(
                "V(t) of the true state with input delay ({} Hz)",
                cfg.delay_rate
            ),
            panels: delay,
            x_desc: "t [s]".into(),
            y_desc: "V".into(),
            log_x: false,
        },
    ]
}

fn g(x: f64) -> String {
    if x.is_finite() {
        nh3d_report::num(x)
    } else {
        "n/a".into()
    }
}

/// The findings, one sentence each, derived from the numbers.
pub fn findings(cfg: &Config, cs: &[Condition]) -> Vec<String> {
    let mut f = Vec::new();
    let cont = cs.iter().find(|c| c.group == Group::Continuous);
    if let Some(c) = cont {
        f.push(format!(
            "Continuous-time reference: from the {} initial conditions the final position error after {} s is at most {} m (final V at most {}); |p| <= {ARRIVE_TOL:e} m is first reached by {} s at the latest; peak |q| {} rad/s, peak |r| {} rad/s.",
            c.n, cfg.t_end, g(c.max_final_p), g(c.max_final_v), opt(c.max_t_reach), g(c.max_peak_q), g(c.max_peak_r)
        ));
    }
    for c in cs.iter().filter(|c| c.group == Group::Zoh) {
        let rel = cont.map_or(String::new(), |k| {
            format!(
                " ({}x the continuous-time worst case)",
                g(c.max_final_p / k.max_final_p)
            )
        });
        f.push(format!(
            "{} without noise: {}/{} runs complete; worst final |p| {} m{rel}, worst final V {}, arrival within {ARRIVE_TOL:e} m by {} s, peak |q| {} rad/s.",
            c.label, c.completed, c.n, g(c.max_final_p), g(c.max_final_v), opt(c.max_t_reach), g(c.max_peak_q)
        ));
    }
    for c in cs.iter().filter(|c| c.group == Group::Noise) {
        let stop = if c.singular + c.other_errors + c.sim_failed > 0 {
            format!(
                "; {} run(s) stopped on the singular axis, {} on another typed error, {} because the integrator gave up (the commanded rates make the held-input ODE too fast to integrate within the step budget)",
                c.singular, c.other_errors, c.sim_failed
            )
        } else {
            String::new()
        };
        f.push(format!(
            "{}: median final |p| {} m, worst {} m, largest |p| in the last 5 s {} m; {}/{} runs stay within {ARRIVE_TOL:e} m to the end; peak |q| up to {} rad/s, |r| up to {} rad/s{stop}.",
            c.label, g(c.median_final_p), g(c.max_final_p), g(c.max_tail_p), c.settled, c.n, g(c.max_peak_q), g(c.max_peak_r)
        ));
    }
    for c in cs.iter().filter(|c| c.group == Group::Delay) {
        let conv = if c.max_final_p <= ARRIVE_TOL && c.max_final_v > 1e-3 {
            "the position error ends small but V of the true state does not (the angles have not converged and the commanded rates grow large)"
        } else if c.max_final_p <= ARRIVE_TOL {
            "the vehicle still converges"
        } else {
            "the vehicle does not converge to within the tolerance in every run"
        };
        f.push(format!(
            "{}: {conv}: worst final |p| {} m, worst final V {}, {} of {} runs never reach {ARRIVE_TOL:e} m, peak |q| {} rad/s, peak |r| {} rad/s{}.",
            c.label,
            g(c.max_final_p),
            g(c.max_final_v),
            c.never_reached,
            c.n,
            g(c.max_peak_q),
            g(c.max_peak_r),
            if c.singular + c.other_errors + c.sim_failed > 0 {
                format!(
                    "; {} run(s) stopped on a typed error or an integrator failure",
                    c.singular + c.other_errors + c.sim_failed
                )
            } else {
                String::new()
            }
        ));
    }
    f
}

fn table(cs: &[Condition]) -> String {
    let mut s = String::from("<table><tr><th>condition</th><th>runs</th><th>completed</th><th>singular axis</th><th>other errors</th><th>integrator failed</th><th>median |p(T)| [m]</th><th>max |p(T)| [m]</th><th>max V(T)</th><th>never |p|&le;1e-2</th><th>latest arrival [s]</th><th>settled</th><th>max |p| last 5 s [m]</th><th>max |q| [rad/s]</th><th>max |r| [rad/s]</th></tr>\n");
    for c in cs {
        let _ = writeln!(
            s,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&c.label), c.n, c.completed, c.singular, c.other_errors, c.sim_failed, g(c.median_final_p), g(c.max_final_p), g(c.max_final_v), c.never_reached, opt(c.max_t_reach), c.settled, g(c.max_tail_p), g(c.max_peak_q), g(c.max_peak_r)
        );
    }
    s.push_str("</table>\n");
    s
}

/// What to look for in each figure (by file stem).
fn caption(name: &str, title: &str) -> String {
    let look = match name {
        "zoh_lyapunov" => "look for the sample rate at which the sampled-data V(t) leaves the continuous-time curve",
        "noise_final_error" => "look for the final error following the |p| = sigma line: the error scales with the noise, it does not grow without bound",
        "delay_lyapunov" => "look for the delay at which V(t) stops decreasing",
        _ => "",
    };
    if look.is_empty() {
        format!("{title}.")
    } else {
        format!("{title}: {look}.")
    }
}

/// The report page (figures by reference: `<name>.svg`, written beside
/// it), in the one report layout (`nh3d_report::Report`).
pub fn html(
    cfg: &Config,
    cs: &[Condition],
    findings: &[String],
    figs: &[(String, String)],
) -> Result<String, String> {
    let setup = format!(
        "<p>Plant: the Cartesian model eq:cart_3d_sys with psi' = r_tilde (r = r_tilde cos theta). Controller: the generated law (nh3d_generated::law) fed through nh3d_law::Tracker from measured Cartesian samples, target at the origin, gains (k1..k5) = {GAINS:?}, initial conditions Theta_i(0) = {PAPER_ICS:.4?} (spherical, converted with spherical_to_cartesian), {} s. Sampled-data loop: nh3d_loop::run_sampled_with (Dormand-Prince 5(4), rtol 1e-9, atol 1e-12), the input held between control instants. Continuous reference: the spherical closed loop, nh3d_loop::run (Method::AutoRadau5). Noise: independent Gaussian (rand_distr::Normal, ChaCha8 seeds {:?}) added to the measured x, y, z (sigma_pos) and psi, theta (sigma_ang); V is always evaluated on the true state. Delay: the command computed at t_k is applied at t_(k+d); before the first command arrives the actuators hold zero. A run stops when the tracker or the law returns a typed error (reported below). These are findings, not pass/fail criteria.</p>",
        nh3d_report::num(cfg.t_end), cfg.seeds
    );
    let mut ev = String::from("<ul>\n");
    for f in findings {
        let _ = writeln!(ev, "<li>{}</li>", esc(f));
    }
    ev.push_str("</ul>\n<p>Reproduce: <code>cargo run --release -p nh3d-robustness</code>; data: <a href=\"runs.csv\">runs.csv</a> (per run), <a href=\"summary.csv\">summary.csv</a> (this table).</p>\n");
    let completed: usize = cs.iter().map(|c| c.completed).sum();
    let total: usize = cs.iter().map(|c| c.n).sum();
    let key_figures = figs
        .iter()
        .map(|(name, title)| {
            nh3d_report::Figure::new(&format!("{name}.svg"), title, &caption(name, title))
        })
        .collect();
    nh3d_report::Report {
        title: "nh3d robustness study".into(),
        heading: "Robustness study of the nominal law".into(),
        verdict: format!(
            "{completed} of {total} runs complete over {} conditions (sampled-data rates, measurement noise, input delay); findings, not pass/fail criteria",
            cs.len()
        ),
        verdict_ok: true,
        lead_html: String::new(),
        key_figures,
        evidence: vec![nh3d_report::Section::new("findings", "Findings", ev)],
        details: vec![
            nh3d_report::Section::new("summary", "Summary table", table(cs)),
            nh3d_report::Section::new("setup", "Set-up", setup),
        ],
    }
    .render()
    .map_err(|e| e.to_string())
}

/// Writes `runs.csv`, `summary.csv`, the figures and `report.html` into
/// `dir`; returns the findings.
///
/// # Errors
/// A message naming the file that could not be written.
pub fn write_all(dir: &Path, cfg: &Config, runs: &[RunResult]) -> Result<Vec<String>, String> {
    // Every file of the study appears together (nh3d_report::OutputSet).
    let mut set = OutputSet::new(dir).map_err(|e| e.to_string())?;
    let cs = conditions(runs);
    set.write("runs.csv", runs_csv(runs).as_bytes())
        .map_err(|e| e.to_string())?;
    set.write("summary.csv", summary_csv(&cs).as_bytes())
        .map_err(|e| e.to_string())?;
    let mut figs = Vec::new();
    for fig in figures(cfg, runs) {
        plot::render(&mut set, &fig)?;
        figs.push((fig.name.clone(), fig.title.clone()));
    }
    let fs_ = findings(cfg, &cs);
    set.write("report.html", html(cfg, &cs, &fs_, &figs)?.as_bytes())
        .map_err(|e| e.to_string())?;
    set.commit().map_err(|e| e.to_string())?;
    Ok(fs_)
}
