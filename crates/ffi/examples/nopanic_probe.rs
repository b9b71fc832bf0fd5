//! Links every extern function of the C ABI into one binary so that no-panic
//! can prove, at link time, that none of them contains a reachable panic:
//!
//! ```text
//! cargo run -p nh3d-ffi --profile nopanic --features no-panic --example nopanic_probe
//! ```
//!
//! (A binary, not the static library: cargo does not apply LTO to a library
//! that is also built as an rlib, and without LTO the guards of no-panic stay.)
#![allow(unsafe_code)]

use std::hint::black_box;

use nh3d_ffi::*;

fn main() {
    let s = black_box(Nh3dSpherical {
        rho: 1.0,
        delta: 0.2,
        gamma: 0.3,
        zeta: 0.4,
        theta: 0.5,
    });
    let g = black_box(nh3d_gains_paper());
    let c = black_box(Nh3dCartesian {
        x: 1.0,
        y: 2.0,
        z: 3.0,
        psi: 0.1,
        theta: 0.2,
    });
    let t = black_box(Nh3dTarget {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        psi: 0.0,
        theta: 0.0,
    });
    let mut u = Nh3dInputs {
        v: 0.0,
        q: 0.0,
        r_tilde: 0.0,
        r: 0.0,
    };
    let mut e = Nh3dErrors { e1: 0.0, e2: 0.0 };
    let mut x = 0.0f64;
    let mut a = Nh3dInputRow {
        a_v: 0.0,
        a_q: 0.0,
        a_r_tilde: 0.0,
    };
    let mut f = Nh3dField {
        rho_dot: 0.0,
        delta_dot: 0.0,
        gamma_dot: 0.0,
        zeta_dot: 0.0,
        theta_dot: 0.0,
    };
    let mut sp = s;
    let mut cp = c;
    let mut sum = 0i64;
    // SAFETY: every pointer points to a live local of its type.
    unsafe {
        sum += i64::from(nh3d_law(&s, &g, black_box(&mut u)));
        sum += i64::from(nh3d_errors(&s, &g, black_box(&mut e)));
        sum += i64::from(nh3d_lyapunov(&s, &g, black_box(&mut x)));
        sum += i64::from(nh3d_decay(&s, &g, black_box(&mut x)));
        sum += i64::from(nh3d_input_row(&s, &g, black_box(&mut a)));
        sum += i64::from(nh3d_closed_loop_field(&s, &g, black_box(&mut f)));
        sum += i64::from(nh3d_cartesian_to_spherical(&c, &t, black_box(&mut sp)));
        sum += i64::from(nh3d_spherical_to_cartesian(&s, &t, black_box(&mut cp)));
        sum += i64::from(nh3d_check_gains(&g));
        sum += i64::from(nh3d_law(black_box(core::ptr::null()), &g, &mut u));
        let s32 = black_box(Nh3dSphericalF32 {
            rho: 1.0,
            delta: 0.2,
            gamma: 0.3,
            zeta: 0.4,
            theta: 0.5,
        });
        let g32 = black_box(Nh3dGainsF32 {
            k1: 0.6,
            k2: 0.5,
            k3: 0.25,
            k4: 1.0,
            k5: 0.5,
        });
        let mut u32 = Nh3dInputsF32 {
            v: 0.0,
            q: 0.0,
            r_tilde: 0.0,
            r: 0.0,
        };
        sum += i64::from(nh3d_law_f32(&s32, &g32, black_box(&mut u32)));
        let bounds = black_box(Nh3dBounds {
            v_min: 0.0,
            v_max: 1.0,
            q_max: 1.0,
            r_max: 1.0,
            r_tilde_max: 1.0,
            has_r_tilde_max: 1,
        });
        let cfg = black_box(Nh3dFilterConfig {
            alpha: 0.1,
            kappa: 0.5,
            h_v: 1.0,
            h_q: 1.0,
            h_r_tilde: 1.0,
            slack_penalty: 100.0,
            hard_beta: 0.5,
            range_rate: 10.0,
            hold_period: 1e-3,
        });
        let mut ctx = Nh3dFilterContext { active_set: 0 };
        let mut o = Nh3dBoundedOutput {
            v: 0.0,
            q: 0.0,
            r_tilde: 0.0,
            r: 0.0,
            lyapunov: 0.0,
            a_dot_u: 0.0,
            hold_scale: 0.0,
            path: 0,
            instant_path: 0,
            kkt_solves: 0,
        };
        sum += i64::from(nh3d_saturated_law(
            &s,
            &g,
            &bounds,
            &cfg,
            black_box(&mut ctx),
            black_box(&mut o),
        ));
        let held = black_box(Nh3dHeldInputs {
            v: o.v,
            q: o.q,
            r_tilde: o.r_tilde,
        });
        sum += i64::from(nh3d_open_loop_field(&s, &held, black_box(&mut f)));
    }
    let names = nh3d_status_name(black_box(4)) as usize + nh3d_version() as usize;
    println!(
        "no-panic probe (nh3d-ffi): status sum {sum}, {} {} {} {} {} {} {} {}",
        u.v,
        e.e1,
        x,
        a.a_v,
        f.rho_dot,
        sp.rho,
        cp.x,
        names != 0
    );
}
