//! A study's outputs: `points.csv` (read back to resume), the plots, the comparison
//! image, `lod.csv`, `gamma.csv` and `report.md`.

use std::fmt::Write;
use std::path::Path;

use super::chart::{Axis, Figure, Line, Marker, Panel, Series, Unit};
use super::plot;
use super::{PointResult, ReferenceKey, ReferenceRecord, StudyOutcome};
use crate::config::study::{Applies, ErrorMeasure, Point, StudyDesc, AXES, SCENE_AXES};
use crate::config::{method_name, Method, Renderer, SceneDesc, METHODS};
use crate::error::Result;
use crate::film::{write_atomically, Film};
use crate::metrics::ImageMetrics;
use glam::Vec3;

/// The CSV columns before the axes and after them.
const HEAD: &[&str] = &["key", "label", "renderer", "method"];
const TAIL: &[&str] = &[
    "spp",
    "build_ms",
    "bytes",
    "prepare_ms",
    "render_ms",
    "frame_ms",
    "rmse",
    "psnr",
    "rmse_flake",
    "psnr_flake",
    "rmse_flake_2x2",
    "rmse_flake_4x4",
    "rmse_flake_8x8",
    "bias",
    "light_ratio",
    "flake_pixels",
    "rmse_flake_near",
    "rmse_flake_mid",
    "rmse_flake_far",
];
const FLICKER: &[&str] = &["flicker", "flicker_ratio"];
const FRONT: &[&str] = &["front_time", "front_bytes"];

fn header(with_flicker: bool) -> Vec<String> {
    let mut h: Vec<String> = HEAD.iter().map(|s| s.to_string()).collect();
    h.extend(
        AXES.iter()
            .filter(|a| a.name != "method")
            .map(|a| a.name.to_string()),
    );
    h.extend(TAIL.iter().map(|s| s.to_string()));
    if with_flicker {
        h.extend(FLICKER.iter().map(|s| s.to_string()));
    }
    h.extend(FRONT.iter().map(|s| s.to_string()));
    h
}

/// The value of every axis but the method for one point, as the CSV writes it: the
/// point's scene value, or `-` where the axis does not apply to the point.
pub fn axis_values(_study: &StudyDesc, point: &Point, desc: &SceneDesc) -> Vec<String> {
    let t = &desc.texture;
    let geometry = point.geometry_spp.is_some();
    let join = |v: &[u32]| {
        v.iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join("/")
    };
    AXES.iter()
        .filter(|a| a.name != "method")
        .map(|a| {
            let applies = match a.applies {
                Applies::Both => true,
                Applies::Volume => !geometry,
                Applies::Basic => !geometry && t.method == Method::Basic,
                Applies::Improved => !geometry && t.method == Method::Improved,
            };
            if !applies {
                return "-".to_string();
            }
            match a.name {
                "resolution" => t.resolution.to_string(),
                "lod_bias" => t.lod_bias.to_string(),
                "level" => t.level.map_or("auto".into(), |l| l.to_string()),
                "lod_blend" => t.lod_blend.to_string(),
                "calibration" => crate::config::CALIBRATIONS
                    .iter()
                    .find(|c| c.1 == t.calibration)
                    .map_or("-", |c| c.0)
                    .to_string(),
                "orientations" => join(&t.orientations),
                "interpolation" => format!("{:?}", t.interpolation).to_lowercase(),
                "merge_angle_deg" => t.merge_angle_deg.to_string(),
                "max_entries" => join(&t.reduction.max_entries),
                "kept_fraction" => t.reduction.kept_fraction.to_string(),
                "gamma" => desc.shading.gamma.to_string(),
                "step" => t.step.to_string(),
                "shadows" => desc.light.shadows.to_string(),
                "splat" => desc.render.splat.to_string(),
                "min_transmittance" => desc.render.min_transmittance.to_string(),
                "shutter" => desc.camera.shutter.to_string(),
                "aperture_f" => desc.camera.aperture_f.to_string(),
                "max_blur_samples" => desc.render.max_blur_samples.to_string(),
                "blur_threshold" => desc.render.blur_threshold.to_string(),
                "blur_sample_factor" => desc.render.blur_sample_factor.to_string(),
                "blur_analytic" => desc.render.blur_analytic.to_string(),
                "far_medium" => desc.render.far_medium.to_string(),
                "far_medium_flakes" => desc.render.far_medium_flakes.to_string(),
                _ => "-".to_string(),
            }
        })
        .collect()
}

/// Indices of the points on the lower-left front of `(x, y)` (no other point has
/// both smaller or equal x and y with one strictly smaller), by increasing x.
pub fn pareto(points: &[(f64, f64)]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].0.is_finite() && points[i].1.is_finite())
        .collect();
    order.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
    });
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for i in order {
        if points[i].1 < best {
            best = points[i].1;
            front.push(i);
        }
    }
    front
}

pub(super) fn g(v: f64) -> String {
    if !v.is_finite() {
        // No value (no flake pixel, or a pixel that is not finite): an empty field.
        String::new()
    } else if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e-3 && v.abs() < 1e6 {
        let s = format!("{v:.6}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{v:.6e}")
    }
}

/// Writes `points.csv` (front columns recomputed from `results`).
pub fn write_csv(path: &Path, results: &[PointResult], with_flicker: bool) -> Result<()> {
    let time: Vec<(f64, f64)> = results
        .iter()
        .map(|r| (r.frame_ms(), r.metrics.rmse_flake))
        .collect();
    let bytes: Vec<(f64, f64)> = results
        .iter()
        .map(|r| (r.bytes, r.metrics.rmse_flake))
        .collect();
    let (ft, fb) = (pareto(&time), pareto(&bytes));
    let mut out = header(with_flicker).join(",") + "\n";
    for (i, r) in results.iter().enumerate() {
        let m = &r.metrics;
        let mut row: Vec<String> = vec![
            r.key.clone(),
            format!("\"{}\"", r.label),
            renderer_name(r.renderer).into(),
            if r.renderer == Renderer::Geometry {
                "-".into()
            } else {
                method_name(r.method).into()
            },
        ];
        row.extend(r.axes.iter().cloned());
        row.extend(
            [
                r.spp as f64,
                r.build_ms,
                r.bytes,
                r.prepare_ms,
                r.render_ms,
                r.frame_ms(),
                m.rmse,
                m.psnr,
                m.rmse_flake,
                m.psnr_flake,
                m.rmse_flake_box[0],
                m.rmse_flake_box[1],
                m.rmse_flake_box[2],
                m.bias,
                m.light_ratio,
                m.flake_pixels as f64,
            ]
            .map(g),
        );
        row.extend(m.rmse_bucket.map(|b| b.map_or("-".to_string(), g)));
        if with_flicker {
            let (f, fr) = r.flicker.unwrap_or((0.0, 1.0));
            row.push(g(f));
            row.push(g(fr));
        }
        row.push(ft.contains(&i).to_string());
        row.push(fb.contains(&i).to_string());
        out += &row.join(",");
        out += "\n";
    }
    write_atomically(path, out.as_bytes())
}

fn renderer_name(r: Renderer) -> &'static str {
    match r {
        Renderer::Volume => "volume",
        Renderer::Geometry => "geometry",
    }
}

/// Splits one CSV line (quoted fields may hold commas).
fn split_csv(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            c => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// The rows of a previous run's `points.csv`, or none if it is missing or was written
/// with other columns.
pub fn read_csv(path: &Path) -> Vec<PointResult> {
    let Ok(text) = crate::files::read_text_capped(path, crate::files::MAX_RESULT_BYTES) else {
        return Vec::new();
    };
    let mut lines = text.lines();
    let Some(head) = lines.next() else {
        return Vec::new();
    };
    let names = split_csv(head);
    let with_flicker = names.iter().any(|n| n == "flicker");
    if names != header(with_flicker) {
        return Vec::new();
    }
    let col = |n: &str| names.iter().position(|x| x == n).unwrap_or(0);
    let mut out = Vec::new();
    for line in lines {
        let f = split_csv(line);
        if f.len() != names.len() {
            continue;
        }
        let num = |n: &str| f[col(n)].parse::<f64>().unwrap_or(f64::NAN);
        let renderer = if f[col("renderer")] == "geometry" {
            Renderer::Geometry
        } else {
            Renderer::Volume
        };
        let method = METHODS
            .iter()
            .find(|(n, _)| *n == f[col("method")])
            .map_or(Method::Isotropic, |(_, m)| *m);
        let axes = AXES
            .iter()
            .filter(|a| a.name != "method")
            .map(|a| f[col(a.name)].clone())
            .collect();
        let r = PointResult {
            key: f[0].clone(),
            label: f[1].clone(),
            image: String::new(),
            renderer,
            method,
            axes,
            spp: num("spp") as u32,
            build_ms: num("build_ms"),
            bytes: num("bytes"),
            prepare_ms: num("prepare_ms"),
            render_ms: num("render_ms"),
            metrics: ImageMetrics {
                rmse: num("rmse"),
                psnr: num("psnr"),
                rmse_flake: num("rmse_flake"),
                psnr_flake: num("psnr_flake"),
                rmse_flake_box: [
                    num("rmse_flake_2x2"),
                    num("rmse_flake_4x4"),
                    num("rmse_flake_8x8"),
                ],
                flake_pixels: num("flake_pixels") as usize,
                bias: num("bias"),
                light_ratio: num("light_ratio"),
                light: 0.0,
                reference_light: 0.0,
                rmse_bucket: crate::metrics::BUCKETS.map(|b| {
                    let v = f[col(&format!("rmse_flake_{b}"))].parse::<f64>();
                    v.ok().filter(|v| v.is_finite())
                }),
            },
            flicker: with_flicker.then(|| (num("flicker"), num("flicker_ratio"))),
        };
        // An error may have no value (empty: no flake pixel), the times may not.
        let finite = [r.build_ms, r.bytes, r.render_ms]
            .iter()
            .all(|v| v.is_finite());
        if finite {
            out.push(r);
        }
    }
    out
}

/// How a LOD run picked its levels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LodMode {
    /// Picked by footprint, with `texture.lod_blend` = the value.
    Blend(f32),
    /// Every flake forced to this level.
    Level(u32),
}

