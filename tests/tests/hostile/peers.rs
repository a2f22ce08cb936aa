//! Hostile peers (issue 21, cases 4, 7, 8, 9): a worker that asks for one asset a
//! thousand times and never reads, or for an asset of a job it was not sent; idle and
//! trickling sockets; a worker named with terminal escapes; peers that go quiet. The
//! master stays bounded, closes the one connection, and serves everyone else.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures::{SinkExt, StreamExt};
use rayfarm_core::{AssetId, MeshData};
use rayfarm_protocol::frame::encode_frame;
use rayfarm_protocol::handshake::{self, HANDSHAKE_MAX_FRAME};
use rayfarm_protocol::tls::BoxStream;
use rayfarm_protocol::{
    ClientToMaster, DEFAULT_MAX_FRAME, FrameCodec, Hello, JobId, MasterToClient, MasterToWorker,
    NodeReport, NodeState, NodeStatus, Role, Submission, WorkerToMaster,
};
use rayfarm_tests::{TestMaster, client, key, quad_submission, submit};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};
use tokio_util::codec::Framed;

/// Bounds every wait, so that a test fails instead of hanging.
const WITHIN: Duration = Duration::from_secs(10);

/// A worker connection played by hand, past the handshake.
type RawWorker = Framed<BoxStream, FrameCodec<MasterToWorker, WorkerToMaster>>;

/// Says hello as a worker named `name` over `socket` (in TLS to the master's pin, as its
/// key file says), with the master's worker key.
async fn handshake_worker(addr: &str, socket: TcpStream, name: &str) -> RawWorker {
    let stream: BoxStream = match rayfarm_tests::pin(addr) {
        Some(pin) => Box::new(
            rayfarm_protocol::tls::connect(socket, pin)
                .await
                .expect("TLS to the pinned certificate"),
        ),
        None => Box::new(socket),
    };
    handshake::offer(stream, Role::Worker, name, &key(addr, Role::Worker))
        .await
        .expect("the worker key is accepted")
        .map_codec(|_| FrameCodec::new(DEFAULT_MAX_FRAME))
}

/// A worker past the handshake whose socket takes in at most a few kilobytes unread
/// (its receive buffer is fixed small), so that what it does not read stays with the
/// master.
async fn narrow_worker(addr: &str, name: &str) -> RawWorker {
    let socket = TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(64 << 10).unwrap();
    let s = socket.connect(addr.parse().unwrap()).await.unwrap();
    handshake_worker(addr, s, name).await
}

/// Registers `w` under `report` and reads its `Registered`.
async fn register(w: &mut RawWorker, report: NodeReport) {
    w.send(WorkerToMaster::Register(report)).await.unwrap();
    let reply = next(w).await;
    assert!(
        matches!(reply, MasterToWorker::Registered { .. }),
        "{reply:?}"
    );
}

/// The next message from the master, which must come.
async fn next(w: &mut RawWorker) -> MasterToWorker {
    tokio::time::timeout(WITHIN, w.next())
        .await
        .expect("the master said something in time")
        .expect("the master kept the connection")
        .expect("a good frame")
}

/// Reads until the master sends `job`'s description (ignoring the rest); returns the
/// job and the assets it lists.
async fn take_job(w: &mut RawWorker) -> (JobId, Vec<AssetId>) {
    loop {
        if let MasterToWorker::Job { job, description } = next(w).await {
            return (job, description.assets.clone());
        }
    }
}

/// Whether the master closes `w` within [`WITHIN`], skipping what it sends first;
/// returns the reason it gave (`MasterToWorker::Error`), if any.
async fn closed_with(w: &mut RawWorker) -> Result<Option<String>, String> {
    let mut reason = None;
    tokio::time::timeout(WITHIN, async {
        while let Some(Ok(m)) = w.next().await {
            if let MasterToWorker::Error { message } = m {
                reason = Some(message);
            }
        }
    })
    .await
    .map_err(|_| format!("still open after {WITHIN:?}"))?;
    Ok(reason)
}

