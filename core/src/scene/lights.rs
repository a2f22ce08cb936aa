//! Building a scene's lights: each emissive shape's lights (a mesh's, one a triangle) and
//! each light's [`Emission`], with its dense spectrum when paths carry spectra
//! (pbrt-v4's normalisation). It must not sample or evaluate lights ([`crate::light`] does).

use std::sync::Arc;

use glam::{DMat4, Mat3A, Vec3, Vec3A};

use crate::description::{
    AssetId, AssetStore, ColorEncoding, ColourMode, EnvironmentDesc, GoniometricDesc,
    IntegratorKind, LightSpectrum, ProjectionDesc, Rgb, SceneDescription,
};
use crate::geometry::Shape;
use crate::light::{
    Emission, EnvironmentMap, GoniometricLight, Light, ProjectionLight, SurfaceSampler,
};
use crate::spectrum::{DenseSpectrum, Spectrum};
use crate::texture::{ImageFile, ImageMap};

/// Whether paths carry spectra: what the description asks, unless photons carry RGB.
pub(super) fn spectral_transport(desc: &SceneDescription, warnings: &mut Vec<String>) -> bool {
    if desc.integrator.colour != ColourMode::Spectral {
        return false;
    }
    if !matches!(
        desc.integrator.kind,
        IntegratorKind::Path | IntegratorKind::VolPath
    ) {
        warnings.push("photon passes carry RGB: the scene renders in RGB, not spectrally".into());
        return false;
    }
    true
}

/// A light's [`Emission`]: for spectral transport (`emission` given) its dense spectrum,
/// pbrt-v4's normalisation included, is added to `emission`: the file's spectrum, or its
/// RGB upsampled as an illuminant over the illuminant's photometric integral.
pub(super) fn emission_of(
    rgb: Vec3,
    spectrum: Option<LightSpectrum>,
    spectra: &[Spectrum],
    emission: &mut Option<Vec<DenseSpectrum>>,
) -> Emission {
    let Some(emission) = emission else {
        return Emission::rgb(rgb);
    };
    let dense = match spectrum.and_then(|ls| Some((spectra.get(ls.spectrum as usize)?, ls.scale))) {
        Some((s, scale)) => DenseSpectrum::from_fn(|l| s.eval(l) * scale),
        None => {
            let srgb = crate::spectrum::ColorSpaceId::Srgb.get();
            let s = crate::spectrum::RgbIlluminantSpectrum::new(srgb, rgb.to_array());
            let k = 1.0 / crate::spectrum::photometric(|l| srgb.illuminant.eval(l));
            DenseSpectrum::from_fn(|l| s.eval(l) * k)
        }
    };
    // Equal spectra (every triangle of a mesh, the same lamp twice) share one.
    let index = match emission.iter().position(|e| *e == dense) {
        Some(i) => i,
        None => {
            emission.push(dense);
            emission.len() - 1
        }
    };
    Emission {
        rgb,
        spectrum: index as u32,
        scale: 1.0,
    }
}

/// An environment map's light: its image decoded (integer texels as sRGB, as pbrt-v4
/// reads them), checked square and finite, scaled by `scale` and to `illuminance`, its
/// portal moved into render space.
pub(super) fn environment_light(
    e: &EnvironmentDesc,
    assets: &AssetStore,
    render_from_world: DMat4,
    scene_radius: f32,
) -> Result<Light, String> {
    let id = e.asset;
    let bytes = assets
        .get(&id)
        .ok_or_else(|| format!("environment map asset {} was not provided", id.to_hex()))?;
    let decoded = ImageFile::from_asset(bytes)
        .and_then(|f| f.decode())
        .map_err(|r| format!("environment map asset {}: {r}", id.to_hex()))?;
    if decoded.non_finite > 0 {
        return Err(format!(
            "environment map: {} NaN or infinite values: not suitable as a light",
            decoded.non_finite
        ));
    }
    let data = decoded.data;
    if data.width != data.height {
        return Err(format!(
            "environment map: {}×{} is not square, so not an equal-area map",
            data.width, data.height
        ));
    }
    let texels = ImageMap::build(&data, ColorEncoding::Srgb).rgb_texels();
    let mut scale = e.scale;
    if let Some(lux) = e.illuminance {
        let k = crate::light::environment::map_illuminance(&texels, data.width);
        if k > 0.0 {
            scale *= (lux as f64 / k) as f32;
        }
    }
    let to_render =
        |p: Vec3| Vec3A::from(render_from_world.transform_point3(p.as_dvec3()).as_vec3());
    let portal = e.portal.map(|p| p.map(to_render));
    // Render space is world space translated: directions keep the light's rotation.
    let render_from_light = Mat3A::from_mat4(e.world_from_light);
    let map = EnvironmentMap::new(data.width, texels, scale, render_from_light, portal)?;
    Ok(Light::Environment {
        map: Arc::new(map),
        scene_radius,
    })
}

