//! Raster plots and image composition for the study, with no font or plotting library:
//! scatter and line plots on linear or log axes ([`Plot`]), a false-colour difference map
//! ([`heat_map`]), labelled image grids ([`side_by_side`]), the film as an sRGB image
//! ([`film_image`]) and PNG output ([`write_png`]). Text uses the crate's own bitmap font
//! ([`font`]) at integer scales.
//!
//! Everything is integer or plain `f64` arithmetic in a fixed order, so the same input
//! gives the same pixels (and the same PNG bytes). Points that cannot be placed (NaN,
//! infinite, or not positive on a log axis) are skipped; nothing here panics on data.

use std::path::Path;

use glam::Vec3;
use image::{Rgb, RgbImage};

use crate::error::{Error, Result};

/// The bitmap font (its own file beside this one, so `study/mod.rs` only names `plot`).
#[path = "font.rs"]
pub mod font;

use font::{ADVANCE, GLYPH_H};

/// The shape drawn at each point of a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    Circle,
    Square,
    Triangle,
    Cross,
    Diamond,
}

impl Marker {
    /// Every marker, in an order that keeps neighbours easy to tell apart.
    pub const ALL: [Marker; 5] = [
        Marker::Circle,
        Marker::Square,
        Marker::Triangle,
        Marker::Diamond,
        Marker::Cross,
    ];
}

/// Colours that stay distinct for most colour-blind readers (Okabe and Ito), darkest
/// first; yellow is last because it is faint on white.
pub const PALETTE: [[u8; 3]; 8] = [
    [0, 114, 178],
    [213, 94, 0],
    [0, 158, 115],
    [204, 121, 167],
    [230, 159, 0],
    [86, 180, 233],
    [0, 0, 0],
    [240, 228, 66],
];

/// One set of points with its legend entry.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub colour: [u8; 3],
    pub marker: Marker,
    /// Join the points with a line, in the given order (broken at points that cannot be
    /// placed).
    pub line: bool,
    pub points: Vec<(f64, f64)>,
    /// Empty, or one per point, drawn small beside it (extra labels are ignored).
    pub point_labels: Vec<String>,
}

impl Series {
    /// A series without point labels.
    pub fn new(
        label: impl Into<String>,
        colour: [u8; 3],
        marker: Marker,
        line: bool,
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

/// A scatter/line plot. The axis ranges cover every point that can be placed (with a
/// 5% margin; a range of one value is widened), ticks fall at 1-2-5 values on linear
/// axes and at decades (with 2 and 5 between when there is room) on log axes.
#[derive(Debug, Clone)]
pub struct Plot {
    pub title: String,
    pub x_label: String,
    /// Drawn horizontally above the top-left corner of the plot area.
    pub y_label: String,
    pub x_log: bool,
    pub y_log: bool,
    pub width: u32,
    pub height: u32,
    pub series: Vec<Series>,
    /// A polyline drawn dashed, listed as "Pareto front" in the legend.
    pub front: Option<Vec<(f64, f64)>>,
}

const WHITE: [u8; 3] = [255, 255, 255];
const INK: [u8; 3] = [25, 25, 25];
const GRID: [u8; 3] = [226, 226, 226];
const FRONT_COLOUR: [u8; 3] = [70, 70, 70];
const POINT_LABEL: [u8; 3] = [80, 80, 80];
const LEGEND_BORDER: [u8; 3] = [150, 150, 150];

// ---------------------------------------------------------------------------------------
// Text

/// Width in pixels of `text` drawn at `scale` (0 counts as 1): glyph cells with one blank
/// column between them and none after the last.
pub fn text_width(text: &str, scale: u32) -> u32 {
    let n = text.chars().count() as u32;
    if n == 0 {
        0
    } else {
        n.saturating_mul(ADVANCE)
            .saturating_sub(1)
            .saturating_mul(scale.max(1))
    }
}

/// Height in pixels of a line of text at `scale` (0 counts as 1), descenders included.
pub fn text_height(scale: u32) -> u32 {
    GLYPH_H * scale.max(1)
}

/// Draws `text` with its top-left corner at (`x`, `y`), each font pixel a
/// `scale` x `scale` square (0 counts as 1). Pixels outside the image are dropped.
/// Characters outside printable ASCII draw as `?`.
pub fn draw_text(img: &mut RgbImage, x: i32, y: i32, text: &str, colour: [u8; 3], scale: u32) {
    let clip = Rect::of(img);
    draw_text_in(img, clip, x, y, text, colour, scale);
}

fn draw_text_in(
    img: &mut RgbImage,
    clip: Rect,
    x: i32,
    y: i32,
    text: &str,
    colour: [u8; 3],
    scale: u32,
) {
    let clip = clip.intersect(Rect::of(img));
    // i64, so text placed far off the image cannot overflow.
    let s = scale.max(1) as i64;
    let (cx0, cy0, cx1, cy1) = (
        clip.x0 as i64,
        clip.y0 as i64,
        clip.x1 as i64,
        clip.y1 as i64,
    );
    let y = y as i64;
    if y >= cy1 || y + GLYPH_H as i64 * s <= cy0 {
        return;
    }
    let mut gx = x as i64;
    for c in text.chars() {
        if gx >= cx1 {
            break;
        }
        if gx + font::GLYPH_W as i64 * s > cx0 {
            for row in 0..GLYPH_H {
                for col in 0..font::GLYPH_W {
                    if font::pixel(c, col, row) {
                        let px = (gx + col as i64 * s).clamp(cx0, cx1);
                        let py = (y + row as i64 * s).clamp(cy0, cy1);
                        let px1 = (gx + (col as i64 + 1) * s).clamp(cx0, cx1);
                        let py1 = (y + (row as i64 + 1) * s).clamp(cy0, cy1);
                        fill(
                            img, clip, px as i32, py as i32, px1 as i32, py1 as i32, colour,
                        );
                    }
                }
            }
        }
        gx += ADVANCE as i64 * s;
    }
}

// ---------------------------------------------------------------------------------------
// Pixels

/// A half-open pixel rectangle `[x0, x1) x [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl Rect {
    fn of(img: &RgbImage) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: img.width().min(i32::MAX as u32) as i32,
            y1: img.height().min(i32::MAX as u32) as i32,
        }
    }

    fn intersect(self, o: Rect) -> Rect {
        Rect {
            x0: self.x0.max(o.x0),
            y0: self.y0.max(o.y0),
            x1: self.x1.min(o.x1),
            y1: self.y1.min(o.y1),
        }
    }

    fn contains(&self, x: i32, y: i32) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }

    fn contains_f(&self, x: f64, y: f64) -> bool {
        x >= self.x0 as f64 && x < self.x1 as f64 && y >= self.y0 as f64 && y < self.y1 as f64
    }
}

/// Fills `[x0, x1) x [y0, y1)` within `clip` (and the image).
fn fill(img: &mut RgbImage, clip: Rect, x0: i32, y0: i32, x1: i32, y1: i32, c: [u8; 3]) {
    let r = clip.intersect(Rect::of(img));
    let (xa, xb) = (x0.max(r.x0), x1.min(r.x1));
    let (ya, yb) = (y0.max(r.y0), y1.min(r.y1));
    for y in ya..yb {
        for x in xa..xb {
            img.put_pixel(x as u32, y as u32, Rgb(c));
        }
    }
}

