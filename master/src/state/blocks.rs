//! Finished blocks: which are merged, which dropped, and their acknowledgements. See
//! the module docs of [`crate::state`] for the rules; merged blocks are journalled
//! here, never written.

use std::time::Duration;

use rayfarm_core::PixelBlock;
use rayfarm_protocol::{JobId, LeaseId, WorkerId};

use super::{Reply, State};
use crate::durable::{Entry, TileWrite};
use crate::journal::Record;
use crate::scheduler::{BucketState, Verdict};

impl State {
    pub(super) fn block_done(
        &mut self,
        id: WorkerId,
        (epoch, lease): (u64, LeaseId),
        job: JobId,
        block: PixelBlock,
        render_ns: u64,
        now: Duration,
    ) -> Reply {
        if block.pixels.len() as u64 != block.bucket.rect.area() {
            return Reply::Close(format!(
                "block for lease {lease} holds {} pixels, its rectangle {}",
                block.pixels.len(),
                block.bucket.rect.area()
            ));
        }
        let render_secs = render_ns as f64 * 1e-9;
        if epoch != self.incarnation {
            self.earlier_block(id, (epoch, lease), job, block, render_ns);
            return Reply::Continue;
        }
        let Some(&(holder, ljob, index)) = self.leases.get(&lease) else {
            // Not a lease we granted (or its job was forgotten): nothing to merge.
            self.ack(id, epoch, lease);
            return Reply::Continue;
        };
        // Re-sent on a later connection than the one it was leased to: merge it only if
        // its bucket is still cut the way the lease had it.
        let resent = holder != id;
        if resent {
            let current = self
                .sched
                .job(ljob)
                .and_then(|jb| jb.buckets().get(index as usize).copied());
            if ljob != job || current != Some(block.bucket) {
                self.stale(job, block.bucket.sample_count());
                self.ack(id, epoch, lease);
                return Reply::Continue;
            }
        }
        match self
            .sched
            .on_block_done(holder, lease, &block.bucket, render_secs, now)
        {
            Verdict::Merge { job, .. } => {
                if let Err(why) = self.commit(job, id, (epoch, lease), block, render_ns, true) {
                    return Reply::Close(why);
                }
                self.ack(id, epoch, lease);
                Reply::Continue
            }
            Verdict::Duplicate { job, index } => {
                tracing::debug!(%job, index, %lease, "duplicate block dropped");
                self.dropped(job, block.bucket.sample_count());
                self.ack(id, epoch, lease);
                Reply::Continue
            }
            Verdict::Unknown => {
                self.ack(id, epoch, lease);
                Reply::Continue
            }
            Verdict::Mismatch { .. } if resent => {
                self.stale(job, block.bucket.sample_count());
                self.ack(id, epoch, lease);
                Reply::Continue
            }
            Verdict::Mismatch { expected } => Reply::Close(format!(
                "block for lease {lease} covers {:?}, the lease is for {expected:?}",
                block.bucket
            )),
        }
    }

    /// A block of a lease an earlier incarnation granted: merged if the scheduler has its
    /// bucket, exactly, pending (then the bucket's next assignment is settled at once),
    /// dropped otherwise. Acknowledged either way.
    fn earlier_block(
        &mut self,
        id: WorkerId,
        (epoch, lease): (u64, LeaseId),
        job: JobId,
        block: PixelBlock,
        render_ns: u64,
    ) {
        // A uniform job's buckets are the same after a restart, and an adaptive job's
        // current pass too (its plan is journalled); a photon job's gather buckets are
        // not pending until its pass is shot again.
        let live = self
            .jobs
            .get(&job)
            .is_some_and(|j| !j.state.is_final() && j.photons.is_none());
        let pending =
            live && epoch < self.incarnation
                && !self.adopted.contains_key(&(job, block.bucket))
                && self.sched.job(job).is_some_and(|jb| {
                    jb.buckets().iter().enumerate().any(|(i, b)| {
                        *b == block.bucket && jb.state(i as u32) == BucketState::Pending
                    })
                });
        if !pending {
            tracing::debug!(%job, epoch, %lease, "block of an earlier lease dropped");
            self.stale(job, block.bucket.sample_count());
            self.ack(id, epoch, lease);
            return;
        }
        let bucket = block.bucket;
        if let Err(why) = self.commit(job, id, (epoch, lease), block, render_ns, false) {
            tracing::warn!(%job, "held block of an earlier lease: {why}");
            self.ack(id, epoch, lease);
            return;
        }
        self.adopted
            .insert((job, bucket), (render_ns as f64 * 1e-9).max(1e-6));
        if let Some(j) = self.jobs.get_mut(&job) {
            j.recovery.blocks_adopted += 1;
        }
        tracing::info!(%job, epoch, %lease, "held block of an earlier incarnation merged");
        self.ack(id, epoch, lease);
    }

