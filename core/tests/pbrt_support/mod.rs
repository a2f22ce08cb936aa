//! Comparing rayfarm with pbrt-v4 on small scenes whose pbrt-v4 renders are stored in
//! `core/tests/data/pbrt_v4/` (each `NAME.pbrt` beside its `NAME.exr`; `README.md` there
//! says how they were made).
//!
//! A comparison renders the file with rayfarm at a given spp and reports the relative
//! bias of the mean per channel and how the per-pixel differences compare with the noise
//! both renders are expected to carry (rayfarm's own variance estimate per pixel, and
//! pbrt-v4's taken as rayfarm's scaled by the spp ratio: same scene, same estimator
//! family). It must not decide what is acceptable: tests state their bounds.

#![allow(dead_code)]

use std::path::PathBuf;

use rayfarm_core::image::{RgbImage, read_exr_rgb};
use rayfarm_core::parse::parse_pbrt_file;
use rayfarm_core::render::{Overrides, render_film};
use rayfarm_core::{Bucket, SampleRange, Scene};

/// Where the stored references live.
pub(crate) fn data_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/pbrt_v4"))
}

/// What one comparison found.
#[derive(Debug)]
pub(crate) struct Report {
    /// rayfarm's mean per channel.
    pub(crate) ours: [f64; 3],
    /// pbrt-v4's mean per channel.
    pub(crate) pbrt: [f64; 3],
    /// (ours − pbrt) / pbrt per channel.
    pub(crate) bias: [f64; 3],
    /// Mean over pixels and channels of (ours − pbrt)² / (σ²ours + σ²pbrt + systematic² +
    /// floor²):
    /// at most about 1 when the images differ by noise only (less with QMC samples, whose
    /// error is below their variance estimate).
    pub(crate) mean_z2: f64,
    /// Share of pixel channels whose difference exceeds 4 σ.
    pub(crate) outliers: f64,
    /// Warnings rayfarm gave while loading.
    pub(crate) warnings: Vec<String>,
}

impl Report {
    /// The largest |bias| over the channels.
    pub(crate) fn max_bias(&self) -> f64 {
        self.bias.iter().fold(0.0f64, |m, b| m.max(b.abs()))
    }
}

/// Per-pixel difference allowed beside noise, relative to pbrt-v4's value: pbrt-v4's
/// spectral round trip of a grey (sky 0.4 → spectrum → sensor → RGB) is not exact, which
/// shows where rayfarm's estimate is nearly noise-free (a smooth coat mirroring the sky).
pub(crate) const SYSTEMATIC: f64 = 0.003;

/// Per-pixel difference allowed beside noise, relative to pbrt-v4's image mean: where a
/// pixel is all but black (a corner only rare paths reach) one renderer may find none
/// of them, and a variance estimate of 0 would make any difference count without bound.
pub(crate) const FLOOR: f64 = 0.001;

/// Renders `NAME.pbrt` with rayfarm at `spp` (on `threads` threads) and compares it with
/// `NAME.exr`, rendered by pbrt-v4 at `pbrt_spp`.
pub(crate) fn compare(name: &str, spp: u32, pbrt_spp: u32, threads: usize) -> Report {
    compare_in(name, spp, pbrt_spp, threads, None)
}

/// [`compare_in`], timed and printed on stderr (the figures a test run shows), with the
/// load's warnings checked: none may remain but the Film's `savefp16` (pbrt-v4's) and
/// those containing one of `allowed`.
pub(crate) fn reported(
    name: &str,
    spp: u32,
    pbrt_spp: u32,
    colour: Option<rayfarm_core::description::ColourMode>,
    allowed: &[&str],
) -> Report {
    let start = std::time::Instant::now();
    let r = compare_in(name, spp, pbrt_spp, 2, colour);
    eprintln!(
        "{name} ({colour:?}): {:.2?}; ours {:.4?} pbrt {:.4?} bias {:+.4?} mean z² {:.3} outliers {:.4}",
        start.elapsed(),
        r.ours,
        r.pbrt,
        r.bias,
        r.mean_z2,
        r.outliers
    );
    let unexpected: Vec<_> = r
        .warnings
        .iter()
        .filter(|w| !w.contains("savefp16") && !allowed.iter().any(|a| w.contains(a)))
        .collect();
    assert!(unexpected.is_empty(), "{name}: warnings {unexpected:?}");
    r
}

