//! The implicit Runge–Kutta stepper [`Method::Radau5`]: Radau IIA of order
//! 5 (3 stages, L-stable, stiffly accurate; Hairer & Wanner, *Solving ODEs
//! II*, §IV.8) as in Hairer's `radau5.f`: the collocation system solved by
//! simplified Newton in the transformed variables `W = TI Z` (one real and
//! one complex `N x N` LU), the Jacobian and the LUs reused across steps
//! while Newton converges fast (`theta <= 0.001`) and the step size is kept,
//! `radau5.f`'s Newton convergence control, its error estimate (§IV.8
//! (8.19), the "stabilised" one on the first step and after a rejection),
//! its step-size control with Gustafsson's predictive controller, and the
//! collocation polynomial as continuous extension and Newton start.
//!
//! Tolerances as `radau5.f`: the error estimate is of order 3 (local error
//! `O(h^4)`) while the solution is of order 5, so `radau5.f` runs the
//! controller at `rtol' = 0.1 rtol^(2/3)`, `atol' = atol rtol' / rtol`
//! (§IV.8, "tolerance proportionality"); the Newton tolerance is
//! `max(10 eps / rtol', min(0.03, sqrt(rtol')))`.

mod tableau;

use crate::error::SimError;
use crate::field::VectorField;
use crate::integrator::{all_finite, keep_proposal_if_cut, State, Stepper};
use crate::options::Method;
use crate::rodas::jacobian_at;
use nalgebra::{Complex, DMatrix, SMatrix, SVector, LU};
use tableau::*;

/// Largest number of Newton iterations per step (`radau5.f` `NIT`).
const NEWTON_MAX: u32 = 7;
/// Contraction below which the Jacobian is kept (`THET`).
const THETA_KEEP_JACOBIAN: f64 = 0.001;
/// Safety factor of the step-size controller (`SAFE`).
const SAFE: f64 = 0.9;
/// `h_new / h` in `[1 / FAC_DOWN, FAC_UP]` (`FACL = 5`, `FACR = 1/8`).
const FAC_DOWN: f64 = 5.0;
const FAC_UP: f64 = 8.0;
/// A proposal `h_new / h` in `[KEEP_LO, KEEP_HI]` keeps `h` (and the LUs)
/// when Newton converged fast (`QUOT1`, `QUOT2`).
const KEEP_LO: f64 = 1.0;
const KEEP_HI: f64 = 1.2;

/// The iteration matrices of step size `h`: LUs of `MU_REAL / h I - J` and
/// `(MU_RE + i MU_IM) / h I - J`.
#[derive(Debug, Clone)]
struct Factors {
    h: f64,
    real: LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    complex: LU<Complex<f64>, nalgebra::Dyn, nalgebra::Dyn>,
}

/// Radau's memory between steps.
#[derive(Debug, Clone)]
pub(crate) struct Radau5<const N: usize> {
    /// `df/dy` at some earlier accepted point (valid if `jac_valid`).
    jac: SMatrix<f64, N, N>,
    jac_valid: bool,
    /// Whether `jac` was evaluated at the current point.
    jac_current: bool,
    /// LUs for the current `jac` and the step size they were made for.
    factors: Option<Factors>,
    /// Newton's contraction estimate of the last solve (`THETA`) and
    /// `radau5.f`'s `FACCON` (carried over to allow one-iteration solves).
    theta: f64,
    faccon: f64,
    /// Gustafsson controller memory (last accepted `h` and error).
    hacc: f64,
    erracc: f64,
    /// No accepted step since the start, a restart or the `Auto` switch.
    first: bool,
    /// The last trial's Newton iteration failed: the next one starts from
    /// zero stage increments, not from the extrapolated polynomial (which
    /// can leave the field's domain, e.g. push a component that decays to
    /// 0 below it, however small the step).
    zero_start: bool,
    /// Collocation polynomial of the last accepted step:
    /// `y(t_prev + s h_last) = y_prev + sum_k q[k] s^(k+1)`.
    y_prev: [f64; N],
    q: [[f64; N]; 3],
}

