//! The Monte Carlo certification: one trajectory per sample
//! ([`trajectory`]: its record and the two closed loops), the checks along
//! it ([`monitor`]), and the summary over all samples ([`summary`]).

mod monitor;
mod partial;
mod summary;
mod trajectory;

use core::cell::RefCell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use nh3d_generated::{lyapunov, Gains, Spherical};
use nh3d_loop::DecayRate;
use rayon::prelude::*;

use crate::config::{CertifyError, Config};
use crate::sampling::{draw_sample, stratum_counts, Sample, STRATA};
use crate::shard::Shard;
use crate::variant::{ControlError, Controller, Variant};

use monitor::Monitor;
pub use partial::{
    merge, read_partials, FineRun, MergeError, Partial, PARTIAL_FORMAT, PARTIAL_VERSION,
};
pub use summary::{
    CheckOutcome, IntegrationCost, ShardTiming, StratumStats, Summary, Timing, ToleranceStudy,
    Violation, ViolationKind,
};
use trajectory::{integrate, Integrated, Loop};
pub use trajectory::{Envelope, Failure, FailureReason, SampleRecord};

/// What [`run`] returns: the deterministic [`Summary`] (`summary.json`,
/// `report.html`) and the wall-clock [`Timing`] (`timing.json`), apart.
#[derive(Debug, Clone, PartialEq)]
pub struct Certification {
    /// Everything measured about the trajectories: a function of the
    /// configuration (and variant) alone.
    pub summary: Summary,
    /// How long it took.
    pub timing: Timing,
}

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

/// Number of entries kept in each worst-case list.
pub(super) const WORST_N: usize = 10;
/// Largest number of individual violations listed (all are counted).
pub(super) const VIOLATIONS_LISTED: usize = 200;
/// Trajectories per stratum whose `V(t)/V(0)` envelope is kept for the figure.
const ENVELOPES_PER_STRATUM: usize = 2;
/// Envelope points are every this many output samples.
const ENVELOPE_DECIMATION: usize = 10;

