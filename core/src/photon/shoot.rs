//! Shooting photons: from the lights, through the scene's BSDFs, onto non-specular surfaces.
//!
//! Owns photon emission (a point and direction on a light chosen by power) and the
//! random walk that follows, in importance transport (the radiance scaling of refraction
//! undone). Photon `i` of pass `k` draws every number from a Sobol' sampler positioned
//! at (pass `k`, index `i`, the scene's seed): it is a pure function of those three, so
//! any split of a pass's index range, shot anywhere, gives the same photons in the same
//! order. It must not build maps or touch the film.

use std::f32::consts::PI;
use std::ops::Range;

use glam::{Vec2, Vec3A};

use super::record::Photon;
use crate::bsdf::{Frame, cosine_hemisphere};
use crate::description::{Rgb, SamplerKind};
use crate::geometry::{Ray, spawn_ray};
use crate::light::{Light, uniform_sphere, uniform_triangle};
use crate::sampler::PixelSampler;
use crate::scene::Scene;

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
    for index in range {
        stats.emitted += 1;
        trace(scene, pass, index, out, &mut stats);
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
struct Emitted {
    ray: Ray,
    /// Power carried (Le · cos / pdfs).
    beta: Rgb,
}

fn trace(scene: &Scene, pass: u32, index: u32, out: &mut Vec<Photon>, stats: &mut ShootStats) {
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
    let Some((light, pmf)) = scene.chooser.sample(u_light) else {
        return;
    };
    let Some(Emitted { mut ray, mut beta }) =
        emit(&scene.lights[light as usize], u_side, u_pos, u_dir)
    else {
        return;
    };
    beta /= pmf;
    if !beta.is_finite() || beta == Rgb::ZERO {
        return;
    }
    let mut depth = 0u32;
    let mut skips = 0u32;
    let mut only_specular = true;
    while depth < scene.max_depth {
        stats.rays += 1;
        let Some(hit) = scene.accel.intersect(&ray, f32::INFINITY) else {
            break;
        };
        let material = &scene.materials[scene.shape_material[hit.shape as usize] as usize];
        let Some(bsdf) = material.bsdf(hit.uv, &scene.textures) else {
            skips += 1;
            if skips > 256 {
                break;
            }
            ray = spawn_ray(hit.p, hit.p_error, hit.n, ray.d);
            continue;
        };
        let wo = -ray.d;
        if !bsdf.is_specular() {
            out.push(Photon::new(
                hit.p,
                beta,
                wo,
                only_specular && depth > 0,
                depth == 0,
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
        // Roulette keeps the power of survivors near the light's (pbrt-v4's SPPM rule).
        let q = (1.0 - next.max_element() / beta.max_element()).max(0.0);
        if u_rr < q {
            break;
        }
        beta = next / (1.0 - q);
        ray = spawn_ray(hit.p, hit.p_error, hit.n, wi);
    }
}

/// A photon's first ray and power from `light`, before dividing by the light's pmf.
/// Lights at infinity (distant, environment) shoot none: their light reaches the image
/// by next-event estimation only.
fn emit(light: &Light, u_side: f32, u_pos: Vec2, u_dir: Vec2) -> Option<Emitted> {
    // A cosine-weighted direction about `n` (both sides if two-sided): (direction, weight).
    let area_dir = |n: Vec3A, two_sided: bool| -> (Vec3A, f32) {
        let f = Frame::new(n, n.any_orthonormal_vector());
        let mut d = f.to_world(cosine_hemisphere(u_dir));
        let mut w = PI;
        if two_sided {
            if u_side < 0.5 {
                d = -d;
            }
            w *= 2.0;
        }
        (d, w)
    };
    let from_surface = |p: Vec3A, n: Vec3A, d: Vec3A, err: Vec3A| spawn_ray(p, err, n, d);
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
            let q = v[0] * b0 + v[1] * b1 + v[2] * (1.0 - b0 - b1);
            let err = (v[0].abs() + v[1].abs() + v[2].abs()) * crate::geometry::gamma(6);
            let (d, w) = area_dir(n, two_sided);
            Some(Emitted {
                ray: from_surface(q, n, d, err),
                beta: radiance * (w * area),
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
            let (d, w) = area_dir(n, two_sided);
            Some(Emitted {
                ray: from_surface(q, n, d, q.abs() * crate::geometry::gamma(6)),
                beta: radiance * (w * area),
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
            let n = if inward { -s } else { s };
            let (d, w) = area_dir(n, two_sided);
            Some(Emitted {
                ray: from_surface(q, n, d, q.abs() * crate::geometry::gamma(5)),
                beta: radiance * (w * 4.0 * PI * radius * radius),
            })
        }
        Light::Point { p, intensity } => Some(Emitted {
            ray: Ray {
                o: p,
                d: uniform_sphere(u_dir),
            },
            beta: intensity * (4.0 * PI),
        }),
        Light::Spot {
            p,
            axis,
            intensity,
            cos_total,
            cos_start,
        } => {
            // Uniform in the cone, weighted by pbrt's smooth falloff.
            let cos = 1.0 - u_dir.x * (1.0 - cos_total);
            let sin = (1.0 - cos * cos).max(0.0).sqrt();
            let phi = 2.0 * PI * u_dir.y;
            let f = Frame::new(axis, axis.any_orthonormal_vector());
            let d = f.to_world(Vec3A::new(sin * phi.cos(), sin * phi.sin(), cos));
            let t = ((cos - cos_total) / (cos_start - cos_total).max(1e-6)).clamp(0.0, 1.0);
            let falloff = t * t * (3.0 - 2.0 * t);
            Some(Emitted {
                ray: Ray { o: p, d },
                beta: intensity * (falloff * 2.0 * PI * (1.0 - cos_total)),
            })
        }
        Light::Distant { .. } | Light::Infinite { .. } => None,
    }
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
