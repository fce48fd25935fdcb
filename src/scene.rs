//! A scene and its frames: the prototypes, the falling flakes, the texture cache, and
//! for each frame the flakes in view with their level of detail and the BVH over them.
//!
//! # Level of detail (the documented rule)
//! A flake at distance `d` from the camera covers pixels of edge `f = d * 2 tan(fov/2) / height`
//! metres. Level `l` of its texture has voxels of edge `e_l = e_0 * 2^l` (`e_0` the finest
//! voxel in metres). The level picked is the one whose voxel best matches the pixel
//! footprint in log scale, shifted by `texture.lod_bias`:
//! `l = clamp(round(log2(f / e_0) + lod_bias), 0, levels - 1)`. It is non-decreasing in `d`.
//! Where even the one-voxel level is smaller than a pixel, its voxel is widened to the
//! pixel footprint (by `k = f / e_coarsest`) and its density scaled by
//! `s`, found from the optical depth `tau` that its level shows along the view so that
//! the widened blob absorbs and sends the same light as the flake at its true size
//! ([`widening_scale`]; `1 / k^2` for a thin flake; see
//! [`Instance::density_scale`] and docs/method.md §10). Coarse levels
//! are reconstructed with soft edges (see `texture::isotropic`), so a flake a few
//! pixels wide or smaller adds the same light to the image wherever it falls between
//! pixel centres instead of flickering between hit and miss.
//!
//! `texture.level` (or an object's own `level`, which wins) replaces the level picked
//! by footprint; at the one-voxel level a sub-pixel flake is still widened, as above.
//!
//! # Blending across a level switch (`texture.lod_blend`)
//! With `x = log2(f / e_0) + lod_bias` the continuous level and a band `b > 0`, a flake
//! with `m = floor(x)` is drawn at level `m + 1` with weight
//! `w = clamp((x - m - 0.5) / b + 0.5, 0, 1)` and at level `m` with `1 - w` (levels
//! clamped to the range): two instances of the same pose, twins (see
//! [`Instance::twin`]), each with its density (and so its emission) scaled by its
//! weight. The volume integrator marches overlapping bounds together, so it sees the
//! density `(1 - w) rho_m + w rho_(m+1)`, which moves continuously with the distance
//! instead of jumping at `x = m + 0.5`. `w` of 0 or 1 gives one instance, as the hard
//! rule; widened flakes and forced levels are never blended, and neither is any flake
//! of the geometry renderer (which reads no level's texture).

use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::{Affine3A, Mat3, Quat, Vec3};
use rand::Rng;
use rayon::prelude::*;

use crate::accel::FlakeBvh;
use crate::cache::TextureCache;
use crate::camera::Camera;
use crate::config::{
    CrystalKind, Method, ObjectDesc, ObjectShape, Renderer, SceneDesc, TextureDesc, MAX_FLAKES,
};
use crate::error::{Error, Result};
use crate::fall::{terminal_velocity, FallModel, FallPath, Region};
use crate::flake::{generate_prototypes, Prototype};
use crate::math::{rng, Bounds, Ray, Stream};
use crate::texture::profile::{depths_along, widening_scale};
use crate::texture::{GridFrame, Texture};

/// A budget in bytes as the messages print it (`8192 MiB (8.0 GiB)`; `64 MiB` below a
/// GiB).
fn budget_text(bytes: u64) -> String {
    if bytes < 1 << 30 {
        format!("{} MiB", bytes >> 20)
    } else {
        format!("{} MiB ({:.1} GiB)", bytes >> 20, bytes as f64 / GIB)
    }
}

/// A size in bytes for messages, in the largest unit that leaves at least 1 (`512
/// bytes`, `3.5 KiB`, `27.0 MiB`, `1.5 GiB`), so that a small size never reads as
/// `0.0 GiB`.
pub fn human_bytes(b: f64) -> String {
    const KIB: f64 = 1024.0;
    if b < KIB {
        format!("{b:.0} bytes")
    } else if b < KIB * KIB {
        format!("{:.1} KiB", b / KIB)
    } else if b < GIB {
        format!("{:.1} MiB", b / (KIB * KIB))
    } else {
        format!("{:.1} GiB", b / GIB)
    }
}
const GIB: f64 = (1u64 << 30) as f64;

/// One falling flake: which prototype it instances and how it falls.
#[derive(Debug, Clone, Copy)]
pub struct Flake {
    pub prototype: u32,
    pub path: FallPath,
}

/// An object placed by hand (`[[object]]`) and the prototype it instances.
#[derive(Debug, Clone)]
pub struct PlacedObject {
    pub prototype: u32,
    pub desc: ObjectDesc,
}

/// The whole scene, built once per run.
pub struct Scene {
    pub desc: SceneDesc,
    pub camera: Camera,
    /// The generated snow prototypes (`snow.prototypes` of them), then one per OBJ object.
    pub prototypes: Arc<Vec<Prototype>>,
    pub cache: TextureCache,
    pub fall: FallModel,
    /// Flakes simulated: ids `0..flake_count`, each made from its id alone
    /// ([`Scene::flake`]), none stored.
    flake_count: u32,
    /// The snow's prototypes (the first `snow_prototypes` of `prototypes`).
    snow_prototypes: u32,
    /// The flakes binned by prototype and start, so that a frame places only those
    /// that may be in view ([`crate::cull`]).
    cells: crate::cull::FlakeCells,
    /// Instance ids `flake_count + j` in a frame are `objects[j]`.
    pub objects: Vec<PlacedObject>,
    /// Unit direction toward the light, world space.
    pub to_light: Vec3,
    /// Per prototype, its triangles for the geometry renderer, built on first use.
    geometry: Vec<std::sync::OnceLock<PrototypeGeometry>>,
    /// Per prototype, the self-shadow of its widened (one-voxel) level over pairs of
    /// view and light directions ([`crate::texture::blob::SelfLightTable`]), built
    /// by the first frame that widens one of its flakes.
    widened: Vec<std::sync::OnceLock<crate::texture::blob::SelfLightTable>>,
    /// Per prototype and level, its absorbed area toward every direction for the
    /// shadow grid ([`crate::shadow::AreaTable`]), built by the first frame that
    /// needs it.
    shadow_areas: Vec<Vec<std::sync::OnceLock<crate::shadow::AreaTable>>>,
    /// With `render.far_medium` (volume renderer), the medium that replaces the far
    /// flakes ([`crate::medium`]); `None` without, or when its rule puts its start
    /// at `far` or beyond.
    pub medium: Option<crate::medium::FarMedium>,
}

/// One prototype's triangles in flake space (mm), for the geometry reference
/// renderer: polygons fanned into triangles, each with its polygon's unit front
/// normal and polygon id (for its materials' sides).
pub struct PrototypeGeometry {
    pub bvh: crate::accel::TriangleBvh,
    /// Unit front normal of each triangle (its polygon's).
    pub normals: Vec<Vec3>,
    /// Polygon of each triangle.
    pub polygon: Vec<u32>,
    /// The sides of the prototype's materials, resolved against `[shading]`.
    pub sides: crate::texture::aniso::SideTable,
}

impl PrototypeGeometry {
    pub fn new(p: &Prototype, shading: &crate::config::ShadingDesc) -> PrototypeGeometry {
        let (mut tris, mut normals, mut polygon) = (Vec::new(), Vec::new(), Vec::new());
        for (i, poly) in p.mesh.polygons.iter().enumerate() {
            let n = poly.normal();
            if n == Vec3::ZERO {
                continue;
            }
            for k in 1..poly.verts.len().saturating_sub(1) {
                tris.push([poly.verts[0], poly.verts[k], poly.verts[k + 1]]);
                normals.push(n);
                polygon.push(i as u32);
            }
        }
        PrototypeGeometry {
            bvh: crate::accel::TriangleBvh::new(&tris),
            normals,
            polygon,
            sides: crate::texture::aniso::SideTable::new(&p.materials, shading),
        }
    }
}

/// A flake in one frame.
#[derive(Debug, Clone)]
pub struct Instance {
    /// A flake id ([`Scene::flake`]), or `flake_count() + j` for `Scene::objects[j]`.
    pub flake: u32,
    pub prototype: u32,
    pub level: u32,
    /// The level's texture; `None` when the scene is traced by the geometry
    /// renderer, which reads no texture (none is built).
    pub texture: Option<Arc<Texture>>,
    /// Camera-relative world (m) to the level's grid coordinates. For the geometry
    /// renderer, which reads no grid, camera-relative world to flake space instead
    /// ([`Instance::flake_from_world`]): one transform per instance, not two.
    pub grid_from_world: Affine3A,
    /// Resolution of the level.
    pub n: u32,
    /// Finest voxels per voxel of this level: `2^level`.
    pub fine_per_voxel: f32,
    /// Density multiplier: 1, or for a sub-pixel flake drawn `k` times larger the
    /// factor that keeps the light it absorbs and sends over its whole area (see
    /// [`widening_scale`]); also the fade at the ends of the range and a
    /// blended twin's weight.
    pub density_scale: f32,
    /// `k`: how many times larger than its one-voxel level the flake is drawn (1 for
    /// every flake whose texture is at least a pixel).
    pub blow_up: f32,
    /// The part of `density_scale` that widening alone contributes
    /// ([`widening_scale`], 1 for a flake that is not widened). The light
    /// inside a widened flake is attenuated as inside the flake at its true size, so
    /// its own depth toward the light leaves this factor out.
    pub widening: f32,
    /// For a widened flake (`blow_up > 1`), less than a pixel across: the light's
    /// transmittance through the other flakes, found once per frame at its centre by
    /// the first ray that needs it (with `light.shadows`).
    pub shadow: std::sync::OnceLock<f32>,
    /// For a widened flake: the light's mean transmittance through the flake itself
    /// ([`crate::texture::blob::self_light`], read from its prototype's table); 1
    /// for every other flake, which is shadowed sample by sample.
    pub self_light: f32,
    /// Unit direction toward the light, in grid space.
    pub to_light: Vec3,
    /// `texture.calibration = "coverage"`: the factor on the direct light reaching
    /// this coarse level's samples that matches the finest level's self-shadowing
    /// ([`crate::texture::calibrate`]); 1 otherwise.
    pub light_calibration: f32,
    /// `texture.calibration = "emission"`: the factor on the ambient light this
    /// coarse level's samples send, matching the finest level's; 1 otherwise.
    pub ambient_calibration: f32,
    /// What a density lookup toward the light needs ([`Texture::facing`]), made by
    /// the first lookup that needs it.
    pub light_weights: std::sync::OnceLock<Vec<(u32, f32)>>,
    /// `[light] ambient_occlusion` with the volume renderer: the level's sky
    /// visibility table ([`crate::texture::sky`]); `None` otherwise.
    pub sky: Option<Arc<crate::texture::sky::SkyTable>>,
    /// Distance from the camera to the flake centre, metres.
    pub distance: f32,
    /// Camera-relative world bounds.
    pub bounds: Bounds,
    /// With `texture.lod_blend`, the index in `Frame::instances` of the same flake
    /// drawn at the other of its two blended levels (each twin's `density_scale`
    /// carries its weight); they shade and shadow as one flake.
    pub twin: Option<u32>,
    /// For a flake whose blur is sampled ([`BlurKind::Sampled`], and every moving
    /// flake of the geometry renderer): its displacement over the open shutter
    /// (camera-relative world, metres); a camera sample at `shift` sees it `shift *
    /// sweep` from where the frame places it. Zero otherwise.
    pub sweep: Vec3,
    /// For a flake whose blur is sampled: that blur (the larger of its streak and
    /// its circle of confusion) over its own size, both in pixels, which sets how
    /// many samples a pixel meeting it takes ([`crate::blur::count_for`]). 0
    /// otherwise.
    pub blur: f32,
}

