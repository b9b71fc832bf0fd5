//! Median per-step time of the QP path and of the passthrough path of
//! [`nh3d_saturate::SafetyFilter`]. Run with
//! `cargo run --release -p nh3d-saturate --bin qp_bench`.
//! Ends with `qp_step_us: X`, `passthrough_ns: Y`, `exact_vs_clarabel: R1`
//! and `sampled_step_vs_law: R2`.
//!
//! `R1` is the exact solver's solve (nh3d-onboard, `ScaledQp::solve`) over
//! Clarabel's solve of the same QPs (medians; the exact solve is timed both
//! cold and warm-started from the previous, unrelated state's active set, and
//! the slower of the two is used). `R2` is the whole certified sampled step
//! (the configuration nh3d-certify flies at 1 kHz, exact solver, hold check
//! included) over the generated law alone on the same states; computed on the
//! QP-path states and on the certified passthrough states, the larger used.
//!
//! The same step with the hold check's earlier RK4 prediction
//! (`HoldPrediction::Rk4`) is timed in the same rounds and printed beside it
//! (`sampled_step_vs_law_rk4`), and the hold check alone with both
//! predictions on the certified answers of the QP-path states.
//!
//! `X` is a QP-path step of `SafetyFilter::filter` (the paper law, `V`, the
//! row, Clarabel and the polish). `Y` is the passthrough path proper: the
//! filter given the nominal input (`filter_nominal`: `V`, the row and
//! `cos theta` from one generated call, the box, `d*` and the admissibility
//! checks, `u_nom` returned unchanged). The step that also evaluates the
//! law in the same generated call (`filter`) is printed above it.