/// [`compare`], with paths carrying colour as `colour` says (`None`: as the file says).
pub(crate) fn compare_in(
    name: &str,
    spp: u32,
    pbrt_spp: u32,
    threads: usize,
    colour: Option<rayfarm_core::description::ColourMode>,
) -> Report {
    let path = data_dir().join(format!("{name}.pbrt"));
    let parsed = parse_pbrt_file(&path).unwrap_or_else(|e| panic!("{e}"));
    compare_parsed(name, parsed, spp, pbrt_spp, threads, colour)
}

/// [`compare_in`] of the scene `src` (read as if it were `NAME.pbrt`, so that the files
/// it names resolve beside it) against `NAME.exr`: a variant of a stored scene.
pub(crate) fn compare_src(
    name: &str,
    src: &str,
    spp: u32,
    pbrt_spp: u32,
    colour: Option<rayfarm_core::description::ColourMode>,
) -> Report {
    let path = data_dir().join(format!("{name}.pbrt"));
    let parsed = rayfarm_core::parse::parse_pbrt_str(src, &path).unwrap_or_else(|e| panic!("{e}"));
    compare_parsed(name, parsed, spp, pbrt_spp, 2, colour)
}

fn compare_parsed(
    name: &str,
    parsed: rayfarm_core::parse::Parsed,
    spp: u32,
    pbrt_spp: u32,
    threads: usize,
    colour: Option<rayfarm_core::description::ColourMode>,
) -> Report {
    let dir = data_dir();
    let mut desc = parsed.description.clone();
    let mut warnings = parsed.warnings.clone();
    warnings.extend(
        Overrides {
            spp: Some(spp),
            colour,
            ..Default::default()
        }
        .apply(&mut desc)
        .expect("overrides apply"),
    );
    let scene = Scene::build(&desc, &parsed.assets).expect("scene builds");
    warnings.extend(scene.warnings.iter().cloned());
    let (w, h) = scene.resolution();
    let film = render_film(
        &scene,
        &Bucket::tiled(w, h, 8, SampleRange::all(scene.spp())),
        threads,
        &|_| {},
    );
    let reference = read_exr_rgb(&dir.join(format!("{name}.exr"))).expect("reference reads");
    assert_eq!(
        (reference.width, reference.height),
        (w, h),
        "{name}: sizes differ"
    );
    let ours = RgbImage::from_film(&film);
    let (ours_mean, pbrt_mean) = (ours.mean(), reference.mean());
    let bias = [0, 1, 2].map(|c| (ours_mean[c] - pbrt_mean[c]) / pbrt_mean[c]);
    let ratio = f64::from(spp) / f64::from(pbrt_spp);
    let (mut z2, mut outliers, mut n) = (0.0f64, 0usize, 0usize);
    for ((p, a), b) in film.pixels().iter().zip(&ours.data).zip(&reference.data) {
        let var = p.variance();
        for c in 0..3 {
            let sigma2 = var[c] * (1.0 + ratio)
                + (SYSTEMATIC * f64::from(b[c])).powi(2)
                + (FLOOR * pbrt_mean[c]).powi(2);
            let d = f64::from(a[c]) - f64::from(b[c]);
            if sigma2 > 0.0 {
                let z = d * d / sigma2;
                z2 += z;
                outliers += usize::from(z > 16.0);
                n += 1;
            }
        }
    }
    Report {
        ours: ours_mean,
        pbrt: pbrt_mean,
        bias,
        mean_z2: z2 / n.max(1) as f64,
        outliers: outliers as f64 / n.max(1) as f64,
        warnings,
    }
}
