//! The SVG charts: well-formed output, escaped texts, element counts that
//! match the data, skipped NaN points, determinism.
//!
//! `CGPI_PLOT_DIR=/some/dir cargo test -p cgpi-host --test plot` also writes
//! the sample charts there as SVG, to look at.

use std::collections::BTreeMap;

use cgpi_sim::plot::{escape, LineChart, ScatterPlot, Series};

/// A tiny XML-ish checker: every tag closes in order, attribute quotes pair
/// up, `&` only starts the five predefined entities, and text holds no raw
/// `<`/`>`. Returns the number of elements by name.
fn check_xml(svg: &str) -> Result<BTreeMap<String, usize>, String> {
    let mut stack: Vec<String> = Vec::new();
    let mut counts = BTreeMap::new();
    let mut rest = svg;
    let mut roots = 0;
    while let Some(open) = rest.find('<') {
        let text = &rest[..open];
        check_text(text)?;
        if stack.is_empty() && !text.trim().is_empty() {
            return Err(format!("text outside the root: {text:?}"));
        }
        let close = rest[open..]
            .find('>')
            .ok_or_else(|| "unterminated tag".to_string())?
            + open;
        let tag = &rest[open + 1..close];
        rest = &rest[close + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        if !tag.matches('"').count().is_multiple_of(2) {
            return Err(format!("unbalanced quotes in <{tag}>"));
        }
        if tag.contains('<') {
            return Err(format!("'<' inside <{tag}>"));
        }
        if let Some(name) = tag.strip_prefix('/') {
            match stack.pop() {
                Some(top) if top == name.trim() => {}
                other => return Err(format!("</{name}> closes {other:?}")),
            }
            continue;
        }
        let name: String = tag
            .chars()
            .take_while(|c| !c.is_whitespace() && *c != '/')
            .collect();
        if name.is_empty() {
            return Err(format!("nameless tag <{tag}>"));
        }
        // Attribute values follow the same entity rule as text.
        check_entities(tag)?;
        if stack.is_empty() {
            roots += 1;
        }
        *counts.entry(name.clone()).or_insert(0) += 1;
        if !tag.ends_with('/') {
            stack.push(name);
        }
    }
    check_text(rest)?;
    if !rest.trim().is_empty() {
        return Err(format!("text after the root: {rest:?}"));
    }
    if !stack.is_empty() {
        return Err(format!("unclosed: {stack:?}"));
    }
    if roots != 1 {
        return Err(format!("{roots} root elements"));
    }
    Ok(counts)
}

fn check_text(text: &str) -> Result<(), String> {
    if text.contains('>') {
        return Err(format!("raw '>' in text {text:?}"));
    }
    check_entities(text)
}

fn check_entities(s: &str) -> Result<(), String> {
    for (i, _) in s.match_indices('&') {
        let tail = &s[i..];
        if !["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"]
            .iter()
            .any(|e| tail.starts_with(e))
        {
            return Err(format!("bare '&' at {tail:?}"));
        }
    }
    Ok(())
}

#[track_caller]
fn well_formed(svg: &str) -> BTreeMap<String, usize> {
    assert!(svg.starts_with("<svg"), "{}", &svg[..40.min(svg.len())]);
    assert!(svg.trim_end().ends_with("</svg>"));
    check_numbers(svg);
    check_xml(svg).unwrap_or_else(|e| panic!("{e}\n{svg}"))
}

/// Every geometric attribute holds finite numbers only.
#[track_caller]
fn check_numbers(svg: &str) {
    for attr in [
        "x", "y", "x1", "y1", "x2", "y2", "cx", "cy", "r", "width", "height", "points",
    ] {
        let pat = format!(" {attr}=\"");
        for (i, _) in svg.match_indices(&pat) {
            let v = &svg[i + pat.len()..];
            let v = &v[..v.find('"').unwrap()];
            for tok in v.split([' ', ',']).filter(|t| !t.is_empty()) {
                let x: f64 = tok
                    .parse()
                    .unwrap_or_else(|_| panic!("{attr}={v:?} is not numeric"));
                assert!(x.is_finite(), "{attr}={v:?}");
            }
        }
    }
}

fn count(c: &BTreeMap<String, usize>, name: &str) -> usize {
    c.get(name).copied().unwrap_or(0)
}

/// The `points` attribute of each polyline.
fn polyline_points(svg: &str) -> Vec<Vec<(f64, f64)>> {
    svg.split("<polyline")
        .skip(1)
        .map(|p| {
            let a = p.find("points=\"").unwrap() + 8;
            let b = a + p[a..].find('"').unwrap();
            p[a..b]
                .split_whitespace()
                .map(|xy| {
                    let (x, y) = xy.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect()
        })
        .collect()
}

#[test]
fn checker_catches_broken_xml() {
    assert!(check_xml("<svg><g></g></svg>").is_ok());
    assert!(check_xml("<svg><g></svg>").is_err());
    assert!(check_xml("<svg><g/></g></svg>").is_err());
    assert!(check_xml("<svg><text>a & b</text></svg>").is_err());
    assert!(check_xml("<svg><text>a < b</text></svg>").is_err());
    assert!(check_xml(r#"<svg><rect x="1/></svg>"#).is_err());
    assert!(check_xml("<svg></svg><svg></svg>").is_err());
    let c = check_xml(r#"<svg><circle r="1"/><circle r="2"/></svg>"#).unwrap();
    assert_eq!(count(&c, "circle"), 2);
}

fn sample_line() -> LineChart {
    let n = 200;
    let mut frozen = Vec::new();
    let mut cgpi = Vec::new();
    let (mut a, mut b) = (0.0, 0.0);
    for i in 1..=n {
        // Deterministic pseudo-outcomes.
        a += f64::from(u8::from((i * 7919) % 10 < 3));
        b += f64::from(u8::from((i * 104_729) % 10 < 4 + (i > 100) as usize));
        frozen.push((i as f64, a / i as f64));
        cgpi.push((i as f64, b / i as f64));
    }
    LineChart {
        title: "Running success rate <R2R & \"CGPI\">".into(),
        x_label: "episode".into(),
        y_label: "success rate".into(),
        series: vec![
            Series::new("frozen", frozen),
            Series::new("CGPI (continual)", cgpi),
            Series::new("oracle's <ceiling>", vec![(1.0, 0.6), (200.0, 0.6)]),
        ],
        x_range: None,
        y_range: Some((0.0, 1.0)),
    }
}

fn sample_scatter() -> ScatterPlot {
    let mut pts = Vec::new();
    for i in 0..120 {
        let t = i as f64;
        let progress = ((t * 0.37).sin() * 2.2).round() / 1.0 + (t * 0.11).cos() * 0.3;
        let credit = progress * 0.4 + (t * 1.7).sin() * 0.5;
        let cat = match i % 3 {
            0 => "retained",
            1 => "rolled back",
            _ => "skipped",
        };
        pts.push((progress, credit, cat));
    }
    pts.push((f64::NAN, 1.0, "retained"));
    ScatterPlot::new(
        "Credit vs true progress (CPC & WUR)",
        "geodesic progress d(u,goal) - d(v,goal) [m]",
        "credit",
    )
    .with_categorised(&pts)
}

#[test]
fn line_chart_well_formed_and_counts() {
    let chart = sample_line();
    let svg = chart.to_svg(720, 400);
    let c = well_formed(&svg);
    assert_eq!(count(&c, "polyline"), 3);
    assert!(svg.contains("Running success rate &lt;R2R &amp; &quot;CGPI&quot;&gt;"));
    assert!(svg.contains(">frozen</text>"));
    assert!(svg.contains(">CGPI (continual)</text>"));
    assert!(svg.contains(">oracle&apos;s &lt;ceiling&gt;</text>"));
    assert!(svg.contains(">episode</text>"));
    assert!(svg.contains(">success rate</text>"));
    // The fixed y range's ticks, printed without float noise.
    assert!(svg.contains(">0.0</text>") && svg.contains(">1.0</text>"));
    assert!(!svg.contains("0000000"));
    let lines = polyline_points(&svg);
    assert_eq!(lines[0].len(), 200);
    assert_eq!(lines[2].len(), 2);
    // Everything inside the picture.
    for (x, y) in lines.iter().flatten() {
        assert!((0.0..=720.0).contains(x) && (0.0..=400.0).contains(y));
    }
}

#[test]
fn line_chart_skips_nan_and_handles_constant_and_empty_series() {
    let chart = LineChart::new("t", "x", "y")
        .with_series(
            "with gaps",
            vec![
                (0.0, 1.0),
                (1.0, f64::NAN),
                (2.0, 3.0),
                (f64::INFINITY, 1.0),
                (3.0, 2.0),
            ],
        )
        .with_series("all NaN", vec![(f64::NAN, f64::NAN)])
        .with_series("none", vec![])
        .with_series("single", vec![(1.5, 2.0)]);
    let svg = chart.to_svg(500, 300);
    let c = well_formed(&svg);
    // "all NaN" and "none" draw no line, but keep their legend entries.
    assert_eq!(count(&c, "polyline"), 2);
    assert!(svg.contains(">all NaN</text>") && svg.contains(">none</text>"));
    let lines = polyline_points(&svg);
    assert_eq!(lines[0].len(), 3, "NaN and inf points skipped");
    // A single point is a zero-length segment.
    assert_eq!(lines[1].len(), 2);
    assert_eq!(lines[1][0], lines[1][1]);
    // x grows left to right, larger y is higher up.
    assert!(lines[0][0].0 < lines[0][1].0 && lines[0][1].0 < lines[0][2].0);
    assert!(lines[0][1].1 < lines[0][0].1);

    // A constant series: a finite range around the value, a flat line.
    let svg = LineChart::new("flat", "x", "y")
        .with_series("c", vec![(0.0, 5.0), (1.0, 5.0), (2.0, 5.0)])
        .to_svg(400, 300);
    well_formed(&svg);
    let flat = &polyline_points(&svg)[0];
    assert!(flat.iter().all(|p| p.1 == flat[0].1));
    assert!(flat[0].1 > 20.0 && flat[0].1 < 280.0, "{flat:?}");
    // A constant zero series too.
    let svg = LineChart::new("zero", "x", "y")
        .with_series("z", vec![(0.0, 0.0), (0.0, 0.0)])
        .to_svg(400, 300);
    well_formed(&svg);

    // No data at all.
    let svg = LineChart::new("empty", "x", "y").to_svg(400, 300);
    let c = well_formed(&svg);
    assert_eq!(count(&c, "polyline"), 0);
    assert!(svg.contains(">no data</text>"));
}

#[test]
fn scatter_counts_circles_and_legend() {
    let plot = sample_scatter();
    let svg = plot.to_svg(640, 480);
    let c = well_formed(&svg);
    assert_eq!(count(&c, "circle"), 120, "the NaN point is skipped");
    assert_eq!(plot.groups.len(), 3);
    assert_eq!(plot.groups[0].name, "retained");
    assert_eq!(plot.groups[0].points.len(), 41);
    for name in ["retained", "rolled back", "skipped"] {
        assert!(svg.contains(&format!(">{name}</text>")), "{name}");
    }
    assert!(svg.contains("Credit vs true progress (CPC &amp; WUR)"));
    // Legend swatches are rects: background + clip + 3.
    assert_eq!(count(&c, "rect"), 5);

    // One unnamed group: no legend.
    let svg = ScatterPlot::new("s", "x", "y")
        .with_group("", vec![(0.0, 0.0), (1.0, 2.0), (f64::NAN, 0.0)])
        .to_svg(400, 300);
    let c = well_formed(&svg);
    assert_eq!(count(&c, "circle"), 2);
    assert_eq!(count(&c, "rect"), 2);

    // Empty.
    let svg = ScatterPlot::new("s", "x", "y").to_svg(400, 300);
    let c = well_formed(&svg);
    assert_eq!(count(&c, "circle"), 0);
    assert!(svg.contains(">no data</text>"));
}

#[test]
fn deterministic() {
    let a = sample_line().to_svg(720, 400);
    let b = sample_line().clone().to_svg(720, 400);
    assert_eq!(a, b);
    let a = sample_scatter().to_svg(640, 480);
    let b = sample_scatter().to_svg(640, 480);
    assert_eq!(a.as_bytes(), b.as_bytes());
    assert_ne!(
        sample_line().to_svg(720, 400),
        sample_line().to_svg(721, 400)
    );
}

#[test]
fn escaping_and_fitting() {
    assert_eq!(
        escape("a<b>&\"c\" 'd'"),
        "a&lt;b&gt;&amp;&quot;c&quot; &apos;d&apos;"
    );
    assert_eq!(escape("line\nbreak\u{7}"), "line break");
    // Control characters never reach the SVG.
    let svg = LineChart::new("bell\u{7} & new\nline", "x", "y")
        .with_series("s\u{0}", vec![(0.0, 0.0), (1.0, 1.0)])
        .to_svg(400, 300);
    well_formed(&svg);
    assert!(!svg.chars().any(|c| (c as u32) < 0x20 && c != '\n'));
    // A title far too long for the width is shortened, not clipped.
    let long = "x".repeat(500);
    let svg = LineChart::new(long.clone(), "x", "y").to_svg(400, 300);
    well_formed(&svg);
    assert!(!svg.contains(&long));
    assert!(svg.contains('…'));
    // Tiny sizes are raised.
    let svg = LineChart::new("t", "x", "y").to_svg(10, 10);
    assert!(svg.starts_with(r#"<svg xmlns="http://www.w3.org/2000/svg" width="160" height="120""#));
    well_formed(&svg);
}

#[test]
fn ticks_are_round_numbers_inside_the_range() {
    let svg = ScatterPlot::new("", "", "")
        .with_group("", vec![(-0.37, 13.0), (2.91, 147.0)])
        .to_svg(600, 400);
    well_formed(&svg);
    let labels: Vec<f64> = svg
        .split("text-anchor=\"middle\">")
        .skip(1)
        .filter_map(|s| s.split('<').next()?.parse().ok())
        .collect();
    // x ticks: round steps covering [-0.37, 2.91].
    assert!(labels.len() >= 3, "{labels:?}");
    assert!(
        labels[0] <= -0.37 && *labels.last().unwrap() >= 2.91,
        "{labels:?}"
    );
    let step = labels[1] - labels[0];
    for w in labels.windows(2) {
        assert!(((w[1] - w[0]) - step).abs() < 1e-9, "{labels:?}");
    }
    // Zero lies inside x: a zero line is drawn.
    assert!(svg.contains(
        r##"<g stroke="#9a9a9a" stroke-width="1">
<line"##
    ));
}

#[test]
fn write_samples_when_asked() {
    let Some(dir) = std::env::var_os("CGPI_PLOT_DIR") else {
        return;
    };
    let dir = std::path::PathBuf::from(dir);
    std::fs::write(dir.join("line.svg"), sample_line().to_svg(720, 400)).unwrap();
    std::fs::write(dir.join("scatter.svg"), sample_scatter().to_svg(640, 480)).unwrap();
    let mut many = LineChart::new("Twelve series, a long name, NaNs", "episode", "SR");
    for k in 0..12 {
        let pts = (0..50)
            .map(|i| {
                let y = if i == 20 {
                    f64::NAN
                } else {
                    (i as f64 * 0.1 + k as f64).sin()
                };
                (i as f64, y)
            })
            .collect();
        many.series.push(Series::new(
            if k == 5 {
                "a really quite long series name that will not fit".to_string()
            } else {
                format!("series {k}")
            },
            pts,
        ));
    }
    std::fs::write(dir.join("many.svg"), many.to_svg(640, 360)).unwrap();
    std::fs::write(
        dir.join("numbers.svg"),
        ScatterPlot::new(
            "Large and negative numbers in a narrow plot",
            "step index",
            "a long y axis label in metres per episode",
        )
        .with_group(
            "",
            (0..40)
                .map(|i| (i as f64 * 317.0, -1.2e5 + i as f64 * 4321.5))
                .collect(),
        )
        .to_svg(300, 260),
    )
    .unwrap();
    std::fs::write(
        dir.join("empty.svg"),
        ScatterPlot::new("Nothing yet", "x", "y").to_svg(400, 300),
    )
    .unwrap();
    std::fs::write(
        dir.join("flat.svg"),
        LineChart::new("Constant", "episode", "NE [m]")
            .with_series("c", vec![(1.0, 2.5), (2.0, 2.5), (3.0, 2.5)])
            .to_svg(400, 300),
    )
    .unwrap();
}
