//! A whole submission as the master receives it: client frames decoded, each `Submit`
//! validated (under small limits).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| rayfarm_master::fuzzing::submission(data));
