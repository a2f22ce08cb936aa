//! Scene parsing: arbitrary text as a pbrt-v4 file, as a bundle that names no real file.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = rayfarm_core::parse::fuzzing::pbrt(&String::from_utf8_lossy(data));
});
