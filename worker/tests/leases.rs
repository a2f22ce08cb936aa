//! The worker's side of progress, shrink and cancel (protocol 2), and of holding work
//! through a lost connection or a master restart (protocol 5), against a scripted
//! master on loopback: each test says what the master sends and checks, message by
//! message, what the worker answers.

use std::sync::Arc;
use std::time::{Duration, Instant};

use futures::{SinkExt, StreamExt};
use rayfarm_core::{Bucket, PixelBlock, Rect, SampleRange, SceneDescription};
use rayfarm_protocol::{
    DEFAULT_MAX_FRAME, FrameCodec, JobId, Key, LeaseId, LeaseProgress, MasterToWorker, WorkerId,
    WorkerToMaster,
};
use rayfarm_worker::{Config, FakeRenderer, Renderer, Worker, WorkerError};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tokio_util::codec::Framed;

/// Every wait on the worker gives up after this long.
const PATIENCE: Duration = Duration::from_secs(20);

/// Busy time per sample: 8-pixel-wide, 1-sample rows take 8 ms.
const NS_PER_SAMPLE: u64 = 1_000_000;

const JOB: JobId = JobId(1);

/// The scripted master's worker key, which the worker is given.
fn key() -> Key {
    Key::from_bytes([0x5a; 32])
}

/// One worker and the master's end of its connection.
struct Script {
    listener: TcpListener,
    threads: u32,
    conn: Framed<TcpStream, FrameCodec<WorkerToMaster, MasterToWorker>>,
    description: SceneDescription,
    drain: Option<oneshot::Sender<()>>,
    handle: JoinHandle<Result<(), WorkerError>>,
    _cache: tempfile::TempDir,
}

/// A 64 × 256 film of the test scene, so buckets can be tall.
fn description() -> SceneDescription {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/testdata/sphere.pbrt");
    let mut d = rayfarm_core::parse::parse_pbrt_file(std::path::Path::new(path))
        .expect("sphere.pbrt")
        .description;
    d.film.width = 64;
    d.film.height = 256;
    d
}

/// Columns 8..16, rows `y0..y1`, sample 0 only.
fn bucket(y0: u32, y1: u32) -> Bucket {
    Bucket {
        rect: Rect {
            x0: 8,
            y0,
            x1: 16,
            y1,
        },
        samples: SampleRange { start: 0, end: 1 },
    }
}

/// What the fake renderer gives for `bucket` in one call.
fn expected(description: &SceneDescription, bucket: &Bucket) -> PixelBlock {
    FakeRenderer::default()
        .build(description, &Default::default())
        .unwrap()
        .render(bucket)
}

