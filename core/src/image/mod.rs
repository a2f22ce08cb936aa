//! Images out of and into the renderer: EXR output with per-pixel statistics, a PNG
//! preview, EXR input of references, and [`RgbImage`], the plain linear-RGB raster that
//! [`crate::metrics`] compares.
//!
//! This module owns file formats and resampling of finished images. It must not know
//! how pixels were rendered, and it never changes a [`Film`]: it only reads resolved
//! values out of it.
//!
//! - [`write_exr`] / [`ExrMeta`]: RGBA + `variance.{R,G,B}`, `spp`, `time` channels, text attributes.
//! - [`write_png`]: clamped sRGB 8-bit preview.
//! - [`FilmRows`]: a film read a band of rows at a time, which both writers take
//!   ([`write_exr_rows`], [`write_png_rows`]): an image larger than memory is written
//!   without ever being whole in it.
//! - [`read_exr_rgb`]: the first RGB(A) layer of any EXR as linear f32.
//! - [`read_exr_channel`]: one named channel (`time`, `spp`) as f32.
//! - [`read_exr_attributes`]: the text attributes (e.g. `rayfarm.estimated_rel_mse`).

mod exr;
mod png;

use std::path::PathBuf;

use thiserror::Error;

use crate::film::{Film, PixelSums};

pub use self::exr::{
    ESTIMATED_REL_ERROR_95, ESTIMATED_REL_MSE, ESTIMATED_UNKNOWN_PIXELS, ExrMeta, ExrWindow,
    attribute, estimate_from_attributes, read_exr_attributes, read_exr_channel, read_exr_rgb,
    read_exr_rgb_from, write_exr, write_exr_rows,
};
pub use self::png::{write_png, write_png_rgb8, write_png_rows};

/// A film read in bands of rows, top to bottom: what the image writers take, so that a
/// film held in tiles on disk is written without being assembled in memory.
pub trait FilmRows {
    /// Width in pixels.
    fn width(&self) -> u32;
    /// Height in pixels.
    fn height(&self) -> u32;
    /// Rows `[y0, y1)`, row-major, into `out` (replacing what it held). Writers ask for
    /// consecutive bands, top to bottom, each at most [`MAX_BAND_ROWS`] rows.
    fn read_rows(&mut self, y0: u32, y1: u32, out: &mut Vec<PixelSums>) -> std::io::Result<()>;
}

/// The most rows a writer asks [`FilmRows::read_rows`] for at once.
pub const MAX_BAND_ROWS: u32 = 16;

impl FilmRows for &Film {
    fn width(&self) -> u32 {
        Film::width(self)
    }

    fn height(&self) -> u32 {
        Film::height(self)
    }

    fn read_rows(&mut self, y0: u32, y1: u32, out: &mut Vec<PixelSums>) -> std::io::Result<()> {
        let w = Film::width(self) as usize;
        out.clear();
        out.extend_from_slice(&self.pixels()[y0 as usize * w..y1 as usize * w]);
        Ok(())
    }
}

/// Why an image could not be written, read or resampled.
#[derive(Debug, Error)]
pub enum ImageError {
    /// The EXR library refused to read or write the file.
    #[error("{}: {source}", path.display())]
    Exr {
        /// The file.
        path: PathBuf,
        /// What the EXR library reported.
        source: ::exr::error::Error,
    },
    /// The PNG encoder failed.
    #[error("{}: {source}", path.display())]
    Png {
        /// The file.
        path: PathBuf,
        /// What the PNG library reported.
        source: ::png::EncodingError,
    },
    /// Creating or writing the file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The EXR has no channel of that name.
    #[error("{}: no channel named {channel:?}", path.display())]
    MissingChannel {
        /// The file.
        path: PathBuf,
        /// The channel asked for.
        channel: String,
    },
    /// An [`ExrMeta`] attribute cannot be stored.
    #[error("{}: attribute {name:?}: {reason}", path.display())]
    Attribute {
        /// The file being written.
        path: PathBuf,
        /// The attribute's name.
        name: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The source size is not an integer multiple of the target size.
    #[error(
        "cannot box-downsample {from_width}×{from_height} to {to_width}×{to_height}: \
         the source must be a positive integer multiple of the target in each axis"
    )]
    NotMultiple {
        /// Source width.
        from_width: u32,
        /// Source height.
        from_height: u32,
        /// Requested width.
        to_width: u32,
        /// Requested height.
        to_height: u32,
    },
    /// Two images that must have the same size do not.
    #[error(
        "size mismatch: test image is {test_width}×{test_height}, reference is {ref_width}×{ref_height}"
    )]
    SizeMismatch {
        /// Test image width.
        test_width: u32,
        /// Test image height.
        test_height: u32,
        /// Reference width.
        ref_width: u32,
        /// Reference height.
        ref_height: u32,
    },
    /// An [`RgbImage`] whose `data` does not hold `width × height` pixels.
    #[error("image claims {width}×{height} pixels but holds {len}")]
    BadShape {
        /// Claimed width.
        width: u32,
        /// Claimed height.
        height: u32,
        /// Pixels actually present.
        len: usize,
    },
}

