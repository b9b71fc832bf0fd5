//! The exact solver of the filter's scaled QP: a warm-started active-set
//! method that decides optimality by the KKT conditions, with a finite,
//! stated worst case.
//!
//! # Problem
//!
//! `min 1/2 x' diag(p) x + q' x` s.t. `G x <= h`, `x = [w_v, w_q, w_r~, sigma']`,
//! `p > 0` (strictly convex, so the KKT point is the unique optimum). Rows:
//! `2i` is `w_i <= h_2i`, `2i+1` is `-w_i <= h_2i+1` (i = 0, 1, 2), row 6 is
//! `g.w - sigma' <= h_6` (soft decay), row 7 is `g.w <= h_7` (hard decrease).
//!
//! # Method
//!
//! 1. Start from the caller's active set (the previous step's), cut to a
//!    regular one (below).
//! 2. Up to [`WARM_ROUNDS`] rounds: solve the equality-constrained QP on the
//!    set; if every row holds (to [`KKT_TOL`]) and every multiplier is
//!    `>= 0` (exactly) it is the optimum, return it. Otherwise add the
//!    most violated row or drop the most negative multiplier; where the row
//!    coming in would make the set dependent (a degenerate vertex, where more
//!    rows meet than the point needs), both at once, or the rounds cycle
//!    (the case the Clarabel path's polish found, `git log` 4953780).
//! 3. If no round certified a point: enumerate every regular active set
//!    (at most [`MAX_REGULAR_SETS`]) and return the first that passes the
//!    same KKT test. This is complete: at the optimum `x*`, `-grad f(x*)` is in
//!    the cone of the active rows' normals, hence (Caratheodory) in the cone
//!    of a linearly independent subset `A`; the equality-constrained QP on `A`
//!    has the unique solution `x*` (strict convexity) with multipliers `>= 0`,
//!    so `A` passes. Only rounding can make no set pass: then
//!    [`QpError::NoKktPoint`], never a guess.
//!
//! # Regular sets (structural, no rounding)
//!
//! The rows are `+-e_i` (i < 3) and `[g, -1]`, `[g, 0]`. A set is linearly
//! dependent exactly when it holds both sides of one input (parallel rows),
//! or holds row 7 while every input with `g_i != 0` has a box row in the set
//! (then `[g, 0]` is a combination of the box rows; with row 6 as well, the
//! difference `[0, 0, 0, -1]` is independent, so nothing else is dependent).
//! A degenerate guess is cut by dropping row 7 (the box rows fix the point,
//! and row 7 must then hold like any inactive row), then extra rows. At most
//! 4 rows are active in a regular set.
//!
//! # Equality-constrained solve (hand-written; why not a library)
//!
//! Box rows fix their input (`w_i = +-h`); the remaining unknowns are the free
//! variables and the multipliers of rows 6/7: a KKT system
//! `[diag(p_F) C'; C 0] [x_F; mu] = [-q_F; h_C]` of size at most 6, solved
//! by Gaussian elimination with full pivoting; the box multipliers then
//! follow from the fixed variables' stationarity equations. Not the
//! range-space form `C P^-1 C'`: `p` spans up to 26 orders of magnitude near
//! the singular set (an input's scale `T_i = d*/|a_i|` is tiny there). The
//! solve is written here because nalgebra (the workspace's linear algebra)
//! is built with `std` in this workspace and allocation-free `no_std` use of
//! it is not in the audited chain; a fixed 6 x 6 full-pivot elimination is
//! about 40 lines.
//!
//! # Worst case
//!
//! At most [`MAX_KKT_SOLVES`] `= WARM_ROUNDS + MAX_REGULAR_SETS = 8 + 92 = 100`
//! equality-constrained solves. One solve of size `n <= 6`: elimination
//! `sum_k 2 (n-k)^2 <= 182` flops and `sum_k (n-k)^2 = 91` pivot
//! comparisons, back substitution `n^2 = 36`, box multipliers `<= 3 x 6 = 18`,
//! the KKT test `8 x 9 + 8 = 80` (rows and multipliers): under 410 floating-
//! point operations (comparisons included), so under 41,000 per QP; typical
//! warm-started steps take one or two solves (`Solution::kkt_solves`).