impl Script {
    /// Starts a worker with `threads` slow fake threads, registers it, checks its first
    /// request and sends it the job.
    async fn start(threads: usize) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let cache = tempfile::tempdir().unwrap();
        let mut cfg = Config::new(listener.local_addr().unwrap().to_string(), cache.path());
        cfg.threads = threads;
        cfg.progress_interval = Duration::from_millis(20);
        cfg.backoff_min = Duration::from_millis(20);
        cfg.key = Some(key());
        // The scripted master speaks plain TCP: what it checks is past the link.
        cfg.insecure_plaintext = true;
        let renderer = Arc::new(FakeRenderer {
            ns_per_sample: NS_PER_SAMPLE,
        });
        let (tx, rx) = oneshot::channel::<()>();
        let handle = tokio::spawn(Worker::new(cfg, renderer).run(async {
            let _ = rx.await;
        }));
        let conn = accept(&listener).await;
        let mut s = Self {
            listener,
            threads: threads as u32,
            conn,
            description: description(),
            drain: Some(tx),
            handle,
            _cache: cache,
        };
        s.register().await;
        s
    }

    /// Registers the worker on `self.conn`, checks its first request, sends the job.
    async fn register(&mut self) {
        self.welcome(1).await;
        self.expect_request(self.threads + 1).await;
        self.send_job().await;
    }

    /// Answers the worker's `Register` as master incarnation `epoch`.
    async fn welcome(&mut self, epoch: u64) {
        assert!(matches!(self.next().await, WorkerToMaster::Register(_)));
        self.send(MasterToWorker::Registered {
            worker: WorkerId(epoch),
            heartbeat_ms: 60_000,
            epoch,
        })
        .await;
    }

    async fn send_job(&mut self) {
        let description = Box::new(self.description.clone());
        self.send(MasterToWorker::Job {
            job: JOB,
            description,
        })
        .await;
    }

    async fn send(&mut self, msg: MasterToWorker) {
        self.conn.send(msg).await.expect("the worker is connected");
    }

    async fn assign(&mut self, lease: u64, bucket: Bucket) {
        self.send(MasterToWorker::Assign {
            lease: LeaseId(lease),
            job: JOB,
            bucket,
        })
        .await;
    }

    /// The next message, progress reports and heartbeats included.
    async fn next_any(&mut self) -> WorkerToMaster {
        tokio::time::timeout(PATIENCE, self.conn.next())
            .await
            .expect("the worker says something")
            .expect("the worker stays connected")
            .unwrap()
    }

    /// The next message other than progress reports and heartbeats.
    async fn next(&mut self) -> WorkerToMaster {
        loop {
            match self.next_any().await {
                WorkerToMaster::Progress { .. } | WorkerToMaster::Heartbeat(_) => {}
                m => return m,
            }
        }
    }

    /// A finished bucket: the worker asks for the next one first, then sends the block,
    /// which the master acknowledges.
    async fn block(&mut self) -> (LeaseId, PixelBlock) {
        self.expect_request(1).await;
        let (lease, block) = block_done(self.next().await);
        self.ack(1, lease).await;
        (lease, block)
    }

    async fn ack(&mut self, epoch: u64, lease: LeaseId) {
        self.send(MasterToWorker::BlockAck { epoch, lease }).await;
    }

    async fn expect_request(&mut self, count: u32) {
        let m = self.next().await;
        assert_eq!(m, WorkerToMaster::Request { count });
    }

    /// Waits for a progress report for which `pred` holds; returns its leases.
    async fn progress_until(
        &mut self,
        pred: impl Fn(&[LeaseProgress]) -> bool,
    ) -> Vec<LeaseProgress> {
        loop {
            match self.next_any().await {
                WorkerToMaster::Progress { leases } if pred(&leases) => return leases,
                WorkerToMaster::Progress { .. } | WorkerToMaster::Heartbeat(_) => {}
                m => panic!("unexpected {m:?} while waiting for progress"),
            }
        }
    }

    /// Waits until `lease` is on a render thread with at least `rows` rows done; returns
    /// the rows done then.
    async fn running(&mut self, lease: u64, rows: u32) -> u32 {
        let leases = self
            .progress_until(|ls| {
                ls.iter()
                    .any(|p| p.lease == LeaseId(lease) && p.started && p.rows_done >= rows)
            })
            .await;
        leases
            .iter()
            .find(|p| p.lease == LeaseId(lease))
            .unwrap()
            .rows_done
    }

    /// Asserts nothing but progress and heartbeats arrives for `quiet`.
    async fn expect_silence(&mut self, quiet: Duration) {
        let until = Instant::now() + quiet;
        while let Ok(m) = tokio::time::timeout_at(until.into(), self.conn.next()).await {
            match m.expect("the worker stays connected").unwrap() {
                WorkerToMaster::Progress { .. } | WorkerToMaster::Heartbeat(_) => {}
                m => panic!("unexpected {m:?}"),
            }
        }
    }

    /// Asserts nothing but heartbeats arrives for `quiet`: no lease is held.
    async fn expect_idle(&mut self, quiet: Duration) {
        let until = Instant::now() + quiet;
        while let Ok(m) = tokio::time::timeout_at(until.into(), self.conn.next()).await {
            let m = m.expect("the worker stays connected").unwrap();
            assert!(matches!(m, WorkerToMaster::Heartbeat(_)), "{m:?}");
        }
    }

    /// Drains the worker and waits for its goodbye and exit.
    async fn finish(mut self) {
        let _ = self.drain.take().unwrap().send(());
        assert_eq!(self.next().await, WorkerToMaster::Goodbye);
        tokio::time::timeout(PATIENCE, self.handle)
            .await
            .expect("the worker exits")
            .unwrap()
            .unwrap();
    }
}

/// Accepts the worker's connection and welcomes it.
async fn accept(
    listener: &TcpListener,
) -> Framed<TcpStream, FrameCodec<WorkerToMaster, MasterToWorker>> {
    let (socket, _) = tokio::time::timeout(PATIENCE, listener.accept())
        .await
        .expect("the worker connects")
        .unwrap();
    let (hs, _hello) = rayfarm_protocol::handshake::admit(socket, |_| key())
        .await
        .expect("the worker proves the key");
    hs.map_codec(|_| FrameCodec::new(DEFAULT_MAX_FRAME))
}

