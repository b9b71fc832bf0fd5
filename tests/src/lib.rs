//! Conformance suite for the nh3d control law.
//!
//! One generic suite ([`LawImpl`]) runs over both implementations: the
//! generated crate (`nh3d-generated`, printed from the proved IR) and the
//! hand-written reference (`nh3d-law`, typed from the paper). Each is compared
//! with the other and with 50-digit reference vectors made by the derivation
//! (`tests/data/golden_law.csv`, `python -m derive golden`).

pub mod single;

use approx::{AbsDiffEq, RelativeEq};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Spherical state `[rho, delta, gamma, zeta, theta]`.
pub type State = [f64; 5];
/// Gains `[k1, k2, k3, k4, k5]`.
pub type GainVec = [f64; 5];

/// The gains of the paper's simulation section (caption of fig:traj).
pub const PAPER_GAINS: GainVec = [0.6, 0.5, 0.25, 1.0, 0.5];

/// The common shape of both implementations, as plain arrays; errors are
/// reported by their kind string (`LawError::kind`), which both crates share.
pub trait LawImpl {
    /// Name used in reports.
    const NAME: &'static str;
    /// `[v, q, r_tilde, r]`.
    fn law(s: State, g: GainVec) -> Result<[f64; 4], &'static str>;
    /// `[e1, e2]`.
    fn errors(s: State, g: GainVec) -> Result<[f64; 2], &'static str>;
    /// V (eq:V_def).
    fn lyapunov(s: State, g: GainVec) -> Result<f64, &'static str>;
    /// W (eq:Vdo).
    fn decay(s: State, g: GainVec) -> Result<f64, &'static str>;
    /// Closed-loop spherical field.
    fn closed_loop_field(s: State, g: GainVec) -> Result<[f64; 5], &'static str>;
    /// Cartesian `[x, y, z, psi, theta]` and target -> spherical.
    fn cart_to_sph(c: [f64; 5], t: [f64; 5]) -> Result<State, &'static str>;
    /// Spherical and target -> Cartesian.
    fn sph_to_cart(s: State, t: [f64; 5]) -> Result<[f64; 5], &'static str>;
}

macro_rules! impl_law {
    ($ty:ident, $krate:ident, $name:literal) => {
        /// Adapter for one implementation.
        pub struct $ty;
        impl $ty {
            fn gains(g: GainVec) -> Result<$krate::Gains, &'static str> {
                $krate::Gains::new(g[0], g[1], g[2], g[3], g[4]).map_err(|e| e.kind())
            }
            fn state(s: State) -> $krate::Spherical {
                $krate::Spherical::from_array(s)
            }
            fn cart(c: [f64; 5]) -> $krate::Cartesian {
                $krate::Cartesian {
                    x: c[0],
                    y: c[1],
                    z: c[2],
                    psi: c[3],
                    theta: c[4],
                }
            }
            fn target(t: [f64; 5]) -> $krate::Target {
                $krate::Target {
                    x: t[0],
                    y: t[1],
                    z: t[2],
                    psi: t[3],
                    theta: t[4],
                }
            }
        }
        impl LawImpl for $ty {
            const NAME: &'static str = $name;
            fn law(s: State, g: GainVec) -> Result<[f64; 4], &'static str> {
                let u = $krate::law(&Self::state(s), &Self::gains(g)?).map_err(|e| e.kind())?;
                Ok([u.v, u.q, u.r_tilde, u.r])
            }
            fn errors(s: State, g: GainVec) -> Result<[f64; 2], &'static str> {
                let e = $krate::errors(&Self::state(s), &Self::gains(g)?).map_err(|e| e.kind())?;
                Ok([e.e1, e.e2])
            }
            fn lyapunov(s: State, g: GainVec) -> Result<f64, &'static str> {
                $krate::lyapunov(&Self::state(s), &Self::gains(g)?).map_err(|e| e.kind())
            }
            fn decay(s: State, g: GainVec) -> Result<f64, &'static str> {
                $krate::decay(&Self::state(s), &Self::gains(g)?).map_err(|e| e.kind())
            }
            fn closed_loop_field(s: State, g: GainVec) -> Result<[f64; 5], &'static str> {
                $krate::closed_loop_field(&Self::state(s), &Self::gains(g)?).map_err(|e| e.kind())
            }
            fn cart_to_sph(c: [f64; 5], t: [f64; 5]) -> Result<State, &'static str> {
                $krate::cartesian_to_spherical(&Self::cart(c), &Self::target(t))
                    .map(|s| s.to_array())
                    .map_err(|e| e.kind())
            }
            fn sph_to_cart(s: State, t: [f64; 5]) -> Result<[f64; 5], &'static str> {
                let c = $krate::spherical_to_cartesian(&Self::state(s), &Self::target(t))
                    .map_err(|e| e.kind())?;
                Ok([c.x, c.y, c.z, c.psi, c.theta])
            }
        }
    };
}

