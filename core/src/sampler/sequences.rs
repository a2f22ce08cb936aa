//! The samplers a file may name beside the default one: pbrt-v4's `halton`, `pmj02bn`,
//! `stratified`, `independent`, `paddedsobol` and `zsobol`, each with the randomization
//! pbrt-v4 gives it, built here from their published constructions.
//!
//! Every value stays a pure function of (pixel, sample index, dimension, seed, samples
//! per pixel), as the parent module promises. This module owns the sequences and their
//! scramblings; it must not know what the dimensions are used for, and none of it is on
//! the default sampler's path (the parent calls in here out of line).
//!
//! - `halton`: the Halton sequence over the whole image (Halton 1960), the pixel found by
//!   the first two dimensions (bases 2 and 3, scaled by 2⁷ and 3⁵) and a pixel's samples
//!   taken with the stride 2⁷·3⁵ from the index the Chinese remainder theorem gives;
//!   digits randomly permuted per dimension and digit, or nested (Owen) scrambled.
//! - `zsobol`: Ahmed & Wonka's (2020) screen-space blue noise: the pixel's Morton code
//!   above the sample index, base-4 digits permuted by a hash of the digits above them,
//!   and the Sobol' (0,2) point of that index scrambled alike in every pixel.
//! - `pmj02bn`: progressive multi-jittered (0,2) points (Christensen, Kensler & Kilpatrick
//!   2018). Helmer, Christensen & Kensler (2021) show pmj02 to be a (0,2) sequence under
//!   nested uniform scrambling, which is how they are drawn here, per pixel and dimension;
//!   the blue-noise ordering of pbrt-v4's tables (the "bn") is not reproduced.
//! - `stratified`: jittered (or centred) strata, xsamples × ysamples in 2D and their
//!   product in 1D, the strata visited in a random order per pixel and dimension.
//! - `paddedsobol`: the default sampler's padded Sobol' pairs with another randomization.

use glam::Vec2;

use super::{ONE_MINUS_EPSILON, PixelSampler, mix64, pascal, scramble_reversed, unit};
use crate::description::{Randomization, SamplerKind};

/// How many primes the Halton sampler draws its bases from (a dimension past them
/// starts again at base 2, with other permutations).
const PRIME_COUNT: usize = 1024;

/// The first [`PRIME_COUNT`] primes.
static PRIMES: [u32; PRIME_COUNT] = first_primes();

const fn first_primes() -> [u32; PRIME_COUNT] {
    let mut primes = [0u32; PRIME_COUNT];
    let (mut n, mut found) = (2u32, 0usize);
    while found < PRIME_COUNT {
        let mut is_prime = true;
        let mut k = 0;
        while k < found && primes[k] * primes[k] <= n {
            if n % primes[k] == 0 {
                is_prime = false;
                break;
            }
            k += 1;
        }
        if is_prime {
            primes[found] = n;
            found += 1;
        }
        n += 1;
    }
    primes
}

/// The Halton sampler's pixel scales: 2⁷ in x, 3⁵ in y (pbrt-v4 takes the smallest powers
/// at least the image's size, up to 128; a fixed pair keeps the samples independent of
/// the image's size, and a pixel's sequence has the same structure either way).
const HALTON_X: (u32, u64) = (7, 128);
const HALTON_Y: (u32, u64) = (5, 243);
const HALTON_STRIDE: u64 = HALTON_X.1 * HALTON_Y.1;
/// 3⁵'s inverse modulo 2⁷ and 2⁷'s modulo 3⁵ (the Chinese remainder theorem's factors).
const HALTON_INV_Y: u64 = inverse_mod(HALTON_Y.1 % HALTON_X.1, HALTON_X.1);
const HALTON_INV_X: u64 = inverse_mod(HALTON_X.1 % HALTON_Y.1, HALTON_Y.1);

/// All 24 orders of four digits (the zsobol sampler's digit permutations).
static PERM4: [[u8; 4]; 24] = perm4();

const fn perm4() -> [[u8; 4]; 24] {
    let mut out = [[0u8; 4]; 24];
    let mut n = 0;
    let mut a = 0;
    while a < 4 {
        let mut b = 0;
        while b < 4 {
            let mut c = 0;
            while c < 4 {
                if a != b && a != c && b != c {
                    out[n] = [a, b, c, 6 - a - b - c];
                    n += 1;
                }
                c += 1;
            }
            b += 1;
        }
        a += 1;
    }
    out
}

