//! The awake state: one connection's worth of work with a master.
//!
//! A [`Session`] owns the handshake and registration, asset fetching, per-job scene
//! builds, heartbeats and progress reports, and the answers to shrink and cancel. What
//! outlives it (leases still rendering, built scenes, unacknowledged blocks) is in
//! [`Holdings`]: a new session sends the held blocks again first, then asks only for
//! the slots the held leases leave free. Rendering is the pool's; the asset files are
//! the cache's.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use futures::{SinkExt, StreamExt};
use rayfarm_core::{AssetId, AssetStore, Bucket};
use rayfarm_protocol::handshake::{self, HandshakeError};
use rayfarm_protocol::tls::BoxStream;
use rayfarm_protocol::{
    DEFAULT_MAX_FRAME, FrameCodec, JobId, LeaseId, LeaseProgress, MasterToWorker, PhotonBucket,
    Role, WorkerToMaster,
};
use tokio::net::TcpStream;
use tokio::sync::{mpsc, watch};
use tokio_util::codec::Framed;

use crate::cache::AssetCache;
use crate::counting::Counting;
use crate::daemon::{Worker, WorkerError};
use crate::holdings::{Held, Holdings, JobSlot, Key};
use crate::pool::{Control, Done, Pool, Task};
use crate::render::BuiltScene;
use crate::sysreport::SysProbe;

/// Why a worker without a key stops at once.
const NO_KEY: &str = "no worker key: pass --key-file or set RAYFARM_KEY_FILE \
                      (the master writes worker.key in its data dir)";

/// How a session ended.
pub(crate) enum End {
    /// Drained and said goodbye: the daemon exits.
    Drained,
    /// The connection broke or the master closed it: reconnect.
    Lost(String),
}

/// A photon bucket shot on a blocking thread, on its way back to the session.
struct Shot {
    session: u64,
    lease: LeaseId,
    job: JobId,
    bucket: PhotonBucket,
    result: Result<Vec<u8>, String>,
    render_ns: u64,
}

/// Where finished scene builds report: the job and the scene or the build error.
type BuiltTx = mpsc::UnboundedSender<(JobId, Result<Arc<dyn BuiltScene>, String>)>;

type Conn = Framed<Counting<BoxStream>, FrameCodec<MasterToWorker, WorkerToMaster>>;

/// How long the master may take to welcome and register us.
const HANDSHAKE_PATIENCE: Duration = Duration::from_secs(10);

/// How long a drain waits for the acknowledgement of its last blocks.
const ACK_PATIENCE: Duration = Duration::from_secs(5);

/// One connection's worth of state.
pub(crate) struct Session<'a> {
    /// This session's number: tells its leases from those held over.
    no: u64,
    /// The master's incarnation, from `Registered`: every lease of this session has it.
    epoch: u64,
    worker: &'a Worker,
    cache: &'a AssetCache,
    pool: &'a Pool,
    /// When the daemon started, for the first-block figure.
    start: Instant,
    held: &'a mut Holdings,
    draining: bool,
    /// Paused by good manners (`crate::manners`): holds nothing, asks for nothing.
    paused: bool,
    /// Buckets asked for and not yet assigned, so a resume asks only for the rest.
    owed: u32,
    /// Jobs this worker declined (not enough memory) or failed (the build or a render
    /// failed or panicked): their assignments go back.
    declined: BTreeSet<JobId>,
    /// When the render threads emptied during a drain (acknowledgements awaited since).
    drained_at: Option<Instant>,
    /// Photon buckets being shot, by lease (a photon bucket is short and not stoppable:
    /// a cancelled one is forgotten here and its result dropped).
    photon_leases: BTreeMap<LeaseId, JobId>,
    /// Where shot photon buckets report; set when the session starts.
    shots: Option<mpsc::UnboundedSender<Shot>>,
}

impl<'a> Session<'a> {
    /// Session number `no` of `worker`, feeding `pool`.
    pub(crate) fn new(
        no: u64,
        worker: &'a Worker,
        cache: &'a AssetCache,
        pool: &'a Pool,
        start: Instant,
        held: &'a mut Holdings,
    ) -> Self {
        Self {
            no,
            epoch: 0,
            worker,
            cache,
            pool,
            start,
            held,
            draining: false,
            paused: false,
            owed: 0,
            declined: BTreeSet::new(),
            drained_at: None,
            photon_leases: BTreeMap::new(),
            shots: None,
        }
    }

