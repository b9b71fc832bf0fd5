//! Side-by-side timing of the nh3d law implementations.
//!
//! `cargo run --release -p nh3d-bench --bin law_bench [ROUNDS]`
//!
//! The same 1024 seeded states of D for every implementation; each round times
//! one full pass per implementation, in an order rotated every round, so slow
//! drifts of a shared, noisy machine hit all implementations alike. Reported:
//! medians over rounds of ns per evaluation, and medians of the per-round
//! ratios. A second table times what a CLF safety filter needs per step:
//! `law` + `lyapunov` + `input_row` as three checked calls against the fused
//! `law_and_filter_terms` (and `lyapunov` + `input_row` against
//! `filter_terms`). The last two lines are ratios of medians (generated
//! checked law over the other; smaller is faster).

use std::hint::black_box;
use std::time::Instant;

use nh3d_bench::{
    casadi_law, generated_law, generated_law_f32, generated_raw, pass, random_states,
    reference_law, LawFn, N_STATES, PAPER_GAINS, SEED,
};

fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn quantile(xs: &[f64], q: f64) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Each implementation gets its own non-inlined pass so that the Rust laws are
/// inlined into their loop (as a user's code would), and the C is an ordinary
/// external call (no cross-language LTO).
macro_rules! timed_pass {
    ($name:ident, $f:path) => {
        #[inline(never)]
        fn $name(states: &[[f64; 5]], out: &mut [[f64; 3]]) -> f64 {
            let t = Instant::now();
            pass($f, states, PAPER_GAINS, out);
            t.elapsed().as_nanos() as f64 / states.len() as f64
        }
    };
}
timed_pass!(pass_generated, generated_law);
timed_pass!(pass_raw, generated_raw);
timed_pass!(pass_reference, reference_law);
timed_pass!(pass_casadi, casadi_law);
timed_pass!(pass_generated_f32, generated_law_f32);

type PassFn<T = [f64; 3]> = fn(&[[f64; 5]], &mut [T]) -> f64;

// ------------------------------------------------- fused vs separate calls

/// `[v, q, r_tilde, r, V, a_v, a_q, a_r_tilde]`; NaN on error (never, on
/// these states: rho > 0).
type FilterOut = [f64; 8];

fn gains() -> nh3d_generated::Gains {
    let [k1, k2, k3, k4, k5] = PAPER_GAINS;
    nh3d_generated::Gains { k1, k2, k3, k4, k5 }
}

#[inline]
fn separate_terms(s: [f64; 5], g: &nh3d_generated::Gains) -> FilterOut {
    let s = nh3d_generated::Spherical::from_array(s);
    match (
        nh3d_generated::law(&s, g),
        nh3d_generated::lyapunov(&s, g),
        nh3d_generated::input_row(&s, g),
    ) {
        (Ok(u), Ok(v), Ok(a)) => [u.v, u.q, u.r_tilde, u.r, v, a[0], a[1], a[2]],
        _ => [f64::NAN; 8],
    }
}

#[inline]
fn fused_terms(s: [f64; 5], g: &nh3d_generated::Gains) -> FilterOut {
    let s = nh3d_generated::Spherical::from_array(s);
    match nh3d_generated::law_and_filter_terms(&s, g) {
        Ok(t) => {
            let (u, a) = (t.inputs, t.input_row);
            [u.v, u.q, u.r_tilde, u.r, t.lyapunov, a[0], a[1], a[2]]
        }
        Err(_) => [f64::NAN; 8],
    }
}

#[inline]
fn separate_filter(s: [f64; 5], g: &nh3d_generated::Gains) -> FilterOut {
    let s = nh3d_generated::Spherical::from_array(s);
    match (
        nh3d_generated::lyapunov(&s, g),
        nh3d_generated::input_row(&s, g),
    ) {
        (Ok(v), Ok(a)) => [0.0, 0.0, 0.0, 0.0, v, a[0], a[1], a[2]],
        _ => [f64::NAN; 8],
    }
}

#[inline]
fn fused_filter(s: [f64; 5], g: &nh3d_generated::Gains) -> FilterOut {
    let s = nh3d_generated::Spherical::from_array(s);
    match nh3d_generated::filter_terms(&s, g) {
        Ok(t) => {
            let a = t.input_row;
            [0.0, 0.0, 0.0, 0.0, t.lyapunov, a[0], a[1], a[2]]
        }
        Err(_) => [f64::NAN; 8],
    }
}

