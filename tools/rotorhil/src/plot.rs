//! Report-quality SVG figures: Bode plots, Campbell diagrams and other x–y charts.
//!
//! A [`Figure`] is a title, one shared x axis and one or more [`Panel`]s stacked
//! vertically. Every panel has its own y axis and a list of [`Series`]. Rendering
//! uses plotters' SVG backend; the output is fully deterministic (fixed palette,
//! fixed layout, no timestamps), so the same figure always gives the same bytes.
//!
//! Logarithmic axes are drawn in log10 space with decade ticks and 2…9 minor grid
//! lines. Non-finite points (and non-positive values on a log axis) split line
//! series into separate polylines, which keeps Campbell branches and phase wraps
//! from being joined by spurious lines.

use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// How one series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SeriesStyle {
    /// Solid polyline, split at non-finite points.
    Line,
    /// Dashed polyline, split at non-finite points.
    Dashed,
    /// A filled circle at every point, no connecting line.
    Markers,
}

/// One data series of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text; an empty label keeps the series out of the legend.
    pub label: String,
    /// Data points `(x, y)` in axis units (not log-transformed).
    pub points: Vec<(f64, f64)>,
    /// How the series is drawn.
    pub style: SeriesStyle,
}

/// An axis: its label (with units), scale and optional fixed range.
#[derive(Debug, Clone)]
pub struct Axis {
    /// Axis title, e.g. `"Frequency [Hz]"`.
    pub label: String,
    /// Logarithmic (base 10) scale.
    pub log: bool,
    /// Fixed `(min, max)` range; `None` computes it from the data.
    pub range: Option<(f64, f64)>,
}

/// One chart panel: a y axis and the series drawn against it.
#[derive(Debug, Clone)]
pub struct Panel {
    /// The panel's y axis.
    pub y: Axis,
    /// Series in drawing order; colours follow the series index.
    pub series: Vec<Series>,
}

/// A complete figure: panels stacked vertically, sharing the x axis.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Figure title, drawn centred above the first panel.
    pub title: String,
    /// The shared x axis (tick labels and axis label on the bottom panel only).
    pub x: Axis,
    /// Panels from top to bottom.
    pub panels: Vec<Panel>,
}

/// Renders the figure to an SVG string (panels stacked vertically, sharing the x axis).
pub fn render_svg(figure: &Figure) -> Result<String> {
    let layout = Layout::new(figure)?;
    let mut svg = String::new();
    draw_figure(figure, &layout, &mut svg)
        .map_err(|e| anyhow!("figure '{}': SVG drawing failed: {e}", figure.title))?;
    Ok(svg)
}

/// Renders and writes to `path`, with the path in any error message.
pub fn write_svg(figure: &Figure, path: &Path) -> Result<()> {
    let svg =
        render_svg(figure).with_context(|| format!("cannot render SVG plot {}", path.display()))?;
    std::fs::write(path, svg).with_context(|| format!("cannot write SVG plot {}", path.display()))
}

// ---------------------------------------------------------------------------
// Layout constants and palette
// ---------------------------------------------------------------------------

const WIDTH: u32 = 900;
const PANEL_HEIGHT: u32 = 420;
const TITLE_HEIGHT: u32 = 44;
/// Top band height when the title is empty.
const NO_TITLE_HEIGHT: u32 = 8;
const Y_LABEL_AREA: u32 = 80;
const X_LABEL_AREA: u32 = 56;
const TICK_SIZE: i32 = 5;
const LINE_WIDTH: u32 = 2;
const MARKER_RADIUS: u32 = 4;
const DASH_LENGTH: u32 = 9;
const DASH_GAP: u32 = 5;
const LEGEND_SAMPLE: i32 = 24;
const LEGEND_AREA: u32 = LEGEND_SAMPLE as u32 + 12;
const LEGEND_MARGIN: u32 = 8;
const FONT: &str = "sans-serif";
// plotters' SVG backend writes `font-size = size / 1.24`; these give 20, 12.5, 14 and 12.5 px.
const TITLE_FONT: f64 = 24.8;
const TICK_FONT: f64 = 15.5;
const AXIS_FONT: f64 = 17.36;
const LEGEND_FONT: f64 = 15.5;
/// Maximum number of labelled ticks on a linear axis.
const X_TICKS: f64 = 10.0;
const Y_TICKS: f64 = 10.0;
/// Minor (light) grid lines per major tick interval on a linear axis.
const LINEAR_MINOR_DIVISIONS: i64 = 2;

