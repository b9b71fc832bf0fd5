//! The Dormand–Prince 5(4) stepper: FSAL, PI step-size control, Hairer's
//! initial step selection and the 4th-order continuous extension.
//!
//! Coefficients and control constants are those of Hairer's `dopri5.f`
//! (Hairer, Nørsett, Wanner, *Solving Ordinary Differential Equations I*,
//! 2nd ed., §II.4–II.6): `safe = 0.9`, step ratio in `[0.2, 10]`,
//! PI exponents `alpha = 0.2 - 0.75 beta`, `beta = 0.04`.

use crate::error::{InvalidInput, SimError};
use crate::field::VectorField;
use crate::options::Options;
use crate::stats::Stats;

// Butcher tableau (Dormand & Prince 1980).
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
// Error coefficients: 5th-order minus embedded 4th-order weights.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense output (Hairer's `dopri5.f`, continuous extension of order 4).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

// Step-size control.
const SAFE: f64 = 0.9;
const FAC_MIN: f64 = 0.2; // h_new >= 0.2 h
const FAC_MAX: f64 = 10.0; // h_new <= 10 h
const BETA: f64 = 0.04;
const EXPO1: f64 = 0.2 - BETA * 0.75;
/// Shrink factor after a trial step that produced non-finite values.
const NONFINITE_SHRINK: f64 = 0.1;

