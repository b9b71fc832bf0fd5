//! Accuracy of the single-precision law (`nh3d_generated::single`).
//!
//! The error measured is the normwise relative error of `(v, q, r_tilde)`
//! ([`crate::normwise_rel`], max norm) of the `f32` law against the exact law
//! **at the same `f32` inputs**: rounding the inputs to `f32` is the user's
//! choice of number format, not an error of the evaluation, so the reference
//! is evaluated at the `f32` state widened exactly to `f64`.
//!
//! The reference there is the `f64` generated law. That is trusted by
//! measurement, not by assumption: against the 50-digit vectors
//! (`tests/data/golden_law.csv`) its normwise error is below 1e-13 over the
//! whole golden set (`conformance.rs`), and `tests/tests/single.rs` re-measures
//! it inside the f32 region and requires it to be at least [`REFERENCE_MARGIN`]
//! times below `ERROR_BOUND` -- so its own error cannot hide or fake an `f32`
//! error of the size the bound is about.

use nh3d_generated::single;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{golden, sample, GainVec, State, E_SPECIAL, PAPER_GAINS};

/// How far below `single::ERROR_BOUND` the `f64` reference's own error (against
/// the 50-digit vectors, inside the region) must be.
pub const REFERENCE_MARGIN: f64 = 1e6;

/// A state and gains rounded to `f32` (round to nearest).
#[must_use]
pub fn to_f32(s: State, g: GainVec) -> ([f32; 5], [f32; 5]) {
    #[allow(clippy::cast_possible_truncation)] // rounding to f32 is the point
    let r = |a: [f64; 5]| a.map(|x| x as f32);
    (r(s), r(g))
}

/// The `f32` inputs widened exactly to `f64`.
#[must_use]
pub fn widen(s: [f32; 5], g: [f32; 5]) -> (State, GainVec) {
    (s.map(f64::from), g.map(f64::from))
}

/// `(v, q, r_tilde)` of the `f64` law (unchecked core) at the `f32` inputs.
#[must_use]
pub fn reference(s: [f32; 5], g: [f32; 5]) -> [f64; 3] {
    let (s, g) = widen(s, g);
    let o = nh3d_generated::raw::law(s[0], s[1], s[2], s[3], s[4], g[0], g[1], g[2], g[3], g[4]);
    [o.v, o.q, o.r_tilde]
}

/// `(v, q, r_tilde)` of the unchecked `f32` core, widened to `f64`.
#[must_use]
pub fn raw_f32(s: [f32; 5], g: [f32; 5]) -> [f64; 3] {
    let o = single::raw::law(s[0], s[1], s[2], s[3], s[4], g[0], g[1], g[2], g[3], g[4]);
    [o.v, o.q, o.r_tilde].map(f64::from)
}

/// The error of `(v, q, r_tilde)` against [`reference()`], as
/// `single::ERROR_BOUND` is stated: `max |u32 - u| / max(max |u|, floor)`
/// with `floor = single::ERROR_FLOOR * single::accuracy_scale(state, gains)`;
/// infinite when the `f32` result is not finite.
#[must_use]
pub fn error(u32: [f64; 3], reference: [f64; 3], floor: f64) -> f64 {
    if !u32.iter().all(|x| x.is_finite()) {
        return f64::INFINITY;
    }
    let max_abs = |v: &mut dyn Iterator<Item = f64>| v.fold(0.0f64, |m, x| m.max(x.abs()));
    let diff = max_abs(&mut u32.iter().zip(&reference).map(|(a, b)| a - b));
    let size = max_abs(&mut reference.iter().copied());
    diff / size.max(floor)
}

/// The floor of [`error`] at the `f32` inputs.
#[must_use]
pub fn floor(s: [f32; 5], g: [f32; 5]) -> f64 {
    single::ERROR_FLOOR * single::accuracy_scale(&spherical(s), &gains(g))
}

fn spherical(s: [f32; 5]) -> single::Spherical {
    single::Spherical::from_array(s)
}

fn gains(g: [f32; 5]) -> single::Gains {
    single::Gains {
        k1: g[0],
        k2: g[1],
        k3: g[2],
        k4: g[3],
        k5: g[4],
    }
}

/// The unchecked `f32` core's error at `(s, g)` (rounded to `f32` first),
/// or `None` where the reference itself is not finite.
#[must_use]
pub fn raw_error(s: State, g: GainVec) -> Option<f64> {
    let (s, g) = to_f32(s, g);
    let r = reference(s, g);
    r.iter()
        .all(|x| x.is_finite())
        .then(|| error(raw_f32(s, g), r, floor(s, g)))
}

