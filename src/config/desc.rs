//! The validated scene description. Everything downstream of `config` reads these
//! types only; they are built by `config::load` from the raw TOML structs after every
//! key has been checked. Units: world in metres, flake space in millimetres, angles
//! in degrees in the file and radians here only where a field says so, time in seconds.

use glam::Vec3;

/// One whole scene: what to render and how.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneDesc {
    /// Scene name; frames go to `out/<name>/` unless `--out` says otherwise.
    pub name: String,
    /// Master seed of every random stream.
    pub seed: u64,
    pub output: OutputDesc,
    pub camera: CameraDesc,
    pub sky: SkyDesc,
    pub light: LightDesc,
    pub shading: ShadingDesc,
    pub snow: SnowDesc,
    pub fall: FallDesc,
    pub texture: TextureDesc,
    /// Which renderer draws the frames (`[render]`).
    pub render: RenderDesc,
    /// Objects placed by hand (`[[object]]`), drawn beside the falling snow.
    pub objects: Vec<ObjectDesc>,
}

/// What a placed object is.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectShape {
    /// One of the scene's generated prototype flakes (`[snow]`), by index.
    Flake { prototype: u32 },
    /// The two-sided triangle helix of the source's figures 27 to 29 (green on top,
    /// red below), fitting a cube of edge `size_mm`.
    Helix { size_mm: f32 },
    /// A triangle mesh from a Wavefront OBJ file, scaled so that its largest
    /// dimension is `size_mm` and centred on its bounding box.
    Obj {
        path: std::path::PathBuf,
        size_mm: f32,
    },
}

/// An object placed by hand: a flake or a mesh at a position, moving and spinning at
/// constant rates (`position + velocity t`, rotation `rotation * spin t`).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectDesc {
    pub shape: ObjectShape,
    /// World position at time 0, metres.
    pub position: Vec3,
    /// Orientation at time 0: rotations about x, then y, then z, degrees.
    pub rotation_deg: Vec3,
    /// Metres per second.
    pub velocity: Vec3,
    /// Rotation vector rate (axis times degrees per second).
    pub spin_deg_per_s: Vec3,
    /// A level of detail to draw the object at whatever its distance (0 = finest),
    /// instead of `texture.level` or the one picked by its footprint; at the
    /// one-voxel level a sub-pixel object is still widened to a pixel.
    pub level: Option<u32>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct OutputDesc {
    pub width: u32,
    pub height: u32,
    /// Frames in the shot; frame k is at time k / fps.
    pub frames: u32,
    pub fps: f32,
    /// Linear multiplier applied before sRGB encoding.
    pub exposure: f32,
    /// What each pixel shows.
    pub view: ViewMode,
    /// The frame files' format (`output.format`).
    pub format: FrameFormat,
    /// The EXR samples' type (`output.exr_precision`).
    pub exr_precision: ExrPrecision,
    /// What lies behind the flakes (`output.background`).
    pub background: Background,
    /// The extra EXR channels, in the order given (`output.channels`).
    pub channels: Vec<Channel>,
    /// The frame files' names (`output.pattern`); `None`: `frame_NNNN.<ext>`.
    pub pattern: Option<FramePattern>,
    /// The number of the shot's first frame (`output.first_frame`): frame k of the
    /// shot is numbered `first_frame + k` in its file name and in `--frames`.
    pub first_frame: u32,
    /// Whether `render` writes `preview.gif` and `sheet.png` when the shot completes.
    pub preview: bool,
}

/// A frame file-name pattern, such as `frames/snow.####.exr`: the text before the
/// frame number (a relative path, perhaps with folders), the number's zero-padded
/// width (at least; a larger number takes more digits), and the text after it
/// (ending in the format's extension).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FramePattern {
    /// As written in the file.
    pub text: String,
    pub prefix: String,
    pub width: usize,
    pub suffix: String,
}

