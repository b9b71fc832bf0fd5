//! The filter's QP answers vs the exact active-set oracle and the KKT
//! conditions on >= 10,000 random states whose QP path is taken, with a
//! companion showing that the comparison rejects a wrong answer.

mod common;

use common::*;
use nh3d_saturate::{FilterConfig, FilterPath, QpData, SafetyFilter, Solver};

/// Agreement with the oracle, as a fraction of the box width.
const AGREE_TOL: f64 = 1e-8;

/// One QP-path state: the data, the filter's (polished) answer and
/// Clarabel's own answer before polishing.
struct Case {
    data: QpData,
    cfg: FilterConfig,
    u: [f64; 3],
    ipm_u: [f64; 3],
    polished: bool,
    iterations: u32,
}

/// Comparison of one answer with the oracle.
#[derive(Clone, Copy, Debug)]
struct Metrics {
    /// max_i |u_i - u_oracle_i| / box width_i.
    err: f64,
    /// (f(u) - f(u_oracle)) / (1 + |f(u_oracle)|).
    obj_gap: f64,
    /// Largest relative row violation.
    viol: f64,
    /// Stationarity residual relative to the gradient's size.
    stat: f64,
}

fn compare(data: &QpData, cfg: &FilterConfig, u: [f64; 3]) -> Metrics {
    let d = dense(data, cfg);
    let exact = oracle_qp(data, cfg);
    // sigma optimal for u.
    let n = data.d_star;
    let au = (data.a[0] * u[0] + data.a[1] * u[1] + data.a[2] * u[2]) / n;
    let sigma = (au + cfg.alpha() * data.v / n).max(0.0);
    let x = [u[0], u[1], u[2], sigma];
    let mut err = 0.0f64;
    for i in 0..3 {
        err = err.max((x[i] - exact[i]).abs() / (data.hi[i] - data.lo[i]));
    }
    let fo = objective(&d, exact);
    let fc = objective(&d, x);
    // KKT in the oracle's well-conditioned variables y = x / t (rows nearly
    // parallel in x when one a_i dominates make the unscaled check useless).
    let t = oracle_scales(data, cfg);
    let (viol, stat, _) = kkt(&rescale(&d, t), [0, 1, 2, 3].map(|i| x[i] / t[i]), 1e-6);
    Metrics {
        err,
        obj_gap: (fc - fo) / (1.0 + fo.abs()),
        viol,
        stat,
    }
}

/// QP-path states from a seeded mix of bounds, filter configurations, gains,
/// paper-law and random nominal inputs; also returns the fallback count.
fn qp_cases(target: usize) -> (Vec<Case>, usize, usize) {
    let mut r = rng(20_240_611);
    let (bounds_list, cfgs) = (test_bounds(), test_configs());
    let mut filters: Vec<SafetyFilter> = bounds_list
        .iter()
        .flat_map(|b| {
            cfgs.iter()
                .map(|c| SafetyFilter::new(*b, c.with_solver(Solver::Clarabel)).unwrap())
        })
        .collect();
    let n_filters = filters.len();
    let mut cases = Vec::new();
    let (mut tries, mut fallbacks) = (0usize, 0usize);
    while cases.len() < target {
        tries += 1;
        assert!(tries < 20 * target, "too few QP-path states");
        let Some((s, gains, un)) = random_filter_input(&mut r) else {
            continue;
        };
        let f = &mut filters[tries % n_filters];
        let Ok(out) = f.filter_nominal(&s, &gains, un) else {
            continue;
        };
        // Every answer, whatever the path, is in the box and meets the hard row.
        let (lo, hi) = f.bounds().input_box(s.theta);
        assert!((0..3).all(|i| out.u[i] >= lo[i] && out.u[i] <= hi[i]));
        let level = f.config().hard_level(out.d_star, out.lyapunov);
        assert!(out.a_dot_u <= -f.config().kappa() * (1.0 - 1e-6) * level);
        match out.path {
            FilterPath::Qp(_) => {}
            FilterPath::Passthrough => continue,
            FilterPath::Fallback(_) => {
                fallbacks += 1;
                continue;
            }
        }
        let st = f.last_qp();
        cases.push(Case {
            data: f.qp_data(&s, &gains, un).unwrap(),
            cfg: *f.config(),
            u: out.u,
            ipm_u: st.ipm_u,
            polished: st.polished,
            iterations: st.iterations,
        });
    }
    (cases, tries, fallbacks)
}

fn pct(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p) as usize]
}

