//! A photon-mapped job's stages: for each photon pass, its photon buckets, then the
//! gather buckets that read the merged map.
//!
//! Pure state, like the scheduler it feeds: photon buckets are leased by the scheduler
//! as one-row buckets ([`PhotonBucket::as_bucket`]), so a lost or slow worker's photon
//! bucket is reassigned, copied and merged exactly once like a pixel bucket. Batches are
//! kept by first photon index and concatenated in that order, so the map's bytes (and
//! its content hash, under which workers fetch and cache it) do not depend on which
//! worker shot what or in which order the batches came. Between a pass's stages the
//! merged map becomes an asset of the job. An adaptive job's passes are its plan's: each
//! adaptive pass is cut into the photon passes its samples read ([`PhotonJob::plan_adaptive_pass`]),
//! shot once each and gathered by the tiles that need them, as a local adaptive render
//! does. It must not touch sockets or the scheduler.

use std::collections::BTreeMap;

use rayfarm_core::photon::record::{PHOTON_BYTES, Photon, decode_photons, encode_photons};
use rayfarm_core::photon::{PhotonSetup, shoot::split_range};
use rayfarm_core::{Bucket, SceneDescription};
use rayfarm_protocol::PhotonBucket;

/// Photon paths per photon bucket: a few milliseconds of one thread's work.
const PHOTONS_PER_BUCKET: u32 = 8192;
/// The fewest photon paths a bucket is cut to so that every render thread connected
/// shoots a share of the pass (a staged job's threads wait for its slowest bucket).
const MIN_PHOTONS_PER_BUCKET: u32 = 1024;
/// Most photon buckets per pass.
const MAX_PHOTON_BUCKETS: u32 = 1024;
/// Side of a gather bucket's tile, in pixels.
const GATHER_TILE: u32 = 32;
/// Most pixels in a gather bucket of an adaptive job (whose tiles are smaller): a
/// uniform job's gather tile.
const GATHER_PIXELS: u64 = (GATHER_TILE * GATHER_TILE) as u64;

/// Which half of a pass a job is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Photon buckets are leased; their batches arrive.
    Shooting,
    /// The pass's map is out; the pixel buckets that read it are leased.
    Gathering,
}

/// Figures of a photon job, for status and benchmarks.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhotonFigures {
    /// Photon paths shot (merged batches only).
    pub emitted: u64,
    /// Photons stored in the merged maps, over all passes.
    pub stored: u64,
    /// Bytes of merged photon batches received (photon payload only).
    pub wire_bytes: u64,
    /// Σ worker-side nanoseconds of the merged photon buckets.
    pub shoot_ns: u64,
    /// Bytes of the largest merged map.
    pub max_map_bytes: u64,
}

/// Why a photon batch was refused.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum BatchError {
    /// The batch does not decode.
    #[error("photon batch: {0}")]
    Decode(#[from] rayfarm_core::photon::record::PhotonDecodeError),
    /// The batch names another pass than its bucket.
    #[error("photon batch of pass {found} for a bucket of pass {expected}")]
    WrongPass {
        /// The bucket's pass.
        expected: u32,
        /// The batch's.
        found: u32,
    },
    /// More photons than the paths could have stored.
    #[error("{count} photons from {paths} paths of at most {depth} bounces")]
    TooMany {
        /// Photons in the batch.
        count: usize,
        /// Paths in the bucket.
        paths: u32,
        /// The scene's maximum depth.
        depth: u32,
    },
}

/// A photon job's progress through its passes.
#[derive(Debug)]
pub struct PhotonJob {
    /// The scene's photon settings.
    pub setup: PhotonSetup,
    /// Samples per pixel.
    spp: u32,
    /// Film size.
    width: u32,
    height: u32,
    /// Bounces a photon path may make (bounds a batch's size).
    max_depth: u32,
    /// The pass in progress.
    pub pass: u32,
    /// Which half of it.
    pub stage: Stage,
    /// Merged batches of the pass, by first photon index.
    batches: BTreeMap<u32, Vec<Photon>>,
    /// Figures so far.
    pub figures: PhotonFigures,
    /// For a pass resumed after a restart: its gather buckets not yet committed, which
    /// its gather stage gives out instead of all of them.
    gather_left: Option<Vec<Bucket>>,
    /// Of an adaptive job, the photon passes its current adaptive pass reads, each with
    /// its gather buckets, the current photon pass first. `None` for a uniform job, whose
    /// passes are every sample index in turn, each gathered by the whole image.
    adaptive: Option<BTreeMap<u32, Vec<Bucket>>>,
    /// The pass whose merged map is the job's asset now: an adaptive pass that reads
    /// it again (a final gather's one map) gathers without shooting it again.
    shot: Option<u32>,
    /// Of an adaptive job: one more than the highest photon pass planned so far.
    reach: u32,
}

