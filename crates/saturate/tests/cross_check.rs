//! `Solver::CrossCheck` records its two populations apart (`CrossCheck`):
//! on QP-path states its polished disagreement stays at rounding, the
//! unpolished QPs it counts are exactly those where Clarabel's own answer was
//! used, and there the exact answer is the oracle's (so the disagreement is
//! Clarabel's error). Companions: the measure detects a perturbed answer and
//! a NaN, and the unpolished bucket is not empty on this sample.

mod common;

use common::*;
use nh3d_generated::Gains;
use nh3d_saturate::{
    box_disagreement, Bounds, CrossCheck, FilterConfig, FilterPath, QpAnswer, SafetyFilter, Solver,
};
use rand::RngExt;

/// Agreement of two claimed optima, as a fraction of the box width.
const AGREE_TOL: f64 = 1e-9;

/// What the test tallies itself, step by step, to check the filter's record.
#[derive(Default)]
struct Tally {
    qp_states: usize,
    unpolished: u64,
    max_polished: f64,
    max_unpolished: f64,
    /// Largest distance of the cross-check filter's exact answer (a separate
    /// `Solver::Exact` filter) from the oracle on the unpolished QPs.
    exact_vs_oracle_unpolished: f64,
}

/// Runs `Solver::CrossCheck` filters (and, alongside, `Solver::Exact` ones for
/// the independent tally) on random states, as tests/agreement.rs draws them.
fn run(target: usize, seed: u64) -> (CrossCheck, Tally) {
    let mut r = rng(seed);
    let (bounds_list, cfgs) = (test_bounds(), test_configs());
    let mut filters: Vec<(SafetyFilter, SafetyFilter)> = bounds_list
        .iter()
        .flat_map(|b| {
            cfgs.iter().map(|c| {
                (
                    SafetyFilter::new(*b, c.with_solver(Solver::CrossCheck)).unwrap(),
                    SafetyFilter::new(*b, c.with_solver(Solver::Exact)).unwrap(),
                )
            })
        })
        .collect();
    let n = filters.len();
    let mut t = Tally::default();
    let mut tries = 0usize;
    while t.qp_states < target {
        tries += 1;
        assert!(tries < 20 * target, "too few QP-path states");
        let Some((s, gains, un)) = random_filter_input(&mut r) else {
            continue;
        };
        let (fc, fe) = &mut filters[tries % n];
        let Ok(c) = fc.filter_nominal(&s, &gains, un) else {
            continue;
        };
        let e = fe.filter_nominal(&s, &gains, un).unwrap();
        if matches!(c.path, FilterPath::Qp(_)) != matches!(e.path, FilterPath::Qp(_)) {
            let data = fc.qp_data(&s, &gains, un).unwrap();
            println!(
                "path mismatch: disagreement {:.3e} of the box; clarabel {:?} {:?} exact {:?} \
                 {:?} data {data:?}",
                box_disagreement(&data, c.u, e.u),
                c.path,
                c.u,
                e.path,
                e.u
            );
        }
        if !matches!(c.path, FilterPath::Qp(QpAnswer::Clarabel(_)))
            || e.path != FilterPath::Qp(QpAnswer::Exact)
        {
            continue;
        }
        t.qp_states += 1;
        let data = fc.qp_data(&s, &gains, un).unwrap();
        let d = box_disagreement(&data, c.u, e.u);
        if fc.last_qp().polished {
            t.max_polished = t.max_polished.max(d);
        } else {
            t.unpolished += 1;
            t.max_unpolished = t.max_unpolished.max(d);
            let o = oracle_qp(&data, fc.config());
            let eo = box_disagreement(&data, e.u, [o[0], o[1], o[2]]);
            t.exact_vs_oracle_unpolished = t.exact_vs_oracle_unpolished.max(eo);
            println!(
                "unpolished: disagreement {d:.3e} of the box, exact vs oracle {eo:.3e}; \
                 clarabel {:?} exact {:?} oracle {o:?} data {data:?}",
                c.u, e.u
            );
        }
    }
    let total = filters.iter().fold(CrossCheck::default(), |a, (f, _)| {
        let x = f.cross_check();
        CrossCheck {
            qps: a.qps + x.qps,
            max_disagreement: a.max_disagreement.max(x.max_disagreement),
            max_disagreement_polished: a.max_disagreement_polished.max(x.max_disagreement_polished),
            unpolished: a.unpolished + x.unpolished,
            max_disagreement_unpolished: a
                .max_disagreement_unpolished
                .max(x.max_disagreement_unpolished),
            path_mismatches: a.path_mismatches + x.path_mismatches,
        }
    });
    (total, t)
}