fn put(img: &mut RgbImage, clip: Rect, x: i32, y: i32, c: [u8; 3]) {
    if clip.contains(x, y) && Rect::of(img).contains(x, y) {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

/// A `th` x `th` square centred on (`x`, `y`).
fn stamp(img: &mut RgbImage, clip: Rect, x: i32, y: i32, th: u32, c: [u8; 3]) {
    let th = th.max(1) as i32;
    let lo = -(th - 1) / 2;
    fill(img, clip, x + lo, y + lo, x + lo + th, y + lo + th, c);
}

/// Draws the segment `a`-`b` (pixel centres at integer coordinates) `th` pixels thick,
/// clipped to `clip`. With `dash = Some((on, off))` only the parts whose distance from the
/// polyline's start (`dist0` at `a`) falls in an "on" stretch are drawn. Returns the
/// segment's length, for the next segment's `dist0`.
#[allow(clippy::too_many_arguments)]
fn segment(
    img: &mut RgbImage,
    clip: Rect,
    a: (f64, f64),
    b: (f64, f64),
    c: [u8; 3],
    th: u32,
    dash: Option<(f64, f64)>,
    dist0: f64,
) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = dx.hypot(dy);
    if !len.is_finite() {
        return 0.0;
    }
    // Liang-Barsky against the clip rectangle grown by the thickness.
    let m = th as f64;
    let (xmin, ymin) = (clip.x0 as f64 - m, clip.y0 as f64 - m);
    let (xmax, ymax) = (clip.x1 as f64 - 1.0 + m, clip.y1 as f64 - 1.0 + m);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - xmin),
        (dx, xmax - a.0),
        (-dy, a.1 - ymin),
        (dy, ymax - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return len;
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
        return len;
    }
    let (sx, sy) = (a.0 + t0 * dx, a.1 + t0 * dy);
    let (ex, ey) = (a.0 + t1 * dx, a.1 + t1 * dy);
    let steps = (ex - sx).abs().max((ey - sy).abs()).ceil().max(1.0) as i64;
    for i in 0..=steps {
        let f = i as f64 / steps as f64;
        if let Some((on, off)) = dash {
            let d = dist0 + len * (t0 + f * (t1 - t0));
            if d.rem_euclid(on + off) >= on {
                continue;
            }
        }
        let x = (sx + f * (ex - sx)).round() as i32;
        let y = (sy + f * (ey - sy)).round() as i32;
        stamp(img, clip, x, y, th, c);
    }
    len
}

/// Draws a polyline through `pts`, broken at `None`.
fn polyline(
    img: &mut RgbImage,
    clip: Rect,
    pts: &[Option<(f64, f64)>],
    c: [u8; 3],
    th: u32,
    dash: Option<(f64, f64)>,
) {
    let mut dist = 0.0;
    for w in pts.windows(2) {
        match (w[0], w[1]) {
            (Some(a), Some(b)) => dist += segment(img, clip, a, b, c, th, dash, dist),
            _ => dist = 0.0,
        }
    }
}

fn darker(c: [u8; 3]) -> [u8; 3] {
    c.map(|v| (v as u32 * 11 / 20) as u8)
}

/// Draws `marker` of radius `r` centred on (`cx`, `cy`): filled shapes with a darker
/// outline, the cross as two diagonal strokes `th` wide.
#[allow(clippy::too_many_arguments)]
fn draw_marker(
    img: &mut RgbImage,
    clip: Rect,
    cx: i32,
    cy: i32,
    r: i32,
    marker: Marker,
    c: [u8; 3],
    th: i32,
) {
    let inside = |dx: i32, dy: i32| -> bool {
        match marker {
            Marker::Circle => dx * dx + dy * dy <= r * r + r,
            Marker::Square => dx.abs() < r && dy.abs() < r,
            Marker::Diamond => dx.abs() + dy.abs() <= r + 1,
            Marker::Triangle => dy >= -r && dy < r && 2 * dx.abs() <= dy + r,
            Marker::Cross => {
                dx.abs() <= r
                    && dy.abs() <= r
                    && ((dx - dy).abs() < th.max(1) || (dx + dy).abs() < th.max(1))
            }
        }
    };
    let outline = darker(c);
    for dy in -r - 1..=r + 1 {
        for dx in -r - 1..=r + 1 {
            if !inside(dx, dy) {
                continue;
            }
            let edge = marker != Marker::Cross
                && (!inside(dx - 1, dy)
                    || !inside(dx + 1, dy)
                    || !inside(dx, dy - 1)
                    || !inside(dx, dy + 1));
            put(img, clip, cx + dx, cy + dy, if edge { outline } else { c });
        }
    }
}

// ---------------------------------------------------------------------------------------
// Numbers

