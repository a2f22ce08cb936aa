//! Participating media: the built form of the description's media, the interfaces that
//! shapes carry, the phase function ([`phase`]), distance sampling against a majorant
//! and transmittance ([`tracking`]) and `Integrator "volpath"` ([`volpath`]).
//!
//! Owns what a medium is at render time and which medium a ray is in after it leaves a
//! surface (pbrt-v4's rule: a shape with an interface decides by the side the ray leaves
//! to, one without leaves the ray in the medium it was in). A scene whose integrator
//! ignores media, or that has none a ray can be in, builds no [`SceneMedia`]: its paths
//! are the path tracer's ([`crate::integrator`]), unchanged. It must not parse.

use glam::Vec3A;

use crate::description::{
    IntegratorKind, LightSpectrum, MediumDesc, MediumInterfaceDesc, MediumKind, Rgb,
    SceneDescription,
};
use crate::light::Emission;
use crate::spectrum::Channels;

pub mod phase;
pub mod tracking;
pub mod volpath;

/// A coefficient in the lanes of a path: its RGB, or the file's spectrum times a scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coefficient {
    /// RGB transport's value (spectral transport upsamples it when there is no spectrum).
    pub rgb: Rgb,
    /// Index into the scene's spectra and its scale, when the file gave a spectrum.
    pub spectrum: Option<LightSpectrum>,
}

impl Coefficient {
    /// In the lanes `ch`: RGB as given; spectra sampled, RGB as an unbounded spectrum.
    #[inline]
    pub fn at(&self, ch: &Channels) -> Rgb {
        match (ch, self.spectrum) {
            (Channels::Rgb, _) => self.rgb,
            (_, Some(s)) => ch.spectrum(s.spectrum, self.rgb) * s.scale,
            (_, None) => ch.unbounded(self.rgb),
        }
    }
}

/// One medium at render time (homogeneous: the same everywhere).
#[derive(Clone, Debug)]
pub struct Medium {
    /// Absorption per unit length.
    pub sigma_a: Coefficient,
    /// Scattering per unit length.
    pub sigma_s: Coefficient,
    /// Henyey–Greenstein asymmetry.
    pub g: f32,
    /// Emitted radiance, `None` where it is zero.
    pub le: Option<Emission>,
}

/// The coefficients of a medium in the lanes of one path, with its majorant.
#[derive(Clone, Copy, Debug)]
pub struct Coefficients {
    /// Absorption.
    pub sigma_a: Rgb,
    /// Scattering.
    pub sigma_s: Rgb,
    /// The majorant: an upper bound of the extinction (for a homogeneous medium, equal).
    pub sigma_maj: Rgb,
}

impl Medium {
    /// Its coefficients in the lanes `ch`.
    #[inline]
    pub fn coefficients(&self, ch: &Channels) -> Coefficients {
        let sigma_a = self.sigma_a.at(ch);
        let sigma_s = self.sigma_s.at(ch);
        Coefficients {
            sigma_a,
            sigma_s,
            sigma_maj: sigma_a + sigma_s,
        }
    }
}

/// A scene's media, as `"volpath"` reads them.
#[derive(Clone, Debug)]
pub struct SceneMedia {
    /// The description's media, in order.
    pub media: Vec<Medium>,
    /// Each shape's interface (`None`: the shape does not change the medium).
    pub interfaces: Vec<Option<MediumInterfaceDesc>>,
    /// The medium camera rays start in.
    pub camera: Option<u32>,
}

impl SceneMedia {
    /// The media of `desc` when its integrator renders them and a ray can be in one;
    /// `emission` turns a medium's `Le` into the scene's [`Emission`] (its spectrum
    /// added to the scene's table for spectral transport). Warns, once, where the
    /// integrator ignores media that the scene has (as pbrt-v4 warns and ignores them).
    pub fn build(
        desc: &SceneDescription,
        mut emission: impl FnMut(Rgb, Option<LightSpectrum>) -> Emission,
        warnings: &mut Vec<String>,
    ) -> Option<SceneMedia> {
        if desc.media.is_empty() {
            return None;
        }
        if desc.integrator.kind != IntegratorKind::VolPath {
            let name = desc
                .integrator
                .requested
                .as_deref()
                .unwrap_or(match desc.integrator.kind {
                    IntegratorKind::Path => "path",
                    IntegratorKind::Sppm(_) => "sppm",
                    IntegratorKind::PhotonMap(_) => "photonmap",
                    IntegratorKind::CausticPath(_) => "causticpath",
                    IntegratorKind::VolPath => "volpath",
                });
            warnings.push(format!(
                "the scene has participating media but integrator \"{name}\" ignores them \
                 (as pbrt-v4's does): use \"volpath\" to render them"
            ));
            return None;
        }
        let interfaces: Vec<_> = desc.shapes.iter().map(|s| s.medium_interface).collect();
        if desc.camera_medium.is_none() && interfaces.iter().all(Option::is_none) {
            return None;
        }
        let media = desc
            .media
            .iter()
            .map(|m| build_medium(m, &mut emission))
            .collect();
        Some(SceneMedia {
            media,
            interfaces,
            camera: desc.camera_medium,
        })
    }

    /// The medium a ray is in after leaving shape `shape`'s surface (geometric normal
    /// `n`) in direction `w`, having been in `current`.
    #[inline]
    pub fn after(&self, shape: u32, current: Option<u32>, n: Vec3A, w: Vec3A) -> Option<u32> {
        match self.interfaces[shape as usize] {
            Some(i) if w.dot(n) > 0.0 => i.outside,
            Some(i) => i.inside,
            None => current,
        }
    }
}

fn build_medium(
    m: &MediumDesc,
    emission: &mut impl FnMut(Rgb, Option<LightSpectrum>) -> Emission,
) -> Medium {
    match m.kind {
        MediumKind::Homogeneous => Medium {
            sigma_a: Coefficient {
                rgb: m.sigma_a.rgb,
                spectrum: m.sigma_a.spectrum,
            },
            sigma_s: Coefficient {
                rgb: m.sigma_s.rgb,
                spectrum: m.sigma_s.spectrum,
            },
            g: m.g,
            le: m.emits().then(|| emission(m.le, m.le_spectrum)),
        },
    }
}
