//! OpenEXR output of a [`Film`] and input of reference images.
//!
//! Output is one single-part scanline file (ZIP, lossless) of f32 channels:
//!
//! | channel | value |
//! | --- | --- |
//! | `R`, `G`, `B` | the resolved pixel value, [`PixelSums::value`](crate::PixelSums::value) |
//! | `A` | 1 where the pixel received at least one sample, else 0 |
//! | `variance.R/G/B` | variance of the pixel mean, [`PixelSums::variance`](crate::PixelSums::variance) |
//! | `spp` | samples that reached the pixel |
//! | `time` | seconds spent on the pixel's samples |
//!
//! plus one text attribute per [`ExrMeta`] entry, among them the image's estimated error
//! ([`ExrMeta::push_estimate`], `rayfarm.estimated_*`); [`read_exr_attributes`] reads them back.

use std::collections::HashSet;
use std::path::Path;

use exr::block::writer::ChunksWriter as _;
use exr::block::{BlockIndex, UncompressedBlock};
use exr::meta::BlockDescription;
use exr::meta::attribute::{ChannelDescription, IntegerBounds, SampleType};
use exr::meta::header::{Header, ImageAttributes, standard_names};
use exr::prelude::traits::*;
use exr::prelude::{AttributeValue, Encoding, LayerAttributes, SmallVec, Text};

use super::{FilmRows, ImageError, RgbImage};
use crate::estimate::ErrorEstimate;
use crate::film::{Film, PixelSums};

/// Text attributes written into the EXR header beside the pixels.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ExrMeta {
    /// `(name, value)` pairs, e.g. `("renderTimeSeconds", "12.5")`, `("spp", "64")`.
    /// Names must be non-empty, unique, and not an attribute OpenEXR reserves
    /// (`channels`, `owner`, `comments`, …); names and values must be Latin-1.
    pub attributes: Vec<(String, String)>,
    /// Where the image lies in a larger frame (a cropped film's part), or `None` when it
    /// is the whole frame.
    pub window: Option<ExrWindow>,
}

/// A part of a frame as pbrt-v4 writes a cropped render: the pixels are the data window,
/// at `origin` inside a display window of the frame's `size` (PNG output stays the part).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ExrWindow {
    /// The part's top-left pixel in the frame.
    pub origin: (u32, u32),
    /// The whole frame's width and height.
    pub size: (u32, u32),
}

impl ExrWindow {
    /// The window of a cropped film's part (`None` for a whole frame).
    pub fn of_crop(crop: Option<&crate::description::CropDesc>) -> Option<Self> {
        let c = crop?;
        let [x0, _, y0, _] = c.pixel_bounds();
        Some(Self {
            origin: (x0, y0),
            size: (c.full_width, c.full_height),
        })
    }
}

/// Attribute holding [`ErrorEstimate::rel_mse`]: the image's relative MSE against the
/// converged image, estimated from its own variance.
pub const ESTIMATED_REL_MSE: &str = "rayfarm.estimated_rel_mse";
/// Attribute holding [`ErrorEstimate::rel_error_95`]: the 95% half-width of a pixel's
/// value, relative to it, RMS over the image.
pub const ESTIMATED_REL_ERROR_95: &str = "rayfarm.estimated_rel_error_95";
/// Attribute holding [`ErrorEstimate::unknown`]: pixels with fewer than two samples, for
/// which no variance is known (the estimate is a lower bound when it is not 0).
pub const ESTIMATED_UNKNOWN_PIXELS: &str = "rayfarm.estimated_unknown_pixels";

impl ExrMeta {
    /// Appends the three `rayfarm.estimated_*` attributes of `e`. Floats are written in
    /// Rust's shortest round-trip form, so they parse back to the same `f64`.
    pub fn push_estimate(&mut self, e: &ErrorEstimate) {
        self.attributes.extend([
            (ESTIMATED_REL_MSE.to_owned(), format!("{:e}", e.rel_mse)),
            (
                ESTIMATED_REL_ERROR_95.to_owned(),
                format!("{:e}", e.rel_error_95()),
            ),
            (ESTIMATED_UNKNOWN_PIXELS.to_owned(), e.unknown.to_string()),
        ]);
    }
}