/// `v` like C's `%g` with `sig` significant digits: fixed or exponent form, whichever
/// is shorter by C's rule, trailing zeros removed ("0.05", "1e-05" is written "1e-5").
pub fn format_g(v: f64, sig: usize) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !v.is_finite() {
        return format!("{v}");
    }
    let sig = sig.clamp(1, 17);
    let e_form = format!("{:.*e}", sig - 1, v);
    let (mantissa, exp) = e_form.split_once('e').unwrap_or((&e_form, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    if exp < -4 || exp >= sig as i32 {
        format!("{}e{}", trim_zeros(mantissa), exp)
    } else {
        let decimals = (sig as i32 - 1 - exp).max(0) as usize;
        trim_zeros(&format!("{v:.decimals$}")).to_string()
    }
}

fn trim_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

/// The 1-2-5 sequence: `MANTISSAS[k] * 10^e`.
const MANTISSAS: [f64; 3] = [1.0, 2.0, 5.0];

#[derive(Debug, Clone, Copy)]
struct Step {
    k: usize,
    e: i32,
}

impl Step {
    fn value(self) -> f64 {
        MANTISSAS[self.k] * 10f64.powi(self.e)
    }

    /// The smallest 1-2-5 step at least `raw`.
    fn at_least(raw: f64) -> Step {
        let e = raw.log10().floor() as i32;
        for k in 0..3 {
            let s = Step { k, e };
            if s.value() >= raw * (1.0 - 1e-9) {
                return s;
            }
        }
        Step { k: 0, e: e + 1 }
    }

    fn next(self) -> Step {
        if self.k == 2 {
            Step {
                k: 0,
                e: self.e + 1,
            }
        } else {
            Step {
                k: self.k + 1,
                e: self.e,
            }
        }
    }

    /// `i * step` with the power of ten applied last, so 3 * 0.1 is 0.3.
    fn times(self, i: i64) -> f64 {
        let m = i as f64 * MANTISSAS[self.k];
        if self.e >= 0 {
            m * 10f64.powi(self.e)
        } else {
            m / 10f64.powi(-self.e)
        }
    }
}

/// Labels for the values `i * step`, all with the same number of decimals (or, for very
/// large or small values, exponent form with the same mantissa digits).
fn linear_label(v: f64, step: Step, max_abs: f64) -> String {
    if v.abs() < step.value() * 1e-6 {
        return "0".into();
    }
    if !(1e-4..1e7).contains(&max_abs) {
        let ex = max_abs.log10().floor() as i32;
        let digits = (ex - step.e).clamp(0, 15) as usize;
        let s = format!("{v:.digits$e}");
        match s.split_once('e') {
            Some((m, e)) => format!("{}e{}", trim_zeros(m), e),
            None => s,
        }
    } else {
        let decimals = (-step.e).max(0) as usize;
        format!("{v:.decimals$}")
    }
}

/// A log-axis label for `m * 10^k` (m one digit): plain from 0.01 to 10000, else `me k`.
fn log_label(m: u32, k: i32) -> String {
    if (0..=4).contains(&k) {
        format!("{}{}", m, "0".repeat(k as usize))
    } else if (-2..0).contains(&k) {
        format!("0.{}{}", "0".repeat((-k - 1) as usize), m)
    } else {
        format!("{m}e{k}")
    }
}

// ---------------------------------------------------------------------------------------
// Axes

/// One axis: the range `[lo, hi]` in axis space (log10 of the value on a log axis) and
/// the pixel coordinates `lo` and `hi` map to.
#[derive(Debug, Clone, Copy)]
struct Axis {
    log: bool,
    lo: f64,
    hi: f64,
    p_lo: f64,
    p_hi: f64,
}

/// Values beyond this are drawn at it, so ranges stay finite.
const HUGE: f64 = 1e300;

impl Axis {
    /// The value in axis space, or None if it cannot be placed.
    fn space(log: bool, v: f64) -> Option<f64> {
        if !v.is_finite() {
            None
        } else if log {
            (v > 0.0).then(|| v.log10())
        } else {
            Some(v.clamp(-HUGE, HUGE))
        }
    }

    fn px(&self, t: f64) -> f64 {
        self.p_lo + (t - self.lo) / (self.hi - self.lo) * (self.p_hi - self.p_lo)
    }

    fn map(&self, v: f64) -> Option<f64> {
        Axis::space(self.log, v).map(|t| self.px(t))
    }
}

/// The axis-space range covering `values`, with a 5% margin; a single value (or none)
/// gets a range around it.
fn axis_range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for t in values {
        lo = lo.min(t);
        hi = hi.max(t);
    }
    if lo > hi {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    let mid = lo + span / 2.0;
    let degenerate = if log {
        span < 1e-6
    } else {
        span <= lo.abs().max(hi.abs()) * 1e-9
    };
    if degenerate {
        let pad = if log {
            0.5
        } else if mid.abs() < 1e-300 {
            1.0
        } else {
            mid.abs() * 0.1
        };
        return (mid - pad, mid + pad);
    }
    (lo - span * 0.05, hi + span * 0.05)
}

#[derive(Debug, Clone)]
struct Tick {
    /// Position in axis space.
    t: f64,
    label: Option<String>,
    grid: bool,
}

/// Ticks at multiples of a 1-2-5 step over `[lo, hi]` (value space), the smallest step
/// at which labels are at least `need(labels)` pixels apart when the axis is `len` pixels.
fn linear_ticks(
    lo: f64,
    hi: f64,
    len: f64,
    min_px: f64,
    need: &dyn Fn(&[&str]) -> f64,
) -> Vec<Tick> {
    let span = hi - lo;
    if !(span > 0.0 && span.is_finite() && len >= 1.0) {
        return Vec::new();
    }
    let mut step = Step::at_least(span * min_px / len);
    let mut best = Vec::new();
    for _ in 0..40 {
        let sv = step.value();
        if !(sv > 0.0 && sv.is_finite()) {
            break;
        }
        let (i0, i1) = ((lo / sv).ceil(), (hi / sv).floor());
        let few = i1 - i0 < 1000.0;
        if !few {
            step = step.next();
            continue;
        }
        let (i0, i1) = (i0 as i64, i1 as i64);
        let max_abs = (i0 as f64 * sv).abs().max((i1 as f64 * sv).abs());
        let ticks: Vec<Tick> = (i0..=i1)
            .map(|i| {
                let v = step.times(i);
                Tick {
                    t: v,
                    label: Some(linear_label(v, step, max_abs)),
                    grid: true,
                }
            })
            .collect();
        let labels: Vec<&str> = ticks.iter().filter_map(|t| t.label.as_deref()).collect();
        let spacing = sv / span * len;
        let fits = spacing >= need(&labels);
        best = ticks;
        if fits {
            break;
        }
        step = step.next();
    }
    best
}

/// Ticks for a log axis over `[lo, hi]` (log10 space): labelled decades (every one, or
/// every 2nd, 3rd, 5th, ... when crowded), 2 and 5 between decades when there is room
/// (labelled when there is room for that too), and plain 1-2-5 ticks when the range holds
/// fewer than three labelled ticks that way (and that gives more).
fn log_ticks(lo: f64, hi: f64, len: f64, need: &dyn Fn(&[&str]) -> f64) -> Vec<Tick> {
    let span = hi - lo;
    if !(span > 0.0 && span.is_finite() && len >= 1.0) {
        return Vec::new();
    }
    let ppd = len / span;
    let eps = 1e-9;
    let (k0, k1) = ((lo - eps).ceil() as i32, (hi + eps).floor() as i32);
    const EVERY: [i32; 13] = [1, 2, 3, 5, 10, 20, 25, 50, 100, 200, 250, 500, 1000];
    let mut every = *EVERY.last().unwrap();
    for &e in &EVERY {
        let labels: Vec<String> = (k0..=k1)
            .filter(|k| k.rem_euclid(e) == 0)
            .map(|k| log_label(1, k))
            .collect();
        let refs: Vec<&str> = labels.iter().map(|s| s.as_str()).collect();
        if ppd * e as f64 >= need(&refs) {
            every = e;
            break;
        }
    }
    let mut ticks = Vec::new();
    for k in k0..=k1 {
        let labelled = k.rem_euclid(every) == 0;
        if labelled || ppd >= 3.0 {
            ticks.push(Tick {
                t: k as f64,
                label: labelled.then(|| log_label(1, k)),
                grid: labelled || ppd >= 12.0,
            });
        }
    }
    let gap = 2f64.log10(); // the smallest gap among 1, 2, 5, 10
    if every == 1 && ppd * gap >= 4.0 {
        let mut minors = Vec::new();
        for k in (lo.floor() as i32)..=(hi.floor() as i32) {
            for m in [2u32, 5] {
                let t = k as f64 + (m as f64).log10();
                if t >= lo - eps && t <= hi + eps {
                    minors.push((t, log_label(m, k)));
                }
            }
        }
        let all: Vec<&str> = ticks
            .iter()
            .filter_map(|t| t.label.as_deref())
            .chain(minors.iter().map(|(_, l)| l.as_str()))
            .collect();
        let label_minors = ppd * gap >= need(&all);
        for (t, l) in minors {
            ticks.push(Tick {
                t,
                label: label_minors.then_some(l),
                grid: label_minors,
            });
        }
    }
    ticks.sort_by(|a, b| a.t.total_cmp(&b.t));
    let labelled = ticks.iter().filter(|t| t.label.is_some()).count();
    if labelled >= 3 {
        return ticks;
    }
    // Less than a decade or so: 1-2-5 ticks in value space. Labels crowd most at the top
    // end, so size the steps for the pixel density there.
    let (vlo, vhi) = (10f64.powf(lo), 10f64.powf(hi));
    if !(vhi > vlo && vhi.is_finite()) {
        return ticks;
    }
    let dense = len * (vhi - vlo) / (span * std::f64::consts::LN_10 * vhi);
    let plain: Vec<Tick> = linear_ticks(vlo, vhi, dense, 1.0, need)
        .into_iter()
        .filter(|t| t.t > 0.0)
        .map(|t| Tick {
            t: t.t.log10(),
            ..t
        })
        .collect();
    if plain.len() > labelled {
        plain
    } else {
        ticks
    }
}

// ---------------------------------------------------------------------------------------
// Plot layout

/// Where everything goes in a rendered plot.
struct Layout {
    /// Text scale for tick labels, axis labels and the legend.
    ts: u32,
    title_scale: u32,
    pad: i32,
    tick_len: i32,
    x: Axis,
    y: Axis,
    /// The plot area, frame included.
    area: Rect,
    x_ticks: Vec<Tick>,
    y_ticks: Vec<Tick>,
    title_y: i32,
    y_label_y: i32,
    x_label_y: i32,
}

impl Plot {
    fn all_points(&self) -> impl Iterator<Item = &(f64, f64)> {
        self.series
            .iter()
            .flat_map(|s| s.points.iter())
            .chain(self.front.iter().flatten())
    }

    /// Both coordinates in axis space, if the point can be placed.
    fn place(&self, p: (f64, f64)) -> Option<(f64, f64)> {
        Some((Axis::space(self.x_log, p.0)?, Axis::space(self.y_log, p.1)?))
    }

    fn layout(&self) -> Option<Layout> {
        let (w, h) = (self.width as i32, self.height as i32);
        if self.width > 1 << 15 || self.height > 1 << 15 {
            return None;
        }
        let ts: u32 = if self.width.min(self.height) >= 450 {
            2
        } else {
            1
        };
        let s = ts as i32;
        let th = text_height(ts) as i32;
        let cw = (ADVANCE * ts) as i32;
        let pad = 4 * s;
        let tick_len = 3 * s;
        let mut title_scale = ts;
        if text_width(&self.title, title_scale) as i32 > w - 2 * pad {
            title_scale = 1;
        }
        let title_y = pad;
        let mut top = pad;
        if !self.title.is_empty() {
            top += text_height(title_scale) as i32 + pad;
        }
        let y_label_y = top;
        if !self.y_label.is_empty() {
            top += th + pad;
        }
        let py0 = top + th / 2;
        let mut bottom = h - pad;
        if !self.x_label.is_empty() {
            bottom -= th;
        }
        let x_label_y = bottom;
        if !self.x_label.is_empty() {
            bottom -= pad;
        }
        let py1 = bottom - th - pad / 2 - tick_len - 1;

        let placed: Vec<(f64, f64)> = self.all_points().filter_map(|&p| self.place(p)).collect();
        let (xlo, xhi) = axis_range(placed.iter().map(|p| p.0), self.x_log);
        let (ylo, yhi) = axis_range(placed.iter().map(|p| p.1), self.y_log);

        let y_len = (py1 - py0) as f64;
        let y_need = |_: &[&str]| th as f64 * 1.8;
        let y_ticks = if self.y_log {
            log_ticks(ylo, yhi, y_len, &y_need)
        } else {
            linear_ticks(ylo, yhi, y_len, 3.5 * th as f64, &y_need)
        };
        let label_w = y_ticks
            .iter()
            .filter_map(|t| t.label.as_deref())
            .map(|l| text_width(l, ts) as i32)
            .max()
            .unwrap_or(0);
        let px0 = pad + label_w + pad / 2 + tick_len;
        let px1 = w - 1 - pad - 2 * cw;
        if px1 - px0 < 8 || py1 - py0 < 8 {
            return None;
        }
        let x_len = (px1 - px0) as f64;
        let x_need = |labels: &[&str]| {
            labels
                .iter()
                .map(|l| text_width(l, ts) as f64)
                .fold(0.0, f64::max)
                + 2.0 * cw as f64
        };
        let x_ticks = if self.x_log {
            log_ticks(xlo, xhi, x_len, &x_need)
        } else {
            linear_ticks(xlo, xhi, x_len, 10.0 * cw as f64, &x_need)
        };
        Some(Layout {
            ts,
            title_scale,
            pad,
            tick_len,
            x: Axis {
                log: self.x_log,
                lo: xlo,
                hi: xhi,
                p_lo: px0 as f64,
                p_hi: px1 as f64,
            },
            y: Axis {
                log: self.y_log,
                lo: ylo,
                hi: yhi,
                p_lo: py1 as f64,
                p_hi: py0 as f64,
            },
            area: Rect {
                x0: px0,
                y0: py0,
                x1: px1 + 1,
                y1: py1 + 1,
            },
            x_ticks,
            y_ticks,
            title_y,
            y_label_y,
            x_label_y,
        })
    }

    /// Where the data point (`x`, `y`) lands in the rendered image (pixel centres at
    /// integer coordinates; markers are drawn at the rounded position), or None if it
    /// cannot be placed or the image is too small for a plot area.
    pub fn pixel_of(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let l = self.layout()?;
        Some((l.x.map(x)?, l.y.map(y)?))
    }

    /// Draws the plot.
    pub fn render(&self) -> RgbImage {
        let mut img = RgbImage::from_pixel(self.width, self.height, Rgb(WHITE));
        let full = Rect::of(&img);
        let Some(l) = self.layout() else {
            draw_text_in(&mut img, full, 2, 2, &self.title, INK, 1);
            return img;
        };
        let ts = l.ts;
        let s = ts as i32;
        let area = l.area;
        let (px0, py0, px1, py1) = (area.x0, area.y0, area.x1 - 1, area.y1 - 1);

        // Grid.
        for t in l.x_ticks.iter().filter(|t| t.grid) {
            let x = l.x.px(t.t).round() as i32;
            fill(&mut img, area, x, py0, x + 1, py1 + 1, GRID);
        }
        for t in l.y_ticks.iter().filter(|t| t.grid) {
            let y = l.y.px(t.t).round() as i32;
            fill(&mut img, area, px0, y, px1 + 1, y + 1, GRID);
        }

        let map = |p: &(f64, f64)| Some((l.x.map(p.0)?, l.y.map(p.1)?));
        let mapped: Vec<Vec<Option<(f64, f64)>>> = self
            .series
            .iter()
            .map(|s| s.points.iter().map(map).collect())
            .collect();
        let front: Option<Vec<Option<(f64, f64)>>> =
            self.front.as_ref().map(|f| f.iter().map(map).collect());

        // Every series' line, the front over them (its gaps show the line beneath), then
        // every marker, then point labels.
        for (series, pts) in self.series.iter().zip(&mapped) {
            if series.line {
                polyline(&mut img, area, pts, series.colour, ts, None);
            }
        }
        let dash = Some((7.0 * s as f64, 4.0 * s as f64));
        if let Some(f) = &front {
            polyline(&mut img, area, f, FRONT_COLOUR, ts + 1, dash);
        }
        let r = 3 * s + 1;
        for (series, pts) in self.series.iter().zip(&mapped) {
            for p in pts.iter().flatten() {
                let (x, y) = (p.0.round() as i32, p.1.round() as i32);
                draw_marker(&mut img, area, x, y, r, series.marker, series.colour, s);
            }
        }
        let small = 1;
        for (series, pts) in self.series.iter().zip(&mapped) {
            for (p, label) in pts.iter().zip(&series.point_labels) {
                let Some(p) = p else { continue };
                if label.is_empty() {
                    continue;
                }
                let (x, y) = (p.0.round() as i32, p.1.round() as i32);
                let w = text_width(label, small) as i32;
                let mut lx = x + r + 2;
                if lx + w > px1 {
                    lx = x - r - 2 - w;
                }
                let ly = y - text_height(small) as i32 / 2;
                draw_text_in(&mut img, area, lx, ly, label, POINT_LABEL, small);
            }
        }

        // Frame, ticks, tick labels.
        fill(&mut img, full, px0, py0, px1 + 1, py0 + 1, INK);
        fill(&mut img, full, px0, py1, px1 + 1, py1 + 1, INK);
        fill(&mut img, full, px0, py0, px0 + 1, py1 + 1, INK);
        fill(&mut img, full, px1, py0, px1 + 1, py1 + 1, INK);
        let th = text_height(ts) as i32;
        let cap_mid = (7 * s) / 2;
        let w = self.width as i32;
        for t in &l.x_ticks {
            let x = l.x.px(t.t).round() as i32;
            if x < px0 || x > px1 {
                continue;
            }
            let len = if t.label.is_some() {
                l.tick_len
            } else {
                l.tick_len / 2 + 1
            };
            fill(&mut img, full, x, py1 + 1, x + 1, py1 + 1 + len, INK);
            if let Some(label) = &t.label {
                let lw = text_width(label, ts) as i32;
                let lx = (x - lw / 2).clamp(0, (w - lw).max(0));
                let ly = py1 + 1 + l.tick_len + l.pad / 2;
                draw_text_in(&mut img, full, lx, ly, label, INK, ts);
            }
        }
        for t in &l.y_ticks {
            let y = l.y.px(t.t).round() as i32;
            if y < py0 || y > py1 {
                continue;
            }
            let len = if t.label.is_some() {
                l.tick_len
            } else {
                l.tick_len / 2 + 1
            };
            fill(&mut img, full, px0 - len, y, px0, y + 1, INK);
            if let Some(label) = &t.label {
                let lw = text_width(label, ts) as i32;
                let lx = px0 - l.tick_len - l.pad / 2 - lw;
                draw_text_in(&mut img, full, lx, y - cap_mid, label, INK, ts);
            }
        }

        // Title and axis labels.
        let tw = text_width(&self.title, l.title_scale) as i32;
        draw_text_in(
            &mut img,
            full,
            ((w - tw) / 2).max(0),
            l.title_y,
            &self.title,
            INK,
            l.title_scale,
        );
        draw_text_in(&mut img, full, l.pad, l.y_label_y, &self.y_label, INK, ts);
        let xw = text_width(&self.x_label, ts) as i32;
        let xl = ((px0 + px1) / 2 - xw / 2).clamp(0, (w - xw).max(0));
        draw_text_in(&mut img, full, xl, l.x_label_y, &self.x_label, INK, ts);

        self.draw_legend(&mut img, &l, &mapped, front.as_deref(), th, r);
        img
    }

    fn draw_legend(
        &self,
        img: &mut RgbImage,
        l: &Layout,
        mapped: &[Vec<Option<(f64, f64)>>],
        front: Option<&[Option<(f64, f64)>]>,
        th: i32,
        r: i32,
    ) {
        // (label, series index or None for the front)
        let mut entries: Vec<(&str, Option<usize>)> = self
            .series
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.label.is_empty())
            .map(|(i, s)| (s.label.as_str(), Some(i)))
            .collect();
        if self.front.is_some() {
            entries.push(("Pareto front", None));
        }
        if entries.is_empty() {
            return;
        }
        let ts = l.ts;
        let s = ts as i32;
        let pad = l.pad;
        let row_h = th.max(2 * r + 1) + 2 * s;
        let sample_w = 6 * (ADVANCE * ts) as i32;
        let label_w = entries
            .iter()
            .map(|(t, _)| text_width(t, ts) as i32)
            .max()
            .unwrap_or(0);
        let bw = pad + sample_w + pad + label_w + pad;
        let bh = pad + entries.len() as i32 * row_h + pad;
        let a = l.area;
        let m = 2 * pad;
        let corners = [
            (a.x1 - m - bw, a.y0 + m),
            (a.x0 + m, a.y0 + m),
            (a.x1 - m - bw, a.y1 - m - bh),
            (a.x0 + m, a.y1 - m - bh),
        ];
        // The corner covering the fewest points and line pixels.
        let covered = |bx: i32, by: i32| -> usize {
            let b = Rect {
                x0: bx - r,
                y0: by - r,
                x1: bx + bw + r,
                y1: by + bh + r,
            };
            mapped
                .iter()
                .flatten()
                .chain(front.into_iter().flatten())
                .flatten()
                .filter(|p| b.contains_f(p.0, p.1))
                .count()
        };
        let mut best = corners[0];
        let mut best_n = usize::MAX;
        for c in corners {
            let n = covered(c.0, c.1);
            if n < best_n {
                best_n = n;
                best = c;
            }
        }
        let (bx, by) = best;
        fill(img, a, bx, by, bx + bw, by + bh, WHITE);
        fill(img, a, bx, by, bx + bw, by + 1, LEGEND_BORDER);
        fill(img, a, bx, by + bh - 1, bx + bw, by + bh, LEGEND_BORDER);
        fill(img, a, bx, by, bx + 1, by + bh, LEGEND_BORDER);
        fill(img, a, bx + bw - 1, by, bx + bw, by + bh, LEGEND_BORDER);
        let clip = a.intersect(Rect {
            x0: bx + 1,
            y0: by + 1,
            x1: bx + bw - 1,
            y1: by + bh - 1,
        });
        for (i, (label, which)) in entries.iter().enumerate() {
            let cy = by + pad + i as i32 * row_h + row_h / 2;
            let (sx0, sx1) = (bx + pad, bx + pad + sample_w - 1);
            let a_pt = (sx0 as f64, cy as f64);
            let b_pt = (sx1 as f64, cy as f64);
            match which {
                Some(k) => {
                    let series = &self.series[*k];
                    if series.line {
                        segment(img, clip, a_pt, b_pt, series.colour, ts, None, 0.0);
                    }
                    let mx = (sx0 + sx1) / 2;
                    draw_marker(img, clip, mx, cy, r, series.marker, series.colour, s);
                }
                None => {
                    let dash = Some((7.0 * s as f64, 4.0 * s as f64));
                    segment(img, clip, a_pt, b_pt, FRONT_COLOUR, ts + 1, dash, 0.0);
                }
            }
            let tx = bx + pad + sample_w + pad;
            draw_text_in(img, clip, tx, cy - (7 * s) / 2, label, INK, ts);
        }
    }
}

