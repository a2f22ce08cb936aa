//! Shooting photons: from the lights, through the scene's BSDFs, onto non-specular surfaces.
//! For a caustic map only (`"causticpath"`), a walk stores only caustic photons and ends
//! with its first non-specular scattering, and leaves its light aimed at the shapes where
//! a caustic can begin ([`super::aim`]).
//!
//! Owns photon emission (a point and direction on a light chosen by power; lights at
//! infinity send theirs through [`super::infinite`]) and the
//! random walk that follows, in importance transport (the radiance scaling of refraction
//! undone). Photon `i` of pass `k` draws every number from a Sobol' sampler positioned
//! at (pass `k`, index `i`, the scene's seed): it is a pure function of those three, so
//! any split of a pass's index range, shot anywhere, gives the same photons in the same
//! order. It must not build maps or touch the film.

use std::f32::consts::PI;
use std::ops::Range;

use glam::{Vec2, Vec3A};

use super::record::Photon;
use super::{aim, infinite};
use crate::bsdf::{Frame, cosine_hemisphere};
use crate::description::{Rgb, SamplerKind};
use crate::geometry::{Ray, spawn_ray};
use crate::light::{Light, uniform_cone, uniform_sphere, uniform_triangle};
use crate::sampler::PixelSampler;
use crate::scene::Scene;
use crate::spectrum::Channels;

/// Salt on the seed for photon samples, so they never repeat a camera sample's numbers.
const PHOTON_SALT: u64 = 0x5048_4f54_4f4e_5321;
/// Pseudo-row of the photon sampler: camera pixels never reach it.
const PHOTON_ROW: u32 = u32::MAX;

/// Counters of a photon bucket, for figures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ShootStats {
    /// Photon paths started (the bucket's index count).
    pub emitted: u64,
    /// Photons stored (landings on non-specular surfaces).
    pub stored: u64,
    /// Closest-hit rays traced.
    pub rays: u64,
}

impl ShootStats {
    /// Adds another bucket's counters.
    pub fn add(&mut self, o: &ShootStats) {
        self.emitted += o.emitted;
        self.stored += o.stored;
        self.rays += o.rays;
    }
}

/// Shoots photons `range` of `pass`, appending their landings to `out` in index order.
pub fn shoot(scene: &Scene, pass: u32, range: Range<u32>, out: &mut Vec<Photon>) -> ShootStats {
    let mut stats = ShootStats::default();
    // A caustic map needs a photon only while its path has been specular since the light,
    // so one is aimed at where that can begin, and its walk ends when it stops.
    let caustics_only = scene
        .photon_setup()
        .is_some_and(|s| s.method == super::Method::CausticPath);
    for index in range {
        stats.emitted += 1;
        trace(scene, pass, index, caustics_only, out, &mut stats);
    }
    stats
}

/// Shoots the whole of `pass` (`photons` paths) on `threads` threads; the photons come
/// back in index order, as one [`shoot`] of the whole range would give them.
pub fn shoot_pass(
    scene: &Scene,
    pass: u32,
    photons: u32,
    threads: usize,
) -> (Vec<Photon>, ShootStats) {
    let chunks = split_range(0..photons, (threads.max(1) * 4) as u32);
    let mut results: Vec<(Vec<Photon>, ShootStats)> = vec![Default::default(); chunks.len()];
    let next = std::sync::atomic::AtomicUsize::new(0);
    let slots: Vec<std::sync::Mutex<&mut (Vec<Photon>, ShootStats)>> =
        results.iter_mut().map(std::sync::Mutex::new).collect();
    std::thread::scope(|s| {
        for _ in 0..threads.max(1).min(chunks.len().max(1)) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(r) = chunks.get(i) else { break };
                    let mut out = Vec::new();
                    let st = shoot(scene, pass, r.clone(), &mut out);
                    let mut slot = slots[i].lock().unwrap_or_else(|e| e.into_inner());
                    **slot = (out, st);
                }
            });
        }
    });
    drop(slots);
    let mut all = Vec::with_capacity(results.iter().map(|r| r.0.len()).sum());
    let mut stats = ShootStats::default();
    for (p, st) in results {
        all.extend(p);
        stats.add(&st);
    }
    (all, stats)
}

