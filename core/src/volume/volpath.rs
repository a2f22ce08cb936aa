//! `Integrator "volpath"`: unidirectional path tracing through participating media, as
//! pbrt-v4's `VolPathIntegrator`: delta tracking against each medium's majorant for the
//! path's distances (absorption ends it, scattering samples the phase function, null
//! collisions go on), next-event estimation at surfaces and in media whose shadow rays
//! pass interfaces and ratio-track transmittance, emission of media (`Le`), and MIS by
//! pbrt-v4's spectral ratios `r_u`, `r_l` over the path's three lanes (wavelengths in
//! spectral transport, RGB channels in RGB transport, where the hero lane is drawn per
//! path so that every channel's scattering is sampled). Russian roulette is the path
//! tracer's (from `rrdepth`, capped at 0.95).
//!
//! Owns the estimator of one camera ray in a scene with media. Its draws are sampler
//! dimensions in a fixed order per event, and a hash-seeded [`Rng`] per medium segment
//! seeded from them, so a path is a pure function of (pixel, sample index, seed). It
//! must not be reached by a scene without media ([`super::SceneMedia`] is then `None`
//! and [`crate::integrator::li`] renders it).

use glam::Vec3A;

use super::tracking::{Rng, Transmittance, average, lane, sample_majorant};
use super::{SceneMedia, phase};
use crate::bsdf::{Bsdf, Frame};
use crate::description::Rgb;
use crate::geometry::{Ray, SurfaceHit, spawn_ray, spawn_ray_between};
use crate::integrator::PathStats;
use crate::light::LightSample;
use crate::material::Material;
use crate::sampler::PixelSampler;
use crate::scene::Scene;
use crate::spectrum::Channels;

/// Highest survival probability Russian roulette grants (as the path tracer's).
const RR_MAX_SURVIVAL: f32 = 0.95;
/// Interfaces a path or a shadow ray may cross without scattering.
const MAX_SKIPS: u32 = 256;

/// Where a path scattered: on a surface (its BSDF) or in a medium (its phase function).
enum Scatter<'a> {
    Surface {
        hit: &'a SurfaceHit,
        bsdf: &'a Bsdf,
        frame: &'a Frame,
        wo: Vec3A,
    },
    Medium {
        p: Vec3A,
        wo: Vec3A,
        g: f32,
    },
}

/// The last scattering vertex, for the light pdf of emission found by the path.
#[derive(Clone, Copy)]
struct Prev {
    p: Vec3A,
    /// Its shading normal (zero in a medium), for the light sampler's importance.
    n: Vec3A,
}

/// What the path carries between events.
struct State {
    l: Rgb,
    beta: Rgb,
    r_u: Rgb,
    r_l: Rgb,
    specular: bool,
    prev: Option<Prev>,
    depth: u32,
    hero: usize,
}

