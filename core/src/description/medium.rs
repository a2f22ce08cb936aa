//! Participating media as data: `MakeNamedMedium`'s descriptions, the interfaces shapes
//! carry (`MediumInterface`) and the camera's medium.
//!
//! Owns what a medium *is* once parsed; building it ([`crate::volume`]) and checking it
//! ([`crate::bounds`]) live elsewhere. It must not hold anything a worker derives.

use serde::{Deserialize, Serialize};

use glam::{Mat4, Vec3};

use super::{LightSpectrum, Rgb};

/// A coefficient given as a spectrum parameter: its RGB (RGB transport, and spectral
/// transport upsamples it as an unbounded spectrum) and, when the file gave a spectrum,
/// that spectrum (an entry of [`super::SceneDescription::spectra`] times the medium's
/// `scale`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MediumSpectrum {
    /// Linear sRGB value.
    pub rgb: Rgb,
    /// The file's spectrum, when it gave one.
    pub spectrum: Option<LightSpectrum>,
}

/// What a medium's density is made of.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum MediumKind {
    /// pbrt-v4's `"homogeneous"`: the same coefficients everywhere.
    Homogeneous,
    /// pbrt-v4's `"uniformgrid"`: the coefficients times a density sampled on a grid over
    /// the box `p0`–`p1` of the medium's space (trilinear between cell centres, zero
    /// outside the box).
    UniformGrid(DensityGrid),
}

/// A density grid: `nx × ny × nz` values, x fastest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DensityGrid {
    /// Samples per axis.
    pub n: [u32; 3],
    /// `n[0] · n[1] · n[2]` non-negative values.
    pub density: Vec<f32>,
    /// The box's low corner in medium space.
    pub p0: Vec3,
    /// The box's high corner.
    pub p1: Vec3,
}

/// One `MakeNamedMedium`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MediumDesc {
    /// The name the file gave it (for messages).
    pub name: String,
    /// How its density varies.
    pub kind: MediumKind,
    /// Medium space → world (the CTM at `MakeNamedMedium`), where its grid lies.
    pub world_from_medium: Mat4,
    /// Absorption coefficient per unit length, `scale` already applied.
    pub sigma_a: MediumSpectrum,
    /// Scattering coefficient per unit length, `scale` already applied.
    pub sigma_s: MediumSpectrum,
    /// Henyey–Greenstein asymmetry, in (−1, 1).
    pub g: f32,
    /// Emitted radiance (`Le` × `Lescale`); zero for a medium that does not emit.
    pub le: Rgb,
    /// `Le` as a spectrum, when the file gave one.
    pub le_spectrum: Option<LightSpectrum>,
}

impl MediumDesc {
    /// Whether it emits at all.
    pub fn emits(&self) -> bool {
        self.le != Rgb::ZERO
    }
}

/// The media on the two sides of a shape's surface, as indices into
/// [`super::SceneDescription::media`]; `None` is vacuum. "Inside" is the side the
/// surface normal points away from. A shape carries one only where the two differ.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MediumInterfaceDesc {
    /// Behind the surface (opposite its normal).
    pub inside: Option<u32>,
    /// In front of the surface (where its normal points).
    pub outside: Option<u32>,
}
