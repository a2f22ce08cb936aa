//! The `Texture` classes added with the mappings: `bilerp`, `directionmix`, `dots`,
//! `fbm`, `wrinkled`, `windy`, `marble`, and the parameters of pbrt-v4's 2D mappings
//! (`mapping` `uv`|`spherical`|`cylindrical`|`planar`) and 3D mapping (the texture's
//! CTM) that every 2D or 3D texture reads.
//!
//! Owns their parameters and defaults, and which of them pbrt-v4 has as float or as
//! spectrum textures. It must not evaluate a texture (that is [`crate::texture`]).

use glam::{Mat4, Vec3};

use super::ParseError;
use super::directives::Builder;
use super::lexer::FileLoc;
use super::params::ParamList;
use super::spectrum::SpectrumUse;
use crate::description::{Mapping2D, NoiseKind, Projection, Rgb, RgbTexture, TextureDesc};

/// Most octaves a noise texture may sum (pbrt-v4's default is 8; each costs a noise
/// lookup per evaluation).
const MAX_OCTAVES: i64 = 32;

impl Builder {
    /// Texture from world space: the inverse of the CTM at the `Texture` directive
    /// (pbrt-v4's `textureFromRender`, rayfarm's render space being applied at build).
    pub(crate) fn texture_from_world(&self, loc: &FileLoc) -> Result<Mat4, ParseError> {
        let m = self.state.gs.ctm.inverse();
        if m.is_finite() {
            Ok(m)
        } else {
            Err(loc.error("the texture's transformation cannot be inverted"))
        }
    }

