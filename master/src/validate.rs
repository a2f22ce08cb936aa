//! Checking a submission before it is queued.
//!
//! The client parsed the scene (it has the files; parse errors with file:line:column
//! are its to report). The master must still not trust what arrives: this module
//! checks every asset's hash, that every referenced asset and index exists, that every
//! parameter that sizes a worker's allocations or loops is within its bound
//! ([`rayfarm_core::bounds`]), that each mesh decodes with its indices in range, that
//! the images' headers together claim no more than [`Limits::max_image_bytes`] and each
//! image then decodes (verified row by row, never held whole), and that sizes are within
//! the master's limits. It builds nothing heavy (no BVH) and must not touch the network
//! or disk.
//!
//! A worker is not trusted either: [`check_block`] refuses a block whose sums no honest
//! render of its bucket could hold (other than its range's samples in a pixel, sums beyond what
//! finite samples reach, which would overflow the film). That the block is the one its
//! lease asked for is the scheduler's check.

use std::collections::{BTreeMap, BTreeSet};

use rayfarm_core::description::{
    AssetKind, ColorEncoding, IntegratorKind, MaterialDesc, RgbTexture, ShapeKind, TextureDesc,
};
use rayfarm_core::film::{FIXED_FRAC_BITS, MAX_SAMPLE};
use rayfarm_core::texture::ImageFile;
use rayfarm_core::{AssetStore, MeshData, PixelBlock, SceneDescription};
use rayfarm_protocol::Submission;

use crate::split::MAX_BUCKETS;

/// Bounds on what a submission may ask for.
#[derive(Clone, Debug)]
pub struct Limits {
    /// Largest width or height in pixels.
    pub max_side: u32,
    /// Largest pixel count.
    pub max_pixels: u64,
    /// Largest samples per pixel.
    pub max_spp: u32,
    /// Largest total asset bytes.
    pub max_asset_bytes: u64,
    /// Largest scene: its description and assets, as they travel.
    pub max_scene_bytes: u64,
    /// Most bytes a submission's images may decode to, as workers hold them
    /// ([`rayfarm_core::texture::Header::built_bytes`]), summed from their headers.
    pub max_image_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_side: 16_384,
            max_pixels: 64 << 20,
            max_spp: 1 << 20,
            max_asset_bytes: 2 << 30,
            max_scene_bytes: rayfarm_protocol::DEFAULT_MAX_FRAME as u64,
            max_image_bytes: DEFAULT_MAX_IMAGE_BYTES,
        }
    }
}

/// [`Limits::max_image_bytes`] by default: 2 GiB. A set of 8K maps (8192² RGB at 8 bits
/// is 192 MiB; a grey one 64 MiB, a 16-bit or float one four times as much) passes with
/// room, as do a few 16K maps; a 16384² 16-bit RGBA PNG of a megabyte, which claims
/// 3 GiB, does not. Every worker holds them all while it renders the job.
pub const DEFAULT_MAX_IMAGE_BYTES: u64 = 2 << 30;

/// Most photon paths a photon-mapped job may shoot per pass: the master holds a pass's
/// merged photons (21 bytes each, a few per path) while its map is out.
pub use rayfarm_core::bounds::MAX_PHOTONS_PER_PASS;

/// A submission that may not be queued; the message names the field.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid scene: {0}")]
pub struct Invalid(pub String);

fn bad(msg: impl Into<String>) -> Invalid {
    Invalid(msg.into())
}

/// Longest job name, in characters: it is shown in status, logs and the EXR header.
pub const MAX_NAME: usize = 256;