/// Series colours, in order; series `i` of a panel uses `PALETTE[i % len]`.
const PALETTE: [RGBColor; 10] = [
    RGBColor(0x1F, 0x3A, 0x93), // dark blue
    RGBColor(0xE6, 0x7E, 0x12), // orange
    RGBColor(0x2C, 0xA0, 0x2C), // green
    RGBColor(0xD6, 0x27, 0x28), // red
    RGBColor(0x94, 0x67, 0xBD), // purple
    RGBColor(0x8C, 0x56, 0x4B), // brown
    RGBColor(0xE3, 0x77, 0xC2), // pink
    RGBColor(0x7F, 0x7F, 0x7F), // grey
    RGBColor(0xBC, 0xBD, 0x22), // olive
    RGBColor(0x17, 0xBE, 0xCF), // cyan
];

fn series_color(index: usize) -> RGBColor {
    PALETTE[index % PALETTE.len()]
}

// ---------------------------------------------------------------------------
// Scales: ranges, ticks and tick labels (all in transformed space)
// ---------------------------------------------------------------------------

/// Maps a data value into plotting space (log10 for log axes); `None` if not drawable.
fn to_plot_space(log: bool, v: f64) -> Option<f64> {
    if !v.is_finite() {
        None
    } else if log {
        (v > 0.0).then(|| v.log10()).filter(|t| t.is_finite())
    } else {
        Some(v)
    }
}

/// One resolved axis in plotting space (exponents for log axes).
#[derive(Debug, Clone)]
struct Scale {
    log: bool,
    lo: f64,
    hi: f64,
    /// Labelled ticks with bold grid lines.
    bold: Vec<f64>,
    /// Unlabelled minor grid lines.
    light: Vec<f64>,
    /// Tick spacing of a linear axis (drives the number of decimals).
    step: f64,
}

impl Scale {
    /// Resolves the axis range (explicit or from `data`, already in plotting space).
    fn new(axis: &Axis, data: &[f64], max_ticks: f64, what: &str) -> Result<Self> {
        let (lo, hi) = match axis.range {
            Some((a, b)) => {
                if !(a.is_finite() && b.is_finite() && a < b) {
                    bail!("{what} '{}': invalid range ({a}, {b})", axis.label);
                }
                if axis.log && a <= 0.0 {
                    bail!(
                        "{what} '{}': log axis range ({a}, {b}) must be positive",
                        axis.label
                    );
                }
                if axis.log {
                    (a.log10(), b.log10())
                } else {
                    (a, b)
                }
            }
            None => auto_range(axis.log, data),
        };
        if !((hi - lo).is_finite() && hi > lo) {
            bail!(
                "{what} '{}': cannot build a range from the data",
                axis.label
            );
        }
        let mut scale = Scale {
            log: axis.log,
            lo,
            hi,
            bold: Vec::new(),
            light: Vec::new(),
            step: 1.0,
        };
        if axis.log {
            scale.log_ticks();
        } else {
            scale.linear_ticks(max_ticks, is_degrees(&axis.label));
        }
        Ok(scale)
    }

    fn contains(&self, t: f64) -> bool {
        t >= self.lo && t <= self.hi
    }

    fn linear_ticks(&mut self, max_ticks: f64, degrees: bool) {
        let raw = (self.hi - self.lo) / max_ticks;
        let step = if degrees {
            degree_step(raw)
        } else {
            nice_step(raw)
        };
        self.step = step;
        let minor = step / LINEAR_MINOR_DIVISIONS as f64;
        let first = (self.lo / minor - 1e-9).ceil() as i64;
        let last = (self.hi / minor + 1e-9).floor() as i64;
        for k in first..=last {
            let t = (k as f64 * minor).clamp(self.lo, self.hi);
            if k.rem_euclid(LINEAR_MINOR_DIVISIONS) == 0 {
                self.bold.push(t);
            } else {
                self.light.push(t);
            }
        }
    }

    fn log_ticks(&mut self) {
        let span = self.hi - self.lo;
        let first = (self.lo - 1e-9).ceil() as i64;
        let last = (self.hi + 1e-9).floor() as i64;
        if span > 2.0 + 1e-9 {
            // More than two decades: label decades (every n-th one if there are many).
            let stride = ((last - first + 9) / 10).max(1);
            for k in first..=last {
                let t = (k as f64).clamp(self.lo, self.hi);
                if (k - first) % stride == 0 {
                    self.bold.push(t);
                } else {
                    self.light.push(t);
                }
            }
            if span <= 8.0 {
                for k in (first - 1)..=last {
                    for m in 2..=9 {
                        let t = k as f64 + f64::from(m).log10();
                        if self.contains(t) {
                            self.light.push(t);
                        }
                    }
                }
            }
        } else {
            // Up to two decades: label 1…9 × 10^k (one decade) or 1, 2, 5 × 10^k (two).
            let label_all = span <= 1.0 + 1e-9;
            for k in (first - 1)..=last {
                for m in 1..=9u32 {
                    let t = k as f64 + f64::from(m).log10();
                    if !self.contains(t) {
                        continue;
                    }
                    if label_all || matches!(m, 1 | 2 | 5) {
                        self.bold.push(t);
                    } else {
                        self.light.push(t);
                    }
                }
            }
            if self.bold.len() < 2 {
                // A narrow explicit range: label its ends.
                self.bold = vec![self.lo, self.hi];
            }
        }
    }

