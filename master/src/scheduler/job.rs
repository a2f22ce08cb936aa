//! One job's buckets as the scheduler sees them: their state, their merge counts, the
//! order in which pending ones go out, and what is known of their cost.
//!
//! A job's bucket list only grows: splitting a running bucket shrinks its rows in place
//! and appends the remainder as a new bucket of the same tile. Whatever the splits,
//! the buckets cover each (pixel, sample) of the image exactly once.

use std::cmp::Reverse;
use std::collections::{BTreeSet, HashMap};

use rayfarm_core::{Bucket, Rect};
use rayfarm_protocol::WorkerId;

use super::model::Rates;

/// How far a worker's rate may move before the tiles it measured are re-keyed.
const REKEY_FRAC: f64 = 0.02;

/// A bucket's state within its job.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BucketState {
    /// Waiting for a worker.
    Pending,
    /// Held under at least one live lease.
    Leased,
    /// Merged.
    Done,
}

/// Per-job counters: what proves each bucket entered the film exactly once.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct JobCounters {
    /// Buckets merged.
    pub merged: u32,
    /// Blocks dropped because their bucket was merged already (or their lease was dead
    /// and the job gone).
    pub duplicates: u32,
    /// Leases that ended without a block: expired, handed back, or their worker lost.
    pub reassigned: u32,
    /// Leases issued (endgame copies included).
    pub leases: u32,
    /// Running buckets split, their remainder queued as a new bucket.
    pub splits: u32,
    /// Endgame copies issued: second leases on a bucket already leased.
    pub copies: u32,
    /// Leases cancelled because another copy of their bucket merged first.
    pub cancelled: u32,
}

/// Where a pending bucket stands in the queue: lower goes out first.
///
/// First the probe pass (buckets whose samples start at 0 in a job with later passes),
/// then, when the policy orders by cost, the most expensive estimate first; ties in
/// bucket order. For a sequential policy the key is the bucket index alone.
pub(crate) type QueueKey = (u8, Reverse<u64>, u32);

/// A job's buckets. See the module docs.
#[derive(Clone, Debug)]
pub struct JobBuckets {
    /// Higher runs first.
    pub(crate) priority: i32,
    /// The buckets; split-offs are appended.
    pub(crate) buckets: Vec<Bucket>,
    /// `tile[i]`: the tile (distinct rectangle of the original layout) bucket `i` came from.
    pub(crate) tile: Vec<u32>,
    /// `state[i]` is bucket `i`'s state.
    pub(crate) state: Vec<BucketState>,
    /// Pending buckets by queue key: exactly the buckets in state `Pending`.
    pub(crate) queue: BTreeSet<QueueKey>,
    /// `key[i]`: bucket `i`'s queue key while it is pending.
    pub(crate) key: Vec<QueueKey>,
    /// `merges[i]`: how often bucket `i` was merged. Invariant: 0 or 1.
    pub(crate) merges: Vec<u32>,
    /// `holders[i]`: live leases on bucket `i`. Invariant: `Leased` ⇔ holders > 0
    /// (for buckets not yet merged).
    pub(crate) holders: Vec<u32>,
    /// Per tile, once a bucket of it was rendered: seconds per pixel-sample on one thread
    /// of the worker that rendered it, and that worker. Times that worker's current rate
    /// (pixel-samples per second) it is the tile's relative cost (1.0 ≈ the job's mean),
    /// evaluated when used, so costs learned early stay consistent as rates firm up.
    pub(crate) tile_obs: Vec<Option<(f64, WorkerId)>>,
    /// Tiles learned from each worker, for re-keying when its rate moves, and the rate
    /// they were last keyed at.
    pub(crate) tiles_by_worker: std::collections::BTreeMap<WorkerId, (Vec<u32>, f64)>,
    /// Buckets of each tile, for re-keying when the tile's cost is learned.
    pub(crate) tile_buckets: Vec<Vec<u32>>,
    /// The tile of each rectangle of the original layout (and of later passes).
    pub(crate) tile_of_rect: HashMap<Rect, u32>,
    /// `qwork[i]`: the work bucket `i` was queued with (valid while pending).
    pub(crate) qwork: Vec<f64>,
    /// Σ `qwork` over the queue: estimated pending work, in mean pixel-samples.
    pub(crate) queued_work: f64,
    /// Whether pending buckets are ordered by estimated cost (else by index).
    pub(crate) by_cost: bool,
    /// Whether the job has a probe pass (its buckets do not all start at sample 0).
    pub(crate) has_probe: bool,
    /// Counters.
    pub(crate) counters: JobCounters,
    /// Cancelled jobs keep their record for status but take no more work.
    pub(crate) cancelled: bool,
}

