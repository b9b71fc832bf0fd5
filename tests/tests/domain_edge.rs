//! The domain check near `|zeta| = pi/2`: the generated crate skips the
//! cosine below `pi/2 - 1e-11` (a fast path), the hand-written law always
//! computes it. Both must accept exactly the documented domain
//! `|zeta| < pi/2 and cos(zeta) > COS_ZETA_MIN`, at every float in the
//! windows around the fast-path threshold, around `acos(COS_ZETA_MIN)` and
//! just below `pi/2`.

use core::f64::consts::FRAC_PI_2;

fn documented(zeta: f64) -> bool {
    // libm's cosine, the one the generated check uses (std's may differ in
    // the last bit).
    zeta.abs() < FRAC_PI_2 && libm::cos(zeta) > nh3d_generated::COS_ZETA_MIN
}

fn state(zeta: f64) -> nh3d_generated::Spherical {
    nh3d_generated::Spherical {
        rho: 1.0,
        delta: 0.3,
        gamma: -0.2,
        zeta,
        theta: 0.1,
    }
}

/// `n` consecutive floats on each side of `x`.
fn window(x: f64, n: u64) -> impl Iterator<Item = f64> {
    let b = x.to_bits();
    (b - n..=b + n).map(f64::from_bits)
}

/// The zetas examined: +-ulp windows at the three edges, both signs.
fn edge_zetas() -> Vec<f64> {
    let acos_min = FRAC_PI_2 - nh3d_generated::COS_ZETA_MIN; // cos(pi/2 - e) ~ e
    let mut out = Vec::new();
    for centre in [FRAC_PI_2 - 1e-11, acos_min, FRAC_PI_2 - 1e-15] {
        for z in window(centre, 2_000) {
            out.push(z);
            out.push(-z);
        }
    }
    out
}

fn accepts_generated(zeta: f64) -> bool {
    nh3d_generated::lyapunov(&state(zeta), &nh3d_generated::Gains::PAPER).is_ok()
}

#[test]
fn generated_accepts_exactly_the_documented_domain_at_the_edges() {
    let zetas = edge_zetas();
    let (mut inside, mut outside) = (0, 0);
    for &z in &zetas {
        let want = documented(z);
        assert_eq!(accepts_generated(z), want, "zeta = {z:e}");
        if want {
            inside += 1;
        } else {
            outside += 1;
        }
    }
    // The windows straddle the edge: both verdicts occur.
    assert!(
        inside > 1000 && outside > 1000,
        "{inside} inside, {outside} outside"
    );
}

#[test]
fn generated_and_reference_agree_at_the_edges() {
    let g = nh3d_law::Gains::PAPER;
    for z in edge_zetas() {
        let s = nh3d_law::Spherical {
            rho: 1.0,
            delta: 0.3,
            gamma: -0.2,
            zeta: z,
            theta: 0.1,
        };
        assert_eq!(
            accepts_generated(z),
            nh3d_law::law(&s, &g).is_ok(),
            "zeta = {z:e}"
        );
    }
}

/// Companion: the windows are sensitive. A fast path with a threshold too
/// close to `pi/2` (past `acos(COS_ZETA_MIN)`) would accept states the
/// documented domain rejects, and these windows contain such states.
#[test]
fn a_too_loose_fast_threshold_would_be_caught() {
    let too_loose = FRAC_PI_2 - 1e-14;
    let wrong = |z: f64| z.abs() < too_loose || documented(z);
    let caught = edge_zetas()
        .into_iter()
        .filter(|&z| wrong(z) != documented(z))
        .count();
    assert!(
        caught > 0,
        "no zeta in the windows tells the thresholds apart"
    );
}
