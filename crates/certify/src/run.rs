//! Integration of the sampled closed loops and the checks along them.

use core::cell::RefCell;
use core::f64::consts::FRAC_PI_2;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use nh3d_generated::{closed_loop_field, lyapunov, open_loop_field, Gains, LawError, Spherical};
use nh3d_saturate::Bounds;
use nh3d_sim::{simulate_zoh, solve, Direction, Event, Grid, Method, Options, SimError};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::{CertifyError, Config};
use crate::sampling::{draw_sample, stratum_counts, Sample, Stratum, STRATA};
use crate::variant::{ControlError, Controller, PathCounts, Variant, VariantInfo, INPUT_TOL};

/// Convergence level of the bounded variants: a trajectory of `saturated`
/// or `clipped` converges when `V(t) <= V_CONVERGED` (absolute, the issue's
/// criterion); the integration stops there (so `rho -> 0`, where the
/// open-loop field has `v / rho`, is not approached further).
pub const V_CONVERGED: f64 = 1e-6;

/// Smallest relative slack of the monotonicity check
/// `V(t_{k+1}) <= V(t_k) (1 + tol)` at consecutive accepted steps; the slack
/// used is `max(V_MONO_TOL, 10 rtol)`, because an increase below the
/// integrator's own relative accuracy is integration noise, not an increase of
/// the true V.
pub const V_MONO_TOL: f64 = 1e-9;

/// Derivative returned for a trial stage outside D in the bounded variants
/// (forces the step to be rejected and shrunk).
const STAGE_REJECT: f64 = 1e30;

/// Number of entries kept in each worst-case list.
const WORST_N: usize = 10;
/// Largest number of individual violations listed (all are counted).
const VIOLATIONS_LISTED: usize = 200;
/// Trajectories per stratum whose `V(t)/V(0)` envelope is kept for the figure.
const ENVELOPES_PER_STRATUM: usize = 2;
/// Envelope points are every this many output samples.
const ENVELOPE_DECIMATION: usize = 10;

/// The rate `c = min{k1, k1 k2, k1 k3, k4, k5}` of eq. Vdot_bound.
#[must_use]
pub fn rate_c(g: &[f64; 5]) -> f64 {
    let [k1, k2, k3, k4, k5] = *g;
    k1.min(k1 * k2).min(k1 * k3).min(k4).min(k5)
}

/// The speed limit `L` of the time rescaling (see [`rescaled_field`]): the
/// integrator sees a field whose largest component is at most `L` in size.
///
/// Infinite, i.e. rescaling off (tau = t): measured, rescaling did not help the
/// near-singular starts, which are stiff rather than merely fast; the
/// DOP853 -> Rodas4 switch (`Method::Auto`) does (10,000 samples: 0 failures,
/// against 965 step-budget failures with L = 10 and DOPRI5). The machinery is
/// kept, tested (`tests/rescaled.rs`) and reported, so a finite `L` can be
/// tried again.
pub const SPEED_LIMIT: f64 = f64::INFINITY;

fn theta_of(z: &[f64; 6]) -> [f64; 5] {
    [z[0], z[1], z[2], z[3], z[4]]
}

/// The closed loop in the rescaled time `tau`: for the state
/// `z = [rho, delta, gamma, zeta, theta, t]`,
/// `dz/dtau = (f(Theta), 1) / s(Theta)` with
/// `s(Theta) = max(1, |f(Theta)|_inf / speed_limit)` and
/// `f = nh3d_generated::closed_loop_field`.
///
/// Since `s >= 1 > 0`, `tau -> t` is a strictly increasing change of the
/// independent variable (`dt/dtau = 1/s`): the solution curves are those of
/// `dTheta/dt = f(Theta)`, traversed so that no component moves faster than
/// `speed_limit` per unit `tau` (steps follow arc length, not the fastest
/// time scale). Where `|f|_inf <= speed_limit`, `tau` and `t` advance together.
///
/// # Errors
/// The law's error (a state outside D, non-finite values).
pub fn rescaled_field(z: &[f64; 6], g: &Gains, speed_limit: f64) -> Result<[f64; 6], LawError> {
    let f = closed_loop_field(&Spherical::from_array(theta_of(z)), g)?;
    Ok(rescale(f, speed_limit))
}

/// `(f, 1) / max(1, |f|_inf / speed_limit)`.
fn rescale(f: [f64; 5], speed_limit: f64) -> [f64; 6] {
    let norm = f.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    let inv = 1.0 / (norm / speed_limit).max(1.0);
    [
        f[0] * inv,
        f[1] * inv,
        f[2] * inv,
        f[3] * inv,
        f[4] * inv,
        inv,
    ]
}

/// The metric `|Theta|_D = rho + |delta| + |gamma| + |tan zeta| + |theta|` (eq. metricD).
#[must_use]
pub fn metric_d(y: &[f64; 5]) -> f64 {
    y[0] + y[1].abs() + y[2].abs() + y[3].tan().abs() + y[4].abs()
}

fn gains_of(g: &[f64; 5]) -> Gains {
    Gains {
        k1: g[0],
        k2: g[1],
        k3: g[2],
        k4: g[3],
        k5: g[4],
    }
}

