//! The Dormand–Prince 8(5,3) stepper ([`Method::Dop853`]): the 12-stage
//! 8th-order pair of `dop853.f` (tableau in [`tableau`]), step-size control
//! as SciPy's `DOP853` (`h_new = h * clamp(0.9 err^(-1/8), 0.2, 10)`, no
//! increase right after a rejection), `hinit` with exponent 1/8, and the
//! 7th-order continuous extension whose 3 extra stages are evaluated lazily
//! ([`Stepper::prepare_dense`]).

mod tableau;

use crate::error::SimError;
use crate::field::VectorField;
use crate::integrator::{all_finite, keep_proposal_if_cut, State, Stepper};
use crate::options::Method;
use tableau::N_STAGES;

// Step-size control (SciPy `rk.py`): `h_new = h * fac`,
// `fac = clamp(SAFE * err^(-1/8), FAC_MIN, FAC_MAX)`.
const SAFE: f64 = 0.9;
const FAC_MIN: f64 = 0.2;
const FAC_MAX: f64 = 10.0;
const EXPO: f64 = -1.0 / 8.0;

/// DOP853's memory between steps: the stages and start of the last accepted
/// step and its continuous-extension coefficients.
#[derive(Debug, Clone)]
pub(crate) struct Dop853<const N: usize> {
    /// Stages `0..=12` of the last accepted step, and `13..=15` once
    /// [`Stepper::prepare_dense`] has evaluated them.
    k: [[f64; N]; 16],
    /// State at `t_prev`.
    y_prev: [f64; N],
    /// Continuous-extension coefficients `F_0..F_6` of the last accepted
    /// step (`F_3..F_6` zero until prepared).
    fcont: [[f64; N]; 7],
    /// Whether `prepare_dense` ran for the last accepted step.
    dense_prepared: bool,
}

impl<const N: usize> Dop853<N> {
    pub(crate) fn new(y0: [f64; N]) -> Self {
        Self {
            k: [[0.0; N]; 16],
            y_prev: y0,
            fcont: [[0.0; N]; 7],
            dense_prepared: true,
        }
    }

    /// `dop853.f`'s stiffness quotient of the last accepted step:
    /// `h ||f(t+h, y_new) - f(t+h, Y_12)|| / ||y_new - Y_12||` (`None` when
    /// `y_new = Y_12`), with `Y_12` the `c = 1` stage state.
    pub(crate) fn stiffness_quotient(&self, state: &State<N>) -> Option<f64> {
        let (k, h, y, y_new) = (&self.k, state.h_last, &self.y_prev, &state.y);
        let y12 = tableau::stage_state(y, h, k, N_STAGES - 1);
        let mut stnum = 0.0;
        let mut stden = 0.0;
        for i in 0..N {
            stnum += (k[N_STAGES][i] - k[N_STAGES - 1][i]).powi(2);
            stden += (y_new[i] - y12[i]).powi(2);
        }
        (stden > 0.0).then(|| h.abs() * (stnum / stden).sqrt())
    }
}

impl<const N: usize> Stepper<N> for Dop853<N> {
    fn method(&self) -> Method {
        Method::Dop853
    }

    fn hinit_order(&self) -> f64 {
        8.0
    }

    fn reset(&mut self) {}

    /// One DOP853 trial step (12 field evaluations: stages 1..=11 and
    /// `f(t_new, y_new)`).
    fn attempt<F: VectorField<N>>(
        &mut self,
        state: &mut State<N>,
        field: &mut F,
        h: f64,
        t_new: f64,
        h_prop: f64,
        last: bool,
    ) -> Result<bool, SimError<F::Error>> {
        let (rtol, atol, h_max) = (state.opts.rtol, state.opts.atol, state.opts.h_max);
        let t = state.t;
        let y = state.y;
        let mut k = [[0.0; N]; N_STAGES + 1];
        k[0] = state.f;
        for s in 1..N_STAGES {
            let ys = tableau::stage_state(&y, h, &k, s);
            k[s] = state.eval(field, t + tableau::C[s] * h, &ys)?;
        }
        let y_new = tableau::stage_state(&y, h, &k, N_STAGES);
        let f_new = state.eval(field, t_new, &y_new)?;
        k[N_STAGES] = f_new;
        let err = tableau::error_norm(&k, h, &y, &y_new, rtol, atol);

        if !(all_finite(&y_new) && all_finite(&f_new) && !err.is_nan()) {
            state.reject_nonfinite(h_prop);
            return Ok(false);
        }
        state.last_nonfinite = false;

        if err <= 1.0 {
            let mut fac = if err == 0.0 {
                FAC_MAX
            } else {
                (SAFE * err.powf(EXPO)).min(FAC_MAX)
            };
            if state.last_rejected {
                fac = fac.min(1.0);
            }
            let h_new = keep_proposal_if_cut((h * fac).min(h_max), h, h_prop, last, h_max);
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
            self.fcont = fc;
            self.k[..=N_STAGES].copy_from_slice(&k);
            self.dense_prepared = false;
            self.y_prev = y;
            state.accept(h, t_new, y_new, f_new, h_new);
            return Ok(true);
        }
        state.reject(h * (SAFE * err.powf(EXPO)).max(FAC_MIN));
        Ok(false)
    }

    /// Evaluates the 3 extra stages of the 7th-order extension (3 field
    /// evaluations, once per step); a non-finite extra stage keeps the
    /// cubic Hermite interpolant.
    fn prepare_dense<F: VectorField<N>>(
        &mut self,
        state: &mut State<N>,
        field: &mut F,
    ) -> Result<(), SimError<F::Error>> {
        if self.dense_prepared {
            return Ok(());
        }
        let (t0, h) = (state.t_prev, state.h_last);
        for s in N_STAGES + 1..16 {
            let ys = tableau::stage_state(&self.y_prev, h, &self.k, s);
            let ks = state.eval(field, t0 + tableau::C[s] * h, &ys)?;
            self.k[s] = ks;
        }
        self.dense_prepared = true;
        if self.k[N_STAGES + 1..].iter().all(all_finite) {
            let tail = tableau::dense_tail(&self.k, h);
            self.fcont[3..].copy_from_slice(&tail);
        }
        Ok(())
    }

    fn dense_ready(&self) -> bool {
        self.dense_prepared
    }

    fn dense(&self, _state: &State<N>, s: f64) -> [f64; N] {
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
        out
    }
}
