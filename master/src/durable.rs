//! Keeping the master's state in its data dir, and getting it back after a crash.
//!
//! Layout of `DATA_DIR`: `format` ([`DATA_FORMAT`], checked before anything is read),
//! `epoch` (the incarnation counter, bumped at every start),
//! `journal` ([`crate::journal`]), and per job `jobs/ID/bundle` and `jobs/ID/film.ckpt`
//! ([`crate::checkpoint`]).
//!
//! **Writing.** The master's state (under its lock) never touches the disk: it sends
//! [`Entry`]s, in event order, down a channel to one writer thread ([`Writer`]), which
//! takes whatever has queued up, writes the bundles, appends the records in one write,
//! syncs once (group commit), and only then sends the acknowledgements and wake-ups
//! queued behind them. So a worker hears `BlockAck`, and a client `Submitted`, only for
//! what is on disk. The writer keeps a shadow of each live job's film (the blocks it
//! has journalled, merged) from which it writes checkpoints every
//! [`Durability::checkpoint_every`] blocks, and when the journal outgrows
//! [`Durability::compact_bytes`] it checkpoints every live job and rewrites the journal
//! down to its job records.
//!
//! **Recovering** ([`recover`]). Each job's film is its checkpoint (if any) plus the
//! committed blocks journalled after it. Film merges are exact integer sums, so the
//! recovered film is bit-identical to the one the crashed master held, and the job's
//! remaining work is its buckets minus the committed blocks ([`remaining`]), cut where
//! leases in flight at the crash began and ended so that a block a worker held through
//! the restart matches a bucket exactly. An adaptive job's plan is journalled at each
//! pass ([`Record::PassPlanned`]); its remaining work is its latest pass's buckets less
//! the committed blocks, and its plan goes on from where it stood, so the job ends with
//! the image an unbroken run gives. A photon job's latest pass is journalled
//! ([`Record::PhotonPass`]): recovery shoots that pass again (the same photons, so the
//! same map) and gathers what of it was not committed. A job with neither record (a
//! journal cut before its first) is reset ([`Record::JobReset`]) and planned from its
//! first pass (the same image, more work).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

use rayfarm_core::adaptive::Plan;
use rayfarm_core::{AssetStore, Bucket, Film, Rect, SceneDescription};
use rayfarm_protocol::{JobId, JobState, LeaseId, MasterToWorker, Submission};
use tokio::sync::mpsc::UnboundedSender;
use tokio::sync::oneshot;

use crate::checkpoint::{self, Checkpoint, LeaseRef};
use crate::journal::{JobMeta, Journal, Record};

/// When the writer checkpoints and compacts.
#[derive(Clone, Copy, Debug)]
pub struct Durability {
    /// A live job's film is checkpointed after this many journalled blocks.
    pub checkpoint_every: u32,
    /// The journal is compacted once it is larger than this.
    pub compact_bytes: u64,
}

impl Default for Durability {
    /// A checkpoint every 256 blocks of a job; compaction past 256 MiB.
    fn default() -> Self {
        Self {
            checkpoint_every: 256,
            compact_bytes: 256 << 20,
        }
    }
}

/// Blocks and samples on disk per job (this incarnation's and those recovered), kept by
/// the writer after each sync; what status reports as progress.
#[derive(Clone, Debug, Default)]
pub(crate) struct Synced(Arc<Mutex<BTreeMap<JobId, (u32, u64)>>>);

impl Synced {
    /// A job's blocks and samples on disk.
    pub(crate) fn get(&self, job: JobId) -> (u32, u64) {
        let m = self.0.lock().expect("synced counts");
        m.get(&job).copied().unwrap_or_default()
    }

    fn set(&self, job: JobId, v: (u32, u64)) {
        self.0.lock().expect("synced counts").insert(job, v);
    }

