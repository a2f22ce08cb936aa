//! Light transport: unidirectional path tracing with next-event estimation, multiple
//! importance sampling (power heuristic) and Russian roulette, as pbrt-v4's
//! `PathIntegrator`, except that roulette starts at the scene's `rrdepth` (default 5) and
//! caps survival at 0.95, as Mitsuba 3's does: same expectation, less variance per sample.
//!
//! [`li_caustics`] is the same walk for `Integrator "causticpath"`, with the caustics from
//! a pass's caustic photon map instead of from the emission its paths happen to meet.
//!
//! Owns the estimator of radiance along one camera ray. Every random decision draws
//! from the [`PixelSampler`] in a fixed order of dimensions, so a path is a pure function
//! of (pixel, sample index, seed). It must not know about buckets or films.

use glam::Vec3A;

use crate::bsdf::{Bsdf, Frame};
use crate::description::Rgb;
use crate::geometry::{Ray, SurfaceHit, spawn_ray, spawn_ray_between};
use crate::light::LightSample;
use crate::photon::PhotonMap;
use crate::photon::gather::reflected_at;
use crate::sampler::PixelSampler;
use crate::scene::Scene;
use crate::spectrum::Channels;

/// Counters of one path, for figures (rays per second).
#[derive(Clone, Copy, Debug, Default)]
pub struct PathStats {
    /// Closest-hit rays traced.
    pub rays: u64,
    /// Shadow rays traced.
    pub shadow_rays: u64,
}

/// Highest survival probability Russian roulette grants (Mitsuba 3's): bounds the length of
/// paths in closed, bright scenes where the throughput never falls.
const RR_MAX_SURVIVAL: f32 = 0.95;

#[inline]
fn power_heuristic(f: f32, g: f32) -> f32 {
    let (f2, g2) = (f * f, g * g);
    if f2.is_infinite() {
        return 1.0;
    }
    if f2 + g2 == 0.0 { 0.0 } else { f2 / (f2 + g2) }
}

/// Where the previous scattering event happened, for MIS weights of emission found by BSDF sampling.
struct Vertex {
    p: Vec3A,
    /// Its shading normal (the light sampler's importance reads it).
    ns: Vec3A,
    /// Solid-angle pdf of the BSDF sample that left it.
    bsdf_pdf: f32,
    /// The sample was a delta lobe (emission counts fully).
    specular: bool,
}

/// What the path did since its last non-specular scattering, for `"causticpath"`.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Tail {
    /// Specular bounces only, since the camera.
    FromCamera,
    /// The last scattering was a non-delta BSDF sample.
    Diffuse,
    /// A non-delta sample, then one or more delta ones: emission met now is a caustic.
    Caustic,
}

/// Estimates the radiance arriving along `ray`, in the lanes `ch`.
pub fn li(
    scene: &Scene,
    ray: Ray,
    sampler: &mut PixelSampler,
    stats: &mut PathStats,
    ch: &Channels,
) -> Rgb {
    path(scene, ray, sampler, stats, None, ch)
}

/// `"causticpath"`'s estimate along `ray`: [`li`], except that at every non-specular
/// vertex the caustic map `caustics` adds the light arriving through specular bounces
/// from every light (those at infinity included), and emission that the path meets the
/// same way (a non-delta sample, then delta ones only), from a surface or escaping the
/// scene, is left out, since those photons carry it.
pub fn li_caustics(
    scene: &Scene,
    ray: Ray,
    sampler: &mut PixelSampler,
    caustics: &PhotonMap,
    stats: &mut PathStats,
) -> Rgb {
    path(scene, ray, sampler, stats, Some(caustics), &Channels::Rgb)
}

