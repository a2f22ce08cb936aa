//! Adaptive sampling to a target error: which tiles of an image get more samples, and
//! how many.
//!
//! An adaptive job is rendered in passes over a fixed grid of tiles ([`tile_grid`],
//! a function of the image size only). After each pass, when every bucket of it is
//! merged, [`Plan::next_pass`] reads the film: a tile whose estimated relative error
//! ([`crate::estimate`], `rel_error_95`, at 95% confidence) is at or below its own
//! target ([`tile_target`], never above the job's) stops; the others get their next
//! sample range. Pass boundaries fall on `2^k` and `3·2^(k−1)` samples per pixel (16,
//! 24, 32, 48, 64, …, and `max_spp` last): either is one or two aligned blocks of the
//! Sobol' sampler's sequence, each a stratified net. Because decisions read only merged
//! films and the film's sums are exact, the image is the same bit for bit whoever
//! rendered what. The job's nominal samples per pixel (the sampler's padded size) must
//! be `max_spp`, so that sample `i` of a pixel is the same whichever pass draws it.
//!
//! Why a tile's own target: stopping every tile exactly at the job's target `E` is the
//! cheapest way to bring each below `E`, but its image is no better on average than a
//! uniform render of the same cost (tile `i` of per-sample relative variance `vᵢ` then
//! has `nᵢ ∝ vᵢ`, and `Σ vᵢ/nᵢ` is the same as for equal `nᵢ`). With `cᵢ` the cost of
//! one of its samples (rays per sample, [`crate::film::PixelSums::rays`]), the mean
//! error for a given cost is least with `nᵢ ∝ √(vᵢ/cᵢ)` (Cauchy–Schwarz). The plan
//! solves "least mean error for the cost, every tile below `E`": `nᵢ = max(√(vᵢ·u_q/cᵢ),
//! vᵢ) / e²` (`e` the target as a relative RMSE, `uᵢ = vᵢ·cᵢ`), the price of a sample
//! set where the tiles above the [`SHAPE_QUANTILE`] of `u` are exactly at `E`. Those
//! stop at `E`; any other stops at `E·(uᵢ/u_q)^¼` ([`tile_target`]): a quiet tile, or
//! one whose samples are cheap, is worth taking further.
//!
//! This module owns the stopping and growth rules; it must not render, do I/O, read a
//! clock or know about workers.

use serde::{Deserialize, Serialize};
use thiserror::Error;

mod blocks;

use blocks::Snapshot;

use crate::estimate::{ErrorEstimate, Z_95, estimate};
use crate::film::{Bucket, Film, FilmRead, Rect, SampleRange};

/// Samples per pixel of the first pass: enough for a per-pixel variance estimate that
/// is not dominated by its own noise (the estimate's relative spread is about
/// `sqrt(2 / n)`, 35% at 16), and a full 16-point Sobol' net per pixel.
pub const FIRST_PASS_SPP: u32 = 16;

/// `--max-spp` when none is given: a tile that never reaches the target (a caustic, a
/// firefly) costs at most 256× the first pass. The scene's own spp plays no part in an
/// adaptive job; the target error takes its place.
pub const DEFAULT_MAX_SPP: u32 = 4096;

/// A tile's samples grow by at most this factor per pass: the estimate at few samples
/// is noisy (one firefly can inflate it tenfold), so a predicted need is trusted only
/// this far; a larger factor means fewer passes (fewer barriers on a farm).
pub const MAX_GROWTH: u32 = 4;

/// The quantile of the tiles' per-sample relative variance at and above which a tile
/// stops at the job's target; quieter tiles stop lower ([`tile_target`]). At 0.9 the
/// plan costs about 1.4× what stopping every tile at the target would on Bitterli's
/// cornell-box and veach-mis (estimated from 64-spp films) and its image's relMSE is
/// 13% and 23% below a uniform render of the same cost, where plain stopping ties.
pub const SHAPE_QUANTILE: f64 = 0.9;

/// Preferred tile edge in pixels: small enough to follow the image's features, large
/// enough (256 pixels) that the tile's estimate averages out per-pixel noise.
pub const TILE_EDGE: u32 = 16;

/// Most tiles in a grid: the edge doubles until the grid fits, so a large image does
/// not become tens of thousands of buckets per pass.
pub const MAX_TILES: usize = 4096;

