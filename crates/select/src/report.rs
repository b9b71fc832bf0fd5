//! Aggregation per candidate, ranking, recommendation, tables and the Pareto plot.

use core::fmt::Write as _;

use nh3d_certify::{rate_c, Variant};
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::{Candidate, Limits, Requirements, SelectConfig, SensingSpec};
use crate::eval::{bounds_arg, ultimate_met, Requirement, Trajectory};
use crate::search::SearchResult;
use crate::SelectError;
use nh3d_report::num;

/// The worst start for one failed requirement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorstCase {
    /// Start index.
    pub index: usize,
    /// Initial spherical state `[rho, delta, gamma, zeta, theta]`.
    pub ic: [f64; 5],
    /// The measured value (settle time, relative input excess, margin; NaN
    /// serialised as null).
    pub value: Option<f64>,
    /// What happened.
    pub detail: String,
    /// `nh3d simulate ...` that replays it.
    pub replay: String,
}

/// One requirement a candidate failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RequirementFailure {
    /// The requirement.
    pub requirement: Requirement,
    /// Starts that failed it.
    pub starts: usize,
    /// The worst of them.
    pub worst: WorstCase,
}

/// Per-candidate statistics over the scenario set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateResult {
    /// Rank (1 = best), set by [`rank`].
    pub rank: usize,
    /// Name.
    pub name: String,
    /// `"nominal"`, `"saturated"` or `"clipped"`.
    pub kind: String,
    /// Parameters.
    pub description: String,
    /// The terminal region it is wrapped in (`TerminalRegion::describe`);
    /// `None`: none.
    #[serde(default)]
    pub terminal: Option<String>,
    /// With a terminal region: starts on which it declared the target
    /// reached at least once.
    #[serde(default)]
    pub terminal_declared: Option<usize>,
    /// Gains of the (underlying) nominal law.
    pub gains: [f64; 5],
    /// Proved decay rate `c = min{k1, k1 k2, k1 k3, k4, k5}` of the nominal law.
    pub rate_c: f64,
    /// Meets the requirements on at least `min_fraction` of the starts.
    pub qualifies: bool,
    /// Starts meeting every requirement.
    pub passed: usize,
    /// Starts.
    pub total: usize,
    /// `passed / total`.
    pub fraction: f64,
    /// Starts that reached `V <= eps` (at any time before `t_end`).
    pub settled: usize,
    /// Largest settle time; `None` if some start did not settle before `t_end`.
    pub worst_settle: Option<f64>,
    /// Largest settle time among the starts that settled.
    pub worst_settle_reached: Option<f64>,
    /// Median settle time over all starts (unsettled count as infinite;
    /// `None` if the median is one of them).
    pub median_settle: Option<f64>,
    /// Smallest and largest surge speed `v`.
    pub v_range: [f64; 2],
    /// Peak `|q|`.
    pub peak_q: f64,
    /// Peak `|r~ cos theta|`.
    pub peak_r: f64,
    /// Peak input relative to the limits: the largest of `v / v_max`,
    /// `v / v_min` (if `v_min < 0`), `|q| / q_max`, `|r| / r_max` (1 = at a limit).
    pub peak_usage: f64,
    /// Largest relative input excess over the limits (`<= 0`: inside).
    pub max_excess: f64,
    /// Step ends with an input outside the limits (all starts).
    pub bound_violations: u64,
    /// Starts with at least one.
    pub starts_with_violations: usize,
    /// Largest relative `V` increase between step ends (`<= 0`: monotone).
    pub worst_v_increase: f64,
    /// Smallest `pi/2 - max |zeta|` (radians).
    pub min_singular_margin: f64,
    /// Trajectories that failed to integrate.
    pub integration_failures: usize,
    /// Starts meeting the ultimate bound (`None`: no ultimate bound set).
    #[serde(default)]
    pub ultimate_passed: Option<usize>,
    /// The ball that holds on at least 95% of the starts: the 95th
    /// percentile (nearest rank, `ceil(0.95 n)`-th smallest) of the
    /// per-start largest `|p|` (m) of the true state over the last
    /// `ultimate_window` s; a start whose run did not reach the horizon
    /// counts as unbounded, and `None` means the rank falls on one (or no
    /// ultimate bound is set).
    #[serde(default)]
    pub tail_p95: Option<f64>,
    /// The median per-start tail `|p|` (m, nearest rank: the ball that
    /// holds on half of the starts); `None` as for `tail_p95`.
    #[serde(default)]
    pub tail_median: Option<f64>,
    /// The largest per-start tail `|p|` (m); `None` when some start has
    /// none (a failed run) or no ultimate bound is set.
    #[serde(default)]
    pub tail_worst: Option<f64>,
    /// Field evaluations (all starts).
    pub field_evals: u64,
    /// Not dominated in (worst settle time, peak usage).
    pub pareto: bool,
    /// The requirements failed, with the worst start for each.
    pub failures: Vec<RequirementFailure>,
}

/// The selection result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ranking {
    /// Starts.
    pub samples: usize,
    /// Seed.
    pub seed: u64,
    /// Limits.
    pub limits: Limits,
    /// Requirements.
    pub requirements: Requirements,
    /// Integration horizon.
    pub t_end: f64,
    /// Control rate (Hz) of the sampled-data loop the bounded candidates
    /// (saturated, clipped) were evaluated in (input held between samples);
    /// `None`: continuous time. The nominal candidates always run in
    /// continuous time.
    #[serde(default)]
    pub control_rate: Option<f64>,
    /// The sensing every candidate was evaluated with (`[sensing]`; `None`:
    /// exact state feedback).
    #[serde(default)]
    pub sensing: Option<SensingSpec>,
    /// Candidates, best first.
    pub candidates: Vec<CandidateResult>,
    /// The recommendation.
    pub recommendation: Recommendation,
}

