//! Texture image decoding: arbitrary bytes as a PNG, JPEG, OpenEXR or PFM file (the
//! first byte picks), as the master decodes an image asset a client sends.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = rayfarm_core::parse::fuzzing::image(data);
});
