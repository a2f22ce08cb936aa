//! Bounds on what a scene may ask for: every parameter that sizes an allocation or a
//! loop of the parse, the build or the render, beside the module that owns it where
//! there is one ([`crate::filter::MAX_FILTER_RADIUS`],
//! [`crate::texture::MAX_TEXTURE_EVALUATIONS`], [`crate::texture::MAX_IMAGE_VALUES`]),
//! here otherwise.
//!
//! The parser refuses a value past its bound with file:line; [`check`] refuses a
//! description from elsewhere (the master at submit, [`crate::Scene::build`] on a
//! worker), naming the field, so that a crafted description errs instead of aborting
//! a worker. It must not know about files.

use crate::description::{
    ConductorSpec, EnvironmentDesc, FloatTexture, IntegratorKind, LayerDesc, LightDesc,
    LightSpectrum, MaterialDesc, MediumKind, RgbTexture, Roughness, SceneDescription,
};

/// Largest `maxdepth`: bounces per path, hence the loop of every sample (pbrt-v4 has no
/// bound; the scenes we render ask for 3 to 65). A path traces at most two rays a
/// bounce, well within what the master accepts of a block (`MAX_RAYS_PER_SAMPLE`).
pub const MAX_DEPTH: u32 = 1024;

/// Most photon paths a pass may shoot (`photonsperiteration`): a pass's photons are held
/// whole, by the master while its map is out and by every worker that grids it.
pub const MAX_PHOTONS_PER_PASS: u32 = 1 << 24;

/// Most shapes a scene may hold once its object instances are placed (each is a
/// transform, a material and a reference, about 130 bytes): instancing multiplies a
/// file's shapes, so a file of a few hundred kilobytes could otherwise ask for billions.
pub const MAX_SHAPES: usize = 1 << 22;

/// Most values a `uniformgrid` medium's density may hold (each is 4 bytes of the
/// description that travels to every worker).
pub const MAX_GRID_VALUES: u64 = 1 << 24;

/// Most `Include` and `Import` directives one scene may read, counted over all its
/// files: each is read again wherever it is named, so two includes a level for 32 levels
/// would read four billion files.
pub const MAX_INCLUDES: u32 = 1 << 16;

/// Most scattering events a layered material's estimate may take (`maxdepth` ×
/// `nsamples` of `coateddiffuse`/`coatedconductor`): every BSDF evaluation, sample and
/// pdf of such a surface walks that many times (pbrt-v4's defaults: 10 × 1; it has no
/// bound).
pub const MAX_LAYER_EVENTS: u32 = 4096;

/// Most bytes a gzip-compressed file the scene names (`.pbrt.gz`, `.ply.gz`) may
/// decompress to: gzip packs up to about a thousand bytes into one, so its size on disk
/// bounds nothing.
pub const MAX_GUNZIPPED_BYTES: u64 = 4 << 30;

/// Refuses a description whose filter ([`crate::filter::check`]), path depth or photon
/// count is past its bound, naming the field. Textures are checked by
/// [`crate::texture::check_references`], image files by their headers.
pub fn check(d: &SceneDescription) -> Result<(), String> {
    crate::filter::check(&d.filter).map_err(|e| format!("filter {e}"))?;
    d.film.sensor.check()?;
    if let Some(c) = &d.film.crop {
        let [x0, x1, y0, y1] = c.window;
        let ordered = (0.0..=1.0).contains(&x0) && x0 <= x1 && x1 <= 1.0;
        let ordered = ordered && (0.0..=1.0).contains(&y0) && y0 <= y1 && y1 <= 1.0;
        if !ordered || c.size() != (d.film.width, d.film.height) {
            return Err(format!(
                "film crop window {:?} of {}×{} is not the film's {}×{}",
                c.window, c.full_width, c.full_height, d.film.width, d.film.height
            ));
        }
    }
    let depth = d.integrator.max_depth;
    if depth > MAX_DEPTH {
        return Err(format!(
            "integrator maxdepth {depth}: must be at most {MAX_DEPTH}"
        ));
    }
    let photons = match d.integrator.kind {
        IntegratorKind::Path | IntegratorKind::VolPath => None,
        IntegratorKind::Sppm(p) | IntegratorKind::PhotonMap(p) => p.photons_per_pass,
        IntegratorKind::CausticPath(c) => c.photons_per_pass,
    };
    for (i, m) in d.materials.iter().enumerate() {
        if let MaterialDesc::CoatedDiffuse { layer, .. }
        | MaterialDesc::CoatedConductor { layer, .. } = m
        {
            check_layer(layer).map_err(|e| format!("material {i}: {e}"))?;
        }
    }
    check_spectra(d)?;
    check_texture_references(d)?;
    check_media(d)?;
    if let Some(n) = photons
        && !(1..=MAX_PHOTONS_PER_PASS).contains(&n)
    {
        return Err(format!(
            "integrator photonsperiteration {n}: must be 1..={MAX_PHOTONS_PER_PASS}"
        ));
    }
    Ok(())
}