/// Why a plan could not be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AdaptiveError {
    /// The target error is not a finite number in (0, 1).
    #[error("target error {0}: must be a finite number in (0, 1)")]
    TargetError(f64),
    /// `max_spp` is zero.
    #[error("max spp 0: must be at least 1")]
    MaxSpp,
    /// The image has no pixels.
    #[error("image {0}x{1} has no pixels")]
    EmptyImage(u32, u32),
    /// The film handed to [`Plan::next_pass`] is not the plan's size.
    #[error("film is {got:?}, the plan is for {expected:?}")]
    FilmSize {
        /// The film's size.
        got: (u32, u32),
        /// The plan's size.
        expected: (u32, u32),
    },
}

/// Where a tile stands. Closed set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TileState {
    /// Has samples planned or still needs more.
    Open,
    /// Its estimated error reached the target: no more samples.
    Converged,
    /// It reached `max_spp` above the target: no more samples.
    Capped,
}

/// One tile of the grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tile {
    /// Its pixels.
    pub rect: Rect,
    /// Samples per pixel planned so far: every pixel gets indices `[0, spp)`.
    pub spp: u32,
    /// Where it stands.
    pub state: TileState,
    /// Its estimated `rel_error_95` at the last pass boundary (`None` before the first).
    pub error: Option<f64>,
    /// Its estimated per-sample relative variance (`rel_mse × spp`) at the last pass
    /// boundary: `None` before the first, or while a pixel has fewer than two samples.
    pub rel_var: Option<f64>,
    /// Rays per sample over its pixels at the last pass boundary: what one more of its
    /// samples costs. 1 before the first, or when the film counts no rays.
    pub cost: f64,
    /// The `rel_error_95` it stops at ([`tile_target`]), as of the last pass boundary.
    pub target: f64,
}

/// An adaptive job's progress, for status lines.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// The target relative error at 95% confidence.
    pub target_error: f64,
    /// The cap on samples per pixel.
    pub max_spp: u32,
    /// Passes planned so far (1 while the first renders).
    pub pass: u32,
    /// Tiles in the grid.
    pub tiles: u32,
    /// Tiles that reached the target.
    pub converged: u32,
    /// Tiles stopped at `max_spp` above the target.
    pub capped: u32,
    /// Fewest samples per pixel planned for any tile.
    pub spp_min: u32,
    /// Most samples per pixel planned for any tile.
    pub spp_max: u32,
    /// Largest estimated `rel_error_95` of any tile at the last pass boundary.
    pub worst_error: f64,
}

/// The estimated error a finished render reports: its plan's ([`Plan::estimate`], what its
/// tiles stopped on) when it was sampled adaptively, else the pixel variance's
/// ([`estimate`]). One rule for the farm and `rayfarm render`.
pub fn image_estimate(film: &Film, plan: Option<&Plan>) -> ErrorEstimate {
    plan.and_then(Plan::estimate)
        .unwrap_or_else(|| estimate(film.pixels()))
}

/// The fixed tile grid of a `width × height` adaptive job: [`TILE_EDGE`]-pixel tiles,
/// the edge doubled until there are at most [`MAX_TILES`]. Row-major.
pub fn tile_grid(width: u32, height: u32) -> Vec<Rect> {
    let mut edge = TILE_EDGE;
    loop {
        let n = width.div_ceil(edge) as usize * height.div_ceil(edge) as usize;
        if n <= MAX_TILES {
            return Rect::full(width, height).tiles(edge);
        }
        edge *= 2;
    }
}

/// The smallest pass boundary at or above `n`: a power of two, or three times a power
/// of two (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, …). Either is one or two aligned blocks of a
/// pixel's shuffled Sobol' indices, each a net.
pub fn boundary_at_least(n: u64) -> u64 {
    let p = n.max(1).next_power_of_two();
    let three_quarters = p / 4 * 3;
    if p >= 4 && three_quarters >= n {
        three_quarters
    } else {
        p
    }
}

