//! pbrt-v4's stochastic alpha test: shapes with `alpha`, and area lights on them.
//!
//! A hit where alpha ≥ 1 counts, where alpha ≤ 0 it does not, and in between it counts
//! when a hash of the ray in [0, 1) is at most alpha, so the same ray always gets the same
//! answer (pbrt-v4 hashes the ray's origin and direction too; the bits differ, the
//! distribution does not). An area light on such a shape emits only where a hash of the
//! point passes the same test (pbrt-v4's `DiffuseAreaLight::AlphaMasked`), for emission
//! a ray meets and for light samples; a constant alpha of 0 makes a light that no ray
//! meets but that still lights the scene through its samples, weighted as a delta
//! light's, as pbrt-v4 does. Scenes without alpha pay one empty check per light sample
//! and per emitter met. It must not trace rays.

use std::sync::Arc;

use glam::Vec3A;

use crate::description::{FloatTexture, Rgb};
use crate::geometry::{HitFilter, Ray, SurfaceHit};
use crate::light::image::EmitterImage;
use crate::light::{Light, LightSample};
use crate::scene::Scene;
use crate::spectrum::Channels;
use crate::texture::{Texture, TextureCtx, eval_float};

/// Whether a hit with alpha `a` counts, given the hash `u` in [0, 1).
#[inline]
pub fn passes(a: f32, u: f32) -> bool {
    if a >= 1.0 {
        true
    } else if a <= 0.0 || a.is_nan() {
        false
    } else {
        u <= a
    }
}

/// A hash of the ray's origin and direction, uniform in [0, 1).
pub fn ray_hash(ray: &Ray) -> f32 {
    hash_words(&[
        ray.o.x.to_bits(),
        ray.o.y.to_bits(),
        ray.o.z.to_bits(),
        ray.d.x.to_bits(),
        ray.d.y.to_bits(),
        ray.d.z.to_bits(),
    ])
}

/// A hash of a point, uniform in [0, 1) (a light's emission mask).
pub fn point_hash(p: Vec3A) -> f32 {
    hash_words(&[p.x.to_bits(), p.y.to_bits(), p.z.to_bits(), 0x51ed_27a1])
}

fn hash_words(words: &[u32]) -> f32 {
    let mut h = 0x2545_f491_4f6c_dd1du64;
    for pair in words.chunks(2) {
        let w = u64::from(pair[0]) << 32 | u64::from(*pair.get(1).unwrap_or(&0));
        h = crate::sampler::mix64(h ^ w);
    }
    (h >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
}

/// The cutout test the scene's [`crate::geometry::Accel`] runs on shapes with alpha.
#[derive(Debug)]
pub struct AlphaTest {
    /// Per shape: its alpha, `None` where it has none.
    alpha: Vec<Option<FloatTexture>>,
    /// The scene's textures (image maps shared).
    textures: Vec<Texture>,
}

impl AlphaTest {
    /// The test for shapes with `alpha` (per shape) reading `textures`.
    pub fn new(alpha: Vec<Option<FloatTexture>>, textures: Vec<Texture>) -> Self {
        Self { alpha, textures }
    }
}

impl HitFilter for AlphaTest {
    fn keep(&self, ray: &Ray, hit: &SurfaceHit) -> bool {
        let Some(Some(alpha)) = self.alpha.get(hit.shape as usize) else {
            return true;
        };
        let wo = -ray.d.normalize_or_zero();
        let a = eval_float(alpha, &TextureCtx::of_hit(hit, wo), &self.textures);
        // The hash only where it decides: 0 and 1 need none.
        a >= 1.0 || (a > 0.0 && passes(a, ray_hash(ray)))
    }
}

/// The area lights on shapes with alpha or with an emission image: light indices
/// `first..first + count` are shape `shape`'s (a mesh's triangles in order).
#[derive(Clone, Debug)]
struct CutLight {
    first: u32,
    count: u32,
    shape: u32,
    alpha: Option<FloatTexture>,
    /// Constant alpha 0: no ray meets it, and it emits everywhere.
    invisible: bool,
    /// The emission image, if any.
    image: Option<Arc<EmitterImage>>,
}

/// Every area light whose shape has alpha or an emission image, by light index; empty
/// in most scenes.
#[derive(Clone, Debug, Default)]
pub struct LightCutouts {
    /// Sorted by `first`, ranges disjoint.
    lights: Vec<CutLight>,
}

impl LightCutouts {
    /// Adds shape `shape`'s lights `first..first + count`, with `alpha` and an emission
    /// `image` (at least one of them). A constant alpha of 0 masks nothing: such a light
    /// is invisible to rays but emits fully.
    pub fn add(
        &mut self,
        first: u32,
        count: u32,
        shape: u32,
        alpha: Option<FloatTexture>,
        image: Option<Arc<EmitterImage>>,
    ) {
        self.lights.push(CutLight {
            first,
            count,
            shape,
            alpha,
            invisible: alpha.and_then(|a| a.constant()).is_some_and(|a| a <= 0.0),
            image,
        });
        self.lights.sort_by_key(|l| l.first);
    }

    /// The emission image of light `index`, if it has one.
    pub fn image(&self, index: u32) -> Option<&EmitterImage> {
        self.find(index).and_then(|(l, _)| l.image.as_deref())
    }

    /// Light `index`'s shape and primitive, if it is in the table.
    pub fn shape_of(&self, index: u32) -> Option<(u32, u32)> {
        self.find(index).map(|(l, prim)| (l.shape, prim))
    }

    /// Whether there is none (the common case: nothing to check).
    pub fn is_empty(&self) -> bool {
        self.lights.is_empty()
    }

    /// Light `index`'s entry and the primitive of its shape it is, if its shape has alpha.
    fn find(&self, index: u32) -> Option<(&CutLight, u32)> {
        let at = self
            .lights
            .partition_point(|l| l.first <= index)
            .checked_sub(1)?;
        let l = &self.lights[at];
        (index < l.first + l.count).then_some((l, index - l.first))
    }
}

/// What alpha does to a light sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleCut {
    /// The point is cut away: no light from it.
    Masked,
    /// It counts as any light sample does.
    Counts,
    /// It counts, and no ray can meet this light (constant alpha 0): the sample stands
    /// alone, with no MIS against BSDF sampling.
    Alone,
}

