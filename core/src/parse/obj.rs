//! Wavefront OBJ (through `tobj`): meshes for `Shape "objmesh"`, and whole models for
//! `rayfarm render model.obj`.
//!
//! Owns triangulating OBJ models into [`MeshData`], mapping MTL materials to rayfarm's
//! (Kd, or its `map_Kd` image, → diffuse; a sharp Ks highlight → conductor;
//! transparency or a refractive illum model → dielectric; Ke → an area light on those
//! faces), and framing a model with a camera. It must not know the pbrt syntax.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Mat4, Vec2, Vec3};

use super::directives::Builder;
use super::lexer::FileLoc;
use super::state;
use super::{ParseError, Parsed};
use crate::description::{
    AreaLightDesc, CameraDesc, ColourMode, ConductorSpec, FilmDesc, FilterDesc, FilterKind,
    IntegratorDesc, IntegratorKind, LightDesc, MaterialDesc, MeshData, Rgb, RgbTexture, Roughness,
    SamplerDesc, SamplerKind, ShapeDesc, ShapeKind,
};

/// Full vertical field of view of the framing camera, degrees.
const FRAMING_FOV_DEG: f32 = 40.0;
/// Phong exponent from which a specular MTL material is treated as a metal.
const METAL_MIN_NS: f32 = 100.0;

fn load_options() -> tobj::LoadOptions {
    // One index per vertex, polygons fanned into triangles, points and lines dropped.
    tobj::GPU_LOAD_OPTIONS
}

fn to_mesh(m: &tobj::Mesh) -> MeshData {
    let positions: Vec<Vec3> = m
        .positions
        .chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect();
    let n = positions.len();
    let normals = if m.normals.len() == 3 * n {
        m.normals
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect()
    } else {
        Vec::new()
    };
    let uvs = if m.texcoords.len() == 2 * n {
        m.texcoords
            .chunks_exact(2)
            .map(|c| Vec2::new(c[0], c[1]))
            .collect()
    } else {
        Vec::new()
    };
    MeshData {
        positions,
        normals,
        uvs,
        indices: m.indices.clone(),
    }
}

/// All models of the OBJ file at `path` merged into one mesh (for `Shape "objmesh"`).
/// Normals and uvs are kept only when every model has them.
/// Its MTL files are not read: a mesh shape takes the scene's material.
pub(crate) fn read_obj_mesh(path: &Path) -> Result<MeshData, String> {
    let file = std::fs::File::open(path)
        .map_err(|e| format!("cannot load OBJ {}: {e}", path.display()))?;
    obj_mesh(&mut std::io::BufReader::new(file))
        .map_err(|e| format!("cannot load OBJ {}: {e}", path.display()))
}

/// [`read_obj_mesh`] from OBJ text in memory (and the fuzz target's entry point).
pub(crate) fn obj_mesh(reader: &mut impl std::io::BufRead) -> Result<MeshData, String> {
    let (models, _) = tobj::load_obj_buf(reader, &load_options(), |_| {
        Ok((Vec::new(), Default::default()))
    })
    .map_err(|e| e.to_string())?;
    let meshes: Vec<MeshData> = models.iter().map(|m| to_mesh(&m.mesh)).collect();
    let keep_normals = meshes.iter().all(|m| !m.normals.is_empty());
    let keep_uvs = meshes.iter().all(|m| !m.uvs.is_empty());
    let mut out = MeshData::default();
    for m in meshes {
        let base = out.positions.len() as u32;
        out.indices.extend(m.indices.iter().map(|i| i + base));
        out.positions.extend(m.positions);
        if keep_normals {
            out.normals.extend(m.normals);
        }
        if keep_uvs {
            out.uvs.extend(m.uvs);
        }
    }
    Ok(out)
}

