//! Good manners on loopback: a worker that will not fit a job's scene declines it and
//! the job finishes elsewhere (or fails, with the reasons, when nobody can take it); a
//! worker whose desktop user gets busy hands every lease back at once, long before
//! they would expire, and takes work again when the user is done.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rayfarm_protocol::JobState;
use rayfarm_tests::{Gate, JOB_TIMEOUT, TestMaster, TestWorker, quad_submission, submit};
use rayfarm_worker::activity::Activity;
use rayfarm_worker::manners::MannersConfig;
use rayfarm_worker::{FakeRenderer, Worker};
use tokio::sync::oneshot;

const SLOW: FakeRenderer = FakeRenderer {
    ns_per_sample: 20_000,
};

/// A worker that believes it has one byte to spare.
fn tiny(cfg: &mut rayfarm_worker::Config) {
    cfg.live.max_memory = Some(1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_declined_for_memory_finishes_on_the_other_worker() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let small = TestWorker::start_with(
        &m.addr,
        "small",
        2,
        Arc::new(SLOW),
        &cache.path().join("s"),
        tiny,
    );
    let big = TestWorker::start(&m.addr, "big", 2, Arc::new(SLOW), &cache.path().join("b"));
    m.wait_job_nodes(2).await;
    let job = submit(&m.addr, quad_submission(64, 64, 4, 32)).await;
    let done = m.wait_done(job).await;
    assert_eq!(done.state, JobState::Done, "{done:?}");
    // What the small worker got before its scene's size was known (threads + 1 at
    // most) came back once; the master sent it no more of the job after that.
    assert!(done.reassigned <= 3, "{done:?}");
    assert_eq!(small.stats.blocks_sent.load(Ordering::Relaxed), 0);
    assert!(big.stats.blocks_sent.load(Ordering::Relaxed) >= done.buckets_done as u64);
    m.assert_exactly_once(job);
    let nodes = m.master.status().nodes;
    let small_node = nodes.iter().find(|n| n.name == "small").unwrap();
    assert_eq!(
        (small_node.buckets_done, small_node.leases),
        (0, 0),
        "{nodes:?}"
    );
    small.drain().await.unwrap();
    big.drain().await.unwrap();
    m.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_every_worker_declines_fails_with_their_reasons() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let a = TestWorker::start_with(
        &m.addr,
        "a",
        1,
        Arc::new(SLOW),
        &cache.path().join("a"),
        tiny,
    );
    let b = TestWorker::start_with(
        &m.addr,
        "b",
        1,
        Arc::new(SLOW),
        &cache.path().join("b"),
        tiny,
    );
    m.wait_job_nodes(2).await;
    let job = submit(&m.addr, quad_submission(32, 32, 4, 8)).await;
    let j = m.wait_job(job, "failed", |j| j.state.is_final()).await;
    assert_eq!(j.state, JobState::Failed, "{j:?}");
    let error = j.error.unwrap();
    assert!(
        error.contains("a: ") && error.contains("b: ") && error.contains("limit of 0 MiB"),
        "{error}"
    );
    a.drain().await.unwrap();
    b.drain().await.unwrap();
    m.stop().await;
}

/// A desktop whose user is busy while `busy` is set.
struct FakeDesk {
    busy: Arc<AtomicBool>,
    start: Instant,
}

impl Activity for FakeDesk {
    fn other_load(&mut self) -> f32 {
        if self.busy.load(Ordering::SeqCst) {
            0.9
        } else {
            0.0
        }
    }
    fn week_minute(&self) -> u32 {
        0
    }
    fn now(&self) -> Duration {
        self.start.elapsed()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_whose_user_gets_busy_hands_back_every_lease_at_once_and_resumes_later() {
    // Two-second heartbeats: leases would live six seconds on their own.
    let m = TestMaster::start(Duration::from_secs(2)).await;
    let cache = tempfile::tempdir().unwrap();
    let job = submit(&m.addr, quad_submission(64, 64, 4, 64)).await;
    let busy = Arc::new(AtomicBool::new(false));
    let mut cfg = rayfarm_worker::Config::new(&m.addr, cache.path().join("desk"));
    cfg.threads = 1;
    cfg.name = "desk".into();
    cfg.backoff_min = Duration::from_millis(20);
    cfg.key = Some(rayfarm_tests::key(&m.addr, rayfarm_protocol::Role::Worker));
    cfg.tls_pin = rayfarm_tests::pin(&m.addr);
    cfg.manners_interval = Duration::from_millis(10);
    cfg.live.manners = MannersConfig {
        busy_threshold: Some(0.5),
        busy_for: Duration::from_millis(30),
        quiet_for: Duration::from_millis(30),
        ..MannersConfig::default()
    };
    let gate = Gate::default();
    let desk = Worker::new(cfg, Arc::new(gate.clone())).with_activity(Box::new(FakeDesk {
        busy: busy.clone(),
        start: Instant::now(),
    }));
    let desk_stats = desk.stats();
    let (stop, stopped) = oneshot::channel::<()>();
    let desk = tokio::spawn(desk.run(async {
        let _ = stopped.await;
    }));
    // One thread: one bucket held on the (gated) render thread, one queued.
    let leases = || {
        m.master
            .status()
            .nodes
            .iter()
            .find(|n| n.name == "desk")
            .map_or(0, |n| n.leases)
    };
    m.wait_job(job, "assigned twice to the desk", |_| leases() == 2)
        .await;
    busy.store(true, Ordering::SeqCst);
    let asked = Instant::now();
    m.wait_job(job, "handed back", |_| leases() == 0).await;
    let took = asked.elapsed();
    assert!(
        took < Duration::from_secs(2),
        "the leases came back after {took:?}: they were left to expire"
    );
    let j = m.job(job);
    assert_eq!((j.reassigned, j.buckets_done), (2, 0), "{j:?}");
    // The running bucket was abandoned: nothing comes from it once the gate opens, and
    // the paused worker asks for nothing.
    gate.open();
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(leases(), 0);
    assert_eq!(desk_stats.blocks_sent.load(Ordering::Relaxed), 0);
    // Another worker finishes the job meanwhile.
    let other = TestWorker::start(&m.addr, "other", 1, Arc::new(SLOW), &cache.path().join("o"));
    m.wait_job(job, "under way elsewhere", |j| j.buckets_done >= 4)
        .await;
    assert_eq!(desk_stats.blocks_sent.load(Ordering::Relaxed), 0);
    // The user is done: the desk renders again.
    busy.store(false, Ordering::SeqCst);
    let start = Instant::now();
    while desk_stats.blocks_sent.load(Ordering::Relaxed) == 0 {
        assert!(
            start.elapsed() < JOB_TIMEOUT,
            "the desk never resumed: {:?}",
            m.job(job)
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    m.wait_done(job).await;
    m.assert_exactly_once(job);
    let _ = stop.send(());
    desk.await.unwrap().unwrap();
    other.drain().await.unwrap();
    m.stop().await;
}
