//! The farm with the real renderer: three workers render the Cornell box bit-identical
//! to a local render in every split mode, and a worker process killed mid-job (SIGKILL,
//! not a goodbye) loses nothing: its buckets are reassigned and the image is unchanged.

use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

use rayfarm_protocol::Split;
use rayfarm_tests::{TestMaster, TestWorker, assert_same_image, cornell, local_film, submit};
use rayfarm_worker::CoreRenderer;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_workers_match_a_local_render_in_every_split() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 3, Arc::new(CoreRenderer), cache.path());
    for (split, buckets) in [(Split::Pixels, 12), (Split::Samples, 4), (Split::Tiles, 16)] {
        let sub = cornell(8, (40, 30), split, buckets);
        let local = local_film(&sub);
        let mean = local.mean_rgb();
        assert!(
            mean.iter().all(|&c| c > 0.01),
            "the box renders black: {mean:?}"
        );
        let job = submit(&m.addr, sub).await;
        m.wait_done(job).await;
        m.assert_exactly_once(job);
        assert_same_image(&m.master.film(job).unwrap(), &local);
        assert!(m.dir.path().join(format!("{job}.exr")).exists());
        assert!(m.dir.path().join(format!("{job}.png")).exists());
    }
    for w in workers {
        w.drain().await.unwrap();
    }
    m.stop().await;
}

fn spawn_worker_process(addr: &str, name: &str, cache: &std::path::Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_test-worker"))
        .args([
            "--master",
            addr,
            "--threads",
            "1",
            "--name",
            name,
            "--cache-dir",
        ])
        .arg(cache)
        .arg("--key-file")
        .arg(rayfarm_tests::key_file(
            addr,
            rayfarm_protocol::Role::Worker,
        ))
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawning the worker binary")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_worker_process_loses_nothing() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let sub = cornell(16, (48, 48), Split::Pixels, 36);
    let local = local_film(&sub);
    let job = submit(&m.addr, sub).await;
    let mut victim = spawn_worker_process(&m.addr, "victim", &cache.path().join("v"));
    // Let the victim merge a bucket (so it holds leases in the middle of the job)…
    m.wait_job(job, "started on the victim", |_| {
        m.master
            .status()
            .nodes
            .iter()
            .any(|n| n.name == "victim" && n.buckets_done >= 1)
    })
    .await;
    // …then kill it without a word.
    victim.kill().unwrap();
    victim.wait().unwrap();
    let survivor = TestWorker::start(
        &m.addr,
        "survivor",
        1,
        Arc::new(CoreRenderer),
        &cache.path().join("s"),
    );
    let done = m.wait_done(job).await;
    assert!(
        done.reassigned >= 1,
        "the victim's leases were not reassigned: {done:?}"
    );
    m.assert_exactly_once(job);
    assert_same_image(&m.master.film(job).unwrap(), &local);
    survivor.drain().await.unwrap();
    m.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_drains_the_worker_process_and_it_exits_zero() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let sub = cornell(16, (48, 48), Split::Pixels, 36);
    let job = submit(&m.addr, sub).await;
    let mut w = spawn_worker_process(&m.addr, "term", &cache.path().join("t"));
    m.wait_job(job, "started", |j| j.buckets_done >= 1).await;
    let status = Command::new("kill")
        .args(["-TERM", &w.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let exit = tokio::task::spawn_blocking(move || w.wait())
        .await
        .unwrap()
        .unwrap();
    assert!(exit.success(), "worker exited with {exit:?}");
    // The worker has exited, but its last messages (the leases it hands back) may still be
    // on their way through the master's connection task: give them a bounded moment.
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    let mut nodes = m.master.status().nodes;
    while nodes.first().is_some_and(|n| n.leases > 0) && std::time::Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(10)).await;
        nodes = m.master.status().nodes;
    }
    assert_eq!(
        nodes[0].leases, 0,
        "the drained worker still holds leases: {nodes:?}"
    );
    m.stop().await;
}

/// `rel` (from the repository root) loaded for the farm at `spp` and `res`, pixel buckets.
fn load_repo_scene(
    rel: &str,
    spp: u32,
    res: (u32, u32),
    buckets: u32,
) -> rayfarm_protocol::Submission {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel);
    rayfarm_master::submission::load(&path, Some(spp), Some(res), Split::Pixels, buckets, 0)
        .unwrap_or_else(|e| panic!("{rel} loads: {e}"))
}

/// How many image assets `sub` ships (each once).
fn image_assets(sub: &rayfarm_protocol::Submission) -> usize {
    sub.description
        .referenced_assets()
        .into_iter()
        .filter(|(_, kind)| *kind == rayfarm_core::description::AssetKind::Image)
        .count()
}

