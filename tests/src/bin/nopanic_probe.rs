//! Links every checked function of both implementations so that no-panic can
//! prove, at link time, that none of them contains a reachable panic.
//! Built by `cargo xtask test` with `--profile nopanic --features no-panic`.

use std::hint::black_box;

macro_rules! probe {
    ($k:ident) => {{
        let s = black_box($k::Spherical::from_array([1.0, 0.2, 0.3, 0.4, 0.5]));
        let g = black_box($k::Gains::PAPER);
        let c = black_box($k::Cartesian {
            x: 1.0,
            y: 2.0,
            z: 3.0,
            psi: 0.1,
            theta: 0.2,
        });
        let t = black_box($k::Target::ORIGIN);
        let mut n = 0usize;
        n += usize::from($k::law(&s, &g).is_ok());
        n += usize::from($k::errors(&s, &g).is_ok());
        n += usize::from($k::lyapunov(&s, &g).is_ok());
        n += usize::from($k::decay(&s, &g).is_ok());
        n += usize::from($k::closed_loop_field(&s, &g).is_ok());
        n += usize::from($k::open_loop_field(&s, black_box([1.0, 0.1, 0.2])).is_ok());
        n += usize::from($k::cartesian_to_spherical(&c, &t).is_ok());
        n += usize::from($k::spherical_to_cartesian(&s, &t).is_ok());
        n
    }};
}

fn main() {
    let mut n = probe!(nh3d_generated) + probe!(nh3d_law);
    let s = black_box(nh3d_generated::Spherical::from_array([
        1.0, 0.2, 0.3, 0.4, 0.5,
    ]));
    let g = black_box(nh3d_generated::Gains::PAPER);
    n += usize::from(nh3d_generated::lyapunov_gradient(&s, &g).is_ok());
    n += usize::from(nh3d_generated::input_row(&s, &g).is_ok());
    n += usize::from(nh3d_generated::filter_terms(&s, &g).is_ok());
    n += usize::from(nh3d_generated::law_and_filter_terms(&s, &g).is_ok());
    let s32 = black_box(nh3d_generated::single::Spherical::from_array([
        1.0, 0.2, 0.3, 0.4, 0.5,
    ]));
    let g32 = black_box(nh3d_generated::single::Gains::PAPER);
    n += usize::from(nh3d_generated::single::law(&s32, &g32).is_ok());
    n += usize::from(nh3d_generated::single::REGION.check(&s32, &g32).is_ok());
    println!("no-panic probe: {n} checked calls linked");
}
