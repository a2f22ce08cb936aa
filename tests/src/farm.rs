//! Masters and workers as real processes, for the tests that kill them with SIGKILL,
//! and the client-side checks those tests make (status over the wire, the fetched
//! image against a film). Every wait is bounded by [`crate::JOB_TIMEOUT`].

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use rayfarm_core::Film;
use rayfarm_protocol::{ClientToMaster, JobId, JobStatus, MasterToClient, StatusReport};

use crate::JOB_TIMEOUT;

/// A `rayfarm-master` process on loopback.
pub struct MasterProcess {
    child: Child,
    /// `127.0.0.1:PORT`, read from the process's "listening on" line.
    pub addr: String,
    /// Its log lines so far.
    log: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

impl MasterProcess {
    /// Starts the master binary `bin` on `data_dir`, listening on `listen` (`127.0.0.1:0`
    /// for a fresh port, or a port a killed master held), with `heartbeat_ms`.
    /// Retries a port still in use for a few seconds.
    pub fn spawn(bin: &str, data_dir: &Path, listen: &str, heartbeat_ms: u64) -> Self {
        Self::spawn_with(bin, data_dir, listen, heartbeat_ms, |_| {})
    }

    /// [`MasterProcess::spawn`], with `tweak` applied to the command (more flags, limits).
    pub fn spawn_with(
        bin: &str,
        data_dir: &Path,
        listen: &str,
        heartbeat_ms: u64,
        tweak: impl Fn(&mut Command),
    ) -> Self {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let mut command = Command::new(bin);
            tweak(&mut command);
            let mut child = command
                .args([
                    "--listen",
                    listen,
                    "--heartbeat-ms",
                    &heartbeat_ms.to_string(),
                ])
                .arg("--data-dir")
                .arg(data_dir)
                .env(
                    "RUST_LOG",
                    std::env::var("RAYFARM_TEST_LOG").unwrap_or_else(|_| "warn".into()),
                )
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .expect("spawning the master binary");
            let stderr = child.stderr.take().expect("piped");
            let (tx, rx) = mpsc::channel();
            let log = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
            let kept = log.clone();
            // Reads the address, then keeps draining (echoing and keeping) the log.
            std::thread::spawn(move || {
                for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                    if let Some(a) = line.strip_prefix("rayfarm-master listening on ") {
                        let _ = tx.send(a.trim().to_string());
                    } else {
                        eprintln!("[master] {line}");
                        kept.lock().unwrap().push(line);
                    }
                }
            });
            match rx.recv_timeout(Duration::from_secs(30)) {
                Ok(addr) => {
                    // Its keys are in its data dir, made on its first start.
                    crate::register_master(&addr, data_dir);
                    return Self { child, addr, log };
                }
                Err(_) => {
                    let status = child.try_wait().ok().flatten();
                    let _ = child.kill();
                    let _ = child.wait();
                    assert!(
                        Instant::now() < deadline,
                        "the master on {} never listened on {listen} ({status:?})",
                        data_dir.display()
                    );
                    std::thread::sleep(Duration::from_millis(100));
                }
            }
        }
    }

    /// Its log lines so far (those its `RUST_LOG` lets through: warnings and errors by
    /// default).
    pub fn log(&self) -> Vec<String> {
        self.log.lock().unwrap().clone()
    }

    /// The process's id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGTERM, then waits for it to exit (a clean stop).
    pub fn terminate(&mut self) -> std::process::ExitStatus {
        let _ = Command::new("kill")
            .arg(self.child.id().to_string())
            .status();
        self.child.wait().expect("the master exits")
    }

    /// SIGKILL: no flush, no goodbye.
    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for MasterProcess {
    fn drop(&mut self) {
        self.kill9();
    }
}

/// A process's resident memory and its peak so far, in bytes (`VmRSS`, `VmHWM`).
pub fn memory_of(pid: u32) -> (u64, u64) {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("/proc status");
    let kib = |key: &str| -> u64 {
        let line = text.lines().find(|l| l.starts_with(key)).expect(key);
        line.split_whitespace()
            .nth(1)
            .unwrap()
            .parse::<u64>()
            .unwrap()
            * 1024
    };
    (kib("VmRSS:"), kib("VmHWM:"))
}

