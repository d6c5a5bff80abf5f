//! SVG charts for the reports a person would rather look at than read, drawn
//! with `plotters` (SVG backend): a [`LineChart`] of named series (e.g. the
//! running success rate over the episode stream, one series per method, or a
//! step log's credit over steps), a [`ScatterPlot`] with optional colour
//! by category (e.g. credit against true progress), and [`Heatmaps`]: panels
//! of coloured grid cells with their values written in (e.g. the map of when
//! CGPI helps, `cgpi map`).
//!
//! Owns: axis ranges, colours, legends and the cleaning of texts. Must not
//! touch: the data; it only draws. Both `cgpi demo/eval/sweep` and
//! `cgpi report` draw through this module.
//!
//! Behaviour shared by both charts:
//! * Points with a NaN or infinite coordinate are skipped (they neither draw
//!   nor widen the axes); a line joins the finite neighbours of a skipped point.
//! * Axes span the finite data with a 5 % margin, or the fixed
//!   `x_range`/`y_range` when given. A constant coordinate gets a symmetric
//!   range around its value; no data at all gets `[0, 1]` and "(no data)" in
//!   the title.
//! * Texts lose control characters (newlines become spaces); `plotters`
//!   escapes the XML specials.
//! * The output is deterministic: the same chart and size give the same
//!   bytes. Sizes below 160 x 120 are raised to that.

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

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

    fn finite(&self) -> Vec<(f64, f64)> {
        self.points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect()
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
        frame!(self).draw(width, height, &self.series, |chart, series, colour| {
            let points = series.finite();
            let single = (points.len() == 1).then(|| points[0]);
            let drawn = chart.draw_series(LineSeries::new(points, colour.stroke_width(2)))?;
            if !series.name.is_empty() {
                drawn.label(clean(&series.name)).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
            }
            if let Some(p) = single {
                chart.draw_series(std::iter::once(Circle::new(p, 3, colour.filled())))?;
            }
            Ok(())
        })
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
        frame!(self).draw(width, height, &self.groups, |chart, group, colour| {
            let points = group.finite();
            let drawn = chart.draw_series(
                points
                    .into_iter()
                    .map(|p| Circle::new(p, 3, colour.mix(0.75).filled())),
            )?;
            if !group.name.is_empty() {
                drawn.label(clean(&group.name)).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 10, y + 5)], colour.filled())
                });
            }
            Ok(())
        })
    }
}

/// One panel of [`Heatmaps`]: a value per (row, column) cell of a grid,
/// drawn as a coloured cell with the value written in (a NaN cell is grey,
/// "n/a").
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Heatmap {
    pub title: String,
    /// Values by row (bottom row first), then column; every row as long as
    /// `columns`.
    pub values: Vec<Vec<f64>>,
    /// Decimals of the written values.
    pub digits: usize,
    /// Colour around zero (blue below, orange above) instead of from the
    /// smallest value (white) to the largest (blue).
    pub diverging: bool,
    /// Cells outlined and labelled: `(row, column, label)`.
    pub marks: Vec<(usize, usize, String)>,
}

/// Heatmap panels over one grid: the same columns (x) and rows (y) in every
/// panel, side by side, under one title and with an optional note below.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Heatmaps {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Column names, left to right.
    pub columns: Vec<String>,
    /// Row names, bottom to top.
    pub rows: Vec<String>,
    pub panels: Vec<Heatmap>,
    /// Panels per line of the figure (at least 1).
    pub per_line: usize,
    /// Lines of text under the panels (e.g. what the marks mean).
    pub notes: Vec<String>,
}

