//! MIP maps of image textures and their footprint filters, as pbrt-v4's `MIPMap` does
//! them: `trilinear` (two levels by the footprint's widest extent, bilinear in each)
//! and `ewa` (an elliptical Gaussian over the footprint's two axes, at the two levels
//! its minor axis picks).
//!
//! Owns the pyramid ([`MipMap::build`], once per image, wrap mode and encoding at scene
//! build: a non-power-of-two image first resized up by [`super::resample`], then each
//! level the 2 × 2 box average of the one below) and the lookups given a point and
//! its footprint in image space (`s` right, `t` down, the derivatives as the texture's
//! mapping found them). It must not know where a footprint comes from (that is
//! [`crate::differentials`]'), nor about mappings.
//!
//! Where it differs from pbrt-v4: levels stay linear `f32` (pbrt-v4 stores them back
//! in the file's pixel format, so an 8-bit image's coarser levels are rounded to 8 bits
//! again); the base level of a power-of-two 8-bit image too (4 bytes a channel instead
//! of 1, what [`MipMap::bytes`] reports).

use std::sync::LazyLock;

use glam::Vec2;

use super::image::ImageMap;
use crate::description::{Rgb, TexelFilter, WrapMode};

/// Largest eccentricity an EWA lookup honours: a `maxanisotropy` beyond it (pbrt-v4
/// takes any) would let one lookup read a whole row of a large image.
pub const MAX_ANISOTROPY: f32 = 64.0;

/// Entries of the EWA filter's weight table.
pub const EWA_LUT_SIZE: usize = 128;

/// pbrt-v4's EWA weights: a Gaussian of falloff 2 in the squared radius, shifted to
/// reach 0 at the ellipse's edge, tabulated at r² = i / 127.
pub static EWA_WEIGHTS: LazyLock<[f32; EWA_LUT_SIZE]> = LazyLock::new(|| {
    let alpha = 2.0f64;
    std::array::from_fn(|i| {
        let r2 = i as f64 / (EWA_LUT_SIZE - 1) as f64;
        ((-alpha * r2).exp() - (-alpha).exp()) as f32
    })
});

/// The weight of a texel at squared ellipse radius `r2` (in [0, 1)).
#[inline]
pub(super) fn ewa_weight(r2: f32) -> f32 {
    let i = ((r2 * EWA_LUT_SIZE as f32) as usize).min(EWA_LUT_SIZE - 1);
    EWA_WEIGHTS[i]
}

/// An image's MIP pyramid: level 0 the finest, each next one half as wide and high
/// (at least 1), the last 1 × 1.
#[derive(Clone, Debug)]
pub struct MipMap {
    levels: Vec<ImageMap>,
    wrap: WrapMode,
}

impl MipMap {
    /// The pyramid of `image` under `wrap` (which the resizing reads beyond the edges by).
    pub fn build(image: &ImageMap, wrap: WrapMode) -> Self {
        let (w, h, c) = image.size();
        let texels = image.linear_texels();
        let (pw, ph) = (w.next_power_of_two(), h.next_power_of_two());
        let (mut w, mut h, mut texels) = if (pw, ph) == (w, h) {
            (w, h, texels)
        } else {
            (
                pw,
                ph,
                super::resample::resize_up(&texels, (w, h), c, (pw, ph), wrap),
            )
        };
        let n = 1 + w.max(h).ilog2() as usize;
        let mut levels = Vec::with_capacity(n);
        for _ in 1..n {
            let next = halve(&texels, w, h, c);
            let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
            levels.push(ImageMap::from_linear(w, h, c, texels));
            (w, h, texels) = (nw, nh, next);
        }
        levels.push(ImageMap::from_linear(w, h, c, texels));
        Self { levels, wrap }
    }

    /// How many levels.
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// Width and height of level `i`.
    pub fn level_size(&self, i: usize) -> (u32, u32) {
        let (w, h, _) = self.levels[i].size();
        (w, h)
    }

    /// Level `i` itself.
    pub fn level(&self, i: usize) -> &ImageMap {
        &self.levels[i]
    }

    /// Bytes its texels take.
    pub fn bytes(&self) -> u64 {
        self.levels
            .iter()
            .map(|l| {
                let (w, h, c) = l.size();
                4 * u64::from(w) * u64::from(h) * u64::from(c)
            })
            .sum()
    }

    /// Bytes the pyramid of a `width × height` image of `channels` channels takes:
    /// what [`MipMap::build`] will allocate, from an image's header.
    pub fn bytes_for(width: u32, height: u32, channels: u8) -> u64 {
        let (mut w, mut h) = (
            u64::from(width.next_power_of_two()),
            u64::from(height.next_power_of_two()),
        );
        let mut texels = w * h;
        while w > 1 || h > 1 {
            (w, h) = ((w / 2).max(1), (h / 2).max(1));
            texels += w * h;
        }
        4 * texels * u64::from(channels)
    }

    /// The filtered value about image-space `st` with the footprint's derivatives
    /// `dst0` = (∂s/∂x, ∂t/∂x) and `dst1` = (∂s/∂y, ∂t/∂y), by `filter`
    /// (`Point` and `Bilinear` at the level the footprint picks, as pbrt-v4's).
    pub fn filter(&self, st: Vec2, dst0: Vec2, dst1: Vec2, filter: TexelFilter) -> Rgb {
        if let TexelFilter::Ewa { max_anisotropy } = filter {
            return self.ewa(st, dst0, dst1, max_anisotropy);
        }
        let width = 2.0
            * dst0
                .x
                .abs()
                .max(dst0.y.abs())
                .max(dst1.x.abs())
                .max(dst1.y.abs());
        let top = self.levels.len() - 1;
        let level = top as f32 + width.max(1e-8).log2();
        if level >= top as f32 {
            return self.levels[top].texel_at(0, 0, self.wrap);
        }
        let il = level.floor().max(0.0) as usize;
        match filter {
            TexelFilter::Point => self.levels[il].lookup(st.x, st.y, filter, self.wrap),
            // pbrt-v4 blends with the next level only from level 1 on.
            TexelFilter::Trilinear if il > 0 => {
                let d = level - il as f32;
                self.bilerp(il, st) * (1.0 - d) + self.bilerp(il + 1, st) * d
            }
            _ => self.bilerp(il, st),
        }
    }

