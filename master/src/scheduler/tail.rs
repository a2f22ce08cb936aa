//! The tail: the live leases expected to finish last, kept up to date incrementally.
//!
//! The endgame rules of [`super::NoTail`] look at the latest-finishing leases at every
//! event. Rescanning every live lease for that made the scheduler's cost grow with the
//! cluster size times the event count (measured: 8.6 million lease estimates for a
//! 330-node job). This index rescans only the workers whose leases changed since it
//! last looked (the scheduler's change log, [`View::changes_since`]) and re-estimates
//! its members, which it holds fresh at every generation.
//!
//! Why that is enough: a lease's estimated finish time (as an absolute time) is fixed
//! between changes to it, except for a lease that has reported no row yet, whose
//! estimate grows with the wait; its next progress report (every 100 ms) is a change.
//! Learned mean rates drift for every lease at once, so a full rescan still runs every
//! [`FULL_EVERY`]. This module owns estimates only; it decides nothing.

use std::time::Duration;

use rayfarm_protocol::{LeaseId, WorkerId};

use super::idmap::IdMap;
use super::policy::{LeaseView, View};

/// Leases the index keeps as members; the endgame considers the first few.
const KEEP: usize = 64;

/// A full rescan at least this often (simulated or real time).
const FULL_EVERY: Duration = Duration::from_millis(100);

/// A live lease with its estimated finish, for the endgame.
#[derive(Clone, Copy, Debug)]
pub(super) struct Candidate {
    pub(super) lease: LeaseView,
    /// Seconds until its holder finishes it.
    pub(super) remaining: f64,
}

/// See the module docs.
#[derive(Debug, Default)]
pub(super) struct TailIndex {
    /// The view generation the members were last refreshed at.
    generation: Option<u64>,
    /// The next change number to read.
    seq: u64,
    /// When the last full rescan ran.
    full_at: Option<Duration>,
    /// Members, latest-finishing first, estimated at `generation`.
    members: Vec<Candidate>,
    /// Absolute finish (seconds) at or below which every non-member was estimated
    /// when last seen.
    floor: f64,
    /// Estimated remaining work (mean pixel-samples) of each worker's live leases.
    work: IdMap<WorkerId, f64>,
    /// Σ `work`.
    total_work: f64,
}

impl TailIndex {
    /// The latest-finishing live leases (at most `KEEP`, latest first) and the
    /// estimated work still in flight, up to date for `view`.
    pub(super) fn update(&mut self, view: &View<'_>) -> (&[Candidate], f64) {
        let generation = view.generation();
        if self.generation != Some(generation) {
            self.refresh(view);
            self.generation = Some(generation);
        }
        (&self.members, self.total_work)
    }

    fn refresh(&mut self, view: &View<'_>) {
        let now = view.now();
        let now_s = now.as_secs_f64();
        let due = self.full_at.is_none_or(|t| now >= t + FULL_EVERY)
            || (self.members.len() < KEEP / 2 && view.live_count() > self.members.len());
        let changed = if due {
            None
        } else {
            view.changes_since(self.seq)
        };
        let mut ids: Vec<LeaseId> = self.members.iter().map(|c| c.lease.lease).collect();
        // Members whose worker changed are estimated afresh; the others keep their
        // absolute finish (see the module docs), unless their estimate grows with time.
        let mut fresh: Vec<WorkerId> = Vec::new();
        match changed {
            None => {
                self.full_at = Some(now);
                self.work.clear();
                self.total_work = 0.0;
                let mut all: Vec<(f64, LeaseId)> = Vec::with_capacity(view.live_count());
                for l in view.leases() {
                    let w = view.remaining_work(&l);
                    *self.work.entry(l.worker).or_default() += w;
                    self.total_work += w;
                    if let Some(r) = view.remaining_secs(&l) {
                        all.push((now_s + r, l.lease));
                    }
                }
                self.floor = f64::NEG_INFINITY;
                if all.len() > KEEP {
                    all.select_nth_unstable_by(KEEP, |a, b| b.0.total_cmp(&a.0));
                    self.floor = all[KEEP].0;
                    all.truncate(KEEP);
                }
                ids = all.into_iter().map(|(_, id)| id).collect();
            }
            Some(workers) => {
                let mut workers = workers.to_vec();
                workers.sort_unstable();
                workers.dedup();
                for &w in &workers {
                    let mut sum = 0.0;
                    for l in view.leases_of(w) {
                        sum += view.remaining_work(&l);
                        if let Some(r) = view.remaining_secs(&l)
                            && now_s + r > self.floor
                            && !ids.contains(&l.lease)
                        {
                            ids.push(l.lease);
                        }
                    }
                    let old = if sum > 0.0 {
                        self.work.insert(w, sum)
                    } else {
                        self.work.remove(&w)
                    };
                    self.total_work += sum - old.unwrap_or(0.0);
                }
                self.total_work = self.total_work.max(0.0);
                fresh = workers;
            }
        }
        let full = changed.is_none();
        self.seq = view.changes_end();
        // Members' leases are always read afresh (the endgame acts on them: a copy
        // elsewhere makes one unsplittable without its holder changing).
        let before: IdMap<LeaseId, f64> = self
            .members
            .iter()
            .map(|c| (c.lease.lease, now_s + c.remaining))
            .collect();
        self.members = ids
            .into_iter()
            .filter_map(|id| {
                let lease = view.lease(id)?;
                let remaining = match before.get(&id) {
                    Some(&at)
                        if !full
                            && !grows(&lease)
                            && fresh.binary_search(&lease.worker).is_err() =>
                    {
                        (at - now_s).max(0.0)
                    }
                    _ => view.remaining_secs(&lease)?,
                };
                Some(Candidate { lease, remaining })
            })
            .collect();
        self.members
            .sort_by(|a, b| b.remaining.total_cmp(&a.remaining));
        if self.members.len() > KEEP {
            self.floor = self.floor.max(now_s + self.members[KEEP].remaining);
            self.members.truncate(KEEP);
        }
    }
}

/// Whether a lease's estimated finish moves later as time passes with no report: it
/// started and no row finished since its first report (see `View::remaining_secs`).
fn grows(l: &LeaseView) -> bool {
    l.started && l.first_started.is_none_or(|(_, rows)| l.rows_done <= rows)
}
