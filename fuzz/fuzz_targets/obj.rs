//! Arbitrary text to the OBJ reader: any panic is a bug, an `Err` is fine.
//! The bytes before the first NUL are the OBJ file; those after it are the text of
//! every MTL library it names (no NUL: libraries are missing). A model that reads is
//! also scaled into a prototype (to 5 mm, or the size limits 1e-3 and 1e4 mm).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let (obj, mtl) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], Some(&data[i + 1..])),
        None => (data, None),
    };
    let obj = String::from_utf8_lossy(obj);
    let mtl = mtl.map(String::from_utf8_lossy);
    let path = Path::new("fuzz.obj");
    let mut lib = |name: &str| match &mtl {
        Some(text) => Ok(text.to_string()),
        None => Err(format!("{name}: no such file")),
    };
    if let Ok(model) = snowfall::flake::obj::parse_obj(&obj, path, &mut lib) {
        let size_mm = [5.0, 1e-3, 1e4][data.len() % 3];
        let _ = snowfall::scene::mesh_prototype_from_model(model, path, size_mm);
    }
});