/// Refuses a description's spectra that no spectrum has, and references to spectra it
/// does not hold (by materials' dispersion and measured conductors, and by lights).
fn check_spectra(d: &SceneDescription) -> Result<(), String> {
    for (i, s) in d.spectra.iter().enumerate() {
        s.check().map_err(|e| format!("spectrum {i}: {e}"))?;
    }
    let n = d.spectra.len();
    let refer = |what: String, i: u32| {
        if (i as usize) < n {
            Ok(())
        } else {
            Err(format!("{what} names spectrum {i} of {n}"))
        }
    };
    let conductor = |what: String, spec: &ConductorSpec| match spec {
        ConductorSpec::Measured { spectra, .. } => {
            spectra.iter().try_for_each(|&s| refer(what.clone(), s))
        }
        _ => Ok(()),
    };
    for (i, m) in d.materials.iter().enumerate() {
        match m {
            MaterialDesc::Dielectric {
                dispersion: Some(s),
                ..
            } => refer(format!("material {i}"), *s)?,
            MaterialDesc::Conductor { spec, .. } => conductor(format!("material {i}"), spec)?,
            MaterialDesc::CoatedConductor {
                conductor: spec, ..
            } => conductor(format!("material {i}"), spec)?,
            _ => {}
        }
    }
    let light = |what: String, s: &Option<LightSpectrum>| match s {
        Some(ls) if !ls.scale.is_finite() => Err(format!("{what}: spectrum scale {}", ls.scale)),
        Some(ls) => refer(what, ls.spectrum),
        None => Ok(()),
    };
    for (i, s) in d.shapes.iter().enumerate() {
        if let Some(a) = &s.area_light {
            light(format!("shape {i}'s area light"), &a.spectrum)?;
            if let Some(p) = a.power
                && !(p.is_finite() && p > 0.0)
            {
                return Err(format!("shape {i}'s area light: power {p}"));
            }
        }
    }
    for (i, l) in d.lights.iter().enumerate() {
        let s = match l {
            LightDesc::Point { spectrum, .. }
            | LightDesc::Spot { spectrum, .. }
            | LightDesc::Distant { spectrum, .. }
            | LightDesc::Infinite { spectrum, .. } => spectrum,
            LightDesc::Environment(e) => {
                check_environment(e).map_err(|m| format!("light {i}: {m}"))?;
                continue;
            }
            LightDesc::Goniometric(g) => {
                check_photometric(g.world_from_light, 1.0, 90.0, g.power)
                    .map_err(|m| format!("light {i}: {m}"))?;
                &g.spectrum
            }
            LightDesc::Projection(p) => {
                check_photometric(p.world_from_light, p.scale, p.fov_deg, p.power)
                    .map_err(|m| format!("light {i}: {m}"))?;
                continue;
            }
        };
        light(format!("light {i}"), s)?;
    }
    Ok(())
}

