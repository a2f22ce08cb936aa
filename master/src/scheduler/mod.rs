//! Bucket scheduling: pure state. No sockets, no clocks — callers pass `now`.
//!
//! Events go in (`add_job`, `on_worker_joined`, `on_bucket_requested`, `on_progress`,
//! `on_block_done`, `on_shrunk`, `on_lease_returned`, `on_heartbeat`, `on_worker_lost`,
//! `cancel_job`, `tick`) and [`Output`]s come out of [`Scheduler::poll`]. The master
//! daemon drives it from its connections; the cluster simulator ([`crate::sim`]) drives
//! the same machine from simulated events. Which bucket goes where is the [`Policy`]'s
//! choice; everything that makes results safe is here:
//!
//! - every assignment is a lease with a deadline, renewed by the worker's heartbeats;
//!   a lease past its deadline, handed back, or held by a lost worker puts its bucket
//!   back in the queue (unless another copy still holds it);
//! - lease ids are never reused, so a late block is always recognised: the first
//!   completed copy of a bucket is merged, any later copy is a duplicate and dropped,
//!   and live copies are cancelled;
//! - a split is two-phase: the holder is asked to stop at a row ([`Output::Shrink`]) and
//!   only its answer ([`Scheduler::on_shrunk`]) shrinks the lease and queues the rows
//!   below as a new bucket, so no row is ever rendered into the film twice;
//! - per job, `merges[i]` counts how often bucket `i` was merged: at most once, ever.

mod avail;
mod dispatch;
mod idmap;
mod job;
mod model;
mod notail;
mod policy;
#[cfg(test)]
mod script;
mod tail;

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::Duration;

use rayfarm_core::{Bucket, Rect};
use rayfarm_protocol::{JobId, LeaseId, WorkerId};

pub use job::{BucketState, JobBuckets, JobCounters};
pub use model::Rates;
pub use notail::{NoTail, NoTailConfig};
pub use policy::{Fcfs, LeaseView, Pick, Policy, View};

/// How often progress reports may make idle workers look again.
const PROGRESS_REFRESH: Duration = Duration::from_millis(10);

/// How long prefetch slots the policy refused wait to be asked again while neither the
/// queue nor their worker changes: a round over every waiting node at every event
/// grew with the cluster (measured on 330 and 1,000 nodes).
const FULL_ROUND: Duration = Duration::from_millis(100);

/// The change log is cut past this length; a reader that fell behind rescans.
const CHANGES_MAX: usize = 1 << 16;

/// The policy names `policy_by_name` knows, default first.
pub const POLICIES: [&str; 2] = ["notail", "fcfs"];

/// A policy by its name (`notail`, the default, or `fcfs`).
pub fn policy_by_name(name: &str) -> Option<Box<dyn Policy>> {
    match name {
        "notail" => Some(Box::new(NoTail::default())),
        "fcfs" => Some(Box::new(Fcfs)),
        _ => None,
    }
}

/// One bucket of one job handed to one worker.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Assignment {
    /// Who renders it.
    pub worker: WorkerId,
    /// Under which lease.
    pub lease: LeaseId,
    /// Which job.
    pub job: JobId,
    /// The bucket's index within the job.
    pub index: u32,
    /// The bucket itself.
    pub bucket: Bucket,
}

/// What the scheduler asks its driver to do or know.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Output {
    /// Send this bucket to this worker.
    Assign(Assignment),
    /// A lease passed its deadline; its bucket is back in the queue.
    Expired {
        /// The worker that held it.
        worker: WorkerId,
        /// The lease.
        lease: LeaseId,
        /// Its job.
        job: JobId,
        /// Its bucket index.
        index: u32,
    },
    /// Ask `worker` to stop `lease`'s bucket before image row `rows_end`.
    Shrink {
        /// The holder.
        worker: WorkerId,
        /// The lease.
        lease: LeaseId,
        /// Absolute image row.
        rows_end: u32,
    },
    /// Another copy merged first: `worker` should stop `lease` and send nothing.
    Cancel {
        /// The holder.
        worker: WorkerId,
        /// The lease.
        lease: LeaseId,
    },
    /// Every bucket of the job has been merged.
    JobComplete(JobId),
}

