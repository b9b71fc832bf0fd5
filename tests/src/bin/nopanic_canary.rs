//! Companion of the no-panic proof: a function with a reachable panic (an
//! out-of-bounds index) under `#[no_panic]`. Linking this binary must FAIL;
//! `cargo xtask test` checks that it does, so the proof is shown to be able to
//! fail. Built only with `--features no-panic-canary`.

use std::hint::black_box;

#[no_panic::no_panic]
fn fourth(x: &[f64]) -> f64 {
    x[3]
}

fn main() {
    println!("{}", fourth(black_box(&[1.0, 2.0])));
}
