//! Any input: the reader returns a scene or an error, never panics; a scene
//! it returns writes out and reads back to itself, and compiles or errors.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mxt_compiler::{compiled, mjcf};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(scene) = mjcf::read_mjcf_str(text, "fuzz.xml") else { return };
    let xml = mjcf::write_mjcf(&scene);
    let back = mjcf::read_mjcf_str(&xml, "fuzz-reemitted.xml").expect("re-emitted MJCF reads back");
    assert_eq!(back, scene);
    let _ = compiled::compile(&scene);
});
