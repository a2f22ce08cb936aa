//! BSDFs in a local shading frame (z = shading normal), pbrt-v4's conventions.
//!
//! Owns scattering at one point: evaluation, importance sampling and pdfs for a closed
//! set of lobes. Directions point away from the surface; `wo` towards the viewer. It
//! must not know about lights, shapes or textures (materials resolve textures first).

mod beckmann;
mod dielectric;
mod diffuse_transmission;
mod fresnel;
mod layered;
pub mod measured;
mod microfacet;

use glam::{Vec2, Vec3A};

pub use beckmann::{Beckmann, Microfacet};
pub use dielectric::{Lobes, Transport};
pub use fresnel::{fr_complex, fr_dielectric};
pub use layered::{Base, Coat, Layered};
pub use microfacet::TrowbridgeReitz;

use crate::description::Rgb;

/// Orthonormal frame around a normal.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    /// Tangent.
    pub x: Vec3A,
    /// Bitangent.
    pub y: Vec3A,
    /// Normal.
    pub z: Vec3A,
}

impl Frame {
    /// Frame with `z = n` and `x` as close to `dpdu` as orthogonality allows.
    pub fn new(n: Vec3A, dpdu: Vec3A) -> Self {
        let mut x = dpdu - n * n.dot(dpdu);
        // Relative test: a dpdu (nearly) parallel to n gives no usable tangent.
        if x.length_squared() <= 1e-10 * dpdu.length_squared() || !x.is_finite() {
            x = n.any_orthonormal_vector();
        }
        // Re-orthogonalise so that to_local and to_world stay inverses.
        let y = n.cross(x.normalize()).normalize();
        Self {
            x: y.cross(n),
            y,
            z: n,
        }
    }

    /// A frame with `z = n` (unit) and some tangent (Duff et al.'s branchless basis): for
    /// BSDFs that look the same from every tangent, it saves [`Frame::new`]'s two
    /// square roots and divisions per vertex.
    #[inline]
    pub fn around(n: Vec3A) -> Self {
        let (x, y) = crate::geometry::transform::coordinate_system(n);
        Self { x, y, z: n }
    }

    /// World → local.
    #[inline]
    pub fn to_local(&self, v: Vec3A) -> Vec3A {
        Vec3A::new(v.dot(self.x), v.dot(self.y), v.dot(self.z))
    }

    /// Local → world.
    #[inline]
    pub fn to_world(&self, v: Vec3A) -> Vec3A {
        self.x * v.x + self.y * v.y + self.z * v.z
    }
}

/// The closed set of BSDFs.
///
/// Built once per path vertex and passed around by reference, so it is kept small: a
/// variant whose parameters outgrow the conductors' (the layered BSDF's 80 bytes) is
/// held out of line, where only hits on it pay for the allocation ([`BSDF_MAX_BYTES`]).
/// The tag is a plain `u32` (`repr`): in a niche of the microfacets' tag, as Rust lays
/// it out otherwise, reading it cost every vertex a dozen instructions in
/// [`Bsdf::is_isotropic`] alone.
#[derive(Clone, Debug)]
#[repr(u32)]
pub enum Bsdf {
    /// Lambertian reflection.
    Diffuse {
        /// Albedo.
        r: Rgb,
    },
    /// Perfectly smooth dielectric interface (reflection + refraction).
    SmoothDielectric {
        /// Relative IOR.
        eta: f32,
    },
    /// Microfacet dielectric interface (pbrt-v4's rough `dielectric`); `eta` ≠ 1.
    RoughDielectric {
        /// Relative IOR.
        eta: f32,
        /// Microfacet distribution.
        distrib: Microfacet,
    },
    /// pbrt-v4's stochastic layered BSDF: `coateddiffuse` and `coatedconductor`; boxed,
    /// since by value it made every BSDF 88 bytes.
    Layered(Box<Layered>),
    /// Thin dielectric slab: reflection + straight-through transmission.
    ThinDielectric {
        /// IOR.
        eta: f32,
    },
    /// Perfect mirror with conductor Fresnel.
    SmoothConductor {
        /// Real IOR.
        eta: Rgb,
        /// Absorption.
        k: Rgb,
        /// Factor on the Fresnel term, in [0, 1]; 1 for every pbrt-v4 conductor.
        scale: Rgb,
    },
    /// Microfacet conductor (Torrance–Sparrow).
    RoughConductor {
        /// Real IOR.
        eta: Rgb,
        /// Absorption.
        k: Rgb,
        /// Factor on the Fresnel term, in [0, 1]; 1 for every pbrt-v4 conductor.
        scale: Rgb,
        /// Microfacet distribution.
        distrib: Microfacet,
    },
    /// Lambertian reflection and Lambertian transmission.
    DiffuseTransmission {
        /// Reflectance.
        r: Rgb,
        /// Transmittance.
        t: Rgb,
    },
    /// pbrt-v4's `measured`: a tabulated BRDF ([`measured`]), shared, evaluated in
    /// `lanes`.
    Measured {
        /// The tables.
        brdf: std::sync::Arc<measured::MeasuredBrdf>,
        /// RGB or the path's wavelengths.
        lanes: measured::Lanes,
    },
}

