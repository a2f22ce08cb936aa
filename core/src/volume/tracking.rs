//! Distance sampling in a medium against its majorant (delta tracking, pbrt-v4's
//! `SampleT_maj`) and the estimators built on it: the events of a path and the ratio
//! tracking of a shadow ray, with pbrt-v4's spectral MIS ratios in the three lanes.
//!
//! Owns the walk along one ray segment in one medium and the small hash-seeded RNG it
//! draws from after its first distance. Sampling decides in the path's hero lane;
//! the others are carried by the ratios. It must not intersect the scene.

use crate::description::Rgb;
use crate::sampler::mix64;

/// A small counter-based generator: what delta tracking draws after its first distance,
/// seeded from sampler values or from the ray, so a path stays a pure function of its
/// pixel sample (pbrt-v4 seeds its `RNG` the same way).
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
}

impl Rng {
    /// A generator seeded by two values.
    pub fn new(a: u64, b: u64) -> Self {
        Self {
            state: mix64(a ^ mix64(b.wrapping_add(0x9E37_79B9_7F4A_7C15))),
        }
    }

    /// Seeded from two floats' bits (sampler draws, ray coordinates).
    pub fn from_floats(a: &[f32], b: &[f32]) -> Self {
        let fold = |v: &[f32]| {
            v.iter().fold(0xCBF2_9CE4_8422_2325u64, |h, x| {
                mix64(h ^ x.to_bits() as u64)
            })
        };
        Self::new(fold(a), fold(b))
    }

    /// Uniform in [0, 1).
    #[inline]
    pub fn uniform(&mut self) -> f32 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        (mix64(self.state) >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
}

/// The value of lane `i`.
#[inline]
pub fn lane(v: Rgb, i: usize) -> f32 {
    v[i]
}

/// The mean of the three lanes (pbrt-v4's `Average`, the one-sample MIS over lanes).
#[inline]
pub fn average(v: Rgb) -> f32 {
    (v.x + v.y + v.z) / 3.0
}

/// `exp(−σ d)` per lane, with an infinite distance through no extinction giving 1.
#[inline]
pub fn beer(sigma: Rgb, d: f32) -> Rgb {
    let d = if d.is_finite() { d } else { f32::MAX };
    Rgb::new(
        (-(sigma.x * d).min(f32::MAX)).exp(),
        (-(sigma.y * d).min(f32::MAX)).exp(),
        (-(sigma.z * d).min(f32::MAX)).exp(),
    )
    .map(|x| if x.is_nan() { 1.0 } else { x })
}

/// A piece of a ray in a medium with one majorant: distances `t0`–`t1` along the ray's
/// unit direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Where it starts.
    pub t0: f32,
    /// Where it ends (may be infinite).
    pub t1: f32,
    /// The majorant over it, per lane.
    pub sigma_maj: Rgb,
}

/// Walks a ray's majorant `segments` in order, sampling tentative collisions in lane
/// `hero` (the first distance from `u`, the next from `rng`; pbrt-v4's `SampleT_maj`).
/// At each one `event(t, sigma_maj, T_maj, rng)` is called, `T_maj` the majorant
/// transmittance since the previous collision (across segments); it returns whether to
/// go on. Returns the majorant transmittance from the last collision to the end, or 1
/// when `event` stopped the walk.
pub fn sample_majorant(
    segments: impl Iterator<Item = Segment>,
    hero: usize,
    mut u: f32,
    rng: &mut Rng,
    mut event: impl FnMut(f32, Rgb, Rgb, &mut Rng) -> bool,
) -> Rgb {
    // The majorant's optical depth since the last collision, summed over segments and
    // turned into a transmittance once (one exponential per collision and per walk, not
    // per majorant cell).
    let mut tau = Rgb::ZERO;
    for seg in segments {
        let s = lane(seg.sigma_maj, hero);
        if s <= 0.0 {
            tau += depth(seg.sigma_maj, seg.t1 - seg.t0);
            continue;
        }
        let mut t0 = seg.t0;
        loop {
            let t = t0 - (1.0 - u).ln() / s;
            u = rng.uniform();
            if t < seg.t1 {
                let t_maj = transmittance(tau + depth(seg.sigma_maj, t - t0));
                if !event(t, seg.sigma_maj, t_maj, rng) {
                    return Rgb::ONE;
                }
                tau = Rgb::ZERO;
                t0 = t;
            } else {
                tau += depth(seg.sigma_maj, seg.t1 - t0);
                break;
            }
        }
    }
    transmittance(tau)
}

/// `σ d` per lane, an infinite distance counted as the largest float, a zero majorant
/// over it as zero depth.
#[inline]
fn depth(sigma: Rgb, d: f32) -> Rgb {
    let d = if d.is_finite() { d } else { f32::MAX };
    (sigma * d).map(|x| if x.is_nan() { 0.0 } else { x })
}

/// `exp(−τ)` per lane.
#[inline]
fn transmittance(tau: Rgb) -> Rgb {
    Rgb::new((-tau.x).exp(), (-tau.y).exp(), (-tau.z).exp())
}

