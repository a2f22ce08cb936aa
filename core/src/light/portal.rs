//! An environment map seen through a portal (`"point3 portal"`), as pbrt-v4's
//! `PortalImageInfiniteLight`: the rectangle the sky is seen through (a window).
//!
//! The map is resampled once (bilinearly, across the octahedron's edges) into a
//! *rectified* image over the portal's frame: direction (x, y, z) in the frame (z towards
//! the sky) is image point (atan(x/z), atan(y/z)) / π + ½, so that the directions from
//! any point through the window form a rectangle of the image. Radiance counts only for
//! rays that pass through the portal; light samples are drawn within that rectangle in
//! proportion to the rectified image times its solid angle per unit of image
//! ([`super::distribution::Windowed2D`]), so a small window wastes no samples on the
//! walls around it.
//!
//! Owns the portal's frame, its image and its sampling. It must not trace rays.

use std::f32::consts::{FRAC_PI_2, PI};

use glam::{Vec2, Vec3A};

use super::distribution::{Window, Windowed2D};
use super::environment::{EnvironmentMap, sphere_to_square};
use crate::description::Rgb;
use crate::spectrum::Channels;

/// Bytes a portal's image and table hold per texel of its map (memory estimates).
pub const BYTES_PER_TEXEL: u64 = 12 + 4 + 8;

/// The portal and the map as seen through it.
pub struct PortalMap {
    /// Corners 0 and 2 (render space): the window from a point is theirs.
    corners: [Vec3A; 2],
    /// Unit axes: x along corner 0 → 3, y along 0 → 1, z = x × y (towards the sky).
    x: Vec3A,
    y: Vec3A,
    z: Vec3A,
    res: u32,
    /// The rectified image, `scale` included, row-major.
    texels: Vec<Rgb>,
    distribution: Windowed2D,
}

impl PortalMap {
    /// The portal of `corners` (render space, pbrt-v4's order) over `map`; refuses four
    /// points that are not a rectangle (opposite edges parallel and sides perpendicular
    /// to 0.001) of non-zero area.
    pub fn new(corners: [Vec3A; 4], map: &EnvironmentMap) -> Result<Self, String> {
        let unit = |a: Vec3A, b: Vec3A| (b - a).try_normalize();
        let (Some(p01), Some(p12), Some(p32), Some(p03)) = (
            unit(corners[0], corners[1]),
            unit(corners[1], corners[2]),
            unit(corners[3], corners[2]),
            unit(corners[0], corners[3]),
        ) else {
            return Err("portal: two corners coincide".into());
        };
        let parallel = (p01.dot(p32) - 1.0).abs() <= 1e-3 && (p12.dot(p03) - 1.0).abs() <= 1e-3;
        let square = [(p01, p12), (p12, p32), (p32, p03), (p03, p01)]
            .iter()
            .all(|(a, b)| a.dot(*b).abs() <= 1e-3);
        if !(parallel && square) {
            return Err("portal: the four points are not a planar rectangle".into());
        }
        let x = p03;
        let z = x.cross(p01).normalize();
        let y = z.cross(x);
        let res = map.res();
        let n = res as usize;
        let mut portal = Self {
            corners: [corners[0], corners[2]],
            x,
            y,
            z,
            res,
            texels: Vec::with_capacity(n * n),
            distribution: Windowed2D::new(&[0.0], 1, 1),
        };
        let mut func = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                let uv = Vec2::new((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                let (w, dw_duv) = portal.render_from_image(uv);
                let texel = map.bilerp(sphere_to_square(map.to_light(w)));
                func.push((texel.x + texel.y + texel.z) / 3.0 * dw_duv);
                portal.texels.push(texel);
            }
        }
        portal.distribution = Windowed2D::new(&func, n, n);
        Ok(portal)
    }

    /// Bytes it holds (memory estimates).
    pub fn bytes(&self) -> usize {
        self.texels.len() * BYTES_PER_TEXEL as usize
    }

    /// The render-space direction of image point `uv`, and the solid angle per unit of
    /// image there.
    fn render_from_image(&self, uv: Vec2) -> (Vec3A, f32) {
        let alpha = -FRAC_PI_2 + uv.x * PI;
        let beta = -FRAC_PI_2 + uv.y * PI;
        let w = Vec3A::new(alpha.tan(), beta.tan(), 1.0).normalize();
        let dw_duv = PI * PI * (1.0 - w.x * w.x) * (1.0 - w.y * w.y) / w.z;
        (self.x * w.x + self.y * w.y + self.z * w.z, dw_duv)
    }

    /// The image point of render-space direction `d` (unit) and the solid angle per unit
    /// of image there; `None` for directions away from the sky side.
    fn image_from_render(&self, d: Vec3A) -> Option<(Vec2, f32)> {
        let w = Vec3A::new(d.dot(self.x), d.dot(self.y), d.dot(self.z));
        if w.z <= 0.0 {
            return None;
        }
        let dw_duv = PI * PI * (1.0 - w.x * w.x) * (1.0 - w.y * w.y) / w.z;
        let u = ((w.x.atan2(w.z) + FRAC_PI_2) / PI).clamp(0.0, 1.0);
        let v = ((w.y.atan2(w.z) + FRAC_PI_2) / PI).clamp(0.0, 1.0);
        Some((Vec2::new(u, v), dw_duv))
    }

