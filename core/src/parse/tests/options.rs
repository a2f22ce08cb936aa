//! Rendering options, materials, textures and lights.

use super::*;

// --- Options -------------------------------------------------------------------------

#[test]
fn a_realistic_camera_reads_its_lens_file_and_refuses_bad_ones() {
    use crate::description::{ApertureShape, CameraProjection};
    let dir = tempfile::tempdir().unwrap();
    let scene = |lens: &str, extra: &str| {
        std::fs::write(dir.path().join("lens.dat"), lens).unwrap();
        let path = dir.path().join("scene.pbrt");
        std::fs::write(
            &path,
            format!("Camera \"realistic\" \"string lensfile\" \"lens.dat\" {extra}\nFilm \"rgb\" \"float diagonal\" 43\nWorldBegin\n"),
        )
        .unwrap();
        crate::parse::parse_pbrt_file(&path)
    };
    let p = scene(
        "# r t eta d\n0 2 0 20\n51.7 4 1.5 24\n-51.7 48 1 24\n",
        "\"string aperture\" \"star\"",
    )
    .unwrap();
    match &p.description.camera.projection {
        CameraProjection::Realistic(r) => {
            assert_eq!(r.elements.len(), 3);
            assert_eq!(r.elements[1], [51.7, 4.0, 1.5, 24.0]);
            assert_eq!(r.film_diagonal_mm, 43.0);
            assert_eq!(r.aperture, ApertureShape::Star);
            assert_eq!((r.aperture_diameter_mm, r.focus_distance), (1.0, 10.0));
        }
        other => panic!("{other:?}"),
    }
    for (lens, extra, says) in [
        ("0 2 0 20\n51.7 4 1.5\n", "", "7 values"),
        ("51.7 4 1.5 24\n-51.7 48 1 24\n", "", "no aperture stop"),
        (
            "0 2 0 20\n51.7 x 1.5 24\n",
            "",
            "line 2: \"x\" is not a number",
        ),
        (
            "0 2 0 20\n",
            "\"string aperture\" \"bokeh.png\"",
            "aperture images are not",
        ),
        (
            "0 2 0 20\n",
            "\"float focusdistance\" -1",
            "focusdistance -1",
        ),
    ] {
        let e = scene(lens, extra).unwrap_err();
        assert!(e.message.contains(says), "{says}: {e}");
    }
}

#[test]
fn cameras_pbrt_v4_has_are_read_or_refused_by_name() {
    use crate::description::{CameraProjection, SphericalMapping};
    let cam = |src: &str| parse(&format!("{src}\nWorldBegin")).description.camera;
    assert_eq!(
        cam("Camera \"perspective\"").projection,
        CameraProjection::Perspective
    );
    let o = cam("Camera \"orthographic\" \"float frameaspectratio\" 2");
    assert_eq!(o.projection, CameraProjection::Orthographic);
    assert_eq!(o.screen_window, Some([-2.0, 2.0, -1.0, 1.0]));
    assert_eq!(
        cam("Camera \"spherical\"").projection,
        CameraProjection::Spherical(SphericalMapping::EqualArea)
    );
    assert_eq!(
        cam("Camera \"spherical\" \"string mapping\" \"equirectangular\"").projection,
        CameraProjection::Spherical(SphericalMapping::Equirectangular)
    );
    let e = parse_err("Camera \"spherical\" \"string mapping\" \"mercator\"\nWorldBegin");
    assert!(e.message.contains("\"mercator\""), "{e}");
    assert_eq!((e.line, e.column), (1, 20), "{e}");
    let e = parse_err("Camera \"realistic\"\nWorldBegin");
    assert!(e.message.contains("needs a \"string lensfile\""), "{e}");
    let e = parse_err("Camera \"realistic\" \"string lensfile\" \"wide.dat\"\nWorldBegin");
    assert!(e.message.contains("cannot read lens file"), "{e}");
    assert_eq!((e.line, e.column), (1, 20), "{e}");
    let e = parse_err("Camera \"fisheye\"\nWorldBegin");
    assert!(e.message.contains("unknown camera \"fisheye\""), "{e}");
}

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
        "Sampler \"sobol\" \"integer pixelsamples\" 8 \"integer seed\" 3\n\
         PixelFilter \"lanczos\"\nFilm \"gbuffer\" \"float cropwindow\" [0 1 0 1]\n\
         Integrator \"volpath\" \"integer maxdepth\" 3\nWorldBegin",
    );
    let d = &p.description;
    assert_eq!(d.sampler.kind, SamplerKind::Sobol);
    assert_eq!((d.sampler.samples_per_pixel, d.sampler.seed), (8, 3));
    assert!(matches!(d.filter.kind, FilterKind::Mitchell { .. }));
    assert_eq!(d.integrator.max_depth, 3);
    assert_eq!(d.integrator.requested, None);
    assert_eq!(d.film.crop.map(|c| c.window), Some([0.0, 1.0, 0.0, 1.0]));
    for w in ["\"lanczos\" substituted", "\"gbuffer\" rendered as \"rgb\""] {
        assert!(has_warning(&p, w), "missing {w}: {:?}", p.warnings);
    }
    assert!(!has_warning(&p, "volpath"));
}

