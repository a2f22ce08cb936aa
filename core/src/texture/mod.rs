//! Textures: a description's [`TextureDesc`]s built into lookups ([`Texture`]), and
//! their evaluation at a surface hit ([`TextureCtx`]: point, normal, `(u, v)`).
//!
//! Owns pbrt-v4's texture semantics: the mappings ([`mapping`]), the 2D and 3D
//! checkerboards, image maps with their flip of `t` (texture space has `(0, 0)` at the
//! lower left, images at the upper left) and their MIP-mapped filters over the hit's
//! footprint ([`mipmap`], [`resample`]), `scale` and `invert`, the `scale`, `mix` and
//! `directionmix` textures of other textures, and the procedural ones (`bilerp`,
//! `dots`, and the Perlin-noise `fbm`, `wrinkled`, `windy`, `marble`: [`noise`]). A texture names only textures defined
//! before it (the parser resolves names as it reads), so evaluation always ends. It
//! must not know what a value is used for (a material clamps a reflectance).

mod file;
mod formats;
mod image;
pub mod mapping;
mod mipmap;
pub mod noise;
mod procedural;
mod resample;

use std::sync::Arc;

use crate::description::{
    FloatTexture, ImageTextureDesc, Projection, Rgb, RgbTexture, TextureDesc,
};
pub use mapping::TextureCtx;
use mapping::{map_2d, map_2d_footprint};

pub use file::{
    Decoded, Header, ImageFile, ImageFormat, JPEG_VERIFY_BYTES, MAX_IMAGE_VALUES, Verified,
};
pub use image::{ImageData, ImageMap, MAX_IMAGE_EDGE, Texels, decode_value};
pub use mipmap::{EWA_LUT_SIZE, EWA_WEIGHTS, MAX_ANISOTROPY, MipMap};

/// A texture ready for lookups.
#[derive(Clone, Debug)]
pub enum Texture {
    /// A description texture that needs no building (constant, checkerboard).
    Plain(TextureDesc),
    /// An image map with its parameters.
    Image {
        /// The decoded texels, shared by every texture that reads the same file the
        /// same way.
        map: Arc<ImageMap>,
        /// The `imagemap` parameters.
        desc: ImageTextureDesc,
        /// Its MIP pyramid, for the filters over a footprint (`trilinear`, `ewa`).
        mip: Option<Arc<MipMap>>,
    },
}

