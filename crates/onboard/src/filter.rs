//! The whole filter: generated terms, box, `d*`, soft and hard rows, the
//! exact QP, the closed-form fallback and the hold check.

use core::fmt;

use nh3d_generated::{filter_terms, law_and_filter_terms, Gains, LawError, Spherical};

use crate::bounds::{box_steepest_vertex, clamp_to_box, Bounds};
use crate::config::FilterConfig;
use crate::hold::{hold_check_with, HoldAction};
use crate::problem::{dot, fallback, QpData};
use crate::qp::{ActiveSet, Certificate, QpError};

/// Why the filter used the closed-form fallback instead of a QP answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FallbackReason {
    /// The exact solver returned no certified optimum.
    Solver(QpError),
    /// The scaled problem had a non-finite entry, or the answer (after
    /// clamping to the box) failed the hard-decrease check.
    Verification,
    /// `d*(Theta) = 0`: no admissible input decreases `V` (only at
    /// `Theta = 0` for valid bounds; the clipped nominal input is returned).
    NoDecreaseAvailable,
}

/// Which code path produced the input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterPath {
    /// The nominal input met every constraint; returned bit-for-bit (with the
    /// hold check, times [`Filtered::hold_scale`]).
    Passthrough,
    /// The exact, KKT-certified QP optimum.
    Qp,
    /// The closed-form fallback: within the bounds and meeting the hard decrease.
    Fallback(FallbackReason),
}

/// Result of one filter step. `P` is the path type: [`FilterPath`] here;
/// nh3d-saturate, which also answers with Clarabel, uses its own path type
/// and this same struct.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Filtered<P = FilterPath> {
    /// The input `[v, q, r~]`.
    pub u: [f64; 3],
    /// Which path produced it.
    pub path: P,
    /// Violation of the soft decay in `dV/dt` units: `max(0, a.u + alpha V)`.
    pub slack: f64,
    /// `d*(Theta)`.
    pub d_star: f64,
    /// `a(Theta).u = dV/dt` under `u`.
    pub a_dot_u: f64,
    /// The barrier CLF value `V(Theta)` (eq. `V_def`).
    pub lyapunov: f64,
    /// The input row `a(Theta)`.
    pub a: [f64; 3],
    /// Factor the hold check applied ([`crate::hold`]): 1 when it passed as
    /// computed or without a hold check, `2^-k` after `k` halvings, 0 when the
    /// vehicle is held still. Below 1 the hard row holds only scaled.
    pub hold_scale: f64,
    /// What the hold check did.
    pub hold: HoldAction,
    /// The exact solver's KKT certificate, when it produced the answer.
    pub certificate: Option<Certificate>,
    /// Equality-constrained solves of the exact solver at this step.
    pub kkt_solves: u32,
}

/// Why a filter step failed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FilterError {
    /// The generated law refused the state or the gains, or an output was
    /// not finite (for example `a_v` at `rho = 0`, outside D).
    Law(LawError),
    /// A nominal input is not finite.
    NonFiniteNominal,
}

impl fmt::Display for FilterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FilterError::Law(e) => write!(f, "law: {e}"),
            FilterError::NonFiniteNominal => write!(f, "nominal input is not finite"),
        }
    }
}

impl core::error::Error for FilterError {}

impl From<LawError> for FilterError {
    fn from(e: LawError) -> Self {
        FilterError::Law(e)
    }
}

/// The on-board CLF-QP safety filter: plain data (bounds, configuration,
/// scales), no solver state; the warm start is the caller's [`ActiveSet`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExactFilter {
    bounds: Bounds,
    cfg: FilterConfig,
    /// Box scales `S = [max(|v_min|, v_max), q_max, r_max]`.
    scale: [f64; 3],
}

impl ExactFilter {
    /// The filter for valid bounds and configuration (both validated by
    /// their constructors, so this cannot fail).
    #[must_use]
    pub fn new(bounds: Bounds, cfg: FilterConfig) -> ExactFilter {
        ExactFilter {
            bounds,
            cfg,
            scale: [
                bounds.v_min().abs().max(bounds.v_max()),
                bounds.q_max(),
                bounds.r_max(),
            ],
        }
    }