#[inline(always)]
fn path(
    scene: &Scene,
    mut ray: Ray,
    sampler: &mut PixelSampler,
    stats: &mut PathStats,
    caustics: Option<&PhotonMap>,
    ch: &Channels,
) -> Rgb {
    let mut tail = Tail::FromCamera;
    let mut l = Rgb::ZERO;
    let mut beta = Rgb::ONE;
    let mut eta_scale = 1.0f32;
    let mut depth = 0u32;
    let mut prev: Option<Vertex> = None;
    // Interfaces crossed without scattering: bounded so a pathological scene cannot loop forever.
    let mut skips = 0u32;
    loop {
        stats.rays += 1;
        let Some(mut hit) = scene.accel.intersect(&ray, f32::INFINITY) else {
            if caustics.is_some() && tail == Tail::Caustic {
                break; // A caustic from a light at infinity: the photons carry it.
            }
            for &i in &scene.infinite_lights {
                let light = &scene.lights[i as usize];
                let le = light.escaped(ray.o, ray.d, ch);
                l += beta
                    * le
                    * emission_weight(scene, &prev, i, |lt| {
                        // From the vertex that sampled the direction (as its light
                        // sample's pdf was), not an interface passed since.
                        lt.pdf_li(
                            prev.as_ref().map_or(ray.o, |v| v.p),
                            ray.d,
                            Vec3A::ZERO,
                            0.0,
                        )
                    });
            }
            break;
        };
        let wo = -ray.d;
        if let Some(first) = scene.shape_light[hit.shape as usize]
            && !(caustics.is_some() && tail == Tail::Caustic)
        {
            let index = first + hit.prim;
            let light = &scene.lights[index as usize];
            let le = crate::surface::alpha::emitted(scene, light, index, &hit, wo, ch);
            if le != Rgb::ZERO {
                let from = prev.as_ref().map_or(Vec3A::ZERO, |v| v.p);
                // From the previous scattering vertex, which interfaces may lie between.
                let dist = (hit.p - from).length();
                l += beta
                    * le
                    * emission_weight(scene, &prev, index, |lt| {
                        lt.pdf_li(from, ray.d, hit.n, dist)
                    });
            }
        }
        let material = &scene.materials[scene.shape_material[hit.shape as usize] as usize];
        scene.shade(material, &mut hit, wo);
        let Some(bsdf) = material.bsdf(&scene.texture_ctx(&hit, wo), &scene.textures, ch) else {
            skips += 1;
            if skips > 256 {
                break;
            }
            // Shadow rays stop at interfaces, so light sampling cannot reach what lies
            // behind one: emission found through it must count fully, as after a delta lobe.
            if let Some(v) = prev.as_mut() {
                v.specular = true;
            }
            ray = spawn_ray(hit.p, hit.p_error, hit.n, ray.d);
            continue;
        };
        if depth == scene.max_depth {
            break;
        }
        depth += 1;
        // pbrt-v4's frame follows ∂p/∂u; only an anisotropic lobe can tell.
        let frame = if bsdf.is_isotropic() {
            Frame::around(hit.ns)
        } else {
            Frame::new(hit.ns, hit.dpdu)
        };
        let wo_local = frame.to_local(wo);

        // Next-event estimation. Unused dimensions are skipped, not dropped, so that
        // every later one keeps its place.
        if bsdf.is_specular() {
            sampler.skip(2);
        } else {
            let u_light = sampler.get_1d();
            let u_light2 = sampler.get_2d();
            l += beta
                * sample_direct(
                    scene, &hit, &bsdf, &frame, wo_local, u_light, u_light2, stats, true, ch,
                );
            if let Some(map) = caustics {
                // A photon of b bounces makes a path of depth + b scattering events,
                // which maxdepth bounds as it bounds the paths that find emission.
                let max_bounces = scene.max_depth - depth;
                l += beta * reflected_at(map, &hit, &bsdf, &frame, wo_local, max_bounces);
            }
        }

        let uc = sampler.get_1d();
        let u = sampler.get_2d();
        let u_rr = if depth >= scene.rr_depth {
            sampler.get_1d()
        } else {
            sampler.skip(1);
            0.0
        };
        let Some(bs) = bsdf.sample(wo_local, uc, u) else {
            break;
        };
        let wi = frame.to_world(bs.wi);
        let cos = wi.dot(hit.ns).abs();
        beta *= bs.f * (cos / bs.pdf);
        if !beta.is_finite() || beta == Rgb::ZERO {
            break;
        }
        eta_scale *= bs.eta * bs.eta;
        tail = match (bs.specular, tail) {
            (false, _) => Tail::Diffuse,
            (true, Tail::FromCamera) => Tail::FromCamera,
            (true, _) => Tail::Caustic,
        };
        prev = Some(Vertex {
            p: hit.p,
            ns: hit.ns,
            bsdf_pdf: bs.pdf,
            specular: bs.specular,
        });
        ray = spawn_ray(hit.p, hit.p_error, hit.n, wi);

        // Russian roulette, as Mitsuba 3 plays it: from `rr_depth` on (pbrt-v4 starts at 2,
        // which ends most paths before the indirect light they carry has been sampled twice),
        // a path survives with probability equal to its throughput with the radiance scaling
        // of refraction taken out, capped so that none is certain to go on.
        if depth >= scene.rr_depth {
            let p = (beta * eta_scale).max_element().min(RR_MAX_SURVIVAL);
            if u_rr >= p {
                break;
            }
            beta /= p;
        }
    }
    l
}

