//! The scene description: what a scene *is*, as plain serialisable data.
//!
//! This is what the parser produces and what travels to workers. It owns no
//! acceleration structure, no decoded geometry and no texels: meshes and texture
//! images are [`AssetId`]s, the blake3 hash of their canonical bytes
//! ([`MeshData::encode`], [`crate::texture::ImageFile::encode`]), fetched from an
//! [`AssetStore`]. Building it into a renderable [`crate::Scene`] is a separate step
//! ([`crate::Scene::build`]). It must not grow caches or anything a worker can derive.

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
}

/// What an asset is, by what references it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AssetKind {
    /// A shape's [`MeshData`].
    Mesh,
    /// A texture's [`crate::texture::ImageFile`].
    Image,
}

impl SceneDescription {
    /// The assets its shapes and textures reference, each once: meshes in the order
    /// shapes first use them, then images in the order of the textures.
    pub fn referenced_assets(&self) -> Vec<(AssetId, AssetKind)> {
        let mut seen = std::collections::HashSet::new();
        let meshes = self.shapes.iter().filter_map(|s| match s.kind {
            ShapeKind::Mesh { asset } => Some((asset, AssetKind::Mesh)),
            _ => None,
        });
        let images = self.textures.iter().filter_map(|t| match t {
            TextureDesc::Image(i) => Some((i.asset, AssetKind::Image)),
            _ => None,
        });
        meshes
            .chain(images)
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
}

/// Sampler kinds we implement. Unknown pbrt samplers map to the nearest, with a warning.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SamplerKind {
    /// Owen-scrambled Sobol' (0,2) points, padded per dimension pair (pbrt's "sobol",
    /// "zsobol", "paddedsobol", "pmj02bn" all map here).
    Sobol,
    /// Independent uniform random samples.
    Independent,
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

/// Microfacet roughness as written in the scene, before `remaproughness`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Roughness {
    /// Along u.
    pub u: FloatTexture,
    /// Along v.
    pub v: FloatTexture,
    /// pbrt's `remaproughness` (default true): treat u, v as perceptual roughness.
    pub remap: bool,
    /// Normal distribution. pbrt-v4 files always give Trowbridge–Reitz; Beckmann exists for
    /// scenes converted from renderers that default to it (Tungsten, Mitsuba).
    #[serde(default)]
    pub distribution: MicrofacetKind,
}

/// Microfacet normal distributions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum MicrofacetKind {
    /// Trowbridge–Reitz (GGX): long tails.
    #[default]
    TrowbridgeReitz,
    /// Beckmann–Spizzichino: Gaussian slopes, short tails.
    Beckmann,
}

/// Conductor optical constants.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ConductorSpec {
    /// Complex index of refraction, per RGB channel.
    EtaK {
        /// Real part.
        eta: Rgb,
        /// Imaginary part (absorption).
        k: Rgb,
    },
    /// Artist reflectance at normal incidence (pbrt's `reflectance`).
    Reflectance(RgbTexture),
    /// Complex index of refraction with the Fresnel term scaled per channel: Tungsten's
    /// `albedo` and Mitsuba's `specular_reflectance` on a conductor. pbrt-v4 has no such
    /// parameter and no parser produces it; it exists for references those renderers made.
    ScaledEtaK {
        /// Real part.
        eta: Rgb,
        /// Imaginary part (absorption).
        k: Rgb,
        /// Factor on the Fresnel reflectance, per channel, in [0, 1].
        scale: Rgb,
    },
    /// Complex index of refraction given as spectra (pbrt-v4's `metal-Cu-eta`, sampled
    /// data): their RGB fits for RGB transport, the spectra for spectral transport.
    Measured {
        /// Real part, RGB.
        eta: Rgb,
        /// Imaginary part, RGB.
        k: Rgb,
        /// Indices of eta's and k's spectra in [`SceneDescription::spectra`].
        spectra: [u32; 2],
    },
}

