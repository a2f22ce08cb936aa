//! Image maps: a file's texels as decoded ([`ImageData`]), and as a built lookup table
//! ([`ImageMap`], what a worker samples).
//!
//! An [`ImageData`] holds the file's texels as stored (8- or 16-bit encoded values, or
//! linear floats), top row first, whatever encoding a texture will read them in.
//! [`ImageMap::build`] decodes the encoding once: 8-bit texels stay
//! bytes, read through a 256-entry table (a 4K × 4K RGB map stays 48 MB), wider ones
//! become linear floats. Lookups follow pbrt-v4's `Image`: texel `(x, y)` has its
//! centre at `((x + ½) / width, (y + ½) / height)` in image space, `(0, 0)` is the top
//! left corner, and coordinates outside `[0, 1)` wrap as the texture says.
//!
//! Pure data and arithmetic: no files (reading them is [`crate::parse`]'s) and no
//! knowledge of materials.

use serde::{Deserialize, Serialize};

use crate::description::{ColorEncoding, Rgb, TexelFilter, WrapMode};

/// Largest width or height of an image map (pbrt's largest power of two that a
/// `MIPMap` level index fits, and far beyond any texture a farm should ship).
pub const MAX_IMAGE_EDGE: u32 = 1 << 16;

/// Texels of an image map as stored in its file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Texels {
    /// 8-bit values in the texture's encoding (PNG, JPEG).
    U8(Vec<u8>),
    /// 16-bit values in the texture's encoding (16-bit PNG).
    U16(Vec<u16>),
    /// Linear values (EXR, PFM).
    F32(Vec<f32>),
}

impl Texels {
    fn len(&self) -> usize {
        match self {
            Texels::U8(v) => v.len(),
            Texels::U16(v) => v.len(),
            Texels::F32(v) => v.len(),
        }
    }
}

/// A texture image's texels, decoded from its file ([`super::ImageFile`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageData {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// 1 (grey) or 3 (RGB), interleaved.
    pub channels: u8,
    /// `width × height × channels` values, row-major, top row first.
    pub texels: Texels,
}

impl ImageData {
    /// Whether the fields agree: edges in `1..=MAX_IMAGE_EDGE`, 1 or 3 channels, as many
    /// values as texels × channels, and (floats) every value finite.
    pub fn check(&self) -> Result<(), String> {
        let edge_ok = |e: u32| (1..=MAX_IMAGE_EDGE).contains(&e);
        if !edge_ok(self.width) || !edge_ok(self.height) {
            return Err(format!(
                "image {}×{}: each edge must be 1 to {MAX_IMAGE_EDGE} texels",
                self.width, self.height
            ));
        }
        if !matches!(self.channels, 1 | 3) {
            return Err(format!(
                "image has {} channels (1 or 3 expected)",
                self.channels
            ));
        }
        let expected = self.width as u64 * self.height as u64 * self.channels as u64;
        if self.texels.len() as u64 != expected {
            return Err(format!(
                "image {}×{}×{} holds {} values, expected {expected}",
                self.width,
                self.height,
                self.channels,
                self.texels.len()
            ));
        }
        if let Texels::F32(v) = &self.texels
            && let Some(i) = v.iter().position(|x| !x.is_finite())
        {
            return Err(format!("image value {i} is {}, not finite", v[i]));
        }
        Ok(())
    }
}

/// Linear value of an encoded one in `[0, 1]`.
pub fn decode_value(encoding: ColorEncoding, v: f32) -> f32 {
    match encoding {
        ColorEncoding::Linear => v,
        ColorEncoding::Srgb => {
            if v <= 0.04045 {
                v / 12.92
            } else {
                ((v + 0.055) / 1.055).powf(2.4)
            }
        }
        ColorEncoding::Gamma(g) => v.powf(g),
    }
}

/// Built texels: bytes with their decoding table, or linear floats.
#[derive(Clone, Debug)]
enum Stored {
    U8 {
        texels: Vec<u8>,
        table: Box<[f32; 256]>,
    },
    F32(Vec<f32>),
}

/// An image map ready for lookups.
#[derive(Clone, Debug)]
pub struct ImageMap {
    width: u32,
    height: u32,
    channels: u8,
    stored: Stored,
}

impl ImageMap {
    /// Decodes `data`'s texels read in `encoding` (which floats ignore).
    pub fn build(data: &ImageData, encoding: ColorEncoding) -> Self {
        let stored = match &data.texels {
            Texels::U8(v) => {
                let mut table = Box::new([0.0f32; 256]);
                for (i, t) in table.iter_mut().enumerate() {
                    *t = decode_value(encoding, i as f32 / 255.0);
                }
                Stored::U8 {
                    texels: v.clone(),
                    table,
                }
            }
            Texels::U16(v) => Stored::F32(
                v.iter()
                    .map(|&x| decode_value(encoding, x as f32 / 65535.0))
                    .collect(),
            ),
            Texels::F32(v) => Stored::F32(v.clone()),
        };
        Self {
            width: data.width,
            height: data.height,
            channels: data.channels,
            stored,
        }
    }

