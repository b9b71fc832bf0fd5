//! Property tests of the C ABI called from Rust: arbitrary f64 bit patterns
//! (and in-domain values, and special values) and NULL pointers. Every call
//! returns a known status, never panics, writes nothing on error, writes only
//! finite numbers on success, and agrees bit for bit with the Rust law.
#![allow(unsafe_code)]

use nh3d_ffi::*;
use nh3d_generated as law;
use proptest::prelude::*;

const CASES: u32 = 20_000;

/// Sentinel bit pattern of the output buffers: a NaN no function returns.
const SENTINEL: u64 = 0x7ff4_dead_beef_0001;

fn scalar() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => any::<u64>().prop_map(f64::from_bits),
        4 => -4.0..4.0f64,
        1 => prop::sample::select(vec![
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            f64::MAX,
            -f64::MAX,
            1e-300,
            1e300,
            core::f64::consts::FRAC_PI_2,
            -core::f64::consts::FRAC_PI_2,
            core::f64::consts::FRAC_PI_2 - 1e-15,
        ]),
    ]
}

fn gain() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => scalar(),
        3 => 0.01..10.0f64,
    ]
}

fn five<S: Strategy<Value = f64>>(s: fn() -> S) -> impl Strategy<Value = [f64; 5]> {
    [s(), s(), s(), s(), s()]
}

fn spherical(a: [f64; 5]) -> Nh3dSpherical {
    let [rho, delta, gamma, zeta, theta] = a;
    Nh3dSpherical {
        rho,
        delta,
        gamma,
        zeta,
        theta,
    }
}

fn gains(a: [f64; 5]) -> Nh3dGains {
    let [k1, k2, k3, k4, k5] = a;
    Nh3dGains { k1, k2, k3, k4, k5 }
}

/// A value of `N` f64 fields, all set to the sentinel.
fn sentinel<T: Copy, const N: usize>(from: fn([f64; N]) -> T) -> T {
    from([f64::from_bits(SENTINEL); N])
}

fn bits<const N: usize>(a: [f64; N]) -> [u64; N] {
    a.map(f64::to_bits)
}

/// The null-or-valid pointer for an input.
fn ptr<T>(v: &T, null: bool) -> *const T {
    if null {
        core::ptr::null()
    } else {
        v
    }
}

fn ptr_mut<T>(v: &mut T, null: bool) -> *mut T {
    if null {
        core::ptr::null_mut()
    } else {
        v
    }
}

/// Check one call: status vs. the Rust result, output untouched on error,
/// finite and identical on success.
fn check<const N: usize>(
    what: &str,
    nulls: [bool; 3],
    status: Nh3dStatus,
    out: [f64; N],
    want: Result<[f64; N], law::LawError>,
) -> Result<(), TestCaseError> {
    prop_assert!(
        (0..=8).contains(&status) || status == NH3D_OUT_OF_RANGE,
        "{what}: status {status}"
    );
    if nulls.iter().any(|&n| n) {
        prop_assert_eq!(status, NH3D_NULL_POINTER, "{}", what);
        prop_assert_eq!(bits(out), [SENTINEL; N], "{}: written with NULL", what);
        return Ok(());
    }
    match want {
        Ok(w) => {
            prop_assert_eq!(status, NH3D_OK, "{}", what);
            prop_assert!(out.iter().all(|x| x.is_finite()), "{what}: {out:?}");
            prop_assert_eq!(bits(out), bits(w), "{}", what);
        }
        Err(e) => {
            prop_assert_eq!(status, status_of(&e), "{}: {}", what, e);
            prop_assert_eq!(bits(out), [SENTINEL; N], "{}: written on error", what);
        }
    }
    Ok(())
}

