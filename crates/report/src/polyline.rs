//! Polylines for plotters' integer pixel grid.
//!
//! Plotters hands every backend integer pixel coordinates. A densely
//! sampled trajectory (3000 rows over a few hundred pixels) then moves by a
//! fraction of a pixel per row: each point is rounded to its pixel, and the
//! polyline through the rounded points zigzags by up to a pixel at every
//! step, a saw-tooth that reads as noise in a smooth path. The cure is at
//! that cause: draw only points at least a few pixels apart, so the ±0.5 px
//! rounding turns a segment by a few degrees at most.

/// Least distance between drawn points, in pixels.
pub const MIN_SEGMENT_PX: f64 = 6.0;

/// The points of `points` to draw: the first, every next point at least
/// `min_px` pixels (by `to_pixel`, the chart's own projection) from the last
/// one kept, and the last (in place of a kept point closer than `min_px`). Non-finite points are dropped.
pub fn thin_for_pixels<P: Copy>(
    points: impl IntoIterator<Item = P>,
    to_pixel: impl Fn(&P) -> (i32, i32),
    min_px: f64,
    is_finite: impl Fn(&P) -> bool,
) -> Vec<P> {
    let mut kept: Vec<P> = Vec::new();
    let mut last_px: Option<(i32, i32)> = None;
    let mut pending: Option<P> = None;
    for p in points.into_iter().filter(|p| is_finite(p)) {
        let px = to_pixel(&p);
        match last_px {
            Some((x0, y0)) => {
                let (dx, dy) = (f64::from(px.0 - x0), f64::from(px.1 - y0));
                if dx.hypot(dy) >= min_px {
                    kept.push(p);
                    last_px = Some(px);
                    pending = None;
                } else {
                    pending = Some(p);
                }
            }
            None => {
                kept.push(p);
                last_px = Some(px);
            }
        }
    }
    if let Some(p) = pending {
        // End exactly at the last point without a stub segment: it takes
        // the place of the last kept point (unless that is the first).
        if kept.len() > 1 {
            kept.pop();
        }
        kept.push(p);
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Largest turn (radians) between consecutive segments of the polyline
    /// through the rounded pixels of `pts`.
    fn max_turn(px: &[(i32, i32)]) -> f64 {
        let seg: Vec<(f64, f64)> = px
            .windows(2)
            .map(|w| (f64::from(w[1].0 - w[0].0), f64::from(w[1].1 - w[0].1)))
            .filter(|d| d.0 != 0.0 || d.1 != 0.0)
            .collect();
        seg.windows(2)
            .map(|w| {
                let (a, b) = (w[0], w[1]);
                let cross = a.0 * b.1 - a.1 * b.0;
                let dot = a.0 * b.0 + a.1 * b.1;
                cross.atan2(dot).abs()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_densely_sampled_arc_draws_without_saw_tooth() {
        // A quarter circle of radius 300 px in 3000 samples: 0.16 px apart.
        #[allow(clippy::cast_possible_truncation)]
        let to_px = |p: &(f64, f64)| (p.0.round() as i32, p.1.round() as i32);
        let arc: Vec<(f64, f64)> = (0..=3000)
            .map(|k| {
                let a = std::f64::consts::FRAC_PI_2 * f64::from(k) / 3000.0;
                (300.0 * a.cos(), 300.0 * a.sin())
            })
            .collect();
        let raw: Vec<(i32, i32)> = arc.iter().map(to_px).collect();
        // Rounded, the raw polyline turns by 90 degrees at pixel steps.
        assert!(max_turn(&raw) > 1.0, "{}", max_turn(&raw));
        let thin = thin_for_pixels(arc.iter().copied(), to_px, MIN_SEGMENT_PX, |p| {
            p.0.is_finite()
        });
        let px: Vec<(i32, i32)> = thin.iter().map(to_px).collect();
        assert!(max_turn(&px) < 0.45, "{}", max_turn(&px));
        assert_eq!(thin.first(), arc.first());
        assert_eq!(thin.last(), arc.last());
    }

    #[test]
    fn non_finite_points_are_dropped() {
        #[allow(clippy::cast_possible_truncation)]
        let to_px = |p: &f64| (*p as i32, 0);
        let v = thin_for_pixels([0.0, f64::NAN, 10.0], to_px, 3.0, |p| p.is_finite());
        assert_eq!(v, [0.0, 10.0]);
    }
}