/// One frame of one LOD run.
#[derive(Debug, Clone)]
pub struct LodRow {
    pub method: Method,
    pub mode: LodMode,
    pub frame: u32,
    /// The tracked object's distance (m), or the mean distance of the flakes in view.
    pub distance: f64,
    /// The tracked object's level (the finer of two when blended), or the mean level.
    pub level: f64,
    pub metrics: ImageMetrics,
    pub render_ms: f64,
}

/// Every LOD run's rows.
#[derive(Debug, Clone, Default)]
pub struct LodTables {
    pub rows: Vec<LodRow>,
    /// Whether a placed object is tracked (else the field's means are shown).
    pub tracked: bool,
}

impl LodTables {
    pub fn push(
        &mut self,
        method: Method,
        mode: LodMode,
        study: &StudyDesc,
        rows: Vec<(ImageMetrics, f64)>,
        levels: Vec<super::FrameLevels>,
        tracked: Option<u32>,
    ) {
        for ((k, (m, render_ms)), lv) in study.frames.clone().zip(rows).zip(levels) {
            let (distance, level) = match tracked {
                Some(id) => lv
                    .iter()
                    .filter(|(f, _, _)| *f == id)
                    .map(|&(_, l, d)| (d as f64, l as f64))
                    .fold((f64::NAN, f64::INFINITY), |(_, a), (d, l)| (d, a.min(l))),
                None if !lv.is_empty() => {
                    let n = lv.len() as f64;
                    (
                        lv.iter().map(|x| x.2 as f64).sum::<f64>() / n,
                        lv.iter().map(|x| x.1 as f64).sum::<f64>() / n,
                    )
                }
                None => (f64::NAN, f64::NAN),
            };
            let level = if level.is_finite() { level } else { f64::NAN };
            let c = super::canonical;
            self.rows.push(LodRow {
                method,
                mode,
                frame: k,
                distance: c(distance),
                level: c(level),
                metrics: ImageMetrics {
                    rmse_flake: c(m.rmse_flake),
                    psnr_flake: c(m.psnr_flake),
                    light_ratio: c(m.light_ratio),
                    light: c(m.light),
                    reference_light: c(m.reference_light),
                    ..Default::default()
                },
                render_ms: c(render_ms),
            });
        }
    }

    fn series(&self, method: Method, mode: LodMode) -> Vec<&LodRow> {
        self.rows
            .iter()
            .filter(|r| r.method == method && r.mode == mode)
            .collect()
    }

    fn methods(&self) -> Vec<Method> {
        let mut m = Vec::new();
        for r in &self.rows {
            if !m.contains(&r.method) {
                m.push(r.method);
            }
        }
        m
    }

    fn blends(&self) -> Vec<f32> {
        let mut b = Vec::new();
        for r in &self.rows {
            if let LodMode::Blend(v) = r.mode {
                if !b.contains(&v) {
                    b.push(v);
                }
            }
        }
        b
    }

    fn levels(&self) -> Vec<u32> {
        let mut b = Vec::new();
        for r in &self.rows {
            if let LodMode::Level(v) = r.mode {
                if !b.contains(&v) {
                    b.push(v);
                }
            }
        }
        b
    }
}

/// The light step between frames `i` and `i + 1` of a run: the change of its light
/// ratio (the flakes' light over the reference's). A flake moving away or turning
/// changes both lights by the same factor and leaves the ratio; a level switch that
/// pops is a spike. `None` where a ratio is not finite.
fn light_step(a: &LodRow, b: &LodRow) -> Option<f64> {
    let d = b.metrics.light_ratio - a.metrics.light_ratio;
    d.is_finite().then_some(d.abs())
}

/// The popping of one run: the largest [`light_step`] at a switch of the unblended
/// run (`switches`: steps `i` to `i + 1`), and the median step elsewhere.
fn popping(run: &[&LodRow], switches: &[usize]) -> (f64, f64) {
    let steps: Vec<Option<f64>> = run.windows(2).map(|w| light_step(w[0], w[1])).collect();
    let at = switches
        .iter()
        .filter_map(|&i| steps.get(i).copied().flatten())
        .fold(0.0, f64::max);
    let elsewhere: Vec<f64> = steps
        .iter()
        .enumerate()
        .filter(|(i, _)| !switches.contains(i))
        .filter_map(|(_, s)| *s)
        .collect();
    (at, super::median(elsewhere))
}

/// Frames `i` after which the tracked level changes (between rows i and i + 1).
fn switches(run: &[&LodRow]) -> Vec<usize> {
    run.windows(2)
        .enumerate()
        .filter(|(_, w)| {
            w[0].level.is_finite() && w[1].level.is_finite() && w[0].level != w[1].level
        })
        .map(|(i, _)| i)
        .collect()
}

/// One method and level of the gamma fit.
#[derive(Debug, Clone)]
pub struct GammaRow {
    pub method: Method,
    pub level: u32,
    pub resolution: u32,
    pub best_gamma: f32,
    pub best_rmse: f64,
    pub base_gamma: f32,
    pub base_rmse: f64,
    pub shared_gamma: f32,
    pub shared_rmse: f64,
}

/// Series colours, distinct for most colour-blind readers (Okabe and Ito, with black
/// for the eighth).
const COLOURS: &[[u8; 3]] = &[
    [0, 114, 178],
    [213, 94, 0],
    [0, 158, 115],
    [204, 121, 167],
    [230, 159, 0],
    [86, 180, 233],
    [120, 90, 40],
    [0, 0, 0],
];
const MARKERS: &[Marker] = &[
    Marker::Circle,
    Marker::Square,
    Marker::Triangle,
    Marker::Diamond,
    Marker::Cross,
];
/// The Pareto front's dashed line.
const FRONT_COLOUR: [u8; 3] = [90, 90, 90];

/// The series name of a point: its method, or `geometry` (with its scene-axis values
/// when they vary: `geometry, shadows true`).
fn family(r: &PointResult, split: &[usize]) -> String {
    match r.renderer {
        Renderer::Geometry if !split.is_empty() => format!("geometry, {}", scene_of(r, split)),
        Renderer::Geometry => "geometry".into(),
        Renderer::Volume => method_name(r.method).into(),
    }
}

/// Whether `values` span a decade or more (all positive): such an axis is drawn log.
fn spans_decades(values: impl Iterator<Item = f64>) -> bool {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    lo.is_finite() && hi / lo >= 10.0
}

/// The points' error against `x` (a series per family, geometry joined in spp
/// order, the Pareto front dashed); the front's and the geometry points' settings
/// written beside them.
/// A point's value of the error `e` (NaN where it has none: flicker of one frame).
pub(super) fn error_of(e: ErrorMeasure, r: &PointResult) -> f64 {
    let m = &r.metrics;
    match e {
        ErrorMeasure::RmseFlake => m.rmse_flake,
        ErrorMeasure::RmseFlake2 => m.rmse_flake_box[0],
        ErrorMeasure::RmseFlake4 => m.rmse_flake_box[1],
        ErrorMeasure::RmseFlake8 => m.rmse_flake_box[2],
        ErrorMeasure::LightError => (m.light_ratio - 1.0).abs(),
        ErrorMeasure::Flicker => r.flicker.map_or(f64::NAN, |f| f.0),
        ErrorMeasure::RmseNear => m.rmse_bucket[0].unwrap_or(f64::NAN),
        ErrorMeasure::RmseMid => m.rmse_bucket[1].unwrap_or(f64::NAN),
        ErrorMeasure::RmseFar => m.rmse_bucket[2].unwrap_or(f64::NAN),
    }
}

/// The y axis title of the error `e`.
fn error_title(e: ErrorMeasure) -> &'static str {
    match e {
        ErrorMeasure::RmseFlake => "RMSE over flake pixels (linear radiance)",
        ErrorMeasure::RmseFlake2 => "RMSE over flake pixels, 2 x 2 averaged",
        ErrorMeasure::RmseFlake4 => "RMSE over flake pixels, 4 x 4 averaged",
        ErrorMeasure::RmseFlake8 => "RMSE over flake pixels, 8 x 8 averaged",
        ErrorMeasure::LightError => "|light ratio - 1| (bias of the flakes' light)",
        ErrorMeasure::Flicker => "flicker against the reference (RMS)",
        ErrorMeasure::RmseNear => "RMSE over flake pixels, near bucket (levels 0-1)",
        ErrorMeasure::RmseMid => "RMSE over flake pixels, mid bucket",
        ErrorMeasure::RmseFar => "RMSE over flake pixels, far bucket (coarsest levels, widened)",
    }
}

/// The file stem suffix of the error `e`'s plots (none for `rmse_flake`).
fn error_suffix(e: ErrorMeasure) -> String {
    match e {
        ErrorMeasure::RmseFlake => String::new(),
        _ => format!("_{}", e.name().trim_start_matches("rmse_flake_")),
    }
}

