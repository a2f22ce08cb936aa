//! The master's state: jobs, nodes, the scheduler, and what each event does to them.
//!
//! One `std::sync::Mutex` guards it all; every method here is short and never awaits
//! or touches a socket or the disk. Connection tasks call in with an event and get
//! their answers through the per-worker outboxes ([`Node::outbox`]). Images are
//! written elsewhere ([`crate::output`]), after the lock is released. What must survive
//! a crash goes, in event order, to the data dir's writer ([`crate::durable`]) as
//! entries on a channel; a restarted master is rebuilt from it by `State::open`
//! (in `recovery`). Admission and the memory budget are in `admission.rs`, workers'
//! events in `workers.rs`, what status reports read in `status.rs`.
//!
//! Blocks from earlier connections: a worker keeps every block until the master
//! acknowledges it (`BlockAck`, sent once the block is journalled and synced, or at once
//! when it is dropped) and re-sends the rest on its next connection. A block of this
//! incarnation's lease is judged by the scheduler under the lease's first holder, after
//! checking that the bucket was not cut differently since (a split); a block of an
//! earlier incarnation's lease (the master restarted) is merged if its bucket is
//! exactly one the scheduler has pending (sampling is deterministic, so its pixels are
//! the ones a new render would give) and dropped otherwise: committed, taken by a live
//! lease, or cut differently.

mod admission;
mod assets;
mod blocks;
mod film;
mod recovery;
mod status;
mod workers;

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::Arc;
use std::time::{Duration, Instant};

use rayfarm_core::adaptive::Plan;
use rayfarm_core::{AssetStore, Bucket, SceneDescription, TileGrid};
use rayfarm_protocol::{
    JobId, JobState, LeaseId, Load, MasterToWorker, NodeReport, NodeState, Recovery, Split,
    WorkerId,
};
use tokio::sync::mpsc::UnboundedSender;

pub(crate) use self::film::{FilmSnapshot, JobFilm};
use crate::durable::{Entry, Writer};
use crate::journal::Record;
use crate::scheduler::{JobCounters, Output, Scheduler, Verdict, policy_by_name};
use crate::split;

/// A job as the master keeps it.
#[derive(Debug)]
pub struct Job {
    /// Display name.
    pub name: String,
    /// Higher first.
    pub priority: i32,
    /// How it was cut.
    pub split: Split,
    /// What workers build. Shared: every worker connection sends the same one.
    pub description: Arc<SceneDescription>,
    /// The job's assets, served to workers by hash. Emptied when the job ends.
    pub assets: AssetStore,
    /// The accumulating image: each bucket's block is merged exactly once. Its tiles are
    /// allocated as blocks reach them, and a final one is handed to the data dir.
    pub(crate) film: JobFilm,
    /// Where it stands.
    pub state: JobState,
    /// Why it failed.
    pub error: Option<String>,
    /// Buckets in the job.
    pub buckets: u32,
    /// Samples in the whole job.
    pub samples_total: u64,
    /// Samples merged.
    pub samples_done: u64,
    /// Submission time.
    pub submitted: Instant,
    /// First assignment.
    pub started: Option<Instant>,
    /// Completion (every bucket merged), failure or cancellation.
    pub finished: Option<Instant>,
    /// Set when the last bucket merged and until the images are on disk.
    pub writing: bool,
    /// Asset bytes sent to workers for this job (zero when every worker had them cached).
    pub asset_bytes_sent: u64,
    /// Merged buckets: who rendered each, in how long (for `rayfarm report`).
    pub blocks: Vec<rayfarm_protocol::BlockRecord>,
    /// An adaptive job's plan, read and advanced at each pass boundary (when every
    /// bucket so far is merged). `None` for a uniform job.
    pub adaptive: Option<Plan>,
    /// The final film's error estimated from its own variance; set when the last bucket
    /// merges (the film changes no more), `None` until then.
    pub estimated_error: Option<rayfarm_core::estimate::ErrorEstimate>,
    /// What restarts and re-delivered blocks did to the job.
    pub recovery: Recovery,
    /// Buckets in flight at the last restart (re-rendering them is counted).
    pub in_flight: Vec<Bucket>,
    /// Buckets merged before this incarnation (reloaded from the data dir): status adds
    /// them to the scheduler's count.
    pub buckets_recovered: u32,
    /// A photon-mapped job's stages; `None` for a path-traced one.
    pub photons: Option<crate::photon::PhotonJob>,
    /// Content hash of the current photon pass's merged map (an asset in `assets`).
    pub photon_map: Option<rayfarm_core::AssetId>,
    /// The scheduler's counters and per-bucket merge counts, kept when the scheduler
    /// forgets the job (once it is finished and its images are on disk).
    pub final_counters: Option<(JobCounters, Vec<u32>)>,
    /// For a job that finished before this incarnation: how long it took, as its EXR
    /// recorded it (its `Instant`s are this incarnation's).
    pub times_recovered: Option<JobTimes>,
    /// When its images, whose writing failed, are written again.
    pub(crate) write_retry: Option<Instant>,
}