/// `range` cut into at most `n` contiguous, non-empty pieces of near-equal length.
pub fn split_range(range: Range<u32>, n: u32) -> Vec<Range<u32>> {
    let len = range.end.saturating_sub(range.start) as u64;
    let n = (n.max(1) as u64).min(len.max(1));
    (0..n)
        .map(|i| {
            let a = range.start as u64 + len * i / n;
            let b = range.start as u64 + len * (i + 1) / n;
            a as u32..b as u32
        })
        .filter(|r| !r.is_empty())
        .collect()
}

/// A photon leaving a light.
pub(super) struct Emitted {
    pub(super) ray: Ray,
    /// Power carried (Le · cos / pdfs).
    pub(super) beta: Rgb,
}

/// Photon `index` of `pass`; with `caustics_only`, aimed and stored only while caustic.
fn trace(
    scene: &Scene,
    pass: u32,
    index: u32,
    caustics_only: bool,
    out: &mut Vec<Photon>,
    stats: &mut ShootStats,
) {
    let mut sampler = PixelSampler::new(
        SamplerKind::Sobol,
        0,
        scene.seed ^ PHOTON_SALT,
        pass,
        PHOTON_ROW,
        index,
    );
    let u_light = sampler.get_1d();
    let u_side = sampler.get_1d();
    let u_pos = sampler.get_2d();
    let u_dir = sampler.get_2d();
    let emitters = &scene.photon_lights;
    let Some((index, pmf)) = emitters.chooser.sample(u_light) else {
        return;
    };
    let light = &scene.lights[index as usize];
    let targets = &scene.photon_targets;
    let emitted = match (infinite::at_infinity(light), caustics_only) {
        (true, false) => infinite::emit(light, emitters.center, u_pos, u_dir),
        (true, true) => infinite::emit_aimed(light, emitters.center, targets, u_side, u_pos, u_dir),
        (false, false) => emit(light, u_side, u_pos, u_dir),
        (false, true) => emit_aimed(light, targets, u_side, u_pos, u_dir),
    };
    let Some(Emitted { mut ray, mut beta }) = emitted else {
        return;
    };
    if let Some(image) = scene.light_cutouts.image(index) {
        // The emitter's image at the photon's origin, over the (s, s, s) it left with.
        let (shape, prim) = scene.light_cutouts.shape_of(index).expect("in the table");
        let Some(hit) = scene.accel.hit_at(shape, prim, ray.o) else {
            return;
        };
        beta *= image.lookup(hit.uv);
    }
    beta /= pmf;
    if !beta.is_finite() || beta == Rgb::ZERO {
        return;
    }
    let mut depth = 0u32;
    let mut skips = 0u32;
    let mut only_specular = true;
    while depth < scene.max_depth {
        stats.rays += 1;
        let Some(mut hit) = scene.accel.intersect(&ray, f32::INFINITY) else {
            break;
        };
        let material = &scene.materials[scene.shape_material[hit.shape as usize] as usize];
        scene.shade(material, &mut hit, -ray.d);
        let Some(bsdf) = material.bsdf(
            &scene.texture_ctx(&hit, -ray.d),
            &scene.textures,
            &Channels::Rgb,
        ) else {
            skips += 1;
            if skips > 256 {
                break;
            }
            ray = spawn_ray(hit.p, hit.p_error, hit.n, ray.d);
            continue;
        };
        let wo = -ray.d;
        if !bsdf.is_specular() && (!caustics_only || (only_specular && depth > 0)) {
            out.push(Photon::new(
                hit.p,
                beta,
                wo,
                only_specular && depth > 0,
                depth,
            ));
            stats.stored += 1;
        }
        depth += 1;
        let uc = sampler.get_1d();
        let u = sampler.get_2d();
        let u_rr = sampler.get_1d();
        let frame = Frame::new(hit.ns, hit.dpdu);
        let Some(bs) = bsdf.sample(frame.to_local(wo), uc, u) else {
            break;
        };
        let wi = frame.to_world(bs.wi);
        // Importance transport: the BSDF's 1/η² for radiance does not apply to power.
        let next = beta * bs.f * (wi.dot(hit.ns).abs() / bs.pdf * bs.eta * bs.eta);
        if !next.is_finite() || next == Rgb::ZERO {
            break;
        }
        only_specular &= bs.specular;
        if caustics_only && !only_specular {
            break;
        }
        // Roulette keeps the power of survivors near the light's (pbrt-v4's SPPM rule).
        let q = (1.0 - next.max_element() / beta.max_element()).max(0.0);
        if u_rr < q {
            break;
        }
        beta = next / (1.0 - q);
        ray = spawn_ray(hit.p, hit.p_error, hit.n, wi);
    }
}

