//! Photon mapping: photons shot from the lights, stored in a map, read by camera rays.
//!
//! Owns the three photon integrators and what they share. `Integrator "sppm"` renders as
//! *probabilistic* progressive photon mapping (Knaus & Zwicker 2011): sample index `k`
//! of every pixel is pass `k`, which shoots its own photons and reads them with a radius
//! that shrinks from pass to pass, `r²ₖ₊₁ = r²ₖ · (k + α) / (k + 1)` (α = 2/3, pbrt-v4's
//! SPPM default). Each pass is an independent estimate of the image, and the image is
//! their mean, which converges (bias and variance both vanish). Unlike pbrt-v4's
//! per-pixel SPPM, no per-pixel state carries from pass to pass: a pass is one sample
//! index of a pixel bucket, and the film's exact merge is all the accumulation needed.
//! `Integrator "photonmap"` (a rayfarm name) is Jensen's: one photon pass (pass 0) read
//! by every sample, a caustic map for light that reached a diffuse surface through
//! specular surfaces only, a global map read by one final-gather ray per sample.
//! `Integrator "causticpath"` (a rayfarm name) path traces all light but caustics: its
//! passes are the progressive ones, but each shoots only caustic photons (a photon walk
//! ends at its first non-specular scattering) and the path tracer reads them at every
//! non-specular vertex, leaving out the emission it meets after specular bounces from
//! there (that light is what the photons carry): [`crate::integrator::li_caustics`].
//!
//! A photon is a pure function of (photon index, pass, seed) ([`shoot`]); photons of a
//! pass are kept in photon-index order, so a pass's photons, hence its maps and the
//! image, are the same however the index range was cut and whoever shot each piece.
//! Photons are compact from the moment they are shot ([`record`], 21 bytes), so a map
//! sent over the wire is the map a local render builds.
//!
//! Scenes without a photon integrator shoot nothing. This module must not know about
//! sockets or workers: the farm moves [`record::encode_photons`] bytes as an asset.
//!
//! # Layout
//! - [`aim`]: emission directions towards the shapes a caustic can begin on.
//! - [`record`]: the 21-byte photon and the map asset's bytes.
//! - [`shoot`]: emission and the photon random walk; photon buckets.
//! - [`infinite`]: photons from lights at infinity, and the light each photon leaves.
//! - [`map`]: the hash grid and density estimate.
//! - [`gather`]: the camera side of `sppm` and `photonmap` (`causticpath`'s is the path
//!   tracer's, which borrows its density estimate).

pub mod aim;
pub mod gather;
pub mod infinite;
pub mod map;
pub mod record;
pub mod shoot;

use std::collections::BTreeMap;
use std::ops::Range;

pub use map::PhotonMap;
pub use record::Photon;
pub use shoot::{ShootStats, shoot, shoot_pass};

use crate::description::{CausticDesc, IntegratorKind, PhotonDesc, SceneDescription};
use crate::film::{Bucket, SampleRange};
use crate::scene::Scene;

/// pbrt-v4's SPPM defaults (`radius` 1, one photon per pixel per pass).
pub const DEFAULT_PHOTON_DESC: PhotonDesc = PhotonDesc {
    radius: 1.0,
    photons_per_pass: None,
};

/// The radius-reduction parameter α of progressive photon mapping (pbrt-v4's γ = 2/3).
pub const ALPHA: f64 = 2.0 / 3.0;

/// Which photon integrator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// `"sppm"`: a pass per sample index, shrinking radius.
    Progressive,
    /// `"photonmap"`: one pass, caustic + global maps, final gather.
    FinalGather,
    /// `"causticpath"`: passes as `Progressive`, a caustic map only, read by the path tracer.
    CausticPath,
}

/// A scene's photon settings, resolved when it is built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhotonSetup {
    /// Which integrator.
    pub method: Method,
    /// Radius of pass 0.
    pub radius: f32,
    /// Photon paths shot per pass (at least 1).
    pub photons_per_pass: u32,
}

