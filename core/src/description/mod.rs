//! The scene description: what a scene *is*, as plain serialisable data.
//!
//! This is what the parser produces and what travels to workers. It owns no
//! acceleration structure, no decoded geometry and no texels: meshes and texture
//! images are [`AssetId`]s, the blake3 hash of their canonical bytes
//! ([`MeshData::encode`], [`crate::texture::ImageFile::encode`]), fetched from an
//! [`AssetStore`]. Building it into a renderable [`crate::Scene`] is a separate step
//! ([`crate::Scene::build`]). It must not grow caches or anything a worker can derive.
//! Materials' descriptions are in `material.rs`, textures' in `texture.rs` (re-exported here).

use std::collections::BTreeMap;
use std::sync::Arc;

use glam::{Mat4, Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// Linear sRGB (Rec. 709 primaries) triple: radiance, reflectance or intensity.
pub type Rgb = Vec3;

/// Content hash (blake3) of an asset's canonical bytes.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct AssetId(pub [u8; 32]);

impl AssetId {
    /// The id of `bytes`.
    pub fn of(bytes: &[u8]) -> Self {
        Self(*blake3::hash(bytes).as_bytes())
    }

    /// Lowercase hex, as used for cache file names.
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }
}

impl std::fmt::Debug for AssetId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "AssetId({})", &self.to_hex()[..12])
    }
}

/// A triangle mesh in object space: the one kind of external asset.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshData {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Per-vertex shading normals; empty or `positions.len()` long.
    pub normals: Vec<Vec3>,
    /// Per-vertex texture coordinates; empty or `positions.len()` long.
    pub uvs: Vec<Vec2>,
    /// Three vertex indices per triangle (quads are split before this point).
    pub indices: Vec<u32>,
}

impl MeshData {
    /// Canonical bytes (postcard), the ones [`AssetId`] hashes.
    pub fn encode(&self) -> Vec<u8> {
        postcard::to_stdvec(self).expect("MeshData always serialises")
    }

    /// Inverse of [`MeshData::encode`].
    pub fn decode(bytes: &[u8]) -> Result<Self, postcard::Error> {
        postcard::from_bytes(bytes)
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
}

/// Encoded assets by content hash. Cheap to clone.
#[derive(Clone, Debug, Default)]
pub struct AssetStore {
    assets: BTreeMap<AssetId, Arc<[u8]>>,
}

impl AssetStore {
    /// Adds `bytes` and returns their id (adding the same bytes twice is a no-op).
    pub fn insert(&mut self, bytes: Vec<u8>) -> AssetId {
        let id = AssetId::of(&bytes);
        self.assets.entry(id).or_insert_with(|| bytes.into());
        id
    }

    /// Adds a mesh in its canonical encoding.
    pub fn insert_mesh(&mut self, mesh: &MeshData) -> AssetId {
        self.insert(mesh.encode())
    }

    /// Adds bytes already known to hash to `id`; refuses them if they do not.
    pub fn insert_verified(&mut self, id: AssetId, bytes: Vec<u8>) -> Result<(), AssetId> {
        let actual = AssetId::of(&bytes);
        if actual != id {
            return Err(actual);
        }
        self.assets.insert(id, bytes.into());
        Ok(())
    }

    /// Drops `id` (a photon job's map once its pass is gathered); returns its bytes.
    pub fn remove(&mut self, id: &AssetId) -> Option<Arc<[u8]>> {
        self.assets.remove(id)
    }

    /// The bytes of `id`, if held.
    pub fn get(&self, id: &AssetId) -> Option<&Arc<[u8]>> {
        self.assets.get(id)
    }

    /// Whether `id` is held.
    pub fn contains(&self, id: &AssetId) -> bool {
        self.assets.contains_key(id)
    }

    /// Ids held, in order.
    pub fn ids(&self) -> impl Iterator<Item = &AssetId> {
        self.assets.keys()
    }