    fn add(&self, job: JobId, samples: u64) {
        let mut m = self.0.lock().expect("synced counts");
        let e = m.entry(job).or_default();
        e.0 += 1;
        e.1 += samples;
    }
}

/// What the state asks of the writer, in event order.
pub(crate) enum Entry {
    /// A job was queued: write its bundle, then its record; then wake `done`.
    Submitted {
        meta: Box<JobMeta>,
        bundle: Box<Bundle>,
        done: Option<oneshot::Sender<()>>,
    },
    /// Journal this.
    Record(Record),
    /// Once everything before is on disk, tell the worker its block is settled.
    Ack {
        to: UnboundedSender<MasterToWorker>,
        epoch: u64,
        lease: LeaseId,
    },
    /// Once everything before is on disk, wake the sender (tests, shutdown).
    Flush(mpsc::Sender<()>),
}

/// A submission as the state keeps it, for the writer to store.
pub(crate) struct Bundle {
    pub(crate) name: String,
    pub(crate) priority: i32,
    pub(crate) split: rayfarm_protocol::Split,
    pub(crate) buckets: u32,
    pub(crate) target_error: Option<f64>,
    pub(crate) description: std::sync::Arc<SceneDescription>,
    pub(crate) assets: AssetStore,
}

impl Bundle {
    fn submission(&self) -> Submission {
        Submission {
            name: self.name.clone(),
            description: (*self.description).clone(),
            assets: self
                .assets
                .ids()
                .map(|id| (*id, self.assets.get(id).expect("listed").to_vec()))
                .collect(),
            priority: self.priority,
            split: self.split,
            buckets: self.buckets,
            target_error: self.target_error,
        }
    }
}

/// A live job's merged state, as journalled (the writer's shadow, and recovery's result).
#[derive(Clone, Debug)]
pub(crate) struct Shadow {
    pub(crate) film: Film,
    pub(crate) committed: Vec<LeaseRef>,
    /// Granted, not committed.
    pub(crate) leased: BTreeMap<(u64, LeaseId), Bucket>,
    /// Blocks journalled since the last checkpoint.
    since_checkpoint: u32,
}

impl Shadow {
    /// A job with nothing merged.
    pub(crate) fn empty(width: u32, height: u32) -> Self {
        Self::new(width, height)
    }

    fn new(width: u32, height: u32) -> Self {
        Self {
            film: Film::new(width, height),
            committed: Vec::new(),
            leased: BTreeMap::new(),
            since_checkpoint: 0,
        }
    }

    /// The buckets of its committed blocks.
    pub(crate) fn committed_buckets(&self) -> Vec<Bucket> {
        self.committed.iter().map(|c| c.bucket).collect()
    }

    /// Applies one record of this job; false when a block does not fit the film (a
    /// journal from another job's shape: corruption).
    fn apply(&mut self, rec: &Record) -> bool {
        match rec {
            Record::LeaseGranted {
                epoch,
                lease,
                bucket,
                ..
            } => {
                self.leased.insert((*epoch, *lease), *bucket);
            }
            Record::BlockCommitted {
                epoch,
                lease,
                block,
                ..
            } => {
                if self.film.merge(block).is_err() {
                    return false;
                }
                self.leased.remove(&(*epoch, *lease));
                self.committed.push(LeaseRef {
                    epoch: *epoch,
                    lease: *lease,
                    bucket: block.bucket,
                });
                self.since_checkpoint += 1;
            }
            Record::JobSubmitted(_)
            | Record::JobEnded { .. }
            | Record::JobReset { .. }
            | Record::PassPlanned { .. }
            | Record::PhotonPass { .. } => {}
        }
        true
    }

    fn checkpoint(&self, job: JobId, seq: u64) -> Checkpoint {
        Checkpoint {
            job,
            seq,
            film: self.film.clone(),
            committed: self.committed.clone(),
            leased: self
                .leased
                .iter()
                .map(|(&(epoch, lease), &bucket)| LeaseRef {
                    epoch,
                    lease,
                    bucket,
                })
                .collect(),
        }
    }
}