/// The recommendation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recommendation {
    /// The winner (`None`: no candidate qualifies).
    pub winner: Option<String>,
    /// Why it won, and why each other candidate lost (with replays).
    pub text: String,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn fmt_ic(ic: &[f64; 5]) -> String {
    format!("sph:{},{},{},{},{}", ic[0], ic[1], ic[2], ic[3], ic[4])
}

/// `nh3d simulate` command replaying `ic` with candidate `cand` (bounded
/// candidates with `--rate` when they were evaluated as a sampled loop).
fn replay(
    cand: &Candidate,
    ic: &[f64; 5],
    t_end: f64,
    control_rate: Option<f64>,
    sensing: Option<nh3d_loop::Sensing>,
) -> String {
    let g = &cand.gains;
    let mut s = format!(
        "nh3d simulate --ic {} --gains {},{},{},{},{} --t-end {}",
        fmt_ic(ic),
        g.k1,
        g.k2,
        g.k3,
        g.k4,
        g.k5,
        t_end
    );
    match &cand.variant {
        Variant::Nominal => {}
        Variant::Clipped { bounds } => {
            let _ = write!(s, " --variant clipped --bounds {}", bounds_arg(bounds));
        }
        Variant::Saturated { bounds, config } => {
            // `nh3d simulate` adds a range-rate cap by default: name it.
            let _ = write!(
                s,
                " --variant saturated --bounds {} --alpha {} --hard-beta {} --range-rate {}",
                bounds_arg(bounds),
                config.alpha(),
                config
                    .hard_beta()
                    .map_or_else(|| "none".to_owned(), |b| b.to_string()),
                config
                    .range_rate()
                    .map_or_else(|| "none".to_owned(), |l| l.to_string())
            );
            let d = nh3d_certify::FilterConfig::DEFAULT;
            if config.kappa() != d.kappa() || config.h() != d.h() {
                let _ = write!(
                    s,
                    "  # note: kappa {} / H {:?} are not options of nh3d simulate",
                    config.kappa(),
                    config.h()
                );
            }
        }
    }
    if let Some(t) = &cand.terminal {
        let _ = write!(
            s,
            "  # note: the terminal region ({}) is not an option of nh3d simulate: this replays the candidate without it",
            t.describe()
        );
    }
    // Before any trailing `# note`: the loop options after the variant's.
    let at = s.find("  # note").unwrap_or(s.len());
    if let Some(sn) = sensing {
        // Every candidate ran sampled on the Cartesian plant with this
        // start's noise stream (`SensingSpec::for_start`).
        // Only the options simulate takes for this sensing: it refuses
        // `--seed` without noise.
        let mut opts = format!(" --plant cartesian --rate {}", sn.rate);
        if !sn.noise.is_none() {
            let _ = write!(
                opts,
                " --noise pos={},ang={} --seed {}",
                sn.noise.pos, sn.noise.ang, sn.seed
            );
        }
        if sn.delay > 0 {
            let _ = write!(opts, " --delay {}", sn.delay);
        }
        s.insert_str(at, &opts);
    } else if let (Some(hz), false) = (control_rate, matches!(cand.variant, Variant::Nominal)) {
        s.insert_str(at, &format!(" --rate {hz}"));
    }
    s
}

fn usage(l: &Limits, t: &Trajectory) -> f64 {
    let mut u = (t.v_range[1] / l.v_max)
        .max(t.peak_q / l.q_max)
        .max(t.peak_r / l.r_max);
    if l.v_min < 0.0 {
        u = u.max(t.v_range[0] / l.v_min);
    } else if t.v_range[0] < 0.0 {
        // Reversing with v_min = 0: relative to the speed range.
        u = u.max(1.0 + (-t.v_range[0]) / l.v_max);
    }
    u
}