    /// Total bytes held.
    pub fn total_bytes(&self) -> usize {
        self.assets.values().map(|b| b.len()).sum()
    }
}

/// Everything needed to render one image, as data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneDescription {
    /// The camera.
    pub camera: CameraDesc,
    /// Image size and output name.
    pub film: FilmDesc,
    /// How sample positions are chosen.
    pub sampler: SamplerDesc,
    /// Pixel reconstruction filter.
    pub filter: FilterDesc,
    /// Light transport algorithm.
    pub integrator: IntegratorDesc,
    /// Textures, referenced by index from materials.
    pub textures: Vec<TextureDesc>,
    /// Materials, referenced by index from shapes.
    pub materials: Vec<MaterialDesc>,
    /// Shapes with their world transform; object instances are already flattened.
    pub shapes: Vec<ShapeDesc>,
    /// Lights that are not attached to shapes.
    pub lights: Vec<LightDesc>,
    /// Every asset the description references.
    pub assets: Vec<AssetId>,
    /// Spectra the file gave as spectra (named, sampled, blackbody), referenced by index
    /// from lights and materials: what spectral transport uses where RGB transport uses the
    /// RGB beside each reference.
    pub spectra: Vec<crate::spectrum::Spectrum>,
    /// Participating media (`MakeNamedMedium`), referenced by index from shapes'
    /// interfaces and the camera.
    #[serde(default)]
    pub media: Vec<MediumDesc>,
    /// The medium the camera sits in (the outside medium current at `Camera`).
    #[serde(default)]
    pub camera_medium: Option<u32>,
}

/// What an asset is, by what references it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AssetKind {
    /// A shape's [`MeshData`].
    Mesh,
    /// A texture's [`crate::texture::ImageFile`].
    Image,
    /// A `measured` material's [`crate::bsdf::measured::MeasuredTable`].
    Measured,
    /// A `nanovdb` medium's file, its own bytes ([`crate::volume::nanovdb`]).
    NanoVdb,
    /// A bilinear patch mesh: a [`MeshData`] whose `indices` hold four vertices a
    /// patch (p00, p10, p01, p11).
    Patches,
}

impl SceneDescription {
    /// The assets its shapes, textures, lights and materials reference, each once:
    /// meshes in the order shapes first use them, then images in the order of the
    /// textures, then the lights' images (environment, goniometric, projection) in their
    /// order, then area lights' images in the order of the shapes, then measured BRDFs in
    /// the order of the materials, then NanoVDB files in the order of the media.
    pub fn referenced_assets(&self) -> Vec<(AssetId, AssetKind)> {
        let mut seen = std::collections::HashSet::new();
        let meshes = self.shapes.iter().filter_map(|s| match s.kind {
            ShapeKind::Mesh { asset } => Some((asset, AssetKind::Mesh)),
            ShapeKind::Bilinear { asset } => Some((asset, AssetKind::Patches)),
            ShapeKind::LoopSubdiv { asset, .. } => Some((asset, AssetKind::Mesh)),
            _ => None,
        });
        let images = self.textures.iter().filter_map(|t| match t {
            TextureDesc::Image(i) => Some((i.asset, AssetKind::Image)),
            _ => None,
        });
        let environments = self.lights.iter().filter_map(|l| match l {
            LightDesc::Environment(e) => Some((e.asset, AssetKind::Image)),
            LightDesc::Goniometric(g) => Some((g.asset, AssetKind::Image)),
            LightDesc::Projection(p) => Some((p.asset, AssetKind::Image)),
            _ => None,
        });

        let emitters = self.shapes.iter().filter_map(|s| {
            let image = s.area_light.as_ref()?.image?;
            Some((image, AssetKind::Image))
        });
        let measured = self.materials.iter().filter_map(|m| match m {
            MaterialDesc::Measured { asset } => Some((*asset, AssetKind::Measured)),
            _ => None,
        });
        let grids = self.media.iter().filter_map(|m| match &m.kind {
            MediumKind::NanoVdb(v) => Some((v.asset, AssetKind::NanoVdb)),
            _ => None,
        });
        meshes
            .chain(images)
            .chain(environments)
            .chain(emitters)
            .chain(measured)
            .chain(grids)
            .filter(|(id, _)| seen.insert(*id))
            .collect()
    }
}

