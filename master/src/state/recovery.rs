//! Rebuilding the master's state from its data dir at start-up: every job the journal
//! knows, with its film as committed, and the scheduler given only the buckets that
//! were never committed. See [`crate::durable`] for what is on disk.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use rayfarm_core::{AssetStore, Bucket};
use rayfarm_protocol::{JobId, JobState, Recovery};

use super::{Job, JobFilm, State};
use crate::durable::{self, Durability, RecoveredJob};
use crate::journal::Record;

impl State {
    /// The state kept in `data_dir`: recovers whatever a previous master left there
    /// (cutting a torn journal tail), bumps the incarnation, and resumes every job that
    /// had not ended. Errors name the file that could not be read or written.
    pub fn open(
        heartbeat: Duration,
        policy: &str,
        data_dir: &Path,
        durability: Durability,
    ) -> Result<Self, String> {
        Self::open_within(heartbeat, policy, data_dir, durability, u64::MAX)
    }

    /// [`State::open`], its resumed jobs started as they fit `memory_budget`
    /// ([`State::set_memory_budget`]) and the others left waiting.
    pub fn open_within(
        heartbeat: Duration,
        policy: &str,
        data_dir: &Path,
        durability: Durability,
        memory_budget: u64,
    ) -> Result<Self, String> {
        let rec = durable::recover(data_dir)?;
        let mut st = Self::new(heartbeat, policy);
        st.incarnation = rec.epoch;
        st.durability = durability;
        st.memory_budget = memory_budget;
        let mut shadows = BTreeMap::new();
        let mut resets = Vec::new();
        // The newest journal position a checkpoint or tile copy holds: the journal's next
        // record is numbered past it.
        let mut max_seq = rec.max_covered;
        for rj in rec.jobs {
            let id = rj.meta.job;
            st.last_job = st.last_job.max(id.0);
            resets.extend(st.restore(rj, data_dir, &mut shadows, &mut max_seq));
        }
        let mut journal = rec.journal;
        journal.advance_to(max_seq + 1);
        let synced = durable::Synced::default();
        let writer = durable::spawn_writer(
            data_dir.to_owned(),
            journal,
            shadows,
            rec.job_records,
            durability,
            synced.clone(),
        );
        st.synced = Some(synced);
        for r in resets {
            writer.send(durable::Entry::Record(r));
        }
        st.writer = Some(writer);
        // Tiles the journal completed (their final copy was not written before the
        // crash) go to the writer as they would have.
        let ids: Vec<JobId> = st.jobs.keys().copied().collect();
        for id in ids {
            let finals = st.jobs[&id].film.held_finals();
            st.keep_tiles(id, &finals);
        }
        st.start_waiting();
        let live = st.jobs.values().filter(|j| !j.state.is_final()).count();
        if !st.jobs.is_empty() {
            tracing::info!(
                epoch = st.incarnation,
                jobs = st.jobs.len(),
                live,
                "state recovered"
            );
        }
        st.dispatch();
        Ok(st)
    }

