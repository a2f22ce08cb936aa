//! Sample generation: every sample value is a pure function of
//! (pixel, sample index, dimension, seed).
//!
//! That purity is what lets any split of an image into buckets, in any order, on any
//! number of threads or machines, give the same image bit for bit. This module owns the
//! default sequence (Owen-scrambled Sobol' (0,2) points padded per dimension pair) and,
//! in [`sequences`], the others a file may name; it must not know what the dimensions
//! are used for.

mod sequences;

use glam::Vec2;

use crate::description::SamplerKind;

/// 2^-32 as f32: maps a u32 to [0, 1).
const U32_TO_UNIT: f32 = 1.0 / 4_294_967_296.0;
/// Largest f32 below 1.
pub const ONE_MINUS_EPSILON: f32 = 1.0 - f32::EPSILON / 2.0;

/// A sampler positioned at one (pixel, sample index). Dimensions are consumed in order.
#[derive(Clone, Debug)]
pub struct PixelSampler {
    kind: SamplerKind,
    /// Hash of (pixel, seed): decorrelates pixels.
    pixel_hash: u64,
    /// The job's seed (the image-wide sequences randomize every pixel alike).
    seed: u64,
    /// The pixel (the image-wide sequences place a pixel's samples by it).
    x: u32,
    y: u32,
    /// Samples per pixel (the strata of the stratified ones).
    spp: u32,
    /// Sample index within the pixel.
    index: u32,
    /// `index` bit-reversed: where every Sobol' draw starts (see [`scramble_reversed`]).
    index_rev: u32,
    /// Next dimension to hand out.
    dim: u32,
}

impl PixelSampler {
    /// Positions the sampler at sample `index` of pixel (x, y) for a job of `spp` samples
    /// per pixel. The default's values do not depend on `spp`: any aligned power-of-two
    /// block of a pixel's samples is stratified, so an adaptive job may stop at a power
    /// of two or at three times one (a net of 2^k followed by a net of 2^(k−1)). The
    /// stratified, pmj02bn and zsobol samplers stratify the job's `spp` as a whole.
    pub fn new(kind: SamplerKind, spp: u32, seed: u64, x: u32, y: u32, index: u32) -> Self {
        let pixel_hash = mix64(mix64(seed ^ 0x9E37_79B9_7F4A_7C15) ^ ((x as u64) << 32 | y as u64));
        Self {
            kind,
            pixel_hash,
            seed,
            x,
            y,
            spp,
            index,
            index_rev: index.reverse_bits(),
            dim: 0,
        }
    }

    fn dim_hash(&mut self) -> u64 {
        let d = self.dim;
        self.dim += 1;
        mix64(self.pixel_hash ^ (d as u64).wrapping_mul(0xD1B5_4A32_D192_ED03))
    }

    /// Passes over `n` dimensions (each a `get_1d` or a `get_2d`) without computing them:
    /// the next value drawn is the one it would have been had they been drawn. For
    /// values a path does not need (light samples at a specular vertex, roulette before
    /// its depth), so that every later dimension stays where it was.
    #[inline]
    pub fn skip(&mut self, n: u32) {
        self.dim += n;
    }

    /// One uniform value in [0, 1).
    #[inline]
    pub fn get_1d(&mut self) -> f32 {
        let h = self.dim_hash();
        match self.kind {
            SamplerKind::Sobol => {
                // owen_scramble(sobol_dim0(i)) with the reversals that cancel left out.
                let i = self.shuffled(h as u32);
                unit(scramble_reversed(i, (h >> 32) as u32).reverse_bits())
            }
            _ => self.other_1d(h),
        }
    }

    /// Two uniform values in [0, 1)², stratified together (a (0,2) pair for Sobol').
    #[inline]
    pub fn get_2d(&mut self) -> Vec2 {
        let h = self.dim_hash();
        match self.kind {
            SamplerKind::Sobol => {
                // owen_scramble(sobol_dim0(i)) and owen_scramble(sobol_dim1(i)), with
                // the bit reversals that cancel left out (x86 has no instruction for
                // one: each is a dozen), the same values to the bit.
                let i = self.shuffled(h as u32);
                let h2 = mix64(h);
                Vec2::new(
                    unit(scramble_reversed(i, (h >> 32) as u32).reverse_bits()),
                    unit(scramble_reversed(pascal(i), h2 as u32).reverse_bits()),
                )
            }
            _ => self.other_2d(h),
        }
    }

    /// `shuffle(index, seed)`, from the index reversed once per sample.
    #[inline]
    fn shuffled(&self, seed: u32) -> u32 {
        scramble_reversed(self.index_rev, seed).reverse_bits()
    }
}

/// `kind` for a job of `spp` samples per pixel: a stratified sampler whose strata are not
/// `spp` (a count given over the file's) takes pbrt-v4's nearly square factorisation of it.
pub(crate) fn for_spp(kind: SamplerKind, spp: u32) -> SamplerKind {
    match kind {
        SamplerKind::Stratified { jitter, x, y } if x.checked_mul(y) != Some(spp) && spp > 0 => {
            let mut div = (spp as f64).sqrt() as u32;
            while !spp.is_multiple_of(div) {
                div -= 1;
            }
            let y = spp / div;
            SamplerKind::Stratified {
                jitter,
                x: spp / y,
                y,
            }
        }
        other => other,
    }
}

