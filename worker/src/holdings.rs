//! What the worker holds from one connection to the next: the leases on the render
//! threads or queued for them (they keep rendering while the master is unreachable),
//! the built scenes they need, and every finished block the master has not
//! acknowledged (`BlockAck`). Leases are keyed by `(epoch, lease)`, the master
//! incarnation and the lease id, since a restarted master counts lease ids from 1
//! again. Large blocks finished while offline are spilled to `CACHE_DIR/held/` (and
//! delivered by the next worker process on this cache dir if this one dies). The
//! session (`crate::session`) decides what to send; this module only keeps.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::PathBuf;
use std::sync::Arc;

use rayfarm_core::{AssetId, AssetStore, Bucket, PixelBlock, SceneDescription};
use rayfarm_protocol::{JobId, LeaseId, PhotonBucket, WorkerToMaster};

use crate::pool::{Control, Done};
use crate::render::BuiltScene;

/// How many finished leases are remembered with the end row of their block (see
/// `Holdings::finished`).
const FINISHED_KEPT: usize = 1024;

/// A job as the worker knows it (kept across connections once its scene is built).
pub(crate) struct JobSlot {
    pub(crate) description: Arc<SceneDescription>,
    pub(crate) assets: AssetStore,
    /// Assets requested and not yet received.
    pub(crate) missing: BTreeSet<AssetId>,
    /// Built once; `None` while assets arrive or the build runs.
    pub(crate) scene: Option<Arc<dyn BuiltScene>>,
    /// Buckets assigned before the scene (and the photon maps it waits for) was ready.
    pub(crate) waiting: Vec<(LeaseId, Bucket)>,
    /// Photon maps announced ([`MasterToWorker::PhotonMap`]) and not yet received; the
    /// job's buckets wait for them.
    pub(crate) maps_pending: BTreeSet<AssetId>,
    /// Photon maps received before the scene was built, loaded once it is.
    pub(crate) maps_ready: Vec<Vec<u8>>,
    /// Photon buckets assigned before the scene was ready.
    pub(crate) photons_waiting: Vec<(LeaseId, PhotonBucket)>,
}

/// A lease as the worker keeps it: `(master epoch, lease id)`.
pub(crate) type Key = (u64, LeaseId);

/// A lease handed to the pool (queued or on a render thread).
pub(crate) struct Held {
    pub(crate) job: JobId,
    pub(crate) bucket: Bucket,
    /// The session that was assigned it: only that session reports its progress.
    pub(crate) session: u64,
    /// The pool's task shares it: shrink, cancel and progress go through it.
    pub(crate) control: Arc<Control>,
}

/// A finished block the master has not acknowledged.
pub(crate) enum Unacked {
    /// In memory.
    Memory {
        job: JobId,
        block: PixelBlock,
        render_ns: u64,
    },
    /// Spilled: the file holds the encoded `BlockDone`.
    Disk { job: JobId, path: PathBuf },
}

/// What the worker holds across connections. See the module docs.
pub(crate) struct Holdings {
    pub(crate) jobs: HashMap<JobId, JobSlot>,
    /// Leases on the render threads or queued for them; a lease leaves when its block
    /// is finished, or at once when it is cancelled or shrunk to nothing.
    pub(crate) in_pool: BTreeMap<Key, Held>,
    /// Where the blocks of recently finished leases ended (`FINISHED_KEPT` newest), to
    /// answer a shrink that crossed the block on the wire.
    pub(crate) finished: BTreeMap<Key, u32>,
    /// Finished blocks not yet acknowledged, oldest lease first.
    pub(crate) unacked: BTreeMap<Key, Unacked>,
    /// `CACHE_DIR/held`.
    spill_dir: PathBuf,
    /// Blocks larger than this (in memory) are spilled while offline.
    spill_over: usize,
}

impl Holdings {
    /// Nothing held yet but the blocks a previous process spilled to `spill_dir`.
    pub(crate) fn open(spill_dir: PathBuf, spill_over: usize) -> std::io::Result<Self> {
        rayfarm_protocol::private::create_dir_all(&spill_dir)?;
        let mut unacked = BTreeMap::new();
        for entry in std::fs::read_dir(&spill_dir)? {
            let path = entry?.path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
            let parts: Vec<u64> = name
                .strip_suffix(".blk")
                .map(|n| n.split('-').filter_map(|p| p.parse().ok()).collect())
                .unwrap_or_default();
            match parts[..] {
                [epoch, lease, job] => {
                    let job = JobId(job);
                    unacked.insert((epoch, LeaseId(lease)), Unacked::Disk { job, path });
                }
                // A spill cut short by a crash, or not ours.
                _ => {
                    let _ = std::fs::remove_file(&path);
                }
            }
        }
        if !unacked.is_empty() {
            tracing::info!(blocks = unacked.len(), dir = %spill_dir.display(), "blocks held from before");
        }
        Ok(Self {
            jobs: HashMap::new(),
            in_pool: BTreeMap::new(),
            finished: BTreeMap::new(),
            unacked,
            spill_dir,
            spill_over,
        })
    }