/// Rows of the scaled QP.
pub const N_ROWS: usize = 8;

/// Relative tolerance of the KKT test's primal rows (in the scaled units
/// where the data are of order one). The multipliers' sign test is exact.
pub const KKT_TOL: f64 = 1e-10;

/// Warm-started correction rounds before the enumeration.
pub const WARM_ROUNDS: u32 = 8;

/// Most regular active sets of the scaled QP: from each input's pair of box
/// rows at most one and any subset of rows 6, 7, at most 4 rows, and not row 7
/// with every input fixed: with `k` inputs fixed (`C(3,k) 2^k` ways) and all
/// `g_i != 0`, `4 + 6*4 + 12*4 + 8*2 = 92` (fewer when some `g_i = 0`).
/// Checked by a test that counts them.
pub const MAX_REGULAR_SETS: u32 = 92;

/// Most equality-constrained solves of one [`ScaledQp::solve`].
pub const MAX_KKT_SOLVES: u32 = WARM_ROUNDS + MAX_REGULAR_SETS;

/// The QP in the solvers' scaled variables (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaledQp {
    /// Diagonal of the (positive definite) Hessian.
    pub p: [f64; 4],
    /// Linear term.
    pub q: [f64; 4],
    /// `g_i = a_i T_i / d*`: the input part of the two decay rows.
    pub g: [f64; 3],
    /// Right-hand sides.
    pub h: [f64; N_ROWS],
}

/// A set of rows, bit `i` for row `i`. The warm start a caller keeps between
/// steps (`ActiveSet::EMPTY` to start cold).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ActiveSet(pub u8);

impl ActiveSet {
    /// No row active.
    pub const EMPTY: ActiveSet = ActiveSet(0);

    /// Whether row `i` is in the set.
    #[must_use]
    pub fn has(self, i: usize) -> bool {
        i < N_ROWS && self.0 & (1 << (i & 7)) != 0
    }

    fn with(self, i: usize) -> ActiveSet {
        ActiveSet(self.0 | (1 << (i & 7)))
    }

    fn without(self, i: usize) -> ActiveSet {
        ActiveSet(self.0 & !(1 << (i & 7)))
    }

    /// Number of rows in the set.
    #[must_use]
    pub fn len(self) -> u32 {
        self.0.count_ones()
    }

    /// Whether the set is empty.
    #[must_use]
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// The optimality certificate of an answer, in the scaled units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Certificate {
    /// Largest relative row residual over all 8 rows:
    /// `(G_i x - h_i) / (1 + |h_i| + sum_l |G_il x_l|)`, for active rows in
    /// absolute value (they hold with equality). `<= KKT_TOL` when certified.
    pub max_row_residual: f64,
    /// Smallest multiplier relative to the largest (`1` if none is larger):
    /// `min_i lambda_i / max(1, max |lambda|)`, 0 for inactive rows.
    /// `>= 0` when certified (exact sign test).
    pub min_multiplier: f64,
    /// Stationarity residual `|P x + q + G' lambda|_inf` relative to
    /// `1 + max_l (|p_l x_l| + |q_l|)`.
    pub stationarity: f64,
}

/// A certified optimum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solution {
    /// The optimum `x = [w_v, w_q, w_r~, sigma']`.
    pub x: [f64; 4],
    /// Its multipliers (0 for inactive rows).
    pub lambda: [f64; N_ROWS],
    /// The active set it was solved on (the next step's warm start).
    pub active: ActiveSet,
    /// The KKT test it passed.
    pub certificate: Certificate,
    /// Equality-constrained solves used (`<= MAX_KKT_SOLVES`).
    pub kkt_solves: u32,
}

/// Why [`ScaledQp::solve`] returned no answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpError {
    /// A datum is not finite or a `p_i` is not `> 0`.
    InvalidData,
    /// No regular active set passed the KKT test (rounding only; the QP
    /// always has an optimum when its rows are feasible).
    NoKktPoint,
}

