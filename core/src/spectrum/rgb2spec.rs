//! RGB → spectrum (Jakob & Hanika 2019, "A Low-Dimensional Function Space for Efficient
//! Spectral Upsampling", as pbrt-v4 uses it): a reflectance is the sigmoid of a quadratic,
//! s(λ) = ½ + x / (2√(1 + x²)), x = c₀λ² + c₁λ + c₂, whose colour under the colour space's
//! illuminant is the given RGB.
//!
//! The coefficients are fitted by Gauss–Newton on the CIELAB difference (the residual pbrt-v4's
//! table generator uses, so that colours no sigmoid reaches get the same compromise), with the
//! 1 nm CIE tables. [`RgbToSpectrumTable`] holds fits on a `res³` grid per largest component,
//! indexed as pbrt-v4 indexes its tables: the largest component `z` on a nonlinear scale
//! (smoothstep∘smoothstep, dense near 0 and 1), the other two divided by it; each column is
//! swept in `z` from `res/5` outwards, each fit starting from its neighbour's. Columns are
//! fitted at their first lookup (timed in the tests): a deterministic function of the colour
//! space and the column alone.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

use glam::{DMat3, DVec3};

use super::cie::{N_CIE, cmf_at};
use super::color::ColorSpace;
use super::{CIE_Y_INTEGRAL, LAMBDA_MAX, LAMBDA_MIN};

/// Grid resolution of [`RgbToSpectrumTable`] per axis (pbrt-v4 uses 64).
pub const TABLE_RES: usize = 64;

/// Coefficients (c₀, c₁, c₂) of a sigmoid polynomial in λ (nm).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SigmoidPolynomial {
    /// λ² coefficient.
    pub c0: f32,
    /// λ coefficient.
    pub c1: f32,
    /// Constant.
    pub c2: f32,
}

/// ½ + x / (2√(1 + x²)), 0 or 1 at ∓∞.
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    if x.is_infinite() {
        return if x > 0.0 { 1.0 } else { 0.0 };
    }
    0.5 + x / (2.0 * (1.0 + x * x).sqrt())
}

impl SigmoidPolynomial {
    /// The value at `lambda` (nm), in [0, 1].
    #[inline]
    pub fn eval(&self, lambda: f32) -> f32 {
        sigmoid((self.c0 * lambda + self.c1) * lambda + self.c2)
    }

    /// The largest value over 360..=830 nm (ends or the vertex of the quadratic).
    pub fn max_value(&self) -> f32 {
        let mut m = self.eval(LAMBDA_MIN).max(self.eval(LAMBDA_MAX));
        if self.c0 != 0.0 {
            let v = -self.c1 / (2.0 * self.c0);
            if (LAMBDA_MIN..=LAMBDA_MAX).contains(&v) {
                m = m.max(self.eval(v));
            }
        }
        m
    }
}

/// Map from normalised wavelength t = (λ − 360)/470 in [0, 1] (the fit's variable, better
/// conditioned) to λ in nm: coefficients in t → coefficients in λ.
fn to_nm(c: [f64; 3]) -> SigmoidPolynomial {
    let (o, s) = (LAMBDA_MIN as f64, 1.0 / (LAMBDA_MAX - LAMBDA_MIN) as f64);
    let [a, b, cc] = c;
    SigmoidPolynomial {
        c0: (a * s * s) as f32,
        c1: (b * s - 2.0 * a * o * s * s) as f32,
        c2: (cc - b * o * s + a * o * o * s * s) as f32,
    }
}

/// Inverse of [`to_nm`].
fn from_nm(p: SigmoidPolynomial) -> [f64; 3] {
    let (o, s) = (LAMBDA_MIN as f64, 1.0 / (LAMBDA_MAX - LAMBDA_MIN) as f64);
    let (a0, b0, c0) = (p.c0 as f64, p.c1 as f64, p.c2 as f64);
    let a = a0 / (s * s);
    let b = (b0 + 2.0 * a * o * s * s) / s;
    let c = c0 + b * o * s - a * o * o * s * s;
    [a, b, c]
}

