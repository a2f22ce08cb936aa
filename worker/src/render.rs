//! The narrow interface the worker needs from a renderer: build a scene once per job,
//! then render buckets of it, row by row, on any thread.
//!
//! Rows are the unit the daemon can shrink a bucket at, so a renderer must give the same
//! sums for a row whether it renders it alone or as part of its bucket: each sample is a
//! pure function of (pixel, sample index, seed). A cancel reaches into a row
//! ([`BuiltScene::render_row_until`]): a row of one pixel may take minutes.
//!
//! [`CoreRenderer`] is rayfarm-core's renderer; for a photon-mapped job it also shoots
//! photon buckets and holds the photon maps the master merged. [`FakeRenderer`] is a fast,
//! deterministic stand-in for tests of the daemon's plumbing (not of images).

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, OnceLock};

use rayfarm_core::photon::record::Photon;
use rayfarm_core::photon::record::{decode_photons, encode_photons};
use rayfarm_core::photon::{PassMaps, PhotonSetup};
use rayfarm_core::{AssetStore, Bucket, PixelBlock, PixelSums, Rect, SceneDescription};

/// A scene built for rendering. Shared by every render thread of a job.
pub trait BuiltScene: Send + Sync {
    /// Renders one bucket on the calling thread. A pure function of (scene, bucket).
    fn render(&self, bucket: &Bucket) -> PixelBlock;

    /// Renders absolute image row `y` of `bucket` (`y0 <= y < y1`): its pixels, left to
    /// right, equal bit for bit to that row of `render(bucket)` (timings aside). The
    /// render threads call this, one row at a time. The default renders the one-row
    /// bucket.
    fn render_row(&self, bucket: &Bucket, y: u32) -> Vec<PixelSums> {
        self.render(&row_bucket(bucket, y)).pixels
    }

    /// [`BuiltScene::render_row`], given up (`None`) soon after `stop` says so: a
    /// renderer asks it at least every few dozen samples of a pixel, and asking changes
    /// no sum. The default asks only before the row.
    fn render_row_until(
        &self,
        bucket: &Bucket,
        y: u32,
        stop: &dyn Fn() -> bool,
    ) -> Option<Vec<PixelSums>> {
        (!stop()).then(|| self.render_row(bucket, y))
    }

    /// Shoots photon indices `range` of photon pass `pass`: the photons as map bytes
    /// (`rayfarm_core::photon::record::encode_photons`). The default shoots none.
    fn shoot_photons(&self, pass: u32, range: std::ops::Range<u32>) -> Result<Vec<u8>, String> {
        let _ = (pass, range);
        Err("this renderer shoots no photons".into())
    }

    /// Takes the merged photon map of a pass (the master's `PhotonMap` asset): later
    /// buckets whose samples read that pass use it. The default ignores it.
    fn load_photons(&self, bytes: &[u8]) -> Result<(), String> {
        let _ = bytes;
        Ok(())
    }
}

/// Row `y` of `bucket`, as a bucket of its own (same columns, same samples).
pub fn row_bucket(bucket: &Bucket, y: u32) -> Bucket {
    debug_assert!(
        bucket.rect.y0 <= y && y < bucket.rect.y1,
        "row {y} outside {bucket:?}"
    );
    Bucket {
        rect: Rect {
            y0: y,
            y1: y + 1,
            ..bucket.rect
        },
        samples: bucket.samples,
    }
}

/// Turns descriptions into renderable scenes.
pub trait Renderer: Send + Sync {
    /// Builds `description` with its `assets` (every id it lists is present).
    fn build(
        &self,
        description: &SceneDescription,
        assets: &AssetStore,
    ) -> Result<Arc<dyn BuiltScene>, String>;
}

/// rayfarm-core's renderer.
#[derive(Clone, Copy, Debug, Default)]
pub struct CoreRenderer;

