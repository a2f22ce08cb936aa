//! The master daemon's network side: accept, handshake, hand each connection to its
//! role's handler, and stop when the shutdown future resolves.
//!
//! `run(listener, config, shutdown)` is what the binary calls with `ctrl_c()` and what
//! the tests call with their own future on `127.0.0.1:0`. Connections are capped by a
//! semaphore; a connection that breaks the protocol is closed alone.

use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures::{SinkExt, StreamExt};
use rayfarm_protocol::handshake::check_versions;
use rayfarm_protocol::{DEFAULT_MAX_FRAME, FrameCodec, Hello, HelloReply, Role};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Semaphore, watch};
use tokio_util::codec::Framed;

use crate::state::State;
use crate::validate::Limits;
use crate::{client_conn, output, worker_conn};

/// How the master runs.
#[derive(Clone, Debug)]
pub struct Config {
    /// Where `JOB.exr` and `JOB.png` are written. Created if missing.
    pub data_dir: PathBuf,
    /// How often workers heartbeat; leases expire after three missed beats.
    pub heartbeat: Duration,
    /// Largest frame accepted from any peer.
    pub max_frame: usize,
    /// Most simultaneous connections (workers and clients together).
    pub max_connections: usize,
    /// Bounds on submissions.
    pub limits: Limits,
    /// Scheduling policy ([`crate::scheduler::POLICIES`]); unknown names fall back to the
    /// default, with a warning.
    pub policy: String,
    /// When the job state in the data dir is checkpointed and compacted.
    pub durability: crate::durable::Durability,
}

impl Config {
    /// Defaults for a data dir: 2 s heartbeats, 256 MiB frames, 256 connections, the
    /// default policy.
    pub fn new(data_dir: impl Into<PathBuf>) -> Self {
        Self {
            data_dir: data_dir.into(),
            heartbeat: Duration::from_secs(2),
            max_frame: DEFAULT_MAX_FRAME,
            max_connections: 256,
            limits: Limits::default(),
            policy: crate::scheduler::POLICIES[0].to_owned(),
            durability: Default::default(),
        }
    }
}

/// A running (or ready) master: its state, shared with every connection.
#[derive(Clone)]
pub struct Master {
    pub(crate) shared: Arc<Shared>,
}

pub(crate) struct Shared {
    pub(crate) state: Mutex<State>,
    pub(crate) config: Config,
    /// Flips to true when the master stops; connection tasks watch it.
    pub(crate) stop: watch::Sender<bool>,
}

impl Shared {
    /// Locks the state. A poisoned lock means a bug panicked mid-event; the state
    /// may be inconsistent, so crash loudly rather than serve it.
    pub(crate) fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().expect("master state lock poisoned")
    }

    /// Writes the images of jobs whose last bucket merged, off the async threads.
    pub(crate) fn write_finished(self: &Arc<Self>) {
        let jobs: Vec<_> = std::mem::take(&mut self.lock().to_write);
        for job in jobs {
            let (film, attrs) = {
                let st = self.lock();
                let j = &st.jobs[&job];
                let (c, _) = st.counters(job).unwrap_or_default();
                let mut attrs = vec![
                    ("rayfarm.job".into(), job.to_string()),
                    ("rayfarm.scene".into(), j.name.clone()),
                    ("rayfarm.split".into(), j.split.to_string()),
                    ("rayfarm.buckets".into(), j.buckets.to_string()),
                    ("rayfarm.reassigned".into(), c.reassigned.to_string()),
                ];
                if let Some(p) = j.adaptive.as_ref().map(|p| p.progress()) {
                    attrs.extend([
                        ("rayfarm.target_error".into(), p.target_error.to_string()),
                        ("rayfarm.max_spp".into(), p.max_spp.to_string()),
                        ("rayfarm.passes".into(), p.pass.to_string()),
                        (
                            "rayfarm.tiles_converged".into(),
                            format!("{}/{}", p.converged, p.tiles),
                        ),
                    ]);
                }
                (j.film.clone(), attrs)
            };
            let shared = self.clone();
            let (exr, png) = output::paths(&self.config.data_dir, job);
            let writer = self.lock().writer();
            tokio::task::spawn_blocking(move || {
                // Every block of the image on disk first: a job is done only once its
                // progress would survive a crash.
                if let Some(w) = writer {
                    w.flush();
                }
                let result = output::write(&exr, &png, &film, attrs);
                match &result {
                    Ok(()) => tracing::info!(%job, path = %exr.display(), "job done"),
                    Err(e) => tracing::error!(%job, "{e}"),
                }
                shared.lock().images_written(job, result);
            });
        }
    }
}