impl JobBuckets {
    /// A job whose buckets all wait, keyed by cost (`by_cost`) or by index.
    pub(crate) fn new(priority: i32, buckets: Vec<Bucket>, by_cost: bool) -> Self {
        let n = buckets.len();
        let mut tiles: HashMap<Rect, u32> = HashMap::new();
        let mut tile = Vec::with_capacity(n);
        let mut tile_buckets: Vec<Vec<u32>> = Vec::new();
        for (i, b) in buckets.iter().enumerate() {
            let next = tiles.len() as u32;
            let t = *tiles.entry(b.rect).or_insert(next);
            if t as usize == tile_buckets.len() {
                tile_buckets.push(Vec::new());
            }
            tile_buckets[t as usize].push(i as u32);
            tile.push(t);
        }
        let has_probe = buckets.iter().any(|b| b.samples.start > 0);
        let mut job = Self {
            priority,
            tile_obs: vec![None; tile_buckets.len()],
            tiles_by_worker: Default::default(),
            tile_buckets,
            tile_of_rect: tiles,
            tile,
            state: vec![BucketState::Pending; n],
            queue: BTreeSet::new(),
            key: vec![(0, Reverse(0), 0); n],
            merges: vec![0; n],
            holders: vec![0; n],
            qwork: vec![0.0; n],
            queued_work: 0.0,
            buckets,
            by_cost,
            has_probe,
            counters: JobCounters::default(),
            cancelled: false,
        };
        let rates = Rates::default();
        for i in 0..n as u32 {
            job.enqueue(i, &rates);
        }
        job
    }

    /// The first pending bucket in queue order.
    pub fn first_pending(&self) -> Option<u32> {
        if self.cancelled {
            return None;
        }
        self.queue.first().map(|k| k.2)
    }

    /// The last pending bucket in queue order (the cheapest, when ordered by cost).
    pub fn last_pending(&self) -> Option<u32> {
        if self.cancelled {
            return None;
        }
        self.queue.last().map(|k| k.2)
    }

