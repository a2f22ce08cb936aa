//! Rendering buckets: the pure function from (scene, bucket) to a [`PixelBlock`].
//!
//! Owns the loop over a bucket's pixels and sample indices, per-pixel timing, the
//! thread pool that renders many buckets locally, and the command-line overrides of a
//! description. Because each sample is a pure function of (pixel, index, seed) and the
//! film sums are exact, any split of the work gives the same film bit for bit. It must
//! not do I/O.
//!
//! A bucket may be given up part way ([`render_bucket_until`]): the loop asks its `stop`
//! before every pixel and every [`STOP_EVERY`] samples of a pixel, so that a cancel
//! reaches a pixel of a million samples within a few dozen of them. Asking changes no
//! sample.
//!
//! Two things happen to a sample between the integrator and the film: the scene's
//! optional clamp ([`clamp_sample`], pbrt-v4's `maxcomponentvalue`), and the count of
//! fireflies ([`count_fireflies`]), which only observes.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use glam::Vec2;

use crate::description::{CausticDesc, IntegratorKind, PhotonDesc, SceneDescription};
use crate::film::{Bucket, Film, PixelBlock, SampleRange};
use crate::integrator::{PathStats, li};
use crate::photon::{Method, PassMaps, gather};
use crate::sampler::PixelSampler;
use crate::scene::Scene;
use crate::spectrum::{Channels, SpectralPath};
use crate::volume::volpath;

/// Settings that override what the scene file says (every CLI flag of `rayfarm render`).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Overrides {
    /// Samples per pixel.
    pub spp: Option<u32>,
    /// Film size; the field of view keeps spanning the shorter axis.
    pub resolution: Option<(u32, u32)>,
    /// pbrt's maxdepth.
    pub max_depth: Option<u32>,
    /// Sampler seed.
    pub seed: Option<u64>,
    /// Integrator by pbrt name.
    pub integrator: Option<String>,
    /// How paths carry colour (`--colour spectral|rgb`).
    #[serde(default)]
    pub colour: Option<crate::description::ColourMode>,
}

impl Overrides {
    /// Applies the overrides; returns warnings, or an error naming the bad value.
    pub fn apply(&self, desc: &mut SceneDescription) -> Result<Vec<String>, String> {
        let mut warnings = Vec::new();
        if let Some(spp) = self.spp {
            if spp == 0 {
                return Err("--spp must be at least 1".into());
            }
            desc.sampler.samples_per_pixel = spp;
        }
        if let Some((w, h)) = self.resolution {
            if w == 0 || h == 0 {
                return Err(format!("--resolution {w}x{h} has no pixels"));
            }
            // With a crop window the resolution is the whole frame's, as the file's is.
            let (ow, oh) = desc
                .film
                .crop
                .map_or((desc.film.width, desc.film.height), |c| {
                    (c.full_width, c.full_height)
                });
            if (w as u64 * oh as u64) != (h as u64 * ow as u64) {
                warnings.push(format!(
                    "--resolution {w}x{h} changes the aspect ratio of the scene's {ow}x{oh}"
                ));
            }
            (desc.film.width, desc.film.height) = (w, h);
            if let Some(c) = desc.film.crop.as_mut() {
                (c.full_width, c.full_height) = (w, h);
                let (cw, ch) = c.size();
                if cw == 0 || ch == 0 {
                    return Err(format!(
                        "--resolution {w}x{h} leaves the crop window no pixels"
                    ));
                }
                (desc.film.width, desc.film.height) = (cw, ch);
            }
        }
        if let Some(d) = self.max_depth {
            desc.integrator.max_depth = d;
        }
        if let Some(s) = self.seed {
            desc.sampler.seed = s;
        }
        if let Some(name) = &self.integrator {
            // Photon parameters survive a switch between the photon integrators.
            let (photons, caustics) = match desc.integrator.kind {
                IntegratorKind::Sppm(p) | IntegratorKind::PhotonMap(p) => (
                    p,
                    CausticDesc {
                        radius: Some(p.radius),
                        photons_per_pass: p.photons_per_pass,
                    },
                ),
                IntegratorKind::CausticPath(c) => (
                    PhotonDesc {
                        radius: c
                            .radius
                            .unwrap_or(crate::photon::DEFAULT_PHOTON_DESC.radius),
                        photons_per_pass: c.photons_per_pass,
                    },
                    c,
                ),
                IntegratorKind::Path | IntegratorKind::VolPath => (
                    crate::photon::DEFAULT_PHOTON_DESC,
                    CausticDesc {
                        radius: None,
                        photons_per_pass: None,
                    },
                ),
            };
            desc.integrator.kind = match name.as_str() {
                "path" => IntegratorKind::Path,
                "sppm" => IntegratorKind::Sppm(photons),
                "photonmap" => IntegratorKind::PhotonMap(photons),
                "causticpath" => IntegratorKind::CausticPath(caustics),
                "volpath" => IntegratorKind::VolPath,
                "bdpt" | "mlt" | "simplepath" | "lightpath" => {
                    warnings.push(format!(
                        "integrator \"{name}\" is not implemented; using \"path\""
                    ));
                    IntegratorKind::Path
                }
                other => {
                    return Err(format!(
                        "unknown integrator \"{other}\" (expected path, volpath, sppm, photonmap or causticpath)"
                    ));
                }
            };
            desc.integrator.requested = (!matches!(
                name.as_str(),
                "path" | "volpath" | "sppm" | "photonmap" | "causticpath"
            ))
            .then(|| name.clone());
        }
        if let Some(c) = self.colour {
            desc.integrator.colour = c;
        }
        Ok(warnings)
    }
}