#[test]
fn every_pbrt_sampler_is_read_with_its_parameters() {
    use crate::description::Randomization as R;
    let kind = |src: &str| {
        let p = parse(&format!("Sampler {src}\nWorldBegin"));
        (
            p.description.sampler.kind,
            p.description.sampler.samples_per_pixel,
        )
    };
    assert_eq!(
        kind("\"halton\""),
        (
            SamplerKind::Halton {
                randomization: R::PermuteDigits
            },
            16
        )
    );
    assert_eq!(
        kind("\"halton\" \"string randomization\" \"owen\" \"integer pixelsamples\" 9"),
        (
            SamplerKind::Halton {
                randomization: R::Owen
            },
            9
        )
    );
    assert_eq!(
        kind("\"zsobol\""),
        (
            SamplerKind::ZSobol {
                randomization: R::FastOwen
            },
            16
        )
    );
    assert_eq!(
        kind("\"zsobol\" \"string randomization\" \"none\""),
        (
            SamplerKind::ZSobol {
                randomization: R::None
            },
            16
        )
    );
    // paddedsobol's default is the default sampler itself; "sobol" is read as it.
    assert_eq!(kind("\"paddedsobol\""), (SamplerKind::Sobol, 16));
    assert_eq!(
        kind("\"paddedsobol\" \"string randomization\" \"permutedigits\""),
        (
            SamplerKind::PaddedSobol {
                randomization: R::PermuteDigits
            },
            16
        )
    );
    assert_eq!(
        kind("\"sobol\" \"integer pixelsamples\" 4"),
        (SamplerKind::Sobol, 4)
    );
    assert_eq!(
        kind("\"pmj02bn\" \"integer pixelsamples\" 64"),
        (SamplerKind::Pmj02, 64)
    );
    assert_eq!(
        kind("\"stratified\" \"integer xsamples\" 3 \"integer ysamples\" 5 \"bool jitter\" false"),
        (
            SamplerKind::Stratified {
                jitter: false,
                x: 3,
                y: 5
            },
            15
        )
    );
    assert_eq!(
        kind("\"stratified\""),
        (
            SamplerKind::Stratified {
                jitter: true,
                x: 4,
                y: 4
            },
            16
        )
    );
    assert_eq!(kind("\"independent\""), (SamplerKind::Independent, 16));
    let p = parse("Sampler \"halton\"\nWorldBegin");
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    let p = parse("Sampler \"pmj02bn\"\nWorldBegin");
    assert!(has_warning(&p, "blue-noise"), "{:?}", p.warnings);
}

