//! The `Texture` directive: pbrt-v4's `constant`, `checkerboard` (2D and 3D),
//! `imagemap`, `scale` and `mix` classes, as float or spectrum textures (the other
//! classes are [`super::procedural`]'s; `ptex` is refused).
//!
//! Owns their parameters and defaults, and which image files a scene reads (each once,
//! however many textures name it; [`crate::texture::ImageFile`] decodes them). It must not evaluate
//! a texture (that is [`crate::texture`]).

use glam::Vec3;

use super::ParseError;
use super::directives::Builder;
use super::lexer::FileLoc;
use super::params::ParamList;
use super::state::FloatTexture;
use crate::description::AssetId;
use crate::description::FloatTexture as DescFloatTexture;
use crate::description::{
    ColorEncoding, ImageTextureDesc, RgbTexture, TexelFilter, TextureDesc, WrapMode,
};
use crate::texture::{ImageFile, ImageFormat, Verified};

impl Builder {
    /// `Texture "name" "spectrum"|"float" "constant"|"checkerboard"|"imagemap"|"scale"|"mix"`.
    pub(crate) fn texture(
        &mut self,
        name: &str,
        ty: &str,
        class: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<(), ParseError> {
        let is_float = match ty {
            "float" => true,
            "spectrum" | "color" | "rgb" => false,
            other => {
                return Err(loc.error(format!(
                    "texture type must be \"float\" or \"spectrum\", found \"{other}\""
                )));
            }
        };
        let value = |b: &mut Self, pname: &str, default: f32| -> Result<RgbTexture, ParseError> {
            if is_float {
                b.float_texture(params, pname, default)
            } else {
                b.spectrum_texture(params, pname, Vec3::splat(default))
            }
        };
        let desc = match class {
            "constant" => match value(self, "value", 1.0)? {
                RgbTexture::Constant(c) => TextureDesc::Constant(c),
                RgbTexture::Texture(i) => {
                    // A constant texture of another texture is that texture.
                    return self.name_texture(name, is_float, i, None, loc);
                }
            },
            "checkerboard" => match params.int("dimension", 2)? {
                2 => {
                    let m = self.mapping_2d(params, loc)?;
                    TextureDesc::Checkerboard {
                        tex1: value(self, "tex1", 1.0)?,
                        tex2: value(self, "tex2", 0.0)?,
                        uscale: m.uscale,
                        vscale: m.vscale,
                        udelta: m.udelta,
                        vdelta: m.vdelta,
                        projection: m.projection,
                    }
                }
                3 => TextureDesc::Checkerboard3D {
                    tex1: value(self, "tex1", 1.0)?,
                    tex2: value(self, "tex2", 0.0)?,
                    texture_from_world: self.texture_from_world(loc)?,
                },
                d => {
                    let p = params.find("dimension").expect("given");
                    return Err(p.error(format!("a checkerboard has dimension 2 or 3, found {d}")));
                }
            },
            "imagemap" => TextureDesc::Image(self.image_texture(params, loc, is_float)?),
            "scale" => TextureDesc::Scale {
                tex: value(self, "tex", 1.0)?,
                scale: self.float_texture(params, "scale", 1.0)?,
            },
            "mix" => TextureDesc::Mix {
                tex1: value(self, "tex1", 0.0)?,
                tex2: value(self, "tex2", 1.0)?,
                amount: self.float_texture(params, "amount", 0.5)?,
            },
            "bilerp" | "directionmix" | "dots" | "fbm" | "wrinkled" | "windy" | "marble" => {
                self.procedural_texture(class, is_float, params, loc)?
            }
            "ptex" => {
                return Err(loc.error(
                    "texture class \"ptex\" is not supported: rayfarm reads no Ptex files (convert the texture to an imagemap)",
                ));
            }
            other => {
                return Err(loc.error(format!(
                    "unknown texture class \"{other}\" (constant, checkerboard, imagemap, scale, mix, directionmix, bilerp, dots, fbm, wrinkled, windy, marble)"
                )));
            }
        };
        let constant = match desc {
            TextureDesc::Constant(c) => Some(c.x),
            _ => None,
        };
        self.textures.push(desc);
        self.check_texture_costs(name, loc)?;
        let index = (self.textures.len() - 1) as u32;
        self.name_texture(name, is_float, index, constant, loc)
    }

    /// Refuses the texture just added, `name`, if a lookup of it would nest too deep or
    /// evaluate too many textures ([`crate::texture::cost`]); costs of the textures
    /// added since the last check (image maps of OBJ materials) are caught up first.
    fn check_texture_costs(&mut self, name: &str, loc: &FileLoc) -> Result<(), ParseError> {
        while self.texture_costs.len() < self.textures.len() {
            let i = self.texture_costs.len();
            let cost = crate::texture::cost(i, &self.textures[i], &self.texture_costs)
                .map_err(|e| loc.error(format!("texture \"{name}\": {e}")))?;
            self.texture_costs.push(cost);
        }
        Ok(())
    }

    fn name_texture(
        &mut self,
        name: &str,
        is_float: bool,
        index: u32,
        constant: Option<f32>,
        loc: &FileLoc,
    ) -> Result<(), ParseError> {
        let redefined = if is_float {
            let t = constant.map_or(FloatTexture::Index(index), FloatTexture::Constant);
            self.state
                .float_textures
                .insert(name.to_string(), t)
                .is_some()
        } else {
            self.state
                .spectrum_textures
                .insert(name.to_string(), index)
                .is_some()
        };
        if redefined {
            self.warn(
                loc,
                format!("texture \"{name}\" redefined; later uses get the new one"),
            );
        }
        Ok(())
    }

    /// A float texture slot of a texture (checker values, a scale, a mix's amount): a
    /// float or a float texture.
    pub(crate) fn float_texture(
        &mut self,
        params: &ParamList,
        name: &str,
        default: f32,
    ) -> Result<RgbTexture, ParseError> {
        let Some(p) = params.find(name) else {
            return Ok(RgbTexture::Constant(Vec3::splat(default)));
        };
        match p.ty.as_str() {
            "float" => Ok(RgbTexture::Constant(Vec3::splat(p.one_num()? as f32))),
            "texture" => match self.state.float_textures.get(p.one_str()?) {
                Some(FloatTexture::Constant(v)) => Ok(RgbTexture::Constant(Vec3::splat(*v))),
                Some(FloatTexture::Index(i)) => Ok(RgbTexture::Texture(*i)),
                None => Err(p.error(format!("float texture \"{}\" is not defined", p.one_str()?))),
            },
            _ => Err(p.error("expected type float or texture")),
        }
    }

    /// A float parameter of a material that may be a float texture (roughness,
    /// amount, ...).
    pub(crate) fn material_float(
        &mut self,
        params: &ParamList,
        name: &str,
        default: f32,
    ) -> Result<DescFloatTexture, ParseError> {
        Ok(match self.float_texture(params, name, default)? {
            RgbTexture::Constant(v) => DescFloatTexture::Constant(v.x),
            RgbTexture::Texture(i) => DescFloatTexture::Texture(i),
        })
    }

    /// The asset of the image file `name` (resolved as any file the scene names), read
    /// and checked the first time a texture names it.
    pub(crate) fn image_asset(
        &mut self,
        name: &str,
        loc: &FileLoc,
    ) -> Result<(AssetId, ImageFormat), ParseError> {
        self.image_asset_for("imagemap", name, loc)
    }

    /// [`Builder::image_asset`] for a parameter other than an `imagemap`'s: errors
    /// name `what` (a material's `normalmap`).
    pub(crate) fn image_asset_for(
        &mut self,
        what: &str,
        name: &str,
        loc: &FileLoc,
    ) -> Result<(AssetId, ImageFormat), ParseError> {
        self.image_file(what, name, loc, true)
            .map(|(id, format, _)| (id, format))
    }

    /// The asset of the image file `name`, read and verified the first time anything
    /// names it, with what its verification found. NaN or infinite texels read as 0
    /// with a warning where `non_finite_ok`, else refuse the file (a light's image).
    pub(crate) fn image_file(
        &mut self,
        what: &str,
        name: &str,
        loc: &FileLoc,
        non_finite_ok: bool,
    ) -> Result<(AssetId, ImageFormat, Verified), ParseError> {
        let path = self
            .resolve(name)
            .map_err(|m| loc.error(format!("{what} {m}")))?;
        let error = |e: String| loc.error(format!("{what} \"{name}\": {e}"));
        let known = self.image_files.get(&path).copied();
        let (id, format, verified) = match known {
            Some(k) => k,
            None => {
                let format = ImageFormat::of_name(name).map_err(error)?;
                let bytes = std::fs::read(&path).map_err(|e| error(format!("cannot read: {e}")))?;
                let file = ImageFile { format, bytes };
                // Verified here only to refuse a bad file now, naming it, row by row so
                // that a file claiming gigabytes costs no more than a row; what travels
                // is the file as it was saved.
                let verified = file.verify().map_err(error)?;
                if verified.non_finite > 0 && non_finite_ok {
                    self.warn(
                        loc,
                        format!(
                            "{what} \"{name}\": {} NaN or infinite values read as 0",
                            verified.non_finite
                        ),
                    );
                }
                let id = self.assets.insert(file.encode());
                self.image_files.insert(path, (id, format, verified));
                (id, format, verified)
            }
        };
        if verified.non_finite > 0 && !non_finite_ok {
            return Err(error(format!(
                "{} NaN or infinite values: not suitable as a light",
                verified.non_finite
            )));
        }
        Ok((id, format, verified))
    }

    /// A spectrum `imagemap` of the file `name` with every parameter at its default
    /// (an OBJ material's `map_Kd`); returns its texture index.
    pub(crate) fn default_image_texture(
        &mut self,
        name: &str,
        loc: &FileLoc,
    ) -> Result<u32, ParseError> {
        let (asset, format) = self.image_asset(name, loc)?;
        let desc = ImageTextureDesc::new(asset, default_encoding(format));
        self.textures.push(TextureDesc::Image(desc));
        Ok((self.textures.len() - 1) as u32)
    }

    /// `imagemap`: reads its file (once per path) and its parameters, pbrt-v4's
    /// defaults: `filter` bilinear, `wrap` repeat, `scale` 1, `encoding` sRGB for PNG
    /// (JPEG is always sRGB, EXR and PFM linear), the `uv` mapping.
    fn image_texture(
        &mut self,
        params: &ParamList,
        loc: &FileLoc,
        is_float: bool,
    ) -> Result<ImageTextureDesc, ParseError> {
        let name = params
            .string("filename")?
            .ok_or_else(|| loc.error("imagemap needs \"string filename\""))?
            .to_string();
        let (asset, format) = self.image_asset(&name, loc)?;
        let max_anisotropy = params.float("maxanisotropy", 8.0)?;
        let filter = match params.string("filter")?.unwrap_or("bilinear") {
            "point" => TexelFilter::Point,
            "bilinear" => TexelFilter::Bilinear,
            "trilinear" => TexelFilter::Trilinear,
            "ewa" => TexelFilter::Ewa { max_anisotropy },
            other => {
                let p = params.find("filter").expect("given");
                return Err(p.error(format!(
                    "unknown filter \"{other}\" (point, bilinear, trilinear or ewa)"
                )));
            }
        };
        let wrap = match params.string("wrap")?.unwrap_or("repeat") {
            "repeat" => WrapMode::Repeat,
            "black" => WrapMode::Black,
            "clamp" => WrapMode::Clamp,
            other => {
                let p = params.find("wrap").expect("given");
                return Err(p.error(format!(
                    "wrap \"{other}\" is not supported (repeat, black or clamp)"
                )));
            }
        };
        let given = params.string("encoding")?.map(str::to_string);
        let encoding = match (format, given.as_deref()) {
            (ImageFormat::Png, None) => default_encoding(format),
            (ImageFormat::Png, Some(e)) => parse_encoding(e).ok_or_else(|| {
                params.find("encoding").expect("given").error(format!(
                    "unknown encoding \"{e}\" (sRGB, linear or \"gamma G\")"
                ))
            })?,
            (f, e) if f.always_srgb() => {
                if e.is_some_and(|e| parse_encoding(e) != Some(ColorEncoding::Srgb)) {
                    self.warn(loc, format!("imagemap \"{name}\": a {} is read as sRGB, whatever \"encoding\" says (as in pbrt-v4)", f.name()));
                }
                ColorEncoding::Srgb
            }
            _ => default_encoding(format),
        };
        let m = self.mapping_2d(params, loc)?;
        Ok(ImageTextureDesc {
            wrap,
            filter,
            scale: self.finite(params, "scale", 1.0)?,
            invert: params.bool("invert", false)?,
            float: is_float,
            uscale: m.uscale,
            vscale: m.vscale,
            udelta: m.udelta,
            vdelta: m.vdelta,
            projection: m.projection,
            ..ImageTextureDesc::new(asset, encoding)
        })
    }
}

/// What a file's integer texels are read as when the scene does not say: sRGB (PNG,
/// JPEG); float files are linear.
fn default_encoding(format: ImageFormat) -> ColorEncoding {
    if format.is_float() {
        ColorEncoding::Linear
    } else {
        ColorEncoding::Srgb
    }
}

/// pbrt-v4's encoding names: `sRGB`, `linear`, `gamma G`.
fn parse_encoding(s: &str) -> Option<ColorEncoding> {
    match s {
        "sRGB" | "srgb" => Some(ColorEncoding::Srgb),
        "linear" => Some(ColorEncoding::Linear),
        _ => {
            let g: f32 = s.strip_prefix("gamma ")?.trim().parse().ok()?;
            (g.is_finite() && g > 0.0).then_some(ColorEncoding::Gamma(g))
        }
    }
}
