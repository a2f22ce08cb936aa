//! The master daemon: job queue, node registry, bucket scheduler, and the server
//! that connects them to workers and clients.
//!
//! # Layout
//! - [`scheduler`]: pure bucket scheduling (leases, deadlines, exactly-once merges)
//!   behind a [`scheduler::Policy`] seam. No sockets, no clocks.
//! - [`split`]: the three distribution modes, sizes in, buckets out.
//! - [`sim`]: the cluster simulator, which drives the same scheduler with modelled nodes.
//! - [`validate`]: checks a submission before it is queued.
//! - [`submission`]: scene file → [`rayfarm_protocol::Submission`] (client side).
//! - [`photon`]: a photon-mapped job's stages (photon buckets, merged map, gather).
//! - [`state`]: jobs, nodes and the scheduler under one lock; what each event does.
//! - [`server`]: [`Master::run`]: accept, caps, authenticated handshake, per-role connection handlers
//!   (`worker_conn`, `client_conn`), the lease ticker; `pending`: the budget of sockets
//!   still in handshake.
//! - [`cli`]: the `rayfarm-master` command line (the binary is a one-line `main`);
//!   [`config`]: its settings (file, environment, flags).
//! - [`client`]: [`client::Client`], the connection the CLI and tests use.
//! - [`output`]: writes `JOB.exr` / `JOB.png` into the data dir.
//! - [`journal`], [`checkpoint`], [`durable`]: the job state kept in the data dir
//!   (append-only journal, per-job bundles and film checkpoints) and its recovery.
//! - [`keys`]: the role keys (`worker.key`, `client.key`) in the data dir.
//! - [`tls`]: the master's self-signed certificate and its pin (TLS is on unless
//!   `--insecure-plaintext`).
//! - `fuzzing`: entry points of the fuzz targets that reach into the master.

#![warn(missing_docs, unreachable_pub)]

pub mod checkpoint;
pub mod cli;
pub mod client;
mod client_conn;
pub mod config;
pub mod durable;
#[doc(hidden)]
pub mod fuzzing;
pub mod journal;
pub mod keys;
pub mod output;
mod pending;
pub mod photon;
pub mod scheduler;
pub mod server;
pub mod sim;
pub mod split;
pub mod state;
pub mod submission;
pub mod tiles;
pub mod tls;
pub mod validate;
mod worker_conn;

pub use server::{Config, Master};
