//! Sampled-data (zero-order-hold) driver.

use crate::error::SimError;
use crate::event_tracker::EventTracker;
use crate::events::{Event, EventHit};
use crate::field::infallible;
use crate::grid::Grid;
use crate::integrator::Integrator;
use crate::options::Options;
use crate::solve::{with_integrator, Failed, Partial};
use crate::stats::Stats;

/// One control instant of [`simulate_zoh`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZohSample<const N: usize, const M: usize> {
    /// Time.
    pub t: f64,
    /// Plant state at `t`.
    pub x: [f64; N],
    /// Input held from `t` on (computed from `x`). For the final sample of
    /// a run stopped by a terminal event, the input that was being held.
    pub u: [f64; M],
}

/// Result of [`simulate_zoh`].
#[derive(Debug, Clone, PartialEq)]
pub struct ZohSolution<const N: usize, const M: usize> {
    /// One sample per control instant up to the end of the run (every
    /// [`Options::zoh_keep_every`]-th instant, and the last); when a
    /// terminal event stops the run inside a period, the event point is the
    /// last sample.
    pub samples: Vec<ZohSample<N, M>>,
    /// Every event occurrence in time order, the terminal one (if any) last.
    pub events: Vec<EventHit<N>>,
    /// The terminal event that stopped the run; `None` if `t_end` was reached.
    pub terminal: Option<EventHit<N>>,
    /// Cost counters (`field_evals` counts plant evaluations).
    pub stats: Stats,
}

/// Simulates a sampled-data loop: at every instant `t_k` of `grid` the
/// controller is evaluated on the sampled state, `u_k = controller(t_k, x(t_k))`,
/// and `u_k` is held while the plant `dx/dt = plant(t, x, u_k)` is
/// integrated over `[t_k, t_{k+1}]` by the adaptive Dormand–Prince method
/// chosen by [`Options::method`] (5(4) by default).
///
/// Each period is a fresh initial-value problem (the field is discontinuous
/// at `t_k`): the integrator lands exactly on `t_{k+1}`, re-evaluates the
/// derivative with the new input (one plant evaluation) and keeps its
/// step-size proposal, so no step straddles a control instant and the
/// result is the exact sampled-data trajectory up to the integration
/// tolerance. Events are located inside periods on the dense output.
///
/// # Errors
/// [`SimError::Field`] when the controller fails,
/// [`SimError::NonFiniteInput`] when it returns a non-finite input, and the
/// integrator's errors.
pub fn simulate_zoh<const N: usize, const M: usize, P, C, E>(
    plant: P,
    controller: C,
    x0: [f64; N],
    grid: Grid,
    opts: &Options,
    events: &mut [Event<'_, N>],
) -> Result<ZohSolution<N, M>, SimError<E>>
where
    P: FnMut(f64, &[f64; N], &[f64; M]) -> [f64; N],
    C: FnMut(f64, &[f64; N]) -> Result<[f64; M], E>,
{
    simulate_zoh_keep_partial(plant, controller, x0, grid, opts, events).map_err(|f| f.error)
}

/// [`simulate_zoh`], keeping on failure what was computed before it: on
/// failure a [`Failed`] holding the kept samples up to the last control
/// instant reached, the events and the counters so far, beside the error.
///
/// # Errors
/// As [`simulate_zoh`], wrapped in [`Failed`] with the partial solution.
pub fn simulate_zoh_keep_partial<const N: usize, const M: usize, P, C, E>(
    mut plant: P,
    mut controller: C,
    x0: [f64; N],
    grid: Grid,
    opts: &Options,
    events: &mut [Event<'_, N>],
) -> Result<ZohSolution<N, M>, Failed<ZohSolution<N, M>, E>>
where
    P: FnMut(f64, &[f64; N], &[f64; M]) -> [f64; N],
    C: FnMut(f64, &[f64; N]) -> Result<[f64; M], E>,
{
    let out = ZohSolution {
        samples: Vec::new(),
        events: Vec::new(),
        terminal: None,
        stats: Stats::default(),
    };
    with_integrator(grid.t0(), x0, opts, out, |integ, out| {
        run(
            &mut plant,
            &mut controller,
            integ,
            x0,
            grid,
            opts,
            events,
            out,
        )
    })
}

impl<const N: usize, const M: usize> Partial for ZohSolution<N, M> {
    fn stats_mut(&mut self) -> &mut Stats {
        &mut self.stats
    }
}

/// The period loop of [`simulate_zoh_keep_partial`], appending to `out` as
/// it goes.
#[allow(clippy::too_many_arguments)] // the driver's inputs plus the integrator and the output
fn run<const N: usize, const M: usize, P, C, E>(
    plant: &mut P,
    controller: &mut C,
    integ: &mut Integrator<N>,
    x0: [f64; N],
    grid: Grid,
    opts: &Options,
    events: &mut [Event<'_, N>],
    out: &mut ZohSolution<N, M>,
) -> Result<(), SimError<E>>
where
    P: FnMut(f64, &[f64; N], &[f64; M]) -> [f64; N],
    C: FnMut(f64, &[f64; N]) -> Result<[f64; M], E>,
{
    let t0 = grid.t0();
    let mut control = |t: f64, x: &[f64; N], stats: &mut Stats| -> Result<[f64; M], SimError<E>> {
        stats.controller_evals += 1;
        let u = controller(t, x).map_err(|source| SimError::Field { t, source })?;
        if u.iter().all(|v| v.is_finite()) {
            Ok(u)
        } else {
            Err(SimError::NonFiniteInput { t })
        }
    };
    let mut u = control(t0, &x0, &mut out.stats)?;
    let mut tracker = EventTracker::new(events, t0, &x0, &mut out.stats);
    let keep = opts.zoh_keep_every.max(1);
    // Reserve for the kept instants, but not gigabytes up front: a run that a
    // terminal event stops early never needs them.
    out.samples.reserve((grid.len() / keep + 2).min(1 << 16));
    out.samples.push(ZohSample { t: t0, x: x0, u });
    let last = grid.len() - 1;
    'periods: for k in 1..grid.len() {
        let t_next = grid.time(k);
        {
            let held = u;
            let mut fld = infallible(|t, x: &[f64; N]| plant(t, x, &held));
            integ.restart(&mut fld, t_next).map_err(SimError::widen)?;
            while integ.t() < t_next {
                integ.step(&mut fld, t_next).map_err(SimError::widen)?;
                let hit = tracker
                    .check(events, integ, &mut fld, &mut out.stats, &mut out.events)
                    .map_err(SimError::widen)?;
                if let Some(h) = hit {
                    out.samples.push(ZohSample {
                        t: h.t,
                        x: h.y,
                        u: held,
                    });
                    out.terminal = Some(h);
                    break 'periods;
                }
            }
        }
        let x = *integ.y();
        u = control(t_next, &x, &mut out.stats)?;
        if k % keep == 0 || k == last {
            out.samples.push(ZohSample { t: t_next, x, u });
        }
    }
    Ok(())
}