/// Samples per pixel a tile at `spp` with estimated error `error` (above `target`)
/// should have after its next pass: the count the estimate predicts (error falls as
/// `1/sqrt(n)`), rounded up to a pass boundary ([`boundary_at_least`]), at least 1.5×
/// and at most [`MAX_GROWTH`]× `spp`, and never above `max_spp`.
pub fn next_spp(spp: u32, error: f64, target: f64, max_spp: u32) -> u32 {
    let spp = spp.max(1) as u64;
    let need = spp as f64 * (error / target).powi(2);
    let lo = boundary_at_least((spp * 3).div_ceil(2));
    let hi = boundary_at_most(spp * MAX_GROWTH as u64).max(lo);
    let want = if need.is_finite() {
        boundary_at_least(need.ceil().min(u32::MAX as f64) as u64)
    } else {
        hi
    };
    want.clamp(lo, hi).min(max_spp as u64) as u32
}

/// The largest pass boundary at or below `n` (at least 1).
fn boundary_at_most(n: u64) -> u64 {
    let p = 1u64 << (63 - n.max(1).leading_zeros());
    if p >= 2 && p / 2 * 3 <= n {
        p / 2 * 3
    } else {
        p
    }
}

/// A tile's own target `rel_error_95`: the job's `target` for a tile whose per-sample
/// relative variance times cost per sample, `u`, is at least `u_q` (the
/// [`SHAPE_QUANTILE`] of all tiles'), `target·(u / u_q)^¼` below it (the module doc
/// says why). `target` itself when either is unknown or `u_q` is 0.
pub fn tile_target(target: f64, u: Option<f64>, u_q: Option<f64>) -> f64 {
    match (u, u_q) {
        (Some(v), Some(q)) if q > 0.0 && v < q => target * (v / q).sqrt().sqrt(),
        _ => target,
    }
}

/// Rays per sample over the pixels of `r` (1 when the film counts none: every sample
/// costs the same).
fn rays_per_sample<F: FilmRead + ?Sized>(film: &F, r: Rect) -> f64 {
    let (mut rays, mut samples) = (0u64, 0u64);
    for y in r.y0..r.y1 {
        for x in r.x0..r.x1 {
            let p = film.pixel(x, y);
            rays = rays.saturating_add(p.rays);
            samples += p.samples as u64 + p.bad_samples as u64;
        }
    }
    if rays == 0 || samples == 0 {
        1.0
    } else {
        rays as f64 / samples as f64
    }
}

/// The `q` quantile (nearest rank, `q` in [0, 1]) of `values`; `None` when empty.
fn quantile(mut values: Vec<f64>, q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let rank = ((values.len() as f64 * q).ceil() as usize).clamp(1, values.len());
    Some(values[rank - 1])
}

/// The plan of one adaptive job: its tiles and what each has been given. Serialisable,
/// so that a master can journal it at each pass boundary and resume the job after a
/// restart where it stood (the plan and the film determine every later pass).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    width: u32,
    height: u32,
    /// Finite, in (0, 1).
    target_error: f64,
    /// At least 1; the job's nominal samples per pixel.
    max_spp: u32,
    /// Passes planned so far.
    pass: u32,
    /// The fixed grid, row-major; never changes after `new`.
    tiles: Vec<Tile>,
    /// Per tile, its pixels at its last pass boundary while it is open (`None` before its
    /// first and once it stops): the first block of [`blocks`]' estimate.
    snapshots: Vec<Option<Snapshot>>,
}

impl Plan {
    /// A plan for a `width × height` image: no samples yet.
    pub fn new(
        width: u32,
        height: u32,
        target_error: f64,
        max_spp: u32,
    ) -> Result<Self, AdaptiveError> {
        if !(target_error.is_finite() && target_error > 0.0 && target_error < 1.0) {
            return Err(AdaptiveError::TargetError(target_error));
        }
        if max_spp == 0 {
            return Err(AdaptiveError::MaxSpp);
        }
        if width == 0 || height == 0 {
            return Err(AdaptiveError::EmptyImage(width, height));
        }
        let tiles: Vec<Tile> = tile_grid(width, height)
            .into_iter()
            .map(|rect| Tile {
                rect,
                spp: 0,
                state: TileState::Open,
                error: None,
                rel_var: None,
                cost: 1.0,
                target: target_error,
            })
            .collect();
        Ok(Self {
            width,
            height,
            target_error,
            max_spp,
            pass: 0,
            snapshots: vec![None; tiles.len()],
            tiles,
        })
    }