    /// Pending bucket indices, in queue order.
    pub fn pending(&self) -> impl Iterator<Item = u32> + '_ {
        self.queue.iter().map(|k| k.2)
    }

    /// Number of pending buckets.
    pub fn pending_count(&self) -> usize {
        if self.cancelled { 0 } else { self.queue.len() }
    }

    /// The buckets, split-offs last.
    pub fn buckets(&self) -> &[Bucket] {
        &self.buckets
    }

    /// Bucket `i`'s state.
    pub fn state(&self, i: u32) -> BucketState {
        self.state[i as usize]
    }

    /// Live leases on bucket `i`.
    pub fn holders(&self, i: u32) -> u32 {
        self.holders[i as usize]
    }

    /// The job's priority.
    pub fn priority(&self) -> i32 {
        self.priority
    }

    /// Counters so far.
    pub fn counters(&self) -> &JobCounters {
        &self.counters
    }

    /// How often each bucket was merged (index = bucket index).
    pub fn merges(&self) -> &[u32] {
        &self.merges
    }

    /// Whether every bucket is merged.
    pub fn is_complete(&self) -> bool {
        self.counters.merged as usize == self.buckets.len()
    }

    /// Whether the job was cancelled.
    pub fn is_cancelled(&self) -> bool {
        self.cancelled
    }

    /// Relative cost per pixel-sample of bucket `i`: 1.0 (the mean) while its tile is
    /// unknown.
    pub fn cost_per_sample(&self, i: u32, rates: &Rates) -> f64 {
        match self.tile_obs[self.tile[i as usize] as usize] {
            Some((secs, w)) => rates.rate_or_mean(w).map_or(1.0, |r| secs * r),
            None => 1.0,
        }
    }

    /// Estimated work of bucket `i`, in mean pixel-samples.
    pub fn work(&self, i: u32, rates: &Rates) -> f64 {
        self.buckets[i as usize].sample_count() as f64 * self.cost_per_sample(i, rates)
    }

    /// Estimated work still pending, in mean pixel-samples (as queued).
    pub fn pending_work(&self) -> f64 {
        if self.cancelled {
            0.0
        } else {
            self.queued_work.max(0.0)
        }
    }

    fn key_of(&self, i: u32, rates: &Rates) -> QueueKey {
        let b = &self.buckets[i as usize];
        let probe = u8::from(!(self.has_probe && b.samples.start == 0));
        if self.by_cost {
            (probe, Reverse(self.work(i, rates).round() as u64), i)
        } else {
            (0, Reverse(0), i)
        }
    }

    /// Puts bucket `i` in the queue as pending.
    pub(crate) fn enqueue(&mut self, i: u32, rates: &Rates) {
        self.state[i as usize] = BucketState::Pending;
        let k = self.key_of(i, rates);
        self.key[i as usize] = k;
        if self.queue.insert(k) {
            let w = self.work(i, rates);
            self.qwork[i as usize] = w;
            self.queued_work += w;
        }
    }

    /// Takes bucket `i` out of the queue (it was pending).
    pub(crate) fn dequeue(&mut self, i: u32) -> bool {
        let removed = self.queue.remove(&self.key[i as usize]);
        if removed {
            self.queued_work -= self.qwork[i as usize];
        }
        removed
    }

    /// Appends `bucket` as a new pending bucket of tile `tile`; returns its index.
    pub(crate) fn push_split(&mut self, bucket: Bucket, tile: u32, rates: &Rates) -> u32 {
        let i = self.buckets.len() as u32;
        self.buckets.push(bucket);
        self.tile.push(tile);
        self.state.push(BucketState::Pending);
        self.key.push((0, Reverse(0), i));
        self.merges.push(0);
        self.holders.push(0);
        self.qwork.push(0.0);
        self.tile_buckets[tile as usize].push(i);
        self.enqueue(i, rates);
        i
    }

    /// Appends `buckets` as pending (a later pass of the job: an adaptive job's next
    /// samples). A rectangle seen before is the same tile, so its learned cost carries
    /// over. Returns the new buckets' indices.
    pub(crate) fn extend(&mut self, buckets: Vec<Bucket>, rates: &Rates) -> std::ops::Range<u32> {
        let first = self.buckets.len() as u32;
        for b in buckets {
            let next = self.tile_of_rect.len() as u32;
            let t = *self.tile_of_rect.entry(b.rect).or_insert(next);
            if t as usize == self.tile_buckets.len() {
                self.tile_buckets.push(Vec::new());
                self.tile_obs.push(None);
            }
            self.push_split(b, t, rates);
        }
        first..self.buckets.len() as u32
    }

    /// Learns tile `t`'s cost: `secs` per pixel-sample on one thread of `worker` (the
    /// first observation of a tile wins).
    pub(crate) fn learn_cost(&mut self, t: u32, secs: f64, worker: WorkerId, rates: &Rates) {
        if !secs.is_finite() || secs <= 0.0 || self.tile_obs[t as usize].is_some() {
            return;
        }
        self.tile_obs[t as usize] = Some((secs, worker));
        let keyed_at = rates.rate(worker).unwrap_or(0.0);
        self.tiles_by_worker
            .entry(worker)
            .or_insert_with(|| (Vec::new(), keyed_at))
            .0
            .push(t);
        if self.by_cost {
            self.rekey_tile(t, rates);
        }
    }

    /// `worker`'s rate moved: re-key the pending buckets of the tiles it measured, once
    /// it has moved by more than [`REKEY_FRAC`] since they were keyed (a worker measures
    /// ever more tiles, and re-keying them all at each of its blocks grew with the job).
    pub(crate) fn rekey_worker(&mut self, worker: WorkerId, rates: &Rates) {
        if !self.by_cost {
            return;
        }
        let Some(rate) = rates.rate(worker) else {
            return;
        };
        let Some((tiles, keyed_at)) = self.tiles_by_worker.get_mut(&worker) else {
            return;
        };
        if (rate - *keyed_at).abs() <= REKEY_FRAC * keyed_at.abs() {
            return;
        }
        *keyed_at = rate;
        let tiles = tiles.clone();
        for t in tiles {
            self.rekey_tile(t, rates);
        }
    }

    fn rekey_tile(&mut self, t: u32, rates: &Rates) {
        for k in 0..self.tile_buckets[t as usize].len() {
            let i = self.tile_buckets[t as usize][k];
            if self.state[i as usize] == BucketState::Pending && self.dequeue(i) {
                self.enqueue(i, rates);
            }
        }
    }
}
