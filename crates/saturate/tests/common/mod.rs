//! Test support: random states and an exact active-set oracle for the
//! filter's QP, written from the problem statement in the crate docs (physical
//! units, no variable scaling), independent of the Clarabel formulation.
#![allow(dead_code, clippy::needless_range_loop)]

use nh3d_generated::{Gains, Spherical};
use nh3d_saturate::{Bounds, FilterConfig, QpData};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Seeded RNG.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A random state in D: rho log-uniform in [1e-2, 1e2], angles uniform in
/// [-pi, pi], and zeta either uniform in (-1.5, 1.5) or on a shell
/// tan(zeta) = +-T with T in {10, 100, 1000}.
pub fn random_state(r: &mut ChaCha8Rng) -> Spherical {
    let rho = 10f64.powf(r.random_range(-2.0..=2.0));
    let zeta = match r.random_range(0..4) {
        0 => {
            let t: f64 = [10.0, 100.0, 1000.0][r.random_range(0..3)];
            let s = if r.random_range(0..2) == 0 { 1.0 } else { -1.0 };
            s * t.atan()
        }
        _ => r.random_range(-1.5..=1.5),
    };
    Spherical {
        rho,
        delta: r.random_range(-PI..=PI),
        gamma: r.random_range(-PI..=PI),
        zeta,
        theta: r.random_range(-PI..=PI),
    }
}

/// Random positive gains, log-uniform in [0.1, 10].
pub fn random_gains(r: &mut ChaCha8Rng) -> Gains {
    let mut k = || 10f64.powf(r.random_range(-1.0..=1.0));
    Gains::new(k(), k(), k(), k(), k()).expect("positive gains")
}

/// The two boxes the QP-state tests draw from: the default and an
/// asymmetric one with an `r~` limit.
pub fn test_bounds() -> [Bounds; 2] {
    [
        Bounds::DEFAULT,
        Bounds::new(-0.5, 2.0, 0.3, 0.7, Some(2.0)).unwrap(),
    ]
}

/// The three filter configurations the QP-state tests draw from: the issue's
/// form, another weighting, and the configuration nh3d-certify certifies
/// (hard level min(d*, 0.5 V), range-rate cap 10 1/s; its hold check only
/// scales the answer afterwards and is off here).
pub fn test_configs() -> [FilterConfig; 3] {
    [
        FilterConfig::DEFAULT,
        FilterConfig::new(1.0, 0.2, [1.0, 4.0, 0.5], 10.0, 50).unwrap(),
        FilterConfig::DEFAULT
            .with_hard_beta(Some(0.5))
            .and_then(|c| c.with_range_rate(Some(10.0)))
            .unwrap(),
    ]
}

/// One filter input: a [`random_state`], the paper's or [`random_gains`]
/// (half each), and a nominal input that is the paper's law (half the
/// draws) or uniform in [-3, 3]^3. `None` when the law refuses the state
/// (the caller draws again).
pub fn random_filter_input(r: &mut ChaCha8Rng) -> Option<(Spherical, Gains, [f64; 3])> {
    let s = random_state(r);
    let gains = if r.random_range(0..2) == 0 {
        Gains::PAPER
    } else {
        random_gains(r)
    };
    let nominal = if r.random_range(0..2) == 0 {
        let n = nh3d_generated::law(&s, &gains).ok()?;
        [n.v, n.q, n.r_tilde]
    } else {
        [
            r.random_range(-3.0..=3.0),
            r.random_range(-3.0..=3.0),
            r.random_range(-3.0..=3.0),
        ]
    };
    Some((s, gains, nominal))
}

/// The QP of the crate docs as dense `min 1/2 x'Px + q'x, G x <= h`,
/// `x = [v, q, r~, sigma]`.
#[derive(Debug)]
pub struct Dense {
    pub p: [f64; 4],
    pub q: [f64; 4],
    pub g: Vec<[f64; 4]>,
    pub h: Vec<f64>,
}

