//! `MakeNamedMedium` and `MediumInterface`: pbrt-v4's media and the interfaces that the
//! following shapes (and the camera) take from the graphics state.
//!
//! Owns the parameters of each medium type and their defaults (pbrt-v4's: `sigma_a` and
//! `sigma_s` 1, `scale` 1, `g` 0, `Le` 0, `Lescale` 1) and the resolution of medium names.
//! `uniformgrid` reads its density grid (and its `Lescale` and `temperature` grids);
//! `rgbgrid`, `cloud` and `nanovdb` read theirs in [`super::media_kinds`]. Like
//! pbrt-v4, `cloud` reads no `scale` and `Le`, `rgbgrid` no `sigma_a`/`sigma_s` spectra
//! (its grids carry them), `nanovdb` no `Le` (it emits by temperature). It must not
//! build media ([`crate::volume`] does).

use glam::Vec3;

use super::ParseError;
use super::directives::Builder;
use super::lexer::{FileLoc, Lexer, TokenKind};
use super::params::ParamList;
use super::spectra::Colour;
use super::spectrum::SpectrumUse;
use crate::description::{
    DensityGrid, LightSpectrum, MediumDesc, MediumKind, MediumSpectrum, Temperature,
};

impl Builder {
    /// `MakeNamedMedium "name" "string type" ...`.
    pub(crate) fn make_named_medium(
        &mut self,
        name: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<(), ParseError> {
        let ty = params
            .string("type")?
            .ok_or_else(|| loc.error(format!("medium \"{name}\" has no \"string type\"")))?
            .to_string();
        if self.state.named_media.contains_key(name) {
            return Err(loc.error(format!("medium \"{name}\" is defined twice")));
        }
        let kind = match ty.as_str() {
            "homogeneous" => MediumKind::Homogeneous,
            "uniformgrid" => MediumKind::UniformGrid(self.density_grid(name, params, loc)?),
            "rgbgrid" => MediumKind::RgbGrid(self.rgb_grid(name, params, loc)?),
            "cloud" => MediumKind::Cloud(self.cloud(name, params, loc)?),
            "nanovdb" => MediumKind::NanoVdb(self.nanovdb(name, params, loc)?),
            other => return Err(loc.error(format!("unknown medium type \"{other}\""))),
        };
        if matches!(kind, MediumKind::Homogeneous)
            && let Some(p) = params.find("preset")
        {
            return Err(p.error(
                "measured media presets are not supported (the published measurements, \
                 Jensen et al. 2001 and Narasimhan et al. 2006, were not available to rayfarm \
                 apart from pbrt-v4's own table, which it does not copy): give sigma_a and \
                 sigma_s in mm⁻¹ instead",
            ));
        }
        // pbrt-v4's cloud reads no scale; an rgbgrid's scale multiplies its grids.
        let scale = match kind {
            MediumKind::Cloud(_) | MediumKind::RgbGrid(_) => 1.0,
            _ => params.float("scale", 1.0)?,
        };
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(loc.error(format!(
                "medium \"{name}\": scale must be finite and non-negative, found {scale}"
            )));
        }
        let (sigma_a, sigma_s) = if matches!(kind, MediumKind::RgbGrid(_)) {
            let one = MediumSpectrum {
                rgb: Vec3::ONE,
                spectrum: None,
            };
            (one, one)
        } else {
            (
                self.coefficient(params, "sigma_a", scale)?,
                self.coefficient(params, "sigma_s", scale)?,
            )
        };
        let g = params.float("g", 0.0)?;
        if !(g > -1.0 && g < 1.0) {
            return Err(params
                .find("g")
                .expect("given: the default is 0")
                .error(format!("g must lie in (-1, 1), found {g}")));
        }
        // `Le` as a spectrum: the homogeneous medium's times its `Lescale`, a grid's times
        // its `Lescale` grid (read with the grid); the other kinds read none.
        let (le_rgb, le_spectrum) = match &kind {
            MediumKind::Homogeneous | MediumKind::UniformGrid(_) => {
                let le = self.colour_constant(
                    params,
                    "Le",
                    Colour::rgb(Vec3::ZERO),
                    SpectrumUse::Illuminant,
                )?;
                let le_scale = match kind {
                    MediumKind::Homogeneous => params.float("Lescale", 1.0)?,
                    _ => 1.0,
                };
                (le.rgb * le_scale, self.light_spectrum(le, le_scale))
            }
            _ => (Vec3::ZERO, None),
        };
        if let MediumKind::UniformGrid(grid) = &kind
            && grid.temperature.is_some()
            && params.has("Le")
        {
            return Err(loc.error(format!(
                "medium \"{name}\": both \"Le\" and \"temperature\" were given (pbrt-v4 refuses that)"
            )));
        }
        self.media.push(MediumDesc {
            name: name.to_string(),
            kind,
            world_from_medium: self.state.gs.ctm,
            sigma_a,
            sigma_s,
            g,
            le: le_rgb,
            le_spectrum,
        });
        let index = (self.media.len() - 1) as u32;
        self.state.named_media.insert(name.to_string(), Some(index));
        params.report_unused(&format!("MakeNamedMedium \"{name}\""), &mut self.warnings);
        Ok(())
    }

