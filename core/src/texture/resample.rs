//! Resizing an image up to a power of two in each axis before its MIP pyramid is built,
//! as pbrt-v4 does: separable, each new texel a normalised Lanczos-windowed sinc (radius
//! 2, τ 2) of the 4 nearest old texels along each axis, the image read beyond its edges
//! by the texture's wrap mode, and the result clamped at 0 (the sinc's lobes can ring
//! below it).
//!
//! Pure arithmetic on linear `f32` texels (1 or 3 channels, interleaved, top row
//! first); it must not know about files or lookups.

use crate::description::WrapMode;

/// Four weights starting at an old texel, for one new texel.
struct Taps {
    first: i64,
    weight: [f32; 4],
}

fn sinc(x: f32) -> f32 {
    if x.abs() < 1e-5 {
        1.0
    } else {
        let px = std::f32::consts::PI * x;
        px.sin() / px
    }
}

fn windowed_sinc(x: f32, radius: f32, tau: f32) -> f32 {
    if x.abs() > radius {
        0.0
    } else {
        sinc(x) * sinc(x / tau)
    }
}

/// The taps of each of `new` texels resampled from `old` (`new` ≥ `old`).
fn taps(old: u32, new: u32) -> Vec<Taps> {
    let (radius, tau) = (2.0f32, 2.0f32);
    (0..new)
        .map(|i| {
            let center = (i as f32 + 0.5) * old as f32 / new as f32;
            let first = ((center - radius) + 0.5).floor() as i64;
            let mut weight = std::array::from_fn(|j| {
                windowed_sinc(first as f32 + j as f32 + 0.5 - center, radius, tau)
            });
            let inv = 1.0 / weight.iter().sum::<f32>();
            for w in &mut weight {
                *w *= inv;
            }
            Taps { first, weight }
        })
        .collect()
}

/// Index of texel `i` of an axis of `n` texels under `wrap`, `None` outside (black).
fn wrap_index(i: i64, n: u32, wrap: WrapMode) -> Option<usize> {
    let n = i64::from(n);
    match wrap {
        WrapMode::Repeat => Some(i.rem_euclid(n) as usize),
        WrapMode::Clamp => Some(i.clamp(0, n - 1) as usize),
        WrapMode::Black => (0..n).contains(&i).then_some(i as usize),
    }
}

/// `texels` (`old` = width × height, `c` channels) resized up to `new`.
pub(super) fn resize_up(
    texels: &[f32],
    old: (u32, u32),
    c: u8,
    new: (u32, u32),
    wrap: WrapMode,
) -> Vec<f32> {
    let c = c as usize;
    let (xt, yt) = (taps(old.0, new.0), taps(old.1, new.1));
    // Along x first: every old row at the new width.
    let mut rows = vec![0.0f32; new.0 as usize * old.1 as usize * c];
    for y in 0..old.1 as usize {
        for (x, t) in xt.iter().enumerate() {
            for k in 0..c {
                let mut v = 0.0f32;
                for (j, w) in t.weight.iter().enumerate() {
                    if let Some(xi) = wrap_index(t.first + j as i64, old.0, wrap) {
                        v += w * texels[(y * old.0 as usize + xi) * c + k];
                    }
                }
                rows[(y * new.0 as usize + x) * c + k] = v;
            }
        }
    }
    // Then along y.
    let mut out = vec![0.0f32; new.0 as usize * new.1 as usize * c];
    for (y, t) in yt.iter().enumerate() {
        for x in 0..new.0 as usize {
            for k in 0..c {
                let mut v = 0.0f32;
                for (j, w) in t.weight.iter().enumerate() {
                    if let Some(yi) = wrap_index(t.first + j as i64, old.1, wrap) {
                        v += w * rows[(yi * new.0 as usize + x) * c + k];
                    }
                }
                out[(y * new.0 as usize + x) * c + k] = v.max(0.0);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taps_sum_to_one_and_centre_on_the_old_texel() {
        for (old, new) in [(3u32, 4u32), (5, 8), (100, 128), (1, 2)] {
            for t in taps(old, new) {
                assert!((t.weight.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            }
        }
        // Doubling: new texel 2 (centre 1.25 in old texels) leans on old texel 1.
        let t = &taps(4, 8)[2];
        assert_eq!(t.first, -1);
        assert!(
            t.weight[2] > t.weight[1] && t.weight[2] > 0.8,
            "{:?}",
            t.weight
        );
    }

    #[test]
    fn a_constant_stays_constant_under_every_wrap_but_black() {
        let texels = vec![0.5f32; 3 * 5 * 3];
        for wrap in [WrapMode::Repeat, WrapMode::Clamp] {
            let out = resize_up(&texels, (3, 5), 3, (4, 8), wrap);
            assert_eq!(out.len(), 4 * 8 * 3);
            assert!(out.iter().all(|v| (v - 0.5).abs() < 1e-5), "{wrap:?}");
        }
        // Black: darker at the edges, where the image is read as 0 beyond them.
        let out = resize_up(&texels, (3, 5), 3, (4, 8), WrapMode::Black);
        assert!(out[0] < 0.45 && out[0] >= 0.0);
    }
}