fn block_done(m: WorkerToMaster) -> (LeaseId, PixelBlock) {
    match m {
        WorkerToMaster::BlockDone { lease, block, .. } => (lease, block),
        m => panic!("expected a block, got {m:?}"),
    }
}

#[tokio::test]
async fn progress_reports_every_held_lease_and_stops_when_none_is_held() {
    let mut s = Script::start(1).await;
    s.assign(1, bucket(0, 30)).await;
    s.assign(2, bucket(30, 32)).await;
    let first = s.running(1, 1).await;
    let leases = s
        .progress_until(|ls| ls.len() == 2 && ls[0].rows_done > first)
        .await;
    assert!(leases[0].started && leases[0].rows_done < 30, "{leases:?}");
    assert_eq!(
        leases[1],
        LeaseProgress {
            lease: LeaseId(2),
            started: false,
            rows_done: 0
        }
    );
    assert_eq!(s.block().await.0, LeaseId(1));
    assert_eq!(s.block().await.0, LeaseId(2));
    // Nothing held: no more progress reports (their interval is 20 ms).
    s.expect_idle(Duration::from_millis(200)).await;
    s.finish().await;
}

#[tokio::test]
async fn shrink_of_a_running_bucket_answers_first_then_sends_only_the_kept_rows() {
    let mut s = Script::start(1).await;
    let full = bucket(10, 210);
    s.assign(1, full).await;
    s.running(1, 1).await;
    s.send(MasterToWorker::Shrink {
        lease: LeaseId(1),
        rows_end: 60,
    })
    .await;
    let WorkerToMaster::Shrunk { lease, rows_end } = s.next().await else {
        panic!("Shrunk must come first");
    };
    assert_eq!(lease, LeaseId(1));
    // The thread was near row 11 with ~400 ms of rows to go before row 60.
    assert!((60..210).contains(&rows_end), "stops at {rows_end}");
    let (lease, block) = s.block().await;
    assert_eq!(lease, LeaseId(1));
    let kept = Bucket {
        rect: Rect {
            y1: rows_end,
            ..full.rect
        },
        ..full
    };
    assert_eq!(block, expected(&s.description, &kept));
    s.finish().await;
}

#[tokio::test]
async fn shrink_above_the_running_row_finishes_that_row_and_stops() {
    let mut s = Script::start(1).await;
    let full = bucket(0, 100);
    s.assign(1, full).await;
    let seen = s.running(1, 3).await;
    s.send(MasterToWorker::Shrink {
        lease: LeaseId(1),
        rows_end: 1,
    })
    .await;
    let WorkerToMaster::Shrunk { rows_end, .. } = s.next().await else {
        panic!("Shrunk must come first");
    };
    // Row `seen` (at least) was started when the shrink arrived: it is finished.
    assert!(
        rows_end > seen && rows_end < 100,
        "{seen} rows seen, stops at {rows_end}"
    );
    let (_, block) = s.block().await;
    assert_eq!(block.bucket.rect.y1, rows_end);
    assert_eq!(block.pixels.len() as u32, rows_end * 8);
    s.finish().await;
}

#[tokio::test]
async fn shrink_of_a_queued_bucket_answers_its_first_row_drops_it_and_frees_its_slot() {
    let mut s = Script::start(1).await;
    s.assign(1, bucket(0, 30)).await;
    s.assign(2, bucket(100, 110)).await;
    s.running(1, 1).await;
    s.send(MasterToWorker::Shrink {
        lease: LeaseId(2),
        rows_end: 105,
    })
    .await;
    assert_eq!(
        s.next().await,
        WorkerToMaster::Shrunk {
            lease: LeaseId(2),
            rows_end: 100
        }
    );
    s.expect_request(1).await;
    assert_eq!(s.block().await.0, LeaseId(1));
    // Lease 2 would take 80 ms on the now idle thread.
    s.expect_silence(Duration::from_millis(300)).await;
    s.finish().await;
}

#[tokio::test]
async fn shrink_of_a_finished_lease_answers_where_its_block_ended() {
    let mut s = Script::start(1).await;
    s.assign(1, bucket(0, 4)).await;
    assert_eq!(s.block().await.0, LeaseId(1));
    s.send(MasterToWorker::Shrink {
        lease: LeaseId(1),
        rows_end: 2,
    })
    .await;
    assert_eq!(
        s.next().await,
        WorkerToMaster::Shrunk {
            lease: LeaseId(1),
            rows_end: 4
        }
    );
    // A lease it never held gets no answer.
    s.send(MasterToWorker::Shrink {
        lease: LeaseId(99),
        rows_end: 2,
    })
    .await;
    s.expect_silence(Duration::from_millis(100)).await;
    s.finish().await;
}

