//! The Rosenbrock stepper ([`Method::Rodas4`]): the method of `rodas.f`
//! (coefficients in [`tableau`]) with the field's analytic Jacobian if it
//! has one ([`VectorField::jacobian`]), else a forward-difference one, and
//! nalgebra's LU (partial pivoting) of `I / (h gamma) - J`, `rodas.f`'s
//! step-size control with Gustafsson's predictive controller, and its
//! 3rd-order continuous extension.

mod tableau;

use crate::error::SimError;
use crate::field::VectorField;
use crate::integrator::{all_finite, keep_proposal_if_cut, State, Stepper};
use crate::options::Method;
use nalgebra::{DMatrix, SMatrix, SVector, LU};
use tableau::*;

/// Relative increment of the forward-difference Jacobian.
const SQRT_EPS: f64 = 1.490_116_119_384_765_6e-8;
/// Floor of `|y_j|` (and of `|t|` relative to the time scale) in the increment.
const JAC_FLOOR: f64 = 1e-5;

/// RODAS's memory between steps: the Jacobian at the current point, the
/// Gustafsson controller's last accepted step, the dense-output
/// coefficients of the last accepted step.
#[derive(Debug, Clone)]
pub(crate) struct Rodas4<const N: usize> {
    /// `df/dy` at `(t, y)` (valid if `jac_valid`).
    jac: SMatrix<f64, N, N>,
    /// `df/dt` at `(t, y)`.
    dfdt: [f64; N],
    /// Whether `jac` and `dfdt` belong to the current `(t, y)` and field.
    jac_valid: bool,
    /// Gustafsson controller memory (last accepted `h` and error).
    hacc: f64,
    erracc: f64,
    /// No accepted step since the start, a restart or the `Auto` switch.
    first: bool,
    rcont: [[f64; N]; 4],
}

impl<const N: usize> Rodas4<N> {
    pub(crate) fn new() -> Self {
        Self {
            jac: SMatrix::zeros(),
            dfdt: [0.0; N],
            jac_valid: false,
            hacc: 0.0,
            erracc: 1.0,
            first: true,
            rcont: [[0.0; N]; 4],
        }
    }

    /// `df/dy` and `df/dt` at the current point ([`jacobian_at`]).
    fn jacobian<F: VectorField<N>>(
        &mut self,
        state: &mut State<N>,
        field: &mut F,
    ) -> Result<(), SimError<F::Error>> {
        let (jac, dfdt) = jacobian_at(state, field, true)?;
        self.jac = jac;
        self.dfdt = dfdt;
        self.jac_valid = true;
        Ok(())
    }
}

/// `(df/dy, df/dt)` at one point, as [`jacobian_at`] returns it.
pub(crate) type JacobianAt<const N: usize> = (SMatrix<f64, N, N>, [f64; N]);

/// The floor of `|y_j|` in the Jacobian increment: `atol / rtol` (the
/// magnitude below which the absolute tolerance dominates), or `1e-5` if
/// that is 0.
fn jac_floor<const N: usize>(state: &State<N>) -> f64 {
    let r = state.opts.atol / state.opts.rtol;
    if r > 0.0 {
        r
    } else {
        JAC_FLOOR
    }
}

/// `df/dy` and `df/dt` at the current point `(state.t, state.y)` of the
/// implicit steppers: the field's analytic Jacobian if it has one
/// ([`VectorField::jacobian`]), else forward differences from `state.f`
/// (column `j` with increment `sqrt(eps) * max(|y_j|, atol / rtol)`,
/// `N` field evaluations, and if `with_dt` `df/dt` with increment
/// `sqrt(eps) * max(|t|, 1e-5 * time_scale)`, one more; without it `df/dt`
/// is returned as 0). Counted in [`Stats`](crate::Stats). A non-finite
/// Jacobian stops the run (no NaN passed into an LU).
pub(crate) fn jacobian_at<const N: usize, F: VectorField<N>>(
    state: &mut State<N>,
    field: &mut F,
    with_dt: bool,
) -> Result<JacobianAt<N>, SimError<F::Error>> {
    let (t, y, f0) = (state.t, state.y, state.f);
    let mut jac = SMatrix::<f64, N, N>::zeros();
    let mut dfdt = [0.0; N];
    if let Some(analytic) = field.jacobian(t, &y) {
        let j = analytic.map_err(|source| SimError::Field { t, source })?;
        jac = SMatrix::from_fn(|r, c| j.dy[r][c]);
        dfdt = j.dt;
        state.stats.jacobian_evals += 1;
        state.stats.analytic_jacobian_evals += 1;
    } else {
        let floor = jac_floor(state);
        for j in 0..N {
            let mut yp = y;
            yp[j] = y[j] + SQRT_EPS * y[j].abs().max(floor);
            let d = yp[j] - y[j];
            let fp = state.eval(field, t, &yp)?;
            for i in 0..N {
                jac[(i, j)] = (fp[i] - f0[i]) / d;
            }
        }
        if with_dt {
            let tp = t + SQRT_EPS * t.abs().max(JAC_FLOOR * state.time_scale);
            let ft = state.eval(field, tp, &y)?;
            let dt = tp - t;
            for i in 0..N {
                dfdt[i] = (ft[i] - f0[i]) / dt;
            }
        }
        state.stats.jacobian_evals += 1;
    }
    if !(jac.iter().all(|v| v.is_finite()) && all_finite(&dfdt)) {
        return Err(SimError::NonFiniteState { t });
    }
    Ok((jac, dfdt))
}