/// Counters of a rendered bucket, for figures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RenderStats {
    /// Camera samples taken.
    pub samples: u64,
    /// Closest-hit rays.
    pub rays: u64,
    /// Shadow (any-hit) rays.
    pub shadow_rays: u64,
    /// Samples that reached the film as fireflies ([`count_fireflies`]). Counted per
    /// bucket over its samples of each pixel, so unlike the film it depends on how the
    /// sample range was split; a local render (whole ranges) is deterministic.
    pub fireflies: u64,
}

impl RenderStats {
    fn add(&mut self, o: &RenderStats) {
        self.samples += o.samples;
        self.rays += o.rays;
        self.shadow_rays += o.shadow_rays;
        self.fireflies += o.fireflies;
    }
}

/// Fewest samples of a pixel among which an outlier can be told from noise.
pub const FIREFLY_MIN_SAMPLES: usize = 16;

/// Counts the fireflies among one pixel's sample luminances (non-finite ones excluded).
///
/// A firefly is a sample that on its own outweighs all the other samples of its pixel
/// together (without it the pixel would be less than half as bright: one sample decides
/// what the pixel shows) *and* whose share of the pixel, `Y / n`, exceeds 1, display white
/// at unit exposure (so that a lone dim sample on a black pixel, the antialiasing of an
/// edge, is not one). Luminance is Rec. 709 Y of the sample's RGB. Pixels with fewer than
/// [`FIREFLY_MIN_SAMPLES`] samples count none. The test scales with the sample count: at
/// n spp a firefly is at least n − 1 times the mean of the others, so the count measures
/// what a viewer of the n-sample image would call one, not the estimator's tail alone.
pub fn count_fireflies(luminances: &[f32]) -> u64 {
    let n = luminances.len();
    if n < FIREFLY_MIN_SAMPLES {
        return 0;
    }
    let finite = || {
        luminances
            .iter()
            .filter(|y| y.is_finite())
            .map(|&y| y as f64)
    };
    let sum: f64 = finite().sum();
    finite().filter(|&y| y > sum - y && y > n as f64).count() as u64
}