    /// The tick label for plotting-space value `t`.
    fn label(&self, t: f64) -> String {
        if self.log {
            log_label(t)
        } else {
            linear_label(t, self.step, self.lo.abs().max(self.hi.abs()))
        }
    }
}

/// Auto range in plotting space: padded for linear axes, snapped to decades for log axes.
fn auto_range(log: bool, data: &[f64]) -> (f64, f64) {
    let min = data.iter().copied().fold(f64::INFINITY, f64::min);
    let max = data.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !(min.is_finite() && max.is_finite()) {
        return (0.0, 1.0); // no data: 0…1, or 1…10 on a log axis
    }
    if log {
        let lo = (min + 1e-9).floor();
        let hi = (max - 1e-9).ceil().max(lo + 1.0);
        (lo, hi)
    } else if max > min {
        let pad = 0.05 * (max - min);
        (min - pad, max + pad)
    } else {
        let half = if min == 0.0 { 1.0 } else { 0.1 * min.abs() };
        (min - half, max + half)
    }
}

/// Whether an axis label denotes an angle in degrees (e.g. "Phase [°]", "Phase [deg]").
fn is_degrees(label: &str) -> bool {
    let label = label.to_ascii_lowercase();
    label.contains('°') || label.contains("[deg") || label.contains("(deg")
}

/// Tick step for angles: multiples of 15°, 45° or 90° where they fit.
fn degree_step(raw: f64) -> f64 {
    [15.0, 30.0, 45.0, 90.0, 180.0]
        .into_iter()
        .find(|&step| step >= raw - 1e-9)
        .filter(|_| raw > 10.0)
        .unwrap_or_else(|| nice_step(raw))
}

/// The smallest "nice" tick step (1, 2 or 5 × 10^k) not below `raw`.
fn nice_step(raw: f64) -> f64 {
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let mantissa = if f <= 1.0 + 1e-9 {
        1.0
    } else if f <= 2.0 + 1e-9 {
        2.0
    } else if f <= 5.0 + 1e-9 {
        5.0
    } else {
        10.0
    };
    mantissa * mag
}

fn linear_label(v: f64, step: f64, max_abs: f64) -> String {
    let step_exp = (step.log10() + 1e-9).floor() as i32;
    let text = if !(1e-3..1e6).contains(&max_abs) {
        let mag_exp = (max_abs.log10() + 1e-9).floor() as i32;
        let digits = (mag_exp - step_exp).clamp(0, 6) as usize;
        if v == 0.0 {
            "0".to_string()
        } else {
            format!("{v:.digits$e}")
        }
    } else {
        let decimals = (-step_exp).max(0) as usize;
        format!("{v:.decimals$}")
    };
    strip_negative_zero(text)
}

/// Log tick label for exponent `t`: 0.01, 0.1, 1, 10, 100, 1000, 10000, 1e5 …
/// (and 20, 500, 0.03 … for tick marks between decades).
fn log_label(t: f64) -> String {
    let k = t.round();
    if (t - k).abs() < 1e-9 {
        let k = k as i32;
        if (-3..=4).contains(&k) {
            let decimals = (-k).max(0) as usize;
            format!("{:.decimals$}", 10f64.powi(k))
        } else {
            format!("1e{k}")
        }
    } else {
        significant(10f64.powf(t), 3)
    }
}

/// `v` with at most `digits` significant digits, trailing zeros removed.
fn significant(v: f64, digits: i32) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let exp = v.abs().log10().floor() as i32;
    let fixed = |x: f64, decimals: usize| {
        let text = format!("{x:.decimals$}");
        if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            text
        }
    };
    if (-4..=5).contains(&exp) {
        fixed(v, (digits - 1 - exp).max(0) as usize)
    } else {
        let mantissa = v / 10f64.powi(exp);
        format!("{}e{exp}", fixed(mantissa, (digits - 1).max(0) as usize))
    }
}

fn strip_negative_zero(text: String) -> String {
    match text.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| matches!(c, '0' | '.')) => rest.to_string(),
        _ => text,
    }
}

// ---------------------------------------------------------------------------
// Geometry: NaN splitting and clipping
// ---------------------------------------------------------------------------

/// A point in plotting space.
type Xy = (f64, f64);

/// Series points in plotting space, `None` where the point cannot be drawn.
fn plot_points(series: &Series, x_log: bool, y_log: bool) -> Vec<Option<(f64, f64)>> {
    series
        .points
        .iter()
        .map(|&(x, y)| Some((to_plot_space(x_log, x)?, to_plot_space(y_log, y)?)))
        .collect()
}

