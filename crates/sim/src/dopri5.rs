//! The adaptive Dormand–Prince steppers.
//!
//! [`Method::Dopri5`]: FSAL, PI step-size control, Hairer's initial step
//! selection and the 4th-order continuous extension. Coefficients and
//! control constants are those of Hairer's `dopri5.f` (Hairer, Nørsett,
//! Wanner, *Solving Ordinary Differential Equations I*, 2nd ed., §II.4–II.6):
//! `safe = 0.9`, step ratio in `[0.2, 10]`, PI exponents
//! `alpha = 0.2 - 0.75 beta`, `beta = 0.04`.
//!
//! [`Method::Dop853`]: the 12-stage 8th-order pair of `dop853.f` (tableau in
//! [`crate::dop853`]), step-size control as SciPy's `DOP853`
//! (`h_new = h * clamp(0.9 err^(-1/8), 0.2, 10)`, no increase right after a
//! rejection), `hinit` with exponent 1/8, and the 7th-order continuous
//! extension whose 3 extra stages are evaluated lazily
//! ([`Integrator::prepare_dense`]).
//!
//! [`Method::Rodas4`]: the Rosenbrock method of `rodas.f` (coefficients in
//! [`crate::rodas`]) with a forward-difference Jacobian and nalgebra's LU
//! (partial pivoting) of `I / (h gamma) - J`. [`Method::Auto`] runs DOP853
//! and switches to RODAS once the problem looks stiff.

use crate::dop853;
use crate::error::{InvalidInput, SimError};
use crate::field::VectorField;
use crate::options::{Method, Options};
use crate::rodas;
use crate::stats::Stats;
use nalgebra::{DMatrix, SMatrix, SVector, LU};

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
// DOP853 step-size control (SciPy `rk.py`): `h_new = h * fac`,
// `fac = clamp(SAFE * err^(-1/8), FAC_MIN, FAC_MAX)`.
const EXPO_853: f64 = -1.0 / 8.0;
/// [`Method::Auto`]: `dop853.f`'s stiffness threshold on `h * lambda`.
const STIFF_HLAMB: f64 = 6.1;
/// [`Method::Auto`]: positive stiffness tests that trigger the switch.
const STIFF_COUNT: u32 = 15;
/// [`Method::Auto`]: consecutive negative tests that reset the count.
const NONSTIFF_RESET: u32 = 6;
/// [`Method::Auto`]: an accepted step shorter than this times the time
/// scale counts as "small".
const AUTO_H_REL: f64 = 1e-8;
/// [`Method::Auto`]: consecutive small accepted steps that trigger the switch.
const AUTO_SMALL_STEPS: u32 = 50;
/// Relative increment of the forward-difference Jacobian.
const SQRT_EPS: f64 = 1.490_116_119_384_765_6e-8;
/// Floor of `|y_j|` (and of `|t|` relative to the time scale) in the increment.
const JAC_FLOOR: f64 = 1e-5;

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