    /// A finite float parameter.
    pub(crate) fn finite(
        &self,
        params: &ParamList,
        name: &str,
        default: f32,
    ) -> Result<f32, ParseError> {
        let v = params.float(name, default)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(params
                .find(name)
                .expect("given")
                .error(format!("{name} must be finite, found {v}")))
        }
    }

    /// One `vector3` parameter, or `default`.
    fn vector(&self, params: &ParamList, name: &str, default: Vec3) -> Result<Vec3, ParseError> {
        match params.vec3s(name, &["vector3", "vector", "normal", "point3"])? {
            None => Ok(default),
            Some(v) if v.len() == 1 && v[0].is_finite() => Ok(v[0]),
            Some(_) => Err(params
                .find(name)
                .expect("given")
                .error("expected one finite vector")),
        }
    }

    /// pbrt-v4's `TextureMapping2D` parameters: `mapping` (default `uv`), `uscale`,
    /// `vscale`, `udelta`, `vdelta` (`uv`), `v1`, `v2`, `udelta`, `vdelta` (`planar`).
    pub(crate) fn mapping_2d(
        &mut self,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<Mapping2D, ParseError> {
        let mut m = Mapping2D {
            projection: Projection::Uv,
            uscale: 1.0,
            vscale: 1.0,
            udelta: 0.0,
            vdelta: 0.0,
        };
        let kind = params.string("mapping")?.unwrap_or("uv").to_string();
        match kind.as_str() {
            "uv" => {
                m.uscale = self.finite(params, "uscale", 1.0)?;
                m.vscale = self.finite(params, "vscale", 1.0)?;
            }
            "spherical" => {
                m.projection = Projection::Spherical {
                    texture_from_world: self.texture_from_world(loc)?,
                };
                return Ok(m);
            }
            "cylindrical" => {
                m.projection = Projection::Cylindrical {
                    texture_from_world: self.texture_from_world(loc)?,
                };
                return Ok(m);
            }
            "planar" => {
                m.projection = Projection::Planar {
                    texture_from_world: self.texture_from_world(loc)?,
                    v1: self.vector(params, "v1", Vec3::X)?,
                    v2: self.vector(params, "v2", Vec3::Y)?,
                };
            }
            other => {
                let p = params.find("mapping").expect("given");
                return Err(p.error(format!(
                    "unknown texture mapping \"{other}\" (uv, spherical, cylindrical or planar)"
                )));
            }
        }
        m.udelta = self.finite(params, "udelta", 0.0)?;
        m.vdelta = self.finite(params, "vdelta", 0.0)?;
        Ok(m)
    }

    /// A texture slot: a float texture in a float texture, a spectrum one otherwise.
    fn slot(
        &mut self,
        params: &ParamList,
        name: &str,
        default: f32,
        is_float: bool,
    ) -> Result<RgbTexture, ParseError> {
        if is_float {
            self.float_texture(params, name, default)
        } else {
            self.spectrum_texture(params, name, Vec3::splat(default))
        }
    }

    /// A constant value of a texture (bilerp's corners): a float, or a spectrum.
    fn texture_constant(
        &mut self,
        params: &ParamList,
        name: &str,
        default: f32,
        is_float: bool,
    ) -> Result<Rgb, ParseError> {
        if is_float {
            Ok(Rgb::splat(self.finite(params, name, default)?))
        } else {
            self.spectrum_constant(params, name, Rgb::splat(default), SpectrumUse::Albedo)
        }
    }

    /// `octaves` (default 8) and `roughness` (default 0.5) of a noise texture.
    fn octaves(&self, params: &ParamList) -> Result<(u32, f32), ParseError> {
        let octaves = params.int("octaves", 8)?;
        if !(0..=MAX_OCTAVES).contains(&octaves) {
            let p = params.find("octaves").expect("given");
            return Err(p.error(format!(
                "octaves must be within 0 and {MAX_OCTAVES}, found {octaves}"
            )));
        }
        Ok((octaves as u32, self.finite(params, "roughness", 0.5)?))
    }

    /// `bilerp`, `directionmix`, `dots`, `fbm`, `wrinkled`, `windy`, `marble` (the
    /// caller knows the class is one of them); `is_float` for a float texture.
    pub(crate) fn procedural_texture(
        &mut self,
        class: &str,
        is_float: bool,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<TextureDesc, ParseError> {
        let only = |float: bool| -> Result<(), ParseError> {
            if float == is_float {
                return Ok(());
            }
            let (is, want) = if is_float {
                ("float", "spectrum")
            } else {
                ("spectrum", "float")
            };
            Err(loc.error(format!(
                "pbrt-v4 has no {is} texture \"{class}\" (only a {want} one)"
            )))
        };
        let noise = |b: &Self, kind: NoiseKind| -> Result<TextureDesc, ParseError> {
            Ok(TextureDesc::Noise {
                kind,
                texture_from_world: b.texture_from_world(loc)?,
            })
        };
        Ok(match class {
            "bilerp" => TextureDesc::Bilerp {
                mapping: self.mapping_2d(params, loc)?,
                v: [
                    self.texture_constant(params, "v00", 0.0, is_float)?,
                    self.texture_constant(params, "v01", 1.0, is_float)?,
                    self.texture_constant(params, "v10", 0.0, is_float)?,
                    self.texture_constant(params, "v11", 1.0, is_float)?,
                ],
            },
            "directionmix" => {
                let given = self.vector(params, "dir", Vec3::Y)?;
                let dir = self
                    .state
                    .gs
                    .ctm
                    .transform_vector3(given)
                    .normalize_or_zero();
                if dir == Vec3::ZERO || !dir.is_finite() {
                    return Err(loc.error("directionmix: \"dir\" must be a non-zero direction"));
                }
                TextureDesc::DirectionMix {
                    tex1: self.slot(params, "tex1", 0.0, is_float)?,
                    tex2: self.slot(params, "tex2", 1.0, is_float)?,
                    dir,
                }
            }
            // pbrt-v4 hands its `inside` texture to the dots' outside and `outside` to
            // their inside (the constructor's order is outside, inside): rendered as
            // pbrt-v4 renders it.
            "dots" => TextureDesc::Dots {
                mapping: self.mapping_2d(params, loc)?,
                outside: self.slot(params, "inside", 1.0, is_float)?,
                inside: self.slot(params, "outside", 0.0, is_float)?,
            },
            "fbm" => {
                only(true)?;
                let (octaves, omega) = self.octaves(params)?;
                noise(self, NoiseKind::Fbm { octaves, omega })?
            }
            "wrinkled" => {
                only(true)?;
                let (octaves, omega) = self.octaves(params)?;
                noise(self, NoiseKind::Wrinkled { octaves, omega })?
            }
            "windy" => {
                only(true)?;
                noise(self, NoiseKind::Windy)?
            }
            "marble" => {
                only(false)?;
                let (octaves, omega) = self.octaves(params)?;
                noise(
                    self,
                    NoiseKind::Marble {
                        octaves,
                        omega,
                        scale: self.finite(params, "scale", 1.0)?,
                        variation: self.finite(params, "variation", 0.2)?,
                    },
                )?
            }
            other => unreachable!("not a procedural class: {other}"),
        })
    }
}
