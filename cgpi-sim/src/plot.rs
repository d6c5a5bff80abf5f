//! Small dependency-free SVG charts for the reports a person would rather
//! look at than read: a [`LineChart`] of named series (e.g. the running
//! success rate over the episode stream, one series per method) and a
//! [`ScatterPlot`] with optional colour by category (e.g. credit against
//! true progress).
//!
//! Owns: layout, ticks and SVG text. Must not touch: the data; it only draws.
//!
//! Behaviour shared by both charts:
//! * Points with a NaN or infinite coordinate are skipped (they neither draw
//!   nor widen the axes). In a line chart the line joins the finite
//!   neighbours of a skipped point.
//! * Axes span "nice" tick values (1, 2, 5 times a power of ten) around the
//!   finite data, or the fixed `x_range`/`y_range` when given (data outside a
//!   fixed range is clipped). A constant coordinate gets a small symmetric
//!   range around its value; no data at all gets `[0, 1]` and a "no data"
//!   note.
//! * Every text is XML-escaped (`& < > " '`), control characters are dropped
//!   (newlines become spaces), and over-long texts are shortened with `…` to
//!   fit the picture.
//! * The output is deterministic: the same chart and size give the same
//!   bytes. Sizes below 160 x 120 are raised to that.
//!
//! Element counts, relied on by tests: a line chart draws exactly one
//! `<polyline>` per series with at least one finite point (legend swatches
//! are `<line>`s), and a scatter plot exactly one `<circle>` per finite
//! point (legend swatches are `<rect>`s).

use std::fmt::Write as _;

/// A named sequence of `(x, y)` points: one line of a [`LineChart`] or one
/// category of a [`ScatterPlot`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

impl Series {
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            name: name.into(),
            points,
        }
    }
}

/// Lines over x, one per series, with a legend of the series names.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LineChart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Fixed x axis `(lo, hi)`; ignored unless finite with `lo < hi`.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y axis `(lo, hi)`, e.g. `(0.0, 1.0)` for rates.
    pub y_range: Option<(f64, f64)>,
}

impl LineChart {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        LineChart {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Default::default()
        }
    }

    /// Adds a series.
    pub fn with_series(mut self, name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        self.series.push(Series::new(name, points));
        self
    }

    /// The chart as an SVG document of `width` x `height` pixels.
    pub fn to_svg(&self, width: u32, height: u32) -> String {
        let names: Vec<&str> = self.series.iter().map(|s| s.name.as_str()).collect();
        let mut c = Canvas::new(
            width,
            height,
            &Texts {
                title: &self.title,
                x_label: &self.x_label,
                y_label: &self.y_label,
                x_range: self.x_range,
                y_range: self.y_range,
            },
            &self.series,
            &names,
        );
        c.open_data();
        for (i, s) in self.series.iter().enumerate() {
            let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(finite).collect();
            if pts.is_empty() {
                continue;
            }
            let mut d = String::new();
            for &(x, y) in &pts {
                let _ = write!(d, "{} ", c.xy(x, y));
            }
            if pts.len() == 1 {
                // A zero-length segment: the round cap draws a dot.
                let _ = write!(d, "{}", c.xy(pts[0].0, pts[0].1));
            }
            let _ = writeln!(
                c.out,
                r#"<polyline fill="none" stroke="{}" stroke-width="2"{} stroke-linejoin="round" stroke-linecap="round" points="{}"/>"#,
                colour(i),
                dash(i),
                d.trim_end()
            );
        }
        c.close_data();
        c.legend(&names, |out, i, x, y| {
            let _ = writeln!(
                out,
                r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="{}" stroke-width="2"{}/>"#,
                num(x),
                num(y),
                num(x + SWATCH),
                num(y),
                colour(i),
                dash(i)
            );
        });
        c.finish()
    }
}

/// Points over x and y, one colour per category (group), with a legend
/// when any group has a name.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScatterPlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// One colour per group. A single unnamed group draws no legend.
    pub groups: Vec<Series>,
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
}