    /// Talks to the master on `socket` until it goes away, or a drain ends.
    pub(crate) async fn run(
        &mut self,
        socket: TcpStream,
        probe: &mut SysProbe,
        done_rx: &mut mpsc::UnboundedReceiver<Done>,
        drain: &mut watch::Receiver<bool>,
    ) -> Result<End, WorkerError> {
        let _ = socket.set_nodelay(true);
        let cfg = &self.worker.config;
        let link = rayfarm_protocol::tls::link(cfg.tls_pin, cfg.insecure_plaintext)
            .map_err(|e| WorkerError::Refused(e.into()))?;
        let stream: BoxStream = match link {
            None => Box::new(socket),
            Some(pin) => match rayfarm_protocol::tls::connect(socket, pin).await {
                Ok(s) => Box::new(s),
                // A certificate that is not the pinned one, or a master without TLS:
                // another try meets the same.
                Err(e) if e.kind() == std::io::ErrorKind::InvalidData => {
                    let master = &cfg.master;
                    return Err(WorkerError::Refused(format!("TLS to {master}: {e}")));
                }
                Err(e) => return Ok(End::Lost(format!("TLS: {e}"))),
            },
        };
        let socket = Counting {
            inner: stream,
            stats: self.worker.stats.clone(),
        };
        self.session(socket, probe, done_rx, drain).await
    }

