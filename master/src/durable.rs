//! Keeping the master's state in its data dir, and getting it back after a crash.
//!
//! Layout of `DATA_DIR`: `format` ([`DATA_FORMAT`], checked before anything is read),
//! `epoch` (the incarnation counter, bumped at every start),
//! `journal` ([`crate::journal`]), and per job `jobs/ID/bundle`, `jobs/ID/checkpoint`
//! ([`crate::checkpoint`]) and `jobs/ID/tiles` ([`crate::tiles`]).
//!
//! **Writing.** The master's state (under its lock) never touches the disk: it sends
//! [`Entry`]s, in event order, down a channel to one writer thread ([`Writer`]), which
//! takes whatever has queued up, writes the bundles, appends the records in one write,
//! syncs once (group commit), and only then sends the acknowledgements and wake-ups
//! queued behind them. So a worker hears `BlockAck`, and a client `Submitted`, only for
//! what is on disk. Film tiles come from the state ([`Entry::Tiles`]): final ones as it
//! lets go of them, and every [`Durability::checkpoint_every`] blocks of a job the tiles
//! merged into since, after which the writer saves the job's committed and leased
//! buckets (`jobs/ID/checkpoint`, from the records it has written: its *shadow*). Each
//! tile is written as of the journal position before it, so a tile's copy says which
//! blocks it holds. When the journal outgrows [`Durability::compact_bytes`] the writer
//! asks the state, which checkpoints every live job and sends [`Entry::Compact`]: the
//! journal is rewritten down to its job records. The first write error stops the
//! writer for good ([`Writer::failed`]): nothing after it is written or acknowledged,
//! so what is on disk stays a consistent prefix of what happened.
//!
//! **Recovering** ([`recover`]). A job's committed buckets are its checkpoint's (if
//! any) and those journalled after it; each tile of its film is its newest copy in the
//! tile file plus the committed blocks journalled after that copy's seq (checked to add
//! up to the committed buckets' samples: `crate::state`'s `restore_film`). Film merges
//! are exact integer sums, so the recovered film is bit-identical to the one the crashed
//! master held, and the journal's next record is numbered past every seq a checkpoint or
//! tile copy holds (a compacted journal's last record may be old). The job's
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
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};

use rayfarm_core::adaptive::Plan;
use rayfarm_core::film::Tile;
use rayfarm_core::{AssetStore, Bucket, PixelBlock, PixelSums, Rect, SceneDescription, TileGrid};
use rayfarm_protocol::{JobId, JobState, LeaseId, MasterToWorker, Submission};
use tokio::sync::mpsc::UnboundedSender;
use tokio::sync::oneshot;

use crate::checkpoint::{self, Checkpoint, LeaseRef};
use crate::journal::{JobMeta, Journal, Record};
use crate::tiles::TileFile;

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

/// Tiles of a job's film (on `grid`) to write into its tile file as of the records sent
/// before them; with `checkpoint`, then its committed and leased buckets too (the state
/// sends every tile merged into since the last checkpoint). Final tiles (not a
/// checkpoint's) were let go of by their film: the writer gives back those it could not
/// write ([`Writer::take_unwritten_tiles`]).
pub(crate) struct TileWrite {
    pub(crate) job: JobId,
    pub(crate) grid: Arc<TileGrid>,
    pub(crate) tiles: Vec<(usize, Tile)>,
    pub(crate) checkpoint: bool,
}

/// What the state asks of the writer, in event order.
pub(crate) enum Entry {
    /// A job was queued: write its bundle, then its record; then wake `done` with
    /// whether both are on disk.
    Submitted {
        meta: Box<JobMeta>,
        bundle: Box<Bundle>,
        done: Option<oneshot::Sender<Result<(), String>>>,
    },
    /// Journal this.
    Record(Record),
    /// Write these tiles of a job's film as of the records sent before ([`TileWrite`]).
    Tiles(TileWrite),
    /// Every live job was just checkpointed: rewrite the journal down to its job records.
    Compact,
    /// Once everything before is on disk, tell the worker its block is settled.
    Ack {
        to: UnboundedSender<MasterToWorker>,
        epoch: u64,
        lease: LeaseId,
    },
    /// Once everything before is on disk, wake the sender (tests, shutdown).
    Flush(mpsc::Sender<()>),
}