#[tokio::test]
async fn cancel_of_queued_and_running_buckets_sends_nothing_and_frees_their_slots() {
    let mut s = Script::start(1).await;
    // 200 rows: 1.6 s if it were not abandoned.
    s.assign(1, bucket(0, 200)).await;
    s.assign(2, bucket(200, 210)).await;
    s.running(1, 1).await;
    s.send(MasterToWorker::Cancel { lease: LeaseId(2) }).await;
    s.expect_request(1).await;
    let cancelled = Instant::now();
    s.send(MasterToWorker::Cancel { lease: LeaseId(1) }).await;
    s.expect_request(1).await;
    // The one thread is free again at the next row: a new bucket comes back soon.
    s.assign(3, bucket(0, 1)).await;
    assert_eq!(s.block().await.0, LeaseId(3));
    let t = cancelled.elapsed();
    assert!(t < Duration::from_millis(1000), "lease 3 waited {t:?}");
    s.expect_silence(Duration::from_millis(300)).await;
    s.finish().await;
}

#[tokio::test]
async fn a_lost_connection_keeps_rendering_and_delivers_the_block_until_acknowledged() {
    let mut s = Script::start(1).await;
    let b = bucket(0, 40);
    s.assign(1, b).await;
    s.running(1, 1).await;
    let _ = s.conn.close().await;
    // The master comes back restarted (incarnation 2): the thread still holds lease 1
    // of incarnation 1, so the worker asks for one slot, not two.
    s.conn = accept(&s.listener).await;
    s.welcome(2).await;
    s.expect_request(1).await;
    s.expect_request(1).await;
    let m = s.next().await;
    let WorkerToMaster::BlockDone {
        lease,
        epoch,
        job,
        block,
        ..
    } = m
    else {
        panic!("expected the held block, got {m:?}");
    };
    assert_eq!((lease, epoch, job), (LeaseId(1), 1, JOB));
    assert_eq!(
        block,
        expected(&s.description, &b),
        "rendered whole, not abandoned"
    );
    // Not acknowledged: the next connection gets it again, before anything else.
    let _ = s.conn.close().await;
    s.conn = accept(&s.listener).await;
    s.welcome(3).await;
    assert_eq!(block_done(s.next().await), (LeaseId(1), block));
    s.expect_request(2).await;
    s.ack(1, LeaseId(1)).await;
    // Acknowledged: the connection after that starts clean.
    let _ = s.conn.close().await;
    s.conn = accept(&s.listener).await;
    s.welcome(4).await;
    s.expect_request(2).await;
    s.send_job().await;
    s.assign(2, bucket(0, 1)).await;
    assert_eq!(s.block().await.0, LeaseId(2));
    s.expect_silence(Duration::from_millis(100)).await;
    s.finish().await;
}

#[tokio::test]
async fn leases_waiting_for_their_scene_report_queued_and_shrink_or_cancel_to_nothing() {
    let mut s = Script::start(1).await;
    // A second job whose one asset never comes: its buckets wait for the scene.
    let mut waiting = s.description.clone();
    let asset = rayfarm_core::AssetId::of(b"never sent");
    waiting.assets = vec![asset];
    let job = JobId(2);
    s.send(MasterToWorker::Job {
        job,
        description: Box::new(waiting),
    })
    .await;
    assert_eq!(
        s.next().await,
        WorkerToMaster::AssetRequest {
            job,
            ids: vec![asset]
        }
    );
    for lease in [1, 2] {
        s.send(MasterToWorker::Assign {
            lease: LeaseId(lease),
            job,
            bucket: bucket(40, 50),
        })
        .await;
    }
    let leases = s.progress_until(|ls| ls.len() == 2).await;
    assert!(
        leases.iter().all(|p| !p.started && p.rows_done == 0),
        "{leases:?}"
    );
    s.send(MasterToWorker::Shrink {
        lease: LeaseId(1),
        rows_end: 45,
    })
    .await;
    assert_eq!(
        s.next().await,
        WorkerToMaster::Shrunk {
            lease: LeaseId(1),
            rows_end: 40
        }
    );
    s.expect_request(1).await;
    s.send(MasterToWorker::Cancel { lease: LeaseId(2) }).await;
    s.expect_request(1).await;
    // Nothing is held now: no progress reports, no blocks.
    s.expect_idle(Duration::from_millis(150)).await;
    s.finish().await;
}