    async fn session(
        &mut self,
        socket: Counting<BoxStream>,
        probe: &mut SysProbe,
        done_rx: &mut mpsc::UnboundedReceiver<Done>,
        drain: &mut watch::Receiver<bool>,
    ) -> Result<End, WorkerError> {
        let worker = self.worker;
        let cfg = &worker.config;
        let threads = cfg.threads.max(1) as u32;
        let name = if cfg.name.is_empty() {
            "worker"
        } else {
            &cfg.name
        };
        let Some(key) = &cfg.key else {
            return Err(WorkerError::Refused(NO_KEY.into()));
        };
        let hs = match handshake::offer(socket, Role::Worker, name, key).await {
            Ok(hs) => hs,
            Err(HandshakeError::Refused(m)) => return Err(WorkerError::Refused(m)),
            Err(e @ (HandshakeError::Wire(_) | HandshakeError::Busy(_))) => {
                return Ok(End::Lost(e.to_string()));
            }
        };
        let mut conn: Conn = hs.map_codec(|_| FrameCodec::new(DEFAULT_MAX_FRAME));
        let report = probe.report(&cfg.name, threads);
        if let Err(e) = conn.send(WorkerToMaster::Register(report)).await {
            return Ok(End::Lost(e.to_string()));
        }
        let registered = match tokio::time::timeout(HANDSHAKE_PATIENCE, conn.next()).await {
            Ok(r) => r,
            Err(_) => return Ok(End::Lost("not registered in time".into())),
        };
        let heartbeat = match registered {
            Some(Ok(MasterToWorker::Registered {
                worker,
                heartbeat_ms,
                epoch,
            })) => {
                tracing::info!(%worker, epoch, master = %cfg.master, threads, cpu_limit = cfg.cpu_limit, "registered");
                self.epoch = epoch;
                let status = crate::notify::Notice::Status(format!(
                    "registered with {} as {worker}",
                    cfg.master
                ));
                cfg.notify.tell(&[crate::notify::Notice::Ready, status]);
                Duration::from_millis(heartbeat_ms.max(50) as u64)
            }
            Some(Ok(other)) => return Ok(End::Lost(format!("expected Registered, got {other:?}"))),
            Some(Err(e)) => return Ok(End::Lost(e.to_string())),
            None => return Ok(End::Lost("closed before registering us".into())),
        };
        self.worker.stats.sessions.fetch_add(1, Ordering::Relaxed);
        // Blocks held from before first, oldest lease first.
        let keep: BTreeSet<JobId> = self.held.in_pool.values().map(|h| h.job).collect();
        self.held.jobs.retain(|job, _| keep.contains(job));
        let mut out = Vec::new();
        let keys: Vec<Key> = self.held.unacked.keys().copied().collect();
        for key in keys {
            match self.held.message(key) {
                Some(m) => out.push(m),
                None => self.held.acked(key),
            }
        }
        if !out.is_empty() {
            tracing::info!(blocks = out.len(), "delivering held blocks");
            let stats = &self.worker.stats;
            stats
                .blocks_resent
                .fetch_add(out.len() as u64, Ordering::Relaxed);
        }
        // Keep one bucket more than the threads can render, so none waits on a round
        // trip; leases held over from before take their share.
        let mut pause = worker.pause.clone();
        if pause.borrow_and_update().is_some() {
            self.paused = true;
        } else {
            let free = (threads + 1).saturating_sub(self.held.in_pool.len() as u32);
            self.refill(free, &mut out);
        }
        let (built_tx, mut built_rx) = mpsc::unbounded_channel();
        let (shot_tx, mut shot_rx) = mpsc::unbounded_channel();
        self.shots = Some(shot_tx);
        let mut beat = tokio::time::interval(heartbeat);
        beat.tick().await;
        let mut progress =
            tokio::time::interval(cfg.progress_interval.max(Duration::from_millis(1)));
        progress.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        if *drain.borrow() {
            self.start_drain(&mut out);
        }
        loop {
            for m in out.drain(..) {
                if let Err(e) = conn.feed(m).await {
                    return Ok(End::Lost(e.to_string()));
                }
            }
            if let Err(e) = conn.flush().await {
                return Ok(End::Lost(e.to_string()));
            }
            if self.draining && self.held.in_pool.is_empty() && self.photon_leases.is_empty() {
                let since = *self.drained_at.get_or_insert_with(Instant::now);
                if self.held.unacked.is_empty() || since.elapsed() > ACK_PATIENCE {
                    if !self.held.unacked.is_empty() {
                        tracing::warn!(
                            blocks = self.held.unacked.len(),
                            "leaving without the master's acknowledgement of these blocks"
                        );
                    }
                    let _ = conn.send(WorkerToMaster::Goodbye).await;
                    let _ = conn.close().await;
                    tracing::info!("drained; goodbye");
                    return Ok(End::Drained);
                }
            }
            tokio::select! {
                msg = conn.next() => match msg {
                    Some(Ok(m)) => {
                        if let Some(end) = self.on_message(m, &mut out, &built_tx) {
                            return Ok(end);
                        }
                    }
                    Some(Err(e)) => return Ok(End::Lost(e.to_string())),
                    None => return Ok(End::Lost("the master closed the connection".into())),
                },
                Some(done) = done_rx.recv() => self.on_done(done, &mut out),
                Some((job, result)) = built_rx.recv() => self.on_built(job, result, &mut out),
                Some(shot) = shot_rx.recv() => self.on_shot(shot, &mut out),
                _ = beat.tick() => out.push(WorkerToMaster::Heartbeat(probe.load())),
                _ = progress.tick() => out.extend(self.progress()),
                Ok(()) = pause.changed() => {
                    let now = pause.borrow_and_update().clone();
                    match now {
                        Some(why) if !self.paused => self.start_pause(&why, &mut out),
                        None if self.paused => self.resume(threads, &mut out),
                        _ => {}
                    }
                }
                r = drain.changed(), if !self.draining => {
                    if r.is_ok() {
                        self.start_drain(&mut out);
                    }
                }
            }
        }
    }

    /// Hands back every lease of this session not yet on a render thread; drops queued
    /// leases held over from before (the master has requeued them).
    fn start_drain(&mut self, out: &mut Vec<WorkerToMaster>) {
        tracing::info!("draining: returning queued buckets, finishing the rest");
        self.draining = true;
        let mut leases = Vec::new();
        for t in self.pool.take_queued(|_| true) {
            let key = (t.session, t.lease);
            if self
                .held
                .in_pool
                .remove(&key)
                .is_some_and(|h| h.session == self.no)
            {
                leases.push(t.lease);
            }
        }
        for slot in self.held.jobs.values_mut() {
            leases.extend(slot.waiting.drain(..).map(|(l, _)| l));
            leases.extend(slot.photons_waiting.drain(..).map(|(l, _)| l));
        }
        if !leases.is_empty() {
            out.push(WorkerToMaster::Return { leases });
        }
    }

