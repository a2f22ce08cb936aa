//! Alpha cutouts, bump mapping and normal mapping against pbrt-v4 itself: each scene of
//! `core/tests/data/pbrt_v4/` named `alpha_*`, `bump_*`, `normalmap_*` (48 × 48, grey
//! albedos) was rendered once by pbrt-v4 (the command is in
//! `tests/data/pbrt_v4/README.md`); rayfarm's render must give pbrt-v4's mean per
//! channel within 1% and differ from it per pixel by noise only.

mod pbrt_support;

/// pbrt-v4's samples per pixel in these references.
const PBRT_SPP: u32 = 1024;

/// Renders `name` at `spp` and checks its mean within 1% per channel, its mean z² (see
/// [`pbrt_support::Report::mean_z2`]) under `z2_bound` and under `outlier_bound` of the
/// pixel channels beyond 4σ.
fn check(name: &str, spp: u32, z2_bound: f64, outlier_bound: f64) {
    let r = pbrt_support::reported(name, spp, PBRT_SPP, None, &[]);
    assert!(
        r.max_bias() < 0.01,
        "{name}: mean off by {:+.4?} (bound 0.01)",
        r.bias
    );
    assert!(r.mean_z2 < z2_bound, "{name}: mean z² {}", r.mean_z2);
    assert!(
        r.outliers < outlier_bound,
        "{name}: {} beyond 4σ",
        r.outliers
    );
}

#[test]
fn alpha_checker_quad_over_a_wall() {
    check("alpha_quad", 256, 1.0, 0.005);
}

#[test]
fn alpha_on_an_emitter() {
    check("alpha_emitter", 256, 1.0, 0.005);
}

#[test]
fn bump_mapped_quad_with_fbm_displacement() {
    check("bump_quad", 256, 1.0, 0.005);
}

#[test]
fn normal_mapped_quad() {
    check("normalmap_quad", 256, 1.0, 0.005);
}