/// What the checked law would answer with `region` in place of
/// `single::REGION`: the region's check, then the unchecked core (for the
/// companion test: a region set too wide must be caught by the bound).
///
/// # Errors
/// The kind of the `LawError`, or `"non-finite-output"`.
pub fn checked_in(
    region: &single::F32Region,
    s: [f32; 5],
    g: [f32; 5],
) -> Result<[f64; 3], &'static str> {
    region
        .check(&spherical(s), &gains(g))
        .map_err(|e| e.kind())?;
    let u = raw_f32(s, g);
    if u.iter().all(|x| x.is_finite()) {
        Ok(u)
    } else {
        Err("non-finite-output")
    }
}

/// The checked single-precision law as arrays: `Ok((v, q, r_tilde))` or the
/// error kind.
///
/// # Errors
/// The kind of the `LawError`.
pub fn checked(s: [f32; 5], g: [f32; 5]) -> Result<[f64; 3], &'static str> {
    let u = single::law(&spherical(s), &gains(g)).map_err(|e| e.kind())?;
    Ok([u.v, u.q, u.r_tilde].map(f64::from))
}

/// What a point of the dense sweep stresses (for the per-kind worst cases).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SweepKind {
    /// `|tan zeta|` log-uniform in `[1e-4, 1e8]`: through the region's edge
    /// toward the barrier.
    TowardBarrier,
    /// `e1`, `e2` set to tiny values (`E_SPECIAL`), `delta = gamma = 0` in a
    /// tenth of them.
    TinyErrors,
    /// `rho` log-uniform in `[1e-8, 1e6]` (and `rho = 0`).
    RangeDecades,
    /// Close to the equilibrium: `rho` log-uniform in `[1e-9, 1e-2]` (and
    /// `rho = 0`) with tiny `e1`, `e2` as in [`SweepKind::TinyErrors`], where
    /// every output is tiny and the floor of [`error`] decides.
    NearEquilibrium,
    /// `|delta|`, `|gamma|`, `|theta|` log-uniform up to `1e4`.
    LargeAngles,
    /// Every gain log-uniform in `[1e-3, 1e3]`.
    RandomGains,
}

/// The sweep kinds, in the order [`dense_sweep`] cycles through them.
pub const SWEEP_KINDS: [SweepKind; 6] = [
    SweepKind::TowardBarrier,
    SweepKind::TinyErrors,
    SweepKind::RangeDecades,
    SweepKind::NearEquilibrium,
    SweepKind::LargeAngles,
    SweepKind::RandomGains,
];

/// A seeded dense sweep of D aimed at the `f32` law's weak spots. Each point
/// also has a random `tan zeta` (log-uniform in `[1e-4, 1e4]` outside
/// [`SweepKind::TowardBarrier`]) so that every kind crosses the region's
/// `zeta` edge.
#[must_use]
pub fn dense_sweep(n: usize, seed: u64) -> Vec<(SweepKind, State, GainVec)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let log_uniform = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| {
        10f64.powf(rng.random_range(lo.log10()..hi.log10()))
    };
    (0..n)
        .map(|i| {
            let kind = SWEEP_KINDS[i % SWEEP_KINDS.len()];
            let sign = |rng: &mut ChaCha8Rng| if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let gains: GainVec = match kind {
                SweepKind::RandomGains => {
                    core::array::from_fn(|_| log_uniform(&mut rng, 1e-3, 1e3))
                }
                _ if rng.random_bool(0.5) => {
                    core::array::from_fn(|_| log_uniform(&mut rng, 0.1, 10.0))
                }
                _ => PAPER_GAINS,
            };
            let tan_zeta = match kind {
                SweepKind::TowardBarrier => log_uniform(&mut rng, 1e-4, 1e8),
                _ => log_uniform(&mut rng, 1e-4, 1e4),
            };
            let zeta = sign(&mut rng) * tan_zeta.atan();
            let rho = match kind {
                SweepKind::RangeDecades if rng.random_bool(0.05) => 0.0,
                SweepKind::RangeDecades => log_uniform(&mut rng, 1e-8, 1e6),
                SweepKind::NearEquilibrium if rng.random_bool(0.1) => 0.0,
                SweepKind::NearEquilibrium => log_uniform(&mut rng, 1e-9, 1e-2),
                _ => log_uniform(&mut rng, 1e-3, 1e2),
            };
            let angle = |rng: &mut ChaCha8Rng| match kind {
                SweepKind::LargeAngles => sign(rng) * log_uniform(rng, 1e-2, 1e4),
                _ => rng.random_range(-20.0..20.0),
            };
            let mut delta = angle(&mut rng);
            let mut gamma = angle(&mut rng);
            let mut theta = angle(&mut rng);
            if matches!(kind, SweepKind::TinyErrors | SweepKind::NearEquilibrium) {
                let (k2, k3) = (gains[1], gains[2]);
                if rng.random_bool(0.1) {
                    delta = 0.0;
                    gamma = 0.0;
                } else {
                    gamma = -(k2 * delta * zeta.cos()).atan() + E_SPECIAL[rng.random_range(0..9)];
                }
                let n = (k2 * delta * zeta.cos()).hypot(1.0);
                let eta = (k3 * zeta.sin() + zeta.tan()) / n;
                theta = -eta.atan() + E_SPECIAL[rng.random_range(0..9)];
            }
            (kind, [rho, delta, gamma, zeta, theta], gains)
        })
        .collect()
}

