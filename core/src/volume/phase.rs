//! The Henyey–Greenstein phase function, pbrt-v4's for every medium: evaluation and
//! exact sampling, with directions as pbrt-v4 takes them (`wo` pointing back along the
//! incoming ray, `wi` the direction the path goes on in; g > 0 scatters forward).
//!
//! Owns the function and its sampling only; it must not know about media or paths.

use glam::{Vec2, Vec3A};

use crate::bsdf::Frame;

/// Below this |g| the function is sampled as isotropic (the closed form divides by g).
const ISOTROPIC_G: f32 = 1e-3;

/// Henyey–Greenstein with asymmetry `g` at the cosine `cos_theta` between the
/// direction of propagation and the scattered direction, per steradian.
#[inline]
pub fn henyey_greenstein(cos_theta: f32, g: f32) -> f32 {
    let denom = 1.0 + g * g - 2.0 * g * cos_theta;
    (1.0 - g * g) / (4.0 * std::f32::consts::PI * denom * denom.max(0.0).sqrt())
}

/// The phase function's value for the path arriving along −`wo` and leaving along `wi`
/// (light flows the other way; the function is symmetric), its pdf too since sampling
/// is exact.
#[inline]
pub fn p(wo: Vec3A, wi: Vec3A, g: f32) -> f32 {
    henyey_greenstein(-wo.dot(wi), g)
}

/// Samples `wi` for `wo` from the function itself; returns it with its pdf.
pub fn sample(wo: Vec3A, g: f32, u: Vec2) -> (Vec3A, f32) {
    let cos_theta = if g.abs() < ISOTROPIC_G {
        1.0 - 2.0 * u.x
    } else {
        let s = (1.0 - g * g) / (1.0 - g + 2.0 * g * u.x);
        ((1.0 + g * g - s * s) / (2.0 * g)).clamp(-1.0, 1.0)
    };
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let phi = 2.0 * std::f32::consts::PI * u.y;
    // θ is measured from the direction of propagation, −wo, which the path goes on in
    // when it scatters forward.
    let local = Vec3A::new(sin_theta * phi.cos(), sin_theta * phi.sin(), cos_theta);
    let wi = Frame::around(-wo).to_world(local);
    (wi, henyey_greenstein(cos_theta, g))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::light::uniform_sphere;

    fn halton(i: u32, base: u32) -> f32 {
        let (mut f, mut r, mut i) = (1.0f64, 0.0f64, i);
        while i > 0 {
            f /= base as f64;
            r += f * (i % base) as f64;
            i /= base;
        }
        r as f32
    }

    #[test]
    fn it_integrates_to_one_over_the_sphere() {
        let wo = Vec3A::new(0.3, -0.4, 0.866).normalize();
        for g in [-0.9, -0.3, 0.0, 0.5, 0.95] {
            let n = 200_000;
            let sum: f64 = (0..n)
                .map(|i| {
                    let wi = uniform_sphere(Vec2::new(halton(i, 2), halton(i, 3)));
                    p(wo, wi, g) as f64 * 4.0 * std::f64::consts::PI
                })
                .sum();
            let mean = sum / n as f64;
            assert!((mean - 1.0).abs() < 0.01, "g {g}: ∫p = {mean}");
        }
    }

    #[test]
    fn samples_follow_their_pdf_and_have_mean_cosine_g() {
        let wo = Vec3A::new(-0.2, 0.9, 0.1).normalize();
        for g in [-0.7, 0.0, 0.3, 0.9] {
            let n = 100_000;
            let mut mean_cos = 0.0f64;
            let mut inv_pdf = 0.0f64;
            for i in 0..n {
                let (wi, pdf) = sample(wo, g, Vec2::new(halton(i, 2), halton(i, 3)));
                assert!((wi.length() - 1.0).abs() < 1e-4);
                let expected = p(wo, wi, g);
                assert!(
                    (pdf - expected).abs() <= 2e-3 * expected.max(1.0),
                    "g {g}: pdf {pdf} vs p {expected}"
                );
                mean_cos += (-wo.dot(wi)) as f64;
                inv_pdf += 1.0 / pdf as f64;
            }
            mean_cos /= n as f64;
            // E[1/pdf] over samples of the pdf is the measure of the sphere.
            let area = inv_pdf / n as f64;
            assert!(
                (mean_cos - g as f64).abs() < 0.01,
                "g {g}: mean cos {mean_cos}"
            );
            assert!(
                (area / (4.0 * std::f64::consts::PI) - 1.0).abs() < 0.02,
                "g {g}: E[1/pdf] = {area}"
            );
        }
    }
}
