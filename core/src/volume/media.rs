//! The heterogeneous media at render time, as pbrt-v4's: `uniformgrid` (a density grid,
//! `Lescale` and `temperature` grids), `rgbgrid` (RGB coefficient and emission grids),
//! `cloud` (procedural noise) and `nanovdb` (a file's sparse float grids). Each answers
//! two questions: its coefficients and emission at a point ([`Props`]), and its majorant
//! segments along a ray ([`Majorants`]: one per cell of a 16³ majorant grid for the
//! grids, 64³ for NanoVDB, one over the box for a cloud).
//!
//! Owns the render-space ↔ medium-space ↔ unit-cube mapping of a medium's box, the
//! majorant grids' bounds, and evaluating RGB grids and blackbodies in a path's lanes.
//! It must not parse, and must not sample distances ([`super::tracking`] does).

use glam::{Mat4, Vec3, Vec3A};

use super::grid::{Dda, MajorantGrid, SampledGrid};
use super::nanovdb::FloatGrid;
use super::tracking::Segment;
use crate::description::{Rgb, Temperature};
use crate::spectrum::{BlackbodySpectrum, Channels, RgbUnboundedSpectrum, SigmoidPolynomial};

/// Most cells per axis of a grid medium's majorant grid (pbrt-v4's 16).
pub const MAJORANT_RES: u32 = 16;
/// Cells per axis of a NanoVDB medium's majorant grid (pbrt-v4's).
pub const NANOVDB_MAJORANT_RES: u32 = 64;

/// A medium's coefficients at one point, in a path's lanes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Props {
    /// Absorption.
    pub sigma_a: Rgb,
    /// Scattering.
    pub sigma_s: Rgb,
    /// Emitted radiance.
    pub le: Rgb,
}

/// What a path's lanes make of a medium's constant parameters: found once per segment
/// walk, read at every collision.
#[derive(Clone, Copy, Debug)]
pub struct Base {
    /// `sigma_a` (times `scale`).
    pub sigma_a: Rgb,
    /// `sigma_s` (times `scale`).
    pub sigma_s: Rgb,
    /// `Le` (normalised and scaled), zero when it does not emit.
    pub le: Rgb,
}

/// A medium's box in its own space and where render space lies in it.
#[derive(Clone, Debug)]
pub struct BoxSpace {
    medium_from_render: Mat4,
    p0: Vec3A,
    inv_extent: Vec3A,
    p1: Vec3A,
}

/// A ray in a box's unit cube, with the span of it inside the box.
#[derive(Clone, Copy, Debug)]
pub struct BoxRay {
    /// Origin in unit-cube coordinates.
    pub o: Vec3A,
    /// Direction (same parameter `t` as the render-space ray).
    pub d: Vec3A,
    /// Entry.
    pub t0: f32,
    /// Exit.
    pub t1: f32,
}

impl BoxSpace {
    /// The box `p0`–`p1` of medium space, `medium_from_render` mapping render space to it.
    pub fn new(medium_from_render: Mat4, p0: Vec3, p1: Vec3) -> Self {
        Self {
            medium_from_render,
            p0: p0.into(),
            p1: p1.into(),
            inv_extent: (1.0 / (p1 - p0)).into(),
        }
    }

    /// Medium-space point of render-space `p`.
    #[inline]
    pub fn medium(&self, p: Vec3A) -> Vec3A {
        self.medium_from_render.transform_point3a(p)
    }

    /// Unit-cube coordinates of render-space `p`.
    #[inline]
    pub fn unit(&self, p: Vec3A) -> Vec3A {
        (self.medium(p) - self.p0) * self.inv_extent
    }