    /// `uniformgrid`'s `nx`, `ny`, `nz` (default 1), `density` (as many values, each
    /// finite and non-negative) and its box `p0`–`p1` (default the unit cube).
    fn density_grid(
        &mut self,
        name: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<DensityGrid, ParseError> {
        let n = grid_dims(name, params, loc)?;
        let count = n.iter().map(|&v| v as u64).product::<u64>();
        if count > crate::bounds::MAX_GRID_VALUES {
            return Err(loc.error(format!(
                "medium \"{name}\": {count} density values, at most {} are accepted",
                crate::bounds::MAX_GRID_VALUES
            )));
        }
        let values = params
            .floats("density")?
            .ok_or_else(|| loc.error(format!("medium \"{name}\": no \"float density\" values")))?;
        if values.len() as u64 != count {
            return Err(loc.error(format!(
                "medium \"{name}\": {} density values for a {}×{}×{} grid",
                values.len(),
                n[0],
                n[1],
                n[2]
            )));
        }
        let density: Vec<f32> = values.iter().map(|&v| v as f32).collect();
        if density.iter().any(|d| !(d.is_finite() && *d >= 0.0)) {
            return Err(loc.error(format!(
                "medium \"{name}\": density values must be finite and non-negative"
            )));
        }
        let (p0, p1) = self.medium_box(name, params, loc)?;
        let le_scale = self.samples(name, params, "Lescale", n, loc)?;
        let temperature = match self.samples(name, params, "temperature", n, loc)? {
            Some(v) => Some((v, self.temperature(name, params, loc)?)),
            None => None,
        };
        Ok(DensityGrid {
            n,
            density,
            p0,
            p1,
            le_scale,
            temperature,
        })
    }

    /// A box `p0`–`p1` (default the unit cube), refused when empty.
    pub(super) fn medium_box(
        &self,
        name: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<(Vec3, Vec3), ParseError> {
        let p0 = params.point3("p0", Vec3::ZERO)?;
        let p1 = params.point3("p1", Vec3::ONE)?;
        if !(p0.is_finite() && p1.is_finite() && p0.cmplt(p1).all()) {
            return Err(loc.error(format!(
                "medium \"{name}\": p0 {p0} must lie below p1 {p1} on every axis"
            )));
        }
        Ok((p0, p1))
    }

    /// An optional grid of `float` samples, as many as the grid has, each finite and
    /// non-negative.
    fn samples(
        &self,
        name: &str,
        params: &ParamList,
        param: &str,
        n: [u32; 3],
        loc: &FileLoc,
    ) -> Result<Option<Vec<f32>>, ParseError> {
        let Some(values) = params.floats(param)? else {
            return Ok(None);
        };
        let count: u64 = n.iter().map(|&v| u64::from(v)).product();
        if values.len() as u64 != count {
            return Err(loc.error(format!(
                "medium \"{name}\": {} \"{param}\" values for a {}×{}×{} grid",
                values.len(),
                n[0],
                n[1],
                n[2]
            )));
        }
        let v: Vec<f32> = values.iter().map(|&v| v as f32).collect();
        if v.iter().any(|d| !(d.is_finite() && *d >= 0.0)) {
            return Err(loc.error(format!(
                "medium \"{name}\": \"{param}\" values must be finite and non-negative"
            )));
        }
        Ok(Some(v))
    }

    /// `temperatureoffset` (or its older name `temperaturecutoff`, default 0) and
    /// `temperaturescale` (default 1), as pbrt-v4 reads them.
    pub(super) fn temperature(
        &self,
        name: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<Temperature, ParseError> {
        let cutoff = params.float("temperaturecutoff", 0.0)?;
        let offset = params.float("temperatureoffset", cutoff)?;
        let scale = params.float("temperaturescale", 1.0)?;
        if !(offset.is_finite() && scale.is_finite()) {
            return Err(loc.error(format!(
                "medium \"{name}\": temperature offset and scale must be finite"
            )));
        }
        Ok(Temperature { offset, scale })
    }

    /// `sigma_a` or `sigma_s`, default 1, times `scale`.
    pub(super) fn coefficient(
        &mut self,
        params: &ParamList,
        name: &str,
        scale: f32,
    ) -> Result<MediumSpectrum, ParseError> {
        let c = self.colour_constant(params, name, Colour::rgb(Vec3::ONE), SpectrumUse::Albedo)?;
        let spectrum = c.spectrum.map(|s| LightSpectrum {
            spectrum: self.add_spectrum(s),
            scale,
        });
        Ok(MediumSpectrum {
            rgb: c.rgb * scale,
            spectrum,
        })
    }

    /// `MediumInterface "inside" ["outside"]`: one name means both sides.
    pub(crate) fn medium_interface(
        &mut self,
        lx: &mut Lexer<'_>,
        loc: &FileLoc,
    ) -> Result<(), ParseError> {
        let (inside, _) = super::args::expect_string(lx, "MediumInterface")?;
        let outside = match lx.peek()? {
            Some(t) if t.kind == TokenKind::Str => {
                let (o, _) = super::args::expect_string(lx, "MediumInterface")?;
                o
            }
            _ => inside.clone(),
        };
        let inside = self.medium_named(&inside, loc)?;
        let outside = self.medium_named(&outside, loc)?;
        self.state.gs.inside_medium = inside;
        self.state.gs.outside_medium = outside;
        Ok(())
    }

    /// The index of medium `name` (`""` and ignored types are vacuum).
    fn medium_named(&self, name: &str, loc: &FileLoc) -> Result<Option<u32>, ParseError> {
        if name.is_empty() {
            return Ok(None);
        }
        match self.state.named_media.get(name) {
            Some(m) => Ok(*m),
            None => Err(loc.error(format!(
                "medium \"{name}\" is not defined (rayfarm needs its MakeNamedMedium before \
                 the MediumInterface that names it)"
            ))),
        }
    }
}

/// A grid medium's `nx`, `ny`, `nz` (1 each by default), each at least 1.
pub(super) fn grid_dims(
    name: &str,
    params: &ParamList,
    loc: &FileLoc,
) -> Result<[u32; 3], ParseError> {
    let mut n = [0u32; 3];
    for (i, axis) in ["nx", "ny", "nz"].iter().enumerate() {
        let v = params.int(axis, 1)?;
        n[i] = u32::try_from(v).ok().filter(|&v| v >= 1).ok_or_else(|| {
            loc.error(format!(
                "medium \"{name}\": {axis} must be positive, found {v}"
            ))
        })?;
    }
    Ok(n)
}