/// Outcome of one sampled trajectory and every quantity the checks measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleRecord {
    /// Sample index.
    pub index: usize,
    /// Stratum.
    pub stratum: Stratum,
    /// Initial state `[rho, delta, gamma, zeta, theta]`.
    pub ic: [f64; 5],
    /// Gains used.
    pub gains: [f64; 5],
    /// Rate used by the checks (`rate_c(gains) * rate_scale`).
    pub c: f64,
    /// `V(0)`.
    pub v0: f64,
    /// `|Theta(0)|_D`.
    pub theta0_d: f64,
    /// `|tan zeta_0|`.
    pub tan_zeta0: f64,
    /// `None` if the integration reached its end (or the stop level);
    /// otherwise the failure (step underflow, non-finite state, law error).
    pub failure: Option<Failure>,
    /// Max over checked times of `V(t) / (V(0) e^{-2ct})`.
    pub max_bound_ratio: f64,
    /// Where that max was attained.
    pub t_max_bound_ratio: f64,
    /// First checked time with ratio `> 1 + bound_tol`, and the ratio there.
    pub bound_violation: Option<(f64, f64)>,
    /// Max over checked times of `|Theta(t)|_D / (|Theta(0)|_D e^{-ct})` (the K of eq. ges_bound).
    pub max_k: f64,
    /// Where that max was attained.
    pub t_max_k: f64,
    /// Max `|zeta(t)|` over checked times.
    pub max_abs_zeta: f64,
    /// First checked time with `|zeta| >= pi/2` (or where V / the law refused the state as outside D).
    pub zeta_violation: Option<f64>,
    /// First time `V(t) <= settle_ratio * V(0)` (event located on the dense output).
    pub t_settle: Option<f64>,
    /// Time of the stop event `V(t) <= v_stop * V(0)`, if reached before `t_end`.
    pub t_stop: Option<f64>,
    /// Last time reached.
    pub t_final: f64,
    /// Horizon of this trajectory: `t_end`, or for the bounded variants
    /// [`bounded_horizon`] (longer for far starts).
    #[serde(default)]
    pub t_end: f64,
    /// `V(t_final) / V(0)`.
    pub final_ratio: f64,
    /// No failure, and the stop level was reached or `V(t_end)/V(0) <= e^{-2c t_end} (1 + bound_tol)`.
    pub converged: bool,
    /// Max `|v|` (surge) at the checked step ends.
    pub peak_v: f64,
    /// Max `|q|` (pitch rate).
    pub peak_q: f64,
    /// Max `|r|` (yaw rate).
    pub peak_r: f64,
    /// Number of states checked (step ends plus output samples).
    pub checks: u64,
    /// Field evaluations of the integrator (for a failed run, which returns
    /// no counters, the lower bound `6 * accepted + 2`).
    pub field_evals: u64,
    /// Accepted steps.
    pub accepted_steps: u64,
    /// Rejected steps.
    pub rejected_steps: u64,
    /// Step ends at which an input exceeded the box by more than
    /// [`INPUT_TOL`] (bounded variants; 0 for the nominal law, which has no box).
    #[serde(default)]
    pub input_violations: u64,
    /// First time of an input violation.
    #[serde(default)]
    pub first_input_violation: Option<f64>,
    /// Largest input excess over the box at the step ends (`<= 0`: inside).
    #[serde(default)]
    pub max_input_excess: f64,
    /// Consecutive step-end pairs with `V(t_{k+1}) > V(t_k) (1 + v_mono_tol)`.
    #[serde(default)]
    pub v_increases: u64,
    /// First time `V` increased.
    #[serde(default)]
    pub first_v_increase: Option<f64>,
    /// Largest relative increase `V(t_{k+1}) / V(t_k) - 1` between step ends.
    #[serde(default)]
    pub max_v_increase: f64,
    /// Controller paths over every evaluation (field evaluations and checks).
    #[serde(default)]
    pub paths: PathCounts,
}

/// A failed integration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// Time reached.
    pub t: f64,
    /// Stable reason (`"step-underflow"`, `"non-finite-state"`, `"too-many-steps"`, `"law:<kind>"`, `"invalid"`).
    pub reason: String,
    /// Full message.
    pub message: String,
}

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
    /// An input left the box by more than [`INPUT_TOL`] (bounded variants).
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
    /// Bound violations.
    pub bound_violations: usize,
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
    /// Max bound ratio.
    pub max_bound_ratio: f64,
    /// Max K estimate.
    pub max_k: f64,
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
}

/// `V(t)/V(0)` along one trajectory, decimated, for the envelope figure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// Sample index.
    pub index: usize,
    /// Stratum.
    pub stratum: Stratum,
    /// Rate of the sample.
    pub c: f64,
    /// `(t, V(t)/V(0))`.
    pub points: Vec<(f64, f64)>,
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

/// Wall-clock measurements (the only non-deterministic part of a [`Summary`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Wall time of the Monte Carlo loop (without the tolerance study), seconds.
    pub wall_s: f64,
    /// Samples per second.
    pub samples_per_s: f64,
    /// Wall time of the tolerance study, seconds.
    pub tolerance_study_s: f64,
    /// Rayon threads.
    pub threads: usize,
}

/// Result of [`run`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The configuration.
    pub config: Config,
    /// `c` of the configured gains (times `rate_scale`).
    pub c: f64,
    /// Samples.
    pub samples: usize,
    /// Bound violations (count).
    pub bound_violations: usize,
    /// Barrier violations (count).
    pub barrier_violations: usize,
    /// Integration failures (count).
    pub failures: usize,
    /// Converged trajectories.
    pub converged: usize,
    /// Trajectories reaching the stop level before `t_end`.
    pub reached_stop: usize,
    /// Max bound ratio over all samples and times.
    pub max_bound_ratio: f64,
    /// The estimate of K in eq. ges_bound: max over samples and times.
    pub k_estimate: f64,
    /// Sample attaining `k_estimate`.
    pub k_estimate_index: usize,
    /// Listed violations (at most 200; the counts above are complete).
    pub violations: Vec<Violation>,
    /// Top 10 by max bound ratio.
    pub worst_bound: Vec<SampleRecord>,
    /// Top 10 by K.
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
    /// Wall-clock timing.
    pub timing: Timing,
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