    /// The next pass, read from `film` holding every sample planned so far: one
    /// bucket per tile that needs more, its range starting where the tile's samples
    /// end. The first call plans [`FIRST_PASS_SPP`] (or `max_spp`, if smaller) for
    /// every tile and reads nothing. Empty when every tile has stopped: the job is done.
    ///
    /// A tile's error is estimated from its last two blocks of samples ([`blocks`]), or
    /// at its first boundary from its pixels' variance ([`crate::estimate`], which errs
    /// high). It stops when its `rel_error_95` is at or below its own target
    /// ([`tile_target`], from every tile's latest variance) (converged) or when it has
    /// `max_spp` (capped). A tile with a pixel of fewer than two samples (its samples
    /// were NaN) has no estimate and grows by [`MAX_GROWTH`].
    pub fn next_pass<F: FilmRead + ?Sized>(
        &mut self,
        film: &F,
    ) -> Result<Vec<Bucket>, AdaptiveError> {
        if (film.width(), film.height()) != (self.width, self.height) {
            return Err(AdaptiveError::FilmSize {
                got: (film.width(), film.height()),
                expected: (self.width, self.height),
            });
        }
        // Read every open tile first: each tile's target depends on all tiles' variance.
        for (t, snap) in self.tiles.iter_mut().zip(&self.snapshots) {
            if t.state != TileState::Open || t.spp == 0 {
                continue;
            }
            let r = t.rect;
            let e =
                estimate((r.y0..r.y1).flat_map(|y| (r.x0..r.x1).map(move |x| film.pixel(x, y))));
            let blocks = snap.as_ref().and_then(|s| s.rel_mse(film, r, t.spp));
            let rel_mse = match blocks {
                Some(m) if e.unknown == 0 => m,
                _ => e.rel_mse,
            };
            t.error = Some(Z_95 * rel_mse.sqrt());
            t.rel_var = (e.unknown == 0).then_some(rel_mse * t.spp as f64);
            t.cost = rays_per_sample(film, r);
        }
        let worth = |t: &Tile| t.rel_var.map(|v| v * t.cost);
        let u_q = quantile(
            self.tiles.iter().filter_map(worth).collect(),
            SHAPE_QUANTILE,
        );
        let first = FIRST_PASS_SPP.min(self.max_spp);
        let mut out = Vec::new();
        let open = self.tiles.iter_mut().zip(self.snapshots.iter_mut());
        for (t, snap) in open.filter(|(t, _)| t.state == TileState::Open) {
            let next = match t.error {
                None => first,
                Some(err) => {
                    t.target = tile_target(self.target_error, worth(t), u_q);
                    // Unknown pixels: the estimate is only a lower bound.
                    let err = if t.rel_var.is_some() {
                        err
                    } else {
                        f64::INFINITY
                    };
                    if err <= t.target {
                        t.state = TileState::Converged;
                        *snap = None;
                        continue;
                    }
                    if t.spp >= self.max_spp {
                        t.state = TileState::Capped;
                        *snap = None;
                        continue;
                    }
                    next_spp(t.spp, err, t.target, self.max_spp)
                }
            };
            if t.spp > 0 {
                *snap = Some(Snapshot::take(film, t.rect, t.spp));
            }
            out.push(Bucket {
                rect: t.rect,
                samples: SampleRange {
                    start: t.spp,
                    end: next,
                },
            });
            t.spp = next;
        }
        if !out.is_empty() {
            self.pass += 1;
        }
        Ok(out)
    }

    /// The tiles, row-major.
    pub fn tiles(&self) -> &[Tile] {
        &self.tiles
    }

    /// Passes planned so far.
    pub fn pass(&self) -> u32 {
        self.pass
    }

    /// The target `rel_error_95`.
    pub fn target_error(&self) -> f64 {
        self.target_error
    }

    /// The cap on samples per pixel (the job's nominal spp).
    pub fn max_spp(&self) -> u32 {
        self.max_spp
    }

    /// Whether every tile has stopped.
    pub fn is_done(&self) -> bool {
        self.tiles.iter().all(|t| t.state != TileState::Open)
    }

