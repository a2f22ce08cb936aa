//! Writing a finished job's image into the data dir: `JOB.exr` (with the job's
//! attributes and its estimated error) and `JOB.png`, and reading a job's film out of
//! its tiles (in memory, or in its tile file) a row of tiles at a time.
//!
//! Runs on a blocking thread; must not hold the master's state lock.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayfarm_core::estimate::{ErrorEstimate, EstimateSum};
use rayfarm_core::film::Tile;
use rayfarm_core::image::{self, FilmRows};
use rayfarm_core::{Bucket, Film, PixelBlock, PixelSums, Rect, SampleRange, TileFilm, TileGrid};
use rayfarm_protocol::JobId;

use crate::scheduler::JobCounters;
use crate::state::{FilmSnapshot, Job, JobTimes};
use crate::tiles::TileFile;

/// Paths of a job's images.
pub fn paths(data_dir: &Path, job: rayfarm_protocol::JobId) -> (PathBuf, PathBuf) {
    (
        data_dir.join(format!("{job}.exr")),
        data_dir.join(format!("{job}.png")),
    )
}

/// What writing a job's images made, beside the files.
#[derive(Debug)]
pub struct Written {
    /// The estimate the EXR carries.
    pub estimate: ErrorEstimate,
    /// The whole film, when asked for (to keep a finished job's film in memory).
    pub film: Option<TileFilm>,
}

/// Writes both images of the film `rows` reads, with `attributes` in the EXR header
/// followed by the job's estimated error ([`image::ExrMeta::push_estimate`]):
/// `estimated`, the figure its status reports, or else the pixel variance's
/// ([`rayfarm_core::estimate::estimate`]) over the film's
/// pixels (read while the PNG is written: each pixel is read twice in all, whatever the
/// film's size). With `keep`, also returns the whole film. A cropped film's EXR is its
/// part inside the frame (`window`), as pbrt-v4 writes it.
pub fn write(
    exr: &Path,
    png: &Path,
    rows: &mut dyn FilmRows,
    (attributes, window): (Vec<(String, String)>, Option<image::ExrWindow>),
    estimated: Option<ErrorEstimate>,
    keep: bool,
) -> Result<Written, String> {
    // Made 0600 first: the writers open them with `File::create`, which keeps the mode.
    for path in [exr, png] {
        rayfarm_protocol::private::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let (w, h) = (rows.width(), rows.height());
    let mut sum = EstimateSum::default();
    let mut film = keep.then(|| TileFilm::new(Arc::new(TileGrid::regular(w, h))));
    {
        let mut tee = Tee {
            inner: &mut *rows,
            each: &mut |y0: u32, y1: u32, band: &[PixelSums]| {
                band.iter().for_each(|p| sum.add(p));
                if let Some(f) = film.as_mut() {
                    let block = PixelBlock {
                        bucket: Bucket {
                            rect: Rect {
                                x0: 0,
                                y0,
                                x1: w,
                                y1,
                            },
                            samples: SampleRange::all(1),
                        },
                        pixels: band.to_vec(),
                    };
                    f.merge(&block).expect("a band of the film's own size");
                }
            },
        };
        image::write_png_rows(png, &mut tee).map_err(|e| e.to_string())?;
    }
    let estimate = estimated.unwrap_or_else(|| sum.estimate());
    let mut meta = image::ExrMeta { attributes, window };
    meta.push_estimate(&estimate);
    image::write_exr_rows(exr, rows, &meta).map_err(|e| e.to_string())?;
    Ok(Written { estimate, film })
}

/// A row source that shows each band it reads (its rows and sums) to `each`.
struct Tee<'a> {
    inner: &'a mut dyn FilmRows,
    each: &'a mut dyn FnMut(u32, u32, &[PixelSums]),
}

impl FilmRows for Tee<'_> {
    fn width(&self) -> u32 {
        self.inner.width()
    }

    fn height(&self) -> u32 {
        self.inner.height()
    }

    fn read_rows(&mut self, y0: u32, y1: u32, out: &mut Vec<PixelSums>) -> std::io::Result<()> {
        self.inner.read_rows(y0, y1, out)?;
        (self.each)(y0, y1, out);
        Ok(())
    }
}

/// A job's film read out of a [`FilmSnapshot`]: the tiles in memory as they are, the
/// final ones out of the job's tile file, a row of tiles at a time.
pub(crate) struct SnapshotRows {
    snap: FilmSnapshot,
    path: PathBuf,
    file: Option<TileFile>,
    /// The row of tiles read last, and its tiles.
    band: Option<(usize, Vec<Tile>)>,
}

