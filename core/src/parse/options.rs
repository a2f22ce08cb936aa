//! Rendering options: `Camera`, `Film`, `Sampler`, `PixelFilter`, `Integrator`.
//!
//! Owns pbrt-v4's defaults for each and the mapping of what rayfarm does not implement
//! to the nearest thing it does, with a warning naming the substitution. It must not
//! touch the graphics state beyond defining the "camera" coordinate system.

use glam::Mat4;

use super::ParseError;
use super::directives::Builder;
use super::lexer::FileLoc;
use super::params::ParamList;
use super::state;
use crate::description::{ApertureShape, RealisticDesc};
use crate::description::{
    CameraDesc, CameraProjection, CausticDesc, ColourMode, CropDesc, FilmDesc, FilterDesc,
    FilterKind, IntegratorDesc, IntegratorKind, LightSamplerKind, PhotonDesc, Randomization,
    SamplerDesc, SamplerKind, SphericalMapping,
};
use crate::film::SensorDesc;

impl Builder {
    /// `Camera`: the CTM becomes camera-from-world and names the "camera" system.
    pub(crate) fn camera(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<(), ParseError> {
        let projection = match ty {
            "perspective" => CameraProjection::Perspective,
            "orthographic" => CameraProjection::Orthographic,
            "spherical" => CameraProjection::Spherical(
                match params.string("mapping")?.unwrap_or("equalarea") {
                    "equalarea" => SphericalMapping::EqualArea,
                    "equirectangular" => SphericalMapping::Equirectangular,
                    other => {
                        let p = params.find("mapping").expect("a mapping was given");
                        return Err(p.error(format!(
                        "unknown spherical camera mapping \"{other}\" (equalarea or equirectangular)"
                    )));
                    }
                },
            ),
            "realistic" => CameraProjection::Realistic(self.realistic(params, loc)?),
            other => {
                return Err(loc.error(format!(
                    "unknown camera \"{other}\" (perspective, orthographic, spherical or realistic)"
                )));
            }
        };
        let camera_from_world = self.state.gs.ctm;
        if !state::is_invertible(&camera_from_world) {
            return Err(loc.error("the camera transform (the CTM at Camera) is not invertible"));
        }
        let screen_window = match params.floats("screenwindow")? {
            // pbrt-v4's `frameaspectratio` sets the window a film of that aspect would get.
            None if params.find("frameaspectratio").is_some() => {
                let f = params.float("frameaspectratio", 1.0)?;
                if !(f > 0.0 && f.is_finite()) {
                    let p = params.find("frameaspectratio").expect("just found");
                    return Err(p.error(format!("frameaspectratio {f}: must be positive")));
                }
                Some(if f > 1.0 {
                    [-f, f, -1.0, 1.0]
                } else {
                    [-1.0, 1.0, -1.0 / f, 1.0 / f]
                })
            }
            None => None,
            Some([x0, x1, y0, y1]) => Some([*x0 as f32, *x1 as f32, *y0 as f32, *y1 as f32]),
            Some(v) => {
                let p = params.find("screenwindow").expect("just found");
                return Err(p.error(format!("expected 4 values, found {}", v.len())));
            }
        };
        // Only the perspective camera has a field of view (the others ignore `fov`).
        let fov_deg = match projection {
            CameraProjection::Perspective => params.float("fov", 90.0)?,
            _ => 90.0,
        };
        if !(fov_deg > 0.0 && fov_deg < 180.0) {
            let p = params
                .find("fov")
                .expect("fov out of range means it was given");
            return Err(p.error(format!("fov must be in (0, 180) degrees, found {fov_deg}")));
        }
        let lens_radius = params.float("lensradius", 0.0)?;
        let focal_distance = params.float("focaldistance", 1e6)?;
        self.exposure_time = self.shutter_interval(params, loc)?;
        self.state
            .named_coord
            .insert("camera".into(), camera_from_world.inverse());
        self.camera = Some(CameraDesc {
            camera_from_world,
            fov_deg,
            lens_radius,
            focal_distance,
            screen_window,
            projection,
        });
        Ok(())
    }

    /// The `realistic` camera's lens file (read now: its elements travel in the
    /// description), `aperturediameter`, `focusdistance` and built-in `aperture`; the film's
    /// diagonal is filled in when the scene is finished.
    fn realistic(
        &mut self,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<RealisticDesc, ParseError> {
        let Some(name) = params.string("lensfile")? else {
            return Err(loc.error("camera \"realistic\" needs a \"string lensfile\""));
        };
        let p = params.find("lensfile").expect("just read");
        let path = self
            .resolve(name)
            .map_err(|m| p.error(format!("lensfile {m}")))?;
        let text = super::gz::read_text(&path, self.max_gunzipped)
            .map_err(|e| p.error(format!("cannot read lens file \"{}\": {e}", path.display())))?;
        let elements = lens_elements(&text)
            .map_err(|m| p.error(format!("lens file \"{}\": {m}", path.display())))?;
        let aperture = match params.string("aperture")? {
            None => ApertureShape::Circle,
            Some("gaussian") => ApertureShape::Gaussian,
            Some("square") => ApertureShape::Square,
            Some("pentagon") => ApertureShape::Pentagon,
            Some("star") => ApertureShape::Star,
            Some(other) => {
                let p = params.find("aperture").expect("just read");
                return Err(p.error(format!(
                    "aperture \"{other}\": only pbrt-v4's built-in gaussian, square, pentagon and star are supported (aperture images are not yet)"
                )));
            }
        };
        let aperture_diameter_mm = params.float("aperturediameter", 1.0)?;
        let focus_distance = params.float("focusdistance", 10.0)?;
        for (name, v) in [
            ("aperturediameter", aperture_diameter_mm),
            ("focusdistance", focus_distance),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                let p = params.find(name).expect("only a given value can be bad");
                return Err(p.error(format!("{name} {v}: must be positive")));
            }
        }
        Ok(RealisticDesc {
            elements,
            aperture_diameter_mm,
            focus_distance,
            film_diagonal_mm: 35.0,
            aperture,
        })
    }

    /// pbrt's camera when the scene has no `Camera`: perspective at the origin, fov 90.
    pub(crate) fn default_camera(&self) -> CameraDesc {
        CameraDesc {
            camera_from_world: Mat4::IDENTITY,
            fov_deg: 90.0,
            lens_radius: 0.0,
            focal_distance: 1e6,
            screen_window: None,
            projection: Default::default(),
        }
    }

    /// `Film`.
    pub(crate) fn film(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<(), ParseError> {
        self.film = Some(self.film_from(ty, params, loc)?);
        Ok(())
    }

    /// A film from `ty` and `params` (pbrt's defaults: 1280×720, "pbrt.exr").
    pub(crate) fn film_from(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<FilmDesc, ParseError> {
        match ty {
            "rgb" => {}
            "gbuffer" | "spectral" => {
                self.warn(loc, format!("Film \"{ty}\" rendered as \"rgb\""));
            }
            other => return Err(loc.error(format!("unknown film \"{other}\""))),
        }
        let width = positive(params, "xresolution", 1280)?;
        let height = positive(params, "yresolution", 720)?;
        let filename = params.string("filename")?.unwrap_or("pbrt.exr").to_string();
        let crop = film_crop(params, width, height)?;
        self.film_diagonal = params.float("diagonal", 35.0)?;
        if !(self.film_diagonal > 0.0 && self.film_diagonal.is_finite()) {
            let p = params
                .find("diagonal")
                .expect("only a given value can be bad");
            return Err(p.error(format!(
                "diagonal {}: must be positive (mm)",
                self.film_diagonal
            )));
        }
        for ignored in ["savefp16"] {
            if params.find(ignored).is_some() {
                self.warn(
                    loc,
                    format!("Film \"{ignored}\" ignored: rayfarm writes linear sRGB radiance"),
                );
            }
        }
        // pbrt-v4 reads the clamp from the film; it is applied where the integrator's is.
        self.film_max_component_value = max_component_value(params)?;
        let sensor = self.sensor(params, loc)?;
        let (width, height) = crop.map_or((width, height), |c| c.size());
        Ok(FilmDesc {
            width,
            height,
            filename,
            sensor,
            crop,
        })
    }

    /// pbrt-v4's sensor parameters of the film: `iso` (100), `whitebalance` (0: none, or
    /// 6500 for a sensor other than `cie1931`), `sensor` (`cie1931`; others are read as
    /// it, with a warning). The imaging ratio's shutter interval is the camera's, applied
    /// when the scene is finished.
    fn sensor(&mut self, params: &ParamList, loc: &FileLoc) -> Result<SensorDesc, ParseError> {
        let iso = params.float("iso", 100.0)?;
        if !(iso.is_finite() && iso > 0.0) {
            let p = params.find("iso").expect("a bad value was given");
            return Err(p.error(format!("iso must be positive, found {iso}")));
        }
        let sensor = params.string("sensor")?.unwrap_or("cie1931").to_string();
        let mut white = params.float("whitebalance", 0.0)?;
        if sensor != "cie1931" {
            self.warn(
                loc,
                format!(
                    "Film \"sensor\" \"{sensor}\" read as \"cie1931\": RGB transport has no camera response curves"
                ),
            );
            if white == 0.0 {
                white = 6500.0;
            }
        }
        let (lo, hi) = crate::film::WHITE_BALANCE_RANGE;
        if white != 0.0 && !(lo..=hi).contains(&white) {
            let p = params.find("whitebalance").expect("a bad value was given");
            return Err(p.error(format!(
                "whitebalance must be 0 (none) or {lo} to {hi} kelvin, found {white}"
            )));
        }
        Ok(SensorDesc {
            imaging_ratio: iso / 100.0,
            white_balance: (white != 0.0).then_some(white),
        })
    }

    /// The camera's `shutteropen` (0) to `shutterclose` (1): its length scales the image,
    /// as pbrt-v4's imaging ratio does (ends given in the wrong order are swapped, with a
    /// warning, as pbrt-v4 does).
    fn shutter_interval(&mut self, params: &ParamList, loc: &FileLoc) -> Result<f32, ParseError> {
        let open = params.float("shutteropen", 0.0)?;
        let close = params.float("shutterclose", 1.0)?;
        if close < open {
            self.warn(
                loc,
                format!("camera shutterclose {close} before shutteropen {open}: swapped"),
            );
        }
        let t = (close - open).abs();
        if !(t.is_finite() && t > 0.0) {
            return Err(loc.error(format!(
                "the camera's shutter interval {open} to {close} is empty: the image would be black"
            )));
        }
        Ok(t)
    }

    /// `Sampler`.
    pub(crate) fn sampler(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<(), ParseError> {
        self.sampler = Some(self.sampler_from(ty, params, loc)?);
        Ok(())
    }

    /// A sampler from `ty` (pbrt's default is zsobol with 16 samples per pixel).
    pub(crate) fn sampler_from(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<SamplerDesc, ParseError> {
        let kind = self.sampler_kind(ty, params, loc)?;
        let samples_per_pixel = match kind {
            SamplerKind::Stratified { x, y, .. } => x.checked_mul(y).ok_or_else(|| {
                loc.error(format!(
                    "{x} × {y} strata are more samples than a pixel may take"
                ))
            })?,
            _ => positive(params, "pixelsamples", 16)?,
        };
        let seed = params.int("seed", 0)?;
        let seed = u64::try_from(seed).map_err(|_| {
            params
                .find("seed")
                .expect("negative means given")
                .error("the seed must not be negative")
        })?;
        Ok(SamplerDesc {
            kind,
            samples_per_pixel,
            seed,
        })
    }

    /// The sequence `ty` names, with its parameters (pbrt-v4's names and defaults).
    fn sampler_kind(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<SamplerKind, ParseError> {
        let randomization = |default: Randomization| -> Result<Randomization, ParseError> {
            let Some(name) = params.string("randomization")? else {
                return Ok(default);
            };
            let p = params.find("randomization").expect("given");
            match name {
                "none" => Ok(Randomization::None),
                "permutedigits" => Ok(Randomization::PermuteDigits),
                "fastowen" => Ok(Randomization::FastOwen),
                "owen" => Ok(Randomization::Owen),
                other => Err(p.error(format!("unknown randomization \"{other}\""))),
            }
        };
        Ok(match ty {
            "sobol" | "paddedsobol" => match randomization(Randomization::FastOwen)? {
                Randomization::FastOwen => SamplerKind::Sobol,
                r => SamplerKind::PaddedSobol { randomization: r },
            },
            "zsobol" => SamplerKind::ZSobol {
                randomization: randomization(Randomization::FastOwen)?,
            },
            "halton" => match randomization(Randomization::PermuteDigits)? {
                Randomization::FastOwen => {
                    return Err(params
                        .find("randomization")
                        .expect("given")
                        .error("the halton sampler has no \"fastowen\" randomization (pbrt-v4 refuses it too): use \"permutedigits\", \"owen\" or \"none\""));
                }
                r => SamplerKind::Halton { randomization: r },
            },
            "independent" => SamplerKind::Independent,
            "pmj02bn" => {
                self.warn(
                    loc,
                    "Sampler \"pmj02bn\": pmj02 points without pbrt-v4's blue-noise ordering across pixels",
                );
                SamplerKind::Pmj02
            }
            "stratified" => SamplerKind::Stratified {
                jitter: params.bool("jitter", true)?,
                x: positive(params, "xsamples", 4)?,
                y: positive(params, "ysamples", 4)?,
            },
            other => return Err(loc.error(format!("unknown sampler \"{other}\""))),
        })
    }

    /// `PixelFilter`.
    pub(crate) fn pixel_filter(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<(), ParseError> {
        self.filter = Some(self.filter_from(ty, params, loc)?);
        Ok(())
    }

    /// A filter from `ty` with pbrt-v4's default radii.
    pub(crate) fn filter_from(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<FilterDesc, ParseError> {
        let (kind, default_radius) =
            match ty {
                "box" => (FilterKind::Box, 0.5),
                "triangle" => (FilterKind::Triangle, 2.0),
                "gaussian" => (
                    FilterKind::Gaussian {
                        sigma: params.float("sigma", 0.5)?,
                    },
                    1.5,
                ),
                "mitchell" => (
                    FilterKind::Mitchell {
                        b: params.float("B", 1.0 / 3.0)?,
                        c: params.float("C", 1.0 / 3.0)?,
                    },
                    2.0,
                ),
                "lanczos" | "sinc" => {
                    self.warn(loc, format!(
                    "PixelFilter \"{ty}\" substituted by \"mitchell\" (B = C = 1/3, radius 2)"
                ));
                    params.mark_all_used();
                    let kind = FilterKind::Mitchell {
                        b: 1.0 / 3.0,
                        c: 1.0 / 3.0,
                    };
                    return Ok(FilterDesc {
                        kind,
                        radius: [2.0, 2.0],
                    });
                }
                other => return Err(loc.error(format!("unknown pixel filter \"{other}\""))),
            };
        // A radius sizes the filter's sampling table: bounded here, naming the parameter.
        let mut radius = [default_radius; 2];
        for (r, name) in radius.iter_mut().zip(["xradius", "yradius"]) {
            *r = params.float(name, default_radius)?;
            if crate::filter::check_radius(name, *r).is_err() {
                let p = params.find(name).expect("a default radius is in bounds");
                return Err(p.error(format!(
                    "must be positive and at most {} pixels, found {r}",
                    crate::filter::MAX_FILTER_RADIUS
                )));
            }
        }
        let desc = FilterDesc { kind, radius };
        crate::filter::check(&desc).map_err(|e| loc.error(format!("PixelFilter \"{ty}\": {e}")))?;
        Ok(desc)
    }

    /// `Integrator`.
    pub(crate) fn integrator_directive(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<(), ParseError> {
        self.integrator = Some(self.integrator_from(ty, params, loc)?);
        Ok(())
    }

    /// An integrator from `ty`: "path", "volpath" (pbrt's default: path tracing through
    /// media), "sppm", "photonmap" and "causticpath" (rayfarm names) photon mapping; the others
    /// map to path tracing with a warning and `requested` set.
    pub(crate) fn integrator_from(
        &mut self,
        ty: &str,
        params: &ParamList,
        loc: &FileLoc,
    ) -> Result<IntegratorDesc, ParseError> {
        let requested = match ty {
            "path" | "volpath" | "sppm" | "photonmap" | "causticpath" => None,
            "bdpt" | "mlt" | "ambientocclusion" | "aov" | "lightpath" | "randomwalk"
            | "simplepath" | "simplevolpath" | "function" => {
                // bdpt and mlt are chosen for light that path tracing finds late (a lamp
                // behind glass): say which of ours render that light better.
                let hint = if matches!(ty, "bdpt" | "mlt") {
                    "; for light reaching the scene through glass or mirrors, \
                     `--integrator causticpath` or `sppm` converge much faster"
                } else {
                    ""
                };
                self.warn(
                    loc,
                    format!(
                        "Integrator \"{ty}\" substituted by \"path\" (only maxdepth is kept){hint}"
                    ),
                );
                Some(ty.to_string())
            }
            other => return Err(loc.error(format!("unknown integrator \"{other}\""))),
        };
        let max_depth = params.int("maxdepth", 5)?;
        let max_depth = u32::try_from(max_depth).map_err(|_| {
            params
                .find("maxdepth")
                .expect("negative means given")
                .error("maxdepth must not be negative")
        })?;
        if max_depth > crate::bounds::MAX_DEPTH {
            return Err(params.find("maxdepth").expect("given").error(format!(
                "must be at most {}, found {max_depth}",
                crate::bounds::MAX_DEPTH
            )));
        }
        let rr_depth = positive(params, "rrdepth", IntegratorDesc::DEFAULT_RR_DEPTH)?;
        let max_component_value = max_component_value(params)?;
        if requested.is_some() {
            params.mark_all_used();
        }
        let kind = match ty {
            "sppm" => IntegratorKind::Sppm(photon_desc(params)?),
            "photonmap" => IntegratorKind::PhotonMap(photon_desc(params)?),
            "causticpath" => {
                let given = params.find("radius").is_some();
                let d = photon_desc(params)?;
                IntegratorKind::CausticPath(CausticDesc {
                    radius: given.then_some(d.radius),
                    photons_per_pass: d.photons_per_pass,
                })
            }
            "volpath" => IntegratorKind::VolPath,
            _ => IntegratorKind::Path,
        };
        // pbrt-v4 renders every file spectrally; rayfarm's photon passes carry RGB.
        let colour = if matches!(kind, IntegratorKind::Path | IntegratorKind::VolPath) {
            ColourMode::Spectral
        } else {
            ColourMode::Rgb
        };
        let light_sampler = light_sampler(params, loc, self)?;
        Ok(IntegratorDesc {
            kind,
            max_depth,
            rr_depth,
            max_component_value,
            requested,
            colour,
            light_sampler,
        })
    }
}

/// `Integrator`'s `lightsampler`, by pbrt-v4's names (default `"bvh"`, as pbrt-v4's);
/// `"exhaustive"` (pbrt-v4's reference sampler, importance over every light) is read as
/// `"bvh"`, whose choices it approximates, with a warning.
fn light_sampler(
    params: &ParamList,
    loc: &FileLoc,
    parser: &mut Builder,
) -> Result<LightSamplerKind, ParseError> {
    let Some(name) = params.string("lightsampler")? else {
        return Ok(LightSamplerKind::Bvh);
    };
    if name == "exhaustive" {
        parser.warn(loc, "lightsampler \"exhaustive\" is rendered with \"bvh\"");
        return Ok(LightSamplerKind::Bvh);
    }
    LightSamplerKind::from_name(name).ok_or_else(|| {
        params.find("lightsampler").expect("given").error(format!(
            "unknown lightsampler \"{name}\" (pbrt-v4's are \"bvh\", \"power\", \"uniform\", \"exhaustive\")"
        ))
    })
}

/// `Film`'s `cropwindow` (x0 x1 y0 y1 as fractions) or `pixelbounds` (x0 x1 y0 y1 in
/// pixels) of a `width × height` frame, as pbrt-v4 reads them: each pair in either order,
/// clamped to the frame; a part without pixels is refused.
fn film_crop(params: &ParamList, width: u32, height: u32) -> Result<Option<CropDesc>, ParseError> {
    let (name, window) = if let Some(v) = params.floats("cropwindow")? {
        ("cropwindow", v.to_vec())
    } else if let Some(p) = params.find("pixelbounds") {
        p.check_type(&["integer"])?;
        let size = [width, width, height, height];
        let v = p.nums()?;
        (
            "pixelbounds",
            v.iter().zip(size).map(|(&p, s)| p / s as f64).collect(),
        )
    } else {
        return Ok(None);
    };
    let p = params.find(name).expect("given");
    let [a, b, c, d] = <[f64; 4]>::try_from(window.as_slice())
        .map_err(|_| p.error(format!("expected 4 values, found {}", window.len())))?;
    if ![a, b, c, d].iter().all(|v| v.is_finite()) {
        return Err(p.error("values must be finite"));
    }
    let unit = |v: f64| v.clamp(0.0, 1.0) as f32;
    let crop = CropDesc {
        full_width: width,
        full_height: height,
        window: [
            unit(a.min(b)),
            unit(a.max(b)),
            unit(c.min(d)),
            unit(c.max(d)),
        ],
    };
    let (w, h) = crop.size();
    if w == 0 || h == 0 {
        return Err(p.error(format!(
            "the {name} of the {width}×{height} frame has no pixels"
        )));
    }
    Ok(Some(crop))
}

/// `"float maxcomponentvalue"`, if given: positive (infinity means no clamp, as in pbrt-v4).
fn max_component_value(params: &ParamList) -> Result<Option<f32>, ParseError> {
    let Some(p) = params.find("maxcomponentvalue") else {
        return Ok(None);
    };
    let v = params.float("maxcomponentvalue", f32::INFINITY)?;
    if v.is_nan() || v <= 0.0 {
        return Err(p.error(format!("maxcomponentvalue must be positive, found {v}")));
    }
    Ok(v.is_finite().then_some(v))
}

/// `"float radius"` and `"integer photonsperiteration"` (pbrt-v4's names and defaults).
fn photon_desc(params: &ParamList) -> Result<PhotonDesc, ParseError> {
    let radius = params.float("radius", 1.0)?;
    if !(radius.is_finite() && radius > 0.0) {
        let p = params
            .find("radius")
            .expect("an invalid value means it was given");
        return Err(p.error(format!("radius must be positive, found {radius}")));
    }
    let photons = params.int("photonsperiteration", -1)?;
    let photons_per_pass = match photons {
        -1 => None,
        n => match u32::try_from(n) {
            Ok(n) if n > 0 && n <= crate::bounds::MAX_PHOTONS_PER_PASS => Some(n),
            _ => {
                let p = params
                    .find("photonsperiteration")
                    .expect("an invalid value means it was given");
                return Err(p.error(format!(
                    "photonsperiteration must be -1 (one per pixel) or in 1..={}, found {n}",
                    crate::bounds::MAX_PHOTONS_PER_PASS
                )));
            }
        },
    };
    Ok(PhotonDesc {
        radius,
        photons_per_pass,
    })
}

/// A positive `integer` parameter as u32.
fn positive(params: &ParamList, name: &str, default: u32) -> Result<u32, ParseError> {
    let v = params.int(name, default as i64)?;
    match u32::try_from(v) {
        Ok(v) if v > 0 => Ok(v),
        _ => Err(params
            .find(name)
            .expect("an invalid value means it was given")
            .error(format!("expected a positive integer, found {v}"))),
    }
}

/// Most elements a lens file may list (real lenses have a few dozen).
const MAX_LENS_ELEMENTS: usize = 256;

/// A lens file's numbers (`#` comments, whitespace) as rows of four: curvature radius,
/// thickness, index of refraction, aperture diameter (mm).
fn lens_elements(text: &str) -> Result<Vec<[f32; 4]>, String> {
    let mut values = Vec::new();
    for (i, line) in text.lines().enumerate() {
        for word in line.split('#').next().unwrap_or("").split_whitespace() {
            let v: f32 = word
                .parse()
                .map_err(|_| format!("line {}: \"{word}\" is not a number", i + 1))?;
            if !v.is_finite() {
                return Err(format!("line {}: {v} is not finite", i + 1));
            }
            values.push(v);
        }
        if values.len() > 4 * MAX_LENS_ELEMENTS {
            return Err(format!("more than {MAX_LENS_ELEMENTS} elements"));
        }
    }
    if values.is_empty() || values.len() % 4 != 0 {
        return Err(format!(
            "{} values: expected rows of four (radius, thickness, eta, aperture diameter)",
            values.len()
        ));
    }
    let rows: Vec<[f32; 4]> = values.chunks(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
    if !rows.iter().any(|r| r[0] == 0.0) {
        return Err("no aperture stop (a row of curvature radius 0)".into());
    }
    if rows.iter().any(|r| r[1] < 0.0 || r[3] <= 0.0) {
        return Err("an element with negative thickness or no aperture".into());
    }
    Ok(rows)
}
