//! pbrt-v4's approximate ray differentials (`CameraBase::FindMinimumDifferentials` and
//! `Approximate_dp_dxy`): how far a hit point moves from one pixel to the next,
//! estimated from the camera alone, for filtering textures over that footprint.
//!
//! Owns the camera's smallest per-pixel change of direction over the film and its
//! projection onto a hit's tangent plane. It must not know about shapes or textures
//! (the footprint's (u, v) derivatives are [`crate::differentials`]').

use glam::{Mat3, Mat4, Vec2, Vec3, Vec3A};

use super::{Camera, spherical_direction};
use crate::description::{CameraProjection, SphericalMapping};
use crate::geometry::transform::coordinate_system;

/// pbrt-v4's step for differentials by finite differences (its generic camera's), in pixels.
const FINITE_STEP: f32 = 0.05;

/// What a scene needs to approximate footprints: the camera's transforms and minimum
/// differentials, and the factor pbrt-v4 scales them by for the pixel's sample count.
#[derive(Clone, Debug)]
pub struct CameraDifferentials {
    camera_from_render: Mat4,
    render_from_camera: Mat4,
    /// Smallest change of a unit ray direction one pixel right, in the ray's own frame
    /// ([`coordinate_system`] about it); `min_dir_y` one pixel down. A pinhole's and a
    /// thin lens's (lens centre) origins do not move: no position differential.
    min_dir_x: Vec3,
    min_dir_y: Vec3,
    /// Smallest change of the ray's origin one pixel right and down (camera space): the
    /// orthographic camera's, zero for the others.
    min_pos_x: Vec3,
    min_pos_y: Vec3,
    /// max(1/8, 1/√spp), pbrt-v4's `sppScale`.
    spp_scale: f32,
    /// The camera (for its camera rays' own differentials).
    camera: Camera,
}

impl Camera {
    /// The camera-space ray through raster point `film` from the lens centre (`None`
    /// where a lens system blocks it).
    fn centre_ray(&self, film: Vec2) -> Option<(Vec3, Vec3)> {
        match self.projection {
            // Focusing from the lens centre keeps the direction: the pinhole's.
            CameraProjection::Perspective => {
                let s = self.on_screen(film);
                Some((Vec3::ZERO, Vec3::new(s.x, s.y, 1.0)))
            }
            _ => self
                .camera_ray(film, Vec2::splat(0.5))
                .map(|(o, d, _)| (o, d.normalize())),
        }
    }

    /// The differential ray of the centre ray at `film` one pixel along `step` (a unit
    /// raster axis): the ray through the next pixel for the projective cameras, pbrt-v4's
    /// finite difference extrapolated to a pixel for the spherical and realistic ones.
    fn pixel_step_ray(&self, film: Vec2, step: Vec2) -> Option<(Vec3, Vec3)> {
        match self.projection {
            CameraProjection::Spherical(_) | CameraProjection::Realistic(_) => {
                let (o, d) = self.centre_ray(film)?;
                let (os, ds) = self.centre_ray(film + step * FINITE_STEP)?;
                Some((o + (os - o) / FINITE_STEP, d + (ds - d) / FINITE_STEP))
            }
            _ => self.centre_ray(film + step),
        }
    }

    /// The footprint approximation for `spp` samples per pixel: the smallest per-pixel
    /// direction (and origin) changes over 512 points of the film's diagonal, as pbrt-v4
    /// finds them.
    pub fn differentials(&self, spp: u32) -> CameraDifferentials {
        let n = 512;
        let inf = Vec3::splat(f32::INFINITY);
        let (mut min_x, mut min_y, mut pos_x, mut pos_y) = (inf, inf, inf, inf);
        for i in 0..n {
            let f = i as f32 / (n - 1) as f32;
            let film = Vec2::new(f * self.width, f * self.height);
            let (Some((o, d)), Some((ox, dx)), Some((oy, dy))) = (
                self.centre_ray(film),
                self.pixel_step_ray(film, Vec2::X),
                self.pixel_step_ray(film, Vec2::Y),
            ) else {
                continue;
            };
            let d = d.normalize();
            let (fx, fy) = coordinate_system(Vec3A::from(d));
            let local = |v: Vec3| Vec3::new(v.dot(fx.into()), v.dot(fy.into()), v.dot(d));
            let df = local(d);
            let (dx, dy) = (
                local(dx.normalize()).normalize() - df,
                local(dy.normalize()).normalize() - df,
            );
            if dx.length() < min_x.length() {
                min_x = dx;
            }
            if dy.length() < min_y.length() {
                min_y = dy;
            }
            if (ox - o).length() < pos_x.length() {
                pos_x = ox - o;
            }
            if (oy - o).length() < pos_y.length() {
                pos_y = oy - o;
            }
        }
        CameraDifferentials {
            camera_from_render: self.world_from_camera.inverse(),
            render_from_camera: self.world_from_camera,
            min_dir_x: min_x,
            min_dir_y: min_y,
            min_pos_x: pos_x,
            min_pos_y: pos_y,
            spp_scale: (1.0 / (spp.max(1) as f32).sqrt()).max(0.125),
            camera: self.clone(),
        }
    }
}

