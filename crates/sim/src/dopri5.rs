//! The Dormand–Prince 5(4) stepper ([`Method::Dopri5`]): FSAL, PI step-size
//! control and the 4th-order continuous extension. Coefficients and control
//! constants are those of Hairer's `dopri5.f` (Hairer, Nørsett, Wanner,
//! *Solving Ordinary Differential Equations I*, 2nd ed., §II.4–II.6):
//! `safe = 0.9`, step ratio in `[0.2, 10]`, PI exponents
//! `alpha = 0.2 - 0.75 beta`, `beta = 0.04`.

use crate::error::SimError;
use crate::field::VectorField;
use crate::integrator::{all_finite, combine, keep_proposal_if_cut, State, Stepper};
use crate::options::Method;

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

/// DOPRI5's memory between steps: the PI controller's last error and the
/// dense-output coefficients of the last accepted step.
#[derive(Debug, Clone)]
pub(crate) struct Dopri5<const N: usize> {
    facold: f64,
    rcont: [[f64; N]; 5],
}

impl<const N: usize> Dopri5<N> {
    pub(crate) fn new() -> Self {
        Self {
            facold: 1e-4,
            rcont: [[0.0; N]; 5],
        }
    }
}

impl<const N: usize> Stepper<N> for Dopri5<N> {
    fn method(&self) -> Method {
        Method::Dopri5
    }

    fn hinit_order(&self) -> f64 {
        5.0
    }

    fn reset(&mut self) {
        self.facold = 1e-4;
    }

    /// One DOPRI5 trial step (6 field evaluations, FSAL).
    fn attempt<F: VectorField<N>>(
        &mut self,
        state: &mut State<N>,
        field: &mut F,
        h: f64,
        t_new: f64,
        h_prop: f64,
        last: bool,
    ) -> Result<bool, SimError<F::Error>> {
        let n = N as f64;
        let (rtol, atol, h_max) = (state.opts.rtol, state.opts.atol, state.opts.h_max);
        let t = state.t;
        let y = state.y;
        let k1 = state.f;
        let y2 = combine(&y, h, &[(A21, &k1)]);
        let k2 = state.eval(field, t + C2 * h, &y2)?;
        let y3 = combine(&y, h, &[(A31, &k1), (A32, &k2)]);
        let k3 = state.eval(field, t + C3 * h, &y3)?;
        let y4 = combine(&y, h, &[(A41, &k1), (A42, &k2), (A43, &k3)]);
        let k4 = state.eval(field, t + C4 * h, &y4)?;
        let y5 = combine(&y, h, &[(A51, &k1), (A52, &k2), (A53, &k3), (A54, &k4)]);
        let k5 = state.eval(field, t + C5 * h, &y5)?;
        let y6 = combine(
            &y,
            h,
            &[(A61, &k1), (A62, &k2), (A63, &k3), (A64, &k4), (A65, &k5)],
        );
        let k6 = state.eval(field, t_new, &y6)?;
        let y_new = combine(
            &y,
            h,
            &[(A71, &k1), (A73, &k3), (A74, &k4), (A75, &k5), (A76, &k6)],
        );
        let k7 = state.eval(field, t_new, &y_new)?;

        let mut err = 0.0;
        for i in 0..N {
            let e =
                h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            let sk = atol + rtol * y[i].abs().max(y_new[i].abs());
            err += (e / sk).powi(2);
        }
        let err = if N == 0 { 0.0 } else { (err / n).sqrt() };

        if !(all_finite(&y_new) && all_finite(&k7) && !err.is_nan()) {
            state.reject_nonfinite(h_prop);
            return Ok(false);
        }
        state.last_nonfinite = false;

        // PI controller (Hairer dopri5.f).
        let fac11 = err.powf(EXPO1);
        let fac = (fac11 / self.facold.powf(BETA) / SAFE).clamp(1.0 / FAC_MAX, 1.0 / FAC_MIN);
        if err <= 1.0 {
            self.facold = err.max(1e-4);
            let mut h_new = (h / fac).min(h_max);
            if state.last_rejected {
                h_new = h_new.min(h);
            }
            let h_new = keep_proposal_if_cut(h_new, h, h_prop, last, h_max);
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
                    * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]);
            }
            self.rcont = rc;
            state.accept(h, t_new, y_new, k7, h_new);
            return Ok(true);
        }
        state.reject(h / (1.0 / FAC_MIN).min(fac11 / SAFE));
        Ok(false)
    }

    /// `dopri5.f`'s `CONTD5`: 4th order, no extra evaluation.
    fn dense(&self, _state: &State<N>, s: f64) -> [f64; N] {
        let s1 = 1.0 - s;
        let rc = &self.rcont;
        let mut out = [0.0; N];
        for (i, o) in out.iter_mut().enumerate() {
            *o = rc[0][i] + s * (rc[1][i] + s1 * (rc[2][i] + s * (rc[3][i] + s1 * rc[4][i])));
        }
        out
    }
}
