//! Hostile and huge input (issue 21): each case that took the farm down or lost work,
//! as a test that fails on the code before its fix. One module per area:
//!
//! - `memory`: a huge film at submit, the master's memory budget (case 1).
//! - `poison`: scenes that crash or stall workers, image and texture bombs, empty
//!   scenes (cases 2, 3, 5, 10).
//! - `peers`: asset request amplification, idle and trickling sockets, injected
//!   strings, peers that go quiet (cases 4, 7, 8, 9).
//! - `disk`: a full data dir (case 6).
//! - `files`: permissions of the data dir, caches and key files; TLS by default.

mod disk;
mod files;
mod memory;
mod peers;
mod poison;
