//! Photons from lights at infinity (distant, uniform sky, environment map), and the
//! choice of the light each photon leaves.
//!
//! A light at infinity sends a photon as pbrt-v4's `SampleLe` does: a direction drawn
//! from the light's own distribution (the *full* one for a map: photons are not combined
//! with anything by MIS), and an origin uniform on a disk of the scene's bounding radius
//! r perpendicular to it, centred on the scene's bounds and pushed back by r, so that
//! its lines cover every point of the scene; pdfPos = 1 / (π r²), and the photon carries
//! Le / (pdfPos · pdfDir). An environment map seen through a portal lets light in only
//! through the window ([`crate::light::portal`]: its radiance is zero along any other
//! line), so its photons start on the window itself, uniform by area, with a direction
//! from the whole rectified image: the same radiance field, and no photon wasted on the
//! outside of the walls. (pbrt-v4 shoots portal photons from the bounding disk too and
//! lets them land on the outside of the walls, which its camera side sees unlit.)
//!
//! For a caustic map the origin is aimed instead (pbrt-v4 has no caustic map): a target
//! sphere ([`super::aim`]) picked in proportion to its cross-section, the origin on the
//! disk of its radius perpendicular to the direction, behind the scene; a line's density
//! is then (targets it crosses) / (π Σ r²ₜ). Lines that cross no target cannot start a
//! caustic, so leaving them out changes no expectation. A portal's photons are not
//! aimed (they start on the window, as above).
//!
//! Photons choose their light by power ([`PhotonLights`]), as pbrt-v4's SPPM does, a
//! light at infinity's power being the flux through that disk (or window).
//!
//! Owns that emission and the photon light chooser. It must not trace rays.

use std::f32::consts::PI;

use glam::{Vec2, Vec3A};

use super::aim::Target;
use super::shoot::Emitted;
use crate::bsdf::Frame;
use crate::description::Rgb;
use crate::geometry::Ray;
use crate::light::{Light, LightChooser, uniform_sphere};
use crate::spectrum::Channels;

/// How far behind the scene's centre, in bounding radii, a photon's disk lies (a little
/// more than one, so that rounding never puts a point of the scene behind it).
const PUSH_BACK: f32 = 1.001;

/// What photon emission needs of a scene's lights beside the lights themselves.
#[derive(Clone, Debug, Default)]
pub struct PhotonLights {
    /// Chooses the light of each photon, in proportion to [`photon_power`].
    pub chooser: LightChooser,
    /// Centre of the scene's bounds (the discs of lights at infinity are centred on it).
    pub center: Vec3A,
}

impl PhotonLights {
    /// For `lights` in a scene whose bounds are `(lo, hi)` (empty when `lo > hi`).
    pub fn new(lights: &[Light], (lo, hi): (Vec3A, Vec3A)) -> Self {
        let powers: Vec<f64> = lights.iter().map(|l| photon_power(l) as f64).collect();
        Self {
            chooser: LightChooser::from_weights(&powers),
            center: if lo.cmple(hi).all() {
                (lo + hi) * 0.5
            } else {
                Vec3A::ZERO
            },
        }
    }
}

/// The power (by luminance) `light`'s photons carry in all: [`Light::power`], except
/// that a portal's map sends only what enters through its window.
pub fn photon_power(light: &Light) -> f32 {
    match light {
        Light::Environment { map, .. } => map.portal().map_or(light.power(), |p| p.flux()),
        _ => light.power(),
    }
}

/// Whether `light` lies at infinity (its photons are this module's).
pub fn at_infinity(light: &Light) -> bool {
    matches!(
        light,
        Light::Distant { .. } | Light::Infinite { .. } | Light::Environment { .. }
    )
}