/// Maps an MTL material; the second value is its emission (Ke), if any.
fn mtl_material(m: &tobj::Material) -> (MaterialDesc, Option<Rgb>) {
    let rgb = |c: Option<[f32; 3]>| c.map(Vec3::from_array);
    let kd = rgb(m.diffuse).unwrap_or(Vec3::splat(0.5));
    let ke = rgb(m.emissive).filter(|e| e.max_element() > 0.0);
    let ks = rgb(m.specular).unwrap_or(Vec3::ZERO);
    let ns = m.shininess.unwrap_or(0.0);
    let illum = m.illumination_model.unwrap_or(0);
    let transparent = m.dissolve.is_some_and(|d| d < 1.0);
    let refractive = matches!(illum, 4 | 6 | 7) && m.optical_density.is_some();
    let desc = if ke.is_none() && (transparent || refractive) {
        let eta = m.optical_density.filter(|n| *n > 1.0).unwrap_or(1.5);
        MaterialDesc::Dielectric {
            eta,
            roughness: Roughness {
                u: 0.0.into(),
                v: 0.0.into(),
                remap: false,
                distribution: Default::default(),
            },
            dispersion: None,
        }
    } else if ke.is_none() && ns >= METAL_MIN_NS && ks.max_element() > kd.max_element() {
        // Blinn–Phong exponent → microfacet alpha: alpha = sqrt(2 / (Ns + 2)).
        let alpha = (2.0 / (ns + 2.0)).sqrt();
        MaterialDesc::Conductor {
            spec: ConductorSpec::Reflectance(RgbTexture::Constant(ks.min(Vec3::ONE))),
            roughness: Roughness {
                u: alpha.into(),
                v: alpha.into(),
                remap: false,
                distribution: Default::default(),
            },
        }
    } else {
        MaterialDesc::Diffuse {
            reflectance: RgbTexture::Constant(kd.min(Vec3::ONE)),
        }
    };
    (desc, ke)
}

/// pbrt-style camera-from-world framing the box `[lo, hi]`: from the +z side, slightly
/// above, so that the bounding sphere fills the vertical field of view. The extra
/// `Scale -1 1 1` keeps +x on the right of the image, as OBJ (right-handed) expects.
fn framing_camera(lo: Vec3, hi: Vec3) -> Result<CameraDesc, &'static str> {
    let centre = 0.5 * (lo + hi);
    let radius = (0.5 * (hi - lo).length()).max(1e-3);
    let distance = radius / (0.5 * FRAMING_FOV_DEG).to_radians().sin();
    let eye = centre + Vec3::new(0.0, 0.3, 1.0).normalize() * distance;
    // Fails only when the extent overflows f32 (the view direction is never vertical).
    let look = state::look_at(eye, centre, Vec3::Y)?;
    Ok(CameraDesc {
        camera_from_world: Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0)) * look,
        fov_deg: FRAMING_FOV_DEG,
        lens_radius: 0.0,
        focal_distance: distance,
        screen_window: None,
        projection: Default::default(),
    })
}

