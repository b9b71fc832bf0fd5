//! `nh3d eval` and its standard streams: exit code 3 for I/O errors (a closed
//! or full standard output), a quiet 0 when the reader stops early, and row
//! numbers that count data rows while line numbers count lines.

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_nh3d");

const HEADER: &str = "rho,delta,gamma,zeta,theta\n";
const GOOD_ROW: &str = "1,0.1,0.2,0.3,0.1\n";

fn input_file(name: &str, contents: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("eval-io");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, contents).unwrap();
    path
}

/// Runs `nh3d eval < input` through `sh` with the given stdout redirection.
fn eval_redirected(input: &std::path::Path, redirect: &str) -> (Option<i32>, String) {
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!("exec \"$0\" eval < \"$1\" {redirect}"))
        .arg(BIN)
        .arg(input)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// On the old code `nh3d eval >&-` exited 0: std reopens a closed stdout as
/// /dev/null, and every row was lost without a word.
#[test]
fn closed_stdout_is_an_io_error_exit_3() {
    let input = input_file("closed.csv", &format!("{HEADER}{GOOD_ROW}"));
    let (code, stderr) = eval_redirected(&input, ">&-");
    assert_eq!(code, Some(3), "{stderr}");
    assert!(stderr.contains("standard output is closed"), "{stderr}");
    // The companion: the same input into /dev/null (write-only) is fine.
    let (code, stderr) = eval_redirected(&input, ">/dev/null");
    assert_eq!(code, Some(0), "{stderr}");
}

/// A failing write (ENOSPC) is exit 3 naming standard output; on the old
/// code it was exit 1, the code of a bad row.
#[test]
fn full_stdout_is_an_io_error_exit_3() {
    if !std::path::Path::new("/dev/full").exists() {
        return;
    }
    let input = input_file("full.csv", &format!("{HEADER}{GOOD_ROW}"));
    let (code, stderr) = eval_redirected(&input, ">/dev/full");
    assert_eq!(code, Some(3), "{stderr}");
    assert!(stderr.contains("writing standard output"), "{stderr}");
}

/// `nh3d eval | head -1`: the reader goes away; eval stops quietly with 0.
#[test]
fn reader_that_stops_early_ends_the_run_quietly() {
    let mut child = Command::new(BIN)
        .arg("eval")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let stdout = child.stdout.take().unwrap();
    let writer = std::thread::spawn(move || {
        let _ = stdin.write_all(HEADER.as_bytes());
        for _ in 0..200_000 {
            if stdin.write_all(GOOD_ROW.as_bytes()).is_err() {
                break;
            }
        }
    });
    let mut first = String::new();
    BufReader::new(stdout).read_line(&mut first).unwrap(); // drops the pipe
    assert!(first.starts_with("rho,"), "{first}");
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Blank lines are skipped and not counted as rows; line numbers still
/// count them (the header is line 1). The old code said "row 3 (line 4)".
#[test]
fn row_numbers_skip_blank_lines() {
    let input = input_file("blank.csv", &format!("{HEADER}{GOOD_ROW}\n1,2,x,4,5\n"));
    let out = Command::new(BIN)
        .arg("eval")
        .stdin(std::fs::File::open(&input).unwrap())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("row 2 (line 4), column 3"), "{stderr}");
}
