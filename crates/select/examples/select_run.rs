//! Runs a selection and prints the table and the wall time.
//! `cargo run --release -p nh3d-select --example select_run -- examples/select/park_auv.toml [--search-gains]`

use nh3d_select::{exit_code, run, SelectArgs};

fn main() {
    let mut a = std::env::args().skip(1);
    let config = a
        .next()
        .unwrap_or_else(|| "examples/select/park_auv.toml".into());
    let search_gains = a.any(|x| x == "--search-gains");
    let args = SelectArgs {
        config: config.into(),
        search_gains,
        out: "out/select".into(),
        quiet: false,
    };
    let t0 = std::time::Instant::now();
    match run(&args, &|_d, _t| {}) {
        Ok(o) => {
            print!("{}", o.terminal);
            println!(
                "wall time {:.2} s; files {:?}",
                t0.elapsed().as_secs_f64(),
                o.files
            );
            std::process::exit(exit_code(&o));
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
