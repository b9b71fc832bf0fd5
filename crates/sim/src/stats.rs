//! Per-run cost counters.

/// Counters of one run.
///
/// `Eq` holds because [`Stats::stiff_switch_t`] is always a finite time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stats {
    /// Accepted steps.
    pub accepted_steps: u64,
    /// Rejected trial steps (error too large, non-finite values, or with
    /// the implicit methods a singular iteration matrix or, with
    /// [`Method::Radau5`](crate::Method::Radau5), a Newton iteration that
    /// did not converge).
    pub rejected_steps: u64,
    /// Evaluations of the vector field (in sampled-data mode: of the
    /// plant), including the one or two of each (re)start and the `N + 1`
    /// of each finite-difference Jacobian.
    pub field_evals: u64,
    /// Evaluations of the sampled-data controller (0 in continuous mode).
    pub controller_evals: u64,
    /// Evaluations of event functions (including root-finding iterations).
    pub event_evals: u64,
    /// Jacobians (`df/dy` and `df/dt`) of the implicit steps, of either kind:
    /// the analytic ones ([`VectorField::jacobian`](crate::VectorField::jacobian),
    /// counted in [`Stats::analytic_jacobian_evals`] too, no field
    /// evaluation) and the finite-difference ones (`N + 1` field evaluations
    /// each, counted in `field_evals` too); 0 for the explicit methods.
    pub jacobian_evals: u64,
    /// Of [`Stats::jacobian_evals`], those given by the field in closed form
    /// (the rest, `jacobian_evals - analytic_jacobian_evals`, are finite
    /// differences).
    pub analytic_jacobian_evals: u64,
    /// LU factorisations of the implicit methods' iteration matrices: one
    /// of `I / (h gamma) - J` per Rosenbrock trial step; two (one real, one
    /// complex) per Radau iteration matrix, made only when the step size or
    /// the Jacobian changed; 0 for the explicit methods.
    pub lu_decompositions: u64,
    /// With [`Method::Auto`](crate::Method::Auto) or
    /// [`Method::AutoRadau5`](crate::Method::AutoRadau5): the time at which
    /// the run switched from DOP853 to the stiff method (the start of its
    /// first step);
    /// `None` if it did not switch (always `None` for the other methods).
    pub stiff_switch_t: Option<f64>,
}

// `stiff_switch_t` is a finite time whenever it is set, so equality is
// reflexive.
impl Eq for Stats {}

impl Stats {
    /// Copies the integrator's counters (steps, field evaluations,
    /// Jacobians, LU factorisations, switch time) into `self`, keeping the
    /// driver's own counters (controller and event evaluations).
    pub(crate) fn take_integrator(&mut self, s: &Stats) {
        self.accepted_steps = s.accepted_steps;
        self.rejected_steps = s.rejected_steps;
        self.field_evals = s.field_evals;
        self.jacobian_evals = s.jacobian_evals;
        self.analytic_jacobian_evals = s.analytic_jacobian_evals;
        self.lu_decompositions = s.lu_decompositions;
        self.stiff_switch_t = s.stiff_switch_t;
    }
}
