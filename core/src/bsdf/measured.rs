//! pbrt-v4's `measured` material: a BRDF tabulated in the adaptive parameterisation of
//! Dupuy & Jakob (2018, "An adaptive parameterization for efficient material
//! acquisition and rendering"), read from RGL `.bsdf` tensor files ([`format`]).
//!
//! The tables are conditioned on the outgoing direction `wo` = (θo, φo). A microfacet
//! normal `wm` maps to the unit square by θ ↦ √(2θ/π), φ ↦ φ/2π + ½ (for an isotropic
//! table φ is measured from φo); the visible-normal distribution `vndf` is a warp of
//! that square, and the stored values M (`spectra`) are f cos θi / p(wi), p being the
//! density of reflecting `wo` about a normal drawn from `vndf`, at the point of the
//! square the warp sends to `wm`. So f(wo, wi) = M(R⁻¹(wm)) D(wm) / (4 σ(wo) cos θi),
//! with D (`ndf`) and σ (`sigma`) tabulated too. Sampling warps a uniform point by the
//! luminance of M (`luminance`), then by `vndf`, and reflects `wo` about the normal; its
//! density is the two warps' densities over the Jacobian 4 (wo·wm) 2π² u sin θm of
//! square → normal → direction. All as pbrt-v4's `MeasuredBxDF`, which this follows
//! (an older pbrt-v4 source conditioned `f` and `PDF` on wi; the book and the pbrt-v4
//! build the tests compare with condition all three on wo, and `tests/pbrt_measured.rs`
//! agrees with its renders). The file's `jacobian` flag is read and ignored, as there.
//!
//! Spectral transport evaluates M at the path's wavelengths, as pbrt-v4 does (linear
//! between the table's wavelengths, constant beyond them). RGB transport reads an RGB
//! table integrated once at build from the spectra: each stored spectrum's linear sRGB
//! under D65 (white = 1), through the CIE 1931 matching functions at 1 nm — what a
//! spectral render shows of it under a white light.
//!
//! Owns the built tables ([`MeasuredBrdf`], shared by every hit through an `Arc`) and
//! the BRDF's evaluation, sampling and pdf in the local frame. It must not read files
//! (the parser does, into a [`MeasuredTable`] asset) or know about textures.

pub mod format;
pub mod synth;
mod warp;

use std::f32::consts::{FRAC_PI_2, PI, TAU};

use glam::{Vec2, Vec3A};

pub use format::{FormatError, Grid, MeasuredTable};
use warp::Warp2D;

use super::{BsdfSample, reflect, same_hemisphere};
use crate::description::Rgb;

/// A measured BRDF built for rendering.
#[derive(Debug)]
pub struct MeasuredBrdf {
    ndf: Warp2D,
    sigma: Warp2D,
    vndf: Warp2D,
    luminance: Warp2D,
    /// M per (φo, θo, λ).
    spectra: Warp2D,
    /// M as linear sRGB per (φo, θo, channel 0, 1, 2).
    rgb: Warp2D,
    isotropic: bool,
}

/// The lanes a [`MeasuredBrdf`] is evaluated in: RGB, or three wavelengths (nm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Lanes {
    /// Linear sRGB.
    Rgb,
    /// Radiance at these wavelengths.
    Spectral([f32; 3]),
}

fn theta_to_u(theta: f32) -> f32 {
    (theta * (2.0 / PI)).sqrt()
}
fn phi_to_u(phi: f32) -> f32 {
    phi * (1.0 / TAU) + 0.5
}
fn u_to_theta(u: f32) -> f32 {
    u * u * FRAC_PI_2
}
fn u_to_phi(u: f32) -> f32 {
    (2.0 * u - 1.0) * PI
}

/// θ and φ of a unit direction.
fn spherical(w: Vec3A) -> (f32, f32) {
    (w.z.clamp(-1.0, 1.0).acos(), w.y.atan2(w.x))
}