/// How a flake moves over the open shutter (`camera.shutter`): the displacement of
/// its centre from the shutter's opening to its closing (camera-relative world,
/// metres), and how far its path bends from that straight line (the distance from
/// the frame's position to the chord's midpoint).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Motion {
    pub sweep: Vec3,
    pub bend: f32,
    /// A placed object that spins (the geometry renderer turns it over the
    /// shutter; the volume renderer does not turn flakes).
    pub turns: bool,
}

impl Motion {
    /// A motion with every component finite (a non-finite one is no motion).
    fn checked(sweep: Vec3, bend: f32) -> Motion {
        if sweep.is_finite() && bend.is_finite() {
            Motion {
                sweep,
                bend,
                turns: false,
            }
        } else {
            Motion::default()
        }
    }

    fn is_still(&self) -> bool {
        self.sweep == Vec3::ZERO && self.bend == 0.0 && !self.turns
    }
}

/// How many times its sweep and its lens blur radius a blurred flake's bound may
/// reach beyond its still bound (see `Scene::blur_margin`).
const BLUR_REACH: f32 = 3.5;

/// How the volume renderer draws a flake's motion blur and defocus (docs/method.md
/// §18).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlurKind {
    /// At the frame's time through the lens centre (no blur, or too little to see).
    Still,
    /// A widened flake's blob stretched along its sweep and widened to its circle of
    /// confusion, in closed form.
    Analytic,
    /// Time and lens sampled per pixel.
    Sampled,
}

/// The level (or two) a flake is drawn at, from [`Scene::pick_levels`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelPick {
    /// The level drawn, with weight `1 - w` when blended.
    pub level: u32,
    /// `k >= 1`: the blow-up of a sub-pixel flake at the one-voxel level.
    pub blow_up: f32,
    /// The coarser level blended in and its weight `w` in (0, 1).
    pub blend: Option<(u32, f32)>,
}

/// What one frame needs to be rendered.
pub struct Frame {
    pub index: u32,
    pub instances: Vec<Instance>,
    /// The BVH that camera rays walk: every instance but the splats.
    pub bvh: FlakeBvh,
    /// With splats and `light.shadows`, the BVH over every instance, which shadow
    /// rays walk; `None`: they walk `bvh`.
    pub shadow_bvh: Option<FlakeBvh>,
    /// The instances drawn by projection (`render.splat`: the widened ones), in
    /// increasing order.
    pub splat_ids: Vec<u32>,
    /// Their binned records, made by the volume integrator on first use.
    pub splats: std::sync::OnceLock<crate::splat::SplatSet>,
    /// With `light.shadows` and `light.shadow_method = "grid"` (volume renderer):
    /// the grid of optical depth toward the light over every instance.
    pub shadow_grid: Option<crate::shadow::ShadowGrid>,
    /// Whether the scene's far medium ([`Scene::medium`]) is drawn in this frame:
    /// in every prepared frame, not in an empty one (what lies behind the snow).
    pub far_medium: bool,
    /// With shadows, the light's transmittance at the far medium's stretches
    /// ([`crate::medium::FarMedium::light_table`]), made by the volume integrator
    /// before the pixels run.
    pub medium_light: std::sync::OnceLock<Option<crate::medium::LightTable>>,
}

impl Frame {
    /// Frame `index` with no flake in it (nor a far medium): what each pixel shows
    /// behind the snow.
    pub fn empty(index: u32) -> Frame {
        let mut bvh = FlakeBvh::new();
        bvh.build(&[]);
        Frame {
            index,
            instances: Vec::new(),
            bvh,
            shadow_bvh: None,
            splat_ids: Vec::new(),
            splats: std::sync::OnceLock::new(),
            shadow_grid: None,
            far_medium: false,
            medium_light: std::sync::OnceLock::new(),
        }
    }

    /// Flakes in view: instances, a blended flake's two twins counted once.
    pub fn flakes_in_view(&self) -> usize {
        let twins = self.instances.iter().filter(|i| i.twin.is_some()).count();
        self.instances.len() - twins / 2
    }
}

/// Time spent preparing a frame, by phase.
#[derive(Debug, Clone, Copy, Default)]
pub struct PrepareTimes {
    pub fall: Duration,
    pub textures: Duration,
    pub bvh: Duration,
}

impl Scene {
    /// The scene of `desc`; an input error if it would simulate more than
    /// [`crate::config::MAX_FLAKES`] flakes.
    pub fn new(desc: &SceneDesc) -> Result<Scene> {
        // Step 1: what the scene would hold must fit in memory, checked before any
        // large allocation.
        let camera = Camera::new(&desc.camera, &desc.output);
        // The geometry renderer builds no texture, so it needs no texture memory.
        let volume = desc.render.renderer == Renderer::Volume;
        if volume {
            check_dense_memory(desc)?;
        }
        // The region uses the largest flake a prototype can be; an aggregate's
        // crystals may reach out to twice the largest crystal diameter.
        let margin = 2.0 * desc.snow.size_mm.1 * 1e-3;
        let region = Region::around_view(&desc.camera, camera.aspect(), margin);
        let count = match desc.snow.count {
            Some(c) => c as f64,
            None => (desc.snow.density as f64 * region.volume() as f64).round(),
        };
        if count > MAX_FLAKES as f64 {
            return Err(Error::key(
                "snow.density",
                format!(
                    "{} flakes per cubic metre in the {:.1} cubic metres the camera sees (near to far) make {:.3e} flakes; allowed: at most {MAX_FLAKES} (lower snow.density or camera.far, or set snow.count)",
                    desc.snow.density,
                    region.volume(),
                    count
                ),
            ));
        }
        let count = count as u32;

        // Step 2: prototypes (the snow's, then the placed meshes'), cache, fall paths.
        let mut protos = generate_prototypes(&desc.snow, desc.seed);
        let snow_prototypes = protos.len() as u32;
        let mut objects = Vec::with_capacity(desc.objects.len());
        for (j, o) in desc.objects.iter().enumerate() {
            let prototype = match &o.shape {
                ObjectShape::Flake { prototype } => *prototype,
                ObjectShape::Helix { size_mm } => {
                    let (mesh, materials) = crate::flake::helix::helix(*size_mm);
                    protos.push(Prototype {
                        kind: CrystalKind::Mesh,
                        size_mm: 2.0 * mesh.radius(),
                        mesh,
                        materials,
                    });
                    protos.len() as u32 - 1
                }
                ObjectShape::Obj { path, size_mm } => {
                    protos.push(mesh_prototype(path, *size_mm).map_err(|mut e| {
                        e.message = format!("{} (the mesh of object[{j}].path)", e.message);
                        e
                    })?);
                    protos.len() as u32 - 1
                }
            };
            objects.push(PlacedObject {
                prototype,
                desc: o.clone(),
            });
        }
        let prototypes = Arc::new(protos);
        let geometry = (0..prototypes.len())
            .map(|_| std::sync::OnceLock::new())
            .collect();
        let widened = (0..prototypes.len())
            .map(|_| std::sync::OnceLock::new())
            .collect();
        // Every prototype's grid has the levels of `texture.resolution` (a power of 2).
        let levels = desc.texture.resolution.trailing_zeros() as usize + 1;
        let shadow_areas = (0..prototypes.len())
            .map(|_| (0..levels).map(|_| std::sync::OnceLock::new()).collect())
            .collect();
        if volume {
            check_sparse_memory(&desc.texture, &prototypes)?;
        }
        // Sky visibility tables only where they are read: the volume renderer with
        // the ambient term occluded.
        let sky = volume && desc.light.ambient_occlusion && desc.light.ambient > 0.0;
        let cache =
            TextureCache::new(prototypes.clone(), &desc.texture, &desc.shading).with_sky(sky);
        let fall = FallModel::new(&desc.fall, desc.seed, region);
        // Each flake's prototype and path come from its id alone (Scene::flake);
        // the flakes are binned here by the cell of their start, and their paths
        // made for the flakes a frame may see.
        let drifts = (0..snow_prototypes)
            .map(|p| {
                let proto = &prototypes[p as usize];
                fall.drift(terminal_velocity(proto.kind, proto.size_mm))
            })
            .collect();
        let cells = crate::cull::FlakeCells::new(&fall, count, drifts, |id| {
            (
                flake_prototype(desc.seed, snow_prototypes, id),
                fall.start(id),
            )
        });
        let mut scene = Scene {
            desc: desc.clone(),
            camera,
            prototypes,
            cache,
            fall,
            flake_count: count,
            snow_prototypes,
            cells,
            objects,
            to_light: -desc.light.direction.normalize(),
            geometry,
            widened,
            shadow_areas,
            medium: None,
        };
        // Step 3: the far medium, from the textures of the levels its flakes use.
        if volume && desc.render.far_medium {
            scene.medium = scene.far_medium();
        }
        Ok(scene)
    }

