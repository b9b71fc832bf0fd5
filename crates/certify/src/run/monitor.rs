//! The checks run at every checked state of a trajectory. The monitor
//! writes what it measures straight into the trajectory's [`SampleRecord`]
//! (no second copy of the fields).

use core::f64::consts::FRAC_PI_2;

use nh3d_generated::{lyapunov, Gains, LawError, Spherical};
use nh3d_saturate::Bounds;

use super::metric_d;
use super::summary::nan_max;
use super::trajectory::SampleRecord;
use crate::variant::{ControlError, INPUT_TOL};

/// What the checks need besides the record.
pub(super) struct Monitor {
    /// The record the checks fill in (its `max_*`, `*_violation`, peaks,
    /// counters).
    pub rec: SampleRecord,
    /// `|Theta(0)|_D`.
    m0: f64,
    /// `1 + bound_tol`.
    limit: f64,
    /// Check the exponential bound (nominal law only: the bounded variants
    /// have no proved rate).
    exp_bound: bool,
    bounds: Option<Bounds>,
    /// Relative slack of the V monotonicity check: max(V_MONO_TOL, 10 rtol).
    v_mono_tol: f64,
    /// `V` at the previous step end.
    v_prev: f64,
    /// Step ends checked so far.
    pub step_ends: u64,
    /// Physical time of the last checked step end.
    pub t_last: f64,
}

impl Monitor {
    /// A monitor for `rec` (with `v0`, `theta0_d` and `c` set).
    pub fn new(
        rec: SampleRecord,
        bound_tol: f64,
        exp_bound: bool,
        bounds: Option<Bounds>,
        v_mono_tol: f64,
    ) -> Monitor {
        Monitor {
            m0: rec.theta0_d,
            rec,
            limit: 1.0 + bound_tol,
            exp_bound,
            bounds,
            v_mono_tol,
            v_prev: f64::INFINITY,
            step_ends: 0,
            t_last: 0.0,
        }
    }

    /// Records the first barrier violation (also used when the integrator
    /// stops on a state the law refuses as outside D).
    pub fn barrier_at(&mut self, t: f64) {
        self.rec.zeta_violation.get_or_insert(t);
    }

    /// Checks the state `y` at time `t`. `inputs` is the controller output
    /// at a step end (`None` at output samples).
    pub fn check(
        &mut self,
        t: f64,
        y: &[f64; 5],
        g: &Gains,
        inputs: Option<Result<[f64; 3], ControlError>>,
    ) {
        let r = &mut self.rec;
        r.checks += 1;
        let step_end = inputs.is_some();
        if step_end {
            self.t_last = t;
        }
        let az = y[3].abs();
        r.max_abs_zeta = r.max_abs_zeta.max(az);
        if az >= FRAC_PI_2 || az.is_nan() {
            r.zeta_violation.get_or_insert(t);
        }
        match lyapunov(&Spherical::from_array(*y), g) {
            Ok(v) => {
                let ratio = v / r.v0 * (2.0 * r.c * t).exp();
                if ratio > r.max_bound_ratio || ratio.is_nan() {
                    r.max_bound_ratio = ratio;
                    r.t_max_bound_ratio = t;
                }
                if self.exp_bound && (ratio > self.limit || ratio.is_nan()) {
                    r.bound_violation.get_or_insert((t, ratio));
                }
                if step_end {
                    if v > self.v_prev * (1.0 + self.v_mono_tol) || v.is_nan() {
                        r.v_increases += 1;
                        r.first_v_increase.get_or_insert(t);
                    }
                    if self.v_prev.is_finite() && self.v_prev > 0.0 {
                        r.max_v_increase = r.max_v_increase.max(v / self.v_prev - 1.0);
                    }
                    self.v_prev = v;
                }
            }
            Err(LawError::OutsideDomain { .. }) => {
                r.zeta_violation.get_or_insert(t);
            }
            Err(_) => {
                if self.exp_bound {
                    r.bound_violation.get_or_insert((t, f64::NAN));
                }
            }
        }
        let k = metric_d(y) / self.m0 * (r.c * t).exp();
        if k > r.max_k {
            r.max_k = k;
            r.t_max_k = t;
        }
        if let Some(Ok(u)) = inputs {
            r.peak_v = r.peak_v.max(u[0].abs());
            r.peak_q = r.peak_q.max(u[1].abs());
            r.peak_r = r.peak_r.max((u[2] * y[4].cos()).abs());
            if let Some(b) = &self.bounds {
                let e = b.excess(u, y[4].cos());
                r.max_input_excess = nan_max(r.max_input_excess, e);
                if e > INPUT_TOL || e.is_nan() {
                    r.input_violations += 1;
                    r.first_input_violation.get_or_insert(t);
                }
            }
        }
    }
}
