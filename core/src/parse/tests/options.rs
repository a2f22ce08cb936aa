//! Rendering options, materials, textures and lights.

use super::*;

// --- Options -------------------------------------------------------------------------

#[test]
fn defaults_when_the_scene_says_nothing() {
    let d = parse("WorldBegin").description;
    assert_eq!((d.film.width, d.film.height), (1280, 720));
    assert_eq!(d.sampler.kind, SamplerKind::Sobol);
    assert_eq!(d.sampler.samples_per_pixel, 16);
    assert_eq!(d.sampler.seed, 0);
    assert_eq!(d.filter.kind, FilterKind::Gaussian { sigma: 0.5 });
    assert_eq!(d.filter.radius, [1.5, 1.5]);
    assert_eq!(d.integrator.max_depth, 5);
    assert_eq!(
        d.integrator.rr_depth,
        crate::description::IntegratorDesc::DEFAULT_RR_DEPTH
    );
    assert_eq!(d.integrator.requested, None);
    assert_eq!(d.camera.fov_deg, 90.0);
    assert_eq!(d.camera.focal_distance, 1e6);
}

#[test]
fn option_substitutions_warn() {
    let p = parse(
        "Sampler \"halton\" \"integer pixelsamples\" 8 \"integer seed\" 3\n\
         PixelFilter \"lanczos\"\nFilm \"gbuffer\" \"float cropwindow\" [0 1 0 1]\n\
         Integrator \"volpath\" \"integer maxdepth\" 3\nWorldBegin",
    );
    let d = &p.description;
    assert_eq!(d.sampler.kind, SamplerKind::Sobol);
    assert_eq!((d.sampler.samples_per_pixel, d.sampler.seed), (8, 3));
    assert!(matches!(d.filter.kind, FilterKind::Mitchell { .. }));
    assert_eq!(d.integrator.max_depth, 3);
    assert_eq!(d.integrator.requested, None);
    for w in [
        "\"halton\" substituted",
        "\"lanczos\" substituted",
        "\"gbuffer\" rendered as \"rgb\"",
        "cropwindow",
    ] {
        assert!(has_warning(&p, w), "missing {w}: {:?}", p.warnings);
    }
    assert!(!has_warning(&p, "volpath"));
}

#[test]
fn rrdepth_extension_is_read_without_warning_and_must_be_positive() {
    let p = parse("Integrator \"path\" \"integer maxdepth\" 7 \"integer rrdepth\" 3\nWorldBegin");
    assert_eq!(p.description.integrator.rr_depth, 3);
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    let e = parse_err("Integrator \"path\" \"integer rrdepth\" 0\nWorldBegin");
    assert!(e.to_string().contains("positive"), "{e}");
}

#[test]
fn causticpath_reads_the_photon_parameters_and_an_absent_radius_is_automatic() {
    use crate::description::{CausticDesc, IntegratorKind};
    let p = parse("Integrator \"causticpath\" \"integer maxdepth\" 7\nWorldBegin");
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    let d = &p.description.integrator;
    assert_eq!(
        (d.kind, d.max_depth, d.requested.as_deref()),
        (
            IntegratorKind::CausticPath(CausticDesc {
                radius: None,
                photons_per_pass: None
            }),
            7,
            None
        )
    );
    let p = parse(
        "Integrator \"causticpath\" \"float radius\" 2.5 \"integer photonsperiteration\" 1000\n\
         WorldBegin",
    );
    assert_eq!(
        p.description.integrator.kind,
        IntegratorKind::CausticPath(CausticDesc {
            radius: Some(2.5),
            photons_per_pass: Some(1000)
        })
    );
    let e = parse_err("Integrator \"causticpath\" \"float radius\" -1\nWorldBegin");
    assert!(e.message.contains("radius must be positive"), "{e}");
}

#[test]
fn media_options_and_attributes_warn() {
    let p = parse(
        "Option \"bool disablepixeljitter\" true\nColorSpace \"aces2065-1\"\nWorldBegin\n\
         MakeNamedMedium \"fog\" \"string type\" \"homogeneous\"\nMediumInterface \"fog\" \"\"\n\
         Attribute \"shape\" \"float radius\" 2",
    );
    for w in [
        "Option",
        "ColorSpace",
        "media are not supported",
        "MediumInterface",
        "Attribute",
    ] {
        assert!(has_warning(&p, w), "missing {w}: {:?}", p.warnings);
    }
}