/// What the fit integrates against: per 1 nm sample, normalised λ and x̄ȳz̄ × illuminant / ∫ȳ.
#[derive(Debug)]
pub(crate) struct Fitter {
    t: Vec<f64>,
    w: Vec<DVec3>,
    white: DVec3,
    xyz_from_rgb: DMat3,
}

/// CIELAB's f(t).
fn lab_f(t: f64) -> (f64, f64) {
    const D: f64 = 6.0 / 29.0;
    if t > D * D * D {
        let c = t.cbrt();
        (c, c / (3.0 * t))
    } else {
        (t / (3.0 * D * D) + 4.0 / 29.0, 1.0 / (3.0 * D * D))
    }
}

impl Fitter {
    pub(crate) fn new(cs: &ColorSpace) -> Self {
        let mut t = Vec::with_capacity(N_CIE);
        let mut w = Vec::with_capacity(N_CIE);
        let illum = cs.illuminant.values();
        for (i, &v) in illum.iter().enumerate() {
            t.push(i as f64 / (N_CIE - 1) as f64);
            let c = cmf_at(i);
            let k = v as f64 / CIE_Y_INTEGRAL as f64;
            w.push(DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * k);
        }
        Self {
            t,
            w,
            white: DVec3::from(cs.white_xyz),
            xyz_from_rgb: cs.xyz_from_rgb_f64,
        }
    }

    /// XYZ of the sigmoid spectrum under the illuminant, and its derivatives by the coefficients.
    fn xyz_and_jacobian(&self, c: [f64; 3]) -> (DVec3, [DVec3; 3]) {
        let mut xyz = DVec3::ZERO;
        let mut d = [DVec3::ZERO; 3];
        for (&t, &w) in self.t.iter().zip(&self.w) {
            let x = (c[0] * t + c[1]) * t + c[2];
            let q = 1.0 + x * x;
            let r = 1.0 / q.sqrt();
            let s = 0.5 + 0.5 * x * r;
            let ds = 0.5 * r / q;
            xyz += w * s;
            let g = w * ds;
            d[0] += g * (t * t);
            d[1] += g * t;
            d[2] += g;
        }
        (xyz, d)
    }

    /// CIELAB of an XYZ against the colour space's white, and its Jacobian (rows L, a, b).
    fn lab(&self, xyz: DVec3) -> (DVec3, DMat3) {
        let (fx, dx) = lab_f(xyz.x / self.white.x);
        let (fy, dy) = lab_f(xyz.y / self.white.y);
        let (fz, dz) = lab_f(xyz.z / self.white.z);
        let lab = DVec3::new(116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz));
        let (gx, gy, gz) = (dx / self.white.x, dy / self.white.y, dz / self.white.z);
        // Columns: ∂/∂X, ∂/∂Y, ∂/∂Z.
        let j = DMat3::from_cols(
            DVec3::new(0.0, 500.0 * gx, 0.0),
            DVec3::new(116.0 * gy, -500.0 * gy, 200.0 * gy),
            DVec3::new(0.0, 0.0, -200.0 * gz),
        );
        (lab, j)
    }

    /// Gauss–Newton from `c` towards `rgb` (at most `iters` steps; stops at |ΔLab|² < `tol`).
    pub(crate) fn fit(&self, rgb: DVec3, mut c: [f64; 3], iters: usize, tol: f64) -> [f64; 3] {
        let (target, _) = self.lab(self.xyz_from_rgb * rgb);
        for _ in 0..iters {
            let (xyz, d) = self.xyz_and_jacobian(c);
            let (lab, jl) = self.lab(xyz);
            let r = lab - target;
            let j = jl * DMat3::from_cols(d[0], d[1], d[2]);
            let det = j.determinant();
            if !det.is_finite() || det.abs() < 1e-15 {
                break;
            }
            let step = j.inverse() * r;
            for k in 0..3 {
                c[k] -= step[k];
            }
            let m = c[0].max(c[1]).max(c[2]);
            if m > 200.0 {
                c = c.map(|v| v * 200.0 / m);
            }
            if r.length_squared() < tol {
                break;
            }
        }
        c
    }
}

