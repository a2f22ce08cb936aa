//! Texture image files as assets ([`ImageFile`]: the file's own bytes, which is what
//! travels, compressed as its author saved it) and their decoding into
//! [`ImageData`] (PNG, JPEG, OpenEXR, PFM here; TGA, Radiance HDR, QOI and BMP in
//! [`super::formats`]).
//!
//! Decoding keeps the texels as the file stores them (8- or 16-bit encoded values, or
//! floats) with one or three channels: an alpha channel is dropped (rayfarm has no
//! alpha textures) and grey-with-alpha reads as grey. Float texels that are NaN or
//! infinite read as 0 (and are counted, for the parser's warning). Which encoding
//! integer texels are in is the texture's business, except that JPEG, TGA, QOI and BMP
//! are sRGB whatever it says, as in pbrt-v4 (which reads them all through one decoder). The client and the master verify a file ([`ImageFile::verify`]:
//! its header first, then its texels row by row or block by block, never holding them
//! all) to refuse a bad one at submit; each worker decodes it whole to build. It must
//! not know about scene files.

use std::io::{BufReader, Cursor};

use serde::{Deserialize, Serialize};

use super::{ImageData, MAX_IMAGE_EDGE, Texels};

/// The kind of file an image came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ImageFormat {
    /// PNG: integer texels in the texture's `encoding` (default sRGB).
    Png,
    /// JPEG: 8-bit sRGB.
    Jpeg,
    /// OpenEXR: linear floats.
    Exr,
    /// Portable float map: linear floats.
    Pfm,
    /// Truevision TGA: 8-bit sRGB.
    Tga,
    /// Radiance RGBE (`.hdr`): linear floats.
    Hdr,
    /// Quite OK Image format: 8-bit sRGB.
    Qoi,
    /// Windows bitmap: 8-bit sRGB.
    Bmp,
}

impl ImageFormat {
    /// The format a file name's extension says, or why there is none.
    pub fn of_name(name: &str) -> Result<Self, String> {
        let ext = std::path::Path::new(name)
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        Ok(match ext.as_str() {
            "png" => ImageFormat::Png,
            "jpg" | "jpeg" => ImageFormat::Jpeg,
            "exr" => ImageFormat::Exr,
            "pfm" => ImageFormat::Pfm,
            "tga" => ImageFormat::Tga,
            "hdr" => ImageFormat::Hdr,
            "qoi" => ImageFormat::Qoi,
            "bmp" => ImageFormat::Bmp,
            other => {
                return Err(format!(
                    "the \".{other}\" image format is not supported (PNG, JPEG, EXR, PFM, TGA, HDR, QOI and BMP are)"
                ));
            }
        })
    }

    /// Whether its texels are linear floats (no encoding applies).
    pub fn is_float(self) -> bool {
        matches!(self, ImageFormat::Exr | ImageFormat::Pfm | ImageFormat::Hdr)
    }

    /// The format's usual name.
    pub fn name(self) -> &'static str {
        match self {
            ImageFormat::Png => "PNG",
            ImageFormat::Jpeg => "JPEG",
            ImageFormat::Exr => "OpenEXR",
            ImageFormat::Pfm => "PFM",
            ImageFormat::Tga => "TGA",
            ImageFormat::Hdr => "Radiance HDR",
            ImageFormat::Qoi => "QOI",
            ImageFormat::Bmp => "BMP",
        }
    }

    /// Whether pbrt-v4 reads its integer texels as sRGB whatever the texture's
    /// `encoding` says (the formats it reads through one general decoder).
    pub fn always_srgb(self) -> bool {
        matches!(
            self,
            ImageFormat::Jpeg | ImageFormat::Tga | ImageFormat::Qoi | ImageFormat::Bmp
        )
    }
}

/// An image file as an asset: its format and its bytes, unchanged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageFile {
    /// How to decode `bytes`.
    pub format: ImageFormat,
    /// The file's contents.
    pub bytes: Vec<u8>,
}

/// An image file decoded.
#[derive(Debug)]
pub struct Decoded {
    /// The texels.
    pub data: ImageData,
    /// Float texels that were NaN or infinite, read as 0.
    pub non_finite: usize,
}

