//! Bad peers: a version mismatch is refused with both versions named, on both ends;
//! a malformed or oversized frame closes only its own connection. The frames go over
//! TLS, as every peer's do, so what is tested is the framing behind it.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use futures::{SinkExt, StreamExt};
use rayfarm_protocol::frame::encode_frame;
use rayfarm_protocol::{
    DEFAULT_MAX_FRAME, FrameCodec, Hello, HelloReply, PROTOCOL_VERSION, RENDERER_VERSION, Role,
};
use rayfarm_tests::TestMaster;
use rayfarm_worker::{FakeRenderer, WorkerError};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;
use tokio_util::codec::Framed;

#[tokio::test]
async fn master_refuses_a_worker_of_another_version_naming_both() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let socket = rayfarm_tests::connect(&m.addr).await;
    let mut f = Framed::new(
        socket,
        FrameCodec::<HelloReply, Hello>::new(DEFAULT_MAX_FRAME),
    );
    let mut hello = Hello::new(Role::Worker, "old-node");
    hello.protocol = PROTOCOL_VERSION + 41;
    hello.renderer = "rayfarm-core 0.0.1".into();
    f.send(hello).await.unwrap();
    let reply = f.next().await.expect("a reply").expect("a valid frame");
    let HelloReply::Refused { reason } = reply else {
        panic!("accepted a mismatched worker: {reply:?}");
    };
    for needle in [
        format!("protocol {PROTOCOL_VERSION}"),
        format!("protocol {}", PROTOCOL_VERSION + 41),
        RENDERER_VERSION.to_string(),
        "rayfarm-core 0.0.1".to_string(),
    ] {
        assert!(reason.contains(&needle), "{reason:?} lacks {needle:?}");
    }
    // Closed: over TLS a close without close_notify reads as an error, not an end.
    assert!(
        matches!(f.next().await, None | Some(Err(_))),
        "the master keeps the connection open"
    );
    m.stop().await;
}

#[tokio::test]
async fn worker_refuses_a_master_of_another_version_and_stops() {
    // A fake master that welcomes everyone with a different renderer.
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    tokio::spawn(async move {
        let (s, _) = listener.accept().await.unwrap();
        let mut f = Framed::new(s, FrameCodec::<Hello, HelloReply>::new(DEFAULT_MAX_FRAME));
        let _ = f.next().await;
        let _ = f
            .send(HelloReply::Welcome {
                protocol: PROTOCOL_VERSION,
                renderer: "rayfarm-core 9.9.9".into(),
            })
            .await;
        // Hold the socket open: the worker must stop on its own.
        tokio::time::sleep(Duration::from_secs(30)).await;
    });
    let cache = tempfile::tempdir().unwrap();
    let mut cfg = rayfarm_worker::Config::new(addr, cache.path());
    cfg.key = Some(rayfarm_protocol::Key::generate().unwrap());
    // The fake master speaks plain TCP: what it tests is past the link.
    cfg.insecure_plaintext = true;
    let w = rayfarm_worker::Worker::new(cfg, Arc::new(FakeRenderer::default()));
    let err = tokio::time::timeout(Duration::from_secs(10), w.run(std::future::pending()))
        .await
        .expect("the worker stops instead of retrying")
        .unwrap_err();
    let WorkerError::Refused(msg) = err else {
        panic!("wrong error {err:?}");
    };
    assert!(
        msg.contains(RENDERER_VERSION) && msg.contains("rayfarm-core 9.9.9"),
        "{msg}"
    );
}

/// Opens a raw connection, says a valid hello, then sends `junk`; the master must
/// close this connection (we read EOF) while the job and its workers go on.
async fn junk_after_hello(addr: &str, junk: &[u8]) {
    let mut s = rayfarm_tests::connect(addr).await;
    let hello = encode_frame(&Hello::new(Role::Worker, "junk"), DEFAULT_MAX_FRAME).unwrap();
    s.write_all(&hello).await.unwrap();
    s.write_all(junk).await.unwrap();
    let mut buf = vec![0u8; 4096];
    let closed = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            match s.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(_) => {} // the welcome, then maybe an error message
            }
        }
    })
    .await;
    assert!(
        closed.is_ok(),
        "the master kept a connection that sent junk open"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_and_oversized_frames_close_only_their_connection() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let (job, a, b) = m.busy_with_two_workers(cache.path()).await;

    // A body that is not a message.
    let mut malformed = 6u32.to_be_bytes().to_vec();
    malformed.extend_from_slice(&[0xff; 6]);
    junk_after_hello(&m.addr, &malformed).await;
    // A header announcing 4 GiB.
    junk_after_hello(&m.addr, &u32::MAX.to_be_bytes()).await;
    // Garbage instead of a hello.
    let mut s = rayfarm_tests::connect(&m.addr).await;
    s.write_all(&[0, 0, 0, 3, 0xde, 0xad, 0xbe]).await.unwrap();
    let mut buf = [0u8; 64];
    let n = tokio::time::timeout(Duration::from_secs(10), s.read(&mut buf))
        .await
        .unwrap();
    assert!(
        matches!(n, Ok(0) | Err(_)),
        "garbage hello was answered: {n:?}"
    );

    m.wait_done(job).await;
    m.assert_exactly_once(job);
    // The honest workers never lost their connection.
    assert_eq!(a.stats.sessions.load(Ordering::Relaxed), 1);
    assert_eq!(b.stats.sessions.load(Ordering::Relaxed), 1);
    a.drain().await.unwrap();
    b.drain().await.unwrap();
    m.stop().await;
}
