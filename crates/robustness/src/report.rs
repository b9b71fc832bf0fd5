//! CSV tables, figures and the self-contained HTML report of the study.

use std::fmt::Write as _;
use std::path::Path;

use nh3d_report::{html_escape as esc, OutputSet};

use crate::plot::{self, Figure, Series};
use crate::{
    ball_percentile, Config, Group, Kind, Outcome, RunResult, ARRIVE_TOL, BOX, GAINS, PAPER_ICS,
    TAIL_S,
};

/// The fraction of starts the final-error ball must hold on (the Goal of
/// issue 19: "the final error ball that holds on at least 95% of starts").
pub const BALL_FRACTION: f64 = 0.95;

/// CSV: full precision (shortest round-trip form), `never` for none.
fn csv_opt(x: Option<f64>) -> String {
    x.map_or_else(|| "never".into(), |t| t.to_string())
}

/// A CSV field: quoted when it holds a comma, a quote or a line break
/// (RFC 4180; the condition labels hold commas).
fn csv_text(x: &str) -> String {
    if x.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", x.replace('"', "\"\""))
    } else {
        x.to_string()
    }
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
        "group,variant,ic,rate_hz,sigma_pos_m,sigma_ang_rad,seed,delay_periods,outcome,t_last_s,final_p_m,final_v,t_reach_s,t_settle_s,tail5s_max_p_m,peak_v_mps,peak_q_radps,peak_r_radps,instants,outside_box,max_box_excess,tail_q_flips_per_s,tail_r_flips_per_s,tail_corner_fraction,tail_hold_scaled,tail_hold_stopped,tail_hold_repaired,tail_terminal_held,declared_at_s\n",
    );
    for r in runs {
        let m = &r.metrics;
        let t = &m.tail;
        let _ = writeln!(
            s,
            "{},{},{},{},{:e},{:e},{},{},{},{},{:e},{:e},{},{},{:e},{:e},{:e},{:e},{},{},{:e},{},{},{},{},{},{},{},{}",
            r.spec.group.name(),
            r.spec.kind.name(),
            r.spec.ic + 1,
            rate_str(r),
            r.spec.sigma_pos,
            r.spec.sigma_ang,
            r.spec.seed,
            r.spec.delay,
            csv_text(&r.outcome.name()),
            m.t_last,
            m.final_p,
            m.final_v,
            csv_opt(m.t_reach),
            csv_opt(m.t_settle),
            m.tail_p_max,
            m.peak_v,
            m.peak_q,
            m.peak_r,
            m.instants,
            m.outside_box,
            m.max_excess,
            t.q_flips_per_s,
            t.r_flips_per_s,
            t.corner_fraction,
            t.hold_scaled,
            t.hold_stopped,
            t.hold_repaired,
            t.terminal_held,
            csv_opt(r.declared_at),
        );
    }
    s
}

