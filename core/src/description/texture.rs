//! Textures as described: constants or references ([`RgbTexture`], [`FloatTexture`]),
//! mappings, and the closed set of texture kinds with their parameters. Plain data, as
//! the rest of the description; evaluating them is [`crate::texture`]'s.

use glam::{Mat4, Vec3};
use serde::{Deserialize, Serialize};

use super::{AssetId, Rgb};

/// A colour or a texture reference.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum RgbTexture {
    /// A constant.
    Constant(Rgb),
    /// Index into [`SceneDescription::textures`].
    Texture(u32),
}

/// A float value or a float texture reference (pbrt-v4's `FloatTexture` parameters:
/// roughness, amount, ...). A texture's value is its first channel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum FloatTexture {
    /// A constant.
    Constant(f32),
    /// Index into [`SceneDescription::textures`].
    Texture(u32),
}

impl From<f32> for FloatTexture {
    fn from(v: f32) -> Self {
        FloatTexture::Constant(v)
    }
}

impl FloatTexture {
    /// The constant, if it is one.
    pub fn constant(&self) -> Option<f32> {
        match *self {
            FloatTexture::Constant(v) => Some(v),
            FloatTexture::Texture(_) => None,
        }
    }
}

/// How a 2D texture finds its `(s, t)` (pbrt-v4's `TextureMapping2D`), beside the
/// `uscale`, `vscale`, `udelta`, `vdelta` its texture holds. Projections read the
/// hit point in the texture's space: `texture_from_world` is the inverse of the CTM
/// at the `Texture` directive.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Projection {
    /// `uv`: `s = uscale·u + udelta`, `t = vscale·v + vdelta`.
    #[default]
    Uv,
    /// `spherical`: `s = θ/π`, `t = φ/2π` of the point about the texture origin.
    Spherical {
        /// Texture from world space.
        texture_from_world: Mat4,
    },
    /// `cylindrical`: `s = (π + atan2(y, x))/2π`, `t = z`.
    Cylindrical {
        /// Texture from world space.
        texture_from_world: Mat4,
    },
    /// `planar`: `s = udelta + p·v1`, `t = vdelta + p·v2`.
    Planar {
        /// Texture from world space.
        texture_from_world: Mat4,
        /// The s axis.
        v1: Vec3,
        /// The t axis.
        v2: Vec3,
    },
}

/// A 2D mapping with its scales and offsets (the textures added with the mappings).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mapping2D {
    /// Which mapping.
    pub projection: Projection,
    /// u scale (`uv` only).
    pub uscale: f32,
    /// v scale (`uv` only).
    pub vscale: f32,
    /// s offset (`uv`, `planar`).
    pub udelta: f32,
    /// t offset (`uv`, `planar`).
    pub vdelta: f32,
}

/// `Texture "name" "spectrum"|"float" "constant"|"checkerboard"|"imagemap"|"scale"|"mix"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum TextureDesc {
    /// A constant value.
    Constant(Rgb),
    /// 2D checkerboard in (u, v) with pbrt's `uscale`, `vscale`, `udelta`, `vdelta`.
    Checkerboard {
        /// Value where floor(u) + floor(v) is even.
        tex1: RgbTexture,
        /// Value where it is odd.
        tex2: RgbTexture,
        /// u scale.
        uscale: f32,
        /// v scale.
        vscale: f32,
        /// u offset.
        udelta: f32,
        /// v offset.
        vdelta: f32,
        /// A projection other than `uv`, if the texture gives one.
        #[serde(default)]
        projection: Projection,
    },
    /// `checkerboard` with `dimension` 3: cells of the point in texture space.
    Checkerboard3D {
        /// Value where floor(x) + floor(y) + floor(z) is even.
        tex1: RgbTexture,
        /// Value where it is odd.
        tex2: RgbTexture,
        /// Texture from world space.
        texture_from_world: Mat4,
    },
    /// `bilerp`: bilinear between four corner values over `(s, t)`.
    Bilerp {
        /// How `(s, t)` is found.
        mapping: Mapping2D,
        /// At (0, 0), (0, 1), (1, 0), (1, 1).
        v: [Rgb; 4],
    },
    /// `directionmix`: `|n·dir|·tex1 + (1 − |n·dir|)·tex2`, `n` the geometric normal.
    DirectionMix {
        /// Facing `dir`.
        tex1: RgbTexture,
        /// Perpendicular to it.
        tex2: RgbTexture,
        /// Unit direction in world space.
        dir: Vec3,
    },
    /// `dots`: polka dots on a noise-chosen subset of the unit cells of `(s, t)`.
    Dots {
        /// How `(s, t)` is found.
        mapping: Mapping2D,
        /// Value inside a dot.
        inside: RgbTexture,
        /// Value outside.
        outside: RgbTexture,
    },
    /// `fbm`, `wrinkled`, `windy`, `marble`: Perlin-noise textures of the point in
    /// texture space.
    Noise {
        /// Which one, with its parameters.
        kind: NoiseKind,
        /// Texture from world space.
        texture_from_world: Mat4,
    },
    /// `imagemap`: an image file, as an [`crate::texture::ImageFile`] asset.
    Image(ImageTextureDesc),
    /// `scale`: `tex` × `scale` (a float texture).
    Scale {
        /// The value scaled.
        tex: RgbTexture,
        /// The factor (a float texture: equal channels).
        scale: RgbTexture,
    },
    /// `mix`: `(1 − amount)·tex1 + amount·tex2`, `amount` a float texture.
    Mix {
        /// Where `amount` is 0.
        tex1: RgbTexture,
        /// Where `amount` is 1.
        tex2: RgbTexture,
        /// The blend (a float texture: equal channels).
        amount: RgbTexture,
    },
}