/// An image file verified: what its header says, and how many float texels are NaN or
/// infinite (they read as 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Verified {
    /// The header, checked.
    pub header: Header,
    /// Float texels that were NaN or infinite.
    pub non_finite: usize,
}

/// Largest JPEG (or TGA, HDR, QOI, BMP) that [`ImageFile::verify`] decodes (bytes
/// decoded): their decoders have no row-by-row interface, so a larger one is verified by its headers only, and a
/// worker that cannot decode it fails the job (a 4K × 4K RGB map is 48 MiB).
pub const JPEG_VERIFY_BYTES: u64 = 64 << 20;

/// What an image file's header says, read without decoding its texels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Channels kept: 1 (grey) or 3 (RGB).
    pub channels: u8,
    /// Texels wider than 8 bits (16-bit PNG, floats): 4 bytes each once built.
    pub wide: bool,
}

impl Header {
    pub(super) fn new(width: u32, height: u32, stored_channels: usize, wide: bool) -> Self {
        Self {
            width,
            height,
            channels: if stored_channels >= 3 { 3 } else { 1 },
            wide,
        }
    }

    /// Bytes its texels take once built ([`super::ImageMap::build`]).
    pub fn built_bytes(&self) -> u64 {
        let per = if self.wide { 4 } else { 1 };
        self.width as u64 * self.height as u64 * self.channels as u64 * per
    }
}

impl ImageFile {
    /// The file's header (size and channels, checked), without decoding its texels: what
    /// a worker's memory estimate needs before it builds the scene.
    pub fn header(&self) -> Result<Header, String> {
        match self.format {
            ImageFormat::Png => png_reader(&self.bytes).map(|(_, h)| h),
            ImageFormat::Jpeg => jpeg_header(&self.bytes),
            ImageFormat::Exr => exr_header(&self.bytes),
            ImageFormat::Pfm => pfm_header(&self.bytes).map(|(h, _, _)| h),
            f @ (ImageFormat::Tga | ImageFormat::Hdr | ImageFormat::Qoi | ImageFormat::Bmp) => {
                super::formats::header(f, &self.bytes)
            }
        }
    }

    /// Canonical bytes (postcard), the ones [`crate::AssetId`] hashes.
    pub fn encode(&self) -> Vec<u8> {
        postcard::to_stdvec(self).expect("ImageFile always serialises")
    }

    /// Inverse of [`ImageFile::encode`] (the file itself is not decoded).
    pub fn from_asset(bytes: &[u8]) -> Result<Self, String> {
        postcard::from_bytes(bytes).map_err(|e| e.to_string())
    }

    /// Checks that the file decodes, without holding its texels: the header first (its
    /// size bounded before anything is allocated), then every row (PNG) or block
    /// (OpenEXR) in turn, dropped once read; a PFM is read in place, a JPEG decoded
    /// whole up to [`JPEG_VERIFY_BYTES`]. The client and the master call it; a worker
    /// decodes ([`ImageFile::decode`]).
    pub fn verify(&self) -> Result<Verified, String> {
        let (header, non_finite) = match self.format {
            ImageFormat::Png => (verify_png(&self.bytes)?, 0),
            ImageFormat::Jpeg => (verify_jpeg(&self.bytes)?, 0),
            ImageFormat::Exr => verify_exr(&self.bytes)?,
            ImageFormat::Pfm => verify_pfm(&self.bytes)?,
            f @ (ImageFormat::Tga | ImageFormat::Hdr | ImageFormat::Qoi | ImageFormat::Bmp) => {
                verify_whole(f, &self.bytes)?
            }
        };
        Ok(Verified { header, non_finite })
    }

