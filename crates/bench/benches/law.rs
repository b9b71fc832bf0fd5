//! Criterion benchmark of the four law implementations over the same 1024
//! seeded states (`cargo bench -p nh3d-bench --bench law`).
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nh3d_bench::{
    casadi_law, generated_law, generated_raw, pass, random_states, reference_law, N_STATES,
    PAPER_GAINS, SEED,
};

fn bench(c: &mut Criterion) {
    let states = random_states(N_STATES, SEED);
    let mut out = vec![[0.0; 3]; N_STATES];
    let mut g = c.benchmark_group("law_1024_states");
    g.throughput(Throughput::Elements(N_STATES as u64));
    g.bench_function("generated_checked", |b| {
        b.iter(|| pass(generated_law, &states, PAPER_GAINS, &mut out))
    });
    g.bench_function("generated_raw", |b| {
        b.iter(|| pass(generated_raw, &states, PAPER_GAINS, &mut out))
    });
    g.bench_function("reference", |b| {
        b.iter(|| pass(reference_law, &states, PAPER_GAINS, &mut out))
    });
    g.bench_function("casadi_c", |b| {
        b.iter(|| pass(casadi_law, &states, PAPER_GAINS, &mut out))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