#[inline]
fn unit(v: u32) -> f32 {
    (v as f32 * U32_TO_UNIT).min(ONE_MINUS_EPSILON)
}

/// splitmix64's finaliser: a good 64-bit mixing bijection.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// First Sobol' dimension (van der Corput in base 2) as a 32-bit fraction.
#[cfg(test)]
fn sobol_dim0(i: u32) -> u32 {
    i.reverse_bits()
}

/// Second Sobol' dimension (primitive polynomial x + 1): direction numbers
/// v₀ = 2³¹, vⱼ = vⱼ₋₁ ⊕ (vⱼ₋₁ ≫ 1), i.e. the generator matrix is Pascal's triangle
/// mod 2: bit d of the result, counted from the top, is the XOR of the index's bits j
/// with j ⊇ d (Lucas: C(j, d) is odd iff d's bits lie within j's). That superset XOR
/// takes five shift-and-mask steps instead of a loop over the index's 32 bits (whose
/// data-dependent branches cost a third of a Sobol' render).
#[cfg(test)]
fn sobol_dim1(i: u32) -> u32 {
    pascal(i).reverse_bits()
}

/// [`sobol_dim1`] before its final bit reversal.
#[inline]
fn pascal(i: u32) -> u32 {
    let mut y = i;
    y ^= (y >> 1) & 0x5555_5555;
    y ^= (y >> 2) & 0x3333_3333;
    y ^= (y >> 4) & 0x0F0F_0F0F;
    y ^= (y >> 8) & 0x00FF_00FF;
    y ^= (y >> 16) & 0x0000_FFFF;
    y
}

/// Nested uniform (Owen) scrambling by a hash on the bit-reversed value
/// (Laine–Karras; constants after Vegdahl's fast variant): each output bit is flipped
/// by a function of the bits above it only, so stratification survives.
#[cfg(test)]
fn owen_scramble(v: u32, seed: u32) -> u32 {
    scramble_reversed(v.reverse_bits(), seed).reverse_bits()
}

/// [`owen_scramble`] between its two bit reversals: on the bit-reversed value, each bit
/// flipped by a hash of the bits below it.
#[inline]
fn scramble_reversed(mut v: u32, seed: u32) -> u32 {
    v ^= v.wrapping_mul(0x3d20_adea);
    v = v.wrapping_add(seed);
    v = v.wrapping_mul((seed >> 16) | 1);
    v ^= v.wrapping_mul(0x0552_6c56);
    v ^= v.wrapping_mul(0x53a2_2864);
    v
}