/// What to do with a finished block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The first copy of this bucket: merge it into the job's film.
    Merge {
        /// The job.
        job: JobId,
        /// The bucket index.
        index: u32,
    },
    /// The bucket was merged already: drop the block.
    Duplicate {
        /// The job.
        job: JobId,
        /// The bucket index.
        index: u32,
    },
    /// The lease is not one we issued, or its job is gone: drop the block.
    Unknown,
    /// The block's bucket differs from the lease's: a broken or lying worker.
    Mismatch {
        /// What the lease was for.
        expected: Bucket,
    },
}

/// A split asked of a lease's holder, waiting for its answer.
#[derive(Clone, Copy, Debug)]
struct ShrinkAsk {
    /// The worker the rows below will go to; one of its slots is reserved meanwhile.
    to: WorkerId,
}

/// A lease ever issued. Kept after it ends so a late block is still recognised.
#[derive(Clone, Copy, Debug)]
struct LeaseRecord {
    job: JobId,
    index: u32,
    worker: WorkerId,
    /// The bucket as leased now (a split shrinks it).
    bucket: Bucket,
    /// `Some(assigned + lease_ttl)` while live; `None` once it ended (block, expiry,
    /// return, loss). Heartbeats renew the worker ([`WorkerSlot::heard`]), not each
    /// lease: the lease lives until the later of the two.
    deadline: Option<Duration>,
    started: bool,
    rows_done: u32,
    progress_at: Duration,
    /// The first report that said started: (when, rows done then). With the latest
    /// report it gives the observed pace.
    first_started: Option<(Duration, u32)>,
    /// A split under way.
    shrink: Option<ShrinkAsk>,
    /// The holder refused a split once: do not ask again.
    refused: bool,
}

/// Every lease ever issued, by id. Ids are dense from 1, so a vector indexed by id is
/// both the smallest and the fastest map (policies look leases up on every decision).
#[derive(Debug, Default)]
struct LeaseTable {
    /// `slots[id - 1]`; `None` once its job was forgotten.
    slots: Vec<Option<LeaseRecord>>,
}

impl LeaseTable {
    fn slot(id: LeaseId) -> Option<usize> {
        (id.0 as usize).checked_sub(1)
    }

    fn get(&self, id: &LeaseId) -> Option<&LeaseRecord> {
        self.slots.get(Self::slot(*id)?)?.as_ref()
    }

    fn get_mut(&mut self, id: &LeaseId) -> Option<&mut LeaseRecord> {
        self.slots.get_mut(Self::slot(*id)?)?.as_mut()
    }

    fn contains_key(&self, id: &LeaseId) -> bool {
        self.get(id).is_some()
    }

    /// Records lease `id`, which must be the next id.
    fn insert(&mut self, id: LeaseId, rec: LeaseRecord) {
        debug_assert_eq!(Self::slot(id), Some(self.slots.len()));
        self.slots.push(Some(rec));
    }

    fn retain(&mut self, mut keep: impl FnMut(&LeaseId, &LeaseRecord) -> bool) {
        for (i, s) in self.slots.iter_mut().enumerate() {
            if s.as_ref().is_some_and(|r| !keep(&LeaseId(i as u64 + 1), r)) {
                *s = None;
            }
        }
    }

    #[cfg(test)]
    fn iter(&self) -> impl DoubleEndedIterator<Item = (LeaseId, &LeaseRecord)> {
        self.slots
            .iter()
            .enumerate()
            .filter_map(|(i, s)| s.as_ref().map(|r| (LeaseId(i as u64 + 1), r)))
    }
}

impl std::ops::Index<&LeaseId> for LeaseTable {
    type Output = LeaseRecord;
    fn index(&self, id: &LeaseId) -> &LeaseRecord {
        self.get(id).expect("a lease we issued")
    }
}

/// A registered worker.
#[derive(Clone, Debug, Default)]
struct WorkerSlot {
    /// Render threads it reported (for policies that weigh nodes).
    threads: u32,
    /// Its last heartbeat: every lease it holds lives until `lease_ttl` after it (or
    /// after its assignment, if later). One write per heartbeat, whatever it holds.
    heard: Option<Duration>,
    /// Buckets requested and not yet assigned.
    wanted: u32,
    /// Of `wanted`, slots waiting for the answer to a split asked on their behalf.
    reserved: u32,
    /// Live leases.
    leases: BTreeSet<LeaseId>,
    /// Its key in `Core::hungry` while it has a free slot.
    hungry_key: Option<SpeedKey>,
    /// Its key in `Core::idle` while it has an idle thread.
    idle_key: Option<SpeedKey>,
}