impl PhotonSetup {
    /// The setup for `kind` on a film of `pixels` pixels in a scene whose bounding box has
    /// diagonal `diagonal` (for `"causticpath"`'s automatic radius), or `None` for path
    /// tracing.
    pub fn new(kind: &IntegratorKind, pixels: u64, diagonal: f32) -> Option<Self> {
        let (method, d, pixels) = match *kind {
            IntegratorKind::Path | IntegratorKind::VolPath => return None,
            IntegratorKind::Sppm(d) => (Method::Progressive, d, pixels),
            IntegratorKind::PhotonMap(d) => (Method::FinalGather, d, pixels),
            IntegratorKind::CausticPath(c) => {
                let auto = diagonal * CausticDesc::AUTO_RADIUS;
                let radius = c.radius.unwrap_or(if auto.is_finite() && auto > 0.0 {
                    auto
                } else {
                    1.0
                });
                let d = PhotonDesc {
                    radius,
                    photons_per_pass: c.photons_per_pass,
                };
                (
                    Method::CausticPath,
                    d,
                    pixels / CausticDesc::PIXELS_PER_PHOTON,
                )
            }
        };
        Some(Self {
            method,
            radius: d.radius,
            photons_per_pass: d
                .photons_per_pass
                .unwrap_or(pixels.clamp(1, u32::MAX as u64) as u32),
        })
    }

    /// The setup of the scene `desc` (bounding-box diagonal `diagonal`, which only an
    /// automatic radius reads), or `None` for path tracing. A `"causticpath"` scene in
    /// which no shape can begin a caustic (no smooth glass or metal, no interface) is path
    /// traced: its caustic map would be empty, and the image is the same without passes.
    pub fn of_scene(desc: &SceneDescription, diagonal: f32) -> Option<Self> {
        let pixels = desc.film.width as u64 * desc.film.height as u64;
        let setup = Self::new(&desc.integrator.kind, pixels, diagonal)?;
        let caustics_possible = || {
            // Each material once (scenes have many shapes and few materials).
            let specular: Vec<bool> =
                crate::material::Material::build_all(&desc.materials, &mut Vec::new())
                    .unwrap_or_default()
                    .iter()
                    .map(crate::material::Material::can_scatter_specularly)
                    .collect();
            desc.shapes
                .iter()
                .any(|s| specular.get(s.material as usize) == Some(&true))
        };
        (setup.method != Method::CausticPath || caustics_possible()).then_some(setup)
    }

    /// Whether a pass is one sample index with its own radius (not Jensen's single pass).
    pub fn progressive(&self) -> bool {
        self.method != Method::FinalGather
    }

    /// The photon pass that sample `index` of every pixel reads.
    pub fn pass_of_sample(&self, index: u32) -> u32 {
        if self.progressive() { index } else { 0 }
    }

    /// The sample indices (of a job of `spp`) that read pass `pass`.
    pub fn samples_of_pass(&self, pass: u32, spp: u32) -> SampleRange {
        if self.progressive() {
            SampleRange {
                start: pass.min(spp),
                end: (pass + 1).min(spp),
            }
        } else {
            SampleRange::all(if pass == 0 { spp } else { 0 })
        }
    }

    /// Number of photon passes of a job of `spp` samples per pixel.
    pub fn passes(&self, spp: u32) -> u32 {
        if self.progressive() { spp } else { spp.min(1) }
    }

    /// The passes that the samples `samples` read, in order.
    pub fn passes_of(&self, samples: SampleRange) -> Range<u32> {
        if samples.is_empty() {
            return 0..0;
        }
        if self.progressive() {
            samples.start..samples.end
        } else {
            0..1
        }
    }

