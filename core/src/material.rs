//! Materials: described parameters + textures → a [`Bsdf`] at a surface point.
//!
//! Owns the mapping from pbrt-v4 material parameters (roughness remapping, conductor
//! `reflectance`) to BSDF lobes, with textures looked up by [`crate::texture`], and
//! `mix`'s choice of one material per hit ([`mix`]), pbrt-v4's layered materials'
//! coat and base ([`layered`]). It must not sample anything or know about lights.

mod layered;
mod mix;

use crate::bsdf::{Beckmann, Bsdf, Microfacet, TrowbridgeReitz};
use crate::description::{ConductorSpec, MaterialDesc, MicrofacetKind, Rgb, RgbTexture, Roughness};
use crate::spectrum::Channels;
use crate::texture::{Texture, TextureCtx, eval, eval_float};

pub use layered::LayeredMaterial;
pub use mix::MAX_MIX_DEPTH;

/// A material ready for shading.
#[derive(Clone, Debug)]
pub enum Material {
    /// Lambertian.
    Diffuse {
        /// Albedo.
        reflectance: RgbTexture,
    },
    /// Smooth dielectric.
    Dielectric {
        /// Relative IOR.
        eta: f32,
        /// IOR as a spectrum: spectral transport disperses ([`Channels::disperse`]).
        dispersion: Option<u32>,
    },
    /// Smooth thin dielectric.
    ThinDielectric {
        /// IOR.
        eta: f32,
    },
    /// Conductor.
    Conductor {
        /// Optical constants.
        spec: ConductorSpec,
        /// α values; `None` when effectively smooth.
        distrib: Option<Microfacet>,
    },
    /// Microfacet dielectric.
    RoughDielectric {
        /// Relative IOR (≠ 1).
        eta: f32,
        /// IOR as a spectrum.
        dispersion: Option<u32>,
        /// Microfacet distribution.
        distrib: Microfacet,
    },
    /// Dielectric whose roughness is a texture: α found per hit (smooth where it is 0).
    TexturedDielectric {
        /// Relative IOR (≠ 1).
        eta: f32,
        /// IOR as a spectrum.
        dispersion: Option<u32>,
        /// The roughness textures.
        roughness: Roughness,
    },
    /// `coateddiffuse` or `coatedconductor` ([`layered`]).
    Layered(Box<LayeredMaterial>),
    /// Conductor whose roughness is a texture: α found per hit.
    TexturedConductor {
        /// Optical constants.
        spec: ConductorSpec,
        /// The roughness textures.
        roughness: Roughness,
    },
    /// No surface: rays continue through.
    Interface,
    /// `mix`: one of two materials per hit ([`mix`]).
    Mix(Box<mix::Mix>),
    /// Lambertian reflection and transmission.
    DiffuseTransmission {
        /// Reflectance (before `scale`).
        reflectance: RgbTexture,
        /// Transmittance (before `scale`).
        transmittance: RgbTexture,
        /// Factor on both.
        scale: f32,
    },
    /// pbrt-v4's `measured`: the tables of `asset`, found by [`Material::resolve_measured`]
    /// (black until then).
    Measured {
        /// The table's asset.
        asset: crate::description::AssetId,
        /// The built tables.
        brdf: Option<std::sync::Arc<crate::bsdf::measured::MeasuredBrdf>>,
    },
    /// A material under a bump or normal map ([`crate::surface::bump`]): its BSDF is the
    /// inner one's, in the frame of the perturbed shading normal.
    Bumped(Box<crate::surface::bump::Bumped>),
}

impl Material {
    /// Converts every material of a description (a `mix` reads the others), pushing a
    /// warning for every parameter that is not honoured; refuses a `mix` that names a
    /// material that does not exist or nests deeper than [`MAX_MIX_DEPTH`] (a cycle).
    pub fn build_all(
        descs: &[MaterialDesc],
        warnings: &mut Vec<String>,
    ) -> Result<Vec<Self>, String> {
        (0..descs.len())
            .map(|i| mix::build(descs, i, 0, warnings))
            .collect()
    }

