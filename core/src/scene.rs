//! Building: a [`SceneDescription`] + its assets → a renderable [`Scene`].
//!
//! Owns the step that pbrt-v4 calls creating the scene: decoding mesh and image assets,
//! transforming them to world space, building the BVH, resolving materials and lights
//! and the camera (textures in `scene/textures.rs`, measured BRDFs' tables in
//! `scene/measured.rs`, lights and their emission spectra in `scene/lights.rs`). Workers run it once per job. It must not parse files (that is
//! [`crate::parse`]) nor render (that is [`crate::render`]).
//!
//! Everything is built in pbrt-v4's default rendering space, "cameraworld": world space
//! translated so that the camera sits at the origin, the translation composed with each
//! shape's transform in f64. A scene far from the world origin (a Cornell box at 1e5)
//! then renders with the precision of one at the origin: its vertices are not rounded
//! to the f32 spacing at 1e5 (1/128), and hit points' error bounds, hence ray-spawn
//! offsets, stay proportional to the distance from the camera.

use std::sync::Arc;

use glam::{DMat4, DVec3, Mat4, Vec3, Vec3A};
use thiserror::Error;

use crate::camera::Camera;
use crate::description::{
    AssetId, AssetStore, CameraDesc, LightDesc, MeshData, SamplerKind, SceneDescription, ShapeKind,
    TextureDesc,
};
use crate::filter::Filter;
use crate::geometry::{
    Accel, BilinearMesh, Disk, QuadricShape, Shape, Sphere, SurfaceHit, TriangleMesh,
};
use crate::light::{Light, LightSampler};
use crate::material::Material;

mod lights;
mod measured;
pub mod subdivide;
mod textures;
use crate::texture::Texture;
use lights::{
    add_area_lights, emission_of, emitter_image, environment_light, goniometric_light,
    projection_light, spectral_transport,
};
use textures::build_textures;

/// Why a description could not be built.
#[derive(Debug, Error)]
pub enum BuildError {
    /// A referenced asset is not in the store.
    #[error("asset {0:?} is referenced by shape {1} but was not provided")]
    MissingAsset(AssetId, usize),
    /// A texture reads a texture after it, or nests too deep
    /// ([`crate::texture::check_references`]).
    #[error("textures: {0}")]
    BadTexture(String),
    /// A `mix` material names a material that does not exist, or nests too deep.
    #[error("materials: {0}")]
    BadMixMaterial(String),
    /// A texture's image is not in the store.
    #[error("asset {0:?} is referenced by texture {1} but was not provided")]
    MissingImage(AssetId, usize),
    /// An asset's bytes do not decode as an image.
    #[error("asset {id:?} (texture {texture}) is not a valid image: {reason}")]
    BadImage {
        /// The asset.
        id: AssetId,
        /// Index of the texture using it.
        texture: usize,
        /// What is wrong.
        reason: String,
    },
    /// An asset's bytes do not decode as a mesh.
    #[error("asset {id:?} (shape {shape}) is not a valid mesh: {reason}")]
    BadMesh {
        /// The asset.
        id: AssetId,
        /// Index of the shape using it.
        shape: usize,
        /// What is wrong.
        reason: String,
    },
    /// A `measured` material's table is not in the store.
    #[error("asset {0:?} is referenced by material {1} but was not provided")]
    MissingMeasured(AssetId, usize),
    /// An asset's bytes do not decode as a measured BRDF.
    #[error("asset {id:?} (material {material}) is not a valid measured BRDF: {reason}")]
    BadMeasured {
        /// The asset.
        id: AssetId,
        /// Index of the material using it.
        material: usize,
        /// What is wrong.
        reason: String,
    },
    /// A shape names a material that does not exist.
    #[error("shape {shape} uses material {material}, but the scene has {count}")]
    BadMaterial {
        /// Index of the shape.
        shape: usize,
        /// The material index.
        material: u32,
        /// Number of materials.
        count: usize,
    },
    /// An environment map's asset is missing, does not decode, or is no equal-area square.
    #[error("light {light}: {reason}")]
    BadLight {
        /// Index of the light in the description.
        light: usize,
        /// What is wrong.
        reason: String,
    },
    /// A medium's NanoVDB asset is missing or does not decode.
    #[error("medium {medium}: {reason}")]
    BadMedium {
        /// Index of the medium in the description.
        medium: usize,
        /// What is wrong.
        reason: String,
    },
    /// An area light's emission image is missing or does not decode.
    #[error("shape {shape}'s area light: {reason}")]
    BadAreaLight {
        /// Index of the shape.
        shape: usize,
        /// What is wrong.
        reason: String,
    },
    /// A realistic camera's lens system cannot focus where asked or passes no light.
    #[error("camera: {0}")]
    BadCamera(String),
    /// The film has no pixels.
    #[error("film resolution {0}×{1} is empty")]
    EmptyFilm(u32, u32),
    /// A parameter that sizes an allocation or a loop is past its bound
    /// ([`crate::bounds::check`]).
    #[error("{0}")]
    OutOfBounds(String),
}

