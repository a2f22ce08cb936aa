//! Materials and spectrum-valued parameters.
//!
//! Owns pbrt-v4's material defaults (diffuse reflectance 0.5, dielectric eta 1.5,
//! conductor = copper, roughness 0 with `remaproughness` true; float parameters may
//! be float textures), the mapping of materials rayfarm lacks to the nearest one it
//! has (with a warning: `hair`) or their refusal (`subsurface`), and reading `measured`'s
//! tensor file into an asset. Spectrum-valued parameters are read by [`super::spectra`], the
//! `Texture` directive by [`super::textures`]. It must not know about shapes or lights.

use glam::Vec3;

use super::ParseError;
use super::directives::Builder;
use super::lexer::FileLoc;
use super::params::ParamList;
use super::spectra::Colour;
use super::spectrum::{self, Named, SpectrumUse};
use crate::bsdf::measured::MeasuredTable;
use crate::description::{
    AssetId, ConductorSpec, FloatTexture, LayerDesc, MaterialDesc, RgbTexture, Roughness,
};
use crate::spectrum::{Spectrum, named_spectrum};

/// pbrt-v4's default material: diffuse with reflectance 0.5.
pub(crate) fn default_material() -> MaterialDesc {
    MaterialDesc::Diffuse {
        reflectance: RgbTexture::Constant(Vec3::splat(0.5)),
    }
}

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
            "dielectric" => {
                let (eta, dispersion) = self.eta_named(params, "eta")?;
                MaterialDesc::Dielectric {
                    eta,
                    roughness: self.roughness(params, "")?,
                    dispersion: dispersion.map(|s| self.add_spectrum(s)),
                }
            }
            "thindielectric" => MaterialDesc::ThinDielectric {
                eta: self.eta_named(params, "eta")?.0,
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
                eta: self.eta_named(params, "eta")?.0,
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
                    interface_eta: self.eta_named(params, "interface.eta")?.0,
                    conductor: spec,
                    conductor_roughness,
                    layer: self.layer(params)?,
                }
            }
            "measured" => MaterialDesc::Measured {
                asset: self.measured(params, loc)?,
            },
            "subsurface" => {
                return Err(loc.error(
                    "material \"subsurface\" is not supported: rayfarm has no subsurface \
                     scattering (pbrt-v4's BSSRDF); use \"coateddiffuse\" or \"diffuse\" instead",
                ));
            }
            "hair" => {
                let reflectance = self.spectrum_texture(params, "reflectance", Vec3::splat(0.5))?;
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

    /// `measured`'s `filename`: the RGL tensor file, read and checked the first time a
    /// material names it, as a [`MeasuredTable`] asset.
    fn measured(&mut self, params: &ParamList, loc: &FileLoc) -> Result<AssetId, ParseError> {
        let name = params
            .string("filename")?
            .ok_or_else(|| loc.error("material \"measured\" needs \"string filename\""))?
            .to_owned();
        let path = self
            .resolve(&name)
            .map_err(|m| loc.error(format!("measured filename {m}")))?;
        if let Some(id) = self.measured_files.get(&path) {
            return Ok(*id);
        }
        let error = |e: String| loc.error(format!("measured BRDF \"{name}\": {e}"));
        let bytes = std::fs::read(&path).map_err(|e| error(format!("cannot read: {e}")))?;
        let table = MeasuredTable::read(&bytes).map_err(|e| error(e.to_string()))?;
        let id = self.assets.insert(table.encode());
        self.measured_files.insert(path, id);
        Ok(id)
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
            let cu = |part: &str| {
                let name = format!("metal-Cu-{part}");
                match spectrum::named(&name) {
                    Some(Named::Rgb(rgb)) => Colour {
                        rgb,
                        spectrum: named_spectrum(&name).ok(),
                    },
                    _ => unreachable!("copper is in the table"),
                }
            };
            let eta = self.colour_constant(params, &eta_name, cu("eta"), SpectrumUse::Albedo)?;
            let k = self.colour_constant(params, &k_name, cu("k"), SpectrumUse::Albedo)?;
            self.conductor_spec(eta, k)
        };
        Ok(MaterialDesc::Conductor {
            spec,
            roughness: self.roughness(params, prefix)?,
        })
    }

    /// A conductor's eta and k: plain RGB, or measured when either was given as a
    /// spectrum (the other is then upsampled as pbrt-v4 upsamples an unbounded RGB).
    fn conductor_spec(&mut self, eta: Colour, k: Colour) -> ConductorSpec {
        if eta.spectrum.is_none() && k.spectrum.is_none() {
            return ConductorSpec::EtaK {
                eta: eta.rgb,
                k: k.rgb,
            };
        }
        let mut index = |c: &Colour| {
            let s =
                (c.spectrum.clone()).unwrap_or_else(|| Spectrum::unbounded_srgb(c.rgb.to_array()));
            self.add_spectrum(s)
        };
        let spectra = [index(&eta), index(&k)];
        ConductorSpec::Measured {
            eta: eta.rgb,
            k: k.rgb,
            spectra,
        }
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
            thickness: self.material_float(params, "thickness", 0.01)?,
            albedo: self.spectrum_texture(params, "albedo", Vec3::ZERO)?,
            g: match self.material_float(params, "g", 0.0)? {
                FloatTexture::Constant(g) => FloatTexture::Constant(g.clamp(-1.0, 1.0)),
                t => t,
            },
            max_depth: count("maxdepth", 10)?,
            n_samples: count("nsamples", 1)?,
        };
        if let Err(e) = crate::bounds::check_layer(&layer) {
            let p = params.find("nsamples").or_else(|| params.find("maxdepth"));
            return Err(p.expect("a default is within bounds").error(e));
        }
        Ok(layer)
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
}