    /// A map of linear `texels` (`width × height × channels`, as [`ImageData`]'s).
    pub(super) fn from_linear(width: u32, height: u32, channels: u8, texels: Vec<f32>) -> Self {
        debug_assert_eq!(
            texels.len(),
            width as usize * height as usize * channels as usize
        );
        Self {
            width,
            height,
            channels,
            stored: Stored::F32(texels),
        }
    }

    /// Every texel's linear RGB (grey on every channel), row-major from the top row: what
    /// an environment map is built from.
    pub fn rgb_texels(&self) -> Vec<Rgb> {
        let (w, h) = (self.width as i64, self.height as i64);
        (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| self.texel_at(x, y, WrapMode::Clamp))
            .collect()
    }

    /// Width, height and channels.
    pub(super) fn size(&self) -> (u32, u32, u8) {
        (self.width, self.height, self.channels)
    }

    /// Every texel's linear values, as [`ImageMap::from_linear`] takes them.
    pub(super) fn linear_texels(&self) -> Vec<f32> {
        match &self.stored {
            Stored::U8 { texels, table } => texels.iter().map(|&v| table[v as usize]).collect(),
            Stored::F32(v) => v.clone(),
        }
    }

    /// The value of texel `(x, y)` (which may lie outside the image) under `wrap`:
    /// RGB, grey images on every channel.
    pub(super) fn texel_at(&self, x: i64, y: i64, wrap: WrapMode) -> Rgb {
        let (w, h) = (self.width as i64, self.height as i64);
        let (x, y) = match wrap {
            WrapMode::Repeat => (x.rem_euclid(w), y.rem_euclid(h)),
            WrapMode::Clamp => (x.clamp(0, w - 1), y.clamp(0, h - 1)),
            WrapMode::Black => {
                if !(0..w).contains(&x) || !(0..h).contains(&y) {
                    return Rgb::ZERO;
                }
                (x, y)
            }
        };
        let c = self.channels as usize;
        let i = (y as usize * self.width as usize + x as usize) * c;
        let get = |k: usize| match &self.stored {
            Stored::U8 { texels, table } => table[texels[i + k] as usize],
            Stored::F32(v) => v[i + k],
        };
        if c == 1 {
            Rgb::splat(get(0))
        } else {
            Rgb::new(get(0), get(1), get(2))
        }
    }