macro_rules! timed_filter_pass {
    ($name:ident, $f:path) => {
        #[inline(never)]
        fn $name(states: &[[f64; 5]], out: &mut [FilterOut]) -> f64 {
            let g = black_box(gains());
            let t = Instant::now();
            for (s, o) in states.iter().zip(out.iter_mut()) {
                *o = $f(black_box(*s), &g);
            }
            black_box(&mut *out);
            t.elapsed().as_nanos() as f64 / states.len() as f64
        }
    };
}
timed_filter_pass!(pass_separate_terms, separate_terms);
timed_filter_pass!(pass_fused_terms, fused_terms);
timed_filter_pass!(pass_separate_filter, separate_filter);
timed_filter_pass!(pass_fused_filter, fused_filter);

/// Interleaved rounds over `impls`; returns ns/eval per round per impl.
fn run_rounds<T: Copy + Default>(
    impls: &[PassFn<T>],
    states: &[[f64; 5]],
    rounds: usize,
) -> Vec<Vec<f64>> {
    let mut out = vec![T::default(); states.len()];
    for f in impls {
        for _ in 0..20 {
            f(states, &mut out); // warm-up
        }
    }
    let mut ns = vec![Vec::with_capacity(rounds); impls.len()];
    for r in 0..rounds {
        for j in 0..impls.len() {
            let i = (r + j) % impls.len();
            ns[i].push(impls[i](states, &mut out));
        }
    }
    ns
}

// ---------------------------------------------------------------- math micro

type Unary = fn(f64) -> f64;

macro_rules! timed_unary {
    ($name:ident, $f:expr) => {
        #[inline(never)]
        fn $name(xs: &[f64]) -> f64 {
            let t = Instant::now();
            let mut acc = 0.0;
            for &x in xs {
                acc += ($f as Unary)(black_box(x));
            }
            black_box(acc);
            t.elapsed().as_nanos() as f64 / xs.len() as f64
        }
    };
}
timed_unary!(m_libm_sin, libm::sin);
timed_unary!(m_std_sin, f64::sin);
timed_unary!(m_libm_cos, libm::cos);
timed_unary!(m_std_cos, f64::cos);
timed_unary!(m_libm_atan, libm::atan);
timed_unary!(m_std_atan, f64::atan);
timed_unary!(m_libm_sqrt, libm::sqrt);
timed_unary!(m_std_sqrt, f64::sqrt);
timed_unary!(m_libm_sincos, |x| {
    let (s, c) = libm::sincos(x);
    s + c
});
timed_unary!(m_libm_sin_plus_cos, |x| libm::sin(x) + libm::cos(x));
timed_unary!(m_std_sin_cos, |x| {
    let (s, c) = f64::sin_cos(x);
    s + c
});

/// Count `needle` in the body of `pub fn law(` of a Rust source, or in the C.
fn count(body: &str, needle: &str) -> usize {
    body.matches(needle).count()
}

fn law_body(raw: &str) -> &str {
    let i = raw.find("pub fn law(").expect("law in raw.rs");
    let j = raw[i..].find("\n}\n").expect("end of law") + i;
    &raw[i..j]
}