/// `Camera "perspective"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraDesc {
    /// The CTM at the `Camera` directive: world → camera space (pbrt's left-handed camera space,
    /// looking down +z, +y up).
    pub camera_from_world: Mat4,
    /// Full field of view in degrees, on the shorter image axis.
    pub fov_deg: f32,
    /// Thin-lens aperture radius; 0 is a pinhole.
    pub lens_radius: f32,
    /// Distance to the plane in focus.
    pub focal_distance: f32,
    /// `screenwindow` [x0, x1, y0, y1], if the scene gave one.
    pub screen_window: Option<[f32; 4]>,
    /// How the film maps to rays: pbrt-v4's camera type.
    #[serde(default)]
    pub projection: CameraProjection,
}

/// pbrt-v4's camera types.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum CameraProjection {
    /// `perspective`: rays from the eye through the screen window on z = 1, scaled by the fov.
    #[default]
    Perspective,
    /// `orthographic`: parallel rays along +z from the screen window on z = 0 (camera units).
    Orthographic,
    /// `spherical`: the whole sphere of directions over the full frame.
    Spherical(SphericalMapping),
    /// `realistic`: a lens system traced from the film.
    Realistic(RealisticDesc),
}

/// pbrt-v4's `realistic` camera as read: its lens file's elements and its aperture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RealisticDesc {
    /// The lens file's rows, front (scene side) to back: curvature radius, thickness, index
    /// of refraction, aperture diameter (mm; a radius of 0 is the aperture stop).
    pub elements: Vec<[f32; 4]>,
    /// `aperturediameter` (mm): the stop's opening, at most the file's.
    pub aperture_diameter_mm: f32,
    /// `focusdistance` (m).
    pub focus_distance: f32,
    /// The film's `diagonal` (mm).
    pub film_diagonal_mm: f32,
    /// `aperture`: the stop's shape.
    pub aperture: ApertureShape,
}

/// The shape of a realistic camera's aperture stop (pbrt-v4's built-in ones).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ApertureShape {
    /// The stop's circle (no `aperture` given).
    Circle,
    /// A Gaussian falloff towards the rim.
    Gaussian,
    /// A square of half the stop's width.
    Square,
    /// A regular pentagon.
    Pentagon,
    /// A five-pointed star.
    Star,
}

/// How a `spherical` camera lays the sphere of directions on the film.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SphericalMapping {
    /// pbrt-v4's default, the equal-area octahedral square (every pixel the same solid angle).
    EqualArea,
    /// Longitude across, latitude down.
    Equirectangular,
}

/// `Film "rgb"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilmDesc {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The scene's output file name (informative; the CLI decides where to write).
    pub filename: String,
    /// pbrt-v4's sensor: exposure and white balance.
    #[serde(default)]
    pub sensor: crate::film::SensorDesc,
    /// `cropwindow` / `pixelbounds`: the image is this part of a larger frame, and
    /// `width × height` is the part's size.
    #[serde(default)]
    pub crop: Option<CropDesc>,
}

/// The part of a frame a cropped film renders: the frame's size and the window, as
/// fractions (x0, x1, y0, y1; y down) of it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CropDesc {
    /// The whole frame's width in pixels (`xresolution`).
    pub full_width: u32,
    /// The whole frame's height in pixels (`yresolution`).
    pub full_height: u32,
    /// x0, x1, y0, y1 in [0, 1], x0 ≤ x1 and y0 ≤ y1.
    pub window: [f32; 4],
}

impl CropDesc {
    /// The frame's pixels it covers, as pbrt-v4 rounds them: columns `x0..x1`, rows
    /// `y0..y1` (each bound ⌈size × fraction⌉, less 10⁻⁴ of a pixel so that a
    /// `pixelbounds` read back as fractions gives its own pixels).
    pub fn pixel_bounds(&self) -> [u32; 4] {
        let [x0, x1, y0, y1] = self.window;
        let at = |size: u32, f: f32| {
            ((size as f64 * f.clamp(0.0, 1.0) as f64 - 1e-4)
                .ceil()
                .max(0.0) as u32)
                .min(size)
        };
        [
            at(self.full_width, x0),
            at(self.full_width, x1),
            at(self.full_height, y0),
            at(self.full_height, y1),
        ]
    }

    /// The part's size in pixels.
    pub fn size(&self) -> (u32, u32) {
        let [x0, x1, y0, y1] = self.pixel_bounds();
        (x1.saturating_sub(x0), y1.saturating_sub(y0))
    }
}

