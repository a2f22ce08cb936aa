//! The camera side of photon mapping: radiance along a camera ray from a pass's maps.
//!
//! Owns the two estimators. [`li_progressive`] (pbrt-v4's SPPM camera pass): follow
//! specular bounces to the first non-specular surface, add emission seen directly or
//! through specular chains, direct light by light sampling at every non-specular vertex,
//! and there the density estimate of the pass's photons (all but the direct ones, which
//! light sampling already counts). [`li_final_gather`] (Jensen): the same direct light,
//! caustics from the caustic map, and indirect light from one gather ray whose first
//! non-specular hit reads the global map.
//!
//! Every light shoots photons, those at infinity included ([`super::infinite`]), so
//! each light path is counted once: emission (or sky) seen from the camera directly or
//! through specular bounces by the camera walk; light arriving straight from a light at
//! the first non-specular vertex by light sampling (SPPM leaves the direct photons out,
//! the final gather ray ignores the emission and sky it meets); all else by photons.
//! Every number comes from the [`PixelSampler`] in a fixed order. It must not shoot
//! photons or know about buckets.

use glam::Vec3A;

use super::PassMaps;
use crate::bsdf::{Bsdf, Frame};
use crate::description::Rgb;
use crate::geometry::{Ray, SurfaceHit, spawn_ray};
use crate::integrator::{PathStats, sample_direct};
use crate::sampler::PixelSampler;
use crate::scene::Scene;
use crate::spectrum::Channels;

/// Interfaces a ray may cross without scattering before it is given up.
const MAX_SKIPS: u32 = 256;

/// A camera ray's first non-specular hit, and what it gathered on the way.
struct Visible {
    hit: SurfaceHit,
    bsdf: Bsdf,
    frame: Frame,
    /// Outgoing direction, local.
    wo: Vec3A,
    /// Throughput from the camera to the hit.
    beta: Rgb,
}

/// Follows `ray` through specular bounces. Adds to `l` emission seen directly or through
/// specular chains. Returns the first non-specular hit, or `None` if the path ended.
fn walk_to_diffuse(
    scene: &Scene,
    mut ray: Ray,
    sampler: &mut PixelSampler,
    stats: &mut PathStats,
    l: &mut Rgb,
) -> Option<Visible> {
    let mut beta = Rgb::ONE;
    let mut skips = 0u32;
    let mut depth = 0u32;
    loop {
        stats.rays += 1;
        let Some(mut hit) = scene.accel.intersect(&ray, f32::INFINITY) else {
            for &i in &scene.infinite_lights {
                *l += beta * scene.lights[i as usize].escaped(ray.o, ray.d, &Channels::Rgb);
            }
            return None;
        };
        let wo = -ray.d;
        if let Some(first) = scene.shape_light[hit.shape as usize] {
            let index = first + hit.prim;
            let light = &scene.lights[index as usize];
            *l += beta
                * crate::surface::alpha::emitted(scene, light, index, &hit, wo, &Channels::Rgb);
        }
        let material = &scene.materials[scene.shape_material[hit.shape as usize] as usize];
        scene.shade(material, &mut hit, wo);
        let Some(bsdf) = material.bsdf(
            &scene.texture_ctx(&hit, wo),
            &scene.textures,
            &Channels::Rgb,
        ) else {
            skips += 1;
            if skips > MAX_SKIPS {
                return None;
            }
            ray = spawn_ray(hit.p, hit.p_error, hit.n, ray.d);
            continue;
        };
        if depth == scene.max_depth {
            return None;
        }
        depth += 1;
        let frame = Frame::new(hit.ns, hit.dpdu);
        let wo_local = frame.to_local(wo);
        if !bsdf.is_specular() {
            return Some(Visible {
                hit,
                bsdf,
                frame,
                wo: wo_local,
                beta,
            });
        }
        let uc = sampler.get_1d();
        let u = sampler.get_2d();
        let bs = bsdf.sample(wo_local, uc, u)?;
        let wi = frame.to_world(bs.wi);
        beta *= bs.f * (wi.dot(hit.ns).abs() / bs.pdf);
        if !beta.is_finite() || beta == Rgb::ZERO {
            return None;
        }
        ray = spawn_ray(hit.p, hit.p_error, hit.n, wi);
    }
}