struct CoreScene {
    scene: rayfarm_core::Scene,
    /// Photon maps by pass, oldest first: the master's (a staged job's) and those this
    /// worker shot for its own buckets (a pass-parallel job's, or a pass whose map it
    /// lacks); the last `kept` to be needed.
    maps: Mutex<VecDeque<(u32, Arc<LazyMaps>)>>,
    /// [`maps_kept`], asked once (the machine's parallelism is a system call, and a
    /// cgroup file read, away).
    kept: usize,
}

/// Photon passes a worker keeps the maps of: one for each render thread the machine
/// has (a pass-parallel job gives each thread its own pass, and a thread renders a
/// bucket row by row, asking for the map at each) and two more, at least
/// [`MASTER_MAPS_KEPT`].
fn maps_kept() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (cores + 2).max(MASTER_MAPS_KEPT)
}

/// Of those, the most that came from the master: a staged job gathers one pass at a
/// time (an adaptive one may go back to a lower pass for its next tiles), and a map of
/// a million photons or more should not be kept a dozen times over.
const MASTER_MAPS_KEPT: usize = 2;

/// A pass's maps, gridded by the first render thread that needs them (for a million
/// photons that is the better part of a second): from the master's photons, checked
/// when they arrived (on the daemon's async thread, which must not stall), or, when
/// none came, from photons that thread shoots. Threads that need it meanwhile wait for
/// that one rather than do it again.
struct LazyMaps {
    setup: PhotonSetup,
    pass: u32,
    /// The master sent it.
    given: bool,
    /// The master's photons until gridded (then `None`); `None` from the start when
    /// the pass is shot here.
    photons: Mutex<Option<Vec<Photon>>>,
    built: OnceLock<Arc<PassMaps>>,
}

impl LazyMaps {
    fn get(&self, scene: &rayfarm_core::Scene) -> Arc<PassMaps> {
        self.built
            .get_or_init(|| {
                let mut photons = lock(&self.photons);
                let maps = match photons.as_ref() {
                    Some(given) => PassMaps::build(&self.setup, self.pass, given),
                    // The same photons as the master's map would hold: the same pixels.
                    None => PassMaps::shoot(scene, self.pass, 1).0,
                };
                // Let go only once gridded: a build that panicked leaves them for the next.
                *photons = None;
                Arc::new(maps)
            })
            .clone()
    }
}

/// A lock whose holder panicked is still good: what it guards is replaced whole.
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl CoreScene {
    fn new(scene: rayfarm_core::Scene) -> Self {
        Self {
            scene,
            maps: Mutex::default(),
            kept: maps_kept(),
        }
    }

    /// The maps of `pass`: held (moved to the newest), or made the newest entry, to be
    /// shot by the first thread that asks. `photons`: the master's, for an entry made.
    fn entry(&self, pass: u32, photons: Option<Vec<Photon>>) -> Option<Arc<LazyMaps>> {
        let setup = self.scene.photon_setup()?;
        let mut held = lock(&self.maps);
        // A pass's photons are a function of the pass: one held (and perhaps gridded)
        // is kept.
        let maps = match held.iter().position(|(p, _)| *p == pass) {
            Some(i) => held.remove(i).expect("found").1,
            None => Arc::new(LazyMaps {
                setup,
                pass,
                given: photons.is_some(),
                photons: Mutex::new(photons),
                built: OnceLock::new(),
            }),
        };
        held.push_back((pass, maps.clone()));
        while held.iter().filter(|(_, m)| m.given).count() > MASTER_MAPS_KEPT {
            let oldest = held.iter().position(|(_, m)| m.given).expect("counted");
            held.remove(oldest);
        }
        while held.len() > self.kept {
            held.pop_front();
        }
        Some(maps)
    }
}

