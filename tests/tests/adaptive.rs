//! Adaptive sampling on the farm: a job sampled to a target error is the same image bit
//! for bit whether one worker or three render it, and the same as a local adaptive
//! render; its tiles end with different sample counts; a bad target is refused at
//! submit, naming the field.

use std::sync::Arc;
use std::time::Duration;

use rayfarm_master::submission::make_adaptive;
use rayfarm_protocol::{ClientToMaster, MasterToClient, Split, Submission};
use rayfarm_tests::{TestMaster, TestWorker, assert_same_image, cornell, local_adaptive, submit};
use rayfarm_worker::CoreRenderer;

/// Target and cap: measured on this 48×48 box, the quietest tiles stop at 48 spp (the
/// plan takes them below the target) while the tiles with the light's edge and the
/// shadowed corners go on to 64 (the cap).
const TARGET: f64 = 0.15;
const MAX_SPP: u32 = 64;

fn adaptive_cornell() -> Submission {
    let mut sub = cornell(16, (48, 48), Split::Auto, 0);
    // The target is set for RGB transport's noise (spectral takes every tile to the cap).
    sub.description.integrator.colour = rayfarm_core::description::ColourMode::Rgb;
    make_adaptive(&mut sub, TARGET, Some(MAX_SPP));
    sub
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_worker_and_three_give_the_same_adaptive_image() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let cache = tempfile::tempdir().unwrap();
    let start = |i: usize| {
        TestWorker::start(
            &m.addr,
            &format!("w{i}"),
            1,
            Arc::new(CoreRenderer),
            &cache.path().join(i.to_string()),
        )
    };
    let mut workers = vec![start(0)];
    m.wait_job_nodes(1).await;
    let one = submit(&m.addr, adaptive_cornell()).await;
    let done = m.wait_done(one).await;
    m.assert_exactly_once(one);
    let plan = done.adaptive.expect("an adaptive job reports its plan");
    assert!(plan.pass >= 2, "one pass only: {plan:?}");

    workers.push(start(1));
    workers.push(start(2));
    m.wait_job_nodes(3).await;
    let three = submit(&m.addr, adaptive_cornell()).await;
    let done3 = m.wait_done(three).await;
    m.assert_exactly_once(three);
    assert_eq!(done3.adaptive, Some(plan));
    let busy = m
        .master
        .status()
        .nodes
        .iter()
        .filter(|n| n.buckets_done > 0)
        .count();
    assert!(busy >= 2, "the second job was not spread over workers");

    let film1 = m.master.film(one).unwrap();
    let film3 = m.master.film(three).unwrap();
    assert_same_image(&film1, &film3);
    let (local, local_estimate) = local_adaptive(&adaptive_cornell());
    assert_same_image(&film1, &local);
    // The error it reports is its plan's (two-block, what the tiles stopped on), in its
    // status and in its EXR, not the pixel variance's (which Sobol' points inflate).
    assert_eq!(done.estimated_error, Some(local_estimate));
    let attrs =
        rayfarm_core::image::read_exr_attributes(&m.dir.path().join(format!("{one}.exr"))).unwrap();
    let written = attrs
        .iter()
        .find(|(n, _)| n == rayfarm_core::image::ESTIMATED_REL_MSE)
        .map(|(_, v)| v.parse::<f64>().unwrap());
    assert_eq!(written, Some(local_estimate.rel_mse));
    let pixel_variance = rayfarm_core::estimate::estimate(film1.pixels());
    assert_ne!(pixel_variance.rel_mse, local_estimate.rel_mse);

    // Tiles differ in samples: some stopped early, some went on to the cap.
    let spp: Vec<u32> = film1.pixels().iter().map(|p| p.samples).collect();
    let (lo, hi) = (*spp.iter().min().unwrap(), *spp.iter().max().unwrap());
    assert!(lo < hi && hi == MAX_SPP, "per-pixel samples {lo}..{hi}");
    assert_eq!(
        done.samples_total,
        film1.samples() + film1.bad_samples(),
        "samples_total is what the plan gave"
    );
    // The written EXR says so too: its spp layer.
    let (_, _, exr_spp) =
        rayfarm_core::image::read_exr_channel(&m.dir.path().join(format!("{one}.exr")), "spp")
            .expect("the EXR has an spp layer");
    assert!(exr_spp.contains(&(lo as f32)) && exr_spp.contains(&(MAX_SPP as f32)));

    for w in workers {
        w.drain().await.unwrap();
    }
    m.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_target_error_is_refused_at_submit() {
    let m = TestMaster::start(Duration::from_millis(200)).await;
    let mut c = rayfarm_tests::client(&m.addr).await;
    for e in [0.0, 1.5, f64::NAN] {
        let mut sub = adaptive_cornell();
        sub.target_error = Some(e);
        match c
            .request(ClientToMaster::Submit(Box::new(sub)))
            .await
            .unwrap()
        {
            MasterToClient::Error { message } => {
                assert!(message.contains("target_error"), "{e}: {message}");
            }
            other => panic!("target error {e} accepted: {other:?}"),
        }
    }
    assert!(m.master.status().jobs.is_empty());
    m.stop().await;
}