/// The rate `c = min{k1, k1 k2, k1 k3, k4, k5}` of eq. Vdot_bound of gains
/// given as an array ([`nh3d_loop::DecayRate`], the one formula).
#[must_use]
pub fn rate_c(g: &[f64; 5]) -> f64 {
    gains_of(g).decay_rate()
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

/// [`run_sample`] for any [`Variant`]. The nominal law runs in continuous
/// time (`closed_loop_field`, `Method::AutoRadau5`). `Saturated` and `Clipped`
/// run as flown by default: a sampled-data loop at `cfg.control_rate`
/// (`Variant::for_sampled_data`: held `|r~| <= r_max`, the filter's hold
/// check), the held input checked at every accepted step end; with
/// `control_rate = None` in continuous time (the input recomputed at every
/// field evaluation, DOPRI5; the safety filter is built once per trajectory
/// and reused). For the bounded variants the exponential bound (a) is not
/// checked (no rate is proved for them); instead, at every accepted step
/// end: the inputs are inside the box up to [`crate::INPUT_TOL`] and
/// `V(t_{k+1}) <= V(t_k) (1 + V_MONO_TOL)`; convergence means
/// `V <= V_CONVERGED` (absolute) before the horizon ([`bounded_horizon`]),
/// where the run stops.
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
    let mut rec = SampleRecord::start(sample, c, cfg.t_end);
    // A sampled-data run holds r~ and checks the hold: `Variant::for_sampled_data`.
    // With a sensing every variant is sampled at its rate, the noise of
    // this sample its own stream (`SensingConfig::for_sample`).
    let timing = match (&cfg.sensing, nominal) {
        (Some(sensing), _) => {
            nh3d_loop::Timing::Sampled(sensing.for_sample(cfg.seed, sample.index))
        }
        (None, true) => nh3d_loop::Timing::Continuous,
        (None, false) => cfg
            .control_rate
            .map_or(nh3d_loop::Timing::Continuous, nh3d_loop::Timing::sampled),
    };
    let zoh_rate = match timing {
        nh3d_loop::Timing::Sampled(s) => Some(s.rate),
        nh3d_loop::Timing::Continuous => None,
    };
    let variant = match zoh_rate {
        Some(rate) => variant.for_sampled_data(rate),
        None => *variant,
    };
    let mut ctl = match Controller::new(&variant) {
        Ok(c) => c,
        Err(e) => {
            rec.failure = Some(Failure {
                t: 0.0,
                reason: FailureReason::of_control(&e),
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
                reason: FailureReason::ZeroInitialV,
                message: format!("V(0) = {v} is not positive"),
            });
            return (rec, None);
        }
        Err(e) => {
            rec.failure = Some(Failure {
                t: 0.0,
                reason: FailureReason::of_control(&ControlError::Law(e)),
                message: e.to_string(),
            });
            return (rec, None);
        }
    };
    rec.v0 = v0;
    // Nominal: levels relative to V(0) (settle_ratio, v_stop). Bounded
    // variants: the absolute level V_CONVERGED for both.
    let (settle, stop, t_end) = if nominal {
        (cfg.settle_ratio, cfg.v_stop, cfg.t_end)
    } else {
        (
            V_CONVERGED / v0,
            V_CONVERGED / v0,
            bounded_horizon(cfg.t_end, &variant, &sample.ic),
        )
    };
    rec.t_end = t_end;
    let mon = RefCell::new(Monitor::new(
        rec,
        cfg.bound_tol,
        ges_applies(cfg, nominal),
        variant.bounds().copied(),
        V_MONO_TOL.max(10.0 * cfg.rtol),
    ));
    let lp = Loop {
        cfg,
        ctl: &mut ctl,
        mon: &mon,
        g: &g,
        x0: sample.ic,
        t_end,
        v0,
        settle,
        stop,
    };
    // The method is the runner's one choice (nh3d_loop::Policy::method):
    // the nominal closed loop is smooth but stiff from near-singular starts
    // (Jacobian entries up to ~1e14 at tan zeta0 = 1000): Method::AutoRadau5,
    // DOP853 switching to the L-stable Radau IIA of order 5 when stiffness
    // is detected (crates/bench stiff_bench: 5x fewer field evaluations
    // than switching to Rodas4). The bounded variants' inputs are only piecewise smooth
    // (QP active-set changes), where the low-order DOPRI5 is the better fit.
    let result = integrate(lp, timing);
    let mut env_points: Vec<(f64, f64)> = Vec::new();
    let vratio =
        |y: &[f64; 5]| lyapunov(&Spherical::from_array(*y), &g).map_or(f64::NAN, |v| v / v0);
    let mut m = mon.into_inner();
    // `(t_final, end)`: `end` is the state whose V ends the envelope and
    // gives `final_ratio` (the initial state after a failure).
    let (t_last, (t_end_env, x_last)) = match result {
        Ok(Integrated {
            samples,
            t_settle,
            t_stop,
            stats,
            t,
            x,
        }) => {
            if envelope {
                for &(t, y) in samples.iter().step_by(ENVELOPE_DECIMATION) {
                    env_points.push((t, vratio(&y)));
                }
            }
            m.rec.t_settle = t_settle;
            m.rec.t_stop = t_stop;
            m.rec.set_counters(&stats);
            (t, (t, x))
        }
        Err(failed) => {
            let (f, stats) = *failed;
            // In a noisy loop the law refuses the *measured* state, which
            // says nothing of the plant's barrier (the plant's own trial
            // stages outside D are rejected, not failed on).
            let measured = cfg
                .sensing
                .is_some_and(|s| s.noise_pos > 0.0 || s.noise_ang > 0.0);
            if f.reason == FailureReason::OutsideDomain && !measured {
                m.barrier_at(f.t);
            }
            // The runner keeps the counters of a failed run.
            m.rec.set_counters(&stats);
            m.rec.failure = Some(f);
            (m.t_last, (0.0, sample.ic))
        }
    };
    let mut rec = m.rec;
    if let Some(t) = rec.t_stop {
        // The stop level is below the settle level: settle happened no later.
        rec.t_settle = rec.t_settle.or(Some(t));
    }
    rec.t_final = t_last;
    rec.final_ratio = vratio(&x_last);
    let env = envelope.then(|| {
        if env_points.last().is_none_or(|p| p.0 != t_end_env) {
            env_points.push((t_end_env, vratio(&x_last)));
        }
        Envelope {
            index: sample.index,
            stratum: sample.stratum,
            c,
            points: env_points,
        }
    });
    rec.paths = ctl.counts;
    let decay_at_end = (-2.0 * c * cfg.t_end).exp() * (1.0 + cfg.bound_tol);
    rec.converged = rec.failure.is_none()
        && (rec.t_stop.is_some() || (nominal && rec.final_ratio <= decay_at_end.max(cfg.v_stop)));
    (rec, env)
}