/// smoothstep(x) = 3x² − 2x³.
fn smoothstep(x: f64) -> f64 {
    x * x * (3.0 - 2.0 * x)
}

/// Sigmoid-polynomial coefficients on a `res³` grid for each choice of the largest component,
/// fitted lazily one column (largest component, x, y; every z) at a time, at the column's
/// first lookup. A column's fit depends on nothing but its indices, so the table's values do
/// not depend on which lookups came first or on which thread: renders stay bit-identical.
#[derive(Debug)]
pub struct RgbToSpectrumTable {
    res: usize,
    /// `z` at each grid index (increasing, 0 to 1).
    scale: Vec<f32>,
    scale_f64: Vec<f64>,
    fitter: Fitter,
    /// `[maxc][y][x]` → coefficients in λ (nm) for every z.
    columns: Vec<OnceLock<Box<[SigmoidPolynomial]>>>,
}

/// pbrt-v4's iteration cap and stopping tolerance (|ΔLab|²).
const FIT_ITERS: usize = 15;
const FIT_TOL: f64 = 1e-6;

impl RgbToSpectrumTable {
    /// The table of [`TABLE_RES`]³ × 3 for `cs` (columns fitted at first use).
    pub fn build(cs: &ColorSpace) -> Self {
        Self::build_res(cs, TABLE_RES)
    }

    /// As [`Self::build`] at resolution `res` (≥ 6).
    pub fn build_res(cs: &ColorSpace, res: usize) -> Self {
        assert!(res >= 6);
        let scale_f64: Vec<f64> = (0..res)
            .map(|k| smoothstep(smoothstep(k as f64 / (res - 1) as f64)))
            .collect();
        Self {
            res,
            scale: scale_f64.iter().map(|&v| v as f32).collect(),
            scale_f64,
            fitter: Fitter::new(cs),
            columns: (0..3 * res * res).map(|_| OnceLock::new()).collect(),
        }
    }

    /// Fits every column now, on up to `threads` threads (what a texture-heavy scene may want
    /// at build time; the values are those lazy lookups would give).
    pub fn fill(&self, threads: usize) {
        let next = AtomicUsize::new(0);
        std::thread::scope(|s| {
            for _ in 0..threads.max(1) {
                s.spawn(|| {
                    loop {
                        let col = next.fetch_add(1, Ordering::Relaxed);
                        if col >= self.columns.len() {
                            break;
                        }
                        self.column(col);
                    }
                });
            }
        });
    }

    /// Column `col`'s coefficients, fitted on first use.
    #[inline]
    fn column(&self, col: usize) -> &[SigmoidPolynomial] {
        self.columns[col].get_or_init(|| self.fit_column(col))
    }

    /// Fits one column (largest component `l`, ratios x, y) over every z, sweeping from
    /// `res/5` up and then down, each fit starting from the last (as pbrt-v4's generator).
    #[allow(clippy::needless_range_loop)]
    fn fit_column(&self, col: usize) -> Box<[SigmoidPolynomial]> {
        let res = self.res;
        let (l, yi, xi) = (col / (res * res), (col / res) % res, col % res);
        let (x, y) = (xi as f64 / (res - 1) as f64, yi as f64 / (res - 1) as f64);
        let mut out = vec![SigmoidPolynomial::default(); res];
        let start = res / 5;
        let rgb_at = |k: usize| {
            let b = self.scale_f64[k];
            let mut rgb = [0.0; 3];
            rgb[l] = b;
            rgb[(l + 1) % 3] = x * b;
            rgb[(l + 2) % 3] = y * b;
            DVec3::from(rgb)
        };
        let mut c = [0.0; 3];
        for k in start..res {
            c = self.fitter.fit(rgb_at(k), c, FIT_ITERS, FIT_TOL);
            out[k] = to_nm(c);
        }
        c = [0.0; 3];
        for k in (0..=start).rev() {
            c = self.fitter.fit(rgb_at(k), c, FIT_ITERS, FIT_TOL);
            out[k] = to_nm(c);
        }
        out.into_boxed_slice()
    }

    /// Grid resolution.
    pub fn res(&self) -> usize {
        self.res
    }

