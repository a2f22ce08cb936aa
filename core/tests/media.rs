//! `Integrator "volpath"` against closed forms: Beer–Lambert through an absorbing slab
//! seen against an area light, and a furnace (a non-absorbing medium around the camera,
//! inside a sphere under a uniform sky, where radiance is the sky's everywhere), in RGB
//! and spectral transport. pbrt-v4's images of media are `pbrt_media.rs`.

use rayfarm_core::description::ColourMode;
use rayfarm_core::image::RgbImage;
use rayfarm_core::parse::parse_pbrt_str;
use rayfarm_core::render::{Overrides, render_film};
use rayfarm_core::{Bucket, SampleRange, Scene};

/// Renders `src` (a pbrt-v4 file) at `spp` with paths carrying `colour`; returns the image
/// and the build's warnings.
fn render(src: &str, spp: u32, colour: ColourMode) -> (RgbImage, Vec<String>) {
    let parsed = parse_pbrt_str(src, std::path::Path::new("media.pbrt")).expect("parses");
    let mut desc = parsed.description;
    Overrides {
        spp: Some(spp),
        colour: Some(colour),
        ..Default::default()
    }
    .apply(&mut desc)
    .expect("overrides apply");
    let scene = Scene::build(&desc, &parsed.assets).expect("builds");
    let (w, h) = scene.resolution();
    let film = render_film(
        &scene,
        &Bucket::tiled(w, h, 8, SampleRange::all(scene.spp())),
        2,
        &|_| {},
    );
    let mut warnings = parsed.warnings;
    warnings.extend(scene.warnings.iter().cloned());
    (RgbImage::from_film(&film), warnings)
}

/// A box of `medium` from z = 1 to z = 1 + `d` between the camera and a quad light of
/// radiance 1 at z = 5.
fn slab(medium: &str, d: f32, integrator: &str) -> String {
    let z1 = 1.0 + d;
    format!(
        "LookAt 0 0 0  0 0 1  0 1 0\nCamera \"perspective\" \"float fov\" 20\n\
         Film \"rgb\" \"integer xresolution\" 8 \"integer yresolution\" 8\n\
         PixelFilter \"box\"\nIntegrator \"{integrator}\" \"integer maxdepth\" 5\n\
         MakeNamedMedium \"slab\" \"string type\" \"homogeneous\" {medium}\n\
         WorldBegin\n\
         AttributeBegin AreaLightSource \"diffuse\" \"rgb L\" [1 1 1]\n\
         Shape \"trianglemesh\" \"point3 P\" [-10 -10 5  10 -10 5  10 10 5  -10 10 5] \
         \"integer indices\" [0 2 1 0 3 2] AttributeEnd\n\
         AttributeBegin MediumInterface \"slab\" \"\" Material \"interface\"\n\
         Shape \"trianglemesh\" \"point3 P\" [-5 -5 1  5 -5 1  5 5 1  -5 5 1  -5 -5 {z1}  5 -5 {z1}  5 5 {z1}  -5 5 {z1}] \
         \"integer indices\" [0 2 1 0 3 2  4 5 6 4 6 7  0 1 5 0 5 4  1 2 6 1 6 5  2 3 7 2 7 6  3 0 4 3 4 7]\n\
         AttributeEnd\n"
    )
}

#[test]
fn an_absorbing_slab_transmits_beer_lambert() {
    let sigma = [0.3f32, 0.9, 1.6];
    let d = 1.25;
    let src = slab(
        &format!(
            "\"rgb sigma_a\" [{} {} {}] \"rgb sigma_s\" [0 0 0]",
            sigma[0], sigma[1], sigma[2]
        ),
        d,
        "volpath",
    );
    let spp = 1024;
    let (img, warnings) = render(&src, spp, ColourMode::Rgb);
    assert!(warnings.is_empty(), "{warnings:?}");
    let mean = img.mean();
    // 64 pixels × 1024 binary estimates (passes with exp(−σ_hero d), weighted by MIS).
    let n = (64 * spp) as f64;
    for c in 0..3 {
        let exact = f64::from((-sigma[c] * d).exp());
        let se = (exact * (1.0 - exact) / n).sqrt() * 2.0;
        assert!(
            (mean[c] - exact).abs() < 4.0 * se,
            "channel {c}: {} vs exp(-σd) {exact}",
            mean[c]
        );
    }
    // The path tracer ignores media, as pbrt-v4's does, and says so.
    let (img, warnings) = render(&slab("", d, "path"), 16, ColourMode::Rgb);
    assert!(
        warnings.iter().any(|w| w.contains("ignores them")),
        "{warnings:?}"
    );
    assert!((img.mean()[1] - 1.0).abs() < 1e-3, "{:?}", img.mean());
}

/// The camera inside a sphere of non-absorbing `medium` (its interface only) under a
/// uniform sky of radiance 1.
fn furnace(medium: &str) -> String {
    format!(
        "MakeNamedMedium \"fog\" \"string type\" \"homogeneous\" {medium}\n\
         MediumInterface \"\" \"fog\"\n\
         LookAt 0 0 0  0 0 1  0 1 0\nCamera \"perspective\" \"float fov\" 90\n\
         Film \"rgb\" \"integer xresolution\" 8 \"integer yresolution\" 8\n\
         PixelFilter \"box\"\nIntegrator \"volpath\" \"integer maxdepth\" 1000\n\
         WorldBegin\nLightSource \"infinite\" \"rgb L\" [1 1 1]\n\
         MediumInterface \"fog\" \"\" Material \"interface\" Shape \"sphere\" \"float radius\" 1.5\n"
    )
}

#[test]
fn a_non_absorbing_medium_in_a_furnace_is_invisible() {
    // Chromatic scattering, strongly forward and backward: every channel's walk differs.
    for medium in [
        "\"rgb sigma_a\" [0 0 0] \"rgb sigma_s\" [0.5 1.5 3] \"float g\" 0.7",
        "\"rgb sigma_a\" [0 0 0] \"rgb sigma_s\" [2 1 0.2] \"float g\" -0.5",
    ] {
        // Lanes of unequal extinction make the spectral MIS noisy per pixel (±0.25 at
        // 256 spp), not biased: the mean of the 8 × 8 pixels is 1 to a few 0.1%.
        let (img, warnings) = render(&furnace(medium), 4096, ColourMode::Rgb);
        assert!(warnings.is_empty(), "{warnings:?}");
        for (i, p) in img.data.iter().enumerate() {
            for c in 0..3 {
                assert!(
                    (p[c] - 1.0).abs() < 0.1,
                    "{medium}: pixel {i} channel {c}: {p:?}"
                );
            }
        }
        let mean = img.mean();
        assert!(
            mean.iter().all(|m| (m - 1.0).abs() < 0.005),
            "{medium}: mean {mean:?}"
        );
        // Spectral transport: the sky's white round trip is within a percent of 1.
        let (img, _) = render(&furnace(medium), 4096, ColourMode::Spectral);
        let mean = img.mean();
        assert!(
            mean.iter().all(|m| (m - 1.0).abs() < 0.02),
            "{medium} spectral: mean {mean:?}"
        );
    }
}
