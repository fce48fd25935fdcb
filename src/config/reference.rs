//! The config reference, `docs/config.md`, generated from the schema itself: the
//! schema (`config::build`) is walked once with a recording `Section`, so every key,
//! its allowed values and its default come from the very getter calls that validate a
//! scene file, and the table below adds only what a getter cannot know (the meaning,
//! the unit, and the rules that involve several keys). `tests/docs.rs` fails when the
//! committed file differs from [`markdown`], or when a key has no text here or a text
//! names no key; `SNOWFALL_UPDATE_DOCS=1 cargo test --release --test docs` rewrites it.

use std::cell::RefCell;
use std::fmt::Write as _;
use std::rc::Rc;

pub use super::raw::KeyDoc;
use super::raw::Section;

/// What the reference says of one key beyond what its getter knows.
#[derive(Debug, Clone, Copy)]
pub struct KeyText {
    /// Dotted path (`camera.fov_deg`; `object.shape` for every `[[object]]`).
    pub key: &'static str,
    pub unit: &'static str,
    pub meaning: &'static str,
    /// Replaces the getter's default where the real default is not a value (`none`).
    pub default: Option<&'static str>,
    /// Replaces the getter's allowed values where they depend on another key.
    pub allowed: Option<&'static str>,
    /// A rule involving other keys, added to the allowed values.
    pub also: Option<&'static str>,
}

const fn key(key: &'static str, unit: &'static str, meaning: &'static str) -> KeyText {
    KeyText {
        key,
        unit,
        meaning,
        default: None,
        allowed: None,
        also: None,
    }
}

impl KeyText {
    const fn default(mut self, text: &'static str) -> Self {
        self.default = Some(text);
        self
    }
    const fn allowed(mut self, text: &'static str) -> Self {
        self.allowed = Some(text);
        self
    }
    const fn also(mut self, text: &'static str) -> Self {
        self.also = Some(text);
        self
    }
}

