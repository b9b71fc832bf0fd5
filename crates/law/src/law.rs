//! The feedback law of Theorem 1, its Lyapunov function and the spherical
//! dynamics, transcribed from the paper.
//!
//! Every expression cites the paper's equation label. The printed formulas
//! are transcribed as printed (no algebraic simplification), except for two
//! numerically stable, exactly equivalent forms:
//! * sigma_1, sigma_2 in their sum-to-product form (see [`crate::sigma`]);
//! * `sqrt(1 + x^2)` in eq:N_def, eq:B_def and eq:eta_def evaluated as
//!   `x.hypot(1.0)`, which cannot overflow in `x^2`.

use crate::sigma::{sigma1, sigma2};
use crate::{Errors, Gains, Inputs, LawError, Spherical, COS_ZETA_MIN, STATE_MAX};

/// `Err(NonFinite)` naming the first non-finite value.
pub(crate) fn check_finite(values: &[(&'static str, f64)]) -> Result<(), LawError> {
    for &(field, value) in values {
        if !value.is_finite() {
            return Err(LawError::NonFinite { field });
        }
    }
    Ok(())
}

/// `Err(NonFiniteOutput)` naming the first non-finite result.
pub(crate) fn check_outputs(values: &[(&'static str, f64)]) -> Result<(), LawError> {
    for &(output, value) in values {
        if !value.is_finite() {
            return Err(LawError::NonFiniteOutput { output });
        }
    }
    Ok(())
}

/// Validate a spherical state: finite fields (in the order rho, delta,
/// gamma, zeta, theta), then `rho >= 0`, then `zeta` in the domain.
pub(crate) fn check_state(s: &Spherical) -> Result<(), LawError> {
    check_finite(&[
        ("rho", s.rho),
        ("delta", s.delta),
        ("gamma", s.gamma),
        ("zeta", s.zeta),
        ("theta", s.theta),
    ])?;
    if s.rho < 0.0 {
        return Err(LawError::NegativeRange { rho: s.rho });
    }
    for (field, value) in [
        ("rho", s.rho),
        ("delta", s.delta),
        ("gamma", s.gamma),
        ("theta", s.theta),
    ] {
        if value.abs() > STATE_MAX {
            return Err(LawError::OutOfRange { field, value });
        }
    }
    // eq:domainD: |zeta| < pi/2, with a floating-point margin on cos(zeta)
    if s.zeta.abs() >= core::f64::consts::FRAC_PI_2 || s.zeta.cos() <= COS_ZETA_MIN {
        return Err(LawError::OutsideDomain { zeta: s.zeta });
    }
    Ok(())
}

/// Validation order of every function taking a state and gains: state
/// finiteness, then gains, then range sign, then domain.
fn check_state_and_gains(s: &Spherical, g: &Gains) -> Result<(), LawError> {
    check_finite(&[
        ("rho", s.rho),
        ("delta", s.delta),
        ("gamma", s.gamma),
        ("zeta", s.zeta),
        ("theta", s.theta),
    ])?;
    g.validate()?;
    check_state(s)
}

/// Trigonometric functions of the state angles.
#[derive(Clone, Copy)]
struct Trig {
    sin_zeta: f64,
    cos_zeta: f64,
    tan_zeta: f64,
    sin_gamma: f64,
    cos_gamma: f64,
    sin_theta: f64,
    cos_theta: f64,
}

impl Trig {
    fn new(s: &Spherical) -> Trig {
        let (sin_zeta, cos_zeta) = s.zeta.sin_cos();
        let (sin_gamma, cos_gamma) = s.gamma.sin_cos();
        let (sin_theta, cos_theta) = s.theta.sin_cos();
        Trig {
            sin_zeta,
            cos_zeta,
            tan_zeta: s.zeta.tan(),
            sin_gamma,
            cos_gamma,
            sin_theta,
            cos_theta,
        }
    }
}

/// eq:spheric_3d_sys, given both `v` and `v / rho` (so that the closed loop
/// can pass `v / rho = k1 N B` and never divide by `rho`).
fn spherical_field(tr: &Trig, v: f64, v_over_rho: f64, q: f64, r_tilde: f64) -> [f64; 5] {
    let Trig {
        sin_zeta,
        cos_zeta,
        sin_gamma,
        cos_gamma,
        sin_theta,
        cos_theta,
        ..
    } = *tr;
    // eq:sph_rho
    let rho_dot = v * (sin_theta * sin_zeta - cos_theta * cos_zeta * cos_gamma);
    // eq:sph_delta: v cos(theta) / (rho cos(zeta)) sin(gamma)
    let delta_dot = v_over_rho * cos_theta / cos_zeta * sin_gamma;
    // eq:sph_gamma
    let gamma_dot = v_over_rho * cos_theta / cos_zeta * sin_gamma - r_tilde;
    // eq:sph_phi
    let zeta_dot = v_over_rho * (cos_theta * sin_zeta * cos_gamma + sin_theta * cos_zeta);
    // eq:sph_psi
    let theta_dot = q;
    [rho_dot, delta_dot, gamma_dot, zeta_dot, theta_dot]
}

/// The quantities shared by the law, the errors, V and the closed loop.
struct Terms {
    rho: f64,
    delta: f64,
    zeta: f64,
    trig: Trig,
    /// eq:N_def
    n: f64,
    /// eq:B_def
    b: f64,
    /// C, the unlabelled definition after eq:B_def
    c: f64,
    /// eq:e1_def
    e1: f64,
    /// eq:e2_def
    e2: f64,
    /// sigma_1(e1, gamma), sigma_2(e1, gamma), sigma_1(e2, theta), sigma_2(e2, theta)
    s1_e1_gamma: f64,
    s2_e1_gamma: f64,
    s1_e2_theta: f64,
    s2_e2_theta: f64,
}

impl Terms {
    /// Assumes a validated state and gains.
    fn new(s: &Spherical, g: &Gains) -> Terms {
        let Gains { k2, k3, .. } = *g;
        let Spherical {
            rho,
            delta,
            gamma,
            zeta,
            theta,
        } = *s;
        let trig = Trig::new(s);
        let Trig {
            sin_zeta,
            cos_zeta,
            tan_zeta,
            ..
        } = trig;

        // eq:N_def: N = sqrt(1 + k2^2 delta^2 cos^2 zeta)
        let n = (k2 * delta * cos_zeta).hypot(1.0);
        // eq:eta_def: eta = (k3 sin zeta + tan zeta) / sqrt(1 + k2^2 delta^2 cos^2 zeta)
        let eta = (k3 * sin_zeta + tan_zeta) / (k2 * delta * cos_zeta).hypot(1.0);
        // eq:B_def: B = sqrt(1 + eta^2)
        let b = eta.hypot(1.0);
        // C (after eq:B_def): 1 + k3 cos zeta + tan^2 zeta + k2^2 delta^2 (2 + k3 cos zeta - cos^2 zeta)
        let c = 1.0
            + k3 * cos_zeta
            + tan_zeta * tan_zeta
            + k2 * k2 * delta * delta * (2.0 + k3 * cos_zeta - cos_zeta * cos_zeta);
        // eq:e1_def: e1 = gamma + atan(k2 delta cos zeta)
        let e1 = gamma + (k2 * delta * cos_zeta).atan();
        // eq:e2_def: e2 = theta + atan(eta)
        let e2 = theta + eta.atan();

        Terms {
            rho,
            delta,
            zeta,
            trig,
            n,
            b,
            c,
            e1,
            e2,
            // eq:sigma1_def, eq:sigma2_def (sum-to-product form, crate::sigma)
            s1_e1_gamma: sigma1(e1, gamma),
            s2_e1_gamma: sigma2(e1, gamma),
            s1_e2_theta: sigma1(e2, theta),
            s2_e2_theta: sigma2(e2, theta),
        }
    }

    /// eq:v_ctrl divided by rho: v / rho = k1 N B (smooth at rho = 0).
    fn v_over_rho(&self, g: &Gains) -> f64 {
        g.k1 * self.n * self.b
    }

    /// (v, q, r~) of eq:v_ctrl, eq:pitch_ctrl, eq:yaw_ctrl.
    fn inputs(&self, g: &Gains) -> (f64, f64, f64) {
        let Gains { k1, k2, k3, k4, k5 } = *g;
        let Terms {
            rho,
            delta,
            zeta,
            trig,
            n,
            b,
            c,
            e1,
            e2,
            s1_e1_gamma,
            s2_e1_gamma,
            s1_e2_theta,
            s2_e2_theta,
        } = *self;
        let Trig {
            sin_zeta,
            cos_zeta,
            tan_zeta,
            sin_gamma,
            cos_gamma,
            sin_theta,
            cos_theta,
        } = trig;

        // eq:v_ctrl: v = k1 rho N B
        let v = k1 * rho * n * b;

        // eq:pitch_ctrl, term by term as printed:
        // line 1: -k5 e2 + k1 k2 delta^2 sigma2(e2, theta) B
        let q_1 = -k5 * e2 + k1 * k2 * delta * delta * s2_e2_theta * b;
        // lines 2-3: k1/(N^2 B) [k2^2 delta cos(theta) cos(zeta) sin(gamma) (k3 sin(zeta) + tan(zeta))
        //                        - (cos(theta) sin(zeta) cos(gamma) + sin(theta) cos(zeta)) C]
        let q_2 = k1 / (n * n * b)
            * (k2 * k2 * delta * cos_theta * cos_zeta * sin_gamma * (k3 * sin_zeta + tan_zeta)
                - (cos_theta * sin_zeta * cos_gamma + sin_theta * cos_zeta) * c);
        // line 4: -k1 rho^2 B (sin(zeta) sigma1(e2, theta) N - cos(zeta) sigma2(e2, theta))
        let q_3 = -k1 * rho * rho * b * (sin_zeta * s1_e2_theta * n - cos_zeta * s2_e2_theta);
        // line 5: -k1 tan(zeta) B / cos^2(zeta) (sin(zeta) sigma2(e2, theta) + cos(zeta) sigma1(e2, theta) N)
        let q_4 = -k1 * tan_zeta * b / (cos_zeta * cos_zeta)
            * (sin_zeta * s2_e2_theta + cos_zeta * s1_e2_theta * n);
        let q = q_1 + q_2 + q_3 + q_4;

        // eq:yaw_ctrl, term by term as printed:
        // k4 e1 + k1 N B / cos(zeta) cos(theta) sin(gamma)
        let r_1 = k4 * e1 + k1 * n * b / cos_zeta * cos_theta * sin_gamma;
        // + k1 k2 B / N [cos(theta) sin(gamma)
        //                - delta (cos(theta) sin^2(zeta) cos(gamma) + sin(theta) sin(2 zeta) / 2)]
        let r_2 = k1 * k2 * b / n
            * (cos_theta * sin_gamma
                - delta
                    * (cos_theta * sin_zeta * sin_zeta * cos_gamma
                        + sin_theta * (2.0 * zeta).sin() / 2.0));
        // - k1 rho^2 cos(zeta) N (sigma2(e1, gamma) + e2 sigma2(e1, gamma) sigma2(e2, theta) B)
        let r_3 =
            -k1 * rho * rho * cos_zeta * n * (s2_e1_gamma + e2 * s2_e1_gamma * s2_e2_theta * b);
        // + k1 delta sigma1(e1, gamma) N / cos(zeta) (1 + e2 sigma2(e2, theta) B)
        let r_4 = k1 * delta * s1_e1_gamma * n / cos_zeta * (1.0 + e2 * s2_e2_theta * b);
        // + k1 tan(zeta) N / cos^2(zeta) sin(zeta)
        //   (sigma2(e1, gamma) + e2 sigma2(e1, gamma) sigma2(e2, theta) B)
        let r_5 = k1 * tan_zeta * n / (cos_zeta * cos_zeta)
            * sin_zeta
            * (s2_e1_gamma + e2 * s2_e1_gamma * s2_e2_theta * b);
        let r_tilde = r_1 + r_2 + r_3 + r_4 + r_5;

        (v, q, r_tilde)
    }
}

fn checked_field(f: [f64; 5]) -> Result<[f64; 5], LawError> {
    check_outputs(&[
        ("rho_dot", f[0]),
        ("delta_dot", f[1]),
        ("gamma_dot", f[2]),
        ("zeta_dot", f[3]),
        ("theta_dot", f[4]),
    ])?;
    Ok(f)
}

/// The feedback law of Theorem 1: `v` (eq:v_ctrl), `q` (eq:pitch_ctrl),
/// `r~` (eq:yaw_ctrl) and the actual yaw-rate input `r = r~ cos(theta)`
/// (eq:omega_actual).
///
/// Defined on `rho >= 0`, `|zeta| < pi/2`. At `rho = 0` the formulas are
/// simply evaluated (they are continuous there): `v = 0`, the `rho^2` terms
/// of `q` and `r~` vanish and the remaining terms are generally non-zero, so
/// the vehicle turns in place towards `e1 = e2 = 0`.
///
/// # Errors
/// [`LawError::NonFinite`], [`LawError::InvalidGain`],
/// [`LawError::NegativeRange`], [`LawError::OutsideDomain`] (checked in this
/// order), and [`LawError::NonFiniteOutput`] naming the first of `v`, `q`,
/// `r_tilde`, `r` that overflowed.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn law(s: &Spherical, g: &Gains) -> Result<Inputs, LawError> {
    check_state_and_gains(s, g)?;
    let t = Terms::new(s, g);
    let (v, q, r_tilde) = t.inputs(g);
    // eq:omega_actual: r = r~ cos(theta)
    let r = r_tilde * t.trig.cos_theta;
    check_outputs(&[("v", v), ("q", q), ("r_tilde", r_tilde), ("r", r)])?;
    Ok(Inputs { v, q, r_tilde, r })
}

/// The backstepping errors `e1` (eq:e1_def) and `e2` (eq:e2_def).
///
/// # Errors
/// As [`law`] (validation only; `e1`, `e2` are finite for valid inputs).
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn errors(s: &Spherical, g: &Gains) -> Result<Errors, LawError> {
    check_state_and_gains(s, g)?;
    let t = Terms::new(s, g);
    check_outputs(&[("e1", t.e1), ("e2", t.e2)])?;
    Ok(Errors { e1: t.e1, e2: t.e2 })
}

/// The barrier Lyapunov function of eq:V_def:
/// `V = (rho^2 + delta^2 + tan^2 zeta + e1^2 + e2^2) / 2`.
///
/// # Errors
/// As [`law`]; `NonFiniteOutput { output: "V" }` on overflow.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn lyapunov(s: &Spherical, g: &Gains) -> Result<f64, LawError> {
    check_state_and_gains(s, g)?;
    let t = Terms::new(s, g);
    // eq:V_def
    let v = 0.5
        * (t.rho * t.rho
            + t.delta * t.delta
            + t.trig.tan_zeta * t.trig.tan_zeta
            + t.e1 * t.e1
            + t.e2 * t.e2);
    check_outputs(&[("V", v)])?;
    Ok(v)
}

/// The decay `W = -dV/dt` along the closed loop (eq:Vdo):
/// `W = k1 rho^2 (1/cos zeta + k3 sin^2 zeta) + k1 k2 delta^2
///      + k1 k3 tan^2 zeta + k4 e1^2 + k5 e2^2`.
///
/// # Errors
/// As [`law`]; `NonFiniteOutput { output: "W" }` on overflow.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn decay(s: &Spherical, g: &Gains) -> Result<f64, LawError> {
    check_state_and_gains(s, g)?;
    let Gains { k1, k2, k3, k4, k5 } = *g;
    let t = Terms::new(s, g);
    // eq:Vdo (with the sign flipped: dV/dt = -W)
    let w = k1 * t.rho * t.rho * (1.0 / t.trig.cos_zeta + k3 * t.trig.sin_zeta * t.trig.sin_zeta)
        + k1 * k2 * t.delta * t.delta
        + k1 * k3 * t.trig.tan_zeta * t.trig.tan_zeta
        + k4 * t.e1 * t.e1
        + k5 * t.e2 * t.e2;
    check_outputs(&[("W", w)])?;
    Ok(w)
}

/// The open-loop spherical dynamics eq:spheric_3d_sys for given inputs
/// `[v, q, r~]`; returns `[rho_dot, delta_dot, gamma_dot, zeta_dot, theta_dot]`.
///
/// Needs `rho > 0` (the field contains `v / rho`): at `rho = 0` it returns
/// `NonFiniteOutput { output: "delta_dot" }`, the first component with the
/// `1/rho` factor.
///
/// # Errors
/// [`LawError::NonFinite`] (state, then `"v"`, `"q"`, `"r_tilde"`),
/// [`LawError::NegativeRange`], [`LawError::OutsideDomain`],
/// [`LawError::NonFiniteOutput`].
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn open_loop_field(s: &Spherical, input: [f64; 3]) -> Result<[f64; 5], LawError> {
    let [v, q, r_tilde] = input;
    check_finite(&[
        ("rho", s.rho),
        ("delta", s.delta),
        ("gamma", s.gamma),
        ("zeta", s.zeta),
        ("theta", s.theta),
        ("v", v),
        ("q", q),
        ("r_tilde", r_tilde),
    ])?;
    check_state(s)?;
    if s.rho == 0.0 {
        return Err(LawError::NonFiniteOutput {
            output: "delta_dot",
        });
    }
    checked_field(spherical_field(&Trig::new(s), v, v / s.rho, q, r_tilde))
}

/// The Cartesian model eq:cart_3d_sys with `psi' = r~` (eq:omega_actual):
/// for the pose `y = [x, y, z, psi, theta]` and `u = [v, q, r~]`,
/// `[v cos psi cos theta, v sin psi cos theta, v sin theta, r~, q]`.
/// The one copy, used by `nh3d simulate --plant cartesian` and the
/// robustness study.
#[must_use]
pub fn cartesian_field(y: &[f64; 5], u: &[f64; 3]) -> [f64; 5] {
    let (v, q, r_tilde) = (u[0], u[1], u[2]);
    let (sp, cp) = y[3].sin_cos();
    let (st, ct) = y[4].sin_cos();
    [v * cp * ct, v * sp * ct, v * st, r_tilde, q]
}

/// The closed-loop field: eq:spheric_3d_sys with the law of Theorem 1
/// substituted, `v = k1 rho N B` entering the `1/rho` terms as
/// `v / rho = k1 N B`; smooth and finite at `rho = 0`.
///
/// # Errors
/// As [`law`], with `NonFiniteOutput` naming `"v"`, `"q"`, `"r_tilde"` or a
/// field component.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn closed_loop_field(s: &Spherical, g: &Gains) -> Result<[f64; 5], LawError> {
    check_state_and_gains(s, g)?;
    let t = Terms::new(s, g);
    let (v, q, r_tilde) = t.inputs(g);
    check_outputs(&[("v", v), ("q", q), ("r_tilde", r_tilde)])?;
    checked_field(spherical_field(&t.trig, v, t.v_over_rho(g), q, r_tilde))
}
