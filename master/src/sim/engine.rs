//! The event loop of the simulator: modelled workers and links around the real scheduler.
//!
//! The worker model follows `rayfarm-worker`: `cores` render threads, `cores + 1`
//! buckets asked for at start and one more whenever a bucket leaves its hands
//! (rendered, cancelled, given up); buckets render row by row; progress every
//! [`PROGRESS_S`]; a shrink stops after the row in progress; a drain hands back queued
//! buckets and finishes running ones. Messages cross the node's link and then the
//! master's (bandwidth, then latency), in order.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, VecDeque};
use std::time::{Duration, Instant};

use rayfarm_core::{Bucket, PixelBlock, PixelSums};
use rayfarm_protocol::{JobId, LeaseId, WorkerId};

use super::trace::{Call, Trace};
use super::{NodeResult, SimConfig, SimError, SimReport};
use crate::scheduler::{Output, Scheduler, Verdict, policy_by_name};
use crate::split;

/// Seconds between progress reports of a node holding leases.
pub(super) const PROGRESS_S: f64 = 0.1;
/// Seconds between heartbeats (and master ticks).
const HEARTBEAT_S: f64 = 1.0;
/// Frame envelope of a small message, bytes.
const SMALL_MSG: u64 = 24;

/// Worker → master.
#[derive(Clone, Debug)]
enum Up {
    Join,
    Request(u32),
    Heartbeat,
    Progress(Vec<(LeaseId, bool, u32)>),
    Block {
        lease: LeaseId,
        bucket: Bucket,
        secs: f64,
    },
    Shrunk {
        lease: LeaseId,
        rows_end: u32,
    },
    Return(Vec<LeaseId>),
    /// A drain's last word, or a crash seen as the connection dropping.
    Gone,
}

/// Master → worker.
#[derive(Clone, Copy, Debug)]
enum Down {
    Assign { lease: LeaseId, bucket: Bucket },
    Shrink { lease: LeaseId, rows_end: u32 },
    Cancel { lease: LeaseId },
}

#[derive(Clone, Debug)]
enum Ev {
    Join(usize),
    Leave(usize),
    Crash(usize),
    ToMaster(usize, Up),
    ToWorker(usize, Down),
    /// Slot's render (generation) ends.
    SlotEnd(usize, usize, u64),
    Progress(usize),
    Heartbeat(usize),
    Tick,
}

struct Timed {
    t: f64,
    seq: u64,
    ev: Ev,
}

