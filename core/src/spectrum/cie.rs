//! The CIE 1931 observer and CIE illuminants as functions of wavelength, and integrals of
//! spectra against them (what a spectrum's colour is).
//!
//! Tables come from `cie_tables.rs` (generated; sources there). Integrals are sums at 1 nm over
//! 360..=830 nm, as pbrt-v4 computes them: ∫ȳ = [`CIE_Y_INTEGRAL`].

use super::cie_tables::{CIE_D65, CIE_S0, CIE_S1, CIE_S2, CIE_X, CIE_Y, CIE_Z};
use super::{LAMBDA_MAX, LAMBDA_MIN};

/// Σ ȳ(λ) at 1 nm over 360..=830 nm (pbrt-v4's `CIE_Y_integral`; these tables give 106.856917).
pub const CIE_Y_INTEGRAL: f32 = 106.856895;

/// Number of 1 nm samples in 360..=830.
pub const N_CIE: usize = 471;

/// Index of the 1 nm sample nearest `lambda`, or `None` outside 360..=830 nm
/// (pbrt-v4's densely sampled spectra look up the nearest integer wavelength).
#[inline]
fn nearest(lambda: f32) -> Option<usize> {
    // floor(x + ½) without a libm call: x + ½ ≥ 0 here, where truncation is floor.
    let x = lambda - LAMBDA_MIN + 0.5;
    (x >= 0.0 && x < N_CIE as f32).then_some(x as usize)
}

/// x̄, ȳ, z̄ at `lambda` (nearest 1 nm sample; 0 outside the tables).
#[inline]
pub fn cmf(lambda: f32) -> [f32; 3] {
    match nearest(lambda) {
        Some(i) => [CIE_X[i], CIE_Y[i], CIE_Z[i]],
        None => [0.0; 3],
    }
}

/// x̄, ȳ, z̄ at the 1 nm sample `i` (λ = 360 + i).
#[inline]
pub fn cmf_at(i: usize) -> [f32; 3] {
    [CIE_X[i], CIE_Y[i], CIE_Z[i]]
}

/// A spectrum sampled at every integer wavelength of 360..=830 nm.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseSpectrum {
    values: Box<[f32; N_CIE]>,
}

impl DenseSpectrum {
    /// Samples `f` at 360, 361, ..., 830 nm.
    pub fn from_fn(f: impl Fn(f32) -> f32) -> Self {
        let mut values = Box::new([0.0; N_CIE]);
        for (i, v) in values.iter_mut().enumerate() {
            *v = f(LAMBDA_MIN + i as f32);
        }
        Self { values }
    }

    /// Value at `lambda` (nearest 1 nm sample; 0 outside 360..=830 nm).
    #[inline]
    pub fn eval(&self, lambda: f32) -> f32 {
        nearest(lambda).map_or(0.0, |i| self.values[i])
    }

    /// The 1 nm samples.
    pub fn values(&self) -> &[f32; N_CIE] {
        &self.values
    }

    /// Multiplies every sample by `s`.
    pub fn scaled(mut self, s: f32) -> Self {
        for v in self.values.iter_mut() {
            *v *= s;
        }
        self
    }

    /// CIE XYZ: Σ x̄ȳz̄ · s / [`CIE_Y_INTEGRAL`] (an equal-energy spectrum of 1 has Y = 1).
    pub fn xyz(&self) -> [f64; 3] {
        spectrum_xyz(|i| self.values[i] as f64)
    }

    /// Scaled so that its Y is 1 (pbrt-v4 normalises its named illuminants so).
    pub fn normalized_to_unit_y(self) -> Self {
        let y = self.xyz()[1];
        self.scaled((1.0 / y) as f32)
    }

    /// Largest sample.
    pub fn max_value(&self) -> f32 {
        self.values
            .iter()
            .copied()
            .fold(f32::NEG_INFINITY, f32::max)
    }
}

/// XYZ of the spectrum whose 1 nm sample `i` (λ = 360 + i) is `s(i)`, normalised by
/// [`CIE_Y_INTEGRAL`].
pub fn spectrum_xyz(s: impl Fn(usize) -> f64) -> [f64; 3] {
    let mut xyz = [0.0f64; 3];
    for i in 0..N_CIE {
        let v = s(i);
        xyz[0] += CIE_X[i] as f64 * v;
        xyz[1] += CIE_Y[i] as f64 * v;
        xyz[2] += CIE_Z[i] as f64 * v;
    }
    xyz.map(|c| c / CIE_Y_INTEGRAL as f64)
}