/// Workers fastest first: (learned rate as f64 bits, reversed; worker). The bits of a
/// non-negative f64 order as the value does; unknown rates come last, by id.
type SpeedKey = (std::cmp::Reverse<u64>, WorkerId);

impl WorkerSlot {
    fn free(&self) -> u32 {
        self.wanted.saturating_sub(self.reserved)
    }

    /// A render thread has nothing to do and nothing promised: its free slots are not
    /// all prefetch slots.
    fn has_idle_thread(&self) -> bool {
        self.free() > 0 && (self.leases.len() as u32 + self.reserved) < self.threads.max(1)
    }
}

/// The scheduler's state, apart from its policy (which reads it through a [`View`]).
#[derive(Debug)]
struct Core {
    /// How long a lease lives without a heartbeat.
    lease_ttl: Duration,
    jobs: BTreeMap<JobId, JobBuckets>,
    /// Job ids in run order: priority (higher first), then submission.
    order: Vec<JobId>,
    /// By id; iterated in no meaningful order (see `idmap`).
    workers: idmap::IdMap<WorkerId, WorkerSlot>,
    /// Workers with `free() > 0`, fastest first.
    hungry: BTreeSet<SpeedKey>,
    /// Of `hungry`, those with an idle thread (`has_idle_thread`), fastest first: with
    /// nothing pending, only they are asked (for a split or a copy; a prefetch slot
    /// waits for the queue).
    idle: BTreeSet<SpeedKey>,
    leases: LeaseTable,
    /// Leases with a deadline.
    live: BTreeSet<LeaseId>,
    rates: Rates,
    /// Last lease id issued; ids increase from 1 and are never reused.
    last_lease: u64,
    /// Bumped by every event that changes what a policy would decide.
    generation: u64,
    /// Bumped when work is queued (a job added, a bucket requeued, split rows queued) or
    /// the set of workers changes: the events that can turn a refusal into a pick at
    /// once, where other events only move estimates.
    queue_epoch: u64,
    /// Prefetch slots whose worker changed (slots, leases or rate) since the last
    /// prefetch round: only they are asked again until the queue changes or
    /// [`FULL_ROUND`] passes.
    dirty: BTreeSet<SpeedKey>,
    /// When the last prefetch round asked every hungry worker, at which queue epoch.
    full_round: Option<(Duration, u64)>,
    /// When progress reports last refreshed the policy's view.
    progress_refresh: Duration,
    /// Workers whose leases changed (assigned, reported on, ended, shrunk), in event
    /// order, so a policy that keeps per-lease estimates re-reads those workers instead
    /// of every lease at every event. Entry 0 has sequence number `changes_base`.
    changes: Vec<WorkerId>,
    changes_base: u64,
    /// Whether a policy took [`View::changes_end`] since the last entry: then a repeat
    /// must be logged again, or that reader would miss it.
    changes_read: std::cell::Cell<bool>,
    out: VecDeque<Output>,
    /// (job, worker) pairs the worker declined ([`Scheduler::exclude`]): a pick of that
    /// job for that worker is not carried out.
    excluded: BTreeSet<(JobId, WorkerId)>,
}

/// The scheduler. See the module docs.
pub struct Scheduler {
    core: Core,
    policy: Box<dyn Policy>,
}

impl std::fmt::Debug for Scheduler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scheduler")
            .field("policy", &self.policy.name())
            .field("jobs", &self.core.jobs.len())
            .field("workers", &self.core.workers.len())
            .finish()
    }
}

impl Scheduler {
    /// A scheduler whose leases live `lease_ttl` past the last heartbeat.
    pub fn new(lease_ttl: Duration, policy: Box<dyn Policy>) -> Self {
        Self {
            core: Core {
                lease_ttl,
                jobs: BTreeMap::new(),
                order: Vec::new(),
                workers: idmap::IdMap::default(),
                hungry: BTreeSet::new(),
                idle: BTreeSet::new(),
                leases: LeaseTable::default(),
                live: BTreeSet::new(),
                rates: Rates::default(),
                last_lease: 0,
                generation: 0,
                queue_epoch: 0,
                dirty: BTreeSet::new(),
                full_round: None,
                progress_refresh: Duration::ZERO,
                changes: Vec::new(),
                changes_base: 0,
                changes_read: std::cell::Cell::new(false),
                out: VecDeque::new(),
                excluded: BTreeSet::new(),
            },
            policy,
        }
    }