/// How long a job whose images could not be written waits before they are tried again.
pub const WRITE_RETRY: Duration = Duration::from_secs(30);

/// A job's film, nothing merged: a uniform job's tiles cut along its first `buckets`
/// (each bucket's block then completes its tiles) and final at its `spp`; a staged photon
/// job's regular, final at its `spp` (its passes' gathers add up to it); an adaptive
/// job's regular and never final before it ends.
pub(crate) fn new_film(
    width: u32,
    height: u32,
    spp: u32,
    adaptive: bool,
    staged_photons: bool,
    buckets: &[Bucket],
) -> JobFilm {
    match (adaptive, staged_photons) {
        (false, false) => JobFilm::new(TileGrid::of_buckets(width, height, buckets), Some(spp)),
        (false, true) => JobFilm::new(TileGrid::regular(width, height), Some(spp)),
        (true, _) => JobFilm::new(TileGrid::regular(width, height), None),
    }
}

/// Milliseconds of Unix time at `t` (0 before 1970).
pub(crate) fn unix_ms(t: std::time::SystemTime) -> u64 {
    t.duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// The `Instant` of a Unix time in milliseconds in the past (now, if it is not).
pub(crate) fn instant_of_unix_ms(ms: u64) -> Instant {
    let ago = unix_ms(std::time::SystemTime::now()).saturating_sub(ms);
    Instant::now()
        .checked_sub(Duration::from_millis(ago))
        .unwrap_or_else(Instant::now)
}

/// How long a job took, to its end (or until now while it runs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JobTimes {
    /// From its first assignment.
    pub running_s: f64,
    /// From its submission.
    pub elapsed_s: f64,
}

impl Job {
    /// Whether the film was let go ([`State::set_finished_films_bytes`], or a restart):
    /// it is then empty, which a job's film is not otherwise (submissions have pixels).
    /// The images on disk remain.
    pub fn film_released(&self) -> bool {
        self.film.released()
    }

    /// How long it took (or has taken so far).
    pub fn times(&self) -> JobTimes {
        if let Some(t) = self.times_recovered {
            return t;
        }
        let end = self.finished.unwrap_or_else(Instant::now);
        JobTimes {
            running_s: self
                .started
                .map_or(0.0, |s| end.duration_since(s).as_secs_f64()),
            elapsed_s: end.duration_since(self.submitted).as_secs_f64(),
        }
    }

    /// Bytes its film holds in memory.
    pub fn film_bytes(&self) -> u64 {
        self.film.resident_bytes()
    }

    /// A job just made (or remade at a restart): queued, no assets, nothing merged,
    /// sent or recovered; the caller sets what differs (state, assets, progress, plan,
    /// recovery).
    pub(crate) fn new(
        name: String,
        priority: i32,
        split: Split,
        description: SceneDescription,
        film: JobFilm,
        buckets: u32,
        samples_total: u64,
    ) -> Self {
        Self {
            name,
            priority,
            split,
            description: Arc::new(description),
            assets: AssetStore::default(),
            film,
            state: JobState::Queued,
            error: None,
            buckets,
            samples_total,
            samples_done: 0,
            submitted: Instant::now(),
            started: None,
            finished: None,
            writing: false,
            asset_bytes_sent: 0,
            blocks: Vec::new(),
            adaptive: None,
            estimated_error: None,
            recovery: Recovery::default(),
            in_flight: Vec::new(),
            buckets_recovered: 0,
            photons: None,
            photon_map: None,
            final_counters: None,
            times_recovered: None,
            write_retry: None,
        }
    }
}

