//! The master as a process, killed with SIGKILL in the middle of a job and restarted on
//! the same data dir and port: the job finishes with the image an undisturbed render
//! gives, bit for bit, and its recovery counters show that only the buckets in flight
//! at the kill were rendered again. Also with a worker process killed at the same
//! moment, and with a worker that finishes its blocks while the master is down.

use std::sync::Arc;
use std::time::Duration;

use rayfarm_core::{Bucket, Film, Rect, SampleRange};
use rayfarm_protocol::{JobState, JobStatus, Recovery, Split, Submission};
use rayfarm_tests::farm::{
    MasterProcess, WorkerProcess, assert_exr_is_film, fetch_exr, wait_status,
};
use rayfarm_tests::{Gate, TestWorker, cornell, local_film, quad_submission, submit};
use rayfarm_worker::{CoreRenderer, Renderer};

const MASTER: &str = env!("CARGO_BIN_EXE_test-master");
const WORKER: &str = env!("CARGO_BIN_EXE_test-worker");
const HEARTBEAT_MS: u64 = 200;

/// The most samples one bucket of `sub` can hold (an upper bound on one lease's work).
fn largest_bucket(status: &JobStatus) -> u64 {
    status.samples_total.div_ceil(status.buckets.max(1) as u64) * 2
}

/// Checks a finished job's account: every sample merged once, the restart counted,
/// and no more re-rendered than was in flight (`leases` at most).
fn check_recovery(done: &JobStatus, before: u32, leases: u32) -> Recovery {
    assert_eq!(done.state, JobState::Done, "{done:?}");
    assert_eq!(done.samples_done, done.samples_total, "{done:?}");
    let r = done.recovery.expect("the restart is accounted for");
    println!("recovery: {r:?}");
    assert_eq!(r.restarts, 1);
    assert!(
        r.blocks_recovered >= before,
        "{} blocks were merged before the kill, {} recovered",
        before,
        r.blocks_recovered
    );
    assert!(r.in_flight <= 2 * leases, "{r:?}");
    assert!(
        r.samples_in_flight <= leases as u64 * largest_bucket(done),
        "{r:?}"
    );
    assert!(r.samples_rerendered <= r.samples_in_flight, "{r:?}");
    assert!(r.samples_recovered + r.samples_in_flight <= done.samples_total);
    r
}

/// Two workers, one thread each, slowed so that a job outlasts a kill.
fn slow_workers(addr: &str, dir: &std::path::Path) -> Vec<TestWorker> {
    (0..2)
        .map(|i| {
            TestWorker::start_with(
                addr,
                &format!("w{i}"),
                1,
                Arc::new(CoreRenderer),
                &dir.join(format!("cache{i}")),
                |c| c.cpu_limit = 30,
            )
        })
        .collect()
}

/// Waits for `job` to be done on the master at `addr`, checks that its image is
/// `local`, and drains the workers.
async fn finish(
    addr: &str,
    job: rayfarm_protocol::JobId,
    dir: &std::path::Path,
    local: &Film,
    workers: Vec<TestWorker>,
) {
    let done = wait_status(addr, job, "finished", |j| j.state.is_final()).await;
    assert_eq!(done.state, JobState::Done, "{done:?}");
    let exr = fetch_exr(addr, job, dir).await;
    assert_exr_is_film(&exr, local);
    for w in workers {
        w.drain().await.unwrap();
    }
}

