//! Links the public API of nh3d-onboard into one binary so that no-panic can
//! prove, at link time, that none of it contains a reachable panic:
//!
//! ```text
//! cargo run -p nh3d-onboard --profile nopanic --features no-panic --example nopanic_probe
//! ```
//!
//! The exact flow of the held plant (`HeldFlow`, `HeldPath`, `held_flow`)
//! is called directly as well as through the filter's hold check.
//!
//! (A binary, not the library: LTO must see everything for no-panic's guards
//! to be removed.)

use std::hint::black_box;

use nh3d_generated::{Gains, Spherical};
use nh3d_onboard::{ActiveSet, Bounds, ExactFilter, FilterConfig};

fn main() {
    let b = Bounds::new(
        black_box(0.0),
        black_box(1.0),
        black_box(1.0),
        black_box(1.0),
        black_box(Some(1.0)),
    );
    let c = FilterConfig::new(
        black_box(0.1),
        black_box(0.5),
        black_box([1.0; 3]),
        black_box(100.0),
    )
    .and_then(|c| c.with_hard_beta(black_box(Some(0.5))))
    .and_then(|c| c.with_range_rate(black_box(Some(10.0))))
    .and_then(|c| c.with_hold(black_box(Some(1e-3))));
    let (Ok(b), Ok(c)) = (b, c) else {
        println!("no-panic probe (nh3d-onboard): invalid parameters");
        return;
    };
    let f = ExactFilter::new(b, c);
    let s = black_box(Spherical {
        rho: 1.0,
        delta: 0.2,
        gamma: 0.3,
        zeta: 1.47,
        theta: 0.5,
    });
    let g = black_box(Gains::PAPER);
    let mut warm = black_box(ActiveSet::EMPTY);
    let a = f.filter(&s, &g, &mut warm);
    let n = f.filter_nominal(&s, &g, black_box([0.3, -2.0, 5.0]), &mut warm);
    let qp = black_box(nh3d_onboard::ScaledQp {
        p: [1.0, 1e-3, 1.0, 1.0],
        q: [-1.0, 0.5, 0.0, 0.0],
        g: [0.3, -0.2, 0.5],
        h: [1.0, 0.0, 1.0, 1.0, 1.0, 1.0, -1.0, -0.5],
    });
    let sol = qp.solve(black_box(ActiveSet(0b1000_0001)));
    // The exact flow of the held plant (the hold check's prediction).
    let u = black_box([0.4, -0.3, 0.2]);
    let once = nh3d_onboard::held_flow(&s, u, black_box(1e-3));
    let along = nh3d_onboard::HeldFlow::new(&s).and_then(|f| {
        let near = f.at_near(u, black_box(5e-4), black_box(0.2))?;
        let mut path = f.path(u, black_box(2.5e-4))?;
        let first = path.next()?;
        Ok((near.delta, first.rho, f.at(u, black_box(1.0))?.zeta))
    });
    println!(
        "no-panic probe (nh3d-onboard): {:?} {:?} {:?} {:?} {:?}",
        a.map(|o| o.u),
        n.map(|o| o.path),
        sol.map(|s| s.kkt_solves),
        once.map(|x| x.theta),
        along
    );
}