    /// Camera samples planned so far over the whole image.
    pub fn samples_planned(&self) -> u64 {
        self.tiles
            .iter()
            .map(|t| t.rect.area() * t.spp as u64)
            .sum()
    }

    /// The image's estimated error as the plan sees it: each tile's last two-block
    /// estimate (what it was stopped on), as a relative MSE, weighted by its pixels; `None`
    /// until every tile has one. An adaptive job reports this rather than the pixel
    /// variance's [`estimate`], which under Sobol' points errs high (1.5–2.5×) and would
    /// have a job asked for E report more than E.
    pub fn estimate(&self) -> Option<ErrorEstimate> {
        let (mut sum, mut pixels) = (0.0, 0u64);
        for t in &self.tiles {
            let rel_rmse = t.error? / Z_95;
            sum += rel_rmse * rel_rmse * t.rect.area() as f64;
            pixels += t.rect.area();
        }
        Some(ErrorEstimate {
            rel_mse: sum / pixels.max(1) as f64,
            pixels,
            unknown: 0,
        })
    }

    /// The plan's progress, for status lines.
    pub fn progress(&self) -> Progress {
        let count = |s: TileState| self.tiles.iter().filter(|t| t.state == s).count() as u32;
        Progress {
            target_error: self.target_error,
            max_spp: self.max_spp,
            pass: self.pass,
            tiles: self.tiles.len() as u32,
            converged: count(TileState::Converged),
            capped: count(TileState::Capped),
            spp_min: self.tiles.iter().map(|t| t.spp).min().unwrap_or(0),
            spp_max: self.tiles.iter().map(|t| t.spp).max().unwrap_or(0),
            worst_error: self
                .tiles
                .iter()
                .filter_map(|t| t.error)
                .fold(0.0, f64::max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::PixelBlock;
    use crate::sampler::mix64;

    /// A synthetic renderer: pixel (x, y)'s sample `i` is `1 + noise(x, y) · u`, with
    /// `u` uniform in [-1, 1) from a hash of (x, y, i): a pure function, like the real one.
    pub(super) fn render(film: &mut Film, buckets: &[Bucket], noise: impl Fn(u32, u32) -> f32) {
        render_costed(film, buckets, noise, |_, _| 0);
    }

    /// [`render`], each sample of pixel (x, y) tracing `rays(x, y)` rays.
    fn render_costed(
        film: &mut Film,
        buckets: &[Bucket],
        noise: impl Fn(u32, u32) -> f32,
        rays: impl Fn(u32, u32) -> u64,
    ) {
        for b in buckets {
            let mut block = PixelBlock::new(*b);
            for y in b.rect.y0..b.rect.y1 {
                for x in b.rect.x0..b.rect.x1 {
                    for i in b.samples.start..b.samples.end {
                        let h = mix64((x as u64) << 40 ^ (y as u64) << 20 ^ i as u64);
                        let u = (h >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0;
                        let v = 1.0 + noise(x, y) * u;
                        block.pixel_mut(x, y).add_sample([v, v, v], 1.0);
                        block.pixel_mut(x, y).rays += rays(x, y);
                    }
                }
            }
            film.merge(&block).unwrap();
        }
    }

    /// Runs a plan to the end; returns it, the film and every pass's buckets.
    fn run(
        w: u32,
        h: u32,
        target: f64,
        max_spp: u32,
        noise: impl Fn(u32, u32) -> f32 + Copy,
    ) -> (Plan, Film, Vec<Vec<Bucket>>) {
        run_costed(w, h, target, max_spp, noise, |_, _| 0)
    }

    /// [`run`] with [`render_costed`].
    fn run_costed(
        w: u32,
        h: u32,
        target: f64,
        max_spp: u32,
        noise: impl Fn(u32, u32) -> f32 + Copy,
        rays: impl Fn(u32, u32) -> u64 + Copy,
    ) -> (Plan, Film, Vec<Vec<Bucket>>) {
        let mut plan = Plan::new(w, h, target, max_spp).unwrap();
        let mut film = Film::new(w, h);
        let mut passes = Vec::new();
        loop {
            let pass = plan.next_pass(&film).unwrap();
            if pass.is_empty() {
                break;
            }
            render_costed(&mut film, &pass, noise, rays);
            passes.push(pass);
            assert!(passes.len() < 64, "the plan never ends");
        }
        (plan, film, passes)
    }

    #[test]
    fn first_pass_gives_every_tile_sixteen_samples() {
        let mut plan = Plan::new(40, 20, 0.05, 1024).unwrap();
        let pass = plan.next_pass(&Film::new(40, 20)).unwrap();
        assert_eq!(pass.len(), plan.tiles().len());
        assert!(pass.iter().all(|b| b.samples == SampleRange::all(16)));
        assert_eq!(pass.iter().map(|b| b.rect.area()).sum::<u64>(), 800);
        assert_eq!(plan.pass(), 1);
        assert_eq!(plan.samples_planned(), 800 * 16);
    }

    #[test]
    fn a_constant_tile_converges_after_the_first_pass() {
        let (plan, film, passes) = run(32, 32, 0.01, 4096, |_, _| 0.0);
        assert_eq!(passes.len(), 1);
        assert!(plan.is_done());
        assert!(
            plan.tiles()
                .iter()
                .all(|t| t.state == TileState::Converged && t.spp == 16 && t.error == Some(0.0))
        );
        assert_eq!(film.samples(), 32 * 32 * 16);
    }

    #[test]
    fn a_noisy_tile_gets_more_samples_than_a_quiet_one() {
        // Left half (x < 16) noise-free, right half noisy.
        let noise = |x: u32, _y: u32| if x < 16 { 0.0 } else { 1.0 };
        let (plan, film, passes) = run(32, 16, 0.05, 4096, noise);
        let [quiet, noisy] = plan.tiles() else {
            panic!("expected two tiles: {:?}", plan.tiles())
        };
        assert_eq!((quiet.spp, quiet.state), (16, TileState::Converged));
        assert_eq!(noisy.state, TileState::Converged);
        assert!(noisy.spp > 16, "{noisy:?}");
        assert!(noisy.error.unwrap() <= 0.05, "{noisy:?}");
        assert!(passes.len() > 1);
        assert_eq!(film.pixel(0, 0).samples, 16);
        assert_eq!(film.pixel(31, 15).samples, noisy.spp);
    }

    #[test]
    fn the_plans_estimate_is_its_tiles_last_estimates_weighted_by_pixels() {
        let noise = |x: u32, _y: u32| if x < 16 { 0.0 } else { 1.0 };
        assert!(
            Plan::new(32, 16, 0.05, 4096).unwrap().estimate().is_none(),
            "before any pass"
        );
        let (plan, film, _) = run(32, 16, 0.05, 4096, noise);
        let [quiet, noisy] = plan.tiles() else {
            panic!("expected two tiles: {:?}", plan.tiles())
        };
        let e = plan.estimate().unwrap();
        // Two tiles of 256 pixels: the quiet one's error is 0.
        let noisy_rel_mse = (noisy.error.unwrap() / Z_95).powi(2);
        assert_eq!((quiet.error, e.pixels, e.unknown), (Some(0.0), 512, 0));
        assert!(
            (e.rel_mse - noisy_rel_mse / 2.0).abs() <= 1e-15 * noisy_rel_mse,
            "{e:?}"
        );
        // Every tile at its target or below: so is the whole image, at 95%.
        assert!(e.rel_error_95() <= 0.05, "{e:?}");
        // The pixel variance gives another figure for the same film.
        assert!(estimate(film.pixels()).rel_mse != e.rel_mse);
    }

    #[test]
    fn passes_end_on_boundaries_and_continue_where_the_last_ended() {
        let (plan, _, passes) = run(48, 16, 0.02, 4096, |x, _| x as f32 / 48.0);
        let mut covered = vec![0u32; plan.tiles().len()];
        for pass in &passes {
            for b in pass {
                let i = plan.tiles().iter().position(|t| t.rect == b.rect).unwrap();
                assert_eq!(b.samples.start, covered[i], "a gap or an overlap: {b:?}");
                let end = b.samples.end as u64;
                assert_eq!(boundary_at_least(end), end, "{b:?}");
                assert!(b.samples.end <= b.samples.start.max(4) * MAX_GROWTH);
                covered[i] = b.samples.end;
            }
        }
        let spp: Vec<u32> = plan.tiles().iter().map(|t| t.spp).collect();
        assert_eq!(covered, spp);
    }

    #[test]
    fn pass_boundaries_are_powers_of_two_and_three_times_them() {
        let at_least: Vec<u64> = (1..=17).map(boundary_at_least).collect();
        assert_eq!(
            at_least,
            [1, 2, 3, 4, 6, 6, 8, 8, 12, 12, 12, 12, 16, 16, 16, 16, 24]
        );
        let at_most: Vec<u64> = [1, 2, 3, 5, 64, 95, 96, 100].map(boundary_at_most).to_vec();
        assert_eq!(at_most, [1, 2, 3, 4, 64, 64, 96, 96]);
    }

    #[test]
    fn quieter_tiles_stop_below_the_target_by_the_fourth_root_of_their_variance() {
        assert_eq!(tile_target(0.1, Some(4.0), Some(4.0)), 0.1);
        assert_eq!(tile_target(0.1, Some(9.0), Some(4.0)), 0.1);
        assert!((tile_target(0.1, Some(0.25), Some(4.0)) - 0.05).abs() < 1e-12);
        assert_eq!(tile_target(0.1, None, Some(4.0)), 0.1);
        assert_eq!(tile_target(0.1, Some(0.0), Some(0.0)), 0.1);
        assert_eq!(tile_target(0.1, Some(0.0), Some(1.0)), 0.0);

        // Eight quiet tiles (noise 0.1) and two noisy (1.0): the noisy ones hold the 90%
        // quantile and stop at the target; the quiet ones at about √(0.1) of it.
        let noisy = |x: u32, y: u32| y < 16 && x < 32;
        let noise = move |x: u32, y: u32| if noisy(x, y) { 1.0 } else { 0.1 };
        let (plan, _, _) = run(80, 32, 0.05, 1 << 16, noise);
        for t in plan.tiles() {
            assert_eq!(t.state, TileState::Converged, "{t:?}");
            assert!(t.error.unwrap() <= t.target, "{t:?}");
            if noisy(t.rect.x0, t.rect.y0) {
                assert_eq!(t.target, 0.05, "{t:?}");
            } else {
                assert!(t.target > 0.05 * 0.25 && t.target < 0.05 * 0.45, "{t:?}");
            }
        }
    }

    #[test]
    fn tiles_whose_samples_cost_less_are_taken_further() {
        // Equal noise; two tiles of ten trace 16 rays a sample, the others one: the
        // expensive ones stop at the target, the cheap ones at (1/16)^¼ = ½ of it.
        let dear = |x: u32, y: u32| y < 16 && x < 32;
        let rays = move |x: u32, y: u32| if dear(x, y) { 16 } else { 1 };
        let (plan, _, _) = run_costed(80, 32, 0.05, 1 << 16, |_, _| 0.5, rays);
        for t in plan.tiles() {
            assert_eq!(t.state, TileState::Converged, "{t:?}");
            if dear(t.rect.x0, t.rect.y0) {
                assert_eq!((t.target, t.cost), (0.05, 16.0), "{t:?}");
            } else {
                assert_eq!(t.cost, 1.0, "{t:?}");
                assert!((t.target / 0.025 - 1.0).abs() < 0.1, "{t:?}");
                assert!(t.spp >= 2 * plan.tiles()[0].spp, "{t:?}");
            }
        }
    }

    #[test]
    fn the_plan_has_lower_mean_error_than_uniform_sampling_of_the_same_cost() {
        // 64 tiles whose noise spans a factor of 16 (variance 256).
        let noise = |x: u32, y: u32| 0.05 * (1.0 + ((x / 16 + 8 * (y / 16)) % 16) as f32);
        let (w, h) = (128, 128);
        let (_, film, _) = run(w, h, 0.05, 1 << 14, noise);
        // Every pixel's exact value is 1: the mean error is measurable.
        let rel_mse = |f: &Film| {
            f.pixels()
                .iter()
                .map(|p| (p.value()[0] - 1.0).powi(2) / (1.0 + crate::metrics::EPS))
                .sum::<f64>()
                / f.pixels().len() as f64
        };
        let spp = (film.samples() as f64 / (w * h) as f64).round() as u32;
        let mut uniform = Film::new(w, h);
        render(
            &mut uniform,
            &Bucket::tiled(w, h, 16, SampleRange::all(spp)),
            noise,
        );
        let (adaptive, uniform) = (rel_mse(&film), rel_mse(&uniform));
        assert!(
            adaptive < 0.85 * uniform,
            "adaptive {adaptive:.3e} vs uniform {uniform:.3e} at {spp} spp"
        );
    }

    #[test]
    fn max_spp_caps_a_tile_that_never_converges() {
        let (plan, film, passes) = run(16, 16, 1e-6, 100, |_, _| 1.0);
        assert!(
            plan.tiles()
                .iter()
                .all(|t| t.state == TileState::Capped && t.spp == 100)
        );
        // 16, 64, 100: the growth cap, then max_spp.
        let ends: Vec<u32> = passes.iter().map(|p| p[0].samples.end).collect();
        assert_eq!(ends, vec![16, 64, 100]);
        assert_eq!(film.pixel(3, 3).samples, 100);
        assert_eq!(plan.progress().capped, 1);
    }

    #[test]
    fn max_spp_below_the_first_pass_is_one_uniform_pass() {
        let (plan, _, passes) = run(16, 16, 1e-6, 8, |_, _| 1.0);
        assert_eq!(passes.len(), 1);
        assert_eq!(passes[0][0].samples, SampleRange::all(8));
        assert_eq!(plan.tiles()[0].state, TileState::Capped);
    }

    #[test]
    fn the_plan_is_a_function_of_the_film_alone() {
        // A checkerboard of quiet and noisy tiles.
        let noise = |x: u32, y: u32| {
            if (x / 16 + y / 16).is_multiple_of(2) {
                0.2
            } else {
                1.0
            }
        };
        let a = run(64, 48, 0.03, 2048, noise);
        let b = run(64, 48, 0.03, 2048, noise);
        assert_eq!(a.0, b.0);
        assert_eq!(a.1, b.1);
        assert_eq!(a.2, b.2);
        // Tiles differ in samples: the noise differs between them.
        let p = a.0.progress();
        assert!(p.spp_min < p.spp_max, "{p:?}");
    }

    #[test]
    fn growth_follows_the_estimate_within_bounds() {
        // Error 1.2× the target: 16·1.44 = 23 → 24.
        assert_eq!(next_spp(16, 0.12, 0.1, 4096), 24);
        // Barely above: still 1.5×.
        assert_eq!(next_spp(16, 0.1001, 0.1, 4096), 24);
        assert_eq!(next_spp(24, 0.1001, 0.1, 4096), 48);
        // 2×: 64 exactly; 54 → 64.
        assert_eq!(next_spp(16, 0.2, 0.1, 4096), 64);
        assert_eq!(next_spp(24, 0.15, 0.1, 4096), 64);
        // Far above: MAX_GROWTH.
        assert_eq!(next_spp(16, 10.0, 0.1, 4096), 64);
        assert_eq!(next_spp(24, 10.0, 0.1, 4096), 96);
        assert_eq!(next_spp(16, f64::INFINITY, 0.1, 4096), 64);
        // The cap.
        assert_eq!(next_spp(1024, 0.2, 0.1, 3000), 3000);
    }

    #[test]
    fn bad_parameters_are_refused() {
        for e in [0.0, 1.0, -0.1, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                Plan::new(4, 4, e, 16),
                Err(AdaptiveError::TargetError(_))
            ));
        }
        assert_eq!(Plan::new(4, 4, 0.1, 0), Err(AdaptiveError::MaxSpp));
        assert!(Plan::new(0, 4, 0.1, 16).is_err());
        let mut p = Plan::new(4, 4, 0.1, 16).unwrap();
        assert!(matches!(
            p.next_pass(&Film::new(5, 4)),
            Err(AdaptiveError::FilmSize { .. })
        ));
    }

    #[test]
    fn a_large_image_gets_larger_tiles() {
        assert_eq!(tile_grid(256, 256).len(), 256);
        let big = tile_grid(4096, 4096);
        assert!(big.len() <= MAX_TILES && big.len() >= MAX_TILES / 4);
        assert_eq!(big.iter().map(|t| t.area()).sum::<u64>(), 4096 * 4096);
    }
}