/// An adaptive integrator for a state `[f64; N]`: Dormand–Prince 5(4) or
/// 8(5,3), the Rosenbrock method RODAS, or DOP853 with a switch to RODAS,
/// chosen by [`Options::method`].
///
/// Low-level, step-by-step interface; the drivers [`solve`](crate::solve)
/// and [`simulate_zoh`](crate::simulate_zoh) are built on it. The field is
/// passed to every call rather than stored, so that a caller may switch
/// fields (e.g. a new held input) and call [`Integrator::restart`].
///
/// Usage: [`Integrator::new`], then [`Integrator::start`] once, then
/// [`Integrator::step`] repeatedly; after each step [`Integrator::dense`]
/// evaluates the continuous extension on `[t_prev, t]`. With
/// [`Method::Dop853`] call [`Integrator::prepare_dense`] (same field as the
/// step) before [`Integrator::dense`] to get the 7th-order extension.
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
    /// Dense-output coefficients of the last accepted step (DOPRI5).
    rcont: [[f64; N]; 5],
    /// DOP853: stages `0..=12` of the last accepted step, and `13..=15`
    /// once [`Integrator::prepare_dense`] has evaluated them.
    k: [[f64; N]; 16],
    /// DOP853: state at `t_prev`.
    y_prev: [f64; N],
    /// DOP853: continuous-extension coefficients `F_0..F_6` of the last
    /// accepted step (`F_3..F_6` zero until prepared).
    fcont: [[f64; N]; 7],
    /// DOP853: whether `prepare_dense` ran for the last accepted step.
    dense_prepared: bool,
    /// The method taking the next steps (never [`Method::Auto`]).
    active: Method,
    /// The method that took the last accepted step (selects `dense`).
    dense_method: Method,
    /// RODAS: `df/dy` at `(t, y)` (valid if `jac_valid`).
    jac: SMatrix<f64, N, N>,
    /// RODAS: `df/dt` at `(t, y)`.
    dfdt: [f64; N],
    /// RODAS: whether `jac` and `dfdt` belong to the current `(t, y)` and field.
    jac_valid: bool,
    /// RODAS: Gustafsson controller memory (last accepted `h` and error).
    hacc: f64,
    erracc: f64,
    rodas_first: bool,
    /// Time scale `t_bound - t0` of `start` (Jacobian `t` increment, `Auto`).
    time_scale: f64,
    /// `Auto`: positive stiffness tests, consecutive negative ones,
    /// consecutive small steps, and whether the switch is due.
    iasti: u32,
    nonsti: u32,
    small_steps: u32,
    switch_pending: bool,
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
            k: [[0.0; N]; 16],
            y_prev: y0,
            fcont: [[0.0; N]; 7],
            dense_prepared: true,
            active: match opts.method {
                Method::Auto => Method::Dop853,
                m => m,
            },
            dense_method: match opts.method {
                Method::Auto => Method::Dop853,
                m => m,
            },
            jac: SMatrix::zeros(),
            dfdt: [0.0; N],
            jac_valid: false,
            hacc: 0.0,
            erracc: 1.0,
            rodas_first: true,
            time_scale: 1.0,
            iasti: 0,
            nonsti: 0,
            small_steps: 0,
            switch_pending: false,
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

    /// The method taking the next step: [`Options::method`], except that
    /// with [`Method::Auto`] it is [`Method::Dop853`] until the switch and
    /// [`Method::Rodas4`] after it (the switch happens at the start of the
    /// next [`Integrator::step`] after the test fired).
    #[must_use]
    pub fn active_method(&self) -> Method {
        if self.switch_pending {
            Method::Rodas4
        } else {
            self.active
        }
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
        self.time_scale = t_bound - t;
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
        self.jac_valid = false;
        self.rodas_first = true;
        Ok(())
    }

    /// Hairer's `hinit`: `h0 = 0.01 * ||y0|| / ||f0||`, one explicit Euler
    /// step to estimate the second derivative, `h1 = (0.01 / max(||f'||, ||f0||))^(1/5)`,
    /// `h = min(100 h0, h1, h_max, span)`. Norms are unscaled sums of squares
    /// of `v_i / (atol + rtol |y0_i|)`, as in `dopri5.f`. For DOP853 the
    /// exponent is 1/8 instead of 1/5 (`dop853.f`, `iord = 8`).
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
            let order = match self.active {
                Method::Dopri5 => 5.0,
                Method::Dop853 | Method::Auto => 8.0,
                Method::Rodas4 => 4.0,
            };
            (0.01 / der12).powf(1.0 / order)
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
        if self.switch_pending {
            self.switch_pending = false;
            self.active = Method::Rodas4;
            self.jac_valid = false;
            self.rodas_first = true;
            self.last_rejected = false;
            self.stats.stiff_switch_t = Some(self.t);
        }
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

            let accepted = match self.active {
                Method::Dopri5 => self.attempt_dopri5(field, h, t_new, h_prop, last)?,
                Method::Dop853 | Method::Auto => {
                    self.attempt_dop853(field, h, t_new, h_prop, last)?
                }
                Method::Rodas4 => self.attempt_rodas4(field, h, t_new, h_prop, last)?,
            };
            if accepted {
                return Ok(());
            }
        }
    }

    /// One DOPRI5 trial step of size `h` from `(t, y)`; `Ok(true)` if accepted
    /// (state advanced), `Ok(false)` if rejected (`self.h` shrunk).
    fn attempt_dopri5<F: VectorField<N>>(
        &mut self,
        field: &mut F,
        h: f64,
        t_new: f64,
        h_prop: f64,
        last: bool,
    ) -> Result<bool, SimError<F::Error>> {
        let n = N as f64;
        let (rtol, atol) = (self.opts.rtol, self.opts.atol);
        let t = self.t;
        {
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
                return Ok(false);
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
                self.dense_method = Method::Dopri5;
                self.t_prev = t;
                self.h_last = h;
                self.t = t_new;
                self.y = y_new;
                self.f = k7;
                self.h = h_new;
                self.last_rejected = false;
                self.stats.accepted_steps += 1;
                return Ok(true);
            }
            self.stats.rejected_steps += 1;
            self.last_rejected = true;
            self.h = h / (1.0 / FAC_MIN).min(fac11 / SAFE);
            Ok(false)
        }
    }

    /// One DOP853 trial step of size `h` from `(t, y)` (12 field
    /// evaluations: stages 1..=11 and `f(t_new, y_new)`); `Ok(true)` if
    /// accepted (state advanced), `Ok(false)` if rejected (`self.h` shrunk).
    fn attempt_dop853<F: VectorField<N>>(
        &mut self,
        field: &mut F,
        h: f64,
        t_new: f64,
        h_prop: f64,
        last: bool,
    ) -> Result<bool, SimError<F::Error>> {
        let (rtol, atol) = (self.opts.rtol, self.opts.atol);
        let t = self.t;
        let y = self.y;
        let mut k = [[0.0; N]; dop853::N_STAGES + 1];
        k[0] = self.f;
        for s in 1..dop853::N_STAGES {
            let ys = dop853::stage_state(&y, h, &k, s);
            k[s] = self.eval(field, t + dop853::C[s] * h, &ys)?;
        }
        let y_new = dop853::stage_state(&y, h, &k, dop853::N_STAGES);
        let f_new = self.eval(field, t_new, &y_new)?;
        k[dop853::N_STAGES] = f_new;
        let err = dop853::error_norm(&k, h, &y, &y_new, rtol, atol);

        if !(all_finite(&y_new) && all_finite(&f_new) && !err.is_nan()) {
            self.stats.rejected_steps += 1;
            self.last_rejected = true;
            self.last_nonfinite = true;
            self.h = h_prop * NONFINITE_SHRINK;
            return Ok(false);
        }
        self.last_nonfinite = false;

        if err <= 1.0 {
            let mut fac = if err == 0.0 {
                FAC_MAX
            } else {
                (SAFE * err.powf(EXPO_853)).min(FAC_MAX)
            };
            if self.last_rejected {
                fac = fac.min(1.0);
            }
            let mut h_new = (h * fac).min(self.opts.h_max);
            if last && h < h_prop {
                // The step was shortened only to hit t_bound; do not let
                // that shrink the next proposal.
                h_new = h_new.max(h_prop.min(self.opts.h_max));
            }
            // Continuous extension: the cubic Hermite part now, the
            // 7th-order terms in `prepare_dense`.
            let f_old = &k[0];
            let mut fc = [[0.0; N]; 7];
            for i in 0..N {
                let dy = y_new[i] - y[i];
                fc[0][i] = dy;
                fc[1][i] = h * f_old[i] - dy;
                fc[2][i] = 2.0 * dy - h * (f_new[i] + f_old[i]);
            }
            if self.opts.method == Method::Auto {
                self.stiffness_test(&k, h, &y, &y_new);
            }
            self.fcont = fc;
            self.dense_method = Method::Dop853;
            self.k[..=dop853::N_STAGES].copy_from_slice(&k);
            self.dense_prepared = false;
            self.y_prev = y;
            self.t_prev = t;
            self.h_last = h;
            self.t = t_new;
            self.y = y_new;
            self.f = f_new;
            self.h = h_new;
            self.last_rejected = false;
            self.stats.accepted_steps += 1;
            return Ok(true);
        }
        self.stats.rejected_steps += 1;
        self.last_rejected = true;
        self.h = h * (SAFE * err.powf(EXPO_853)).max(FAC_MIN);
        Ok(false)
    }

    /// `Auto`: `dop853.f`'s stiffness test on an accepted DOP853 step
    /// (`k`: its stages, `k[11]` at the `c = 1` stage state, `k[12]` =
    /// `f(t_new, y_new)`), and the small-step test; sets `switch_pending`.
    fn stiffness_test(&mut self, k: &[[f64; N]], h: f64, y: &[f64; N], y_new: &[f64; N]) {
        let y12 = dop853::stage_state(y, h, k, dop853::N_STAGES - 1);
        let mut stnum = 0.0;
        let mut stden = 0.0;
        for i in 0..N {
            stnum += (k[dop853::N_STAGES][i] - k[dop853::N_STAGES - 1][i]).powi(2);
            stden += (y_new[i] - y12[i]).powi(2);
        }
        if stden > 0.0 && h.abs() * (stnum / stden).sqrt() > STIFF_HLAMB {
            self.nonsti = 0;
            self.iasti += 1;
        } else {
            self.nonsti += 1;
            if self.nonsti == NONSTIFF_RESET {
                self.iasti = 0;
            }
        }
        if h < AUTO_H_REL * self.time_scale {
            self.small_steps += 1;
        } else {
            self.small_steps = 0;
        }
        if self.iasti >= STIFF_COUNT || self.small_steps >= AUTO_SMALL_STEPS {
            self.switch_pending = true;
        }
    }

    /// RODAS: the floor of `|y_j|` in the Jacobian increment: `atol / rtol`
    /// (the magnitude below which the absolute tolerance dominates), or
    /// `1e-5` if that is 0.
    fn jac_floor(&self) -> f64 {
        let r = self.opts.atol / self.opts.rtol;
        if r > 0.0 {
            r
        } else {
            JAC_FLOOR
        }
    }

    /// RODAS: forward-difference `df/dy` (column `j` with increment
    /// `sqrt(eps) * max(|y_j|, atol / rtol)`) and `df/dt` (increment
    /// `sqrt(eps) * max(|t|, 1e-5 * time_scale)`) at `(t, y)` from
    /// `f(t, y)`; `N + 1` field evaluations.
    fn jacobian<F: VectorField<N>>(&mut self, field: &mut F) -> Result<(), SimError<F::Error>> {
        let (t, y, f0) = (self.t, self.y, self.f);
        let floor = self.jac_floor();
        for j in 0..N {
            let mut yp = y;
            yp[j] = y[j] + SQRT_EPS * y[j].abs().max(floor);
            let d = yp[j] - y[j];
            let fp = self.eval(field, t, &yp)?;
            for i in 0..N {
                self.jac[(i, j)] = (fp[i] - f0[i]) / d;
            }
        }
        let tp = t + SQRT_EPS * t.abs().max(JAC_FLOOR * self.time_scale);
        let ft = self.eval(field, tp, &y)?;
        let dt = tp - t;
        for i in 0..N {
            self.dfdt[i] = (ft[i] - f0[i]) / dt;
        }
        self.stats.jacobian_evals += 1;
        if !(self.jac.iter().all(|v| v.is_finite()) && all_finite(&self.dfdt)) {
            return Err(SimError::NonFiniteState { t });
        }
        self.jac_valid = true;
        Ok(())
    }

    /// One RODAS trial step of size `h` from `(t, y)` (a Jacobian if the
    /// current one is stale, one LU, 5 field evaluations, and
    /// `f(t_new, y_new)` on acceptance); `Ok(true)` if accepted (state
    /// advanced), `Ok(false)` if rejected (`self.h` shrunk).
    fn attempt_rodas4<F: VectorField<N>>(
        &mut self,
        field: &mut F,
        h: f64,
        t_new: f64,
        h_prop: f64,
        last: bool,
    ) -> Result<bool, SimError<F::Error>> {
        use rodas::*;
        if !self.jac_valid {
            self.jacobian(field)?;
        }
        let (rtol, atol) = (self.opts.rtol, self.opts.atol);
        let (t, y, f0) = (self.t, self.y, self.f);
        let fac = 1.0 / (h * GAMMA);
        let w = DMatrix::from_fn(N, N, |i, j| {
            if i == j {
                fac - self.jac[(i, j)]
            } else {
                -self.jac[(i, j)]
            }
        });
        let lu = LU::new(w);
        self.stats.lu_decompositions += 1;
        if !lu.is_invertible() {
            self.stats.rejected_steps += 1;
            self.last_rejected = true;
            self.h = 0.5 * h_prop;
            return Ok(false);
        }
        let solve = |rhs: [f64; N]| -> [f64; N] {
            let mut b = SVector::<f64, N>::from(rhs);
            // Invertibility was checked above.
            let _ = lu.solve_mut(&mut b);
            b.into()
        };
        let dt = self.dfdt;
        let hi = 1.0 / h;
        let stage_rhs = |fs: &[f64; N], d: f64, terms: &[(f64, &[f64; N])]| -> [f64; N] {
            let c = lin(terms);
            let mut r = [0.0; N];
            for i in 0..N {
                r[i] = fs[i] + h * d * dt[i] + hi * c[i];
            }
            r
        };
        let add = |a: &[f64; N], b: &[f64; N]| -> [f64; N] {
            let mut r = *a;
            for i in 0..N {
                r[i] += b[i];
            }
            r
        };
        let k1 = solve(stage_rhs(&f0, D1, &[]));
        let y2 = add(&y, &lin(&[(A21, &k1)]));
        let f2 = self.eval(field, t + C2 * h, &y2)?;
        let k2 = solve(stage_rhs(&f2, D2, &[(C21, &k1)]));
        let y3 = add(&y, &lin(&[(A31, &k1), (A32, &k2)]));
        let f3 = self.eval(field, t + C3 * h, &y3)?;
        let k3 = solve(stage_rhs(&f3, D3, &[(C31, &k1), (C32, &k2)]));
        let y4 = add(&y, &lin(&[(A41, &k1), (A42, &k2), (A43, &k3)]));
        let f4 = self.eval(field, t + C4 * h, &y4)?;
        let k4 = solve(stage_rhs(&f4, D4, &[(C41, &k1), (C42, &k2), (C43, &k3)]));
        let y5 = add(&y, &lin(&[(A51, &k1), (A52, &k2), (A53, &k3), (A54, &k4)]));
        let f5 = self.eval(field, t_new, &y5)?;
        let k5 = solve(stage_rhs(
            &f5,
            0.0,
            &[(C51, &k1), (C52, &k2), (C53, &k3), (C54, &k4)],
        ));
        let y_emb = add(&y5, &k5);
        let f6 = self.eval(field, t_new, &y_emb)?;
        let k6 = solve(stage_rhs(
            &f6,
            0.0,
            &[(C61, &k1), (C62, &k2), (C63, &k3), (C64, &k4), (C65, &k5)],
        ));
        let y_new = add(&y_emb, &k6);

        let mut err = 0.0;
        for i in 0..N {
            let sk = atol + rtol * y[i].abs().max(y_new[i].abs());
            err += (k6[i] / sk).powi(2);
        }
        let err = if N == 0 { 0.0 } else { (err / N as f64).sqrt() };
        if !all_finite(&y_new) || err.is_nan() {
            self.stats.rejected_steps += 1;
            self.last_rejected = true;
            self.last_nonfinite = true;
            self.h = h_prop * NONFINITE_SHRINK;
            return Ok(false);
        }
        let mut fac = (err.powf(0.25) / SAFE).clamp(FAC2, FAC1);
        if err > 1.0 {
            self.last_nonfinite = false;
            self.stats.rejected_steps += 1;
            self.last_rejected = true;
            self.h = h / fac;
            return Ok(false);
        }
        let f_new = self.eval(field, t_new, &y_new)?;
        if !all_finite(&f_new) {
            self.stats.rejected_steps += 1;
            self.last_rejected = true;
            self.last_nonfinite = true;
            self.h = h_prop * NONFINITE_SHRINK;
            return Ok(false);
        }
        self.last_nonfinite = false;
        // Gustafsson's predictive controller (`rodas.f`, `PRED`).
        if !self.rodas_first {
            let facgus =
                ((self.hacc / h) * (err * err / self.erracc).powf(0.25) / SAFE).clamp(FAC2, FAC1);
            fac = fac.max(facgus);
        }
        self.rodas_first = false;
        self.hacc = h;
        self.erracc = err.max(1e-2);
        let mut h_new = (h / fac).min(self.opts.h_max);
        if self.last_rejected {
            h_new = h_new.min(h);
        }
        if last && h < h_prop {
            // The step was shortened only to hit t_bound; do not let that
            // shrink the next proposal.
            h_new = h_new.max(h_prop.min(self.opts.h_max));
        }
        let ks = [&k1, &k2, &k3, &k4, &k5];
        let mut rc = [[0.0; N]; 5];
        rc[0] = y;
        rc[1] = y_new;
        for i in 0..N {
            let (mut q2, mut q3) = (0.0, 0.0);
            for (j, k) in ks.iter().enumerate() {
                q2 += DENSE2[j] * k[i];
                q3 += DENSE3[j] * k[i];
            }
            rc[2][i] = q2;
            rc[3][i] = q3;
        }
        self.rcont = rc;
        self.dense_method = Method::Rodas4;
        self.jac_valid = false;
        self.t_prev = t;
        self.h_last = h;
        self.t = t_new;
        self.y = y_new;
        self.f = f_new;
        self.h = h_new;
        self.last_rejected = false;
        self.stats.accepted_steps += 1;
        Ok(true)
    }

    /// Readies the full continuous extension of the last accepted step.
    ///
    /// With [`Method::Dop853`] this evaluates the 3 extra stages of the
    /// 7th-order extension (3 field evaluations, once per step; later calls
    /// for the same step are free). `field` must be the field the step was
    /// taken with (call it before [`Integrator::restart`] switches fields).
    /// Without it, [`Integrator::dense`] returns the cubic Hermite
    /// interpolant of the step's end values and derivatives (3rd order).
    /// If an extra stage comes out non-finite, the step keeps the cubic
    /// Hermite interpolant.
    ///
    /// With [`Method::Dopri5`], or before the first step, this does nothing.
    ///
    /// # Errors
    /// [`SimError::Field`] if the field fails.
    pub fn prepare_dense<F: VectorField<N>>(
        &mut self,
        field: &mut F,
    ) -> Result<(), SimError<F::Error>> {
        if self.dense_prepared || self.dense_method != Method::Dop853 || self.h_last == 0.0 {
            return Ok(());
        }
        let (t0, h) = (self.t_prev, self.h_last);
        for s in dop853::N_STAGES + 1..16 {
            let ys = dop853::stage_state(&self.y_prev, h, &self.k, s);
            let ks = self.eval(field, t0 + dop853::C[s] * h, &ys)?;
            self.k[s] = ks;
        }
        self.dense_prepared = true;
        if self.k[dop853::N_STAGES + 1..].iter().all(all_finite) {
            let tail = dop853::dense_tail(&self.k, h);
            self.fcont[3..].copy_from_slice(&tail);
        }
        Ok(())
    }

    /// Whether [`Integrator::dense`] currently gives the method's full-order
    /// continuous extension: always with [`Method::Dopri5`] and
    /// [`Method::Rodas4`]; with
    /// [`Method::Dop853`] once [`Integrator::prepare_dense`] ran for the
    /// last accepted step (or before the first step).
    #[must_use]
    pub fn dense_ready(&self) -> bool {
        self.dense_method != Method::Dop853 || self.dense_prepared
    }

    /// Evaluates the continuous extension of the last accepted step at `t`
    /// (meaningful for `t` in `[t_prev, t]`; extrapolates outside): 4th order
    /// with [`Method::Dopri5`], 7th order with [`Method::Dop853`] after
    /// [`Integrator::prepare_dense`] (cubic Hermite before it), 3rd order
    /// (`rodas.f`'s continuous extension) with [`Method::Rodas4`]; with
    /// [`Method::Auto`] that of the method that took the step. Before the
    /// first step returns the initial state. Costs no field evaluation.
    #[must_use]
    pub fn dense(&self, t: f64) -> [f64; N] {
        if self.h_last == 0.0 {
            return self.y;
        }
        let s = (t - self.t_prev) / self.h_last;
        if self.dense_method == Method::Rodas4 {
            let s1 = 1.0 - s;
            let rc = &self.rcont;
            let mut out = [0.0; N];
            for (i, o) in out.iter_mut().enumerate() {
                *o = rc[0][i] * s1 + s * (rc[1][i] + s1 * (rc[2][i] + s * rc[3][i]));
            }
            return out;
        }
        if self.dense_method == Method::Dop853 {
            let s1 = 1.0 - s;
            let (f, y0) = (&self.fcont, &self.y_prev);
            let mut out = [0.0; N];
            for (i, o) in out.iter_mut().enumerate() {
                let mut v = f[6][i];
                v = f[5][i] + s * v;
                v = f[4][i] + s1 * v;
                v = f[3][i] + s * v;
                v = f[2][i] + s1 * v;
                v = f[1][i] + s * v;
                v = f[0][i] + s1 * v;
                *o = y0[i] + s * v;
            }
            return out;
        }
        let s1 = 1.0 - s;
        let rc = &self.rcont;
        let mut out = [0.0; N];
        for (i, o) in out.iter_mut().enumerate() {
            *o = rc[0][i] + s * (rc[1][i] + s1 * (rc[2][i] + s * (rc[3][i] + s1 * rc[4][i])));
        }
        out
    }
}