    /// `buckets` (of a job of `spp`) cut by the photon pass their samples read: for each
    /// pass, in order, each bucket's pixels × those of its samples that read it. What a
    /// pass of an adaptive job renders, photon pass by photon pass.
    pub fn buckets_by_pass(&self, buckets: &[Bucket], spp: u32) -> BTreeMap<u32, Vec<Bucket>> {
        let mut by_pass: BTreeMap<u32, Vec<Bucket>> = BTreeMap::new();
        for b in buckets {
            for pass in self.passes_of(b.samples) {
                let samples = b.samples.intersect(self.samples_of_pass(pass, spp));
                if !samples.is_empty() {
                    by_pass.entry(pass).or_default().push(Bucket {
                        rect: b.rect,
                        samples,
                    });
                }
            }
        }
        by_pass
    }

    /// The search radius of pass `pass`: `radius` at pass 0, then Knaus & Zwicker's
    /// schedule for progressive passes; fixed for the final gather.
    pub fn radius(&self, pass: u32) -> f32 {
        if !self.progressive() {
            return self.radius;
        }
        let mut r2 = (self.radius as f64).powi(2);
        for k in 1..=pass as u64 {
            r2 *= (k as f64 + ALPHA) / (k as f64 + 1.0);
        }
        r2.sqrt() as f32
    }
}

/// The maps one pass's samples read.
#[derive(Clone, Debug)]
pub struct PassMaps {
    /// The pass.
    pub pass: u32,
    /// Progressive: every photon but direct ones. Final gather: every photon. Caustic
    /// paths: empty.
    pub global: PhotonMap,
    /// Final gather and caustic paths: photons that met only specular surfaces since the
    /// light (and at least one).
    pub caustic: Option<PhotonMap>,
}

impl PassMaps {
    /// The maps of `pass` from its photons (in photon-index order).
    pub fn build(setup: &PhotonSetup, pass: u32, photons: &[Photon]) -> Self {
        let (r, n) = (setup.radius(pass), setup.photons_per_pass as u64);
        match setup.method {
            Method::Progressive => Self {
                pass,
                global: PhotonMap::build(photons.iter().filter(|p| !p.is_direct()), r, n),
                caustic: None,
            },
            Method::FinalGather => Self {
                pass,
                global: PhotonMap::build(photons, r, n),
                caustic: Some(PhotonMap::build(
                    photons.iter().filter(|p| p.is_caustic()),
                    r,
                    n,
                )),
            },
            Method::CausticPath => Self {
                pass,
                global: PhotonMap::build(&[], r, n),
                caustic: Some(PhotonMap::build(
                    photons.iter().filter(|p| p.is_caustic()),
                    r,
                    n,
                )),
            },
        }
    }

    /// Shoots `pass` of `scene` on `threads` threads and builds its maps.
    /// Panics if the scene has no photon integrator.
    pub fn shoot(scene: &Scene, pass: u32, threads: usize) -> (Self, ShootStats) {
        let setup = scene.photon_setup().expect("a photon scene");
        let (photons, stats) = shoot_pass(scene, pass, setup.photons_per_pass, threads);
        (Self::build(&setup, pass, &photons), stats)
    }

    /// Photons stored over all maps.
    pub fn len(&self) -> usize {
        self.global.len() + self.caustic.as_ref().map_or(0, |m| m.len())
    }