/// Submits `sub`, checks that every bucket was counted once and the film equals `local`,
/// then drains `workers` and stops `m`.
async fn farm_matches_local(
    m: TestMaster,
    workers: Vec<TestWorker>,
    sub: rayfarm_protocol::Submission,
    local: &rayfarm_core::Film,
) {
    let job = submit(&m.addr, sub).await;
    m.wait_done(job).await;
    m.assert_exactly_once(job);
    assert_same_image(&m.master.film(job).unwrap(), local);
    for w in workers {
        w.drain().await.unwrap();
    }
    m.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_textured_scene_renders_on_the_farm_as_it_does_locally() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 2, Arc::new(CoreRenderer), cache.path());
    let sub = load_repo_scene("scenes/textured/cornell-textured.pbrt", 4, (40, 30), 8);
    // Its two images travel as assets beside the meshes, each once.
    assert_eq!(image_assets(&sub), 2);
    let all_bytes: u64 = sub.assets.iter().map(|(_, b)| b.len() as u64).sum();
    let local = local_film(&sub);
    let job = submit(&m.addr, sub).await;
    let status = m.wait_done(job).await;
    m.assert_exactly_once(job);
    assert_same_image(&m.master.film(job).unwrap(), &local);
    // Every asset reached each worker at most once (they share a cache directory, so
    // the second may find it there), as the file was saved (the PNG, not its texels).
    let sent = status.asset_bytes_sent;
    assert!(
        sent >= all_bytes && sent <= 2 * all_bytes,
        "{sent} of {all_bytes}"
    );
    assert!(all_bytes < 12_000, "{all_bytes} bytes of assets");
    for w in workers {
        w.drain().await.unwrap();
    }
    m.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_environment_map_seen_through_a_portal_renders_on_the_farm_as_locally() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 3, Arc::new(CoreRenderer), cache.path());
    let sub = load_repo_scene("core/tests/data/pbrt_v4/env_portal.pbrt", 4, (24, 24), 6);
    // The map travels as an image asset, once.
    assert_eq!(image_assets(&sub), 1);
    let local = local_film(&sub);
    farm_matches_local(m, workers, sub, &local).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn image_lights_and_the_light_tree_render_on_the_farm_as_locally() {
    // A goniometric and a projection light (their images as assets), a point and a spot,
    // each with `power`: the light tree (bvh) chooses among them.
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 3, Arc::new(CoreRenderer), cache.path());
    let sub = load_repo_scene("core/tests/data/pbrt_v4/light_power.pbrt", 4, (24, 24), 6);
    assert_eq!(image_assets(&sub), 2);
    let local = local_film(&sub);
    farm_matches_local(m, workers, sub, &local).await;
    // Area lights emitting an image (an asset too).
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 2, Arc::new(CoreRenderer), cache.path());
    let sub = load_repo_scene(
        "core/tests/data/pbrt_v4/light_area_image.pbrt",
        4,
        (24, 24),
        6,
    );
    assert_eq!(image_assets(&sub), 1);
    let local = local_film(&sub);
    farm_matches_local(m, workers, sub, &local).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scene_with_media_renders_on_three_workers_as_it_does_locally() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 3, Arc::new(CoreRenderer), cache.path());
    // Smoke in an interface sphere under a spot light: volpath, spectral, per-segment RNGs.
    let sub = load_repo_scene(
        "core/tests/data/pbrt_v4/medium_sphere.pbrt",
        8,
        (32, 32),
        12,
    );
    assert_eq!(sub.description.media.len(), 1);
    let local = local_film(&sub);
    assert!(local.mean_rgb()[0] > 0.1, "{:?}", local.mean_rgb());
    farm_matches_local(m, workers, sub, &local).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_nanovdb_medium_renders_on_three_workers_as_it_does_locally() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 3, Arc::new(CoreRenderer), cache.path());
    // Density and temperature grids read from a NanoVDB file, which travels by hash.
    let sub = load_repo_scene(
        "core/tests/data/pbrt_v4/medium_nanovdb.pbrt",
        8,
        (24, 24),
        9,
    );
    let grids: Vec<_> = sub
        .description
        .referenced_assets()
        .into_iter()
        .filter(|(_, kind)| *kind == rayfarm_core::description::AssetKind::NanoVdb)
        .collect();
    assert_eq!(grids.len(), 1);
    assert!(sub.assets.iter().any(|(id, _)| *id == grids[0].0));
    let local = local_film(&sub);
    farm_matches_local(m, workers, sub, &local).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn patches_and_subdivision_surfaces_render_on_the_farm_as_locally() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 2, Arc::new(CoreRenderer), cache.path());
    // A PLY file's quads travel as a patch asset beside its triangle's mesh asset.
    let sub = load_repo_scene(
        "core/tests/data/pbrt_v4/shapes_bilinear.pbrt",
        4,
        (24, 24),
        6,
    );
    let kinds: Vec<_> = sub
        .description
        .referenced_assets()
        .into_iter()
        .map(|(_, k)| k)
        .collect();
    assert!(kinds.contains(&rayfarm_core::description::AssetKind::Patches));
    let local = local_film(&sub);
    farm_matches_local(m, workers, sub, &local).await;
    // Control meshes travel; each worker subdivides them as the local build does.
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let workers = TestWorker::start_many(&m.addr, 2, Arc::new(CoreRenderer), cache.path());
    let sub = load_repo_scene(
        "core/tests/data/pbrt_v4/shapes_loopsubdiv.pbrt",
        4,
        (24, 24),
        6,
    );
    let local = local_film(&sub);
    farm_matches_local(m, workers, sub, &local).await;
}
