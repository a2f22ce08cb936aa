//! Where a texture is looked up: the hit's [`TextureCtx`] and pbrt-v4's 2D mappings
//! (`uv`, `spherical`, `cylindrical`, `planar`) and 3D mapping (the point in texture
//! space).
//!
//! Owns turning a hit into texture coordinates, and (for the MIP-mapped filters) the
//! footprint's derivatives through the mapping ([`map_2d_footprint`]). It must not
//! evaluate a texture, nor find the footprint ([`crate::differentials`] fills it in, and
//! only for scenes with a `trilinear` or `ewa` image texture: every other lookup is a
//! point lookup, pbrt-v4's with zero footprint, the pixel's samples filtering it).

use glam::{Mat4, Vec2, Vec3, Vec3A};

use crate::description::{Mapping2D, Projection};

/// What a texture may read of a surface hit (pbrt-v4's `TextureEvalContext`; plus `wo`
/// of its `MaterialEvalContext`, which `mix` hashes).
#[derive(Clone, Copy, Debug)]
pub struct TextureCtx {
    /// The point, in render space (world space moved to the camera: textures built
    /// for a scene hold their transforms from render space).
    pub p: Vec3A,
    /// Unit geometric normal (render and world space share their axes).
    pub n: Vec3A,
    /// Surface parameterisation.
    pub uv: Vec2,
    /// Unit direction towards the viewer (the ray's origin), world space.
    pub wo: Vec3A,
    /// Change of `p` from one pixel to the next in x and in y (render space), zero
    /// unless the scene filters a texture over a footprint.
    pub dpdx: Vec3A,
    /// See `dpdx`.
    pub dpdy: Vec3A,
    /// (∂u/∂x, ∂v/∂x), as `dpdx`.
    pub duvdx: Vec2,
    /// (∂u/∂y, ∂v/∂y), as `dpdx`.
    pub duvdy: Vec2,
}

impl TextureCtx {
    /// The context of `hit` seen from `wo` (render space, as the hit is).
    #[inline]
    pub fn of_hit(hit: &crate::geometry::SurfaceHit, wo: Vec3A) -> Self {
        Self {
            p: hit.p,
            n: hit.n,
            uv: hit.uv,
            wo,
            ..Self::at_uv(hit.uv)
        }
    }

    /// A context at `uv` only (tests, and lookups that have no point).
    pub fn at_uv(uv: Vec2) -> Self {
        Self {
            p: Vec3A::ZERO,
            n: Vec3A::Z,
            uv,
            wo: Vec3A::Z,
            dpdx: Vec3A::ZERO,
            dpdy: Vec3A::ZERO,
            duvdx: Vec2::ZERO,
            duvdy: Vec2::ZERO,
        }
    }

    /// The hit point in a texture's space.
    #[inline]
    pub fn point_in(&self, texture_from_world: &Mat4) -> Vec3 {
        texture_from_world.transform_point3(Vec3::from(self.p))
    }
}

/// `(s, t)` of `ctx` under `projection` with the texture's scales and offsets.
pub fn map_2d(
    projection: &Projection,
    [uscale, vscale, udelta, vdelta]: [f32; 4],
    ctx: &TextureCtx,
) -> Vec2 {
    match projection {
        Projection::Uv => Vec2::new(uscale * ctx.uv.x + udelta, vscale * ctx.uv.y + vdelta),
        Projection::Spherical { texture_from_world } => {
            let q = ctx.point_in(texture_from_world).normalize_or_zero();
            // θ from +z, φ about z in [0, 2π).
            let theta = q.z.clamp(-1.0, 1.0).acos();
            let mut phi = q.y.atan2(q.x);
            if phi < 0.0 {
                phi += std::f32::consts::TAU;
            }
            Vec2::new(
                theta * std::f32::consts::FRAC_1_PI,
                phi / std::f32::consts::TAU,
            )
        }
        Projection::Cylindrical { texture_from_world } => {
            let q = ctx.point_in(texture_from_world);
            Vec2::new(
                (std::f32::consts::PI + q.y.atan2(q.x)) / std::f32::consts::TAU,
                q.z,
            )
        }
        Projection::Planar {
            texture_from_world,
            v1,
            v2,
        } => {
            let q = ctx.point_in(texture_from_world);
            Vec2::new(udelta + q.dot(*v1), vdelta + q.dot(*v2))
        }
    }
}