/// One test set: a name and its points (f64; rounded to f32 where measured).
pub type TestSet = (&'static str, Vec<(State, GainVec)>);

/// The test sets of the f32 accuracy claim: the golden vectors, a
/// conformance sample of 200,000 states, and the dense sweep (600,000
/// points) split by kind. `tests/tests/single.rs` and the `f32_map` bench
/// measure the same sets.
#[must_use]
pub fn test_sets() -> Vec<TestSet> {
    let golden_points = golden().into_iter().map(|r| (r.state, r.gains)).collect();
    let conformance = sample(200_000, 0x5eed_0f32)
        .into_iter()
        .map(|(_, s, g)| (s, g))
        .collect();
    let mut sets: Vec<TestSet> = vec![
        ("golden vectors", golden_points),
        ("conformance sample", conformance),
    ];
    let sweep = dense_sweep(600_000, 0x5eed_5f32);
    for kind in [
        SweepKind::TowardBarrier,
        SweepKind::TinyErrors,
        SweepKind::RangeDecades,
        SweepKind::NearEquilibrium,
        SweepKind::LargeAngles,
        SweepKind::RandomGains,
    ] {
        let name = match kind {
            SweepKind::TowardBarrier => "sweep: toward the barrier",
            SweepKind::TinyErrors => "sweep: tiny e1, e2",
            SweepKind::RangeDecades => "sweep: rho decades",
            SweepKind::NearEquilibrium => "sweep: near the equilibrium",
            SweepKind::LargeAngles => "sweep: large angles",
            SweepKind::RandomGains => "sweep: random gains",
        };
        let points = sweep
            .iter()
            .filter(|(k, _, _)| *k == kind)
            .map(|(_, s, g)| (*s, *g))
            .collect();
        sets.push((name, points));
    }
    sets
}

/// What a law answered over a test set.
#[derive(Debug, Default)]
pub struct Tally {
    /// `Ok` answers (each measured).
    pub ok: usize,
    /// `outside-f32-region` refusals.
    pub outside_region: usize,
    /// Other refusals (outside D, non-finite output, ...).
    pub other_errors: usize,
    /// The worst [`error`] of an `Ok` answer.
    pub worst: f64,
    /// Where (the `f32` state and gains).
    pub worst_at: Option<([f32; 5], [f32; 5])>,
}

/// Runs `law` over a test set: every `Ok` is measured against the `f64`
/// reference at the same `f32` inputs.
#[must_use]
pub fn tally(
    points: &[(State, GainVec)],
    law: impl Fn([f32; 5], [f32; 5]) -> Result<[f64; 3], &'static str>,
) -> Tally {
    let mut t = Tally::default();
    for &(s, g) in points {
        let (s, g) = to_f32(s, g);
        match law(s, g) {
            Ok(u) => {
                t.ok += 1;
                let e = error(u, reference(s, g), floor(s, g));
                if e > t.worst || e.is_nan() {
                    t.worst = e;
                    t.worst_at = Some((s, g));
                }
            }
            Err("outside-f32-region") => t.outside_region += 1,
            Err(_) => t.other_errors += 1,
        }
    }
    t
}
