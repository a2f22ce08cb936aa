//! Point lights whose intensity an image shapes, as pbrt-v4 reads them: `goniometric`
//! (an equal-area octahedral square of intensities over the sphere of directions, its
//! channels averaged to one, light space's y and z swapped so that the square's pole is
//! the light's +y) and `projection` (a slide projected through a pinhole down the light's
//! +z, of field of view `fov` on the image's shorter axis, y flipped so that the image's
//! top row lands up). Both are delta lights: light sampling reaches them, BSDF sampling
//! never; photons leave them by their images' distributions.
//!
//! Owns the lights' texels, their photon distributions, their power and their power
//! bounds for the light tree. It must not read files or trace rays: the scene builder
//! hands it decoded texels.

use std::f32::consts::PI;

use glam::{Mat3A, Vec2, Vec3A};

use super::Emission;
use super::distribution::Distribution2D;
use super::environment::{sphere_to_square, square_to_sphere};
use crate::description::Rgb;
use crate::spectrum::Channels;

fn luminance(c: Rgb) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Bytes per texel a photometric light holds (its value, its distribution's function and
/// cdf), for the worker's memory estimate.
pub const BYTES_PER_TEXEL: u64 = 12 + 8;

/// `LightSource "goniometric"`.
#[derive(Clone, Debug)]
pub struct GoniometricLight {
    /// Position (render space).
    pub position: Vec3A,
    light_from_render: Mat3A,
    render_from_light: Mat3A,
    /// `I` × `scale` (× the `power` normalisation).
    pub intensity: Emission,
    res: u32,
    /// One channel per texel (the image's channels averaged), row-major from the top.
    texels: Vec<f32>,
    mean: f32,
    distribution: Distribution2D,
}

impl GoniometricLight {
    /// The light at `position` with light space `render_from_light` (the CTM's rotation),
    /// `res × res` texels, radiant intensity `intensity` times the texel a direction reads.
    pub fn new(
        position: Vec3A,
        render_from_light: Mat3A,
        intensity: Emission,
        res: u32,
        texels: Vec<f32>,
    ) -> Result<Self, String> {
        let n = res as usize;
        if n == 0 || texels.len() != n * n {
            return Err(format!(
                "goniometric light: {} texels for a {res}×{res} square",
                texels.len()
            ));
        }
        if render_from_light.determinant() == 0.0 {
            return Err("goniometric light: its transform is singular".into());
        }
        let texels: Vec<f32> = texels.iter().map(|t| t.max(0.0)).collect();
        let mean = (texels.iter().map(|&t| t as f64).sum::<f64>() / texels.len() as f64) as f32;
        let distribution = Distribution2D::new(&texels, n, n);
        // pbrt-v4 swaps light space's y and z: the square's +z pole is the light's +y.
        let swap = Mat3A::from_cols(Vec3A::X, Vec3A::Z, Vec3A::Y);
        let render_from_light = render_from_light * swap;
        Ok(Self {
            position,
            light_from_render: render_from_light.inverse(),
            render_from_light,
            intensity,
            res,
            texels,
            mean,
            distribution,
        })
    }

    /// The mean texel: what [`GoniometricLight::new`]'s `power` normalises by.
    pub fn mean_texel(texels: &[f32]) -> f32 {
        (texels.iter().map(|&t| t.max(0.0) as f64).sum::<f64>() / texels.len().max(1) as f64) as f32
    }

    fn texel(&self, uv: Vec2) -> f32 {
        let n = self.res as usize;
        let x = ((uv.x * n as f32) as usize).min(n - 1);
        let y = ((uv.y * n as f32) as usize).min(n - 1);
        self.texels[y * n + x]
    }

    /// Radiant intensity towards the unit render-space direction `w`, in lanes `ch`.
    #[inline]
    pub fn intensity_towards(&self, w: Vec3A, ch: &Channels) -> Rgb {
        let wl = (self.light_from_render * w).normalize_or_zero();
        let t = self.texel(sphere_to_square(wl));
        if t == 0.0 {
            return Rgb::ZERO;
        }
        self.intensity.at(ch) * t
    }

    /// A photon's direction from `u` (by the image) and its RGB intensity over its pdf.
    pub fn sample_emission(&self, u: Vec2) -> Option<(Vec3A, Rgb)> {
        let (uv, pdf) = self.distribution.sample(u);
        if pdf <= 0.0 {
            return None;
        }
        let w = (self.render_from_light * square_to_sphere(uv)).normalize();
        let pdf_dir = pdf / (4.0 * PI);
        Some((w, self.intensity.rgb * (self.texel(uv) / pdf_dir)))
    }

    /// Power by luminance (the power sampler's weight).
    pub fn power(&self) -> f32 {
        4.0 * PI * luminance(self.intensity.rgb).max(0.0) * self.mean
    }

    /// The light tree's power bound.
    pub fn bound_power(&self) -> f32 {
        4.0 * PI * self.intensity.rgb.max_element().max(0.0) * self.mean
    }

    /// Bytes held (memory estimates).
    pub fn bytes(&self) -> usize {
        self.texels.len() * 4 + self.distribution.bytes()
    }
}

/// A projection's image plane: its bounds in screen space (the shorter axis spans
/// [−1, 1]), tan(fov / 2), and the area of the image on the plane z = 1.
#[derive(Clone, Copy, Debug)]
pub struct Screen {
    half: Vec2,
    tan: f32,
    /// Area of the image on the plane at distance 1 (pbrt-v4's `A`).
    pub area: f32,
}

impl Screen {
    /// For a `width × height` image and a full field of view of `fov_deg` on its shorter
    /// axis.
    pub fn new(width: u32, height: u32, fov_deg: f32) -> Self {
        let aspect = width as f32 / height as f32;
        let half = if aspect > 1.0 {
            Vec2::new(aspect, 1.0)
        } else {
            Vec2::new(1.0, 1.0 / aspect)
        };
        let tan = (fov_deg.to_radians() / 2.0).tan();
        Self {
            half,
            tan,
            area: 4.0 * tan * tan * half.x * half.y,
        }
    }

    /// Where the light-space direction `w` meets the image, in [0, 1]² from its top left,
    /// if it does.
    #[inline]
    fn uv(&self, w: Vec3A) -> Option<Vec2> {
        if w.z < 1e-3 {
            return None;
        }
        let s = Vec2::new(w.x, w.y) / (w.z * self.tan);
        if s.x.abs() > self.half.x || s.y.abs() > self.half.y {
            return None;
        }
        Some((s + self.half) / (2.0 * self.half))
    }

    /// The light-space unit direction through `uv`.
    fn direction(&self, uv: Vec2) -> Vec3A {
        let s = (uv * 2.0 - Vec2::ONE) * self.half;
        Vec3A::new(s.x * self.tan, s.y * self.tan, 1.0).normalize()
    }

    /// cos³ θ of the direction through texel (x, y)'s centre: solid angle per image area.
    pub fn cos3(&self, x: u32, y: u32, width: u32, height: u32) -> f32 {
        let uv = Vec2::new(
            (x as f32 + 0.5) / width as f32,
            (y as f32 + 0.5) / height as f32,
        );
        self.direction(uv).z.powi(3)
    }

    /// cos of the angle from the axis to the image's corner.
    fn cos_corner(&self) -> f32 {
        self.direction(Vec2::ONE).z
    }
}

/// `LightSource "projection"`.
#[derive(Clone, Debug)]
pub struct ProjectionLight {
    /// Position (render space).
    pub position: Vec3A,
    light_from_render: Mat3A,
    render_from_light: Mat3A,
    screen: Screen,
    width: u32,
    height: u32,
    /// Linear RGB × `scale` (× the `power` normalisation), row-major from the top.
    texels: Vec<Rgb>,
    distribution: Distribution2D,
}

impl ProjectionLight {
    /// The projector at `position` with light space `render_from_light`, an image of
    /// `width × height` texels already scaled.
    pub fn new(
        position: Vec3A,
        render_from_light: Mat3A,
        fov_deg: f32,
        width: u32,
        height: u32,
        texels: Vec<Rgb>,
    ) -> Result<Self, String> {
        if width == 0 || height == 0 || texels.len() != (width * height) as usize {
            return Err(format!(
                "projection light: {} texels for a {width}×{height} image",
                texels.len()
            ));
        }
        if render_from_light.determinant() == 0.0 {
            return Err("projection light: its transform is singular".into());
        }
        if !(fov_deg > 0.0 && fov_deg < 180.0) {
            return Err(format!(
                "projection light: fov {fov_deg} is not in (0, 180)"
            ));
        }
        let screen = Screen::new(width, height, fov_deg);
        let texels: Vec<Rgb> = texels.iter().map(|t| t.max(Rgb::ZERO)).collect();
        let func: Vec<f32> = texels
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let (x, y) = (i as u32 % width, i as u32 / width);
                (t.x + t.y + t.z) / 3.0 * screen.cos3(x, y, width, height)
            })
            .collect();
        let distribution = Distribution2D::new(&func, width as usize, height as usize);
        // pbrt-v4 flips light space's y: the image's top row is the light's +y.
        let flip = Mat3A::from_diagonal(glam::Vec3::new(1.0, -1.0, 1.0));
        let render_from_light = render_from_light * flip;
        Ok(Self {
            position,
            light_from_render: render_from_light.inverse(),
            render_from_light,
            screen,
            width,
            height,
            texels,
            distribution,
        })
    }

    fn texel(&self, uv: Vec2) -> Rgb {
        let x = ((uv.x * self.width as f32) as u32).min(self.width - 1);
        let y = ((uv.y * self.height as f32) as u32).min(self.height - 1);
        self.texels[(y * self.width + x) as usize]
    }

    /// Light-space axis in render space.
    pub fn axis(&self) -> Vec3A {
        (self.render_from_light * Vec3A::Z).normalize()
    }

    /// cos of the half-angle of the cone that holds the projected image.
    pub fn cos_total_width(&self) -> f32 {
        self.screen.cos_corner()
    }

    /// Radiant intensity towards the unit render-space direction `w`, in lanes `ch`
    /// (each texel's RGB upsampled as an illuminant, as pbrt-v4's).
    #[inline]
    pub fn intensity_towards(&self, w: Vec3A, ch: &Channels) -> Rgb {
        let wl = (self.light_from_render * w).normalize_or_zero();
        match self.screen.uv(wl) {
            Some(uv) => {
                let t = self.texel(uv);
                if t == Rgb::ZERO { t } else { ch.illuminant(t) }
            }
            None => Rgb::ZERO,
        }
    }

    /// A photon's direction from `u` (by the image, cos³-weighted) and its RGB
    /// intensity over its pdf.
    pub fn sample_emission(&self, u: Vec2) -> Option<(Vec3A, Rgb)> {
        let (uv, pdf) = self.distribution.sample(u);
        if pdf <= 0.0 {
            return None;
        }
        let wl = self.screen.direction(uv);
        let pdf_dir = pdf / (self.screen.area * wl.z.powi(3));
        let w = (self.render_from_light * wl).normalize();
        Some((w, self.texel(uv) / pdf_dir))
    }

    /// Power by luminance (the power sampler's weight): the image's mean of luminance ×
    /// cos³ over the plane's area.
    pub fn power(&self) -> f32 {
        let mut sum = 0.0f64;
        for (i, t) in self.texels.iter().enumerate() {
            let (x, y) = (i as u32 % self.width, i as u32 / self.width);
            sum += (luminance(*t) * self.screen.cos3(x, y, self.width, self.height)) as f64;
        }
        (self.screen.area as f64 * sum / self.texels.len() as f64) as f32
    }

    /// The light tree's power bound (pbrt-v4's: the mean of each texel's largest channel).
    pub fn bound_power(&self) -> f32 {
        let sum: f64 = self.texels.iter().map(|t| t.max_element() as f64).sum();
        (sum / self.texels.len() as f64) as f32
    }

    /// Bytes held (memory estimates).
    pub fn bytes(&self) -> usize {
        self.texels.len() * 12 + self.distribution.bytes()
    }
}

