//! pbrt-v4's stochastic layered BSDF, as its `coateddiffuse` and `coatedconductor` use it:
//! a dielectric coat on top of an opaque base (diffuse or conductor), with a homogeneous
//! slab of unit extinction, `thickness` thick, of single-scattering `albedo` and
//! Henyey–Greenstein asymmetry `g` between them. Two-sided: seen from below, it is mirrored.
//!
//! f, pdf and sampling are Monte Carlo estimates (random walks between the two
//! interfaces, `nsamples` of them for f and pdf, at most `maxdepth` events each). Their
//! random numbers come from a small generator seeded by a hash of the arguments, so each
//! is a deterministic function of (wo, wi) or (wo, uc, u): a farm render is bit-identical
//! to a local one. It must not know about textures, lights or the integrator: the
//! material hands it resolved parameters.

use glam::{Vec2, Vec3A};

use super::dielectric::{self, Lobes, Transport};
use super::{Bsdf, BsdfSample, Frame, Microfacet, same_hemisphere};
use crate::description::Rgb;
use crate::sampler::mix64;

const INV_4PI: f32 = 0.25 * std::f32::consts::FRAC_1_PI;

/// The dielectric coat.
#[derive(Clone, Copy, Debug)]
pub struct Coat {
    /// Relative IOR (coat over outside).
    pub eta: f32,
    /// Microfacets; `None` when smooth (and always for `eta` = 1, which pbrt-v4 treats
    /// as a smooth, invisible interface).
    pub distrib: Option<Microfacet>,
}

impl Coat {
    /// A coat of IOR `eta` (0 reads as 1, as pbrt-v4 has it).
    pub fn new(eta: f32, distrib: Option<Microfacet>) -> Self {
        let eta = if eta == 0.0 { 1.0 } else { eta };
        let distrib = if eta == 1.0 { None } else { distrib };
        Self { eta, distrib }
    }

    fn specular(&self) -> bool {
        self.distrib.is_none()
    }

    fn f(&self, wo: Vec3A, wi: Vec3A, mode: Transport) -> f32 {
        match &self.distrib {
            None => 0.0,
            Some(d) => dielectric::rough_f(wo, wi, self.eta, d, mode),
        }
    }

    fn pdf(&self, wo: Vec3A, wi: Vec3A, lobes: Lobes) -> f32 {
        match &self.distrib {
            None => 0.0,
            Some(d) => dielectric::rough_pdf(wo, wi, self.eta, d, lobes),
        }
    }

    fn sample(
        &self,
        wo: Vec3A,
        uc: f32,
        u: Vec2,
        mode: Transport,
        lobes: Lobes,
    ) -> Option<BsdfSample> {
        match &self.distrib {
            None => dielectric::sample_smooth_lobes(wo, self.eta, uc, lobes, mode),
            Some(d) => dielectric::sample_rough(wo, self.eta, d, uc, u, lobes, mode),
        }
        .filter(usable)
    }
}

/// The opaque base under the coat.
#[derive(Clone, Copy, Debug)]
pub enum Base {
    /// Lambertian (`coateddiffuse`).
    Diffuse {
        /// Albedo.
        r: Rgb,
    },
    /// Conductor (`coatedconductor`), optical constants relative to the coat.
    Conductor {
        /// Real IOR.
        eta: Rgb,
        /// Absorption.
        k: Rgb,
        /// Microfacets; `None` when smooth.
        distrib: Option<Microfacet>,
    },
}

impl Base {
    fn bsdf(&self) -> Bsdf {
        match *self {
            Base::Diffuse { r } => Bsdf::Diffuse { r },
            Base::Conductor {
                eta,
                k,
                distrib: None,
            } => Bsdf::SmoothConductor {
                eta,
                k,
                scale: Rgb::ONE,
            },
            Base::Conductor {
                eta,
                k,
                distrib: Some(distrib),
            } => Bsdf::RoughConductor {
                eta,
                k,
                scale: Rgb::ONE,
                distrib,
            },
        }
    }

    fn specular(&self) -> bool {
        matches!(self, Base::Conductor { distrib: None, .. })
    }

    fn sample(&self, wo: Vec3A, uc: f32, u: Vec2) -> Option<BsdfSample> {
        self.bsdf().sample(wo, uc, u).filter(usable)
    }
}

/// A coat over a base with the slab between them.
#[derive(Clone, Copy, Debug)]
pub struct Layered {
    /// Top interface.
    pub coat: Coat,
    /// Bottom interface.
    pub base: Base,
    /// Slab thickness in mean free paths (pbrt-v4 clamps it above 0).
    pub thickness: f32,
    /// Single-scattering albedo of the slab; zero: it only absorbs.
    pub albedo: Rgb,
    /// Henyey–Greenstein asymmetry, in [-1, 1].
    pub g: f32,
    /// Most scattering events of one walk.
    pub max_depth: u32,
    /// Walks per f and pdf estimate.
    pub n_samples: u32,
}