/// Kills the master once `before` buckets are merged; returns how many were merged at
/// the last look, and the master restarted on the same dir and port.
async fn kill_and_restart(
    m: &mut MasterProcess,
    dir: &std::path::Path,
    job: rayfarm_protocol::JobId,
    before: u32,
    also: impl FnOnce(),
) -> (u32, MasterProcess) {
    let seen = wait_status(&m.addr, job, "got going", |j| j.buckets_done >= before).await;
    assert!(
        seen.buckets_done < seen.buckets,
        "the job finished before the kill: {seen:?}"
    );
    m.kill9();
    also();
    println!(
        "killed the master at {}/{} buckets",
        seen.buckets_done, seen.buckets
    );
    let addr = m.addr.clone();
    (
        seen.buckets_done,
        MasterProcess::spawn(MASTER, dir, &addr, HEARTBEAT_MS),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_master_killed_mid_job_resumes_it_and_the_image_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut m = MasterProcess::spawn(MASTER, &data, "127.0.0.1:0", HEARTBEAT_MS);
    let sub = cornell(16, (64, 64), Split::Pixels, 64);
    let local = local_film(&sub);
    let job = submit(&m.addr, sub).await;
    let workers = slow_workers(&m.addr, dir.path());
    let (before, m2) = kill_and_restart(&mut m, &data, job, 16, || {}).await;
    let done = wait_status(&m2.addr, job, "finished", |j| j.state.is_final()).await;
    // Two workers × (1 thread + 1 prefetch) leases at most.
    check_recovery(&done, before, 4);
    let exr = fetch_exr(&m2.addr, job, dir.path()).await;
    assert_exr_is_film(&exr, &local);
    for w in workers {
        w.drain().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_master_and_a_worker_killed_together_lose_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut m = MasterProcess::spawn(MASTER, &data, "127.0.0.1:0", HEARTBEAT_MS);
    let sub = cornell(16, (64, 64), Split::Pixels, 64);
    let local = local_film(&sub);
    let job = submit(&m.addr, sub).await;
    let mut victim = WorkerProcess::spawn(WORKER, &m.addr, "victim", &dir.path().join("v"), 30);
    let survivor = TestWorker::start_with(
        &m.addr,
        "survivor",
        1,
        Arc::new(CoreRenderer),
        &dir.path().join("s"),
        |c| c.cpu_limit = 30,
    );
    let (before, m2) = kill_and_restart(&mut m, &data, job, 16, || victim.kill9()).await;
    let done = wait_status(&m2.addr, job, "finished", |j| j.state.is_final()).await;
    check_recovery(&done, before, 4);
    let exr = fetch_exr(&m2.addr, job, dir.path()).await;
    assert_exr_is_film(&exr, &local);
    survivor.drain().await.unwrap();
}

/// Submits the adaptive 48×48 job `sub`, kills the master once a block of the job's
/// second pass is on disk, restarts it, checks that the job resumed that pass (and
/// `check`s its status then), and that it ends with the local adaptive render's image.
async fn kill_in_the_second_pass(sub: Submission, check: impl FnOnce(&JobStatus)) {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut m = MasterProcess::spawn(MASTER, &data, "127.0.0.1:0", HEARTBEAT_MS);
    let (local, _) = rayfarm_tests::local_adaptive(&sub);
    let job = submit(&m.addr, sub).await;
    let workers = slow_workers(&m.addr, dir.path());
    // The first pass is 48 × 48 pixels at 16 spp, and status counts what is on disk (its
    // plan, though, is the one in memory, which may be a pass ahead of the journal).
    let first_pass = 48 * 48 * 16;
    let seen = wait_status(&m.addr, job, "in its second pass", |j| {
        j.samples_done > first_pass
    })
    .await;
    assert!(!seen.state.is_final(), "finished before the kill: {seen:?}");
    m.kill9();
    let m2 = MasterProcess::spawn(MASTER, &data, &m.addr, HEARTBEAT_MS);
    let resumed = wait_status(&m2.addr, job, "back", |j| j.recovery.is_some()).await;
    let r = resumed.recovery.unwrap();
    assert!(
        resumed.adaptive.is_some_and(|a| a.pass >= 2) && r.samples_recovered > first_pass,
        "restarted instead of resumed: {resumed:?}"
    );
    check(&resumed);
    finish(&m2.addr, job, dir.path(), &local, workers).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_adaptive_job_killed_mid_pass_resumes_its_pass_and_gives_the_local_image() {
    let mut sub = cornell(16, (48, 48), Split::Auto, 0);
    rayfarm_master::submission::make_adaptive(&mut sub, 0.15, Some(64));
    kill_in_the_second_pass(sub, |_| {}).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_photon_job_killed_mid_pass_shoots_that_pass_again_and_gives_the_local_image() {
    use rayfarm_core::description::{IntegratorKind, PhotonDesc};
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut m = MasterProcess::spawn(MASTER, &data, "127.0.0.1:0", HEARTBEAT_MS);
    // Eight passes; each three photon buckets, then four 32-pixel gather tiles.
    let mut sub = cornell(8, (64, 48), Split::Pixels, 8);
    sub.description.integrator.kind = IntegratorKind::Sppm(PhotonDesc {
        radius: 30.0,
        photons_per_pass: Some(20_000),
    });
    let local = local_film(&sub);
    let job = submit(&m.addr, sub).await;
    let workers = slow_workers(&m.addr, dir.path());
    // Into the third pass, then killed.
    let (before, m2) = kill_and_restart(&mut m, &data, job, 15, || {}).await;
    let resumed = wait_status(&m2.addr, job, "back", |j| j.recovery.is_some()).await;
    let r = resumed.recovery.unwrap();
    assert!(
        r.blocks_recovered >= 8,
        "its gathered passes were not kept ({before} buckets before the kill): {r:?}"
    );
    finish(&m2.addr, job, dir.path(), &local, workers).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_adaptive_photon_job_killed_mid_pass_shoots_what_its_pass_has_left_and_gives_the_local_image()
 {
    use rayfarm_core::description::{IntegratorKind, PhotonDesc};
    let mut sub = cornell(1, (48, 48), Split::Auto, 0);
    sub.description.integrator.kind = IntegratorKind::Sppm(PhotonDesc {
        radius: 30.0,
        photons_per_pass: Some(4096),
    });
    rayfarm_master::submission::make_adaptive(&mut sub, 0.15, Some(64));
    // Its first adaptive pass is 16 photon passes, each gathered by the whole image: the
    // restarted master shoots only those its second pass has left.
    kill_in_the_second_pass(sub, |resumed| {
        let p = resumed.photons.expect("a photon job reports its passes");
        assert!(
            p.pass >= 16,
            "its gathered photon passes were shot again: {p:?}"
        );
    })
    .await;
}

/// The fake renderer's image of `sub`, rendered in one piece.
fn fake_film(sub: &Submission) -> Film {
    let d = &sub.description;
    let (w, h) = (d.film.width, d.film.height);
    let mut assets = rayfarm_core::AssetStore::default();
    for (id, bytes) in &sub.assets {
        assets.insert_verified(*id, bytes.clone()).unwrap();
    }
    let scene = rayfarm_worker::FakeRenderer::default()
        .build(d, &assets)
        .unwrap();
    let mut film = Film::new(w, h);
    film.merge(&scene.render(&Bucket {
        rect: Rect::full(w, h),
        samples: SampleRange::all(d.sampler.samples_per_pixel),
    }))
    .unwrap();
    film
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn blocks_finished_while_the_master_is_down_are_delivered_to_the_restarted_one() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut m = MasterProcess::spawn(MASTER, &data, "127.0.0.1:0", HEARTBEAT_MS);
    let sub = quad_submission(64, 64, 4, 16);
    let want = fake_film(&sub);
    let job = submit(&m.addr, sub).await;
    // One thread → two leases, both held at the gate.
    let gate = Gate::default();
    let w = TestWorker::start(
        &m.addr,
        "holder",
        1,
        Arc::new(gate.clone()),
        &dir.path().join("h"),
    );
    wait_status(&m.addr, job, "leased twice", |j| {
        j.state == JobState::Running
    })
    .await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    m.kill9();
    // Once the worker has seen its connection go, it renders on with no master to
    // deliver to…
    tokio::time::sleep(Duration::from_millis(300)).await;
    gate.open();
    let start = std::time::Instant::now();
    while w
        .stats
        .blocks_offline
        .load(std::sync::atomic::Ordering::Relaxed)
        < 2
    {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no block finished offline"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    // …and hands both to the restarted master, which merges them instead of rendering
    // them again.
    let m2 = MasterProcess::spawn(MASTER, &data, &m.addr, HEARTBEAT_MS);
    let done = wait_status(&m2.addr, job, "finished", |j| j.state.is_final()).await;
    let r = check_recovery(&done, 0, 2);
    assert_eq!(r.in_flight, 2, "{r:?}");
    assert_eq!(r.blocks_adopted, 2, "{r:?}");
    assert_eq!(r.samples_rerendered, 0, "{r:?}");
    assert!(
        w.stats
            .blocks_resent
            .load(std::sync::atomic::Ordering::Relaxed)
            >= 2
    );
    let exr = fetch_exr(&m2.addr, job, dir.path()).await;
    assert_exr_is_film(&exr, &want);
    w.drain().await.unwrap();
}
