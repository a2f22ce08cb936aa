//! Choosing a light: the scene's [`LightSampler`] (pbrt-v4's `lightsampler`: `"bvh"`,
//! its default, `"power"`, `"uniform"`), and the fixed distributions under it: camera-side
//! light sampling's share between lights at infinity and the others
//! ([`LightChooser::new`]), or any weights ([`LightChooser::from_weights`]: photons, by
//! power).
//!
//! Owns the discrete distributions over a scene's lights. It must not sample points on
//! them or trace rays.

use glam::Vec3A;

use super::Light;
use super::bvh::BvhLightSampler;
use crate::description::LightSamplerKind;

/// How a shading point chooses the light it samples.
#[derive(Clone, Debug)]
pub enum LightSampler {
    /// The same distribution everywhere: `"power"`, `"uniform"`, and `"bvh"` where the
    /// tree would hold at most one light (then it is [`LightChooser::new`]'s, which
    /// pbrt-v4's tree of one light equals wherever that light can reach).
    Fixed(LightChooser),
    /// pbrt-v4's light tree: importance from the shading point.
    Bvh(BvhLightSampler),
}

/// Whether every light with a position is a triangle of one flat emitter (one shape, one
/// plane; a Cornell box's lamp): the tree's importance could then tell its triangles apart
/// by distance alone, barely, at a cost on every sample, so the fixed distribution (by
/// area, as the tree at a distance) serves; lights at infinity keep their 1 / (n + 1).
fn one_flat_emitter(lights: &[Light], emitter: &[u32]) -> bool {
    let mut plane: Option<(Vec3A, f32, u32)> = None;
    for (i, l) in lights.iter().enumerate() {
        match *l {
            Light::Triangle { p, n, area, .. } => {
                if area == 0.0 {
                    continue;
                }
                let id = emitter.get(i).copied().unwrap_or(i as u32);
                let d = n.dot(p[0]);
                match plane {
                    None => plane = Some((n, d, id)),
                    Some((n0, d0, id0)) => {
                        let scale = p[0].abs().max_element().max(1.0);
                        if id != id0 || n.dot(n0) < 1.0 - 1e-6 || (d - d0).abs() > 1e-5 * scale {
                            return false;
                        }
                    }
                }
            }
            Light::Distant { .. } | Light::Infinite { .. } | Light::Environment { .. } => {}
            _ => return false,
        }
    }
    plane.is_some()
}

impl Default for LightSampler {
    fn default() -> Self {
        Self::Fixed(LightChooser::default())
    }
}

impl LightSampler {
    /// The sampler `kind` over `lights`; `emitter[i]` names the shape light `i` belongs to
    /// (equal for the triangles of one mesh, distinct otherwise).
    pub fn new(kind: LightSamplerKind, lights: &[Light], emitter: &[u32]) -> Self {
        match kind {
            LightSamplerKind::Power => Self::Fixed(LightChooser::from_weights(
                &lights.iter().map(|l| l.power() as f64).collect::<Vec<_>>(),
            )),
            LightSamplerKind::Uniform => {
                Self::Fixed(LightChooser::from_weights(&vec![1.0; lights.len()]))
            }
            LightSamplerKind::Bvh => {
                if one_flat_emitter(lights, emitter) {
                    return Self::Fixed(LightChooser::new(lights));
                }
                let bvh = BvhLightSampler::new(lights);
                if bvh.bounded_count() <= 1 {
                    Self::Fixed(LightChooser::new(lights))
                } else {
                    Self::Bvh(bvh)
                }
            }
        }
    }

    /// Picks a light for the point `p` with shading normal `n` (zero in a medium):
    /// (index, probability).
    #[inline(always)]
    pub fn sample(&self, p: Vec3A, n: Vec3A, u: f32) -> Option<(u32, f32)> {
        match self {
            Self::Fixed(c) => c.sample(u),
            Self::Bvh(b) => b.sample(p, n, u),
        }
    }

    /// Probability that [`LightSampler::sample`] at (`p`, `n`) picks light `i`.
    #[inline(always)]
    pub fn pmf(&self, p: Vec3A, n: Vec3A, i: u32) -> f32 {
        match self {
            Self::Fixed(c) => c.pmf(i),
            Self::Bvh(b) => b.pmf(p, n, i),
        }
    }
}

/// Chooses lights as pbrt-v4's default light sampler does between the two kinds: each
/// light at infinity (distant, uniform, environment map) with probability 1 / (n + 1)
/// for n of them (1 / n without other lights), the others in proportion to their
/// power. By power alone a sky would take nearly every sample (its power is counted
/// over the scene's whole bounding disk), leaving a room's lamps to a few.
#[derive(Clone, Debug, Default)]
pub struct LightChooser {
    /// Cumulative probability, one entry per light plus a leading 0.
    cdf: Vec<f32>,
}

