//! Materials: described parameters + textures → a [`Bsdf`] at a surface point.
//!
//! Owns the mapping from pbrt-v4 material parameters (roughness remapping, conductor
//! `reflectance`) to BSDF lobes, with textures looked up by [`crate::texture`]. It must
//! not sample anything or know about lights.

use glam::Vec2;

use crate::bsdf::{Base, Beckmann, Bsdf, Coat, Layered, Microfacet, TrowbridgeReitz};
use crate::description::{
    ConductorSpec, LayerDesc, MaterialDesc, MicrofacetKind, Rgb, RgbTexture, Roughness,
};
use crate::texture::{Texture, eval};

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
        /// Microfacet distribution.
        distrib: Microfacet,
    },
    /// `coateddiffuse` or `coatedconductor`.
    Layered {
        /// The dielectric on top.
        coat: Coat,
        /// What lies under it.
        base: LayeredBase,
        /// Slab thickness, albedo, g and the estimator's effort (pbrt-v4's parameters).
        thickness: f32,
        /// Slab albedo.
        albedo: RgbTexture,
        /// Henyey–Greenstein asymmetry.
        g: f32,
        /// Most events of a walk.
        max_depth: u32,
        /// Walks per estimate.
        n_samples: u32,
    },
    /// No surface: rays continue through.
    Interface,
}

/// The base of a layered material, textures unresolved.
#[derive(Clone, Debug)]
pub enum LayeredBase {
    /// Diffuse albedo.
    Diffuse(RgbTexture),
    /// A conductor; its constants are divided by the coat's IOR when resolved.
    Conductor {
        /// Optical constants as written.
        spec: ConductorSpec,
        /// α values; `None` when effectively smooth.
        distrib: Option<Microfacet>,
    },
}

impl Material {
    /// Converts a description; pushes a warning for every parameter that is not honoured.
    pub fn new(desc: &MaterialDesc, _warnings: &mut Vec<String>) -> Self {
        match desc {
            MaterialDesc::Diffuse { reflectance } => Material::Diffuse {
                reflectance: *reflectance,
            },
            MaterialDesc::Dielectric { eta, roughness } => {
                // pbrt-v4: an index of 1 is an invisible interface, however rough.
                match alphas(roughness) {
                    Some(distrib) if *eta != 1.0 => {
                        Material::RoughDielectric { eta: *eta, distrib }
                    }
                    _ => Material::Dielectric { eta: *eta },
                }
            }
            MaterialDesc::ThinDielectric { eta } => Material::ThinDielectric { eta: *eta },
            MaterialDesc::Conductor { spec, roughness } => Material::Conductor {
                spec: *spec,
                distrib: alphas(roughness),
            },
            MaterialDesc::Interface => Material::Interface,
            MaterialDesc::CoatedDiffuse {
                reflectance,
                roughness,
                eta,
                layer,
            } => Material::layered(
                Coat::new(*eta, alphas(roughness)),
                LayeredBase::Diffuse(*reflectance),
                layer,
            ),
            MaterialDesc::CoatedConductor {
                interface_roughness,
                interface_eta,
                conductor,
                conductor_roughness,
                layer,
            } => Material::layered(
                Coat::new(*interface_eta, alphas(interface_roughness)),
                LayeredBase::Conductor {
                    spec: *conductor,
                    distrib: alphas(conductor_roughness),
                },
                layer,
            ),
        }
    }

    fn layered(coat: Coat, base: LayeredBase, layer: &LayerDesc) -> Self {
        Material::Layered {
            coat,
            base,
            // pbrt-v4 keeps the slab from vanishing, so that walks stay well defined.
            thickness: layer.thickness.max(f32::MIN_POSITIVE),
            albedo: layer.albedo,
            g: layer.g.clamp(-1.0, 1.0),
            max_depth: layer.max_depth,
            n_samples: layer.n_samples.max(1),
        }
    }

    /// Whether a ray meeting it can go on by a delta lobe (smooth glass and metal) or
    /// straight through (an interface): where a caustic can begin.
    pub fn can_scatter_specularly(&self) -> bool {
        match self {
            Material::Diffuse { .. } => false,
            Material::Conductor { distrib, .. } => distrib.is_none(),
            Material::RoughDielectric { .. } => false,
            // A smooth coat reflects like a mirror whatever lies under it.
            Material::Layered { coat, .. } => coat.distrib.is_none(),
            Material::Dielectric { .. } | Material::ThinDielectric { .. } | Material::Interface => {
                true
            }
        }
    }