/// A light image's texels (linear RGB; integer texels as sRGB, as pbrt-v4 reads them),
/// `what` naming it in errors: (width, height, texels).
fn light_texels(
    what: &str,
    id: AssetId,
    assets: &AssetStore,
) -> Result<(u32, u32, Vec<Rgb>), String> {
    let bytes = assets
        .get(&id)
        .ok_or_else(|| format!("{what} image asset {} was not provided", id.to_hex()))?;
    let decoded = ImageFile::from_asset(bytes)
        .and_then(|f| f.decode())
        .map_err(|r| format!("{what} image asset {}: {r}", id.to_hex()))?;
    if decoded.non_finite > 0 {
        return Err(format!(
            "{what}: {} NaN or infinite values: not suitable as a light",
            decoded.non_finite
        ));
    }
    let data = decoded.data;
    let texels = ImageMap::build(&data, ColorEncoding::Srgb).rgb_texels();
    Ok((data.width, data.height, texels))
}

/// A goniometric light: its square image's channels averaged, `power` normalised over
/// the image's mean (pbrt-v4's 4π × mean), the light at the CTM's origin.
pub(super) fn goniometric_light(
    g: &GoniometricDesc,
    intensity: Emission,
    assets: &AssetStore,
    render_from_world: DMat4,
) -> Result<Light, String> {
    let (w, h, rgb) = light_texels("goniometric light", g.asset, assets)?;
    if w != h {
        return Err(format!(
            "goniometric light: {w}×{h} is not square, so not an equal-area map"
        ));
    }
    let texels: Vec<f32> = rgb.iter().map(|t| (t.x + t.y + t.z) / 3.0).collect();
    let mut intensity = intensity;
    if let Some(phi) = g.power {
        let k_e = 4.0 * std::f32::consts::PI * GoniometricLight::mean_texel(&texels);
        if k_e > 0.0 {
            intensity = intensity.scaled(phi / k_e);
        }
    }
    let position = render_from_world
        .transform_point3(g.world_from_light.transform_point3(Vec3::ZERO).as_dvec3())
        .as_vec3();
    let light = GoniometricLight::new(
        Vec3A::from(position),
        Mat3A::from_mat4(g.world_from_light),
        intensity,
        w,
        texels,
    )?;
    Ok(Light::Goniometric(Arc::new(light)))
}

/// A projection light: its image times `scale`, `power` normalised over the image's
/// luminance × cos³ (pbrt-v4's), the light at the CTM's origin looking down its +z.
pub(super) fn projection_light(
    p: &ProjectionDesc,
    assets: &AssetStore,
    render_from_world: DMat4,
) -> Result<Light, String> {
    let (w, h, texels) = light_texels("projection light", p.asset, assets)?;
    let mut scale = p.scale;
    if let Some(phi) = p.power {
        let k_e = crate::light::photometric::projection_power_unit(&texels, w, h, p.fov_deg);
        if k_e > 0.0 {
            scale *= (phi as f64 / k_e) as f32;
        }
    }
    let texels = texels.iter().map(|&t| t * scale).collect();
    let position = render_from_world
        .transform_point3(p.world_from_light.transform_point3(Vec3::ZERO).as_dvec3())
        .as_vec3();
    let light = ProjectionLight::new(
        Vec3A::from(position),
        Mat3A::from_mat4(p.world_from_light),
        p.fov_deg,
        w,
        h,
        texels,
    )?;
    Ok(Light::Projection(Arc::new(light)))
}

/// An area light's emission image.
pub(super) fn emitter_image(
    id: AssetId,
    assets: &AssetStore,
) -> Result<crate::light::image::EmitterImage, String> {
    let (w, h, texels) = light_texels("area light", id, assets)?;
    crate::light::image::EmitterImage::new(w, h, texels)
}

