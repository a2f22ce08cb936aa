//! The master daemon's network side: accept, cap, handshake, hand each connection to
//! its role's handler, and stop when the shutdown future resolves.
//!
//! `run(listener, config, shutdown)` is what the binary calls with `ctrl_c()` and what
//! the tests call with their own future on `127.0.0.1:0`. Every peer speaks TLS (unless
//! the master was started `insecure_plaintext`) and proves it holds its role's key
//! ([`crate::keys`]) before anything else is read, within one deadline for the whole
//! handshake; until then its socket counts against a small budget of its own
//! ([`crate::pending`]), whose oldest socket gives way to a new one, so that idle sockets
//! lock no one out. A peer that proved its key counts against the caps per address and
//! in total: one over a cap is told so and closed. A connection that breaks the protocol
//! is closed alone, with a log line, and never takes the master down.

use std::collections::HashMap;
use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rayfarm_protocol::frame::encode_frame;
use rayfarm_protocol::handshake::{self, HANDSHAKE_MAX_FRAME, HANDSHAKE_TIMEOUT, HandshakeError};
use rayfarm_protocol::{DEFAULT_MAX_FRAME, FrameCodec, Hello, HelloReply, Key, Role, private};
use tokio::io::{AsyncRead, AsyncReadExt as _, AsyncWrite, AsyncWriteExt as _};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::time::Instant;
use tokio_util::codec::Framed;

use crate::keys::Keys;
use crate::pending::{Evicted, Pending};
use crate::state::State;
use crate::tls::MasterTls;
use crate::validate::Limits;
use crate::{client_conn, output, worker_conn};

/// What the connection handlers read and write through: plain TCP, or TLS over it.
pub(crate) use rayfarm_protocol::tls::BoxStream;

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
    /// Most sockets in handshake at once (not counted in `max_connections`); a new one
    /// over it takes the place of the oldest.
    pub max_unauthenticated: usize,
    /// Most sockets in handshake at once from one IP address; a new one over it takes
    /// the place of that address's oldest.
    pub max_unauthenticated_per_addr: usize,
    /// Longest a socket may take from its accept to the welcome (TLS and the key's
    /// proof included), however slowly its bytes come.
    pub handshake_timeout: Duration,
    /// Longest a worker may take from the welcome to its `Register`.
    pub register_timeout: Duration,
    /// A client connection with no request for this long is closed (`submit --wait`
    /// asks for the status several times a second).
    pub client_idle_timeout: Duration,
    /// Longest one frame may take to leave for a peer (its socket full: the peer reads
    /// nothing); then its connection is closed, and a worker's leases go elsewhere.
    pub send_timeout: Duration,
    /// Bounds on submissions.
    pub limits: Limits,
    /// Scheduling policy ([`crate::scheduler::POLICIES`]); unknown names fall back to the
    /// default, with a warning.
    pub policy: String,
    /// When the job state in the data dir is checkpointed and compacted.
    pub durability: crate::durable::Durability,
    /// Serve plain TCP instead of TLS (and make no certificate); peers must be told so
    /// too. Off: TLS only, with the certificate in the data dir ([`crate::tls`]), whose
    /// pin the key files carry to the peers.
    pub insecure_plaintext: bool,
    /// Bytes of finished jobs' films kept in memory, newest first
    /// ([`crate::state::FINISHED_FILMS_BYTES`]).
    pub finished_films_bytes: u64,
    /// Distinct workers a job may fail on before it is failed
    /// ([`crate::state::DEFAULT_FAIL_AFTER_WORKERS`]).
    pub fail_after_workers: u32,
    /// Bytes live jobs may hold in memory: their assets, and from their start the worst
    /// case of their film (144 bytes a pixel); a job that cannot fit alone is refused at
    /// submit, one that cannot fit beside those running waits ([`default_job_memory`]).
    pub job_memory_bytes: u64,
}

/// The default of [`Config::job_memory_bytes`]: half the machine's memory (8 GiB where
/// it cannot be read).
pub fn default_job_memory() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            let line = t.lines().find(|l| l.starts_with("MemTotal:"))?;
            line.split_whitespace().nth(1)?.parse::<u64>().ok()
        })
        .map_or(8 << 30, |kib| kib * 1024 / 2)
}