/// Aggregates the trajectories of one candidate (in start order).
#[must_use]
pub fn aggregate(cfg: &SelectConfig, cand: &Candidate, trajs: &[Trajectory]) -> CandidateResult {
    let l = &cfg.limits;
    let total = trajs.len();
    let passed = trajs.iter().filter(|t| t.failed.is_empty()).count();
    let fraction = passed as f64 / total.max(1) as f64;
    let mut settles: Vec<f64> = trajs
        .iter()
        .map(|t| t.settle.unwrap_or(f64::INFINITY))
        .collect();
    settles.sort_by(f64::total_cmp);
    let settled = settles.iter().filter(|x| x.is_finite()).count();
    let worst_settle = settles.last().copied().and_then(finite);
    let worst_settle_reached = settles.iter().rev().copied().find(|x| x.is_finite());
    let median_settle = if total == 0 {
        None
    } else if total % 2 == 1 {
        finite(settles[total / 2])
    } else {
        finite(0.5 * (settles[total / 2 - 1] + settles[total / 2]))
    };
    let fold =
        |f: &dyn Fn(&Trajectory) -> f64| trajs.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
    let v_range = [
        trajs
            .iter()
            .map(|t| t.v_range[0])
            .fold(f64::INFINITY, f64::min),
        fold(&|t| t.v_range[1]),
    ];
    let g = cand.gains;
    let gains = [g.k1, g.k2, g.k3, g.k4, g.k5];
    let mut failures = Vec::new();
    for req in Requirement::ALL {
        let failing: Vec<&Trajectory> = trajs.iter().filter(|t| t.failed.contains(&req)).collect();
        if failing.is_empty() {
            continue;
        }
        let key = |t: &Trajectory| -> f64 {
            match req {
                Requirement::Integration => -(t.index as f64),
                Requirement::SettleTime => t.settle.unwrap_or(f64::INFINITY),
                Requirement::InputLimits => t.max_excess,
                Requirement::SingularMargin => -t.singular_margin,
                Requirement::UltimateBound => t.tail_max_p.unwrap_or(f64::INFINITY),
            }
        };
        // Worst first; ties by index (deterministic).
        let w = failing
            .iter()
            .copied()
            .reduce(|a, b| if key(b) > key(a) { b } else { a })
            .unwrap_or(failing[0]);
        let (value, detail) = match req {
            Requirement::Integration => {
                let (r, m) = w.failure.clone().unwrap_or_default();
                (None, format!("{r}: {m}"))
            }
            Requirement::SettleTime => (
                w.settle,
                match w.settle {
                    Some(t) => format!(
                        "V <= {} reached at t = {} s > {} s",
                        cfg.requirements.eps,
                        nh3d_report::num(t),
                        cfg.requirements.settle_time
                    ),
                    None => format!(
                        "V <= {} not reached (V(0) = {}, stopped at t = {} s)",
                        cfg.requirements.eps,
                        nh3d_report::num(w.v0),
                        nh3d_report::num(w.t_final)
                    ),
                },
            ),
            Requirement::InputLimits => (
                finite(w.max_excess),
                format!(
                    "v in [{}, {}], peak |q| {}, peak |r| {} against v in [{}, {}], q {}, r {} ({} step ends outside)",
                    nh3d_report::num(w.v_range[0]), nh3d_report::num(w.v_range[1]), nh3d_report::num(w.peak_q), nh3d_report::num(w.peak_r), l.v_min, l.v_max, l.q_max, l.r_max, w.bound_violations
                ),
            ),
            Requirement::SingularMargin => (
                Some(w.singular_margin),
                format!(
                    "pi/2 - max|zeta| = {} rad < {} rad",
                    nh3d_report::num(w.singular_margin),
                    cfg.requirements.min_singular_margin.unwrap_or(0.0)
                ),
            ),
            Requirement::UltimateBound => {
                let u = cfg.requirements.ultimate();
                let (r, win) = u.map_or((f64::NAN, f64::NAN), |u| (u.radius, u.window));
                (
                    w.tail_max_p,
                    match w.tail_max_p {
                        Some(p) => format!(
                            "max |p| over the last {} s = {} m > {} m",
                            num(win),
                            num(p),
                            r
                        ),
                        None => format!(
                            "the run did not reach the horizon (stopped at t = {} s, |p| = {} m there)",
                            num(w.t_final),
                            num(w.final_p)
                        ),
                    },
                )
            }
        };
        failures.push(RequirementFailure {
            requirement: req,
            starts: failing.len(),
            worst: WorstCase {
                index: w.index,
                ic: w.ic,
                value,
                detail,
                replay: replay(
                    cand,
                    &w.ic,
                    cfg.t_end(),
                    cfg.sim.control_rate.hz(),
                    cfg.sensing.map(|sn| sn.for_start(w.index)),
                ),
            },
        });
    }
    let ultimate = cfg.requirements.ultimate();
    let tails: Vec<f64> = trajs
        .iter()
        .map(|t| t.tail_max_p.unwrap_or(f64::INFINITY))
        .collect();
    let (ultimate_passed, tail_p95, tail_median, tail_worst) = match ultimate {
        Some(u) => (
            Some(
                trajs
                    .iter()
                    .filter(|t| ultimate_met(t.tail_max_p, &u))
                    .count(),
            ),
            nearest_rank(&tails, 0.95).and_then(finite),
            nearest_rank(&tails, 0.5).and_then(finite),
            finite(tails.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
        ),
        None => (None, None, None, None),
    };
    CandidateResult {
        rank: 0,
        name: cand.name.clone(),
        kind: cand.kind().to_owned(),
        description: cand.describe(),
        terminal: cand.terminal.map(|t| t.describe()),
        terminal_declared: cand.terminal.map(|_| {
            trajs
                .iter()
                .filter(|t| t.terminal.is_some_and(|r| r.declarations > 0))
                .count()
        }),
        gains,
        rate_c: rate_c(&gains),
        qualifies: fraction >= cfg.requirements.min_fraction,
        passed,
        total,
        fraction,
        settled,
        worst_settle,
        worst_settle_reached,
        median_settle,
        v_range,
        peak_q: fold(&|t| t.peak_q),
        peak_r: fold(&|t| t.peak_r),
        peak_usage: fold(&|t| usage(l, t)),
        max_excess: fold(&|t| t.max_excess),
        bound_violations: trajs.iter().map(|t| t.bound_violations).sum(),
        starts_with_violations: trajs.iter().filter(|t| t.bound_violations > 0).count(),
        worst_v_increase: fold(&|t| t.max_v_increase),
        min_singular_margin: trajs
            .iter()
            .map(|t| t.singular_margin)
            .fold(f64::INFINITY, f64::min),
        integration_failures: trajs.iter().filter(|t| t.failure.is_some()).count(),
        ultimate_passed,
        tail_p95,
        tail_median,
        tail_worst,
        field_evals: trajs.iter().map(|t| t.field_evals).sum(),
        pareto: false,
        failures,
    }
}

/// The `q`-quantile of `values` by nearest rank: the `ceil(q n)`-th
/// smallest (the least value that at least a fraction `q` of them do not
/// exceed); `None` for no values.
#[must_use]
pub fn nearest_rank(values: &[f64], q: f64) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len().max(1));
    v.get(k - 1).copied()
}

fn settle_key(r: &CandidateResult) -> f64 {
    r.worst_settle.unwrap_or(f64::INFINITY)
}

