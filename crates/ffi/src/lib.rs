#![doc = include_str!("../README.md")]
// The header `include/nh3d.h` is generated from this file by cbindgen
// (`cargo xtask codegen`, crates/xtask/src/cheader.rs): every type and function
// below that C sees is declared here, with plain C layouts, and every doc
// comment is copied into the header.

use core::ffi::c_char;

use nh3d_generated::{self as law, LawError};

/// A status code: `NH3D_OK` (0) or one of the `NH3D_*` error codes below.
/// Every function that computes something returns one; on any status other
/// than `NH3D_OK` nothing has been written through the output pointer.
pub type Nh3dStatus = i32;

/// Success: the output has been written and every field of it is finite.
pub const NH3D_OK: Nh3dStatus = 0;
/// An input field is NaN or infinite.
pub const NH3D_NON_FINITE: Nh3dStatus = 1;
/// A gain is not finite and strictly positive.
pub const NH3D_INVALID_GAIN: Nh3dStatus = 2;
/// The range `rho` is negative.
pub const NH3D_NEGATIVE_RANGE: Nh3dStatus = 3;
/// `zeta` is outside the domain D (`|zeta| >= pi/2` or `cos(zeta) <= 1e-12`).
pub const NH3D_OUTSIDE_DOMAIN: Nh3dStatus = 4;
/// The Cartesian pose is on the vertical line through the target, where the
/// spherical coordinates are singular.
pub const NH3D_SINGULAR_AXIS: Nh3dStatus = 5;
/// An output came out NaN or infinite (overflow, or `1/rho` at `rho = 0`).
pub const NH3D_NON_FINITE_OUTPUT: Nh3dStatus = 6;
/// A pointer argument is NULL.
pub const NH3D_NULL_POINTER: Nh3dStatus = 7;
/// The target's pitch `theta*` is not 0. Theorem 1 is not claimed for a
/// pitched target: the caption's relative pitch `theta - theta*` does not obey
/// the spherical dynamics (finding F1 of docs/certificate.md), so the
/// coordinate maps refuse it.
pub const NH3D_PITCHED_TARGET: Nh3dStatus = 8;
/// The single-precision law (`nh3d_law_f32`) was asked for a state in D but
/// outside its validated accuracy region (`|tan zeta| <= 150`, `rho <= 1e4`,
/// `|delta| <= 100`, `|gamma|`, `|theta| <= 50`, gains in `[1e-3, 1e3]`); use
/// `nh3d_law` there.
pub const NH3D_OUTSIDE_F32_REGION: Nh3dStatus = 9;
/// `|rho|`, `|delta|`, `|gamma|` or `|theta|` exceeds `STATE_MAX` (1e50),
/// beyond which outputs could overflow (gains outside [1e-50, 1e50] are
/// `NH3D_INVALID_GAIN`).
pub const NH3D_OUT_OF_RANGE: Nh3dStatus = 10;

/// The five gains `k1 .. k5` of Theorem 1; each must be finite and `> 0`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dGains {
    /// Gain `k1`.
    pub k1: f64,
    /// Gain `k2`.
    pub k2: f64,
    /// Gain `k3`.
    pub k3: f64,
    /// Gain `k4`.
    pub k4: f64,
    /// Gain `k5`.
    pub k5: f64,
}

/// Spherical state of the vehicle relative to the target.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dSpherical {
    /// Range `rho >= 0` to the target.
    pub rho: f64,
    /// Angle `delta`.
    pub delta: f64,
    /// Angle `gamma`.
    pub gamma: f64,
    /// Angle `zeta`, `|zeta| < pi/2` in the domain D.
    pub zeta: f64,
    /// Angle `theta` (pitch relative to the target's).
    pub theta: f64,
}

/// Cartesian pose of the vehicle: position and heading (yaw `psi`, pitch `theta`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dCartesian {
    /// Position `x`.
    pub x: f64,
    /// Position `y`.
    pub y: f64,
    /// Position `z`.
    pub z: f64,
    /// Yaw `psi`.
    pub psi: f64,
    /// Pitch `theta`.
    pub theta: f64,
}

/// Target pose `x*, y*, z*, psi*, theta*`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dTarget {
    /// Position `x*`.
    pub x: f64,
    /// Position `y*`.
    pub y: f64,
    /// Position `z*`.
    pub z: f64,
    /// Yaw `psi*`.
    pub psi: f64,
    /// Pitch `theta*`.
    pub theta: f64,
}