impl core::fmt::Display for QpError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            QpError::InvalidData => write!(f, "QP data not finite or Hessian not positive"),
            QpError::NoKktPoint => write!(f, "no active set passed the KKT test"),
        }
    }
}

impl core::error::Error for QpError {}

/// Solution of one equality-constrained QP.
struct EqSolution {
    x: [f64; 4],
    lambda: [f64; N_ROWS],
}

impl ScaledQp {
    /// Row `i` of `G` (`i < 8`; larger `i` give row 7).
    #[must_use]
    pub fn row(&self, i: usize) -> [f64; 4] {
        let [g0, g1, g2] = self.g;
        match i {
            0..=5 => {
                let mut r = [0.0; 4];
                r[(i / 2) & 3] = if i.is_multiple_of(2) { 1.0 } else { -1.0 };
                r
            }
            6 => [g0, g1, g2, -1.0],
            _ => [g0, g1, g2, 0.0],
        }
    }

    /// Whether `set` is linearly independent (module docs, "Regular sets").
    #[must_use]
    pub fn is_regular(&self, set: ActiveSet) -> bool {
        if set.len() > 4 {
            return false;
        }
        let mut covered = true;
        for i in 0..3 {
            let (up, low) = (set.has(2 * i), set.has(2 * i + 1));
            if up && low {
                return false;
            }
            if self.g[i] != 0.0 && !up && !low {
                covered = false;
            }
        }
        !(set.has(7) && covered)
    }

    /// `set` cut to a regular subset: drop row 7 if it makes the set
    /// dependent, a lower box row when both sides of an input are in, then
    /// rows from the highest index down to at most 4.
    #[must_use]
    pub fn regular_cut(&self, set: ActiveSet) -> ActiveSet {
        let mut s = set;
        for i in 0..3 {
            if s.has(2 * i) && s.has(2 * i + 1) {
                s = s.without(2 * i + 1);
            }
        }
        if !self.is_regular(s) && s.has(7) {
            s = s.without(7);
        }
        let mut i = N_ROWS;
        while s.len() > 4 && i > 0 {
            i -= 1;
            s = s.without(i);
        }
        s
    }

    /// The exact optimum, warm-started from `warm` (module docs: method and
    /// worst case). Never panics, never allocates.
    ///
    /// # Errors
    ///
    /// [`QpError::InvalidData`] for non-finite data or `p_i <= 0`;
    /// [`QpError::NoKktPoint`] if no active set is certified.
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn solve(&self, warm: ActiveSet) -> Result<Solution, QpError> {
        let finite = self
            .p
            .iter()
            .chain(&self.q)
            .chain(&self.g)
            .chain(&self.h)
            .all(|x| x.is_finite());
        if !finite || !self.p.iter().all(|&x| x > 0.0) {
            return Err(QpError::InvalidData);
        }
        let mut solves = 0u32;
        let mut set = self.regular_cut(warm);
        for _ in 0..WARM_ROUNDS {
            solves += 1;
            let Some(sol) = self.solve_on(set) else { break };
            let (worst_row, worst_dual, cert) = self.kkt(&sol, set);
            match (worst_row, worst_dual) {
                (None, None) => return Ok(self.accept(sol, set, cert, solves)),
                (Some(i), dual) => {
                    let grown = set.with(i);
                    set = match dual {
                        Some(j) if !self.is_regular(grown) => grown.without(j),
                        _ => grown,
                    };
                }
                (None, Some(j)) => set = set.without(j),
            }
            set = self.regular_cut(set);
        }
        // Enumeration (complete, module docs).
        for mask in 0u8..=255 {
            let s = ActiveSet(mask);
            if !self.is_regular(s) {
                continue;
            }
            solves += 1;
            if let Some(sol) = self.solve_on(s) {
                let (worst_row, worst_dual, cert) = self.kkt(&sol, s);
                if worst_row.is_none() && worst_dual.is_none() {
                    return Ok(self.accept(sol, s, cert, solves));
                }
            }
        }
        Err(QpError::NoKktPoint)
    }