/// pbrt-v4's `maxcomponentvalue`: scales `l` so that its largest component is at most
/// `max` (hue kept). Non-finite samples pass through to be counted as bad.
#[inline]
pub fn clamp_sample(l: glam::Vec3, max: Option<f32>) -> glam::Vec3 {
    match max {
        Some(max) if l.max_element() > max => l * (max / l.max_element()),
        _ => l,
    }
}

/// Rec. 709 luminance of linear RGB.
#[inline]
fn luminance(l: glam::Vec3) -> f32 {
    l.dot(glam::Vec3::new(0.2126, 0.7152, 0.0722))
}

/// Samples of a pixel between two questions to a render's `stop` ([`render_bucket_until`]).
pub const STOP_EVERY: u32 = 32;

/// Renders one bucket on the calling thread.
pub fn render_bucket(scene: &Scene, bucket: &Bucket) -> PixelBlock {
    render_bucket_with_stats(scene, bucket).0
}

/// [`render_bucket`] of a path-traced scene, given up (`None`) once `stop` says so: it is
/// asked before each pixel and every [`STOP_EVERY`] samples of a pixel. A photon-mapped
/// scene's bucket shoots its passes first, which `stop` does not cut short.
pub fn render_bucket_until(
    scene: &Scene,
    bucket: &Bucket,
    stop: &dyn Fn() -> bool,
) -> Option<PixelBlock> {
    let mut block = PixelBlock::new(*bucket);
    let mut stats = PathStats::default();
    match scene.photon_setup() {
        None => {
            render_samples(scene, &mut block, bucket.samples, None, &mut stats, stop)?;
        }
        Some(setup) => {
            for pass in setup.passes_of(bucket.samples) {
                let (maps, _) = PassMaps::shoot(scene, pass, 1);
                let samples = bucket
                    .samples
                    .intersect(setup.samples_of_pass(pass, scene.spp()));
                render_samples(scene, &mut block, samples, Some(&maps), &mut stats, stop)?;
            }
        }
    }
    Some(block)
}

/// Renders one bucket on the calling thread, with its ray counts. A photon-mapped
/// scene's bucket shoots, on this thread, the photon passes its samples read (a farm
/// worker is handed them instead: [`render_bucket_photons`]).
pub fn render_bucket_with_stats(scene: &Scene, bucket: &Bucket) -> (PixelBlock, RenderStats) {
    let mut block = PixelBlock::new(*bucket);
    let mut stats = PathStats::default();
    let mut fireflies = 0;
    match scene.photon_setup() {
        None => {
            fireflies +=
                render_samples(scene, &mut block, bucket.samples, None, &mut stats, &|| {
                    false
                })
                .expect("never stopped");
        }
        Some(setup) => {
            for pass in setup.passes_of(bucket.samples) {
                let (maps, _) = PassMaps::shoot(scene, pass, 1);
                let samples = bucket
                    .samples
                    .intersect(setup.samples_of_pass(pass, scene.spp()));
                fireflies +=
                    render_samples(scene, &mut block, samples, Some(&maps), &mut stats, &|| {
                        false
                    })
                    .expect("never stopped");
            }
        }
    }
    let stats = RenderStats {
        samples: bucket.sample_count(),
        rays: stats.rays,
        shadow_rays: stats.shadow_rays,
        fireflies,
    };
    (block, stats)
}

/// Why a bucket cannot be rendered with the photon maps given.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PhotonBucketError {
    /// The scene is path traced.
    #[error("the scene has no photon integrator")]
    NotPhotonScene,
    /// Some sample of the bucket reads another pass than the maps'.
    #[error("bucket samples {start}..{end} do not all read photon pass {pass}")]
    WrongPass {
        /// The maps' pass.
        pass: u32,
        /// First sample of the bucket.
        start: u32,
        /// End of the bucket's samples.
        end: u32,
    },
}

/// Renders a bucket of a photon-mapped scene whose samples all read the pass of `maps`.
pub fn render_bucket_photons(
    scene: &Scene,
    bucket: &Bucket,
    maps: &PassMaps,
) -> Result<(PixelBlock, RenderStats), PhotonBucketError> {
    render_bucket_photons_until(scene, bucket, maps, &|| false)
        .map(|done| done.expect("never stopped"))
}

