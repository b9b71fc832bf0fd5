#![doc = include_str!("../README.md")]
#![allow(clippy::needless_range_loop)] // small fixed-size index arithmetic reads better with indices

// The input box, the problem data, the fallback and the hold check live in
// nh3d-onboard (no_std, one home for the vehicle and for this crate); this
// crate adds Clarabel (the solver of record) with its polish, and the choice
// of solver.
mod config;
mod filter;
mod polish;

pub use config::{ConfigError, FilterConfig, Solver, UnknownSolver};
pub use filter::{
    box_disagreement, CrossCheck, FallbackReason, FilterError, FilterPath, Filtered, QpAnswer,
    QpStats, SafetyFilter, IPM_TOL,
};
pub use nh3d_onboard::{
    clipped, d_star, steepest_vertex, ActiveSet, Bounds, BoundsError, Certificate, HoldAction,
    HoldPrediction, QpData, QpError, ScaledQp, COS_THETA_FLOOR, HARD_REL_TOL, HOLD_HALVINGS,
    HOLD_REPAIR_HALVINGS, HOLD_SUBSTEPS,
};
pub use polish::{Polish, POLISH_ROUNDS, POLISH_TOL};

/// Closed-form fallback ([`nh3d_onboard::fallback`]) with this crate's
/// configuration: the point on the segment from the clipped nominal to the
/// steepest vertex that first meets `a.u <= min(-kappa L, max(-alpha V, -d*))`.
#[must_use]
pub fn fallback(data: &QpData, cfg: &FilterConfig) -> [f64; 3] {
    nh3d_onboard::fallback(data, cfg.onboard())
}
