//! The spectra a scene names: pbrt-v4's three RGB kinds (albedo, unbounded, illuminant),
//! blackbodies, constants, tabulated data, glasses, and [`Spectrum`], the closed set of them.

use super::cie::{DenseSpectrum, illuminant_a};
use super::color::{ColorSpace, ColorSpaceId};
use super::rgb2spec::SigmoidPolynomial;
use super::sampled::{SampledSpectrum, SampledWavelengths};

/// A reflectance from an RGB in [0, 1]: the sigmoid polynomial whose colour under the colour
/// space's illuminant is the RGB (pbrt-v4's `RGBAlbedoSpectrum`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RgbAlbedoSpectrum {
    /// The fitted sigmoid polynomial.
    pub poly: SigmoidPolynomial,
}

impl RgbAlbedoSpectrum {
    /// Upsamples `rgb` (each component clamped to [0, 1]) in `cs`.
    pub fn new(cs: &ColorSpace, rgb: [f32; 3]) -> Self {
        Self {
            poly: cs.rgb_to_spectrum_table().lookup(rgb),
        }
    }
    /// Value at `lambda` (nm).
    #[inline]
    pub fn eval(&self, lambda: f32) -> f32 {
        self.poly.eval(lambda)
    }
    /// Values at the the wavelengths.
    #[inline]
    pub fn sample(&self, lambda: &SampledWavelengths) -> SampledSpectrum {
        SampledSpectrum(lambda.lambda().map(|l| self.poly.eval(l)))
    }
}

/// Splits an unbounded RGB into a scale (2 × its largest component) and a sigmoid polynomial
/// for `rgb / scale` (largest component ½, so that the sigmoid has room both ways).
fn unbounded_parts(cs: &ColorSpace, rgb: [f32; 3]) -> (f32, SigmoidPolynomial) {
    let rgb = rgb.map(|v| v.max(0.0));
    let m = rgb[0].max(rgb[1]).max(rgb[2]);
    let scale = 2.0 * m;
    let scaled = if scale > 0.0 {
        rgb.map(|v| v / scale)
    } else {
        [0.0; 3]
    };
    (scale, cs.rgb_to_spectrum_table().lookup(scaled))
}

/// A non-negative spectrum from any RGB ≥ 0, e.g. a scattering coefficient
/// (pbrt-v4's `RGBUnboundedSpectrum`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RgbUnboundedSpectrum {
    /// 2 × the largest component.
    pub scale: f32,
    /// Sigmoid polynomial of `rgb / scale`.
    pub poly: SigmoidPolynomial,
}

impl RgbUnboundedSpectrum {
    /// Upsamples `rgb` (negative components clamped to 0) in `cs`.
    pub fn new(cs: &ColorSpace, rgb: [f32; 3]) -> Self {
        let (scale, poly) = unbounded_parts(cs, rgb);
        Self { scale, poly }
    }
    /// Value at `lambda` (nm).
    #[inline]
    pub fn eval(&self, lambda: f32) -> f32 {
        self.scale * self.poly.eval(lambda)
    }
    /// Values at the the wavelengths.
    #[inline]
    pub fn sample(&self, lambda: &SampledWavelengths) -> SampledSpectrum {
        SampledSpectrum(lambda.lambda().map(|l| self.eval(l)))
    }
}

/// An emission spectrum from an RGB: the unbounded spectrum of the RGB times the colour space's
/// illuminant, so that RGB (1, 1, 1) is the illuminant itself (pbrt-v4's `RGBIlluminantSpectrum`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RgbIlluminantSpectrum {
    /// 2 × the largest component.
    pub scale: f32,
    /// Sigmoid polynomial of `rgb / scale`.
    pub poly: SigmoidPolynomial,
    /// Whose illuminant multiplies it.
    pub space: ColorSpaceId,
}

impl RgbIlluminantSpectrum {
    /// Upsamples `rgb` (negative components clamped to 0) in `cs`.
    pub fn new(cs: &ColorSpace, rgb: [f32; 3]) -> Self {
        let (scale, poly) = unbounded_parts(cs, rgb);
        Self {
            scale,
            poly,
            space: cs.id,
        }
    }
    /// Value at `lambda` (nm).
    #[inline]
    pub fn eval(&self, lambda: f32) -> f32 {
        self.scale * self.poly.eval(lambda) * self.space.get().illuminant.eval(lambda)
    }
    /// Values at the the wavelengths.
    #[inline]
    pub fn sample(&self, lambda: &SampledWavelengths) -> SampledSpectrum {
        let illum = &self.space.get().illuminant;
        SampledSpectrum(
            lambda
                .lambda()
                .map(|l| self.scale * self.poly.eval(l) * illum.eval(l)),
        )
    }
}