    /// Converts a description that is not a `mix` (a `mix` reads other materials:
    /// [`Material::build_all`]); pushes a warning for every parameter that is not
    /// honoured.
    pub fn new(desc: &MaterialDesc, warnings: &mut Vec<String>) -> Self {
        match desc {
            MaterialDesc::Diffuse { reflectance } => Material::Diffuse {
                reflectance: *reflectance,
            },
            // pbrt-v4: an index of 1 is an invisible interface, however rough.
            MaterialDesc::Dielectric {
                eta,
                roughness,
                dispersion,
            } => {
                let (eta, dispersion) = (*eta, *dispersion);
                match constant_alphas(roughness) {
                    _ if eta == 1.0 && dispersion.is_none() => {
                        Material::Dielectric { eta, dispersion }
                    }
                    Some(Some(distrib)) => Material::RoughDielectric {
                        eta,
                        dispersion,
                        distrib,
                    },
                    Some(None) => Material::Dielectric { eta, dispersion },
                    None => Material::TexturedDielectric {
                        eta,
                        dispersion,
                        roughness: *roughness,
                    },
                }
            }
            MaterialDesc::ThinDielectric { eta } => Material::ThinDielectric { eta: *eta },
            MaterialDesc::Conductor { spec, roughness } => match constant_alphas(roughness) {
                Some(distrib) => Material::Conductor {
                    spec: *spec,
                    distrib,
                },
                None => Material::TexturedConductor {
                    spec: *spec,
                    roughness: *roughness,
                },
            },
            MaterialDesc::Interface => Material::Interface,
            MaterialDesc::DiffuseTransmission {
                reflectance,
                transmittance,
                scale,
            } => Material::DiffuseTransmission {
                reflectance: *reflectance,
                transmittance: *transmittance,
                scale: *scale,
            },
            MaterialDesc::CoatedDiffuse { .. } | MaterialDesc::CoatedConductor { .. } => {
                Material::Layered(Box::new(LayeredMaterial::new(desc)))
            }
            MaterialDesc::Measured { asset } => Material::Measured {
                asset: *asset,
                brdf: None,
            },
            // Resolved by `build_all`; alone it has nothing to mix.
            MaterialDesc::Mix { .. } | MaterialDesc::Bumped { .. } => {
                warnings.push("a mix material built without its components is black".into());
                Material::Diffuse {
                    reflectance: RgbTexture::Constant(Rgb::ZERO),
                }
            }
        }
    }

    /// Whether a ray meeting it can go on by a delta lobe (smooth glass and metal) or
    /// straight through (an interface): where a caustic can begin.
    pub fn can_scatter_specularly(&self) -> bool {
        match self {
            Material::Diffuse { .. }
            | Material::DiffuseTransmission { .. }
            | Material::Measured { .. }
            | Material::TexturedConductor { .. } => false,
            Material::Mix(m) => m.materials.iter().any(Material::can_scatter_specularly),
            Material::Bumped(b) => b.material.can_scatter_specularly(),
            Material::Conductor { distrib, .. } => distrib.is_none(),
            Material::RoughDielectric { .. } => false,
            // Smooth where its roughness texture is 0.
            Material::TexturedDielectric { .. } => true,
            // A smooth coat reflects like a mirror whatever lies under it.
            Material::Layered(l) => l.can_scatter_specularly(),
            Material::Dielectric { .. } | Material::ThinDielectric { .. } | Material::Interface => {
                true
            }
        }
    }