/// [`render_bucket_photons`], given up (`Ok(None)`) once `stop` says so, asked as
/// [`render_bucket_until`] asks it.
pub fn render_bucket_photons_until(
    scene: &Scene,
    bucket: &Bucket,
    maps: &PassMaps,
    stop: &dyn Fn() -> bool,
) -> Result<Option<(PixelBlock, RenderStats)>, PhotonBucketError> {
    let setup = scene
        .photon_setup()
        .ok_or(PhotonBucketError::NotPhotonScene)?;
    let own = setup.samples_of_pass(maps.pass, scene.spp());
    let s = bucket.samples;
    if !s.is_empty() && (s.start < own.start || s.end > own.end) {
        return Err(PhotonBucketError::WrongPass {
            pass: maps.pass,
            start: s.start,
            end: s.end,
        });
    }
    let mut block = PixelBlock::new(*bucket);
    let mut stats = PathStats::default();
    let Some(fireflies) = render_samples(scene, &mut block, s, Some(maps), &mut stats, stop) else {
        return Ok(None);
    };
    Ok(Some((
        block,
        RenderStats {
            samples: bucket.sample_count(),
            rays: stats.rays,
            shadow_rays: stats.shadow_rays,
            fireflies,
        },
    )))
}

/// Adds samples `samples` of every pixel of `block` (whose rect it renders) to its sums;
/// returns the fireflies counted, or `None` when `stop` said stop (asked before each
/// pixel and every [`STOP_EVERY`] samples; the block is then incomplete). `maps` must be
/// given for a photon-mapped scene.
fn render_samples(
    scene: &Scene,
    block: &mut PixelBlock,
    samples: SampleRange,
    maps: Option<&PassMaps>,
    stats: &mut PathStats,
    stop: &dyn Fn() -> bool,
) -> Option<u64> {
    let mut fireflies = 0;
    let mut luminances = Vec::with_capacity(samples.len() as usize);
    let spp = scene.spp();
    let method = scene.photon_setup().map(|s| s.method);
    let r = block.bucket.rect;
    for y in r.y0..r.y1 {
        for x in r.x0..r.x1 {
            if stop() {
                return None;
            }
            let start = Instant::now();
            let rays = stats.rays + stats.shadow_rays;
            let px = block.pixel_mut(x, y);
            luminances.clear();
            let mut until_asked = STOP_EVERY;
            for index in samples.start..samples.end {
                until_asked -= 1;
                if until_asked == 0 {
                    if stop() {
                        return None;
                    }
                    until_asked = STOP_EVERY;
                }
                // A cropped film's pixel is its frame's (x0 + x, y0 + y): the same samples.
                let (fx, fy) = (x + scene.crop_origin.0, y + scene.crop_origin.1);
                let mut sampler = PixelSampler::new(scene.sampler, spp, scene.seed, fx, fy, index);
                let fs = scene.filter.sample(sampler.get_2d());
                let film = Vec2::new(fx as f32 + 0.5, fy as f32 + 0.5) + fs.offset;
                let u_lens = if scene.camera.has_lens() {
                    sampler.get_2d()
                } else {
                    sampler.skip(1);
                    Vec2::ZERO
                };
                let Some((ray, weight)) = scene.camera.ray(film, u_lens) else {
                    // A lens system blocked it: a black sample, as pbrt-v4 counts it.
                    luminances.push(0.0);
                    px.add_sample([0.0; 3], fs.weight);
                    continue;
                };
                if let Some(spectral) = &scene.spectral {
                    // One more dimension, after the camera's (RGB transport draws none).
                    let path = SpectralPath::new(spectral, sampler.get_1d());
                    let ch = Channels::Spectral(&path);
                    let l = match &scene.media {
                        Some(media) => volpath::li(scene, media, ray, &mut sampler, stats, &ch),
                        None => li(scene, ray, &mut sampler, stats, &ch),
                    };
                    let l = spectral.film_rgb(l, &path) * weight;
                    let l = clamp_sample(l, scene.max_component_value);
                    luminances.push(luminance(l));
                    px.add_sample(l.to_array(), fs.weight);
                    continue;
                }
                let l = match (method, maps) {
                    (Some(Method::Progressive), Some(m)) => {
                        gather::li_progressive(scene, ray, &mut sampler, m, stats)
                    }
                    (Some(Method::FinalGather), Some(m)) => {
                        gather::li_final_gather(scene, ray, &mut sampler, m, stats)
                    }
                    (
                        Some(Method::CausticPath),
                        Some(PassMaps {
                            caustic: Some(c), ..
                        }),
                    ) => crate::integrator::li_caustics(scene, ray, &mut sampler, c, stats),
                    _ => match &scene.media {
                        Some(media) => {
                            volpath::li(scene, media, ray, &mut sampler, stats, &Channels::Rgb)
                        }
                        None => li(scene, ray, &mut sampler, stats, &Channels::Rgb),
                    },
                };
                let l = match scene.sensor {
                    Some(m) => m * (l * weight),
                    None => l * weight,
                };
                let l = clamp_sample(l, scene.max_component_value);
                luminances.push(luminance(l));
                px.add_sample(l.to_array(), fs.weight);
            }
            fireflies += count_fireflies(&luminances);
            px.time_ns += start.elapsed().as_nanos() as u64;
            px.rays += stats.rays + stats.shadow_rays - rays;
        }
    }
    Some(fireflies)
}

