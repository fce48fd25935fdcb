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

    /// Linear radiance along `ray` (camera-relative, unit direction).
    pub fn radiance(&self, scene: &Scene, frame: &Frame, ray: &Ray, scratch: &mut Scratch) -> Vec3 {
        match self {
            Integrator::Volume => {
                volume::radiance(scene, frame, ray, volume::Emit::Shaded, &mut scratch.volume)
            }
            Integrator::Level => {
                volume::radiance(scene, frame, ray, volume::Emit::Level, &mut scratch.volume)
            }
            Integrator::Geometry { level, .. } => {
                geometry::radiance(scene, frame, ray, *level, &mut scratch.geometry)
            }
        }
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