impl PartialEq for Timed {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Timed {}
impl PartialOrd for Timed {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Timed {
    /// Earliest first in a max-heap.
    fn cmp(&self, o: &Self) -> Ordering {
        o.t.total_cmp(&self.t).then(o.seq.cmp(&self.seq))
    }
}

/// A bucket on a render thread.
struct Running {
    lease: LeaseId,
    bucket: Bucket,
    start: f64,
    /// `row_end[i]`: absolute time row `bucket.rect.y0 + i` is done.
    row_end: Vec<f64>,
    /// Rows stop before this absolute row (a shrink lowers it).
    stop: u32,
    /// Abandoned (cancelled): no block at the end.
    cancelled: bool,
    generation: u64,
}

impl Running {
    fn rows_done(&self, now: f64) -> u32 {
        self.row_end.partition_point(|&e| e <= now) as u32
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Life {
    Absent,
    Up,
    Draining,
    Gone,
}

struct Node {
    id: WorkerId,
    life: Life,
    queue: VecDeque<(LeaseId, Bucket)>,
    slots: Vec<Option<Running>>,
    up_free: f64,
    /// Blocks on the uplink: (start, end) of each transmission, oldest first.
    up_blocks: VecDeque<(f64, f64)>,
    down_free: f64,
    generation: u64,
    knows_job: bool,
    progress_armed: bool,
    result: NodeResult,
    left_at: Option<f64>,
}

struct Sim<'a> {
    cfg: &'a SimConfig,
    split: rayfarm_protocol::Split,
    sched: Scheduler,
    nodes: Vec<Node>,
    heap: BinaryHeap<Timed>,
    seq: u64,
    now: f64,
    master_in_free: f64,
    master_out_free: f64,
    rng: u64,
    bytes_per_pixel: f64,
    bytes_to_workers: u64,
    bytes_to_master: u64,
    /// Wall time inside scheduler calls, scaled by the thread's CPU share.
    sched_cpu: Duration,
    /// Every scheduler call, for [`Trace::replay`].
    trace: Trace,
    done_at: Option<f64>,
    /// Reference-core seconds of the merged blocks as rendered (jitter included).
    realized_work: f64,
    /// `coverage[pixel]`: samples merged into that pixel (when the image is small enough).
    coverage: Option<Vec<u32>>,
    job: JobId,
}

/// Postcard bytes per pixel of a realistic block (sums of a few samples of varied values).
fn measured_bytes_per_pixel() -> f64 {
    let bucket = Bucket {
        rect: rayfarm_core::Rect::full(16, 16),
        samples: rayfarm_core::SampleRange::all(16),
    };
    let mut block = PixelBlock::new(bucket);
    let mut z = 0x1234_5678_u64;
    for p in &mut block.pixels {
        *p = PixelSums::default();
        for _ in 0..16 {
            z = splitmix(z);
            let v = (z >> 40) as f32 / (1u64 << 24) as f32;
            p.add_sample([v, v * 0.7, v * 0.3], 1.0);
        }
        p.time_ns = 10_000 + (z >> 50);
    }
    let bytes = postcard::to_stdvec(&block).map_or(64 * 256, |v| v.len());
    bytes as f64 / 256.0
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn secs(t: f64) -> Duration {
    Duration::from_secs_f64(t.max(0.0))
}

pub(super) fn run(cfg: &SimConfig) -> Result<SimReport, SimError> {
    let (w, h, spp) = (cfg.width, cfg.height, cfg.spp);
    if w == 0 || h == 0 || spp == 0 {
        return Err(SimError::Empty);
    }
    if !cfg.cost.fits(w, h) {
        return Err(SimError::CostMap(w, h));
    }
    let policy = policy_by_name(&cfg.policy).ok_or_else(|| SimError::Policy(cfg.policy.clone()))?;
    let split_mode = cfg.split.unwrap_or_else(|| split::auto_split(spp));
    let n = cfg
        .buckets
        .unwrap_or_else(|| split::auto_buckets(w, h, spp, split_mode, cfg.cluster.total_cores()));
    let buckets = split::buckets(w, h, spp, split_mode, n);
    let initial = buckets.len() as u32;
    let mut sim = Sim {
        cfg,
        split: split_mode,
        sched: Scheduler::new(lease_ttl(), policy),
        nodes: cfg
            .cluster
            .nodes
            .iter()
            .enumerate()
            .map(|(i, s)| Node {
                id: WorkerId(i as u64 + 1),
                life: Life::Absent,
                queue: VecDeque::new(),
                slots: (0..s.cores).map(|_| None).collect(),
                up_free: 0.0,
                up_blocks: VecDeque::new(),
                down_free: 0.0,
                generation: 0,
                knows_job: false,
                progress_armed: false,
                result: NodeResult {
                    name: s.name.clone(),
                    speed: s.speed,
                    cores: s.cores,
                    present_s: 0.0,
                    busy_s: 0.0,
                    idle_s: 0.0,
                    buckets: 0,
                    samples: 0,
                    wasted_s: 0.0,
                },
                left_at: None,
            })
            .collect(),
        heap: BinaryHeap::new(),
        seq: 0,
        now: 0.0,
        master_in_free: 0.0,
        master_out_free: 0.0,
        rng: splitmix(cfg.seed),
        bytes_per_pixel: measured_bytes_per_pixel(),
        bytes_to_workers: 0,
        bytes_to_master: 0,
        sched_cpu: Duration::ZERO,
        trace: Trace::default(),
        done_at: None,
        realized_work: 0.0,
        coverage: ((w as u64 * h as u64) <= 1 << 26).then(|| vec![0; (w * h) as usize]),
        job: JobId(1),
    };
    let (wall0, cpu0) = (Instant::now(), rayfarm_core::cputime::thread_cpu_s());
    sim.call(Call::AddJob {
        job: JobId(1),
        buckets,
    });
    sim.dispatch();
    for (i, s) in cfg.cluster.nodes.iter().enumerate() {
        sim.at(s.join_at_s, Ev::Join(i));
        if let Some(t) = s.leave_at_s {
            sim.at(t, Ev::Leave(i));
        }
        if let Some(t) = s.crash_at_s {
            sim.at(t, Ev::Crash(i));
        }
    }
    sim.at(HEARTBEAT_S, Ev::Tick);
    while let Some(Timed { t, ev, .. }) = sim.heap.pop() {
        sim.now = t;
        sim.handle(ev);
        if sim.done_at.is_some() {
            break;
        }
    }
    // Wall time inside the scheduler overstates its CPU time on a loaded machine: scale
    // it by this thread's CPU share over the run.
    let wall = wall0.elapsed().as_secs_f64();
    if let (Some(c0), Some(c1)) = (cpu0, rayfarm_core::cputime::thread_cpu_s())
        && wall > 0.0
    {
        let share = ((c1 - c0) / wall).clamp(0.0, 1.0);
        sim.sched_cpu = sim.sched_cpu.mul_f64(share);
    }
    // Best of three replays: the machine's noise only ever adds time.
    let trace = std::mem::take(&mut sim.trace);
    let mut replayed = f64::INFINITY;
    for _ in 0..3 {
        let policy =
            policy_by_name(&cfg.policy).ok_or_else(|| SimError::Policy(cfg.policy.clone()))?;
        let secs = trace
            .replay(lease_ttl(), policy)
            .map_err(SimError::Replay)?;
        replayed = replayed.min(secs);
    }
    drop(trace);
    Ok(sim.report(initial, replayed))
}

/// Leases live three heartbeats without one, as in the master.
fn lease_ttl() -> Duration {
    secs(3.0 * HEARTBEAT_S)
}

impl Sim<'_> {
    fn at(&mut self, t: f64, ev: Ev) {
        self.seq += 1;
        self.heap.push(Timed {
            t,
            seq: self.seq,
            ev,
        });
    }

    /// Makes a scheduler call at the current time, timing it and recording it in the
    /// trace. A block's verdict comes back.
    fn call(&mut self, call: Call) -> Option<Verdict> {
        let now = secs(self.now);
        let start = Instant::now();
        let v = call.apply(&mut self.sched, now);
        self.sched_cpu += start.elapsed();
        self.trace.call(now, call);
        v
    }

    fn jitter(&mut self) -> f64 {
        // Sum of four uniforms: close enough to a normal, and bounded.
        let mut s = 0.0;
        for _ in 0..4 {
            self.rng = splitmix(self.rng);
            s += (self.rng >> 11) as f64 / (1u64 << 53) as f64;
        }
        (1.0 + self.cfg.jitter * (s - 2.0) * 3f64.sqrt()).max(0.1)
    }

    fn up_bytes(&self, m: &Up) -> u64 {
        match m {
            Up::Block { bucket, .. } => {
                SMALL_MSG + (bucket.rect.area() as f64 * self.bytes_per_pixel) as u64
            }
            Up::Progress(l) => SMALL_MSG + 12 * l.len() as u64,
            Up::Return(l) => SMALL_MSG + 8 * l.len() as u64,
            Up::Join => 256,
            _ => SMALL_MSG,
        }
    }

    fn send_up(&mut self, i: usize, m: Up) {
        let spec = &self.cfg.cluster.nodes[i];
        let bytes = self.up_bytes(&m);
        self.bytes_to_master += bytes;
        let node = &mut self.nodes[i];
        let wire = bytes as f64 * 8.0 / (spec.bandwidth_mbps * 1e6);
        let t1 = if let Up::Block { .. } = m {
            let start = self.now.max(node.up_free);
            node.up_free = start + wire;
            node.up_blocks.push_back((start, start + wire));
            start + wire
        } else {
            // The worker's outbox sends small messages ahead of queued blocks: they
            // wait only for the block being written.
            while node.up_blocks.front().is_some_and(|&(_, e)| e <= self.now) {
                node.up_blocks.pop_front();
            }
            let busy_until = node
                .up_blocks
                .front()
                .filter(|&&(s, _)| s <= self.now)
                .map_or(self.now, |&(_, e)| e);
            busy_until + wire
        };
        let master_bw = self.cfg.cluster.master.bandwidth_mbps * 1e6;
        let t2 =
            (t1 + spec.latency_ms * 1e-3).max(self.master_in_free) + bytes as f64 * 8.0 / master_bw;
        self.master_in_free = t2;
        self.at(t2, Ev::ToMaster(i, m));
    }

    fn send_down(&mut self, i: usize, m: Down, extra: u64) {
        let spec = &self.cfg.cluster.nodes[i];
        let bytes = SMALL_MSG + 24 + extra;
        self.bytes_to_workers += bytes;
        let master_bw = self.cfg.cluster.master.bandwidth_mbps * 1e6;
        let t1 = self.now.max(self.master_out_free) + bytes as f64 * 8.0 / master_bw;
        self.master_out_free = t1;
        let node = &mut self.nodes[i];
        let t2 = (t1 + spec.latency_ms * 1e-3).max(node.down_free)
            + bytes as f64 * 8.0 / (spec.bandwidth_mbps * 1e6);
        node.down_free = t2;
        self.at(t2, Ev::ToWorker(i, m));
    }

    fn node_of(&self, w: WorkerId) -> usize {
        (w.0 - 1) as usize
    }

    fn dispatch(&mut self) {
        while let Some(out) = self.sched.poll() {
            self.trace.output(out);
            match out {
                Output::Assign(a) => {
                    let i = self.node_of(a.worker);
                    let extra = if self.nodes[i].knows_job {
                        0
                    } else {
                        self.nodes[i].knows_job = true;
                        self.cfg.description_bytes
                    };
                    let m = Down::Assign {
                        lease: a.lease,
                        bucket: a.bucket,
                    };
                    self.send_down(i, m, extra);
                }
                Output::Shrink {
                    worker,
                    lease,
                    rows_end,
                } => {
                    let i = self.node_of(worker);
                    self.send_down(i, Down::Shrink { lease, rows_end }, 0);
                }
                Output::Cancel { worker, lease } => {
                    let i = self.node_of(worker);
                    self.send_down(i, Down::Cancel { lease }, 0);
                }
                Output::Expired { .. } => {}
                Output::JobComplete(_) => self.done_at = Some(self.now),
            }
        }
    }

    fn handle(&mut self, ev: Ev) {
        match ev {
            Ev::Join(i) => {
                self.nodes[i].life = Life::Up;
                self.send_up(i, Up::Join);
                let cores = self.cfg.cluster.nodes[i].cores;
                self.send_up(i, Up::Request(cores + 1));
                self.at(self.now + HEARTBEAT_S, Ev::Heartbeat(i));
            }
            Ev::Leave(i) => self.leave(i),
            Ev::Crash(i) => self.crash(i),
            Ev::ToMaster(i, m) => self.at_master(i, m),
            Ev::ToWorker(i, m) => self.at_worker(i, m),
            Ev::SlotEnd(i, slot, generation) => self.slot_end(i, slot, generation),
            Ev::Progress(i) => self.progress(i),
            Ev::Heartbeat(i) => {
                if matches!(self.nodes[i].life, Life::Up | Life::Draining) {
                    self.send_up(i, Up::Heartbeat);
                    self.at(self.now + HEARTBEAT_S, Ev::Heartbeat(i));
                }
            }
            Ev::Tick => {
                self.call(Call::Tick);
                self.dispatch();
                self.at(self.now + HEARTBEAT_S, Ev::Tick);
            }
        }
    }

    fn at_master(&mut self, i: usize, m: Up) {
        let w = self.nodes[i].id;
        if !matches!(m, Up::Join | Up::Gone) {
            self.call(Call::Heartbeat { worker: w });
        }
        match m {
            Up::Join => {
                let cores = self.cfg.cluster.nodes[i].cores;
                self.call(Call::Joined {
                    worker: w,
                    threads: cores,
                });
            }
            Up::Request(count) => {
                self.call(Call::Requested { worker: w, count });
            }
            Up::Heartbeat => {}
            Up::Progress(leases) => {
                self.call(Call::Progress { worker: w, leases });
            }
            Up::Block {
                lease,
                bucket,
                secs: took,
            } => {
                let v = self.call(Call::BlockDone {
                    worker: w,
                    lease,
                    bucket,
                    secs: took,
                });
                if let Some(crate::scheduler::Verdict::Merge { .. }) = v {
                    let spec = &self.cfg.cluster.nodes[i];
                    self.realized_work += took * spec.speed / spec.cores as f64;
                    let r = &mut self.nodes[i].result;
                    r.buckets += 1;
                    r.samples += bucket.sample_count();
                    if let Some(cov) = &mut self.coverage {
                        let width = self.cfg.width;
                        for y in bucket.rect.y0..bucket.rect.y1 {
                            for x in bucket.rect.x0..bucket.rect.x1 {
                                cov[(y * width + x) as usize] += bucket.samples.len();
                            }
                        }
                    }
                } else {
                    self.nodes[i].result.wasted_s += took;
                }
            }
            Up::Shrunk { lease, rows_end } => {
                self.call(Call::Shrunk {
                    worker: w,
                    lease,
                    rows_end,
                });
            }
            Up::Return(leases) => {
                self.call(Call::Returned { worker: w, leases });
            }
            Up::Gone => {
                self.call(Call::Lost { worker: w });
            }
        }
        self.dispatch();
    }

    fn at_worker(&mut self, i: usize, m: Down) {
        match self.nodes[i].life {
            Life::Up => {}
            Life::Draining => {
                if let Down::Assign { lease, .. } = m {
                    self.send_up(i, Up::Return(vec![lease]));
                    return;
                }
            }
            Life::Absent | Life::Gone => return,
        }
        match m {
            Down::Assign { lease, bucket } => {
                tracing::trace!(node = i, %lease, t = self.now, "assign");
                self.nodes[i].queue.push_back((lease, bucket));
                self.start_ready(i);
                self.arm_progress(i);
            }
            Down::Shrink { lease, rows_end } => {
                tracing::trace!(node = i, %lease, rows_end, t = self.now, "shrink");
                self.shrink(i, lease, rows_end)
            }
            Down::Cancel { lease } => self.cancel(i, lease),
        }
    }

    fn arm_progress(&mut self, i: usize) {
        if !self.nodes[i].progress_armed {
            self.nodes[i].progress_armed = true;
            self.at(self.now + PROGRESS_S, Ev::Progress(i));
        }
    }

    fn progress(&mut self, i: usize) {
        let now = self.now;
        let node = &mut self.nodes[i];
        node.progress_armed = false;
        if !matches!(node.life, Life::Up | Life::Draining) {
            return;
        }
        let mut list: Vec<(LeaseId, bool, u32)> = node
            .slots
            .iter()
            .flatten()
            .filter(|r| !r.cancelled)
            .map(|r| (r.lease, true, r.rows_done(now)))
            .collect();
        list.extend(node.queue.iter().map(|(l, _)| (*l, false, 0)));
        if list.is_empty() {
            return;
        }
        self.send_up(i, Up::Progress(list));
        self.arm_progress(i);
    }

    fn start_ready(&mut self, i: usize) {
        loop {
            let node = &self.nodes[i];
            let Some(slot) = node.slots.iter().position(Option::is_none) else {
                return;
            };
            if node.queue.is_empty() {
                return;
            }
            let (lease, bucket) = self.nodes[i].queue.pop_front().expect("non-empty");
            let spec = &self.cfg.cluster.nodes[i];
            let per_slot = spec.speed / spec.cores as f64;
            let jitter = self.jitter();
            let r = bucket.rect;
            let mut t = self.now;
            let row_end: Vec<f64> = (r.y0..r.y1)
                .map(|y| {
                    t += self.cfg.cost.row(y, r.x0, r.x1) * bucket.samples.len() as f64 * jitter
                        / per_slot;
                    t
                })
                .collect();
            let node = &mut self.nodes[i];
            node.generation += 1;
            let end = *row_end.last().expect("buckets have rows");
            node.slots[slot] = Some(Running {
                lease,
                bucket,
                start: self.now,
                row_end,
                stop: r.y1,
                cancelled: false,
                generation: node.generation,
            });
            let g = node.generation;
            self.at(end, Ev::SlotEnd(i, slot, g));
        }
    }

    fn slot_end(&mut self, i: usize, slot: usize, generation: u64) {
        if let Some(r) = self.nodes[i].slots[slot]
            .as_ref()
            .filter(|r| r.generation == generation)
        {
            let (lease, y0, y1, took) = (r.lease, r.bucket.rect.y0, r.stop, self.now - r.start);
            tracing::trace!(node = i, %lease, y0, y1, took, t = self.now, "end");
        }
        let node = &mut self.nodes[i];
        if node.life == Life::Gone {
            return;
        }
        let Some(run) = node.slots[slot].take_if(|r| r.generation == generation) else {
            return;
        };
        let took = self.now - run.start;
        node.result.busy_s += took / self.cfg.cluster.nodes[i].cores as f64;
        // Like the worker: the request first, so it does not queue behind the block.
        self.bucket_left(i);
        let node = &mut self.nodes[i];
        if run.cancelled {
            node.result.wasted_s += took;
        } else {
            let mut bucket = run.bucket;
            bucket.rect.y1 = run.stop;
            self.send_up(
                i,
                Up::Block {
                    lease: run.lease,
                    bucket,
                    secs: took,
                },
            );
        }
        self.start_ready(i);
        if self.nodes[i].slots[slot].is_none() {
            tracing::trace!(node = i, slot, t = self.now, "idle");
        }
        self.maybe_goodbye(i);
    }

    /// A bucket left the node's hands: ask for one more, unless draining.
    fn bucket_left(&mut self, i: usize) {
        if self.nodes[i].life == Life::Up {
            self.send_up(i, Up::Request(1));
        }
    }

    fn shrink(&mut self, i: usize, lease: LeaseId, rows_end: u32) {
        let now = self.now;
        let node = &mut self.nodes[i];
        if let Some(q) = node.queue.iter().position(|(l, _)| *l == lease) {
            let (_, b) = node.queue.remove(q).expect("found");
            self.send_up(
                i,
                Up::Shrunk {
                    lease,
                    rows_end: b.rect.y0,
                },
            );
            self.bucket_left(i);
            return;
        }
        let Some(slot) = node
            .slots
            .iter()
            .position(|r| r.as_ref().is_some_and(|r| r.lease == lease && !r.cancelled))
        else {
            self.send_up(
                i,
                Up::Shrunk {
                    lease,
                    rows_end: u32::MAX,
                },
            );
            return;
        };
        let run = node.slots[slot].as_mut().expect("found");
        let y0 = run.bucket.rect.y0;
        // The row in progress finishes; rendering stops after it at the earliest.
        let in_progress = (y0 + run.rows_done(now) + 1).min(run.stop);
        let actual = rows_end.max(in_progress);
        if actual >= run.stop {
            let stop = run.stop;
            self.send_up(
                i,
                Up::Shrunk {
                    lease,
                    rows_end: stop,
                },
            );
            return;
        }
        run.stop = actual;
        node.generation += 1;
        run.generation = node.generation;
        let end = run.row_end[(actual - y0 - 1) as usize];
        let g = run.generation;
        self.send_up(
            i,
            Up::Shrunk {
                lease,
                rows_end: actual,
            },
        );
        self.at(end, Ev::SlotEnd(i, slot, g));
    }

    fn cancel(&mut self, i: usize, lease: LeaseId) {
        let now = self.now;
        let node = &mut self.nodes[i];
        if let Some(q) = node.queue.iter().position(|(l, _)| *l == lease) {
            node.queue.remove(q);
            self.bucket_left(i);
            self.start_ready(i);
            return;
        }
        let Some(slot) = node
            .slots
            .iter()
            .position(|r| r.as_ref().is_some_and(|r| r.lease == lease))
        else {
            return;
        };
        let run = node.slots[slot].as_mut().expect("found");
        // Abandoned at the end of the row in progress.
        let done = run.rows_done(now) as usize;
        let end = run.row_end.get(done).copied().unwrap_or(now);
        run.cancelled = true;
        node.generation += 1;
        run.generation = node.generation;
        let g = run.generation;
        self.at(end, Ev::SlotEnd(i, slot, g));
    }

    fn leave(&mut self, i: usize) {
        if self.nodes[i].life != Life::Up {
            return;
        }
        self.nodes[i].life = Life::Draining;
        let queued: Vec<LeaseId> = self.nodes[i].queue.drain(..).map(|(l, _)| l).collect();
        if !queued.is_empty() {
            self.send_up(i, Up::Return(queued));
        }
        self.maybe_goodbye(i);
    }

    fn maybe_goodbye(&mut self, i: usize) {
        let node = &mut self.nodes[i];
        if node.life == Life::Draining && node.slots.iter().all(Option::is_none) {
            node.life = Life::Gone;
            node.left_at = Some(self.now);
            self.send_up(i, Up::Gone);
        }
    }

    fn crash(&mut self, i: usize) {
        let now = self.now;
        let node = &mut self.nodes[i];
        if matches!(node.life, Life::Gone | Life::Absent) {
            return;
        }
        node.life = Life::Gone;
        node.left_at = Some(now);
        let cores = node.slots.len() as f64;
        for run in node.slots.iter_mut().filter_map(Option::take) {
            node.result.busy_s += (now - run.start) / cores;
            node.result.wasted_s += now - run.start;
        }
        node.queue.clear();
        // The master sees the connection drop one latency later.
        let lat = self.cfg.cluster.nodes[i].latency_ms * 1e-3;
        self.at(now + lat, Ev::ToMaster(i, Up::Gone));
    }

    fn report(mut self, initial: u32, scheduler_cpu_s: f64) -> SimReport {
        let end = self.done_at.unwrap_or(self.now);
        let cfg = self.cfg;
        let nominal = cfg.cost.total(cfg.width, cfg.height, cfg.spp);
        // The ideal is measured against the work as it was rendered (jitter included),
        // so efficiency says how well the capacity was used, not how lucky the draw was.
        let work = if self.realized_work > 0.0 {
            self.realized_work
        } else {
            nominal
        };
        let ideal = super::ideal_makespan(&cfg.cluster, work);
        let job = self.sched.job(self.job).expect("the job");
        let c = job.counters().clone();
        let complete = job.is_complete()
            && job.merges().iter().all(|&m| m == 1)
            && self
                .coverage
                .as_ref()
                .is_none_or(|cov| cov.iter().all(|&s| s == cfg.spp));
        let buckets_final = job.buckets().len() as u32;
        for (i, n) in self.nodes.iter_mut().enumerate() {
            let spec = &cfg.cluster.nodes[i];
            let from = spec.join_at_s.min(end);
            let to = n.left_at.unwrap_or(end).min(end);
            n.result.present_s = (to - from).max(0.0);
            // Work still running at the end (copies about to be cancelled) counts as busy.
            for run in n.slots.iter().flatten() {
                n.result.busy_s += (end - run.start).max(0.0) / spec.cores as f64;
                n.result.wasted_s += (end - run.start).max(0.0);
            }
            n.result.busy_s = n.result.busy_s.min(n.result.present_s);
            n.result.idle_s = n.result.present_s - n.result.busy_s;
        }
        SimReport {
            policy: cfg.policy.clone(),
            split: self.split.word().to_owned(),
            buckets: initial,
            buckets_final,
            width: cfg.width,
            height: cfg.height,
            spp: cfg.spp,
            makespan_s: end,
            ideal_s: ideal,
            efficiency: if end > 0.0 { ideal / end } else { 0.0 },
            work_s: work,
            nominal_work_s: nominal,
            bytes_to_workers: self.bytes_to_workers,
            bytes_to_master: self.bytes_to_master,
            scheduler_cpu_s,
            scheduler_inline_s: self.sched_cpu.as_secs_f64(),
            splits: c.splits,
            copies: c.copies,
            cancelled: c.cancelled,
            reassigned: c.reassigned,
            complete,
            nodes: self.nodes.into_iter().map(|n| n.result).collect(),
        }
    }
}