    fn bilerp(&self, level: usize, st: Vec2) -> Rgb {
        self.levels[level].lookup(st.x, st.y, TexelFilter::Bilinear, self.wrap)
    }

    /// pbrt-v4's EWA: the longer axis kept, the shorter one lengthened until the
    /// eccentricity is at most `max_anisotropy` (held in [1, [`MAX_ANISOTROPY`]]: the
    /// ellipse spans about that many texels, each read per lookup); the level by the
    /// shorter one.
    fn ewa(&self, st: Vec2, mut dst0: Vec2, mut dst1: Vec2, max_anisotropy: f32) -> Rgb {
        // `max` first: a NaN reads as 1.
        #[allow(clippy::manual_clamp)]
        let max_anisotropy = max_anisotropy.max(1.0).min(MAX_ANISOTROPY);
        if dst0.length_squared() < dst1.length_squared() {
            std::mem::swap(&mut dst0, &mut dst1);
        }
        let longer = dst0.length();
        let mut shorter = dst1.length();
        if shorter * max_anisotropy < longer && shorter > 0.0 {
            let scale = longer / (shorter * max_anisotropy);
            dst1 *= scale;
            shorter *= scale;
        }
        if shorter == 0.0 {
            return self.bilerp(0, st);
        }
        let lod = (self.levels.len() as f32 - 1.0 + shorter.log2()).max(0.0);
        let il = lod.floor();
        let d = lod - il;
        let il = il as usize;
        self.ewa_level(il, st, dst0, dst1) * (1.0 - d) + self.ewa_level(il + 1, st, dst0, dst1) * d
    }

    /// The Gaussian-weighted mean of level `level`'s texels inside the ellipse of axes
    /// `dst0` and `dst1` about `st`.
    fn ewa_level(&self, level: usize, st: Vec2, dst0: Vec2, dst1: Vec2) -> Rgb {
        let Some(map) = self.levels.get(level) else {
            return self.levels[self.levels.len() - 1].texel_at(0, 0, self.wrap);
        };
        let (w, h, _) = map.size();
        let scale = Vec2::new(w as f32, h as f32);
        let (s, t) = (st.x * scale.x - 0.5, st.y * scale.y - 0.5);
        let (d0, d1) = (dst0 * scale, dst1 * scale);
        // The implicit ellipse A s² + B s t + C t² = 1, one texel wider each way so that
        // even a tiny footprint covers a texel.
        let mut a = d0.y * d0.y + d1.y * d1.y + 1.0;
        let mut b = -2.0 * (d0.x * d0.y + d1.x * d1.y);
        let mut c = d0.x * d0.x + d1.x * d1.x + 1.0;
        let inv_f = 1.0 / (a * c - b * b * 0.25);
        a *= inv_f;
        b *= inv_f;
        c *= inv_f;
        // Its bounding box.
        let det = -b * b + 4.0 * a * c;
        let inv_det = 1.0 / det;
        let (us, vs) = ((det * c).max(0.0).sqrt(), (a * det).max(0.0).sqrt());
        // A footprint wider than 2^20 texels is refused by the level choice; the bounds
        // keep a degenerate one (NaN, infinity) from looping for ever.
        const FAR: f32 = (1 << 24) as f32;
        let bound = |x: f32| x.clamp(-FAR, FAR) as i64;
        let (s0, s1) = (
            bound((s - 2.0 * inv_det * us).ceil()),
            bound((s + 2.0 * inv_det * us).floor()),
        );
        let (t0, t1) = (
            bound((t - 2.0 * inv_det * vs).ceil()),
            bound((t + 2.0 * inv_det * vs).floor()),
        );
        let mut sum = Rgb::ZERO;
        let mut weights = 0.0f32;
        for it in t0..=t1 {
            let tt = it as f32 - t;
            for is in s0..=s1 {
                let ss = is as f32 - s;
                let r2 = a * ss * ss + b * ss * tt + c * tt * tt;
                if r2 < 1.0 {
                    let wgt = ewa_weight(r2);
                    sum += map.texel_at(is, it, self.wrap) * wgt;
                    weights += wgt;
                }
            }
        }
        if weights > 0.0 {
            sum / weights
        } else {
            self.bilerp(level, st)
        }
    }
}

/// The next level of a power-of-two level: each texel the mean of the 2 × 2 below it
/// (a 1-texel-wide axis read twice, as pbrt-v4 does).
fn halve(texels: &[f32], w: u32, h: u32, c: u8) -> Vec<f32> {
    let (w, h, c) = (w as usize, h as usize, c as usize);
    let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
    let mut out = Vec::with_capacity(nw * nh * c);
    let at = |x: usize, y: usize, k: usize| texels[(y.min(h - 1) * w + x.min(w - 1)) * c + k];
    for y in 0..nh {
        for x in 0..nw {
            for k in 0..c {
                let (x0, y0) = (2 * x, 2 * y);
                out.push(
                    (at(x0, y0, k) + at(x0 + 1, y0, k) + at(x0, y0 + 1, k) + at(x0 + 1, y0 + 1, k))
                        * 0.25,
                );
            }
        }
    }
    out
}

#[cfg(test)]
mod tests;