/// The sequence a pixel's samples come from (pbrt-v4's samplers; `sampler::sequences`
/// says how each is built).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SamplerKind {
    /// The default: Owen-scrambled Sobol' (0,2) points, padded per dimension pair
    /// (pbrt's "sobol", and "paddedsobol" with its default randomization).
    Sobol,
    /// Independent uniform random samples.
    Independent,
    /// pbrt's "paddedsobol" with another randomization than the default's.
    PaddedSobol {
        /// How the Sobol' values are randomized.
        randomization: Randomization,
    },
    /// pbrt's "zsobol": Morton-ordered Sobol' indices (blue noise across pixels).
    ZSobol {
        /// How the Sobol' values are randomized.
        randomization: Randomization,
    },
    /// pbrt's "halton": the Halton sequence over the image.
    Halton {
        /// How the digits are randomized (`FastOwen` is not one of Halton's).
        randomization: Randomization,
    },
    /// pbrt's "pmj02bn": progressive multi-jittered (0,2) points, without the blue-noise
    /// ordering of pbrt-v4's tables.
    Pmj02,
    /// pbrt's "stratified": `x` × `y` strata, jittered or centred.
    Stratified {
        /// Whether a sample is jittered within its stratum (else at its centre).
        jitter: bool,
        /// Strata across.
        x: u32,
        /// Strata down.
        y: u32,
    },
}

/// pbrt-v4's `randomization` of a sampler: how a low-discrepancy sequence is scrambled.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Randomization {
    /// `"none"`: the sequence itself (the same in every pixel where it is per pixel).
    None,
    /// `"permutedigits"`: a random permutation of each digit position's values.
    PermuteDigits,
    /// `"fastowen"`: nested uniform scrambling by a hash of the reversed bits.
    FastOwen,
    /// `"owen"`: nested uniform scrambling, a hash per digit and prefix.
    Owen,
}

/// `Sampler`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SamplerDesc {
    /// Which sequence.
    pub kind: SamplerKind,
    /// Samples per pixel.
    pub samples_per_pixel: u32,
    /// Seed; every sample is a pure function of (pixel, sample index, seed).
    pub seed: u64,
}

/// Reconstruction filter shape. Each has pbrt-v4's default radius when the scene gives none.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum FilterKind {
    /// Box, default radius 0.5.
    Box,
    /// Triangle (tent), default radius 2.
    Triangle,
    /// Gaussian with `sigma` (default 0.5), default radius 1.5.
    Gaussian {
        /// Standard deviation in pixels.
        sigma: f32,
    },
    /// Mitchell–Netravali with `b`, `c` (default 1/3, 1/3), default radius 2.
    Mitchell {
        /// B parameter.
        b: f32,
        /// C parameter.
        c: f32,
    },
}

/// `PixelFilter`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilterDesc {
    /// The shape.
    pub kind: FilterKind,
    /// Radius in pixels, x and y.
    pub radius: [f32; 2],
}

/// Integrators we implement.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum IntegratorKind {
    /// Unidirectional path tracing with MIS and Russian roulette.
    Path,
    /// pbrt-v4's `"sppm"`, rendered as probabilistic progressive photon mapping: one photon
    /// pass per sample index, with a shrinking radius ([`crate::photon`]).
    Sppm(PhotonDesc),
    /// `"photonmap"`, a rayfarm name (pbrt-v4 has none): Jensen's photon mapping, one
    /// photon pass, caustics from a caustic map, indirect light by final gather.
    PhotonMap(PhotonDesc),
    /// `"causticpath"`, a rayfarm name: path tracing for all light but caustics, which come
    /// from a progressive caustic photon map, one pass per sample index with a shrinking
    /// radius ([`crate::photon`]). Consistent, not unbiased: it converges to what `"path"`
    /// converges to, and far faster where a caustic is seen through diffuse surfaces.
    CausticPath(CausticDesc),
    /// pbrt-v4's `"volpath"`: path tracing through participating media ([`crate::volume`]).
    /// A scene without media renders exactly as [`IntegratorKind::Path`].
    VolPath,
}

