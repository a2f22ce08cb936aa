//! Error of an image estimated from itself: no reference, only the per-pixel variance
//! that [`PixelSums`] already keeps.
//!
//! One definition serves every place that states an error without a reference: a
//! finished job's report, the EXR metadata, and adaptive sampling's first pass (later
//! passes, and an adaptive job's report, use [`crate::adaptive::Plan::estimate`], from
//! two blocks of samples, which Sobol' points do not fool). It
//! uses the same `ε` as [`crate::metrics`], so an estimate here and a measurement there
//! (`mean((a − b)² / (b² + ε))`) are the same quantity: the expected relative MSE of
//! the image against the converged one, if the estimator is unbiased.
//!
//! Pure arithmetic; it must not decide anything (what to do with an estimate belongs
//! to the caller).

use crate::film::PixelSums;
use crate::metrics::EPS;

/// Two-sided normal quantile at 95% confidence.
pub const Z_95: f64 = 1.959_963_984_540_054;

/// An estimate of an image's (or a region's) error from its own variance. Serialisable:
/// a finished job's status carries one.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ErrorEstimate {
    /// Estimated `mean(Var[value] / (value² + ε))` over pixels and channels: the
    /// relative MSE against the converged image.
    pub rel_mse: f64,
    /// Pixels the estimate covers.
    pub pixels: u64,
    /// Pixels with fewer than two samples: no variance is known for them, and they
    /// count as zero in `rel_mse` (so the estimate is then a lower bound).
    pub unknown: u64,
}

impl ErrorEstimate {
    /// Estimated relative RMSE, `sqrt(rel_mse)`.
    pub fn rel_rmse(&self) -> f64 {
        self.rel_mse.sqrt()
    }

    /// Half-width of the 95% confidence interval of a pixel's value, relative to the
    /// value, in the RMS over the region: `Z_95 · rel_rmse`.
    pub fn rel_error_95(&self) -> f64 {
        Z_95 * self.rel_rmse()
    }
}

/// Estimated relative variance of one pixel's value, averaged over its channels:
/// `mean_c Var[value_c] / (value_c² + ε)`. `None` with fewer than two samples.
pub fn pixel_rel_var(p: &PixelSums) -> Option<f64> {
    if p.samples < 2 {
        return None;
    }
    let v = p.value();
    let var = p.variance();
    Some((0..3).map(|c| var[c] / (v[c] * v[c] + EPS)).sum::<f64>() / 3.0)
}

/// The estimate over a set of pixels (a tile, a block, a whole film).
pub fn estimate<'a>(pixels: impl IntoIterator<Item = &'a PixelSums>) -> ErrorEstimate {
    let mut sum = EstimateSum::default();
    pixels.into_iter().for_each(|p| sum.add(p));
    sum.estimate()
}

/// [`estimate`] taken a pixel at a time (a film read in bands): the same figure, bit for
/// bit, for the same pixels in the same order.
#[derive(Clone, Copy, Debug, Default)]
pub struct EstimateSum {
    sum: f64,
    n: u64,
    unknown: u64,
}

impl EstimateSum {
    /// Adds one pixel.
    pub fn add(&mut self, p: &PixelSums) {
        self.n += 1;
        match pixel_rel_var(p) {
            Some(r) => self.sum += r,
            None => self.unknown += 1,
        }
    }

    /// The estimate over the pixels added so far.
    pub fn estimate(&self) -> ErrorEstimate {
        ErrorEstimate {
            rel_mse: if self.n == 0 {
                0.0
            } else {
                self.sum / self.n as f64
            },
            pixels: self.n,
            unknown: self.unknown,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixel(values: impl IntoIterator<Item = f32>) -> PixelSums {
        let mut p = PixelSums::default();
        for v in values {
            p.add_sample([v, v, v], 1.0);
        }
        p
    }

    #[test]
    fn constant_pixels_have_zero_estimated_error() {
        let ps = vec![pixel([0.5; 8]), pixel([2.0; 8])];
        let e = estimate(&ps);
        assert_eq!((e.rel_mse, e.pixels, e.unknown), (0.0, 2, 0));
    }

    #[test]
    fn estimate_matches_the_variance_of_the_mean_relative_to_the_value() {
        // Alternating 0 and 2: mean 1, sample variance 1000/999, 1000 samples.
        let p = pixel((0..1000).map(|i| if i % 2 == 0 { 0.0 } else { 2.0 }));
        let expected = (1.0 / 999.0) / (1.0 + EPS);
        let e = estimate([&p]);
        assert!((e.rel_mse - expected).abs() < 1e-12, "{e:?}");
        assert!((e.rel_error_95() - Z_95 * expected.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn pixels_with_one_sample_are_counted_as_unknown() {
        let ps = vec![pixel([1.0]), pixel([1.0, 3.0])];
        let e = estimate(&ps);
        assert_eq!((e.pixels, e.unknown), (2, 1));
        // Only the second pixel contributes: var of mean 2/2 = 1, value 2.
        assert!(
            (e.rel_mse - 0.5 * (1.0 / (4.0 + EPS))).abs() < 1e-12,
            "{e:?}"
        );
    }

    #[test]
    fn estimated_error_falls_as_one_over_samples() {
        let noisy = |n: usize| pixel((0..n).map(|i| (i % 4) as f32));
        let e16 = estimate([&noisy(16)]).rel_mse;
        let e64 = estimate([&noisy(64)]).rel_mse;
        let ratio = e16 / e64;
        assert!((ratio - 4.0).abs() < 0.3, "ratio {ratio}");
    }
}