struct Monitor {
    v0: f64,
    m0: f64,
    c: f64,
    limit: f64,
    max_ratio: f64,
    t_max_ratio: f64,
    violation: Option<(f64, f64)>,
    max_k: f64,
    t_max_k: f64,
    max_abs_zeta: f64,
    zeta_violation: Option<f64>,
    peak: [f64; 3],
    checks: u64,
    step_ends: u64,
    /// Physical time of the last checked step end.
    t_last: f64,
    /// Check the exponential bound (nominal law only: the bounded variants
    /// have no proved rate).
    exp_bound: bool,
    bounds: Option<Bounds>,
    v_prev: f64,
    /// Relative slack of the V monotonicity check: max(V_MONO_TOL, 10 rtol).
    v_mono_tol: f64,
    v_increases: u64,
    first_v_increase: Option<f64>,
    max_v_increase: f64,
    input_violations: u64,
    first_input_violation: Option<f64>,
    max_input_excess: f64,
}

impl Monitor {
    /// `inputs` is the controller output at a step end (`None` at output samples).
    fn check(
        &mut self,
        t: f64,
        y: &[f64; 5],
        g: &Gains,
        inputs: Option<Result<[f64; 3], ControlError>>,
    ) {
        self.checks += 1;
        let step_end = inputs.is_some();
        if step_end {
            self.t_last = t;
        }
        let az = y[3].abs();
        self.max_abs_zeta = self.max_abs_zeta.max(az);
        if (az >= FRAC_PI_2 || az.is_nan()) && self.zeta_violation.is_none() {
            self.zeta_violation = Some(t);
        }
        let s = Spherical::from_array(*y);
        match lyapunov(&s, g) {
            Ok(v) => {
                let ratio = v / self.v0 * (2.0 * self.c * t).exp();
                if ratio > self.max_ratio || ratio.is_nan() {
                    self.max_ratio = ratio;
                    self.t_max_ratio = t;
                }
                if self.exp_bound
                    && (ratio > self.limit || ratio.is_nan())
                    && self.violation.is_none()
                {
                    self.violation = Some((t, ratio));
                }
                if step_end {
                    if v > self.v_prev * (1.0 + self.v_mono_tol) || v.is_nan() {
                        self.v_increases += 1;
                        self.first_v_increase.get_or_insert(t);
                    }
                    if self.v_prev.is_finite() && self.v_prev > 0.0 {
                        self.max_v_increase = self.max_v_increase.max(v / self.v_prev - 1.0);
                    }
                    self.v_prev = v;
                }
            }
            Err(LawError::OutsideDomain { .. }) => {
                if self.zeta_violation.is_none() {
                    self.zeta_violation = Some(t);
                }
            }
            Err(_) => {
                if self.exp_bound && self.violation.is_none() {
                    self.violation = Some((t, f64::NAN));
                }
            }
        }
        let k = metric_d(y) / self.m0 * (self.c * t).exp();
        if k > self.max_k {
            self.max_k = k;
            self.t_max_k = t;
        }
        if let Some(Ok(u)) = inputs {
            self.peak[0] = self.peak[0].max(u[0].abs());
            self.peak[1] = self.peak[1].max(u[1].abs());
            self.peak[2] = self.peak[2].max((u[2] * y[4].cos()).abs());
            if let Some(b) = &self.bounds {
                let e = b.input_excess(u, y[4]);
                self.max_input_excess = nan_max(self.max_input_excess, e);
                if e > INPUT_TOL || e.is_nan() {
                    self.input_violations += 1;
                    self.first_input_violation.get_or_insert(t);
                }
            }
        }
    }
}

fn failure_of(e: &SimError<ControlError>) -> Failure {
    let (t, reason) = match e {
        SimError::Invalid(_) => (f64::NAN, "invalid".to_owned()),
        SimError::StepSizeUnderflow { t, .. } => (*t, "step-underflow".to_owned()),
        SimError::TooManySteps { t } => (*t, "too-many-steps".to_owned()),
        SimError::NonFiniteState { t } => (*t, "non-finite-state".to_owned()),
        SimError::NonFiniteInput { t } => (*t, "non-finite-input".to_owned()),
        SimError::Field { t, source } => (*t, source.kind()),
    };
    Failure {
        t,
        reason,
        message: e.to_string(),
    }
}

/// Integrates one sample's closed loop and runs every check along it.
///
/// The checks (bound ratio, barrier, K, peak inputs) run at the initial
/// state, at every accepted integrator step end (through a monitoring
/// event that never fires) and at every output-grid sample (dense output,
/// spacing `cfg.dt_out`). Peak inputs are taken at the initial state and the
/// step ends. Settle and stop times are events located on the dense output.
///
/// Returns the record and, if `envelope` is set, the decimated `V(t)/V(0)`.
/// Never panics: a failed integration is recorded in [`SampleRecord::failure`].
#[must_use]
pub fn run_sample(
    cfg: &Config,
    sample: &Sample,
    envelope: bool,
) -> (SampleRecord, Option<Envelope>) {
    run_sample_variant(cfg, &Variant::Nominal, sample, envelope)
}

