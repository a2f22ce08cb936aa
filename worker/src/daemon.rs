//! The worker daemon: connect, register, pull buckets, render, stream blocks back.
//!
//! A small state machine in the manner of Flamenco's worker: **offline** (connecting,
//! with backoff between tries; here), **awake** (a session with the master, in
//! `session`: keeps `threads + 1` buckets in flight, builds each job's scene once,
//! fetches missing assets by hash into the on-disk cache, reports progress, shrinks and
//! cancels buckets on request) and **draining** (after SIGTERM/SIGINT: hands back
//! queued buckets, finishes those on the render threads, waits a little for the
//! acknowledgement of its last blocks, says goodbye). While awake it may be **paused**
//! by good manners (a task here looks at the machine through [`crate::activity`] and
//! asks [`crate::manners`]): the session hands back every lease and asks for nothing
//! until it resumes. A version mismatch or a bad key is the one error that ends the
//! daemon: retrying cannot fix it.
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

use crate::activity::{Activity, MachineActivity};
use crate::cache::AssetCache;
use crate::holdings::Holdings;
use crate::manners::{Manners, MannersConfig, Observation, PauseReason};
use crate::notify::{Notice, Notifier};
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
    /// TLS to the master whose certificate has this fingerprint (its key file's pin, or
    /// its `tls.pin`). Without one the daemon stops at the first connection, saying so,
    /// unless `insecure_plaintext`.
    pub tls_pin: Option<rayfarm_protocol::tls::Pin>,
    /// Speak plain TCP, whatever the pin, to a master started with `--insecure-plaintext`.
    pub insecure_plaintext: bool,
    /// What a running worker takes without a restart (see [`Worker::live`]).
    pub live: LiveSettings,
    /// How often the worker looks at the machine's load and the clock.
    pub manners_interval: Duration,
    /// Where readiness goes (systemd); off by default.
    pub notify: Notifier,
}

/// The settings a running worker applies when they change (SIGHUP).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LiveSettings {
    /// When to render and when to pause.
    pub manners: MannersConfig,
    /// Nice level for every thread (`None`: leave it).
    pub nice: Option<i32>,
    /// Most memory a scene may take here, in bytes, besides the machine's free memory.
    pub max_memory: Option<u64>,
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
            insecure_plaintext: false,
            live: LiveSettings::default(),
            manners_interval: Duration::from_secs(1),
            notify: Notifier::default(),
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
    /// a bad or missing key (`the master refused: bad key for role worker`), a master
    /// that does not hold the key, or no way to speak TLS to it (no pin, a wrong one).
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
    /// The settings in force; the manners task and sessions read them.
    pub(crate) live: Arc<watch::Sender<LiveSettings>>,
    /// `Some(why)` while the worker must not render (the manners task writes it).
    pub(crate) pause: watch::Receiver<Option<PauseReason>>,
    pause_tx: Option<watch::Sender<Option<PauseReason>>>,
    /// Where the manners task looks.
    activity: Option<Box<dyn Activity>>,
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
        let (pause_tx, pause) = watch::channel(None);
        Self {
            live: Arc::new(watch::channel(config.live.clone()).0),
            config,
            renderer,
            stats: Arc::default(),
            pause,
            pause_tx: Some(pause_tx),
            activity: None,
        }
    }

    /// Looks at `activity` instead of the machine (tests play a busy user with it).
    pub fn with_activity(mut self, activity: Box<dyn Activity>) -> Self {
        self.activity = Some(activity);
        self
    }

    /// Where to send new [`LiveSettings`] while it runs (the CLI does on SIGHUP).
    pub fn live(&self) -> Arc<watch::Sender<LiveSettings>> {
        self.live.clone()
    }

    /// Live counters.
    pub fn stats(&self) -> Arc<Stats> {
        self.stats.clone()
    }

    /// Runs until `shutdown` resolves (then drains and returns `Ok`) or a version
    /// mismatch (`Err`). Survives the master going away by reconnecting.
    pub async fn run(
        mut self,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> Result<(), WorkerError> {
        let start = Instant::now();
        let cache =
            AssetCache::open(&self.config.cache_dir).map_err(|source| WorkerError::Cache {
                path: self.config.cache_dir.clone(),
                source,
            })?;
        let (drain_tx, mut drain) = watch::channel(false);
        let notify = self.config.notify.clone();
        tokio::spawn(async move {
            shutdown.await;
            notify.tell(&[Notice::Stopping, Notice::Status("draining".into())]);
            let _ = drain_tx.send(true);
        });
        // Ended with the daemon, however it returns.
        let _tasks = AbortOnDrop(
            [
                Some(tokio::spawn(manners_task(
                    self.activity
                        .take()
                        .unwrap_or_else(|| Box::new(MachineActivity::new())),
                    self.live.subscribe(),
                    self.pause_tx.take().expect("run once"),
                    self.config.manners_interval,
                ))),
                self.config.notify.watchdog_interval().map(|every| {
                    let n = self.config.notify.clone();
                    tokio::spawn(async move {
                        let mut t = tokio::time::interval(every);
                        loop {
                            t.tick().await;
                            n.tell(&[Notice::Watchdog]);
                        }
                    })
                }),
            ]
            .into_iter()
            .flatten()
            .collect(),
        );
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

/// Aborts its tasks when dropped.
struct AbortOnDrop(Vec<tokio::task::JoinHandle<()>>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        for t in &self.0 {
            t.abort();
        }
    }
}

/// Looks at the machine every `every`, applies nice levels, and says when to pause.
async fn manners_task(
    mut activity: Box<dyn Activity>,
    mut live: watch::Receiver<LiveSettings>,
    pause: watch::Sender<Option<PauseReason>>,
    every: Duration,
) {
    let mut manners = Manners::new(live.borrow().manners.clone());
    let mut nice = None;
    let mut tick = tokio::time::interval(every.max(Duration::from_millis(1)));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let settings = live.borrow_and_update().clone();
        if settings.manners != *manners.config() {
            manners.set_config(settings.manners.clone());
        }
        if settings.nice != nice {
            nice = settings.nice;
            if let Some(n) = nice {
                match crate::activity::set_nice(n) {
                    Ok(()) => tracing::info!(nice = n, "nice level set"),
                    Err(e) => tracing::warn!(nice = n, "cannot set the nice level: {e}"),
                }
            }
        }
        let decision = manners.observe(Observation {
            now: activity.now(),
            week_minute: activity.week_minute(),
            other_load: activity.other_load(),
        });
        // Log and tell the sessions only when the decision changes between render and
        // pause (or its kind of reason): not at every look at a busy machine.
        let kind = |p: &Option<PauseReason>| p.as_ref().map(std::mem::discriminant);
        if kind(&pause.borrow()) != kind(&decision) {
            match &decision {
                Some(why) => tracing::info!("pausing: {why}"),
                None => tracing::info!("resuming"),
            }
            if pause.send(decision).is_err() {
                return;
            }
        }
    }
}
