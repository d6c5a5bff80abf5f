//! SVG charts for the reports a person would rather look at than read, drawn
//! with `plotters` (SVG backend): a [`LineChart`] of named series (e.g. the
//! running success rate over the episode stream, one series per method, or a
//! step log's credit over steps) and a [`ScatterPlot`] with optional colour
//! by category (e.g. credit against true progress).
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
