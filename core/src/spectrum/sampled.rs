//! Four radiance values at the wavelengths ([`SampledSpectrum`]) and the wavelengths
//! themselves with their densities ([`SampledWavelengths`]).
//!
//! Wavelengths are drawn as pbrt-v4 draws them: one uniform number `u` rotated by i/3 for the
//! i-th wavelength (stratified over the three), each warped through the visible-importance
//! density p(λ) ∝ sech²(A (λ − B)) on [360, 830] nm (A = 0.0072 nm⁻¹, B = 538 nm). The
//! normalising constant and the inverse CDF are derived here from A and B, not tabulated.

use std::ops::{Add, AddAssign, Div, Index, IndexMut, Mul, MulAssign, Sub};

use super::{LAMBDA_MAX, LAMBDA_MIN, N_SAMPLES};

/// Values of a spectrum at the the wavelengths of a [`SampledWavelengths`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SampledSpectrum(pub [f32; N_SAMPLES]);

impl SampledSpectrum {
    /// The same value at every wavelength.
    pub const fn splat(v: f32) -> Self {
        Self([v; N_SAMPLES])
    }
    /// Largest of the three values.
    pub fn max_value(&self) -> f32 {
        self.0.iter().copied().fold(f32::NEG_INFINITY, f32::max)
    }
    /// Smallest of the three values.
    pub fn min_value(&self) -> f32 {
        self.0.iter().copied().fold(f32::INFINITY, f32::min)
    }
    /// Mean of the three values.
    pub fn average(&self) -> f32 {
        self.0.iter().sum::<f32>() / N_SAMPLES as f32
    }
    /// True when every value is zero.
    pub fn is_black(&self) -> bool {
        self.0.iter().all(|&v| v == 0.0)
    }
    /// `self / d` per wavelength, 0 where `d` is 0 (a terminated wavelength).
    pub fn safe_div(self, d: SampledSpectrum) -> Self {
        Self(std::array::from_fn(|i| {
            if d.0[i] != 0.0 {
                self.0[i] / d.0[i]
            } else {
                0.0
            }
        }))
    }
    /// Applies `f` to each value.
    pub fn map(self, f: impl Fn(f32) -> f32) -> Self {
        Self(self.0.map(f))
    }
}

impl Index<usize> for SampledSpectrum {
    type Output = f32;
    fn index(&self, i: usize) -> &f32 {
        &self.0[i]
    }
}
impl IndexMut<usize> for SampledSpectrum {
    fn index_mut(&mut self, i: usize) -> &mut f32 {
        &mut self.0[i]
    }
}
impl Add for SampledSpectrum {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self(std::array::from_fn(|i| self.0[i] + o.0[i]))
    }
}
impl AddAssign for SampledSpectrum {
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl Sub for SampledSpectrum {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self(std::array::from_fn(|i| self.0[i] - o.0[i]))
    }
}
impl Mul for SampledSpectrum {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Self(std::array::from_fn(|i| self.0[i] * o.0[i]))
    }
}
impl MulAssign for SampledSpectrum {
    fn mul_assign(&mut self, o: Self) {
        *self = *self * o;
    }
}
impl Mul<f32> for SampledSpectrum {
    type Output = Self;
    fn mul(self, s: f32) -> Self {
        Self(self.0.map(|v| v * s))
    }
}
impl Div<f32> for SampledSpectrum {
    type Output = Self;
    fn div(self, s: f32) -> Self {
        Self(self.0.map(|v| v / s))
    }
}

/// A (hero) wavelength and two companions, with the density each was drawn with.
/// A density of 0 marks a terminated (secondary) wavelength: it carries no estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampledWavelengths {
    lambda: [f32; N_SAMPLES],
    pdf: [f32; N_SAMPLES],
}

/// Steepness of the visible-importance density (nm⁻¹).
const VIS_A: f64 = 0.0072;
/// Centre of the visible-importance density (nm).
const VIS_B: f64 = 538.0;
/// tanh(A (360 − B)) and tanh(A (830 − B)): the CDF of sech² is affine in tanh. Literals so the
/// hot path does no transcendental set-up; `vis_constants_are_derived` checks them.
const VIS_T0: f32 = -0.856_910_6;
const VIS_T1: f32 = 0.970_591_3;
/// 1 / ∫ sech²(A (λ − B)) dλ over [360, 830] = A / (T1 − T0).
const VIS_NORM: f32 = 0.003_939_804;

