//! Materials as described: pbrt-v4's materials with their parameters (roughness,
//! conductors' optical constants, layered slabs). Plain data; building a BSDF from one
//! is [`crate::material`]'s.

use serde::{Deserialize, Serialize};

use super::{AssetId, FloatTexture, Rgb, RgbTexture};

/// Microfacet roughness as written in the scene, before `remaproughness`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Roughness {
    /// Along u.
    pub u: FloatTexture,
    /// Along v.
    pub v: FloatTexture,
    /// pbrt's `remaproughness` (default true): treat u, v as perceptual roughness.
    pub remap: bool,
    /// Normal distribution. pbrt-v4 files always give Trowbridge–Reitz; Beckmann exists for
    /// scenes converted from renderers that default to it (Tungsten, Mitsuba).
    #[serde(default)]
    pub distribution: MicrofacetKind,
}

/// Microfacet normal distributions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum MicrofacetKind {
    /// Trowbridge–Reitz (GGX): long tails.
    #[default]
    TrowbridgeReitz,
    /// Beckmann–Spizzichino: Gaussian slopes, short tails.
    Beckmann,
}

/// Conductor optical constants.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ConductorSpec {
    /// Complex index of refraction, per RGB channel.
    EtaK {
        /// Real part.
        eta: Rgb,
        /// Imaginary part (absorption).
        k: Rgb,
    },
    /// Artist reflectance at normal incidence (pbrt's `reflectance`).
    Reflectance(RgbTexture),
    /// Complex index of refraction with the Fresnel term scaled per channel: Tungsten's
    /// `albedo` and Mitsuba's `specular_reflectance` on a conductor. pbrt-v4 has no such
    /// parameter and no parser produces it; it exists for references those renderers made.
    ScaledEtaK {
        /// Real part.
        eta: Rgb,
        /// Imaginary part (absorption).
        k: Rgb,
        /// Factor on the Fresnel reflectance, per channel, in [0, 1].
        scale: Rgb,
    },
    /// Complex index of refraction given as spectra (pbrt-v4's `metal-Cu-eta`, sampled
    /// data): their RGB fits for RGB transport, the spectra for spectral transport.
    Measured {
        /// Real part, RGB.
        eta: Rgb,
        /// Imaginary part, RGB.
        k: Rgb,
        /// Indices of eta's and k's spectra in [`SceneDescription::spectra`].
        spectra: [u32; 2],
    },
}

/// Materials we implement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum MaterialDesc {
    /// Lambertian.
    Diffuse {
        /// Albedo.
        reflectance: RgbTexture,
    },
    /// Dielectric interface (smooth when roughness is zero).
    Dielectric {
        /// Relative index of refraction (inside over outside); for a spectrum, its value
        /// at the d line (587.6 nm), what RGB transport uses.
        eta: f32,
        /// Microfacet roughness.
        roughness: Roughness,
        /// `eta` as a spectrum varying with λ (a named glass, sampled data), index into
        /// [`SceneDescription::spectra`]: spectral transport disperses.
        dispersion: Option<u32>,
    },
    /// Thin dielectric slab (smooth).
    ThinDielectric {
        /// Index of refraction.
        eta: f32,
    },
    /// Metal.
    Conductor {
        /// Optical constants.
        spec: ConductorSpec,
        /// Microfacet roughness.
        roughness: Roughness,
    },
    /// `interface` or `none`: no surface, only a boundary rays pass straight through.
    Interface,
    /// `mix`: per hit, one of two materials, the second with probability `amount`
    /// (pbrt-v4's deterministic choice by a hash of the hit point and direction).
    Mix {
        /// Indices into [`SceneDescription::materials`].
        materials: [u32; 2],
        /// Probability of the second.
        amount: FloatTexture,
    },
    /// `diffusetransmission`: Lambertian reflection and Lambertian transmission.
    DiffuseTransmission {
        /// Reflected albedo (times `scale`, clamped to [0, 1] per hit).
        reflectance: RgbTexture,
        /// Transmitted albedo (times `scale`, clamped to [0, 1] per hit).
        transmittance: RgbTexture,
        /// Factor on both.
        scale: f32,
    },
    /// pbrt-v4's `coateddiffuse`: a dielectric coat over a diffuse base.
    CoatedDiffuse {
        /// The base's albedo.
        reflectance: RgbTexture,
        /// The coat's microfacet roughness.
        roughness: Roughness,
        /// The coat's index of refraction.
        eta: f32,
        /// The slab between coat and base.
        layer: LayerDesc,
    },
    /// pbrt-v4's `coatedconductor`: a dielectric coat over a conductor.
    CoatedConductor {
        /// The coat's microfacet roughness (`interface.*roughness`).
        interface_roughness: Roughness,
        /// The coat's index of refraction (`interface.eta`).
        interface_eta: f32,
        /// The conductor's constants (`conductor.eta`/`conductor.k` or `reflectance`),
        /// relative to the outside as written; the material divides them by the coat's.
        conductor: ConductorSpec,
        /// The conductor's roughness (`conductor.*roughness`).
        conductor_roughness: Roughness,
        /// The slab between coat and base.
        layer: LayerDesc,
    },
    /// A material with pbrt-v4's `displacement` (bump mapping) or `normalmap`: the
    /// shading normal is perturbed before `material`'s BSDF is built
    /// ([`crate::surface::bump`]).
    Bumped {
        /// Index into [`SceneDescription::materials`] (never a `mix` or another `Bumped`).
        material: u32,
        /// Displacement along the normal (ignored when there is a normal map, as in pbrt-v4).
        displacement: Option<FloatTexture>,
        /// Index into [`SceneDescription::textures`] of the normal map: a linear RGB
        /// image texture in tangent space (x along ∂p/∂u, z along the normal).
        normal_map: Option<u32>,
    },
    /// pbrt-v4's `measured`: a BRDF tabulated from an RGL `.bsdf` file, read at parse
    /// into a [`crate::bsdf::measured::MeasuredTable`] asset.
    Measured {
        /// The table's asset.
        asset: AssetId,
    },
}

/// The slab of pbrt-v4's layered materials and the estimator's effort.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LayerDesc {
    /// Thickness in mean free paths (default 0.01); a float texture, as in pbrt-v4.
    pub thickness: FloatTexture,
    /// Single-scattering albedo (default 0: absorbing only).
    pub albedo: RgbTexture,
    /// Henyey–Greenstein asymmetry (default 0), clamped to [−1, 1] where it is read.
    pub g: FloatTexture,
    /// Most scattering events of a walk (default 10).
    pub max_depth: u32,
    /// Walks per f and pdf estimate (default 1).
    pub n_samples: u32,
}