impl CoreScene {
    /// Renders `bucket`, or gives up once `stop` says so (asked as
    /// [`rayfarm_core::render::render_bucket_until`] asks it).
    fn render_until(&self, bucket: &Bucket, stop: &dyn Fn() -> bool) -> Option<PixelBlock> {
        let Some(setup) = self.scene.photon_setup() else {
            return rayfarm_core::render::render_bucket_until(&self.scene, bucket, stop);
        };
        // Pass by pass, each pass's maps from the cache (shot once however many rows and
        // buckets read it, while the bucket reads no more passes than are kept): the sums
        // of the parts are the whole bucket's, bit for bit.
        let mut block: Option<PixelBlock> = None;
        for (pass, parts) in setup.buckets_by_pass(&[*bucket], self.scene.spp()) {
            let maps = self
                .entry(pass, None)
                .expect("a photon scene")
                .get(&self.scene);
            for part in parts {
                let (done, _) = rayfarm_core::render::render_bucket_photons_until(
                    &self.scene,
                    &part,
                    &maps,
                    stop,
                )
                .expect("cut to the pass")?;
                match block.as_mut() {
                    // The one part of a one-pass bucket is its block, uncopied.
                    None => {
                        block = Some(PixelBlock {
                            bucket: *bucket,
                            ..done
                        })
                    }
                    Some(b) => b
                        .pixels
                        .iter_mut()
                        .zip(&done.pixels)
                        .for_each(|(s, a)| s.merge(a)),
                }
            }
        }
        Some(block.unwrap_or_else(|| PixelBlock::new(*bucket)))
    }
}

impl BuiltScene for CoreScene {
    fn render(&self, bucket: &Bucket) -> PixelBlock {
        self.render_until(bucket, &|| false).expect("never stopped")
    }

    fn render_row_until(
        &self,
        bucket: &Bucket,
        y: u32,
        stop: &dyn Fn() -> bool,
    ) -> Option<Vec<PixelSums>> {
        self.render_until(&row_bucket(bucket, y), stop)
            .map(|b| b.pixels)
    }

    fn shoot_photons(&self, pass: u32, range: std::ops::Range<u32>) -> Result<Vec<u8>, String> {
        let setup = self
            .scene
            .photon_setup()
            .ok_or("the scene has no photon integrator")?;
        if range.end > setup.photons_per_pass || pass >= setup.passes(self.scene.spp()) {
            return Err(format!(
                "photon bucket {range:?} of pass {pass} lies outside the job's {} passes of {} photons",
                setup.passes(self.scene.spp()),
                setup.photons_per_pass
            ));
        }
        let mut photons = Vec::new();
        rayfarm_core::photon::shoot(&self.scene, pass, range, &mut photons);
        Ok(encode_photons(pass, &photons))
    }

    fn load_photons(&self, bytes: &[u8]) -> Result<(), String> {
        if self.scene.photon_setup().is_none() {
            return Err("the scene has no photon integrator".into());
        }
        let (pass, photons) = decode_photons(bytes).map_err(|e| e.to_string())?;
        self.entry(pass, Some(photons));
        Ok(())
    }
}

impl Renderer for CoreRenderer {
    fn build(
        &self,
        description: &SceneDescription,
        assets: &AssetStore,
    ) -> Result<Arc<dyn BuiltScene>, String> {
        rayfarm_core::Scene::build(description, assets)
            .map(|scene| Arc::new(CoreScene::new(scene)) as Arc<dyn BuiltScene>)
            .map_err(|e| e.to_string())
    }
}

/// A deterministic fake: each sample's value is a hash of (pixel, sample index,
/// seed), so any split merges to the same film. Optionally burns time per sample
/// to make a slow node; the time is spent row by row, as a real render's would be.
#[derive(Clone, Copy, Debug, Default)]
pub struct FakeRenderer {
    /// Busy-wait per sample, in nanoseconds.
    pub ns_per_sample: u64,
}

struct FakeScene {
    seed: u64,
    ns_per_sample: u64,
}

