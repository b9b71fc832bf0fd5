//! The QP data at one state, its scaled form (what every solver sees) and
//! the closed-form fallback.

use crate::bounds::{box_steepest_vertex, clamp_to_box, Bounds};
use crate::config::FilterConfig;
use crate::qp::{ScaledQp, N_ROWS};

/// Relative tolerance on the hard decrease accepted from a solver: an answer
/// is returned only if `a.u <= -kappa (1 - HARD_REL_TOL) L`. The closed-form
/// fallback meets the same test.
pub const HARD_REL_TOL: f64 = 1e-6;

/// The QP data at one state (inputs in physical units). Public so that tests
/// can hand the same problem to an independent solver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpData {
    /// Nominal input.
    pub u_nom: [f64; 3],
    /// Input row `a(Theta)`.
    pub a: [f64; 3],
    /// `V(Theta)`.
    pub v: f64,
    /// `d*(Theta)`.
    pub d_star: f64,
    /// Box lower bounds.
    pub lo: [f64; 3],
    /// Box upper bounds.
    pub hi: [f64; 3],
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl QpData {
    /// Problem data from the nominal input, the row, `V`, the bounds and
    /// `cos(theta)` (the generated fused call's, see
    /// `nh3d_generated::FilterTerms::cos_theta`).
    #[must_use]
    pub fn from_cos(
        u_nom: [f64; 3],
        a: [f64; 3],
        v: f64,
        bounds: &Bounds,
        cos_theta: f64,
    ) -> QpData {
        let (lo, hi) = bounds.input_box_from_cos(cos_theta);
        // d* from the box just built (one cos(theta), not two): the steepest
        // vertex's decrease, as in `d_star`.
        let d_star = (-a[0] * lo[0]).max(-a[0] * hi[0]) + a[1].abs() * hi[1] + a[2].abs() * hi[2];
        QpData {
            u_nom,
            a,
            v,
            d_star,
            lo,
            hi,
        }
    }

    /// True if `u` is in the box and meets the soft and the hard constraint
    /// with zero slack (exact comparisons).
    #[must_use]
    pub fn admits(&self, u: [f64; 3], cfg: &FilterConfig) -> bool {
        let in_box = (0..3).all(|i| u[i] >= self.lo[i] && u[i] <= self.hi[i]);
        let au = dot(self.a, u);
        in_box
            && au <= -cfg.alpha() * self.v
            && au <= -cfg.kappa() * cfg.hard_level(self.d_star, self.v)
    }

    /// The QP in scaled variables (see [`ScaledProblem`]); `scale` is
    /// `S = [max(|v_min|, v_max), q_max, r_max]` of the unrestricted bounds.
    /// `None` if `d* <= 0` (or NaN) or a scaled entry is not finite.
    #[must_use]
    pub fn scaled(&self, cfg: &FilterConfig, scale: [f64; 3]) -> Option<ScaledProblem> {
        let ds = self.d_star;
        if ds.is_nan() || ds <= 0.0 {
            return None;
        }
        // Per-state variable scales T_i = min(S_i, d*/|a_i|): u_i = T_i w_i.
        // Each input's share of the normalised row a_i T_i / d* is then at most
        // 1 in magnitude, and at least one share is >= 1/3 (d* is a sum of
        // three terms |a_i| * extent_i), so the decay rows are well scaled even
        // when one a_i is many orders larger than the others.
        let mut t = [0.0; 3];
        let mut g = [0.0; 3];
        for i in 0..3 {
            let ai = self.a[i].abs();
            t[i] = if ai > 0.0 {
                scale[i].min(ds / ai)
            } else {
                scale[i]
            };
            g[i] = self.a[i] * t[i] / ds;
        }
        let hw = cfg.h();
        let sp = cfg.slack_penalty();
        // Objective in w: 1/2 sum h_i T_i^2 (w_i - w_nom_i)^2 + 1/2 p sigma^2,
        // divided by the largest coefficient of P and q.
        let p_raw = [
            hw[0] * t[0] * t[0],
            hw[1] * t[1] * t[1],
            hw[2] * t[2] * t[2],
            sp,
        ];
        // Soft row a.u/d* - sigma <= -beta with beta = alpha V / d*. On the box
        // a.u/d* >= -1, so sigma >= beta' = max(beta - 1, 0) at every feasible
        // point: substitute sigma = beta' + sigma' (objective gains the linear
        // term p beta' sigma', the row's right side becomes -min(beta, 1), and
        // sigma' >= 0 is implied: if beta >= 1 the soft row itself gives
        // sigma' >= g.w + 1 >= 0 on the box; if beta < 1 (beta' = 0) a negative
        // sigma' only tightens the row and costs more). Far from the origin
        // beta is huge (V grows like tan^2 zeta, d* only like |a|), and the
        // shift keeps every entry of b of order one.
        let beta = cfg.alpha() * self.v / ds;
        let hard_level = cfg.hard_level(ds, self.v);
        let beta_excess = (beta - 1.0).max(0.0);
        let q_raw = [
            -hw[0] * t[0] * self.u_nom[0],
            -hw[1] * t[1] * self.u_nom[1],
            -hw[2] * t[2] * self.u_nom[2],
            sp * beta_excess,
        ];
        let mut c = 0.0f64;
        for x in p_raw.iter().chain(&q_raw) {
            c = c.max(x.abs());
        }
        let qp = ScaledQp {
            p: [p_raw[0] / c, p_raw[1] / c, p_raw[2] / c, p_raw[3] / c],
            q: [q_raw[0] / c, q_raw[1] / c, q_raw[2] / c, q_raw[3] / c],
            g,
            h: [
                self.hi[0] / t[0],
                -self.lo[0] / t[0],
                self.hi[1] / t[1],
                -self.lo[1] / t[1],
                self.hi[2] / t[2],
                -self.lo[2] / t[2],
                -beta.min(1.0),
                -cfg.kappa() * hard_level / ds,
            ],
        };
        let finite =
            qp.p.iter()
                .chain(&qp.q)
                .chain(&qp.g)
                .chain(&qp.h)
                .all(|x| x.is_finite());
        (finite && qp.p.iter().all(|&x| x > 0.0)).then_some(ScaledProblem { qp, t, hard_level })
    }

    /// `u = T w` for the scaled answer `x = [w, sigma']`, clamped to the box,
    /// if it is finite and meets the hard row (to [`HARD_REL_TOL`]).
    #[must_use]
    pub fn unscale(&self, sp: &ScaledProblem, x: [f64; 4], cfg: &FilterConfig) -> Option<[f64; 3]> {
        let u = clamp_to_box(
            [x[0] * sp.t[0], x[1] * sp.t[1], x[2] * sp.t[2]],
            self.lo,
            self.hi,
        );
        (u.iter().all(|x| x.is_finite()) && hard_ok(dot(self.a, u), sp.hard_level, cfg))
            .then_some(u)
    }
}

