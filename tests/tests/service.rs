//! The daemons as systemd runs them: the real binaries with `$NOTIFY_SOCKET` pointing
//! at a datagram socket here. The master says READY=1 once bound, pings the watchdog,
//! says RELOADING=1 and READY=1 around a SIGHUP (naming what needs a restart) and
//! STOPPING=1 on SIGTERM; the worker says READY=1 once registered; a bad settings file
//! stops a daemon before it starts, naming the file, line and key.

use std::io::Read;
use std::os::unix::net::UnixDatagram;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use rayfarm_tests::TestMaster;

/// The socket a unit's manager would listen on.
struct Manager {
    _dir: tempfile::TempDir,
    sock: UnixDatagram,
    path: std::path::PathBuf,
}

impl Manager {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("notify.sock");
        let sock = UnixDatagram::bind(&path).unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        Self {
            _dir: dir,
            sock,
            path,
        }
    }

    /// The next datagram that is not only a watchdog ping; counts the pings.
    fn next(&self, within: Duration, pings: &mut u32) -> String {
        let start = Instant::now();
        let mut buf = [0u8; 1024];
        while start.elapsed() < within {
            if let Ok(n) = self.sock.recv(&mut buf) {
                let msg = String::from_utf8_lossy(&buf[..n]).into_owned();
                if msg == "WATCHDOG=1\n" {
                    *pings += 1;
                } else {
                    return msg;
                }
            }
        }
        panic!("no notice within {within:?}");
    }
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig}");
}

fn wait(mut child: Child) -> (std::process::ExitStatus, String) {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            child
                .stderr
                .take()
                .unwrap()
                .read_to_string(&mut err)
                .unwrap();
            return (status, err);
        }
        if start.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("the daemon did not exit");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_master_notifies_readiness_watchdog_reload_and_stopping() {
    let m = Manager::new();
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("master.toml");
    std::fs::write(&config, "heartbeat_ms = 500\n").unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_test-master"))
        .args(["--listen", "127.0.0.1:0", "--config"])
        .arg(&config)
        .arg("--data-dir")
        .arg(dir.path().join("data"))
        .env("NOTIFY_SOCKET", &m.path)
        .env("WATCHDOG_USEC", "100000")
        .env_remove("WATCHDOG_PID")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut pings = 0;
    let ready = m.next(Duration::from_secs(20), &mut pings);
    assert!(
        ready.starts_with("READY=1\nSTATUS=listening on 127.0.0.1:"),
        "{ready:?}"
    );
    // Pings every 50 ms (half of WATCHDOG_USEC): several in half a second.
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(500) {
        let _ = m.sock.recv(&mut [0u8; 64]).map(|_| pings += 1);
    }
    assert!(pings >= 3, "{pings} watchdog pings in 500 ms");
    std::fs::write(&config, "heartbeat_ms = 700\nlog = \"debug\"\n").unwrap();
    signal(&child, "-HUP");
    assert_eq!(m.next(Duration::from_secs(10), &mut pings), "RELOADING=1\n");
    assert_eq!(m.next(Duration::from_secs(10), &mut pings), "READY=1\n");
    signal(&child, "-TERM");
    assert_eq!(m.next(Duration::from_secs(10), &mut pings), "STOPPING=1\n");
    let (status, err) = wait(child);
    assert!(status.success(), "{status}: {err}");
    let line = err
        .lines()
        .find(|l| l.contains("reloaded"))
        .unwrap_or_default();
    assert!(
        line.contains("changed=[\"log\"]") && line.contains("needs_restart=[\"heartbeat_ms\"]"),
        "{err}"
    );
    // It says why it stops, and that it stopped with its data dir flushed.
    let stopping = err
        .lines()
        .find(|l| l.contains("stopping: closing connections"))
        .unwrap_or_default();
    assert!(
        stopping.contains("INFO") && stopping.contains("signal=\"SIGTERM\""),
        "{err}"
    );
    let stopping = err
        .find("stopping: closing connections")
        .unwrap_or(err.len());
    assert!(
        err[stopping..].contains("stopped; the data dir holds everything journalled"),
        "{err}"
    );
}

#[test]
fn a_bad_settings_file_stops_the_master_naming_file_line_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("master.toml");
    std::fs::write(
        &config,
        "listen = \"127.0.0.1:0\"\nheartbeat_ms = \"fast\"\n",
    )
    .unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_test-master"))
        .arg("--config")
        .arg(&config)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (status, err) = wait(child);
    assert!(!status.success());
    let want = format!("{}:2: key `heartbeat_ms`", config.display());
    assert!(err.contains(&want), "{err}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_worker_is_ready_once_registered_and_says_stopping_when_drained() {
    let master = TestMaster::start(Duration::from_millis(200)).await;
    let m = Manager::new();
    let cache = tempfile::tempdir().unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_test-worker"))
        .args(["--threads", "1", "--name", "svc"])
        .arg("--cache-dir")
        .arg(cache.path())
        .env("RAYFARM_MASTER", &master.addr)
        .env(
            "RAYFARM_KEY_FILE",
            rayfarm_tests::key_file(&master.addr, rayfarm_protocol::Role::Worker),
        )
        .env("NOTIFY_SOCKET", &m.path)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (ready, child) = tokio::task::spawn_blocking(move || {
        let ready = m.next(Duration::from_secs(30), &mut 0);
        signal(&child, "-TERM");
        let stopping = m.next(Duration::from_secs(10), &mut 0);
        assert_eq!(stopping, "STOPPING=1\nSTATUS=draining\n");
        (ready, child)
    })
    .await
    .unwrap();
    let want = format!("READY=1\nSTATUS=registered with {} as ", master.addr);
    assert!(ready.starts_with(&want), "{ready:?}");
    let (status, err) = tokio::task::spawn_blocking(move || wait(child))
        .await
        .unwrap();
    assert!(status.success(), "{status}: {err}");
    master.stop().await;
}
