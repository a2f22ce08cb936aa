//! Samplers against pbrt-v4 itself: each `sampler_*.pbrt` of `core/tests/data/pbrt_v4/`
//! (a diffuse sphere on a grey floor under a grey sky and a distant light, 32 × 32) names
//! one of pbrt-v4's samplers with its parameters; rayfarm renders it with that sampler at
//! 64 spp and must give pbrt-v4's mean (1%) and differ per pixel by noise only. The image
//! does not depend on the sampler in expectation: this checks that each sequence, as the
//! camera and the path use its dimensions, is unbiased in a render (`sampler::sequences`'
//! unit tests check what each promises beyond that: its strata and its convergence).

use rayfarm_core::description::ColourMode;

mod pbrt_support;

/// pbrt-v4's samples per pixel in these references.
const PBRT_SPP: u32 = 1024;

/// Squared per-pixel error over its estimated variance that noise stays under: QMC errors
/// fall below their variance estimates (measured 0.16–0.24 at 64 spp).
fn check(name: &str) {
    // Grey: RGB transport equals pbrt-v4's spectral in expectation, with less noise.
    check_in(name, ColourMode::Rgb, 0.5);
}

fn check_in(name: &str, colour: ColourMode, z2_bound: f64) {
    let r = pbrt_support::reported(name, 64, PBRT_SPP, Some(colour), &["blue-noise"]);
    assert!(r.max_bias() < 0.01, "{name}: mean off by {:+.4?}", r.bias);
    assert!(r.mean_z2 < z2_bound, "{name}: mean z² {}", r.mean_z2);
    assert!(r.outliers < 0.01, "{name}: {} beyond 4σ", r.outliers);
}

#[test]
fn halton_with_permuted_digits() {
    check("sampler_halton");
}

#[test]
fn halton_owen_scrambled() {
    check("sampler_halton_owen");
}

#[test]
fn pmj02bn() {
    check("sampler_pmj02bn");
}

#[test]
fn stratified_jittered() {
    check("sampler_stratified");
}

#[test]
fn independent() {
    // pbrt-v4's wavelengths, drawn independently too, add their own noise to a grey
    // (its QMC samplers stratify them away): rayfarm's spectral transport carries the
    // same, which the comparison's noise model assumes (RGB transport: mean z² 2.6).
    check_in("sampler_independent", ColourMode::Spectral, 1.5);
}

#[test]
fn paddedsobol_with_permuted_digits() {
    check("sampler_paddedsobol");
}

#[test]
fn zsobol_owen_scrambled() {
    check("sampler_zsobol_owen");
}
