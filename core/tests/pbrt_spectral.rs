//! Spectral transport against pbrt-v4 itself, on scenes where it matters: saturated
//! reflectances under a coloured sky and a blackbody sun, measured metals (pbrt-v4's
//! default copper, gold), and a dispersive glass. Each `NAME.exr` beside its `NAME.pbrt`
//! in `tests/data/pbrt_v4/` is pbrt-v4's render (README there). rayfarm in its default
//! mode for a pbrt-v4 file (spectral) must agree within noise; in RGB mode, the first two
//! must not, which is what shows the comparison can tell.

use rayfarm_core::description::ColourMode;

mod pbrt_support;

/// pbrt-v4's samples per pixel in the references.
const PBRT_SPP: u32 = 1024;

fn report(name: &str, colour: Option<ColourMode>, spp: u32) -> pbrt_support::Report {
    pbrt_support::reported(name, spp, PBRT_SPP, colour, &["unused parameter"])
}

fn agrees(name: &str, spp: u32) {
    let r = report(name, None, spp);
    assert!(r.max_bias() < 0.01, "{name}: mean off by {:+.4?}", r.bias);
    assert!(r.mean_z2 < 1.2, "{name}: mean z² {}", r.mean_z2);
    assert!(r.outliers < 0.01, "{name}: {} beyond 4σ", r.outliers);
}

#[test]
fn saturated_colours_under_a_blackbody_sun_match_pbrt() {
    agrees("spectral_colours", 256);
    // RGB transport is a different renderer here: a blackbody sun on saturated
    // reflectances is where upsampling to spectra changes the image.
    let rgb = report("spectral_colours", Some(ColourMode::Rgb), 64);
    assert!(
        rgb.mean_z2 > 4.0,
        "RGB transport agrees too well: z² {}",
        rgb.mean_z2
    );
}

#[test]
fn measured_copper_and_gold_match_pbrt() {
    agrees("spectral_metals", 256);
    // RGB fits of the optical constants: 3% dark in blue at this roughness.
    let rgb = report("spectral_metals", Some(ColourMode::Rgb), 256);
    assert!(
        rgb.max_bias() > 0.02,
        "RGB transport agrees too well: {:+.4?}",
        rgb.bias
    );
}

#[test]
fn measured_brass_matches_pbrt() {
    // Querry's brass (pbrt-v4's `metal-CuZn`), smooth and rough; before its table was in
    // rayfarm the spectra were upsampled from pbrt-v4's RGB fit of them.
    agrees("spectral_brass", 256);
}

#[test]
fn a_dispersive_glass_matches_pbrt() {
    agrees("spectral_glass", 256);
}

#[test]
fn the_sensor_exposes_and_white_balances_as_pbrt() {
    // iso 200 doubles the image; balancing for 3000 K turns the blackbody sun white.
    agrees("spectral_sensor", 256);
}
