//! pbrt-v4's camera sensor as RGB transport can apply it: the imaging ratio (shutter
//! interval × ISO / 100) and the white balance of pbrt-v4's default `cie1931` sensor, one
//! 3×3 matrix on each camera sample's linear sRGB before it is clamped and filtered.
//!
//! pbrt-v4 measures a sample's spectrum with the CIE 1931 matching functions (so the
//! sensor's "RGB" is XYZ), scales it by the imaging ratio, and, when a `whitebalance`
//! temperature is given, adapts the white of that temperature's illuminant (CIE daylight
//! from 4000 K, a blackbody below, as pbrt-v4 picks) to the colour space's white with the
//! Bradford transform. In RGB, that is `rgb ← ratio · RGB_from_XYZ · WB · XYZ_from_RGB · rgb`.
//! The illuminant's chromaticity comes from the published closed forms (CIE daylight
//! locus; Kim et al.'s Planckian locus fit), not from integrating its spectrum, which
//! moves it by about 10⁻³ in xy. Owns that arithmetic only; it must not know about files
//! or how samples are produced.

use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// pbrt-v4's sensor as a scene gives it (`Film "iso"`, `"whitebalance"`, the camera's
/// shutter interval).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorDesc {
    /// Shutter interval × ISO / 100: 1 for pbrt-v4's defaults (shutter 0 to 1, ISO 100).
    pub imaging_ratio: f32,
    /// Colour temperature in kelvin whose illuminant maps to the colour space's white;
    /// `None` balances nothing (pbrt-v4's default for its `cie1931` sensor).
    pub white_balance: Option<f32>,
}

impl Default for SensorDesc {
    fn default() -> Self {
        Self {
            imaging_ratio: 1.0,
            white_balance: None,
        }
    }
}

/// Lowest and highest `whitebalance` accepted, in kelvin (the range of the loci used).
pub const WHITE_BALANCE_RANGE: (f32, f32) = (1667.0, 25000.0);

impl SensorDesc {
    /// The matrix to apply to each camera sample's linear sRGB, or `None` when it is the
    /// identity (the default sensor: samples untouched, at no cost).
    pub fn matrix(&self) -> Option<Mat3> {
        if self.imaging_ratio == 1.0 && self.white_balance.is_none() {
            return None;
        }
        let balance = match self.white_balance {
            Some(t) => RGB_FROM_XYZ * white_balance(illuminant_xy(t), D65_XY) * XYZ_FROM_RGB,
            None => Mat3::IDENTITY,
        };
        Some(balance * self.imaging_ratio)
    }

    /// Refuses values no sensor has, naming the parameter (for descriptions from
    /// elsewhere, as [`crate::bounds::check`] does).
    pub fn check(&self) -> Result<(), String> {
        let r = self.imaging_ratio;
        if !(r.is_finite() && r > 0.0) {
            return Err(format!("film imaging ratio {r}: must be positive"));
        }
        if let Some(t) = self.white_balance {
            let (lo, hi) = WHITE_BALANCE_RANGE;
            if !(lo..=hi).contains(&t) {
                return Err(format!("film whitebalance {t}: must be {lo} to {hi} K"));
            }
        }
        Ok(())
    }
}

/// sRGB's white, D65.
const D65_XY: [f32; 2] = [0.3127, 0.3290];

/// Linear sRGB → CIE XYZ (columns are glam's).
const XYZ_FROM_RGB: Mat3 = Mat3::from_cols(
    Vec3::new(0.412_456_4, 0.212_672_9, 0.019_333_9),
    Vec3::new(0.357_576_1, 0.715_152_2, 0.119_192),
    Vec3::new(0.180_437_5, 0.072_175, 0.950_304_1),
);

/// CIE XYZ → linear sRGB.
const RGB_FROM_XYZ: Mat3 = Mat3::from_cols(
    Vec3::new(3.240_454_2, -0.969_266, 0.055_643_4),
    Vec3::new(-1.537_138_5, 1.876_010_8, -0.204_025_9),
    Vec3::new(-0.498_531_4, 0.041_556, 1.057_225_2),
);