impl_law!(Generated, nh3d_generated, "generated");
impl_law!(Reference, nh3d_law, "reference");

/// Normwise relative error `||a - b||_inf / ||b||_inf` (absolute when `b = 0`).
pub fn normwise_rel(a: &[f64], b: &[f64]) -> f64 {
    let num = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    let den = b.iter().map(|y| y.abs()).fold(0.0, f64::max);
    if den == 0.0 {
        num
    } else {
        num / den
    }
}

/// A vector that `approx` compares normwise, so the suites state their
/// normwise tolerances through `approx`'s macros:
/// `relative_eq!(Normwise(a), Normwise(b), max_relative = tol)` holds exactly
/// when `normwise_rel(a, b) <= tol` (or `||a - b||_inf <= epsilon`, default
/// 0), and `abs_diff_eq!(Normwise(a), Normwise(b), epsilon = tol)` when
/// `||a - b||_inf <= tol`. Vectors of different lengths are never equal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normwise<'a>(pub &'a [f64]);

impl AbsDiffEq for Normwise<'_> {
    type Epsilon = f64;

    fn default_epsilon() -> f64 {
        0.0
    }

    fn abs_diff_eq(&self, other: &Self, epsilon: f64) -> bool {
        let diff = self
            .0
            .iter()
            .zip(other.0)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        self.0.len() == other.0.len() && diff <= epsilon
    }
}

impl RelativeEq for Normwise<'_> {
    fn default_relative_epsilon() -> f64 {
        0.0
    }

    fn default_max_relative() -> f64 {
        f64::EPSILON
    }

    fn relative_eq(&self, other: &Self, epsilon: f64, max_relative: f64) -> bool {
        self.abs_diff_eq(other, epsilon)
            || (self.0.len() == other.0.len() && normwise_rel(self.0, other.0) <= max_relative)
    }
}

/// The special values of e1, e2 the suite must cover (removable singularity of sigma).
pub const E_SPECIAL: [f64; 9] = [0.0, 1e-16, -1e-16, 1e-12, -1e-12, 1e-8, -1e-8, 1e-4, -1e-4];

/// What kind of state a sample is (for the worst-case reports).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// rho in [0, 100], |delta|, |gamma|, |theta| <= 20, |zeta| <= pi/2 - 1e-9.
    Generic,
    /// cos(zeta) between 1e-9 and 1e-1: close to the singular set.
    Shell,
    /// e1, e2 in [`E_SPECIAL`].
    ESpecial,
}

/// A seeded sample of states covering D, with the paper's gains for two
/// thirds of them and log-uniform gains in [0.1, 10] otherwise.
pub fn sample(n: usize, seed: u64) -> Vec<(Kind, State, GainVec)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let half_pi = core::f64::consts::FRAC_PI_2;
    (0..n)
        .map(|i| {
            let gains = if i % 3 == 0 {
                core::array::from_fn(|_| 10f64.powf(rng.random_range(-1.0..1.0)))
            } else {
                PAPER_GAINS
            };
            let kind = [Kind::Generic, Kind::Shell, Kind::ESpecial][i % 3];
            let rho = if rng.random_bool(0.05) {
                0.0
            } else if rng.random_bool(0.5) {
                rng.random_range(0.0..100.0)
            } else {
                10f64.powf(rng.random_range(-6.0..2.0))
            };
            let mut delta = rng.random_range(-20.0..20.0);
            let mut gamma = rng.random_range(-20.0..20.0);
            let mut theta = rng.random_range(-20.0..20.0);
            let mut zeta = rng.random_range(-1.0..1.0) * (half_pi - 1e-9);
            match kind {
                Kind::Generic => {}
                Kind::Shell => {
                    let margin = 10f64.powf(rng.random_range(-9.0..-1.0));
                    zeta = if rng.random_bool(0.5) {
                        half_pi - margin
                    } else {
                        margin - half_pi
                    };
                }
                Kind::ESpecial => {
                    let (k2, k3) = (gains[1], gains[2]);
                    if rng.random_bool(0.1) {
                        delta = 0.0;
                        gamma = 0.0;
                    } else {
                        gamma =
                            -(k2 * delta * zeta.cos()).atan() + E_SPECIAL[rng.random_range(0..9)];
                    }
                    let n = (k2 * delta * zeta.cos()).hypot(1.0);
                    let eta = (k3 * zeta.sin() + zeta.tan()) / n;
                    theta = -eta.atan() + E_SPECIAL[rng.random_range(0..9)];
                }
            }
            (kind, [rho, delta, gamma, zeta, theta], gains)
        })
        .collect()
}