/// A worker connection as the master keeps it.
#[derive(Debug)]
pub struct Node {
    /// What it reported at registration.
    pub report: NodeReport,
    /// Its last heartbeat.
    pub load: Load,
    /// Connected or not.
    pub state: NodeState,
    /// Messages for the connection task to send. `None` once the connection ended.
    pub outbox: Option<UnboundedSender<MasterToWorker>>,
    /// Jobs whose description this connection has received.
    pub known_jobs: BTreeSet<JobId>,
    /// Buckets merged from it.
    pub buckets_done: u64,
    /// Samples merged from it.
    pub samples_done: u64,
    /// Σ render time of its merged buckets, one thread each.
    pub render_ns: u128,
    /// Per job, the photon map last announced to it ([`MasterToWorker::PhotonMap`]): a
    /// worker keeps the latest few, so a map announced before another (an adaptive job
    /// shoots a pass again for the tiles of its next adaptive pass) is announced again.
    pub photon_maps: BTreeMap<JobId, rayfarm_core::AssetId>,
    /// Assets it asked for, waiting for its socket ([`State::next_asset`]).
    assets: assets::AssetQueue,
    /// When it last sent anything (the scheduler's `now`): silent for three heartbeats,
    /// it shows as [`NodeState::Lost`].
    last_heard: Duration,
}

impl Node {
    fn send(&self, msg: MasterToWorker) {
        if let Some(tx) = &self.outbox {
            // A closed outbox means the connection is ending; its lost event follows.
            let _ = tx.send(msg);
        }
    }
}

/// What a worker message asks of the connection, beyond state changes.
#[derive(Debug, PartialEq, Eq)]
pub enum Reply {
    /// Nothing more.
    Continue,
    /// The worker broke the protocol: tell it why and close.
    Close(String),
    /// Goodbye received: close cleanly.
    Goodbye,
}

/// Everything the master knows.
pub struct State {
    /// The bucket scheduler.
    pub sched: Scheduler,
    /// Jobs by id; never removed while the master runs (status lists them), but a
    /// finished job holds only its summary once its film is released.
    pub jobs: BTreeMap<JobId, Job>,
    /// Nodes by id; offline ones stay for the status table.
    pub nodes: BTreeMap<WorkerId, Node>,
    /// Jobs whose last bucket merged; the server writes their images.
    pub to_write: Vec<JobId>,
    /// Workers that declined a job, with their reasons (see `decline`); a worker that
    /// failed it is among them (see `job_failed`).
    declined: BTreeMap<JobId, BTreeMap<WorkerId, String>>,
    /// A job's first error on a worker and how many distinct workers it failed on.
    failed: BTreeMap<JobId, (String, u32)>,
    /// Distinct workers a job may fail on before it fails everywhere
    /// ([`DEFAULT_FAIL_AFTER_WORKERS`] unless set otherwise).
    fail_after_workers: u32,
    /// Time zero for the scheduler's `now`.
    epoch: Instant,
    /// How often workers heartbeat.
    heartbeat: Duration,
    last_job: u64,
    last_worker: u64,
    /// The data dir's writer; `None` for a state that keeps nothing on disk.
    writer: Option<Writer>,
    /// Blocks and samples per job on disk, as the writer counts them.
    synced: Option<crate::durable::Synced>,
    /// This master's incarnation: the epoch of every lease it grants.
    incarnation: u64,
    /// Jobs queued and not yet handed to the scheduler (waiting to be on disk), with
    /// their first buckets.
    unscheduled: HashMap<JobId, Vec<Bucket>>,
    /// Every lease this incarnation granted: its first holder, job and bucket index.
    leases: HashMap<LeaseId, (WorkerId, JobId, u32)>,
    /// Blocks of earlier incarnations merged while the scheduler still had their bucket
    /// pending, with their render seconds: the scheduler's next assignment of such a
    /// bucket is settled at once instead of being sent.
    adopted: HashMap<(JobId, Bucket), f64>,
    /// How many bytes of finished jobs' films stay in memory ([`FINISHED_FILMS_BYTES`]
    /// unless set otherwise).
    finished_films_bytes: u64,
    /// How many bytes live jobs may hold: their assets from submission, and from their
    /// start their film's worst case (every tile in memory at once). A job starts only
    /// when that fits beside the jobs started before it ([`State::set_memory_budget`]).
    memory_budget: u64,
    /// Jobs on disk waiting to start (for memory, or their turn), with the bytes their
    /// film may take.
    waiting: Vec<JobId>,
    /// Films' worst cases of the jobs started and not yet settled.
    reserved: HashMap<JobId, u64>,
    /// When the writer checkpoints a job's film.
    durability: crate::durable::Durability,
    /// Jobs queued and not yet on disk: nobody has been told of them.
    unconfirmed: BTreeSet<JobId>,
}

