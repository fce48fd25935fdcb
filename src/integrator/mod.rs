//! Integrators: what a camera ray returns. One enum, one module per variant
//! (DESIGN.md convention 4); the geometry reference will join them.

pub mod volume;

use glam::Vec3;

use crate::config::{SceneDesc, ViewMode};
use crate::math::Ray;
use crate::scene::{Frame, Scene};

pub use volume::Scratch;

/// How a frame's pixels are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrator {
    /// Equations (16) and (17): the 3D-texture volume march.
    Volume,
    /// The same march, each flake coloured by its level of detail (over black).
    Level,
}

impl Integrator {
    pub fn for_scene(desc: &SceneDesc) -> Integrator {
        match desc.output.view {
            ViewMode::Shaded => Integrator::Volume,
            ViewMode::Level => Integrator::Level,
        }
    }

    /// Linear radiance along `ray` (camera-relative, unit direction).
    pub fn radiance(&self, scene: &Scene, frame: &Frame, ray: &Ray, scratch: &mut Scratch) -> Vec3 {
        match self {
            Integrator::Volume => {
                volume::radiance(scene, frame, ray, volume::Emit::Shaded, scratch)
            }
            Integrator::Level => volume::radiance(scene, frame, ray, volume::Emit::Level, scratch),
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
