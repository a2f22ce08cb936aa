//! Spectrum-valued parameters: `rgb`, `spectrum` (named, sampled, or a `.spd` file),
//! `blackbody`, `texture`, and a dielectric's `eta`.
//!
//! Each gives a [`Colour`]: the RGB that RGB transport uses ([`super::spectrum`] reduces a
//! spectrum to it) and, where the file gave a spectrum, the spectrum itself, which the
//! caller pushes to the description's table ([`Builder::add_spectrum`]) for spectral
//! transport. A light's spectrum is normalised as pbrt-v4 normalises it: over its
//! photometric integral ([`Builder::light_spectrum`]). It must not know which material or
//! light reads a parameter beyond the use it is told ([`SpectrumUse`]).

use glam::Vec3;

use super::ParseError;
use super::directives::Builder;
use super::params::{Param, ParamList, Values};
use super::spectrum::{self, Named, SpectrumUse};
use crate::description::{LightSpectrum, Rgb, RgbTexture};
use crate::spectrum::{
    BlackbodySpectrum, NamedSpectrumError, PiecewiseLinear, Spectrum, named_spectrum, photometric,
};

/// The d line (sodium, 587.6 nm), where RGB transport samples a dispersive index.
pub(crate) const D_LINE_NM: f32 = 587.6;

/// A spectrum-valued parameter's value.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Colour {
    /// What RGB transport uses.
    pub(crate) rgb: Rgb,
    /// The spectrum the file gave (`None` for an `rgb` or `float` value, which spectral
    /// transport upsamples from `rgb`).
    pub(crate) spectrum: Option<Spectrum>,
}

impl Colour {
    /// A value given as RGB.
    pub(crate) fn rgb(rgb: Rgb) -> Self {
        Self {
            rgb,
            spectrum: None,
        }
    }
}

impl Builder {
    /// A spectrum parameter that may also name a texture (reflectances, checker values).
    pub(crate) fn spectrum_texture(
        &mut self,
        params: &ParamList,
        name: &str,
        default: Rgb,
    ) -> Result<RgbTexture, ParseError> {
        let Some(p) = params.find(name) else {
            return Ok(RgbTexture::Constant(default));
        };
        if p.ty == "texture" {
            let tex = p.one_str()?;
            return match self.state.spectrum_textures.get(tex) {
                Some(i) => Ok(RgbTexture::Texture(*i)),
                None if self.state.float_textures.contains_key(tex) => Err(p.error(format!(
                    "\"{tex}\" is a float texture; a spectrum texture is needed"
                ))),
                None => Err(p.error(format!("texture \"{tex}\" is not defined"))),
            };
        }
        Ok(RgbTexture::Constant(
            self.spectrum_value(p, SpectrumUse::Albedo)?,
        ))
    }

    /// A spectrum parameter that must be constant, as RGB.
    pub(crate) fn spectrum_constant(
        &mut self,
        params: &ParamList,
        name: &str,
        default: Rgb,
        usage: SpectrumUse,
    ) -> Result<Rgb, ParseError> {
        Ok(self
            .colour_constant(params, name, Colour::rgb(default), usage)?
            .rgb)
    }

    /// A spectrum parameter that must be constant (conductor eta and k, light colours),
    /// with the spectrum the file gave.
    pub(crate) fn colour_constant(
        &mut self,
        params: &ParamList,
        name: &str,
        default: Colour,
        usage: SpectrumUse,
    ) -> Result<Colour, ParseError> {
        match params.find(name) {
            None => Ok(default),
            Some(p) if p.ty == "float" => Ok(Colour::rgb(Vec3::splat(p.one_num()? as f32))),
            Some(p) if p.ty == "texture" => {
                Err(p.error("a texture is not supported here (only constant values)"))
            }
            Some(p) => self.colour(p, usage),
        }
    }

    /// The RGB value of an `rgb`, `spectrum` or `blackbody` parameter.
    pub(crate) fn spectrum_value(
        &mut self,
        p: &Param,
        usage: SpectrumUse,
    ) -> Result<Rgb, ParseError> {
        Ok(self.colour(p, usage)?.rgb)
    }