    /// The image rectangle of the directions from `p` through the portal.
    fn window(&self, p: Vec3A) -> Option<Window> {
        let (a, _) = self.image_from_render((self.corners[0] - p).normalize_or_zero())?;
        let (b, _) = self.image_from_render((self.corners[1] - p).normalize_or_zero())?;
        Some(Window::new(a, b))
    }

    /// The rectified image's texel nearest `uv`.
    fn texel(&self, uv: Vec2) -> Rgb {
        let n = self.res as usize;
        let x = ((uv.x * n as f32) as usize).min(n - 1);
        let y = ((uv.y * n as f32) as usize).min(n - 1);
        self.texels[y * n + x]
    }

    /// Radiance from direction `d` (unit) at `o`: the map's where the ray passes the
    /// portal, zero elsewhere.
    pub fn le(&self, o: Vec3A, d: Vec3A, ch: &Channels) -> Rgb {
        let Some((uv, _)) = self.image_from_render(d) else {
            return Rgb::ZERO;
        };
        match self.window(o) {
            Some(w) if w.contains(uv) => ch.illuminant(self.texel(uv)),
            _ => Rgb::ZERO,
        }
    }

    /// A direction through the portal from `p`, its solid-angle density, its radiance.
    pub fn sample(&self, p: Vec3A, u: Vec2, ch: &Channels) -> Option<(Vec3A, f32, Rgb)> {
        let window = self.window(p)?;
        let (uv, map_pdf) = self.distribution.sample(u, &window)?;
        let (wi, dw_duv) = self.render_from_image(uv);
        if dw_duv <= 0.0 || map_pdf <= 0.0 {
            return None;
        }
        Some((wi, map_pdf / dw_duv, ch.illuminant(self.texel(uv))))
    }

    /// The solid-angle density [`PortalMap::sample`] from `p` gives direction `d`.
    pub fn pdf(&self, p: Vec3A, d: Vec3A) -> f32 {
        let (Some((uv, dw_duv)), Some(window)) = (self.image_from_render(d), self.window(p)) else {
            return 0.0;
        };
        if dw_duv <= 0.0 {
            return 0.0;
        }
        self.distribution.pdf(uv, &window) / dw_duv
    }
}

impl PortalMap {
    /// The portal's edges from corner 0 along `x` and `y` (signed lengths).
    fn extent(&self) -> (f32, f32) {
        let e = self.corners[1] - self.corners[0];
        (e.dot(self.x), e.dot(self.y))
    }

    /// A photon entering through the portal (`"sppm"`, `"photonmap"`): a point uniform on
    /// the rectangle by `u_pos`, a direction towards the sky from the whole rectified
    /// image by `u_dir`, and the power Le · cos θ · area / pdf that crosses the window
    /// along it. Returns (point, unit direction towards the sky, power in RGB).
    pub fn emit(&self, u_pos: Vec2, u_dir: Vec2) -> Option<(Vec3A, Vec3A, Rgb)> {
        let whole = Window::new(Vec2::ZERO, Vec2::ONE);
        let (uv, map_pdf) = self.distribution.sample(u_dir, &whole)?;
        let (wi, dw_duv) = self.render_from_image(uv);
        let cos = wi.dot(self.z);
        if dw_duv <= 0.0 || map_pdf <= 0.0 || cos <= 0.0 {
            return None;
        }
        let (a, b) = self.extent();
        let p = self.corners[0] + self.x * (u_pos.x * a) + self.y * (u_pos.y * b);
        let pdf = map_pdf / dw_duv;
        Some((p, wi, self.texel(uv) * (cos * (a * b).abs() / pdf)))
    }