    fn accept(&self, sol: EqSolution, set: ActiveSet, cert: Certificate, solves: u32) -> Solution {
        Solution {
            x: sol.x,
            lambda: sol.lambda,
            active: set,
            certificate: cert,
            kkt_solves: solves,
        }
    }

    /// The KKT test of an equality-constrained solution on `set`: the most
    /// violated inactive row, the most negative multiplier (each only if
    /// beyond [`KKT_TOL`]) and the certificate.
    fn kkt(&self, sol: &EqSolution, set: ActiveSet) -> (Option<usize>, Option<usize>, Certificate) {
        let x = sol.x;
        let mut worst_row = None;
        let mut worst_viol = KKT_TOL;
        let mut max_res = 0.0f64;
        for i in 0..N_ROWS {
            let gi = self.row(i);
            let mut gx = 0.0;
            let mut mag = 0.0;
            for l in 0..4 {
                gx += gi[l] * x[l];
                mag += (gi[l] * x[l]).abs();
            }
            let res = (gx - self.h[i]) / (1.0 + mag + self.h[i].abs());
            if set.has(i) {
                max_res = max_res.max(res.abs());
            } else {
                max_res = max_res.max(res);
                if res > worst_viol {
                    worst_viol = res;
                    worst_row = Some(i);
                }
            }
        }
        let lam_scale = sol.lambda.iter().fold(1.0f64, |m, l| m.max(l.abs()));
        // The sign test is exact (no tolerance): on near-LP instances (nominal
        // inputs ~1e12 near the singular set) one input's whole pull in the
        // objective is ~1e-11 of the others', so a multiplier of -1e-11
        // relative to the largest is a genuinely wrong set (measured: 41 of
        // 20,000 states of tests/agreement.rs with a 1e-10 relative
        // tolerance). A truly zero multiplier that rounds below 0 only drops
        // a weakly active row, which then holds to rounding (primal test).
        let mut worst_dual = None;
        let mut min_lam = 0.0f64;
        for (i, &l) in sol.lambda.iter().enumerate() {
            let rel = l / lam_scale;
            if l < 0.0 && rel <= min_lam {
                min_lam = rel;
                worst_dual = Some(i);
            }
        }
        // Stationarity P x + q + G' lambda (exact by construction up to
        // rounding; reported, not tested).
        let mut stat = 0.0f64;
        let mut size = 1.0f64;
        for l in 0..4 {
            let mut r = self.p[l] * x[l] + self.q[l];
            size = size.max((self.p[l] * x[l]).abs() + self.q[l].abs());
            for i in 0..N_ROWS {
                r += sol.lambda[i] * self.row(i)[l];
            }
            stat = stat.max(r.abs());
        }
        let finite = x.iter().chain(&sol.lambda).all(|v| v.is_finite());
        let cert = Certificate {
            max_row_residual: if finite { max_res } else { f64::INFINITY },
            min_multiplier: if finite { min_lam } else { f64::NEG_INFINITY },
            stationarity: stat / size,
        };
        if !finite {
            // Never certify a non-finite point: report it as a violated row.
            return (Some(0), worst_dual, cert);
        }
        (worst_row, worst_dual, cert)
    }