/// A sample worth continuing a walk with (pbrt-v4 drops zero values, pdfs and grazing ones).
fn usable(s: &BsdfSample) -> bool {
    s.f != Rgb::ZERO && s.pdf > 0.0 && s.wi.z != 0.0
}

/// Transmittance through a vertical distance `dz` along `w` (unit extinction).
fn tr(dz: f32, w: Vec3A) -> f32 {
    if dz.abs() <= f32::MIN_POSITIVE {
        1.0
    } else {
        (-(dz / w.z).abs()).exp()
    }
}

fn power_heuristic(f: f32, g: f32) -> f32 {
    let (f2, g2) = (f * f, g * g);
    if f2.is_infinite() {
        return 1.0;
    }
    if f2 + g2 == 0.0 { 0.0 } else { f2 / (f2 + g2) }
}

/// Henyey–Greenstein phase function of `cos` = wo·wi (both pointing away from the point,
/// so g > 0 favours wi ≈ −wo).
fn hg(cos: f32, g: f32) -> f32 {
    let denom = 1.0 + g * g + 2.0 * g * cos;
    INV_4PI * (1.0 - g * g) / (denom * denom.max(0.0).sqrt())
}

/// Samples [`hg`] about `wo`: the direction and its pdf (= the phase function's value).
fn hg_sample(wo: Vec3A, g: f32, u: Vec2) -> (Vec3A, f32) {
    let cos = if g.abs() < 1e-3 {
        1.0 - 2.0 * u.x
    } else {
        let s = (1.0 - g * g) / (1.0 + g - 2.0 * g * u.x);
        -(1.0 + g * g - s * s) / (2.0 * g)
    }
    .clamp(-1.0, 1.0);
    let sin = (1.0 - cos * cos).max(0.0).sqrt();
    let phi = 2.0 * std::f32::consts::PI * u.y;
    let wi = Frame::around(wo).to_world(Vec3A::new(sin * phi.cos(), sin * phi.sin(), cos));
    (wi, hg(cos, g))
}

/// The walks' random numbers: splitmix64 from a hash of the estimate's arguments.
struct Rng(u64);

impl Rng {
    fn new(values: &[f32]) -> Self {
        let mut h = 0x243F_6A88_85A3_08D3u64;
        for v in values {
            h = mix64(h ^ u64::from(v.to_bits()));
        }
        Self(h)
    }

    fn uniform(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        ((mix64(self.0) >> 40) as f32 * (1.0 / (1u64 << 24) as f32)).min(1.0 - f32::EPSILON / 2.0)
    }

    fn u2(&mut self) -> Vec2 {
        let x = self.uniform();
        Vec2::new(x, self.uniform())
    }
}

impl Layered {
    /// Only delta lobes: smooth coat, smooth conductor, nothing scattering between.
    /// Out of line, as [`Layered::is_isotropic`]: inlined, they lengthened [`Bsdf`]'s
    /// queries for every other BSDF.
    #[inline(never)]
    pub fn is_specular(&self) -> bool {
        self.coat.specular() && self.base.specular() && self.albedo == Rgb::ZERO
    }

    /// No anisotropic microfacets in either interface.
    #[inline(never)]
    pub fn is_isotropic(&self) -> bool {
        let iso = |d: &Option<Microfacet>| d.as_ref().is_none_or(Microfacet::is_isotropic);
        iso(&self.coat.distrib)
            && match &self.base {
                Base::Diffuse { .. } => true,
                Base::Conductor { distrib, .. } => iso(distrib),
            }
    }

    /// Seen from below, the layers are mirrored.
    fn upper(wo: Vec3A, wi: Vec3A) -> (Vec3A, Vec3A) {
        if wo.z < 0.0 { (-wo, -wi) } else { (wo, wi) }
    }

    /// Stochastic estimate of f(wo, wi); zero unless both lie on one side (the base is opaque).
    pub fn f(&self, wo: Vec3A, wi: Vec3A) -> Rgb {
        let (wo, wi) = Self::upper(wo, wi);
        if !same_hemisphere(wo, wi) {
            return Rgb::ZERO;
        }
        let n = self.n_samples.max(1);
        let mut f = Rgb::splat(n as f32 * self.coat.f(wo, wi, Transport::Radiance));
        let mut rng = Rng::new(&[wo.x, wo.y, wo.z, wi.x, wi.y, wi.z]);
        for _ in 0..n {
            f += self.walk_f(wo, wi, &mut rng);
        }
        f / n as f32
    }

