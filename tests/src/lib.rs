//! Helpers shared by the integration tests: a master and workers on loopback, port 0,
//! each bounded in time.
//!
//! Keys and TLS are on, as everywhere: each master makes its keys and certificate in its
//! temporary data dir, and the helpers that take a master's address ([`TestWorker::start`],
//! [`submit`], [`client`], [`connect`]) find its key files by that address and do what
//! they say, as a user's peers do: TLS to the pin they hold, or plain TCP to a master
//! started `insecure_plaintext` (whose key files hold none). A test never handles keys
//! or pins unless it means to.

#![warn(missing_docs, unreachable_pub)]

pub mod farm;
pub mod proxy;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rayfarm_core::{Film, PixelSums};
use rayfarm_master::client::{Client, ClientError};
use rayfarm_master::{Config, Master};
use rayfarm_protocol::tls::{BoxStream, Pin};
use rayfarm_protocol::{
    ClientToMaster, JobId, JobStatus, Key, KeyFile, MasterToClient, Role, Submission,
};
use rayfarm_worker::{Renderer, Stats, Worker, WorkerError};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

/// How long any test waits for a job before failing.
pub const JOB_TIMEOUT: Duration = Duration::from_secs(120);

/// Every running test master's data dir, by address: where its keys are.
static DATA_DIRS: Mutex<Option<HashMap<String, PathBuf>>> = Mutex::new(None);

/// Records that the master at `addr` keeps its keys in `data_dir` (for a master that
/// runs as its own process; [`TestMaster::start`] does it itself).
pub fn register_master(addr: &str, data_dir: &Path) {
    DATA_DIRS
        .lock()
        .unwrap()
        .get_or_insert_with(HashMap::new)
        .insert(addr.to_string(), data_dir.to_path_buf());
}

/// The key file `role` must present to the master at `addr`.
///
/// # Panics
/// When no master at `addr` was started or registered by this process.
pub fn key_file(addr: &str, role: Role) -> PathBuf {
    let dirs = DATA_DIRS.lock().unwrap();
    let dir = dirs
        .as_ref()
        .and_then(|d| d.get(addr))
        .unwrap_or_else(|| panic!("no test master at {addr}"));
    rayfarm_master::keys::key_path(dir, role)
}

/// What `role`'s key file for the master at `addr` holds: the key, and the pin of the
/// master's certificate unless it was started `insecure_plaintext`.
pub fn key_file_of(addr: &str, role: Role) -> KeyFile {
    KeyFile::load(&key_file(addr, role)).expect("the master wrote its keys")
}

/// The key `role` must present to the master at `addr`.
pub fn key(addr: &str, role: Role) -> Key {
    key_file_of(addr, role).key
}

/// The pin of the master's certificate, from its key files; `None` for a master started
/// `insecure_plaintext`.
pub fn pin(addr: &str) -> Option<Pin> {
    key_file_of(addr, Role::Client).pin
}

/// A byte stream to the master at `addr` as its key files say: TLS to their pin, else
/// plain TCP (for tests that write frames or bytes by hand).
pub async fn connect(addr: &str) -> BoxStream {
    let socket = tokio::net::TcpStream::connect(addr)
        .await
        .expect("connects");
    let _ = socket.set_nodelay(true);
    match pin(addr) {
        Some(pin) => Box::new(
            rayfarm_protocol::tls::connect(socket, pin)
                .await
                .expect("TLS to the pinned certificate"),
        ),
        None => Box::new(socket),
    }
}

/// A client connection to the master at `addr`, with its client key file.
pub async fn try_client(addr: &str) -> Result<Client, ClientError> {
    let file = key_file_of(addr, Role::Client);
    Client::connect_with(addr, &file.key, file.pin).await
}

/// A client connection to the master at `addr`, with its client key file.
pub async fn client(addr: &str) -> Client {
    try_client(addr).await.expect("client connects")
}