/// The handle the state sends entries through.
#[derive(Clone)]
pub(crate) struct Writer {
    tx: mpsc::Sender<Entry>,
}

impl Writer {
    /// Queues an entry. A writer that died (it logs why) drops it: the master goes on in
    /// memory, and workers keep their unacknowledged blocks.
    pub(crate) fn send(&self, e: Entry) {
        let _ = self.tx.send(e);
    }

    /// Blocks until everything queued so far is on disk (or the writer is gone).
    pub(crate) fn flush(&self) {
        let (tx, rx) = mpsc::channel();
        self.send(Entry::Flush(tx));
        let _ = rx.recv_timeout(Duration::from_secs(60));
    }
}

/// Starts the writer thread over a recovered journal and shadows.
pub(crate) fn spawn_writer(
    data_dir: PathBuf,
    journal: Journal,
    shadows: BTreeMap<JobId, Shadow>,
    job_records: Vec<(u64, Record)>,
    cfg: Durability,
    synced: Synced,
) -> Writer {
    let (tx, rx) = mpsc::channel();
    for (&job, s) in &shadows {
        let samples = s.committed.iter().map(|c| c.bucket.sample_count()).sum();
        synced.set(job, (s.committed.len() as u32, samples));
    }
    let mut w = WriterThread {
        data_dir,
        journal,
        shadows,
        job_records,
        cfg,
        synced,
        compacted_len: 0,
    };
    std::thread::Builder::new()
        .name("rayfarm-journal".into())
        .spawn(move || w.run(rx))
        .expect("spawning the journal thread");
    Writer { tx }
}

struct WriterThread {
    data_dir: PathBuf,
    journal: Journal,
    shadows: BTreeMap<JobId, Shadow>,
    /// The job-level records (submitted, reset, ended), kept through compaction.
    job_records: Vec<(u64, Record)>,
    cfg: Durability,
    synced: Synced,
    /// The journal's length after the last compaction.
    compacted_len: u64,
}

/// What is done once a batch is on disk.
enum After {
    Ack(UnboundedSender<MasterToWorker>, u64, LeaseId),
    Wake(oneshot::Sender<()>),
    Flush(mpsc::Sender<()>),
}

impl WriterThread {
    fn run(&mut self, rx: mpsc::Receiver<Entry>) {
        while let Ok(first) = rx.recv() {
            let mut batch = vec![first];
            batch.extend(rx.try_iter().take(4095));
            if let Err(e) = self.write_batch(batch) {
                tracing::error!("{e}; the master goes on without writing its state");
            }
        }
    }

    fn write_batch(&mut self, batch: Vec<Entry>) -> Result<(), String> {
        let mut records = Vec::new();
        let mut after = Vec::new();
        for e in batch {
            match e {
                Entry::Submitted { meta, bundle, done } => {
                    checkpoint::save_bundle(&self.data_dir, meta.job, &bundle.submission())
                        .map_err(|e| e.to_string())?;
                    self.shadows
                        .insert(meta.job, Shadow::new(meta.width, meta.height));
                    records.push(Record::JobSubmitted(meta));
                    if let Some(done) = done {
                        after.push(After::Wake(done));
                    }
                }
                Entry::Record(r) => records.push(r),
                Entry::Ack { to, epoch, lease } => after.push(After::Ack(to, epoch, lease)),
                Entry::Flush(tx) => after.push(After::Flush(tx)),
            }
        }
        let first = self.journal.append(&records).map_err(|e| e.to_string())?;
        if records.iter().any(Record::must_sync) {
            self.journal.sync().map_err(|e| e.to_string())?;
        }
        for (i, r) in records.into_iter().enumerate() {
            self.applied(first + i as u64, r);
        }
        let mut flushed = Vec::new();
        for a in after {
            match a {
                After::Ack(to, epoch, lease) => {
                    let _ = to.send(MasterToWorker::BlockAck { epoch, lease });
                }
                After::Wake(tx) => {
                    let _ = tx.send(());
                }
                After::Flush(tx) => flushed.push(tx),
            }
        }
        let result = self.maintain();
        // A flush waits for the checkpoints and compaction too.
        for tx in flushed {
            let _ = tx.send(());
        }
        result
    }