/// A `rayfarm-worker` process.
pub struct WorkerProcess {
    child: Child,
}

impl WorkerProcess {
    /// Starts the worker binary `bin` for `master` (a test master, or a proxy in front of
    /// one, known to [`crate::register_master`]) with one thread, its cache in `cache`,
    /// each thread busy at most `cpu_limit` percent.
    pub fn spawn(bin: &str, master: &str, name: &str, cache: &Path, cpu_limit: u32) -> Self {
        let child = Command::new(bin)
            .args(["--master", master, "--threads", "1", "--name", name])
            .args(["--cpu-limit", &cpu_limit.to_string(), "--cache-dir"])
            .arg(cache)
            .arg("--key-file")
            .arg(crate::key_file(master, rayfarm_protocol::Role::Worker))
            .env("RUST_LOG", "error")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawning the worker binary");
        Self { child }
    }

    /// SIGKILL.
    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for WorkerProcess {
    fn drop(&mut self) {
        self.kill9();
    }
}

/// The farm's status, or `None` while the master is unreachable.
pub async fn status(addr: &str) -> Option<StatusReport> {
    let ask = async {
        let mut c = crate::try_client(addr).await.ok()?;
        match c.request(ClientToMaster::Status).await.ok()? {
            MasterToClient::Status(s) => Some(s),
            _ => None,
        }
    };
    tokio::time::timeout(Duration::from_secs(5), ask)
        .await
        .ok()
        .flatten()
}

/// Polls the master at `addr` until job `job`'s status satisfies `pred`.
pub async fn wait_status(
    addr: &str,
    job: JobId,
    what: &str,
    pred: impl Fn(&JobStatus) -> bool,
) -> JobStatus {
    let start = Instant::now();
    let mut last = None;
    loop {
        if let Some(j) = status(addr)
            .await
            .and_then(|s| s.jobs.into_iter().find(|j| j.id == job))
        {
            if pred(&j) {
                return j;
            }
            last = Some(j);
        }
        assert!(
            start.elapsed() < JOB_TIMEOUT,
            "job {job} never {what}: {last:?}"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// Fetches a done job's EXR into `dir`; returns its path.
pub async fn fetch_exr(addr: &str, job: JobId, dir: &Path) -> PathBuf {
    let mut c = crate::client(addr).await;
    let path = dir.join(format!("fetched-{job}.exr"));
    let mut file = std::fs::File::create(&path).unwrap();
    c.fetch(job, rayfarm_protocol::ImageKind::Exr, &mut file)
        .await
        .unwrap_or_else(|e| panic!("fetch refused: {e}"));
    path
}

/// The channels of a job's EXR that depend only on the film's sums (render times aside).
const IMAGE_CHANNELS: [&str; 7] = [
    "R",
    "G",
    "B",
    "variance.R",
    "variance.G",
    "variance.B",
    "spp",
];

/// Asserts the EXR at `exr` holds `film`'s image bit for bit: every channel but `time`
/// equals what the master writes for `film`.
pub fn assert_exr_is_film(exr: &Path, film: &Film) {
    let dir = tempfile::tempdir().unwrap();
    let (want, png) = (dir.path().join("want.exr"), dir.path().join("want.png"));
    rayfarm_master::output::write(&want, &png, &mut &*film, (vec![], None), None, false).unwrap();
    for ch in IMAGE_CHANNELS {
        let (w1, h1, a) = rayfarm_core::image::read_exr_channel(exr, ch).unwrap();
        let (w2, h2, b) = rayfarm_core::image::read_exr_channel(&want, ch).unwrap();
        assert_eq!((w1, h1), (w2, h2), "{ch}: size");
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        if let Some(i) = bits(&a).iter().zip(bits(&b)).position(|(x, y)| *x != y) {
            panic!(
                "channel {ch} differs first at pixel ({}, {}): {} vs {}",
                i as u32 % w1,
                i as u32 / w1,
                a[i],
                b[i]
            );
        }
    }
}
