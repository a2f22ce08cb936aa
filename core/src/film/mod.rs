//! Buckets, pixel blocks and the film they merge into.
//!
//! A [`Bucket`] is the unit of work everywhere in rayfarm: a pixel [`Rect`] × a
//! [`SampleRange`]. Rendering one yields a [`PixelBlock`] of per-pixel sums, which
//! [`Film::merge`] adds into the film. Sums are fixed-point integers, so merging is
//! exact, associative and commutative: any split of an image into buckets, merged in
//! any order, yields the same film bit for bit. This module owns that arithmetic; it
//! must not know how samples are produced. [`TileFilm`] holds the same sums by tiles.

use serde::{Deserialize, Serialize};
use thiserror::Error;

mod sensor;
mod tiled;

pub use sensor::{SensorDesc, WHITE_BALANCE_RANGE};

pub use tiled::{MAX_TILE_SIDE, Tile, TileFilm, TileGrid};

/// Fractional bits of the fixed-point sums: a sample's contribution is rounded to
/// 2^-40 (≈ 9e-13). An i128 then holds 10^8 samples of radiance up to 10^9 each.
pub const FIXED_FRAC_BITS: u32 = 40;
const FIXED_ONE: f64 = (1u64 << FIXED_FRAC_BITS) as f64;

/// Largest |w·L| a sample may carry; larger ones are counted as bad, like NaN.
pub const MAX_SAMPLE: f64 = 1e9;

/// Converts to fixed point, rounding half away from zero (saturating at the i128 range,
/// which no finite sample reaches).
#[inline]
pub fn to_fixed(v: f64) -> i128 {
    let x = v * FIXED_ONE;
    // The hot path of every sample: f64 → i64 is one instruction where f64 → i128 and
    // `round` are library calls (measured: 35 → 16 ns per conversion). Below 2^63 (exact in
    // f64: every value under 8e6) truncate and round by the remainder, which is exact
    // (x − trunc(x) needs no rounding), so the result is `x.round()` bit for bit.
    if x.abs() < 9_223_372_036_854_775_808.0 {
        let t = x as i64;
        let frac = x - t as f64;
        (t + (frac >= 0.5) as i64 - (frac <= -0.5) as i64) as i128
    } else {
        x.round() as i128
    }
}

/// Converts from fixed point.
#[inline]
pub fn from_fixed(v: i128) -> f64 {
    v as f64 / FIXED_ONE
}

/// Half-open pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Rect {
    /// Left column (inclusive).
    pub x0: u32,
    /// Top row (inclusive).
    pub y0: u32,
    /// Right column (exclusive).
    pub x1: u32,
    /// Bottom row (exclusive).
    pub y1: u32,
}

impl Rect {
    /// The rectangle `[0, width) × [0, height)`.
    pub fn full(width: u32, height: u32) -> Self {
        Self {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.x1.saturating_sub(self.x0)
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.y1.saturating_sub(self.y0)
    }

    /// Number of pixels.
    pub fn area(&self) -> u64 {
        self.width() as u64 * self.height() as u64
    }

    /// Whether `self` lies inside `other`.
    pub fn within(&self, other: &Rect) -> bool {
        self.x0 >= other.x0 && self.y0 >= other.y0 && self.x1 <= other.x1 && self.y1 <= other.y1
    }

    /// Splits into a grid of `nx × ny` tiles (row-major), as even as integers allow.
    pub fn grid(&self, nx: u32, ny: u32) -> Vec<Rect> {
        let nx = nx.clamp(1, self.width().max(1));
        let ny = ny.clamp(1, self.height().max(1));
        let cut =
            |lo: u32, len: u32, n: u32, i: u32| lo + (len as u64 * i as u64 / n as u64) as u32;
        let mut out = Vec::with_capacity((nx * ny) as usize);
        for j in 0..ny {
            for i in 0..nx {
                out.push(Rect {
                    x0: cut(self.x0, self.width(), nx, i),
                    x1: cut(self.x0, self.width(), nx, i + 1),
                    y0: cut(self.y0, self.height(), ny, j),
                    y1: cut(self.y0, self.height(), ny, j + 1),
                });
            }
        }
        out
    }

    /// Splits into square-ish tiles of at most `size × size` pixels (row-major).
    pub fn tiles(&self, size: u32) -> Vec<Rect> {
        let size = size.max(1);
        self.grid(self.width().div_ceil(size), self.height().div_ceil(size))
    }
}

/// Half-open range of sample indices `[start, end)` within each pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct SampleRange {
    /// First sample index (inclusive).
    pub start: u32,
    /// Last sample index (exclusive).
    pub end: u32,
}