    /// The far medium by its rule ([`crate::medium`]), `None` if it starts at
    /// `far` or beyond (or there is no snow). Builds the textures and tables of the
    /// levels the far flakes are drawn at, which the first frame needs anyway.
    fn far_medium(&self) -> Option<crate::medium::FarMedium> {
        use crate::medium::{self, FarMedium, FlakeLight};
        let cam = &self.desc.camera;
        if self.snow_prototypes == 0 || self.flake_count == 0 {
            return None;
        }
        let n = self.flake_count as f64 / self.fall.region().volume() as f64;
        let start = medium::start_distance(
            n,
            self.camera.footprint(1.0) as f64,
            self.desc.render.far_medium_flakes as f64,
        )
        .max(1.5 * cam.near as f64) as f32;
        if start.is_nan() || start >= cam.far {
            return None;
        }
        let far = cam.far;
        let reference = (0.5 * (start.powi(3) + far.powi(3))).cbrt();
        // Each snow prototype as its one-voxel level (the mean field of the flake, which
        // the widening keeps the light of) with the widening it has there, at least
        // a little (so drawn as a blob, lit through its own table), its texture and
        // tables.
        let picks: Vec<(u32, f32)> = (0..self.snow_prototypes)
            .map(|p| {
                let frame = self.cache.frame(p);
                let (_, k) = self.pick_level(frame.fine_voxel() * 1e-3, frame.levels(), reference);
                (frame.levels() - 1, k.max(1.001))
            })
            .collect();
        let needed: Vec<(u32, u32)> = picks
            .iter()
            .enumerate()
            .map(|(p, &(level, _))| (p as u32, level))
            .collect();
        self.cache.ensure(&needed);
        crate::texture::blob::widening_table();
        for (p, &(level, _)) in picks.iter().enumerate() {
            self.widened_table(p as u32, level);
        }
        // Absorbed areas at the scene's gamma (a small one for gamma 0, where only
        // the area over gamma, the projected mass, is used).
        let gamma = self.desc.shading.gamma;
        let gamma_area = gamma.max(1e-4);
        let textures: Vec<Arc<crate::texture::Texture>> = needed
            .iter()
            .map(|&(p, level)| self.cache.level(p, level).texture)
            .collect();
        let flakes = medium::samples(self.snow_prototypes);
        // Each prototype's share of the simulated flakes: its bins' count (or, where
        // the flakes are not binned, counted from their ids).
        let shares = self.cells.prototype_counts().unwrap_or_else(|| {
            let mut shares = vec![0u64; self.snow_prototypes as usize];
            for id in 0..self.flake_count {
                shares[flake_prototype(self.desc.seed, self.snow_prototypes, id) as usize] += 1;
            }
            shares
        });
        let dirs = FarMedium::node_directions(&self.camera);
        let light = medium::gather(&dirs, &flakes, |d, (id, p, rotation)| {
            let (level, k) = picks[p as usize];
            let rel = d * reference;
            let inst = self.instance(id, p, rel, rotation, level, k);
            // The hat's absorbed area at true size along the view, as the widening
            // keeps it: depth scale gamma v c f (value along the view, calibration,
            // finest voxels per voxel).
            let view = (rotation.inverse() * rel).normalize_or_zero();
            let v = crate::texture::blob::value_along(&textures[p as usize], view, &mut Vec::new());
            let calibration = inst.density_scale / inst.widening;
            let a = gamma_area * v * calibration * inst.fine_per_voxel;
            let voxel_m = self.cache.frame(p).fine_voxel() * 1e-3 * inst.fine_per_voxel;
            let area =
                crate::texture::blob::widening_table().absorbed_area(view, a) * voxel_m * voxel_m;
            let (direct, ambient) = inst.blob_light(self).unwrap_or_default();
            FlakeLight {
                weight: shares[p as usize] as f64,
                area_over_gamma: (area / gamma_area) as f64,
                direct,
                ambient,
            }
        });
        Some(FarMedium::new((start, cam.near, far), n, &light, gamma))
    }

    /// The share of its light flake `flake` keeps at `distance`: [`Scene::fade`]
    /// for a falling flake, 1 for a placed object (which does not fade).
    pub fn light_share(&self, flake: u32, distance: f32) -> f32 {
        if flake < self.flake_count {
            self.fade(distance)
        } else {
            1.0
        }
    }

    /// The density factor that fades instance `inst` of a flake: [`Scene::fade`];
    /// for a flake widened by the volume renderer its widening holds the fade
    /// already ([`Scene::light_share`]), and only a flake faded out altogether is
    /// zeroed. (The geometry renderer reads the factor as the share of samples that
    /// see the flake.)
    fn fade_of(&self, inst: &Instance) -> f32 {
        let fade = self.fade(inst.distance);
        if inst.blow_up > 1.0 && inst.texture.is_some() {
            if fade > 0.0 {
                1.0
            } else {
                0.0
            }
        } else {
            fade
        }
    }

    /// Where the explicit flakes end: `camera.far`, or with a far medium the end of
    /// its band.
    pub fn explicit_far(&self) -> f32 {
        self.medium
            .as_ref()
            .map_or(self.desc.camera.far, |m| m.full)
    }

    /// Flakes simulated (ids `0..flake_count()`).
    pub fn flake_count(&self) -> usize {
        self.flake_count as usize
    }

    /// Flake `id`: its prototype and fall path, made from the seed and the id.
    pub fn flake(&self, id: u32) -> Flake {
        make_flake(
            self.desc.seed,
            self.snow_prototypes,
            &self.prototypes,
            &self.fall,
            id,
        )
    }

    /// The flakes that may be in view at time `t` ([`crate::cull`]), in id order.
    fn candidates(&self, t: f64) -> Vec<u32> {
        // Per prototype, its half extent and coarsest voxel (metres).
        // With a shutter, how far a flake may move from its frame position (half the
        // shutter at its fastest), and with a lens, how far its blur reaches.
        let h = 0.5 * self.shutter_seconds();
        let sizes: Vec<(f64, f64, f64)> = (0..self.snow_prototypes)
            .map(|p| {
                let f = self.cache.frame(p);
                let fine = f.fine_voxel() as f64 * 1e-3;
                let proto = &self.prototypes[p as usize];
                let moving = if h > 0.0 {
                    let drift = self
                        .fall
                        .drift(terminal_velocity(proto.kind, proto.size_mm));
                    h * self.fall.speed_bound(drift)
                } else {
                    0.0
                };
                (
                    f.half_extent as f64 * 1e-3,
                    fine * (1u64 << (f.levels() - 1)) as f64,
                    moving,
                )
            })
            .collect();
        let lens = self.camera.lens_radius as f64;
        let focus = self.camera.focus as f64;
        self.cells.candidates(
            &self.fall,
            &self.camera,
            self.desc.camera.position.as_dvec3(),
            self.explicit_far(),
            t,
            |p, d| {
                let (half, coarsest, moving) = sizes[p];
                // The lens's blur radius at any depth up to d: R |z - f| / f <= R (d + f) / f.
                let blur = if lens > 0.0 {
                    lens * (d + focus) / focus
                } else {
                    0.0
                };
                let reach = BLUR_REACH as f64 * (2.0 * moving + blur);
                crate::cull::bound_radius(&self.camera, half, coarsest, d) + reach
            },
        )
    }

    /// Bytes the simulated flakes take between frames (their cells).
    pub fn flake_bytes(&self) -> usize {
        self.cells.bytes()
    }

    /// Prototype `p`'s triangles, built by the first caller.
    pub fn geometry(&self, p: u32) -> &PrototypeGeometry {
        self.geometry[p as usize].get_or_init(|| {
            PrototypeGeometry::new(&self.prototypes[p as usize], &self.desc.shading)
        })
    }

    /// Time of frame `k`, seconds.
    pub fn time(&self, frame: u32) -> f64 {
        frame as f64 / self.desc.output.fps as f64
    }

    /// Camera-relative position of flake `path` at time `t`, wrapped into the region.
    /// Computed in f64 so a scene far from the origin keeps its precision.
    pub fn relative_position(&self, path: &FallPath, t: f64) -> Vec3 {
        self.fall
            .position_relative(path, t, self.desc.camera.position.as_dvec3())
    }

    /// The level of detail for a flake whose finest voxel is `fine_voxel_m` metres at
    /// `distance` metres, and the blow-up factor `k >= 1` for sub-pixel flakes.
    pub fn pick_level(&self, fine_voxel_m: f32, levels: u32, distance: f32) -> (u32, f32) {
        let footprint = self.camera.footprint(distance.max(1e-9));
        let coarsest_level = levels - 1;
        let coarsest = fine_voxel_m * (1u64 << coarsest_level) as f32;
        let k = footprint / coarsest;
        if k > 1.0 {
            // Smaller than a pixel even at one voxel: that voxel, widened, whatever
            // the bias (a finer level widened would not keep the flake's light). Not
            // widened so far that its bound (a radius of about 2.6 k voxels) reaches
            // the camera, which would then sit inside the flake and see it in every
            // pixel: where one pixel spans tens of degrees (a field of view near 179
            // degrees, an image a few pixels high) the flake stays smaller than the
            // pixel, seen by the rays that meet it.
            let most = (distance / (3.0 * coarsest)).max(1.0);
            return (coarsest_level, k.min(most));
        }
        let ideal = (footprint / fine_voxel_m).log2() + self.desc.texture.lod_bias;
        (ideal.round().clamp(0.0, coarsest_level as f32) as u32, 1.0)
    }