    /// The BSDF at the hit `ctx`, in the lanes `ch`, or `None` for an interface.
    pub fn bsdf(&self, ctx: &TextureCtx, textures: &[Texture], ch: &Channels) -> Option<Bsdf> {
        let albedo = |t: &RgbTexture| ch.albedo(eval(t, ctx, textures).clamp(Rgb::ZERO, Rgb::ONE));
        Some(match self {
            Material::Diffuse { reflectance } => Bsdf::Diffuse {
                r: albedo(reflectance),
            },
            Material::Dielectric { eta, dispersion } => Bsdf::SmoothDielectric {
                eta: eta_at(*eta, *dispersion, ch),
            },
            Material::ThinDielectric { eta } => Bsdf::ThinDielectric { eta: *eta },
            Material::Conductor { spec, distrib } => conductor(spec, *distrib, ctx, textures, ch),
            Material::TexturedConductor { spec, roughness } => {
                let (u, v) = (
                    eval_float(&roughness.u, ctx, textures),
                    eval_float(&roughness.v, ctx, textures),
                );
                conductor(spec, alphas(roughness, u, v), ctx, textures, ch)
            }
            Material::RoughDielectric {
                eta,
                dispersion,
                distrib,
            } => Bsdf::RoughDielectric {
                eta: eta_at(*eta, *dispersion, ch),
                distrib: *distrib,
            },
            Material::TexturedDielectric {
                eta,
                dispersion,
                roughness,
            } => {
                let (u, v) = (
                    eval_float(&roughness.u, ctx, textures),
                    eval_float(&roughness.v, ctx, textures),
                );
                let eta = eta_at(*eta, *dispersion, ch);
                match alphas(roughness, u, v) {
                    Some(distrib) => Bsdf::RoughDielectric { eta, distrib },
                    None => Bsdf::SmoothDielectric { eta },
                }
            }
            Material::Layered(l) => Bsdf::Layered(l.boxed_bsdf(ctx, textures, ch)),
            Material::Interface => return None,
            Material::Measured { brdf, .. } => match brdf {
                Some(brdf) => Bsdf::Measured {
                    brdf: brdf.clone(),
                    lanes: ch.lanes(),
                },
                None => Bsdf::Diffuse { r: Rgb::ZERO },
            },
            Material::Mix(m) => return m.choose(ctx, textures).bsdf(ctx, textures, ch),
            Material::Bumped(b) => return b.material.bsdf(ctx, textures, ch),
            Material::DiffuseTransmission {
                reflectance,
                transmittance,
                scale,
            } => {
                let r = (*scale * eval(reflectance, ctx, textures)).clamp(Rgb::ZERO, Rgb::ONE);
                let t = (*scale * eval(transmittance, ctx, textures)).clamp(Rgb::ZERO, Rgb::ONE);
                Bsdf::DiffuseTransmission {
                    r: ch.albedo(r),
                    t: ch.albedo(t),
                }
            }
        })
    }

    /// Gives `measured` materials (within a mix or under a bump map too) their tables
    /// from `tables`, by asset.
    pub fn resolve_measured(
        &mut self,
        tables: &std::collections::HashMap<
            crate::description::AssetId,
            std::sync::Arc<crate::bsdf::measured::MeasuredBrdf>,
        >,
    ) {
        match self {
            Material::Measured { asset, brdf } => *brdf = tables.get(asset).cloned(),
            Material::Mix(m) => m
                .materials
                .iter_mut()
                .for_each(|x| x.resolve_measured(tables)),
            Material::Bumped(b) => b.material.resolve_measured(tables),
            _ => {}
        }
    }

    /// For spectral transport: conductors' RGB eta and k as spectra added to `spectra`
    /// (upsampled once here rather than at every hit), so every conductor reads its
    /// constants by index.
    pub fn measure_conductors(&mut self, spectra: &mut Vec<crate::spectrum::Spectrum>) {
        let spec = match self {
            Material::Conductor { spec, .. } | Material::TexturedConductor { spec, .. } => spec,
            Material::Layered(l) => match l.conductor_mut() {
                Some(spec) => spec,
                None => return,
            },
            Material::Mix(m) => {
                for x in &mut m.materials {
                    x.measure_conductors(spectra);
                }
                return;
            }
            Material::Bumped(b) => return b.material.measure_conductors(spectra),
            _ => return,
        };
        if let ConductorSpec::EtaK { eta, k } = *spec {
            let mut add = |rgb: Rgb| {
                spectra.push(crate::spectrum::Spectrum::unbounded_srgb(rgb.to_array()));
                (spectra.len() - 1) as u32
            };
            let spectra = [add(eta), add(k)];
            *spec = ConductorSpec::Measured { eta, k, spectra };
        }
    }
}

