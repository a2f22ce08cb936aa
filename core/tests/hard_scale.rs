//! Scale and offset: Bitterli's Cornell box scaled by 1e-3 and 1e3 and moved 1e5 away
//! from the origin must render as well as the original, against the same Tungsten
//! reference. A fixed ray-spawn epsilon fails at one end (acne at 1e3, where 1e-4 is
//! below the rounding of a hit point; light leaking through corners at 1e-3, where it is
//! a tenth of the box); pbrt-v4's error bounds scale with the coordinates.
//!
//! The transform goes in the way pbrt-v4's semantics allow. A wrapper that says
//! `Scale s s s` and then `Include`s the scene changes nothing: the scene's own
//! `Transform` (before `Camera`) *replaces* the CTM, and `WorldBegin` resets it to the
//! identity (checked below). So the wrapper copies the scene's options block, inserts the
//! inverse transform just before `Camera` (world → camera becomes `M · T⁻¹`, so the camera
//! moves with the world), then opens the world with the transform and `Include`s the
//! scene's world block, which the shapes then inherit. Skips (passing) without `../shared`.

use std::path::{Path, PathBuf};

use rayfarm_core::description::{FilterDesc, FilterKind};
use rayfarm_core::image::{RgbImage, read_exr_rgb};
use rayfarm_core::metrics::{compare, downsample_to};
use rayfarm_core::render::{Overrides, render_film};
use rayfarm_core::{Bucket, Film, SampleRange, Scene};

const SIZE: u32 = 64;
const SPP: u32 = 32;

fn cornell_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/scenes/bitterli/cornell-box"
    ));
    if dir.join("scene-v4.pbrt").exists() {
        Some(dir)
    } else {
        eprintln!("note: {} is absent (no ../shared); skipping", dir.display());
        None
    }
}

/// Writes the wrapper for `world` (a transform directive, e.g. `Scale 2 2 2`) and its
/// camera-side inverse `camera` into `tmp`; returns the wrapper's path.
fn wrapper(scene: &Path, tmp: &Path, world: &str, camera: &str) -> PathBuf {
    let src = std::fs::read_to_string(scene).unwrap();
    let (options, world_block) = src.split_once("WorldBegin").expect("scene has WorldBegin");
    let cam = options.find("Camera").expect("scene has a Camera");
    let world_file = tmp.join("world.pbrt");
    std::fs::write(&world_file, world_block).unwrap();
    let text = format!(
        "{}{camera}\n{}WorldBegin\n{world}\nInclude \"{}\"\n",
        &options[..cam],
        &options[cam..],
        world_file.display()
    );
    let path = tmp.join("wrapper.pbrt");
    std::fs::write(&path, text).unwrap();
    path
}

/// Renders the scene at `path` at SIZE² and SPP with a half-pixel box filter (each
/// pixel the average over its area, as box-downsampling the reference computes).
fn render(path: &Path) -> (Film, Scene) {
    let mut parsed = rayfarm_core::parse::load(path).expect("scene loads");
    parsed.description.filter = FilterDesc {
        kind: FilterKind::Box,
        radius: [0.5, 0.5],
    };
    Overrides {
        spp: Some(SPP),
        resolution: Some((SIZE, SIZE)),
        ..Default::default()
    }
    .apply(&mut parsed.description)
    .unwrap();
    let scene = Scene::build(&parsed.description, &parsed.assets).expect("scene builds");
    let buckets: Vec<Bucket> = Bucket::tiled(SIZE, SIZE, 16, SampleRange::all(SPP));
    (render_film(&scene, &buckets, 2, &|_| {}), scene)
}

fn reference(dir: &Path) -> RgbImage {
    let r = read_exr_rgb(&dir.join("TungstenRender.exr")).expect("reference reads");
    downsample_to(&r, SIZE, SIZE).expect("reference downsamples")
}

/// relMSE against the reference of the transformed render and of the original one;
/// asserts that their mean biases agree within [`MAX_BIAS_SHIFT`].
fn rel_mse_transformed_and_original(world: &str, camera: &str) -> Option<(f64, f64)> {
    let dir = cornell_dir()?;
    let reference = reference(&dir);
    let (original, _) = render(&dir.join("scene-v4.pbrt"));
    let tmp = tempfile::tempdir().unwrap();
    let (moved, _) = render(&wrapper(
        &dir.join("scene-v4.pbrt"),
        tmp.path(),
        world,
        camera,
    ));
    assert_eq!(moved.bad_samples(), 0, "{world}: NaN or infinite samples");
    let a = compare(&RgbImage::from_film(&original), &reference).unwrap();
    let b = compare(&RgbImage::from_film(&moved), &reference).unwrap();
    eprintln!(
        "{world}: relMSE {:.4e} vs original {:.4e} (ratio {:.3}); bias {:?} vs {:?}",
        b.rel_mse,
        a.rel_mse,
        b.rel_mse / a.rel_mse,
        b.mean_bias,
        a.mean_bias
    );
    for c in 0..3 {
        let shift = b.mean_bias[c] - a.mean_bias[c];
        assert!(
            shift.abs() < MAX_BIAS_SHIFT,
            "{world}: channel {c}'s mean moved by {shift:+.4} against the original's"
        );
    }
    Some((b.rel_mse, a.rel_mse))
}

