//! The default policy: no node idles while another holds the last bucket.
//!
//! Four rules, each a remedy for one way first-come-first-served leaves a tail:
//!
//! 1. **Cost-aware order.** Pending buckets go out most expensive first (longest
//!    processing time first). Costs are learned, not guessed: a job cut into a cheap
//!    probe pass and the rest learns each tile's cost from its probe bucket
//!    ([`JobBuckets::learn_cost`](super::JobBuckets)), and the scheduler queues by it.
//! 2. **Speed-aware assignment.** Near the end (when the pending work would be gone
//!    before this node finished the bucket), a node gets a bucket only if no other node
//!    would finish it sooner; otherwise it waits for rule 3 or 4.
//! 3. **Splitting.** An idle node asks the holder of the lease expected to finish last
//!    to stop part-way; the rows below come to the idle node, sized so both finish
//!    together. A queued lease can be moved whole.
//! 4. **Endgame copies.** When a lease cannot be split (one row, or its holder refused),
//!    an idle node that would finish a fresh copy sooner takes one; the first block
//!    wins and the other copy is cancelled.
//!
//! Everything here is estimation over a [`View`]; the scheduler keeps every result
//! safe whatever the estimates say.

use std::time::Duration;

use rayfarm_protocol::WorkerId;

use super::avail::AvailIndex;
use super::idmap::IdMap;
use super::policy::{Pick, Policy, View};
use super::tail::{Candidate, TailIndex};

/// Tuning of [`NoTail`].
#[derive(Clone, Copy, Debug)]
pub struct NoTailConfig {
    /// A split or copy must bring the finish forward by at least this many seconds…
    pub min_gain_s: f64,
    /// …and by at least this fraction of the holder's remaining time.
    pub min_gain_frac: f64,
    /// Live copies of one bucket at most, the original included.
    pub max_holders: u32,
    /// How many of the latest-finishing leases an idle node considers.
    pub candidates: usize,
}

impl Default for NoTailConfig {
    fn default() -> Self {
        Self {
            min_gain_s: 0.005,
            min_gain_frac: 0.1,
            max_holders: 2,
            candidates: 16,
        }
    }
}

/// How long cluster-wide sums stay fresh. Recomputing them at every decision made the
/// scheduler quadratic in the cluster size (measured on 330 and 1,000 nodes).
const REFRESH: Duration = Duration::from_millis(5);

/// How long the cluster's summed rate stays fresh: it moves only as rates are learned.
const CAPACITY_REFRESH: Duration = Duration::from_secs(1);

/// How long a refusal stands when nothing is queued and the node's own leases stay
/// as they were.
const RECHECK: Duration = Duration::from_millis(2);

/// The default policy. See the module docs.
#[derive(Debug, Default)]
pub struct NoTail {
    config: NoTailConfig,
    /// The latest-finishing live leases and the work in flight.
    tail: TailIndex,
    /// Σ rate × threads over the workers, and when it was computed: rates move slowly,
    /// so it is reused for [`CAPACITY_REFRESH`].
    capacity: Option<(Duration, f64)>,
    /// When each worker's thread frees (rule 2 compares a node with every other).
    avail: AvailIndex,
    /// When `avail` was last brought up to date: it is reused for [`REFRESH`].
    avail_at: Option<Duration>,
    /// Per bucket work (as f64 bits), the two earliest finishes over `avail`: (best,
    /// its worker, second best). Valid until `avail` is next updated; every idle node asks about
    /// the same one or two buckets, and a scan of the whole table per ask made the
    /// scheduler quadratic in the cluster size.
    best_finish: IdMap<u64, (f64, WorkerId, f64)>,
    /// A worker that got nothing: when, and the (queue epoch, its lease count) then.
    /// It is asked again when either changes or after [`RECHECK`]: in the endgame
    /// every event would otherwise re-ask every idle node, and between those changes
    /// events only move estimates a little.
    asked: IdMap<WorkerId, (Duration, u64, usize, bool)>,
    /// Whether the last refusal passed over a tail lease only because the asking node
    /// held it: a slower node may take it (see [`Policy::ask_slower`]). Every other
    /// test of rules 2, 3 and 4 favours the faster node among nodes with an idle
    /// thread; a prefetch slot refused by rule 2 means the end is near, when no slot
    /// should prefetch (measured on 1,000 nodes: asking every slower prefetch slot
    /// after such a refusal cost 2.7 million refusals and gained nothing).
    skipped_own: bool,
}

