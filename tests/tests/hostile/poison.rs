//! Scenes that crashed or stalled workers, texture and image bombs, empty scenes (issue
//! 21, cases 2, 3, 5 and 10). Each is refused with the file and line at the client and
//! by field at the master, or fails its job on the workers without taking one down; a
//! job queued behind it completes.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rayfarm_core::{AssetStore, Bucket, PixelBlock, SceneDescription};
use rayfarm_master::submission;
use rayfarm_protocol::{ClientToMaster, JobId, JobState, MasterToClient, Split, Submission};
use rayfarm_tests::{TestMaster, TestWorker, client, quad_submission, submit};
use rayfarm_worker::{BuiltScene, CoreRenderer, FakeRenderer, Renderer};

const HB: Duration = Duration::from_millis(100);

/// How long a test waits for something that takes well under a second when it works.
const PATIENCE: Duration = Duration::from_secs(60);

/// Writes `files` (name, contents) into a fresh directory.
fn scene_dir(files: &[(&str, &[u8])]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in files {
        std::fs::write(dir.path().join(name), bytes).unwrap();
    }
    dir
}

/// What `rayfarm submit` does with `scene`: the client's parse, or why it refused.
fn load(scene: &Path) -> Result<Submission, String> {
    submission::load(scene, None, None, Split::Pixels, 4, 0).map_err(|e| e.to_string())
}

/// Submits `sub` past the client's parse, as a crafted client would: the master's answer.
async fn submit_raw(addr: &str, sub: Submission) -> MasterToClient {
    client(addr)
        .await
        .request(ClientToMaster::Submit(Box::new(sub)))
        .await
        .expect("the master answers")
}

/// A one-bucket 4×4 job that renders in a moment, to show the queue moves.
fn small_job() -> Submission {
    quad_submission(4, 4, 1, 1)
}

const OPTIONS: &str = "LookAt 0 0 5  0 0 0  0 1 0\nCamera \"perspective\"\n\
                       Film \"rgb\" \"integer xresolution\" 8 \"integer yresolution\" 8\n";

#[test]
fn a_filter_that_would_need_gigabytes_is_refused_at_submit_naming_the_parameter_and_line() {
    for radius in ["1e8", "1e30", "inf"] {
        let src = format!(
            "{OPTIONS}PixelFilter \"gaussian\"\n  \"float xradius\" {radius} \"float yradius\" {radius}\n\
             WorldBegin\nShape \"sphere\"\n"
        );
        let dir = scene_dir(&[("scene.pbrt", src.as_bytes())]);
        let scene = dir.path().join("scene.pbrt");
        let e = load(&scene).expect_err(radius);
        assert!(
            e.starts_with(&format!("{}:5:", scene.display()))
                && e.contains("\"float xradius\": must be positive and at most 32 pixels"),
            "{radius}: {e}"
        );
    }
}

