//! Each sampler's promise: its stratification, its convergence on a smooth integral,
//! and purity.

use super::*;

const RANDOMIZATIONS: [Randomization; 4] = [
    Randomization::None,
    Randomization::PermuteDigits,
    Randomization::FastOwen,
    Randomization::Owen,
];

/// Dimension `dim`'s 2D value (the dimensions before drawn as 2D) of sample `i`.
fn point(kind: SamplerKind, spp: u32, seed: u64, (x, y): (u32, u32), i: u32, dim: u32) -> Vec2 {
    let mut p = PixelSampler::new(kind, spp, seed, x, y, i);
    p.skip(dim);
    p.get_2d()
}

fn value(kind: SamplerKind, spp: u32, (x, y): (u32, u32), i: u32, dim: u32) -> f32 {
    let mut p = PixelSampler::new(kind, spp, 5, x, y, i);
    p.skip(dim);
    p.get_1d()
}

/// Whether `pts` put exactly `pts.len() / (nx·ny)` points in every cell of an nx × ny grid.
fn even_in_grid(pts: &[Vec2], nx: usize, ny: usize) -> bool {
    let mut cells = vec![0usize; nx * ny];
    for p in pts {
        assert!(
            (0.0..1.0).contains(&p.x) && (0.0..1.0).contains(&p.y),
            "{p}"
        );
        cells[(p.y * ny as f32) as usize * nx + (p.x * nx as f32) as usize] += 1;
    }
    cells.iter().all(|&c| c * nx * ny == pts.len())
}

/// Whether 2^k points fill every elementary interval of area 2^-k once.
fn is_net(pts: &[Vec2]) -> bool {
    let k = pts.len().trailing_zeros() as usize;
    (0..=k).all(|j| even_in_grid(pts, 1 << j, 1 << (k - j)))
}

fn one_per_interval(vals: &[f32]) -> bool {
    let pts: Vec<Vec2> = vals.iter().map(|&v| Vec2::new(v, 0.0)).collect();
    even_in_grid(&pts, vals.len(), 1)
}

#[test]
fn stratified_puts_one_sample_in_every_stratum() {
    for jitter in [true, false] {
        let kind = SamplerKind::Stratified { jitter, x: 4, y: 3 };
        for pixel in [(0, 0), (7, 3)] {
            for dim in [0, 1, 4] {
                let pts: Vec<Vec2> = (0..12).map(|i| point(kind, 12, 1, pixel, i, dim)).collect();
                assert!(even_in_grid(&pts, 4, 3), "{kind:?} dim {dim}: {pts:?}");
                if !jitter {
                    assert!(pts.iter().all(|p| ((p.x * 4.0).fract() - 0.5).abs() < 1e-6));
                }
                let vals: Vec<f32> = (0..12).map(|i| value(kind, 12, pixel, i, dim)).collect();
                assert!(one_per_interval(&vals), "{kind:?} 1D dim {dim}: {vals:?}");
            }
            // A second round of the strata is stratified again, in another order.
            let first: Vec<Vec2> = (0..12).map(|i| point(kind, 12, 1, pixel, i, 2)).collect();
            let second: Vec<Vec2> = (12..24).map(|i| point(kind, 12, 1, pixel, i, 2)).collect();
            assert!(even_in_grid(&second, 4, 3));
            assert_ne!(first, second);
        }
    }
}

#[test]
fn stratified_takes_a_square_factorisation_of_a_count_given_over_the_files() {
    let kind = SamplerKind::Stratified {
        jitter: true,
        x: 4,
        y: 4,
    };
    assert_eq!(crate::sampler::for_spp(kind, 16), kind);
    let Some(SamplerKind::Stratified { x, y, .. }) = Some(crate::sampler::for_spp(kind, 24)) else {
        unreachable!()
    };
    // pbrt-v4's: the divisor at most √24 is 4, y = 24 / 4, x = 24 / y.
    assert_eq!((x, y), (4, 6));
}

#[test]
fn pmj02_pixels_are_0_2_nets_and_their_1d_values_strata() {
    for spp in [16, 64, 256] {
        for dim in [0, 1, 5] {
            let pts: Vec<Vec2> = (0..spp)
                .map(|i| point(SamplerKind::Pmj02, spp, 2, (3, 9), i, dim))
                .collect();
            assert!(is_net(&pts), "pmj02 {spp} spp dim {dim}");
            let vals: Vec<f32> = (0..spp)
                .map(|i| value(SamplerKind::Pmj02, spp, (3, 9), i, dim))
                .collect();
            assert!(one_per_interval(&vals), "pmj02 1D {spp} spp dim {dim}");
        }
    }
}

