//! A tile's error estimated from two disjoint blocks of its samples.
//!
//! A pixel's own variance ([`crate::estimate`]) treats its samples as independent; the
//! Sobol' sampler's are stratified, so that estimate overstates the error, and by how
//! much depends on the region (1.5–2.5× on flat walls, up to 30× on edges, where
//! stratification does most). Here the plan keeps each pixel's mean at the previous
//! pass boundary `n₀` (the block `[0, n₀)`); at the next boundary `n` the mean of the
//! block `[n₀, n)` follows exactly from the film's sums, and the two blocks' difference
//! `D` measures the error that the stratification actually left: for blocks of
//! independent samples `E[D²]·n₀(n−n₀)/n²` is the variance of the `n`-sample mean. Each
//! block is one or two aligned nets of the pixel's sequence, so `D` sees their
//! stratification (not the finer one of their union, so it still errs high, by much
//! less). On Bitterli's cornell-box at 32 + 32 spp its tile estimates are 1.4× the
//! measured error (the pixel variance's 2.2×) and follow it more closely (log
//! correlation 0.46 against 0.32).
//!
//! Pure arithmetic on films; it decides nothing.

use crate::film::{FilmRead, Rect, from_fixed};
use crate::metrics::EPS;

/// Each pixel's mean and filter weight at one pass boundary of one tile.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct Snapshot {
    /// The tile's samples per pixel when it was taken (`n₀`).
    spp: u32,
    /// Per pixel of the tile, row-major: mean R, G, B and the filter weight `W₀`.
    /// f32: the estimate needs the block means to far less than f32's precision.
    pixels: Vec<[f32; 4]>,
}

impl Snapshot {
    /// The tile `rect` of `film`, which holds `spp` samples per pixel there.
    pub(super) fn take<F: FilmRead + ?Sized>(film: &F, rect: Rect, spp: u32) -> Self {
        let pixels = pixels(film, rect)
            .map(|p| {
                let v = p.value();
                [
                    v[0] as f32,
                    v[1] as f32,
                    v[2] as f32,
                    from_fixed(p.weight) as f32,
                ]
            })
            .collect();
        Self { spp, pixels }
    }

    /// Estimated relative MSE of the tile's pixels at `spp` samples (`film` now), from
    /// the two blocks `[0, n₀)` and `[n₀, spp)`; `None` when `spp` is not past the
    /// snapshot's or a pixel's second block has no weight (its samples were NaN).
    pub(super) fn rel_mse<F: FilmRead + ?Sized>(
        &self,
        film: &F,
        rect: Rect,
        spp: u32,
    ) -> Option<f64> {
        if spp <= self.spp || self.pixels.len() as u64 != rect.area() {
            return None;
        }
        let (n0, n) = (self.spp as f64, spp as f64);
        let scale = n0 * (n - n0) / (n * n);
        let mut sum = 0.0;
        for (p, s) in pixels(film, rect).zip(&self.pixels) {
            let (w, w0) = (from_fixed(p.weight), s[3] as f64);
            if w - w0 <= 0.0 {
                return None;
            }
            let value = p.value();
            for c in 0..3 {
                let a = s[c] as f64;
                let b = (from_fixed(p.rgb[c]) - w0 * a) / (w - w0);
                sum += (a - b) * (a - b) * scale / (value[c] * value[c] + EPS);
            }
        }
        Some(sum / (3.0 * self.pixels.len() as f64))
    }
}

/// The pixels of `rect`, row-major.
fn pixels<F: FilmRead + ?Sized>(
    film: &F,
    rect: Rect,
) -> impl Iterator<Item = &crate::film::PixelSums> {
    (rect.y0..rect.y1).flat_map(move |y| (rect.x0..rect.x1).map(move |x| film.pixel(x, y)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::{Bucket, Film, SampleRange};

    /// The planner tests' synthetic renderer, noise `noise` everywhere in `rect`.
    fn add(film: &mut Film, rect: Rect, samples: SampleRange, noise: f32) {
        crate::adaptive::tests::render(film, &[Bucket { rect, samples }], |_, _| noise);
    }

    #[test]
    fn independent_samples_give_the_variance_of_the_mean() {
        // Var[u] = 1/3: the 64-sample mean's relative variance is 0.25/3/64/(1+ε).
        let rect = Rect::full(32, 32);
        let mut film = Film::new(32, 32);
        add(&mut film, rect, SampleRange { start: 0, end: 16 }, 0.5);
        let snap = Snapshot::take(&film, rect, 16);
        add(&mut film, rect, SampleRange { start: 16, end: 64 }, 0.5);
        let est = snap.rel_mse(&film, rect, 64).unwrap();
        let exact = 0.25 / 3.0 / 64.0 / (1.0 + EPS);
        // 1,024 pixels: the estimate's own spread is about √(2/1024) = 4.4%.
        assert!((est / exact - 1.0).abs() < 0.15, "{est:e} vs {exact:e}");
    }

    #[test]
    fn a_constant_tile_has_zero_error_and_no_second_block_has_none() {
        let rect = Rect::full(16, 16);
        let mut film = Film::new(16, 16);
        add(&mut film, rect, SampleRange { start: 0, end: 16 }, 0.0);
        let snap = Snapshot::take(&film, rect, 16);
        assert_eq!(snap.rel_mse(&film, rect, 16), None);
        add(&mut film, rect, SampleRange { start: 16, end: 32 }, 0.0);
        let est = snap.rel_mse(&film, rect, 32).unwrap();
        assert!(est < 1e-15, "{est:e}");
    }
}