    /// Decodes the file's texels.
    pub fn decode(&self) -> Result<Decoded, String> {
        let mut data = match self.format {
            ImageFormat::Png => read_png(&self.bytes)?,
            ImageFormat::Jpeg => read_jpeg(&self.bytes)?,
            ImageFormat::Exr => read_exr(&self.bytes)?,
            ImageFormat::Pfm => read_pfm(&self.bytes)?,
            f @ (ImageFormat::Tga | ImageFormat::Hdr | ImageFormat::Qoi | ImageFormat::Bmp) => {
                super::formats::read(f, &self.bytes)?
            }
        };
        let mut non_finite = 0;
        if let Texels::F32(v) = &mut data.texels {
            for x in v.iter_mut().filter(|x| !x.is_finite()) {
                *x = 0.0;
                non_finite += 1;
            }
        }
        data.check()?;
        Ok(Decoded { data, non_finite })
    }
}

/// Most values (texels × channels as stored in the file, alpha included) an image may
/// decode to: 2^30, a 16K × 16K RGBA map. Checked from the header, before anything is
/// allocated, so that a file of a few bytes cannot claim gigabytes.
pub const MAX_IMAGE_VALUES: u64 = 1 << 30;

/// Refuses a header's size: an empty edge, one beyond [`MAX_IMAGE_EDGE`], or more than
/// [`MAX_IMAGE_VALUES`] values over `channels` channels.
pub(super) fn check_edges(width: u32, height: u32, channels: usize) -> Result<(), String> {
    if width == 0 || height == 0 || width > MAX_IMAGE_EDGE || height > MAX_IMAGE_EDGE {
        return Err(format!(
            "{width}×{height}: each edge must be 1 to {MAX_IMAGE_EDGE} pixels"
        ));
    }
    let values = width as u64 * height as u64 * channels as u64;
    if values > MAX_IMAGE_VALUES {
        return Err(format!(
            "{width}×{height}×{channels}: more than {MAX_IMAGE_VALUES} values"
        ));
    }
    Ok(())
}

/// Keeps channels `keep` of every `stride` values (drops alpha).
pub(super) fn select<T: Copy>(v: &[T], stride: usize, keep: usize) -> Vec<T> {
    if stride == keep {
        return v.to_vec();
    }
    v.chunks_exact(stride)
        .flat_map(|px| px[..keep].iter().copied())
        .collect()
}

type PngReader<'a> = png::Reader<BufReader<Cursor<&'a [u8]>>>;

/// A PNG's reader past its header, which is checked.
fn png_reader(bytes: &[u8]) -> Result<(PngReader<'_>, Header), String> {
    let mut decoder = png::Decoder::new_with_limits(
        BufReader::new(Cursor::new(bytes)),
        png::Limits { bytes: 1 << 32 },
    );
    // Palettes and low-bit grey become 8-bit; 16-bit stays 16-bit.
    decoder.set_transformations(png::Transformations::EXPAND);
    let reader = decoder
        .read_info()
        .map_err(|e| format!("not a valid PNG: {e}"))?;
    let (width, height) = (reader.info().width, reader.info().height);
    let (color, depth) = reader.output_color_type();
    check_edges(width, height, color.samples())?;
    let header = Header::new(
        width,
        height,
        color.samples(),
        depth == png::BitDepth::Sixteen,
    );
    Ok((reader, header))
}

/// Decodes a PNG row by row (one row held at a time), to its end.
fn verify_png(bytes: &[u8]) -> Result<Header, String> {
    let (mut reader, header) = png_reader(bytes)?;
    let invalid = |e| format!("not a valid PNG: {e}");
    while reader.next_row().map_err(invalid)?.is_some() {}
    Ok(header)
}

fn read_png(bytes: &[u8]) -> Result<ImageData, String> {
    let (mut reader, header) = png_reader(bytes)?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| "PNG too large to decode".to_string())?;
    let mut buf = vec![0; size];
    let frame = reader
        .next_frame(&mut buf)
        .map_err(|e| format!("not a valid PNG: {e}"))?;
    buf.truncate(frame.buffer_size());
    let stride = frame.color_type.samples();
    let channels = header.channels as usize;
    let texels = match frame.bit_depth {
        png::BitDepth::Sixteen => {
            let wide: Vec<u16> = buf
                .chunks_exact(2)
                .map(|b| u16::from_be_bytes([b[0], b[1]]))
                .collect();
            Texels::U16(select(&wide, stride, channels))
        }
        _ => Texels::U8(select(&buf, stride, channels)),
    };
    Ok(ImageData {
        width: header.width,
        height: header.height,
        channels: header.channels,
        texels,
    })
}