/// Every key's text, in the schema's order.
pub const KEYS: &[KeyText] = &[
    key("scene.name", "", "Scene name; frames go to `out/NAME/` unless `--out` says otherwise")
        .default("the file stem, with characters other than `A-Za-z0-9_-` replaced by `_`"),
    key("scene.seed", "", "Master seed of every random stream"),
    key("output.width", "pixels", "Image width"),
    key("output.height", "pixels", "Image height"),
    key("output.frames", "", "Frames in the shot; frame k is at time k / fps"),
    key("output.fps", "1/s", "Frames per second"),
    key("output.exposure", "", "Linear multiplier applied before sRGB encoding"),
    key("output.view", "", "What each pixel shows: `\"shaded\"` the shaded image, `\"level\"` each flake coloured by the level of detail it was rendered at"),
    key("output.format", "", "The frame files: `\"png\"` 8-bit sRGB (`frame_0000.png`), `\"png16\"` 16-bit sRGB, `\"exr\"` OpenEXR (`frame_0000.exr`): linear radiance after `exposure`, RGBA premultiplied, ZIP-compressed, with `channels`. `--format` overrides it"),
    key("output.exr_precision", "", "The EXR colour and alpha samples: `\"half\"` 16-bit floats, `\"float\"` 32-bit (the extra channels are always 32-bit)"),
    key("output.background", "", "What lies behind the flakes: `\"sky\"` the `[sky]` gradient, opaque; `\"transparent\"` nothing: the colour is the flakes' own light and alpha their coverage of the pixel (1 minus the transmittance through every flake along the ray; the geometry renderer: averaged over the pixel's samples). EXR colour is premultiplied by alpha, PNG colour is straight (divided by alpha). Over a constant plate C, `rgb + (1 - alpha) * C` is the frame rendered with a constant sky C"),
    key("output.pattern", "", "The frame files' names, relative to the output folder: `\"\"` is `frame_NNNN.png` (`.exr` for EXR frames; 4 digits, more once the numbers pass 9999). A pattern such as `\"frames/snow.####.exr\"` may hold folders (made as needed); its file name holds the frame number once, as a run of `#` (zero-padded to that many digits, more if the number needs them) or as `%04d` / `%d`, and ends in the format's extension. Several methods add `_<method>` before the extension"),
    key("output.first_frame", "", "The number of the shot's first frame: frame k (at time k / fps) is numbered `first_frame + k` in its file name, in `--frames` and `export --frame`, and in the summary (1 as in Blender, 1001 as in VFX). It changes no pixel"),
    key("output.preview", "", "Whether `render` writes `preview.gif` (every frame at the shot's fps) and `sheet.png` (a contact sheet) into the output folder once every frame of the shot is there, as `snowfall preview DIR` does"),
    key("output.channels", "", "Extra EXR channels (only with `format = \"exr\"`, 32-bit float): `\"depth\"` as `Z`, the camera distance in metres where the ray's accumulated opacity first reaches 0.5 (+inf where it never does; the geometry renderer: where half the pixel's samples have met a triangle); `\"level\"` as `snowfall.level`, the level of detail of the flake that adds the most opacity to the pixel (-1: none); `\"coverage\"` as `snowfall.coverage`, the flakes' coverage of the pixel, before the exposure and over the sky too"),
    key("render.renderer", "", "`\"volume\"` marches the flakes' 3D textures; `\"geometry\"` ray-traces their triangles (the reference, docs/guide.md); `--renderer` overrides it"),
    key("render.spp", "", "Samples per pixel of the geometry renderer (stratified, box filter); the volume renderer takes one ray per pixel; `--spp` overrides it"),
    key("render.splat", "", "Whether the volume renderer draws the flakes widened to the pixel footprint (those smaller than a pixel, at their one-voxel level) by projection: each is binned into the screen tiles it covers and its density integrated in closed form along the pixel's ray, composited in depth order with the flakes the BVH returns (docs/method.md §10, \"Splatting\"). The same picture as tracing them (`false`), whose cost grows with the flakes a ray passes; the geometry renderer ignores it"),
    key("render.min_transmittance", "", "The volume renderer stops a camera ray once the light it still lets through falls below this fraction, and drops what lies behind: at most this fraction of the light behind the cut is lost (docs/method.md §12, \"Early termination\"). 0 never stops early"),
    key("render.max_blur_samples", "", "Most time and lens samples a pixel of the volume renderer takes where its ray meets a flake whose motion blur or defocus is sampled: `ceil(q (1 + r))` samples (`q` = `blur_sample_factor`) for the largest ratio `r` of blur to size (both in pixels) among those flakes, capped here; every other pixel takes one ray (docs/method.md §18, \"Motion blur and depth of field\")"),
    key("render.blur_sample_factor", "", "`q` of a blurred pixel's sample count `ceil(q (1 + r))` (see `max_blur_samples`): a point of a flake blurred `r` times its size is covered by about `1 / (1 + r)` of the samples, so `q` sets the samples that see it, and so the noise. Larger is smoother and slower"),
    key("render.blur_threshold", "", "The rule between drawing a marched flake still and sampling its blur: its blur (the larger of its streak over the shutter and its circle of confusion, pixels) is sampled when it is more than this fraction of the flake's own size in pixels and more than half a pixel; otherwise it is drawn at the frame's time through the lens centre. 0 samples every blur of half a pixel or more"),
    key("render.blur_analytic", "", "Whether the volume renderer draws the blur of widened (sub-pixel) flakes in closed form: their one-voxel blob stretched along its motion over the shutter and widened to its circle of confusion, its density scaled to keep the light it sends (the widening's own rule). `false` samples them in time and on the lens like the near flakes (the check of the closed form)"),
    key("render.far_medium", "", "Whether the volume renderer draws the far snow as a homogeneous participating medium: beyond the distance where a pixel's footprint holds `far_medium_flakes` flakes, the flakes fade out over a quarter of that distance and a medium of the same extinction (number density times the flakes' mean absorbed area) and the same light per unit extinction (from the same textures, lit as the flakes are) fades in; farther flakes are not simulated (docs/method.md §19, \"Far snow as a medium\"). The geometry renderer ignores it: it always draws every flake"),
    key("render.far_medium_flakes", "", "`K` of the far medium's rule: the medium starts at the distance `z` where a pixel's footprint, over the depth slab from `z` to `2 z`, holds `K` flakes on average (`z = (3 K / (7 n p^2))^(1/3)`, `n` the flakes per cubic metre, `p` the pixel's edge at 1 m). Smaller starts the medium nearer: faster, but fewer flakes keep their sparkle"),
    key("camera.position", "m", "Eye position"),
    key("camera.target", "m", "Point looked at")
        .also("not equal to `position`"),
    key("camera.up", "", "Up direction of the image")
        .also("not zero, and more than 0.01 degrees from the view direction `target - position`"),
    key("camera.fov_deg", "degrees", "Vertical field of view"),
    key("camera.near", "m", "Flakes nearer than this are not simulated"),
    key("camera.far", "m", "Flakes farther than this are not simulated")
        .also("greater than `near`"),
    key("camera.shutter", "", "The fraction of the frame interval the shutter is open, centred on the frame's time: 0 no motion blur, 0.5 a 180 degree shutter, 1 a 360 degree one"),
    key("camera.aperture_f", "", "The f-number of a thin lens (aperture `focal_length_mm / aperture_f`): 0 is the pinhole, every depth sharp")
        .also("0, or from 0.5"),
    key("camera.focal_length_mm", "mm", "The thin lens's focal length; with `fov_deg` (the field of view when in focus) it sets the aperture's size, and so the circles of confusion"),
    key("camera.focus_distance", "m", "The distance in focus, along the view axis")
        .default("the distance from `position` to `target`"),
    key("sky.top", "radiance", "Linear radiance at the top of the frame"),
    key("sky.bottom", "radiance", "Linear radiance at the bottom of the frame (equal to `top` for a plain sky)"),
    key("light.direction", "", "Direction the light travels in (from the light toward the scene); normalised on load")
        .also("not zero; normalised on load"),
    key("light.intensity", "", "`I_0` of (17): light intensity"),
    key("light.ambient", "", "`I_a` of (17): ambient intensity"),
    key("light.shadows", "", "Whether flakes shadow one another (self-shadowing inside a flake is always on)"),
    key("light.shadow_method", "", "How the volume renderer finds the shadows flakes cast on one another, with `shadows`: `\"rays\"` marches a ray toward the light from each sample through every flake it meets; `\"grid\"` deposits the widened (sub-pixel) flakes' absorbed area in a per-frame grid of optical depth toward the light, from which they take their whole shadow and the marched flakes the widened flakes' part, while marched flakes still march their rays through the other marched flakes (docs/method.md §12, Shadows from many flakes). The geometry renderer always casts exact shadow rays"),
    key("light.ambient_occlusion", "", "Whether the ambient term `I_a C_d Kd` is multiplied by the sky's visibility from the shaded side (a sky is hidden by the flake itself, and with `shadows` by the others); the geometry renderer casts `occlusion_rays` cosine-distributed rays per hit; the volume renderer reads a table of the flake's own transmittance toward 24 directions, built with each level (other flakes do not occlude there)"),
    key("light.occlusion_rays", "", "Cosine-distributed sky-visibility rays per hit of the geometry renderer, with `ambient_occlusion`"),
    key("shading.c_iso", "", "`C_i`: isotropic scattering coefficient of snow"),
    key("shading.c_diffuse", "", "`C_d`: diffuse coefficient"),
    key("shading.c_specular", "", "`C_r`: specular coefficient"),
    key("shading.phong_exponent", "", "`n`: Phong exponent"),
    key("shading.gamma", "1/voxel edge", "`gamma`: attenuation per finest-voxel edge of a voxel of density 1"),
    key("shading.albedo", "", "Multiplier of the emission coefficient (brightness of the snow itself)"),
    key("snow.density", "flakes/m³", "Number density of flakes in the simulated region (the camera-aligned box around the view from `near` to `far`)")
        .also("with the region's volume, at most 4,000,000 flakes"),
    key("snow.count", "flakes", "A fixed number of flakes in the same region instead of `density`")
        .default("none: `density` decides")
        .also("not together with `density`"),
    key("snow.prototypes", "", "Number of prototype flakes that the falling flakes instance"),
    key("snow.size_mm", "mm", "Flake diameter range (the tip-to-tip size of one crystal; an aggregate is made of crystals in this range)"),
    key("snow.mix.dendrite", "", "Relative weight of dendritic-star prototypes; the weights are normalised by the generator. Absent, `mix` is `{ dendrite = 0.4, plate = 0.2, aggregate = 0.4 }`; given (as an inline table or a `[snow.mix]` section), its missing keys are 0, and at least one weight must be positive"),
    key("snow.mix.plate", "", "Relative weight of hexagonal-plate prototypes; the weights are normalised by the generator. Absent, `mix` is `{ dendrite = 0.4, plate = 0.2, aggregate = 0.4 }`; given (as an inline table or a `[snow.mix]` section), its missing keys are 0, and at least one weight must be positive"),
    key("snow.mix.aggregate", "", "Relative weight of aggregate prototypes; the weights are normalised by the generator. Absent, `mix` is `{ dendrite = 0.4, plate = 0.2, aggregate = 0.4 }`; given (as an inline table or a `[snow.mix]` section), its missing keys are 0, and at least one weight must be positive"),
    key("snow.dendrite.arm_width", "fraction of the radius", "Arm width"),
    key("snow.dendrite.branches", "", "Side branches per side of each arm, inclusive range"),
    key("snow.dendrite.branch_start", "fraction of the radius", "Where along the arm the first branch starts"),
    key("snow.dendrite.branch_length", "fraction of the radius", "Length of the longest (innermost) branch"),
    key("snow.dendrite.branch_angle_deg", "degrees", "Angle between arm and branch"),
    key("snow.plate.sectored", "probability", "Probability that a plate is sectored (ridges toward its corners)"),
    key("snow.plate.rim", "probability", "Probability that a plate has a rim"),
    key("snow.plate.rim_height_mm", "mm", "Height of the rim wall"),
    key("snow.aggregate.crystals", "", "Crystals per aggregate, inclusive range"),
    key("fall.wind", "m/s", "Steady wind (world axes; y is up)"),
    key("fall.gust", "m/s", "Amplitude of the horizontal gusts"),
    key("fall.gust_period", "s", "Typical gust period"),
    key("fall.sway", "m", "Lateral sway amplitude of each flake"),
    key("fall.sway_period", "s", "Sway period"),
    key("fall.tumble_deg_per_s", "degrees/s", "Tumble rate"),
    key("fall.speed_scale", "", "Multiplier on the terminal-velocity law"),
    key("texture.method", "", "Which 3D texture method renders the flakes (docs/method.md §3, §5, §6); an array of several renders every frame once per method, written as `frame_0000_<method>.png`")
        .also("each method at most once"),
    key("texture.resolution", "voxels per edge", "Finest grid resolution, a power of two"),
    key("texture.lod_bias", "levels", "Added to the level picked by footprint: positive = coarser"),
    key("texture.step", "voxel edges of the level being marched", "Marching step"),
    key("texture.level", "level", "Draw every flake at this level whatever its distance (0 = the finest; an object's own `level` wins; at the coarsest level a sub-pixel flake is still widened to a pixel; never blended)")
        .default("none: the level picked by footprint")
        .allowed("an integer from 0 to log2(`texture.resolution`)"),
    key("texture.lod_blend", "levels", "Width of the band around each level switch in which a flake is drawn as a blend of the two levels (their densities cross-faded by distance, docs/method.md §11), so the switch does not pop; 0 switches hard, 1 always blends the two nearest levels. A blended flake is drawn twice (two instances), so it costs up to twice the rendering; widened sub-pixel flakes, forced levels and the geometry renderer are not blended"),
    key("texture.memory_budget_mib", "MiB", "Most memory the texture cache may need: a scene whose textures could exceed it (the dense finest level of every prototype for the isotropic method; for the anisotropic methods an upper bound on every level from the finest level's counted cut) is refused when it is built, before any texture exists"),
    key("texture.orientations", "", "Basic type: directions of the density and shading spheres; an array gives one count per level, finest first, the last serving every coarser level (the source: `[6, 24, 96, 384, 1536]` from 128^3 down)")
        .allowed("an integer from 1 to 8192, or an array of 1 to L of them (L = log2(`texture.resolution`) + 1 levels)"),
    key("texture.calibration", "", "How coarse levels are matched to the finest (docs/method.md §10, \"Calibrated levels\"): `\"none\"` keeps the plain block averages, whose light and absorption grow with the level at a large `shading.gamma` (a spread-out mass absorbs more); `\"coverage\"` scales each coarse level's density, per view direction, so that it absorbs what the finest level absorbs along that direction; `\"shadow\"` does that and also scales the direct light reaching a coarse level's samples, per pair of eye and light directions, to match the finest level's self-shadowing; `\"emission\"` scales the density per eye direction to the finest level's mean transmittance and the direct and ambient light apart to the finest level's reflected light, all measured from the renderer's own march. Each builds each prototype's finest level for the calibration (and drops it if no frame uses it); they took 0.9-1.3 s (`\"coverage\"`), 1.2-2.1 s (`\"shadow\"`) and 11-19 s (`\"emission\"`) on the quickstart's first frame on 2 cores"),
    key("texture.interpolation", "", "Basic type: density between the sphere's points, `\"normalised\"` (weights summing to 1, a uniform sphere stays uniform) or `\"source\"` (equation (21) as printed)"),
    key("texture.storage", "", "How every texture level stores its values (docs/method.md §17): `\"float\"` keeps 4-byte floats (the isotropic type on a dense grid); `\"quantized\"` keeps only the occupied 4^3 bricks and, per occupied voxel, an 8-bit logarithmic scale and the id of its code in a per-level palette of 8-bit values and octahedral normals, behind the same lookups and within the error bounds that section states (the quickstart's textures: 17x to 700x smaller, images within 1 % of the float ones)"),
    key("texture.merge_angle_deg", "degrees", "Improved type: sub-polygon normals closer than this (and with the same two materials) share one entry"),
    key("reduction.max_entries", "", "Most entries kept per voxel (0 lumps everything); an array gives one value per level, finest first, the last serving every coarser level (coarse voxels hold more normals)")
        .allowed("an integer from 0 to 1048576, or an array of 1 to L of them (L = log2(`texture.resolution`) + 1 levels)"),
    key("reduction.kept_fraction", "", "Share of a voxel's area kept as entries"),
    key("reduction.c1", "", "`C_1`: weight of the lumped area's reflection"),
    key("reduction.c2", "", "`C_2`: share of direct light in the lumped reflection"),
    key("reduction.c3", "", "`C_3`: weight of the lumped area in the density"),
    key("object.shape", "", "What the object is: a generated flake, the two-sided test helix of the source's figures 27 to 29 (green on top, red below, radius growing downward), or an OBJ mesh"),
    key("object.prototype", "", "With `shape = \"flake\"`: which of the `[snow]` prototypes")
        .allowed("an integer from 0 to `snow.prototypes` - 1"),
    key("object.path", "", "With `shape = \"obj\"`: the OBJ file, relative to the scene file")
        .default("none: required")
        .allowed("the path of an existing regular file of at most 1 GiB (not a folder, FIFO or device), relative to the scene file"),
    key("object.size_mm", "mm", "With `shape = \"obj\"`: the mesh is scaled so its largest dimension is this, and centred (default 5); with `shape = \"helix\"`: the edge of the cube it fits (default 8)")
        .default("`5` for `\"obj\"`, `8` for `\"helix\"`"),
    key("object.position", "m", "Centre at time 0 (drawn while between `camera.near` and `camera.far` from the camera)"),
    key("object.rotation_deg", "degrees", "Orientation at time 0: rotations about x, then y, then z"),
    key("object.velocity", "m/s", "Constant velocity"),
    key("object.spin_deg_per_s", "degrees/s", "Constant spin: a rotation vector (axis times rate) in world axes"),
    key("object.level", "", "Draw at this level of detail whatever the distance (0 = finest), over `texture.level`; never blended; at the coarsest level a sub-pixel object is still widened to a pixel, a finer level never is")
        .default("none: `texture.level`, or picked by footprint")
        .allowed("an integer from 0 to log2(`texture.resolution`)"),
];