/// Checks `sub` against `limits`; on success returns its assets, hash-verified.
pub fn validate(sub: &Submission, limits: &Limits) -> Result<AssetStore, Invalid> {
    let name = &sub.name;
    if name.trim().is_empty() || name.chars().count() > MAX_NAME {
        return Err(bad(format!(
            "name {name:?}: must be 1..={MAX_NAME} characters, not all blank"
        )));
    }
    if name.chars().any(char::is_control) {
        return Err(bad(format!(
            "name {name:?}: no control characters (it is printed in tables and logs)"
        )));
    }
    let d = &sub.description;
    let (w, h) = (d.film.width, d.film.height);
    if w == 0 || h == 0 || w > limits.max_side || h > limits.max_side {
        return Err(bad(format!(
            "film resolution {w}x{h}: each side must be 1..={}",
            limits.max_side
        )));
    }
    if w as u64 * h as u64 > limits.max_pixels {
        return Err(bad(format!(
            "film resolution {w}x{h}: more than {} pixels",
            limits.max_pixels
        )));
    }
    let spp = d.sampler.samples_per_pixel;
    // An adaptive job's samples per pixel is its cap, `--max-spp`.
    let spp_field = match sub.target_error {
        Some(_) => "max_spp",
        None => "sampler pixelsamples",
    };
    if spp == 0 || spp > limits.max_spp {
        return Err(bad(format!(
            "{spp_field} {spp}: must be 1..={}",
            limits.max_spp
        )));
    }
    if let Some(e) = sub.target_error
        && !(e.is_finite() && e > 0.0 && e < 1.0)
    {
        return Err(bad(format!(
            "target_error {e}: must be a finite number in (0, 1)"
        )));
    }
    if sub.buckets > MAX_BUCKETS {
        return Err(bad(format!(
            "buckets {}: at most {MAX_BUCKETS}",
            sub.buckets
        )));
    }
    let radius = match d.integrator.kind {
        IntegratorKind::Path | IntegratorKind::VolPath => None,
        IntegratorKind::Sppm(p) | IntegratorKind::PhotonMap(p) => Some(p.radius),
        IntegratorKind::CausticPath(c) => c.radius,
    };
    if let Some(r) = radius
        && !(r.is_finite() && r > 0.0)
    {
        return Err(bad(format!(
            "integrator radius {r}: must be positive and finite"
        )));
    }
    // The filter, the depth and the photon count.
    rayfarm_core::bounds::check(d).map_err(bad)?;
    let fov = d.camera.fov_deg;
    if d.camera.projection == rayfarm_core::description::CameraProjection::Perspective
        && !(fov > 0.0 && fov < 180.0)
    {
        return Err(bad(format!(
            "camera fov {fov}: must be in (0, 180) degrees"
        )));
    }
    if let rayfarm_core::description::CameraProjection::Realistic(r) = &d.camera.projection {
        let finite = r.elements.iter().flatten().all(|v| v.is_finite());
        if r.elements.is_empty() || r.elements.len() > 256 || !finite {
            return Err(bad("realistic camera: 1 to 256 finite lens elements"));
        }
        if ![r.aperture_diameter_mm, r.focus_distance, r.film_diagonal_mm]
            .iter()
            .all(|v| *v > 0.0 && v.is_finite())
        {
            return Err(bad(
                "realistic camera: aperture, focus distance and film diagonal must be positive",
            ));
        }
    }
    if !d.camera.camera_from_world.is_finite() {
        return Err(bad("camera transform: not finite"));
    }
    let total: u64 = sub.assets.iter().map(|(_, b)| b.len() as u64).sum();
    if total > limits.max_asset_bytes {
        return Err(bad(format!(
            "assets: {total} bytes, more than {}",
            limits.max_asset_bytes
        )));
    }
    let description_bytes = postcard::experimental::serialized_size(d).unwrap_or(usize::MAX);
    let scene = total.saturating_add(description_bytes as u64);
    if scene > limits.max_scene_bytes {
        return Err(bad(format!(
            "scene: {scene} bytes (description and assets), more than {}",
            limits.max_scene_bytes
        )));
    }
    let mut store = AssetStore::default();
    for (i, (id, bytes)) in sub.assets.iter().enumerate() {
        store
            .insert_verified(*id, bytes.clone())
            .map_err(|actual| {
                bad(format!(
                    "assets[{i}]: bytes hash to {}, not {}",
                    actual.to_hex(),
                    id.to_hex()
                ))
            })?;
    }
    let listed: BTreeSet<_> = d.assets.iter().collect();
    let kinds: BTreeMap<_, _> = d.referenced_assets().into_iter().collect();
    let mut images = Vec::new();
    for id in &d.assets {
        let bytes = store.get(id).ok_or_else(|| {
            bad(format!(
                "asset {}: listed but its bytes were not sent",
                id.to_hex()
            ))
        })?;
        match kinds.get(id) {
            Some(kind @ (AssetKind::Mesh | AssetKind::Patches)) => {
                let mesh = MeshData::decode(bytes)
                    .map_err(|e| bad(format!("asset {}: not a mesh: {e}", id.to_hex())))?;
                let arity = if *kind == AssetKind::Patches { 4 } else { 3 };
                check_mesh(&mesh, arity).map_err(|e| bad(format!("asset {}: {e}", id.to_hex())))?;
            }
            Some(AssetKind::Image) => {
                let not_image = |e| bad(format!("asset {}: not an image: {e}", id.to_hex()));
                let file = ImageFile::from_asset(bytes).map_err(not_image)?;
                let header = file.header().map_err(not_image)?;
                images.push((id, file, header.built_bytes()));
            }
            Some(AssetKind::Measured) => {
                rayfarm_core::bsdf::measured::MeasuredTable::decode(bytes)
                    .map_err(|e| bad(format!("asset {}: not a measured BRDF: {e}", id.to_hex())))?;
            }
            Some(AssetKind::NanoVdb) => check_nanovdb(d, id, bytes)?,
            None => {
                return Err(bad(format!(
                    "asset {}: listed but no shape, texture or material uses it",
                    id.to_hex()
                )));
            }
        }
    }
    check_images(&images, limits)?;
    check_indices(d, &listed)?;
    Ok(store)
}

/// Checks a NanoVDB asset as each medium naming it reads it (its grids present and
/// decoding, within the reader's bounds on what a file may make it allocate).
fn check_nanovdb(
    d: &SceneDescription,
    id: &rayfarm_core::AssetId,
    bytes: &[u8],
) -> Result<(), Invalid> {
    for m in &d.media {
        if let rayfarm_core::description::MediumKind::NanoVdb(v) = &m.kind
            && v.asset == *id
        {
            rayfarm_core::volume::nanovdb::check_file(bytes, &v.density_grid, &v.temperature_grid)
                .map_err(|e| bad(format!("asset {}: not a NanoVDB medium: {e}", id.to_hex())))?;
        }
    }
    Ok(())
}