/// Refuses a goniometric or projection light's numbers that no such light has: a
/// transform that is singular or not finite, a scale or power that is not finite, a
/// field of view outside (0, 180) degrees.
fn check_photometric(
    world_from_light: glam::Mat4,
    scale: f32,
    fov_deg: f32,
    power: Option<f32>,
) -> Result<(), String> {
    let m = glam::Mat3::from_mat4(world_from_light);
    if !(world_from_light.is_finite() && m.determinant().is_normal()) {
        return Err("light transform is singular or not finite".into());
    }
    if !scale.is_finite() {
        return Err(format!("light scale {scale}"));
    }
    if !(fov_deg > 0.0 && fov_deg < 180.0) {
        return Err(format!("projection fov {fov_deg}"));
    }
    if power.is_some_and(|p| !(p.is_finite() && p > 0.0)) {
        return Err(format!("light power {power:?}"));
    }
    Ok(())
}

/// Refuses references to textures the description does not hold, by materials and by
/// shapes' alpha (and a bumped material's to a material): the render would read them as
/// 0. The parser makes only references that hold; a description from elsewhere meets
/// this. Textures' references to textures are [`crate::texture::check_references`]'.
fn check_texture_references(d: &SceneDescription) -> Result<(), String> {
    let n = d.textures.len();
    let rgb = |t: &RgbTexture| match t {
        RgbTexture::Texture(i) => Some(*i),
        RgbTexture::Constant(_) => None,
    };
    let float = |t: &FloatTexture| match t {
        FloatTexture::Texture(i) => Some(*i),
        FloatTexture::Constant(_) => None,
    };
    let rough = |r: &Roughness| [float(&r.u), float(&r.v)];
    let layer = |l: &LayerDesc| [float(&l.thickness), rgb(&l.albedo), float(&l.g)];
    let spec = |s: &ConductorSpec| match s {
        ConductorSpec::Reflectance(t) => rgb(t),
        ConductorSpec::EtaK { .. }
        | ConductorSpec::ScaledEtaK { .. }
        | ConductorSpec::Measured { .. } => None,
    };
    for (i, m) in d.materials.iter().enumerate() {
        let refs: Vec<Option<u32>> = match m {
            MaterialDesc::Diffuse { reflectance } => vec![rgb(reflectance)],
            MaterialDesc::Dielectric { roughness, .. } => rough(roughness).to_vec(),
            MaterialDesc::ThinDielectric { .. }
            | MaterialDesc::Interface
            | MaterialDesc::Measured { .. } => vec![],
            MaterialDesc::Conductor {
                spec: s, roughness, ..
            } => [vec![spec(s)], rough(roughness).to_vec()].concat(),
            MaterialDesc::Mix { amount, .. } => vec![float(amount)],
            MaterialDesc::DiffuseTransmission {
                reflectance,
                transmittance,
                ..
            } => vec![rgb(reflectance), rgb(transmittance)],
            MaterialDesc::CoatedDiffuse {
                reflectance,
                roughness,
                layer: l,
                ..
            } => [
                vec![rgb(reflectance)],
                rough(roughness).to_vec(),
                layer(l).to_vec(),
            ]
            .concat(),
            MaterialDesc::CoatedConductor {
                interface_roughness,
                conductor,
                conductor_roughness,
                layer: l,
                ..
            } => [
                vec![spec(conductor)],
                rough(interface_roughness).to_vec(),
                rough(conductor_roughness).to_vec(),
                layer(l).to_vec(),
            ]
            .concat(),
            MaterialDesc::Bumped {
                material,
                displacement,
                normal_map,
            } => {
                if *material as usize >= d.materials.len() {
                    return Err(format!(
                        "material {i} bumps material {material} of {}",
                        d.materials.len()
                    ));
                }
                vec![displacement.as_ref().and_then(float), *normal_map]
            }
        };
        if let Some(t) = refs.into_iter().flatten().find(|&t| t as usize >= n) {
            return Err(format!("material {i} names texture {t} of {n}"));
        }
    }
    for (i, s) in d.shapes.iter().enumerate() {
        if let Some(t) = s.alpha.as_ref().and_then(float)
            && t as usize >= n
        {
            return Err(format!("shape {i}'s alpha names texture {t} of {n}"));
        }
    }
    Ok(())
}

