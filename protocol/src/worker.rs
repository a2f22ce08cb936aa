//! Messages between the master and its workers, after the handshake.
//!
//! Each variant says who sends it and when; the receiver's duty is in
//! `docs/protocol.md`. Nothing here does I/O.

use rayfarm_core::{AssetId, Bucket, PixelBlock, SceneDescription};
use serde::{Deserialize, Serialize};

use crate::ids::{JobId, LeaseId, WorkerId};

/// A node's hardware, as sysinfo sees it. Sent once, in [`WorkerToMaster::Register`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NodeReport {
    /// `--name`, or the host name.
    pub name: String,
    /// The host name.
    pub host: String,
    /// CPU brand string.
    pub cpu_model: String,
    /// Logical cores of the machine.
    pub cores: u32,
    /// Render threads this worker runs (`--threads`, at most `cores` by default).
    pub threads: u32,
    /// CPU frequency in MHz (0 when unknown).
    pub frequency_mhz: u64,
    /// Total memory in bytes.
    pub total_memory: u64,
    /// Available memory in bytes at registration.
    pub free_memory: u64,
    /// Operating system name and version.
    pub os: String,
}

impl NodeReport {
    /// The report with its strings escaped and cut ([`crate::text::escape_cut`] to
    /// [`crate::text::MAX_NAME`]): what the master keeps, logs and shows of what a
    /// worker says of itself.
    pub fn escaped(self) -> Self {
        use crate::text::{MAX_NAME, escape_cut};
        Self {
            name: escape_cut(&self.name, MAX_NAME),
            host: escape_cut(&self.host, MAX_NAME),
            cpu_model: escape_cut(&self.cpu_model, MAX_NAME),
            os: escape_cut(&self.os, MAX_NAME),
            ..self
        }
    }
}

/// A worker's load, sent with every heartbeat.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Load {
    /// Global CPU use, 0–100 %.
    pub cpu_percent: f32,
    /// Available memory in bytes.
    pub free_memory: u64,
}

/// Worker → master.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum WorkerToMaster {
    /// Once, right after the welcome: who this node is.
    Register(NodeReport),
    /// Every heartbeat interval (the master says how long in [`MasterToWorker::Registered`]).
    /// Renews every lease the worker holds; three missed intervals and they expire.
    Heartbeat(Load),
    /// Whenever the worker has room: "send me `count` more buckets". Requests add up;
    /// the master assigns as soon as it has work, now or later.
    Request {
        /// Further buckets wanted.
        count: u32,
    },
    /// After [`MasterToWorker::Job`], for each asset missing from the worker's cache.
    AssetRequest {
        /// The job whose assets these are.
        job: JobId,
        /// Content hashes wanted.
        ids: Vec<AssetId>,
    },
    /// As soon as a bucket is rendered: its sums. Idempotent on the master's side. The
    /// worker holds the block until [`MasterToWorker::BlockAck`] and sends it again on
    /// its next connection if none came (to the same master or one restarted since).
    BlockDone {
        /// The lease the bucket was assigned under.
        lease: LeaseId,
        /// The master incarnation that issued the lease ([`MasterToWorker::Registered`]):
        /// `(epoch, lease)` is the lease's fencing token, unique across master restarts.
        epoch: u64,
        /// The lease's job (a restarted master no longer knows the lease).
        job: JobId,
        /// The sums; `block.bucket` must equal the lease's bucket.
        block: PixelBlock,
        /// Wall-clock nanoseconds the worker spent rendering it.
        render_ns: u64,
    },
    /// Leases the worker gives back unrendered (draining, or a job it could not build).
    Return {
        /// The leases handed back.
        leases: Vec<LeaseId>,
    },
    /// The worker could not build a job's scene: the error, for the job's status.
    JobFailed {
        /// The job.
        job: JobId,
        /// What went wrong, as the renderer said it.
        error: String,
    },
    /// Last message of a drain: the worker holds nothing and is leaving.
    Goodbye,
    /// Every progress interval while a bucket renders: how far each held lease got.
    /// Buckets render row by row, top to bottom; the master uses this to estimate
    /// finish times (for splitting and endgame copies), never for correctness.
    Progress {
        /// One entry per lease the worker holds, running or queued.
        leases: Vec<LeaseProgress>,
    },
    /// The answer to [`MasterToWorker::Shrink`]: the row at which the worker will stop
    /// (absolute image row, exclusive). `rows_end` is at least the row asked for; it is
    /// the bucket's own end when the worker could not stop earlier (it was past that
    /// row, or done), and the bucket's first row when it had not started: then no
    /// block follows and the lease has ended.
    Shrunk {
        /// The lease asked to shrink.
        lease: LeaseId,
        /// Where its block will end.
        rows_end: u32,
    },
    /// As soon as a photon bucket ([`MasterToWorker::Photons`]) is shot: its photons,
    /// in photon-index order, as `rayfarm_core::photon::record::encode_photons` bytes
    /// (20 per photon). Idempotent on the master's side, like `BlockDone`.
    PhotonsDone {
        /// The lease the bucket was assigned under.
        lease: LeaseId,
        /// The photon bucket, as it was assigned.
        bucket: PhotonBucket,
        /// The encoded photons.
        photons: Vec<u8>,
        /// Wall-clock nanoseconds the worker spent shooting them.
        render_ns: u64,
    },
    /// The worker will not render this job (its scene would not fit in the worker's
    /// memory): the master must not give it the job's buckets, and tells the job's
    /// status why when no connected worker will. The leases it held for the job follow
    /// in a [`WorkerToMaster::Return`].
    JobDeclined {
        /// The job.
        job: JobId,
        /// Why, for the log and the job's status.
        reason: String,
    },
}