/// The Bradford cone response (XYZ → LMS).
const LMS_FROM_XYZ: Mat3 = Mat3::from_cols(
    Vec3::new(0.8951, -0.7502, 0.0389),
    Vec3::new(0.2664, 1.7135, -0.0685),
    Vec3::new(-0.1614, 0.0367, 1.0296),
);

/// XYZ of chromaticity `xy` at luminance 1.
fn xyz(xy: [f32; 2]) -> Vec3 {
    let [x, y] = xy;
    Vec3::new(x / y, 1.0, (1.0 - x - y) / y)
}

/// Von Kries adaptation in Bradford's cone space taking white `from` to white `to`.
fn white_balance(from: [f32; 2], to: [f32; 2]) -> Mat3 {
    let (src, dst) = (LMS_FROM_XYZ * xyz(from), LMS_FROM_XYZ * xyz(to));
    LMS_FROM_XYZ.inverse() * Mat3::from_diagonal(dst / src) * LMS_FROM_XYZ
}

/// Chromaticity of pbrt-v4's illuminant for `whitebalance` `t`: the temperature is first
/// restated for today's second radiation constant (× 1.4388 / 1.4380), then CIE daylight
/// from 4000 K, a blackbody below.
fn illuminant_xy(t: f32) -> [f32; 2] {
    let cct = (t as f64) * 1.4388 / 1.4380;
    if cct < 4000.0 {
        planckian_xy(cct)
    } else {
        daylight_xy(cct)
    }
}

/// The CIE daylight locus (4000 K to 25000 K).
fn daylight_xy(t: f64) -> [f32; 2] {
    let (t2, t3) = (t * t, t * t * t);
    let x = if t <= 7000.0 {
        -4.6070e9 / t3 + 2.9678e6 / t2 + 0.09911e3 / t + 0.244063
    } else {
        -2.0064e9 / t3 + 1.9018e6 / t2 + 0.24748e3 / t + 0.237040
    };
    let y = -3.0 * x * x + 2.870 * x - 0.275;
    [x as f32, y as f32]
}