/// [`run_sample`] for any [`Variant`]. For `Saturated` and `Clipped` the
/// plant is the open-loop spherical field with the variant's input,
/// recomputed at every field evaluation (continuous-time feedback; the
/// safety filter is built once per trajectory and reused); the exponential
/// bound (a) is not checked (no rate is proved for them); instead, at every
/// accepted step end: the inputs are inside the box up to [`INPUT_TOL`] and
/// `V(t_{k+1}) <= V(t_k) (1 + V_MONO_TOL)`; convergence means
/// `V <= V_CONVERGED` (absolute) before `t_end`, where the run stops.
#[must_use]
pub fn run_sample_variant(
    cfg: &Config,
    variant: &Variant,
    sample: &Sample,
    envelope: bool,
) -> (SampleRecord, Option<Envelope>) {
    let nominal = matches!(variant, Variant::Nominal);
    let g = gains_of(&sample.gains);
    let c = rate_c(&sample.gains) * cfg.rate_scale;
    let s0 = Spherical::from_array(sample.ic);
    let theta0_d = metric_d(&sample.ic);
    let tan_zeta0 = sample.ic[3].tan().abs();
    let mut rec = SampleRecord {
        index: sample.index,
        stratum: sample.stratum,
        ic: sample.ic,
        gains: sample.gains,
        c,
        v0: f64::NAN,
        theta0_d,
        tan_zeta0,
        failure: None,
        max_bound_ratio: f64::NEG_INFINITY,
        t_max_bound_ratio: 0.0,
        bound_violation: None,
        max_k: f64::NEG_INFINITY,
        t_max_k: 0.0,
        max_abs_zeta: 0.0,
        zeta_violation: None,
        t_settle: None,
        t_stop: None,
        t_final: 0.0,
        t_end: cfg.t_end,
        final_ratio: f64::NAN,
        converged: false,
        peak_v: 0.0,
        peak_q: 0.0,
        peak_r: 0.0,
        checks: 0,
        field_evals: 0,
        accepted_steps: 0,
        rejected_steps: 0,
        input_violations: 0,
        first_input_violation: None,
        max_input_excess: f64::NEG_INFINITY,
        v_increases: 0,
        first_v_increase: None,
        max_v_increase: f64::NEG_INFINITY,
        paths: PathCounts::default(),
    };
    // A sampled-data run holds r~ and checks the hold: `Variant::for_sampled_data`.
    let held_variant = match cfg.control_rate {
        Some(rate) if !nominal => variant.for_sampled_data(rate),
        _ => *variant,
    };
    let variant = &held_variant;
    let ctl = match Controller::new(variant) {
        Ok(c) => RefCell::new(c),
        Err(e) => {
            rec.failure = Some(Failure {
                t: 0.0,
                reason: e.kind(),
                message: e.to_string(),
            });
            return (rec, None);
        }
    };
    let v0 = match lyapunov(&s0, &g) {
        Ok(v) if v > 0.0 => v,
        Ok(v) => {
            rec.failure = Some(Failure {
                t: 0.0,
                reason: "zero-initial-V".into(),
                message: format!("V(0) = {v} is not positive"),
            });
            return (rec, None);
        }
        Err(e) => {
            rec.failure = Some(Failure {
                t: 0.0,
                reason: format!("law:{}", e.kind()),
                message: e.to_string(),
            });
            return (rec, None);
        }
    };
    rec.v0 = v0;
    // The nominal closed loop is smooth but stiff from near-singular starts
    // (Jacobian entries up to ~1e14 at tan zeta0 = 1000): DOP853, switching to
    // the L-stable Rodas4 when stiffness is detected (crates/bench/examples/
    // near_singular.rs: 19 ms instead of an exhausted step budget). The bounded
    // variants' inputs are only piecewise smooth (QP active-set changes), where
    // the low-order DOPRI5 is the better fit.
    let method = if nominal {
        Method::Auto
    } else {
        Method::Dopri5
    };
    let opts = Options {
        rtol: cfg.rtol,
        atol: cfg.rtol * 1e-3,
        max_steps: cfg.max_steps,
        method,
        ..Options::default()
    };
    let mon = RefCell::new(Monitor {
        v0,
        m0: theta0_d,
        c,
        limit: 1.0 + cfg.bound_tol,
        max_ratio: f64::NEG_INFINITY,
        t_max_ratio: 0.0,
        violation: None,
        max_k: f64::NEG_INFINITY,
        t_max_k: 0.0,
        max_abs_zeta: 0.0,
        zeta_violation: None,
        peak: [0.0; 3],
        checks: 0,
        step_ends: 0,
        t_last: 0.0,
        exp_bound: nominal,
        bounds: variant.bounds().copied(),
        v_prev: f64::INFINITY,
        v_mono_tol: V_MONO_TOL.max(10.0 * cfg.rtol),
        v_increases: 0,
        first_v_increase: None,
        max_v_increase: f64::NEG_INFINITY,
        input_violations: 0,
        first_input_violation: None,
        max_input_excess: f64::NEG_INFINITY,
    });
    let vratio = |z: &[f64; 6]| {
        lyapunov(&Spherical::from_array(theta_of(z)), &g).map_or(f64::NAN, |v| v / v0)
    };
    // Nominal: levels relative to V(0) (settle_ratio, v_stop). Bounded
    // variants: the absolute level V_CONVERGED for both.
    let (settle, stop, t_end) = if nominal {
        (cfg.settle_ratio, cfg.v_stop, cfg.t_end)
    } else {
        (
            V_CONVERGED / v0,
            V_CONVERGED / v0,
            bounded_horizon(cfg.t_end, variant, &sample.ic),
        )
    };
    rec.t_end = t_end;
    // Integration in the rescaled time tau (see `rescaled_field`), in windows
    // of length t_end + dt_out in tau: a trajectory with s = 1 throughout
    // (tau = t) is one window whose t_end event fires just before its end.
    let window = t_end + cfg.dt_out;
    let mut z = [
        sample.ic[0],
        sample.ic[1],
        sample.ic[2],
        sample.ic[3],
        sample.ic[4],
        0.0,
    ];
    let mut tau0 = 0.0_f64;
    let mut attempted = 0u64;
    let mut env_points: Vec<(f64, f64)> = Vec::new();
    let mut n_out = 0usize;
    let mut windows = 0u64;
    let mut finished = false;
    let zoh_rate = if nominal { None } else { cfg.control_rate };
    if let Some(rate) = zoh_rate {
        finished = true;
        let out = run_zoh(&ZohRun {
            cfg,
            ctl: &ctl,
            mon: &mon,
            g: &g,
            x0: sample.ic,
            rate,
            t_end,
            settle: settle * v0,
            stop: stop * v0,
        });
        match out {
            Ok(o) => {
                for &(t, y) in &o.checked {
                    let zz = [y[0], y[1], y[2], y[3], y[4], t];
                    if envelope && n_out % ENVELOPE_DECIMATION == 0 {
                        env_points.push((t, vratio(&zz)));
                    }
                    n_out += 1;
                }
                rec.t_settle = o.t_settle;
                rec.t_stop = o.t_stop;
                rec.field_evals = o.stats.field_evals;
                rec.accepted_steps = o.stats.accepted_steps;
                rec.rejected_steps = o.stats.rejected_steps;
                z = [o.x[0], o.x[1], o.x[2], o.x[3], o.x[4], o.t];
            }
            Err(f) => {
                let mut m = mon.borrow_mut();
                if f.reason == "law:outside-domain" && m.zeta_violation.is_none() {
                    m.zeta_violation = Some(f.t);
                }
                rec.accepted_steps = m.step_ends;
                rec.failure = Some(f);
            }
        }
    }
    while !finished {
        windows += 1;
        let grid = match Grid::new(tau0, tau0 + window, cfg.dt_out) {
            Ok(gr) => gr,
            Err(e) => {
                rec.failure = Some(Failure {
                    t: z[5],
                    reason: "invalid".into(),
                    message: e.to_string(),
                });
                break;
            }
        };
        let left = cfg.max_steps.saturating_sub(attempted);
        if left == 0 {
            rec.failure = Some(Failure {
                t: z[5],
                reason: "too-many-steps".into(),
                message: format!(
                    "step budget of {} attempted steps exhausted at t = {} (tau = {tau0})",
                    cfg.max_steps, z[5]
                ),
            });
            break;
        }
        let opts = Options {
            max_steps: left,
            ..opts
        };
        let result = {
            // Events hold non-Send boxed closures: they are built here, inside the worker.
            let mut events = [
                Event::recorded(|_tau, z: &[f64; 6]| {
                    let y = theta_of(z);
                    let u = ctl.borrow_mut().input(&Spherical::from_array(y), &g);
                    let mut m = mon.borrow_mut();
                    m.step_ends += 1;
                    m.check(z[5], &y, &g, Some(u));
                    1.0
                }),
                Event::recorded(move |_tau, z: &[f64; 6]| vratio(z) - settle)
                    .with_direction(Direction::Falling),
                Event::terminal(move |_tau, z: &[f64; 6]| vratio(z) - stop)
                    .with_direction(Direction::Falling),
                Event::terminal(move |_tau, z: &[f64; 6]| z[5] - t_end)
                    .with_direction(Direction::Rising),
            ];
            solve(
                |_tau: f64, z: &[f64; 6]| {
                    match ctl
                        .borrow_mut()
                        .field(&Spherical::from_array(theta_of(z)), &g)
                    {
                        Ok(f) => Ok(rescale(f, SPEED_LIMIT)),
                        // A trial stage outside D (|zeta| >= pi/2; rho < 0, which
                        // the exact nominal flow never reaches since rho' is a
                        // multiple of rho; rho <= 0 where the bounded variants'
                        // open-loop field has v / rho) is an overshoot of the
                        // trial step: it is turned into a step rejection by a
                        // large finite derivative. A trajectory that really
                        // reaches the boundary then ends in step-underflow (typed).
                        Err(
                            ControlError::Law(
                                LawError::OutsideDomain { .. } | LawError::NegativeRange { .. },
                            )
                            | ControlError::RhoNotPositive { .. },
                        ) => Ok([STAGE_REJECT; 6]),
                        Err(e) => Err(e),
                    }
                },
                z,
                grid,
                &opts,
                &mut events,
            )
        };
        let mut m = mon.borrow_mut();
        match result {
            Ok(sol) => {
                // The first sample of a later window repeats the last one of the previous.
                let skip = usize::from(tau0 > 0.0);
                for &(_tau, y) in sol.samples.iter().skip(skip) {
                    m.check(y[5], &theta_of(&y), &g, None);
                    if envelope && n_out % ENVELOPE_DECIMATION == 0 {
                        env_points.push((y[5], vratio(&y)));
                    }
                    n_out += 1;
                }
                for hit in &sol.events {
                    match hit.index {
                        1 if rec.t_settle.is_none() => rec.t_settle = Some(hit.y[5]),
                        2 => rec.t_stop = Some(hit.y[5]),
                        _ => {}
                    }
                }
                rec.field_evals += sol.stats.field_evals;
                rec.accepted_steps += sol.stats.accepted_steps;
                rec.rejected_steps += sol.stats.rejected_steps;
                attempted += sol.stats.accepted_steps + sol.stats.rejected_steps;
                let (tau_f, zf) = sol.last();
                z = zf;
                tau0 = tau_f;
                finished = sol.terminal.is_some();
            }
            Err(e) => {
                let mut f = failure_of(&e);
                // The integrator reports the rescaled time; the record keeps
                // the physical time of the last accepted step.
                let tau = f.t;
                f.t = m.t_last;
                f.message = format!(
                    "{} (rescaled time tau = {tau}, t = {})",
                    f.message, m.t_last
                );
                if f.reason == "law:outside-domain" && m.zeta_violation.is_none() {
                    m.zeta_violation = Some(f.t);
                }
                rec.failure = Some(f);
                // solve() returns no counters with an error: 6 evaluations per
                // accepted step of the failed window plus 2 at its start is a
                // lower bound (rejections uncounted).
                let steps = m
                    .step_ends
                    .saturating_sub(windows)
                    .saturating_sub(rec.accepted_steps);
                rec.accepted_steps += steps;
                rec.field_evals += 6 * steps + 2;
                finished = true;
            }
        }
    }
    let mon = mon.into_inner();
    if let Some(t) = rec.t_stop {
        // The stop level is below the settle level: settle happened no later.
        rec.t_settle = rec.t_settle.or(Some(t));
    }
    rec.t_final = if rec.failure.is_some() {
        mon.t_last
    } else {
        z[5]
    };
    rec.final_ratio = vratio(&z);
    let env = envelope.then(|| {
        if env_points.last().is_none_or(|p| p.0 != z[5]) {
            env_points.push((z[5], vratio(&z)));
        }
        Envelope {
            index: sample.index,
            stratum: sample.stratum,
            c,
            points: env_points,
        }
    });
    rec.max_bound_ratio = mon.max_ratio;
    rec.t_max_bound_ratio = mon.t_max_ratio;
    rec.bound_violation = mon.violation;
    rec.max_k = mon.max_k;
    rec.t_max_k = mon.t_max_k;
    rec.max_abs_zeta = mon.max_abs_zeta;
    rec.zeta_violation = mon.zeta_violation;
    rec.peak_v = mon.peak[0];
    rec.peak_q = mon.peak[1];
    rec.peak_r = mon.peak[2];
    rec.checks = mon.checks;
    rec.input_violations = mon.input_violations;
    rec.first_input_violation = mon.first_input_violation;
    rec.max_input_excess = mon.max_input_excess;
    rec.v_increases = mon.v_increases;
    rec.first_v_increase = mon.first_v_increase;
    rec.max_v_increase = mon.max_v_increase;
    rec.paths = ctl.into_inner().counts;
    let decay_at_end = (-2.0 * c * cfg.t_end).exp() * (1.0 + cfg.bound_tol);
    rec.converged = rec.failure.is_none()
        && (rec.t_stop.is_some() || (nominal && rec.final_ratio <= decay_at_end.max(cfg.v_stop)));
    (rec, env)
}

