//! pbrt-v4's analytic and patch shapes: `sphere`, `disk`, `cylinder` (partial ones as
//! [`Quadric`]s), `bilinearmesh`, `loopsubdiv`, and the patches of PLY quads.
//!
//! Owns those shapes' parameters and defaults (pbrt-v4's `Create` functions: a
//! sphere's z range clamped to its radius, angles in degrees clamped to [0, 360], z
//! ranges ordered) and the checks that turn what pbrt-v4 would only warn about or
//! crash on into errors naming the parameter. A full sphere or disk stays the plain
//! [`ShapeKind::Sphere`] / [`ShapeKind::Disk`]. It must not subdivide or intersect.

use super::ParseError;
use super::directives::Builder;
use super::lexer::FileLoc;
use super::params::ParamList;
use crate::description::{MeshData, Quadric, ShapeKind};
use crate::scene::subdivide;

/// pbrt-v4's `phimax`, degrees → radians, clamped to [0, 2π].
fn phi_max(params: &ParamList) -> Result<f32, ParseError> {
    Ok(params
        .float("phimax", 360.0)?
        .clamp(0.0, 360.0)
        .to_radians())
}

impl Builder {
    /// `Shape "sphere"`.
    pub(crate) fn sphere_shape(&mut self, params: &ParamList) -> Result<ShapeKind, ParseError> {
        let radius = params.float("radius", 1.0)?;
        if !(radius > 0.0 && radius.is_finite()) {
            let at = params.find("radius").expect("a bad radius was given");
            return Err(at.error(format!("sphere radius must be positive, found {radius}")));
        }
        let (z0, z1) = (
            params.float("zmin", -radius)?,
            params.float("zmax", radius)?,
        );
        let z_min = z0.min(z1).clamp(-radius, radius);
        let z_max = z0.max(z1).clamp(-radius, radius);
        let phi_max = phi_max(params)?;
        if z_min <= -radius && z_max >= radius && phi_max >= std::f32::consts::TAU {
            return Ok(ShapeKind::Sphere { radius });
        }
        Ok(ShapeKind::Quadric(Quadric::Sphere {
            radius,
            z_min,
            z_max,
            phi_max,
        }))
    }