    /// The level or two levels a flake is drawn at (see the module's doc):
    /// [`Scene::pick_level`], or the `forced` level (widened, as there, only at the
    /// one-voxel level), or with `texture.lod_blend > 0` (and `blend`) the two levels
    /// around the continuous level and the coarser one's weight.
    pub fn pick_levels(
        &self,
        fine_voxel_m: f32,
        levels: u32,
        distance: f32,
        forced: Option<u32>,
        blend: bool,
    ) -> LevelPick {
        let coarsest_level = levels - 1;
        let hard = |level, blow_up| LevelPick {
            level,
            blow_up,
            blend: None,
        };
        let (level, k) = self.pick_level(fine_voxel_m, levels, distance);
        if let Some(l) = forced {
            let l = l.min(coarsest_level);
            // Only the one-voxel level is widened: a finer level is at least a pixel
            // wherever the rule would pick it, and is drawn as asked elsewhere.
            let widened = l == coarsest_level && k > 1.0;
            return hard(l, if widened { k } else { 1.0 });
        }
        let band = self.desc.texture.lod_blend;
        if k > 1.0 || band <= 0.0 || !blend {
            return hard(level, k);
        }
        let footprint = self.camera.footprint(distance.max(1e-9));
        let x = (footprint / fine_voxel_m).log2() + self.desc.texture.lod_bias;
        let m = x.floor();
        let w = ((x - m - 0.5) / band + 0.5).clamp(0.0, 1.0);
        let clamp = |l: f32| l.clamp(0.0, coarsest_level as f32) as u32;
        let (lo, hi) = (clamp(m), clamp(m + 1.0));
        if lo == hi || w <= 0.0 {
            hard(lo, 1.0)
        } else if w >= 1.0 {
            hard(hi, 1.0)
        } else {
            LevelPick {
                level: lo,
                blow_up: 1.0,
                blend: Some((hi, w)),
            }
        }
    }

    /// [`Scene::prepare`] with a new BVH and the phase times dropped: frame `index`
    /// ready for [`crate::render::render_frame`].
    pub fn prepare_frame(&self, index: u32) -> Frame {
        self.prepare(index, FlakeBvh::new(), &mut PrepareTimes::default())
    }

    /// Frame `index` of `instances`: the BVH over them (`bvh`'s buffers reused) and,
    /// with `render.splat`, the widened ones set apart as splats (out of the camera
    /// rays' BVH, and in a second one over everything when shadow rays need them).
    pub fn assemble(&self, index: u32, instances: Vec<Instance>, bvh: FlakeBvh) -> Frame {
        let bounds: Vec<Bounds> = instances.iter().map(|i| i.bounds).collect();
        let splat_ids: Vec<u32> = if self.desc.render.splat {
            instances
                .iter()
                .enumerate()
                .filter(|(_, i)| i.splatted())
                .map(|(k, _)| k as u32)
                .collect()
        } else {
            Vec::new()
        };
        let mut bvh = bvh;
        let mut shadow_bvh = None;
        if splat_ids.is_empty() {
            bvh.build(&bounds);
        } else {
            let mut splat = splat_ids.iter().peekable();
            let marched: Vec<u32> = (0..instances.len() as u32)
                .filter(|k| {
                    if splat.peek() == Some(&k) {
                        splat.next();
                        false
                    } else {
                        true
                    }
                })
                .collect();
            bvh.build_subset(&bounds, &marched);
            // Shadow rays walk every flake, but with the shadow grid, which holds
            // the splatted ones.
            let grid = self.desc.light.shadow_method == crate::config::ShadowMethod::Grid;
            if self.desc.light.shadows && self.desc.shading.gamma > 0.0 && !grid {
                let mut all = FlakeBvh::new();
                all.build(&bounds);
                shadow_bvh = Some(all);
            }
        }
        let shadow_grid = self.shadow_grid(&instances);
        Frame {
            index,
            instances,
            bvh,
            shadow_bvh,
            splat_ids,
            splats: std::sync::OnceLock::new(),
            shadow_grid,
            far_medium: true,
            medium_light: std::sync::OnceLock::new(),
        }
    }

    /// The frame's shadow grid (`src/shadow.rs`), when the scene asks for one: each
    /// instance's absorbed area toward the light at its true size (its level's
    /// [`crate::shadow::AreaTable`] at the instance's light direction, times its
    /// density scale without the widening, in square metres) deposited at its centre.
    fn shadow_grid(&self, instances: &[Instance]) -> Option<crate::shadow::ShadowGrid> {
        let light = &self.desc.light;
        let gamma = self.desc.shading.gamma;
        if !(light.shadows
            && light.shadow_method == crate::config::ShadowMethod::Grid
            && gamma > 0.0
            && self.desc.render.renderer == Renderer::Volume)
        {
            return None;
        }
        // Without a widened flake there is nothing for the grid to hold: every flake
        // marches its shadow rays.
        if !instances.iter().any(|i| i.blow_up > 1.0) {
            return None;
        }
        // The tables this frame needs, each built once (in parallel over keys; a
        // table builds on one thread, so the same bytes whatever the count).
        let mut keys: Vec<(u32, u32)> = instances.iter().map(|i| (i.prototype, i.level)).collect();
        keys.sort_unstable();
        keys.dedup();
        let table = |p: u32, level: u32| {
            self.shadow_areas[p as usize][level as usize].get_or_init(|| {
                let texture = self.cache.level(p, level).texture;
                crate::shadow::AreaTable::build(&texture, (1u64 << level) as f32, gamma)
            })
        };
        keys.par_iter().for_each(|&(p, level)| {
            table(p, level);
        });
        let centres: Vec<Vec3> = instances.iter().map(|i| i.bounds.center()).collect();
        let widened: Vec<bool> = instances.iter().map(|i| i.blow_up > 1.0).collect();
        let areas: Vec<f32> = instances
            .par_iter()
            .map(|i| {
                let fine_m = self.cache.frame(i.prototype).fine_voxel() * 1e-3;
                // A widened flake's fade is in its widening: its share, here.
                let share = if i.blow_up > 1.0 && i.texture.is_some() {
                    self.light_share(i.flake, i.distance)
                } else {
                    1.0
                };
                let scale = i.density_scale / i.widening * share;
                table(i.prototype, i.level).get(i.to_light) * scale * fine_m * fine_m
            })
            .collect();
        // At true size: a widened flake's bound is blown up by its widening.
        let diameter = instances
            .iter()
            .map(|i| (i.bounds.max - i.bounds.min).length() / i.blow_up.max(1.0))
            .fold(0.0f32, f32::max);
        Some(crate::shadow::ShadowGrid::build(
            &centres,
            &areas,
            &widened,
            self.to_light,
            diameter,
        ))
    }

    /// Everything frame `index` needs: flakes in view, their levels, the textures
    /// they use (built now if new), and the BVH over their bounds. A flake blended
    /// between two levels (`texture.lod_blend`) is two instances, next to each other
    /// (its finer level first), linked by [`Instance::twin`]; the order is the flakes'
    /// then the objects', so it does not depend on the thread count.
    pub fn prepare(&self, index: u32, bvh: FlakeBvh, times: &mut PrepareTimes) -> Frame {
        let t = self.time(index);
        let start = Instant::now();
        // Step 1: positions and orientations; keep what the camera can see.
        let forced = self.desc.texture.level;
        // Only the flakes that may be in view (crate::cull), in parallel; the order
        // stays the flakes' own.
        let candidates = self.candidates(t);
        // Each flake's motion over the shutter is found here once, for its
        // visibility and its instance.
        let placed: Vec<(u32, u32, Vec3, LevelPick, Motion)> = candidates
            .par_iter()
            .with_min_len(1024)
            .filter_map(|&id| {
                let flake = self.flake(id);
                let rel = self.relative_position(&flake.path, t);
                // Past a far medium's band the flakes are gone (placed objects stay).
                let d = rel.length();
                if self.medium.is_some() && (d.is_nan() || d >= self.explicit_far()) {
                    return None;
                }
                let motion = self.flake_motion(&flake.path, t);
                self.visible_level(flake.prototype, rel, forced, self.blur_margin(rel, motion))
                    .map(|pick| (id, flake.prototype, rel, pick, motion))
            })
            .collect();
        drop(candidates);
        let mut placed_objects = Vec::new();
        for (j, o) in self.objects.iter().enumerate() {
            let (rel, rotation) = self.object_pose(&o.desc, t);
            let motion = self.object_motion(&o.desc);
            let margin = self.blur_margin(rel, motion);
            if let Some(pick) =
                self.visible_level(o.prototype, rel, o.desc.level.or(forced), margin)
            {
                placed_objects.push((j, rel, rotation, pick));
            }
        }
        times.fall += start.elapsed();

        // Step 2: make sure every (prototype, level) in use is built.
        let start = Instant::now();
        let levels_of = |p: u32, pick: &LevelPick| {
            std::iter::once((p, pick.level)).chain(pick.blend.map(|(l, _)| (p, l)))
        };
        let mut needed: Vec<(u32, u32)> = placed
            .iter()
            .flat_map(|(_, p, _, pick, _)| levels_of(*p, pick))
            .chain(
                placed_objects
                    .iter()
                    .flat_map(|(j, _, _, pick)| levels_of(self.objects[*j].prototype, pick)),
            )
            .collect();
        needed.sort_unstable();
        needed.dedup();
        if self.desc.render.renderer == Renderer::Volume {
            self.cache.ensure(&needed);
            // The self-shadow tables of the widened levels, before the instances are
            // made in parallel: a table builds in parallel itself, and a thread that
            // took an instance's task while building must not wait on its own build.
            let mut widened: Vec<u32> = placed
                .iter()
                .filter(|(_, _, _, pick, _)| pick.blow_up > 1.0)
                .map(|(_, p, _, _, _)| *p)
                .chain(
                    placed_objects
                        .iter()
                        .filter(|(_, _, _, pick)| pick.blow_up > 1.0)
                        .map(|(j, _, _, _)| self.objects[*j].prototype),
                )
                .collect();
            widened.sort_unstable();
            widened.dedup();
            if !widened.is_empty() {
                crate::texture::blob::widening_table();
            }
            for p in widened {
                self.widened_table(p, self.cache.frame(p).levels() - 1);
            }
        }
        times.textures += start.elapsed();

        // Step 3: instances and their bounds, then the BVH.
        let start = Instant::now();
        // Each flake's instance (or blended pair) in parallel, in the flakes' order,
        // straight into the frame's list; a pair's twin links are set once they have
        // their places (the finer twin is marked by TWIN_NEXT until then).
        let fade = |mut inst: Instance| {
            inst.density_scale *= self.fade_of(&inst);
            inst
        };
        let pair = |(first, second): (Instance, Option<Instance>)| {
            let mut first = first;
            if second.is_some() {
                first.twin = Some(TWIN_NEXT);
            }
            std::iter::once(first).chain(second)
        };
        let mut instances: Vec<Instance> = placed
            .par_iter()
            .with_min_len(1024)
            .flat_map_iter(|&(id, p, rel, pick, motion)| {
                let flake = self.flake(id);
                let rotation: Quat = self.fall.rotation(&flake.path, t);
                pair(self.make_instances((id, p), (rel, rotation, motion), pick, fade))
            })
            .collect();
        drop(placed);
        let first_object = self.flake_count;
        for &(j, rel, rotation, pick) in &placed_objects {
            let id = (first_object + j as u32, self.objects[j].prototype);
            let motion = self.object_motion(&self.objects[j].desc);
            instances.extend(pair(self.make_instances(
                id,
                (rel, rotation, motion),
                pick,
                |inst| inst,
            )));
        }
        let mut i = 0;
        while i < instances.len() {
            if instances[i].twin == Some(TWIN_NEXT) {
                instances[i].twin = Some(i as u32 + 1);
                instances[i + 1].twin = Some(i as u32);
                i += 2;
            } else {
                i += 1;
            }
        }
        let frame = self.assemble(index, instances, bvh);
        times.bvh += start.elapsed();
        frame
    }