/// A segment clipped to the plotting box.
struct Clipped {
    start: Xy,
    end: Xy,
    /// The start was moved: the line enters the box here.
    entered: bool,
    /// The end was moved: the line leaves the box here.
    left: bool,
}

/// Clips segment `a`–`b` to the box `x` × `y` (Liang–Barsky).
fn clip_segment(a: Xy, b: Xy, x: (f64, f64), y: (f64, f64)) -> Option<Clipped> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let mut t0 = 0.0f64;
    let mut t1 = 1.0f64;
    for (p, q) in [
        (-dx, a.0 - x.0),
        (dx, x.1 - a.0),
        (-dy, a.1 - y.0),
        (dy, y.1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| {
        if t == 0.0 {
            a
        } else if t == 1.0 {
            b
        } else {
            (a.0 + t * dx, a.1 + t * dy)
        }
    };
    Some(Clipped {
        start: at(t0),
        end: at(t1),
        entered: t0 > 0.0,
        left: t1 < 1.0,
    })
}

/// Splits a line series into polylines at undrawable points and clips them to the box.
fn polylines(points: &[Option<(f64, f64)>], x: &Scale, y: &Scale) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let mut flush = |current: &mut Vec<(f64, f64)>| {
        if current.len() >= 2 {
            out.push(std::mem::take(current));
        } else {
            current.clear();
        }
    };
    for pair in points.windows(2) {
        let (Some(a), Some(b)) = (pair[0], pair[1]) else {
            flush(&mut current);
            continue;
        };
        match clip_segment(a, b, (x.lo, x.hi), (y.lo, y.hi)) {
            Some(seg) => {
                if seg.entered || current.is_empty() {
                    flush(&mut current);
                    current.push(seg.start);
                }
                current.push(seg.end);
                if seg.left {
                    flush(&mut current);
                }
            }
            None => flush(&mut current),
        }
    }
    flush(&mut current);
    out
}

// ---------------------------------------------------------------------------
// Layout: everything computed before drawing (so errors come before any output)
// ---------------------------------------------------------------------------

#[derive(Debug)]
enum Shapes {
    Lines(Vec<Vec<(f64, f64)>>),
    Markers(Vec<(f64, f64)>),
}

#[derive(Debug)]
struct DrawnSeries {
    label: String,
    style: SeriesStyle,
    color: RGBColor,
    shapes: Shapes,
}

#[derive(Debug)]
struct PanelLayout {
    y: Scale,
    series: Vec<DrawnSeries>,
    legend: bool,
}

#[derive(Debug)]
struct Layout {
    x: Scale,
    panels: Vec<PanelLayout>,
}

impl Layout {
    fn new(figure: &Figure) -> Result<Self> {
        let title = &figure.title;
        let points: Vec<Vec<Vec<Option<Xy>>>> = figure
            .panels
            .iter()
            .map(|panel| {
                panel
                    .series
                    .iter()
                    .map(|s| plot_points(s, figure.x.log, panel.y.log))
                    .collect()
            })
            .collect();
        let all = || points.iter().flatten().flatten().flatten();
        if all().next().is_none() {
            bail!("figure '{title}': nothing to plot (no finite data points)");
        }

        let x_data: Vec<f64> = all().map(|p| p.0).collect();
        let x = Scale::new(&figure.x, &x_data, X_TICKS, "x axis")
            .with_context(|| format!("figure '{title}'"))?;

        let mut panels = Vec::with_capacity(figure.panels.len());
        for (index, (panel, panel_points)) in figure.panels.iter().zip(&points).enumerate() {
            let y_data: Vec<f64> = panel_points
                .iter()
                .flatten()
                .flatten()
                .filter(|p| x.contains(p.0))
                .map(|p| p.1)
                .collect();
            let y = Scale::new(&panel.y, &y_data, Y_TICKS, "y axis")
                .with_context(|| format!("figure '{title}', panel {}", index + 1))?;

            let mut series = Vec::new();
            for (i, (s, pts)) in panel.series.iter().zip(panel_points).enumerate() {
                if pts.iter().all(Option::is_none) {
                    continue; // nothing drawable: skip silently
                }
                let shapes = match s.style {
                    SeriesStyle::Line | SeriesStyle::Dashed => {
                        Shapes::Lines(polylines(pts, &x, &y))
                    }
                    SeriesStyle::Markers => Shapes::Markers(
                        pts.iter()
                            .flatten()
                            .copied()
                            .filter(|p| x.contains(p.0) && y.contains(p.1))
                            .collect(),
                    ),
                };
                series.push(DrawnSeries {
                    label: s.label.clone(),
                    style: s.style,
                    color: series_color(i),
                    shapes,
                });
            }
            let legend = series.iter().filter(|s| !s.label.is_empty()).count() > 1;
            panels.push(PanelLayout { y, series, legend });
        }
        Ok(Layout { x, panels })
    }
}