impl SampleRange {
    /// `[0, spp)`.
    pub fn all(spp: u32) -> Self {
        Self { start: 0, end: spp }
    }

    /// Number of samples per pixel in the range.
    pub fn len(&self) -> u32 {
        self.end.saturating_sub(self.start)
    }

    /// Whether the range holds no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The indices in both ranges (empty, starting at the later start, when none).
    pub fn intersect(self, other: SampleRange) -> SampleRange {
        let start = self.start.max(other.start);
        SampleRange {
            start,
            end: self.end.min(other.end).max(start),
        }
    }

    /// Splits into `n` consecutive ranges, as even as integers allow (empty ones dropped).
    pub fn split(&self, n: u32) -> Vec<SampleRange> {
        let n = n.clamp(1, self.len().max(1));
        let cut = |i: u32| self.start + (self.len() as u64 * i as u64 / n as u64) as u32;
        (0..n)
            .map(|i| SampleRange {
                start: cut(i),
                end: cut(i + 1),
            })
            .filter(|r| !r.is_empty())
            .collect()
    }
}

/// The unit of work: these pixels, these sample indices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Bucket {
    /// Pixels.
    pub rect: Rect,
    /// Sample indices for every pixel of `rect`.
    pub samples: SampleRange,
}

impl Bucket {
    /// A whole `width`×`height` image as `size`-pixel square tiles (edge tiles clipped),
    /// each with the same `samples`: how a local render cuts its work.
    pub fn tiled(width: u32, height: u32, size: u32, samples: SampleRange) -> Vec<Bucket> {
        Rect::full(width, height)
            .tiles(size)
            .into_iter()
            .map(|rect| Bucket { rect, samples })
            .collect()
    }

    /// Total number of camera samples.
    pub fn sample_count(&self) -> u64 {
        self.rect.area() * self.samples.len() as u64
    }
}

/// Per-pixel sums. Every field is an exact integer, so `a + b == b + a` bit for bit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PixelSums {
    /// Σ w·L per channel, fixed point ([`FIXED_FRAC_BITS`]). Divided by `weight` only when resolved.
    pub rgb: [i128; 3],
    /// Σ (w·L)² per channel, fixed point, saturating: the second moment for the variance.
    pub rgb_sq: [i128; 3],
    /// Σ w, fixed point.
    pub weight: i128,
    /// Samples that reached the film.
    pub samples: u32,
    /// Samples dropped because they were NaN or infinite.
    pub bad_samples: u32,
    /// Wall-clock nanoseconds spent on this pixel's samples (not part of the image's identity).
    pub time_ns: u64,
    /// Rays traced for this pixel's samples (closest-hit and shadow): what they cost,
    /// measured the same whoever rendered them (unlike `time_ns`), so adaptive sampling
    /// can weigh a tile's samples by it ([`crate::adaptive`]). Saturating.
    pub rays: u64,
}

impl PixelSums {
    /// No samples: what a pixel holds before anything is merged into it.
    pub const ZERO: Self = Self {
        rgb: [0; 3],
        rgb_sq: [0; 3],
        weight: 0,
        samples: 0,
        bad_samples: 0,
        time_ns: 0,
        rays: 0,
    };

    /// Bytes of [`PixelSums::write_le`]'s encoding.
    pub const ENCODED_BYTES: usize = 7 * 16 + 2 * 4 + 2 * 8;