    /// The part of the ray `o + t·d`, `t` in [0, `length`), inside the box, in unit-cube
    /// coordinates; `None` when it misses.
    pub fn clip(&self, o: Vec3A, d: Vec3A, length: f32) -> Option<BoxRay> {
        let om = self.medium(o);
        let dm = self.medium_from_render.transform_vector3a(d);
        let (mut t0, mut t1) = (0.0f32, length);
        for a in 0..3 {
            let inv = 1.0 / dm[a];
            let (mut near, mut far) = ((self.p0[a] - om[a]) * inv, (self.p1[a] - om[a]) * inv);
            if near > far {
                std::mem::swap(&mut near, &mut far);
            }
            // A ray parallel to the slab and outside it gives NaN or ±inf: outside.
            if near.is_nan() || far.is_nan() {
                return None;
            }
            t0 = t0.max(near);
            t1 = t1.min(far);
        }
        (t0 < t1).then(|| BoxRay {
            o: (om - self.p0) * self.inv_extent,
            d: dm * self.inv_extent,
            t0,
            t1,
        })
    }
}

/// A ray's majorant segments in one medium.
pub enum Majorants<'a> {
    /// One segment (homogeneous media, clouds), or none.
    One(Option<Segment>),
    /// Cell by cell through a majorant grid.
    Grid(Dda<'a>),
}

impl Iterator for Majorants<'_> {
    type Item = Segment;

    #[inline]
    fn next(&mut self) -> Option<Segment> {
        match self {
            Majorants::One(s) => s.take(),
            Majorants::Grid(d) => d.next(),
        }
    }
}

/// An RGB sample of an `rgbgrid`: as given (RGB transport) and upsampled once
/// (spectral transport).
#[derive(Clone, Copy, Debug)]
pub struct RgbSample {
    rgb: Rgb,
    scale: f32,
    poly: SigmoidPolynomial,
}

impl RgbSample {
    /// `rgb` (≥ 0) and its unbounded spectrum.
    pub fn new(rgb: [f32; 3]) -> Self {
        let s = RgbUnboundedSpectrum::new(crate::spectrum::ColorSpaceId::Srgb.get(), rgb);
        Self {
            rgb: Rgb::from(rgb),
            scale: s.scale,
            poly: s.poly,
        }
    }

    /// Its value in lanes (without an illuminant).
    #[inline]
    fn at(&self, lambda: Option<&[f32; 3]>) -> Rgb {
        match lambda {
            None => self.rgb,
            Some(l) => Rgb::from(l.map(|l| self.scale * self.poly.eval(l))),
        }
    }

    /// Its largest value in either transport.
    fn max_value(&self) -> f32 {
        self.rgb
            .max_element()
            .max(self.scale * self.poly.max_value())
    }
}

/// The path's wavelengths, or `None` in RGB transport.
#[inline]
fn wavelengths<'a>(ch: &'a Channels) -> Option<&'a [f32; 3]> {
    match ch {
        Channels::Rgb => None,
        Channels::Spectral(p) => Some(p.lambda.lambda()),
    }
}

/// A blackbody at `kelvin`, normalised to 1 at its peak (pbrt-v4's `BlackbodySpectrum`),
/// in lanes; in RGB transport its colour on the film (XYZ summed as the sensor does, to
/// linear sRGB).
#[inline]
pub fn blackbody(kelvin: f32, ch: &Channels) -> Rgb {
    match wavelengths(ch) {
        Some(l) => {
            let b = BlackbodySpectrum::new(kelvin);
            Rgb::from(l.map(|l| b.eval(l)))
        }
        None => blackbody_rgb(kelvin),
    }
}

/// Temperatures of the RGB blackbody table: log-spaced from 100 K.
const BB_MIN_K: f32 = 100.0;
const BB_STEPS: usize = 512;
const BB_LOG_SPAN: f32 = 7.0; // 100 K · e⁷ ≈ 110 000 K

