//! Which bucket goes to which worker: the seam the scheduling policies plug into.
//!
//! A policy only chooses; it never changes state. The [`super::Scheduler`] owns
//! leases, deadlines and counters and asks the policy once per free slot, through a
//! read-only [`View`] of jobs, live leases and learned rates. A choice is a [`Pick`]:
//! a pending bucket, a second copy of a leased one, or a split of a running one.

use std::time::Duration;

use rayfarm_core::Bucket;
use rayfarm_protocol::{JobId, LeaseId, WorkerId};

use super::{Core, JobBuckets};

/// A policy's choice for one free slot of one worker.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pick {
    /// Lease this pending bucket.
    Pending {
        /// The job.
        job: JobId,
        /// The bucket index.
        index: u32,
    },
    /// Lease another copy of this leased bucket (the endgame): the first block wins.
    Copy {
        /// The job.
        job: JobId,
        /// The bucket index.
        index: u32,
    },
    /// Ask `lease`'s holder to stop before image row `rows_end`; the rows below go to
    /// the asking worker once the holder agrees.
    Split {
        /// The running (or queued) lease to split.
        lease: LeaseId,
        /// Absolute image row, inside the lease's bucket (its top row moves it whole).
        rows_end: u32,
    },
}

/// A live lease as a policy sees it.
#[derive(Clone, Copy, Debug)]
pub struct LeaseView {
    /// The lease.
    pub lease: LeaseId,
    /// Its holder.
    pub worker: WorkerId,
    /// Its job.
    pub job: JobId,
    /// Its bucket index.
    pub index: u32,
    /// Its bucket now (a split shrinks it).
    pub bucket: Bucket,
    /// Whether the holder reported it started.
    pub started: bool,
    /// Rows finished, as last reported.
    pub rows_done: u32,
    /// When that report came (the assignment time before any).
    pub progress_at: Duration,
    /// The first report that said started: when, and rows done then.
    pub first_started: Option<(Duration, u32)>,
    /// Whether it may be split: one holder, no split under way, not refused before, and
    /// at least two rows.
    pub splittable: bool,
    /// A split of it is under way (it may be neither split nor copied until answered).
    pub shrinking: bool,
}

/// What a policy may look at.
#[derive(Clone, Copy)]
pub struct View<'a> {
    pub(super) core: &'a Core,
    pub(super) now: Duration,
}

impl std::fmt::Debug for View<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("View").field("now", &self.now).finish()
    }
}

impl<'a> View<'a> {
    /// Jobs in run order (priority, then submission), with their bucket state.
    pub fn jobs(&self) -> impl Iterator<Item = (JobId, &'a JobBuckets)> + 'a {
        self.core.order.iter().map(|id| (*id, &self.core.jobs[id]))
    }

    /// One job.
    pub fn job(&self, job: JobId) -> Option<&'a JobBuckets> {
        self.core.jobs.get(&job)
    }

    /// The time of the event being handled.
    pub fn now(&self) -> Duration {
        self.now
    }

    /// Changes with every event: a policy may cache what it derived from the view
    /// under the same generation.
    pub fn generation(&self) -> u64 {
        self.core.generation
    }

    /// Changes when work is queued or workers come and go (see `Core::queue_epoch`):
    /// a policy that remembers a refusal must look again when it changes.
    pub fn queue_epoch(&self) -> u64 {
        self.core.queue_epoch
    }

    /// Live leases a worker holds.
    pub fn held(&self, worker: WorkerId) -> usize {
        self.core.workers.get(&worker).map_or(0, |w| w.leases.len())
    }