impl NoTail {
    /// The policy with non-default tuning.
    pub fn with_config(config: NoTailConfig) -> Self {
        Self {
            config,
            ..Self::default()
        }
    }

    fn gain_ok(&self, before: f64, after: f64) -> bool {
        let gain = before - after;
        gain > self.config.min_gain_s && gain > self.config.min_gain_frac * before
    }

    /// The pending bucket `worker` should take, if any (rules 1 and 2).
    fn pending(&mut self, view: &View<'_>, worker: WorkerId) -> Option<Pick> {
        let (job, jb) = view.jobs().find(|(_, jb)| jb.pending_count() > 0)?;
        let first = jb.first_pending()?;
        let Some(rate) = view.rate(worker) else {
            return Some(Pick::Pending { job, index: first });
        };
        // Rule 2 applies only when the queue is nearly drained: the rest of the cluster
        // would empty it before this node finished the bucket.
        let cluster = self.capacity(view);
        let drain = jb.pending_work() / cluster.max(1e-12);
        let own = jb.work(first, view.rates()) / rate;
        // Far from the end any bound on when a thread frees will do: one running lease's.
        let bound = view
            .leases_of(worker)
            .find(|l| l.started)
            .and_then(|l| view.remaining_secs(&l))
            .unwrap_or(f64::INFINITY);
        if drain > own + bound {
            return Some(Pick::Pending { job, index: first });
        }
        let avail = AvailIndex::of(view, worker);
        let mine = avail + own;
        if drain > mine {
            return Some(Pick::Pending { job, index: first });
        }
        if self.avail_at.is_none_or(|t| view.now() >= t + REFRESH) {
            self.avail.update(view);
            self.avail_at = Some(view.now());
            self.best_finish.clear();
        }
        let now_s = view.now().as_secs_f64();
        for index in [first, jb.last_pending()?] {
            let work = jb.work(index, view.rates());
            let mine = avail + work / rate;
            let rows = self.avail.rows();
            let (best, best_worker, second) =
                *self.best_finish.entry(work.to_bits()).or_insert_with(|| {
                    let mut top = (f64::INFINITY, WorkerId(0), f64::INFINITY);
                    for &(w, free_at, r) in rows {
                        let t = (free_at - now_s).max(0.0) + work / r;
                        if t < top.0 {
                            top = (t, w, top.0);
                        } else if t < top.2 {
                            top.2 = t;
                        }
                    }
                    top
                });
            let best_other = if best_worker == worker { second } else { best };
            if mine <= best_other * (1.0 + self.config.min_gain_frac) {
                return Some(Pick::Pending { job, index });
            }
        }
        None
    }

    /// Σ rate × threads over the workers (pixel-samples per second).
    fn capacity(&mut self, view: &View<'_>) -> f64 {
        match self.capacity {
            Some((t, c)) if view.now() < t + CAPACITY_REFRESH => c,
            _ => {
                let c = view
                    .workers()
                    .filter_map(|w| view.rate(w).map(|r| r * view.threads(w) as f64))
                    .sum();
                self.capacity = Some((view.now(), c));
                c
            }
        }
    }

    /// The latest-finishing leases, and when the cluster would finish if the work in
    /// flight were spread perfectly over every node (idle ones included).
    fn candidates(&mut self, view: &View<'_>) -> (Vec<Candidate>, f64) {
        let capacity = self.capacity(view);
        let (members, work) = self.tail.update(view);
        let k = self.config.candidates.min(members.len());
        (members[..k].to_vec(), work / capacity.max(1e-12))
    }

