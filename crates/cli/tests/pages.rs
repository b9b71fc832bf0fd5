//! The pages and figures the commands write, read as a reviewer would
//! (issue 20 item 4, issue 15 item 3): every page's images, links and
//! captions exist; empty strata print "no samples", not `-inf -inf NaN`;
//! the 3D paths have no saw-tooth; the Pareto labels never overlap.

use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_nh3d");

/// Runs `nh3d`; exit codes 0 to 2 are results (2: select found no
/// qualifying candidate), anything else a failure of the command.
fn nh3d(args: &[&str]) {
    let out = Command::new(BIN).args(args).output().expect("spawn nh3d");
    assert!(
        out.status.code().is_some_and(|c| (0..=2).contains(&c)),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("pages-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn example(name: &str) -> String {
    format!(
        "{}/../../examples/select/{name}",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn assert_page_ok(page: &Path) {
    let html = std::fs::read_to_string(page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
    let problems = nh3d_report::page_problems(&html, page.parent().unwrap());
    assert!(problems.is_empty(), "{}: {problems:?}", page.display());
    for bad in ["-inf", "NaN", "-0.000", "e0 ", "999999"] {
        assert!(
            !html.contains(bad),
            "{}: {bad:?} in the page",
            page.display()
        );
    }
    let at = |x: &str| {
        html.find(x)
            .unwrap_or_else(|| panic!("{}: {x} missing", page.display()))
    };
    assert!(at("class=\"verdict") < at("id=\"key-figures\""));
    assert!(at("id=\"key-figures\"") < at("id=\"details\""));
    assert!(html.contains("<nav class=\"toc\""));
}

#[test]
fn every_report_page_passes_the_page_check() {
    // The reproducer of issue 15.3: 5 samples leave strata empty.
    let d = tmp("report");
    nh3d(&[
        "report",
        "--samples",
        "5",
        "--t-end",
        "5",
        "--quiet",
        "--out",
        d.to_str().unwrap(),
    ]);
    let sel = d.join("select");
    nh3d(&[
        "select",
        "--config",
        &example("impossible.toml"),
        "--quiet",
        "--out",
        sel.to_str().unwrap(),
    ]);
    let pages = [
        d.join("certify/report.html"),
        d.join("bounded/report.html"),
        sel.join("report.html"),
    ];
    for p in &pages {
        assert_page_ok(p);
    }
    let cert = std::fs::read_to_string(&pages[0]).unwrap();
    assert!(cert.contains("no samples"), "empty strata not marked");
    // The evidence index is on top: obligations and the command to rerun.
    let at = |x: &str| cert.find(x).unwrap_or_else(|| panic!("{x} missing"));
    assert!(at("11 / 11 proved") < at("id=\"details\""));
    assert!(at("nh3d certify --samples 5") < at("id=\"details\""));
}

/// `(x, y)` vertices of every `stroke-width="2"` polyline in `svg`.
fn thick_polylines(svg: &str) -> Vec<Vec<(f64, f64)>> {
    svg.split("<polyline")
        .skip(1)
        .filter(|p| p.contains("stroke-width=\"2\""))
        .filter_map(|p| {
            let pts = &p[p.find("points=\"")? + 8..];
            let pts = &pts[..pts.find('"')?];
            Some(
                pts.split_whitespace()
                    .filter_map(|xy| {
                        let (x, y) = xy.split_once(',')?;
                        Some((x.parse().ok()?, y.parse().ok()?))
                    })
                    .collect(),
            )
        })
        .collect()
}

#[test]
fn paths_3d_draw_without_saw_tooth() {
    let d = tmp("paths");
    nh3d(&["simulate", "--out", d.to_str().unwrap()]);
    let svg = std::fs::read_to_string(d.join("paths_3d.svg")).unwrap();
    let lines: Vec<Vec<(f64, f64)>> = thick_polylines(&svg)
        .into_iter()
        .filter(|l| l.len() > 20)
        .collect();
    assert!(lines.len() >= 3, "{} data paths", lines.len());
    let (mut sharp, mut vertices) = (0usize, 0usize);
    for l in &lines {
        let seg: Vec<(f64, f64)> = l
            .windows(2)
            .map(|w| (w[1].0 - w[0].0, w[1].1 - w[0].1))
            .filter(|d| d.0 != 0.0 || d.1 != 0.0)
            .collect();
        for w in seg.windows(2) {
            let (a, b) = (w[0], w[1]);
            let turn = (a.0 * b.1 - a.1 * b.0).atan2(a.0 * b.0 + a.1 * b.1).abs();
            vertices += 1;
            sharp += usize::from(turn > 0.6);
        }
    }
    // Rounded to pixels, 3000 rows a path turn by 45-90 degrees at most
    // vertices; the real paths have a handful of corners.
    assert!(
        sharp * 10 <= vertices,
        "{sharp} of {vertices} vertices turn by more than 0.6 rad"
    );
}

/// The label boxes `(x0, y0, x1, y1)` of the candidates in `pareto.svg`,
/// from the `<text>` elements (width estimated at 0.5 em a character).
fn label_boxes(svg: &str, names: &[String]) -> Vec<(String, [f64; 4])> {
    let mut out = Vec::new();
    for t in svg.split("<text").skip(1) {
        let Some(gt) = t.find('>') else { continue };
        let Some(end) = t.find("</text>") else {
            continue;
        };
        let label = t[gt + 1..end].trim();
        if !names.iter().any(|n| label.starts_with(&format!("{n} ("))) {
            continue;
        }
        let attr = |k: &str| -> f64 {
            let v = &t[t.find(&format!(" {k}=\"")).unwrap() + k.len() + 3..];
            v[..v.find('"').unwrap()].parse().unwrap()
        };
        let (x, y, size) = (attr("x"), attr("y"), attr("font-size"));
        #[allow(clippy::cast_precision_loss)]
        let w = 0.5 * size * label.chars().count() as f64;
        out.push((label.to_owned(), [x, y, x + w, y + 0.9 * size]));
    }
    out
}

#[test]
fn pareto_labels_do_not_overlap_on_the_examples() {
    for ex in ["park_auv.toml", "impossible.toml"] {
        let d = tmp(&format!("select-{ex}"));
        nh3d(&[
            "select",
            "--config",
            &example(ex),
            "--quiet",
            "--out",
            d.to_str().unwrap(),
        ]);
        let ranking: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("ranking.json")).unwrap())
                .unwrap();
        let names: Vec<String> = ranking["candidates"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["name"].as_str().unwrap().to_owned())
            .collect();
        let svg = std::fs::read_to_string(d.join("pareto.svg")).unwrap();
        let boxes = label_boxes(&svg, &names);
        assert_eq!(boxes.len(), names.len(), "{ex}: {boxes:?}");
        for i in 0..boxes.len() {
            for j in 0..i {
                let (a, b) = (boxes[i].1, boxes[j].1);
                let overlap = a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3];
                assert!(!overlap, "{ex}: {} overlaps {}", boxes[i].0, boxes[j].0);
            }
        }
        // Log-axis ticks are powers of ten, not 100000000.0.
        assert!(!svg.contains(">100000000<") && !svg.contains(".0<"), "{ex}");
        assert_page_ok(&d.join("report.html"));
    }
}
