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
//! - [`tls`]: the optional TLS link: the certificate [`tls::Pin`], the peer's verifier and
//!   connector.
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
pub mod text;
pub mod tls;
pub mod worker;

pub use auth::{Key, KeyError};
pub use client::{
    BlockRecord, ClientToMaster, JobReport, JobState, JobStatus, MasterToClient, NodeState,
    NodeStatus, PhotonProgress, Recovery, StatusReport, Submission,
};
pub use frame::{DEFAULT_MAX_FRAME, FrameCodec, FrameError, HEADER_LEN};
pub use handshake::{
    HandshakeError, Hello, HelloReply, PROTOCOL_VERSION, Proof, RENDERER_VERSION, Role,
    VersionMismatch,
};
pub use ids::{JobId, LeaseId, Split, WorkerId};
pub use worker::{LeaseProgress, Load, MasterToWorker, NodeReport, PhotonBucket, WorkerToMaster};
