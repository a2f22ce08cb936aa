//! What workers' events do to the state: registration, loss, heartbeats' ticks, their
//! messages (blocks, declines, failures) and the assets they ask for. It must not touch
//! a socket: answers go to the node's outbox.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use rayfarm_protocol::text::{MAX_MESSAGE, escape_cut};
use rayfarm_protocol::{
    JobId, JobState, LeaseId, Load, MasterToWorker, NodeReport, NodeState, WorkerId,
};
use tokio::sync::mpsc::UnboundedSender;

use crate::durable::{Entry, Writer};

use super::*;

impl State {
    /// A worker registered; returns its id. What it says of itself is kept escaped
    /// ([`NodeReport::escaped`]): it goes to logs and terminals.
    pub fn register(
        &mut self,
        report: NodeReport,
        outbox: UnboundedSender<MasterToWorker>,
    ) -> WorkerId {
        let report = report.escaped();
        self.last_worker += 1;
        let id = WorkerId(self.last_worker);
        self.sched.on_worker_joined(id, report.threads);
        let _ = outbox.send(MasterToWorker::Registered {
            worker: id,
            heartbeat_ms: self.heartbeat.as_millis() as u32,
            epoch: self.incarnation,
        });
        self.nodes.insert(
            id,
            Node {
                load: Load {
                    cpu_percent: 0.0,
                    free_memory: report.free_memory,
                },
                report,
                state: NodeState::Awake,
                outbox: Some(outbox),
                known_jobs: BTreeSet::new(),
                buckets_done: 0,
                samples_done: 0,
                render_ns: 0,
                photon_maps: BTreeMap::new(),
                assets: Default::default(),
                last_heard: self.epoch.elapsed(),
            },
        );
        id
    }

    /// The worker's connection ended, politely or not.
    pub fn worker_lost(&mut self, id: WorkerId) {
        if let Some(n) = self.nodes.get_mut(&id) {
            n.state = NodeState::Offline;
            n.outbox = None;
        }
        let now = self.now();
        self.sched.on_worker_lost(id, now);
        self.dispatch();
    }

    /// Expires leases, shows workers silent for three heartbeats as lost, and compacts
    /// the journal when the writer asks; called a few times per heartbeat interval.
    pub fn tick(&mut self) {
        let now = self.now();
        self.sched.tick(now);
        for (id, n) in &mut self.nodes {
            let silent = now.saturating_sub(n.last_heard);
            if n.state == NodeState::Awake && silent > self.heartbeat * 3 {
                tracing::warn!(worker = %id, "silent for {silent:.1?}: lost");
                n.state = NodeState::Lost;
            }
        }
        self.dispatch();
        let now_i = Instant::now();
        for (&id, j) in &mut self.jobs {
            if j.writing && j.write_retry.is_some_and(|t| t <= now_i) {
                j.write_retry = None;
                self.to_write.push(id);
            }
        }
        if self
            .writer
            .as_ref()
            .is_some_and(Writer::take_compaction_request)
        {
            self.compact();
        }
        self.reclaim_tiles();
    }

    /// Checkpoints every job the data dir still holds, then has the journal rewritten down
    /// to its job records.
    fn compact(&mut self) {
        let live: Vec<JobId> = self
            .jobs
            .iter()
            .filter(|(_, j)| !j.state.is_final() || j.writing)
            .map(|(&id, _)| id)
            .collect();
        for job in live {
            self.checkpoint(job);
        }
        if let Some(w) = &self.writer {
            w.send(Entry::Compact);
        }
    }

    /// Handles one message from worker `id`.
    pub fn on_worker_message(
        &mut self,
        id: WorkerId,
        msg: rayfarm_protocol::WorkerToMaster,
    ) -> Reply {
        use rayfarm_protocol::WorkerToMaster as W;
        let now = self.now();
        // Any message proves the worker alive.
        self.sched.on_heartbeat(id, now);
        if let Some(n) = self.nodes.get_mut(&id) {
            n.last_heard = now;
            if n.state == NodeState::Lost {
                tracing::info!(worker = %id, "heard from again");
                n.state = NodeState::Awake;
            }
        }
        let reply = match msg {
            W::Register(_) => Reply::Close("registered twice".into()),
            W::Heartbeat(load) => {
                if let Some(n) = self.nodes.get_mut(&id) {
                    n.load = load;
                }
                Reply::Continue
            }
            W::Request { count } => {
                self.sched.on_bucket_requested(id, count, now);
                Reply::Continue
            }
            W::AssetRequest { job, ids } => self.serve_assets(id, job, ids),
            W::BlockDone {
                lease,
                epoch,
                job,
                block,
                render_ns,
            } => self.block_done(id, (epoch, lease), job, block, render_ns, now),
            W::Return { leases } => {
                for l in leases {
                    self.sched.on_lease_returned(id, l, now);
                }
                Reply::Continue
            }
            W::JobFailed { job, error } => {
                self.job_failed(id, job, escape_cut(&error, MAX_MESSAGE));
                Reply::Continue
            }
            W::JobDeclined { job, reason } => {
                self.decline(id, job, escape_cut(&reason, MAX_MESSAGE));
                Reply::Continue
            }
            W::Goodbye => Reply::Goodbye,
            W::Progress { leases } => {
                for p in leases {
                    self.sched
                        .on_progress(id, p.lease, p.started, p.rows_done, now);
                }
                Reply::Continue
            }
            W::Shrunk { lease, rows_end } => {
                self.sched.on_shrunk(id, lease, rows_end, now);
                Reply::Continue
            }
            W::PhotonsDone {
                lease,
                bucket,
                photons,
                render_ns,
            } => self.photons_done(id, lease, bucket, &photons, render_ns, now),
        };
        self.dispatch();
        reply
    }