impl FramePattern {
    /// Parses `text`: a relative path (no `..`, `.` or empty parts, no whitespace or
    /// backslash, the file name not starting with `.`) whose file name holds exactly
    /// one frame number, a run of `#` (its length is the width) or `%0Nd` / `%d`,
    /// and ends in `.png` or `.exr`. The error says what is wrong.
    pub fn parse(text: &str) -> std::result::Result<FramePattern, String> {
        if text
            .chars()
            .any(|c| c.is_whitespace() || c.is_control() || c == '\\')
        {
            return Err("holds whitespace or a backslash".into());
        }
        if text.starts_with('/') {
            return Err("is an absolute path".into());
        }
        let parts: Vec<&str> = text.split('/').collect();
        if parts
            .iter()
            .any(|p| p.is_empty() || *p == "." || *p == "..")
        {
            return Err("has an empty, `.` or `..` part".into());
        }
        let file = parts[parts.len() - 1];
        if file.starts_with('.') {
            return Err("names a hidden file (starting with `.`)".into());
        }
        let folders = &text[..text.len() - file.len()];
        if folders.contains('#') || folders.contains('%') {
            return Err("has the frame number in a folder name".into());
        }
        // The number: one run of `#`, or one printf-style `%0Nd` / `%d`.
        let hashes: Vec<usize> = file.match_indices('#').map(|(i, _)| i).collect();
        let (start, end, width) = match (hashes.first(), file.find('%')) {
            (Some(&a), None) => {
                let b = hashes[hashes.len() - 1] + 1;
                if b - a != hashes.len() {
                    return Err("has more than one run of `#`".into());
                }
                (a, b, b - a)
            }
            (None, Some(a)) => {
                let rest = &file[a + 1..];
                let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
                if !rest[digits.len()..].starts_with('d')
                    || (!digits.is_empty() && !digits.starts_with('0'))
                {
                    return Err("has a `%` that is not `%0Nd` or `%d`".into());
                }
                let width = if digits.is_empty() {
                    1
                } else {
                    digits.parse().unwrap_or(0)
                };
                if !(1..=10).contains(&width) {
                    return Err("has a `%0Nd` width outside 1 to 10".into());
                }
                let end = a + 1 + digits.len() + 1;
                if file[end..].contains('%') {
                    return Err("has more than one `%`".into());
                }
                (a, end, width)
            }
            (Some(_), Some(_)) => return Err("mixes `#` and `%`".into()),
            (None, None) => return Err("has no frame number (`####` or `%04d`)".into()),
        };
        if width > 10 {
            return Err("has a frame number wider than 10 digits".into());
        }
        let suffix = &file[end..];
        if !(suffix.ends_with(".png") || suffix.ends_with(".exr")) {
            return Err("does not end in .png or .exr".into());
        }
        Ok(FramePattern {
            text: text.to_string(),
            prefix: format!("{folders}{}", &file[..start]),
            width,
            suffix: suffix.to_string(),
        })
    }

    /// The extension the pattern ends in (`png` or `exr`).
    pub fn extension(&self) -> &str {
        self.suffix.rsplit('.').next().unwrap_or("")
    }
}

/// The frame files' format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFormat {
    /// 8-bit sRGB PNG.
    Png,
    /// 16-bit sRGB PNG.
    Png16,
    /// OpenEXR: linear radiance after the exposure, RGBA.
    Exr,
}

impl FrameFormat {
    /// The file extension, without its dot.
    pub fn extension(self) -> &'static str {
        match self {
            FrameFormat::Png | FrameFormat::Png16 => "png",
            FrameFormat::Exr => "exr",
        }
    }
}

/// The sample type of an EXR frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExrPrecision {
    /// 16-bit half float.
    Half,
    /// 32-bit float.
    Float,
}

/// What a frame shows behind the flakes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Background {
    /// The sky gradient (`[sky]`), opaque.
    Sky,
    /// Nothing: the colour is the flakes' own light and alpha their coverage.
    Transparent,
}

/// An extra channel of an EXR frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// `Z`: the camera distance where the ray's opacity first reaches 0.5 (+inf if never).
    Depth,
    /// `snowfall.level`: the level of the flake that covers most of the pixel (-1: none).
    Level,
    /// `snowfall.coverage`: the flakes' coverage of the pixel, before the exposure.
    Coverage,
}

