//! Photon mapping under a light at infinity against pbrt-v4 itself: `sppm_sky_box` (in
//! `tests/data/pbrt_v4/`, README there) is a grey diffuse box open to the sky, lit by an
//! environment map in grey (`env_grey.pfm`), rendered by pbrt-v4's SPPM. Most of what
//! the box shows is the sky's light reflected inside it, which only photons from the
//! sky carry: rayfarm's `sppm` must give pbrt-v4's image within noise (and the radius's
//! bias, which a shrinking radius makes small at these pass counts). `sky_glass_box`
//! adds a glass sphere that focuses the sky's sun onto the floor, path traced by pbrt-v4:
//! `sppm` and `causticpath` must each count that caustic once. Before lights at infinity
//! shot photons, `sppm` was 33–35 % dark on both (README there).

mod pbrt_support;

/// pbrt-v4's iterations in the reference.
const PBRT_SPP: u32 = 4096;

#[test]
fn sppm_lit_by_an_environment_map_agrees_with_pbrt() {
    let r = pbrt_support::reported("sppm_sky_box", 256, PBRT_SPP, None, &["RGB"]);
    assert!(r.max_bias() < 0.015, "mean off by {:+.4?}", r.bias);
    assert!(r.mean_z2 < 1.5, "mean z² {}", r.mean_z2);
    assert!(r.outliers < 0.01, "{} beyond 4σ", r.outliers);
}

/// pbrt-v4's samples per pixel in `sky_glass_box`'s reference (path traced).
const GLASS_SPP: u32 = 8192;

/// `sky_glass_box` rendered by rayfarm with `integrator` (its name and parameters) in
/// place of the file's `path`, at the same maxdepth.
fn glass_box(integrator: &str, spp: u32) -> pbrt_support::Report {
    let path = pbrt_support::data_dir().join("sky_glass_box.pbrt");
    let src = std::fs::read_to_string(path).unwrap();
    let changed = src.replace(
        "Integrator \"path\" \"integer maxdepth\" [ 20 ]",
        &format!("Integrator {integrator} \"integer maxdepth\" [ 20 ]"),
    );
    assert_ne!(changed, src);
    let r = pbrt_support::compare_src("sky_glass_box", &changed, spp, GLASS_SPP, None);
    eprintln!(
        "sky_glass_box by {integrator}: ours {:.4?} pbrt {:.4?} bias {:+.4?} mean z² {:.3} outliers {:.4}",
        r.ours, r.pbrt, r.bias, r.mean_z2, r.outliers
    );
    r
}

#[test]
fn caustic_paths_take_the_skys_caustics_from_photons_once() {
    // The sky's caustic under the glass sphere is the caustic map's now: counted by the
    // path too, the image is 2.7 % too bright (the caustic covers few pixels, so the
    // mean shows it, not z²); by neither, too dark. Measured −0.08 %.
    let r = glass_box("\"causticpath\"", 256);
    assert!(r.max_bias() < 0.01, "mean off by {:+.4?}", r.bias);
    assert!(r.mean_z2 < 1.5, "mean z² {}", r.mean_z2);
}

#[test]
fn sppm_renders_the_skys_caustics_and_indirect_light_as_path_tracing_does() {
    // pbrt-v4's default radius (1) would blur the caustic into the walls: -4.3 %.
    let r = glass_box("\"sppm\" \"float radius\" [ 0.1 ]", 256);
    assert!(r.max_bias() < 0.015, "mean off by {:+.4?}", r.bias);
    assert!(r.mean_z2 < 1.5, "mean z² {}", r.mean_z2);
}
