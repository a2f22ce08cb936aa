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
mod tests {
    use super::*;
    use rayfarm_core::{Bucket, PixelBlock, Rect, SampleRange};
    use rayfarm_protocol::{
        JobStatus, LeaseId, MasterToWorker, NodeReport, Split, WorkerToMaster as W,
    };
    use rayfarm_worker::{FakeRenderer, Renderer};
    use tokio::sync::mpsc;

    const HB: Duration = Duration::from_secs(60);

    fn submission() -> (rayfarm_protocol::Submission, AssetStore) {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/cornell-box.pbrt");
        let sub = crate::submission::load(
            Path::new(path),
            Some(4),
            Some((32, 16)),
            Split::Pixels,
            16,
            0,
        )
        .unwrap();
        let assets = crate::validate::validate(&sub, &Default::default()).unwrap();
        (sub, assets)
    }

    /// What the fake renderer gives for `bucket`.
    fn render(st: &State, job: JobId, bucket: &Bucket) -> PixelBlock {
        let d = &st.jobs[&job].description;
        let assets = st.jobs[&job].assets.clone();
        FakeRenderer::default()
            .build(d, &assets)
            .unwrap()
            .render(bucket)
    }

    /// Registers a worker that wants `want` buckets; returns it and its outbox.
    fn worker(
        st: &mut State,
        want: u32,
    ) -> (
        rayfarm_protocol::WorkerId,
        mpsc::UnboundedReceiver<MasterToWorker>,
    ) {
        let (tx, rx) = mpsc::unbounded_channel();
        let report = NodeReport {
            threads: 1,
            ..Default::default()
        };
        let id = st.register(report, tx);
        st.on_worker_message(id, W::Request { count: want });
        (id, rx)
    }

    fn assigned(rx: &mut mpsc::UnboundedReceiver<MasterToWorker>) -> Vec<(LeaseId, Bucket)> {
        let mut out = Vec::new();
        while let Ok(m) = rx.try_recv() {
            if let MasterToWorker::Assign { lease, bucket, .. } = m {
                out.push((lease, bucket));
            }
        }
        out
    }

    /// Job `job`'s film, dense (its final tiles read out of `dir`, once on disk).
    fn film_of(st: &State, dir: Option<&Path>, job: JobId) -> rayfarm_core::Film {
        st.flush();
        let snap = st.film_snapshot(job).expect("a film");
        let dir = dir.unwrap_or(Path::new("/no/data/dir"));
        crate::output::read_film(snap, dir, job).unwrap()
    }

    /// What the server's writing of `job`'s images gives back: its film when it fits the
    /// finished films' budget.
    fn written(st: &State, dir: Option<&Path>, job: JobId) -> crate::output::Written {
        let keep = st.jobs[&job].film.full_bytes() <= st.finished_films_bytes;
        let tiled = |f: rayfarm_core::Film| {
            let (w, h) = (f.width(), f.height());
            let mut t = rayfarm_core::TileFilm::new(std::sync::Arc::new(
                rayfarm_core::TileGrid::regular(w, h),
            ));
            let all = Bucket {
                rect: Rect::full(w, h),
                samples: SampleRange::all(1),
            };
            t.merge(&PixelBlock {
                bucket: all,
                pixels: f.pixels().to_vec(),
            })
            .unwrap();
            t
        };
        crate::output::Written {
            estimate: Default::default(),
            film: keep.then(|| tiled(film_of(st, dir, job))),
        }
    }