pub fn dense(d: &QpData, cfg: &FilterConfig) -> Dense {
    let hw = cfg.h();
    let n = d.d_star;
    let ah = [d.a[0] / n, d.a[1] / n, d.a[2] / n];
    let p = [hw[0], hw[1], hw[2], cfg.slack_penalty()];
    let q = [
        -hw[0] * d.u_nom[0],
        -hw[1] * d.u_nom[1],
        -hw[2] * d.u_nom[2],
        0.0,
    ];
    let mut g = Vec::new();
    let mut h = Vec::new();
    for i in 0..3 {
        let mut e = [0.0; 4];
        e[i] = 1.0;
        g.push(e);
        h.push(d.hi[i]);
        e[i] = -1.0;
        g.push(e);
        h.push(-d.lo[i]);
    }
    g.push([ah[0], ah[1], ah[2], -1.0]);
    h.push(-cfg.alpha() * d.v / n);
    g.push([0.0, 0.0, 0.0, -1.0]);
    h.push(0.0);
    g.push([ah[0], ah[1], ah[2], 0.0]);
    h.push(-cfg.kappa() * cfg.hard_level(d.d_star, d.v) / n);
    // Unit rows (same feasible set, better conditioned KKT systems).
    for (gc, hc) in g.iter_mut().zip(h.iter_mut()) {
        let n = dot4(*gc, *gc).sqrt();
        for x in gc.iter_mut() {
            *x /= n;
        }
        *hc /= n;
    }
    Dense { p, q, g, h }
}

