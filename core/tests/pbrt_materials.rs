//! Materials against pbrt-v4 itself: each scene of `core/tests/data/pbrt_v4/` (a sphere of
//! the material on a grey floor under a grey sky and a distant light, 48 × 48) rendered
//! by rayfarm must give pbrt-v4's mean per channel within the bound below and differ from
//! it per pixel by noise only. Neutral colours keep pbrt-v4's spectral rendering from
//! mattering (RGB and spectral transport agree on grey).

mod pbrt_support;

/// pbrt-v4's samples per pixel in every stored reference.
const PBRT_SPP: u32 = 4096;

/// Squared per-pixel error over its estimated variance (and pbrt-v4's, and a 0.3 %
/// systematic allowance) that noise alone stays under: measured 0.33–0.42 on the opaque
/// materials (QMC errors fall below their variance estimates).
const NOISE_Z2: f64 = 1.0;

/// Renders `name` and checks its mean within `mean_bound` (relative, per channel) and its
/// per-pixel error within `z2_bound` (see [`NOISE_Z2`]) with under `outlier_bound` of the
/// pixel channels beyond 4σ.
fn check(name: &str, spp: u32, mean_bound: f64, z2_bound: f64, outlier_bound: f64) {
    let r = pbrt_support::reported(name, spp, PBRT_SPP, None, &["unused parameter"]);
    assert!(
        r.max_bias() < mean_bound,
        "{name}: mean off by {:+.4?} (bound {mean_bound})",
        r.bias
    );
    // Noise only: squared differences average about one variance, few beyond 4σ.
    assert!(r.mean_z2 < z2_bound, "{name}: mean z² {}", r.mean_z2);
    assert!(
        r.outliers < outlier_bound,
        "{name}: {} beyond 4σ",
        r.outliers
    );
}

#[test]
fn plain_diffuse_control() {
    check("diffuse_control", 64, 0.01, NOISE_Z2, 0.005);
}

#[test]
fn coateddiffuse_with_pbrt_defaults() {
    check("coateddiffuse_default", 64, 0.01, NOISE_Z2, 0.005);
}

#[test]
fn coateddiffuse_rough_with_a_scattering_coat() {
    check("coateddiffuse_rough", 64, 0.01, NOISE_Z2, 0.005);
}

#[test]
fn coatedconductor_rough() {
    check("coatedconductor_rough", 64, 0.01, NOISE_Z2, 0.005);
}

#[test]
fn coatedconductor_with_reflectance_and_an_absorbing_coat() {
    check("coatedconductor_reflectance", 64, 0.01, NOISE_Z2, 0.005);
}

// The glass spheres focus the distant light onto the floor through a sharp lobe (α 0.05
// along u in the anisotropic one): a caustic that both renderers reach only through
// the glass's own light samples, heavy-tailed at 64 spp, where the per-pixel variance
// estimate undershoots. Measured z² 1.25 and 0.9 % beyond 4σ (isotropic, mean −0.04 %),
// 3.09 and 2.3 % (anisotropic, mean −0.42 %); the bounds leave room for that and no more.
#[test]
fn rough_dielectric() {
    check("dielectric_rough", 64, 0.01, 4.5, 0.04);
}

#[test]
fn rough_dielectric_anisotropic() {
    // 256 spp: at 64 the mean of this noisy scene moves by ±0.7% with the sampler's seed,
    // and pbrt-v4's zsobol (which the file names) put blue 1.7% low at seed 0.
    check("dielectric_aniso", 256, 0.01, 4.5, 0.04);
}

/// The measurement behind the coated materials' figures on Bitterli's `coffee` (whose only
/// gaps were them and the rough glass): mean per channel with them and with what
/// rayfarm rendered before (coateddiffuse as diffuse, rough dielectric as smooth), against
/// pbrt-v4's and Tungsten's images. Prints; run with
/// `cargo test -p rayfarm-core --test pbrt_materials -- --ignored --nocapture coffee`.
#[test]
#[ignore = "a measurement (about a minute), not a check"]
fn coffee_before_and_after() {
    use rayfarm_core::description::MaterialDesc;
    use rayfarm_core::image::{RgbImage, read_exr_rgb};
    use rayfarm_core::render::{Overrides, render_film};
    use rayfarm_core::{Bucket, SampleRange, Scene};
    let dir = std::path::PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/scenes/bitterli/coffee"
    ));
    if !dir.join("scene-v4-eighth.pbrt").exists() {
        eprintln!("note: {} is absent (no ../shared); skipping", dir.display());
        return;
    }
    let spp = std::env::var("COFFEE_SPP").map_or(256, |s| s.parse().unwrap());
    let parsed = rayfarm_core::parse::load(&dir.join("scene-v4-eighth.pbrt")).expect("loads");
    let mut before = parsed.description.clone();
    for m in &mut before.materials {
        match m {
            MaterialDesc::CoatedDiffuse { reflectance, .. } => {
                *m = MaterialDesc::Diffuse {
                    reflectance: *reflectance,
                }
            }
            MaterialDesc::Dielectric { roughness, .. } => {
                roughness.u = 0.0.into();
                roughness.v = 0.0.into();
            }
            _ => {}
        }
    }
    let pbrt = read_exr_rgb(&dir.join("pbrt-v4-eighth.exr"))
        .unwrap()
        .mean();
    let tungsten = read_exr_rgb(&dir.join("TungstenRender.exr"))
        .unwrap()
        .mean();
    eprintln!("pbrt-v4 {pbrt:.4?} tungsten {tungsten:.4?}");
    for (label, mut desc) in [("before", before), ("after", parsed.description.clone())] {
        Overrides {
            spp: Some(spp),
            ..Default::default()
        }
        .apply(&mut desc)
        .unwrap();
        let scene = Scene::build(&desc, &parsed.assets).unwrap();
        let (w, h) = scene.resolution();
        let start = std::time::Instant::now();
        let film = render_film(
            &scene,
            &Bucket::tiled(w, h, 16, SampleRange::all(scene.spp())),
            2,
            &|_| {},
        );
        let m = RgbImage::from_film(&film).mean();
        let rel = |r: [f64; 3]| [0, 1, 2].map(|c| m[c] / r[c] - 1.0);
        eprintln!(
            "{label} ({spp} spp, {:.1?}): mean {m:.4?}; vs pbrt-v4 {:+.4?}; vs Tungsten {:+.4?}",
            start.elapsed(),
            rel(pbrt),
            rel(tungsten)
        );
    }
}
