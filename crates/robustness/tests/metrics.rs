//! The study's metrics on constructed inputs: the tail window, the ball
//! percentile, sign changes, the box count and the corner fraction; each
//! with the input that must change the answer.

use nh3d_robustness::{
    ball_percentile, metrics_of, sign_flips, tail_max, Call, Row, ARRIVE_TOL, TAIL_S,
};

fn row(t: f64, p: f64, u: [f64; 3]) -> Row {
    Row {
        t,
        p,
        v: p * p,
        u,
        theta: 0.0,
    }
}

/// 100 Hz rows over `[0, t_end]` with `|p| = p(t)` and input `u(k)`.
fn rows(t_end: f64, p: impl Fn(f64) -> f64, u: impl Fn(usize) -> [f64; 3]) -> Vec<Row> {
    (0..=(t_end * 100.0).round() as usize)
        .map(|k| {
            let t = k as f64 / 100.0;
            row(t, p(t), u(k))
        })
        .collect()
}

#[test]
fn tail_max_sees_only_the_window() {
    // 1 m until t = 20, then 1 mm: the last 5 s of a 30 s run see 1 mm.
    let rs = rows(30.0, |t| if t < 20.0 { 1.0 } else { 1e-3 }, |_| [0.0; 3]);
    assert_eq!(tail_max(&rs, TAIL_S), 1e-3);
    // Wrong input: a spike inside the window is the tail's maximum.
    let mut spiked = rs.clone();
    spiked[2800].p = 0.5;
    assert_eq!(tail_max(&spiked, TAIL_S), 0.5);
    // A spike just before the window is not.
    let mut early = rs.clone();
    early[2400].p = 0.5;
    assert_eq!(tail_max(&early, TAIL_S), 1e-3);
    // NaN is infinitely far.
    spiked[2900].p = f64::NAN;
    assert_eq!(tail_max(&spiked, TAIL_S), f64::INFINITY);
    assert_eq!(tail_max(&[], TAIL_S), 0.0);
}

#[test]
fn ball_percentile_is_the_nearest_rank() {
    let v: Vec<f64> = (1..=20).map(f64::from).collect();
    // 19 of 20 values (95%) are <= 19, not 18 of 20.
    assert_eq!(ball_percentile(&v, 0.95), Some(19.0));
    assert_eq!(ball_percentile(&v, 0.5), Some(10.0));
    assert_eq!(ball_percentile(&v, 1.0), Some(20.0));
    // 120 starts: the 114th value.
    let w: Vec<f64> = (1..=120).rev().map(f64::from).collect();
    assert_eq!(ball_percentile(&w, 0.95), Some(114.0));
    // A failed run (NaN) is in no ball: with 2 of 20 failed, the 95% ball
    // does not exist; with 1 of 20 it does.
    let mut one = v.clone();
    one[0] = f64::NAN;
    assert_eq!(ball_percentile(&one, 0.95), Some(20.0));
    let mut two = one.clone();
    two[1] = f64::NAN;
    assert_eq!(ball_percentile(&two, 0.95), Some(f64::INFINITY));
    // Wrong input: no values, or a fraction outside (0, 1].
    assert_eq!(ball_percentile(&[], 0.95), None);
    assert_eq!(ball_percentile(&v, 0.0), None);
    assert_eq!(ball_percentile(&v, 1.5), None);
    assert_eq!(ball_percentile(&v, f64::NAN), None);
}

#[test]
fn sign_flips_count_changes_not_values() {
    assert_eq!(sign_flips(&[1.0, -1.0, 1.0, -1.0]), 3);
    assert_eq!(sign_flips(&[1.0, 0.0, -1.0]), 1);
    assert_eq!(sign_flips(&[1.0, 2.0, 0.5, 0.0, 3.0]), 0);
    assert_eq!(sign_flips(&[]), 0);
}

#[test]
fn metrics_count_box_exits_corners_and_holds() {
    // Inside the box, on a corner every other instant in the last 5 s
    // (q = +-1, r~ = +-1 at theta = 0), flipping sign each time.
    let corner = |k: usize| {
        if k >= 2500 && k.is_multiple_of(2) {
            let s = if k.is_multiple_of(4) { 1.0 } else { -1.0 };
            [0.1, s, s]
        } else {
            [0.1, 0.2, 0.2]
        }
    };
    let rs = rows(30.0, |t| 1.0 / (1.0 + t), corner);
    let calls = vec![
        Call {
            hold_scaled: true,
            ..Call::default()
        };
        rs.len()
    ];
    let m = metrics_of(&rs, &calls);
    assert_eq!(m.instants, 3001);
    assert_eq!(m.outside_box, 0);
    assert!(m.max_excess <= 0.0);
    assert_eq!(m.tail.instants, 501);
    assert!((m.tail.corner_fraction - 251.0 / 501.0).abs() < 1e-12);
    // q: + (corner) 0.2 ... all positive except the -1 corners: 250 changes
    // into and out of each -1 corner, over 5 s.
    assert!(
        (m.tail.q_flips_per_s - 250.0 / 5.0).abs() < 1e-9,
        "{}",
        m.tail.q_flips_per_s
    );
    assert_eq!(m.tail.hold_scaled, 501);
    assert_eq!(m.tail.hold_stopped, 0);
    assert_eq!(m.t_reach, None);
    // Wrong input: one instant with q beyond q_max is counted, and one
    // with v below v_min = 0.
    let mut out = rs.clone();
    out[10].u = [0.1, 1.5, 0.0];
    out[11].u = [-0.2, 0.0, 0.0];
    let m2 = metrics_of(&out, &calls);
    assert_eq!(m2.outside_box, 2);
    assert!((m2.max_excess - 0.5).abs() < 1e-12);
    // Arrival and settling within ARRIVE_TOL.
    let arriving = rows(
        30.0,
        |t| if t < 12.0 { 1.0 } else { ARRIVE_TOL / 2.0 },
        |_| [0.0; 3],
    );
    let m3 = metrics_of(&arriving, &[]);
    assert_eq!(m3.t_reach, Some(12.0));
    assert_eq!(m3.t_settle, Some(12.0));
    let mut left = arriving.clone();
    left[2000].p = 1.0;
    let m4 = metrics_of(&left, &[]);
    assert_eq!(m4.t_reach, Some(12.0));
    assert_eq!(m4.t_settle, Some(20.01));
}