/// A scene ready to render. Immutable and shared by all render threads.
pub struct Scene {
    pub(crate) accel: Accel,
    pub(crate) textures: Vec<Texture>,
    pub(crate) materials: Vec<Material>,
    /// Some material is bump or normal mapped ([`crate::surface::bump`]): hits need
    /// their shading normal perturbed before a BSDF is built.
    pub(crate) bumped: bool,
    /// Material of each shape (indices into `materials`).
    pub(crate) shape_material: Vec<u32>,
    /// First light index of each emissive shape (meshes: one light per triangle, in order).
    pub(crate) shape_light: Vec<Option<u32>>,
    pub(crate) lights: Vec<Light>,
    /// Area lights on shapes with alpha ([`crate::surface::alpha`]); empty in most scenes.
    pub(crate) light_cutouts: crate::surface::alpha::LightCutouts,
    pub(crate) chooser: LightSampler,
    /// Indices of lights that a ray escaping the scene sees.
    pub(crate) infinite_lights: Vec<u32>,
    pub(crate) camera: Camera,
    /// The camera's footprint approximation, only when a texture filters over one
    /// ([`crate::differentials`]).
    /// The frame's pixel a cropped film's (0, 0) is ((0, 0) uncropped).
    pub(crate) crop_origin: (u32, u32),
    /// The film's crop, if it is part of a frame.
    crop: Option<crate::description::CropDesc>,
    pub(crate) footprints: Option<crate::camera::CameraDifferentials>,
    pub(crate) filter: Filter,
    pub(crate) sampler: SamplerKind,
    pub(crate) seed: u64,
    pub(crate) max_depth: u32,
    /// First depth at which Russian roulette may end a path (`IntegratorDesc::rr_depth`).
    pub(crate) rr_depth: u32,
    /// Largest RGB component a camera sample may carry (`IntegratorDesc::max_component_value`).
    pub(crate) max_component_value: Option<f32>,
    /// The film's sensor on each camera sample, `None` for the identity
    /// ([`crate::film::SensorDesc::matrix`]); RGB transport only.
    pub(crate) sensor: Option<glam::Mat3>,
    /// What spectral transport reads; `None` when paths carry RGB.
    pub(crate) spectral: Option<crate::spectrum::SpectralScene>,
    /// Media, for `"volpath"` in a scene that has them; `None` renders with the path
    /// tracer ([`crate::volume`]).
    pub(crate) media: Option<crate::volume::SceneMedia>,
    /// Photon settings; `None` for path tracing (no photon is ever shot).
    photons: Option<crate::photon::PhotonSetup>,
    /// `"causticpath"` only: where caustic photons are aimed ([`crate::photon::aim`]).
    pub(crate) photon_targets: Vec<crate::photon::aim::Target>,
    /// Photon scenes only: the photon light chooser and the scene's centre.
    pub(crate) photon_lights: crate::photon::infinite::PhotonLights,
    width: u32,
    height: u32,
    spp: u32,
    triangles: usize,
    /// What the build could not honour exactly.
    pub warnings: Vec<String>,
}