/// Finished jobs keep their films (for [`crate::server::Master::film`] and `rayfarm
/// report`'s time map) while these hold no more than this many bytes together, newest
/// first; older ones are released. A film costs 144 bytes a pixel (a 1080p frame 299 MB),
/// so a master that renders frame after frame would otherwise grow without bound. The
/// default of `finished_films_mib` ([`crate::config`]).
pub const FINISHED_FILMS_BYTES: u64 = 1 << 30;

/// A job that fails on this many distinct workers (its scene does not build there, a
/// render panics) is failed, with its first error: a poison job is not retried on worker
/// after worker, and one bad node does not fail a job. The default of
/// `fail_after_workers` ([`crate::config`]).
pub const DEFAULT_FAIL_AFTER_WORKERS: u32 = 2;

impl std::fmt::Debug for State {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("State")
            .field("jobs", &self.jobs.len())
            .field("nodes", &self.nodes.len())
            .finish()
    }
}

impl State {
    /// Empty state scheduling by `policy`, keeping nothing on disk. Leases live three
    /// heartbeats.
    pub fn new(heartbeat: Duration, policy: &str) -> Self {
        let policy = policy_by_name(policy).unwrap_or_else(|| {
            tracing::warn!("unknown policy {policy:?}; using the default");
            policy_by_name(crate::scheduler::POLICIES[0]).expect("the default exists")
        });
        Self {
            sched: Scheduler::new(heartbeat * 3, policy),
            jobs: BTreeMap::new(),
            nodes: BTreeMap::new(),
            to_write: Vec::new(),
            declined: BTreeMap::new(),
            failed: BTreeMap::new(),
            fail_after_workers: DEFAULT_FAIL_AFTER_WORKERS,
            epoch: Instant::now(),
            heartbeat,
            last_job: 0,
            last_worker: 0,
            writer: None,
            synced: None,
            incarnation: 1,
            unscheduled: HashMap::new(),
            leases: HashMap::new(),
            adopted: HashMap::new(),
            finished_films_bytes: FINISHED_FILMS_BYTES,
            memory_budget: u64::MAX,
            waiting: Vec::new(),
            reserved: HashMap::new(),
            durability: Default::default(),
            unconfirmed: BTreeSet::new(),
        }
    }

    /// This master's incarnation.
    pub fn incarnation(&self) -> u64 {
        self.incarnation
    }

    /// Sends a record to the data dir's writer.
    fn journal(&self, r: Record) {
        if let Some(w) = &self.writer {
            w.send(Entry::Record(r));
        }
    }

    /// Acknowledges a block to worker `id`: once what was journalled before is on disk.
    fn ack(&self, id: WorkerId, epoch: u64, lease: LeaseId) {
        let Some(to) = self.nodes.get(&id).and_then(|n| n.outbox.clone()) else {
            return;
        };
        match &self.writer {
            Some(w) => w.send(Entry::Ack { to, epoch, lease }),
            None => {
                let _ = to.send(MasterToWorker::BlockAck { epoch, lease });
            }
        }
    }

    /// Blocks until everything sent to the writer so far is on disk.
    pub fn flush(&self) {
        if let Some(w) = &self.writer {
            w.flush();
        }
    }

