//! Building a scene's textures: each image asset decoded once, built once per encoding
//! it is read in, and its MIP pyramid once per encoding and wrap mode when a texture
//! filters over a footprint. It must not evaluate textures ([`crate::texture`] does).

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::sync::Arc;

use super::BuildError;
use crate::description::{AssetId, AssetStore, TextureDesc};
use crate::texture::{ImageData, ImageFile, ImageMap, MipMap, Texture};

/// Builds the textures (checked by [`crate::texture::check_references`]), decoding each
/// image asset once per encoding it is read in.
pub(super) fn build_textures(
    descs: &[TextureDesc],
    assets: &AssetStore,
    world_from_render: glam::Mat4,
) -> Result<Vec<Texture>, BuildError> {
    let mut maps: HashMap<(AssetId, [u32; 2]), Arc<ImageMap>> = HashMap::new();
    // Pyramids also depend on the wrap mode (the resizing reads beyond the edges).
    let mut mips: HashMap<_, Arc<MipMap>> = HashMap::new();
    let mut data: HashMap<AssetId, ImageData> = HashMap::new();
    let bad = |id, texture, reason| BuildError::BadImage {
        id,
        texture,
        reason,
    };
    descs
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let TextureDesc::Image(image) = d else {
                return Ok(Texture::Plain(crate::texture::from_render(
                    d,
                    world_from_render,
                )));
            };
            let id = image.asset;
            let texels = match data.entry(id) {
                Entry::Occupied(e) => e.into_mut(),
                Entry::Vacant(v) => {
                    let bytes = assets.get(&id).ok_or(BuildError::MissingImage(id, i))?;
                    let file = ImageFile::from_asset(bytes).map_err(|r| bad(id, i, r))?;
                    v.insert(file.decode().map_err(|r| bad(id, i, r))?.data)
                }
            };
            let key = (id, encoding_key(image.encoding));
            let map = maps
                .entry(key)
                .or_insert_with(|| Arc::new(ImageMap::build(texels, image.encoding)))
                .clone();
            let mip = image.filter.needs_footprint().then(|| {
                mips.entry((key, image.wrap as u8))
                    .or_insert_with(|| Arc::new(MipMap::build(&map, image.wrap)))
                    .clone()
            });
            let TextureDesc::Image(desc) = crate::texture::from_render(d, world_from_render) else {
                unreachable!("an image stays an image")
            };
            Ok(Texture::Image { map, desc, mip })
        })
        .collect()
}

/// A hashable stand-in for an encoding (its variant and γ's bits).
fn encoding_key(e: crate::description::ColorEncoding) -> [u32; 2] {
    use crate::description::ColorEncoding::*;
    match e {
        Linear => [0, 0],
        Srgb => [1, 0],
        Gamma(g) => [2, g.to_bits()],
    }
}
