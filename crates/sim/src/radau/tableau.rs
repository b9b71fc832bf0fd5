//! Radau IIA of order 5 (3 stages; Hairer & Wanner, *Solving ODEs II*,
//! Table IV.5.6 and §IV.8): nodes, the transformation that block-diagonalises
//! `A^{-1}`, the error-estimate weights and the collocation polynomial.
//! The transformation matrices are SciPy's `radau.py` (eigenvectors scaled
//! differently from `radau5.f`'s `T`, `TI`; any scaling with `TI A^{-1} T`
//! block-diagonal works); the test below checks them against the closed
//! form of `A`.

// SciPy's decimal literals are kept verbatim.
#![allow(clippy::excessive_precision)]

/// Nodes `c_1 = (4 - sqrt 6) / 10`, `c_2 = (4 + sqrt 6) / 10` (`c_3 = 1`).
pub(super) const C1: f64 = 0.155_051_025_721_682_22;
pub(super) const C2: f64 = 0.644_948_974_278_317_8;
/// The real eigenvalue of `A^{-1}`: `3 + 3^(2/3) - 3^(1/3)`.
pub(super) const MU_REAL: f64 = 3.637_834_252_744_496;
/// The complex pair of `A^{-1}`: `MU_RE +- i MU_IM`,
/// `MU_RE = 3 + (3^(1/3) - 3^(2/3)) / 2`, `MU_IM = -(3^(5/6) + 3^(7/6)) / 2`.
pub(super) const MU_RE: f64 = 2.681_082_873_627_752_3;
pub(super) const MU_IM: f64 = -3.050_430_199_247_411;
/// `Z = T W` (stage increments from the transformed ones).
pub(super) const T: [[f64; 3]; 3] = [
    [
        0.094_438_762_488_975_24,
        -0.141_255_295_020_954_21,
        0.030_029_194_105_147_42,
    ],
    [
        0.250_213_122_965_333_32,
        0.204_129_352_293_799_94,
        -0.382_942_112_757_261_92,
    ],
    [1.0, 1.0, 0.0],
];
/// `W = TI Z`, `TI = T^{-1}`.
pub(super) const TI: [[f64; 3]; 3] = [
    [
        4.178_718_591_551_904_28,
        0.327_682_820_761_062_37,
        0.523_376_445_499_449_51,
    ],
    [
        -4.178_718_591_551_904_28,
        -0.327_682_820_761_062_37,
        0.476_623_554_500_550_44,
    ],
    [
        0.502_872_634_945_786_82,
        -2.571_926_949_855_605_22,
        0.596_039_204_828_224_92,
    ],
];
/// Error-estimate weights `(-13 - 7 sqrt 6, -13 + 7 sqrt 6, -1) / 3`
/// (`radau5.f`'s `DD1..DD3`, §IV.8 (8.19)).
pub(super) const E: [f64; 3] = [
    -10.048_809_399_827_414,
    1.382_142_733_160_748,
    -0.333_333_333_333_333_3,
];
/// The collocation polynomial of a step in power form:
/// `y(t_old + s h) = y_old + sum_k Q_k s^(k+1)` with `Q = Z^T P`.
pub(super) const P: [[f64; 3]; 3] = [
    [
        10.048_809_399_827_414,
        -25.629_591_447_076_64,
        15.580_782_047_249_224,
    ],
    [
        -1.382_142_733_160_748,
        10.296_258_113_743_303,
        -8.914_115_380_582_556,
    ],
    [
        0.333_333_333_333_333_3,
        -2.666_666_666_666_666_5,
        3.333_333_333_333_333_5,
    ],
];

#[cfg(test)]
mod tests {
    use super::*;

    type M3 = [[f64; 3]; 3];

    fn mul(a: &M3, b: &M3) -> M3 {
        let mut r = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                r[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        r
    }

    /// Radau IIA's `A` in closed form (Hairer & Wanner II, Table IV.5.6).
    fn radau_a() -> M3 {
        let s6 = 6f64.sqrt();
        [
            [
                (88.0 - 7.0 * s6) / 360.0,
                (296.0 - 169.0 * s6) / 1800.0,
                (-2.0 + 3.0 * s6) / 225.0,
            ],
            [
                (296.0 + 169.0 * s6) / 1800.0,
                (88.0 + 7.0 * s6) / 360.0,
                (-2.0 - 3.0 * s6) / 225.0,
            ],
            [(16.0 - s6) / 36.0, (16.0 + s6) / 36.0, 1.0 / 9.0],
        ]
    }

    /// The block that `TI A^{-1} T` must equal (the real eigenvalue, and the
    /// complex pair as the real 2 x 2 block of multiplication by
    /// `MU_RE + i MU_IM`); checked as `A T block = T`.
    fn block() -> M3 {
        [
            [MU_REAL, 0.0, 0.0],
            [0.0, MU_RE, -MU_IM],
            [0.0, MU_IM, MU_RE],
        ]
    }

    fn max_diff(a: &M3, b: &M3) -> f64 {
        let mut d = 0.0f64;
        for i in 0..3 {
            for j in 0..3 {
                d = d.max((a[i][j] - b[i][j]).abs());
            }
        }
        d
    }

    #[test]
    fn transformation_block_diagonalises_a_inverse() {
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(max_diff(&mul(&T, &TI), &id) < 1e-14);
        let lhs = mul(&mul(&radau_a(), &T), &block());
        assert!(max_diff(&lhs, &T) < 1e-13, "A T block != T");
    }

    #[test]
    fn a_wrong_eigenvalue_fails_the_check() {
        let mut b = block();
        b[1][2] = -b[1][2];
        let lhs = mul(&mul(&radau_a(), &T), &b);
        assert!(max_diff(&lhs, &T) > 1e-3);
    }

    #[test]
    fn constants_match_their_closed_forms() {
        let s6 = 6f64.sqrt();
        let c = 3f64.cbrt();
        assert!((C1 - (4.0 - s6) / 10.0).abs() < 1e-16);
        assert!((C2 - (4.0 + s6) / 10.0).abs() < 1e-16);
        assert!((MU_REAL - (3.0 + c * c - c)).abs() < 1e-14);
        assert!((MU_RE - (3.0 + 0.5 * (c - c * c))).abs() < 1e-14);
        assert!((MU_IM + 0.5 * (3f64.powf(5.0 / 6.0) + 3f64.powf(7.0 / 6.0))).abs() < 1e-14);
        assert!((E[0] - (-13.0 - 7.0 * s6) / 3.0).abs() < 1e-14);
        assert!((E[1] - (-13.0 + 7.0 * s6) / 3.0).abs() < 1e-14);
        // The collocation polynomial ends at y_old + Z_3: the rows of P sum to (0, 0, 1).
        for (k, row) in P.iter().enumerate() {
            let want = if k == 2 { 1.0 } else { 0.0 };
            assert!((row.iter().sum::<f64>() - want).abs() < 1e-13);
        }
    }
}
