//! Recovery's tests: restarts, crashes between checkpoints and compactions, torn files.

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
        let mut t =
            rayfarm_core::TileFilm::new(std::sync::Arc::new(rayfarm_core::TileGrid::regular(w, h)));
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
        crate::submission::load(Path::new(path), None, Some((64, 32)), Split::Auto, 0, 0).unwrap();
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
    let w = crate::output::write(
        &exr,
        &png,
        &mut rows,
        (attrs, None),
        j.estimated_error,
        false,
    );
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
