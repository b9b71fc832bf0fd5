//! `nh3d certify` (Monte Carlo certification of Theorem 1, HTML report) and
//! `nh3d report` (the paper's figures plus the certification).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use nh3d_certify::{run, verdict, write_report_with_figures, Config, LinkedFigure};

use crate::args::{parse_gains, PAPER_GAINS};
use crate::fsutil::prepare_dir;
use crate::CliError;

/// The proof certificate, embedded so that the binary works from any directory.
pub const CERTIFICATE_JSON: &str = include_str!("../../../docs/certificate.json");

/// Options shared by `nh3d certify` and `nh3d report`.
#[derive(Args, Debug, Clone)]
pub struct CertifyOpts {
    /// Number of sampled initial conditions (>= 1).
    #[arg(long, default_value_t = 10_000)]
    samples: usize,
    /// Seed of the sampler.
    #[arg(long, default_value_t = Config::default().seed)]
    seed: u64,
    /// Gains `k1,k2,k3,k4,k5` (every stratum except random-gains).
    #[arg(long, default_value = PAPER_GAINS, allow_hyphen_values = true)]
    gains: String,
    /// Integration horizon per trajectory (s).
    #[arg(long, default_value_t = Config::default().t_end, allow_hyphen_values = true)]
    t_end: f64,
    /// Hide the progress bar.
    #[arg(long)]
    quiet: bool,
}

/// `nh3d certify`.
#[derive(Args, Debug)]
pub struct CertifyArgs {
    #[command(flatten)]
    opts: CertifyOpts,
    /// Output directory (report.html, summary.json, figures).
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

fn config_of(o: &CertifyOpts) -> Result<Config, CliError> {
    let g = parse_gains(&o.gains).map_err(CliError::Usage)?;
    let cfg = Config {
        samples: o.samples,
        seed: o.seed,
        gains: [g.k1, g.k2, g.k3, g.k4, g.k5],
        t_end: o.t_end,
        ..Config::default()
    };
    cfg.validate().map_err(|e| {
        let flag = match e {
            nh3d_certify::CertifyError::InvalidConfig { field, .. } => match field {
                "samples" => "--samples",
                "t_end" | "dt_out" => "--t-end",
                f if f.starts_with("gains") => "--gains",
                _ => "option",
            },
            _ => "option",
        };
        CliError::Usage(format!("{flag}: {e}"))
    })?;
    Ok(cfg)
}

fn certify_into(
    cfg: &Config,
    quiet: bool,
    out: &Path,
    extra: &[LinkedFigure],
) -> Result<ExitCode, CliError> {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(cfg.samples as u64)
    };
    if let Ok(style) = ProgressStyle::with_template(
        "certify {bar:40} {pos}/{len} samples  {elapsed_precise} (eta {eta})",
    ) {
        bar.set_style(style);
    }
    let summary = run(cfg, &|done| bar.set_position(done as u64))
        .map_err(|e| CliError::Failure(e.to_string()))?;
    bar.finish_and_clear();
    write_report_with_figures(&summary, Some(CERTIFICATE_JSON), out, extra)
        .map_err(|e| CliError::Failure(e.to_string()))?;
    let clean = summary.bound_violations == 0 && summary.barrier_violations == 0;
    println!(
        "nh3d certify: {} ({:.1} s, {} threads; K estimate {:.4}, max bound ratio {:.9})",
        verdict(&summary),
        summary.timing.wall_s,
        summary.timing.threads,
        summary.k_estimate,
        summary.max_bound_ratio
    );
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

/// Runs `nh3d certify`.
pub fn run_certify(a: &CertifyArgs) -> Result<ExitCode, CliError> {
    let cfg = config_of(&a.opts)?;
    prepare_dir(&a.out).map_err(CliError::Failure)?;
    certify_into(&cfg, a.opts.quiet, &a.out, &[])
}

/// Runs `nh3d report`: `nh3d simulate --out DIR/simulate`, then
/// `nh3d certify --out DIR/certify` with the simulation figures shown in the report.
pub fn run_report(a: &ReportArgs) -> Result<ExitCode, CliError> {
    let cfg = config_of(&a.opts)?;
    let sim_dir = a.out.join("simulate");
    let cert_dir = a.out.join("certify");
    prepare_dir(&sim_dir).map_err(CliError::Failure)?;
    prepare_dir(&cert_dir).map_err(CliError::Failure)?;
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
    let code = certify_into(&cfg, a.opts.quiet, &cert_dir, &extra)?;
    Ok(if sim_code == ExitCode::SUCCESS {
        code
    } else {
        sim_code
    })
}
