//! Entry points for the fuzz targets (`fuzz/`) that reach into the master, and their
//! regression tests: a whole submission decoded and validated, and a worker's messages
//! (asset requests above all) played against the master's state. Not an API to build on.
//!
//! Each function must return, whatever the bytes: no panic, no unbounded allocation,
//! no hang. The regression tests run the inputs kept under `testdata/fuzz/<target>/`
//! through these same functions.

use std::path::Path;
use std::time::Duration;

use rayfarm_protocol::fuzzing::messages;
use rayfarm_protocol::{ClientToMaster, NodeReport, Split, Submission, WorkerToMaster};
use tokio::sync::mpsc;

use crate::state::{Reply, State};
use crate::validate::{Limits, check_block, validate};

/// Bounds small enough that a submission cannot make a run allocate much.
fn limits() -> Limits {
    Limits {
        max_side: 256,
        max_pixels: 1 << 16,
        max_spp: 64,
        max_asset_bytes: 1 << 20,
        max_scene_bytes: 1 << 20,
        max_image_bytes: 4 << 20,
    }
}

/// `data` as a client's frames: each `Submit` validated as the master validates one.
pub fn submission(data: &[u8]) {
    for msg in messages::<ClientToMaster>(data) {
        if let ClientToMaster::Submit(sub) = msg {
            let _ = validate(&sub, &limits());
        }
    }
}

/// A scene of two meshes: a job with two assets.
const TWO_MESHES: &str = r#"
LookAt 0 0 5  0 0 0  0 1 0
Camera "perspective" "float fov" 45
Film "rgb" "integer xresolution" 8 "integer yresolution" 8
Sampler "sobol" "integer pixelsamples" 1
WorldBegin
LightSource "point" "rgb I" [10 10 10]
Shape "trianglemesh" "point3 P" [0 0 0  1 0 0  0 1 0] "integer indices" [0 1 2]
Shape "trianglemesh" "point3 P" [0 0 1  1 0 1  0 1 1] "integer indices" [0 1 2]
"#;

/// The job of [`TWO_MESHES`], ready to submit.
pub(crate) fn two_mesh_job() -> Submission {
    let parsed = rayfarm_core::parse::parse_pbrt_str(TWO_MESHES, Path::new("fuzz.pbrt"))
        .expect("the fuzz scene parses");
    let assets = parsed
        .assets
        .ids()
        .map(|id| (*id, parsed.assets.get(id).expect("listed").to_vec()))
        .collect();
    Submission {
        name: "fuzz".into(),
        description: parsed.description,
        assets,
        priority: 0,
        split: Split::Pixels,
        buckets: 4,
        target_error: None,
    }
}

/// A worker that was sent the job of [`TWO_MESHES`] says `data` (frames of
/// `WorkerToMaster`, checked as its connection checks them), and its connection takes
/// what is queued for it after every third message. The master's queue for it never
/// holds more than the job's two assets, however it asks.
pub fn worker_messages(data: &[u8]) {
    play_worker(data);
}

/// [`worker_messages`], returning the state and the worker.
fn play_worker(data: &[u8]) -> (State, rayfarm_protocol::WorkerId) {
    let sub = two_mesh_job();
    let assets = validate(&sub, &limits()).expect("the fuzz scene is valid");
    let mut st = State::new(Duration::from_secs(60), crate::scheduler::POLICIES[0]);
    st.submit(sub, assets);
    let (tx, mut rx) = mpsc::unbounded_channel();
    let report = NodeReport {
        threads: 1,
        ..Default::default()
    };
    let w = st.register(report, tx);
    st.on_worker_message(w, WorkerToMaster::Request { count: 1 });
    for (i, m) in messages::<WorkerToMaster>(data).into_iter().enumerate() {
        if let WorkerToMaster::BlockDone { block, .. } = &m
            && check_block(block).is_err()
        {
            break;
        }
        if st.on_worker_message(w, m) != Reply::Continue {
            break;
        }
        assert!(st.assets_waiting(w) <= 2, "an asset queued twice");
        if i % 3 == 2 {
            while st.next_asset(w).is_some() {}
        }
        while rx.try_recv().is_ok() {}
    }
    (st, w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayfarm_protocol::frame::encode_frame;

    /// Every input kept in `testdata/fuzz/<target>/` goes through its target again.
    fn replay(target: &str, run: fn(&[u8])) {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("testdata/fuzz")
            .join(target);
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            run(&std::fs::read(entry.unwrap().path()).unwrap());
            n += 1;
        }
        assert!(n > 0, "no inputs in {}", dir.display());
    }

    #[test]
    fn kept_submission_inputs_end_without_panicking() {
        replay("submission", submission);
    }

    #[test]
    fn kept_worker_inputs_end_without_panicking() {
        replay("worker", worker_messages);
    }

    /// Writes the seeds (run by hand after a change of the messages:
    /// `cargo test -p rayfarm-master --lib fuzzing::tests::write_seeds -- --ignored`).
    #[test]
    #[ignore]
    fn write_seeds() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/fuzz");
        let submit = ClientToMaster::Submit(Box::new(two_mesh_job()));
        let write = |target: &str, name: &str, bytes: Vec<u8>| {
            std::fs::create_dir_all(dir.join(target)).unwrap();
            std::fs::write(dir.join(target).join(name), bytes).unwrap();
        };
        write(
            "submission",
            "seed-submit",
            encode_frame(&submit, 1 << 16).unwrap(),
        );
        let ids = two_mesh_job().description.assets;
        let job = rayfarm_protocol::JobId(1);
        let mut frames = Vec::new();
        for m in [
            WorkerToMaster::AssetRequest {
                job,
                ids: vec![ids[0]; 100],
            },
            WorkerToMaster::Heartbeat(Default::default()),
            WorkerToMaster::AssetRequest {
                job,
                ids: ids.clone(),
            },
            WorkerToMaster::Request { count: 2 },
            WorkerToMaster::AssetRequest {
                job: rayfarm_protocol::JobId(2),
                ids,
            },
        ] {
            frames.extend(encode_frame(&m, 1 << 16).unwrap());
        }
        write("worker", "seed-asset-requests", frames);
    }

    #[test]
    fn a_thousand_requests_for_one_asset_queue_it_once() {
        let sub = two_mesh_job();
        let ids = sub.description.assets.clone();
        let mut frames = Vec::new();
        let ask = WorkerToMaster::AssetRequest {
            job: rayfarm_protocol::JobId(1),
            ids: vec![ids[0]; 1000],
        };
        for _ in 0..2 {
            frames.extend(encode_frame(&ask, 1 << 16).unwrap());
        }
        let (mut st, w) = play_worker(&frames);
        assert_eq!(st.assets_waiting(w), 1);
        assert!(st.next_asset(w).is_some());
        assert!(st.next_asset(w).is_none());
    }
}