/// A connection that speaks the worker protocol by hand (for tests that play a worker
/// message by message), past the handshake with the master's worker key.
pub async fn raw_worker(
    addr: &str,
    name: &str,
) -> tokio_util::codec::Framed<
    BoxStream,
    rayfarm_protocol::FrameCodec<
        rayfarm_protocol::MasterToWorker,
        rayfarm_protocol::WorkerToMaster,
    >,
> {
    let s = connect(addr).await;
    let hs = rayfarm_protocol::handshake::offer(s, Role::Worker, name, &key(addr, Role::Worker))
        .await
        .expect("the worker key is accepted");
    hs.map_codec(|_| rayfarm_protocol::FrameCodec::new(rayfarm_protocol::DEFAULT_MAX_FRAME))
}

/// A master on `127.0.0.1:0` with a temporary data dir.
pub struct TestMaster {
    /// The master, for inspecting its state.
    pub master: Master,
    /// `127.0.0.1:PORT`.
    pub addr: String,
    /// Its data dir.
    pub dir: tempfile::TempDir,
    stop: Option<oneshot::Sender<()>>,
    handle: JoinHandle<std::io::Result<()>>,
}

impl TestMaster {
    /// A 64×64 job under way on two slow one-thread workers (`a` and `b`, 20 µs a sample),
    /// for tests that attack the master while it has work in flight.
    pub async fn busy_with_two_workers(&self, cache: &Path) -> (JobId, TestWorker, TestWorker) {
        let slow = Arc::new(rayfarm_worker::FakeRenderer {
            ns_per_sample: 20_000,
        });
        let job = submit(&self.addr, quad_submission(64, 64, 4, 64)).await;
        let a = TestWorker::start(&self.addr, "a", 1, slow.clone(), &cache.join("a"));
        let b = TestWorker::start(&self.addr, "b", 1, slow, &cache.join("b"));
        self.wait_job(job, "started", |j| j.buckets_done >= 2).await;
        (job, a, b)
    }

    /// Starts a master whose workers heartbeat every `heartbeat`, with the default policy.
    pub async fn start(heartbeat: Duration) -> Self {
        Self::start_with_policy(heartbeat, rayfarm_master::scheduler::POLICIES[0]).await
    }

    /// Starts a master scheduling with `policy`.
    pub async fn start_with_policy(heartbeat: Duration, policy: &str) -> Self {
        Self::start_with(heartbeat, |c| c.policy = policy.to_string()).await
    }

    /// Starts a master, with a last say on its configuration.
    pub async fn start_with(heartbeat: Duration, tweak: impl FnOnce(&mut Config)) -> Self {
        let dir = tempfile::tempdir().expect("temp dir");
        let mut config = Config::new(dir.path());
        config.heartbeat = heartbeat;
        tweak(&mut config);
        let data_dir = config.data_dir.clone();
        let master = Master::new(config).expect("master");
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let addr = listener.local_addr().unwrap().to_string();
        register_master(&addr, &data_dir);
        let (tx, rx) = oneshot::channel::<()>();
        let m = master.clone();
        let handle = tokio::spawn(async move {
            m.run(listener, async {
                let _ = rx.await;
            })
            .await
        });
        Self {
            master,
            addr,
            dir,
            stop: Some(tx),
            handle,
        }
    }

    /// Stops the master and waits for it.
    pub async fn stop(mut self) {
        let _ = self.stop.take().unwrap().send(());
        self.handle.await.unwrap().unwrap();
    }

    /// A job's status now.
    pub fn job(&self, job: JobId) -> JobStatus {
        self.master
            .status()
            .jobs
            .into_iter()
            .find(|j| j.id == job)
            .expect("known job")
    }

