//! The film's sensor: three radiance samples at three wavelengths → one RGB contribution, as
//! pbrt-v4's default `cie1931` sensor and `RGBFilm` compute it.
//!
//! Sensor RGB is the Monte Carlo estimate of ∫ x̄ȳz̄(λ) L(λ) dλ: the mean over the three of
//! x̄ȳz̄(λᵢ) L(λᵢ) / p(λᵢ) (a terminated wavelength, p = 0, counts 0), times the imaging
//! ratio (exposure time × ISO / 100). Like pbrt-v4's it does not divide by ∫ȳ: pbrt-v4's
//! lights divide their emission by [`super::photometric`] of their spectrum instead. White
//! balance (`whitebalance` = a temperature, 0 = none, the `cie1931` default) adapts the
//! daylight of that temperature's white to the output colour space's white (Bradford).

use glam::{Mat3, Vec3};

use super::cie::{cmf, daylight_for_temperature};
use super::color::{ColorSpace, white_balance, xyz_to_xy};
use super::sampled::{SampledSpectrum, SampledWavelengths};

/// The `cie1931` sensor feeding an RGB film in an output colour space.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensor {
    /// Exposure time × ISO / 100 (1 by default).
    pub imaging_ratio: f32,
    /// Sensor RGB (XYZ for `cie1931`) → output RGB, white balance included.
    pub output_from_sensor: Mat3,
}

impl Sensor {
    /// The `cie1931` sensor: output space `cs`, white balance to `whitebalance` K (0: none),
    /// imaging ratio `exposure_time × iso / 100`.
    pub fn cie1931(cs: &ColorSpace, whitebalance: f32, exposure_time: f32, iso: f32) -> Self {
        let xyz_from_sensor = if whitebalance != 0.0 {
            let src = xyz_to_xy(daylight_for_temperature(whitebalance).xyz());
            white_balance(src, cs.white_xy()).as_mat3()
        } else {
            Mat3::IDENTITY
        };
        Self {
            imaging_ratio: exposure_time * iso / 100.0,
            output_from_sensor: cs.rgb_from_xyz * xyz_from_sensor,
        }
    }

    /// pbrt-v4's defaults: sRGB, no white balance, imaging ratio 1.
    pub fn default_srgb() -> Self {
        Self::cie1931(super::ColorSpaceId::Srgb.get(), 0.0, 1.0, 100.0)
    }

    /// Sensor RGB (XYZ) of radiance `l` at `lambda`: mean of x̄ȳz̄ · L / p, × imaging ratio.
    #[inline]
    pub fn sensor_rgb(&self, l: SampledSpectrum, lambda: &SampledWavelengths) -> [f32; 3] {
        let w = l.safe_div(lambda.pdf());
        let mut acc = [0.0f32; 3];
        for i in 0..super::N_SAMPLES {
            let c = cmf(lambda.get(i));
            for k in 0..3 {
                acc[k] += c[k] * w[i];
            }
        }
        acc.map(|v| v * (self.imaging_ratio / super::N_SAMPLES as f32))
    }

    /// The film's RGB contribution of one sample: sensor RGB → output colour space.
    #[inline]
    pub fn to_output_rgb(&self, l: SampledSpectrum, lambda: &SampledWavelengths) -> [f32; 3] {
        (self.output_from_sensor * Vec3::from(self.sensor_rgb(l, lambda))).to_array()
    }
}