    /// The instance (or, blended, the two twin instances, finer level first) of
    /// `(flake, prototype)` drawn as `pick` says, each passed through `finish` (the
    /// fade), then weighted; the caller links the twins.
    fn make_instances(
        &self,
        (flake, p): (u32, u32),
        (rel, rotation, motion): (Vec3, Quat, Motion),
        pick: LevelPick,
        finish: impl Fn(Instance) -> Instance,
    ) -> (Instance, Option<Instance>) {
        let first = finish(self.instance_moving(
            flake,
            p,
            (rel, rotation, motion),
            pick.level,
            pick.blow_up,
        ));
        let Some((level, w)) = pick.blend else {
            return (first, None);
        };
        let mut finer = first;
        finer.density_scale *= 1.0 - w;
        let mut coarser =
            finish(self.instance_moving(flake, p, (rel, rotation, motion), level, 1.0));
        coarser.density_scale *= w;
        (finer, Some(coarser))
    }

    /// Prototype `p`'s self-shadow table of its widened level `level` (its one-voxel
    /// level, the only one widened), built by the first caller.
    fn widened_table(&self, p: u32, level: u32) -> &crate::texture::blob::SelfLightTable {
        self.widened[p as usize].get_or_init(|| {
            let built = self.cache.level(p, level);
            let calibration = built.calibration.clone();
            crate::texture::blob::SelfLightTable::build(
                &built.texture,
                (1u64 << level) as f32,
                self.desc.shading.gamma,
                |d| calibration.as_ref().map_or(1.0, |c| c.factor(d)),
            )
        })
    }

    /// The level(s) and blow-up of prototype `p` at camera-relative `rel`, or `None`
    /// if it is outside `[near, far]` (which also keeps every bound finite, however
    /// far an object has moved) or outside the view. `forced` (`texture.level` or an
    /// object's `level`) replaces the level picked by footprint (see
    /// [`Scene::pick_levels`]). Levels are blended for the volume renderer only.
    fn visible_level(
        &self,
        p: u32,
        rel: Vec3,
        forced: Option<u32>,
        margin: f32,
    ) -> Option<LevelPick> {
        let cam = &self.desc.camera;
        let distance = rel.length();
        if !(distance >= cam.near && distance <= cam.far) {
            return None;
        }

        let frame = self.cache.frame(p);
        let volume = self.desc.render.renderer == Renderer::Volume;
        let pick = self.pick_levels(
            frame.fine_voxel() * 1e-3,
            frame.levels(),
            distance,
            forced,
            volume,
        );
        // The bound of a level's grid, halo included, around the flake's centre (the
        // larger of the two levels' when blended).
        let radius_m = |level: u32| {
            let core = frame.level_resolution(level) as f32;
            let halo_scale = (core + 2.0 * frame.halo(level) as f32) / core;
            frame.half_extent * 1e-3 * 3f32.sqrt() * pick.blow_up * halo_scale
        };
        let mut radius = radius_m(pick.level);
        if let Some((level, _)) = pick.blend {
            radius = radius.max(radius_m(level));
        }
        self.camera
            .sees_sphere(rel, radius + margin)
            .then_some(pick)
    }

    /// The shutter's length in seconds: `camera.shutter / fps`.
    pub fn shutter_seconds(&self) -> f64 {
        self.desc.camera.shutter as f64 / self.desc.output.fps as f64
    }

    /// Flake `path`'s motion over the shutter about time `t`, from its closed-form
    /// path (unwrapped, so a flake that wraps around the region moves as it falls);
    /// none without a shutter.
    pub fn flake_motion(&self, path: &FallPath, t: f64) -> Motion {
        let h = 0.5 * self.shutter_seconds();
        if h.is_nan() || h <= 0.0 {
            return Motion::default();
        }
        let open = self.fall.position_unwrapped(path, t - h);
        let close = self.fall.position_unwrapped(path, t + h);
        let mid = self.fall.position_unwrapped(path, t);
        // Anywhere in the shutter, not only at its middle: the path stays within
        // a T^2 / 8 of the chord, a the acceleration's bound, T the shutter.
        let bend = (mid - 0.5 * (open + close))
            .length()
            .max(self.fall.acceleration_bound() * (2.0 * h) * (2.0 * h) / 8.0);
        Motion::checked((close - open).as_vec3(), bend as f32)
    }

    /// Instance `inst`'s pose at `shift` of frame `index`'s shutter, exactly from its
    /// closed-form path (the fall path's position and tumble, or a placed object's
    /// velocity and spin): camera-relative world to flake space (mm), and the unit
    /// direction toward the light in flake space. The frame's own pose at shift 0
    /// or for a flake that does not move. What the geometry renderer traces.
    pub fn pose_at(&self, inst: &Instance, index: u32, shift: f32) -> (Affine3A, Vec3) {
        if shift == 0.0 || inst.sweep == Vec3::ZERO && !self.spins(inst) {
            return (inst.flake_from_world(), inst.to_light);
        }
        let t = self.time(index);
        let ts = t + shift as f64 * self.shutter_seconds();
        let (rel, rotation) = match inst.flake.checked_sub(self.flake_count) {
            Some(j) => self.object_pose(&self.objects[j as usize].desc, ts),
            None => {
                let path = self.flake(inst.flake).path;
                let moved = self.fall.position_unwrapped(&path, ts)
                    - self.fall.position_unwrapped(&path, t);
                (
                    self.relative_position(&path, t) + moved.as_vec3(),
                    self.fall.rotation(&path, ts),
                )
            }
        };
        let flake_from_world =
            Affine3A::from_scale_rotation_translation(Vec3::splat(1e-3), rotation, rel).inverse();
        (flake_from_world, rotation.inverse() * self.to_light)
    }

    /// A placed object's motion over the shutter: its velocity times the shutter,
    /// and whether it spins (the geometry renderer turns it sample by sample).
    pub fn object_motion(&self, o: &ObjectDesc) -> Motion {
        let s = self.shutter_seconds();
        if s.is_nan() || s <= 0.0 {
            return Motion::default();
        }
        let mut motion = Motion::checked((o.velocity.as_dvec3() * s).as_vec3(), 0.0);
        motion.turns = o.spin_deg_per_s != Vec3::ZERO;
        motion
    }

    /// Whether instance `inst` is a placed object that spins.
    fn spins(&self, inst: &Instance) -> bool {
        inst.flake
            .checked_sub(self.flake_count)
            .is_some_and(|j| self.objects[j as usize].desc.spin_deg_per_s != Vec3::ZERO)
    }

    /// How much farther than its still bound a flake at camera-relative `rel` moving
    /// by `motion` may reach over the shutter and the lens: a sampled flake half its
    /// sweep, its bend and the lens's blur radius at its depth; a widened blob drawn
    /// as a streak and a disc (its hat's support is about 2.6 times its spread) up
    /// to twice its sweep and 3.5 times that radius.
    fn blur_margin(&self, rel: Vec3, motion: Motion) -> f32 {
        BLUR_REACH * (motion.sweep.length() + self.camera.blur_radius_at(rel)) + motion.bend
    }

