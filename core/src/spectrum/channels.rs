//! What the three lanes of a path's colour mean: linear RGB, or radiance at three
//! sampled wavelengths ([`Channels`]), and what turns a scene's colours into lanes.
//!
//! Transport keeps one type for both (`Rgb`, three `f32`s): a BSDF multiplies lane by
//! lane whatever the lanes are. The difference lies at the edges, and it is all here:
//! a reflectance given as RGB is upsampled at the path's wavelengths
//! ([`Channels::albedo`]), a spectrum the file gave is sampled at them
//! ([`Channels::spectrum`]), a light's emission is read from its dense spectrum
//! ([`Channels::emission`]), a dispersive interface keeps the hero wavelength only
//! ([`Channels::disperse`]), and the sensor turns the lanes into the film's RGB
//! ([`SpectralScene::film_rgb`]). In RGB mode every one of these is the identity, one
//! branch on a value the whole path shares.
//!
//! Owns the per-scene spectral data ([`SpectralScene`]) and the per-sample wavelengths
//! ([`SpectralPath`]). It must not know about rays, materials or lights beyond the
//! values they hand it.

use std::cell::Cell;

use glam::Vec3;

use super::cie::DenseSpectrum;
use super::color::ColorSpace;
use super::rgb2spec::{RgbToSpectrumTable, SigmoidPolynomial};
use super::sampled::{SampledSpectrum, SampledWavelengths};
use super::sensor::Sensor;
use super::spectra::{RgbAlbedoSpectrum, RgbIlluminantSpectrum, RgbUnboundedSpectrum, Spectrum};

/// What spectral transport needs of a scene, built once with it.
#[derive(Debug)]
pub struct SpectralScene {
    /// The colour space RGB parameters are in (sRGB).
    pub space: &'static ColorSpace,
    /// Its RGB → spectrum table.
    table: &'static RgbToSpectrumTable,
    /// The film's sensor.
    pub sensor: Sensor,
    /// The description's spectra (conductors' eta and k, glasses' eta).
    pub spectra: Vec<Spectrum>,
    /// Every light's emission, normalised and scaled as pbrt-v4's lights are, by
    /// [`crate::light::Emission::spectrum`].
    pub emission: Vec<DenseSpectrum>,
    /// 1 over the photometric integral of the colour space's illuminant: pbrt-v4's
    /// normalisation of an RGB illuminant (an environment map's texels).
    illuminant_norm: f32,
}

impl SpectralScene {
    /// Spectral data in `space` with `sensor`, `spectra` and `emission`.
    pub fn new(
        space: &'static ColorSpace,
        sensor: Sensor,
        spectra: Vec<Spectrum>,
        emission: Vec<DenseSpectrum>,
    ) -> Self {
        Self {
            space,
            table: space.rgb_to_spectrum_table(),
            sensor,
            spectra,
            emission,
            illuminant_norm: 1.0 / super::photometric(|l| space.illuminant.eval(l)),
        }
    }

    /// The film's RGB of the radiance `l` a path at `path`'s wavelengths carried.
    #[inline]
    pub fn film_rgb(&self, l: Vec3, path: &SpectralPath) -> Vec3 {
        let mut lambda = path.lambda;
        if path.dispersed.get() {
            lambda.terminate_secondary();
        }
        Vec3::from(
            self.sensor
                .to_output_rgb(SampledSpectrum(l.to_array()), &lambda),
        )
    }
}

/// One camera sample's wavelengths, and whether a dispersive interface ended all but
/// the hero's estimate.
#[derive(Debug)]
pub struct SpectralPath<'a> {
    /// The wavelengths.
    pub lambda: SampledWavelengths,
    scene: &'a SpectralScene,
    dispersed: Cell<bool>,
}

impl<'a> SpectralPath<'a> {
    /// Wavelengths from the sample's `u` (pbrt-v4's visible-importance sampling).
    #[inline]
    pub fn new(scene: &'a SpectralScene, u: f32) -> Self {
        Self {
            lambda: SampledWavelengths::sample_visible(u),
            scene,
            dispersed: Cell::new(false),
        }
    }
}

/// Slots of the per-thread cache of table lookups: a scene's constant reflectances (most
/// of a scene's hits) find theirs without the table's search and interpolation.
const CACHE_SLOTS: usize = 256;

/// One slot: the table's address and the RGB's bits it holds the polynomial of.
#[derive(Clone, Copy)]
struct Slot {
    table: usize,
    rgb: [u32; 3],
    poly: SigmoidPolynomial,
}

thread_local! {
    static LOOKUPS: std::cell::RefCell<[Slot; CACHE_SLOTS]> = const {
        std::cell::RefCell::new(
            [Slot { table: 0, rgb: [0; 3], poly: SigmoidPolynomial { c0: 0.0, c1: 0.0, c2: 0.0 } };
                CACHE_SLOTS],
        )
    };
}

