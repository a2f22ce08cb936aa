//! Cutting a job's image into buckets: the paper's three distribution modes.
//!
//! Pure arithmetic on sizes; knows nothing of scenes or workers. Every mode covers
//! each (pixel, sample index) exactly once, which is what makes any split merge to
//! the same film bit for bit.

use rayfarm_core::{Bucket, Rect, SampleRange};
use rayfarm_protocol::Split;

/// Most buckets a job may have (the scheduler keeps a little state per bucket).
pub const MAX_BUCKETS: u32 = 262_144;

/// In `tiles` mode the first pass (the probe) takes this share of the samples (at
/// least one): cheap, yet it measures every tile's cost, and the scheduler orders the
/// second pass by it. A coarse whole image exists once the probe is merged.
const PROBE_SHARE: u32 = 16;

/// Buckets per render thread that `auto` aims for: enough that the fast nodes are never
/// starved early, few enough that per-bucket overhead stays small. Splitting takes care
/// of the tail, so this need not be large.
const AUTO_PER_THREAD: u32 = 16;

/// Samples per pixel from which `auto` adds a probe pass (`tiles`): below, the probe's
/// second block per pixel costs more on the wire than its cost map saves (measured in
/// the simulator on `paper-15.toml`, 100 Mbps links, at 16 spp).
const AUTO_PROBE_SPP: u32 = 64;

/// The split `--split auto` picks: `tiles` (a probe pass, then the rest ordered by the
/// cost it measured) from [`AUTO_PROBE_SPP`] samples per pixel, `pixels` below.
pub fn auto_split(spp: u32) -> Split {
    if spp >= AUTO_PROBE_SPP {
        Split::Tiles
    } else {
        Split::Pixels
    }
}

/// Whether a uniform job with a progressive photon integrator (`passes` photon passes,
/// one per sample index) renders *pass-parallel*: split by samples over the whole image,
/// so that each photon pass is read by one bucket, whose worker shoots it itself. No map
/// goes over the wire and no pass waits for another; the photon work is the staged
/// job's (each pass shot once). The alternative stages each pass on the master (its
/// photon buckets, then its map to every worker, then its gather tiles), which keeps
/// every thread on one pass at a time: what a job of fewer passes than threads needs.
/// `samples` asks for it; `auto` picks it when there are at least
/// [`PASSES_PER_THREAD`] passes per render thread connected; `pixels` and `tiles` stage.
pub fn pass_parallel(split: Split, passes: u32, threads: u32) -> bool {
    match split {
        Split::Samples => passes > 1,
        Split::Auto => passes > 1 && passes >= PASSES_PER_THREAD * threads.max(1),
        Split::Pixels | Split::Tiles => false,
    }
}

/// Photon passes per render thread from which `auto` renders a photon job
/// pass-parallel ([`pass_parallel`]): two, so that the last passes' tail is short.
pub const PASSES_PER_THREAD: u32 = 2;

/// The bucket count `--buckets auto` picks: [`AUTO_PER_THREAD`] per render thread of the
/// cluster (tiles mode: that many tiles, each in two passes), between 16 and 4,096, and
/// no tile smaller than 16×16 pixels (or the whole image, for a small one).
pub fn auto_buckets(width: u32, height: u32, spp: u32, split: Split, threads: u32) -> u32 {
    let tiles_max = ((width as u64 * height as u64) / 256).clamp(1, 4096) as u32;
    let tiles = (AUTO_PER_THREAD * threads.max(1))
        .clamp(16, 4096)
        .min(tiles_max);
    match split {
        Split::Auto => auto_buckets(width, height, spp, auto_split(spp), threads),
        Split::Pixels => tiles,
        Split::Samples => spp.clamp(1, 16),
        Split::Tiles => tiles * if spp > 1 { 2 } else { 1 },
    }
}

/// Buckets a split aims for when the submission says 0 and nothing is known of the
/// cluster.
pub fn default_buckets(split: Split, spp: u32) -> u32 {
    match split {
        Split::Pixels | Split::Tiles | Split::Auto => 64,
        Split::Samples => spp.clamp(1, 16),
    }
}

