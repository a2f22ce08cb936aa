//! rayfarm's wire protocol: what master, workers and clients say to each other.
//!
//! The message types do no I/O; [`frame::FrameCodec`] is the one adapter to tokio's
//! codec traits. Every connection opens with a [`Hello`] from the peer and a
//! [`HelloReply`] from the master; a protocol or renderer version mismatch is refused
//! there, with both versions named, and each side proves it holds the role's key by a
//! challenge–response (see [`handshake`]). The full message table, who
//! sends what and when, is in `docs/protocol.md`.
//!
//! # Layout
//! - [`frame`]: length-prefixed postcard frames, checked against a maximum before any
//!   allocation; the tokio codec.
//! - [`handshake`]: [`Hello`], [`HelloReply`], [`Proof`], the version constants and their
//!   check, and the two sides' drivers ([`handshake::offer`], [`handshake::admit`]).
//! - [`auth`]: [`Key`]s, nonces and HMAC proofs: a key never crosses the wire.
//! - [`key_file`]: [`KeyFile`], a role's key and the master's certificate pin as the
//!   master hands them out; a key file others may read is refused.
//! - [`tls`]: the TLS link, on by default: the certificate [`tls::Pin`], the peer's choice
//!   of link, its verifier and connector.
//! - [`private`]: files and directories only their owner may read (the data dir, caches).
//! - [`ids`]: [`JobId`], [`WorkerId`], [`LeaseId`], [`Split`].
//! - [`worker`]: [`WorkerToMaster`] and [`MasterToWorker`], node reports.
//! - [`client`]: [`ClientToMaster`] and [`MasterToClient`], the status report.
//! - [`text`]: strings a peer wrote, escaped for logs and terminals.

#![warn(missing_docs, unreachable_pub)]

pub mod auth;
pub mod client;
pub mod frame;
#[doc(hidden)]
pub mod fuzzing;
pub mod handshake;
pub mod ids;
pub mod key_file;
pub mod private;
pub mod text;
pub mod tls;
pub mod worker;

pub use auth::{Key, KeyError};
pub use client::{
    BlockRecord, ClientToMaster, FETCH_PART_BYTES, ImageKind, JobReport, JobState, JobStatus,
    MasterToClient, NodeState, NodeStatus, PhotonProgress, Recovery, StatusReport, Submission,
};
pub use frame::{DEFAULT_MAX_FRAME, FrameCodec, FrameError, HEADER_LEN};
pub use handshake::{
    HandshakeError, Hello, HelloReply, PROTOCOL_VERSION, Proof, RENDERER_VERSION, Role,
    VersionMismatch,
};
pub use ids::{JobId, LeaseId, Split, WorkerId};
pub use key_file::KeyFile;
pub use worker::{LeaseProgress, Load, MasterToWorker, NodeReport, PhotonBucket, WorkerToMaster};