    /// Updates the shadows for a record now on disk.
    fn applied(&mut self, seq: u64, r: Record) {
        let job = r.job();
        match &r {
            Record::JobSubmitted(_) | Record::JobReset { .. } => {
                if let (Record::JobReset { width, height, .. }, Some(s)) =
                    (&r, self.shadows.get_mut(&job))
                {
                    *s = Shadow::new(*width, *height);
                    self.synced.set(job, (0, 0));
                }
                keep_job_record(&mut self.job_records, seq, r);
            }
            Record::JobEnded { .. } => {
                self.shadows.remove(&job);
                checkpoint::remove_job(&self.data_dir, job);
                keep_job_record(&mut self.job_records, seq, r);
            }
            Record::PassPlanned { .. } | Record::PhotonPass { .. } => {
                keep_job_record(&mut self.job_records, seq, r)
            }
            Record::LeaseGranted { .. } | Record::BlockCommitted { .. } => {
                if let Record::BlockCommitted { block, .. } = &r {
                    self.synced.add(job, block.bucket.sample_count());
                }
                if let Some(s) = self.shadows.get_mut(&job)
                    && !s.apply(&r)
                {
                    tracing::error!(%job, "a journalled block does not fit its film");
                }
            }
        }
    }

    /// Periodic checkpoints, and compaction.
    fn maintain(&mut self) -> Result<(), String> {
        let seq = self.journal.next_seq() - 1;
        // Past the limit, and (so that job records alone never make it rewrite at every
        // batch) twice what the last compaction left.
        let compact = self.journal.len() > self.cfg.compact_bytes
            && self.journal.len() > 2 * self.compacted_len;
        for (&job, s) in &mut self.shadows {
            if compact || s.since_checkpoint >= self.cfg.checkpoint_every.max(1) {
                s.checkpoint(job, seq)
                    .save(&self.data_dir)
                    .map_err(|e| e.to_string())?;
                s.since_checkpoint = 0;
            }
        }
        if compact {
            let before = self.journal.len();
            self.journal
                .rewrite(&self.job_records)
                .map_err(|e| e.to_string())?;
            self.compacted_len = self.journal.len();
            tracing::info!(before, after = self.compacted_len, "journal compacted");
        }
        Ok(())
    }
}

/// Adds a job-level record to those compaction keeps. Of a job's passes (adaptive or
/// photon) only the latest is kept, and none once the job is reset or has ended: the
/// latest is all recovery reads, and an adaptive one holds the plan's pixel means.
fn keep_job_record(records: &mut Vec<(u64, Record)>, seq: u64, r: Record) {
    let pass = |r: &Record| matches!(r, Record::PassPlanned { .. } | Record::PhotonPass { .. });
    if pass(&r) || matches!(r, Record::JobReset { .. } | Record::JobEnded { .. }) {
        let job = r.job();
        records.retain(|(_, k)| !(pass(k) && k.job() == job));
    }
    records.push((seq, r));
}