/// The constants above from A and B (f64).
#[cfg(test)]
pub(super) fn vis_constants() -> (f64, f64, f64) {
    let t0 = (VIS_A * (LAMBDA_MIN as f64 - VIS_B)).tanh();
    let t1 = (VIS_A * (LAMBDA_MAX as f64 - VIS_B)).tanh();
    (t0, t1, VIS_A / (t1 - t0))
}

/// The literal constants, for the test that they are [`vis_constants`].
#[cfg(test)]
pub(super) const VIS_LITERALS: (f32, f32, f32) = (VIS_T0, VIS_T1, VIS_NORM);

/// Density of [`sample_visible_wavelength`] at `lambda` (nm⁻¹); 0 outside [360, 830].
#[inline]
pub fn visible_wavelength_pdf(lambda: f32) -> f32 {
    if !(LAMBDA_MIN..=LAMBDA_MAX).contains(&lambda) {
        return 0.0;
    }
    let c = (VIS_A as f32 * (lambda - VIS_B as f32)).cosh();
    VIS_NORM / (c * c)
}

/// Inverts the CDF of the visible-importance density: `u` in [0, 1] → λ in [360, 830] nm.
#[inline]
pub fn sample_visible_wavelength(u: f32) -> f32 {
    sample_visible_with_pdf(u).0
}

/// λ and its density together: with t = tanh(A (λ − B)) affine in `u`, λ = B + atanh(t)/A and
/// sech² = 1 − t², so one logarithm does both.
#[inline]
fn sample_visible_with_pdf(u: f32) -> (f32, f32) {
    let t = VIS_T0 + u * (VIS_T1 - VIS_T0);
    let lambda = VIS_B as f32 + 0.5 * ((1.0 + t) / (1.0 - t)).ln() / VIS_A as f32;
    (
        lambda.clamp(LAMBDA_MIN, LAMBDA_MAX),
        VIS_NORM * (1.0 - t * t),
    )
}

impl SampledWavelengths {
    /// pbrt-v4's `SampleVisible`: wavelength i from `u + i/3` (wrapped into [0, 1)).
    pub fn sample_visible(u: f32) -> Self {
        let mut lambda = [0.0; N_SAMPLES];
        let mut pdf = [0.0; N_SAMPLES];
        for i in 0..N_SAMPLES {
            let mut up = u + i as f32 / N_SAMPLES as f32;
            if up > 1.0 {
                up -= 1.0;
            }
            (lambda[i], pdf[i]) = sample_visible_with_pdf(up);
        }
        Self { lambda, pdf }
    }

    /// pbrt-v4's `SampleUniform` over [360, 830]: equally spaced, wrapped, density 1/470.
    pub fn sample_uniform(u: f32) -> Self {
        let span = LAMBDA_MAX - LAMBDA_MIN;
        let mut lambda = [0.0; N_SAMPLES];
        lambda[0] = LAMBDA_MIN + u * span;
        for i in 1..N_SAMPLES {
            lambda[i] = lambda[i - 1] + span / N_SAMPLES as f32;
            if lambda[i] > LAMBDA_MAX {
                lambda[i] = LAMBDA_MIN + (lambda[i] - LAMBDA_MAX);
            }
        }
        Self {
            lambda,
            pdf: [1.0 / span; N_SAMPLES],
        }
    }

    /// Wavelengths given explicitly (tests, fixed-wavelength tools).
    pub fn from_parts(lambda: [f32; N_SAMPLES], pdf: [f32; N_SAMPLES]) -> Self {
        Self { lambda, pdf }
    }

    /// The wavelengths (nm).
    pub fn lambda(&self) -> &[f32; N_SAMPLES] {
        &self.lambda
    }

    /// Wavelength i (nm).
    pub fn get(&self, i: usize) -> f32 {
        self.lambda[i]
    }

    /// The densities the wavelengths were drawn with (0 for a terminated one).
    pub fn pdf(&self) -> SampledSpectrum {
        SampledSpectrum(self.pdf)
    }

    /// True when only the hero wavelength (index 0) still carries an estimate.
    pub fn secondary_terminated(&self) -> bool {
        self.pdf[1..].iter().all(|&p| p == 0.0)
    }

    /// Keeps only the hero wavelength, as at a dispersive interface whose direction depends on
    /// λ: the others' densities become 0 and the hero's is divided by 3, so that the hero alone
    /// stays an unbiased estimate of the whole (the film averages over the three). Idempotent.
    pub fn terminate_secondary(&mut self) {
        if self.secondary_terminated() {
            return;
        }
        for p in &mut self.pdf[1..] {
            *p = 0.0;
        }
        self.pdf[0] /= N_SAMPLES as f32;
    }
}
