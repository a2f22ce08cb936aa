//! The image formats pbrt-v4 reads besides PNG, JPEG, OpenEXR and PFM: TGA, Radiance
//! HDR, QOI and BMP, decoded by the `image` crate (built with only these four formats).
//!
//! Each file's header is read and bounded first ([`header`]): its edges and values
//! as [`super::file`] bounds every format's, and its texels against its bytes, so that a
//! header claiming more texels than the format could pack into the file is an error
//! before anything is allocated. Decoding ([`read`]) then allocates what the header
//! said, under the crate's allocation limit. TGA, QOI and BMP hold 8-bit texels (sRGB,
//! whatever the texture's `encoding` says, as pbrt-v4 reads them), HDR linear floats.
//! An alpha channel is dropped, grey-with-alpha reads as grey. It must not know about
//! scene files.

use std::io::Cursor;

use ::image::{ColorType, ImageDecoder, ImageError, Limits};

use super::file::{Header, ImageFormat, check_edges, select};
use super::{ImageData, Texels};

/// Most texels one byte of each format can stand for (its densest run-length
/// packet, rounded up): TGA's 128 pixels in 2 bytes, QOI's 62 in 1, BMP's RLE8 255 in
/// 2, HDR's 127 values of one channel in 2 bytes (4 channels a texel).
fn texels_per_byte(format: ImageFormat) -> u64 {
    match format {
        ImageFormat::Tga => 64,
        ImageFormat::Qoi => 62,
        ImageFormat::Bmp => 128,
        _ => 64,
    }
}

/// The decoder of `bytes` as `format` (one of this module's four), past its header.
fn decoder<'a>(format: ImageFormat, bytes: &'a [u8]) -> Result<Box<dyn ImageDecoder + 'a>, String> {
    use ::image::codecs::{bmp, hdr, qoi, tga};
    let invalid = |e: ImageError| format!("not a valid {}: {e}", name(format));
    let c = Cursor::new(bytes);
    Ok(match format {
        ImageFormat::Tga => Box::new(tga::TgaDecoder::new(c).map_err(invalid)?),
        ImageFormat::Hdr => Box::new(hdr::HdrDecoder::new(c).map_err(invalid)?),
        ImageFormat::Qoi => Box::new(qoi::QoiDecoder::new(c).map_err(invalid)?),
        ImageFormat::Bmp => Box::new(bmp::BmpDecoder::new(c).map_err(invalid)?),
        other => unreachable!("{other:?} is decoded by its own crate"),
    })
}

/// The format's name in messages.
fn name(format: ImageFormat) -> String {
    format!("{} file", format.name())
}

/// Values a texel of `color` holds in the file, and whether they are wider than 8 bits.
fn layout(color: ColorType) -> (usize, bool) {
    (
        color.channel_count() as usize,
        color.bytes_per_pixel() as usize > color.channel_count() as usize,
    )
}

/// The decoder past a checked header, and the header.
fn checked<'a>(
    format: ImageFormat,
    bytes: &'a [u8],
) -> Result<(Box<dyn ImageDecoder + 'a>, Header), String> {
    let decoder = decoder(format, bytes)?;
    let (width, height) = decoder.dimensions();
    let (stored, wide) = layout(decoder.color_type());
    check_edges(width, height, stored)?;
    let texels = width as u64 * height as u64;
    let most = (bytes.len() as u64).saturating_mul(texels_per_byte(format));
    if texels > most {
        return Err(format!(
            "not a valid {}: its header says {width}×{height} texels, more than its {} bytes can hold",
            name(format),
            bytes.len()
        ));
    }
    Ok((decoder, Header::new(width, height, stored, wide)))
}

/// The header of `bytes` as `format`, checked, without decoding texels.
pub(super) fn header(format: ImageFormat, bytes: &[u8]) -> Result<Header, String> {
    checked(format, bytes).map(|(_, h)| h)
}

