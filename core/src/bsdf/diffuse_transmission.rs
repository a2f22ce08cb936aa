//! pbrt-v4's `DiffuseTransmissionBxDF`: a Lambertian lobe on each side of the surface,
//! reflectance `r` on the side of `wo`, transmittance `t` on the other.
//!
//! Owns its value, pdf and sampling (one lobe chosen by the largest channel of each,
//! then a cosine-weighted direction). It must not know where `r` and `t` come from.

use std::f32::consts::FRAC_1_PI;

use glam::{Vec2, Vec3A};

use super::{BsdfSample, cosine_hemisphere, same_hemisphere};
use crate::description::Rgb;

/// Probability of sampling the reflection lobe, or `None` when both are black.
fn p_reflect(r: Rgb, t: Rgb) -> Option<f32> {
    let (pr, pt) = (r.max_element(), t.max_element());
    (pr + pt > 0.0).then(|| pr / (pr + pt))
}

/// f(wo, wi).
pub(super) fn f(r: Rgb, t: Rgb, wo: Vec3A, wi: Vec3A) -> Rgb {
    if same_hemisphere(wo, wi) {
        r * FRAC_1_PI
    } else {
        t * FRAC_1_PI
    }
}

/// Solid-angle pdf of [`sample`] choosing `wi`.
pub(super) fn pdf(r: Rgb, t: Rgb, wo: Vec3A, wi: Vec3A) -> f32 {
    let Some(pr) = p_reflect(r, t) else {
        return 0.0;
    };
    let lobe = if same_hemisphere(wo, wi) {
        pr
    } else {
        1.0 - pr
    };
    lobe * wi.z.abs() * FRAC_1_PI
}

/// Samples a lobe by `uc`, then a cosine-weighted direction by `u` on its side.
pub(super) fn sample(r: Rgb, t: Rgb, wo: Vec3A, uc: f32, u: Vec2) -> Option<BsdfSample> {
    let pr = p_reflect(r, t)?;
    let mut wi = cosine_hemisphere(u);
    let reflect = uc < pr;
    // On wo's side to reflect, the other to transmit.
    if (wo.z < 0.0) == reflect {
        wi.z = -wi.z;
    }
    let (value, lobe) = if reflect { (r, pr) } else { (t, 1.0 - pr) };
    let pdf = lobe * wi.z.abs() * FRAC_1_PI;
    (pdf > 0.0).then(|| BsdfSample {
        f: value * FRAC_1_PI,
        wi,
        pdf,
        specular: false,
        eta: 1.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Estimates ∫ f |cos θi| dωi by sampling, and checks each sample's pdf and value.
    fn albedo(r: Rgb, t: Rgb, wo: Vec3A) -> (Rgb, f32) {
        let n = 64;
        let (mut sum, mut reflected) = (Rgb::ZERO, 0.0);
        for i in 0..n {
            for j in 0..n {
                let u = Vec2::new((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                let uc = ((i * n + j) as f32 + 0.5) / (n * n) as f32;
                let s = sample(r, t, wo, uc, u).expect("a lobe");
                assert!((s.pdf - pdf(r, t, wo, s.wi)).abs() < 1e-5 * s.pdf.max(1.0));
                assert_eq!(s.f, f(r, t, wo, s.wi));
                sum += s.f * s.wi.z.abs() / s.pdf;
                reflected += same_hemisphere(wo, s.wi) as u32 as f32;
            }
        }
        let m = (n * n) as f32;
        (sum / m, reflected / m)
    }

    #[test]
    fn its_albedo_is_reflectance_plus_transmittance_from_either_side() {
        let (r, t) = (Rgb::new(0.3, 0.2, 0.1), Rgb::new(0.6, 0.5, 0.4));
        for wo in [
            Vec3A::new(0.3, 0.1, 0.9).normalize(),
            Vec3A::new(0.0, 0.5, -0.7).normalize(),
        ] {
            let (a, p_reflect) = albedo(r, t, wo);
            assert!((a - (r + t)).abs().max_element() < 1e-3, "{a}");
            // Lobes chosen by their largest channels: 0.3 against 0.6.
            assert!((p_reflect - 1.0 / 3.0).abs() < 0.01, "{p_reflect}");
        }
    }

    #[test]
    fn a_white_sheet_conserves_energy_and_a_black_one_scatters_nothing() {
        let (a, _) = albedo(Rgb::splat(0.5), Rgb::splat(0.5), Vec3A::Z);
        assert!((a - Rgb::ONE).abs().max_element() < 1e-3, "{a}");
        assert!(sample(Rgb::ZERO, Rgb::ZERO, Vec3A::Z, 0.5, Vec2::splat(0.5)).is_none());
        // Reciprocal: f(wo, wi) = f(wi, wo) on both sides.
        let (wo, wi) = (Vec3A::new(0.1, 0.2, 0.9), Vec3A::new(-0.4, 0.1, -0.8));
        let (r, t) = (Rgb::splat(0.2), Rgb::splat(0.7));
        assert_eq!(f(r, t, wo, wi), f(r, t, wi, wo));
        assert_eq!(f(r, t, wo, wi), t * FRAC_1_PI);
    }
}