    /// Appends the sums as little-endian integers, field by field in declaration order
    /// ([`PixelSums::ENCODED_BYTES`] bytes): a fixed layout for files.
    pub fn write_le(&self, out: &mut Vec<u8>) {
        for v in self.rgb.iter().chain(&self.rgb_sq).chain([&self.weight]) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.samples.to_le_bytes());
        out.extend_from_slice(&self.bad_samples.to_le_bytes());
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        out.extend_from_slice(&self.rays.to_le_bytes());
    }

    /// Reads what [`PixelSums::write_le`] wrote; `None` unless `b` holds exactly
    /// [`PixelSums::ENCODED_BYTES`].
    pub fn read_le(b: &[u8]) -> Option<Self> {
        if b.len() != Self::ENCODED_BYTES {
            return None;
        }
        let i128_at = |k: usize| i128::from_le_bytes(b[16 * k..16 * k + 16].try_into().unwrap());
        let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap());
        Some(Self {
            rgb: [i128_at(0), i128_at(1), i128_at(2)],
            rgb_sq: [i128_at(3), i128_at(4), i128_at(5)],
            weight: i128_at(6),
            samples: u32_at(112),
            bad_samples: u32_at(116),
            time_ns: u64_at(120),
            rays: u64_at(128),
        })
    }

    /// Adds one filtered sample of radiance `l` with filter weight `w`.
    /// Non-finite samples are counted and dropped.
    #[inline]
    pub fn add_sample(&mut self, l: [f32; 3], w: f32) {
        // Beyond MAX_SAMPLE a value is numerical blow-up, not light, and its square would
        // saturate the fixed-point sums.
        let ok = |v: f64| v.is_finite() && v.abs() <= MAX_SAMPLE;
        if !(l.iter().all(|&c| ok(c as f64 * w as f64)) && w.is_finite()) {
            self.bad_samples += 1;
            return;
        }
        for (c, &v) in l.iter().enumerate() {
            let wl = w as f64 * v as f64;
            self.rgb[c] += to_fixed(wl);
            self.rgb_sq[c] = self.rgb_sq[c].saturating_add(to_fixed(wl * wl));
        }
        self.weight += to_fixed(w as f64);
        self.samples += 1;
    }

    /// Adds another pixel's sums.
    #[inline]
    pub fn merge(&mut self, o: &PixelSums) {
        for c in 0..3 {
            self.rgb[c] += o.rgb[c];
            self.rgb_sq[c] = self.rgb_sq[c].saturating_add(o.rgb_sq[c]);
        }
        self.weight += o.weight;
        self.samples += o.samples;
        self.bad_samples += o.bad_samples;
        self.time_ns += o.time_ns;
        self.rays = self.rays.saturating_add(o.rays);
    }

    /// The pixel's value: Σ w·L / Σ w (black when no weight).
    pub fn value(&self) -> [f64; 3] {
        if self.weight == 0 {
            return [0.0; 3];
        }
        let w = from_fixed(self.weight);
        self.rgb.map(|s| from_fixed(s) / w)
    }

    /// Estimated variance of [`PixelSums::value`] per channel (of the mean, not of one sample).
    ///
    /// A second moment within rounding of the squared mean is reported as exactly zero:
    /// each sum's fixed-point rounding (half a step per sample, for m₂ and for m₁, which
    /// is squared) and the f64 cancellation in m₂ − m₁² leave a residue of up to
    /// (½ + |m₁|)·2⁻⁴⁰ + 4ε·m₂ that is no variance at all (a constant would show one).
    pub fn variance(&self) -> [f64; 3] {
        let n = self.samples as f64;
        if self.samples < 2 || self.weight == 0 {
            return [0.0; 3];
        }
        let mean_w = from_fixed(self.weight) / n;
        let mut out = [0.0; 3];
        for (c, o) in out.iter_mut().enumerate() {
            let m1 = from_fixed(self.rgb[c]) / n;
            let m2 = from_fixed(self.rgb_sq[c]) / n;
            let resolution = (0.5 + m1.abs()) / FIXED_ONE + 4.0 * f64::EPSILON * m2.abs();
            let spread = m2 - m1 * m1;
            let spread = if spread <= resolution { 0.0 } else { spread };
            let sample_var = spread * n / (n - 1.0);
            *o = sample_var / n / (mean_w * mean_w);
        }
        out
    }
}

