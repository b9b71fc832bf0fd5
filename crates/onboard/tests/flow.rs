//! The exact flow under a held input (`nh3d_onboard::flow`) against a
//! tight-tolerance integration of the open-loop field (nh3d-sim DOP853 at
//! `rtol = 1e-13`) on random states and inputs, the special rates
//! (`q = 0`, `r~ = 0`, `q = +-r~`, tiny rates) and near-singular `zeta`
//! included; the companion shows that a wrong flow (one sign flipped) fails
//! the same comparison.

use nh3d_generated::{open_loop_field, LawError, Spherical};
use nh3d_onboard::{held_flow, HeldFlow};
use nh3d_sim::{fallible, solve, Grid, Method, Options};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The reference: the spherical open-loop field integrated by DOP853, the
/// state at every `dt` up to `t_end`; `None` if a step leaves D.
fn reference(s: &Spherical, u: [f64; 3], t_end: f64, dt: f64) -> Option<Vec<(f64, [f64; 5])>> {
    let field = fallible(|_t, x: &[f64; 5]| open_loop_field(&Spherical::from_array(*x), u));
    let opts = Options {
        rtol: 1e-13,
        atol: 1e-15,
        method: Method::Dop853,
        max_steps: 2_000_000,
        ..Options::default()
    };
    let grid = Grid::new(0.0, t_end, dt).ok()?;
    solve(field, s.to_array(), grid, &opts, &mut [])
        .ok()
        .map(|sol| sol.samples)
}

/// Largest component error, each relative to `1 + |reference|` (angles in
/// radians, the range in metres).
fn error(a: &Spherical, b: &[f64; 5]) -> f64 {
    a.to_array()
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / (1.0 + y.abs()))
        .fold(0.0, f64::max)
}

/// Random rate with the special cases drawn often: 0, tiny, or the other rate
/// with either sign (`q = +-r~`).
fn rates(r: &mut ChaCha8Rng) -> (f64, f64) {
    let draw = |r: &mut ChaCha8Rng| match r.random_range(0..4) {
        0 => 0.0,
        1 => r.random_range(-1.0..=1.0) * 10f64.powf(r.random_range(-15.0..=-6.0)),
        _ => r.random_range(-5.0..=5.0),
    };
    let q = draw(r);
    let rt = match r.random_range(0..5) {
        0 => q,
        1 => -q,
        _ => draw(r),
    };
    (q, rt)
}

fn state(r: &mut ChaCha8Rng) -> Spherical {
    let zeta = match r.random_range(0..4) {
        // Near the singular set: tan zeta = +-10, 100, 1000, 1e4.
        0 => {
            let t = [10.0, 100.0, 1000.0, 1e4][r.random_range(0..4)];
            f64::atan(t) * if r.random_bool(0.5) { 1.0 } else { -1.0 }
        }
        _ => r.random_range(-1.5..=1.5),
    };
    Spherical {
        rho: 10f64.powf(r.random_range(-1.0..=1.0)),
        // Unwound angles too: the flow continues the start's branch.
        delta: r.random_range(-20.0..=20.0),
        gamma: r.random_range(-20.0..=20.0),
        zeta,
        theta: r.random_range(-20.0..=20.0),
    }
}

/// What [`compare`] found.
struct Found {
    /// Largest error, `delta` and `gamma` compared on the reference's branch.
    worst: f64,
    /// Cases compared, and skipped (the reference left D).
    compared: usize,
    skipped: usize,
    /// Points where the flow's branch left the reference's, and the smallest
    /// `|reference delta change|` between two consecutive points at such a
    /// slip (a slip is correct only where the bearing swings by more than
    /// `pi` between two points: no point-wise branch rule can follow that).
    slips: usize,
    slip_swing_min: f64,
}

