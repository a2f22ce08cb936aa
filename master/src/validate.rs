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
pub(crate) mod tests;
