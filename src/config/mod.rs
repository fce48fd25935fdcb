//! Configuration: a scene file in TOML, read and checked into a [`SceneDesc`].
//!
//! Two stages. `raw` walks the parsed `toml::Table` with typed getters that know what
//! each value may be; `build` below is the schema, one getter call per key with its
//! default and allowed range, followed by the checks that involve several keys (the
//! camera frame, `far > near`, ordered ranges, a non-zero mix). The renderer only ever
//! sees the validated [`SceneDesc`]. Every key is optional and an empty file is a valid
//! scene; unknown keys and sections are errors. Each error is one line naming the file,
//! the dotted key, the value found and what is allowed, e.g.
//!
//! ```text
//! configs/x.toml: camera.fov_deg: 0 is out of range; allowed: a number of degrees in [0.01, 179]
//! ```
//!
//! The full list of keys is in `docs/config.md`, generated from this schema by
//! [`mod@reference`]. A small scene:
//!
//! ```toml
//! [scene]
//! name = "flurry"
//! seed = 7
//!
//! [output]
//! width = 1280
//! height = 720
//!
//! [camera]
//! position = [0, 1.5, 0]
//! target = [0, 1.5, 1]
//! fov_deg = 40
//!
//! [snow]
//! density = 400
//! mix = { dendrite = 0.5, plate = 0.5 }
//!
//! [snow.dendrite]
//! branches = [3, 6]
//!
//! [texture]
//! method = "isotropic"
//! resolution = 64
//! ```

mod desc;
mod raw;
pub mod reference;
pub mod select;
pub mod study;
#[cfg(test)]
mod tests;

use std::path::Path;

use glam::{DVec3, Vec3};

pub use desc::*;

use crate::error::{Error, Result};
use raw::{Bool, Choice, Float, Int, Name, Pattern, Section, Text};

/// Every texture method by its name in the file: the one list that `texture.method`,
/// messages and [`method_name`] read.
pub const METHODS: &[(&str, Method)] = &[
    ("isotropic", Method::Isotropic),
    ("basic", Method::Basic),
    ("improved", Method::Improved),
];

/// The defaults that `configs/defaults-study.toml` and
/// `configs/defaults-gamma-study.toml` chose out of sample (docs/studies.md, "The
/// defaults, chosen out of sample"): the texture method, the level bias and gamma.
pub const DEFAULT_METHOD: Method = Method::Improved;
pub const DEFAULT_LOD_BIAS: f32 = -1.0;
pub const DEFAULT_GAMMA: f32 = 0.3;
/// Default `render.min_transmittance`: a camera ray of the volume renderer stops
/// once it lets less than this fraction of the light behind through.
pub const DEFAULT_MIN_TRANSMITTANCE: f32 = 1e-3;
/// Default `render.far_medium_flakes`: the far medium starts where a pixel's
/// footprint holds this many flakes, expected, over one octave of depth.
pub const DEFAULT_FAR_MEDIUM_FLAKES: f32 = 2.0;

/// The volume renderer's shadow methods by name (`light.shadow_method`).
pub const SHADOW_METHODS: &[(&str, ShadowMethod)] =
    &[("rays", ShadowMethod::Rays), ("grid", ShadowMethod::Grid)];

/// The basic type's density interpolations by name.
pub const INTERPOLATIONS: &[(&str, Interpolation)] = &[
    ("normalised", Interpolation::Normalised),
    ("source", Interpolation::Source),
];

/// The level calibrations by name.
pub const CALIBRATIONS: &[(&str, Calibration)] = &[
    ("none", Calibration::None),
    ("coverage", Calibration::Coverage),
    ("shadow", Calibration::Shadow),
    ("emission", Calibration::Emission),
];

/// How textures store their values by name (`texture.storage`).
pub const STORAGES: &[(&str, Storage)] =
    &[("float", Storage::Float), ("quantized", Storage::Quantized)];

/// Most orientations the basic type accepts per level (direction sets cost `O(n^2)`
/// to build: 0.3 s at 4096).
pub const MAX_ORIENTATIONS: i64 = 8192;

/// Every view mode by its name in the file.
pub const VIEWS: &[(&str, ViewMode)] = &[("shaded", ViewMode::Shaded), ("level", ViewMode::Level)];

/// The frame formats by name (`output.format`, `--format`).
pub const FORMATS: &[(&str, FrameFormat)] = &[
    ("png", FrameFormat::Png),
    ("png16", FrameFormat::Png16),
    ("exr", FrameFormat::Exr),
];