/// Sorts best first and sets `rank` and `pareto`: qualifying candidates
/// first, then by fraction of starts meeting every requirement
/// (descending), the 95% ultimate ball `tail_p95` (when an ultimate bound
/// is set: what the vehicle holds once there), worst settle time, peak
/// input usage, median settle time (ascending), name.
pub fn rank(results: &mut [CandidateResult]) {
    let nan_last = |x: f64| if x.is_nan() { f64::INFINITY } else { x };
    let ball = |r: &CandidateResult| r.tail_p95.unwrap_or(f64::INFINITY);
    results.sort_by(|a, b| {
        b.qualifies
            .cmp(&a.qualifies)
            .then(b.fraction.total_cmp(&a.fraction))
            .then(ball(a).total_cmp(&ball(b)))
            .then(settle_key(a).total_cmp(&settle_key(b)))
            .then(nan_last(a.peak_usage).total_cmp(&nan_last(b.peak_usage)))
            .then(
                a.median_settle
                    .unwrap_or(f64::INFINITY)
                    .total_cmp(&b.median_settle.unwrap_or(f64::INFINITY)),
            )
            .then(a.name.cmp(&b.name))
    });
    let pts: Vec<(f64, f64)> = results
        .iter()
        .map(|r| (settle_key(r), nan_last(r.peak_usage)))
        .collect();
    for (i, r) in results.iter_mut().enumerate() {
        r.rank = i + 1;
        let (x, y) = pts[i];
        r.pareto = !pts
            .iter()
            .enumerate()
            .any(|(j, &(a, b))| j != i && a <= x && b <= y && (a < x || b < y));
    }
}

/// The kind column: `"saturated + terminal"` with a terminal region
/// (as `Candidate::label`).
fn kind_label(r: &CandidateResult) -> String {
    match r.terminal {
        Some(_) => format!("{} + terminal", r.kind),
        None => r.kind.clone(),
    }
}

/// What a terminal region keeps and gives up (one line of the
/// recommendation, when some candidate has one; `nh3d_certify::Terminal`).
fn terminal_text(results: &[CandidateResult]) -> Option<String> {
    let with: Vec<String> = results
        .iter()
        .filter_map(|r| {
            Some(format!(
                "{}: {}, declared on {}/{} starts",
                r.name,
                r.terminal.as_ref()?,
                r.terminal_declared.unwrap_or(0),
                r.total
            ))
        })
        .collect();
    (!with.is_empty()).then(|| {
        format!(
            "Terminal region ({}). It keeps the inputs in the box (u = 0 while held, the wrapped controller's box otherwise) and ultimate boundedness to about the entry ball (the driftless kinematics freeze the true pose at the declaration); it gives up asymptotic convergence to the exact target pose: V of the true state stays frozen at its value at the declaration, so V <= eps holds only if it already did then.",
            with.join("; ")
        )
    })
}

/// A radius in metres, or why there is none.
fn fmt_ball(x: Option<f64>) -> String {
    x.map_or_else(
        || "unbounded (a run that did not reach the horizon)".to_owned(),
        |p| format!("{} m", nh3d_report::num(p)),
    )
}

/// The ultimate-bound figures of the winner for its lead line (empty
/// without an ultimate bound).
fn ultimate_clause(w: &CandidateResult) -> String {
    match w.ultimate_passed {
        Some(k) => format!(
            " Ultimate bound met on {k}/{} starts; |p| stays within {} on 95% of the starts (worst {}).",
            w.total,
            fmt_ball(w.tail_p95),
            fmt_ball(w.tail_worst)
        ),
        None => String::new(),
    }
}

/// The sensing the evaluation assumed.
fn sensing_text(sensing: Option<&SensingSpec>) -> String {
    sensing.map_or_else(
        || "exact state feedback (no [sensing] table)".to_owned(),
        |sn| {
            format!(
                "{}; every candidate, the nominal law too, sampled at that rate on the Cartesian plant, the checks on the true state",
                sn.describe()
            )
        },
    )
}

fn fmt_opt(x: Option<f64>) -> String {
    x.map_or_else(
        || "not reached".to_owned(),
        |t| format!("{} s", nh3d_report::num(t)),
    )
}

