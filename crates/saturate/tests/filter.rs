//! Behaviour: passthrough is bit-exact and skips the solver, every output is
//! within the bounds with the hard decrease, forced fallback, typed errors.

mod common;

use common::*;
use nh3d_generated::{Gains, Spherical};
use nh3d_saturate::*;

#[test]
fn passthrough_is_exact_and_skips_solver() {
    // The hard row asks for kappa d*, and d* grows with the box: a small
    // kappa is needed for the nominal law to pass (README, "Finding 2").
    let b = Bounds::new(-10.0, 10.0, 10.0, 10.0, None).unwrap();
    let cfg = FilterConfig::new(0.0, 1e-3, [1.0; 3], 100.0, 50).unwrap();
    let mut f = SafetyFilter::new(b, cfg).unwrap();
    let s = Spherical {
        rho: 1.0,
        delta: 0.3,
        gamma: -0.2,
        zeta: 0.4,
        theta: 0.1,
    };
    let n = nh3d_generated::law(&s, &Gains::PAPER).unwrap();
    let out = f.filter(&s, &Gains::PAPER).unwrap();
    assert_eq!(out.path, FilterPath::Passthrough);
    assert_eq!(
        out.u.map(f64::to_bits),
        [n.v, n.q, n.r_tilde].map(f64::to_bits)
    );
    assert_eq!(f.qp_solves(), 0);
}

#[test]
fn every_output_in_bounds_with_hard_decrease() {
    let mut r = rng(5);
    let mut f = SafetyFilter::new(Bounds::DEFAULT, FilterConfig::DEFAULT).unwrap();
    // Clarabel with one iteration: the fallback path (the exact solver has
    // no iteration limit).
    let forced = FilterConfig::new(0.1, 0.5, [1.0; 3], 100.0, 1)
        .unwrap()
        .with_solver(Solver::Clarabel);
    let mut g = SafetyFilter::new(Bounds::DEFAULT, forced).unwrap();
    let mut n_fb = 0;
    for _ in 0..5_000 {
        let s = random_state(&mut r);
        for filt in [&mut f, &mut g] {
            let Ok(out) = filt.filter(&s, &Gains::PAPER) else {
                continue;
            };
            let (lo, hi) = Bounds::DEFAULT.input_box(s.theta);
            assert!((0..3).all(|i| out.u[i] >= lo[i] && out.u[i] <= hi[i]));
            assert!((out.u[2] * s.theta.cos()).abs() <= 1.0 + 1e-12);
            assert!(out.a_dot_u < 0.0, "V must strictly decrease: {out:?}");
            assert!(out.a_dot_u <= -0.5 * (1.0 - HARD_REL_TOL) * out.d_star);
            if matches!(out.path, FilterPath::Fallback(FallbackReason::Status(_))) {
                n_fb += 1;
            }
        }
    }
    assert!(n_fb > 0, "max_iter = 1 must force the fallback path");
}

#[test]
fn typed_errors() {
    assert!(matches!(
        Bounds::new(1.0, 0.5, 1.0, 1.0, None),
        Err(BoundsError::Inverted { .. })
    ));
    assert!(matches!(
        Bounds::new(0.0, 1.0, 0.0, 1.0, None),
        Err(BoundsError::NonPositive { field: "q_max", .. })
    ));
    assert!(matches!(
        Bounds::new(0.0, 1.0, 1.0, 1.0, Some(-1.0)),
        Err(BoundsError::NonPositive {
            field: "r_tilde_max",
            ..
        })
    ));
    assert!(matches!(
        Bounds::new(0.0, f64::NAN, 1.0, 1.0, None),
        Err(BoundsError::NonFinite { field: "v_max" })
    ));
    assert!(matches!(
        Bounds::new(0.0, 0.0, 1.0, 1.0, None),
        Err(BoundsError::NonPositive { field: "v_max", .. })
    ));
    assert!(FilterConfig::new(0.1, 1.0, [1.0; 3], 1.0, 10).is_err());
    assert!(FilterConfig::new(-0.1, 0.5, [1.0; 3], 1.0, 10).is_err());
    assert!(FilterConfig::new(0.1, 0.5, [1.0, 0.0, 1.0], 1.0, 10).is_err());
    let mut f = SafetyFilter::new(Bounds::DEFAULT, FilterConfig::DEFAULT).unwrap();
    let s0 = Spherical {
        rho: 0.0,
        delta: 0.3,
        gamma: 0.1,
        zeta: 0.2,
        theta: 0.0,
    };
    assert!(matches!(
        f.filter(&s0, &Gains::PAPER),
        Err(FilterError::Law(_))
    ));
    let s = Spherical { rho: 1.0, ..s0 };
    assert_eq!(
        f.filter_nominal(&s, &Gains::PAPER, [f64::NAN, 0.0, 0.0]),
        Err(FilterError::NonFiniteNominal)
    );
}

