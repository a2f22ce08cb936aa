//! The photon pass across the farm: workers shoot photon buckets, the master merges them
//! into one map per pass and hands it out by content hash before the pass's gather
//! buckets. Three workers give the local render's image bit for bit, for the three photon
//! integrators, and a worker lost holding photon buckets mid-pass loses nothing: they
//! are shot again elsewhere and the image does not change.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use futures::{SinkExt, StreamExt};
use rayfarm_core::description::{CausticDesc, IntegratorKind, PhotonDesc};
use rayfarm_core::photon::record::PHOTON_BYTES;
use rayfarm_protocol::{MasterToWorker, NodeReport, Split, Submission, WorkerToMaster};
use rayfarm_tests::{TestMaster, TestWorker, assert_same_image, cornell, local_film, submit};
use rayfarm_worker::CoreRenderer;

/// Photon paths per pass: three photon buckets of the master's 8192.
const PHOTONS: u32 = 20_000;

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
        photons_per_pass: Some(PHOTONS),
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
        assert_eq!(p.emitted, passes as u64 * PHOTONS as u64, "{p:?}");
        assert!(p.stored > 0);
        assert_same_image(&m.master.film(job).unwrap(), &local);
        // The maps went out as assets (at least one worker fetched each pass's).
        let after: u64 = workers
            .iter()
            .map(|w| w.stats.asset_bytes_received.load(Ordering::Relaxed))
            .sum();
        eprintln!(
            "{which:?} {spp} spp: {passes} photon passes of {PHOTONS} paths, {} photons stored; \
             {} map bytes fetched by 3 workers",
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