/// The recommendation: the best-ranked qualifying candidate, why it won,
/// and for every other candidate which requirement it failed (worst start
/// and its replay) or why it ranked lower.
#[must_use]
pub fn recommend(cfg: &SelectConfig, results: &[CandidateResult]) -> Recommendation {
    let q = &cfg.requirements;
    let mut text = String::new();
    let winner = results.first().filter(|r| r.qualifies);
    let assumed = format!(" Assumed sensing: {}.", sensing_text(cfg.sensing.as_ref()));
    match winner {
        Some(w) => {
            let _ = writeln!(
                text,
                "Recommended: {} ({}). It meets every requirement on {}/{} starts (required fraction {}): V <= {} by {} s (worst {}, median {}), inputs within the limits (peak usage {} of the limits), worst relative V increase {}, closest approach to the singular set {} rad.",
                w.name, w.description, w.passed, w.total, q.min_fraction, q.eps, q.settle_time,
                fmt_opt(w.worst_settle), fmt_opt(w.median_settle), nh3d_report::num(w.peak_usage), nh3d_report::num(w.worst_v_increase), nh3d_report::num(w.min_singular_margin)
            );
            // The lead line (report.html shows it as the verdict's text).
            if text.ends_with('\n') {
                text.pop();
            }
            text.push_str(&ultimate_clause(w));
            text.push_str(&assumed);
            text.push('\n');
            let others_q: Vec<&CandidateResult> =
                results[1..].iter().filter(|r| r.qualifies).collect();
            if !others_q.is_empty() {
                let ball = q.ultimate().is_some();
                let _ = writeln!(
                    text,
                    "It ranks above the other qualifying candidates by (fraction passing, {}worst settle time, peak input usage, median settle time):",
                    if ball { "95% ultimate ball, " } else { "" }
                );
                for o in others_q {
                    let _ = writeln!(
                        text,
                        "- {}: {}/{} pass, {}worst settle {}, peak usage {}, median settle {}",
                        o.name,
                        o.passed,
                        o.total,
                        if ball {
                            format!("95% ball {}, ", fmt_ball(o.tail_p95))
                        } else {
                            String::new()
                        },
                        fmt_opt(o.worst_settle),
                        nh3d_report::num(o.peak_usage),
                        fmt_opt(o.median_settle)
                    );
                }
            }
        }
        None => {
            let _ = writeln!(
                text,
                "No candidate qualifies: none meets every requirement on at least {:.0}% of the {} starts.{assumed}",
                q.min_fraction * 100.0,
                cfg.region.samples
            );
        }
    }
    if let Some(t) = terminal_text(results) {
        let _ = writeln!(text, "{t}");
    }
    if let Some(u) = q.ultimate() {
        let _ = writeln!(
            text,
            "Ultimate bound (|p| of the true state within {} m over the last {} s of the {} s horizon) and input limits, per candidate:",
            u.radius,
            num(u.window),
            num(cfg.t_end())
        );
        for r in results {
            let _ = writeln!(
                text,
                "- {}: within {} m on {}/{} starts; 95% ball {}; median tail {}; worst tail {}; inputs within the limits at every step end on {}/{} starts ({} step ends outside); {} integration failures{}",
                r.name,
                u.radius,
                r.ultimate_passed.unwrap_or(0),
                r.total,
                fmt_ball(r.tail_p95),
                fmt_ball(r.tail_median),
                fmt_ball(r.tail_worst),
                r.total - r.starts_with_violations,
                r.total,
                r.bound_violations,
                r.integration_failures,
                r.terminal_declared.map_or_else(String::new, |k| format!(
                    "; terminal region declared on {k}/{} starts",
                    r.total
                ))
            );
        }
    }
    let with_failures: Vec<&CandidateResult> =
        results.iter().filter(|r| !r.failures.is_empty()).collect();
    if !with_failures.is_empty() {
        let _ = writeln!(text, "Failed requirements:");
    }
    for r in with_failures {
        let _ = writeln!(
            text,
            "- {} ({}/{} starts pass{}):",
            r.name,
            r.passed,
            r.total,
            if r.qualifies {
                ", qualifies"
            } else {
                ", does not qualify"
            }
        );
        for f in &r.failures {
            let _ = writeln!(
                text,
                "  - {} failed on {} starts; worst: start #{} {}: {}\n    replay: {}",
                f.requirement.name(),
                f.starts,
                f.worst.index,
                fmt_ic(&f.worst.ic),
                f.worst.detail,
                f.worst.replay
            );
        }
    }
    Recommendation {
        winner: winner.map(|w| w.name.clone()),
        text,
    }
}

const HEAD: [&str; 14] = [
    "rank",
    "candidate",
    "kind",
    "ok",
    "pass",
    "worst settle [s]",
    "median settle [s]",
    "v range",
    "peak |q|",
    "peak |r|",
    "usage",
    "viol. starts",
    "max dV/V",
    "min margin [rad]",
];

/// Columns added when an ultimate bound is set.
const ULTIMATE_HEAD: [&str; 2] = ["ultimate", "95% ball [m]"];

/// The table's header: [`HEAD`], and [`ULTIMATE_HEAD`] with an ultimate bound.
fn head(rk: &Ranking) -> Vec<&'static str> {
    let mut h = HEAD.to_vec();
    if rk.requirements.ultimate().is_some() {
        h.extend(ULTIMATE_HEAD);
    }
    h
}

fn rows(rk: &Ranking) -> Vec<Vec<String>> {
    let ultimate = rk.requirements.ultimate().is_some();
    rk.candidates
        .iter()
        .map(|r| {
            let mut row = vec![
                format!("{}{}", r.rank, if r.pareto { "*" } else { "" }),
                r.name.clone(),
                kind_label(r),
                if r.qualifies { "yes" } else { "no" }.to_owned(),
                format!("{}/{}", r.passed, r.total),
                r.worst_settle.map_or_else(
                    || format!("> {} ({} unsettled)", num(rk.t_end), r.total - r.settled),
                    num,
                ),
                r.median_settle
                    .map_or_else(|| "not reached".to_owned(), num),
                format!("[{}, {}]", num(r.v_range[0]), num(r.v_range[1])),
                num(r.peak_q),
                num(r.peak_r),
                num(r.peak_usage),
                format!("{}", r.starts_with_violations),
                nh3d_report::sig(r.worst_v_increase, 2),
                num(r.min_singular_margin),
            ];
            if ultimate {
                row.push(format!("{}/{}", r.ultimate_passed.unwrap_or(0), r.total));
                row.push(r.tail_p95.map_or_else(|| "unbounded".to_owned(), num));
            }
            row
        })
        .collect()
}

fn limits_line(rk: &Ranking) -> String {
    let l = &rk.limits;
    let q = &rk.requirements;
    format!(
        "limits: v in [{}, {}] m/s, |q| <= {} rad/s, |r| <= {} rad/s; requirements: V <= {} by {} s{}{}, inputs within limits (tol {}); {} starts, seed {}, horizon {} s\n{}",
        l.v_min, l.v_max, l.q_max, l.r_max, q.eps, q.settle_time,
        q.min_singular_margin.map_or_else(String::new, |m| format!(", singular margin >= {m} rad")),
        q.ultimate().map_or_else(String::new, |u| format!(", |p| <= {} m over the last {} s", u.radius, num(u.window))),
        q.input_tol, rk.samples, rk.seed, rk.t_end, evaluation_line(rk)
    )
}

