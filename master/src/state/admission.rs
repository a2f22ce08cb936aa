//! Admission: submissions checked against the refusal state and the memory budget,
//! made durable, queued, and started in priority order as memory allows. It must not
//! schedule buckets (the scheduler does) nor write images.

use std::sync::Arc;

use rayfarm_core::adaptive::Plan;
use rayfarm_core::{AssetStore, Bucket, Film};
use rayfarm_protocol::{JobId, JobState, Split, Submission};
use tokio::sync::oneshot;

use super::film::film_bytes;
use crate::durable::{Bundle, Entry};
use crate::journal::{JobMeta, Record};
use crate::split;

use super::*;

impl State {
    /// Queues a validated submission.
    ///
    /// # Panics
    /// When the submission is refused ([`State::submit_durably`]): for tests that know it
    /// is not.
    pub fn submit(&mut self, sub: Submission, assets: AssetStore) -> JobId {
        let id = self.submit_durably(sub, assets).expect("accepted").0;
        self.schedule(id);
        id
    }

    /// Why the master accepts no job now: its data dir could not be written (the first
    /// error, kept until a restart). `None` when it accepts them.
    pub fn refusing(&self) -> Option<String> {
        let why = self.writer.as_ref()?.failed()?;
        Some(format!("cannot write its data dir: {why}"))
    }

    /// Queues a validated submission, or says why not (the master is [refusing]
    /// (State::refusing), or the job does not fit its memory budget). The receiver fires
    /// once the job is on disk (at once when nothing is kept on disk), or with why it
    /// could not be written; then [`State::schedule`] starts it, or [`State::withdraw`]
    /// forgets it. Until then it is in no status: its id is known to nobody.
    pub fn submit_durably(
        &mut self,
        sub: Submission,
        assets: AssetStore,
    ) -> Result<(JobId, oneshot::Receiver<Result<(), String>>), String> {
        if let Some(why) = self.refusing() {
            return Err(format!("the master accepts no job: it {why}"));
        }
        let d = &sub.description;
        if let Some(why) =
            self.memory_refusal(d.film.width, d.film.height, assets.total_bytes() as u64)
        {
            return Err(why);
        }
        self.last_job += 1;
        let id = JobId(self.last_job);
        let (tx, rx) = oneshot::channel();
        let bundle = Bundle {
            name: sub.name.clone(),
            priority: sub.priority,
            split: sub.split,
            buckets: sub.buckets,
            target_error: sub.target_error,
            description: Arc::new(sub.description.clone()),
            assets: assets.clone(),
        };
        let buckets = self.queue(id, sub, assets);
        let planned = self
            .writer
            .is_some()
            .then(|| self.pass_planned(id, &buckets))
            .flatten();
        let j = &self.jobs[&id];
        let meta = JobMeta {
            job: id,
            name: j.name.clone(),
            priority: j.priority,
            split: j.split,
            width: j.film.width(),
            height: j.film.height(),
            spp: j.description.sampler.samples_per_pixel,
            buckets: if j.adaptive.is_some() || j.photons.is_some() {
                Vec::new()
            } else {
                buckets
            },
            adaptive: j.adaptive.is_some() || j.photons.is_some(),
            epoch: self.incarnation,
            submitted_ms: unix_ms(std::time::SystemTime::now()),
            description: (*j.description).clone(),
        };
        let ended = j.state.is_final().then(|| (j.state, j.error.clone()));
        match &self.writer {
            Some(w) => {
                w.send(Entry::Submitted {
                    meta: Box::new(meta),
                    bundle: Box::new(bundle),
                    done: Some(tx),
                });
                if let Some(r) = planned {
                    self.journal(r);
                }
                if let Some((state, error)) = ended {
                    self.journal(Record::JobEnded {
                        job: id,
                        state,
                        error,
                    });
                }
            }
            None => {
                let _ = tx.send(Ok(()));
            }
        }
        self.unconfirmed.insert(id);
        self.dispatch();
        Ok((id, rx))
    }

    /// What happened that the data dir does not hold, once its writer failed (`None`
    /// while it has not): per job, the merged blocks it lacks. The workers that rendered
    /// them keep them until a master acknowledges them.
    pub fn unwritten(&self) -> Option<String> {
        let why = self.writer.as_ref()?.failed()?;
        let synced = self.synced.as_ref()?;
        let lacking: Vec<String> = self
            .jobs
            .iter()
            .filter_map(|(&id, j)| {
                // This incarnation's merges against those of them on disk.
                let merged = j.blocks.len() as u64;
                let on_disk =
                    (synced.get(id).0 as u64).saturating_sub(j.recovery.blocks_recovered as u64);
                (merged > on_disk).then(|| {
                    format!(
                        "job {id}: {} of its {merged} merged blocks",
                        merged - on_disk
                    )
                })
            })
            .collect();
        Some(if lacking.is_empty() {
            format!("nothing merged since its writer stopped ({why})")
        } else {
            format!(
                "{} (its writer stopped: {why}); the workers that rendered them keep them \
                 for the next master",
                lacking.join(", ")
            )
        })
    }

