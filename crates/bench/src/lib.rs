//! Benchmarks of the nh3d feedback law (Theorem 1). See `README.md`.
//!
//! Four implementations of the same law, each behind the same
//! `fn([f64; 5], [f64; 5]) -> [f64; 3]` signature (state
//! `[rho, delta, gamma, zeta, theta]`, gains `[k1, .., k5]`, outputs
//! `[v, q, r_tilde]`):
//!
//! - [`generated_law`]: the generated, checked `nh3d_generated::law`;
//! - [`generated_raw`]: the generated, unchecked core `nh3d_generated::raw::law`;
//! - [`reference_law`]: the hand-written reference `nh3d_law::law`;
//! - [`casadi_law`]: the CasADi-generated C (`casadi/nh3d_casadi_law.c`,
//!   compiled by `build.rs` with `-O3 -march=native`), through a safe wrapper.
//!
//! The CasADi C exists for benchmarking and cross-checking only; it is not
//! part of the shipped controller. It is the only reason this crate contains
//! `unsafe` (see [`mod@ffi`] and the `[lints]` note in `Cargo.toml`).
//!
//! The binary `law_bench` (`cargo run --release -p nh3d-bench --bin law_bench`)
//! times all four side by side, interleaved; `benches/law.rs` is a criterion
//! version of the same.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The paper's gains `k1..k5 = 0.6, 0.5, 0.25, 1.0, 0.5`.
pub const PAPER_GAINS: [f64; 5] = [0.6, 0.5, 0.25, 1.0, 0.5];

/// The median of `xs` (the mean of the middle two for an even count; NaN
/// for an empty slice).
#[must_use]
pub fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Number of states in a benchmark pass.
pub const N_STATES: usize = 1024;

/// Seed of the benchmark states.
pub const SEED: u64 = 0x6e68_3364_6265_6e63; // "nh3dbenc"

/// A law implementation: `(state, gains) -> [v, q, r_tilde]`.
pub type LawFn = fn([f64; 5], [f64; 5]) -> [f64; 3];

/// `n` seeded random states of the domain D, away from the singular set:
/// `rho` in `(0, 10]`, `|delta|, |gamma|, |theta| < pi`, `|zeta| < 1.4`.
#[must_use]
pub fn random_states(n: usize, seed: u64) -> Vec<[f64; 5]> {
    use core::f64::consts::PI;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            // random_range(0..10) is [0, 10): flip it to (0, 10].
            let rho = 10.0 - rng.random_range(0.0..10.0);
            let delta = rng.random_range(-PI..PI);
            let gamma = rng.random_range(-PI..PI);
            let zeta = rng.random_range(-1.4..1.4);
            let theta = rng.random_range(-PI..PI);
            [rho, delta, gamma, zeta, theta]
        })
        .collect()
}

/// The generated, checked law `nh3d_generated::law`; `[NaN; 3]` on error
/// (never happens on [`random_states`]).
#[inline]
#[must_use]
pub fn generated_law(state: [f64; 5], gains: [f64; 5]) -> [f64; 3] {
    let s = nh3d_generated::Spherical::from_array(state);
    let [k1, k2, k3, k4, k5] = gains;
    let g = nh3d_generated::Gains { k1, k2, k3, k4, k5 };
    match nh3d_generated::law(&s, &g) {
        Ok(u) => [u.v, u.q, u.r_tilde],
        Err(_) => [f64::NAN; 3],
    }
}

/// The generated single-precision law `nh3d_generated::single::law` (checked,
/// with its accuracy region), on the state and gains rounded to f32 (ten
/// conversions, part of the timed call); `[NaN; 3]` on error.
#[inline]
#[must_use]
pub fn generated_law_f32(state: [f64; 5], gains: [f64; 5]) -> [f64; 3] {
    #[allow(clippy::cast_possible_truncation)] // rounding to f32 is the point
    let (state, gains) = (state.map(|x| x as f32), gains.map(|x| x as f32));
    let s = nh3d_generated::single::Spherical::from_array(state);
    let [k1, k2, k3, k4, k5] = gains;
    let g = nh3d_generated::single::Gains { k1, k2, k3, k4, k5 };
    match nh3d_generated::single::law(&s, &g) {
        Ok(u) => [u.v, u.q, u.r_tilde].map(f64::from),
        Err(_) => [f64::NAN; 3],
    }
}

/// The generated, unchecked core `nh3d_generated::raw::law`.
#[inline]
#[must_use]
pub fn generated_raw(state: [f64; 5], gains: [f64; 5]) -> [f64; 3] {
    let [rho, delta, gamma, zeta, theta] = state;
    let [k1, k2, k3, k4, k5] = gains;
    let o = nh3d_generated::raw::law(rho, delta, gamma, zeta, theta, k1, k2, k3, k4, k5);
    [o.v, o.q, o.r_tilde]
}

