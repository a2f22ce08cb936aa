//! Materials and spectrum-valued parameters.
//!
//! Owns pbrt-v4's material defaults (diffuse reflectance 0.5, dielectric eta 1.5,
//! conductor = copper, roughness 0 with `remaproughness` true; float parameters may
//! be float textures), the mapping of materials rayfarm lacks to the nearest one it
//! has (with a warning), and reading
//! `rgb`/`spectrum`/`blackbody`/`texture` parameters (the `Texture` directive is
//! [`super::textures`]'). It must not know about shapes or lights beyond sharing the spectrum
//! reader with them.

use glam::Vec3;

use super::ParseError;
use super::directives::Builder;
use super::lexer::FileLoc;
use super::params::{Param, ParamList, Values};
use super::spectrum::{self, Named, SpectrumUse};
use crate::description::{
    ConductorSpec, FloatTexture, LayerDesc, MaterialDesc, Rgb, RgbTexture, Roughness,
};

/// pbrt-v4's default material: diffuse with reflectance 0.5.
pub(crate) fn default_material() -> MaterialDesc {
    MaterialDesc::Diffuse {
        reflectance: RgbTexture::Constant(Vec3::splat(0.5)),
    }
}

/// The d line (sodium, 587.6 nm), where a dispersive index of refraction is sampled.
const D_LINE_NM: f32 = 587.6;