    /// Forgets a job that could not be written to the data dir (its submitter hears
    /// why, and no one else heard of it).
    pub fn withdraw(&mut self, job: JobId) {
        if self.unconfirmed.remove(&job) {
            self.sched.cancel_job(job);
            self.sched.forget_job(job);
            self.unscheduled.remove(&job);
            self.jobs.remove(&job);
        }
    }

    /// The record of a pass just begun, for recovery to resume from: an adaptive job's
    /// (its `buckets`, with the plan as it now stands) or a photon job's (when its
    /// photons are being shot); `None` for a uniform job, or a photon job gathering.
    pub(super) fn pass_planned(&self, job: JobId, buckets: &[Bucket]) -> Option<Record> {
        let j = self.jobs.get(&job)?;
        if let Some(plan) = &j.adaptive {
            // A photon-mapped one's pass is its gather buckets: what its blocks cover.
            let buckets = match &j.photons {
                Some(p) => p.adaptive_gathers(),
                None => buckets.to_vec(),
            };
            return Some(Record::PassPlanned {
                job,
                plan: Box::new(plan.clone()),
                buckets,
            });
        }
        let p = j.photons.as_ref()?;
        (p.stage == crate::photon::Stage::Shooting)
            .then_some(Record::PhotonPass { job, pass: p.pass })
    }

    /// Journals [`State::pass_planned`] (when there is a journal: else the plan is not
    /// even copied).
    pub(super) fn journal_pass(&self, job: JobId, buckets: &[Bucket]) {
        if self.writer.is_some()
            && let Some(r) = self.pass_planned(job, buckets)
        {
            self.journal(r);
        }
    }

    /// Makes job `id` of `sub` with its first buckets, for [`State::schedule`] to start
    /// (unless the submission is refused); returns those buckets.
    pub(super) fn queue(&mut self, id: JobId, sub: Submission, assets: AssetStore) -> Vec<Bucket> {
        let d = sub.description;
        let (w, h, spp) = (d.film.width, d.film.height, d.sampler.samples_per_pixel);
        // An adaptive job's passes are cut by its plan's tiles (the image's size alone,
        // never the cluster), so the image does not depend on who is connected.
        let mut plan = None;
        let mut error = None;
        if let Some(e) = sub.target_error {
            match Plan::new(w, h, e, spp) {
                Ok(p) => plan = Some(p),
                Err(e) => error = Some(format!("target_error: {e}")),
            }
        }
        let first_pass = plan
            .as_mut()
            .map(|p| p.next_pass(&Film::new(w, h)).unwrap_or_default());
        let threads = self.threads_connected();
        // A photon-mapped job starts with its first pass's photon buckets, unless it
        // renders pass-parallel: then its buckets shoot their own passes, and the master
        // knows it as it knows a path-traced job.
        let mut photons = crate::photon::PhotonJob::new(&d);
        let pass_parallel = first_pass.is_none()
            && photons.as_ref().is_some_and(|p| {
                p.setup.progressive() && split::pass_parallel(sub.split, p.passes(), threads)
            });
        if pass_parallel {
            photons = None;
        }
        // `auto` is resolved here, from the samples per pixel and the threads connected now.
        let mode = match sub.split {
            _ if first_pass.is_some() => Split::Tiles,
            _ if pass_parallel => Split::Samples,
            Split::Auto => split::auto_split(spp),
            s => s,
        };
        let n = match sub.buckets {
            _ if first_pass.is_some() => 0,
            // One pass a bucket at least, so that passes spread over threads; `spp` is
            // the most that shoot no pass twice.
            n if pass_parallel => n.max(spp),
            0 => split::auto_buckets(w, h, spp, mode, threads.max(1)),
            n => n,
        };
        let buckets = match (first_pass, photons.as_mut()) {
            (Some(pass), Some(p)) => p.plan_adaptive_pass(&pass, threads),
            (Some(pass), None) => split::adaptive_pass(pass),
            (None, Some(p)) => p.photon_buckets(threads),
            (None, None) => split::buckets(w, h, spp, mode, n),
        };
        let samples_total = plan
            .as_ref()
            .map_or(w as u64 * h as u64 * spp as u64, |p| p.samples_planned());
        let film = new_film(w, h, spp, plan.is_some(), photons.is_some(), &buckets);
        self.jobs.insert(
            id,
            Job {
                state: if error.is_some() {
                    JobState::Failed
                } else {
                    JobState::Queued
                },
                error,
                adaptive: plan,
                photons,
                assets,
                ..Job::new(
                    sub.name,
                    sub.priority,
                    mode,
                    d,
                    film,
                    buckets.len() as u32,
                    samples_total,
                )
            },
        );
        if self.jobs[&id].state.is_final() {
            return buckets;
        }
        self.unscheduled.insert(id, buckets.clone());
        buckets
    }