/// Decodes `bytes` as `format`, allocating at most what its checked header says.
pub(super) fn read(format: ImageFormat, bytes: &[u8]) -> Result<ImageData, String> {
    let (mut decoder, header) = checked(format, bytes)?;
    let invalid = |e: ImageError| format!("not a valid {}: {e}", name(format));
    let color = decoder.color_type();
    let size = decoder.total_bytes();
    let mut limits = Limits::default();
    limits.max_alloc = Some(size.saturating_add(1 << 20));
    decoder.set_limits(limits).map_err(invalid)?;
    let mut buf = vec![0u8; usize::try_from(size).map_err(|_| "too large to decode")?];
    decoder.read_image_boxed(&mut buf).map_err(invalid)?;
    let (stride, _) = layout(color);
    let keep = header.channels as usize;
    let texels = match color {
        ColorType::L8 | ColorType::La8 | ColorType::Rgb8 | ColorType::Rgba8 => {
            Texels::U8(select(&buf, stride, keep))
        }
        ColorType::L16 | ColorType::La16 | ColorType::Rgb16 | ColorType::Rgba16 => {
            let wide: Vec<u16> = buf
                .chunks_exact(2)
                .map(|b| u16::from_ne_bytes([b[0], b[1]]))
                .collect();
            Texels::U16(select(&wide, stride, keep))
        }
        ColorType::Rgb32F | ColorType::Rgba32F => {
            let v: Vec<f32> = buf
                .chunks_exact(4)
                .map(|b| f32::from_ne_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            Texels::F32(select(&v, stride, keep))
        }
        other => return Err(format!("{}: texels of type {other:?}", name(format))),
    };
    Ok(ImageData {
        width: header.width,
        height: header.height,
        channels: header.channels,
        texels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::texture::ImageFile;

    fn file(format: ImageFormat, bytes: Vec<u8>) -> ImageFile {
        ImageFile { format, bytes }
    }

    /// An uncompressed 2×1 true-colour TGA, bottom row first (pbrt's `wood1.tga` kind):
    /// texels stored as BGR.
    fn tga(bottom_up: bool) -> Vec<u8> {
        let descriptor = if bottom_up { 0 } else { 0x20 };
        let mut b = vec![
            0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 1, 0, 24, descriptor,
        ];
        b.extend([30, 20, 10, 60, 50, 40]);
        b
    }

    #[test]
    fn a_tga_reads_as_rgb_bytes() {
        for bottom_up in [true, false] {
            let f = file(ImageFormat::Tga, tga(bottom_up));
            let d = f.decode().unwrap().data;
            assert_eq!((d.width, d.height, d.channels), (2, 1, 3));
            assert_eq!(d.texels, Texels::U8(vec![10, 20, 30, 40, 50, 60]));
            assert_eq!(f.header().unwrap(), f.verify().unwrap().header);
            assert_eq!(f.header().unwrap().built_bytes(), 6);
        }
    }

    #[test]
    fn a_qoi_reads_without_alpha() {
        // 2×1 RGBA: QOI_OP_RGBA (0xff) for each texel, then the 8-byte end marker.
        let mut b = b"qoif".to_vec();
        b.extend(2u32.to_be_bytes());
        b.extend(1u32.to_be_bytes());
        b.extend([4, 0]);
        b.extend([0xff, 1, 2, 3, 4, 0xff, 5, 6, 7, 8]);
        b.extend([0, 0, 0, 0, 0, 0, 0, 1]);
        let d = file(ImageFormat::Qoi, b).decode().unwrap().data;
        assert_eq!(d.texels, Texels::U8(vec![1, 2, 3, 5, 6, 7]));
    }

    #[test]
    fn an_hdr_reads_as_linear_floats() {
        // Flat (not run-length) RGBE: 128 128 128 with exponent 129 is 1.0; 64 with 128
        // is 0.25.
        let mut b = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 2\n".to_vec();
        b.extend([128, 128, 128, 129, 128, 64, 128, 128]);
        let f = file(ImageFormat::Hdr, b);
        let d = f.decode().unwrap().data;
        assert_eq!((d.width, d.height, d.channels), (2, 1, 3));
        let Texels::F32(v) = d.texels else {
            panic!("floats expected")
        };
        let want = [1.0, 1.0, 1.0, 0.5, 0.25, 0.5];
        for (a, b) in v.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{v:?}");
        }
        assert!(f.header().unwrap().wide);
    }

    #[test]
    fn a_bmp_reads_top_row_first() {
        // 1×2, 24-bit, bottom-up: rows padded to 4 bytes; BITMAPINFOHEADER.
        let mut b = b"BM".to_vec();
        b.extend((14u32 + 40 + 8).to_le_bytes());
        b.extend([0, 0, 0, 0]);
        b.extend(54u32.to_le_bytes());
        b.extend(40u32.to_le_bytes());
        b.extend(1i32.to_le_bytes());
        b.extend(2i32.to_le_bytes());
        b.extend(1u16.to_le_bytes());
        b.extend(24u16.to_le_bytes());
        b.extend([0; 4]);
        b.extend(8u32.to_le_bytes());
        b.extend([0; 16]);
        // Bottom row (BGR) then the top one.
        b.extend([3, 2, 1, 0, 6, 5, 4, 0]);
        let d = file(ImageFormat::Bmp, b).decode().unwrap().data;
        assert_eq!((d.width, d.height), (1, 2));
        assert_eq!(d.texels, Texels::U8(vec![4, 5, 6, 1, 2, 3]));
    }

    #[test]
    fn a_header_that_lies_is_an_error_not_an_abort() {
        // A TGA claiming 60,000² texels in 24 bytes.
        let mut b = tga(true);
        b[12..16].copy_from_slice(&[0x60, 0xea, 0x60, 0xea]);
        let e = file(ImageFormat::Tga, b.clone()).decode().unwrap_err();
        assert!(e.contains("60000×60000"), "{e}");
        // One claiming 100² RLE texels in a few bytes: more than the bytes can hold.
        b[2] = 10;
        b[12..16].copy_from_slice(&[100, 0, 100, 0]);
        let e = file(ImageFormat::Tga, b.clone()).verify().unwrap_err();
        assert!(e.contains("more than its 24 bytes can hold"), "{e}");
        // One claiming 8×8 uncompressed whose texels stop short.
        b[2] = 2;
        b[12..16].copy_from_slice(&[8, 0, 8, 0]);
        let e = file(ImageFormat::Tga, b).decode().unwrap_err();
        assert!(e.contains("not a valid TGA file"), "{e}");
        let e = file(ImageFormat::Qoi, b"qoif".to_vec())
            .decode()
            .unwrap_err();
        assert!(e.contains("not a valid QOI file"), "{e}");
        let e = file(ImageFormat::Hdr, b"#?RADIANCE\n\n-Y 9 +X 9\n".to_vec())
            .decode()
            .unwrap_err();
        assert!(e.contains("not a valid Radiance HDR file"), "{e}");
        let e = file(ImageFormat::Bmp, b"BM".to_vec()).verify().unwrap_err();
        assert!(e.contains("not a valid BMP file"), "{e}");
    }
}