fn blackbody_rgb(kelvin: f32) -> Rgb {
    static TABLE: std::sync::OnceLock<Vec<Rgb>> = std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| {
        let srgb = crate::spectrum::ColorSpaceId::Srgb.get();
        (0..BB_STEPS)
            .map(|i| {
                let t = BB_MIN_K * (BB_LOG_SPAN * i as f32 / (BB_STEPS - 1) as f32).exp();
                let b = BlackbodySpectrum::new(t);
                let xyz = crate::spectrum::cie::spectrum_xyz(|i| {
                    b.eval(crate::spectrum::LAMBDA_MIN + i as f32) as f64
                })
                .map(|c| (c * crate::spectrum::CIE_Y_INTEGRAL as f64) as f32);
                Rgb::from(srgb.to_rgb(xyz)).max(Rgb::ZERO)
            })
            .collect()
    });
    let x = ((kelvin / BB_MIN_K).ln() / BB_LOG_SPAN * (BB_STEPS - 1) as f32)
        .clamp(0.0, (BB_STEPS - 1) as f32);
    let i = (x as usize).min(BB_STEPS - 2);
    let f = x - i as f32;
    table[i] * (1.0 - f) + table[i + 1] * f
}

/// Emission of a temperature `t` under `temperature`'s offset and scale, times `scale`.
#[inline]
fn thermal(t: f32, temperature: &Temperature, scale: f32, ch: &Channels) -> Rgb {
    let kelvin = (t - temperature.offset) * temperature.scale;
    if kelvin > 100.0 {
        scale * blackbody(kelvin, ch)
    } else {
        Rgb::ZERO
    }
}

/// `uniformgrid`.
#[derive(Clone, Debug)]
pub struct GridMedium {
    /// The box.
    pub space: BoxSpace,
    /// Density per sample.
    pub density: SampledGrid<f32>,
    /// `Lescale` per sample (pbrt-v4's default: one sample of 1).
    pub le_scale: SampledGrid<f32>,
    /// Temperatures, when it emits as a blackbody.
    pub temperature: Option<(SampledGrid<f32>, Temperature)>,
    /// Whether it emits (a temperature grid, or `Le` not zero).
    pub emissive: bool,
    /// The density's majorants.
    pub majorant: MajorantGrid,
}

impl GridMedium {
    #[inline]
    fn point(&self, p: Vec3A, base: &Base, ch: &Channels) -> Props {
        let u = self.space.unit(p);
        let d = self.density.lookup(u);
        let mut le = Rgb::ZERO;
        if self.emissive {
            let scale = self.le_scale.lookup(u);
            if scale > 0.0 {
                le = match &self.temperature {
                    Some((grid, t)) => thermal(grid.lookup(u), t, scale, ch),
                    None => scale * base.le,
                };
            }
        }
        Props {
            sigma_a: base.sigma_a * d,
            sigma_s: base.sigma_s * d,
            le,
        }
    }
}

/// `rgbgrid`.
#[derive(Clone, Debug)]
pub struct RgbGridMedium {
    /// The box.
    pub space: BoxSpace,
    /// Absorption per sample; `None`: 1.
    pub sigma_a: Option<SampledGrid<RgbSample>>,
    /// Scattering per sample; `None`: 1.
    pub sigma_s: Option<SampledGrid<RgbSample>>,
    /// Emission per sample (RGB illuminants).
    pub le: Option<SampledGrid<RgbSample>>,
    /// `scale`.
    pub scale: f32,
    /// `Lescale`.
    pub le_scale: f32,
    /// What RGB transport multiplies `le` by: the illuminant's photometric integral,
    /// which pbrt-v4 does not divide an RGB grid's emission by (as it does a light's), so
    /// that both transports see the same luminance.
    pub rgb_le_factor: f32,
    /// The colour space's illuminant, which multiplies `le` in spectral transport.
    pub illuminant: &'static crate::spectrum::DenseSpectrum,
    /// `scale` × the largest absorption plus scattering per cell.
    pub majorant: MajorantGrid,
}