/// The EXR sample types by name (`output.exr_precision`).
pub const EXR_PRECISIONS: &[(&str, ExrPrecision)] =
    &[("half", ExrPrecision::Half), ("float", ExrPrecision::Float)];

/// The backgrounds by name (`output.background`).
pub const BACKGROUNDS: &[(&str, Background)] = &[
    ("sky", Background::Sky),
    ("transparent", Background::Transparent),
];

/// The extra EXR channels by name (`output.channels`).
pub const CHANNELS: &[(&str, Channel)] = &[
    ("depth", Channel::Depth),
    ("level", Channel::Level),
    ("coverage", Channel::Coverage),
];

/// `output.channels` against the format: only EXR frames hold extra channels, each
/// at most once.
fn check_output(s: &Section, output: &OutputDesc) -> Result<()> {
    let channels = &output.channels;
    if let Some(i) = (1..channels.len()).find(|&i| channels[..i].contains(&channels[i])) {
        let name = CHANNELS
            .iter()
            .find(|(_, c)| *c == channels[i])
            .map_or("", |c| c.0);
        return Err(s.error(
            "channels",
            format!("lists \"{name}\" twice; allowed: each channel at most once"),
        ));
    }
    // The checks across keys are reported at `format`, the key both name, so that
    // a `--format` flag that makes the conflict is the one named.
    if !channels.is_empty() && output.format != FrameFormat::Exr {
        let name = FORMATS
            .iter()
            .find(|(_, f)| *f == output.format)
            .map_or("", |f| f.0);
        return Err(s.error(
            "format",
            format!("\"{name}\" cannot hold the extra channels output.channels names; allowed: \"exr\", or an empty output.channels"),
        ));
    }
    if let Some(why) = pattern_mismatch(output) {
        return Err(s.error("format", why));
    }
    Ok(())
}

/// Why `output.pattern` does not fit `output.format`, if it does not.
pub fn pattern_mismatch(output: &OutputDesc) -> Option<String> {
    let pattern = output.pattern.as_ref()?;
    let want = output.format.extension();
    (pattern.extension() != want).then(|| {
        format!(
            "{:?} ends in .{} but the frames are {}; allowed: a pattern ending in .{want}",
            pattern.text,
            pattern.extension(),
            FORMATS
                .iter()
                .find(|(_, f)| *f == output.format)
                .map_or("", |f| f.0)
        )
    })
}

/// Smallest f-number of `camera.aperture_f` but 0 (the pinhole): a lens half as
/// wide as its focal length.
pub const MIN_APERTURE_F: f32 = 0.5;

/// Smallest `camera.fov_deg`: below, the frame's rays and the simulated region
/// (clamped there) lose the precision that tells pixels apart.
pub const MIN_FOV_DEG: f64 = 0.01;

/// Largest `output.first_frame`.
pub const MAX_FIRST_FRAME: i64 = 1_000_000_000;

/// Every renderer by its name in the file (`render.renderer`, `--renderer`).
pub const RENDERERS: &[(&str, Renderer)] = &[
    ("volume", Renderer::Volume),
    ("geometry", Renderer::Geometry),
];

/// Default texture memory budget, MiB (`texture.memory_budget_mib`).
pub const DEFAULT_MEMORY_BUDGET_MIB: i64 = 8192;

/// Largest texture memory budget accepted, MiB (1 TiB).
pub const MAX_MEMORY_BUDGET_MIB: i64 = 1 << 20;

/// Most samples per pixel the geometry renderer takes (`render.spp`, `--spp`).
pub const MAX_SPP: u32 = 4096;

/// The name of `method` as the config file spells it.
pub fn method_name(method: Method) -> &'static str {
    METHODS
        .iter()
        .find(|(_, m)| *m == method)
        .map_or("unknown", |(n, _)| *n)
}

/// Read and validate the scene file at `path`.
/// Most objects a scene may place by hand.
pub const MAX_OBJECTS: usize = 256;

/// The `shape` values of `[[object]]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ObjectKind {
    Flake,
    Helix,
    Obj,
}

const OBJECT_KINDS: &[(&str, ObjectKind)] = &[
    ("flake", ObjectKind::Flake),
    ("helix", ObjectKind::Helix),
    ("obj", ObjectKind::Obj),
];

/// Most flakes a scene may simulate (by `snow.count`, or `snow.density` times the
/// volume of the region the camera sees); each takes up to about 500 bytes at peak
/// (its fall path, and in a frame its instance, bounds and BVH nodes).
pub const MAX_FLAKES: u32 = 4_000_000;