/// Estimates the radiance arriving along `ray` in a scene with media, in the lanes `ch`.
pub fn li(
    scene: &Scene,
    media: &SceneMedia,
    mut ray: Ray,
    sampler: &mut PixelSampler,
    stats: &mut PathStats,
    ch: &Channels,
) -> Rgb {
    // Spectral lanes are symmetric (their wavelengths are stratified around a random
    // one); RGB lanes are not, so the hero channel is drawn.
    let hero = match ch {
        Channels::Rgb => ((sampler.get_1d() * 3.0) as usize).min(2),
        Channels::Spectral(_) => 0,
    };
    let mut s = State {
        l: Rgb::ZERO,
        beta: Rgb::ONE,
        r_u: Rgb::ONE,
        r_l: Rgb::ONE,
        specular: false,
        prev: None,
        depth: 0,
        hero,
    };
    let mut medium = media.camera;
    let mut eta_scale = 1.0f32;
    let mut skips = 0u32;
    loop {
        stats.rays += 1;
        let hit = scene.accel.intersect(&ray, f32::INFINITY);
        if let Some(m) = medium {
            let len = ray.d.length();
            let dir = ray.d / len;
            let length = hit.as_ref().map_or(f32::INFINITY, |h| h.t * len);
            let mut rng = Rng::from_floats(&[sampler.get_1d()], &[sampler.get_1d()]);
            let u = sampler.get_1d();
            let medium_ref = &media.media[m as usize];
            let base = medium_ref.base(ch);
            let emits = medium_ref.emits;
            let (mut scattered, mut terminated) = (None, false);
            let walk = |t, sigma_maj: Rgb, t_maj: Rgb, rng: &mut Rng| {
                let p = ray.o + dir * t;
                let mp = medium_ref.point(p, &base, ch);
                let (sigma_a, sigma_s) = (mp.sigma_a, mp.sigma_s);
                let h = lane(sigma_maj, hero) * lane(t_maj, hero);
                if emits && s.depth < scene.max_depth && mp.le != Rgb::ZERO {
                    let r_e = s.r_u * sigma_maj * t_maj / h;
                    if r_e != Rgb::ZERO {
                        s.l += s.beta * t_maj / h * sigma_a * mp.le / average(r_e);
                    }
                }
                let p_absorb = lane(sigma_a, hero) / lane(sigma_maj, hero);
                let p_scatter = lane(sigma_s, hero) / lane(sigma_maj, hero);
                let um = rng.uniform();
                if um < p_absorb {
                    terminated = true;
                    return false;
                }
                if um < p_absorb + p_scatter {
                    if s.depth >= scene.max_depth {
                        terminated = true;
                        return false;
                    }
                    s.depth += 1;
                    let pdf = lane(t_maj, hero) * lane(sigma_s, hero);
                    s.beta *= t_maj * sigma_s / pdf;
                    s.r_u *= t_maj * sigma_s / pdf;
                    scattered = Some(p);
                    return false;
                }
                // A null collision (in a homogeneous medium, only by rounding).
                let sigma_n = (sigma_maj - sigma_a - sigma_s).max(Rgb::ZERO);
                let pdf = lane(t_maj, hero) * lane(sigma_n, hero);
                if pdf == 0.0 {
                    s.beta = Rgb::ZERO;
                } else {
                    s.beta *= t_maj * sigma_n / pdf;
                    s.r_u *= t_maj * sigma_n / pdf;
                    s.r_l *= t_maj * sigma_maj / pdf;
                }
                s.beta != Rgb::ZERO && s.r_u != Rgb::ZERO
            };
            let segments = medium_ref.majorants(ray.o, dir, length, &base);
            let t_maj = sample_majorant(segments, hero, u, &mut rng, walk);
            if terminated || s.beta == Rgb::ZERO || s.r_u == Rgb::ZERO {
                return s.l;
            }
            if let Some(p) = scattered {
                if s.beta.is_finite() && s.r_u.is_finite() {
                    let wo = -dir;
                    let g = medium_ref.g;
                    s.l += sample_ld(
                        scene,
                        media,
                        &Scatter::Medium { p, wo, g },
                        Some(m),
                        &s,
                        sampler,
                        stats,
                        ch,
                    );
                    let (wi, pdf) = phase::sample(wo, g, sampler.get_2d());
                    // Exact sampling: p / pdf = 1.
                    s.r_l = s.r_u / pdf;
                    s.prev = Some(Prev { p, n: Vec3A::ZERO });
                    s.specular = false;
                    ray = Ray { o: p, d: wi };
                    let u_rr = sampler.get_1d();
                    if !roulette(&mut s, scene, eta_scale, u_rr) {
                        return s.l;
                    }
                    continue;
                }
                return s.l;
            }
            let h = lane(t_maj, hero);
            if h <= 0.0 {
                return s.l;
            }
            s.beta *= t_maj / h;
            s.r_u *= t_maj / h;
            s.r_l *= t_maj / h;
        }
        let Some(mut hit) = hit else {
            escaped(scene, &ray, &mut s, ch);
            break;
        };
        let wo = -ray.d.normalize();
        if let Some(first) = scene.shape_light[hit.shape as usize] {
            let index = first + hit.prim;
            let light = &scene.lights[index as usize];
            let le = crate::surface::alpha::emitted(scene, light, index, &hit, wo, ch);
            if le != Rgb::ZERO {
                if s.depth == 0 || s.specular {
                    s.l += s.beta * le / average(s.r_u);
                } else {
                    let (from, from_n) = s.prev.map_or((Vec3A::ZERO, Vec3A::ZERO), |v| (v.p, v.n));
                    let dist = (hit.p - from).length();
                    let p_l = scene.chooser.pmf(from, from_n, index)
                        * light.pdf_li(from, -wo, hit.n, dist);
                    let r_l = s.r_l * p_l;
                    s.l += s.beta * le / average(s.r_u + r_l);
                }
            }
        }
        let material = &scene.materials[scene.shape_material[hit.shape as usize] as usize];
        scene.shade(material, &mut hit, wo);
        let Some(bsdf) = material.bsdf(&scene.texture_ctx(&hit, wo), &scene.textures, ch) else {
            skips += 1;
            if skips > MAX_SKIPS {
                break;
            }
            medium = media.after(hit.shape, medium, hit.n, -wo);
            ray = spawn_ray(hit.p, hit.p_error, hit.n, -wo);
            continue;
        };
        if s.depth == scene.max_depth {
            break;
        }
        s.depth += 1;
        let frame = if bsdf.is_isotropic() {
            Frame::around(hit.ns)
        } else {
            Frame::new(hit.ns, hit.dpdu)
        };
        let wo_local = frame.to_local(wo);
        if bsdf.is_specular() {
            sampler.skip(2);
        } else {
            let surface = Scatter::Surface {
                hit: &hit,
                bsdf: &bsdf,
                frame: &frame,
                wo: wo_local,
            };
            s.l += sample_ld(scene, media, &surface, medium, &s, sampler, stats, ch);
        }
        let uc = sampler.get_1d();
        let u = sampler.get_2d();
        let u_rr = sampler.get_1d();
        let Some(bs) = bsdf.sample(wo_local, uc, u) else {
            break;
        };
        let wi = frame.to_world(bs.wi);
        s.beta *= bs.f * (wi.dot(hit.ns).abs() / bs.pdf);
        if !s.beta.is_finite() || s.beta == Rgb::ZERO {
            break;
        }
        s.r_l = s.r_u / bs.pdf;
        s.specular = bs.specular;
        eta_scale *= bs.eta * bs.eta;
        s.prev = Some(Prev {
            p: hit.p,
            n: hit.ns,
        });
        medium = media.after(hit.shape, medium, hit.n, wi);
        ray = spawn_ray(hit.p, hit.p_error, hit.n, wi);
        if !roulette(&mut s, scene, eta_scale, u_rr) {
            break;
        }
    }
    s.l
}

