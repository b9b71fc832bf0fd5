//! Per-run cost counters.

/// Counters of one run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Accepted steps.
    pub accepted_steps: u64,
    /// Rejected trial steps (error too large or non-finite values).
    pub rejected_steps: u64,
    /// Evaluations of the vector field (in sampled-data mode: of the
    /// plant), including the one or two of each (re)start.
    pub field_evals: u64,
    /// Evaluations of the sampled-data controller (0 in continuous mode).
    pub controller_evals: u64,
    /// Evaluations of event functions (including root-finding iterations).
    pub event_evals: u64,
}
