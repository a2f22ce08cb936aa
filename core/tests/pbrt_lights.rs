//! The rest of pbrt-v4's lights against pbrt-v4 itself: `goniometric` (an equal-area
//! square of intensities, `light_goniometric`), `projection` (a slide through a pinhole,
//! `light_projection`), `power` on delta lights (`light_power`) and on area lights, a
//! mesh's triangles each given it as pbrt-v4 does (`light_power_area`), and the
//! Integrator's `lightsampler` on twelve small lights (`light_bvh`: the default `"bvh"`,
//! `"power"` and `"uniform"` must all agree with pbrt-v4's render). Each `NAME.exr` beside
//! its `NAME.pbrt` in `tests/data/pbrt_v4/` is pbrt-v4's (README there, section
//! "Lights"); rayfarm renders spectrally, as for a pbrt-v4 file, and must agree within
//! noise. Bad light images are refused at parse with the file and line.

mod pbrt_support;

use rayfarm_core::parse::parse_pbrt_str;

/// pbrt-v4's samples per pixel in the references.
const PBRT_SPP: u32 = 2048;

fn agrees(name: &str, spp: u32) {
    let r = pbrt_support::reported(name, spp, PBRT_SPP, None, &[]);
    assert!(r.max_bias() < 0.015, "{name}: mean off by {:+.4?}", r.bias);
    assert!(r.mean_z2 < 1.3, "{name}: mean z² {}", r.mean_z2);
    assert!(r.outliers < 0.01, "{name}: {} beyond 4σ", r.outliers);
}

/// `NAME.pbrt` with `from` replaced by `to` (which must change it).
fn variant(name: &str, from: &str, to: &str) -> String {
    let src = std::fs::read_to_string(pbrt_support::data_dir().join(format!("{name}.pbrt")))
        .expect("scene reads");
    let v = src.replace(from, to);
    assert_ne!(v, src, "{name}: {from:?} not found");
    v
}

/// A variant of `name` must disagree with pbrt-v4's render by far.
fn disagrees(name: &str, src: &str, spp: u32) {
    let r = pbrt_support::compare_src(name, src, spp, PBRT_SPP, None);
    eprintln!(
        "{name}, changed: bias {:+.4?} mean z² {:.1}",
        r.bias, r.mean_z2
    );
    assert!(
        r.mean_z2 > 5.0,
        "{name}: a changed scene agrees: z² {}",
        r.mean_z2
    );
}

#[test]
fn a_goniometric_light_shapes_its_intensity_as_in_pbrt() {
    agrees("light_goniometric", 128);
    // Turned the other way, its pattern falls elsewhere: the comparison must see it.
    let turned = variant("light_goniometric", "Rotate 120 1 0 0", "Rotate 60 1 0 0");
    disagrees("light_goniometric", &turned, 64);
}

#[test]
fn a_projection_light_projects_its_slide_as_in_pbrt() {
    agrees("light_projection", 128);
    let wider = variant(
        "light_projection",
        "\"float fov\" [ 40 ]",
        "\"float fov\" [ 30 ]",
    );
    disagrees("light_projection", &wider, 64);
}

#[test]
fn power_sets_delta_lights_as_in_pbrt() {
    agrees("light_power", 128);
    let ignored = variant("light_power", "\"float power\" [ 30 ]", "");
    disagrees("light_power", &ignored, 64);
}

#[test]
fn power_sets_each_area_light_and_each_triangle_as_in_pbrt() {
    agrees("light_power_area", 128);
}

#[test]
fn area_lights_emit_their_images_as_in_pbrt() {
    agrees("light_area_image", 128);
    // With v flipped the image lands upside down: the comparison must see it.
    let flipped = variant(
        "light_area_image",
        "\"point2 uv\" [ 0 0  1 0  1 1  0 1 ]",
        "\"point2 uv\" [ 0 1  1 1  1 0  0 0 ]",
    );
    disagrees("light_area_image", &flipped, 64);
}

#[test]
fn every_light_sampler_renders_many_lights_as_pbrt_does() {
    agrees("light_bvh", 128);
    for sampler in ["power", "uniform"] {
        let src = variant(
            "light_bvh",
            "\"integer maxdepth\" [ 3 ]",
            &format!("\"integer maxdepth\" [ 3 ] \"string lightsampler\" \"{sampler}\""),
        );
        let r = pbrt_support::compare_src("light_bvh", &src, 128, PBRT_SPP, None);
        eprintln!(
            "light_bvh ({sampler}): bias {:+.4?} mean z² {:.3}",
            r.bias, r.mean_z2
        );
        assert!(
            r.max_bias() < 0.015,
            "{sampler}: mean off by {:+.4?}",
            r.bias
        );
        assert!(r.mean_z2 < 1.3, "{sampler}: mean z² {}", r.mean_z2);
    }
}

/// A directory holding a one-channel image, `grey.pfm`.
fn dir_for_area() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("rayfarm-lights-area-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut grey = b"Pf\n1 1\n-1.0\n".to_vec();
    grey.extend_from_slice(&1.0f32.to_le_bytes());
    std::fs::write(dir.join("grey.pfm"), &grey).unwrap();
    dir
}

/// The error parsing a grey-image area light in `dir` (removed after).
fn in_dir_area(dir: &std::path::Path) -> String {
    let src = "Camera \"perspective\"\nWorldBegin\nAreaLightSource \"diffuse\" \"string filename\" \"grey.pfm\"\nShape \"sphere\"\n";
    let e = parse_pbrt_str(src, &dir.join("s.pbrt"))
        .map(|_| ())
        .expect_err("a grey emitter");
    std::fs::remove_dir_all(dir).ok();
    e.to_string()
}

