//! Procedural textures, texture mappings and the `mix` and `diffusetransmission`
//! materials against pbrt-v4 itself: each scene of `tests/data/pbrt_v4/` named `tex_*`,
//! `mix_*`, `difftrans_*` was rendered once by pbrt-v4 (the command is in
//! `tests/data/pbrt_v4/README_textures.md`); rayfarm renders the same file at the
//! file's 64 spp and must agree in the mean (1%, grey albedos: pbrt-v4's spectral
//! upsampling of a grey is exact) and in every cell of an 8 × 8 grid (the pattern is
//! where pbrt-v4 puts it; the tolerance is the cells' noise plus 3%).

use std::path::{Path, PathBuf};

use rayfarm_core::image::{RgbImage, read_exr_rgb};
use rayfarm_core::parse::parse_pbrt_file;
use rayfarm_core::render::render_film;
use rayfarm_core::{Bucket, SampleRange, Scene};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/pbrt_v4")
        .join(name)
}

/// rayfarm's render of `name.pbrt` and pbrt-v4's reference `name.exr`.
fn render_and_reference(name: &str) -> (RgbImage, RgbImage) {
    let parsed = parse_pbrt_file(&data(&format!("{name}.pbrt"))).unwrap_or_else(|e| panic!("{e}"));
    // The only one expected: the Film's `savefp16`, which is for pbrt-v4.
    let unexpected: Vec<_> = parsed
        .warnings
        .iter()
        .filter(|w| !w.contains("savefp16"))
        .collect();
    assert!(unexpected.is_empty(), "{name}: warnings {unexpected:?}");
    // Neutral greys: RGB transport equals pbrt-v4's spectral in expectation, with less
    // colour noise a sample, so the per-pixel bounds stay tight (`pbrt_spectral` tests colour).
    let mut desc = parsed.description.clone();
    desc.integrator.colour = rayfarm_core::description::ColourMode::Rgb;
    let scene = Scene::build(&desc, &parsed.assets).expect("builds");
    let (w, h) = scene.resolution();
    let film = render_film(
        &scene,
        &Bucket::tiled(w, h, 16, SampleRange::all(scene.spp())),
        2,
        &|_| {},
    );
    let reference = read_exr_rgb(&data(&format!("{name}.exr"))).expect("reference reads");
    assert_eq!((reference.width, reference.height), (w, h));
    (RgbImage::from_film(&film), reference)
}

/// Checks the means per channel within `mean_tol` (relative), each of 8 × 8 cells
/// within `cell_tol` (relative) plus 4 standard errors of the cell's mean, and the
/// mean absolute difference of the half-resolution images within `max_mad` of the
/// image's mean (what catches a noise pattern slightly off: pbrt-v4's octave ratio
/// 1.99 taken as 2 doubles it for fbm and wrinkled, and adds a third for marble).
fn compare(name: &str, mean_tol: f64, cell_tol: f64, max_mad: f64) {
    let (ours, theirs) = render_and_reference(name);
    let (a, b) = (ours.mean(), theirs.mean());
    for c in 0..3 {
        assert!(
            (a[c] / b[c] - 1.0).abs() < mean_tol,
            "{name}: mean {a:?} against pbrt-v4's {b:?}"
        );
    }
    // Pixel by pixel, at half resolution (a quarter of the noise): the mean
    // absolute difference relative to the image's mean.
    let (ha, hb) = (
        ours.box_downsample(ours.width / 2, ours.height / 2)
            .unwrap(),
        theirs
            .box_downsample(ours.width / 2, ours.height / 2)
            .unwrap(),
    );
    let mad: f64 = ha
        .data
        .iter()
        .zip(&hb.data)
        .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).abs() as f64).sum::<f64>() / 3.0)
        .sum::<f64>()
        / ha.data.len() as f64
        / (b.iter().sum::<f64>() / 3.0);
    eprintln!("{name}: mean absolute difference {mad:.5} of the mean");
    assert!(
        mad < max_mad,
        "{name}: half-resolution pixels differ by {mad:.5} of the mean on average, more than {max_mad}"
    );
    let (ca, cb) = (
        ours.box_downsample(8, 8).unwrap(),
        theirs.box_downsample(8, 8).unwrap(),
    );
    // The cells' noise: the spread of rayfarm's pixels about the cell mean over √n.
    let (cw, ch) = (ours.width / 8, ours.height / 8);
    let mut bad = Vec::new();
    for cy in 0..8 {
        for cx in 0..8 {
            let i = (cy * 8 + cx) as usize;
            for c in 0..3 {
                let mean = ca.data[i][c] as f64;
                let mut var = 0.0;
                for y in cy * ch..(cy + 1) * ch {
                    for x in cx * cw..(cx + 1) * cw {
                        let v = ours.data[(y * ours.width + x) as usize][c] as f64 - mean;
                        var += v * v;
                    }
                }
                let n = (cw * ch) as f64;
                let se = (var / (n - 1.0) / n).sqrt();
                let (x, y) = (mean, cb.data[i][c] as f64);
                if (x - y).abs() > cell_tol * y.abs() + 4.0 * se + 1e-3 {
                    bad.push(format!(
                        "cell ({cx}, {cy}) channel {c}: {x:.4} against {y:.4}"
                    ));
                }
            }
        }
    }
    assert!(bad.is_empty(), "{name}: {} cells off: {bad:#?}", bad.len());
}

#[test]
fn a_3d_checkerboard_in_the_texture_s_space_matches_pbrt() {
    compare("tex_checker3d", 0.01, 0.03, 0.008);
}

#[test]
fn a_planar_mapped_rotated_checkerboard_matches_pbrt() {
    compare("tex_planar", 0.01, 0.03, 0.008);
}

#[test]
fn fbm_noise_matches_pbrt_cell_by_cell() {
    compare("tex_fbm", 0.01, 0.03, 0.0037);
}

#[test]
fn wrinkled_noise_matches_pbrt_cell_by_cell() {
    compare("tex_wrinkled", 0.01, 0.03, 0.0037);
}

#[test]
fn marble_matches_pbrt_cell_by_cell() {
    // Marble's colours are near greys (blue up to 0.33 against 0.2): 2% for the
    // spectral round trip.
    compare("tex_marble", 0.02, 0.04, 0.0037);
}

#[test]
fn dots_lie_where_pbrt_puts_them_with_its_inside_and_outside() {
    compare("tex_dots", 0.01, 0.03, 0.008);
}

#[test]
fn a_mix_of_two_diffuse_materials_is_their_amount_weighted_mean() {
    // Each sample sees one of the two: the pixels are noisy (0.034 of the mean).
    compare("mix_diffuse", 0.01, 0.03, 0.045);
}

#[test]
fn a_diffuse_transmitter_lit_from_behind_matches_pbrt() {
    compare("difftrans_sheet", 0.01, 0.03, 0.006);
}

#[test]
fn spherical_and_cylindrical_mappings_on_a_sphere_match_pbrt() {
    // A bilerp over the sphere's spherical (s, t) about a rotated frame, mixed with
    // rings of a checkerboard in cylindrical t (a scaled, moved frame).
    compare("tex_spherical", 0.01, 0.03, 0.008);
}
