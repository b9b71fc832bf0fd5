//! Polish of Clarabel's answer (exact answers from the interior point's
//! active-set guess); used by [`crate::Solver::Clarabel`] and
//! [`crate::Solver::CrossCheck`]. The exact solver of nh3d-onboard does not
//! need it.

use nh3d_onboard::qp::N_ROWS;
use nh3d_onboard::ScaledQp;

/// Relative tolerance of the polish step's optimality check (primal rows and
/// multiplier signs, in the solver's scaled units where the data are of order
/// one).
pub const POLISH_TOL: f64 = 1e-10;

/// Most equality-constrained solves of one polish ([`Polish::polish`]).
pub const POLISH_ROUNDS: usize = 8;

/// The polish of an interior-point answer on [`ScaledQp`] (nalgebra's LU;
/// std, so not on board).
pub trait Polish {
    /// Solution polishing (as in OSQP), made robust by a few active-set
    /// corrections (see the implementation on [`ScaledQp`]). `None` if no
    /// round passes the KKT test.
    fn polish(&self, guess: &[bool; N_ROWS]) -> Option<[f64; 4]>;
}

impl Polish for ScaledQp {
    /// Solution polishing (as in OSQP), made robust by a few active-set
    /// corrections: starting from the active set guessed from the
    /// interior-point answer (`z_i > s_i`), solve the equality-constrained QP
    /// on it exactly; add the most violated row or drop the most negative
    /// multiplier and repeat (at most [`POLISH_ROUNDS`] solves). A point is
    /// returned only if it passes the KKT test: every row holds and every
    /// multiplier is `>= 0` (to [`POLISH_TOL`]). The QP is strictly convex, so
    /// such a point is its unique optimum. The interior-point answer is only
    /// within the solver tolerance of it in objective, which on near-LP
    /// instances (nominal inputs ~1e11 near the singular set, where one input's
    /// linear cost is 1e-9 of the others') is a visible distance along a flat
    /// edge. A degenerate guess (more than four active rows, or dependent
    /// ones, as at a vertex where more rows meet than there are variables) is
    /// first cut to its largest subset with a regular KKT system; the rows
    /// left out must then hold at the answer like any inactive row. `None` if
    /// no round passes.
    fn polish(&self, guess: &[bool; N_ROWS]) -> Option<[f64; 4]> {
        let mut active = *guess;
        for _ in 0..POLISH_ROUNDS {
            let (x, lambda) = match self.solve_equality(&active) {
                Some(sol) => sol,
                None => {
                    active = self.regular_subset(&active)?;
                    continue;
                }
            };
            // Most violated inactive row (relative to its magnitude).
            let mut worst_row = None;
            let mut worst_viol = 0.0;
            for i in (0..N_ROWS).filter(|&i| !active[i]) {
                let gi = self.row(i);
                let gx: f64 = (0..4).map(|l| gi[l] * x[l]).sum();
                let mag: f64 = (0..4).map(|l| (gi[l] * x[l]).abs()).sum::<f64>() + self.h[i].abs();
                let viol = (gx - self.h[i]) / (1.0 + mag);
                if viol > POLISH_TOL && viol > worst_viol {
                    worst_viol = viol;
                    worst_row = Some(i);
                }
            }
            // Most negative multiplier.
            let lam_scale = lambda.iter().flatten().fold(1.0f64, |a, l| a.max(l.abs()));
            let mut worst_dual = None;
            let mut worst_lam = -POLISH_TOL * lam_scale;
            for (i, l) in lambda.iter().enumerate() {
                if let Some(l) = *l {
                    if l < worst_lam {
                        worst_lam = l;
                        worst_dual = Some(i);
                    }
                }
            }
            match (worst_row, worst_dual) {
                (None, None) => return x.iter().all(|v| v.is_finite()).then_some(x),
                (Some(i), dual) => {
                    active[i] = true;
                    // A row that makes the set dependent (a degenerate vertex)
                    // comes in with the most negative multiplier going out,
                    // or the rounds would cycle between the two sets.
                    if let Some(j) = dual {
                        if self.solve_equality(&active).is_none() {
                            active[j] = false;
                        }
                    }
                }
                (None, Some(j)) => active[j] = false,
            }
        }
        None
    }
}

/// The equality-constrained solves of the polish.
trait EqualitySolve {
    fn regular_subset(&self, active: &[bool; N_ROWS]) -> Option<[bool; N_ROWS]>;
    fn solve_equality(&self, active: &[bool; N_ROWS]) -> Option<([f64; 4], [Option<f64>; N_ROWS])>;
}

impl EqualitySolve for ScaledQp {
    /// The largest subset of the `active` rows (at most four; among subsets
    /// of one size the first by bit mask over the rows) whose
    /// equality-constrained KKT system is regular. The empty set always is
    /// (`P` is a positive diagonal), so `None` only if `P` is not.
    fn regular_subset(&self, active: &[bool; N_ROWS]) -> Option<[bool; N_ROWS]> {
        let rows: Vec<usize> = (0..N_ROWS).filter(|&i| active[i]).collect();
        let n = rows.len();
        for size in (0..=n.min(4)).rev() {
            // Subsets of `size` rows as bit masks over `rows`, in increasing order.
            for mask in 0u32..(1 << n) {
                if mask.count_ones() as usize != size {
                    continue;
                }
                let mut sub = [false; N_ROWS];
                for (k, &r) in rows.iter().enumerate() {
                    sub[r] = mask & (1 << k) != 0;
                }
                if self.solve_equality(&sub).is_some() {
                    return Some(sub);
                }
            }
        }
        None
    }

    /// The minimiser of the objective subject to `G_i x = h_i` for the active
    /// rows, and the rows' multipliers (`None` for inactive rows), from the
    /// KKT system `[P G_A'; G_A 0] [x; lambda] = [-q; h_A]` by LU with full
    /// pivoting. (Not the range-space form `G_A P^-1 G_A'`: `P` spans up to
    /// 26 orders of magnitude when an input's scale `T_i = d*/|a_i|` is tiny,
    /// and `P^-1` would swamp the system.) `None` if more than four rows are
    /// active or the system is singular.
    fn solve_equality(&self, active: &[bool; N_ROWS]) -> Option<([f64; 4], [Option<f64>; N_ROWS])> {
        let mut rows = [0usize; 4];
        let mut n = 0;
        for i in (0..N_ROWS).filter(|&i| active[i]) {
            if n == 4 {
                return None;
            }
            rows[n] = i;
            n += 1;
        }
        let rows = &rows[..n];
        // Unused multiplier slots get an identity row (their value is 0).
        let mut k = nalgebra::SMatrix::<f64, 8, 8>::zeros();
        let mut rhs = nalgebra::SVector::<f64, 8>::zeros();
        for l in 0..4 {
            k[(l, l)] = self.p[l];
            rhs[l] = -self.q[l];
        }
        for j in n..4 {
            k[(4 + j, 4 + j)] = 1.0;
        }
        for (j, &rj) in rows.iter().enumerate() {
            let gj = self.row(rj);
            for l in 0..4 {
                k[(4 + j, l)] = gj[l];
                k[(l, 4 + j)] = gj[l];
            }
            rhs[4 + j] = self.h[rj];
        }
        let sol = k.full_piv_lu().solve(&rhs)?;
        let x = [sol[0], sol[1], sol[2], sol[3]];
        let mut lambda = [None; N_ROWS];
        for (j, &rj) in rows.iter().enumerate() {
            lambda[rj] = Some(sol[4 + j]);
        }
        Some((x, lambda))
    }
}
