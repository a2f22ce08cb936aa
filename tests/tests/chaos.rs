//! Chaos: worker processes reach the master through a loopback proxy that delays,
//! cuts and resets their connections at random; workers are killed (SIGKILL) at random
//! and started again on the same cache dir; the master is killed once, mid-job, and
//! restarted on its data dir and port. The image is bit-identical to a clean render,
//! and the run prints how much work was done twice.
//!
//! The short runs (a uniform job, and an adaptive one killed in its second pass or later)
//! are part of the suite (well under a minute each); the long one is
//! `cargo test -p rayfarm-tests --test chaos -- --ignored --nocapture`. `CHAOS_SEED`
//! replays a run.

use std::time::{Duration, Instant};

use rayfarm_protocol::{JobState, Split};
use rayfarm_tests::farm::{MasterProcess, WorkerProcess, assert_exr_is_film, fetch_exr, status};
use rayfarm_tests::proxy::{Fault, Proxy};
use rayfarm_tests::{cornell, local_film, submit};

const MASTER: &str = env!("CARGO_BIN_EXE_test-master");
const WORKER: &str = env!("CARGO_BIN_EXE_test-worker");

/// xorshift64*: enough randomness for choosing faults, replayable from its seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

struct Run {
    resolution: (u32, u32),
    spp: u32,
    buckets: u32,
    workers: usize,
    /// Fraction of the samples merged at which the master is killed.
    restart_at: f64,
    /// Each worker thread's CPU limit, percent: slows the farm so the chaos has time.
    cpu_limit: u32,
    /// Longest the run may take.
    limit: Duration,
    /// An adaptive job instead (target error, max spp; `spp` and `buckets` unused),
    /// with the master killed in its second pass or later instead of at `restart_at`.
    adaptive: Option<(f64, u32)>,
}

async fn chaos(run: Run) {
    let seed = std::env::var("CHAOS_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos() as u64
                | 1
        });
    println!("chaos seed {seed} (CHAOS_SEED={seed} replays the choices)");
    let mut rng = Rng(seed);
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut master = MasterProcess::spawn(MASTER, &data, "127.0.0.1:0", 200);
    let proxy = Proxy::start(&master.addr).await;
    // Workers find the master's keys by the address they are given: the proxy's.
    rayfarm_tests::register_master(&proxy.addr, &data);
    let mut sub = cornell(run.spp, run.resolution, Split::Pixels, run.buckets);
    let clean = match run.adaptive {
        Some((target, max_spp)) => {
            rayfarm_master::submission::make_adaptive(&mut sub, target, Some(max_spp));
            rayfarm_tests::local_adaptive(&sub).0
        }
        None => local_film(&sub),
    };
    let job = submit(&master.addr, sub).await;
    let cache = |i: usize| dir.path().join(format!("cache{i}"));
    let spawn = |i: usize| {
        WorkerProcess::spawn(
            WORKER,
            &proxy.addr,
            &format!("w{i}"),
            &cache(i),
            run.cpu_limit,
        )
    };
    let mut workers: Vec<WorkerProcess> = (0..run.workers).map(spawn).collect();
    let (mut kills, mut cuts, mut resets, mut restarted) = (0, 0, 0, false);
    let start = Instant::now();
    let done = loop {
        assert!(
            start.elapsed() < run.limit,
            "the chaos run did not finish in {:?} (seed {seed})",
            run.limit
        );
        let s = status(&master.addr)
            .await
            .and_then(|s| s.jobs.into_iter().find(|j| j.id == job));
        if let Some(j) = &s {
            if j.state.is_final() {
                break j.clone();
            }
            let due = match run.adaptive {
                Some(_) => j.adaptive.is_some_and(|a| a.pass >= 2),
                None => j.progress >= run.restart_at,
            };
            if !restarted && due {
                master.kill9();
                println!(
                    "master killed at {:.0}% ({} buckets merged)",
                    j.progress * 100.0,
                    j.buckets_done
                );
                // Down for a while: the workers render on and hold what they finish.
                tokio::time::sleep(Duration::from_millis(100 + rng.below(400))).await;
                master = MasterProcess::spawn(MASTER, &data, &master.addr.clone(), 200);
                restarted = true;
                continue;
            }
        }
        match rng.below(10) {
            0 | 1 => proxy.set_delay(Duration::from_millis(rng.below(20))),
            2 => {
                proxy.fault_all(Fault::Cut);
                cuts += 1;
            }
            3 => {
                proxy.fault_all(Fault::Reset);
                resets += 1;
            }
            4 | 5 => {
                let i = rng.below(run.workers as u64) as usize;
                workers[i].kill9();
                kills += 1;
                // Back at once, or a little later, on the same cache dir.
                tokio::time::sleep(Duration::from_millis(rng.below(300))).await;
                workers[i] = spawn(i);
            }
            _ => {}
        }
        tokio::time::sleep(Duration::from_millis(100 + rng.below(200))).await;
    };
    let elapsed = start.elapsed();
    assert!(restarted, "the job finished before the master restart");
    assert_eq!(done.state, JobState::Done, "{done:?}");
    assert_eq!(done.samples_done, done.samples_total, "{done:?}");
    let r = done.recovery.expect("the restart is accounted for");
    assert_eq!(r.restarts, 1);
    // An adaptive job resumed its pass: it did not start over from black.
    assert!(run.adaptive.is_none() || r.blocks_recovered > 0, "{r:?}");
    let exr = fetch_exr(&master.addr, job, dir.path()).await;
    assert_exr_is_film(&exr, &clean);
    let pct = |n: u64| 100.0 * n as f64 / done.samples_total.max(1) as f64;
    println!(
        "chaos done in {elapsed:.1?}: {kills} worker kills, {cuts} cuts, {resets} resets, \
         {} connections through the proxy, 1 master restart",
        proxy
            .stats()
            .connections
            .load(std::sync::atomic::Ordering::Relaxed)
    );
    println!(
        "re-done: {:.1}% of the image's samples rendered twice and dropped ({} duplicate, \
         {} stale blocks), plus the unfinished rows of {} leases lost with their worker or \
         connection; at the restart {} blocks recovered from disk ({:.1}% of the samples), \
         {} buckets in flight ({:.1}%): {:.1}% rendered again, {} blocks delivered by the \
         workers that held them",
        pct(r.samples_dropped),
        done.duplicates,
        r.blocks_stale,
        done.reassigned,
        r.blocks_recovered,
        pct(r.samples_recovered),
        r.in_flight,
        pct(r.samples_in_flight),
        pct(r.samples_rerendered),
        r.blocks_adopted
    );
    drop(workers);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_short_chaos_run_renders_the_clean_image() {
    chaos(Run {
        resolution: (128, 128),
        spp: 64,
        buckets: 96,
        workers: 3,
        restart_at: 0.4,
        cpu_limit: 20,
        limit: Duration::from_secs(50),
        adaptive: None,
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_short_adaptive_chaos_run_resumes_its_pass_and_renders_the_clean_image() {
    chaos(Run {
        resolution: (128, 128),
        spp: 16,
        buckets: 0,
        workers: 3,
        restart_at: 0.0,
        cpu_limit: 20,
        limit: Duration::from_secs(50),
        adaptive: Some((0.1, 128)),
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "minutes of chaos; run by hand"]
async fn a_long_chaos_run_renders_the_clean_image() {
    chaos(Run {
        resolution: (256, 256),
        spp: 256,
        buckets: 400,
        workers: 4,
        restart_at: 0.5,
        cpu_limit: 20,
        limit: Duration::from_secs(900),
        adaptive: None,
    })
    .await;
}
