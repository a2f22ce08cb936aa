//! Figures for the daemon issue, printed, never asserted as timings. Ignored by default:
//!
//! ```text
//! cargo test -p rayfarm-tests --test figures -- --ignored --nocapture
//! ```
//!
//! The master runs as its own process (the real binary), so its CPU time can be read
//! from /proc; workers run in-process.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use rayfarm_core::{Bucket, PixelBlock, Rect, SampleRange};
use rayfarm_protocol::{JobId, JobState, MasterToClient, Split};
use rayfarm_tests::{TestWorker, cornell, quad_submission, submit};
use rayfarm_worker::{CoreRenderer, FakeRenderer, Renderer};

struct MasterProcess {
    child: Child,
    addr: String,
    _dir: tempfile::TempDir,
}

impl MasterProcess {
    fn start() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_test-master"))
            .args([
                "--listen",
                "127.0.0.1:0",
                "--heartbeat-ms",
                "500",
                "--data-dir",
            ])
            .arg(dir.path())
            .env("RUST_LOG", "warn")
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
        let addr = loop {
            let line = lines.next().expect("master printed its address").unwrap();
            if let Some(a) = line.strip_prefix("rayfarm-master listening on ") {
                break a.to_string();
            }
        };
        std::thread::spawn(move || for _ in lines {});
        rayfarm_tests::register_master(&addr, dir.path());
        Self {
            child,
            addr,
            _dir: dir,
        }
    }

    /// utime + stime of the master process, in seconds.
    fn cpu_s(&self) -> f64 {
        let stat = std::fs::read_to_string(format!("/proc/{}/stat", self.child.id())).unwrap();
        let after = &stat[stat.rfind(')').unwrap() + 2..];
        let f: Vec<&str> = after.split(' ').collect();
        let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
        ticks / 100.0
    }
}

impl Drop for MasterProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

async fn wait_done(addr: &str, job: JobId) -> rayfarm_protocol::JobStatus {
    let mut c = rayfarm_tests::client(addr).await;
    loop {
        let MasterToClient::Status(r) = c
            .request(rayfarm_protocol::ClientToMaster::Status)
            .await
            .unwrap()
        else {
            panic!("no status");
        };
        let j = r.jobs.into_iter().find(|j| j.id == job).unwrap();
        if j.state.is_final() {
            assert_eq!(j.state, JobState::Done, "{j:?}");
            return j;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// Wall time of one job on `n` single-thread workers.
async fn timed_job(
    n: usize,
    renderer: Arc<dyn Renderer>,
    sub: rayfarm_protocol::Submission,
) -> f64 {
    let m = MasterProcess::start();
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, n, renderer.clone(), cache.path());
    tokio::time::sleep(Duration::from_millis(300)).await;
    let t = Instant::now();
    let job = submit(&m.addr, sub).await;
    wait_done(&m.addr, job).await;
    let s = t.elapsed().as_secs_f64();
    for w in workers {
        w.drain().await.unwrap();
    }
    s
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "prints figures; run with --ignored --nocapture"]
async fn daemon_figures() {
    // 1. Speedup of 2 workers over 1 (one render thread each) on a CPU-bound job:
    // 128×128 × 16 spp at 1 µs per sample: 0.26 s of work.
    let slow: Arc<dyn Renderer> = Arc::new(FakeRenderer {
        ns_per_sample: 1_000,
    });
    let one = timed_job(1, slow.clone(), quad_submission(128, 128, 16, 64)).await;
    let two = timed_job(2, slow, quad_submission(128, 128, 16, 64)).await;
    println!(
        "speedup, 2 workers over 1 (fake renderer, 1 µs/sample, 64 buckets): {one:.3} s / {two:.3} s = {:.2}×",
        one / two
    );
    let real: Arc<dyn Renderer> = Arc::new(CoreRenderer);
    let one = timed_job(1, real.clone(), cornell(64, (128, 128), Split::Pixels, 64)).await;
    let two = timed_job(2, real, cornell(64, (128, 128), Split::Pixels, 64)).await;
    println!(
        "speedup, 2 workers over 1 (Cornell box 128×128 × 64 spp, 64 buckets): {one:.3} s / {two:.3} s = {:.2}×",
        one / two
    );

    // 2. Bytes on the wire per bucket against the payload (the block's sums).
    let m = MasterProcess::start();
    let cache = tempfile::tempdir().unwrap();
    let w = TestWorker::start(
        &m.addr,
        "wire",
        1,
        Arc::new(FakeRenderer::default()),
        cache.path(),
    );
    let job = submit(&m.addr, quad_submission(256, 256, 16, 256)).await;
    wait_done(&m.addr, job).await;
    let blocks = w.stats.blocks_sent.load(Ordering::Relaxed);
    let sent = w.stats.bytes_sent.load(Ordering::Relaxed);
    let bucket = Bucket {
        rect: Rect::full(16, 16),
        samples: SampleRange::all(16),
    };
    let block = FakeRenderer::default()
        .build(&quad_submission(256, 256, 16, 256).description, &{
            let mut a = rayfarm_core::AssetStore::default();
            let s = quad_submission(1, 1, 1, 1);
            a.insert_verified(s.assets[0].0, s.assets[0].1.clone())
                .unwrap();
            a
        })
        .unwrap()
        .render(&bucket);
    let payload = postcard::to_stdvec(&block.pixels).unwrap().len();
    let raw = std::mem::size_of::<rayfarm_core::PixelSums>() * block.pixels.len();
    println!(
        "wire per bucket (16×16 px, 16 spp): {:.0} bytes sent by the worker per block (all its messages), \
         payload {payload} bytes postcard ({raw} bytes in memory), {} blocks",
        sent as f64 / blocks as f64,
        blocks
    );
    let _ = PixelBlock::new(bucket);
    w.drain().await.unwrap();

    // 3. Time from worker start to its first finished bucket (real renderer, job waiting).
    let cache = tempfile::tempdir().unwrap();
    let job = submit(&m.addr, cornell(4, (64, 64), Split::Pixels, 16)).await;
    let w = TestWorker::start(&m.addr, "first", 1, Arc::new(CoreRenderer), cache.path());
    wait_done(&m.addr, job).await;
    println!(
        "worker start → first block sent (Cornell box 64×64 × 4 spp, 16 buckets, cold cache): {:.1} ms",
        w.stats.first_block_ns.load(Ordering::Relaxed) as f64 / 1e6
    );
    w.drain().await.unwrap();

    // 4. Master CPU time per 1,000 buckets: 4,096 tiny buckets through two workers.
    let cache = tempfile::tempdir().unwrap();
    let ws: Vec<_> = (0..2)
        .map(|i| {
            TestWorker::start(
                &m.addr,
                &format!("cpu{i}"),
                1,
                Arc::new(FakeRenderer::default()),
                &cache.path().join(i.to_string()),
            )
        })
        .collect();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let before = m.cpu_s();
    let t = Instant::now();
    let job = submit(&m.addr, quad_submission(256, 256, 1, 4096)).await;
    let j = wait_done(&m.addr, job).await;
    let wall = t.elapsed().as_secs_f64();
    let cpu = m.cpu_s() - before;
    println!(
        "master CPU per 1,000 buckets: {:.1} ms ({} buckets of 4×4 px in {wall:.2} s wall, {cpu:.2} s master CPU incl. writing the image)",
        cpu / j.buckets as f64 * 1000.0 * 1000.0,
        j.buckets
    );
    for w in ws {
        w.drain().await.unwrap();
    }
}
