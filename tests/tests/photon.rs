//! The photon pass across the farm: workers shoot photon buckets, the master merges them
//! into one map per pass and hands it out by content hash before the pass's gather
//! buckets. Three workers give the local render's image bit for bit, for the three photon
//! integrators, and a worker lost holding photon buckets mid-pass loses nothing: they
//! are shot again elsewhere and the image does not change. An adaptive photon job shoots
//! each photon pass its adaptive pass reads once, for all its tiles, and gives the local
//! adaptive render's image. A job of more passes than threads renders pass-parallel:
//! each bucket shoots its own pass, no map goes out, and the image is the same.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use futures::{SinkExt, StreamExt};
use rayfarm_core::description::{CausticDesc, IntegratorKind, PhotonDesc};
use rayfarm_core::photon::record::PHOTON_BYTES;
use rayfarm_protocol::{MasterToWorker, NodeReport, Split, Submission, WorkerToMaster};
use rayfarm_tests::{
    TestMaster, TestWorker, assert_same_image, cornell, local_adaptive, local_film, submit,
};
use rayfarm_worker::CoreRenderer;

/// Photon paths per pass: three photon buckets of the master's 8192 (Jensen's pass 0 would
/// be sppm's, the same map by content: its workers would find it in their cache).
fn photons(which: Photons) -> u32 {
    match which {
        Photons::Jensen => 21_000,
        Photons::Sppm | Photons::Caustics => 20_000,
    }
}

/// The photon integrators.
#[derive(Clone, Copy, Debug)]
enum Photons {
    Sppm,
    Jensen,
    /// `causticpath`, on the Cornell box with spheres (`scenes/cornell-caustics.pbrt`).
    Caustics,
}

/// Our Cornell box, 40×30 at `spp`, with a photon integrator.
fn photon_box(spp: u32, which: Photons) -> Submission {
    let photons = PhotonDesc {
        radius: 30.0,
        photons_per_pass: Some(photons(which)),
    };
    let mut sub = match which {
        Photons::Sppm | Photons::Jensen => cornell(spp, (40, 30), Split::Pixels, 8),
        Photons::Caustics => {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../scenes/cornell-caustics.pbrt");
            rayfarm_master::submission::load(&path, Some(spp), Some((40, 30)), Split::Pixels, 8, 0)
                .expect("cornell-caustics.pbrt loads")
        }
    };
    sub.description.integrator.kind = match which {
        Photons::Sppm => IntegratorKind::Sppm(photons),
        Photons::Jensen => IntegratorKind::PhotonMap(photons),
        Photons::Caustics => IntegratorKind::CausticPath(CausticDesc {
            radius: Some(photons.radius),
            photons_per_pass: photons.photons_per_pass,
        }),
    };
    sub
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_workers_shoot_and_gather_the_local_image_bit_for_bit() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 3, Arc::new(CoreRenderer), cache.path());
    m.wait_job_nodes(3).await;
    for (which, spp, passes) in [
        (Photons::Sppm, 3, 3),
        (Photons::Jensen, 2, 1),
        (Photons::Caustics, 3, 3),
    ] {
        let sub = photon_box(spp, which);
        let local = local_film(&sub);
        assert!(local.mean_rgb().iter().all(|&c| c > 0.01), "black box");
        let received: u64 = workers
            .iter()
            .map(|w| w.stats.asset_bytes_received.load(Ordering::Relaxed))
            .sum();
        let job = submit(&m.addr, sub).await;
        let status = m.wait_done(job).await;
        m.assert_exactly_once(job);
        // Per pass: three photon buckets and the 32-pixel tiles of the gather (2 × 1), and
        // the rest of any gather bucket split at the tail (the no-tail policy's).
        assert!(status.buckets >= passes * (3 + 2), "{status:?}");
        assert_eq!(status.buckets_done, status.buckets, "{status:?}");
        // Its status tells the passes: the last one gathered, each shot once.
        let p = status.photons.expect("a photon job reports its passes");
        assert_eq!(
            (p.pass + 1, p.passes, p.shooting),
            (passes, passes, false),
            "{p:?}"
        );
        assert_eq!(p.emitted, passes as u64 * photons(which) as u64, "{p:?}");
        assert!(p.stored > 0);
        assert_same_image(&m.master.film(job).unwrap(), &local);
        // The maps went out as assets (at least one worker fetched each pass's).
        let after: u64 = workers
            .iter()
            .map(|w| w.stats.asset_bytes_received.load(Ordering::Relaxed))
            .sum();
        eprintln!(
            "{which:?} {spp} spp: {passes} photon passes of {} paths, {} photons stored; \
             {} map bytes fetched by 3 workers",
            photons(which),
            p.stored,
            after - received
        );
        assert!(
            after - received >= p.stored * PHOTON_BYTES as u64,
            "not every pass's map was fetched: {} bytes",
            after - received
        );
    }
    for w in workers {
        w.drain().await.unwrap();
    }
    m.stop().await;
}

