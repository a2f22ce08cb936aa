//! The renderer against references nobody here made: Bitterli's scenes rendered by
//! Tungsten (`../shared/scenes/bitterli/*/TungstenRender.exr`).
//!
//! Each scene is rendered at a reduced resolution at increasing sample counts; the
//! relative MSE against the box-downsampled reference must fall, and at the highest
//! count the mean bias per channel must stay under the bound measured and written here.
//! Skips (passing, with a note) when `../shared` is absent, as on a user's fresh clone.

use std::path::PathBuf;

use rayfarm_core::SceneDescription;
use rayfarm_core::description::{FilterDesc, FilterKind};
use rayfarm_core::image::{RgbImage, read_exr_rgb};
use rayfarm_core::metrics::compare;
use rayfarm_core::render::{Overrides, render_film};
use rayfarm_core::{Bucket, SampleRange, Scene};

fn scene_dir(name: &str) -> Option<PathBuf> {
    let dir = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/scenes/bitterli"
    ))
    .join(name);
    if dir.join("scene-v4.pbrt").exists() {
        Some(dir)
    } else {
        eprintln!("note: {} is absent (no ../shared); skipping", dir.display());
        None
    }
}

/// Renders `name` at `width × height` for each spp; returns (spp, relMSE, bias per channel).
/// `adjust` may correct the description where the pbrt-v4 conversion departs from what
/// Tungsten rendered.
fn convergence(
    name: &str,
    width: u32,
    height: u32,
    spps: &[u32],
    adjust: impl Fn(&mut SceneDescription),
) -> Option<Vec<(u32, f64, [f64; 3])>> {
    let dir = scene_dir(name)?;
    let mut parsed = rayfarm_core::parse::load(&dir.join("scene-v4.pbrt")).expect("scene loads");
    adjust(&mut parsed.description);
    // A box filter of half a pixel makes each pixel the average over its area, which is
    // what box-downsampling the full-resolution reference computes; the scene's own wider
    // filter would blur edges (the light's, above all) differently and floor the error.
    parsed.description.filter = FilterDesc {
        kind: FilterKind::Box,
        radius: [0.5, 0.5],
    };
    let reference = read_exr_rgb(&dir.join("TungstenRender.exr")).expect("reference reads");
    let reference = reference
        .box_downsample(width, height)
        .expect("reference downsamples");
    let mut out = Vec::new();
    for &spp in spps {
        let mut desc = parsed.description.clone();
        Overrides {
            spp: Some(spp),
            resolution: Some((width, height)),
            // Tungsten renders RGB.
            colour: Some(rayfarm_core::description::ColourMode::Rgb),
            ..Default::default()
        }
        .apply(&mut desc)
        .unwrap();
        let scene = Scene::build(&desc, &parsed.assets).expect("scene builds");
        let buckets: Vec<Bucket> = Bucket::tiled(width, height, 16, SampleRange::all(spp));
        let film = render_film(&scene, &buckets, 2, &|_| {});
        assert_eq!(
            film.bad_samples(),
            0,
            "{name} at {spp} spp produced NaN/inf samples"
        );
        let c = compare(&RgbImage::from_film(&film), &reference).unwrap();
        eprintln!(
            "{name} {width}x{height} {spp:>4} spp: relMSE {:.4e}, bias {:?}",
            c.rel_mse, c.mean_bias
        );
        out.push((spp, c.rel_mse, c.mean_bias));
    }
    Some(out)
}

fn check(name: &str, rows: &[(u32, f64, [f64; 3])], max_bias: f64) {
    for w in rows.windows(2) {
        assert!(
            w[1].1 < w[0].1,
            "{name}: relMSE did not fall from {} to {} spp: {rows:?}",
            w[0].0,
            w[1].0
        );
    }
    let (spp, _, bias) = rows.last().unwrap();
    for (c, b) in bias.iter().enumerate() {
        assert!(
            b.abs() < max_bias,
            "{name} at {spp} spp: channel {c} biased by {b:+.4} (bound {max_bias})"
        );
    }
}

#[test]
fn cornell_box_converges_to_tungsten() {
    if let Some(rows) = convergence("cornell-box", 128, 128, &[4, 16, 64, 256], |_| {}) {
        check("cornell-box", &rows, 0.02);
    }
}

#[test]
fn veach_mis_converges_to_tungsten() {
    // Measured: relMSE 4.4e-2, 8.1e-3, 2.2e-3, 1.3e-3; bias at 256 spp −0.66% in every
    // channel (at 64: −0.65%, at 16: +2.4%). The bound leaves twice that for Sobol noise.
    if let Some(rows) = convergence(
        "veach-mis",
        160,
        90,
        &[4, 16, 64, 256],
        rayfarm_core::reference::tungsten_veach_mis,
    ) {
        check("veach-mis", &rows, 0.015);
    }
}

#[test]
fn veach_bidir_matches_tungsten_in_the_mean() {
    // The caustics through the egg, path traced, are fireflies that make relMSE rise and
    // fall with the sample count (1.59, 0.40, 1.64 at 16, 64, 256 spp), so only the bias
    // is checked. Measured at 256 spp: −0.06%, +0.01%, +0.07%; the scene as written
    // (Trowbridge–Reitz, maxdepth 7) gives +1.38%, +1.00%, +0.70% and fails.
    if let Some(rows) = convergence(
        "veach-bidir",
        128,
        128,
        &[256],
        rayfarm_core::reference::tungsten_veach_bidir,
    ) {
        check("veach-bidir", &rows, 0.008);
    }
}

#[test]
fn all_four_bitterli_scenes_build() {
    for name in ["cornell-box", "veach-mis", "water-caustic", "veach-bidir"] {
        let Some(dir) = scene_dir(name) else { return };
        let parsed = rayfarm_core::parse::load(&dir.join("scene-v4.pbrt")).expect("scene loads");
        let scene = Scene::build(&parsed.description, &parsed.assets).expect("scene builds");
        assert!(scene.light_count() > 0, "{name} has no lights");
        assert!(
            scene.triangle_count() > 0 || name == "veach-mis",
            "{name} has no triangles"
        );
    }
}
