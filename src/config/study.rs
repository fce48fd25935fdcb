//! Study files: a scene, a reference, and the settings to sweep (`snowfall study`).
//!
//! ```toml
//! [study]
//! name = "methods"            # output under out/<name>/ (default: the file stem)
//! scene = "quickstart.toml"   # relative to this file
//! frames = "0..2"             # frames rendered at every point (Rust range, or K)
//! repeats = 3                 # timed runs per point (the median is reported)
//! errors = ["rmse_flake", "rmse_flake_4x4"]   # the errors plotted against time and bytes
//!
//! [reference]
//! spp = 1024                  # the geometry renderer's samples per pixel, or "auto"
//! standard_error_fraction = 0.25   # the bound on the reference's own error
//! # start_spp = 256, max_spp = 4096: where "auto" starts doubling, and its cap
//!
//! [base]                      # keys of the scene file, overriding it for every point
//! output = { width = 160, height = 90 }
//!
//! [sweep]                     # each axis: one value or an array of values
//! method = ["isotropic", "basic", "improved"]
//! resolution = [32, 64]
//! geometry_spp = [1, 4, 16]   # points of the geometry renderer
//!
//! [lod]                       # optional: per-frame level-of-detail analysis
//! blend = [0, 1]              # texture.lod_blend values compared
//!
//! [gamma]                     # optional: the best gamma per method and level
//! range = [0.05, 20]
//! ```
//!
//! Every axis value is written into the point's scene table at the axis's key and
//! validated by the scene schema, so a bad value is reported as the scene key it
//! sets, prefixed by the axis (`sweep.gamma[2]: shading.gamma: ...`).

use std::ops::Range;
use std::path::{Path, PathBuf};

use toml::{Table, Value};

use super::raw::{found, Choice, Float, Int, Name, Section};
use crate::error::{Error, Result};

/// Which points an axis varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Applies {
    /// Every texture (volume) point.
    Volume,
    /// Texture points of the basic type only.
    Basic,
    /// Texture points of the improved type only.
    Improved,
    /// Texture points and geometry points.
    Both,
}

/// A sweep axis: its name in `[sweep]`, the scene key it sets, the points it varies.
#[derive(Debug, Clone, Copy)]
pub struct Axis {
    pub name: &'static str,
    pub key: &'static str,
    pub applies: Applies,
    pub meaning: &'static str,
}

/// Every axis a study may sweep (besides `geometry_spp`), in CSV column order.
pub const AXES: &[Axis] = &[
    Axis {
        name: "method",
        key: "texture.method",
        applies: Applies::Volume,
        meaning: "the texture method",
    },
    Axis {
        name: "resolution",
        key: "texture.resolution",
        applies: Applies::Volume,
        meaning: "the finest grid resolution",
    },
    Axis {
        name: "lod_bias",
        key: "texture.lod_bias",
        applies: Applies::Volume,
        meaning: "the level bias",
    },
    Axis {
        name: "level",
        key: "texture.level",
        applies: Applies::Volume,
        meaning: "a level forced on every flake",
    },
    Axis {
        name: "lod_blend",
        key: "texture.lod_blend",
        applies: Applies::Volume,
        meaning: "the level blending band",
    },
    Axis {
        name: "calibration",
        key: "texture.calibration",
        applies: Applies::Volume,
        meaning: "the level calibration",
    },
    Axis {
        name: "orientations",
        key: "texture.orientations",
        applies: Applies::Basic,
        meaning: "the basic type's orientation count",
    },
    Axis {
        name: "interpolation",
        key: "texture.interpolation",
        applies: Applies::Basic,
        meaning: "the basic type's density interpolation",
    },
    Axis {
        name: "merge_angle_deg",
        key: "texture.merge_angle_deg",
        applies: Applies::Improved,
        meaning: "the improved type's merge angle",
    },
    Axis {
        name: "max_entries",
        key: "reduction.max_entries",
        applies: Applies::Improved,
        meaning: "the improved type's entries per voxel",
    },
    Axis {
        name: "kept_fraction",
        key: "reduction.kept_fraction",
        applies: Applies::Improved,
        meaning: "the improved type's kept area",
    },
    Axis {
        name: "gamma",
        key: "shading.gamma",
        applies: Applies::Volume,
        meaning: "the attenuation gamma",
    },
    Axis {
        name: "step",
        key: "texture.step",
        applies: Applies::Volume,
        meaning: "the marching step",
    },
    Axis {
        name: "shadows",
        key: "light.shadows",
        applies: Applies::Both,
        meaning: "flake-on-flake shadows",
    },
    Axis {
        name: "splat",
        key: "render.splat",
        applies: Applies::Volume,
        meaning: "splatting of widened flakes",
    },
    Axis {
        name: "min_transmittance",
        key: "render.min_transmittance",
        applies: Applies::Volume,
        meaning: "the early-termination threshold",
    },
    Axis {
        name: "shutter",
        key: "camera.shutter",
        applies: Applies::Both,
        meaning: "the open shutter (motion blur)",
    },
    Axis {
        name: "aperture_f",
        key: "camera.aperture_f",
        applies: Applies::Both,
        meaning: "the lens's f-number (depth of field)",
    },
    Axis {
        name: "max_blur_samples",
        key: "render.max_blur_samples",
        applies: Applies::Volume,
        meaning: "the most blur samples per pixel",
    },
    Axis {
        name: "blur_threshold",
        key: "render.blur_threshold",
        applies: Applies::Volume,
        meaning: "the analytic/sampled blur threshold",
    },
    Axis {
        name: "blur_sample_factor",
        key: "render.blur_sample_factor",
        applies: Applies::Volume,
        meaning: "the blur samples per pixel of blur",
    },
    Axis {
        name: "blur_analytic",
        key: "render.blur_analytic",
        applies: Applies::Volume,
        meaning: "the closed-form blur of widened flakes",
    },
    Axis {
        name: "far_medium",
        key: "render.far_medium",
        applies: Applies::Volume,
        meaning: "the far snow drawn as a medium",
    },
    Axis {
        name: "far_medium_flakes",
        key: "render.far_medium_flakes",
        applies: Applies::Volume,
        meaning: "the flakes per pixel where the far medium starts",
    },
];