fn nulls() -> impl Strategy<Value = [bool; 3]> {
    // Mostly no NULL, so that the computing path is exercised.
    prop_oneof![
        6 => Just([false; 3]),
        1 => [any::<bool>(), any::<bool>(), any::<bool>()],
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    #[test]
    fn state_gains_functions(s in five(scalar), k in five(gain), n in nulls()) {
        let st = spherical(s);
        let g = gains(k);
        let ls: law::Spherical = st.into();
        let lg: law::Gains = g.into();

        let mut u = sentinel(|[v, q, r_tilde, r]| Nh3dInputs { v, q, r_tilde, r });
        // SAFETY: every pointer is NULL or points to a live local of its type.
        let status = unsafe { nh3d_law(ptr(&st, n[0]), ptr(&g, n[1]), ptr_mut(&mut u, n[2])) };
        check("law", n, status, [u.v, u.q, u.r_tilde, u.r],
            law::law(&ls, &lg).map(|w| [w.v, w.q, w.r_tilde, w.r]))?;

        let mut e = sentinel(|[e1, e2]| Nh3dErrors { e1, e2 });
        // SAFETY: as above.
        let status = unsafe { nh3d_errors(ptr(&st, n[0]), ptr(&g, n[1]), ptr_mut(&mut e, n[2])) };
        check("errors", n, status, [e.e1, e.e2],
            law::errors(&ls, &lg).map(|w| [w.e1, w.e2]))?;

        let mut v = f64::from_bits(SENTINEL);
        // SAFETY: as above.
        let status = unsafe { nh3d_lyapunov(ptr(&st, n[0]), ptr(&g, n[1]), ptr_mut(&mut v, n[2])) };
        check("lyapunov", n, status, [v], law::lyapunov(&ls, &lg).map(|w| [w]))?;

        let mut w = f64::from_bits(SENTINEL);
        // SAFETY: as above.
        let status = unsafe { nh3d_decay(ptr(&st, n[0]), ptr(&g, n[1]), ptr_mut(&mut w, n[2])) };
        check("decay", n, status, [w], law::decay(&ls, &lg).map(|x| [x]))?;

        let mut a = sentinel(|[a_v, a_q, a_r_tilde]| Nh3dInputRow { a_v, a_q, a_r_tilde });
        // SAFETY: as above.
        let status = unsafe { nh3d_input_row(ptr(&st, n[0]), ptr(&g, n[1]), ptr_mut(&mut a, n[2])) };
        check("input_row", n, status, [a.a_v, a.a_q, a.a_r_tilde], law::input_row(&ls, &lg))?;

        let mut f = sentinel(|[rho_dot, delta_dot, gamma_dot, zeta_dot, theta_dot]| Nh3dField {
            rho_dot, delta_dot, gamma_dot, zeta_dot, theta_dot,
        });
        // SAFETY: as above.
        let status = unsafe {
            nh3d_closed_loop_field(ptr(&st, n[0]), ptr(&g, n[1]), ptr_mut(&mut f, n[2]))
        };
        check("closed_loop_field", n, status,
            [f.rho_dot, f.delta_dot, f.gamma_dot, f.zeta_dot, f.theta_dot],
            law::closed_loop_field(&ls, &lg))?;

        // SAFETY: as above.
        let status = unsafe { nh3d_check_gains(ptr(&g, n[1])) };
        let want = if n[1] {
            NH3D_NULL_POINTER
        } else {
            law::Gains::new(k[0], k[1], k[2], k[3], k[4]).map_or_else(|e| status_of(&e), |_| NH3D_OK)
        };
        prop_assert_eq!(status, want);
    }

    #[test]
    fn coordinate_maps(p in five(scalar), t in five(scalar), n in nulls(), level in any::<bool>()) {
        let [x, y, z, psi, theta] = p;
        let pose = Nh3dCartesian { x, y, z, psi, theta };
        let [x, y, z, psi, theta] = t;
        // Half the targets level, so that the computing path is exercised
        // (a pitched target is refused, finding F1).
        let theta = if level { 0.0 } else { theta };
        let target = Nh3dTarget { x, y, z, psi, theta };
        let lt: law::Target = target.into();

        let mut s = sentinel(spherical);
        // SAFETY: every pointer is NULL or points to a live local of its type.
        let status = unsafe {
            nh3d_cartesian_to_spherical(ptr(&pose, n[0]), ptr(&target, n[1]), ptr_mut(&mut s, n[2]))
        };
        check("cartesian_to_spherical", n, status, law::Spherical::from(s).to_array(),
            law::cartesian_to_spherical(&pose.into(), &lt).map(|w| w.to_array()))?;

        // The inverse map, at the pose's numbers read as a spherical state.
        let st = spherical(p);
        let mut c = sentinel(|[x, y, z, psi, theta]| Nh3dCartesian { x, y, z, psi, theta });
        // SAFETY: as above.
        let status = unsafe {
            nh3d_spherical_to_cartesian(ptr(&st, n[0]), ptr(&target, n[1]), ptr_mut(&mut c, n[2]))
        };
        check("spherical_to_cartesian", n, status, [c.x, c.y, c.z, c.psi, c.theta],
            law::spherical_to_cartesian(&st.into(), &lt).map(|w| [w.x, w.y, w.z, w.psi, w.theta]))?;
    }

    #[test]
    fn status_names_are_static_strings(status in any::<i32>()) {
        let p = nh3d_status_name(status);
        prop_assert!(!p.is_null());
        // SAFETY: nh3d_status_name returns a static NUL-terminated string.
        let name = unsafe { core::ffi::CStr::from_ptr(p) }.to_str().unwrap();
        let known = (0..=10).contains(&status)
            || status == NH3D_INVALID_BOUNDS
            || status == NH3D_INVALID_FILTER_CONFIG;
        if known {
            prop_assert_ne!(name, "unknown");
        } else {
            prop_assert_eq!(name, "unknown");
        }
    }
}

/// Pointers need not be aligned: read from and write to odd byte offsets.
#[test]
fn unaligned_pointers() {
    let st = Nh3dSpherical {
        rho: 1.0,
        delta: 0.3,
        gamma: -0.2,
        zeta: 0.4,
        theta: 0.1,
    };
    let g = nh3d_gains_paper();
    let mut buf = [0u8; 3 * 64 + 8];
    let base = buf.as_mut_ptr();
    // SAFETY: the three regions [1, 41), [65, 105), [129, 161) lie inside `buf`
    // and do not overlap; the functions use unaligned reads and writes.
    let (status, u) = unsafe {
        let sp = base.add(1).cast::<Nh3dSpherical>();
        let gp = base.add(65).cast::<Nh3dGains>();
        let op = base.add(129).cast::<Nh3dInputs>();
        sp.write_unaligned(st);
        gp.write_unaligned(g);
        let status = nh3d_law(sp, gp, op);
        (status, op.read_unaligned())
    };
    assert_eq!(status, NH3D_OK);
    let want = law::law(&st.into(), &g.into()).unwrap();
    assert_eq!(
        [u.v, u.q, u.r_tilde, u.r].map(f64::to_bits),
        [want.v, want.q, want.r_tilde, want.r].map(f64::to_bits)
    );
}

/// The output may alias an input.
#[test]
fn output_may_alias_input() {
    let target = Nh3dTarget {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        psi: 0.0,
        theta: 0.0,
    };
    let mut s = Nh3dSpherical {
        rho: 2.0,
        delta: 0.3,
        gamma: -0.2,
        zeta: 0.4,
        theta: 0.1,
    };
    let mut c = Nh3dCartesian {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        psi: 0.0,
        theta: 0.0,
    };
    // SAFETY: valid pointers to locals.
    assert_eq!(
        unsafe { nh3d_spherical_to_cartesian(&s, &target, &mut c) },
        NH3D_OK
    );
    let before = s;
    // Map the pose back in place: `Nh3dCartesian` and `Nh3dSpherical` have the
    // same layout (five f64), so the pose's storage can be the output.
    let cp: *mut Nh3dCartesian = &mut c;
    // SAFETY: `cp` is valid for reads and writes of an `Nh3dCartesian`, and
    // `Nh3dSpherical` has the same size and layout (five f64).
    let status = unsafe { nh3d_cartesian_to_spherical(cp, &target, cp.cast::<Nh3dSpherical>()) };
    assert_eq!(status, NH3D_OK);
    // SAFETY: as above.
    s = unsafe { cp.cast::<Nh3dSpherical>().read() };
    for (a, b) in law::Spherical::from(s)
        .to_array()
        .iter()
        .zip(law::Spherical::from(before).to_array())
    {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

/// Finding F1: both coordinate maps refuse a target with non-zero pitch with
/// `NH3D_PITCHED_TARGET`, named `"pitched-target"`, and write nothing.
#[test]
fn pitched_target_is_refused_with_its_own_status() {
    let pose = Nh3dCartesian {
        x: 1.0,
        y: 2.0,
        z: 0.5,
        psi: 0.1,
        theta: 0.2,
    };
    let state = Nh3dSpherical {
        rho: 1.0,
        delta: 0.3,
        gamma: -0.2,
        zeta: 0.4,
        theta: 0.1,
    };
    let pitched = Nh3dTarget {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        psi: 0.0,
        theta: 0.25,
    };
    let level = Nh3dTarget {
        theta: 0.0,
        ..pitched
    };
    let mut s = sentinel(spherical);
    // SAFETY: every pointer points to a live local of its type.
    let status = unsafe { nh3d_cartesian_to_spherical(&pose, &pitched, &mut s) };
    assert_eq!(status, NH3D_PITCHED_TARGET);
    assert_eq!(bits(law::Spherical::from(s).to_array()), [SENTINEL; 5]);
    let mut c = sentinel(|[x, y, z, psi, theta]| Nh3dCartesian {
        x,
        y,
        z,
        psi,
        theta,
    });
    // SAFETY: as above.
    let status = unsafe { nh3d_spherical_to_cartesian(&state, &pitched, &mut c) };
    assert_eq!(status, NH3D_PITCHED_TARGET);
    assert_eq!(bits([c.x, c.y, c.z, c.psi, c.theta]), [SENTINEL; 5]);
    // SAFETY: nh3d_status_name returns a static NUL-terminated string.
    let name = unsafe { core::ffi::CStr::from_ptr(nh3d_status_name(NH3D_PITCHED_TARGET)) };
    assert_eq!(name.to_str(), Ok("pitched-target"));
    // The same calls with a level target succeed.
    // SAFETY: as above.
    assert_eq!(
        unsafe { nh3d_cartesian_to_spherical(&pose, &level, &mut s) },
        NH3D_OK
    );
    // SAFETY: as above.
    assert_eq!(
        unsafe { nh3d_spherical_to_cartesian(&state, &level, &mut c) },
        NH3D_OK
    );
}

/// Every documented status has its own name, and only those do (the
/// proptest above rarely draws the small codes themselves).
#[test]
fn every_documented_status_has_a_name() {
    let name = |s: Nh3dStatus| {
        // SAFETY: nh3d_status_name returns a static NUL-terminated string.
        unsafe { core::ffi::CStr::from_ptr(nh3d_status_name(s)) }
            .to_str()
            .unwrap()
            .to_owned()
    };
    assert_eq!(name(NH3D_OUTSIDE_F32_REGION), "outside-f32-region");
    assert_eq!(name(NH3D_OUT_OF_RANGE), "out-of-range");
    let mut names: Vec<String> = (-5..=30).map(name).filter(|n| n != "unknown").collect();
    let count = names.len();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), count, "two statuses share a name");
    assert_eq!(count, 13, "{names:?}");
}
