//! pbrt-v4's `measured` material against pbrt-v4 itself. In `tests/data/pbrt_v4/`,
//! `measured_lambert.pbrt` is a sphere of `measured_lambert.bsdf` (a Lambertian whose
//! albedo rises from 0.2 at 400 nm to 0.8 at 700 nm) and `measured_ggx.pbrt` one of
//! `measured_ggx.bsdf` (a Trowbridge–Reitz conductor, α 0.4, with a Fresnel factor of
//! 0.9, 0.6, 0.95 at 400, 550, 700 nm), both tabulated in the RGL format by
//! `bsdf::measured::synth`, on a grey floor under a sky and a distant light, beside
//! pbrt-v4's renders of them (README there). Spectral transport, rayfarm's default for a
//! pbrt-v4 file, evaluates the tables at the path's wavelengths as pbrt-v4 does and must
//! agree within noise; RGB transport reads the tables integrated to sRGB and must agree
//! in the mean.

use rayfarm_core::description::ColourMode;

mod pbrt_support;

/// Agreement within noise at `spp` with pbrt-v4's render at `pbrt_spp`.
fn agrees(name: &str, spp: u32, pbrt_spp: u32) {
    let r = pbrt_support::reported(name, spp, pbrt_spp, None, &[]);
    assert!(r.max_bias() < 0.01, "{name}: mean off by {:+.4?}", r.bias);
    assert!(r.mean_z2 < 1.2, "{name}: mean z² {}", r.mean_z2);
    assert!(r.outliers < 0.01, "{name}: {} beyond 4σ", r.outliers);
    let rgb = pbrt_support::reported(name, spp, pbrt_spp, Some(ColourMode::Rgb), &[]);
    assert!(
        rgb.max_bias() < 0.02,
        "{name} in RGB: mean off by {:+.4?}",
        rgb.bias
    );
}

#[test]
fn a_measured_lambertian_matches_pbrt() {
    agrees("measured_lambert", 256, 1024);
}

#[test]
fn a_measured_rough_conductor_matches_pbrt() {
    agrees("measured_ggx", 256, 1024);
}