    /// Number of columns fitted so far, of `3 res²`.
    pub fn columns_fitted(&self) -> (usize, usize) {
        (
            self.columns.iter().filter(|c| c.get().is_some()).count(),
            self.columns.len(),
        )
    }

    /// Size of the full table in bytes.
    pub fn size_bytes(&self) -> usize {
        3 * self.res.pow(3) * std::mem::size_of::<SigmoidPolynomial>()
    }

    /// The sigmoid polynomial of `rgb` (components in [0, 1]) by trilinear interpolation.
    pub fn lookup(&self, rgb: [f32; 3]) -> SigmoidPolynomial {
        let [r, g, b] = rgb.map(|v| v.clamp(0.0, 1.0));
        if r == g && g == b {
            // A constant: the sigmoid's inverse at r (±∞ at 0 and 1).
            return SigmoidPolynomial {
                c0: 0.0,
                c1: 0.0,
                c2: (r - 0.5) / (r * (1.0 - r)).sqrt(),
            };
        }
        let v = [r, g, b];
        let maxc = if r > g {
            if r > b { 0 } else { 2 }
        } else if g > b {
            1
        } else {
            2
        };
        let n = self.res;
        let z = v[maxc];
        let x = v[(maxc + 1) % 3] * (n - 1) as f32 / z;
        let y = v[(maxc + 2) % 3] * (n - 1) as f32 / z;
        let xi = (x as usize).min(n - 2);
        let yi = (y as usize).min(n - 2);
        // The interval with scale[zi] < z ≤ scale[zi + 1], within [0, n − 2].
        let zi = self
            .scale
            .partition_point(|&s| s < z)
            .saturating_sub(1)
            .min(n - 2);
        let (dx, dy) = (x - xi as f32, y - yi as f32);
        let dz = (z - self.scale[zi]) / (self.scale[zi + 1] - self.scale[zi]);
        let col = |i: usize, j: usize| self.column((maxc * n + j) * n + i);
        let (c00, c10, c01, c11) = (
            col(xi, yi),
            col(xi + 1, yi),
            col(xi, yi + 1),
            col(xi + 1, yi + 1),
        );
        let lerp = |t: f32, a: SigmoidPolynomial, b: SigmoidPolynomial| SigmoidPolynomial {
            c0: a.c0 + t * (b.c0 - a.c0),
            c1: a.c1 + t * (b.c1 - a.c1),
            c2: a.c2 + t * (b.c2 - a.c2),
        };
        let plane = |k: usize| lerp(dy, lerp(dx, c00[k], c10[k]), lerp(dx, c01[k], c11[k]));
        lerp(dz, plane(zi), plane(zi + 1))
    }
}

/// The exact fit of `rgb` (no table): Gauss–Newton from the table's interpolated guess, run
/// to convergence. For measuring the table's interpolation error.
pub fn fit_exact(cs: &ColorSpace, rgb: [f32; 3]) -> SigmoidPolynomial {
    let guess = from_nm(cs.rgb_to_spectrum_table().lookup(rgb));
    let f = Fitter::new(cs);
    let target = DVec3::new(rgb[0] as f64, rgb[1] as f64, rgb[2] as f64);
    to_nm(f.fit(target, guess, 50, 1e-20))
}

/// Linear RGB, under `cs`'s illuminant, of the sigmoid spectrum `p` (1 nm sums in f64).
pub fn rgb_of_polynomial(cs: &ColorSpace, p: SigmoidPolynomial) -> [f64; 3] {
    let f = Fitter::new(cs);
    let (a, b, c) = (p.c0 as f64, p.c1 as f64, p.c2 as f64);
    let mut xyz = DVec3::ZERO;
    for (i, &w) in f.w.iter().enumerate() {
        let l = LAMBDA_MIN as f64 + i as f64;
        let x = (a * l + b) * l + c;
        let s = if x.is_infinite() {
            if x > 0.0 { 1.0 } else { 0.0 }
        } else {
            0.5 + 0.5 * x / (1.0 + x * x).sqrt()
        };
        xyz += w * s;
    }
    (f.xyz_from_rgb.inverse() * xyz).to_array()
}
