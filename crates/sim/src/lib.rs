#![doc = include_str!("../README.md")]

mod auto;
mod dop853;
mod dopri5;
mod error;
mod event_tracker;
mod events;
mod field;
mod grid;
mod integrator;
mod options;
mod radau;
mod rodas;
mod solve;
mod stats;
mod zoh;

pub use error::{InvalidInput, SimError};
pub use events::{brent, Direction, Event, EventHit, EVENT_T_TOL};
pub use field::{
    fallible, infallible, with_jacobian, InfallibleField, Jacobian, VectorField, WithJacobian,
};
pub use grid::{Grid, MAX_GRID_POINTS};
pub use integrator::Integrator;
pub use options::{Method, Options};
pub use solve::{solve, solve_keep_partial, Failed, Solution};
pub use stats::Stats;
pub use zoh::{simulate_zoh, simulate_zoh_keep_partial, ZohSample, ZohSolution};
