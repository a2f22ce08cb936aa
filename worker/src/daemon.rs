//! The worker daemon: connect, register, pull buckets, render, stream blocks back.
//!
//! A small state machine in the manner of Flamenco's worker: **offline** (connecting,
//! with backoff between tries; here), **awake** (a session with the master, in
//! `session`: keeps `threads + 1` buckets in flight, builds each job's scene once,
//! fetches missing assets by hash into the on-disk cache, reports progress, shrinks and
//! cancels buckets on request) and **draining** (after SIGTERM/SIGINT: hands back
//! queued buckets, finishes those on the render threads, waits a little for the
//! acknowledgement of its last blocks, says goodbye). A version mismatch or a bad
//! key is the one error that ends the daemon: retrying cannot fix it.
//!
//! Losing the master does not stop the work: what the render threads hold goes on
//! rendering while the daemon is offline, and the finished blocks are kept (large
//! ones on disk) until a master acknowledges them — the same one after a network cut,
//! or a restarted one on the same address ([`crate::holdings`] has the details).

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use tokio::net::TcpStream;
use tokio::sync::{mpsc, watch};

use crate::cache::AssetCache;
use crate::holdings::Holdings;
use crate::pool::Pool;
use crate::render::Renderer;
use crate::session::{End, Session};
use crate::sysreport::SysProbe;

/// How a worker runs.
#[derive(Clone, Debug)]
pub struct Config {
    /// `HOST:PORT` of the master.
    pub master: String,
    /// Render threads.
    pub threads: usize,
    /// Display name (empty: the host name).
    pub name: String,
    /// Where assets are cached by hash.
    pub cache_dir: PathBuf,
    /// First wait before reconnecting; doubles per failed try up to `backoff_max`.
    pub backoff_min: Duration,
    /// Longest wait between reconnection tries.
    pub backoff_max: Duration,
    /// How often to send `Progress` while holding a lease.
    pub progress_interval: Duration,
    /// Percent of the time each render thread may be busy, 1–100: after each row it
    /// sleeps so that busy / (busy + sleep) = `cpu_limit` / 100.
    pub cpu_limit: u32,
    /// Unacknowledged blocks larger than this many bytes (in memory) are spilled to
    /// `cache_dir/held/` while the master is unreachable.
    pub spill_over: usize,
    /// The master's worker key (its `worker.key`); without one the daemon stops at the
    /// first handshake, saying so.
    pub key: Option<rayfarm_protocol::Key>,
    /// TLS to the master whose certificate has this fingerprint (its `tls.pin`); `None`:
    /// plain TCP.
    pub tls_pin: Option<rayfarm_protocol::tls::Pin>,
}

impl Config {
    /// Defaults: all cores, unlimited, 250 ms to 10 s backoff, progress every 100 ms (the simulator models the same).
    pub fn new(master: impl Into<String>, cache_dir: impl Into<PathBuf>) -> Self {
        Self {
            master: master.into(),
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            name: String::new(),
            cache_dir: cache_dir.into(),
            backoff_min: Duration::from_millis(250),
            backoff_max: Duration::from_secs(10),
            progress_interval: Duration::from_millis(100),
            cpu_limit: 100,
            spill_over: 1 << 20,
            key: None,
            tls_pin: None,
        }
    }
}

/// Counters a caller (the demo, a test, a benchmark) can read while the worker runs.
#[derive(Debug, Default)]
pub struct Stats {
    /// Blocks sent to the master.
    pub blocks_sent: AtomicU64,
    /// Samples in those blocks.
    pub samples_sent: AtomicU64,
    /// Bytes written to master connections.
    pub bytes_sent: AtomicU64,
    /// Bytes read from master connections.
    pub bytes_received: AtomicU64,
    /// Asset bytes received (mesh bytes not found in the cache).
    pub asset_bytes_received: AtomicU64,
    /// Nanoseconds from `run` to the first block sent; 0 until then.
    pub first_block_ns: AtomicU64,
    /// Sessions established with a master.
    pub sessions: AtomicU64,
    /// Blocks sent again on a later connection (held while the master was unreachable
    /// or before it acknowledged them).
    pub blocks_resent: AtomicU64,
    /// Blocks finished while no master was connected.
    pub blocks_offline: AtomicU64,
}

