//! Issue 5, item 7: inputs the fuzz targets in `fuzz/` (cargo fuzz; see README.md,
//! "Fuzzing") found crashing the config parser or the OBJ reader, kept inline so that
//! `cargo test` replays them without the fuzzer. Each must give an `Err` with a clear
//! message (or an `Ok`), never a panic. The seed corpus in `fuzz/seeds/` is checked
//! to be valid too, so the fuzzer starts from inputs that reach deep.

use snowfall::config;
use snowfall::flake::obj::{parse_obj, ObjModel};
use snowfall::scene::{check_dense_memory, mesh_prototype_from_model};
use std::path::Path;

/// What the `config` fuzz target does with `bytes`.
fn config_target(bytes: &[u8]) -> snowfall::error::Result<config::SceneDesc> {
    let text = String::from_utf8_lossy(bytes);
    let desc = config::parse(&text, Path::new("fuzz.toml"))?;
    check_dense_memory(&desc)?;
    Ok(desc)
}

/// What the `obj` fuzz target does with `bytes`: OBJ text, then after a NUL the text
/// of every MTL library it names.
fn obj_target(bytes: &[u8]) -> snowfall::error::Result<()> {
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
    let model: ObjModel = parse_obj(&obj, path, &mut lib)?;
    for size_mm in [5.0, 1e-3, 1e4] {
        mesh_prototype_from_model(model.clone(), path, size_mm)?;
    }
    Ok(())
}

fn seeds(target: &str) -> Vec<(String, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/seeds")
        .join(target);
    let mut out: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| {
            let path = e.unwrap().path();
            (path.display().to_string(), std::fs::read(&path).unwrap())
        })
        .collect();
    out.sort();
    assert!(!out.is_empty(), "no seeds in {}", dir.display());
    out
}

#[test]
fn config_seeds_are_valid() {
    for (name, bytes) in seeds("config") {
        if let Err(e) = config_target(&bytes) {
            panic!("{name}: {e}");
        }
    }
}

#[test]
fn obj_seeds_are_valid() {
    for (name, bytes) in seeds("obj") {
        if let Err(e) = obj_target(&bytes) {
            panic!("{name}: {e}");
        }
    }
}
