//! Integrators: what a camera ray returns. One enum, one module per variant
//! (a closed set of variants: docs/architecture.md): `volume` (the 3D-texture march) and `geometry` (the
//! triangle reference, `[render] renderer = "geometry"`).

pub mod geometry;
pub mod volume;

use glam::Vec3;

use crate::config::{Renderer, SceneDesc, ViewMode};
use crate::math::Ray;
use crate::scene::{Frame, Scene};

/// Per-thread buffers of every integrator, reused across rays.
#[derive(Default)]
pub struct Scratch {
    pub volume: volume::Scratch,
    pub geometry: geometry::Scratch,
}

/// Which camera sample a ray is: the key of its pixel (from the seed, the frame and
/// the pixel), its index among the pixel's samples and its time in the shutter
/// (`crate::blur`). The geometry renderer draws faded flakes stratified over a
/// pixel's samples by it, and every moving flake where it is at that time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelSample {
    pub key: u64,
    pub index: u32,
    /// The fraction of the open shutter from the frame's time, in `[-0.5, 0.5)`.
    pub shift: f32,
}

impl PixelSample {
    /// Sample `index` of pixel `(x, y)` of frame `frame`.
    pub fn new(seed: u64, frame: u32, (x, y): (u32, u32), index: u32) -> PixelSample {
        PixelSample {
            key: crate::math::mix_seed(&[seed, 0x5A4D_504C, frame as u64, x as u64, y as u64]),
            index,
            shift: 0.0,
        }
    }
}

/// How a frame's pixels are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrator {
    /// Equations (16) and (17): the 3D-texture volume march.
    Volume,
    /// The same march, each flake coloured by its level of detail (over black).
    Level,
    /// The flakes' triangles ray-traced, `spp` stratified samples per pixel averaged
    /// (box filter); `level` colours each hit by its flake's level (over black).
    Geometry { spp: u32, level: bool },
}

impl Integrator {
    pub fn for_scene(desc: &SceneDesc) -> Integrator {
        match (desc.render.renderer, desc.output.view) {
            (Renderer::Volume, ViewMode::Shaded) => Integrator::Volume,
            (Renderer::Volume, ViewMode::Level) => Integrator::Level,
            (Renderer::Geometry, view) => Integrator::Geometry {
                spp: desc.render.spp,
                level: view == ViewMode::Level,
            },
        }
    }

    /// Samples taken per pixel.
    pub fn samples_per_pixel(&self) -> u32 {
        match self {
            Integrator::Geometry { spp, .. } => *spp,
            _ => 1,
        }
    }

    /// Linear radiance along `ray` (camera-relative, unit direction): its
    /// [`RaySample`] composited over the sky.
    /// A faded flake is drawn as for the first sample of a pixel of key 0.
    pub fn radiance(&self, scene: &Scene, frame: &Frame, ray: &Ray, scratch: &mut Scratch) -> Vec3 {
        let at = PixelSample {
            key: 0,
            index: 0,
            shift: 0.0,
        };
        self.sample(scene, frame, (ray, None), at, false, scratch)
            .composite()
    }

    /// What `ray`, camera sample `at`, brings back, the flakes apart from the sky
    /// behind them; `track` finds [`RaySample::level`] (else -1 for the volume march,
    /// which must then keep no per-flake opacity). `pinhole`: the direction of the
    /// pixel's ray through the lens centre, along which the volume renderer crosses
    /// its splats and meets every flake it draws still (`None`: `ray`'s own if it
    /// starts at the camera).
    pub fn sample(
        &self,
        scene: &Scene,
        frame: &Frame,
        (ray, pinhole): (&Ray, Option<Vec3>),
        at: PixelSample,
        track: bool,
        scratch: &mut Scratch,
    ) -> RaySample {
        match self {
            Integrator::Volume | Integrator::Level => {
                let emit = if *self == Integrator::Level {
                    volume::Emit::Level
                } else {
                    volume::Emit::Shaded
                };
                let splat_dir = pinhole.or((ray.origin == Vec3::ZERO).then_some(ray.dir));
                volume::sample_at(
                    scene,
                    frame,
                    ray,
                    (splat_dir, at.shift),
                    emit,
                    track,
                    &mut scratch.volume,
                )
            }
            Integrator::Geometry { level, .. } => {
                geometry::sample(scene, frame, ray, at, *level, &mut scratch.geometry)
            }
        }
    }
}

/// What a camera ray brings back, the flakes kept apart from what lies behind them
/// so a frame can be composited over its sky or left transparent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RaySample {
    /// The light the flakes send toward the eye (already weighted by their coverage:
    /// premultiplied).
    pub light: Vec3,
    /// The transmittance through every flake along the ray: 1 minus their coverage.
    pub transmittance: f32,
    /// What lies behind the flakes: the sky (black in the level view).
    pub background: Vec3,
    /// Camera distance (metres along the unit ray) where the accumulated opacity
    /// first reaches 0.5; +inf if it never does.
    pub depth: f32,
    /// The level of detail of the flake that adds the most opacity, -1 if none.
    pub level: i32,
}

impl RaySample {
    /// The radiance seen: the flakes' light over the background.
    pub fn composite(&self) -> Vec3 {
        self.light + self.background * self.transmittance
    }
}

/// The colour that marks level `l` in the level view (finest = red, then orange,
/// yellow, green, cyan, blue, violet, grey for the rest).
pub fn level_colour(level: u32) -> Vec3 {
    const PALETTE: [[f32; 3]; 8] = [
        [1.0, 0.1, 0.1],
        [1.0, 0.5, 0.0],
        [1.0, 1.0, 0.1],
        [0.2, 1.0, 0.2],
        [0.1, 1.0, 1.0],
        [0.2, 0.4, 1.0],
        [0.7, 0.3, 1.0],
        [0.6, 0.6, 0.6],
    ];
    Vec3::from_array(PALETTE[(level as usize).min(PALETTE.len() - 1)])
}
