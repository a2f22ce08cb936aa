//! OBJ loading: arbitrary bytes as an OBJ file (its MTL files are not read).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = rayfarm_core::parse::fuzzing::obj(data);
});