/// The QP of one state in the solvers' scaled variables
/// `x = [w_v, w_q, w_r~, sigma']`, `u_i = T_i w_i`: rows 0..6 the box (upper,
/// lower per input), 6 the soft decay, 7 the hard decrease; see
/// [`QpData::scaled`] and the nh3d-saturate docs ("Scaling").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaledProblem {
    /// The scaled QP (`N_ROWS` rows).
    pub qp: ScaledQp,
    /// The variable scales `T`.
    pub t: [f64; 3],
    /// The hard level `L` ([`FilterConfig::hard_level`]).
    pub hard_level: f64,
}

const _: () = assert!(N_ROWS == 8);

/// `a.u <= -kappa (1 - HARD_REL_TOL) L` with `L` the hard level.
#[must_use]
pub fn hard_ok(au: f64, level: f64, cfg: &FilterConfig) -> bool {
    au <= -cfg.kappa() * (1.0 - HARD_REL_TOL) * level
}

/// Closed-form fallback: the point `u = c + t (w - c)` on the segment from the
/// clipped nominal `c` to the steepest vertex `w` (where `a.w = -d*`) with the
/// smallest `t` in `[0, 1]` such that `a.u <= tau`, where
/// `tau = min(-kappa L, max(-alpha V, -d*))` (`L` the hard level,
/// [`FilterConfig::hard_level`]). It is in the box (convexity),
/// meets the hard decrease and, when the box allows it, the soft decay.
/// If rounding makes the check fail, the vertex itself (`t = 1`) is returned.
#[must_use]
pub fn fallback(data: &QpData, cfg: &FilterConfig) -> [f64; 3] {
    let c = clamp_to_box(data.u_nom, data.lo, data.hi);
    let w = box_steepest_vertex(data.a, data.lo, data.hi);
    let ac = dot(data.a, c);
    let aw = dot(data.a, w);
    let level = cfg.hard_level(data.d_star, data.v);
    let tau = (-cfg.kappa() * level).min((-cfg.alpha() * data.v).max(-data.d_star));
    let t = if ac <= tau {
        0.0
    } else if ac > aw {
        ((ac - tau) / (ac - aw)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let u = clamp_to_box(
        [
            c[0] + t * (w[0] - c[0]),
            c[1] + t * (w[1] - c[1]),
            c[2] + t * (w[2] - c[2]),
        ],
        data.lo,
        data.hi,
    );
    if u.iter().all(|x| x.is_finite()) && hard_ok(dot(data.a, u), level, cfg) {
        u
    } else {
        w
    }
}
