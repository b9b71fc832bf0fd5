//! `nh3d certify` (Monte Carlo certification of Theorem 1, HTML report) and
//! `nh3d report` (the paper's figures, the bounded-redesign comparison and
//! the certification).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use nh3d_certify::{
    merge, read_partials, run_shard, run_variant, verdict, write_report_with_sections,
    Certification, Config, HtmlSection, LinkedFigure, MergeError, Shard, Summary, Variant,
};

use crate::args::{parse_gains, SensingOpts, VariantOpts, PAPER_GAINS};

/// Default sample count of the nominal law.
pub const NOMINAL_SAMPLES: usize = 10_000;
/// Default sample count of the saturated and clipped variants: every field
/// evaluation of the saturated loop may solve a QP (~30 us), so the bounded
/// certifications are kept modest by default.
pub const BOUNDED_SAMPLES: usize = 500;
use crate::args::BOUNDED_RTOL;
use crate::CliError;
use nh3d_report::prepare_dir;

/// The proof certificate, embedded so that the binary works from any directory.
pub const CERTIFICATE_JSON: &str = include_str!("../../../docs/certificate.json");

/// Options shared by `nh3d certify` and `nh3d report`.
#[derive(Args, Debug, Clone)]
pub struct CertifyOpts {
    /// Number of sampled initial conditions (>= 1; default 10 000 for the
    /// nominal law, 500 for the saturated and clipped variants).
    #[arg(long)]
    samples: Option<usize>,
    /// Seed of the sampler.
    #[arg(long, default_value_t = Config::default().seed)]
    seed: u64,
    /// Gains `k1,k2,k3,k4,k5` (every stratum except random-gains).
    #[arg(long, default_value = PAPER_GAINS, allow_hyphen_values = true)]
    gains: String,
    /// Integration horizon per trajectory (s).
    #[arg(long, default_value_t = Config::default().t_end, allow_hyphen_values = true)]
    t_end: f64,
    /// Relative tolerance of the integrator (default 1e-9 for the nominal
    /// law, 1e-6 for the bounded variants).
    #[arg(long)]
    rtol: Option<f64>,
    /// Control rate of the saturated and clipped variants: `HZ` (a
    /// sampled-data loop: the input is computed every 1/HZ s and held), or
    /// `continuous` (recomputed at every integrator stage). The nominal law
    /// always runs in continuous time (`nh3d certify --rate` samples it)
    /// [default: 1000].
    #[arg(long)]
    control_rate: Option<String>,
    /// Attempted steps per trajectory (default 100 000).
    #[arg(long)]
    max_steps: Option<u64>,
    /// Controller variant, input box and QP options.
    #[command(flatten)]
    variant: VariantOpts,
    /// Hide the progress bar.
    #[arg(long)]
    quiet: bool,
}

/// `nh3d certify`.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct CertifyArgs {
    /// `merge`: combine the partial results of sharded runs.
    #[command(subcommand)]
    action: Option<CertifyAction>,
    #[command(flatten)]
    opts: CertifyOpts,
    /// Run only the K-th of N disjoint parts of the sample set (sample i is
    /// in part (i mod N) + 1) and write its partial result
    /// OUT/shard-K-of-N.cbor instead of the report; `nh3d certify merge`
    /// combines the N partial results into the report a single run writes.
    #[arg(long, value_name = "K/N")]
    shard: Option<Shard>,
    /// Certify a sampled-data loop at this rate (Hz) for every variant, the
    /// nominal law included, with the sensing of --noise and --delay (each
    /// sample's noise its own stream, seeded from --seed and the sample
    /// index). The exponential bound of Theorem 1 is then not checked (it
    /// is about continuous-time exact feedback); under noise or delay V
    /// rising is measured, not a check. Replaces --control-rate.
    #[arg(long)]
    rate: Option<f64>,
    /// Measurement noise and input delay of the `--rate` loop.
    #[command(flatten)]
    sensing: SensingOpts,
    /// Output directory (report.html, summary.json, timing.json, figures;
    /// with --shard the partial result).
    #[arg(long, default_value = "out/certify")]
    out: PathBuf,
}

