//! The Beckmann microfacet distribution, and the closed set of distributions.
//!
//! pbrt-v4 files only ever ask for Trowbridge–Reitz; Beckmann is what Tungsten and
//! Mitsuba default to, and what a reference rendered by them needs (veach-mis).

use std::f32::consts::PI;

use glam::{Vec2, Vec3A};

use super::TrowbridgeReitz;

/// Anisotropic Beckmann–Spizzichino distribution; normals sampled from D(wm)·cos θm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beckmann {
    /// α along x.
    pub alpha_x: f32,
    /// α along y.
    pub alpha_y: f32,
}

impl Beckmann {
    fn d(&self, wm: Vec3A) -> f32 {
        let cos2 = wm.z * wm.z;
        if cos2 < 1e-12 {
            return 0.0;
        }
        let sin2 = (1.0 - cos2).max(0.0);
        let tan2 = sin2 / cos2;
        let (c2, s2) = if sin2 > 0.0 {
            (wm.x * wm.x / sin2, wm.y * wm.y / sin2)
        } else {
            (1.0, 0.0)
        };
        let e = tan2 * (c2 / (self.alpha_x * self.alpha_x) + s2 / (self.alpha_y * self.alpha_y));
        (-e).exp() / (PI * self.alpha_x * self.alpha_y * cos2 * cos2)
    }

    /// Smith Λ with Walter et al.'s rational approximation.
    fn lambda(&self, w: Vec3A) -> f32 {
        let cos2 = w.z * w.z;
        let sin2 = (1.0 - cos2).max(0.0);
        if sin2 == 0.0 {
            return 0.0;
        }
        let tan = (sin2 / cos2).sqrt();
        let (c2, s2) = (w.x * w.x / sin2, w.y * w.y / sin2);
        let alpha = (c2 * self.alpha_x * self.alpha_x + s2 * self.alpha_y * self.alpha_y).sqrt();
        let a = 1.0 / (alpha * tan);
        if a >= 1.6 {
            0.0
        } else {
            (1.0 - 1.259 * a + 0.396 * a * a) / (3.535 * a + 2.181 * a * a)
        }
    }

    fn sample_wm(&self, w: Vec3A, u: Vec2) -> Vec3A {
        let log = (1.0 - u.x).max(f32::MIN_POSITIVE).ln();
        let (phi, tan2) = if self.alpha_x == self.alpha_y {
            (2.0 * PI * u.y, -self.alpha_x * self.alpha_x * log)
        } else {
            let mut phi = (self.alpha_y / self.alpha_x * (2.0 * PI * u.y + 0.5 * PI).tan()).atan();
            if u.y > 0.5 {
                phi += PI;
            }
            let (s, c) = phi.sin_cos();
            (
                phi,
                -log / (c * c / (self.alpha_x * self.alpha_x)
                    + s * s / (self.alpha_y * self.alpha_y)),
            )
        };
        let cos = 1.0 / (1.0 + tan2).sqrt();
        let sin = (1.0 - cos * cos).max(0.0).sqrt();
        let wm = Vec3A::new(sin * phi.cos(), sin * phi.sin(), cos);
        if w.z < 0.0 { -wm } else { wm }
    }
}

/// The closed set of microfacet distributions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Microfacet {
    /// GGX; pbrt-v4's only one. Visible normals are sampled.
    TrowbridgeReitz(TrowbridgeReitz),
    /// Beckmann; normals sampled by D·cos.
    Beckmann(Beckmann),
}

impl Microfacet {
    /// Equal roughness along both tangents: the lobe is the same about the normal.
    pub fn is_isotropic(&self) -> bool {
        match self {
            Microfacet::TrowbridgeReitz(t) => t.alpha_x == t.alpha_y,
            Microfacet::Beckmann(b) => b.alpha_x == b.alpha_y,
        }
    }

    /// Normal density D(wm).
    pub fn d(&self, wm: Vec3A) -> f32 {
        match self {
            Microfacet::TrowbridgeReitz(t) => t.d(wm),
            Microfacet::Beckmann(b) => b.d(wm),
        }
    }

    /// Height-correlated masking–shadowing.
    pub fn g(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        match self {
            Microfacet::TrowbridgeReitz(t) => t.g(wo, wi),
            Microfacet::Beckmann(b) => 1.0 / (1.0 + b.lambda(wo) + b.lambda(wi)),
        }
    }

    /// Density of [`Microfacet::sample_wm`] over microfacet normals.
    pub fn pdf(&self, w: Vec3A, wm: Vec3A) -> f32 {
        match self {
            Microfacet::TrowbridgeReitz(t) => t.pdf(w, wm),
            Microfacet::Beckmann(b) => b.d(wm) * wm.z.abs(),
        }
    }

    /// Samples a microfacet normal on the side of `w`.
    pub fn sample_wm(&self, w: Vec3A, u: Vec2) -> Vec3A {
        match self {
            Microfacet::TrowbridgeReitz(t) => t.sample_wm(w, u),
            Microfacet::Beckmann(b) => b.sample_wm(w, u),
        }
    }
}