    /// Camera-relative position and orientation of a placed object at time `t`:
    /// `position + velocity t`, and the spin (rotation vector `spin_deg_per_s t`, in
    /// world axes) after the initial rotations about x, then y, then z.
    pub fn object_pose(&self, o: &ObjectDesc, t: f64) -> (Vec3, Quat) {
        let p = o.position.as_dvec3() + o.velocity.as_dvec3() * t;
        let rel = (p - self.desc.camera.position.as_dvec3()).as_vec3();
        let r = o.rotation_deg * (std::f32::consts::PI / 180.0);
        let initial = Quat::from_euler(glam::EulerRot::ZYX, r.z, r.y, r.x);
        // The spin angle is reduced in f64 before it meets f32.
        let rate = o.spin_deg_per_s.as_dvec3();
        let speed = rate.length();
        let spin = if speed > 0.0 {
            let angle = (speed * t).to_radians().rem_euclid(std::f64::consts::TAU);
            Quat::from_axis_angle((rate / speed).as_vec3(), angle as f32)
        } else {
            Quat::IDENTITY
        };
        (rel, (spin * initial).normalize())
    }

    /// Density factor that fades flakes in and out at the ends of the simulated
    /// distance range, so none pops in or out at `near` or `far`: a smoothstep over
    /// `[near, 1.5 near]` and over the last 10 % before `far`
    /// ([`crate::medium::range_fade`]); with a far medium, times the flakes' share
    /// across its band ([`crate::medium::FarMedium::flake_weight`]).
    pub fn fade(&self, distance: f32) -> f32 {
        let (near, far) = (self.desc.camera.near, self.desc.camera.far);
        let fade = crate::medium::range_fade(near, far, distance);
        match &self.medium {
            Some(m) => fade * m.flake_weight(distance),
            None => fade,
        }
    }

    /// An instance of prototype `p` at camera-relative `rel` with `rotation`
    /// (flake to world), drawn at `level`, blown up by `k`.
    pub fn instance(
        &self,
        flake: u32,
        p: u32,
        rel: Vec3,
        rotation: Quat,
        level: u32,
        k: f32,
    ) -> Instance {
        self.instance_moving(flake, p, (rel, rotation, Motion::default()), level, k)
    }

    /// How the volume renderer draws the blur of a flake of prototype `p` at
    /// camera-relative `rel` moving by `motion`, widened `k` times (docs/method.md
    /// §18), and its blur over its size: the blur is the larger of its streak (its
    /// sweep across the view) and its circle of confusion, the size its true
    /// diameter, at least a pixel, both in pixels. Widened flakes are drawn in
    /// closed form (with `render.blur_analytic`); a marched flake is sampled when
    /// its blur is more than half a pixel and more than `render.blur_threshold` of
    /// its size.
    pub fn blur_kind(&self, p: u32, rel: Vec3, motion: Motion, k: f32) -> (BlurKind, f32) {
        if motion.is_still() && self.camera.lens_radius <= 0.0 {
            return (BlurKind::Still, 0.0);
        }
        let distance = rel.length().max(1e-9);
        let footprint = self.camera.footprint(distance);
        let view = rel / distance;
        let across = motion.sweep - view * motion.sweep.dot(view);
        let streak_px = across.length() / footprint;
        let coc_px = self.camera.coc_px(rel.dot(self.camera.forward).max(1e-9));
        let blur_px = streak_px.max(coc_px);
        let render = &self.desc.render;
        let size_px = 2.0 * self.cache.frame(p).half_extent * 1e-3 / footprint;
        let ratio = blur_px / size_px.max(1.0);
        if self.desc.render.renderer == Renderer::Geometry {
            return (BlurKind::Sampled, ratio);
        }
        if k > 1.0 && render.blur_analytic {
            return (BlurKind::Analytic, ratio);
        }
        if blur_px > 0.5 && blur_px > render.blur_threshold * size_px {
            (BlurKind::Sampled, ratio)
        } else {
            (BlurKind::Still, ratio)
        }
    }

    /// [`Scene::instance`] moving by `motion` over the shutter: drawn as
    /// [`Scene::blur_kind`] says (a widened blob stretched and widened in closed
    /// form, or its sweep kept for sampling, its bound covering the whole shutter and
    /// the lens's reach).
    pub fn instance_moving(
        &self,
        flake: u32,
        p: u32,
        (rel, rotation, motion): (Vec3, Quat, Motion),
        level: u32,
        k: f32,
    ) -> Instance {
        let (kind, blur) = self.blur_kind(p, rel, motion, k);
        let frame = self.cache.frame(p);
        let built =
            (self.desc.render.renderer == Renderer::Volume).then(|| self.cache.level(p, level));
        let texture = built.as_ref().map(|l| l.texture.clone());
        let core = frame.level_resolution(level);
        let n = core + 2 * frame.halo(level);
        // A widened flake's blur in closed form (docs/method.md §18): its blob
        // widened so that its spread matches the still blob's convolved with the
        // circle of confusion (second moments: a hat of width w spreads w^2 / 6 per
        // axis, a disc of diameter C, C^2 / 16), then stretched along its sweep M by
        // L = sqrt(1 + M^2 / (2 w^2)) (a segment spreads M^2 / 12), no farther than
        // a third of its distance, as the widening itself.
        let (k, stretch) = if kind == BlurKind::Analytic {
            let w = 2.0 * frame.half_extent * 1e-3 * k / core as f32;
            let coc = 2.0 * self.camera.blur_radius_at(rel);
            let widest = (rel.length() / (3.0 * 2.6 * w)).max(1.0);
            let grow = ((w * w + 0.375 * coc * coc).sqrt() / w).clamp(1.0, widest);
            let w = w * grow;
            let m = motion.sweep.length();
            // The cap is on the grown blob: together no farther than `widest`.
            let l = (1.0 + m * m / (2.0 * w * w))
                .sqrt()
                .clamp(1.0, (widest / grow).max(1.0));
            (k * grow, (l > 1.0).then(|| (motion.sweep / m, l)))
        } else {
            (k, None)
        };
        // Voxel edge in metres; the grid [0, n]^3 is centred on the flake.
        let voxel_m = 2.0 * frame.half_extent * 1e-3 * k / core as f32;
        let half_m = 0.5 * voxel_m * n as f32;
        // world = rel + S R (voxel_m (g - n/2)), S the stretch along the sweep (the
        // identity unless drawn as a streak).
        let s_matrix = stretch.map_or(Mat3::IDENTITY, |(axis, l)| {
            Mat3::IDENTITY
                + Mat3::from_cols(axis * axis.x, axis * axis.y, axis * axis.z) * (l - 1.0)
        });
        let r = s_matrix * Mat3::from_quat(rotation);
        let world_from_grid = if stretch.is_some() {
            let linear = r * voxel_m;
            Affine3A::from_mat3_translation(linear, rel - linear * Vec3::splat(0.5 * n as f32))
        } else {
            Affine3A::from_scale_rotation_translation(
                Vec3::splat(voxel_m),
                rotation,
                rel - rotation * Vec3::splat(half_m),
            )
        };
        let abs = Mat3::from_cols(r.x_axis.abs(), r.y_axis.abs(), r.z_axis.abs());
        let mut ext = abs * Vec3::splat(half_m);
        // Drawn moving (sampled here, or traced at each sample's time by the
        // geometry renderer, which also turns it): the bound covers the whole
        // shutter, and for a sampled flake the lens's reach at its depth, so that the
        // pixel's own ray finds every flake its lens rays may meet.
        let (sweep, bounds) = if kind == BlurKind::Sampled {
            // The geometry renderer turns flakes and spinning objects over the
            // shutter: a bound for every orientation.
            if self.desc.render.renderer == Renderer::Geometry {
                ext = Vec3::splat(half_m * 3f32.sqrt());
            }
            // The lens's reach over the whole depth the flake spans in the shutter
            // (R |z - f| / f grows by R / f per metre of depth).
            let depth_span = ext.length() + 0.5 * motion.sweep.length();
            let lens = self.camera.blur_radius_at(rel)
                + self.camera.lens_radius * depth_span / self.camera.focus;
            let reach = ext + Vec3::splat(motion.bend + lens);
            let half = 0.5 * motion.sweep;
            let a = Bounds::new(rel - half - reach, rel - half + reach);
            let b = Bounds::new(rel + half - reach, rel + half + reach);
            (
                motion.sweep,
                Bounds::new(a.min.min(b.min), a.max.max(b.max)),
            )
        } else {
            (Vec3::ZERO, Bounds::new(rel - ext, rel + ext))
        };
        // A widened flake's density factor, from the optical depths its level shows
        // along the view: the direction from the camera to its centre, in grid space.
        // A calibrated coarse level's factor along the same view (docs/method.md §10),
        // applied before the widening so that the widened blob absorbs what the
        // calibrated level does.
        let view = (rotation.inverse() * rel).normalize_or_zero();
        let to_light = rotation.inverse() * self.to_light;
        let (calibration, light_calibration, ambient_calibration) = built
            .as_ref()
            .and_then(|l| l.calibration.as_ref())
            .map_or((1.0, 1.0, 1.0), |c| {
                (
                    c.factor(view),
                    c.light_factor(-view, to_light),
                    c.ambient_factor(-view),
                )
            });
        let fine_per_voxel = (1u64 << level) as f32;
        let gamma = self.desc.shading.gamma;
        // The stretch multiplies the area the blob shows the eye by `L |S^-1 v|` (v
        // the unit view): L across the view, 1 along it. The widening keeps the light
        // over `k^2` times the area; with the stretch, over `(k area)^2`.
        let area = stretch.map_or(1.0, |(axis, l)| {
            let v = rel.normalize_or_zero();
            let inv_v = v + axis * (axis.dot(v) * (1.0 / l - 1.0));
            (l * inv_v.length()).max(1.0).sqrt()
        });
        // A widened flake fading out (at `far`, or in a far medium's band) keeps its
        // share `b` of its light: the widening keeps `b` of it over its area, as over
        // `1 / b` times the area. A density factor would keep more of an opaque
        // flake's light than its share (the geometry reference draws it present for
        // `b` of the samples), and the medium fades in by the share.
        let area = area / self.light_share(flake, rel.length()).max(1e-12).sqrt();
        let (widening, self_light) = match &texture {
            Some(t) if k > 1.0 && crate::texture::blob::is_blob(t) => {
                // The one-voxel level in closed form (texture::blob): its value along
                // the view scales the hat's absorption, tabulated once for every
                // prototype, and the prototype's table gives the self-shadow.
                let mut weights = Vec::new();
                let v = crate::texture::blob::value_along(t, view, &mut weights);
                let a = gamma * v * calibration * fine_per_voxel;
                let table = self.widened_table(p, level);
                (
                    crate::texture::blob::widening_table().scale(view, a, k * area),
                    table.get(view, to_light),
                )
            }
            Some(t) if k > 1.0 => {
                let mut depths = depths_along(t, fine_per_voxel, view, &mut Vec::new());
                depths.iter_mut().for_each(|d| *d *= calibration);
                (widening_scale(&depths, gamma, k * area), 1.0)
            }
            _ => (1.0, 1.0),
        };
        let sky = built.and_then(|l| l.sky);
        let grid_from_world = if texture.is_some() {
            world_from_grid.inverse()
        } else {
            Affine3A::from_scale_rotation_translation(Vec3::splat(1e-3), rotation, rel).inverse()
        };
        Instance {
            flake,
            prototype: p,
            level,
            texture,
            grid_from_world,
            n,
            fine_per_voxel,
            density_scale: calibration * widening,
            widening,
            blow_up: k,
            shadow: std::sync::OnceLock::new(),
            self_light,
            to_light,
            light_calibration,
            ambient_calibration,
            light_weights: std::sync::OnceLock::new(),
            sky,
            distance: rel.length(),
            bounds,
            twin: None,
            sweep,
            blur: if kind == BlurKind::Sampled { blur } else { 0.0 },
        }
    }
}

