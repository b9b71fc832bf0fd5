//! Output / control-instant grids.

use crate::error::InvalidInput;

/// Largest number of grid points accepted (guards against a tiny `dt`).
pub const MAX_GRID_POINTS: usize = 100_000_000;

/// The time grid `t0, t0 + dt, t0 + 2 dt, ..., t_end`.
///
/// Points are computed as `t0 + k * dt` (no accumulated round-off); the
/// last point is exactly `t_end`. A regular point within `1e-9 dt` of
/// `t_end` is merged into `t_end`, so the last interval has length in
/// `(1e-9 dt, dt + 1e-9 dt]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    t0: f64,
    t_end: f64,
    dt: f64,
    /// Index of `t_end`; regular points are `0..last`.
    last: usize,
}

impl Grid {
    /// The grid from `t0` to `t_end` with spacing `dt`.
    ///
    /// # Errors
    /// [`InvalidInput`] unless `t0`, `t_end`, `dt` are finite,
    /// `t_end > t0`, `dt > 0` and the grid has at most
    /// [`MAX_GRID_POINTS`] points.
    pub fn new(t0: f64, t_end: f64, dt: f64) -> Result<Self, InvalidInput> {
        if !(t0.is_finite() && t_end.is_finite()) {
            return Err(InvalidInput::new("t0 and t_end must be finite"));
        }
        if t_end <= t0 {
            return Err(InvalidInput::new("t_end must be greater than t0"));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(InvalidInput::new(
                "the grid step must be finite and positive",
            ));
        }
        let ratio = (t_end - t0) / dt;
        if ratio.is_nan() || ratio >= MAX_GRID_POINTS as f64 {
            return Err(InvalidInput::new("the grid has too many points"));
        }
        // Number of regular points t0 + k dt with k >= 1 that stay below t_end - 1e-9 dt.
        let limit = t_end - 1e-9 * dt;
        // Truncation is intended: ratio is finite, non-negative and bounded.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let mut n = ratio.floor() as usize;
        while n > 0 && t0 + n as f64 * dt >= limit {
            n -= 1;
        }
        while t0 + (n + 1) as f64 * dt < limit {
            n += 1;
        }
        Ok(Self {
            t0,
            t_end,
            dt,
            last: n + 1,
        })
    }

    /// Number of points (at least 2).
    #[must_use]
    pub fn len(&self) -> usize {
        self.last + 1
    }

    /// Always `false` (a grid has at least its two end points).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// First time.
    #[must_use]
    pub fn t0(&self) -> f64 {
        self.t0
    }

    /// Last time.
    #[must_use]
    pub fn t_end(&self) -> f64 {
        self.t_end
    }

    /// Spacing.
    #[must_use]
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The `k`-th point; `t_end` for `k >= len() - 1`.
    #[must_use]
    pub fn time(&self, k: usize) -> f64 {
        if k >= self.last {
            self.t_end
        } else {
            self.t0 + k as f64 * self.dt
        }
    }

    /// All points in order.
    pub fn times(&self) -> impl Iterator<Item = f64> + '_ {
        (0..self.len()).map(|k| self.time(k))
    }
}