/// `"causticpath"`'s parameters (pbrt-v4's SPPM names).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CausticDesc {
    /// `"float radius"`: the search radius of the first pass, in world units; `None` (not
    /// given) means [`CausticDesc::AUTO_RADIUS`] of the scene's bounding-box diagonal.
    pub radius: Option<f32>,
    /// `"integer photonsperiteration"`: photon paths shot per pass; `None` (−1, the
    /// default) means a quarter as many as the film has pixels (aimed at the shapes a
    /// caustic begins on, nearly every one lands in the map).
    pub photons_per_pass: Option<u32>,
}

impl CausticDesc {
    /// The first pass's radius, as a fraction of the scene's diagonal, when none is given.
    pub const AUTO_RADIUS: f32 = 1.0 / 200.0;
    /// Pixels per photon path of a pass, when `photonsperiteration` is not given.
    pub const PIXELS_PER_PHOTON: u64 = 4;
}

/// Photon-mapping parameters, with pbrt-v4's `SPPMIntegrator` names.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhotonDesc {
    /// `"float radius"` (default 1): the search radius of the first pass, in world units.
    pub radius: f32,
    /// `"integer photonsperiteration"`: photons shot per pass; `None` (pbrt's −1, the
    /// default) means as many as the film has pixels.
    pub photons_per_pass: Option<u32>,
}

/// `Integrator`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IntegratorDesc {
    /// Which algorithm.
    pub kind: IntegratorKind,
    /// pbrt's `maxdepth`: the number of scattering events after the camera ray (default 5).
    pub max_depth: u32,
    /// `"integer rrdepth"`, a rayfarm extension (pbrt-v4 has no such parameter): Russian
    /// roulette may end a path after its `rr_depth`-th scattering event, counted as
    /// `max_depth` counts, and not before. pbrt-v4 starts at 2; Mitsuba 3's `rr_depth`
    /// (default 5) counts the same way.
    #[serde(default = "IntegratorDesc::default_rr_depth")]
    pub rr_depth: u32,
    /// pbrt-v4's `maxcomponentvalue` (a `Film` parameter there; rayfarm also reads it from
    /// `Integrator`): a camera sample whose largest RGB component exceeds it is scaled down
    /// so that it equals it. `None` (pbrt's default, infinity) leaves samples unclamped.
    /// Clamping trades bias for the variance of fireflies; only a scene that asks gets it.
    #[serde(default)]
    pub max_component_value: Option<f32>,
    /// Name the scene asked for, when it was mapped to a different [`IntegratorKind`].
    pub requested: Option<String>,
    /// How paths carry colour.
    pub colour: ColourMode,
    /// pbrt-v4's `lightsampler`: how a shading point chooses the light it samples.
    #[serde(default)]
    pub light_sampler: LightSamplerKind,
}

/// pbrt-v4's `lightsampler` names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum LightSamplerKind {
    /// `"bvh"` (pbrt-v4's default): a tree of the lights' bounds, chosen by importance
    /// from the shading point; lights at infinity 1 / (n + 1) each.
    #[default]
    Bvh,
    /// `"power"`: every light in proportion to its power.
    Power,
    /// `"uniform"`: every light alike.
    Uniform,
}

impl LightSamplerKind {
    /// By pbrt-v4's name.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "bvh" => Some(Self::Bvh),
            "power" => Some(Self::Power),
            "uniform" => Some(Self::Uniform),
            _ => None,
        }
    }
}

/// How paths carry colour.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ColourMode {
    /// Radiance at sampled wavelengths, as pbrt-v4 renders: reflectances and emission
    /// upsampled from RGB, named spectra sampled, the film's sensor integrating the
    /// colour-matching functions. The default for pbrt-v4 files.
    Spectral,
    /// Linear sRGB channels, as Tungsten and Mitsuba's RGB variants render: faster, and
    /// what RGB references show. Photon integrators always carry RGB.
    #[default]
    Rgb,
}

impl ColourMode {
    /// By the name the CLI takes (`spectral`, `rgb`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "spectral" => Some(Self::Spectral),
            "rgb" => Some(Self::Rgb),
            _ => None,
        }
    }
}

/// A light's emission as the file gave it, a spectrum: entry `spectrum` of
/// [`SceneDescription::spectra`] times `scale` (the light's `scale` over the spectrum's
/// photometric integral, pbrt-v4's normalisation; the RGB beside it has luminance `scale`'s).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightSpectrum {
    /// Index into [`SceneDescription::spectra`].
    pub spectrum: u32,
    /// Factor on its values.
    pub scale: f32,
}

