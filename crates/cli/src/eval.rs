//! `nh3d eval`: the law on CSV rows, streamed from stdin to stdout.

use std::io::{self, BufRead, BufWriter, Write};
use std::os::fd::AsFd;
use std::path::Path;
use std::process::ExitCode;

use clap::{Args, ValueEnum};

use crate::args::{parse_gains, parse_tuple, PAPER_GAINS};
use crate::CliError;

/// Frame of the input rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Frame {
    /// `rho,delta,gamma,zeta,theta` relative to the target.
    Spherical,
    /// `x,y,z,psi,theta`, converted relative to `--target` (no unwrapping:
    /// each row is independent).
    Cartesian,
}

/// Which implementation of the law to evaluate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Impl {
    /// The shipped, generated crate `nh3d-generated`.
    Generated,
    /// The hand-written reference `nh3d-law`.
    Reference,
    /// The single-precision law of the generated crate
    /// (`nh3d_generated::single`): the state (after the Cartesian map, in
    /// f64) is rounded to f32, `v, q, r_tilde, r` come from the f32 law,
    /// `V, e1, e2` from the f64 law at the same rounded state. Outside the
    /// f32 accuracy region the row's status is `outside-f32-region`.
    GeneratedF32,
}

/// Options of `nh3d eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Gains `k1,k2,k3,k4,k5` (each finite and > 0).
    #[arg(long, default_value = PAPER_GAINS, allow_hyphen_values = true)]
    gains: String,
    /// Frame of the input columns.
    #[arg(long, value_enum, default_value_t = Frame::Spherical)]
    frame: Frame,
    /// Target pose `x,y,z,psi,theta` (only with `--frame cartesian`); the
    /// pitch `theta` must be 0 (Theorem 1 covers only level targets, finding F1).
    #[arg(long, allow_hyphen_values = true)]
    target: Option<String>,
    /// Implementation of the law.
    #[arg(long = "impl", value_enum, default_value_t = Impl::Generated)]
    implementation: Impl,
}

const SPH_HEADER: [&str; 5] = ["rho", "delta", "gamma", "zeta", "theta"];
const CART_HEADER: [&str; 5] = ["x", "y", "z", "psi", "theta"];
const OUT_COLUMNS: &str = "v,q,r_tilde,r,V,e1,e2,status";

/// `v, q, r_tilde, r, V, e1, e2`.
type Outputs = [f64; 7];

macro_rules! eval_with {
    ($m:ident, $row:expr, $frame:expr, $target:expr, $gains:expr) => {{
        let row: [f64; 5] = $row;
        let k: [f64; 5] = $gains;
        let t: [f64; 5] = $target;
        let gains = $m::Gains {
            k1: k[0],
            k2: k[1],
            k3: k[2],
            k4: k[3],
            k5: k[4],
        };
        let state = match $frame {
            Frame::Spherical => Ok($m::Spherical {
                rho: row[0],
                delta: row[1],
                gamma: row[2],
                zeta: row[3],
                theta: row[4],
            }),
            Frame::Cartesian => $m::cartesian_to_spherical(
                &$m::Cartesian {
                    x: row[0],
                    y: row[1],
                    z: row[2],
                    psi: row[3],
                    theta: row[4],
                },
                &$m::Target {
                    x: t[0],
                    y: t[1],
                    z: t[2],
                    psi: t[3],
                    theta: t[4],
                },
            ),
        };
        state
            .and_then(|s| {
                let u = $m::law(&s, &gains)?;
                let v = $m::lyapunov(&s, &gains)?;
                let e = $m::errors(&s, &gains)?;
                Ok([u.v, u.q, u.r_tilde, u.r, v, e.e1, e.e2])
            })
            .map_err(|e| e.kind())
    }};
}

fn evaluate(
    imp: Impl,
    row: [f64; 5],
    frame: Frame,
    target: [f64; 5],
    gains: [f64; 5],
) -> Result<Outputs, &'static str> {
    match imp {
        Impl::Generated => eval_with!(nh3d_generated, row, frame, target, gains),
        Impl::Reference => eval_with!(nh3d_law, row, frame, target, gains),
        Impl::GeneratedF32 => evaluate_f32(row, frame, target, gains),
    }
}