/// Refuses images whose headers claim more than [`Limits::max_image_bytes`] together
/// (before any texel is decoded), then verifies each, row by row.
fn check_images(
    images: &[(&rayfarm_core::AssetId, ImageFile, u64)],
    limits: &Limits,
) -> Result<(), Invalid> {
    let total = images
        .iter()
        .map(|(_, _, b)| *b)
        .fold(0u64, u64::saturating_add);
    if total > limits.max_image_bytes {
        return Err(bad(format!(
            "images decode to {}, more than the {} limit",
            size(total),
            size(limits.max_image_bytes)
        )));
    }
    for (id, file, _) in images {
        file.verify()
            .map_err(|e| bad(format!("asset {}: not an image: {e}", id.to_hex())))?;
    }
    Ok(())
}

/// Bytes for a message: GiB with a decimal from 1 GiB, else MiB.
fn size(bytes: u64) -> String {
    if bytes >= 1 << 30 {
        format!("{:.1} GiB", bytes as f64 / (1u64 << 30) as f64)
    } else {
        format!("{:.0} MiB", bytes as f64 / (1u64 << 20) as f64)
    }
}

/// Longest one pixel of one block may have taken (about 4.9 hours): enough for any
/// honest render, and MAX_BUCKETS such blocks still sum within a pixel's `u64`.
const MAX_PIXEL_TIME_NS: u64 = 1 << 44;

/// Most rays one sample may trace (a path of pbrt's largest sensible depth with a shadow
/// ray per vertex is hundreds; a photon gather's final-gather ray is one more): a block
/// claiming more did not come from an honest render, and would skew adaptive sampling.
const MAX_RAYS_PER_SAMPLE: u64 = 1 << 16;

/// Checks that `block` could come from an honest render of its bucket: one entry per
/// pixel of its rectangle, each with its sample range's samples (good or bad), and sums
/// within what that many finite samples reach. The message names the first bad pixel.
pub fn check_block(block: &PixelBlock) -> Result<(), Invalid> {
    let b = &block.bucket;
    let (r, range) = (b.rect, b.samples);
    if r.x1 <= r.x0 || r.y1 <= r.y0 || range.end <= range.start {
        return Err(bad(format!("block for an empty bucket {b:?}")));
    }
    if block.pixels.len() as u64 != r.area() {
        return Err(bad(format!(
            "block for {r:?} holds {} pixels, its rectangle {}",
            block.pixels.len(),
            r.area()
        )));
    }
    let n = range.len();
    // Each sample adds at most MAX_SAMPLE (and rounding) to a sum in fixed point.
    let bound = (n as u128) * ((MAX_SAMPLE as u128 + 1) << FIXED_FRAC_BITS);
    for (i, p) in block.pixels.iter().enumerate() {
        let at = || {
            let w = r.width() as usize;
            format!(
                "block for {b:?}: pixel ({}, {})",
                r.x0 as usize + i % w,
                r.y0 as usize + i / w
            )
        };
        // Every sample of the range lands in its pixel, good or bad: a film's tiles are
        // checked against their buckets' counts when they are read back after a restart.
        if p.samples as u64 + p.bad_samples as u64 != n as u64 {
            return Err(bad(format!(
                "{}: {} samples and {} bad ones, its range has {n}",
                at(),
                p.samples,
                p.bad_samples
            )));
        }
        let sums_ok = p
            .rgb
            .iter()
            .chain([&p.weight])
            .all(|v| v.unsigned_abs() <= bound)
            && p.rgb_sq.iter().all(|&v| v >= 0);
        if !sums_ok {
            return Err(bad(format!(
                "{}: sums beyond what {n} finite samples reach",
                at()
            )));
        }
        if p.time_ns > MAX_PIXEL_TIME_NS {
            return Err(bad(format!("{}: render time {} ns", at(), p.time_ns)));
        }
        let tried = p.samples as u64 + p.bad_samples as u64;
        if p.rays > tried.saturating_mul(MAX_RAYS_PER_SAMPLE) {
            return Err(bad(format!(
                "{}: {} rays for {tried} samples",
                at(),
                p.rays
            )));
        }
    }
    Ok(())
}

/// A mesh asset's invariants; faces have `arity` vertices (4 for bilinear patches).
fn check_mesh(m: &MeshData, arity: usize) -> Result<(), String> {
    if !m.indices.len().is_multiple_of(arity) {
        return Err(format!(
            "{} indices is not a multiple of {arity}",
            m.indices.len()
        ));
    }
    let n = m.positions.len();
    if let Some(i) = m.indices.iter().find(|&&i| i as usize >= n) {
        return Err(format!("index {i} but only {n} vertices"));
    }
    if !(m.normals.is_empty() || m.normals.len() == n) || !(m.uvs.is_empty() || m.uvs.len() == n) {
        return Err(format!(
            "{n} positions but {} normals and {} uvs",
            m.normals.len(),
            m.uvs.len()
        ));
    }
    if !m.positions.iter().all(|p| p.is_finite()) {
        return Err("a vertex position is not finite".into());
    }
    Ok(())
}