    /// The value of an `rgb`, `spectrum` or `blackbody` parameter.
    pub(crate) fn colour(&mut self, p: &Param, usage: SpectrumUse) -> Result<Colour, ParseError> {
        match p.ty.as_str() {
            "rgb" | "color" => {
                let [r, g, b] = p.n_nums::<3>()?;
                let c = Vec3::new(r, g, b);
                if !c.is_finite() || c.min_element() < 0.0 {
                    return Err(p.error(format!(
                        "RGB components must be finite and non-negative, found {c}"
                    )));
                }
                Ok(Colour::rgb(c))
            }
            "blackbody" => {
                let t = p.one_num()? as f32;
                if !(t.is_finite() && t > 0.0) {
                    return Err(p.error(format!("the temperature must be positive, found {t}")));
                }
                Ok(Colour {
                    rgb: spectrum::blackbody(t, usage),
                    spectrum: Some(Spectrum::Blackbody(BlackbodySpectrum::new(t))),
                })
            }
            "spectrum" => match &p.values {
                Values::Strs(_) => self.named_colour(p, usage),
                Values::Nums(_) => {
                    let pairs = pairs(p)?;
                    Ok(self.sampled_colour(p, &pairs, usage))
                }
                Values::Bools(_) => Err(p.error("expected a spectrum")),
            },
            _ => Err(p.error("expected type rgb, spectrum or blackbody")),
        }
    }

    /// A named spectrum, or a `.spd` file of that name.
    fn named_colour(&mut self, p: &Param, usage: SpectrumUse) -> Result<Colour, ParseError> {
        let name = p.one_str()?;
        let rgb = match spectrum::named(name) {
            Some(Named::Rgb(c)) => c,
            Some(Named::Ior(n)) => Vec3::splat(n),
            None if spectrum::is_unsupported_named(name) => {
                return Err(p.error(format!("named spectrum \"{name}\" is not supported")));
            }
            None => return self.spectrum_file(p, name, usage),
        };
        let spectrum = match named_spectrum(name) {
            Ok(s) => Some(s),
            Err(e @ NamedSpectrumError::NoData(_)) => {
                self.warn(
                    &p.loc,
                    format!("{e}: spectral transport upsamples its RGB fit instead"),
                );
                None
            }
            Err(NamedSpectrumError::Unknown(_)) => None,
        };
        Ok(Colour { rgb, spectrum })
    }

    /// A sampled spectrum: exact for spectral transport, reduced for RGB.
    fn sampled_colour(&mut self, p: &Param, pairs: &[(f32, f32)], usage: SpectrumUse) -> Colour {
        self.warn(
            &p.loc,
            format!(
                "{}: sampled spectrum; RGB transport uses an approximate RGB of it",
                p.decl()
            ),
        );
        Colour {
            rgb: spectrum::sampled(pairs, usage),
            spectrum: Some(Spectrum::PiecewiseLinear(PiecewiseLinear::from_pairs(
                pairs,
            ))),
        }
    }

    /// A spectrum read from a file of wavelength–value pairs (pbrt's `.spd`).
    fn spectrum_file(
        &mut self,
        p: &Param,
        name: &str,
        usage: SpectrumUse,
    ) -> Result<Colour, ParseError> {
        let path = self
            .resolve(name)
            .map_err(|m| p.error(format!("spectrum {m}")))?;
        let text = std::fs::read_to_string(&path).map_err(|e| {
            p.error(format!(
                "\"{name}\" is neither a known named spectrum nor a readable file: {e}"
            ))
        })?;
        let mut nums = Vec::new();
        for line in text.lines() {
            let line = line.split('#').next().unwrap_or("");
            for w in line.split_whitespace() {
                let x: f32 = w
                    .parse()
                    .map_err(|_| p.error(format!("{}: '{w}' is not a number", path.display())))?;
                nums.push(x);
            }
        }
        if nums.len() < 2 || !nums.len().is_multiple_of(2) {
            return Err(p.error(format!(
                "{}: expected wavelength–value pairs",
                path.display()
            )));
        }
        let pairs: Vec<(f32, f32)> = nums.chunks_exact(2).map(|c| (c[0], c[1])).collect();
        if pairs.windows(2).any(|w| w[1].0 <= w[0].0) || !nums.iter().all(|x| x.is_finite()) {
            return Err(p.error(format!(
                "{}: wavelengths must increase and values be finite",
                path.display()
            )));
        }
        Ok(self.sampled_colour(p, &pairs, usage))
    }