/// MIS weight of emission from light `index` that the previous vertex's BSDF sample found.
fn emission_weight(
    scene: &Scene,
    prev: &Option<Vertex>,
    index: u32,
    light_pdf: impl Fn(&crate::light::Light) -> f32,
) -> f32 {
    match prev {
        None => 1.0,
        Some(v) if v.specular => 1.0,
        Some(v) => {
            let p_l =
                scene.chooser.pmf(v.p, v.ns, index) * light_pdf(&scene.lights[index as usize]);
            power_heuristic(v.bsdf_pdf, p_l)
        }
    }
}

/// Whether the shadow ray from `hit` to the light sample `ls` is blocked (unbounded
/// towards a light at infinity, else up to the light's point, both ends offset by
/// their error bounds).
fn occluded(scene: &Scene, hit: &SurfaceHit, ls: &LightSample) -> bool {
    if ls.at_infinity {
        scene
            .accel
            .occluded(&spawn_ray(hit.p, hit.p_error, hit.n, ls.wi), f32::INFINITY)
    } else {
        let (ray, t_max) = spawn_ray_between(hit.p, hit.p_error, hit.n, ls.p, ls.p_error, ls.n);
        scene.accel.occluded(&ray, t_max)
    }
}

/// One light sample's contribution at `hit`: a light chosen by `u_choose`, a point on
/// it by `u`, a shadow ray. With `mis` it is weighted by the power heuristic against
/// BSDF sampling (the path tracer counts emission met by BSDF samples too); without,
/// it stands alone (the photon gathers count that emission only after specular bounces).
#[allow(clippy::too_many_arguments)]
pub(crate) fn sample_direct(
    scene: &Scene,
    hit: &SurfaceHit,
    bsdf: &Bsdf,
    frame: &Frame,
    wo: Vec3A,
    u_choose: f32,
    u: glam::Vec2,
    stats: &mut PathStats,
    mis: bool,
    ch: &Channels,
) -> Rgb {
    let Some((index, pmf)) = scene.chooser.sample(hit.p, hit.ns, u_choose) else {
        return Rgb::ZERO;
    };
    let light = &scene.lights[index as usize];
    let Some(mut ls) = light.sample_li(hit.p, u, mis, ch) else {
        return Rgb::ZERO;
    };
    if ls.pdf <= 0.0 || ls.li == Rgb::ZERO {
        return Rgb::ZERO;
    }
    let cut = crate::surface::alpha::light_sample(scene, index, &mut ls, ch);
    if cut == crate::surface::alpha::SampleCut::Masked {
        return Rgb::ZERO;
    }
    let wi_local = frame.to_local(ls.wi);
    let f = bsdf.f(wo, wi_local) * ls.wi.dot(hit.ns).abs();
    if f == Rgb::ZERO {
        return Rgb::ZERO;
    }
    stats.shadow_rays += 1;
    if occluded(scene, hit, &ls) {
        return Rgb::ZERO;
    }
    let p_l = pmf * ls.pdf;
    let w = if !mis || light.is_delta() || cut == crate::surface::alpha::SampleCut::Alone {
        1.0
    } else {
        power_heuristic(p_l, bsdf.pdf(wo, wi_local))
    };
    f * ls.li * (w / p_l)
}