impl Texture {
    /// The value at the hit `ctx`.
    fn value(&self, ctx: &TextureCtx, textures: &[Texture]) -> Rgb {
        match self {
            Texture::Plain(TextureDesc::Constant(c)) => *c,
            Texture::Plain(TextureDesc::Checkerboard {
                tex1,
                tex2,
                uscale,
                vscale,
                udelta,
                vdelta,
                projection,
            }) => {
                let st = map_2d(projection, [*uscale, *vscale, *udelta, *vdelta], ctx);
                let even = (st.x.floor() as i64 + st.y.floor() as i64).rem_euclid(2) == 0;
                eval(if even { tex1 } else { tex2 }, ctx, textures)
            }
            Texture::Plain(TextureDesc::Checkerboard3D {
                tex1,
                tex2,
                texture_from_world,
            }) => {
                let even = procedural::checker_3d_even(ctx.point_in(texture_from_world));
                eval(if even { tex1 } else { tex2 }, ctx, textures)
            }
            Texture::Plain(TextureDesc::Bilerp { mapping, v }) => {
                procedural::bilerp(mapping::map(mapping, ctx), v)
            }
            Texture::Plain(TextureDesc::DirectionMix { tex1, tex2, dir }) => {
                let t = ctx.n.dot(glam::Vec3A::from(*dir)).abs();
                // Each side only where it counts, as pbrt-v4 evaluates them.
                let a = if t != 0.0 {
                    eval(tex1, ctx, textures) * t
                } else {
                    Rgb::ZERO
                };
                let b = if t != 1.0 {
                    eval(tex2, ctx, textures) * (1.0 - t)
                } else {
                    Rgb::ZERO
                };
                a + b
            }
            Texture::Plain(TextureDesc::Dots {
                mapping,
                inside,
                outside,
            }) => {
                let dot = procedural::inside_dot(mapping::map(mapping, ctx));
                eval(if dot { inside } else { outside }, ctx, textures)
            }
            Texture::Plain(TextureDesc::Noise {
                kind,
                texture_from_world,
            }) => procedural::noise_value(kind, ctx.point_in(texture_from_world)),
            Texture::Plain(TextureDesc::Scale { tex, scale }) => {
                let k = eval(scale, ctx, textures).x;
                if k == 0.0 {
                    // pbrt-v4: a zero scale is black even where `tex` is not finite.
                    Rgb::ZERO
                } else {
                    eval(tex, ctx, textures) * k
                }
            }
            Texture::Plain(TextureDesc::Mix { tex1, tex2, amount }) => {
                let t = eval(amount, ctx, textures).x;
                // Each side only where it counts, as pbrt-v4 evaluates them.
                let a = if t != 1.0 {
                    eval(tex1, ctx, textures) * (1.0 - t)
                } else {
                    Rgb::ZERO
                };
                let b = if t != 0.0 {
                    eval(tex2, ctx, textures) * t
                } else {
                    Rgb::ZERO
                };
                a + b
            }
            // Built as `Texture::Image`; a plain one has no texels to read.
            Texture::Plain(TextureDesc::Image(_)) => Rgb::ZERO,
            Texture::Image { map, desc, mip } => {
                let scales = [desc.uscale, desc.vscale, desc.udelta, desc.vdelta];
                let mut v = match mip {
                    // pbrt-v4 flips t but not its derivatives.
                    Some(mip) => {
                        let (st, dx, dy) = map_2d_footprint(&desc.projection, scales, ctx);
                        mip.filter(glam::Vec2::new(st.x, 1.0 - st.y), dx, dy, desc.filter)
                    }
                    None => {
                        let st = map_2d(&desc.projection, scales, ctx);
                        map.lookup(st.x, 1.0 - st.y, desc.filter, desc.wrap)
                    }
                };
                if desc.float {
                    v = Rgb::splat(v.x);
                }
                v *= desc.scale;
                if desc.invert {
                    v = (Rgb::ONE - v).max(Rgb::ZERO);
                }
                v
            }
        }
    }
}

/// `d` with its transforms from world space made transforms from render space
/// (`world_from_render`), as a scene's hits are.
pub fn from_render(d: &TextureDesc, world_from_render: glam::Mat4) -> TextureDesc {
    let fix = |m: &mut glam::Mat4| *m *= world_from_render;
    let fix_projection = |p: &mut Projection| match p {
        Projection::Uv => {}
        Projection::Spherical { texture_from_world }
        | Projection::Cylindrical { texture_from_world }
        | Projection::Planar {
            texture_from_world, ..
        } => fix(texture_from_world),
    };
    let mut d = d.clone();
    match &mut d {
        TextureDesc::Checkerboard { projection, .. } => fix_projection(projection),
        TextureDesc::Image(i) => fix_projection(&mut i.projection),
        TextureDesc::Bilerp { mapping, .. } | TextureDesc::Dots { mapping, .. } => {
            fix_projection(&mut mapping.projection)
        }
        TextureDesc::Checkerboard3D {
            texture_from_world, ..
        }
        | TextureDesc::Noise {
            texture_from_world, ..
        } => fix(texture_from_world),
        // Render space is world space moved: directions are the same.
        TextureDesc::DirectionMix { .. }
        | TextureDesc::Constant(_)
        | TextureDesc::Scale { .. }
        | TextureDesc::Mix { .. } => {}
    }
    d
}

