//! Prints an FNV-1a hash of the bits of several trajectories (samples,
//! events and stats) for each method, so a refactor of the integrators can
//! be checked bit-identical: `cargo run -p nh3d-sim --example traj_hash`
//! before and after, and compare the lines.

use nh3d_sim::{
    infallible, simulate_zoh, solve, Event, Grid, Integrator, Method, Options, SimError, Stats,
};
use std::convert::Infallible;

/// FNV-1a over 64-bit words (a scratch fingerprint, not a cryptographic hash).
struct Fnv(u64);
impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn f(&mut self, x: f64) {
        self.word(x.to_bits());
    }
    fn stats(&mut self, s: &Stats) {
        for w in [
            s.accepted_steps,
            s.rejected_steps,
            s.field_evals,
            s.controller_evals,
            s.event_evals,
            s.jacobian_evals,
            s.lu_decompositions,
        ] {
            self.word(w);
        }
        self.f(s.stiff_switch_t.unwrap_or(-1.0));
    }
}

fn vdp(mu: f64) -> impl FnMut(f64, &[f64; 2]) -> [f64; 2] {
    move |_t, y| [y[1], mu * (1.0 - y[0] * y[0]) * y[1] - y[0]]
}

fn robertson(_t: f64, y: &[f64; 3]) -> [f64; 3] {
    let r1 = 0.04 * y[0];
    let r2 = 1e4 * y[1] * y[2];
    let r3 = 3e7 * y[1] * y[1];
    [-r1 + r2, r1 - r2 - r3, r3]
}

fn solve_hash<const N: usize>(
    f: impl FnMut(f64, &[f64; N]) -> [f64; N],
    y0: [f64; N],
    grid: Grid,
    o: &Options,
    with_event: bool,
) -> u64 {
    let mut h = Fnv::new();
    let mut evs = if with_event {
        vec![
            Event::recorded(|_t, y: &[f64; N]| y[0]),
            Event::recorded(|t, _y: &[f64; N]| t - 1.234_567),
        ]
    } else {
        vec![]
    };
    match solve(infallible(f), y0, grid, o, &mut evs) {
        Ok(sol) => {
            for (t, y) in &sol.samples {
                h.f(*t);
                y.iter().for_each(|v| h.f(*v));
            }
            for e in &sol.events {
                h.word(e.index as u64);
                h.f(e.t);
                e.y.iter().for_each(|v| h.f(*v));
            }
            h.stats(&sol.stats);
        }
        Err(e) => {
            let s: SimError<Infallible> = e;
            format!("{s:?}").bytes().for_each(|b| h.word(u64::from(b)));
        }
    }
    h.0
}

fn zoh_hash(o: &Options) -> u64 {
    let mut h = Fnv::new();
    let mut evs = [
        Event::recorded(|_t, y: &[f64; 2]| y[0] - 0.3),
        Event::terminal(|_t, y: &[f64; 2]| y[0] - 0.01),
    ];
    let sol = simulate_zoh(
        |_t, x: &[f64; 2], u: &[f64; 1]| [x[1], -0.2 * x[1] + u[0] + 0.1 * x[0].sin()],
        |_t, x: &[f64; 2]| Ok::<_, Infallible>([-2.0 * x[0] - 1.5 * x[1]]),
        [1.0, 0.0],
        Grid::new(0.0, 30.0, 0.05).unwrap(),
        o,
        &mut evs,
    )
    .unwrap();
    for s in &sol.samples {
        h.f(s.t);
        s.x.iter().chain(&s.u).for_each(|v| h.f(*v));
    }
    for e in &sol.events {
        h.word(e.index as u64);
        h.f(e.t);
        e.y.iter().for_each(|v| h.f(*v));
    }
    h.stats(&sol.stats);
    h.0
}

/// Step-by-step use of the low-level `Integrator`, dense output included.
fn integrator_hash(o: &Options) -> u64 {
    let mut h = Fnv::new();
    let mut fld = infallible(vdp(5.0));
    let mut it = Integrator::new::<Infallible>(0.0, [2.0, 0.0], o).unwrap();
    it.start(&mut fld, 20.0).unwrap();
    h.f(it.proposed_step());
    while it.t() < 20.0 {
        it.step(&mut fld, 20.0).unwrap();
        h.f(it.t());
        it.y().iter().for_each(|v| h.f(*v));
        h.word(u64::from(it.dense_ready()));
        let mid = 0.5 * (it.t_prev() + it.t());
        it.dense(mid).iter().for_each(|v| h.f(*v));
        it.prepare_dense(&mut fld).unwrap();
        it.dense(mid).iter().for_each(|v| h.f(*v));
        h.word(it.active_method() as u64);
    }
    h.stats(&it.stats());
    h.0
}

fn main() {
    let methods = [Method::Dopri5, Method::Dop853, Method::Rodas4, Method::Auto];
    for m in methods {
        let o = |rtol: f64, atol: f64| Options {
            method: m,
            ..Options::with_tolerances(rtol, atol)
        };
        let osc = solve_hash(
            |_t, y: &[f64; 2]| [y[1], -y[0]],
            [1.0, 0.0],
            Grid::new(0.0, 20.0, 0.1).unwrap(),
            &o(1e-9, 1e-12),
            true,
        );
        let vdp_stiff = solve_hash(
            vdp(1000.0),
            [2.0, 0.0],
            Grid::new(0.0, 100.0, 1.0).unwrap(),
            &Options {
                max_steps: 50_000,
                ..o(1e-6, 1e-9)
            },
            true,
        );
        let rober = solve_hash(
            robertson,
            [1.0, 0.0, 0.0],
            Grid::new(0.0, 40.0, 40.0).unwrap(),
            &Options {
                max_steps: 20_000,
                ..o(1e-6, 1e-20)
            },
            false,
        );
        let zoh = zoh_hash(&o(1e-9, 1e-12));
        let integ = integrator_hash(&Options {
            h_max: 0.5,
            ..o(1e-8, 1e-11)
        });
        println!(
            "{m:?}: osc {osc:016x} vdp1000 {vdp_stiff:016x} robertson {rober:016x} zoh {zoh:016x} integrator {integ:016x}"
        );
    }
}