/// Parses `body` after a minimal header, in the test data directory (so that the images
/// there resolve), and returns the error text.
fn refused(body: &str) -> String {
    let src = format!(
        "Camera \"perspective\"\nFilm \"rgb\" \"integer xresolution\" [ 8 ] \"integer yresolution\" [ 8 ]\nWorldBegin\n{body}\n"
    );
    let path = pbrt_support::data_dir().join("refusal.pbrt");
    match parse_pbrt_str(&src, &path) {
        Ok(_) => panic!("accepted: {body}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_light_images_and_parameters_are_refused_with_their_place() {
    // Not square: no equal-area map of directions.
    let e = refused("LightSource \"goniometric\" \"string filename\" \"slide8x6.pfm\"");
    assert!(
        e.contains("refusal.pbrt:4") && e.contains("not square"),
        "{e}"
    );
    // No image at all (pbrt-v4 warns, then fails on the missing image).
    let e = refused("LightSource \"goniometric\" \"rgb I\" [ 1 1 1 ]");
    assert!(
        e.contains("refusal.pbrt:4") && e.contains("filename"),
        "{e}"
    );
    let e = refused("LightSource \"projection\" \"float fov\" [ 30 ]");
    assert!(e.contains("filename"), "{e}");
    let e = refused(
        "LightSource \"projection\" \"string filename\" \"slide8x6.pfm\" \"float fov\" [ 180 ]",
    );
    assert!(e.contains("fov") || e.contains("180"), "{e}");
    // Missing files and non-finite texels.
    let e = refused("LightSource \"goniometric\" \"string filename\" \"no_such.pfm\"");
    assert!(e.contains("no_such.pfm"), "{e}");
    let dir = std::env::temp_dir().join(format!("rayfarm-lights-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut nan = b"PF\n1 1\n-1.0\n".to_vec();
    for v in [f32::NAN, 1.0, 1.0] {
        nan.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(dir.join("nan.pfm"), &nan).unwrap();
    let mut grey = b"Pf\n1 1\n-1.0\n".to_vec();
    grey.extend_from_slice(&1.0f32.to_le_bytes());
    std::fs::write(dir.join("grey.pfm"), &grey).unwrap();
    let in_dir = |body: &str| {
        let src = format!("Camera \"perspective\"\nWorldBegin\n{body}\n");
        parse_pbrt_str(&src, &dir.join("s.pbrt"))
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    let e = in_dir("LightSource \"projection\" \"string filename\" \"nan.pfm\"").unwrap_err();
    assert!(e.contains("nan.pfm") && e.contains("s.pbrt:3"), "{e}");
    // A projection needs R, G and B; a goniometric light reads a grey image as it is.
    let e = in_dir("LightSource \"projection\" \"string filename\" \"grey.pfm\"").unwrap_err();
    assert!(e.contains("R, G and B"), "{e}");
    in_dir("LightSource \"goniometric\" \"string filename\" \"grey.pfm\"").expect("grey gonio");
    std::fs::remove_dir_all(&dir).ok();
    // An area light takes L or an image, and an image with R, G and B.
    let e = refused(
        "AreaLightSource \"diffuse\" \"string filename\" \"emit4x4.pfm\" \"rgb L\" [ 1 1 1 ]",
    );
    assert!(
        e.contains("refusal.pbrt:4") && e.contains("not both"),
        "{e}"
    );
    let e = in_dir_area(&dir_for_area());
    assert!(e.contains("R, G and B"), "{e}");
    // An unknown light sampler.
    let src = "Integrator \"path\" \"string lightsampler\" \"best\"\nCamera \"perspective\"\nWorldBegin\n";
    let e = parse_pbrt_str(src, &pbrt_support::data_dir().join("s.pbrt")).expect_err("unknown");
    assert!(e.to_string().contains("lightsampler"), "{e}");
}

/// `name` rendered by rayfarm's `sppm` (its photons carry RGB) in place of the file's path
/// tracer, against pbrt-v4's path-traced reference.
fn by_photons(name: &str, spp: u32) -> pbrt_support::Report {
    let src = variant(
        name,
        "Integrator \"path\"",
        "Integrator \"sppm\" \"float radius\" [ 0.05 ]",
    );
    let r = pbrt_support::compare_src(name, &src, spp, PBRT_SPP, None);
    eprintln!(
        "{name} by sppm: bias {:+.4?} mean z² {:.3} outliers {:.4}",
        r.bias, r.mean_z2, r.outliers
    );
    r
}

#[test]
fn photons_leave_goniometric_projection_and_image_area_lights_as_light_does() {
    // Point, spot, goniometric and projection lights with power: the photon map's indirect
    // light and the direct light sampled at the gather points. The mean tells whether the
    // photons carry each light's power; per pixel, SPPM's variance estimate falls short at
    // the projector's and the spot's sharp edges (mean z² 10.6 with the mean within 0.4%),
    // so z² has only a loose bound here.
    let r = by_photons("light_power", 64);
    assert!(
        r.max_bias() < 0.02,
        "light_power: mean off by {:+.4?}",
        r.bias
    );
    assert!(r.mean_z2 < 40.0, "light_power: mean z² {}", r.mean_z2);
    // Photons from an emission image carry its texels (the emitters seen directly widen
    // z² as the edges above do: mean z² 19 with the mean within 0.1%).
    let r = by_photons("light_area_image", 64);
    assert!(
        r.max_bias() < 0.02,
        "light_area_image: mean off by {:+.4?}",
        r.bias
    );
    assert!(r.mean_z2 < 40.0, "light_area_image: mean z² {}", r.mean_z2);
}