    /// Live leases, in lease order.
    pub fn leases(&self) -> impl Iterator<Item = LeaseView> + 'a {
        let core = self.core;
        core.live.iter().map(move |id| core.lease_view(*id))
    }

    /// A live lease, as it is now.
    pub fn lease(&self, id: LeaseId) -> Option<LeaseView> {
        // Live means it has a deadline (the table lookup is an index; `live` is a tree).
        let live = self
            .core
            .leases
            .get(&id)
            .is_some_and(|r| r.deadline.is_some());
        live.then(|| self.core.lease_view(id))
    }

    /// How many leases are live.
    pub fn live_count(&self) -> usize {
        self.core.live.len()
    }

    /// Workers whose leases changed since change number `seq` (repeats possible), or
    /// `None` when the log no longer reaches back that far: then rescan everything.
    pub fn changes_since(&self, seq: u64) -> Option<&'a [WorkerId]> {
        let core = self.core;
        let skip = seq.checked_sub(core.changes_base)?;
        core.changes.get(skip as usize..)
    }

    /// The change number the next change will get: pass it to
    /// [`View::changes_since`] next time.
    pub fn changes_end(&self) -> u64 {
        self.core.changes_read.set(true);
        self.core.changes_base + self.core.changes.len() as u64
    }

    /// Live leases of one worker.
    pub fn leases_of(&self, worker: WorkerId) -> impl Iterator<Item = LeaseView> + 'a {
        let core = self.core;
        core.workers
            .get(&worker)
            .into_iter()
            .flat_map(|w| w.leases.iter())
            .map(move |id| core.lease_view(*id))
    }

    /// Registered workers.
    pub fn workers(&self) -> impl Iterator<Item = WorkerId> + 'a {
        self.core.workers.keys().copied()
    }

    /// How many workers are registered.
    pub fn worker_count(&self) -> usize {
        self.core.workers.len()
    }

    /// Whether `worker` is registered.
    pub fn is_worker(&self, worker: WorkerId) -> bool {
        self.core.workers.contains_key(&worker)
    }

    /// Render threads of a worker.
    pub fn threads(&self, worker: WorkerId) -> u32 {
        self.core
            .workers
            .get(&worker)
            .map_or(1, |w| w.threads.max(1))
    }

    /// What the scheduler learned of worker rates.
    pub fn rates(&self) -> &'a super::Rates {
        &self.core.rates
    }

    /// A worker's learned rate (pixel-samples per thread-second), or the mean of known rates.
    pub fn rate(&self, worker: WorkerId) -> Option<f64> {
        self.core.rates.rate_or_mean(worker)
    }

    /// A worker's slots that want a bucket now (asked for, not assigned or reserved).
    pub fn free_slots(&self, worker: WorkerId) -> u32 {
        self.core.workers.get(&worker).map_or(0, |w| w.free())
    }

    /// Estimated work of a lease's bucket still to render, in mean pixel-samples.
    pub fn remaining_work(&self, l: &LeaseView) -> f64 {
        let job = &self.core.jobs[&l.job];
        let rows = l.bucket.rect.height().max(1) as f64;
        let frac = 1.0 - l.rows_done.min(l.bucket.rect.height()) as f64 / rows;
        job.work(l.index, &self.core.rates) * frac
    }

    /// Estimated seconds until `l` finishes, from its holder's rate and last report; a
    /// queued lease also waits for the holder's running ones. `None` without any rate.
    pub fn remaining_secs(&self, l: &LeaseView) -> Option<f64> {
        let rate = self.rate(l.worker)?;
        let own = self.remaining_work(l) / rate;
        if l.started {
            let since = self.now.saturating_sub(l.progress_at).as_secs_f64();
            let mut rem = own - since;
            // The pace observed between reports beats the model when the bucket's rows
            // cost more (or less) than its tile's estimate.
            if let Some((t0, r0)) = l.first_started {
                let rows = l.rows_done.saturating_sub(r0);
                let left = l.bucket.rect.height().saturating_sub(l.rows_done) as f64;
                let elapsed = l.progress_at.saturating_sub(t0).as_secs_f64();
                if rows > 0 && elapsed > 0.0 {
                    rem = left * elapsed / rows as f64 - since;
                } else {
                    // No row finished since the first report: expect the row in progress
                    // (and each after it) to take about as long again as it has so far.
                    let waited = self.now.saturating_sub(t0).as_secs_f64();
                    rem = rem.max(left.max(1.0) * waited);
                }
            }
            return Some(rem.max(0.0));
        }
        // Queued behind the holder's running buckets: wait for the first to finish.
        let wait = self
            .leases_of(l.worker)
            .filter(|o| o.started)
            .map(|o| {
                let since = self.now.saturating_sub(o.progress_at).as_secs_f64();
                (self.remaining_work(&o) / rate - since).max(0.0)
            })
            .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.min(v))))
            .unwrap_or(0.0);
        Some(wait + own)
    }
}

/// Chooses the next bucket for a worker with a free slot.
pub trait Policy: Send {
    /// A short name for logs and the simulator's reports.
    fn name(&self) -> &'static str;

    /// Whether pending buckets should be queued by estimated cost (most expensive first)
    /// rather than in bucket order. Fixed for the policy's lifetime.
    fn orders_by_cost(&self) -> bool {
        false
    }

    /// What `worker` should get for one free slot, or `None` to leave it empty.
    /// `Pending` must name a pending bucket, `Copy` a leased one, `Split` a splittable
    /// live lease of another worker.
    fn pick(&mut self, view: &View<'_>, worker: WorkerId) -> Option<Pick>;

    /// Asked right after [`Policy::pick`] refused a worker (the scheduler asks hungry
    /// workers fastest first): whether a slower one could still get something. `false`
    /// ends the round, so a policy whose offers favour faster nodes costs one refusal
    /// per event, not one per waiting node.
    fn ask_slower(&self) -> bool {
        true
    }
}

/// The paper's policy: first come, first served, buckets in sequential order.
/// The highest-priority job with pending work gives its lowest-numbered pending
/// bucket (so a bucket that came back goes out again first). No copies, no splits.
#[derive(Clone, Copy, Debug, Default)]
pub struct Fcfs;

impl Policy for Fcfs {
    fn name(&self) -> &'static str {
        "fcfs"
    }

    fn pick(&mut self, view: &View<'_>, _worker: WorkerId) -> Option<Pick> {
        view.jobs()
            .find_map(|(job, jb)| jb.first_pending().map(|index| Pick::Pending { job, index }))
    }

    fn ask_slower(&self) -> bool {
        // It refuses only when nothing is queued: then it has nothing for anyone.
        false
    }
}
