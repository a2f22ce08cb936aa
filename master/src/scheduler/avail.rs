//! When each worker could start another bucket, kept up to date incrementally.
//!
//! Rule 2 of [`super::NoTail`] compares the asking node's finish with every other
//! node's: when would it be free, and how fast is it. Recomputing that for the whole
//! cluster every few milliseconds was most of the scheduler's time on 1,000 nodes
//! (each worker's estimate reads all its leases). This index stores, per worker, the
//! absolute time a thread frees and its rate, and re-reads only the workers whose
//! leases changed since it last looked ([`View::changes_since`]).
//!
//! Why that is enough: a worker's free time as an absolute time is fixed between
//! changes to its leases (assignments, progress reports, ends, rate updates on a
//! block), so between them only `now` moves. Workers joining or leaving, and the mean
//! rate that unmeasured workers borrow, are caught by a full rebuild every
//! [`FULL_EVERY`] or when the worker count changes. It owns estimates only.

use std::time::Duration;

use rayfarm_protocol::WorkerId;

use super::idmap::IdMap;
use super::policy::View;

/// A full rebuild at least this often (simulated or real time).
const FULL_EVERY: Duration = Duration::from_millis(100);

/// One worker's row: (worker, absolute second a thread frees, rate).
pub(super) type Row = (WorkerId, f64, f64);

/// See the module docs.
#[derive(Debug, Default)]
pub(super) struct AvailIndex {
    /// Workers with a rate, in no order.
    rows: Vec<Row>,
    /// Where each worker's row is in `rows`.
    slot: IdMap<WorkerId, usize>,
    /// The next change number to read.
    seq: u64,
    /// When the last full rebuild ran, and how many workers there were then.
    full_at: Option<(Duration, usize)>,
}

impl AvailIndex {
    /// Seconds until `worker` could start another bucket: now if a thread is free,
    /// else when its first running lease should finish (a queued lease only when none
    /// runs). Never more than 1e12.
    pub(super) fn of(view: &View<'_>, worker: WorkerId) -> f64 {
        if (view.held(worker) as u32) < view.threads(worker) {
            return 0.0;
        }
        // A queued lease finishes after the running one it waits for, so only running
        // ones count while there are any (and a queued one's estimate scans them all).
        let mut running = f64::INFINITY;
        let mut queued = f64::INFINITY;
        for l in view.leases_of(worker) {
            if l.started {
                running = running.min(view.remaining_secs(&l).unwrap_or(f64::INFINITY));
            } else if running == f64::INFINITY {
                queued = queued.min(view.remaining_secs(&l).unwrap_or(f64::INFINITY));
            }
        }
        if running < f64::INFINITY {
            running
        } else {
            queued
        }
        .min(1e12)
    }

    /// Brings every worker's row up to date for `view`.
    pub(super) fn update(&mut self, view: &View<'_>) {
        let now = view.now();
        let full = self
            .full_at
            .is_none_or(|(t, n)| now >= t + FULL_EVERY || view.worker_count() != n);
        let changed = if full {
            None
        } else {
            view.changes_since(self.seq)
        };
        match changed {
            None => {
                self.full_at = Some((now, view.worker_count()));
                self.rows.clear();
                self.slot.clear();
                for w in view.workers() {
                    self.set(view, w);
                }
            }
            Some(workers) => {
                let mut workers = workers.to_vec();
                workers.sort_unstable();
                workers.dedup();
                for w in workers {
                    self.set(view, w);
                }
            }
        }
        self.seq = view.changes_end();
    }

    /// Every worker's row as of the last [`AvailIndex::update`]. A row's free time is
    /// absolute: subtract the current time (and clamp at zero) for seconds from now.
    pub(super) fn rows(&self) -> &[Row] {
        &self.rows
    }

    /// Re-reads one worker's row (removing it if the worker left or has no rate).
    fn set(&mut self, view: &View<'_>, worker: WorkerId) {
        let row = view
            .rate(worker)
            .filter(|_| view.is_worker(worker))
            .map(|r| (worker, view.now().as_secs_f64() + Self::of(view, worker), r));
        match (self.slot.get(&worker).copied(), row) {
            (Some(i), Some(row)) => self.rows[i] = row,
            (None, Some(row)) => {
                self.slot.insert(worker, self.rows.len());
                self.rows.push(row);
            }
            (Some(i), None) => {
                self.slot.remove(&worker);
                self.rows.swap_remove(i);
                if let Some(moved) = self.rows.get(i) {
                    self.slot.insert(moved.0, i);
                }
            }
            (None, None) => {}
        }
    }
}