/// Over `cases` random (state, input, horizon) triples: `flow` against the
/// reference at 8 points of each horizon, each point's branch continuing
/// the previous one.
fn compare(cases: usize, seed: u64, flow: impl Fn(&HeldFlow, [f64; 3], f64) -> Points) -> Found {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut found = Found {
        worst: 0.0,
        compared: 0,
        skipped: 0,
        slips: 0,
        slip_swing_min: f64::INFINITY,
    };
    for _ in 0..cases {
        let s = state(&mut r);
        let (q, rt) = rates(&mut r);
        let v = r.random_range(-2.0..=2.0);
        let u = [v, q, rt];
        // A 1 ms hold (the certified rate) or a long one.
        let t_end = if r.random_bool(0.5) {
            1e-3
        } else {
            r.random_range(0.01..=1.0)
        };
        let Some(refs) = reference(&s, u, t_end, t_end / 8.0) else {
            found.skipped += 1;
            continue;
        };
        let f = HeldFlow::new(&s).expect("start in D");
        let points = flow(&f, u, t_end / 8.0);
        let (mut turns_prev, mut ref_delta_prev) = (0.0, s.delta);
        for ((t, x), y) in refs.iter().skip(1).zip(points) {
            let mut y = match y {
                Ok(y) => y,
                Err(e) => panic!("flow failed at {s:?}, u = {u:?}, t = {t}: {e}"),
            };
            let turns = ((x[1] - y.delta) / std::f64::consts::TAU).round();
            if turns != turns_prev {
                found.slips += 1;
                found.slip_swing_min = found.slip_swing_min.min((x[1] - ref_delta_prev).abs());
            }
            (turns_prev, ref_delta_prev) = (turns, x[1]);
            y.delta += std::f64::consts::TAU * turns;
            y.gamma += std::f64::consts::TAU * turns;
            let e = error(&y, x);
            if e > TOL && std::env::var("FLOW_DEBUG").is_ok() {
                println!("{s:?} u={u:?} t={t} flow={y:?} ref={x:?}");
            }
            found.worst = found.worst.max(e);
        }
        found.compared += 1;
    }
    found
}

/// The flow at `dt, 2 dt, ..., 8 dt`.
type Points = Vec<Result<Spherical, LawError>>;

/// [`HeldFlow::at_near`] at each point, its branch the previous point's.
fn by_at(f: &HeldFlow, u: [f64; 3], dt: f64) -> Points {
    let mut delta = f.start_delta();
    (1..=8)
        .map(|k| {
            let y = f.at_near(u, f64::from(k) * dt, delta);
            if let Ok(y) = &y {
                delta = y.delta;
            }
            y
        })
        .collect()
}

/// [`HeldFlow::path`]'s points (the hold check's recurrences).
fn by_path(f: &HeldFlow, u: [f64; 3], dt: f64) -> Points {
    let mut p = f.path(u, dt).expect("finite input");
    (0..8).map(|_| p.next()).collect()
}

/// Error bound of the comparison: DOP853 at `rtol = 1e-13` over up to 1 s,
/// the near-singular shells (tan zeta up to 1e4) included.
const TOL: f64 = 1e-9;

#[test]
fn exact_flow_matches_a_tight_integration() {
    for (name, flow) in [("at", by_at as fn(&_, _, _) -> _), ("path", by_path)] {
        let f = compare(4000, 12, flow);
        println!(
        "{name}: flow vs DOP853: {} cases ({} skipped: the reference left D), max error {:.3e}; \
         {} branch slips, each where the bearing swung by >= {:.3} rad between two points",
        f.compared, f.skipped, f.worst, f.slips, f.slip_swing_min
    );
        assert!(
            f.compared >= 3600,
            "{} compared, {} skipped",
            f.compared,
            f.skipped
        );
        assert!(f.worst <= TOL, "{name}: max error {:e}", f.worst);
        assert!(f.slips == 0 || f.slip_swing_min > std::f64::consts::PI - 1e-6);
    }
}