    /// One walk of [`Layered::f`]: into the slab through the coat, bouncing between base and
    /// coat, each vertex connected to `wi` through a presampled refraction of the coat.
    fn walk_f(&self, wo: Vec3A, wi: Vec3A, rng: &mut Rng) -> Rgb {
        let (radiance, importance) = (Transport::Radiance, Transport::Importance);
        let mut f = Rgb::ZERO;
        let Some(wos) =
            self.coat
                .sample(wo, rng.uniform(), rng.u2(), radiance, Lobes::Transmission)
        else {
            return f;
        };
        let Some(wis) =
            self.coat
                .sample(wi, rng.uniform(), rng.u2(), importance, Lobes::Transmission)
        else {
            return f;
        };
        let thick = self.thickness;
        let coat_specular = self.coat.specular();
        let mut beta = wos.f * wos.wi.z.abs() / wos.pdf;
        let (mut z, mut w) = (thick, wos.wi);
        for depth in 0..self.max_depth {
            if depth > 3 && beta.max_element() < 0.25 {
                let q = (1.0 - beta.max_element()).max(0.0);
                if rng.uniform() < q {
                    break;
                }
                beta /= 1.0 - q;
            }
            if self.albedo == Rgb::ZERO {
                z = if z == thick { 0.0 } else { thick };
                beta *= tr(thick, w);
            } else {
                let dz = -(1.0 - rng.uniform()).ln() * w.z.abs();
                let zp = if w.z > 0.0 { z + dz } else { z - dz };
                if 0.0 < zp && zp < thick {
                    // Scattered in the slab: connect to wi, then follow the phase function.
                    let p_wis = hg((-w).dot(-wis.wi), self.g);
                    let wt = if coat_specular {
                        1.0
                    } else {
                        power_heuristic(wis.pdf, p_wis)
                    };
                    f += beta * self.albedo * p_wis * wt * tr(zp - thick, wis.wi) * wis.f / wis.pdf;
                    let (wn, p) = hg_sample(-w, self.g, rng.u2());
                    if p == 0.0 || wn.z == 0.0 {
                        continue;
                    }
                    beta *= self.albedo; // p / pdf = 1
                    w = wn;
                    z = zp;
                    if w.z > 0.0 && !coat_specular {
                        let f_exit = self.coat.f(-w, wi, radiance);
                        if f_exit != 0.0 {
                            let exit_pdf = self.coat.pdf(-w, wi, Lobes::Transmission);
                            let wt = power_heuristic(p, exit_pdf);
                            f += beta * tr(zp - thick, w) * f_exit * wt;
                        }
                    }
                    continue;
                }
                z = zp.clamp(0.0, thick);
            }
            if z == thick {
                // Back at the coat from below: reflect down again.
                let Some(bs) =
                    self.coat
                        .sample(-w, rng.uniform(), rng.u2(), radiance, Lobes::Reflection)
                else {
                    break;
                };
                beta *= bs.f * bs.wi.z.abs() / bs.pdf;
                w = bs.wi;
            } else {
                let base = self.base.bsdf();
                if !self.base.specular() {
                    let wt = if coat_specular {
                        1.0
                    } else {
                        power_heuristic(wis.pdf, base.pdf(-w, -wis.wi))
                    };
                    f += beta
                        * base.f(-w, -wis.wi)
                        * wis.wi.z.abs()
                        * wt
                        * tr(thick, wis.wi)
                        * wis.f
                        / wis.pdf;
                }
                let Some(bs) = self.base.sample(-w, rng.uniform(), rng.u2()) else {
                    break;
                };
                beta *= bs.f * bs.wi.z.abs() / bs.pdf;
                w = bs.wi;
                if !coat_specular {
                    let f_exit = self.coat.f(-w, wi, radiance);
                    if f_exit != 0.0 {
                        let wt = if self.base.specular() {
                            1.0
                        } else {
                            power_heuristic(bs.pdf, self.coat.pdf(-w, wi, Lobes::Transmission))
                        };
                        f += beta * tr(thick, bs.wi) * f_exit * wt;
                    }
                }
            }
        }
        f
    }

