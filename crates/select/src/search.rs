//! `--search-gains`: positive gains maximising the proved rate
//! `c = min{k1, k1 k2, k1 k3, k4, k5}` while the nominal law stays within
//! the limits over the region.

use std::sync::atomic::{AtomicUsize, Ordering};

use nh3d_certify::Variant;
use nh3d_generated::Gains;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::{Candidate, SelectConfig};
use crate::eval::{evaluate, EvalSettings};
use crate::scenario::{draw, Start};
use crate::SelectError;

/// Shapes `a = k1 / c` of the searched family.
const SHAPES: [f64; 7] = [1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 10.0];

/// The least gains with rate `c` and shape `a >= 1`: `k1 = a c`,
/// `k2 = k3 = 1 / a`, `k4 = k5 = c` (so `k1 = a c >= c`, `k1 k2 = k1 k3 = c`).
/// Raising any gain above these does not raise `c`; the paper's gains are
/// of this form up to `k2, k4, k5` (`c = 0.15`, `a = 4`).
#[must_use]
pub fn shape_gains(c: f64, a: f64) -> [f64; 5] {
    [a * c, 1.0 / a, 1.0 / a, c, c]
}

/// One evaluated gain set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchTrial {
    /// Shape `a = k1 / c`.
    pub shape: f64,
    /// Gains.
    pub gains: [f64; 5],
    /// Rate `c`.
    pub c: f64,
    /// Input margin: the smallest relative slack to the limits over the
    /// region (`min over starts of -max_excess`); `>= 0`: within the limits.
    pub margin: f64,
    /// Within the limits on every start, every trajectory integrated.
    pub feasible: bool,
}

impl SearchTrial {
    /// The gains as [`Gains`].
    #[must_use]
    pub fn gains_struct(&self) -> Gains {
        let g = self.gains;
        Gains {
            k1: g[0],
            k2: g[1],
            k3: g[2],
            k4: g[3],
            k5: g[4],
        }
    }
}

/// Result of [`search_gains`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchResult {
    /// The best feasible gain set (largest `c`, then largest margin).
    pub best: Option<SearchTrial>,
    /// The paper's gains on the same region.
    pub paper: SearchTrial,
    /// Searched `c` interval.
    pub c_range: [f64; 2],
    /// Why nothing was found (empty when `best` is set).
    pub reason: String,
    /// Every trial, in search order.
    pub trials: Vec<SearchTrial>,
}

fn trial(cfg: &SelectConfig, starts: &[Start], shape: f64, g: [f64; 5], full: bool) -> SearchTrial {
    let mut s = EvalSettings::of(cfg);
    // Only the limits matter: stop a trajectory at its first violation.
    s.stop_on_violation = !full;
    let cand = Candidate {
        name: "search".into(),
        variant: Variant::Nominal,
        gains: Gains {
            k1: g[0],
            k2: g[1],
            k3: g[2],
            k4: g[3],
            k5: g[4],
        },
        terminal: None,
    };
    let res: Vec<(f64, bool)> = starts
        .par_iter()
        .map(|st| {
            let t = evaluate(&cand, &cfg.limits, st, &s);
            (
                -t.max_excess,
                t.failure.is_none() && t.bound_violations == 0,
            )
        })
        .collect();
    let margin = res.iter().map(|r| r.0).fold(f64::INFINITY, f64::min);
    SearchTrial {
        shape,
        gains: g,
        c: nh3d_certify::rate_c(&g),
        margin,
        feasible: res.iter().all(|r| r.1),
    }
}

/// Searches the family [`shape_gains`]: for each shape `a` in
/// `{1, 1.5, 2, 3, 4, 6, 10}`, bisection on `log c` over `search.c`
/// (`search.bisections` steps) for the largest `c` whose nominal closed
/// loop stays within the limits (and integrates) from every start of the
/// region; the best is re-evaluated in full for its margin. Assumes
/// feasibility is monotone in `c` along each shape (the inputs of the law
/// scale with the gains); a heuristic, not a proof: the result is checked
/// on the scenario set only. `progress` gets `(trials done, trials total)`.
///
/// # Errors
/// As [`draw`].
pub fn search_gains(
    cfg: &SelectConfig,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<SearchResult, SelectError> {
    let starts = draw(&cfg.region)?;
    let [lo0, hi0] = cfg.search.c;
    let steps = cfg.search.bisections as usize;
    let total = SHAPES.len() * (steps + 2) + 2;
    let done = AtomicUsize::new(0);
    let tick = || progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
    let mut trials = Vec::new();
    let mut best: Option<SearchTrial> = None;
    for &a in &SHAPES {
        let lo_t = trial(cfg, &starts, a, shape_gains(lo0, a), false);
        tick();
        trials.push(lo_t.clone());
        if !lo_t.feasible {
            continue;
        }
        let hi_t = trial(cfg, &starts, a, shape_gains(hi0, a), false);
        tick();
        trials.push(hi_t.clone());
        let mut good = lo_t;
        if hi_t.feasible {
            good = hi_t;
        } else {
            let (mut lo, mut hi) = (lo0.ln(), hi0.ln());
            for _ in 0..steps {
                let m = 0.5 * (lo + hi);
                let t = trial(cfg, &starts, a, shape_gains(m.exp(), a), false);
                tick();
                trials.push(t.clone());
                if t.feasible {
                    lo = m;
                    good = t;
                } else {
                    hi = m;
                }
            }
        }
        let better = best
            .as_ref()
            .is_none_or(|b| good.c > b.c || (good.c == b.c && good.margin > b.margin));
        if better {
            best = Some(good);
        }
    }
    let best = best.map(|b| {
        let t = trial(cfg, &starts, b.shape, b.gains, true);
        tick();
        t
    });
    let paper = trial(cfg, &starts, 4.0, [0.6, 0.5, 0.25, 1.0, 0.5], true);
    progress(total, total);
    let reason = if best.is_some() {
        String::new()
    } else {
        format!(
            "even c = {lo0} is outside the limits for every shape (largest margin {:.3}: the smallest relative slack; negative means the limits are exceeded)",
            trials.iter().map(|t| t.margin).fold(f64::NEG_INFINITY, f64::max)
        )
    };
    Ok(SearchResult {
        best: best.filter(|b| b.feasible),
        paper,
        c_range: [lo0, hi0],
        reason,
        trials,
    })
}
