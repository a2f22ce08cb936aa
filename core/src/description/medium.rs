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
    /// pbrt-v4's `"rgbgrid"`: RGB `sigma_a`, `sigma_s` (and `Le`) sampled on a grid over
    /// the box `p0`–`p1`; the medium's own `sigma_a`/`sigma_s` are unused.
    RgbGrid(RgbGridDesc),
    /// pbrt-v4's `"cloud"`: a procedural density (octaves of Perlin noise, fading with
    /// height) in the box `p0`–`p1`, times the medium's coefficients.
    Cloud(CloudDesc),
    /// pbrt-v4's `"nanovdb"`: float grids read from a NanoVDB file (an asset).
    NanoVdb(NanoVdbDesc),
}

/// A grid's emission by temperature: a blackbody at `(T − offset) · scale` kelvin where
/// that exceeds 100 K (pbrt-v4's `temperatureoffset`/`temperaturecutoff` and
/// `temperaturescale`), peak-normalised, times the emission scale.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Temperature {
    /// Subtracted from the grid's temperature.
    pub offset: f32,
    /// Multiplies it after.
    pub scale: f32,
}

/// `rgbgrid`: `n[0] · n[1] · n[2]` samples of each grid given, x fastest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RgbGridDesc {
    /// Samples per axis.
    pub n: [u32; 3],
    /// Absorption per sample (linear RGB, ≥ 0); `None`: 1 everywhere.
    pub sigma_a: Option<Vec<[f32; 3]>>,
    /// Scattering per sample; `None`: 1 everywhere.
    pub sigma_s: Option<Vec<[f32; 3]>>,
    /// Emitted radiance per sample (an RGB illuminant); only with `sigma_a`.
    pub le: Option<Vec<[f32; 3]>>,
    /// `scale`: multiplies both coefficients.
    pub scale: f32,
    /// `Lescale`: multiplies `le`.
    pub le_scale: f32,
    /// The box's low corner in medium space.
    pub p0: Vec3,
    /// Its high corner.
    pub p1: Vec3,
}

/// `cloud`'s parameters (pbrt-v4's defaults: density 1, wispiness 1, frequency 5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CloudDesc {
    /// Scales the noise's density before it is clamped to [0, 1].
    pub density: f32,
    /// How far the lookup point is perturbed by noise (0: not at all).
    pub wispiness: f32,
    /// The noise's frequency in medium space.
    pub frequency: f32,
    /// The box's low corner in medium space.
    pub p0: Vec3,
    /// Its high corner.
    pub p1: Vec3,
}

/// `nanovdb`: the file, the names of its grids, and the emission parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NanoVdbDesc {
    /// The file's bytes, as an asset ([`super::AssetKind::NanoVdb`]).
    pub asset: crate::AssetId,
    /// The file's name as the scene gave it (for messages).
    pub file: String,
    /// The density grid's name (`gridname`, default `"density"`).
    pub density_grid: String,
    /// The temperature grid's name (`temperaturename`, default `"temperature"`); a file
    /// without it does not emit.
    pub temperature_grid: String,
    /// `Lescale`: multiplies the blackbody emission.
    pub le_scale: f32,
    /// How temperature becomes kelvin.
    pub temperature: Temperature,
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
    /// `Lescale` per sample, multiplying `Le` (or the blackbody); `None`: pbrt-v4's
    /// default, a 1 × 1 × 1 grid of 1 (so interpolated like any grid of one sample).
    #[serde(default)]
    pub le_scale: Option<Vec<f32>>,
    /// `temperature` per sample with its offset and scale: the medium emits as a
    /// blackbody (pbrt-v4 refuses `Le` beside it).
    #[serde(default)]
    pub temperature: Option<(Vec<f32>, Temperature)>,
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
    /// Whether its constant `Le` is non-zero (a grid may emit by temperature instead).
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
