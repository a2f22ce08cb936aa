//! Case 6: a full disk lost a job and reused its id. With its data dir full, the master
//! logged journal errors and still answered `Submitted`; on SIGTERM it said its data dir
//! held everything journalled; after a restart the job was gone and its id given to the
//! next submission. Now the first write error puts the master in a refusing state that
//! status shows, `Submitted` is only ever said of a job on disk, shutdown says what is
//! not on disk, and a restarted master resumes what is.
//!
//! The full disk is a file size limit on the master process (`RLIMIT_FSIZE`, its signal
//! ignored): every write past it fails, as every write to a full disk does.

use std::os::unix::process::CommandExt as _;
use std::sync::Arc;

use rayfarm_protocol::{ClientToMaster, JobState, MasterToClient};
use rayfarm_tests::farm::{MasterProcess, status, wait_status};
use rayfarm_tests::{TestWorker, client, quad_submission};

const MASTER: &str = env!("CARGO_BIN_EXE_test-master");

/// Bytes any one file of the limited master may hold: its keys, a job's bundle and the
/// first of its tiles fit, the rest of its tiles do not.
const FILE_LIMIT: u64 = 256 << 10;

fn limited(c: &mut std::process::Command) {
    // SAFETY: between fork and exec only async-signal-safe calls: signal, setrlimit.
    unsafe {
        c.pre_exec(|| {
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            let lim = libc::rlimit {
                rlim_cur: FILE_LIMIT as libc::rlim_t,
                rlim_max: FILE_LIMIT as libc::rlim_t,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_master_that_cannot_write_refuses_jobs_says_so_and_never_reuses_an_id() {
    let dir = tempfile::tempdir().unwrap();
    let cache = tempfile::tempdir().unwrap();
    let mut m = MasterProcess::spawn_with(MASTER, dir.path(), "127.0.0.1:0", 200, limited);
    let mut c = client(&m.addr).await;
    let mut told = Vec::new();
    let reply = c
        .request(ClientToMaster::Submit(Box::new(quad_submission(
            64, 64, 4, 16,
        ))))
        .await
        .unwrap();
    let MasterToClient::Submitted { job } = reply else {
        panic!("the first job was refused: {reply:?}");
    };
    told.push(job);
    // Its tiles outgrow the limit as they are rendered.
    let fake = Arc::new(rayfarm_worker::FakeRenderer::default());
    let w = TestWorker::start(&m.addr, "w", 1, fake, cache.path());
    let deadline = std::time::Instant::now() + rayfarm_tests::JOB_TIMEOUT;
    let why = loop {
        let s = status(&m.addr).await.expect("status");
        if let Some(why) = s.refusing {
            break why;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the master never said it cannot write: {s:?}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    };
    assert!(
        why.contains("data dir") && why.contains("File too large"),
        "{why}"
    );
    // Nothing more is taken, and the refusal says why.
    let reply = c
        .request(ClientToMaster::Submit(Box::new(quad_submission(
            16, 16, 1, 1,
        ))))
        .await
        .unwrap();
    match reply {
        MasterToClient::Error { message } => {
            assert!(message.contains("accepts no job"), "{message}")
        }
        MasterToClient::Submitted { job } => {
            told.push(job);
            panic!("job {job} was said to be submitted by a master that cannot write");
        }
        other => panic!("{other:?}"),
    }
    w.drain().await.unwrap();
    assert!(m.terminate().success());
    let log = m.log().join("\n");
    assert!(log.contains("the data dir lacks"), "{log}");
    assert!(
        !log.contains("holds everything journalled"),
        "the master claimed its data dir holds everything:\n{log}"
    );

    // Space again: every job a client was told of is there and finishes; the next id is
    // new.
    let m = MasterProcess::spawn(MASTER, dir.path(), "127.0.0.1:0", 200);
    let s = status(&m.addr).await.expect("status");
    assert!(s.refusing.is_none(), "{s:?}");
    for job in &told {
        assert!(
            s.jobs.iter().any(|j| j.id == *job),
            "job {job} was lost: {s:?}"
        );
    }
    let fake = Arc::new(rayfarm_worker::FakeRenderer::default());
    let w = TestWorker::start(&m.addr, "w", 1, fake, cache.path());
    let done = wait_status(&m.addr, told[0], "finished", |j| j.state.is_final()).await;
    assert_eq!(
        (done.state, done.samples_done),
        (JobState::Done, 64 * 64 * 4),
        "{done:?}"
    );
    let next = rayfarm_tests::submit(&m.addr, quad_submission(16, 16, 1, 1)).await;
    assert!(!told.contains(&next), "id {next} was given out twice");
    w.drain().await.unwrap();
}