/// Control inputs of the law.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dInputs {
    /// Surge velocity `v`.
    pub v: f64,
    /// Pitch rate `q`.
    pub q: f64,
    /// Virtual yaw-rate input `r_tilde`.
    pub r_tilde: f64,
    /// Actual yaw rate `r`.
    pub r: f64,
}

/// The backstepping errors `e1`, `e2`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dErrors {
    /// Error `e1`.
    pub e1: f64,
    /// Error `e2`.
    pub e2: f64,
}

/// The input row `a`: `dV/dt = a_v v + a_q q + a_r_tilde r_tilde` along the
/// open-loop system.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dInputRow {
    /// Coefficient of `v` (contains `1/rho`).
    pub a_v: f64,
    /// Coefficient of `q`.
    pub a_q: f64,
    /// Coefficient of `r_tilde`.
    pub a_r_tilde: f64,
}

/// The closed-loop vector field: time derivatives of the spherical state.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dField {
    /// `d rho / dt`.
    pub rho_dot: f64,
    /// `d delta / dt`.
    pub delta_dot: f64,
    /// `d gamma / dt`.
    pub gamma_dot: f64,
    /// `d zeta / dt`.
    pub zeta_dot: f64,
    /// `d theta / dt`.
    pub theta_dot: f64,
}

impl From<Nh3dGains> for law::Gains {
    fn from(g: Nh3dGains) -> Self {
        // Not `Gains::new`: every checked function re-checks the gains.
        law::Gains {
            k1: g.k1,
            k2: g.k2,
            k3: g.k3,
            k4: g.k4,
            k5: g.k5,
        }
    }
}

impl From<Nh3dSpherical> for law::Spherical {
    fn from(s: Nh3dSpherical) -> Self {
        law::Spherical {
            rho: s.rho,
            delta: s.delta,
            gamma: s.gamma,
            zeta: s.zeta,
            theta: s.theta,
        }
    }
}

impl From<law::Spherical> for Nh3dSpherical {
    fn from(s: law::Spherical) -> Self {
        Nh3dSpherical {
            rho: s.rho,
            delta: s.delta,
            gamma: s.gamma,
            zeta: s.zeta,
            theta: s.theta,
        }
    }
}

impl From<Nh3dCartesian> for law::Cartesian {
    fn from(c: Nh3dCartesian) -> Self {
        law::Cartesian {
            x: c.x,
            y: c.y,
            z: c.z,
            psi: c.psi,
            theta: c.theta,
        }
    }
}

impl From<law::Cartesian> for Nh3dCartesian {
    fn from(c: law::Cartesian) -> Self {
        Nh3dCartesian {
            x: c.x,
            y: c.y,
            z: c.z,
            psi: c.psi,
            theta: c.theta,
        }
    }
}

impl From<Nh3dTarget> for law::Target {
    fn from(t: Nh3dTarget) -> Self {
        law::Target {
            x: t.x,
            y: t.y,
            z: t.z,
            psi: t.psi,
            theta: t.theta,
        }
    }
}

impl From<law::Inputs> for Nh3dInputs {
    fn from(i: law::Inputs) -> Self {
        Nh3dInputs {
            v: i.v,
            q: i.q,
            r_tilde: i.r_tilde,
            r: i.r,
        }
    }
}

/// The status code of a [`LawError`] (exhaustive: a new variant in the
/// generated crate is a compile error here).
#[must_use]
pub fn status_of(e: &LawError) -> Nh3dStatus {
    match e {
        LawError::NonFinite { .. } => NH3D_NON_FINITE,
        LawError::InvalidGain { .. } => NH3D_INVALID_GAIN,
        LawError::NegativeRange { .. } => NH3D_NEGATIVE_RANGE,
        LawError::OutsideDomain { .. } => NH3D_OUTSIDE_DOMAIN,
        LawError::OnSingularAxis { .. } => NH3D_SINGULAR_AXIS,
        LawError::PitchedTarget { .. } => NH3D_PITCHED_TARGET,
        LawError::OutOfRange { .. } => NH3D_OUT_OF_RANGE,
        LawError::NonFiniteOutput { .. } => NH3D_NON_FINITE_OUTPUT,
        LawError::OutsideF32Region { .. } => NH3D_OUTSIDE_F32_REGION,
    }
}