pub fn load(path: &Path) -> Result<SceneDesc> {
    load_with(path, &[])
}

/// [`load`] with `--set KEY=VALUE` overrides applied to the file's table before it
/// is checked, so each is validated as the same key in the file would be (its
/// error names `--set KEY` in place of the file). `KEY` is a dotted key
/// (`output.width`); `VALUE` is TOML (`1920`, `"improved"`, `[1, 2, 3]`), and a
/// bare word that is not TOML is taken as a string (`texture.method=improved`).
pub fn load_with(path: &Path, sets: &[String]) -> Result<SceneDesc> {
    load_with_flags(path, sets, &[])
}

/// [`load_with`], then each `(flag, KEY=VALUE)` of `flags` applied as a `--set`
/// after the others, its errors named by the flag alone (`--format` sets
/// `output.format`): so a flag is checked against the whole config as the key is.
pub fn load_with_flags(
    path: &Path,
    sets: &[String],
    flags: &[(&str, String)],
) -> Result<SceneDesc> {
    let text = crate::files::read_text_capped(path, crate::files::MAX_CONFIG_BYTES)
        .map_err(|e| Error::input(format!("cannot read scene file: {e}")).in_file(path))?;
    let mut table: toml::Table =
        toml::from_str(&text).map_err(|e| syntax_error(&text, &e).in_file(path))?;
    let mut keys = Vec::new();
    for set in sets {
        keys.push(apply_set(&mut table, set)?);
    }
    let mut flag_keys = Vec::new();
    for (flag, set) in flags {
        flag_keys.push((*flag, apply_set(&mut table, set).map_err(|e| e.at(*flag))?));
    }
    let base = path.parent().unwrap_or(Path::new(""));
    build(&table, &default_name(path), base).map_err(|e| {
        if let Some((flag, _)) = flag_keys
            .iter()
            .find(|(_, k)| e.location.as_deref() == Some(k.as_str()))
        {
            return Error {
                file: None,
                location: Some(flag.to_string()),
                ..e
            };
        }
        let from_set = e.location.as_deref().and_then(|loc| {
            keys.iter()
                .find(|k| *k == loc || k.starts_with(&format!("{loc}.")))
        });
        match from_set {
            Some(key) => Error {
                file: None,
                location: Some(format!("--set {key}")),
                ..e
            },
            None => e.in_file(path),
        }
    })
}

/// Sets one `KEY=VALUE` in `table` (sections made as needed); returns the key.
fn apply_set(table: &mut toml::Table, set: &str) -> Result<String> {
    let allowed = "allowed: KEY=VALUE, KEY a dotted config key and VALUE in TOML syntax, e.g. output.width=1920 or texture.method=\"improved\"";
    let shown = crate::error::clip(set);
    let bad = |why: String| Error::input(format!("{shown:?} {why}; {allowed}")).at("--set");
    let Some((key, value)) = set.split_once('=') else {
        return Err(bad("has no `=`".into()));
    };
    let key = key.trim();
    let parts: Vec<&str> = key.split('.').map(str::trim).collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad("has an empty key".into()));
    }
    let value = value.trim();
    // `#` would start a TOML comment: unquoted, it belongs to a bare word
    // (`output.pattern=snow.####.exr`).
    let quoted = value.starts_with('"') || value.starts_with('\'');
    let parsed = (quoted || !value.contains('#'))
        .then(|| toml::from_str::<toml::Table>(&format!("v = {value}")).ok())
        .flatten()
        .and_then(|mut t| t.remove("v"));
    let bare_word = !value.is_empty()
        && value
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-./#%".contains(c));
    let value = match parsed {
        Some(v) => v,
        None if bare_word => toml::Value::String(value.to_string()),
        None => {
            return Err(bad(format!(
                "has a value that is not TOML: {}",
                crate::error::clip(value)
            )))
        }
    };
    let (last, sections) = parts.split_last().unwrap_or((&"", &[]));
    let mut at = table;
    for (i, part) in sections.iter().enumerate() {
        let entry = at
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let toml::Value::Table(next) = entry else {
            return Err(bad(format!(
                "names a key inside `{}`, which is not a table",
                parts[..=i].join(".")
            )));
        };
        at = next;
    }
    at.insert(last.to_string(), value);
    Ok(parts.join("."))
}

