//! The study's scatter and line plots, drawn with `plotters`: a [`Figure`] of one or
//! more panels sharing their axes, written as SVG (text left to the viewer's sans-serif
//! font) and as PNG (text drawn with the embedded DejaVu Sans, `assets/fonts/`).
//!
//! What this module owns on top of `plotters`: the axis ranges and ticks in readable
//! units ([`Unit`]: milliseconds, bytes in B/KiB/MiB, metres), log axes, markers, the
//! legend in its own column to the right of the panels (never over the data), and the
//! point labels: each put where it covers no marker and no other label
//! ([`super::place`]), else replaced by a number listed under the legend, with the
//! point's coordinates.
//!
//! Points that cannot be drawn (NaN, infinite, beyond 1e300, not positive on a log
//! axis) are skipped and break lines; nothing here panics on data. The same figure gives
//! the same bytes.

use std::path::Path;

use image::RgbImage;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::place::{self, Rect, Wanted};
use super::plot::format_g;
use super::raster::Raster;
use crate::error::{Error, ErrorKind, Result};

/// DejaVu Sans, for the PNGs' text (see `assets/fonts/README.md`).
pub(super) const FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
/// The family the text asks for: the embedded font is registered under it, and an SVG
/// viewer uses its own sans-serif.
const FAMILY: &str = "sans-serif";

/// Registers the embedded font with `plotters` (once per process).
fn register_font() -> Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(failure("the embedded font could not be read"))
    }
}

fn failure(message: impl Into<String>) -> Error {
    Error {
        kind: ErrorKind::Io,
        file: None,
        location: None,
        message: format!("drawing a plot: {}", message.into()),
    }
}

/// The shape drawn at each point of a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    Circle,
    Square,
    Triangle,
    Diamond,
    Cross,
}

/// How a series' points are joined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line {
    None,
    Solid,
    Dashed,
}

/// One set of points with its legend entry.
#[derive(Debug, Clone)]
pub struct Series {
    /// The legend entry (empty: none). Series of the same label in several panels
    /// share one entry.
    pub label: String,
    pub colour: [u8; 3],
    pub marker: Option<Marker>,
    /// Joins the points in the given order (broken at points that cannot be drawn).
    pub line: Line,
    pub points: Vec<(f64, f64)>,
    /// Empty, or one per point: the text to show beside the point (empty: none).
    pub point_labels: Vec<String>,
}

impl Series {
    /// A series without point labels.
    pub fn new(
        label: impl Into<String>,
        colour: [u8; 3],
        marker: Option<Marker>,
        line: Line,
        points: Vec<(f64, f64)>,
    ) -> Series {
        Series {
            label: label.into(),
            colour,
            marker,
            line,
            points,
            point_labels: Vec::new(),
        }
    }
}

/// What an axis' values are, for its tick labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unit {
    /// Plain numbers.
    Plain,
    /// Milliseconds (the title names the unit; ticks are plain numbers).
    Ms,
    /// Bytes: ticks at powers of two on a log axis, labelled in B, KiB, MiB or GiB.
    Bytes,
    /// Metres (the title names the unit).
    Metres,
}

/// One axis, shared by every panel of a figure.
#[derive(Debug, Clone)]
pub struct Axis {
    pub title: String,
    pub log: bool,
    pub unit: Unit,
}

impl Axis {
    pub fn new(title: impl Into<String>, log: bool, unit: Unit) -> Axis {
        Axis {
            title: title.into(),
            log,
            unit,
        }
    }
}

/// One sub-plot.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Drawn above the panel (empty: none).
    pub title: String,
    pub series: Vec<Series>,
    /// Vertical dashed lines at these x values (the figure's `marks` legend entry).
    pub marks: Vec<f64>,
}

/// Panels in a grid, with one legend to their right.
#[derive(Debug, Clone)]
pub struct Figure {
    pub title: String,
    pub x: Axis,
    pub y: Axis,
    pub panels: Vec<Panel>,
    /// Panels per row (0 counts as 1).
    pub columns: usize,
    /// The image size; at least [`MIN_SIZE`].
    pub width: u32,
    pub height: u32,
    /// The legend entry of the panels' vertical marks.
    pub marks_label: String,
}

/// The smallest figure drawn (smaller sizes are raised to it).
pub const MIN_SIZE: (u32, u32) = (480, 320);

const WHITE_: RGBColor = RGBColor(255, 255, 255);
const INK: RGBColor = RGBColor(30, 30, 30);
const SOFT_INK: RGBColor = RGBColor(70, 70, 70);
const BOLD_GRID: RGBColor = RGBColor(214, 214, 214);
const LIGHT_GRID: RGBColor = RGBColor(238, 238, 238);
const MARK: RGBColor = RGBColor(120, 120, 120);
const LEADER: RGBColor = RGBColor(150, 150, 150);

const TITLE_PX: f64 = 22.0;
const PANEL_TITLE_PX: f64 = 17.0;
const DESC_PX: f64 = 16.0;
const TICK_PX: f64 = 14.0;
const LEGEND_PX: f64 = 15.0;
const POINT_PX: f64 = 13.0;
const KEY_PX: f64 = 12.5;
/// Marker half-size, pixels.
const RADIUS: i32 = 5;
/// Values beyond this magnitude are not drawn (their spans would overflow).
const HUGE: f64 = 1e300;

fn font(px: f64) -> TextStyle<'static> {
    TextStyle::from((FAMILY, px).into_font()).color(&INK)
}

fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// `v` on an axis: itself, or its log10 on a log axis; `None` if it cannot be drawn.
fn to_axis(v: f64, log: bool) -> Option<f64> {
    if !v.is_finite() || v.abs() > HUGE {
        return None;
    }
    if log {
        (v > 0.0).then(|| v.log10()).filter(|l| l.is_finite())
    } else {
        Some(v)
    }
}

/// The range (axis space) covering `values` with a 5% margin; a single value gets a
/// range around it, no value the range 0..1.
fn axis_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo > hi {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-9 * lo.abs().max(hi.abs()).max(1e-300) {
        let pad = (lo.abs() * 0.1).max(0.5);
        return (lo - pad, hi + pad);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// Tick marks in axis space: labelled (bold grid lines) and minor (light lines).
#[derive(Debug, Clone, Default, PartialEq)]
struct Ticks {
    bold: Vec<(f64, String)>,
    light: Vec<f64>,
}

/// The smallest step of the 1-2-5 sequence at least `raw`, as (mantissa, exponent).
fn nice_step(raw: f64) -> (f64, i32) {
    let raw = if raw.is_finite() && raw > 0.0 {
        raw
    } else {
        1.0
    };
    let e = raw.log10().floor() as i32;
    for m in [1.0, 2.0, 5.0] {
        if m * pow10(e) >= raw * (1.0 - 1e-9) {
            return (m, e);
        }
    }
    (1.0, e + 1)
}

/// `10^e`, exact for the powers a double holds exactly.
fn pow10(e: i32) -> f64 {
    10f64.powi(e)
}

/// `i * m * 10^e`, with the power of ten applied last (so 3 x 0.1 is 0.3).
fn multiple(i: i64, m: f64, e: i32) -> f64 {
    let v = i as f64 * m;
    if e >= 0 {
        v * pow10(e)
    } else {
        v / pow10(-e)
    }
}

/// About `count` values at a 1-2-5 step inside `[lo, hi]` (value space).
fn linear_values(lo: f64, hi: f64, count: usize) -> Vec<f64> {
    let (m, e) = nice_step((hi - lo) / count.max(1) as f64);
    let step = m * pow10(e);
    if !(step > 0.0 && step.is_finite()) {
        return Vec::new();
    }
    let first = (lo / step - 1e-9).ceil();
    let last = (hi / step + 1e-9).floor();
    if !(first.is_finite() && last.is_finite()) || last - first > 200.0 {
        return Vec::new();
    }
    (first as i64..=last as i64)
        .map(|i| multiple(i, m, e))
        .map(|v| if v == 0.0 { 0.0 } else { v })
        .collect()
}

/// Labels for `values` divided by `scale`, all with the fewest decimals (up to 6) that
/// write every value within a millionth of the smallest gap.
fn fixed_labels(values: &[f64], scale: f64, suffix: &str) -> Vec<String> {
    let scaled: Vec<f64> = values.iter().map(|v| v / scale).collect();
    let gap = scaled
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(f64::INFINITY, f64::min);
    let tolerance = if gap.is_finite() { gap * 1e-6 } else { 1e-9 };
    let mut decimals = 6;
    for d in 0..=6 {
        let fits = scaled.iter().all(|v| {
            format!("{v:.d$}")
                .parse::<f64>()
                .is_ok_and(|p| (p - v).abs() <= tolerance.max(v.abs() * 1e-12))
        });
        if fits {
            decimals = d;
            break;
        }
    }
    scaled
        .iter()
        .map(|v| format!("{v:.decimals$}{suffix}"))
        .collect()
}

/// The binary unit for `bytes`: (divisor, suffix).
fn byte_unit(bytes: f64) -> (f64, &'static str) {
    const KIB: f64 = 1024.0;
    if bytes >= KIB * KIB * KIB {
        (KIB * KIB * KIB, " GiB")
    } else if bytes >= KIB * KIB {
        (KIB * KIB, " MiB")
    } else if bytes >= KIB {
        (KIB, " KiB")
    } else {
        (1.0, " B")
    }
}

/// Ticks for values `lo..=hi` in value space on a linear axis (bytes at 1-2-5 steps
/// of the binary unit of the larger end).
fn linear_ticks(lo: f64, hi: f64, count: usize, unit: Unit) -> Ticks {
    let (scale, suffix) = match unit {
        Unit::Bytes => byte_unit(lo.abs().max(hi.abs())),
        _ => (1.0, ""),
    };
    let values: Vec<f64> = linear_values(lo / scale, hi / scale, count);
    let labels = fixed_labels(&values, 1.0, suffix);
    Ticks {
        bold: values.into_iter().map(|v| v * scale).zip(labels).collect(),
        light: Vec::new(),
    }
}

/// A log-axis label for `m * 10^k`: plain from 0.001 to 99999, else `me k`.
fn decade_label(m: u32, k: i32) -> String {
    if (0..=4).contains(&k) {
        format!("{}{}", m, "0".repeat(k as usize))
    } else if (-3..0).contains(&k) {
        format!("0.{}{}", "0".repeat((-k - 1) as usize), m)
    } else {
        format!("{m}e{k}")
    }
}

/// Ticks of a decimal log axis over `[lo, hi]` (log10 space) with room for about
/// `count` labels: decades (every n-th when there are many), with 2 and 5 (or every
/// digit) between when there are few; plain values when the range is under a decade.
fn log_ticks(lo: f64, hi: f64, count: usize, unit: Unit) -> Ticks {
    let count = count.max(2);
    let (k0, k1) = (lo.ceil() as i64, hi.floor() as i64);
    let within = |v: f64| v >= lo - 1e-12 && v <= hi + 1e-12;
    let with = |mantissas: &[u32]| -> Vec<(f64, String)> {
        (lo.floor() as i64..=hi.ceil() as i64)
            .flat_map(|k| mantissas.iter().map(move |&m| (m, k)))
            .filter_map(|(m, k)| {
                let v = (m as f64).log10() + k as f64;
                within(v).then(|| (v, decade_label(m, k as i32)))
            })
            .collect()
    };
    let decades = (k1 - k0 + 1).max(0) as usize;
    let minor: Vec<f64> = if hi - lo <= 8.0 {
        with(&[1, 2, 3, 4, 5, 6, 7, 8, 9])
            .into_iter()
            .map(|t| t.0)
            .collect()
    } else {
        Vec::new()
    };
    let bold = if decades > count {
        let every = decades.div_ceil(count) as i64;
        (k0..=k1)
            .filter(|k| k.rem_euclid(every) == 0)
            .map(|k| (k as f64, decade_label(1, k as i32)))
            .collect()
    } else if decades >= 3 {
        with(&[1])
    } else if with(&[1, 2, 5]).len() >= 3 && with(&[1, 2, 5]).len() <= count {
        with(&[1, 2, 5])
    } else if with(&[1, 2, 3, 4, 5, 6, 7, 8, 9]).len() >= 3
        && with(&[1, 2, 3, 4, 5, 6, 7, 8, 9]).len() <= count
    {
        with(&[1, 2, 3, 4, 5, 6, 7, 8, 9])
    } else {
        // Under a decade: plain values, placed at their logs.
        let t = linear_ticks(10f64.powf(lo), 10f64.powf(hi), count, unit);
        t.bold
            .into_iter()
            .filter(|(v, _)| *v > 0.0)
            .map(|(v, l)| (v.log10(), l))
            .filter(|(v, _)| within(*v))
            .collect()
    };
    Ticks { bold, light: minor }
}

/// Ticks of a bytes log axis over `[lo, hi]` (log10 space): powers of two, every
/// 1st, 2nd, 5th or 10th so that about `count` fit, labelled in B/KiB/MiB/GiB.
fn byte_ticks(lo: f64, hi: f64, count: usize) -> Ticks {
    let l2 = std::f64::consts::LOG10_2;
    let (j0, j1) = ((lo / l2).ceil() as i64, (hi / l2).floor() as i64);
    let n = (j1 - j0 + 1).max(0) as usize;
    let every = [1i64, 2, 5, 10, 20, 50]
        .into_iter()
        .find(|&e| n.div_ceil(e as usize) <= count.max(2))
        .unwrap_or(100);
    let label = |j: i64| {
        let (unit, suffix) = match j {
            j if j >= 30 => (30, " GiB"),
            j if j >= 20 => (20, " MiB"),
            j if j >= 10 => (10, " KiB"),
            _ => (0, " B"),
        };
        // Below 1 B (not a size a study builds) the exponent form is exact enough.
        if j < 0 {
            format!("2^{j} B")
        } else {
            format!("{}{suffix}", 1u64 << (j - unit).clamp(0, 62))
        }
    };
    let bold: Vec<(f64, String)> = (j0..=j1)
        .filter(|j| j.rem_euclid(every) == 0)
        .map(|j| (j as f64 * l2, label(j)))
        .collect();
    if bold.len() < 2 {
        // Under a factor of four: plain values, placed at their logs.
        let t = linear_ticks(10f64.powf(lo), 10f64.powf(hi), count, Unit::Bytes);
        return Ticks {
            bold: t
                .bold
                .into_iter()
                .filter(|(v, _)| *v > 0.0)
                .map(|(v, l)| (v.log10(), l))
                .collect(),
            light: Vec::new(),
        };
    }
    let light = if n <= 60 {
        (j0..=j1).map(|j| j as f64 * l2).collect()
    } else {
        Vec::new()
    };
    Ticks { bold, light }
}

/// The ticks of `axis` over `[lo, hi]` (axis space), about `count` labelled.
fn ticks(axis: &Axis, lo: f64, hi: f64, count: usize) -> Ticks {
    match (axis.log, axis.unit) {
        (true, Unit::Bytes) => byte_ticks(lo, hi, count),
        (true, unit) => log_ticks(lo, hi, count, unit),
        (false, unit) => linear_ticks(lo, hi, count, unit),
    }
}

/// An axis for `plotters` in axis space (log10 of the value on a log axis) whose
/// tick marks are ours: [`Ticks`]' labelled values carry the bold grid lines and the
/// labels, its minor values the light lines.
#[derive(Debug, Clone)]
struct Scale {
    lo: f64,
    hi: f64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl Ranged for Scale {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let t = ((v - self.lo) / (self.hi - self.lo)).clamp(-4.0, 5.0);
        let t = if t.is_finite() { t } else { 0.0 };
        limit.0 + ((limit.1 - limit.0) as f64 * t).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

/// `v` (value space) written with its unit, three significant digits.
pub fn format_value(v: f64, unit: Unit) -> String {
    match unit {
        Unit::Plain => format_g(v, 3),
        Unit::Ms => format!("{} ms", format_g(v, 3)),
        Unit::Metres => format!("{} m", format_g(v, 3)),
        Unit::Bytes => {
            let (scale, suffix) = byte_unit(v.abs());
            format!("{}{suffix}", format_g(v / scale, 3))
        }
    }
}

/// A legend entry.
#[derive(Debug, Clone, PartialEq)]
struct Entry {
    label: String,
    colour: [u8; 3],
    marker: Option<Marker>,
    line: Line,
}

/// Where everything that must not overlap went (pixels), for the tests.
#[derive(Debug, Clone, Default)]
pub struct Drawn {
    /// Each panel's plot area.
    pub areas: Vec<Rect>,
    /// Every marker's box.
    pub markers: Vec<Rect>,
    /// Every point label's box (text and numbers).
    pub labels: Vec<Rect>,
    /// The legend column.
    pub legend: Rect,
    /// The numbered points listed under the legend.
    pub key: Vec<String>,
}

/// A point label in pixels: (marker centre, text), in drawing order.
struct PointLabel {
    x: f64,
    y: f64,
    text: String,
    /// A darker shade of the series' colour, so the label names its series.
    colour: RGBColor,
    /// What the key says about the point if it is numbered.
    key: String,
}

type DrawResult<T, DB> =
    std::result::Result<T, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

impl Figure {
    fn size(&self) -> (u32, u32) {
        (self.width.max(MIN_SIZE.0), self.height.max(MIN_SIZE.1))
    }

    /// The legend: one entry per series label (first seen), then the marks'.
    fn entries(&self) -> Vec<Entry> {
        let mut out: Vec<Entry> = Vec::new();
        for s in self.panels.iter().flat_map(|p| &p.series) {
            if !s.label.is_empty() && !out.iter().any(|e| e.label == s.label) {
                out.push(Entry {
                    label: s.label.clone(),
                    colour: s.colour,
                    marker: s.marker,
                    line: s.line,
                });
            }
        }
        if self.panels.iter().any(|p| !p.marks.is_empty()) && !self.marks_label.is_empty() {
            out.push(Entry {
                label: self.marks_label.clone(),
                colour: [MARK.0, MARK.1, MARK.2],
                marker: None,
                line: Line::Dashed,
            });
        }
        out
    }

    /// The axis ranges (axis space) over every drawable point and mark.
    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let pts = || {
            self.panels
                .iter()
                .flat_map(|p| &p.series)
                .flat_map(|s| &s.points)
                .filter_map(|&(x, y)| Some((to_axis(x, self.x.log)?, to_axis(y, self.y.log)?)))
        };
        let marks = self
            .panels
            .iter()
            .flat_map(|p| &p.marks)
            .filter_map(|&m| to_axis(m, self.x.log));
        (
            axis_range(pts().map(|p| p.0).chain(marks)),
            axis_range(pts().map(|p| p.1)),
        )
    }

    /// The SVG text of the figure.
    pub fn svg(&self) -> Result<String> {
        register_font()?;
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, self.size()).into_drawing_area();
            self.draw(&root).map_err(|e| failure(e.to_string()))?;
            root.present().map_err(|e| failure(e.to_string()))?;
        }
        Ok(text)
    }

    /// The figure as an RGB image, and where its parts went.
    pub fn png(&self) -> Result<(RgbImage, Drawn)> {
        register_font()?;
        let (w, h) = self.size();
        let mut buf = vec![255u8; w as usize * h as usize * 3];
        let drawn = {
            let root = Raster(BitMapBackend::with_buffer(&mut buf, (w, h))).into_drawing_area();
            let drawn = self.draw(&root).map_err(|e| failure(e.to_string()))?;
            root.present().map_err(|e| failure(e.to_string()))?;
            drawn
        };
        let img = RgbImage::from_raw(w, h, buf).ok_or_else(|| failure("image buffer size"))?;
        Ok((img, drawn))
    }

    /// Writes `<stem>.png` and `<stem>.svg` into `dir`, each atomically.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<()> {
        let png = dir.join(format!("{stem}.png"));
        let (img, _) = self.png().map_err(|e| e.in_file(&png))?;
        super::plot::write_png(&img, &png)?;
        let svg = dir.join(format!("{stem}.svg"));
        let text = self.svg().map_err(|e| e.in_file(&svg))?;
        crate::film::write_atomically(&svg, text.as_bytes())
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<Drawn, DB> {
        root.fill(&WHITE_)?;
        let (w, _) = self.size();
        let mut drawn = Drawn::default();
        let body = if self.title.is_empty() {
            root.clone()
        } else {
            root.titled(&self.title, font(TITLE_PX))?
        };
        // The legend column: as wide as its longest entry, at most a third of the
        // figure.
        let entries = self.entries();
        let legend_font = font(LEGEND_PX);
        let mut widest = 0u32;
        for e in &entries {
            widest = widest.max(root.estimate_text_size(&e.label, &legend_font)?.0);
        }
        let legend_w = (widest as i32 + 70).max(200).min((w / 3) as i32);
        let (plots, legend_area) = body.split_horizontally(w as i32 - legend_w);
        let ((xlo, xhi), (ylo, yhi)) = self.ranges();
        let cols = self.columns.clamp(1, self.panels.len().max(1));
        let rows = self.panels.len().div_ceil(cols).max(1);
        let cells = plots.split_evenly((rows, cols));
        let tick_font = font(TICK_PX);
        let mut labels: Vec<PointLabel> = Vec::new();
        for (k, (panel, cell)) in self.panels.iter().zip(&cells).enumerate() {
            // The x axis' title under the bottom row only (the panels share it).
            let bottom = k + cols >= self.panels.len();
            let (cw, ch) = cell.dim_in_pixel();
            let xt = ticks(&self.x, xlo, xhi, (cw as usize / 110).clamp(2, 12));
            let yt = ticks(&self.y, ylo, yhi, (ch as usize / 55).clamp(2, 12));
            let mut widest_tick = 0u32;
            for (_, l) in &yt.bold {
                widest_tick = widest_tick.max(root.estimate_text_size(l, &tick_font)?.0);
            }
            let mut builder = ChartBuilder::on(cell);
            builder
                .margin(10)
                .margin_right(18)
                .x_label_area_size(if bottom {
                    (TICK_PX + DESC_PX) as i32 + 22
                } else {
                    TICK_PX as i32 + 14
                })
                .y_label_area_size(widest_tick as i32 + DESC_PX as i32 + 26);
            if !panel.title.is_empty() {
                builder.caption(&panel.title, font(PANEL_TITLE_PX));
            }
            let scale = |lo: f64, hi: f64, t: &Ticks| Scale {
                lo,
                hi,
                bold: t.bold.iter().map(|t| t.0).collect(),
                light: t.light.clone(),
            };
            let mut chart =
                builder.build_cartesian_2d(scale(xlo, xhi, &xt), scale(ylo, yhi, &yt))?;
            let lookup = |t: &Ticks, v: f64| -> String {
                t.bold
                    .iter()
                    .min_by(|a, b| (a.0 - v).abs().total_cmp(&(b.0 - v).abs()))
                    .map_or(String::new(), |t| t.1.clone())
            };
            let xf = |v: &f64| lookup(&xt, *v);
            let yf = |v: &f64| lookup(&yt, *v);
            chart
                .configure_mesh()
                .x_desc(if bottom { self.x.title.as_str() } else { "" })
                .y_desc(self.y.title.as_str())
                .x_label_formatter(&xf)
                .y_label_formatter(&yf)
                .label_style(tick_font.clone())
                .axis_desc_style(font(DESC_PX))
                .bold_line_style(BOLD_GRID)
                .light_line_style(LIGHT_GRID)
                .axis_style(SOFT_INK)
                .draw()?;
            let (px, py) = chart.plotting_area().get_pixel_range();
            let area = Rect {
                x0: px.start as f64,
                y0: py.start as f64,
                x1: px.end as f64,
                y1: py.end as f64,
            };
            drawn.areas.push(area);
            let mut lines: Vec<Rect> = Vec::new();
            for &m in &panel.marks {
                if let Some(x) = to_axis(m, self.x.log) {
                    let (top, bottom) = (
                        chart.backend_coord(&(x, yhi)),
                        chart.backend_coord(&(x, ylo)),
                    );
                    trace(
                        &mut lines,
                        (top.0 as f64, top.1 as f64),
                        (bottom.0 as f64, bottom.1 as f64),
                    );
                    chart.draw_series(DashedLineSeries::new(
                        [(x, ylo), (x, yhi)],
                        6,
                        4,
                        MARK.stroke_width(1),
                    ))?;
                }
            }
            let axis_point = |&(x, y): &(f64, f64)| -> Option<(f64, f64)> {
                Some((to_axis(x, self.x.log)?, to_axis(y, self.y.log)?))
            };
            for s in &panel.series {
                let style = rgb(s.colour).stroke_width(2);
                // Runs of drawable points.
                let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
                for p in &s.points {
                    match axis_point(p) {
                        Some(q) => runs.last_mut().into_iter().for_each(|r| r.push(q)),
                        None => runs.push(Vec::new()),
                    }
                }
                for run in runs.iter().filter(|r| r.len() >= 2) {
                    if s.line != Line::None {
                        let px: Vec<(f64, f64)> = run
                            .iter()
                            .map(|q| chart.backend_coord(q))
                            .map(|(x, y)| (x as f64, y as f64))
                            .collect();
                        for w in px.windows(2) {
                            trace(&mut lines, w[0], w[1]);
                        }
                    }
                    match s.line {
                        Line::None => {}
                        Line::Solid => {
                            chart.draw_series(LineSeries::new(run.iter().copied(), style))?;
                        }
                        Line::Dashed => {
                            chart.draw_series(DashedLineSeries::new(
                                run.iter().copied(),
                                9,
                                6,
                                style,
                            ))?;
                        }
                    }
                }
            }
            // Markers over every line, in pixels on the root.
            for s in &panel.series {
                for (i, p) in s.points.iter().enumerate() {
                    let Some(q) = axis_point(p) else { continue };
                    let (x, y) = chart.backend_coord(&q);
                    if let Some(m) = s.marker {
                        draw_marker(root, (x, y), RADIUS, m, s.colour)?;
                        drawn
                            .markers
                            .push(Rect::around(x as f64, y as f64, RADIUS as f64 + 1.0));
                    }
                    if let Some(text) = s.point_labels.get(i).filter(|t| !t.is_empty()) {
                        labels.push(PointLabel {
                            x: x as f64,
                            y: y as f64,
                            text: text.clone(),
                            colour: darker(s.colour),
                            key: format!(
                                "{}{} ({}, {})",
                                if s.label.is_empty() {
                                    String::new()
                                } else {
                                    format!("{}: ", s.label)
                                },
                                text,
                                format_value(p.0, self.x.unit),
                                format_value(p.1, self.y.unit)
                            ),
                        });
                    }
                }
            }
            // Point labels: the text where it fits, else a number.
            if !labels.is_empty() {
                let point_font = font(POINT_PX);
                let radius = RADIUS as f64 + 1.0;
                let mut wanted = Vec::new();
                for l in &labels {
                    let (tw, th) = root.estimate_text_size(&l.text, &point_font)?;
                    let fits = (tw as f64) <= 0.45 * (area.x1 - area.x0);
                    wanted.push(Wanted {
                        x: l.x,
                        y: l.y,
                        radius,
                        width: if fits { tw as f64 + 4.0 } else { f64::NAN },
                        height: th as f64 + 4.0,
                    });
                }
                let obstacles: Vec<Rect> = drawn.markers.iter().chain(&lines).copied().collect();
                let mut placed = place::place(area, &obstacles, &wanted);
                let missing: Vec<usize> =
                    (0..labels.len()).filter(|&i| placed[i].is_none()).collect();
                let mut texts: Vec<String> = labels.iter().map(|l| l.text.clone()).collect();
                let mut numbered = Vec::new();
                for (n, &i) in missing.iter().enumerate() {
                    let number = (drawn.key.len() + n + 1).to_string();
                    let (tw, th) = root.estimate_text_size(&number, &point_font)?;
                    numbered.push(Wanted {
                        width: tw as f64 + 4.0,
                        height: th as f64 + 4.0,
                        ..wanted[i]
                    });
                    texts[i] = number;
                }
                let obstacles: Vec<Rect> = obstacles
                    .iter()
                    .chain(placed.iter().flatten())
                    .copied()
                    .collect();
                let second = place::place(area, &obstacles, &numbered);
                for (k, &i) in missing.iter().enumerate() {
                    placed[i] = second[k];
                    drawn.key.push(format!(
                        "{}{}",
                        labels[i].key,
                        if second[k].is_none() {
                            " (no room to mark it)"
                        } else {
                            ""
                        }
                    ));
                }
                for (i, b) in placed.iter().enumerate() {
                    let Some(b) = b else { continue };
                    draw_leader(root, &wanted[i], b)?;
                    root.draw_text(
                        &texts[i],
                        &point_font
                            .color(&labels[i].colour)
                            .pos(Pos::new(HPos::Center, VPos::Center)),
                        (
                            ((b.x0 + b.x1) / 2.0).round() as i32,
                            ((b.y0 + b.y1) / 2.0).round() as i32,
                        ),
                    )?;
                    drawn.labels.push(*b);
                }
                labels.clear();
            }
        }
        drawn.legend = self.draw_legend(root, &legend_area, &entries, &drawn.key)?;
        Ok(drawn)
    }

    /// The legend (and the numbered points under it) in `area`; returns its box.
    fn draw_legend<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        area: &DrawingArea<DB, Shift>,
        entries: &[Entry],
        key: &[String],
    ) -> DrawResult<Rect, DB> {
        let (ax, ay) = area.get_base_pixel();
        let (aw, ah) = area.dim_in_pixel();
        let legend_font = font(LEGEND_PX).pos(Pos::new(HPos::Left, VPos::Center));
        let x0 = ax + 8;
        let mut y = ay + 30;
        let row = (LEGEND_PX * 1.7) as i32;
        for e in entries {
            let mid = y + row / 2;
            let style = rgb(e.colour).stroke_width(2);
            match e.line {
                Line::None => {}
                Line::Solid => {
                    root.draw(&PathElement::new(vec![(x0, mid), (x0 + 36, mid)], style))?;
                }
                Line::Dashed => {
                    for s in [0, 14, 28] {
                        root.draw(&PathElement::new(
                            vec![(x0 + s, mid), (x0 + s + 8, mid)],
                            style,
                        ))?;
                    }
                }
            }
            if let Some(m) = e.marker {
                draw_marker(root, (x0 + 18, mid), RADIUS, m, e.colour)?;
            }
            root.draw_text(&e.label, &legend_font, (x0 + 46, mid))?;
            y += row;
        }
        if !key.is_empty() {
            y += row / 2;
            let key_font = font(KEY_PX);
            let line_h = (KEY_PX * 1.35) as i32;
            root.draw_text("Numbered points:", &font(LEGEND_PX), (x0, y))?;
            y += row;
            let wrap_w = aw as i32 - 8 - 28;
            for (n, text) in key.iter().enumerate() {
                let lines = wrap(root, text, &key_font, wrap_w.max(40) as u32)?;
                if y + line_h * lines.len() as i32 > ay + ah as i32 - 4 {
                    root.draw_text("(more in report.md)", &key_font, (x0, y))?;
                    break;
                }
                root.draw_text(&(n + 1).to_string(), &key_font, (x0, y))?;
                for l in lines {
                    root.draw_text(&l, &key_font, (x0 + 24, y))?;
                    y += line_h;
                }
                y += line_h / 3;
            }
        }
        Ok(Rect {
            x0: ax as f64,
            y0: ay as f64,
            x1: ax as f64 + aw as f64,
            y1: ay as f64 + ah as f64,
        })
    }
}