/// Each table's heading and what it says before its keys.
const SECTIONS: &[(&str, &str, &str)] = &[
    ("scene", "`[scene]`", ""),
    ("output", "`[output]`", ""),
    ("render", "`[render]`", ""),
    ("camera", "`[camera]`", ""),
    ("sky", "`[sky]`", ""),
    ("light", "`[light]`", ""),
    (
        "shading",
        "`[shading]`",
        "The symbols are those of docs/method.md (§3, §5, §9).",
    ),
    ("snow", "`[snow]`", ""),
    (
        "snow.mix",
        "`[snow.mix]`: the share of each prototype kind",
        "Written inline (`mix = { dendrite = 1, plate = 1 }`) or as a section.",
    ),
    (
        "snow.dendrite",
        "`[snow.dendrite]`: six-armed dendritic star; lengths are fractions of the crystal radius",
        "The arm length is the crystal's radius, drawn from `snow.size_mm`; the branches of \
         each side of an arm are evenly spaced from `branch_start` to near the tip, and one \
         branch pattern is drawn per crystal and repeated on all six arms.",
    ),
    ("snow.plate", "`[snow.plate]`: hexagonal plate", ""),
    (
        "snow.aggregate",
        "`[snow.aggregate]`: several crystals stuck together",
        "",
    ),
    ("fall", "`[fall]`", ""),
    ("texture", "`[texture]`", ""),
    (
        "reduction",
        "`[reduction]`: the improved type's data reduction (equations (24), (25))",
        "Per voxel the entries are kept largest area first while fewer than `max_entries` \
         are kept and their share of the voxel's area is below `kept_fraction`; the rest \
         are lumped into their summed area `S_a` and mean colour `Kd_a`, drawn by \
         `C_1 S_a Kd_a (C_2 I + I_a)` and `C_3 S_a` (docs/method.md §6). The source kept \
         70 % of the area.",
    ),
    (
        "object",
        "`[[object]]`: objects placed by hand",
        "Each `[[object]]` table places one object beside the falling snow (set \
         `snow.density = 0` for objects alone): a generated prototype flake, the test \
         helix, or a triangle mesh from a Wavefront OBJ file (faces fan-triangulated). \
         Polygons carry two-sided materials: snow is white on both sides; OBJ faces take \
         their `usemtl` material's `Kd` (and the `Kd_back` extension for the back side; \
         faces without a material are snow). The isotropic texture sees no direction, so \
         each voxel keeps the area-weighted mean colour of its polygons' two sides. An \
         object moves and spins at constant rates and is drawn, with its level of detail, \
         like a falling flake. At most 256 objects.",
    ),
];