impl Entry {
    /// Bytes of sums it carries (tiles, blocks), for the writer's backlog.
    fn sums_bytes(&self) -> u64 {
        let px = match self {
            Entry::Tiles(w) => w.tiles.iter().map(|(_, t)| t.len()).sum(),
            Entry::Record(Record::BlockCommitted { block, .. }) => block.pixels.len(),
            _ => 0,
        };
        (px * std::mem::size_of::<PixelSums>()) as u64
    }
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

/// A live job's buckets as journalled: committed and leased (the writer's record for its
/// checkpoints, and recovery's result). Its film is the state's, and the tile file's.
#[derive(Clone, Debug, Default)]
pub(crate) struct Shadow {
    pub(crate) committed: Vec<LeaseRef>,
    /// Granted, not committed.
    pub(crate) leased: BTreeMap<(u64, LeaseId), Bucket>,
}

impl Shadow {
    /// The buckets of its committed blocks.
    pub(crate) fn committed_buckets(&self) -> Vec<Bucket> {
        self.committed.iter().map(|c| c.bucket).collect()
    }

    /// Applies one record of this job.
    fn apply(&mut self, rec: &Record) {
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
                self.leased.remove(&(*epoch, *lease));
                self.committed.push(LeaseRef {
                    epoch: *epoch,
                    lease: *lease,
                    bucket: block.bucket,
                });
            }
            Record::JobSubmitted(_)
            | Record::JobEnded { .. }
            | Record::JobReset { .. }
            | Record::PassPlanned { .. }
            | Record::PhotonPass { .. } => {}
        }
    }

    fn checkpoint(&self, job: JobId, seq: u64) -> Checkpoint {
        Checkpoint {
            job,
            seq,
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

/// How the writer stands, shared with the state: read without waiting on it.
#[derive(Debug, Default)]
pub(crate) struct WriterHealth {
    /// The first error that stopped it writing: from then on nothing more reaches the
    /// disk, and the master refuses what it could not keep.
    failed: Mutex<Option<String>>,
    /// The journal outgrew its limit: the state should checkpoint every live job and
    /// send [`Entry::Compact`].
    wants_compaction: AtomicBool,
    /// Bytes of sums (tiles, blocks) sent and not yet written.
    backlog: AtomicU64,
    /// Final tiles sent after (or in the batch of) the failure, unwritten: the state
    /// takes them back ([`Writer::take_unwritten_tiles`]), so that a film lets go of nothing the
    /// disk does not have.
    unwritten: Mutex<Vec<(JobId, usize, Tile)>>,
}

/// The handle the state sends entries through.
#[derive(Clone)]
pub(crate) struct Writer {
    tx: mpsc::Sender<Entry>,
    health: Arc<WriterHealth>,
}

impl Writer {
    /// Queues an entry. After a failure (see [`Writer::failed`]) it is dropped, unwritten.
    pub(crate) fn send(&self, e: Entry) {
        let bytes = e.sums_bytes();
        self.health.backlog.fetch_add(bytes, Ordering::Relaxed);
        if self.tx.send(e).is_err() {
            self.health.backlog.fetch_sub(bytes, Ordering::Relaxed);
        }
    }

    /// Blocks until everything queued so far is on disk, or the writer has failed (see
    /// [`Writer::failed`]) or is gone: however long a slow disk takes, since what waits
    /// on it (a job's images, a shutdown) must not read what is not written yet.
    pub(crate) fn flush(&self) {
        let (tx, rx) = mpsc::channel();
        self.send(Entry::Flush(tx));
        let _ = rx.recv();
    }

    /// Why the writer stopped writing, if it did.
    pub(crate) fn failed(&self) -> Option<String> {
        self.health.failed.lock().expect("writer health").clone()
    }

    /// Whether the journal should be compacted (once), clearing the request.
    pub(crate) fn take_compaction_request(&self) -> bool {
        self.health.wants_compaction.swap(false, Ordering::Relaxed)
    }

    /// Tiles the writer could not write since it failed, for their films to hold again.
    pub(crate) fn take_unwritten_tiles(&self) -> Vec<(JobId, usize, Tile)> {
        std::mem::take(&mut *self.health.unwritten.lock().expect("writer health"))
    }

    /// Bytes of sums (tiles, blocks) queued and not yet written: what a slow disk makes
    /// the master hold.
    pub(crate) fn backlog_bytes(&self) -> u64 {
        self.health.backlog.load(Ordering::Relaxed)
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
    let health = Arc::new(WriterHealth::default());
    let mut w = WriterThread {
        data_dir,
        journal,
        shadows,
        tiles: BTreeMap::new(),
        job_records,
        cfg,
        synced,
        compacted_len: 0,
        health: health.clone(),
    };
    std::thread::Builder::new()
        .name("rayfarm-journal".into())
        .spawn(move || w.run(rx))
        .expect("spawning the journal thread");
    Writer { tx, health }
}

struct WriterThread {
    data_dir: PathBuf,
    journal: Journal,
    shadows: BTreeMap<JobId, Shadow>,
    /// Open tile files of live jobs.
    tiles: BTreeMap<JobId, TileFile>,
    /// The job-level records (submitted, reset, ended), kept through compaction.
    job_records: Vec<(u64, Record)>,
    cfg: Durability,
    synced: Synced,
    /// The journal's length after the last compaction.
    compacted_len: u64,
    health: Arc<WriterHealth>,
}

/// What is done once a batch is on disk.
enum After {
    Ack(UnboundedSender<MasterToWorker>, u64, LeaseId),
    Wake(oneshot::Sender<Result<(), String>>),
    Flush(mpsc::Sender<()>),
}

/// What the writer does with a batch's entries, in order, once the records before them
/// are on disk.
enum Step {
    Tiles(TileWrite),
    Compact,
}

impl WriterThread {
    fn run(&mut self, rx: mpsc::Receiver<Entry>) {
        while let Ok(first) = rx.recv() {
            let mut batch = vec![first];
            batch.extend(rx.try_iter().take(4095));
            let bytes: u64 = batch.iter().map(Entry::sums_bytes).sum();
            if self.failed().is_some() {
                self.refuse(batch);
            } else if let Err(e) = self.write_batch(batch) {
                tracing::error!(
                    dir = %self.data_dir.display(),
                    "{e}; the master writes nothing more to its data dir and accepts no \
                     job until it is restarted"
                );
                *self.health.failed.lock().expect("writer health") = Some(e);
            }
            self.health.backlog.fetch_sub(bytes, Ordering::Relaxed);
        }
    }

    fn failed(&self) -> Option<String> {
        self.health.failed.lock().expect("writer health").clone()
    }

    /// Keeps tiles that will not be written for the state to take back.
    fn give_back(&self, job: JobId, tiles: Vec<(usize, Tile)>) {
        let mut u = self.health.unwritten.lock().expect("writer health");
        u.extend(tiles.into_iter().map(|(i, t)| (job, i, t)));
    }

    /// [`WriterThread::give_back`] of the final tiles of steps not taken (a checkpoint's
    /// are copies: their films still hold them).
    fn give_back_steps(&self, steps: impl Iterator<Item = Step>) {
        for s in steps {
            if let Step::Tiles(w) = s
                && !w.checkpoint
            {
                self.give_back(w.job, w.tiles);
            }
        }
    }

    /// After a failure: nothing is written, nothing acknowledged (workers keep their
    /// blocks for the next master), submitters hear why, flushes return.
    fn refuse(&self, batch: Vec<Entry>) {
        let why = self.failed().unwrap_or_default();
        for e in batch {
            match e {
                Entry::Tiles(w) if !w.checkpoint => self.give_back(w.job, w.tiles),
                Entry::Submitted {
                    done: Some(done), ..
                } => {
                    let _ = done.send(Err(why.clone()));
                }
                Entry::Flush(tx) => {
                    let _ = tx.send(());
                }
                _ => {}
            }
        }
    }

    fn write_batch(&mut self, batch: Vec<Entry>) -> Result<(), String> {
        // The records, and after each of them the steps that must follow them on disk:
        // a step is taken once every record before it is synced.
        let mut records = Vec::new();
        let mut steps: Vec<(usize, Step)> = Vec::new();
        let mut after = Vec::new();
        let mut entries = batch.into_iter();
        while let Some(e) = entries.next() {
            match e {
                Entry::Submitted { meta, bundle, done } => {
                    if let Err(e) =
                        checkpoint::save_bundle(&self.data_dir, meta.job, &bundle.submission())
                    {
                        // Nothing of this batch is written: what was gathered of it, and
                        // the rest, are refused as after any failure.
                        let e = e.to_string();
                        *self.health.failed.lock().expect("writer health") = Some(e.clone());
                        self.give_back_steps(steps.into_iter().map(|(_, s)| s));
                        let unwritten = Err(e.clone());
                        for a in after {
                            match a {
                                After::Wake(tx) => {
                                    let _ = tx.send(unwritten.clone());
                                }
                                After::Flush(tx) => {
                                    let _ = tx.send(());
                                }
                                After::Ack(..) => {}
                            }
                        }
                        if let Some(done) = done {
                            let _ = done.send(unwritten);
                        }
                        self.refuse(entries.collect());
                        return Err(e);
                    }
                    self.shadows.insert(meta.job, Shadow::default());
                    records.push(Record::JobSubmitted(meta));
                    if let Some(done) = done {
                        after.push(After::Wake(done));
                    }
                }
                Entry::Record(r) => records.push(r),
                Entry::Tiles(w) => steps.push((records.len(), Step::Tiles(w))),
                Entry::Compact => steps.push((records.len(), Step::Compact)),
                Entry::Ack { to, epoch, lease } => after.push(After::Ack(to, epoch, lease)),
                Entry::Flush(tx) => after.push(After::Flush(tx)),
            }
        }
        let result = self.write_records_and_steps(records, steps);
        if let Err(e) = &result {
            for a in after {
                match a {
                    After::Wake(tx) => {
                        let _ = tx.send(Err(e.clone()));
                    }
                    After::Flush(tx) => {
                        let _ = tx.send(());
                    }
                    After::Ack(..) => {}
                }
            }
            return result;
        }
        for a in after {
            match a {
                After::Ack(to, epoch, lease) => {
                    let _ = to.send(MasterToWorker::BlockAck { epoch, lease });
                }
                After::Wake(tx) => {
                    let _ = tx.send(Ok(()));
                }
                After::Flush(tx) => {
                    let _ = tx.send(());
                }
            }
        }
        Ok(())
    }

    /// Appends and syncs the records, taking each step once the records before it are
    /// on disk; then notes whether the journal wants compacting.
    fn write_records_and_steps(
        &mut self,
        records: Vec<Record>,
        steps: Vec<(usize, Step)>,
    ) -> Result<(), String> {
        let mut records = records.into_iter();
        let mut written = 0;
        let mut steps = steps.into_iter();
        while let Some((upto, step)) = steps.next() {
            let chunk: Vec<Record> = records.by_ref().take(upto - written).collect();
            written = upto;
            let result = self.write_records(chunk);
            let result = result.and_then(|()| self.take_step(&step));
            if let Err(e) = result {
                // This step's tiles and the later ones' are not on disk.
                self.give_back_steps(std::iter::once(step).chain(steps.map(|(_, s)| s)));
                return Err(e);
            }
        }
        self.write_records(records.collect())?;
        if self.journal.len() > self.cfg.compact_bytes
            && self.journal.len() > 2 * self.compacted_len
        {
            self.health.wants_compaction.store(true, Ordering::Relaxed);
        }
        Ok(())
    }

    fn write_records(&mut self, records: Vec<Record>) -> Result<(), String> {
        if records.is_empty() {
            return Ok(());
        }
        let first = self.journal.append(&records).map_err(|e| e.to_string())?;
        if records.iter().any(Record::must_sync) {
            self.journal.sync().map_err(|e| e.to_string())?;
        }
        for (i, r) in records.into_iter().enumerate() {
            self.applied(first + i as u64, r);
        }
        Ok(())
    }

    fn take_step(&mut self, step: &Step) -> Result<(), String> {
        // The records before it are on disk (synced: a tile must never say it holds
        // blocks the journal could lose).
        self.journal.sync().map_err(|e| e.to_string())?;
        let seq = self.journal.next_seq().saturating_sub(1);
        match step {
            Step::Tiles(TileWrite {
                job,
                grid,
                tiles,
                checkpoint,
            }) => {
                let (job, checkpoint) = (*job, *checkpoint);
                // An ended job's tiles are not kept.
                let Some(shadow) = self.shadows.get(&job) else {
                    return Ok(());
                };
                if !tiles.is_empty() {
                    let path = crate::tiles::tiles_path(&self.data_dir, job);
                    let file = match self.tiles.entry(job) {
                        std::collections::btree_map::Entry::Occupied(f) => f.into_mut(),
                        std::collections::btree_map::Entry::Vacant(v) => {
                            // One another grid's, or damaged (recovery did not use it): a
                            // new one.
                            let f = match TileFile::open(&path) {
                                Ok(Some(f)) if f.grid() == &**grid => f,
                                _ => TileFile::create(&path, grid).map_err(|e| e.to_string())?,
                            };
                            v.insert(f)
                        }
                    };
                    for (i, t) in tiles {
                        file.write(*i, seq, t).map_err(|e| e.to_string())?;
                    }
                    file.sync().map_err(|e| e.to_string())?;
                }
                if checkpoint {
                    shadow
                        .checkpoint(job, seq)
                        .save(&self.data_dir)
                        .map_err(|e| e.to_string())?;
                }
            }
            Step::Compact => {
                let before = self.journal.len();
                self.journal
                    .rewrite(&self.job_records)
                    .map_err(|e| e.to_string())?;
                self.compacted_len = self.journal.len();
                tracing::info!(before, after = self.compacted_len, "journal compacted");
            }
        }
        Ok(())
    }

    /// Updates the shadows for a record now on disk.
    fn applied(&mut self, seq: u64, r: Record) {
        let job = r.job();
        match &r {
            Record::JobSubmitted(_) | Record::JobReset { .. } => {
                if matches!(r, Record::JobReset { .. })
                    && let Some(s) = self.shadows.get_mut(&job)
                {
                    // Its film starts over: so do its files.
                    *s = Shadow::default();
                    self.tiles.remove(&job);
                    checkpoint::remove_film(&self.data_dir, job);
                    self.synced.set(job, (0, 0));
                }
                keep_job_record(&mut self.job_records, seq, r);
            }
            Record::JobEnded { .. } => {
                self.shadows.remove(&job);
                self.tiles.remove(&job);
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
                if let Some(s) = self.shadows.get_mut(&job) {
                    s.apply(&r);
                }
            }
        }
    }
}

mod read;

pub(crate) use read::*;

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
        let this = read::DATA_FORMAT;
        assert_eq!(
            std::fs::read_to_string(dir.join("format")).unwrap(),
            format!("{this}\n")
        );
        check_format(&dir).unwrap();
        // Another format (the last one's, or a later one's): refused, naming the dir and
        // both formats, and left as it is.
        for other in [format!("{}\n", this - 1), format!("{}\n", this + 1)] {
            let other = other.as_str();
            std::fs::write(dir.join("format"), other).unwrap();
            let e = check_format(&dir).unwrap_err();
            assert!(
                e.contains(&dir.display().to_string())
                    && e.contains(&format!("format {}", other.trim())),
                "{e}"
            );
            assert!(e.contains(&format!("reads format {this}")), "{e}");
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