    /// Worker `id` failed `job` (its scene did not build there, a render panicked): as
    /// after a decline, its buckets go elsewhere (those it holds are requeued at once).
    /// The job fails, with its first error, once it has failed on `fail_after_workers`
    /// distinct workers or no connected worker is left that has not failed or declined
    /// it: a poison job is never retried forever, and the queue moves on.
    fn job_failed(&mut self, id: WorkerId, job: JobId, error: String) {
        tracing::warn!(%job, worker = %id, "job failed on a worker: {error}");
        if self.jobs.get(&job).is_none_or(|j| j.state.is_final()) {
            return;
        }
        let again = self.declined.get(&job).is_some_and(|d| d.contains_key(&id));
        let (first, workers) = self.failed.entry(job).or_insert((error.clone(), 0));
        *workers += u32::from(!again);
        let (first, workers) = (first.clone(), *workers);
        let now = self.now();
        let held: Vec<LeaseId> = self
            .leases
            .iter()
            .filter(|(_, l)| l.0 == id && l.1 == job)
            .map(|(&l, _)| l)
            .collect();
        for lease in held {
            self.sched.on_lease_returned(id, lease, now);
        }
        self.sched.exclude(job, id);
        self.declined
            .entry(job)
            .or_default()
            .insert(id, format!("failed: {error}"));
        if workers >= self.fail_after_workers || self.nobody_left(job) {
            let on = if workers == 1 { "worker" } else { "workers" };
            let error = format!("{first} (failed on {workers} {on})");
            self.end_job(job, JobState::Failed, Some(error));
        }
    }

    /// Whether every connected worker has declined or failed `job`.
    fn nobody_left(&self, job: JobId) -> bool {
        let Some(declined) = self.declined.get(&job) else {
            return false;
        };
        self.nodes
            .iter()
            .filter(|(_, n)| n.outbox.is_some())
            .all(|(w, _)| declined.contains_key(w))
    }

    /// Worker `id` will not render `job`: its buckets go elsewhere. When every
    /// connected worker has declined (or failed) it, nobody can render it: it fails,
    /// with their reasons.
    fn decline(&mut self, id: WorkerId, job: JobId, reason: String) {
        tracing::warn!(%job, worker = %id, "worker declined the job: {reason}");
        self.sched.exclude(job, id);
        self.declined.entry(job).or_default().insert(id, reason);
        if self.nobody_left(job) {
            let declined = &self.declined[&job];
            let reasons: Vec<String> = declined
                .iter()
                .map(|(w, r)| {
                    let name = self.nodes.get(w).map_or("?", |n| n.report.name.as_str());
                    format!("{name}: {r}")
                })
                .collect();
            let error = format!("every worker declined it ({})", reasons.join("; "));
            self.end_job(job, JobState::Failed, Some(error));
        }
    }

    /// Queues the assets worker `id` asked for, each once, for [`State::next_asset`].
    /// Only a job sent to this worker may be asked for, and only its own assets: any
    /// other request closes the connection. A job that ended since is no error (its
    /// `DropJob` is on the way) and gets nothing.
    fn serve_assets(&mut self, id: WorkerId, job: JobId, ids: Vec<rayfarm_core::AssetId>) -> Reply {
        let Some(n) = self.nodes.get_mut(&id) else {
            return Reply::Continue;
        };
        let Some(j) = self.jobs.get(&job) else {
            return Reply::Close(format!("asset request for job {job}, which does not exist"));
        };
        if j.state.is_final() || j.writing {
            // Its assets are gone; the worker has a DropJob on its way.
            return Reply::Continue;
        }
        if !n.known_jobs.contains(&job) {
            return Reply::Close(format!(
                "asset request for job {job}, which was not sent to this worker"
            ));
        }
        for a in ids {
            match j.assets.get(&a) {
                Some(bytes) => {
                    n.assets.push(job, a, bytes.clone());
                }
                // A photon map the job's next pass replaced: the worker hears of the new
                // one (an honest worker may ask for the old one late).
                None if j.photons.is_some() => {}
                None => {
                    return Reply::Close(format!("asset {} is not part of job {job}", a.to_hex()));
                }
            }
        }
        Reply::Continue
    }

    /// Assets worker `id` asked for that wait for its socket.
    pub fn assets_waiting(&self, id: WorkerId) -> usize {
        self.nodes.get(&id).map_or(0, |n| n.assets.len())
    }

    /// The next asset worker `id` asked for, as the message to send (counted in its
    /// job's `asset_bytes_sent`); `None` when none waits. Its connection asks for one
    /// more only once the socket took the one before.
    pub fn next_asset(&mut self, id: WorkerId) -> Option<MasterToWorker> {
        let (job, asset, bytes) = self.nodes.get_mut(&id)?.assets.pop()?;
        if let Some(j) = self.jobs.get_mut(&job) {
            j.asset_bytes_sent += bytes.len() as u64;
        }
        Some(MasterToWorker::Asset {
            id: asset,
            bytes: bytes.to_vec(),
        })
    }
}