    /// The data dir's writer, to wait on outside the lock.
    pub(crate) fn writer(&self) -> Option<Writer> {
        self.writer.clone()
    }

    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// A photon bucket's batch: merged (kept for the pass's map) if the scheduler says so.
    fn photons_done(
        &mut self,
        id: WorkerId,
        lease: LeaseId,
        bucket: rayfarm_protocol::PhotonBucket,
        photons: &[u8],
        render_ns: u64,
        now: Duration,
    ) -> Reply {
        let as_bucket = bucket.as_bucket();
        match self
            .sched
            .on_block_done(id, lease, &as_bucket, render_ns as f64 * 1e-9, now)
        {
            Verdict::Merge { job, .. } => {
                let Some(stage) = self.jobs.get_mut(&job).and_then(|j| j.photons.as_mut()) else {
                    return Reply::Close(format!("photons for lease {lease} of a path-traced job"));
                };
                match stage.add_batch(bucket, photons, render_ns) {
                    Ok(()) => Reply::Continue,
                    Err(e) => Reply::Close(format!("photons for lease {lease}: {e}")),
                }
            }
            Verdict::Duplicate { .. } | Verdict::Unknown => Reply::Continue,
            Verdict::Mismatch { expected } => Reply::Close(format!(
                "photons for lease {lease} cover {as_bucket:?}, the lease is for {expected:?}"
            )),
        }
    }

    /// A photon job's stage ended (every bucket so far merged): after photons, the map
    /// becomes an asset and the pass's gather buckets are added; after a gather, the
    /// next pass's photon buckets. False when the job has no further stage.
    fn next_photon_stage(&mut self, job: JobId) -> bool {
        use crate::photon::Stage;
        let now = self.now();
        let threads = self.threads_connected();
        let Some(j) = self.jobs.get_mut(&job) else {
            return false;
        };
        let Some(stage) = j.photons.as_mut() else {
            return false;
        };
        let buckets = match stage.stage {
            Stage::Shooting => {
                let bytes = stage.finish_shooting();
                // The previous pass's map is read no more (unless a scene mesh has the
                // same bytes, which a map's header rules out).
                if let Some(old) = j.photon_map.take() {
                    j.assets.remove(&old);
                }
                j.photon_map = Some(j.assets.insert(bytes));
                stage.take_gather_buckets()
            }
            Stage::Gathering => {
                if !stage.finish_gathering() {
                    return false;
                }
                stage.photon_buckets(threads)
            }
        };
        tracing::debug!(%job, pass = stage.pass, stage = ?stage.stage, buckets = buckets.len(), "photon stage");
        j.buckets += buckets.len() as u32;
        // A new pass, before any of its gather blocks: recovery resumes from it (an
        // adaptive job's from its adaptive pass, journalled whole when it was planned).
        if !stage.is_adaptive() {
            self.journal_pass(job, &buckets);
        }
        self.sched.extend_job(job, buckets, now).is_some()
    }

    /// Cancels a job; returns its state afterwards, or `None` if unknown.
    pub fn cancel(&mut self, job: JobId) -> Option<JobState> {
        let state = self.jobs.get(&job)?.state;
        if !state.is_final() {
            self.end_job(job, JobState::Cancelled, None);
        }
        self.dispatch();
        Some(self.jobs[&job].state)
    }

    /// Ends a job that did not complete: withdraws its buckets and tells the workers.
    /// A job whose every bucket is merged (its images being written) has completed:
    /// nothing ends it now, neither a cancel nor a worker's failure.
    fn end_job(&mut self, job: JobId, state: JobState, error: Option<String>) {
        let Some(j) = self.jobs.get_mut(&job) else {
            return;
        };
        if j.state.is_final() || j.writing {
            return;
        }
        j.state = state;
        j.error = error.clone();
        j.finished = Some(Instant::now());
        j.assets = AssetStore::default();
        if j.film.has_tiles_on_disk() {
            // Its final tiles go with its files.
            j.film.release();
        }
        self.journal(Record::JobEnded { job, state, error });
        self.sched.cancel_job(job);
        self.drop_job_on_workers(job);
        self.settle(job);
    }

    /// Lets go of what a finished job no longer needs: the scheduler's record of it (its
    /// counters are kept), its leases and held-over blocks, and, beyond the budget of
    /// [`FINISHED_FILMS_BYTES`], the oldest finished films. Blocks that still arrive for
    /// it are acknowledged and dropped, as for any lease the master does not know.
    fn settle(&mut self, job: JobId) {
        let counters = self
            .sched
            .job(job)
            .map(|jb| (jb.counters().clone(), jb.merges().to_vec()));
        let Some(j) = self.jobs.get_mut(&job) else {
            return;
        };
        if counters.is_some() {
            j.final_counters = counters;
        }
        j.in_flight = Vec::new();
        self.sched.forget_job(job);
        self.leases.retain(|_, l| l.1 != job);
        self.adopted.retain(|k, _| k.0 != job);
        self.declined.remove(&job);
        self.failed.remove(&job);
        self.unscheduled.remove(&job);
        self.reserved.remove(&job);
        self.release_films();
        self.start_waiting();
    }