/// Multiple of `rho0 / v_max` added to the horizon of bounded variants.
pub const HORIZON_PER_RANGE: f64 = 10.0;

/// Horizon of a bounded-variant trajectory:
/// `t_end + (HORIZON_PER_RANGE + |delta0|) rho0 / v_max`. A vehicle limited
/// to `v_max` needs at least `rho0 / v_max` to arrive, and a wound bearing
/// (the sampler's unwound stratum has `|delta0|` up to 20) is undone by
/// circling the target, an arc of about `|delta0| rho0`; a fixed horizon
/// would count such starts as not converged for want of time. The run stops
/// at convergence, so a generous horizon costs only the trajectories that
/// need it. Measured (500 samples, `--variant saturated`): with
/// `10 rho0 / v_max` alone, `rho0 = 834` m, `delta0 = -19.5` was at
/// `V/V(0) = 0.017` when its horizon ended.
#[must_use]
pub fn bounded_horizon(t_end: f64, variant: &Variant, ic: &[f64; 5]) -> f64 {
    let (rho0, delta0) = (ic[0].max(0.0), ic[1].abs());
    match variant.bounds() {
        Some(b) if delta0.is_finite() => t_end + (HORIZON_PER_RANGE + delta0) * rho0 / b.v_max(),
        _ => t_end,
    }
}