// --- Materials and textures ----------------------------------------------------------

#[test]
fn named_spectra_for_dielectrics_and_conductors() {
    let p = parse(
        "WorldBegin\n\
         Material \"dielectric\" \"spectrum eta\" \"glass-BK7\"\n\
         Material \"conductor\" \"spectrum eta\" \"metal-Au-eta\" \"spectrum k\" \"metal-Au-k\"\n\
         Material \"conductor\"\n\
         Material \"conductor\" \"rgb reflectance\" [0.9 0.8 0.2] \"float roughness\" 0.3\n\
         Material \"thindielectric\"\nMaterial \"interface\"",
    );
    let m = &p.description.materials;
    // The glass disperses: its Sellmeier spectrum travels beside its d-line index.
    let MaterialDesc::Dielectric {
        eta,
        dispersion: Some(glass),
        ..
    } = m[0]
    else {
        panic!("{:?}", m[0])
    };
    assert!((eta - 1.5168).abs() < 1e-4);
    let spectra = &p.description.spectra;
    assert!((spectra[glass as usize].eval(587.6) - 1.5168).abs() < 1e-3);
    let MaterialDesc::Conductor {
        spec: ConductorSpec::Measured {
            eta, spectra: gold, ..
        },
        ..
    } = m[1]
    else {
        panic!()
    };
    assert!((eta.z - 1.442).abs() < 1e-2, "gold eta {eta}");
    // Gold (luxpop) at 450 nm: n ≈ 1.51.
    assert!((spectra[gold[0] as usize].eval(450.0) - 1.508).abs() < 2e-2);
    // pbrt-v4's default conductor is copper, measured.
    let MaterialDesc::Conductor {
        spec: ConductorSpec::Measured {
            eta, spectra: cu, ..
        },
        roughness,
    } = m[2]
    else {
        panic!()
    };
    assert!((eta.x - 0.2004).abs() < 1e-3);
    assert!(
        spectra[cu[1] as usize].eval(700.0) > 3.5,
        "copper k at 700 nm"
    );
    assert_eq!((roughness.u, roughness.remap), (0.0.into(), true));
    let MaterialDesc::Conductor {
        spec: ConductorSpec::Reflectance(_),
        roughness,
    } = m[3]
    else {
        panic!()
    };
    assert_eq!((roughness.u, roughness.v), (0.3.into(), 0.3.into()));
    assert_eq!(m[4], MaterialDesc::ThinDielectric { eta: 1.5 });
    assert_eq!(m[5], MaterialDesc::Interface);
}

#[test]
fn substituted_materials_warn_and_keep_their_reflectance() {
    let p = parse(
        "WorldBegin\n\
         Material \"hair\" \"rgb reflectance\" [0.2 0.3 0.4] \"float beta_m\" 0.1\n\
         Shape \"sphere\"",
    );
    assert_eq!(
        p.description.materials[0],
        MaterialDesc::Diffuse {
            reflectance: RgbTexture::Constant(Vec3::new(0.2, 0.3, 0.4))
        }
    );
    assert!(
        has_warning(&p, "\"hair\" substituted by diffuse"),
        "{:?}",
        p.warnings
    );
    assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
}

#[test]
fn subsurface_is_refused_naming_where() {
    let e = parse_err("WorldBegin\n  Material \"subsurface\" \"float eta\" 1.33\nShape \"sphere\"")
        .to_string();
    assert!(e.contains("inline.pbrt:2:3"), "{e}");
    assert!(e.contains("\"subsurface\" is not supported"), "{e}");
}