// ---------------------------------------------------------------------------------------
// Images

/// Writes `img` as a PNG at `path`, atomically (see [`crate::film::write_atomically`]).
pub fn write_png(img: &RgbImage, path: &Path) -> Result<()> {
    let bytes = crate::film::encode_png(img.as_raw(), img.width(), img.height())
        .map_err(|e| Error::io(path, &std::io::Error::other(e)))?;
    crate::film::write_atomically(path, &bytes)
}

/// The 8-bit sRGB image of a linear film after `exposure`, encoded exactly as
/// [`crate::film::Film::to_srgb8`] does. Pixels missing from `pixels` are black.
pub fn film_image(pixels: &[Vec3], width: u32, height: u32, exposure: f32) -> RgbImage {
    let mut img = RgbImage::new(width, height);
    for (i, out) in img.pixels_mut().enumerate() {
        let p = pixels.get(i).copied().unwrap_or(Vec3::ZERO);
        out.0 = p.to_array().map(|c| {
            let v = crate::film::srgb_encode((c * exposure).clamp(0.0, 1.0));
            (v * 255.0 + 0.5) as u8
        });
    }
    img
}

/// Stops of the heat-map ramp: black, through purple, red, orange and yellow, to white,
/// with luminance rising all the way (close to matplotlib's "inferno", ending in white).
const RAMP: [[u8; 3]; 11] = [
    [0, 0, 0],
    [24, 11, 58],
    [66, 10, 104],
    [106, 23, 110],
    [147, 38, 103],
    [188, 55, 84],
    [221, 81, 58],
    [243, 120, 25],
    [252, 165, 10],
    [246, 215, 70],
    [255, 255, 255],
];

