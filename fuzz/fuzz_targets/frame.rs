//! Frame decoding: arbitrary bytes as a stream of frames of every message type.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| rayfarm_protocol::fuzzing::frames(data));