    /// Puts one recovered job back; returns the records that reset it and plan its first
    /// pass again if it must start over (an adaptive or photon job whose journal kept
    /// none of its passes: cut before the first). Its writer shadow goes into `shadows`.
    fn restore(
        &mut self,
        rj: RecoveredJob,
        data_dir: &Path,
        shadows: &mut BTreeMap<JobId, durable::Shadow>,
        max_seq: &mut u64,
    ) -> Vec<Record> {
        let id = rj.meta.job;
        let m = &rj.meta;
        let restarts = (self.incarnation - m.epoch.min(self.incarnation)) as u32;
        let (state, error) = match (&rj.ended, &rj.error, &rj.bundle) {
            (Some((s, e)), _, _) => (*s, e.clone()),
            (None, Some(e), _) => (JobState::Failed, Some(format!("after a restart: {e}"))),
            (None, None, None) => (JobState::Failed, Some("after a restart: no bundle".into())),
            (None, None, Some(_)) => (JobState::Queued, None),
        };
        if state.is_final() {
            if rj.ended.is_none() {
                self.journal(Record::JobEnded {
                    job: id,
                    state,
                    error: error.clone(),
                });
            }
            let spp = m.spp as u64;
            let nominal = m.width as u64 * m.height as u64 * spp;
            // A done job's summary is in its EXR's header: its buckets and its estimate.
            let written = (state == JobState::Done)
                .then(|| {
                    crate::output::written_summary(data_dir, id, m.width as u64 * m.height as u64)
                })
                .flatten();
            // An adaptive job's spp is its cap: what it took is in its header.
            let samples_total = written.and_then(|w| w.samples).unwrap_or(nominal);
            self.jobs.insert(
                id,
                Job {
                    state,
                    error,
                    finished: Some(Instant::now()),
                    samples_done: if state == JobState::Done {
                        samples_total
                    } else {
                        0
                    },
                    buckets_recovered: written.map_or(0, |w| w.buckets),
                    estimated_error: written.and_then(|w| w.estimated_error),
                    times_recovered: written.and_then(|w| w.times),
                    recovery: Recovery {
                        restarts,
                        ..Recovery::default()
                    },
                    ..Job::new(
                        m.name.clone(),
                        m.priority,
                        m.split,
                        m.description.clone(),
                        // Its blocks are not reloaded: the images on disk are what remains.
                        JobFilm::released_film(),
                        written.map_or(m.buckets.len() as u32, |w| w.buckets),
                        samples_total,
                    )
                },
            );
            return Vec::new();
        }
        let sub = rj.bundle.expect("checked above");
        let mut assets = AssetStore::default();
        for (a, bytes) in sub.assets.iter().cloned() {
            // The bundle passed its CRC; a hash mismatch would be a bug of ours.
            if assets.insert_verified(a, bytes).is_err() {
                tracing::error!(job = %id, "bundle asset {} has the wrong hash", a.to_hex());
            }
        }
        let (w, h) = (m.width, m.height);
        // Nobody is connected yet: a resumed pass's photons are cut for one thread.
        let threads = self.threads_connected();
        // A photon job shoots its latest pass again and gathers what of it is left; an
        // adaptive one, the photon passes that its latest adaptive pass has left to gather.
        let mut remaining = rj.remaining;
        let photons = match (m.adaptive, rj.plan.is_some(), rj.photon_pass) {
            (true, false, Some(pass)) => {
                crate::photon::PhotonJob::new(&sub.description).and_then(|p| {
                    let done = rj.shadow.committed_buckets();
                    let p = p.resume(pass, |all| durable::remaining(all, &done, &rj.cuts))?;
                    remaining = p.photon_buckets(threads);
                    Some(p)
                })
            }
            (true, true, _) => crate::photon::PhotonJob::new(&sub.description).map(|mut p| {
                remaining = p.resume_adaptive_pass(&remaining, threads);
                p
            }),
            _ => None,
        };
        if m.adaptive && rj.plan.is_none() && photons.is_none() {
            // No pass of it journalled (the journal was cut before its first): start
            // over (the same image, more work).
            let mut sub = sub;
            sub.assets = Vec::new();
            // Its record says its passes are journalled: a uniform photon job stays
            // staged (pass-parallel, its blocks would be thrown away at every restart).
            if sub.target_error.is_none() {
                sub.split = rayfarm_protocol::Split::Pixels;
            }
            let first = self.queue(id, sub, assets);
            let planned = self.pass_planned(id, &first);
            self.schedule(id);
            shadows.insert(id, durable::Shadow::default());
            let j = self.jobs.get_mut(&id).expect("queued");
            j.recovery.restarts = restarts;
            j.submitted = super::instant_of_unix_ms(m.submitted_ms);
            tracing::warn!(job = %id, "job restarted from its first pass");
            let reset = Record::JobReset {
                job: id,
                width: w,
                height: h,
            };
            return std::iter::once(reset).chain(planned).collect();
        }
        let film = match restore_film(m, &sub, &rj.shadow, rj.film, &remaining, max_seq) {
            Ok(f) => f,
            Err(e) => {
                // Its merged samples are lost: resubmitting is the only honest way on.
                let error = format!("after a restart: {e}");
                tracing::error!(job = %id, "{error}");
                self.journal(Record::JobEnded {
                    job: id,
                    state: JobState::Failed,
                    error: Some(error.clone()),
                });
                self.jobs.insert(
                    id,
                    Job {
                        state: JobState::Failed,
                        error: Some(error),
                        finished: Some(Instant::now()),
                        ..Job::new(
                            sub.name,
                            sub.priority,
                            m.split,
                            sub.description,
                            JobFilm::released_film(),
                            0,
                            0,
                        )
                    },
                );
                return Vec::new();
            }
        };
        let committed = rj.shadow.committed.len() as u32;
        let samples_recovered: u64 = rj
            .shadow
            .committed
            .iter()
            .map(|c| c.bucket.sample_count())
            .sum();
        let samples_in_flight: u64 = rj.in_flight.iter().map(|b| b.sample_count()).sum();
        let priority = sub.priority;
        // An adaptive job resumes its latest pass, the plan as it stood.
        let plan = rj.plan.map(|p| *p);
        let samples_total = plan
            .as_ref()
            .map_or(w as u64 * h as u64 * m.spp as u64, |p| p.samples_planned());
        let j = Job {
            submitted: super::instant_of_unix_ms(m.submitted_ms),
            samples_done: samples_recovered,
            adaptive: plan,
            photons,
            recovery: Recovery {
                restarts,
                blocks_recovered: committed,
                samples_recovered,
                in_flight: rj.in_flight.len() as u32,
                samples_in_flight,
                ..Recovery::default()
            },
            in_flight: rj.in_flight,
            buckets_recovered: committed,
            assets,
            ..Job::new(
                sub.name,
                priority,
                m.split,
                sub.description,
                film,
                committed + remaining.len() as u32,
                samples_total,
            )
        };
        let pass = (j.adaptive.as_ref().map(|p| p.pass())).or(j.photons.as_ref().map(|p| p.pass));
        tracing::info!(job = %id, committed, remaining = remaining.len(),
            in_flight = j.recovery.in_flight, pass, "job resumed");
        self.jobs.insert(id, j);
        shadows.insert(id, rj.shadow);
        // It starts again as any job does, when it fits the memory budget.
        self.unscheduled.insert(id, remaining);
        self.waiting.push(id);
        Vec::new()
    }
}