/// The axes that change the scene itself, not only how the texture renderer draws
/// it: a point's reference (and its geometry points) take the point's values of
/// these, so that no point is compared with a reference of other shadows or another
/// blur.
pub const SCENE_AXES: &[&str] = &["shadows", "shutter", "aperture_f"];

/// An error a study plots against time and bytes (its Pareto fronts).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorMeasure {
    /// `rmse_flake`: per-pixel RMSE over the reference's flake pixels.
    RmseFlake,
    /// `rmse_flake` after averaging both images over 2 x 2, 4 x 4 or 8 x 8 pixels.
    RmseFlake2,
    RmseFlake4,
    RmseFlake8,
    /// `|light_ratio - 1|`: the bias of the flakes' light.
    LightError,
    /// `flicker`: the frame-to-frame change against the reference's (two frames or
    /// more).
    Flicker,
    /// `rmse_flake` over the pixels of one level bucket ([`crate::metrics::BUCKETS`]:
    /// near, mid, far).
    RmseNear,
    RmseMid,
    RmseFar,
}

/// Every error measure by its name in a study file (`study.errors`).
pub const ERROR_MEASURES: &[(&str, ErrorMeasure)] = &[
    ("rmse_flake", ErrorMeasure::RmseFlake),
    ("rmse_flake_2x2", ErrorMeasure::RmseFlake2),
    ("rmse_flake_4x4", ErrorMeasure::RmseFlake4),
    ("rmse_flake_8x8", ErrorMeasure::RmseFlake8),
    ("light_error", ErrorMeasure::LightError),
    ("flicker", ErrorMeasure::Flicker),
    ("rmse_flake_near", ErrorMeasure::RmseNear),
    ("rmse_flake_mid", ErrorMeasure::RmseMid),
    ("rmse_flake_far", ErrorMeasure::RmseFar),
];

impl ErrorMeasure {
    /// The name of the measure in a study file (and the CSV).
    pub fn name(self) -> &'static str {
        ERROR_MEASURES
            .iter()
            .find(|(_, e)| *e == self)
            .map_or("error", |(n, _)| n)
    }
}

/// `reference.spp` when the study file does not set it.
pub const DEFAULT_REFERENCE_SPP: u32 = 1024;

/// Most points a study may have (texture points plus geometry points).
pub const MAX_POINTS: usize = 2000;

/// A validated study file.
#[derive(Debug, Clone)]
pub struct StudyDesc {
    /// The study file.
    pub file: PathBuf,
    pub name: String,
    /// The scene file the study starts from.
    pub scene_file: PathBuf,
    /// The scene file's table with `[base]` merged over it.
    pub base: Table,
    /// Frames rendered at every point.
    pub frames: Range<u32>,
    /// Timed runs per point.
    pub repeats: u32,
    /// Samples per pixel of the reference (geometry renderer); with
    /// `reference_auto`, the count it starts from.
    pub reference_spp: u32,
    /// `reference.spp = "auto"`: the reference's spp is doubled until its RMS
    /// standard error over flake pixels is at most `standard_error_fraction` of the
    /// smallest `rmse_flake` compared with it (or `reference_max_spp` is reached).
    pub reference_auto: bool,
    /// `reference.max_spp`: the most `"auto"` doubles to.
    pub reference_max_spp: u32,
    /// `reference.standard_error_fraction`: the bound on the reference's RMS standard
    /// error, as a share of the smallest error compared (checked and reported in
    /// both modes; `"auto"` renders until it holds).
    pub standard_error_fraction: f64,
    /// Swept axes with their values, in [`AXES`] order; absent axes are not listed.
    pub sweep: Vec<(Axis, Vec<Value>)>,
    /// Samples per pixel of the geometry points (none: no geometry points).
    pub geometry_spp: Vec<u32>,
    /// `[lod]`: the `texture.lod_blend` values compared frame by frame.
    pub lod_blend: Option<Vec<f32>>,
    /// `[gamma]`: the range searched for the best gamma per method and level.
    pub gamma_range: Option<(f32, f32)>,
    /// `study.errors`: the errors plotted against time and bytes, each its own pair
    /// of plots.
    pub errors: Vec<ErrorMeasure>,
}

/// Reads and validates the study file at `path` and the scene it names. Every point's
/// scene is validated later by [`StudyDesc::point_desc`], before anything is rendered.
pub fn load_study(path: &Path) -> Result<StudyDesc> {
    let text = crate::files::read_text_capped(path, crate::files::MAX_CONFIG_BYTES)
        .map_err(|e| Error::input(format!("cannot read study file: {e}")).in_file(path))?;
    let table: Table =
        toml::from_str(&text).map_err(|e| super::syntax_error(&text, &e).in_file(path))?;
    build_study(&table, path).map_err(|e| e.in_file(path))
}