use nh3d_generated::{Gains, Spherical};
use nh3d_onboard::hold::{hold_check_with, HoldPrediction};
use nh3d_saturate::{ActiveSet, Bounds, FilterConfig, FilterPath, SafetyFilter, Solver};
use std::hint::black_box;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let g = Gains::PAPER;
    let mut f = SafetyFilter::new(
        Bounds::DEFAULT,
        FilterConfig::DEFAULT.with_solver(Solver::Clarabel),
    )
    .expect("filter");
    // A deterministic set of states: QP-path states and passthrough states.
    let mut qp_states = Vec::new();
    let mut pass = Vec::new();
    let mut k = 0u64;
    while qp_states.len() < 200 || pass.len() < 50 {
        k += 1;
        let h = |m: u64| ((k.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> m) & 0xffff) as f64 / 65535.0;
        let s = Spherical {
            rho: 0.1 + 5.0 * h(3),
            delta: 6.0 * h(13) - 3.0,
            gamma: 6.0 * h(23) - 3.0,
            zeta: 2.4 * h(33) - 1.2,
            theta: 6.0 * h(43) - 3.0,
        };
        // Passthrough needs a nominal inside the box and meeting both decay rows.
        let small = Spherical {
            rho: 0.5 * s.rho,
            ..s
        };
        if let Ok(o) = f.filter(&s, &g) {
            if matches!(o.path, FilterPath::Qp(_)) && qp_states.len() < 200 {
                qp_states.push(s);
            }
        }
        let cfg = FilterConfig::new(0.0, 1e-3, [1.0; 3], 100.0, 50).expect("cfg");
        let mut fp = SafetyFilter::new(Bounds::new(-1e3, 1e3, 1e3, 1e3, None).expect("b"), cfg)
            .expect("filter");
        if let Ok(o) = fp.filter(&small, &g) {
            if o.path == FilterPath::Passthrough && pass.len() < 50 {
                pass.push(small);
            }
        }
        assert!(k < 1_000_000, "could not collect states");
    }
    let cfg = FilterConfig::new(0.0, 1e-3, [1.0; 3], 100.0, 50).expect("cfg");
    let mut fp =
        SafetyFilter::new(Bounds::new(-1e3, 1e3, 1e3, 1e3, None).expect("b"), cfg).expect("filter");
    // The configuration nh3d-certify flies at 1 kHz: hard level min(d*, 0.5 V),
    // range-rate cap 10 1/s, |r~| <= r_max, hold check over 1 ms.
    let certified = FilterConfig::DEFAULT
        .with_hard_beta(Some(0.5))
        .and_then(|c| c.with_range_rate(Some(10.0)))
        .and_then(|c| c.with_hold(Some(1e-3)))
        .expect("cfg");
    let certified_box = Bounds::new(0.0, 1.0, 1.0, 1.0, Some(1.0)).expect("b");
    let mut fc = SafetyFilter::new(certified_box, certified).expect("filter");
    // The same step with the earlier RK4 prediction of the hold.
    let mut fc_rk4 = SafetyFilter::new(
        certified_box,
        certified.with_hold_prediction(HoldPrediction::Rk4),
    )
    .expect("filter");
    // The filter's own cost on the passthrough path, the nominal input being
    // given (the vehicle computes it anyway): input row + V + admissibility.
    let noms: Vec<[f64; 3]> = pass
        .iter()
        .map(|s| {
            let n = nh3d_generated::law(s, &g).expect("law");
            [n.v, n.q, n.r_tilde]
        })
        .collect();
    const REP: u32 = 200;
    const ROUNDS: usize = 15;
    // Rounds interleave every measurement, so a slow period of the shared
    // machine hits all of them alike; each figure is the median over rounds
    // of the per-round median.
    let mut r_qp = Vec::new();
    let mut r_clarabel = Vec::new();
    let mut r_qp_cert = Vec::new();
    let mut r_pass = Vec::new();
    let mut r_nominal = Vec::new();
    let mut r_terms = Vec::new();
    let mut r_fused = Vec::new();
    let mut r_pass_cert = Vec::new();
    let (mut r_exact_cold, mut r_exact_warm) = (Vec::new(), Vec::new());
    let (mut r_law_qp, mut r_law_pass) = (Vec::new(), Vec::new());
    // The same QPs for the exact solver: the scaled problem of each QP state
    // and, as its warm start, the active set of the previous state's answer.
    let scaled: Vec<nh3d_saturate::ScaledQp> = qp_states
        .iter()
        .map(|s| {
            let n = nh3d_generated::law(s, &g).expect("law");
            let data = f.qp_data(s, &g, [n.v, n.q, n.r_tilde]).expect("data");
            data.scaled(f.config().onboard(), f.exact().scale())
                .expect("scaled QP")
                .qp
        })
        .collect();
    let mut warms = vec![ActiveSet::EMPTY];
    for qp in &scaled {
        warms.push(
            qp.solve(*warms.last().expect("warm"))
                .expect("exact")
                .active,
        );
    }
    // Passthrough states of the certified configuration (near the target,
    // where the nominal law passes): the hold check runs there too.
    let mut pass_cert = Vec::new();
    'scan: for scale in [0.3, 0.1, 0.03, 0.01, 0.003] {
        for s in qp_states.iter().chain(&pass) {
            let near = Spherical {
                rho: scale * s.rho,
                delta: scale * s.delta,
                gamma: scale * s.gamma,
                zeta: scale * s.zeta,
                theta: scale * s.theta,
            };
            if let Ok(o) = fc.filter(&near, &g) {
                if o.path == FilterPath::Passthrough {
                    pass_cert.push(near);
                    if pass_cert.len() == 50 {
                        break 'scan;
                    }
                }
            }
        }
    }
    // The hold check alone: on each QP-path state the certified filter's
    // answer at the sample instant and the box's steepest vertex.
    let onboard = fc.exact();
    let hold_inputs: Vec<(Spherical, [f64; 3], [f64; 3])> = qp_states
        .iter()
        .filter_map(|s| {
            let n = nh3d_generated::law(s, &g).ok()?;
            let data = onboard.qp_data(s, &g, [n.v, n.q, n.r_tilde]).ok()?;
            let mut cold = ActiveSet::EMPTY;
            let u = onboard.filter_instant(&data, &mut cold).u;
            let w = nh3d_onboard::box_steepest_vertex(data.a, data.lo, data.hi);
            Some((*s, u, w))
        })
        .collect();
    let period = certified.hold().expect("hold period");
    let same_action = hold_inputs
        .iter()
        .filter(|(s, u, w)| {
            hold_check_with(HoldPrediction::ExactFlow, s, &g, *u, *w, period).action
                == hold_check_with(HoldPrediction::Rk4, s, &g, *u, *w, period).action
        })
        .count();
    let (mut r_hold_flow, mut r_hold_rk4) = (Vec::new(), Vec::new());
    let (mut r_qp_rk4, mut r_pass_rk4) = (Vec::new(), Vec::new());
    let per_call = |t0: Instant, n: u32| t0.elapsed().as_secs_f64() / f64::from(n);
    for round in 0..ROUNDS {
        let (mut a, mut b, mut b4) = (Vec::new(), Vec::new(), Vec::new());
        for s in &qp_states {
            let t0 = Instant::now();
            black_box(f.filter(black_box(s), &g).ok());
            a.push(per_call(t0, 1));
            // Alternate which prediction goes first (the first one after
            // Clarabel pays its cache misses).
            let mut pair = [(&mut fc, &mut b), (&mut fc_rk4, &mut b4)];
            if round % 2 == 1 {
                pair.reverse();
            }
            for (filter, out) in pair {
                let t0 = Instant::now();
                black_box(filter.filter(black_box(s), &g).ok());
                out.push(per_call(t0, 1));
            }
        }
        r_qp.push(median(a));
        r_qp_rk4.push(median(b4));
        let (mut hf, mut hr) = (Vec::new(), Vec::new());
        for (s, u, w) in &hold_inputs {
            for (pred, out) in [
                (HoldPrediction::ExactFlow, &mut hf),
                (HoldPrediction::Rk4, &mut hr),
            ] {
                let t0 = Instant::now();
                for _ in 0..REP {
                    black_box(hold_check_with(
                        pred,
                        black_box(s),
                        &g,
                        black_box(*u),
                        *w,
                        period,
                    ));
                }
                out.push(per_call(t0, REP));
            }
        }
        r_hold_flow.push(median(hf));
        r_hold_rk4.push(median(hr));
        // Clarabel alone on the same QPs: load a state's data with one filter
        // step, then time a bare re-solve of it (no update, no polish, no law).
        let mut c = Vec::new();
        for s in &qp_states {
            black_box(f.filter(black_box(s), &g).ok());
            let t0 = Instant::now();
            black_box(f.resolve_last_qp());
            c.push(per_call(t0, 1));
        }
        r_clarabel.push(median(c));
        let (mut ec, mut ew) = (Vec::new(), Vec::new());
        for (qp, warm) in scaled.iter().zip(&warms) {
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(black_box(qp).solve(black_box(ActiveSet::EMPTY)).ok());
            }
            ec.push(per_call(t0, REP));
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(black_box(qp).solve(black_box(*warm)).ok());
            }
            ew.push(per_call(t0, REP));
        }
        r_exact_cold.push(median(ec));
        r_exact_warm.push(median(ew));
        let mut l = Vec::new();
        for s in &qp_states {
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(nh3d_generated::law(black_box(s), &g).ok());
            }
            l.push(per_call(t0, REP));
        }
        r_law_qp.push(median(l));
        r_qp_cert.push(median(b));
        let (mut p, mut n, mut t, mut u) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (s, un) in pass.iter().zip(&noms) {
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(fp.filter(black_box(s), &g).ok());
            }
            p.push(per_call(t0, REP));
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(fp.filter_nominal(black_box(s), &g, black_box(*un)).ok());
            }
            n.push(per_call(t0, REP));
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(nh3d_generated::filter_terms(black_box(s), &g).ok());
            }
            t.push(per_call(t0, REP));
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(nh3d_generated::law_and_filter_terms(black_box(s), &g).ok());
            }
            u.push(per_call(t0, REP));
        }
        r_pass.push(median(p));
        let (mut c, mut c4) = (Vec::new(), Vec::new());
        for s in &pass_cert {
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(fc.filter(black_box(s), &g).ok());
            }
            c.push(per_call(t0, REP));
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(fc_rk4.filter(black_box(s), &g).ok());
            }
            c4.push(per_call(t0, REP));
        }
        if !c.is_empty() {
            r_pass_cert.push(median(c));
            r_pass_rk4.push(median(c4));
            let mut l = Vec::new();
            for s in &pass_cert {
                let t0 = Instant::now();
                for _ in 0..REP {
                    black_box(nh3d_generated::law(black_box(s), &g).ok());
                }
                l.push(per_call(t0, REP));
            }
            r_law_pass.push(median(l));
        }
        r_nominal.push(median(n));
        r_terms.push(median(t));
        r_fused.push(median(u));
    }
    assert_eq!(
        fp.qp_solves(),
        0,
        "passthrough states must not call the solver"
    );
    let qp_us = median(r_qp) * 1e6;
    let with_law_ns = median(r_pass) * 1e9;
    let pass_ns = median(r_nominal) * 1e9;
    println!(
        "states: {} QP-path, {} passthrough (paper gains); {ROUNDS} interleaved rounds, medians",
        qp_states.len(),
        pass.len()
    );
    println!("median QP-path step (law + row + V + Clarabel + polish, reused): {qp_us:.2} us");
    let clarabel_us = median(r_clarabel) * 1e6;
    println!(
        "median Clarabel solve alone on the same QPs (data loaded, reused solver): {clarabel_us:.2} us; step / solve: {:.3}",
        qp_us / clarabel_us
    );
    println!(
        "median step of the certified configuration on the same states (exact solver, hold check included): {:.2} us",
        median(r_qp_cert.clone()) * 1e6
    );
    println!(
        "median passthrough step with the paper law in the same call (law + row + V + checks): {with_law_ns:.1} ns"
    );
    println!(
        "median passthrough step, nominal input given (row + V + checks; the filter's own cost): {pass_ns:.1} ns"
    );
    if !r_pass_cert.is_empty() {
        println!(
            "median passthrough step of the certified configuration ({} states; hold check included): {:.1} ns",
            pass_cert.len(),
            median(r_pass_cert.clone()) * 1e9
        );
    }
    println!(
        "of which generated: law_and_filter_terms {:.1} ns, filter_terms {:.1} ns",
        median(r_fused) * 1e9,
        median(r_terms) * 1e9
    );
    let cold_us = median(r_exact_cold) * 1e6;
    let warm_us = median(r_exact_warm) * 1e6;
    println!(
        "median exact solve (nh3d-onboard) on the same QPs: cold {:.1} ns, warm-started from the previous state's set {:.1} ns",
        cold_us * 1e3,
        warm_us * 1e3
    );
    let law_qp_us = median(r_law_qp) * 1e6;
    let step_qp_us = median(r_qp_cert.clone()) * 1e6;
    println!(
        "QP-path states: certified sampled step (exact, hold check) {step_qp_us:.3} us, generated law alone {law_qp_us:.3} us: x{:.2}",
        step_qp_us / law_qp_us
    );
    let step_qp_rk4_us = median(r_qp_rk4) * 1e6;
    println!(
        "QP-path states, hold predicted by RK4 (before): certified sampled step {step_qp_rk4_us:.3} us: x{:.2}",
        step_qp_rk4_us / law_qp_us
    );
    let mut step_vs_law = step_qp_us / law_qp_us;
    let mut step_vs_law_rk4 = step_qp_rk4_us / law_qp_us;
    if !r_law_pass.is_empty() {
        let law_pass_us = median(r_law_pass) * 1e6;
        let step_pass_us = median(r_pass_cert) * 1e6;
        let step_pass_rk4_us = median(r_pass_rk4) * 1e6;
        println!(
            "certified passthrough states: certified sampled step {step_pass_us:.3} us, generated law alone {law_pass_us:.3} us: x{:.2}",
            step_pass_us / law_pass_us
        );
        println!(
            "certified passthrough states, hold predicted by RK4 (before): certified sampled step {step_pass_rk4_us:.3} us: x{:.2}",
            step_pass_rk4_us / law_pass_us
        );
        step_vs_law = step_vs_law.max(step_pass_us / law_pass_us);
        step_vs_law_rk4 = step_vs_law_rk4.max(step_pass_rk4_us / law_pass_us);
    }
    let hold_flow_ns = median(r_hold_flow) * 1e9;
    let hold_rk4_ns = median(r_hold_rk4) * 1e9;
    println!(
        "median hold check alone ({} QP-path states' certified answers, 1 ms hold): exact flow {hold_flow_ns:.1} ns, RK4 {hold_rk4_ns:.1} ns: x{:.3}; same action on {same_action} of {}",
        hold_inputs.len(),
        hold_flow_ns / hold_rk4_ns,
        hold_inputs.len()
    );
    println!("qp_step_us: {qp_us:.2}");
    println!("passthrough_ns: {pass_ns:.1}");
    println!(
        "exact_vs_clarabel: {:.4}   (exact {:.3} us / Clarabel {clarabel_us:.2} us; goal <= 0.05)",
        cold_us.max(warm_us) / clarabel_us,
        cold_us.max(warm_us)
    );
    println!("sampled_step_vs_law_rk4: {step_vs_law_rk4:.2}   (the hold predicted by RK4, before)");
    println!("sampled_step_vs_law: {step_vs_law:.2}   (goal <= 3)");
}