impl PixelSampler {
    /// `get_1d` of every kind but the default (`h`: the dimension's hash). Cold: the
    /// default's draws, inlined where the paths use them, stay as they were.
    #[cold]
    #[inline(never)]
    pub(super) fn other_1d(&self, h: u64) -> f32 {
        let dim = self.dim - 1;
        match self.kind {
            SamplerKind::Sobol => {
                unit(scramble_reversed(self.shuffled(h as u32), (h >> 32) as u32).reverse_bits())
            }
            SamplerKind::Independent => unit(mix64(h ^ self.index as u64) as u32),
            SamplerKind::PaddedSobol { randomization } => {
                let i = self.shuffled(h as u32);
                unit(randomize(i.reverse_bits(), (h >> 32) as u32, randomization))
            }
            SamplerKind::ZSobol { randomization } => {
                let (i, seed) = self.zsobol_index(dim);
                unit(randomize(
                    (i as u32).reverse_bits(),
                    seed as u32,
                    randomization,
                ))
            }
            SamplerKind::Halton { randomization } => {
                let base = PRIMES[(2 * dim as usize) % PRIME_COUNT];
                let seed = self.global_dim_seed(dim);
                radical_inverse(base, self.halton_index(), randomization, seed)
            }
            SamplerKind::Pmj02 => self.strata_1d(h, self.spp, true),
            SamplerKind::Stratified { jitter, x, y } => self.strata_1d(h, x * y, jitter),
        }
    }

    /// `get_2d` of every kind but the default.
    #[cold]
    #[inline(never)]
    pub(super) fn other_2d(&self, h: u64) -> Vec2 {
        let dim = self.dim - 1;
        let h2 = mix64(h);
        match self.kind {
            SamplerKind::Sobol | SamplerKind::PaddedSobol { .. } => {
                let r = match self.kind {
                    SamplerKind::PaddedSobol { randomization } => randomization,
                    _ => Randomization::FastOwen,
                };
                let i = self.shuffled(h as u32);
                Vec2::new(
                    unit(randomize(i.reverse_bits(), (h >> 32) as u32, r)),
                    unit(randomize(pascal(i).reverse_bits(), h2 as u32, r)),
                )
            }
            SamplerKind::Independent => {
                let r = mix64(h ^ self.index as u64);
                Vec2::new(unit(r as u32), unit((r >> 32) as u32))
            }
            SamplerKind::ZSobol { randomization } => {
                let (i, seed) = self.zsobol_index(dim);
                Vec2::new(
                    unit(randomize(
                        (i as u32).reverse_bits(),
                        seed as u32,
                        randomization,
                    )),
                    unit(randomize(
                        (pascal64(i) as u32).reverse_bits(),
                        (seed >> 32) as u32,
                        randomization,
                    )),
                )
            }
            SamplerKind::Halton { randomization } => {
                let g = self.halton_index();
                if dim == 0 {
                    // The film position: the digits that chose the pixel, taken off.
                    let r = Randomization::None;
                    let fx = radical_inverse_f64(2, g, r, 0) * HALTON_X.1 as f64;
                    let fy = radical_inverse_f64(3, g, r, 0) * HALTON_Y.1 as f64;
                    let (px, py) = (self.x as u64 % HALTON_X.1, self.y as u64 % HALTON_Y.1);
                    return Vec2::new(
                        ((fx - px as f64) as f32).clamp(0.0, ONE_MINUS_EPSILON),
                        ((fy - py as f64) as f32).clamp(0.0, ONE_MINUS_EPSILON),
                    );
                }
                let k = 2 * dim as usize;
                let seed = self.global_dim_seed(dim);
                Vec2::new(
                    radical_inverse(PRIMES[k % PRIME_COUNT], g, randomization, seed),
                    radical_inverse(PRIMES[(k + 1) % PRIME_COUNT], g, randomization, mix64(seed)),
                )
            }
            SamplerKind::Pmj02 => {
                // The pixel's samples in a random order, each the point of a fully
                // scrambled (0,2) sequence of this pixel and dimension.
                let (n, local, round) = split(self.index, self.spp);
                let hh = mix64(h ^ round.wrapping_mul(0xA24B_AED4_963E_E407));
                let i = permute(local, n, hh);
                let r = Randomization::Owen;
                Vec2::new(
                    unit(randomize(i.reverse_bits(), (hh >> 32) as u32, r)),
                    unit(randomize(pascal(i).reverse_bits(), mix64(hh) as u32, r)),
                )
            }
            SamplerKind::Stratified { jitter, x, y } => {
                let (n, local, round) = split(self.index, x * y);
                let hh = mix64(h ^ round.wrapping_mul(0xA24B_AED4_963E_E407));
                let s = permute(local, n, hh);
                let (j0, j1) = if jitter {
                    let r = mix64(hh ^ 0x9FB2_1C65_1E98_DF25 ^ local as u64);
                    (unit(r as u32), unit((r >> 32) as u32))
                } else {
                    (0.5, 0.5)
                };
                Vec2::new(
                    (((s % x) as f32 + j0) / x as f32).min(ONE_MINUS_EPSILON),
                    (((s / x) as f32 + j1) / y as f32).min(ONE_MINUS_EPSILON),
                )
            }
        }
    }