/// Where `c` (a camera-space direction, unit) lies in [0, 1]² of a spherical camera's frame:
/// the inverse of [`spherical_direction`].
fn spherical_uv(mapping: SphericalMapping, c: Vec3) -> Vec2 {
    let d = Vec3::new(c.x, c.z, c.y);
    match mapping {
        SphericalMapping::Equirectangular => {
            let theta = d.z.clamp(-1.0, 1.0).acos();
            let phi = d.y.atan2(d.x).rem_euclid(std::f32::consts::TAU);
            Vec2::new(phi / std::f32::consts::TAU, theta / std::f32::consts::PI)
        }
        SphericalMapping::EqualArea => crate::light::environment::sphere_to_square(Vec3A::from(d)),
    }
}

impl CameraDifferentials {
    /// How far the point `p` (render space) with normal `n`, seen along `wo`, moves one
    /// pixel right and one down, as pbrt-v4 estimates it: by the camera ray's own
    /// differentials when `p` was reached straight from a pinhole, an orthographic camera
    /// without a lens or a spherical camera ([`Self::camera_ray_dp_dxy`]), by the camera's
    /// minimum ones otherwise ([`Self::dp_dxy`]).
    pub fn footprint(&self, p: Vec3A, n: Vec3A, wo: Vec3A) -> (Vec3A, Vec3A) {
        let camera_ray = match &self.camera.projection {
            // Render space has the camera at its origin: a camera ray's wo points back there.
            CameraProjection::Perspective | CameraProjection::Spherical(_) => {
                let back = -p.normalize_or_zero();
                (wo - back).length_squared() < 1e-10
            }
            CameraProjection::Orthographic => {
                let back = -Vec3A::from(self.render_from_camera.transform_vector3(Vec3::Z));
                (wo - back.normalize()).length_squared() < 1e-10
            }
            CameraProjection::Realistic(_) => false,
        };
        if camera_ray
            && !self.camera.has_lens()
            && let Some(d) = self.camera_ray_dp_dxy(p, n)
        {
            return d;
        }
        self.dp_dxy(p, n)
    }

    /// pbrt-v4's differentials of the camera ray through `p` (no lens): the rays through
    /// the next pixel right and down (their change scaled by max(1/8, 1/√spp)), met with
    /// the tangent plane at `p`; `None` where one runs parallel to it.
    pub fn camera_ray_dp_dxy(&self, p: Vec3A, n: Vec3A) -> Option<(Vec3A, Vec3A)> {
        let pc = self.camera_from_render.transform_point3(Vec3::from(p));
        let nc = Mat3::from_mat4(self.render_from_camera).transpose() * Vec3::from(n);
        let cam = &self.camera;
        let [x0, x1, y0, y1] = cam.window;
        let plane = nc.dot(pc);
        // The shifted ray (origin, direction) met with the tangent plane, back in render space.
        let meet = |o: Vec3, dir: Vec3| {
            let cos = nc.dot(dir);
            let v = self
                .render_from_camera
                .transform_vector3(o + dir * ((plane - nc.dot(o)) / cos) - pc);
            (cos != 0.0 && v.is_finite()).then_some(Vec3A::from(v))
        };
        match cam.projection {
            CameraProjection::Realistic(_) => None,
            CameraProjection::Perspective => {
                let on_screen = pc / pc.z;
                let d = pc.normalize();
                let along = |step: Vec3| {
                    let shifted = (on_screen + step).normalize();
                    let dir = d + (shifted - d) * self.spp_scale;
                    let cos = nc.dot(dir);
                    let v = self
                        .render_from_camera
                        .transform_vector3(dir * (plane / cos) - pc);
                    (cos != 0.0 && v.is_finite()).then_some(Vec3A::from(v))
                };
                Some((
                    along(Vec3::new((x1 - x0) / cam.width, 0.0, 0.0))?,
                    along(Vec3::new(0.0, -(y1 - y0) / cam.height, 0.0))?,
                ))
            }
            CameraProjection::Orthographic => {
                let o = Vec3::new(pc.x, pc.y, 0.0);
                let step_x = Vec3::new((x1 - x0) / cam.width, 0.0, 0.0) * self.spp_scale;
                let step_y = Vec3::new(0.0, -(y1 - y0) / cam.height, 0.0) * self.spp_scale;
                Some((meet(o + step_x, Vec3::Z)?, meet(o + step_y, Vec3::Z)?))
            }
            CameraProjection::Spherical(mapping) => {
                let d = pc.normalize();
                let uv = spherical_uv(mapping, d);
                let film = Vec2::new(uv.x * cam.width, uv.y * cam.height);
                let along = |step: Vec2| {
                    let ds = spherical_direction(
                        mapping,
                        (film + step * FINITE_STEP) / Vec2::new(cam.width, cam.height),
                    );
                    let rx = d + (ds - d) / FINITE_STEP;
                    meet(Vec3::ZERO, d + (rx - d) * self.spp_scale)
                };
                Some((along(Vec2::X)?, along(Vec2::Y)?))
            }
        }
    }