    /// Stochastic estimate of the density [`Layered::sample`] draws `wi` with, mixed with
    /// a uniform one as pbrt-v4 does (a tenth); zero on the other side.
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        let (wo, wi) = Self::upper(wo, wi);
        if !same_hemisphere(wo, wi) {
            return 0.0;
        }
        let n = self.n_samples.max(1);
        let mut rng = Rng::new(&[wi.x, wi.y, wi.z, wo.x, wo.y, wo.z]);
        let mut sum = n as f32 * self.coat.pdf(wo, wi, Lobes::Reflection);
        let base = self.base.bsdf();
        for _ in 0..n {
            let wos = self.coat.sample(
                wo,
                rng.uniform(),
                rng.u2(),
                Transport::Radiance,
                Lobes::Transmission,
            );
            let wis = self.coat.sample(
                wi,
                rng.uniform(),
                rng.u2(),
                Transport::Importance,
                Lobes::Transmission,
            );
            let (Some(wos), Some(wis)) = (wos, wis) else {
                continue;
            };
            if self.coat.specular() {
                sum += base.pdf(-wos.wi, -wis.wi);
                continue;
            }
            let Some(rs) = self.base.sample(-wos.wi, rng.uniform(), rng.u2()) else {
                continue;
            };
            if self.base.specular() {
                sum += self.coat.pdf(-rs.wi, wi, Lobes::All);
            } else {
                let r_pdf = base.pdf(-wos.wi, -wis.wi);
                sum += power_heuristic(wis.pdf, r_pdf) * r_pdf;
                let t_pdf = self.coat.pdf(-rs.wi, wi, Lobes::All);
                sum += power_heuristic(rs.pdf, t_pdf) * t_pdf;
            }
        }
        0.1 * INV_4PI + 0.9 * sum / n as f32
    }

    /// Samples a direction by one walk. Its weight f·|cos θi|/pdf is the walk's; a
    /// non-specular sample reports [`Layered::pdf`] (for MIS) with f scaled to keep that
    /// weight, as pbrt-v4's integrator does with its `pdfIsProportional` samples.
    pub fn sample(&self, wo: Vec3A, uc: f32, u: Vec2) -> Option<BsdfSample> {
        let flip = wo.z < 0.0;
        let wo_up = if flip { -wo } else { wo };
        let radiance = Transport::Radiance;
        let bs = self.coat.sample(wo_up, uc, u, radiance, Lobes::All)?;
        let done = |mut s: BsdfSample| {
            if flip {
                s.wi = -s.wi;
            }
            if !s.specular {
                let pdf = self.pdf(wo, s.wi);
                if pdf <= 0.0 {
                    return None;
                }
                s.f *= pdf / s.pdf;
                s.pdf = pdf;
            }
            s.eta = 1.0;
            (s.f.is_finite() && s.pdf.is_finite()).then_some(s)
        };
        if same_hemisphere(wo_up, bs.wi) {
            return done(bs);
        }
        let mut rng = Rng::new(&[wo_up.x, wo_up.y, wo_up.z, uc, u.x, u.y]);
        let mut specular = bs.specular;
        // pbrt-v4 multiplies f and pdf separately; their ratio (the weight) and the pdf
        // of the interface events alone say the same without underflowing on long walks
        // through a scattering slab (each phase event multiplies both by its density).
        let mut weight = bs.f * bs.wi.z.abs() / bs.pdf;
        let mut pdf = bs.pdf;
        let (mut z, mut w) = (self.thickness, bs.wi);
        let thick = self.thickness;
        for depth in 0..self.max_depth {
            let rr_beta = weight.max_element();
            if depth > 3 && rr_beta < 0.25 {
                let q = (1.0 - rr_beta).max(0.0);
                if rng.uniform() < q {
                    return None;
                }
                weight /= 1.0 - q;
            }
            if w.z == 0.0 {
                return None;
            }
            if self.albedo != Rgb::ZERO {
                let dz = -(1.0 - rng.uniform()).ln() * w.z.abs();
                let zp = if w.z > 0.0 { z + dz } else { z - dz };
                if zp == z {
                    return None;
                }
                if 0.0 < zp && zp < thick {
                    let (wn, p) = hg_sample(-w, self.g, rng.u2());
                    if p == 0.0 || wn.z == 0.0 {
                        return None;
                    }
                    weight *= self.albedo; // the phase function's value over its pdf is 1
                    specular = false;
                    w = wn;
                    z = zp;
                    continue;
                }
                z = zp.clamp(0.0, thick);
            } else {
                z = if z == thick { 0.0 } else { thick };
                weight *= tr(thick, w);
            }
            let s = if z == 0.0 {
                self.base.sample(-w, rng.uniform(), rng.u2())?
            } else {
                self.coat
                    .sample(-w, rng.uniform(), rng.u2(), radiance, Lobes::All)?
            };
            let exits = z != 0.0 && !same_hemisphere(-w, s.wi);
            weight *= s.f / s.pdf;
            pdf *= s.pdf;
            specular &= s.specular;
            w = s.wi;
            if exits {
                // Transmitted through the coat: out of the layers.
                return done(BsdfSample {
                    f: weight * pdf,
                    wi: w,
                    pdf,
                    specular,
                    eta: 1.0,
                });
            }
            weight *= s.wi.z.abs();
        }
        None
    }
}