/// Validate the scene in `text`. `file` names the source in error messages and gives
/// the default scene name (its stem).
///
/// ```
/// use std::path::Path;
/// let desc = snowfall::config::parse("[output]\nwidth = 320", Path::new("shots/a.toml"))?;
/// assert_eq!((desc.name.as_str(), desc.output.width, desc.output.height), ("a", 320, 360));
///
/// // A bad value is one line naming the file, the key and what is allowed (exit code 2).
/// let err = snowfall::config::parse("[camera]\nfov_deg = 0", Path::new("a.toml")).unwrap_err();
/// assert_eq!(err.exit_code(), 2);
/// assert!(err.to_string().starts_with("a.toml: camera.fov_deg: 0 is out of range"));
/// # Ok::<(), snowfall::Error>(())
/// ```
pub fn parse(text: &str, file: &Path) -> Result<SceneDesc> {
    let table: toml::Table =
        toml::from_str(text).map_err(|e| syntax_error(text, &e).in_file(file))?;
    let base = file.parent().unwrap_or(Path::new(""));
    build(&table, &default_name(file), base).map_err(|e| e.in_file(file))
}

/// A TOML syntax error at `line L, column C` with toml's message on one line (its
/// `message()` has no caret art, but may continue on a second line: "expected ...").
fn syntax_error(text: &str, err: &toml::de::Error) -> Error {
    let lines: Vec<&str> = err
        .message()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    let error = Error::input(format!("invalid TOML: {}", lines.join("; ")));
    match err.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            error.at(format!("line {line}, column {column}"))
        }
        None => error,
    }
}

/// The file stem with every character a name may not hold replaced by `_`.
fn default_name(file: &Path) -> String {
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy())
        .unwrap_or_default();
    let name: String = stem
        .chars()
        .map(|c| if Name::allowed_char(c) { c } else { '_' })
        .collect();
    if name.is_empty() {
        "scene".into()
    } else {
        name
    }
}

fn fmt_vec(v: Vec3) -> String {
    format!("[{}, {}, {}]", v.x, v.y, v.z)
}

/// The schema: every section and key with its default and allowed values.
/// `base` is the folder of the scene file: relative paths in it (OBJ meshes) are
/// relative to that folder.
fn build(table: &toml::Table, default_name: &str, base: &Path) -> Result<SceneDesc> {
    build_from(Section::root(table), default_name, base)
}

