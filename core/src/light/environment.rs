//! An environment map: `LightSource "infinite"` with an image, as pbrt-v4's
//! `ImageInfiniteLight` reads it.
//!
//! The image is a square in pbrt-v4's equal-area octahedral parameterisation of the sphere
//! (Clarberg's mapping: every texel covers the same solid angle, 4π / texels), looked up
//! nearest-texel in light space. Directions are importance-sampled by a piecewise-constant
//! distribution over the texels in proportion to their mean channel; where light
//! sampling is combined with BSDF sampling by MIS, the *compensated* distribution
//! (each texel's value less the map's mean, clamped at 0; pbrt-v4's `allowIncompletePDF`)
//! leaves the dim parts to the BSDF samples that find them anyway, and samples where the
//! light stands out. A `portal` (a rectangle, the window the sky is seen through) is
//! [`super::portal`]'s.
//!
//! Owns the map's texels, its distributions and its transform. It must not trace rays or
//! read files: the scene builder hands it decoded texels.

use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use glam::{Mat3A, Vec2, Vec3A};

use super::distribution::Distribution2D;
use super::portal::PortalMap;
use crate::description::Rgb;
use crate::spectrum::Channels;

/// The point of the sphere at `p` in [0, 1]² of the equal-area octahedral square.
pub fn square_to_sphere(p: Vec2) -> Vec3A {
    let u = 2.0 * p.x - 1.0;
    let v = 2.0 * p.y - 1.0;
    let (up, vp) = (u.abs(), v.abs());
    // Signed distance from the diagonal |u| + |v| = 1 (positive: the upper hemisphere).
    let signed = 1.0 - (up + vp);
    let r = 1.0 - signed.abs();
    let phi = if r == 0.0 { 1.0 } else { (vp - up) / r + 1.0 } * FRAC_PI_4;
    let z = (1.0 - r * r).copysign(signed);
    let cos_phi = phi.cos().copysign(u);
    let sin_phi = phi.sin().copysign(v);
    let k = r * (2.0 - r * r).max(0.0).sqrt();
    Vec3A::new(cos_phi * k, sin_phi * k, z)
}

/// Inverse of [`square_to_sphere`] for a unit `d`.
pub fn sphere_to_square(d: Vec3A) -> Vec2 {
    let (x, y, z) = (d.x.abs(), d.y.abs(), d.z.abs());
    let r = (1.0 - z).max(0.0).sqrt();
    let a = x.max(y);
    let b = if a == 0.0 { 0.0 } else { x.min(y) / a };
    let mut phi = b.atan() / FRAC_PI_2;
    if x < y {
        phi = 1.0 - phi;
    }
    let mut v = phi * r;
    let mut u = r - v;
    if d.z < 0.0 {
        std::mem::swap(&mut u, &mut v);
        u = 1.0 - u;
        v = 1.0 - v;
    }
    let u = u.copysign(d.x);
    let v = v.copysign(d.y);
    Vec2::new((u + 1.0) * 0.5, (v + 1.0) * 0.5)
}

/// Bytes a built map holds per texel, at most: its RGB and its two distributions' values
/// and cumulative sums (memory estimates).
pub const BYTES_PER_TEXEL: u64 = 12 + 2 * 8 + 8;

/// An equal-area environment map, ready to sample.
pub struct EnvironmentMap {
    /// Edge of the square, in texels.
    res: u32,
    /// Linear RGB radiance, `scale` included, row-major from the image's top row.
    texels: Vec<Rgb>,
    distribution: Distribution2D,
    compensated: Distribution2D,
    render_from_light: Mat3A,
    light_from_render: Mat3A,
    portal: Option<PortalMap>,
    /// Mean luminance of the texels (power).
    mean_luminance: f32,
}

impl std::fmt::Debug for EnvironmentMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EnvironmentMap")
            .field("res", &self.res)
            .field("portal", &self.portal)
            .field("mean_luminance", &self.mean_luminance)
            .finish_non_exhaustive()
    }
}

