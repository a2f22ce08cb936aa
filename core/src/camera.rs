//! pbrt-v4's cameras: perspective (with a thin lens), orthographic (with a thin lens),
//! spherical (equal-area or equirectangular) and realistic (a lens system, [`realistic`]),
//! in pbrt-v4's conventions.
//!
//! Camera space is left-handed: +z forward, +y up, +x towards raster +x. The perspective
//! camera's field of view spans the shorter image axis; the orthographic camera's screen
//! window is in camera-space units; the spherical camera spans the whole frame. This module
//! owns raster → world ray generation and pbrt-v4's approximate ray differentials
//! ([`differentials`]); it must not know about samplers or films beyond their sizes.

use glam::{Mat4, Vec2, Vec3, Vec3A};

use crate::description::{CameraDesc, CameraProjection, SphericalMapping};
use crate::geometry::Ray;

mod differentials;
pub mod realistic;

pub use differentials::{CameraDifferentials, rotate_from_to};
use realistic::LensSystem;

/// A camera ready to generate rays for a `width × height` film.
#[derive(Clone, Debug)]
pub struct Camera {
    world_from_camera: Mat4,
    /// Screen window [x0, x1, y0, y1]: on the z = 1 plane, already scaled by tan(fov/2),
    /// for the perspective camera; on z = 0 in camera units for the orthographic one.
    window: [f32; 4],
    width: f32,
    height: f32,
    lens_radius: f32,
    focal_distance: f32,
    projection: CameraProjection,
    /// The realistic camera's lens system.
    lens: Option<Box<LensSystem>>,
}

impl Camera {
    /// Builds the camera for a film of the given size; `Err` for a realistic camera whose
    /// lens system cannot focus or passes no light.
    pub fn build(desc: &CameraDesc, width: u32, height: u32) -> Result<Self, String> {
        let mut camera = Self::new(desc, width, height);
        if let CameraProjection::Realistic(r) = &desc.projection {
            camera.lens = Some(Box::new(LensSystem::new(r, width, height)?));
        }
        Ok(camera)
    }

    /// Builds a camera other than a realistic one for a film of the given size (a
    /// realistic camera needs [`Camera::build`]).
    pub fn new(desc: &CameraDesc, width: u32, height: u32) -> Self {
        let aspect = width as f32 / height as f32;
        let [x0, x1, y0, y1] = desc.screen_window.unwrap_or(if aspect > 1.0 {
            [-aspect, aspect, -1.0, 1.0]
        } else {
            [-1.0, 1.0, -1.0 / aspect, 1.0 / aspect]
        });
        let t = match desc.projection {
            CameraProjection::Perspective => (desc.fov_deg.to_radians() * 0.5).tan(),
            _ => 1.0,
        };
        Self {
            world_from_camera: desc.camera_from_world.inverse(),
            window: [x0 * t, x1 * t, y0 * t, y1 * t],
            width: width as f32,
            height: height as f32,
            // pbrt-v4's spherical camera takes `lensradius` and ignores it.
            lens_radius: match desc.projection {
                CameraProjection::Spherical(_) => 0.0,
                _ => desc.lens_radius,
            },
            focal_distance: desc.focal_distance,
            projection: desc.projection.clone(),
            lens: None,
        }
    }

    /// Whether rays depend on the lens sample (a thin lens or a lens system; a pinhole's
    /// do not).
    #[inline]
    pub fn has_lens(&self) -> bool {
        self.lens_radius > 0.0 || self.lens.is_some()
    }

    /// The screen-window point (z = 1 for perspective, z = 0 for orthographic) under
    /// raster point `film`.
    #[inline]
    fn on_screen(&self, film: Vec2) -> Vec2 {
        let [x0, x1, y0, y1] = self.window;
        Vec2::new(
            x0 + (film.x / self.width) * (x1 - x0),
            y1 - (film.y / self.height) * (y1 - y0),
        )
    }