fn jpeg_options() -> zune_jpeg::zune_core::options::DecoderOptions {
    zune_jpeg::zune_core::options::DecoderOptions::default()
        .set_max_width(MAX_IMAGE_EDGE as usize)
        .set_max_height(MAX_IMAGE_EDGE as usize)
}

fn jpeg_invalid(e: zune_jpeg::errors::DecodeErrors) -> String {
    format!("not a valid JPEG: {e}")
}

/// A JPEG's header, checked (counted as three channels: CMYK and YCbCr decode to RGB).
fn jpeg_header(bytes: &[u8]) -> Result<Header, String> {
    use zune_jpeg::zune_core::bytestream::ZCursor;
    let mut probe = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), jpeg_options());
    probe.decode_headers().map_err(jpeg_invalid)?;
    let info = probe.info().ok_or_else(|| "not a valid JPEG".to_string())?;
    let (width, height) = (info.width as u32, info.height as u32);
    check_edges(width, height, 3)?;
    Ok(Header::new(width, height, info.components as usize, false))
}

/// A TGA, HDR, QOI or BMP file's header, and its texels decoded (then dropped, non-finite
/// ones counted) when they take at most [`JPEG_VERIFY_BYTES`]: their decoders, like the
/// JPEG one, have no row-by-row interface.
fn verify_whole(format: ImageFormat, bytes: &[u8]) -> Result<(Header, usize), String> {
    let header = super::formats::header(format, bytes)?;
    let mut non_finite = 0;
    if header.built_bytes() <= JPEG_VERIFY_BYTES
        && let Texels::F32(v) = super::formats::read(format, bytes)?.texels
    {
        non_finite = v.iter().filter(|x| !x.is_finite()).count();
    }
    Ok((header, non_finite))
}

/// A JPEG's headers, and its texels decoded (then dropped) when they take at most
/// [`JPEG_VERIFY_BYTES`].
fn verify_jpeg(bytes: &[u8]) -> Result<Header, String> {
    let header = jpeg_header(bytes)?;
    if header.built_bytes() <= JPEG_VERIFY_BYTES {
        read_jpeg(bytes)?;
    }
    Ok(header)
}

fn read_jpeg(bytes: &[u8]) -> Result<ImageData, String> {
    use zune_jpeg::zune_core::bytestream::ZCursor;
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    let header = jpeg_header(bytes)?;
    let space = if header.channels == 1 {
        ColorSpace::Luma
    } else {
        ColorSpace::RGB
    };
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(
        ZCursor::new(bytes),
        jpeg_options().jpeg_set_out_colorspace(space),
    );
    let texels = decoder.decode().map_err(jpeg_invalid)?;
    Ok(ImageData {
        width: header.width,
        height: header.height,
        channels: header.channels,
        texels: Texels::U8(texels),
    })
}

fn exr_invalid(e: exr::error::Error) -> String {
    format!("not a valid OpenEXR file: {e}")
}

/// The largest layer an OpenEXR file's headers declare, every one checked: the reader
/// allocates every layer's pixels from what they say.
fn exr_header(bytes: &[u8]) -> Result<Header, String> {
    let meta =
        exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false).map_err(exr_invalid)?;
    let to_u32 = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
    let mut largest: Option<Header> = None;
    for h in &meta.headers {
        let (width, height) = (to_u32(h.layer_size.width()), to_u32(h.layer_size.height()));
        check_edges(width, height, h.channels.list.len().max(3))?;
        let header = Header::new(width, height, 3, true);
        if largest.is_none_or(|l| l.built_bytes() < header.built_bytes()) {
            largest = Some(header);
        }
    }
    largest.ok_or_else(|| "not a valid OpenEXR file: no layer".to_string())
}