    /// The BSDF at texture coordinates `uv`, or `None` for an interface.
    pub fn bsdf(&self, uv: Vec2, textures: &[Texture]) -> Option<Bsdf> {
        Some(match self {
            Material::Diffuse { reflectance } => Bsdf::Diffuse {
                r: eval(reflectance, uv, textures).clamp(Rgb::ZERO, Rgb::ONE),
            },
            Material::Dielectric { eta } => Bsdf::SmoothDielectric { eta: *eta },
            Material::ThinDielectric { eta } => Bsdf::ThinDielectric { eta: *eta },
            Material::Conductor { spec, distrib } => {
                let (eta, k, scale) = conductor_constants(spec, uv, textures);
                match distrib {
                    None => Bsdf::SmoothConductor { eta, k, scale },
                    Some(d) => Bsdf::RoughConductor {
                        eta,
                        k,
                        scale,
                        distrib: *d,
                    },
                }
            }
            Material::RoughDielectric { eta, distrib } => Bsdf::RoughDielectric {
                eta: *eta,
                distrib: *distrib,
            },
            Material::Layered {
                coat,
                base,
                thickness,
                albedo,
                g,
                max_depth,
                n_samples,
            } => Bsdf::Layered(Layered {
                coat: *coat,
                base: match base {
                    LayeredBase::Diffuse(r) => Base::Diffuse {
                        r: eval(r, uv, textures).clamp(Rgb::ZERO, Rgb::ONE),
                    },
                    // pbrt-v4: the conductor lies under the coat, so relative to its index.
                    LayeredBase::Conductor { spec, distrib } => {
                        let (eta, k, _) = conductor_constants(spec, uv, textures);
                        Base::Conductor {
                            eta: eta / coat.eta,
                            k: k / coat.eta,
                            distrib: *distrib,
                        }
                    }
                },
                thickness: *thickness,
                albedo: eval(albedo, uv, textures).clamp(Rgb::ZERO, Rgb::ONE),
                g: *g,
                max_depth: *max_depth,
                n_samples: *n_samples,
            }),
            Material::Interface => return None,
        })
    }
}

/// A conductor's (eta, k, scale) at `uv`.
fn conductor_constants(spec: &ConductorSpec, uv: Vec2, textures: &[Texture]) -> (Rgb, Rgb, Rgb) {
    match spec {
        ConductorSpec::EtaK { eta, k } => (*eta, *k, Rgb::ONE),
        ConductorSpec::ScaledEtaK { eta, k, scale } => (*eta, *k, scale.clamp(Rgb::ZERO, Rgb::ONE)),
        // pbrt-v4: eta = 1 and k chosen so that normal-incidence Fresnel equals r.
        ConductorSpec::Reflectance(r) => {
            let r = eval(r, uv, textures).clamp(Rgb::ZERO, Rgb::splat(0.9999));
            (
                Rgb::ONE,
                2.0 * r.map(f32::sqrt) / (Rgb::ONE - r).map(f32::sqrt),
                Rgb::ONE,
            )
        }
    }
}

/// α values for a roughness, or `None` when the surface is effectively smooth.
fn alphas(r: &Roughness) -> Option<Microfacet> {
    let map = |x: f32| {
        if r.remap {
            TrowbridgeReitz::roughness_to_alpha(x)
        } else {
            x
        }
    };
    let (alpha_x, alpha_y) = (map(r.u), map(r.v));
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

    #[test]
    fn scaled_conductor_scales_the_fresnel_term_at_every_angle() {
        let (eta, k) = (Rgb::new(0.2, 0.92, 1.1), Rgb::new(3.9, 2.45, 2.14));
        let roughness = Roughness {
            u: 0.1,
            v: 0.1,
            remap: false,
            distribution: MicrofacetKind::Beckmann,
        };
        let build = |spec| {
            let m = Material::new(
                &MaterialDesc::Conductor { spec, roughness },
                &mut Vec::new(),
            );
            m.bsdf(Vec2::ZERO, &[]).unwrap()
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
            u: 0.25,
            v: 0.25,
            remap: true,
            distribution: Default::default(),
        };
        assert!(matches!(alphas(&r), Some(Microfacet::TrowbridgeReitz(t)) if t.alpha_x == 0.5));
        let raw = Roughness {
            u: 0.25,
            v: 0.01,
            remap: false,
            distribution: Default::default(),
        };
        assert!(matches!(alphas(&raw), Some(Microfacet::TrowbridgeReitz(t)) if t.alpha_y == 0.01));
        assert!(
            alphas(&Roughness {
                u: 0.0,
                v: 0.0,
                remap: true,
                distribution: Default::default(),
            })
            .is_none()
        );
    }
}
