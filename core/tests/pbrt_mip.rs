//! MIP-mapped image texture filtering against pbrt-v4 itself: `mip_trilinear` and
//! `mip_ewa` in `tests/data/pbrt_v4/` are a strongly minified checker image (96 × 96,
//! not a power of two) on a plane seen at a grazing angle, each rendered once by pbrt-v4
//! at 1024 spp and as the mean of 1024 renders at 1 spp (seeds 0 to 1023; the commands
//! are in `tests/data/pbrt_v4/README.md`). rayfarm renders them at 64 spp, where both
//! scale the footprint by pbrt-v4's floor of 1/8 as at 1024, and must agree in the mean
//! (1% per channel); and as the mean of 64 renders at 1 spp, where the footprint is a
//! whole pixel and the filters differ most, and must agree pixel by pixel within both
//! noises (mean z² about 1) while the other filters must not. At 1 spp, one render with
//! EWA or trilinear filtering is closer to the converged image than one with bilinear
//! lookups, whose single texel per sample aliases: what filtering buys.

mod pbrt_support;

use rayfarm_core::image::{RgbImage, read_exr_rgb};
use rayfarm_core::parse::parse_pbrt_file;
use rayfarm_core::render::{Overrides, render_film};
use rayfarm_core::texture::{ImageFile, ImageFormat, Texels};
use rayfarm_core::{Bucket, SampleRange, Scene};

use pbrt_support::data_dir;

fn check(name: &str) {
    let r = pbrt_support::reported(name, 64, 1024, None, &[]);
    // Only the mean: the noise model of `compare` takes pbrt-v4's as ours scaled, and
    // ours is 0 on the white sky where pbrt-v4's spectral sampling is not (mean z² 6,
    // nearly all of it there). Pixel by pixel: the next test, with both noises measured.
    assert!(r.max_bias() < 0.01, "{name}: bias {:?}", r.bias);
}

#[test]
fn trilinear_filtering_matches_pbrt() {
    check("mip_trilinear");
}

#[test]
fn ewa_filtering_matches_pbrt() {
    check("mip_ewa");
}

/// RMS difference over pixels and channels between `name.pbrt` rendered at `spp` and
/// the image `reference`.
fn rms_against(name: &str, spp: u32, reference: &RgbImage) -> f64 {
    let parsed =
        parse_pbrt_file(&data_dir().join(format!("{name}.pbrt"))).unwrap_or_else(|e| panic!("{e}"));
    let mut desc = parsed.description.clone();
    Overrides {
        // Neutral greys, compared at 1 spp: RGB transport (no colour noise a sample).
        colour: Some(rayfarm_core::description::ColourMode::Rgb),
        spp: Some(spp),
        ..Default::default()
    }
    .apply(&mut desc)
    .expect("overrides apply");
    let scene = Scene::build(&desc, &parsed.assets).expect("scene builds");
    let (w, h) = scene.resolution();
    let film = render_film(
        &scene,
        &Bucket::tiled(w, h, 8, SampleRange::all(scene.spp())),
        2,
        &|_| {},
    );
    let ours = RgbImage::from_film(&film);
    let sum: f64 = ours
        .data
        .iter()
        .zip(&reference.data)
        .map(|(a, b)| (0..3).map(|c| f64::from(a[c] - b[c]).powi(2)).sum::<f64>())
        .sum();
    (sum / (3 * ours.data.len()) as f64).sqrt()
}

#[test]
fn at_one_sample_ewa_is_closer_to_the_converged_image_than_bilinear() {
    let reference = read_exr_rgb(&data_dir().join("mip_ewa.exr")).expect("reference reads");
    let ewa = rms_against("mip_ewa", 1, &reference);
    let trilinear = rms_against("mip_trilinear", 1, &reference);
    let bilinear = rms_against("mip_bilinear", 1, &reference);
    let bilinear_16 = rms_against("mip_bilinear", 16, &reference);
    eprintln!(
        "RMS against pbrt-v4's ewa at 1024 spp: ewa 1 spp {ewa:.4}, trilinear 1 spp {trilinear:.4}, bilinear 1 spp {bilinear:.4}, bilinear 16 spp {bilinear_16:.4}"
    );
    // Measured: 0.124 and 0.116 against 0.167 (bilinear at 16 spp: 0.045). Most of what
    // is left at 1 spp is the lighting's sampling noise, the same for all three.
    assert!(
        ewa < 0.85 * bilinear,
        "ewa {ewa} against bilinear {bilinear}"
    );
    assert!(
        trilinear < 0.85 * bilinear,
        "trilinear {trilinear} against bilinear {bilinear}"
    );
}