    /// The bounds.
    #[must_use]
    pub fn bounds(&self) -> &Bounds {
        &self.bounds
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// Box scales `S = [max(|v_min|, v_max), q_max, r_max]` of the scaled QP.
    #[must_use]
    pub fn scale(&self) -> [f64; 3] {
        self.scale
    }

    /// The box the filter enforces at range `rho`: the bounds with the speed
    /// limits capped by the range rate (`|v| <= lambda rho`,
    /// [`FilterConfig::with_range_rate`]); still valid bounds for `rho > 0`.
    #[must_use]
    pub fn effective_bounds(&self, rho: f64) -> Bounds {
        match self.cfg.range_rate() {
            Some(l) if rho.is_finite() && rho > 0.0 => self.bounds.with_speed_cap(l * rho),
            _ => self.bounds,
        }
    }

    /// The QP data at `state` for the nominal input `u_nom` (one generated
    /// `filter_terms` call for `V`, the row and `cos theta`).
    ///
    /// # Errors
    ///
    /// [`FilterError::Law`] for a state outside D (including `rho = 0` and
    /// non-finite fields) or bad gains.
    pub fn qp_data(
        &self,
        state: &Spherical,
        gains: &Gains,
        u_nom: [f64; 3],
    ) -> Result<QpData, FilterError> {
        let t = filter_terms(state, gains)?;
        Ok(QpData::from_cos(
            u_nom,
            t.input_row,
            t.lyapunov,
            &self.effective_bounds(state.rho),
            t.cos_theta,
        ))
    }

    /// Filter the paper's nominal law (Theorem 1) at `state`; the law, `V`,
    /// the row and `cos theta` from one generated `law_and_filter_terms`.
    /// `warm` is the previous step's active set (updated).
    ///
    /// # Errors
    ///
    /// [`FilterError::Law`] for a state outside D (including `rho = 0` and
    /// non-finite fields), bad gains, or a non-finite law output.
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn filter(
        &self,
        state: &Spherical,
        gains: &Gains,
        warm: &mut ActiveSet,
    ) -> Result<Filtered, FilterError> {
        let t = law_and_filter_terms(state, gains)?;
        let n = t.inputs;
        let data = QpData::from_cos(
            [n.v, n.q, n.r_tilde],
            t.input_row,
            t.lyapunov,
            &self.effective_bounds(state.rho),
            t.cos_theta,
        );
        Ok(self.filter_data(state, gains, &data, warm))
    }

    /// Filter an arbitrary finite nominal input `u_nom = [v, q, r~]`.
    ///
    /// # Errors
    ///
    /// As [`ExactFilter::filter`]; [`FilterError::NonFiniteNominal`].
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn filter_nominal(
        &self,
        state: &Spherical,
        gains: &Gains,
        u_nom: [f64; 3],
        warm: &mut ActiveSet,
    ) -> Result<Filtered, FilterError> {
        if !u_nom.iter().all(|x| x.is_finite()) {
            return Err(FilterError::NonFiniteNominal);
        }
        let data = self.qp_data(state, gains, u_nom)?;
        Ok(self.filter_data(state, gains, &data, warm))
    }

    /// The filter proper on the data at `state`, then the hold check.
    #[must_use]
    pub fn filter_data(
        &self,
        state: &Spherical,
        gains: &Gains,
        data: &QpData,
        warm: &mut ActiveSet,
    ) -> Filtered {
        let out = self.filter_instant(data, warm);
        self.held(state, gains, data, out)
    }

    /// The hold check on a path's answer `out` (identity without a hold
    /// period); used by every solver.
    #[must_use]
    pub fn held<P>(
        &self,
        state: &Spherical,
        gains: &Gains,
        data: &QpData,
        out: Filtered<P>,
    ) -> Filtered<P> {
        let Some(h) = self.cfg.hold() else {
            return out;
        };
        let w = box_steepest_vertex(data.a, data.lo, data.hi);
        let held = hold_check_with(self.cfg.hold_prediction(), state, gains, out.u, w, h);
        Filtered {
            hold_scale: held.scale,
            hold: held.action,
            ..self.finish(data, held.u, out.path)
        }
        .with_qp(out.certificate, out.kkt_solves)
    }

    /// The filter at the sample instant (no hold check): passthrough, the
    /// exact QP (warm-started from `warm`, which it updates) or the fallback.
    #[must_use]
    pub fn filter_instant(&self, data: &QpData, warm: &mut ActiveSet) -> Filtered {
        let u_nom = data.u_nom;
        if data.admits(u_nom, &self.cfg) {
            return self.finish(data, u_nom, FilterPath::Passthrough);
        }
        if data.d_star.is_nan() || data.d_star <= 0.0 {
            let u = clamp_to_box(u_nom, data.lo, data.hi);
            return self.finish(
                data,
                u,
                FilterPath::Fallback(FallbackReason::NoDecreaseAvailable),
            );
        }
        let reason = match data.scaled(&self.cfg, self.scale) {
            None => FallbackReason::Verification,
            Some(sp) => match sp.qp.solve(*warm) {
                Ok(sol) => {
                    *warm = sol.active;
                    match data.unscale(&sp, sol.x, &self.cfg) {
                        Some(u) => {
                            return self
                                .finish(data, u, FilterPath::Qp)
                                .with_qp(Some(sol.certificate), sol.kkt_solves)
                        }
                        None => FallbackReason::Verification,
                    }
                }
                Err(e) => {
                    *warm = ActiveSet::EMPTY;
                    FallbackReason::Solver(e)
                }
            },
        };
        let u = fallback(data, &self.cfg);
        self.finish(data, u, FilterPath::Fallback(reason))
    }

    /// The output record of input `u` on `path` (hold not applied).
    #[must_use]
    pub fn finish<P>(&self, data: &QpData, u: [f64; 3], path: P) -> Filtered<P> {
        let au = dot(data.a, u);
        Filtered {
            u,
            path,
            slack: (au + self.cfg.alpha() * data.v).max(0.0),
            d_star: data.d_star,
            a_dot_u: au,
            lyapunov: data.v,
            a: data.a,
            hold_scale: 1.0,
            hold: HoldAction::Kept,
            certificate: None,
            kkt_solves: 0,
        }
    }
}

impl<P> Filtered<P> {
    fn with_qp(self, certificate: Option<Certificate>, kkt_solves: u32) -> Filtered<P> {
        Filtered {
            certificate,
            kkt_solves,
            ..self
        }
    }

    /// The same step with its path translated (nh3d-saturate's richer path).
    #[must_use]
    pub fn map_path<Q>(self, f: impl FnOnce(P) -> Q) -> Filtered<Q> {
        Filtered {
            u: self.u,
            path: f(self.path),
            slack: self.slack,
            d_star: self.d_star,
            a_dot_u: self.a_dot_u,
            lyapunov: self.lyapunov,
            a: self.a,
            hold_scale: self.hold_scale,
            hold: self.hold,
            certificate: self.certificate,
            kkt_solves: self.kkt_solves,
        }
    }
}