/// Renders `buckets` on `threads` threads (one bucket per thread at a time) and merges
/// them into a film. `progress` sees each block as it finishes, from any thread.
pub fn render_film(
    scene: &Scene,
    buckets: &[Bucket],
    threads: usize,
    progress: &(dyn Fn(&PixelBlock) + Sync),
) -> Film {
    render_film_with_stats(scene, buckets, threads, progress).0
}

/// [`render_film`], with the summed ray counts.
pub fn render_film_with_stats(
    scene: &Scene,
    buckets: &[Bucket],
    threads: usize,
    progress: &(dyn Fn(&PixelBlock) + Sync),
) -> (Film, RenderStats) {
    let (w, h) = scene.resolution();
    let mut film = Film::new(w, h);
    let stats = render_into_film(scene, buckets, threads, &mut film, progress);
    (film, stats)
}

/// [`render_film_with_stats`] into an existing film (an adaptive render's next pass).
/// A photon-mapped scene renders pass by pass: each photon pass is shot on all threads,
/// then the buckets' samples that read it are rendered.
pub fn render_into_film(
    scene: &Scene,
    buckets: &[Bucket],
    threads: usize,
    film: &mut Film,
    progress: &(dyn Fn(&PixelBlock) + Sync),
) -> RenderStats {
    let Some(setup) = scene.photon_setup() else {
        return render_parallel(buckets, threads, film, progress, &|b| {
            render_bucket_with_stats(scene, b)
        });
    };
    let mut stats = RenderStats::default();
    for (pass, part) in setup.buckets_by_pass(buckets, scene.spp()) {
        let (maps, _) = PassMaps::shoot(scene, pass, threads);
        stats.add(&render_parallel(&part, threads, film, progress, &|b| {
            render_bucket_photons(scene, b, &maps).expect("buckets cut to the pass")
        }));
    }
    stats
}

/// Renders `buckets` with `render` on `threads` threads, merging each block into `film`.
fn render_parallel(
    buckets: &[Bucket],
    threads: usize,
    film: &mut Film,
    progress: &(dyn Fn(&PixelBlock) + Sync),
    render: &(dyn Fn(&Bucket) -> (PixelBlock, RenderStats) + Sync),
) -> RenderStats {
    let film = Mutex::new((film, RenderStats::default()));
    let next = AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..threads.max(1).min(buckets.len().max(1)) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(bucket) = buckets.get(i) else { break };
                    let (block, stats) = render(bucket);
                    progress(&block);
                    let mut guard = film.lock().unwrap_or_else(|e| e.into_inner());
                    guard.0.merge(&block).expect("buckets lie inside the film");
                    guard.1.add(&stats);
                }
            });
        }
    });
    film.into_inner().unwrap_or_else(|e| e.into_inner()).1
}