/// How the candidates were integrated (the bounded ones: sampled or not).
fn evaluation_line(rk: &Ranking) -> String {
    if let Some(sn) = &rk.sensing {
        return format!(
            "evaluation: every candidate as a sampled loop with sensing {}: the controller sees the noisy measurement, its command is delayed and held; the Cartesian plant, every check (inputs as applied, V, |zeta|, |p|) on the true state at every integrator step end; runs go to the horizon",
            sn.describe()
        );
    }
    let bounded = rk.candidates.iter().any(|c| c.kind != "nominal");
    let nominal = rk
        .candidates
        .iter()
        .any(|c| c.kind == "nominal" && c.terminal.is_none());
    let nominal_terminal = rk
        .candidates
        .iter()
        .any(|c| c.kind == "nominal" && c.terminal.is_some());
    let mut parts = Vec::new();
    if bounded {
        parts.push(match rk.control_rate {
            Some(hz) => format!(
                "bounded candidates (saturated, clipped) evaluated as a sampled loop at {hz} Hz (input computed every 1/{hz} s from the sampled state and held; |r~| <= r_max), checked at every integrator step end with the held input"
            ),
            None => "bounded candidates (saturated, clipped) evaluated in continuous time (input recomputed at every integrator stage)".to_owned(),
        });
    }
    if nominal {
        parts.push("nominal candidates in continuous time".to_owned());
    }
    if let (true, Some(hz)) = (nominal_terminal, rk.control_rate) {
        parts.push(format!(
            "nominal candidates with a terminal region as a sampled loop at {hz} Hz"
        ));
    }
    format!("evaluation: {}", parts.join("; "))
}

fn search_text(s: &SearchResult) -> String {
    let mut t = String::new();
    match &s.best {
        Some(b) => {
            let _ = writeln!(
                t,
                "Gain search: best k = ({}, {}, {}, {}, {}), c = {}, input margin {} (min over starts of the relative slack to the limits); paper gains: c = {}, margin {}.",
                b.gains[0], b.gains[1], b.gains[2], b.gains[3], b.gains[4], num(b.c), num(b.margin),
                num(s.paper.c), num(s.paper.margin)
            );
        }
        None => {
            let _ = writeln!(
                t,
                "Gain search: no gains in the searched family keep the nominal law within the limits over the region (c searched in [{}, {}]); {}",
                s.c_range[0], s.c_range[1], s.reason
            );
        }
    }
    t
}

/// The ranked table and recommendation for a terminal (fixed-width columns).
#[must_use]
pub fn render_terminal(rk: &Ranking, search: Option<&SearchResult>) -> String {
    let rows = rows(rk);
    let head_cells = head(rk);
    let mut w: Vec<usize> = head_cells.iter().map(|h| h.len()).collect();
    for r in &rows {
        for (i, c) in r.iter().enumerate() {
            w[i] = w[i].max(c.len());
        }
    }
    let mut out = String::new();
    let _ = writeln!(out, "{}", limits_line(rk));
    let line = |cells: &[String]| -> String {
        cells
            .iter()
            .enumerate()
            .map(|(i, c)| format!("{c:<width$}", width = w[i]))
            .collect::<Vec<_>>()
            .join("  ")
            .trim_end()
            .to_owned()
    };
    let head: Vec<String> = head_cells.iter().map(|s| (*s).to_owned()).collect();
    let _ = writeln!(out, "{}", line(&head));
    let _ = writeln!(
        out,
        "{}",
        "-".repeat(w.iter().sum::<usize>() + 2 * (w.len() - 1))
    );
    for r in &rows {
        let _ = writeln!(out, "{}", line(r));
    }
    let _ = writeln!(
        out,
        "(* = Pareto-optimal in worst settle time vs peak input usage)\n"
    );
    if let Some(s) = search {
        out.push_str(&search_text(s));
        out.push('\n');
    }
    out.push_str(&rk.recommendation.text);
    out
}

/// The ranked table and recommendation as Markdown.
#[must_use]
pub fn render_markdown(rk: &Ranking, search: Option<&SearchResult>) -> String {
    let mut out = String::from("# nh3d select\n\n");
    let _ = writeln!(out, "{}\n", limits_line(rk).replace('\n', "\n\n"));
    let head = head(rk);
    let _ = writeln!(out, "| {} |", head.join(" | "));
    let _ = writeln!(out, "|{}", "---|".repeat(head.len()));
    for r in rows(rk) {
        let _ = writeln!(out, "| {} |", r.join(" | "));
    }
    let _ = writeln!(
        out,
        "\n`*` Pareto-optimal (worst settle time vs peak input usage; see `pareto.svg`).\n"
    );
    out.push_str("## Candidates\n\n");
    for r in &rk.candidates {
        let _ = writeln!(
            out,
            "- **{}**: {} (c = {})",
            r.name,
            r.description,
            num(r.rate_c)
        );
    }
    if let Some(s) = search {
        out.push_str("\n## Gain search\n\n");
        out.push_str(&search_text(s));
    }
    out.push_str("\n## Recommendation\n\n");
    for l in rk.recommendation.text.lines() {
        if l.trim_start().starts_with("replay:") {
            let _ = writeln!(
                out,
                "    `{}`",
                l.trim_start().trim_start_matches("replay: ")
            );
        } else {
            let _ = writeln!(out, "{l}");
        }
    }
    out
}

