//! Participating media: the built form of the description's media (homogeneous, and the
//! heterogeneous kinds of [`media`]: `uniformgrid`, `rgbgrid`, `cloud`, `nanovdb`, with
//! majorant grids walked by a DDA ([`grid`]) and NanoVDB files read by [`nanovdb`]), the
//! interfaces that shapes carry, the phase function ([`phase`]), distance sampling
//! against majorants and transmittance ([`tracking`]) and `Integrator "volpath"`
//! ([`volpath`]).
//!
//! Owns what a medium is at render time and which medium a ray is in after it leaves a
//! surface (pbrt-v4's rule: a shape with an interface decides by the side the ray leaves
//! to, one without leaves the ray in the medium it was in). A scene whose integrator
//! ignores media, or that has none a ray can be in, builds no [`SceneMedia`]: its paths
//! are the path tracer's ([`crate::integrator`]), unchanged. It must not parse.

use glam::{DMat4, Vec3A};

use crate::description::{
    IntegratorKind, LightSpectrum, MediumDesc, MediumInterfaceDesc, Rgb, SceneDescription,
};
use crate::light::Emission;
use crate::spectrum::Channels;

mod build;
pub mod grid;
pub mod media;
pub mod nanovdb;
pub mod phase;
pub mod tracking;
pub mod volpath;

pub use build::check_kind;
pub use media::{Base, Majorants, Props};

/// Replaces every majorant grid of `scene`'s media by one cell of its largest value (see
/// [`SceneMedia::use_single_majorants`]).
pub fn single_majorants(scene: &mut crate::Scene) {
    if let Some(m) = &mut scene.media {
        m.use_single_majorants();
    }
}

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

/// One medium at render time: its coefficients (what multiplies a density) and how its
/// density varies.
#[derive(Debug)]
pub struct Medium {
    /// Absorption per unit length (unused by `rgbgrid`, whose grids carry it).
    pub sigma_a: Coefficient,
    /// Scattering per unit length (likewise).
    pub sigma_s: Coefficient,
    /// Henyey–Greenstein asymmetry.
    pub g: f32,
    /// The constant `Le` (normalised and scaled), `None` where it is zero.
    pub le: Option<Emission>,
    /// How its density varies.
    pub kind: media::Kind,
    /// Whether it emits anywhere.
    pub emits: bool,
}

impl Medium {
    /// Its constant parameters in the lanes `ch`.
    #[inline]
    pub fn base(&self, ch: &Channels) -> Base {
        Base {
            sigma_a: self.sigma_a.at(ch),
            sigma_s: self.sigma_s.at(ch),
            le: self.le.map_or(Rgb::ZERO, |e| e.at(ch)),
        }
    }

    /// Its coefficients and emission at render-space `p`.
    #[inline]
    pub fn point(&self, p: Vec3A, base: &Base, ch: &Channels) -> Props {
        self.kind.point(p, base, ch)
    }

    /// The majorant segments of the ray `o + t·d` (unit `d`), `t` in [0, `length`).
    #[inline]
    pub fn majorants(&self, o: Vec3A, d: Vec3A, length: f32, base: &Base) -> Majorants<'_> {
        self.kind.majorants(o, d, length, base)
    }
}

/// A scene's media, as `"volpath"` reads them.
#[derive(Debug)]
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
    /// A medium that cannot be built (its NanoVDB asset missing or bad) is an error:
    /// its index and why.
    pub fn build(
        desc: &SceneDescription,
        assets: &crate::AssetStore,
        render_from_world: DMat4,
        mut emission: impl FnMut(Rgb, Option<LightSpectrum>) -> Emission,
        warnings: &mut Vec<String>,
    ) -> Result<Option<SceneMedia>, (usize, String)> {
        if desc.media.is_empty() {
            return Ok(None);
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
            return Ok(None);
        }
        let interfaces: Vec<_> = desc.shapes.iter().map(|s| s.medium_interface).collect();
        if desc.camera_medium.is_none() && interfaces.iter().all(Option::is_none) {
            return Ok(None);
        }
        let media = desc
            .media
            .iter()
            .enumerate()
            .map(|(i, m)| {
                build_medium(m, assets, render_from_world, &mut emission).map_err(|e| (i, e))
            })
            .collect::<Result<_, _>>()?;
        Ok(Some(SceneMedia {
            media,
            interfaces,
            camera: desc.camera_medium,
        }))
    }

    /// Replaces every majorant grid by one cell of its largest value: the same image
    /// (only more null collisions), which tests check.
    pub fn use_single_majorants(&mut self) {
        for m in &mut self.media {
            build::single_majorant(&mut m.kind);
        }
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
    assets: &crate::AssetStore,
    render_from_world: DMat4,
    emission: &mut impl FnMut(Rgb, Option<LightSpectrum>) -> Emission,
) -> Result<Medium, String> {
    let medium_from_render = (render_from_world * m.world_from_medium.as_dmat4())
        .inverse()
        .as_mat4();
    let le = m.emits().then(|| emission(m.le, m.le_spectrum));
    let kind = build::kind(m, assets, medium_from_render)?;
    let emits = kind.emits(le.is_some());
    Ok(Medium {
        sigma_a: Coefficient {
            rgb: m.sigma_a.rgb,
            spectrum: m.sigma_a.spectrum,
        },
        sigma_s: Coefficient {
            rgb: m.sigma_s.rgb,
            spectrum: m.sigma_s.spectrum,
        },
        g: m.g,
        le,
        kind,
        emits,
    })
}

#[cfg(test)]
mod tests;