/// Refuses an environment map's numbers that no map has: a scale or illuminance that
/// is negative or not finite, a transform whose directions cannot be inverted, a
/// portal corner that is not finite.
fn check_environment(e: &EnvironmentDesc) -> Result<(), String> {
    if !(e.scale.is_finite() && e.scale >= 0.0) {
        return Err(format!("environment scale {}", e.scale));
    }
    if let Some(lux) = e.illuminance
        && !(lux.is_finite() && lux > 0.0)
    {
        return Err(format!("environment illuminance {lux}"));
    }
    let m = glam::Mat3::from_mat4(e.world_from_light);
    let det = m.determinant();
    if !(m.is_finite() && det.is_normal()) {
        return Err("environment transform is singular or not finite".into());
    }
    if e.portal.is_some_and(|p| p.iter().any(|c| !c.is_finite())) {
        return Err("environment portal corner not finite".into());
    }
    Ok(())
}

/// Refuses media whose coefficients are not finite and non-negative, whose `g` is outside
/// (−1, 1), or whose spectra are missing, and interfaces or a camera naming media the
/// description does not hold.
fn check_media(d: &SceneDescription) -> Result<(), String> {
    let n = d.spectra.len();
    for (i, m) in d.media.iter().enumerate() {
        for (field, c) in [("sigma_a", &m.sigma_a), ("sigma_s", &m.sigma_s)] {
            if !(c.rgb.is_finite() && c.rgb.min_element() >= 0.0) {
                return Err(format!(
                    "medium {i} {field} {}: must be finite and non-negative",
                    c.rgb
                ));
            }
            if let Some(s) = c.spectrum {
                if !(s.scale.is_finite() && s.scale >= 0.0) {
                    return Err(format!("medium {i} {field}: spectrum scale {}", s.scale));
                }
                if s.spectrum as usize >= n {
                    return Err(format!(
                        "medium {i} {field} names spectrum {} of {n}",
                        s.spectrum
                    ));
                }
            }
        }
        if !(m.le.is_finite() && m.le.min_element() >= 0.0) {
            return Err(format!(
                "medium {i} Le {}: must be finite and non-negative",
                m.le
            ));
        }
        if let Some(s) = m.le_spectrum
            && (!s.scale.is_finite() || s.spectrum as usize >= n)
        {
            return Err(format!(
                "medium {i} Le names spectrum {} of {n} scaled by {}",
                s.spectrum, s.scale
            ));
        }
        if let MediumKind::UniformGrid(grid) = &m.kind {
            let count: u64 = grid.n.iter().map(|&v| v as u64).product();
            if grid.n.contains(&0) || count > MAX_GRID_VALUES || grid.density.len() as u64 != count
            {
                return Err(format!(
                    "medium {i} density: {} values for a grid of {:?} (at most {MAX_GRID_VALUES})",
                    grid.density.len(),
                    grid.n
                ));
            }
            if grid.density.iter().any(|d| !(d.is_finite() && *d >= 0.0)) {
                return Err(format!(
                    "medium {i} density: values must be finite and non-negative"
                ));
            }
            if !(grid.p0.is_finite() && grid.p1.is_finite() && grid.p0.cmplt(grid.p1).all()) {
                return Err(format!(
                    "medium {i} p0 {} p1 {}: an empty box",
                    grid.p0, grid.p1
                ));
            }
        }
        crate::volume::check_kind(&m.kind).map_err(|e| format!("medium {i}: {e}"))?;
        if !m.world_from_medium.is_finite() {
            return Err(format!("medium {i} transform is not finite"));
        }
        if !(m.g > -1.0 && m.g < 1.0) {
            return Err(format!("medium {i} g {}: must lie in (-1, 1)", m.g));
        }
    }
    let media = d.media.len();
    let refer = |what: String, m: Option<u32>| match m {
        Some(m) if m as usize >= media => Err(format!("{what} names medium {m} of {media}")),
        _ => Ok(()),
    };
    refer("the camera".into(), d.camera_medium)?;
    for (i, s) in d.shapes.iter().enumerate() {
        if let Some(mi) = s.medium_interface {
            refer(format!("shape {i}'s inside"), mi.inside)?;
            refer(format!("shape {i}'s outside"), mi.outside)?;
        }
    }
    Ok(())
}