/// Renders an adaptive job locally: pass after pass of `plan`, each merged before the
/// next is planned, until every tile has stopped. The film is the same bit for bit as
/// the farm's for the same plan (the scene's spp must be the plan's `max_spp`).
/// `pass_done` sees the plan after each pass is planned.
pub fn render_adaptive(
    scene: &Scene,
    plan: &mut crate::adaptive::Plan,
    threads: usize,
    progress: &(dyn Fn(&PixelBlock) + Sync),
    pass_done: &mut dyn FnMut(&crate::adaptive::Plan),
) -> Result<(Film, RenderStats), crate::adaptive::AdaptiveError> {
    let (w, h) = scene.resolution();
    let mut film = Film::new(w, h);
    let mut stats = RenderStats::default();
    loop {
        let pass = plan.next_pass(&film)?;
        pass_done(plan);
        if pass.is_empty() {
            return Ok((film, stats));
        }
        stats.add(&render_into_film(
            scene, &pass, threads, &mut film, progress,
        ));
    }
}

/// Threads to use when the user did not say: every core.
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_outweighing_all_others_of_its_pixel_is_a_firefly_and_noise_is_not() {
        let mut y = vec![0.5f32; 64];
        assert_eq!(count_fireflies(&y), 0);
        // Outweighs the other 63 (31.5) and its share 100/64 exceeds 1.
        y[7] = 100.0;
        assert_eq!(count_fireflies(&y), 1);
        // Bright, but the others together are brighter: noise, not a firefly.
        y[7] = 30.0;
        assert_eq!(count_fireflies(&y), 0);
        // A lone dim sample on a black pixel (an edge) is not one either.
        let mut edge = vec![0.0f32; 64];
        edge[3] = 40.0;
        assert_eq!(count_fireflies(&edge), 0);
        edge[3] = 65.0;
        assert_eq!(count_fireflies(&edge), 1);
        // Too few samples to tell, and non-finite samples are bad samples, not fireflies.
        assert_eq!(count_fireflies(&[0.0, 0.0, 1e9]), 0);
        let mut bad = vec![0.5f32; 64];
        bad[0] = f32::INFINITY;
        bad[1] = f32::NAN;
        assert_eq!(count_fireflies(&bad), 0);
    }

    #[test]
    fn a_render_asks_to_stop_every_few_samples_and_asking_changes_no_sample() {
        let src = "LookAt 0 0 5  0 0 0  0 1 0 Camera \"perspective\" \
                   Film \"rgb\" \"integer xresolution\" 4 \"integer yresolution\" 4 \
                   WorldBegin LightSource \"point\" \"point3 from\" [0 3 3] \
                   Shape \"sphere\"";
        let parsed = crate::parse::parse_pbrt_str(src, std::path::Path::new("t.pbrt")).unwrap();
        let scene = Scene::build(&parsed.description, &parsed.assets).unwrap();
        let bucket = Bucket {
            rect: crate::film::Rect {
                x0: 1,
                y0: 1,
                x1: 3,
                y1: 2,
            },
            samples: SampleRange { start: 0, end: 100 },
        };
        let asked = std::cell::Cell::new(0);
        let count = || {
            asked.set(asked.get() + 1);
            false
        };
        let mut whole = render_bucket_until(&scene, &bucket, &count).unwrap();
        // Per pixel: before it, and before its samples 31, 63 and 95.
        assert_eq!(asked.get(), 2 * (1 + 100 / STOP_EVERY));
        let mut plain = render_bucket(&scene, &bucket);
        for p in whole.pixels.iter_mut().chain(plain.pixels.iter_mut()) {
            p.time_ns = 0;
        }
        assert_eq!(whole, plain);
        assert!(whole.pixels.iter().any(|p| p.rgb[0] != 0), "renders black");
        // Told to stop inside the first pixel: gives up there.
        asked.set(0);
        let stop_at_third = || {
            asked.set(asked.get() + 1);
            asked.get() >= 3
        };
        assert!(render_bucket_until(&scene, &bucket, &stop_at_third).is_none());
        assert_eq!(asked.get(), 3);
    }

    #[test]
    fn clamp_scales_the_largest_component_to_the_bound_and_keeps_the_hue() {
        let l = glam::Vec3::new(8.0, 4.0, 2.0);
        assert_eq!(clamp_sample(l, None), l);
        assert_eq!(clamp_sample(l, Some(10.0)), l);
        assert_eq!(clamp_sample(l, Some(2.0)), glam::Vec3::new(2.0, 1.0, 0.5));
        assert!(
            clamp_sample(glam::Vec3::new(f32::NAN, 1.0, 1.0), Some(1.0))
                .x
                .is_nan()
        );
    }

    #[test]
    fn a_cropped_film_renders_its_part_of_the_frame_sample_for_sample() {
        let src = |film: &str| {
            format!(
                "LookAt 0 0 5  0 0 0  0 1 0 Camera \"perspective\" \"float fov\" 30 \
                 Film \"rgb\" \"integer xresolution\" 12 \"integer yresolution\" 8 {film} \
                 WorldBegin LightSource \"point\" \"point3 from\" [0 3 3] \"rgb I\" [9 9 9] \
                 Material \"diffuse\" \"rgb reflectance\" [0.7 0.3 0.2] Shape \"sphere\""
            )
        };
        let film_of = |film: &str, o: &Overrides| {
            let parsed =
                crate::parse::parse_pbrt_str(&src(film), std::path::Path::new("t.pbrt")).unwrap();
            let mut desc = parsed.description.clone();
            o.apply(&mut desc).unwrap();
            let scene = Scene::build(&desc, &parsed.assets).unwrap();
            let (w, h) = scene.resolution();
            let film = render_film(
                &scene,
                &Bucket::tiled(w, h, 4, SampleRange::all(8)),
                1,
                &|_| {},
            );
            (w, h, crate::image::RgbImage::from_film(&film))
        };
        let o = Overrides {
            spp: Some(8),
            ..Default::default()
        };
        let (_, _, full) = film_of("", &o);
        // pbrt-v4's rounding: columns ⌈12·0.2⌉ = 3 to ⌈12·0.75⌉ = 9, rows 2 to 6; either order.
        for film in [
            "\"float cropwindow\" [0.2 0.75 0.25 0.7]",
            "\"float cropwindow\" [0.75 0.2 0.7 0.25]",
            "\"integer pixelbounds\" [3 9 2 6]",
        ] {
            let (w, h, part) = film_of(film, &o);
            assert_eq!((w, h), (6, 4), "{film}");
            for y in 0..4 {
                for x in 0..6 {
                    assert_eq!(
                        part.data[y * 6 + x],
                        full.data[(y + 2) * 12 + x + 3],
                        "{film}: pixel ({x}, {y})"
                    );
                }
            }
        }
        // --resolution is the frame's: the window scales with it.
        let twice = Overrides {
            resolution: Some((24, 16)),
            ..o
        };
        let (w, h, _) = film_of("\"float cropwindow\" [0.2 0.75 0.25 0.7]", &twice);
        assert_eq!(
            (w, h),
            (13, 8),
            "columns ⌈4.8⌉ = 5 to 18, rows 4 to ⌈11.2⌉ = 12"
        );
        let e = crate::parse::parse_pbrt_str(
            &src("\"float cropwindow\" [0.5 0.5 0 1]"),
            std::path::Path::new("t.pbrt"),
        )
        .map(|_| ())
        .unwrap_err();
        assert!(e.message.contains("no pixels"), "{e}");
    }
}