    /// Render threads of the workers connected now.
    pub(crate) fn threads_connected(&self) -> u32 {
        self.nodes
            .values()
            .filter(|n| n.outbox.is_some())
            .map(|n| n.report.threads.max(1))
            .sum()
    }

    /// Lets a queued job start: the client connection calls it once the job is on disk,
    /// so nothing renders for a job a crash would forget. It starts (its buckets go to
    /// the scheduler) once its film fits in the memory budget beside the jobs started
    /// before it; jobs wait in priority order, and none overtakes one that does not fit.
    pub fn schedule(&mut self, job: JobId) {
        self.unconfirmed.remove(&job);
        if self.unscheduled.contains_key(&job) && !self.waiting.contains(&job) {
            self.waiting.push(job);
        }
        self.start_waiting();
    }

    /// Starts the waiting jobs that fit, highest priority (then oldest) first.
    pub(super) fn start_waiting(&mut self) {
        let jobs = &self.jobs;
        self.waiting
            .retain(|id| jobs.get(id).is_some_and(|j| !j.state.is_final()));
        self.waiting
            .sort_by_key(|id| (std::cmp::Reverse(self.jobs[id].priority), *id));
        let mut started = false;
        while let Some(&job) = self.waiting.first() {
            let film = self.jobs[&job].film.full_bytes();
            if self.held_bytes().saturating_add(film) > self.memory_budget
                && !self.reserved.is_empty()
            {
                tracing::debug!(%job, film, held = self.held_bytes(), budget = self.memory_budget,
                    "job waits for memory");
                break;
            }
            self.waiting.remove(0);
            let Some(buckets) = self.unscheduled.remove(&job) else {
                continue;
            };
            self.reserved.insert(job, film);
            let now = self.now();
            self.sched
                .add_job(job, self.jobs[&job].priority, buckets, now);
            started = true;
        }
        if started {
            self.dispatch();
        }
    }

    /// Bytes live jobs hold or may hold: their assets, and the started ones' films' worst
    /// cases.
    pub fn held_bytes(&self) -> u64 {
        let assets: u64 = self
            .jobs
            .values()
            .map(|j| j.assets.total_bytes() as u64)
            .sum();
        assets.saturating_add(self.reserved.values().sum())
    }

    /// Why a submission may not be queued for want of memory: it needs more than the
    /// whole budget, or its assets more than what is left of it now. `None` if it may.
    pub fn memory_refusal(&self, width: u32, height: u32, asset_bytes: u64) -> Option<String> {
        let mib = |b: u64| b as f64 / (1 << 20) as f64;
        let film = film_bytes(width, height);
        let needs = film.saturating_add(asset_bytes);
        if needs > self.memory_budget {
            return Some(format!(
                "the job needs {:.0} MiB of the master's memory ({width}x{height} film at \
                 {} bytes a pixel, {:.0} MiB of assets), more than its budget of {:.0} MiB \
                 (job_memory_mib)",
                mib(needs),
                std::mem::size_of::<rayfarm_core::PixelSums>(),
                mib(asset_bytes),
                mib(self.memory_budget)
            ));
        }
        let assets: u64 = self
            .jobs
            .values()
            .map(|j| j.assets.total_bytes() as u64)
            .sum();
        (assets.saturating_add(asset_bytes) > self.memory_budget).then(|| {
            format!(
                "the job's assets ({:.0} MiB) do not fit in the master's memory budget beside \
                 those of the jobs queued now ({:.0} of {:.0} MiB): submit it once some finish",
                mib(asset_bytes),
                mib(assets),
                mib(self.memory_budget)
            )
        })
    }

    /// Sets the memory budget of live jobs (see [`State::schedule`]).
    pub fn set_memory_budget(&mut self, bytes: u64) {
        self.memory_budget = bytes;
        self.start_waiting();
    }
}
