//! [`Method::Auto`] and [`Method::AutoRadau5`]: DOP853 with a one-way
//! switch to RODAS (or Radau IIA) once the problem looks stiff. After every accepted DOP853 step it runs `dop853.f`'s
//! stiffness test (on every step, not every 1000th) and a small-step test;
//! when either fires, the next [`Integrator::step`](crate::Integrator::step)
//! starts with the stiff method and stays with it. Until then it takes exactly DOP853's
//! steps.

use crate::dop853::Dop853;
use crate::error::SimError;
use crate::field::VectorField;
use crate::integrator::{State, Stepper};
use crate::options::Method;
use crate::radau::Radau5;
use crate::rodas::Rodas4;

/// `dop853.f`'s stiffness threshold on `h * lambda`.
const STIFF_HLAMB: f64 = 6.1;
/// Positive stiffness tests that trigger the switch.
const STIFF_COUNT: u32 = 15;
/// Consecutive negative tests that reset the count.
const NONSTIFF_RESET: u32 = 6;
/// An accepted step shorter than this times the time scale counts as "small".
const AUTO_H_REL: f64 = 1e-8;
/// Consecutive small accepted steps that trigger the switch.
const AUTO_SMALL_STEPS: u32 = 50;

/// The counters of the switching test.
#[derive(Debug, Clone, Default)]
struct StiffnessDetector {
    /// Positive stiffness tests (`iasti` of `dop853.f`).
    stiff: u32,
    /// Consecutive negative ones (`nonsti`).
    nonstiff: u32,
    /// Consecutive small accepted steps.
    small_steps: u32,
}

impl StiffnessDetector {
    /// Records one accepted DOP853 step (its stiffness quotient, `None` if
    /// undefined, and its size); `true` once the switch is due.
    fn observe(&mut self, quotient: Option<f64>, h: f64, time_scale: f64) -> bool {
        if quotient.is_some_and(|q| q > STIFF_HLAMB) {
            self.nonstiff = 0;
            self.stiff += 1;
        } else {
            self.nonstiff += 1;
            if self.nonstiff == NONSTIFF_RESET {
                self.stiff = 0;
            }
        }
        if h < AUTO_H_REL * time_scale {
            self.small_steps += 1;
        } else {
            self.small_steps = 0;
        }
        self.stiff >= STIFF_COUNT || self.small_steps >= AUTO_SMALL_STEPS
    }
}

/// Which stepper takes (and took) the steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// DOP853 steps; the switch is due at the next step if `switch_pending`.
    Explicit { switch_pending: bool },
    /// Stiff steps since the switch; `stepped` once one was accepted (until
    /// then the dense output is that of the last DOP853 step).
    Stiff { stepped: bool },
}

/// The stiff method after the switch.
#[derive(Debug, Clone)]
enum StiffStepper<const N: usize> {
    Rodas4(Rodas4<N>),
    Radau5(Radau5<N>),
}

/// Calls the same [`Stepper`] method on the stiff stepper in use.
macro_rules! stiff {
    ($stepper:expr, $s:ident => $call:expr) => {
        match $stepper {
            StiffStepper::Rodas4($s) => $call,
            StiffStepper::Radau5($s) => $call,
        }
    };
}

/// The switching stepper: both methods' steppers and the detector.
#[derive(Debug, Clone)]
pub(crate) struct Auto<const N: usize> {
    explicit: Dop853<N>,
    stiff: StiffStepper<N>,
    detector: StiffnessDetector,
    phase: Phase,
}

impl<const N: usize> Auto<N> {
    /// Switching to RODAS ([`Method::Auto`]) or, with `radau`, to Radau IIA
    /// ([`Method::AutoRadau5`]).
    pub(crate) fn new(y0: [f64; N], radau: bool) -> Self {
        Self {
            explicit: Dop853::new(y0),
            stiff: if radau {
                StiffStepper::Radau5(Radau5::new())
            } else {
                StiffStepper::Rodas4(Rodas4::new())
            },
            detector: StiffnessDetector::default(),
            phase: Phase::Explicit {
                switch_pending: false,
            },
        }
    }

    /// Whether the dense output is RODAS's (it took the last accepted step).
    fn dense_is_stiff(&self) -> bool {
        self.phase == Phase::Stiff { stepped: true }
    }
}

impl<const N: usize> Stepper<N> for Auto<N> {
    fn method(&self) -> Method {
        match self.phase {
            Phase::Explicit {
                switch_pending: false,
            } => Method::Dop853,
            _ => stiff!(&self.stiff, s => s.method()),
        }
    }

    fn hinit_order(&self) -> f64 {
        match self.phase {
            Phase::Explicit { .. } => self.explicit.hinit_order(),
            Phase::Stiff { .. } => stiff!(&self.stiff, s => s.hinit_order()),
        }
    }

    /// The switch: the stiff method from a fresh controller and Jacobian, the time in
    /// [`Stats::stiff_switch_t`](crate::Stats::stiff_switch_t).
    fn begin_step(&mut self, state: &mut State<N>) {
        if self.phase
            == (Phase::Explicit {
                switch_pending: true,
            })
        {
            self.phase = Phase::Stiff { stepped: false };
            stiff!(&mut self.stiff, s => s.reset());
            state.last_rejected = false;
            state.stats.stiff_switch_t = Some(state.t);
        }
    }

    fn attempt<F: VectorField<N>>(
        &mut self,
        state: &mut State<N>,
        field: &mut F,
        h: f64,
        t_new: f64,
        h_prop: f64,
        last: bool,
    ) -> Result<bool, SimError<F::Error>> {
        if let Phase::Stiff { stepped } = &mut self.phase {
            let accepted =
                stiff!(&mut self.stiff, s => s.attempt(state, field, h, t_new, h_prop, last)?);
            *stepped |= accepted;
            return Ok(accepted);
        }
        let accepted = self
            .explicit
            .attempt(state, field, h, t_new, h_prop, last)?;
        if accepted {
            let quotient = self.explicit.stiffness_quotient(state);
            if self
                .detector
                .observe(quotient, state.h_last, state.time_scale)
            {
                self.phase = Phase::Explicit {
                    switch_pending: true,
                };
            }
        }
        Ok(accepted)
    }

    fn reset(&mut self) {
        self.explicit.reset();
        stiff!(&mut self.stiff, s => s.reset());
    }

    fn prepare_dense<F: VectorField<N>>(
        &mut self,
        state: &mut State<N>,
        field: &mut F,
    ) -> Result<(), SimError<F::Error>> {
        if self.dense_is_stiff() {
            stiff!(&mut self.stiff, s => s.prepare_dense(state, field))
        } else {
            self.explicit.prepare_dense(state, field)
        }
    }

    fn dense_ready(&self) -> bool {
        if self.dense_is_stiff() {
            stiff!(&self.stiff, s => s.dense_ready())
        } else {
            self.explicit.dense_ready()
        }
    }

    fn dense(&self, state: &State<N>, s: f64) -> [f64; N] {
        if self.dense_is_stiff() {
            stiff!(&self.stiff, st => st.dense(state, s))
        } else {
            self.explicit.dense(state, s)
        }
    }
}