/// `(s, t)` of `ctx` under `projection` (as [`map_2d`]) with its derivatives in x and
/// y, `(∂s/∂x, ∂t/∂x)` and `(∂s/∂y, ∂t/∂y)`, from the context's, as pbrt-v4's mappings
/// find them (its spherical mapping pairs s, the polar angle, with the azimuth's
/// derivative and t with the polar angle's; rayfarm follows, so that footprints agree).
/// Derivatives that are not finite (the axis of a spherical mapping) are 0.
pub fn map_2d_footprint(
    projection: &Projection,
    scales: [f32; 4],
    ctx: &TextureCtx,
) -> (Vec2, Vec2, Vec2) {
    let st = map_2d(projection, scales, ctx);
    let [uscale, vscale, ..] = scales;
    let through = |m: &Mat4, ds: &dyn Fn(Vec3) -> Vec3, dt: &dyn Fn(Vec3) -> Vec3| {
        let q = ctx.point_in(m);
        let (dx, dy) = (
            m.transform_vector3(Vec3::from(ctx.dpdx)),
            m.transform_vector3(Vec3::from(ctx.dpdy)),
        );
        let (gs, gt) = (ds(q), dt(q));
        (
            Vec2::new(gs.dot(dx), gt.dot(dx)),
            Vec2::new(gs.dot(dy), gt.dot(dy)),
        )
    };
    let azimuth =
        |q: Vec3| Vec3::new(-q.y, q.x, 0.0) / (std::f32::consts::TAU * (q.x * q.x + q.y * q.y));
    let (dx, dy) = match projection {
        Projection::Uv => (
            Vec2::new(uscale, vscale) * ctx.duvdx,
            Vec2::new(uscale, vscale) * ctx.duvdy,
        ),
        Projection::Spherical { texture_from_world } => {
            through(texture_from_world, &azimuth, &|q| {
                let rho2 = q.x * q.x + q.y * q.y;
                let rho = rho2.sqrt();
                Vec3::new(q.x * q.z / rho, q.y * q.z / rho, -rho)
                    / (std::f32::consts::PI * (rho2 + q.z * q.z))
            })
        }
        Projection::Cylindrical { texture_from_world } => {
            through(texture_from_world, &azimuth, &|_| Vec3::Z)
        }
        Projection::Planar {
            texture_from_world,
            v1,
            v2,
        } => through(texture_from_world, &|_| *v1, &|_| *v2),
    };
    let finite = |v: Vec2| Vec2::new(v.x, v.y).map(|c| if c.is_finite() { c } else { 0.0 });
    (st, finite(dx), finite(dy))
}

/// `(s, t)` of `ctx` under `m`.
#[inline]
pub fn map(m: &Mapping2D, ctx: &TextureCtx) -> Vec2 {
    map_2d(&m.projection, [m.uscale, m.vscale, m.udelta, m.vdelta], ctx)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(p: Vec3) -> TextureCtx {
        TextureCtx {
            p: p.into(),
            ..TextureCtx::at_uv(Vec2::new(0.25, 0.75))
        }
    }

    const ONE: [f32; 4] = [1.0, 1.0, 0.0, 0.0];

    #[test]
    fn uv_scales_then_offsets() {
        let st = map_2d(&Projection::Uv, [2.0, 4.0, 0.5, -1.0], &at(Vec3::ZERO));
        assert_eq!(st, Vec2::new(1.0, 2.0));
    }

    #[test]
    fn spherical_gives_polar_angle_over_pi_and_azimuth_over_two_pi() {
        let sph = Projection::Spherical {
            texture_from_world: Mat4::IDENTITY,
        };
        // +z: θ = 0; +x: θ = π/2, φ = 0; +y: φ = π/2; −y: φ = 3π/2.
        assert!((map_2d(&sph, ONE, &at(Vec3::Z * 3.0)) - Vec2::ZERO).length() < 1e-6);
        assert!((map_2d(&sph, ONE, &at(Vec3::X)) - Vec2::new(0.5, 0.0)).length() < 1e-6);
        assert!((map_2d(&sph, ONE, &at(Vec3::Y)) - Vec2::new(0.5, 0.25)).length() < 1e-6);
        assert!((map_2d(&sph, ONE, &at(-Vec3::Y)) - Vec2::new(0.5, 0.75)).length() < 1e-6);
        // The texture's CTM moves the centre: a sphere mapping about (0, 0, 5).
        let moved = Projection::Spherical {
            texture_from_world: Mat4::from_translation(Vec3::new(0.0, 0.0, 5.0)).inverse(),
        };
        let st = map_2d(&moved, ONE, &at(Vec3::new(0.0, 0.0, 4.0)));
        assert!((st - Vec2::new(1.0, 0.0)).length() < 1e-6, "{st}");
    }

    #[test]
    fn cylindrical_wraps_azimuth_from_minus_x_and_reads_height() {
        let cyl = Projection::Cylindrical {
            texture_from_world: Mat4::IDENTITY,
        };
        let st = map_2d(&cyl, ONE, &at(Vec3::new(1.0, 0.0, 0.3)));
        assert!((st - Vec2::new(0.5, 0.3)).length() < 1e-6, "{st}");
        let st = map_2d(&cyl, ONE, &at(Vec3::new(0.0, 2.0, -1.0)));
        assert!((st - Vec2::new(0.75, -1.0)).length() < 1e-6, "{st}");
    }

    #[test]
    fn planar_projects_on_its_axes_with_offsets_and_ignores_scales() {
        let pl = Projection::Planar {
            texture_from_world: Mat4::from_scale(Vec3::splat(2.0)),
            v1: Vec3::new(1.0, 0.0, 0.0),
            v2: Vec3::new(0.0, 0.0, 1.0),
        };
        let st = map_2d(&pl, [9.0, 9.0, 0.5, 0.25], &at(Vec3::new(1.0, 7.0, 3.0)));
        assert_eq!(st, Vec2::new(2.5, 6.25));
    }
}