/// Per table wavelength, the linear sRGB that a spectrum of 1 there (and linear to 0 at
/// the neighbouring wavelengths; constant beyond the ends) gives under D65, white = 1.
fn rgb_weights(wavelengths: &[f32]) -> Vec<[f32; 3]> {
    use crate::spectrum::cie::{N_CIE, cmf_at, d65};
    let n = wavelengths.len();
    let hat = |k: usize, l: f32| -> f32 {
        let w = wavelengths;
        if n == 1 {
            return 1.0;
        }
        if (k == 0 && l <= w[0]) || (k == n - 1 && l >= w[n - 1]) {
            return 1.0;
        }
        if k > 0 && l >= w[k - 1] && l <= w[k] {
            return (l - w[k - 1]) / (w[k] - w[k - 1]);
        }
        if k + 1 < n && l >= w[k] && l <= w[k + 1] {
            return (w[k + 1] - l) / (w[k + 1] - w[k]);
        }
        0.0
    };
    let white: f64 = (0..N_CIE)
        .map(|i| d65(360.0 + i as f32) as f64 * cmf_at(i)[1] as f64)
        .sum();
    let srgb = crate::spectrum::ColorSpaceId::Srgb.get();
    (0..n)
        .map(|k| {
            let mut xyz = [0.0f64; 3];
            for i in 0..N_CIE {
                let l = 360.0 + i as f32;
                let s = hat(k, l) as f64 * d65(l) as f64;
                if s != 0.0 {
                    let c = cmf_at(i);
                    for j in 0..3 {
                        xyz[j] += s * c[j] as f64;
                    }
                }
            }
            srgb.to_rgb(xyz.map(|x| (x / white) as f32))
        })
        .collect()
}

impl MeasuredBrdf {
    /// Builds the warps of a checked table.
    pub fn new(t: &MeasuredTable) -> Self {
        let grid = |g: &Grid, params: Vec<Vec<f32>>, sampling: bool| {
            Warp2D::new(&g.values, g.nx as usize, g.ny as usize, params, sampling)
        };
        let po = vec![t.phi_i.clone(), t.theta_i.clone()];
        let mut pl = po.clone();
        pl.push(t.wavelengths.clone());
        // The RGB table: per (φo, θo) slice, three slices of the square.
        let weights = rgb_weights(&t.wavelengths);
        let (nl, cell) = (t.wavelengths.len(), (t.spectra.nx * t.spectra.ny) as usize);
        let mut rgb = Vec::with_capacity(t.spectra.values.len() / nl * 3);
        for slice in t.spectra.values.chunks_exact(nl * cell) {
            for c in 0..3 {
                rgb.extend((0..cell).map(|i| {
                    weights
                        .iter()
                        .enumerate()
                        .map(|(k, w)| w[c] * slice[k * cell + i])
                        .sum::<f32>()
                }));
            }
        }
        let mut pc = po.clone();
        pc.push(vec![0.0, 1.0, 2.0]);
        Self {
            ndf: grid(&t.ndf, Vec::new(), false),
            sigma: grid(&t.sigma, Vec::new(), false),
            vndf: grid(&t.vndf, po.clone(), true),
            luminance: grid(&t.luminance, po, true),
            spectra: grid(&t.spectra, pl, false),
            rgb: Warp2D::new(
                &rgb,
                t.spectra.nx as usize,
                t.spectra.ny as usize,
                pc,
                false,
            ),
            isotropic: t.is_isotropic(),
        }
    }

    /// Whether the table ignores the outgoing azimuth.
    pub fn is_isotropic(&self) -> bool {
        self.isotropic
    }

    /// M at the unit-square point `s` for `wo` = (φo, θo), in `lanes`, clamped to ≥ 0.
    fn values(&self, s: Vec2, phi_o: f32, theta_o: f32, lanes: Lanes) -> Rgb {
        let (table, l) = match lanes {
            Lanes::Rgb => (&self.rgb, [0.0, 1.0, 2.0]),
            Lanes::Spectral(l) => (&self.spectra, l),
        };
        Rgb::from(l.map(|l| table.eval(s, &[phi_o, theta_o, l]).max(0.0)))
    }

    /// `wm`'s point on the unit square for an outgoing azimuth `phi_o`.
    fn u_wm(&self, wm: Vec3A, phi_o: f32) -> Vec2 {
        let (theta_m, phi_m) = spherical(wm);
        let v = phi_to_u(if self.isotropic { phi_m - phi_o } else { phi_m });
        Vec2::new(theta_to_u(theta_m), v - v.floor())
    }

