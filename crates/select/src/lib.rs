#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod config;
mod eval;
mod report;
mod scenario;
mod search;

use core::fmt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;

pub use config::{
    line_of, parse, Candidate, CandidateSpec, CartesianBox, ControlRate, Kind, Limits, NoiseSpec,
    Range, Region, Requirements, SearchSettings, SelectConfig, SensingSpec, Shell, SimSettings,
    SphericalBox, TerminalSpec, TerminalTable, UltimateBound, MAX_CANDIDATES, MAX_CONTROL_PERIODS,
};
pub use eval::{evaluate, excess, ultimate_met, EvalSettings, Requirement, Trajectory};
pub use report::{
    aggregate, nearest_rank, rank, recommend, render_html, render_markdown, render_terminal,
    write_pareto_svg, CandidateResult, Ranking, Recommendation, RequirementFailure, WorstCase,
};
pub use scenario::{draw, PartId, Start};
pub use search::{search_gains, shape_gains, SearchResult, SearchTrial};

/// Arguments of `nh3d select`.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct SelectArgs {
    /// The selection configuration (TOML; schema in the nh3d-select README).
    #[arg(long)]
    pub config: PathBuf,
    /// Also search positive gains that maximise c = min{k1, k1 k2, k1 k3, k4, k5}
    /// while the nominal law stays within the limits over the region; the
    /// best gains found join the candidates as `nominal-searched`.
    #[arg(long)]
    pub search_gains: bool,
    /// Output directory (report.html, table.md, ranking.json, pareto.svg, search.json).
    #[arg(long, default_value = "out/select")]
    pub out: PathBuf,
    /// Do not print the table (the caller may still show `Outcome::terminal`).
    #[arg(long)]
    pub quiet: bool,
}

/// Everything that can go wrong (never a panic on bad input).
#[derive(Debug, Clone, PartialEq)]
pub enum SelectError {
    /// The file is not valid TOML or does not match the schema (unknown
    /// key, wrong type, missing key). `line` is 1-based.
    Config {
        /// Line of the error, when the parser knows it.
        line: Option<usize>,
        /// The parser's message (names the key).
        message: String,
    },
    /// A value outside its documented range.
    Invalid {
        /// Best-effort line of the key.
        line: Option<usize>,
        /// The key (`requirements.eps`, `candidate[2].alpha`, ...).
        key: String,
        /// What is required.
        message: String,
    },
    /// The sampler could not produce a start.
    Sampling {
        /// Start index.
        index: usize,
        /// Why.
        message: String,
    },
    /// Reading or writing a file failed.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        message: String,
    },
    /// Drawing the Pareto plot failed.
    Plot(String),
}

impl SelectError {
    /// Stable kebab-case name.
    #[must_use]
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Config { .. } => "config",
            Self::Invalid { .. } => "invalid",
            Self::Sampling { .. } => "sampling",
            Self::Io { .. } => "io",
            Self::Plot(_) => "plot",
        }
    }
}

impl fmt::Display for SelectError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let at = |l: &Option<usize>| l.map_or_else(String::new, |l| format!(" at line {l}"));
        match self {
            Self::Config { line, message } => write!(f, "config error{}: {message}", at(line)),
            Self::Invalid { line, key, message } => {
                write!(f, "invalid config{}: `{key}` {message}", at(line))
            }
            Self::Sampling { index, message } => write!(f, "sampling start {index}: {message}"),
            Self::Io { path, message } => write!(f, "{}: {message}", path.display()),
            Self::Plot(m) => write!(f, "pareto plot: {m}"),
        }
    }
}

impl std::error::Error for SelectError {}

/// Result of [`run`].
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The ranking (also in `ranking.json`).
    pub ranking: Ranking,
    /// The gain search (with `--search-gains`; also in `search.json`).
    pub search: Option<SearchResult>,
    /// The ranked table and the recommendation for the terminal.
    pub terminal: String,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Wall time in seconds.
    pub wall_s: f64,
}

/// `0` when a candidate qualifies, `2` when none does (the reasons are in
/// [`Outcome::terminal`] and `ranking.json`).
#[must_use]
pub fn exit_code(outcome: &Outcome) -> i32 {
    if outcome.ranking.recommendation.winner.is_some() {
        0
    } else {
        2
    }
}