/// Solve a small dense linear system in place (partial pivoting).
/// Returns None if (numerically) singular.
fn solve_linear(mut m: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    let colmax: Vec<f64> = (0..n)
        .map(|c| (0..n).fold(0.0f64, |s, r| s.max(m[r][c].abs())))
        .collect();
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[piv][col].abs() <= 1e-12 * colmax[col] || colmax[col] == 0.0 {
            return None;
        }
        m.swap(col, piv);
        b.swap(col, piv);
        for row in col + 1..n {
            let f = m[row][col] / m[col][col];
            for k in col..n {
                m[row][k] -= f * m[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= m[i][k] * x[k];
        }
        x[i] = s / m[i][i];
    }
    Some(x)
}

/// The change of variables `x_i = t_i y_i` applied to a dense QP (rows
/// renormalised).
pub fn rescale(d: &Dense, t: [f64; 4]) -> Dense {
    let mut g = d.g.clone();
    let mut h = d.h.clone();
    for (gc, hc) in g.iter_mut().zip(h.iter_mut()) {
        for i in 0..4 {
            gc[i] *= t[i];
        }
        let n = dot4(*gc, *gc).sqrt();
        for x in gc.iter_mut() {
            *x /= n;
        }
        *hc /= n;
    }
    Dense {
        p: [0, 1, 2, 3].map(|i| d.p[i] * t[i] * t[i]),
        q: [0, 1, 2, 3].map(|i| d.q[i] * t[i]),
        g,
        h,
    }
}

/// Exact solution of the filter's QP: active-set enumeration (below) after
/// the change of variables `u_i = t_i y_i`, `t_i = min(hi_i - lo_i, d*/|a_i|)`
/// (each input's largest possible share of the decrease is then order one;
/// without it the KKT systems near the singular set have multipliers ~1e19).
/// Variable scales under which the dense problem is well conditioned:
/// `t_i = min(box width, d*/|a_i|)` for the inputs, `max(alpha V/d*, 1)` for
/// sigma. Optimality (and KKT) are invariant under `x = t y`.
pub fn oracle_scales(data: &QpData, cfg: &FilterConfig) -> [f64; 4] {
    let mut t = [1.0; 4];
    for i in 0..3 {
        let ext = data.hi[i] - data.lo[i];
        t[i] = if data.a[i] != 0.0 {
            ext.min(data.d_star / data.a[i].abs())
        } else {
            ext
        };
    }
    let beta = cfg.alpha() * data.v / data.d_star;
    t[3] = beta.max(1.0);
    t
}

pub fn oracle_qp(data: &QpData, cfg: &FilterConfig) -> [f64; 4] {
    let d = dense(data, cfg);
    let t = oracle_scales(data, cfg);
    let y = oracle(&rescale(&d, t));
    [y[0] * t[0], y[1] * t[1], y[2] * t[2], y[3] * t[3]]
}

/// Exact solution by enumeration of active sets of size <= 4 (the QP is
/// strictly convex, so the KKT point is unique). Returns `x`.
pub fn oracle(d: &Dense) -> [f64; 4] {
    let m = d.g.len();
    let mut best: Option<([f64; 4], f64)> = None;
    let mut sets: Vec<Vec<usize>> = vec![vec![]];
    for k in 1..=4 {
        combos(m, k, 0, &mut vec![], &mut sets);
    }
    for set in sets {
        if let Some((x, f)) = try_set(d, &set) {
            if best.is_none_or(|(_, fb)| f < fb) {
                best = Some((x, f));
            }
        }
    }
    best.unwrap_or_else(|| panic!("oracle found no KKT point: {d:?}"))
        .0
}

/// Print the KKT point of one active set and its checks (debugging aid).
pub fn debug_set(d: &Dense, set: &[usize]) {
    println!("{:?}", try_set_verbose(d, set, true));
}

fn try_set(d: &Dense, set: &[usize]) -> Option<([f64; 4], f64)> {
    try_set_verbose(d, set, false)
}

fn try_set_verbose(d: &Dense, set: &[usize], verbose: bool) -> Option<([f64; 4], f64)> {
    let m = d.g.len();
    {
        // Null-space method: the active rows are met exactly (to rounding)
        // whatever the conditioning of the objective.
        let k = set.len();
        // Orthonormalise the active rows (modified Gram-Schmidt): g_c = sum R_cj e_j.
        let mut basis: Vec<[f64; 4]> = Vec::new();
        let mut rr = vec![vec![0.0; k]; k];
        for (c, &row) in set.iter().enumerate() {
            let mut v = d.g[row];
            for (j, b) in basis.iter().enumerate() {
                let r = dot4(v, *b);
                rr[c][j] = r;
                for t in 0..4 {
                    v[t] -= r * b[t];
                }
            }
            let n = dot4(v, v).sqrt();
            if n < 1e-10 {
                return None;
            }
            rr[c][c] = n;
            basis.push(v.map(|x| x / n));
        }
        // x0 = sum c_j b_j with R c = h_A (lower triangular).
        let mut cc = vec![0.0; k];
        for c in 0..k {
            let mut sum = d.h[set[c]];
            for j in 0..c {
                sum -= rr[c][j] * cc[j];
            }
            cc[c] = sum / rr[c][c];
        }
        let mut x0 = [0.0; 4];
        for j in 0..k {
            for t in 0..4 {
                x0[t] += cc[j] * basis[j][t];
            }
        }
        // Null-space basis: complete the orthonormal basis with unit vectors,
        // the ones most orthogonal to the active rows first, orthogonalised
        // twice ("twice is enough"): a unit vector nearly in the span of the
        // rows (a row dominated by one input near the singular set) would
        // lose its digits to cancellation (measured: 2.5e-8 of the box on 2
        // of 100,000 agreement states when taken in index order).
        let mut full = basis.clone();
        let mut order = [0usize, 1, 2, 3];
        let in_span = |e: usize| basis.iter().map(|b| b[e] * b[e]).sum::<f64>();
        order.sort_by(|&i, &j| in_span(i).total_cmp(&in_span(j)));
        for e in order {
            if full.len() == 4 {
                break;
            }
            let mut v = [0.0; 4];
            v[e] = 1.0;
            for _ in 0..2 {
                for b in &full {
                    let r = dot4(v, *b);
                    for t in 0..4 {
                        v[t] -= r * b[t];
                    }
                }
            }
            let n = dot4(v, v).sqrt();
            if n > 1e-6 {
                full.push(v.map(|x| x / n));
            }
        }
        let z = &full[k..];
        let nz = z.len();
        let mut x = x0;
        if nz > 0 {
            let px0: Vec<f64> = (0..4).map(|t| d.p[t] * x0[t] + d.q[t]).collect();
            let mat: Vec<Vec<f64>> = (0..nz)
                .map(|i| {
                    (0..nz)
                        .map(|j| (0..4).map(|t| z[i][t] * d.p[t] * z[j][t]).sum())
                        .collect()
                })
                .collect();
            let rhs: Vec<f64> = (0..nz)
                .map(|i| -(0..4).map(|t| z[i][t] * px0[t]).sum::<f64>())
                .collect();
            let zz = solve_linear(mat, rhs)?;
            for i in 0..nz {
                for t in 0..4 {
                    x[t] += zz[i] * z[i][t];
                }
            }
        }
        // Multipliers: G_A^T lam = -(P x + q), via the triangular factor.
        let grad: Vec<f64> = (0..4).map(|t| -(d.p[t] * x[t] + d.q[t])).collect();
        let proj: Vec<f64> = (0..k)
            .map(|j| (0..4).map(|t| basis[j][t] * grad[t]).sum())
            .collect();
        // g_c = sum_j R_cj b_j, so G^T lam = sum_j b_j (sum_c R_cj lam_c): R^T lam = proj.
        let mut lam = vec![0.0; k];
        for c in (0..k).rev() {
            let mut sum = proj[c];
            for i in c + 1..k {
                sum -= rr[i][c] * lam[i];
            }
            lam[c] = sum / rr[c][c];
        }
        let mut sol = x.to_vec();
        sol.extend(lam);
        if verbose {
            println!("sol {sol:?}");
        }
        let x = [sol[0], sol[1], sol[2], sol[3]];
        let qs = d.q.iter().fold(1.0f64, |s, v| s.max(v.abs()));
        let lam_ok = sol[4..].iter().all(|&l| l >= -1e-9 * qs);
        let feas = (0..m).all(|c| {
            let mag: f64 = (0..4).map(|i| (d.g[c][i] * x[i]).abs()).sum();
            dot4(d.g[c], x) <= d.h[c] + 1e-9 * (1.0 + d.h[c].abs() + mag)
        });
        if verbose {
            println!("lam_ok {lam_ok} feas {feas}");
        }
        if lam_ok && feas {
            Some((x, objective(d, x)))
        } else {
            None
        }
    }
}

fn combos(m: usize, k: usize, start: usize, cur: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
    if cur.len() == k {
        out.push(cur.clone());
        return;
    }
    for i in start..m {
        cur.push(i);
        combos(m, k, i + 1, cur, out);
        cur.pop();
    }
}

pub fn dot4(a: [f64; 4], b: [f64; 4]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}

pub fn objective(d: &Dense, x: [f64; 4]) -> f64 {
    (0..4)
        .map(|i| 0.5 * d.p[i] * x[i] * x[i] + d.q[i] * x[i])
        .sum()
}

/// KKT residuals of a candidate `x`: (max primal violation, stationarity
/// residual of the best non-negative multipliers on the near-active set,
/// most negative multiplier), all relative to the problem's scale.
pub fn kkt(d: &Dense, x: [f64; 4], active_tol: f64) -> (f64, f64, f64) {
    let m = d.g.len();
    // Relative to the size of the terms of the gradient P x + q.
    let scale = (0..4).fold(1.0f64, |s, i| {
        s.max(d.q[i].abs()).max(d.p[i]).max((d.p[i] * x[i]).abs())
    });
    let viol = (0..m)
        .map(|c| (dot4(d.g[c], x) - d.h[c]) / (1.0 + d.h[c].abs()))
        .fold(0.0f64, f64::max);
    let grad: Vec<f64> = (0..4).map(|i| d.p[i] * x[i] + d.q[i]).collect();
    let active: Vec<usize> = (0..m)
        .filter(|&c| d.h[c] - dot4(d.g[c], x) <= active_tol * (1.0 + d.h[c].abs()))
        .collect();
    // Non-negative least squares by enumeration of subsets of the active set.
    let mut best = (f64::INFINITY, 0.0);
    let mut subsets: Vec<Vec<usize>> = vec![vec![]];
    for k in 1..=active.len().min(4) {
        let mut tmp = vec![];
        combos(active.len(), k, 0, &mut vec![], &mut tmp);
        subsets.extend(
            tmp.into_iter()
                .map(|s| s.into_iter().map(|i| active[i]).collect()),
        );
    }
    for s in subsets {
        let k = s.len();
        let lam = if k == 0 {
            Some(vec![])
        } else {
            // normal equations: (G_S G_S^T) lam = -G_S grad
            let mat: Vec<Vec<f64>> = (0..k)
                .map(|i| (0..k).map(|j| dot4(d.g[s[i]], d.g[s[j]])).collect())
                .collect();
            let rhs: Vec<f64> = (0..k)
                .map(|i| -(0..4).map(|t| d.g[s[i]][t] * grad[t]).sum::<f64>())
                .collect();
            solve_linear(mat, rhs)
        };
        let Some(lam) = lam else { continue };
        let minlam = lam.iter().copied().fold(0.0f64, f64::min);
        if minlam < -1e-6 * scale {
            continue;
        }
        let res = (0..4)
            .map(|t| {
                let r = grad[t] + (0..k).map(|j| lam[j] * d.g[s[j]][t]).sum::<f64>();
                r.abs()
            })
            .fold(0.0f64, f64::max)
            / scale;
        if res < best.0 {
            best = (res, minlam / scale);
        }
    }
    (viol, best.0, best.1)
}
