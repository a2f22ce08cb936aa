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
    let lobe = if same_hemisphere(wo, wi) { pr } else { 1.0 - pr };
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