impl IntegratorDesc {
    /// `rr_depth` when the scene does not give `rrdepth`.
    pub const DEFAULT_RR_DEPTH: u32 = 5;

    fn default_rr_depth() -> u32 {
        Self::DEFAULT_RR_DEPTH
    }
}

mod material;
mod medium;
mod texture;

pub use material::*;
pub use medium::*;
pub use texture::*;

/// A diffuse area light bound to one shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AreaLightDesc {
    /// Emitted radiance, already multiplied by `scale`.
    pub radiance: Rgb,
    /// Emit from both sides; otherwise only on the side the surface normal faces.
    pub two_sided: bool,
    /// The emission as a spectrum, when the file gave one.
    pub spectrum: Option<LightSpectrum>,
    /// `power` (> 0): each shape's emission (each triangle's, as pbrt-v4 makes one light
    /// a triangle) is scaled at build so that it emits this much, by luminance.
    #[serde(default)]
    pub power: Option<f32>,
    /// `filename`: an image ([`AssetKind::Image`]) whose texels, at the surface's
    /// (u, 1 − v) bilinearly, are the emitted radiance times `scale`, which `radiance`
    /// then holds as (scale, scale, scale).
    #[serde(default)]
    pub image: Option<AssetId>,
}

/// Geometric kinds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ShapeKind {
    /// A triangle mesh asset.
    Mesh {
        /// The mesh's [`MeshData`] bytes.
        asset: AssetId,
    },
    /// Full sphere about the object-space origin (a partial one is a [`ShapeKind::Quadric`]).
    Sphere {
        /// Radius.
        radius: f32,
    },
    /// Disk (annulus) in the object-space plane z = height, normal +z.
    Disk {
        /// z of the disk plane.
        height: f32,
        /// Outer radius.
        radius: f32,
        /// Inner radius.
        inner_radius: f32,
    },
    /// A partial sphere or disk, or a cylinder ([`Quadric`]).
    Quadric(Quadric),
    /// Bilinear patches: an [`AssetKind::Patches`] asset.
    Bilinear {
        /// The patches' [`MeshData`] bytes (four indices a patch).
        asset: AssetId,
    },
    /// pbrt-v4's `loopsubdiv`: a control mesh subdivided `levels` times where the scene
    /// is built ([`crate::scene`]), to its limit positions and normals.
    LoopSubdiv {
        /// The control mesh's [`MeshData`] bytes (triangles, positions only).
        asset: AssetId,
        /// Subdivision levels.
        levels: u32,
    },
}

/// pbrt-v4's quadrics beyond the full sphere and disk, in object space; angles in
/// radians, already clamped to [0, 2π], z ranges ordered.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Quadric {
    /// The part of a sphere about the origin with z in [z_min, z_max] and φ ≤ φ_max.
    Sphere {
        /// Radius.
        radius: f32,
        /// Lowest z (≥ −radius).
        z_min: f32,
        /// Highest z (≤ radius).
        z_max: f32,
        /// Largest φ.
        phi_max: f32,
    },
    /// The part of the cylinder x² + y² = r² about the z axis with z in [z_min, z_max]
    /// and φ ≤ φ_max (no caps).
    Cylinder {
        /// Radius.
        radius: f32,
        /// Lowest z.
        z_min: f32,
        /// Highest z.
        z_max: f32,
        /// Largest φ.
        phi_max: f32,
    },
    /// A sector of an annulus in the plane z = height, normal +z.
    Disk {
        /// z of the plane.
        height: f32,
        /// Outer radius.
        radius: f32,
        /// Inner radius.
        inner_radius: f32,
        /// Largest φ.
        phi_max: f32,
    },
}