/// Whether the emitter `hit` (on `l`'s shape) is masked there.
fn masked_at(scene: &Scene, l: &CutLight, hit: &SurfaceHit) -> bool {
    let Some(alpha) = &l.alpha else {
        return false;
    };
    if l.invisible {
        return false;
    }
    let ctx = TextureCtx::of_hit(hit, Vec3A::ZERO);
    let a = eval_float(alpha, &ctx, &scene.textures);
    !(a >= 1.0 || (a > 0.0 && passes(a, point_hash(hit.p))))
}

/// The emission `le` of `light` (not zero: the point faces the right way) where its
/// image gives it: the image at the hit's uv times the light's scale (its radiance's
/// channel, (s, s, s)), as an illuminant in spectral lanes.
fn image_emission(light: &Light, image: &EmitterImage, hit: &SurfaceHit, ch: &Channels) -> Rgb {
    let scale = match *light {
        Light::Triangle { radiance, .. }
        | Light::Sphere { radiance, .. }
        | Light::Disk { radiance, .. } => radiance.rgb.x,
        _ => 0.0,
    };
    let rgb = image.lookup(hit.uv) * scale;
    if rgb == Rgb::ZERO {
        rgb
    } else {
        ch.illuminant(rgb)
    }
}

/// Emission of `light` (index `index`) that a ray meets at `hit` towards `wo`: the
/// light's own, unless alpha masks it there.
#[inline]
pub fn emitted(
    scene: &Scene,
    light: &Light,
    index: u32,
    hit: &SurfaceHit,
    wo: Vec3A,
    ch: &Channels,
) -> Rgb {
    if !scene.light_cutouts.is_empty()
        && let Some((l, _)) = scene.light_cutouts.find(index)
    {
        if masked_at(scene, l, hit) {
            return Rgb::ZERO;
        }
        if let Some(image) = &l.image {
            let le = light.emitted(hit.n, wo, &Channels::Rgb);
            return if le == Rgb::ZERO {
                le
            } else {
                image_emission(light, image, hit, ch)
            };
        }
    }
    light.emitted(hit.n, wo, ch)
}

/// What alpha does to the sample `ls` of light `index`; an emission image sets its
/// radiance (in lanes `ch`) there.
#[inline]
pub fn light_sample(scene: &Scene, index: u32, ls: &mut LightSample, ch: &Channels) -> SampleCut {
    if scene.light_cutouts.is_empty() {
        return SampleCut::Counts;
    }
    light_sample_cut(scene, index, ls, ch)
}