/// Read two inputs, evaluate `f`, write its result: the one place that
/// dereferences pointers.
///
/// # Safety
///
/// Each of `a`, `b`, `out` is NULL or valid for a read (`a`, `b`) or write
/// (`out`) of one value of its type; alignment is not required.
#[allow(unsafe_code)]
#[inline(always)]
unsafe fn call2<A: Copy, B: Copy, O>(
    a: *const A,
    b: *const B,
    out: *mut O,
    f: impl FnOnce(A, B) -> Result<O, LawError>,
) -> Nh3dStatus {
    if a.is_null() || b.is_null() || out.is_null() {
        return NH3D_NULL_POINTER;
    }
    // SAFETY: `a` and `b` are non-null and, by this function's contract,
    // valid for reads of one `A` / `B`; `read_unaligned` needs no alignment.
    // `A`, `B` are `Copy` structs of `f64`s or `f32`s, so every bit pattern
    // is valid.
    let (a, b) = unsafe { (a.read_unaligned(), b.read_unaligned()) };
    match f(a, b) {
        Ok(o) => {
            // SAFETY: `out` is non-null and, by contract, valid for a write of
            // one `O`; the inputs were copied out first, so aliasing between
            // `out` and `a`/`b` is harmless.
            unsafe { out.write_unaligned(o) };
            NH3D_OK
        }
        Err(e) => status_of(&e),
    }
}

/// The feedback law of Theorem 1: surge velocity `v`, pitch rate `q`, virtual
/// and actual yaw rates `r_tilde`, `r`. `rho = 0` is allowed.
///
/// Returns `NH3D_OK`, `NH3D_NULL_POINTER`, `NH3D_NON_FINITE`,
/// `NH3D_NEGATIVE_RANGE`, `NH3D_OUTSIDE_DOMAIN`, `NH3D_INVALID_GAIN` or
/// `NH3D_NON_FINITE_OUTPUT`; `*out` is written only on `NH3D_OK`.
///
/// # Safety
///
/// Each pointer is NULL or valid for one read (`state`, `gains`) or one write
/// (`out`) of its type; it need not be aligned.
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_law(
    state: *const Nh3dSpherical,
    gains: *const Nh3dGains,
    out: *mut Nh3dInputs,
) -> Nh3dStatus {
    // SAFETY: forwarded contract of this function.
    unsafe {
        call2(state, gains, out, |s, g| {
            law::law(&s.into(), &g.into()).map(Nh3dInputs::from)
        })
    }
}

/// The five gains in single precision, for `nh3d_law_f32`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dGainsF32 {
    /// Gain `k1`.
    pub k1: f32,
    /// Gain `k2`.
    pub k2: f32,
    /// Gain `k3`.
    pub k3: f32,
    /// Gain `k4`.
    pub k4: f32,
    /// Gain `k5`.
    pub k5: f32,
}

/// Spherical state in single precision, for `nh3d_law_f32`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dSphericalF32 {
    /// Range `rho >= 0` to the target.
    pub rho: f32,
    /// Angle `delta`.
    pub delta: f32,
    /// Angle `gamma`.
    pub gamma: f32,
    /// Angle `zeta`.
    pub zeta: f32,
    /// Angle `theta`.
    pub theta: f32,
}

/// Inputs of the single-precision law.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dInputsF32 {
    /// Surge velocity `v`.
    pub v: f32,
    /// Pitch rate `q`.
    pub q: f32,
    /// Virtual yaw-rate input `r_tilde`.
    pub r_tilde: f32,
    /// Actual yaw rate `r`.
    pub r: f32,
}

/// The feedback law in single precision (`nh3d_generated::single::law`), for
/// flight computers with an f32 FPU only. Inside its accuracy region its
/// error is within 1e-3 of the law (normwise, with an absolute floor near the
/// equilibrium; docs/f32.md); outside it the status is
/// `NH3D_OUTSIDE_F32_REGION` and nothing is written.
///
/// Returns `NH3D_OK`, `NH3D_NULL_POINTER`, `NH3D_NON_FINITE`,
/// `NH3D_NEGATIVE_RANGE`, `NH3D_OUTSIDE_DOMAIN`, `NH3D_INVALID_GAIN`,
/// `NH3D_OUTSIDE_F32_REGION` or `NH3D_NON_FINITE_OUTPUT`; `*out` is written
/// only on `NH3D_OK`.
///
/// # Safety
///
/// As `nh3d_law`.
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_law_f32(
    state: *const Nh3dSphericalF32,
    gains: *const Nh3dGainsF32,
    out: *mut Nh3dInputsF32,
) -> Nh3dStatus {
    // SAFETY: forwarded contract of this function.
    unsafe {
        call2(state, gains, out, |s, g| {
            let s = law::single::Spherical {
                rho: s.rho,
                delta: s.delta,
                gamma: s.gamma,
                zeta: s.zeta,
                theta: s.theta,
            };
            let g = law::single::Gains {
                k1: g.k1,
                k2: g.k2,
                k3: g.k3,
                k4: g.k4,
                k5: g.k5,
            };
            law::single::law(&s, &g).map(|u| Nh3dInputsF32 {
                v: u.v,
                q: u.q,
                r_tilde: u.r_tilde,
                r: u.r,
            })
        })
    }
}

