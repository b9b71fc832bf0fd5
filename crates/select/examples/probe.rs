//! Probe one start of a config with each method (development aid).
//! `cargo run --release -p nh3d-select --example probe -- CONFIG CANDIDATE START`
use nh3d_select::{draw, evaluate, parse, EvalSettings};
use nh3d_sim::Method;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let text = std::fs::read_to_string(&a[1]).unwrap();
    let cfg = parse(&text).unwrap();
    let cands = cfg.candidates(&text).unwrap();
    let c = cands.iter().find(|c| c.name == a[2]).unwrap();
    let starts = draw(&cfg.region).unwrap();
    let st = &starts[a[3].parse::<usize>().unwrap()];
    for m in [Method::Dopri5, Method::Dop853, Method::Auto] {
        let mut s = EvalSettings::of(&cfg);
        s.method_nominal = m;
        s.method_bounded = m;
        if let Ok(r) = std::env::var("RTOL") {
            s.rtol = r.parse().unwrap();
        }
        let t0 = std::time::Instant::now();
        let t = evaluate(c, &cfg.limits, st, &s);
        println!(
            "{m:?}: {:.1} ms evals {} settle {:?} fail {:?} t_final {}",
            t0.elapsed().as_secs_f64() * 1e3,
            t.field_evals,
            t.settle,
            t.failure,
            t.t_final
        );
    }
}
