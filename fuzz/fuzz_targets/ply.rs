//! PLY loading: arbitrary bytes as a PLY file.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = rayfarm_core::parse::fuzzing::ply(data);
});