/// A worker that registers, takes photon buckets, and vanishes without shooting them.
async fn take_photons_and_vanish(addr: &str) -> usize {
    let mut conn = rayfarm_tests::raw_worker(addr, "vanishing").await;
    let report = NodeReport {
        name: "vanishing".into(),
        cores: 2,
        threads: 2,
        ..Default::default()
    };
    conn.send(WorkerToMaster::Register(report)).await.unwrap();
    conn.send(WorkerToMaster::Request { count: 2 })
        .await
        .unwrap();
    let mut held = 0;
    tokio::time::timeout(Duration::from_secs(20), async {
        while let Some(Ok(msg)) = conn.next().await {
            if let MasterToWorker::Photons { bucket, .. } = msg {
                assert_eq!(bucket.pass, 0);
                held += 1;
                if held == 2 {
                    break;
                }
            }
        }
    })
    .await
    .expect("photon buckets were assigned");
    // Gone mid-pass: no goodbye, no photons.
    drop(conn);
    held
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn photon_buckets_of_a_lost_worker_are_shot_again_and_the_image_is_unchanged() {
    let m = TestMaster::start(Duration::from_millis(100)).await;
    let sub = photon_box(2, Photons::Sppm);
    let local = local_film(&sub);
    let job = submit(&m.addr, sub).await;
    assert_eq!(take_photons_and_vanish(&m.addr).await, 2);
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 2, Arc::new(CoreRenderer), cache.path());
    m.wait_done(job).await;
    m.assert_exactly_once(job);
    let (c, _) = m.master.counters(job).unwrap();
    assert!(c.reassigned >= 2, "{c:?}");
    assert_same_image(&m.master.film(job).unwrap(), &local);
    for w in workers {
        w.drain().await.unwrap();
    }
    m.stop().await;
}

/// Photon passes a farm shoots for an adaptive job, planned here as the master plans
/// them: each adaptive pass (rendered locally, so the next is planned from the same
/// film) shoots, in order, every photon pass its tiles' samples read, except a first
/// that is the map it holds from the pass before (Jensen's single map is shot once).
fn photon_passes_shot(sub: &Submission) -> u64 {
    let scene = rayfarm_tests::local_scene(sub);
    let setup = scene.photon_setup().expect("a photon-mapped scene");
    let (w, h) = scene.resolution();
    let mut plan =
        rayfarm_core::adaptive::Plan::new(w, h, sub.target_error.unwrap(), scene.spp()).unwrap();
    let mut film = rayfarm_core::Film::new(w, h);
    let (mut shots, mut held) = (0, None);
    loop {
        let pass = plan.next_pass(&film).unwrap();
        if pass.is_empty() {
            return shots;
        }
        for photon_pass in setup.buckets_by_pass(&pass, scene.spp()).into_keys() {
            if held != Some(photon_pass) {
                shots += 1;
                held = Some(photon_pass);
            }
        }
        rayfarm_core::render::render_into_film(&scene, &pass, 2, &mut film, &|_| {});
    }
}

