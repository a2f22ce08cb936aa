//! A worker's messages (`AssetRequest` above all) played against the master's state,
//! from a worker that was sent a job of two assets.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| rayfarm_master::fuzzing::worker_messages(data));