#[test]
fn padded_sobol_pixels_are_0_2_nets_under_every_randomization() {
    for randomization in RANDOMIZATIONS {
        let kind = SamplerKind::PaddedSobol { randomization };
        for dim in [0, 3] {
            let pts: Vec<Vec2> = (0..64)
                .map(|i| point(kind, 64, 4, (5, 1), i, dim))
                .collect();
            for n in [4, 16, 64] {
                assert!(is_net(&pts[..n]), "{kind:?} first {n} dim {dim}");
            }
        }
    }
}

#[test]
fn zsobol_pixels_and_aligned_pixel_blocks_are_0_2_nets() {
    for randomization in RANDOMIZATIONS {
        let kind = SamplerKind::ZSobol { randomization };
        for dim in [0, 1, 6] {
            // One pixel's 64 samples, and a 2 × 2 block's 4 × 16 together (the blue noise:
            // neighbours' samples fill each other's gaps).
            let pixel: Vec<Vec2> = (0..64)
                .map(|i| point(kind, 64, 7, (6, 2), i, dim))
                .collect();
            assert!(is_net(&pixel), "{kind:?} pixel dim {dim}");
            let block: Vec<Vec2> = [(4, 2), (5, 2), (4, 3), (5, 3)]
                .into_iter()
                .flat_map(|px| (0..16).map(move |i| point(kind, 16, 7, px, i, dim)))
                .collect();
            assert!(is_net(&block), "{kind:?} 2 × 2 block dim {dim}");
            // An odd power of two: the last digit is base 2.
            let odd: Vec<Vec2> = (0..32)
                .map(|i| point(kind, 32, 7, (6, 2), i, dim))
                .collect();
            assert!(is_net(&odd), "{kind:?} 32 spp dim {dim}");
            let vals: Vec<f32> = (0..64).map(|i| value(kind, 64, (6, 2), i, dim)).collect();
            assert!(one_per_interval(&vals), "{kind:?} 1D dim {dim}");
        }
    }
}

#[test]
fn halton_finds_the_pixel_and_stratifies_each_base() {
    for randomization in [
        Randomization::None,
        Randomization::PermuteDigits,
        Randomization::Owen,
    ] {
        let kind = SamplerKind::Halton { randomization };
        for pixel in [(0, 0), (37, 11), (200, 300)] {
            // Film positions: every sample's base-2 and base-3 digits are the pixel's, so
            // the position within it is what is left; 2^k of them split x in 2^k, 3^k y.
            let film: Vec<Vec2> = (0..81).map(|i| point(kind, 81, 3, pixel, i, 0)).collect();
            let xs: Vec<f32> = film[..64].iter().map(|p| p.x).collect();
            let ys: Vec<f32> = film[..81].iter().map(|p| p.y).collect();
            assert!(one_per_interval(&xs), "{kind:?} {pixel:?} x {xs:?}");
            assert!(one_per_interval(&ys), "{kind:?} {pixel:?} y");
            // The next pair of dimensions has bases 5 and 7: 35 consecutive samples,
            // one in each cell of a 5 × 7 grid (and 25 split the first in 25).
            let pts: Vec<Vec2> = (0..35).map(|i| point(kind, 35, 3, pixel, i, 1)).collect();
            assert!(even_in_grid(&pts, 5, 7), "{kind:?} {pixel:?} bases 5, 7");
            let fives: Vec<f32> = (10..35)
                .map(|i| point(kind, 35, 3, pixel, i, 1).x)
                .collect();
            assert!(one_per_interval(&fives), "{kind:?} base 5 from 10");
        }
    }
}

#[test]
fn halton_without_randomization_is_the_radical_inverse() {
    // Sample 0 of pixel (0, 0) is Halton's point 0; its dimension 1's bases are 5 and 7.
    let kind = SamplerKind::Halton {
        randomization: Randomization::None,
    };
    let g = PixelSampler::new(kind, 1, 0, 0, 0, 1).halton_index();
    assert_eq!(g, HALTON_STRIDE);
    let p = point(kind, 1, 0, (0, 0), 1, 1);
    let want = |b: u64| {
        let (mut v, mut w, mut a) = (0.0, 1.0 / b as f64, g);
        while a != 0 {
            v += (a % b) as f64 * w;
            w /= b as f64;
            a /= b;
        }
        v as f32
    };
    assert_eq!(p, Vec2::new(want(5), want(7)));
    assert_eq!(&PRIMES[..6], &[2, 3, 5, 7, 11, 13]);
    assert_eq!(PRIMES[PRIME_COUNT - 1], 8161);
}

#[test]
fn permutations_are_bijections() {
    for n in [1, 2, 3, 5, 12, 64, 100, 243] {
        for seed in [0u64, 1, 0xDEAD_BEEF_0123_4567] {
            let mut seen = vec![false; n as usize];
            for i in 0..n {
                let j = permute(i, n, seed) as usize;
                assert!(!seen[j], "n {n} seed {seed}: {j} twice");
                seen[j] = true;
            }
        }
    }
    assert_eq!(
        PERM4
            .iter()
            .collect::<std::collections::BTreeSet<_>>()
            .len(),
        24
    );
}