// ---------------------------------------------------------------------------
// Drawing
// ---------------------------------------------------------------------------

type PlotError = plotters::drawing::DrawingAreaErrorKind<std::io::Error>;

/// A plotters coordinate spec for a [`Scale`]: linear in plotting space, with our own
/// bold (labelled) and light (minor grid) key points. (`WithKeyPoints<RangedCoordf64>`
/// cannot be used because it does not implement the label formatter trait the mesh needs.)
struct ScaleCoord<'a> {
    scale: &'a Scale,
    linear: RangedCoordf64,
}

impl<'a> ScaleCoord<'a> {
    fn new(scale: &'a Scale) -> Self {
        Self {
            scale,
            linear: (scale.lo..scale.hi).into(),
        }
    }
}

impl Ranged for ScaleCoord<'_> {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.linear.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.scale.light.clone()
        } else {
            self.scale.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.scale.lo..self.scale.hi
    }
}

fn text_style(size: f64) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font())
}

fn draw_figure(figure: &Figure, layout: &Layout, svg: &mut String) -> Result<(), PlotError> {
    let panel_count = layout.panels.len() as u32;
    let title_height = if figure.title.is_empty() {
        NO_TITLE_HEIGHT
    } else {
        TITLE_HEIGHT
    };
    let height = title_height + PANEL_HEIGHT * panel_count;
    let root = SVGBackend::with_string(svg, (WIDTH, height)).into_drawing_area();
    root.fill(&WHITE)?;

    let (title_area, body) = root.split_vertically(title_height);
    if !figure.title.is_empty() {
        let style = TextStyle::from((FONT, TITLE_FONT, FontStyle::Bold).into_font())
            .pos(Pos::new(HPos::Center, VPos::Center));
        title_area.draw_text(
            &figure.title,
            &style,
            ((WIDTH / 2) as i32, (TITLE_HEIGHT / 2 + 4) as i32),
        )?;
    }

    let areas = body.split_evenly((layout.panels.len(), 1));
    for (index, (area, panel)) in areas.iter().zip(&layout.panels).enumerate() {
        let bottom = index + 1 == layout.panels.len();
        let y_label = &figure.panels[index].y.label;
        draw_panel(area, &layout.x, &figure.x.label, y_label, panel, bottom)?;
    }
    root.present()?;
    Ok(())
}

fn draw_panel<DB: DrawingBackend<ErrorType = std::io::Error>>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    x: &Scale,
    x_label: &str,
    y_label: &str,
    panel: &PanelLayout,
    bottom: bool,
) -> Result<(), PlotError> {
    let y = &panel.y;
    let mut chart = ChartBuilder::on(area)
        .margin_top(12)
        .margin_bottom(if bottom { 6 } else { 4 })
        .margin_left(10)
        .margin_right(30)
        .y_label_area_size(Y_LABEL_AREA)
        .x_label_area_size(if bottom { X_LABEL_AREA } else { 0 })
        .build_cartesian_2d(ScaleCoord::new(x), ScaleCoord::new(y))?;

    let x_format = |t: &f64| x.label(*t);
    let y_format = |t: &f64| y.label(*t);
    {
        let mut mesh = chart.configure_mesh();
        mesh.bold_line_style(BLACK.mix(0.22))
            .light_line_style(BLACK.mix(0.07))
            .axis_style(BLACK)
            .set_all_tick_mark_size(TICK_SIZE)
            .label_style(text_style(TICK_FONT))
            .axis_desc_style(text_style(AXIS_FONT))
            .x_label_formatter(&x_format)
            .y_label_formatter(&y_format);
        if bottom && !x_label.is_empty() {
            mesh.x_desc(x_label);
        }
        if !y_label.is_empty() {
            mesh.y_desc(y_label);
        }
        mesh.draw()?;
    }

    for series in &panel.series {
        let color = series.color;
        let line = ShapeStyle {
            color: color.to_rgba(),
            filled: false,
            stroke_width: LINE_WIDTH,
        };
        let dot = color.filled();
        let anno = match (&series.shapes, series.style) {
            (Shapes::Markers(points), _) => {
                chart.draw_series(points.iter().map(|&p| Circle::new(p, MARKER_RADIUS, dot)))?
            }
            (Shapes::Lines(lines), SeriesStyle::Dashed) => chart.draw_series(
                lines
                    .iter()
                    .map(|l| DashedPathElement::new(l.clone(), DASH_LENGTH, DASH_GAP, line)),
            )?,
            (Shapes::Lines(lines), _) => {
                chart.draw_series(lines.iter().map(|l| PathElement::new(l.clone(), line)))?
            }
        };
        if panel.legend && !series.label.is_empty() {
            anno.label(series.label.as_str());
            match series.style {
                SeriesStyle::Line => anno.legend(move |(px, py)| {
                    PathElement::new(vec![(px, py), (px + LEGEND_SAMPLE, py)], line)
                }),
                SeriesStyle::Dashed => anno.legend(move |(px, py)| {
                    DashedPathElement::new(
                        vec![(px, py), (px + LEGEND_SAMPLE, py)],
                        DASH_LENGTH,
                        DASH_GAP,
                        line,
                    )
                }),
                SeriesStyle::Markers => anno.legend(move |(px, py)| {
                    Circle::new((px + LEGEND_SAMPLE / 2, py), MARKER_RADIUS, dot)
                }),
            };
        }
    }

    // Frame around the plotting area (upper panels have no x label area and hence no axis line).
    chart.plotting_area().draw(&Rectangle::new(
        [(x.lo, y.lo), (x.hi, y.hi)],
        BLACK.stroke_width(1),
    ))?;

    if panel.legend {
        let font = text_style(LEGEND_FONT);
        let position = legend_position(&chart, panel, &font);
        chart
            .configure_series_labels()
            .position(position)
            .legend_area_size(LEGEND_AREA)
            .margin(LEGEND_MARGIN)
            .label_font(font)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK.mix(0.5))
            .draw()?;
    }
    Ok(())
}