/// The polish step on a hand-made problem: minimiser of 1/2 |x|^2 - 2 x_0 with
/// `x_0 <= 1` is `[1, 0, 0, 0]`, whatever the starting guess.
fn toy_qp(h7: f64) -> nh3d_saturate::ScaledQp {
    nh3d_saturate::ScaledQp {
        p: [1.0; 4],
        q: [-2.0, 0.0, 0.0, 0.0],
        g: [0.0; 3],
        // Box |x_i| <= 1; soft row -sigma <= 0; hard row 0 <= h7.
        h: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, h7],
    }
}

#[test]
fn polish_finds_the_optimum_from_any_guess() {
    let qp = toy_qp(0.0);
    let exact = [1.0, 0.0, 0.0, 0.0];
    let mut wrong = [false; 8];
    wrong[1] = true; // x_0 at its lower bound: wrong, must be corrected
    for guess in [[false; 8], wrong] {
        let x = qp.polish(&guess).expect("polish");
        for i in 0..4 {
            assert!(
                approx::abs_diff_eq!(x[i], exact[i], epsilon = 1e-15),
                "{x:?}"
            );
        }
    }
}

#[test]
fn polish_cuts_a_degenerate_guess_and_refuses_what_it_cannot_certify() {
    // Five active rows, one of them the zero row 0 <= 0 (dependent): cut to a
    // regular subset of four, then corrected to the optimum; the row left out
    // holds there.
    let x = toy_qp(0.0)
        .polish(&[true, false, true, false, true, false, true, true])
        .expect("polish from a degenerate guess");
    let exact = [1.0, 0.0, 0.0, 0.0];
    for i in 0..4 {
        assert!(
            approx::abs_diff_eq!(x[i], exact[i], epsilon = 1e-15),
            "{x:?}"
        );
    }
    // Infeasible (0 <= -1): no point passes the KKT test, whatever the guess.
    assert_eq!(toy_qp(-1.0).polish(&[false; 8]), None);
    assert_eq!(toy_qp(-1.0).polish(&[true; 8]), None);
}

#[test]
fn range_rate_caps_the_speed_near_the_target() {
    let cfg = FilterConfig::DEFAULT.with_range_rate(Some(10.0)).unwrap();
    let mut f = SafetyFilter::new(Bounds::DEFAULT, cfg).unwrap();
    let mut r = rng(11);
    let mut capped = 0;
    for _ in 0..2000 {
        let s = random_state(&mut r);
        let Ok(out) = f.filter(&s, &Gains::PAPER) else {
            continue;
        };
        let e = f.effective_bounds(s.rho);
        assert!(e.v_max() <= 10.0 * s.rho && e.v_max() <= 1.0 && e.v_max() > 0.0);
        assert!(out.u[0] <= e.v_max(), "v = {} > {}", out.u[0], e.v_max());
        assert!(out.a_dot_u <= -0.5 * (1.0 - 1e-6) * out.d_star);
        if 10.0 * s.rho < 1.0 {
            capped += 1;
        }
    }
    assert!(capped > 100, "too few states where the cap binds: {capped}");
    assert_eq!(
        FilterConfig::DEFAULT.with_range_rate(Some(0.0)),
        Err(ConfigError::RangeRate(0.0))
    );
    assert_eq!(
        FilterConfig::DEFAULT
            .with_range_rate(Some(f64::INFINITY))
            .map(|c| c.range_rate()),
        Err(ConfigError::RangeRate(f64::INFINITY))
    );
}