pub(crate) fn build_study(table: &Table, path: &Path) -> Result<StudyDesc> {
    let mut root = Section::root(table);
    let mut s = root.section("study")?;
    let name = s.get("name", super::default_name(path), &Name)?;
    if !s.has("scene") {
        return Err(s.error(
            "scene",
            "missing; allowed: the path of a scene file, relative to the study file",
        ));
    }
    let rel = s.get("scene", String::new(), &super::raw::Text)?;
    let base_dir = path.parent().unwrap_or(Path::new(""));
    let scene_file = base_dir.join(&rel);
    if let Some(why) = crate::files::not_a_file(&scene_file) {
        return Err(s.error(
            "scene",
            format!(
                "{:?} {why} (looked for {}); allowed: a scene file, relative to the study file",
                crate::error::clip(&rel),
                crate::error::clip_path(&scene_file)
            ),
        ));
    }
    let frames_text = s.get("frames", "0".to_string(), &super::raw::Text)?;
    let repeats = s.get("repeats", 3, &Int::range(1, 100))? as u32;
    let errors = error_list(&mut s)?;
    s.finish()?;

    let mut r = root.section("reference")?;
    let spp_range = Int::range(2, super::MAX_SPP as i64);
    let reference_auto = matches!(r.raw("spp"), Some(Value::String(a)) if a == "auto");
    let reference_spp = if reference_auto {
        r.get("start_spp", 256, &spp_range)? as u32
    } else {
        if r.has("spp") && !matches!(r.raw("spp"), Some(Value::Integer(_))) {
            let v = r.raw("spp").map_or(String::new(), found);
            return Err(r.error(
                "spp",
                format!(
                    "expected an integer from 2 to {} or \"auto\", found {v}",
                    super::MAX_SPP
                ),
            ));
        }
        for key in ["start_spp", "max_spp"] {
            if r.has(key) {
                return Err(r.error(key, "allowed only with spp = \"auto\""));
            }
        }
        r.get("spp", DEFAULT_REFERENCE_SPP as i64, &spp_range)? as u32
    };
    let reference_max_spp = if reference_auto {
        r.get("max_spp", super::MAX_SPP as i64, &spp_range)? as u32
    } else {
        super::MAX_SPP
    };
    if reference_auto && reference_max_spp < reference_spp {
        return Err(r.error(
            "max_spp",
            format!("{reference_max_spp} is below start_spp ({reference_spp}); allowed: at least start_spp"),
        ));
    }
    let standard_error_fraction = r.get(
        "standard_error_fraction",
        0.25,
        &Float::open_closed(0.0, 1.0),
    )? as f64;
    r.finish()?;

    // The scene, then [base] over it.
    let scene_text = crate::files::read_text_capped(&scene_file, crate::files::MAX_CONFIG_BYTES)
        .map_err(|e| Error::input(format!("cannot read scene file: {e}")).in_file(&scene_file))?;
    let mut base: Table = toml::from_str(&scene_text)
        .map_err(|e| super::syntax_error(&scene_text, &e).in_file(&scene_file))?;
    match root.raw("base") {
        None => {}
        Some(Value::Table(over)) => merge(&mut base, over),
        Some(v) => {
            return Err(Error::key(
                "base",
                format!("expected a table of scene keys, found {}", found(v)),
            ))
        }
    }
    // The base scene itself must be valid (errors name the study file's [base]).
    let scene_dir = scene_file.parent().unwrap_or(Path::new(""));
    let base_desc = super::build(&base, &super::default_name(&scene_file), scene_dir)
        .map_err(|e| prefix(e, "base (the scene with [base] over it)"))?;
    let frames = crate::frames::parse_range(
        &frames_text,
        base_desc.output.frames,
        crate::frames::RangeWords {
            flag: "study.frames",
            noun: "frame range",
            allowed: format!(
                "A..B with 0 <= A < B <= {0} (the scene has {0} frames), or one frame K",
                base_desc.output.frames
            ),
            beyond: "goes beyond the shot",
        },
    )?;

    let mut w = root.section("sweep")?;
    let mut sweep = Vec::new();
    for axis in AXES {
        let Some(v) = w.raw(axis.name) else { continue };
        let values = match v {
            Value::Array(items) if items.is_empty() => {
                return Err(w.error(
                    axis.name,
                    "an empty array; allowed: one value or an array of values",
                ))
            }
            Value::Array(items) => items.clone(),
            v => vec![v.clone()],
        };
        let stored: Vec<Stored> = values.iter().map(|v| Stored::of(axis.name, v)).collect();
        if let Some((i, j)) = first_repeat(&stored) {
            return Err(w.error(axis.name, repeat_message(&values, i, j)));
        }
        sweep.push((*axis, values));
    }
    let spp_values = match w.raw("geometry_spp") {
        Some(Value::Array(items)) => items.clone(),
        _ => Vec::new(),
    };
    let geometry_spp: Vec<u32> = w
        .list(
            "geometry_spp",
            Vec::new(),
            64,
            &Int::range(1, super::MAX_SPP as i64),
        )?
        .into_iter()
        .map(|n| n as u32)
        .collect();
    if let Some((i, j)) = first_repeat(&geometry_spp) {
        return Err(w.error("geometry_spp", repeat_message(&spp_values, i, j)));
    }
    w.finish()?;

    let lod_blend = if root.has("lod") {
        let mut l = root.section("lod")?;
        let v = l.list(
            "blend",
            vec![0.0, 1.0],
            8,
            &Float::closed(0.0, 1.0).unit("levels"),
        )?;
        if let Some((i, j)) = first_repeat(&v) {
            let items = match l.raw("blend") {
                Some(Value::Array(items)) => items.clone(),
                _ => Vec::new(),
            };
            return Err(l.error("blend", repeat_message(&items, i, j)));
        }
        l.finish()?;
        Some(v)
    } else {
        None
    };
    let gamma_range = if root.has("gamma") {
        let mut g = root.section("gamma")?;
        let (lo, hi) = g.pair(
            "range",
            ["lo", "hi"],
            (0.05, 20.0),
            &Float::closed(1e-4, 1e4),
        )?;
        g.finish()?;
        if lo >= hi {
            return Err(Error::key(
                "gamma.range",
                format!("[{lo}, {hi}]; allowed: [lo, hi] with lo < hi"),
            ));
        }
        Some((lo, hi))
    } else {
        None
    };
    root.finish()?;
    let study = StudyDesc {
        file: path.to_path_buf(),
        name,
        scene_file,
        base,
        frames,
        repeats,
        reference_spp,
        reference_auto,
        reference_max_spp,
        standard_error_fraction,
        sweep,
        geometry_spp,
        lod_blend,
        gamma_range,
        errors,
    };
    // Every point must be a valid scene: checked now, before anything runs. The count
    // first, without making the points (a product of long axes overflows memory).
    let count = study.point_count();
    if count > MAX_POINTS {
        return Err(Error::key(
            "sweep",
            format!(
                "{} points; allowed: at most {MAX_POINTS} (sweep fewer values)",
                if count == usize::MAX {
                    "more than 2^64".to_string()
                } else {
                    count.to_string()
                }
            ),
        ));
    }
    let points = study.points();
    for p in &points {
        study.point_desc(p)?;
    }
    Ok(study)
}