impl LightChooser {
    /// Builds the distribution (uniform over the others when each of their powers is zero).
    pub fn new(lights: &[Light]) -> Self {
        let at_infinity = |l: &Light| {
            matches!(
                l,
                Light::Distant { .. } | Light::Infinite { .. } | Light::Environment { .. }
            )
        };
        let n_inf = lights.iter().filter(|l| at_infinity(l)).count();
        let n_other = lights.len() - n_inf;
        let mut p: Vec<f64> = lights
            .iter()
            .map(|l| {
                if at_infinity(l) {
                    0.0
                } else {
                    l.power().max(0.0) as f64
                }
            })
            .collect();
        if p.iter().sum::<f64>() <= 0.0 {
            for (x, l) in p.iter_mut().zip(lights) {
                *x = if at_infinity(l) { 0.0 } else { 1.0 };
            }
        }
        let others: f64 = p.iter().sum();
        let share_inf = if n_other == 0 {
            1.0 / n_inf.max(1) as f64
        } else {
            1.0 / (n_inf + 1) as f64
        };
        let share_others = 1.0 - share_inf * n_inf as f64;
        for (x, l) in p.iter_mut().zip(lights) {
            *x = if at_infinity(l) {
                share_inf
            } else {
                *x / others * share_others
            };
        }
        Self::from_weights(&p)
    }

    /// Chooses light `i` in proportion to `weights[i]` (negative ones count as 0; all
    /// lights alike when none is positive).
    pub fn from_weights(weights: &[f64]) -> Self {
        let w: Vec<f64> = weights.iter().map(|&w| w.max(0.0)).collect();
        let total: f64 = w.iter().sum();
        let mut cdf = Vec::with_capacity(w.len() + 1);
        let mut acc = 0.0;
        cdf.push(0.0);
        for x in &w {
            acc += if total > 0.0 {
                x / total
            } else {
                1.0 / w.len() as f64
            };
            cdf.push(acc as f32);
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        Self { cdf }
    }

    /// Picks a light: (index, probability).
    pub fn sample(&self, u: f32) -> Option<(u32, f32)> {
        let n = self.cdf.len().checked_sub(1).filter(|&n| n > 0)?;
        let i = (self.cdf.partition_point(|&c| c <= u).clamp(1, n) - 1).min(n - 1);
        let mut i = i;
        // Skip zero-probability entries that a boundary value of u may land on.
        while self.pmf(i as u32) == 0.0 && i + 1 < n {
            i += 1;
        }
        Some((i as u32, self.pmf(i as u32)))
    }

    /// Probability of picking light `i`.
    pub fn pmf(&self, i: u32) -> f32 {
        let i = i as usize;
        if i + 1 >= self.cdf.len() {
            0.0
        } else {
            self.cdf[i + 1] - self.cdf[i]
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3A;

    use super::*;
    use crate::description::Rgb;
    use crate::light::Emission;

    #[test]
    fn chooser_follows_power_and_skips_dark_lights() {
        let mk = |r: f32| Light::Point {
            p: Vec3A::ZERO,
            intensity: Emission::rgb(Rgb::splat(r)),
        };
        let c = LightChooser::new(&[mk(1.0), mk(0.0), mk(3.0)]);
        assert!((c.pmf(0) - 0.25).abs() < 1e-6 && c.pmf(1) == 0.0);
        assert_eq!(c.sample(0.25).unwrap().0, 2);
        assert_eq!(c.sample(0.1).unwrap().0, 0);
        assert!(LightChooser::new(&[]).sample(0.5).is_none());
    }

    #[test]
    fn lights_at_infinity_take_their_share_whatever_their_power() {
        let point = |r: f32| Light::Point {
            p: Vec3A::ZERO,
            intensity: Emission::rgb(Rgb::splat(r)),
        };
        let sky = Light::Infinite {
            radiance: Emission::rgb(Rgb::ONE),
            scene_radius: 1e3,
        };
        let c = LightChooser::new(&[point(1.0), sky.clone(), point(3.0)]);
        assert!((c.pmf(1) - 0.5).abs() < 1e-6, "one sky: half");
        assert!((c.pmf(0) - 0.125).abs() < 1e-6 && (c.pmf(2) - 0.375).abs() < 1e-6);
        let c = LightChooser::new(&[sky.clone(), sky]);
        assert!((c.pmf(0) - 0.5).abs() < 1e-6 && (c.pmf(1) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn one_flat_lamp_keeps_the_fixed_distribution_and_two_lamps_get_the_tree() {
        let tri = |x: f32| Light::Triangle {
            p: [
                Vec3A::new(x, 2.0, 0.0),
                Vec3A::new(x + 1.0, 2.0, 0.0),
                Vec3A::new(x, 2.0, 1.0),
            ],
            n: -Vec3A::Y,
            area: 0.5,
            radiance: Emission::rgb(Rgb::ONE),
            two_sided: false,
        };
        let bvh = |l: &[Light], e: &[u32]| {
            matches!(
                LightSampler::new(LightSamplerKind::Bvh, l, e),
                LightSampler::Bvh(_)
            )
        };
        // A quad of one shape: fixed; the same triangles as two shapes, or beside a point
        // light: the tree.
        assert!(!bvh(&[tri(0.0), tri(1.0)], &[0, 0]));
        assert!(bvh(&[tri(0.0), tri(1.0)], &[0, 1]));
        let point = Light::Point {
            p: Vec3A::ZERO,
            intensity: Emission::rgb(Rgb::ONE),
        };
        assert!(bvh(&[tri(0.0), tri(1.0), point], &[0, 0, 2]));
    }
}