impl WorkerToMaster {
    /// The message's name, for logs (its fields may be large, and are the peer's).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Register(_) => "Register",
            Self::Heartbeat(_) => "Heartbeat",
            Self::Request { .. } => "Request",
            Self::AssetRequest { .. } => "AssetRequest",
            Self::BlockDone { .. } => "BlockDone",
            Self::Return { .. } => "Return",
            Self::JobFailed { .. } => "JobFailed",
            Self::Goodbye => "Goodbye",
            Self::Progress { .. } => "Progress",
            Self::Shrunk { .. } => "Shrunk",
            Self::PhotonsDone { .. } => "PhotonsDone",
            Self::JobDeclined { .. } => "JobDeclined",
        }
    }
}

/// A photon bucket: photon indices `start..end` of photon pass `pass`. The master's
/// scheduler leases it as the one-row [`Bucket`] of [`PhotonBucket::as_bucket`], so
/// that it is lost, expired, copied and reassigned like a pixel bucket (and, one row
/// tall, never split).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PhotonBucket {
    /// The photon pass (for `sppm`, the sample index whose camera rays read it).
    pub pass: u32,
    /// First photon index.
    pub start: u32,
    /// One past the last photon index; more than `start`.
    pub end: u32,
}

impl PhotonBucket {
    /// The scheduler's view: columns `start..end` of row 0, sample `pass`. Its area is
    /// the photon count, so the scheduler's rates (pixel-samples per second) count a
    /// photon path as one camera sample, which costs about as much.
    pub fn as_bucket(&self) -> Bucket {
        Bucket {
            rect: rayfarm_core::Rect {
                x0: self.start,
                y0: 0,
                x1: self.end,
                y1: 1,
            },
            samples: rayfarm_core::SampleRange {
                start: self.pass,
                end: self.pass + 1,
            },
        }
    }

    /// Inverse of [`PhotonBucket::as_bucket`].
    pub fn from_bucket(b: &Bucket) -> Self {
        Self {
            pass: b.samples.start,
            start: b.rect.x0,
            end: b.rect.x1,
        }
    }
}

/// How far one lease got.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LeaseProgress {
    /// The lease.
    pub lease: LeaseId,
    /// Whether a render thread has started it (queued leases report `false`).
    pub started: bool,
    /// Rows of its bucket finished, from the top.
    pub rows_done: u32,
}

