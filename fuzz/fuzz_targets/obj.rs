//! Arbitrary text to the OBJ reader: any panic is a bug, an `Err` is fine.
//! The bytes before the first NUL are the OBJ file; those after it are the text of
//! every MTL library it names (no NUL: libraries are missing). A model that reads is
//! also scaled into a prototype (to 5 mm, or the size limits 1e-3 and 1e4 mm).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let size_mm = [5.0, 1e-3, 1e4][data.len() % 3];
    let _ = snowfall::fuzzing::obj_input(data, &[size_mm]);
});
