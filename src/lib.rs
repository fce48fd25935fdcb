//! snowfall: a falling-snow scene simulator and frame-sequence renderer that draws each
//! flake by marching multi-resolution 3D textures made from its polygons. The method is
//! written down in `docs/method.md`; how the modules fit together in
//! `docs/architecture.md`.
//!
//! # The library API
//!
//! The command-line program (`snowfall render | inspect | export | study`) is a thin
//! layer over these items, re-exported here:
//!
//! | step | items |
//! | --- | --- |
//! | load a scene file, or a scene from a string | [`load_config`], [`parse_config`] → [`SceneDesc`] |
//! | build the scene (prototypes, fall paths, texture cache) | [`Scene::new`] |
//! | prepare and render a frame into a film | [`render_one`], or [`Scene::prepare_frame`] then [`render_frame`] with an [`Integrator`] → [`Film`] |
//! | write it | [`Film::write_png`], or [`render_sequence`] for a range of frames into a folder |
//! | turn a mesh into textures and query them | [`mesh_prototype`], [`TextureCache`], [`Texture`] |
//! | run a study | [`load_study`], [`run_study`] |
//!
//! Errors are [`Error`] values that say what went wrong and where (file, key, line);
//! [`Error::exit_code`] is 2 for bad input and 1 for a failure while running.
//!
//! ```
//! // A small scene from a string: 32 x 18 pixels, one frame.
//! let desc = snowfall::parse_config(
//!     "[output]\nwidth = 32\nheight = 18\nframes = 1\n[snow]\ndensity = 50",
//!     std::path::Path::new("tiny.toml"),
//! )?;
//! let scene = snowfall::Scene::new(&desc)?;
//! let film = snowfall::render_one(&scene, 0);
//! assert_eq!((film.width, film.height), (32, 18));
//! assert!(film.pixels.iter().all(|p| p.is_finite()));
//! # Ok::<(), snowfall::Error>(())
//! ```
//!
//! The modules listed below are the documented ones. The others (the BVH wrapper, the
//! integrators, the command line, maths helpers) are internal: they are compiled as
//! `pub` but hidden from these docs only so that the integration tests, benchmarks and
//! fuzz targets can reach them, and they may change at any time.

#[doc(hidden)]
pub mod accel;
pub mod blur;
pub mod cache;
pub(crate) mod camera;
#[doc(hidden)]
pub mod cli;
pub mod config;
pub(crate) mod cull;
pub mod error;
pub(crate) mod export;
pub(crate) mod fall;
pub mod farm;
pub mod files;
pub mod film;
pub mod flake;
pub mod frames;
#[doc(hidden)]
pub mod fuzzing;
pub(crate) mod inspect;
#[doc(hidden)]
pub mod integrator;
#[doc(hidden)]
pub mod math;
pub mod medium;
pub mod metrics;
pub mod output;
pub mod preview;
pub mod progress;
pub mod render;
pub mod scene;
#[doc(hidden)]
pub mod shadow;
pub mod splat;
pub mod status;
pub mod study;
pub mod texture;

pub use cache::TextureCache;
pub use config::select::{load_select, SelectDesc};
pub use config::study::{load_study, StudyDesc};
pub use config::{load as load_config, parse as parse_config, SceneDesc};
pub use error::{Error, Result};
pub use film::Film;
pub use integrator::Integrator;
pub use render::{render_frame, render_one, render_sequence, RunSummary, SequenceOptions};
pub use scene::{mesh_prototype, Frame, Scene};
pub use study::select::{run as run_select, SelectOutcome};
pub use study::{run as run_study, StudyFarm, StudyOptions, StudyOutcome};
pub use texture::Texture;
