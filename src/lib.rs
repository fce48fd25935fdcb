//! snowfall: a falling-snow scene simulator and frame-sequence renderer that draws each
//! flake by marching multi-resolution 3D textures made from its polygons
//! (see `spec/method.md`, summarised in README.md).

pub mod accel;
pub mod cache;
pub mod camera;
pub mod cli;
pub mod config;
pub mod error;
pub mod export;
pub mod fall;
pub mod film;
pub mod flake;
pub mod fuzzing;
pub mod inspect;
pub mod integrator;
pub mod math;
pub mod metrics;
pub mod output;
pub mod render;
pub mod scene;
pub mod study;
pub mod texture;
