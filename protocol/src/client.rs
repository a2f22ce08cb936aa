//! Messages between the CLI and the master, and the status report they share.
//!
//! Every client request gets exactly one reply; the connection may carry many.

use rayfarm_core::estimate::ErrorEstimate;
use rayfarm_core::{AssetId, SceneDescription};
use serde::{Deserialize, Serialize};

use crate::ids::{JobId, Split, WorkerId};

/// A scene to render: everything the master needs, since it has no file system of
/// the client's. The client parsed it; the master validates it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Submission {
    /// Display name (the scene file's name).
    pub name: String,
    /// The scene, with overrides already applied.
    pub description: SceneDescription,
    /// Every asset `description.assets` lists, with its bytes.
    pub assets: Vec<(AssetId, Vec<u8>)>,
    /// Higher runs first; equal priorities run in submission order.
    pub priority: i32,
    /// How to cut the image into buckets.
    pub split: Split,
    /// How many buckets to aim for (0: the master's default for the split).
    pub buckets: u32,
    /// Adaptive sampling: stop sampling a tile once its estimated relative error at
    /// 95% confidence (`rayfarm_core::estimate`) is at or below this, a finite number
    /// in (0, 1). The description's samples per pixel is then the cap (`--max-spp`)
    /// and the sampler's nominal count; `split` and `buckets` are unused (the passes
    /// are cut by tile). `None`: every pixel gets the description's samples.
    pub target_error: Option<f64>,
}

/// Client → master.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ClientToMaster {
    /// `rayfarm submit`: queue a job. Answered by `Submitted` or `Error`.
    Submit(Box<Submission>),
    /// `rayfarm status`: answered by `Status`.
    Status,
    /// `rayfarm cancel`: answered by `Cancelled` or `Error`.
    Cancel {
        /// The job.
        job: JobId,
    },
    /// `rayfarm fetch` (and `submit --wait` at the end): one part of a finished job's
    /// image file, from `offset`. Answered by `ImagePart` or `Error`; the client asks
    /// again from where the part ended until it has the file's `total`.
    Fetch {
        /// The job.
        job: JobId,
        /// Which of its files.
        file: ImageKind,
        /// Where to start, in bytes.
        offset: u64,
    },
    /// `rayfarm report`: who rendered what, and where the time went. Answered by
    /// `Report` or `Error`.
    Report {
        /// The job.
        job: JobId,
    },
}

/// A finished job's image files.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ImageKind {
    /// `JOB.exr`: the film's values, variance, samples and times.
    Exr,
    /// `JOB.png`: the sRGB preview.
    Png,
}

/// Most bytes of an image file one `ImagePart` carries: an 8K EXR (about a gigabyte)
/// comes in parts, so that neither side ever holds it whole.
pub const FETCH_PART_BYTES: u64 = 8 << 20;

/// One merged bucket: which node rendered it, in how long.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BlockRecord {
    /// The bucket as merged (after any split).
    pub bucket: rayfarm_core::Bucket,
    /// Who rendered it.
    pub worker: crate::WorkerId,
    /// Seconds on one render thread.
    pub render_s: f32,
}

/// Everything `rayfarm report` draws, for one job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobReport {
    /// The job's status line.
    pub job: JobStatus,
    /// Every node that ever registered (ids in `blocks` refer to them).
    pub nodes: Vec<NodeStatus>,
    /// Merged buckets, in merge order.
    pub blocks: Vec<BlockRecord>,
    /// Seconds spent per pixel (row-major, `job.width × job.height`): the frame's cost map.
    pub time_s: Vec<f32>,
}

/// Master → client.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum MasterToClient {
    /// The job is queued under this id.
    Submitted {
        /// The new job's id.
        job: JobId,
    },
    /// The whole farm's state.
    Status(StatusReport),
    /// The job is cancelled (or was already finished, in which case nothing changed).
    Cancelled {
        /// The job.
        job: JobId,
        /// Its state after the request.
        state: JobState,
    },
    /// Part of a finished job's image file, as written to the master's data dir: at most
    /// [`FETCH_PART_BYTES`] from the asked offset (none past the end).
    ImagePart {
        /// The job.
        job: JobId,
        /// Which file.
        file: ImageKind,
        /// The file's size.
        total: u64,
        /// Where these bytes start.
        offset: u64,
        /// The bytes.
        bytes: Vec<u8>,
    },
    /// Answer to `Report`.
    Report(Box<JobReport>),
    /// The request was refused: a bad scene (naming the field), an unknown job, a job
    /// not finished yet.
    Error {
        /// What is wrong.
        message: String,
    },
}

/// Where a job stands. Closed set; the JSON words are the lowercase names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    /// Waiting for workers or for higher-priority jobs.
    Queued,
    /// At least one bucket was assigned.
    Running,
    /// Every bucket merged; the image is written.
    Done,
    /// It failed on enough workers (its scene did not build, a render panicked), or
    /// the image could not be written.
    Failed,
    /// Cancelled by a client.
    Cancelled,
}

impl JobState {
    /// Whether the job will change no more.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            JobState::Done | JobState::Failed | JobState::Cancelled
        )
    }
}

