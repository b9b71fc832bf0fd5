//! The exact solver (nh3d-onboard, `Solver::Exact`) against the test oracle
//! (active-set enumeration of the unscaled problem, tests/common) and against
//! Clarabel plus polish (`Solver::Clarabel`) on >= 100,000 QP-path states:
//! tan zeta in {10, 100, 1000} among them, random gains and nominal inputs,
//! both boxes, three configurations (the form, another weighting,
//! the certified one). Companion: a perturbed answer is rejected.

mod common;

use common::*;
use nh3d_saturate::{
    box_disagreement, FilterConfig, FilterPath, QpAnswer, QpData, SafetyFilter, Solver,
};
use rayon::prelude::*;

/// Agreement, as a fraction of the box width.
const AGREE_TOL: f64 = 1e-9;

struct Case {
    data: QpData,
    cfg: FilterConfig,
    exact: [f64; 3],
    /// Clarabel's answer when it took the QP path and was polished.
    clarabel: Option<[f64; 3]>,
    certified: bool,
    kkt_solves: u32,
    tan_zeta: f64,
}

fn cases(target: usize, seed: u64) -> (Vec<Case>, usize) {
    let mut r = rng(seed);
    let (bounds_list, cfgs) = (test_bounds(), test_configs());
    // Pairs of filters on the same problem: exact (warm-started from the
    // previous state's active set, as on board) and Clarabel.
    let mut pairs: Vec<(SafetyFilter, SafetyFilter)> = bounds_list
        .iter()
        .flat_map(|b| {
            cfgs.iter().map(|c| {
                (
                    SafetyFilter::new(*b, c.with_solver(Solver::Exact)).unwrap(),
                    SafetyFilter::new(*b, c.with_solver(Solver::Clarabel)).unwrap(),
                )
            })
        })
        .collect();
    let n = pairs.len();
    let mut out = Vec::with_capacity(target);
    let mut tries = 0usize;
    while out.len() < target {
        tries += 1;
        assert!(tries < 20 * target, "too few QP-path states");
        let Some((s, gains, un)) = random_filter_input(&mut r) else {
            continue;
        };
        let (fe, fc) = &mut pairs[tries % n];
        let Ok(e) = fe.filter_nominal(&s, &gains, un) else {
            continue;
        };
        if e.path != FilterPath::Qp(QpAnswer::Exact) {
            continue;
        }
        let c = fc.filter_nominal(&s, &gains, un).unwrap();
        let clarabel =
            (matches!(c.path, FilterPath::Qp(_)) && fc.last_qp().polished).then_some(c.u);
        out.push(Case {
            data: fe.qp_data(&s, &gains, un).unwrap(),
            cfg: *fe.config(),
            exact: e.u,
            clarabel,
            certified: e.certificate.is_some(),
            kkt_solves: e.kkt_solves,
            tan_zeta: s.zeta.tan().abs(),
        });
    }
    (out, tries)
}

#[test]
fn exact_equals_oracle_and_clarabel_on_100k_states() {
    let target = 100_000;
    let (cases, tries) = cases(target, 20_261_217);
    let shells = [10.0, 100.0, 1000.0].map(|t: f64| {
        cases
            .iter()
            .filter(|c| (c.tan_zeta - t).abs() <= 1e-6 * t)
            .count()
    });
    let errs: Vec<(f64, Option<f64>)> = cases
        .par_iter()
        .map(|c| {
            let o = oracle_qp(&c.data, &c.cfg);
            let e = box_disagreement(&c.data, c.exact, [o[0], o[1], o[2]]);
            (e, c.clarabel.map(|u| box_disagreement(&c.data, c.exact, u)))
        })
        .collect();
    let worst_oracle = errs.iter().map(|e| e.0).fold(0.0, f64::max);
    let with_clarabel: Vec<f64> = errs.iter().filter_map(|e| e.1).collect();
    let worst_clarabel = with_clarabel.iter().copied().fold(0.0, f64::max);
    let certified = cases.iter().filter(|c| c.certified).count();
    let mut solves: Vec<u32> = cases.iter().map(|c| c.kkt_solves).collect();
    solves.sort_unstable();
    println!(
        "agreement: exact solver KKT solves per QP (warm start from the previous, unrelated state): \
         median {}, p99 {}, max {} (bound {})",
        solves[solves.len() / 2],
        solves[solves.len() * 99 / 100],
        solves[solves.len() - 1],
        nh3d_onboard::MAX_KKT_SOLVES
    );
    println!(
        "agreement: {} QP-path states ({tries} tried; tan zeta shells 10/100/1000: {:?}); \
         exact vs oracle max |du|/box {worst_oracle:.3e}; exact vs Clarabel+polish on {} \
         polished answers max {worst_clarabel:.3e}; {certified} certified",
        cases.len(),
        shells,
        with_clarabel.len()
    );
    let bad: Vec<usize> = (0..cases.len())
        .filter(|&i| errs[i].0 > AGREE_TOL)
        .collect();
    if let Some(&i) = bad.first() {
        let c = &cases[i];
        println!(
            "{} states disagree with the oracle; first: {:?} {:?} exact {:?} oracle {:?} clarabel {:?}",
            bad.len(),
            c.data,
            c.cfg,
            c.exact,
            oracle_qp(&c.data, &c.cfg),
            c.clarabel
        );
    }
    assert!(cases.len() >= 100_000);
    assert!(solves[solves.len() - 1] <= nh3d_onboard::MAX_KKT_SOLVES);
    assert!(shells.iter().all(|&k| k >= 1_000), "shells {shells:?}");
    assert_eq!(
        certified,
        cases.len(),
        "every exact answer carries a certificate"
    );
    assert!(
        worst_oracle <= AGREE_TOL,
        "exact vs oracle {worst_oracle:e}"
    );
    assert!(
        worst_clarabel <= AGREE_TOL,
        "exact vs Clarabel {worst_clarabel:e}"
    );
    // Clarabel polished (or took the QP path) on all but a few.
    assert!(
        (cases.len() - with_clarabel.len()) * 1000 <= cases.len(),
        "Clarabel unpolished on {} states",
        cases.len() - with_clarabel.len()
    );
}

/// Companion: the same comparison rejects the exact answer moved by 1e-7 of
/// the box in the pitch rate (feasible direction), on every state.
#[test]
fn perturbed_answer_is_rejected() {
    let (cases, _) = cases(1_000, 7);
    let rejected = cases
        .par_iter()
        .filter(|c| {
            let (lo, hi) = (c.data.lo, c.data.hi);
            let w = 1e-7 * (hi[1] - lo[1]);
            let mut u = c.exact;
            u[1] = if u[1] - w >= lo[1] {
                u[1] - w
            } else {
                u[1] + w
            };
            let o = oracle_qp(&c.data, &c.cfg);
            box_disagreement(&c.data, u, [o[0], o[1], o[2]]) > AGREE_TOL
        })
        .count();
    println!(
        "companion: perturbed answer rejected on {rejected} of {}",
        cases.len()
    );
    assert_eq!(rejected, cases.len());
}