/// A grid of about `n` tiles over a `width × height` image, close to square tiles.
fn grid(width: u32, height: u32, n: u32) -> Vec<Rect> {
    let n = n.max(1) as f64;
    let nx = (n * width as f64 / height as f64).sqrt().round().max(1.0) as u32;
    let ny = (n / nx as f64).round().max(1.0) as u32;
    Rect::full(width, height).grid(nx.min(width), ny.min(height))
}

/// The buckets of a job, in the sequential order first-come-first-served hands them out.
///
/// - `pixels`: about `n` tiles, each with all `spp` samples, row-major.
/// - `samples`: the whole image with `n` sample ranges; when `n` exceeds `spp`, a few
///   large tiles each with every one-sample range. Pass-major.
/// - `tiles`: about `n / 2` tiles × two passes, the probe (1/16 of the samples, at
///   least one) and the rest, pass-major, so the probe of every tile goes out before
///   the rest of any.
/// - `auto`: [`auto_split`]'s choice.
pub fn buckets(width: u32, height: u32, spp: u32, split: Split, n: u32) -> Vec<Bucket> {
    let n = if n == 0 {
        default_buckets(split, spp)
    } else {
        n
    }
    .min(MAX_BUCKETS);
    let all = SampleRange::all(spp);
    let split = match split {
        Split::Auto => auto_split(spp),
        s => s,
    };
    let (rects, ranges) = match split {
        Split::Pixels => (grid(width, height, n), vec![all]),
        Split::Samples => {
            let passes = n.min(spp).max(1);
            let tiles = n.div_ceil(passes);
            (grid(width, height, tiles), all.split(passes))
        }
        Split::Tiles if spp > 1 && n > 1 => {
            let probe = (spp / PROBE_SHARE).max(1);
            let ranges = vec![
                SampleRange {
                    start: 0,
                    end: probe,
                },
                SampleRange {
                    start: probe,
                    end: spp,
                },
            ];
            (grid(width, height, n.div_ceil(2)), ranges)
        }
        Split::Tiles | Split::Auto => (grid(width, height, n), vec![all]),
    };
    ranges
        .iter()
        .flat_map(|&samples| rects.iter().map(move |&rect| Bucket { rect, samples }))
        .collect()
}

/// Most camera samples in one bucket of an adaptive pass: a 16×16 tile at 256 spp.
/// A tile that needs more (late passes go to 1,024 spp and beyond) is cut into
/// consecutive sample ranges, so the pass's tail is not one tile on one thread.
pub const ADAPTIVE_BUCKET_SAMPLES: u64 = 1 << 16;