/// Samples of `b` that land in `tile` of `grid`.
fn samples_in(grid: &rayfarm_core::TileGrid, tile: usize, b: &Bucket) -> u64 {
    let (t, r) = (grid.rect(tile), b.rect);
    let w = r.x1.min(t.x1).saturating_sub(r.x0.max(t.x0)) as u64;
    let h = r.y1.min(t.y1).saturating_sub(r.y0.max(t.y0)) as u64;
    w * h * b.samples.len() as u64
}

/// A resumed job's film: its tile file's copies, the blocks journalled after them merged
/// on top, every tile's samples counted from the committed buckets. A tile that is
/// final and whose copy holds all its blocks stays in the file (read once, to check
/// it); the others are held, and those the journal added to are dirty. Fails when a
/// tile's copy and the journal do not add up to its committed samples (a damaged file,
/// or a journal that no longer has them). Raises `max_seq` to the newest copy's seq.
fn restore_film(
    meta: &crate::journal::JobMeta,
    sub: &rayfarm_protocol::Submission,
    shadow: &durable::Shadow,
    recovered: durable::RecoveredFilm,
    remaining: &[Bucket],
    max_seq: &mut u64,
) -> Result<JobFilm, String> {
    let adaptive = sub.target_error.is_some();
    let staged_photons = meta.adaptive && !adaptive;
    let first: &[Bucket] = if meta.buckets.is_empty() {
        remaining
    } else {
        &meta.buckets
    };
    let mut film = super::new_film(
        meta.width,
        meta.height,
        meta.spp,
        adaptive,
        staged_photons,
        first,
    );
    let mut file = recovered.tiles;
    if let Some(f) = &file
        && f.grid() != &**film.grid()
    {
        let spp = (!adaptive).then_some(meta.spp);
        film = JobFilm::new(f.grid().clone(), spp);
    }
    let grid = film.grid().clone();
    let blocks = recovered.blocks;
    let mut stored_seq = vec![0u64; grid.len()];
    let mut gone = vec![false; grid.len()];
    for i in 0..grid.len() {
        let total: u64 = shadow
            .committed
            .iter()
            .map(|c| samples_in(&grid, i, &c.bucket))
            .sum();
        let stored = match file.as_mut() {
            Some(f) => f.read(i).map_err(|e| e.to_string())?,
            None => None,
        };
        let seq = stored.as_ref().map_or(0, |t| t.seq);
        // Its copy holds every block up to its seq, the journal the rest: together,
        // exactly the committed buckets' samples (each pixel counts them, good or bad).
        let in_copy: u64 = stored.as_ref().map_or(0, |t| {
            t.sums
                .iter()
                .map(|p| p.samples as u64 + p.bad_samples as u64)
                .sum()
        });
        let later: u64 = blocks
            .iter()
            .filter(|(s, _)| *s > seq)
            .map(|(_, b)| samples_in(&grid, i, &b.bucket))
            .sum();
        if in_copy + later != total {
            return Err(format!(
                "its film's tile {:?} holds {in_copy} samples in its tile file and {later} more \
                 in the journal, where its committed buckets have {total}",
                grid.rect(i)
            ));
        }
        *max_seq = (*max_seq).max(seq);
        gone[i] = stored.is_some() && later == 0 && film.final_at(i, total);
        let tile = match stored {
            Some(t) if !gone[i] => Some(std::sync::Arc::new(t.sums)),
            _ => None,
        };
        film.restore(i, tile, total, gone[i]);
        stored_seq[i] = seq;
    }
    for (seq, block) in &blocks {
        film.merge_recovered(block, |i| stored_seq[i] < *seq && !gone[i])?;
    }
    Ok(film)
}

#[cfg(test)]
mod tests;