/// The estimate [`ExrMeta::push_estimate`] wrote, from `attributes` as
/// [`read_exr_attributes`] gives them, for an image of `pixels`; `None` if either of its
/// attributes is missing or unreadable.
pub fn estimate_from_attributes(
    attributes: &[(String, String)],
    pixels: u64,
) -> Option<ErrorEstimate> {
    Some(ErrorEstimate {
        rel_mse: attribute(attributes, ESTIMATED_REL_MSE)?,
        pixels,
        unknown: attribute(attributes, ESTIMATED_UNKNOWN_PIXELS)?,
    })
}

/// The text attribute `name` of [`read_exr_attributes`]' list, parsed; `None` when it is
/// missing or does not parse.
pub fn attribute<T: std::str::FromStr>(attributes: &[(String, String)], name: &str) -> Option<T> {
    attributes
        .iter()
        .find(|(n, _)| n == name)
        .and_then(|(_, v)| v.parse().ok())
}

/// Writes `film` to `path` as described in the module documentation.
pub fn write_exr(path: &Path, film: &Film, meta: &ExrMeta) -> Result<(), ImageError> {
    write_exr_rows(path, &mut &*film, meta)
}

/// The channels, in the order the file stores them (sorted by name, as OpenEXR wants).
const CHANNELS: [&str; 9] = [
    "A",
    "B",
    "G",
    "R",
    "spp",
    "time",
    "variance.B",
    "variance.G",
    "variance.R",
];

/// Writes the film `rows` reads to `path`, as [`write_exr`]: one scanline block (16
/// rows, ZIP) read, laid out and compressed at a time, so that only a few blocks are
/// ever in memory, whatever the image's size.
pub fn write_exr_rows(
    path: &Path,
    rows: &mut dyn FilmRows,
    meta: &ExrMeta,
) -> Result<(), ImageError> {
    let exr_err = |source| ImageError::Exr {
        path: path.to_owned(),
        source,
    };
    let size = (rows.width() as usize, rows.height() as usize);
    let attributes = LayerAttributes {
        other: text_attributes(path, meta)?,
        ..LayerAttributes::default()
    };
    let channels = CHANNELS
        .iter()
        .map(|&n| ChannelDescription::named(n, SampleType::F32))
        .collect();
    let encoding = Encoding::SMALL_LOSSLESS;
    let (origin, display) = match meta.window {
        Some(w) => (
            exr::math::Vec2(w.origin.0 as i32, w.origin.1 as i32),
            (w.size.0 as usize, w.size.1 as usize),
        ),
        None => (exr::math::Vec2(0, 0), size),
    };
    let mut header = Header::new(Text::default(), size, channels)
        .with_encoding(
            encoding.compression,
            BlockDescription::ScanLines,
            encoding.line_order,
        )
        .with_attributes(attributes)
        .with_shared_attributes(ImageAttributes::new(IntegerBounds::new((0, 0), display)));
    header.own_attributes.layer_position = origin;
    let file = std::fs::File::create(path).map_err(|source| ImageError::Io {
        path: path.to_owned(),
        source,
    })?;
    // A row source's I/O error, kept to report it as itself rather than as the EXR
    // library's.
    let mut source_error = None;
    let result = exr::block::write(
        std::io::BufWriter::new(file),
        SmallVec::from_vec(vec![header]),
        true,
        |meta, chunks| {
            let blocks: Vec<(usize, BlockIndex)> =
                exr::block::enumerate_ordered_header_block_indices(&meta.headers).collect();
            let mut band = Vec::new();
            let mut put = |index: BlockIndex| -> exr::error::Result<UncompressedBlock> {
                let (y0, lines) = (index.pixel_position.y(), index.pixel_size.y());
                rows.read_rows(y0 as u32, (y0 + lines) as u32, &mut band)
                    .map_err(|e| {
                        let what =
                            exr::error::Error::Io(std::io::Error::new(e.kind(), e.to_string()));
                        source_error = Some(e);
                        what
                    })?;
                Ok(UncompressedBlock {
                    index,
                    data: block_bytes(&band, size.0),
                })
            };
            match chunks.parallel_blocks_compressor(&meta) {
                Some(mut c) => {
                    for (i, index) in blocks {
                        c.add_block_to_compression_queue(i, put(index)?)?;
                    }
                }
                None => {
                    let mut c = chunks.sequential_blocks_compressor(&meta);
                    for (i, index) in blocks {
                        c.compress_block(i, put(index)?)?;
                    }
                }
            }
            Ok(())
        },
    );
    match (result, source_error) {
        (Ok(()), _) => Ok(()),
        (Err(_), Some(source)) => Err(ImageError::Io {
            path: path.to_owned(),
            source,
        }),
        (Err(e), None) => Err(exr_err(e)),
    }
}