/// One shape in the world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapeDesc {
    /// Geometry.
    pub kind: ShapeKind,
    /// Object → world.
    pub world_from_object: Mat4,
    /// Index into [`SceneDescription::materials`].
    pub material: u32,
    /// Emission, if this shape is an area light.
    pub area_light: Option<AreaLightDesc>,
    /// pbrt's `ReverseOrientation` (flips which side is the front for emission and normals).
    pub reverse_orientation: bool,
    /// pbrt-v4's `alpha` cutout (`None`: opaque): where it is below 1 a ray passes with
    /// probability 1 − alpha, by a hash of the ray ([`crate::surface::alpha`]); an area
    /// light's emission is masked by it too.
    pub alpha: Option<FloatTexture>,
    /// The media on its two sides, when they differ (`MediumInterface`).
    #[serde(default)]
    pub medium_interface: Option<MediumInterfaceDesc>,
}

/// Lights that are not attached to shapes. Intensities already include `scale`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum LightDesc {
    /// Isotropic point light.
    Point {
        /// World-space position.
        position: Vec3,
        /// Radiant intensity.
        intensity: Rgb,
        /// The emission as a spectrum, when the file gave one.
        spectrum: Option<LightSpectrum>,
    },
    /// Spot light with pbrt's smooth falloff between `cone_delta` and `cone_angle`.
    Spot {
        /// World-space position.
        position: Vec3,
        /// World-space unit direction of the axis.
        direction: Vec3,
        /// Radiant intensity on the axis.
        intensity: Rgb,
        /// The emission as a spectrum, when the file gave one.
        spectrum: Option<LightSpectrum>,
        /// Total cone half-angle in degrees.
        cone_angle_deg: f32,
        /// Width of the falloff band in degrees.
        cone_delta_deg: f32,
    },
    /// Directional light.
    Distant {
        /// World-space unit direction the light travels *from* (towards the light).
        to_light: Vec3,
        /// Radiance-like irradiance scale.
        radiance: Rgb,
        /// The emission as a spectrum, when the file gave one.
        spectrum: Option<LightSpectrum>,
    },
    /// Uniform environment light.
    Infinite {
        /// Constant radiance.
        radiance: Rgb,
        /// The emission as a spectrum, when the file gave one.
        spectrum: Option<LightSpectrum>,
    },
    /// Environment map (`"infinite"` with a `filename`): a square image in pbrt-v4's
    /// equal-area octahedral parameterisation, as an [`AssetKind::Image`] asset.
    Environment(EnvironmentDesc),
    /// `"goniometric"`: a point light whose intensity an equal-area square image shapes.
    Goniometric(GoniometricDesc),
    /// `"projection"`: a point light projecting an image.
    Projection(ProjectionDesc),
}

/// A goniometric light's description ([`crate::light::GoniometricLight`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GoniometricDesc {
    /// The square image ([`AssetKind::Image`]), equal-area octahedral.
    pub asset: AssetId,
    /// Light space → world (the CTM at the `LightSource`): its origin is the light's
    /// position, its rotation the image's orientation.
    pub world_from_light: Mat4,
    /// `I` × `scale`.
    pub intensity: Rgb,
    /// `I` as a spectrum, when the file gave one.
    pub spectrum: Option<LightSpectrum>,
    /// `power` (> 0): the intensity is scaled at build to emit this much.
    pub power: Option<f32>,
}

/// A projection light's description ([`crate::light::ProjectionLight`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProjectionDesc {
    /// The projected image ([`AssetKind::Image`]).
    pub asset: AssetId,
    /// Light space → world (the CTM at the `LightSource`); the light looks down its +z.
    pub world_from_light: Mat4,
    /// `scale`.
    pub scale: f32,
    /// `fov`: full field of view in degrees on the image's shorter axis.
    pub fov_deg: f32,
    /// `power` (> 0): the image is scaled at build to emit this much.
    pub power: Option<f32>,
}

/// An environment map's description: what [`crate::light::EnvironmentMap`] is built from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvironmentDesc {
    /// The image file ([`crate::texture::ImageFile`]'s canonical bytes).
    pub asset: AssetId,
    /// Light space → world (the CTM at the `LightSource`); only its linear part counts.
    pub world_from_light: Mat4,
    /// `scale`: multiplies every texel.
    pub scale: f32,
    /// `illuminance` (lux, > 0): the map is scaled so that an upward-facing patch
    /// receives it from the upper hemisphere (computed from the texels at build).
    pub illuminance: Option<f32>,
    /// `portal`: four world-space corners of the rectangle the map is seen through.
    pub portal: Option<[Vec3; 4]>,
}