/// Σ ȳ · s at 1 nm, unnormalised: pbrt-v4's `SpectrumToPhotometric`, which its lights divide
/// their emission by (so that the film, which does not divide by ∫ȳ, sees Y = scale).
pub fn photometric(s: impl Fn(f32) -> f32) -> f32 {
    (0..N_CIE)
        .map(|i| CIE_Y[i] as f64 * s(LAMBDA_MIN + i as f32) as f64)
        .sum::<f64>() as f32
}

/// Linear interpolation in a 5 nm table over 360..=830 nm (clamped at the ends).
fn lerp_5nm(table: &[f32; 95], lambda: f32) -> f32 {
    let x = ((lambda - LAMBDA_MIN) / 5.0).clamp(0.0, 94.0);
    let i = (x as usize).min(93);
    let t = x - i as f32;
    table[i] * (1.0 - t) + table[i + 1] * t
}

/// CIE standard illuminant D65 (relative: 100 at 560 nm), linearly interpolated from 5 nm.
pub fn d65(lambda: f32) -> f32 {
    if !(LAMBDA_MIN..=LAMBDA_MAX).contains(&lambda) {
        return 0.0;
    }
    lerp_5nm(&CIE_D65, lambda)
}

/// CIE daylight of chromaticity `x`, `y` (on the daylight locus): S0 + M1 S1 + M2 S2
/// (CIE 15), relative, linearly interpolated from 5 nm.
pub fn daylight_xy(x: f64, y: f64, lambda: f32) -> f32 {
    if !(LAMBDA_MIN..=LAMBDA_MAX).contains(&lambda) {
        return 0.0;
    }
    let m = 0.0241 + 0.2562 * x - 0.7341 * y;
    let m1 = ((-1.3515 - 1.7703 * x + 5.9114 * y) / m) as f32;
    let m2 = ((0.0300 - 31.4424 * x + 30.0717 * y) / m) as f32;
    lerp_5nm(&CIE_S0, lambda) + m1 * lerp_5nm(&CIE_S1, lambda) + m2 * lerp_5nm(&CIE_S2, lambda)
}

/// Chromaticity x of CIE daylight of correlated colour temperature `cct` (K; CIE 15's
/// polynomials, valid 4000–25000 K), and y on the daylight locus.
pub fn daylight_locus(cct: f64) -> (f64, f64) {
    let t = cct;
    let x = if t <= 7000.0 {
        -4.6070e9 / t.powi(3) + 2.9678e6 / (t * t) + 0.09911e3 / t + 0.244063
    } else {
        -2.0064e9 / t.powi(3) + 1.9018e6 / (t * t) + 0.24748e3 / t + 0.237040
    };
    (x, -3.0 * x * x + 2.870 * x - 0.275)
}

/// pbrt-v4's `Spectra::D(T)` as its public description reads: the temperature is first
/// converted to a correlated colour temperature on the current c₂ (T · 1.4388 / 1.4380); below
/// 4000 K (where the D series is undefined) a blackbody of that temperature; else CIE daylight.
/// Unnormalised; its chromaticity is what white balance uses.
pub fn daylight_for_temperature(t: f32) -> DenseSpectrum {
    let cct = t as f64 * 1.4388 / 1.4380;
    if cct < 4000.0 {
        let bb = super::BlackbodySpectrum::new(cct as f32);
        return DenseSpectrum::from_fn(|l| bb.eval(l));
    }
    let (x, y) = daylight_locus(cct);
    DenseSpectrum::from_fn(|l| daylight_xy(x, y, l) * 0.01)
}

/// CIE standard illuminant A (CIE 15: Planck at 2848 K with c₂ = 1.435e-2 m·K, 100 at 560 nm).
pub fn illuminant_a(lambda: f32) -> f32 {
    if !(LAMBDA_MIN..=LAMBDA_MAX).contains(&lambda) {
        return 0.0;
    }
    let l = lambda as f64;
    let c: f64 = 1.435e7 / 2848.0;
    (100.0 * (560.0 / l).powi(5) * ((c / 560.0).exp() - 1.0) / ((c / l).exp() - 1.0)) as f32
}