impl PhotonJob {
    /// The stages of `desc`, or `None` when it is path traced (or has no samples).
    pub fn new(desc: &SceneDescription) -> Option<Self> {
        let (w, h) = (desc.film.width, desc.film.height);
        // The master plans passes and photon counts; the radius (which an automatic one
        // would need the scene's bounds for) is the workers' business.
        let setup = PhotonSetup::of_scene(desc, f32::NAN)?;
        let spp = desc.sampler.samples_per_pixel;
        (setup.passes(spp) > 0).then_some(Self {
            setup,
            spp,
            width: w,
            height: h,
            max_depth: desc.integrator.max_depth,
            pass: 0,
            stage: Stage::Shooting,
            batches: BTreeMap::new(),
            figures: PhotonFigures::default(),
            gather_left: None,
            adaptive: None,
            shot: None,
            reach: 0,
        })
    }

    /// Makes the job adaptive (if it was not) and moves it to the adaptive pass whose
    /// buckets are `pass` (the plan's, one per tile): for each photon pass their samples
    /// read, in order, its photons, then the tiles' samples that read it, as gather
    /// buckets (tiles joined along rows up to [`GATHER_PIXELS`]). Returns the buckets to
    /// lease now: the first photon pass's photon buckets, or its gather buckets when its
    /// map is the one the job holds.
    pub fn plan_adaptive_pass(&mut self, pass: &[Bucket], threads: u32) -> Vec<Bucket> {
        let mut by_pass = self.setup.buckets_by_pass(pass, self.spp);
        for gathers in by_pass.values_mut() {
            *gathers = join_rows(std::mem::take(gathers));
        }
        self.start_adaptive_pass(by_pass, threads)
    }

    /// An adaptive job's pass after a restart: `left` is what its gather buckets had not
    /// committed (each within one photon pass); the photon passes they read are shot
    /// again. Returns the buckets to lease now, as [`PhotonJob::plan_adaptive_pass`].
    pub fn resume_adaptive_pass(&mut self, left: &[Bucket], threads: u32) -> Vec<Bucket> {
        let mut by_pass: BTreeMap<u32, Vec<Bucket>> = BTreeMap::new();
        for b in left {
            let pass = self.setup.pass_of_sample(b.samples.start);
            by_pass.entry(pass).or_default().push(*b);
        }
        self.start_adaptive_pass(by_pass, threads)
    }

    fn start_adaptive_pass(
        &mut self,
        by_pass: BTreeMap<u32, Vec<Bucket>>,
        threads: u32,
    ) -> Vec<Bucket> {
        let first = by_pass.first_key_value().map(|(&p, _)| p);
        if let Some((&last, _)) = by_pass.last_key_value() {
            self.reach = self.reach.max(last + 1);
        }
        self.adaptive = Some(by_pass);
        self.gather_left = None;
        match first {
            Some(p) if self.shot == Some(p) => {
                self.pass = p;
                self.stage = Stage::Gathering;
                self.gather_buckets()
            }
            Some(p) => {
                self.pass = p;
                self.stage = Stage::Shooting;
                self.photon_buckets(threads)
            }
            // Nothing left of the pass (a restart after its last block): it is over.
            None => {
                self.stage = Stage::Gathering;
                Vec::new()
            }
        }
    }

    /// Every gather bucket of an adaptive job's current adaptive pass, in the order its
    /// photon passes come (empty for a uniform job): what the journal records of the
    /// pass, and its blocks are committed as.
    pub fn adaptive_gathers(&self) -> Vec<Bucket> {
        self.adaptive
            .iter()
            .flat_map(|by_pass| by_pass.values().flatten().copied())
            .collect()
    }

    /// Whether the job's passes are an adaptive plan's.
    pub fn is_adaptive(&self) -> bool {
        self.adaptive.is_some()
    }