/// [`build`] on a section that may be recording the schema (`reference`).
fn build_from(mut root: Section, default_name: &str, base: &Path) -> Result<SceneDesc> {
    let finite = Float::finite();
    let world_m = Float::closed(-1e9, 1e9).unit("metres");
    // Radiances and weights up to 1e6: with the other bounds every shaded value stays
    // finite in f32, after the exposure too.
    let radiance = Float::closed(0.0, 1e6);
    let coefficient = Float::closed(0.0, 100.0);
    let probability = Float::closed(0.0, 1.0).noun("a probability");
    let fraction = Float::open(0.0, 1.0).noun("a fraction of the radius");
    let period = Float::open_closed(0.0, 1e4).unit("seconds");

    // [scene]
    let mut s = root.section("scene")?;
    let name = s.get("name", default_name.to_string(), &Name)?;
    let seed = s.get("seed", 1, &Int::at_least(0))? as u64;
    s.finish()?;

    // [output]
    let mut s = root.section("output")?;
    let output = OutputDesc {
        width: s.get("width", 640, &Int::range(1, 16384))? as u32,
        height: s.get("height", 360, &Int::range(1, 16384))? as u32,
        frames: s.get("frames", 48, &Int::range(1, 1_000_000))? as u32,
        fps: s.get(
            "fps",
            24.0,
            &Float::open_closed(0.0, 1000.0).unit("frames per second"),
        )?,
        exposure: s.get("exposure", 1.0, &Float::closed(1e-6, 1e6))?,
        view: s.get("view", ViewMode::Shaded, &Choice(VIEWS))?,
        format: s.get("format", FrameFormat::Png, &Choice(FORMATS))?,
        exr_precision: s.get("exr_precision", ExrPrecision::Half, &Choice(EXR_PRECISIONS))?,
        background: s.get("background", Background::Sky, &Choice(BACKGROUNDS))?,
        channels: s.list("channels", Vec::new(), CHANNELS.len(), &Choice(CHANNELS))?,
        pattern: s.get("pattern", None, &Pattern)?,
        first_frame: s.get("first_frame", 0, &Int::range(0, MAX_FIRST_FRAME))? as u32,
        preview: s.get("preview", false, &Bool)?,
    };
    check_output(&s, &output)?;
    s.finish()?;

    // [render]
    let mut s = root.section("render")?;
    let render = RenderDesc {
        renderer: s.get("renderer", Renderer::Volume, &Choice(RENDERERS))?,
        spp: s.get("spp", 1, &Int::range(1, MAX_SPP as i64))? as u32,
        splat: s.get("splat", true, &Bool)?,
        min_transmittance: s.get(
            "min_transmittance",
            DEFAULT_MIN_TRANSMITTANCE,
            &Float::closed(0.0, 0.5),
        )?,
        max_blur_samples: s.get("max_blur_samples", 16, &Int::range(1, 1024))? as u32,
        blur_sample_factor: s.get("blur_sample_factor", 3.0, &Float::closed(0.1, 1024.0))?,
        blur_threshold: s.get("blur_threshold", 0.25, &Float::closed(0.0, 1e6))?,
        blur_analytic: s.get("blur_analytic", true, &Bool)?,
        far_medium: s.get("far_medium", true, &Bool)?,
        far_medium_flakes: s.get(
            "far_medium_flakes",
            DEFAULT_FAR_MEDIUM_FLAKES,
            &Float::closed(0.01, 1e6).unit("flakes per pixel"),
        )?,
    };
    s.finish()?;

    // [camera]
    let mut s = root.section("camera")?;
    let camera = CameraDesc {
        position: s.vec3("position", [0.0, 1.5, 0.0], &world_m)?,
        target: s.vec3("target", [0.0, 1.5, 1.0], &world_m)?,
        up: s.vec3("up", [0.0, 1.0, 0.0], &finite)?,
        fov_deg: s.get(
            "fov_deg",
            40.0,
            &Float::closed(MIN_FOV_DEG, 179.0).unit("degrees"),
        )?,
        near: s.get("near", 0.05, &Float::open(0.0, 1e6).unit("metres"))?,
        far: s.get("far", 10.0, &Float::open_closed(0.0, 1e7).unit("metres"))?,
        shutter: s.get(
            "shutter",
            0.0,
            &Float::closed(0.0, 1.0).noun("a fraction of the frame interval"),
        )?,
        aperture_f: s.get(
            "aperture_f",
            0.0,
            &Float::closed(0.0, 1e4).noun("an f-number"),
        )?,
        focal_length_mm: s.get(
            "focal_length_mm",
            50.0,
            &Float::closed(1.0, 1e4).unit("millimetres"),
        )?,
        focus_distance: 0.0,
    };
    let mut camera = camera;
    camera.focus_distance = if s.has("focus_distance") {
        s.get(
            "focus_distance",
            1.0,
            &Float::closed(1e-3, 1e7).unit("metres"),
        )?
    } else {
        // The target's distance along the view, where the eye looks.
        ((camera.target.as_dvec3() - camera.position.as_dvec3()).length() as f32).clamp(1e-3, 1e7)
    };
    s.finish()?;
    check_camera(&s, &camera)?;

    // [sky]
    let mut s = root.section("sky")?;
    let sky = SkyDesc {
        top: s.rgb("top", [0.02, 0.03, 0.06], &radiance)?,
        bottom: s.rgb("bottom", [0.06, 0.07, 0.10], &radiance)?,
    };
    s.finish()?;

    // [light]
    let mut s = root.section("light")?;
    let direction = s.vec3("direction", [-0.4, -1.0, 0.6], &finite)?;
    let light = LightDesc {
        direction: unit_vector(&s, "direction", direction)?,
        intensity: s.get("intensity", 1.0, &Float::closed(0.0, 1e6))?,
        ambient: s.get("ambient", 0.25, &Float::closed(0.0, 1e6))?,
        shadows: s.get("shadows", false, &Bool)?,
        shadow_method: s.get("shadow_method", ShadowMethod::Grid, &Choice(SHADOW_METHODS))?,
        ambient_occlusion: s.get("ambient_occlusion", false, &Bool)?,
        occlusion_rays: s.get("occlusion_rays", 16, &Int::range(1, 4096))? as u32,
    };
    s.finish()?;

    // [shading]
    let mut s = root.section("shading")?;
    let shading = ShadingDesc {
        c_iso: s.get("c_iso", 0.15, &coefficient)?,
        c_diffuse: s.get("c_diffuse", 0.6, &coefficient)?,
        c_specular: s.get("c_specular", 0.3, &coefficient)?,
        phong_exponent: s.get("phong_exponent", 20.0, &Float::closed(0.0, 1e4))?,
        gamma: s.get("gamma", DEFAULT_GAMMA, &Float::closed(0.0, 1e9))?,
        albedo: s.rgb("albedo", [1.0, 1.0, 1.0], &radiance)?,
    };
    s.finish()?;

    // [snow], with [snow.dendrite], [snow.plate], [snow.aggregate] and the mix table
    let mut s = root.section("snow")?;
    let density = s.get(
        "density",
        400.0,
        &Float::closed(0.0, 1e6).unit("flakes per cubic metre"),
    )?;
    let count = if s.has("count") {
        if s.has("density") {
            return Err(s.error(
                "count",
                "both density and count are given; allowed: one of them",
            ));
        }
        Some(s.get("count", 0, &Int::range(0, MAX_FLAKES as i64))? as u32)
    } else {
        None
    };
    let prototypes = s.get("prototypes", 8, &Int::range(1, 256))? as u32;
    let size_mm = s.pair(
        "size_mm",
        ["min", "max"],
        (2.0, 6.0),
        &Float::closed(0.1, 50.0).unit("millimetres"),
    )?;
    let mix = mix(&mut s)?;

    let mut d = s.section("dendrite")?;
    let dendrite = DendriteDesc {
        arm_width: d.get(
            "arm_width",
            0.08,
            &Float::closed(0.01, 0.5).noun("a fraction of the radius"),
        )?,
        branches: pair_u32(d.pair("branches", ["lo", "hi"], (3, 6), &Int::range(0, 32))?),
        branch_start: d.get("branch_start", 0.25, &fraction)?,
        branch_length: d.get("branch_length", 0.35, &fraction)?,
        branch_angle_deg: d.get(
            "branch_angle_deg",
            60.0,
            &Float::closed(10.0, 90.0).unit("degrees"),
        )?,
    };
    d.finish()?;

    let mut p = s.section("plate")?;
    let plate = PlateDesc {
        sectored: p.get("sectored", 0.4, &probability)?,
        rim: p.get("rim", 0.3, &probability)?,
        rim_height_mm: p.get(
            "rim_height_mm",
            0.05,
            &Float::closed(0.0, 1.0).unit("millimetres"),
        )?,
    };
    p.finish()?;

    let mut a = s.section("aggregate")?;
    let aggregate = AggregateDesc {
        crystals: pair_u32(a.pair("crystals", ["lo", "hi"], (2, 4), &Int::range(2, 16))?),
    };
    a.finish()?;

    let snow = SnowDesc {
        density,
        count,
        prototypes,
        mix_dendrite: mix[0],
        mix_plate: mix[1],
        mix_aggregate: mix[2],
        size_mm,
        dendrite,
        plate,
        aggregate,
    };
    s.finish()?;

    // [fall]
    let mut s = root.section("fall")?;
    let speed = Float::closed(-100.0, 100.0).unit("metres per second");
    let fall = FallDesc {
        wind: s.vec3("wind", [0.3, 0.0, 0.1], &speed)?,
        gust: s.get(
            "gust",
            0.3,
            &Float::closed(0.0, 50.0).unit("metres per second"),
        )?,
        gust_period: s.get("gust_period", 4.0, &period)?,
        sway: s.get("sway", 0.01, &Float::closed(0.0, 1.0).unit("metres"))?,
        sway_period: s.get("sway_period", 1.5, &period)?,
        tumble_deg_per_s: s.get(
            "tumble_deg_per_s",
            30.0,
            &Float::closed(0.0, 3600.0).unit("degrees per second"),
        )?,
        speed_scale: s.get("speed_scale", 1.0, &Float::open_closed(0.0, 100.0))?,
    };
    s.finish()?;

    // [texture]
    let mut s = root.section("texture")?;
    let methods = s.list(
        "method",
        vec![DEFAULT_METHOD],
        METHODS.len(),
        &Choice(METHODS),
    )?;
    if let Some(i) = (1..methods.len()).find(|&i| methods[..i].contains(&methods[i])) {
        return Err(s.error(
            "method",
            format!(
                "lists \"{}\" twice; allowed: each method at most once",
                method_name(methods[i])
            ),
        ));
    }
    let resolution = s.get("resolution", 64, &Int::pow2(1, 512))? as u32;
    let levels = resolution.trailing_zeros() as usize + 1;
    let orientations = s
        .list(
            "orientations",
            vec![24],
            levels,
            &Int::range(1, MAX_ORIENTATIONS),
        )?
        .into_iter()
        .map(|n| n as u32)
        .collect();
    let mut texture = TextureDesc {
        method: methods[0],
        methods,
        orientations,
        interpolation: s.get(
            "interpolation",
            Interpolation::Normalised,
            &Choice(INTERPOLATIONS),
        )?,
        storage: s.get("storage", Storage::Float, &Choice(STORAGES))?,
        merge_angle_deg: s.get(
            "merge_angle_deg",
            0.25,
            &Float::closed(0.0, 45.0).unit("degrees"),
        )?,
        reduction: ReductionDesc {
            max_entries: Vec::new(),
            kept_fraction: 1.0,
            c1: 0.5,
            c2: 0.5,
            c3: 0.5,
        },
        resolution,
        lod_bias: s.get(
            "lod_bias",
            DEFAULT_LOD_BIAS,
            &Float::closed(-16.0, 16.0).unit("levels"),
        )?,
        step: s.get("step", 0.5, &Float::closed(0.05, 4.0).unit("voxel edges"))?,
        level: if s.has("level") {
            let coarsest = resolution.trailing_zeros() as i64;
            Some(s.get("level", 0, &Int::range(0, coarsest))? as u32)
        } else {
            None
        },
        lod_blend: s.get("lod_blend", 0.0, &Float::closed(0.0, 1.0).unit("levels"))?,
        calibration: s.get("calibration", Calibration::None, &Choice(CALIBRATIONS))?,
        memory_budget: s.get(
            "memory_budget_mib",
            DEFAULT_MEMORY_BUDGET_MIB,
            &Int::range(1, MAX_MEMORY_BUDGET_MIB),
        )? as u64
            * (1 << 20),
    };
    s.finish()?;

    // [reduction]: the improved type's data reduction
    let mut s = root.section("reduction")?;
    let unit = Float::closed(0.0, 1.0);
    texture.reduction = ReductionDesc {
        max_entries: s
            .list("max_entries", vec![32], levels, &Int::range(0, 1 << 20))?
            .into_iter()
            .map(|n| n as u32)
            .collect(),
        kept_fraction: s.get("kept_fraction", 1.0, &unit)?,
        c1: s.get("c1", 0.5, &unit)?,
        c2: s.get("c2", 0.5, &unit)?,
        c3: s.get("c3", 0.5, &unit)?,
    };
    let r = &texture.reduction;
    let all_lumped = r.kept_fraction == 0.0 || r.max_entries.iter().all(|&m| m == 0);
    if texture.methods.contains(&Method::Improved) && all_lumped && r.c3 == 0.0 {
        return Err(s.error(
            "c3",
            "0 with every entry lumped (kept_fraction = 0 or max_entries = 0) leaves the improved type's flakes without density; allowed: c3 > 0, or entries kept",
        ));
    }
    s.finish()?;

    // [[object]]: objects placed by hand
    let mut objects = Vec::new();
    for mut o in root.tables("object")? {
        let shape = match o.get("shape", ObjectKind::Flake, &Choice(OBJECT_KINDS))? {
            ObjectKind::Flake => {
                let n = snow.prototypes as i64;
                let prototype = o.get("prototype", 0, &Int::range(0, n - 1))? as u32;
                ObjectShape::Flake { prototype }
            }
            ObjectKind::Helix => ObjectShape::Helix {
                size_mm: o.get(
                    "size_mm",
                    8.0,
                    &Float::closed(1e-3, 1e4).unit("millimetres"),
                )?,
            },
            ObjectKind::Obj => {
                if !o.has("path") {
                    return Err(o.error(
                        "path",
                        "missing; allowed: the path of an OBJ file, relative to the scene file",
                    ));
                }
                let rel = o.get("path", String::new(), &Text)?;
                let path = base.join(&rel);
                if o.is_recording() {
                    // The schema walk for the reference reads no file.
                } else if let Some(why) = crate::files::not_a_file(&path) {
                    return Err(o.error(
                        "path",
                        format!(
                            "{:?} {why} (looked for {}); allowed: an OBJ file, relative to the scene file",
                            crate::error::clip(&rel),
                            crate::error::clip_path(&path)
                        ),
                    ));
                }
                let size_mm = o.get(
                    "size_mm",
                    5.0,
                    &Float::closed(1e-3, 1e4).unit("millimetres"),
                )?;
                ObjectShape::Obj { path, size_mm }
            }
        };
        objects.push(ObjectDesc {
            shape,
            position: o.vec3(
                "position",
                [0.0, 1.5, 0.5],
                &Float::closed(-1e7, 1e7).unit("metres"),
            )?,
            rotation_deg: o.vec3(
                "rotation_deg",
                [0.0, 0.0, 0.0],
                &Float::closed(-36000.0, 36000.0).unit("degrees"),
            )?,
            velocity: o.vec3(
                "velocity",
                [0.0, 0.0, 0.0],
                &Float::closed(-1e3, 1e3).unit("metres per second"),
            )?,
            spin_deg_per_s: o.vec3(
                "spin_deg_per_s",
                [0.0, 0.0, 0.0],
                &Float::closed(-36000.0, 36000.0).unit("degrees per second"),
            )?,
            level: if o.has("level") {
                let coarsest = texture.resolution.trailing_zeros() as i64;
                Some(o.get("level", 0, &Int::range(0, coarsest))? as u32)
            } else {
                None
            },
        });
        o.finish()?;
    }
    if objects.len() > MAX_OBJECTS {
        return Err(Error::key(
            "object",
            format!("{} objects; allowed: at most {MAX_OBJECTS}", objects.len()),
        ));
    }

    root.finish()?;
    Ok(SceneDesc {
        name,
        seed,
        output,
        camera,
        sky,
        light,
        shading,
        snow,
        fall,
        texture,
        render,
        objects,
    })
}