    /// Whether no map holds a photon.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sppm(radius: f32) -> PhotonSetup {
        PhotonSetup::new(
            &IntegratorKind::Sppm(PhotonDesc {
                radius,
                photons_per_pass: None,
            }),
            64,
            1.0,
        )
        .unwrap()
    }

    #[test]
    fn buckets_cut_by_pass_cover_their_samples_once_each_in_pass_order() {
        let rect = |x0| crate::film::Rect {
            x0,
            y0: 0,
            x1: x0 + 16,
            y1: 16,
        };
        let b = |x0, start, end| Bucket {
            rect: rect(x0),
            samples: SampleRange { start, end },
        };
        let pass = [b(0, 16, 18), b(16, 17, 19), b(32, 3, 3)];
        let by_pass = sppm(1.0).buckets_by_pass(&pass, 64);
        let one = |x0, s| b(x0, s, s + 1);
        assert_eq!(
            by_pass.into_iter().collect::<Vec<_>>(),
            vec![
                (16, vec![one(0, 16)]),
                (17, vec![one(0, 17), one(16, 17)]),
                (18, vec![one(16, 18)]),
            ]
        );
        // Jensen's final gather reads one map: its samples stay whole.
        let jensen = PhotonSetup::new(&IntegratorKind::PhotonMap(DEFAULT_PHOTON_DESC), 64, 1.0);
        let by_pass = jensen.unwrap().buckets_by_pass(&pass, 64);
        assert_eq!(
            by_pass.into_iter().collect::<Vec<_>>(),
            vec![(0, pass[..2].to_vec())]
        );
    }

    #[test]
    fn the_progressive_radius_shrinks_as_knaus_and_zwicker_prescribe() {
        let s = sppm(2.0);
        assert_eq!(s.photons_per_pass, 64);
        assert_eq!(s.radius(0), 2.0);
        let r1 = (4.0f64 * (1.0 + ALPHA) / 2.0).sqrt() as f32;
        assert!((s.radius(1) - r1).abs() < 1e-6);
        let r2 = (r1 as f64 * r1 as f64 * (2.0 + ALPHA) / 3.0).sqrt() as f32;
        assert!((s.radius(2) - r2).abs() < 1e-6);
        // r² ∝ k^(α−1) asymptotically: the area at pass 1000 over pass 100 is ≈ 10^(−1/3).
        let ratio = (s.radius(1000) / s.radius(100)).powi(2);
        assert!((ratio - 10f32.powf(-1.0 / 3.0)).abs() < 0.01, "{ratio}");
        assert!(PhotonSetup::new(&IntegratorKind::Path, 64, 1.0).is_none());
    }

    #[test]
    fn causticpath_passes_are_progressive_and_its_automatic_radius_follows_the_scene() {
        let kind = |radius| {
            IntegratorKind::CausticPath(CausticDesc {
                radius,
                photons_per_pass: None,
            })
        };
        let auto = PhotonSetup::new(&kind(None), 64, 800.0).unwrap();
        assert_eq!(auto.method, Method::CausticPath);
        assert_eq!(auto.radius, 800.0 * CausticDesc::AUTO_RADIUS);
        assert_eq!(
            auto.photons_per_pass,
            64 / CausticDesc::PIXELS_PER_PHOTON as u32
        );
        let given = PhotonSetup::new(&kind(Some(3.0)), 64, 800.0).unwrap();
        assert_eq!(given.radius, 3.0);
        // The master plans passes without the scene's bounds: the radius is then a stand-in.
        assert_eq!(
            PhotonSetup::new(&kind(None), 64, f32::NAN).unwrap().radius,
            1.0
        );
        let sppm = PhotonSetup {
            method: Method::Progressive,
            ..given
        };
        for pass in [0, 1, 7, 100] {
            assert_eq!(given.radius(pass), sppm.radius(pass));
            assert_eq!(
                given.samples_of_pass(pass, 64),
                sppm.samples_of_pass(pass, 64)
            );
        }
        assert_eq!(given.passes(32), 32);
    }

    #[test]
    fn passes_and_samples_correspond_for_both_methods() {
        let s = sppm(1.0);
        assert_eq!(s.passes(32), 32);
        assert_eq!(s.pass_of_sample(5), 5);
        assert_eq!(s.samples_of_pass(5, 32), SampleRange { start: 5, end: 6 });
        assert_eq!(s.passes_of(SampleRange { start: 3, end: 7 }), 3..7);
        let j = PhotonSetup {
            method: Method::FinalGather,
            ..s
        };
        assert_eq!(j.passes(32), 1);
        assert_eq!(j.pass_of_sample(5), 0);
        assert_eq!(j.samples_of_pass(0, 32), SampleRange::all(32));
        assert_eq!(j.passes_of(SampleRange { start: 3, end: 7 }), 0..1);
        assert_eq!(j.radius(9), 1.0);
    }
}
