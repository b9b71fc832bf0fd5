//! nh3d-onboard: the bounded controller as it runs on the vehicle.
//!
//! The CLF-QP safety filter of nh3d-saturate (same problem, same scaling, same
//! fallback, same sampled-data hold check; its README states the problem and
//! the feasibility proof) in `#![no_std]` form: no allocation, no unsafe code,
//! no panic (proved at link time by `cargo xtask test`'s no-panic step,
//! `examples/nopanic_probe.rs`), and an exact active-set QP solver with a
//! KKT certificate and a stated worst case ([`qp`]) instead of an interior
//! point method. Every formula of the control law (`V`, the input row, the
//! law, the kinematics) comes from nh3d-generated's fused functions
//! (`law_and_filter_terms`, `filter_terms`, `lyapunov`, `open_loop_field`);
//! what is written here is the filter's own algorithm.
//!
//! ```
//! use nh3d_generated::{Gains, Spherical};
//! use nh3d_onboard::{ActiveSet, Bounds, ExactFilter, FilterConfig};
//! let f = ExactFilter::new(Bounds::DEFAULT, FilterConfig::DEFAULT);
//! let mut warm = ActiveSet::EMPTY;
//! let s = Spherical { rho: 1.0, delta: 0.3, gamma: 0.2, zeta: 1.47, theta: 0.1 };
//! let out = f.filter(&s, &Gains::PAPER, &mut warm).unwrap();
//! assert!(out.a_dot_u < 0.0);
//! ```
#![no_std]
#![forbid(unsafe_code)]
#![allow(clippy::needless_range_loop)] // small fixed-size index arithmetic reads better with indices

pub mod bounds;
pub mod config;
pub mod filter;
pub mod flow;
pub mod hold;
pub mod problem;
pub mod qp;

pub use bounds::{
    box_steepest_vertex, clamp_to_box, clipped, d_star, steepest_vertex, Bounds, BoundsError,
    COS_THETA_FLOOR,
};
pub use config::{ConfigError, FilterConfig};
pub use filter::{ExactFilter, FallbackReason, FilterError, FilterPath, Filtered};
pub use flow::{held_flow, HeldFlow, HeldPath};
pub use hold::{HoldAction, HoldPrediction, HOLD_HALVINGS, HOLD_REPAIR_HALVINGS, HOLD_SUBSTEPS};
pub use problem::{fallback, hard_ok, QpData, ScaledProblem, HARD_REL_TOL};
pub use qp::{ActiveSet, Certificate, QpError, ScaledQp, Solution, KKT_TOL, MAX_KKT_SOLVES};