impl ScatterPlot {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        ScatterPlot {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Default::default()
        }
    }

    /// Adds a group (category) of points; an empty name for uncategorised
    /// points.
    pub fn with_group(mut self, name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        self.groups.push(Series::new(name, points));
        self
    }

    /// Adds `(x, y, category)` points, one group per distinct category in
    /// order of first appearance (after the existing groups of the same
    /// name, if any).
    pub fn with_categorised<S: AsRef<str>>(mut self, points: &[(f64, f64, S)]) -> Self {
        for (x, y, cat) in points {
            let cat = cat.as_ref();
            match self.groups.iter_mut().find(|g| g.name == cat) {
                Some(g) => g.points.push((*x, *y)),
                None => self.groups.push(Series::new(cat, vec![(*x, *y)])),
            }
        }
        self
    }

    /// The plot as an SVG document of `width` x `height` pixels.
    pub fn to_svg(&self, width: u32, height: u32) -> String {
        let legend = self.groups.len() > 1 || self.groups.iter().any(|g| !g.name.is_empty());
        let names: Vec<&str> = if legend {
            self.groups.iter().map(|g| g.name.as_str()).collect()
        } else {
            Vec::new()
        };
        let mut c = Canvas::new(
            width,
            height,
            &Texts {
                title: &self.title,
                x_label: &self.x_label,
                y_label: &self.y_label,
                x_range: self.x_range,
                y_range: self.y_range,
            },
            &self.groups,
            &names,
        );
        c.open_data();
        for (i, g) in self.groups.iter().enumerate() {
            for &(x, y) in g.points.iter().filter(|p| finite(p)) {
                let (px, py) = (c.px(x), c.py(y));
                let _ = writeln!(
                    c.out,
                    r#"<circle cx="{}" cy="{}" r="3" fill="{}" fill-opacity="0.75"/>"#,
                    num(px),
                    num(py),
                    colour(i)
                );
            }
        }
        c.close_data();
        c.legend(&names, |out, i, x, y| {
            let _ = writeln!(
                out,
                r#"<rect x="{}" y="{}" width="10" height="10" fill="{}"/>"#,
                num(x + SWATCH / 2.0 - 5.0),
                num(y - 5.0),
                colour(i)
            );
        });
        c.finish()
    }
}

/// Escapes `& < > " '` and drops characters XML 1.0 does not allow
/// (newlines and tabs become spaces, since SVG text does not wrap).
pub fn escape(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for ch in text.chars() {
        match ch {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&apos;"),
            '\n' | '\r' | '\t' => s.push(' '),
            c if (c as u32) < 0x20 || c == '\u{FFFE}' || c == '\u{FFFF}' => {}
            c => s.push(c),
        }
    }
    s
}

// ---------------------------------------------------------------------------

const PALETTE: [&str; 10] = [
    "#4e79a7", "#f28e2b", "#e15759", "#76b7b2", "#59a14f", "#edc948", "#b07aa1", "#ff9da7",
    "#9c755f", "#bab0ac",
];
const TICK_FONT: f64 = 11.0;
const LABEL_FONT: f64 = 13.0;
const TITLE_FONT: f64 = 15.0;
const LEGEND_FONT: f64 = 12.0;
const SWATCH: f64 = 20.0;
const LEGEND_ROW: f64 = 18.0;
const TICK_LEN: f64 = 5.0;
const MIN_W: u32 = 160;
const MIN_H: u32 = 120;

fn colour(i: usize) -> &'static str {
    PALETTE[i % PALETTE.len()]
}

/// Dashes tell apart series that share a colour (the 11th and later).
fn dash(i: usize) -> &'static str {
    match (i / PALETTE.len()) % 3 {
        0 => "",
        1 => r#" stroke-dasharray="6 3""#,
        _ => r#" stroke-dasharray="2 3""#,
    }
}

