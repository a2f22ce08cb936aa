//! What the master tells about its jobs and nodes: counters, reports, film snapshots and
//! the `Status` answer. Read-only; it must not change the state.

use rayfarm_core::adaptive::Plan;
use rayfarm_protocol::{JobId, JobState, JobStatus, NodeStatus, Recovery, StatusReport};

use super::film::FilmSnapshot;
use crate::scheduler::JobCounters;

use super::*;

impl State {
    /// Counters and per-bucket merge counts of a job.
    pub fn counters(&self, job: JobId) -> Option<(JobCounters, Vec<u32>)> {
        self.sched
            .job(job)
            .map(|j| (j.counters().clone(), j.merges().to_vec()))
            .or_else(|| self.jobs.get(&job)?.final_counters.clone())
    }

    /// Buckets in `job` now: its cut, an adaptive job's passes so far and the splits of
    /// its tail (a split bucket's rest is a bucket of its own, merged once like any);
    /// `None` if unknown.
    pub fn bucket_count(&self, job: JobId) -> Option<u32> {
        let j = self.jobs.get(&job)?;
        let merges = self
            .sched
            .job(job)
            .map(|jb| jb.merges().len())
            .or_else(|| j.final_counters.as_ref().map(|(_, m)| m.len()));
        // Before the scheduler has it (queued, not yet cut), or after a restart.
        Some(merges.map_or(j.buckets, |n| (n as u32).max(j.buckets)))
    }

    /// What `rayfarm report` draws for `job`, or `None` if unknown.
    /// Its time map (`time_s`) is left empty: it is read out of the film the snapshot
    /// gives (`None` once the film is released) outside the lock
    /// ([`crate::output::time_map`]).
    pub(crate) fn report(
        &self,
        job: JobId,
    ) -> Option<(rayfarm_protocol::JobReport, Option<FilmSnapshot>)> {
        let j = self.jobs.get(&job)?;
        let status = self.status();
        let line = status.jobs.into_iter().find(|s| s.id == job)?;
        let report = rayfarm_protocol::JobReport {
            job: line,
            nodes: status.nodes,
            blocks: j.blocks.clone(),
            time_s: Vec::new(),
        };
        Some((report, (!j.film.released()).then(|| j.film.snapshot())))
    }

    /// What to read job `job`'s film out from, outside the lock; `None` for an unknown
    /// job or a released film.
    pub(crate) fn film_snapshot(&self, job: JobId) -> Option<FilmSnapshot> {
        let j = self.jobs.get(&job)?;
        (!j.film.released()).then(|| j.film.snapshot())
    }

    /// The status report.
    pub fn status(&self) -> StatusReport {
        let jobs = self
            .jobs
            .iter()
            .filter(|(id, _)| !self.unconfirmed.contains(id))
            .map(|(&id, j)| {
                let c = self.counters(id).map(|c| c.0).unwrap_or_default();
                // Progress is what is on disk: a merge shows once it would survive a crash.
                // A done job's is its own (on disk before its images were written; after
                // a restart the writer counts nothing for it).
                let (buckets_done, samples_done) = match &self.synced {
                    Some(s) if j.state != JobState::Done || j.writing => s.get(id),
                    _ => (c.merged + j.buckets_recovered, j.samples_done),
                };
                let times = j.times();
                JobStatus {
                    id,
                    name: j.name.clone(),
                    // A job whose images are being written still reads as running.
                    state: if j.writing {
                        JobState::Running
                    } else {
                        j.state
                    },
                    progress: samples_done as f64 / j.samples_total.max(1) as f64,
                    priority: j.priority,
                    split: j.split,
                    width: j.description.film.width,
                    height: j.description.film.height,
                    spp: j.description.sampler.samples_per_pixel,
                    buckets: self.bucket_count(id).unwrap_or(j.buckets),
                    buckets_done,
                    samples_done,
                    samples_total: j.samples_total,
                    reassigned: c.reassigned,
                    duplicates: c.duplicates,
                    // Since its first assignment in this incarnation: what an earlier
                    // one merged is not in that time.
                    samples_per_sec: if times.running_s > 0.0 {
                        samples_done.saturating_sub(j.recovery.samples_recovered) as f64
                            / times.running_s
                    } else {
                        0.0
                    },
                    elapsed_s: times.elapsed_s,
                    error: j.error.clone(),
                    asset_bytes_sent: j.asset_bytes_sent,
                    started_s: j
                        .started
                        .map(|t| t.duration_since(self.epoch).as_secs_f64()),
                    finished_s: j
                        .finished
                        .map(|t| t.duration_since(self.epoch).as_secs_f64()),
                    adaptive: j.adaptive.as_ref().map(Plan::progress),
                    estimated_error: j.estimated_error,
                    recovery: (j.recovery != Recovery::default()).then_some(j.recovery),
                    photons: j.photons.as_ref().map(crate::photon::PhotonJob::progress),
                }
            })
            .collect();
        let nodes = self
            .nodes
            .iter()
            .map(|(&id, n)| {
                let busy_s = n.render_ns as f64 / 1e9 / n.report.threads.max(1) as f64;
                NodeStatus {
                    id,
                    name: n.report.name.clone(),
                    host: n.report.host.clone(),
                    cpu_model: n.report.cpu_model.clone(),
                    cores: n.report.cores,
                    threads: n.report.threads,
                    frequency_mhz: n.report.frequency_mhz,
                    os: n.report.os.clone(),
                    cpu_percent: n.load.cpu_percent,
                    total_memory: n.report.total_memory,
                    free_memory: n.load.free_memory,
                    state: n.state,
                    buckets_done: n.buckets_done,
                    samples_done: n.samples_done,
                    samples_per_sec: if busy_s > 0.0 {
                        n.samples_done as f64 / busy_s
                    } else {
                        0.0
                    },
                    leases: self.sched.leases_of(id) as u32,
                }
            })
            .collect();
        StatusReport {
            jobs,
            nodes,
            refusing: self.refusing(),
        }
    }
}
