//! Smooth, rough and thin dielectrics: Fresnel-weighted choice between reflection and
//! refraction.
//!
//! The rough one is pbrt-v4's microfacet dielectric (Walter et al.'s generalized half
//! vector, visible-normal sampling). Its lobes can be restricted and its transport mode
//! chosen, which only the layered BSDF asks for: the top-level [`super::Bsdf`] always
//! evaluates radiance with both lobes (the photon shooter undoes the 1/η² itself).

use glam::{Vec2, Vec3A};

use super::{BsdfSample, Microfacet, face_forward, fr_dielectric, reflect, same_hemisphere};
use crate::description::Rgb;

/// What a BSDF value carries: radiance (camera paths) scales transmission by 1/η²,
/// importance (light paths, and the layered BSDF's walks towards a light) does not.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transport {
    /// Camera paths.
    Radiance,
    /// The adjoint.
    Importance,
}

impl Transport {
    /// The other mode.
    pub fn flip(self) -> Self {
        match self {
            Transport::Radiance => Transport::Importance,
            Transport::Importance => Transport::Radiance,
        }
    }

    fn scale(self, etap: f32) -> f32 {
        match self {
            Transport::Radiance => 1.0 / (etap * etap),
            Transport::Importance => 1.0,
        }
    }
}

/// Which lobes a sample or pdf may use (pbrt-v4's `BxDFReflTransFlags`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lobes {
    /// Reflection and transmission.
    All,
    /// Reflection only.
    Reflection,
    /// Transmission only.
    Transmission,
}

impl Lobes {
    /// The reflection and transmission probabilities (r, t) with the excluded one zeroed.
    fn mask(self, r: f32, t: f32) -> (f32, f32) {
        match self {
            Lobes::All => (r, t),
            Lobes::Reflection => (r, 0.0),
            Lobes::Transmission => (0.0, t),
        }
    }
}

/// Refracts `wi` through a surface with normal `n` (same hemisphere convention as pbrt):
/// returns the transmitted direction and the relative IOR crossed, or None on total
/// internal reflection.
pub(crate) fn refract(wi: Vec3A, mut n: Vec3A, mut eta: f32) -> Option<(Vec3A, f32)> {
    let mut cos_i = n.dot(wi);
    if cos_i < 0.0 {
        eta = 1.0 / eta;
        cos_i = -cos_i;
        n = -n;
    }
    let sin2_i = (1.0 - cos_i * cos_i).max(0.0);
    let sin2_t = sin2_i / (eta * eta);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some((-wi / eta + (cos_i / eta - cos_t) * n, eta))
}

#[inline]
pub(super) fn sample_smooth(wo: Vec3A, eta: f32, uc: f32) -> Option<BsdfSample> {
    sample_smooth_lobes(wo, eta, uc, Lobes::All, Transport::Radiance)
}

/// The smooth dielectric's sample restricted to `lobes`, in `mode`.
#[inline]
pub(crate) fn sample_smooth_lobes(
    wo: Vec3A,
    eta: f32,
    uc: f32,
    lobes: Lobes,
    mode: Transport,
) -> Option<BsdfSample> {
    let fr = fr_dielectric(wo.z, eta);
    let (r, t) = lobes.mask(fr, 1.0 - fr);
    if r == 0.0 && t == 0.0 {
        return None;
    }
    if uc < r / (r + t) {
        let wi = Vec3A::new(-wo.x, -wo.y, wo.z);
        let f = Rgb::splat(fr / wi.z.abs());
        return Some(BsdfSample {
            f,
            wi,
            pdf: r / (r + t),
            specular: true,
            eta: 1.0,
        });
    }
    let (wi, etap) = refract(wo, Vec3A::Z, eta)?;
    if wi.z == 0.0 {
        return None;
    }
    // Radiance is compressed into the smaller solid angle when entering the denser medium.
    let f = Rgb::splat((1.0 - fr) / wi.z.abs() * mode.scale(etap));
    Some(BsdfSample {
        f,
        wi,
        pdf: t / (r + t),
        specular: true,
        eta: etap,
    })
}

pub(super) fn sample_thin(wo: Vec3A, eta: f32, uc: f32) -> Option<BsdfSample> {
    let mut r = fr_dielectric(wo.z.abs(), eta);
    let mut t = 1.0 - r;
    // Sum the geometric series of inter-reflections inside the slab.
    if r < 1.0 {
        r += t * t * r / (1.0 - r * r);
        t = 1.0 - r;
    }
    let cos = wo.z.abs();
    if uc < r / (r + t) {
        let wi = Vec3A::new(-wo.x, -wo.y, wo.z);
        return Some(BsdfSample {
            f: Rgb::splat(r / cos),
            wi,
            pdf: r / (r + t),
            specular: true,
            eta: 1.0,
        });
    }
    Some(BsdfSample {
        f: Rgb::splat(t / cos),
        wi: -wo,
        pdf: t / (r + t),
        specular: true,
        eta: 1.0,
    })
}

