//! An area light's emission image (`AreaLightSource "diffuse" "string filename"`), as
//! pbrt-v4's `DiffuseAreaLight` reads it: the surface's (u, 1 − v) looked up bilinearly,
//! clamped at the edges, each texel's linear RGB upsampled as an illuminant in spectral
//! transport.
//!
//! Owns the texels and their lookup. It must not know shapes or hits: the scene's light
//! cutouts ([`crate::surface::alpha`]) find the uv and call it.

use glam::Vec2;

use crate::description::Rgb;

/// The texels of an emission image.
#[derive(Clone, Debug)]
pub struct EmitterImage {
    width: u32,
    height: u32,
    /// Linear RGB, row-major from the top, negative values clamped to 0.
    texels: Vec<Rgb>,
    mean_luminance: f32,
}

impl EmitterImage {
    /// `width × height` texels.
    pub fn new(width: u32, height: u32, texels: Vec<Rgb>) -> Result<Self, String> {
        if width == 0 || height == 0 || texels.len() != (width * height) as usize {
            return Err(format!(
                "area light image: {} texels for {width}×{height}",
                texels.len()
            ));
        }
        let texels: Vec<Rgb> = texels.iter().map(|t| t.max(Rgb::ZERO)).collect();
        let lum = |c: &Rgb| (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z) as f64;
        let mean_luminance = (texels.iter().map(lum).sum::<f64>() / texels.len() as f64) as f32;
        Ok(Self {
            width,
            height,
            texels,
            mean_luminance,
        })
    }

    /// The mean texel luminance (what `power` normalises by).
    pub fn mean_luminance(&self) -> f32 {
        self.mean_luminance
    }

    fn at(&self, x: i64, y: i64) -> Rgb {
        let x = x.clamp(0, self.width as i64 - 1) as usize;
        let y = y.clamp(0, self.height as i64 - 1) as usize;
        self.texels[y * self.width as usize + x]
    }

    /// The emission at the surface's `uv`: the image at (u, 1 − v), bilinearly.
    pub fn lookup(&self, uv: Vec2) -> Rgb {
        let x = uv.x * self.width as f32 - 0.5;
        let y = (1.0 - uv.y) * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (dx, dy) = (x - x0, y - y0);
        let (xi, yi) = (x0 as i64, y0 as i64);
        (self.at(xi, yi) * (1.0 - dx) + self.at(xi + 1, yi) * dx) * (1.0 - dy)
            + (self.at(xi, yi + 1) * (1.0 - dx) + self.at(xi + 1, yi + 1) * dx) * dy
    }

    /// Bytes held (memory estimates).
    pub fn bytes(&self) -> usize {
        self.texels.len() * 12
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookups_are_bilinear_flipped_in_v_and_clamped() {
        // 2 × 1: red left, blue right.
        let img = EmitterImage::new(2, 1, vec![Rgb::X, Rgb::Z]).unwrap();
        assert_eq!(img.lookup(Vec2::new(0.25, 0.5)), Rgb::X);
        assert_eq!(img.lookup(Vec2::new(0.0, 0.0)), Rgb::X);
        assert_eq!(img.lookup(Vec2::new(0.75, 1.0)), Rgb::Z);
        let mid = img.lookup(Vec2::new(0.5, 0.3));
        assert!((mid - Rgb::new(0.5, 0.0, 0.5)).abs().max_element() < 1e-6);
        // 1 × 2: the image's top row is v = 1.
        let img = EmitterImage::new(1, 2, vec![Rgb::X, Rgb::Z]).unwrap();
        assert_eq!(img.lookup(Vec2::new(0.5, 0.9)), Rgb::X);
        assert_eq!(img.lookup(Vec2::new(0.5, 0.1)), Rgb::Z);
    }
}