/// Flake `id` of a scene: its prototype (one of the first `snow_prototypes`) and its
/// fall path, from the seed and the id alone.
fn make_flake(
    seed: u64,
    snow_prototypes: u32,
    prototypes: &[Prototype],
    fall: &FallModel,
    id: u32,
) -> Flake {
    let prototype = flake_prototype(seed, snow_prototypes, id);
    let proto = &prototypes[prototype as usize];
    let speed = terminal_velocity(proto.kind, proto.size_mm);
    Flake {
        prototype,
        path: fall.path(id, speed),
    }
}

/// While a frame's instances are made: "my twin is the next instance".
const TWIN_NEXT: u32 = u32::MAX;

/// The prototype of flake `id` (one of the first `snow_prototypes`).
fn flake_prototype(seed: u64, snow_prototypes: u32, id: u32) -> u32 {
    rng(seed, Stream::Fall, &[id as u64, 0xF1A]).random_range(0..snow_prototypes)
}

/// A prototype from an OBJ file: its triangles scaled so the largest dimension of
/// their bounding box is `size_mm`, centred on it, and checked.
pub fn mesh_prototype(path: &std::path::Path, size_mm: f32) -> Result<Prototype> {
    let model = crate::flake::obj::load_obj(path)?;
    mesh_prototype_from_model(model, path, size_mm)
}

/// [`mesh_prototype`] for a model already read (`path` names it in messages), so a
/// test or fuzz target can build a prototype from OBJ text without a file.
pub fn mesh_prototype_from_model(
    model: crate::flake::obj::ObjModel,
    path: &std::path::Path,
    size_mm: f32,
) -> Result<Prototype> {
    let materials = crate::flake::Materials {
        list: model
            .materials
            .iter()
            .map(|m| crate::flake::Material {
                front: m.front,
                back: m.back,
                specular: m.specular,
                phong_exponent: m.phong_exponent,
            })
            .chain(std::iter::once(crate::flake::Material::SNOW))
            .collect(),
        // Triangles without a material are snow (the last entry).
        of_polygon: model
            .material
            .iter()
            .map(|m| m.unwrap_or(model.materials.len() as u32))
            .collect(),
    };
    let mut mesh = model.mesh;
    let bounds = Bounds::from_points(mesh.polygons.iter().flat_map(|p| p.verts.iter().copied()));
    let extent = bounds.size().max_element();
    if !(extent > 0.0 && extent.is_finite()) {
        return Err(
            Error::input("the mesh has no extent (all its vertices coincide)").in_file(path),
        );
    }
    let scale = size_mm / extent;
    let center = bounds.center();
    for p in &mut mesh.polygons {
        for v in &mut p.verts {
            *v = (*v - center) * scale;
        }
    }
    crate::flake::validate_mesh(&mesh)
        .map_err(|m| Error::input(format!("{m} after scaling to {size_mm} mm")).in_file(path))?;
    Ok(Prototype {
        kind: CrystalKind::Mesh,
        size_mm: 2.0 * mesh.radius(),
        mesh,
        materials,
    })
}

/// For the isotropic method, refuses a resolution whose dense finest levels of every
/// prototype (snow and placed meshes), should all be needed, would exceed
/// the texture memory budget (`texture.memory_budget`).
pub fn check_dense_memory(desc: &SceneDesc) -> Result<()> {
    let n = desc.texture.resolution as f64;
    let finest = n.powi(3) * crate::texture::isotropic::BYTES_PER_VOXEL as f64;
    let meshes = desc
        .objects
        .iter()
        .filter(|o| !matches!(o.shape, ObjectShape::Flake { .. }))
        .count();
    let worst = finest * (desc.snow.prototypes as usize + meshes) as f64;
    let budget = desc.texture.memory_budget;
    if desc.texture.method == Method::Isotropic && worst > budget as f64 {
        return Err(Error::key(
        "texture.resolution",
        format!(
            "{}^3 voxels for each of {} prototypes need up to {} at the finest level; allowed: at most the texture memory budget, {} (texture.memory_budget_mib or --memory-budget; or lower texture.resolution or snow.prototypes)",
            desc.texture.resolution,
            desc.snow.prototypes as usize + meshes,
            human_bytes(worst),
            budget_text(budget)
        ),
        ));
    }
    Ok(())
}

/// For the anisotropic methods (`texture.method`), refuses textures whose levels
/// could together exceed the texture memory budget (`texture.memory_budget`) (see `sparse_bytes_bound`), before
/// any is built. The isotropic method is checked from the resolution alone, by
/// [`Scene::new`].
pub fn check_sparse_memory(texture: &TextureDesc, prototypes: &[Prototype]) -> Result<()> {
    if texture.method == Method::Isotropic {
        return Ok(());
    }
    let worst: u64 = prototypes
        .par_iter()
        .map(|p| sparse_bytes_bound(p, texture))
        .sum();
    if worst <= texture.memory_budget {
        return Ok(());
    }
    let key = if texture.method == Method::Basic {
        "texture.orientations"
    } else {
        "texture.resolution"
    };
    Err(Error::key(
        key,
        format!(
            "every level of the {} prototypes' {} textures could need up to {}; allowed: at most the texture memory budget, {} (texture.memory_budget_mib or --memory-budget; or lower texture.resolution, texture.orientations or snow.prototypes)",
            prototypes.len(),
            crate::config::method_name(texture.method),
            human_bytes(worst as f64),
            budget_text(texture.memory_budget)
        ),
    ))
}

/// An upper bound on the bytes of every level of prototype `p`'s anisotropic texture,
/// from its finest level's cut alone: a coarser level has no more occupied voxels and
/// no more sub-polygons than the finest (each holds at least one of the finest's), and
/// no more voxels than its grid. The cut is counted, not stored: one bit per finest
/// voxel and the pieces of one polygon at a time.
fn sparse_bytes_bound(p: &Prototype, texture: &TextureDesc) -> u64 {
    let frame = GridFrame::for_mesh(&p.mesh, texture.resolution);
    let n0 = frame.resolution;
    let mut seen = vec![0u64; (n0 as usize).pow(3).div_ceil(64)];
    let (mut pieces, mut occupied) = (0u64, 0u64);
    crate::texture::cut_polygons(&p.mesh, frame, n0, |_, cut| {
        pieces += cut.len() as u64;
        for piece in cut.iter() {
            let [x, y, z] = piece.voxel;
            let v = (x + n0 * (y + n0 * z)) as usize;
            if seen[v / 64] & (1 << (v % 64)) == 0 {
                seen[v / 64] |= 1 << (v % 64);
                occupied += 1;
            }
        }
    });
    // Every level stores the prototype's side table: 20 bytes a side (two per
    // material) and 8 per material.
    let materials = p.materials.list.len().max(1) as u64;
    let sides = materials * (2 * 20 + 8);
    (0..frame.levels())
        .map(|level| {
            let n = (frame.level_resolution(level) + 2 * frame.halo(level)) as u64;
            let voxels = occupied.min(n * n * n);
            // Index: top grid, a 256-byte brick per voxel at worst, occupancy bits.
            let index = n * n * n / 8 + voxels * 256 + (n / 4 + 1).pow(3) * 4;
            let data = match texture.method {
                Method::Basic => {
                    voxels * (4 * texture.orientations_at(level) as u64 + 4) + pieces * 2 * 28
                }
                _ => voxels * 20 + pieces * 24 + sides,
            };
            index + data
        })
        .sum()
}

impl Instance {
    /// The direct light's intensity at a sample of this instance at grid point `g`
    /// (times `light_in`, the transmittance toward it) and the ambient light's, each
    /// with the level's calibration; the ambient one seen from the side facing the
    /// eye (docs/method.md §12).
    pub fn light_terms(
        &self,
        scene: &Scene,
        texture: &Texture,
        g: Vec3,
        to_eye: Vec3,
        light_in: f32,
    ) -> (f32, f32) {
        let light = &scene.desc.light;
        let lit = light.intensity * light_in * self.light_calibration;
        let ambient = match &self.sky {
            Some(sky) => light.ambient * sky.visibility(g, texture.normal(g, to_eye)),
            None => light.ambient,
        } * self.ambient_calibration;
        (lit, ambient)
    }

