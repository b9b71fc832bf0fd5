//! From the records of every sample to the [`Summary`]: counts, per-stratum
//! statistics, worst cases and the listed violations.

use serde::{Deserialize, Serialize};

use super::trajectory::{Envelope, SampleRecord};
use super::{rate_c, VIOLATIONS_LISTED, WORST_N};
use crate::config::Config;
use crate::sampling::{Stratum, STRATA};
use crate::shard::Shard;
use crate::variant::{PathCounts, VariantInfo};

/// What was violated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ViolationKind {
    /// `V(t) > V(0) e^{-2ct} (1 + bound_tol)` (eq. Vdot_bound).
    Bound,
    /// `|zeta(t)| >= pi/2` (barrier).
    Barrier,
    /// The integration failed.
    Failure,
    /// Neither the stop level nor the decay ratio at `t_end` was reached
    /// (bounded variants: `V <= V_CONVERGED` not reached by `t_end`).
    NotConverged,
    /// An input left the box by more than [`INPUT_TOL`](crate::INPUT_TOL) (bounded variants).
    InputBound,
    /// `V` increased between consecutive accepted steps.
    VIncrease,
}

/// One violation, with what is needed to replay it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Violation {
    /// What.
    pub kind: ViolationKind,
    /// Sample index.
    pub index: usize,
    /// Stratum.
    pub stratum: Stratum,
    /// Initial state.
    pub ic: [f64; 5],
    /// Gains.
    pub gains: [f64; 5],
    /// Time of the (first) violation.
    pub t: f64,
    /// Bound ratio at that time (bound), `|zeta|` (barrier), final V ratio (others).
    pub value: f64,
    /// Explanation.
    pub detail: String,
}

/// Statistics of one stratum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StratumStats {
    /// Stratum.
    pub stratum: Stratum,
    /// Samples.
    pub count: usize,
    /// Integration failures.
    pub failures: usize,
    /// Bound violations (`None`: the GES bound does not apply, a bounded variant).
    pub bound_violations: Option<usize>,
    /// Barrier violations.
    pub barrier_violations: usize,
    /// Converged trajectories.
    pub converged: usize,
    /// Trajectories that reached the stop level before `t_end`.
    pub reached_stop: usize,
    /// Trajectories that reached the settle level.
    pub settled: usize,
    /// Median settle time over settled trajectories.
    pub median_settle: Option<f64>,
    /// Max settle time over settled trajectories.
    pub max_settle: Option<f64>,
    /// Max bound ratio (`None` where the GES bound does not apply).
    pub max_bound_ratio: Option<f64>,
    /// Max K estimate (`None` where the GES bound does not apply).
    pub max_k: Option<f64>,
    /// Median `V(t_final)/V(0)`.
    pub median_final_ratio: f64,
    /// Peak `|v|`.
    pub peak_v: f64,
    /// Peak `|q|`.
    pub peak_q: f64,
    /// Peak `|r|`.
    pub peak_r: f64,
    /// Median field evaluations per trajectory.
    pub median_field_evals: u64,
    /// Max field evaluations per trajectory.
    pub max_field_evals: u64,
    /// Trajectories with an input violation.
    #[serde(default)]
    pub input_violations: usize,
    /// Trajectories along which `V` increased.
    #[serde(default)]
    pub v_increases: usize,
    /// Controller paths summed over the stratum.
    #[serde(default)]
    pub paths: PathCounts,
    /// Integration counters summed over the stratum (issue 13 item 2: where
    /// the evaluations go).
    #[serde(default)]
    pub cost: IntegrationCost,
}

/// Integration counters summed over a set of trajectories
/// (`nh3d_sim::Stats`, per trajectory in [`SampleRecord`]). Counts only: no
/// timing, so the same seed gives the same numbers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct IntegrationCost {
    /// Field (plant) evaluations, the Jacobians' included.
    pub field_evals: u64,
    /// Jacobians of the implicit methods (analytic or finite-difference).
    pub jacobian_evals: u64,
    /// LU factorisations of the implicit methods' iteration matrices.
    pub lu_decompositions: u64,
    /// Accepted steps.
    pub accepted_steps: u64,
    /// Rejected steps.
    pub rejected_steps: u64,
}