/// Runs of one condition and variant (all ICs and seeds), with aggregates.
#[derive(Clone, Debug)]
pub struct Condition {
    /// Group.
    pub group: Group,
    /// Variant.
    pub kind: Kind,
    /// Short description of the sensing (`"100 Hz, sigma 1e-2 m / 1e-2 rad"`).
    pub label: String,
    /// Position noise of the condition (m).
    pub sigma_pos: f64,
    /// Number of runs.
    pub n: usize,
    /// Runs that reached `t_end`.
    pub completed: usize,
    /// Runs stopped on the singular axis.
    pub singular: usize,
    /// Runs stopped by another typed controller error.
    pub other_errors: usize,
    /// Runs stopped by an integrator failure (e.g. step budget exhausted).
    pub sim_failed: usize,
    /// Median final `|p|`.
    pub median_final_p: f64,
    /// Largest final `|p|`.
    pub max_final_p: f64,
    /// The 95% final-error ball: [`BALL_FRACTION`]-quantile of the final
    /// `|p|` (a run that did not complete counts as outside every ball).
    pub ball_final_p: f64,
    /// The same for the tail (largest `|p|` of the last [`TAIL_S`] s).
    pub ball_tail_p: f64,
    /// Median final `V` of the true state.
    pub median_final_v: f64,
    /// Largest final `V`.
    pub max_final_v: f64,
    /// Runs that never reached `|p| <= ARRIVE_TOL`.
    pub never_reached: usize,
    /// Median arrival time among the runs that arrived.
    pub median_t_reach: Option<f64>,
    /// Latest arrival time among the runs that arrived.
    pub max_t_reach: Option<f64>,
    /// Runs that settled (stayed within `ARRIVE_TOL` to the end).
    pub settled: usize,
    /// Latest settling time among those.
    pub max_t_settle: Option<f64>,
    /// Largest tail (last 5 s) `|p|`.
    pub max_tail_p: f64,
    /// Largest `|q|`.
    pub max_peak_q: f64,
    /// Largest `|r|`.
    pub max_peak_r: f64,
    /// Control instants checked against the box, over all runs.
    pub instants: usize,
    /// Of those, instants with the applied input outside [`BOX`].
    pub outside_steps: usize,
    /// Runs with at least one such instant.
    pub outside_runs: usize,
    /// Median over runs of the tail's `q` sign changes per second.
    pub median_q_flips: f64,
    /// Median over runs of the tail's `r~` sign changes per second.
    pub median_r_flips: f64,
    /// Mean over runs of the tail's corner fraction.
    pub mean_corner: f64,
    /// Tail instants scaled by the hold check, over all runs.
    pub hold_scaled: usize,
    /// Tail instants stopped by the hold check, over all runs.
    pub hold_stopped: usize,
    /// Tail instants repaired by the stall repair, over all runs.
    pub hold_repaired: usize,
    /// Runs where the terminal region declared the target reached.
    pub declared: usize,
    /// Latest first declaration among those (s).
    pub max_declared_at: Option<f64>,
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

/// The value a run contributes to a ball: NaN (outside every ball) unless
/// it completed.
fn ball_value(r: &RunResult, x: f64) -> f64 {
    if r.outcome == Outcome::Completed {
        x
    } else {
        f64::NAN
    }
}

/// Groups the runs by condition and variant (in first-appearance order
/// within each group).
pub fn conditions(runs: &[RunResult]) -> Vec<Condition> {
    let mut keys: Vec<(Group, Kind, String)> = Vec::new();
    for r in runs {
        let k = (r.spec.group, r.spec.kind, condition_label(r));
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let mut out: Vec<Condition> = keys
        .into_iter()
        .map(|(group, kind, label)| {
            let rs: Vec<&RunResult> = runs
                .iter()
                .filter(|r| r.spec.group == group && r.spec.kind == kind)
                .filter(|r| condition_label(r) == label)
                .collect();
            let count = |f: &dyn Fn(&RunResult) -> bool| rs.iter().filter(|r| f(r)).count();
            let ms = || rs.iter().map(|r| &r.metrics);
            let finals: Vec<f64> = rs
                .iter()
                .map(|r| ball_value(r, r.metrics.final_p))
                .collect();
            let tails: Vec<f64> = rs
                .iter()
                .map(|r| ball_value(r, r.metrics.tail_p_max))
                .collect();
            Condition {
                group,
                kind,
                sigma_pos: rs.first().map_or(0.0, |r| r.spec.sigma_pos),
                n: rs.len(),
                completed: count(&|r| r.outcome == Outcome::Completed),
                singular: count(&|r| matches!(r.outcome, Outcome::SingularAxis { .. })),
                other_errors: count(&|r| matches!(r.outcome, Outcome::ControlError { .. })),
                sim_failed: count(&|r| matches!(r.outcome, Outcome::SimFailed { .. })),
                median_final_p: median(ms().map(|m| m.final_p).collect()),
                max_final_p: maxf(ms().map(|m| m.final_p)),
                ball_final_p: ball_percentile(&finals, BALL_FRACTION).unwrap_or(f64::NAN),
                ball_tail_p: ball_percentile(&tails, BALL_FRACTION).unwrap_or(f64::NAN),
                median_final_v: median(ms().map(|m| m.final_v).collect()),
                max_final_v: maxf(ms().map(|m| m.final_v)),
                never_reached: count(&|r| r.metrics.t_reach.is_none()),
                median_t_reach: Some(median(ms().filter_map(|m| m.t_reach).collect()))
                    .filter(|x| x.is_finite()),
                max_t_reach: ms().filter_map(|m| m.t_reach).reduce(f64::max),
                settled: count(&|r| r.metrics.t_settle.is_some()),
                max_t_settle: ms().filter_map(|m| m.t_settle).reduce(f64::max),
                max_tail_p: maxf(ms().map(|m| m.tail_p_max)),
                max_peak_q: maxf(ms().map(|m| m.peak_q)),
                max_peak_r: maxf(ms().map(|m| m.peak_r)),
                instants: ms().map(|m| m.instants).sum(),
                outside_steps: ms().map(|m| m.outside_box).sum(),
                outside_runs: count(&|r| r.metrics.outside_box > 0),
                median_q_flips: median(ms().map(|m| m.tail.q_flips_per_s).collect()),
                median_r_flips: median(ms().map(|m| m.tail.r_flips_per_s).collect()),
                #[allow(clippy::cast_precision_loss)]
                mean_corner: ms().map(|m| m.tail.corner_fraction).sum::<f64>()
                    / rs.len().max(1) as f64,
                hold_scaled: ms().map(|m| m.tail.hold_scaled).sum(),
                hold_stopped: ms().map(|m| m.tail.hold_stopped).sum(),
                hold_repaired: ms().map(|m| m.tail.hold_repaired).sum(),
                declared: count(&|r| r.declared_at.is_some()),
                max_declared_at: rs.iter().filter_map(|r| r.declared_at).reduce(f64::max),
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

/// `summary.csv`: one row per condition and variant.
pub fn summary_csv(cs: &[Condition]) -> String {
    let mut s = String::from(
        "group,condition,variant,runs,completed,singular_axis,other_errors,sim_failed,median_final_p_m,max_final_p_m,ball95_final_p_m,ball95_tail5s_p_m,median_final_v,max_final_v,never_reached,median_t_reach_s,max_t_reach_s,settled,max_t_settle_s,max_tail5s_p_m,max_peak_q_radps,max_peak_r_radps,instants,outside_box_steps,outside_box_runs,median_tail_q_flips_per_s,median_tail_r_flips_per_s,mean_tail_corner_fraction,tail_hold_scaled,tail_hold_stopped,tail_hold_repaired,terminal_declared_runs\n",
    );
    for c in cs {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{:e},{:e},{:e},{:e},{:e},{:e},{},{},{},{},{},{:e},{:e},{:e},{},{},{},{},{},{},{},{},{},{}",
            c.group.name(),
            csv_text(&c.label),
            c.kind.name(),
            c.n,
            c.completed,
            c.singular,
            c.other_errors,
            c.sim_failed,
            c.median_final_p,
            c.max_final_p,
            c.ball_final_p,
            c.ball_tail_p,
            c.median_final_v,
            c.max_final_v,
            c.never_reached,
            csv_opt(c.median_t_reach),
            csv_opt(c.max_t_reach),
            c.settled,
            csv_opt(c.max_t_settle),
            c.max_tail_p,
            c.max_peak_q,
            c.max_peak_r,
            c.instants,
            c.outside_steps,
            c.outside_runs,
            c.median_q_flips,
            c.median_r_flips,
            c.mean_corner,
            c.hold_scaled,
            c.hold_stopped,
            c.hold_repaired,
            c.declared,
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

/// The noise level whose near-target inputs are drawn: 1 cm if studied,
/// else the first.
fn near_target_level(cfg: &Config) -> Option<(f64, f64)> {
    cfg.noise_levels
        .iter()
        .copied()
        .find(|&(p, _)| (p - 1e-2).abs() < 1e-12)
        .or_else(|| cfg.noise_levels.first().copied())
}

/// The figures.
pub fn figures(cfg: &Config, runs: &[RunResult], cs: &[Condition]) -> Vec<Figure> {
    let of = |ic: usize, g: Group, k: Kind| {
        runs.iter()
            .filter(move |r| r.spec.ic == ic && r.spec.group == g && r.spec.kind == k)
    };
    let mut zoh = Vec::new();
    for &ic in &cfg.ics {
        let mut ss: Vec<Series> = of(ic, Group::Continuous, Kind::Nominal)
            .map(|r| v_series(r, "continuous".into()))
            .collect();
        ss.extend(
            of(ic, Group::Zoh, Kind::Nominal)
                .map(|r| v_series(r, format!("ZOH {} Hz", rate_str(r)))),
        );
        zoh.push((format!("IC {}", ic + 1), ss));
    }
    let first_ic = cfg.ics.first().copied().unwrap_or(0);
    let delay: Vec<(String, Vec<Series>)> = cfg
        .kinds
        .iter()
        .map(|&k| {
            let mut ds: Vec<Series> = of(first_ic, Group::Zoh, k)
                .filter(|r| r.spec.rate_hz == Some(cfg.delay_rate))
                .map(|r| v_series(r, "no delay".into()))
                .collect();
            ds.extend(of(first_ic, Group::Delay, k).map(|r| {
                v_series(
                    r,
                    format!(
                        "delay {} ({} ms)",
                        r.spec.delay,
                        1e3 * r.spec.delay as f64 / cfg.delay_rate
                    ),
                )
            }));
            (format!("{}, IC {}", k.name(), first_ic + 1), ds)
        })
        .collect();
    let sigma_line = Series {
        label: "|p| = sigma".into(),
        points: cfg.noise_levels.iter().map(|&(s, _)| (s, s)).collect(),
        line: true,
    };
    let noise: Vec<(String, Vec<Series>)> = cfg
        .noise_kinds()
        .iter()
        .map(|&k| {
            let mut ss: Vec<Series> = cfg
                .ics
                .iter()
                .map(|&ic| Series {
                    label: format!("IC {}", ic + 1),
                    points: of(ic, Group::Noise, k)
                        .map(|r| (r.spec.sigma_pos, r.metrics.final_p))
                        .collect(),
                    line: false,
                })
                .collect();
            ss.push(sigma_line.clone());
            (k.name().to_string(), ss)
        })
        .collect();
    let mut balls: Vec<Series> = cfg
        .noise_kinds()
        .iter()
        .map(|&k| Series {
            label: k.name().into(),
            points: cs
                .iter()
                .filter(|c| c.group == Group::Noise && c.kind == k)
                .map(|c| (c.sigma_pos, c.ball_tail_p))
                .collect(),
            line: true,
        })
        .collect();
    balls.push(sigma_line);
    let mut figs = vec![
        Figure {
            name: "zoh_lyapunov".into(),
            title: "V(t) of the true state, nominal law: zero-order hold vs continuous time"
                .into(),
            panels: zoh,
            x_desc: "t [s]".into(),
            y_desc: "V".into(),
            log_x: false,
            log_y: true,
        },
        Figure {
            name: "noise_final_error".into(),
            title: format!(
                "Final position error |p({})| vs measurement noise ({} Hz, {} seeds per IC)",
                cfg.t_end,
                cfg.noise_rate,
                cfg.seeds.len()
            ),
            panels: noise,
            x_desc: "sigma_pos [m] (sigma_ang [rad] the same)".into(),
            y_desc: "|p(t_end)| [m]".into(),
            log_x: true,
            log_y: true,
        },
        Figure {
            name: "noise_ball".into(),
            title: format!(
                "The ball holding on {}% of starts: {}-quantile of the largest |p| over the last {TAIL_S} s ({} Hz)",
                BALL_FRACTION * 100.0,
                BALL_FRACTION,
                cfg.noise_rate
            ),
            panels: vec![("every variant".into(), balls)],
            x_desc: "sigma_pos [m] (sigma_ang [rad] the same)".into(),
            y_desc: "95% tail ball [m]".into(),
            log_x: true,
            log_y: true,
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
            log_y: true,
        },
    ];
    if let Some((sp, _)) = near_target_level(cfg) {
        let seed = cfg.seeds.first().copied().unwrap_or(0);
        let panels: Vec<(String, Vec<Series>)> = [Kind::Saturated, Kind::SaturatedTerminal]
            .iter()
            .filter_map(|&k| {
                let r = of(first_ic, Group::Noise, k)
                    .find(|r| r.spec.sigma_pos == sp && r.spec.seed == seed)?;
                let comp = |i: usize, label: &str| Series {
                    label: label.into(),
                    points: r.input_trace.iter().map(|&(t, _, u)| (t, u[i])).collect(),
                    line: true,
                };
                Some((
                    format!("{}, IC {}, seed {seed}", k.name(), first_ic + 1),
                    vec![
                        comp(1, "q [rad/s]"),
                        comp(2, "r~ [rad/s]"),
                        comp(0, "v [m/s]"),
                    ],
                ))
            })
            .collect();
        if !panels.is_empty() {
            figs.push(Figure {
                name: "near_target_inputs".into(),
                title: format!(
                    "Applied inputs at every control instant of the last {} s, sigma {sp} m ({} Hz)",
                    crate::INPUT_TRACE_S,
                    cfg.noise_rate
                ),
                panels,
                x_desc: "t [s]".into(),
                y_desc: "input".into(),
                log_x: false,
                log_y: false,
            });
        }
    }
    figs
}

fn g(x: f64) -> String {
    if x.is_finite() {
        nh3d_report::num(x)
    } else if x == f64::INFINITY {
        "none (over 5% of runs failed)".into()
    } else {
        "n/a".into()
    }
}

/// The conditions of the Goal: the noise levels 1 cm / 10 mrad and 1 mm /
/// 1 mrad at the noise rate, each variant.
fn goal_conditions(cs: &[Condition]) -> Vec<&Condition> {
    cs.iter()
        .filter(|c| {
            c.group == Group::Noise && [1e-2, 1e-3].iter().any(|s| (c.sigma_pos - s).abs() < 1e-12)
        })
        .collect()
}

fn box_verdict(c: &Condition) -> String {
    if c.outside_runs == 0 {
        format!("yes (0 of {} instants outside, {} starts)", c.instants, c.n)
    } else {
        format!(
            "no ({} of {} starts, {} of {} instants outside)",
            c.outside_runs, c.n, c.outside_steps, c.instants
        )
    }
}

/// The findings, one sentence each, derived from the numbers.
pub fn findings(cfg: &Config, cs: &[Condition]) -> Vec<String> {
    let mut f = Vec::new();
    let cont = cs.iter().find(|c| c.group == Group::Continuous);
    if let Some(c) = cont {
        f.push(format!(
            "Continuous-time reference (nominal law): from the {} initial conditions the final position error after {} s is at most {} m (final V at most {}); |p| <= {ARRIVE_TOL:e} m is first reached by {} s at the latest; peak |q| {} rad/s, peak |r| {} rad/s.",
            c.n, cfg.t_end, g(c.max_final_p), g(c.max_final_v), opt(c.max_t_reach), g(c.max_peak_q), g(c.max_peak_r)
        ));
    }
    for c in cs.iter().filter(|c| c.group == Group::Zoh) {
        let rel = cont
            .filter(|_| c.kind == Kind::Nominal)
            .map_or(String::new(), |k| {
                format!(
                    " ({}x the continuous-time worst case)",
                    g(c.max_final_p / k.max_final_p)
                )
            });
        f.push(format!(
            "{}, {} without noise: {}/{} runs complete; worst final |p| {} m{rel}, worst final V {}, arrival within {ARRIVE_TOL:e} m by {} s, peak |q| {} rad/s; inputs within the box at every instant: {}.",
            c.label, c.kind.name(), c.completed, c.n, g(c.max_final_p), g(c.max_final_v), opt(c.max_t_reach), g(c.max_peak_q), box_verdict(c)
        ));
    }
    for c in goal_conditions(cs) {
        f.push(format!(
            "Goal, {}, {}: inputs within the box at every step on every start: {}; the final-error ball holding on {}% of starts is {} m (final |p|), {} m (largest |p| over the last {TAIL_S} s).",
            c.label, c.kind.name(), box_verdict(c), BALL_FRACTION * 100.0, g(c.ball_final_p), g(c.ball_tail_p)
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
            "{}, {}: median final |p| {} m, worst {} m, largest |p| in the last {TAIL_S} s {} m; {}/{} runs stay within {ARRIVE_TOL:e} m to the end (median arrival {} s); median final V {}; peak |q| up to {} rad/s, |r| up to {} rad/s; {} of {} instants outside the box{stop}.",
            c.label, c.kind.name(), g(c.median_final_p), g(c.max_final_p), g(c.max_tail_p), c.settled, c.n, opt(c.median_t_reach), g(c.median_final_v), g(c.max_peak_q), g(c.max_peak_r), c.outside_steps, c.instants
        ));
    }
    for c in cs.iter().filter(|c| {
        c.group == Group::Noise && matches!(c.kind, Kind::Saturated | Kind::SaturatedTerminal)
    }) {
        let term = if c.kind == Kind::SaturatedTerminal {
            format!(
                "; the terminal region declared the target reached in {} of {} runs (by {} s at the latest)",
                c.declared,
                c.n,
                opt(c.max_declared_at)
            )
        } else {
            String::new()
        };
        f.push(format!(
            "Near the target, {}, {}: over the last {TAIL_S} s the applied q changes sign {} times per second and r~ {} times (medians over runs), the input sits on a corner of the box (|q| = q_max and |r| = r_max) {}% of the time on average; the hold check scaled {} and stopped {} instants and the stall repair acted on {} (all runs together){term}.",
            c.label, c.kind.name(), g(c.median_q_flips), g(c.median_r_flips), g(100.0 * c.mean_corner), c.hold_scaled, c.hold_stopped, c.hold_repaired
        ));
    }
    for c in cs.iter().filter(|c| c.group == Group::Delay) {
        let conv = if c.max_final_p <= ARRIVE_TOL && c.max_final_v > 1e-3 {
            "the position error ends small but V of the true state does not (the angles have not converged)"
        } else if c.max_final_p <= ARRIVE_TOL {
            "the vehicle still converges"
        } else {
            "the vehicle does not converge to within the tolerance in every run"
        };
        f.push(format!(
            "{}, {}: {conv}: worst final |p| {} m, worst final V {}, {} of {} runs never reach {ARRIVE_TOL:e} m, peak |q| {} rad/s, peak |r| {} rad/s; {} of {} instants outside the box{}.",
            c.label,
            c.kind.name(),
            g(c.max_final_p),
            g(c.max_final_v),
            c.never_reached,
            c.n,
            g(c.max_peak_q),
            g(c.max_peak_r),
            c.outside_steps,
            c.instants,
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

fn row(cells: &[String]) -> String {
    let mut s = String::from("<tr>");
    for c in cells {
        let _ = write!(s, "<td>{}</td>", esc(c));
    }
    s.push_str("</tr>\n");
    s
}

fn head(cells: &[&str]) -> String {
    let mut s = String::from("<table><tr>");
    for c in cells {
        let _ = write!(s, "<th>{}</th>", esc(c));
    }
    s.push_str("</tr>\n");
    s
}

fn goal_table(cs: &[Condition]) -> String {
    let mut s = head(&[
        "sensing",
        "variant",
        "starts",
        "completed",
        "inputs within the box at every step on every start",
        "95% ball, final |p| [m]",
        "95% ball, |p| over the last 5 s [m]",
    ]);
    for c in goal_conditions(cs) {
        s.push_str(&row(&[
            c.label.clone(),
            c.kind.name().into(),
            c.n.to_string(),
            c.completed.to_string(),
            box_verdict(c),
            g(c.ball_final_p),
            g(c.ball_tail_p),
        ]));
    }
    s.push_str("</table>\n");
    s
}

fn variants_table(cs: &[Condition]) -> String {
    let mut s = head(&[
        "condition",
        "variant",
        "runs",
        "completed",
        "integrator failed",
        "other stops",
        "runs outside the box",
        "instants outside",
        "median |p(T)| [m]",
        "95% |p(T)| [m]",
        "95% tail |p| [m]",
        "settled within 1e-2",
        "median arrival [s]",
        "latest settling [s]",
        "median V(T)",
        "max V(T)",
        "max |q| [rad/s]",
    ]);
    for c in cs.iter().filter(|c| c.group != Group::Continuous) {
        s.push_str(&row(&[
            c.label.clone(),
            c.kind.name().into(),
            c.n.to_string(),
            c.completed.to_string(),
            c.sim_failed.to_string(),
            (c.singular + c.other_errors).to_string(),
            c.outside_runs.to_string(),
            c.outside_steps.to_string(),
            g(c.median_final_p),
            g(c.ball_final_p),
            g(c.ball_tail_p),
            c.settled.to_string(),
            opt(c.median_t_reach),
            opt(c.max_t_settle),
            g(c.median_final_v),
            g(c.max_final_v),
            g(c.max_peak_q),
        ]));
    }
    s.push_str("</table>\n");
    s
}

fn near_target_table(cs: &[Condition]) -> String {
    let mut s = head(&[
        "condition",
        "variant",
        "q sign changes /s (median)",
        "r~ sign changes /s (median)",
        "on a corner (mean)",
        "hold scaled",
        "hold stopped",
        "stall repair",
        "terminal declared",
        "95% |p(T)| [m]",
        "median V(T)",
    ]);
    for c in cs.iter().filter(|c| c.group == Group::Noise) {
        s.push_str(&row(&[
            c.label.clone(),
            c.kind.name().into(),
            g(c.median_q_flips),
            g(c.median_r_flips),
            format!("{}%", g(100.0 * c.mean_corner)),
            c.hold_scaled.to_string(),
            c.hold_stopped.to_string(),
            c.hold_repaired.to_string(),
            if c.kind == Kind::SaturatedTerminal {
                format!("{} of {}", c.declared, c.n)
            } else {
                "-".into()
            },
            g(c.ball_final_p),
            g(c.median_final_v),
        ]));
    }
    s.push_str("</table>\n");
    s
}

fn table(cs: &[Condition]) -> String {
    let mut s = head(&[
        "condition",
        "variant",
        "runs",
        "completed",
        "singular axis",
        "other errors",
        "integrator failed",
        "median |p(T)| [m]",
        "max |p(T)| [m]",
        "max V(T)",
        "never |p|<=1e-2",
        "latest arrival [s]",
        "settled",
        "max |p| last 5 s [m]",
        "max |q| [rad/s]",
        "max |r| [rad/s]",
    ]);
    for c in cs {
        s.push_str(&row(&[
            c.label.clone(),
            c.kind.name().into(),
            c.n.to_string(),
            c.completed.to_string(),
            c.singular.to_string(),
            c.other_errors.to_string(),
            c.sim_failed.to_string(),
            g(c.median_final_p),
            g(c.max_final_p),
            g(c.max_final_v),
            c.never_reached.to_string(),
            opt(c.max_t_reach),
            c.settled.to_string(),
            g(c.max_tail_p),
            g(c.max_peak_q),
            g(c.max_peak_r),
        ]));
    }
    s.push_str("</table>\n");
    s
}

/// What to look for in each figure (by file stem).
fn caption(name: &str, title: &str) -> String {
    let look = match name {
        "zoh_lyapunov" => "look for the sample rate at which the sampled-data V(t) leaves the continuous-time curve",
        "noise_final_error" => "look for the final error against the |p| = sigma line, variant by variant",
        "noise_ball" => "look for the variant whose ball stays closest to the |p| = sigma line",
        "delay_lyapunov" => "look for the delay at which V(t) stops decreasing, variant by variant",
        "near_target_inputs" => "look for q and r~ jumping between the box limits from sample to sample (chattering) without the terminal region, and the held zero input with it",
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
        "<p>Plant: the Cartesian model eq:cart_3d_sys with psi' = r_tilde (r = r_tilde cos theta), target at the origin, gains (k1..k5) = {GAINS:?}, initial conditions Theta_i(0) = {PAPER_ICS:.4?} (spherical), {} s. Every sampled run goes through the one runner, nh3d_loop::run with Timing::Sampled(Sensing) on Plant::Cartesian (Dormand-Prince 5(4), rtol 1e-9, atol 1e-12, the input held between control instants); continuous reference: the spherical closed loop of the nominal law, nh3d_loop::run (Method::AutoRadau5). Variants (nh3d_certify::Controller, as <code>nh3d simulate --variant V --rate R</code> builds them with Variant::for_sampled_data): nominal; saturated (the CLF-QP filter, Variant::saturated(BOX, None), held |r~| &lt;= r_max and the hold check); clipped (the nominal inputs clamped to the box); saturated+terminal (the saturated variant inside the opt-in terminal region nh3d_certify::TerminalRegion::for_noise(sigma_pos): declare after 10 consecutive measured ranges below 3 sigma_pos and hold still, release after 10 above 6 sigma_pos). The box: Bounds::DEFAULT, v in [{}, {}] m/s, |q| &lt;= {} rad/s, |r~ cos theta| &lt;= {} rad/s (the default certified box, and the [limits] of examples/select/park_auv.toml); every variant's applied input is checked against it at every control instant at the true pitch (excess &gt; INPUT_TOL = 1e-9). Noise: nh3d_loop::Sensing, independent Gaussian errors on the measured x, y, z (sigma_pos) and psi, theta (sigma_ang), seeds {}..{} (ChaCha8), the same stream for every variant at a given seed; V is always evaluated on the true state. Delay: the command computed at t_k is applied at t_(k+d); before the first command arrives the actuators hold zero. The {}% ball is the nearest-rank {}-quantile over the starts (initial conditions x seeds); a run that did not complete counts as outside every ball. A run stops when the controller returns a typed error (reported below). These are findings, not pass/fail criteria.</p>",
        nh3d_report::num(cfg.t_end),
        BOX.v_min(), BOX.v_max(), BOX.q_max(), BOX.r_max(),
        cfg.seeds.first().copied().unwrap_or(0),
        cfg.seeds.last().copied().unwrap_or(0),
        BALL_FRACTION * 100.0,
        BALL_FRACTION,
    );
    let mut ev = String::from("<ul>\n");
    for f in findings {
        let _ = writeln!(ev, "<li>{}</li>", esc(f));
    }
    ev.push_str("</ul>\n<p>Reproduce: <code>cargo run --release -p nh3d-robustness</code>; data: <a href=\"runs.csv\">runs.csv</a> (per run), <a href=\"summary.csv\">summary.csv</a> (per condition and variant).</p>\n");
    let goal = format!(
        "<p>At {} Hz with 1 cm / 10 mrad and 1 mm / 1 mrad noise, {} starts per variant ({} initial conditions x {} seeds): whether every applied input stayed in the box, and the final-error ball that holds on at least {}% of the starts. The box is the certified default, the [limits] of examples/select/park_auv.toml; the starts are the paper's three initial conditions at 1 m, not that configuration's region (nh3d select evaluates the region). Command: <code>cargo run --release -p nh3d-robustness</code>.</p>\n{}",
        cfg.noise_rate,
        cfg.ics.len() * cfg.seeds.len(),
        cfg.ics.len(),
        cfg.seeds.len(),
        BALL_FRACTION * 100.0,
        goal_table(cs)
    );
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
        heading: "Robustness study: nominal, saturated and clipped under sampling, noise and delay"
            .into(),
        verdict: format!(
            "{completed} of {total} runs complete over {} conditions and variants (sampled-data rates, measurement noise, input delay); findings, not pass/fail criteria",
            cs.len()
        ),
        verdict_ok: true,
        lead_html: String::new(),
        key_figures,
        evidence: vec![
            nh3d_report::Section::new("goal", "Goal figures", goal),
            nh3d_report::Section::new("findings", "Findings", ev),
            nh3d_report::Section::new(
                "variants",
                "Variants side by side",
                variants_table(cs),
            ),
            nh3d_report::Section::new(
                "near-target",
                "Near the target (last 5 s)",
                near_target_table(cs),
            ),
        ],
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
    for fig in figures(cfg, runs, &cs) {
        plot::render(&mut set, &fig)?;
        figs.push((fig.name.clone(), fig.title.clone()));
    }
    let fs_ = findings(cfg, &cs);
    set.write("report.html", html(cfg, &cs, &fs_, &figs)?.as_bytes())
        .map_err(|e| e.to_string())?;
    set.commit().map_err(|e| e.to_string())?;
    Ok(fs_)
}
