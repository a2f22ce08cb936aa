//! Case 1: a huge film at submit. `Film "rgb"` 8192×8192 took the master from 13 MB to
//! 18.9 GB before anything rendered (two whole films allocated per job, queued ones
//! too). Now a film's tiles are allocated as blocks reach them, a job's worst case is
//! budgeted (`job_memory_mib`): larger than the budget is refused at submit with the
//! figure, and jobs that do not fit beside those started wait.

use std::sync::Arc;
use std::time::Duration;

use rayfarm_protocol::{ClientToMaster, JobState, MasterToClient};
use rayfarm_tests::farm::{MasterProcess, memory_of};
use rayfarm_tests::{TestMaster, TestWorker, client, quad_submission, submit};

const MASTER: &str = env!("CARGO_BIN_EXE_test-master");

/// Submits `sub`, returning the master's answer.
async fn answer(addr: &str, sub: rayfarm_protocol::Submission) -> MasterToClient {
    client(addr)
        .await
        .request(ClientToMaster::Submit(Box::new(sub)))
        .await
        .expect("the master answers")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_8k_square_jobs_queued_cost_the_master_no_film() {
    let dir = tempfile::tempdir().unwrap();
    // A budget for both whatever the machine (this asserts what is allocated, not what
    // is budgeted).
    let m = MasterProcess::spawn_with(MASTER, dir.path(), "127.0.0.1:0", 200, |c| {
        c.args(["--job-memory-mib", "65536"]);
    });
    let before = memory_of(m.pid()).0;
    // No worker: both wait, started or not, with nothing merged.
    let a = submit(&m.addr, quad_submission(8192, 8192, 1, 0)).await;
    let b = submit(&m.addr, quad_submission(8192, 8192, 1, 0)).await;
    assert_ne!(a, b);
    let after = memory_of(m.pid()).0;
    // A whole film of this size is 9.7 GB; the old master held two per job.
    assert!(
        after < before + (128 << 20),
        "the master grew from {} MiB to {} MiB with two 8192² jobs queued",
        before >> 20,
        after >> 20
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_larger_than_the_memory_budget_is_refused_at_submit_with_the_figure() {
    let dir = tempfile::tempdir().unwrap();
    let m = MasterProcess::spawn_with(MASTER, dir.path(), "127.0.0.1:0", 200, |c| {
        c.args(["--job-memory-mib", "1024"]);
    });
    // 4096² at 144 bytes a pixel: 2.3 GiB of film.
    let reply = answer(&m.addr, quad_submission(4096, 4096, 1, 0)).await;
    let MasterToClient::Error { message } = reply else {
        panic!("a 2.3 GiB film under a 1 GiB budget was queued: {reply:?}");
    };
    assert!(
        message.contains("2304 MiB")
            && message.contains("1024 MiB")
            && message.contains("job_memory_mib"),
        "{message}"
    );
    // A job that fits is taken.
    let reply = answer(&m.addr, quad_submission(64, 64, 1, 0)).await;
    assert!(
        matches!(reply, MasterToClient::Submitted { .. }),
        "{reply:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_that_does_not_fit_beside_a_running_one_waits_for_it_then_renders() {
    // One 64×64 film (590 KB) fits, two do not.
    let m = TestMaster::start_with(Duration::from_millis(200), |c| {
        c.job_memory_bytes = 1 << 20;
    })
    .await;
    let cache = tempfile::tempdir().unwrap();
    let slow = Arc::new(rayfarm_worker::FakeRenderer {
        ns_per_sample: 20_000,
    });
    let first = submit(&m.addr, quad_submission(64, 64, 4, 16)).await;
    let second = submit(&m.addr, quad_submission(64, 64, 4, 16)).await;
    let w = TestWorker::start(&m.addr, "w", 1, slow, cache.path());
    m.wait_job(first, "started", |j| j.buckets_done >= 2).await;
    let waiting = m.job(second);
    assert_eq!(
        (waiting.state, waiting.samples_done),
        (JobState::Queued, 0),
        "the second job started beside the first: {waiting:?}"
    );
    m.wait_done(first).await;
    let done = m.wait_done(second).await;
    assert_eq!(done.samples_done, 64 * 64 * 4);
    m.assert_exactly_once(second);
    w.drain().await.unwrap();
    m.stop().await;
}