/// Where a photon leaves a light, before its direction is chosen.
struct Origin {
    p: Vec3A,
    /// Bound on the rounding error of `p`.
    err: Vec3A,
    /// The emitting surface's normal; `None` for point and spot lights.
    n: Option<Vec3A>,
    two_sided: bool,
    /// Radiance × area for a surface, intensity for a point.
    scale: Rgb,
}

/// A point on `light` drawn by `u_pos` (uniform in area); `None` for lights at infinity
/// (distant, uniform, environment), whose photons are [`infinite`]'s.
fn origin(light: &Light, u_pos: Vec2) -> Option<Origin> {
    match *light {
        Light::Triangle {
            p: v,
            n,
            area,
            radiance,
            two_sided,
        } => {
            if area == 0.0 {
                return None;
            }
            let (b0, b1) = uniform_triangle(u_pos);
            Some(Origin {
                p: v[0] * b0 + v[1] * b1 + v[2] * (1.0 - b0 - b1),
                err: (v[0].abs() + v[1].abs() + v[2].abs()) * crate::geometry::gamma(6),
                n: Some(n),
                two_sided,
                scale: radiance.rgb * area,
            })
        }
        Light::Disk {
            world_from_object,
            n,
            height,
            radius,
            inner_radius,
            area,
            radiance,
            two_sided,
        } => {
            let q =
                crate::light::disk_point(&world_from_object, height, radius, inner_radius, u_pos);
            Some(Origin {
                p: q,
                err: q.abs() * crate::geometry::gamma(6),
                n: Some(n),
                two_sided,
                scale: radiance.rgb * area,
            })
        }
        Light::Sphere {
            center,
            radius,
            inward,
            radiance,
            two_sided,
        } => {
            let s = uniform_sphere(u_pos);
            let q = center + s * radius;
            Some(Origin {
                p: q,
                err: q.abs() * crate::geometry::gamma(5),
                n: Some(if inward { -s } else { s }),
                two_sided,
                scale: radiance.rgb * (4.0 * PI * radius * radius),
            })
        }
        Light::Surface {
            ref shape,
            radiance,
            two_sided,
        } => {
            let (q, n, err, pdf) = shape.sample_area(u_pos)?;
            Some(Origin {
                p: q,
                err,
                n: Some(n),
                two_sided,
                scale: radiance.rgb / pdf,
            })
        }
        Light::Point { p, intensity } | Light::Spot { p, intensity, .. } => Some(Origin {
            p,
            err: Vec3A::ZERO,
            n: None,
            two_sided: false,
            scale: intensity.rgb,
        }),
        Light::Goniometric(ref g) => Some(Origin {
            p: g.position,
            err: Vec3A::ZERO,
            n: None,
            two_sided: false,
            scale: Rgb::ONE,
        }),
        Light::Projection(ref pr) => Some(Origin {
            p: pr.position,
            err: Vec3A::ZERO,
            n: None,
            two_sided: false,
            scale: Rgb::ONE,
        }),
        Light::Distant { .. } | Light::Infinite { .. } | Light::Environment { .. } => None,
    }
}

