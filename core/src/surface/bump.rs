//! pbrt-v4's bump mapping (`displacement`) and normal mapping (`normalmap`): the
//! shading normal and ∂p/∂u a material's BSDF is built around.
//!
//! Bump mapping moves the surface along its shading normal by a float texture d and
//! differentiates: ∂p'/∂u = ∂p/∂u + (∂d/∂u) ns + d ∂n/∂u, likewise in v, with ∂d/∂u a
//! forward difference over half the hit's footprint in u (and v), as pbrt-v4 steps
//! (the footprint from pbrt-v4's approximate ray differentials, [`crate::differentials`]),
//! or 0.0005, pbrt-v4's step where the footprint is empty.
//! Normal mapping reads a tangent-space normal (RGB in [0, 1] → [−1, 1]) from an image at
//! (u, 1 − v), in the frame x = ∂p/∂u, z = ns, and makes ∂p/∂u, ∂p/∂v orthogonal to it.
//! Either way the new normal is ∂p'/∂u × ∂p'/∂v, turned to the geometric normal's side.
//! The geometric normal, and so every spawned ray, is unchanged. It must not build BSDFs.

use glam::{Vec2, Vec3A};

use crate::description::{FloatTexture, RgbTexture};
use crate::geometry::{Accel, SurfaceHit};
use crate::material::Material;
use crate::texture::{Texture, TextureCtx, eval, eval_float};

/// pbrt-v4's finite-difference step in u and v without ray differentials.
pub const BUMP_DELTA: f32 = 0.0005;

/// A material and the map that perturbs its shading normal.
#[derive(Clone, Debug)]
pub struct Bumped {
    /// The material whose BSDF is built.
    pub material: Material,
    /// The displacement (unused when there is a normal map).
    displacement: Option<FloatTexture>,
    /// Texture index of the normal map (a linear RGB image texture).
    normal_map: Option<u32>,
}

impl Bumped {
    /// `material` under `displacement` or `normal_map` (the map wins, as in pbrt-v4).
    pub fn material(
        material: Material,
        displacement: Option<FloatTexture>,
        normal_map: Option<u32>,
    ) -> Material {
        Material::Bumped(Box::new(Bumped {
            material,
            displacement,
            normal_map,
        }))
    }

    /// `hit` with the perturbed shading normal and ∂p/∂u; `hit` as it is where the map
    /// gives no usable normal.
    pub fn perturb(
        &self,
        accel: &Accel,
        textures: &[Texture],
        hit: SurfaceHit,
        ctx: &TextureCtx,
    ) -> SurfaceHit {
        let part = accel.partials(&hit);
        let ctx = *ctx;
        let (dpdu, dpdv) = if let Some(map) = self.normal_map {
            let c = eval(&RgbTexture::Texture(map), &ctx, textures);
            let local = (Vec3A::from(c) * 2.0 - Vec3A::ONE).normalize_or_zero();
            let x = part.dpdu.normalize_or_zero();
            let z = hit.ns;
            let y = z.cross(x);
            let n = (x * local.x + y * local.y + z * local.z).normalize_or_zero();
            let along = (part.dpdu - part.dpdu.dot(n) * n).normalize_or_zero();
            let dpdu = along * part.dpdu.length();
            let dpdv = n.cross(dpdu).normalize_or_zero() * part.dpdv.length();
            (dpdu, dpdv)
        } else if let Some(d) = &self.displacement {
            let at = |dp: Vec3A, duv: Vec2| {
                let shifted = TextureCtx {
                    p: hit.p + dp,
                    uv: hit.uv + duv,
                    ..ctx
                };
                eval_float(d, &shifted, textures)
            };
            // pbrt-v4: half the footprint's extent in u and in v, the fixed step without one.
            let step = |a: f32, b: f32| {
                let d = 0.5 * (a.abs() + b.abs());
                if d > 0.0 && d.is_finite() {
                    d
                } else {
                    BUMP_DELTA
                }
            };
            let du = step(ctx.duvdx.x, ctx.duvdy.x);
            let dv = step(ctx.duvdx.y, ctx.duvdy.y);
            let u_displace = at(du * part.dpdu, Vec2::new(du, 0.0));
            let v_displace = at(dv * part.dpdv, Vec2::new(0.0, dv));
            let displace = eval_float(d, &ctx, textures);
            (
                part.dpdu + (u_displace - displace) / du * hit.ns + displace * part.dndu,
                part.dpdv + (v_displace - displace) / dv * hit.ns + displace * part.dndv,
            )
        } else {
            return hit;
        };
        let mut ns = dpdu.cross(dpdv).normalize_or_zero();
        let t = dpdu.normalize_or_zero();
        if ns == Vec3A::ZERO || !ns.is_finite() || t == Vec3A::ZERO || !t.is_finite() {
            return hit;
        }
        if ns.dot(hit.n) < 0.0 {
            ns = -ns;
        }
        SurfaceHit { ns, dpdu: t, ..hit }
    }
}

/// Whether `m` (or a material a `mix` in it may pick) is bump or normal mapped.
pub fn has_map(m: &Material) -> bool {
    match m {
        Material::Bumped(_) => true,
        Material::Mix(x) => x.materials.iter().any(has_map),
        _ => false,
    }
}

/// `hit` with the shading normal and ∂p/∂u of `material` there: a bump or normal map's
/// when `material` (or the one a `mix` picks, by the choice [`Material::bsdf`] makes)
/// has one, else `hit` itself.
#[inline]
pub fn shade(
    material: &Material,
    accel: &Accel,
    textures: &[Texture],
    hit: SurfaceHit,
    ctx: &TextureCtx,
) -> SurfaceHit {
    let mut m = material;
    while let Material::Mix(x) = m {
        m = x.choose(ctx, textures);
    }
    match m {
        Material::Bumped(b) => b.perturb(accel, textures, hit, ctx),
        _ => hit,
    }
}