fn error_figure(
    results: &[PointResult],
    error: ErrorMeasure,
    x: impl Fn(&PointResult) -> f64,
    title: &str,
    x_title: &str,
    x_unit: Unit,
) -> Figure {
    let varying = varying_scene(results);
    let split: &[usize] = if scene_values(results).len() > 1 {
        &varying
    } else {
        &[]
    };
    let family = |r: &PointResult| family(r, split);
    let mut families: Vec<String> = Vec::new();
    for r in results {
        let f = family(r);
        if !families.contains(&f) {
            families.push(f);
        }
    }
    let xy: Vec<(f64, f64)> = results.iter().map(|r| (x(r), error_of(error, r))).collect();
    let on_front = pareto(&xy);
    // Labels on the front's points and the geometry points only: a label per point
    // of a large sweep would cover the plot.
    let labelled = |r: &PointResult| {
        r.renderer == Renderer::Geometry || on_front.iter().any(|&i| std::ptr::eq(&results[i], r))
    };
    // A front of one point draws no line: no legend entry then.
    let mut series = vec![Series::new(
        if on_front.len() >= 2 {
            "Pareto front"
        } else {
            ""
        },
        FRONT_COLOUR,
        None,
        Line::Dashed,
        on_front.iter().map(|&i| xy[i]).collect(),
    )];
    for (i, f) in families.iter().enumerate() {
        let mut pts: Vec<&PointResult> = results.iter().filter(|r| &family(r) == f).collect();
        let geometry = f.starts_with("geometry");
        if geometry {
            pts.sort_by_key(|r| r.spp);
        }
        series.push(Series {
            label: f.clone(),
            colour: COLOURS[i % COLOURS.len()],
            marker: Some(MARKERS[i % MARKERS.len()]),
            line: if geometry { Line::Solid } else { Line::None },
            points: pts.iter().map(|r| (x(r), error_of(error, r))).collect(),
            point_labels: pts
                .iter()
                .map(|r| {
                    if labelled(r) {
                        short_label(&r.label)
                    } else {
                        String::new()
                    }
                })
                .collect(),
        });
    }
    Figure {
        title: title.into(),
        x: Axis::new(x_title, spans_decades(xy.iter().map(|p| p.0)), x_unit),
        y: Axis::new(
            error_title(error),
            spans_decades(xy.iter().map(|p| p.1)),
            Unit::Plain,
        ),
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

/// A point label without its first word (the method or `geometry`: the series says it).
fn short_label(label: &str) -> String {
    label
        .split_once(' ')
        .map_or(String::new(), |(_, rest)| rest.to_string())
}

/// A markdown table's header row and its separator.
pub(super) fn table_head<S: AsRef<str>>(md: &mut String, columns: &[S]) {
    let names: Vec<&str> = columns.iter().map(|c| c.as_ref()).collect();
    let _ = writeln!(md, "| {} |", names.join(" | "));
    let _ = writeln!(md, "|{}", " --- |".repeat(names.len()));
}

/// Piecewise-linear interpolation in log-log of `y` at `x` on points sorted by x;
/// `None` outside their range.
fn interpolate(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    let pts: Vec<(f64, f64)> = curve
        .iter()
        .copied()
        .filter(|p| ok(p.0) && ok(p.1))
        .collect();
    if !ok(x) {
        return None;
    }
    for w in pts.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        let (lo, hi) = (x0.min(x1), x0.max(x1));
        if x >= lo && x <= hi {
            if x1 == x0 {
                return Some(y0.min(y1));
            }
            let t = (x.ln() - x0.ln()) / (x1.ln() - x0.ln());
            return Some((y0.ln() + t * (y1.ln() - y0.ln())).exp());
        }
    }
    if pts.len() == 1 && pts[0].0 == x {
        return Some(pts[0].1);
    }
    None
}

fn fmt_ms(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0} ms")
    } else if v >= 1.0 {
        format!("{v:.1} ms")
    } else {
        format!("{v:.3} ms")
    }
}

fn fmt_bytes(v: f64) -> String {
    if v >= 1024.0 * 1024.0 {
        format!("{:.2} MiB", v / (1024.0 * 1024.0))
    } else if v >= 1024.0 {
        format!("{:.1} KiB", v / 1024.0)
    } else {
        format!("{v:.0} B")
    }
}

/// Writes the plots, the comparison image, the LOD and gamma tables and `report.md`.
pub fn write_all(study: &StudyDesc, o: &StudyOutcome) -> Result<()> {
    let out = &o.out_dir;
    let results = &o.results;
    for &error in &study.errors {
        let suffix = error_suffix(error);
        error_figure(
            results,
            error,
            |r| r.frame_ms(),
            "Error against time per frame",
            "time per frame (ms, prepare + render)",
            Unit::Ms,
        )
        .write(out, &format!("error_vs_time{suffix}"))?;
        error_figure(
            results,
            error,
            |r| r.bytes,
            "Error against memory",
            "memory built (textures; polygon models for geometry)",
            Unit::Bytes,
        )
        .write(out, &format!("error_vs_bytes{suffix}"))?;
    }

    // The comparison image: the reference, then the time front's points (up to 7),
    // each beside its heat map.
    let xy: Vec<(f64, f64)> = results
        .iter()
        .map(|r| (r.frame_ms(), r.metrics.rmse_flake))
        .collect();
    let front = pareto(&xy);
    let load = |p: &Path| -> Option<image::RgbImage> { image::open(p).ok().map(|i| i.to_rgb8()) };
    let mut tiles = Vec::new();
    if let Some(r) = load(&out.join("images").join("reference.png")) {
        let blank = image::RgbImage::from_pixel(r.width(), r.height(), image::Rgb([0, 0, 0]));
        let spp = o.references.first().map_or(study.reference_spp, |r| r.spp);
        tiles.push((format!("reference ({spp} spp)"), r));
        tiles.push(("error (heat map)".to_string(), blank));
    }
    let mut chosen: Vec<usize> = front.iter().copied().take(7).collect();
    for (i, r) in results.iter().enumerate() {
        if r.renderer == Renderer::Geometry && r.spp == 1 && !chosen.contains(&i) {
            chosen.push(i);
        }
    }
    for &i in &chosen {
        let r = &results[i];
        let img = load(&out.join("images").join(format!("{}.png", r.image)));
        let heat = load(&out.join("heat").join(format!("{}.png", r.image)));
        if let (Some(img), Some(heat)) = (img, heat) {
            tiles.push((r.label.clone(), img));
            tiles.push((format!("rmse {:.2e}", r.metrics.rmse_flake), heat));
        }
    }
    if !tiles.is_empty() {
        let w = tiles[0].1.width();
        let zoom = (480 / w.max(1)).clamp(1, 4);
        plot::write_png(
            &plot::side_by_side(&tiles, 2, zoom),
            &out.join("compare.png"),
        )?;
    }

    let mut md = String::new();
    let _ = writeln!(md, "# Study `{}`\n", study.name);
    write_measured(&mut md, study, o);
    write_found(&mut md, results);
    let plots: Vec<String> = study
        .errors
        .iter()
        .map(|&e| {
            let s = error_suffix(e);
            format!("`error_vs_time{s}.png`, `error_vs_bytes{s}.png`")
        })
        .collect();
    let _ = writeln!(
        md,
        "Files: `points.csv` (every point), {} (the Pareto front dashed; each plot also as `.svg`), `compare.png` (the reference and the front's images beside their error heat maps), `images/` and `heat/` (each point's first frame and heat map, named from its label){}{}.\n",
        plots.join(", "),
        if o.lod.is_some() { ", `lod.csv`, `lod_light.png`, `lod_levels.png` (and `.svg`)" } else { "" },
        if o.gamma.is_some() { ", `gamma.csv`" } else { "" }
    );

    // The points, best first.
    let mut order: Vec<usize> = (0..results.len()).collect();
    order.sort_by(|&a, &b| {
        results[a]
            .metrics
            .rmse_flake
            .total_cmp(&results[b].metrics.rmse_flake)
    });
    let _ = writeln!(md, "## Every point, most accurate first\n");
    table_head(
        &mut md,
        &[
            "point",
            "rmse (flake px)",
            "rmse 2x2 / 4x4 / 8x8",
            "PSNR (flake px)",
            "bias",
            "light ratio",
            "time per frame",
            "build",
            "bytes",
            "on the time front",
        ],
    );
    for &i in &order {
        let r = &results[i];
        let _ = writeln!(
            md,
            "| {} | {:.3e} | {:.2e} / {:.2e} / {:.2e} | {:.1} dB | {:+.2e} | {:.3} | {} | {} | {} | {} |",
            r.label,
            r.metrics.rmse_flake,
            r.metrics.rmse_flake_box[0],
            r.metrics.rmse_flake_box[1],
            r.metrics.rmse_flake_box[2],
            r.metrics.psnr_flake,
            r.metrics.bias,
            r.metrics.light_ratio,
            fmt_ms(r.frame_ms()),
            fmt_ms(r.build_ms),
            fmt_bytes(r.bytes),
            if front.contains(&i) { "yes" } else { "" }
        );
    }
    if results.iter().any(|r| r.flicker.is_some()) {
        let _ = writeln!(md, "\n### Flicker\n");
        let _ = writeln!(md, "`flicker` is the RMS of (the image's frame-to-frame change minus the reference's); `flicker ratio` is the image's change over the reference's (1 = as steady as the reference).\n");
        let _ = writeln!(
            md,
            "| point | flicker | flicker ratio |\n| --- | --- | --- |"
        );
        for &i in &order {
            if let Some((f, fr)) = results[i].flicker {
                let _ = writeln!(md, "| {} | {f:.3e} | {fr:.3} |", results[i].label);
            }
        }
    }

    let _ = writeln!(md, "\n## The Pareto front (error against time)\n");
    for &i in &front {
        let r = &results[i];
        let _ = writeln!(
            md,
            "- {}: rmse {:.3e} in {}",
            r.label,
            r.metrics.rmse_flake,
            fmt_ms(r.frame_ms())
        );
    }
    let bytes_xy: Vec<(f64, f64)> = results
        .iter()
        .map(|r| (r.bytes, r.metrics.rmse_flake))
        .collect();
    let _ = writeln!(md, "\nOn the memory front (error against bytes):\n");
    for i in pareto(&bytes_xy) {
        let r = &results[i];
        let _ = writeln!(
            md,
            "- {}: rmse {:.3e} in {}",
            r.label,
            r.metrics.rmse_flake,
            fmt_bytes(r.bytes)
        );
    }

    write_buckets(&mut md, study, results);
    write_geometry_comparison(&mut md, results);
    write_marginals(&mut md, study, results);
    if let Some(lod) = &o.lod {
        write_lod(&mut md, out, lod, &o.lod_key)?;
    }
    if let Some(rows) = &o.gamma {
        write_gamma(&mut md, out, rows, &o.gamma_key, study.gamma_range)?;
    }
    if results.iter().all(|r| r.metrics.flake_pixels == 0) {
        md += "\nNo flake pixels: the reference shows no flake in any frame studied, so the errors over flake pixels have no value (`-` here, empty fields in the CSVs).\n";
    }
    write_atomically(&out.join("report.md"), no_value_words(&md).as_bytes())
}