/// Materials we implement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum MaterialDesc {
    /// Lambertian.
    Diffuse {
        /// Albedo.
        reflectance: RgbTexture,
    },
    /// Dielectric interface (smooth when roughness is zero).
    Dielectric {
        /// Relative index of refraction (inside over outside); for a spectrum, its value
        /// at the d line (587.6 nm), what RGB transport uses.
        eta: f32,
        /// Microfacet roughness.
        roughness: Roughness,
        /// `eta` as a spectrum varying with λ (a named glass, sampled data), index into
        /// [`SceneDescription::spectra`]: spectral transport disperses.
        dispersion: Option<u32>,
    },
    /// Thin dielectric slab (smooth).
    ThinDielectric {
        /// Index of refraction.
        eta: f32,
    },
    /// Metal.
    Conductor {
        /// Optical constants.
        spec: ConductorSpec,
        /// Microfacet roughness.
        roughness: Roughness,
    },
    /// `interface` or `none`: no surface, only a boundary rays pass straight through.
    Interface,
    /// `mix`: per hit, one of two materials, the second with probability `amount`
    /// (pbrt-v4's deterministic choice by a hash of the hit point and direction).
    Mix {
        /// Indices into [`SceneDescription::materials`].
        materials: [u32; 2],
        /// Probability of the second.
        amount: FloatTexture,
    },
    /// `diffusetransmission`: Lambertian reflection and Lambertian transmission.
    DiffuseTransmission {
        /// Reflected albedo (times `scale`, clamped to [0, 1] per hit).
        reflectance: RgbTexture,
        /// Transmitted albedo (times `scale`, clamped to [0, 1] per hit).
        transmittance: RgbTexture,
        /// Factor on both.
        scale: f32,
    },
    /// pbrt-v4's `coateddiffuse`: a dielectric coat over a diffuse base.
    CoatedDiffuse {
        /// The base's albedo.
        reflectance: RgbTexture,
        /// The coat's microfacet roughness.
        roughness: Roughness,
        /// The coat's index of refraction.
        eta: f32,
        /// The slab between coat and base.
        layer: LayerDesc,
    },
    /// pbrt-v4's `coatedconductor`: a dielectric coat over a conductor.
    CoatedConductor {
        /// The coat's microfacet roughness (`interface.*roughness`).
        interface_roughness: Roughness,
        /// The coat's index of refraction (`interface.eta`).
        interface_eta: f32,
        /// The conductor's constants (`conductor.eta`/`conductor.k` or `reflectance`),
        /// relative to the outside as written; the material divides them by the coat's.
        conductor: ConductorSpec,
        /// The conductor's roughness (`conductor.*roughness`).
        conductor_roughness: Roughness,
        /// The slab between coat and base.
        layer: LayerDesc,
    },
    /// A material with pbrt-v4's `displacement` (bump mapping) or `normalmap`: the
    /// shading normal is perturbed before `material`'s BSDF is built
    /// ([`crate::surface::bump`]).
    Bumped {
        /// Index into [`SceneDescription::materials`] (never a `mix` or another `Bumped`).
        material: u32,
        /// Displacement along the normal (ignored when there is a normal map, as in pbrt-v4).
        displacement: Option<FloatTexture>,
        /// Index into [`SceneDescription::textures`] of the normal map: a linear RGB
        /// image texture in tangent space (x along ∂p/∂u, z along the normal).
        normal_map: Option<u32>,
    },
}

/// The slab of pbrt-v4's layered materials and the estimator's effort.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LayerDesc {
    /// Thickness in mean free paths (default 0.01).
    pub thickness: f32,
    /// Single-scattering albedo (default 0: absorbing only).
    pub albedo: RgbTexture,
    /// Henyey–Greenstein asymmetry (default 0).
    pub g: f32,
    /// Most scattering events of a walk (default 10).
    pub max_depth: u32,
    /// Walks per f and pdf estimate (default 1).
    pub n_samples: u32,
}

/// A diffuse area light bound to one shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AreaLightDesc {
    /// Emitted radiance, already multiplied by `scale`.
    pub radiance: Rgb,
    /// Emit from both sides; otherwise only on the side the surface normal faces.
    pub two_sided: bool,
    /// The emission as a spectrum, when the file gave one.
    pub spectrum: Option<LightSpectrum>,
}

/// Geometric kinds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ShapeKind {
    /// A triangle mesh asset.
    Mesh {
        /// The mesh's [`MeshData`] bytes.
        asset: AssetId,
    },
    /// Full sphere about the object-space origin (partial spheres are refused at parse time).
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
}
