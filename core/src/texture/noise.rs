//! Perlin's gradient noise ("Improved Noise", 2002) and the sums of octaves pbrt-v4's
//! noise textures are made of: fractional Brownian motion and turbulence.
//!
//! Owns the noise function: Perlin's public reference permutation, his twelve gradient
//! directions (as the four-bit hash picks them) and the quintic fade, so that a noise
//! texture matches pbrt-v4's pattern value for value. Lookups have no footprint (see
//! [`super::mapping`]), so every octave asked for is summed, as pbrt-v4 does for a
//! footprint of zero. It must not know about textures' parameters.

use glam::Vec3;

/// Ken Perlin's reference permutation of 0..=255.
const PERM: [u8; 256] = [
    151, 160, 137, 91, 90, 15, 131, 13, 201, 95, 96, 53, 194, 233, 7, 225, 140, 36, 103, 30, 69,
    142, 8, 99, 37, 240, 21, 10, 23, 190, 6, 148, 247, 120, 234, 75, 0, 26, 197, 62, 94, 252, 219,
    203, 117, 35, 11, 32, 57, 177, 33, 88, 237, 149, 56, 87, 174, 20, 125, 136, 171, 168, 68, 175,
    74, 165, 71, 134, 139, 48, 27, 166, 77, 146, 158, 231, 83, 111, 229, 122, 60, 211, 133, 230,
    220, 105, 92, 41, 55, 46, 245, 40, 244, 102, 143, 54, 65, 25, 63, 161, 1, 216, 80, 73, 209, 76,
    132, 187, 208, 89, 18, 169, 200, 196, 135, 130, 116, 188, 159, 86, 164, 100, 109, 198, 173,
    186, 3, 64, 52, 217, 226, 250, 124, 123, 5, 202, 38, 147, 118, 126, 255, 82, 85, 212, 207, 206,
    59, 227, 47, 16, 58, 17, 182, 189, 28, 42, 223, 183, 170, 213, 119, 248, 152, 2, 44, 154, 163,
    70, 221, 153, 101, 155, 167, 43, 172, 9, 129, 22, 39, 253, 19, 98, 108, 110, 79, 113, 224, 232,
    178, 185, 112, 104, 218, 246, 97, 228, 251, 34, 242, 193, 238, 210, 144, 12, 191, 179, 162,
    241, 81, 51, 145, 235, 249, 14, 239, 107, 49, 192, 214, 31, 181, 199, 106, 157, 184, 84, 204,
    176, 115, 121, 50, 45, 127, 4, 150, 254, 138, 236, 205, 93, 222, 114, 67, 29, 24, 72, 243, 141,
    128, 195, 78, 66, 215, 61, 156, 180,
];

#[inline]
fn perm(i: i32) -> i32 {
    i32::from(PERM[(i & 255) as usize])
}

/// The gradient of lattice point `(x, y, z)` dotted with the offset `d` from it.
#[inline]
fn gradient(x: i32, y: i32, z: i32, d: Vec3) -> f32 {
    let h = perm(perm(perm(x) + y) + z) & 15;
    // Twelve edge directions of a cube (four repeated), by the low four bits.
    let a = if h < 8 || h == 12 || h == 13 {
        d.x
    } else {
        d.y
    };
    let b = if h < 4 || h == 12 || h == 13 {
        d.y
    } else {
        d.z
    };
    let a = if h & 1 != 0 { -a } else { a };
    let b = if h & 2 != 0 { -b } else { b };
    a + b
}

/// Perlin's fade curve 6t⁵ − 15t⁴ + 10t³.
#[inline]
fn fade(t: f32) -> f32 {
    t * t * t * (t * (6.0 * t - 15.0) + 10.0)
}

#[inline]
fn lerp(t: f32, a: f32, b: f32) -> f32 {
    (1.0 - t) * a + t * b
}

/// Gradient noise at `p`: 0 on the integer lattice, within about [−1, 1].
pub fn noise(p: Vec3) -> f32 {
    // Large coordinates are folded first so that the cell index fits an i32 (pbrt-v4
    // folds by 2^30 as well, which keeps the pattern's period of 256).
    let fold = |v: f32| v % (1u32 << 30) as f32;
    let q = Vec3::new(fold(p.x), fold(p.y), fold(p.z));
    let cell = q.floor();
    let d = q - cell;
    let (ix, iy, iz) = (
        (cell.x as i32) & 255,
        (cell.y as i32) & 255,
        (cell.z as i32) & 255,
    );
    let g = |ox: i32, oy: i32, oz: i32| {
        gradient(
            ix + ox,
            iy + oy,
            iz + oz,
            d - Vec3::new(ox as f32, oy as f32, oz as f32),
        )
    };
    let (wx, wy, wz) = (fade(d.x), fade(d.y), fade(d.z));
    let x00 = lerp(wx, g(0, 0, 0), g(1, 0, 0));
    let x10 = lerp(wx, g(0, 1, 0), g(1, 1, 0));
    let x01 = lerp(wx, g(0, 0, 1), g(1, 0, 1));
    let x11 = lerp(wx, g(0, 1, 1), g(1, 1, 1));
    lerp(wz, lerp(wy, x00, x10), lerp(wy, x01, x11))
}

