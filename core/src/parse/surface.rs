//! Surface detail parameters: a shape's `alpha`, a material's `displacement` and
//! `normalmap`.
//!
//! Owns pbrt-v4's rules for them: `alpha` is a float or a float texture, and a constant
//! of 1 or more is no cutout at all; `displacement` is a float texture; `normalmap` names
//! an RGB image file, read linearly (whatever its format's usual encoding), wrapped by
//! repeating and looked up bilinearly at `(u, 1 − v)`, which is what a default `imagemap`
//! does, so the file travels as any image texture's does. A material with either becomes
//! a [`MaterialDesc::Bumped`] around the material itself. It must not evaluate anything.

use super::ParseError;
use super::directives::Builder;
use super::params::ParamList;
use crate::description::{
    ColorEncoding, FloatTexture, ImageTextureDesc, MaterialDesc, TextureDesc,
};

impl Builder {
    /// A shape's `"float alpha"` or `"texture alpha"`; `None` when it is opaque
    /// everywhere (absent, or a constant ≥ 1).
    pub(crate) fn shape_alpha(
        &mut self,
        params: &ParamList,
    ) -> Result<Option<FloatTexture>, ParseError> {
        if !params.has("alpha") {
            return Ok(None);
        }
        match self.material_float(params, "alpha", 1.0)? {
            FloatTexture::Constant(a) if a.is_nan() => Err(params
                .find("alpha")
                .expect("given")
                .error("alpha must be a number, found NaN")),
            FloatTexture::Constant(a) if a >= 1.0 => Ok(None),
            t => Ok(Some(t)),
        }
    }

    /// Material `inner` (just pushed) with the `displacement` and `normalmap` of its
    /// parameters: `inner` itself when it has neither, else the index of a
    /// [`MaterialDesc::Bumped`] around it.
    pub(crate) fn with_surface_detail(
        &mut self,
        inner: u32,
        params: &ParamList,
    ) -> Result<u32, ParseError> {
        let displacement = if params.has("displacement") {
            Some(self.material_float(params, "displacement", 0.0)?)
        } else {
            None
        };
        let normal_map = match params.string("normalmap")? {
            Some(name) if !name.is_empty() => {
                let name = name.to_string();
                let p = params.find("normalmap").expect("given");
                let (asset, _) = self.image_asset_for("normalmap", &name, &p.loc)?;
                let channels = self.image_channels(asset);
                if channels != Some(3) {
                    return Err(p.error(format!(
                        "normalmap \"{name}\": the image must have R, G and B channels (it has {})",
                        channels.map_or("none".to_string(), |c| c.to_string())
                    )));
                }
                self.textures.push(TextureDesc::Image(ImageTextureDesc::new(
                    asset,
                    ColorEncoding::Linear,
                )));
                Some((self.textures.len() - 1) as u32)
            }
            _ => None,
        };
        if displacement.is_none() && normal_map.is_none() {
            return Ok(inner);
        }
        self.materials.push(MaterialDesc::Bumped {
            material: inner,
            // pbrt-v4 reads the normal map and never the displacement when both are given.
            displacement: if normal_map.is_some() {
                None
            } else {
                displacement
            },
            normal_map,
        });
        Ok((self.materials.len() - 1) as u32)
    }

    /// Channels of the image asset `id` (from its header), `None` if it cannot be read.
    fn image_channels(&self, id: crate::description::AssetId) -> Option<u8> {
        let bytes = self.assets.get(&id)?;
        let file = crate::texture::ImageFile::from_asset(bytes).ok()?;
        file.header().ok().map(|h| h.channels)
    }
}
