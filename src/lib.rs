//! snowfall: a falling-snow scene simulator and frame-sequence renderer that draws each
//! flake by marching multi-resolution 3D textures made from its polygons
//! (see `spec/method.md`, summarised in README.md).

pub mod config;
pub mod error;
pub mod fall;
pub mod flake;
pub mod math;
pub mod texture;
