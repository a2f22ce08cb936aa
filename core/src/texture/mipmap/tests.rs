use glam::Vec2;

use super::*;
use crate::description::{ColorEncoding, TexelFilter, WrapMode};
use crate::texture::{ImageData, Texels};

fn grey(width: u32, height: u32, f: impl Fn(u32, u32) -> f32) -> ImageMap {
    let texels = (0..height)
        .flat_map(|y| (0..width).map(move |x| (x, y)))
        .map(|(x, y)| f(x, y))
        .collect();
    let data = ImageData {
        width,
        height,
        channels: 1,
        texels: Texels::F32(texels),
    };
    data.check().unwrap();
    ImageMap::build(&data, ColorEncoding::Linear)
}

fn mean(m: &ImageMap) -> f64 {
    let (w, h, _) = m.size();
    let t = m.linear_texels();
    t.iter().map(|&v| f64::from(v)).sum::<f64>() / f64::from(w * h)
}

#[test]
fn levels_halve_to_one_texel_and_non_powers_of_two_round_up_first() {
    let m = MipMap::build(&grey(8, 2, |_, _| 1.0), WrapMode::Repeat);
    let sizes: Vec<_> = (0..m.levels()).map(|i| m.level_size(i)).collect();
    assert_eq!(sizes, [(8, 2), (4, 1), (2, 1), (1, 1)]);
    // pbrt-v4 resizes 5 × 3 up to 8 × 4 before halving.
    let m = MipMap::build(&grey(5, 3, |x, y| (x + y) as f32), WrapMode::Clamp);
    let sizes: Vec<_> = (0..m.levels()).map(|i| m.level_size(i)).collect();
    assert_eq!(sizes, [(8, 4), (4, 2), (2, 1), (1, 1)]);
    assert_eq!(m.bytes(), MipMap::bytes_for(5, 3, 1));
    assert_eq!(MipMap::bytes_for(5, 3, 3), 4 * 3 * (32 + 8 + 2 + 1));
}

#[test]
fn every_level_keeps_the_mean() {
    // A power of two: the box filter keeps the mean exactly (up to rounding).
    let checker = |x: u32, y: u32| {
        if (x / 3 + y / 2).is_multiple_of(2) {
            0.9
        } else {
            0.1
        }
    };
    let m = MipMap::build(&grey(64, 16, checker), WrapMode::Repeat);
    let m0 = mean(m.level(0));
    for i in 0..m.levels() {
        assert!((mean(m.level(i)) - m0).abs() < 1e-5, "level {i}");
    }
    // Not a power of two: the resized base keeps it within the resampling's ringing
    // (repeat wrap, so no edge darkens), and the levels above keep the base's.
    let base = grey(37, 23, checker);
    let m = MipMap::build(&base, WrapMode::Repeat);
    let (b, r) = (mean(&base), mean(m.level(0)));
    assert!((r / b - 1.0).abs() < 0.01, "{b} resized to {r}");
    let top = mean(m.level(m.levels() - 1));
    assert!((top - r).abs() < 1e-4, "{r} {top}");
}

#[test]
fn ewa_weights_are_pbrt_s_gaussian() {
    // pbrt-v4's table: 1 − e⁻² at the centre, 0 at the edge, e^{−2·r²} − e⁻² between.
    assert!((EWA_WEIGHTS[0] - 0.864_664_7).abs() < 1e-6);
    assert!((EWA_WEIGHTS[1] - 0.849_040_03).abs() < 1e-6);
    assert!((EWA_WEIGHTS[64] - 0.229_658_86).abs() < 1e-6);
    assert_eq!(EWA_WEIGHTS[EWA_LUT_SIZE - 1], 0.0);
    assert!(EWA_WEIGHTS.windows(2).all(|w| w[1] < w[0]));
    // Indexed by ⌊r² · 128⌋ as pbrt-v4 does.
    assert_eq!(ewa_weight(0.5), EWA_WEIGHTS[64]);
    assert_eq!(ewa_weight(0.999), EWA_WEIGHTS[127]);
}

#[test]
fn filters_of_a_constant_are_the_constant_and_wide_ones_the_mean() {
    let m = MipMap::build(&grey(32, 32, |_, _| 0.3), WrapMode::Repeat);
    let st = Vec2::new(0.3, 0.6);
    for (d0, d1) in [
        (Vec2::new(0.01, 0.0), Vec2::new(0.0, 0.01)),
        (Vec2::new(0.2, 0.05), Vec2::new(-0.01, 0.02)),
        (Vec2::new(0.0, 0.0), Vec2::new(0.0, 0.0)),
    ] {
        for f in [
            TexelFilter::Trilinear,
            TexelFilter::Ewa {
                max_anisotropy: 8.0,
            },
        ] {
            let v = m.filter(st, d0, d1, f);
            assert!((v.x - 0.3).abs() < 1e-5, "{f:?} {d0} {d1}: {v}");
        }
    }
    // A footprint as wide as the image reads the mean.
    let checker = |x: u32, y: u32| if (x + y).is_multiple_of(2) { 1.0 } else { 0.0 };
    let m = MipMap::build(&grey(32, 32, checker), WrapMode::Repeat);
    let wide = Vec2::new(1.0, 0.0);
    let v = m.filter(st, wide, Vec2::new(0.0, 1.0), TexelFilter::Trilinear);
    assert!((v.x - 0.5).abs() < 1e-6, "{v}");
    // EWA over many texels of a fine checker: near the mean; a point footprint: a texel.
    let v = m.filter(
        st,
        Vec2::new(0.1, 0.0),
        Vec2::new(0.0, 0.1),
        TexelFilter::Ewa {
            max_anisotropy: 8.0,
        },
    );
    assert!((v.x - 0.5).abs() < 0.02, "{v}");
    let v = m.filter(
        Vec2::new(0.5 / 32.0, 0.5 / 32.0),
        Vec2::ZERO,
        Vec2::ZERO,
        TexelFilter::Trilinear,
    );
    assert_eq!(v.x, 1.0);
}

#[test]
fn ewa_filters_along_the_footprint_only() {
    // Stripes along t (constant down a column): a footprint long in t and short in s
    // keeps them; the same footprint turned to run across them averages them out.
    let stripes = |x: u32, _| if (x / 4).is_multiple_of(2) { 1.0 } else { 0.0 };
    let m = MipMap::build(&grey(64, 64, stripes), WrapMode::Repeat);
    let st = Vec2::new(2.0 / 64.0, 0.5);
    let f = TexelFilter::Ewa {
        max_anisotropy: 16.0,
    };
    let (short, long) = (0.3 / 64.0, 0.4);
    let along = m.filter(st, Vec2::new(0.0, long), Vec2::new(short, 0.0), f);
    let across = m.filter(st, Vec2::new(long, 0.0), Vec2::new(0.0, short), f);
    assert!(along.x > 0.9, "{along}");
    assert!((across.x - 0.5).abs() < 0.05, "{across}");
    // Trilinear picks its level by the longer axis: blurred either way.
    let tri = m.filter(
        st,
        Vec2::new(0.0, long),
        Vec2::new(short, 0.0),
        TexelFilter::Trilinear,
    );
    assert!((tri.x - 0.5).abs() < 0.05, "{tri}");
}