/// Planck's law: spectral radiance of a blackbody at `t` K, `lambda` nm (W·sr⁻¹·m⁻³).
pub fn planck(lambda: f32, t: f32) -> f32 {
    if t <= 0.0 {
        return 0.0;
    }
    const C: f64 = 299_792_458.0;
    const H: f64 = 6.626_070_15e-34;
    const KB: f64 = 1.380_649e-23;
    let l = lambda as f64 * 1e-9;
    let v = 2.0 * H * C * C / (l.powi(5) * ((H * C / (l * KB * t as f64)).exp_m1()));
    v as f32
}

/// Wien's displacement constant b (m·K): the blackbody's peak is at b / T.
pub const WIEN_B: f64 = 2.897_771_955e-3;

/// A blackbody normalised to 1 at its peak wavelength (pbrt-v4's `BlackbodySpectrum`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BlackbodySpectrum {
    /// Temperature (K).
    pub t: f32,
    norm: f32,
}

impl BlackbodySpectrum {
    /// A blackbody at `t` K.
    pub fn new(t: f32) -> Self {
        let peak = (WIEN_B / t as f64 * 1e9) as f32;
        Self {
            t,
            norm: 1.0 / planck(peak, t),
        }
    }
    /// Value at `lambda` (nm), ≤ 1.
    #[inline]
    pub fn eval(&self, lambda: f32) -> f32 {
        planck(lambda, self.t) * self.norm
    }
}

/// Sellmeier coefficients (B₁..₃, C₁..₃ in µm²) of a glass: n² = 1 + Σ Bᵢλ²/(λ² − Cᵢ), λ in µm.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sellmeier {
    /// B₁, B₂, B₃.
    pub b: [f64; 3],
    /// C₁, C₂, C₃ (µm²).
    pub c: [f64; 3],
}

impl Sellmeier {
    /// Index of refraction at `lambda` (nm).
    pub fn eval(&self, lambda: f32) -> f32 {
        let l2 = (lambda as f64 * 1e-3).powi(2);
        let n2 = 1.0
            + (0..3)
                .map(|i| self.b[i] * l2 / (l2 - self.c[i]))
                .sum::<f64>();
        n2.sqrt() as f32
    }
}

/// Linear interpolation between (λ, value) samples, constant beyond the ends
/// (pbrt-v4's `PiecewiseLinearSpectrum`, for measured data).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PiecewiseLinear {
    /// Increasing wavelengths (nm).
    pub lambda: Vec<f32>,
    /// Values at them.
    pub values: Vec<f32>,
}

impl PiecewiseLinear {
    /// From (λ, value) pairs (wavelengths increasing).
    pub fn from_pairs(pairs: &[(f32, f32)]) -> Self {
        Self {
            lambda: pairs.iter().map(|&(l, _)| l).collect(),
            values: pairs.iter().map(|&(_, v)| v).collect(),
        }
    }

    /// Value at `lambda` (nm).
    pub fn eval(&self, lambda: f32) -> f32 {
        let (ls, vs) = (&self.lambda, &self.values);
        if ls.is_empty() {
            return 0.0;
        }
        if lambda <= ls[0] {
            return vs[0];
        }
        let i = ls.partition_point(|&l| l <= lambda);
        if i >= ls.len() {
            return vs[ls.len() - 1];
        }
        let t = (lambda - ls[i - 1]) / (ls[i] - ls[i - 1]);
        vs[i - 1] + t * (vs[i] - vs[i - 1])
    }
}

/// A CIE standard illuminant by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum StdIlluminant {
    /// D65, normalised to Y = 1.
    D65,
    /// A, normalised to Y = 1.
    A,
}

/// Any spectrum a scene can give: the closed set transport evaluates.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Spectrum {
    /// The same value everywhere.
    Constant(f32),
    /// A reflectance from RGB.
    RgbAlbedo(RgbAlbedoSpectrum),
    /// An unbounded RGB.
    RgbUnbounded(RgbUnboundedSpectrum),
    /// An emission from RGB.
    RgbIlluminant(RgbIlluminantSpectrum),
    /// A blackbody, peak 1.
    Blackbody(BlackbodySpectrum),
    /// A glass's index of refraction.
    Sellmeier(Sellmeier),
    /// Tabulated data.
    PiecewiseLinear(PiecewiseLinear),
    /// A CIE illuminant (Y = 1).
    Illuminant(StdIlluminant),
}