/// Subcommands of `nh3d certify`.
#[derive(Subcommand, Debug)]
pub enum CertifyAction {
    /// Merge the partial results of `nh3d certify --shard K/N` (all N of
    /// one configuration) into the report.html and summary.json that the
    /// single run writes (same bytes; timing.json apart).
    Merge(MergeArgs),
}

/// `nh3d certify merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Partial results: shard-K-of-N.cbor files, or directories holding them.
    #[arg(required = true, value_name = "DIR")]
    inputs: Vec<PathBuf>,
    /// Output directory (report.html, summary.json, timing.json, figures).
    #[arg(long, default_value = "out/certify")]
    out: PathBuf,
}

/// `nh3d report`.
#[derive(Args, Debug)]
pub struct ReportArgs {
    #[command(flatten)]
    opts: CertifyOpts,
    /// Output directory: `DIR/simulate` (paper figures) and `DIR/certify` (report).
    #[arg(long, default_value = "out")]
    out: PathBuf,
}

/// `--control-rate`: a positive number of Hz or `continuous`.
fn parse_control_rate(text: &str) -> Result<Option<f64>, String> {
    match text.trim() {
        "continuous" => Ok(None),
        t => match t.parse::<f64>() {
            Ok(hz) if hz.is_finite() && (1e-3..=1e6).contains(&hz) => Ok(Some(hz)),
            _ => Err(format!(
                "--control-rate: {t:?} is not a rate in [1e-3, 1e6] Hz or `continuous`"
            )),
        },
    }
}

fn config_of(o: &CertifyOpts) -> Result<(Config, Variant), CliError> {
    let g = parse_gains(&o.gains).map_err(CliError::Usage)?;
    let variant = o.variant.build().map_err(CliError::Usage)?;
    let default_samples = if matches!(variant, Variant::Nominal) {
        NOMINAL_SAMPLES
    } else {
        BOUNDED_SAMPLES
    };
    let cfg = Config {
        samples: o.samples.unwrap_or(default_samples),
        rtol: o.rtol.unwrap_or(if matches!(variant, Variant::Nominal) {
            Config::default().rtol
        } else {
            BOUNDED_RTOL
        }),
        max_steps: o.max_steps.unwrap_or(Config::default().max_steps),
        control_rate: o
            .control_rate
            .as_deref()
            .map_or(
                Ok(Some(nh3d_certify::DEFAULT_CONTROL_RATE)),
                parse_control_rate,
            )
            .map_err(CliError::Usage)?,
        seed: o.seed,
        gains: [g.k1, g.k2, g.k3, g.k4, g.k5],
        t_end: o.t_end,
        ..Config::default()
    };
    validated(cfg)?;
    Ok((cfg, variant))
}

/// `cfg` checked ([`Config::validate`]), its errors naming the option.
fn validated(cfg: Config) -> Result<Config, CliError> {
    cfg.validate().map_err(|e| {
        let flag = match e {
            nh3d_certify::CertifyError::InvalidConfig { field, .. } => match field {
                "samples" => "--samples",
                "t_end" | "dt_out" => "--t-end",
                "rtol" => "--rtol",
                "max_steps" => "--max-steps",
                "control_rate" => "--control-rate",
                "sensing.rate" => "--rate",
                "sensing.noise_pos" => "--noise pos",
                "sensing.noise_ang" => "--noise ang",
                "sensing.delay" => "--delay",
                f if f.starts_with("gains") => "--gains",
                _ => "option",
            },
            _ => "option",
        };
        CliError::Usage(format!("{flag}: {e}"))
    })?;
    Ok(cfg)
}