/// The buckets of one adaptive pass (one bucket per tile, from
/// [`rayfarm_core::adaptive::Plan::next_pass`]): each cut into as few consecutive
/// sample ranges as keep it within [`ADAPTIVE_BUCKET_SAMPLES`]. Covers exactly what
/// the pass covers, in its order; the cut changes nothing in the image.
pub fn adaptive_pass(pass: Vec<Bucket>) -> Vec<Bucket> {
    pass.into_iter()
        .flat_map(|b| {
            let parts = b.sample_count().div_ceil(ADAPTIVE_BUCKET_SAMPLES).max(1);
            b.samples
                .split(parts.min(u32::MAX as u64) as u32)
                .into_iter()
                .map(move |samples| Bucket {
                    rect: b.rect,
                    samples,
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn photon_jobs_go_pass_parallel_when_asked_or_when_passes_outnumber_threads() {
        assert!(pass_parallel(Split::Samples, 4, 64));
        assert!(
            !pass_parallel(Split::Samples, 1, 1),
            "one pass: nothing to spread"
        );
        assert!(pass_parallel(Split::Auto, 64, 32));
        assert!(!pass_parallel(Split::Auto, 63, 32));
        assert!(
            pass_parallel(Split::Auto, 16, 0),
            "nobody connected yet: as one thread"
        );
        assert!(!pass_parallel(Split::Pixels, 1024, 1));
        assert!(!pass_parallel(Split::Tiles, 1024, 1));
    }

    /// Every (pixel, sample) covered exactly once.
    fn assert_exact_cover(bs: &[Bucket], w: u32, h: u32, spp: u32) {
        let mut seen = vec![0u8; (w * h * spp) as usize];
        for b in bs {
            for y in b.rect.y0..b.rect.y1 {
                for x in b.rect.x0..b.rect.x1 {
                    for s in b.samples.start..b.samples.end {
                        seen[((y * w + x) * spp + s) as usize] += 1;
                    }
                }
            }
        }
        assert!(
            seen.iter().all(|&c| c == 1),
            "{} buckets do not cover exactly once",
            bs.len()
        );
    }

    #[test]
    fn every_mode_covers_each_sample_once() {
        for split in [Split::Pixels, Split::Samples, Split::Tiles, Split::Auto] {
            for (w, h, spp, n) in [
                (37, 23, 8, 0),
                (64, 64, 4, 7),
                (5, 3, 2, 100),
                (1, 1, 1, 1),
                (16, 9, 16, 40),
            ] {
                let bs = buckets(w, h, spp, split, n);
                assert!(!bs.is_empty());
                assert_exact_cover(&bs, w, h, spp);
            }
        }
    }

    #[test]
    fn pixels_mode_keeps_all_samples_in_each_bucket() {
        let bs = buckets(64, 32, 8, Split::Pixels, 8);
        assert_eq!(bs.len(), 8);
        assert!(bs.iter().all(|b| b.samples == SampleRange::all(8)));
    }

    #[test]
    fn samples_mode_sends_the_whole_image_when_it_can() {
        let bs = buckets(64, 32, 16, Split::Samples, 4);
        assert_eq!(bs.len(), 4);
        assert!(
            bs.iter()
                .all(|b| b.rect == Rect::full(64, 32) && b.samples.len() == 4)
        );
    }

    #[test]
    fn tiles_mode_probes_every_tile_first() {
        let bs = buckets(64, 64, 32, Split::Tiles, 32);
        assert_eq!(bs.len(), 32);
        // The first half of the buckets covers the whole image with the probe pass.
        let first: Vec<_> = bs.iter().take(16).collect();
        assert!(
            first
                .iter()
                .all(|b| b.samples == SampleRange { start: 0, end: 2 })
        );
        assert_eq!(first.iter().map(|b| b.rect.area()).sum::<u64>(), 64 * 64);
        assert!(
            bs[16..]
                .iter()
                .all(|b| b.samples.start == 2 && b.samples.end == 32)
        );
    }

    #[test]
    fn auto_scales_with_the_cluster_within_bounds() {
        assert_eq!(auto_buckets(900, 900, 16, Split::Pixels, 16), 256);
        assert_eq!(auto_buckets(900, 900, 16, Split::Tiles, 16), 512);
        assert_eq!(auto_buckets(900, 900, 16, Split::Pixels, 1), 16);
        assert_eq!(auto_buckets(900, 900, 16, Split::Pixels, 100_000), 3164);
        assert_eq!(auto_buckets(8, 8, 16, Split::Pixels, 64), 1);
        assert_eq!(auto_buckets(900, 900, 1, Split::Tiles, 16), 256);
        assert_eq!(auto_split(16), Split::Pixels);
        assert_eq!(auto_split(256), Split::Tiles);
    }

    #[test]
    fn adaptive_pass_cuts_heavy_tiles_into_sample_ranges() {
        let tile = |x0, start, end| Bucket {
            rect: Rect {
                x0,
                y0: 0,
                x1: x0 + 16,
                y1: 16,
            },
            samples: SampleRange { start, end },
        };
        let pass = vec![tile(0, 16, 64), tile(16, 1024, 4096)];
        let out = adaptive_pass(pass.clone());
        // 256 px × 48 samples fits; 256 px × 3072 samples is 12 buckets of 256.
        assert_eq!(out[0], pass[0]);
        assert_eq!(out.len(), 13);
        assert!(
            out[1..]
                .iter()
                .all(|b| b.rect == pass[1].rect && b.sample_count() <= ADAPTIVE_BUCKET_SAMPLES)
        );
        assert_eq!(out[1].samples.start, 1024);
        assert_eq!(out[12].samples.end, 4096);
        assert!(
            out[1..]
                .windows(2)
                .all(|w| w[0].samples.end == w[1].samples.start)
        );
    }

    #[test]
    fn bucket_count_is_capped() {
        assert!(buckets(4096, 4096, 1, Split::Pixels, u32::MAX).len() as u32 <= MAX_BUCKETS + 256);
    }
}
