//! The seeded scenario set: one list of initial conditions shared by every
//! candidate.

use nh3d_generated::{cartesian_to_spherical, Cartesian, Target};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::config::{Range, Region};
use crate::SelectError;

/// One initial condition.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Start {
    /// Index in the scenario set.
    pub index: usize,
    /// Which part of the region.
    pub part: PartId,
    /// Spherical state `[rho, delta, gamma, zeta, theta]`.
    pub ic: [f64; 5],
}

/// Identifies a region part.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PartId {
    /// `"spherical"`, `"cartesian"` or `"shell"`.
    pub kind: &'static str,
    /// Index among the parts of that kind.
    pub index: usize,
}

fn uni(rng: &mut ChaCha8Rng, r: Range) -> f64 {
    if r[0] == r[1] {
        r[0]
    } else {
        rng.random_range(r[0]..=r[1])
    }
}

fn log_uni(rng: &mut ChaCha8Rng, r: Range) -> f64 {
    uni(rng, [r[0].ln(), r[1].ln()]).exp()
}

/// Number of starts of each part (largest-remainder rounding of the weights).
fn counts(weights: &[f64], n: usize) -> Vec<usize> {
    let total: f64 = weights.iter().sum();
    let mut c = Vec::with_capacity(weights.len());
    let mut rem = Vec::with_capacity(weights.len());
    let mut used = 0;
    for w in weights {
        let exact = w / total * n as f64;
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let f = exact.floor() as usize;
        c.push(f);
        rem.push(exact - exact.floor());
        used += f;
    }
    let mut order: Vec<usize> = (0..weights.len()).collect();
    order.sort_by(|&a, &b| rem[b].total_cmp(&rem[a]).then(a.cmp(&b)));
    for &k in order.iter().cycle().take(n.saturating_sub(used)) {
        c[k] += 1;
    }
    c
}

/// Draws the scenario set: `region.samples` starts, split over the parts
/// in proportion to their weights (spherical boxes, then Cartesian boxes,
/// then shells, each in file order, contiguous index blocks). Start `i`
/// uses `ChaCha8Rng::seed_from_u64(seed)` with stream `i`, so the set
/// depends only on the region table.
///
/// # Errors
/// [`SelectError::Sampling`] if a Cartesian box produced no state in D
/// after 1000 draws.
pub fn draw(region: &Region) -> Result<Vec<Start>, SelectError> {
    let mut parts: Vec<(PartId, f64)> = Vec::new();
    for (i, b) in region.spherical.iter().enumerate() {
        parts.push((
            PartId {
                kind: "spherical",
                index: i,
            },
            b.weight,
        ));
    }
    for (i, b) in region.cartesian.iter().enumerate() {
        parts.push((
            PartId {
                kind: "cartesian",
                index: i,
            },
            b.weight,
        ));
    }
    for (i, b) in region.shell.iter().enumerate() {
        parts.push((
            PartId {
                kind: "shell",
                index: i,
            },
            b.weight,
        ));
    }
    let weights: Vec<f64> = parts.iter().map(|p| p.1).collect();
    let cnt = counts(&weights, region.samples);
    let mut out = Vec::with_capacity(region.samples);
    let mut index = 0usize;
    for ((part, _), n) in parts.iter().zip(cnt) {
        for k in 0..n {
            let mut rng = ChaCha8Rng::seed_from_u64(region.seed);
            rng.set_stream(index as u64);
            let ic = match part.kind {
                "spherical" => {
                    let b = &region.spherical[part.index];
                    let rho = log_uni(&mut rng, b.rho);
                    let delta = uni(&mut rng, b.delta);
                    let gamma = uni(&mut rng, b.gamma);
                    let zeta = match (b.zeta, b.tan_zeta) {
                        (Some(z), _) => uni(&mut rng, z),
                        (None, Some(t)) => uni(&mut rng, [t[0].atan(), t[1].atan()]),
                        (None, None) => 0.0,
                    };
                    let theta = uni(&mut rng, b.theta);
                    [rho, delta, gamma, zeta, theta]
                }
                "cartesian" => {
                    let b = &region.cartesian[part.index];
                    let mut found = None;
                    for _ in 0..1000 {
                        let c = Cartesian {
                            x: uni(&mut rng, b.x),
                            y: uni(&mut rng, b.y),
                            z: uni(&mut rng, b.z),
                            psi: uni(&mut rng, b.psi),
                            theta: uni(&mut rng, b.theta),
                        };
                        if let Ok(s) = cartesian_to_spherical(&c, &Target::ORIGIN) {
                            if s.rho > 0.0 {
                                found = Some(s.to_array());
                                break;
                            }
                        }
                    }
                    found.ok_or(SelectError::Sampling {
                        index,
                        message: format!(
                            "region.cartesian[{}]: no state in D after 1000 draws",
                            part.index
                        ),
                    })?
                }
                _ => {
                    let b = &region.shell[part.index];
                    let t = b.tan_zeta[k % b.tan_zeta.len()];
                    let rho = log_uni(&mut rng, b.rho);
                    let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                    [
                        rho,
                        uni(&mut rng, b.delta),
                        uni(&mut rng, b.gamma),
                        sign * t.atan(),
                        uni(&mut rng, b.theta),
                    ]
                }
            };
            out.push(Start {
                index,
                part: *part,
                ic,
            });
            index += 1;
        }
    }
    Ok(out)
}