/// A scanline block's bytes as OpenEXR lays them out uncompressed: for each row, each
/// channel's `width` values in turn (native-endian f32; the library orders the bytes).
fn block_bytes(pixels: &[PixelSums], width: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(pixels.len() * CHANNELS.len() * 4);
    let mut put = |v: f32| out.extend_from_slice(&v.to_ne_bytes());
    for row in pixels.chunks(width) {
        let resolved: Vec<([f64; 3], [f64; 3])> =
            row.iter().map(|p| (p.value(), p.variance())).collect();
        row.iter()
            .for_each(|p| put(if p.samples > 0 { 1.0 } else { 0.0 }));
        for c in [2, 1, 0] {
            resolved.iter().for_each(|(v, _)| put(v[c] as f32));
        }
        row.iter().for_each(|p| put(p.samples as f32));
        row.iter()
            .for_each(|p| put((p.time_ns as f64 * 1e-9) as f32));
        for c in [2, 1, 0] {
            resolved.iter().for_each(|(_, var)| put(var[c] as f32));
        }
    }
    out
}

/// Checks `meta` and turns it into EXR text attributes.
fn text_attributes(
    path: &Path,
    meta: &ExrMeta,
) -> Result<std::collections::HashMap<Text, AttributeValue>, ImageError> {
    let refuse = |name: &str, reason| ImageError::Attribute {
        path: path.to_owned(),
        name: name.to_owned(),
        reason,
    };
    let mut seen = HashSet::new();
    let mut out = std::collections::HashMap::new();
    for (name, value) in &meta.attributes {
        if name.is_empty() {
            return Err(refuse(name, "empty name"));
        }
        if standard_names::ALL.contains(&name.as_bytes()) {
            return Err(refuse(name, "the name is reserved by OpenEXR"));
        }
        if !seen.insert(name.as_str()) {
            return Err(refuse(name, "given twice"));
        }
        let key = Text::new_or_none(name).ok_or_else(|| refuse(name, "name is not Latin-1"))?;
        let text = Text::new_or_none(value).ok_or_else(|| refuse(name, "value is not Latin-1"))?;
        out.insert(key, AttributeValue::Text(text));
    }
    Ok(out)
}

/// Every text attribute of the file, header-wide and per layer, as `(name, value)`
/// sorted by name; reads the headers only, not the pixels. Non-text attributes are left out.
pub fn read_exr_attributes(path: &Path) -> Result<Vec<(String, String)>, ImageError> {
    let meta =
        exr::meta::MetaData::read_from_file(path, false).map_err(|source| ImageError::Exr {
            path: path.to_owned(),
            source,
        })?;
    let mut out: Vec<(String, String)> = meta
        .headers
        .iter()
        .flat_map(|h| {
            h.shared_attributes
                .other
                .iter()
                .chain(&h.own_attributes.other)
        })
        .filter_map(|(name, value)| match value {
            AttributeValue::Text(t) => Some((name.to_string(), t.to_string())),
            _ => None,
        })
        .collect();
    out.sort();
    out.dedup();
    Ok(out)
}