/// `report.html`: the verdict (the recommendation), the Pareto plot, the
/// evidence index (why each candidate won or lost, with replays; the
/// command to reproduce), then the ranked table and the set-up, in the one
/// report layout (`nh3d_report::Report`).
///
/// # Errors
/// [`nh3d_report::OutputError::Template`] (only if the template were broken).
pub fn render_html(
    rk: &Ranking,
    search: Option<&SearchResult>,
    config: &std::path::Path,
    search_gains: bool,
) -> Result<String, nh3d_report::OutputError> {
    use nh3d_report::{html_escape as esc, Figure, Report, Section};
    let verdict = rk.recommendation.winner.as_ref().map_or_else(
        || "No candidate qualifies".to_owned(),
        |w| format!("Recommended: {w}"),
    );
    let lead = format!(
        "<p>{}</p>",
        esc(rk.recommendation.text.lines().next().unwrap_or(""))
    );
    let mut evidence = String::from("<ul>\n");
    for l in rk.recommendation.text.lines().skip(1) {
        let t = l.trim_start();
        if let Some(cmd) = t.strip_prefix("replay: ") {
            let _ = writeln!(
                evidence,
                "<li class=\"replay\">replay: <code>{}</code></li>",
                esc(cmd)
            );
        } else if !t.is_empty() {
            let _ = writeln!(evidence, "<li>{}</li>", esc(t.trim_start_matches("- ")));
        }
    }
    let _ = writeln!(
        evidence,
        "</ul>\n<p>Reproduce: <code>nh3d select --config {}{}</code>; data: <a href=\"ranking.json\">ranking.json</a>, <a href=\"table.md\">table.md</a>.</p>",
        esc(&config.display().to_string()),
        if search_gains { " --search-gains" } else { "" }
    );
    let mut table = String::from("<table><tr>");
    for h in head(rk) {
        let _ = write!(table, "<th>{}</th>", esc(h));
    }
    table.push_str("</tr>\n");
    for r in rows(rk) {
        table.push_str("<tr>");
        for c in r {
            let _ = write!(table, "<td>{}</td>", esc(&c));
        }
        table.push_str("</tr>\n");
    }
    table.push_str(
        "</table>\n<p>* = Pareto-optimal in worst settle time vs peak input usage.</p>\n<ul>\n",
    );
    for r in &rk.candidates {
        let _ = writeln!(
            table,
            "<li><b>{}</b>: {} (c = {})</li>",
            esc(&r.name),
            esc(&r.description),
            nh3d_report::num(r.rate_c)
        );
    }
    table.push_str("</ul>\n");
    let mut setup = format!("<p>{}</p>\n", esc(&limits_line(rk)).replace('\n', "<br>"));
    if let Some(s) = search {
        let _ = writeln!(setup, "<p>{}</p>", esc(&search_text(s)));
    }
    Report {
        title: "nh3d select".into(),
        heading: "nh3d select: which controller to fly".into(),
        verdict,
        verdict_ok: rk.recommendation.winner.is_some(),
        lead_html: lead,
        key_figures: vec![Figure::new(
            "pareto.svg",
            "peak input against worst settle time per candidate",
            "Peak input / limit against worst settle time: look for green markers at or below the limit line (1) and left of the settle-time line; filled markers are Pareto-optimal, the number is the rank.",
        )],
        evidence: vec![Section::new(
            "evidence",
            "Why: requirements met and failed",
            evidence,
        )],
        details: vec![
            Section::new("ranking", "Ranked table", table),
            Section::new("setup", "Limits, requirements, evaluation", setup),
        ],
    }
    .render()
}

/// Pixel offsets tried, in order, for a point's label (from the marker
/// centre to the label's top-left corner): right, right above, right below,
/// left, then stacked further above and below. The first that overlaps no
/// marker and no label already placed wins.
fn label_offsets(width: i32) -> Vec<(i32, i32)> {
    let mut v = vec![(10, -8), (10, -24), (10, 8), (-width - 10, -8)];
    for k in 2..12 {
        v.push((12, -8 - 16 * k));
        v.push((12, -8 + 16 * k));
    }
    v
}

/// An axis-aligned pixel box `(x0, y0, x1, y1)`.
type PxBox = (i32, i32, i32, i32);

fn overlaps(a: PxBox, b: PxBox) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
}

/// Places one label per marker (pixel centres `at`, label sizes `sizes`)
/// so that no two labels and no label and marker overlap, when any offset
/// of [`label_offsets`] allows; returns each label's top-left corner.
fn place_labels(at: &[(i32, i32)], sizes: &[(i32, i32)], marker_r: i32) -> Vec<(i32, i32)> {
    let mut taken: Vec<PxBox> = at
        .iter()
        .map(|&(x, y)| (x - marker_r, y - marker_r, x + marker_r, y + marker_r))
        .collect();
    let mut out = Vec::with_capacity(at.len());
    for (&(x, y), &(w, h)) in at.iter().zip(sizes) {
        let offsets = label_offsets(w);
        let pick = offsets
            .iter()
            .map(|&(dx, dy)| (x + dx, y + dy))
            .find(|&(lx, ly)| {
                let b = (lx - 1, ly - 1, lx + w + 1, ly + h + 1);
                !taken.iter().any(|&t| overlaps(t, b))
            })
            .unwrap_or((x + offsets[0].0, y + offsets[0].1));
        taken.push((pick.0, pick.1, pick.0 + w, pick.1 + h));
        out.push(pick);
    }
    out
}