    /// Adds `s` to the description's spectra (once: equal spectra share an index).
    pub(crate) fn add_spectrum(&mut self, s: Spectrum) -> u32 {
        if let Some(i) = self.spectra.iter().position(|t| *t == s) {
            return i as u32;
        }
        self.spectra.push(s);
        (self.spectra.len() - 1) as u32
    }

    /// A light's spectrum with pbrt-v4's normalisation: `scale` over the spectrum's
    /// photometric integral, so that its luminance is `scale`, as its RGB's is.
    pub(crate) fn light_spectrum(&mut self, colour: Colour, scale: f32) -> Option<LightSpectrum> {
        let s = colour.spectrum?;
        let y = photometric(|l| s.eval(l));
        (y > 0.0 && y.is_finite()).then(|| LightSpectrum {
            spectrum: self.add_spectrum(s),
            scale: scale / y,
        })
    }

    /// A dielectric's `eta` (or a coat's `interface.eta`): a float, a float texture that
    /// is constant, or a spectrum (named glass, or sampled). Default 1.5. With the value RGB
    /// transport uses (a spectrum's at the d line) comes the spectrum, when it varies.
    pub(crate) fn eta_named(
        &mut self,
        params: &ParamList,
        name: &str,
    ) -> Result<(f32, Option<Spectrum>), ParseError> {
        let Some(p) = params.find(name) else {
            return Ok((1.5, None));
        };
        let (eta, spectrum) = match p.ty.as_str() {
            "float" | "texture" => (self.float_param(params, name, 1.5)?, None),
            "spectrum" => match &p.values {
                Values::Strs(_) => {
                    let glass = p.one_str()?;
                    match (spectrum::named(glass), named_spectrum(glass)) {
                        (Some(Named::Ior(n)), Ok(s)) => (n, Some(s)),
                        _ => {
                            return Err(
                                p.error(format!("\"{glass}\" is not a named glass spectrum"))
                            );
                        }
                    }
                }
                Values::Nums(_) => {
                    let pairs = pairs(p)?;
                    self.warn(
                        &p.loc,
                        format!(
                            "{}: RGB transport takes eta at {D_LINE_NM} nm (no dispersion)",
                            p.decl()
                        ),
                    );
                    let flat = pairs.iter().all(|&(_, v)| v == pairs[0].1);
                    let s = Spectrum::PiecewiseLinear(PiecewiseLinear::from_pairs(&pairs));
                    (
                        spectrum::interpolate(&pairs, D_LINE_NM),
                        (!flat).then_some(s),
                    )
                }
                Values::Bools(_) => return Err(p.error("expected a spectrum")),
            },
            _ => return Err(p.error("expected type float, spectrum or texture")),
        };
        if eta.is_nan() || eta <= 0.0 {
            return Err(p.error(format!("eta must be positive, found {eta}")));
        }
        if let Some(s) = &spectrum {
            let lo = (360..=830)
                .step_by(10)
                .map(|l| s.eval(l as f32))
                .fold(f32::MAX, f32::min);
            if !(lo > 0.0 && lo.is_finite()) {
                return Err(p.error(format!("eta must be positive over 360–830 nm, found {lo}")));
            }
        }
        Ok((eta, spectrum))
    }
}

/// (wavelength, value) pairs of a sampled `spectrum`, wavelengths increasing.
pub(crate) fn pairs(p: &Param) -> Result<Vec<(f32, f32)>, ParseError> {
    let v = p.nums()?;
    if v.len() < 2 || !v.len().is_multiple_of(2) {
        return Err(p.error(format!(
            "expected wavelength–value pairs, found {} values",
            v.len()
        )));
    }
    let pairs: Vec<(f32, f32)> = v
        .chunks_exact(2)
        .map(|c| (c[0] as f32, c[1] as f32))
        .collect();
    if pairs.windows(2).any(|w| w[1].0 <= w[0].0) {
        return Err(p.error("wavelengths must increase"));
    }
    if pairs
        .iter()
        .any(|&(l, v)| !(l.is_finite() && v.is_finite()))
    {
        return Err(p.error("wavelengths and values must be finite"));
    }
    Ok(pairs)
}
