//! `nh3d-robustness [--out DIR] [--quick]`: runs the robustness study
//! (zero-order hold, measurement noise, input delay; nominal, saturated and
//! clipped side by side, and the saturated variant with the opt-in terminal
//! region) and writes CSV tables, figures and `DIR/report.html` (default
//! `out/robustness`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use nh3d_robustness::{report, run_all, Config};

fn main() -> ExitCode {
    let mut out = PathBuf::from("out/robustness");
    let mut cfg = Config::full();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => match args.next() {
                Some(d) => out = PathBuf::from(d),
                None => {
                    eprintln!("error: --out needs a directory");
                    return ExitCode::from(2);
                }
            },
            "--quick" => cfg = Config::reduced(),
            "-h" | "--help" => {
                println!("usage: nh3d-robustness [--out DIR] [--quick]");
                return ExitCode::SUCCESS;
            }
            other => {
                eprintln!("error: unknown argument `{other}` (usage: nh3d-robustness [--out DIR] [--quick])");
                return ExitCode::from(2);
            }
        }
    }
    let t = Instant::now();
    let runs = run_all(&cfg);
    let sim_s = t.elapsed().as_secs_f64();
    match report::write_all(&out, &cfg, &runs) {
        Ok(findings) => {
            println!("robustness study: {} runs in {sim_s:.2} s", runs.len());
            for f in &findings {
                println!("- {f}");
            }
            println!("wrote {}", out.join("report.html").display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