#[test]
fn a_sampler_refuses_a_randomization_it_has_not() {
    let e = parse_err("Sampler \"halton\"\n  \"string randomization\" \"fastowen\"\nWorldBegin");
    assert!(e.to_string().contains("fastowen"), "{e}");
    assert!(e.to_string().contains(":2:"), "{e}");
    let e = parse_err("Sampler \"zsobol\" \"string randomization\" \"scrambled\"\nWorldBegin");
    assert!(e.to_string().contains("unknown randomization"), "{e}");
    let e = parse_err("Sampler \"stratified\" \"integer xsamples\" 0\nWorldBegin");
    assert!(e.to_string().contains("positive"), "{e}");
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
fn options_and_attributes_warn() {
    let p = parse(
        "Option \"bool disablepixeljitter\" true\nColorSpace \"aces2065-1\"\nWorldBegin\n\
         Attribute \"shape\" \"float radius\" 2",
    );
    for w in ["Option", "ColorSpace", "Attribute"] {
        assert!(has_warning(&p, w), "missing {w}: {:?}", p.warnings);
    }
}

#[test]
fn media_are_described_with_pbrt_defaults_and_interfaces_attach_to_shapes_and_camera() {
    use crate::description::{IntegratorKind, MediumInterfaceDesc};
    let p = parse(
        "MakeNamedMedium \"fog\" \"string type\" \"homogeneous\" \"float scale\" 2 \"float g\" 0.3\n\
         MakeNamedMedium \"ink\" \"string type\" \"homogeneous\" \"rgb sigma_a\" [1 2 3] \"rgb sigma_s\" [0 0 0] \
         \"rgb Le\" [1 1 1] \"float Lescale\" 0.5\n\
         MediumInterface \"fog\"\nCamera \"perspective\"\nWorldBegin\n\
         Shape \"sphere\"\n\
         AttributeBegin MediumInterface \"ink\" \"fog\" Material \"interface\" Shape \"sphere\" AttributeEnd\n\
         MakeNamedMedium \"puff\" \"string type\" \"cloud\" \"float scale\" 3\n\
         MediumInterface \"puff\" \"\" Shape \"sphere\"",
    );
    let d = &p.description;
    assert_eq!(
        d.integrator.kind,
        IntegratorKind::VolPath,
        "pbrt-v4's default"
    );
    assert_eq!(d.media.len(), 3);
    assert_eq!(
        d.media[0].sigma_a.rgb,
        Vec3::splat(2.0),
        "default 1, scaled"
    );
    assert_eq!(d.media[0].sigma_s.rgb, Vec3::splat(2.0));
    assert_eq!((d.media[0].g, d.media[0].le), (0.3, Vec3::ZERO));
    assert_eq!(d.media[1].sigma_a.rgb, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(d.media[1].le, Vec3::splat(0.5));
    assert_eq!(d.camera_medium, Some(0), "one name is both sides");
    // fog on both sides is no interface; ink inside fog; the cloud inside vacuum.
    let faces: Vec<_> = d.shapes.iter().map(|s| s.medium_interface).collect();
    assert_eq!(
        faces,
        [
            None,
            Some(MediumInterfaceDesc {
                inside: Some(1),
                outside: Some(0)
            }),
            Some(MediumInterfaceDesc {
                inside: Some(2),
                outside: None
            }),
        ]
    );
    // pbrt-v4's cloud: its defaults, and no `scale` (unused, as pbrt-v4 reports it).
    let crate::description::MediumKind::Cloud(c) = &d.media[2].kind else {
        panic!("{:?}", d.media[2].kind);
    };
    assert_eq!((c.density, c.wispiness, c.frequency), (1.0, 1.0, 5.0));
    assert_eq!((c.p0, c.p1), (Vec3::ZERO, Vec3::ONE));
    assert_eq!(d.media[2].sigma_a.rgb, Vec3::ONE);
    assert!(
        has_warning(&p, "unused parameter \"float scale\""),
        "{:?}",
        p.warnings
    );
    let p = parse(
        "WorldBegin Translate 1 2 3 MakeNamedMedium \"g\" \"string type\" \"uniformgrid\" \
         \"integer nx\" 2 \"integer ny\" 1 \"integer nz\" 1 \"float density\" [0.5 2] \
         \"point3 p1\" [2 1 1]",
    );
    let m = &p.description.media[0];
    assert_eq!(
        m.world_from_medium.w_axis.truncate(),
        Vec3::new(1.0, 2.0, 3.0)
    );
    let crate::description::MediumKind::UniformGrid(g) = &m.kind else {
        panic!("{:?}", m.kind);
    };
    assert_eq!(
        (g.n, &g.density[..], g.p0, g.p1),
        (
            [2, 1, 1],
            &[0.5, 2.0][..],
            Vec3::ZERO,
            Vec3::new(2.0, 1.0, 1.0)
        )
    );
    let e = parse_err(
        "MakeNamedMedium \"g\" \"string type\" \"uniformgrid\" \"integer nx\" 2 \"float density\" [1]",
    );
    assert!(
        e.message.contains("1 density values for a 2×1×1 grid"),
        "{e}"
    );
    let e = parse_err("WorldBegin MediumInterface \"nowhere\" \"\"");
    assert!(e.message.contains("\"nowhere\" is not defined"), "{e}");
    let e = parse_err(
        "MakeNamedMedium \"m\" \"string type\" \"homogeneous\" \"string preset\" \"Wholemilk\"",
    );
    assert!(e.message.contains("presets are not supported"), "{e}");
    let e = parse_err("MakeNamedMedium \"m\" \"string type\" \"homogeneous\" \"float g\" 1");
    assert!(e.message.contains("g must lie in (-1, 1)"), "{e}");
}

#[test]
fn grid_media_read_pbrt_parameters_and_refuse_what_pbrt_refuses() {
    use crate::description::MediumKind;
    let p = parse(
        "WorldBegin MakeNamedMedium \"c\" \"string type\" \"rgbgrid\" \"integer nx\" 2 \
         \"rgb sigma_a\" [1 2 3 4 5 6] \"rgb Le\" [1 1 1 0 0 0] \"float scale\" 2 \"float Lescale\" 0.5\n\
         MakeNamedMedium \"t\" \"string type\" \"uniformgrid\" \"integer nx\" 2 \
         \"float density\" [1 2] \"float temperature\" [900 1200] \"float Lescale\" [0.5 1] \
         \"float temperaturecutoff\" 100 \"float temperaturescale\" 2",
    );
    let MediumKind::RgbGrid(g) = &p.description.media[0].kind else {
        panic!();
    };
    assert_eq!(
        g.sigma_a.as_deref(),
        Some(&[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]][..])
    );
    assert_eq!((g.sigma_s.is_none(), g.scale, g.le_scale), (true, 2.0, 0.5));
    let MediumKind::UniformGrid(g) = &p.description.media[1].kind else {
        panic!();
    };
    let (temperature, t) = g.temperature.as_ref().unwrap();
    assert_eq!(
        (&temperature[..], t.offset, t.scale),
        (&[900.0, 1200.0][..], 100.0, 2.0)
    );
    assert_eq!(g.le_scale.as_deref(), Some(&[0.5, 1.0][..]));
    for (src, wanted) in [
        (
            "\"rgbgrid\"",
            "needs \"rgb sigma_a\" and/or \"rgb sigma_s\"",
        ),
        (
            "\"rgbgrid\" \"rgb sigma_s\" [1 1 1] \"rgb Le\" [1 1 1]",
            "with \"Le\" needs \"sigma_a\"",
        ),
        (
            "\"rgbgrid\" \"rgb sigma_a\" [1 1 1] \"integer nx\" 2",
            "1 samples for a 2×1×1 grid",
        ),
        (
            "\"rgbgrid\" \"spectrum sigma_a\" [400 1 700 1]",
            "must be \"rgb\" values",
        ),
        (
            "\"uniformgrid\" \"float density\" [1] \"float temperature\" [1] \"rgb Le\" [1 1 1]",
            "both \"Le\" and \"temperature\"",
        ),
        (
            "\"uniformgrid\" \"float density\" [1] \"float Lescale\" [1 2]",
            "2 \"Lescale\" values",
        ),
        ("\"nanovdb\"", "needs \"string filename\""),
        ("\"cloud\" \"point3 p0\" [1 1 1]", "must lie below p1"),
    ] {
        let e = parse_err(&format!("MakeNamedMedium \"m\" \"string type\" {src}"));
        assert!(e.message.contains(wanted), "{src}: {e}");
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
    // pbrt-v4's `power` on an area light: scaled at build, per shape.
    let area = p.description.shapes[0].area_light.as_ref().unwrap();
    assert_eq!(area.power, Some(10.0));
    assert!(!has_warning(&p, "power"), "{:?}", p.warnings);
}

/// A `w × h` PFM of `v` in a fresh directory, and that directory.
fn pfm_dir(w: u32, h: u32, v: f32) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = format!("PF\n{w} {h}\n-1.0\n").into_bytes();
    for _ in 0..w * h * 3 {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(dir.path().join("sky.pfm"), bytes).unwrap();
    dir
}

fn parse_in(dir: &tempfile::TempDir, src: &str) -> Result<crate::parse::Parsed, ParseError> {
    crate::parse::parse_pbrt_str(src, &dir.path().join("scene.pbrt"))
}

#[test]
fn environment_maps_are_read_with_their_transform_scale_illuminance_and_portal() {
    let dir = pfm_dir(4, 4, 0.5);
    let p = parse_in(
        &dir,
        "WorldBegin\nAttributeBegin\nRotate -90 1 0 0\nLightSource \"infinite\" \"string filename\" \"sky.pfm\" \
         \"float scale\" 2 \"float illuminance\" 3 \"point3 portal\" [0 0 1 0 1 1 1 1 1 1 0 1]\nAttributeEnd",
    )
    .unwrap();
    let [LightDesc::Environment(e)] = p.description.lights.as_slice() else {
        panic!("{:?}", p.description.lights)
    };
    assert_eq!((e.scale, e.illuminance), (2.0, Some(3.0)));
    let up = e.world_from_light.transform_vector3(Vec3::Z);
    assert!(
        (up - Vec3::Y).length() < 1e-6,
        "light-space z is world y: {up}"
    );
    assert_eq!(e.portal.unwrap()[2], Vec3::new(1.0, 1.0, 1.0));
    assert!(p.assets.contains(&e.asset));
    assert_eq!(
        p.description.referenced_assets(),
        vec![(e.asset, crate::description::AssetKind::Image)],
        "the map travels as an image asset"
    );
    // A uniform light's illuminance: L = E / π.
    let u = parse("WorldBegin LightSource \"infinite\" \"float illuminance\" 3.14159265");
    let [LightDesc::Infinite { radiance, .. }] = u.description.lights.as_slice() else {
        panic!()
    };
    assert!((radiance.x - 1.0).abs() < 1e-5, "{radiance}");
}

#[test]
fn environment_maps_pbrt_cannot_use_are_refused_naming_the_parameter() {
    let square = pfm_dir(4, 4, 1.0);
    let cases = [
        (
            pfm_dir(4, 2, 1.0),
            "\"string filename\" \"sky.pfm\"",
            "not square",
        ),
        (
            pfm_dir(2, 2, f32::NAN),
            "\"string filename\" \"sky.pfm\"",
            "not suitable as a light",
        ),
        (
            square,
            "\"string filename\" \"sky.pfm\" \"rgb L\" [1 1 1]",
            "not both",
        ),
        (
            pfm_dir(2, 2, 1.0),
            "\"string filename\" \"none.pfm\"",
            "none.pfm",
        ),
        (
            pfm_dir(2, 2, 1.0),
            "\"string filename\" \"sky.pfm\" \"point3 portal\" [0 0 0 1 1 1]",
            "4 points",
        ),
    ];
    for (dir, params, what) in cases {
        let src = format!("WorldBegin\nLightSource \"infinite\" {params}");
        let e = parse_in(&dir, &src).map(|_| ()).unwrap_err();
        assert!(e.message.contains(what), "{params}: {e}");
        assert_eq!(e.line, 2, "{e}");
    }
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