/// Root-mean-square error over 64 pixels of the estimate of ∫∫ f with `n` samples.
fn rmse(kind: SamplerKind, n: u32, dim: u32) -> f64 {
    // Smooth, not separable: exact ∫₀¹∫₀¹ e^(uv) du dv = Σ 1/(k·k!) over k ≥ 1.
    let exact: f64 = (1..20)
        .map(|k| 1.0 / (k as f64 * (1..=k).map(|j| j as f64).product::<f64>()))
        .sum();
    let kind = crate::sampler::for_spp(kind, n);
    let mut sq = 0.0;
    for pixel in 0..64u32 {
        let mut sum = 0.0;
        for i in 0..n {
            let p = point(kind, n, 11, (pixel % 8, pixel / 8), i, dim);
            sum += (p.x as f64 * p.y as f64).exp();
        }
        sq += (sum / n as f64 - exact).powi(2);
    }
    (sq / 64.0).sqrt()
}

/// The log-log slope of the error from 16 to 1024 samples.
fn convergence(kind: SamplerKind, dim: u32) -> f64 {
    let (a, b) = (rmse(kind, 16, dim), rmse(kind, 1024, dim));
    (b / a).ln() / (64f64).ln()
}

#[test]
fn estimates_converge_at_each_samplers_rate() {
    // Monte Carlo: error ∝ n^-1/2. Jittered strata in 2D: n^-1 for a smooth integrand;
    // scrambled (0,2) nets: n^-3/2; Halton (permuted digits): about n^-1.
    let independent = convergence(SamplerKind::Independent, 2);
    assert!(
        (-0.65..-0.35).contains(&independent),
        "independent {independent}"
    );
    let cases = [
        (
            SamplerKind::Stratified {
                jitter: true,
                x: 4,
                y: 4,
            },
            -1.2,
            -0.85,
        ),
        (SamplerKind::Pmj02, -1.8, -1.25),
        (
            SamplerKind::ZSobol {
                randomization: Randomization::FastOwen,
            },
            -1.8,
            -1.25,
        ),
        (
            SamplerKind::ZSobol {
                randomization: Randomization::Owen,
            },
            -1.8,
            -1.25,
        ),
        (
            SamplerKind::PaddedSobol {
                randomization: Randomization::Owen,
            },
            -1.8,
            -1.25,
        ),
        (
            SamplerKind::PaddedSobol {
                randomization: Randomization::PermuteDigits,
            },
            -1.3,
            -0.8,
        ),
        (SamplerKind::Sobol, -1.8, -1.25),
        (
            SamplerKind::Halton {
                randomization: Randomization::PermuteDigits,
            },
            -1.3,
            -0.75,
        ),
        (
            SamplerKind::Halton {
                randomization: Randomization::Owen,
            },
            -1.5,
            -0.75,
        ),
    ];
    for (kind, lo, hi) in cases {
        let slope = convergence(kind, 2);
        eprintln!("{kind:?}: error ∝ n^{slope:.2}");
        assert!((lo..hi).contains(&slope), "{kind:?}: slope {slope}");
    }
}

#[test]
fn every_sampler_is_pure_and_skips_as_it_draws() {
    let kinds = [
        SamplerKind::Independent,
        SamplerKind::Pmj02,
        SamplerKind::Stratified {
            jitter: true,
            x: 2,
            y: 8,
        },
        SamplerKind::Halton {
            randomization: Randomization::PermuteDigits,
        },
        SamplerKind::ZSobol {
            randomization: Randomization::FastOwen,
        },
        SamplerKind::PaddedSobol {
            randomization: Randomization::Owen,
        },
    ];
    for kind in kinds {
        let draw = |seed, x, y, i| {
            let mut p = PixelSampler::new(kind, 16, seed, x, y, i);
            (p.get_2d(), p.get_1d(), p.get_2d())
        };
        assert_eq!(draw(1, 5, 6, 3), draw(1, 5, 6, 3), "{kind:?}");
        assert_ne!(draw(1, 5, 6, 3), draw(2, 5, 6, 3), "{kind:?} seed");
        assert_ne!(draw(1, 5, 6, 3), draw(1, 6, 5, 3), "{kind:?} pixel");
        let mut drawn = PixelSampler::new(kind, 16, 4, 7, 1, 5);
        let mut skipped = drawn.clone();
        drawn.get_1d();
        drawn.get_2d();
        skipped.skip(2);
        assert_eq!(drawn.get_2d(), skipped.get_2d(), "{kind:?}");
        assert_eq!(drawn.get_1d(), skipped.get_1d(), "{kind:?}");
    }
}