/// A rendered bucket: sums for each pixel of `bucket.rect`, row-major.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PixelBlock {
    /// What was rendered.
    pub bucket: Bucket,
    /// `bucket.rect.area()` entries, row-major.
    pub pixels: Vec<PixelSums>,
}

impl PixelBlock {
    /// An empty block for `bucket`.
    pub fn new(bucket: Bucket) -> Self {
        Self {
            bucket,
            pixels: vec![PixelSums::default(); bucket.rect.area() as usize],
        }
    }

    /// The sums of pixel (x, y) in film coordinates.
    pub fn pixel_mut(&mut self, x: u32, y: u32) -> &mut PixelSums {
        let r = self.bucket.rect;
        &mut self.pixels[((y - r.y0) * r.width() + (x - r.x0)) as usize]
    }

    /// Samples dropped as NaN or infinite.
    pub fn bad_samples(&self) -> u64 {
        self.pixels.iter().map(|p| p.bad_samples as u64).sum()
    }
}

/// Why a block was refused. The film is unchanged when merge fails.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum FilmError {
    /// The block lies (partly) outside the film.
    #[error("block {rect:?} lies outside the {width}×{height} film")]
    OutOfBounds {
        /// The block's rectangle.
        rect: Rect,
        /// Film width.
        width: u32,
        /// Film height.
        height: u32,
    },
    /// The pixel count does not match the rectangle.
    #[error("block for {rect:?} holds {got} pixels, expected {expected}")]
    WrongSize {
        /// The block's rectangle.
        rect: Rect,
        /// Pixels present.
        got: usize,
        /// Pixels the rectangle needs.
        expected: usize,
    },
}

/// Checks that `block` lies inside a `width × height` film and holds one entry per
/// pixel of its rectangle.
fn check_block_shape(block: &PixelBlock, width: u32, height: u32) -> Result<(), FilmError> {
    let r = block.bucket.rect;
    if !r.within(&Rect::full(width, height)) {
        return Err(FilmError::OutOfBounds {
            rect: r,
            width,
            height,
        });
    }
    if block.pixels.len() as u64 != r.area() {
        return Err(FilmError::WrongSize {
            rect: r,
            got: block.pixels.len(),
            expected: r.area() as usize,
        });
    }
    Ok(())
}

/// Read access to a film's sums, however it is held ([`Film`], [`TileFilm`]).
pub trait FilmRead {
    /// Width in pixels.
    fn width(&self) -> u32;
    /// Height in pixels.
    fn height(&self) -> u32;
    /// The sums of pixel (x, y): zero where nothing was merged.
    fn pixel(&self, x: u32, y: u32) -> &PixelSums;
}

impl FilmRead for Film {
    fn width(&self) -> u32 {
        self.width
    }

    fn height(&self) -> u32 {
        self.height
    }

    fn pixel(&self, x: u32, y: u32) -> &PixelSums {
        Film::pixel(self, x, y)
    }
}

/// The image being accumulated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Film {
    width: u32,
    height: u32,
    pixels: Vec<PixelSums>,
}