/// The Pareto plot (peak input usage against worst settle time) as SVG text.
///
/// Labels are placed clear of each other and of the markers
/// (`place_labels`); a label moved away from its marker gets a leader
/// line. The y axis is logarithmic with power-of-ten ticks.
///
/// # Errors
/// [`SelectError::Plot`].
pub fn write_pareto_svg(rk: &Ranking) -> Result<String, SelectError> {
    use nh3d_report::log_tick;
    nh3d_report::register_fonts();
    let perr = |e: &dyn core::fmt::Display| SelectError::Plot(e.to_string());
    let pts: Vec<(f64, f64, &CandidateResult)> = rk
        .candidates
        .iter()
        .map(|r| {
            let x = r.worst_settle.unwrap_or(rk.t_end);
            let y = if r.peak_usage.is_finite() {
                r.peak_usage.max(1e-3)
            } else {
                1e6
            };
            (x, y, r)
        })
        .collect();
    let ymin = pts.iter().map(|p| p.1).fold(1.0_f64, f64::min) / 2.0;
    let ymax = pts.iter().map(|p| p.1).fold(1.0_f64, f64::max) * 3.0;
    let xmax = rk.t_end.max(rk.requirements.settle_time) * 1.08;
    let font = (nh3d_report::FONT, 13);
    let marker_r = 6;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| perr(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "nh3d select: peak input vs worst settle time",
                (nh3d_report::FONT, 20),
            )
            .margin(15)
            .margin_right(40)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..xmax, (ymin..ymax).log_scale())
            .map_err(|e| perr(&e))?;
        chart
            .configure_mesh()
            .x_desc("worst settle time [s] (not settled: plotted at the horizon)")
            .y_desc("peak input / limit")
            .y_label_formatter(&|v| log_tick(*v))
            .light_line_style(RGBColor(238, 238, 238))
            .x_label_formatter(&|v| nh3d_report::linear_tick(*v, xmax))
            .draw()
            .map_err(|e| perr(&e))?;
        let red = RGBColor(200, 30, 30);
        let green = RGBColor(20, 140, 40);
        let grey = BLACK.mix(0.4);
        let blue = BLUE.mix(0.4);
        chart
            .draw_series(LineSeries::new(vec![(0.0, 1.0), (xmax, 1.0)], grey))
            .map_err(|e| perr(&e))?
            .label("input limit (peak input = limit)")
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], grey.stroke_width(2)));
        let st = rk.requirements.settle_time;
        chart
            .draw_series(LineSeries::new(vec![(st, ymin), (st, ymax)], blue))
            .map_err(|e| perr(&e))?
            .label(format!("settle-time requirement ({} s)", num(st)))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], blue.stroke_width(2)));
        // Marker legend: colour = qualifies, fill = Pareto-optimal.
        for (text, col, filled) in [
            ("qualifies (filled: Pareto-optimal)", green, true),
            ("does not qualify (filled: Pareto-optimal)", red, true),
            ("ring: dominated", BLACK, false),
        ] {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .map_err(|e| perr(&e))?
                .label(text)
                .legend(move |(x, y)| {
                    let style = if filled {
                        col.filled()
                    } else {
                        col.stroke_width(2)
                    };
                    Circle::new((x + 10, y), 5, style)
                });
        }
        for (x, y, r) in &pts {
            let c = if r.qualifies { green } else { red };
            let style = if r.pareto {
                c.filled()
            } else {
                c.stroke_width(2)
            };
            chart
                .draw_series(std::iter::once(Circle::new((*x, *y), marker_r, style)))
                .map_err(|e| perr(&e))?;
        }
        // Labels in pixel space, clear of each other and of the markers.
        let texts: Vec<String> = pts
            .iter()
            .map(|(_, _, r)| format!("{} ({})", r.name, r.rank))
            .collect();
        let at: Vec<(i32, i32)> = pts
            .iter()
            .map(|(x, y, _)| chart.backend_coord(&(*x, *y)))
            .collect();
        let mut sizes = Vec::with_capacity(texts.len());
        for t in &texts {
            let (w, h) = root
                .estimate_text_size(t, &font.into_text_style(&root))
                .map_err(|e| perr(&e))?;
            sizes.push((
                i32::try_from(w).unwrap_or(i32::MAX),
                i32::try_from(h).unwrap_or(i32::MAX),
            ));
        }
        let corners = place_labels(&at, &sizes, marker_r);
        for ((t, &(lx, ly)), (&(mx, my), &(w, h))) in
            texts.iter().zip(&corners).zip(at.iter().zip(&sizes))
        {
            let (dx, dy) = (lx - mx, ly - my);
            if (dx, dy) != (10, -8) {
                // Leader from the marker to the label's nearer side.
                let tx = if dx < 0 { lx + w } else { lx };
                root.draw(&PathElement::new(
                    [(mx, my), (tx, ly + h / 2)],
                    BLACK.mix(0.5).stroke_width(1),
                ))
                .map_err(|e| perr(&e))?;
            }
            root.draw(&Text::new(
                t.clone(),
                (lx, ly),
                font.into_font().color(&BLACK),
            ))
            .map_err(|e| perr(&e))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(font)
            .draw()
            .map_err(|e| perr(&e))?;
        root.present().map_err(|e| perr(&e))?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_never_overlap_even_for_coincident_points() {
        // Five markers on one spot and two close by.
        let at = [
            (100, 100),
            (100, 100),
            (100, 100),
            (100, 100),
            (100, 100),
            (104, 102),
            (300, 300),
        ];
        let sizes = [(120, 14); 7];
        let corners = place_labels(&at, &sizes, 6);
        let boxes: Vec<PxBox> = corners
            .iter()
            .zip(&sizes)
            .map(|(&(x, y), &(w, h))| (x, y, x + w, y + h))
            .collect();
        for i in 0..boxes.len() {
            for j in 0..i {
                assert!(!overlaps(boxes[i], boxes[j]), "{i} and {j}: {boxes:?}");
            }
            for &(mx, my) in &at {
                assert!(
                    !overlaps(boxes[i], (mx - 6, my - 6, mx + 6, my + 6)),
                    "label {i} covers a marker"
                );
            }
        }
        // A lone point keeps the default place right of its marker.
        assert_eq!(corners[6], (310, 292));
    }
}
