//! Pixel reconstruction by filter importance sampling (pbrt-v4 §8.8).
//!
//! Each camera sample is placed at an offset drawn from the filter's own distribution
//! and lands in exactly one pixel with weight f/pdf, so pixel blocks need no border and
//! buckets never overlap. This module owns the filter shapes and their samplers, and
//! the bounds on their parameters ([`check`]: a radius sizes a sampler's table); it
//! must not know about films or cameras.

use glam::Vec2;

use crate::description::{FilterDesc, FilterKind};

/// Bins per unit of radius in the tabulated samplers.
const TABLE_BINS_PER_PIXEL: f32 = 64.0;

/// Largest filter radius, in pixels: pbrt-v4's filters reach 0.5 to 4, and a radius
/// sizes the tabulated sampler (2 × 64 bins a pixel; 32 pixels make 4096 bins, 16 KiB).
/// A radius of 1e8 asked for a 51 GB table.
pub const MAX_FILTER_RADIUS: f32 = 32.0;

/// Refuses a filter that [`Filter::new`] could not build in bounded memory or that
/// would weigh every sample NaN: a radius not in (0, [`MAX_FILTER_RADIUS`]], a Gaussian
/// `sigma` not positive and finite, Mitchell `B` or `C` not finite. The message names
/// the parameter as pbrt-v4 spells it.
pub fn check(desc: &FilterDesc) -> Result<(), String> {
    for (name, r) in [("xradius", desc.radius[0]), ("yradius", desc.radius[1])] {
        check_radius(name, r)?;
    }
    match desc.kind {
        FilterKind::Box | FilterKind::Triangle => Ok(()),
        FilterKind::Gaussian { sigma } if !(sigma.is_finite() && sigma > 0.0) => {
            Err(format!("sigma {sigma}: must be positive and finite"))
        }
        FilterKind::Gaussian { .. } => Ok(()),
        FilterKind::Mitchell { b, c } if !(b.is_finite() && c.is_finite()) => {
            Err(format!("B {b}, C {c}: must be finite"))
        }
        FilterKind::Mitchell { .. } => Ok(()),
    }
}

/// Refuses radius `r` of the parameter `name` (`xradius`, `yradius`).
pub fn check_radius(name: &str, r: f32) -> Result<(), String> {
    if r > 0.0 && r <= MAX_FILTER_RADIUS {
        Ok(())
    } else {
        Err(format!(
            "{name} {r}: must be positive and at most {MAX_FILTER_RADIUS} pixels"
        ))
    }
}

/// A separable filter ready to be sampled.
#[derive(Clone, Debug)]
pub struct Filter {
    x: Axis,
    y: Axis,
}

/// One axis of a separable filter.
#[derive(Clone, Debug)]
enum Axis {
    /// Uniform on [-r, r], weight 1.
    Box { r: f32 },
    /// Tent on [-r, r], sampled exactly, weight 1.
    Triangle { r: f32 },
    /// Tabulated |f| with a piecewise-constant CDF; weight f(x)/pdf(x).
    Table(Table),
}

#[derive(Clone, Debug)]
struct Table {
    r: f32,
    /// f at bin centres (may be negative for Mitchell).
    f: Vec<f32>,
    /// CDF of |f| over bins, `f.len() + 1` entries from 0 to 1.
    cdf: Vec<f32>,
    /// ∫|f| over [-r, r].
    integral: f32,
}

/// Where a sample lands relative to the pixel centre, and its weight.
#[derive(Clone, Copy, Debug)]
pub struct FilterSample {
    /// Offset from the pixel centre in pixels.
    pub offset: Vec2,
    /// f(offset) / pdf(offset).
    pub weight: f32,
}

impl Filter {
    /// Builds the sampler for a described filter, or says why not ([`check`]).
    pub fn new(desc: &FilterDesc) -> Result<Self, String> {
        check(desc)?;
        let axis = |r: f32| -> Axis {
            let r = r.max(1e-3);
            match desc.kind {
                FilterKind::Box => Axis::Box { r },
                FilterKind::Triangle => Axis::Triangle { r },
                FilterKind::Gaussian { sigma } => {
                    let g = |x: f32| gaussian(x, sigma);
                    let edge = g(r);
                    Axis::Table(Table::new(r, |x| (g(x) - edge).max(0.0)))
                }
                FilterKind::Mitchell { b, c } => {
                    Axis::Table(Table::new(r, |x| mitchell_1d(2.0 * x / r, b, c)))
                }
            }
        };
        Ok(Self {
            x: axis(desc.radius[0]),
            y: axis(desc.radius[1]),
        })
    }

