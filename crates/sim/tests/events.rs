//! Event location on the dense output.

use approx::{abs_diff_eq, assert_abs_diff_eq};
use nh3d_sim::{infallible, solve, Direction, Event, Grid, Options};
use std::f64::consts::PI;

fn oscillator(_t: f64, y: &[f64; 2]) -> [f64; 2] {
    [y[1], -y[0]]
}

#[test]
fn cos_crossing_zero_located_to_1e_10() {
    // y0 = cos t, first zero at pi/2.
    let sol = solve(
        infallible(oscillator),
        [1.0, 0.0],
        Grid::new(0.0, 10.0, 0.1).unwrap(),
        &Options::with_tolerances(1e-12, 1e-14),
        &mut [Event::terminal(|_t, y: &[f64; 2]| y[0])],
    )
    .unwrap();
    let hit = sol.terminal.expect("terminal event");
    assert_eq!(hit.index, 0);
    assert!(
        abs_diff_eq!(hit.t, PI / 2.0, epsilon = 1e-10),
        "t_e - pi/2 = {:e}",
        hit.t - PI / 2.0
    );
    assert_abs_diff_eq!(hit.y[0], 0.0, epsilon = 1e-11);
    assert_abs_diff_eq!(hit.y[1], -1.0, epsilon = 1e-10);
    // Samples stop at the event; the event point is the last sample.
    assert_eq!(sol.last(), (hit.t, hit.y));
    assert!(sol.samples.iter().all(|(t, _)| *t <= hit.t));
    assert_eq!(sol.samples.len(), 17); // 0.0 ..= 1.5, then pi/2
    assert_eq!(sol.events, vec![hit]);
    assert!(sol.stats.event_evals > 0);
}

#[test]
fn event_at_default_tolerance_within_1e_9() {
    // Explicit time event g = t - 1.2345 in a long step.
    let sol = solve(
        infallible(|_t, y: &[f64; 1]| [-y[0]]),
        [1.0],
        Grid::new(0.0, 5.0, 1.0).unwrap(),
        &Options::default(),
        &mut [Event::terminal(|t, _y: &[f64; 1]| t - 1.2345)],
    )
    .unwrap();
    let hit = sol.terminal.unwrap();
    assert_abs_diff_eq!(hit.t, 1.2345, epsilon = 1e-12);
    assert_abs_diff_eq!(hit.y[0], (-1.2345f64).exp(), epsilon = 1e-9);
}

#[test]
fn direction_and_non_terminal_events() {
    // sin t = -y1 ; zeros at pi (falling), 2 pi (rising), 3 pi (falling)...
    let mut events = [
        Event::recorded(|_t, y: &[f64; 2]| -y[1]).with_direction(Direction::Rising),
        Event::terminal(|_t, y: &[f64; 2]| y[0] - 0.5).with_direction(Direction::Rising),
    ];
    let sol = solve(
        infallible(oscillator),
        [1.0, 0.0],
        Grid::new(0.0, 20.0, 0.5).unwrap(),
        &Options::with_tolerances(1e-12, 1e-14),
        &mut events,
    )
    .unwrap();
    // cos t - 0.5 rises through 0 at t = 2 pi - pi/3 = 5 pi / 3.
    let stop = sol.terminal.unwrap();
    assert_eq!(stop.index, 1);
    assert_abs_diff_eq!(stop.t, 5.0 * PI / 3.0, epsilon = 1e-10);
    // sin t rises through 0 at t = 0 (start on zero: not an event), then 2 pi > 5 pi / 3.
    // So no recorded hit of event 0 before the stop.
    assert_eq!(sol.events.len(), 1);

    let mut events = [Event::recorded(|_t, y: &[f64; 2]| -y[1]).with_direction(Direction::Falling)];
    let sol = solve(
        infallible(oscillator),
        [1.0, 0.0],
        Grid::new(0.0, 10.0, 0.5).unwrap(),
        &Options::with_tolerances(1e-12, 1e-14),
        &mut events,
    )
    .unwrap();
    assert!(sol.terminal.is_none());
    let times: Vec<f64> = sol.events.iter().map(|h| h.t).collect();
    assert_eq!(times.len(), 2); // pi and 3 pi
    assert_abs_diff_eq!(times[0], PI, epsilon = 1e-10);
    assert_abs_diff_eq!(times[1], 3.0 * PI, epsilon = 1e-10);
    assert_eq!(sol.last().0, 10.0);
}

#[test]
fn earliest_of_two_events_in_one_step_wins() {
    // Both thresholds crossed within the first (large) step of a slow decay.
    let mut events = [
        Event::terminal(|_t, y: &[f64; 1]| y[0] - 0.95),
        Event::terminal(|_t, y: &[f64; 1]| y[0] - 0.99),
    ];
    let sol = solve(
        infallible(|_t, y: &[f64; 1]| [-y[0]]),
        [1.0],
        Grid::new(0.0, 10.0, 5.0).unwrap(),
        &Options::with_tolerances(1e-6, 1e-9),
        &mut events,
    )
    .unwrap();
    let hit = sol.terminal.unwrap();
    assert_eq!(hit.index, 1);
    assert_abs_diff_eq!(hit.t, (1.0f64 / 0.99).ln(), epsilon = 1e-6);
}