/// The most bytes a [`Bsdf`] may take: the rough conductor's 52 (its largest variant
/// before layered materials) rounded up to the box's 8-byte alignment. A unit test holds
/// it, so that a new variant cannot grow every vertex of a diffuse scene unnoticed.
pub const BSDF_MAX_BYTES: usize = 56;

/// A sampled direction.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    /// BSDF value f(wo, wi) (for delta lobes: the lobe's weight divided by |cos θi|).
    pub f: Rgb,
    /// Incident direction (local).
    pub wi: Vec3A,
    /// Solid-angle pdf (for delta lobes: the discrete lobe probability).
    pub pdf: f32,
    /// Delta distribution: no MIS with light sampling.
    pub specular: bool,
    /// Relative IOR crossed, when the sample refracted (1 otherwise).
    pub eta: f32,
}

impl Bsdf {
    /// Whether the BSDF has only delta lobes (light sampling is useless).
    pub fn is_specular(&self) -> bool {
        matches!(
            self,
            Bsdf::SmoothDielectric { .. }
                | Bsdf::ThinDielectric { .. }
                | Bsdf::SmoothConductor { .. }
        ) || matches!(self, Bsdf::Layered(l) if l.is_specular())
    }

    /// Whether rotating the local frame about its normal changes nothing (no
    /// anisotropic lobe), so that any tangent will do ([`Frame::around`]).
    pub fn is_isotropic(&self) -> bool {
        match self {
            Bsdf::RoughConductor { distrib, .. } | Bsdf::RoughDielectric { distrib, .. } => {
                distrib.is_isotropic()
            }
            Bsdf::Layered(l) => l.is_isotropic(),
            Bsdf::Measured { brdf, .. } => brdf.is_isotropic(),
            _ => true,
        }
    }

    /// f(wo, wi) for non-delta lobes.
    pub fn f(&self, wo: Vec3A, wi: Vec3A) -> Rgb {
        match *self {
            Bsdf::Diffuse { r } if same_hemisphere(wo, wi) => r * std::f32::consts::FRAC_1_PI,
            Bsdf::RoughConductor {
                eta,
                k,
                scale,
                distrib,
            } => scale * rough_conductor_f(wo, wi, eta, k, &distrib),
            Bsdf::DiffuseTransmission { r, t } => diffuse_transmission::f(r, t, wo, wi),
            Bsdf::RoughDielectric { eta, distrib } => Rgb::splat(dielectric::rough_f(
                wo,
                wi,
                eta,
                &distrib,
                Transport::Radiance,
            )),
            Bsdf::Layered(ref l) => l.f(wo, wi),
            Bsdf::Measured { ref brdf, lanes } => brdf.f(wo, wi, lanes),
            _ => Rgb::ZERO,
        }
    }

