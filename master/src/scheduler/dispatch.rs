//! The operations the scheduler's events are made of, on its `Core`: assigning a bucket
//! to a worker, ending and releasing leases, requeueing, the change log (`note`,
//! `touch`) and the views the policy reads. Pure state driven by `now`, as the rest of
//! the scheduler; it must not choose buckets (the policy does).

use super::*;

impl Core {
    pub(super) fn lease_view(&self, id: LeaseId) -> LeaseView {
        let r = &self.leases[&id];
        let holders = self.jobs.get(&r.job).map_or(0, |j| j.holders(r.index));
        LeaseView {
            lease: id,
            worker: r.worker,
            job: r.job,
            index: r.index,
            bucket: r.bucket,
            started: r.started,
            rows_done: r.rows_done,
            progress_at: r.progress_at,
            first_started: r.first_started,
            shrinking: r.shrink.is_some(),
            splittable: holders == 1
                && r.shrink.is_none()
                && !r.refused
                && r.bucket.rect.height() >= 2,
        }
    }

    /// Logs that `worker`'s leases changed (see `changes`). A repeat of the last entry
    /// is dropped unless someone read the log since (a progress report names each of
    /// a worker's leases in turn).
    pub(super) fn note(&mut self, worker: WorkerId) {
        if !self.changes_read.get() && self.changes.last() == Some(&worker) {
            return;
        }
        if self.changes.len() >= CHANGES_MAX {
            self.changes_base += self.changes.len() as u64;
            self.changes.clear();
        }
        self.changes.push(worker);
        self.changes_read.set(false);
    }

    /// Files `worker` under `hungry` and `idle` as its slots and rate now say.
    pub(super) fn touch(&mut self, worker: WorkerId) {
        let Some(w) = self.workers.get(&worker) else {
            return;
        };
        let rate = self.rates.rate_or_mean(worker).unwrap_or(0.0).max(0.0);
        let key = (std::cmp::Reverse(rate.to_bits()), worker);
        let hungry = (w.free() > 0).then_some(key);
        let idle = w.has_idle_thread().then_some(key);
        let (old_hungry, old_idle) = (w.hungry_key, w.idle_key);
        for (set, old, new) in [
            (&mut self.hungry, old_hungry, hungry),
            (&mut self.idle, old_idle, idle),
        ] {
            if old != new {
                if let Some(k) = old {
                    set.remove(&k);
                }
                if let Some(k) = new {
                    set.insert(k);
                }
            }
        }
        if let Some(k) = hungry {
            self.dirty.insert(k);
        }
        let w = self.workers.get_mut(&worker).expect("checked");
        w.hungry_key = hungry;
        w.idle_key = idle;
    }

    /// Ends a live lease (no requeue). Releases a split reservation made on it.
    pub(super) fn end_lease(&mut self, lease: LeaseId) {
        let Some(rec) = self.leases.get_mut(&lease) else {
            return;
        };
        if rec.deadline.take().is_none() {
            return;
        }
        let ask = rec.shrink.take();
        let (worker, job, index) = (rec.worker, rec.job, rec.index);
        self.live.remove(&lease);
        self.note(worker);
        if let Some(w) = self.workers.get_mut(&worker) {
            w.leases.remove(&lease);
        }
        self.touch(worker);
        if let Some(jb) = self.jobs.get_mut(&job) {
            jb.holders[index as usize] -= 1;
        }
        if let Some(ask) = ask {
            self.release(ask.to);
        }
    }

    pub(super) fn release(&mut self, worker: WorkerId) {
        if let Some(w) = self.workers.get_mut(&worker) {
            w.reserved = w.reserved.saturating_sub(1);
        }
        self.touch(worker);
    }

    /// Ends a live lease without a block: its bucket is pending again unless another
    /// lease still holds it or it was merged meanwhile.
    pub(super) fn requeue(&mut self, lease: LeaseId) {
        let Some(rec) = self.leases.get(&lease).copied() else {
            return;
        };
        if rec.deadline.is_none() {
            return;
        }
        self.end_lease(lease);
        if let Some(jb) = self.jobs.get_mut(&rec.job) {
            jb.counters.reassigned += 1;
            let i = rec.index as usize;
            if jb.state[i] == BucketState::Leased && jb.holders[i] == 0 && !jb.cancelled {
                jb.enqueue(rec.index, &self.rates);
                self.queue_epoch += 1;
            }
        }
    }

    /// Whether `pick` would give `worker` work of a job it declined.
    pub(super) fn excludes(&self, worker: WorkerId, pick: &Pick) -> bool {
        if self.excluded.is_empty() {
            return false;
        }
        let job = match *pick {
            Pick::Pending { job, .. } | Pick::Copy { job, .. } => job,
            Pick::Split { lease, .. } => self.leases[&lease].job,
        };
        self.excluded.contains(&(job, worker))
    }

    pub(super) fn assign(
        &mut self,
        worker: WorkerId,
        job: JobId,
        index: u32,
        copy: bool,
        now: Duration,
    ) {
        let jb = self.jobs.get_mut(&job).expect("policy picked a known job");
        if copy {
            assert_eq!(
                jb.state[index as usize],
                BucketState::Leased,
                "a copy of bucket {index} of job {job}, which is not leased"
            );
            jb.counters.copies += 1;
        } else {
            assert!(
                jb.dequeue(index),
                "bucket {index} of job {job} picked, but it is not pending"
            );
        }
        jb.state[index as usize] = BucketState::Leased;
        jb.holders[index as usize] += 1;
        jb.counters.leases += 1;
        let bucket = jb.buckets[index as usize];
        self.last_lease += 1;
        let lease = LeaseId(self.last_lease);
        self.leases.insert(
            lease,
            LeaseRecord {
                job,
                index,
                worker,
                bucket,
                deadline: Some(now + self.lease_ttl),
                started: false,
                rows_done: 0,
                progress_at: now,
                first_started: None,
                shrink: None,
                refused: false,
            },
        );
        self.live.insert(lease);
        self.note(worker);
        let w = self.workers.get_mut(&worker).expect("hungry worker exists");
        w.wanted -= 1;
        w.leases.insert(lease);
        self.touch(worker);
        self.out.push_back(Output::Assign(Assignment {
            worker,
            lease,
            job,
            index,
            bucket,
        }));
    }

    pub(super) fn reorder(&mut self) {
        self.queue_epoch += 1;
        let mut order: Vec<JobId> = self.jobs.keys().copied().collect();
        order.sort_by_key(|id| (std::cmp::Reverse(self.jobs[id].priority), *id));
        self.order = order;
    }
}