/// `table.lookup(rgb)`, remembered per thread by the RGB's bits (a pure function, so the
/// cache changes no value: farm renders stay bit-identical).
#[inline]
fn cached_lookup(table: &RgbToSpectrumTable, rgb: [f32; 3]) -> SigmoidPolynomial {
    let bits = rgb.map(f32::to_bits);
    let id = table as *const RgbToSpectrumTable as usize;
    let h = (bits[0].wrapping_mul(0x9e37_79b1) ^ bits[1].wrapping_mul(0x85eb_ca77) ^ bits[2])
        .wrapping_mul(0xc2b2_ae3d);
    let i = (h >> 24) as usize % CACHE_SLOTS;
    LOOKUPS.with(|cache| {
        let mut cache = cache.borrow_mut();
        let slot = &mut cache[i];
        if slot.table == id && slot.rgb == bits {
            return slot.poly;
        }
        let poly = table.lookup(rgb);
        *slot = Slot {
            table: id,
            rgb: bits,
            poly,
        };
        poly
    })
}

/// How a path's three lanes are to be read.
#[derive(Clone, Copy, Debug)]
pub enum Channels<'a> {
    /// Linear RGB: colours are used as given.
    Rgb,
    /// Radiance at the wavelengths of a [`SpectralPath`].
    Spectral(&'a SpectralPath<'a>),
}

impl Channels<'_> {
    // Each is the identity in RGB, inlined into the hot path as one branch; the spectral
    // work is out of line, so RGB transport's code stays as it was.

    /// A reflectance given as RGB in [0, 1], in these lanes.
    #[inline(always)]
    pub fn albedo(&self, rgb: Vec3) -> Vec3 {
        match self {
            Channels::Rgb => rgb,
            Channels::Spectral(p) => p.albedo(rgb),
        }
    }

    /// A non-negative quantity given as RGB (no upper bound), in these lanes.
    #[inline(always)]
    pub fn unbounded(&self, rgb: Vec3) -> Vec3 {
        match self {
            Channels::Rgb => rgb,
            Channels::Spectral(p) => p.unbounded(rgb),
        }
    }

    /// Spectrum `index` of the scene's table, in these lanes; `rgb`, its RGB, in RGB.
    #[inline(always)]
    pub fn spectrum(&self, index: u32, rgb: Vec3) -> Vec3 {
        match self {
            Channels::Rgb => rgb,
            Channels::Spectral(p) => p.spectrum(index),
        }
    }

    /// Emission spectrum `index` of the scene, in these lanes; `rgb` in RGB.
    #[inline(always)]
    pub fn emission(&self, index: u32, rgb: Vec3) -> Vec3 {
        match self {
            Channels::Rgb => rgb,
            Channels::Spectral(p) => p.emission(index),
        }
    }

    /// Radiance given as linear RGB (an environment map's texel): in spectral lanes the
    /// RGB upsampled as an illuminant of the colour space, normalised as pbrt-v4's lights
    /// are (an RGB of 1 has a luminance of 1).
    #[inline(always)]
    pub fn illuminant(&self, rgb: Vec3) -> Vec3 {
        match self {
            Channels::Rgb => rgb,
            Channels::Spectral(p) => p.illuminant(rgb),
        }
    }

    /// A dispersive interface's index of refraction: spectrum `index` at the hero
    /// wavelength, whose lane alone goes on counting (pbrt-v4's `TerminateSecondary`);
    /// `eta` (its value at the d line) in RGB.
    #[inline(always)]
    pub fn disperse(&self, index: u32, eta: f32) -> f32 {
        match self {
            Channels::Rgb => eta,
            Channels::Spectral(p) => p.disperse(index),
        }
    }
}

impl Channels<'_> {
    /// What a measured BRDF evaluates in: RGB, or the path's wavelengths.
    #[inline]
    pub fn lanes(&self) -> crate::bsdf::measured::Lanes {
        match self {
            Channels::Rgb => crate::bsdf::measured::Lanes::Rgb,
            Channels::Spectral(p) => crate::bsdf::measured::Lanes::Spectral(*p.lambda.lambda()),
        }
    }
}

impl SpectralPath<'_> {
    #[inline(never)]
    fn albedo(&self, rgb: Vec3) -> Vec3 {
        let s = RgbAlbedoSpectrum {
            poly: cached_lookup(self.scene.table, rgb.to_array()),
        };
        Vec3::from(s.sample(&self.lambda).0)
    }

    #[inline(never)]
    fn unbounded(&self, rgb: Vec3) -> Vec3 {
        let s = RgbUnboundedSpectrum::new(self.scene.space, rgb.to_array());
        Vec3::from(self.lambda.lambda().map(|l| s.eval(l)))
    }

    #[inline(never)]
    fn spectrum(&self, index: u32) -> Vec3 {
        let s = &self.scene.spectra[index as usize];
        Vec3::from(s.sample(&self.lambda).0)
    }

    #[inline(never)]
    fn emission(&self, index: u32) -> Vec3 {
        let s = &self.scene.emission[index as usize];
        Vec3::from(self.lambda.lambda().map(|l| s.eval(l)))
    }

    #[inline(never)]
    fn illuminant(&self, rgb: Vec3) -> Vec3 {
        let s = RgbIlluminantSpectrum::new(self.scene.space, rgb.to_array());
        Vec3::from(s.sample(&self.lambda).0) * self.scene.illuminant_norm
    }

    #[inline(never)]
    fn disperse(&self, index: u32) -> f32 {
        self.dispersed.set(true);
        self.scene.spectra[index as usize].eval(self.lambda.get(0))
    }
}