    fn stale(&mut self, job: JobId, samples: u64) {
        if let Some(j) = self.jobs.get_mut(&job) {
            j.recovery.blocks_stale += 1;
            j.recovery.samples_dropped += samples;
        }
    }

    /// A block of this incarnation's lease that was not merged (a later copy).
    fn dropped(&mut self, job: JobId, samples: u64) {
        if let Some(j) = self.jobs.get_mut(&job) {
            j.recovery.samples_dropped += samples;
        }
    }

    /// Merges a block the scheduler said to merge (or one held through a restart), and
    /// journals it. `rendered_now`: rendered in this incarnation (so, if it was in
    /// flight at the restart, rendered again).
    fn commit(
        &mut self,
        job: JobId,
        id: WorkerId,
        (epoch, lease): (u64, LeaseId),
        block: PixelBlock,
        render_ns: u64,
        rendered_now: bool,
    ) -> Result<(), String> {
        let j = self
            .jobs
            .get_mut(&job)
            .expect("scheduler knows only our jobs");
        // The lease's bucket lies inside the film by construction.
        let finals = j
            .film
            .merge(&block)
            .map_err(|e| format!("block for lease {lease}: {e}"))?;
        let samples = block.bucket.sample_count();
        j.samples_done += samples;
        j.blocks.push(rayfarm_protocol::BlockRecord {
            bucket: block.bucket,
            worker: id,
            render_s: (render_ns as f64 * 1e-9) as f32,
        });
        if rendered_now
            && j.in_flight
                .iter()
                .any(|f| crate::durable::inside(&block.bucket, f))
        {
            j.recovery.samples_rerendered += samples;
        }
        if let Some(n) = self.nodes.get_mut(&id) {
            n.buckets_done += 1;
            n.samples_done += samples;
            n.render_ns += render_ns as u128;
        }
        self.journal(Record::BlockCommitted {
            job,
            epoch,
            lease,
            block,
        });
        self.keep_tiles(job, &finals);
        Ok(())
    }

    /// After a merge into `job`'s film (journalled first, so that what is sent here is
    /// as of that record): hands the writer the tiles the merge made final, and lets go
    /// of them; and every `checkpoint_every` blocks, or once the tiles merged into since
    /// the last checkpoint hold [`CHECKPOINT_BYTES`], a checkpoint of those. Without a
    /// data dir, everything stays in memory.
    pub(super) fn keep_tiles(&mut self, job: JobId, finals: &[usize]) {
        // Without a data dir, or once it cannot be written, the films hold everything.
        let Some(writer) = self.writer.as_ref().filter(|w| w.failed().is_none()) else {
            return;
        };
        let Some(j) = self.jobs.get_mut(&job) else {
            return;
        };
        let grid = j.film.grid().clone();
        let tiles: Vec<_> = finals
            .iter()
            .filter_map(|&i| Some((i, j.film.take_final(i)?)))
            .collect();
        if !tiles.is_empty() {
            writer.send(Entry::Tiles(TileWrite {
                job,
                grid: grid.clone(),
                tiles,
                checkpoint: false,
            }));
        }
        if j.film.merges_since_copy() >= self.durability.checkpoint_every.max(1)
            || j.film.dirty_bytes() >= CHECKPOINT_BYTES
        {
            self.checkpoint(job);
        }
    }

    /// Takes back the final tiles a failed writer could not write.
    pub(crate) fn reclaim_tiles(&mut self) {
        let Some(w) = &self.writer else {
            return;
        };
        for (job, i, tile) in w.take_unwritten_tiles() {
            if let Some(j) = self.jobs.get_mut(&job) {
                j.film.put_back(i, tile);
            }
        }
    }

    /// Sends a checkpoint of `job`: copies of its tiles merged into since the last one,
    /// then (the writer) its committed and leased buckets.
    pub(super) fn checkpoint(&mut self, job: JobId) {
        let (Some(writer), Some(j)) = (&self.writer, self.jobs.get_mut(&job)) else {
            return;
        };
        writer.send(Entry::Tiles(TileWrite {
            job,
            grid: j.film.grid().clone(),
            tiles: j.film.take_dirty(),
            checkpoint: true,
        }));
    }
}

/// Bytes of tiles merged into since a job's last checkpoint that call for the next one:
/// what a restart would otherwise read back out of the journal, and a bound on what a
/// checkpoint copies.
const CHECKPOINT_BYTES: u64 = 256 << 20;