impl<const N: usize> Stepper<N> for Rodas4<N> {
    fn method(&self) -> Method {
        Method::Rodas4
    }

    fn hinit_order(&self) -> f64 {
        4.0
    }

    fn reset(&mut self) {
        self.jac_valid = false;
        self.first = true;
    }

    /// One RODAS trial step (a Jacobian if the current one is stale, one LU,
    /// 5 field evaluations, and `f(t_new, y_new)` on acceptance).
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
            self.jacobian(state, field)?;
        }
        let (rtol, atol, h_max) = (state.opts.rtol, state.opts.atol, state.opts.h_max);
        let (t, y, f0) = (state.t, state.y, state.f);
        let fac = 1.0 / (h * GAMMA);
        let w = DMatrix::from_fn(N, N, |i, j| {
            if i == j {
                fac - self.jac[(i, j)]
            } else {
                -self.jac[(i, j)]
            }
        });
        let lu = LU::new(w);
        state.stats.lu_decompositions += 1;
        if !lu.is_invertible() {
            state.reject(0.5 * h_prop);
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
        let f2 = state.eval(field, t + C2 * h, &y2)?;
        let k2 = solve(stage_rhs(&f2, D2, &[(C21, &k1)]));
        let y3 = add(&y, &lin(&[(A31, &k1), (A32, &k2)]));
        let f3 = state.eval(field, t + C3 * h, &y3)?;
        let k3 = solve(stage_rhs(&f3, D3, &[(C31, &k1), (C32, &k2)]));
        let y4 = add(&y, &lin(&[(A41, &k1), (A42, &k2), (A43, &k3)]));
        let f4 = state.eval(field, t + C4 * h, &y4)?;
        let k4 = solve(stage_rhs(&f4, D4, &[(C41, &k1), (C42, &k2), (C43, &k3)]));
        let y5 = add(&y, &lin(&[(A51, &k1), (A52, &k2), (A53, &k3), (A54, &k4)]));
        let f5 = state.eval(field, t_new, &y5)?;
        let k5 = solve(stage_rhs(
            &f5,
            0.0,
            &[(C51, &k1), (C52, &k2), (C53, &k3), (C54, &k4)],
        ));
        let y_emb = add(&y5, &k5);
        let f6 = state.eval(field, t_new, &y_emb)?;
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
            state.reject_nonfinite(h_prop);
            return Ok(false);
        }
        let mut fac = (err.powf(0.25) / SAFE).clamp(FAC2, FAC1);
        if err > 1.0 {
            state.last_nonfinite = false;
            state.reject(h / fac);
            return Ok(false);
        }
        let f_new = state.eval(field, t_new, &y_new)?;
        if !all_finite(&f_new) {
            state.reject_nonfinite(h_prop);
            return Ok(false);
        }
        state.last_nonfinite = false;
        // Gustafsson's predictive controller (`rodas.f`, `PRED`).
        if !self.first {
            let facgus =
                ((self.hacc / h) * (err * err / self.erracc).powf(0.25) / SAFE).clamp(FAC2, FAC1);
            fac = fac.max(facgus);
        }
        self.first = false;
        self.hacc = h;
        self.erracc = err.max(1e-2);
        let mut h_new = (h / fac).min(h_max);
        if state.last_rejected {
            h_new = h_new.min(h);
        }
        let h_new = keep_proposal_if_cut(h_new, h, h_prop, last, h_max);
        let ks = [&k1, &k2, &k3, &k4, &k5];
        let mut rc = [[0.0; N]; 4];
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
        self.jac_valid = false;
        state.accept(h, t_new, y_new, f_new, h_new);
        Ok(true)
    }

    /// `rodas.f`'s continuous extension, 3rd order, no extra evaluation.
    fn dense(&self, _state: &State<N>, s: f64) -> [f64; N] {
        let s1 = 1.0 - s;
        let rc = &self.rcont;
        let mut out = [0.0; N];
        for (i, o) in out.iter_mut().enumerate() {
            *o = rc[0][i] * s1 + s * (rc[1][i] + s1 * (rc[2][i] + s * rc[3][i]));
        }
        out
    }
}