#[test]
fn polished_cross_check_agrees_and_unpolished_is_counted_apart() {
    let (x, t) = run(100_000, 20_261_217);
    println!(
        "cross-check: {} QPs recorded ({} QP-path states), max disagreement {:.3e}; polished max \
         {:.3e}; {} unpolished, max {:.3e} (exact vs oracle there {:.3e}); {} path mismatches",
        x.qps,
        t.qp_states,
        x.max_disagreement,
        x.max_disagreement_polished,
        x.unpolished,
        x.max_disagreement_unpolished,
        t.exact_vs_oracle_unpolished,
        x.path_mismatches
    );
    assert!(x.qps >= t.qp_states as u64);
    assert!(
        x.max_disagreement_polished <= AGREE_TOL,
        "polished disagreement {:e}",
        x.max_disagreement_polished
    );
    // The filter's record is the one the test tallies (the filter's own exact
    // solver may differ from the separate one in the last bits: warm starts).
    assert!(t.max_polished <= AGREE_TOL, "tally {:e}", t.max_polished);
    assert!(x.unpolished >= t.unpolished);
    assert!(x.max_disagreement_unpolished >= t.max_unpolished - AGREE_TOL);
    assert!(x.max_disagreement >= x.max_disagreement_unpolished);
    assert!(x.max_disagreement >= x.max_disagreement_polished);
    // Companion (not vacuous): the sample has unpolished QPs, the bucket
    // counts them, and there the exact answer is the oracle's.
    assert!(t.unpolished > 0, "no unpolished QP in the sample");
    assert!(
        t.exact_vs_oracle_unpolished <= AGREE_TOL,
        "exact vs oracle on unpolished QPs {:e}",
        t.exact_vs_oracle_unpolished
    );
}

/// Companion: the measure sees an answer moved by 1e-7 of the box and a NaN.
#[test]
fn box_disagreement_detects_a_perturbed_answer_and_nan() {
    let mut r = rng(5);
    let cfg = FilterConfig::DEFAULT.with_solver(Solver::CrossCheck);
    let mut f = SafetyFilter::new(Bounds::DEFAULT, cfg).unwrap();
    let mut seen = 0;
    while seen < 200 {
        let s = random_state(&mut r);
        let un = [
            r.random_range(-3.0..=3.0),
            r.random_range(-3.0..=3.0),
            r.random_range(-3.0..=3.0),
        ];
        let Ok(c) = f.filter_nominal(&s, &Gains::PAPER, un) else {
            continue;
        };
        if !matches!(c.path, FilterPath::Qp(_)) {
            continue;
        }
        seen += 1;
        let data = f.qp_data(&s, &Gains::PAPER, un).unwrap();
        assert_eq!(box_disagreement(&data, c.u, c.u), 0.0);
        for i in 0..3 {
            let mut v = c.u;
            v[i] += 1e-7 * (data.hi[i] - data.lo[i]);
            assert!(box_disagreement(&data, c.u, v) > AGREE_TOL);
            v[i] = f64::NAN;
            assert_eq!(box_disagreement(&data, c.u, v), f64::INFINITY);
        }
    }
    assert!(f.cross_check().qps >= 200);
}