/// The hand-written reference law `nh3d_law::law`; `[NaN; 3]` on error.
#[inline]
#[must_use]
pub fn reference_law(state: [f64; 5], gains: [f64; 5]) -> [f64; 3] {
    let s = nh3d_law::Spherical::from_array(state);
    let [k1, k2, k3, k4, k5] = gains;
    let g = nh3d_law::Gains { k1, k2, k3, k4, k5 };
    match nh3d_law::law(&s, &g) {
        Ok(u) => [u.v, u.q, u.r_tilde],
        Err(_) => [f64::NAN; 3],
    }
}

/// The CasADi-generated C law (`nh3d_casadi_law`), safely wrapped.
///
/// No validation: like [`generated_raw`], outside D it returns NaN/inf.
#[inline]
#[must_use]
pub fn casadi_law(state: [f64; 5], gains: [f64; 5]) -> [f64; 3] {
    ffi::call(&state, &gains)
}

/// The work sizes CasADi reports for the law, `[sz_arg, sz_res, sz_iw, sz_w]`.
#[must_use]
pub fn casadi_work_sizes() -> [i64; 4] {
    ffi::work_sizes()
}

/// One timed pass: evaluate `f` at every state, inputs and outputs through
/// [`core::hint::black_box`] so that nothing is hoisted or elided.
#[inline]
pub fn pass<F: Fn([f64; 5], [f64; 5]) -> [f64; 3]>(
    f: F,
    states: &[[f64; 5]],
    gains: [f64; 5],
    out: &mut [[f64; 3]],
) {
    use core::hint::black_box;
    let gains = black_box(gains);
    for (s, o) in states.iter().zip(out.iter_mut()) {
        *o = f(black_box(*s), gains);
    }
    black_box(out);
}

/// FFI to the CasADi-generated C. The only `unsafe` in the workspace outside
/// dependencies; benchmarking/cross-checking only.
#[allow(unsafe_code)]
pub mod ffi {
    use core::ptr;

    /// CasADi's `casadi_int` (`long long int` in the generated header).
    type CasadiInt = core::ffi::c_longlong;

    /// Pointer-array sizes from `nh3d_casadi_law.h` (`nh3d_casadi_law_SZ_*`).
    const SZ_ARG: usize = 2;
    const SZ_RES: usize = 3;
    /// `nh3d_casadi_law_SZ_IW` and `_SZ_W` are 0: no integer/real work
    /// arrays are touched, so null pointers are passed for `iw` and `w`.
    /// The test `casadi_work_sizes_match_header` checks all four sizes
    /// against `nh3d_casadi_law_work`.
    const SZ_IW: usize = 0;
    const SZ_W: usize = 0;

    unsafe extern "C" {
        fn nh3d_casadi_law(
            arg: *const *const f64,
            res: *const *mut f64,
            iw: *mut CasadiInt,
            w: *mut f64,
            mem: core::ffi::c_int,
        ) -> core::ffi::c_int;
        fn nh3d_casadi_law_work(
            sz_arg: *mut CasadiInt,
            sz_res: *mut CasadiInt,
            sz_iw: *mut CasadiInt,
            sz_w: *mut CasadiInt,
        ) -> core::ffi::c_int;
    }

    /// Evaluate the C law at one state.
    #[inline]
    pub(crate) fn call(state: &[f64; 5], gains: &[f64; 5]) -> [f64; 3] {
        const _: () = assert!(SZ_IW == 0 && SZ_W == 0);
        let mut out = [0.0f64; SZ_RES];
        let arg: [*const f64; SZ_ARG] = [state.as_ptr(), gains.as_ptr()];
        let [o0, o1, o2] = &mut out;
        let res: [*mut f64; SZ_RES] = [o0, o1, o2];
        // SAFETY: arg[0], arg[1] point to 5 readable f64 each (the input
        // sparsities are dense 5x1); res[0..3] point to one writable f64 each
        // (dense 1x1 outputs); the pointer arrays have exactly SZ_ARG/SZ_RES
        // entries as the header requires; iw and w are unused (sizes 0,
        // checked in the tests) and the function keeps no state (`mem` is
        // ignored, checkout returns 0). All pointers outlive the call.
        let rc = unsafe {
            nh3d_casadi_law(
                arg.as_ptr(),
                res.as_ptr(),
                ptr::null_mut(),
                ptr::null_mut(),
                0,
            )
        };
        if rc != 0 {
            return [f64::NAN; 3];
        }
        out
    }

    /// `[sz_arg, sz_res, sz_iw, sz_w]` as reported by `nh3d_casadi_law_work`.
    pub(crate) fn work_sizes() -> [i64; 4] {
        let mut s: [CasadiInt; 4] = [-1; 4];
        let [a, r, iw, w] = &mut s;
        // SAFETY: four valid, writable, distinct casadi_int locations.
        let rc = unsafe { nh3d_casadi_law_work(a, r, iw, w) };
        if rc != 0 {
            return [-1; 4];
        }
        s.map(i64::from)
    }
}