/// `quad_submission` whose mesh is `triangles` separate triangles: an asset of about
/// 44 bytes a triangle.
fn with_big_mesh(triangles: u32) -> Submission {
    let mut sub = quad_submission(32, 32, 4, 4);
    let mesh = MeshData {
        positions: (0..triangles * 3)
            .map(|i| glam::Vec3::new((i % 3) as f32, (i / 3) as f32 * 1e-4, (i % 2) as f32))
            .collect(),
        normals: vec![],
        uvs: vec![],
        indices: (0..triangles * 3).collect(),
    };
    let bytes = mesh.encode();
    let id = AssetId::of(&bytes);
    sub.description.shapes[0].kind = rayfarm_core::description::ShapeKind::Mesh { asset: id };
    sub.description.assets = vec![id];
    sub.assets = vec![(id, bytes)];
    sub
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_thousand_requests_for_one_asset_stay_bounded_and_a_job_not_sent_closes_alone() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let sub = with_big_mesh(24_000);
    let asset_bytes = sub.assets[0].1.len() as u64;
    assert!(asset_bytes > 1 << 20, "{asset_bytes}");
    let job = submit(&m.addr, sub).await;

    // The greedy worker is sent the job, asks for its asset a thousand times in one
    // request (32 KB) and reads no more.
    let mut greedy = narrow_worker(&m.addr, "greedy").await;
    register(
        &mut greedy,
        NodeReport {
            threads: 1,
            ..Default::default()
        },
    )
    .await;
    greedy
        .send(WorkerToMaster::Request { count: 1 })
        .await
        .unwrap();
    let (sent, ids) = take_job(&mut greedy).await;
    assert_eq!(sent, job);
    let ask = WorkerToMaster::AssetRequest {
        job,
        ids: vec![ids[0]; 1000],
    };
    assert!(encode_frame(&ask, DEFAULT_MAX_FRAME).unwrap().len() > 32_000);
    greedy.send(ask).await.unwrap();
    m.wait_job(job, "began sending its asset", |j| {
        j.asset_bytes_sent >= asset_bytes
    })
    .await;
    // Whatever the socket's buffers hold, and no more, however long it waits.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let queued = m.job(job).asset_bytes_sent;
    assert!(
        queued <= 16 * asset_bytes,
        "{queued} bytes queued for a worker that reads nothing ({} asset copies)",
        queued / asset_bytes
    );

    // Another worker is sent the job and gets its asset meanwhile.
    let mut honest = narrow_worker(&m.addr, "honest").await;
    register(
        &mut honest,
        NodeReport {
            threads: 1,
            ..Default::default()
        },
    )
    .await;
    honest
        .send(WorkerToMaster::Request { count: 1 })
        .await
        .unwrap();
    let (sent, ids) = take_job(&mut honest).await;
    assert_eq!(sent, job);
    honest
        .send(WorkerToMaster::AssetRequest {
            job,
            ids: ids.clone(),
        })
        .await
        .unwrap();
    loop {
        if let MasterToWorker::Asset { id, bytes } = next(&mut honest).await {
            assert_eq!((id, AssetId::of(&bytes)), (ids[0], ids[0]));
            break;
        }
    }

    // A worker that was never sent the job is closed, with the reason, and alone.
    let mut nosy = narrow_worker(&m.addr, "nosy").await;
    register(
        &mut nosy,
        NodeReport {
            threads: 1,
            ..Default::default()
        },
    )
    .await;
    nosy.send(WorkerToMaster::AssetRequest { job, ids })
        .await
        .unwrap();
    let reason = closed_with(&mut nosy).await.unwrap();
    assert!(
        reason
            .as_deref()
            .is_some_and(|r| r.contains("not sent to this worker")),
        "{reason:?}"
    );
    let mut c = client(&m.addr).await;
    let status = c.request(ClientToMaster::Status).await.unwrap();
    assert!(matches!(status, MasterToClient::Status(_)), "{status:?}");
    honest
        .send(WorkerToMaster::Heartbeat(Default::default()))
        .await
        .unwrap();
    drop(greedy);
    m.stop().await;
}