/// How far the transformed image's mean may move from the original's (relative). The
/// two share their sample sequences, so the means differ only where paths diverge:
/// measured 0.25% at the 1e5 offset, under 1e-6 for the scales. A spawn offset of a
/// fixed 1e-4 in place of the error bounds shifts it by +1.0% at 1e-3 (leaks) and −1.2%
/// at 1e3 (acne) while relMSE rises by 39% and only 7%: the mean is the finer test of
/// a small systematic error.
const MAX_BIAS_SHIFT: f64 = 0.006;

/// The bound. Both renders use the same seed and sample counts, so they draw the same
/// sample sequences and their noise is nearly the same: their relMSE against the
/// reference differ only by what the transform changes. relMSE at 64² and 32 spp is
/// mostly noise (measured 4.3e-3); a systematic error adds its square (acne or a leak
/// that changes the walls by 5% adds 2.5e-3, +60%). 1.3× leaves room for the noise to
/// decorrelate where paths diverge (a different bounce after a rounding difference) and
/// none for a visible artefact.
const MAX_RATIO: f64 = 1.3;

#[test]
fn cornell_box_scaled_by_1e_minus_3_renders_as_the_original() {
    if let Some((moved, original)) =
        rel_mse_transformed_and_original("Scale 0.001 0.001 0.001", "Scale 1000 1000 1000")
    {
        assert!(
            moved <= MAX_RATIO * original,
            "relMSE {moved} vs {original}"
        );
    }
}

#[test]
fn cornell_box_scaled_by_1e3_renders_as_the_original() {
    if let Some((moved, original)) =
        rel_mse_transformed_and_original("Scale 1000 1000 1000", "Scale 0.001 0.001 0.001")
    {
        assert!(
            moved <= MAX_RATIO * original,
            "relMSE {moved} vs {original}"
        );
    }
}

#[test]
fn cornell_box_moved_1e5_from_the_origin_renders_as_the_original() {
    // At 1e5 an f32 is quantised to 1/128 of a unit and hit points carry error bounds
    // of ~0.04 (γ(7)·|p|). Built in world space, the light (1.98 − 1e5) moved by 0.003,
    // a tenth of a pixel, and the spawn offsets (0.04) exceeded its 0.02 gap to the
    // ceiling: the ceiling around it was lit, contact shadows thinned, and relMSE rose
    // 8.8× (measured before `Scene::build` moved to pbrt-v4's camera-world space, where
    // the translation cancels in f64 and this renders as the original).
    if let Some((moved, original)) = rel_mse_transformed_and_original(
        "Translate 100000 -100000 100000",
        "Translate -100000 100000 -100000",
    ) {
        assert!(
            moved <= MAX_RATIO * original,
            "relMSE {moved} vs {original}"
        );
    }
}

#[test]
fn a_transform_before_include_does_not_move_the_world_under_pbrts_ctm_rules() {
    // What the wrapper above must work around: `Scale` then `Include` of the scene is a
    // no-op, because the scene's `Transform` replaces the CTM and `WorldBegin` resets it.
    let Some(dir) = cornell_dir() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let naive = tmp.path().join("naive.pbrt");
    std::fs::write(
        &naive,
        format!(
            "Scale 1000 1000 1000\nInclude \"{}\"\n",
            dir.join("scene-v4.pbrt").display()
        ),
    )
    .unwrap();
    let original = rayfarm_core::parse::load(&dir.join("scene-v4.pbrt")).unwrap();
    let naive = rayfarm_core::parse::load(&naive).unwrap();
    assert_eq!(naive.description, original.description);
    // And the wrapper does move both: the camera sits 1000× as far from the origin, and
    // every shape's transform is scaled.
    let path = wrapper(
        &dir.join("scene-v4.pbrt"),
        tmp.path(),
        "Scale 1000 1000 1000",
        "Scale 0.001 0.001 0.001",
    );
    let moved = rayfarm_core::parse::load(&path).unwrap();
    let eye = |d: &rayfarm_core::SceneDescription| {
        d.camera
            .camera_from_world
            .inverse()
            .transform_point3(glam::Vec3::ZERO)
    };
    let (e0, e1) = (eye(&original.description), eye(&moved.description));
    assert!(
        (e1 - e0 * 1000.0).length() < 1e-3 * e1.length(),
        "{e0} → {e1}"
    );
    for s in &moved.description.shapes {
        let x = s
            .world_from_object
            .transform_vector3(glam::Vec3::X)
            .length();
        assert!((x - 1000.0).abs() < 1e-2, "a shape is scaled by {x}");
    }
}
