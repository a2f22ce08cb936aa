//! Writing a finished job's image into the data dir: `JOB.exr` (with the job's
//! attributes and its estimated error) and `JOB.png`.
//!
//! Runs on a blocking thread; must not hold the master's state lock.

use std::path::{Path, PathBuf};

use rayfarm_core::Film;
use rayfarm_core::estimate::{ErrorEstimate, estimate};
use rayfarm_core::image;

use crate::scheduler::JobCounters;
use crate::state::{Job, JobTimes};

/// Paths of a job's images.
pub fn paths(data_dir: &Path, job: rayfarm_protocol::JobId) -> (PathBuf, PathBuf) {
    (
        data_dir.join(format!("{job}.exr")),
        data_dir.join(format!("{job}.png")),
    )
}

/// Writes both images, with `attributes` in the EXR header followed by the job's
/// estimated error ([`image::ExrMeta::push_estimate`]): `estimated`, the figure its status
/// reports, or else [`estimate`] over the film's pixels.
pub fn write(
    exr: &Path,
    png: &Path,
    film: &Film,
    attributes: Vec<(String, String)>,
    estimated: Option<ErrorEstimate>,
) -> Result<(), String> {
    let mut meta = image::ExrMeta { attributes };
    meta.push_estimate(&estimated.unwrap_or_else(|| estimate(film.pixels())));
    // Made 0600 first: the writers open them with `File::create`, which keeps the mode.
    for path in [exr, png] {
        rayfarm_protocol::private::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    image::write_exr(exr, film, &meta).map_err(|e| format!("{}: {e}", exr.display()))?;
    image::write_png(png, film).map_err(|e| format!("{}: {e}", png.display()))?;
    Ok(())
}

/// Seconds from the job's first assignment to its end.
const RENDER_SECONDS: &str = "rayfarm.render_seconds";
/// Seconds from its submission to its end.
const ELAPSED_SECONDS: &str = "rayfarm.elapsed_seconds";
/// Buckets in the job.
const BUCKETS: &str = "rayfarm.buckets";
/// Camera samples merged (an adaptive job's are not its pixels × its spp cap).
const SAMPLES: &str = "rayfarm.samples";

/// What a finished job's EXR header says of it (before its estimated error, which
/// [`write`] adds): which job and scene, how it was cut and rendered, how long it took,
/// and an adaptive job's plan.
pub(crate) fn attributes(
    id: rayfarm_protocol::JobId,
    job: &Job,
    buckets: u32,
    counters: &JobCounters,
) -> Vec<(String, String)> {
    let times = job.times();
    let mut attrs = vec![
        ("rayfarm.job".into(), id.to_string()),
        ("rayfarm.scene".into(), job.name.clone()),
        ("rayfarm.split".into(), job.split.to_string()),
        (BUCKETS.into(), buckets.to_string()),
        (SAMPLES.into(), job.samples_done.to_string()),
        ("rayfarm.reassigned".into(), counters.reassigned.to_string()),
        (RENDER_SECONDS.into(), format!("{:.6}", times.running_s)),
        (ELAPSED_SECONDS.into(), format!("{:.6}", times.elapsed_s)),
    ];
    if let Some(p) = job.adaptive.as_ref().map(|p| p.progress()) {
        attrs.extend([
            ("rayfarm.target_error".into(), p.target_error.to_string()),
            ("rayfarm.max_spp".into(), p.max_spp.to_string()),
            ("rayfarm.passes".into(), p.pass.to_string()),
            (
                "rayfarm.tiles_converged".into(),
                format!("{}/{}", p.converged, p.tiles),
            ),
        ]);
    }
    attrs
}

/// What a finished job's EXR header says of it, for a restarted master's status: its
/// buckets, its estimated error (`rayfarm.estimated_*`), how long it took and how many
/// samples it merged (the last two absent from images written before the master
/// recorded them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Summary {
    pub(crate) buckets: u32,
    pub(crate) estimated_error: Option<ErrorEstimate>,
    pub(crate) times: Option<JobTimes>,
    pub(crate) samples: Option<u64>,
}

/// Reads [`Summary`] from `job`'s EXR in `data_dir` (its header only) for an image of
/// `pixels`; `None` when the file or its `rayfarm.buckets` is missing.
pub(crate) fn written_summary(
    data_dir: &Path,
    job: rayfarm_protocol::JobId,
    pixels: u64,
) -> Option<Summary> {
    let attrs = image::read_exr_attributes(&paths(data_dir, job).0).ok()?;
    let times = match (
        image::attribute(&attrs, RENDER_SECONDS),
        image::attribute(&attrs, ELAPSED_SECONDS),
    ) {
        (Some(running_s), Some(elapsed_s)) => Some(JobTimes {
            running_s,
            elapsed_s,
        }),
        _ => None,
    };
    Some(Summary {
        buckets: image::attribute(&attrs, BUCKETS)?,
        estimated_error: image::estimate_from_attributes(&attrs, pixels),
        times,
        samples: image::attribute(&attrs, SAMPLES),
    })
}