/// Shuffles sample indices per dimension pair (decorrelating the pairs) by nested
/// uniform scrambling of the index itself (after Burley 2020): each bit of the result
/// is the index's bit flipped by a hash of the bits above it. The first 2^k indices thus
/// map onto one aligned block of 2^k Sobol' indices, and such a block of a (0,2)-sequence
/// is a (0,k,2)-net: every power-of-two prefix of a pixel's samples is stratified,
/// whatever count the job declared.
#[cfg(test)]
fn shuffle(i: u32, seed: u32) -> u32 {
    owen_scramble(i, seed)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether `pts` (2^k of them) put one point in every elementary interval of area 2^-k.
    fn is_net(pts: &[Vec2]) -> bool {
        let k = pts.len().trailing_zeros() as usize;
        (0..=k).all(|j| {
            let (nx, ny) = (1usize << j, 1usize << (k - j));
            let mut cells = vec![0; pts.len()];
            for p in pts {
                cells[(p.y * ny as f32) as usize * nx + (p.x * nx as f32) as usize] += 1;
            }
            cells.iter().all(|&c| c == 1)
        })
    }

    /// The definition: XOR of the direction numbers of the index's set bits.
    fn sobol_dim1_by_direction_numbers(mut i: u32) -> u32 {
        let mut v = 1u32 << 31;
        let mut x = 0u32;
        while i != 0 {
            if i & 1 != 0 {
                x ^= v;
            }
            i >>= 1;
            v ^= v >> 1;
        }
        x
    }

    #[test]
    fn second_sobol_dimension_matches_its_direction_numbers() {
        let mut h = 0u64;
        for i in (0..1 << 16).chain((0..1 << 16).map(|k| {
            h = mix64(h ^ k);
            h as u32
        })) {
            assert_eq!(
                sobol_dim1(i),
                sobol_dim1_by_direction_numbers(i),
                "index {i:#x}"
            );
        }
        assert_eq!(
            sobol_dim1(u32::MAX),
            sobol_dim1_by_direction_numbers(u32::MAX)
        );
    }

    #[test]
    fn sobol_draws_are_their_definition_bit_for_bit() {
        // The definition: shuffle the index, take the dimension's Sobol' value, scramble.
        let mut h = 0u64;
        for k in 0..4096u64 {
            h = mix64(h ^ k);
            let (x, y, index) = ((h >> 40) as u32 & 1023, (h >> 20) as u32 & 1023, h as u32);
            let index = if k % 2 == 0 { index & 4095 } else { index };
            let mut p = PixelSampler::new(SamplerKind::Sobol, 4096, k, x, y, index);
            let mut hashes = p.clone();
            for d in 0..6 {
                let dh = hashes.dim_hash();
                let i = shuffle(index, dh as u32);
                let first = unit(owen_scramble(sobol_dim0(i), (dh >> 32) as u32));
                if d % 3 == 1 {
                    assert_eq!(p.get_1d(), first, "pixel ({x}, {y}) sample {index} dim {d}");
                } else {
                    let second = unit(owen_scramble(sobol_dim1(i), mix64(dh) as u32));
                    let want = Vec2::new(first, second);
                    assert_eq!(p.get_2d(), want, "pixel ({x}, {y}) sample {index} dim {d}");
                }
            }
        }
    }

    #[test]
    fn shuffle_is_a_bijection_of_each_aligned_block() {
        for seed in [0u32, 1, 0xdead_beef] {
            let mut seen = std::collections::BTreeSet::new();
            let block = shuffle(0, seed) >> 8;
            for i in 0..256 {
                let j = shuffle(i, seed);
                assert_eq!(j >> 8, block, "the prefix left its block");
                assert!(seen.insert(j));
            }
        }
    }

    #[test]
    fn aligned_power_of_two_blocks_are_stratified_whatever_the_declared_count() {
        for spp in [16, 64, 4096] {
            let pts: Vec<Vec2> = (0..64)
                .map(|i| {
                    let mut p = PixelSampler::new(SamplerKind::Sobol, spp, 3, 9, 2, i);
                    p.get_2d();
                    p.get_2d()
                })
                .collect();
            for n in [4, 16, 64] {
                assert!(is_net(&pts[..n]), "first {n} of a {spp}-spp job");
            }
            // The blocks an adaptive pass adds: 16..24 (to 24 spp), 32..48 (to 48).
            for (a, b) in [(16, 24), (32, 48), (48, 64)] {
                assert!(is_net(&pts[a..b]), "samples {a}..{b} of a {spp}-spp job");
            }
        }
    }

    #[test]
    fn sobol_pairs_are_stratified_in_every_elementary_interval() {
        // Owen-scrambled (0,2) points: 64 points put exactly one point in every
        // elementary interval of area 1/64 (1×64, 2×32, …, 64×1 grids).
        let mut s: Vec<Vec2> = (0..64)
            .map(|i| {
                let mut p = PixelSampler::new(SamplerKind::Sobol, 64, 7, 3, 4, i);
                p.get_1d();
                p.get_2d()
            })
            .collect();
        for k in 0..=6 {
            let (nx, ny) = (1usize << k, 1usize << (6 - k));
            let mut cells = vec![0; 64];
            for p in &s {
                let cx = (p.x * nx as f32) as usize;
                let cy = (p.y * ny as f32) as usize;
                cells[cy * nx + cx] += 1;
            }
            assert!(cells.iter().all(|&c| c == 1), "grid {nx}×{ny}: {cells:?}");
        }
        s.sort_by(|a, b| a.x.total_cmp(&b.x));
        assert!(s[0].x < 1.0 / 64.0);
    }

    #[test]
    fn skipping_dimensions_leaves_the_later_ones_as_drawn() {
        for kind in [SamplerKind::Sobol, SamplerKind::Independent] {
            let mut drawn = PixelSampler::new(kind, 16, 4, 7, 1, 5);
            let mut skipped = drawn.clone();
            drawn.get_1d();
            drawn.get_2d();
            skipped.skip(2);
            assert_eq!(drawn.get_2d(), skipped.get_2d());
            assert_eq!(drawn.get_1d(), skipped.get_1d());
        }
    }

    #[test]
    fn samples_are_pure_functions_of_pixel_index_and_seed() {
        let draw = |seed, x, y, i| {
            let mut p = PixelSampler::new(SamplerKind::Sobol, 16, seed, x, y, i);
            (p.get_2d(), p.get_1d(), p.get_2d())
        };
        assert_eq!(draw(1, 5, 6, 3), draw(1, 5, 6, 3));
        assert_ne!(draw(1, 5, 6, 3), draw(2, 5, 6, 3));
        assert_ne!(draw(1, 5, 6, 3), draw(1, 6, 5, 3));
    }

    #[test]
    fn independent_samples_have_uniform_mean() {
        let mut sum = 0.0f64;
        let n = 20_000;
        for i in 0..n {
            let mut p = PixelSampler::new(SamplerKind::Independent, 1, 0, i % 100, i / 100, 0);
            sum += p.get_1d() as f64;
        }
        assert!((sum / n as f64 - 0.5).abs() < 0.01);
    }
}