/// `errors` of a `[study]` or `[select]` table: each measure at most once; default
/// `rmse_flake` and `rmse_flake_4x4`.
pub(crate) fn error_list(s: &mut Section) -> Result<Vec<ErrorMeasure>> {
    let errors = s.list(
        "errors",
        vec![ErrorMeasure::RmseFlake, ErrorMeasure::RmseFlake4],
        ERROR_MEASURES.len(),
        &Choice(ERROR_MEASURES),
    )?;
    if let Some(i) = (1..errors.len()).find(|&i| errors[..i].contains(&errors[i])) {
        return Err(s.error(
            "errors",
            format!(
                "lists \"{}\" twice; allowed: each error at most once",
                errors[i].name()
            ),
        ));
    }
    Ok(errors)
}

/// `error` with `what: ` before its location.
pub(crate) fn prefix(mut e: Error, what: &str) -> Error {
    e.location = Some(match e.location.take() {
        Some(l) => format!("{what}: {l}"),
        None => what.to_string(),
    });
    e.file = None;
    e
}

/// Merges `over` into `base`: tables key by key, every other value replaced.
pub fn merge(base: &mut Table, over: &Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// Sets the dotted `key` of `table` to `value`, making tables on the way.
pub fn set_key(table: &mut Table, key: &str, value: Value) {
    let mut t = table;
    let mut parts = key.split('.').peekable();
    while let Some(part) = parts.next() {
        if parts.peek().is_none() {
            t.insert(part.to_string(), value);
            return;
        }
        let entry = t
            .entry(part.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        if !entry.is_table() {
            *entry = Value::Table(Table::new());
        }
        let Value::Table(next) = entry else { return };
        t = next;
    }
}

/// One point of a study: the values it sets (axis index into `StudyDesc::sweep`,
/// value index), or a geometry point.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// `(sweep index, value index)` of every axis this point sets.
    pub settings: Vec<(usize, usize)>,
    /// `Some(spp)`: a geometry point.
    pub geometry_spp: Option<u32>,
}

/// A sweep value as the scene stores it, for finding repeats whatever their spelling:
/// a number of a float key as the 32-bit float it becomes (`0.1` and `0.10000000001`
/// are one value, and so are `1` and `1.0`), an integer as itself, and for the keys
/// that take one value or an array of per-level values (`method`, `orientations`,
/// `max_entries`) a one-element array as its element and an array without the
/// repeats of its last value, which serves every coarser level anyway. A number that
/// is no 32-bit float keeps its spelling: it is refused as out of range later.
#[derive(Debug, Clone, PartialEq)]
enum Stored {
    Float(f32),
    Int(i64),
    Text(String),
    Bool(bool),
    Array(Vec<Stored>),
    Other(String),
}

impl Stored {
    fn of(axis: &str, v: &Value) -> Stored {
        const FLOAT_AXES: &[&str] = &[
            "lod_bias",
            "lod_blend",
            "merge_angle_deg",
            "kept_fraction",
            "gamma",
            "step",
            "min_transmittance",
            "shutter",
            "aperture_f",
            "blur_threshold",
            "blur_sample_factor",
            "far_medium_flakes",
        ];
        const LIST_AXES: &[&str] = &["method", "orientations", "max_entries"];
        let float = FLOAT_AXES.contains(&axis);
        let as_f32 = |x: f64| {
            let f = x as f32;
            if f.is_finite() {
                Stored::Float(f + 0.0)
            } else {
                Stored::Other(x.to_string())
            }
        };
        match v {
            Value::Float(x) if float => as_f32(*x),
            Value::Integer(i) if float => as_f32(*i as f64),
            Value::Float(x) => Stored::Other(x.to_string()),
            Value::Integer(i) => Stored::Int(*i),
            Value::String(s) => Stored::Text(s.clone()),
            Value::Boolean(b) => Stored::Bool(*b),
            Value::Array(items) => {
                let mut all: Vec<Stored> = items.iter().map(|x| Stored::of(axis, x)).collect();
                if LIST_AXES.contains(&axis) && axis != "method" {
                    while all.len() > 1 && all[all.len() - 1] == all[all.len() - 2] {
                        all.pop();
                    }
                }
                if LIST_AXES.contains(&axis) && all.len() == 1 {
                    return all.remove(0);
                }
                Stored::Array(all)
            }
            v => Stored::Other(value_label(v)),
        }
    }
}

/// The first pair of indices `(i, j)`, `i < j`, of equal values.
fn first_repeat<T: PartialEq>(values: &[T]) -> Option<(usize, usize)> {
    (1..values.len()).find_map(|j| (0..j).find(|&i| values[i] == values[j]).map(|i| (i, j)))
}

/// The error of values `i` and `j` of an axis that the scene stores as one.
fn repeat_message(values: &[Value], i: usize, j: usize) -> String {
    let label = |k: usize| values.get(k).map_or_else(String::new, value_label);
    let (a, b) = (label(i), label(j));
    let spelled = if a == b {
        String::new()
    } else {
        format!(" ({a} and {b} are one value as the scene stores it)")
    };
    format!("lists {a} twice, at [{i}] and [{j}]{spelled}; allowed: each value at most once")
}

/// A TOML value as a short label (`32`, `improved`, `[6, 24]`).
pub fn value_label(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Array(items) => {
            let parts: Vec<String> = items.iter().map(value_label).collect();
            format!("[{}]", parts.join(" "))
        }
        Value::Integer(i) => i.to_string(),
        Value::Float(f) => f.to_string(),
        Value::Boolean(b) => b.to_string(),
        v => super::raw::found(v),
    }
}