#[test]
fn coated_materials_read_pbrt_v4_parameters_and_defaults() {
    use crate::description::LayerDesc;
    let p = parse(
        "WorldBegin\n\
         Material \"coateddiffuse\"\n\
         Shape \"sphere\"\n\
         Material \"coatedconductor\" \"float interface.eta\" 1.3 \"float interface.uroughness\" 0.1\n\
           \"rgb conductor.eta\" [0.2 0.3 0.4] \"rgb conductor.k\" [3 3 3] \"float conductor.roughness\" 0.2\n\
           \"float thickness\" 0.5 \"rgb albedo\" [0.5 0.5 0.5] \"float g\" 0.3 \"integer maxdepth\" 5\n\
           \"integer nsamples\" 2 \"bool remaproughness\" false\n\
         Shape \"sphere\"",
    );
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    let MaterialDesc::CoatedDiffuse {
        reflectance,
        roughness,
        eta,
        layer,
    } = &p.description.materials[0]
    else {
        panic!("{:?}", p.description.materials[0])
    };
    assert_eq!(*reflectance, RgbTexture::Constant(Vec3::splat(0.5)));
    assert_eq!(
        (roughness.u, roughness.v, roughness.remap, *eta),
        (0.0.into(), 0.0.into(), true, 1.5)
    );
    let defaults = LayerDesc {
        thickness: 0.01.into(),
        albedo: RgbTexture::Constant(Vec3::ZERO),
        g: 0.0.into(),
        max_depth: 10,
        n_samples: 1,
    };
    assert_eq!(*layer, defaults);
    let MaterialDesc::CoatedConductor {
        interface_roughness,
        interface_eta,
        conductor: ConductorSpec::EtaK { eta, k },
        conductor_roughness,
        layer,
    } = &p.description.materials[1]
    else {
        panic!("{:?}", p.description.materials[1])
    };
    assert_eq!(
        (interface_roughness.u, interface_roughness.v),
        (0.1.into(), 0.0.into())
    );
    assert_eq!(*interface_eta, 1.3);
    assert_eq!((*eta, *k), (Vec3::new(0.2, 0.3, 0.4), Vec3::splat(3.0)));
    assert_eq!(
        (conductor_roughness.u, conductor_roughness.remap),
        (0.2.into(), false)
    );
    assert_eq!(
        *layer,
        LayerDesc {
            thickness: 0.5.into(),
            albedo: RgbTexture::Constant(Vec3::splat(0.5)),
            g: 0.3.into(),
            max_depth: 5,
            n_samples: 2,
        }
    );
}

#[test]
fn a_layered_walk_past_its_bound_is_refused_where_it_is_asked_for() {
    let err = parse_err(
        "WorldBegin\nMaterial \"coateddiffuse\" \"integer maxdepth\" 100\n  \"integer nsamples\" 1000",
    );
    assert!(
        err.message.contains("maxdepth 100 × nsamples 1000") && err.to_string().contains(":3:"),
        "{err}"
    );
}

#[test]
fn conductor_with_reflectance_and_eta_is_an_error() {
    let err = parse_err(
        "WorldBegin Material \"conductor\" \"rgb reflectance\" [1 1 1] \"rgb eta\" [1 1 1]",
    );
    assert!(err.message.contains("either"), "{err}");
}

#[test]
fn checkerboard_textures_take_values_or_textures() {
    let p = parse(
        "WorldBegin\n\
         Texture \"red\" \"spectrum\" \"constant\" \"rgb value\" [1 0 0]\n\
         Texture \"check\" \"spectrum\" \"checkerboard\" \"texture tex1\" \"red\" \"rgb tex2\" [0 0 1]\n\
           \"float uscale\" 4 \"float vscale\" 8\n\
         Material \"diffuse\" \"texture reflectance\" \"check\"\nShape \"sphere\"",
    );
    let d = &p.description;
    assert_eq!(d.textures[0], TextureDesc::Constant(Vec3::X));
    assert_eq!(
        d.textures[1],
        TextureDesc::Checkerboard {
            tex1: RgbTexture::Texture(0),
            tex2: RgbTexture::Constant(Vec3::Z),
            uscale: 4.0,
            vscale: 8.0,
            udelta: 0.0,
            vdelta: 0.0,
            projection: Default::default(),
        }
    );
    assert_eq!(
        d.materials[0],
        MaterialDesc::Diffuse {
            reflectance: RgbTexture::Texture(1)
        }
    );
    let err = parse_err("WorldBegin Texture \"t\" \"spectrum\" \"fbm\"");
    assert!(err.message.contains("no spectrum texture \"fbm\""), "{err}");
    let err = parse_err("WorldBegin Texture \"t\" \"float\" \"ptex\"");
    assert!(err.message.contains("\"ptex\" is not supported"), "{err}");
    assert_eq!((err.line, err.column), (1, 12), "{err}");
}