/// Reads the first layer that has `R`, `G` and `B` channels (half, float or uint; an
/// `A` channel is ignored) as linear f32, at its data window's size.
pub fn read_exr_rgb(path: &Path) -> Result<RgbImage, ImageError> {
    let file = std::fs::File::open(path).map_err(|e| ImageError::Exr {
        path: path.to_owned(),
        source: e.into(),
    })?;
    read_exr_rgb_from(std::io::BufReader::new(file)).map_err(|source| ImageError::Exr {
        path: path.to_owned(),
        source,
    })
}

/// [`read_exr_rgb`] from bytes already read (a texture's file).
pub fn read_exr_rgb_from(
    reader: impl std::io::Read + std::io::Seek + Send,
) -> Result<RgbImage, exr::error::Error> {
    // The pixel storage remembers its width: `set_pixel` only gets a position.
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |size, _| (size.width(), vec![[0.0f32; 3]; size.area()]),
            |(width, data): &mut (usize, Vec<[f32; 3]>),
             pos,
             (r, g, b, _a): (f32, f32, f32, f32)| {
                data[pos.y() * *width + pos.x()] = [r, g, b];
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(reader)?;
    let layer = image.layer_data;
    let to_u32 = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
    Ok(RgbImage {
        width: to_u32(layer.size.width()),
        height: to_u32(layer.size.height()),
        data: layer.channel_data.pixels.1,
    })
}

/// One channel, by name, of the first layer that has it (e.g. `time` or `spp` of an EXR
/// this module wrote), as f32 row-major with the layer's width and height.
pub fn read_exr_channel(path: &Path, channel: &str) -> Result<(u32, u32, Vec<f32>), ImageError> {
    let exr_err = |source| ImageError::Exr {
        path: path.to_owned(),
        source,
    };
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(path)
        .map_err(exr_err)?;
    for layer in &image.layer_data {
        let Some(ch) = layer.channel_data.list.iter().find(|c| c.name.eq(channel)) else {
            continue;
        };
        let data: Vec<f32> = ch.sample_data.values_as_f32().collect();
        let to_u32 = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
        return Ok((
            to_u32(layer.size.width()),
            to_u32(layer.size.height()),
            data,
        ));
    }
    Err(ImageError::MissingChannel {
        path: path.to_owned(),
        channel: channel.to_owned(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::{Bucket, PixelBlock, Rect, SampleRange};
    use exr::prelude::{AnyChannel, AnyChannels, FlatSamples, Image, Layer, read};

    /// The image as the EXR library's whole-image writer makes it (how rayfarm wrote
    /// it before it wrote a block at a time): the reference for the streaming writer.
    fn write_whole(path: &Path, film: &Film, meta: &ExrMeta) {
        let n = film.pixels().len();
        // Order of `planes`: R G B A variance.R variance.G variance.B spp time.
        let mut planes: [Vec<f32>; 9] = std::array::from_fn(|_| Vec::with_capacity(n));
        for p in film.pixels() {
            let (value, variance) = (p.value(), p.variance());
            for c in 0..3 {
                planes[c].push(value[c] as f32);
                planes[4 + c].push(variance[c] as f32);
            }
            planes[3].push(if p.samples > 0 { 1.0 } else { 0.0 });
            planes[7].push(p.samples as f32);
            planes[8].push((p.time_ns as f64 * 1e-9) as f32);
        }
        let names = [
            "R",
            "G",
            "B",
            "A",
            "variance.R",
            "variance.G",
            "variance.B",
            "spp",
            "time",
        ];
        let channels: SmallVec<[AnyChannel<FlatSamples>; 4]> = names
            .into_iter()
            .zip(planes)
            .map(|(name, plane)| AnyChannel::new(name, FlatSamples::F32(plane)))
            .collect();
        let attributes = LayerAttributes {
            other: text_attributes(path, meta).unwrap(),
            ..LayerAttributes::default()
        };
        let size = (film.width() as usize, film.height() as usize);
        let layer = Layer::new(
            size,
            attributes,
            Encoding::SMALL_LOSSLESS,
            AnyChannels::sort(channels),
        );
        Image::from_layer(layer).write().to_file(path).unwrap();
    }

    #[test]
    fn the_streaming_writer_writes_the_whole_image_writers_bytes() {
        // 37 × 41: three 16-row blocks, the last a short one; values of every kind.
        let (w, h) = (37, 41);
        let mut block = PixelBlock::new(Bucket {
            rect: Rect::full(w, h),
            samples: SampleRange::all(4),
        });
        for y in 0..h {
            for x in 0..w {
                let p = block.pixel_mut(x, y);
                for s in 0..(x + 2 * y) % 5 {
                    let v = ((x * 7 + y * 3 + s * 11) % 23) as f32 / 3.0;
                    p.add_sample([v, 0.1 * v, 1.0 / (v + 1.0)], 0.75);
                }
                p.time_ns = 1_000 * x as u64 + 7 * y as u64;
            }
        }
        let mut film = Film::new(w, h);
        film.merge(&block).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.exr"), dir.path().join("b.exr"));
        write_whole(&a, &film, &meta());
        write_exr(&b, &film, &meta()).unwrap();
        // The header's attributes come out of a hash map, in its order: compare what
        // the files say, channel by channel and bit for bit, and their sizes.
        let read_all = |p: &Path| {
            read()
                .no_deep_data()
                .largest_resolution_level()
                .all_channels()
                .first_valid_layer()
                .all_attributes()
                .from_file(p)
                .unwrap()
        };
        let (ia, ib) = (read_all(&a), read_all(&b));
        assert_eq!(ia.attributes, ib.attributes);
        assert_eq!(ia.layer_data.attributes, ib.layer_data.attributes);
        assert_eq!(ia.layer_data.encoding, ib.layer_data.encoding);
        let channels = |i: &exr::prelude::Image<exr::prelude::Layer<AnyChannels<FlatSamples>>>| {
            i.layer_data
                .channel_data
                .list
                .iter()
                .map(|c| {
                    let bits: Vec<u32> = c.sample_data.values_as_f32().map(f32::to_bits).collect();
                    (c.name.to_string(), c.quantize_linearly, bits)
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(channels(&ia), channels(&ib));
        assert_eq!(channels(&ib).len(), 9);
        let size = |p: &Path| std::fs::metadata(p).unwrap().len();
        assert_eq!(size(&a), size(&b));
    }

    /// A source whose second band fails: the error is the source's, naming the file.
    struct Failing;

    impl FilmRows for Failing {
        fn width(&self) -> u32 {
            4
        }
        fn height(&self) -> u32 {
            40
        }
        fn read_rows(&mut self, y0: u32, y1: u32, out: &mut Vec<PixelSums>) -> std::io::Result<()> {
            if y0 > 0 {
                return Err(std::io::Error::other("tile 7 is gone"));
            }
            out.clear();
            out.resize(4 * (y1 - y0) as usize, PixelSums::ZERO);
            Ok(())
        }
    }

    #[test]
    fn a_row_source_that_fails_fails_the_write_with_its_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.exr");
        let e = write_exr_rows(&path, &mut Failing, &meta())
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.exr") && e.contains("tile 7 is gone"), "{e}");
    }

    /// A 4×3 film: pixel (3, 2) gets no samples, the rest 1 + (x + y) % 3 samples
    /// of awkward values, and a known time.
    fn known_film() -> Film {
        let mut block = PixelBlock::new(Bucket {
            rect: Rect::full(4, 3),
            samples: SampleRange::all(3),
        });
        for y in 0..3 {
            for x in 0..4 {
                if (x, y) == (3, 2) {
                    continue;
                }
                let p = block.pixel_mut(x, y);
                for s in 0..1 + (x + y) % 3 {
                    let v = (x * 7 + y * 3 + s) as f32 / 3.0;
                    p.add_sample([v, 0.1 * v, 1.0 / (v + 1.0)], 1.0);
                }
                p.time_ns = 1_000_000 * (x as u64 + 1) + 7 * y as u64;
            }
        }
        let mut film = Film::new(4, 3);
        film.merge(&block).unwrap();
        film
    }

    fn meta() -> ExrMeta {
        ExrMeta {
            attributes: vec![
                ("scene".into(), "cornell-box".into()),
                ("renderTimeSeconds".into(), "12.5".into()),
                // Longer than 31 bytes: needs the EXR long-names flag.
                (
                    "rayfarm.relMSE.against.TungstenReference".into(),
                    "0.0125".into(),
                ),
            ],
            window: None,
        }
    }

    #[test]
    fn a_cropped_part_is_the_data_window_inside_its_frames_display_window() {
        // pbrt-v4's crop of pixels x 3..7, y 5..8 of a 32 × 32 frame: data window
        // (3, 5)–(6, 7) inclusive, display window (0, 0)–(31, 31).
        let film = known_film();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("part.exr");
        let crop = crate::description::CropDesc {
            full_width: 32,
            full_height: 32,
            window: [3.0 / 32.0, 7.0 / 32.0, 5.0 / 32.0, 8.0 / 32.0],
        };
        let window = ExrWindow::of_crop(Some(&crop));
        assert_eq!(
            window,
            Some(ExrWindow {
                origin: (3, 5),
                size: (32, 32)
            })
        );
        let meta = ExrMeta { window, ..meta() };
        write_exr(&path, &film, &meta).unwrap();
        let header = &exr::meta::MetaData::read_from_file(&path, false)
            .unwrap()
            .headers[0];
        let data = header.data_window();
        assert_eq!((data.position.x(), data.position.y()), (3, 5));
        assert_eq!((data.size.width(), data.size.height()), (4, 3));
        let display = header.shared_attributes.display_window;
        assert_eq!((display.position.x(), display.position.y()), (0, 0));
        assert_eq!((display.size.width(), display.size.height()), (32, 32));
        // The pixels are the part's, read back as they were written.
        let back = read_exr_rgb(&path).unwrap();
        assert_eq!((back.width, back.height), (4, 3));
        assert_eq!(back, RgbImage::from_film(&film));
        // Uncropped: both windows are the image.
        write_exr(
            &path,
            &film,
            &super::ExrMeta {
                window: None,
                ..meta
            },
        )
        .unwrap();
        let header = &exr::meta::MetaData::read_from_file(&path, false)
            .unwrap()
            .headers[0];
        assert_eq!(header.shared_attributes.display_window.size.width(), 4);
        assert_eq!(header.own_attributes.layer_position.x(), 0);
    }

    #[test]
    fn exr_round_trip_is_bit_exact() {
        let film = known_film();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("film.exr");
        write_exr(&path, &film, &meta()).unwrap();
        let back = read_exr_rgb(&path).unwrap();
        let want = RgbImage::from_film(&film);
        assert_eq!((back.width, back.height), (4, 3));
        let bits = |img: &RgbImage| -> Vec<[u32; 3]> {
            img.data.iter().map(|p| p.map(f32::to_bits)).collect()
        };
        assert_eq!(bits(&back), bits(&want));
        // Not trivially black: the test would pass on an empty film otherwise.
        assert!(want.data[5][0] > 1.0);
    }

    #[test]
    fn a_named_channel_reads_back_and_a_missing_one_is_named() {
        let film = known_film();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("film.exr");
        write_exr(&path, &film, &meta()).unwrap();
        let (w, h, time) = read_exr_channel(&path, "time").unwrap();
        assert_eq!((w, h), (4, 3));
        assert_eq!(time[1], (film.pixels()[1].time_ns as f64 * 1e-9) as f32);
        let err = read_exr_channel(&path, "depth").unwrap_err().to_string();
        assert!(err.contains("film.exr") && err.contains("depth"), "{err}");
    }

    #[test]
    fn exr_holds_alpha_variance_spp_time_and_text_attributes() {
        let film = known_film();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("film.exr");
        write_exr(&path, &film, &meta()).unwrap();

        let image = read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .from_file(&path)
            .unwrap();
        let layer = &image.layer_data;
        let channel = |name: &str| -> Vec<f32> {
            let c = layer
                .channel_data
                .list
                .iter()
                .find(|c| c.name.eq(name))
                .unwrap_or_else(|| panic!("no channel {name}"));
            assert!(
                matches!(c.sample_data, FlatSamples::F32(_)),
                "{name} not f32"
            );
            c.sample_data.values_as_f32().collect()
        };
        let (a, spp, time) = (channel("A"), channel("spp"), channel("time"));
        let var = ["variance.R", "variance.G", "variance.B"].map(channel);
        for (i, p) in film.pixels().iter().enumerate() {
            assert_eq!(a[i], if p.samples > 0 { 1.0 } else { 0.0 }, "A at {i}");
            assert_eq!(spp[i], p.samples as f32, "spp at {i}");
            assert_eq!(time[i], (p.time_ns as f64 * 1e-9) as f32, "time at {i}");
            for (c, v) in var.iter().enumerate() {
                assert_eq!(v[i], p.variance()[c] as f32, "variance {c} at {i}");
            }
        }
        assert_eq!(a[11], 0.0);
        assert!(spp.contains(&3.0) && var[0].iter().any(|&v| v > 0.0));
        assert_eq!(layer.channel_data.list.len(), 9);

        let attr = |name: &str| layer.attributes.other.get(&Text::from(name)).cloned();
        assert_eq!(
            attr("scene"),
            Some(AttributeValue::Text(Text::from("cornell-box")))
        );
        assert_eq!(
            attr("renderTimeSeconds"),
            Some(AttributeValue::Text(Text::from("12.5")))
        );
        assert_eq!(
            attr("rayfarm.relMSE.against.TungstenReference"),
            Some(AttributeValue::Text(Text::from("0.0125")))
        );
    }

    #[test]
    fn estimated_error_attributes_round_trip_exactly() {
        let film = known_film();
        let e = crate::estimate::estimate(film.pixels());
        // The known film has noisy pixels, one-sample pixels and an empty one.
        assert!(e.rel_mse > 0.0 && e.unknown > 0, "{e:?}");
        let mut m = meta();
        m.push_estimate(&e);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("film.exr");
        write_exr(&path, &film, &m).unwrap();
        let attrs = read_exr_attributes(&path).unwrap();
        let get = |name: &str| {
            attrs
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, v)| v.clone())
                .unwrap_or_else(|| panic!("no attribute {name} in {attrs:?}"))
        };
        assert_eq!(get(ESTIMATED_REL_MSE).parse::<f64>().unwrap(), e.rel_mse);
        assert_eq!(
            get(ESTIMATED_REL_ERROR_95).parse::<f64>().unwrap(),
            e.rel_error_95()
        );
        assert_eq!(get(ESTIMATED_UNKNOWN_PIXELS), e.unknown.to_string());
        // And they read back as the estimate they were written from.
        assert_eq!(estimate_from_attributes(&attrs, e.pixels), Some(e));
        // The caller's attributes are there too, and nothing that is not text.
        assert_eq!(get("scene"), "cornell-box");
        assert_eq!(attrs.len(), 3 + 3, "{attrs:?}");
    }

    #[test]
    fn bad_attributes_are_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.exr");
        let film = Film::new(2, 2);
        for (attributes, name) in [
            (vec![("channels", "x")], "channels"),
            (vec![("", "x")], ""),
            (vec![("a", "1"), ("a", "2")], "a"),
            (vec![("note", "日本")], "note"),
        ] {
            let meta = ExrMeta {
                attributes: attributes
                    .into_iter()
                    .map(|(k, v)| (k.to_owned(), v.to_owned()))
                    .collect(),
                window: None,
            };
            match write_exr(&path, &film, &meta) {
                Err(ImageError::Attribute { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{name:?}: expected an attribute error, got {other:?}"),
            }
        }
    }

    #[test]
    fn half_float_fixture_reads_exactly() {
        let path = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/testdata/image/half_bgr_3x2.exr"
        ));
        let img = read_exr_rgb(path).unwrap();
        assert_eq!((img.width, img.height), (3, 2));
        for y in 0..2 {
            for x in 0..3 {
                let want = [
                    0.5 * x as f32 + y as f32,
                    (x + 1) as f32 / 1024.0,
                    (100 * y + x) as f32,
                ];
                assert_eq!(img.data[y * 3 + x], want, "pixel ({x}, {y})");
            }
        }
    }

    #[test]
    fn missing_or_garbage_file_is_an_error_naming_it() {
        let err = read_exr_rgb(Path::new("/nonexistent/ref.exr")).unwrap_err();
        assert!(err.to_string().contains("/nonexistent/ref.exr"), "{err}");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("garbage.exr");
        std::fs::write(&path, b"not an exr file at all").unwrap();
        let err = read_exr_rgb(&path).unwrap_err();
        assert!(err.to_string().contains("garbage.exr"), "{err}");
    }

    #[test]
    fn tungsten_references_read_at_their_resolution() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/scenes/bitterli");
        if !Path::new(root).is_dir() {
            eprintln!("note: {root} absent; skipping the Tungsten reference check");
            return;
        }
        // water-caustic sees its tiny light (radiance ~5e5) directly: one pixel's red
        // overflowed the half float to +inf in the file itself.
        for (scene, w, h, infinite) in [
            ("cornell-box", 1024, 1024, vec![]),
            ("veach-mis", 1280, 720, vec![]),
            ("veach-bidir", 1024, 1024, vec![]),
            ("water-caustic", 1024, 1024, vec![(509 + 82 * 1024, 0)]),
        ] {
            let path = Path::new(root).join(scene).join("TungstenRender.exr");
            let img = read_exr_rgb(&path).unwrap();
            assert_eq!((img.width, img.height), (w, h), "{scene}");
            img.check_shape().unwrap();
            let bad: Vec<(usize, usize)> = (0..img.data.len())
                .flat_map(|i| (0..3).map(move |c| (i, c)))
                .filter(|&(i, c)| !img.data[i][c].is_finite())
                .collect();
            assert_eq!(bad, infinite, "{scene}: non-finite values (pixel, channel)");
            assert!(bad.iter().all(|&(i, c)| img.data[i][c] == f32::INFINITY));
            let mean = img.mean();
            println!("{scene}: {w}×{h}, mean RGB {mean:.4?}");
            assert!(mean.iter().all(|&m| m > 0.0), "{scene}: mean {mean:?}");
            if scene == "cornell-box" {
                // A room lit by L = (17, 12, 4): neither black nor blown out, and red
                // above green above blue (so the channels were not swapped on reading).
                // Measured: [0.1963, 0.1275, 0.0361].
                assert!(mean.iter().all(|&m| (0.01..2.0).contains(&m)), "{mean:?}");
                assert!(mean[0] > mean[1] && mean[1] > mean[2], "{mean:?}");
            }
        }
    }
}