    /// The photon buckets of the current pass, as the scheduler leases them: of
    /// [`PHOTONS_PER_BUCKET`] paths, or fewer so that each of the `threads` connected
    /// has one (down to [`MIN_PHOTONS_PER_BUCKET`]). The map does not depend on the cut.
    pub fn photon_buckets(&self, threads: u32) -> Vec<Bucket> {
        let n = self.setup.photons_per_pass;
        let count = n
            .div_ceil(PHOTONS_PER_BUCKET)
            .max(threads.min(n.div_ceil(MIN_PHOTONS_PER_BUCKET)))
            .clamp(1, MAX_PHOTON_BUCKETS);
        split_range(0..n, count)
            .into_iter()
            .map(|r| {
                PhotonBucket {
                    pass: self.pass,
                    start: r.start,
                    end: r.end,
                }
                .as_bucket()
            })
            .collect()
    }

    /// Passes the job has: of an adaptive job, those its plan has reached so far.
    pub fn passes(&self) -> u32 {
        match self.adaptive {
            Some(_) => self.reach,
            None => self.setup.passes(self.spp),
        }
    }

    /// Where it stands, for status.
    pub fn progress(&self) -> rayfarm_protocol::PhotonProgress {
        rayfarm_protocol::PhotonProgress {
            pass: self.pass,
            passes: self.passes(),
            shooting: self.stage == Stage::Shooting,
            photons_per_pass: self.setup.photons_per_pass,
            emitted: self.figures.emitted,
            stored: self.figures.stored,
        }
    }

    /// Goes on at the start of `pass` (after a restart): its photons are shot again
    /// (the same photons, so the same map), and its gather stage gives out only
    /// `left(all its gather buckets)`, what was not committed. `None` when the job has
    /// no such pass.
    pub fn resume(
        mut self,
        pass: u32,
        left: impl FnOnce(&[Bucket]) -> Vec<Bucket>,
    ) -> Option<Self> {
        if pass >= self.passes() {
            return None;
        }
        self.pass = pass;
        self.stage = Stage::Shooting;
        self.gather_left = Some(left(&self.gather_buckets()));
        Some(self)
    }

    /// The gather stage's buckets: [`PhotonJob::gather_buckets`], or what a resumed
    /// pass had left of them.
    pub fn take_gather_buckets(&mut self) -> Vec<Bucket> {
        self.gather_left
            .take()
            .unwrap_or_else(|| self.gather_buckets())
    }

    /// The pixel buckets that read the current pass's map.
    pub fn gather_buckets(&self) -> Vec<Bucket> {
        if let Some(by_pass) = &self.adaptive {
            return by_pass.get(&self.pass).cloned().unwrap_or_default();
        }
        let samples = self.setup.samples_of_pass(self.pass, self.spp);
        Bucket::tiled(self.width, self.height, GATHER_TILE, samples)
    }

    /// Keeps the photons of a merged photon bucket (the scheduler said merge).
    pub fn add_batch(
        &mut self,
        bucket: PhotonBucket,
        bytes: &[u8],
        render_ns: u64,
    ) -> Result<(), BatchError> {
        let (pass, photons) = decode_photons(bytes)?;
        if pass != bucket.pass {
            return Err(BatchError::WrongPass {
                expected: bucket.pass,
                found: pass,
            });
        }
        let paths = bucket.end - bucket.start;
        if photons.len() as u64 > paths as u64 * self.max_depth as u64 {
            return Err(BatchError::TooMany {
                count: photons.len(),
                paths,
                depth: self.max_depth,
            });
        }
        self.figures.emitted += paths as u64;
        self.figures.wire_bytes += (photons.len() * PHOTON_BYTES) as u64;
        self.figures.shoot_ns += render_ns;
        self.batches.insert(bucket.start, photons);
        Ok(())
    }

    /// Every photon bucket of the pass merged: the pass's map as asset bytes, in
    /// photon-index order. The job moves to gathering.
    pub fn finish_shooting(&mut self) -> Vec<u8> {
        let photons: Vec<Photon> = std::mem::take(&mut self.batches)
            .into_values()
            .flatten()
            .collect();
        self.figures.stored += photons.len() as u64;
        let bytes = encode_photons(self.pass, &photons);
        self.figures.max_map_bytes = self.figures.max_map_bytes.max(bytes.len() as u64);
        self.stage = Stage::Gathering;
        self.shot = Some(self.pass);
        bytes
    }

