//! Texture footprints at a hit: pbrt-v4's `SurfaceInteraction::ComputeDifferentials`,
//! the hit point's change per pixel ([`crate::camera::CameraDifferentials::footprint`]:
//! a pinhole's camera ray's own differentials, the camera's approximate ones for every
//! other hit) fitted to the surface's (u, v) by least squares.
//!
//! Owns the context a scene's textures are looked up with ([`Scene::texture_ctx`]):
//! only a scene with a texture that filters over a footprint (`trilinear`, `ewa`)
//! computes one; every other scene builds the plain context and pays nothing more. A
//! footprint is a pure function of the hit and the camera (and the job's spp), so a
//! farm's render stays bit-identical to a local one. It must not evaluate textures.
//!
//! Where it differs from pbrt-v4: pbrt-v4 carries camera rays' differentials through
//! specular bounces and gives a thin lens's camera rays theirs; rayfarm approximates
//! there (a camera ray is known by its direction from the hit back to the pinhole,
//! which keeps the footprint a function of the hit and the camera alone).

use glam::{Mat4, Vec2, Vec3, Vec3A};

use crate::geometry::transform::coordinate_system;
use crate::geometry::{Shape, SurfaceHit};
use crate::scene::Scene;
use crate::texture::TextureCtx;

impl Scene {
    /// The context textures are evaluated in at `hit`, seen from `wo`: with the
    /// footprint when the scene filters a texture over one. Inlined, and the footprint
    /// out of line: as a call, the plain context cost every vertex of cornell-box 23
    /// instructions (1% of a sample).
    #[inline(always)]
    pub(crate) fn texture_ctx(&self, hit: &SurfaceHit, wo: Vec3A) -> TextureCtx {
        match &self.footprints {
            None => TextureCtx::of_hit(hit, wo),
            Some(camera) => self.texture_ctx_with_footprint(hit, wo, camera),
        }
    }

    #[inline(never)]
    fn texture_ctx_with_footprint(
        &self,
        hit: &SurfaceHit,
        wo: Vec3A,
        camera: &crate::camera::CameraDifferentials,
    ) -> TextureCtx {
        let mut ctx = TextureCtx::of_hit(hit, wo);
        let (dpdx, dpdy) = camera.footprint(hit.p, hit.n, wo);
        let (dpdu, dpdv) = partials(&self.accel.shapes()[hit.shape as usize], hit);
        let (duvdx, duvdy) = uv_derivatives(dpdu, dpdv, dpdx, dpdy);
        ctx.dpdx = dpdx;
        ctx.dpdy = dpdy;
        ctx.duvdx = duvdx;
        ctx.duvdy = duvdy;
        ctx
    }
}

/// (∂u/∂x, ∂v/∂x) and (∂u/∂y, ∂v/∂y): the (u, v) steps whose `dpdu`, `dpdv` combination
/// comes closest to `dpdx`, `dpdy` (least squares, pbrt-v4's), clamped to ±1e8; 0 where
/// the partials are degenerate or the result is not finite.
pub fn uv_derivatives(dpdu: Vec3A, dpdv: Vec3A, dpdx: Vec3A, dpdy: Vec3A) -> (Vec2, Vec2) {
    let (a00, a01, a11) = (dpdu.dot(dpdu), dpdu.dot(dpdv), dpdv.dot(dpdv));
    let inv_det = 1.0 / (a00 * a11 - a01 * a01);
    let inv_det = if inv_det.is_finite() { inv_det } else { 0.0 };
    let solve = |d: Vec3A| {
        let (b0, b1) = (dpdu.dot(d), dpdv.dot(d));
        let clamp = |v: f32| {
            if v.is_finite() {
                v.clamp(-1e8, 1e8)
            } else {
                0.0
            }
        };
        Vec2::new(
            clamp((a11 * b0 - a01 * b1) * inv_det),
            clamp((a00 * b1 - a01 * b0) * inv_det),
        )
    };
    (solve(dpdx), solve(dpdy))
}