/// A dielectric's index of refraction in the lanes `ch`.
#[inline]
fn eta_at(eta: f32, dispersion: Option<u32>, ch: &Channels) -> f32 {
    match dispersion {
        None => eta,
        Some(i) => ch.disperse(i, eta),
    }
}

/// A conductor's BSDF with α values `distrib`.
#[inline]
fn conductor(
    spec: &ConductorSpec,
    distrib: Option<Microfacet>,
    ctx: &TextureCtx,
    textures: &[Texture],
    ch: &Channels,
) -> Bsdf {
    let (eta, k, scale) = conductor_constants(spec, ctx, textures, ch);
    match distrib {
        None => Bsdf::SmoothConductor { eta, k, scale },
        Some(d) => Bsdf::RoughConductor {
            eta,
            k,
            scale,
            distrib: d,
        },
    }
}

/// A conductor's (eta, k, scale) at a hit, in the lanes `ch`.
#[inline]
fn conductor_constants(
    spec: &ConductorSpec,
    ctx: &TextureCtx,
    textures: &[Texture],
    ch: &Channels,
) -> (Rgb, Rgb, Rgb) {
    match spec {
        ConductorSpec::EtaK { eta, k } => (ch.unbounded(*eta), ch.unbounded(*k), Rgb::ONE),
        ConductorSpec::Measured { eta, k, spectra } => (
            ch.spectrum(spectra[0], *eta),
            ch.spectrum(spectra[1], *k),
            Rgb::ONE,
        ),
        ConductorSpec::ScaledEtaK { eta, k, scale } => (
            ch.unbounded(*eta),
            ch.unbounded(*k),
            ch.albedo(scale.clamp(Rgb::ZERO, Rgb::ONE)),
        ),
        // pbrt-v4: eta = 1 and k chosen so that normal-incidence Fresnel equals r.
        ConductorSpec::Reflectance(r) => {
            let r = ch.albedo(eval(r, ctx, textures).clamp(Rgb::ZERO, Rgb::ONE));
            let r = r.clamp(Rgb::ZERO, Rgb::splat(0.9999));
            (
                Rgb::ONE,
                2.0 * r.map(f32::sqrt) / (Rgb::ONE - r).map(f32::sqrt),
                Rgb::ONE,
            )
        }
    }
}

/// α values for a roughness that is constant (`None` where it is a texture), `None`
/// inside when the surface is effectively smooth.
fn constant_alphas(r: &Roughness) -> Option<Option<Microfacet>> {
    Some(alphas(r, r.u.constant()?, r.v.constant()?))
}

