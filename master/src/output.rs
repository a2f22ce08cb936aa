//! Writing a finished job's image into the data dir: `JOB.exr` (with the job's
//! attributes and its estimated error) and `JOB.png`.
//!
//! Runs on a blocking thread; must not hold the master's state lock.

use std::path::{Path, PathBuf};

use rayfarm_core::Film;
use rayfarm_core::estimate::{ErrorEstimate, estimate};
use rayfarm_core::image;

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
    image::write_exr(exr, film, &meta).map_err(|e| format!("{}: {e}", exr.display()))?;
    image::write_png(png, film).map_err(|e| format!("{}: {e}", png.display()))?;
    Ok(())
}

/// What a finished job's EXR header says of it: its buckets (`rayfarm.buckets`) and its
/// estimated error (`rayfarm.estimated_*`), for a restarted master's status.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Summary {
    pub(crate) buckets: u32,
    pub(crate) estimated_error: Option<ErrorEstimate>,
}

/// Reads [`Summary`] from `job`'s EXR in `data_dir` (its header only) for an image of
/// `pixels`; `None` when the file or its `rayfarm.buckets` is missing.
pub(crate) fn written_summary(
    data_dir: &Path,
    job: rayfarm_protocol::JobId,
    pixels: u64,
) -> Option<Summary> {
    let attrs = image::read_exr_attributes(&paths(data_dir, job).0).ok()?;
    let buckets = attrs.iter().find(|(n, _)| n == "rayfarm.buckets")?;
    Some(Summary {
        buckets: buckets.1.parse().ok()?,
        estimated_error: image::estimate_from_attributes(&attrs, pixels),
    })
}