/// The backstepping errors `e1`, `e2`. Statuses as `nh3d_law`.
///
/// # Safety
///
/// As `nh3d_law`.
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_errors(
    state: *const Nh3dSpherical,
    gains: *const Nh3dGains,
    out: *mut Nh3dErrors,
) -> Nh3dStatus {
    // SAFETY: forwarded contract of this function.
    unsafe {
        call2(state, gains, out, |s, g| {
            law::errors(&s.into(), &g.into()).map(|e| Nh3dErrors { e1: e.e1, e2: e.e2 })
        })
    }
}

/// The strict barrier control Lyapunov function `V`. Statuses as `nh3d_law`.
///
/// # Safety
///
/// As `nh3d_law`.
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_lyapunov(
    state: *const Nh3dSpherical,
    gains: *const Nh3dGains,
    out: *mut f64,
) -> Nh3dStatus {
    // SAFETY: forwarded contract of this function.
    unsafe {
        call2(state, gains, out, |s, g| {
            law::lyapunov(&s.into(), &g.into())
        })
    }
}

/// The decay `W`, so that `dV/dt = -W` along the closed loop. Statuses as
/// `nh3d_law`.
///
/// # Safety
///
/// As `nh3d_law`.
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_decay(
    state: *const Nh3dSpherical,
    gains: *const Nh3dGains,
    out: *mut f64,
) -> Nh3dStatus {
    // SAFETY: forwarded contract of this function.
    unsafe { call2(state, gains, out, |s, g| law::decay(&s.into(), &g.into())) }
}

/// The input row `a = [a_v, a_q, a_r_tilde]`. `a_v` contains `1/rho`, so at
/// `rho = 0` this returns `NH3D_NON_FINITE_OUTPUT`. Statuses as `nh3d_law`.
///
/// # Safety
///
/// As `nh3d_law`.
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_input_row(
    state: *const Nh3dSpherical,
    gains: *const Nh3dGains,
    out: *mut Nh3dInputRow,
) -> Nh3dStatus {
    // SAFETY: forwarded contract of this function.
    unsafe {
        call2(state, gains, out, |s, g| {
            law::input_row(&s.into(), &g.into()).map(|[a_v, a_q, a_r_tilde]| Nh3dInputRow {
                a_v,
                a_q,
                a_r_tilde,
            })
        })
    }
}

/// The closed-loop vector field under the law (defined at `rho = 0`).
/// Statuses as `nh3d_law`.
///
/// # Safety
///
/// As `nh3d_law`.
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_closed_loop_field(
    state: *const Nh3dSpherical,
    gains: *const Nh3dGains,
    out: *mut Nh3dField,
) -> Nh3dStatus {
    // SAFETY: forwarded contract of this function.
    unsafe {
        call2(state, gains, out, |s, g| {
            law::closed_loop_field(&s.into(), &g.into()).map(
                |[rho_dot, delta_dot, gamma_dot, zeta_dot, theta_dot]| Nh3dField {
                    rho_dot,
                    delta_dot,
                    gamma_dot,
                    zeta_dot,
                    theta_dot,
                },
            )
        })
    }
}

/// Spherical coordinates of a Cartesian pose relative to a target. At the
/// target itself this returns `rho = delta = zeta = 0`.
///
/// Returns `NH3D_OK`, `NH3D_NULL_POINTER`, `NH3D_NON_FINITE`,
/// `NH3D_PITCHED_TARGET` (`target->theta != 0`, see that code),
/// `NH3D_SINGULAR_AXIS` (on, or numerically too close to, the vertical line
/// through the target) or `NH3D_NON_FINITE_OUTPUT`.
///
/// # Safety
///
/// As `nh3d_law` (`pose`, `target` read, `out` written).
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_cartesian_to_spherical(
    pose: *const Nh3dCartesian,
    target: *const Nh3dTarget,
    out: *mut Nh3dSpherical,
) -> Nh3dStatus {
    // SAFETY: forwarded contract of this function.
    unsafe {
        call2(pose, target, out, |c, t| {
            law::cartesian_to_spherical(&c.into(), &t.into()).map(Nh3dSpherical::from)
        })
    }
}