#[test]
fn blackbody_and_sampled_spectra_convert() {
    let p = parse(
        "WorldBegin\n\
         AreaLightSource \"diffuse\" \"blackbody L\" 6500 \"float scale\" 2\nShape \"sphere\"\n\
         Material \"diffuse\" \"spectrum reflectance\" [400 0.5 700 0.5]\nShape \"sphere\"",
    );
    let l = p.description.shapes[0]
        .area_light
        .as_ref()
        .unwrap()
        .radiance;
    assert!((l - Vec3::splat(2.0)).abs().max_element() < 0.2, "{l}");
    let MaterialDesc::Diffuse {
        reflectance: RgbTexture::Constant(c),
    } = p.description.materials[0]
    else {
        panic!()
    };
    assert!((c - Vec3::splat(0.5)).abs().max_element() < 1e-3, "{c}");
    assert!(has_warning(&p, "approximate RGB"), "{:?}", p.warnings);
}

// --- Lights --------------------------------------------------------------------------

#[test]
fn lights_follow_the_ctm_and_pbrt_defaults() {
    let p = parse(
        "WorldBegin\nTranslate 0 10 0\n\
         LightSource \"point\" \"rgb I\" [1 2 3] \"float scale\" 2 \"point3 from\" [1 0 0]\n\
         LightSource \"spot\" \"point3 to\" [0 -1 0]\n\
         LightSource \"distant\" \"rgb L\" [3 3 3]\n\
         LightSource \"infinite\" \"rgb L\" [0.5 0.5 0.5]\n\
         AreaLightSource \"diffuse\" \"float power\" 10\nShape \"sphere\"",
    );
    let l = &p.description.lights;
    assert_eq!(
        l[0],
        LightDesc::Point {
            spectrum: None,
            position: Vec3::new(1.0, 10.0, 0.0),
            intensity: Vec3::new(2.0, 4.0, 6.0)
        }
    );
    assert_eq!(
        l[1],
        LightDesc::Spot {
            spectrum: None,
            position: Vec3::new(0.0, 10.0, 0.0),
            direction: Vec3::NEG_Y,
            intensity: Vec3::ONE,
            cone_angle_deg: 30.0,
            cone_delta_deg: 5.0,
        }
    );
    assert_eq!(
        l[2],
        LightDesc::Distant {
            spectrum: None,
            to_light: Vec3::NEG_Z,
            radiance: Vec3::splat(3.0)
        }
    );
    assert_eq!(
        l[3],
        LightDesc::Infinite {
            spectrum: None,
            radiance: Vec3::splat(0.5)
        }
    );
    assert!(has_warning(&p, "\"power\" ignored"), "{:?}", p.warnings);
}

#[test]
fn environment_maps_are_refused() {
    let err = parse_err("WorldBegin LightSource \"infinite\" \"string filename\" \"sky.exr\"");
    assert!(
        err.message.contains("environment maps are not supported"),
        "{err}"
    );
}

#[test]
fn maxcomponentvalue_is_read_from_the_integrator_or_pbrts_film_and_absent_means_unclamped() {
    let none = parse("Integrator \"path\"\nWorldBegin");
    assert_eq!(none.description.integrator.max_component_value, None);
    let integ = parse("Integrator \"path\" \"float maxcomponentvalue\" [ 10 ]\nWorldBegin");
    assert_eq!(integ.description.integrator.max_component_value, Some(10.0));
    let film = parse("Film \"rgb\" \"float maxcomponentvalue\" 4\nWorldBegin");
    assert_eq!(film.description.integrator.max_component_value, Some(4.0));
    assert!(film.warnings.is_empty(), "{:?}", film.warnings);
    let both = parse(
        "Film \"rgb\" \"float maxcomponentvalue\" 4\nIntegrator \"path\" \"float maxcomponentvalue\" 9\nWorldBegin",
    );
    assert_eq!(both.description.integrator.max_component_value, Some(9.0));
}

#[test]
fn maxcomponentvalue_must_be_positive() {
    let e = parse_err("Integrator \"path\" \"float maxcomponentvalue\" 0\nWorldBegin");
    assert!(e.message.contains("maxcomponentvalue"), "{e}");
}