/// Reads an OpenEXR file as [`read_exr`] does, block by block, counting the RGB values
/// that are not finite instead of keeping them.
fn verify_exr(bytes: &[u8]) -> Result<(Header, usize), String> {
    use exr::prelude::traits::*;
    let header = exr_header(bytes)?;
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |_, _| 0usize,
            |non_finite: &mut usize, _, (r, g, b, _a): (f32, f32, f32, f32)| {
                *non_finite += [r, g, b].iter().filter(|v| !v.is_finite()).count();
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(Cursor::new(bytes))
        .map_err(exr_invalid)?;
    Ok((header, image.layer_data.channel_data.pixels))
}

fn read_exr(bytes: &[u8]) -> Result<ImageData, String> {
    exr_header(bytes)?;
    let image = crate::image::read_exr_rgb_from(Cursor::new(bytes)).map_err(exr_invalid)?;
    Ok(ImageData {
        width: image.width,
        height: image.height,
        channels: 3,
        texels: Texels::F32(image.data.iter().flatten().copied().collect()),
    })
}

/// A portable float map's header, checked: `PF` (RGB) or `Pf` (grey), width and
/// height, and a scale whose sign gives the byte order (negative: little-endian). Also
/// where its texels begin (after the one whitespace byte that ends the scale) and
/// whether they are little-endian.
fn pfm_header(bytes: &[u8]) -> Result<(Header, usize, bool), String> {
    let bad = |what: &str| format!("not a valid PFM: {what}");
    let mut pos = 0;
    let mut token = || -> Result<String, String> {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(bad("header ends early"));
        }
        let t = String::from_utf8_lossy(&bytes[start..pos]).into_owned();
        pos += 1;
        Ok(t)
    };
    let channels = match token()?.as_str() {
        "PF" => 3usize,
        "Pf" => 1,
        _ => return Err(bad("no PF or Pf magic")),
    };
    let width: u32 = token()?.parse().map_err(|_| bad("width"))?;
    let height: u32 = token()?.parse().map_err(|_| bad("height"))?;
    let scale: f32 = token()?.parse().map_err(|_| bad("scale"))?;
    check_edges(width, height, channels)?;
    Ok((Header::new(width, height, channels, true), pos, scale < 0.0))
}

/// A portable float map's header and its texels' bytes (as many as the header says),
/// with whether they are little-endian.
fn pfm_body(bytes: &[u8]) -> Result<(Header, &[u8], bool), String> {
    let (header, pos, little) = pfm_header(bytes)?;
    let n = header.width as usize * header.channels as usize * header.height as usize;
    let body = bytes
        .get(pos..)
        .filter(|b| b.len() >= n * 4)
        .ok_or_else(|| {
            format!(
                "not a valid PFM: {} bytes of texels, {} needed",
                bytes.len() - pos.min(bytes.len()),
                n * 4
            )
        })?;
    Ok((header, &body[..n * 4], little))
}

/// A PFM's values, in file order.
fn pfm_values(body: &[u8], little: bool) -> impl Iterator<Item = f32> + '_ {
    body.chunks_exact(4).map(move |b| {
        let b = [b[0], b[1], b[2], b[3]];
        if little {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        }
    })
}

/// A PFM checked in place: its size, and its values that are not finite.
fn verify_pfm(bytes: &[u8]) -> Result<(Header, usize), String> {
    let (header, body, little) = pfm_body(bytes)?;
    let non_finite = pfm_values(body, little).filter(|v| !v.is_finite()).count();
    Ok((header, non_finite))
}