impl StudyDesc {
    /// The methods the texture points use: the swept ones, else the base scene's.
    fn method_values(&self) -> Vec<Option<usize>> {
        match self.sweep.iter().position(|(a, _)| a.name == "method") {
            Some(i) => (0..self.sweep[i].1.len()).map(Some).collect(),
            None => vec![None],
        }
    }

    /// The method a texture point with `method` (value index into the method axis)
    /// uses.
    fn method_of(&self, method: Option<usize>) -> Option<crate::config::Method> {
        let value = match method {
            Some(v) => {
                let i = self.sweep.iter().position(|(a, _)| a.name == "method")?;
                self.sweep[i].1[v].clone()
            }
            None => {
                let t = self.base.get("texture").and_then(|t| t.get("method"));
                match t {
                    Some(Value::Array(a)) => a.first()?.clone(),
                    Some(v) => v.clone(),
                    None => Value::String(super::method_name(super::DEFAULT_METHOD).into()),
                }
            }
        };
        let name = value.as_str()?;
        super::METHODS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, m)| *m)
    }

    /// How many points [`StudyDesc::points`] makes (`usize::MAX` if that overflows).
    pub fn point_count(&self) -> usize {
        use crate::config::Method;
        let method_axis = self.sweep.iter().position(|(a, _)| a.name == "method");
        let mut total: usize = 0;
        for m in self.method_values() {
            let method = self.method_of(m);
            let mut n: usize = 1;
            for (i, (axis, values)) in self.sweep.iter().enumerate() {
                let applies = Some(i) != method_axis
                    && match axis.applies {
                        Applies::Volume | Applies::Both => true,
                        Applies::Basic => method == Some(Method::Basic),
                        Applies::Improved => method == Some(Method::Improved),
                    };
                if applies {
                    n = n.saturating_mul(values.len());
                }
            }
            total = total.saturating_add(n);
        }
        let scenes = self
            .scene_axes()
            .iter()
            .fold(1usize, |n, &i| n.saturating_mul(self.sweep[i].1.len()));
        total.saturating_add(self.geometry_spp.len().saturating_mul(scenes))
    }

    /// The sweep indices of the swept scene axes ([`SCENE_AXES`]), in sweep order.
    pub fn scene_axes(&self) -> Vec<usize> {
        (0..self.sweep.len())
            .filter(|&i| SCENE_AXES.contains(&self.sweep[i].0.name))
            .collect()
    }

    /// Whether the study sweeps a blur axis of the scene (`shutter` or
    /// `aperture_f`): its references are then listed with their blur too.
    pub fn sweeps_blur(&self) -> bool {
        self.sweep
            .iter()
            .any(|(a, _)| SCENE_AXES.contains(&a.name) && a.name != "shadows")
    }

    /// The study's own scene for the level-of-detail tables and the gamma fit: the
    /// scene file with `[base]` and every axis that has one value, or (the scene
    /// axes: shadows, shutter, aperture) its first value; a texture scene.
    pub fn base_point(&self) -> Point {
        let settings = self
            .sweep
            .iter()
            .enumerate()
            .filter(|(_, (a, v))| v.len() == 1 || SCENE_AXES.contains(&a.name))
            .filter(|(_, (a, _))| a.name != "method")
            .map(|(i, _)| (i, 0))
            .collect();
        Point {
            settings,
            geometry_spp: None,
        }
    }

    /// Every point, in a fixed order: per method, the product of the axes that apply
    /// to it (last axis fastest); then the geometry points (spp, then the product of
    /// the scene axes: shadows, shutter, aperture, last fastest).
    pub fn points(&self) -> Vec<Point> {
        use crate::config::Method;
        let mut points = Vec::new();
        let method_axis = self.sweep.iter().position(|(a, _)| a.name == "method");
        for m in self.method_values() {
            let method = self.method_of(m);
            let axes: Vec<usize> = (0..self.sweep.len())
                .filter(|&i| Some(i) != method_axis)
                .filter(|&i| match self.sweep[i].0.applies {
                    Applies::Volume | Applies::Both => true,
                    Applies::Basic => method == Some(Method::Basic),
                    Applies::Improved => method == Some(Method::Improved),
                })
                .collect();
            for combo in product(
                &axes
                    .iter()
                    .map(|&i| self.sweep[i].1.len())
                    .collect::<Vec<_>>(),
            ) {
                let mut settings: Vec<(usize, usize)> = Vec::new();
                if let (Some(ai), Some(v)) = (method_axis, m) {
                    settings.push((ai, v));
                }
                settings.extend(axes.iter().zip(combo).map(|(&a, v)| (a, v)));
                settings.sort_unstable();
                points.push(Point {
                    settings,
                    geometry_spp: None,
                });
            }
        }
        let scene = self.scene_axes();
        let sizes: Vec<usize> = scene.iter().map(|&i| self.sweep[i].1.len()).collect();
        for &spp in &self.geometry_spp {
            for combo in product(&sizes) {
                points.push(Point {
                    settings: scene.iter().copied().zip(combo).collect(),
                    geometry_spp: Some(spp),
                });
            }
        }
        points
    }

    /// The scene table of `point`.
    pub fn point_table(&self, point: &Point) -> Table {
        let mut t = self.base.clone();
        for &(a, v) in &point.settings {
            let (axis, values) = &self.sweep[a];
            set_key(&mut t, axis.key, values[v].clone());
        }
        match point.geometry_spp {
            Some(spp) => {
                set_key(&mut t, "render.renderer", Value::String("geometry".into()));
                set_key(&mut t, "render.spp", Value::Integer(spp as i64));
            }
            None => {
                set_key(&mut t, "render.renderer", Value::String("volume".into()));
            }
        }
        t
    }

    /// The validated scene of `point`; errors name the axis values that made it.
    pub fn point_desc(&self, point: &Point) -> Result<crate::config::SceneDesc> {
        let t = self.point_table(point);
        let dir = self.scene_file.parent().unwrap_or(Path::new(""));
        let mut desc =
            super::build(&t, &super::default_name(&self.scene_file), dir).map_err(|e| {
                let at: Vec<String> = point
                    .settings
                    .iter()
                    .map(|&(a, v)| format!("sweep.{}[{v}]", self.sweep[a].0.name))
                    .collect();
                let what = if at.is_empty() {
                    "the point".to_string()
                } else {
                    format!("the point {}", at.join(", "))
                };
                prefix(e, &what)
            })?;
        // A point renders one method.
        desc.texture.methods.truncate(1);
        Ok(desc)
    }

    /// The reference scene for `point` (geometry, `reference.spp`, the point's
    /// values of the scene axes: its shadows, shutter and aperture).
    pub fn reference_desc(&self, point: &Point) -> Result<crate::config::SceneDesc> {
        let p = Point {
            settings: point
                .settings
                .iter()
                .filter(|&&(a, _)| SCENE_AXES.contains(&self.sweep[a].0.name))
                .copied()
                .collect(),
            geometry_spp: Some(self.reference_spp),
        };
        self.point_desc(&p)
    }

    /// A short label: the method (or `geometry`), then every axis with several values.
    pub fn label(&self, point: &Point) -> String {
        let mut parts = Vec::new();
        match point.geometry_spp {
            Some(spp) => parts.push(format!("geometry spp={spp}")),
            None => {
                let m = self.method_of(
                    point
                        .settings
                        .iter()
                        .find(|&&(a, _)| self.sweep[a].0.name == "method")
                        .map(|&(_, v)| v),
                );
                parts.push(m.map_or("?", super::method_name).to_string());
            }
        }
        for &(a, v) in &point.settings {
            let (axis, values) = &self.sweep[a];
            if axis.name == "method" || values.len() < 2 {
                continue;
            }
            parts.push(format!("{}={}", axis.name, value_label(&values[v])));
        }
        parts.join(" ")
    }
}