/// Loads an OBJ model (with its MTL) as a complete scene with a framing camera.
/// With `confine`, its MTL and texture files must lie inside its directory (a submitted
/// bundle).
pub(crate) fn load_obj_model(path: &Path, confine: bool) -> Result<Parsed, ParseError> {
    let loc = FileLoc {
        file: Arc::from(path),
        line: 1,
        column: 1,
    };
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    // In a bundle every file the model names (MTL files, textures) lies inside this.
    let root = if base.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        base.clone()
    };
    let (models, materials) = if confine {
        let file =
            std::fs::File::open(path).map_err(|e| loc.error(format!("cannot load OBJ: {e}")))?;
        let escaped = std::cell::RefCell::new(None);
        let loaded =
            tobj::load_obj_buf(&mut std::io::BufReader::new(file), &load_options(), |mtl| {
                match super::directives::confined(&root, &mtl.to_string_lossy()) {
                    Ok(p) => tobj::load_mtl(p),
                    Err(m) => {
                        *escaped.borrow_mut() = Some(m);
                        Err(tobj::LoadError::OpenFileFailed)
                    }
                }
            });
        if let Some(m) = escaped.into_inner() {
            return Err(loc.error(format!("mtllib {m}")));
        }
        loaded
    } else {
        tobj::load_obj(path, &load_options())
    }
    .map_err(|e| loc.error(format!("cannot load OBJ: {e}")))?;
    let mut b = Builder::new(base);
    b.in_world = true;
    if confine {
        b.confine = Some(root);
    }
    let materials = materials.unwrap_or_else(|e| {
        b.warn(
            &loc,
            format!("materials not loaded ({e}); every face is diffuse 0.5"),
        );
        Vec::new()
    });
    let mut mapped: Vec<(MaterialDesc, Option<Rgb>)> = Vec::with_capacity(materials.len());
    for m in &materials {
        let (mut desc, ke) = mtl_material(m);
        // `map_Kd` replaces Kd (as Mitsuba's importer does; exporters write Kd 0.8 beside it).
        if let (MaterialDesc::Diffuse { reflectance }, Some(name)) =
            (&mut desc, m.diffuse_texture.as_deref())
        {
            *reflectance = RgbTexture::Texture(b.default_image_texture(name, &loc)?);
        }
        mapped.push((desc, ke));
    }
    let mut material_index: Vec<Option<u32>> = vec![None; mapped.len()];
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    let mut emitters = 0;
    for model in &models {
        let mesh = to_mesh(&model.mesh);
        if mesh.indices.is_empty() {
            b.warn(
                &loc,
                format!("object \"{}\" has no faces; skipped", model.name),
            );
            continue;
        }
        for p in &mesh.positions {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let asset = b.add_mesh(&mesh, &loc, &format!("object \"{}\"", model.name))?;
        let (material, emission) = match model.mesh.material_id.filter(|&i| i < mapped.len()) {
            Some(i) => {
                let index = *material_index[i].get_or_insert_with(|| {
                    b.materials.push(mapped[i].0.clone());
                    (b.materials.len() - 1) as u32
                });
                (index, mapped[i].1)
            }
            None => (b.current_material(), None),
        };
        emitters += usize::from(emission.is_some());
        b.shapes.push(ShapeDesc {
            kind: ShapeKind::Mesh { asset },
            world_from_object: Mat4::IDENTITY,
            material,
            area_light: emission.map(|radiance| AreaLightDesc {
                radiance,
                two_sided: false,
                spectrum: None,
                power: None,
                image: None,
            }),
            reverse_orientation: false,
            alpha: None,
            medium_interface: None,
        });
    }
    if b.shapes.is_empty() {
        return Err(loc.error("the model has no faces"));
    }
    if emitters == 0 {
        b.warn(
            &loc,
            "the model has no emitters (Ke); added a uniform environment light of radiance 1",
        );
        b.lights.push(LightDesc::Infinite {
            radiance: Vec3::ONE,
            spectrum: None,
        });
    }
    let stem = path
        .file_stem()
        .map_or("model".into(), |s| s.to_string_lossy().into_owned());
    let camera = framing_camera(lo, hi)
        .map_err(|why| loc.error(format!("cannot frame the model ({lo} to {hi}): {why}")))?;
    b.camera = Some(camera);
    b.film = Some(FilmDesc {
        width: 800,
        height: 600,
        filename: format!("{stem}.exr"),
        sensor: Default::default(),
        crop: None,
    });
    b.sampler = Some(SamplerDesc {
        kind: SamplerKind::Sobol,
        samples_per_pixel: 64,
        seed: 0,
    });
    b.filter = Some(FilterDesc {
        kind: FilterKind::Gaussian { sigma: 0.5 },
        radius: [1.5, 1.5],
    });
    b.integrator = Some(IntegratorDesc {
        kind: IntegratorKind::Path,
        max_depth: 8,
        rr_depth: IntegratorDesc::DEFAULT_RR_DEPTH,
        max_component_value: None,
        requested: None,
        colour: ColourMode::Rgb,
        light_sampler: Default::default(),
    });
    b.finish(path)
}