/// One job in the status report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobStatus {
    /// The job.
    pub id: JobId,
    /// Display name.
    pub name: String,
    /// State.
    pub state: JobState,
    /// Fraction of samples merged, 0–1.
    pub progress: f64,
    /// Priority as submitted.
    pub priority: i32,
    /// Split mode.
    pub split: Split,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Buckets in the job.
    pub buckets: u32,
    /// Buckets merged (each exactly once).
    pub buckets_done: u32,
    /// Camera samples merged so far.
    pub samples_done: u64,
    /// Camera samples in the whole job.
    pub samples_total: u64,
    /// Leases that ended without a block (worker lost, lease expired, handed back).
    pub reassigned: u32,
    /// Blocks that arrived for a bucket already merged, or for a dead lease, and were dropped.
    pub duplicates: u32,
    /// Merged samples per second since the first assignment.
    pub samples_per_sec: f64,
    /// Seconds since submission (until done).
    pub elapsed_s: f64,
    /// Why it failed, when it did.
    pub error: Option<String>,
    /// Asset bytes the master sent to workers for this job.
    pub asset_bytes_sent: u64,
    /// Seconds from the master's start to the job's first assignment.
    pub started_s: Option<f64>,
    /// Seconds from the master's start to its last merge (or its failure or cancellation).
    pub finished_s: Option<f64>,
    /// An adaptive job's plan: pass, tiles converged, spp range. `None` for a uniform
    /// job. For an adaptive job `spp` is the cap and `samples_total` what is planned
    /// so far (it grows with each pass).
    pub adaptive: Option<rayfarm_core::adaptive::Progress>,
    /// The final image's error estimated from its own per-pixel variance
    /// ([`rayfarm_core::estimate`]): set once every bucket has merged, `None` before and
    /// for jobs that failed or were cancelled before that.
    pub estimated_error: Option<ErrorEstimate>,
    /// What master restarts and re-delivered blocks did to this job; `None` when
    /// nothing of the sort happened.
    #[serde(default)]
    pub recovery: Option<Recovery>,
    /// A photon-mapped job's passes; `None` for a path-traced one.
    #[serde(default)]
    pub photons: Option<PhotonProgress>,
}

/// A photon-mapped job's progress: each pass shoots its photons on the workers, then
/// gathers them into the image.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PhotonProgress {
    /// The pass in progress, from 0 (the last one once the job is done).
    pub pass: u32,
    /// Passes in the job.
    pub passes: u32,
    /// The pass's photons are being shot (else gathered).
    pub shooting: bool,
    /// Photon paths a pass shoots.
    pub photons_per_pass: u32,
    /// Photon paths shot so far (since the master's start).
    pub emitted: u64,
    /// Photons stored in the passes' maps so far (since the master's start).
    pub stored: u64,
}

/// A job's account of master restarts: what was reloaded from the data dir, what had
/// to be rendered again, and what workers delivered from before the restart.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Recovery {
    /// Master restarts the job lived through.
    pub restarts: u32,
    /// Committed blocks reloaded from the checkpoint and journal (never rendered again).
    pub blocks_recovered: u32,
    /// Samples in those.
    pub samples_recovered: u64,
    /// Buckets queued again because their lease was in flight (granted, not committed)
    /// at the restart; they are the only work a restart can make the farm redo.
    pub in_flight: u32,
    /// Samples in those.
    pub samples_in_flight: u64,
    /// Of the in-flight samples, those rendered again since (not delivered by a worker
    /// that held them).
    pub samples_rerendered: u64,
    /// Blocks of leases from an earlier incarnation that workers held and delivered,
    /// merged instead of being rendered again.
    pub blocks_adopted: u32,
    /// Blocks of earlier leases dropped (their bucket was committed, taken by another
    /// lease, or cut differently since).
    pub blocks_stale: u32,
    /// Samples in every block received for this job and not merged (duplicates and
    /// stale blocks): work the farm did twice.
    pub samples_dropped: u64,
}

/// A worker's connection state, as the master sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NodeState {
    /// Connected and taking work.
    Awake,
    /// Said goodbye, or the connection ended.
    Offline,
    /// Connected, and silent for three heartbeats or more (its leases have expired):
    /// awake again at its next message. Since protocol version 12.
    Lost,
}

/// One node in the status report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeStatus {
    /// Registration id.
    pub id: WorkerId,
    /// Display name.
    pub name: String,
    /// Host name.
    pub host: String,
    /// CPU brand.
    pub cpu_model: String,
    /// Logical cores.
    pub cores: u32,
    /// Render threads.
    pub threads: u32,
    /// MHz.
    pub frequency_mhz: u64,
    /// OS.
    pub os: String,
    /// CPU use at the last heartbeat, 0–100 %.
    pub cpu_percent: f32,
    /// Bytes.
    pub total_memory: u64,
    /// Bytes, at the last heartbeat.
    pub free_memory: u64,
    /// Connection state.
    pub state: NodeState,
    /// Buckets merged from this node.
    pub buckets_done: u64,
    /// Samples merged from this node.
    pub samples_done: u64,
    /// Samples per second of render time (the node's own throughput).
    pub samples_per_sec: f64,
    /// Leases held right now.
    pub leases: u32,
}

/// The answer to [`ClientToMaster::Status`]: `rayfarm status --json` prints it as is.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StatusReport {
    /// Every job the master knows, by id.
    pub jobs: Vec<JobStatus>,
    /// Every node that registered since the master started, by id.
    pub nodes: Vec<NodeStatus>,
    /// Why the master accepts no job (it cannot write its data dir); `None` when it does.
    pub refusing: Option<String>,
}
