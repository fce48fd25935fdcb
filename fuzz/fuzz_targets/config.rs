//! Arbitrary text to the scene-config parser: any panic is a bug, an `Err` is fine.
//! A scene that parses must also pass (or refuse) the dense-memory check without panicking.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(desc) = snowfall::config::parse(&text, Path::new("fuzz.toml")) {
        let _ = snowfall::scene::check_dense_memory(&desc);
    }
});