    /// Good manners say stop: every lease goes back at once, queued or running (a
    /// running bucket is abandoned at its next row), and nothing is asked for.
    fn start_pause(&mut self, why: &crate::manners::PauseReason, out: &mut Vec<WorkerToMaster>) {
        tracing::info!("paused ({why}): handing back every lease");
        self.paused = true;
        let no = self.no;
        self.pool.take_queued(|t| t.session == no);
        let mut leases: Vec<LeaseId> = Vec::new();
        for ((epoch, lease), held) in std::mem::take(&mut self.held.in_pool) {
            held.control.cancel();
            // A lease of an earlier master incarnation means nothing to this one.
            if epoch == self.epoch {
                leases.push(lease);
            }
        }
        // A photon bucket being shot cannot stop; it is forgotten and its result dropped.
        leases.extend(std::mem::take(&mut self.photon_leases).into_keys());
        for slot in self.held.jobs.values_mut() {
            leases.extend(slot.waiting.drain(..).map(|(l, _)| l));
            leases.extend(slot.photons_waiting.drain(..).map(|(l, _)| l));
        }
        if !leases.is_empty() {
            out.push(WorkerToMaster::Return { leases });
        }
    }

    /// Rendering is allowed again: ask for what the threads can take.
    fn resume(&mut self, threads: u32, out: &mut Vec<WorkerToMaster>) {
        tracing::info!("resumed");
        self.paused = false;
        let held = (self.held.in_pool.len() + self.photon_leases.len()) as u32
            + self
                .held
                .jobs
                .values()
                .map(|s| (s.waiting.len() + s.photons_waiting.len()) as u32)
                .sum::<u32>();
        self.refill((threads + 1).saturating_sub(held + self.owed), out);
    }

    /// One lease left our hands: ask for another, unless draining or paused.
    fn refill(&mut self, n: u32, out: &mut Vec<WorkerToMaster>) {
        if !self.draining && !self.paused && n > 0 {
            self.owed += n;
            out.push(WorkerToMaster::Request { count: n });
        }
    }

    /// Declines `job` when its scene would not fit here: tells the master why, hands
    /// back its leases and asks for as many elsewhere. True when declined.
    fn decline_if_too_big(&mut self, job: JobId, out: &mut Vec<WorkerToMaster>) -> bool {
        let Some(slot) = self.held.jobs.get(&job) else {
            return false;
        };
        let needed = crate::manners::scene_memory_estimate(crate::manners::scene_size(
            &slot.description,
            &slot.assets,
        ));
        let available = crate::activity::available_memory().unwrap_or(u64::MAX);
        let cap = self.worker.live.borrow().max_memory;
        let Some(reason) = crate::manners::memory_refusal(needed, available, cap) else {
            return false;
        };
        tracing::warn!(%job, "declining the job: {reason}");
        let slot = self.held.jobs.remove(&job).expect("present");
        self.declined.insert(job);
        out.push(WorkerToMaster::JobDeclined { job, reason });
        let leases: Vec<LeaseId> = (slot.waiting.iter().map(|&(l, _)| l))
            .chain(slot.photons_waiting.iter().map(|&(l, _)| l))
            .collect();
        if !leases.is_empty() {
            let n = leases.len() as u32;
            out.push(WorkerToMaster::Return { leases });
            self.refill(n, out);
        }
        true
    }

    /// `job` failed here (its scene did not build, a photon map did not load, a render
    /// panicked): tells the master why, once, and gives up the job as a decline does:
    /// its running buckets are abandoned, every lease of it handed back, its later
    /// assignments returned. The master decides whether it fails everywhere.
    fn fail_job(&mut self, job: JobId, error: String, out: &mut Vec<WorkerToMaster>) {
        if !self.declined.insert(job) {
            return;
        }
        tracing::error!(%job, "the job failed here: {error}");
        out.push(WorkerToMaster::JobFailed { job, error });
        let mut leases = Vec::new();
        if let Some(slot) = self.held.jobs.remove(&job) {
            leases.extend(slot.waiting.iter().map(|&(l, _)| l));
            leases.extend(slot.photons_waiting.iter().map(|&(l, _)| l));
        }
        self.photon_leases.retain(|&lease, j| {
            let keep = *j != job;
            if !keep {
                leases.push(lease);
            }
            keep
        });
        self.pool.take_queued(|t| t.job == job);
        let epoch = self.epoch;
        self.held.in_pool.retain(|&(e, lease), held| {
            let keep = held.job != job;
            if !keep {
                held.control.cancel();
                // A lease of an earlier master incarnation means nothing to this one.
                if e == epoch {
                    leases.push(lease);
                }
            }
            keep
        });
        self.held.drop_job_blocks(job);
        if !leases.is_empty() {
            let n = leases.len() as u32;
            out.push(WorkerToMaster::Return { leases });
            self.refill(n, out);
        }
    }