/// The emission of one area light of a shape that `power` (`Some`) sets: pbrt-v4 makes
/// each shape, and each triangle of a mesh, a light of its own, each scaled to emit
/// `power` over its own area.
fn powered(radiance: Emission, power: Option<f32>, area: f32, two_sided: bool) -> Emission {
    match power {
        Some(phi) if area > 0.0 => {
            let sides = if two_sided { 2.0 } else { 1.0 };
            radiance.scaled(phi / (sides * area * std::f32::consts::PI))
        }
        _ => radiance,
    }
}

pub(super) fn add_area_lights(
    shape: &Shape,
    radiance: Emission,
    two_sided: bool,
    power: Option<f32>,
    lights: &mut Vec<Light>,
    warnings: &mut Vec<String>,
) {
    match shape {
        Shape::Mesh(m) => {
            for t in 0..m.triangle_count() {
                let p = m.triangle(t);
                let c = (p[0] - p[2]).cross(p[1] - p[2]);
                let area = 0.5 * c.length();
                if area == 0.0 {
                    // Degenerate triangles emit nothing but keep the index mapping intact.
                    lights.push(Light::Triangle {
                        p,
                        n: Vec3A::Z,
                        area: 0.0,
                        radiance: Emission::BLACK,
                        two_sided,
                    });
                    continue;
                }
                let mut n = c / (2.0 * area);
                if !m.normals.is_empty() {
                    let idx = &m.indices[3 * t as usize..3 * t as usize + 3];
                    let ns: Vec3A = idx.iter().map(|&i| m.normals[i as usize]).sum();
                    if n.dot(ns) < 0.0 {
                        n = -n;
                    }
                } else if m.flip_normals {
                    n = -n;
                }
                lights.push(Light::Triangle {
                    p,
                    n,
                    area,
                    radiance: powered(radiance, power, area, two_sided),
                    two_sided,
                });
            }
        }
        Shape::Sphere(s) => {
            let center = Vec3A::from(s.world_from_object.transform_point3(Vec3::ZERO));
            let sx = s.world_from_object.transform_vector3(Vec3::X).length();
            let sy = s.world_from_object.transform_vector3(Vec3::Y).length();
            let sz = s.world_from_object.transform_vector3(Vec3::Z).length();
            if (sx - sy).abs() > 1e-4 * sx || (sx - sz).abs() > 1e-4 * sx {
                warnings.push(format!(
                    "emissive sphere with non-uniform scale ({sx}, {sy}, {sz}) is sampled as a sphere of radius {}",
                    s.radius * sx
                ));
            }
            let radius = s.radius * sx;
            let area = 4.0 * std::f32::consts::PI * radius * radius;
            lights.push(Light::Sphere {
                center,
                radius,
                inward: s.flip_normals,
                radiance: powered(radiance, power, area, two_sided),
                two_sided,
            });
        }
        Shape::Quadric(q) => lights.push(Light::Surface {
            shape: Arc::new(SurfaceSampler::Quadric(Box::new(
                crate::geometry::quadric::QuadricAccel::new(q),
            ))),
            radiance,
            two_sided,
        }),
        Shape::Bilinear(m) => {
            // One light a patch, as a mesh has one a triangle: a hit's light is
            // `first + prim`.
            for i in 0..m.patch_count() {
                lights.push(Light::Surface {
                    shape: Arc::new(SurfaceSampler::Patch(
                        crate::geometry::bilinear::PatchSampler::new(m, i),
                    )),
                    radiance,
                    two_sided,
                });
            }
        }
        Shape::Disk(d) => {
            let xf = d.world_from_object;
            let nz = glam::Mat3::from_mat4(xf).inverse().transpose() * Vec3::Z;
            let mut n = Vec3A::from(nz.normalize());
            if d.flip_normals {
                n = -n;
            }
            let scale = xf
                .transform_vector3(Vec3::X)
                .cross(xf.transform_vector3(Vec3::Y))
                .length();
            let area = std::f32::consts::PI
                * (d.radius * d.radius - d.inner_radius * d.inner_radius)
                * scale;
            lights.push(Light::Disk {
                world_from_object: xf,
                n,
                height: d.height,
                radius: d.radius,
                inner_radius: d.inner_radius,
                area,
                radiance: powered(radiance, power, area, two_sided),
                two_sided,
            });
        }
    }
}
