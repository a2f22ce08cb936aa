//! The handshake, either side, with arbitrary bytes from the other.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| rayfarm_protocol::fuzzing::handshake(data));