    /// The policy's name.
    pub fn policy_name(&self) -> &'static str {
        self.policy.name()
    }

    /// The next output, if any. Drain after every event.
    pub fn poll(&mut self) -> Option<Output> {
        self.core.out.pop_front()
    }

    /// Queues a job. Its buckets go out in the policy's order.
    pub fn add_job(&mut self, job: JobId, priority: i32, buckets: Vec<Bucket>, now: Duration) {
        let empty = buckets.is_empty();
        let jb = JobBuckets::new(priority, buckets, self.policy.orders_by_cost());
        self.core.jobs.insert(job, jb);
        self.core.reorder();
        if empty {
            self.core.out.push_back(Output::JobComplete(job));
        }
        self.fill(now);
    }

    /// Adds buckets to a job, complete or not (an adaptive job's next pass). They go out
    /// like the job's others; [`Output::JobComplete`] comes again when every bucket,
    /// old and new, is merged. Returns the new buckets' indices, or `None` for an
    /// unknown or cancelled job.
    pub fn extend_job(
        &mut self,
        job: JobId,
        buckets: Vec<Bucket>,
        now: Duration,
    ) -> Option<std::ops::Range<u32>> {
        let core = &mut self.core;
        let jb = core.jobs.get_mut(&job).filter(|jb| !jb.cancelled)?;
        let added = jb.extend(buckets, &core.rates);
        core.generation += 1;
        core.queue_epoch += 1;
        if added.is_empty() && jb.is_complete() {
            core.out.push_back(Output::JobComplete(job));
        }
        self.fill(now);
        Some(added)
    }

    /// Stops a job: its pending buckets are withdrawn and its live leases end. Blocks
    /// that still arrive for it are [`Verdict::Unknown`]. Returns the workers that
    /// held leases of it.
    pub fn cancel_job(&mut self, job: JobId) -> Vec<WorkerId> {
        let core = &mut self.core;
        core.generation += 1;
        let Some(jb) = core.jobs.get_mut(&job) else {
            return Vec::new();
        };
        jb.cancelled = true;
        jb.queue.clear();
        // Nothing stays leased; what was not merged is left undone.
        for st in &mut jb.state {
            if *st == BucketState::Leased {
                *st = BucketState::Pending;
            }
        }
        let live: Vec<(LeaseId, WorkerId)> = core
            .live
            .iter()
            .map(|id| (*id, core.leases[id]))
            .filter(|(_, r)| r.job == job)
            .map(|(id, r)| (id, r.worker))
            .collect();
        let mut holders = BTreeSet::new();
        for (lease, worker) in live {
            core.end_lease(lease);
            holders.insert(worker);
        }
        holders.into_iter().collect()
    }

    /// Forgets a finished or cancelled job and its lease records.
    pub fn forget_job(&mut self, job: JobId) {
        let core = &mut self.core;
        core.jobs.remove(&job);
        core.leases.retain(|_, r| r.job != job);
        core.live.retain(|id| core.leases.contains_key(id));
        core.reorder();
    }

    /// A worker with `threads` render threads registered. It gets nothing until it asks.
    pub fn on_worker_joined(&mut self, worker: WorkerId, threads: u32) {
        self.core.generation += 1;
        self.core.queue_epoch += 1;
        self.core.workers.entry(worker).or_default().threads = threads;
    }

    /// Render threads a worker reported at registration.
    pub fn threads_of(&self, worker: WorkerId) -> Option<u32> {
        self.core.workers.get(&worker).map(|w| w.threads)
    }

    /// The worker wants `count` more buckets.
    pub fn on_bucket_requested(&mut self, worker: WorkerId, count: u32, now: Duration) {
        if let Some(w) = self.core.workers.get_mut(&worker) {
            w.wanted = w.wanted.saturating_add(count);
            self.core.touch(worker);
            self.fill(now);
        }
    }

    /// The worker is alive: its leases live another `lease_ttl`.
    pub fn on_heartbeat(&mut self, worker: WorkerId, now: Duration) {
        if let Some(w) = self.core.workers.get_mut(&worker) {
            w.heard = Some(now);
        }
    }

    /// The worker reports how far `lease` got (rows finished from the top).
    pub fn on_progress(
        &mut self,
        worker: WorkerId,
        lease: LeaseId,
        started: bool,
        rows_done: u32,
        now: Duration,
    ) {
        let core = &mut self.core;
        if let Some(rec) = core.leases.get_mut(&lease)
            && rec.worker == worker
            && rec.deadline.is_some()
        {
            rec.started |= started;
            rec.rows_done = rows_done.min(rec.bucket.rect.height());
            rec.progress_at = now;
            if started && rec.first_started.is_none() {
                rec.first_started = Some((now, rec.rows_done));
            }
            core.note(worker);
            // Progress refines estimates. Idle workers look again at most every
            // PROGRESS_REFRESH: recomputing on every report of a thousand nodes would be
            // most of the scheduler's work.
            if !core.hungry.is_empty() && now >= core.progress_refresh + PROGRESS_REFRESH {
                core.progress_refresh = now;
                core.generation += 1;
                self.fill(now);
            }
        }
    }

    /// A block arrived under `lease` for `bucket`, rendered in `render_secs` on one
    /// thread. Says whether to merge it.
    pub fn on_block_done(
        &mut self,
        worker: WorkerId,
        lease: LeaseId,
        bucket: &Bucket,
        render_secs: f64,
        now: Duration,
    ) -> Verdict {
        let core = &mut self.core;
        core.generation += 1;
        let Some(rec) = core.leases.get(&lease).copied() else {
            return Verdict::Unknown;
        };
        let Some(jb) = core.jobs.get_mut(&rec.job) else {
            return Verdict::Unknown;
        };
        if *bucket != rec.bucket || rec.worker != worker {
            return Verdict::Mismatch {
                expected: rec.bucket,
            };
        }
        // What it taught us, before its lease ends. A block that lost a race against a
        // split answer still measured real work.
        let tile = jb.tile[rec.index as usize];
        let samples = bucket.sample_count().max(1) as f64;
        core.rates.observe(worker, samples, render_secs);
        jb.learn_cost(tile, render_secs / samples, worker, &core.rates);
        jb.rekey_worker(worker, &core.rates);
        core.note(worker);
        if rec.deadline.is_some() {
            core.end_lease(lease);
        }
        let (job, index) = (rec.job, rec.index);
        let jb = core.jobs.get_mut(&job).expect("checked above");
        if jb.cancelled {
            jb.counters.duplicates += 1;
            return Verdict::Unknown;
        }
        if jb.state[index as usize] == BucketState::Done {
            jb.counters.duplicates += 1;
            return Verdict::Duplicate { job, index };
        }
        jb.state[index as usize] = BucketState::Done;
        jb.dequeue(index);
        jb.merges[index as usize] += 1;
        jb.counters.merged += 1;
        let complete = jb.is_complete();
        // Live copies of this bucket are now waste: cancel them.
        if jb.holders[index as usize] > 0 {
            let copies: Vec<(LeaseId, WorkerId)> = core
                .live
                .iter()
                .map(|id| (*id, core.leases[id]))
                .filter(|(_, r)| r.job == job && r.index == index)
                .map(|(id, r)| (id, r.worker))
                .collect();
            for (l, w) in copies {
                core.end_lease(l);
                core.jobs.get_mut(&job).expect("live").counters.cancelled += 1;
                core.out.push_back(Output::Cancel {
                    worker: w,
                    lease: l,
                });
            }
        }
        if complete {
            core.out.push_back(Output::JobComplete(job));
        }
        self.fill(now);
        Verdict::Merge { job, index }
    }

    /// The holder of `lease` answered a split: it stops before image row `rows_end`.
    /// Its bucket's first row means it gave the bucket up unrendered; its last row
    /// (or beyond) means it refused.
    pub fn on_shrunk(&mut self, worker: WorkerId, lease: LeaseId, rows_end: u32, now: Duration) {
        let core = &mut self.core;
        core.generation += 1;
        let Some(rec) = core.leases.get_mut(&lease) else {
            return;
        };
        if rec.worker != worker || rec.deadline.is_none() {
            return;
        }
        let Some(ask) = rec.shrink.take() else {
            return;
        };
        let r = rec.bucket.rect;
        let (job, index) = (rec.job, rec.index);
        core.release(ask.to);
        core.note(worker);
        if rows_end >= r.y1 {
            core.leases.get_mut(&lease).expect("live").refused = true;
        } else if rows_end <= r.y0 {
            // Given up whole: the bucket moves, without counting as lost.
            core.end_lease(lease);
            let jb = core.jobs.get_mut(&job).expect("live lease, live job");
            if jb.holders[index as usize] == 0 && jb.state[index as usize] == BucketState::Leased {
                jb.enqueue(index, &core.rates);
                jb.counters.splits += 1;
                if core.workers.get(&ask.to).is_some_and(|w| w.free() > 0) {
                    core.assign(ask.to, job, index, false, now);
                } else {
                    core.queue_epoch += 1;
                }
            }
        } else {
            let rec = core.leases.get_mut(&lease).expect("live");
            let top = Bucket {
                rect: Rect { y1: rows_end, ..r },
                samples: rec.bucket.samples,
            };
            let rest = Bucket {
                rect: Rect { y0: rows_end, ..r },
                samples: rec.bucket.samples,
            };
            rec.bucket = top;
            let jb = core.jobs.get_mut(&job).expect("live lease, live job");
            jb.buckets[index as usize] = top;
            let tile = jb.tile[index as usize];
            let new = jb.push_split(rest, tile, &core.rates);
            jb.counters.splits += 1;
            if core.workers.get(&ask.to).is_some_and(|w| w.free() > 0) {
                core.assign(ask.to, job, new, false, now);
            } else {
                core.queue_epoch += 1;
            }
        }
        self.fill(now);
    }

    /// `worker` declined `job` (its scene will not fit there): from now on no bucket,
    /// copy or split rows of it go to that worker. The worker hands back what it holds
    /// of the job itself. While the policy's first choice for the worker is that job,
    /// the worker waits (other workers take the job).
    pub fn exclude(&mut self, job: JobId, worker: WorkerId) {
        self.core.excluded.insert((job, worker));
    }

    /// The worker hands a lease back unrendered.
    pub fn on_lease_returned(&mut self, worker: WorkerId, lease: LeaseId, now: Duration) {
        self.core.generation += 1;
        match self.core.leases.get(&lease) {
            Some(rec) if rec.worker == worker && rec.deadline.is_some() => {}
            _ => return,
        }
        self.core.requeue(lease);
        self.fill(now);
    }

    /// The worker's connection ended: its leases go back to the queue.
    pub fn on_worker_lost(&mut self, worker: WorkerId, now: Duration) {
        let core = &mut self.core;
        core.generation += 1;
        let Some(w) = core.workers.get(&worker) else {
            return;
        };
        for lease in w.leases.clone() {
            core.requeue(lease);
        }
        if let Some(w) = core.workers.remove(&worker) {
            w.hungry_key.map(|k| core.hungry.remove(&k));
            w.idle_key.map(|k| core.idle.remove(&k));
        }
        core.queue_epoch += 1;
        core.rates.forget(worker);
        // A split asked on its behalf still completes when the holder answers; with
        // no one to take them, the rows below are queued for anyone.
        self.fill(now);
    }

    /// Time passes: leases past their deadline end and their buckets go back.
    pub fn tick(&mut self, now: Duration) {
        let core = &mut self.core;
        core.generation += 1;
        let ttl = core.lease_ttl;
        // A worker heard from within the TTL keeps all its leases alive.
        let mut expired: Vec<LeaseId> = core
            .workers
            .values()
            .filter(|w| w.heard.is_none_or(|h| h + ttl <= now))
            .flat_map(|w| w.leases.iter().copied())
            .filter(|id| core.leases[id].deadline.is_some_and(|d| d <= now))
            .collect();
        expired.sort_unstable();
        for lease in expired {
            let rec = core.leases[&lease];
            core.requeue(lease);
            core.out.push_back(Output::Expired {
                worker: rec.worker,
                lease,
                job: rec.job,
                index: rec.index,
            });
        }
        self.fill(now);
    }

    /// A job's buckets and counters.
    pub fn job(&self, job: JobId) -> Option<&JobBuckets> {
        self.core.jobs.get(&job)
    }

    /// Live leases a worker holds.
    pub fn leases_of(&self, worker: WorkerId) -> usize {
        self.core.workers.get(&worker).map_or(0, |w| w.leases.len())
    }

    /// Buckets a worker asked for and has not received.
    pub fn wanted_by(&self, worker: WorkerId) -> u32 {
        self.core.workers.get(&worker).map_or(0, |w| w.wanted)
    }

    /// What the scheduler learned of worker speeds.
    pub fn rates(&self) -> &Rates {
        &self.core.rates
    }

    /// Hands out work as the policy picks: first to workers with an idle thread, then
    /// (while anything is queued) to prefetch slots, each fastest first, each round
    /// until the policy says a slower worker would get nothing either
    /// ([`Policy::ask_slower`]). A round costs the workers it serves, not the cluster.
    fn fill(&mut self, now: Duration) {
        self.fill_round(now, true);
        if self.core.jobs.values().any(|j| j.pending_count() > 0) {
            self.fill_round(now, false);
        }
    }

    /// One round of [`Scheduler::fill`]: idle threads, or prefetch slots.
    fn fill_round(&mut self, now: Duration, idle: bool) {
        use std::ops::Bound::{Excluded, Unbounded};
        let core = &mut self.core;
        if !idle {
            let full = core
                .full_round
                .is_none_or(|(t, e)| e != core.queue_epoch || now >= t + FULL_ROUND);
            if !full {
                // Only workers that changed. A pick changes what the others would be
                // offered, so after one the round goes on over everyone.
                let dirty = std::mem::take(&mut core.dirty);
                let before = core.generation;
                for (_, worker) in dirty {
                    self.serve(now, worker, false);
                }
                if self.core.generation == before {
                    return;
                }
            }
            self.core.full_round = Some((now, self.core.queue_epoch));
            self.core.dirty.clear();
        }
        let mut after = None;
        loop {
            let set = if idle {
                &self.core.idle
            } else {
                &self.core.hungry
            };
            let next = match after {
                None => set.first(),
                Some(a) => set.range((Excluded(a), Unbounded)).next(),
            };
            let Some(&key) = next else {
                return;
            };
            after = Some(key);
            if !self.serve(now, key.1, idle) {
                return;
            }
        }
    }

    /// Asks the policy for `worker`'s idle threads (or prefetch slots) until it is
    /// served or refused; returns whether a slower worker should be asked too.
    fn serve(&mut self, now: Duration, worker: WorkerId, idle: bool) -> bool {
        // The idle round asked those with an idle thread already.
        let wants = |core: &Core| {
            core.workers.get(&worker).is_some_and(|w| {
                if idle {
                    w.has_idle_thread()
                } else {
                    w.free() > 0 && !w.has_idle_thread()
                }
            })
        };
        while wants(&self.core) {
            let view = View {
                core: &self.core,
                now,
            };
            match self.policy.pick(&view, worker) {
                Some(pick) if self.core.excludes(worker, &pick) => return true,
                Some(pick) => self.carry_out(worker, pick, now),
                None => return self.policy.ask_slower(),
            }
        }
        true
    }

    fn carry_out(&mut self, worker: WorkerId, pick: Pick, now: Duration) {
        let name = self.policy.name();
        let core = &mut self.core;
        core.generation += 1;
        match pick {
            Pick::Pending { job, index } => core.assign(worker, job, index, false, now),
            Pick::Copy { job, index } => {
                // A copy taken while a split is under way would cover rows the split
                // hands to someone else.
                assert!(
                    !core.live.iter().any(|id| {
                        let r = &core.leases[id];
                        r.job == job && r.index == index && r.shrink.is_some()
                    }),
                    "policy {name} copied bucket {index} of job {job} during its split"
                );
                core.assign(worker, job, index, true, now)
            }
            Pick::Split { lease, rows_end } => {
                let view = core.lease_view(lease);
                let r = view.bucket.rect;
                assert!(
                    core.live.contains(&lease)
                        && view.splittable
                        && view.worker != worker
                        && (r.y0..r.y1).contains(&rows_end),
                    "policy {name} asked an impossible split of lease {lease} at row {rows_end}"
                );
                core.leases.get_mut(&lease).expect("live").shrink = Some(ShrinkAsk { to: worker });
                core.note(view.worker);
                let w = core.workers.get_mut(&worker).expect("hungry worker exists");
                w.reserved += 1;
                core.touch(worker);
                core.out.push_back(Output::Shrink {
                    worker: view.worker,
                    lease,
                    rows_end,
                });
            }
        }
    }
}