impl SnapshotRows {
    /// Reads `snap`, finding its final tiles in `data_dir`.
    pub(crate) fn new(snap: FilmSnapshot, data_dir: &Path, job: JobId) -> Self {
        Self {
            snap,
            path: crate::tiles::tiles_path(data_dir, job),
            file: None,
            band: None,
        }
    }

    fn tile(&mut self, i: usize) -> std::io::Result<Tile> {
        if let Some(t) = &self.snap.tiles[i] {
            return Ok(t.clone());
        }
        let area = self.snap.grid.rect(i).area() as usize;
        if !self.snap.on_disk[i] {
            return Ok(Arc::new(vec![PixelSums::ZERO; area]));
        }
        if self.file.is_none() {
            self.file = TileFile::open(&self.path).map_err(std::io::Error::other)?;
        }
        let stored = match self.file.as_mut() {
            Some(f) => f.read(i).map_err(std::io::Error::other)?,
            None => None,
        };
        let samples = |t: &[PixelSums]| -> u64 {
            t.iter()
                .map(|p| p.samples as u64 + p.bad_samples as u64)
                .sum()
        };
        match stored {
            Some(t) if t.sums.len() == area && samples(&t.sums) == self.snap.merged[i] => {
                Ok(Arc::new(t.sums))
            }
            Some(t) => Err(std::io::Error::other(format!(
                "{}: tile {i} holds {} samples, its film {}",
                self.path.display(),
                samples(&t.sums),
                self.snap.merged[i]
            ))),
            None => Err(std::io::Error::other(format!(
                "{}: tile {i} is missing",
                self.path.display()
            ))),
        }
    }
}

impl FilmRows for SnapshotRows {
    fn width(&self) -> u32 {
        self.snap.grid.width()
    }

    fn height(&self) -> u32 {
        self.snap.grid.height()
    }

    fn read_rows(&mut self, y0: u32, y1: u32, out: &mut Vec<PixelSums>) -> std::io::Result<()> {
        out.clear();
        let grid = self.snap.grid.clone();
        for y in y0..y1 {
            let band = grid.ys().partition_point(|&e| e <= y) - 1;
            if self.band.as_ref().is_none_or(|(b, _)| *b != band) {
                self.band = None;
                let (first, _, _) = grid.band(band);
                let tiles = (first..first + grid.columns())
                    .map(|i| self.tile(i))
                    .collect::<std::io::Result<Vec<_>>>()?;
                self.band = Some((band, tiles));
            }
            let (_, tiles) = self.band.as_ref().expect("just read");
            for (k, t) in tiles.iter().enumerate() {
                let r = grid.rect(grid.band(band).0 + k);
                let w = r.width() as usize;
                let row = (y - r.y0) as usize * w;
                out.extend_from_slice(&t[row..row + w]);
            }
        }
        Ok(())
    }
}

/// Reads `snap`'s film top to bottom, a band of rows at a time, into `each`; blocking.
fn read_bands(
    snap: FilmSnapshot,
    data_dir: &Path,
    job: JobId,
    mut each: impl FnMut(&[PixelSums]),
) -> std::io::Result<(u32, u32)> {
    let mut rows = SnapshotRows::new(snap, data_dir, job);
    let (w, h) = (rows.width(), rows.height());
    let mut band = Vec::new();
    for y0 in (0..h).step_by(image::MAX_BAND_ROWS as usize) {
        rows.read_rows(y0, (y0 + image::MAX_BAND_ROWS).min(h), &mut band)?;
        each(&band);
    }
    Ok((w, h))
}

/// The whole film of `snap` (tests, `Master::film`); blocking.
pub(crate) fn read_film(snap: FilmSnapshot, data_dir: &Path, job: JobId) -> std::io::Result<Film> {
    let mut pixels = Vec::new();
    let (w, h) = read_bands(snap, data_dir, job, |band| pixels.extend_from_slice(band))?;
    let mut f = Film::new(w, h);
    f.merge(&PixelBlock {
        bucket: Bucket {
            rect: Rect::full(w, h),
            samples: SampleRange::all(1),
        },
        pixels,
    })
    .map_err(std::io::Error::other)?;
    Ok(f)
}

/// Seconds spent on each pixel of `snap`'s film, row-major (`rayfarm report`'s time
/// map); blocking.
pub(crate) fn time_map(
    snap: FilmSnapshot,
    data_dir: &Path,
    job: JobId,
) -> std::io::Result<Vec<f32>> {
    let mut out = Vec::new();
    read_bands(snap, data_dir, job, |band| {
        out.extend(band.iter().map(|p| (p.time_ns as f64 * 1e-9) as f32))
    })?;
    Ok(out)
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