/// `text` with every number that has no value (`NaN`, `inf`, `-inf`, as Rust prints
/// them: an error over no flake pixel, or of an image with a pixel not finite) written
/// as `-`, with the unit or percent sign after it dropped.
pub fn no_value_words(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let word_char = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '.';
    let chars: Vec<char> = text.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let before_ok = i == 0 || !word_char(chars[i - 1]);
        let mut matched = 0;
        if before_ok {
            for w in ["-inf", "inf", "NaN"] {
                let n = w.chars().count();
                let fits = chars.len() >= i + n
                    && chars[i..i + n].iter().copied().eq(w.chars())
                    && (i + n == chars.len() || !word_char(chars[i + n]));
                if fits {
                    matched = n;
                    break;
                }
            }
        }
        if matched == 0 {
            out.push(chars[i]);
            i += 1;
            continue;
        }
        out.push('-');
        i += matched;
        // The unit of the number: " dB", " m", " %" or "%".
        for unit in [" dB", " ms", " m", " %", "%"] {
            let n = unit.chars().count();
            if chars.len() >= i + n
                && chars[i..i + n].iter().copied().eq(unit.chars())
                && (i + n == chars.len() || !chars[i + n].is_ascii_alphanumeric())
            {
                i += n;
                break;
            }
        }
    }
    out
}

/// Textures against supersampled geometry at equal error and at equal time.
fn write_geometry_comparison(md: &mut String, results: &[PointResult]) {
    // Points with shadows are compared with geometry with shadows, and without with
    // without (and so for the shutter and the aperture): one section per scene in
    // the study.
    let varying = varying_scene(results);
    let groups = scene_values(results);
    for g in &groups {
        let subset: Vec<PointResult> = results
            .iter()
            .filter(|r| &scene_of(r, &varying) == g)
            .cloned()
            .collect();
        let xy: Vec<(f64, f64)> = subset
            .iter()
            .map(|r| (r.frame_ms(), r.metrics.rmse_flake))
            .collect();
        let title = if groups.len() > 1 {
            format!(" ({g})")
        } else {
            String::new()
        };
        geometry_comparison(md, &subset, &pareto(&xy), &title);
    }
}

/// The columns of the scene axes (`SCENE_AXES`: shadows, shutter, aperture) in
/// [`PointResult::axes`].
pub(super) fn scene_columns() -> Vec<usize> {
    AXES.iter()
        .filter(|a| a.name != "method")
        .enumerate()
        .filter(|(_, a)| SCENE_AXES.contains(&a.name))
        .map(|(i, _)| i)
        .collect()
}

/// The scene-axis columns whose values differ between the points.
fn varying_scene(results: &[PointResult]) -> Vec<usize> {
    scene_columns()
        .into_iter()
        .filter(|&c| {
            results
                .iter()
                .any(|r| r.axes.get(c) != results.first().and_then(|f| f.axes.get(c)))
        })
        .collect()
}