    /// One value from `n` strata visited in a random order (pbrt-v4's 1D draws of the
    /// stratified and pmj02bn samplers), jittered within the stratum or at its centre.
    fn strata_1d(&self, h: u64, n: u32, jitter: bool) -> f32 {
        let (n, local, round) = split(self.index, n);
        let hh = mix64(h ^ round.wrapping_mul(0xA24B_AED4_963E_E407));
        let s = permute(local, n, hh);
        let j = if jitter {
            unit(mix64(hh ^ 0x9FB2_1C65_1E98_DF25 ^ local as u64) as u32)
        } else {
            0.5
        };
        ((s as f32 + j) / n as f32).min(ONE_MINUS_EPSILON)
    }

    /// A hash of (seed, dimension) shared by every pixel: the sequences whose pixels
    /// are parts of one image-wide sequence (halton, zsobol) randomize it as one.
    fn global_dim_seed(&self, dim: u32) -> u64 {
        mix64(
            mix64(self.seed ^ 0x6A09_E667_F3BC_C909)
                ^ (dim as u64).wrapping_mul(0xD1B5_4A32_D192_ED03),
        )
    }

    /// The index into the image-wide Halton sequence of this pixel's sample: the one
    /// whose base-2 and base-3 digits put it in the pixel (x mod 2⁷, y mod 3⁵), plus the
    /// sample index times the stride.
    fn halton_index(&self) -> u64 {
        let px = reverse_digits(self.x as u64 % HALTON_X.1, 2, HALTON_X.0);
        let py = reverse_digits(self.y as u64 % HALTON_Y.1, 3, HALTON_Y.0);
        // g ≡ px (mod 2⁷), g ≡ py (mod 3⁵).
        let (mx, my) = (HALTON_X.1, HALTON_Y.1);
        let g = (px * my % HALTON_STRIDE * HALTON_INV_Y + py * mx % HALTON_STRIDE * HALTON_INV_X)
            % HALTON_STRIDE;
        g + self.index as u64 * HALTON_STRIDE
    }

    /// The zsobol sampler's Sobol' index of this sample in dimension `dim` (digits
    /// permuted), and the dimension's scrambling seed.
    fn zsobol_index(&self, dim: u32) -> (u64, u64) {
        let pow2 = self.spp.checked_next_power_of_two().unwrap_or(1 << 31);
        let (n, local, round) = split(self.index, pow2);
        let bits = n.trailing_zeros();
        let seed = mix64(self.global_dim_seed(dim) ^ round);
        let morton = morton(self.x & 0xFFFF, self.y & 0xFFFF);
        let v = (morton << bits) | local as u64;
        let total = 32 + bits;
        let mut out = 0u64;
        // Base-4 digits from the top, each permuted by a hash of the digits above it.
        let mut shift = total;
        while shift >= 2 {
            shift -= 2;
            let digit = (v >> shift) & 3;
            let above = v.checked_shr(shift + 2).unwrap_or(0);
            let p = mix64(above ^ seed ^ ((shift as u64) << 56)) % 24;
            out |= (PERM4[p as usize][digit as usize] as u64) << shift;
        }
        if shift == 1 {
            // An odd count of bits: the last is a base-2 digit, flipped or not.
            let flip = mix64((v >> 1) ^ seed ^ (1u64 << 63)) & 1;
            out |= (v & 1) ^ flip;
        }
        (out, mix64(seed))
    }
}

/// (strata, index within them, round): sample `index` of a set of `n` strata, the
/// rounds past the first each a fresh set.
fn split(index: u32, n: u32) -> (u32, u32, u64) {
    let n = n.max(1);
    (n, index % n, (index / n) as u64)
}

/// A random permutation of [0, n), element `i` (a bijection on the next power of two
/// walked until it lands below `n`; Kensler 2013's cycle walking).
pub(super) fn permute(i: u32, n: u32, seed: u64) -> u32 {
    if n <= 1 {
        return 0;
    }
    let bits = 32 - (n - 1).leading_zeros();
    let mask = if bits == 32 {
        u32::MAX
    } else {
        (1u32 << bits) - 1
    };
    let keys = [mix64(seed), mix64(seed ^ 0x9E37_79B9_7F4A_7C15)];
    let mut v = i;
    loop {
        // Each step a bijection of the low `bits` bits: XOR, multiplication by an odd
        // number, and XOR with itself shifted either way.
        for key in keys {
            v ^= key as u32 & mask;
            v = v.wrapping_mul((key >> 32) as u32 | 1) & mask;
            v ^= v >> (bits / 2 + 1);
            v ^= (v << (bits / 3 + 1)) & mask;
            v = v.wrapping_mul(0x2C1B_3C6D).wrapping_add((key >> 40) as u32) & mask;
            v ^= v >> (bits / 3 + 1);
        }
        if v < n {
            return v;
        }
    }
}

