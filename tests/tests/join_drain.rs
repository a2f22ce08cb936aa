//! Workers that come and go mid-job: a late joiner gets buckets, a draining worker
//! hands its queued buckets back, and every bucket is still merged exactly once.
//! Plumbing only: the fake renderer, slowed so the job outlasts the choreography.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use rayfarm_tests::{Gate, TestMaster, TestWorker, quad_submission, submit};
use rayfarm_worker::FakeRenderer;

const SLOW: FakeRenderer = FakeRenderer {
    ns_per_sample: 20_000,
};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_joining_mid_job_receives_buckets() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    // 64 buckets of 8×8 px × 4 spp: ≈ 5 ms each.
    let job = submit(&m.addr, quad_submission(64, 64, 4, 64)).await;
    let a = TestWorker::start(&m.addr, "a", 1, Arc::new(SLOW), &cache.path().join("a"));
    m.wait_job(job, "started", |j| j.buckets_done >= 4).await;
    let b = TestWorker::start(&m.addr, "b", 1, Arc::new(SLOW), &cache.path().join("b"));
    m.wait_done(job).await;
    assert!(
        b.stats.blocks_sent.load(Ordering::Relaxed) > 0,
        "the late joiner rendered nothing"
    );
    let nodes = m.master.status().nodes;
    assert!(nodes.iter().all(|n| n.buckets_done > 0), "{nodes:?}");
    m.assert_exactly_once(job);
    a.drain().await.unwrap();
    b.drain().await.unwrap();
    m.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_draining_worker_hands_back_its_buckets_and_exits_cleanly() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let job = submit(&m.addr, quad_submission(64, 64, 4, 64)).await;
    // One thread → two buckets in flight: one held on the render thread, one queued.
    let gate = Gate::default();
    let leaver = TestWorker::start(
        &m.addr,
        "leaver",
        1,
        Arc::new(gate.clone()),
        &cache.path().join("l"),
    );
    // Both leased, and one on the render thread: a loaded host may not have started
    // the first when the master counts two leases, and a drain hands back both.
    m.wait_job(job, "assigned twice, one rendering", |_| {
        gate.held() == 1
            && m.master
                .status()
                .nodes
                .first()
                .is_some_and(|n| n.leases == 2)
    })
    .await;
    let drained = tokio::spawn(leaver.drain());
    // The queued bucket comes back while the held one is still rendering.
    m.wait_job(job, "got a bucket back", |j| j.reassigned == 1)
        .await;
    gate.open();
    drained.await.unwrap().expect("drain exits Ok");
    m.wait_job(job, "saw the goodbye", |_| {
        m.master.status().nodes[0].state == rayfarm_protocol::NodeState::Offline
    })
    .await;
    // Blocks come before the goodbye on the one connection: the held bucket was merged.
    let j = m.job(job);
    assert_eq!((j.buckets_done, j.reassigned), (1, 1), "{j:?}");
    assert_eq!(m.master.status().nodes[0].leases, 0);
    let stayer = TestWorker::start(
        &m.addr,
        "stayer",
        1,
        Arc::new(SLOW),
        &cache.path().join("s"),
    );
    m.wait_done(job).await;
    m.assert_exactly_once(job);
    stayer.drain().await.unwrap();
    m.stop().await;
}