/// Picks the legend position (corners first) that covers the fewest drawn data pixels.
fn legend_position<DB: DrawingBackend>(
    chart: &ChartContext<'_, DB, Cartesian2d<ScaleCoord<'_>, ScaleCoord<'_>>>,
    panel: &PanelLayout,
    font: &TextStyle,
) -> SeriesLabelPosition {
    // Same size computation as plotters' `SeriesLabelStyle::draw`.
    let mut text = MultiLineText::<(i32, i32), &str>::new((0, 0), font.clone());
    for series in panel.series.iter().filter(|s| !s.label.is_empty()) {
        text.push_line(series.label.as_str());
    }
    let Ok((text_w, text_h)) = text.estimate_dimension() else {
        return SeriesLabelPosition::UpperRight;
    };
    let margin = LEGEND_MARGIN as i32;
    let (w, h) = (
        text_w + LEGEND_AREA as i32 + 2 * margin,
        text_h + 2 * margin,
    );

    let area = chart.plotting_area();
    let (area_w, area_h) = area.dim_in_pixel();
    let (area_w, area_h) = (area_w as i32, area_h as i32);
    let base = area.get_base_pixel();
    let to_px = |p: &(f64, f64)| {
        let (px, py) = chart.backend_coord(p);
        (px - base.0, py - base.1)
    };
    let mut samples = Vec::new();
    for series in &panel.series {
        match &series.shapes {
            Shapes::Markers(points) => samples.extend(points.iter().map(to_px)),
            Shapes::Lines(lines) => {
                for pair in lines.iter().flat_map(|l| l.windows(2)) {
                    let (a, b) = (to_px(&pair[0]), to_px(&pair[1]));
                    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) / 4).max(1);
                    samples.extend(
                        (0..=n).map(|i| (a.0 + (b.0 - a.0) * i / n, a.1 + (b.1 - a.1) * i / n)),
                    );
                }
            }
        }
    }

    use SeriesLabelPosition::{
        LowerLeft, LowerMiddle, LowerRight, UpperLeft, UpperMiddle, UpperRight,
    };
    let candidates = [
        UpperRight,
        UpperLeft,
        LowerRight,
        LowerLeft,
        UpperMiddle,
        LowerMiddle,
    ];
    candidates
        .into_iter()
        .min_by_key(|position| {
            let x0 = match position {
                UpperLeft | LowerLeft => 5,
                UpperMiddle | LowerMiddle => (area_w - w) / 2,
                _ => area_w - w - 5,
            };
            let y0 = match position {
                UpperLeft | UpperMiddle | UpperRight => 5,
                _ => area_h - h - 5,
            };
            let pad = MARKER_RADIUS as i32 + 2;
            samples
                .iter()
                .filter(|&&(px, py)| {
                    px >= x0 - pad && px <= x0 + w + pad && py >= y0 - pad && py <= y0 + h + pad
                })
                .count()
        })
        .unwrap_or(UpperRight)
}

