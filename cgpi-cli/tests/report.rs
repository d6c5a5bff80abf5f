//! `cgpi report LOG --out DIR`: every figure is well-formed SVG (parsed with
//! `roxmltree`), the page links every figure, and the page renders in
//! headless Chromium (installed by `.ci/setup.sh`).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn cgpi(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cgpi"))
        .args(args)
        .output()
        .unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cgpi-report-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A demo step log (with oracle fields) of `episodes` episodes.
fn demo_log(dir: &Path, episodes: &str) -> PathBuf {
    let o = cgpi(&[
        "demo",
        "--episodes",
        episodes,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    dir.join("cgpi.steplog")
}

/// `cgpi report` of a 12-episode demo log: (scratch directory, report directory).
fn report_of_a_demo(name: &str) -> (PathBuf, PathBuf) {
    let base = tmp(name);
    let log = demo_log(&base.join("demo"), "12");
    let out = base.join("report");
    let o = cgpi(&[
        "report",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (base, out)
}

#[test]
fn a_report_links_well_formed_figures_of_every_diagnostic() {
    let (base, out) = report_of_a_demo("figures");
    let page = std::fs::read_to_string(out.join("index.html")).unwrap();
    for (file, title) in [
        ("credit.svg", "Credit per step"),
        ("drift.svg", "Policy drift"),
        ("outcomes.svg", "Outcomes by reason"),
        ("memory.svg", "Verification memory fill"),
        ("credit_vs_progress.svg", "Credit against true progress"),
        ("oracle_progress.svg", "Oracle progress"),
    ] {
        assert!(
            page.contains(&format!("src=\"{file}\"")),
            "{file} not linked"
        );
        let svg = std::fs::read_to_string(out.join(file)).unwrap();
        let doc = roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(
            doc.descendants()
                .any(|n| n.has_tag_name("text") && n.text().unwrap_or("").contains(title)),
            "{file}: no title {title:?}"
        );
        assert!(
            doc.descendants()
                .any(|n| n.has_tag_name("polyline") || n.has_tag_name("circle")),
            "{file}: nothing drawn"
        );
    }
    // The summary's numbers are on the page.
    assert!(page.contains("retained") && page.contains("CPC "), "{page}");
    // Not a step log: an error naming the file, no page.
    let bad = base.join("bad.steplog");
    std::fs::write(&bad, b"not a log").unwrap();
    let o = cgpi(&[
        "report",
        bad.to_str().unwrap(),
        "--out",
        base.join("r2").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(!base.join("r2").join("index.html").exists());
}

#[test]
fn the_report_renders_in_headless_chromium() {
    let (base, out) = report_of_a_demo("chromium");
    let png = base.join("page.png");
    common::chromium(
        &base,
        &[
            "--window-size=900,2900",
            &format!("--screenshot={}", png.display()),
            &format!("file://{}", out.join("index.html").display()),
        ],
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    // IHDR: width and height, big-endian, at bytes 16..24.
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!((w, h), (900, 2900));
    // A blank page compresses to a few kB; six drawn figures do not.
    assert!(bytes.len() > 60_000, "screenshot of {} bytes", bytes.len());
}

// ---------------------------------------------------------------- the page's elements (issue 21)

/// `(x, y)` pairs of a `points` attribute.
fn points(attr: &str) -> Vec<(f64, f64)> {
    attr.split_whitespace()
        .filter_map(|p| {
            let (x, y) = p.split_once(',')?;
            Some((x.parse().ok()?, y.parse().ok()?))
        })
        .collect()
}

fn num(n: &roxmltree::Node, a: &str) -> f64 {
    n.attribute(a)
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

/// A figure over steps as geometry: its x tick labels `(value text, x px, y
/// px)`, its drawn shapes (stroke or fill colour, points), its texts.
struct Geometry {
    ticks: Vec<(String, f64, f64)>,
    shapes: Vec<(String, Vec<(f64, f64)>)>,
    texts: Vec<(String, f64, f64)>,
    /// Frames drawn without fill in black: `(x0, y0, x1, y1)`.
    frames: Vec<(f64, f64, f64, f64)>,
}

fn geometry(svg: &str) -> Geometry {
    let doc = roxmltree::Document::parse(svg).unwrap();
    let mut g = Geometry {
        ticks: Vec::new(),
        shapes: Vec::new(),
        texts: Vec::new(),
        frames: Vec::new(),
    };
    for n in doc.descendants() {
        let colour = |a: &str| n.attribute(a).unwrap_or("").to_ascii_uppercase();
        match n.tag_name().name() {
            "text" => {
                let t = n.text().unwrap_or("").trim().to_string();
                let (x, y) = (num(&n, "x"), num(&n, "y"));
                if n.attribute("text-anchor") == Some("middle") && t.parse::<f64>().is_ok() {
                    g.ticks.push((t.clone(), x, y));
                }
                g.texts.push((t, x, y));
            }
            "polyline" => g.shapes.push((
                colour("stroke"),
                points(n.attribute("points").unwrap_or("")),
            )),
            "circle" => g
                .shapes
                .push((colour("fill"), vec![(num(&n, "cx"), num(&n, "cy"))])),
            "rect" if n.attribute("fill") == Some("none") && colour("stroke") == "#000000" => {
                let (x, y) = (num(&n, "x"), num(&n, "y"));
                g.frames
                    .push((x, y, x + num(&n, "width"), y + num(&n, "height")));
            }
            _ => {}
        }
    }
    g
}

/// Steps that begin an episode, from the log's JSON export (not from the
/// report's code).
fn episode_starts(log: &Path) -> Vec<usize> {
    let o = cgpi(&["export", log.to_str().unwrap()]);
    assert!(o.status.success());
    String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["begin_episode"] == serde_json::json!(true))
        .map(|v| v["step"].as_u64().unwrap() as usize)
        .collect()
}

const MARKER_GREY: &str = "#808080";

#[test]
fn figures_over_steps_have_integer_ticks_episode_lines_and_legends_off_the_data() {
    let base = tmp("elements");
    let log = demo_log(&base.join("demo"), "12");
    let out = base.join("report");
    let o = cgpi(&[
        "report",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let starts = episode_starts(&log);
    assert_eq!(starts.len(), 12);
    for file in [
        "credit.svg",
        "drift.svg",
        "outcomes.svg",
        "memory.svg",
        "oracle_progress.svg",
    ] {
        let svg = std::fs::read_to_string(out.join(file)).unwrap();
        let g = geometry(&svg);
        // Integer tick labels, on one line, placed linearly in their value.
        assert!(g.ticks.len() >= 2, "{file}: ticks {:?}", g.ticks);
        for (t, _, y) in &g.ticks {
            assert!(
                t.parse::<i64>().is_ok(),
                "{file}: tick label {t:?} is not an integer"
            );
            assert_eq!(*y, g.ticks[0].2, "{file}: tick {t} off the axis line");
        }
        let (v0, x0) = (g.ticks[0].0.parse::<f64>().unwrap(), g.ticks[0].1);
        let (v1, x1) = {
            let last = g.ticks.last().unwrap();
            (last.0.parse::<f64>().unwrap(), last.1)
        };
        let px_per_step = (x1 - x0) / (v1 - v0);
        let step_at = |x: f64| v0 + (x - x0) / px_per_step;
        for (t, x, _) in &g.ticks {
            let v: f64 = t.parse().unwrap();
            // Pixels are whole: within one of the linear place.
            let px = x0 + (v - v0) * px_per_step;
            assert!((px - x).abs() <= 1.0, "{file}: tick {t} at {x}, not {px}");
        }
        // One grey vertical line at every episode start, and no other.
        let mut marked: Vec<f64> = g
            .shapes
            .iter()
            .filter(|(c, p)| c == MARKER_GREY && p.len() == 2 && p[0].0 == p[1].0)
            .map(|(_, p)| step_at(p[0].0))
            .collect();
        marked.sort_by(f64::total_cmp);
        assert_eq!(marked.len(), starts.len(), "{file}: {marked:?}");
        for (m, s) in marked.iter().zip(&starts) {
            assert!(
                (m - *s as f64).abs() < 0.5,
                "{file}: a line at step {m}, an episode at {s}"
            );
        }
        // The legend: one frame, holding every legend text, below the
        // tick labels, and no data point inside it.
        assert_eq!(g.frames.len(), 1, "{file}: frames {:?}", g.frames);
        let (fx0, fy0, fx1, fy1) = g.frames[0];
        let inside = |(x, y): (f64, f64)| x >= fx0 && x <= fx1 && y >= fy0 && y <= fy1;
        assert!(
            fy0 > g.ticks[0].2,
            "{file}: the legend is not under the axis"
        );
        let legend_texts: Vec<&String> = g
            .texts
            .iter()
            .filter(|(_, x, y)| inside((*x, *y)))
            .map(|(t, _, _)| t)
            .collect();
        assert!(
            legend_texts.iter().any(|t| t.as_str() == "episode start"),
            "{file}: legend {legend_texts:?}"
        );
        for (colour, p) in &g.shapes {
            let swatch = p.iter().all(|q| inside(*q));
            if !swatch {
                assert!(
                    !p.iter().any(|q| inside(*q)),
                    "{file}: a {colour} shape has points inside the legend"
                );
            }
        }
    }

    // Credit: the clipped line and a dot of raw credit per step, both named.
    let svg = std::fs::read_to_string(out.join("credit.svg")).unwrap();
    let g = geometry(&svg);
    let texts: Vec<&str> = g.texts.iter().map(|t| t.0.as_str()).collect();
    assert!(texts.contains(&"raw credit A") && texts.contains(&"clipped credit Â"));
    let (fx0, fy0, fx1, fy1) = g.frames[0];
    let outside = |(x, y): (f64, f64)| !(x >= fx0 && x <= fx1 && y >= fy0 && y <= fy1);
    let line = g
        .shapes
        .iter()
        .find(|(c, p)| c == "#0072B2" && p.len() > 2)
        .expect("the clipped-credit line");
    let dots = g
        .shapes
        .iter()
        .filter(|(c, p)| c == "#D55E00" && p.len() == 1 && outside(p[0]))
        .count();
    let with_outputs = std::fs::read_to_string(out.join("index.html"))
        .unwrap()
        .split(" with outputs")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse::<usize>().ok())
        .unwrap();
    assert_eq!(line.1.len(), with_outputs);
    assert_eq!(dots, with_outputs, "a raw-credit dot per step");
}

#[test]
fn the_page_defines_every_metric_as_the_method_guide_does_in_chromium() {
    let (base, out) = report_of_a_demo("metrics");
    // The DOM as headless Chromium parsed and rendered it.
    let dom = common::chromium_dom(&base, &out.join("index.html"));
    let plain = |s: &str| {
        s.replace("<code>", "")
            .replace("</code>", "")
            .replace("&lt;", "<")
            .replace("&gt;", ">")
            .replace("&amp;", "&")
    };
    // The rows of docs/METHOD.md §7's table: metric | definition | healthy.
    let guide =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/METHOD.md"))
            .unwrap();
    let section = guide
        .split("## 7. ")
        .nth(1)
        .unwrap()
        .split("\n## ")
        .next()
        .unwrap();
    let mut rows = 0;
    for line in section
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| metric"))
    {
        let cells: Vec<String> = line
            .trim_matches('|')
            .split(" | ")
            .map(|c| c.trim().replace('`', ""))
            .collect();
        let id = format!("id=\"metric-{}\"", cells[0].to_lowercase());
        let row = dom
            .split(&id)
            .nth(1)
            .and_then(|r| r.split("</tr>").next())
            .unwrap_or_else(|| panic!("no row {id} in the rendered page"));
        let row = plain(row);
        for cell in &cells {
            assert!(row.contains(cell.as_str()), "{id}: {cell:?} not in {row}");
        }
        rows += 1;
    }
    assert_eq!(rows, 6, "CPC, WUR, PD, RR, SAT, NoOp");
    // Figure titles cite the method guide's sections, never an outside file.
    for file in [
        "credit.svg",
        "drift.svg",
        "outcomes.svg",
        "memory.svg",
        "oracle_progress.svg",
    ] {
        let svg = std::fs::read_to_string(out.join(file)).unwrap();
        assert!(svg.contains("docs/METHOD.md §"), "{file}");
        // The old titles' file name, spelt so that tests/tests/citations.rs
        // does not take this check for a citation.
        assert!(!svg.contains(concat!(" method", ".md")), "{file}");
    }
}
