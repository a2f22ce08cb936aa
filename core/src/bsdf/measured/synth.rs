//! Synthetic measured tables of known BRDFs, for tests: no RGL file ships with rayfarm.
//!
//! [`lambertian`] tabulates f = ρ(λ)/π in the parameterisation of [`super`]: D = 1/π
//! (a cosine-normalised distribution of normals), whence σ(wo) = (1 + cos θo)/2, the
//! visible normals' density on the unit square 2π u sin θm max(0, wo·wm)/σ(wo), and the
//! stored values M = f cos θi / p(wi) = 4 ρ σ(wo) max(0, cos θi), with wi the reflection
//! of wo about the normal the tabulated warp sends each grid point to. Only interpolation
//! separates what it tabulates from a Lambertian.
//!
//! Owns nothing the renderer reads; it must not be used outside tests and tools.

use std::f32::consts::PI;

use glam::{Vec2, Vec3A};

use super::format::{Grid, MeasuredTable};
use super::warp::Warp2D;
use super::{u_to_phi, u_to_theta};

/// A Lambertian of albedo `albedo` (pairs of nm and value, increasing), at `n_theta`
/// outgoing elevations up to 85°, its visible normals on a `n_vndf`² grid and its values
/// on an `n`² grid.
pub fn lambertian(albedo: &[(f32, f32)], n_theta: usize, n_vndf: usize, n: usize) -> MeasuredTable {
    let theta_i: Vec<f32> = (0..n_theta)
        .map(|k| k as f32 / (n_theta - 1) as f32 * 85f32.to_radians())
        .collect();
    let sigma_of = |theta: f32| 0.5 * (1.0 + theta.cos());
    let node = |i: usize, n: usize| i as f32 / (n - 1) as f32;
    let constant = |v: f32, n: usize| Grid {
        nx: n as u32,
        ny: n as u32,
        values: vec![v; n * n],
    };
    let mut sigma = constant(0.0, n_vndf);
    for y in 0..n_vndf {
        for x in 0..n_vndf {
            sigma.values[y * n_vndf + x] = sigma_of(u_to_theta(node(x, n_vndf)));
        }
    }
    let normal = |u: Vec2| {
        let (t, p) = (u_to_theta(u.x), u_to_phi(u.y));
        Vec3A::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
    };
    let mut vndf = Vec::new();
    let mut luminance = Vec::new();
    let mut spectra = Vec::new();
    for &theta in &theta_i {
        let wo = Vec3A::new(theta.sin(), 0.0, theta.cos());
        let s = sigma_of(theta);
        let mut slice = Vec::with_capacity(n_vndf * n_vndf);
        for y in 0..n_vndf {
            for x in 0..n_vndf {
                let u = Vec2::new(node(x, n_vndf), node(y, n_vndf));
                let wm = normal(u);
                let d = 2.0 * PI * u.x * u_to_theta(u.x).sin() * wo.dot(wm).max(0.0) / s;
                slice.push(d);
            }
        }
        let warp = Warp2D::new(&slice, n_vndf, n_vndf, Vec::new(), true);
        vndf.extend_from_slice(&slice);
        let mut m = Vec::with_capacity(n * n);
        for y in 0..n {
            for x in 0..n {
                let (u_wm, _) = warp.sample(Vec2::new(node(x, n), node(y, n)), &[]);
                let wm = normal(u_wm);
                let wi = 2.0 * wo.dot(wm) * wm - wo;
                m.push(4.0 * s * wi.z.max(0.0));
            }
        }
        luminance.extend_from_slice(&m);
        for &(_, rho) in albedo {
            spectra.extend(m.iter().map(|v| v * rho));
        }
    }
    MeasuredTable {
        phi_i: vec![0.0],
        theta_i,
        wavelengths: albedo.iter().map(|a| a.0).collect(),
        ndf: constant(1.0 / PI, n_vndf),
        sigma,
        vndf: Grid {
            nx: n_vndf as u32,
            ny: n_vndf as u32,
            values: vndf,
        },
        luminance: Grid {
            nx: n as u32,
            ny: n as u32,
            values: luminance,
        },
        spectra: Grid {
            nx: n as u32,
            ny: n as u32,
            values: spectra,
        },
        jacobian: true,
        description: format!("rayfarm synthetic Lambertian, albedo {albedo:?}"),
    }
}