    /// Blocks waiting for the master's acknowledgement.
    pub(crate) fn unacked(&self) -> usize {
        self.unacked.len()
    }

    /// A render thread is done with a task: records its block as unacknowledged;
    /// returns its key when there is a block to send.
    pub(crate) fn finish(&mut self, done: Done) -> Option<Key> {
        let key = (done.session, done.lease);
        self.in_pool.remove(&key)?;
        let block = done.block.filter(|_| self.jobs.contains_key(&done.job))?;
        self.finished.insert(key, block.bucket.rect.y1);
        if self.finished.len() > FINISHED_KEPT {
            self.finished.pop_first();
        }
        self.unacked.insert(
            key,
            Unacked::Memory {
                job: done.job,
                block,
                render_ns: done.render_ns,
            },
        );
        Some(key)
    }

    /// The connection is gone: forget jobs whose scene is not built (the master
    /// requeues their leases), spill large blocks.
    pub(crate) fn went_offline(&mut self) {
        self.jobs.retain(|_, slot| slot.scene.is_some());
        self.spill_large();
    }

    /// Writes blocks larger than `spill_over` to `spill_dir` (temporary name, then
    /// renamed, so a crash never leaves half a block under a real name).
    pub(crate) fn spill_large(&mut self) {
        let size = std::mem::size_of::<rayfarm_core::PixelSums>();
        for (&(epoch, lease), u) in self.unacked.iter_mut() {
            let Unacked::Memory {
                job,
                block,
                render_ns,
            } = u
            else {
                continue;
            };
            if block.pixels.len() * size <= self.spill_over {
                continue;
            }
            let (job, path) = (
                *job,
                self.spill_dir
                    .join(format!("{epoch}-{}-{}.blk", lease.0, job.0)),
            );
            let msg = block_done((epoch, lease), job, block.clone(), *render_ns);
            let tmp = path.with_extension("tmp");
            let written = postcard::to_stdvec(&msg)
                .map_err(std::io::Error::other)
                .and_then(|bytes| rayfarm_protocol::private::write(&tmp, bytes))
                .and_then(|()| std::fs::rename(&tmp, &path));
            match written {
                Ok(()) => *u = Unacked::Disk { job, path },
                Err(e) => tracing::warn!(path = %path.display(), "cannot spill a held block: {e}"),
            }
        }
    }

    /// The message that delivers `key`'s block, read back from disk if spilled.
    pub(crate) fn message(&self, key: Key) -> Option<WorkerToMaster> {
        match self.unacked.get(&key)? {
            Unacked::Memory {
                job,
                block,
                render_ns,
            } => Some(block_done(key, *job, block.clone(), *render_ns)),
            Unacked::Disk { path, .. } => match std::fs::read(path)
                .map_err(|e| e.to_string())
                .and_then(|b| postcard::from_bytes(&b).map_err(|e| e.to_string()))
            {
                Ok(m) => Some(m),
                Err(e) => {
                    tracing::warn!(path = %path.display(), "held block unreadable, dropped: {e}");
                    None
                }
            },
        }
    }

    /// The master acknowledged `key`'s block.
    pub(crate) fn acked(&mut self, key: Key) {
        if let Some(Unacked::Disk { path, .. }) = self.unacked.remove(&key) {
            let _ = std::fs::remove_file(path);
        }
    }

    /// Forgets the blocks of a job the master dropped.
    pub(crate) fn drop_job_blocks(&mut self, job: JobId) {
        let keys: Vec<Key> = self
            .unacked
            .iter()
            .filter(|(_, u)| match u {
                Unacked::Memory { job: j, .. } | Unacked::Disk { job: j, .. } => *j == job,
            })
            .map(|(k, _)| *k)
            .collect();
        for k in keys {
            self.acked(k);
        }
    }
}

fn block_done(
    (epoch, lease): Key,
    job: JobId,
    block: PixelBlock,
    render_ns: u64,
) -> WorkerToMaster {
    WorkerToMaster::BlockDone {
        lease,
        epoch,
        job,
        block,
        render_ns,
    }
}