impl RgbGridMedium {
    /// Majorant cells: `scale` × (largest `sigma_a` + largest `sigma_s`) of the samples
    /// weighing in, either transport.
    pub fn majorants(
        res: [u32; 3],
        sigma_a: Option<&SampledGrid<RgbSample>>,
        sigma_s: Option<&SampledGrid<RgbSample>>,
        scale: f32,
    ) -> MajorantGrid {
        MajorantGrid::new(res, |lo, hi| {
            let m = |g: Option<&SampledGrid<RgbSample>>| {
                g.map_or(1.0, |g| g.max_in(lo, hi, RgbSample::max_value))
            };
            scale * (m(sigma_a) + m(sigma_s))
        })
    }

    #[inline]
    fn point(&self, p: Vec3A, ch: &Channels) -> Props {
        let u = self.space.unit(p);
        let l = wavelengths(ch);
        let get = |g: &Option<SampledGrid<RgbSample>>| {
            g.as_ref()
                .map_or(Rgb::ONE, |g| g.lookup_with(u, |s| s.at(l)))
        };
        let le = match &self.le {
            Some(g) if self.le_scale > 0.0 => {
                let v = g.lookup_with(u, |s| s.at(l)) * self.le_scale;
                match l {
                    None => v * self.rgb_le_factor,
                    Some(l) => v * Rgb::from(l.map(|l| self.illuminant.eval(l))),
                }
            }
            _ => Rgb::ZERO,
        };
        Props {
            sigma_a: self.scale * get(&self.sigma_a),
            sigma_s: self.scale * get(&self.sigma_s),
            le,
        }
    }
}

/// `cloud`: pbrt-v4's procedural cloud.
#[derive(Clone, Debug)]
pub struct CloudMedium {
    /// The box.
    pub space: BoxSpace,
    /// `density`.
    pub density: f32,
    /// `wispiness`.
    pub wispiness: f32,
    /// `frequency`.
    pub frequency: f32,
}

impl CloudMedium {
    /// The density in [0, 1] at medium-space `p`: octaves of noise at a point perturbed
    /// by the noise's gradient (wisps), falling off with height, plus a floor below
    /// y = ½.
    pub fn density_at(&self, p: Vec3) -> f32 {
        use crate::texture::noise::noise;
        let mut pp = self.frequency * p;
        if self.wispiness > 0.0 {
            let (mut omega, mut lambda) = (0.05 * self.wispiness, 10.0f32);
            for _ in 0..2 {
                pp += omega * dnoise(lambda * pp);
                omega *= 0.5;
                lambda *= 1.99;
            }
        }
        let (mut d, mut omega, mut lambda) = (0.0f32, 0.5f32, 1.0f32);
        for _ in 0..5 {
            d += omega * noise(lambda * pp);
            omega *= 0.5;
            lambda *= 1.99;
        }
        let d = ((1.0 - p.y) * 4.5 * self.density * d).clamp(0.0, 1.0);
        (d + 2.0 * (0.5 - p.y).max(0.0)).clamp(0.0, 1.0)
    }
}

/// The noise's gradient by forward differences of 0.01 (pbrt-v4's `DNoise`).
fn dnoise(p: Vec3) -> Vec3 {
    use crate::texture::noise::noise;
    const DELTA: f32 = 0.01;
    let n = noise(p);
    Vec3::new(
        noise(p + Vec3::new(DELTA, 0.0, 0.0)),
        noise(p + Vec3::new(0.0, DELTA, 0.0)),
        noise(p + Vec3::new(0.0, 0.0, DELTA)),
    )
    .map(|v| (v - n) / DELTA)
}

/// `nanovdb`.
#[derive(Debug)]
pub struct NanoVdbMedium {
    /// The grids' world boxes together (medium space), the majorant grid's box.
    pub space: BoxSpace,
    /// The density grid.
    pub density: FloatGrid,
    /// The temperature grid, when the file has one.
    pub temperature: Option<FloatGrid>,
    /// `Lescale`.
    pub le_scale: f32,
    /// How temperature becomes kelvin.
    pub kelvin: Temperature,
    /// The density's majorants.
    pub majorant: MajorantGrid,
}