    /// Solid-angle pdf of sampling `wi` given `wo`, for non-delta lobes.
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        match *self {
            Bsdf::Diffuse { .. } if same_hemisphere(wo, wi) => {
                wi.z.abs() * std::f32::consts::FRAC_1_PI
            }
            Bsdf::RoughConductor { distrib, .. } => {
                if !same_hemisphere(wo, wi) {
                    return 0.0;
                }
                let wm = wo + wi;
                if wm.length_squared() == 0.0 {
                    return 0.0;
                }
                let wm = face_forward(wm.normalize(), Vec3A::Z);
                distrib.pdf(wo, wm) / (4.0 * wo.dot(wm).abs())
            }
            Bsdf::DiffuseTransmission { r, t } => diffuse_transmission::pdf(r, t, wo, wi),
            Bsdf::RoughDielectric { eta, distrib } => {
                dielectric::rough_pdf(wo, wi, eta, &distrib, Lobes::All)
            }
            Bsdf::Layered(ref l) => l.pdf(wo, wi),
            Bsdf::Measured { ref brdf, .. } => brdf.pdf(wo, wi),
            _ => 0.0,
        }
    }

    /// Samples an incident direction. `uc` picks a lobe, `u` the direction.
    pub fn sample(&self, wo: Vec3A, uc: f32, u: Vec2) -> Option<BsdfSample> {
        if wo.z == 0.0 {
            return None;
        }
        match *self {
            Bsdf::Diffuse { r } => {
                let mut wi = cosine_hemisphere(u);
                if wo.z < 0.0 {
                    wi.z = -wi.z;
                }
                let pdf = wi.z.abs() * std::f32::consts::FRAC_1_PI;
                (pdf > 0.0).then(|| BsdfSample {
                    f: r * std::f32::consts::FRAC_1_PI,
                    wi,
                    pdf,
                    specular: false,
                    eta: 1.0,
                })
            }
            Bsdf::SmoothDielectric { eta } => dielectric::sample_smooth(wo, eta, uc),
            Bsdf::RoughDielectric { eta, distrib } => {
                dielectric::sample_rough(wo, eta, &distrib, uc, u, Lobes::All, Transport::Radiance)
            }
            Bsdf::Layered(ref l) => l.sample(wo, uc, u),
            Bsdf::ThinDielectric { eta } => dielectric::sample_thin(wo, eta, uc),
            Bsdf::SmoothConductor { eta, k, scale } => {
                let wi = Vec3A::new(-wo.x, -wo.y, wo.z);
                let f = scale * fr_complex(wi.z.abs(), eta, k) / wi.z.abs();
                Some(BsdfSample {
                    f,
                    wi,
                    pdf: 1.0,
                    specular: true,
                    eta: 1.0,
                })
            }
            Bsdf::RoughConductor {
                eta,
                k,
                scale,
                distrib,
            } => {
                let wm = distrib.sample_wm(wo, u);
                let wi = reflect(wo, wm);
                if !same_hemisphere(wo, wi) {
                    return None;
                }
                let pdf = distrib.pdf(wo, wm) / (4.0 * wo.dot(wm).abs());
                let f = scale * rough_conductor_f(wo, wi, eta, k, &distrib);
                (pdf > 0.0 && pdf.is_finite()).then_some(BsdfSample {
                    f,
                    wi,
                    pdf,
                    specular: false,
                    eta: 1.0,
                })
            }
            Bsdf::DiffuseTransmission { r, t } => diffuse_transmission::sample(r, t, wo, uc, u),
            Bsdf::Measured { ref brdf, lanes } => brdf.sample(wo, u, lanes),
        }
    }
}

fn rough_conductor_f(wo: Vec3A, wi: Vec3A, eta: Rgb, k: Rgb, d: &Microfacet) -> Rgb {
    if !same_hemisphere(wo, wi) {
        return Rgb::ZERO;
    }
    let (cos_o, cos_i) = (wo.z.abs(), wi.z.abs());
    if cos_o == 0.0 || cos_i == 0.0 {
        return Rgb::ZERO;
    }
    let wm = wi + wo;
    if wm.length_squared() == 0.0 {
        return Rgb::ZERO;
    }
    let wm = wm.normalize();
    let fr = fr_complex(wo.dot(wm).abs(), eta, k);
    fr * (d.d(wm) * d.g(wo, wi) / (4.0 * cos_o * cos_i))
}

/// Whether two local directions lie on the same side of the surface.
#[inline]
pub fn same_hemisphere(a: Vec3A, b: Vec3A) -> bool {
    a.z * b.z > 0.0
}

/// `v` flipped into the hemisphere of `n`.
#[inline]
pub fn face_forward(v: Vec3A, n: Vec3A) -> Vec3A {
    if v.dot(n) < 0.0 { -v } else { v }
}

/// Mirror `wo` about `n`.
#[inline]
pub fn reflect(wo: Vec3A, n: Vec3A) -> Vec3A {
    -wo + 2.0 * wo.dot(n) * n
}

/// Cosine-weighted direction on the +z hemisphere (Malley's method).
pub fn cosine_hemisphere(u: Vec2) -> Vec3A {
    let d = crate::camera::concentric_disk(u);
    let z = (1.0 - d.x * d.x - d.y * d.y).max(0.0).sqrt();
    Vec3A::new(d.x, d.y, z)
}

#[cfg(test)]
mod tests;