impl Summary {
    /// Whether no check that applies has a violation (the exit code of
    /// `nh3d certify`): the GES bound where it applies, the barrier, the
    /// input box of a bounded variant, V non-increasing where the
    /// controller sees the true state. Integration failures and
    /// trajectories that did not converge are counted and listed, not
    /// held against the certification (they are not evidence against the
    /// theorem).
    #[must_use]
    pub fn clean(&self) -> bool {
        self.checks
            .iter()
            .filter(|c| c.name != "convergence")
            .all(|c| c.violations.is_none_or(|v| v == 0))
    }

    /// The integration counters per stratum, one text line each (the
    /// stdout summary of `nh3d certify`).
    #[must_use]
    pub fn cost_lines(&self) -> String {
        let mut out = String::from(
            "integration cost per stratum (field evals incl. Jacobians / Jacobians / LU / steps accepted+rejected):\n",
        );
        for st in &self.strata {
            let c = &st.cost;
            out.push_str(&format!(
                "  {:<16} n {:>5}: {} / {} / {} / {}+{} (median {} field evals per trajectory, max {})\n",
                st.stratum.name(),
                st.count,
                c.field_evals,
                c.jacobian_evals,
                c.lu_decompositions,
                c.accepted_steps,
                c.rejected_steps,
                st.median_field_evals,
                st.max_field_evals
            ));
        }
        out
    }
}

impl IntegrationCost {
    /// The sums over `records`.
    #[must_use]
    pub fn of<'r>(records: impl IntoIterator<Item = &'r SampleRecord>) -> IntegrationCost {
        records
            .into_iter()
            .fold(IntegrationCost::default(), |a, r| IntegrationCost {
                field_evals: a.field_evals + r.field_evals,
                jacobian_evals: a.jacobian_evals + r.jacobian_evals,
                lu_decompositions: a.lu_decompositions + r.lu_decompositions,
                accepted_steps: a.accepted_steps + r.accepted_steps,
                rejected_steps: a.rejected_steps + r.rejected_steps,
            })
    }
}

/// Re-integration of the worst bound-ratio cases at a 100x tighter tolerance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ToleranceStudy {
    /// The tighter relative tolerance.
    pub rtol_fine: f64,
    /// `(index, max ratio at rtol, max ratio at rtol_fine)`.
    pub cases: Vec<(usize, f64, f64)>,
    /// Max `|ratio - ratio_fine|` over the cases.
    pub max_abs_diff: f64,
    /// Max `|K - K_fine|`.
    pub max_k_diff: f64,
}

/// Wall-clock measurements of a certification: the only non-deterministic
/// result, kept out of [`Summary`] (and so out of `summary.json` and
/// `report.html`) so that the same configuration gives the same bytes;
/// `nh3d certify` writes it to `timing.json` beside them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Wall time of the Monte Carlo loops (without the tolerance studies),
    /// seconds, summed over the shards (a single run is one shard).
    pub wall_s: f64,
    /// Samples per second of that wall time.
    pub samples_per_s: f64,
    /// Wall time of the tolerance studies, seconds, summed over the shards.
    pub tolerance_study_s: f64,
    /// Most rayon threads of any shard.
    pub threads: usize,
    /// Each shard's own measurements, by shard (one entry, 1/1, for a single run).
    pub shards: Vec<ShardTiming>,
    /// Wall time of combining the shards' partial results, seconds.
    pub merge_s: f64,
}

impl Timing {
    /// The timing of a certification made of `shards`, combined in `merge_s` seconds.
    #[must_use]
    pub fn of_shards(mut shards: Vec<ShardTiming>, merge_s: f64) -> Timing {
        shards.sort_by_key(|s| s.shard);
        let wall_s: f64 = shards.iter().map(|s| s.wall_s).sum();
        let samples: usize = shards.iter().map(|s| s.samples).sum();
        Timing {
            wall_s,
            samples_per_s: samples as f64 / wall_s.max(1e-9),
            tolerance_study_s: shards.iter().map(|s| s.tolerance_study_s).sum(),
            threads: shards.iter().map(|s| s.threads).max().unwrap_or(0),
            shards,
            merge_s,
        }
    }
}

