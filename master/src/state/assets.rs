//! One worker connection's asset queue: the assets it asked for and has not been sent,
//! each once however often it asks, handed to the connection one at a time as its
//! socket takes them.
//!
//! An entry shares the job's bytes (an `Arc`), so a queue costs a few words an asset
//! whatever their size, and at most one asset per connection is ever copied for the
//! wire. Deciding whether a worker may have an asset is the state's
//! ([`super::State::on_worker_message`]); this only queues.

use std::collections::{HashSet, VecDeque};
use std::sync::Arc;

use rayfarm_core::AssetId;
use rayfarm_protocol::JobId;

/// Assets asked for and not yet sent, in the order asked.
#[derive(Debug, Default)]
pub(crate) struct AssetQueue {
    /// The job each was asked for (whose `asset_bytes_sent` it counts in), and its bytes.
    waiting: VecDeque<(JobId, AssetId, Arc<[u8]>)>,
    /// The ids in `waiting`: an asset asked for again before it went is not queued again.
    queued: HashSet<AssetId>,
}

impl AssetQueue {
    /// Queues `id` of `job` unless it is waiting already; returns whether it was queued.
    pub(crate) fn push(&mut self, job: JobId, id: AssetId, bytes: Arc<[u8]>) -> bool {
        if !self.queued.insert(id) {
            return false;
        }
        self.waiting.push_back((job, id, bytes));
        true
    }

    /// The next asset to send, taken off the queue (it may be asked for again).
    pub(crate) fn pop(&mut self) -> Option<(JobId, AssetId, Arc<[u8]>)> {
        let next = self.waiting.pop_front()?;
        self.queued.remove(&next.1);
        Some(next)
    }

    /// Forgets what was asked for `job` (it ended, or was dropped from this worker).
    pub(crate) fn drop_job(&mut self, job: JobId) {
        let queued = &mut self.queued;
        self.waiting.retain(|(j, id, _)| {
            let keep = *j != job;
            if !keep {
                queued.remove(id);
            }
            keep
        });
    }

    /// Assets waiting.
    pub(crate) fn len(&self) -> usize {
        self.waiting.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_asset_asked_for_twice_waits_once_and_may_be_asked_for_after_it_went() {
        let mut q = AssetQueue::default();
        let bytes: Arc<[u8]> = vec![7u8; 1 << 20].into();
        let id = AssetId::of(&bytes);
        for _ in 0..1000 {
            q.push(JobId(1), id, bytes.clone());
        }
        assert_eq!(q.len(), 1);
        assert_eq!(Arc::strong_count(&bytes), 2, "shared, not copied");
        assert_eq!(q.pop().map(|e| e.1), Some(id));
        assert!(q.pop().is_none());
        assert!(
            q.push(JobId(1), id, bytes.clone()),
            "sent, so it may be asked for again"
        );
        q.drop_job(JobId(1));
        assert_eq!((q.len(), Arc::strong_count(&bytes)), (0, 1), "let go of");
        assert!(q.push(JobId(2), id, bytes));
    }
}