fn check_indices(
    d: &SceneDescription,
    listed: &BTreeSet<&rayfarm_core::AssetId>,
) -> Result<(), Invalid> {
    let ntex = d.textures.len() as u32;
    let tex_ok = |t: &RgbTexture| !matches!(t, RgbTexture::Texture(i) if *i >= ntex);
    rayfarm_core::texture::check_references(&d.textures)
        .map_err(|e| bad(format!("textures: {e}")))?;
    for (i, t) in d.textures.iter().enumerate() {
        if let TextureDesc::Image(m) = t {
            if !listed.contains(&m.asset) {
                return Err(bad(format!(
                    "textures[{i}]: image asset {} is not in the description's asset list",
                    m.asset.to_hex()
                )));
            }
            let numbers = [m.scale, m.uscale, m.vscale, m.udelta, m.vdelta];
            let gamma_ok =
                !matches!(m.encoding, ColorEncoding::Gamma(g) if !(g.is_finite() && g > 0.0));
            if !numbers.iter().all(|v| v.is_finite()) || !gamma_ok {
                return Err(bad(format!(
                    "textures[{i}]: scale, mapping and gamma must be finite (gamma positive)"
                )));
            }
        }
    }
    for (i, m) in d.media.iter().enumerate() {
        if let rayfarm_core::description::MediumKind::NanoVdb(v) = &m.kind
            && !listed.contains(&v.asset)
        {
            return Err(bad(format!(
                "media[{i}]: NanoVDB asset {} is not in the description's asset list",
                v.asset.to_hex()
            )));
        }
    }
    for (i, m) in d.materials.iter().enumerate() {
        if let MaterialDesc::Measured { asset } = m
            && !listed.contains(asset)
        {
            return Err(bad(format!(
                "materials[{i}]: measured asset {} is not in the description's asset list",
                asset.to_hex()
            )));
        }
        let ok = match m {
            MaterialDesc::Diffuse { reflectance } => tex_ok(reflectance),
            MaterialDesc::DiffuseTransmission {
                reflectance,
                transmittance,
                ..
            } => tex_ok(reflectance) && tex_ok(transmittance),
            MaterialDesc::Mix { materials, .. } => {
                materials.iter().all(|&m| (m as usize) < d.materials.len())
            }
            MaterialDesc::Conductor {
                spec: rayfarm_core::description::ConductorSpec::Reflectance(t),
                ..
            } => tex_ok(t),
            MaterialDesc::CoatedDiffuse {
                reflectance, layer, ..
            } => tex_ok(reflectance) && tex_ok(&layer.albedo),
            MaterialDesc::CoatedConductor {
                conductor, layer, ..
            } => {
                tex_ok(&layer.albedo)
                    && match conductor {
                        rayfarm_core::description::ConductorSpec::Reflectance(t) => tex_ok(t),
                        _ => true,
                    }
            }
            _ => true,
        };
        if !ok {
            return Err(bad(format!(
                "materials[{i}]: refers to a texture beyond the {ntex} given, or a mix to a material beyond those given"
            )));
        }
    }
    let nmat = d.materials.len() as u32;
    for (i, s) in d.shapes.iter().enumerate() {
        if s.material >= nmat {
            return Err(bad(format!(
                "shapes[{i}].material: {} but only {nmat} materials",
                s.material
            )));
        }
        if let ShapeKind::Mesh { asset }
        | ShapeKind::Bilinear { asset }
        | ShapeKind::LoopSubdiv { asset, .. } = &s.kind
            && !listed.contains(asset)
        {
            return Err(bad(format!(
                "shapes[{i}]: mesh asset {} is not in the description's asset list",
                asset.to_hex()
            )));
        }
        if !s.world_from_object.is_finite() {
            return Err(bad(format!("shapes[{i}]: transform not finite")));
        }
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use glam::{Mat4, Vec3};
    use rayfarm_core::description::*;
    use rayfarm_protocol::Split;

    /// A small valid scene with one mesh: a quad under a point light.
    pub(crate) fn sample_submission() -> Submission {
        let mesh = MeshData {
            positions: vec![
                Vec3::new(-1.0, 0.0, -1.0),
                Vec3::new(1.0, 0.0, -1.0),
                Vec3::new(1.0, 0.0, 1.0),
                Vec3::new(-1.0, 0.0, 1.0),
            ],
            normals: vec![],
            uvs: vec![],
            indices: vec![0, 1, 2, 0, 2, 3],
        };
        let bytes = mesh.encode();
        let id = rayfarm_core::AssetId::of(&bytes);
        let description = SceneDescription {
            spectra: Vec::new(),
            media: Vec::new(),
            camera_medium: None,
            camera: CameraDesc {
                camera_from_world: Mat4::from_translation(Vec3::new(0.0, -1.0, 3.0)),
                fov_deg: 45.0,
                lens_radius: 0.0,
                focal_distance: 1e6,
                screen_window: None,
                projection: Default::default(),
            },
            film: FilmDesc {
                width: 16,
                height: 12,
                filename: "t.exr".into(),
                sensor: Default::default(),
                crop: None,
            },
            sampler: SamplerDesc {
                kind: SamplerKind::Sobol,
                samples_per_pixel: 4,
                seed: 0,
            },
            filter: FilterDesc {
                kind: FilterKind::Box,
                radius: [0.5, 0.5],
            },
            integrator: IntegratorDesc {
                colour: rayfarm_core::description::ColourMode::Rgb,
                light_sampler: Default::default(),
                kind: IntegratorKind::Path,
                max_depth: 5,
                rr_depth: IntegratorDesc::DEFAULT_RR_DEPTH,
                max_component_value: None,
                requested: None,
            },
            textures: vec![],
            materials: vec![MaterialDesc::Diffuse {
                reflectance: RgbTexture::Constant(Vec3::splat(0.5)),
            }],
            shapes: vec![ShapeDesc {
                kind: ShapeKind::Mesh { asset: id },
                world_from_object: Mat4::IDENTITY,
                material: 0,
                area_light: None,
                reverse_orientation: false,
                alpha: None,
                medium_interface: None,
            }],
            lights: vec![LightDesc::Point {
                spectrum: None,
                position: Vec3::new(0.0, 3.0, 0.0),
                intensity: Vec3::splat(10.0),
            }],
            assets: vec![id],
        };
        Submission {
            name: "quad".into(),
            description,
            assets: vec![(id, bytes)],
            priority: 0,
            split: Split::Pixels,
            buckets: 4,
            target_error: None,
        }
    }

    #[test]
    fn a_good_scene_passes_with_its_assets() {
        let s = sample_submission();
        let store = validate(&s, &Limits::default()).unwrap();
        assert!(store.contains(&s.description.assets[0]));
    }

    /// `sample_submission` with its quad textured by an image file of `bytes`.
    fn with_image(format: rayfarm_core::texture::ImageFormat, bytes: Vec<u8>) -> Submission {
        use rayfarm_core::description::{ColorEncoding, ImageTextureDesc};
        let mut s = sample_submission();
        let file = ImageFile { format, bytes }.encode();
        let id = rayfarm_core::AssetId::of(&file);
        s.description
            .textures
            .push(TextureDesc::Image(ImageTextureDesc::new(
                id,
                ColorEncoding::Srgb,
            )));
        s.description.materials[0] = MaterialDesc::Diffuse {
            reflectance: RgbTexture::Texture(0),
        };
        s.description.assets.push(id);
        s.assets.push((id, file));
        s
    }

    #[test]
    fn an_image_asset_is_decoded_at_submit_and_a_bad_one_refused() {
        use rayfarm_core::texture::ImageFormat;
        let pfm = |n: usize| {
            let mut b = b"Pf\n2 1\n-1\n".to_vec();
            b.extend(std::iter::repeat_n(0.5f32.to_le_bytes(), n).flatten());
            b
        };
        let ok = with_image(ImageFormat::Pfm, pfm(2));
        assert!(validate(&ok, &Limits::default()).is_ok());
        // One texel short: the file does not decode, and the asset is named.
        let short = with_image(ImageFormat::Pfm, pfm(1));
        let e = validate(&short, &Limits::default()).unwrap_err().0;
        let id = short.description.assets[1].to_hex();
        assert!(e.starts_with(&format!("asset {id}: not an image")), "{e}");
        let png = with_image(ImageFormat::Png, b"\x89PNG\r\n\x1a\n".to_vec());
        let e = validate(&png, &Limits::default()).unwrap_err().0;
        assert!(e.contains("not a valid PNG"), "{e}");
        // Not in the asset list: refused like a mesh would be.
        let mut unlisted = with_image(ImageFormat::Pfm, pfm(2));
        unlisted.description.assets.pop();
        let e = validate(&unlisted, &Limits::default()).unwrap_err().0;
        assert!(e.contains("textures[0]: image asset"), "{e}");
        // Listed and sent, but nothing uses it.
        let mut unused = with_image(ImageFormat::Pfm, pfm(2));
        unused.description.textures.clear();
        unused.description.materials[0] = MaterialDesc::Diffuse {
            reflectance: RgbTexture::Constant(Vec3::ONE),
        };
        let e = validate(&unused, &Limits::default()).unwrap_err().0;
        assert!(
            e.contains("listed but no shape, texture or material uses it"),
            "{e}"
        );
    }

    #[test]
    fn a_nanovdb_asset_is_checked_at_submit_and_a_bad_one_refused() {
        use rayfarm_core::description::{MediumDesc, MediumKind, MediumSpectrum, NanoVdbDesc};
        let file = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../core/tests/data/pbrt_v4/medium_nanovdb.nvdb"
        ))
        .unwrap();
        let with_file = |bytes: Vec<u8>| {
            let mut s = sample_submission();
            let id = rayfarm_core::AssetId::of(&bytes);
            let one = MediumSpectrum {
                rgb: glam::Vec3::ONE,
                spectrum: None,
            };
            s.description.media.push(MediumDesc {
                name: "vdb".into(),
                kind: MediumKind::NanoVdb(NanoVdbDesc {
                    asset: id,
                    file: "m.nvdb".into(),
                    density_grid: "density".into(),
                    temperature_grid: "temperature".into(),
                    le_scale: 1.0,
                    temperature: rayfarm_core::description::Temperature {
                        offset: 0.0,
                        scale: 1.0,
                    },
                }),
                world_from_medium: glam::Mat4::IDENTITY,
                sigma_a: one,
                sigma_s: one,
                g: 0.0,
                le: glam::Vec3::ZERO,
                le_spectrum: None,
            });
            s.description.assets.push(id);
            s.assets.push((id, bytes));
            s
        };
        assert!(validate(&with_file(file.clone()), &Limits::default()).is_ok());
        let half = with_file(file[..file.len() / 2].to_vec());
        let id = half.description.assets.last().unwrap().to_hex();
        let e = validate(&half, &Limits::default()).unwrap_err().0;
        assert!(
            e.starts_with(&format!("asset {id}: not a NanoVDB medium")) && e.contains("truncated"),
            "{e}"
        );
        let mut unlisted = with_file(file);
        unlisted.description.assets.pop();
        let e = validate(&unlisted, &Limits::default()).unwrap_err().0;
        assert!(e.contains("media[0]: NanoVDB asset"), "{e}");
    }

    #[test]
    fn a_measured_asset_is_checked_at_submit_and_a_bad_one_refused() {
        use rayfarm_core::bsdf::measured::synth;
        let with_table = |bytes: Vec<u8>| {
            let mut s = sample_submission();
            let id = rayfarm_core::AssetId::of(&bytes);
            s.description.materials[0] = MaterialDesc::Measured { asset: id };
            s.description.assets.push(id);
            s.assets.push((id, bytes));
            s
        };
        let res = synth::Resolution {
            theta: 3,
            vndf: 6,
            values: 4,
        };
        let table = synth::lambertian(&[(400.0, 0.5), (700.0, 0.5)], res);
        assert!(validate(&with_table(table.encode()), &Limits::default()).is_ok());
        // A table whose σ is not positive decodes but is refused, naming the asset.
        let mut bad_sigma = table.clone();
        bad_sigma.sigma.values[0] = -1.0;
        let bad = with_table(bad_sigma.encode());
        let id = bad.description.assets[1].to_hex();
        let e = validate(&bad, &Limits::default()).unwrap_err().0;
        assert!(
            e.starts_with(&format!("asset {id}: not a measured BRDF")),
            "{e}"
        );
        assert!(e.contains("sigma"), "{e}");
        let mut unlisted = with_table(table.encode());
        unlisted.description.assets.pop();
        let e = validate(&unlisted, &Limits::default()).unwrap_err().0;
        assert!(e.contains("materials[0]: measured asset"), "{e}");
    }

    #[test]
    fn images_claiming_more_than_the_limit_are_refused_with_the_figure_before_decoding() {
        use rayfarm_core::texture::ImageFormat;
        // A header claiming 16000² RGB floats (2.9 GiB) and not one texel.
        let bomb = with_image(ImageFormat::Pfm, b"PF\n16000 16000\n-1\n".to_vec());
        let e = validate(&bomb, &Limits::default()).unwrap_err().0;
        assert_eq!(e, "images decode to 2.9 GiB, more than the 2.0 GiB limit");
        // Under a larger limit the header passes and the texels are checked (there are none).
        let roomy = Limits {
            max_image_bytes: 4 << 30,
            ..Limits::default()
        };
        let e = validate(&bomb, &roomy).unwrap_err().0;
        assert!(
            e.contains("not an image") && e.contains("bytes of texels"),
            "{e}"
        );
        // The limit counts every image of the submission.
        let mut pfm = b"Pf\n512 512\n-1\n".to_vec();
        pfm.extend(std::iter::repeat_n(0u8, 512 * 512 * 4));
        let one = with_image(ImageFormat::Pfm, pfm);
        let tight = Limits {
            max_image_bytes: 1 << 20,
            ..Limits::default()
        };
        assert!(validate(&one, &tight).is_ok());
        let tighter = Limits {
            max_image_bytes: (1 << 20) - 1,
            ..Limits::default()
        };
        let e = validate(&one, &tighter).unwrap_err().0;
        assert_eq!(e, "images decode to 1 MiB, more than the 1 MiB limit");
    }

    #[test]
    fn a_poison_filter_depth_or_texture_bomb_is_refused_naming_the_field() {
        let mut s = sample_submission();
        s.description.filter = FilterDesc {
            kind: FilterKind::Gaussian { sigma: 0.5 },
            radius: [1e8, 1e8],
        };
        let e = validate(&s, &Limits::default()).unwrap_err().0;
        assert!(
            e.starts_with("filter xradius 100000000: must be positive"),
            "{e}"
        );
        let mut s = sample_submission();
        s.description.integrator.max_depth = u32::MAX;
        let e = validate(&s, &Limits::default()).unwrap_err().0;
        assert!(e.starts_with("integrator maxdepth 4294967295"), "{e}");
        let mut s = sample_submission();
        s.description
            .textures
            .push(TextureDesc::Constant(Vec3::ONE));
        for i in 0..40 {
            s.description.textures.push(TextureDesc::Mix {
                tex1: RgbTexture::Texture(i),
                tex2: RgbTexture::Texture(i),
                amount: RgbTexture::Constant(Vec3::splat(0.5)),
            });
        }
        let e = validate(&s, &Limits::default()).unwrap_err().0;
        assert!(e.starts_with("textures: texture 10 evaluates 2047"), "{e}");
    }

    #[test]
    fn a_texture_cycle_is_refused_at_submit() {
        let mut s = sample_submission();
        s.description.textures.push(TextureDesc::Scale {
            tex: RgbTexture::Texture(0),
            scale: RgbTexture::Constant(Vec3::ONE),
        });
        let e = validate(&s, &Limits::default()).unwrap_err().0;
        assert!(e.contains("textures: texture 0 reads texture 0"), "{e}");
    }

    #[test]
    fn tampered_asset_bytes_are_refused_naming_the_asset() {
        let mut s = sample_submission();
        s.assets[0].1[0] ^= 1;
        let e = validate(&s, &Limits::default()).unwrap_err().0;
        assert!(e.starts_with("assets[0]: bytes hash to"), "{e}");
    }

    #[test]
    fn missing_asset_is_refused() {
        let mut s = sample_submission();
        s.assets.clear();
        let e = validate(&s, &Limits::default()).unwrap_err().0;
        assert!(e.contains("listed but its bytes were not sent"), "{e}");
    }

    #[test]
    fn bounds_are_enforced_with_the_field_named() {
        let mut s = sample_submission();
        s.description.film.width = 0;
        assert!(
            validate(&s, &Limits::default())
                .unwrap_err()
                .0
                .contains("film resolution 0x12")
        );
        let mut s = sample_submission();
        s.description.sampler.samples_per_pixel = 0;
        assert!(
            validate(&s, &Limits::default())
                .unwrap_err()
                .0
                .contains("pixelsamples 0")
        );
        let mut s = sample_submission();
        s.description.shapes[0].material = 3;
        assert!(
            validate(&s, &Limits::default())
                .unwrap_err()
                .0
                .contains("shapes[0].material: 3")
        );
    }

    #[test]
    fn a_bad_target_error_is_refused_naming_the_field() {
        for e in [0.0, 1.0, -0.5, 2.0, f64::NAN, f64::INFINITY] {
            let mut s = sample_submission();
            s.target_error = Some(e);
            let msg = validate(&s, &Limits::default()).unwrap_err().0;
            assert!(msg.starts_with("target_error "), "{e}: {msg}");
            assert!(msg.contains("(0, 1)"), "{msg}");
        }
        let mut s = sample_submission();
        s.target_error = Some(0.05);
        assert!(validate(&s, &Limits::default()).is_ok());
        s.description.sampler.samples_per_pixel = 1 << 21;
        let msg = validate(&s, &Limits::default()).unwrap_err().0;
        assert!(msg.starts_with("max_spp 2097152: must be 1..="), "{msg}");
    }

    #[test]
    fn a_blank_long_or_control_character_name_is_refused() {
        for (name, says) in [
            ("", "not all blank"),
            ("  ", "not all blank"),
            (&"x".repeat(MAX_NAME + 1)[..], "1..=256 characters"),
            ("shot\n010", "no control characters"),
            ("\u{1b}[2Jshot", "no control characters"),
        ] {
            let mut s = sample_submission();
            s.name = name.to_string();
            let msg = validate(&s, &Limits::default()).unwrap_err().0;
            assert!(
                msg.starts_with("name ") && msg.contains(says),
                "{name:?}: {msg}"
            );
        }
        let mut s = sample_submission();
        s.name = "sh010/frame.0042 — é".repeat(12);
        assert!(validate(&s, &Limits::default()).is_ok());
    }

    fn block() -> PixelBlock {
        use rayfarm_core::{Bucket, Rect, SampleRange};
        let mut b = PixelBlock::new(Bucket {
            rect: Rect {
                x0: 2,
                y0: 3,
                x1: 4,
                y1: 5,
            },
            samples: SampleRange { start: 0, end: 4 },
        });
        for p in &mut b.pixels {
            for _ in 0..4 {
                p.add_sample([MAX_SAMPLE as f32, 0.5, 0.0], 1.0);
            }
        }
        b
    }

    #[test]
    fn an_honest_block_passes_even_at_the_largest_samples() {
        assert_eq!(check_block(&block()), Ok(()));
    }

    #[test]
    fn a_block_no_render_could_make_is_refused_naming_the_pixel() {
        let mut b = block();
        b.pixels[3].samples += 1;
        let e = check_block(&b).unwrap_err().0;
        assert!(
            e.contains("pixel (3, 4): 5 samples") && e.contains("range has 4"),
            "{e}"
        );
        // Fewer is no honest render either: every sample lands in its pixel.
        let mut b = block();
        b.pixels[2].samples -= 1;
        let e = check_block(&b).unwrap_err().0;
        assert!(e.contains("pixel (2, 4): 3 samples and 0 bad"), "{e}");

        let mut b = block();
        b.pixels[1].rgb[2] = i128::MAX;
        let e = check_block(&b).unwrap_err().0;
        assert!(e.contains("pixel (3, 3): sums beyond"), "{e}");

        let mut b = block();
        b.pixels[0].weight = i128::MIN;
        assert!(
            check_block(&b).is_err(),
            "a weight that would overflow the film"
        );

        let mut b = block();
        b.pixels[0].rgb_sq[0] = -1;
        assert!(check_block(&b).is_err(), "a negative second moment");

        let mut b = block();
        b.pixels[0].time_ns = u64::MAX;
        assert!(check_block(&b).unwrap_err().0.contains("render time"));

        let mut b = block();
        b.pixels[0].rays = u64::MAX;
        assert!(check_block(&b).unwrap_err().0.contains("rays for"));

        let mut b = block();
        b.pixels.pop();
        assert!(check_block(&b).unwrap_err().0.contains("holds 3 pixels"));

        let mut b = block();
        b.bucket.samples.end = 0;
        assert!(check_block(&b).unwrap_err().0.contains("empty bucket"));
    }

    #[test]
    fn a_scene_over_the_size_limit_is_refused() {
        let s = sample_submission();
        let limits = Limits {
            max_scene_bytes: 100,
            ..Limits::default()
        };
        let e = validate(&s, &limits).unwrap_err().0;
        assert!(
            e.starts_with("scene: ") && e.contains("more than 100"),
            "{e}"
        );
    }

    #[test]
    fn bad_photon_parameters_are_refused_naming_the_field() {
        use rayfarm_core::description::{IntegratorKind, PhotonDesc};
        let with = |radius: f32, photons_per_pass| {
            let mut s = sample_submission();
            s.description.integrator.kind = IntegratorKind::Sppm(PhotonDesc {
                radius,
                photons_per_pass,
            });
            validate(&s, &Limits::default())
        };
        assert!(with(0.5, None).is_ok());
        assert!(with(0.5, Some(1000)).is_ok());
        let e = with(f32::NAN, None).unwrap_err().0;
        assert!(e.contains("radius"), "{e}");
        let e = with(0.5, Some(MAX_PHOTONS_PER_PASS + 1)).unwrap_err().0;
        assert!(e.contains("photonsperiteration"), "{e}");
        // causticpath: the same checks, and no radius (automatic) is fine.
        let caustic = |radius: Option<f32>, photons_per_pass| {
            let mut s = sample_submission();
            s.description.integrator.kind =
                IntegratorKind::CausticPath(rayfarm_core::description::CausticDesc {
                    radius,
                    photons_per_pass,
                });
            validate(&s, &Limits::default())
        };
        assert!(caustic(None, None).is_ok());
        assert!(caustic(Some(2.0), Some(1000)).is_ok());
        let e = caustic(Some(-1.0), None).unwrap_err().0;
        assert!(e.contains("radius -1"), "{e}");
        let e = caustic(None, Some(0)).unwrap_err().0;
        assert!(e.contains("photonsperiteration 0"), "{e}");
    }

    #[test]
    fn mesh_with_out_of_range_index_is_refused() {
        let mut s = sample_submission();
        let mut mesh = MeshData::decode(&s.assets[0].1).unwrap();
        mesh.indices[5] = 17;
        let bytes = mesh.encode();
        let id = rayfarm_core::AssetId::of(&bytes);
        s.assets = vec![(id, bytes)];
        s.description.assets = vec![id];
        s.description.shapes[0].kind = ShapeKind::Mesh { asset: id };
        let e = validate(&s, &Limits::default()).unwrap_err().0;
        assert!(e.contains("index 17 but only 4 vertices"), "{e}");
    }

    #[test]
    fn patches_are_checked_four_indices_a_patch_and_subdivision_meshes_as_meshes() {
        let mut s = sample_submission();
        let mut mesh = MeshData::decode(&s.assets[0].1).unwrap();
        // The quad as one bilinear patch (p00, p10, p01, p11), and as its control mesh.
        let tris = mesh.encode();
        let tri_id = rayfarm_core::AssetId::of(&tris);
        mesh.indices = vec![0, 1, 3, 2];
        let patch = mesh.encode();
        let patch_id = rayfarm_core::AssetId::of(&patch);
        s.assets = vec![(patch_id, patch), (tri_id, tris)];
        s.description.assets = vec![patch_id, tri_id];
        s.description.shapes[0].kind = ShapeKind::Bilinear { asset: patch_id };
        let mut sub = s.description.shapes[0].clone();
        sub.kind = ShapeKind::LoopSubdiv {
            asset: tri_id,
            levels: 2,
        };
        s.description.shapes.push(sub);
        assert!(validate(&s, &Limits::default()).is_ok());
        // Six indices are no whole number of patches.
        mesh.indices = vec![0, 1, 3, 2, 0, 1];
        let bad = mesh.encode();
        let bad_id = rayfarm_core::AssetId::of(&bad);
        s.assets[0] = (bad_id, bad);
        s.description.assets[0] = bad_id;
        s.description.shapes[0].kind = ShapeKind::Bilinear { asset: bad_id };
        let e = validate(&s, &Limits::default()).unwrap_err().0;
        assert!(e.contains("not a multiple of 4"), "{e}");
    }
}
