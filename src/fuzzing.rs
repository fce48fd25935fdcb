//! What the fuzz targets in `fuzz/` do with their bytes (docs/testing.md, "Fuzzing"), here
//! so that the targets and `tests/fuzz_regressions.rs` run the same code. Any panic
//! is a bug; an `Err` is a correctly refused input.

use std::path::Path;

use crate::config::{self, SceneDesc};
use crate::error::Result;
use crate::flake::obj::parse_obj;
use crate::flake::Prototype;

/// The `config` target: `bytes` as (lossy UTF-8) scene text, then the dense-memory
/// check of the scene it describes.
pub fn config_input(bytes: &[u8]) -> Result<SceneDesc> {
    let text = String::from_utf8_lossy(bytes);
    let desc = config::parse(&text, Path::new("fuzz.toml"))?;
    crate::scene::check_dense_memory(&desc)?;
    Ok(desc)
}

/// The `obj` target: the bytes before the first NUL are an OBJ file, those after it
/// the text of every MTL library it names (no NUL: the libraries are missing); the
/// model is then scaled into a prototype of each size in `sizes_mm`.
pub fn obj_input(bytes: &[u8], sizes_mm: &[f32]) -> Result<Vec<Prototype>> {
    let (obj, mtl) = match bytes.iter().position(|&b| b == 0) {
        Some(i) => (&bytes[..i], Some(&bytes[i + 1..])),
        None => (bytes, None),
    };
    let obj = String::from_utf8_lossy(obj);
    let mtl = mtl.map(String::from_utf8_lossy);
    let path = Path::new("fuzz.obj");
    let mut lib = |name: &str| match &mtl {
        Some(text) => Ok(text.to_string()),
        None => Err(format!("{name}: no such file")),
    };
    let model = parse_obj(&obj, path, &mut lib)?;
    sizes_mm
        .iter()
        .map(|&s| crate::scene::mesh_prototype_from_model(model.clone(), path, s))
        .collect()
}
