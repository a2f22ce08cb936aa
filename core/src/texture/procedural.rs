//! pbrt-v4's procedural textures that need more than a lookup of other textures:
//! `bilerp`, 3D `checkerboard`, `dots`, and the noise textures `fbm`, `wrinkled`,
//! `windy`, `marble`.
//!
//! Owns their formulas (as pbrt-v4 defines them, for a lookup without footprint). It
//! must not map hits to coordinates ([`super::mapping`]) or know what reads a value.

use glam::{Vec2, Vec3};

use super::noise::{fbm, noise_2d, turbulence};
use crate::description::{NoiseKind, Rgb};

/// `bilerp` at `st` of the corner values at (0, 0), (0, 1), (1, 0), (1, 1). Not
/// clamped: outside the unit square it extrapolates, as pbrt-v4's does.
pub(super) fn bilerp(st: Vec2, [v00, v01, v10, v11]: &[Rgb; 4]) -> Rgb {
    let (s, t) = (st.x, st.y);
    (1.0 - s) * (1.0 - t) * *v00 + s * (1.0 - t) * *v10 + (1.0 - s) * t * *v01 + s * t * *v11
}

/// Whether floor(x) + floor(y) + floor(z) is even: where a 3D checkerboard is `tex1`.
pub(super) fn checker_3d_even(p: Vec3) -> bool {
    let f = p.floor();
    (f.x as i64 + f.y as i64 + f.z as i64).rem_euclid(2) == 0
}

/// Whether `st` lies in a polka dot: cells of side 1 centred on the integers, a dot
/// in those where noise is positive, of radius 0.35, its centre moved by noise.
pub(super) fn inside_dot(st: Vec2) -> bool {
    let (sc, tc) = ((st.x + 0.5).floor(), (st.y + 0.5).floor());
    if noise_2d(sc + 0.5, tc + 0.5) <= 0.0 {
        return false;
    }
    const RADIUS: f32 = 0.35;
    const MAX_SHIFT: f32 = 0.5 - RADIUS;
    let centre = Vec2::new(
        sc + MAX_SHIFT * noise_2d(sc + 1.5, tc + 2.8),
        tc + MAX_SHIFT * noise_2d(sc + 4.5, tc + 9.8),
    );
    (st - centre).length_squared() < RADIUS * RADIUS
}

/// A noise texture's value at `p` (texture space): equal channels but for marble.
pub(super) fn noise_value(kind: &NoiseKind, p: Vec3) -> Rgb {
    match *kind {
        NoiseKind::Fbm { octaves, omega } => Rgb::splat(fbm(p, omega, octaves)),
        NoiseKind::Wrinkled { octaves, omega } => Rgb::splat(turbulence(p, omega, octaves)),
        NoiseKind::Windy => {
            let strength = fbm(0.1 * p, 0.5, 3);
            let height = fbm(p, 0.5, 6);
            Rgb::splat(strength.abs() * height)
        }
        NoiseKind::Marble {
            octaves,
            omega,
            scale,
            variation,
        } => {
            let q = p * scale;
            let marble = q.y + variation * fbm(q, omega, octaves);
            marble_colour(0.5 + 0.5 * marble.sin())
        }
    }
}

/// pbrt-v4's marble colours, a chain of cubic Bézier segments over `t` in [0, 1],
/// times 1.5.
fn marble_colour(t: f32) -> Rgb {
    const GREY: Rgb = Rgb::new(0.58, 0.58, 0.6);
    const C: [Rgb; 9] = [
        GREY,
        GREY,
        GREY,
        Rgb::new(0.5, 0.5, 0.5),
        Rgb::new(0.6, 0.59, 0.58),
        GREY,
        GREY,
        Rgb::new(0.2, 0.2, 0.33),
        GREY,
    ];
    const SEGMENTS: usize = C.len() - 3;
    let x = t * SEGMENTS as f32;
    let first = (x.floor().max(0.0) as usize).min(SEGMENTS - 1);
    let u = x - first as f32;
    let w = 1.0 - u;
    let [a, b, c, d] = [C[first], C[first + 1], C[first + 2], C[first + 3]];
    1.5 * (w * w * w * a + 3.0 * w * w * u * b + 3.0 * w * u * u * c + u * u * u * d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilerp_is_each_corner_at_its_corner_and_the_mean_at_the_centre() {
        let v = [
            Rgb::splat(0.0),
            Rgb::splat(1.0),
            Rgb::splat(2.0),
            Rgb::splat(5.0),
        ];
        assert_eq!(bilerp(Vec2::new(0.0, 0.0), &v), v[0]);
        assert_eq!(bilerp(Vec2::new(0.0, 1.0), &v), v[1]);
        assert_eq!(bilerp(Vec2::new(1.0, 0.0), &v), v[2]);
        assert_eq!(bilerp(Vec2::new(1.0, 1.0), &v), v[3]);
        assert_eq!(bilerp(Vec2::splat(0.5), &v), Rgb::splat(2.0));
    }

    #[test]
    fn checker_3d_alternates_on_every_axis() {
        assert!(checker_3d_even(Vec3::new(0.5, 0.5, 0.5)));
        assert!(!checker_3d_even(Vec3::new(1.5, 0.5, 0.5)));
        assert!(!checker_3d_even(Vec3::new(0.5, -0.5, 0.5)));
        assert!(checker_3d_even(Vec3::new(0.5, -0.5, -0.5)));
    }

    #[test]
    fn dots_cover_some_cells_and_stay_within_their_cell() {
        // Over many cells, the dotted share is near half (noise > 0), each dot
        // π·0.35² of its cell: about 0.19 of the plane.
        let n = 200;
        let mut inside = 0;
        for i in 0..n {
            for j in 0..n {
                let st = Vec2::new(i as f32 * 0.173 + 0.05, j as f32 * 0.131 + 0.02);
                inside += inside_dot(st) as u32;
            }
        }
        let share = inside as f32 / (n * n) as f32;
        assert!((0.08..0.3).contains(&share), "{share}");
        // A cell's centre lies in its dot where noise says so: the centre moves by at
        // most 0.15 < 0.35.
        for c in 0..50 {
            let st = Vec2::new(c as f32, (c * 7 % 13) as f32);
            let dotted = noise_2d(st.x + 0.5, st.y + 0.5) > 0.0;
            assert_eq!(inside_dot(st), dotted, "{st}");
        }
    }

    #[test]
    fn marble_spline_ends_are_its_grey_and_follows_bezier_within_a_segment() {
        let grey = 1.5 * Rgb::new(0.58, 0.58, 0.6);
        assert!((marble_colour(0.0) - grey).length() < 1e-6);
        assert!((marble_colour(1.0) - grey).length() < 1e-6);
        // Middle of the first segment: Bézier of grey, grey, grey, 0.5 at 1/2 is
        // grey·7/8 + 0.5/8.
        let want = 1.5 * (Rgb::new(0.58, 0.58, 0.6) * 0.875 + Rgb::splat(0.5) * 0.125);
        assert!((marble_colour(1.0 / 12.0) - want).length() < 1e-5);
    }

    #[test]
    fn windy_is_the_product_of_two_fbms() {
        let p = Vec3::new(3.3, -1.7, 0.4);
        let v = noise_value(&NoiseKind::Windy, p).x;
        assert!((v - fbm(0.1 * p, 0.5, 3).abs() * fbm(p, 0.5, 6)).abs() < 1e-7);
    }
}