impl Config {
    /// Defaults for a data dir: TLS, 2 s heartbeats, 256 MiB frames, 256 connections (64
    /// from one address) and 64 more in handshake (8 from one address), 10 s to the
    /// welcome and 10 s more to `Register`, clients idle 5 minutes at most, the default
    /// policy, half the machine's memory for jobs.
    pub fn new(data_dir: impl Into<PathBuf>) -> Self {
        Self {
            data_dir: data_dir.into(),
            heartbeat: Duration::from_secs(2),
            max_frame: DEFAULT_MAX_FRAME,
            max_connections: 256,
            max_connections_per_addr: 64,
            max_unauthenticated: 64,
            max_unauthenticated_per_addr: 8,
            handshake_timeout: HANDSHAKE_TIMEOUT,
            register_timeout: Duration::from_secs(10),
            client_idle_timeout: Duration::from_secs(300),
            send_timeout: Duration::from_secs(120),
            limits: Limits::default(),
            policy: crate::scheduler::POLICIES[0].to_owned(),
            durability: Default::default(),
            insecure_plaintext: false,
            finished_films_bytes: crate::state::FINISHED_FILMS_BYTES,
            job_memory_bytes: default_job_memory(),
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
    /// Unless `config.insecure_plaintext`: the acceptor and the certificate's pin.
    tls: Option<MasterTls>,
    /// Open connections per address, of peers that proved their key; the sum is the
    /// total.
    conns: Mutex<HashMap<IpAddr, usize>>,
    /// Sockets in handshake.
    pending: Mutex<Pending>,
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
            let shared = self.clone();
            let (exr, png) = output::paths(&self.config.data_dir, job);
            let writer = self.lock().writer();
            let data_dir = self.config.data_dir.clone();
            tokio::task::spawn_blocking(move || {
                // Every block of the image on disk first (and every final tile in its
                // file): a job is done only once its progress would survive a crash.
                if let Some(w) = writer {
                    w.flush();
                }
                let (snap, attrs, estimated, keep) = {
                    let mut st = shared.lock();
                    // What the writer could not write is held again.
                    st.reclaim_tiles();
                    let j = &st.jobs[&job];
                    let (c, _) = st.counters(job).unwrap_or_default();
                    let buckets = st.bucket_count(job).unwrap_or(j.buckets);
                    let attrs = (
                        output::attributes(job, j, buckets, &c),
                        rayfarm_core::image::ExrWindow::of_crop(j.description.film.crop.as_ref()),
                    );
                    // A film the finished budget keeps is read back whole only if some of
                    // it is in the data dir; one held whole is kept as it is.
                    let keep = j.film.full_bytes() <= shared.config.finished_films_bytes
                        && j.film.has_tiles_on_disk();
                    (j.film.snapshot(), attrs, j.estimated_error, keep)
                };
                let mut rows = output::SnapshotRows::new(snap, &data_dir, job);
                let result = output::write(&exr, &png, &mut rows, attrs, estimated, keep);
                match &result {
                    Ok(_) => tracing::info!(%job, path = %exr.display(), "job done"),
                    Err(e) => tracing::error!(%job, "{e}"),
                }
                shared.lock().images_written(job, result);
            });
        }
    }
}