/// Rec. 709 luminance of linear sRGB.
fn luminance(c: Rgb) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// The illuminance a `res × res` map of `texels` gives an upward-facing (+z in light
/// space) patch, as pbrt-v4 computes it to honour `"illuminance"`: texels of the upper
/// hemisphere, luminance × cos θ, times 2π over the texel count.
pub fn map_illuminance(texels: &[Rgb], res: u32) -> f64 {
    let n = res as usize;
    let mut sum = 0.0f64;
    for y in 0..n {
        let v = (y as f32 + 0.5) / n as f32;
        for x in 0..n {
            let w = square_to_sphere(Vec2::new((x as f32 + 0.5) / n as f32, v));
            if w.z > 0.0 {
                sum += luminance(texels[y * n + x]) as f64 * w.z as f64;
            }
        }
    }
    sum * 2.0 * std::f64::consts::PI / (n * n) as f64
}

impl EnvironmentMap {
    /// A map of `res × res` linear `texels` (negative values clamped to 0) times `scale`,
    /// oriented by `render_from_light` (its linear part; directions are renormalised),
    /// seen through the rectangle of `portal`'s corners (render space) if given.
    pub fn new(
        res: u32,
        texels: Vec<Rgb>,
        scale: f32,
        render_from_light: Mat3A,
        portal: Option<[Vec3A; 4]>,
    ) -> Result<Self, String> {
        let n = res as usize;
        if n == 0 || texels.len() != n * n {
            return Err(format!(
                "environment map: {} texels for a {res}×{res} square",
                texels.len()
            ));
        }
        if render_from_light.determinant() == 0.0 {
            return Err("environment map: its transform is singular".into());
        }
        let texels: Vec<Rgb> = texels.iter().map(|t| t.max(Rgb::ZERO) * scale).collect();
        // Sampling follows each texel's mean channel (the solid angle per texel is
        // constant, so no Jacobian).
        let mut func: Vec<f32> = texels.iter().map(|t| (t.x + t.y + t.z) / 3.0).collect();
        let distribution = Distribution2D::new(&func, n, n);
        let mean = func.iter().map(|&v| v as f64).sum::<f64>() / func.len() as f64;
        func.iter_mut()
            .for_each(|v| *v = (*v as f64 - mean).max(0.0) as f32);
        if func.iter().all(|&v| v == 0.0) {
            func.iter_mut().for_each(|v| *v = 1.0);
        }
        let compensated = Distribution2D::new(&func, n, n);
        let mean_luminance =
            (texels.iter().map(|&t| luminance(t) as f64).sum::<f64>() / texels.len() as f64) as f32;
        let mut map = Self {
            res,
            texels,
            distribution,
            compensated,
            render_from_light,
            light_from_render: render_from_light.inverse(),
            portal: None,
            mean_luminance,
        };
        if let Some(corners) = portal {
            map.portal = Some(PortalMap::new(corners, &map)?);
        }
        Ok(map)
    }

    /// The portal the map is seen through, if any.
    pub fn portal(&self) -> Option<&PortalMap> {
        self.portal.as_ref()
    }

    /// Edge of the square, in texels.
    pub fn res(&self) -> u32 {
        self.res
    }

    /// The direction in light space of render-space `d`, normalised.
    pub fn to_light(&self, d: Vec3A) -> Vec3A {
        (self.light_from_render * d).normalize_or_zero()
    }

    /// The map at `uv` interpolated bilinearly between texel centres, wrapping across
    /// the square's edges as the octahedron does (what a portal's image is resampled by).
    pub fn bilerp(&self, uv: Vec2) -> Rgb {
        let n = self.res as f32;
        let (x, y) = (uv.x * n - 0.5, uv.y * n - 0.5);
        let (x0, y0) = (x.floor(), y.floor());
        let (dx, dy) = (x - x0, y - y0);
        let (xi, yi) = (x0 as i64, y0 as i64);
        (self.texel_at(xi, yi) * (1.0 - dx) + self.texel_at(xi + 1, yi) * dx) * (1.0 - dy)
            + (self.texel_at(xi, yi + 1) * (1.0 - dx) + self.texel_at(xi + 1, yi + 1) * dx) * dy
    }

    /// Bytes it holds (memory estimates).
    pub fn bytes(&self) -> usize {
        self.texels.len() * 12
            + self.distribution.bytes()
            + self.compensated.bytes()
            + self.portal.as_ref().map_or(0, PortalMap::bytes)
    }

    /// The texel nearest `uv`, wrapping across the square's edges as the octahedron does.
    fn texel(&self, uv: Vec2) -> Rgb {
        let n = self.res as f32;
        self.texel_at((uv.x * n) as i64, (uv.y * n) as i64)
    }