impl Film {
    /// A black film.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            pixels: vec![PixelSums::default(); width as usize * height as usize],
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The sums of pixel (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> &PixelSums {
        &self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// All pixels, row-major.
    pub fn pixels(&self) -> &[PixelSums] {
        &self.pixels
    }

    /// Adds a block's sums into the film. Exact: merging the same set of blocks in any
    /// order yields identical films. Checks the block's shape first.
    pub fn merge(&mut self, block: &PixelBlock) -> Result<(), FilmError> {
        let r = block.bucket.rect;
        check_block_shape(block, self.width, self.height)?;
        let w = r.width() as usize;
        for (row, y) in (r.y0..r.y1).enumerate() {
            let dst = y as usize * self.width as usize + r.x0 as usize;
            let src = &block.pixels[row * w..(row + 1) * w];
            for (d, s) in self.pixels[dst..dst + w].iter_mut().zip(src) {
                d.merge(s);
            }
        }
        Ok(())
    }

    /// Resolved linear RGB, row-major, 3 floats per pixel.
    pub fn rgb(&self) -> Vec<f32> {
        self.pixels
            .iter()
            .flat_map(|p| p.value().map(|v| v as f32))
            .collect()
    }

    /// Total samples that reached the film.
    pub fn samples(&self) -> u64 {
        self.pixels.iter().map(|p| p.samples as u64).sum()
    }

    /// Total samples dropped as NaN or infinite.
    pub fn bad_samples(&self) -> u64 {
        self.pixels.iter().map(|p| p.bad_samples as u64).sum()
    }

    /// Mean of the resolved image per channel.
    pub fn mean_rgb(&self) -> [f64; 3] {
        let mut s = [0.0; 3];
        for p in &self.pixels {
            let v = p.value();
            for c in 0..3 {
                s[c] += v[c];
            }
        }
        s.map(|v| v / self.pixels.len().max(1) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block_with(bucket: Bucket, seed: u32) -> PixelBlock {
        let mut b = PixelBlock::new(bucket);
        for y in bucket.rect.y0..bucket.rect.y1 {
            for x in bucket.rect.x0..bucket.rect.x1 {
                for s in bucket.samples.start..bucket.samples.end {
                    let v = ((x * 7 + y * 13 + s * 31 + seed) % 97) as f32 / 9.7;
                    b.pixel_mut(x, y)
                        .add_sample([v, v * 0.5, 1.0 / (v + 0.1)], 1.0);
                }
            }
        }
        b
    }

    #[test]
    fn grid_covers_rect_exactly_once() {
        let r = Rect::full(103, 61);
        let tiles = r.grid(7, 5);
        assert_eq!(tiles.len(), 35);
        assert_eq!(tiles.iter().map(|t| t.area()).sum::<u64>(), r.area());
        let mut seen = vec![0u8; r.area() as usize];
        for t in &tiles {
            for y in t.y0..t.y1 {
                for x in t.x0..t.x1 {
                    seen[(y * 103 + x) as usize] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
    }

    #[test]
    fn sample_split_is_contiguous() {
        let r = SampleRange { start: 3, end: 20 };
        let parts = r.split(5);
        assert_eq!(parts.first().unwrap().start, 3);
        assert_eq!(parts.last().unwrap().end, 20);
        assert!(parts.windows(2).all(|w| w[0].end == w[1].start));
        assert_eq!(SampleRange::all(2).split(8).len(), 2);
    }

    #[test]
    fn merge_is_order_independent_bit_for_bit() {
        let full = Rect::full(16, 9);
        let mut blocks = Vec::new();
        for t in full.grid(3, 2) {
            for s in SampleRange::all(8).split(3) {
                blocks.push(block_with(
                    Bucket {
                        rect: t,
                        samples: s,
                    },
                    0,
                ));
            }
        }
        let mut a = Film::new(16, 9);
        for b in &blocks {
            a.merge(b).unwrap();
        }
        let mut b = Film::new(16, 9);
        for blk in blocks.iter().rev() {
            b.merge(blk).unwrap();
        }
        let mut c = Film::new(16, 9);
        c.merge(&block_with(
            Bucket {
                rect: full,
                samples: SampleRange::all(8),
            },
            0,
        ))
        .unwrap();
        assert_eq!(a, b);
        assert_eq!(a, c);
    }

    #[test]
    fn merge_refuses_bad_blocks_and_leaves_film_unchanged() {
        let mut f = Film::new(4, 4);
        let out = Bucket {
            rect: Rect {
                x0: 2,
                y0: 2,
                x1: 5,
                y1: 4,
            },
            samples: SampleRange::all(1),
        };
        assert!(matches!(
            f.merge(&PixelBlock::new(out)),
            Err(FilmError::OutOfBounds { .. })
        ));
        let mut short = PixelBlock::new(Bucket {
            rect: Rect::full(2, 2),
            samples: SampleRange::all(1),
        });
        short.pixels.pop();
        assert!(matches!(f.merge(&short), Err(FilmError::WrongSize { .. })));
        assert_eq!(f, Film::new(4, 4));
    }

    #[test]
    fn sums_round_trip_through_their_byte_layout() {
        let mut p = block_with(
            Bucket {
                rect: Rect::full(1, 1),
                samples: SampleRange::all(5),
            },
            3,
        )
        .pixels[0];
        p.rgb[1] = -p.rgb[1];
        p.time_ns = u64::MAX - 1;
        p.rays = 7;
        let mut bytes = Vec::new();
        p.write_le(&mut bytes);
        assert_eq!(bytes.len(), PixelSums::ENCODED_BYTES);
        assert_eq!(PixelSums::read_le(&bytes), Some(p));
        assert_eq!(PixelSums::read_le(&bytes[1..]), None);
        assert_eq!(PixelSums::ZERO, PixelSums::default());
    }

    #[test]
    fn non_finite_samples_are_counted_not_merged() {
        let mut p = PixelSums::default();
        p.add_sample([1.0, 1.0, 1.0], 1.0);
        p.add_sample([f32::NAN, 0.0, 0.0], 1.0);
        p.add_sample([f32::INFINITY, 0.0, 0.0], 1.0);
        assert_eq!((p.samples, p.bad_samples), (1, 2));
        assert_eq!(p.value(), [1.0, 1.0, 1.0]);
    }

    #[test]
    fn hundred_million_samples_lose_nothing() {
        // 10^8 samples of 0.1 merged as 10^4 blocks of 10^4: the mean is exact to the
        // fixed-point step (input values are f32), where naive f32 accumulation would drift by percent.
        let mut one = PixelSums::default();
        for _ in 0..10_000 {
            one.add_sample([0.1, 1e-6, 3.0e4], 1.0);
        }
        let mut total = PixelSums::default();
        for _ in 0..10_000 {
            total.merge(&one);
        }
        let v = total.value();
        assert_eq!(total.samples, 100_000_000);
        assert!((v[0] - 0.1f32 as f64).abs() < 1e-12, "{v:?}");
        assert!((v[1] / (1e-6f32 as f64) - 1.0).abs() < 1e-6, "{v:?}");
        assert!((v[2] / 3.0e4 - 1.0).abs() < 1e-7, "{v:?}");
    }

    #[test]
    fn to_fixed_rounds_half_away_from_zero_as_round_does_on_both_paths() {
        for v in [
            0.0, 1e-3, -1e-3, 0.1, 1.0, 3.5e6, -7e6, 8.5e6, 1e9, -1e9, 1e18, 1e-13, 4.5e-13,
        ] {
            assert_eq!(to_fixed(v), (v * FIXED_ONE).round() as i128, "{v}");
        }
        // Exact halves of a step, both signs.
        for k in [0.5f64, 1.5, 2.5, -0.5, -1.5, 1e6 + 0.5] {
            assert_eq!(to_fixed(k / FIXED_ONE), k.round() as i128, "{k} steps");
        }
        assert_eq!(to_fixed(f64::NAN), 0);
        assert_eq!(to_fixed(f64::INFINITY), i128::MAX);
    }

    #[test]
    fn variance_of_constant_is_zero_and_of_two_values_is_known() {
        let mut p = PixelSums::default();
        for _ in 0..10 {
            p.add_sample([2.0, 2.0, 2.0], 1.0);
        }
        assert!(p.variance()[0].abs() < 1e-12);
        let mut q = PixelSums::default();
        for i in 0..1000 {
            let v = if i % 2 == 0 { 0.0 } else { 2.0 };
            q.add_sample([v, v, v], 1.0);
        }
        // Sample variance ≈ 1 (1000/999), variance of the mean ≈ 1/1000.
        let var = q.variance()[0];
        assert!((var - 1.0 / 999.0).abs() < 1e-9, "{var}");
    }
}