#[tokio::test]
async fn idle_sockets_from_one_address_lock_out_no_client_with_a_key() {
    let m = TestMaster::start_with(Duration::from_millis(200), |c| {
        c.max_connections_per_addr = 8;
        c.max_unauthenticated_per_addr = 4;
        c.max_unauthenticated = 16;
    })
    .await;
    // More idle sockets than either cap, all from 127.0.0.1, saying nothing.
    let mut idle = Vec::new();
    for _ in 0..8 {
        idle.push(TcpStream::connect(&m.addr).await.unwrap());
    }
    let mut c = rayfarm_tests::try_client(&m.addr)
        .await
        .expect("a client with the key gets in past the idle sockets");
    let status = c.request(ClientToMaster::Status).await.unwrap();
    assert!(matches!(status, MasterToClient::Status(_)), "{status:?}");
    // The oldest idle socket gave its place and was closed.
    let mut buf = [0u8; 1];
    let read = tokio::time::timeout(WITHIN, idle[0].read(&mut buf)).await;
    assert!(
        matches!(read, Ok(Ok(0)) | Ok(Err(_))),
        "the oldest idle socket is still open: {read:?}"
    );
    // A worker with its key gets in too.
    let mut w = handshake_worker(&m.addr, TcpStream::connect(&m.addr).await.unwrap(), "w").await;
    register(
        &mut w,
        NodeReport {
            threads: 1,
            ..Default::default()
        },
    )
    .await;
    m.stop().await;
}