    #[test]
    fn a_crash_after_checkpoints_and_compaction_recovers_the_film_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = Durability {
            checkpoint_every: 3,
            compact_bytes: 6 << 10,
        };
        let (sub, assets) = submission();
        let mut st = State::open(HB, "fcfs", dir.path(), cfg).unwrap();
        let job = st.submit(sub, assets);
        let (w, mut rx) = worker(&mut st, 16);
        let leases = assigned(&mut rx);
        let total = st.jobs[&job].buckets as usize;
        assert!(leases.len() == 16 && total > 16, "{total} buckets");
        // Ten blocks come back; six leases are in flight when the master dies.
        for &(lease, bucket) in &leases[..10] {
            let block = render(&st, job, &bucket);
            let r = st.on_worker_message(
                w,
                W::BlockDone {
                    lease,
                    epoch: 1,
                    job,
                    block,
                    render_ns: 1,
                },
            );
            assert_eq!(r, super::super::Reply::Continue);
        }
        // The writer asks for compaction; the state's next tick checkpoints and sends it.
        st.flush();
        st.tick();
        st.flush();
        std::thread::sleep(Duration::from_millis(20));
        let elapsed = st.status().jobs[0].elapsed_s;
        let film = film_of(&st, Some(dir.path()), job);
        let (_, replay) = crate::journal::Journal::open(dir.path().join("journal")).unwrap();
        let blocks = replay
            .records
            .iter()
            .filter(|(_, r)| matches!(r, Record::BlockCommitted { .. }))
            .count();
        assert!(
            blocks < 10,
            "the journal was not compacted: {blocks} blocks in it"
        );
        assert!(crate::checkpoint::checkpoint_path(dir.path(), job).exists());
        drop((st, rx));

