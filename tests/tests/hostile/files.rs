//! Files and the wire, private by default: the master's data dir and a worker's cache
//! are their owner's alone (directories 0700, files 0600), a worker or client refuses a
//! key file others may read, naming it and the `chmod` that fixes it, and a master
//! started with defaults speaks only TLS, to the certificate its key files pin.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures::{SinkExt, StreamExt};
use rayfarm_master::client::Client;
use rayfarm_protocol::handshake::HANDSHAKE_MAX_FRAME;
use rayfarm_protocol::{ClientToMaster, FrameCodec, Hello, HelloReply, MasterToClient, Role};
use rayfarm_tests::{TestMaster, TestWorker, key_file, quad_submission, submit};
use rayfarm_worker::FakeRenderer;
use tokio::net::TcpStream;
use tokio_util::codec::Framed;

/// How long a refusing process may take to exit.
const EXIT_WITHIN: Duration = Duration::from_secs(20);

/// Every directory and file under `root` (itself included), with its permission bits.
fn modes(root: &Path) -> Vec<(PathBuf, bool, u32)> {
    use std::os::unix::fs::PermissionsExt as _;
    let mut out = Vec::new();
    let mut todo = vec![root.to_path_buf()];
    while let Some(path) = todo.pop() {
        // A temporary file may be renamed away between the listing and the look.
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        if meta.is_dir() {
            todo.extend(std::fs::read_dir(&path).unwrap().map(|e| e.unwrap().path()));
        }
        out.push((path, meta.is_dir(), meta.permissions().mode() & 0o777));
    }
    out.sort();
    out
}

/// Asserts every directory under `root` is 0700 and every file 0600, and that the
/// files `expected` (relative to `root`) are among them.
fn assert_private(root: &Path, expected: &[&str]) {
    let all = modes(root);
    let listing: Vec<String> = all
        .iter()
        .map(|(p, _, m)| format!("{:04o} {}", m, p.display()))
        .collect();
    for (path, is_dir, mode) in &all {
        let want = if *is_dir { 0o700 } else { 0o600 };
        assert_eq!(
            *mode,
            want,
            "{} is {mode:04o}:\n{}",
            path.display(),
            listing.join("\n")
        );
    }
    for name in expected {
        assert!(
            all.iter().any(|(p, _, _)| p == &root.join(name)),
            "no {name} in\n{}",
            listing.join("\n")
        );
    }
}

/// A copy of `role`'s key file of the master at `addr`, with mode `mode`.
fn key_file_copy(addr: &str, role: Role, dir: &Path, mode: u32) -> PathBuf {
    use std::os::unix::fs::PermissionsExt as _;
    let path = dir.join(format!("shared-{role:?}.key"));
    std::fs::copy(key_file(addr, role), &path).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).unwrap();
    path
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fresh_masters_data_dir_is_0700_and_everything_in_it_0600_during_and_after_a_job() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let m = TestMaster::start_with(Duration::from_millis(200), |c| {
        c.data_dir = data.clone();
        // A checkpoint after every block, so that there are some.
        c.durability.checkpoint_every = 1;
    })
    .await;
    let job = submit(&m.addr, quad_submission(64, 64, 4, 64)).await;
    // Slow, so that the job is still under way when its files are looked at.
    let slow = Arc::new(FakeRenderer {
        ns_per_sample: 40_000,
    });
    let w = TestWorker::start(&m.addr, "w", 1, slow, &tmp.path().join("cache"));
    m.wait_job(job, "started", |j| j.buckets_done >= 2).await;
    let checkpoint = data.join(format!("jobs/{job}/checkpoint"));
    let start = Instant::now();
    while !checkpoint.exists() {
        assert!(start.elapsed() < EXIT_WITHIN, "no checkpoint was written");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let mut during = vec![
        "journal",
        "format",
        "epoch",
        "worker.key",
        "client.key",
        "tls-cert.der",
        "tls-key.der",
        "tls.pin",
    ];
    let (bundle, checkpoint, tiles) = (
        format!("jobs/{job}/bundle"),
        format!("jobs/{job}/checkpoint"),
        format!("jobs/{job}/tiles"),
    );
    during.extend([&*bundle, &*checkpoint, &*tiles]);
    assert_private(&data, &during);
    m.wait_done(job).await;
    w.drain().await.unwrap();
    m.stop().await;
    let (exr, png) = (format!("{job}.exr"), format!("{job}.png"));
    assert_private(&data, &["journal", "worker.key", &exr, &png]);
}