impl Heatmaps {
    /// The figure as an SVG document of `width` x `height` pixels.
    pub fn to_svg(&self, width: u32, height: u32) -> String {
        use plotters::coord::ranged1d::SegmentValue;
        use plotters::style::text_anchor::{HPos, Pos, VPos};
        let size = (width.max(160), height.max(120));
        let (nx, ny) = (self.columns.len().max(1), self.rows.len().max(1));
        let per_line = self.per_line.max(1);
        let lines = self.panels.len().div_ceil(per_line).max(1);
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
            let _ = (|| -> DrawResult {
                root.fill(&WHITE)?;
                let root = root.titled(&clean(&self.title), ("sans-serif", 18))?;
                let note_px = 18 * self.notes.len() as u32 + 6;
                let (body, foot) =
                    root.split_vertically(root.dim_in_pixel().1.saturating_sub(note_px));
                for (i, line) in self.notes.iter().enumerate() {
                    foot.draw(&Text::new(
                        clean(line),
                        (10, 4 + 18 * i as i32),
                        ("sans-serif", 13),
                    ))?;
                }
                let areas = body.split_evenly((lines, per_line));
                let centre = Pos::new(HPos::Center, VPos::Center);
                for (panel, area) in self.panels.iter().zip(areas) {
                    let finite: Vec<f64> = panel
                        .values
                        .iter()
                        .flatten()
                        .copied()
                        .filter(|v| v.is_finite())
                        .collect();
                    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
                    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    let big = lo.abs().max(hi.abs()).max(1e-12);
                    let fill = |v: f64| -> RGBColor {
                        if !v.is_finite() {
                            return RGBColor(200, 200, 200);
                        }
                        let mix = |c: (u8, u8, u8), t: f64| {
                            let t = t.clamp(0.0, 1.0);
                            let m = |a: u8| (255.0 - t * (255.0 - f64::from(a))).round() as u8;
                            RGBColor(m(c.0), m(c.1), m(c.2))
                        };
                        if panel.diverging {
                            if v < 0.0 {
                                mix((0, 114, 178), -v / big)
                            } else {
                                mix((213, 94, 0), v / big)
                            }
                        } else if hi > lo {
                            mix((0, 114, 178), (v - lo) / (hi - lo))
                        } else {
                            mix((0, 114, 178), 0.5)
                        }
                    };
                    let cols = self.columns.clone();
                    let rows = self.rows.clone();
                    let mut chart = ChartBuilder::on(&area)
                        .caption(clean(&panel.title), ("sans-serif", 15))
                        .margin(8)
                        .x_label_area_size(40)
                        .y_label_area_size(56)
                        // A segmented range `a..b` has a segment for each of a..=b.
                        .build_cartesian_2d(
                            (0..nx as i32 - 1).into_segmented(),
                            (0..ny as i32 - 1).into_segmented(),
                        )?;
                    let name = |names: &[String], v: &SegmentValue<i32>| match v {
                        SegmentValue::CenterOf(i) => {
                            names.get(*i as usize).map(|s| clean(s)).unwrap_or_default()
                        }
                        _ => String::new(),
                    };
                    chart
                        .configure_mesh()
                        .disable_mesh()
                        .x_labels(nx)
                        .y_labels(ny)
                        .x_label_formatter(&|v| name(&cols, v))
                        .y_label_formatter(&|v| name(&rows, v))
                        .x_desc(clean(&self.x_label))
                        .y_desc(clean(&self.y_label))
                        .draw()?;
                    let at = |c: usize, r: usize| {
                        (SegmentValue::Exact(c as i32), SegmentValue::Exact(r as i32))
                    };
                    for (r, row) in panel.values.iter().enumerate().take(ny) {
                        for (c, &v) in row.iter().enumerate().take(nx) {
                            chart.draw_series(std::iter::once(Rectangle::new(
                                [at(c, r), at(c + 1, r + 1)],
                                fill(v).filled(),
                            )))?;
                            let text = if v.is_finite() {
                                format!("{v:.*}", panel.digits)
                            } else {
                                "n/a".to_string()
                            };
                            chart.draw_series(std::iter::once(Text::new(
                                text,
                                (
                                    SegmentValue::CenterOf(c as i32),
                                    SegmentValue::CenterOf(r as i32),
                                ),
                                TextStyle::from(("sans-serif", 12).into_font()).pos(centre),
                            )))?;
                        }
                    }
                    for (r, c, label) in &panel.marks {
                        if *r >= ny || *c >= nx {
                            continue;
                        }
                        chart.draw_series(std::iter::once(Rectangle::new(
                            [at(*c, *r), at(c + 1, r + 1)],
                            BLACK.stroke_width(3),
                        )))?;
                        chart.draw_series(std::iter::once(Text::new(
                            clean(label),
                            (
                                SegmentValue::Exact(*c as i32),
                                SegmentValue::Exact(*r as i32 + 1),
                            ),
                            TextStyle::from(("sans-serif", 12).into_font())
                                .pos(Pos::new(HPos::Left, VPos::Top)),
                        )))?;
                    }
                }
                root.present()
            })();
        }
        svg
    }
}