fn pair_u32((lo, hi): (i64, i64)) -> (u32, u32) {
    (lo as u32, hi as u32)
}

/// `snow.mix`: weights of dendrite, plate and aggregate. Absent, it is 0.4/0.2/0.4;
/// given, its missing keys are 0. At least one weight must be positive.
fn mix(s: &mut Section) -> Result<[f32; 3]> {
    let given = s.has("mix");
    let mut m = s.section("mix")?;
    let weight = Float::closed(0.0, 1e6);
    let d = if given { [0.0; 3] } else { [0.4, 0.2, 0.4] };
    let mix = [
        m.get("dendrite", d[0], &weight)?,
        m.get("plate", d[1], &weight)?,
        m.get("aggregate", d[2], &weight)?,
    ];
    m.finish()?;
    if mix.iter().all(|w| *w == 0.0) {
        return Err(s.error(
            "mix",
            "all weights are 0; allowed: weights dendrite, plate, aggregate >= 0, at least one > 0",
        ));
    }
    Ok(mix)
}

/// `v` scaled to unit length; the zero vector is an error at `key`.
fn unit_vector(s: &Section, key: &str, v: Vec3) -> Result<Vec3> {
    let d = v.as_dvec3();
    if d == DVec3::ZERO {
        return Err(s.error(
            key,
            "[0, 0, 0] has no direction; allowed: a non-zero vector",
        ));
    }
    Ok(d.normalize().as_vec3())
}