impl Builder {
    /// `Material` or `MakeNamedMaterial` of type `ty`; returns its material index.
    pub(crate) fn material(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<u32, ParseError> {
        let desc = match ty {
            "diffuse" => MaterialDesc::Diffuse {
                reflectance: self.spectrum_texture(params, "reflectance", Vec3::splat(0.5))?,
            },
            "dielectric" => MaterialDesc::Dielectric {
                eta: self.eta(params)?,
                roughness: self.roughness(params, "")?,
            },
            "thindielectric" => MaterialDesc::ThinDielectric {
                eta: self.eta(params)?,
            },
            "conductor" => self.conductor(params, "", loc)?,
            "interface" | "none" | "" => MaterialDesc::Interface,
            "diffusetransmission" => MaterialDesc::DiffuseTransmission {
                reflectance: self.spectrum_texture(params, "reflectance", Vec3::splat(0.25))?,
                transmittance: self.spectrum_texture(params, "transmittance", Vec3::splat(0.25))?,
                scale: self.finite(params, "scale", 1.0)?,
            },
            "coateddiffuse" => MaterialDesc::CoatedDiffuse {
                reflectance: self.spectrum_texture(params, "reflectance", Vec3::splat(0.5))?,
                roughness: self.roughness(params, "")?,
                eta: self.eta_named(params, "eta")?,
                layer: self.layer(params)?,
            },
            "coatedconductor" => {
                let MaterialDesc::Conductor {
                    spec,
                    roughness: conductor_roughness,
                } = self.conductor(params, "conductor.", loc)?
                else {
                    unreachable!("conductor() gives a conductor")
                };
                MaterialDesc::CoatedConductor {
                    interface_roughness: self.roughness(params, "interface.")?,
                    interface_eta: self.eta_named(params, "interface.eta")?,
                    conductor: spec,
                    conductor_roughness,
                    layer: self.layer(params)?,
                }
            }
            "subsurface" | "hair" | "measured" => {
                let reflectance = if ty == "measured" {
                    RgbTexture::Constant(Vec3::splat(0.5))
                } else {
                    self.spectrum_texture(params, "reflectance", Vec3::splat(0.5))?
                };
                self.substituted(loc, params, ty, "diffuse with its reflectance");
                MaterialDesc::Diffuse { reflectance }
            }
            "mix" => return self.mix(params, loc),
            other => return Err(loc.error(format!("unknown material type \"{other}\""))),
        };
        let interface = desc == MaterialDesc::Interface;
        self.materials.push(desc);
        let index = (self.materials.len() - 1) as u32;
        if interface {
            return Ok(index);
        }
        self.with_surface_detail(index, params)
    }

    fn substituted(&mut self, loc: &FileLoc, params: &ParamList, ty: &str, by: &str) {
        self.warn(loc, format!("material \"{ty}\" substituted by {by}"));
        params.mark_all_used();
    }

    /// `mix`: two named materials and `amount`, the probability of the second.
    fn mix(&mut self, params: &ParamList, loc: &FileLoc) -> Result<u32, ParseError> {
        let p = params
            .find("materials")
            .ok_or_else(|| loc.error("material \"mix\" needs \"string materials\" [ a b ]"))?;
        let names = p.strs()?;
        if names.len() != 2 {
            return Err(p.error(format!("expected 2 material names, found {}", names.len())));
        }
        let mut materials = [0u32; 2];
        for (slot, name) in materials.iter_mut().zip(names) {
            *slot = *self
                .state
                .named_materials
                .get(name)
                .ok_or_else(|| p.error(format!("named material \"{name}\" is not defined")))?;
        }
        let amount = self.material_float(params, "amount", 0.5)?;
        self.materials.push(MaterialDesc::Mix { materials, amount });
        Ok((self.materials.len() - 1) as u32)
    }

    /// `conductor` (or the conductor of `coatedconductor`, with `prefix` "conductor.").
    fn conductor(
        &mut self,
        params: &ParamList,
        prefix: &str,
        loc: &FileLoc,
    ) -> Result<MaterialDesc, ParseError> {
        let eta_name = format!("{prefix}eta");
        let k_name = format!("{prefix}k");
        let spec = if params.has("reflectance") {
            if params.has(&eta_name) || params.has(&k_name) {
                return Err(loc.error(format!(
                    "conductor: give either \"reflectance\" or \"{eta_name}\" and \"{k_name}\", not both"
                )));
            }
            ConductorSpec::Reflectance(self.spectrum_texture(params, "reflectance", Vec3::ONE)?)
        } else {
            let cu = |n| match spectrum::named(n) {
                Some(Named::Rgb(c)) => c,
                _ => unreachable!("copper is in the table"),
            };
            ConductorSpec::EtaK {
                eta: self.spectrum_constant(
                    params,
                    &eta_name,
                    cu("metal-Cu-eta"),
                    SpectrumUse::Albedo,
                )?,
                k: self.spectrum_constant(
                    params,
                    &k_name,
                    cu("metal-Cu-k"),
                    SpectrumUse::Albedo,
                )?,
            }
        };
        Ok(MaterialDesc::Conductor {
            spec,
            roughness: self.roughness(params, prefix)?,
        })
    }

    /// `roughness`, `uroughness`, `vroughness` (each defaulting to `roughness`, 0) and
    /// `remaproughness` (default true).
    fn roughness(&mut self, params: &ParamList, prefix: &str) -> Result<Roughness, ParseError> {
        let r = self.material_float(params, &format!("{prefix}roughness"), 0.0)?;
        let one = |b: &mut Self, name: String| -> Result<FloatTexture, ParseError> {
            if params.has(&name) {
                b.material_float(params, &name, 0.0)
            } else {
                Ok(r)
            }
        };
        let u = one(self, format!("{prefix}uroughness"))?;
        let v = one(self, format!("{prefix}vroughness"))?;
        Ok(Roughness {
            u,
            v,
            remap: params.bool("remaproughness", true)?,
            distribution: Default::default(),
        })
    }

    /// The slab of `coateddiffuse` and `coatedconductor`, with pbrt-v4's defaults.
    fn layer(&mut self, params: &ParamList) -> Result<LayerDesc, ParseError> {
        let count = |name: &str, default: i64| -> Result<u32, ParseError> {
            let n = params.int(name, default)?;
            u32::try_from(n)
                .ok()
                .filter(|&n| n > 0 || name == "maxdepth")
                .ok_or_else(|| {
                    params
                        .find(name)
                        .expect("a default is valid")
                        .error(format!("{name} must be positive, found {n}"))
                })
        };
        let layer = LayerDesc {
            thickness: self.float_param(params, "thickness", 0.01)?,
            albedo: self.spectrum_texture(params, "albedo", Vec3::ZERO)?,
            g: self.float_param(params, "g", 0.0)?.clamp(-1.0, 1.0),
            max_depth: count("maxdepth", 10)?,
            n_samples: count("nsamples", 1)?,
        };
        if let Err(e) = crate::bounds::check_layer(&layer) {
            let p = params.find("nsamples").or_else(|| params.find("maxdepth"));
            return Err(p.expect("a default is within bounds").error(e));
        }
        Ok(layer)
    }

    /// A dielectric's `eta`.
    fn eta(&mut self, params: &ParamList) -> Result<f32, ParseError> {
        self.eta_named(params, "eta")
    }

    /// A dielectric's `eta` (or a coat's `interface.eta`): a float, a float texture that
    /// is constant, or a spectrum (named glass, or sampled) reduced to its value at the d
    /// line. Default 1.5.
    fn eta_named(&mut self, params: &ParamList, name: &str) -> Result<f32, ParseError> {
        let Some(p) = params.find(name) else {
            return Ok(1.5);
        };
        let eta = match p.ty.as_str() {
            "float" | "texture" => self.float_param(params, name, 1.5)?,
            "spectrum" => match &p.values {
                Values::Strs(_) => match spectrum::named(p.one_str()?) {
                    Some(Named::Ior(n)) => n,
                    _ => {
                        return Err(p.error(format!(
                            "\"{}\" is not a named glass spectrum",
                            p.one_str()?
                        )));
                    }
                },
                Values::Nums(_) => {
                    let pairs = pairs(p)?;
                    self.warn(
                        &p.loc,
                        format!(
                            "{}: dispersion ignored, eta taken at {D_LINE_NM} nm",
                            p.decl()
                        ),
                    );
                    spectrum::interpolate(&pairs, D_LINE_NM)
                }
                Values::Bools(_) => return Err(p.error("expected a spectrum")),
            },
            _ => return Err(p.error("expected type float, spectrum or texture")),
        };
        if eta.is_nan() || eta <= 0.0 {
            return Err(p.error(format!("eta must be positive, found {eta}")));
        }
        Ok(eta)
    }

    /// A float parameter that may also name a constant float texture.
    pub(crate) fn float_param(
        &mut self,
        params: &ParamList,
        name: &str,
        default: f32,
    ) -> Result<f32, ParseError> {
        match self.float_texture(params, name, default)? {
            RgbTexture::Constant(v) => Ok(v.x),
            RgbTexture::Texture(_) => Err(params
                .find(name)
                .expect("a texture was named")
                .error("a varying float texture is not supported here (only constant ones)")),
        }
    }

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

    /// A spectrum parameter that must be constant (conductor eta and k, light colours).
    pub(crate) fn spectrum_constant(
        &mut self,
        params: &ParamList,
        name: &str,
        default: Rgb,
        usage: SpectrumUse,
    ) -> Result<Rgb, ParseError> {
        match params.find(name) {
            None => Ok(default),
            Some(p) if p.ty == "float" => Ok(Vec3::splat(p.one_num()? as f32)),
            Some(p) if p.ty == "texture" => {
                Err(p.error("a texture is not supported here (only constant values)"))
            }
            Some(p) => self.spectrum_value(p, usage),
        }
    }

    /// The RGB value of an `rgb`, `spectrum` or `blackbody` parameter.
    pub(crate) fn spectrum_value(
        &mut self,
        p: &Param,
        usage: SpectrumUse,
    ) -> Result<Rgb, ParseError> {
        match p.ty.as_str() {
            "rgb" | "color" => {
                let [r, g, b] = p.n_nums::<3>()?;
                let c = Vec3::new(r, g, b);
                if !c.is_finite() || c.min_element() < 0.0 {
                    return Err(p.error(format!(
                        "RGB components must be finite and non-negative, found {c}"
                    )));
                }
                Ok(c)
            }
            "blackbody" => {
                let t = p.one_num()? as f32;
                if t.is_nan() || t <= 0.0 {
                    return Err(p.error(format!("the temperature must be positive, found {t}")));
                }
                Ok(spectrum::blackbody(t, usage))
            }
            "spectrum" => match &p.values {
                Values::Strs(_) => {
                    let name = p.one_str()?;
                    match spectrum::named(name) {
                        Some(Named::Rgb(c)) => Ok(c),
                        Some(Named::Ior(n)) => Ok(Vec3::splat(n)),
                        None if spectrum::is_unsupported_named(name) => {
                            Err(p.error(format!("named spectrum \"{name}\" is not supported")))
                        }
                        None => self.spectrum_file(p, name, usage),
                    }
                }
                Values::Nums(_) => {
                    let pairs = pairs(p)?;
                    self.warn(
                        &p.loc,
                        format!(
                            "{}: sampled spectrum converted approximately to RGB",
                            p.decl()
                        ),
                    );
                    Ok(spectrum::sampled(&pairs, usage))
                }
                Values::Bools(_) => Err(p.error("expected a spectrum")),
            },
            _ => Err(p.error("expected type rgb, spectrum or blackbody")),
        }
    }

    /// A spectrum read from a file of wavelength–value pairs (pbrt's `.spd`).
    fn spectrum_file(
        &mut self,
        p: &Param,
        name: &str,
        usage: SpectrumUse,
    ) -> Result<Rgb, ParseError> {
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
        self.warn(
            &p.loc,
            format!(
                "{}: sampled spectrum converted approximately to RGB",
                p.decl()
            ),
        );
        Ok(spectrum::sampled(&pairs, usage))
    }
}

/// (wavelength, value) pairs of a sampled `spectrum`, wavelengths increasing.
fn pairs(p: &Param) -> Result<Vec<(f32, f32)>, ParseError> {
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
    Ok(pairs)
}