/// Which renderer draws the frames, and how (`[render]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderDesc {
    pub renderer: Renderer,
    /// Samples per pixel of the geometry renderer (1 to 4096; the volume renderer
    /// takes one ray per pixel whatever this says).
    pub spp: u32,
    /// The volume renderer draws widened sub-pixel flakes by projection
    /// (`crate::splat`) instead of tracing them through the BVH.
    pub splat: bool,
    /// A camera ray of the volume renderer stops once its transmittance falls
    /// below this (0: never); the light behind is dropped.
    pub min_transmittance: f32,
    /// Most time and lens samples a pixel of the volume renderer takes where it
    /// meets a flake whose motion blur or defocus is sampled (`crate::blur`).
    pub max_blur_samples: u32,
    /// `q` of the sample count `ceil(q (1 + r))` of a blurred pixel (`crate::blur`).
    pub blur_sample_factor: f32,
    /// A marched flake's blur (its streak or circle of confusion, pixels) is sampled
    /// when it is larger than this fraction of the flake's own size (and than half a
    /// pixel); below, the flake is drawn at the frame's time through the pinhole.
    pub blur_threshold: f32,
    /// Whether the volume renderer draws the blur of widened (sub-pixel) flakes in
    /// closed form (a streak and a disc of the same light); `false` samples them as
    /// the near flakes.
    pub blur_analytic: bool,
    /// Whether the volume renderer draws the far snow as a homogeneous medium
    /// (`crate::medium`) beyond where a pixel holds `far_medium_flakes` flakes.
    pub far_medium: bool,
    /// `K` of the far medium's rule: it starts at the distance where a pixel's
    /// footprint, over the depth slab from there to twice as far, holds `K` flakes
    /// on average.
    pub far_medium_flakes: f32,
}

/// How the volume renderer finds the shadows flakes cast on one another.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShadowMethod {
    /// A ray toward the light from each sample, marched through every flake it meets.
    Rays,
    /// The widened (sub-pixel) flakes' shadows from a per-frame grid of optical
    /// depth toward the light (`src/shadow.rs`); marched flakes still march their
    /// rays through the other marched flakes.
    Grid,
}

/// The two renderers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Renderer {
    /// The 3D-texture volume march (equations (16) to (20)).
    Volume,
    /// The reference: the flakes' triangles ray-traced, shaded with the same terms.
    Geometry,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewMode {
    /// The shaded image.
    Shaded,
    /// Each flake coloured by the level of detail it was rendered at.
    Level,
}