/// pbrt's smooth spotlight falloff at the cosine `cos` from the axis.
fn spot_falloff(cos: f32, cos_total: f32, cos_start: f32) -> f32 {
    let t = ((cos - cos_total) / (cos_start - cos_total).max(1e-6)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The photon's first ray from `o` along `d`.
fn leave(o: &Origin, d: Vec3A) -> Ray {
    match o.n {
        Some(n) => spawn_ray(o.p, o.err, n, d),
        None => Ray { o: o.p, d },
    }
}

/// A photon's first ray and power from `light`, before dividing by the light's pmf: a
/// cosine-weighted direction from a surface (either side, by `u_side`, if two-sided),
/// uniform from a point, uniform in the cone of a spot, by the image from a goniometric
/// or projection light.
fn emit(light: &Light, u_side: f32, u_pos: Vec2, u_dir: Vec2) -> Option<Emitted> {
    let o = origin(light, u_pos)?;
    let (d, weight) = match (o.n, light) {
        (Some(n), _) => {
            let f = Frame::new(n, n.any_orthonormal_vector());
            let mut d = f.to_world(cosine_hemisphere(u_dir));
            let mut w = PI;
            if o.two_sided {
                if u_side < 0.5 {
                    d = -d;
                }
                w *= 2.0;
            }
            (d, Rgb::splat(w))
        }
        (None, Light::Goniometric(g)) => g.sample_emission(u_dir)?,
        (None, Light::Projection(p)) => p.sample_emission(u_dir)?,
        (
            None,
            &Light::Spot {
                axis,
                cos_total,
                cos_start,
                ..
            },
        ) => {
            // Uniform in the cone, weighted by the falloff.
            let local = uniform_cone(u_dir, cos_total);
            let f = Frame::new(axis, axis.any_orthonormal_vector());
            let d = f.to_world(local);
            let w = spot_falloff(local.z, cos_total, cos_start) * 2.0 * PI * (1.0 - cos_total);
            (d, Rgb::splat(w))
        }
        (None, _) => (uniform_sphere(u_dir), Rgb::splat(4.0 * PI)),
    };
    Some(Emitted {
        ray: leave(&o, d),
        beta: o.scale * weight,
    })
}

/// [`emit`] for a caustic map: the direction aimed at `targets` ([`aim::sample`], the
/// target picked by `u_pick`), the power divided by the aimed pdf. `None` when nothing
/// is aimed at or the light sends nothing that way.
fn emit_aimed(
    light: &Light,
    targets: &[aim::Target],
    u_pick: f32,
    u_pos: Vec2,
    u_dir: Vec2,
) -> Option<Emitted> {
    let o = origin(light, u_pos)?;
    let (d, pdf) = aim::sample(o.p, targets, u_pick, u_dir)?;
    // Power per unit solid angle along d.
    let per_sr = match (o.n, light) {
        (Some(n), _) => {
            let cos = d.dot(n);
            if cos <= 0.0 && !o.two_sided {
                return None;
            }
            Rgb::splat(cos.abs())
        }
        (
            None,
            &Light::Spot {
                axis,
                cos_total,
                cos_start,
                ..
            },
        ) => Rgb::splat(spot_falloff(d.dot(axis), cos_total, cos_start)),
        (None, Light::Goniometric(g)) => g.intensity_towards(d, &Channels::Rgb),
        (None, Light::Projection(p)) => p.intensity_towards(d, &Channels::Rgb),
        (None, _) => Rgb::ONE,
    };
    if per_sr.max_element() <= 0.0 {
        return None;
    }
    Some(Emitted {
        ray: leave(&o, d),
        beta: o.scale * (per_sr / pdf),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_ranges_cover_the_range_in_order_without_overlap() {
        for (len, n) in [(10u32, 3u32), (3, 10), (0, 4), (1000, 7)] {
            let parts = split_range(5..5 + len, n);
            let mut at = 5;
            for p in &parts {
                assert_eq!(p.start, at);
                assert!(!p.is_empty());
                at = p.end;
            }
            assert_eq!(at, 5 + len);
            assert!(parts.len() as u32 <= n.max(1));
        }
    }
}