impl Master {
    /// A master for `config`; creates the data dir (0700), and the TLS certificate and
    /// the role keys in it on first start, or resumes the jobs a previous master left in
    /// it.
    pub fn new(config: Config) -> std::io::Result<Self> {
        private::create_dir_all(&config.data_dir)?;
        if let Some(mode) = private::restrict(&config.data_dir)? {
            tracing::warn!(
                data_dir = %config.data_dir.display(),
                "the data dir had mode {mode:04o}, which let others on this machine in: made \
                 it 0700"
            );
        }
        let tls = (!config.insecure_plaintext)
            .then(|| MasterTls::load_or_create(&config.data_dir))
            .transpose()
            .map_err(std::io::Error::other)?;
        let keys = Keys::load_or_create(&config.data_dir, tls.as_ref().map(|t| t.pin))
            .map_err(std::io::Error::other)?;
        let mut state = State::open_within(
            config.heartbeat,
            &config.policy,
            &config.data_dir,
            config.durability,
            config.job_memory_bytes,
        )
        .map_err(std::io::Error::other)?;
        state.set_finished_films_bytes(config.finished_films_bytes);
        let pending = Pending::new(
            config.max_unauthenticated_per_addr,
            config.max_unauthenticated,
        );
        state.set_fail_after_workers(config.fail_after_workers);
        Ok(Self {
            shared: Arc::new(Shared {
                state: Mutex::new(state),
                config,
                keys,
                tls,
                conns: Mutex::default(),
                pending: Mutex::new(pending),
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
    /// the key files and the data dir's `tls.pin`).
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
            let (unproved, evicted) = Unproved::enter(&self.shared, peer);
            let shared = self.shared.clone();
            tokio::spawn(async move {
                if let Err(e) = serve(shared, socket, peer, unproved, evicted).await {
                    tracing::info!(%peer, "connection closed: {e}");
                }
            });
        };
        let _ = self.shared.stop.send(true);
        ticker.abort();
        // What was journalled goes to disk before the master says it stopped.
        let writer = self.shared.lock().writer();
        if let Some(w) = writer {
            let _ = tokio::task::spawn_blocking(move || w.flush()).await;
            match self.shared.lock().unwritten() {
                None => tracing::info!("stopped; the data dir holds everything journalled"),
                Some(what) => tracing::error!("stopped; the data dir lacks {what}"),
            }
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
    /// Blocks the calling thread while it reads the tiles the data dir holds.
    pub fn film(&self, job: rayfarm_protocol::JobId) -> Option<rayfarm_core::Film> {
        let snap = {
            let mut st = self.shared.lock();
            st.reclaim_tiles();
            st.film_snapshot(job)?
        };
        output::read_film(snap, &self.shared.config.data_dir, job).ok()
    }

    /// A job's report: its status, and every merged block's bucket, worker and time.
    /// Blocks the calling thread while it reads the time map out of the film.
    pub fn report(&self, job: rayfarm_protocol::JobId) -> Option<rayfarm_protocol::JobReport> {
        let (mut report, snap) = self.shared.lock().report(job)?;
        if let Some(snap) = snap {
            report.time_s =
                output::time_map(snap, &self.shared.config.data_dir, job).unwrap_or_default();
        }
        Some(report)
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

/// A socket's place in the handshake budget ([`Pending`]), held from its accept to its
/// welcome; dropping it gives the place back.
struct Unproved {
    shared: Arc<Shared>,
    ticket: u64,
    /// When the handshake must be over: `handshake_timeout` after the accept.
    deadline: Instant,
}

impl Unproved {
    /// Gives the socket from `peer` a place, evicting the oldest where the budget is full.
    fn enter(shared: &Arc<Shared>, peer: SocketAddr) -> (Self, Evicted) {
        let mut pending = shared.pending.lock().expect("pending sockets lock");
        let (ticket, evicted, gone) = pending.enter(crate::pending::network(peer.ip()));
        if let Some(ip) = gone {
            tracing::debug!(%peer, "the oldest socket in handshake from {ip} gave its place");
        }
        let place = Self {
            shared: shared.clone(),
            ticket,
            deadline: Instant::now() + shared.config.handshake_timeout,
        };
        (place, evicted)
    }
}

impl Drop for Unproved {
    fn drop(&mut self) {
        let mut pending = self.shared.pending.lock().expect("pending sockets lock");
        pending.leave(self.ticket);
    }
}

/// The first byte of a TLS connection: a handshake record's type. Never the first byte
/// of a hello frame, whose length would then be over 350 MB.
const TLS_HANDSHAKE_RECORD: u8 = 0x16;

/// What a master without TLS answers a TLS hello with: a fatal `protocol_version` alert
/// (a TLS 1.2 plaintext record), so that the peer's TLS reports a refusal it can name
/// ([`rayfarm_protocol::tls::connect`]) rather than a closed socket it would retry.
const NO_TLS_HERE: [u8; 7] = [0x15, 0x03, 0x03, 0x00, 0x02, 0x02, 70];

/// Whether the peer opened with TLS, read without consuming it (by `deadline`).
async fn opens_with_tls(socket: &TcpStream, deadline: Instant) -> Result<bool, String> {
    let mut first = [0u8; 1];
    match tokio::time::timeout_at(deadline, socket.peek(&mut first)).await {
        Ok(Ok(0)) => Err("closed before saying anything".into()),
        Ok(Ok(_)) => Ok(first[0] == TLS_HANDSHAKE_RECORD),
        Ok(Err(e)) => Err(e.to_string()),
        Err(_) => Err("silent until the handshake's deadline".into()),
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

/// The handshake, then the role's handler. Until the peer is welcomed its socket holds
/// `unproved`, and it is closed at the handshake's deadline or when a newer socket takes
/// its place; once welcomed it holds a place under the caps until it closes.
async fn serve(
    shared: Arc<Shared>,
    socket: TcpStream,
    peer: SocketAddr,
    unproved: Unproved,
    evicted: Evicted,
) -> Result<(), String> {
    let max = shared.config.max_frame;
    let (framed, hello, _slot) = tokio::select! {
        r = authenticate(&shared, socket, peer, unproved.deadline) => r?,
        _ = evicted => return Err("still in handshake when its place went to a newer socket".into()),
    };
    drop(unproved);
    match hello.role {
        Role::Worker => {
            worker_conn::serve(shared, framed.map_codec(|_| FrameCodec::new(max)), hello).await
        }
        Role::Client => {
            client_conn::serve(shared, framed.map_codec(|_| FrameCodec::new(max))).await
        }
    }
}

/// What a welcomed peer's connection is: its stream past the handshake, its hello, and
/// its place under the caps.
type Welcomed = (
    Framed<BoxStream, FrameCodec<handshake::Proof, HelloReply>>,
    Hello,
    Slot,
);

/// TLS (when on) and the handshake, by `deadline`; the peer gets a place under the caps
/// once it has proved its key, or is told the master is busy. A peer whose TLS does not
/// match the master's is told so in terms it can read, and closed.
async fn authenticate(
    shared: &Arc<Shared>,
    socket: TcpStream,
    peer: SocketAddr,
    deadline: Instant,
) -> Result<Welcomed, String> {
    let tls_hello = opens_with_tls(&socket, deadline).await?;
    let stream: BoxStream = match (&shared.tls, tls_hello) {
        (None, false) => Box::new(socket),
        (None, true) => {
            tracing::warn!(%peer, "refused: a TLS hello, and this master has TLS off");
            last_word(socket, &NO_TLS_HERE).await;
            return Err("refused: TLS, which is off here".into());
        }
        (Some(_), false) => {
            tracing::warn!(%peer, "refused: plain TCP, and this master speaks TLS only");
            let reason = "this master speaks TLS only: give the peer the master's key file \
                          again (it holds the certificate's pin) or --tls-pin (tls.pin in the \
                          master's data dir); --insecure-plaintext on both ends turns TLS off"
                .to_string();
            answer(socket, &HelloReply::Refused { reason }).await;
            return Err("refused: plain TCP, TLS only here".into());
        }
        (Some(tls), true) => {
            match tokio::time::timeout_at(deadline, tls.acceptor.accept(socket)).await {
                Ok(Ok(s)) => Box::new(s),
                Ok(Err(e)) => {
                    tracing::warn!(%peer, "refused: TLS handshake: {e}");
                    return Err(format!("TLS handshake: {e}"));
                }
                Err(_) => return Err("no TLS handshake by the handshake's deadline".into()),
            }
        }
    };
    let keys = &shared.keys;
    let key_for = |role| keys.for_role(role).clone();
    let place = |_: &Hello| Slot::take(shared, peer.ip());
    match handshake::admit_by(stream, key_for, deadline, place).await {
        Ok(welcomed) => Ok(welcomed),
        Err(HandshakeError::Refused(reason) | HandshakeError::Busy(reason)) => {
            tracing::warn!(%peer, "refused: {reason}");
            Err(format!("refused: {reason}"))
        }
        Err(e) => Err(e.to_string()),
    }
}
