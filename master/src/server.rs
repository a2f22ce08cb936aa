//! The master daemon's network side: accept, cap, handshake, hand each connection to
//! its role's handler, and stop when the shutdown future resolves.
//!
//! `run(listener, config, shutdown)` is what the binary calls with `ctrl_c()` and what
//! the tests call with their own future on `127.0.0.1:0`. Connections are capped per
//! address and in total: one over a cap is told so and closed. Every peer proves it
//! holds its role's key ([`crate::keys`]) before anything else is read; a connection
//! that breaks the protocol is closed alone, with a log line, and never takes the
//! master down.

use std::collections::HashMap;
use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rayfarm_protocol::frame::encode_frame;
use rayfarm_protocol::handshake::{self, HANDSHAKE_MAX_FRAME, HANDSHAKE_TIMEOUT, HandshakeError};
use rayfarm_protocol::{DEFAULT_MAX_FRAME, FrameCodec, HelloReply, Key, Role};
use tokio::io::{AsyncRead, AsyncReadExt as _, AsyncWrite, AsyncWriteExt as _};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;

use crate::keys::Keys;
use crate::state::State;
use crate::tls::MasterTls;
use crate::validate::Limits;
use crate::{client_conn, output, worker_conn};

/// What the connection handlers read and write through: plain TCP, or TLS over it.
pub(crate) use rayfarm_protocol::tls::BoxStream;

/// Refusals of connections over a cap that may be in progress at once; beyond that a
/// connection is dropped without a word, so a flood costs no more than that.
const MAX_REFUSING: usize = 64;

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
    /// Most simultaneous connections from one IP address.
    pub max_connections_per_addr: usize,
    /// Bounds on submissions.
    pub limits: Limits,
    /// Scheduling policy ([`crate::scheduler::POLICIES`]); unknown names fall back to the
    /// default, with a warning.
    pub policy: String,
    /// When the job state in the data dir is checkpointed and compacted.
    pub durability: crate::durable::Durability,
    /// Serve TLS only, with the certificate in the data dir ([`crate::tls`]); peers must
    /// be given its pin.
    pub tls: bool,
    /// Bytes of finished jobs' films kept in memory, newest first
    /// ([`crate::state::FINISHED_FILMS_BYTES`]).
    pub finished_films_bytes: u64,
    /// Distinct workers a job may fail on before it is failed
    /// ([`crate::state::DEFAULT_FAIL_AFTER_WORKERS`]).
    pub fail_after_workers: u32,
}

