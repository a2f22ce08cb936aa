//! pbrt-v4's `mix` material: per hit, one of two materials, chosen by `amount` and a
//! deterministic hash of the hit point and the direction towards the viewer.
//!
//! Owns building a mix of materials (nested mixes included, to [`MAX_MIX_DEPTH`]) and
//! the choice. The choice depends on nothing but the hit, so a farm render stays a
//! local one's bit for bit; it must not draw from the sampler.

use super::Material;
use crate::description::{FloatTexture, MaterialDesc};
use crate::texture::{Texture, TextureCtx, eval_float};

/// Deepest nesting of `mix` in `mix`: far beyond any scene's (pbrt-v4 scenes nest two or three), what ends a cycle, and what bounds
/// the copies a shared component costs (2^8 leaves at most).
pub const MAX_MIX_DEPTH: u32 = 8;

/// Two materials and the probability of the second.
#[derive(Clone, Debug)]
pub struct Mix {
    /// The two, built.
    pub materials: [Material; 2],
    /// Probability of the second (≤ 0: always the first; ≥ 1: always the second).
    pub amount: FloatTexture,
    /// Distinguishes the hashes of nested mixes (pbrt-v4 hashes its materials'
    /// addresses): the index of this mix in the description.
    pub salt: u32,
}

impl Mix {
    /// The material at the hit `ctx`: the second where `amount` ≥ 1, the first where
    /// it is ≤ 0, otherwise the second when a hash of the hit in [0, 1) is below it.
    pub fn choose(&self, ctx: &TextureCtx, textures: &[Texture]) -> &Material {
        let amount = eval_float(&self.amount, ctx, textures);
        let second = if amount <= 0.0 {
            false
        } else if amount >= 1.0 {
            true
        } else {
            hash_unit(ctx, self.salt) < amount
        };
        &self.materials[usize::from(second)]
    }
}

/// Material `i` of `descs`, a `mix` with its components built in it; `depth` mixes
/// already enclose it.
pub(super) fn build(
    descs: &[MaterialDesc],
    i: usize,
    depth: u32,
    warnings: &mut Vec<String>,
) -> Result<Material, String> {
    let Some(desc) = descs.get(i) else {
        return Err(format!(
            "a mix names material {i} but there are only {}",
            descs.len()
        ));
    };
    if let MaterialDesc::Bumped {
        material,
        displacement,
        normal_map,
    } = desc
    {
        if depth >= MAX_MIX_DEPTH {
            return Err(format!(
                "material {i}: bump-mapped materials nest more than {MAX_MIX_DEPTH} deep (one that contains itself?)"
            ));
        }
        let inner = build(descs, *material as usize, depth + 1, warnings)?;
        return Ok(crate::surface::bump::Bumped::material(
            inner,
            *displacement,
            *normal_map,
        ));
    }
    let MaterialDesc::Mix { materials, amount } = desc else {
        return Ok(Material::new(desc, warnings));
    };
    if depth >= MAX_MIX_DEPTH {
        return Err(format!(
            "material {i}: mix materials nest more than {MAX_MIX_DEPTH} deep (a mix that contains itself?)"
        ));
    }
    let a = build(descs, materials[0] as usize, depth + 1, warnings)?;
    let b = build(descs, materials[1] as usize, depth + 1, warnings)?;
    Ok(Material::Mix(Box::new(Mix {
        materials: [a, b],
        amount: *amount,
        salt: i as u32,
    })))
}