/// `0` for a negative subnormal `v` (`-f64::MIN_POSITIVE < v < 0`), else
/// `v`. Applied to a component that was non-negative before: below
/// `f64::MIN_POSITIVE` a value has no relative precision, so its sign is
/// rounding (a component decaying to 0 through the subnormal numbers), and
/// a field defined only for non-negative values would refuse it.
fn clear_negative_subnormal(v: f64) -> f64 {
    if v < 0.0 && v > -f64::MIN_POSITIVE {
        0.0
    } else {
        v
    }
}

/// The scaled RMS norm `sqrt(mean_i (v_i / sc_i)^2)`.
fn rms<const N: usize>(v: &[f64; N], sc: &[f64; N]) -> f64 {
    if N == 0 {
        return 0.0;
    }
    let s: f64 = v.iter().zip(sc).map(|(a, b)| (a / b).powi(2)).sum();
    (s / N as f64).sqrt()
}

impl<const N: usize> Radau5<N> {
    pub(crate) fn new() -> Self {
        Self {
            jac: SMatrix::zeros(),
            jac_valid: false,
            jac_current: false,
            factors: None,
            theta: THETA_KEEP_JACOBIAN,
            faccon: 1.0,
            hacc: 0.0,
            erracc: 1.0,
            first: true,
            zero_start: false,
            y_prev: [0.0; N],
            q: [[0.0; N]; 3],
        }
    }

    /// `radau5.f`'s transformed tolerances `(rtol', atol')`.
    fn tolerances(state: &State<N>) -> (f64, f64) {
        let (rtol, atol) = (state.opts.rtol, state.opts.atol);
        let rtol_i = 0.1 * rtol.powf(2.0 / 3.0);
        (rtol_i, atol * rtol_i / rtol)
    }

    /// The collocation polynomial of the last accepted step at `s`.
    fn poly(&self, s: f64) -> [f64; N] {
        let mut out = self.y_prev;
        for (i, o) in out.iter_mut().enumerate() {
            *o += s * (self.q[0][i] + s * (self.q[1][i] + s * self.q[2][i]));
        }
        out
    }

    /// The continuous extension: the collocation polynomial, except that a
    /// component that is non-negative at both ends of the step is not
    /// interpolated to a negative subnormal number (magnitude below
    /// `f64::MIN_POSITIVE`, no precision left): that is rounding, not
    /// information (measured: `-1.7e-322` for a component that decays to 0
    /// through the subnormal numbers, which a field defined only for
    /// non-negative values refuses). See [`clear_negative_subnormal`].
    fn dense_output(&self, state: &State<N>, s: f64) -> [f64; N] {
        let mut out = self.poly(s);
        for (i, o) in out.iter_mut().enumerate() {
            if self.y_prev[i] >= 0.0 && state.y[i] >= 0.0 {
                *o = clear_negative_subnormal(*o);
            }
        }
        out
    }

    /// LUs of the two iteration matrices for step size `h` (2 factorisations).
    /// `None` if one is singular.
    fn factorise(&self, state: &mut State<N>, h: f64) -> Option<Factors> {
        let (fr, fre, fim) = (MU_REAL / h, MU_RE / h, MU_IM / h);
        let real = LU::new(DMatrix::from_fn(N, N, |i, j| {
            if i == j {
                fr - self.jac[(i, j)]
            } else {
                -self.jac[(i, j)]
            }
        }));
        let complex = LU::new(DMatrix::from_fn(N, N, |i, j| {
            if i == j {
                Complex::new(fre - self.jac[(i, j)], fim)
            } else {
                Complex::new(-self.jac[(i, j)], 0.0)
            }
        }));
        state.stats.lu_decompositions += 2;
        (real.is_invertible() && complex.is_invertible()).then_some(Factors { h, real, complex })
    }

    /// Rejects the trial with the next proposal `h_new`; the Jacobian is
    /// recomputed at the next trial unless it is already the current point's
    /// (`radau5.f`: `IF (CALJAC) GOTO 20; GOTO 10`).
    fn reject(&mut self, state: &mut State<N>, h_new: f64) {
        state.last_nonfinite = false;
        state.reject(h_new);
        if !self.jac_current {
            self.jac_valid = false;
        }
    }