type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type DrawResult = Result<(), DrawingAreaErrorKind<std::io::Error>>;

/// The [`Frame`] of a chart with `title`, `x_label`, `y_label`, `x_range`, `y_range`.
macro_rules! frame {
    ($chart:expr) => {
        Frame {
            title: &$chart.title,
            x_label: &$chart.x_label,
            y_label: &$chart.y_label,
            x_range: $chart.x_range,
            y_range: $chart.y_range,
        }
    };
}
use frame;

/// Titles, labels and fixed ranges of a chart.
struct Frame<'t> {
    title: &'t str,
    x_label: &'t str,
    y_label: &'t str,
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
}

impl Frame<'_> {
    /// Draws the frame and, with `each`, every series in its colour.
    fn draw(
        &self,
        width: u32,
        height: u32,
        series: &[Series],
        mut each: impl FnMut(&mut Chart<'_, '_>, &Series, RGBColor) -> DrawResult,
    ) -> String {
        let size = (width.max(160), height.max(120));
        let points: Vec<(f64, f64)> = series.iter().flat_map(Series::finite).collect();
        let x = axis(points.iter().map(|p| p.0), self.x_range);
        let y = axis(points.iter().map(|p| p.1), self.y_range);
        let mut title = clean(self.title);
        if points.is_empty() {
            title.push_str(" (no data)");
        }
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
            // Drawing into a string cannot fail for I/O reasons; a failure
            // (a degenerate size) leaves what was drawn.
            let _ = (|| -> DrawResult {
                root.fill(&WHITE)?;
                let mut chart = ChartBuilder::on(&root)
                    .caption(title, ("sans-serif", 16))
                    .margin(10)
                    .x_label_area_size(36)
                    .y_label_area_size(52)
                    .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
                chart
                    .configure_mesh()
                    .x_desc(clean(self.x_label))
                    .y_desc(clean(self.y_label))
                    .light_line_style(WHITE)
                    .draw()?;
                let mut legend = false;
                for (i, s) in series.iter().enumerate() {
                    each(&mut chart, s, colour(i))?;
                    legend |= !s.name.is_empty();
                }
                if legend {
                    chart
                        .configure_series_labels()
                        .background_style(WHITE.mix(0.85))
                        .border_style(BLACK)
                        .position(SeriesLabelPosition::UpperLeft)
                        .draw()?;
                }
                root.present()
            })();
        }
        svg
    }
}

/// `(lo, hi)` of an axis: the fixed range when valid, else the finite
/// values with a 5 % margin; `[0, 1]` without values.
fn axis(values: impl Iterator<Item = f64>, fixed: Option<(f64, f64)>) -> (f64, f64) {
    if let Some((lo, hi)) = fixed {
        if lo.is_finite() && hi.is_finite() && lo < hi {
            return (lo, hi);
        }
    }
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo > hi {
        return (0.0, 1.0);
    }
    if lo == hi {
        let pad = 0.1 * lo.abs().max(1.0);
        return (lo - pad, hi + pad);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Eight colours distinguishable in colour-blind palettes (Okabe–Ito), then repeated.
fn colour(i: usize) -> RGBColor {
    const PALETTE: [RGBColor; 8] = [
        RGBColor(0, 114, 178),
        RGBColor(213, 94, 0),
        RGBColor(0, 158, 115),
        RGBColor(204, 121, 167),
        RGBColor(230, 159, 0),
        RGBColor(86, 180, 233),
        RGBColor(0, 0, 0),
        RGBColor(240, 228, 66),
    ];
    PALETTE[i % PALETTE.len()]
}

/// A text without control characters (XML 1.0 forbids most of them; SVG
/// text does not wrap, so newlines and tabs become spaces).
pub fn clean(text: &str) -> String {
    text.chars()
        .filter_map(|c| match c {
            '\n' | '\r' | '\t' => Some(' '),
            c if c.is_control() => None,
            c => Some(c),
        })
        .collect()
}