impl Scene {
    /// Builds a description whose assets are all in `assets`.
    pub fn build(desc: &SceneDescription, assets: &AssetStore) -> Result<Scene, BuildError> {
        let (width, height) = (desc.film.width, desc.film.height);
        if width == 0 || height == 0 {
            return Err(BuildError::EmptyFilm(width, height));
        }
        // Before anything is allocated: a description from elsewhere may ask for anything.
        crate::bounds::check(desc).map_err(BuildError::OutOfBounds)?;
        crate::texture::check_references(&desc.textures).map_err(BuildError::BadTexture)?;
        let filter = Filter::new(&desc.filter).map_err(BuildError::OutOfBounds)?;
        let mut warnings = Vec::new();
        let mut materials = Material::build_all(&desc.materials, &mut warnings)
            .map_err(BuildError::BadMixMaterial)?;
        let measured = measured::build_measured(&desc.materials, assets)?;
        if !measured.is_empty() {
            materials
                .iter_mut()
                .for_each(|m| m.resolve_measured(&measured));
        }
        let spectral = spectral_transport(desc, &mut warnings);
        let mut spectra = desc.spectra.clone();
        if spectral {
            for m in &mut materials {
                m.measure_conductors(&mut spectra);
            }
        }
        let mut emission = spectral.then(Vec::new);
        let render_from_world = render_from_world(&desc.camera);
        let mut shapes = Vec::with_capacity(desc.shapes.len());
        let mut shape_material = Vec::with_capacity(desc.shapes.len());
        let mut triangles = 0;
        for (i, s) in desc.shapes.iter().enumerate() {
            if s.material as usize >= materials.len() {
                return Err(BuildError::BadMaterial {
                    shape: i,
                    material: s.material,
                    count: materials.len(),
                });
            }
            let flip = s.reverse_orientation ^ swaps_handedness(&s.world_from_object);
            let render_from_object = render_from_world * s.world_from_object.as_dmat4();
            let shape = match &s.kind {
                ShapeKind::Mesh { asset } => {
                    let mesh = mesh_asset(assets, *asset, i, 3)?;
                    triangles += mesh.triangle_count();
                    Shape::Mesh(to_render(
                        &mesh,
                        &render_from_object,
                        flip,
                        i,
                        &mut warnings,
                    ))
                }
                ShapeKind::Sphere { radius } => Shape::Sphere(Sphere {
                    world_from_object: render_from_object.as_mat4(),
                    radius: *radius,
                    flip_normals: flip,
                }),
                ShapeKind::Disk {
                    height,
                    radius,
                    inner_radius,
                } => Shape::Disk(Disk {
                    world_from_object: render_from_object.as_mat4(),
                    height: *height,
                    radius: *radius,
                    inner_radius: *inner_radius,
                    flip_normals: flip,
                }),
                ShapeKind::Quadric(kind) => Shape::Quadric(QuadricShape {
                    world_from_object: render_from_object.as_mat4(),
                    kind: *kind,
                    flip_normals: flip,
                }),
                ShapeKind::LoopSubdiv { asset, levels } => {
                    let control = mesh_asset(assets, *asset, i, 3)?;
                    let mut mesh = subdivide::loop_subdivide(&control, *levels).map_err(|e| {
                        BuildError::BadMesh {
                            id: *asset,
                            shape: i,
                            reason: format!("loopsubdiv: {e}"),
                        }
                    })?;
                    if s.reverse_orientation {
                        // pbrt-v4 reverses a mesh's normals with its orientation.
                        mesh.normals.iter_mut().for_each(|n| *n = -*n);
                    }
                    triangles += mesh.triangle_count();
                    Shape::Mesh(to_render(
                        &mesh,
                        &render_from_object,
                        flip,
                        i,
                        &mut warnings,
                    ))
                }
                ShapeKind::Bilinear { asset } => {
                    let mesh = mesh_asset(assets, *asset, i, 4)?;
                    // A patch costs about what its two triangles would.
                    triangles += 2 * mesh.indices.len() / 4;
                    Shape::Bilinear(patches_to_render(
                        &mesh,
                        &render_from_object,
                        flip,
                        s.reverse_orientation,
                        i,
                        &mut warnings,
                    ))
                }
            };
            shapes.push(shape);
            shape_material.push(s.material);
        }
        let textures = build_textures(
            &desc.textures,
            assets,
            render_from_world.inverse().as_mat4(),
        )?;
        let mut accel = Accel::build(shapes);
        let alpha: Vec<_> = desc.shapes.iter().map(|s| s.alpha).collect();
        if alpha.iter().any(Option::is_some) {
            let cut: Vec<bool> = alpha.iter().map(Option::is_some).collect();
            let test = crate::surface::alpha::AlphaTest::new(alpha, textures.clone());
            accel.set_cutouts(&cut, std::sync::Arc::new(test));
        }
        let (lo, hi) = accel.bounds();
        let scene_radius = if lo.cmple(hi).all() {
            ((hi - lo).length() * 0.5).max(1e-3)
        } else {
            1.0
        };

        let mut lights = Vec::new();
        let mut shape_light = vec![None; desc.shapes.len()];
        let mut light_cutouts = crate::surface::alpha::LightCutouts::default();
        for (i, s) in desc.shapes.iter().enumerate() {
            let Some(area) = &s.area_light else { continue };
            let first = lights.len() as u32;
            shape_light[i] = Some(first);
            let image = match area.image {
                Some(id) => {
                    Some(Arc::new(emitter_image(id, assets).map_err(|reason| {
                        BuildError::BadAreaLight { shape: i, reason }
                    })?))
                }
                None => None,
            };
            // `power` counts the image's mean luminance as pbrt-v4's does.
            let power = area.power.map(|p| {
                p / image
                    .as_ref()
                    .map_or(1.0, |im| im.mean_luminance())
                    .max(f32::MIN_POSITIVE)
            });
            add_area_lights(
                &accel.shapes()[i],
                emission_of(area.radiance, area.spectrum, &desc.spectra, &mut emission),
                area.two_sided,
                power,
                &mut lights,
                &mut warnings,
            );
            if s.alpha.is_some() || image.is_some() {
                light_cutouts.add(first, lights.len() as u32 - first, i as u32, s.alpha, image);
            }
        }
        let area_light_end = lights.len();
        let mut infinite_lights = Vec::new();
        let light_base = lights.len();
        let to_render =
            |p: Vec3| Vec3A::from(render_from_world.transform_point3(p.as_dvec3()).as_vec3());
        for l in &desc.lights {
            let light_index = lights.len() - light_base;
            let mut colour = |rgb, s| emission_of(rgb, s, &desc.spectra, &mut emission);
            lights.push(match *l {
                LightDesc::Point {
                    position,
                    intensity,
                    spectrum,
                } => Light::Point {
                    p: to_render(position),
                    intensity: colour(intensity, spectrum),
                },
                LightDesc::Spot {
                    position,
                    direction,
                    intensity,
                    spectrum,
                    cone_angle_deg,
                    cone_delta_deg,
                } => Light::Spot {
                    p: to_render(position),
                    axis: Vec3A::from(direction).normalize(),
                    intensity: colour(intensity, spectrum),
                    cos_total: cone_angle_deg.to_radians().cos(),
                    cos_start: (cone_angle_deg - cone_delta_deg).to_radians().cos(),
                },
                LightDesc::Distant {
                    to_light,
                    radiance,
                    spectrum,
                } => Light::Distant {
                    w: Vec3A::from(to_light).normalize(),
                    radiance: colour(radiance, spectrum),
                    scene_radius,
                },
                LightDesc::Infinite { radiance, spectrum } => {
                    infinite_lights.push(lights.len() as u32);
                    Light::Infinite {
                        radiance: colour(radiance, spectrum),
                        scene_radius,
                    }
                }
                LightDesc::Environment(ref e) => {
                    infinite_lights.push(lights.len() as u32);
                    environment_light(e, assets, render_from_world, scene_radius).map_err(
                        |reason| BuildError::BadLight {
                            light: light_index,
                            reason,
                        },
                    )?
                }
                LightDesc::Goniometric(ref g) => {
                    let intensity = colour(g.intensity, g.spectrum);
                    goniometric_light(g, intensity, assets, render_from_world).map_err(
                        |reason| BuildError::BadLight {
                            light: light_index,
                            reason,
                        },
                    )?
                }
                LightDesc::Projection(ref p) => projection_light(p, assets, render_from_world)
                    .map_err(|reason| BuildError::BadLight {
                        light: light_index,
                        reason,
                    })?,
            });
        }
        let media = crate::volume::SceneMedia::build(
            desc,
            assets,
            render_from_world,
            |rgb, s| emission_of(rgb, s, &desc.spectra, &mut emission),
            &mut warnings,
        )
        .map_err(|(medium, reason)| BuildError::BadMedium { medium, reason })?;
        let spectral = emission.map(|emission| {
            let srgb = crate::spectrum::ColorSpaceId::Srgb.get();
            let s = &desc.film.sensor;
            let sensor = crate::spectrum::Sensor::cie1931(
                srgb,
                s.white_balance.unwrap_or(0.0),
                s.imaging_ratio,
                100.0,
            );
            crate::spectrum::SpectralScene::new(srgb, sensor, spectra, emission)
        });
        // Which shape each light belongs to: a mesh's triangles share their first index.
        let mut emitter: Vec<u32> = (0..lights.len() as u32).collect();
        let mut firsts: Vec<u32> = shape_light.iter().flatten().copied().collect();
        firsts.push(area_light_end as u32);
        for w in firsts.windows(2) {
            emitter[w[0] as usize..w[1] as usize].fill(w[0]);
        }
        let chooser = LightSampler::new(desc.integrator.light_sampler, &lights, &emitter);
        if lights.is_empty() {
            warnings.push("the scene has no lights: the image will be black".into());
        }
        let photons = crate::photon::PhotonSetup::of_scene(desc, scene_radius * 2.0);
        let photon_targets = match photons {
            Some(p) if p.method == crate::photon::Method::CausticPath => {
                crate::photon::aim::targets(accel.shapes(), &shape_material, &materials)
            }
            _ => Vec::new(),
        };
        // A cropped film sees part of its frame: the camera is the frame's.
        let (frame_w, frame_h, crop_origin) = match desc.film.crop {
            Some(c) => {
                let [x0, _, y0, _] = c.pixel_bounds();
                (c.full_width, c.full_height, (x0, y0))
            }
            None => (width, height, (0, 0)),
        };
        let photon_lights = match photons {
            Some(_) => crate::photon::infinite::PhotonLights::new(&lights, accel.bounds()),
            None => Default::default(),
        };
        let camera = Camera::build(
            &CameraDesc {
                camera_from_world: (desc.camera.camera_from_world.as_dmat4()
                    * render_from_world.inverse())
                .as_mat4(),
                ..desc.camera.clone()
            },
            frame_w,
            frame_h,
        )
        .map_err(BuildError::BadCamera)?;
        let bumped = materials.iter().any(crate::surface::bump::has_map);
        Ok(Scene {
            photon_targets,
            photon_lights,
            accel,
            textures,
            bumped,
            materials,
            shape_material,
            shape_light,
            lights,
            light_cutouts,
            chooser,
            infinite_lights,
            // Filtered image textures and bump maps (whose step is half the footprint, as
            // pbrt-v4's) read the hit's footprint; no other scene computes one.
            footprints: (bumped
                || desc
                    .textures
                    .iter()
                    .any(|t| matches!(t, TextureDesc::Image(i) if i.filter.needs_footprint())))
            .then(|| camera.differentials(desc.sampler.samples_per_pixel)),
            camera,
            crop_origin,
            crop: desc.film.crop,
            filter,
            sampler: crate::sampler::for_spp(desc.sampler.kind, desc.sampler.samples_per_pixel),
            seed: desc.sampler.seed,
            max_depth: desc.integrator.max_depth,
            rr_depth: desc.integrator.rr_depth,
            max_component_value: desc.integrator.max_component_value,
            sensor: desc.film.sensor.matrix(),
            spectral,
            media,
            photons,
            width,
            height,
            spp: desc.sampler.samples_per_pixel,
            triangles,
            warnings,
        })
    }

