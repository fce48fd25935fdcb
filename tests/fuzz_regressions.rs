//! Issue 5, item 7: inputs the fuzz targets in `fuzz/` (cargo fuzz; see docs/testing.md,
//! "Fuzzing") found crashing the config parser or the OBJ reader, kept inline so that
//! `cargo test` replays them without the fuzzer. Each must give an `Err` with a clear
//! message (or an `Ok`), never a panic. The seed corpus in `fuzz/seeds/` is checked
//! to be valid too, so the fuzzer starts from inputs that reach deep.

use snowfall::fuzzing::{config_input, obj_input};
use std::path::Path;

/// What the `config` fuzz target does with `bytes`.
fn config_target(bytes: &[u8]) -> snowfall::error::Result<()> {
    config_input(bytes).map(|_| ())
}

/// What the `obj` fuzz target does with `bytes`, at every size it may pick.
fn obj_target(bytes: &[u8]) -> snowfall::error::Result<()> {
    obj_input(bytes, &[5.0, 1e-3, 1e4]).map(|_| ())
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