/// `cfg` with the sensing of `--rate`, `--noise`, `--delay` (unchanged
/// without them): every variant sampled at `--rate`, which also becomes
/// the bounded variants' control rate.
fn with_sensing(cfg: Config, a: &CertifyArgs) -> Result<Config, CliError> {
    let usage = CliError::Usage;
    let Some(sensing) = a
        .sensing
        .build(a.rate, cfg.seed, cfg.t_end)
        .map_err(usage)?
    else {
        return Ok(cfg);
    };
    if a.opts.control_rate.is_some() {
        return Err(usage(
            "--rate and --control-rate: give one (with --rate every variant, the nominal law \
             included, runs as a sampled-data loop at that rate)"
                .to_owned(),
        ));
    }
    let cfg = validated(Config {
        sensing: Some(nh3d_certify::SensingConfig {
            rate: sensing.rate,
            noise_pos: sensing.noise.pos,
            noise_ang: sensing.noise.ang,
            delay: sensing.delay,
        }),
        ..cfg
    })?;
    // Checked as `sensing.rate` (named --rate): the same range.
    Ok(Config {
        control_rate: Some(sensing.rate),
        ..cfg
    })
}

/// Whether a summary has no violation (exit code 0):
/// [`Summary::clean`], the one rule (every check that applies; under a
/// noisy or delayed sensing V rising is measured, not a check). Integration
/// failures and trajectories that have not converged by `t_end` are counted
/// and printed (and listed in the report) but do not change the exit code.
#[must_use]
pub fn clean(s: &Summary) -> bool {
    s.clean()
}

/// One line per summary for stdout: the bounded checks.
fn bounded_line(s: &Summary) -> String {
    let mut per = String::new();
    for st in &s.strata {
        per.push_str(&format!(
            " {}: {}/{} converged{};",
            st.stratum.name(),
            st.converged,
            st.count,
            st.max_settle.map_or(String::new(), |m| format!(
                " (median {:.2} s, max {:.2} s)",
                st.median_settle.unwrap_or(f64::NAN),
                m
            ))
        ));
    }
    format!(
        "variant {}: input violations {} trajectories / {} steps (max excess {}); V increases {} trajectories (max rel. {}); barrier {}; failures {}; converged (V <= 1e-6) {}/{}; paths passthrough {}, QP {}, fallback {}, clipped {}; hold check scaled {}, repaired {}, stopped {}{}\nper stratum:{per}",
        s.variant.name,
        s.input_violations,
        s.input_violation_steps,
        largest(s.max_input_excess),
        s.v_increases,
        largest(s.max_v_increase),
        s.barrier_violations,
        s.failures,
        s.converged,
        s.samples,
        s.paths.passthrough,
        s.paths.qp,
        s.paths.fallback,
        s.paths.clipped,
        s.paths.hold_scaled,
        s.paths.hold_repaired,
        s.paths.hold_stopped,
        solver_note(s)
    )
}

/// The QP solver of a saturated run and, for `cross-check`, what it found.
fn solver_note(s: &Summary) -> String {
    match s.variant.solver.as_deref() {
        None => String::new(),
        Some("cross-check") => format!(
            "; QP solver cross-check (Clarabel's answers flown, exact solver alongside): {} QPs, largest disagreement {:.3e} of the box ({:.3e} on polished answers; {:.3e} on {} unpolished, Clarabel's error against the certified exact answer), {} path mismatches",
            s.paths.cross_checked,
            s.paths.cross_max_disagreement,
            s.paths.cross_max_disagreement_polished,
            s.paths.cross_max_disagreement_unpolished,
            s.paths.cross_unpolished,
            s.paths.cross_path_mismatches
        ),
        Some(name) => format!("; QP solver {name}"),
    }
}

/// The progress bar of `samples` samples (hidden with `--quiet`).
fn progress_bar(samples: usize, quiet: bool) -> ProgressBar {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(samples as u64)
    };
    if let Ok(style) = ProgressStyle::with_template(
        "certify {bar:40} {pos}/{len} samples  {elapsed_precise} (eta {eta})",
    ) {
        bar.set_style(style);
    }
    bar
}

fn certify_into(
    cfg: &Config,
    variant: &Variant,
    quiet: bool,
    out: &Path,
    extra: &[LinkedFigure],
    sections: &[HtmlSection],
) -> Result<ExitCode, CliError> {
    let bar = progress_bar(cfg.samples, quiet);
    let cert = run_variant(cfg, variant, &|done| bar.set_position(done as u64))
        .map_err(|e| CliError::Failure(e.to_string()))?;
    bar.finish_and_clear();
    report_into(cert, out, extra, sections)
}