#[test]
fn exact_flow_matches_at_the_special_rates() {
    // q = 0, r~ = 0, q = +-r~, both zero, tiny: each on its own, 1 ms and 0.5 s.
    let s = Spherical {
        rho: 0.7,
        delta: 2.5,
        gamma: -1.0,
        zeta: f64::atan(1000.0),
        theta: 0.3,
    };
    for (q, rt) in [
        (0.0, 0.0),
        (0.0, 1.3),
        (1.3, 0.0),
        (1.3, 1.3),
        (1.3, -1.3),
        (1e-12, -3e-13),
        (1e-300, 1e-300),
    ] {
        for t_end in [1e-3, 0.5] {
            let u = [0.4, q, rt];
            let refs = reference(&s, u, t_end, t_end / 8.0).expect("reference");
            let f = HeldFlow::new(&s).unwrap();
            for points in [by_at(&f, u, t_end / 8.0), by_path(&f, u, t_end / 8.0)] {
                for ((t, x), y) in refs.iter().skip(1).zip(points) {
                    let e = error(&y.unwrap(), x);
                    assert!(e <= TOL, "q = {q}, r~ = {rt}, t = {t}: error {e:e}");
                }
            }
        }
    }
}

#[test]
fn a_wrong_flow_is_caught() {
    // The yaw rate's sign flipped (psi' = -r~): the same comparison fails.
    let f = compare(200, 13, |f, u, dt| by_at(f, [u[0], u[1], -u[2]], dt));
    assert!(f.compared > 100);
    assert!(
        f.worst > 1e3 * TOL,
        "a flipped yaw rate went unseen: {:e}",
        f.worst
    );
    // And the pitch rate's, on the path's points.
    let f = compare(200, 14, |f, u, dt| by_path(f, [u[0], -u[1], u[2]], dt));
    assert!(
        f.worst > 1e3 * TOL,
        "a flipped pitch rate went unseen: {:e}",
        f.worst
    );
}

#[test]
fn the_flow_continues_the_start_branch() {
    // An unwound start (delta, gamma, theta far from [-pi, pi]) stays unwound.
    let s = Spherical {
        rho: 2.0,
        delta: 40.0,
        gamma: -33.0,
        zeta: 0.4,
        theta: 25.0,
    };
    let y = held_flow(&s, [0.5, 0.1, -0.2], 1e-3).unwrap();
    assert!((y.delta - 40.0).abs() < 1e-2, "{y:?}");
    assert!((y.gamma + 33.0).abs() < 1e-2, "{y:?}");
    assert!((y.theta - 25.0001).abs() < 1e-12, "{y:?}");
    // Zero time is the start itself (to rounding).
    let z = held_flow(&s, [0.5, 0.1, -0.2], 0.0).unwrap();
    assert!(error(&z, &s.to_array()) < 1e-14, "{z:?}");
}

#[test]
fn bad_input_is_a_typed_error() {
    let s = Spherical {
        rho: 1.0,
        delta: 0.0,
        gamma: 0.0,
        zeta: 0.2,
        theta: 0.0,
    };
    let nf = |field| Err(LawError::NonFinite { field });
    assert_eq!(held_flow(&s, [f64::NAN, 0.0, 0.0], 1.0), nf("v"));
    assert_eq!(held_flow(&s, [0.0, f64::INFINITY, 0.0], 1.0), nf("q"));
    assert_eq!(held_flow(&s, [0.0, 0.0, f64::NAN], 1.0), nf("r_tilde"));
    assert_eq!(held_flow(&s, [0.0, 0.0, 0.0], f64::NAN), nf("t"));
    let f = HeldFlow::new(&s).unwrap();
    assert_eq!(f.at_near([0.0; 3], 1.0, f64::NAN), nf("delta_ref"));
    assert!(matches!(
        f.path([0.0; 3], f64::INFINITY),
        Err(LawError::NonFinite { field: "dt" })
    ));
    assert!(matches!(
        f.path([0.0, f64::NAN, 0.0], 1.0),
        Err(LawError::NonFinite { field: "q" })
    ));
    let outside = Spherical { zeta: 2.0, ..s };
    assert!(matches!(
        HeldFlow::new(&outside),
        Err(LawError::OutsideDomain { .. })
    ));
    // Driving level from (-1, 0, 1) for 1 m along +x: onto the vertical
    // axis above the target; typed, not NaN.
    let above = Spherical {
        rho: std::f64::consts::SQRT_2,
        delta: 0.0,
        gamma: 0.0,
        zeta: std::f64::consts::FRAC_PI_4,
        theta: 0.0,
    };
    assert!(matches!(
        held_flow(&above, [1.0, 0.0, 0.0], 1.0),
        Err(LawError::OnSingularAxis { .. })
    ));
}