/// Deepest nesting of textures in textures ([`check_references`]): far beyond any
/// scene's, and shallow enough that evaluating it cannot exhaust a render thread's stack.
pub const MAX_TEXTURE_DEPTH: u32 = 64;

/// Most textures one lookup may evaluate, each counted as often as it is read
/// ([`check_references`]): a `mix` of two image maps by a third costs 4, and 40 `mix`es
/// each reading the one before twice cost 2^40 (a lookup that never ends), though
/// they nest only 40 deep. At this bound a lookup costs some microseconds.
pub const MAX_TEXTURE_EVALUATIONS: u64 = 1024;

/// What one lookup of a texture costs at most.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Cost {
    /// Textures nested in it, itself included: the evaluation's recursion depth.
    pub depth: u32,
    /// Textures evaluated, itself included, each as often as it is read.
    pub evaluations: u64,
}

/// The cost of texture `i`, `t`, from the costs of the textures before it (`before`,
/// at least `i` of them), or why it may not be: it reads itself or a later texture, or
/// nests deeper than [`MAX_TEXTURE_DEPTH`], or costs more than
/// [`MAX_TEXTURE_EVALUATIONS`].
pub fn cost(i: usize, t: &TextureDesc, before: &[Cost]) -> Result<Cost, String> {
    let of = |r: &RgbTexture| -> Result<Cost, String> {
        match *r {
            RgbTexture::Constant(_) => Ok(Cost::default()),
            RgbTexture::Texture(j) if (j as usize) < i => Ok(before[j as usize]),
            RgbTexture::Texture(j) => Err(format!(
                "texture {i} reads texture {j}: a texture may read only those before it"
            )),
        }
    };
    // A checkerboard reads one of its two per lookup; scale and mix may read all.
    let mut parts = Vec::new();
    let read = match t {
        TextureDesc::Checkerboard { tex1, tex2, .. }
        | TextureDesc::Checkerboard3D { tex1, tex2, .. }
        | TextureDesc::Dots {
            inside: tex1,
            outside: tex2,
            ..
        } => {
            let (a, b) = (of(tex1)?, of(tex2)?);
            parts.extend([a, b]);
            a.evaluations.max(b.evaluations)
        }
        t => {
            let mut sum = 0u64;
            for r in references(t) {
                let c = of(r)?;
                parts.push(c);
                sum = sum.saturating_add(c.evaluations);
            }
            sum
        }
    };
    let c = Cost {
        depth: 1 + parts.iter().map(|c| c.depth).max().unwrap_or(0),
        evaluations: read.saturating_add(1),
    };
    if c.depth > MAX_TEXTURE_DEPTH {
        return Err(format!(
            "texture {i} nests {} textures deep, more than {MAX_TEXTURE_DEPTH}",
            c.depth
        ));
    }
    if c.evaluations > MAX_TEXTURE_EVALUATIONS {
        return Err(format!(
            "texture {i} evaluates {} textures a lookup (each as often as it is read), more than {MAX_TEXTURE_EVALUATIONS}",
            c.evaluations
        ));
    }
    Ok(c)
}

/// The textures a texture reads.
fn references(t: &TextureDesc) -> Vec<&RgbTexture> {
    match t {
        TextureDesc::Checkerboard { tex1, tex2, .. } => vec![tex1, tex2],
        TextureDesc::Scale { tex, scale } => vec![tex, scale],
        TextureDesc::Mix { tex1, tex2, amount } => vec![tex1, tex2, amount],
        TextureDesc::Checkerboard3D { tex1, tex2, .. }
        | TextureDesc::DirectionMix { tex1, tex2, .. } => vec![tex1, tex2],
        TextureDesc::Dots {
            inside, outside, ..
        } => vec![inside, outside],
        TextureDesc::Constant(_)
        | TextureDesc::Image(_)
        | TextureDesc::Bilerp { .. }
        | TextureDesc::Noise { .. } => vec![],
    }
}