/// Writes the report of `cert` into `out` and prints its verdict; the exit
/// code of [`clean`].
fn report_into(
    cert: Certification,
    out: &Path,
    extra: &[LinkedFigure],
    sections: &[HtmlSection],
) -> Result<ExitCode, CliError> {
    let Certification { summary, timing } = cert;
    let bounded = (summary.variant.name != Variant::Nominal.name()).then(|| bounded_line(&summary));
    // A bounded variant's own checks (inputs in the box, V never rising,
    // paths) go into the report too, not only to stdout: the header's
    // verdict covers the bound and barrier checks only.
    let mut all = sections.to_vec();
    if let Some(line) = &bounded {
        let text = nh3d_report::html_escape(line);
        all.push(HtmlSection {
            id: "bounded-checks".into(),
            title: format!("Bounded-variant checks ({})", summary.variant.name),
            html: format!(
                "<p>Checked at every accepted integration step (sampled runs: the held input).</p>\n<pre>{text}</pre>\n"
            ),
        });
    }
    write_report_with_sections(
        &summary,
        Some(CERTIFICATE_JSON),
        out,
        extra,
        &all,
        Some(&timing),
    )
    .map_err(|e| CliError::Failure(e.to_string()))?;
    let clean = clean(&summary);
    if let Some(line) = &bounded {
        println!("nh3d certify: {line}");
    }
    let threads = threads_text(timing.threads);
    let took = match timing.shards.len() {
        1 => format!("{:.1} s, {threads}", timing.wall_s),
        n => format!(
            "merged {n} shards: {:.1} s summed over the shards, up to {threads} each",
            timing.wall_s
        ),
    };
    // The GES bound's numbers only where it applies (the nominal law).
    let ges = match (summary.k_estimate, summary.max_bound_ratio) {
        (Some(k), Some(ratio)) => format!(
            "; K estimate {}, max bound ratio {}",
            nh3d_report::sig(k, 5),
            nh3d_report::sig(ratio, 10)
        ),
        _ => String::new(),
    };
    println!("nh3d certify: {} ({took}{ges})", verdict(&summary));
    print!("{}", summary.cost_lines());
    println!("report: {}", out.join("report.html").display());
    // Bound or barrier violations are a failed certification (exit 1);
    // integration failures are listed in the report but do not change the
    // exit code (they are not evidence against the theorem).
    Ok(if clean {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Runs `nh3d certify` (one run, one shard, or `merge`).
pub fn run_certify(a: &CertifyArgs) -> Result<ExitCode, CliError> {
    if let Some(CertifyAction::Merge(m)) = &a.action {
        return run_merge(m);
    }
    let (cfg, variant) = config_of(&a.opts)?;
    let cfg = with_sensing(cfg, a)?;
    if let Some(shard) = a.shard {
        if shard.count() > cfg.samples {
            return Err(CliError::Usage(format!(
                "--shard: {shard} splits {} samples into {} shards, so a shard would be empty",
                cfg.samples,
                shard.count()
            )));
        }
    }
    prepare_dir(&a.out).map_err(|e| CliError::Failure(e.to_string()))?;
    match a.shard {
        Some(shard) => run_one_shard(&cfg, &variant, shard, a.opts.quiet, &a.out),
        None => certify_into(&cfg, &variant, a.opts.quiet, &a.out, &[], &[]),
    }
}

/// `nh3d certify --shard K/N`: the shard's partial result, no report. The
/// verdict is the merge's: a shard that wrote its result exits 0.
fn run_one_shard(
    cfg: &Config,
    variant: &Variant,
    shard: Shard,
    quiet: bool,
    out: &Path,
) -> Result<ExitCode, CliError> {
    let bar = progress_bar(shard.len(cfg.samples), quiet);
    let partial = run_shard(cfg, variant, shard, &|done| bar.set_position(done as u64))
        .map_err(|e| CliError::Failure(e.to_string()))?;
    bar.finish_and_clear();
    let path = partial
        .write(out)
        .map_err(|e| CliError::Failure(e.to_string()))?;
    let t = &partial.timing;
    println!(
        "nh3d certify: shard {shard}: {} of {} samples in {:.1} s ({} threads); partial result {}",
        t.samples,
        cfg.samples,
        t.wall_s + t.tolerance_study_s,
        t.threads,
        path.display()
    );
    println!(
        "when all {} shards are done: nh3d certify merge {}",
        shard.count(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// `nh3d certify merge`: partial results that cannot be read are an I/O
/// failure (exit 1); partial results that do not make one whole run
/// (missing, overlapping, of different configurations, not partial
/// results) are bad input (exit 2).
fn run_merge(m: &MergeArgs) -> Result<ExitCode, CliError> {
    let err = |e: MergeError| match e {
        MergeError::Read { .. } => CliError::Failure(e.to_string()),
        other => CliError::Usage(format!("merge: {other}")),
    };
    let parts = read_partials(&m.inputs).map_err(err)?;
    let cert = merge(parts).map_err(err)?;
    prepare_dir(&m.out).map_err(|e| CliError::Failure(e.to_string()))?;
    report_into(cert, &m.out, &[], &[])
}

/// Runs `nh3d report`: `nh3d simulate --out DIR/simulate`, then
/// `nh3d certify --out DIR/certify` with the simulation figures shown in the report.
pub fn run_report(a: &ReportArgs) -> Result<ExitCode, CliError> {
    let (cfg, variant) = config_of(&a.opts)?;
    let sim_dir = a.out.join("simulate");
    let cert_dir = a.out.join("certify");
    prepare_dir(&sim_dir).map_err(|e| CliError::Failure(e.to_string()))?;
    prepare_dir(&cert_dir).map_err(|e| CliError::Failure(e.to_string()))?;
    let sim_code = crate::simulate::run(&crate::simulate::SimulateArgs::paper(sim_dir.clone()))?;
    let mut figs: Vec<String> = std::fs::read_dir(&sim_dir)
        .map_err(|e| CliError::Failure(format!("{}: {e}", sim_dir.display())))?
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.ends_with(".svg") && !n.starts_with('.'))
        .collect();
    figs.sort();
    let extra: Vec<LinkedFigure> = figs
        .iter()
        .map(|n| LinkedFigure {
            href: format!("../simulate/{n}"),
            caption: format!(
                "{} (PNG: ../simulate/{}.png), from nh3d simulate with the paper's initial conditions and gains",
                n.trim_end_matches(".svg"),
                n.trim_end_matches(".svg")
            ),
        })
        .collect();
    let t0 = std::time::Instant::now();
    let bounded = crate::bounded::run(&a.out.join("bounded"), &cfg)?;
    println!(
        "nh3d report: bounded redesign ({:.1} s): {}",
        t0.elapsed().as_secs_f64(),
        crate::bounded::summary_line(&bounded)
    );
    let sections = [crate::bounded::section(&bounded)];
    let code = certify_into(&cfg, &variant, a.opts.quiet, &cert_dir, &extra, &sections)?;
    Ok(if sim_code == ExitCode::SUCCESS {
        code
    } else {
        sim_code
    })
}

/// `"1 thread"`, `"2 threads"`.
fn threads_text(n: usize) -> String {
    if n == 1 {
        "1 thread".to_owned()
    } else {
        format!("{n} threads")
    }
}

/// A largest value over the trajectories in prose; `"none"` where there was
/// nothing to take the maximum of (the fold's `-inf`) or it is not a number.
fn largest(x: f64) -> String {
    if x.is_finite() {
        nh3d_report::num(x)
    } else {
        "none".to_owned()
    }
}

#[cfg(test)]
mod prose_tests {
    use super::{largest, threads_text};

    /// Issue 15 item 9: "1 threads" and "max input excess ... -inf".
    #[test]
    fn counts_and_empty_maxima_read_as_prose() {
        assert_eq!(threads_text(1), "1 thread");
        assert_eq!(threads_text(2), "2 threads");
        assert_eq!(largest(f64::NEG_INFINITY), "none");
        assert_eq!(largest(f64::NAN), "none");
        assert_eq!(largest(-0.0), "0");
        assert_eq!(largest(3.2e-5), "3.2e-5");
    }
}