/// Every combination of indices below `sizes` (last fastest); one empty combination
/// for no sizes.
fn product(sizes: &[usize]) -> Vec<Vec<usize>> {
    let mut out = vec![Vec::new()];
    for &n in sizes {
        let mut next = Vec::with_capacity(out.len() * n);
        for c in &out {
            for v in 0..n {
                let mut c = c.clone();
                c.push(v);
                next.push(c);
            }
        }
        out = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn study(text: &str) -> Result<StudyDesc> {
        // A folder of its own per call: tests run in parallel, and a shared study file
        // (once named by the text's length) or scene file could be read while another
        // call rewrote it.
        static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir =
            std::env::temp_dir().join(format!("snowfall-study-cfg-{}-{n}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("scene.toml"),
            "[output]\nwidth = 32\nheight = 18\n",
        )
        .unwrap();
        let path = dir.join("s.toml");
        std::fs::write(&path, text).unwrap();
        load_study(&path)
    }

    #[test]
    fn points_cover_the_product_with_method_specific_axes() {
        let s = study(
            r#"
[study]
scene = "scene.toml"
[sweep]
method = ["isotropic", "basic", "improved"]
resolution = [16, 32]
orientations = [6, 24, 96]
max_entries = [4, 32]
geometry_spp = [1, 4]
shadows = [false, true]
"#,
        )
        .unwrap();
        let points = s.points();
        // isotropic 2 x 2, basic 2 x 3 x 2, improved 2 x 2 x 2, geometry 2 x 2.
        assert_eq!(points.len(), 4 + 12 + 8 + 4);
        let labels: Vec<String> = points.iter().map(|p| s.label(p)).collect();
        assert_eq!(labels[0], "isotropic resolution=16 shadows=false");
        assert!(labels.contains(&"basic resolution=32 orientations=96 shadows=true".to_string()));
        assert_eq!(labels.last().unwrap(), "geometry spp=4 shadows=true");
        let d = s.point_desc(&points[5]).unwrap();
        assert_eq!(d.texture.method, crate::config::Method::Basic);
        let g = s.point_desc(points.last().unwrap()).unwrap();
        assert_eq!(
            (g.render.renderer, g.render.spp),
            (crate::config::Renderer::Geometry, 4)
        );
        assert!(g.light.shadows);
        let r = s.reference_desc(&points[1]).unwrap();
        assert_eq!(r.render.spp, DEFAULT_REFERENCE_SPP);
        assert!(r.light.shadows);
        assert!(!s.reference_auto && s.standard_error_fraction == 0.25);
    }

    #[test]
    fn references_and_geometry_points_take_the_points_blur() {
        let s = study(
            r#"
[study]
scene = "scene.toml"
[sweep]
method = "isotropic"
shutter = [0, 0.5]
aperture_f = [0, 8]
max_blur_samples = [4, 16]
blur_threshold = 0.5
blur_sample_factor = 2
blur_analytic = [true, false]
shadows = [false, true]
geometry_spp = 4
"#,
        )
        .unwrap();
        assert!(s.sweeps_blur());
        let points = s.points();
        // Texture: 2 shutters x 2 apertures x 2 max samples x 2 analytic x 2 shadows;
        // geometry: 2 shadows x 2 shutters x 2 apertures.
        assert_eq!(points.len(), 32 + 8);
        assert_eq!(s.point_count(), points.len());
        let geometry: Vec<String> = points[32..].iter().map(|p| s.label(p)).collect();
        assert_eq!(
            geometry[..3],
            [
                "geometry spp=4 shadows=false shutter=0 aperture_f=0",
                "geometry spp=4 shadows=false shutter=0 aperture_f=8",
                "geometry spp=4 shadows=false shutter=0.5 aperture_f=0",
            ]
        );
        for p in &points {
            let d = s.point_desc(p).unwrap();
            let r = s.reference_desc(p).unwrap();
            assert_eq!(r.render.renderer, crate::config::Renderer::Geometry);
            assert_eq!(
                (r.light.shadows, r.camera.shutter, r.camera.aperture_f),
                (d.light.shadows, d.camera.shutter, d.camera.aperture_f),
                "{}",
                s.label(p)
            );
            // The texture renderer's own blur settings stay the base's.
            assert_eq!(r.render.max_blur_samples, 16);
            assert!(r.render.blur_analytic);
        }
        let d = s.point_desc(&points[0]).unwrap();
        assert_eq!(
            (d.render.blur_threshold, d.render.blur_sample_factor),
            (0.5, 2.0)
        );
        let b = s.point_desc(&s.base_point()).unwrap();
        assert_eq!((b.camera.shutter, b.camera.aperture_f), (0.0, 0.0));
        // Without a blur axis the plan is what it was: geometry per shadows only.
        let s = study("[study]\nscene = \"scene.toml\"\n[sweep]\nshadows = [false, true]\ngeometry_spp = [1, 2]\n").unwrap();
        assert!(!s.sweeps_blur());
        let labels: Vec<String> = s.points().iter().map(|p| s.label(p)).collect();
        assert_eq!(
            labels[2..],
            [
                "geometry spp=1 shadows=false",
                "geometry spp=1 shadows=true",
                "geometry spp=2 shadows=false",
                "geometry spp=2 shadows=true"
            ]
        );
        // Blur values are compared as stored.
        let e = study("[study]\nscene = \"scene.toml\"\n[sweep]\nshutter = [0.5, 0.50000001]\n")
            .unwrap_err();
        assert!(e.to_string().contains("twice"), "{e}");
        let e =
            study("[study]\nscene = \"scene.toml\"\n[sweep]\naperture_f = [8, 8.0]\n").unwrap_err();
        assert!(e.to_string().contains("twice"), "{e}");
    }

    #[test]
    fn the_reference_is_a_count_or_auto() {
        let s = study("[study]\nscene = \"scene.toml\"\n[reference]\nspp = \"auto\"\nstart_spp = 16\nmax_spp = 256\nstandard_error_fraction = 0.1\n").unwrap();
        assert!(s.reference_auto);
        assert_eq!((s.reference_spp, s.reference_max_spp), (16, 256));
        assert!((s.standard_error_fraction - 0.1).abs() < 1e-7);
        let s = study("[study]\nscene = \"scene.toml\"\n[reference]\nspp = \"auto\"\n").unwrap();
        assert_eq!(
            (s.reference_spp, s.reference_max_spp),
            (256, crate::config::MAX_SPP)
        );
        for (text, key) in [
            ("spp = \"many\"", "reference.spp"),
            ("spp = 1", "reference.spp"),
            ("spp = 2.5", "reference.spp"),
            ("spp = 64\nmax_spp = 128", "reference.max_spp"),
            (
                "spp = \"auto\"\nstart_spp = 512\nmax_spp = 256",
                "reference.max_spp",
            ),
            (
                "standard_error_fraction = 0",
                "reference.standard_error_fraction",
            ),
            (
                "standard_error_fracton = 0.5",
                "did you mean `standard_error_fraction`",
            ),
        ] {
            let e = study(&format!(
                "[study]\nscene = \"scene.toml\"\n[reference]\n{text}\n"
            ))
            .unwrap_err();
            assert!(e.to_string().contains(key), "{text}: {e}");
            assert_eq!(e.exit_code(), 2);
        }
        let s = study(
            "[study]\nscene = \"scene.toml\"\nerrors = [\"rmse_flake_far\", \"rmse_flake_near\"]\n",
        )
        .unwrap();
        assert_eq!(s.errors, [ErrorMeasure::RmseFar, ErrorMeasure::RmseNear]);
    }

    #[test]
    fn bad_values_name_the_axis_and_the_key() {
        let e = study("[study]\nscene = \"scene.toml\"\n[sweep]\ngamma = [1, -2]\n").unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("sweep.gamma[1]") && m.contains("shading.gamma"),
            "{m}"
        );
        let e = study("[study]\nscene = \"nope.toml\"\n").unwrap_err();
        assert!(e.to_string().contains("study.scene"), "{e}");
        let e = study("[study]\nscene = \"scene.toml\"\n[sweep]\ngama = 1\n").unwrap_err();
        assert!(e.to_string().contains("did you mean `gamma`"), "{e}");
        let e = study("[study]\nscene = \"scene.toml\"\nframes = \"0..99\"\n").unwrap_err();
        assert!(e.to_string().contains("study.frames"), "{e}");
        let e =
            study("[study]\nscene = \"scene.toml\"\n[base]\noutput = { widht = 3 }\n").unwrap_err();
        assert!(e.to_string().contains("output.widht"), "{e}");
        assert_eq!(e.exit_code(), 2);
        let e = study("[study]\nscene = \"scene.toml\"\n[sweep]\ngamma = [1, 1.0]\n").unwrap_err();
        assert!(e.to_string().contains("twice"), "{e}");
        // Repeats whatever their spelling, compared as the scene stores them.
        for (sweep, key, at) in [
            ("gamma = [0.1, 0.10000000001]", "sweep.gamma", "[0] and [1]"),
            (
                "gamma = [0.5, 2, 1e-9, 2.0000000001]",
                "sweep.gamma",
                "[1] and [3]",
            ),
            ("step = [0.5, 0.50000001]", "sweep.step", "[0] and [1]"),
            ("lod_bias = [-0.0, 0]", "sweep.lod_bias", "[0] and [1]"),
            ("geometry_spp = [4, 4]", "sweep.geometry_spp", "[0] and [1]"),
            (
                "geometry_spp = [1, 4, 2, 4]",
                "sweep.geometry_spp",
                "[1] and [3]",
            ),
            (
                "resolution = [16, 8, 16]",
                "sweep.resolution",
                "[0] and [2]",
            ),
            (
                "method = [\"basic\", [\"basic\"]]",
                "sweep.method",
                "[0] and [1]",
            ),
            (
                "orientations = [24, [24, 24]]",
                "sweep.orientations",
                "[0] and [1]",
            ),
            (
                "max_entries = [[8, 4], [8, 4, 4]]",
                "sweep.max_entries",
                "[0] and [1]",
            ),
            ("shadows = [true, true]", "sweep.shadows", "[0] and [1]"),
        ] {
            let e = study(&format!(
                "[study]\nscene = \"scene.toml\"\n[sweep]\n{sweep}\n"
            ))
            .unwrap_err();
            let m = e.to_string();
            assert!(
                m.contains(key) && m.contains("twice") && m.contains(at) && !m.contains('\n'),
                "{sweep}: {m}"
            );
            assert_eq!(e.exit_code(), 2, "{sweep}");
        }
        let e = study("[study]\nscene = \"scene.toml\"\n[lod]\nblend = [0.25, 0.250000001]\n")
            .unwrap_err();
        assert!(e.to_string().contains("lod.blend"), "{e}");
        // Values apart as 32-bit floats, or numbers too large for one, are not repeats.
        study("[study]\nscene = \"scene.toml\"\n[sweep]\ngamma = [0.1, 0.1000001]\n").unwrap();
        study("[study]\nscene = \"scene.toml\"\n[sweep]\norientations = [24, [24, 6]]\nmethod = \"basic\"\n").unwrap();
        // 1e12 combinations are refused by their count, without making them.
        let long: Vec<String> = (1..=100).map(|i| format!("{}", i as f64 * 0.01)).collect();
        let axes = [
            "gamma",
            "step",
            "lod_bias",
            "lod_blend",
            "merge_angle_deg",
            "kept_fraction",
        ];
        let mut text =
            "[study]\nscene = \"scene.toml\"\n[sweep]\nmethod = \"improved\"\n".to_string();
        for a in axes {
            text += &format!("{a} = [{}]\n", long.join(", "));
        }
        let e = study(&text).unwrap_err();
        assert!(e.to_string().contains("points; allowed: at most"), "{e}");
    }
}