/// The geometric ∂p/∂u and ∂p/∂v of `shape` at `hit` (render space), as pbrt-v4's
/// shapes define them: a triangle's from its (u, v)s (a frame about its normal when they
/// are degenerate), a full sphere's and a disk's from their parameterisations.
pub fn partials(shape: &Shape, hit: &SurfaceHit) -> (Vec3A, Vec3A) {
    use std::f32::consts::{PI, TAU};
    let object = |m: &Mat4| Vec3A::from(m.inverse().transform_point3(Vec3::from(hit.p)));
    let to_render = |m: &Mat4, v: Vec3A| Vec3A::from(m.transform_vector3(Vec3::from(v)));
    match shape {
        Shape::Mesh(mesh) => {
            let k = 3 * hit.prim as usize;
            let vi = [0, 1, 2].map(|j| mesh.indices[k + j] as usize);
            let p = vi.map(|i| mesh.positions[i]);
            let uv = if mesh.uvs.len() == mesh.positions.len() && !mesh.uvs.is_empty() {
                vi.map(|i| mesh.uvs[i])
            } else {
                [Vec2::ZERO, Vec2::X, Vec2::ONE]
            };
            let (duv02, duv12) = (uv[0] - uv[2], uv[1] - uv[2]);
            let (dp02, dp12) = (p[0] - p[2], p[1] - p[2]);
            let det = duv02.x * duv12.y - duv02.y * duv12.x;
            if det.abs() >= 1e-9 {
                let inv = 1.0 / det;
                let dpdu = (duv12.y * dp02 - duv02.y * dp12) * inv;
                let dpdv = (duv02.x * dp12 - duv12.x * dp02) * inv;
                if dpdu.is_finite() && dpdv.is_finite() && dpdu.cross(dpdv) != Vec3A::ZERO {
                    return (dpdu, dpdv);
                }
            }
            coordinate_system(dp02.cross(dp12).normalize_or(Vec3A::Z))
        }
        Shape::Sphere(s) => {
            let q = object(&s.world_from_object);
            let rho = (q.x * q.x + q.y * q.y).sqrt();
            let (cos_phi, sin_phi) = if rho > 0.0 {
                (q.x / rho, q.y / rho)
            } else {
                (1.0, 0.0)
            };
            let cos_theta = (q.z / s.radius).clamp(-1.0, 1.0);
            let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
            // θ runs from π (v = 0) to 0 (v = 1).
            let dpdu = Vec3A::new(-TAU * q.y, TAU * q.x, 0.0);
            let dpdv = -PI * Vec3A::new(q.z * cos_phi, q.z * sin_phi, -s.radius * sin_theta);
            (
                to_render(&s.world_from_object, dpdu),
                to_render(&s.world_from_object, dpdv),
            )
        }
        Shape::Quadric(q) => {
            let p = crate::geometry::quadric::QuadricAccel::new(q).partials(hit.p);
            (p.dpdu, p.dpdv)
        }
        Shape::Bilinear(m) if hit.prim < m.patch_count() => {
            let p = crate::geometry::bilinear::partials(m, hit.prim, hit.p);
            (p.dpdu, p.dpdv)
        }
        Shape::Bilinear(_) => coordinate_system(hit.n),
        Shape::Disk(d) => {
            let q = object(&d.world_from_object);
            let r = (q.x * q.x + q.y * q.y).sqrt().max(f32::MIN_POSITIVE);
            let dpdu = Vec3A::new(-TAU * q.y, TAU * q.x, 0.0);
            let dpdv = Vec3A::new(q.x, q.y, 0.0) * ((d.inner_radius - d.radius) / r);
            (
                to_render(&d.world_from_object, dpdu),
                to_render(&d.world_from_object, dpdv),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uv_derivatives_invert_the_partials() {
        let (dpdu, dpdv) = (Vec3A::new(2.0, 0.0, 0.0), Vec3A::new(0.5, 3.0, 0.0));
        let (dx, dy) = uv_derivatives(dpdu, dpdv, dpdu * 0.1 + dpdv * 0.02, dpdv * -0.3);
        assert!((dx - Vec2::new(0.1, 0.02)).length() < 1e-6, "{dx}");
        assert!((dy - Vec2::new(0.0, -0.3)).length() < 1e-6, "{dy}");
        // Off the plane: the nearest point in it.
        let (dx, _) = uv_derivatives(dpdu, dpdv, dpdu * 0.1 + Vec3A::Z, Vec3A::ZERO);
        assert!((dx - Vec2::new(0.1, 0.0)).length() < 1e-6, "{dx}");
        // Degenerate partials: no footprint.
        let (dx, dy) = uv_derivatives(dpdu, dpdu, dpdu, dpdu);
        assert_eq!((dx, dy), (Vec2::ZERO, Vec2::ZERO));
    }
}