fn finite(p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

/// A coordinate with two decimals (no `-0.00`).
fn num(v: f64) -> String {
    let s = format!("{v:.2}");
    if s == "-0.00" {
        "0.00".to_string()
    } else {
        s
    }
}

/// Estimated width of `text` in pixels (sans-serif averages about 0.6 em).
fn text_width(text: &str, font: f64) -> f64 {
    text.chars().count() as f64 * font * 0.6
}

/// `text` shortened with `…` to at most `max_px` estimated pixels.
fn fit(text: &str, max_px: f64, font: f64) -> String {
    // Measured as `escape` will print it (entities aside).
    let text: String = text
        .chars()
        .filter_map(|c| match c {
            '\n' | '\r' | '\t' => Some(' '),
            c if c.is_control() => None,
            c => Some(c),
        })
        .collect();
    if text_width(&text, font) <= max_px {
        return text;
    }
    let keep = ((max_px / (font * 0.6)).floor() as usize).saturating_sub(1);
    let mut s: String = text.chars().take(keep).collect();
    s = s.trim_end().to_string();
    s.push('…');
    s
}

/// One axis: its range, ticks and the tick labels.
struct Axis {
    lo: f64,
    hi: f64,
    ticks: Vec<(f64, String)>,
}

fn nice_step(span: f64, target: usize) -> f64 {
    let raw = span / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    let m = if norm <= 1.0 {
        1.0
    } else if norm <= 2.0 {
        2.0
    } else if norm <= 5.0 {
        5.0
    } else {
        10.0
    };
    m * mag
}

fn label(v: f64, step: f64) -> String {
    let big = v.abs() >= 1e6 || (step < 1e-4 && v != 0.0);
    if big {
        let s = format!("{v:.2e}");
        return s;
    }
    let decimals = (-step.log10()).ceil().max(0.0) as usize;
    let s = format!("{v:.decimals$}");
    // No "-0" / "-0.0".
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// The data extent of one coordinate, before ticks.
fn extent(values: impl Iterator<Item = f64>, fixed: Option<(f64, f64)>) -> (f64, f64, bool) {
    if let Some((lo, hi)) = fixed {
        if lo.is_finite() && hi.is_finite() && lo < hi {
            return (lo, hi, true);
        }
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return (0.0, 1.0, false);
    }
    if lo == hi {
        let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        return (lo - pad, hi + pad, false);
    }
    (lo, hi, false)
}

impl Axis {
    /// Ticks for `[lo, hi]` aiming at `target` of them; an automatic range
    /// is widened to whole steps.
    fn new(lo: f64, hi: f64, fixed: bool, target: usize) -> Axis {
        let step = nice_step(hi - lo, target);
        let (lo, hi) = if fixed {
            (lo, hi)
        } else {
            (
                (lo / step + 1e-9).floor() * step,
                (hi / step - 1e-9).ceil() * step,
            )
        };
        let first = (lo / step - 1e-9).ceil() as i64;
        let last = (hi / step + 1e-9).floor() as i64;
        let ticks = (first..=last)
            .map(|k| {
                let mut v = k as f64 * step;
                if v.abs() < step * 1e-9 {
                    v = 0.0;
                }
                (v, label(v, step))
            })
            .collect();
        Axis { lo, hi, ticks }
    }

    fn widest_label(&self) -> f64 {
        self.ticks
            .iter()
            .map(|(_, l)| text_width(l, TICK_FONT))
            .fold(0.0, f64::max)
    }
}

/// What a chart tells the frame: its texts and fixed ranges.
struct Texts<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
}

/// The frame shared by both charts: background, title, grid, axes, labels.
struct Canvas {
    out: String,
    w: f64,
    h: f64,
    left: f64,
    top: f64,
    pw: f64,
    ph: f64,
    x: Axis,
    y: Axis,
    empty: bool,
}

impl Canvas {
    fn new(width: u32, height: u32, texts: &Texts<'_>, data: &[Series], legend: &[&str]) -> Canvas {
        let (w, h) = (f64::from(width.max(MIN_W)), f64::from(height.max(MIN_H)));
        let pts = || {
            data.iter()
                .flat_map(|s| s.points.iter())
                .filter(|p| finite(p))
        };
        let empty = pts().next().is_none();
        let (xlo, xhi, xfixed) = extent(pts().map(|p| p.0), texts.x_range);
        let (ylo, yhi, yfixed) = extent(pts().map(|p| p.1), texts.y_range);

        let top = if texts.title.is_empty() {
            12.0
        } else {
            TITLE_FONT + 22.0
        };
        let bottom = TICK_LEN
            + TICK_FONT
            + 10.0
            + if texts.x_label.is_empty() {
                4.0
            } else {
                LABEL_FONT + 10.0
            };
        let ph = (h - top - bottom).max(20.0);
        let y = Axis::new(ylo, yhi, yfixed, ((ph / 40.0) as usize).clamp(3, 10));
        let ylabel_space = if texts.y_label.is_empty() {
            0.0
        } else {
            LABEL_FONT + 10.0
        };
        let left = 8.0 + ylabel_space + y.widest_label() + TICK_LEN + 4.0;
        let legend_w = if legend.is_empty() {
            0.0
        } else {
            let widest = legend
                .iter()
                .map(|n| text_width(n, LEGEND_FONT))
                .fold(0.0, f64::max);
            (12.0 + SWATCH + 6.0 + widest + 8.0).min(w * 0.35)
        };

        // The x ticks: fewer until the labels do not touch.
        let mut target = 10;
        let (x, pw) = loop {
            let probe = Axis::new(xlo, xhi, xfixed, target);
            let right = legend_w.max(probe.widest_label() / 2.0 + 4.0).max(16.0);
            let pw = (w - left - right).max(20.0);
            // Pixels between adjacent ticks.
            let gap = if probe.ticks.len() >= 2 {
                (probe.ticks[1].0 - probe.ticks[0].0) / (probe.hi - probe.lo) * pw
            } else {
                pw
            };
            if gap >= probe.widest_label() + 14.0 || target <= 2 {
                break (probe, pw);
            }
            target -= 1;
        };

        let mut c = Canvas {
            out: String::new(),
            w,
            h,
            left,
            top,
            pw,
            ph,
            x,
            y,
            empty,
        };
        c.frame(texts);
        c
    }

    fn px(&self, x: f64) -> f64 {
        self.left + (x - self.x.lo) / (self.x.hi - self.x.lo) * self.pw
    }

    fn py(&self, y: f64) -> f64 {
        self.top + self.ph - (y - self.y.lo) / (self.y.hi - self.y.lo) * self.ph
    }

    fn xy(&self, x: f64, y: f64) -> String {
        format!("{},{}", num(self.px(x)), num(self.py(y)))
    }

    fn frame(&mut self, texts: &Texts<'_>) {
        let (w, h) = (self.w, self.h);
        let (l, t, pw, ph) = (self.left, self.top, self.pw, self.ph);
        let (r, b) = (l + pw, t + ph);
        let o = &mut self.out;
        let _ = writeln!(
            o,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="DejaVu Sans, Helvetica, Arial, sans-serif">"#
        );
        let _ = writeln!(
            o,
            r#"<rect x="0" y="0" width="{w}" height="{h}" fill="white"/>"#
        );
        let _ = writeln!(
            o,
            r#"<defs><clipPath id="plot-area"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath></defs>"#,
            num(l - 4.0),
            num(t - 4.0),
            num(pw + 8.0),
            num(ph + 8.0)
        );
        if !texts.title.is_empty() {
            let _ = writeln!(
                o,
                r#"<text x="{}" y="{}" font-size="{TITLE_FONT}" font-weight="bold" text-anchor="middle">{}</text>"#,
                num(w / 2.0),
                num(TITLE_FONT + 8.0),
                escape(&fit(texts.title, w - 16.0, TITLE_FONT))
            );
        }

        // Grid and ticks.
        let _ = writeln!(o, r##"<g stroke="#e6e6e6" stroke-width="1">"##);
        for (v, _) in &self.x.ticks {
            let x = l + (v - self.x.lo) / (self.x.hi - self.x.lo) * pw;
            let _ = writeln!(
                o,
                r#"<line x1="{0}" y1="{1}" x2="{0}" y2="{2}"/>"#,
                num(x),
                num(t),
                num(b)
            );
        }
        for (v, _) in &self.y.ticks {
            let y = b - (v - self.y.lo) / (self.y.hi - self.y.lo) * ph;
            let _ = writeln!(
                o,
                r#"<line x1="{0}" y1="{1}" x2="{2}" y2="{1}"/>"#,
                num(l),
                num(y),
                num(r)
            );
        }
        let _ = writeln!(o, "</g>");
        // Zero lines, when zero lies inside a range.
        let _ = writeln!(o, r##"<g stroke="#9a9a9a" stroke-width="1">"##);
        if self.x.lo < 0.0 && 0.0 < self.x.hi {
            let x = num(l + (0.0 - self.x.lo) / (self.x.hi - self.x.lo) * pw);
            let _ = writeln!(
                o,
                r#"<line x1="{x}" y1="{}" x2="{x}" y2="{}"/>"#,
                num(t),
                num(b)
            );
        }
        if self.y.lo < 0.0 && 0.0 < self.y.hi {
            let y = num(b - (0.0 - self.y.lo) / (self.y.hi - self.y.lo) * ph);
            let _ = writeln!(
                o,
                r#"<line x1="{}" y1="{y}" x2="{}" y2="{y}"/>"#,
                num(l),
                num(r)
            );
        }
        let _ = writeln!(o, "</g>");

        // Axes, tick marks and tick labels.
        let _ = writeln!(
            o,
            r##"<path d="M{} {}V{}H{}" fill="none" stroke="#333" stroke-width="1"/>"##,
            num(l),
            num(t),
            num(b),
            num(r)
        );
        let _ = writeln!(
            o,
            r##"<g font-size="{TICK_FONT}" fill="#333" stroke="none">"##
        );
        for (v, lab) in &self.x.ticks {
            let x = l + (v - self.x.lo) / (self.x.hi - self.x.lo) * pw;
            let _ = writeln!(
                o,
                r##"<line x1="{0}" y1="{1}" x2="{0}" y2="{2}" stroke="#333"/><text x="{0}" y="{3}" text-anchor="middle">{4}</text>"##,
                num(x),
                num(b),
                num(b + TICK_LEN),
                num(b + TICK_LEN + TICK_FONT + 2.0),
                escape(lab)
            );
        }
        for (v, lab) in &self.y.ticks {
            let y = b - (v - self.y.lo) / (self.y.hi - self.y.lo) * ph;
            let _ = writeln!(
                o,
                r##"<line x1="{0}" y1="{1}" x2="{2}" y2="{1}" stroke="#333"/><text x="{3}" y="{4}" text-anchor="end">{5}</text>"##,
                num(l - TICK_LEN),
                num(y),
                num(l),
                num(l - TICK_LEN - 3.0),
                num(y + TICK_FONT * 0.35),
                escape(lab)
            );
        }
        let _ = writeln!(o, "</g>");

        // Axis labels.
        if !texts.x_label.is_empty() {
            let _ = writeln!(
                o,
                r#"<text x="{}" y="{}" font-size="{LABEL_FONT}" text-anchor="middle">{}</text>"#,
                num(l + pw / 2.0),
                num(h - 10.0),
                escape(&fit(texts.x_label, pw, LABEL_FONT))
            );
        }
        if !texts.y_label.is_empty() {
            let (x, y) = (8.0 + LABEL_FONT * 0.8, t + ph / 2.0);
            let _ = writeln!(
                o,
                r#"<text x="{0}" y="{1}" font-size="{LABEL_FONT}" text-anchor="middle" transform="rotate(-90 {0} {1})">{2}</text>"#,
                num(x),
                num(y),
                escape(&fit(texts.y_label, ph, LABEL_FONT))
            );
        }
        if self.empty {
            let _ = writeln!(
                o,
                r##"<text x="{}" y="{}" font-size="{LABEL_FONT}" fill="#888" text-anchor="middle">no data</text>"##,
                num(l + pw / 2.0),
                num(t + ph / 2.0)
            );
        }
    }

    fn open_data(&mut self) {
        let _ = writeln!(self.out, r#"<g clip-path="url(#plot-area)">"#);
    }

    fn close_data(&mut self) {
        let _ = writeln!(self.out, "</g>");
    }

    /// The legend right of the plot area, one row per name; `swatch` draws
    /// the marker of entry `i` with its left end at `(x, y)`.
    fn legend(&mut self, names: &[&str], swatch: impl Fn(&mut String, usize, f64, f64)) {
        if names.is_empty() {
            return;
        }
        let x0 = self.left + self.pw + 12.0;
        let text_room = self.w - x0 - SWATCH - 6.0 - 4.0;
        let rows = ((self.ph / LEGEND_ROW).floor() as usize).max(1);
        let shown = if names.len() > rows {
            rows - 1
        } else {
            names.len()
        };
        let _ = writeln!(self.out, r##"<g font-size="{LEGEND_FONT}" fill="#222">"##);
        for (i, name) in names.iter().enumerate().take(shown) {
            let y = self.top + 8.0 + i as f64 * LEGEND_ROW;
            swatch(&mut self.out, i, x0, y);
            let _ = writeln!(
                self.out,
                r#"<text x="{}" y="{}">{}</text>"#,
                num(x0 + SWATCH + 6.0),
                num(y + LEGEND_FONT * 0.35),
                escape(&fit(name, text_room, LEGEND_FONT))
            );
        }
        if shown < names.len() {
            let y = self.top + 8.0 + shown as f64 * LEGEND_ROW;
            let _ = writeln!(
                self.out,
                r#"<text x="{}" y="{}">+{} more</text>"#,
                num(x0),
                num(y + LEGEND_FONT * 0.35),
                names.len() - shown
            );
        }
        let _ = writeln!(self.out, "</g>");
    }

    fn finish(mut self) -> String {
        self.out.push_str("</svg>\n");
        self.out
    }
}