fn main() {
    let rounds: usize = match std::env::args().nth(1) {
        None => 400,
        Some(a) => match a.parse::<usize>() {
            Ok(n) if n > 0 => n,
            _ => {
                eprintln!("law_bench: ROUNDS must be a positive integer, got {a:?}");
                std::process::exit(2);
            }
        },
    };
    let states = random_states(N_STATES, SEED);

    // Sanity: every implementation gives the same numbers on these states.
    for s in &states {
        let g = generated_law(*s, PAPER_GAINS);
        for (name, f) in [
            ("raw", generated_raw as LawFn),
            ("reference", reference_law),
            ("casadi", casadi_law),
        ] {
            let o = f(*s, PAPER_GAINS);
            let d = ((o[0] - g[0]).powi(2) + (o[1] - g[1]).powi(2) + (o[2] - g[2]).powi(2)).sqrt();
            let n = (g[0].powi(2) + g[1].powi(2) + g[2].powi(2)).sqrt();
            assert!(d <= 1e-12 * n, "{name} disagrees at {s:?}");
        }
        // The f32 law: every bench state is inside its accuracy region, and
        // its answer is within its error bound of the f64 law's.
        let o = generated_law_f32(*s, PAPER_GAINS);
        let d = (0..3).fold(0.0f64, |m, i| m.max((o[i] - g[i]).abs()));
        let n = g.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(
            d <= nh3d_generated::single::ERROR_BOUND * n,
            "f32 law disagrees at {s:?}"
        );
    }

    println!(
        "nh3d law benchmark: {N_STATES} states of D (seed {SEED:#x}), paper gains, \
         {rounds} interleaved rounds, rotated order"
    );
    println!("CasADi C: gcc -O3 -march=native via cc (build.rs); Rust: cargo --release");
    println!();

    let names = [
        "generated law (checked)",
        "generated raw::law",
        "reference nh3d_law::law",
        "CasADi C",
        "generated single::law (f32)",
    ];
    let impls: [PassFn; 5] = [
        pass_generated,
        pass_raw,
        pass_reference,
        pass_casadi,
        pass_generated_f32,
    ];
    let ns = run_rounds(&impls, &states, rounds);
    let med: Vec<f64> = ns.iter().map(|v| median(v)).collect();

    println!(
        "{:<32} {:>9} {:>9} {:>9}   {:>22}",
        "implementation", "median", "p10", "p90", "median per-round ratio"
    );
    println!(
        "{:<32} {:>9} {:>9} {:>9}   {:>22}",
        "", "ns/eval", "ns/eval", "ns/eval", "generated / this"
    );
    for (i, name) in names.iter().enumerate() {
        let ratios: Vec<f64> = ns[0].iter().zip(&ns[i]).map(|(g, o)| g / o).collect();
        println!(
            "{:<32} {:>9.2} {:>9.2} {:>9.2}   {:>22.3}",
            name,
            med[i],
            quantile(&ns[i], 0.1),
            quantile(&ns[i], 0.9),
            median(&ratios)
        );
    }
    let ratio_raw_c: Vec<f64> = ns[1].iter().zip(&ns[3]).map(|(g, o)| g / o).collect();
    println!(
        "median per-round ratio raw::law / CasADi C:          {:.3}",
        median(&ratio_raw_c)
    );
    println!();

    // ------------------------------------------------ fused vs separate
    // Sanity: the fused calls compute the same values here: the law's outputs
    // (and filter_terms' V) bit for bit, V and the input row of the fused
    // functions up to rounding (they use the law's arctangents and square
    // root; tests/tests/fused.rs bounds that tightly, this only catches a
    // gross error).
    let g = gains();
    let close = |a: &FilterOut, b: &FilterOut, exact: usize| {
        let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        (0..8).all(|i| {
            if i < exact {
                a[i].to_bits() == b[i].to_bits()
            } else {
                (a[i] - b[i]).abs() <= 1e-12 * scale
            }
        })
    };
    for s in &states {
        let a = separate_terms(*s, &g);
        assert!(a.iter().all(|x| x.is_finite()), "{s:?}");
        assert!(close(&fused_terms(*s, &g), &a, 4), "{s:?}");
        assert!(
            close(&fused_filter(*s, &g), &separate_filter(*s, &g), 5),
            "{s:?}"
        );
    }
    let fnames = [
        "law + lyapunov + input_row",
        "law_and_filter_terms",
        "lyapunov + input_row",
        "filter_terms",
    ];
    let fimpls: [PassFn<FilterOut>; 4] = [
        pass_separate_terms,
        pass_fused_terms,
        pass_separate_filter,
        pass_fused_filter,
    ];
    let fns = run_rounds(&fimpls, &states, rounds);
    let fmed: Vec<f64> = fns.iter().map(|v| median(v)).collect();
    println!("safety-filter terms, checked calls (outputs checked above):");
    println!(
        "{:<32} {:>9} {:>9} {:>9}   {:>22}",
        "calls per state", "median", "p10", "p90", "median per-round ratio"
    );
    println!(
        "{:<32} {:>9} {:>9} {:>9}   {:>22}",
        "", "ns/eval", "ns/eval", "ns/eval", "fused / separate"
    );
    for (i, name) in fnames.iter().enumerate() {
        let sep = i - i % 2;
        let ratios: Vec<f64> = fns[i].iter().zip(&fns[sep]).map(|(f, s)| f / s).collect();
        println!(
            "{:<32} {:>9.2} {:>9.2} {:>9.2}   {:>22.3}",
            name,
            fmed[i],
            quantile(&fns[i], 0.1),
            quantile(&fns[i], 0.9),
            median(&ratios)
        );
    }
    println!("law_and_filter_terms_vs_separate: {:.3}", fmed[1] / fmed[0]);
    println!("filter_terms_vs_separate: {:.3}", fmed[3] / fmed[2]);
    println!();

    // ------------------------------------------------------------ profile
    let raw_src = include_str!("../../../../generated/src/raw.rs");
    let body = law_body(raw_src);
    let c_src = include_str!("../../casadi/nh3d_casadi_law.c");
    let kinds = ["sin(", "cos(", "tan(", "atan(", "sqrt("];
    println!("math calls per evaluation (static count; sinc = 1 sin, sin_cos = 1 sin + 1 cos):");
    let sinc = count(body, "primitives::sinc(");
    let sin_cos = count(body, "primitives::sin_cos(");
    let gen_counts: Vec<usize> = kinds
        .iter()
        .map(|k| {
            count(body, &format!("primitives::{k}"))
                + if *k == "sin(" { sinc + sin_cos } else { 0 }
                + if *k == "cos(" { sin_cos } else { 0 }
        })
        .collect();
    let c_counts: Vec<usize> = kinds
        .iter()
        .map(|k| {
            // whole-word C calls: preceded by '=' in CasADi's `aNN=sin(aMM);`
            count(c_src, &format!("={k}"))
        })
        .collect();
    println!(
        "  {:<8} {:>22} {:>10}",
        "call", "generated raw::law", "CasADi C"
    );
    for (k, (g, c)) in kinds.iter().zip(gen_counts.iter().zip(&c_counts)) {
        println!("  {:<8} {:>22} {:>10}", k.trim_end_matches('('), g, c);
    }
    println!(
        "  {:<8} {:>22} {:>10}",
        "total",
        gen_counts.iter().sum::<usize>(),
        c_counts.iter().sum::<usize>()
    );
    println!("  (the generated law calls the `libm` crate, a sin_cos pair as one libm::sincos call, sqrt the");
    println!(
        "   hardware instruction; CasADi C and the reference use the platform libm, glibc here)"
    );
    println!();

    // Math micro-benchmark on the argument ranges the law sees.
    let mut rng_states = random_states(N_STATES, SEED ^ 1);
    let angles: Vec<f64> = rng_states.iter().map(|s| s[2]).collect(); // (-pi, pi)
    let atan_args: Vec<f64> = rng_states.iter_mut().map(|s| 3.0 * s[1]).collect(); // (-3pi, 3pi)
    let sqrt_args: Vec<f64> = rng_states.iter().map(|s| 1.0 + s[0]).collect(); // (1, 11]
    type MicroFn = fn(&[f64]) -> f64;
    let micro: [(&str, MicroFn, &[f64]); 11] = [
        ("libm::sin", m_libm_sin, &angles),
        ("f64::sin (std)", m_std_sin, &angles),
        ("libm::cos", m_libm_cos, &angles),
        ("f64::cos (std)", m_std_cos, &angles),
        ("libm::atan", m_libm_atan, &atan_args),
        ("f64::atan (std)", m_std_atan, &atan_args),
        ("libm::sqrt", m_libm_sqrt, &sqrt_args),
        ("f64::sqrt (std)", m_std_sqrt, &sqrt_args),
        ("libm::sin + libm::cos", m_libm_sin_plus_cos, &angles),
        ("libm::sincos", m_libm_sincos, &angles),
        ("f64::sin_cos (std)", m_std_sin_cos, &angles),
    ];
    let mut mns: Vec<Vec<f64>> = vec![Vec::new(); micro.len()];
    for (_, f, xs) in &micro {
        for _ in 0..20 {
            f(xs);
        }
    }
    for r in 0..rounds {
        for j in 0..micro.len() {
            let i = (r + j) % micro.len();
            mns[i].push((micro[i].1)(micro[i].2));
        }
    }
    let mmed: Vec<f64> = mns.iter().map(|v| median(v)).collect();
    println!(
        "math micro-benchmark ({N_STATES} args, {rounds} interleaved rounds; ns/call, median):"
    );
    for (i, (name, _, _)) in micro.iter().enumerate() {
        println!("  {:<24} {:>7.2}", name, mmed[i]);
    }
    let ratio = |a: usize, b: usize| -> f64 {
        median(
            &mns[a]
                .iter()
                .zip(&mns[b])
                .map(|(x, y)| x / y)
                .collect::<Vec<_>>(),
        )
    };
    println!(
        "  libm/std median per-round ratio: sin {:.2}, cos {:.2}, atan {:.2}, sqrt {:.2}",
        ratio(0, 1),
        ratio(2, 3),
        ratio(4, 5),
        ratio(6, 7)
    );
    // The generated law's calls at the libm crate's micro costs: each sin_cos
    // is one libm::sincos, the other sin/cos/atan calls one each.
    println!(
        "  math share of raw::law (libm micro costs x calls): {:.1} of {:.1} ns/eval",
        sin_cos as f64 * mmed[9]
            + (gen_counts[0] - sin_cos) as f64 * mmed[0]
            + (gen_counts[1] - sin_cos) as f64 * mmed[2]
            + gen_counts[3] as f64 * mmed[4]
            + gen_counts[4] as f64 * mmed[7],
        med[1]
    );
    println!();
    println!("goal (issue): generated_vs_casadi_c <= 0.5");
    println!("generated_vs_reference: {:.3}", med[0] / med[2]);
    println!("generated_vs_casadi_c: {:.3}", med[0] / med[3]);
    // On x86-64 both precisions run in hardware; on a Cortex-M4F/M7 with an
    // f32-only FPU the f64 law is emulated in software, so there the
    // operation counts of docs/f32.md decide, not this ratio.
    println!("f32_vs_f64_checked_law: {:.3}", med[4] / med[0]);
}
