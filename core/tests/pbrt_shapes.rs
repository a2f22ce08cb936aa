//! pbrt-v4's other shapes against pbrt-v4 itself: each scene of `core/tests/data/pbrt_v4/`
//! named `shapes_*` (48 × 48) was rendered once by pbrt-v4 (the command is in
//! `tests/data/pbrt_v4/README.md`); rayfarm's render must give pbrt-v4's mean per
//! channel within 1.5% and differ from it per pixel by noise only.
//!
//! - `shapes_quadrics`: a partial sphere (z and φ clipped) and a partial disk with a
//!   checkerboard in (u, v), a bump-mapped partial cylinder, lit by a sphere light.
//! - `shapes_emitters`: a partial cylinder, a rectangular bilinear patch (two-sided) and
//!   a bent one as area lights.
//! - `shapes_bilinear`: a PLY file of quads (bilinear patches) and one triangle with a
//!   checkerboard, a bilinear patch with `N` and `uv` under a coat, lit by a patch.
//! - `shapes_loopsubdiv`: a one-sided emissive subdivided octahedron (its normals decide
//!   which side emits), a subdivided cube under a coat, a subdivided floor.

mod pbrt_support;

/// pbrt-v4's samples per pixel in these references.
const PBRT_SPP: u32 = 1024;

fn check(name: &str, spp: u32) {
    let r = pbrt_support::reported(name, spp, PBRT_SPP, None, &[]);
    assert!(
        r.max_bias() < 0.015,
        "{name}: mean off by {:+.4?} (bound 0.015)",
        r.bias
    );
    assert!(r.mean_z2 < 1.3, "{name}: mean z² {}", r.mean_z2);
    assert!(r.outliers < 0.01, "{name}: {} beyond 4σ", r.outliers);
}

#[test]
fn partial_quadrics_with_textures_and_bumps() {
    check("shapes_quadrics", 128);
}

#[test]
fn cylinder_and_bilinear_patch_area_lights() {
    // Directly seen coloured emitters: at 128 spp the spectral colour noise of their
    // pixels is underestimated (mean z² 2.5, the same with the patch as two triangles).
    check("shapes_emitters", 512);
}

#[test]
fn ply_quads_and_bilinear_patches_with_normals_and_uvs() {
    check("shapes_bilinear", 128);
}

#[test]
fn loop_subdivision_surfaces() {
    check("shapes_loopsubdiv", 128);
}

#[test]
#[ignore = "prints how far each comparison moves with its feature removed (README figures)"]
fn without_the_features() {
    let variants: &[(&str, &str, &str, &str)] = &[
        (
            "shapes_quadrics",
            "sphere unclipped",
            " \"float zmin\" [ -0.5 ] \"float zmax\" [ 0.6 ] \"float phimax\" [ 270 ]",
            "",
        ),
        (
            "shapes_quadrics",
            "no bump",
            " \"texture displacement\" \"bumps\"",
            "",
        ),
        (
            "shapes_quadrics",
            "disk full",
            " \"float phimax\" [ 200 ]",
            "",
        ),
        (
            "shapes_emitters",
            "cylinder full",
            " \"float phimax\" [ 250 ]",
            "",
        ),
        (
            "shapes_bilinear",
            "no N",
            "\"normal N\" [ -0.5 -0.5 1  0.3 -0.3 1  -0.3 0.3 1  0.5 0.5 1 ]",
            "",
        ),
        (
            "shapes_bilinear",
            "no uv",
            "\"point2 uv\" [ 0 0  2 0  0 1  2 1 ]",
            "",
        ),
        (
            "shapes_loopsubdiv",
            "levels 0",
            "\"integer levels\" [ 3 ]",
            "\"integer levels\" [ 0 ]",
        ),
        (
            "shapes_loopsubdiv",
            "emitter reversed",
            "AreaLightSource \"diffuse\" \"rgb L\" [ 3 3 3 ]",
            "ReverseOrientation AreaLightSource \"diffuse\" \"rgb L\" [ 3 3 3 ]",
        ),
    ];
    for (name, what, from, to) in variants {
        let src =
            std::fs::read_to_string(pbrt_support::data_dir().join(format!("{name}.pbrt"))).unwrap();
        assert!(src.contains(from), "{name}: {from}");
        let r = pbrt_support::compare_src(name, &src.replace(from, to), 128, PBRT_SPP, None);
        eprintln!(
            "{name} / {what}: bias {:+.4?} mean z² {:.2} outliers {:.4}",
            r.bias, r.mean_z2, r.outliers
        );
    }
}
