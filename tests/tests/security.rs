//! Secure by default, on loopback: TLS to the certificate the key files pin, without the
//! role's key nothing is served, a worker key cannot act as a client, a worker's block
//! for another lease is dropped, and oversized, truncated or random frames close one
//! connection only, before TLS, before and after the handshake, while the honest workers
//! and clients carry on.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use futures::{SinkExt, StreamExt};
use rayfarm_core::PixelBlock;
use rayfarm_master::client::{Client, ClientError};
use rayfarm_protocol::handshake::{self, HANDSHAKE_MAX_FRAME};
use rayfarm_protocol::tls::BoxStream;
use rayfarm_protocol::{
    ClientToMaster, FrameCodec, Hello, HelloReply, Key, LeaseId, MasterToClient, MasterToWorker,
    NodeReport, Role, WorkerToMaster,
};
use rayfarm_tests::{
    TestMaster, TestWorker, client, key, pin, quad_submission, submit, try_client,
};
use rayfarm_worker::{FakeRenderer, WorkerError};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio_util::codec::Framed;

/// How long a test waits for the master to close a connection.
const CLOSE_WITHIN: Duration = Duration::from_secs(10);

#[tokio::test]
async fn a_client_without_the_key_is_refused_and_the_master_serves_on() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let wrong = Key::generate().unwrap();
    let err = Client::connect_with(&m.addr, &wrong, pin(&m.addr))
        .await
        .unwrap_err();
    let ClientError::Refused(msg) = err else {
        panic!("wrong error {err:?}");
    };
    assert_eq!(msg, "the master refused: bad key for role client");
    // A peer that says hello and then no proof at all is closed too.
    let s = rayfarm_tests::connect(&m.addr).await;
    let mut f = Framed::new(s, FrameCodec::<HelloReply, Hello>::new(HANDSHAKE_MAX_FRAME));
    f.send(Hello::new(Role::Client, "no-key")).await.unwrap();
    let challenge = f.next().await.unwrap().unwrap();
    assert!(
        matches!(challenge, HelloReply::Challenge { .. }),
        "{challenge:?}"
    );
    drop(f);
    // The right key still works, and nothing was queued by the refused ones.
    let mut c = client(&m.addr).await;
    let MasterToClient::Status(r) = c.request(ClientToMaster::Status).await.unwrap() else {
        panic!("no status");
    };
    assert!(r.jobs.is_empty());
    m.stop().await;
}

#[tokio::test]
async fn a_worker_key_cannot_submit_and_a_client_key_cannot_render() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let worker_key = key(&m.addr, Role::Worker);
    let err = Client::connect_with(&m.addr, &worker_key, pin(&m.addr))
        .await
        .unwrap_err();
    assert!(
        matches!(&err, ClientError::Refused(msg) if msg.ends_with("bad key for role client")),
        "{err:?}"
    );
    assert!(m.master.status().jobs.is_empty());

    let cache = tempfile::tempdir().unwrap();
    let w = TestWorker::start_with(
        &m.addr,
        "wrong-key",
        1,
        Arc::new(FakeRenderer::default()),
        cache.path(),
        |cfg| cfg.key = Some(key(&m.addr, Role::Client)),
    );
    // A bad key stops the daemon (retrying cannot fix it), with the master's words.
    let err = w.exit().await.unwrap_err();
    let WorkerError::Refused(msg) = err else {
        panic!("wrong error {err:?}");
    };
    assert_eq!(msg, "the master refused: bad key for role worker");
    assert!(m.master.status().nodes.is_empty(), "the worker registered");
    m.stop().await;
}

#[tokio::test]
async fn a_worker_without_a_key_stops_saying_where_to_find_one() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let w = TestWorker::start_with(
        &m.addr,
        "keyless",
        1,
        Arc::new(FakeRenderer::default()),
        cache.path(),
        |cfg| cfg.key = None,
    );
    let msg = w.exit().await.unwrap_err().to_string();
    assert!(
        msg.contains("--key-file") && msg.contains("worker.key"),
        "{msg}"
    );
    m.stop().await;
}

type RawWorker = Framed<BoxStream, FrameCodec<MasterToWorker, WorkerToMaster>>;

/// A worker speaking the protocol by hand, authenticated with the real worker key.
async fn raw_worker(addr: &str) -> RawWorker {
    rayfarm_tests::raw_worker(addr, "rogue").await
}