    /// The minimiser subject to `G_i x = h_i` for the rows of `set` (regular,
    /// at most 4 rows) and their multipliers; `None` if the reduced KKT
    /// matrix is singular or the result not finite.
    fn solve_on(&self, set: ActiveSet) -> Option<EqSolution> {
        // Fixed inputs (a box row active) and the decay rows in the set.
        // (Indices taken from the small index arrays below are masked with
        // `& 3` / `& 7` so that the no-panic proof sees them in range; they
        // are in range anyway.)
        let mut x = [0.0; 4];
        let mut fixed = [false; 4];
        for i in 0..3 {
            if set.has(2 * i) {
                x[i] = self.h[2 * i];
                fixed[i] = true;
            } else if set.has(2 * i + 1) {
                x[i] = -self.h[2 * i + 1];
                fixed[i] = true;
            }
        }
        // Unknowns: free variables, then multipliers of rows 6/7 in the set.
        let mut free = [0usize; 4];
        let mut nf = 0;
        for l in 0..4 {
            if !fixed[l] {
                free[nf & 3] = l;
                nf += 1;
            }
        }
        let mut decay = [0usize; 2];
        let mut nd = 0;
        for r in [6usize, 7] {
            if set.has(r) {
                decay[nd & 1] = r;
                nd += 1;
            }
        }
        let n = nf + nd;
        let mut m = [[0.0f64; 6]; 6];
        let mut b = [0.0f64; 6];
        for (k, &l) in free.iter().enumerate().take(nf) {
            m[k % 6][k % 6] = self.p[l & 3];
            b[k % 6] = -self.q[l & 3];
        }
        for (j, &r) in decay.iter().enumerate().take(nd) {
            let row = self.row(r);
            let c = (nf + j) % 6;
            let mut rhs = self.h[r & 7];
            for l in 0..4 {
                if fixed[l] {
                    rhs -= row[l] * x[l];
                }
            }
            for (k, &l) in free.iter().enumerate().take(nf) {
                m[c][k % 6] = row[l & 3];
                m[k % 6][c] = row[l & 3];
            }
            b[c] = rhs;
        }
        let y = solve_full_pivot(m, b, n)?;
        for (k, &l) in free.iter().enumerate().take(nf) {
            x[l & 3] = y[k % 6];
        }
        let mut lambda = [0.0; N_ROWS];
        for (j, &r) in decay.iter().enumerate().take(nd) {
            lambda[r & 7] = y[(nf + j) % 6];
        }
        // Box multipliers from the fixed variables' stationarity:
        // p_l x_l + q_l + sum_decay mu_r G_rl + s lambda_box = 0, s = +-1.
        for l in 0..3 {
            if fixed[l] {
                let mut gr = self.p[l] * x[l] + self.q[l];
                for r in [6usize, 7] {
                    gr += lambda[r] * self.row(r)[l];
                }
                if set.has(2 * l) {
                    lambda[2 * l] = -gr;
                } else {
                    lambda[(2 * l + 1) & 7] = gr;
                }
            }
        }
        x.iter()
            .chain(&lambda)
            .all(|v| v.is_finite())
            .then_some(EqSolution { x, lambda })
    }
}

/// Solve the leading `n x n` block of `m y = b` (`n <= 6`) by Gaussian
/// elimination with full pivoting; `None` if a pivot is exactly zero (the
/// structural test has already excluded dependent sets, so this is only a
/// guard). Indices are reduced modulo the array size so that the no-panic
/// proof sees every access in range (they are all `< n <= 6` anyway).
fn solve_full_pivot(mut m: [[f64; 6]; 6], mut b: [f64; 6], n: usize) -> Option<[f64; 6]> {
    let n = n.min(6);
    let mut col_of = [0usize, 1, 2, 3, 4, 5];
    for k in 0..n {
        let (mut pr, mut pc, mut best) = (k, k, 0.0f64);
        for r in k..n {
            for c in k..n {
                let v = m[r % 6][c % 6].abs();
                if v > best {
                    best = v;
                    pr = r;
                    pc = c;
                }
            }
        }
        if best.is_nan() || best <= 0.0 {
            return None;
        }
        m.swap(k % 6, pr % 6);
        b.swap(k % 6, pr % 6);
        for row in m.iter_mut() {
            row.swap(k % 6, pc % 6);
        }
        col_of.swap(k % 6, pc % 6);
        let piv = m[k % 6][k % 6];
        for r in k + 1..n {
            let f = m[r % 6][k % 6] / piv;
            if f != 0.0 {
                for c in k..n {
                    m[r % 6][c % 6] -= f * m[k % 6][c % 6];
                }
                b[r % 6] -= f * b[k % 6];
            }
        }
    }
    let mut z = [0.0f64; 6];
    for i in (0..n).rev() {
        let mut s = b[i % 6];
        for c in i + 1..n {
            s -= m[i % 6][c % 6] * z[c % 6];
        }
        z[i % 6] = s / m[i % 6][i % 6];
    }
    let mut y = [0.0f64; 6];
    for k in 0..n {
        y[col_of[k % 6] % 6] = z[k % 6];
    }
    Some(y)
}