    /// The value at image-space `(s, t)` (`t` down from the top), point-sampled or
    /// bilinearly interpolated between the four nearest texel centres.
    pub fn lookup(&self, s: f32, t: f32, filter: TexelFilter, wrap: WrapMode) -> Rgb {
        // Beyond 2^40 texels f32 holds no fraction to interpolate and every wrap mode
        // still maps a clamped coordinate inside the image: no overflow from a wild uv.
        const FAR: f32 = (1u64 << 40) as f32;
        let x = (s * self.width as f32 - 0.5).clamp(-FAR, FAR);
        let y = (t * self.height as f32 - 0.5).clamp(-FAR, FAR);
        if x.is_nan() || y.is_nan() {
            return Rgb::ZERO;
        }
        match filter {
            TexelFilter::Point => self.texel_at(x.round() as i64, y.round() as i64, wrap),
            // The MIP-mapped filters read their levels so ([`super::mipmap`]).
            TexelFilter::Bilinear | TexelFilter::Trilinear | TexelFilter::Ewa { .. } => {
                let (x0, y0) = (x.floor(), y.floor());
                let (dx, dy) = (x - x0, y - y0);
                let (xi, yi) = (x0 as i64, y0 as i64);
                (self.texel_at(xi, yi, wrap) * (1.0 - dx) + self.texel_at(xi + 1, yi, wrap) * dx)
                    * (1.0 - dy)
                    + (self.texel_at(xi, yi + 1, wrap) * (1.0 - dx)
                        + self.texel_at(xi + 1, yi + 1, wrap) * dx)
                        * dy
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 2×2 grey floats: top row 0, 1; bottom row 2, 3.
    fn grey_2x2() -> ImageMap {
        let data = ImageData {
            width: 2,
            height: 2,
            channels: 1,
            texels: Texels::F32(vec![0.0, 1.0, 2.0, 3.0]),
        };
        data.check().unwrap();
        ImageMap::build(&data, ColorEncoding::Linear)
    }

    #[test]
    fn texel_centres_return_their_texels_and_midpoints_the_average() {
        let m = grey_2x2();
        let at = |s, t| m.lookup(s, t, TexelFilter::Bilinear, WrapMode::Clamp).x;
        assert_eq!(at(0.25, 0.25), 0.0);
        assert_eq!(at(0.75, 0.25), 1.0);
        assert_eq!(at(0.25, 0.75), 2.0);
        assert_eq!(at(0.75, 0.75), 3.0);
        assert_eq!(at(0.5, 0.5), 1.5);
        assert_eq!(at(0.5, 0.25), 0.5);
        // Beyond the outer centres clamp holds the edge texels.
        assert_eq!(at(0.0, 0.0), 0.0);
        assert_eq!(at(1.0, 1.0), 3.0);
    }

    #[test]
    fn wrap_modes_differ_only_outside_the_image() {
        let m = grey_2x2();
        let at = |s, t, w| m.lookup(s, t, TexelFilter::Point, w).x;
        for w in [WrapMode::Repeat, WrapMode::Clamp, WrapMode::Black] {
            assert_eq!(at(0.75, 0.75, w), 3.0);
        }
        // One period to the left of texel (1, 0).
        assert_eq!(at(-0.25, 0.25, WrapMode::Repeat), 1.0);
        assert_eq!(at(-0.25, 0.25, WrapMode::Clamp), 0.0);
        assert_eq!(at(-0.25, 0.25, WrapMode::Black), 0.0);
        assert_eq!(at(1.25, 0.75, WrapMode::Black), 0.0);
        assert_eq!(at(1.25, 0.75, WrapMode::Repeat), 2.0);
        // Bilinear across the seam: repeat blends the far edge in, black blends in zero.
        let b = |w| m.lookup(0.0, 0.25, TexelFilter::Bilinear, w).x;
        assert_eq!(b(WrapMode::Repeat), 0.5);
        assert_eq!(b(WrapMode::Black), 0.0);
        assert_eq!(
            m.lookup(1.0, 0.25, TexelFilter::Bilinear, WrapMode::Black)
                .x,
            0.5
        );
    }

    #[test]
    fn wild_coordinates_give_a_finite_value() {
        let m = grey_2x2();
        for (s, t) in [(1e30, -1e30), (f32::NAN, 0.5), (f32::INFINITY, 0.5)] {
            for w in [WrapMode::Repeat, WrapMode::Clamp, WrapMode::Black] {
                for f in [TexelFilter::Point, TexelFilter::Bilinear] {
                    assert!(m.lookup(s, t, f, w).is_finite(), "{s} {t} {w:?} {f:?}");
                }
            }
        }
    }

    #[test]
    fn bytes_decode_through_the_encoding() {
        let data = ImageData {
            width: 3,
            height: 1,
            channels: 1,
            texels: Texels::U8(vec![0, 128, 255]),
        };
        let srgb = ImageMap::build(&data, ColorEncoding::Srgb);
        let at = |m: &ImageMap, s| m.lookup(s, 0.5, TexelFilter::Point, WrapMode::Clamp).x;
        assert_eq!(at(&srgb, 0.1), 0.0);
        // sRGB 128/255 is 0.2158605 linear.
        assert!((at(&srgb, 0.5) - 0.215_860_5).abs() < 1e-6);
        assert_eq!(at(&srgb, 0.9), 1.0);
        let linear = ImageMap::build(&data, ColorEncoding::Linear);
        assert_eq!(at(&linear, 0.5), 128.0 / 255.0);
        let gamma = ImageMap::build(&data, ColorEncoding::Gamma(2.2));
        assert!((at(&gamma, 0.5) - (128.0f32 / 255.0).powf(2.2)).abs() < 1e-6);
        // 16-bit texels go through the same curve.
        let wide = ImageData {
            texels: Texels::U16(vec![0, 32896, 65535]),
            ..data
        };
        let wide = ImageMap::build(&wide, ColorEncoding::Srgb);
        assert!((at(&wide, 0.5) - 0.215_860_5).abs() < 1e-6);
    }

    #[test]
    fn inconsistent_images_are_refused() {
        let ok = ImageData {
            width: 2,
            height: 1,
            channels: 3,
            texels: Texels::U8(vec![0; 6]),
        };
        assert!(ok.check().is_ok());
        let short = ImageData {
            texels: Texels::U8(vec![0; 5]),
            ..ok.clone()
        };
        assert!(
            short
                .check()
                .unwrap_err()
                .contains("holds 5 values, expected 6")
        );
        let two = ImageData {
            channels: 2,
            texels: Texels::U8(vec![0; 4]),
            ..ok.clone()
        };
        assert!(two.check().is_err());
        let empty = ImageData {
            width: 0,
            texels: Texels::U8(vec![]),
            ..ok.clone()
        };
        assert!(empty.check().is_err());
        let nan = ImageData {
            channels: 1,
            texels: Texels::F32(vec![0.5, f32::NAN]),
            ..ok
        };
        assert!(nan.check().unwrap_err().contains("not finite"));
    }
}