/// Cartesian pose of a spherical state relative to a target (the inverse of
/// `nh3d_cartesian_to_spherical`).
///
/// Returns `NH3D_OK`, `NH3D_NULL_POINTER`, `NH3D_NON_FINITE`,
/// `NH3D_PITCHED_TARGET`, `NH3D_NEGATIVE_RANGE`, `NH3D_OUTSIDE_DOMAIN` or
/// `NH3D_NON_FINITE_OUTPUT`.
///
/// # Safety
///
/// As `nh3d_law` (`state`, `target` read, `out` written).
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_spherical_to_cartesian(
    state: *const Nh3dSpherical,
    target: *const Nh3dTarget,
    out: *mut Nh3dCartesian,
) -> Nh3dStatus {
    // SAFETY: forwarded contract of this function.
    unsafe {
        call2(state, target, out, |s, t| {
            law::spherical_to_cartesian(&s.into(), &t.into()).map(Nh3dCartesian::from)
        })
    }
}

/// Check a set of gains: `NH3D_OK`, `NH3D_NULL_POINTER` or `NH3D_INVALID_GAIN`.
///
/// # Safety
///
/// `gains` is NULL or valid for one read of an `Nh3dGains` (alignment not
/// required).
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_check_gains(gains: *const Nh3dGains) -> Nh3dStatus {
    if gains.is_null() {
        return NH3D_NULL_POINTER;
    }
    // SAFETY: non-null and, by this function's contract, valid for one read;
    // every bit pattern is a valid `Nh3dGains`.
    let g = unsafe { gains.read_unaligned() };
    match law::Gains::new(g.k1, g.k2, g.k3, g.k4, g.k5) {
        Ok(_) => NH3D_OK,
        Err(e) => status_of(&e),
    }
}

/// The paper's gains `k1 = 0.6, k2 = 0.5, k3 = 0.25, k4 = 1.0, k5 = 0.5`.
#[no_mangle]
#[allow(unsafe_code)] // `no_mangle` only.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub extern "C" fn nh3d_gains_paper() -> Nh3dGains {
    let g = law::Gains::PAPER;
    Nh3dGains {
        k1: g.k1,
        k2: g.k2,
        k3: g.k3,
        k4: g.k4,
        k5: g.k5,
    }
}

/// A static, NUL-terminated name of a status code: `"ok"`, `"non-finite"`,
/// `"invalid-gain"`, `"negative-range"`, `"outside-domain"`,
/// `"singular-axis"`, `"pitched-target"`, `"non-finite-output"`,
/// `"outside-f32-region"` (the Rust `LawError::kind()` names), `"null-pointer"`, `"invalid-bounds"`,
/// `"invalid-filter-config"`, or `"unknown"` for any other value. Never NULL;
/// never free it.
#[no_mangle]
#[allow(unsafe_code)] // `no_mangle` only.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub extern "C" fn nh3d_status_name(status: Nh3dStatus) -> *const c_char {
    let name: &'static core::ffi::CStr = match status {
        NH3D_OK => c"ok",
        NH3D_NON_FINITE => c"non-finite",
        NH3D_INVALID_GAIN => c"invalid-gain",
        NH3D_NEGATIVE_RANGE => c"negative-range",
        NH3D_OUTSIDE_DOMAIN => c"outside-domain",
        NH3D_SINGULAR_AXIS => c"singular-axis",
        NH3D_NON_FINITE_OUTPUT => c"non-finite-output",
        NH3D_NULL_POINTER => c"null-pointer",
        NH3D_PITCHED_TARGET => c"pitched-target",
        NH3D_OUTSIDE_F32_REGION => c"outside-f32-region",
        NH3D_OUT_OF_RANGE => c"out-of-range",
        other => bounded_status_name(other).unwrap_or(c"unknown"),
    };
    name.as_ptr()
}

/// The crate version (for example `"0.1.0"`), a static NUL-terminated
/// string. Never NULL; never free it.
#[no_mangle]
#[allow(unsafe_code)] // `no_mangle` only.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub extern "C" fn nh3d_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