    /// Texel `(x, y)`, which may lie beyond an edge by less than the square: the
    /// octahedral wrap (across an edge, mirrored along it).
    fn texel_at(&self, mut x: i64, mut y: i64) -> Rgb {
        let n = self.res as i64;
        if x < 0 {
            x = -x - 1;
            y = n - 1 - y;
        } else if x >= n {
            x = 2 * n - 1 - x;
            y = n - 1 - y;
        }
        if y < 0 {
            x = n - 1 - x;
            y = -y - 1;
        } else if y >= n {
            x = n - 1 - x;
            y = 2 * n - 1 - y;
        }
        let (x, y) = (x.clamp(0, n - 1) as usize, y.clamp(0, n - 1) as usize);
        self.texels[y * n as usize + x]
    }

    /// Radiance arriving from direction `d` (render space, unit) at `o`, in the lanes `ch`.
    #[inline]
    pub fn le(&self, o: Vec3A, d: Vec3A, ch: &Channels) -> Rgb {
        if let Some(portal) = &self.portal {
            return portal.le(o, d, ch);
        }
        let rgb = self.texel(sphere_to_square(self.to_light(d)));
        if rgb == Rgb::ZERO {
            return Rgb::ZERO;
        }
        ch.illuminant(rgb)
    }

    fn distribution(&self, compensated: bool) -> &Distribution2D {
        if compensated {
            &self.compensated
        } else {
            &self.distribution
        }
    }

    /// A direction (render space) sampled from `u`, its solid-angle density, and the
    /// radiance from it at `o`; `compensated` where MIS with BSDF samples completes it
    /// (a portal's sampling has no compensated form, as in pbrt-v4).
    pub fn sample(
        &self,
        o: Vec3A,
        u: Vec2,
        compensated: bool,
        ch: &Channels,
    ) -> Option<(Vec3A, f32, Rgb)> {
        if let Some(portal) = &self.portal {
            return portal.sample(o, u, ch);
        }
        let (uv, map_pdf) = self.distribution(compensated).sample(u);
        if map_pdf <= 0.0 {
            return None;
        }
        let wi = (self.render_from_light * square_to_sphere(uv)).normalize_or_zero();
        if wi == Vec3A::ZERO {
            return None;
        }
        Some((wi, map_pdf / (4.0 * PI), ch.illuminant(self.texel(uv))))
    }

    /// The solid-angle density [`EnvironmentMap::sample`] from `o` gives direction `d`.
    pub fn pdf(&self, o: Vec3A, d: Vec3A, compensated: bool) -> f32 {
        if let Some(portal) = &self.portal {
            return portal.pdf(o, d);
        }
        self.distribution(compensated)
            .pdf(sphere_to_square(self.to_light(d)))
            / (4.0 * PI)
    }