/// `--impl generated-f32`: see [`Impl::GeneratedF32`].
fn evaluate_f32(
    row: [f64; 5],
    frame: Frame,
    target: [f64; 5],
    gains: [f64; 5],
) -> Result<Outputs, &'static str> {
    use nh3d_generated::single;
    let state = match frame {
        Frame::Spherical => row,
        Frame::Cartesian => {
            let [x, y, z, psi, theta] = row;
            let [tx, ty, tz, tpsi, ttheta] = target;
            nh3d_generated::cartesian_to_spherical(
                &nh3d_generated::Cartesian {
                    x,
                    y,
                    z,
                    psi,
                    theta,
                },
                &nh3d_generated::Target {
                    x: tx,
                    y: ty,
                    z: tz,
                    psi: tpsi,
                    theta: ttheta,
                },
            )
            .map_err(|e| e.kind())?
            .to_array()
        }
    };
    // Rounding to f32 is what the f32 law is for (a non-finite or huge value
    // stays non-finite, and the law names it).
    #[allow(clippy::cast_possible_truncation)]
    let (s32, g32) = (state.map(|x| x as f32), gains.map(|x| x as f32));
    let [k1, k2, k3, k4, k5] = g32;
    let gains32 = single::Gains { k1, k2, k3, k4, k5 };
    let u = single::law(&single::Spherical::from_array(s32), &gains32).map_err(|e| e.kind())?;
    let s64 = nh3d_generated::Spherical::from_array(s32.map(f64::from));
    let [k1, k2, k3, k4, k5] = g32.map(f64::from);
    let g64 = nh3d_generated::Gains { k1, k2, k3, k4, k5 };
    let v = nh3d_generated::lyapunov(&s64, &g64).map_err(|e| e.kind())?;
    let e = nh3d_generated::errors(&s64, &g64).map_err(|e| e.kind())?;
    Ok([
        f64::from(u.v),
        f64::from(u.q),
        f64::from(u.r_tilde),
        f64::from(u.r),
        v,
        e.e1,
        e.e2,
    ])
}

/// Formats a number with 17 significant digits (round-trips exactly).
pub fn num(x: f64) -> String {
    format!("{x:.16e}")
}

/// Strips a trailing `\n` / `\r\n`.
fn chomp(line: &mut Vec<u8>) {
    if line.last() == Some(&b'\n') {
        line.pop();
        if line.last() == Some(&b'\r') {
            line.pop();
        }
    }
}

/// Parses one data row: `Err((column, message))` (column 1-based, 0 for the row).
fn parse_row(line: &[u8], names: &[&str; 5]) -> Result<[f64; 5], (usize, String)> {
    let text = std::str::from_utf8(line)
        .map_err(|e| (0, format!("invalid UTF-8 at byte {}", e.valid_up_to())))?;
    let fields: Vec<&str> = text.split(',').collect();
    if fields.len() != 5 {
        return Err((0, format!("expected 5 fields, got {}", fields.len())));
    }
    let mut out = [0.0; 5];
    for (i, f) in fields.iter().enumerate() {
        out[i] = f.trim().parse::<f64>().map_err(|_| {
            let shown: String = f.trim().chars().take(40).collect();
            (i + 1, format!("{} = {shown:?} is not a number", names[i]))
        })?;
    }
    Ok(out)
}

/// Why [`run_rows`] stopped early.
enum Stop {
    /// A usage or I/O error, reported as such.
    Error(CliError),
    /// The reader of standard output went away (`nh3d eval | head`): not an
    /// error, the consumer chose to stop.
    ReaderGone,
}

impl From<CliError> for Stop {
    fn from(e: CliError) -> Stop {
        Stop::Error(e)
    }
}

/// A failed write to standard output.
fn write_err(e: io::Error) -> Stop {
    if e.kind() == io::ErrorKind::BrokenPipe {
        Stop::ReaderGone
    } else {
        Stop::Error(CliError::Io(format!("writing standard output: {e}")))
    }
}

/// A failed read of standard input.
fn read_err(e: io::Error) -> CliError {
    CliError::Io(format!("reading standard input: {e}"))
}

/// Whether descriptor 1 is the /dev/null that Rust's runtime put in place of
/// a closed standard output: /dev/null opened read-write (Linux's
/// `/proc/self/fdinfo`; elsewhere this reports `false`).
fn stdout_was_closed() -> bool {
    let is_null = std::fs::read_link("/proc/self/fd/1").is_ok_and(|p| p == Path::new("/dev/null"));
    is_null
        && std::fs::read_to_string("/proc/self/fdinfo/1").is_ok_and(|info| {
            info.lines()
                .find_map(|l| l.strip_prefix("flags:"))
                .and_then(|f| u32::from_str_radix(f.trim(), 8).ok())
                // O_ACCMODE = 3, O_RDWR = 2.
                .is_some_and(|flags| flags & 3 == 2)
        })
}

