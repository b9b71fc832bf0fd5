//! The closed loop integrated by nh3d-sim on the generated field agrees with
//! committed golden trajectories (`tests/data/golden_traj_theta{1,2,3}.csv`,
//! scipy DOP853 at rtol 1e-12, atol 1e-14, cross-checked against Radau at
//! the same tolerances to <= 2.5e-12; the command that made them is the
//! first line of each file).
//!
//! Tolerance. nh3d-sim runs here at rtol 1e-10, atol 1e-12 and is sampled
//! through its 4th-order dense output. The states are O(1) (angles within a
//! few pi, rho <= 1) and the loop is exponentially stable, so local errors
//! are damped rather than amplified and the global error is a modest
//! multiple of rtol * |y| ~ 1e-10. Measured (x86_64, this commit): worst
//! state error over all samples, components and the three ICs 1.4e-10
//! (gamma of Theta_1), V 1.7e-10; the golden data itself is good to ~3e-12.
//! `TOL = 1e-8` leaves ~70x margin for platform libm differences (ulp-level
//! field differences, damped by the stable loop) and integrator changes at
//! the same tolerance, and is far below what a wrong loop produces: a 0.1 %
//! change of any single gain moves some sample by >= 1e-5 (checked below),
//! and a golden value moved by 10 TOL fails.

use std::path::PathBuf;

use nh3d_generated::{closed_loop_field, lyapunov, Gains, LawError, Spherical};
use nh3d_sim::{fallible, solve, Grid, Options};

/// Per-component max-abs tolerance on every sample (see the module doc).
const TOL: f64 = 1e-8;
/// Tolerance on V (V is 7.6 at t = 0 for Theta_1, so this is ~1e-9 relative).
const TOL_V: f64 = 1e-8;
const RTOL: f64 = 1e-10;
const ATOL: f64 = 1e-12;
const NAMES: [&str; 3] = ["theta1", "theta2", "theta3"];

struct Golden {
    /// `(t, [rho, delta, gamma, zeta, theta], V)` per row.
    rows: Vec<(f64, [f64; 5], f64)>,
}

fn load(name: &str) -> Golden {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data")
        .join(format!("golden_traj_{name}.csv"));
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let mut lines = text.lines();
    let first = lines.next().expect("non-empty golden file");
    assert!(
        first.starts_with("# made by: "),
        "{}: the first line must name the command that made it",
        path.display()
    );
    let mut rows = Vec::new();
    let mut header_seen = false;
    for line in lines {
        if line.starts_with('#') {
            continue;
        }
        if !header_seen {
            assert_eq!(line, "t,rho,delta,gamma,zeta,theta,V");
            header_seen = true;
            continue;
        }
        let v: Vec<f64> = line
            .split(',')
            .map(|s| s.parse().expect("numeric golden value"))
            .collect();
        assert_eq!(v.len(), 7, "row {line}");
        rows.push((v[0], [v[1], v[2], v[3], v[4], v[5]], v[6]));
    }
    assert_eq!(rows.len(), 61, "{name}: 0.5 s samples over [0, 30]");
    Golden { rows }
}

/// Max abs differences (per state component, and of V) between nh3d-sim with
/// `gains` from the golden's initial state and the golden rows.
fn compare(g: &Golden, gains: Gains) -> ([f64; 5], f64) {
    let field = fallible(move |_t, y: &[f64; 5]| -> Result<[f64; 5], LawError> {
        closed_loop_field(&Spherical::from_array(*y), &gains)
    });
    let (t0, y0, _) = g.rows[0];
    let t_end = g.rows[g.rows.len() - 1].0;
    let dt = g.rows[1].0 - t0;
    let sol = solve(
        field,
        y0,
        Grid::new(t0, t_end, dt).unwrap(),
        &Options::with_tolerances(RTOL, ATOL),
        &mut [],
    )
    .expect("closed loop integrates");
    assert_eq!(sol.samples.len(), g.rows.len());
    let mut err = [0.0f64; 5];
    let mut err_v = 0.0f64;
    for ((t, y), (tg, yg, vg)) in sol.samples.iter().zip(&g.rows) {
        assert!((t - tg).abs() < 1e-12, "grid time {t} vs golden {tg}");
        for i in 0..5 {
            err[i] = err[i].max((y[i] - yg[i]).abs());
        }
        let v = lyapunov(&Spherical::from_array(*y), &Gains::PAPER).unwrap();
        err_v = err_v.max((v - vg).abs());
    }
    (err, err_v)
}

fn within(err: &([f64; 5], f64)) -> bool {
    err.0.iter().all(|e| *e <= TOL) && err.1 <= TOL_V
}

#[test]
fn nh3d_sim_matches_golden_trajectories() {
    let mut worst = 0.0f64;
    for name in NAMES {
        let g = load(name);
        let err = compare(&g, Gains::PAPER);
        println!("{name}: max |err| per component {:?}, V {:e}", err.0, err.1);
        assert!(
            within(&err),
            "{name}: max |err| {:?} (V {:e}) exceeds {TOL:e}",
            err.0,
            err.1
        );
        worst = worst.max(err.0.iter().copied().fold(0.0, f64::max));
    }
    println!("worst state error over all ICs: {worst:e} (TOL {TOL:e})");
}

#[test]
fn perturbed_golden_value_fails() {
    for name in NAMES {
        let mut g = load(name);
        // One state value in the middle of the trajectory, moved by 10 TOL.
        let k = g.rows.len() / 2;
        g.rows[k].1[3] += 10.0 * TOL;
        assert!(
            !within(&compare(&g, Gains::PAPER)),
            "{name}: a golden value perturbed by 10 TOL still passed"
        );
    }
}

#[test]
fn perturbed_gain_fails() {
    for name in NAMES {
        let g = load(name);
        // Every gain on its own, changed by 0.1 % (relative).
        for i in 0..5 {
            let mut k = [0.6, 0.5, 0.25, 1.0, 0.5];
            k[i] *= 1.001;
            let gains = Gains::new(k[0], k[1], k[2], k[3], k[4]).unwrap();
            let err = compare(&g, gains);
            let worst = err.0.iter().copied().fold(0.0, f64::max);
            println!("{name}: k{} * 1.001: worst state error {worst:e}", i + 1);
            assert!(
                worst >= 1e-5,
                "{name}: k{} * 1.001 moved the trajectory by only {worst:e}",
                i + 1
            );
            assert!(
                !within(&err),
                "{name}: gain k{} * 1.001 still matched the golden data ({:?})",
                i + 1,
                err.0
            );
        }
    }
}
