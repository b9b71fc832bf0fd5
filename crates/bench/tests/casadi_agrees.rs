//! The CasADi C law agrees with the generated law (and its work sizes are
//! those the FFI wrapper assumes).

use nh3d_bench::{
    casadi_law, casadi_work_sizes, generated_law, random_states, reference_law, PAPER_GAINS,
};

fn norm(x: [f64; 3]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

fn rel_err(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    norm(d) / norm(b).max(f64::MIN_POSITIVE)
}

#[test]
fn casadi_work_sizes_match_header() {
    // nh3d_casadi_law_SZ_ARG/RES/IW/W = 2, 3, 0, 0.
    assert_eq!(casadi_work_sizes(), [2, 3, 0, 0]);
}

#[test]
fn casadi_agrees_with_generated() {
    let mut gains_sets = vec![PAPER_GAINS];
    gains_sets.push([1.3, 0.2, 2.0, 0.7, 3.0]);
    let mut worst = 0.0f64;
    for (i, gains) in gains_sets.iter().enumerate() {
        for s in random_states(300, 17 + i as u64) {
            let g = generated_law(s, *gains);
            let c = casadi_law(s, *gains);
            assert!(
                g.iter().all(|v| v.is_finite()),
                "generated not finite at {s:?}"
            );
            let e = rel_err(c, g);
            worst = worst.max(e);
            assert!(
                e <= 1e-12,
                "state {s:?} gains {gains:?}: casadi {c:?} generated {g:?} rel {e:e}"
            );
        }
    }
    eprintln!("worst normwise relative difference casadi vs generated: {worst:e}");
}

#[test]
fn reference_agrees_with_generated() {
    for s in random_states(300, 99) {
        let g = generated_law(s, PAPER_GAINS);
        let r = reference_law(s, PAPER_GAINS);
        let e = rel_err(r, g);
        assert!(
            e <= 1e-12,
            "state {s:?}: reference {r:?} generated {g:?} rel {e:e}"
        );
    }
}

#[test]
fn benchmark_states_are_in_d() {
    use core::f64::consts::PI;
    for s in random_states(nh3d_bench::N_STATES, nh3d_bench::SEED) {
        let [rho, delta, gamma, zeta, theta] = s;
        assert!(rho > 0.0 && rho <= 10.0);
        assert!(delta.abs() < PI && gamma.abs() < PI && theta.abs() < PI);
        assert!(zeta.abs() < 1.4);
        assert!(generated_law(s, PAPER_GAINS).iter().all(|v| v.is_finite()));
    }
}