    /// Power through a disk of the scene's bounding radius (pbrt-v4's `Phi`, by luminance).
    pub fn power(&self, scene_radius: f32) -> f32 {
        4.0 * PI * PI * scene_radius * scene_radius * self.mean_luminance
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_equal_area_square_maps_to_the_sphere_and_back() {
        for i in 0..=40 {
            for j in 0..=40 {
                let p = Vec2::new(i as f32 / 40.0, j as f32 / 40.0);
                let d = square_to_sphere(p);
                assert!((d.length() - 1.0).abs() < 1e-5, "{p}: {d}");
                let q = sphere_to_square(d);
                let back = square_to_sphere(q);
                assert!((back - d).length() < 1e-4, "{p} → {d} → {q} → {back}");
            }
        }
        assert!((square_to_sphere(Vec2::splat(0.5)) - Vec3A::Z).length() < 1e-6);
        assert!(square_to_sphere(Vec2::ZERO).z < -0.999);
    }

    #[test]
    fn every_texel_covers_the_same_solid_angle() {
        // The fraction of uniform sphere directions that fall in each of 4 × 4 texels.
        let n = 4usize;
        let mut counts = vec![0u32; n * n];
        let m = 200;
        for i in 0..m {
            for j in 0..m {
                let u = Vec2::new((i as f32 + 0.5) / m as f32, (j as f32 + 0.5) / m as f32);
                let d = super::super::uniform_sphere(u);
                let q = sphere_to_square(d);
                let (x, y) = (
                    ((q.x * n as f32) as usize).min(n - 1),
                    ((q.y * n as f32) as usize).min(n - 1),
                );
                counts[y * n + x] += 1;
            }
        }
        let expect = (m * m) as f32 / (n * n) as f32;
        for c in counts {
            assert!((c as f32 / expect - 1.0).abs() < 0.03, "{c} vs {expect}");
        }
    }

    fn constant(res: u32, v: f32) -> EnvironmentMap {
        let texels = vec![Rgb::splat(v); (res * res) as usize];
        EnvironmentMap::new(res, texels, 1.0, Mat3A::IDENTITY, None).unwrap()
    }

    #[test]
    fn a_constant_map_sampled_estimates_its_constant() {
        let map = constant(8, 0.7);
        for compensated in [false, true] {
            let mut sum = 0.0f64;
            let m = 64;
            for i in 0..m * m {
                let u = Vec2::new(
                    ((i % m) as f32 + 0.5) / m as f32,
                    ((i / m) as f32 + 0.5) / m as f32,
                );
                let (wi, pdf, le) = map
                    .sample(Vec3A::ZERO, u, compensated, &Channels::Rgb)
                    .unwrap();
                assert!((pdf - map.pdf(Vec3A::ZERO, wi, compensated)).abs() < 1e-5);
                // ∫ L dω over the sphere = 4π L.
                sum += (le.x / pdf) as f64;
            }
            let est = sum / (m * m) as f64 / (4.0 * std::f64::consts::PI);
            assert!((est - 0.7).abs() < 1e-4, "{compensated}: {est}");
        }
    }

    #[test]
    fn one_bright_texel_is_found_with_far_less_variance_than_uniform_sampling() {
        let res = 16u32;
        let mut texels = vec![Rgb::splat(0.01); (res * res) as usize];
        texels[5 * res as usize + 9] = Rgb::splat(100.0);
        let map = EnvironmentMap::new(res, texels, 1.0, Mat3A::IDENTITY, None).unwrap();
        let truth = (0.01 * 255.0 + 100.0) / 256.0;
        let m = 128;
        let (mut s_map, mut s2_map, mut s_uni, mut s2_uni) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for i in 0..m * m {
            let u = Vec2::new(
                ((i % m) as f32 + 0.5) / m as f32,
                ((i / m) as f32 + 0.5) / m as f32,
            );
            let (_, pdf, le) = map.sample(Vec3A::ZERO, u, false, &Channels::Rgb).unwrap();
            let e = (le.x / pdf) as f64 / (4.0 * std::f64::consts::PI);
            s_map += e;
            s2_map += e * e;
            let d = super::super::uniform_sphere(u);
            let e = map.le(Vec3A::ZERO, d, &Channels::Rgb).x as f64;
            s_uni += e;
            s2_uni += e * e;
        }
        let n = (m * m) as f64;
        let var = |s: f64, s2: f64| s2 / n - (s / n) * (s / n);
        assert!(
            (s_map / n - truth).abs() < 1e-3 * truth,
            "{} vs {truth}",
            s_map / n
        );
        assert!(
            (s_uni / n - truth).abs() < 0.05 * truth,
            "{} vs {truth}",
            s_uni / n
        );
        let (vm, vu) = (var(s_map, s2_map), var(s_uni, s2_uni));
        assert!(vm < 1e-3 * vu, "variance {vm} by the map, {vu} uniform");
    }

    #[test]
    fn the_compensated_distribution_skips_texels_below_the_mean() {
        let res = 4u32;
        let mut texels = vec![Rgb::splat(1.0); 16];
        texels[0] = Rgb::splat(9.0);
        let map = EnvironmentMap::new(res, texels, 1.0, Mat3A::IDENTITY, None).unwrap();
        for i in 0..100 {
            let u = Vec2::new((i % 10) as f32 / 10.0 + 0.05, (i / 10) as f32 / 10.0 + 0.05);
            let (wi, _, le) = map.sample(Vec3A::ZERO, u, true, &Channels::Rgb).unwrap();
            assert_eq!(le.x, 9.0, "only the bright texel is sampled");
            assert!(map.pdf(Vec3A::ZERO, wi, true) > 0.0);
        }
        // A dim direction has density 0 for the compensated distribution, not the full one.
        let dim = square_to_sphere(Vec2::new(0.6, 0.6));
        assert_eq!(map.pdf(Vec3A::ZERO, dim, true), 0.0);
        assert!(map.pdf(Vec3A::ZERO, dim, false) > 0.0);
    }
}