// ---------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(label: &str, log: bool) -> Axis {
        Axis {
            label: label.to_string(),
            log,
            range: None,
        }
    }

    fn series(label: &str, points: Vec<(f64, f64)>, style: SeriesStyle) -> Series {
        Series {
            label: label.to_string(),
            points,
            style,
        }
    }

    /// Second-order resonance: magnitude in dB and phase in degrees.
    fn bode_figure() -> Figure {
        let freqs: Vec<f64> = (0..=200)
            .map(|i| 10f64.powf(1.0 + 3.0 * f64::from(i) / 200.0))
            .collect();
        let response = |fn_hz: f64, zeta: f64| -> (Vec<Xy>, Vec<Xy>) {
            freqs
                .iter()
                .map(|&f| {
                    let r = f / fn_hz;
                    let re = 1.0 - r * r;
                    let im = 2.0 * zeta * r;
                    let mag = 1.0 / re.hypot(im);
                    let phase = -im.atan2(re).to_degrees();
                    ((f, 20.0 * mag.log10()), (f, phase))
                })
                .unzip()
        };
        let (m1, p1) = response(150.0, 0.05);
        let (m2, p2) = response(900.0, 0.2);
        Figure {
            title: "Bode plot bearing DE".to_string(),
            x: axis("Frequency [Hz]", true),
            panels: vec![
                Panel {
                    y: axis("Magnitude [dB]", false),
                    series: vec![
                        series("measured", m1, SeriesStyle::Line),
                        series("model", m2, SeriesStyle::Dashed),
                    ],
                },
                Panel {
                    y: axis("Phase [deg]", false),
                    series: vec![
                        series("measured", p1, SeriesStyle::Line),
                        series("model", p2, SeriesStyle::Dashed),
                    ],
                },
            ],
        }
    }

    fn color_attr(index: usize) -> String {
        let RGBColor(r, g, b) = series_color(index);
        format!("stroke=\"#{r:02X}{g:02X}{b:02X}\"")
    }

    fn polylines_with(svg: &str, needle: &str) -> usize {
        svg.lines()
            .filter(|l| l.starts_with("<polyline") && l.contains(needle))
            .count()
    }

    #[test]
    fn bode_figure_renders_deterministically() {
        let figure = bode_figure();
        let svg = render_svg(&figure).unwrap();
        assert!(svg.starts_with("<svg"));
        assert!(svg.trim_end().ends_with("</svg>"));
        for text in [
            "Bode plot bearing DE",
            "Frequency [Hz]",
            "Magnitude [dB]",
            "Phase [deg]",
            "measured",
            "model",
        ] {
            assert!(svg.contains(text), "missing {text:?} in SVG");
        }
        assert!(svg.contains("<text"));
        assert!(svg.contains("font-family=\"sans-serif\""));
        assert!(svg.contains("<polyline") || svg.contains("<path"));
        // Log tick labels are plain decades.
        for tick in ["\n10\n", "\n100\n", "\n1000\n", "\n10000\n"] {
            assert!(svg.contains(tick), "missing tick label {tick:?}");
        }
        // Dashed series are emitted as many short polylines, the solid one as one per panel.
        assert_eq!(polylines_with(&svg, &color_attr(0)), 2 + 2); // 2 panels + 2 legend samples
        assert!(polylines_with(&svg, &color_attr(1)) > 20);
        assert_eq!(render_svg(&figure).unwrap(), svg);
    }

    #[test]
    fn nan_gap_splits_line() {
        let points: Vec<(f64, f64)> = (0..11)
            .map(|i| {
                let x = f64::from(i);
                (x, if i == 5 { f64::NAN } else { x * x })
            })
            .collect();
        let figure = Figure {
            title: "gap".to_string(),
            x: axis("Speed [rpm]", false),
            panels: vec![Panel {
                y: axis("Frequency [Hz]", false),
                series: vec![series("branch", points, SeriesStyle::Line)],
            }],
        };
        let svg = render_svg(&figure).unwrap();
        assert_eq!(polylines_with(&svg, &color_attr(0)), 2);
        // A single labelled series gets no legend.
        assert!(!svg.contains("branch"));
    }

    #[test]
    fn log_axis_ignores_non_positive_values() {
        let figure = Figure {
            title: "log".to_string(),
            x: axis("Frequency [Hz]", true),
            panels: vec![Panel {
                y: axis("Amplitude [um]", true),
                series: vec![
                    series(
                        "a",
                        vec![
                            (0.0, 1.0),
                            (1.0, -2.0),
                            (10.0, 3.0),
                            (100.0, 0.0),
                            (1e3, 5.0),
                        ],
                        SeriesStyle::Line,
                    ),
                    series(
                        "b",
                        vec![(-1.0, -1.0), (f64::NAN, 1.0)],
                        SeriesStyle::Markers,
                    ),
                ],
            }],
        };
        let svg = render_svg(&figure).unwrap();
        assert!(svg.contains("Amplitude [um]"));
        // Only (10, 3) – (1000, 5) survive, and not as a connected line (100, 0) breaks it.
        assert_eq!(polylines_with(&svg, &color_attr(0)), 0);
        // Series "b" has no drawable point, so it is skipped and there is no legend.
        assert!(!svg.contains(">\nb\n<"));
    }

    #[test]
    fn empty_figure_is_an_error_naming_the_title() {
        let figure = Figure {
            title: "Campbell diagram rotor A".to_string(),
            x: axis("Speed [rpm]", false),
            panels: vec![Panel {
                y: axis("Frequency [Hz]", true),
                series: vec![
                    series("empty", vec![], SeriesStyle::Line),
                    series("nan", vec![(f64::NAN, 1.0), (1.0, -1.0)], SeriesStyle::Line),
                ],
            }],
        };
        let err = render_svg(&figure).unwrap_err();
        assert!(
            format!("{err:#}").contains("Campbell diagram rotor A"),
            "{err:#}"
        );

        let no_panels = Figure {
            panels: vec![],
            ..figure
        };
        assert!(format!("{:#}", render_svg(&no_panels).unwrap_err()).contains("Campbell"));
    }

    #[test]
    fn campbell_like_figure_with_explicit_ranges_clips() {
        let speeds: Vec<f64> = (0..=60).map(|i| f64::from(i) * 100.0).collect();
        let mode = |f0: f64, k: f64| -> Vec<(f64, f64)> {
            speeds.iter().map(|&s| (s, f0 + k * s / 60.0)).collect()
        };
        let figure = Figure {
            title: "Campbell".to_string(),
            x: Axis {
                label: "Speed [rpm]".to_string(),
                log: false,
                range: Some((0.0, 5000.0)),
            },
            panels: vec![Panel {
                y: Axis {
                    label: "Frequency [Hz]".to_string(),
                    log: false,
                    range: Some((0.0, 100.0)),
                },
                series: vec![
                    series("1st forward", mode(40.0, 0.2), SeriesStyle::Line),
                    series("1st backward", mode(40.0, -0.2), SeriesStyle::Line),
                    series("1x", mode(0.0, 1.0), SeriesStyle::Dashed),
                    series("critical", vec![(2500.0, 41.7)], SeriesStyle::Markers),
                ],
            }],
        };
        let svg = render_svg(&figure).unwrap();
        assert!(svg.contains("critical") && svg.contains("1x"));
        assert!(svg.contains("<circle"));
        // All series points must be inside the SVG canvas after clipping.
        for line in svg.lines().filter(|l| l.starts_with("<polyline")) {
            let pts = line.split("points=\"").nth(1).unwrap();
            for xy in pts.trim_end_matches("\"/>").split_whitespace() {
                let (px, py) = xy.split_once(',').unwrap();
                let (px, py): (i32, i32) = (px.parse().unwrap(), py.parse().unwrap());
                assert!((0..=900).contains(&px) && (0..=464).contains(&py), "{xy}");
            }
        }
    }

    #[test]
    fn tick_labels_are_readable() {
        assert_eq!(log_label(0.0), "1");
        assert_eq!(log_label(3.0), "1000");
        assert_eq!(log_label(-2.0), "0.01");
        assert_eq!(log_label(6.0), "1e6");
        assert_eq!(log_label(2f64.log10() + 1.0), "20");
        assert_eq!(log_label(5f64.log10() - 2.0), "0.05");
        assert_eq!(log_label(1.9f64.log10()), "1.9");
        assert_eq!(log_label(2f64.log10() + 6.0), "2e6");
        assert_eq!(linear_label(2.5e6, 5e5, 3e6), "2.5e6");
        assert_eq!(linear_label(-0.0, 1.0, 2.0), "0");
        assert_eq!(linear_label(-0.00000001, 0.5, 2.0), "0.0");
        assert_eq!(linear_label(0.30000000000000004, 0.1, 1.0), "0.3");
        assert_eq!(linear_label(-180.0, 20.0, 190.0), "-180");
        assert_eq!(nice_step(24.0), 50.0);
        assert_eq!(nice_step(18.9), 20.0);
        assert_eq!(nice_step(2.0), 2.0);
        assert_eq!(degree_step(36.0), 45.0);
        assert_eq!(degree_step(18.9), 30.0);
        assert_eq!(degree_step(4.0), 5.0);
        assert_eq!(degree_step(400.0), 500.0);
        assert!(is_degrees("Phase [°]") && is_degrees("Phase [deg]") && !is_degrees("Speed"));
    }

    #[test]
    fn write_svg_reports_path() {
        let dir = std::env::temp_dir().join("rotorhil-plot-test-missing-dir");
        let path = dir.join("sub").join("bode.svg");
        let err = write_svg(&bode_figure(), &path).unwrap_err();
        assert!(format!("{err}").contains("bode.svg"), "{err}");
    }
}