/// Runs `nh3d eval`.
pub fn run(a: &EvalArgs) -> Result<ExitCode, CliError> {
    match run_rows(a) {
        Ok(code) => Ok(code),
        Err(Stop::ReaderGone) => Ok(ExitCode::SUCCESS),
        Err(Stop::Error(e)) => Err(e),
    }
}

fn run_rows(a: &EvalArgs) -> Result<ExitCode, Stop> {
    let gains = parse_gains(&a.gains).map_err(CliError::Usage)?;
    let gains = [gains.k1, gains.k2, gains.k3, gains.k4, gains.k5];
    let target = match (&a.target, a.frame) {
        (None, _) => [0.0; 5],
        (Some(t), Frame::Cartesian) => {
            let target = parse_tuple("--target", CART_HEADER, t).map_err(CliError::Usage)?;
            // Finding F1: Theorem 1 covers only level targets; refuse the whole
            // run up front rather than print a `pitched-target` status per row.
            if target[4] != 0.0 {
                let e = nh3d_generated::LawError::PitchedTarget { theta: target[4] };
                return Err(CliError::Usage(format!("--target {t}: {e}")).into());
            }
            target
        }
        (Some(_), Frame::Spherical) => {
            return Err(CliError::Usage(
                "--target is only meaningful with --frame cartesian".into(),
            )
            .into())
        }
    };
    let names = match a.frame {
        Frame::Spherical => SPH_HEADER,
        Frame::Cartesian => CART_HEADER,
    };
    let stdin = io::stdin();
    let mut input = stdin.lock();
    // A closed standard output must be an error, not a silent success. Rust's
    // runtime reopens a closed descriptor 0-2 as /dev/null (read-write) at
    // start-up, so `nh3d eval >&-` would write every row into /dev/null and
    // exit 0; a shell's `>/dev/null` opens it write-only, which is left alone.
    if stdout_was_closed() {
        return Err(CliError::Io(
            "standard output is closed: nothing could be written (redirect it to a file or /dev/null)"
                .into(),
        )
        .into());
    }
    // Write through a duplicate of descriptor 1, as a `File`, not through
    // `io::stdout()`, which ignores EBADF.
    let stdout = io::stdout()
        .as_fd()
        .try_clone_to_owned()
        .map_err(|e| CliError::Io(format!("standard output is not open: {e}")))?;
    let mut out = BufWriter::new(std::fs::File::from(stdout));

    let mut line = Vec::new();
    if input.read_until(b'\n', &mut line).map_err(read_err)? == 0 {
        return Err(Stop::Error(CliError::Usage(format!(
            "empty input: expected the header {}",
            names.join(",")
        ))));
    }
    chomp(&mut line);
    let header_ok = std::str::from_utf8(&line)
        .map(|h| {
            let h = h.trim_start_matches('\u{feff}');
            h.split(',').map(str::trim).eq(names.iter().copied())
        })
        .unwrap_or(false);
    if !header_ok {
        let shown: String = String::from_utf8_lossy(&line).chars().take(80).collect();
        return Err(Stop::Error(CliError::Usage(format!(
            "bad header {shown:?}: expected {} (for --frame {})",
            names.join(","),
            match a.frame {
                Frame::Spherical => "spherical",
                Frame::Cartesian => "cartesian",
            }
        ))));
    }
    writeln!(out, "{},{OUT_COLUMNS}", names.join(",")).map_err(write_err)?;

    let mut all_ok = true;
    // Data rows (blank lines skipped) and physical lines (the header is line 1).
    let mut row_no = 0usize;
    let mut line_no = 1usize;
    loop {
        line.clear();
        if input.read_until(b'\n', &mut line).map_err(read_err)? == 0 {
            break;
        }
        line_no += 1;
        chomp(&mut line);
        if line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        row_no += 1;
        let text = match parse_row(&line, &names) {
            Err((col, msg)) => {
                all_ok = false;
                if col == 0 {
                    let _ = writeln!(
                        io::stderr(),
                        "nh3d eval: row {row_no} (line {line_no}): parse error: {msg}"
                    );
                } else {
                    let _ = writeln!(
                        io::stderr(),
                        "nh3d eval: row {row_no} (line {line_no}), column {col}: parse error: {msg}"
                    );
                }
                ",,,,,,,,,,,,parse-error".to_string()
            }
            Ok(row) => {
                let inputs: Vec<String> = row.iter().map(|&x| num(x)).collect();
                match evaluate(a.implementation, row, a.frame, target, gains) {
                    Ok(o) => {
                        let outs: Vec<String> = o.iter().map(|&x| num(x)).collect();
                        format!("{},{},ok", inputs.join(","), outs.join(","))
                    }
                    Err(kind) => {
                        all_ok = false;
                        format!("{},,,,,,,,{kind}", inputs.join(","))
                    }
                }
            }
        };
        writeln!(out, "{text}").map_err(write_err)?;
    }
    out.flush().map_err(write_err)?;
    Ok(if all_ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows() {
        assert_eq!(
            parse_row(b"1,2,3,4,5", &SPH_HEADER).unwrap(),
            [1.0, 2.0, 3.0, 4.0, 5.0]
        );
        assert_eq!(parse_row(b"1,2,3,4", &SPH_HEADER).unwrap_err().0, 0);
        assert_eq!(parse_row(b"1,2,x,4,5", &SPH_HEADER).unwrap_err().0, 3);
        assert_eq!(parse_row(b"1,2,\xff,4,5", &SPH_HEADER).unwrap_err().0, 0);
        let x = 0.1f64 + 0.2;
        assert_eq!(num(x).parse::<f64>().unwrap(), x);
    }

    // Fuzz: arbitrary bytes as a data row never panic; an accepted row is
    // evaluated by both implementations without panicking, and every Ok
    // output is finite (errors are typed kinds).
    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 50_000,
            failure_persistence: None,
            ..proptest::prelude::ProptestConfig::default()
        })]
        #[test]
        fn arbitrary_row_bytes_never_panic(
            bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..120),
            frame_cart in proptest::prelude::any::<bool>(),
        ) {
            let mut line = bytes.clone();
            chomp(&mut line);
            if let Ok(row) = parse_row(&line, &SPH_HEADER) {
                let frame = if frame_cart { Frame::Cartesian } else { Frame::Spherical };
                for imp in [Impl::Generated, Impl::Reference, Impl::GeneratedF32] {
                    if let Ok(out) = evaluate(imp, row, frame, [0.0; 5], [0.6, 0.5, 0.25, 1.0, 0.5]) {
                        proptest::prop_assert!(out.iter().all(|x| x.is_finite()));
                    }
                }
            }
        }

        #[test]
        fn numeric_looking_rows_parse_or_name_the_column(
            fields in proptest::collection::vec("[-+0-9.eEinfINFaN ]{0,12}", 0..8),
        ) {
            let line = fields.join(",");
            match parse_row(line.as_bytes(), &SPH_HEADER) {
                Ok(row) => proptest::prop_assert_eq!(fields.len(), 5, "{:?}", row),
                Err((col, msg)) => {
                    proptest::prop_assert!(col <= 5);
                    proptest::prop_assert!(!msg.is_empty());
                }
            }
        }
    }

    /// `generated-f32` answers with the f32 law inside its region (close to
    /// the f64 law) and with the typed status outside it.
    #[test]
    fn generated_f32_is_the_f32_law_with_its_region() {
        let g = [0.6, 0.5, 0.25, 1.0, 0.5];
        let row = [2.0, 0.3, -0.2, 0.4, 0.1];
        let a = evaluate(Impl::GeneratedF32, row, Frame::Spherical, [0.0; 5], g).unwrap();
        let b = evaluate(Impl::Generated, row, Frame::Spherical, [0.0; 5], g).unwrap();
        for (x, y) in a.iter().zip(&b).take(4) {
            assert!((x - y).abs() <= 1e-5 * y.abs().max(1.0), "{a:?} vs {b:?}");
        }
        assert_ne!(a[..4], b[..4], "f32 results are rounded, not the f64 law");
        let near_barrier = [1.0, 0.3, -0.2, 1.5697, 0.1];
        assert_eq!(
            evaluate(
                Impl::GeneratedF32,
                near_barrier,
                Frame::Spherical,
                [0.0; 5],
                g
            ),
            Err("outside-f32-region")
        );
        assert!(evaluate(Impl::Generated, near_barrier, Frame::Spherical, [0.0; 5], g).is_ok());
        let cart = [1.0, 2.0, 3.0, 0.1, 0.2];
        assert!(evaluate(Impl::GeneratedF32, cart, Frame::Cartesian, [0.0; 5], g).is_ok());
    }

    #[test]
    fn same_row_shape() {
        // A parse-error row has the same number of fields as an ok row.
        assert_eq!(",,,,,,,,,,,,parse-error".split(',').count(), 13);
    }
}