// ------------------------------------------------ bounded law (nh3d-onboard) ---
// The CLF-QP safety filter of nh3d-onboard (no_std, exact QP solver, hold
// check) behind the same conventions: plain structs, status codes, nothing
// written on error. Status codes 20.. are this block's.

/// `nh3d_saturated_law`: the bounds are invalid (non-finite, `v_min > 0`,
/// `v_min > v_max`, a non-positive limit, `has_r_tilde_max` not 0 or 1).
pub const NH3D_INVALID_BOUNDS: Nh3dStatus = 20;
/// `nh3d_saturated_law`: the filter configuration is invalid (`alpha < 0`,
/// `kappa` not in (0, 1), a weight or the slack penalty not `> 0`, a negative
/// or non-finite `hard_beta`, `range_rate` or `hold_period`).
pub const NH3D_INVALID_FILTER_CONFIG: Nh3dStatus = 21;

fn bounded_status_name(status: Nh3dStatus) -> Option<&'static core::ffi::CStr> {
    match status {
        NH3D_INVALID_BOUNDS => Some(c"invalid-bounds"),
        NH3D_INVALID_FILTER_CONFIG => Some(c"invalid-filter-config"),
        _ => None,
    }
}

/// Input limits of the bounded law: `v_min <= v <= v_max` (`v_min <= 0`),
/// `|q| <= q_max`, `|r_tilde cos(theta)| <= r_max`, and `|r_tilde| <=
/// r_tilde_max` when `has_r_tilde_max` is 1 (0: no such limit).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dBounds {
    /// Minimum surge speed (`<= 0`).
    pub v_min: f64,
    /// Maximum surge speed (`> 0`).
    pub v_max: f64,
    /// Pitch-rate limit (`> 0`).
    pub q_max: f64,
    /// Physical yaw-rate limit (`> 0`).
    pub r_max: f64,
    /// Limit on `r_tilde` itself (`> 0`; used when `has_r_tilde_max` is 1).
    pub r_tilde_max: f64,
    /// 1: `r_tilde_max` applies; 0: it does not.
    pub has_r_tilde_max: i32,
}

/// Parameters of the filter's QP (see nh3d-saturate's README). Optional
/// parts are off when 0: `hard_beta = 0` gives the hard row `a.u <= -kappa
/// d*` (else `-kappa min(d*, hard_beta V)`), `range_rate = 0` no speed cap
/// `|v| <= range_rate rho`, `hold_period = 0` no sampled-data hold check
/// (else the hold, in seconds, checked by RK4 prediction).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dFilterConfig {
    /// Soft decay rate (`>= 0`).
    pub alpha: f64,
    /// Hard fraction, `0 < kappa < 1`.
    pub kappa: f64,
    /// Weight of `v` (`> 0`).
    pub h_v: f64,
    /// Weight of `q` (`> 0`).
    pub h_q: f64,
    /// Weight of `r_tilde` (`> 0`).
    pub h_r_tilde: f64,
    /// Penalty of the normalised slack (`> 0`).
    pub slack_penalty: f64,
    /// `beta` of the hard row (`> 0`), or 0 for `-kappa d*`.
    pub hard_beta: f64,
    /// Range-rate speed cap in 1/s (`> 0`), or 0 for none.
    pub range_rate: f64,
    /// Hold period in seconds (`> 0`), or 0 for no hold check.
    pub hold_period: f64,
}

/// Caller-owned warm start of the exact QP solver: the previous step's
/// active set (bit i for row i; bits above 7 are ignored). Start with 0;
/// `nh3d_saturated_law` updates it on `NH3D_OK` only. Any value is safe (a
/// bad warm start only costs solves).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Nh3dFilterContext {
    /// Active set of the previous QP.
    pub active_set: u32,
}

/// `Nh3dBoundedOutput.path`: the nominal law passed unchanged.
pub const NH3D_PATH_PASSTHROUGH: i32 = 0;
/// `Nh3dBoundedOutput.path`: the exact, KKT-certified QP answer.
pub const NH3D_PATH_QP: i32 = 1;
/// `Nh3dBoundedOutput.path`: the closed-form fallback.
pub const NH3D_PATH_FALLBACK: i32 = 2;
/// `Nh3dBoundedOutput.path`: the hold check scaled the answer (`hold_scale <
/// 1`; `instant_path` says which path it came from).
pub const NH3D_PATH_HOLD_SCALED: i32 = 3;