/// `quad_submission` with a Gaussian filter of radius `r`, as no parser would make it.
fn with_filter(r: f32) -> Submission {
    use rayfarm_core::description::{FilterDesc, FilterKind};
    let mut sub = quad_submission(8, 8, 1, 4);
    sub.description.filter = FilterDesc {
        kind: FilterKind::Gaussian { sigma: 0.5 },
        radius: [r, r],
    };
    sub
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_poison_filter_crafted_past_the_client_is_refused_and_no_worker_dies() {
    let master = TestMaster::start(HB).await;
    let cache = tempfile::tempdir().unwrap();
    let worker = TestWorker::start(&master.addr, "w", 1, Arc::new(CoreRenderer), cache.path());
    for r in [1e30, f32::INFINITY] {
        match submit_raw(&master.addr, with_filter(r)).await {
            MasterToClient::Error { message } => {
                assert!(message.contains("filter xradius"), "{r}: {message}")
            }
            other => panic!("a filter of radius {r} was not refused: {other:?}"),
        }
    }
    // And a worker handed one anyway (by an older master) errs instead of aborting.
    let sub = with_filter(1e30);
    let mut assets = AssetStore::default();
    for (id, bytes) in &sub.assets {
        assets.insert_verified(*id, bytes.clone()).unwrap();
    }
    let e = CoreRenderer
        .build(&sub.description, &assets)
        .err()
        .expect("the build refuses it");
    assert!(e.contains("filter xradius"), "{e}");
    // The worker is up and renders the next job.
    let job = submit(&master.addr, small_job()).await;
    master.wait_done(job).await;
    worker.drain().await.unwrap();
    master.stop().await;
}

/// The sampler seed that marks a job whose renders panic ([`Poison`]).
const POISON_SEED: u64 = 666;

/// A renderer with a bug one scene hits: every render of a job seeded [`POISON_SEED`]
/// panics; other jobs render as [`FakeRenderer`] does.
struct Poison;

struct PoisonScene {
    inner: Arc<dyn BuiltScene>,
    poison: bool,
}

impl BuiltScene for PoisonScene {
    fn render(&self, bucket: &Bucket) -> PixelBlock {
        assert!(!self.poison, "index out of bounds in a poison scene");
        self.inner.render(bucket)
    }
}

impl Renderer for Poison {
    fn build(
        &self,
        description: &SceneDescription,
        assets: &AssetStore,
    ) -> Result<Arc<dyn BuiltScene>, String> {
        Ok(Arc::new(PoisonScene {
            inner: FakeRenderer::default().build(description, assets)?,
            poison: description.sampler.seed == POISON_SEED,
        }))
    }
}

/// Whether every one of `names` is connected to `master`.
fn all_connected(master: &TestMaster, names: &[&str]) -> bool {
    let nodes = master.master.status().nodes;
    names.iter().all(|name| {
        nodes
            .iter()
            .any(|n| n.name == *name && n.state != rayfarm_protocol::NodeState::Offline)
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_that_panics_on_workers_fails_after_two_and_the_job_behind_it_completes() {
    let master = TestMaster::start(HB).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&master.addr, 3, Arc::new(Poison), cache.path());
    master.wait_job_nodes(3).await;
    let mut poison = quad_submission(16, 16, 2, 8);
    poison.description.sampler.seed = POISON_SEED;
    let poison = submit(&master.addr, poison).await;
    let behind = submit(&master.addr, small_job()).await;
    let failed = master
        .wait_job(poison, "failed", |j| j.state.is_final())
        .await;
    assert_eq!(failed.state, JobState::Failed, "{failed:?}");
    let error = failed.error.unwrap_or_default();
    assert!(
        error.starts_with("rendering panicked: index out of bounds in a poison scene")
            && error.ends_with("(failed on 2 workers)"),
        "{error}"
    );
    master.wait_done(behind).await;
    // Every worker is still up, and each renders again (the third may never have met it).
    assert!(all_connected(&master, &["w0", "w1", "w2"]));
    for _ in 0..3 {
        let job = submit(&master.addr, quad_submission(8, 8, 1, 3)).await;
        master.wait_done(job).await;
    }
    for w in workers {
        w.drain().await.unwrap();
    }
    master.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_that_panics_on_one_bad_worker_completes_on_a_good_one() {
    let master = TestMaster::start(HB).await;
    let cache = tempfile::tempdir().unwrap();
    // The bad worker panics on everything it renders; the good one never does.
    let bad = TestWorker::start(
        &master.addr,
        "bad",
        1,
        Arc::new(Poison),
        &cache.path().join("b"),
    );
    let good = TestWorker::start(
        &master.addr,
        "good",
        1,
        Arc::new(FakeRenderer::default()),
        &cache.path().join("g"),
    );
    master.wait_job_nodes(2).await;
    let mut sub = quad_submission(16, 16, 2, 8);
    sub.description.sampler.seed = POISON_SEED;
    let job = submit(&master.addr, sub).await;
    let done = master.wait_done(job).await;
    // The bad worker was handed buckets of it, and handed them back.
    assert!(done.reassigned >= 1, "{done:?}");
    assert!(all_connected(&master, &["bad", "good"]));
    bad.drain().await.unwrap();
    good.drain().await.unwrap();
    master.stop().await;
}

/// A scene whose one texture chains `levels` mixes, each reading the one before twice.
fn texture_bomb(levels: u32) -> String {
    let mut src = format!(
        "{OPTIONS}WorldBegin\nTexture \"t0\" \"spectrum\" \"constant\" \"rgb value\" [0.5 0.5 0.5]\n"
    );
    for i in 1..=levels {
        src += &format!(
            "Texture \"t{i}\" \"spectrum\" \"mix\" \"texture tex1\" \"t{}\" \"texture tex2\" \"t{}\"\n",
            i - 1,
            i - 1
        );
    }
    src + &format!("Material \"diffuse\" \"texture reflectance\" \"t{levels}\"\nShape \"sphere\"\n")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_texture_whose_cost_doubles_per_level_is_refused_by_client_and_master() {
    let dir = scene_dir(&[("bomb.pbrt", texture_bomb(40).as_bytes())]);
    let scene = dir.path().join("bomb.pbrt");
    let e = load(&scene).expect_err("the texture bomb parses");
    // t10, on line 15, is the first to evaluate more than 1024 textures a lookup.
    assert!(
        e.starts_with(&format!("{}:15:", scene.display()))
            && e.contains("texture \"t10\": texture 10 evaluates 2047 textures a lookup"),
        "{e}"
    );
    // Crafted past the client: the same chain in a description.
    let fine = scene_dir(&[("fine.pbrt", texture_bomb(9).as_bytes())]);
    let mut sub = load(&fine.path().join("fine.pbrt")).expect("nine levels cost 1023");
    let textures = &mut sub.description.textures;
    for i in 10..=40 {
        textures.push(rayfarm_core::description::TextureDesc::Mix {
            tex1: rayfarm_core::description::RgbTexture::Texture(i - 1),
            tex2: rayfarm_core::description::RgbTexture::Texture(i - 1),
            amount: rayfarm_core::description::RgbTexture::Constant(glam::Vec3::splat(0.5)),
        });
    }
    let master = TestMaster::start(HB).await;
    match submit_raw(&master.addr, sub).await {
        MasterToClient::Error { message } => assert!(
            message.contains("textures: texture 10 evaluates 2047 textures a lookup"),
            "{message}"
        ),
        other => panic!("the texture bomb was not refused: {other:?}"),
    }
    master.stop().await;
}

/// One pixel of 2^20 samples, each about a thousand bounces inside a sphere whose
/// texture costs a thousand evaluations a lookup (both within their bounds): 44 ms a
/// sample on the test profile, so some 13 hours in one row.
fn expensive_pixel() -> String {
    let mut src = String::from(
        "LookAt 0 0 0  0 0 1  0 1 0\nCamera \"perspective\"\n\
         Sampler \"sobol\" \"integer pixelsamples\" 1048576\n\
         Film \"rgb\" \"integer xresolution\" 1 \"integer yresolution\" 1\n\
         Integrator \"path\" \"integer maxdepth\" 1024 \"integer rrdepth\" 1024\n\
         WorldBegin\nLightSource \"point\" \"point3 from\" [0 0 5] \"rgb I\" [1 1 1]\n\
         Texture \"t0\" \"spectrum\" \"constant\" \"rgb value\" [0.99 0.99 0.99]\n",
    );
    for i in 1..=9 {
        src += &format!(
            "Texture \"t{i}\" \"spectrum\" \"mix\" \"texture tex1\" \"t{}\" \"texture tex2\" \"t{}\"\n",
            i - 1,
            i - 1
        );
    }
    src + "Material \"diffuse\" \"texture reflectance\" \"t9\"\nShape \"sphere\" \"float radius\" 10\n"
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancel_frees_the_render_thread_held_by_one_very_expensive_pixel() {
    let dir = scene_dir(&[("pixel.pbrt", expensive_pixel().as_bytes())]);
    let sub = load(&dir.path().join("pixel.pbrt")).unwrap();
    let master = TestMaster::start(HB).await;
    let cache = tempfile::tempdir().unwrap();
    let worker = TestWorker::start(&master.addr, "w", 1, Arc::new(CoreRenderer), cache.path());
    let job = submit(&master.addr, sub).await;
    master
        .wait_job(job, "started", |j| j.state == JobState::Running)
        .await;
    // Inside the pixel by now (the build of a sphere takes microseconds).
    tokio::time::sleep(Duration::from_millis(500)).await;
    match client(&master.addr)
        .await
        .request(ClientToMaster::Cancel { job })
        .await
        .unwrap()
    {
        MasterToClient::Cancelled { .. } => {}
        other => panic!("cancel refused: {other:?}"),
    }
    // The worker's one thread must be free for this one: a row of the old loop ran on.
    let next = submit(&master.addr, small_job()).await;
    wait_done_within(&master, next, PATIENCE).await;
    worker.drain().await.unwrap();
    master.stop().await;
}

/// Waits for `job` to be done, failing after `patience` (a bound, not a speed claim).
async fn wait_done_within(master: &TestMaster, job: JobId, patience: Duration) {
    let start = Instant::now();
    loop {
        let j = master.job(job);
        if j.state.is_final() {
            assert_eq!(j.state, JobState::Done, "{j:?}");
            return;
        }
        assert!(
            start.elapsed() < patience,
            "job {job} not done after {patience:?}: the render thread is still held"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// The CRC-32 of PNG chunks (and zlib's polynomial).
fn crc32(parts: &[&[u8]]) -> u32 {
    let table: Vec<u32> = (0..256u32)
        .map(|n| {
            (0..8).fold(n, |c, _| {
                if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                }
            })
        })
        .collect();
    let mut c = !0u32;
    for b in parts.iter().flat_map(|p| p.iter()) {
        c = table[((c ^ *b as u32) & 0xFF) as usize] ^ (c >> 8);
    }
    !c
}

fn chunk(kind: &[u8; 4], data: &[u8]) -> Vec<u8> {
    let mut out = (data.len() as u32).to_be_bytes().to_vec();
    out.extend(kind);
    out.extend(data);
    out.extend(crc32(&[kind, data]).to_be_bytes());
    out
}

/// Deflate bits, least significant first; Huffman codes most significant first.
#[derive(Default)]
struct Bits {
    out: Vec<u8>,
    acc: u64,
    n: u32,
}

impl Bits {
    fn put(&mut self, v: u64, len: u32) {
        self.acc |= v << self.n;
        self.n += len;
        while self.n >= 8 {
            self.out.push(self.acc as u8);
            self.acc >>= 8;
            self.n -= 8;
        }
    }

    fn code(&mut self, code: u32, len: u32) {
        let reversed = (0..len).fold(0, |r, i| r | ((code >> i) & 1) << (len - 1 - i));
        self.put(reversed as u64, len);
    }
}

/// A zlib stream of `n` zero bytes in one fixed-Huffman block: a literal, then copies of
/// 258 bytes at distance 1 (13 bits each, 1/159 of the data).
fn zlib_zeros(n: u64) -> Vec<u8> {
    let mut b = Bits::default();
    b.out.extend([0x78, 0x01]);
    b.put(1, 1); // the last block
    b.put(1, 2); // fixed codes
    let literal = |b: &mut Bits| b.code(0x30, 8);
    literal(&mut b);
    for _ in 0..(n - 1) / 258 {
        b.code(0xC5, 8); // length 258
        b.code(0, 5); // distance 1
    }
    for _ in 0..(n - 1) % 258 {
        literal(&mut b);
    }
    b.code(0, 7); // end of block
    b.put(0, 7); // to a byte
    let mut z = b.out;
    // Adler-32 of zeros: a = 1, b = n.
    z.extend((((n % 65_521) as u32) << 16 | 1).to_be_bytes());
    z
}

/// A black `edge`² RGBA PNG (16-bit when `sixteen`): its image data whole (a valid image
/// that decodes to `edge`² × 4 × 1 or 2 bytes), or cut after 4 KiB of zeros.
fn black_png(edge: u32, sixteen: bool, whole: bool) -> Vec<u8> {
    let mut ihdr = edge.to_be_bytes().to_vec();
    ihdr.extend(edge.to_be_bytes());
    ihdr.extend([if sixteen { 16 } else { 8 }, 6, 0, 0, 0]);
    let row = 1 + edge as u64 * 4 * if sixteen { 2 } else { 1 };
    let data = zlib_zeros(if whole { row * edge as u64 } else { 4096 });
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(chunk(b"IHDR", &ihdr));
    png.extend(chunk(b"IDAT", &data));
    png.extend(chunk(b"IEND", &[]));
    png
}

/// A scene textured by the image `image.png`.
fn textured(image: &[u8]) -> tempfile::TempDir {
    let src = format!(
        "{OPTIONS}WorldBegin\nTexture \"t\" \"spectrum\" \"imagemap\" \"string filename\" \"image.png\"\n\
         Material \"diffuse\" \"texture reflectance\" \"t\"\nShape \"sphere\"\n"
    );
    scene_dir(&[("scene.pbrt", src.as_bytes()), ("image.png", image)])
}

/// `sub` with its image asset replaced by the PNG `png` (an asset as the client packs it).
fn with_png(mut sub: Submission, png: Vec<u8>) -> Submission {
    use rayfarm_core::description::TextureDesc;
    use rayfarm_core::texture::{ImageFile, ImageFormat};
    let bytes = ImageFile {
        format: ImageFormat::Png,
        bytes: png,
    }
    .encode();
    let id = rayfarm_core::AssetId::of(&bytes);
    let TextureDesc::Image(image) = &mut sub.description.textures[0] else {
        panic!("the scene's first texture is its image");
    };
    image.asset = id;
    sub.description.assets = vec![id];
    sub.assets = vec![(id, bytes)];
    sub
}

/// Where the child process of the PNG bomb test finds its work.
const BOMB_CHILD: &str = "RAYFARM_TEST_PNG_BOMB_CHILD";

/// Peak resident memory of this process, in KiB.
fn vm_hwm_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .expect("VmHWM in /proc/self/status");
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// The PNG bomb test's other half, in its own process (a no-op unless it is that
/// process): the client's parse and the master's validation of a valid 16384² RGBA
/// PNG of 7 MB (1 GiB of texels, 768 MiB as a worker holds them: within the limit) and
/// of a 16-bit one cut short, then the peak memory they took.
#[test]
fn png_bomb_child_process() {
    let Some(dir) = std::env::var_os(BOMB_CHILD) else {
        return;
    };
    let scene = Path::new(&dir).join("scene.pbrt");
    let sub = load(&scene).expect("a black 16384² PNG is a valid texture");
    let limits = rayfarm_master::validate::Limits::default();
    rayfarm_master::validate::validate(&sub, &limits).expect("it is within the limit");
    let bomb = with_png(sub, black_png(16_384, true, false));
    let e = rayfarm_master::validate::validate(&bomb, &limits).unwrap_err();
    println!("refused: {e}");
    println!("vmhwm_kib {}", vm_hwm_kib());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_png_bomb_is_refused_at_submit_with_the_figure_and_memory_stays_flat() {
    // 16384² RGBA at 16 bits: 2 GiB of texels, 3 GiB as a worker holds them, in 4 KiB.
    let short = black_png(16_384, true, false);
    let dir = textured(&short);
    let e = load(&dir.path().join("scene.pbrt")).expect_err("a PNG cut short");
    assert!(
        e.contains("scene.pbrt:5:") && e.contains("imagemap \"image.png\": not a valid PNG"),
        "{e}"
    );
    // Crafted past the client: refused from its header, with the figure.
    let fine = textured(&black_png(4, false, true));
    let sub = with_png(load(&fine.path().join("scene.pbrt")).unwrap(), short);
    let master = TestMaster::start(HB).await;
    match submit_raw(&master.addr, sub).await {
        MasterToClient::Error { message } => assert_eq!(
            message,
            "invalid scene: images decode to 3.0 GiB, more than the 2.0 GiB limit"
        ),
        other => panic!("the PNG bomb was not refused: {other:?}"),
    }
    master.stop().await;

    // The client and the master read a whole 16384² PNG row by row: in a child process,
    // whose peak memory is its own.
    let valid = textured(&black_png(16_384, false, true));
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "poison::png_bomb_child_process", "--nocapture"])
        .env(BOMB_CHILD, valid.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("refused: invalid scene: images decode to 3.0 GiB"),
        "{stdout}"
    );
    let peak: u64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("vmhwm_kib "))
        .expect("the child reports its peak")
        .parse()
        .unwrap();
    // The image holds 768 MiB of texels; its file, copied a few times, is 7 MB.
    println!(
        "peak resident memory of the client's parse and the master's check: {} MiB",
        peak >> 10
    );
    assert!(peak < 256 << 10, "peak resident memory {} MiB", peak >> 10);
}

#[test]
fn an_empty_scene_or_one_without_world_begin_is_refused_naming_file_and_line() {
    for (src, line, says) in [
        ("", 1, "the scene is empty"),
        ("# nothing but a comment\n\n", 1, "the scene is empty"),
        (OPTIONS, 3, "the scene ends without WorldBegin"),
    ] {
        let dir = scene_dir(&[("scene.pbrt", src.as_bytes())]);
        let scene = dir.path().join("scene.pbrt");
        let e = load(&scene).expect_err(src);
        assert!(
            e.starts_with(&format!("{}:{line}:1: {says}", scene.display())),
            "{src:?}: {e}"
        );
    }
}