/// splitmix64: a well-mixed hash of one word.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl BuiltScene for FakeScene {
    fn render(&self, bucket: &Bucket) -> PixelBlock {
        let mut block = PixelBlock::new(*bucket);
        let start = std::time::Instant::now();
        let budget = std::time::Duration::from_nanos(self.ns_per_sample * bucket.sample_count());
        for y in bucket.rect.y0..bucket.rect.y1 {
            for x in bucket.rect.x0..bucket.rect.x1 {
                for s in bucket.samples.start..bucket.samples.end {
                    let h =
                        mix(self.seed ^ mix(((x as u64) << 40) ^ ((y as u64) << 20) ^ s as u64));
                    let v = (h >> 40) as f32 / (1u64 << 24) as f32;
                    block.pixel_mut(x, y).add_sample([v, v * 0.5, 1.0 - v], 1.0);
                }
            }
        }
        while start.elapsed() < budget {
            std::hint::spin_loop();
        }
        block
    }
}

impl Renderer for FakeRenderer {
    fn build(
        &self,
        description: &SceneDescription,
        assets: &AssetStore,
    ) -> Result<Arc<dyn BuiltScene>, String> {
        if let Some(missing) = description.assets.iter().find(|a| !assets.contains(a)) {
            return Err(format!("asset {} missing", missing.to_hex()));
        }
        Ok(Arc::new(FakeScene {
            seed: description.sampler.seed,
            ns_per_sample: self.ns_per_sample,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayfarm_core::SampleRange;

    fn sphere() -> rayfarm_core::parse::Parsed {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/testdata/sphere.pbrt");
        rayfarm_core::parse::parse_pbrt_file(std::path::Path::new(path)).expect("sphere.pbrt")
    }

    /// A bucket's rows rendered one by one and stacked, as the render threads do.
    fn by_rows(scene: &dyn BuiltScene, bucket: &Bucket) -> PixelBlock {
        let mut block = PixelBlock::new(*bucket);
        block.pixels.clear();
        for y in bucket.rect.y0..bucket.rect.y1 {
            let row = scene.render_row(bucket, y);
            assert_eq!(row.len() as u32, bucket.rect.width());
            block.pixels.extend(row);
        }
        block
    }

    fn without_timings(mut block: PixelBlock) -> PixelBlock {
        for p in &mut block.pixels {
            p.time_ns = 0;
        }
        block
    }

    /// Off the film's edges and with a partial sample range, so an offset error shows.
    const BUCKET: Bucket = Bucket {
        rect: Rect {
            x0: 5,
            y0: 3,
            x1: 19,
            y1: 12,
        },
        samples: SampleRange { start: 2, end: 7 },
    };

    #[test]
    fn core_rows_stack_to_the_whole_bucket_bit_for_bit() {
        let parsed = sphere();
        let scene = CoreRenderer
            .build(&parsed.description, &parsed.assets)
            .unwrap();
        let whole = without_timings(scene.render(&BUCKET));
        assert!(
            whole.pixels.iter().any(|p| p.rgb[0] != 0),
            "the test scene renders black"
        );
        assert_eq!(without_timings(by_rows(&*scene, &BUCKET)), whole);
    }

    /// [`sphere`] rendered by sppm with `photons` paths a pass.
    fn sppm_sphere(photons: u32) -> rayfarm_core::parse::Parsed {
        use rayfarm_core::description::{IntegratorKind, PhotonDesc};
        let mut parsed = sphere();
        parsed.description.integrator.kind = IntegratorKind::Sppm(PhotonDesc {
            radius: 0.2,
            photons_per_pass: Some(photons),
        });
        parsed
    }

    #[test]
    fn a_photon_map_is_gridded_by_the_first_render_that_needs_it_and_changes_no_pixel() {
        let parsed = sppm_sphere(4096);
        let build = || {
            CoreScene::new(rayfarm_core::Scene::build(&parsed.description, &parsed.assets).unwrap())
        };
        let (with_map, alone) = (build(), build());
        let pass = BUCKET.samples.start;
        let bucket = Bucket {
            samples: SampleRange {
                start: pass,
                end: pass + 1,
            },
            ..BUCKET
        };
        let photons = with_map.shoot_photons(pass, 0..4096).unwrap();
        with_map.load_photons(&photons).unwrap();
        let held = |scene: &CoreScene| {
            let maps = lock(&scene.maps);
            let (_, lazy) = maps
                .iter()
                .find(|(p, _)| *p == pass)
                .expect("the map is held");
            let kept = lock(&lazy.photons).as_ref().map_or(0, Vec::len);
            (lazy.built.get().is_some(), kept)
        };
        let (built, kept) = held(&with_map);
        assert!(!built && kept > 0, "gridded on arrival");
        let block = without_timings(with_map.render(&bucket));
        assert_eq!(held(&with_map), (true, 0), "not gridded by the render");
        // A worker without the map shoots the pass itself, once for all its rows and
        // buckets: the same photons, the same block.
        assert_eq!(block, without_timings(alone.render(&bucket)));
        assert_eq!(held(&alone), (true, 0), "the pass it shot is kept, gridded");
        assert_eq!(block, without_timings(alone.render(&bucket)));
        assert!(block.pixels.iter().any(|p| p.rgb[0] != 0), "black");

        // The last maps to be needed are kept, whatever their passes (an adaptive job
        // goes back to lower passes for its next tiles); a pass sent again keeps its
        // grid; beyond `maps_kept` the oldest goes.
        let later = with_map.shoot_photons(pass + 1, 0..4096).unwrap();
        let earlier = with_map.shoot_photons(pass - 1, 0..4096).unwrap();
        with_map.load_photons(&later).unwrap();
        with_map.load_photons(&photons).unwrap();
        assert_eq!(held(&with_map), (true, 0), "sent again, gridded again");
        with_map.load_photons(&earlier).unwrap();
        let passes =
            |scene: &CoreScene| -> Vec<u32> { lock(&scene.maps).iter().map(|(p, _)| *p).collect() };
        assert_eq!(
            passes(&with_map),
            [pass, pass - 1],
            "two of the master's kept"
        );
        // Passes shot here (a pass-parallel job's) are kept up to `kept` in all.
        for extra in 0..with_map.kept as u32 - 1 {
            with_map.entry(100 + extra, None);
        }
        assert_eq!(
            passes(&with_map)[..2],
            [pass - 1, 100],
            "the oldest, {pass}, went"
        );
        assert_eq!(passes(&with_map).len(), with_map.kept);
    }

    #[test]
    fn a_bucket_of_several_photon_passes_is_the_core_render_and_shoots_each_once() {
        let parsed = sppm_sphere(2048);
        let scene = CoreScene::new(
            rayfarm_core::Scene::build(&parsed.description, &parsed.assets).unwrap(),
        );
        // Three passes (no more than any worker keeps), rendered row by row as the pool does.
        let bucket = Bucket {
            samples: SampleRange { start: 2, end: 5 },
            ..BUCKET
        };
        let whole = rayfarm_core::render::render_bucket(&scene.scene, &bucket);
        assert_eq!(
            without_timings(by_rows(&scene, &bucket)),
            without_timings(whole)
        );
        let passes: Vec<u32> = lock(&scene.maps).iter().map(|(p, _)| *p).collect();
        assert_eq!(passes, [2, 3, 4], "each pass shot once, for every row");
    }

    #[test]
    fn fake_rows_stack_to_the_whole_bucket_and_differ_between_rows() {
        let parsed = sphere();
        let scene = FakeRenderer::default()
            .build(&parsed.description, &parsed.assets)
            .unwrap();
        let whole = scene.render(&BUCKET);
        assert_eq!(by_rows(&*scene, &BUCKET), whole);
        assert_ne!(scene.render_row(&BUCKET, 3), scene.render_row(&BUCKET, 4));
    }

    #[test]
    fn fake_spends_its_time_per_row() {
        let parsed = sphere();
        let scene = FakeRenderer {
            ns_per_sample: 1_000_000,
        }
        .build(&parsed.description, &parsed.assets)
        .unwrap();
        // One row of 14 pixels × 5 samples: 70 ms, not the bucket's 630 ms.
        let start = std::time::Instant::now();
        scene.render_row(&BUCKET, 5);
        let t = start.elapsed();
        assert!(
            t >= std::time::Duration::from_millis(70) && t < std::time::Duration::from_millis(400),
            "{t:?}"
        );
    }
}
