//! Environment maps against pbrt-v4 itself (`LightSource "infinite"` with a `filename`):
//! the same 32 × 32 equal-area sky (`env_sky.pfm`: blue above, brown below, a warm sun
//! of nine texels), rotated z-up to y-up, lighting a diffuse and a rough copper sphere
//! and seen directly behind them (`env_map`); scaled by `illuminance` and `scale`
//! (`env_illuminance`); and seen through a portal, a window ahead of the camera
//! (`env_portal`). Each `NAME.exr` beside its `NAME.pbrt` in `tests/data/pbrt_v4/` is
//! pbrt-v4's render (README there). rayfarm in its default mode for a pbrt-v4 file
//! (spectral) must agree within noise; the map turned the other way must not.

mod pbrt_support;

/// pbrt-v4's samples per pixel in the references.
const PBRT_SPP: u32 = 2048;

fn agrees(name: &str, spp: u32) {
    let r = pbrt_support::reported(name, spp, PBRT_SPP, None, &[]);
    assert!(r.max_bias() < 0.01, "{name}: mean off by {:+.4?}", r.bias);
    assert!(r.mean_z2 < 1.3, "{name}: mean z² {}", r.mean_z2);
    assert!(r.outliers < 0.01, "{name}: {} beyond 4σ", r.outliers);
}

#[test]
fn an_environment_map_lights_and_shows_as_in_pbrt() {
    agrees("env_map", 256);
    // Without the rotation the sky lies on its side: the comparison must see it.
    let src = std::fs::read_to_string(pbrt_support::data_dir().join("env_map.pbrt")).unwrap();
    let turned = src.replace("Rotate -90 1 0 0", "");
    assert_ne!(turned, src);
    let r = pbrt_support::compare_src("env_map", &turned, 64, PBRT_SPP, None);
    assert!(
        r.mean_z2 > 10.0,
        "an unrotated map agrees: z² {}",
        r.mean_z2
    );
}

#[test]
fn illuminance_and_scale_scale_the_map_as_in_pbrt() {
    agrees("env_illuminance", 256);
}

#[test]
fn a_portal_passes_the_sky_through_its_window_only_as_in_pbrt() {
    agrees("env_portal", 256);
}