/// Wall-clock measurements of one shard ([`run_shard`](crate::run_shard)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShardTiming {
    /// Which shard.
    pub shard: Shard,
    /// Its samples.
    pub samples: usize,
    /// Wall time of its Monte Carlo loop, seconds.
    pub wall_s: f64,
    /// Wall time of its tolerance study, seconds.
    pub tolerance_study_s: f64,
    /// Rayon threads.
    pub threads: usize,
}

/// One check of the certification and its outcome.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CheckOutcome {
    /// Stable name: `ges-bound`, `input-box`, `v-non-increasing`,
    /// `barrier`, `convergence`.
    pub name: String,
    /// Whether the check applies to the variant certified.
    pub applies: bool,
    /// Trajectories violating it (`None` where it does not apply; for
    /// `convergence`, those that did not converge, failures included).
    pub violations: Option<usize>,
    /// What is checked, or why it does not apply.
    pub statement: String,
}

/// The checks of a certification of the nominal law (`nominal`) or of a
/// bounded variant, with their violation counts.
fn checks(
    cfg: &Config,
    nominal: bool,
    bound: usize,
    input: usize,
    v_increase: usize,
    barrier: usize,
    not_converged: usize,
) -> Vec<CheckOutcome> {
    let check = |name: &str, applies: bool, violations: usize, statement: &str| CheckOutcome {
        name: name.to_owned(),
        applies,
        violations: applies.then_some(violations),
        statement: statement.to_owned(),
    };
    let ges_applies = super::ges_applies(cfg, nominal);
    // Under noise or delay the controller acts on a state that is not the
    // plant's: nothing makes V of the true state non-increasing (it rises
    // when a noisy bearing turns the commanded rates the wrong way), so
    // its increases are measured and reported, not held against the loop.
    let sensed = cfg.sensing.filter(|s| !s.is_exact());
    let ges = if ges_applies {
        "V(t) <= V(0) e^(-2ct) (1 + bound_tol) at every checked time (eq. Vdot_bound), and the \
         constant K of eq. ges_bound estimated"
    } else if nominal {
        "not applicable: the exponential bound of Theorem 1 (eq. Vdot_bound) and its constant K \
         (eq. ges_bound) are proved for continuous-time exact state feedback, and this loop is \
         sampled (see the sensing in the configuration); neither is checked nor reported"
    } else {
        "not applicable: the exponential bound of Theorem 1 (eq. Vdot_bound) and its constant K \
         (eq. ges_bound) are proved for the nominal law; no rate is proved for a bounded variant, \
         so neither is checked nor reported"
    };
    vec![
        check("ges-bound", ges_applies, bound, ges),
        check(
            "input-box",
            !nominal,
            input,
            if nominal {
                "not applicable: the nominal law has no input box"
            } else {
                "every input at every accepted step end inside the box up to INPUT_TOL \
                 (a sampled-data run: the held input)"
            },
        ),
        match sensed {
            None => check(
                "v-non-increasing",
                true,
                v_increase,
                "V(t_k+1) <= V(t_k) (1 + max(V_MONO_TOL, 10 rtol)) at consecutive accepted step ends",
            ),
            Some(_) => check(
                "v-non-increasing",
                false,
                v_increase,
                &format!(
                    "measured, not a check: the controller sees a noisy or delayed measurement, \
                     and no result makes V of the true state non-increasing then; V(t_k+1) > \
                     V(t_k) (1 + max(V_MONO_TOL, 10 rtol)) at consecutive accepted step ends \
                     along {v_increase} trajectories (v_increases in summary.json)"
                ),
            ),
        },
        check(
            "barrier",
            true,
            barrier,
            "|zeta(t)| < pi/2 at every checked state",
        ),
        check(
            "convergence",
            true,
            not_converged,
            &format!(
                "{}{}",
                if nominal {
                    "V reaches v_stop V(0) before t_end, or V(t_end)/V(0) <= e^(-2c t_end) (1 + bound_tol)"
                } else {
                    "V <= V_CONVERGED (1e-6) before the trajectory's horizon"
                },
                if sensed.is_some() {
                    " (V of the true state; under noise the loop settles in a noise-driven \
                     neighbourhood of the target whose size the noise sets, so this level of \
                     exact feedback need not be reached)"
                } else {
                    ""
                }
            ),
        ),
    ]
}