    /// What this widened instance sends per unit density, as its splat finds it at
    /// its centre (`integrator::volume`), without the other flakes' shadow: the
    /// direct light's part (through the flake itself) and the ambient part; `None`
    /// where its centre holds no density. The far medium's light ([`crate::medium`]).
    pub fn blob_light(&self, scene: &Scene) -> Option<(Vec3, Vec3)> {
        let texture = self.texture.as_ref()?;
        let shading = &scene.desc.shading;
        let origin: Vec3 = self.grid_from_world.translation.into();
        let centre = Vec3::splat(0.5 * self.n as f32);
        let to_eye = (origin - centre).normalize_or_zero();
        let mut weights = Vec::new();
        texture.facing(to_eye, &mut weights);
        let sample = texture.lookup(centre, to_eye, &weights, self.to_light, shading);
        let rho = sample.density() * self.density_scale;
        if rho.is_nan() || rho <= 0.0 {
            return None;
        }
        let (lit, ambient) = self.light_terms(scene, texture, centre, to_eye, self.self_light);
        let part = |lit: f32, ambient: f32| {
            texture.shade(&sample, self.to_light, to_eye, lit, ambient, shading)
                * shading.albedo
                * self.density_scale
                / rho
        };
        Some((part(lit, 0.0), part(0.0, ambient)))
    }

    /// Calls `f` with the texture's [`Texture::facing`] weights toward the light: kept
    /// with the instance for the frame, except for widened sub-pixel flakes (there can
    /// be millions of them, each met by a ray or two), whose weights are made in a
    /// per-thread buffer each time.
    pub fn with_light_facing<R>(&self, f: impl FnOnce(&[(u32, f32)]) -> R) -> R {
        let Some(texture) = &self.texture else {
            return f(&[]);
        };
        if self.blow_up > 1.0 {
            thread_local! {
                static WEIGHTS: std::cell::RefCell<Vec<(u32, f32)>> =
                    const { std::cell::RefCell::new(Vec::new()) };
            }
            return WEIGHTS.with(|w| {
                let mut w = w.borrow_mut();
                texture.facing(self.to_light, &mut w);
                f(&w)
            });
        }
        f(self.light_weights.get_or_init(|| {
            let mut w = Vec::new();
            texture.facing(self.to_light, &mut w);
            w
        }))
    }

    /// The ray in this instance's grid space and the parameter interval inside the
    /// grid cube, clipped to `[0, t_max]`. Parameters are the world ray's.
    /// Whether the volume renderer splats this instance (with `render.splat`): a
    /// widened flake at its one-voxel level, not blended, whose blur is not sampled.
    pub fn splatted(&self) -> bool {
        self.widened_blob() && self.blur == 0.0
    }

    /// Whether this instance is a widened flake at its one-voxel level (the hat of
    /// [`crate::texture::blob`]), not blended: splatted, or with its blur sampled,
    /// crossed in closed form by each sample.
    pub fn widened_blob(&self) -> bool {
        self.blow_up > 1.0
            && self.twin.is_none()
            && self
                .texture
                .as_ref()
                .is_some_and(|t| crate::texture::blob::is_blob(t))
    }

    /// Camera-relative world (m) to flake space (mm), at the flake's true size (no
    /// blow-up): what the geometry renderer traces the prototype's triangles in. An
    /// instance of the geometry renderer (no texture) holds it as its
    /// `grid_from_world`; one of the volume renderer has a grid instead, and asking
    /// it for this is a bug.
    pub fn flake_from_world(&self) -> Affine3A {
        debug_assert!(
            self.texture.is_none(),
            "a volume instance has no flake transform"
        );
        self.grid_from_world
    }

    pub fn enter(&self, ray: &Ray, t_max: f32) -> Option<(Ray, f32, f32)> {
        self.enter_at(ray, t_max, 0.0)
    }

    /// [`Instance::enter`] for a camera sample at `shift` of the shutter (the
    /// flake moved by `shift * sweep`).
    pub fn enter_at(&self, ray: &Ray, t_max: f32, shift: f32) -> Option<(Ray, f32, f32)> {
        let origin = if shift != 0.0 && self.sweep != Vec3::ZERO {
            ray.origin - self.sweep * shift
        } else {
            ray.origin
        };
        let o = self.grid_from_world.transform_point3(origin);
        let d = self.grid_from_world.transform_vector3(ray.dir);
        let g = Ray::new(o, d);
        let cube = Bounds::new(Vec3::ZERO, Vec3::splat(self.n as f32));
        cube.intersect(&g, 0.0, t_max).map(|(a, b)| (g, a, b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_level_never_gets_finer_as_the_distance_grows() {
        for bias in [-3.0, 0.0, 0.4, 2.5] {
            let text = format!("[texture]\nlod_bias = {bias}\n[snow]\ndensity = 0");
            let desc = crate::config::parse(&text, Path::new("t.toml")).expect("valid");
            let scene = Scene::new(&desc).expect("scene");
            let mut last = (0, 1.0);
            for i in 0..400 {
                let d = 1e-3 * 1.05f32.powi(i);
                let (level, k) = scene.pick_level(1e-4, 7, d);
                assert!(
                    level >= last.0,
                    "bias {bias}, d {d}: {level} after {}",
                    last.0
                );
                assert!(k >= last.1 && k >= 1.0, "blow-up grows with distance");
                assert!(level <= 6);
                last = (level, k);
            }
            assert_eq!(last.0, 6, "far away: the one-voxel level");
        }
    }

    #[test]
    fn a_count_fixes_the_number_of_flakes() {
        let desc = crate::config::parse("[snow]\ncount = 123", Path::new("t.toml")).expect("valid");
        assert_eq!(Scene::new(&desc).expect("scene").flake_count(), 123);
        let desc = crate::config::parse("[snow]\ndensity = 2", Path::new("t.toml")).expect("valid");
        let scene = Scene::new(&desc).expect("scene");
        let expected = 2.0 * scene.fall.region().volume();
        assert!((scene.flake_count() as f32 - expected).abs() <= 1.0);
    }

    /// The cells spare flakes but never one in view: at early and late times, with
    /// wind, gusts, sway and widened far flakes, every flake that the exact test
    /// places is a candidate, and the candidates are well under all flakes.
    #[test]
    fn the_cells_count_each_prototypes_flakes() {
        let desc = crate::config::parse(
            "[snow]\ndensity = 400\nprototypes = 5\n",
            Path::new("t.toml"),
        )
        .expect("valid");
        let scene = Scene::new(&desc).expect("scene");
        let mut counted = vec![0u64; 5];
        for id in 0..scene.flake_count {
            counted[flake_prototype(desc.seed, 5, id) as usize] += 1;
        }
        assert_eq!(scene.cells.prototype_counts(), Some(counted));
    }

    #[test]
    fn the_cells_keep_every_flake_in_view() {
        for (extra, spares) in [
            ("", true),
            ("[fall]\nwind = [2.5, 0.3, -1.0]\ngust = 0.8\ngust_period = 2\nsway = 0.05", true),
            // Gusts so strong that a flake may be metres off the shared path: every
            // cell is a candidate.
            ("[fall]\nwind = [2.5, 0.3, -1.0]\ngust = 3\ngust_period = 2\nsway = 0.3", false),
            ("[camera]\nposition = [0, 1, 0]\ntarget = [1, 0.2, 0.3]\nfov_deg = 70\nfar = 30\n[output]\nwidth = 64\nheight = 20\n[snow]\ndensity = 3\n[fall]\ngust = 1", true),
        ] {
            let text = format!("[snow]\ndensity = 400\nsize_mm = [2, 9]\n{extra}");
            let text = if extra.contains("[snow]") {
                extra.to_string()
            } else {
                text
            };
            let desc = crate::config::parse(&text, Path::new("t.toml")).expect("valid");
            let scene = Scene::new(&desc).expect("scene");
            let n = scene.flake_count() as u32;
            for t in [0.0, 0.7, 13.3, 977.1, 1.0e6] {
                let candidates = scene.candidates(t);
                assert!(candidates.windows(2).all(|w| w[0] < w[1]));
                let seen: Vec<u32> = (0..n)
                    .filter(|&id| {
                        let f = scene.flake(id);
                        let rel = scene.relative_position(&f.path, t);
                        // As a frame places them: none past a far medium's band.
                        rel.length() < scene.explicit_far()
                            && scene.visible_level(f.prototype, rel, None, 0.0).is_some()
                    })
                    .collect();
                let missing = seen
                    .iter()
                    .filter(|id| candidates.binary_search(id).is_err())
                    .count();
                assert_eq!(missing, 0, "{extra:?} t {t}: {missing} of {} flakes in view missed", seen.len());
                eprintln!(
                    "{extra:?} t {t}: {} in view, {} candidates, {n} simulated",
                    seen.len(),
                    candidates.len()
                );
                assert!(
                    !spares || candidates.len() < n as usize * 3 / 4,
                    "{extra:?} t {t}: {} candidates of {n} ({} in view)",
                    candidates.len(),
                    seen.len()
                );
            }
        }
    }

    #[test]
    fn flakes_fade_in_and_out_at_the_ends_of_the_range_without_jumps() {
        let desc = crate::config::parse("[camera]\nnear = 0.1\nfar = 5", Path::new("t.toml"))
            .expect("valid");
        let scene = Scene::new(&desc).expect("scene");
        assert_eq!(scene.fade(0.1), 0.0);
        assert_eq!(scene.fade(5.0), 0.0);
        assert_eq!(scene.fade(1.0), 1.0);
        let mut prev = 0.0;
        for i in 0..=10_000 {
            let f = scene.fade(0.1 + 4.9 * i as f32 / 10_000.0);
            assert!((0.0..=1.0).contains(&f) && (f - prev).abs() < 0.02);
            prev = f;
        }
    }
}