/// 2D noise as pbrt-v4 takes it: the plane z = 0.5.
pub fn noise_2d(x: f32, y: f32) -> f32 {
    noise(Vec3::new(x, y, 0.5))
}

/// Frequency ratio of successive octaves (pbrt-v4's, slightly under 2 so that lattices
/// of octaves do not line up).
const LACUNARITY: f32 = 1.99;

/// Fractional Brownian motion: `octaves` octaves of noise, the i-th at frequency
/// 1.99^i and amplitude `omega`^i.
pub fn fbm(p: Vec3, omega: f32, octaves: u32) -> f32 {
    let (mut sum, mut lambda, mut o) = (0.0, 1.0, 1.0);
    for _ in 0..octaves {
        sum += o * noise(lambda * p);
        lambda *= LACUNARITY;
        o *= omega;
    }
    sum
}

/// Turbulence: as [`fbm`] of |noise|, plus what pbrt-v4 adds for the octave after
/// the last (0.2 of its amplitude: its average where it is filtered away).
pub fn turbulence(p: Vec3, omega: f32, octaves: u32) -> f32 {
    let (mut sum, mut lambda, mut o) = (0.0, 1.0, 1.0);
    for _ in 0..octaves {
        sum += o * noise(lambda * p).abs();
        lambda *= LACUNARITY;
        o *= omega;
    }
    sum + o * 0.2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_is_a_permutation() {
        let mut seen = [false; 256];
        for &v in &PERM {
            assert!(!seen[v as usize]);
            seen[v as usize] = true;
        }
    }

    #[test]
    fn noise_vanishes_on_the_lattice_and_is_continuous_across_it() {
        for p in [
            Vec3::ZERO,
            Vec3::new(3.0, -7.0, 12.0),
            Vec3::new(255.0, 256.0, 1.0),
        ] {
            assert_eq!(noise(p), 0.0);
            let e = Vec3::splat(1e-4);
            assert!((noise(p + e) - noise(p - e)).abs() < 1e-3);
        }
        // Period 256 on every axis.
        let p = Vec3::new(0.3, 0.6, 0.9);
        assert!((noise(p) - noise(p + Vec3::new(256.0, -512.0, 256.0))).abs() < 1e-4);
    }

    #[test]
    fn noise_at_a_cell_centre_is_the_gradient_sum_derived_by_hand() {
        // At (0.5, 0.5, 0.5) every fade weight is 1/2: the mean of the eight corner
        // terms. Corner (0,0,0): h = P[P[P[0]]] & 15 = P[P[151]] & 15 = P[17] & 15 =
        // 36 & 15 = 4, whose gradient is +x + z: 0.5 + 0.5.
        assert_eq!((perm(0), perm(151), perm(17)), (151, 17, 36));
        let d = Vec3::splat(0.5);
        assert_eq!(gradient(0, 0, 0, d), 1.0);
        let mean: f32 = (0..8)
            .map(|c| {
                let o = Vec3::new((c & 1) as f32, ((c >> 1) & 1) as f32, (c >> 2) as f32);
                gradient(c & 1, (c >> 1) & 1, c >> 2, d - o)
            })
            .sum::<f32>()
            / 8.0;
        assert!((noise(d) - mean).abs() < 1e-6);
    }

    #[test]
    fn octave_sums_follow_their_definitions() {
        let p = Vec3::new(0.37, 1.21, -0.58);
        let one = fbm(p, 0.5, 1);
        assert_eq!(one, noise(p));
        let two = fbm(p, 0.5, 2);
        assert!((two - (noise(p) + 0.5 * noise(1.99 * p))).abs() < 1e-6);
        let t = turbulence(p, 0.5, 2);
        let want = noise(p).abs() + 0.5 * noise(1.99 * p).abs() + 0.25 * 0.2;
        assert!((t - want).abs() < 1e-6);
    }
}
