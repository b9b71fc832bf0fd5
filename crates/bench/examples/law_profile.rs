//! A long loop of the generated unchecked law over law_bench's states, for a
//! sampling profiler (where the time of `raw::law` goes: its own arithmetic
//! or the libm calls):
//!
//! ```text
//! cargo build --release -p nh3d-bench --example law_profile
//! perf record -o law.perf target/release/examples/law_profile
//! perf report -i law.perf --stdio --sort symbol
//! ```
//!
//! `raw::law` is inlined into `main`, so `main`'s share is the law's
//! arithmetic and each `libm::` symbol's share is that call's.

use std::hint::black_box;
use std::time::Instant;

use nh3d_bench::{generated_raw, random_states, N_STATES, PAPER_GAINS, SEED};

fn main() {
    let states = random_states(N_STATES, SEED);
    let repeats = 20_000;
    let mut checksum = 0.0;
    let t = Instant::now();
    for _ in 0..repeats {
        for s in &states {
            let o = generated_raw(black_box(*s), PAPER_GAINS);
            checksum += o[0] + o[1] + o[2];
        }
    }
    let ns = t.elapsed().as_nanos() as f64 / (repeats * states.len()) as f64;
    println!(
        "raw::law: {ns:.1} ns/eval over {repeats} x {N_STATES} states (checksum {checksum:.6e})"
    );
}