    /// How far the point `p` (render space) with normal `n` moves one pixel right and
    /// one down by pbrt-v4's approximation: the minimum differential rays, sent as if `p`
    /// lay straight ahead, meeting its tangent plane (zero where they miss it).
    pub fn dp_dxy(&self, p: Vec3A, n: Vec3A) -> (Vec3A, Vec3A) {
        let pc = self.camera_from_render.transform_point3(Vec3::from(p));
        // Normals by the inverse transpose of camera ← render.
        let nc = Mat3::from_mat4(self.render_from_camera).transpose() * Vec3::from(n);
        let down_z = rotate_from_to(pc.normalize(), Vec3::Z);
        let (pz, nz) = (down_z * pc, down_z * nc);
        let d = nz.z * pz.z;
        // pbrt-v4 starts the minimum differential rays at their origin offsets as they are
        // (camera space), in the frame turned to `p`.
        let along = |o: Vec3, dir: Vec3| {
            let dir = Vec3::Z + dir;
            let t = (d - nz.dot(o)) / nz.dot(dir);
            let v = self.spp_scale
                * self
                    .render_from_camera
                    .transform_vector3(down_z.transpose() * (o + dir * t - pz));
            if v.is_finite() {
                Vec3A::from(v)
            } else {
                Vec3A::ZERO
            }
        };
        (
            along(self.min_pos_x, self.min_dir_x),
            along(self.min_pos_y, self.min_dir_y),
        )
    }
}