/// Boxes along the segment `a`-`b` (pixels), so that labels keep off drawn lines.
fn trace(boxes: &mut Vec<Rect>, a: (f64, f64), b: (f64, f64)) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) / 3.0)
        .ceil()
        .clamp(1.0, 2000.0) as usize;
    for i in 0..=n {
        let t = i as f64 / n as f64;
        boxes.push(Rect::around(
            a.0 + t * (b.0 - a.0),
            a.1 + t * (b.1 - a.1),
            1.5,
        ));
    }
}

/// `text` broken at spaces into lines at most `width` pixels wide (a word wider than
/// that gets a line of its own).
fn wrap<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    text: &str,
    style: &TextStyle,
    width: u32,
) -> DrawResult<Vec<String>, DB> {
    let mut lines: Vec<String> = Vec::new();
    let mut cur = String::new();
    for word in text.split(' ').filter(|w| !w.is_empty()) {
        let candidate = if cur.is_empty() {
            word.to_string()
        } else {
            format!("{cur} {word}")
        };
        if cur.is_empty() || root.estimate_text_size(&candidate, style)?.0 <= width {
            cur = candidate;
        } else {
            lines.push(std::mem::replace(&mut cur, word.to_string()));
        }
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    Ok(lines)
}

/// The thin line from a marker's edge to its label, when the label sits away from it.
fn draw_leader<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    w: &Wanted,
    b: &Rect,
) -> DrawResult<(), DB> {
    if let Some(((ax, ay), (bx, by))) = place::leader(w, b) {
        root.draw(&PathElement::new(
            vec![
                (ax.round() as i32, ay.round() as i32),
                (bx.round() as i32, by.round() as i32),
            ],
            LEADER.stroke_width(1),
        ))?;
    }
    Ok(())
}

