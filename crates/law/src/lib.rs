#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod coords;
mod error;
mod law;
pub mod sigma;
mod tracker;
mod types;

pub use coords::{cartesian_to_spherical, spherical_to_cartesian};
pub use error::{LawError, AXIS_TOL, COS_ZETA_MIN, GAIN_MAX, GAIN_MIN, STATE_MAX};
pub use law::{cartesian_field, closed_loop_field, decay, errors, law, lyapunov, open_loop_field};
pub use tracker::{unwrap_near, wrap, Tracker};
pub use types::{Cartesian, Errors, Gains, Inputs, Spherical, Target};
