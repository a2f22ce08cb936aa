//! Participating media against pbrt-v4 itself (`Integrator "volpath"`): a sphere of
//! coloured smoke held by a `Material "interface"` under a sky and a spot light
//! (`medium_sphere`), and the camera in a haze looking at a sphere of emissive gas
//! (`medium_glow`: `Le`, the camera's medium, nested interfaces), and a `uniformgrid`
//! medium whose box the CTM at `MakeNamedMedium` rotates (`medium_grid`). Each `NAME.exr` beside
//! its `NAME.pbrt` in `tests/data/pbrt_v4/` is pbrt-v4's render (README there); rayfarm in
//! its default mode for a pbrt-v4 file (spectral) must agree within noise.

mod pbrt_support;

/// pbrt-v4's samples per pixel in the references.
const PBRT_SPP: u32 = 4096;

fn agrees(name: &str, spp: u32) {
    let r = pbrt_support::reported(name, spp, PBRT_SPP, None, &[]);
    assert!(r.max_bias() < 0.015, "{name}: mean off by {:+.4?}", r.bias);
    assert!(r.mean_z2 < 1.3, "{name}: mean z² {}", r.mean_z2);
    assert!(r.outliers < 0.01, "{name}: {} beyond 4σ", r.outliers);
}

#[test]
fn a_sphere_of_coloured_smoke_matches_pbrt() {
    agrees("medium_sphere", 1024);
}

#[test]
fn a_rotated_density_grid_matches_pbrt() {
    agrees("medium_grid", 1024);
}

#[test]
fn an_emissive_gas_seen_through_haze_matches_pbrt() {
    agrees("medium_glow", 256);
}