    /// `Shape "disk"`.
    pub(crate) fn disk_shape(
        &mut self,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<ShapeKind, ParseError> {
        let height = params.float("height", 0.0)?;
        let radius = params.float("radius", 1.0)?;
        let inner_radius = params.float("innerradius", 0.0)?;
        if !(radius > 0.0 && inner_radius >= 0.0 && inner_radius < radius) {
            return Err(loc.error(format!(
                "disk needs 0 <= innerradius < radius, found {inner_radius} and {radius}"
            )));
        }
        let phi_max = phi_max(params)?;
        if phi_max >= std::f32::consts::TAU {
            return Ok(ShapeKind::Disk {
                height,
                radius,
                inner_radius,
            });
        }
        Ok(ShapeKind::Quadric(Quadric::Disk {
            height,
            radius,
            inner_radius,
            phi_max,
        }))
    }

    /// `Shape "cylinder"` (pbrt-v4's defaults: radius 1, z from −1 to 1).
    pub(crate) fn cylinder_shape(&mut self, params: &ParamList) -> Result<ShapeKind, ParseError> {
        let radius = params.float("radius", 1.0)?;
        if !(radius > 0.0 && radius.is_finite()) {
            let at = params.find("radius").expect("a bad radius was given");
            return Err(at.error(format!("cylinder radius must be positive, found {radius}")));
        }
        let (z0, z1) = (params.float("zmin", -1.0)?, params.float("zmax", 1.0)?);
        Ok(ShapeKind::Quadric(Quadric::Cylinder {
            radius,
            z_min: z0.min(z1),
            z_max: z0.max(z1),
            phi_max: phi_max(params)?,
        }))
    }

    /// `Shape "bilinearmesh"`: `P`, `indices` (four a patch; optional for one patch),
    /// `uv`, `N`.
    pub(crate) fn bilinear_shape(
        &mut self,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<ShapeKind, ParseError> {
        let positions = params
            .vec3s("P", &["point3", "point"])?
            .ok_or_else(|| loc.error("bilinearmesh needs \"point3 P\""))?;
        let indices = match params.indices("indices")? {
            Some(i) => i,
            None if positions.len() == 4 => vec![0, 1, 2, 3],
            None => {
                return Err(loc.error(format!(
                    "bilinearmesh needs \"integer indices\" (it has {} vertices, not 4)",
                    positions.len()
                )));
            }
        };
        let normals = params
            .vec3s("N", &["normal", "normal3"])?
            .unwrap_or_default();
        let uvs = params
            .vec2s("uv", &["point2", "float"])?
            .unwrap_or_default();
        if params.find("emissionfilename").is_some() {
            return Err(
                loc.error("bilinearmesh \"emissionfilename\" (image area lights) is not supported")
            );
        }
        let mesh = MeshData {
            positions,
            normals,
            uvs,
            indices,
        };
        Ok(ShapeKind::Bilinear {
            asset: self.add_patches(&mesh, loc, "bilinearmesh")?,
        })
    }

    /// Validates a patch mesh and stores it; errors name the Shape at `loc` and `what`.
    pub(crate) fn add_patches(
        &mut self,
        mesh: &MeshData,
        loc: &FileLoc,
        what: &str,
    ) -> Result<crate::description::AssetId, ParseError> {
        validate_patches(mesh).map_err(|e| loc.error(format!("{what}: {e}")))?;
        Ok(self.assets.insert_mesh(mesh))
    }

    /// `Shape "loopsubdiv"`: `P`, `indices`, `levels` (default 3).
    pub(crate) fn loop_subdiv_shape(
        &mut self,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<ShapeKind, ParseError> {
        let positions = params
            .vec3s("P", &["point3", "point"])?
            .ok_or_else(|| loc.error("loopsubdiv needs \"point3 P\""))?;
        let indices = params
            .indices("indices")?
            .ok_or_else(|| loc.error("loopsubdiv needs \"integer indices\""))?;
        let levels = params.int("levels", 3)?;
        if !(0..=16).contains(&levels) {
            let msg = format!("loopsubdiv levels must be in 0..=16, found {levels}");
            return Err(params
                .find("levels")
                .map_or(loc.error(&msg), |p| p.error(&msg)));
        }
        let levels = levels as u32;
        if let Some(s) = params.string("scheme")?
            && s != "loop"
        {
            self.warn(
                loc,
                format!("loopsubdiv \"scheme\" \"{s}\" ignored: Loop's is used"),
            );
        }
        let control = MeshData {
            positions,
            normals: Vec::new(),
            uvs: Vec::new(),
            indices,
        };
        let tris = subdivide::triangles_after(control.triangle_count() as u64, levels);
        if tris > subdivide::MAX_TRIANGLES {
            let msg = format!(
                "loopsubdiv: {levels} levels would make {tris} triangles, more than the {} allowed",
                subdivide::MAX_TRIANGLES
            );
            return Err(params
                .find("levels")
                .map_or(loc.error(&msg), |p| p.error(&msg)));
        }
        // The build subdivides; a bad topology is found here already, with the file's
        // position, by subdividing no level.
        super::shapes::validate_mesh(&control)
            .and_then(|()| subdivide::loop_subdivide(&control, 0).map(|_| ()))
            .map_err(|e| loc.error(format!("loopsubdiv: {e}")))?;
        Ok(ShapeKind::LoopSubdiv {
            asset: self.assets.insert_mesh(&control),
            levels,
        })
    }
}

/// Checks a patch mesh: four indices a patch, in range, matching `N` and `uv` counts,
/// finite positions.
pub(crate) fn validate_patches(mesh: &MeshData) -> Result<(), String> {
    super::shapes::validate_faces(mesh, 4, "patches")
}