/// Whether every texture reads only textures before it (as the parser makes them, so
/// there is no cycle), none nests deeper than [`MAX_TEXTURE_DEPTH`] and no lookup
/// evaluates more than [`MAX_TEXTURE_EVALUATIONS`] ([`cost`]): what makes [`eval`] end,
/// soon. A description from elsewhere (a client, a test) is checked by it.
pub fn check_references(textures: &[TextureDesc]) -> Result<(), String> {
    let mut costs = Vec::with_capacity(textures.len());
    for (i, t) in textures.iter().enumerate() {
        costs.push(cost(i, t, &costs)?);
    }
    Ok(())
}

/// Evaluates a colour texture at the hit `ctx`. A constant reads nothing of `ctx`.
#[inline]
pub fn eval(t: &RgbTexture, ctx: &TextureCtx, textures: &[Texture]) -> Rgb {
    match t {
        RgbTexture::Constant(c) => *c,
        RgbTexture::Texture(i) => textures
            .get(*i as usize)
            .map_or(Rgb::ZERO, |t| t.value(ctx, textures)),
    }
}

/// Evaluates a float texture at the hit `ctx`: a texture's first channel.
#[inline]
pub fn eval_float(t: &FloatTexture, ctx: &TextureCtx, textures: &[Texture]) -> f32 {
    match t {
        FloatTexture::Constant(v) => *v,
        FloatTexture::Texture(i) => textures
            .get(*i as usize)
            .map_or(0.0, |t| t.value(ctx, textures).x),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::description::{AssetId, ColorEncoding, TexelFilter};
    use glam::Vec2;

    #[test]
    fn checkerboard_alternates_in_u_and_v() {
        let textures = vec![Texture::Plain(TextureDesc::Checkerboard {
            tex1: RgbTexture::Constant(Rgb::ONE),
            tex2: RgbTexture::Constant(Rgb::ZERO),
            uscale: 4.0,
            vscale: 4.0,
            udelta: 0.0,
            vdelta: 0.0,
            projection: Default::default(),
        })];
        let t = RgbTexture::Texture(0);
        assert_eq!(
            eval(&t, &TextureCtx::at_uv(Vec2::new(0.1, 0.1)), &textures),
            Rgb::ONE
        );
        assert_eq!(
            eval(&t, &TextureCtx::at_uv(Vec2::new(0.3, 0.1)), &textures),
            Rgb::ZERO
        );
        assert_eq!(
            eval(&t, &TextureCtx::at_uv(Vec2::new(0.3, 0.3)), &textures),
            Rgb::ONE
        );
    }

    #[test]
    fn scale_and_mix_combine_the_textures_before_them() {
        let c = |v: f32| RgbTexture::Constant(Rgb::splat(v));
        let descs = vec![
            TextureDesc::Constant(Rgb::new(0.2, 0.4, 0.8)),
            TextureDesc::Scale {
                tex: RgbTexture::Texture(0),
                scale: c(0.5),
            },
            TextureDesc::Mix {
                tex1: RgbTexture::Texture(0),
                tex2: c(1.0),
                amount: c(0.25),
            },
            TextureDesc::Scale {
                tex: c(f32::NAN),
                scale: c(0.0),
            },
        ];
        assert!(check_references(&descs).is_ok());
        let built: Vec<Texture> = descs.into_iter().map(Texture::Plain).collect();
        let at = |i| {
            eval(
                &RgbTexture::Texture(i),
                &TextureCtx::at_uv(Vec2::ZERO),
                &built,
            )
        };
        assert_eq!(at(1), Rgb::new(0.1, 0.2, 0.4));
        assert_eq!(at(2), Rgb::new(0.4, 0.55, 0.85));
        assert_eq!(at(3), Rgb::ZERO);
    }

    #[test]
    fn a_texture_reading_itself_or_a_later_one_or_nesting_too_deep_is_refused() {
        let scale = |of: u32| TextureDesc::Scale {
            tex: RgbTexture::Texture(of),
            scale: RgbTexture::Constant(Rgb::ONE),
        };
        let own = check_references(&[scale(0)]).unwrap_err();
        assert!(own.contains("texture 0 reads texture 0"), "{own}");
        assert!(check_references(&[scale(1), TextureDesc::Constant(Rgb::ONE)]).is_err());
        let mut chain = vec![TextureDesc::Constant(Rgb::ONE)];
        chain.extend((0..MAX_TEXTURE_DEPTH - 1).map(scale));
        assert!(check_references(&chain).is_ok());
        chain.push(scale(MAX_TEXTURE_DEPTH - 1));
        let deep = check_references(&chain).unwrap_err();
        assert!(deep.contains("more than 64"), "{deep}");
    }

    #[test]
    fn a_lookup_is_bounded_by_the_evaluations_it_makes_not_only_by_depth() {
        // 40 mixes, each reading the one before twice: 40 deep, 2^41 - 1 evaluations.
        let mix = |of: u32| TextureDesc::Mix {
            tex1: RgbTexture::Texture(of),
            tex2: RgbTexture::Texture(of),
            amount: RgbTexture::Constant(Rgb::splat(0.5)),
        };
        let mut bomb = vec![TextureDesc::Constant(Rgb::ONE)];
        bomb.extend((0..40).map(mix));
        let e = check_references(&bomb).unwrap_err();
        assert!(
            e.starts_with("texture 10 evaluates 2047 textures a lookup"),
            "{e}"
        );
        // Nine levels cost 1023: allowed.
        assert!(check_references(&bomb[..10]).is_ok());
        // A checkerboard reads one side per lookup: the dearer one counts.
        let costs = [
            Cost {
                depth: 1,
                evaluations: 1,
            },
            Cost {
                depth: 3,
                evaluations: 700,
            },
        ];
        let checker = TextureDesc::Checkerboard {
            tex1: RgbTexture::Texture(0),
            tex2: RgbTexture::Texture(1),
            uscale: 1.0,
            vscale: 1.0,
            udelta: 0.0,
            vdelta: 0.0,
            projection: Default::default(),
        };
        assert_eq!(
            cost(2, &checker, &costs),
            Ok(Cost {
                depth: 4,
                evaluations: 701
            })
        );
    }

    fn image_texture(desc: impl FnOnce(&mut ImageTextureDesc)) -> Vec<Texture> {
        // 1 wide, 2 high, RGB: a red top row and a blue bottom row.
        let data = ImageData {
            width: 1,
            height: 2,
            channels: 3,
            texels: Texels::F32(vec![0.8, 0.0, 0.0, 0.0, 0.0, 0.4]),
        };
        let mut d = ImageTextureDesc {
            filter: TexelFilter::Point,
            ..ImageTextureDesc::new(AssetId([0; 32]), ColorEncoding::Srgb)
        };
        desc(&mut d);
        vec![Texture::Image {
            map: Arc::new(ImageMap::build(&data, d.encoding)),
            desc: d,
            mip: None,
        }]
    }

    #[test]
    fn an_image_s_top_row_is_at_high_v() {
        let t = image_texture(|_| ());
        let at = |v| {
            eval(
                &RgbTexture::Texture(0),
                &TextureCtx::at_uv(Vec2::new(0.5, v)),
                &t,
            )
        };
        assert_eq!(at(0.9), Rgb::new(0.8, 0.0, 0.0));
        assert_eq!(at(0.1), Rgb::new(0.0, 0.0, 0.4));
        // vdelta moves it by half a period; vscale 2 repeats it twice.
        let shifted = image_texture(|d| d.vdelta = 0.5);
        assert_eq!(
            eval(
                &RgbTexture::Texture(0),
                &TextureCtx::at_uv(Vec2::new(0.5, 0.9)),
                &shifted
            ),
            Rgb::new(0.0, 0.0, 0.4)
        );
        let twice = image_texture(|d| d.vscale = 2.0);
        assert_eq!(
            eval(
                &RgbTexture::Texture(0),
                &TextureCtx::at_uv(Vec2::new(0.5, 0.2)),
                &twice
            ),
            Rgb::new(0.0, 0.0, 0.4)
        );
    }

    #[test]
    fn scale_invert_and_float_apply_as_in_pbrt() {
        let uv = Vec2::new(0.5, 0.9);
        let get = |f: fn(&mut ImageTextureDesc)| {
            eval(
                &RgbTexture::Texture(0),
                &TextureCtx::at_uv(uv),
                &image_texture(f),
            )
        };
        assert_eq!(get(|d| d.scale = 0.5), Rgb::new(0.4, 0.0, 0.0));
        // Inverted after scaling, and never negative: 1 − 2·0.8 < 0.
        assert_eq!(
            get(|d| {
                d.scale = 2.0;
                d.invert = true
            }),
            Rgb::new(0.0, 1.0, 1.0)
        );
        // A float texture reads the first channel.
        assert_eq!(get(|d| d.float = true), Rgb::splat(0.8));
    }

    #[test]
    fn directionmix_weighs_by_the_normal_s_cosine_to_its_direction() {
        let built = vec![Texture::Plain(TextureDesc::DirectionMix {
            tex1: RgbTexture::Constant(Rgb::splat(1.0)),
            tex2: RgbTexture::Constant(Rgb::splat(0.0)),
            dir: glam::Vec3::Y,
        })];
        let at = |n: glam::Vec3A| {
            let ctx = TextureCtx {
                n,
                ..TextureCtx::at_uv(Vec2::ZERO)
            };
            eval(&RgbTexture::Texture(0), &ctx, &built).x
        };
        assert_eq!(at(glam::Vec3A::Y), 1.0);
        assert_eq!(at(-glam::Vec3A::Y), 1.0);
        assert_eq!(at(glam::Vec3A::X), 0.0);
        let n = glam::Vec3A::new(0.6, 0.8, 0.0);
        assert!((at(n) - 0.8).abs() < 1e-6);
        // A float texture reads the first channel; a constant reads nothing.
        let f = eval_float(
            &FloatTexture::Texture(0),
            &TextureCtx::at_uv(Vec2::ZERO),
            &built,
        );
        assert_eq!(f, 0.0);
        assert_eq!(
            eval_float(
                &FloatTexture::Constant(0.3),
                &TextureCtx::at_uv(Vec2::ZERO),
                &[]
            ),
            0.3
        );
    }

    #[test]
    fn a_texture_s_transforms_are_moved_into_render_space() {
        // Render space is world space moved by −eye: a point p_render is p_render + eye
        // in world space.
        let eye = glam::Vec3::new(5.0, 0.0, 0.0);
        let d = TextureDesc::Checkerboard3D {
            tex1: RgbTexture::Constant(Rgb::ONE),
            tex2: RgbTexture::Constant(Rgb::ZERO),
            texture_from_world: glam::Mat4::IDENTITY,
        };
        let built = vec![Texture::Plain(from_render(
            &d,
            glam::Mat4::from_translation(eye),
        ))];
        let at = |p: glam::Vec3| {
            let ctx = TextureCtx {
                p: p.into(),
                ..TextureCtx::at_uv(Vec2::ZERO)
            };
            eval(&RgbTexture::Texture(0), &ctx, &built).x
        };
        // Render (−4.5, .5, .5) is world (0.5, .5, .5): an even cell.
        assert_eq!(at(glam::Vec3::new(-4.5, 0.5, 0.5)), 1.0);
        assert_eq!(at(glam::Vec3::new(-3.5, 0.5, 0.5)), 0.0);
    }
}
