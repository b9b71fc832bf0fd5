//! Event functions and their location on the dense output.

use core::fmt;

/// Which sign changes of an event function count.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Direction {
    /// Both directions.
    #[default]
    Any,
    /// From negative to non-negative.
    Rising,
    /// From positive to non-positive.
    Falling,
}

/// The boxed event function `g(t, y)`.
type EventFn<'a, const N: usize> = dyn FnMut(f64, &[f64; N]) -> f64 + 'a;

/// An event `g(t, y) = 0`, detected as a sign change of `g` between the
/// ends of an accepted step and located on the dense output with Brent's
/// method to `1e-12 + 4 eps |t|` in `t`.
///
/// A start exactly on `g = 0` is not an event; leaving zero is not a
/// crossing. Two sign changes inside one step cancel and are missed (keep
/// `h_max` below the shortest expected excursion if that matters). A NaN
/// value of `g` never triggers.
pub struct Event<'a, const N: usize> {
    g: Box<EventFn<'a, N>>,
    /// Which crossings count.
    pub direction: Direction,
    /// Whether the run stops at this event.
    pub terminal: bool,
}

impl<const N: usize> fmt::Debug for Event<'_, N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Event")
            .field("direction", &self.direction)
            .field("terminal", &self.terminal)
            .finish_non_exhaustive()
    }
}

impl<'a, const N: usize> Event<'a, N> {
    /// A terminal event on any sign change of `g`.
    pub fn terminal(g: impl FnMut(f64, &[f64; N]) -> f64 + 'a) -> Self {
        Self {
            g: Box::new(g),
            direction: Direction::Any,
            terminal: true,
        }
    }

    /// A non-terminal (recorded only) event on any sign change of `g`.
    pub fn recorded(g: impl FnMut(f64, &[f64; N]) -> f64 + 'a) -> Self {
        Self {
            terminal: false,
            ..Self::terminal(g)
        }
    }

    /// Same event restricted to the given crossing direction.
    #[must_use]
    pub fn with_direction(mut self, direction: Direction) -> Self {
        self.direction = direction;
        self
    }

    /// Evaluates `g(t, y)`.
    pub fn eval(&mut self, t: f64, y: &[f64; N]) -> f64 {
        (self.g)(t, y)
    }

    /// Whether a step from `g_old` to `g_new` is a crossing of this event.
    #[must_use]
    pub fn crosses(&self, g_old: f64, g_new: f64) -> bool {
        let rising = g_old < 0.0 && g_new >= 0.0;
        let falling = g_old > 0.0 && g_new <= 0.0;
        match self.direction {
            Direction::Any => rising || falling,
            Direction::Rising => rising,
            Direction::Falling => falling,
        }
    }
}

/// One occurrence of an event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventHit<const N: usize> {
    /// Index of the event in the slice passed to the driver.
    pub index: usize,
    /// Located time.
    pub t: f64,
    /// State at `t` (from the dense output).
    pub y: [f64; N],
}

/// Absolute tolerance in `t` of event location (plus `4 eps |t|`).
pub const EVENT_T_TOL: f64 = 1e-12;

/// Brent–Dekker root finding (`zeroin`) on `[a, b]` with `fa`, `fb` of
/// opposite sign (or one of them zero). Returns a point within
/// `2 eps |t| + xtol / 2` of a sign change of `f`. At most 200 iterations.
pub fn brent(mut f: impl FnMut(f64) -> f64, a: f64, b: f64, fa: f64, fb: f64, xtol: f64) -> f64 {
    if fa == 0.0 {
        return a;
    }
    if fb == 0.0 {
        return b;
    }
    let (mut a, mut b, mut fa, mut fb) = (a, b, fa, fb);
    let (mut c, mut fc) = (a, fa);
    let mut d = b - a;
    let mut e = d;
    for _ in 0..200 {
        if fc.abs() < fb.abs() {
            a = b;
            b = c;
            c = a;
            fa = fb;
            fb = fc;
            fc = fa;
        }
        let tol1 = 2.0 * f64::EPSILON * b.abs() + 0.5 * xtol;
        let xm = 0.5 * (c - b);
        if xm.abs() <= tol1 || fb == 0.0 {
            return b;
        }
        if e.abs() >= tol1 && fa.abs() > fb.abs() {
            let s = fb / fa;
            let (mut p, mut q);
            if a == c {
                p = 2.0 * xm * s;
                q = 1.0 - s;
            } else {
                let qq = fa / fc;
                let r = fb / fc;
                p = s * (2.0 * xm * qq * (qq - r) - (b - a) * (r - 1.0));
                q = (qq - 1.0) * (r - 1.0) * (s - 1.0);
            }
            if p > 0.0 {
                q = -q;
            } else {
                p = -p;
            }
            if 2.0 * p < (3.0 * xm * q - (tol1 * q).abs()).min((e * q).abs()) {
                e = d;
                d = p / q;
            } else {
                d = xm;
                e = d;
            }
        } else {
            d = xm;
            e = d;
        }
        a = b;
        fa = fb;
        b += if d.abs() > tol1 { d } else { tol1.copysign(xm) };
        fb = f(b);
        if fb.is_nan() {
            return b;
        }
        if (fb > 0.0) == (fc > 0.0) {
            c = a;
            fc = fa;
            d = b - a;
            e = d;
        }
    }
    b
}