    fn on_message(
        &mut self,
        msg: MasterToWorker,
        out: &mut Vec<WorkerToMaster>,
        built_tx: &BuiltTx,
    ) -> Option<End> {
        match msg {
            MasterToWorker::Registered { .. } => return Some(End::Lost("registered twice".into())),
            MasterToWorker::Job { job, description } => {
                if self
                    .held
                    .jobs
                    .get(&job)
                    .is_some_and(|s| s.scene.is_some() && *s.description == *description)
                {
                    // Built before a reconnection: nothing to fetch or build.
                    return None;
                }
                let mut slot = JobSlot {
                    description: Arc::new(*description),
                    assets: AssetStore::default(),
                    missing: BTreeSet::new(),
                    scene: None,
                    waiting: Vec::new(),
                    maps_pending: BTreeSet::new(),
                    maps_ready: Vec::new(),
                    photons_waiting: Vec::new(),
                };
                for id in &slot.description.assets {
                    match self.cache.get(id) {
                        Some(bytes) => {
                            slot.assets
                                .insert_verified(*id, bytes)
                                .expect("cache re-hashes");
                        }
                        None => {
                            slot.missing.insert(*id);
                        }
                    }
                }
                if !slot.missing.is_empty() {
                    out.push(WorkerToMaster::AssetRequest {
                        job,
                        ids: slot.missing.iter().copied().collect(),
                    });
                }
                self.held.jobs.insert(job, slot);
                self.maybe_build(job, built_tx, out);
            }
            MasterToWorker::Asset { id, bytes } => {
                self.worker
                    .stats
                    .asset_bytes_received
                    .fetch_add(bytes.len() as u64, Ordering::Relaxed);
                if AssetId::of(&bytes) != id {
                    return Some(End::Lost(format!(
                        "asset {} arrived with the wrong bytes",
                        id.to_hex()
                    )));
                }
                if let Err(e) = self.cache.put(&id, &bytes) {
                    tracing::warn!(dir = %self.cache.dir().display(), "cannot cache asset: {e}");
                }
                let mut waiting = Vec::new();
                let mut maps = Vec::new();
                for (job, slot) in &mut self.held.jobs {
                    if slot.missing.remove(&id) {
                        slot.assets
                            .insert_verified(id, bytes.clone())
                            .expect("hash checked");
                        waiting.push(*job);
                    }
                    if slot.maps_pending.remove(&id) {
                        maps.push(*job);
                    }
                }
                for job in waiting {
                    self.maybe_build(job, built_tx, out);
                }
                for job in maps {
                    self.take_map(job, bytes.clone(), out);
                }
            }
            MasterToWorker::Assign { lease, job, bucket } => {
                self.owed = self.owed.saturating_sub(1);
                if self.draining || self.paused || self.declined.contains(&job) {
                    out.push(WorkerToMaster::Return {
                        leases: vec![lease],
                    });
                    if self.declined.contains(&job) {
                        self.refill(1, out);
                    }
                    return None;
                }
                match self.held.jobs.get_mut(&job) {
                    Some(slot) => match &slot.scene {
                        Some(scene) if slot.maps_pending.is_empty() => {
                            let scene = scene.clone();
                            self.push(lease, job, bucket, scene);
                        }
                        _ => slot.waiting.push((lease, bucket)),
                    },
                    None => {
                        return Some(End::Lost(format!(
                            "bucket for job {job}, which we were never sent"
                        )));
                    }
                }
            }
            MasterToWorker::DropJob { job } => {
                let mut freed = 0;
                if let Some(slot) = self.held.jobs.remove(&job) {
                    freed += slot.waiting.len() as u32 + slot.photons_waiting.len() as u32;
                }
                self.photon_leases.retain(|_, j| {
                    let keep = *j != job;
                    freed += u32::from(!keep);
                    keep
                });
                // Queued buckets are taken back, running ones abandoned at their next row:
                // the master would ignore their blocks.
                self.pool.take_queued(|t| t.job == job);
                self.held.drop_job_blocks(job);
                self.held.in_pool.retain(|_, held| {
                    let keep = held.job != job;
                    if !keep {
                        held.control.cancel();
                        freed += 1;
                    }
                    keep
                });
                self.refill(freed, out);
            }
            MasterToWorker::Shrink { lease, rows_end } => self.on_shrink(lease, rows_end, out),
            MasterToWorker::Cancel { lease } => self.on_cancel(lease, out),
            MasterToWorker::BlockAck { epoch, lease } => self.held.acked((epoch, lease)),
            MasterToWorker::Error { message } => {
                return Some(End::Lost(format!(
                    "the master closed the connection: {message}"
                )));
            }
            MasterToWorker::Photons { lease, job, bucket } => {
                self.owed = self.owed.saturating_sub(1);
                if self.draining || self.paused || self.declined.contains(&job) {
                    out.push(WorkerToMaster::Return {
                        leases: vec![lease],
                    });
                    if self.declined.contains(&job) {
                        self.refill(1, out);
                    }
                    return None;
                }
                let Some(slot) = self.held.jobs.get_mut(&job) else {
                    return Some(End::Lost(format!(
                        "photon bucket for job {job}, which we were never sent"
                    )));
                };
                match &slot.scene {
                    Some(scene) => {
                        let scene = scene.clone();
                        self.shoot(lease, job, bucket, scene);
                    }
                    None => slot.photons_waiting.push((lease, bucket)),
                }
            }
            MasterToWorker::PhotonMap { job, pass, id } => {
                // A dropped job's map: nothing to do (None goes on with the session).
                let slot = self.held.jobs.get_mut(&job)?;
                tracing::debug!(%job, pass, map = %id.to_hex(), "photon map announced");
                match self.cache.get(&id) {
                    Some(bytes) => self.take_map(job, bytes.to_vec(), out),
                    None => {
                        if slot.maps_pending.insert(id) {
                            out.push(WorkerToMaster::AssetRequest { job, ids: vec![id] });
                        }
                    }
                }
            }
        }
        None
    }