/// pbrt-v4's `RotateFromTo`: the rotation taking unit `from` to unit `to` as the
/// product of two reflections through an axis far from both.
pub fn rotate_from_to(from: Vec3, to: Vec3) -> Mat3 {
    let refl = if from.x.abs() < 0.72 && to.x.abs() < 0.72 {
        Vec3::X
    } else if from.y.abs() < 0.72 && to.y.abs() < 0.72 {
        Vec3::Y
    } else {
        Vec3::Z
    };
    let (u, v) = (refl - from, refl - to);
    let (uu, vv, uv) = (u.dot(u), v.dot(v), u.dot(v));
    let entry = |i: usize, j: usize| {
        f32::from(i == j) - 2.0 / uu * u[i] * u[j] - 2.0 / vv * v[i] * v[j]
            + 4.0 * uv / (uu * vv) * v[i] * u[j]
    };
    Mat3::from_cols_array_2d(&[0, 1, 2].map(|j| [0, 1, 2].map(|i| entry(i, j))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::description::CameraDesc;

    #[test]
    fn rotate_from_to_takes_from_to_to_and_is_a_rotation() {
        for (a, b) in [
            (Vec3::new(0.3, 0.4, 0.866), Vec3::Z),
            (Vec3::X, Vec3::Z),
            (Vec3::Z, Vec3::Z),
            (Vec3::new(-0.8, 0.6, 0.0), Vec3::new(0.0, 0.6, 0.8)),
        ] {
            let (a, b) = (a.normalize(), b.normalize());
            let r = rotate_from_to(a, b);
            assert!((r * a - b).length() < 1e-5, "{a} {b}");
            assert!((r.determinant() - 1.0).abs() < 1e-5);
            assert!((r * r.transpose() - Mat3::IDENTITY).abs_diff_eq(Mat3::ZERO, 1e-5));
        }
    }

    fn camera(projection: CameraProjection, window: Option<[f32; 4]>) -> Camera {
        let desc = CameraDesc {
            camera_from_world: Mat4::IDENTITY,
            fov_deg: 90.0,
            lens_radius: 0.0,
            focal_distance: 1e6,
            screen_window: window,
            projection,
        };
        Camera::new(&desc, 100, 50)
    }

    #[test]
    fn an_orthographic_pixel_moves_its_width_whatever_the_distance() {
        let cam = camera(CameraProjection::Orthographic, Some([-2.0, 2.0, -1.0, 1.0]));
        let diff = cam.differentials(1);
        for z in [1.0, 10.0] {
            let p = Vec3A::new(0.3, 0.2, z);
            let (dx, dy) = diff.footprint(p, -Vec3A::Z, -Vec3A::Z);
            assert!((dx - Vec3A::new(0.04, 0.0, 0.0)).length() < 1e-6, "{dx}");
            assert!((dy - Vec3A::new(0.0, -0.04, 0.0)).length() < 1e-6, "{dy}");
            // Off the camera ray, by the minimum differentials (which pbrt-v4 turns to
            // the point's direction): the same on the axis.
            let (mx, my) = diff.dp_dxy(Vec3A::new(0.0, 0.0, z), -Vec3A::Z);
            assert!((mx.length() - 0.04).abs() < 1e-5 && (my.length() - 0.04).abs() < 1e-5);
        }
        // A plane tilted away stretches the step along its slope.
        let tilted = Vec3A::new(0.0, -1.0, -1.0).normalize();
        let (_, dy) = diff.footprint(Vec3A::new(0.0, 0.0, 3.0), tilted, -Vec3A::Z);
        assert!((dy.length() - 0.04 * 2f32.sqrt()).abs() < 1e-5, "{dy}");
    }

    #[test]
    fn an_equirectangular_pixel_spans_its_angle() {
        let cam = camera(
            CameraProjection::Spherical(SphericalMapping::Equirectangular),
            None,
        );
        let diff = cam.differentials(1);
        // Straight ahead (+z) at distance 5, on a plane facing the camera: one pixel of 100
        // across is 2π/100 of the circle, one of 50 down π/50.
        let p = Vec3A::new(0.0, 0.0, 5.0);
        let (dx, dy) = diff.footprint(p, -Vec3A::Z, -Vec3A::Z);
        let step = 5.0 * std::f32::consts::TAU / 100.0;
        assert!((dx.length() - step).abs() < 0.02 * step, "{dx} vs {step}");
        assert!((dy.length() - step).abs() < 0.02 * step, "{dy} vs {step}");
        assert!(
            dx.z.abs() < 1e-3 && dy.z.abs() < 1e-3,
            "in the plane: {dx} {dy}"
        );
        // The film point found for a direction gives that direction back.
        for d in [
            Vec3::new(0.3, 0.5, 0.8),
            Vec3::new(-0.7, -0.1, 0.2),
            Vec3::Y * 0.999 + Vec3::X * 0.04,
        ] {
            let d = d.normalize();
            for m in [
                SphericalMapping::Equirectangular,
                SphericalMapping::EqualArea,
            ] {
                let back = spherical_direction(m, spherical_uv(m, d));
                assert!((back - d).length() < 1e-4, "{m:?}: {d} -> {back}");
            }
        }
    }

    #[test]
    fn a_plane_facing_the_camera_moves_a_pixel_s_width_at_its_distance() {
        // 90° over 100 px: a pixel spans 2/100 of the distance at the centre, a little
        // less at the corners, where pbrt-v4 takes its minimum.
        let desc = CameraDesc {
            camera_from_world: Mat4::IDENTITY,
            fov_deg: 90.0,
            lens_radius: 0.0,
            focal_distance: 1e6,
            screen_window: None,
            projection: Default::default(),
        };
        let cam = Camera::new(&desc, 100, 100);
        let diff = cam.differentials(1);
        let (dx, dy) = diff.dp_dxy(Vec3A::new(0.0, 0.0, 5.0), Vec3A::new(0.0, 0.0, -1.0));
        let pixel = 5.0 * 2.0 / 100.0;
        assert!(dx.length() < pixel && dx.length() > 0.3 * pixel, "{dx}");
        // Mostly along x and y: the minimum is taken at the film's corner, in the frame
        // pbrt-v4 builds about that ray, which turns it by some 15° here.
        assert!(dx.x.abs() > 3.0 * dx.y.abs(), "along x: {dx}");
        assert!(dy.y.abs() > 3.0 * dy.x.abs(), "along y: {dy}");
        assert!(dx.z.abs() < 1e-6 && dy.z.abs() < 1e-6, "in the plane");
        // 64 spp: an eighth of that; a tilted plane stretches it.
        let d64 = cam
            .differentials(64)
            .dp_dxy(Vec3A::new(0.0, 0.0, 5.0), -Vec3A::Z);
        assert!((d64.0.length() * 8.0 - dx.length()).abs() < 1e-6);
        let tilted = Vec3A::new(0.0, -0.9, -0.2).normalize();
        let (_, ty) = diff.dp_dxy(Vec3A::new(0.0, 0.0, 5.0), tilted);
        assert!(ty.length() > 3.0 * dy.length(), "{ty} {dy}");
        assert!(
            ty.dot(tilted).abs() < 1e-4 * ty.length(),
            "in the tangent plane"
        );
    }
}