#[tokio::test]
async fn a_handshake_trickled_a_byte_at_a_time_is_cut_at_its_deadline() {
    // In plain TCP, so that the hello itself is what trickles (a TLS master refuses a
    // plain hello at its first byte).
    let m = TestMaster::start_with(Duration::from_millis(200), |c| {
        c.handshake_timeout = Duration::from_secs(1);
        c.insecure_plaintext = true;
    })
    .await;
    let hello = encode_frame(&Hello::new(Role::Client, "slow"), HANDSHAKE_MAX_FRAME).unwrap();
    let (mut read, mut write) = TcpStream::connect(&m.addr).await.unwrap().into_split();
    let started = std::time::Instant::now();
    // A byte every 200 ms: each read comes long before any per-read timeout, and the
    // whole hello would take tens of seconds.
    let trickle = tokio::spawn(async move {
        for byte in hello {
            if write.write_all(&[byte]).await.is_err() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    });
    let mut buf = [0u8; 64];
    let end = tokio::time::timeout(Duration::from_secs(4), read.read(&mut buf)).await;
    assert!(
        matches!(end, Ok(Ok(0)) | Ok(Err(_))),
        "still open {:?} after the connect, with a 1 s deadline: {end:?}",
        started.elapsed()
    );
    trickle.abort();
    // The master serves on.
    let _c = client(&m.addr).await;
    m.stop().await;
}

#[tokio::test]
async fn a_worker_that_never_registers_is_disconnected() {
    let m = TestMaster::start_with(Duration::from_millis(200), |c| {
        c.register_timeout = Duration::from_millis(300);
    })
    .await;
    let mut w = handshake_worker(&m.addr, TcpStream::connect(&m.addr).await.unwrap(), "mute").await;
    closed_with(&mut w)
        .await
        .expect("closed for not registering");
    m.stop().await;
}

#[tokio::test]
async fn an_idle_client_is_disconnected_and_one_that_polls_is_not() {
    let idle_for = Duration::from_millis(300);
    let m = TestMaster::start_with(Duration::from_millis(200), |c| {
        c.client_idle_timeout = idle_for;
    })
    .await;
    let mut idle = client(&m.addr).await;
    // As `submit --wait` does, more often than the idle timeout, for several of them.
    let mut polling = client(&m.addr).await;
    for _ in 0..10 {
        let r = polling.request(ClientToMaster::Status).await;
        assert!(matches!(r, Ok(MasterToClient::Status(_))), "{r:?}");
        tokio::time::sleep(idle_for / 4).await;
    }
    let late = tokio::time::timeout(WITHIN, idle.request(ClientToMaster::Status)).await;
    assert!(
        matches!(late, Ok(Err(_))),
        "an idle client was still served after {:?}: {late:?}",
        idle_for * 10 / 4
    );
    m.stop().await;
}

/// Waits until the first node's state is `want`.
async fn wait_node(m: &TestMaster, want: NodeState) {
    let start = std::time::Instant::now();
    let state = || m.master.status().nodes[0].state;
    while state() != want {
        assert!(start.elapsed() < WITHIN, "never {want:?}: {:?}", state());
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[tokio::test]
async fn a_registered_worker_that_goes_silent_shows_as_lost_until_it_speaks_again() {
    let m = TestMaster::start(Duration::from_millis(100)).await;
    let mut w =
        handshake_worker(&m.addr, TcpStream::connect(&m.addr).await.unwrap(), "quiet").await;
    register(
        &mut w,
        NodeReport {
            threads: 1,
            ..Default::default()
        },
    )
    .await;
    wait_node(&m, NodeState::Lost).await;
    w.send(WorkerToMaster::Heartbeat(Default::default()))
        .await
        .unwrap();
    wait_node(&m, NodeState::Awake).await;
    m.stop().await;
}

/// A log line as a peer would forge it: a terminal escape, then a newline and a line
/// of its own.
const FORGED: &str = "evil\u{1b}[2J\u{1b}]0;owned\u{7}\nFORGED master: job 1 done";

/// The master binary, run as its own process so that its log is the one an operator
/// reads (its stderr, line by line).
struct LoggedMaster {
    child: std::process::Child,
    addr: String,
    lines: Arc<Mutex<Vec<String>>>,
    _dir: tempfile::TempDir,
}

impl LoggedMaster {
    fn spawn() -> Self {
        use std::io::BufRead;
        let dir = tempfile::tempdir().unwrap();
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_test-master"))
            .args([
                "--listen",
                "127.0.0.1:0",
                "--heartbeat-ms",
                "200",
                "--data-dir",
            ])
            .arg(dir.path())
            .env("RUST_LOG", "info")
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("the master binary starts");
        let stderr = std::io::BufReader::new(child.stderr.take().unwrap());
        let lines = Arc::new(Mutex::new(Vec::new()));
        let (tx, rx) = std::sync::mpsc::channel();
        let kept = lines.clone();
        std::thread::spawn(move || {
            for line in stderr.lines().map_while(Result::ok) {
                if let Some(a) = line.strip_prefix("rayfarm-master listening on ") {
                    let _ = tx.send(a.trim().to_string());
                }
                kept.lock().unwrap().push(line);
            }
        });
        let addr = rx.recv_timeout(WITHIN).expect("the master listens");
        rayfarm_tests::register_master(&addr, dir.path());
        Self {
            child,
            addr,
            lines,
            _dir: dir,
        }
    }

    /// Its log so far, once a line holds `what` (waiting for it).
    async fn log_once(&self, what: &str) -> Vec<String> {
        let start = std::time::Instant::now();
        loop {
            let lines = self.lines.lock().unwrap().clone();
            if lines.iter().any(|l| l.contains(what)) {
                return lines;
            }
            assert!(
                start.elapsed() < WITHIN,
                "no {what:?} in the log:\n{}",
                lines.join("\n")
            );
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
}

impl Drop for LoggedMaster {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[tokio::test]
async fn a_worker_named_with_escapes_and_newlines_shows_escaped_in_status_and_logs() {
    let m = LoggedMaster::spawn();
    let socket = TcpStream::connect(&m.addr).await.unwrap();
    let mut w = handshake_worker(&m.addr, socket, FORGED).await;
    let report = NodeReport {
        name: FORGED.into(),
        host: FORGED.into(),
        cpu_model: FORGED.into(),
        os: FORGED.into(),
        threads: 1,
        ..Default::default()
    };
    register(&mut w, report).await;
    let mut c = client(&m.addr).await;
    let Ok(MasterToClient::Status(mut r)) = c.request(ClientToMaster::Status).await else {
        panic!("no status");
    };
    let NodeStatus {
        name,
        host,
        cpu_model,
        os,
        ..
    } = r.nodes.remove(0);
    let escaped = "evil\\u{1b}[2J\\u{1b}]0;owned\\u{7}\\nFORGED master: job 1 done";
    for s in [&name, &host, &cpu_model, &os] {
        assert_eq!(s, escaped);
    }
    let log = m.log_once("worker joined").await;
    let log = log.join("\n");
    assert!(
        log.contains(escaped),
        "the worker's name is logged, escaped:\n{log}"
    );
    assert!(!log.contains('\u{1b}'), "{log}");
    assert!(
        !log.lines().any(|l| l.starts_with("FORGED")),
        "a forged line in the master's log:\n{log}"
    );
}