    /// A split or copy of a lease expected to finish late (rules 3 and 4).
    fn endgame(&mut self, view: &View<'_>, worker: WorkerId) -> Option<Pick> {
        let rate = view.rate(worker)?;
        let avail = AvailIndex::of(view, worker);
        if avail > 0.0 {
            // Only a node with an idle thread takes over work: handing pieces to prefetch
            // slots just moves them from queue to queue (measured: thousands of moves).
            return None;
        }
        let config = self.config;
        let (cands, balanced) = self.candidates(view);
        let mut skipped_own = false;
        for c in cands {
            // A lease due before the balanced finish is not the tail: taking work from it
            // would only move idle time from this node to its holder.
            if c.remaining < balanced * (1.0 + config.min_gain_frac) + config.min_gain_s {
                break;
            }
            let l = c.lease;
            if l.worker == worker {
                skipped_own = true;
                continue;
            }
            if l.shrinking {
                continue;
            }
            let Some(holder_rate) = view.rate(l.worker) else {
                continue;
            };
            if l.splittable
                && let Some(pick) = self.split(view, &c, holder_rate, rate, avail)
            {
                return Some(pick);
            }
            let holders = view.job(l.job).map_or(u32::MAX, |j| j.holders(l.index));
            let fresh = avail + view.job(l.job)?.work(l.index, view.rates()) / rate;
            if holders < config.max_holders && self.gain_ok(c.remaining, fresh) {
                return Some(Pick::Copy {
                    job: l.job,
                    index: l.index,
                });
            }
        }
        self.skipped_own = skipped_own;
        None
    }

    /// Where to split `c` so its holder and the idle node finish together.
    fn split(
        &self,
        view: &View<'_>,
        c: &Candidate,
        holder_rate: f64,
        rate: f64,
        avail: f64,
    ) -> Option<Pick> {
        let l = &c.lease;
        let r = l.bucket.rect;
        let rows = r.height() as f64;
        let row_work = view.job(l.job)?.work(l.index, view.rates()) / rows;
        let (a, b) = (row_work / holder_rate, row_work / rate);
        // The first row the holder has not started, and when it could start it.
        let (next, start) = if l.started {
            let since = view.now().saturating_sub(l.progress_at).as_secs_f64();
            let done = l.rows_done as f64 + since / a;
            (r.y0 + (done.floor() as u32 + 1).min(r.height()), 0.0)
        } else {
            let own = rows * a;
            (r.y0, (c.remaining - own).max(0.0))
        };
        let left = r.y1.saturating_sub(next) as f64;
        if left < 1.0 {
            return None;
        }
        // start + k·a = avail + (left − k)·b
        let k = ((avail - start + left * b) / (a + b)).clamp(0.0, left - 1.0);
        let k = k.round();
        let after = (start + k * a).max(avail + (left - k) * b);
        if !self.gain_ok(c.remaining, after) {
            return None;
        }
        // A queued lease moved whole is asked at its first row.
        let rows_end = if !l.started && k == 0.0 {
            r.y0
        } else {
            next + k as u32
        };
        Some(Pick::Split {
            lease: l.lease,
            rows_end,
        })
    }
}

impl Policy for NoTail {
    fn name(&self) -> &'static str {
        "notail"
    }

    fn orders_by_cost(&self) -> bool {
        true
    }

    fn pick(&mut self, view: &View<'_>, worker: WorkerId) -> Option<Pick> {
        let key = (view.queue_epoch(), view.held(worker));
        if let Some(&(at, epoch, held, skipped_own)) = self.asked.get(&worker)
            && (epoch, held) == key
            && view.now() < at + RECHECK
        {
            self.skipped_own = skipped_own;
            return None;
        }
        self.skipped_own = false;
        // When rule 2 holds this node back from the queue, it may still take a piece of
        // a running bucket (measured: waiting instead costs ~1 % on paper-15).
        let pick = self
            .pending(view, worker)
            .or_else(|| self.endgame(view, worker));
        match pick {
            Some(_) => self.asked.remove(&worker),
            None => self
                .asked
                .insert(worker, (view.now(), key.0, key.1, self.skipped_own)),
        };
        pick
    }

    fn ask_slower(&self) -> bool {
        self.skipped_own
    }
}