/// The camera frame: target apart from position, up neither zero nor along the view.
fn check_camera(s: &Section, c: &CameraDesc) -> Result<()> {
    if c.aperture_f > 0.0 && c.aperture_f < MIN_APERTURE_F {
        return Err(s.error(
            "aperture_f",
            format!(
                "{} is out of range; allowed: 0 (the pinhole) or an f-number in [{MIN_APERTURE_F}, 10000]",
                c.aperture_f
            ),
        ));
    }
    let view = c.target.as_dvec3() - c.position.as_dvec3();
    if view == DVec3::ZERO {
        return Err(s.error(
            "target",
            format!(
                "{} equals camera.position; allowed: a point other than the camera position",
                fmt_vec(c.target)
            ),
        ));
    }
    let up = c.up.as_dvec3();
    if up == DVec3::ZERO {
        return Err(s.error(
            "up",
            "[0, 0, 0] has no direction; allowed: a non-zero vector",
        ));
    }
    // sin of the angle between up and the view direction, on unit vectors.
    let sin = up.normalize().cross(view.normalize()).length();
    if sin <= 0.01f64.to_radians().sin() {
        return Err(s.error(
            "up",
            format!(
                "{} is parallel to the view direction {}; allowed: a vector more than 0.01 degrees from it",
                fmt_vec(c.up),
                fmt_vec(view.as_vec3())
            ),
        ));
    }
    if c.far <= c.near {
        return Err(s.error(
            "far",
            format!(
                "{} is not greater than camera.near = {}; allowed: a number of metres in (near, 1e7]",
                c.far, c.near
            ),
        ));
    }
    Ok(())
}
