//! `nh3d select --config FILE.toml`: choose a variant under actuator limits
//! (the work is in `nh3d-select`; this is the terminal front end).

use std::process::ExitCode;

use indicatif::{ProgressBar, ProgressStyle};
use nh3d_select::{exit_code, run, SelectArgs, SelectError};

use crate::CliError;

/// Run the selection with a progress bar; print the ranked table and the
/// recommendation. Exit code 0 if a candidate qualifies, 2 if none does.
pub fn run_select(args: &SelectArgs) -> Result<ExitCode, CliError> {
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(0)
    };
    if let Ok(style) = ProgressStyle::with_template(
        "select {bar:40} {pos}/{len} runs  {elapsed_precise} (eta {eta})",
    ) {
        bar.set_style(style);
    }
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let outcome = run(args, &progress).map_err(|e| match e {
        SelectError::Config { .. } | SelectError::Invalid { .. } => CliError::Usage(e.to_string()),
        other => CliError::Failure(other.to_string()),
    })?;
    bar.finish_and_clear();
    if !args.quiet {
        print!("{}", outcome.terminal);
    }
    let verdict = match &outcome.ranking.recommendation.winner {
        Some(w) => format!("recommended: {w}"),
        None => "no candidate qualifies (reasons above and in ranking.json)".to_owned(),
    };
    println!("nh3d select: {verdict}; wrote {}", args.out.display());
    Ok(ExitCode::from(
        u8::try_from(exit_code(&outcome)).unwrap_or(1),
    ))
}