/// Pixel means and the variances of those means over `seeds` renders of `name.pbrt`
/// at 1 spp (pbrt-v4's largest footprint scale, 1), one seed each.
fn one_spp_means(name: &str, seeds: u64) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let parsed =
        parse_pbrt_file(&data_dir().join(format!("{name}.pbrt"))).unwrap_or_else(|e| panic!("{e}"));
    let (mut sum, mut sum2) = (Vec::new(), Vec::new());
    for seed in 0..seeds {
        let mut desc = parsed.description.clone();
        Overrides {
            // Neutral greys, compared at 1 spp: RGB transport (no colour noise a sample).
            colour: Some(rayfarm_core::description::ColourMode::Rgb),
            spp: Some(1),
            seed: Some(seed),
            ..Default::default()
        }
        .apply(&mut desc)
        .expect("overrides apply");
        let scene = Scene::build(&desc, &parsed.assets).expect("scene builds");
        let (w, h) = scene.resolution();
        let film = render_film(
            &scene,
            &Bucket::tiled(w, h, 8, SampleRange::all(1)),
            2,
            &|_| {},
        );
        let img = RgbImage::from_film(&film);
        sum.resize(img.data.len(), [0.0; 3]);
        sum2.resize(img.data.len(), [0.0; 3]);
        for (i, px) in img.data.iter().enumerate() {
            for c in 0..3 {
                sum[i][c] += f64::from(px[c]);
                sum2[i][c] += f64::from(px[c]).powi(2);
            }
        }
    }
    let n = seeds as f64;
    let mean: Vec<[f64; 3]> = sum.iter().map(|s| s.map(|v| v / n)).collect();
    let var = sum2
        .iter()
        .zip(&mean)
        .map(|(s2, m)| [0, 1, 2].map(|c| (s2[c] / n - m[c] * m[c]).max(0.0) / (n - 1.0)))
        .collect();
    (mean, var)
}

/// pbrt-v4's mean of 1024 renders at 1 spp (`NAME_1spp.pfm`, top row first once read),
/// or (`NAME_1spp_var.pfm`) the variance of that mean.
fn pbrt_one_spp(file: &str) -> Vec<[f64; 3]> {
    let bytes = std::fs::read(data_dir().join(format!("{file}.pfm"))).unwrap();
    let file = ImageFile {
        format: ImageFormat::Pfm,
        bytes,
    };
    let data = file.decode().expect("reference decodes").data;
    let Texels::F32(v) = data.texels else {
        panic!("float texels expected")
    };
    v.chunks(3)
        .map(|c| [0, 1, 2].map(|k| f64::from(c[k])))
        .collect()
}

/// Relative bias per channel and mean z² of rayfarm's `ours` against pbrt-v4's
/// `NAME_1spp.pfm`, each with its own variance (pbrt-v4's spectral sampling makes even
/// its white sky noisy).
fn against_one_spp(ours: &(Vec<[f64; 3]>, Vec<[f64; 3]>), reference: &str) -> ([f64; 3], f64) {
    let theirs = pbrt_one_spp(&format!("{reference}_1spp"));
    let their_var = pbrt_one_spp(&format!("{reference}_1spp_var"));
    let (mean, var) = ours;
    assert_eq!(mean.len(), theirs.len());
    let m = |img: &[[f64; 3]], c: usize| img.iter().map(|p| p[c]).sum::<f64>() / img.len() as f64;
    let bias = [0, 1, 2].map(|c| m(mean, c) / m(&theirs, c) - 1.0);
    let (mut z2, mut n) = (0.0, 0usize);
    for (((a, v), b), bv) in mean.iter().zip(var).zip(&theirs).zip(&their_var) {
        for c in 0..3 {
            let sigma2 = v[c] + bv[c] + (pbrt_support::SYSTEMATIC * b[c]).powi(2);
            if sigma2 > 0.0 {
                z2 += (a[c] - b[c]).powi(2) / sigma2;
                n += 1;
            }
        }
    }
    (bias, z2 / n as f64)
}

#[test]
fn at_a_whole_pixel_s_footprint_each_filter_matches_pbrt_s_and_not_the_others() {
    // 1 spp: the footprint unscaled, where the filters differ most. Averaged over
    // seeds: rayfarm 64 renders, pbrt-v4 1024 (README.md).
    let ewa = one_spp_means("mip_ewa", 64);
    let trilinear = one_spp_means("mip_trilinear", 64);
    let bilinear = one_spp_means("mip_bilinear", 64);
    let mut figures = Vec::new();
    for (label, ours, reference) in [
        ("ewa", &ewa, "mip_ewa"),
        ("trilinear", &trilinear, "mip_trilinear"),
        ("trilinear vs pbrt ewa", &trilinear, "mip_ewa"),
        ("ewa vs pbrt trilinear", &ewa, "mip_trilinear"),
        ("bilinear vs pbrt ewa", &bilinear, "mip_ewa"),
    ] {
        let (bias, z2) = against_one_spp(ours, reference);
        eprintln!("1 spp, {label}: bias {bias:?}, mean z² {z2:.3}");
        figures.push((bias, z2));
    }
    for (bias, z2) in &figures[..2] {
        assert!(bias.iter().all(|b| b.abs() < 0.01), "{bias:?}");
        assert!(*z2 < 1.5, "mean z² {z2}");
    }
    // The test tells the filters apart.
    for (_, z2) in &figures[2..] {
        assert!(
            *z2 > 2.0 * figures[0].1.max(figures[1].1),
            "mean z² {z2}: {figures:?}"
        );
    }
}