/// Result of [`run`](crate::run): a function of the configuration and the
/// variant alone (no timing: see [`Timing`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The configuration.
    pub config: Config,
    /// `c` of the configured gains (times `rate_scale`).
    pub c: f64,
    /// Samples.
    pub samples: usize,
    /// Trajectories violating the exponential bound of Theorem 1
    /// (eq. Vdot_bound); `None` for a bounded variant, to which the bound
    /// does not apply (no rate is proved for it: see [`Summary::checks`]).
    pub bound_violations: Option<usize>,
    /// Barrier violations (count).
    pub barrier_violations: usize,
    /// Integration failures (count).
    pub failures: usize,
    /// Converged trajectories.
    pub converged: usize,
    /// Trajectories reaching the stop level before `t_end`.
    pub reached_stop: usize,
    /// Max bound ratio over all samples and times (`None`: not applicable).
    pub max_bound_ratio: Option<f64>,
    /// The estimate of K in eq. ges_bound: max over samples and times
    /// (`None`: not applicable).
    pub k_estimate: Option<f64>,
    /// Sample attaining `k_estimate`.
    pub k_estimate_index: Option<usize>,
    /// The checks run and those that do not apply to the variant, each
    /// with its count of violating trajectories.
    pub checks: Vec<CheckOutcome>,
    /// Listed violations (at most 200; the counts above are complete).
    pub violations: Vec<Violation>,
    /// Top 10 by max bound ratio (empty where the GES bound does not apply).
    pub worst_bound: Vec<SampleRecord>,
    /// Top 10 by K (empty where the GES bound does not apply).
    pub worst_k: Vec<SampleRecord>,
    /// Top 10 by settle time (unsettled first, by final ratio).
    pub worst_settle: Vec<SampleRecord>,
    /// Per-stratum statistics, in [`STRATA`] order.
    pub strata: Vec<StratumStats>,
    /// Total field evaluations.
    pub total_field_evals: u64,
    /// Median field evaluations per trajectory.
    pub median_field_evals: u64,
    /// Tolerance study of the worst bound cases.
    pub tolerance_study: ToleranceStudy,
    /// Envelopes of a few trajectories per stratum.
    pub envelopes: Vec<Envelope>,
    /// Every sample, sorted by index.
    pub records: Vec<SampleRecord>,
    /// The controller variant certified.
    #[serde(default)]
    pub variant: VariantInfo,
    /// Trajectories with an input violation.
    #[serde(default)]
    pub input_violations: usize,
    /// Step ends with an input violation, summed.
    #[serde(default)]
    pub input_violation_steps: u64,
    /// Largest input excess over the box (`<= 0`: inside).
    #[serde(default)]
    pub max_input_excess: f64,
    /// Trajectories along which `V` increased between accepted steps.
    #[serde(default)]
    pub v_increases: usize,
    /// Largest relative increase of `V` between accepted steps.
    #[serde(default)]
    pub max_v_increase: f64,
    /// Controller paths summed over all trajectories.
    #[serde(default)]
    pub paths: PathCounts,
}