/// Russian roulette from `rr_depth` on, on the throughput over the path's pdf ratios
/// with refraction's scaling taken out; false when the path ends.
fn roulette(s: &mut State, scene: &Scene, eta_scale: f32, u: f32) -> bool {
    if s.depth < scene.rr_depth {
        return true;
    }
    let p = (s.beta * eta_scale / average(s.r_u))
        .max_element()
        .min(RR_MAX_SURVIVAL);
    if u >= p {
        return false;
    }
    s.beta /= p;
    true
}

/// A ray that left the scene: the lights at infinity, weighted against light sampling.
fn escaped(scene: &Scene, ray: &Ray, s: &mut State, ch: &Channels) {
    let d = ray.d.normalize();
    for &i in &scene.infinite_lights {
        let light = &scene.lights[i as usize];
        let le = light.escaped(ray.o, d, ch);
        if s.depth == 0 || s.specular {
            s.l += s.beta * le / average(s.r_u);
        } else {
            let (from, from_n) = s.prev.map_or((Vec3A::ZERO, Vec3A::ZERO), |v| (v.p, v.n));
            let p_l = scene.chooser.pmf(from, from_n, i) * light.pdf_li(from, d, Vec3A::ZERO, 0.0);
            s.l += s.beta * le / average(s.r_u + s.r_l * p_l);
        }
    }
}