/// α values for a roughness of values `u`, `v`, or `None` when the surface is
/// effectively smooth.
fn alphas(r: &Roughness, u: f32, v: f32) -> Option<Microfacet> {
    let map = |x: f32| {
        if r.remap {
            TrowbridgeReitz::roughness_to_alpha(x)
        } else {
            x
        }
    };
    let (alpha_x, alpha_y) = (map(u), map(v));
    if (TrowbridgeReitz { alpha_x, alpha_y }).effectively_smooth() {
        return None;
    }
    Some(match r.distribution {
        MicrofacetKind::TrowbridgeReitz => {
            Microfacet::TrowbridgeReitz(TrowbridgeReitz { alpha_x, alpha_y })
        }
        MicrofacetKind::Beckmann => Microfacet::Beckmann(Beckmann { alpha_x, alpha_y }),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::description::FloatTexture;

    #[test]
    fn scaled_conductor_scales_the_fresnel_term_at_every_angle() {
        let (eta, k) = (Rgb::new(0.2, 0.92, 1.1), Rgb::new(3.9, 2.45, 2.14));
        let roughness = Roughness {
            u: 0.1.into(),
            v: 0.1.into(),
            remap: false,
            distribution: MicrofacetKind::Beckmann,
        };
        let build = |spec| {
            let m = Material::new(
                &MaterialDesc::Conductor { spec, roughness },
                &mut Vec::new(),
            );
            m.bsdf(&TextureCtx::at_uv(glam::Vec2::ZERO), &[], &Channels::Rgb)
                .unwrap()
        };
        let plain = build(ConductorSpec::EtaK { eta, k });
        let scale = Rgb::new(0.3, 0.5, 1.0);
        let scaled = build(ConductorSpec::ScaledEtaK { eta, k, scale });
        // pbrt's reflectance form with the same normal-incidence value: equal head-on,
        // brighter at grazing angles, where its Fresnel term rises towards 1 (measured at
        // 83°: 2.5× in red, 1.8× in green).
        let f0 = crate::bsdf::fr_complex(1.0, eta, k);
        let reflectance = build(ConductorSpec::Reflectance(RgbTexture::Constant(scale * f0)));
        let mirror = |w: glam::Vec3A| glam::Vec3A::new(-w.x, -w.y, w.z);
        for theta in [0.1f32, 0.8, 1.2, 1.45] {
            let wo = glam::Vec3A::new(theta.sin(), 0.0, theta.cos());
            let (a, b) = (plain.f(wo, mirror(wo)), scaled.f(wo, mirror(wo)));
            assert!(a.x > 0.0);
            assert!(
                ((b / a) - scale).abs().max_element() < 1e-5,
                "{theta}: {a} {b}"
            );
            let r = reflectance.f(wo, mirror(wo));
            if theta < 0.2 {
                assert!(((r / b) - Rgb::ONE).abs().max_element() < 0.02, "{r} {b}");
            } else if theta > 1.4 {
                assert!(r.x > 2.0 * b.x && r.y > 1.5 * b.y, "{r} {b}");
            }
        }
    }

    #[test]
    fn roughness_remapping_follows_pbrt() {
        let r = Roughness {
            u: 0.25.into(),
            v: 0.25.into(),
            remap: true,
            distribution: Default::default(),
        };
        assert!(
            matches!(constant_alphas(&r).unwrap(), Some(Microfacet::TrowbridgeReitz(t)) if t.alpha_x == 0.5)
        );
        let raw = Roughness {
            u: 0.25.into(),
            v: 0.01.into(),
            remap: false,
            distribution: Default::default(),
        };
        assert!(
            matches!(constant_alphas(&raw).unwrap(), Some(Microfacet::TrowbridgeReitz(t)) if t.alpha_y == 0.01)
        );
        assert!(
            constant_alphas(&Roughness {
                u: 0.0.into(),
                v: 0.0.into(),
                remap: true,
                distribution: Default::default(),
            })
            .unwrap()
            .is_none()
        );
    }

    #[test]
    fn a_textured_roughness_is_read_per_hit_as_its_constant_would_be() {
        let textured = Roughness {
            u: FloatTexture::Texture(0),
            v: FloatTexture::Texture(0),
            remap: true,
            distribution: Default::default(),
        };
        let constant = Roughness {
            u: 0.3.into(),
            v: 0.3.into(),
            ..textured
        };
        let spec = ConductorSpec::EtaK {
            eta: Rgb::splat(0.2),
            k: Rgb::splat(3.0),
        };
        let textures = [Texture::Plain(crate::description::TextureDesc::Constant(
            Rgb::splat(0.3),
        ))];
        let ctx = TextureCtx::at_uv(glam::Vec2::ZERO);
        let build = |roughness| {
            Material::new(
                &MaterialDesc::Conductor { spec, roughness },
                &mut Vec::new(),
            )
            .bsdf(&ctx, &textures, &Channels::Rgb)
            .unwrap()
        };
        let (a, b) = (build(textured), build(constant));
        let (wo, wi) = (
            glam::Vec3A::new(0.3, 0.1, 0.9).normalize(),
            glam::Vec3A::new(-0.2, 0.0, 0.95).normalize(),
        );
        assert!(a.f(wo, wi).x > 0.0);
        assert_eq!(a.f(wo, wi), b.f(wo, wi));
    }
}