/// Why the daemon stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// The master refused us, or we refused it: a version mismatch naming both versions,
    /// a bad or missing key (`the master refused: bad key for role worker`), or a master
    /// that does not hold the key.
    #[error("{0}")]
    Refused(String),
    /// The cache directory could not be created.
    #[error("cache dir {path}: {source}")]
    Cache {
        /// The directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// A worker daemon, ready to run.
pub struct Worker {
    pub(crate) config: Config,
    pub(crate) renderer: Arc<dyn Renderer>,
    pub(crate) stats: Arc<Stats>,
}

impl std::fmt::Debug for Worker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Worker")
            .field("config", &self.config)
            .finish()
    }
}

impl Worker {
    /// A worker for `config` rendering with `renderer`.
    pub fn new(config: Config, renderer: Arc<dyn Renderer>) -> Self {
        Self {
            config,
            renderer,
            stats: Arc::default(),
        }
    }

    /// Live counters.
    pub fn stats(&self) -> Arc<Stats> {
        self.stats.clone()
    }

    /// Runs until `shutdown` resolves (then drains and returns `Ok`) or a version
    /// mismatch (`Err`). Survives the master going away by reconnecting.
    pub async fn run(
        self,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> Result<(), WorkerError> {
        let start = Instant::now();
        let cache =
            AssetCache::open(&self.config.cache_dir).map_err(|source| WorkerError::Cache {
                path: self.config.cache_dir.clone(),
                source,
            })?;
        let (drain_tx, mut drain) = watch::channel(false);
        tokio::spawn(async move {
            shutdown.await;
            let _ = drain_tx.send(true);
        });
        let (done_tx, mut done_rx) = mpsc::unbounded_channel();
        let pool = Pool::new(
            self.config.threads,
            self.config.cpu_limit.clamp(1, 100),
            done_tx,
        );
        let spill_dir = self.config.cache_dir.join("held");
        let mut held =
            Holdings::open(spill_dir.clone(), self.config.spill_over).map_err(|source| {
                WorkerError::Cache {
                    path: spill_dir,
                    source,
                }
            })?;
        let mut probe = SysProbe::new();
        let mut backoff = self.config.backoff_min;
        let mut session_no = 0u64;
        // Offline, finished blocks are kept for the next master (large ones on disk).
        let offline = |held: &mut Holdings, done| {
            if held.finish(done).is_some() {
                self.stats.blocks_offline.fetch_add(1, Ordering::Relaxed);
                held.spill_large();
            }
        };
        loop {
            if *drain.borrow() {
                return Ok(());
            }
            let connect = tokio::time::timeout(
                Duration::from_secs(5),
                TcpStream::connect(&self.config.master),
            );
            tokio::pin!(connect);
            let attempt = loop {
                tokio::select! {
                    r = &mut connect => break r.map_err(|_| "connect timed out".to_string()).and_then(|r| r.map_err(|e| e.to_string())),
                    Some(done) = done_rx.recv() => offline(&mut held, done),
                    _ = drain.changed() => return Ok(()),
                }
            };
            match attempt {
                Ok(socket) => {
                    session_no += 1;
                    let mut s = Session::new(session_no, &self, &cache, &pool, start, &mut held);
                    match s.run(socket, &mut probe, &mut done_rx, &mut drain).await {
                        Ok(End::Drained) => return Ok(()),
                        Ok(End::Lost(why)) => {
                            tracing::warn!(master = %self.config.master, held = held.unacked(), "connection lost: {why}");
                            backoff = self.config.backoff_min;
                        }
                        Err(e) => return Err(e),
                    }
                    // The leases on the threads and in the queue go on rendering.
                    held.went_offline();
                }
                Err(e) => {
                    tracing::info!(master = %self.config.master, "cannot connect: {e}; retrying in {backoff:?}")
                }
            }
            let sleep = tokio::time::sleep(backoff);
            tokio::pin!(sleep);
            loop {
                tokio::select! {
                    _ = &mut sleep => break,
                    Some(done) = done_rx.recv() => offline(&mut held, done),
                    _ = drain.changed() => return Ok(()),
                }
            }
            backoff = (backoff * 2).min(self.config.backoff_max);
        }
    }
}