    /// f(wo, wi): reflection only, either side (mirrored to +z).
    pub fn f(&self, wo: Vec3A, wi: Vec3A, lanes: Lanes) -> Rgb {
        if !same_hemisphere(wo, wi) {
            return Rgb::ZERO;
        }
        let (wo, wi) = if wo.z < 0.0 { (-wo, -wi) } else { (wo, wi) };
        let wm = wo + wi;
        if wm.length_squared() == 0.0 {
            return Rgb::ZERO;
        }
        let wm = wm.normalize();
        let (theta_o, phi_o) = spherical(wo);
        let params = [phi_o, theta_o];
        let u_wm = self.u_wm(wm, phi_o);
        let (s, _) = self.vndf.invert(u_wm, &params);
        let fr = self.values(s, phi_o, theta_o, lanes);
        let u_wo = Vec2::new(theta_to_u(theta_o), phi_to_u(phi_o));
        fr * (self.ndf.eval(u_wm, &[]) / (4.0 * self.sigma.eval(u_wo, &[]) * wi.z))
    }

    /// Solid-angle pdf of [`MeasuredBrdf::sample`] drawing `wi` for `wo`.
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        if !same_hemisphere(wo, wi) {
            return 0.0;
        }
        let (wo, wi) = if wo.z < 0.0 { (-wo, -wi) } else { (wo, wi) };
        let wm = wo + wi;
        if wm.length_squared() == 0.0 {
            return 0.0;
        }
        let wm = wm.normalize();
        let (theta_o, phi_o) = spherical(wo);
        let params = [phi_o, theta_o];
        let u_wm = self.u_wm(wm, phi_o);
        let (s, vndf_pdf) = self.vndf.invert(u_wm, &params);
        let lum = self.luminance.eval(s, &params);
        let sin_m = (wm.x * wm.x + wm.y * wm.y).sqrt();
        let jacobian = 4.0 * wi.dot(wm) * (2.0 * PI * PI * u_wm.x * sin_m).max(1e-6);
        let pdf = vndf_pdf * lum / jacobian;
        if pdf.is_finite() { pdf.max(0.0) } else { 0.0 }
    }

    /// Draws `wi` for `wo` from the uniform `u`.
    pub fn sample(&self, wo: Vec3A, u: Vec2, lanes: Lanes) -> Option<BsdfSample> {
        let flip = wo.z <= 0.0;
        let wo = if flip { -wo } else { wo };
        let (theta_o, phi_o) = spherical(wo);
        let params = [phi_o, theta_o];
        let (s, lum_pdf) = self.luminance.sample(Vec2::new(u.y, u.x), &params);
        let (u_wm, vndf_pdf) = self.vndf.sample(s, &params);
        let theta_m = u_to_theta(u_wm.x);
        let phi_m = u_to_phi(u_wm.y) + if self.isotropic { phi_o } else { 0.0 };
        let (sin_m, cos_m) = theta_m.sin_cos();
        let wm = Vec3A::new(sin_m * phi_m.cos(), sin_m * phi_m.sin(), cos_m);
        let wi = reflect(wo, wm);
        if wi.z <= 0.0 {
            return None;
        }
        let fr = self.values(s, phi_o, theta_o, lanes);
        let u_wo = Vec2::new(theta_to_u(theta_o), phi_to_u(phi_o));
        let f = fr * (self.ndf.eval(u_wm, &[]) / (4.0 * self.sigma.eval(u_wo, &[]) * wi.z));
        let jacobian = 4.0 * wo.dot(wm) * (2.0 * PI * PI * u_wm.x * sin_m).max(1e-6);
        let pdf = vndf_pdf * lum_pdf / jacobian;
        (pdf > 0.0 && pdf.is_finite() && f.is_finite()).then(|| BsdfSample {
            f,
            wi: if flip { -wi } else { wi },
            pdf,
            specular: false,
            eta: 1.0,
        })
    }
}

#[cfg(test)]
mod tests;