/// One job as recovered from the data dir.
#[derive(Debug)]
pub(crate) struct RecoveredJob {
    pub(crate) meta: JobMeta,
    /// How it ended, if it did before the crash.
    pub(crate) ended: Option<(JobState, Option<String>)>,
    /// The submission (`None` for an ended job, whose bundle is gone).
    pub(crate) bundle: Option<Submission>,
    /// Its merged state.
    pub(crate) shadow: Shadow,
    /// An adaptive job's plan, from its latest [`Record::PassPlanned`] (`None` for a
    /// uniform job, or an adaptive one that must start over).
    pub(crate) plan: Option<Box<Plan>>,
    /// A photon job's latest pass ([`Record::PhotonPass`]).
    pub(crate) photon_pass: Option<u32>,
    /// Leases of the crashed incarnation: where the remaining work is cut (a photon
    /// job's gather buckets are cut by them once its pass is shot again).
    pub(crate) cuts: Vec<Bucket>,
    /// Buckets still to render, in the job's original order (of an adaptive job, its
    /// latest pass's).
    pub(crate) remaining: Vec<Bucket>,
    /// Of `remaining`, those a lease of the crashed incarnation held.
    pub(crate) in_flight: Vec<Bucket>,
    /// Set when the job cannot be resumed (its bundle is missing or corrupt).
    pub(crate) error: Option<String>,
}

/// Everything [`recover`] read.
pub(crate) struct Recovered {
    /// This incarnation's epoch.
    pub(crate) epoch: u64,
    pub(crate) jobs: Vec<RecoveredJob>,
    pub(crate) journal: Journal,
    pub(crate) job_records: Vec<(u64, Record)>,
}

/// Shape of what `DATA_DIR` holds (journal records, checkpoints), kept in
/// `DATA_DIR/format`. Bumped whenever either changes: a record of another shape would
/// otherwise read as a torn journal and be cut. 2: a pixel's sums count its rays.
/// 3: jobs' passes ([`Record::PassPlanned`], [`Record::PhotonPass`]) and their
/// submission time (`JobMeta::submitted_ms`, which a format-2 record lacks: postcard
/// would not decode it, and the journal would be cut there).
pub(crate) const DATA_FORMAT: u32 = 3;

/// Checks `DATA_DIR/format` against [`DATA_FORMAT`], writing it in a data dir that holds
/// no journal yet. A data dir of another format (or of format 1, which had no such file)
/// is refused by name, before anything in it is read or cut.
fn check_format(data_dir: &Path) -> Result<(), String> {
    let path = data_dir.join("format");
    let refuse = |file: &Path, found: &str| {
        format!(
            "{}: written in {found}; this master reads format {DATA_FORMAT}. Finish its \
             jobs with the rayfarm that wrote it, or move the directory aside",
            file.display()
        )
    };
    match std::fs::read_to_string(&path) {
        Ok(s) => match s.trim().parse::<u32>() {
            Ok(DATA_FORMAT) => Ok(()),
            Ok(n) => Err(refuse(&path, &format!("format {n}"))),
            Err(e) => Err(format!("{}: {e}", path.display())),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let journal = data_dir.join("journal");
            if std::fs::metadata(&journal).is_ok_and(|m| m.len() > 0) {
                return Err(refuse(&journal, "format 1 (no format file beside it)"));
            }
            let tmp = path.with_extension("tmp");
            let write = || -> std::io::Result<()> {
                rayfarm_protocol::private::write(&tmp, format!("{DATA_FORMAT}\n"))?;
                std::fs::File::open(&tmp)?.sync_all()?;
                std::fs::rename(&tmp, &path)?;
                crate::journal::sync_dir(data_dir)
            };
            write().map_err(|e| format!("{}: {e}", path.display()))
        }
        Err(e) => Err(format!("{}: {e}", path.display())),
    }
}