    /// Bytes its tabulated samplers hold (a box or a triangle holds none): what a
    /// worker's memory estimate counts for it.
    pub fn table_bytes(desc: &FilterDesc) -> u64 {
        let tabulated = matches!(
            desc.kind,
            FilterKind::Gaussian { .. } | FilterKind::Mitchell { .. }
        );
        if !tabulated {
            return 0;
        }
        desc.radius
            .iter()
            .map(|&r| {
                // f and cdf, 4 bytes an entry; a radius past the bound is refused.
                let r = r.clamp(1e-3, MAX_FILTER_RADIUS);
                (Table::bins(r) as u64 * 2 + 1) * 4
            })
            .sum()
    }

    /// Maps a uniform 2D sample to an offset and weight.
    pub fn sample(&self, u: Vec2) -> FilterSample {
        let (x, wx) = self.x.sample(u.x);
        let (y, wy) = self.y.sample(u.y);
        FilterSample {
            offset: Vec2::new(x, y),
            weight: wx * wy,
        }
    }
}

impl Axis {
    fn sample(&self, u: f32) -> (f32, f32) {
        match self {
            Axis::Box { r } => ((2.0 * u - 1.0) * r, 1.0),
            Axis::Triangle { r } => {
                // Inverse CDF of the unit tent, scaled.
                let x = if u < 0.5 {
                    -1.0 + (2.0 * u).sqrt()
                } else {
                    1.0 - (2.0 - 2.0 * u).sqrt()
                };
                (x * r, 1.0)
            }
            Axis::Table(t) => t.sample(u),
        }
    }
}

impl Table {
    /// Bins of the table for radius `r` (at most [`MAX_FILTER_RADIUS`]).
    fn bins(r: f32) -> usize {
        ((2.0 * r * TABLE_BINS_PER_PIXEL).ceil() as usize).max(8)
    }

    fn new(r: f32, f: impl Fn(f32) -> f32) -> Self {
        let n = Self::bins(r);
        let dx = 2.0 * r / n as f32;
        let vals: Vec<f32> = (0..n).map(|i| f(-r + (i as f32 + 0.5) * dx)).collect();
        let mut cdf = Vec::with_capacity(n + 1);
        let mut acc = 0.0f64;
        cdf.push(0.0);
        for v in &vals {
            acc += v.abs() as f64 * dx as f64;
            cdf.push(acc as f32);
        }
        let integral = acc as f32;
        for c in &mut cdf {
            *c /= integral;
        }
        Self {
            r,
            f: vals,
            cdf,
            integral,
        }
    }

