//! A finished job reports the error its image estimates of itself: in its status and in
//! its EXR, the same figure; positive for a noisy scene, zero where every sample of a
//! pixel is the same (a camera that sees only a uniform sky).

use std::sync::Arc;
use std::time::Duration;

use rayfarm_core::description::LightDesc;
use rayfarm_core::image::{ESTIMATED_REL_MSE, ESTIMATED_UNKNOWN_PIXELS, read_exr_attributes};
use rayfarm_protocol::{JobId, Split};
use rayfarm_tests::{TestMaster, TestWorker, cornell, quad_submission, submit};
use rayfarm_worker::CoreRenderer;

/// The `rayfarm.estimated_*` attributes of the job's EXR: (relMSE, unknown pixels).
fn written_estimate(m: &TestMaster, job: JobId) -> (f64, u64) {
    let attrs = read_exr_attributes(&m.dir.path().join(format!("{job}.exr"))).unwrap();
    let get = |name: &str| {
        attrs
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no {name} in {attrs:?}"))
            .1
            .clone()
    };
    (
        get(ESTIMATED_REL_MSE).parse().unwrap(),
        get(ESTIMATED_UNKNOWN_PIXELS).parse().unwrap(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_finished_job_reports_its_estimated_error_in_status_and_exr() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let w = TestWorker::start(&m.addr, "w", 2, Arc::new(CoreRenderer), cache.path());

    // Noisy: the Cornell box at 8 spp, its samples split over buckets.
    let job = submit(&m.addr, cornell(8, (16, 16), Split::Samples, 4)).await;
    // Not known while the job runs.
    assert_eq!(m.job(job).estimated_error, None);
    let noisy = m.wait_done(job).await;
    let e = noisy.estimated_error.expect("a done job has an estimate");
    assert!(e.rel_mse.is_finite() && e.rel_mse > 0.0, "{e:?}");
    assert_eq!((e.pixels, e.unknown), (256, 0));
    // 8 spp of a path tracer: a relative error of some percent, not 1e-9 nor 100.
    assert!((1e-5..1.0).contains(&e.rel_mse), "{e:?}");
    assert_eq!(written_estimate(&m, job), (e.rel_mse, 0));

    // Constant: no shapes, only a uniform sky; every sample of every pixel is the same.
    let mut sky = quad_submission(8, 6, 4, 3);
    sky.description.shapes.clear();
    sky.description.materials.clear();
    sky.description.assets.clear();
    sky.assets.clear();
    sky.description.lights = vec![LightDesc::Infinite {
        spectrum: None,
        radiance: glam::Vec3::splat(0.5),
    }];
    let job = submit(&m.addr, sky).await;
    let flat = m.wait_done(job).await;
    let film = m.master.film(job).unwrap();
    assert!(
        film.mean_rgb().iter().all(|&c| (c - 0.5).abs() < 1e-6),
        "the sky renders {:?}",
        film.mean_rgb()
    );
    let e = flat.estimated_error.expect("a done job has an estimate");
    assert_eq!((e.rel_mse, e.pixels, e.unknown), (0.0, 48, 0), "{e:?}");
    assert_eq!(written_estimate(&m, job), (0.0, 0));

    w.drain().await.unwrap();
    m.stop().await;
}