/// The generalized half vector of a pair of directions and the relative IOR on `wi`'s
/// side, facing +z; `None` for a degenerate pair or one a back-facing microfacet would join.
fn half_vector(wo: Vec3A, wi: Vec3A, eta: f32) -> Option<(Vec3A, f32, bool)> {
    let (cos_o, cos_i) = (wo.z, wi.z);
    if cos_o == 0.0 || cos_i == 0.0 {
        return None;
    }
    let reflect = cos_o * cos_i > 0.0;
    let etap = if reflect {
        1.0
    } else if cos_o > 0.0 {
        eta
    } else {
        1.0 / eta
    };
    let wm = wi * etap + wo;
    if wm.length_squared() == 0.0 {
        return None;
    }
    let wm = face_forward(wm.normalize(), Vec3A::Z);
    if wm.dot(wi) * cos_i < 0.0 || wm.dot(wo) * cos_o < 0.0 {
        return None;
    }
    Some((wm, etap, reflect))
}

/// f(wo, wi) of the rough dielectric (`eta` ≠ 1; microfacets not effectively smooth).
pub(crate) fn rough_f(wo: Vec3A, wi: Vec3A, eta: f32, d: &Microfacet, mode: Transport) -> f32 {
    let Some((wm, etap, reflect)) = half_vector(wo, wi, eta) else {
        return 0.0;
    };
    let fr = fr_dielectric(wo.dot(wm), eta);
    if reflect {
        return d.d(wm) * d.g(wo, wi) * fr / (4.0 * wi.z * wo.z).abs();
    }
    let denom = (wi.dot(wm) + wo.dot(wm) / etap).powi(2) * wi.z * wo.z;
    let ft = d.d(wm) * (1.0 - fr) * d.g(wo, wi) * (wi.dot(wm) * wo.dot(wm) / denom).abs();
    ft * mode.scale(etap)
}

/// Solid-angle pdf of [`sample_rough`] with the same `lobes`.
pub(crate) fn rough_pdf(wo: Vec3A, wi: Vec3A, eta: f32, d: &Microfacet, lobes: Lobes) -> f32 {
    let Some((wm, etap, reflect)) = half_vector(wo, wi, eta) else {
        return 0.0;
    };
    let fr = fr_dielectric(wo.dot(wm), eta);
    let (r, t) = lobes.mask(fr, 1.0 - fr);
    if r == 0.0 && t == 0.0 {
        return 0.0;
    }
    if reflect {
        d.pdf(wo, wm) / (4.0 * wo.dot(wm).abs()) * r / (r + t)
    } else {
        let denom = (wi.dot(wm) + wo.dot(wm) / etap).powi(2);
        let dwm_dwi = wi.dot(wm).abs() / denom;
        d.pdf(wo, wm) * dwm_dwi * t / (r + t)
    }
}

/// Samples the rough dielectric: a visible microfacet normal by `u`, then reflection or
/// refraction about it by `uc` in proportion to its Fresnel reflectance.
pub(crate) fn sample_rough(
    wo: Vec3A,
    eta: f32,
    d: &Microfacet,
    uc: f32,
    u: Vec2,
    lobes: Lobes,
    mode: Transport,
) -> Option<BsdfSample> {
    if wo.z == 0.0 {
        return None;
    }
    // Beckmann's sampler puts the normal on `wo`'s side; refraction needs it facing +z.
    let wm = face_forward(d.sample_wm(wo, u), Vec3A::Z);
    let fr = fr_dielectric(wo.dot(wm), eta);
    let (r, t) = lobes.mask(fr, 1.0 - fr);
    if r == 0.0 && t == 0.0 {
        return None;
    }
    let sample = if uc < r / (r + t) {
        let wi = reflect(wo, wm);
        if !same_hemisphere(wo, wi) {
            return None;
        }
        let pdf = d.pdf(wo, wm) / (4.0 * wo.dot(wm).abs()) * r / (r + t);
        let f = d.d(wm) * d.g(wo, wi) * fr / (4.0 * wi.z * wo.z).abs();
        BsdfSample {
            f: Rgb::splat(f),
            wi,
            pdf,
            specular: false,
            eta: 1.0,
        }
    } else {
        let (wi, etap) = refract(wo, wm, eta)?;
        if same_hemisphere(wo, wi) || wi.z == 0.0 {
            return None;
        }
        let denom = (wi.dot(wm) + wo.dot(wm) / etap).powi(2);
        let dwm_dwi = wi.dot(wm).abs() / denom;
        let pdf = d.pdf(wo, wm) * dwm_dwi * t / (r + t);
        let ft = (1.0 - fr)
            * d.d(wm)
            * d.g(wo, wi)
            * (wi.dot(wm) * wo.dot(wm) / (wi.z * wo.z * denom)).abs();
        BsdfSample {
            f: Rgb::splat(ft * mode.scale(etap)),
            wi,
            pdf,
            specular: false,
            eta: etap,
        }
    };
    (sample.pdf > 0.0 && sample.pdf.is_finite() && sample.f.is_finite()).then_some(sample)
}