#[derive(Debug, Clone, PartialEq)]
pub struct CameraDesc {
    pub position: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov_deg: f32,
    /// Flakes nearer than this (metres) are not simulated.
    pub near: f32,
    /// Flakes farther than this (metres) are not simulated.
    pub far: f32,
    /// The fraction of the frame interval the shutter is open, centred on the
    /// frame's time (0: no motion blur; 0.5: a 180 degree shutter).
    pub shutter: f32,
    /// The f-number of a thin lens (0: the pinhole, no depth of field).
    pub aperture_f: f32,
    /// The lens's focal length, millimetres (its aperture is `focal_length_mm /
    /// aperture_f`).
    pub focal_length_mm: f32,
    /// The distance in focus, metres along the view axis.
    pub focus_distance: f32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SkyDesc {
    /// Linear radiance at the top of the frame.
    pub top: Vec3,
    /// Linear radiance at the bottom of the frame (equal to `top` for a plain sky).
    pub bottom: Vec3,
}

#[derive(Debug, Clone, PartialEq)]
pub struct LightDesc {
    /// Unit direction the light travels in (from the light toward the scene).
    pub direction: Vec3,
    /// `I_0` of (17).
    pub intensity: f32,
    /// `I_a` of (17).
    pub ambient: f32,
    /// Whether flakes shadow one another (self-shadowing inside a flake is always on).
    pub shadows: bool,
    /// How the volume renderer finds those shadows (`src/shadow.rs`).
    pub shadow_method: ShadowMethod,
    /// Whether the ambient term is multiplied by the sky's visibility (issue 11,
    /// item 8): the geometry renderer casts `occlusion_rays` cosine-distributed rays.
    pub ambient_occlusion: bool,
    /// Occlusion rays per hit of the geometry renderer.
    pub occlusion_rays: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ShadingDesc {
    /// `C_i`: isotropic scattering coefficient of snow.
    pub c_iso: f32,
    /// `C_d`: diffuse coefficient.
    pub c_diffuse: f32,
    /// `C_r`: specular coefficient.
    pub c_specular: f32,
    /// `n`: Phong exponent.
    pub phong_exponent: f32,
    /// `gamma`: attenuation per finest-voxel edge of a voxel of density 1.
    pub gamma: f32,
    /// Multiplier of the emission coefficient (brightness of the snow itself).
    pub albedo: Vec3,
}

/// Which crystal shape a prototype is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CrystalKind {
    Dendrite,
    Plate,
    Aggregate,
    /// A user mesh (`[[object]]` with `shape = "obj"`); it does not fall.
    Mesh,
}

/// How many flakes fall, and what they look like.
#[derive(Debug, Clone, PartialEq)]
pub struct SnowDesc {
    /// Number density in flakes per cubic metre of the simulated region.
    pub density: f32,
    /// A fixed number of flakes instead of `density` (the region is the same).
    pub count: Option<u32>,
    /// Number of prototype flakes that the falling flakes instance.
    pub prototypes: u32,
    /// Relative weights of the prototype kinds (normalised by the generator).
    pub mix_dendrite: f32,
    pub mix_plate: f32,
    pub mix_aggregate: f32,
    /// Flake diameter range, millimetres (the tip-to-tip size of one crystal; an
    /// aggregate is made of crystals in this range).
    pub size_mm: (f32, f32),
    pub dendrite: DendriteDesc,
    pub plate: PlateDesc,
    pub aggregate: AggregateDesc,
}

/// Six-armed dendritic star. Lengths are fractions of the crystal radius.
#[derive(Debug, Clone, PartialEq)]
pub struct DendriteDesc {
    /// Arm width, fraction of the radius.
    pub arm_width: f32,
    /// Side branches per side of each arm, inclusive range.
    pub branches: (u32, u32),
    /// Where along the arm the first branch starts, fraction of the radius.
    pub branch_start: f32,
    /// Length of the longest (innermost) branch, fraction of the radius.
    pub branch_length: f32,
    /// Angle between arm and branch, degrees.
    pub branch_angle_deg: f32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PlateDesc {
    /// Probability that a plate is sectored (ridges toward its corners).
    pub sectored: f32,
    /// Probability that a plate has a rim.
    pub rim: f32,
    /// Height of the rim wall, millimetres.
    pub rim_height_mm: f32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct AggregateDesc {
    /// Crystals per aggregate, inclusive range.
    pub crystals: (u32, u32),
}

/// Fall paths.
#[derive(Debug, Clone, PartialEq)]
pub struct FallDesc {
    /// Steady wind, metres per second (world axes; y is up).
    pub wind: Vec3,
    /// Amplitude of the horizontal gusts, metres per second.
    pub gust: f32,
    /// Typical gust period, seconds.
    pub gust_period: f32,
    /// Lateral sway amplitude of each flake, metres.
    pub sway: f32,
    /// Sway period, seconds.
    pub sway_period: f32,
    /// Tumble rate, degrees per second.
    pub tumble_deg_per_s: f32,
    /// Multiplier on the terminal-velocity law.
    pub speed_scale: f32,
}

/// Which 3D texture method renders the flakes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// docs/method.md §3: density and combined normal per voxel.
    Isotropic,
    /// docs/method.md §5: a density sphere and a shading sphere per voxel at fixed directions.
    Basic,
    /// docs/method.md §6: per voxel the exact normals of its sub-polygons.
    Improved,
}

/// How the basic type interpolates its density sphere (docs/method.md §8
/// item 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Interpolation {
    /// `sum rho_i w_i / sum w_i`: a uniform sphere interpolates to itself.
    Normalised,
    /// Equation (21) as printed: `sum rho_i w_i`.
    Source,
}

/// How coarse levels are matched to the finest (docs/method.md §10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Calibration {
    /// The source's plain block averages.
    None,
    /// Each coarse level's density scaled, per view direction, to absorb what the
    /// finest level absorbs.
    Coverage,
    /// `Coverage`, and the direct light reaching each coarse level's samples scaled,
    /// per pair of eye and light directions, to match the finest level's
    /// self-shadowing.
    Shadow,
    /// Each coarse level's density scaled, per eye direction, to the finest level's
    /// mean transmittance, and its direct and ambient emission scaled apart, per eye
    /// (and light) direction, to the finest level's reflected light, all from the
    /// renderer's own march (docs/method.md §10).
    Emission,
}