/// Evaluates every candidate on the scenario set (in parallel; `progress`
/// is called with `(done, total)` trajectories) and ranks them. Writes nothing.
///
/// # Errors
/// As [`parse`] and [`draw`].
pub fn select(
    cfg: &SelectConfig,
    candidates: &[Candidate],
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Ranking, SelectError> {
    let starts = draw(&cfg.region)?;
    let settings = EvalSettings::of(cfg);
    let n = starts.len();
    let total = n * candidates.len();
    let done = AtomicUsize::new(0);
    let pairs: Vec<(usize, usize)> = (0..candidates.len())
        .flat_map(|c| (0..n).map(move |s| (c, s)))
        .collect();
    let trajs: Vec<Trajectory> = pairs
        .par_iter()
        .map(|&(c, s)| {
            let t = evaluate(&candidates[c], &cfg.limits, &starts[s], &settings);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            t
        })
        .collect();
    let mut results: Vec<CandidateResult> = candidates
        .iter()
        .enumerate()
        .map(|(c, cand)| aggregate(cfg, cand, &trajs[c * n..(c + 1) * n]))
        .collect();
    rank(&mut results);
    let recommendation = recommend(cfg, &results);
    Ok(Ranking {
        samples: n,
        seed: cfg.region.seed,
        limits: cfg.limits,
        requirements: cfg.requirements,
        t_end: cfg.t_end(),
        control_rate: match cfg.sensing {
            Some(sn) => Some(sn.rate),
            None => settings.control_rate,
        },
        sensing: cfg.sensing,
        candidates: results,
        recommendation,
    })
}

/// `nh3d select`: reads the configuration, optionally runs the gain
/// search, evaluates every candidate, writes `table.md`, `ranking.json`,
/// `pareto.svg`, `report.html` (and `search.json`) atomically into `args.out`.
///
/// # Errors
/// [`SelectError`]; on a configuration error nothing is written.
pub fn run(
    args: &SelectArgs,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Outcome, SelectError> {
    let t0 = Instant::now();
    let text = std::fs::read_to_string(&args.config).map_err(|e| SelectError::Io {
        path: args.config.clone(),
        message: e.to_string(),
    })?;
    let cfg = parse(&text)?;
    let mut candidates = cfg.candidates(&text)?;
    let search = if args.search_gains {
        let s = search_gains(&cfg, progress)?;
        if let Some(b) = &s.best {
            candidates.push(Candidate {
                name: "nominal-searched".to_owned(),
                variant: nh3d_certify::Variant::Nominal,
                gains: b.gains_struct(),
                terminal: None,
            });
        }
        Some(s)
    } else {
        None
    };
    let ranking = select(&cfg, &candidates, progress)?;
    // All files of the run appear together (nh3d_report::OutputSet).
    let io = |e: nh3d_report::OutputError| SelectError::Io {
        path: args.out.clone(),
        message: e.to_string(),
    };
    let mut set = nh3d_report::OutputSet::new(&args.out).map_err(io)?;
    let md = render_markdown(&ranking, search.as_ref());
    set.write("table.md", md.as_bytes()).map_err(io)?;
    let json = serde_json::to_string_pretty(&ranking).map_err(|e| SelectError::Io {
        path: args.out.join("ranking.json"),
        message: e.to_string(),
    })?;
    set.write("ranking.json", json.as_bytes()).map_err(io)?;
    let svg = write_pareto_svg(&ranking)?;
    set.write("pareto.svg", svg.as_bytes()).map_err(io)?;
    let html =
        render_html(&ranking, search.as_ref(), &args.config, args.search_gains).map_err(io)?;
    set.write("report.html", html.as_bytes()).map_err(io)?;
    if let Some(s) = &search {
        let json = serde_json::to_string_pretty(s).map_err(|e| SelectError::Io {
            path: args.out.join("search.json"),
            message: e.to_string(),
        })?;
        set.write("search.json", json.as_bytes()).map_err(io)?;
    }
    let files = set.commit().map_err(io)?;
    let terminal = render_terminal(&ranking, search.as_ref());
    Ok(Outcome {
        ranking,
        search,
        terminal,
        files,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}
