//! The PNG preview: a [`Film`]'s resolved values as clamped 8-bit sRGB.

use std::fs::File;
use std::io::{BufWriter, Write as _};
use std::path::Path;

use super::{FilmRows, ImageError, MAX_BAND_ROWS};
use crate::film::Film;

/// Writes an 8-bit RGB PNG of `film` for eyeballing, not for measuring.
///
/// Each linear channel value `v` (exposure 1: no scaling) is clamped to `[0, 1]`
/// (NaN becomes 0), encoded with the sRGB transfer function (`12.92·v` up to
/// 0.0031308, else `1.055·v^(1/2.4) − 0.055`) and quantised as `⌊255·s + 0.5⌋`.
/// The file carries an sRGB chunk. Linear 0.5 becomes 188.
pub fn write_png(path: &Path, film: &Film) -> Result<(), ImageError> {
    write_png_rows(path, &mut &*film)
}

/// Writes the film `rows` reads as [`write_png`] does, a band of rows at a time.
pub fn write_png_rows(path: &Path, rows: &mut dyn FilmRows) -> Result<(), ImageError> {
    let (width, height) = (rows.width(), rows.height());
    let png_err = |source| ImageError::Png {
        path: path.to_owned(),
        source,
    };
    let io_err = |source| ImageError::Io {
        path: path.to_owned(),
        source,
    };
    let mut writer = encoder(path, width, height)?
        .write_header()
        .map_err(png_err)?;
    let mut stream = writer.stream_writer().map_err(png_err)?;
    let mut band = Vec::new();
    let mut bytes = Vec::new();
    for y0 in (0..height).step_by(MAX_BAND_ROWS as usize) {
        let y1 = (y0 + MAX_BAND_ROWS).min(height);
        rows.read_rows(y0, y1, &mut band).map_err(io_err)?;
        bytes.clear();
        bytes.extend(
            band.iter()
                .flat_map(|p| p.value().map(|v| srgb_byte(v as f32))),
        );
        stream.write_all(&bytes).map_err(io_err)?;
    }
    stream.finish().map_err(png_err)?;
    writer.finish().map_err(png_err)
}

/// An 8-bit sRGB RGB encoder writing `path`.
fn encoder(
    path: &Path,
    width: u32,
    height: u32,
) -> Result<png::Encoder<'static, BufWriter<File>>, ImageError> {
    let file = File::create(path).map_err(|source| ImageError::Io {
        path: path.to_owned(),
        source,
    })?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    Ok(encoder)
}

/// Writes 8-bit sRGB bytes (`3 × width × height`, row-major) as a PNG: for charts and
/// maps that are already colours, not radiance.
pub fn write_png_rgb8(
    path: &Path,
    width: u32,
    height: u32,
    bytes: &[u8],
) -> Result<(), ImageError> {
    let png_err = |source| ImageError::Png {
        path: path.to_owned(),
        source,
    };
    let mut writer = encoder(path, width, height)?
        .write_header()
        .map_err(png_err)?;
    writer.write_image_data(bytes).map_err(png_err)?;
    writer.finish().map_err(png_err)
}

/// Linear value → 8-bit sRGB code, as documented on [`write_png`].
fn srgb_byte(v: f32) -> u8 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) } as f64;
    let s = if v <= 0.0031308 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5).floor() as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::{Bucket, PixelBlock, Rect, SampleRange};

    #[test]
    fn srgb_transfer_hits_known_codes() {
        assert_eq!(srgb_byte(0.0), 0);
        assert_eq!(srgb_byte(0.5), 188);
        assert_eq!(srgb_byte(0.18), 118);
        assert_eq!(srgb_byte(1.0), 255);
        assert_eq!(srgb_byte(7.0), 255);
        assert_eq!(srgb_byte(-1.0), 0);
        assert_eq!(srgb_byte(f32::NAN), 0);
    }

    #[test]
    fn png_has_film_size_and_known_pixel() {
        let (w, h) = (5, 3);
        let mut block = PixelBlock::new(Bucket {
            rect: Rect::full(w, h),
            samples: SampleRange::all(1),
        });
        block.pixel_mut(2, 1).add_sample([0.5, 1.0, 0.0], 1.0);
        let mut film = Film::new(w, h);
        film.merge(&block).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("preview.png");
        write_png(&path, &film).unwrap();

        let decoder = png::Decoder::new(std::io::BufReader::new(File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (w, h));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        let at = |x: usize, y: usize| &buf[(y * w as usize + x) * 3..][..3];
        assert_eq!(at(2, 1), [188, 255, 0]);
        assert_eq!(at(0, 0), [0, 0, 0]);
    }

    #[test]
    fn unwritable_path_is_an_error_naming_it() {
        let err = write_png(Path::new("/nonexistent-dir/x.png"), &Film::new(1, 1)).unwrap_err();
        assert!(err.to_string().contains("/nonexistent-dir/x.png"), "{err}");
    }
}