/// Inputs of [`run_zoh`].
struct ZohRun<'a> {
    cfg: &'a Config,
    ctl: &'a RefCell<Controller>,
    mon: &'a RefCell<Monitor>,
    g: &'a Gains,
    x0: [f64; 5],
    rate: f64,
    t_end: f64,
    /// Absolute `V` levels of the settle and stop events.
    settle: f64,
    stop: f64,
}

/// What [`run_zoh`] hands back.
struct ZohOut {
    /// Sampled `(t, state)` at the output spacing (already checked).
    checked: Vec<(f64, [f64; 5])>,
    t_settle: Option<f64>,
    t_stop: Option<f64>,
    stats: nh3d_sim::Stats,
    /// Final time and state.
    t: f64,
    x: [f64; 5],
}

/// A bounded variant as a sampled-data loop: the input is computed from the
/// sampled state at `rate` Hz and held; the plant (the open-loop field, smooth
/// for a held input) is integrated between samples by DOPRI5. Every accepted
/// step end is checked with the input actually applied over that step.
fn run_zoh(r: &ZohRun<'_>) -> Result<ZohOut, Failure> {
    let period = 1.0 / r.rate;
    let grid = Grid::new(0.0, r.t_end, period).map_err(|e| Failure {
        t: 0.0,
        reason: "invalid".into(),
        message: e.to_string(),
    })?;
    // The integrator takes at least one step per period: the budget is
    // `max_steps` on top of that floor.
    let periods = (r.t_end * r.rate).ceil() as u64;
    // Every step end is checked by the recorded event below; the solution
    // keeps only the instants of the output grid (dt_out), not one per period
    // (a 9,000 s horizon at 1 kHz would be 650 MB of samples).
    let every = ((r.cfg.dt_out * r.rate).round() as usize).max(1);
    let opts = Options {
        rtol: r.cfg.rtol,
        atol: r.cfg.rtol * 1e-3,
        max_steps: r.cfg.max_steps.saturating_add(2 * periods),
        method: Method::Dopri5,
        zoh_keep_every: every,
        ..Options::default()
    };
    let held = core::cell::Cell::new([0.0f64; 3]);
    let g = *r.g;
    let v_of = move |y: &[f64; 5]| lyapunov(&Spherical::from_array(*y), &g).unwrap_or(f64::NAN);
    let plant = |_t: f64, y: &[f64; 5], u: &[f64; 3]| {
        // A trial stage outside D or at rho <= 0 (the field has v / rho) is an
        // overshoot of the trial step, rejected through a large finite
        // derivative, as in continuous time.
        open_loop_field(&Spherical::from_array(*y), *u).unwrap_or([STAGE_REJECT; 5])
    };
    let controller = |_t: f64, y: &[f64; 5]| -> Result<[f64; 3], ControlError> {
        let u = r.ctl.borrow_mut().input(&Spherical::from_array(*y), &g)?;
        held.set(u);
        Ok(u)
    };
    let (settle, stop) = (r.settle, r.stop);
    let mut events = [
        Event::recorded(|t, y: &[f64; 5]| {
            let mut m = r.mon.borrow_mut();
            m.step_ends += 1;
            m.check(t, y, &g, Some(Ok(held.get())));
            1.0
        }),
        Event::recorded(move |_t, y: &[f64; 5]| v_of(y) - settle)
            .with_direction(Direction::Falling),
        Event::terminal(move |_t, y: &[f64; 5]| v_of(y) - stop).with_direction(Direction::Falling),
    ];
    let sol = simulate_zoh(plant, controller, r.x0, grid, &opts, &mut events).map_err(|e| {
        let mut f = failure_of(&e);
        f.t = r.mon.borrow().t_last;
        f
    })?;
    let mut checked = Vec::with_capacity(sol.samples.len());
    let mut m = r.mon.borrow_mut();
    for smp in &sol.samples {
        m.check(smp.t, &smp.x, &g, None);
        checked.push((smp.t, smp.x));
    }
    let mut t_settle = None;
    let mut t_stop = None;
    for hit in &sol.events {
        match hit.index {
            1 if t_settle.is_none() => t_settle = Some(hit.t),
            2 => t_stop = Some(hit.t),
            _ => {}
        }
    }
    let last = sol.samples.last().map_or((0.0, r.x0), |s| (s.t, s.x));
    Ok(ZohOut {
        checked,
        t_settle,
        t_stop,
        stats: sol.stats,
        t: last.0,
        x: last.1,
    })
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

fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

fn top_by(records: &[SampleRecord], key: impl Fn(&SampleRecord) -> f64) -> Vec<SampleRecord> {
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

/// Runs the Monte Carlo certification.
///
/// Draws `cfg.samples` initial conditions ([`draw_sample`]), integrates each
/// spherical closed loop (`nh3d_generated::closed_loop_field` through
/// `nh3d_sim::solve`, rtol `cfg.rtol`, atol `1e-3 rtol`) in parallel with
/// rayon, and checks along every trajectory: (a) the exponential bound
/// `V(t) <= V(0) e^{-2ct} (1 + bound_tol)`, (b) `|zeta(t)| < pi/2`,
/// (c) convergence (stop level `v_stop V(0)`, or the decay ratio at `t_end`),
/// (d) the GES constant K of eq. ges_bound. Then re-integrates the 10 worst
/// bound-ratio cases at `rtol / 100` (tolerance study).
///
/// `progress` is called with the number of finished samples (from worker
/// threads, in no particular order of calls but with increasing values per
/// call site; the last call reports `cfg.samples`).
///
/// The result is deterministic in `cfg` except for [`Summary::timing`].
///
/// # Errors
/// [`CertifyError::InvalidConfig`] for an invalid configuration,
/// [`CertifyError::Sampling`] if a sample cannot be drawn. Failed
/// integrations are not errors: they are counted and listed.
pub fn run(cfg: &Config, progress: &(dyn Fn(usize) + Sync)) -> Result<Summary, CertifyError> {
    run_variant(cfg, &Variant::Nominal, progress)
}

/// [`run`] for any [`Variant`] (see [`run_sample_variant`] for what is
/// checked for the bounded variants). The starts are those of [`run`] with
/// the same `cfg` (same seed and sample count: same initial conditions).
/// The tolerance study is run for the nominal law only.
///
/// # Errors
/// As [`run`].
pub fn run_variant(
    cfg: &Config,
    variant: &Variant,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Summary, CertifyError> {
    cfg.validate()?;
    let nominal = matches!(variant, Variant::Nominal);
    let n = cfg.samples;
    let samples: Vec<Sample> = (0..n)
        .map(|i| draw_sample(cfg, i))
        .collect::<Result<_, _>>()?;
    let counts = stratum_counts(n);
    let mut starts = [0usize; 7];
    for k in 1..7 {
        starts[k] = starts[k - 1] + counts[k - 1];
    }
    let wants_envelope = |s: &Sample| {
        let k = STRATA
            .iter()
            .position(|(st, _)| *st == s.stratum)
            .unwrap_or(0);
        s.index < starts[k] + ENVELOPES_PER_STRATUM
    };
    let done = AtomicUsize::new(0);
    let t0 = Instant::now();
    let results: Vec<(SampleRecord, Option<Envelope>)> = samples
        .par_iter()
        .map(|s| {
            let r = run_sample_variant(cfg, variant, s, wants_envelope(s));
            progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            r
        })
        .collect();
    let wall_s = t0.elapsed().as_secs_f64();
    let mut records = Vec::with_capacity(n);
    let mut envelopes = Vec::new();
    for (r, e) in results {
        records.push(r);
        envelopes.extend(e);
    }
    records.sort_by_key(|r| r.index);
    envelopes.sort_by_key(|e| e.index);

    // Tolerance study: the worst bound cases again at rtol / 100.
    let t1 = Instant::now();
    let worst_bound = top_by(&records, |r| r.max_bound_ratio);
    let fine = Config {
        rtol: (cfg.rtol * 1e-2).max(1e-14),
        ..*cfg
    };
    let study: &[SampleRecord] = if nominal { &worst_bound } else { &[] };
    let cases: Vec<(usize, f64, f64, f64)> = study
        .par_iter()
        .map(|r| {
            let s = samples[r.index];
            let (rf, _) = run_sample(&fine, &s, false);
            (
                r.index,
                r.max_bound_ratio,
                rf.max_bound_ratio,
                (r.max_k - rf.max_k).abs(),
            )
        })
        .collect();
    let tolerance_study = ToleranceStudy {
        rtol_fine: fine.rtol,
        max_abs_diff: cases.iter().map(|c| (c.1 - c.2).abs()).fold(0.0, nan_max),
        max_k_diff: cases.iter().map(|c| c.3).fold(0.0, nan_max),
        cases: cases.iter().map(|c| (c.0, c.1, c.2)).collect(),
    };
    let tolerance_study_s = t1.elapsed().as_secs_f64();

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
                bound_violations: rs.iter().filter(|r| r.bound_violation.is_some()).count(),
                barrier_violations: rs.iter().filter(|r| r.zeta_violation.is_some()).count(),
                converged: rs.iter().filter(|r| r.converged).count(),
                reached_stop: rs.iter().filter(|r| r.t_stop.is_some()).count(),
                settled: settles.len(),
                max_settle: settles.iter().copied().reduce(f64::max),
                median_settle: median_f(settles),
                max_bound_ratio: rs
                    .iter()
                    .map(|r| r.max_bound_ratio)
                    .fold(f64::NEG_INFINITY, nan_max),
                max_k: rs.iter().map(|r| r.max_k).fold(f64::NEG_INFINITY, nan_max),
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
            }
        })
        .collect();

    let worst_k = top_by(&records, |r| r.max_k);
    let worst_settle = top_by(&records, |r| match r.t_settle {
        Some(t) => t,
        // Unsettled trajectories first, ordered by how far they got.
        None => cfg.t_end + 1.0 + r.final_ratio.max(0.0).log10().max(-300.0) + 300.0,
    });
    let k_estimate_index = worst_k.first().map_or(0, |r| r.index);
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
    Ok(Summary {
        config: *cfg,
        c: rate_c(&cfg.gains) * cfg.rate_scale,
        samples: n,
        bound_violations,
        barrier_violations,
        failures,
        converged: records.iter().filter(|r| r.converged).count(),
        reached_stop: records.iter().filter(|r| r.t_stop.is_some()).count(),
        max_bound_ratio: records
            .iter()
            .map(|r| r.max_bound_ratio)
            .fold(f64::NEG_INFINITY, nan_max),
        k_estimate: worst_k.first().map_or(f64::NAN, |r| r.max_k),
        k_estimate_index,
        violations,
        worst_bound,
        worst_k,
        worst_settle,
        strata,
        total_field_evals: records.iter().map(|r| r.field_evals).sum(),
        median_field_evals: median_u(records.iter().map(|r| r.field_evals).collect()),
        tolerance_study,
        envelopes,
        records,
        timing: Timing {
            wall_s,
            samples_per_s: n as f64 / wall_s.max(1e-9),
            tolerance_study_s,
            threads: rayon::current_num_threads(),
        },
        // The variant as flown: at a control rate, with the held-r~ bound and
        // the hold check (`Variant::for_sampled_data`), as every sample ran it.
        variant: match cfg.control_rate {
            Some(rate) if !nominal => variant.for_sampled_data(rate).info(),
            _ => variant.info(),
        },
        input_violations,
        input_violation_steps,
        max_input_excess,
        v_increases,
        max_v_increase,
        paths,
    })
}