/// The next message that is not a job description, a registration or a block's
/// acknowledgement.
async fn next_interesting(w: &mut RawWorker) -> Option<MasterToWorker> {
    loop {
        let m = tokio::time::timeout(CLOSE_WITHIN, w.next())
            .await
            .expect("the master answers in time")?
            .ok()?;
        if !matches!(
            m,
            MasterToWorker::Job { .. }
                | MasterToWorker::Registered { .. }
                | MasterToWorker::BlockAck { .. }
        ) {
            return Some(m);
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_block_for_another_lease_is_dropped_and_its_worker_closed() {
    let m = TestMaster::start(Duration::from_secs(1)).await;
    let job = submit(&m.addr, quad_submission(8, 8, 4, 4)).await;
    let mut rogue = raw_worker(&m.addr).await;
    rogue
        .send(WorkerToMaster::Register(NodeReport {
            name: "rogue".into(),
            threads: 1,
            cores: 1,
            ..NodeReport::default()
        }))
        .await
        .unwrap();
    rogue
        .send(WorkerToMaster::Request { count: 2 })
        .await
        .unwrap();
    let mut leases = Vec::new();
    while leases.len() < 2 {
        match next_interesting(&mut rogue).await {
            Some(MasterToWorker::Assign { lease, bucket, .. }) => leases.push((lease, bucket)),
            other => panic!("expected two assignments, got {other:?}"),
        }
    }
    let filled = |bucket| {
        let mut b = PixelBlock::new(bucket);
        for p in &mut b.pixels {
            for _ in bucket.samples.start..bucket.samples.end {
                p.add_sample([1.0, 1.0, 1.0], 1.0);
            }
        }
        b
    };
    // A lease that does not exist: dropped (and acknowledged, so it is not re-sent).
    rogue
        .send(WorkerToMaster::BlockDone {
            lease: LeaseId(u64::MAX),
            epoch: 1,
            job,
            block: filled(leases[0].1),
            render_ns: 1,
        })
        .await
        .unwrap();
    // The second lease's block, quoted under the first lease: dropped, and a worker
    // that does that is told why and closed.
    rogue
        .send(WorkerToMaster::BlockDone {
            lease: leases[0].0,
            epoch: 1,
            job,
            block: filled(leases[1].1),
            render_ns: 1,
        })
        .await
        .unwrap();
    let told = next_interesting(&mut rogue).await;
    let Some(MasterToWorker::Error { message }) = told else {
        panic!("expected an error, got {told:?}");
    };
    assert!(message.contains("the lease is for"), "{message}");
    assert!(next_interesting(&mut rogue).await.is_none(), "still open");
    assert_eq!(m.master.film(job).unwrap().samples(), 0, "a block merged");
    assert_eq!(m.job(job).buckets_done, 0);

    // Its leases go to an honest worker and the job completes exactly once.
    let cache = tempfile::tempdir().unwrap();
    let honest = TestWorker::start(
        &m.addr,
        "honest",
        1,
        Arc::new(FakeRenderer::default()),
        cache.path(),
    );
    m.wait_done(job).await;
    m.assert_exactly_once(job);
    assert_eq!(m.master.film(job).unwrap().samples(), 8 * 8 * 4);
    honest.drain().await.unwrap();
    m.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_block_no_render_could_make_is_refused_before_the_film() {
    let m = TestMaster::start(Duration::from_secs(1)).await;
    let job = submit(&m.addr, quad_submission(8, 8, 4, 1)).await;
    let mut rogue = raw_worker(&m.addr).await;
    rogue
        .send(WorkerToMaster::Register(NodeReport {
            threads: 1,
            ..NodeReport::default()
        }))
        .await
        .unwrap();
    rogue
        .send(WorkerToMaster::Request { count: 1 })
        .await
        .unwrap();
    let Some(MasterToWorker::Assign { lease, bucket, .. }) = next_interesting(&mut rogue).await
    else {
        panic!("no assignment");
    };
    // Sums that would overflow the film's: the right bucket, impossible contents.
    let mut block = PixelBlock::new(bucket);
    block.pixels[0].rgb = [i128::MAX; 3];
    block.pixels[0].samples = 4;
    rogue
        .send(WorkerToMaster::BlockDone {
            lease,
            epoch: 1,
            job,
            block,
            render_ns: 1,
        })
        .await
        .unwrap();
    let Some(MasterToWorker::Error { message }) = next_interesting(&mut rogue).await else {
        panic!("no error");
    };
    assert!(
        message.contains("sums beyond what 4 finite samples reach"),
        "{message}"
    );
    assert_eq!(m.master.film(job).unwrap().samples(), 0);
    m.stop().await;
}

/// Where junk goes: on plain TCP before TLS, before any handshake, or after a good one
/// as `role`.
#[derive(Clone, Copy, Debug)]
enum Stage {
    BeforeTls,
    BeforeHello,
    After(Role),
}

/// Opens a connection, reaches `stage`, sends `junk` (then ends our side when
/// `half_close`), and asserts the master closes this connection.
async fn junk_closes_the_connection(addr: &str, stage: Stage, junk: &[u8], half_close: bool) {
    let mut s: BoxStream = match stage {
        Stage::BeforeTls => Box::new(TcpStream::connect(addr).await.unwrap()),
        Stage::BeforeHello => rayfarm_tests::connect(addr).await,
        Stage::After(role) => {
            let s = rayfarm_tests::connect(addr).await;
            let hs = handshake::offer(s, role, "junk", &key(addr, role))
                .await
                .expect("the junk sender holds the key");
            let parts = hs.into_parts();
            assert!(parts.read_buf.is_empty());
            parts.io
        }
    };
    s.write_all(junk).await.unwrap();
    if half_close {
        s.shutdown().await.unwrap();
    }
    let mut buf = vec![0u8; 4096];
    let closed = tokio::time::timeout(CLOSE_WITHIN, async {
        loop {
            match s.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(_) => {} // an error message, or a worker's registration answer
            }
        }
    })
    .await;
    assert!(
        closed.is_ok(),
        "{stage:?}: the master kept the connection open"
    );
}

/// Deterministic noise (xorshift64*), so a failure reproduces.
fn noise(len: usize, mut seed: u64) -> Vec<u8> {
    (0..len)
        .map(|_| {
            seed ^= seed >> 12;
            seed ^= seed << 25;
            seed ^= seed >> 27;
            (seed.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 56) as u8
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_truncated_and_random_frames_each_close_one_connection_only() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let (job, a, b) = m.busy_with_two_workers(cache.path()).await;
    // A client that stays connected throughout.
    let mut watcher = client(&m.addr).await;

    let oversized = u32::MAX.to_be_bytes().to_vec();
    let mut truncated = 1000u32.to_be_bytes().to_vec();
    truncated.extend_from_slice(&[0; 10]);
    for stage in [
        Stage::BeforeTls,
        Stage::BeforeHello,
        Stage::After(Role::Worker),
        Stage::After(Role::Client),
    ] {
        junk_closes_the_connection(&m.addr, stage, &oversized, false).await;
        junk_closes_the_connection(&m.addr, stage, &truncated, true).await;
        for seed in 1..=3 {
            let junk = noise(1 << 12, seed);
            junk_closes_the_connection(&m.addr, stage, &junk, true).await;
        }
    }
    // The handshake refuses frames past its small maximum even when well-formed.
    let mut big_hello = ((HANDSHAKE_MAX_FRAME + 1) as u32).to_be_bytes().to_vec();
    big_hello.extend(std::iter::repeat_n(0u8, HANDSHAKE_MAX_FRAME + 1));
    junk_closes_the_connection(&m.addr, Stage::BeforeHello, &big_hello, false).await;

    let MasterToClient::Status(r) = watcher.request(ClientToMaster::Status).await.unwrap() else {
        panic!("the watching client lost its master");
    };
    assert!(r.jobs.iter().any(|j| j.id == job));
    m.wait_done(job).await;
    m.assert_exactly_once(job);
    // The honest workers never lost their connection.
    assert_eq!(a.stats.sessions.load(Ordering::Relaxed), 1);
    assert_eq!(b.stats.sessions.load(Ordering::Relaxed), 1);
    a.drain().await.unwrap();
    b.drain().await.unwrap();
    m.stop().await;
}

#[tokio::test]
async fn connections_over_the_per_address_cap_are_told_busy_and_the_place_comes_back() {
    let m = TestMaster::start_with(Duration::from_millis(200), |c| {
        c.max_connections_per_addr = 3;
    })
    .await;
    let mut held = Vec::new();
    for _ in 0..3 {
        held.push(client(&m.addr).await);
    }
    let err = try_client(&m.addr).await.unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("busy") && msg.contains("too many connections from 127.0.0.1: at most 3"),
        "{msg}"
    );
    drop(held);
    // The master sees the closes and gives the places back.
    let start = std::time::Instant::now();
    loop {
        match try_client(&m.addr).await {
            Ok(_) => break,
            Err(e) => assert!(start.elapsed() < CLOSE_WITHIN, "still refused: {e}"),
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    m.stop().await;
}

#[tokio::test]
async fn the_total_cap_refuses_below_the_per_address_cap() {
    let m = TestMaster::start_with(Duration::from_millis(200), |c| {
        c.max_connections = 2;
    })
    .await;
    let _a = client(&m.addr).await;
    let _b = client(&m.addr).await;
    let err = try_client(&m.addr).await.unwrap_err().to_string();
    assert!(err.contains("at most 2 at once"), "{err}");
    m.stop().await;
}

/// Starts a worker with the master's key file, then `tweak`, and returns why it
/// stopped; it must stop.
async fn why_a_worker_stops(
    addr: &str,
    cache: &std::path::Path,
    tweak: impl FnOnce(&mut rayfarm_worker::Config),
) -> String {
    let w = TestWorker::start_with(
        addr,
        "stops",
        1,
        Arc::new(FakeRenderer::default()),
        cache,
        tweak,
    );
    w.exit().await.unwrap_err().to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn by_default_peers_pinned_by_the_key_files_render_over_tls_and_others_are_refused() {
    use rayfarm_protocol::tls::Pin;
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let pin = m.master.tls_pin().expect("TLS is on by default");
    assert_eq!(
        rayfarm_tests::pin(&m.addr),
        Some(pin),
        "the key files pin it"
    );
    let client_key = key(&m.addr, Role::Client);
    // Plain TCP to a TLS master is told how to reach it, in plain text.
    let err = Client::connect_with(&m.addr, &client_key, None)
        .await
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("this master speaks TLS only")
            && err.contains("key file")
            && err.contains("--insecure-plaintext on both ends"),
        "{err}"
    );
    // A certificate other than the pinned one is refused, both fingerprints named.
    let wrong = Pin::of(b"some other certificate");
    let err = Client::connect_with(&m.addr, &client_key, Some(wrong))
        .await
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(&format!("not the pinned {wrong}")) && err.contains(&pin.to_string()),
        "{err}"
    );
    let cache = tempfile::tempdir().unwrap();
    let err = why_a_worker_stops(&m.addr, &cache.path().join("x"), |c| {
        c.tls_pin = Some(wrong)
    })
    .await;
    assert!(
        err.starts_with("TLS to ") && err.contains("not the pinned"),
        "{err}"
    );
    // A worker without a pin stops at once, saying where pins come from, instead of
    // speaking plain TCP or retrying for ever.
    let err = why_a_worker_stops(&m.addr, &cache.path().join("p"), |c| c.tls_pin = None).await;
    assert!(
        err.contains("no TLS pin") && err.contains("key file"),
        "{err}"
    );
    // One told to speak plain TCP is refused by the master, and stops.
    let err = why_a_worker_stops(&m.addr, &cache.path().join("q"), |c| {
        c.insecure_plaintext = true
    })
    .await;
    assert!(err.contains("this master speaks TLS only"), "{err}");

    // With the key file's pin, a worker renders and a client submits, watches and fetches.
    let w = TestWorker::start(
        &m.addr,
        "pinned",
        1,
        Arc::new(FakeRenderer::default()),
        &cache.path().join("w"),
    );
    let mut c = Client::connect_key_file(
        &m.addr,
        &rayfarm_tests::key_file(&m.addr, Role::Client),
        None,
        false,
    )
    .await
    .expect("a client with the key file connects");
    let reply = c
        .request(ClientToMaster::Submit(Box::new(quad_submission(
            16, 16, 4, 4,
        ))))
        .await
        .unwrap();
    let MasterToClient::Submitted { job } = reply else {
        panic!("submit refused: {reply:?}");
    };
    m.wait_done(job).await;
    m.assert_exactly_once(job);
    let mut exr = Vec::new();
    let size = c
        .fetch(job, rayfarm_protocol::ImageKind::Exr, &mut exr)
        .await
        .unwrap();
    assert!(size > 0 && exr.len() as u64 == size && exr.starts_with(&[0x76, 0x2f, 0x31, 0x01]));
    w.drain().await.unwrap();
    m.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tls_peer_of_a_plaintext_master_is_told_so_and_the_master_serves_on() {
    use rayfarm_protocol::tls::Pin;
    let m =
        TestMaster::start_with(Duration::from_millis(200), |c| c.insecure_plaintext = true).await;
    assert_eq!(m.master.tls_pin(), None);
    assert_eq!(rayfarm_tests::pin(&m.addr), None, "no pin in its key files");
    let client_key = key(&m.addr, Role::Client);
    let pin = Pin::of(b"whatever the peer was given");
    let err = Client::connect_with(&m.addr, &client_key, Some(pin))
        .await
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("the master does not speak TLS")
            && err.contains("give this peer --insecure-plaintext too"),
        "{err}"
    );
    let cache = tempfile::tempdir().unwrap();
    let err = why_a_worker_stops(&m.addr, cache.path(), |c| {
        c.tls_pin = Some(pin);
        c.insecure_plaintext = false;
    })
    .await;
    assert!(err.contains("the master does not speak TLS"), "{err}");
    // Peers told to speak plain TCP are served as before.
    let _c = client(&m.addr).await;
    m.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_tls_a_peer_over_the_cap_is_told_busy_over_tls() {
    let m = TestMaster::start_with(Duration::from_millis(200), |c| {
        c.max_connections_per_addr = 1;
    })
    .await;
    let _held = client(&m.addr).await;
    let err = try_client(&m.addr).await.unwrap_err().to_string();
    assert!(
        err.contains("busy") && err.contains("at most 1 per address"),
        "{err}"
    );
    m.stop().await;
}