/// The heat-map colour for `t` in `[0, 1]` (values outside clamp; NaN is treated as 1).
pub fn ramp(t: f32) -> [u8; 3] {
    let t = if t.is_nan() { 1.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (RAMP.len() - 1) as f32;
    let i = (x.floor() as usize).min(RAMP.len() - 2);
    let f = x - i as f32;
    let (a, b) = (RAMP[i], RAMP[i + 1]);
    [0, 1, 2].map(|c| (a[c] as f32 + (b[c] as f32 - a[c] as f32) * f).round() as u8)
}

/// Rec. 709 luminance of linear RGB.
fn luminance(v: Vec3) -> f32 {
    0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z
}

/// False-colour map of |test - reference| per pixel (luminance of the absolute
/// difference of linear radiance), black = 0, through a perceptual ramp ([`ramp`]) to
/// white at `max` (values above saturate; NaN differences show white). The map is the
/// top-left `width` x `height` pixels; a colour bar labelled "0", max/2 and max (in `%g`
/// form) is to its right, on white. A `max` that is not positive and finite is replaced
/// by the largest difference (1 if there is none). Missing pixels count as black.
pub fn heat_map(reference: &[Vec3], test: &[Vec3], width: u32, height: u32, max: f32) -> RgbImage {
    let n = width as usize * height as usize;
    let diff: Vec<f32> = (0..n)
        .map(|i| {
            let r = reference.get(i).copied().unwrap_or(Vec3::ZERO);
            let t = test.get(i).copied().unwrap_or(Vec3::ZERO);
            luminance((t - r).abs())
        })
        .collect();
    let max = if max > 0.0 && max.is_finite() {
        max
    } else {
        let m = diff
            .iter()
            .copied()
            .filter(|d| d.is_finite())
            .fold(0.0f32, f32::max);
        if m > 0.0 {
            m
        } else {
            1.0
        }
    };

    let ts: u32 = if height >= 300 { 2 } else { 1 };
    let s = ts as i32;
    let th = text_height(ts) as i32;
    let gap = 6 * s;
    let bar_w = 10 * s;
    let labels = [
        format_g(max as f64, 3),
        format_g(max as f64 / 2.0, 3),
        "0".to_string(),
    ];
    let label_w = labels
        .iter()
        .map(|l| text_width(l, ts) as i32)
        .max()
        .unwrap_or(0);
    let out_w = width as i32 + gap + bar_w + 3 * s + label_w + 4 * s;
    let out_h = (height as i32).max(4 * th);
    let mut img = RgbImage::from_pixel(out_w as u32, out_h as u32, Rgb(WHITE));
    for (i, out) in diff.iter().enumerate() {
        let (x, y) = ((i % width as usize) as u32, (i / width as usize) as u32);
        let c = if *out == 0.0 {
            [0, 0, 0]
        } else {
            ramp(out / max)
        };
        img.put_pixel(x, y, Rgb(c));
    }

    // The bar: max at the top, 0 at the bottom, framed so white shows on white.
    let full = Rect::of(&img);
    let bx = width as i32 + gap;
    let (by0, by1) = (th / 2, out_h - 1 - th / 2);
    let bar_h = (by1 - by0).max(1);
    for y in by0..=by1 {
        let t = (by1 - y) as f32 / bar_h as f32;
        fill(&mut img, full, bx, y, bx + bar_w, y + 1, ramp(t));
    }
    let frame = [128, 128, 128];
    fill(&mut img, full, bx - 1, by0 - 1, bx + bar_w + 1, by0, frame);
    fill(
        &mut img,
        full,
        bx - 1,
        by1 + 1,
        bx + bar_w + 1,
        by1 + 2,
        frame,
    );
    fill(&mut img, full, bx - 1, by0 - 1, bx, by1 + 2, frame);
    fill(
        &mut img,
        full,
        bx + bar_w,
        by0 - 1,
        bx + bar_w + 1,
        by1 + 2,
        frame,
    );
    let lx = bx + bar_w + 3 * s;
    let cap_mid = (7 * s) / 2;
    for (label, y) in labels.iter().zip([by0, (by0 + by1) / 2, by1]) {
        draw_text_in(&mut img, full, lx, y - cap_mid, label, INK, ts);
    }
    img
}

/// The label band above each tile of a [`side_by_side`] grid whose cells are
/// `cell_width` wide: (text scale, band height).
fn label_band(cell_width: u32) -> (u32, u32) {
    let s = if cell_width >= 160 { 2 } else { 1 };
    (s, 12 * s)
}

/// Tiles labelled images in a grid of `columns` (fewer if there are fewer tiles; 0
/// counts as 1), each scaled up by the integer `zoom` (0 counts as 1) with
/// nearest-neighbour sampling and its label centred in a band above it. Every cell is
/// the size of the largest zoomed tile (smaller tiles are centred at its top); the image
/// is `columns * cell_width` by `rows * (band + cell_height)`, on white. No tiles give
/// an empty image.
pub fn side_by_side(tiles: &[(String, RgbImage)], columns: u32, zoom: u32) -> RgbImage {
    if tiles.is_empty() {
        return RgbImage::new(0, 0);
    }
    let zoom = zoom.max(1);
    let n = tiles.len() as u32;
    let cols = columns.clamp(1, n);
    let rows = n.div_ceil(cols);
    let cell_w = tiles.iter().map(|(_, t)| t.width()).max().unwrap_or(0) * zoom;
    let cell_h = tiles.iter().map(|(_, t)| t.height()).max().unwrap_or(0) * zoom;
    let (scale, band) = label_band(cell_w);
    let mut img = RgbImage::from_pixel(cols * cell_w, rows * (band + cell_h), Rgb(WHITE));
    for (i, (label, tile)) in tiles.iter().enumerate() {
        let (col, row) = (i as u32 % cols, i as u32 / cols);
        let (x0, y0) = (col * cell_w, row * (band + cell_h));
        let cell = Rect {
            x0: x0 as i32,
            y0: y0 as i32,
            x1: (x0 + cell_w) as i32,
            y1: (y0 + band + cell_h) as i32,
        };
        let mut s = scale;
        if s > 1 && text_width(label, s) + 4 > cell_w {
            s = 1;
        }
        let lw = text_width(label, s) as i32;
        let lx = (cell.x0 + (cell_w as i32 - lw) / 2).max(cell.x0 + 2);
        let ly = cell.y0 + (band as i32 - text_height(s) as i32) / 2;
        draw_text_in(&mut img, cell, lx, ly, label, INK, s);
        let tx = x0 + (cell_w - tile.width() * zoom) / 2;
        let ty = y0 + band;
        for y in 0..tile.height() * zoom {
            for x in 0..tile.width() * zoom {
                let p = *tile.get_pixel(x / zoom, y / zoom);
                img.put_pixel(tx + x, ty + y, p);
            }
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_plot() -> Plot {
        let mut a = Series::new(
            "textured",
            PALETTE[0],
            Marker::Circle,
            true,
            vec![(0.01, 3e-2), (0.05, 1e-2), (0.3, 2e-3), (2.0, 4e-4)],
        );
        a.point_labels = vec!["L0".into(), "L1".into(), "L2".into(), "L3".into()];
        let b = Series::new(
            "geometry",
            PALETTE[1],
            Marker::Square,
            false,
            vec![(0.02, 5e-2), (0.4, 1e-3), (8.0, 1e-4)],
        );
        Plot {
            title: "Error against time".into(),
            x_label: "seconds per frame".into(),
            y_label: "RMSE".into(),
            x_log: true,
            y_log: true,
            width: 900,
            height: 600,
            series: vec![a, b],
            front: Some(vec![(0.01, 3e-2), (0.05, 1e-2), (0.4, 1e-3), (8.0, 1e-4)]),
        }
    }

    fn count(img: &RgbImage, c: [u8; 3]) -> usize {
        img.pixels().filter(|p| p.0 == c).count()
    }

    #[test]
    fn render_is_deterministic() {
        let p = sample_plot();
        let (a, b) = (p.render(), p.render());
        assert_eq!(a.dimensions(), (900, 600));
        assert_eq!(a.as_raw(), b.as_raw());
        let dir = std::env::temp_dir().join(format!("snowfall-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (f1, f2) = (dir.join("a.png"), dir.join("b.png"));
        write_png(&a, &f1).unwrap();
        write_png(&b, &f2).unwrap();
        assert_eq!(std::fs::read(&f1).unwrap(), std::fs::read(&f2).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn one_point_lands_where_the_axes_map_it() {
        for (x_log, y_log) in [(false, false), (true, true), (false, true)] {
            for marker in Marker::ALL {
                let colour = [200, 30, 60];
                let plot = Plot {
                    title: "one".into(),
                    x_label: "x".into(),
                    y_label: "y".into(),
                    x_log,
                    y_log,
                    width: 400,
                    height: 300,
                    series: vec![Series::new("", colour, marker, false, vec![(3.0, 7.0)])],
                    front: None,
                };
                let img = plot.render();
                let (x, y) = plot.pixel_of(3.0, 7.0).unwrap();
                let (x, y) = (x.round() as u32, y.round() as u32);
                // A degenerate range is centred on the point.
                let l = plot.layout().unwrap();
                assert!(((l.area.x0 + l.area.x1 - 1) / 2 - x as i32).abs() <= 1);
                assert!(((l.area.y0 + l.area.y1 - 1) / 2 - y as i32).abs() <= 1);
                assert_eq!(img.get_pixel(x, y).0, colour, "{marker:?} {x_log} {y_log}");
                // And nowhere far from it.
                for (px, py, p) in img.enumerate_pixels() {
                    if p.0 == colour {
                        assert!(px.abs_diff(x) <= 8 && py.abs_diff(y) <= 8);
                    }
                }
            }
        }
    }

    #[test]
    fn two_points_on_log_axes_map_to_the_frame_margins() {
        let colour = [10, 200, 10];
        let plot = Plot {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            x_log: true,
            y_log: true,
            width: 600,
            height: 400,
            series: vec![Series::new(
                "s",
                colour,
                Marker::Square,
                false,
                vec![(1.0, 10.0), (1000.0, 0.1), (-5.0, 1.0), (f64::NAN, 1.0)],
            )],
            front: None,
        };
        let l = plot.layout().unwrap();
        // Three decades on x with a 5% margin each side: 1 is 0.05/1.1 of the way along.
        let (x, _) = plot.pixel_of(1.0, 10.0).unwrap();
        let want = l.area.x0 as f64 + (l.area.x1 - 1 - l.area.x0) as f64 * 0.15 / 3.3;
        assert!((x - want).abs() < 1e-6, "{x} {want}");
        let img = plot.render();
        for (px, py) in [(1.0, 10.0), (1000.0, 0.1)] {
            let (x, y) = plot.pixel_of(px, py).unwrap();
            assert_eq!(img.get_pixel(x.round() as u32, y.round() as u32).0, colour);
        }
        assert!(plot.pixel_of(-5.0, 1.0).is_none());
        assert!(plot.pixel_of(f64::NAN, 1.0).is_none());
    }

    #[test]
    fn awkward_inputs_do_not_panic_and_keep_the_size() {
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
        let many: Vec<(f64, f64)> = (0..10_000)
            .map(|i| {
                let t = i as f64;
                (1.0 + t, (t * 0.37).sin().abs() * 1e3 + 1e-3)
            })
            .collect();
        type Case = (Vec<Series>, Option<Vec<(f64, f64)>>);
        let cases: Vec<Case> = vec![
            (vec![], None),
            (
                vec![Series::new(
                    "empty",
                    PALETTE[0],
                    Marker::Circle,
                    true,
                    vec![],
                )],
                Some(vec![]),
            ),
            (
                vec![Series::new(
                    "one",
                    PALETTE[1],
                    Marker::Cross,
                    true,
                    vec![(2.0, 2.0)],
                )],
                None,
            ),
            (
                vec![Series::new(
                    "same",
                    PALETTE[2],
                    Marker::Diamond,
                    true,
                    vec![(4.0, 4.0); 50],
                )],
                Some(vec![(4.0, 4.0)]),
            ),
            (
                vec![Series::new(
                    "nasty",
                    PALETTE[3],
                    Marker::Triangle,
                    true,
                    nasty.clone(),
                )],
                Some(nasty.clone()),
            ),
            (
                vec![Series {
                    point_labels: vec!["p".into(); 3],
                    ..Series::new("many", PALETTE[4], Marker::Square, true, many.clone())
                }],
                Some(many.iter().step_by(100).copied().collect()),
            ),
            (
                vec![Series::new(
                    "close",
                    PALETTE[5],
                    Marker::Circle,
                    true,
                    vec![(1.0, 1.0), (1.0 + 1e-15, 1.0 + 1e-13)],
                )],
                None,
            ),
            (
                vec![Series::new(
                    "narrow",
                    PALETTE[0],
                    Marker::Circle,
                    true,
                    vec![(2.0, 3.0), (8.0, 3.5)],
                )],
                None,
            ),
        ];
        for (series, front) in cases {
            for (w, h) in [(900, 600), (320, 200), (40, 30), (1, 1), (0, 0)] {
                for (x_log, y_log) in [(false, false), (true, true), (true, false)] {
                    let plot = Plot {
                        title: "A title that is rather long for a small image".into(),
                        x_label: "x".into(),
                        y_label: "y".into(),
                        x_log,
                        y_log,
                        width: w,
                        height: h,
                        series: series.clone(),
                        front: front.clone(),
                    };
                    assert_eq!(plot.render().dimensions(), (w, h));
                }
            }
        }
    }

    #[test]
    fn ticks_fall_on_nice_values() {
        let need = |_: &[&str]| 30.0;
        let t = linear_ticks(-0.07, 1.13, 500.0, 30.0, &need);
        let labels: Vec<_> = t.iter().filter_map(|t| t.label.clone()).collect();
        assert_eq!(
            labels,
            ["0", "0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9", "1.0", "1.1"]
        );
        let t = linear_ticks(0.0, 4.0e7, 500.0, 100.0, &need);
        let labels: Vec<_> = t.iter().filter_map(|t| t.label.clone()).collect();
        assert_eq!(labels, ["0", "1e7", "2e7", "3e7", "4e7"]);
        // Four decades over 600 px: decades and 2, 5 labelled.
        let t = log_ticks(-3.0, 1.0, 600.0, &need);
        let labels: Vec<_> = t.iter().filter_map(|t| t.label.clone()).collect();
        assert_eq!(labels[..5], ["1e-3", "2e-3", "5e-3", "0.01", "0.02"]);
        assert_eq!(labels.last().unwrap(), "10");
        // Forty decades: every fifth labelled.
        let t = log_ticks(-20.0, 20.0, 400.0, &|_: &[&str]| 40.0);
        let labels: Vec<_> = t.iter().filter_map(|t| t.label.clone()).collect();
        assert_eq!(labels.len(), 9, "{labels:?}");
        // Less than a decade: plain values.
        let t = log_ticks(2f64.log10(), 8f64.log10(), 400.0, &need);
        let labels: Vec<_> = t.iter().filter_map(|t| t.label.clone()).collect();
        assert!(
            labels.len() >= 3 && labels.contains(&"4".to_string()),
            "{labels:?}"
        );
    }

    #[test]
    fn format_g_matches_c() {
        assert_eq!(format_g(0.0, 6), "0");
        assert_eq!(format_g(0.05, 6), "0.05");
        assert_eq!(format_g(0.025, 6), "0.025");
        assert_eq!(format_g(1e-5, 6), "1e-5");
        assert_eq!(format_g(123456.0, 6), "123456");
        assert_eq!(format_g(1234567.0, 6), "1.23457e6");
        assert_eq!(format_g(0.1 + 0.2, 6), "0.3");
        assert_eq!(format_g(9.9999999, 3), "10");
    }

    #[test]
    fn heat_map_of_identical_inputs_is_zero_colour() {
        let (w, h) = (37u32, 23u32);
        let px: Vec<Vec3> = (0..w * h)
            .map(|i| Vec3::new(i as f32 * 0.01, 0.5, (i % 7) as f32))
            .collect();
        let img = heat_map(&px, &px, w, h, 0.1);
        assert!(img.width() > w && img.height() >= h);
        for y in 0..h {
            for x in 0..w {
                assert_eq!(img.get_pixel(x, y).0, [0, 0, 0]);
            }
        }
        // Something is drawn in the bar and its labels.
        assert!(count(&img, INK) > 0);
        assert!(count(&img, [255, 255, 255]) > 0);
    }

    #[test]
    fn heat_map_saturates_and_scales() {
        let (w, h) = (4u32, 1u32);
        let r = vec![Vec3::ZERO; 4];
        let t = vec![
            Vec3::splat(0.0),
            Vec3::splat(0.05),
            Vec3::splat(0.1),
            Vec3::splat(5.0),
        ];
        let img = heat_map(&r, &t, w, h, 0.1);
        assert_eq!(img.get_pixel(0, 0).0, [0, 0, 0]);
        assert_eq!(
            img.get_pixel(1, 0).0,
            ramp(luminance(Vec3::splat(0.05)) / 0.1)
        );
        assert_eq!(img.get_pixel(2, 0).0, [255, 255, 255]);
        assert_eq!(img.get_pixel(3, 0).0, [255, 255, 255]);
        // Bad max and missing pixels do not panic.
        let img = heat_map(&r, &t[..1], 8, 8, f32::NAN);
        assert_eq!(img.get_pixel(7, 7).0, [0, 0, 0]);
        let _ = heat_map(&[], &[], 0, 0, 0.0);
        // The ramp's luminance rises.
        let lum = |c: [u8; 3]| 2126 * c[0] as u32 + 7152 * c[1] as u32 + 722 * c[2] as u32;
        for i in 0..100 {
            assert!(lum(ramp(i as f32 / 100.0)) <= lum(ramp((i + 1) as f32 / 100.0)));
        }
    }

    #[test]
    fn side_by_side_size_and_placement() {
        let tile = |c: u8, w: u32, h: u32| RgbImage::from_pixel(w, h, Rgb([c, 0, 0]));
        let tiles: Vec<(String, RgbImage)> = (0..5)
            .map(|i| (format!("tile {i}"), tile(10 + i as u8, 20, 12)))
            .collect();
        for (cols, zoom) in [(3, 4), (2, 1), (5, 9), (1, 2)] {
            let img = side_by_side(&tiles, cols, zoom);
            let rows = 5u32.div_ceil(cols);
            let (_, band) = label_band(20 * zoom);
            assert_eq!(
                img.dimensions(),
                (cols * 20 * zoom, rows * (12 * zoom + band))
            );
            // Tile 4's zoomed pixels fill its cell under the band.
            let (col, row) = (4 % cols, 4 / cols);
            let (x0, y0) = (col * 20 * zoom, row * (12 * zoom + band) + band);
            for (x, y) in [(0, 0), (20 * zoom - 1, 12 * zoom - 1)] {
                assert_eq!(img.get_pixel(x0 + x, y0 + y).0, [14, 0, 0]);
            }
            // Labels are drawn in the band.
            assert!(count(&img, INK) > 0);
        }
        assert_eq!(
            side_by_side(&tiles, 9, 0).dimensions(),
            (100, 12 + label_band(20).1)
        );
        assert_eq!(side_by_side(&[], 3, 2).dimensions(), (0, 0));
    }

    #[test]
    fn film_image_matches_film_encoding() {
        let mut film = crate::film::Film::new(5, 3);
        for (i, p) in film.pixels.iter_mut().enumerate() {
            *p = Vec3::new(i as f32 * 0.07, 0.3, 2.0 - i as f32 * 0.1);
        }
        let img = film_image(&film.pixels, 5, 3, 1.7);
        assert_eq!(img.as_raw(), &film.to_srgb8(1.7));
    }

    #[test]
    fn text_width_matches_ink() {
        for text in [
            "H",
            "Hello, World!",
            "1e-3 0.01 10",
            "|_|",
            "MWM",
            "a\u{e9}b",
        ] {
            for scale in [1, 2, 3] {
                let w = text_width(text, scale);
                let mut img = RgbImage::from_pixel(w + 20, 40, Rgb(WHITE));
                draw_text(&mut img, 10, 5, text, INK, scale);
                let xs: Vec<u32> = img
                    .enumerate_pixels()
                    .filter(|(_, _, p)| p.0 == INK)
                    .map(|(x, _, _)| x)
                    .collect();
                let (lo, hi) = (*xs.iter().min().unwrap(), *xs.iter().max().unwrap());
                assert!(lo >= 10 && hi < 10 + w, "{text:?} at {scale}");
                // Exactly: from the first glyph's leftmost ink to the last one's rightmost.
                let ink_cols = |c: char| {
                    let cols: Vec<u32> = (0..font::GLYPH_W)
                        .filter(|&x| (0..GLYPH_H).any(|y| font::pixel(c, x, y)))
                        .collect();
                    (cols[0], *cols.last().unwrap())
                };
                let first = ink_cols(text.chars().next().unwrap()).0;
                let last = ink_cols(text.chars().last().unwrap()).1;
                assert_eq!(lo, 10 + first * scale, "{text:?} at {scale}");
                assert_eq!(
                    hi + 1,
                    10 + w - (font::GLYPH_W - 1 - last) * scale,
                    "{text:?}"
                );
            }
        }
        assert_eq!(text_width("", 2), 0);
        assert_eq!(text_width("ab", 0), text_width("ab", 1));
        // Text off the image is clipped, not a panic.
        let mut img = RgbImage::new(4, 4);
        draw_text(&mut img, -100, -3, "clipped", INK, 3);
        draw_text(&mut img, i32::MAX - 5, i32::MIN, "x", INK, 1000);
    }
}
