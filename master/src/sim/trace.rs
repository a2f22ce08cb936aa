//! Every call a simulation made into the scheduler, kept to be replayed on their own.
//!
//! The simulator times each scheduler call where it happens, but that figure carries
//! the timer's own cost (two clock reads around each of a million calls, many of them
//! a few hundred nanoseconds long) and the caches the simulator's own bookkeeping
//! evicts between calls. [`Trace::replay`] feeds the recorded calls, with their `now`s,
//! to a fresh scheduler back to back and measures that alone. The scheduler is
//! deterministic, so the replay must give the very outputs the simulation got; it
//! checks every one, which also makes the trace a test of that determinism.
//!
//! This module owns the record and the replay; it decides nothing.

use std::time::Duration;

use rayfarm_core::Bucket;
use rayfarm_protocol::{JobId, LeaseId, WorkerId};

use crate::scheduler::{Output, Policy, Scheduler, Verdict};

/// One scheduler call, with its arguments.
#[derive(Clone, Debug)]
pub(super) enum Call {
    AddJob {
        job: JobId,
        buckets: Vec<Bucket>,
    },
    Joined {
        worker: WorkerId,
        threads: u32,
    },
    Requested {
        worker: WorkerId,
        count: u32,
    },
    Heartbeat {
        worker: WorkerId,
    },
    /// One report naming each of a worker's leases: (lease, started, rows done).
    Progress {
        worker: WorkerId,
        leases: Vec<(LeaseId, bool, u32)>,
    },
    BlockDone {
        worker: WorkerId,
        lease: LeaseId,
        bucket: Bucket,
        secs: f64,
    },
    Shrunk {
        worker: WorkerId,
        lease: LeaseId,
        rows_end: u32,
    },
    Returned {
        worker: WorkerId,
        leases: Vec<LeaseId>,
    },
    Lost {
        worker: WorkerId,
    },
    Tick,
}

impl Call {
    /// Makes the call; a block's verdict comes back.
    pub(super) fn apply(&self, sched: &mut Scheduler, now: Duration) -> Option<Verdict> {
        match self {
            Call::AddJob { job, buckets } => sched.add_job(*job, 0, buckets.clone(), now),
            Call::Joined { worker, threads } => sched.on_worker_joined(*worker, *threads),
            Call::Requested { worker, count } => sched.on_bucket_requested(*worker, *count, now),
            Call::Heartbeat { worker } => sched.on_heartbeat(*worker, now),
            Call::Progress { worker, leases } => {
                for &(lease, started, rows) in leases {
                    sched.on_progress(*worker, lease, started, rows, now);
                }
            }
            Call::BlockDone {
                worker,
                lease,
                bucket,
                secs,
            } => return Some(sched.on_block_done(*worker, *lease, bucket, *secs, now)),
            Call::Shrunk {
                worker,
                lease,
                rows_end,
            } => sched.on_shrunk(*worker, *lease, *rows_end, now),
            Call::Returned { worker, leases } => {
                for &l in leases {
                    sched.on_lease_returned(*worker, l, now);
                }
            }
            Call::Lost { worker } => sched.on_worker_lost(*worker, now),
            Call::Tick => sched.tick(now),
        }
        None
    }
}

/// The calls of one simulation and the outputs the scheduler gave, in order.
#[derive(Debug, Default)]
pub(super) struct Trace {
    /// Each call, with how many outputs were polled after it.
    calls: Vec<(Duration, Call, u32)>,
    outputs: Vec<Output>,
}

impl Trace {
    /// Records a call just made.
    pub(super) fn call(&mut self, now: Duration, call: Call) {
        self.calls.push((now, call, 0));
    }

    /// Records an output polled after the last call.
    pub(super) fn output(&mut self, out: Output) {
        if let Some(last) = self.calls.last_mut() {
            last.2 += 1;
        }
        self.outputs.push(out);
    }

    /// Replays the calls against a fresh scheduler with `policy` and the same lease
    /// lifetime, polling after each as the simulation did. Returns this thread's CPU
    /// seconds for it (wall seconds where the platform has no thread clock), or the
    /// first output that differs.
    pub(super) fn replay(&self, ttl: Duration, policy: Box<dyn Policy>) -> Result<f64, String> {
        let mut sched = Scheduler::new(ttl, policy);
        let mut got = Vec::with_capacity(self.outputs.len());
        let wall = std::time::Instant::now();
        let cpu0 = rayfarm_core::cputime::thread_cpu_s();
        for (now, call, polled) in &self.calls {
            call.apply(&mut sched, *now);
            for _ in 0..*polled {
                got.push(sched.poll());
            }
        }
        let secs = match (cpu0, rayfarm_core::cputime::thread_cpu_s()) {
            (Some(a), Some(b)) => b - a,
            _ => wall.elapsed().as_secs_f64(),
        };
        for (i, (want, got)) in self.outputs.iter().zip(&got).enumerate() {
            if Some(*want) != *got {
                return Err(format!(
                    "replayed output {i} differs: simulation {want:?}, replay {got:?}"
                ));
            }
        }
        if sched.poll().is_some() {
            return Err("the replay produced outputs the simulation never polled".into());
        }
        Ok(secs)
    }
}