    /// The camera-space ray (origin, unnormalised direction, weight) through raster point
    /// `film` with lens sample `u_lens`; `None` where a lens system blocks it.
    #[inline]
    fn camera_ray(&self, film: Vec2, u_lens: Vec2) -> Option<(Vec3, Vec3, f32)> {
        let (o, d) = match &self.projection {
            CameraProjection::Perspective => {
                let s = self.on_screen(film);
                (Vec3::ZERO, Vec3::new(s.x, s.y, 1.0))
            }
            CameraProjection::Orthographic => {
                let s = self.on_screen(film);
                (Vec3::new(s.x, s.y, 0.0), Vec3::Z)
            }
            CameraProjection::Spherical(mapping) => {
                let uv = Vec2::new(film.x / self.width, film.y / self.height);
                return Some((Vec3::ZERO, spherical_direction(*mapping, uv), 1.0));
            }
            CameraProjection::Realistic(_) => {
                let lens = self
                    .lens
                    .as_ref()
                    .expect("a realistic camera is built with its lens");
                return lens.ray(film, Vec2::new(self.width, self.height), u_lens);
            }
        };
        if self.lens_radius > 0.0 {
            // pbrt-v4: the point the lens centre's ray meets on the plane in focus, seen
            // from the lens sample (which lies about the axis for both cameras).
            let lens = concentric_disk(u_lens) * self.lens_radius;
            let focus = o + d * (self.focal_distance / d.z);
            let o = Vec3::new(lens.x, lens.y, 0.0);
            return Some((o, focus - o, 1.0));
        }
        Some((o, d, 1.0))
    }

    /// The world-space ray through raster point `film` (pixels, y down), with lens sample
    /// `u_lens`, and its weight (1 but for a lens system's); `None` where a lens system
    /// blocks it (the sample counts as black, as pbrt-v4's).
    #[inline]
    pub fn ray(&self, film: Vec2, u_lens: Vec2) -> Option<(Ray, f32)> {
        let (o, d, w) = self.camera_ray(film, u_lens)?;
        let o = self.world_from_camera.transform_point3(o);
        let d = self.world_from_camera.transform_vector3(d).normalize();
        Some((
            Ray {
                o: Vec3A::from(o),
                d: Vec3A::from(d),
            },
            w,
        ))
    }
}

/// pbrt-v4's spherical camera: the camera-space direction at `uv` ∈ [0, 1]² of the frame
/// (beyond it, where a filter reaches, the equal-area square wraps as the octahedron does).
/// Both mappings put the poles on ±y, the camera's up.
pub fn spherical_direction(mapping: SphericalMapping, uv: Vec2) -> Vec3 {
    let d = match mapping {
        SphericalMapping::Equirectangular => {
            let (theta, phi) = (std::f32::consts::PI * uv.y, std::f32::consts::TAU * uv.x);
            let (st, ct) = theta.sin_cos();
            let (sp, cp) = phi.sin_cos();
            Vec3::new(st * cp, st * sp, ct)
        }
        SphericalMapping::EqualArea => {
            Vec3::from(crate::light::environment::square_to_sphere(wrap_square(uv)))
        }
    };
    // pbrt-v4 swaps y and z, so that the maps' z-up poles stand on the camera's y.
    Vec3::new(d.x, d.z, d.y)
}

/// pbrt-v4's `WrapEqualAreaSquare` for a point within one square of [0, 1]²: across an
/// edge, mirrored along it.
fn wrap_square(mut uv: Vec2) -> Vec2 {
    if uv.x < 0.0 {
        uv = Vec2::new(-uv.x, 1.0 - uv.y);
    } else if uv.x > 1.0 {
        uv = Vec2::new(2.0 - uv.x, 1.0 - uv.y);
    }
    if uv.y < 0.0 {
        uv = Vec2::new(1.0 - uv.x, -uv.y);
    } else if uv.y > 1.0 {
        uv = Vec2::new(1.0 - uv.x, 2.0 - uv.y);
    }
    uv
}

/// Shirley–Chiu concentric map from [0,1)² to the unit disk.
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    // The angle is π/4·(o.y/o.x) in the left and right quarters and π/2 − π/4·(o.x/o.y)
    // in the others: a cosine and a sine of an angle within ±π/4 either way.
    if o.x.abs() > o.y.abs() {
        let (s, c) = sin_cos_quarter(std::f32::consts::FRAC_PI_4 * (o.y / o.x));
        Vec2::new(c, s) * o.x
    } else {
        let (s, c) = sin_cos_quarter(std::f32::consts::FRAC_PI_4 * (o.x / o.y));
        Vec2::new(s, c) * o.y
    }
}

