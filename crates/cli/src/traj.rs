//! The data of a simulated trajectory, shared by `simulate` (which makes
//! it), `plot` and `bounded` (which draw and measure it): its own module so
//! that the figures do not import the command that runs them.

use nh3d_certify::PathCounts;
use nh3d_generated::Spherical;

/// An initial condition as given and its spherical state.
#[derive(Clone, Debug)]
pub struct Ic {
    /// As written on the command line (or the paper's name).
    pub label: String,
    /// Spherical initial state (angles continuous from here on).
    pub sph: Spherical,
}

/// One output row.
#[derive(Clone, Copy, Debug)]
pub struct Row {
    /// Time.
    pub t: f64,
    /// `x, y, z, psi, theta`.
    pub cart: [f64; 5],
    /// `rho, delta, gamma, zeta, theta`.
    pub sph: [f64; 5],
    /// The applied inputs `v, q, r` with the physical yaw rate
    /// `r = r_tilde cos theta` (elsewhere `u[2]` is `r~`: see [`Row::input`]).
    pub applied: [f64; 3],
    /// The barrier Lyapunov function V (eq. `V_def`).
    pub lyapunov: f64,
}

impl Row {
    /// The applied input as the controller gave it, `[v, q, r~]`
    /// (`r~ = r / cos theta`; `r~ = 0` where `cos theta = 0`).
    #[must_use]
    pub fn input(&self) -> [f64; 3] {
        let c = self.sph[4].cos();
        let r_tilde = if c == 0.0 { 0.0 } else { self.applied[2] / c };
        [self.applied[0], self.applied[1], r_tilde]
    }
}

/// How a run ended.
#[derive(Clone, Debug)]
pub enum Outcome {
    /// `t_end` reached.
    End,
    /// V fell below `simulate::V_STOP` at this time.
    Converged(f64),
    /// A failure (barrier reached, integrator or law error).
    Failed(String),
}

/// A simulated trajectory.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// The initial condition.
    pub ic: Ic,
    /// Output rows.
    pub rows: Vec<Row>,
    /// How it ended.
    pub outcome: Outcome,
    /// Controller paths (every evaluation; saturated/clipped variants).
    pub paths: PathCounts,
}