/// How a texture stores its values (docs/method.md §17).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Storage {
    /// 4-byte floats; the isotropic type on a dense grid.
    Float,
    /// Quantised codes behind the same lookups, only occupied bricks stored.
    Quantized,
}

/// The improved type's data reduction (§6, equations (24) and (25)).
#[derive(Debug, Clone, PartialEq)]
pub struct ReductionDesc {
    /// Most normals kept per voxel, per level (finest first; the last value serves
    /// every coarser level).
    pub max_entries: Vec<u32>,
    /// Keep normals (largest area first) until their share of the voxel's area
    /// reaches this fraction.
    pub kept_fraction: f32,
    /// `C_1`: weight of the lumped area's reflection in (24).
    pub c1: f32,
    /// `C_2`: share of direct light in the lumped reflection of (24).
    pub c2: f32,
    /// `C_3`: weight of the lumped area in the density (25).
    pub c3: f32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TextureDesc {
    /// The method this scene renders with (the first of `methods`).
    pub method: Method,
    /// Every method the config asks for; `render` writes one image per method.
    pub methods: Vec<Method>,
    /// Basic type: orientation count per level, finest first; the last value serves
    /// every coarser level.
    pub orientations: Vec<u32>,
    /// Basic type: how the density sphere is interpolated.
    pub interpolation: Interpolation,
    /// How every level stores its values.
    pub storage: Storage,
    /// Improved type: sub-polygon normals within this angle (degrees) share an entry.
    pub merge_angle_deg: f32,
    /// Improved type: the data reduction.
    pub reduction: ReductionDesc,
    /// Finest grid resolution (voxels per edge), a power of two.
    pub resolution: u32,
    /// Added to the level picked by footprint: positive = coarser.
    pub lod_bias: f32,
    /// Marching step, in voxel edges of the level being marched.
    pub step: f32,
    /// Draw every flake at this level whatever its distance (an object's own
    /// `level` wins); `None`: the level picked by footprint.
    pub level: Option<u32>,
    /// Width, in levels, of the band around each switch between two levels in which
    /// a flake is drawn as a blend of both (0: hard switches; 1: always blending the
    /// two nearest levels).
    pub lod_blend: f32,
    /// How coarse levels are matched to the finest.
    pub calibration: Calibration,
    /// Most bytes the texture cache may need (`texture.memory_budget_mib`, or
    /// `--memory-budget`): a scene whose textures could exceed it is refused before
    /// any is built.
    pub memory_budget: u64,
}

impl ReductionDesc {
    /// The most normals a voxel of level `level` keeps.
    pub fn max_entries_at(&self, level: u32) -> u32 {
        let i = (level as usize).min(self.max_entries.len().saturating_sub(1));
        self.max_entries.get(i).copied().unwrap_or(u32::MAX)
    }

    /// The reduction of level `level` alone (its `max_entries` the only value).
    pub fn for_level(&self, level: u32) -> ReductionDesc {
        ReductionDesc {
            max_entries: vec![self.max_entries_at(level)],
            ..self.clone()
        }
    }
}

impl TextureDesc {
    /// The basic type's orientation count at level `level`.
    pub fn orientations_at(&self, level: u32) -> u32 {
        let i = (level as usize).min(self.orientations.len().saturating_sub(1));
        self.orientations.get(i).copied().unwrap_or(1)
    }
}
