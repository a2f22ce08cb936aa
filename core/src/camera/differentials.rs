//! pbrt-v4's approximate ray differentials (`CameraBase::FindMinimumDifferentials` and
//! `Approximate_dp_dxy`): how far a hit point moves from one pixel to the next,
//! estimated from the camera alone, for filtering textures over that footprint.
//!
//! Owns the camera's smallest per-pixel change of direction over the film and its
//! projection onto a hit's tangent plane. It must not know about shapes or textures
//! (the footprint's (u, v) derivatives are [`crate::differentials`]').

use glam::{Mat3, Mat4, Vec2, Vec3, Vec3A};

use super::Camera;
use crate::geometry::transform::coordinate_system;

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
    /// max(1/8, 1/√spp), pbrt-v4's `sppScale`.
    spp_scale: f32,
    /// The screen window on z = 1 and the film's size, for a pinhole's camera rays.
    window: [f32; 4],
    film: Vec2,
    /// A pinhole: every camera ray leaves the origin.
    pinhole: bool,
}

impl Camera {
    /// The camera-space direction (z = 1) through raster point `film`.
    fn direction_through(&self, film: Vec2) -> Vec3 {
        let [x0, x1, y0, y1] = self.window;
        Vec3::new(
            x0 + (film.x / self.width) * (x1 - x0),
            y1 - (film.y / self.height) * (y1 - y0),
            1.0,
        )
    }

    /// The footprint approximation for `spp` samples per pixel: the smallest per-pixel
    /// direction changes over 512 points of the film's diagonal, as pbrt-v4 finds them.
    pub fn differentials(&self, spp: u32) -> CameraDifferentials {
        let n = 512;
        let (mut min_x, mut min_y) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::INFINITY));
        for i in 0..n {
            let f = i as f32 / (n - 1) as f32;
            let film = Vec2::new(f * self.width, f * self.height);
            let d = self.direction_through(film).normalize();
            let (fx, fy) = coordinate_system(Vec3A::from(d));
            let local = |v: Vec3| Vec3::new(v.dot(fx.into()), v.dot(fy.into()), v.dot(d));
            let df = local(d);
            let dx = local(self.direction_through(film + Vec2::X).normalize()).normalize() - df;
            let dy = local(self.direction_through(film + Vec2::Y).normalize()).normalize() - df;
            if dx.length() < min_x.length() {
                min_x = dx;
            }
            if dy.length() < min_y.length() {
                min_y = dy;
            }
        }
        CameraDifferentials {
            camera_from_render: self.world_from_camera.inverse(),
            render_from_camera: self.world_from_camera,
            min_dir_x: min_x,
            min_dir_y: min_y,
            spp_scale: (1.0 / (spp.max(1) as f32).sqrt()).max(0.125),
            window: self.window,
            film: Vec2::new(self.width, self.height),
            pinhole: !self.has_lens(),
        }
    }
}

impl CameraDifferentials {
    /// How far the point `p` (render space) with normal `n`, seen along `wo`, moves one
    /// pixel right and one down, as pbrt-v4 estimates it: by the camera ray's own
    /// differentials when `p` was reached straight from a pinhole ([`Self::camera_ray_dp_dxy`]),
    /// by the camera's minimum ones otherwise ([`Self::dp_dxy`]).
    pub fn footprint(&self, p: Vec3A, n: Vec3A, wo: Vec3A) -> (Vec3A, Vec3A) {
        // Render space has the camera at its origin: a camera ray's wo points back there.
        let back = -p.normalize_or_zero();
        if self.pinhole
            && (wo - back).length_squared() < 1e-10
            && let Some(d) = self.camera_ray_dp_dxy(p, n)
        {
            return d;
        }
        self.dp_dxy(p, n)
    }

    /// pbrt-v4's differentials of the pinhole's ray through `p`: the rays through the
    /// next pixel right and down (their directions' change scaled by max(1/8, 1/√spp)),
    /// met with the tangent plane at `p`; `None` where one runs parallel to it.
    pub fn camera_ray_dp_dxy(&self, p: Vec3A, n: Vec3A) -> Option<(Vec3A, Vec3A)> {
        let pc = self.camera_from_render.transform_point3(Vec3::from(p));
        let nc = Mat3::from_mat4(self.render_from_camera).transpose() * Vec3::from(n);
        let [x0, x1, y0, y1] = self.window;
        let on_screen = pc / pc.z;
        let d = pc.normalize();
        let plane = nc.dot(pc);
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
            along(Vec3::new((x1 - x0) / self.film.x, 0.0, 0.0))?,
            along(Vec3::new(0.0, -(y1 - y0) / self.film.y, 0.0))?,
        ))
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
        let along = |dir: Vec3| {
            let dir = Vec3::Z + dir;
            let t = d / nz.dot(dir);
            let v = self.spp_scale
                * self
                    .render_from_camera
                    .transform_vector3(down_z.transpose() * (dir * t - pz));
            if v.is_finite() {
                Vec3A::from(v)
            } else {
                Vec3A::ZERO
            }
        };
        (along(self.min_dir_x), along(self.min_dir_y))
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