/// A point's values of the scene axes in `columns` as `shadows true, shutter 0.5`
/// (the CSV's values; empty for no column).
fn scene_of(r: &PointResult, columns: &[usize]) -> String {
    let names: Vec<&str> = AXES
        .iter()
        .filter(|a| a.name != "method")
        .map(|a| a.name)
        .collect();
    columns
        .iter()
        .map(|&c| {
            format!(
                "{} {}",
                names.get(c).copied().unwrap_or("-"),
                r.axes.get(c).map_or("", |v| v.as_str())
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The distinct scenes of the points ([`scene_of`] over the scene axes whose values
/// differ), in first-seen order: one value (empty) when all share one reference.
fn scene_values(results: &[PointResult]) -> Vec<String> {
    let varying = varying_scene(results);
    let mut v: Vec<String> = Vec::new();
    for r in results {
        let s = scene_of(r, &varying);
        if !v.contains(&s) {
            v.push(s);
        }
    }
    v
}

fn geometry_comparison(md: &mut String, results: &[PointResult], front: &[usize], title: &str) {
    let mut geo: Vec<&PointResult> = results
        .iter()
        .filter(|r| r.renderer == Renderer::Geometry)
        .collect();
    if geo.is_empty() {
        return;
    }
    geo.sort_by_key(|r| r.spp);
    let _ = writeln!(md, "\n## Textures against supersampled geometry{title}\n");
    let _ = writeln!(
        md,
        "The geometry points (renderer `geometry`, supersampled): {}.\n",
        geo.iter()
            .map(|r| format!(
                "{} spp: rmse {:.3e} in {}",
                r.spp,
                r.metrics.rmse_flake,
                fmt_ms(r.frame_ms())
            ))
            .collect::<Vec<_>>()
            .join("; ")
    );
    let textures: Vec<&PointResult> = front
        .iter()
        .map(|&i| &results[i])
        .filter(|r| r.renderer == Renderer::Volume)
        .collect();
    if textures.is_empty() {
        let _ = writeln!(md, "No texture point is on the time front: supersampled geometry is faster at every error measured.\n");
    } else {
        table_head(
            md,
            &[
                "texture point (time front)",
                "rmse",
                "time",
                "geometry time at equal error",
                "speed-up",
                "geometry error at equal time",
                "error ratio (geometry / texture)",
            ],
        );
        for r in textures {
            let v = versus_geometry(r, &geo);
            let _ = writeln!(
                md,
                "| {} | {:.3e} | {} | {} | {} | {} | {} |",
                r.label,
                r.metrics.rmse_flake,
                fmt_ms(r.frame_ms()),
                v.time,
                v.speed,
                v.error,
                v.ratio
            );
        }
    }
}

/// A texture point against the geometry points (sorted by spp), in words and numbers.
struct Versus {
    /// Geometry's time at the point's error (interpolated), or why there is none.
    time: String,
    /// That time over the point's.
    speed: String,
    /// Geometry's error at the point's time (interpolated), or why there is none.
    error: String,
    /// That error over the point's.
    ratio: String,
}

/// Geometry at equal error and at equal time: interpolated in log-log between the
/// measured geometry points only.
fn versus_geometry(r: &PointResult, geo: &[&PointResult]) -> Versus {
    let err_of_time: Vec<(f64, f64)> = geo
        .iter()
        .map(|g| (g.frame_ms(), g.metrics.rmse_flake))
        .collect();
    let mut time_of_err: Vec<(f64, f64)> = geo
        .iter()
        .map(|g| (g.metrics.rmse_flake, g.frame_ms()))
        .collect();
    time_of_err.sort_by(|a, b| a.0.total_cmp(&b.0));
    let best_geo = geo
        .iter()
        .min_by(|a, b| a.metrics.rmse_flake.total_cmp(&b.metrics.rmse_flake));
    let e = r.metrics.rmse_flake;
    let t = r.frame_ms();
    let (time, speed) = match interpolate(&time_of_err, e) {
        Some(tg) => (fmt_ms(tg), format!("{:.1}x", tg / t)),
        None => match best_geo {
            Some(b) if e < b.metrics.rmse_flake => (
                format!(
                    "> {} (below every geometry point's error)",
                    fmt_ms(b.frame_ms())
                ),
                format!("> {:.1}x", b.frame_ms() / t),
            ),
            _ => ("above every geometry point's error".into(), "-".into()),
        },
    };
    let (error, ratio) = match interpolate(&err_of_time, t) {
        Some(eg) => (format!("{eg:.3e}"), format!("{:.2}", eg / e)),
        None => ("outside the geometry points' times".into(), "-".into()),
    };
    Versus {
        time,
        speed,
        error,
        ratio,
    }
}

/// "What this study measured": the scene, image size, frames, reference, the axes
/// swept, the number of points and this run's wall time.
fn write_measured(md: &mut String, study: &StudyDesc, o: &StudyOutcome) {
    let _ = writeln!(
        md,
        "## What this study measured
"
    );
    let size = study
        .point_desc(&study.base_point())
        .map(|d| format!("{} x {} pixels", d.output.width, d.output.height))
        .unwrap_or_else(|_| "the scene's image size".into());
    let swept: Vec<String> = study
        .sweep
        .iter()
        .filter(|(_, v)| v.len() > 1)
        .map(|(a, v)| {
            format!(
                "`{}` ({})",
                a.name,
                v.iter()
                    .map(crate::config::study::value_label)
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
        .collect();
    let wall: f64 = o.phases.iter().map(|(_, d)| d.as_secs_f64()).sum();
    let took = if o.measured == 0 {
        "this run measured nothing (it rewrote the outputs from the kept rows)".to_string()
    } else {
        format!("this run took {wall:.1} s")
    };
    let _ = writeln!(
        md,
        "Scene `{}` (with the study's `[base]`) at {size}, frames {}..{} ({} frame(s)), {} timed run(s) per point (the median kept), against the geometry renderer at {} samples per pixel (its own sample stream). Swept: {}. {} point(s): {} measured in this run, {} kept from a previous one; {took} on {} thread(s).\n",
        study.scene_file.display(),
        study.frames.start,
        study.frames.end,
        study.frames.len(),
        study.repeats,
        {
            let mut spp: Vec<String> = o.references.iter().map(|r| r.spp.to_string()).collect();
            spp.dedup();
            if spp.is_empty() {
                study.reference_spp.to_string()
            } else {
                spp.join(" / ")
            }
        },
        if swept.is_empty() { "nothing (one point per renderer)".to_string() } else { swept.join("; ") },
        o.results.len(),
        o.measured,
        o.results.len() - o.measured,
        rayon::current_num_threads()
    );
    let _ = writeln!(
        md,
        "Errors are on linear radiance after the exposure (1 = white) over the pixels a flake touches (`rmse_flake`); times are per frame on this machine (prepare + render).\n"
    );
    for line in reference_lines(study, &o.results, &o.references) {
        let _ = writeln!(md, "- {line}");
    }
    if !o.references.is_empty() {
        let _ = writeln!(md);
    }
    write_reference(md, study, o);
}

/// "The reference's own error": per reference its standard error, overall and per
/// level bucket, against its bound.
fn write_reference(md: &mut String, study: &StudyDesc, o: &StudyOutcome) {
    let _ = writeln!(md, "## The reference's own error\n");
    let mode = if study.reference_auto {
        format!(
            "`reference.spp = \"auto\"`: from {} spp, doubled (by the power of two the spp^-1/2 law asks for) until its RMS standard error is at most {} of the smallest error compared, at most {} spp",
            study.reference_spp, study.standard_error_fraction, study.reference_max_spp
        )
    } else {
        format!(
            "`reference.spp = {}`; the bound checked: its RMS standard error at most {} of the smallest error compared",
            study.reference_spp, study.standard_error_fraction
        )
    };
    let _ = writeln!(
        md,
        "The reference is the geometry renderer, its sample positions drawn from a stream of their own (independent of every geometry point's): {mode}. Each pixel's standard error per channel is estimated from the sample variance of its samples, `s / sqrt(n)` (an upper estimate: the sampler stratifies the pixel). The RMS is taken over the whole image per flake pixel, as `rmse_flake` is, so it is what the reference's noise adds (in quadrature) to every `rmse_flake` measured against it; mean and max are over the flake pixels. `reference_error.csv` holds every flake pixel's.\n"
    );
    table_head(
        md,
        &[
            "reference",
            "spp",
            "time per frame",
            "RMS SE",
            "mean / max SE",
            "RMS SE near / mid / far",
            "smallest error compared",
            "bound",
            "holds",
        ],
    );
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2e}"));
    for r in &o.references {
        let (smallest, bound, holds) = match reference_bound(study, &o.results, r) {
            Some((e, p, b, h)) => (
                format!("{e:.3e} ({})", p.label),
                format!("{b:.3e}"),
                if h { "yes" } else { "no" }.to_string(),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.3e} | {:.2e} / {:.2e} | {} / {} / {} | {smallest} | {bound} | {holds} |",
            r.scene.describe(study.sweeps_blur()),
            r.spp,
            fmt_ms(r.frame_ms),
            r.rms_se,
            r.mean_se,
            r.max_se,
            opt(r.bucket_se[0]),
            opt(r.bucket_se[1]),
            opt(r.bucket_se[2]),
        );
    }
    let _ = writeln!(md);
}

/// "Errors per level bucket": the buckets, and every point's error in each.
fn write_buckets(md: &mut String, study: &StudyDesc, results: &[PointResult]) {
    let levels = study
        .point_desc(&study.base_point())
        .map_or(7, |d| d.texture.resolution.trailing_zeros() + 1);
    let names: Vec<String> = (0..3)
        .map(|b| {
            let what = crate::metrics::bucket_levels(b, levels)
                .map_or("no level".to_string(), |l| format!("levels {l}"));
            format!("{} ({what})", crate::metrics::BUCKETS[b])
        })
        .collect();
    let _ = writeln!(md, "\n## Errors per level bucket\n");
    let _ = writeln!(
        md,
        "Each pixel of each frame belongs to the bucket of the flake the reference shows there: the flake its centre ray meets first, else the nearest flake whose projected bound (one pixel wider) covers it; that flake's bucket is the level the footprint rule gives it at its distance with the study's base settings ({levels} levels here): {}. Every point is scored on the same pixels: its squared error over a bucket's pixels per reference flake pixel among them (`rmse_flake_near`, `rmse_flake_mid`, `rmse_flake_far` in `points.csv`; `-` where a bucket has no flake pixel).\n",
        names.join(", ")
    );
    let mut order: Vec<&PointResult> = results.iter().collect();
    order.sort_by(|a, b| a.metrics.rmse_flake.total_cmp(&b.metrics.rmse_flake));
    table_head(md, &["point", "rmse (flake px)", "near", "mid", "far"]);
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3e}"));
    for r in order {
        let b = r.metrics.rmse_bucket;
        let _ = writeln!(
            md,
            "| {} | {:.3e} | {} | {} | {} |",
            r.label,
            r.metrics.rmse_flake,
            opt(b[0]),
            opt(b[1]),
            opt(b[2])
        );
    }
}

/// "What it found", from the points: per shadow setting, the most accurate and the
/// fastest texture points against geometry, geometry at each spp, and the fastest
/// texture point at or below each geometry point's error.
fn write_found(md: &mut String, results: &[PointResult]) {
    let _ = writeln!(md, "## What it found\n");
    if results.is_empty() {
        let _ = writeln!(md, "No point was measured.\n");
        return;
    }
    let varying = varying_scene(results);
    let groups = scene_values(results);
    for g in &groups {
        let subset: Vec<&PointResult> = results
            .iter()
            .filter(|r| &scene_of(r, &varying) == g)
            .collect();
        // Each finding a sentence: "With shadows true, the ..." or "The ...".
        let (the, geometry_) = if groups.len() > 1 {
            (format!("With {g}, the"), format!("With {g}, geometry"))
        } else {
            ("The".to_string(), "Geometry".to_string())
        };
        let mut geo: Vec<&PointResult> = subset
            .iter()
            .copied()
            .filter(|r| r.renderer == Renderer::Geometry)
            .collect();
        geo.sort_by_key(|r| r.spp);
        let textures: Vec<&PointResult> = subset
            .iter()
            .copied()
            .filter(|r| r.renderer == Renderer::Volume)
            .collect();
        let point = |r: &PointResult| {
            format!(
                "{}: rmse {:.3e} in {} per frame",
                r.label,
                r.metrics.rmse_flake,
                fmt_ms(r.frame_ms())
            )
        };
        let best = textures
            .iter()
            .min_by(|a, b| a.metrics.rmse_flake.total_cmp(&b.metrics.rmse_flake));
        let fastest = textures
            .iter()
            .min_by(|a, b| a.frame_ms().total_cmp(&b.frame_ms()));
        for (what, r) in [("most accurate", best), ("fastest", fastest)] {
            let Some(r) = r else { continue };
            let mut line = format!("- {the} {what} texture point is {}", point(r));
            if !geo.is_empty() {
                let v = versus_geometry(r, &geo);
                let paren = |v: &str, what: &str| {
                    if v == "-" {
                        String::new()
                    } else {
                        format!(" ({what} {v})")
                    }
                };
                let _ = write!(
                    line,
                    "; geometry's time at that error: {}{}; geometry's error in that time: {}{}",
                    v.time,
                    paren(&v.speed, "speed-up"),
                    v.error,
                    paren(&v.ratio, "ratio")
                );
            }
            let _ = writeln!(md, "{line}.");
        }
        if !geo.is_empty() {
            let _ = writeln!(
                md,
                "- {geometry_}: {}.",
                geo.iter()
                    .map(|r| format!(
                        "{} spp rmse {:.3e} in {}",
                        r.spp,
                        r.metrics.rmse_flake,
                        fmt_ms(r.frame_ms())
                    ))
                    .collect::<Vec<_>>()
                    .join("; ")
            );
            for gp in &geo {
                let at_or_below = textures
                    .iter()
                    .filter(|r| r.metrics.rmse_flake <= gp.metrics.rmse_flake)
                    .min_by(|a, b| a.frame_ms().total_cmp(&b.frame_ms()));
                let _ = match at_or_below {
                    Some(r) => {
                        let speed = gp.frame_ms() / r.frame_ms().max(1e-9);
                        writeln!(
                            md,
                            "- {the} fastest texture point at or below geometry's {}-spp error ({:.3e}) is {} ({}).",
                            gp.spp,
                            gp.metrics.rmse_flake,
                            point(r),
                            if speed >= 1.0 {
                                format!("{speed:.1}x faster than geometry")
                            } else {
                                format!("{:.1}x slower than geometry", 1.0 / speed.max(1e-9))
                            }
                        )
                    }
                    None => writeln!(
                        md,
                        "- No texture point{} reaches geometry's {}-spp error ({:.3e}).",
                        if groups.len() > 1 {
                            format!(" with {g}")
                        } else {
                            String::new()
                        },
                        gp.spp,
                        gp.metrics.rmse_flake
                    ),
                };
            }
            // The same against geometry's 16-spp point (or its most sampled one) at
            // the block scales, where per-pixel noise has averaged out.
            let target = geo.iter().find(|r| r.spp == 16).or(geo.last());
            for (b, name) in [(0, "2 x 2"), (1, "4 x 4"), (2, "8 x 8")] {
                let Some(gp) = target else { break };
                let e = |r: &PointResult| r.metrics.rmse_flake_box[b];
                let values = geo
                    .iter()
                    .map(|r| format!("{} spp {:.3e}", r.spp, e(r)))
                    .collect::<Vec<_>>()
                    .join(", ");
                let fastest = textures
                    .iter()
                    .filter(|r| e(r) <= e(gp))
                    .min_by(|a, b| a.frame_ms().total_cmp(&b.frame_ms()));
                let found = match fastest {
                    Some(r) => format!(
                        "the fastest texture point at or below geometry's {}-spp error is {}: {:.3e} in {} ({:.1}x geometry's time)",
                        gp.spp,
                        r.label,
                        e(r),
                        fmt_ms(r.frame_ms()),
                        r.frame_ms() / gp.frame_ms().max(1e-9)
                    ),
                    None => {
                        let best = textures.iter().min_by(|a, b| e(a).total_cmp(&e(b)));
                        let best = best.map_or(String::new(), |r| {
                            format!(
                                "; the most accurate texture point there is {}: {:.3e} in {}",
                                r.label,
                                e(r),
                                fmt_ms(r.frame_ms())
                            )
                        });
                        format!(
                            "no texture point reaches geometry's {}-spp error{best}",
                            gp.spp
                        )
                    }
                };
                let _ = writeln!(
                    md,
                    "- Averaged over {name} pixels, {geometry_lower}'s error is {values}; {found}.",
                    geometry_lower = geometry_.to_lowercase()
                );
            }
        }
    }
    let _ = writeln!(md);
}

/// Per swept axis: the median error and time of the points at each value, and what a
/// step to the next value buys per millisecond.
fn write_marginals(md: &mut String, study: &StudyDesc, results: &[PointResult]) {
    let swept: Vec<&str> = study
        .sweep
        .iter()
        .filter(|(_, v)| v.len() > 1)
        .map(|(a, _)| a.name)
        .collect();
    if swept.is_empty() {
        return;
    }
    let _ = writeln!(md, "\n## What each setting buys\n");
    let _ = writeln!(md, "For each swept setting, the texture points at each of its values (medians over the other settings); `per ms` is the error removed per extra millisecond per frame going from the previous value (negative time: the value is also faster).\n");
    let axis_names: Vec<&str> = AXES
        .iter()
        .filter(|a| a.name != "method")
        .map(|a| a.name)
        .collect();
    for name in swept {
        let value_of = |r: &PointResult| -> String {
            if name == "method" {
                method_name(r.method).to_string()
            } else {
                let i = axis_names.iter().position(|n| *n == name).unwrap_or(0);
                r.axes[i].clone()
            }
        };
        let mut values: Vec<String> = Vec::new();
        for r in results.iter().filter(|r| r.renderer == Renderer::Volume) {
            let v = value_of(r);
            if v != "-" && !values.contains(&v) {
                values.push(v);
            }
        }
        if values.len() < 2 {
            continue;
        }
        let _ = writeln!(md, "### `{name}`\n");
        table_head(
            md,
            &[
                "value",
                "points",
                "median rmse",
                "median time per frame",
                "median bytes",
                "per ms",
            ],
        );
        let mut prev: Option<(f64, f64)> = None;
        for v in values {
            let sel: Vec<&PointResult> = results
                .iter()
                .filter(|r| r.renderer == Renderer::Volume && value_of(r) == v)
                .collect();
            let e = super::median(sel.iter().map(|r| r.metrics.rmse_flake).collect());
            let t = super::median(sel.iter().map(|r| r.frame_ms()).collect());
            let b = super::median(sel.iter().map(|r| r.bytes).collect());
            let per = match prev {
                Some((pe, pt)) if (t - pt).abs() > 1e-9 => {
                    format!("{:+.2e} / ms", (pe - e) / (t - pt))
                }
                Some(_) => "same time".into(),
                None => "-".into(),
            };
            let _ = writeln!(
                md,
                "| {v} | {} | {e:.3e} | {} | {} | {per} |",
                sel.len(),
                fmt_ms(t),
                fmt_bytes(b)
            );
            prev = Some((e, t));
        }
        let _ = writeln!(md);
    }
}

fn mode_label(m: LodMode) -> String {
    match m {
        LodMode::Blend(b) => format!("auto, lod_blend {b}"),
        LodMode::Level(l) => format!("level {l}"),
    }
}

/// The level-of-detail section: per frame the level chosen, every level's error, the
/// light's jumps at the switches with and without blending, the cost.
const LOD_HEADER: &str = "key,tracked,method,mode,frame,distance_m,level,rmse_flake,psnr_flake,light_ratio,light,reference_light,render_ms";

fn write_lod(md: &mut String, out: &Path, lod: &LodTables, key: &str) -> Result<()> {
    let mut csv = format!("{LOD_HEADER}\n");
    for r in &lod.rows {
        let _ = writeln!(
            csv,
            "{key},{},{},\"{}\",{},{},{},{},{},{},{},{},{}",
            lod.tracked,
            method_name(r.method),
            mode_label(r.mode),
            r.frame,
            g(r.distance),
            g(r.level),
            g(r.metrics.rmse_flake),
            g(r.metrics.psnr_flake),
            g(r.metrics.light_ratio),
            g(r.metrics.light),
            g(r.metrics.reference_light),
            g(r.render_ms)
        );
    }
    write_atomically(&out.join("lod.csv"), csv.as_bytes())?;
    let _ = writeln!(md, "\n## Level-of-detail switching\n");
    let who = if lod.tracked {
        "the tracked flake (the scene's first `[[object]]`)"
    } else {
        "the flakes in view (means)"
    };
    let _ = writeln!(md, "Distances and levels are those of {who}. The light ratio is the flakes' light over the reference's (1 = exact). The light step between two frames is the change of that ratio (0 when the image's light follows the reference's as the flake moves and turns); a switch that pops is a spike at the switch. `lod.csv` has every frame.\n");
    let blends = lod.blends();
    let levels = lod.levels();
    // The x axis: the tracked flake's distance (log when it spans a decade), else
    // the frame.
    let x_of = |r: &LodRow| {
        if lod.tracked {
            r.distance
        } else {
            r.frame as f64
        }
    };
    let x_log = lod.tracked && spans_decades(lod.rows.iter().map(|r| r.distance));
    let mut light_panels = Vec::new();
    let mut level_panels = Vec::new();
    for &method in &lod.methods() {
        let mut light_series = Vec::new();
        let name = method_name(method);
        let hard = lod.series(method, LodMode::Blend(0.0));
        // Switches are those of the tracked flake; a field's mean level changes
        // almost every frame and names no switch.
        let sw = if lod.tracked {
            switches(&hard)
        } else {
            Vec::new()
        };
        let _ = writeln!(md, "### {name}\n");
        // Per frame: the chosen level, its error, the best level's error.
        // Shown: every frame of a short run; of a long one every `every`-th frame and
        // the frames on both sides of each switch (lod.csv has them all).
        let every = hard.len().div_ceil(24).max(1);
        let shown = |j: usize| {
            j.is_multiple_of(every)
                || sw.iter().any(|&i| j == i || j == i + 1)
                || j + 1 == hard.len()
        };
        if every > 1 {
            let _ = writeln!(
                md,
                "(every {every}th frame and the frames around each switch)\n"
            );
        }
        let mut columns: Vec<String> = [
            "frame",
            "distance",
            "level chosen",
            "rmse chosen",
            "best level",
            "rmse best",
        ]
        .map(String::from)
        .into();
        columns.extend(levels.iter().map(|l| format!("rmse level {l}")));
        table_head(md, &columns);
        let mut agree = 0;
        let mut excess = Vec::new();
        for (j, h) in hard.iter().enumerate() {
            let per: Vec<f64> = levels
                .iter()
                .map(|&l| {
                    lod.series(method, LodMode::Level(l))
                        .get(j)
                        .map_or(f64::NAN, |r| r.metrics.rmse_flake)
                })
                .collect();
            let (bi, be) = per
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |acc, (i, &e)| if e < acc.1 { (i, e) } else { acc },
                );
            if h.level == levels.get(bi).map_or(-1.0, |&l| l as f64) {
                agree += 1;
            }
            if be > 0.0 && be.is_finite() {
                excess.push(h.metrics.rmse_flake / be);
            }
            if !shown(j) {
                continue;
            }
            let _ = writeln!(
                md,
                "| {} | {:.3} m | {} | {:.3e} | {} | {:.3e} | {} |",
                h.frame,
                h.distance,
                g(h.level),
                h.metrics.rmse_flake,
                levels.get(bi).map_or("-".into(), |l| l.to_string()),
                be,
                per.iter()
                    .map(|e| format!("{e:.2e}"))
                    .collect::<Vec<_>>()
                    .join(" | ")
            );
        }
        if lod.tracked {
            let _ = writeln!(
                md,
                "\nThe footprint rule picks the most accurate level in {agree} of {} frames; its error is {:.2}x the best level's (median).\n",
                hard.len(),
                super::median(excess)
            );
        } else {
            let _ = writeln!(md);
        }
        let _ = writeln!(
            md,
            "Time per frame with every flake at one level: {}.\n",
            levels
                .iter()
                .map(|&l| {
                    let s = lod.series(method, LodMode::Level(l));
                    format!(
                        "level {l} {}",
                        fmt_ms(s.iter().map(|r| r.render_ms).sum::<f64>() / s.len().max(1) as f64)
                    )
                })
                .collect::<Vec<_>>()
                .join(", ")
        );
        let _ = writeln!(
            md,
            "Switches of the unblended run after frame(s): {}.\n",
            if !lod.tracked {
                "not named (no tracked flake: add an `[[object]]` to follow one)".into()
            } else if sw.is_empty() {
                "none".into()
            } else {
                sw.iter()
                    .map(|&i| hard[i].frame.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        );
        let (largest, median) = if lod.tracked {
            (
                "largest light step at a switch",
                "median light step elsewhere",
            )
        } else {
            ("largest light step", "median light step")
        };
        table_head(
            md,
            &[
                "lod_blend",
                largest,
                median,
                "mean rmse",
                "time per frame",
                "cost vs no blending",
            ],
        );
        let base_ms = hard.iter().map(|r| r.render_ms).sum::<f64>() / hard.len().max(1) as f64;
        for (bi, &b) in blends.iter().enumerate() {
            let run = lod.series(method, LodMode::Blend(b));
            let (at, elsewhere) = if lod.tracked {
                popping(&run, &sw)
            } else {
                // No tracked flake: the largest step of any frame, and the median.
                let steps: Vec<f64> = run
                    .windows(2)
                    .filter_map(|w| light_step(w[0], w[1]))
                    .collect();
                (
                    steps.iter().copied().fold(0.0, f64::max),
                    super::median(steps),
                )
            };
            let t = run.iter().map(|r| r.render_ms).sum::<f64>() / run.len().max(1) as f64;
            let e = run.iter().map(|r| r.metrics.rmse_flake).sum::<f64>() / run.len().max(1) as f64;
            let _ = writeln!(
                md,
                "| {b} | {at:.4} | {elsewhere:.4} | {e:.3e} | {} | {:.2}x |",
                fmt_ms(t),
                t / base_ms.max(1e-9)
            );
            light_series.push(Series::new(
                format!("lod_blend {b}"),
                COLOURS[bi % COLOURS.len()],
                None,
                Line::Solid,
                run.iter()
                    .map(|r| (x_of(r), r.metrics.light_ratio))
                    .collect(),
            ));
        }
        // The step at each switch, per blend value.
        if !sw.is_empty() {
            let mut columns = vec!["switch (frames)".to_string(), "levels".to_string()];
            columns.extend(blends.iter().map(|b| format!("step at lod_blend {b}")));
            let _ = writeln!(md);
            table_head(md, &columns);
            for &i in &sw {
                let steps: Vec<String> = blends
                    .iter()
                    .map(|&b| {
                        let run = lod.series(method, LodMode::Blend(b));
                        match (run.get(i), run.get(i + 1)) {
                            (Some(a), Some(c)) => {
                                light_step(a, c).map_or("-".into(), |v| format!("{v:.4}"))
                            }
                            _ => "-".into(),
                        }
                    })
                    .collect();
                let _ = writeln!(
                    md,
                    "| {} to {} ({:.3} m) | {} to {} | {} |",
                    hard[i].frame,
                    hard[i + 1].frame,
                    hard[i + 1].distance,
                    g(hard[i].level),
                    g(hard[i + 1].level),
                    steps.join(" | ")
                );
            }
        }
        let _ = writeln!(md);
        let mut level_series: Vec<Series> = levels
            .iter()
            .enumerate()
            .map(|(li, &l)| {
                Series::new(
                    format!("level {l}"),
                    COLOURS[li % COLOURS.len()],
                    None,
                    Line::Solid,
                    lod.series(method, LodMode::Level(l))
                        .iter()
                        .map(|r| (x_of(r), r.metrics.rmse_flake))
                        .collect(),
                )
            })
            .collect();
        level_series.push(Series::new(
            "level chosen (footprint, lod_blend 0)",
            [0, 0, 0],
            None,
            Line::Dashed,
            hard.iter()
                .map(|r| (x_of(r), r.metrics.rmse_flake))
                .collect(),
        ));
        // The switches sit between the two frames' distances.
        let marks: Vec<f64> = sw
            .iter()
            .filter_map(|&i| Some((x_of(hard.get(i)?), x_of(hard.get(i + 1)?))))
            .map(|(a, b)| if x_log { (a * b).sqrt() } else { 0.5 * (a + b) })
            .collect();
        light_panels.push(Panel {
            title: name.to_string(),
            series: light_series,
            marks: marks.clone(),
        });
        level_panels.push(Panel {
            title: name.to_string(),
            series: level_series,
            marks,
        });
    }
    let x_axis = if lod.tracked {
        Axis::new("distance of the tracked flake (m)", x_log, Unit::Metres)
    } else {
        Axis::new("frame", false, Unit::Plain)
    };
    let columns = if light_panels.len() <= 3 { 1 } else { 2 };
    let rows = light_panels.len().div_ceil(columns).max(1) as u32;
    let figure = |title: &str, y: Axis, panels: Vec<Panel>| Figure {
        title: title.into(),
        x: x_axis.clone(),
        y,
        panels,
        columns,
        width: 1300,
        height: 90 + 290 * rows,
        marks_label: "level switch (lod_blend 0)".into(),
    };
    let light_y: Vec<f64> = light_panels
        .iter()
        .flat_map(|p| &p.series)
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .collect();
    figure(
        "Flake light over the reference's, per texture method",
        Axis::new(
            "light ratio (1 = the reference's)",
            spans_decades(light_y.into_iter()),
            Unit::Plain,
        ),
        light_panels,
    )
    .write(out, "lod_light")?;
    let level_y: Vec<f64> = level_panels
        .iter()
        .flat_map(|p| &p.series)
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .collect();
    figure(
        "Error of every level forced, and of the level chosen, per texture method",
        Axis::new(
            "RMSE over flake pixels",
            spans_decades(level_y.into_iter()),
            Unit::Plain,
        ),
        level_panels,
    )
    .write(out, "lod_levels")?;
    Ok(())
}

/// The gamma section and `gamma.csv`.
const GAMMA_HEADER: &str = "key,method,level,resolution,best_gamma,best_rmse,base_gamma,base_rmse,shared_gamma,shared_rmse";

fn write_gamma(
    md: &mut String,
    out: &Path,
    rows: &[GammaRow],
    key: &str,
    range: Option<(f32, f32)>,
) -> Result<()> {
    let mut csv = format!("{GAMMA_HEADER}\n");
    for r in rows {
        let _ = writeln!(
            csv,
            "{key},{},{},{},{},{},{},{},{},{}",
            method_name(r.method),
            r.level,
            r.resolution,
            g(r.best_gamma as f64),
            g(r.best_rmse),
            g(r.base_gamma as f64),
            g(r.base_rmse),
            g(r.shared_gamma as f64),
            g(r.shared_rmse)
        );
    }
    write_atomically(&out.join("gamma.csv"), csv.as_bytes())?;
    let _ = writeln!(md, "\n## Gamma\n");
    let _ = writeln!(md, "Every flake forced to one level; gamma searched (golden section on log gamma) for the least flake-pixel RMSE against the reference. `shared` is the one gamma (among the levels' best) with the least summed error over the levels.\n");
    table_head(
        md,
        &[
            "method",
            "level",
            "resolution",
            "best gamma",
            "rmse at best",
            "rmse at the scene's gamma",
            "rmse at the shared gamma",
            "shared costs",
        ],
    );
    let mut methods: Vec<Method> = Vec::new();
    // A best gamma at an end of the range searched may lie beyond it.
    let (lo, hi) = range.unwrap_or((0.0, f32::INFINITY));
    let at_end = |g: f32| g <= lo * 1.02 || g >= hi / 1.02;
    let mut ends = false;
    for r in rows {
        if !methods.contains(&r.method) {
            methods.push(r.method);
        }
        ends |= at_end(r.best_gamma);
        let _ = writeln!(
            md,
            "| {} | {} | {}^3 | {:.3}{} | {:.3e} | {:.3e} (gamma {}) | {:.3e} (gamma {:.3}) | {:+.1} % |",
            method_name(r.method),
            r.level,
            r.resolution,
            r.best_gamma,
            if at_end(r.best_gamma) { " *" } else { "" },
            r.best_rmse,
            r.base_rmse,
            r.base_gamma,
            r.shared_rmse,
            r.shared_gamma,
            100.0 * (r.shared_rmse / r.best_rmse.max(1e-30) - 1.0)
        );
    }
    if ends {
        let _ = writeln!(
            md,
            "\n\\* at an end of the range searched ([{lo}, {hi}], `[gamma] range`): the best may lie beyond it."
        );
    }
    let _ = writeln!(md);
    for m in methods {
        let sel: Vec<&GammaRow> = rows.iter().filter(|r| r.method == m).collect();
        let worst = sel
            .iter()
            .map(|r| r.shared_rmse / r.best_rmse.max(1e-30) - 1.0)
            .fold(0.0, f64::max);
        let (lo, hi) = sel.iter().fold((f32::INFINITY, 0.0f32), |(lo, hi), r| {
            (lo.min(r.best_gamma), hi.max(r.best_gamma))
        });
        let _ = writeln!(
            md,
            "- {}: best gammas from {lo:.3} to {hi:.3}; one gamma ({:.3}) {} every level (worst level {:+.1} % over its own best; serving means within 5 %).",
            method_name(m),
            sel.first().map_or(0.0, |r| r.shared_gamma),
            if worst <= 0.05 { "serves" } else { "does not serve" },
            100.0 * worst
        );
    }
    Ok(())
}

/// A number field of a CSV this module wrote: empty is NaN (no value, see [`g`]).
fn value(field: &str) -> Option<f64> {
    if field.is_empty() {
        Some(f64::NAN)
    } else {
        field.parse().ok()
    }
}

/// The data rows of `path` whose first field is `key`, if its header is `header`
/// and every row has that key (a table of one run).
fn keyed_rows(path: &Path, header: &str, key: &str) -> Option<Vec<Vec<String>>> {
    let text = crate::files::read_text_capped(path, crate::files::MAX_RESULT_BYTES).ok()?;
    let mut lines = text.lines();
    if lines.next()? != header || key.is_empty() {
        return None;
    }
    let n = header.split(',').count();
    let rows: Vec<Vec<String>> = lines.map(split_csv).collect();
    (!rows.is_empty() && rows.iter().all(|r| r.len() == n && r[0] == key)).then_some(rows)
}

fn method_of(name: &str) -> Option<Method> {
    METHODS.iter().find(|(n, _)| *n == name).map(|(_, m)| *m)
}

fn mode_of(label: &str) -> Option<LodMode> {
    if let Some(b) = label.strip_prefix("auto, lod_blend ") {
        return b.parse().ok().map(LodMode::Blend);
    }
    label
        .strip_prefix("level ")?
        .parse()
        .ok()
        .map(LodMode::Level)
}

/// The LOD tables a previous run with the same `key` wrote.
pub fn read_lod(path: &Path, key: &str) -> Option<LodTables> {
    let rows = keyed_rows(path, LOD_HEADER, key)?;
    let mut t = LodTables {
        rows: Vec::new(),
        tracked: rows[0][1] == "true",
    };
    for r in rows {
        let num = |i: usize| r[i].parse::<f64>().ok();
        t.rows.push(LodRow {
            method: method_of(&r[2])?,
            mode: mode_of(&r[3])?,
            frame: r[4].parse().ok()?,
            distance: num(5)?,
            level: num(6)?,
            metrics: ImageMetrics {
                rmse_flake: value(&r[7])?,
                psnr_flake: value(&r[8])?,
                light_ratio: value(&r[9])?,
                light: num(10)?,
                reference_light: num(11)?,
                ..Default::default()
            },
            render_ms: num(12)?,
        });
    }
    Some(t)
}

/// The gamma fit a previous run with the same `key` wrote.
pub fn read_gamma(path: &Path, key: &str) -> Option<Vec<GammaRow>> {
    keyed_rows(path, GAMMA_HEADER, key)?
        .into_iter()
        .map(|r| {
            Some(GammaRow {
                method: method_of(&r[1])?,
                level: r[2].parse().ok()?,
                resolution: r[3].parse().ok()?,
                best_gamma: value(&r[4])? as f32,
                best_rmse: value(&r[5])?,
                base_gamma: r[6].parse().ok()?,
                base_rmse: value(&r[7])?,
                shared_gamma: value(&r[8])? as f32,
                shared_rmse: value(&r[9])?,
            })
        })
        .collect()
}

const REFERENCE_HEADER: &str =
    "key,shadows,spp,frame_ms,rms_se,mean_se,max_se,se_near,se_mid,se_far";

/// [`REFERENCE_HEADER`] of a study that sweeps the shutter or the aperture.
const REFERENCE_HEADER_BLUR: &str =
    "key,shadows,shutter,aperture_f,spp,frame_ms,rms_se,mean_se,max_se,se_near,se_mid,se_far";

/// The scene columns of a reference's row: its shadow setting, and with `blur` its
/// shutter and aperture.
fn scene_fields(scene: &ReferenceKey, blur: bool) -> String {
    let [shadows, shutter, aperture] = scene.values();
    if blur {
        format!("{shadows},{shutter},{aperture}")
    } else {
        shadows
    }
}

/// `references.csv`: per reference its key, shadow setting (with `blur`, a study
/// sweeping the shutter or the aperture: also its shutter and aperture), spp, time
/// per frame and its own standard error ([`ReferenceRecord`]).
pub fn write_references(
    path: &Path,
    keys: &[(ReferenceKey, String)],
    records: &[ReferenceRecord],
    blur: bool,
) -> Result<()> {
    let header = if blur {
        REFERENCE_HEADER_BLUR
    } else {
        REFERENCE_HEADER
    };
    let mut csv = format!("{header}\n");
    for r in records {
        let key = keys
            .iter()
            .find(|(s, _)| *s == r.scene)
            .map_or("", |(_, k)| k.as_str());
        let buckets = r.bucket_se.map(|b| b.map_or("-".to_string(), g));
        let _ = writeln!(
            csv,
            "{key},{},{},{},{},{},{},{}",
            scene_fields(&r.scene, blur),
            r.spp,
            g(r.frame_ms),
            g(r.rms_se),
            g(r.mean_se),
            g(r.max_se),
            buckets.join(",")
        );
    }
    write_atomically(path, csv.as_bytes())
}

/// The references a previous run recorded, for the references still planned
/// (`blur`: as [`write_references`] writes them for a study sweeping the shutter or
/// the aperture).
pub fn read_references(
    path: &Path,
    keys: &[(ReferenceKey, String)],
    blur: bool,
) -> Vec<ReferenceRecord> {
    let Ok(text) = crate::files::read_text_capped(path, crate::files::MAX_RESULT_BYTES) else {
        return Vec::new();
    };
    let mut lines = text.lines();
    let (header, extra) = if blur {
        (REFERENCE_HEADER_BLUR, 2)
    } else {
        (REFERENCE_HEADER, 0)
    };
    if lines.next() != Some(header) {
        return Vec::new();
    }
    lines
        .filter_map(|l| {
            let mut f = split_csv(l);
            if f.len() != 10 + extra {
                return None;
            }
            // The scene's own columns out, the rest as without blur.
            let blur_fields: Vec<String> = f.drain(2..2 + extra).collect();
            let (shutter, aperture_f) = match blur_fields.as_slice() {
                [s, a] => (s.parse().ok()?, a.parse().ok()?),
                _ => (0.0, 0.0),
            };
            let scene = ReferenceKey {
                shadows: f[1] == "true",
                shutter,
                aperture_f,
            };
            // A planned reference of the same key and scene (without blur columns,
            // its shutter and aperture are the planned one's: the key covers them).
            let scene = keys
                .iter()
                .find(|(s, k)| *k == f[0] && s.shadows == scene.shadows && (!blur || *s == scene))
                .map(|(s, _)| *s)?;
            let num = |i: usize| f[i].parse::<f64>().ok();
            Some(ReferenceRecord {
                scene,
                spp: f[2].parse().ok()?,
                frame_ms: num(3)?,
                rms_se: value(&f[4])?,
                mean_se: value(&f[5])?,
                max_se: num(6)?,
                bucket_se: [num(7), num(8), num(9)],
            })
        })
        .collect()
}

/// One reference's frames for [`write_reference_error`]: (its scene, films,
/// backgrounds, variance of each pixel's mean, buckets), per frame.
pub type ReferenceFrames<'a> = (
    ReferenceKey,
    &'a [Film],
    &'a [Film],
    &'a [Vec<Vec3>],
    &'a [Vec<u8>],
);

/// `reference_error.csv`: every flake pixel of every reference frame with its
/// bucket and its standard error per channel (after the exposure); with `blur`, each
/// row names the reference's shutter and aperture after its shadow setting.
pub fn write_reference_error<'a>(
    path: &Path,
    references: impl Iterator<Item = ReferenceFrames<'a>>,
    first_frame: u32,
    exposure: f32,
    blur: bool,
) -> Result<()> {
    let mut csv = if blur {
        String::from("shadows,shutter,aperture_f,frame,x,y,bucket,se_r,se_g,se_b\n")
    } else {
        String::from("shadows,frame,x,y,bucket,se_r,se_g,se_b\n")
    };
    for (scene, films, backgrounds, variance, buckets) in references {
        let shadows = scene_fields(&scene, blur);
        for (j, ((f, b), (v, bk))) in films
            .iter()
            .zip(backgrounds)
            .zip(variance.iter().zip(buckets))
            .enumerate()
        {
            let shot = crate::metrics::Shot {
                pixels: &f.pixels,
                background: &b.pixels,
                width: f.width as usize,
            };
            for (i, var) in v.iter().enumerate() {
                if !crate::metrics::is_flake_pixel(shot, i, exposure) {
                    continue;
                }
                let w = f.width as usize;
                let bucket = bk
                    .get(i)
                    .and_then(|&b| crate::metrics::BUCKETS.get(b as usize))
                    .copied()
                    .unwrap_or("-");
                let se = var
                    .to_array()
                    .map(|c| g((c as f64).max(0.0).sqrt() * exposure as f64));
                let _ = writeln!(
                    csv,
                    "{shadows},{},{},{},{bucket},{}",
                    first_frame + j as u32,
                    i % w,
                    i / w,
                    se.join(",")
                );
            }
        }
    }
    write_atomically(path, csv.as_bytes())
}

/// A reference's bound: the smallest `rmse_flake` compared with it (and whose),
/// `standard_error_fraction` of it, and whether the reference's RMS standard error
/// is within it. `None` when no point was compared with it.
pub fn reference_bound<'a>(
    study: &StudyDesc,
    results: &'a [PointResult],
    r: &ReferenceRecord,
) -> Option<(f64, &'a PointResult, f64, bool)> {
    let columns = scene_columns();
    let values = r.scene.values();
    let smallest = results
        .iter()
        .filter(|p| {
            columns
                .iter()
                .zip(&values)
                .all(|(&c, v)| p.axes.get(c) == Some(v))
        })
        .filter(|p| p.metrics.rmse_flake.is_finite())
        .min_by(|a, b| a.metrics.rmse_flake.total_cmp(&b.metrics.rmse_flake))?;
    let bound = study.standard_error_fraction * smallest.metrics.rmse_flake;
    Some((
        smallest.metrics.rmse_flake,
        smallest,
        bound,
        r.rms_se <= bound,
    ))
}

/// One line per reference: its spp and time, its own error and its bound.
pub fn reference_lines(
    study: &StudyDesc,
    results: &[PointResult],
    refs: &[ReferenceRecord],
) -> Vec<String> {
    refs.iter()
        .map(|r| {
            let bound = match reference_bound(study, results, r) {
                Some((e, p, b, holds)) => format!(
                    "; bound {} x the smallest error compared ({e:.3e}, {}) = {b:.3e}: {}",
                    study.standard_error_fraction,
                    p.label,
                    if holds { "holds" } else { "does not hold" }
                ),
                None => "; no point compared with it".to_string(),
            };
            if r.rms_se.is_nan() {
                return format!(
                    "reference ({}): {} spp, {} per frame; its standard error: none (no flake pixels){bound}",
                    r.scene.describe(study.sweeps_blur()),
                    r.spp,
                    fmt_ms(r.frame_ms),
                );
            }
            format!(
                "reference ({}): {} spp, {} per frame; its standard error over flake pixels: RMS {:.3e} (mean {:.3e}, max {:.3e}){bound}",
                r.scene.describe(study.sweeps_blur()),
                r.spp,
                fmt_ms(r.frame_ms),
                r.rms_se,
                r.mean_se,
                r.max_se
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_keeps_the_lower_left_front() {
        let pts = [
            (1.0, 5.0),
            (2.0, 3.0),
            (3.0, 4.0),
            (4.0, 1.0),
            (2.0, 6.0),
            (f64::NAN, 0.0),
        ];
        assert_eq!(pareto(&pts), vec![0, 1, 3]);
    }

    #[test]
    fn interpolation_is_log_log_and_refuses_to_extrapolate() {
        let c = [(1.0, 1.0), (100.0, 0.01)];
        assert!((interpolate(&c, 10.0).unwrap() - 0.1).abs() < 1e-12);
        assert!(interpolate(&c, 1000.0).is_none());
    }

    #[test]
    fn every_axis_has_a_value_for_a_point_it_applies_to() {
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/study.toml");
        let study = crate::config::study::load_study(&file).unwrap();
        for method in [Method::Basic, Method::Improved] {
            let mut desc = crate::config::parse("", std::path::Path::new("s.toml")).unwrap();
            desc.texture.method = method;
            let point = Point {
                settings: Vec::new(),
                geometry_spp: None,
            };
            let values = axis_values(&study, &point, &desc);
            let named: Vec<&str> = AXES
                .iter()
                .filter(|a| a.name != "method")
                .map(|a| a.name)
                .collect();
            for (name, v) in named.iter().zip(&values) {
                let applies = AXES.iter().find(|a| a.name == *name).unwrap().applies;
                let here = match applies {
                    Applies::Basic => method == Method::Basic,
                    Applies::Improved => method == Method::Improved,
                    _ => true,
                };
                if here {
                    assert_ne!(v, "-", "{name} has no value for {method:?}");
                }
            }
        }
    }

    #[test]
    fn csv_fields_split_on_unquoted_commas() {
        assert_eq!(split_csv("a,\"b c, d\",3"), vec!["a", "b c, d", "3"]);
    }
}
