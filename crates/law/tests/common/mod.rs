//! Shared test helpers: a tiny seeded RNG and a finite-difference gradient.
#![allow(dead_code)]

use nh3d_law::{Gains, Spherical};

/// SplitMix64: a small, well-known, seedable generator (reproducible runs).
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// A random state in the interior of the domain: rho in [0, 5] (10 % exactly
/// 0), delta, gamma, theta in [-7, 7] (beyond +-2 pi), |zeta| <= 1.3
/// (tan zeta up to 3.6).
pub fn random_state(rng: &mut Rng) -> Spherical {
    let rho = if rng.unit() < 0.1 {
        0.0
    } else {
        rng.range(0.0, 5.0)
    };
    Spherical {
        rho,
        delta: rng.range(-7.0, 7.0),
        gamma: rng.range(-7.0, 7.0),
        zeta: rng.range(-1.3, 1.3),
        theta: rng.range(-7.0, 7.0),
    }
}

/// Half the time the paper's gains, otherwise each gain in [0.1, 3].
pub fn random_gains(rng: &mut Rng) -> Gains {
    if rng.unit() < 0.5 {
        Gains::PAPER
    } else {
        Gains::new(
            rng.range(0.1, 3.0),
            rng.range(0.1, 3.0),
            rng.range(0.1, 3.0),
            rng.range(0.1, 3.0),
            rng.range(0.1, 3.0),
        )
        .unwrap()
    }
}

/// Gradient of `f` at `x` by 5-point finite differences (error O(h^4)),
/// fixed step `h = 2.5e-4` (the angles' derivatives do not scale with their
/// size; V is exactly quadratic in rho). Component 0 (rho) uses the one-sided
/// forward 5-point stencil when `rho < 2 h` (V is only defined for rho >= 0).
pub fn fd_gradient(f: impl Fn(&[f64; 5]) -> f64, x: &[f64; 5]) -> [f64; 5] {
    let mut g = [0.0; 5];
    for i in 0..5 {
        let h = 2.5e-4;
        let at = |k: f64| {
            let mut y = *x;
            y[i] += k * h;
            f(&y)
        };
        g[i] = if i == 0 && x[0] < 2.0 * h {
            (-25.0 * at(0.0) + 48.0 * at(1.0) - 36.0 * at(2.0) + 16.0 * at(3.0) - 3.0 * at(4.0))
                / (12.0 * h)
        } else {
            (at(-2.0) - 8.0 * at(-1.0) + 8.0 * at(1.0) - at(2.0)) / (12.0 * h)
        };
    }
    g
}