/// The next message on `conn` other than progress reports and heartbeats.
async fn next_msg(
    conn: &mut Framed<TcpStream, FrameCodec<WorkerToMaster, MasterToWorker>>,
) -> WorkerToMaster {
    loop {
        let m = tokio::time::timeout(PATIENCE, conn.next())
            .await
            .expect("the worker says something")
            .expect("the worker stays connected")
            .unwrap();
        if !matches!(
            m,
            WorkerToMaster::Progress { .. } | WorkerToMaster::Heartbeat(_)
        ) {
            return m;
        }
    }
}

/// Waits until `pred` holds for the `.blk` files in `dir`.
async fn spilled_until(dir: &std::path::Path, pred: impl Fn(usize) -> bool) {
    let start = Instant::now();
    loop {
        let n = std::fs::read_dir(dir).map_or(0, |d| {
            d.filter_map(Result::ok)
                .filter(|e| e.path().extension().is_some_and(|x| x == "blk"))
                .count()
        });
        if pred(n) {
            return;
        }
        assert!(
            start.elapsed() < PATIENCE,
            "{n} spilled blocks in {}",
            dir.display()
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[tokio::test]
async fn a_block_finished_offline_is_spilled_and_delivered_by_the_next_worker_on_that_cache() {
    let cache = tempfile::tempdir().unwrap();
    let start = |addr: String| {
        let mut cfg = Config::new(addr, cache.path());
        cfg.threads = 1;
        cfg.backoff_min = Duration::from_millis(20);
        cfg.backoff_max = Duration::from_millis(100);
        // Spill every block held offline, however small.
        cfg.spill_over = 0;
        cfg.key = Some(key());
        // The scripted master speaks plain TCP: what it checks is past the link.
        cfg.insecure_plaintext = true;
        let renderer = Arc::new(FakeRenderer {
            ns_per_sample: NS_PER_SAMPLE,
        });
        tokio::spawn(Worker::new(cfg, renderer).run(std::future::pending()))
    };
    let d = description();
    let b = bucket(0, 20);
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let first = start(listener.local_addr().unwrap().to_string());
    let mut conn = accept(&listener).await;
    assert!(matches!(
        next_msg(&mut conn).await,
        WorkerToMaster::Register(_)
    ));
    for m in [
        MasterToWorker::Registered {
            worker: WorkerId(1),
            heartbeat_ms: 60_000,
            epoch: 1,
        },
        MasterToWorker::Job {
            job: JOB,
            description: Box::new(d.clone()),
        },
        MasterToWorker::Assign {
            lease: LeaseId(1),
            job: JOB,
            bucket: b,
        },
    ] {
        conn.send(m).await.unwrap();
    }
    assert_eq!(
        next_msg(&mut conn).await,
        WorkerToMaster::Request { count: 2 }
    );
    // Once the bucket is on the render thread, the master goes away for good: the block
    // is finished with no one to take it.
    loop {
        let m = tokio::time::timeout(PATIENCE, conn.next()).await.unwrap();
        if let Some(Ok(WorkerToMaster::Progress { leases })) = m
            && leases.iter().any(|p| p.started)
        {
            break;
        }
    }
    drop((conn, listener));
    let held = cache.path().join("held");
    spilled_until(&held, |n| n == 1).await;
    // The worker dies; another starts on the same cache dir, for a new master.
    first.abort();
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let second = start(listener.local_addr().unwrap().to_string());
    let mut conn = accept(&listener).await;
    assert!(matches!(
        next_msg(&mut conn).await,
        WorkerToMaster::Register(_)
    ));
    conn.send(MasterToWorker::Registered {
        worker: WorkerId(1),
        heartbeat_ms: 60_000,
        epoch: 2,
    })
    .await
    .unwrap();
    let m = next_msg(&mut conn).await;
    let WorkerToMaster::BlockDone {
        lease,
        epoch,
        job,
        block,
        ..
    } = m
    else {
        panic!("expected the spilled block, got {m:?}");
    };
    assert_eq!((lease, epoch, job), (LeaseId(1), 1, JOB));
    assert_eq!(block, expected(&d, &b));
    assert_eq!(
        next_msg(&mut conn).await,
        WorkerToMaster::Request { count: 2 }
    );
    conn.send(MasterToWorker::BlockAck {
        epoch: 1,
        lease: LeaseId(1),
    })
    .await
    .unwrap();
    spilled_until(&held, |n| n == 0).await;
    second.abort();
}
