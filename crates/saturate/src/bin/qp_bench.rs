//! Median per-step time of the QP path and of the passthrough path of
//! [`nh3d_saturate::SafetyFilter`]. Run with
//! `cargo run --release -p nh3d-saturate --bin qp_bench`.
//! Ends with `qp_step_us: X` and `passthrough_ns: Y`.

use nh3d_generated::{Gains, Spherical};
use nh3d_saturate::{Bounds, FilterConfig, Path, SafetyFilter};
use std::hint::black_box;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let g = Gains::PAPER;
    let mut f = SafetyFilter::new(Bounds::DEFAULT, FilterConfig::DEFAULT).expect("filter");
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
            if matches!(o.path, Path::Qp(_)) && qp_states.len() < 200 {
                qp_states.push(s);
            }
        }
        let cfg = FilterConfig::new(0.0, 1e-3, [1.0; 3], 100.0, 50).expect("cfg");
        let mut fp = SafetyFilter::new(Bounds::new(-1e3, 1e3, 1e3, 1e3, None).expect("b"), cfg)
            .expect("filter");
        if let Ok(o) = fp.filter(&small, &g) {
            if o.path == Path::Passthrough && pass.len() < 50 {
                pass.push(small);
            }
        }
        assert!(k < 1_000_000, "could not collect states");
    }
    let mut qp_times = Vec::new();
    for _ in 0..5 {
        for s in &qp_states {
            let t0 = Instant::now();
            let o = f.filter(black_box(s), &g);
            qp_times.push(t0.elapsed().as_secs_f64());
            black_box(o.ok());
        }
    }
    let cfg = FilterConfig::new(0.0, 1e-3, [1.0; 3], 100.0, 50).expect("cfg");
    let mut fp =
        SafetyFilter::new(Bounds::new(-1e3, 1e3, 1e3, 1e3, None).expect("b"), cfg).expect("filter");
    let mut pass_times = Vec::new();
    const REP: u32 = 1000;
    for _ in 0..20 {
        for s in &pass {
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(fp.filter(black_box(s), &g).ok());
            }
            pass_times.push(t0.elapsed().as_secs_f64() / f64::from(REP));
        }
    }
    // The filter's own cost on the passthrough path, the nominal input being
    // given (the vehicle computes it anyway): input row + V + admissibility.
    let noms: Vec<[f64; 3]> = pass
        .iter()
        .map(|s| {
            let n = nh3d_generated::law(s, &g).expect("law");
            [n.v, n.q, n.r_tilde]
        })
        .collect();
    let mut overhead_times = Vec::new();
    for _ in 0..20 {
        for (s, u) in pass.iter().zip(&noms) {
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(fp.filter_nominal(black_box(s), &g, black_box(*u)).ok());
            }
            overhead_times.push(t0.elapsed().as_secs_f64() / f64::from(REP));
        }
    }
    // The generated evaluations alone, for the breakdown.
    let mut terms_times = Vec::new();
    let mut fused_times = Vec::new();
    for _ in 0..20 {
        for s in &pass {
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(nh3d_generated::filter_terms(black_box(s), &g).ok());
            }
            terms_times.push(t0.elapsed().as_secs_f64() / f64::from(REP));
            let t0 = Instant::now();
            for _ in 0..REP {
                black_box(nh3d_generated::law_and_filter_terms(black_box(s), &g).ok());
            }
            fused_times.push(t0.elapsed().as_secs_f64() / f64::from(REP));
        }
    }
    assert_eq!(
        fp.qp_solves(),
        0,
        "passthrough states must not call the solver"
    );
    let overhead_ns = median(overhead_times) * 1e9;
    let qp_us = median(qp_times) * 1e6;
    let pass_ns = median(pass_times) * 1e9;
    println!(
        "states: {} QP-path, {} passthrough (paper gains)",
        qp_states.len(),
        pass.len()
    );
    println!("median QP-path step (law + row + V + Clarabel, reused): {qp_us:.2} us");
    println!(
        "median passthrough step, paper law filtered (law + row + V + checks): {pass_ns:.1} ns"
    );
    println!(
        "median passthrough step, nominal input given (row + V + checks): {overhead_ns:.1} ns"
    );
    println!(
        "of which generated: law_and_filter_terms {:.1} ns, filter_terms {:.1} ns",
        median(fused_times) * 1e9,
        median(terms_times) * 1e9
    );
    println!("qp_step_us: {qp_us:.2}");
    println!("passthrough_ns: {pass_ns:.1}");
}