impl Config {
    /// Defaults for a data dir: 2 s heartbeats, 256 MiB frames, 256 connections (64 from
    /// one address), the default policy.
    pub fn new(data_dir: impl Into<PathBuf>) -> Self {
        Self {
            data_dir: data_dir.into(),
            heartbeat: Duration::from_secs(2),
            max_frame: DEFAULT_MAX_FRAME,
            max_connections: 256,
            max_connections_per_addr: 64,
            limits: Limits::default(),
            policy: crate::scheduler::POLICIES[0].to_owned(),
            durability: Default::default(),
            tls: false,
            finished_films_bytes: crate::state::FINISHED_FILMS_BYTES,
            fail_after_workers: crate::state::DEFAULT_FAIL_AFTER_WORKERS,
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
    /// The roles' keys, from the data dir.
    pub(crate) keys: Keys,
    /// With `config.tls`: the acceptor and the certificate's pin.
    tls: Option<MasterTls>,
    /// Open connections per address; the sum is the total.
    conns: Mutex<HashMap<IpAddr, usize>>,
    /// Refusals in progress (bounded by `MAX_REFUSING`).
    refusing: std::sync::atomic::AtomicUsize,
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
            let (film, attrs, estimated) = {
                let st = self.lock();
                let j = &st.jobs[&job];
                let (c, _) = st.counters(job).unwrap_or_default();
                let buckets = st.bucket_count(job).unwrap_or(j.buckets);
                let attrs = output::attributes(job, j, buckets, &c);
                (j.film.clone(), attrs, j.estimated_error)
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
                let result = output::write(&exr, &png, &film, attrs, estimated);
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
    /// A master for `config`; creates the data dir, and the role keys in it on first start,
    /// or resumes the jobs a previous master left in it.
    pub fn new(config: Config) -> std::io::Result<Self> {
        std::fs::create_dir_all(&config.data_dir)?;
        let keys = Keys::load_or_create(&config.data_dir).map_err(std::io::Error::other)?;
        let tls = match config.tls {
            true => {
                Some(MasterTls::load_or_create(&config.data_dir).map_err(std::io::Error::other)?)
            }
            false => None,
        };
        let mut state = State::open(
            config.heartbeat,
            &config.policy,
            &config.data_dir,
            config.durability,
        )
        .map_err(std::io::Error::other)?;
        state.set_finished_films_bytes(config.finished_films_bytes);
        state.set_fail_after_workers(config.fail_after_workers);
        Ok(Self {
            shared: Arc::new(Shared {
                state: Mutex::new(state),
                config,
                keys,
                tls,
                conns: Mutex::default(),
                refusing: Default::default(),
                stop: watch::channel(false).0,
            }),
        })
    }

    /// The key `role` must present (for the demo and the tests, which run master and
    /// peers in one process).
    pub fn key(&self, role: Role) -> Key {
        self.shared.keys.for_role(role).clone()
    }

    /// With TLS on, the fingerprint of the master's certificate, which peers pin (also in
    /// the data dir's `tls.pin`).
    pub fn tls_pin(&self) -> Option<rayfarm_protocol::tls::Pin> {
        self.shared.tls.as_ref().map(|t| t.pin)
    }

    /// Where `role`'s key file is: what to hand the people who run workers or the CLI.
    pub fn key_file(&self, role: Role) -> PathBuf {
        crate::keys::key_path(&self.shared.config.data_dir, role)
    }

    /// Serves `listener` until `shutdown` resolves, then closes every connection.
    pub async fn run(&self, listener: TcpListener, shutdown: impl Future) -> std::io::Result<()> {
        let ticker = tokio::spawn(tick_loop(self.shared.clone()));
        tokio::pin!(shutdown);
        let result = loop {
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
            let slot = match Slot::take(&self.shared, peer.ip()) {
                Ok(slot) => slot,
                Err(why) => {
                    refuse_over_cap(&self.shared, socket, peer, why);
                    continue;
                }
            };
            let shared = self.shared.clone();
            tokio::spawn(async move {
                if let Err(e) = serve(shared, socket, peer).await {
                    tracing::info!(%peer, "connection closed: {e}");
                }
                drop(slot);
            });
        };
        let _ = self.shared.stop.send(true);
        ticker.abort();
        // What was journalled goes to disk before the master says it stopped.
        let writer = self.shared.lock().writer();
        if let Some(w) = writer {
            let _ = tokio::task::spawn_blocking(move || w.flush()).await;
            tracing::info!("stopped; the data dir holds everything journalled");
        } else {
            tracing::info!("stopped");
        }
        result
    }

    /// The farm's status, as `rayfarm status` sees it.
    pub fn status(&self) -> rayfarm_protocol::StatusReport {
        self.shared.lock().status()
    }

    /// A copy of a job's film (finished or not); `None` for an unknown job, or a finished
    /// one whose film was released ([`crate::state::FINISHED_FILMS_BYTES`]; a restarted
    /// master holds none of its finished jobs' films): its images are on disk.
    pub fn film(&self, job: rayfarm_protocol::JobId) -> Option<rayfarm_core::Film> {
        let st = self.shared.lock();
        let j = st.jobs.get(&job)?;
        (!j.film_released()).then(|| j.film.clone())
    }

    /// A job's report: its status, and every merged block's bucket, worker and time.
    pub fn report(&self, job: rayfarm_protocol::JobId) -> Option<rayfarm_protocol::JobReport> {
        self.shared.lock().report(job)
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

/// One connection counted against the caps; dropping it gives the place back.
struct Slot {
    shared: Arc<Shared>,
    ip: IpAddr,
}

impl Slot {
    /// Counts a connection from `ip`, or says which cap it would exceed.
    fn take(shared: &Arc<Shared>, ip: IpAddr) -> Result<Self, String> {
        let cfg = &shared.config;
        let mut conns = shared.conns.lock().expect("connection counts lock");
        let total: usize = conns.values().sum();
        if total >= cfg.max_connections {
            return Err(format!(
                "too many connections: the master serves at most {} at once",
                cfg.max_connections
            ));
        }
        let here = conns.entry(ip).or_insert(0);
        if *here >= cfg.max_connections_per_addr {
            return Err(format!(
                "too many connections from {ip}: at most {} per address",
                cfg.max_connections_per_addr
            ));
        }
        *here += 1;
        Ok(Self {
            shared: shared.clone(),
            ip,
        })
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        let mut conns = self.shared.conns.lock().expect("connection counts lock");
        if let Some(n) = conns.get_mut(&self.ip) {
            *n -= 1;
            if *n == 0 {
                conns.remove(&self.ip);
            }
        }
    }
}

/// Tells a connection over a cap why (over TLS when it opened with TLS and TLS is on),
/// then closes it.
fn refuse_over_cap(shared: &Arc<Shared>, socket: TcpStream, peer: SocketAddr, why: String) {
    use std::sync::atomic::Ordering::Relaxed;
    tracing::warn!(%peer, "refused: {why}");
    if shared.refusing.fetch_add(1, Relaxed) >= MAX_REFUSING {
        shared.refusing.fetch_sub(1, Relaxed);
        return;
    }
    let shared = shared.clone();
    tokio::spawn(async move {
        let reply = HelloReply::Busy { reason: why };
        let _ = tokio::time::timeout(REFUSAL_WITHIN, async {
            match (&shared.tls, opens_with_tls(&socket).await) {
                (None, Ok(false)) => answer(socket, &reply).await,
                (Some(tls), Ok(true)) => {
                    if let Ok(s) = tls.acceptor.accept(socket).await {
                        answer(s, &reply).await;
                    }
                }
                // The other side's TLS does not match ours: `serve`'s answers are for
                // connections with a place.
                _ => {}
            }
        })
        .await;
        shared.refusing.fetch_sub(1, Relaxed);
    });
}

/// How long a refusal over a cap may take, TLS handshake included.
const REFUSAL_WITHIN: Duration = Duration::from_secs(3);

/// The first byte of a TLS connection: a handshake record's type. Never the first byte
/// of a hello frame, whose length would then be over 350 MB.
const TLS_HANDSHAKE_RECORD: u8 = 0x16;

/// What a master without TLS answers a TLS hello with: a fatal `protocol_version` alert
/// (a TLS 1.2 plaintext record), so that the peer's TLS reports a refusal it can name
/// ([`rayfarm_protocol::tls::connect`]) rather than a closed socket it would retry.
const NO_TLS_HERE: [u8; 7] = [0x15, 0x03, 0x03, 0x00, 0x02, 0x02, 70];

/// Whether the peer opened with TLS, read without consuming it.
async fn opens_with_tls(socket: &TcpStream) -> Result<bool, String> {
    let mut first = [0u8; 1];
    match tokio::time::timeout(HANDSHAKE_TIMEOUT, socket.peek(&mut first)).await {
        Ok(Ok(0)) => Err("closed before saying anything".into()),
        Ok(Ok(_)) => Ok(first[0] == TLS_HANDSHAKE_RECORD),
        Ok(Err(e)) => Err(e.to_string()),
        Err(_) => Err(format!("silent for {HANDSHAKE_TIMEOUT:?}")),
    }
}

/// Sends `reply` as a frame and closes ([`last_word`]).
async fn answer<S: AsyncRead + AsyncWrite + Unpin>(stream: S, reply: &HelloReply) {
    if let Ok(frame) = encode_frame(reply, HANDSHAKE_MAX_FRAME) {
        last_word(stream, &frame).await;
    }
}

/// Reads what hello the peer sent within a second (so that closing does not reset the
/// answer away), sends `bytes` and closes.
async fn last_word<S: AsyncRead + AsyncWrite + Unpin>(mut stream: S, bytes: &[u8]) {
    // A TLS hello (the largest a peer sends first) fits.
    let mut hello = [0u8; 16 << 10];
    let _ = tokio::time::timeout(Duration::from_secs(1), stream.read(&mut hello)).await;
    let _ = stream.write_all(bytes).await;
    let _ = stream.shutdown().await;
}

/// TLS (when on), the handshake, then the role's handler. A peer whose TLS does not
/// match the master's is told so in terms it can read, and closed.
async fn serve(shared: Arc<Shared>, socket: TcpStream, peer: SocketAddr) -> Result<(), String> {
    let max = shared.config.max_frame;
    let tls_hello = opens_with_tls(&socket).await?;
    let stream: BoxStream = match (&shared.tls, tls_hello) {
        (None, false) => Box::new(socket),
        (None, true) => {
            tracing::warn!(%peer, "refused: a TLS hello, and this master has TLS off");
            last_word(socket, &NO_TLS_HERE).await;
            return Err("refused: TLS, which is off here".into());
        }
        (Some(_), false) => {
            tracing::warn!(%peer, "refused: plain TCP, and this master speaks TLS only");
            let reason = "this master speaks TLS only: give the peer the master's certificate \
                          pin (--tls-pin, or tls_pin in its file; the master's data dir holds \
                          tls.pin)"
                .to_string();
            answer(socket, &HelloReply::Refused { reason }).await;
            return Err("refused: plain TCP, TLS only here".into());
        }
        (Some(tls), true) => {
            match tokio::time::timeout(HANDSHAKE_TIMEOUT, tls.acceptor.accept(socket)).await {
                Ok(Ok(s)) => Box::new(s),
                Ok(Err(e)) => {
                    tracing::warn!(%peer, "refused: TLS handshake: {e}");
                    return Err(format!("TLS handshake: {e}"));
                }
                Err(_) => return Err(format!("no TLS handshake within {HANDSHAKE_TIMEOUT:?}")),
            }
        }
    };
    let keys = &shared.keys;
    let (framed, hello) = match handshake::admit(stream, |role| keys.for_role(role).clone()).await {
        Ok(x) => x,
        Err(HandshakeError::Refused(reason)) => {
            tracing::warn!(%peer, "refused: {reason}");
            return Err(format!("refused: {reason}"));
        }
        Err(e) => return Err(e.to_string()),
    };
    match hello.role {
        Role::Worker => {
            worker_conn::serve(shared, framed.map_codec(|_| FrameCodec::new(max)), hello).await
        }
        Role::Client => {
            client_conn::serve(shared, framed.map_codec(|_| FrameCodec::new(max))).await
        }
    }
}
