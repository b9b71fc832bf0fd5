//! Continuous-time driver: adaptive integration sampled on a fixed grid.

use crate::error::SimError;
use crate::events::{Event, EventHit};
use crate::field::VectorField;
use crate::grid::Grid;
use crate::integrator::Integrator;
use crate::options::Options;
use crate::stats::Stats;
use crate::tracker::Tracker;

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
/// assert!((hit.t - 2f64.ln()).abs() < 1e-9);
/// ```
pub fn solve<const N: usize, F: VectorField<N>>(
    mut field: F,
    y0: [f64; N],
    grid: Grid,
    opts: &Options,
    events: &mut [Event<'_, N>],
) -> Result<Solution<N>, SimError<F::Error>> {
    let (t0, t_end) = (grid.t0(), grid.t_end());
    let mut integ = Integrator::new(t0, y0, opts)?;
    integ.start(&mut field, t_end)?;
    let mut stats = Stats::default();
    let mut tracker = Tracker::new(events, t0, &y0, &mut stats);
    let mut samples = Vec::with_capacity(grid.len());
    samples.push((t0, y0));
    let mut next = 1usize;
    let mut hits = Vec::new();
    let mut terminal = None;
    while integ.t() < t_end {
        integ.step(&mut field, t_end)?;
        let hit = tracker.check(events, &mut integ, &mut field, &mut stats, &mut hits)?;
        let t_stop = hit.map_or(integ.t(), |h| h.t);
        while next < grid.len() && grid.time(next) <= t_stop {
            let t = grid.time(next);
            let y = if t == integ.t() {
                *integ.y()
            } else {
                integ.prepare_dense(&mut field)?;
                integ.dense(t)
            };
            samples.push((t, y));
            next += 1;
        }
        if let Some(h) = hit {
            if samples.last().is_none_or(|s| s.0 != h.t) {
                samples.push((h.t, h.y));
            }
            terminal = Some(h);
            break;
        }
    }
    stats.take_integrator(&integ.stats());
    Ok(Solution {
        samples,
        events: hits,
        terminal,
        stats,
    })
}