/// The Planckian locus by Kim et al.'s cubic fit (1667 K to 25000 K).
fn planckian_xy(t: f64) -> [f32; 2] {
    let (t2, t3) = (t * t, t * t * t);
    let x = if t < 4000.0 {
        -0.2661239e9 / t3 - 0.2343589e6 / t2 + 0.8776956e3 / t + 0.179910
    } else {
        -3.0258469e9 / t3 + 2.1070379e6 / t2 + 0.2226347e3 / t + 0.240390
    };
    let (x2, x3) = (x * x, x * x * x);
    let y = if t < 2222.0 {
        -1.1063814 * x3 - 1.34811020 * x2 + 2.18555832 * x - 0.20219683
    } else if t < 4000.0 {
        -0.9549476 * x3 - 1.37418593 * x2 + 2.09137015 * x - 0.16748867
    } else {
        3.0817580 * x3 - 5.87338670 * x2 + 3.75112997 * x - 0.37001483
    };
    [x as f32, y as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn balanced(t: f32, rgb: Vec3) -> Vec3 {
        let m = SensorDesc {
            imaging_ratio: 1.0,
            white_balance: Some(t),
        }
        .matrix()
        .unwrap();
        m * rgb
    }

    #[test]
    fn the_default_sensor_leaves_samples_alone() {
        assert_eq!(SensorDesc::default().matrix(), None);
        let m = SensorDesc {
            imaging_ratio: 2.0,
            white_balance: None,
        }
        .matrix()
        .unwrap();
        assert_eq!(m * Vec3::ONE, Vec3::splat(2.0));
    }

    /// pbrt-v4 on a uniform environment `"rgb L" [0.5 0.5 0.5]` seen directly (`Film
    /// "rgb"`, 4×4 px, 4 spp, `pbrt --nthreads 1 --outfile x.pfm`; the light is uniform,
    /// so the mean has no noise): without white balance it gives (0.48908, 0.49932,
    /// 0.50263), its spectral rendering of that grey; with `"float whitebalance"` 3000
    /// (0.12600, 0.56782, 1.54984), with 5000 (0.40354, 0.51038, 0.68809). The matrix
    /// takes the first to the others.
    #[test]
    fn white_balance_matches_pbrt_v4() {
        let base = Vec3::new(0.48908, 0.49932, 0.50263);
        for (t, want) in [
            (3000.0, Vec3::new(0.12600, 0.56782, 1.54984)),
            (5000.0, Vec3::new(0.40354, 0.51038, 0.68809)),
        ] {
            let got = balanced(t, base);
            let rel = (got - want).abs() / want;
            assert!(rel.max_element() < 0.02, "{t} K: {got} against {want}");
        }
        // pbrt-v4's 6500 K renders as without balance, within 0.02%.
        let d65 = balanced(6500.0, base);
        assert!(((d65 - base).abs() / base).max_element() < 0.002, "{d65}");
    }

    /// The mean of a 4×4 render of a uniform `"rgb L" [0.5 0.5 0.5]` sky seen directly,
    /// with `camera` and `film` parameters.
    fn sky(camera: &str, film: &str) -> Vec3 {
        let src = format!(
            "Camera \"perspective\" {camera}\n\
             Film \"rgb\" \"integer xresolution\" 4 \"integer yresolution\" 4 {film}\n\
             Sampler \"independent\" \"integer pixelsamples\" 2\n\
             WorldBegin\nLightSource \"infinite\" \"rgb L\" [0.5 0.5 0.5]\n"
        );
        let mut p = crate::parse::parse_pbrt_str(&src, std::path::Path::new("sky.pbrt")).unwrap();
        // The RGB sensor; the spectral one is `spectrum::Sensor`'s.
        p.description.integrator.colour = crate::description::ColourMode::Rgb;
        let scene = crate::Scene::build(&p.description, &p.assets).unwrap();
        let (w, h) = scene.resolution();
        let buckets = crate::Bucket::tiled(w, h, 4, crate::SampleRange::all(scene.spp()));
        let m = crate::render::render_film(&scene, &buckets, 1, &|_| {}).mean_rgb();
        Vec3::new(m[0] as f32, m[1] as f32, m[2] as f32)
    }

    /// A render applies the sensor to every sample: pbrt-v4's iso 200 with the shutter
    /// open half the time leaves the sky as it was, then white-balanced; iso 400 and a
    /// `maxcomponentvalue` below it clamp what the ratio made (pbrt-v4 clamps the
    /// scaled sample).
    #[test]
    fn a_render_is_exposed_balanced_and_clamped() {
        let plain = sky("", "");
        assert!(
            (plain - Vec3::splat(0.5)).abs().max_element() < 1e-6,
            "{plain}"
        );
        let exposed = sky(
            "\"float shutteropen\" 0.25 \"float shutterclose\" 0.75",
            "\"float iso\" 200 \"float whitebalance\" 5000",
        );
        let want = balanced(5000.0, Vec3::splat(0.5));
        assert!(
            (exposed - want).abs().max_element() < 1e-5,
            "{exposed} {want}"
        );
        let clamped = sky("", "\"float iso\" 400 \"float maxcomponentvalue\" 1.5");
        assert!(
            (clamped - Vec3::splat(1.5)).abs().max_element() < 1e-5,
            "{clamped}"
        );
    }

    #[test]
    fn out_of_range_values_are_refused() {
        let bad = SensorDesc {
            imaging_ratio: 1.0,
            white_balance: Some(100.0),
        };
        assert!(bad.check().unwrap_err().contains("whitebalance 100"));
        let bad = SensorDesc {
            imaging_ratio: f32::NAN,
            white_balance: None,
        };
        assert!(bad.check().is_err());
    }
}