    fn reject_nonfinite(&mut self, state: &mut State<N>, h_prop: f64) {
        state.reject_nonfinite(h_prop);
        if !self.jac_current {
            self.jac_valid = false;
        }
    }
}

/// The outcome of the simplified Newton iteration.
enum Newton<const N: usize> {
    /// Converged: the stage increments `Z` and the iterations used.
    Converged([[f64; N]; 3], u32),
    /// Diverging or too slow: retry with `h * factor`.
    Shrink(f64),
    /// A stage derivative was not finite.
    NonFinite,
}

impl<const N: usize> Stepper<N> for Radau5<N> {
    fn method(&self) -> Method {
        Method::Radau5
    }

    fn hinit_order(&self) -> f64 {
        // The order of the error estimate (as SciPy's `Radau`).
        3.0
    }

    fn reset(&mut self) {
        self.jac_valid = false;
        self.jac_current = false;
        self.factors = None;
        self.first = true;
        self.faccon = 1.0;
        self.theta = THETA_KEEP_JACOBIAN;
    }

    /// One Radau trial step: a Jacobian only if the last one was dropped,
    /// LUs only if the step size changed, 3 field evaluations per Newton
    /// iteration, 1 more for the stabilised error estimate on a first or
    /// rejected step, and `f(t_new, y_new)` on acceptance.
    fn attempt<F: VectorField<N>>(
        &mut self,
        state: &mut State<N>,
        field: &mut F,
        h: f64,
        t_new: f64,
        h_prop: f64,
        last: bool,
    ) -> Result<bool, SimError<F::Error>> {
        if !self.jac_valid {
            self.jac = jacobian_at(state, field, false)?.0;
            self.jac_valid = true;
            self.jac_current = true;
            self.factors = None;
        }
        if self.factors.as_ref().is_none_or(|f| f.h != h) {
            self.factors = self.factorise(state, h);
        }
        let Some(factors) = self.factors.take() else {
            self.reject(state, 0.5 * h_prop);
            return Ok(false);
        };
        let (rtol, atol) = Self::tolerances(state);
        let newton_tol = (10.0 * f64::EPSILON / rtol).max(0.03f64.min(rtol.sqrt()));
        let (t, y, f0) = (state.t, state.y, state.f);
        let mut sc = [0.0; N];
        for i in 0..N {
            sc[i] = atol + rtol * y[i].abs();
        }

        // Newton start: the last step's collocation polynomial extrapolated
        // (zero on a first step and after a Newton failure).
        let mut z = [[0.0; N]; 3];
        if !(self.first || self.zero_start) {
            let r = h / state.h_last;
            for (zk, c) in z.iter_mut().zip([C1, C2, 1.0]) {
                let p = self.poly(1.0 + c * r);
                for i in 0..N {
                    zk[i] = p[i] - y[i];
                }
            }
        }
        let outcome = self.newton(state, field, &factors, t, &y, h, z, &sc, newton_tol)?;
        self.zero_start = !matches!(outcome, Newton::Converged(..));
        let (z, iterations) = match outcome {
            Newton::Converged(z, it) => (z, it),
            Newton::Shrink(factor) => {
                self.factors = Some(factors);
                self.reject(state, h * factor);
                return Ok(false);
            }
            Newton::NonFinite => {
                self.factors = Some(factors);
                self.reject_nonfinite(state, h_prop);
                return Ok(false);
            }
        };

        let mut y_new = y;
        for i in 0..N {
            y_new[i] += z[2][i];
            if y[i] >= 0.0 {
                y_new[i] = clear_negative_subnormal(y_new[i]);
            }
        }
        for i in 0..N {
            sc[i] = atol + rtol * y[i].abs().max(y_new[i].abs());
        }
        // Error estimate (8.19): (MU_REAL / h I - J)^{-1} (f0 + sum_k E_k Z_k / h).
        let mut ze = [0.0; N];
        for i in 0..N {
            ze[i] = (E[0] * z[0][i] + E[1] * z[1][i] + E[2] * z[2][i]) / h;
        }
        let solve_real = |rhs: [f64; N]| -> [f64; N] {
            let mut b = SVector::<f64, N>::from(rhs);
            let _ = factors.real.solve_mut(&mut b);
            b.into()
        };
        let mut rhs = f0;
        for i in 0..N {
            rhs[i] += ze[i];
        }
        let mut e = solve_real(rhs);
        let mut err = rms(&e, &sc);
        if err >= 1.0 && (self.first || state.last_rejected) {
            // The stabilised estimate: one more field evaluation.
            let mut ye = y;
            for i in 0..N {
                ye[i] += e[i];
            }
            let mut rhs = state.eval(field, t, &ye)?;
            for i in 0..N {
                rhs[i] += ze[i];
            }
            e = solve_real(rhs);
            err = rms(&e, &sc);
        }
        if !(all_finite(&y_new) && err.is_finite()) {
            self.factors = Some(factors);
            self.reject_nonfinite(state, h_prop);
            return Ok(false);
        }
        // Step-size proposal (`radau5.f`): the safety factor falls with the
        // Newton iterations used.
        let nit = f64::from(NEWTON_MAX);
        let fac = SAFE.min(SAFE * (1.0 + 2.0 * nit) / (f64::from(iterations) + 2.0 * nit));
        let mut quot = (err.powf(0.25) / fac).clamp(1.0 / FAC_UP, FAC_DOWN);
        if err >= 1.0 {
            let h_new = if self.first { 0.1 * h } else { h / quot };
            self.factors = Some(factors);
            self.reject(state, h_new);
            return Ok(false);
        }
        let f_new = state.eval(field, t_new, &y_new)?;
        if !all_finite(&f_new) {
            self.factors = Some(factors);
            self.reject_nonfinite(state, h_prop);
            return Ok(false);
        }
        state.last_nonfinite = false;
        // Gustafsson's predictive controller (`radau5.f`, `PRED`).
        if !self.first {
            let facgus = ((self.hacc / h) * (err * err / self.erracc).powf(0.25) / SAFE)
                .clamp(1.0 / FAC_UP, FAC_DOWN);
            quot = quot.max(facgus);
        }
        self.first = false;
        self.hacc = h;
        self.erracc = err.max(1e-2);
        let mut h_new = (h / quot).min(state.opts.h_max);
        if state.last_rejected {
            h_new = h_new.min(h);
        }
        // Fast convergence and a proposal close to h: keep h, the Jacobian
        // and the LUs (`radau5.f`: `QUOT1 <= HNEW / H <= QUOT2`).
        let fast = self.theta <= THETA_KEEP_JACOBIAN;
        if fast && (KEEP_LO..=KEEP_HI).contains(&(h_new / h)) {
            h_new = h;
        }
        let h_new = keep_proposal_if_cut(h_new, h, h_prop, last, state.opts.h_max);
        // Slow convergence: a fresh Jacobian at the new point.
        self.jac_valid = fast;
        self.jac_current = false;
        self.factors = fast.then_some(factors);
        // Dense output: Q = Z^T P.
        self.y_prev = y;
        for (k, qk) in self.q.iter_mut().enumerate() {
            for i in 0..N {
                qk[i] = z[0][i] * P[0][k] + z[1][i] * P[1][k] + z[2][i] * P[2][k];
            }
        }
        state.accept(h, t_new, y_new, f_new, h_new);
        Ok(true)
    }