/// One light sample's contribution at a scattering vertex: a light, a point on it, and
/// a shadow ray that passes interfaces and ratio-tracks the media on its way (the
/// medium it starts in: `medium` for a medium vertex, the side it leaves to for a
/// surface), weighted by the spectral MIS ratios against the path's own sampling.
#[allow(clippy::too_many_arguments)]
fn sample_ld(
    scene: &Scene,
    media: &SceneMedia,
    at: &Scatter,
    medium: Option<u32>,
    s: &State,
    sampler: &mut PixelSampler,
    stats: &mut PathStats,
    ch: &Channels,
) -> Rgb {
    let u_choose = sampler.get_1d();
    let u = sampler.get_2d();
    let (p, n) = match at {
        Scatter::Surface { hit, .. } => (hit.p, hit.ns),
        Scatter::Medium { p, .. } => (*p, Vec3A::ZERO),
    };
    let Some((index, pmf)) = scene.chooser.sample(p, n, u_choose) else {
        return Rgb::ZERO;
    };
    let light = &scene.lights[index as usize];
    let Some(mut ls) = light.sample_li(p, u, true, ch) else {
        return Rgb::ZERO;
    };
    if ls.pdf <= 0.0 || ls.li == Rgb::ZERO {
        return Rgb::ZERO;
    }
    let cut = crate::surface::alpha::light_sample(scene, index, &mut ls, ch);
    if cut == crate::surface::alpha::SampleCut::Masked {
        return Rgb::ZERO;
    }
    let (f, scatter_pdf, start) = match at {
        Scatter::Surface {
            hit,
            bsdf,
            frame,
            wo,
        } => {
            let wi = frame.to_local(ls.wi);
            let f = bsdf.f(*wo, wi) * ls.wi.dot(hit.ns).abs();
            let origin = (hit.p, hit.p_error, hit.n);
            let m = media.after(hit.shape, medium, hit.n, ls.wi);
            (f, bsdf.pdf(*wo, wi), (origin, m))
        }
        Scatter::Medium { p, wo, g } => {
            let v = phase::p(*wo, ls.wi, *g);
            (Rgb::splat(v), v, ((*p, Vec3A::ZERO, Vec3A::ZERO), medium))
        }
    };
    if f == Rgb::ZERO {
        return Rgb::ZERO;
    }
    let Some(tr) = shadow(scene, media, start.0, start.1, &ls, s.hero, stats, ch) else {
        return Rgb::ZERO;
    };
    let p_l = pmf * ls.pdf;
    let r_l = tr.r_l * s.r_u * p_l;
    let r_u = tr.r_u * s.r_u * scatter_pdf;
    let alone = light.is_delta() || cut == crate::surface::alpha::SampleCut::Alone;
    let denom = if alone {
        average(r_l)
    } else {
        average(r_l + r_u)
    };
    s.beta * f * tr.t_ray * ls.li / denom
}

/// Traces the shadow ray from `origin` (point, error bound, normal; zero for a point in
/// a medium) to the light sample `ls` through interfaces: `None` where a surface with a
/// material blocks it or the transmittance estimate is zero.
#[allow(clippy::too_many_arguments)]
fn shadow(
    scene: &Scene,
    media: &SceneMedia,
    origin: (Vec3A, Vec3A, Vec3A),
    mut medium: Option<u32>,
    ls: &LightSample,
    hero: usize,
    stats: &mut PathStats,
    ch: &Channels,
) -> Option<Transmittance> {
    let (mut p, mut e, mut n) = origin;
    let mut tr = Transmittance::ONE;
    let mut rng: Option<Rng> = None;
    for _ in 0..MAX_SKIPS {
        let (ray, t_max) = if ls.at_infinity {
            (spawn_ray(p, e, n, ls.wi), f32::INFINITY)
        } else {
            spawn_ray_between(p, e, n, ls.p, ls.p_error, ls.n)
        };
        stats.shadow_rays += 1;
        let hit = scene.accel.intersect(&ray, t_max);
        if let Some(h) = &hit {
            let material = &scene.materials[scene.shape_material[h.shape as usize] as usize];
            if !matches!(material, Material::Interface) {
                return None;
            }
        }
        if let Some(m) = medium {
            let len = ray.d.length();
            let length = hit.as_ref().map_or(t_max, |h| h.t) * len;
            let rng =
                rng.get_or_insert_with(|| Rng::from_floats(&ray.o.to_array(), &ray.d.to_array()));
            let medium = &media.media[m as usize];
            let base = medium.base(ch);
            let dir = ray.d / len;
            let segments = medium.majorants(ray.o, dir, length, &base);
            let alive = tr.track(segments, hero, rng, |t| {
                let mp = medium.point(ray.o + dir * t, &base, ch);
                (mp.sigma_a, mp.sigma_s)
            });
            if !alive {
                return None;
            }
        }
        let Some(h) = hit else {
            return Some(tr);
        };
        medium = media.after(h.shape, medium, h.n, ray.d);
        (p, e, n) = (h.p, h.p_error, h.n);
    }
    None
}