/// A scene that makes the schema walk meet every key: `count` instead of `density`
/// is asked for only when given, `level` likewise, and each `[[object]]` shape asks
/// for its own keys.
const EVERY_BRANCH: &str = r#"
[camera]
focus_distance = 1
[snow]
count = 0
[texture]
level = 0
[[object]]
shape = "flake"
level = 0
[[object]]
shape = "helix"
[[object]]
shape = "obj"
path = "mesh.obj"
"#;

/// Every key the schema reads, with its allowed values and default as the getters
/// describe them, in the order the schema reads them; each `[[object]]` key once.
pub fn schema() -> Vec<KeyDoc> {
    let log = Rc::new(RefCell::new(Vec::new()));
    let table: toml::Table = toml::from_str(EVERY_BRANCH).unwrap_or_default();
    let root = Section::recording(&table, log.clone());
    // The walk checks the values it is given, which are all valid; its result is the
    // log, not the description.
    let _ = super::build_from(root, "scene", std::path::Path::new(""));
    let mut keys: Vec<KeyDoc> = Vec::new();
    for mut k in log.take() {
        if let Some(rest) = k.path.strip_prefix("object[") {
            let after = rest.find(']').map_or(rest, |i| &rest[i + 1..]);
            k.path = format!("object{after}");
        }
        if !keys.iter().any(|seen| seen.path == k.path) {
            keys.push(k);
        }
    }
    keys
}