fn median_f(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

fn median_u(mut v: Vec<u64>) -> u64 {
    if v.is_empty() {
        return 0;
    }
    v.sort_unstable();
    v[v.len() / 2]
}

pub(super) fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

pub(super) fn top_by(
    records: &[SampleRecord],
    key: impl Fn(&SampleRecord) -> f64,
) -> Vec<SampleRecord> {
    let mut idx: Vec<usize> = (0..records.len()).collect();
    // Descending by key (NaN first: a NaN is a defect and must be seen), ties by index.
    idx.sort_by(|&a, &b| {
        let (ka, kb) = (key(&records[a]), key(&records[b]));
        match (ka.is_nan(), kb.is_nan()) {
            (true, false) => core::cmp::Ordering::Less,
            (false, true) => core::cmp::Ordering::Greater,
            _ => kb.total_cmp(&ka),
        }
        .then(a.cmp(&b))
    });
    idx.into_iter()
        .take(WORST_N)
        .map(|i| records[i].clone())
        .collect()
}

fn violations_of(r: &SampleRecord, out: &mut Vec<Violation>) {
    let mk = |kind, t, value, detail: String| Violation {
        kind,
        index: r.index,
        stratum: r.stratum,
        ic: r.ic,
        gains: r.gains,
        t,
        value,
        detail,
    };
    if let Some((t, ratio)) = r.bound_violation {
        out.push(mk(
            ViolationKind::Bound,
            t,
            ratio,
            format!("V(t)/(V(0) e^(-2ct)) = {ratio:.9} with c = {}", r.c),
        ));
    }
    if let Some(t) = r.zeta_violation {
        out.push(mk(
            ViolationKind::Barrier,
            t,
            r.max_abs_zeta,
            format!(
                "|zeta| reached {} (>= pi/2 or refused as outside D)",
                r.max_abs_zeta
            ),
        ));
    }
    if let Some(t) = r.first_input_violation {
        out.push(mk(
            ViolationKind::InputBound,
            t,
            r.max_input_excess,
            format!(
                "{} step ends with an input outside the box (max excess {:e})",
                r.input_violations, r.max_input_excess
            ),
        ));
    }
    if let Some(t) = r.first_v_increase {
        out.push(mk(
            ViolationKind::VIncrease,
            t,
            r.max_v_increase,
            format!(
                "V increased at {} step ends (max relative increase {:e})",
                r.v_increases, r.max_v_increase
            ),
        ));
    }
    if let Some(f) = &r.failure {
        out.push(mk(
            ViolationKind::Failure,
            f.t,
            r.final_ratio,
            f.message.clone(),
        ));
    } else if !r.converged {
        out.push(mk(
            ViolationKind::NotConverged,
            r.t_final,
            r.final_ratio,
            format!("V(t_end)/V(0) = {:e}", r.final_ratio),
        ));
    }
}

/// Everything [`summarise`] needs besides the records.
pub(super) struct Measured {
    pub tolerance_study: ToleranceStudy,
    pub envelopes: Vec<Envelope>,
}

/// The summary of `records` (sorted by index) for `cfg` and the variant
/// `flown` (as every sample ran it: `Variant::for_sampled_data` at a
/// control rate).
pub(super) fn summarise(
    cfg: &Config,
    flown: VariantInfo,
    records: Vec<SampleRecord>,
    measured: Measured,
) -> Summary {
    // The exponential bound and K are the nominal law's (Theorem 1): for a
    // bounded variant they are neither checked nor reported (issue 15.3).
    let nominal = flown.name == crate::variant::Variant::Nominal.name();
    // ... nor for the nominal law in a sampled or sensed loop (the theorem
    // is about continuous-time exact state feedback).
    let ges_applies = super::ges_applies(cfg, nominal);
    let ges = |x| ges_applies.then_some(x);
    let n = records.len();
    let mut violations = Vec::new();
    for r in &records {
        violations_of(r, &mut violations);
    }
    let count = |k: ViolationKind| violations.iter().filter(|v| v.kind == k).count();
    let bound_violations = count(ViolationKind::Bound);
    let barrier_violations = count(ViolationKind::Barrier);
    let failures = count(ViolationKind::Failure);
    let input_violations = count(ViolationKind::InputBound);
    let v_increases = count(ViolationKind::VIncrease);
    violations.truncate(VIOLATIONS_LISTED);

    let strata = STRATA
        .iter()
        .map(|(st, _)| {
            let rs: Vec<&SampleRecord> = records.iter().filter(|r| r.stratum == *st).collect();
            let settles: Vec<f64> = rs.iter().filter_map(|r| r.t_settle).collect();
            StratumStats {
                stratum: *st,
                count: rs.len(),
                failures: rs.iter().filter(|r| r.failure.is_some()).count(),
                bound_violations: ges_applies
                    .then(|| rs.iter().filter(|r| r.bound_violation.is_some()).count()),
                barrier_violations: rs.iter().filter(|r| r.zeta_violation.is_some()).count(),
                converged: rs.iter().filter(|r| r.converged).count(),
                reached_stop: rs.iter().filter(|r| r.t_stop.is_some()).count(),
                settled: settles.len(),
                max_settle: settles.iter().copied().reduce(f64::max),
                median_settle: median_f(settles),
                max_bound_ratio: ges(rs
                    .iter()
                    .map(|r| r.max_bound_ratio)
                    .fold(f64::NEG_INFINITY, nan_max)),
                max_k: ges(rs.iter().map(|r| r.max_k).fold(f64::NEG_INFINITY, nan_max)),
                median_final_ratio: median_f(rs.iter().map(|r| r.final_ratio).collect())
                    .unwrap_or(f64::NAN),
                peak_v: rs.iter().map(|r| r.peak_v).fold(0.0, f64::max),
                peak_q: rs.iter().map(|r| r.peak_q).fold(0.0, f64::max),
                peak_r: rs.iter().map(|r| r.peak_r).fold(0.0, f64::max),
                median_field_evals: median_u(rs.iter().map(|r| r.field_evals).collect()),
                max_field_evals: rs.iter().map(|r| r.field_evals).max().unwrap_or(0),
                input_violations: rs.iter().filter(|r| r.input_violations > 0).count(),
                v_increases: rs.iter().filter(|r| r.v_increases > 0).count(),
                paths: rs.iter().fold(PathCounts::default(), |a, r| a + r.paths),
                cost: IntegrationCost::of(rs.iter().copied()),
            }
        })
        .collect();

    let (worst_bound, worst_k) = if ges_applies {
        (
            top_by(&records, |r| r.max_bound_ratio),
            top_by(&records, |r| r.max_k),
        )
    } else {
        (Vec::new(), Vec::new())
    };
    let worst_settle = top_by(&records, |r| match r.t_settle {
        Some(t) => t,
        // Unsettled trajectories first, ordered by how far they got.
        None => cfg.t_end + 1.0 + r.final_ratio.max(0.0).log10().max(-300.0) + 300.0,
    });
    let converged = records.iter().filter(|r| r.converged).count();
    let input_violation_steps = records.iter().map(|r| r.input_violations).sum();
    let max_input_excess = records
        .iter()
        .map(|r| r.max_input_excess)
        .fold(f64::NEG_INFINITY, nan_max);
    let max_v_increase = records
        .iter()
        .map(|r| r.max_v_increase)
        .fold(f64::NEG_INFINITY, nan_max);
    let paths = records
        .iter()
        .fold(PathCounts::default(), |a, r| a + r.paths);
    Summary {
        config: *cfg,
        c: rate_c(&cfg.gains) * cfg.rate_scale,
        samples: n,
        bound_violations: ges_applies.then_some(bound_violations),
        barrier_violations,
        failures,
        converged,
        reached_stop: records.iter().filter(|r| r.t_stop.is_some()).count(),
        max_bound_ratio: ges(records
            .iter()
            .map(|r| r.max_bound_ratio)
            .fold(f64::NEG_INFINITY, nan_max)),
        k_estimate: worst_k.first().map(|r| r.max_k),
        k_estimate_index: worst_k.first().map(|r| r.index),
        checks: checks(
            cfg,
            nominal,
            bound_violations,
            input_violations,
            v_increases,
            barrier_violations,
            n - converged,
        ),
        violations,
        worst_bound,
        worst_k,
        worst_settle,
        strata,
        total_field_evals: records.iter().map(|r| r.field_evals).sum(),
        median_field_evals: median_u(records.iter().map(|r| r.field_evals).collect()),
        tolerance_study: measured.tolerance_study,
        envelopes: measured.envelopes,
        records,
        variant: flown,
        input_violations,
        input_violation_steps,
        max_input_excess,
        v_increases,
        max_v_increase,
        paths,
    }
}
