//! The public step-by-step [`Integrator`]: the state every method shares, the
//! step loop (step-size limits, landing on `t_bound`, `max_steps`) and
//! Hairer's `hinit`, dispatching the trial steps and the dense output to one
//! stepper per method ([`crate::dopri5`], [`crate::dop853`],
//! [`crate::rodas`], and [`crate::auto`] for [`Method::Auto`]) through the
//! private [`Stepper`] trait.

use crate::auto::Auto;
use crate::dop853::Dop853;
use crate::dopri5::Dopri5;
use crate::error::{InvalidInput, SimError};
use crate::field::VectorField;
use crate::options::{Method, Options};
use crate::radau::Radau5;
use crate::rodas::Rodas4;
use crate::stats::Stats;

/// Shrink factor after a trial step that produced non-finite values.
pub(crate) const NONFINITE_SHRINK: f64 = 0.1;

pub(crate) fn all_finite<const N: usize>(v: &[f64; N]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// `y + h * sum_j a_j k_j` for the stages used.
#[inline]
pub(crate) fn combine<const N: usize>(
    y: &[f64; N],
    h: f64,
    terms: &[(f64, &[f64; N])],
) -> [f64; N] {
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

/// The next proposal after an accepted step of size `h` from the proposal
/// `h_prop`: `h_new`, except that a step shortened only to land on
/// `t_bound` (`last`) does not shrink the proposal it came from.
pub(crate) fn keep_proposal_if_cut(h_new: f64, h: f64, h_prop: f64, last: bool, h_max: f64) -> f64 {
    if last && h < h_prop {
        h_new.max(h_prop.min(h_max))
    } else {
        h_new
    }
}

/// What every method shares: the current point, its derivative (FSAL), the
/// proposed step, the last accepted step's span, and the counters. A stepper
/// reads it, evaluates the field through [`State::eval`] (which counts), and
/// records the outcome of a trial with [`State::accept`] or a `reject_*`.
#[derive(Debug, Clone)]
pub(crate) struct State<const N: usize> {
    pub(crate) opts: Options,
    pub(crate) t: f64,
    pub(crate) y: [f64; N],
    /// `f(t, y)` (first-same-as-last).
    pub(crate) f: [f64; N],
    /// Proposed size of the next step (0 before `start`).
    pub(crate) h: f64,
    pub(crate) last_rejected: bool,
    /// Whether the last rejected trial produced non-finite values (the
    /// underflow error is then reported as [`SimError::NonFiniteState`]).
    pub(crate) last_nonfinite: bool,
    /// Start and size of the last accepted step (`h_last = 0` before the first).
    pub(crate) t_prev: f64,
    pub(crate) h_last: f64,
    /// Time scale `t_bound - t0` of `start` (RODAS's Jacobian `t` increment,
    /// `Auto`'s small-step test).
    pub(crate) time_scale: f64,
    pub(crate) stats: Stats,
}

impl<const N: usize> State<N> {
    /// `f(t, y)`, counted in [`Stats::field_evals`].
    pub(crate) fn eval<F: VectorField<N>>(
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

    /// Advances to the accepted step's end `(t_new, y_new)` with derivative
    /// `f_new` and next proposal `h_new`.
    pub(crate) fn accept(
        &mut self,
        h: f64,
        t_new: f64,
        y_new: [f64; N],
        f_new: [f64; N],
        h_new: f64,
    ) {
        self.t_prev = self.t;
        self.h_last = h;
        self.t = t_new;
        self.y = y_new;
        self.f = f_new;
        self.h = h_new;
        self.last_rejected = false;
        self.stats.accepted_steps += 1;
    }

    /// Rejects a trial on its error estimate (or a singular matrix) and
    /// proposes `h_new`.
    pub(crate) fn reject(&mut self, h_new: f64) {
        self.stats.rejected_steps += 1;
        self.last_rejected = true;
        self.h = h_new;
    }

    /// Rejects a trial that produced non-finite values: the proposal
    /// `h_prop` shrinks by [`NONFINITE_SHRINK`].
    pub(crate) fn reject_nonfinite(&mut self, h_prop: f64) {
        self.reject(h_prop * NONFINITE_SHRINK);
        self.last_nonfinite = true;
    }
}

/// One integration method's trial step and continuous extension. The step
/// loop of [`Integrator::step`] owns the shared [`State`]; a stepper keeps
/// only what its method needs between steps (controller memory, stages,
/// dense-output coefficients).
pub(crate) trait Stepper<const N: usize> {
    /// The method taking the next step.
    fn method(&self) -> Method;

    /// Order used in the `hinit` exponent `1 / order`.
    fn hinit_order(&self) -> f64;

    /// Called once at the start of every [`Integrator::step`], before the
    /// trial loop (the `Auto` switch happens here).
    fn begin_step(&mut self, _state: &mut State<N>) {}

    /// One trial step of size `h` from `(state.t, state.y)` landing at
    /// `t_new`; `h_prop` is the proposal it came from and `last` says
    /// that `h` was cut to land on `t_bound`. `Ok(true)` if accepted (state
    /// advanced), `Ok(false)` if rejected (`state.h` shrunk).
    fn attempt<F: VectorField<N>>(
        &mut self,
        state: &mut State<N>,
        field: &mut F,
        h: f64,
        t_new: f64,
        h_prop: f64,
        last: bool,
    ) -> Result<bool, SimError<F::Error>>;

    /// Forgets the controller memory (and any Jacobian) after the field
    /// changed at the current point ([`Integrator::restart`]).
    fn reset(&mut self);

    /// Readies the full-order continuous extension of the last accepted step.
    fn prepare_dense<F: VectorField<N>>(
        &mut self,
        _state: &mut State<N>,
        _field: &mut F,
    ) -> Result<(), SimError<F::Error>> {
        Ok(())
    }

    /// Whether [`Stepper::dense`] is the method's full-order extension.
    fn dense_ready(&self) -> bool {
        true
    }

    /// The continuous extension of the last accepted step at `s = (t -
    /// t_prev) / h_last` (called only after an accepted step).
    fn dense(&self, state: &State<N>, s: f64) -> [f64; N];
}

/// The stepper of each [`Method`]; [`Integrator`] forwards to it.
#[derive(Debug, Clone)]
enum AnyStepper<const N: usize> {
    Dopri5(Dopri5<N>),
    Dop853(Dop853<N>),
    Rodas4(Rodas4<N>),
    Radau5(Radau5<N>),
    Auto(Auto<N>),
}

/// Calls the same [`Stepper`] method on whichever stepper is in use.
macro_rules! dispatch {
    ($stepper:expr, $s:ident => $call:expr) => {
        match $stepper {
            AnyStepper::Dopri5($s) => $call,
            AnyStepper::Dop853($s) => $call,
            AnyStepper::Rodas4($s) => $call,
            AnyStepper::Radau5($s) => $call,
            AnyStepper::Auto($s) => $call,
        }
    };
}

/// An adaptive integrator for a state `[f64; N]`: Dormand–Prince 5(4) or
/// 8(5,3), the Rosenbrock method RODAS, Radau IIA of order 5, or DOP853
/// with a switch to RODAS or Radau, chosen by [`Options::method`].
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
    state: State<N>,
    started: bool,
    stepper: AnyStepper<N>,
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
        let stepper = match opts.method {
            Method::Dopri5 => AnyStepper::Dopri5(Dopri5::new()),
            Method::Dop853 => AnyStepper::Dop853(Dop853::new(y0)),
            Method::Rodas4 => AnyStepper::Rodas4(Rodas4::new()),
            Method::Radau5 => AnyStepper::Radau5(Radau5::new()),
            Method::Auto => AnyStepper::Auto(Auto::new(y0, false)),
            Method::AutoRadau5 => AnyStepper::Auto(Auto::new(y0, true)),
        };
        Ok(Self {
            state: State {
                opts: *opts,
                t: t0,
                y: y0,
                f: [0.0; N],
                h: 0.0,
                last_rejected: false,
                last_nonfinite: false,
                t_prev: t0,
                h_last: 0.0,
                time_scale: 1.0,
                stats: Stats::default(),
            },
            started: false,
            stepper,
        })
    }

    /// Current time.
    #[must_use]
    pub fn t(&self) -> f64 {
        self.state.t
    }

    /// Current state.
    #[must_use]
    pub fn y(&self) -> &[f64; N] {
        &self.state.y
    }

    /// Start of the last accepted step (equals [`Integrator::t`] before the first step).
    #[must_use]
    pub fn t_prev(&self) -> f64 {
        self.state.t_prev
    }

    /// Step size the controller proposes for the next step (0 before [`Integrator::start`]).
    #[must_use]
    pub fn proposed_step(&self) -> f64 {
        self.state.h
    }

    /// Counters accumulated so far.
    #[must_use]
    pub fn stats(&self) -> Stats {
        self.state.stats
    }

    /// The method taking the next step: [`Options::method`], except that
    /// with [`Method::Auto`] ([`Method::AutoRadau5`]) it is
    /// [`Method::Dop853`] until the switch and [`Method::Rodas4`]
    /// ([`Method::Radau5`]) after it (the switch happens at the start of the
    /// next [`Integrator::step`] after the test fired).
    #[must_use]
    pub fn active_method(&self) -> Method {
        dispatch!(&self.stepper, s => s.method())
    }

    /// The options in use.
    #[must_use]
    pub fn options(&self) -> &Options {
        &self.state.opts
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
        if t_bound.is_nan() || t_bound <= self.state.t {
            return Err(InvalidInput::new("t_bound must be greater than t0").into());
        }
        let (t, y) = (self.state.t, self.state.y);
        let f0 = self.state.eval(field, t, &y)?;
        if !all_finite(&f0) {
            return Err(SimError::NonFiniteState { t });
        }
        self.state.f = f0;
        self.started = true;
        self.state.time_scale = t_bound - t;
        self.state.h = self.hinit(field, t_bound - t)?;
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
        let (t, y) = (self.state.t, self.state.y);
        let f0 = self.state.eval(field, t, &y)?;
        if !all_finite(&f0) {
            return Err(SimError::NonFiniteState { t });
        }
        self.state.f = f0;
        self.state.last_rejected = false;
        dispatch!(&mut self.stepper, s => s.reset());
        Ok(())
    }

    /// Hairer's `hinit`: `h0 = 0.01 * ||y0|| / ||f0||`, one explicit Euler
    /// step to estimate the second derivative, `h1 = (0.01 / max(||f'||, ||f0||))^(1/5)`,
    /// `h = min(100 h0, h1, h_max, span)`. Norms are unscaled sums of squares
    /// of `v_i / (atol + rtol |y0_i|)`, as in `dopri5.f`. For DOP853 the
    /// exponent is 1/8 instead of 1/5 (`dop853.f`, `iord = 8`), for RODAS 1/4.
    fn hinit<F: VectorField<N>>(
        &mut self,
        field: &mut F,
        span: f64,
    ) -> Result<f64, SimError<F::Error>> {
        let order = dispatch!(&self.stepper, s => s.hinit_order());
        let state = &mut self.state;
        let (t, y0, f0) = (state.t, state.y, state.f);
        let (rtol, atol) = (state.opts.rtol, state.opts.atol);
        let hmax = state.opts.h_max.min(span);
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
        let f1 = state.eval(field, t + h, &y1)?;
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
        let state = &mut self.state;
        if t_bound.is_nan() || t_bound <= state.t {
            return Err(InvalidInput::new("t_bound must be greater than t").into());
        }
        dispatch!(&mut self.stepper, s => s.begin_step(state));
        loop {
            let t = state.t;
            if state.stats.accepted_steps + state.stats.rejected_steps >= state.opts.max_steps {
                return Err(SimError::TooManySteps { t });
            }
            let h_prop = state.h.min(state.opts.h_max);
            if h_prop < state.opts.h_min || 0.1 * h_prop <= t.abs() * f64::EPSILON {
                return Err(if state.last_nonfinite {
                    SimError::NonFiniteState { t }
                } else {
                    SimError::StepSizeUnderflow { t, h: h_prop }
                });
            }
            let last = t + 1.01 * h_prop >= t_bound;
            let h = if last { t_bound - t } else { h_prop };
            let t_new = if last { t_bound } else { t + h };
            let accepted = dispatch!(
                &mut self.stepper,
                s => s.attempt(state, field, h, t_new, h_prop, last)?
            );
            if accepted {
                return Ok(());
            }
        }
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
        if self.state.h_last == 0.0 {
            return Ok(());
        }
        dispatch!(&mut self.stepper, s => s.prepare_dense(&mut self.state, field))
    }

    /// Whether [`Integrator::dense`] currently gives the method's full-order
    /// continuous extension: always with [`Method::Dopri5`],
    /// [`Method::Rodas4`] and [`Method::Radau5`]; with
    /// [`Method::Dop853`] once [`Integrator::prepare_dense`] ran for the
    /// last accepted step (or before the first step).
    #[must_use]
    pub fn dense_ready(&self) -> bool {
        dispatch!(&self.stepper, s => s.dense_ready())
    }

    /// Evaluates the continuous extension of the last accepted step at `t`
    /// (meaningful for `t` in `[t_prev, t]`; extrapolates outside): 4th order
    /// with [`Method::Dopri5`], 7th order with [`Method::Dop853`] after
    /// [`Integrator::prepare_dense`] (cubic Hermite before it), 3rd order
    /// (`rodas.f`'s continuous extension) with [`Method::Rodas4`], the
    /// collocation polynomial with [`Method::Radau5`]; with [`Method::Auto`]
    /// and [`Method::AutoRadau5`] that of the method that took the step. Before the
    /// first step returns the initial state. Costs no field evaluation.
    #[must_use]
    pub fn dense(&self, t: f64) -> [f64; N] {
        if self.state.h_last == 0.0 {
            return self.state.y;
        }
        let s = (t - self.state.t_prev) / self.state.h_last;
        dispatch!(&self.stepper, st => st.dense(&self.state, s))
    }
}