/// Reads and bumps `DATA_DIR/epoch`.
fn next_epoch(data_dir: &Path) -> Result<u64, String> {
    let path = data_dir.join("epoch");
    let last = match std::fs::read_to_string(&path) {
        Ok(s) => s
            .trim()
            .parse::<u64>()
            .map_err(|e| format!("{}: {e}", path.display()))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let epoch = last + 1;
    let tmp = path.with_extension("tmp");
    let write = || -> std::io::Result<()> {
        let mut f = rayfarm_protocol::private::create(&tmp)?;
        std::io::Write::write_all(&mut f, format!("{epoch}\n").as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&tmp, &path)?;
        crate::journal::sync_dir(data_dir)
    };
    write().map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(epoch)
}

/// Reads the data dir: bumps the epoch, opens the journal (cutting a torn tail),
/// rebuilds every job's film and remaining buckets.
pub(crate) fn recover(data_dir: &Path) -> Result<Recovered, String> {
    rayfarm_protocol::private::create_dir_all(data_dir)
        .map_err(|e| format!("{}: {e}", data_dir.display()))?;
    check_format(data_dir)?;
    let epoch = next_epoch(data_dir)?;
    let (journal, replay) = Journal::open(data_dir.join("journal")).map_err(|e| e.to_string())?;
    if let Some(t) = &replay.torn {
        tracing::warn!(path = %journal.path().display(), offset = t.offset,
            discarded = t.discarded, "journal ended in a bad record ({}); cut there", t.why);
    }
    struct Building {
        meta: JobMeta,
        ended: Option<(JobState, Option<String>)>,
        shadow: Shadow,
        /// Journal records up to this one are in the checkpoint.
        covered: u64,
        /// An adaptive job's latest planned pass.
        pass: Option<(Box<Plan>, Vec<Bucket>)>,
        /// A photon job's latest pass.
        photon_pass: Option<u32>,
    }
    let mut jobs: BTreeMap<JobId, Building> = BTreeMap::new();
    let mut job_records = Vec::new();
    for (seq, rec) in replay.records {
        let job = rec.job();
        match rec {
            Record::JobSubmitted(meta) => {
                let mut shadow = Shadow::new(meta.width, meta.height);
                let mut covered = 0;
                match Checkpoint::load(data_dir, job) {
                    Ok(Some(c)) => {
                        shadow.film = c.film;
                        shadow.committed = c.committed;
                        shadow.leased = c
                            .leased
                            .into_iter()
                            .map(|l| ((l.epoch, l.lease), l.bucket))
                            .collect();
                        covered = c.seq;
                    }
                    Ok(None) => {}
                    Err(e) => {
                        tracing::error!(%job, "{e}; its blocks not in the journal are rendered again")
                    }
                }
                job_records.push((seq, Record::JobSubmitted(meta.clone())));
                jobs.insert(
                    job,
                    Building {
                        meta: *meta,
                        ended: None,
                        shadow,
                        covered,
                        pass: None,
                        photon_pass: None,
                    },
                );
            }
            Record::JobReset { width, height, .. } => {
                if let Some(b) = jobs.get_mut(&job) {
                    if seq > b.covered {
                        b.shadow = Shadow::new(width, height);
                    }
                    (b.pass, b.photon_pass) = (None, None);
                }
                keep_job_record(&mut job_records, seq, rec);
            }
            Record::JobEnded {
                state, ref error, ..
            } => {
                if let Some(b) = jobs.get_mut(&job) {
                    b.ended = Some((state, error.clone()));
                    (b.pass, b.photon_pass) = (None, None);
                }
                keep_job_record(&mut job_records, seq, rec);
            }
            Record::PassPlanned {
                ref plan,
                ref buckets,
                ..
            } => {
                if let Some(b) = jobs.get_mut(&job) {
                    b.pass = Some((plan.clone(), buckets.clone()));
                }
                keep_job_record(&mut job_records, seq, rec);
            }
            Record::PhotonPass { pass, .. } => {
                if let Some(b) = jobs.get_mut(&job) {
                    b.photon_pass = Some(pass);
                }
                keep_job_record(&mut job_records, seq, rec);
            }
            Record::LeaseGranted { .. } | Record::BlockCommitted { .. } => {
                if let Some(b) = jobs.get_mut(&job)
                    && b.ended.is_none()
                    && seq > b.covered
                    && !b.shadow.apply(&rec)
                {
                    tracing::error!(%job, seq, "a journalled block does not fit its film; ignored");
                }
            }
        }
    }
    // Job dirs the journal does not know (a crash between a bundle and its record) or
    // whose job ended (a crash before their removal) hold nothing anyone will read.
    if let Ok(dirs) = std::fs::read_dir(data_dir.join("jobs")) {
        for d in dirs.filter_map(Result::ok) {
            let id = d
                .file_name()
                .to_str()
                .and_then(|n| n.parse().ok())
                .map(JobId);
            if id.is_none_or(|id| jobs.get(&id).is_none_or(|b| b.ended.is_some())) {
                let _ = std::fs::remove_dir_all(d.path());
            }
        }
    }
    let mut out = Vec::new();
    for (job, b) in jobs {
        let (plan, pass) = b.pass.unzip();
        let mut rj = RecoveredJob {
            plan,
            photon_pass: b.photon_pass,
            cuts: Vec::new(),
            remaining: Vec::new(),
            in_flight: Vec::new(),
            bundle: None,
            error: None,
            ended: b.ended,
            shadow: b.shadow,
            meta: b.meta,
        };
        if rj.ended.is_none() {
            match checkpoint::load_bundle(data_dir, job) {
                Ok(Some(sub)) => rj.bundle = Some(sub),
                Ok(None) => rj.error = Some("its bundle is missing from the data dir".into()),
                Err(e) => rj.error = Some(e.to_string()),
            }
            // Leases of the incarnation that crashed; older ones were counted then.
            let cuts: Vec<Bucket> = rj
                .shadow
                .leased
                .iter()
                .filter(|((e, _), _)| *e + 1 == epoch)
                .map(|(_, b)| *b)
                .collect();
            let done = rj.shadow.committed_buckets();
            // An adaptive job's earlier passes were merged whole before its latest.
            let buckets = pass.as_deref().unwrap_or(&rj.meta.buckets);
            rj.remaining = remaining(buckets, &done, &cuts);
            rj.in_flight = rj
                .remaining
                .iter()
                .filter(|r| cuts.iter().any(|c| inside(r, c)))
                .copied()
                .collect();
            rj.cuts = cuts;
            rj.shadow.leased.clear();
        }
        out.push(rj);
    }
    Ok(Recovered {
        epoch,
        jobs: out,
        journal,
        job_records,
    })
}

/// Whether `a` lies within `b`: same columns and samples, rows inside.
pub(crate) fn inside(a: &Bucket, b: &Bucket) -> bool {
    a.samples == b.samples
        && a.rect.x0 == b.rect.x0
        && a.rect.x1 == b.rect.x1
        && a.rect.y0 >= b.rect.y0
        && a.rect.y1 <= b.rect.y1
}

/// What is left of `buckets` once `done` is rendered: each bucket's rows not covered by
/// a done block of its columns and samples (splits cut buckets by rows only), as
/// buckets, cut again at the row edges of `cuts` (leases that were in flight) so that
/// the block of such a lease, if it comes, is exactly one of them.
pub(crate) fn remaining(buckets: &[Bucket], done: &[Bucket], cuts: &[Bucket]) -> Vec<Bucket> {
    let mut out = Vec::new();
    for b in buckets {
        let mut covered: Vec<(u32, u32)> = done
            .iter()
            .filter(|d| inside(d, b))
            .map(|d| (d.rect.y0, d.rect.y1))
            .collect();
        covered.sort_unstable();
        let mut edges: Vec<u32> = cuts
            .iter()
            .filter(|c| c.samples == b.samples && c.rect.x0 == b.rect.x0 && c.rect.x1 == b.rect.x1)
            .flat_map(|c| [c.rect.y0, c.rect.y1])
            .filter(|&y| y > b.rect.y0 && y < b.rect.y1)
            .collect();
        edges.sort_unstable();
        let mut y = b.rect.y0;
        let mut gaps = Vec::new();
        for (y0, y1) in covered {
            if y0 > y {
                gaps.push((y, y0));
            }
            y = y.max(y1);
        }
        if y < b.rect.y1 {
            gaps.push((y, b.rect.y1));
        }
        for (g0, g1) in gaps {
            let mut start = g0;
            for &e in edges.iter().filter(|&&e| e > g0 && e < g1) {
                if e > start {
                    out.push(rows(b, start, e));
                    start = e;
                }
            }
            out.push(rows(b, start, g1));
        }
    }
    out
}

fn rows(b: &Bucket, y0: u32, y1: u32) -> Bucket {
    Bucket {
        rect: Rect { y0, y1, ..b.rect },
        samples: b.samples,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayfarm_core::SampleRange;

    fn b(x0: u32, y0: u32, x1: u32, y1: u32, s: u32) -> Bucket {
        Bucket {
            rect: Rect { x0, y0, x1, y1 },
            samples: SampleRange {
                start: s,
                end: s + 4,
            },
        }
    }

    #[test]
    fn remaining_subtracts_whole_and_split_blocks_and_keeps_order() {
        let buckets = [b(0, 0, 8, 10, 0), b(8, 0, 16, 10, 0), b(0, 0, 8, 10, 4)];
        // Bucket 0 done whole; bucket 1's top rows done (a split); bucket 2 untouched,
        // though a block of the same rectangle and other samples is done.
        let done = [b(0, 0, 8, 10, 0), b(8, 0, 16, 3, 0)];
        assert_eq!(
            remaining(&buckets, &done, &[]),
            vec![b(8, 3, 16, 10, 0), b(0, 0, 8, 10, 4)]
        );
    }

    #[test]
    fn remaining_cuts_at_the_edges_of_leases_in_flight() {
        let buckets = [b(0, 0, 8, 10, 0)];
        // Rows 0..4 done; a lease on rows 6..10 (the split-off part) was in flight.
        let done = [b(0, 0, 8, 4, 0)];
        let cuts = [b(0, 6, 8, 10, 0), b(8, 0, 16, 5, 0)];
        assert_eq!(
            remaining(&buckets, &done, &cuts),
            vec![b(0, 4, 8, 6, 0), b(0, 6, 8, 10, 0)]
        );
        // Every (pixel, sample) once: done ∪ remaining tile the bucket.
        assert_eq!(remaining(&buckets, &[b(0, 0, 8, 10, 0)], &cuts), vec![]);
    }
    #[test]
    fn a_data_dir_of_another_format_is_refused_by_name_and_left_alone() {
        let dir = std::env::temp_dir().join(format!("rayfarm-format-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // A new dir gets the format file; reading it again is fine.
        check_format(&dir).unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("format")).unwrap(), "3\n");
        check_format(&dir).unwrap();
        // Another format (the last one's, or a later one's): refused, naming the dir and
        // both formats, and left as it is.
        for other in ["2\n", "4\n"] {
            std::fs::write(dir.join("format"), other).unwrap();
            let e = check_format(&dir).unwrap_err();
            assert!(
                e.contains(&dir.display().to_string())
                    && e.contains(&format!("format {}", other.trim())),
                "{e}"
            );
            assert!(e.contains("reads format 3"), "{e}");
            assert_eq!(std::fs::read_to_string(dir.join("format")).unwrap(), other);
        }
        // Format 1: a journal and no format file; the journal is not touched.
        std::fs::remove_file(dir.join("format")).unwrap();
        std::fs::write(dir.join("journal"), b"old records").unwrap();
        let e = check_format(&dir).unwrap_err();
        assert!(e.contains("format 1"), "{e}");
        assert_eq!(std::fs::read(dir.join("journal")).unwrap(), b"old records");
        assert!(recover(&dir).is_err());
        assert!(
            !dir.join("epoch").exists(),
            "nothing written before the check"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