/// A 32-bit binary fraction randomized as `r` says.
pub(super) fn randomize(v: u32, seed: u32, r: Randomization) -> u32 {
    match r {
        Randomization::None => v,
        // In base 2 a permutation of a digit is a flip or not: one XOR for all digits.
        Randomization::PermuteDigits => v ^ seed,
        Randomization::FastOwen => scramble_reversed(v.reverse_bits(), seed).reverse_bits(),
        Randomization::Owen => owen(v, seed as u64),
    }
}

/// Nested uniform scrambling, bit by bit: each bit flipped by a hash of the bits above it.
fn owen(v: u32, seed: u64) -> u32 {
    let seed = mix64(seed ^ 0xB7E1_5162_8AED_2A6B);
    let mut out = v;
    for depth in 0..32u32 {
        // The bits above this one, with a leading 1 marking how many there are.
        let above = (v as u64 >> (32 - depth)) | (1u64 << depth);
        if mix64(above ^ seed) >> 63 != 0 {
            out ^= 1 << (31 - depth);
        }
    }
    out
}

/// The radical inverse of `a` in `base`, its digits permuted as `r` says (`seed`: the
/// dimension's), in [0, 1).
fn radical_inverse(base: u32, a: u64, r: Randomization, seed: u64) -> f32 {
    (radical_inverse_f64(base, a, r, seed) as f32).min(ONE_MINUS_EPSILON)
}

/// [`radical_inverse`] in double precision (and perhaps 1 after rounding).
fn radical_inverse_f64(base: u32, mut a: u64, r: Randomization, seed: u64) -> f64 {
    let b = base as u64;
    let inv = 1.0 / base as f64;
    let (mut value, mut weight) = (0.0f64, inv);
    let mut chain = seed;
    let mut k = 0u64;
    // Past the index's digits the permuted zeros still add, until below an f32's step.
    while a != 0 || (r != Randomization::None && weight > 1e-10) {
        let digit = (a % b) as u32;
        a /= b;
        let digit = match r {
            Randomization::None => digit,
            Randomization::PermuteDigits | Randomization::FastOwen => permute(
                digit,
                base,
                mix64(seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15)),
            ),
            Randomization::Owen => permute(digit, base, chain),
        };
        chain = mix64(chain ^ digit as u64 ^ (k << 40));
        value += digit as f64 * weight;
        weight *= inv;
        k += 1;
    }
    value
}

/// The `count` low base-`base` digits of `v` in reverse order.
fn reverse_digits(mut v: u64, base: u64, count: u32) -> u64 {
    let mut out = 0;
    for _ in 0..count {
        out = out * base + v % base;
        v /= base;
    }
    out
}

/// x with a·x ≡ 1 (mod m), for a and m coprime.
const fn inverse_mod(a: u64, m: u64) -> u64 {
    let mut x = 1;
    while a * x % m != 1 {
        x += 1;
    }
    x
}

/// Interleaves x's bits (even positions) with y's (odd).
fn morton(x: u32, y: u32) -> u64 {
    fn spread(v: u32) -> u64 {
        let mut v = v as u64;
        v = (v | (v << 16)) & 0x0000_FFFF_0000_FFFF;
        v = (v | (v << 8)) & 0x00FF_00FF_00FF_00FF;
        v = (v | (v << 4)) & 0x0F0F_0F0F_0F0F_0F0F;
        v = (v | (v << 2)) & 0x3333_3333_3333_3333;
        v = (v | (v << 1)) & 0x5555_5555_5555_5555;
        v
    }
    spread(x) | (spread(y) << 1)
}

/// [`pascal`] on 64 bits: the second Sobol' dimension of a 64-bit index (its low 32 bits
/// are the value's 32 bits, reversed).
fn pascal64(i: u64) -> u64 {
    let mut y = i;
    y ^= (y >> 1) & 0x5555_5555_5555_5555;
    y ^= (y >> 2) & 0x3333_3333_3333_3333;
    y ^= (y >> 4) & 0x0F0F_0F0F_0F0F_0F0F;
    y ^= (y >> 8) & 0x00FF_00FF_00FF_00FF;
    y ^= (y >> 16) & 0x0000_FFFF_0000_FFFF;
    y ^= (y >> 32) & 0x0000_0000_FFFF_FFFF;
    y
}

#[cfg(test)]
#[path = "sequences_tests.rs"]
mod tests;