/// A linear-RGB raster: what references are read into and what metrics compare.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height` pixels, row-major, top row first; linear RGB.
    pub data: Vec<[f32; 3]>,
}

impl RgbImage {
    /// The film's resolved values ([`crate::PixelSums::value`]) rounded to f32.
    pub fn from_film(film: &Film) -> Self {
        Self {
            width: film.width(),
            height: film.height(),
            data: film
                .pixels()
                .iter()
                .map(|p| p.value().map(|v| v as f32))
                .collect(),
        }
    }

    /// Fails unless `data` holds exactly `width × height` pixels.
    pub fn check_shape(&self) -> Result<(), ImageError> {
        if self.data.len() as u64 == self.width as u64 * self.height as u64 {
            Ok(())
        } else {
            Err(ImageError::BadShape {
                width: self.width,
                height: self.height,
                len: self.data.len(),
            })
        }
    }

    /// Averages each `kx × ky` block into one pixel, where `kx = width / w` and
    /// `ky = height / h` must be whole numbers (and `w`, `h` positive). Sums in f64.
    pub fn box_downsample(&self, w: u32, h: u32) -> Result<Self, ImageError> {
        self.check_shape()?;
        if w == 0 || h == 0 || !self.width.is_multiple_of(w) || !self.height.is_multiple_of(h) {
            return Err(ImageError::NotMultiple {
                from_width: self.width,
                from_height: self.height,
                to_width: w,
                to_height: h,
            });
        }
        let (kx, ky) = ((self.width / w) as usize, (self.height / h) as usize);
        let src_w = self.width as usize;
        let inv = 1.0 / (kx * ky) as f64;
        let mut data = Vec::with_capacity(w as usize * h as usize);
        for ty in 0..h as usize {
            for tx in 0..w as usize {
                let mut s = [0.0f64; 3];
                for y in ty * ky..(ty + 1) * ky {
                    for p in &self.data[y * src_w + tx * kx..y * src_w + (tx + 1) * kx] {
                        for c in 0..3 {
                            s[c] += p[c] as f64;
                        }
                    }
                }
                data.push(s.map(|v| (v * inv) as f32));
            }
        }
        Ok(Self {
            width: w,
            height: h,
            data,
        })
    }

    /// Mean of each channel over all pixels, in f64 (zero for an empty image). Non-finite
    /// values propagate; [`crate::metrics::compare`] zeroes them instead.
    pub fn mean(&self) -> [f64; 3] {
        let mut s = [0.0f64; 3];
        for p in &self.data {
            for c in 0..3 {
                s[c] += p[c] as f64;
            }
        }
        s.map(|v| v / self.data.len().max(1) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::{Bucket, PixelBlock, Rect, SampleRange};

    fn ramp(w: u32, h: u32) -> RgbImage {
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                [x, y, x + 10.0 * y]
            })
            .collect();
        RgbImage {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn box_downsample_averages_each_block_exactly() {
        // 4×2 → 2×1: blocks are x∈{0,1} and x∈{2,3} over y∈{0,1}.
        let d = ramp(4, 2).box_downsample(2, 1).unwrap();
        assert_eq!((d.width, d.height), (2, 1));
        assert_eq!(d.data, vec![[0.5, 0.5, 5.5], [2.5, 0.5, 7.5]]);
        // Identity when the sizes agree.
        assert_eq!(ramp(3, 5).box_downsample(3, 5).unwrap(), ramp(3, 5));
    }

    #[test]
    fn box_downsample_refuses_non_multiples_naming_both_sizes() {
        let err = ramp(6, 4).box_downsample(4, 2).unwrap_err();
        assert!(matches!(err, ImageError::NotMultiple { .. }));
        let msg = err.to_string();
        assert!(msg.contains("6×4") && msg.contains("4×2"), "{msg}");
        assert!(ramp(6, 4).box_downsample(0, 2).is_err());
        let mut bad = ramp(2, 2);
        bad.data.pop();
        assert!(matches!(
            bad.box_downsample(1, 1),
            Err(ImageError::BadShape { len: 3, .. })
        ));
    }

    #[test]
    fn mean_and_from_film_agree_with_film() {
        let mut block = PixelBlock::new(Bucket {
            rect: Rect::full(3, 2),
            samples: SampleRange::all(2),
        });
        for (i, p) in block.pixels.iter_mut().enumerate() {
            p.add_sample([i as f32, 0.25, 2.0], 1.0);
            p.add_sample([i as f32 + 1.0, 0.75, 2.0], 1.0);
        }
        let mut film = Film::new(3, 2);
        film.merge(&block).unwrap();
        let img = RgbImage::from_film(&film);
        assert_eq!(img.data[4], [4.5, 0.5, 2.0]);
        assert_eq!(img.mean(), film.mean_rgb());
        assert_eq!(img.mean(), [3.0, 0.5, 2.0]);
    }
}