fn darker(c: [u8; 3]) -> RGBColor {
    let d = |v: u8| (v as u32 * 11 / 20) as u8;
    RGBColor(d(c[0]), d(c[1]), d(c[2]))
}

/// Draws `marker` of half-size `r` centred on `(x, y)` (pixels): filled with a darker
/// outline; the cross as two strokes.
fn draw_marker<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (x, y): (i32, i32),
    r: i32,
    marker: Marker,
    colour: [u8; 3],
) -> DrawResult<(), DB> {
    let fill = rgb(colour).filled();
    let edge = darker(colour).stroke_width(1);
    let outline = |pts: Vec<(i32, i32)>| {
        let mut closed = pts.clone();
        if let Some(&first) = pts.first() {
            closed.push(first);
        }
        (Polygon::new(pts, fill), PathElement::new(closed, edge))
    };
    match marker {
        Marker::Circle => {
            root.draw(&Circle::new((x, y), r, fill))?;
            root.draw(&Circle::new((x, y), r, edge))?;
        }
        Marker::Square => {
            let q = r - 1;
            let (p, l) = outline(vec![
                (x - q, y - q),
                (x + q, y - q),
                (x + q, y + q),
                (x - q, y + q),
            ]);
            root.draw(&p)?;
            root.draw(&l)?;
        }
        Marker::Triangle => {
            let (p, l) = outline(vec![(x, y - r), (x + r, y + r - 1), (x - r, y + r - 1)]);
            root.draw(&p)?;
            root.draw(&l)?;
        }
        Marker::Diamond => {
            let (p, l) = outline(vec![(x, y - r), (x + r, y), (x, y + r), (x - r, y)]);
            root.draw(&p)?;
            root.draw(&l)?;
        }
        Marker::Cross => {
            let style = rgb(colour).stroke_width(2);
            let q = r - 1;
            root.draw(&PathElement::new(
                vec![(x - q, y - q), (x + q, y + q)],
                style,
            ))?;
            root.draw(&PathElement::new(
                vec![(x - q, y + q), (x + q, y - q)],
                style,
            ))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A figure like a study's error-against-time plot: a dense cloud, a front with
    /// long labels, geometry joined with short ones.
    fn sample() -> Figure {
        let mut s: u64 = 7;
        let mut next = || {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let cloud = |n: usize, t: (f64, f64), e: (f64, f64), next: &mut dyn FnMut() -> f64| {
            (0..n)
                .map(|_| (t.0 + (t.1 - t.0) * next(), e.0 + (e.1 - e.0) * next()))
                .collect::<Vec<_>>()
        };
        let iso = cloud(12, (30.0, 48.0), (0.11, 0.16), &mut next);
        let basic = cloud(48, (35.0, 110.0), (0.06, 0.14), &mut next);
        let mut improved = cloud(48, (30.0, 60.0), (0.05, 0.12), &mut next);
        improved.extend([(31.0, 0.055), (33.0, 0.053), (34.0, 0.0525), (40.0, 0.052)]);
        let n = improved.len();
        let mut labels = vec![String::new(); n];
        for (i, l) in labels.iter_mut().enumerate().skip(n - 4) {
            *l = format!("resolution=32 lod_bias=-1 max_entries=32 gamma=0.6 step={i}");
        }
        let geometry = vec![(30.0, 0.25), (95.0, 0.125), (330.0, 0.058), (1300.0, 0.04)];
        let series = vec![
            Series::new(
                "Pareto front",
                [90, 90, 90],
                None,
                Line::Dashed,
                vec![(30.0, 0.25), (31.0, 0.055), (33.0, 0.053), (1300.0, 0.04)],
            ),
            Series::new(
                "isotropic",
                [0, 114, 178],
                Some(Marker::Circle),
                Line::None,
                iso,
            ),
            Series::new(
                "basic",
                [213, 94, 0],
                Some(Marker::Square),
                Line::None,
                basic,
            ),
            Series {
                point_labels: labels,
                ..Series::new(
                    "improved",
                    [0, 158, 115],
                    Some(Marker::Triangle),
                    Line::None,
                    improved,
                )
            },
            Series {
                point_labels: ["spp=1", "spp=4", "spp=16", "spp=64"]
                    .map(String::from)
                    .into(),
                ..Series::new(
                    "geometry",
                    [204, 121, 167],
                    Some(Marker::Diamond),
                    Line::Solid,
                    geometry,
                )
            },
        ];
        Figure {
            title: "Error against time per frame".into(),
            x: Axis::new("time per frame (ms)", true, Unit::Ms),
            y: Axis::new("RMSE over flake pixels", false, Unit::Plain),
            panels: vec![Panel {
                title: String::new(),
                series,
                marks: Vec::new(),
            }],
            columns: 1,
            width: 1280,
            height: 760,
            marks_label: String::new(),
        }
    }

    fn labels(t: &Ticks) -> Vec<&str> {
        t.bold.iter().map(|t| t.1.as_str()).collect()
    }

    #[test]
    fn the_same_figure_gives_the_same_bytes_and_labels_cover_nothing() {
        let f = sample();
        let (a, drawn) = f.png().unwrap();
        let (b, _) = f.png().unwrap();
        assert_eq!(a.dimensions(), (1280, 760));
        assert_eq!(a.as_raw(), b.as_raw());
        assert_eq!(f.svg().unwrap(), f.svg().unwrap());
        if let Ok(dir) = std::env::var("SNOWFALL_PLOT_DIR") {
            f.write(Path::new(&dir), "sample").unwrap();
        }
        // Every label placed inside a plot area, over no marker and no other label.
        assert!(!drawn.labels.is_empty());
        for (i, l) in drawn.labels.iter().enumerate() {
            assert!(drawn.areas.iter().any(|a| a.contains(l)), "{l:?}");
            for m in &drawn.markers {
                assert!(!m.overlaps(l), "label {l:?} covers marker {m:?}");
            }
            for o in &drawn.labels[i + 1..] {
                assert!(!o.overlaps(l), "{l:?} overlaps {o:?}");
            }
        }
        // The legend is beside the data, not over it.
        for a in &drawn.areas {
            assert!(!a.overlaps(&drawn.legend));
        }
        // The four long labels of the front's cluster cannot all sit beside their
        // markers: the ones that do not are numbered and listed.
        assert!(
            drawn
                .key
                .iter()
                .all(|k| k.starts_with("improved: resolution=32")),
            "{:?}",
            drawn.key
        );
    }

    #[test]
    fn the_svg_is_whole_and_names_its_axes() {
        let svg = sample().svg().unwrap();
        assert!(svg.trim_start().starts_with("<svg"), "{}", &svg[..80]);
        assert!(svg.trim_end().ends_with("</svg>"));
        for text in [
            "time per frame (ms)",
            "RMSE over flake pixels",
            "geometry",
            "spp=16",
        ] {
            assert!(svg.contains(text), "no {text}");
        }
    }

    #[test]
    fn awkward_inputs_do_not_panic() {
        let nasty = vec![
            (f64::NAN, 1.0),
            (f64::INFINITY, 2.0),
            (1.0, f64::NEG_INFINITY),
            (-1.0, -2.0),
            (0.0, 0.0),
            (1e300, -1e300),
            (f64::MAX, f64::MIN),
            (5e-324, 1e-320),
        ];
        let cases: Vec<Vec<(f64, f64)>> = vec![
            vec![],
            vec![(2.0, 2.0)],
            vec![(4.0, 4.0); 50],
            nasty.clone(),
            (0..5000)
                .map(|i| (1.0 + i as f64, (i as f64 * 0.37).sin().abs() * 1e3 + 1e-3))
                .collect(),
            vec![(1.0, 1.0), (1.0 + 1e-15, 1.0 + 1e-13)],
        ];
        for pts in cases {
            for (w, h) in [(1280, 760), (0, 0)] {
                for (xl, yl, unit) in [
                    (false, false, Unit::Plain),
                    (true, true, Unit::Bytes),
                    (true, false, Unit::Ms),
                ] {
                    let series = Series {
                        point_labels: vec!["p".into(); 3],
                        ..Series::new(
                            "s",
                            [1, 2, 3],
                            Some(Marker::Cross),
                            Line::Solid,
                            pts.clone(),
                        )
                    };
                    let f = Figure {
                        title: "t".into(),
                        x: Axis::new("x", xl, unit),
                        y: Axis::new("y", yl, Unit::Plain),
                        panels: vec![
                            Panel {
                                title: "a".into(),
                                series: vec![series.clone()],
                                marks: nasty.iter().map(|p| p.0).collect(),
                            };
                            2
                        ],
                        columns: 0,
                        width: w,
                        height: h,
                        marks_label: "m".into(),
                    };
                    let (img, _) = f.png().unwrap();
                    assert_eq!(img.dimensions(), f.size());
                    assert!(f.svg().unwrap().contains("</svg>"));
                }
            }
        }
        // No panel at all.
        let mut f = sample();
        f.panels.clear();
        f.png().unwrap();
    }

    #[test]
    fn ticks_are_in_readable_units() {
        // Bytes on a log axis: powers of two in B, KiB, MiB.
        let t = byte_ticks(30_000f64.log10(), 5e6f64.log10(), 4);
        assert_eq!(labels(&t), ["64 KiB", "256 KiB", "1 MiB", "4 MiB"]);
        let t = byte_ticks(100f64.log10(), 3000f64.log10(), 8);
        assert_eq!(labels(&t), ["128 B", "256 B", "512 B", "1 KiB", "2 KiB"]);
        // Milliseconds over two decades: decades with 2 and 5 between.
        let t = log_ticks(25f64.log10(), 1400f64.log10(), 8, Unit::Ms);
        assert_eq!(labels(&t), ["50", "100", "200", "500", "1000"]);
        let t = log_ticks(1e-3f64.log10(), 1e5f64.log10(), 12, Unit::Plain);
        assert_eq!(labels(&t)[..3], ["0.001", "0.01", "0.1"]);
        assert_eq!(labels(&t).last(), Some(&"1e5"));
        // Linear: one number of decimals for every label.
        let t = linear_ticks(-0.07, 1.13, 12, Unit::Plain);
        assert_eq!(
            labels(&t),
            ["0.0", "0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9", "1.0", "1.1"]
        );
        let t = linear_ticks(0.0, 5.0, 3, Unit::Plain);
        assert_eq!(labels(&t), ["0", "2", "4"]);
        let t = linear_ticks(0.0, 3e6, 3, Unit::Bytes);
        assert_eq!(labels(&t), ["0 MiB", "1 MiB", "2 MiB"]);
        assert_eq!(format_value(1536.0, Unit::Bytes), "1.5 KiB");
        assert_eq!(format_value(31.25, Unit::Ms), "31.2 ms");
    }
}
