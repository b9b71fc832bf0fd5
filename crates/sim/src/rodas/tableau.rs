//! Coefficients of the Rosenbrock method RODAS (Hairer & Wanner,
//! *Solving Ordinary Differential Equations II*, 2nd ed., §IV.7; Hairer's
//! `rodas.f`, subroutine `ROCOE`, `METH = 1`).
//!
//! The method is written in `rodas.f`'s form (Hairer & Wanner (IV.7.4')):
//! with `W = I / (h gamma) - J`,
//!
//! ```text
//! W k_i = f(t + c_i h, y + sum_{j<i} a_ij k_j) + h d_i f_t + sum_{j<i} (c_ij / h) k_j
//! ```
//!
//! for `i = 1..=6`; stage 5's argument is the embedded 3rd-order solution's
//! predecessor, `y_emb = y + sum a_5j k_j + k_5` (stiffly accurate), and the
//! 4th-order solution is `y_new = y_emb + k_6`, so `k_6` is the local error
//! estimate. `c_5 = c_6 = 1`, `d_5 = d_6 = 0`.
//!
//! The decimal values are copied verbatim from `rodas.f` (the same values are
//! in Numerical Recipes' `StepperRoss` and Julia's `Rodas4`-family tables).

// The literals are kept verbatim from the reference for auditability.
#![allow(clippy::excessive_precision, clippy::unreadable_literal)]

/// Diagonal `gamma` of the method.
pub(crate) const GAMMA: f64 = 0.25;
/// Nodes `c_2, c_3, c_4` (`c_1 = 0`, `c_5 = c_6 = 1`).
pub(crate) const C2: f64 = 0.386;
pub(crate) const C3: f64 = 0.21;
pub(crate) const C4: f64 = 0.63;
/// `d_i = gamma_i` (sum of the row of the `Gamma` matrix) for the `f_t` term.
pub(crate) const D1: f64 = 0.25;
pub(crate) const D2: f64 = -0.1043;
pub(crate) const D3: f64 = 0.1035;
pub(crate) const D4: f64 = -0.3620000000000023e-01;
pub(crate) const A21: f64 = 0.1544000000000000e+01;
pub(crate) const A31: f64 = 0.9466785280815826e+00;
pub(crate) const A32: f64 = 0.2557011698983284e+00;
pub(crate) const A41: f64 = 0.3314825187068521e+01;
pub(crate) const A42: f64 = 0.2896124015972201e+01;
pub(crate) const A43: f64 = 0.9986419139977817e+00;
pub(crate) const A51: f64 = 0.1221224509226641e+01;
pub(crate) const A52: f64 = 0.6019134481288629e+01;
pub(crate) const A53: f64 = 0.1253708332932087e+02;
pub(crate) const A54: f64 = -0.6878860361058950e+00;
pub(crate) const C21: f64 = -0.5668800000000000e+01;
pub(crate) const C31: f64 = -0.2430093356833875e+01;
pub(crate) const C32: f64 = -0.2063599157091915e+00;
pub(crate) const C41: f64 = -0.1073529058151375e+00;
pub(crate) const C42: f64 = -0.9594562251023355e+01;
pub(crate) const C43: f64 = -0.2047028614809616e+02;
pub(crate) const C51: f64 = 0.7496443313967647e+01;
pub(crate) const C52: f64 = -0.1024680431464352e+02;
pub(crate) const C53: f64 = -0.3399990352819905e+02;
pub(crate) const C54: f64 = 0.1170890893206160e+02;
pub(crate) const C61: f64 = 0.8083246795921522e+01;
pub(crate) const C62: f64 = -0.7981132988064893e+01;
pub(crate) const C63: f64 = -0.3152159432874371e+02;
pub(crate) const C64: f64 = 0.1631930543123136e+02;
pub(crate) const C65: f64 = -0.6058818238834054e+01;
/// Continuous extension (`rodas.f`, `CONT(I+NN2)`, `CONT(I+NN3)`):
/// `y(t0 + s h) = (1 - s) y0 + s (y1 + (1 - s) (q2 + s q3))` with
/// `q2 = sum_j D2J k_j`, `q3 = sum_j D3J k_j` over `j = 1..=5`.
pub(crate) const DENSE2: [f64; 5] = [
    0.1012623508344586e+02,
    -0.7487995877610167e+01,
    -0.3480091861555747e+02,
    -0.7992771707568823e+01,
    0.1025137723295662e+01,
];
pub(crate) const DENSE3: [f64; 5] = [
    -0.6762803392801253e+00,
    0.6087714651680015e+01,
    0.1643084320892478e+02,
    0.2476722511418386e+02,
    -0.6594389125716872e+01,
];

// Step-size control of `rodas.f`: `h_new = h / fac`,
// `fac = clamp(err^(1/4) / SAFE, FAC2, FAC1)`, i.e. `h_new / h` in
// `[0.2, 6]`, and Gustafsson's predictive controller on accepted steps.
pub(crate) const SAFE: f64 = 0.9;
pub(crate) const FAC1: f64 = 5.0;
pub(crate) const FAC2: f64 = 1.0 / 6.0;

/// `sum_j w_j v_j` componentwise.
#[inline]
pub(crate) fn lin<const N: usize>(terms: &[(f64, &[f64; N])]) -> [f64; N] {
    let mut out = [0.0; N];
    for (i, o) in out.iter_mut().enumerate() {
        let mut s = 0.0;
        for (w, v) in terms {
            s += w * v[i];
        }
        *o = s;
    }
    out
}