/// The table (`"snow.dendrite"`) and the key name (`"arm_width"`) of a dotted path.
fn split(path: &str) -> (&str, &str) {
    path.rsplit_once('.').unwrap_or(("", path))
}

/// `docs/config.md`.
pub fn markdown() -> String {
    let keys = schema();
    let mut s = String::new();
    s.push_str(HEAD);
    for &(table, heading, intro) in SECTIONS {
        let _ = write!(s, "\n## {heading}\n\n");
        if !intro.is_empty() {
            let _ = write!(s, "{intro}\n\n");
        }
        s.push_str("| key | meaning | unit | default | allowed |\n");
        s.push_str("| --- | --- | --- | --- | --- |\n");
        for k in keys.iter().filter(|k| split(&k.path).0 == table) {
            let text = KEYS.iter().find(|t| t.key == k.path);
            let (meaning, unit) = text.map_or(("", ""), |t| (t.meaning, t.unit));
            let default = match text.and_then(|t| t.default) {
                Some(d) => d.to_string(),
                None => format!("`{}`", k.default),
            };
            let mut allowed = text
                .and_then(|t| t.allowed)
                .map_or(k.allowed.clone(), str::to_string);
            if let Some(also) = text.and_then(|t| t.also) {
                let _ = write!(allowed, "; {also}");
            }
            let _ = writeln!(
                s,
                "| `{}` | {meaning} | {unit} | {default} | {} |",
                split(&k.path).1,
                allowed.replace('|', "\\|")
            );
        }
    }
    let _ = write!(
        s,
        "\n## Every key at its default\n\n\
         This file is the same scene as an empty one (`tests/docs.rs` parses it and \
         compares):\n\n```toml\n{}```\n",
        defaults_toml(&keys)
    );
    s
}