/// pbrt-v4's `power` normalisation of a projection: what an image of `texels` (linear
/// RGB, `width × height`) at field of view `fov_deg` emits by luminance per unit scale.
pub fn projection_power_unit(texels: &[Rgb], width: u32, height: u32, fov_deg: f32) -> f64 {
    let screen = Screen::new(width, height, fov_deg);
    let mut sum = 0.0f64;
    for (i, t) in texels.iter().enumerate() {
        let (x, y) = (i as u32 % width, i as u32 / width);
        sum += (luminance(*t) * screen.cos3(x, y, width, height)) as f64;
    }
    screen.area as f64 * sum / texels.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_uniform_goniometric_light_is_a_point_light() {
        let g = GoniometricLight::new(
            Vec3A::ZERO,
            Mat3A::IDENTITY,
            Emission::rgb(Rgb::splat(2.0)),
            4,
            vec![0.5; 16],
        )
        .unwrap();
        for w in [
            Vec3A::X,
            Vec3A::Y,
            -Vec3A::Z,
            Vec3A::new(1.0, 2.0, -3.0).normalize(),
        ] {
            assert_eq!(g.intensity_towards(w, &Channels::Rgb), Rgb::ONE);
        }
        assert!((g.power() - 4.0 * PI).abs() < 1e-4);
        // Photons: E[I / pdf] over directions is the power per channel.
        let n = 64;
        let mut sum = Rgb::ZERO;
        for i in 0..n * n {
            let u = Vec2::new(
                ((i % n) as f32 + 0.5) / n as f32,
                ((i / n) as f32 + 0.5) / n as f32,
            );
            sum += g.sample_emission(u).unwrap().1;
        }
        assert!((sum.x / (n * n) as f32 - 4.0 * PI).abs() < 1e-3);
    }

    #[test]
    fn a_projection_lights_its_frustum_only_and_its_photons_carry_its_power() {
        // 24 × 16 texels, brighter down the rows.
        let texels: Vec<Rgb> = (0..24 * 16)
            .map(|i| Rgb::splat(1.0 + (i / 24) as f32))
            .collect();
        let p = ProjectionLight::new(Vec3A::ZERO, Mat3A::IDENTITY, 60.0, 24, 16, texels.clone())
            .unwrap();
        assert_eq!(p.intensity_towards(-Vec3A::Z, &Channels::Rgb), Rgb::ZERO);
        assert_ne!(p.intensity_towards(Vec3A::Z, &Channels::Rgb), Rgb::ZERO);
        assert_eq!(
            p.intensity_towards(Vec3A::new(1.0, 0.0, 0.1).normalize(), &Channels::Rgb),
            Rgb::ZERO
        );
        // The top row (texels 0..3, dim) lands at light-space +y (before the flip, −y).
        let up = p.intensity_towards(Vec3A::new(0.0, 0.3, 1.0).normalize(), &Channels::Rgb);
        let down = p.intensity_towards(Vec3A::new(0.0, -0.3, 1.0).normalize(), &Channels::Rgb);
        assert!(up.x < down.x, "{up} {down}");
        let n = 128;
        let mut sum = 0.0f64;
        for i in 0..n * n {
            let u = Vec2::new(
                ((i % n) as f32 + 0.5) / n as f32,
                ((i / n) as f32 + 0.5) / n as f32,
            );
            sum += luminance(p.sample_emission(u).unwrap().1) as f64;
        }
        let power = p.power() as f64;
        // Power is a midpoint sum over texels; photons integrate cos³ within each.
        assert!(
            (sum / (n * n) as f64 - power).abs() < 2e-3 * power,
            "{sum} vs {power}"
        );
        assert!((projection_power_unit(&texels, 24, 16, 60.0) - power).abs() < 1e-4 * power);
    }
}