    /// Shoots a photon bucket on a blocking thread; [`Session::on_shot`] sends the result.
    fn shoot(
        &mut self,
        lease: LeaseId,
        job: JobId,
        bucket: PhotonBucket,
        scene: Arc<dyn BuiltScene>,
    ) {
        let Some(tx) = self.shots.clone() else {
            return;
        };
        self.photon_leases.insert(lease, job);
        let session = self.no;
        tokio::task::spawn_blocking(move || {
            let start = Instant::now();
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                scene.shoot_photons(bucket.pass, bucket.start..bucket.end)
            }))
            .unwrap_or_else(|p| {
                Err(format!(
                    "shooting photons panicked: {}",
                    crate::pool::panic_message(&*p)
                ))
            });
            let _ = tx.send(Shot {
                session,
                lease,
                job,
                bucket,
                result,
                render_ns: start.elapsed().as_nanos() as u64,
            });
        });
    }

    fn on_shot(&mut self, shot: Shot, out: &mut Vec<WorkerToMaster>) {
        if shot.session != self.no || self.photon_leases.remove(&shot.lease).is_none() {
            // An old session's, or cancelled (the slot was refilled then).
            return;
        }
        self.refill(1, out);
        match shot.result {
            Ok(photons) if self.held.jobs.contains_key(&shot.job) => {
                out.push(WorkerToMaster::PhotonsDone {
                    lease: shot.lease,
                    bucket: shot.bucket,
                    photons,
                    render_ns: shot.render_ns,
                });
            }
            Ok(_) => {}
            Err(error) => self.fail_job(shot.job, error, out),
        }
    }

    /// A photon map's bytes arrived (or were cached): load it into the job's scene, or
    /// keep it until the scene is built; release the buckets that waited for it.
    fn take_map(&mut self, job: JobId, bytes: Vec<u8>, out: &mut Vec<WorkerToMaster>) {
        let Some(slot) = self.held.jobs.get_mut(&job) else {
            return;
        };
        let Some(scene) = slot.scene.clone() else {
            slot.maps_ready.push(bytes);
            return;
        };
        if let Err(error) = scene.load_photons(&bytes) {
            self.fail_job(job, format!("cannot load a photon map: {error}"), out);
            return;
        }
        if slot.maps_pending.is_empty() {
            let waiting = std::mem::take(&mut slot.waiting);
            for (lease, bucket) in waiting {
                self.push(lease, job, bucket, scene.clone());
            }
        }
    }

    fn push(&mut self, lease: LeaseId, job: JobId, bucket: Bucket, scene: Arc<dyn BuiltScene>) {
        let control = Arc::new(Control::new(&bucket));
        self.held.in_pool.insert(
            (self.epoch, lease),
            Held {
                job,
                bucket,
                session: self.no,
                control: control.clone(),
            },
        );
        // The pool's tag is the epoch: with the lease id, unique across master restarts.
        self.pool.push(Task {
            session: self.epoch,
            lease,
            job,
            bucket,
            scene,
            control,
        });
    }

    /// Takes `lease` out of a job's waiting list (its scene is not built yet).
    fn take_waiting(&mut self, lease: LeaseId) -> Option<Bucket> {
        self.held.jobs.values_mut().find_map(|slot| {
            let i = slot.waiting.iter().position(|(l, _)| *l == lease)?;
            Some(slot.waiting.remove(i).1)
        })
    }

    /// Takes `lease` out of a job's waiting photon buckets.
    fn take_waiting_photons(&mut self, lease: LeaseId) -> bool {
        self.held.jobs.values_mut().any(|slot| {
            let i = slot.photons_waiting.iter().position(|(l, _)| *l == lease);
            i.map(|i| slot.photons_waiting.remove(i)).is_some()
        })
    }

    /// Takes `lease` out of the pool's queue, if no thread has started it.
    fn take_queued(&mut self, lease: LeaseId) -> bool {
        let epoch = self.epoch;
        let taken = !self
            .pool
            .take_queued(|t| t.session == epoch && t.lease == lease)
            .is_empty();
        if taken {
            self.held.in_pool.remove(&(epoch, lease));
        }
        taken
    }

    /// Answers `Shrink`: see `docs/protocol.md`. A lease this session never held, or
    /// has forgotten, gets no answer (the master has its block or never leased it here).
    fn on_shrink(&mut self, lease: LeaseId, rows_end: u32, out: &mut Vec<WorkerToMaster>) {
        if self.photon_leases.contains_key(&lease) {
            // A photon bucket is one row: it ends where it ends.
            out.push(WorkerToMaster::Shrunk { lease, rows_end: 1 });
            return;
        }
        let not_started = self.take_waiting(lease).or_else(|| {
            let bucket = self.held.in_pool.get(&(self.epoch, lease))?.bucket;
            self.take_queued(lease).then_some(bucket)
        });
        if let Some(bucket) = not_started {
            out.push(WorkerToMaster::Shrunk {
                lease,
                rows_end: bucket.rect.y0,
            });
            self.refill(1, out);
            return;
        }
        let key = (self.epoch, lease);
        let (rows_end, ended) = if let Some(held) = self.held.in_pool.get(&key) {
            let end = held.control.shrink(rows_end);
            (end, end == held.bucket.rect.y0)
        } else if let Some(&end) = self.held.finished.get(&key) {
            (end, false)
        } else {
            tracing::debug!(%lease, "shrink of a lease we do not hold: ignored");
            return;
        };
        // Queued before the block: the master relies on this order.
        out.push(WorkerToMaster::Shrunk { lease, rows_end });
        if ended {
            // Taken by a thread but no row started: it stops at once and sends nothing.
            if let Some(held) = self.held.in_pool.remove(&key) {
                held.control.cancel();
            }
            self.refill(1, out);
        }
    }

    /// Answers `Cancel`: drops or abandons the lease, sends nothing for it, asks for
    /// another. Unknown leases (finished or never held) are ignored.
    fn on_cancel(&mut self, lease: LeaseId, out: &mut Vec<WorkerToMaster>) {
        let held = self.photon_leases.remove(&lease).is_some()
            || self.take_waiting_photons(lease)
            || self.take_waiting(lease).is_some()
            || self.take_queued(lease);
        let held = held
            || match self.held.in_pool.remove(&(self.epoch, lease)) {
                Some(h) => {
                    h.control.cancel();
                    true
                }
                None => false,
            };
        if held {
            self.refill(1, out);
        }
    }

    /// One entry per held lease, `None` when there are none.
    fn progress(&self) -> Option<WorkerToMaster> {
        let mut leases: Vec<LeaseProgress> = self
            .held
            .in_pool
            .iter()
            .filter(|(_, held)| held.session == self.no)
            .map(|(&(_, lease), held)| LeaseProgress {
                lease,
                started: held.control.started(),
                rows_done: held.control.rows_done(),
            })
            .collect();
        for slot in self.held.jobs.values() {
            leases.extend(slot.waiting.iter().map(|&(lease, _)| LeaseProgress {
                lease,
                started: false,
                rows_done: 0,
            }));
        }
        leases.sort_by_key(|p| p.lease);
        (!leases.is_empty()).then_some(WorkerToMaster::Progress { leases })
    }

    /// Builds a job's scene once all its assets are here, off the async threads.
    fn maybe_build(&mut self, job: JobId, built_tx: &BuiltTx, out: &mut Vec<WorkerToMaster>) {
        let Some(slot) = self.held.jobs.get(&job) else {
            return;
        };
        if !slot.missing.is_empty() || slot.scene.is_some() {
            return;
        }
        if self.decline_if_too_big(job, out) {
            return;
        }
        let Some(slot) = self.held.jobs.get(&job) else {
            return;
        };
        let (desc, assets) = (slot.description.clone(), slot.assets.clone());
        let renderer = self.worker.renderer.clone();
        let tx = built_tx.clone();
        tokio::task::spawn_blocking(move || {
            // A scene that makes the build panic fails the job here; the worker lives on.
            let built = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                renderer.build(&desc, &assets)
            }))
            .unwrap_or_else(|p| {
                Err(format!(
                    "building the scene panicked: {}",
                    crate::pool::panic_message(&*p)
                ))
            });
            let _ = tx.send((job, built));
        });
    }

    fn on_built(
        &mut self,
        job: JobId,
        result: Result<Arc<dyn BuiltScene>, String>,
        out: &mut Vec<WorkerToMaster>,
    ) {
        let Some(slot) = self.held.jobs.get_mut(&job) else {
            return;
        };
        match result {
            Ok(scene) => {
                slot.scene = Some(scene.clone());
                slot.assets = AssetStore::default();
                for bytes in std::mem::take(&mut slot.maps_ready) {
                    if let Err(error) = scene.load_photons(&bytes) {
                        self.fail_job(job, format!("cannot load a photon map: {error}"), out);
                        return;
                    }
                }
                let photons = std::mem::take(&mut slot.photons_waiting);
                let waiting = if slot.maps_pending.is_empty() {
                    std::mem::take(&mut slot.waiting)
                } else {
                    Vec::new()
                };
                for (lease, bucket) in waiting {
                    self.push(lease, job, bucket, scene.clone());
                }
                for (lease, bucket) in photons {
                    self.shoot(lease, job, bucket, scene.clone());
                }
            }
            Err(error) => self.fail_job(job, format!("cannot build the scene: {error}"), out),
        }
    }

    fn on_done(&mut self, done: Done, out: &mut Vec<WorkerToMaster>) {
        if let Some(panic) = done.panic {
            // Its lease is still held, unless the job was dropped or failed meanwhile.
            if self.held.in_pool.contains_key(&(done.session, done.lease)) {
                self.fail_job(done.job, format!("rendering panicked: {panic}"), out);
            }
            return;
        }
        let Some(key) = self.held.finish(done) else {
            // Cancelled or dropped (the slot was refilled then).
            return;
        };
        // Ask for the next bucket before sending this one: the request is a few bytes
        // and must not wait behind a large block on a slow link.
        self.refill(1, out);
        let Some(msg) = self.held.message(key) else {
            return;
        };
        if let WorkerToMaster::BlockDone { block, .. } = &msg {
            let stats = &self.worker.stats;
            if stats.blocks_sent.fetch_add(1, Ordering::Relaxed) == 0 {
                let ns = self.start.elapsed().as_nanos() as u64;
                stats.first_block_ns.store(ns.max(1), Ordering::Relaxed);
                tracing::info!("first block after {:?}", Duration::from_nanos(ns));
            }
            stats
                .samples_sent
                .fetch_add(block.bucket.sample_count(), Ordering::Relaxed);
        }
        out.push(msg);
    }
}