/// (sin x, cos x) for |x| ≤ π/4 by their Taylor polynomials (to x⁹ and x¹⁰): within
/// 7e-8 of the true values there (f32 rounding; the truncation is 2e-9), a few
/// multiplies instead of libm's range reduction (which took 2% of a diffuse render,
/// every cosine-weighted bounce passing through here).
#[inline]
fn sin_cos_quarter(x: f32) -> (f32, f32) {
    // Coefficients as constants: `x2 / 362_880.0` would be a division at run time
    // (rounding forbids turning it into a multiplication), a dozen cycles each.
    const S: [f32; 4] = [-1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362_880.0];
    const C: [f32; 5] = [
        -1.0 / 2.0,
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40_320.0,
        -1.0 / 3_628_800.0,
    ];
    let x2 = x * x;
    let s = x * (1.0 + x2 * (S[0] + x2 * (S[1] + x2 * (S[2] + x2 * S[3]))));
    let c = 1.0 + x2 * (C[0] + x2 * (C[1] + x2 * (C[2] + x2 * (C[3] + x2 * C[4]))));
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quarter_sin_cos_matches_libm_to_f32_rounding() {
        let mut worst = 0.0f32;
        for i in -10_000..=10_000 {
            let x = std::f32::consts::FRAC_PI_4 * i as f32 / 10_000.0;
            let (s, c) = sin_cos_quarter(x);
            let (xs, xc) = (x as f64).sin_cos();
            worst = worst.max((s as f64 - xs).abs().max((c as f64 - xc).abs()) as f32);
        }
        assert!(worst < 1e-7, "worst error {worst:e}");
    }

    #[test]
    fn concentric_disk_stays_in_the_disk_and_keeps_the_quarters() {
        for i in 0..64 {
            for j in 0..64 {
                let u = Vec2::new((i as f32 + 0.5) / 64.0, (j as f32 + 0.5) / 64.0);
                let d = concentric_disk(u);
                let o = 2.0 * u - Vec2::ONE;
                assert!(d.length() <= 1.0 + 2e-7, "{u} -> {d}");
                // The map sends the square's ring of half-width r to the circle of radius r.
                assert!(
                    (d.length() - o.x.abs().max(o.y.abs())).abs() < 1e-6,
                    "{u} -> {d}"
                );
                // Shirley and Chiu's angle, by libm in f64.
                let (r, theta) = if o.x.abs() > o.y.abs() {
                    (o.x as f64, std::f64::consts::FRAC_PI_4 * (o.y / o.x) as f64)
                } else {
                    let a = std::f64::consts::FRAC_PI_4 * (o.x / o.y) as f64;
                    (o.y as f64, std::f64::consts::FRAC_PI_2 - a)
                };
                let want = (r * theta.cos(), r * theta.sin());
                let err = (d.x as f64 - want.0).abs().max((d.y as f64 - want.1).abs());
                assert!(err < 4e-7, "{u} -> {d}, want {want:?}");
            }
        }
    }

    fn pinhole(width: u32, height: u32) -> Camera {
        let desc = CameraDesc {
            camera_from_world: Mat4::IDENTITY,
            fov_deg: 90.0,
            lens_radius: 0.0,
            focal_distance: 1e6,
            screen_window: None,
            projection: Default::default(),
        };
        Camera::new(&desc, width, height)
    }

    #[test]
    fn fov_spans_the_shorter_axis() {
        // 90° on the shorter (vertical) axis: the top edge ray has y/z = 1.
        let c = pinhole(200, 100);
        let top = c.ray(Vec2::new(100.0, 0.0), Vec2::ZERO).unwrap().0.d;
        assert!((top.y / top.z - 1.0).abs() < 1e-5, "{top}");
        let right = c.ray(Vec2::new(200.0, 50.0), Vec2::ZERO).unwrap().0.d;
        assert!((right.x / right.z - 2.0).abs() < 1e-5, "{right}");
        let tall = pinhole(100, 200);
        let r = tall.ray(Vec2::new(100.0, 100.0), Vec2::ZERO).unwrap().0.d;
        assert!((r.x / r.z - 1.0).abs() < 1e-5, "{r}");
    }

    #[test]
    fn thin_lens_rays_meet_on_the_focal_plane() {
        let desc = CameraDesc {
            camera_from_world: Mat4::IDENTITY,
            fov_deg: 40.0,
            lens_radius: 0.3,
            focal_distance: 5.0,
            screen_window: None,
            projection: Default::default(),
        };
        let c = Camera::new(&desc, 64, 64);
        let film = Vec2::new(20.0, 40.0);
        let a = c.ray(film, Vec2::new(0.1, 0.9)).unwrap().0;
        let b = c.ray(film, Vec2::new(0.8, 0.2)).unwrap().0;
        let at = |r: Ray| r.o + r.d * ((5.0 - r.o.z) / r.d.z);
        assert!((at(a) - at(b)).length() < 1e-4);
        assert!((a.o - b.o).length() > 0.05);
    }
}