/// Refuses a layered material's slab whose walks would be past [`MAX_LAYER_EVENTS`].
pub fn check_layer(l: &LayerDesc) -> Result<(), String> {
    let events = u64::from(l.max_depth.max(1)) * u64::from(l.n_samples);
    if events > u64::from(MAX_LAYER_EVENTS) {
        return Err(format!(
            "maxdepth {} × nsamples {} = {events} scattering events an estimate: must be at most {MAX_LAYER_EVENTS}",
            l.max_depth, l.n_samples
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::description::{FilterKind, PhotonDesc};

    #[test]
    fn media_with_bad_coefficients_or_missing_indices_are_refused_naming_the_field() {
        let src = "MakeNamedMedium \"fog\" \"string type\" \"homogeneous\"\n\
                   MediumInterface \"fog\" Camera \"perspective\" WorldBegin\n\
                   MediumInterface \"fog\" \"\" Material \"interface\" Shape \"sphere\"";
        let d = crate::parse::parse_pbrt_str(src, std::path::Path::new("t.pbrt"))
            .unwrap()
            .description;
        assert_eq!(check(&d), Ok(()));
        let refused = |f: &dyn Fn(&mut SceneDescription), needle: &str| {
            let mut bad = d.clone();
            f(&mut bad);
            let e = check(&bad).unwrap_err();
            assert!(e.contains(needle), "{e} lacks {needle}");
        };
        refused(&|d| d.media[0].sigma_a.rgb.x = -1.0, "medium 0 sigma_a");
        refused(&|d| d.media[0].sigma_s.rgb.y = f32::NAN, "medium 0 sigma_s");
        refused(&|d| d.media[0].le.z = f32::INFINITY, "medium 0 Le");
        refused(&|d| d.media[0].g = 1.0, "medium 0 g");
        refused(
            &|d| d.camera_medium = Some(1),
            "the camera names medium 1 of 1",
        );
        refused(
            &|d| d.shapes[0].medium_interface.as_mut().unwrap().inside = Some(3),
            "shape 0's inside names medium 3 of 1",
        );
        refused(
            &|d| {
                d.media[0].sigma_s.spectrum = Some(LightSpectrum {
                    spectrum: 9,
                    scale: 1.0,
                })
            },
            "medium 0 sigma_s names spectrum 9",
        );
    }

    #[test]
    fn textures_a_description_lacks_are_refused_not_read_as_zero() {
        let src = "Camera \"perspective\" WorldBegin \
                   Texture \"c\" \"spectrum\" \"checkerboard\" \
                   Material \"diffuse\" \"texture reflectance\" \"c\" \
                   Material \"coateddiffuse\" Shape \"sphere\"";
        let d = crate::parse::parse_pbrt_str(src, std::path::Path::new("t.pbrt"))
            .unwrap()
            .description;
        assert_eq!(check(&d), Ok(()));
        let n = d.textures.len() as u32;
        assert!(matches!(
            d.materials[0],
            MaterialDesc::Diffuse {
                reflectance: RgbTexture::Texture(_)
            }
        ));
        let refused = |f: &dyn Fn(&mut SceneDescription), needle: &str| {
            let mut bad = d.clone();
            f(&mut bad);
            let e = check(&bad).unwrap_err();
            assert!(e.contains(needle), "{e} lacks {needle}");
        };
        refused(&|d| d.textures.clear(), "material 0 names texture 0 of 0");
        refused(
            &|d| match &mut d.materials[1] {
                MaterialDesc::CoatedDiffuse { layer, .. } => {
                    layer.thickness = FloatTexture::Texture(n)
                }
                _ => unreachable!("coateddiffuse"),
            },
            &format!("material 1 names texture {n} of {n}"),
        );
        refused(
            &|d| d.shapes[0].alpha = Some(FloatTexture::Texture(n + 3)),
            &format!("shape 0's alpha names texture {} of {n}", n + 3),
        );
        refused(
            &|d| {
                d.materials.push(MaterialDesc::Bumped {
                    material: 9,
                    displacement: None,
                    normal_map: None,
                })
            },
            "bumps material 9",
        );
    }

    #[test]
    fn spectra_that_are_malformed_or_missing_are_refused() {
        use crate::spectrum::{PiecewiseLinear, Spectrum};
        let src = "Camera \"perspective\" WorldBegin Material \"conductor\" \
                   Material \"dielectric\" \"spectrum eta\" \"glass-BK7\" Shape \"sphere\"";
        let d = crate::parse::parse_pbrt_str(src, std::path::Path::new("t.pbrt"))
            .unwrap()
            .description;
        assert_eq!(check(&d), Ok(()));
        assert_eq!(d.spectra.len(), 3, "copper's eta and k, BK7");
        // A conductor, a glass and a light naming spectra the description lacks.
        let mut cut = d.clone();
        cut.spectra.truncate(1);
        let e = check(&cut).unwrap_err();
        assert!(e.starts_with("material 0 names spectrum 1 of 1"), "{e}");
        let mut cut = d.clone();
        cut.spectra.truncate(2);
        assert!(
            check(&cut)
                .unwrap_err()
                .starts_with("material 1 names spectrum 2 of 2")
        );
        let mut lit = d.clone();
        lit.lights.push(LightDesc::Infinite {
            radiance: glam::Vec3::ONE,
            spectrum: Some(LightSpectrum {
                spectrum: 7,
                scale: 1.0,
            }),
        });
        assert!(
            check(&lit)
                .unwrap_err()
                .starts_with("light 0 names spectrum 7 of 3")
        );
        // Tabulated data a worker cannot evaluate: empty, unequal, decreasing, not finite.
        for (lambda, values) in [
            (vec![], vec![]),
            (vec![400.0, 500.0], vec![1.0]),
            (vec![500.0, 400.0], vec![1.0, 1.0]),
            (vec![400.0, 500.0], vec![1.0, f32::NAN]),
        ] {
            let mut bad = d.clone();
            bad.spectra[2] = Spectrum::PiecewiseLinear(PiecewiseLinear { lambda, values });
            let e = check(&bad).unwrap_err();
            assert!(e.starts_with("spectrum 2: "), "{e}");
        }
    }

    fn scene() -> SceneDescription {
        let src = "Camera \"perspective\" WorldBegin Shape \"sphere\"";
        crate::parse::parse_pbrt_str(src, std::path::Path::new("t.pbrt"))
            .unwrap()
            .description
    }

    #[test]
    fn a_description_past_a_bound_is_refused_naming_the_field() {
        assert_eq!(check(&scene()), Ok(()));
        let mut d = scene();
        d.filter.kind = FilterKind::Gaussian { sigma: 0.5 };
        d.filter.radius = [1.5, 1e8];
        let e = check(&d).unwrap_err();
        assert!(e.starts_with("filter yradius 100000000: must be"), "{e}");
        let mut d = scene();
        d.integrator.max_depth = MAX_DEPTH + 1;
        assert!(
            check(&d)
                .unwrap_err()
                .starts_with("integrator maxdepth 1025")
        );
        let mut d = scene();
        d.integrator.kind = IntegratorKind::Sppm(PhotonDesc {
            radius: 1.0,
            photons_per_pass: Some(MAX_PHOTONS_PER_PASS + 1),
        });
        assert!(
            check(&d)
                .unwrap_err()
                .contains("photonsperiteration 16777217")
        );
        let src = "Camera \"perspective\" WorldBegin Material \"coateddiffuse\" Shape \"sphere\"";
        let mut d = crate::parse::parse_pbrt_str(src, std::path::Path::new("t.pbrt"))
            .unwrap()
            .description;
        assert_eq!(check(&d), Ok(()));
        let Some(MaterialDesc::CoatedDiffuse { layer, .. }) = d.materials.last_mut() else {
            panic!("{:?}", d.materials)
        };
        layer.n_samples = 1 << 20;
        let e = check(&d).unwrap_err();
        assert!(e.contains("nsamples 1048576"), "{e}");
    }
}
