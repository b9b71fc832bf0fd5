//! Shared event bookkeeping of the drivers.

use crate::error::SimError;
use crate::events::{brent, Event, EventHit, EVENT_T_TOL};
use crate::field::VectorField;
use crate::integrator::Integrator;
use crate::stats::Stats;

/// Last values of every event function (not `nh3d_law::Tracker`, which
/// unwraps angles).
pub(crate) struct EventTracker {
    g_old: Vec<f64>,
}

impl EventTracker {
    pub(crate) fn new<const N: usize>(
        events: &mut [Event<'_, N>],
        t0: f64,
        y0: &[f64; N],
        stats: &mut Stats,
    ) -> Self {
        stats.event_evals += events.len() as u64;
        Self {
            g_old: events.iter_mut().map(|e| e.eval(t0, y0)).collect(),
        }
    }

    /// Checks the last accepted step of `integ`; appends the hits in time
    /// order to `hits` up to and including the first terminal one, which is
    /// also returned. When some event changed sign, readies the dense output
    /// first ([`Integrator::prepare_dense`] with `field`, the step's field).
    pub(crate) fn check<const N: usize, F: VectorField<N>>(
        &mut self,
        events: &mut [Event<'_, N>],
        integ: &mut Integrator<N>,
        field: &mut F,
        stats: &mut Stats,
        hits: &mut Vec<EventHit<N>>,
    ) -> Result<Option<EventHit<N>>, SimError<F::Error>> {
        let (t0, t1) = (integ.t_prev(), integ.t());
        let y1 = *integ.y();
        let mut crossed: Vec<(usize, f64, f64)> = Vec::new();
        for (i, ev) in events.iter_mut().enumerate() {
            let g1 = ev.eval(t1, &y1);
            stats.event_evals += 1;
            let g0 = self.g_old[i];
            self.g_old[i] = g1;
            if ev.crosses(g0, g1) {
                crossed.push((i, g0, g1));
            }
        }
        if crossed.is_empty() {
            return Ok(None);
        }
        integ.prepare_dense(field)?;
        let integ = &*integ;
        let mut found: Vec<(f64, usize)> = Vec::new();
        for (i, g0, g1) in crossed {
            let ev = &mut events[i];
            let xtol = EVENT_T_TOL + 4.0 * f64::EPSILON * t1.abs();
            let mut evals = 0u64;
            let te = brent(
                |t| {
                    evals += 1;
                    ev.eval(t, &integ.dense(t))
                },
                t0,
                t1,
                g0,
                g1,
                xtol,
            )
            .clamp(t0, t1);
            stats.event_evals += evals;
            found.push((te, i));
        }
        found.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for (t, index) in found {
            let y = if t == t1 { y1 } else { integ.dense(t) };
            let hit = EventHit { index, t, y };
            hits.push(hit);
            if events[index].terminal {
                return Ok(Some(hit));
            }
        }
        Ok(None)
    }
}