/// A direction towards `light` (at infinity) from `u`, its solid-angle density (1 for
/// a distant light's delta), its radiance in RGB, and the scene's bounding radius.
fn direction(light: &Light, center: Vec3A, u: Vec2) -> Option<(Vec3A, f32, Rgb, f32)> {
    match *light {
        Light::Distant {
            w,
            radiance,
            scene_radius,
        } => Some((w, 1.0, radiance.rgb, scene_radius)),
        Light::Infinite {
            radiance,
            scene_radius,
        } => Some((
            uniform_sphere(u),
            1.0 / (4.0 * PI),
            radiance.rgb,
            scene_radius,
        )),
        Light::Environment {
            ref map,
            scene_radius,
        } => {
            let (wi, pdf, le) = map.sample(center, u, false, &Channels::Rgb)?;
            Some((wi, pdf, le, scene_radius))
        }
        _ => None,
    }
}

/// A photon entering through the portal of `light`'s map, if it has one.
fn through_portal(light: &Light, u_pos: Vec2, u_dir: Vec2) -> Option<Option<Emitted>> {
    let Light::Environment { map, .. } = light else {
        return None;
    };
    let portal = map.portal()?;
    Some(portal.emit(u_pos, u_dir).map(|(p, wi, beta)| {
        // Just on the sky side of the window, so a pane lying in it is still met.
        let o = p + wi * (p.abs().max_element().max(1.0) * 1e-5);
        Emitted {
            ray: Ray { o, d: -wi },
            beta,
        }
    }))
}

/// A point of the disk of radius `r` about `c` perpendicular to unit `w`, from `u`.
fn disk_point(c: Vec3A, w: Vec3A, r: f32, u: Vec2) -> Vec3A {
    let d = crate::camera::concentric_disk(u) * r;
    let f = Frame::new(w, w.any_orthonormal_vector());
    c + f.to_world(Vec3A::new(d.x, d.y, 0.0))
}

/// A photon from `light` (at infinity) in a scene centred on `center`, before dividing
/// by the light's pmf; `None` if it sends nothing that way.
pub(super) fn emit(light: &Light, center: Vec3A, u_pos: Vec2, u_dir: Vec2) -> Option<Emitted> {
    if let Some(e) = through_portal(light, u_pos, u_dir) {
        return e;
    }
    let (wi, pdf_dir, le, r) = direction(light, center, u_dir)?;
    if pdf_dir <= 0.0 || le == Rgb::ZERO {
        return None;
    }
    let o = disk_point(center + wi * (r * PUSH_BACK), wi, r, u_pos);
    Some(Emitted {
        ray: Ray { o, d: -wi },
        beta: le * (PI * r * r / pdf_dir),
    })
}