/// A scene file that sets every key that has a value for a default to it.
fn defaults_toml(keys: &[KeyDoc]) -> String {
    let mut s = String::new();
    let mut table = "";
    for k in keys {
        let (t, name) = split(&k.path);
        let text = KEYS.iter().find(|x| x.key == k.path);
        if t == "object" || t == "snow.mix" || text.is_some_and(|x| x.default.is_some()) {
            if k.path == "scene.name" {
                s.push_str("[scene]\n# name = the file stem\n");
                table = "scene";
            }
            continue;
        }
        if t != table {
            if !s.is_empty() {
                s.push('\n');
            }
            let _ = writeln!(s, "[{t}]");
            table = t;
        }
        let _ = writeln!(s, "{name} = {}", k.default);
        if k.path == "snow.size_mm" {
            s.push_str("mix = { dendrite = 0.4, plate = 0.2, aggregate = 0.4 }\n");
        }
    }
    s
}

const HEAD: &str = "\
# Config reference

<!-- Generated from the schema in src/config/mod.rs by src/config/reference.rs: do not \
edit by hand. `SNOWFALL_UPDATE_DOCS=1 cargo test --release --test docs` rewrites it. -->

A scene is one TOML file (a regular file of at most 16 MiB; a leading UTF-8
byte-order mark is ignored). Every key is optional and takes the default below, so an
empty file is a valid scene. Unknown sections and keys are errors (with a suggestion
for the nearest valid name), and so is every value outside its allowed range; each
error is one line naming the file, the dotted key, the value found and what is allowed:

```text
configs/x.toml: camera.fov_deg: 0 is out of range; allowed: a number of degrees in [0.01, 179]
configs/x.toml: camera.fovdeg: unknown key; did you mean `fov_deg`?
configs/x.toml: output.width: expected an integer from 1 to 16384, found a string (\"640\")
```

Value types: an *integer* is a TOML integer; a *number* is a TOML float or integer;
`nan` and `inf` are never accepted. `[x, y, z]`, `[r, g, b]` and `[lo, hi]` are arrays
of exactly that many values. Intervals: `[a, b]` includes both ends, `(a, b]` excludes
`a`. Units: world lengths in metres, flake sizes in millimetres, angles in degrees,
time in seconds, colours as linear radiance. The allowed values are quoted from the
error messages, so they read the same.

## Supported ranges

Every value the tables below allow is supported: at either end of its range, alone
or with the others at theirs, a frame is finite (no NaN or infinity in any pixel, in
an EXR after the exposure, or in `export`'s `scene.json`) and its flakes do not
vanish (`tests/extreme_values.rs` renders every numeric key at both ends). A closed
end is the number as written: its nearest 32-bit float is inside. What that takes:

- The camera frame is computed in f64 from the 32-bit values, so `camera.up` may be
  any non-zero length (1e-23 or 3e38) and `camera.target` any distance from
  `camera.position` that a 32-bit float tells apart from it.
- A frame's time `k / output.fps` may be any size (at an fps of 1.4e-45, frame 1 is
  at 7e44 s): past 2^26 m of drift each flake's place in its box is reduced modulo
  the box exactly (a fused multiply-add and the exact f64 remainder), so the falling
  snow stays uniform in the box instead of collapsing onto its faces.
- The ranges are narrowed where a value could only give a black, flat or infinite
  frame: `camera.fov_deg` from 0.01 degrees (below, pixels' rays stop being told
  apart), `output.exposure` from 1e-6 (below, linear values round to 0), radiances,
  `shading.albedo` and the `snow.mix` weights up to 1e6 (so the brightest shading
  times the largest exposure stays a finite 32-bit float), `snow.dendrite.arm_width`
  from 0.01 (thinner arms have no area at any resolution), and `reduction.c3 = 0` is
  refused when every entry is lumped (the improved type's flakes would have no
  density).
- Half-float EXR samples brighter than 65504 (the largest half) are written as 65504.
- Where one pixel spans tens of degrees (`fov_deg` near 179, or an image a few pixels
  high) a sub-pixel flake is widened at most until its bound is a third of its
  distance from the camera: it stays smaller than the pixel and shows in the pixels
  whose rays meet it, instead of holding the camera and filling the frame.
- A PNG frame holds 8 or 16 bits per channel: at the ends of `output.exposure` it may
  be all black or all white although the linear frame is not; EXR `float` keeps it.
";
