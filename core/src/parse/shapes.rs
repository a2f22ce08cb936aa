//! Shapes and lights: `Shape`, `AreaLightSource`, `LightSource`.
//!
//! Owns pbrt-v4's shape and light parameters and defaults, turning every mesh (inline or
//! from a file) into a validated [`MeshData`] asset (a PLY file's quads into bilinear
//! patches); the quadrics, patches and subdivision surfaces are [`super::shape_kinds`]'. Light colours are read as illuminants (an `rgb` is used as is; other
//! spectra are normalised to luminance 1 as pbrt-v4 does) and multiplied by `scale`.
//! It must not parse mesh file formats (`ply.rs`, `obj.rs` do).

use std::f32::consts::PI;

use glam::Vec3;

use super::ParseError;
use super::directives::Builder;
use super::lexer::FileLoc;
use super::params::ParamList;
use super::spectra::Colour;
use super::spectrum::SpectrumUse;
use super::{obj, ply};
use crate::description::{
    AreaLightDesc, AssetId, EnvironmentDesc, GoniometricDesc, LightDesc, LightSpectrum, MeshData,
    ProjectionDesc, Rgb, ShapeKind,
};
use crate::texture::{ImageFile, ImageFormat};

impl Builder {
    /// The geometry of `Shape "ty"`: one shape, or for a PLY file with triangles and
    /// quads two (the triangles, then the quads as bilinear patches, as pbrt-v4 splits it).
    pub(crate) fn shape(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<Vec<ShapeKind>, ParseError> {
        match ty {
            "trianglemesh" => {
                let positions = params
                    .vec3s("P", &["point3", "point"])?
                    .ok_or_else(|| loc.error("trianglemesh needs \"point3 P\""))?;
                let indices = match params.indices("indices")? {
                    Some(i) => i,
                    None if positions.len() == 3 => vec![0, 1, 2],
                    None => {
                        return Err(loc.error(format!(
                            "trianglemesh needs \"integer indices\" (it has {} vertices, not 3)",
                            positions.len()
                        )));
                    }
                };
                let normals = params
                    .vec3s("N", &["normal", "normal3"])?
                    .unwrap_or_default();
                let uvs = match params.vec2s("uv", &["point2", "float"])? {
                    Some(uv) => uv,
                    None => params
                        .vec2s("st", &["point2", "float"])?
                        .unwrap_or_default(),
                };
                let mesh = MeshData {
                    positions,
                    normals,
                    uvs,
                    indices,
                };
                Ok(vec![ShapeKind::Mesh {
                    asset: self.add_mesh(&mesh, loc, "trianglemesh")?,
                }])
            }
            "plymesh" | "objmesh" => {
                let name = params
                    .string("filename")?
                    .ok_or_else(|| loc.error(format!("{ty} needs \"string filename\"")))?
                    .to_string();
                if ty == "plymesh" {
                    for unsupported in ["displacement", "edgelength"] {
                        if params.find(unsupported).is_some() {
                            self.warn(loc, format!("plymesh \"{unsupported}\" ignored: displacement is not supported"));
                        }
                    }
                }
                let path = self
                    .resolve(&name)
                    .map_err(|m| loc.error(format!("{ty} {m}")))?;
                if let Some(kinds) = self.mesh_files.get(&path) {
                    return Ok(kinds.clone());
                }
                let (mesh, quads) = if ty == "plymesh" {
                    ply::read_ply(&path, self.max_gunzipped)
                } else {
                    obj::read_obj_mesh(&path).map(|m| (m, Vec::new()))
                }
                .map_err(|e| loc.error(format!("{name}: {e}")))?;
                let mut kinds = Vec::new();
                if !mesh.indices.is_empty() || quads.is_empty() {
                    kinds.push(ShapeKind::Mesh {
                        asset: self.add_mesh(&mesh, loc, &name)?,
                    });
                }
                if !quads.is_empty() {
                    let patches = MeshData {
                        indices: quads,
                        ..mesh
                    };
                    kinds.push(ShapeKind::Bilinear {
                        asset: self.add_patches(&patches, loc, &name)?,
                    });
                }
                self.mesh_files.insert(path, kinds.clone());
                Ok(kinds)
            }
            "sphere" => Ok(vec![self.sphere_shape(params)?]),
            "disk" => Ok(vec![self.disk_shape(params, loc)?]),
            "cylinder" => Ok(vec![self.cylinder_shape(params)?]),
            "bilinearmesh" => Ok(vec![self.bilinear_shape(params, loc)?]),
            "loopsubdiv" => Ok(vec![self.loop_subdiv_shape(params, loc)?]),
            "curve" => Err(loc.error(format!("shape \"{ty}\" is not supported"))),
            other => Err(loc.error(format!("unknown shape \"{other}\""))),
        }
    }

    /// Validates `mesh` and stores it; errors name the Shape at `loc` and `what`.
    pub(crate) fn add_mesh(
        &mut self,
        mesh: &MeshData,
        loc: &FileLoc,
        what: &str,
    ) -> Result<AssetId, ParseError> {
        validate_mesh(mesh).map_err(|e| loc.error(format!("{what}: {e}")))?;
        Ok(self.assets.insert_mesh(mesh))
    }

    /// `AreaLightSource "diffuse"`.
    pub(crate) fn area_light(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<AreaLightDesc, ParseError> {
        if ty != "diffuse" {
            return Err(loc.error(format!("unknown area light \"{ty}\" (only \"diffuse\")")));
        }
        let (radiance, spectrum, image) = match params.string("filename")? {
            None => {
                let (radiance, spectrum) = self.light_colour(params, "L")?;
                (radiance, spectrum, None)
            }
            Some(name) => {
                if let Some(l) = params.find("L") {
                    return Err(l.error("an area light takes \"L\" or \"filename\", not both"));
                }
                let name = name.to_owned();
                let (id, _, verified) = self.image_file("area light", &name, loc, false)?;
                if verified.header.channels < 3 {
                    return Err(params.find("filename").expect("given").error(format!(
                        "\"{name}\": area light images must have R, G and B channels (this \
                         one has {})",
                        verified.header.channels
                    )));
                }
                let scale = params.float("scale", 1.0)?;
                (Rgb::splat(scale), None, Some(id))
            }
        };
        Ok(AreaLightDesc {
            radiance,
            two_sided: params.bool("twosided", false)?,
            spectrum,
            power: power(params)?,
            image,
        })
    }

    /// `LightSource`: point, spot, distant, infinite (uniform, or an image).
    pub(crate) fn light_source(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<LightDesc, ParseError> {
        let ctm = self.state.gs.ctm;
        match ty {
            "point" => {
                let (mut intensity, mut spectrum) = self.light_colour(params, "I")?;
                if let Some(phi) = power(params)? {
                    scale_colour(&mut intensity, &mut spectrum, phi / (4.0 * PI));
                }
                let from = params.point3("from", Vec3::ZERO)?;
                Ok(LightDesc::Point {
                    position: ctm.transform_point3(from),
                    intensity,
                    spectrum,
                })
            }
            "spot" => {
                let (mut intensity, mut spectrum) = self.light_colour(params, "I")?;
                let from = params.point3("from", Vec3::ZERO)?;
                let to = params.point3("to", Vec3::Z)?;
                let direction = ctm
                    .transform_vector3(to - from)
                    .try_normalize()
                    .ok_or_else(|| loc.error("spot light: \"from\" and \"to\" coincide"))?;
                let cone_angle_deg = params.float("coneangle", 30.0)?;
                let cone_delta_deg = params.float("conedeltaangle", 5.0)?;
                if let Some(phi) = power(params)? {
                    // The cone's power per unit intensity: full inside, smoothstep's mean
                    // over the falloff band.
                    let cos_end = cone_angle_deg.to_radians().cos();
                    let cos_start = (cone_angle_deg - cone_delta_deg).to_radians().cos();
                    let k_e = 2.0 * PI * ((1.0 - cos_start) + (cos_start - cos_end) / 2.0);
                    scale_colour(&mut intensity, &mut spectrum, phi / k_e);
                }
                Ok(LightDesc::Spot {
                    position: ctm.transform_point3(from),
                    direction,
                    intensity,
                    spectrum,
                    cone_angle_deg,
                    cone_delta_deg,
                })
            }
            "distant" => {
                let (radiance, spectrum) = self.light_colour(params, "L")?;
                let from = params.point3("from", Vec3::ZERO)?;
                let to = params.point3("to", Vec3::Z)?;
                let to_light = ctm
                    .transform_vector3(from - to)
                    .try_normalize()
                    .ok_or_else(|| loc.error("distant light: \"from\" and \"to\" coincide"))?;
                Ok(LightDesc::Distant {
                    to_light,
                    radiance,
                    spectrum,
                })
            }
            "infinite" => self.infinite_light(params, loc),
            "goniometric" => {
                let (intensity, spectrum) = self.light_colour(params, "I")?;
                let asset = self.light_image(params, "goniometric light", loc, true)?;
                Ok(LightDesc::Goniometric(GoniometricDesc {
                    asset,
                    world_from_light: ctm,
                    intensity,
                    spectrum,
                    power: power(params)?,
                }))
            }
            "projection" => {
                let fov_deg = params.float("fov", 90.0)?;
                if !(fov_deg > 0.0 && fov_deg < 180.0) {
                    return Err(params
                        .find("fov")
                        .expect("the default is in range")
                        .error(format!("must be in (0, 180) degrees, found {fov_deg}")));
                }
                let asset = self.light_image(params, "projection light", loc, false)?;
                Ok(LightDesc::Projection(ProjectionDesc {
                    asset,
                    world_from_light: ctm,
                    scale: params.float("scale", 1.0)?,
                    fov_deg,
                    power: power(params)?,
                }))
            }
            other => Err(loc.error(format!("unknown light \"{other}\""))),
        }
    }

    /// `LightSource "infinite"`, as pbrt-v4 reads it: uniform (`L`, default the colour
    /// space's illuminant) unless a `filename` or a `portal` is given, then an image (a
    /// portal with `L` only makes a 1×1 one); `illuminance` scales either to give that
    /// many lux to an upward-facing patch; `L` and `filename` together are refused.
    fn infinite_light(
        &mut self,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<LightDesc, ParseError> {
        let filename = params.string("filename")?;
        let portal = match params.vec3s("portal", &["point3", "point"])? {
            None => None,
            Some(p) => Some(<[Vec3; 4]>::try_from(p).map_err(|p| {
                params
                    .find("portal")
                    .expect("given")
                    .error(format!("a portal is 4 points, found {}", p.len()))
            })?),
        };
        let illuminance = match params.float("illuminance", -1.0)? {
            e if e > 0.0 => Some(e),
            _ => None,
        };
        if filename.is_none() && portal.is_none() {
            let (mut radiance, mut spectrum) = self.light_colour(params, "L")?;
            if let Some(e) = illuminance {
                // A uniform radiance L gives an upward patch π L.
                let k = e / std::f32::consts::PI;
                radiance *= k;
                if let Some(s) = spectrum.as_mut() {
                    s.scale *= k;
                }
            }
            return Ok(LightDesc::Infinite { radiance, spectrum });
        }
        let asset = match filename {
            Some(name) => {
                if let Some(l) = params.find("L") {
                    return Err(l.error("an infinite light takes \"L\" or \"filename\", not both"));
                }
                let name = name.to_owned();
                let (id, _, verified) = self.image_file("infinite light", &name, loc, false)?;
                let h = verified.header;
                if h.width != h.height {
                    let p = params.find("filename").expect("given");
                    return Err(p.error(format!(
                        "\"{name}\": {}×{} is not square, so not an equal-area \
                         environment map (pbrt-v4 reads no other)",
                        h.width, h.height
                    )));
                }
                id
            }
            None => {
                let colour = self.colour_constant(
                    params,
                    "L",
                    Colour::rgb(Vec3::ONE),
                    SpectrumUse::Illuminant,
                )?;
                if colour.spectrum.is_some() {
                    self.warn(
                        loc,
                        "infinite light: a spectral \"L\" with a portal is read as its RGB",
                    );
                }
                self.assets.insert(uniform_pfm(colour.rgb).encode())
            }
        };
        Ok(LightDesc::Environment(EnvironmentDesc {
            asset,
            world_from_light: self.state.gs.ctm,
            scale: params.float("scale", 1.0)?,
            illuminance,
            portal,
        }))
    }

    /// The image `filename` of a goniometric (`square`: it must be an equal-area square)
    /// or projection light, as pbrt-v4 requires: given, finite, and with R, G and B
    /// channels unless `square` (a goniometric light reads one channel, or RGB's mean).
    fn light_image(
        &mut self,
        params: &ParamList,
        what: &str,
        loc: &FileLoc,
        square: bool,
    ) -> Result<AssetId, ParseError> {
        let Some(name) = params.string("filename")? else {
            return Err(loc.error(format!("{what}: \"filename\" must be given")));
        };
        let name = name.to_owned();
        let (id, _, verified) = self.image_file(what, &name, loc, false)?;
        let h = verified.header;
        let at = params.find("filename").expect("given");
        if square && h.width != h.height {
            return Err(at.error(format!(
                "\"{name}\": {}×{} is not square, so not an equal-area map of \
                 directions (pbrt-v4 reads no other)",
                h.width, h.height
            )));
        }
        if !square && h.channels < 3 {
            return Err(at.error(format!(
                "\"{name}\": {what} images must have R, G and B channels (this one has {})",
                h.channels
            )));
        }
        Ok(id)
    }

    /// A light's colour `name` (default white: the colour space's illuminant) times
    /// `scale`, with its spectrum when the file gave one.
    fn light_colour(
        &mut self,
        params: &ParamList,
        name: &str,
    ) -> Result<(Rgb, Option<LightSpectrum>), ParseError> {
        let colour = self.colour_constant(
            params,
            name,
            Colour::rgb(Vec3::ONE),
            SpectrumUse::Illuminant,
        )?;
        let scale = params.float("scale", 1.0)?;
        let rgb = colour.rgb * scale;
        Ok((rgb, self.light_spectrum(colour, scale)))
    }
}

/// `power`, pbrt-v4's target power (by luminance) of a light, when positive (pbrt-v4
/// reads 0 and below as "not given").
fn power(params: &ParamList) -> Result<Option<f32>, ParseError> {
    Ok(Some(params.float("power", -1.0)?).filter(|&p| p > 0.0))
}

/// Multiplies a light's colour and its spectrum by `k`.
fn scale_colour(rgb: &mut Rgb, spectrum: &mut Option<LightSpectrum>, k: f32) {
    *rgb *= k;
    if let Some(s) = spectrum.as_mut() {
        s.scale *= k;
    }
}

/// A 1×1 portable float map of `rgb`: a uniform environment seen through a portal.
fn uniform_pfm(rgb: Vec3) -> ImageFile {
    let mut bytes = b"PF\n1 1\n-1.0\n".to_vec();
    for v in rgb.to_array() {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    ImageFile {
        format: ImageFormat::Pfm,
        bytes,
    }
}

/// Checks the invariants of [`MeshData`] as a triangle mesh.
pub(crate) fn validate_mesh(mesh: &MeshData) -> Result<(), String> {
    validate_faces(mesh, 3, "triangles")
}

/// Checks the invariants of [`MeshData`] with `arity` indices a face (`faces` names them):
/// indices in range, `N` and `uv` counts matching, finite positions.
pub(crate) fn validate_faces(mesh: &MeshData, arity: usize, faces: &str) -> Result<(), String> {
    let n = mesh.positions.len();
    if mesh.indices.is_empty() {
        return Err(format!("the mesh has no {faces}"));
    }
    if !mesh.indices.len().is_multiple_of(arity) {
        return Err(format!(
            "{} indices is not a multiple of {arity}",
            mesh.indices.len()
        ));
    }
    if let Some((i, &bad)) = mesh
        .indices
        .iter()
        .enumerate()
        .find(|&(_, &v)| v as usize >= n)
    {
        return Err(format!(
            "index {bad} (entry {i}) is out of range for {n} vertices"
        ));
    }
    if !mesh.normals.is_empty() && mesh.normals.len() != n {
        return Err(format!("{} normals for {n} vertices", mesh.normals.len()));
    }
    if !mesh.uvs.is_empty() && mesh.uvs.len() != n {
        return Err(format!("{} uvs for {n} vertices", mesh.uvs.len()));
    }
    if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(format!("vertex {i} is not finite"));
    }
    Ok(())
}