#[test]
fn clarabel_matches_oracle_and_kkt() {
    let target = 10_000;
    let (cases, tries, fallbacks) = qp_cases(target);
    let zero = Metrics {
        err: 0.0,
        obj_gap: 0.0,
        viol: 0.0,
        stat: 0.0,
    };
    // Polished answers (the exact optimum) and the rare unpolished ones
    // (Clarabel's answer at its tolerance) separately.
    let (mut worst, mut worst_raw) = (zero, zero);
    let mut errs = Vec::new();
    let mut ipm_errs = Vec::new();
    let mut iters: Vec<u32> = Vec::new();
    let polished = cases.iter().filter(|c| c.polished).count();
    for c in &cases {
        let m = compare(&c.data, &c.cfg, c.u);
        let w = if c.polished {
            &mut worst
        } else {
            &mut worst_raw
        };
        w.err = w.err.max(m.err);
        w.obj_gap = w.obj_gap.max(m.obj_gap);
        w.viol = w.viol.max(m.viol);
        w.stat = w.stat.max(m.stat);
        errs.push(m.err);
        ipm_errs.push(compare(&c.data, &c.cfg, c.ipm_u).err);
        iters.push(c.iterations);
    }
    errs.sort_by(f64::total_cmp);
    ipm_errs.sort_by(f64::total_cmp);
    iters.sort_unstable();
    let ipm_within = ipm_errs.iter().filter(|&&e| e <= 1e-6).count();
    println!(
        "oracle: {} QP states ({tries} tried, {fallbacks} fallbacks); polished {polished}; \
         Clarabel iterations median {}, max {}",
        cases.len(),
        iters[iters.len() / 2],
        iters[iters.len() - 1]
    );
    println!(
        "oracle: polished answers vs oracle: max |u - u_oracle|/box {:.3e} (all answers: median {:.3e}, p99.9 {:.3e}), \
         max rel objective gap {:.3e}, KKT max row violation {:.3e}, max stationarity {:.3e}",
        worst.err,
        pct(&errs, 0.5),
        pct(&errs, 0.999),
        worst.obj_gap,
        worst.viol,
        worst.stat
    );
    println!(
        "oracle: {} unpolished answers (Clarabel's, at its tolerance): max |u - u_oracle|/box {:.3e}, \
         max rel objective gap {:.3e}, max stationarity {:.3e}",
        cases.len() - polished,
        worst_raw.err,
        worst_raw.obj_gap,
        worst_raw.stat
    );
    println!(
        "oracle: Clarabel before polishing: |u - u_oracle|/box median {:.3e}, p99 {:.3e}, max {:.3e}; \
         {ipm_within} of {} within 1e-6",
        pct(&ipm_errs, 0.5),
        pct(&ipm_errs, 0.99),
        ipm_errs[ipm_errs.len() - 1],
        ipm_errs.len()
    );
    assert!(fallbacks * 100 <= cases.len(), "fallback rate above 1%");
    assert!(
        worst.err <= AGREE_TOL,
        "oracle disagreement {:e}",
        worst.err
    );
    assert!(worst.obj_gap <= 1e-9, "objective gap {:e}", worst.obj_gap);
    assert!(worst.viol <= 1e-9, "row violation {:e}", worst.viol);
    assert!(worst.stat <= 1e-6, "stationarity {:e}", worst.stat);
    // Unpolished: at most 1 in 1,000, and within the solver tolerance.
    assert!(
        (cases.len() - polished) * 1000 <= cases.len(),
        "polish failed too often"
    );
    assert!(
        worst_raw.err <= 1e-4,
        "unpolished disagreement {:e}",
        worst_raw.err
    );
    assert!(
        worst_raw.obj_gap <= 1e-6,
        "unpolished objective gap {:e}",
        worst_raw.obj_gap
    );
    assert!(
        worst_raw.viol <= 1e-9,
        "unpolished row violation {:e}",
        worst_raw.viol
    );
}

/// Companion: the same comparison rejects an answer that is feasible but not
/// optimal (the filter's answer with the pitch rate moved by 1% of its box),
/// and an oracle asked a different question (kappa changed) disagrees with
/// the filter.
#[test]
fn oracle_comparison_rejects_wrong_answers() {
    let (cases, _, _) = qp_cases(300);
    let mut nudged_bad = 0;
    let mut kappa_bad = 0;
    for c in &cases {
        let (lo, hi) = (c.data.lo, c.data.hi);
        let mut nudged = c.u;
        let w = 0.01 * (hi[1] - lo[1]);
        nudged[1] = if nudged[1] - w >= lo[1] {
            nudged[1] - w
        } else {
            nudged[1] + w
        };
        if compare(&c.data, &c.cfg, nudged).err > AGREE_TOL {
            nudged_bad += 1;
        }
        let other = FilterConfig::new(
            c.cfg.alpha(),
            0.5 * c.cfg.kappa() + 0.5,
            c.cfg.h(),
            c.cfg.slack_penalty(),
            c.cfg.max_iter(),
        )
        .unwrap();
        if compare(&c.data, &other, c.u).err > AGREE_TOL {
            kappa_bad += 1;
        }
    }
    println!(
        "companion: of {} QP states, rejected: nudged answer {nudged_bad}, oracle with another kappa {kappa_bad}",
        cases.len()
    );
    assert_eq!(nudged_bad, cases.len(), "a 1% move must always be caught");
    assert!(kappa_bad * 4 >= cases.len(), "changed kappa not detected");
}