#[inline(never)]
fn light_sample_cut(scene: &Scene, index: u32, ls: &mut LightSample, ch: &Channels) -> SampleCut {
    let Some((l, prim)) = scene.light_cutouts.find(index) else {
        return SampleCut::Counts;
    };
    let hit = scene.accel.hit_at(l.shape, prim, ls.p);
    if let (Some(image), Some(hit)) = (&l.image, &hit) {
        ls.li = image_emission(&scene.lights[index as usize], image, hit, ch);
        if ls.li == Rgb::ZERO {
            return SampleCut::Masked;
        }
    }
    if l.invisible {
        return SampleCut::Alone;
    }
    match hit {
        Some(hit) if masked_at(scene, l, &hit) => SampleCut::Masked,
        _ => SampleCut::Counts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_test_is_deterministic_and_passes_with_probability_alpha() {
        let ray = |i: u32| Ray {
            o: Vec3A::new(i as f32 * 0.37, 1.0, -2.0),
            d: Vec3A::new(0.1, (i as f32).sin(), 1.0),
        };
        for i in 0..100 {
            assert_eq!(ray_hash(&ray(i)), ray_hash(&ray(i)));
        }
        let n = 20000;
        for a in [0.25f32, 0.5, 0.9] {
            let kept = (0..n).filter(|&i| passes(a, ray_hash(&ray(i)))).count();
            let f = kept as f32 / n as f32;
            assert!((f - a).abs() < 0.015, "alpha {a}: {f}");
        }
        assert!(passes(1.0, 0.999) && !passes(0.0, 0.0) && !passes(f32::NAN, 0.0));
    }

    #[test]
    fn light_ranges_are_found_by_index() {
        let mut c = LightCutouts::default();
        c.add(10, 4, 3, Some(FloatTexture::Constant(0.5)), None);
        c.add(2, 1, 1, Some(FloatTexture::Texture(0)), None);
        assert!(c.find(1).is_none() && c.find(3).is_none() && c.find(14).is_none());
        assert_eq!(c.find(2).map(|(l, p)| (l.shape, p)), Some((1, 0)));
        assert_eq!(c.find(13).map(|(l, p)| (l.shape, p)), Some((3, 3)));
    }

    fn scene(shape_params: &str) -> Scene {
        let src = format!(
            "LookAt 0 0 -3  0 0 0  0 1 0\nCamera \"perspective\"\nWorldBegin
             Texture \"c\" \"float\" \"checkerboard\" \"float uscale\" 2 \"float vscale\" 2 \"float tex1\" 1 \"float tex2\" 0
             AreaLightSource \"diffuse\"
             Shape \"trianglemesh\" \"point3 P\" [ -1 -1 0  1 -1 0  1 1 0  -1 1 0 ]
               \"point2 uv\" [ 0 0  1 0  1 1  0 1 ] \"integer indices\" [ 0 1 2  0 2 3 ] {shape_params}"
        );
        let p = crate::parse::parse_pbrt_str(&src, std::path::Path::new("t.pbrt")).unwrap();
        Scene::build(&p.description, &p.assets).unwrap()
    }

    #[test]
    fn a_scene_without_alpha_takes_the_plain_path() {
        let s = scene("");
        assert!(!s.accel.has_cutouts() && s.light_cutouts.is_empty());
        let s = scene("\"float alpha\" 1");
        assert!(!s.accel.has_cutouts() && s.light_cutouts.is_empty());
        let s = scene("\"texture alpha\" \"c\"");
        assert!(s.accel.has_cutouts() && !s.light_cutouts.is_empty());
    }

    #[test]
    fn a_cut_quad_is_hit_where_alpha_is_1_and_passed_where_it_is_0_every_time() {
        let s = scene("\"texture alpha\" \"c\"");
        // Render space has the camera at the origin: the quad is at z = 3.
        let ray = |x: f32, y: f32| Ray {
            o: Vec3A::new(x, y, 0.0),
            d: Vec3A::Z,
        };
        // The checker (2 × 2 over the quad) is 1 where ⌊2u⌋ + ⌊2v⌋ is even.
        let (solid, cut) = (ray(-0.5, -0.5), ray(0.5, -0.5));
        for _ in 0..3 {
            assert!(s.accel.intersect(&solid, f32::INFINITY).is_some());
            assert!(s.accel.occluded(&solid, f32::INFINITY));
            assert!(s.accel.intersect(&cut, f32::INFINITY).is_none());
            assert!(!s.accel.occluded(&cut, f32::INFINITY));
        }
        // Fractional alpha: the answer is a function of the ray.
        let s = scene("\"float alpha\" 0.5");
        let mut kept = 0;
        for i in 0..400 {
            let r = ray(-0.9 + 0.0045 * i as f32, 0.1);
            let a = s.accel.intersect(&r, f32::INFINITY).map(|h| h.t);
            assert_eq!(a, s.accel.intersect(&r, f32::INFINITY).map(|h| h.t));
            assert_eq!(a.is_some(), s.accel.occluded(&r, f32::INFINITY));
            kept += usize::from(a.is_some());
        }
        assert!((150..250).contains(&kept), "{kept} of 400 kept");
    }
}