impl Spectrum {
    /// Value at `lambda` (nm).
    pub fn eval(&self, lambda: f32) -> f32 {
        match self {
            Self::Constant(c) => *c,
            Self::RgbAlbedo(s) => s.eval(lambda),
            Self::RgbUnbounded(s) => s.eval(lambda),
            Self::RgbIlluminant(s) => s.eval(lambda),
            Self::Blackbody(s) => s.eval(lambda),
            Self::Sellmeier(s) => s.eval(lambda),
            Self::PiecewiseLinear(s) => s.eval(lambda),
            Self::Illuminant(i) => std_illuminant(*i).eval(lambda),
        }
    }

    /// Values at the the wavelengths.
    pub fn sample(&self, lambda: &SampledWavelengths) -> SampledSpectrum {
        match self {
            Self::RgbAlbedo(s) => s.sample(lambda),
            Self::RgbIlluminant(s) => s.sample(lambda),
            _ => SampledSpectrum(lambda.lambda().map(|l| self.eval(l))),
        }
    }

    /// pbrt-v4's `RGBUnboundedSpectrum` of an sRGB triple (a conductor's eta or k given
    /// as RGB).
    pub fn unbounded_srgb(rgb: [f32; 3]) -> Self {
        Self::RgbUnbounded(RgbUnboundedSpectrum::new(ColorSpaceId::Srgb.get(), rgb))
    }

    /// Refuses values no spectrum has (a description from elsewhere): tabulated data
    /// empty, of unequal lengths, longer than [`MAX_SPECTRUM_SAMPLES`], with wavelengths
    /// not increasing, or any value or coefficient not finite; a blackbody not above 0 K.
    pub fn check(&self) -> Result<(), String> {
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        match self {
            Self::Constant(c) if !c.is_finite() => Err(format!("constant {c}")),
            Self::Blackbody(b) if !(b.t.is_finite() && b.t > 0.0) => {
                Err(format!("blackbody at {} K", b.t))
            }
            Self::Sellmeier(g) if !g.b.iter().chain(&g.c).all(|x| x.is_finite()) => {
                Err("Sellmeier coefficients not finite".into())
            }
            Self::PiecewiseLinear(p) => {
                let n = p.lambda.len();
                if n == 0 || n != p.values.len() || n > MAX_SPECTRUM_SAMPLES {
                    return Err(format!(
                        "{n} wavelengths and {} values (1 to {MAX_SPECTRUM_SAMPLES}, as many of each)",
                        p.values.len()
                    ));
                }
                if !finite(&p.lambda)
                    || !finite(&p.values)
                    || p.lambda.windows(2).any(|w| w[1] <= w[0])
                {
                    return Err("wavelengths must increase and values be finite".into());
                }
                Ok(())
            }
            Self::RgbAlbedo(s) if !poly_finite(&s.poly) => Err("polynomial not finite".into()),
            Self::RgbUnbounded(s) if !(poly_finite(&s.poly) && s.scale.is_finite()) => {
                Err("polynomial not finite".into())
            }
            Self::RgbIlluminant(s) if !(poly_finite(&s.poly) && s.scale.is_finite()) => {
                Err("polynomial not finite".into())
            }
            _ => Ok(()),
        }
    }

    /// True when its value depends on λ (a dielectric with such an `eta` disperses).
    pub fn varies(&self) -> bool {
        !matches!(self, Self::Constant(_))
    }
}

/// Most (λ, value) samples a tabulated spectrum may have (pbrt-v4's measured data have
/// fewer than 500; a description from elsewhere may not ask a worker for more).
pub const MAX_SPECTRUM_SAMPLES: usize = 4096;

fn poly_finite(p: &SigmoidPolynomial) -> bool {
    p.c0.is_finite() && p.c1.is_finite() && p.c2.is_finite()
}

/// The CIE illuminant, normalised to Y = 1 (built once).
pub fn std_illuminant(i: StdIlluminant) -> &'static DenseSpectrum {
    use std::sync::OnceLock;
    static D65: OnceLock<DenseSpectrum> = OnceLock::new();
    static A: OnceLock<DenseSpectrum> = OnceLock::new();
    match i {
        StdIlluminant::D65 => D65.get_or_init(|| ColorSpaceId::Srgb.get().illuminant.clone()),
        StdIlluminant::A => {
            A.get_or_init(|| DenseSpectrum::from_fn(illuminant_a).normalized_to_unit_y())
        }
    }
}
