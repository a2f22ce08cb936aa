//! Hard cases for accumulation: 10⁸ samples into one pixel, through [`PixelSums`] and
//! [`Film::merge`], lose nothing, and the variance of a constant is exactly zero.

use rayfarm_core::film::from_fixed;
use rayfarm_core::{Bucket, Film, PixelBlock, PixelSums, Rect, SampleRange};

/// The f32 nearest 1e-3, which is what a sample of 1e-3 is: 1.0000000474974513e-3.
const SAMPLE: f32 = 1e-3;
const N: u64 = 100_000_000;

/// The exact sum of N such samples (1e5 is 4.7e-8 away from it: the input is f32).
fn exact_sum() -> f64 {
    N as f64 * SAMPLE as f64
}

fn check(p: &PixelSums) {
    assert_eq!(p.samples as u64, N);
    assert_eq!(p.bad_samples, 0);
    let sum = from_fixed(p.rgb[0]);
    let rel = (sum / exact_sum() - 1.0).abs();
    // Each sample is rounded to the fixed-point step 2^-40, the same way every time: at
    // most 4.5e-13 of 1e-3, 4.5e-10 relative, so the sum is within 1e-9 of exact. Naive
    // f32 accumulation stalls at 32768 (1e-3 is below half an ulp there), and f64's
    // carries ~1e-8 of drift after 10⁸ additions.
    assert!(
        rel < 1e-9,
        "sum {sum} vs {} (relative {rel:e})",
        exact_sum()
    );
    assert!(((sum - 1e5) / 1e5).abs() < 1e-7, "sum {sum} is not 1e5");
    let mean = p.value()[0];
    assert!((mean / SAMPLE as f64 - 1.0).abs() < 1e-9, "mean {mean}");
    // A constant has no variance, exactly: not a rounding residue of the fixed point.
    assert_eq!(p.variance(), [0.0; 3], "variance of a constant");
}

#[test]
fn hundred_million_samples_of_1e_minus_3_merged_as_blocks_sum_to_1e5_within_1e_minus_9() {
    // 10⁴ blocks of one pixel × 10⁴ samples, merged into a film.
    let bucket = Bucket {
        rect: Rect::full(1, 1),
        samples: SampleRange::all(10_000),
    };
    let mut block = PixelBlock::new(bucket);
    for _ in 0..10_000 {
        block.pixels[0].add_sample([SAMPLE, SAMPLE, SAMPLE], 1.0);
    }
    let mut film = Film::new(1, 1);
    for _ in 0..10_000 {
        film.merge(&block).unwrap();
    }
    check(film.pixel(0, 0));
}

#[test]
fn ten_million_samples_added_one_by_one_then_merged_tenfold_sum_to_1e5_within_1e_minus_9() {
    // The direct loop, at 10⁷ (1.4 s at opt-level 3 here; 10⁸ took 13.8 s, too long for
    // a unit test), then that pixel merged ten times.
    let mut one = PixelSums::default();
    for _ in 0..N / 10 {
        one.add_sample([SAMPLE, SAMPLE, SAMPLE], 1.0);
    }
    let mut p = PixelSums::default();
    for _ in 0..10 {
        p.merge(&one);
    }
    check(&p);
    let naive = (0..N).fold(0.0f32, |s, _| s + SAMPLE);
    assert_eq!(naive, 32768.0, "naive f32 accumulation, for contrast");
}

#[test]
fn variance_of_a_constant_is_zero_at_every_magnitude_and_of_a_spread_is_not() {
    for v in [1e-7f32, 1e-3, 0.1, 1.0, 3.7, 1e3, 1e6] {
        let mut p = PixelSums::default();
        for _ in 0..1000 {
            p.add_sample([v, v * 0.5, v * 3.0], 1.0);
        }
        assert_eq!(p.variance(), [0.0; 3], "variance of the constant {v}");
        // One sample of twice the value is a spread (variance v²/1001 of one sample)
        // the fixed point resolves from 1e-3 up (below, it is under the 2^-40 step).
        if v >= 1e-3 {
            p.add_sample([2.0 * v, v, v], 1.0);
            let want = (v as f64).powi(2) / 1001.0 / 1001.0;
            let got = p.variance()[0];
            assert!(
                (got / want - 1.0).abs() < 1e-2,
                "variance {got} of a spread at {v}, want {want}"
            );
        }
    }
}