impl Master {
    /// A master for `config`; creates the data dir, or resumes the jobs a previous
    /// master left in it.
    pub fn new(config: Config) -> std::io::Result<Self> {
        std::fs::create_dir_all(&config.data_dir)?;
        let state = State::open(
            config.heartbeat,
            &config.policy,
            &config.data_dir,
            config.durability,
        )
        .map_err(std::io::Error::other)?;
        Ok(Self {
            shared: Arc::new(Shared {
                state: Mutex::new(state),
                config,
                stop: watch::channel(false).0,
            }),
        })
    }

    /// Serves `listener` until `shutdown` resolves, then closes every connection.
    pub async fn run(&self, listener: TcpListener, shutdown: impl Future) -> std::io::Result<()> {
        let limit = Arc::new(Semaphore::new(self.shared.config.max_connections));
        let ticker = tokio::spawn(tick_loop(self.shared.clone()));
        tokio::pin!(shutdown);
        let result = loop {
            let permit = tokio::select! {
                p = limit.clone().acquire_owned() => p.expect("semaphore never closed"),
                _ = &mut shutdown => break Ok(()),
            };
            let (socket, peer) = tokio::select! {
                r = listener.accept() => match r {
                    Ok(x) => x,
                    Err(e) => {
                        // Out of descriptors and the like: back off, do not die.
                        tracing::warn!("accept: {e}");
                        tokio::time::sleep(Duration::from_millis(100)).await;
                        continue;
                    }
                },
                _ = &mut shutdown => break Ok(()),
            };
            let _ = socket.set_nodelay(true);
            let shared = self.shared.clone();
            tokio::spawn(async move {
                if let Err(e) = serve(shared, socket).await {
                    tracing::info!(%peer, "connection closed: {e}");
                }
                drop(permit);
            });
        };
        let _ = self.shared.stop.send(true);
        ticker.abort();
        // What was journalled goes to disk before the master says it stopped.
        let writer = self.shared.lock().writer();
        if let Some(w) = writer {
            let _ = tokio::task::spawn_blocking(move || w.flush()).await;
        }
        result
    }

    /// The farm's status, as `rayfarm status` sees it.
    pub fn status(&self) -> rayfarm_protocol::StatusReport {
        self.shared.lock().status()
    }

    /// A copy of a job's film (finished or not).
    pub fn film(&self, job: rayfarm_protocol::JobId) -> Option<rayfarm_core::Film> {
        self.shared.lock().jobs.get(&job).map(|j| j.film.clone())
    }

    /// A job's counters and how often each bucket was merged.
    pub fn counters(
        &self,
        job: rayfarm_protocol::JobId,
    ) -> Option<(crate::scheduler::JobCounters, Vec<u32>)> {
        self.shared.lock().counters(job)
    }
}

async fn tick_loop(shared: Arc<Shared>) {
    let mut every = tokio::time::interval(shared.config.heartbeat / 4);
    loop {
        every.tick().await;
        shared.lock().tick();
        shared.write_finished();
    }
}

/// Handshake, then the role's handler.
async fn serve(shared: Arc<Shared>, socket: TcpStream) -> Result<(), String> {
    let max = shared.config.max_frame;
    let mut framed = Framed::new(socket, FrameCodec::<Hello, HelloReply>::new(max));
    let hello = tokio::time::timeout(Duration::from_secs(10), framed.next())
        .await
        .map_err(|_| "no hello within 10 s".to_string())?
        .ok_or("closed before hello")?
        .map_err(|e| e.to_string())?;
    if let Err(mismatch) =
        check_versions("master", hello.role.word(), hello.protocol, &hello.renderer)
    {
        let reason = mismatch.to_string();
        tracing::warn!(name = %hello.name, "refused: {reason}");
        let _ = framed
            .send(HelloReply::Refused {
                reason: reason.clone(),
            })
            .await;
        return Err(reason);
    }
    framed
        .send(HelloReply::welcome())
        .await
        .map_err(|e| e.to_string())?;
    match hello.role {
        Role::Worker => {
            worker_conn::serve(shared, framed.map_codec(|_| FrameCodec::new(max)), hello).await
        }
        Role::Client => {
            client_conn::serve(shared, framed.map_codec(|_| FrameCodec::new(max))).await
        }
    }
}