/// Master → worker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum MasterToWorker {
    /// The answer to [`WorkerToMaster::Register`].
    Registered {
        /// This connection's worker id.
        worker: WorkerId,
        /// How often to heartbeat, in milliseconds.
        heartbeat_ms: u32,
        /// The master's incarnation: increases at every master start on the same data
        /// dir. Every lease of this connection belongs to it.
        epoch: u64,
    },
    /// Before the first bucket of a job reaches this worker: the scene, as data.
    Job {
        /// The job.
        job: JobId,
        /// What to build; its `assets` list what the worker must hold.
        description: Box<SceneDescription>,
    },
    /// One asset, in answer to [`WorkerToMaster::AssetRequest`]. The worker checks the hash.
    Asset {
        /// Content hash of `bytes`.
        id: AssetId,
        /// The asset's canonical bytes.
        bytes: Vec<u8>,
    },
    /// A bucket to render, under a lease.
    Assign {
        /// The lease; quoted back in [`WorkerToMaster::BlockDone`] or `Return`.
        lease: LeaseId,
        /// The job it belongs to ([`MasterToWorker::Job`] came first).
        job: JobId,
        /// What to render.
        bucket: Bucket,
    },
    /// The job finished, failed or was cancelled: drop its queued buckets and its
    /// scene. Blocks already in the pipe are ignored by the master.
    DropJob {
        /// The job.
        job: JobId,
    },
    /// A protocol violation or shutdown: the reason, then the master closes.
    Error {
        /// What happened.
        message: String,
    },
    /// Stop this lease's bucket before absolute row `rows_end` (the rest goes to another
    /// node). The worker answers [`WorkerToMaster::Shrunk`] and, unless the answer is the
    /// bucket's first row, sends a block for the rows it kept.
    Shrink {
        /// The lease.
        lease: LeaseId,
        /// The row to stop before; strictly inside the bucket.
        rows_end: u32,
    },
    /// Another copy of this lease's bucket was merged first: stop it (drop it if
    /// queued, abandon it at the next row if running) and send nothing for it.
    Cancel {
        /// The lease.
        lease: LeaseId,
    },
    /// The master is done with the block of lease `(epoch, lease)`: merged and on disk
    /// (journalled and synced), or dropped for good (a duplicate, a stale lease, a job
    /// gone). The worker forgets the block; until then it keeps it and re-sends it on
    /// every new connection.
    BlockAck {
        /// The block's master incarnation.
        epoch: u64,
        /// Its lease.
        lease: LeaseId,
    },
    /// A photon bucket to shoot, under a lease (instead of `Assign`, in a photon-mapped
    /// job's photon stage). Answered by [`WorkerToMaster::PhotonsDone`].
    Photons {
        /// The lease.
        lease: LeaseId,
        /// The job ([`MasterToWorker::Job`] came first).
        job: JobId,
        /// What to shoot.
        bucket: PhotonBucket,
    },
    /// Before the first gather bucket of a photon pass reaches this worker: the merged
    /// photon map of that pass, an asset of the job, to fetch by hash if not cached
    /// ([`WorkerToMaster::AssetRequest`]). The job's later buckets read it.
    PhotonMap {
        /// The job.
        job: JobId,
        /// The photon pass.
        pass: u32,
        /// Content hash of the map's bytes.
        id: AssetId,
    },
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayfarm_core::{Rect, SampleRange};

    #[test]
    fn a_block_frame_is_close_to_its_payload() {
        // A 16×16 block of 4 spp: the frame is the sums plus a few bytes of envelope.
        let bucket = Bucket {
            rect: Rect::full(16, 16),
            samples: SampleRange::all(4),
        };
        let mut block = PixelBlock::new(bucket);
        for p in &mut block.pixels {
            for _ in 0..4 {
                p.add_sample([0.25, 0.5, 0.75], 1.0);
            }
        }
        let payload = postcard::to_stdvec(&block.pixels).unwrap().len();
        let msg = WorkerToMaster::BlockDone {
            lease: LeaseId(7),
            epoch: 3,
            job: JobId(2),
            block,
            render_ns: 123_456,
        };
        let frame = crate::frame::encode_frame(&msg, 1 << 20).unwrap().len();
        assert!(
            frame > payload && frame < payload + 40,
            "{frame} vs {payload}"
        );
    }
}
