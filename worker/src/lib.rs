//! The worker daemon: renders buckets for a master.
//!
//! # Layout
//! - [`daemon`]: the state machine (offline → awake → draining) and its [`Config`].
//! - `session`: the awake state, one per connection: the in-flight leases, asset
//!   fetching, per-job scene builds, progress reports, shrink and cancel.
//! - [`render`]: the [`Renderer`] seam: rayfarm-core's renderer, and a fake for tests.
//! - `holdings`: what the worker keeps across connections (leases still rendering,
//!   built scenes, blocks not yet acknowledged, spilled to disk when large).
//! - `pool`: render threads, one bucket each, row by row, with a queue that can be
//!   taken back and a per-task control to shrink or abandon a running bucket.
//! - [`cli`]: the `rayfarm-worker` command line (the binary is a one-line `main`).
//! - [`cache`]: the on-disk asset cache, by content hash.
//! - [`sysreport`]: the node report and load, from sysinfo.
//! - [`manners`]: when a desktop's worker may render (schedule, busy user, memory);
//!   [`activity`] measures the machine for it.
//! - [`config`]: layered settings (file, environment, flags), shared with the master.
//! - [`notify`]: systemd's readiness and watchdog notices.
//! - `counting`: a byte-counting socket wrapper for the wire figures.

#![warn(missing_docs, unreachable_pub)]

pub mod activity;
pub mod cache;
pub mod cli;
pub mod config;
mod counting;
pub mod daemon;
mod holdings;
pub mod manners;
pub mod notify;
mod pool;
pub mod render;
mod session;
pub mod sysreport;

pub use daemon::{Config, LiveSettings, Stats, Worker, WorkerError};
pub use render::{BuiltScene, CoreRenderer, FakeRenderer, Renderer};