    /// Releases finished jobs' films, oldest first, until the rest fit the budget.
    fn release_films(&mut self) {
        let mut held: Vec<(Instant, JobId, u64)> = self
            .jobs
            .iter()
            .filter(|(_, j)| j.state.is_final() && !j.writing && !j.film_released())
            .map(|(&id, j)| (j.finished.unwrap_or(j.submitted), id, j.film_bytes()))
            .collect();
        held.sort_by(|a, b| b.0.cmp(&a.0).then(b.1.cmp(&a.1)));
        let mut kept = 0u64;
        for (_, id, bytes) in held {
            kept = kept.saturating_add(bytes);
            if kept > self.finished_films_bytes {
                self.jobs.get_mut(&id).expect("listed above").film.release();
            }
        }
    }

    /// Sets how many distinct workers a job may fail on before it fails
    /// ([`DEFAULT_FAIL_AFTER_WORKERS`]; at least 1).
    pub fn set_fail_after_workers(&mut self, workers: u32) {
        self.fail_after_workers = workers.max(1);
    }

    /// Sets the budget of finished films ([`FINISHED_FILMS_BYTES`]) and applies it.
    pub fn set_finished_films_bytes(&mut self, bytes: u64) {
        self.finished_films_bytes = bytes;
        self.release_films();
    }

    fn drop_job_on_workers(&mut self, job: JobId) {
        for n in self.nodes.values_mut() {
            n.photon_maps.remove(&job);
            n.assets.drop_job(job);
            if n.known_jobs.remove(&job) {
                n.send(MasterToWorker::DropJob { job });
            }
        }
    }

    /// Marks a job whose images were written (or failed to be).
    pub fn images_written(&mut self, job: JobId, result: Result<crate::output::Written, String>) {
        if let Some(j) = self.jobs.get_mut(&job) {
            let written = j.writing;
            j.writing = false;
            match result {
                Ok(w) => {
                    j.state = JobState::Done;
                    j.error = None;
                    j.estimated_error.get_or_insert(w.estimate);
                    // Its tiles in the data dir go with its files: what is kept of the
                    // film is the copy the writing made, within the finished budget.
                    let fits = j.film.full_bytes() <= self.finished_films_bytes;
                    match w.film {
                        Some(f) => j.film = JobFilm::kept(f),
                        None if fits && !j.film.has_tiles_on_disk() => {
                            j.film = JobFilm::kept(j.film.held().clone());
                        }
                        None => j.film.release(),
                    }
                }
                Err(e) => {
                    // Its film is whole (in memory and the data dir): writing is tried
                    // again, and the job waits complete meanwhile (a full disk loses no
                    // rendered job).
                    tracing::error!(%job, "writing the image: {e}; trying again in {WRITE_RETRY:?}");
                    j.error = Some(format!("writing the image: {e} (trying again)"));
                    j.write_retry = Some(Instant::now() + WRITE_RETRY);
                    j.writing = written;
                    return;
                }
            }
            let (state, error) = (j.state, j.error.clone());
            self.journal(Record::JobEnded { job, state, error });
            if written {
                self.settle(job);
            }
        }
    }