/// Whether the exponential bound of Theorem 1 (eq. Vdot_bound) and its K
/// are checked: for the nominal law in the theorem's loop only, continuous
/// time with exact state feedback (no [`Config::sensing`]).
#[must_use]
pub fn ges_applies(cfg: &Config, nominal: bool) -> bool {
    nominal && cfg.sensing.is_none()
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
/// The [`Summary`] is a function of `cfg` alone (same seed, same bytes of
/// `summary.json`); the wall-clock [`Timing`] is returned beside it.
///
/// # Errors
/// [`CertifyError::InvalidConfig`] for an invalid configuration,
/// [`CertifyError::Sampling`] if a sample cannot be drawn. Failed
/// integrations are not errors: they are counted and listed.
pub fn run(cfg: &Config, progress: &(dyn Fn(usize) + Sync)) -> Result<Certification, CertifyError> {
    run_variant(cfg, &Variant::Nominal, progress)
}

/// [`run`] for any [`Variant`] (see [`run_sample_variant`] for what is
/// checked for the bounded variants). The starts are those of [`run`] with
/// the same `cfg` (same seed and sample count: same initial conditions).
/// The tolerance study is run for the nominal law only.
///
/// A single run is the one shard [`Shard::WHOLE`] ([`run_shard`]) combined
/// as [`merge`] combines many, so that a merge of shards and a single run
/// share every line of the summary's code.
///
/// # Errors
/// As [`run`].
pub fn run_variant(
    cfg: &Config,
    variant: &Variant,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Certification, CertifyError> {
    let whole = run_shard(cfg, variant, Shard::WHOLE, progress)?;
    let flown = whole.variant.clone();
    Ok(partial::combine(cfg, flown, vec![whole]))
}

/// Runs the `shard`-th part of the certification [`run_variant`] would run
/// (the samples of [`Shard::indices`]) and returns its partial result,
/// which [`merge`] combines with the other shards' into the [`Summary`] of
/// the single run. `progress` counts this shard's samples.
///
/// Besides the per-sample records the partial keeps the tolerance-study
/// re-runs of its own 10 worst bound-ratio cases: the 10 worst of the whole
/// run are among them, so [`merge`] integrates nothing.
///
/// # Errors
/// As [`run`]; [`CertifyError::InvalidConfig`] (`shard`) for a shard count
/// above the sample count (a shard would be empty).
pub fn run_shard(
    cfg: &Config,
    variant: &Variant,
    shard: Shard,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Partial, CertifyError> {
    cfg.validate()?;
    let nominal = matches!(variant, Variant::Nominal);
    let n = cfg.samples;
    if shard.count() > n {
        return Err(CertifyError::InvalidConfig {
            field: "shard",
            reason: format!(
                "{shard}: {} shards for {n} samples would leave a shard empty",
                shard.count()
            ),
        });
    }
    let samples: Vec<Sample> = shard
        .indices(n)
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
    let mut records = Vec::with_capacity(samples.len());
    let mut envelopes = Vec::new();
    for (r, e) in results {
        records.push(r);
        envelopes.extend(e);
    }
    records.sort_by_key(|r| r.index);
    envelopes.sort_by_key(|e| e.index);

    // Tolerance study: this shard's worst bound cases again at rtol / 100.
    let t1 = Instant::now();
    let fine_cfg = partial::fine_config(cfg);
    let study = if ges_applies(cfg, nominal) {
        summary::top_by(&records, |r| r.max_bound_ratio)
    } else {
        Vec::new()
    };
    let fine: Vec<FineRun> = study
        .par_iter()
        .map(|r| {
            // The record's index is one of this shard's samples.
            let s = samples[(r.index - (shard.index() - 1)) / shard.count()];
            let (rf, _) = run_sample(&fine_cfg, &s, false);
            FineRun {
                index: r.index,
                max_bound_ratio: rf.max_bound_ratio,
                max_k: rf.max_k,
            }
        })
        .collect();
    let tolerance_study_s = t1.elapsed().as_secs_f64();
    // The variant as flown: at a control rate, with the held-r~ bound and
    // the hold check (`Variant::for_sampled_data`), as every sample ran it.
    let rate = cfg.sensing.map(|s| s.rate).or(cfg.control_rate);
    let flown = match rate {
        Some(rate) if !nominal => variant.for_sampled_data(rate),
        _ => *variant,
    };
    Ok(Partial::new(
        cfg,
        &flown,
        shard,
        records,
        envelopes,
        fine,
        ShardTiming {
            shard,
            samples: samples.len(),
            wall_s,
            tolerance_study_s,
            threads: rayon::current_num_threads(),
        },
    ))
}