    /// Waits until `pred` holds for the job's status (panics after [`JOB_TIMEOUT`]).
    pub async fn wait_job(
        &self,
        job: JobId,
        what: &str,
        pred: impl Fn(&JobStatus) -> bool,
    ) -> JobStatus {
        let start = Instant::now();
        loop {
            let j = self.job(job);
            if pred(&j) {
                return j;
            }
            assert!(
                start.elapsed() < JOB_TIMEOUT,
                "job {job} never {what}: {j:?}\nnodes: {:?}",
                self.master.status().nodes
            );
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    /// Waits until `n` workers are registered and connected.
    pub async fn wait_job_nodes(&self, n: usize) {
        let start = Instant::now();
        loop {
            let up = self
                .master
                .status()
                .nodes
                .iter()
                .filter(|w| w.state != rayfarm_protocol::NodeState::Offline)
                .count();
            if up >= n {
                return;
            }
            assert!(
                start.elapsed() < JOB_TIMEOUT,
                "only {up} of {n} workers came up"
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    /// Waits until the job is done (its images written).
    pub async fn wait_done(&self, job: JobId) -> JobStatus {
        let j = self.wait_job(job, "finished", |j| j.state.is_final()).await;
        assert_eq!(j.state, rayfarm_protocol::JobState::Done, "{j:?}");
        j
    }

    /// Asserts the counters show every bucket merged exactly once.
    pub fn assert_exactly_once(&self, job: JobId) {
        let (c, merges) = self.master.counters(job).expect("known job");
        assert!(merges.iter().all(|&m| m == 1), "merge counts {merges:?}");
        assert_eq!(c.merged as usize, merges.len());
    }
}

/// An in-process worker (a task, stopped by draining).
pub struct TestWorker {
    /// Its live counters.
    pub stats: Arc<Stats>,
    drain: Option<oneshot::Sender<()>>,
    handle: JoinHandle<Result<(), WorkerError>>,
}

impl TestWorker {
    /// Starts a worker with `threads` threads and its own cache under `cache_dir`.
    pub fn start(
        addr: &str,
        name: &str,
        threads: usize,
        renderer: Arc<dyn Renderer>,
        cache_dir: &Path,
    ) -> Self {
        Self::start_with(addr, name, threads, renderer, cache_dir, |_| {})
    }

    /// `n` one-thread workers named `w0`, `w1`, …, each with its own cache under `cache`.
    pub fn start_many(
        addr: &str,
        n: usize,
        renderer: Arc<dyn Renderer>,
        cache: &Path,
    ) -> Vec<Self> {
        (0..n)
            .map(|i| {
                Self::start(
                    addr,
                    &format!("w{i}"),
                    1,
                    renderer.clone(),
                    &cache.join(i.to_string()),
                )
            })
            .collect()
    }

    /// Like [`TestWorker::start`], with a last say on the worker's configuration (its
    /// key and pin are the master's worker key file's unless `tweak` changes them).
    pub fn start_with(
        addr: &str,
        name: &str,
        threads: usize,
        renderer: Arc<dyn Renderer>,
        cache_dir: &Path,
        tweak: impl FnOnce(&mut rayfarm_worker::Config),
    ) -> Self {
        let mut cfg = rayfarm_worker::Config::new(addr, cache_dir);
        cfg.threads = threads;
        cfg.name = name.to_string();
        cfg.backoff_min = Duration::from_millis(20);
        let file = key_file_of(addr, Role::Worker);
        cfg.key = Some(file.key);
        cfg.insecure_plaintext = file.pin.is_none();
        cfg.tls_pin = file.pin;
        tweak(&mut cfg);
        let w = Worker::new(cfg, renderer);
        let stats = w.stats();
        let (tx, rx) = oneshot::channel::<()>();
        let handle = tokio::spawn(w.run(async {
            let _ = rx.await;
        }));
        Self {
            stats,
            drain: Some(tx),
            handle,
        }
    }

    /// Waits for it to stop on its own (a refusal), without asking it to drain.
    pub async fn exit(self) -> Result<(), WorkerError> {
        tokio::time::timeout(JOB_TIMEOUT, self.handle)
            .await
            .expect("worker stopped in time")
            .expect("worker task")
    }

    /// Asks it to drain and waits for it to exit.
    pub async fn drain(mut self) -> Result<(), WorkerError> {
        let _ = self.drain.take().unwrap().send(());
        tokio::time::timeout(JOB_TIMEOUT, self.handle)
            .await
            .expect("worker drained in time")
            .expect("worker task")
    }
}

/// Submits through a real client connection, with the master's client key.
pub async fn submit(addr: &str, sub: Submission) -> JobId {
    let mut c = client(addr).await;
    match c
        .request(ClientToMaster::Submit(Box::new(sub)))
        .await
        .expect("submit")
    {
        MasterToClient::Submitted { job } => job,
        other => panic!("submit refused: {other:?}"),
    }
}

/// The image part of a pixel: everything but the render time.
fn image_part(p: &PixelSums) -> (&[i128; 3], &[i128; 3], i128, u32, u32) {
    (&p.rgb, &p.rgb_sq, p.weight, p.samples, p.bad_samples)
}

/// Asserts two films hold the same image bit for bit (render times aside).
pub fn assert_same_image(a: &Film, b: &Film) {
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    let diff = a
        .pixels()
        .iter()
        .zip(b.pixels())
        .position(|(p, q)| image_part(p) != image_part(q));
    if let Some(i) = diff {
        let w = a.width() as usize;
        panic!(
            "films differ first at pixel ({}, {}): {:?} vs {:?}",
            i % w,
            i / w,
            a.pixels()[i],
            b.pixels()[i]
        );
    }
}

/// A small hand-made scene with one mesh asset (for plumbing tests that use the fake
/// renderer): a quad under a point light, `w × h` at `spp`.
pub fn quad_submission(w: u32, h: u32, spp: u32, buckets: u32) -> Submission {
    use glam::{Mat4, Vec3};
    use rayfarm_core::description::*;
    let mesh = rayfarm_core::MeshData {
        positions: vec![
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(-1.0, 0.0, 1.0),
        ],
        normals: vec![],
        uvs: vec![],
        indices: vec![0, 1, 2, 0, 2, 3],
    };
    let bytes = mesh.encode();
    let id = rayfarm_core::AssetId::of(&bytes);
    Submission {
        name: "quad".into(),
        description: SceneDescription {
            spectra: Vec::new(),
            media: Vec::new(),
            camera_medium: None,
            camera: CameraDesc {
                camera_from_world: Mat4::from_translation(Vec3::new(0.0, -1.0, 3.0)),
                fov_deg: 45.0,
                lens_radius: 0.0,
                focal_distance: 1e6,
                screen_window: None,
                projection: Default::default(),
            },
            film: FilmDesc {
                width: w,
                height: h,
                filename: "quad.exr".into(),
                sensor: Default::default(),
                crop: None,
            },
            sampler: SamplerDesc {
                kind: SamplerKind::Sobol,
                samples_per_pixel: spp,
                seed: 0,
            },
            filter: FilterDesc {
                kind: FilterKind::Box,
                radius: [0.5, 0.5],
            },
            integrator: IntegratorDesc {
                colour: rayfarm_core::description::ColourMode::Rgb,
                light_sampler: Default::default(),
                kind: IntegratorKind::Path,
                max_depth: 5,
                rr_depth: IntegratorDesc::DEFAULT_RR_DEPTH,
                max_component_value: None,
                requested: None,
            },
            textures: vec![],
            materials: vec![MaterialDesc::Diffuse {
                reflectance: RgbTexture::Constant(Vec3::splat(0.5)),
            }],
            shapes: vec![ShapeDesc {
                kind: ShapeKind::Mesh { asset: id },
                world_from_object: Mat4::IDENTITY,
                material: 0,
                area_light: None,
                reverse_orientation: false,
                alpha: None,
                medium_interface: None,
            }],
            lights: vec![LightDesc::Point {
                spectrum: None,
                position: Vec3::new(0.0, 3.0, 0.0),
                intensity: Vec3::splat(10.0),
            }],
            assets: vec![id],
        },
        assets: vec![(id, bytes)],
        priority: 0,
        split: rayfarm_protocol::Split::Pixels,
        buckets,
        target_error: None,
    }
}

/// Our Cornell box at `spp` and `resolution`, ready to submit.
pub fn cornell(
    spp: u32,
    resolution: (u32, u32),
    split: rayfarm_protocol::Split,
    buckets: u32,
) -> Submission {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-box.pbrt");
    rayfarm_master::submission::load(&path, Some(spp), Some(resolution), split, buckets, 0)
        .expect("cornell-box.pbrt loads")
}

/// What `rayfarm render` computes for the same description: `render_film` on two
/// threads over 16-pixel tiles (a split unlike any the farm uses).
pub fn local_film(sub: &Submission) -> Film {
    let scene = local_scene(sub);
    let (w, h) = scene.resolution();
    let buckets: Vec<rayfarm_core::Bucket> =
        rayfarm_core::Bucket::tiled(w, h, 16, rayfarm_core::SampleRange::all(scene.spp()));
    rayfarm_core::render::render_film(&scene, &buckets, 2, &|_| {})
}

/// What `rayfarm render --target-error` computes for an adaptive submission (made by
/// `make_adaptive`): its film and the error its plan estimates at the end.
pub fn local_adaptive(sub: &Submission) -> (Film, rayfarm_core::estimate::ErrorEstimate) {
    let scene = local_scene(sub);
    let (w, h) = scene.resolution();
    let target = sub.target_error.expect("an adaptive submission");
    let mut plan = rayfarm_core::adaptive::Plan::new(w, h, target, scene.spp()).unwrap();
    let film = rayfarm_core::render::render_adaptive(&scene, &mut plan, 2, &|_| {}, &mut |_| {})
        .unwrap()
        .0;
    let estimate = plan
        .estimate()
        .expect("every tile has an estimate at the end");
    (film, estimate)
}

/// The submission's scene, built here.
pub fn local_scene(sub: &Submission) -> rayfarm_core::Scene {
    let mut assets = rayfarm_core::AssetStore::default();
    for (id, bytes) in &sub.assets {
        assets.insert_verified(*id, bytes.clone()).unwrap();
    }
    rayfarm_core::Scene::build(&sub.description, &assets).expect("scene builds")
}

/// A renderer whose threads hold every bucket until [`Gate::open`]: lets a test freeze
/// a worker with a known number of buckets rendering and queued.
#[derive(Clone, Default)]
pub struct Gate {
    open: Arc<std::sync::atomic::AtomicBool>,
    held: Arc<std::sync::atomic::AtomicUsize>,
}

impl Gate {
    /// Lets every held and future bucket finish.
    pub fn open(&self) {
        self.open.store(true, std::sync::atomic::Ordering::SeqCst);
    }

    /// How many buckets a render thread holds at the gate now (a bucket a worker
    /// was assigned may still sit in its queue: only these are rendering).
    pub fn held(&self) -> usize {
        self.held.load(std::sync::atomic::Ordering::SeqCst)
    }
}

struct GatedScene {
    inner: Arc<dyn rayfarm_worker::BuiltScene>,
    open: Arc<std::sync::atomic::AtomicBool>,
    held: Arc<std::sync::atomic::AtomicUsize>,
}

impl rayfarm_worker::BuiltScene for GatedScene {
    fn render(&self, bucket: &rayfarm_core::Bucket) -> rayfarm_core::PixelBlock {
        use std::sync::atomic::Ordering::SeqCst;
        self.held.fetch_add(1, SeqCst);
        while !self.open.load(SeqCst) {
            std::thread::sleep(Duration::from_millis(1));
        }
        self.held.fetch_sub(1, SeqCst);
        self.inner.render(bucket)
    }
}

impl Renderer for Gate {
    fn build(
        &self,
        description: &rayfarm_core::SceneDescription,
        assets: &rayfarm_core::AssetStore,
    ) -> Result<Arc<dyn rayfarm_worker::BuiltScene>, String> {
        Ok(Arc::new(GatedScene {
            inner: rayfarm_worker::FakeRenderer::default().build(description, assets)?,
            open: self.open.clone(),
            held: self.held.clone(),
        }))
    }
}