    /// Carries out the scheduler's outputs.
    fn dispatch(&mut self) {
        while let Some(out) = self.sched.poll() {
            match out {
                Output::Assign(a) => {
                    self.leases.insert(a.lease, (a.worker, a.job, a.index));
                    if let Some(secs) = self.adopted.remove(&(a.job, a.bucket)) {
                        // Its block is merged already (held through a restart): settle
                        // the lease at once and give the worker its slot back.
                        let now = self.now();
                        let v = self
                            .sched
                            .on_block_done(a.worker, a.lease, &a.bucket, secs, now);
                        debug_assert!(matches!(v, Verdict::Merge { .. }), "{v:?}");
                        self.sched.on_bucket_requested(a.worker, 1, now);
                        continue;
                    }
                    self.journal(Record::LeaseGranted {
                        job: a.job,
                        epoch: self.incarnation,
                        lease: a.lease,
                        bucket: a.bucket,
                    });
                    let (Some(j), Some(n)) =
                        (self.jobs.get_mut(&a.job), self.nodes.get_mut(&a.worker))
                    else {
                        continue;
                    };
                    if j.started.is_none() {
                        j.started = Some(Instant::now());
                        j.state = JobState::Running;
                    }
                    if n.known_jobs.insert(a.job) {
                        n.send(MasterToWorker::Job {
                            job: a.job,
                            description: Box::new((*j.description).clone()),
                        });
                    }
                    match (&j.photons, j.photon_map) {
                        (Some(p), _) if p.stage == crate::photon::Stage::Shooting => {
                            n.send(MasterToWorker::Photons {
                                lease: a.lease,
                                job: a.job,
                                bucket: rayfarm_protocol::PhotonBucket::from_bucket(&a.bucket),
                            });
                            continue;
                        }
                        (Some(p), Some(id)) if n.photon_maps.insert(a.job, id) != Some(id) => {
                            n.send(MasterToWorker::PhotonMap {
                                job: a.job,
                                pass: p.pass,
                                id,
                            });
                        }
                        _ => {}
                    }
                    n.send(MasterToWorker::Assign {
                        lease: a.lease,
                        job: a.job,
                        bucket: a.bucket,
                    });
                }
                Output::Expired {
                    worker,
                    lease,
                    job,
                    index,
                } => {
                    tracing::info!(%worker, %lease, %job, index, "lease expired; bucket requeued");
                }
                Output::Shrink {
                    worker,
                    lease,
                    rows_end,
                } => {
                    if let Some(n) = self.nodes.get(&worker) {
                        n.send(MasterToWorker::Shrink { lease, rows_end });
                    }
                }
                Output::Cancel { worker, lease } => {
                    if let Some(n) = self.nodes.get(&worker) {
                        n.send(MasterToWorker::Cancel { lease });
                    }
                }
                Output::JobComplete(job) => {
                    if self.next_photon_stage(job) || self.next_pass(job) {
                        continue;
                    }
                    if let Some(j) = self.jobs.get_mut(&job) {
                        if let Some(p) = &j.photons {
                            let f = p.figures;
                            tracing::info!(%job, passes = p.pass + 1, emitted = f.emitted,
                                stored = f.stored, wire_bytes = f.wire_bytes,
                                shoot_s = f.shoot_ns as f64 * 1e-9,
                                max_map_bytes = f.max_map_bytes, "photon figures");
                        }
                        j.finished = Some(Instant::now());
                        // `image_estimate`'s rule: the plan's, else the pixel variance's,
                        // which the images' writing reads out of the film (it need not
                        // be in memory).
                        j.estimated_error = j.adaptive.as_ref().and_then(Plan::estimate);
                        j.writing = true;
                        j.assets = AssetStore::default();
                        self.to_write.push(job);
                    }
                    self.drop_job_on_workers(job);
                }
            }
        }
    }

    /// An adaptive job's pass ended (every bucket so far merged): plans the next from
    /// its film and adds it to the job. False when the job is not adaptive or every
    /// tile has stopped: the job is complete.
    fn next_pass(&mut self, job: JobId) -> bool {
        let now = self.now();
        let threads = self.threads_connected();
        let Some(j) = self.jobs.get_mut(&job) else {
            return false;
        };
        let Some(plan) = j.adaptive.as_mut() else {
            return false;
        };
        let pass = match plan.next_pass(j.film.held()) {
            Ok(pass) if !pass.is_empty() => pass,
            Ok(_) => return false,
            Err(e) => {
                // The plan was made for this film; a mismatch is a bug, not bad input.
                tracing::error!(%job, "adaptive plan: {e}");
                return false;
            }
        };
        let buckets = match j.photons.as_mut() {
            Some(p) => p.plan_adaptive_pass(&pass, threads),
            None => split::adaptive_pass(pass),
        };
        j.buckets += buckets.len() as u32;
        j.samples_total = plan.samples_planned();
        let progress = plan.progress();
        tracing::info!(%job, pass = progress.pass, converged = progress.converged,
            capped = progress.capped, tiles = progress.tiles, spp_max = progress.spp_max,
            "adaptive pass");
        // Before any of its blocks: recovery resumes from the latest pass journalled.
        self.journal_pass(job, &buckets);
        self.sched.extend_job(job, buckets, now).is_some()
    }
}