#[tokio::test]
async fn an_existing_data_dir_others_may_enter_is_made_0700_at_start() {
    use std::os::unix::fs::PermissionsExt as _;
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    std::fs::create_dir(&data).unwrap();
    std::fs::set_permissions(&data, std::fs::Permissions::from_mode(0o755)).unwrap();
    let m = TestMaster::start_with(Duration::from_millis(200), |c| c.data_dir = data.clone()).await;
    let mode = std::fs::metadata(&data).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o700, "{mode:04o}");
    m.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_workers_cache_is_0700_and_its_files_0600() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let sub = quad_submission(16, 16, 4, 4);
    let mesh = sub.assets[0].0.to_hex();
    let job = submit(&m.addr, sub).await;
    let w = TestWorker::start(&m.addr, "w", 1, Arc::new(FakeRenderer::default()), &cache);
    m.wait_done(job).await;
    w.drain().await.unwrap();
    m.stop().await;
    assert_private(&cache, &["held", &mesh]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_given_a_key_file_others_may_read_refuses_it_naming_the_file() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let tmp = tempfile::tempdir().unwrap();
    let shared = key_file_copy(&m.addr, Role::Worker, tmp.path(), 0o644);
    let mut child = Command::new(env!("CARGO_BIN_EXE_test-worker"))
        .args(["--master", &m.addr, "--threads", "1", "--cache-dir"])
        .arg(tmp.path().join("cache"))
        .arg("--key-file")
        .arg(&shared)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning the worker binary");
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if start.elapsed() > EXIT_WITHIN {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    let status = status.unwrap_or_else(|| panic!("the worker ran on with {shared:?}: {err}"));
    assert!(!status.success(), "{status}: {err}");
    let fix = format!("chmod 600 {}", shared.display());
    assert!(err.contains("mode 0644") && err.contains(&fix), "{err}");
    assert!(m.master.status().nodes.is_empty(), "it registered");
    m.stop().await;
}

#[tokio::test]
async fn a_client_given_a_key_file_others_may_read_refuses_it_naming_the_file() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let tmp = tempfile::tempdir().unwrap();
    let shared = key_file_copy(&m.addr, Role::Client, tmp.path(), 0o640);
    let err = Client::connect_key_file(&m.addr, &shared, None, false)
        .await
        .unwrap_err()
        .to_string();
    let fix = format!("chmod 600 {}", shared.display());
    assert!(err.contains("mode 0640") && err.contains(&fix), "{err}");
    m.stop().await;
}

/// Says a plain-TCP hello to the master at `addr`; returns its answer.
async fn plaintext_hello(addr: &str) -> HelloReply {
    let s = TcpStream::connect(addr).await.unwrap();
    let mut f = Framed::new(s, FrameCodec::<HelloReply, Hello>::new(HANDSHAKE_MAX_FRAME));
    f.send(Hello::new(Role::Client, "plain")).await.unwrap();
    tokio::time::timeout(EXIT_WITHIN, f.next())
        .await
        .expect("an answer in time")
        .expect("an answer")
        .expect("a frame")
}

/// Asks for the status through `client`; panics unless it comes.
async fn status_through(mut client: Client) {
    let reply = client.request(ClientToMaster::Status).await.unwrap();
    assert!(matches!(reply, MasterToClient::Status(_)), "{reply:?}");
}

#[tokio::test]
async fn a_master_with_defaults_refuses_plaintext_and_the_key_file_alone_reaches_it_over_tls() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let reply = plaintext_hello(&m.addr).await;
    let HelloReply::Refused { reason } = reply else {
        panic!("a plaintext hello was answered {reply:?}");
    };
    assert!(reason.contains("this master speaks TLS only"), "{reason}");
    // What a user has: the client key file, which pins the certificate.
    let path = key_file(&m.addr, Role::Client);
    let file = rayfarm_protocol::KeyFile::load(&path).unwrap();
    assert_eq!(
        file.pin,
        m.master.tls_pin(),
        "the key file pins the certificate"
    );
    let client = Client::connect_key_file(&m.addr, &path, None, false)
        .await
        .expect("the key file is all a client needs");
    status_through(client).await;
    m.stop().await;
}

#[tokio::test]
async fn a_master_started_insecure_plaintext_accepts_plaintext() {
    let m =
        TestMaster::start_with(Duration::from_millis(200), |c| c.insecure_plaintext = true).await;
    let reply = plaintext_hello(&m.addr).await;
    assert!(
        matches!(reply, HelloReply::Challenge { .. }),
        "a plaintext hello was answered {reply:?}"
    );
    let path = key_file(&m.addr, Role::Client);
    let client = Client::connect_key_file(&m.addr, &path, None, true)
        .await
        .expect("a client told to speak plain TCP connects");
    status_through(client).await;
    m.stop().await;
}