    /// The collocation polynomial (order 3 in `s`; no extra evaluation),
    /// see [`Radau5::dense_output`].
    fn dense(&self, state: &State<N>, s: f64) -> [f64; N] {
        self.dense_output(state, s)
    }
}

impl<const N: usize> Radau5<N> {
    /// The simplified Newton iteration of `radau5.f` (`radcor`, label 40) on
    /// `W = TI Z`: real part `(MU_REAL / h - J) dW_1 = (TI F)_1 - MU_REAL / h W_1`,
    /// complex part `(M / h - J) dw = (TI F)_c - M / h w` with
    /// `M = MU_RE + i MU_IM`, `w = W_2 + i W_3`. Converged when
    /// `faccon ||dW|| <= newton_tol`; gives up when the contraction `theta`
    /// reaches 0.99 or the predicted final error says the iteration limit
    /// will not suffice.
    #[allow(clippy::too_many_arguments)]
    fn newton<F: VectorField<N>>(
        &mut self,
        state: &mut State<N>,
        field: &mut F,
        factors: &Factors,
        t: f64,
        y: &[f64; N],
        h: f64,
        z0: [[f64; N]; 3],
        sc: &[f64; N],
        newton_tol: f64,
    ) -> Result<Newton<N>, SimError<F::Error>> {
        let mut z = z0;
        let mut w = [[0.0; N]; 3];
        for (r, wr) in w.iter_mut().enumerate() {
            for i in 0..N {
                wr[i] = TI[r][0] * z[0][i] + TI[r][1] * z[1][i] + TI[r][2] * z[2][i];
            }
        }
        self.faccon = self.faccon.max(f64::EPSILON).powf(0.8);
        self.theta = THETA_KEEP_JACOBIAN;
        let (fr, fre, fim) = (MU_REAL / h, MU_RE / h, MU_IM / h);
        let mut dyno_old = 0.0;
        let mut thq_old = 0.0;
        let mut iteration = 0u32;
        loop {
            if iteration >= NEWTON_MAX {
                return Ok(Newton::Shrink(0.5));
            }
            let mut fz = [[0.0; N]; 3];
            for (k, c) in [C1, C2, 1.0].into_iter().enumerate() {
                let mut yk = *y;
                for i in 0..N {
                    yk[i] += z[k][i];
                }
                fz[k] = state.eval(field, t + c * h, &yk)?;
                if !all_finite(&fz[k]) {
                    return Ok(Newton::NonFinite);
                }
            }
            // Right-hand sides in the transformed variables.
            let mut br = SVector::<f64, N>::zeros();
            let mut bc = SVector::<Complex<f64>, N>::zeros();
            for i in 0..N {
                let tf = |r: usize| TI[r][0] * fz[0][i] + TI[r][1] * fz[1][i] + TI[r][2] * fz[2][i];
                br[i] = tf(0) - fr * w[0][i];
                // (fre + i fim)(w1 + i w2)
                let re = tf(1) - (fre * w[1][i] - fim * w[2][i]);
                let im = tf(2) - (fim * w[1][i] + fre * w[2][i]);
                bc[i] = Complex::new(re, im);
            }
            let _ = factors.real.solve_mut(&mut br);
            let _ = factors.complex.solve_mut(&mut bc);
            iteration += 1;
            let mut ss = 0.0;
            for i in 0..N {
                ss += (br[i] / sc[i]).powi(2)
                    + (bc[i].re / sc[i]).powi(2)
                    + (bc[i].im / sc[i]).powi(2);
            }
            let dyno = if N == 0 {
                0.0
            } else {
                (ss / (3 * N) as f64).sqrt()
            };
            if !dyno.is_finite() {
                return Ok(Newton::NonFinite);
            }
            if iteration > 1 && iteration < NEWTON_MAX {
                let thq = dyno / dyno_old;
                self.theta = if iteration == 2 {
                    thq
                } else {
                    (thq * thq_old).sqrt()
                };
                thq_old = thq;
                if self.theta < 0.99 {
                    self.faccon = self.theta / (1.0 - self.theta);
                    let remaining = f64::from(NEWTON_MAX - 1 - iteration);
                    let dyth = self.faccon * dyno * self.theta.powf(remaining) / newton_tol;
                    if dyth >= 1.0 {
                        let qnewt = dyth.clamp(1e-4, 20.0);
                        return Ok(Newton::Shrink(0.8 * qnewt.powf(-1.0 / (4.0 + remaining))));
                    }
                } else {
                    return Ok(Newton::Shrink(0.5));
                }
            }
            dyno_old = dyno.max(f64::EPSILON);
            for i in 0..N {
                w[0][i] += br[i];
                w[1][i] += bc[i].re;
                w[2][i] += bc[i].im;
            }
            for (k, zk) in z.iter_mut().enumerate() {
                for i in 0..N {
                    zk[i] = T[k][0] * w[0][i] + T[k][1] * w[1][i] + T[k][2] * w[2][i];
                }
            }
            if self.faccon * dyno <= newton_tol {
                return Ok(Newton::Converged(z, iteration));
            }
        }
    }
}