/// Portable float map: [`pfm_header`], then rows of f32 from the bottom one up.
fn read_pfm(bytes: &[u8]) -> Result<ImageData, String> {
    let (header, body, little) = pfm_body(bytes)?;
    let row = header.width as usize * header.channels as usize;
    let values: Vec<f32> = pfm_values(body, little).collect();
    let texels = values.chunks_exact(row).rev().flatten().copied().collect();
    Ok(ImageData {
        width: header.width,
        height: header.height,
        channels: header.channels,
        texels: Texels::F32(texels),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// Reads and decodes the file at `path` as the parser does.
    fn read_image(path: &Path) -> Result<Decoded, String> {
        let format = ImageFormat::of_name(&path.display().to_string())?;
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
        ImageFile { format, bytes }.decode()
    }

    fn write_png(
        path: &Path,
        w: u32,
        h: u32,
        color: png::ColorType,
        depth: png::BitDepth,
        data: &[u8],
    ) {
        let file = std::fs::File::create(path).unwrap();
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
        enc.set_color(color);
        enc.set_depth(depth);
        enc.write_header().unwrap().write_image_data(data).unwrap();
    }

    #[test]
    fn png_texels_are_kept_as_stored_without_alpha() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.png");
        write_png(
            &p,
            2,
            1,
            png::ColorType::Rgba,
            png::BitDepth::Eight,
            &[1, 2, 3, 4, 5, 6, 7, 8],
        );
        let f = read_image(&p).unwrap();
        assert_eq!((f.data.width, f.data.height, f.data.channels), (2, 1, 3));
        assert_eq!(f.data.texels, Texels::U8(vec![1, 2, 3, 5, 6, 7]));

        write_png(
            &p,
            1,
            2,
            png::ColorType::GrayscaleAlpha,
            png::BitDepth::Sixteen,
            &[1, 0, 9, 9, 0, 2, 9, 9],
        );
        let f = read_image(&p).unwrap();
        assert_eq!(f.data.channels, 1);
        assert_eq!(f.data.texels, Texels::U16(vec![256, 2]));
    }

    #[test]
    fn pfm_rows_are_turned_top_first_in_either_byte_order() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.pfm");
        for little in [true, false] {
            let mut bytes =
                format!("Pf\n1 2\n{}\n", if little { "-1.0" } else { "1.0" }).into_bytes();
            // Bottom row 0.25, top row NaN (read as 0).
            for v in [0.25f32, f32::NAN] {
                bytes.extend(if little {
                    v.to_le_bytes()
                } else {
                    v.to_be_bytes()
                });
            }
            std::fs::write(&p, &bytes).unwrap();
            let f = read_image(&p).unwrap();
            assert_eq!(f.data.texels, Texels::F32(vec![0.0, 0.25]));
            assert_eq!(f.non_finite, 1);
            std::fs::write(&p, &bytes[..bytes.len() - 1]).unwrap();
            assert!(read_image(&p).unwrap_err().contains("bytes of texels"));
        }
    }

    /// A PNG chunk: length, type, data, CRC-32.
    fn chunk(kind: &[u8; 4], data: &[u8]) -> Vec<u8> {
        let mut crc = !0u32;
        for &b in kind.iter().chain(data) {
            crc ^= b as u32;
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0xEDB8_8320
                } else {
                    crc >> 1
                };
            }
        }
        let mut out = (data.len() as u32).to_be_bytes().to_vec();
        out.extend(kind);
        out.extend(data);
        out.extend((!crc).to_be_bytes());
        out
    }

    #[test]
    fn a_header_claiming_gigabytes_is_refused_before_anything_is_allocated() {
        // 40,000² RGB in a few dozen bytes: 4.8 G values.
        let mut ihdr = 40_000u32.to_be_bytes().to_vec();
        ihdr.extend(40_000u32.to_be_bytes());
        ihdr.extend([8, 2, 0, 0, 0]);
        let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
        png.extend(chunk(b"IHDR", &ihdr));
        png.extend(chunk(
            b"IDAT",
            &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01],
        ));
        png.extend(chunk(b"IEND", &[]));
        let file = ImageFile {
            format: ImageFormat::Png,
            bytes: png,
        };
        let err = file.decode().unwrap_err();
        assert!(err.contains("40000×40000×3: more than"), "{err}");
        let pfm = ImageFile {
            format: ImageFormat::Pfm,
            bytes: b"PF\n60000 60000\n-1\n".to_vec(),
        };
        assert!(pfm.decode().unwrap_err().contains("more than"));
    }

    /// A PNG of `w × h` RGBA (8- or 16-bit) whose image data is a zlib stream of
    /// `zeros` zero bytes, stored: far fewer rows than the header claims.
    fn short_png(w: u32, h: u32, sixteen: bool, zeros: u16) -> Vec<u8> {
        let mut ihdr = w.to_be_bytes().to_vec();
        ihdr.extend(h.to_be_bytes());
        ihdr.extend([if sixteen { 16 } else { 8 }, 6, 0, 0, 0]);
        let mut z = vec![0x78, 0x01, 0x01];
        z.extend(zeros.to_le_bytes());
        z.extend((!zeros).to_le_bytes());
        z.extend(std::iter::repeat_n(0, zeros as usize));
        // Adler-32 of zeros: a = 1, b = their count.
        z.extend((((zeros as u32) << 16) | 1).to_be_bytes());
        let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
        png.extend(chunk(b"IHDR", &ihdr));
        png.extend(chunk(b"IDAT", &z));
        png.extend(chunk(b"IEND", &[]));
        png
    }

    #[test]
    fn verifying_a_file_short_of_its_header_s_rows_fails_row_by_row() {
        // 16384² RGBA at 16 bits claims 2 GiB; its data holds part of one row.
        let file = ImageFile {
            format: ImageFormat::Png,
            bytes: short_png(16_384, 16_384, true, 4096),
        };
        let h = file.header().unwrap();
        assert_eq!(h.built_bytes(), 3 << 30);
        assert!(file.verify().unwrap_err().contains("not a valid PNG"));
        // A whole small one verifies.
        let whole = ImageFile {
            format: ImageFormat::Png,
            bytes: short_png(2, 2, false, 2 * (1 + 2 * 4)),
        };
        assert_eq!(whole.verify().unwrap().header.width, 2);
        let pfm = ImageFile {
            format: ImageFormat::Pfm,
            bytes: b"PF\n16000 16000\n-1\n".to_vec(),
        };
        assert!(pfm.verify().unwrap_err().contains("bytes of texels"));
    }

    #[test]
    fn a_header_says_what_decoding_gives() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.png");
        write_png(
            &p,
            3,
            2,
            png::ColorType::GrayscaleAlpha,
            png::BitDepth::Sixteen,
            &[7; 24],
        );
        let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/parse");
        let pfm = dir.path().join("a.pfm");
        let mut bytes = b"PF\n2 1\n-1\n".to_vec();
        bytes.extend([0u8; 24]);
        std::fs::write(&pfm, bytes).unwrap();
        for path in [
            p,
            data.join("orange_16x8.jpg"),
            data.join("grey_8x8.jpg"),
            pfm,
        ] {
            let format = ImageFormat::of_name(&path.display().to_string()).unwrap();
            let file = ImageFile {
                format,
                bytes: std::fs::read(&path).unwrap(),
            };
            let (h, decoded) = (file.header().unwrap(), file.decode().unwrap());
            let v = file.verify().unwrap();
            assert_eq!((v.header, v.non_finite), (h, decoded.non_finite));
            let d = decoded.data;
            assert_eq!(
                (h.width, h.height, h.channels),
                (d.width, d.height, d.channels)
            );
            let per = if matches!(d.texels, Texels::U8(_)) {
                1
            } else {
                4
            };
            let values = d.width as u64 * d.height as u64 * d.channels as u64;
            assert_eq!(h.built_bytes(), values * per, "{}", path.display());
        }
    }

    #[test]
    fn broken_and_unknown_files_are_refused_with_a_reason() {
        let dir = tempfile::tempdir().unwrap();
        let png_path = dir.path().join("a.png");
        std::fs::write(&png_path, b"\x89PNG\r\n\x1a\nnot really").unwrap();
        assert!(
            read_image(&png_path)
                .unwrap_err()
                .contains("not a valid PNG")
        );
        let jpg = dir.path().join("a.jpg");
        std::fs::write(&jpg, b"\xff\xd8\xff\xe0 garbage").unwrap();
        assert!(read_image(&jpg).unwrap_err().contains("not a valid JPEG"));
        let tif = dir.path().join("a.tif");
        std::fs::write(&tif, b"").unwrap();
        assert!(
            read_image(&tif)
                .unwrap_err()
                .contains("\".tif\" image format is not supported")
        );
        assert!(
            read_image(&dir.path().join("missing.png"))
                .unwrap_err()
                .contains("cannot read")
        );
    }
}