    /// Film size in pixels.
    pub fn resolution(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The film's crop when the image is part of a larger frame.
    pub fn crop(&self) -> Option<&crate::description::CropDesc> {
        self.crop.as_ref()
    }

    /// Samples per pixel the job asks for.
    pub fn spp(&self) -> u32 {
        self.spp
    }

    /// Photon-mapping settings, or `None` when the scene is path traced.
    pub fn photon_setup(&self) -> Option<crate::photon::PhotonSetup> {
        self.photons
    }

    /// Number of triangles in the scene.
    pub fn triangle_count(&self) -> usize {
        self.triangles
    }

    /// Gives `hit` (on a shape with `material`, seen from `wo`) the shading normal the
    /// material's bump or normal map gives it; leaves it alone in scenes without maps
    /// (in place: the hit is not copied on the path every scene takes).
    #[inline(always)]
    pub(crate) fn shade(&self, material: &Material, hit: &mut SurfaceHit, wo: Vec3A) {
        if self.bumped {
            self.shade_bumped(material, hit, wo);
        }
    }

    #[inline(never)]
    fn shade_bumped(&self, material: &Material, hit: &mut SurfaceHit, wo: Vec3A) {
        let ctx = self.texture_ctx(hit, wo);
        *hit = crate::surface::bump::shade(material, &self.accel, &self.textures, *hit, &ctx);
    }

    /// Number of lights (each emissive triangle counts once).
    pub fn light_count(&self) -> usize {
        self.lights.len()
    }
}

/// pbrt-v4's "cameraworld" rendering space: world space moved so that the camera's
/// position is the origin (axes unchanged). The identity if the camera matrix is singular.
fn render_from_world(camera: &CameraDesc) -> DMat4 {
    let eye = camera
        .camera_from_world
        .as_dmat4()
        .inverse()
        .transform_point3(DVec3::ZERO);
    if eye.is_finite() {
        DMat4::from_translation(-eye)
    } else {
        DMat4::IDENTITY
    }
}

fn swaps_handedness(m: &Mat4) -> bool {
    glam::Mat3::from_mat4(*m).determinant() < 0.0
}

/// Checks a mesh asset whose faces have `arity` vertices (3, or 4 for patches).
/// Shape `shape`'s mesh asset `id`, decoded and checked for `arity` indices a face (3 for
/// triangles, 4 for bilinear patches).
fn mesh_asset(
    assets: &AssetStore,
    id: AssetId,
    shape: usize,
    arity: usize,
) -> Result<MeshData, BuildError> {
    let bytes = assets.get(&id).ok_or(BuildError::MissingAsset(id, shape))?;
    let bad = |reason: String| BuildError::BadMesh { id, shape, reason };
    let mesh = MeshData::decode(bytes).map_err(|e| bad(e.to_string()))?;
    check_mesh(&mesh, arity).map_err(bad)?;
    Ok(mesh)
}

fn check_mesh(m: &MeshData, arity: usize) -> Result<(), String> {
    let n = m.positions.len();
    if !m.indices.len().is_multiple_of(arity) {
        return Err(format!(
            "{} indices is not a multiple of {arity}",
            m.indices.len()
        ));
    }
    if let Some(bad) = m.indices.iter().find(|&&i| i as usize >= n) {
        return Err(format!("index {bad} out of range for {n} vertices"));
    }
    if !m.normals.is_empty() && m.normals.len() != n {
        return Err(format!("{} normals for {n} vertices", m.normals.len()));
    }
    if !m.uvs.is_empty() && m.uvs.len() != n {
        return Err(format!("{} uvs for {n} vertices", m.uvs.len()));
    }
    // The parser refuses these with file:line; a description from elsewhere meets the
    // same guard here rather than a BVH of NaN boxes.
    if let Some(i) = m.positions.iter().position(|p| !p.is_finite()) {
        return Err(format!("vertex {i} is not finite ({})", m.positions[i]));
    }
    Ok(())
}

/// The mesh in rendering space: positions through `xf` in f64 (rounded once, at the end),
/// normals through its inverse transpose. Vertex normals and uvs that are not finite (or
/// normals of zero length) are repaired ([`repair_from_neighbours`]), with a warning
/// naming shape `shape`.
fn to_render(
    m: &MeshData,
    xf: &DMat4,
    flip: bool,
    shape: usize,
    warnings: &mut Vec<String>,
) -> TriangleMesh {
    let normal_xf = glam::Mat3::from_mat4(xf.as_mat4()).inverse().transpose();
    let normals: Vec<Vec3> = m
        .normals
        .iter()
        .map(|n| (normal_xf * *n).normalize_or_zero())
        .collect();
    let normals = match repair_from_neighbours(&normals, &m.indices, |n| *n != Vec3::ZERO) {
        Repair::Clean => normals,
        Repair::Fixed(fixed, count) => {
            warnings.push(format!(
                "shape {shape}: {count} vertex normals are not finite or zero; each takes the mean of its neighbours'"
            ));
            fixed.into_iter().map(|n| n.normalize_or_zero()).collect()
        }
        Repair::Drop(count) => {
            warnings.push(format!(
                "shape {shape}: {count} vertex normals are not finite or zero and have no valid neighbours; the mesh is shaded with its geometric normals"
            ));
            Vec::new()
        }
    };
    let uvs3: Vec<Vec3> = m.uvs.iter().map(|uv| uv.extend(0.0)).collect();
    let uvs = match repair_from_neighbours(&uvs3, &m.indices, |_| true) {
        Repair::Clean => m.uvs.clone(),
        Repair::Fixed(fixed, count) => {
            warnings.push(format!(
                "shape {shape}: {count} uvs are not finite; each takes the mean of its neighbours'"
            ));
            fixed.into_iter().map(|uv| uv.truncate()).collect()
        }
        Repair::Drop(count) => {
            warnings.push(format!(
                "shape {shape}: {count} uvs are not finite and have no valid neighbours; the mesh uses pbrt's default uvs"
            ));
            Vec::new()
        }
    };
    TriangleMesh {
        positions: m
            .positions
            .iter()
            .map(|p| Vec3A::from(xf.transform_point3(p.as_dvec3()).as_vec3()))
            .collect(),
        normals: normals.into_iter().map(Vec3A::from).collect(),
        uvs,
        indices: m.indices.clone(),
        flip_normals: flip,
    }
}

/// A patch mesh in rendering space: positions through `xf` in f64, normals through its
/// inverse transpose and, as pbrt-v4 does, reversed by `ReverseOrientation`. Normals or
/// uvs that are not all finite (or normals of zero length) are dropped with a warning.
fn patches_to_render(
    m: &MeshData,
    xf: &DMat4,
    flip: bool,
    reverse: bool,
    shape: usize,
    warnings: &mut Vec<String>,
) -> BilinearMesh {
    let normal_xf = glam::Mat3::from_mat4(xf.as_mat4()).inverse().transpose();
    let sign = if reverse { -1.0 } else { 1.0 };
    let mut normals: Vec<Vec3A> = m
        .normals
        .iter()
        .map(|n| Vec3A::from((normal_xf * *n).normalize_or_zero() * sign))
        .collect();
    if normals.iter().any(|n| *n == Vec3A::ZERO || !n.is_finite()) {
        warnings.push(format!(
            "shape {shape}: some vertex normals are not finite or zero; the patches are shaded with their geometric normals"
        ));
        normals.clear();
    }
    let mut uvs = m.uvs.clone();
    if uvs.iter().any(|uv| !uv.is_finite()) {
        warnings.push(format!(
            "shape {shape}: some uvs are not finite; the patches use their (u, v)"
        ));
        uvs.clear();
    }
    BilinearMesh {
        positions: m
            .positions
            .iter()
            .map(|p| Vec3A::from(xf.transform_point3(p.as_dvec3()).as_vec3()))
            .collect(),
        normals,
        uvs,
        indices: m.indices.clone(),
        flip_normals: flip,
    }
}

/// What [`repair_from_neighbours`] did.
enum Repair {
    /// Every value was valid.
    Clean,
    /// The values with the bad ones replaced, and how many were bad.
    Fixed(Vec<Vec3>, usize),
    /// Some bad value had no valid neighbour: drop the attribute (this many were bad).
    Drop(usize),
}

/// Replaces each bad per-vertex value (not finite, or failing `valid`) by the mean of the
/// valid values at the vertices it shares a triangle with. On a smooth mesh that is what
/// the value would have been to first order; on a flat one it is exact.
fn repair_from_neighbours(
    values: &[Vec3],
    indices: &[u32],
    valid: impl Fn(&Vec3) -> bool,
) -> Repair {
    let good = |v: &Vec3| v.is_finite() && valid(v);
    let bad = values.iter().filter(|v| !good(v)).count();
    if bad == 0 {
        return Repair::Clean;
    }
    let mut sum = vec![(Vec3::ZERO, 0u32); values.len()];
    for t in indices.chunks_exact(3) {
        for (i, &a) in t.iter().enumerate() {
            if good(&values[a as usize]) {
                continue;
            }
            for &b in [t[(i + 1) % 3], t[(i + 2) % 3]].iter() {
                if good(&values[b as usize]) {
                    sum[a as usize].0 += values[b as usize];
                    sum[a as usize].1 += 1;
                }
            }
        }
    }
    let mut fixed = values.to_vec();
    for (i, v) in fixed.iter_mut().enumerate() {
        if !good(v) {
            let (s, n) = sum[i];
            let mean = s / n.max(1) as f32;
            if n == 0 || !good(&mean) {
                return Repair::Drop(bad);
            }
            *v = mean;
        }
    }
    Repair::Fixed(fixed, bad)
}