/// Two QPs of the oracle run (tests/oracle.rs) at degenerate vertices: the
/// interior-point guess, corrected by adding the violated hard row, became a
/// dependent set, and the polish used to cycle and give up. Now the row with
/// the most negative multiplier leaves as the dependent row comes in; the
/// answer is the unique optimum, the same from the empty guess.
#[test]
fn polish_leaves_a_degenerate_vertex_instead_of_cycling() {
    let cases = degenerate_cases();
    let guesses = [
        [false, true, false, false, false, true, false, true],
        [false, true, false, false, false, false, false, true],
    ];
    for (qp, guess) in cases.iter().zip(guesses) {
        let x = qp.polish(&guess).expect("polish at a degenerate vertex");
        let y = qp.polish(&[false; 8]).expect("polish from the empty guess");
        for i in 0..4 {
            assert!(
                approx::abs_diff_eq!(x[i], y[i], epsilon = 1e-12),
                "{x:?} vs {y:?}"
            );
        }
        for i in 0..8 {
            let r = qp.row(i);
            let gx: f64 = (0..4).map(|l| r[l] * x[l]).sum();
            assert!(gx <= qp.h[i] + 1e-12, "row {i}: {gx} > {}", qp.h[i]);
        }
    }
}

/// `resolve_last_qp` (the benchmark's Clarabel-alone figure) solves the QP
/// the last step loaded: the same status, the same iteration count, one more
/// solve counted.
#[test]
fn resolve_last_qp_repeats_the_last_solve() {
    let cfg = FilterConfig::DEFAULT.with_solver(Solver::Clarabel);
    let mut f = SafetyFilter::new(Bounds::DEFAULT, cfg).unwrap();
    let s = Spherical {
        rho: 1.0,
        delta: 0.3,
        gamma: -0.2,
        zeta: 1.47,
        theta: 0.1,
    };
    let out = f.filter(&s, &Gains::PAPER).unwrap();
    let FilterPath::Qp(QpAnswer::Clarabel(status)) = out.path else {
        panic!("expected the QP path, got {:?}", out.path)
    };
    let (n, it) = (f.qp_solves(), f.last_qp().iterations);
    assert_eq!(f.resolve_last_qp(), (status, it));
    assert_eq!(f.qp_solves(), n + 1);
}

/// The exact solver of nh3d-onboard at the same two degenerate vertices: from
/// the interior-point guesses, from the empty set and from every warm start
/// it returns the polished optimum.
#[test]
fn exact_solver_at_the_degenerate_vertices() {
    for qp in degenerate_cases() {
        let y = qp.polish(&[false; 8]).expect("polish");
        for m in 0u8..=255 {
            let s = qp.solve(ActiveSet(m)).expect("exact optimum");
            for i in 0..4 {
                assert!(
                    (s.x[i] - y[i]).abs() <= 1e-12,
                    "warm {m:#b}: {:?} vs {y:?}",
                    s.x
                );
            }
        }
    }
}

/// The two oracle QPs at degenerate vertices.
fn degenerate_cases() -> [ScaledQp; 2] {
    [
        nh3d_saturate::ScaledQp {
            p: [0.01, 0.01, 0.01, 1.0],
            q: [
                0.00047490186749760355,
                0.0029439227039526994,
                0.011653186669349353,
                0.0,
            ],
            g: [
                -0.9999999969778149,
                2.920961689275249e-9,
                9.991427592902906e-11,
            ],
            h: [
                1.0,
                -0.0,
                1.0,
                1.0,
                1.0131028939362543,
                1.0131028939362543,
                -3.2096583003901976e-5,
                -8.024145750975493e-5,
            ],
        },
        nh3d_saturate::ScaledQp {
            p: [0.01, 0.01, 0.01, 1.0],
            q: [
                0.02604010670371258,
                0.009654287682453728,
                -0.0012622811305751601,
                0.0,
            ],
            g: [
                -0.999999999833968,
                -1.631557630716316e-10,
                2.6010147541098844e-12,
            ],
            h: [
                1.0,
                -0.0,
                1.0,
                1.0,
                1.1057837005491382,
                1.1057837005491382,
                -7.2140696404089594e-6,
                -1.8035174101022396e-5,
            ],
        },
    ]
}