/// The bounded inputs and how they were obtained.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dBoundedOutput {
    /// Surge velocity.
    pub v: f64,
    /// Pitch rate.
    pub q: f64,
    /// Virtual yaw-rate input.
    pub r_tilde: f64,
    /// Actual yaw rate `r = r_tilde cos(theta)` (eq:omega_actual).
    pub r: f64,
    /// The barrier CLF `V` at the state.
    pub lyapunov: f64,
    /// `dV/dt = a.u` under the returned input.
    pub a_dot_u: f64,
    /// Factor of the hold check (1: unchanged, 0: held still).
    pub hold_scale: f64,
    /// `NH3D_PATH_*`.
    pub path: i32,
    /// The path before the hold check (`NH3D_PATH_PASSTHROUGH`, `_QP`, `_FALLBACK`).
    pub instant_path: i32,
    /// Equality-constrained solves of the exact QP solver at this step.
    pub kkt_solves: i32,
}

fn bounds_of(b: &Nh3dBounds) -> Option<nh3d_onboard::Bounds> {
    let rt = match b.has_r_tilde_max {
        0 => None,
        1 => Some(b.r_tilde_max),
        _ => return None,
    };
    nh3d_onboard::Bounds::new(b.v_min, b.v_max, b.q_max, b.r_max, rt).ok()
}

fn config_of(c: &Nh3dFilterConfig) -> Option<nh3d_onboard::FilterConfig> {
    // 0 switches an optional part off; anything else must be valid.
    let opt = |x: f64| if x == 0.0 { None } else { Some(x) };
    nh3d_onboard::FilterConfig::new(
        c.alpha,
        c.kappa,
        [c.h_v, c.h_q, c.h_r_tilde],
        c.slack_penalty,
    )
    .and_then(|f| f.with_hard_beta(opt(c.hard_beta)))
    .and_then(|f| f.with_range_rate(opt(c.range_rate)))
    .and_then(|f| f.with_hold(opt(c.hold_period)))
    .ok()
}

fn bounded(
    state: Nh3dSpherical,
    gains: Nh3dGains,
    bounds: &Nh3dBounds,
    config: &Nh3dFilterConfig,
    ctx: Nh3dFilterContext,
) -> Result<(Nh3dBoundedOutput, Nh3dFilterContext), Nh3dStatus> {
    let b = bounds_of(bounds).ok_or(NH3D_INVALID_BOUNDS)?;
    let c = config_of(config).ok_or(NH3D_INVALID_FILTER_CONFIG)?;
    let s: law::Spherical = state.into();
    let filter = nh3d_onboard::ExactFilter::new(b, c);
    let mut warm = nh3d_onboard::ActiveSet((ctx.active_set & 0xff) as u8);
    let out = filter
        .filter(&s, &gains.into(), &mut warm)
        .map_err(|e| match e {
            nh3d_onboard::FilterError::Law(l) => status_of(&l),
            nh3d_onboard::FilterError::NonFiniteNominal => NH3D_NON_FINITE_OUTPUT,
        })?;
    let instant_path = match out.path {
        nh3d_onboard::FilterPath::Passthrough => NH3D_PATH_PASSTHROUGH,
        nh3d_onboard::FilterPath::Qp => NH3D_PATH_QP,
        nh3d_onboard::FilterPath::Fallback(_) => NH3D_PATH_FALLBACK,
    };
    let [v, q, r_tilde] = out.u;
    let o = Nh3dBoundedOutput {
        v,
        q,
        r_tilde,
        r: r_tilde * law::primitives::cos(s.theta),
        lyapunov: out.lyapunov,
        a_dot_u: out.a_dot_u,
        hold_scale: out.hold_scale,
        path: if out.hold_scale < 1.0 {
            NH3D_PATH_HOLD_SCALED
        } else {
            instant_path
        },
        instant_path,
        kkt_solves: out.kkt_solves as i32,
    };
    let finite = [
        o.v,
        o.q,
        o.r_tilde,
        o.r,
        o.lyapunov,
        o.a_dot_u,
        o.hold_scale,
    ]
    .iter()
    .all(|x| x.is_finite());
    if !finite {
        return Err(NH3D_NON_FINITE_OUTPUT);
    }
    Ok((
        o,
        Nh3dFilterContext {
            active_set: u32::from(warm.0),
        },
    ))
}