    fn sample(&self, u: f32) -> (f32, f32) {
        let n = self.f.len();
        // Largest bin whose CDF start is ≤ u.
        let i = self.cdf.partition_point(|&c| c <= u).clamp(1, n) - 1;
        let width = self.cdf[i + 1] - self.cdf[i];
        let t = if width > 0.0 {
            ((u - self.cdf[i]) / width).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let dx = 2.0 * self.r / n as f32;
        let x = -self.r + (i as f32 + t) * dx;
        // pdf over x is |f_i| / integral, so f/pdf = sign(f_i) · integral.
        (x, self.integral.copysign(self.f[i]))
    }
}

fn gaussian(x: f32, sigma: f32) -> f32 {
    (-x * x / (2.0 * sigma * sigma)).exp() / ((2.0 * std::f32::consts::PI).sqrt() * sigma)
}

/// Mitchell–Netravali on [-2, 2].
fn mitchell_1d(x: f32, b: f32, c: f32) -> f32 {
    let x = x.abs();
    if x <= 1.0 {
        ((12.0 - 9.0 * b - 6.0 * c) * x * x * x
            + (-18.0 + 12.0 * b + 6.0 * c) * x * x
            + (6.0 - 2.0 * b))
            / 6.0
    } else if x <= 2.0 {
        ((-b - 6.0 * c) * x * x * x
            + (6.0 * b + 30.0 * c) * x * x
            + (-12.0 * b - 48.0 * c) * x
            + (8.0 * b + 24.0 * c))
            / 6.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(kind: FilterKind, r: f32) -> (f64, f64, f32) {
        let f = Filter::new(&FilterDesc {
            kind,
            radius: [r, r],
        })
        .unwrap();
        let n = 4096;
        let (mut m1, mut m2, mut maxr) = (0.0, 0.0, 0.0f32);
        let mut wsum = 0.0;
        for i in 0..n {
            let u = Vec2::new((i as f32 + 0.5) / n as f32, 0.5);
            let s = f.sample(u);
            m1 += (s.offset.x * s.weight) as f64;
            m2 += (s.offset.x * s.offset.x * s.weight) as f64;
            wsum += s.weight as f64;
            maxr = maxr.max(s.offset.x.abs());
        }
        (m1 / wsum, m2 / wsum, maxr)
    }

    #[test]
    fn filters_are_centred_and_stay_within_their_radius() {
        for (kind, r, var) in [
            (FilterKind::Box, 0.5, 0.25 / 3.0),
            (FilterKind::Triangle, 1.0, 1.0 / 6.0),
            (FilterKind::Gaussian { sigma: 0.5 }, 1.5, 0.22),
        ] {
            let (mean, second, maxr) = stats(kind, r);
            assert!(mean.abs() < 1e-3, "{kind:?} mean {mean}");
            assert!(maxr <= r, "{kind:?} {maxr} > {r}");
            assert!(
                (second - var).abs() < 0.02,
                "{kind:?} second moment {second} vs {var}"
            );
        }
    }

    #[test]
    fn mitchell_has_negative_lobes_with_negative_weights() {
        let f = Filter::new(&FilterDesc {
            kind: FilterKind::Mitchell {
                b: 1.0 / 3.0,
                c: 1.0 / 3.0,
            },
            radius: [2.0, 2.0],
        })
        .unwrap();
        let negative = (0..1000)
            .map(|i| f.sample(Vec2::new((i as f32 + 0.5) / 1000.0, 0.5)))
            .filter(|s| s.weight < 0.0)
            .inspect(|s| assert!(s.offset.x.abs() > 1.0))
            .count();
        assert!(negative > 0);
    }

    #[test]
    fn a_radius_past_the_bound_or_not_finite_is_refused_before_any_table_is_made() {
        let gaussian = |r: f32| FilterDesc {
            kind: FilterKind::Gaussian { sigma: 0.5 },
            radius: [r, 1.5],
        };
        for r in [
            1e8,
            1e30,
            f32::INFINITY,
            f32::NAN,
            0.0,
            -1.0,
            MAX_FILTER_RADIUS * 1.01,
        ] {
            let e = Filter::new(&gaussian(r)).unwrap_err();
            assert!(
                e.starts_with(&format!("xradius {r}: must be positive")),
                "{e}"
            );
        }
        assert!(Filter::new(&gaussian(MAX_FILTER_RADIUS)).is_ok());
        // f and its CDF: 4096 bins for x, 192 for y.
        assert_eq!(
            Filter::table_bytes(&gaussian(MAX_FILTER_RADIUS)),
            (2 * 4096 + 1 + 2 * 192 + 1) * 4
        );
        let bad_sigma = FilterDesc {
            kind: FilterKind::Gaussian { sigma: 0.0 },
            radius: [1.5, 1.5],
        };
        assert!(check(&bad_sigma).unwrap_err().starts_with("sigma 0"));
        let bad_mitchell = FilterDesc {
            kind: FilterKind::Mitchell {
                b: f32::NAN,
                c: 0.3,
            },
            radius: [2.0, 2.0],
        };
        assert!(check(&bad_mitchell).is_err());
        let boxed = FilterDesc {
            kind: FilterKind::Box,
            radius: [0.5, 0.5],
        };
        assert_eq!(Filter::table_bytes(&boxed), 0);
    }
}
