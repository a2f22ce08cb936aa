//! What the scheduler learns online: each worker's throughput per render thread.
//!
//! A rate is pixel-samples per thread-second over everything the worker rendered, so it
//! assumes each worker's mix of tiles is of about average cost (true enough when tiles
//! are handed out across the image). A tile's relative cost is then its seconds per
//! pixel-sample times its renderer's rate (see [`super::JobBuckets::cost_per_sample`]),
//! and work in *mean pixel-samples* divided by a rate is seconds. Estimates only steer
//! policies; nothing that makes results correct depends on them.

use rayfarm_protocol::WorkerId;

use super::idmap::IdMap;

/// Throughput observations of one worker.
#[derive(Clone, Copy, Debug, Default)]
struct Observed {
    /// Σ work of its finished buckets.
    work: f64,
    /// Σ render seconds they took (one thread each).
    secs: f64,
}

/// Per-worker rates, in pixel-samples per thread-second.
#[derive(Clone, Debug, Default)]
pub struct Rates {
    workers: IdMap<WorkerId, Observed>,
    /// Σ of the known rates and their count, for the mean.
    sum: f64,
    known: u32,
}

impl Rates {
    /// Records that `worker` rendered `work` pixel-samples in `secs` on one thread.
    pub fn observe(&mut self, worker: WorkerId, work: f64, secs: f64) {
        if !(work.is_finite() && secs.is_finite() && work > 0.0 && secs > 0.0) {
            return;
        }
        let old = self.rate(worker);
        let o = self.workers.entry(worker).or_default();
        o.work += work;
        o.secs += secs;
        let new = o.work / o.secs;
        match old {
            Some(r) => self.sum += new - r,
            None => {
                self.sum += new;
                self.known += 1;
            }
        }
    }

    /// `worker`'s rate, once it finished a bucket.
    pub fn rate(&self, worker: WorkerId) -> Option<f64> {
        self.workers.get(&worker).map(|o| o.work / o.secs)
    }

    /// `worker`'s rate, or the mean of the known rates, or `None` while none is known.
    pub fn rate_or_mean(&self, worker: WorkerId) -> Option<f64> {
        self.rate(worker).or_else(|| self.mean())
    }

    /// Mean of the known rates.
    pub fn mean(&self) -> Option<f64> {
        (self.known > 0).then(|| self.sum / self.known as f64)
    }

    /// Forgets a worker that left.
    pub fn forget(&mut self, worker: WorkerId) {
        if let Some(o) = self.workers.remove(&worker) {
            self.sum -= o.work / o.secs;
            self.known -= 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_are_work_over_time_and_the_mean_follows() {
        let mut r = Rates::default();
        assert_eq!(r.mean(), None);
        r.observe(WorkerId(1), 100.0, 1.0);
        r.observe(WorkerId(2), 100.0, 4.0);
        assert_eq!(r.rate(WorkerId(1)), Some(100.0));
        assert_eq!(r.rate_or_mean(WorkerId(3)), Some(62.5));
        r.observe(WorkerId(2), 100.0, 0.0); // ignored: no time
        r.observe(WorkerId(2), 300.0, 4.0);
        assert_eq!(r.rate(WorkerId(2)), Some(50.0));
        assert!((r.mean().unwrap() - 75.0).abs() < 1e-9);
        r.forget(WorkerId(1));
        assert!((r.mean().unwrap() - 50.0).abs() < 1e-9);
    }
}