/// One row of `tests/data/golden_law.csv`.
#[derive(Clone, Debug)]
pub struct Golden {
    /// Sample kind written by the derivation.
    pub kind: String,
    /// State.
    pub state: State,
    /// Gains.
    pub gains: GainVec,
    /// `[v, q, r_tilde, r]` at 50 digits, rounded to f64.
    pub inputs: [f64; 4],
    /// V.
    pub v_lyap: f64,
    /// `[e1, e2]`.
    pub errors: [f64; 2],
}

/// Parse the golden CSV (header `kind,rho,...,e2`; `#` lines are comments).
pub fn load_golden(text: &str) -> Result<Vec<Golden>, String> {
    let mut rows = Vec::new();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header = lines.next().ok_or("empty golden file")?;
    if !header.starts_with("kind,rho,delta,gamma,zeta,theta,k1") {
        return Err(format!("unexpected golden header: {header}"));
    }
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 18 {
            return Err(format!(
                "golden row {}: {} fields, expected 18",
                i + 1,
                f.len()
            ));
        }
        let num = |j: usize| -> Result<f64, String> {
            f[j].parse::<f64>()
                .map_err(|e| format!("golden row {}, field {j}: {e}", i + 1))
        };
        rows.push(Golden {
            kind: f[0].to_string(),
            state: [num(1)?, num(2)?, num(3)?, num(4)?, num(5)?],
            gains: [num(6)?, num(7)?, num(8)?, num(9)?, num(10)?],
            inputs: [num(11)?, num(12)?, num(13)?, num(14)?],
            v_lyap: num(15)?,
            errors: [num(16)?, num(17)?],
        });
    }
    Ok(rows)
}

/// The committed golden vectors.
pub fn golden() -> Vec<Golden> {
    let text = include_str!("../data/golden_law.csv");
    load_golden(text).unwrap_or_else(|e| panic!("tests/data/golden_law.csv: {e}"))
}

#[cfg(test)]
mod tests {
    use super::{normwise_rel, Normwise};
    use approx::{abs_diff_eq, relative_eq};

    /// `Normwise` is `normwise_rel <= tol` on both sides of the bound, absolute
    /// against a zero vector, and refuses a wrong vector or a length mismatch.
    #[test]
    fn normwise_comparison_is_normwise_rel() {
        let b = [2.0, -4.0, 1.0];
        let a = [2.0, -4.0 + 4e-10, 1.0]; // normwise_rel = 1e-10 (to rounding)
        let rel = normwise_rel(&a, &b);
        assert!(relative_eq!(Normwise(&a), Normwise(&b), max_relative = rel));
        assert!(!relative_eq!(
            Normwise(&a),
            Normwise(&b),
            max_relative = rel * (1.0 - 1e-6)
        ));
        let wrong = [2.0, -4.0, 1.0 + 1e-6];
        assert!(!relative_eq!(
            Normwise(&wrong),
            Normwise(&b),
            max_relative = 1e-10
        ));
        let zero = [0.0; 3];
        let small = [0.0, 1e-12, 0.0];
        assert!(relative_eq!(
            Normwise(&small),
            Normwise(&zero),
            max_relative = 1e-12
        ));
        assert!(!relative_eq!(
            Normwise(&small),
            Normwise(&zero),
            max_relative = 1e-13
        ));
        assert!(abs_diff_eq!(Normwise(&a), Normwise(&b), epsilon = 4.1e-10));
        assert!(!abs_diff_eq!(Normwise(&a), Normwise(&b), epsilon = 3.9e-10));
        assert!(!relative_eq!(
            Normwise(&b[..2]),
            Normwise(&b),
            max_relative = 1.0
        ));
    }
}