/// A shadow ray's estimate along segments through media: the transmittance and the
/// ratios of the light and unidirectional paths' pdfs (pbrt-v4's `T_ray`, `r_l`, `r_u`).
#[derive(Clone, Copy, Debug)]
pub struct Transmittance {
    /// The (ratio-tracked) transmittance, divided by the hero lane's sampling pdf.
    pub t_ray: Rgb,
    /// The light path's pdf ratios.
    pub r_l: Rgb,
    /// The unidirectional path's pdf ratios.
    pub r_u: Rgb,
}

impl Transmittance {
    /// Nothing attenuated yet.
    pub const ONE: Transmittance = Transmittance {
        t_ray: Rgb::ONE,
        r_l: Rgb::ONE,
        r_u: Rgb::ONE,
    };

    /// Ratio tracking along majorant `segments` of a medium whose coefficients at
    /// distance `t` are `point(t)` (absorption, scattering), drawing from `rng` only;
    /// Russian roulette where the estimate falls below 0.05. Returns false once the
    /// estimate is zero.
    pub fn track(
        &mut self,
        segments: impl Iterator<Item = Segment>,
        hero: usize,
        rng: &mut Rng,
        point: impl Fn(f32) -> (Rgb, Rgb),
    ) -> bool {
        let u = rng.uniform();
        let mut zero = false;
        let t_maj = sample_majorant(segments, hero, u, rng, |t, sigma_maj, t_maj, rng| {
            let (sigma_a, sigma_s) = point(t);
            let sigma_n = (sigma_maj - sigma_a - sigma_s).max(Rgb::ZERO);
            let pdf = lane(t_maj, hero) * lane(sigma_maj, hero);
            self.t_ray *= t_maj * sigma_n / pdf;
            self.r_l *= t_maj * sigma_maj / pdf;
            self.r_u *= t_maj * sigma_n / pdf;
            let tr = self.t_ray / average(self.r_l + self.r_u);
            if tr.max_element() < 0.05 {
                if rng.uniform() < 0.75 {
                    self.t_ray = Rgb::ZERO;
                } else {
                    self.t_ray /= 0.25;
                }
            }
            if self.t_ray == Rgb::ZERO {
                zero = true;
                return false;
            }
            true
        });
        if zero {
            return false;
        }
        let h = lane(t_maj, hero);
        if h <= 0.0 {
            self.t_ray = Rgb::ZERO;
            return false;
        }
        self.t_ray *= t_maj / h;
        self.r_l *= t_maj / h;
        self.r_u *= t_maj / h;
        self.t_ray != Rgb::ZERO
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beer_lambert_in_closed_form() {
        let t = beer(Rgb::new(0.5, 1.0, 0.0), 2.0);
        assert_eq!(t, Rgb::new((-1.0f32).exp(), (-2.0f32).exp(), 1.0));
        assert_eq!(beer(Rgb::ZERO, f32::INFINITY), Rgb::ONE);
        assert_eq!(beer(Rgb::ONE, f32::INFINITY), Rgb::ZERO);
    }

    #[test]
    fn ratio_tracking_is_unbiased_for_beer_lambert() {
        // A grey and a chromatic slab; the estimate, over the lanes' MIS, of each lane.
        for (sigma_a, sigma_s, d) in [
            (Rgb::splat(0.3), Rgb::splat(0.5), 1.5f32),
            (Rgb::new(0.1, 0.6, 1.2), Rgb::new(0.4, 0.2, 0.0), 1.0),
        ] {
            let sigma_t = sigma_a + sigma_s;
            // A majorant twice the extinction, in two segments: null collisions too.
            let segs = [
                Segment {
                    t0: 0.0,
                    t1: 0.4 * d,
                    sigma_maj: 2.0 * sigma_t,
                },
                Segment {
                    t0: 0.4 * d,
                    t1: d,
                    sigma_maj: sigma_t + 0.5,
                },
            ];
            let n = 200_000u64;
            let (mut sum, mut sum2) = (glam::DVec3::ZERO, glam::DVec3::ZERO);
            for i in 0..n {
                let mut rng = Rng::new(i, 7);
                let hero = (rng.uniform() * 3.0) as usize % 3;
                let mut tr = Transmittance::ONE;
                tr.track(segs.into_iter(), hero, &mut rng, |_| (sigma_a, sigma_s));
                // A shadow ray to a delta light: no unidirectional technique to weigh.
                let est = (tr.t_ray / average(tr.r_l)).as_dvec3();
                sum += est;
                sum2 += est * est;
            }
            let mean = sum / n as f64;
            let var = sum2 / n as f64 - mean * mean;
            let exact = beer(sigma_t, d).as_dvec3();
            for k in 0..3 {
                let se = (var[k] / n as f64).sqrt().max(1e-9);
                assert!(
                    (mean[k] - exact[k]).abs() < 4.0 * se + 1e-6,
                    "lane {k}: {} vs exp(-σd) {} (se {se})",
                    mean[k],
                    exact[k]
                );
            }
        }
    }
}
