//! Synthetic measured tables of known BRDFs, for tests: no RGL file ships with rayfarm.
//!
//! A table is made from a microfacet distribution D, its projected area σ(wo) =
//! ∫ D(m) max(0, wo·m) dm, and the BRDF's values in the stored form M = f cos θi / p(wi)
//! with p = D(wm) / (4 σ(wo)), the density of reflecting wo about a visible normal. The
//! visible normals' density on the unit square, 2π² u sin θm · D(wm) max(0, wo·wm) / σ(wo),
//! is tabulated at the grid's nodes; M is evaluated where the tabulated warp sends each
//! node of its grid, as a measurement would be.
//!
//! [`lambertian`]: f = ρ/π with D = 1/π (a cosine-normalised distribution), whence
//! σ = (1 + cos θo)/2 and M = 4 ρ σ(wo) max(0, cos θi). [`ggx`]: a Trowbridge–Reitz
//! conductor of roughness α with a Fresnel factor F(λ) independent of angle, f = F D G2 /
//! (4 cos θo cos θi), so that M = F G2(wo, wi) / G1(wo) with σ = cos θo / G1(wo). Only
//! interpolation separates what they tabulate from the closed forms.
//!
//! Owns nothing the renderer reads; it must not be used outside tests and tools.

use std::f32::consts::PI;

use glam::{Vec2, Vec3A};

use super::format::{Grid, MeasuredTable};
use super::warp::Warp2D;
use super::{u_to_phi, u_to_theta};

/// The normal at a point of the unit square (φ measured from the outgoing azimuth).
fn normal(u: Vec2) -> Vec3A {
    let (t, p) = (u_to_theta(u.x), u_to_phi(u.y));
    Vec3A::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
}

/// Sizes of a synthetic table.
#[derive(Clone, Copy, Debug)]
pub struct Resolution {
    /// Outgoing elevations, from 0 to 89°.
    pub theta: usize,
    /// Side of the grids of D, σ and the visible normals.
    pub vndf: usize,
    /// Side of the grid of the stored values.
    pub values: usize,
}

/// Tabulates `d`, `sigma` (of θo) and `m` (of wo, wi, before the spectral factor) with
/// the spectral factor `spectrum` (pairs of nm and value, increasing).
fn tabulate(
    spectrum: &[(f32, f32)],
    res: Resolution,
    d: impl Fn(Vec3A) -> f32,
    sigma_of: impl Fn(f32) -> f32,
    m_of: impl Fn(Vec3A, Vec3A) -> f32,
    description: String,
) -> MeasuredTable {
    let (nv, n) = (res.vndf, res.values);
    let theta_i: Vec<f32> = (0..res.theta)
        .map(|k| k as f32 / (res.theta - 1) as f32 * 89f32.to_radians())
        .collect();
    let node = |i: usize, n: usize| i as f32 / (n - 1) as f32;
    let square = |n: usize, f: &dyn Fn(Vec2) -> f32| {
        let mut values = Vec::with_capacity(n * n);
        for y in 0..n {
            for x in 0..n {
                values.push(f(Vec2::new(node(x, n), node(y, n))));
            }
        }
        values
    };
    let (mut vndf, mut luminance, mut spectra) = (Vec::new(), Vec::new(), Vec::new());
    for &theta in &theta_i {
        let wo = Vec3A::new(theta.sin(), 0.0, theta.cos());
        let s = sigma_of(theta);
        let slice = square(nv, &|u| {
            let wm = normal(u);
            2.0 * PI * PI * u.x * u_to_theta(u.x).sin() * d(wm) * wo.dot(wm).max(0.0) / s
        });
        let warp = Warp2D::new(&slice, nv, nv, Vec::new(), true);
        vndf.extend_from_slice(&slice);
        let m = square(n, &|u| {
            let wm = normal(warp.sample(u, &[]).0);
            let wi = 2.0 * wo.dot(wm) * wm - wo;
            if wi.z > 0.0 { m_of(wo, wi) } else { 0.0 }
        });
        luminance.extend_from_slice(&m);
        for &(_, k) in spectrum {
            spectra.extend(m.iter().map(|v| v * k));
        }
    }
    let grid = |n: usize, values: Vec<f32>| Grid {
        nx: n as u32,
        ny: n as u32,
        values,
    };
    MeasuredTable {
        phi_i: vec![0.0],
        theta_i,
        wavelengths: spectrum.iter().map(|a| a.0).collect(),
        ndf: grid(nv, square(nv, &|u| d(normal(u)))),
        sigma: grid(nv, square(nv, &|u| sigma_of(u_to_theta(u.x)))),
        vndf: grid(nv, vndf),
        luminance: grid(n, luminance),
        spectra: grid(n, spectra),
        jacobian: true,
        description,
    }
}

/// A Lambertian of albedo `albedo` (pairs of nm and value, increasing).
pub fn lambertian(albedo: &[(f32, f32)], res: Resolution) -> MeasuredTable {
    tabulate(
        albedo,
        res,
        |_| 1.0 / PI,
        |theta| 0.5 * (1.0 + theta.cos()),
        |wo, wi| 4.0 * 0.5 * (1.0 + wo.z) * wi.z,
        format!("rayfarm synthetic Lambertian, albedo {albedo:?}"),
    )
}

/// Trowbridge–Reitz Λ of a direction with cos θ = `z`.
fn lambda(alpha: f32, z: f32) -> f32 {
    let tan2 = (1.0 - z * z).max(0.0) / (z * z);
    0.5 * ((1.0 + alpha * alpha * tan2).sqrt() - 1.0)
}

/// A rough conductor: Trowbridge–Reitz of roughness `alpha`, height-correlated masking and
/// shadowing, and the angle-independent Fresnel factor `fresnel` (pairs of nm and value).
pub fn ggx(alpha: f32, fresnel: &[(f32, f32)], res: Resolution) -> MeasuredTable {
    let a2 = alpha * alpha;
    tabulate(
        fresnel,
        res,
        |m| {
            let t = (m.x * m.x + m.y * m.y) / a2 + m.z * m.z;
            1.0 / (PI * a2 * t * t)
        },
        // cos θ (1 + Λ), in a form that stays exact at the horizon (α/2 there).
        |theta| {
            let (sin, cos) = theta.sin_cos();
            0.5 * (cos + (cos * cos + a2 * sin * sin).sqrt())
        },
        |wo, wi| (1.0 + lambda(alpha, wo.z)) / (1.0 + lambda(alpha, wo.z) + lambda(alpha, wi.z)),
        format!("rayfarm synthetic Trowbridge-Reitz alpha {alpha}, Fresnel {fresnel:?}"),
    )
}
