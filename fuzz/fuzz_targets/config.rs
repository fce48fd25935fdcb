//! Arbitrary text to the scene-config parser: any panic is a bug, an `Err` is fine.
//! A scene that parses must also pass (or refuse) the dense-memory check without panicking.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = snowfall::fuzzing::config_input(data);
});