/// Walks `ray` to its first non-specular hit and adds direct light there by light
/// sampling: the radiance so far, and the hit (`None` if the path ended before one).
fn direct_at_first_diffuse(
    scene: &Scene,
    ray: Ray,
    sampler: &mut PixelSampler,
    stats: &mut PathStats,
) -> (Rgb, Option<Visible>) {
    let mut l = Rgb::ZERO;
    let Some(v) = walk_to_diffuse(scene, ray, sampler, stats, &mut l) else {
        return (l, None);
    };
    let (u1, u2) = (sampler.get_1d(), sampler.get_2d());
    l += v.beta
        * sample_direct(
            scene,
            &v.hit,
            &v.bsdf,
            &v.frame,
            v.wo,
            u1,
            u2,
            stats,
            false,
            &Channels::Rgb,
        );
    (l, Some(v))
}

/// Probabilistic progressive photon mapping's estimate along `ray` for the pass of `maps`.
pub fn li_progressive(
    scene: &Scene,
    ray: Ray,
    sampler: &mut PixelSampler,
    maps: &PassMaps,
    stats: &mut PathStats,
) -> Rgb {
    let (mut l, v) = direct_at_first_diffuse(scene, ray, sampler, stats);
    let Some(v) = v else {
        return l;
    };
    l += v.beta * reflected(&maps.global, &v);
    l
}

/// Jensen's estimate along `ray`: direct light by light sampling, caustics from the caustic
/// map, everything else from one final-gather ray that reads the global map.
pub fn li_final_gather(
    scene: &Scene,
    ray: Ray,
    sampler: &mut PixelSampler,
    maps: &PassMaps,
    stats: &mut PathStats,
) -> Rgb {
    let (mut l, v) = direct_at_first_diffuse(scene, ray, sampler, stats);
    let Some(v) = v else {
        return l;
    };
    if let Some(caustic) = &maps.caustic {
        l += v.beta * reflected(caustic, &v);
    }
    // The gather ray: a BSDF sample, through specular surfaces, to a non-specular hit,
    // whose outgoing radiance the global map estimates. Emission and sky it meets are not
    // counted: light sampling (seen directly) and the caustic map (through specular) hold
    // them.
    let uc = sampler.get_1d();
    let u = sampler.get_2d();
    let Some(bs) = v.bsdf.sample(v.wo, uc, u) else {
        return l;
    };
    let wi = v.frame.to_world(bs.wi);
    let beta = v.beta * bs.f * (wi.dot(v.hit.ns).abs() / bs.pdf);
    if !beta.is_finite() || beta == Rgb::ZERO {
        return l;
    }
    let gather = spawn_ray(v.hit.p, v.hit.p_error, v.hit.n, wi);
    let mut ignored = Rgb::ZERO;
    if let Some(g) = walk_to_diffuse(scene, gather, sampler, stats, &mut ignored) {
        l += beta * g.beta * reflected(&maps.global, &g);
    }
    l
}

/// The map's estimate of radiance reflected towards `v.wo` at `v`'s hit. Photons of any
/// number of bounces count: like pbrt-v4's SPPM, `maxdepth` bounds the camera path and
/// each photon path apart.
fn reflected(map: &super::PhotonMap, v: &Visible) -> Rgb {
    reflected_at(map, &v.hit, &v.bsdf, &v.frame, v.wo, u32::MAX)
}

/// The map's estimate of radiance reflected towards `wo` (local to `frame`) at `hit`,
/// from photons of at most `max_bounces` bounces. Photons arriving from behind the
/// surface (its geometric normal) do not count.
pub(crate) fn reflected_at(
    map: &super::PhotonMap,
    hit: &SurfaceHit,
    bsdf: &Bsdf,
    frame: &Frame,
    wo: Vec3A,
    max_bounces: u32,
) -> Rgb {
    let side = frame.to_world(wo).dot(hit.n).signum();
    map.estimate(hit.p, |ph| {
        if ph.wi.dot(hit.n) * side <= 0.0 || ph.bounces > max_bounces {
            return Rgb::ZERO;
        }
        bsdf.f(wo, frame.to_local(ph.wi))
    })
}