/// An adaptive photon job's target and cap: measured on this 40×30 box, sppm's tiles end
/// at 192 and 256 spp in four adaptive passes, and the fourth goes back to photon passes
/// the third shot (for tiles that stopped lower then), 320 shots of 256 passes.
const TARGET: f64 = 0.05;
const MAX_SPP: u32 = 256;
/// Photon paths per pass of that job (one photon bucket).
const ADAPTIVE_PHOTONS: u32 = 4096;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_adaptive_photon_job_shoots_each_pass_once_for_all_its_tiles() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 2, Arc::new(CoreRenderer), cache.path());
    m.wait_job_nodes(2).await;
    for which in [Photons::Sppm, Photons::Jensen] {
        let mut sub = photon_box(1, which);
        if let IntegratorKind::Sppm(p) | IntegratorKind::PhotonMap(p) =
            &mut sub.description.integrator.kind
        {
            p.photons_per_pass = Some(ADAPTIVE_PHOTONS);
        }
        rayfarm_master::submission::make_adaptive(&mut sub, TARGET, Some(MAX_SPP));
        let shots = photon_passes_shot(&sub);
        let (local, _) = local_adaptive(&sub);
        let job = submit(&m.addr, sub).await;
        let status = m.wait_done(job).await;
        m.assert_exactly_once(job);
        let plan = status.adaptive.expect("an adaptive job reports its plan");
        assert!(plan.pass >= 2 && plan.spp_min < plan.spp_max, "{plan:?}");
        let p = status.photons.expect("a photon job reports its passes");
        // Before, each of a pass's buckets shot its photon passes itself: none merged.
        assert_eq!(
            p.emitted,
            shots * ADAPTIVE_PHOTONS as u64,
            "{which:?} {p:?}"
        );
        let distinct = match which {
            Photons::Jensen => 1,
            _ => plan.spp_max,
        };
        assert_eq!(p.passes, distinct, "{p:?}");
        if let Photons::Sppm = which {
            assert!(shots > distinct as u64, "no pass was shot again: {shots}");
        }
        assert_same_image(&m.master.film(job).unwrap(), &local);
        eprintln!(
            "{which:?} adaptive to {TARGET}: {} passes, {}–{} spp; {shots} photon passes shot \
             ({distinct} distinct), {} buckets",
            plan.pass, plan.spp_min, plan.spp_max, status.buckets
        );
    }
    for w in workers {
        w.drain().await.unwrap();
    }
    m.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_of_more_passes_than_threads_shoots_each_pass_on_the_worker_that_gathers_it() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let workers = TestWorker::start_many(&m.addr, 2, Arc::new(CoreRenderer), cache.path());
    m.wait_job_nodes(2).await;
    // Eight passes, two threads: `auto` renders it pass-parallel; `samples` with fewer
    // buckets than passes gets one a pass all the same.
    for (which, split, buckets) in [
        (Photons::Sppm, Split::Auto, 0),
        (Photons::Caustics, Split::Samples, 2),
    ] {
        let mut sub = photon_box(8, which);
        sub.split = split;
        sub.buckets = buckets;
        let local = local_film(&sub);
        let assets_bytes: u64 = sub.assets.iter().map(|(_, b)| b.len() as u64).sum();
        let fetched = || -> u64 {
            workers
                .iter()
                .map(|w| w.stats.asset_bytes_received.load(Ordering::Relaxed))
                .sum()
        };
        let before = fetched();
        let job = submit(&m.addr, sub).await;
        let status = m.wait_done(job).await;
        m.assert_exactly_once(job);
        assert_eq!(status.split, Split::Samples, "{which:?}");
        assert!(status.photons.is_none(), "staged: {:?}", status.photons);
        // One pass a bucket (more buckets only where the tail was split).
        assert!(status.buckets >= 8, "{status:?}");
        let blocks = m.master.report(job).expect("a report").blocks;
        let passes: Vec<u32> = blocks.iter().map(|b| b.bucket.samples.len()).collect();
        assert!(
            passes.iter().all(|&n| n == 1),
            "{which:?}: samples per block {passes:?}"
        );
        // The scene's own assets, at most once per worker, and nothing else.
        let scene_bytes: u64 = 2 * assets_bytes;
        assert!(
            fetched() - before <= scene_bytes,
            "{which:?}: a photon map went over the wire ({} bytes fetched, the scene has {})",
            fetched() - before,
            scene_bytes / 2
        );
        assert_same_image(&m.master.film(job).unwrap(), &local);
    }
    for w in workers {
        w.drain().await.unwrap();
    }
    m.stop().await;
}