fn all_finite<const N: usize>(v: &[f64; N]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// `y + h * sum_j a_j k_j` for the stages used.
#[inline]
fn combine<const N: usize>(y: &[f64; N], h: f64, terms: &[(f64, &[f64; N])]) -> [f64; N] {
    let mut out = *y;
    for (i, o) in out.iter_mut().enumerate() {
        let mut s = 0.0;
        for (a, k) in terms {
            s += a * k[i];
        }
        *o += h * s;
    }
    out
}

/// An adaptive Dormand–Prince 5(4) integrator for a state `[f64; N]`.
///
/// Low-level, step-by-step interface; the drivers [`solve`](crate::solve)
/// and [`simulate_zoh`](crate::simulate_zoh) are built on it. The field is
/// passed to every call rather than stored, so that a caller may switch
/// fields (e.g. a new held input) and call [`Integrator::restart`].
///
/// Usage: [`Integrator::new`], then [`Integrator::start`] once, then
/// [`Integrator::step`] repeatedly; after each step [`Integrator::dense`]
/// evaluates the continuous extension on `[t_prev, t]`.
#[derive(Debug, Clone)]
pub struct Integrator<const N: usize> {
    opts: Options,
    t: f64,
    y: [f64; N],
    /// `f(t, y)` (first-same-as-last).
    f: [f64; N],
    /// Proposed size of the next step (0 before `start`).
    h: f64,
    facold: f64,
    started: bool,
    last_rejected: bool,
    last_nonfinite: bool,
    t_prev: f64,
    h_last: f64,
    /// Dense-output coefficients of the last accepted step.
    rcont: [[f64; N]; 5],
    stats: Stats,
}

impl<const N: usize> Integrator<N> {
    /// A new integrator at `(t0, y0)`.
    ///
    /// # Errors
    /// [`SimError::Invalid`] for invalid options or a non-finite `t0`;
    /// [`SimError::NonFiniteState`] for a non-finite `y0`.
    pub fn new<E>(t0: f64, y0: [f64; N], opts: &Options) -> Result<Self, SimError<E>> {
        opts.validate()?;
        if !t0.is_finite() {
            return Err(InvalidInput::new("t0 must be finite").into());
        }
        if !all_finite(&y0) {
            return Err(SimError::NonFiniteState { t: t0 });
        }
        Ok(Self {
            opts: *opts,
            t: t0,
            y: y0,
            f: [0.0; N],
            h: 0.0,
            facold: 1e-4,
            started: false,
            last_rejected: false,
            last_nonfinite: false,
            t_prev: t0,
            h_last: 0.0,
            rcont: [y0, [0.0; N], [0.0; N], [0.0; N], [0.0; N]],
            stats: Stats::default(),
        })
    }

    /// Current time.
    #[must_use]
    pub fn t(&self) -> f64 {
        self.t
    }

    /// Current state.
    #[must_use]
    pub fn y(&self) -> &[f64; N] {
        &self.y
    }

    /// Start of the last accepted step (equals [`Integrator::t`] before the first step).
    #[must_use]
    pub fn t_prev(&self) -> f64 {
        self.t_prev
    }

    /// Step size the controller proposes for the next step (0 before [`Integrator::start`]).
    #[must_use]
    pub fn proposed_step(&self) -> f64 {
        self.h
    }

    /// Counters accumulated so far.
    #[must_use]
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// The options in use.
    #[must_use]
    pub fn options(&self) -> &Options {
        &self.opts
    }

    fn eval<F: VectorField<N>>(
        &mut self,
        field: &mut F,
        t: f64,
        y: &[f64; N],
    ) -> Result<[f64; N], SimError<F::Error>> {
        self.stats.field_evals += 1;
        field
            .eval(t, y)
            .map_err(|source| SimError::Field { t, source })
    }

    /// Evaluates `f(t0, y0)` and chooses the first step size with Hairer's
    /// `hinit` (one extra field evaluation), limited to `t_bound - t0`.
    ///
    /// # Errors
    /// [`SimError::Field`] if the field fails; [`SimError::NonFiniteState`]
    /// if `f(t0, y0)` is not finite; [`SimError::Invalid`] if
    /// `t_bound <= t0` or if already started.
    pub fn start<F: VectorField<N>>(
        &mut self,
        field: &mut F,
        t_bound: f64,
    ) -> Result<(), SimError<F::Error>> {
        if self.started {
            return Err(InvalidInput::new("Integrator::start called twice").into());
        }
        if t_bound.is_nan() || t_bound <= self.t {
            return Err(InvalidInput::new("t_bound must be greater than t0").into());
        }
        let (t, y) = (self.t, self.y);
        let f0 = self.eval(field, t, &y)?;
        if !all_finite(&f0) {
            return Err(SimError::NonFiniteState { t });
        }
        self.f = f0;
        self.started = true;
        self.h = self.hinit(field, t_bound - t)?;
        Ok(())
    }

    /// Re-evaluates `f(t, y)` at the current point after the caller changed
    /// the field (a discontinuity, e.g. a new zero-order-hold input); keeps
    /// the proposed step size and resets the PI controller memory. One field
    /// evaluation. Calls [`Integrator::start`] semantics (with `hinit`) if not
    /// yet started — in that case `t_bound` is used to bound the first step.
    ///
    /// # Errors
    /// As [`Integrator::start`].
    pub fn restart<F: VectorField<N>>(
        &mut self,
        field: &mut F,
        t_bound: f64,
    ) -> Result<(), SimError<F::Error>> {
        if !self.started {
            return self.start(field, t_bound);
        }
        let (t, y) = (self.t, self.y);
        let f0 = self.eval(field, t, &y)?;
        if !all_finite(&f0) {
            return Err(SimError::NonFiniteState { t });
        }
        self.f = f0;
        self.facold = 1e-4;
        self.last_rejected = false;
        Ok(())
    }

    /// Hairer's `hinit`: `h0 = 0.01 * ||y0|| / ||f0||`, one explicit Euler
    /// step to estimate the second derivative, `h1 = (0.01 / max(||f'||, ||f0||))^(1/5)`,
    /// `h = min(100 h0, h1, h_max, span)`. Norms are unscaled sums of squares
    /// of `v_i / (atol + rtol |y0_i|)`, as in `dopri5.f`.
    fn hinit<F: VectorField<N>>(
        &mut self,
        field: &mut F,
        span: f64,
    ) -> Result<f64, SimError<F::Error>> {
        let (t, y0, f0) = (self.t, self.y, self.f);
        let (rtol, atol) = (self.opts.rtol, self.opts.atol);
        let hmax = self.opts.h_max.min(span);
        let mut dnf = 0.0;
        let mut dny = 0.0;
        for i in 0..N {
            let sk = atol + rtol * y0[i].abs();
            dnf += (f0[i] / sk).powi(2);
            dny += (y0[i] / sk).powi(2);
        }
        let mut h = if dnf <= 1e-10 || dny <= 1e-10 {
            1e-6
        } else {
            (dny / dnf).sqrt() * 0.01
        };
        h = h.min(hmax);
        if h.is_nan() || h <= 0.0 {
            h = hmax;
        }
        let y1 = combine(&y0, h, &[(1.0, &f0)]);
        let f1 = self.eval(field, t + h, &y1)?;
        if !all_finite(&f1) {
            // The Euler probe left the field's finite region: start small and
            // let the step rejection shrink further if needed.
            return Ok((h * 1e-3).max(f64::MIN_POSITIVE));
        }
        let mut der2 = 0.0;
        for i in 0..N {
            let sk = atol + rtol * y0[i].abs();
            der2 += ((f1[i] - f0[i]) / sk).powi(2);
        }
        let der2 = der2.sqrt() / h;
        let der12 = der2.abs().max(dnf.sqrt());
        let h1 = if der12 <= 1e-15 {
            (h * 1e-3).max(1e-6)
        } else {
            (0.01 / der12).powf(1.0 / 5.0)
        };
        Ok((100.0 * h).min(h1).min(hmax))
    }

    /// Advances by one accepted step, never beyond `t_bound` (the step is
    /// shortened to land exactly on `t_bound` when it would reach within
    /// 1% of a step past it). Rejected trial steps are retried internally.
    /// Trial steps producing non-finite values are rejected and the step is
    /// shrunk tenfold.
    ///
    /// # Errors
    /// [`SimError::Field`] as soon as the field fails;
    /// [`SimError::StepSizeUnderflow`], [`SimError::NonFiniteState`] (when
    /// the last rejected trial was non-finite) or
    /// [`SimError::TooManySteps`]; [`SimError::Invalid`] if not started or
    /// `t_bound <= t`.
    pub fn step<F: VectorField<N>>(
        &mut self,
        field: &mut F,
        t_bound: f64,
    ) -> Result<(), SimError<F::Error>> {
        if !self.started {
            return Err(InvalidInput::new("Integrator::step called before start").into());
        }
        if t_bound.is_nan() || t_bound <= self.t {
            return Err(InvalidInput::new("t_bound must be greater than t").into());
        }
        let n = N as f64;
        let (rtol, atol) = (self.opts.rtol, self.opts.atol);
        loop {
            let t = self.t;
            if self.stats.accepted_steps + self.stats.rejected_steps >= self.opts.max_steps {
                return Err(SimError::TooManySteps { t });
            }
            let h_prop = self.h.min(self.opts.h_max);
            if h_prop < self.opts.h_min || 0.1 * h_prop <= t.abs() * f64::EPSILON {
                return Err(if self.last_nonfinite {
                    SimError::NonFiniteState { t }
                } else {
                    SimError::StepSizeUnderflow { t, h: h_prop }
                });
            }
            let last = t + 1.01 * h_prop >= t_bound;
            let h = if last { t_bound - t } else { h_prop };
            let t_new = if last { t_bound } else { t + h };

            let y = self.y;
            let k1 = self.f;
            let y2 = combine(&y, h, &[(A21, &k1)]);
            let k2 = self.eval(field, t + C2 * h, &y2)?;
            let y3 = combine(&y, h, &[(A31, &k1), (A32, &k2)]);
            let k3 = self.eval(field, t + C3 * h, &y3)?;
            let y4 = combine(&y, h, &[(A41, &k1), (A42, &k2), (A43, &k3)]);
            let k4 = self.eval(field, t + C4 * h, &y4)?;
            let y5 = combine(&y, h, &[(A51, &k1), (A52, &k2), (A53, &k3), (A54, &k4)]);
            let k5 = self.eval(field, t + C5 * h, &y5)?;
            let y6 = combine(
                &y,
                h,
                &[(A61, &k1), (A62, &k2), (A63, &k3), (A64, &k4), (A65, &k5)],
            );
            let k6 = self.eval(field, t_new, &y6)?;
            let y_new = combine(
                &y,
                h,
                &[(A71, &k1), (A73, &k3), (A74, &k4), (A75, &k5), (A76, &k6)],
            );
            let k7 = self.eval(field, t_new, &y_new)?;

            let mut err = 0.0;
            for i in 0..N {
                let e = h
                    * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
                let sk = atol + rtol * y[i].abs().max(y_new[i].abs());
                err += (e / sk).powi(2);
            }
            let err = if N == 0 { 0.0 } else { (err / n).sqrt() };

            if !(all_finite(&y_new) && all_finite(&k7) && !err.is_nan()) {
                self.stats.rejected_steps += 1;
                self.last_rejected = true;
                self.last_nonfinite = true;
                self.h = h_prop * NONFINITE_SHRINK;
                continue;
            }
            self.last_nonfinite = false;

            // PI controller (Hairer dopri5.f).
            let fac11 = err.powf(EXPO1);
            let fac = (fac11 / self.facold.powf(BETA) / SAFE).clamp(1.0 / FAC_MAX, 1.0 / FAC_MIN);
            if err <= 1.0 {
                self.facold = err.max(1e-4);
                let mut h_new = (h / fac).min(self.opts.h_max);
                if self.last_rejected {
                    h_new = h_new.min(h);
                }
                if last && h < h_prop {
                    // The step was shortened only to hit t_bound; do not let
                    // that shrink the next proposal.
                    h_new = h_new.max(h_prop.min(self.opts.h_max));
                }
                // Dense output coefficients.
                let mut rc = [[0.0; N]; 5];
                for i in 0..N {
                    let ydiff = y_new[i] - y[i];
                    let bspl = h * k1[i] - ydiff;
                    rc[0][i] = y[i];
                    rc[1][i] = ydiff;
                    rc[2][i] = bspl;
                    rc[3][i] = ydiff - h * k7[i] - bspl;
                    rc[4][i] = h
                        * (D1 * k1[i]
                            + D3 * k3[i]
                            + D4 * k4[i]
                            + D5 * k5[i]
                            + D6 * k6[i]
                            + D7 * k7[i]);
                }
                self.rcont = rc;
                self.t_prev = t;
                self.h_last = h;
                self.t = t_new;
                self.y = y_new;
                self.f = k7;
                self.h = h_new;
                self.last_rejected = false;
                self.stats.accepted_steps += 1;
                return Ok(());
            }
            self.stats.rejected_steps += 1;
            self.last_rejected = true;
            self.h = h / (1.0 / FAC_MIN).min(fac11 / SAFE);
        }
    }

    /// Evaluates the 4th-order continuous extension of the last accepted
    /// step at `t` (meaningful for `t` in `[t_prev, t]`; extrapolates
    /// outside). Before the first step returns the initial state. Costs no
    /// field evaluation.
    #[must_use]
    pub fn dense(&self, t: f64) -> [f64; N] {
        if self.h_last == 0.0 {
            return self.y;
        }
        let s = (t - self.t_prev) / self.h_last;
        let s1 = 1.0 - s;
        let rc = &self.rcont;
        let mut out = [0.0; N];
        for (i, o) in out.iter_mut().enumerate() {
            *o = rc[0][i] + s * (rc[1][i] + s1 * (rc[2][i] + s * (rc[3][i] + s1 * rc[4][i])));
        }
        out
    }
}