/// The bounded law: the paper's law filtered by the CLF-QP safety filter of
/// nh3d-onboard (exact active-set QP solver with a KKT certificate,
/// closed-form fallback, optional range-rate cap and sampled-data hold
/// check): inputs inside `bounds` with `V` decreasing (see nh3d-saturate's
/// README for the problem and the proof). `rho` must be `> 0` (the input row
/// has `1/rho`). `context` is the caller's warm start, read and, on
/// `NH3D_OK`, updated.
///
/// Returns `NH3D_OK`, `NH3D_NULL_POINTER`, `NH3D_INVALID_BOUNDS`,
/// `NH3D_INVALID_FILTER_CONFIG`, or a law status (`NH3D_NON_FINITE`,
/// `NH3D_NEGATIVE_RANGE`, `NH3D_OUTSIDE_DOMAIN`, `NH3D_INVALID_GAIN`,
/// `NH3D_NON_FINITE_OUTPUT`, the last also at `rho = 0`); `*out` and
/// `*context` are written only on `NH3D_OK`.
///
/// # Safety
///
/// Each pointer is NULL or valid for one read (`state`, `gains`, `bounds`,
/// `config`, `context`) and one write (`out`, `context`) of its type; it need
/// not be aligned.
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_saturated_law(
    state: *const Nh3dSpherical,
    gains: *const Nh3dGains,
    bounds: *const Nh3dBounds,
    config: *const Nh3dFilterConfig,
    context: *mut Nh3dFilterContext,
    out: *mut Nh3dBoundedOutput,
) -> Nh3dStatus {
    if state.is_null()
        || gains.is_null()
        || bounds.is_null()
        || config.is_null()
        || context.is_null()
        || out.is_null()
    {
        return NH3D_NULL_POINTER;
    }
    // SAFETY: every pointer is non-null and, by this function's contract,
    // valid for one read of its type; `read_unaligned` needs no alignment, and
    // the types are `Copy` structs of `f64`s and integers (any bit pattern valid).
    let (s, g, b, c, ctx) = unsafe {
        (
            state.read_unaligned(),
            gains.read_unaligned(),
            bounds.read_unaligned(),
            config.read_unaligned(),
            context.read_unaligned(),
        )
    };
    match bounded(s, g, &b, &c, ctx) {
        Ok((o, new_ctx)) => {
            // SAFETY: `out` and `context` are non-null and valid for one write
            // (contract); the inputs were copied out first, so aliasing is harmless.
            unsafe {
                out.write_unaligned(o);
                context.write_unaligned(new_ctx);
            }
            NH3D_OK
        }
        Err(status) => status,
    }
}

/// Inputs `[v, q, r_tilde]` held over a sample (`nh3d_open_loop_field`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nh3dHeldInputs {
    /// Surge velocity.
    pub v: f64,
    /// Pitch rate.
    pub q: f64,
    /// Virtual yaw-rate input.
    pub r_tilde: f64,
}

/// The open-loop kinematics (eq. spheric_3d_sys) for held inputs: what a sampled loop integrates between
/// samples. Statuses as `nh3d_law` (`NH3D_NON_FINITE_OUTPUT` at `rho = 0`).
///
/// # Safety
///
/// As `nh3d_law` (`inputs` like `gains`).
#[allow(unsafe_code)]
#[no_mangle]
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub unsafe extern "C" fn nh3d_open_loop_field(
    state: *const Nh3dSpherical,
    inputs: *const Nh3dHeldInputs,
    out: *mut Nh3dField,
) -> Nh3dStatus {
    // SAFETY: forwarded contract of this function.
    unsafe {
        call2(state, inputs, out, |s, u| {
            law::open_loop_field(&s.into(), [u.v, u.q, u.r_tilde]).map(|f| Nh3dField {
                rho_dot: f[0],
                delta_dot: f[1],
                gamma_dot: f[2],
                zeta_dot: f[3],
                theta_dot: f[4],
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_names_are_the_law_error_kinds() {
        let errors = [
            LawError::NonFinite { field: "rho" },
            LawError::InvalidGain {
                name: "k1",
                value: 0.0,
            },
            LawError::NegativeRange { rho: -1.0 },
            LawError::OutsideDomain { zeta: 2.0 },
            LawError::OnSingularAxis {
                horizontal_range: 0.0,
            },
            LawError::PitchedTarget { theta: 0.1 },
            LawError::NonFiniteOutput { output: "v" },
        ];
        for e in errors {
            // SAFETY: nh3d_status_name returns a static NUL-terminated string.
            #[allow(unsafe_code)]
            let name = unsafe { core::ffi::CStr::from_ptr(nh3d_status_name(status_of(&e))) };
            assert_eq!(name.to_str(), Ok(e.kind()));
        }
    }
}