        let mut st = State::open(HB, "fcfs", dir.path(), cfg).unwrap();
        assert_eq!(st.incarnation(), 2);
        assert_eq!(
            film_of(&st, Some(dir.path()), job),
            film,
            "the recovered film differs"
        );
        let j = &st.jobs[&job];
        assert_eq!(j.recovery.blocks_recovered, 10);
        assert_eq!(j.recovery.in_flight, 6);
        let status = st.status().jobs.into_iter().find(|s| s.id == job).unwrap();
        assert_eq!(status.buckets_done, 10);
        // Its time counts from its submission (journalled to the millisecond), not from
        // the restart.
        assert!(
            status.elapsed_s > elapsed - 2e-3 && elapsed >= 0.02,
            "{status:?}"
        );
        // A worker that held lease 11 through the crash delivers it (merged); one that
        // never heard the ack of lease 1 sends it again (dropped: committed).
        let (w2, mut rx2) = worker(&mut st, 0);
        let full = Bucket {
            rect: Rect::full(32, 16),
            samples: SampleRange::all(4),
        };
        let mut want = rayfarm_core::Film::new(32, 16);
        want.merge(&render(&st, job, &full)).unwrap();
        for &(lease, bucket) in [leases[10], leases[0]].iter() {
            let block = render(&st, job, &bucket);
            st.on_worker_message(
                w2,
                W::BlockDone {
                    lease,
                    epoch: 1,
                    job,
                    block,
                    render_ns: 1,
                },
            );
        }
        let r = st.jobs[&job].recovery;
        assert_eq!((r.blocks_adopted, r.blocks_stale), (1, 1), "{r:?}");
        // The rest is rendered anew (the in-flight five and the never leased); the
        // adopted bucket is not sent out again.
        st.on_worker_message(w2, W::Request { count: 32 });
        let again = assigned(&mut rx2);
        assert_eq!(again.len(), total - 11, "{again:?}");
        assert!(!again.iter().any(|(_, b)| *b == leases[10].1));
        for (lease, bucket) in again {
            let block = render(&st, job, &bucket);
            st.on_worker_message(
                w2,
                W::BlockDone {
                    lease,
                    epoch: 2,
                    job,
                    block,
                    render_ns: 1,
                },
            );
        }
        assert_eq!(film_of(&st, Some(dir.path()), job), want);
        assert_eq!(st.to_write, vec![job], "the job completed");
        let r = st.jobs[&job].recovery;
        let in_flight: u64 = leases[11..].iter().map(|l| l.1.sample_count()).sum();
        assert_eq!(r.samples_rerendered, in_flight);
    }

    /// Renders every bucket `w` is given until `job` has merged all of them; returns the
    /// last lease it used.
    fn render_all(
        st: &mut State,
        job: JobId,
        w: rayfarm_protocol::WorkerId,
        rx: &mut mpsc::UnboundedReceiver<MasterToWorker>,
    ) -> LeaseId {
        let leases = drive(st, (job, w, 1), rx, usize::MAX);
        assert!(st.to_write.contains(&job), "{job} did not finish");
        *leases.last().expect("leases were granted")
    }

    /// Renders what `w` is given (asking for more as its prefetch empties), under
    /// `epoch`, until nothing more comes or `limit` blocks are back; returns their leases.
    fn drive(
        st: &mut State,
        (job, w, epoch): (JobId, rayfarm_protocol::WorkerId, u64),
        rx: &mut mpsc::UnboundedReceiver<MasterToWorker>,
        limit: usize,
    ) -> Vec<LeaseId> {
        let mut done = Vec::new();
        while done.len() < limit {
            let mut got = assigned(rx);
            if got.is_empty() {
                st.on_worker_message(w, W::Request { count: 4 });
                got = assigned(rx);
            }
            if got.is_empty() {
                break;
            }
            for (lease, bucket) in got.into_iter().take(limit - done.len()) {
                let block = render(st, job, &bucket);
                let msg = W::BlockDone {
                    lease,
                    epoch,
                    job,
                    block,
                    render_ns: 1,
                };
                assert_eq!(st.on_worker_message(w, msg), super::super::Reply::Continue);
                done.push(lease);
            }
        }
        done
    }

    #[test]
    fn a_staged_photon_job_whose_journal_lost_its_pass_starts_over_staged() {
        use rayfarm_core::description::{IntegratorKind, PhotonDesc};
        let dir = tempfile::tempdir().unwrap();
        let mut st = State::open(HB, "fcfs", dir.path(), Durability::default()).unwrap();
        // Three passes on two threads: `auto` stages them.
        let (_w1, _rx1) = worker(&mut st, 1);
        let (_w2, _rx2) = worker(&mut st, 1);
        let (mut sub, assets) = submission();
        sub.split = Split::Auto;
        sub.description.sampler.samples_per_pixel = 3;
        sub.description.integrator.kind = IntegratorKind::Sppm(PhotonDesc {
            radius: 30.0,
            photons_per_pass: Some(4096),
        });
        let job = st.submit(sub, assets);
        assert!(st.jobs[&job].photons.is_some(), "not staged");
        st.flush();
        drop(st);
        // The journal is cut before its first pass's record.
        let path = dir.path().join("journal");
        let (mut journal, replay) = crate::journal::Journal::open(&path).unwrap();
        let keep: Vec<(u64, Record)> = replay
            .records
            .into_iter()
            .filter(|(_, r)| !matches!(r, Record::PhotonPass { .. }))
            .collect();
        journal.rewrite(&keep).unwrap();
        drop(journal);
        // Nobody is connected: `auto` would now render it pass-parallel, whose blocks a
        // later restart would throw away (its record says its passes are journalled).
        let st = State::open(HB, "fcfs", dir.path(), Durability::default()).unwrap();
        let j = &st.jobs[&job];
        assert!(j.photons.is_some(), "restarted pass-parallel");
        assert_eq!(j.photons.as_ref().unwrap().pass, 0);
    }

    #[test]
    fn two_crashes_with_a_compaction_and_checkpoints_between_lose_no_sample() {
        // Buckets of sample ranges: a tile is final only once its every range is merged,
        // so tiles stay in memory across the restarts, merged into from the journal.
        // Fails without recovered merges marked dirty, or with the journal numbering
        // from its last record after a compaction.
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/cornell-box.pbrt");
        let sub = crate::submission::load(
            Path::new(path),
            Some(4),
            Some((32, 16)),
            Split::Samples,
            8,
            0,
        )
        .unwrap();
        let assets = crate::validate::validate(&sub, &Default::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let cfg = Durability {
            checkpoint_every: 2,
            compact_bytes: 6 << 10,
        };
        // The unbroken run's film.
        let mut st = State::new(HB, "fcfs");
        let whole = st.submit(sub.clone(), assets.clone());
        let (w, mut rx) = worker(&mut st, 4);
        drive(&mut st, (whole, w, 1), &mut rx, usize::MAX);
        let want = film_of(&st, None, whole);

        // Three blocks, the third after a checkpoint: it is in the journal only when the
        // master dies.
        let mut st = State::open(HB, "fcfs", dir.path(), cfg).unwrap();
        let job = st.submit(sub, assets);
        let (w, mut rx) = worker(&mut st, 4);
        assert_eq!(drive(&mut st, (job, w, 1), &mut rx, 3).len(), 3);
        st.flush();
        drop((st, rx));
        // The restart merges it from the journal; a compaction drops it from there (its
        // tiles must be checkpointed first), and the master dies before it writes more.
        let mut st = State::open(HB, "fcfs", dir.path(), cfg).unwrap();
        st.flush();
        st.tick();
        st.flush();
        let (_, replay) = crate::journal::Journal::open(dir.path().join("journal")).unwrap();
        assert!(
            !replay
                .records
                .iter()
                .any(|(_, r)| matches!(r, Record::BlockCommitted { .. })),
            "not compacted"
        );
        drop(st);
        // Two more blocks under the next incarnation (numbered past the checkpoints,
        // though the compacted journal ends in an old record), a compaction, a crash.
        let mut st = State::open(HB, "fcfs", dir.path(), cfg).unwrap();
        let (w, mut rx) = worker(&mut st, 4);
        assert_eq!(drive(&mut st, (job, w, 3), &mut rx, 2).len(), 2);
        st.flush();
        st.tick();
        st.flush();
        drop((st, rx));
        // The rest, and the image is the unbroken run's.
        let mut st = State::open(HB, "fcfs", dir.path(), cfg).unwrap();
        let j = &st.jobs[&job];
        assert!(!j.state.is_final(), "{:?}: {:?}", j.state, j.error);
        assert_eq!(j.recovery.blocks_recovered, 5);
        let (w, mut rx) = worker(&mut st, 4);
        drive(&mut st, (job, w, 4), &mut rx, usize::MAX);
        assert!(st.to_write.contains(&job), "unfinished");
        assert_eq!(film_of(&st, Some(dir.path()), job), want);
    }

    #[test]
    fn a_complete_job_is_not_cancelled_and_a_failed_image_write_is_tried_again() {
        let (sub, assets) = submission();
        let mut st = State::new(HB, "fcfs");
        let job = st.submit(sub, assets);
        let (w, mut rx) = worker(&mut st, 4);
        render_all(&mut st, job, w, &mut rx);
        st.to_write.clear();
        // Every bucket is merged: a cancel (or a worker's failure) ends it no more.
        st.cancel(job);
        assert!(st.jobs[&job].writing && !st.jobs[&job].state.is_final());
        // The disk is full: the job waits, complete, with why, and is written again.
        st.images_written(job, Err("1.exr: No space left on device".into()));
        let j = &st.jobs[&job];
        assert!(
            j.writing && !j.state.is_final() && !j.film_released(),
            "{j:?}"
        );
        assert!(
            j.error.as_deref().unwrap().contains("No space left"),
            "{j:?}"
        );
        st.tick();
        assert!(st.to_write.is_empty(), "tried again at once");
        st.jobs.get_mut(&job).unwrap().write_retry = Some(Instant::now());
        st.tick();
        assert_eq!(st.to_write, vec![job]);
        let w = written(&st, None, job);
        st.images_written(job, Ok(w));
        let j = &st.jobs[&job];
        assert_eq!((j.state, j.error.as_deref()), (JobState::Done, None));
    }

    #[test]
    fn an_adaptive_job_resumes_its_pass_after_a_crash_and_ends_as_an_unbroken_run() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/cornell-box.pbrt");
        let mut sub =
            crate::submission::load(Path::new(path), None, Some((64, 32)), Split::Auto, 0, 0)
                .unwrap();
        crate::submission::make_adaptive(&mut sub, 0.05, Some(256));
        let assets = crate::validate::validate(&sub, &Default::default()).unwrap();
        // Unbroken.
        let mut st = State::new(HB, "fcfs");
        let a = st.submit(sub.clone(), assets.clone());
        let (w, mut rx) = worker(&mut st, 4);
        drive(&mut st, (a, w, 1), &mut rx, usize::MAX);
        assert!(st.to_write.contains(&a), "unfinished");
        let (film, plan) = (film_of(&st, None, a), st.jobs[&a].adaptive.clone().unwrap());
        assert!(plan.pass() >= 3, "{} passes", plan.pass());

        // The first pass and one block of the second, then the master dies; a small
        // journal compacts and checkpoints on the way.
        let dir = tempfile::tempdir().unwrap();
        let cfg = Durability {
            checkpoint_every: 3,
            compact_bytes: 8 << 10,
        };
        let mut st = State::open(HB, "fcfs", dir.path(), cfg).unwrap();
        let b = st.submit(sub, assets);
        let first = st.jobs[&b].buckets as usize;
        let (w, mut rx) = worker(&mut st, 4);
        assert_eq!(
            drive(&mut st, (b, w, 1), &mut rx, first + 1).len(),
            first + 1
        );
        assert_eq!(st.jobs[&b].adaptive.as_ref().unwrap().pass(), 2);
        let second = st.jobs[&b].buckets as usize - first;
        st.flush();
        drop((st, rx));
        let (_, replay) = crate::journal::Journal::open(dir.path().join("journal")).unwrap();
        let planned = replay
            .records
            .iter()
            .filter(|(_, r)| matches!(r, Record::PassPlanned { .. }))
            .count();
        assert!((1..=2).contains(&planned), "{planned} planned passes kept");

        let mut st = State::open(HB, "fcfs", dir.path(), cfg).unwrap();
        let j = &st.jobs[&b];
        assert_eq!(
            j.adaptive.as_ref().map(|p| p.pass()),
            Some(2),
            "not resumed"
        );
        assert_eq!(j.recovery.blocks_recovered as usize, first + 1);
        assert_eq!(
            st.sched.job(b).unwrap().merges().len(),
            second - 1,
            "the second pass's rest is what remains"
        );
        let (w, mut rx) = worker(&mut st, 4);
        drive(&mut st, (b, w, 2), &mut rx, usize::MAX);
        assert!(st.to_write.contains(&b), "unfinished after the restart");
        assert_eq!(
            film_of(&st, Some(dir.path()), b),
            film,
            "not the unbroken run's image"
        );
        assert_eq!(st.jobs[&b].adaptive.as_ref(), Some(&plan));
    }

    #[test]
    fn a_finished_job_lets_go_of_its_scheduling_records_and_beyond_the_budget_of_its_film() {
        let (sub, assets) = submission();
        let mut st = State::new(HB, "fcfs");
        let one = st.submit(sub.clone(), assets.clone());
        let (w, mut rx) = worker(&mut st, 4);
        let late = render_all(&mut st, one, w, &mut rx);
        let buckets = st.jobs[&one].buckets;
        let film_bytes = st.jobs[&one].film_bytes();
        // Until its images are on disk the scheduler keeps it.
        assert!(st.sched.job(one).is_some());
        st.images_written(one, Ok(written(&st, None, one)));
        assert!(
            st.sched.job(one).is_none(),
            "the scheduler still holds the job"
        );
        assert!(
            st.leases.is_empty(),
            "{} lease records kept",
            st.leases.len()
        );
        // Its counters survive the scheduler's record: every bucket merged once.
        let (c, merges) = st.counters(one).expect("counters kept");
        assert_eq!(c.merged, buckets);
        assert!(merges.len() == buckets as usize && merges.iter().all(|&m| m == 1));
        let status = st.status().jobs.into_iter().find(|s| s.id == one).unwrap();
        assert_eq!(
            (status.state, status.width, status.height),
            (JobState::Done, 32, 16)
        );
        assert_eq!(status.buckets_done, buckets);
        // Within the budget, the film stays whole.
        assert!(!st.jobs[&one].film_released());
        assert_eq!(film_of(&st, None, one).samples(), 32 * 16 * 4);
        // A block that still arrives for it is acknowledged and dropped.
        let block = FakeRenderer::default()
            .build(&st.jobs[&one].description, &assets)
            .unwrap()
            .render(&Bucket {
                rect: Rect::full(32, 16),
                samples: SampleRange::all(4),
            });
        let resent = W::BlockDone {
            lease: late,
            epoch: 1,
            job: one,
            block,
            render_ns: 1,
        };
        assert_eq!(
            st.on_worker_message(w, resent),
            super::super::Reply::Continue
        );
        assert_eq!(
            film_of(&st, None, one).samples(),
            32 * 16 * 4,
            "a late block merged"
        );

        // Room for one film: the second job's finish releases the first's.
        st.set_finished_films_bytes(film_bytes);
        assert!(!st.jobs[&one].film_released());
        let two = st.submit(sub, assets);
        st.on_worker_message(w, W::Request { count: 4 });
        render_all(&mut st, two, w, &mut rx);
        st.images_written(two, Ok(written(&st, None, two)));
        assert!(st.jobs[&one].film_released() && st.film_snapshot(one).is_none());
        assert!(!st.jobs[&two].film_released());
        assert_eq!(film_of(&st, None, two).samples(), 32 * 16 * 4);
        // What status and report say of the released one is unchanged but the time map.
        let status = st.status().jobs.into_iter().find(|s| s.id == one).unwrap();
        assert_eq!(
            (status.width, status.height, status.buckets_done),
            (32, 16, buckets)
        );
        let (report, snap) = st.report(one).unwrap();
        assert!(snap.is_none() && report.blocks.len() == buckets as usize);
        let snap = st.report(two).unwrap().1.unwrap();
        let times = crate::output::time_map(snap, Path::new("/no/data/dir"), two).unwrap();
        assert_eq!(times.len(), 32 * 16);
        // No budget: every finished film goes.
        st.set_finished_films_bytes(0);
        assert!(st.jobs[&two].film_released());
        assert!(st.sched.job(two).is_none() && st.leases.is_empty());
    }

    #[test]
    fn a_done_job_reads_as_done_after_a_restart_with_its_buckets_and_estimate() {
        let (sub, assets) = submission();
        done_job_after_a_restart(sub.clone(), assets.clone());
        // An adaptive one's samples are not its pixels × its spp cap.
        let mut sub = sub;
        crate::submission::make_adaptive(&mut sub, 0.3, Some(256));
        done_job_after_a_restart(sub, assets);
    }

    fn done_job_after_a_restart(sub: rayfarm_protocol::Submission, assets: AssetStore) {
        let dir = tempfile::tempdir().unwrap();
        let mut st = State::open(HB, "fcfs", dir.path(), Durability::default()).unwrap();
        let job = st.submit(sub, assets);
        let (w, mut rx) = worker(&mut st, 4);
        render_all(&mut st, job, w, &mut rx);
        // What the server does once the last bucket merged.
        st.flush();
        let j = &st.jobs[&job];
        let buckets = st.bucket_count(job).unwrap();
        let attrs = crate::output::attributes(job, j, buckets, &st.counters(job).unwrap().0);
        let (exr, png) = crate::output::paths(dir.path(), job);
        let snap = j.film.snapshot();
        let mut rows = crate::output::SnapshotRows::new(snap, dir.path(), job);
        let w = crate::output::write(&exr, &png, &mut rows, attrs, j.estimated_error, false);
        st.images_written(job, Ok(w.unwrap()));
        st.flush();
        let before = st.status().jobs.into_iter().find(|s| s.id == job).unwrap();
        assert!(before.progress == 1.0 && before.buckets_done == before.buckets);
        let nominal = before.width as u64 * before.height as u64 * before.spp as u64;
        assert_eq!(
            before.samples_total < nominal,
            before.adaptive.is_some(),
            "{before:?}"
        );
        drop((st, rx));

        let st = State::open(HB, "fcfs", dir.path(), Durability::default()).unwrap();
        let after = st.status().jobs.into_iter().find(|s| s.id == job).unwrap();
        assert_eq!(after.state, JobState::Done);
        assert_eq!(after.progress, 1.0, "{after:?}");
        assert_eq!(
            (after.buckets, after.buckets_done),
            (before.buckets, before.buckets)
        );
        assert_eq!(after.samples_done, before.samples_total);
        assert_eq!(after.estimated_error, before.estimated_error);
        assert!(after.estimated_error.is_some());
        // Its time and speed, to the microsecond the header keeps.
        let running = |s: &JobStatus| s.samples_done as f64 / s.samples_per_sec;
        assert!(before.elapsed_s > 0.0 && before.samples_per_sec > 0.0);
        assert!(
            (after.elapsed_s - before.elapsed_s).abs() < 1e-6,
            "{after:?}"
        );
        assert!(
            (running(&after) - running(&before)).abs() < 1e-6,
            "{after:?}"
        );
        assert!(
            st.jobs[&job].film_released(),
            "a restarted master holds no finished film"
        );
    }
}