    /// The luminous power that enters through the window: area × ∫ L cos θ dω over the
    /// sky side (what [`PortalMap::emit`]'s photons carry in all, by luminance), by the
    /// midpoint rule over the texels: a weight for choosing lights, not an estimate.
    pub fn flux(&self) -> f32 {
        let n = self.res as usize;
        let mut sum = 0.0f64;
        for j in 0..n {
            for i in 0..n {
                let uv = Vec2::new((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                let (w, dw_duv) = self.render_from_image(uv);
                let t = self.texels[j * n + i];
                let lum = 0.2126 * t.x + 0.7152 * t.y + 0.0722 * t.z;
                sum += (lum * w.dot(self.z).max(0.0) * dw_duv) as f64;
            }
        }
        let (a, b) = self.extent();
        (sum / (n * n) as f64 * (a * b).abs() as f64) as f32
    }
}

impl std::fmt::Debug for PortalMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PortalMap")
            .field("corners", &self.corners)
            .field("z", &self.z)
            .field("res", &self.res)
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use glam::Mat3A;

    use super::*;

    /// A constant map through a 2 × 1 window in the plane y = 1 whose sky side is +y.
    fn window_map() -> EnvironmentMap {
        let corners = [
            Vec3A::new(0.0, 1.0, 0.0),
            Vec3A::new(2.0, 1.0, 0.0),
            Vec3A::new(2.0, 1.0, 1.0),
            Vec3A::new(0.0, 1.0, 1.0),
        ];
        EnvironmentMap::new(8, vec![Rgb::ONE; 64], 1.0, Mat3A::IDENTITY, Some(corners)).unwrap()
    }

    #[test]
    fn radiance_passes_only_through_the_window_towards_the_sky() {
        let map = window_map();
        let o = Vec3A::new(1.0, 0.0, 0.5);
        let towards = |q: Vec3A| (q - o).normalize();
        let ch = Channels::Rgb;
        assert_eq!(map.le(o, towards(Vec3A::new(1.0, 1.0, 0.5)), &ch), Rgb::ONE);
        assert_eq!(
            map.le(o, towards(Vec3A::new(3.0, 1.0, 0.5)), &ch),
            Rgb::ZERO,
            "beside"
        );
        assert_eq!(map.le(o, -Vec3A::Y, &ch), Rgb::ZERO, "away");
        // From the sky side nothing passes back in.
        let out = Vec3A::new(1.0, 2.0, 0.5);
        assert_eq!(map.le(out, Vec3A::Y, &ch), Rgb::ZERO);
    }

    #[test]
    fn samples_pass_the_window_and_estimate_its_solid_angle() {
        let map = window_map();
        let o = Vec3A::new(1.0, 0.0, 0.5);
        let (mut sum, m) = (0.0f64, 256);
        for i in 0..m * m {
            let u = Vec2::new(
                ((i % m) as f32 + 0.5) / m as f32,
                ((i / m) as f32 + 0.5) / m as f32,
            );
            let (wi, pdf, le) = map.sample(o, u, true, &Channels::Rgb).unwrap();
            assert_eq!(le, Rgb::ONE, "{wi} is through the window");
            assert!(
                (pdf - map.pdf(o, wi, true)).abs() < 2e-3 * pdf,
                "{pdf} vs {}",
                map.pdf(o, wi, true)
            );
            sum += 1.0 / pdf as f64;
        }
        // The solid angle of a 2 × 1 rectangle seen from 1 below its centre.
        let rect =
            |a: f64, b: f64, d: f64| 4.0 * ((a * b) / (d * (a * a + b * b + d * d).sqrt())).atan();
        let truth = rect(1.0, 0.5, 1.0);
        let est = sum / (m * m) as f64;
        assert!((est / truth - 1.0).abs() < 2e-3, "{est} vs {truth}");
    }

    #[test]
    fn photons_through_the_window_carry_its_flux() {
        // A constant sky of 1 over a whole hemisphere through a 2 × 1 window: π · 2.
        let map = window_map();
        let portal = map.portal().unwrap();
        let truth = 2.0 * PI as f64;
        // The flux is a midpoint sum over the texels (it only weighs the light's photons).
        assert!(
            (portal.flux() as f64 / truth - 1.0).abs() < 0.03,
            "{}",
            portal.flux()
        );
        let (mut sum, m) = (0.0f64, 128);
        for i in 0..m * m {
            let g = |k: usize| (k as f32 + 0.5) / m as f32;
            let (u_pos, u_dir) = (Vec2::new(g(i % m), g(i / m)), Vec2::new(g(i / m), g(i % m)));
            let (p, wi, beta) = portal.emit(u_pos, u_dir).unwrap();
            assert!(
                (p.y - 1.0).abs() < 1e-5 && (0.0..=2.0).contains(&p.x),
                "{p}"
            );
            assert!((0.0..=1.0).contains(&p.z) && wi.y > 0.0, "{p} {wi}");
            sum += beta.x as f64;
        }
        let est = sum / (m * m) as f64;
        assert!((est / truth - 1.0).abs() < 0.01, "{est} vs {truth}");
    }

    #[test]
    fn four_points_that_are_no_rectangle_are_refused() {
        let skew = [
            Vec3A::ZERO,
            Vec3A::new(0.0, 0.0, 1.0),
            Vec3A::new(2.0, 0.0, 2.0),
            Vec3A::new(2.0, 0.0, 0.0),
        ];
        let e = EnvironmentMap::new(2, vec![Rgb::ONE; 4], 1.0, Mat3A::IDENTITY, Some(skew));
        assert!(e.unwrap_err().contains("not a planar rectangle"));
        let flat = [Vec3A::ZERO; 4];
        assert!(
            EnvironmentMap::new(2, vec![Rgb::ONE; 4], 1.0, Mat3A::IDENTITY, Some(flat)).is_err()
        );
    }
}