/// [`emit`] for a caustic map: the origin aimed at `targets`, the target picked by
/// `u_pick` in proportion to its cross-section. `None` when nothing is aimed at.
pub(super) fn emit_aimed(
    light: &Light,
    center: Vec3A,
    targets: &[Target],
    u_pick: f32,
    u_pos: Vec2,
    u_dir: Vec2,
) -> Option<Emitted> {
    if let Some(e) = through_portal(light, u_pos, u_dir) {
        return e;
    }
    let area: f32 = targets.iter().map(|t| t.radius * t.radius).sum();
    if area.is_nan() || area <= 0.0 {
        return None;
    }
    let (wi, pdf_dir, le, r) = direction(light, center, u_dir)?;
    if pdf_dir <= 0.0 || le == Rgb::ZERO {
        return None;
    }
    let mut pick = u_pick * area;
    let target = targets
        .iter()
        .find(|t| {
            pick -= t.radius * t.radius;
            pick < 0.0
        })
        .unwrap_or(&targets[targets.len() - 1]);
    // The target's disk, moved along wi to the plane just behind the scene.
    let q = disk_point(target.center, wi, target.radius, u_pos);
    let o = q + wi * ((center - q).dot(wi) + r * PUSH_BACK);
    let crossed = targets
        .iter()
        .filter(|t| {
            let v = t.center - o;
            (v - wi * v.dot(wi)).length_squared() <= t.radius * t.radius
        })
        .count()
        .max(1);
    Some(Emitted {
        ray: Ray { o, d: -wi },
        beta: le * (PI * area / (crossed as f32 * pdf_dir)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::light::Emission;

    fn sky() -> Light {
        Light::Infinite {
            radiance: Emission::rgb(Rgb::splat(0.5)),
            scene_radius: 2.0,
        }
    }

    /// Power the photons of `light` deliver to the square z = 0, |x|, |y| ≤ 1 (from
    /// above), by a grid of `m × m × m × m` samples.
    fn onto_square(m: usize, mut photon: impl FnMut(Vec2, Vec2) -> Option<Emitted>) -> f64 {
        let mut sum = 0.0f64;
        let g = |i: usize| (i as f32 + 0.5) / m as f32;
        for i in 0..m * m {
            for j in 0..m * m {
                let (u_pos, u_dir) = (Vec2::new(g(i % m), g(i / m)), Vec2::new(g(j % m), g(j / m)));
                let Some(e) = photon(u_pos, u_dir) else {
                    continue;
                };
                if e.ray.d.z >= 0.0 {
                    continue;
                }
                let t = -e.ray.o.z / e.ray.d.z;
                let p = e.ray.o + e.ray.d * t;
                if t > 0.0 && p.x.abs() <= 1.0 && p.y.abs() <= 1.0 {
                    sum += e.beta.x as f64;
                }
            }
        }
        sum / (m * m * m * m) as f64
    }

    #[test]
    fn a_uniform_skys_photons_give_a_floor_pi_l_per_unit_area() {
        // E = π L on a surface open to the whole upper hemisphere: 4 · π · 0.5.
        let got = onto_square(40, |p, d| emit(&sky(), Vec3A::ZERO, p, d));
        let truth = 4.0 * std::f64::consts::PI * 0.5;
        assert!((got / truth - 1.0).abs() < 0.02, "{got} vs {truth}");
    }

    #[test]
    fn a_distant_lights_photons_give_e_times_area() {
        let w = Vec3A::new(0.3, -0.2, 1.0).normalize();
        let light = Light::Distant {
            w,
            radiance: Emission::rgb(Rgb::splat(3.0)),
            scene_radius: 2.0,
        };
        let got = onto_square(30, |p, d| emit(&light, Vec3A::new(0.1, 0.0, 0.2), p, d));
        let truth = 4.0 * 3.0 * w.z as f64;
        assert!((got / truth - 1.0).abs() < 0.01, "{got} vs {truth}");
    }

    #[test]
    fn aimed_photons_through_a_target_carry_what_unaimed_ones_do() {
        // Two overlapping targets over the square: the power crossing the square is the
        // same, aimed or not (the square lies inside their shadow for a sun overhead).
        let light = Light::Distant {
            w: Vec3A::Z,
            radiance: Emission::rgb(Rgb::splat(2.0)),
            scene_radius: 4.0,
        };
        let targets = [
            Target {
                center: Vec3A::new(0.0, 0.0, 1.0),
                radius: 1.5,
            },
            Target {
                center: Vec3A::new(0.5, 0.0, 1.0),
                radius: 1.0,
            },
        ];
        let mut k = 0u32;
        let aimed = onto_square(40, |p, d| {
            k = k.wrapping_add(1);
            let u_pick = (k as f32 * 0.618_034).fract();
            emit_aimed(&light, Vec3A::ZERO, &targets, u_pick, p, d)
        });
        assert!((aimed / 8.0 - 1.0).abs() < 0.02, "{aimed} vs 8");
        assert!(emit_aimed(&light, Vec3A::ZERO, &[], 0.5, Vec2::ZERO, Vec2::ZERO).is_none());
    }

    #[test]
    fn photons_choose_lights_by_power_a_sky_over_its_bounding_disk() {
        let point = Light::Point {
            p: Vec3A::ZERO,
            intensity: Emission::rgb(Rgb::ONE),
        };
        let l = PhotonLights::new(&[point, sky()], (Vec3A::splat(-1.0), Vec3A::ONE));
        let (p0, p1) = (4.0 * PI, 4.0 * PI * PI * 4.0 * 0.5);
        assert!((l.chooser.pmf(1) - p1 / (p0 + p1)).abs() < 1e-5);
        assert_eq!(l.center, Vec3A::ZERO);
        assert!(at_infinity(&sky()));
    }
}
