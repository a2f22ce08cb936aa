//! The cluster simulator: modelled nodes drive the real [`Scheduler`](crate::scheduler::Scheduler).
//!
//! A discrete-event simulation of one job on a [`Cluster`]: nodes join, request buckets
//! the way the worker daemon does (threads + 1 in flight, one more per bucket that
//! leaves their hands), render rows at their speed over the [`CostMap`], report
//! progress, answer splits and cancels, and send blocks over links with bandwidth and
//! latency. The master side is the scheduler itself, fed the same events the daemon
//! feeds it, with simulated time as `now`. Deterministic for a given seed (the seed
//! draws each bucket's render-time jitter).
//!
//! - [`cluster`]: the TOML cluster file.
//! - [`cost`]: what a bucket costs, from a real render's `time` layer.
//! - `engine`: the event loop.
//! - [`report`]: the sweeps behind `rayfarm sim-report`; [`svg`]: its charts.

pub mod cluster;
pub mod cost;
mod engine;
pub mod report;
pub mod svg;
mod trace;

use rayfarm_protocol::Split;
use serde::Serialize;

pub use cluster::{Cluster, ClusterError, NodeSpec};
pub use cost::CostMap;

/// One simulated job.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// The nodes.
    pub cluster: Cluster,
    /// Cost per pixel-sample at the simulated resolution.
    pub cost: CostMap,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// How the image is cut; `None` lets the master choose (`--split auto`).
    pub split: Option<Split>,
    /// Buckets; `None` lets the master choose (`--buckets auto`).
    pub buckets: Option<u32>,
    /// Scheduling policy ([`crate::scheduler::POLICIES`]).
    pub policy: String,
    /// Seed of the render-time jitter.
    pub seed: u64,
    /// Relative spread of each bucket's render time (0.05: ±5 % standard deviation).
    pub jitter: f64,
    /// Bytes of the job's description, sent once to each node.
    pub description_bytes: u64,
}

impl SimConfig {
    /// A job on `cluster` with the defaults: automatic split and buckets, the default
    /// policy, seed 1, 5 % jitter, a 16 KiB description.
    pub fn new(cluster: Cluster, cost: CostMap, width: u32, height: u32, spp: u32) -> Self {
        Self {
            cluster,
            cost,
            width,
            height,
            spp,
            split: None,
            buckets: None,
            policy: crate::scheduler::POLICIES[0].to_owned(),
            seed: 1,
            jitter: 0.05,
            description_bytes: 16 * 1024,
        }
    }
}

/// Why a simulation could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// No such policy.
    #[error("unknown policy {0:?}: expected one of {list}", list = crate::scheduler::POLICIES.join(", "))]
    Policy(String),
    /// The cost map does not match the resolution.
    #[error("the cost map is not {0}×{1}")]
    CostMap(u32, u32),
    /// The image is empty.
    #[error("empty image or zero samples per pixel")]
    Empty,
    /// The scheduler gave other outputs when its calls were replayed: it is not
    /// deterministic, which the simulator's figures rely on.
    #[error("scheduler replay: {0}")]
    Replay(String),
}

/// One node's share.
#[derive(Clone, Debug, Serialize)]
pub struct NodeResult {
    /// Its name.
    pub name: String,
    /// Its speed.
    pub speed: f64,
    /// Its cores.
    pub cores: u32,
    /// Seconds it was present before the job ended.
    pub present_s: f64,
    /// Seconds it rendered, per core (thread-seconds / cores).
    pub busy_s: f64,
    /// `present_s − busy_s`.
    pub idle_s: f64,
    /// Buckets of it that were merged.
    pub buckets: u32,
    /// Samples of it that were merged.
    pub samples: u64,
    /// Thread-seconds spent on work that was not merged (cancelled copies, lost buckets).
    pub wasted_s: f64,
}

/// What a simulation measured.
#[derive(Clone, Debug, Serialize)]
pub struct SimReport {
    /// The policy.
    pub policy: String,
    /// The split.
    pub split: String,
    /// Buckets the job started with.
    pub buckets: u32,
    /// Buckets at the end (splits add some).
    pub buckets_final: u32,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Time of the last merge.
    pub makespan_s: f64,
    /// Total work (`work_s`) over the nodes' summed speed, each counted while present.
    pub ideal_s: f64,
    /// `ideal_s / makespan_s`.
    pub efficiency: f64,
    /// Total work as rendered (jitter included), in reference-core seconds of the merged
    /// blocks: what `ideal_s` divides.
    pub work_s: f64,
    /// The cost map's total for the image: the work before jitter.
    pub nominal_work_s: f64,
    /// Bytes master → workers.
    pub bytes_to_workers: u64,
    /// Bytes workers → master.
    pub bytes_to_master: u64,
    /// CPU seconds the scheduler took (measured, not simulated): every call the
    /// simulation made, replayed back to back against a fresh scheduler, on this
    /// thread's CPU clock, best of three (see `trace`). Each replay reproduces every
    /// output, checked.
    pub scheduler_cpu_s: f64,
    /// The same calls timed where they happened: wall time in each, scaled by the
    /// simulator thread's CPU share of the run. Higher than `scheduler_cpu_s` by the
    /// timer's own cost and the caches the simulator evicts between calls.
    pub scheduler_inline_s: f64,
    /// Running buckets split.
    pub splits: u32,
    /// Endgame copies issued.
    pub copies: u32,
    /// Copies cancelled after another merged.
    pub cancelled: u32,
    /// Leases that ended without a block (lost, returned, expired).
    pub reassigned: u32,
    /// Whether every (pixel, sample) was merged exactly once.
    pub complete: bool,
    /// Per node, in cluster order.
    pub nodes: Vec<NodeResult>,
}

/// Runs one simulation.
pub fn run(config: &SimConfig) -> Result<SimReport, SimError> {
    engine::run(config)
}

/// The ideal makespan: the `T` at which the nodes, each working at its speed while
/// present (from joining to leaving or crashing), have done `work` reference-core seconds.
pub fn ideal_makespan(cluster: &Cluster, work: f64) -> f64 {
    let capacity = |t: f64| -> f64 {
        cluster
            .nodes
            .iter()
            .map(|n| {
                let end = n.leave_at_s.unwrap_or(f64::INFINITY);
                let end = end.min(n.crash_at_s.unwrap_or(f64::INFINITY)).min(t);
                n.speed * (end - n.join_at_s).max(0.0)
            })
            .sum()
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    while capacity(hi) < work {
        hi *= 2.0;
        if hi > 1e12 {
            return f64::INFINITY;
        }
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if capacity(mid) < work {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

#[cfg(test)]
mod tests;
