//! Continuous-time driver: adaptive integration sampled on a fixed grid.

use crate::error::SimError;
use crate::event_tracker::EventTracker;
use crate::events::{Event, EventHit};
use crate::field::VectorField;
use crate::grid::Grid;
use crate::integrator::Integrator;
use crate::options::Options;
use crate::stats::Stats;

/// Result of [`solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct Solution<const N: usize> {
    /// `(t, y(t))` at every grid time up to the end of the run, from the
    /// dense output (exact step values where a grid time is a step end).
    /// When a terminal event stops the run, the last sample is the event
    /// point `(t_e, y(t_e))`.
    pub samples: Vec<(f64, [f64; N])>,
    /// Every event occurrence in time order, the terminal one (if any) last.
    pub events: Vec<EventHit<N>>,
    /// The terminal event that stopped the run; `None` if `t_end` was reached.
    pub terminal: Option<EventHit<N>>,
    /// Cost counters.
    pub stats: Stats,
}

impl<const N: usize> Solution<N> {
    /// The last sample (`t_end` or the terminal event).
    #[must_use]
    pub fn last(&self) -> (f64, [f64; N]) {
        // `samples` always holds at least the initial point.
        self.samples[self.samples.len() - 1]
    }
}

/// Integrates `dy/dt = field(t, y)` from `(grid.t0(), y0)` to
/// `grid.t_end()` with the adaptive Dormand–Prince method chosen by
/// [`Options::method`] (5(4) by default), samples the solution at every grid
/// time through the continuous extension (steps are not shortened for
/// output, only the last one lands on `t_end`), and stops at the first
/// terminal event. With [`Method::Dop853`](crate::Method::Dop853) the 3
/// extra stages of the 7th-order extension are evaluated only on steps that
/// contain an interior output time or an event crossing.
///
/// # Errors
/// Any [`SimError`]: invalid options, a field error, step-size underflow,
/// a non-finite state, or too many steps.
///
/// ```
/// use nh3d_sim::{infallible, solve, Event, Grid, Options};
/// let sol = solve(
///     infallible(|_t, y: &[f64; 1]| [-y[0]]),
///     [1.0],
///     Grid::new(0.0, 10.0, 0.5).unwrap(),
///     &Options::default(),
///     &mut [Event::terminal(|_t, y: &[f64; 1]| y[0] - 0.5)],
/// )
/// .unwrap();
/// let hit = sol.terminal.unwrap();
/// approx::assert_abs_diff_eq!(hit.t, 2f64.ln(), epsilon = 1e-9);
/// ```
pub fn solve<const N: usize, F: VectorField<N>>(
    field: F,
    y0: [f64; N],
    grid: Grid,
    opts: &Options,
    events: &mut [Event<'_, N>],
) -> Result<Solution<N>, SimError<F::Error>> {
    solve_keep_partial(field, y0, grid, opts, events).map_err(|f| f.error)
}

/// A run that failed part-way: what it computed before the failure, and the
/// failure. Returned by [`solve_keep_partial`] and
/// [`simulate_zoh_keep_partial`](crate::simulate_zoh_keep_partial), so that a
/// caller can still show (or write) the trajectory up to the failure.
#[derive(Debug, Clone, PartialEq)]
pub struct Failed<S, E> {
    /// The samples and events up to the last accepted step before the
    /// failure (`terminal` is `None`), and the counters up to the failure.
    /// No samples if the run failed before its first step (invalid options,
    /// a non-finite or failing start). Boxed: a solution is large beside
    /// the error.
    pub partial: Box<S>,
    /// Why the run stopped.
    pub error: SimError<E>,
}

/// [`solve`], keeping on failure what was computed before it: the same
/// samples, events and counters as [`solve`] on success, and on failure a
/// [`Failed`] holding the samples (grid times up to the last accepted step),
/// events and counters so far beside the error.
///
/// # Errors
/// As [`solve`], wrapped in [`Failed`] with the partial solution.
pub fn solve_keep_partial<const N: usize, F: VectorField<N>>(
    mut field: F,
    y0: [f64; N],
    grid: Grid,
    opts: &Options,
    events: &mut [Event<'_, N>],
) -> Result<Solution<N>, Failed<Solution<N>, F::Error>> {
    let out = Solution {
        samples: Vec::new(),
        events: Vec::new(),
        terminal: None,
        stats: Stats::default(),
    };
    with_integrator(grid.t0(), y0, opts, out, |integ, out| {
        run(&mut field, integ, y0, grid, events, out)
    })
}

/// A partial result and the counters it carries ([`Solution`], [`ZohSolution`](crate::ZohSolution)).
pub(crate) trait Partial {
    fn stats_mut(&mut self) -> &mut Stats;
}

impl<const N: usize> Partial for Solution<N> {
    fn stats_mut(&mut self) -> &mut Stats {
        &mut self.stats
    }
}

/// Runs `run` on a new integrator at `(t0, y0)`, filling `out`; copies the
/// integrator's counters into `out` whatever the outcome, and on failure
/// returns `out` as the partial result beside the error.
pub(crate) fn with_integrator<const N: usize, S: Partial, E>(
    t0: f64,
    y0: [f64; N],
    opts: &Options,
    mut out: S,
    run: impl FnOnce(&mut Integrator<N>, &mut S) -> Result<(), SimError<E>>,
) -> Result<S, Failed<S, E>> {
    let mut integ = match Integrator::new(t0, y0, opts) {
        Ok(integ) => integ,
        Err(error) => {
            return Err(Failed {
                partial: Box::new(out),
                error,
            })
        }
    };
    let result = run(&mut integ, &mut out);
    out.stats_mut().take_integrator(&integ.stats());
    match result {
        Ok(()) => Ok(out),
        Err(error) => Err(Failed {
            partial: Box::new(out),
            error,
        }),
    }
}

/// The integration loop of [`solve_keep_partial`], appending to `out` as it goes.
fn run<const N: usize, F: VectorField<N>>(
    field: &mut F,
    integ: &mut Integrator<N>,
    y0: [f64; N],
    grid: Grid,
    events: &mut [Event<'_, N>],
    out: &mut Solution<N>,
) -> Result<(), SimError<F::Error>> {
    let (t0, t_end) = (grid.t0(), grid.t_end());
    integ.start(field, t_end)?;
    let mut tracker = EventTracker::new(events, t0, &y0, &mut out.stats);
    out.samples.reserve(grid.len());
    out.samples.push((t0, y0));
    let mut next = 1usize;
    while integ.t() < t_end {
        integ.step(field, t_end)?;
        let hit = tracker.check(events, integ, field, &mut out.stats, &mut out.events)?;
        let t_stop = hit.map_or(integ.t(), |h| h.t);
        while next < grid.len() && grid.time(next) <= t_stop {
            let t = grid.time(next);
            let y = if t == integ.t() {
                *integ.y()
            } else {
                integ.prepare_dense(field)?;
                integ.dense(t)
            };
            out.samples.push((t, y));
            next += 1;
        }
        if let Some(h) = hit {
            if out.samples.last().is_none_or(|s| s.0 != h.t) {
                out.samples.push((h.t, h.y));
            }
            out.terminal = Some(h);
            break;
        }
    }
    Ok(())
}