    /// Every gather bucket of the pass merged: moves to the next pass's photons, or
    /// returns false when that was the last pass (of an adaptive job, the last its
    /// adaptive pass reads: the plan says what comes next).
    pub fn finish_gathering(&mut self) -> bool {
        if let Some(by_pass) = &mut self.adaptive {
            by_pass.remove(&self.pass);
            let Some((&next, _)) = by_pass.first_key_value() else {
                return false;
            };
            self.pass = next;
            self.stage = Stage::Shooting;
            return true;
        }
        if self.pass + 1 >= self.setup.passes(self.spp) {
            return false;
        }
        self.pass += 1;
        self.stage = Stage::Shooting;
        true
    }
}

/// Joins each bucket to the one before it when it goes on along that one's rows with the
/// same samples, up to [`GATHER_PIXELS`] a bucket.
fn join_rows(buckets: Vec<Bucket>) -> Vec<Bucket> {
    let mut out: Vec<Bucket> = Vec::with_capacity(buckets.len());
    for b in buckets {
        if let Some(last) = out.last_mut()
            && last.samples == b.samples
            && last.rect.x1 == b.rect.x0
            && (last.rect.y0, last.rect.y1) == (b.rect.y0, b.rect.y1)
            && last.rect.area() + b.rect.area() <= GATHER_PIXELS
        {
            last.rect.x1 = b.rect.x1;
            continue;
        }
        out.push(b);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Vec3, Vec3A};
    use rayfarm_core::description::{IntegratorKind, PhotonDesc};

    fn job() -> PhotonJob {
        let mut desc = rayfarm_core::parse::parse_pbrt_str(
            "Film \"rgb\" \"integer xresolution\" [64] \"integer yresolution\" [40]\nSampler \"independent\" \"integer pixelsamples\" [3]\nWorldBegin\n",
            std::path::Path::new("."),
        )
        .unwrap()
        .description;
        desc.integrator.kind = IntegratorKind::Sppm(PhotonDesc {
            radius: 0.1,
            photons_per_pass: Some(20_000),
        });
        PhotonJob::new(&desc).unwrap()
    }

    fn batch(pass: u32, start: u32, n: u32) -> Vec<u8> {
        let photons: Vec<Photon> = (start..start + n)
            .map(|i| Photon::new(Vec3A::splat(i as f32), Vec3::ONE, Vec3A::Z, false, 1))
            .collect();
        encode_photons(pass, &photons)
    }

    #[test]
    fn a_merged_map_does_not_depend_on_the_order_batches_arrive_in() {
        let buckets: Vec<PhotonBucket> = job()
            .photon_buckets(1)
            .iter()
            .map(PhotonBucket::from_bucket)
            .collect();
        assert_eq!(buckets.len(), 3);
        assert_eq!(buckets.last().unwrap().end, 20_000);
        let merged = |order: &[usize]| {
            let mut j = job();
            for &i in order {
                let b = buckets[i];
                j.add_batch(b, &batch(0, b.start, (b.end - b.start) / 100), 5)
                    .unwrap();
            }
            j.finish_shooting()
        };
        let a = merged(&[0, 1, 2]);
        assert_eq!(a, merged(&[2, 0, 1]));
        assert_eq!(a, merged(&[1, 2, 0]));
        let (_, photons) = decode_photons(&a).unwrap();
        assert!(
            photons
                .windows(2)
                .all(|w| w[0].position().x < w[1].position().x)
        );
    }

    #[test]
    fn a_pass_is_cut_so_that_every_thread_shoots_a_share_and_the_map_is_the_same() {
        let j = job();
        let cut = |threads| -> Vec<u32> {
            j.photon_buckets(threads)
                .iter()
                .map(|b| PhotonBucket::from_bucket(b).end - PhotonBucket::from_bucket(b).start)
                .collect()
        };
        assert_eq!(cut(1).len(), 3, "20,000 paths: three of at most 8,192");
        assert_eq!(cut(16).len(), 16);
        assert_eq!(cut(64).len(), 20, "none under 1,024 paths");
        assert!(
            [1, 16, 64]
                .iter()
                .all(|&t| cut(t).iter().sum::<u32>() == 20_000)
        );
        let merged = |threads| {
            let mut j = job();
            // A photon is a function of its index: every 100th path stores one.
            for b in j
                .photon_buckets(threads)
                .iter()
                .map(PhotonBucket::from_bucket)
            {
                let photons: Vec<Photon> = (b.start..b.end)
                    .filter(|i| i % 100 == 0)
                    .map(|i| Photon::new(Vec3A::splat(i as f32), Vec3::ONE, Vec3A::Z, false, 1))
                    .collect();
                j.add_batch(b, &encode_photons(0, &photons), 5).unwrap();
            }
            j.finish_shooting()
        };
        assert_eq!(merged(1), merged(16));
    }

    #[test]
    fn passes_alternate_photons_and_gathers_to_the_last_sample() {
        let mut j = job();
        for pass in 0..3 {
            assert_eq!((j.pass, j.stage), (pass, Stage::Shooting));
            assert!(j.photon_buckets(1).iter().all(|b| b.samples.start == pass));
            j.finish_shooting();
            assert_eq!(j.stage, Stage::Gathering);
            let g = j.gather_buckets();
            assert_eq!(g.iter().map(|b| b.rect.area()).sum::<u64>(), 64 * 40);
            assert!(
                g.iter()
                    .all(|b| b.samples.start == pass && b.samples.end == pass + 1)
            );
            assert_eq!(j.finish_gathering(), pass < 2);
        }
    }

    #[test]
    fn an_adaptive_pass_shoots_each_photon_pass_once_and_gathers_only_the_tiles_that_read_it() {
        use rayfarm_core::{Rect, SampleRange};
        let tile = |x0, y0, start, end| Bucket {
            rect: Rect {
                x0,
                y0,
                x1: x0 + 16,
                y1: y0 + 16,
            },
            samples: SampleRange { start, end },
        };
        let strip = |x0, x1, y0, pass| Bucket {
            rect: Rect {
                x0,
                y0,
                x1,
                y1: y0 + 16,
            },
            samples: SampleRange {
                start: pass,
                end: pass + 1,
            },
        };
        let mut j = job();
        let first = [
            tile(0, 0, 0, 2),
            tile(16, 0, 0, 2),
            tile(32, 0, 0, 1),
            tile(0, 16, 1, 2),
        ];
        let now = j.plan_adaptive_pass(&first, 1);
        assert_eq!(now, j.photon_buckets(1));
        assert!(now.iter().all(|b| b.samples.start == 0), "{now:?}");
        assert_eq!((j.pass, j.stage, j.passes()), (0, Stage::Shooting, 2));
        // The journal's copy of the pass: its gathers, photon pass by photon pass.
        let gathers = vec![strip(0, 48, 0, 0), strip(0, 32, 0, 1), strip(0, 16, 16, 1)];
        assert_eq!(j.adaptive_gathers(), gathers);
        j.finish_shooting();
        assert_eq!(j.take_gather_buckets(), gathers[..1]);
        assert!(j.finish_gathering());
        assert_eq!((j.pass, j.stage), (1, Stage::Shooting));
        j.finish_shooting();
        assert_eq!(j.take_gather_buckets(), gathers[1..]);
        assert!(
            !j.finish_gathering(),
            "the adaptive pass has no third photon pass"
        );
        // The next adaptive pass begins with the pass whose map is out: gathered at once.
        let now = j.plan_adaptive_pass(&[tile(32, 0, 1, 3)], 1);
        assert_eq!(now, [strip(32, 48, 0, 1)]);
        assert_eq!((j.pass, j.stage, j.passes()), (1, Stage::Gathering, 3));
        assert!(j.finish_gathering());
        assert_eq!((j.pass, j.stage), (2, Stage::Shooting));
        // After a restart, what was left: the passes its gathers read, shot again.
        let mut k = job();
        let left = k.resume_adaptive_pass(&gathers[2..], 1);
        assert_eq!((k.pass, k.stage), (1, Stage::Shooting));
        assert!(left.iter().all(|b| b.samples.start == 1));
        assert!(k.resume_adaptive_pass(&[], 1).is_empty());
        assert!(!k.finish_gathering(), "nothing left: the plan goes on");
    }

    #[test]
    fn bad_batches_are_refused() {
        let mut j = job();
        let b = PhotonBucket {
            pass: 0,
            start: 0,
            end: 10,
        };
        assert!(matches!(
            j.add_batch(b, &batch(1, 0, 1), 0),
            Err(BatchError::WrongPass { .. })
        ));
        assert!(matches!(
            j.add_batch(b, &batch(0, 0, 10 * 5 + 1), 0),
            Err(BatchError::TooMany { .. })
        ));
        assert!(matches!(
            j.add_batch(b, b"junk", 0),
            Err(BatchError::Decode(_))
        ));
        assert!(j.add_batch(b, &batch(0, 0, 10), 0).is_ok());
    }
}