/// A hash of the hit point, the direction to the viewer and `salt`, uniform in [0, 1).
fn hash_unit(ctx: &TextureCtx, salt: u32) -> f32 {
    let bits = |a: f32, b: f32| (u64::from(a.to_bits()) << 32) | u64::from(b.to_bits());
    let mut h = mix64(u64::from(salt) ^ 0x9e37_79b9_7f4a_7c15);
    for w in [
        bits(ctx.p.x, ctx.p.y),
        bits(ctx.p.z, ctx.wo.x),
        bits(ctx.wo.y, ctx.wo.z),
    ] {
        h = mix64(h ^ w);
    }
    (h >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
}

/// SplitMix64's finaliser: every input bit moves about half the output bits.
fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsdf::Bsdf;
    use crate::description::{Rgb, RgbTexture};
    use glam::{Vec2, Vec3A};

    fn diffuse(v: f32) -> MaterialDesc {
        MaterialDesc::Diffuse {
            reflectance: RgbTexture::Constant(Rgb::splat(v)),
        }
    }

    fn albedo(m: &Material, ctx: &TextureCtx) -> f32 {
        match m.bsdf(ctx, &[], &crate::spectrum::Channels::Rgb) {
            Some(Bsdf::Diffuse { r }) => r.x,
            other => panic!("{other:?}"),
        }
    }

    fn ctx(i: u32) -> TextureCtx {
        let f = i as f32;
        TextureCtx {
            p: Vec3A::new(f * 0.013, (f * 0.7).sin(), 1.0),
            n: Vec3A::Z,
            uv: Vec2::ZERO,
            wo: Vec3A::new(0.0, 0.6, 0.8),
            ..TextureCtx::at_uv(Vec2::ZERO)
        }
    }

    #[test]
    fn the_second_is_chosen_with_probability_amount_and_the_same_hit_always_chooses_alike() {
        let descs = [
            diffuse(0.2),
            diffuse(0.8),
            MaterialDesc::Mix {
                materials: [0, 1],
                amount: FloatTexture::Constant(0.3),
            },
        ];
        let built = Material::build_all(&descs, &mut Vec::new()).unwrap();
        let n = 20_000;
        let second = (0..n)
            .filter(|&i| albedo(&built[2], &ctx(i)) == 0.8)
            .count();
        let share = second as f32 / n as f32;
        // Binomial σ = 0.0032: 5σ.
        assert!((share - 0.3).abs() < 0.016, "{share}");
        assert_eq!(albedo(&built[2], &ctx(7)), albedo(&built[2], &ctx(7)));
    }

    #[test]
    fn amounts_at_or_beyond_the_ends_choose_one_side_only() {
        for (amount, want) in [(0.0, 0.2), (-1.0, 0.2), (1.0, 0.8), (3.0, 0.8)] {
            let descs = [
                diffuse(0.2),
                diffuse(0.8),
                MaterialDesc::Mix {
                    materials: [0, 1],
                    amount: FloatTexture::Constant(amount),
                },
            ];
            let built = Material::build_all(&descs, &mut Vec::new()).unwrap();
            assert!((0..200).all(|i| albedo(&built[2], &ctx(i)) == want));
        }
    }

    #[test]
    fn nested_mixes_multiply_their_probabilities_and_cycles_are_refused() {
        // mix(0.2 | mix(0.5 | 0.8, 0.5), 0.5): 0.8 with probability 1/4.
        let descs = [
            diffuse(0.2),
            diffuse(0.5),
            diffuse(0.8),
            MaterialDesc::Mix {
                materials: [1, 2],
                amount: 0.5.into(),
            },
            MaterialDesc::Mix {
                materials: [0, 3],
                amount: 0.5.into(),
            },
        ];
        let built = Material::build_all(&descs, &mut Vec::new()).unwrap();
        let n = 20_000;
        let top = (0..n)
            .filter(|&i| albedo(&built[4], &ctx(i)) == 0.8)
            .count();
        let share = top as f32 / n as f32;
        assert!((share - 0.25).abs() < 0.016, "{share}");
        let cycle = [MaterialDesc::Mix {
            materials: [0, 0],
            amount: 0.5.into(),
        }];
        let e = Material::build_all(&cycle, &mut Vec::new()).unwrap_err();
        assert!(e.contains("more than 8 deep"), "{e}");
        let missing = [MaterialDesc::Mix {
            materials: [0, 9],
            amount: 0.5.into(),
        }];
        assert!(Material::build_all(&missing, &mut Vec::new()).is_err());
    }
}