impl NanoVdbMedium {
    #[inline]
    fn point(&self, p: Vec3A, base: &Base, ch: &Channels) -> Props {
        let pm = self.space.medium(p);
        let d = self.density.sample_world(pm);
        let le = match &self.temperature {
            Some(t) if self.le_scale > 0.0 => {
                thermal(t.sample_world(pm), &self.kelvin, self.le_scale, ch)
            }
            _ => Rgb::ZERO,
        };
        Props {
            sigma_a: base.sigma_a * d,
            sigma_s: base.sigma_s * d,
            le,
        }
    }
}

/// How a medium's density varies.
#[derive(Debug)]
pub enum Kind {
    /// The same everywhere.
    Homogeneous,
    /// `uniformgrid`.
    Grid(Box<GridMedium>),
    /// `rgbgrid`.
    RgbGrid(Box<RgbGridMedium>),
    /// `cloud`.
    Cloud(Box<CloudMedium>),
    /// `nanovdb`.
    NanoVdb(Box<NanoVdbMedium>),
}

impl Kind {
    /// The coefficients and emission at render-space `p`.
    #[inline]
    pub fn point(&self, p: Vec3A, base: &Base, ch: &Channels) -> Props {
        match self {
            Kind::Homogeneous => Props {
                sigma_a: base.sigma_a,
                sigma_s: base.sigma_s,
                le: base.le,
            },
            Kind::Grid(g) => g.point(p, base, ch),
            Kind::RgbGrid(g) => g.point(p, ch),
            Kind::Cloud(c) => {
                let d = c.density_at(c.space.medium(p).into());
                Props {
                    sigma_a: base.sigma_a * d,
                    sigma_s: base.sigma_s * d,
                    le: Rgb::ZERO,
                }
            }
            Kind::NanoVdb(v) => v.point(p, base, ch),
        }
    }

    /// The majorant segments of the ray `o + t·d` (unit `d`), `t` in [0, `length`).
    #[inline]
    pub fn majorants(&self, o: Vec3A, d: Vec3A, length: f32, base: &Base) -> Majorants<'_> {
        let sigma_t = base.sigma_a + base.sigma_s;
        fn grid<'g>(
            space: &BoxSpace,
            grid: &'g MajorantGrid,
            (o, d, length): (Vec3A, Vec3A, f32),
            sigma_t: Rgb,
        ) -> Majorants<'g> {
            space.clip(o, d, length).map_or(Majorants::One(None), |r| {
                Majorants::Grid(grid.walk(r.o, r.d, r.t0, r.t1, sigma_t))
            })
        }
        let ray = (o, d, length);
        match self {
            Kind::Homogeneous => Majorants::One(Some(Segment {
                t0: 0.0,
                t1: length,
                sigma_maj: sigma_t,
            })),
            Kind::Grid(g) => grid(&g.space, &g.majorant, ray, sigma_t),
            Kind::RgbGrid(g) => grid(&g.space, &g.majorant, ray, Rgb::ONE),
            Kind::NanoVdb(v) => grid(&v.space, &v.majorant, ray, sigma_t),
            Kind::Cloud(c) => Majorants::One(c.space.clip(o, d, length).map(|r| Segment {
                t0: r.t0,
                t1: r.t1,
                sigma_maj: sigma_t,
            })),
        }
    }

    /// Whether it can emit anywhere.
    pub fn emits(&self, base_le: bool) -> bool {
        match self {
            Kind::Homogeneous => base_le,
            Kind::Grid(g) => g.emissive,
            Kind::RgbGrid(g) => g.le.is_some() && g.le_scale > 0.0,
            Kind::Cloud(_) => false,
            Kind::NanoVdb(v) => v.temperature.is_some() && v.le_scale > 0.0,
        }
    }
}