/// pbrt-v4's noise textures.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum NoiseKind {
    /// Fractional Brownian motion: `octaves` of noise, each `omega` (`roughness`) as strong.
    Fbm {
        /// Octaves.
        octaves: u32,
        /// Amplitude ratio of successive octaves.
        omega: f32,
    },
    /// Turbulence: fBm of the absolute value of noise.
    Wrinkled {
        /// Octaves.
        octaves: u32,
        /// Amplitude ratio of successive octaves.
        omega: f32,
    },
    /// Waves: a low-frequency fBm's magnitude times a higher one.
    Windy,
    /// Marble's colour spline of `y + variation·fBm`, a spectrum texture.
    Marble {
        /// Octaves.
        octaves: u32,
        /// Amplitude ratio of successive octaves.
        omega: f32,
        /// Factor on the point.
        scale: f32,
        /// Strength of the fBm perturbation.
        variation: f32,
    },
}

/// pbrt-v4's `imagemap` texture, with its `uv` mapping.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageTextureDesc {
    /// The image file ([`crate::texture::ImageFile`]'s canonical bytes).
    pub asset: AssetId,
    /// How its 8- and 16-bit texels encode linear values (floats are linear).
    pub encoding: ColorEncoding,
    /// What lies outside `[0, 1)²`.
    pub wrap: WrapMode,
    /// How texels are interpolated.
    pub filter: TexelFilter,
    /// Factor on the looked-up value.
    pub scale: f32,
    /// `1 − value` (after `scale`, clamped at 0).
    pub invert: bool,
    /// A float texture: the image's first channel, on every channel (pbrt-v4's
    /// `FloatImageTexture`).
    pub float: bool,
    /// u scale.
    pub uscale: f32,
    /// v scale.
    pub vscale: f32,
    /// u offset.
    pub udelta: f32,
    /// v offset.
    pub vdelta: f32,
    /// A projection other than `uv`, if the texture gives one.
    #[serde(default)]
    pub projection: Projection,
}

impl ImageTextureDesc {
    /// A spectrum texture of the image `asset`, read in `encoding`, with every other
    /// parameter at pbrt-v4's default: repeat, bilinear, scale 1, no inversion, the
    /// identity `uv` mapping.
    pub fn new(asset: AssetId, encoding: ColorEncoding) -> Self {
        Self {
            asset,
            encoding,
            wrap: WrapMode::Repeat,
            filter: TexelFilter::Bilinear,
            scale: 1.0,
            invert: false,
            float: false,
            uscale: 1.0,
            vscale: 1.0,
            udelta: 0.0,
            vdelta: 0.0,
            projection: Projection::Uv,
        }
    }
}

/// How an image's integer texels encode linear values (pbrt-v4's `ColorEncoding`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ColorEncoding {
    /// Value = texel / max.
    Linear,
    /// The sRGB curve.
    Srgb,
    /// Value = (texel / max)^γ.
    Gamma(f32),
}

/// pbrt-v4's `WrapMode` for lookups outside the image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WrapMode {
    /// Tile the image.
    Repeat,
    /// Zero outside.
    Black,
    /// The nearest edge texel.
    Clamp,
}

/// How an image map interpolates between texels. `Point` and `Bilinear` read the image
/// itself (pbrt-v4 reads them at the MIP level the footprint picks; rayfarm leaves the
/// filtering to the pixel's samples and computes no footprint for them); `Trilinear` and
/// `Ewa` filter over the footprint that the hit's approximate ray differentials give
/// ([`crate::differentials`], [`crate::texture::MipMap`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum TexelFilter {
    /// The nearest texel.
    Point,
    /// The four nearest texels, bilinearly weighted.
    Bilinear,
    /// Bilinear in the two MIP levels about the footprint's widest extent, blended.
    Trilinear,
    /// pbrt-v4's elliptically weighted average over the footprint.
    Ewa {
        /// Largest ratio of the ellipse's axes (`maxanisotropy`, default 8).
        max_anisotropy: f32,
    },
}

impl TexelFilter {
    /// Whether it filters over a footprint (needs ray differentials and a MIP map).
    pub fn needs_footprint(self) -> bool {
        matches!(self, TexelFilter::Trilinear | TexelFilter::Ewa { .. })
    }
}
