//! pbrt-v4's layered materials (`coateddiffuse`, `coatedconductor`): their coat, base
//! and slab, with textures resolved per hit into a [`Layered`] BSDF.
//!
//! Owns only the mapping from the description to the BSDF's parameters (the conductor
//! under the coat is relative to the coat's index, as pbrt-v4 has it); the random walk
//! itself is [`crate::bsdf`]'s.

use super::{alphas, conductor_constants, constant_alphas};
use crate::bsdf::{Base, Coat, Layered, Microfacet};
use crate::description::{
    ConductorSpec, FloatTexture, LayerDesc, MaterialDesc, Rgb, RgbTexture, Roughness,
};
use crate::spectrum::Channels;
use crate::texture::{Texture, TextureCtx, eval, eval_float};

/// A roughness known at build time, or one looked up per hit.
#[derive(Clone, Debug)]
enum Alphas {
    /// Constant α values (`None`: smooth).
    Constant(Option<Microfacet>),
    /// Textured roughness.
    Textured(Roughness),
}

impl Alphas {
    fn of(r: &Roughness) -> Self {
        match constant_alphas(r) {
            Some(a) => Alphas::Constant(a),
            None => Alphas::Textured(*r),
        }
    }

    #[inline]
    fn at(&self, ctx: &TextureCtx, textures: &[Texture]) -> Option<Microfacet> {
        match self {
            Alphas::Constant(a) => *a,
            Alphas::Textured(r) => alphas(
                r,
                eval_float(&r.u, ctx, textures),
                eval_float(&r.v, ctx, textures),
            ),
        }
    }

    /// Whether it may be smooth somewhere.
    fn may_be_smooth(&self) -> bool {
        match self {
            Alphas::Constant(a) => a.is_none(),
            Alphas::Textured(_) => true,
        }
    }
}

/// What lies under the coat, textures unresolved.
#[derive(Clone, Debug)]
enum LayeredBase {
    /// Diffuse albedo.
    Diffuse(RgbTexture),
    /// A conductor; its constants are divided by the coat's IOR when resolved.
    Conductor {
        /// Optical constants as written.
        spec: ConductorSpec,
        /// Its roughness.
        alphas: Alphas,
    },
}

/// A `coateddiffuse` or `coatedconductor` ready for shading.
#[derive(Clone, Debug)]
pub struct LayeredMaterial {
    eta: f32,
    coat: Alphas,
    base: LayeredBase,
    thickness: FloatTexture,
    albedo: RgbTexture,
    g: FloatTexture,
    max_depth: u32,
    n_samples: u32,
}

impl LayeredMaterial {
    /// Converts a `CoatedDiffuse` or `CoatedConductor` description.
    ///
    /// # Panics
    /// On any other material (the caller matches first).
    pub fn new(desc: &MaterialDesc) -> Self {
        let (eta, coat, base, layer) = match desc {
            MaterialDesc::CoatedDiffuse {
                reflectance,
                roughness,
                eta,
                layer,
            } => (
                *eta,
                Alphas::of(roughness),
                LayeredBase::Diffuse(*reflectance),
                layer,
            ),
            MaterialDesc::CoatedConductor {
                interface_roughness,
                interface_eta,
                conductor,
                conductor_roughness,
                layer,
            } => (
                *interface_eta,
                Alphas::of(interface_roughness),
                LayeredBase::Conductor {
                    spec: *conductor,
                    alphas: Alphas::of(conductor_roughness),
                },
                layer,
            ),
            other => panic!("not a layered material: {other:?}"),
        };
        Self::with_layer(eta, coat, base, layer)
    }

    fn with_layer(eta: f32, coat: Alphas, base: LayeredBase, layer: &LayerDesc) -> Self {
        Self {
            eta,
            coat,
            base,
            thickness: layer.thickness,
            albedo: layer.albedo,
            g: layer.g,
            max_depth: layer.max_depth,
            n_samples: layer.n_samples.max(1),
        }
    }

    /// Whether a smooth coat can make it reflect like a mirror.
    pub fn can_scatter_specularly(&self) -> bool {
        self.coat.may_be_smooth()
    }

    /// The conductor under the coat, if that is the base.
    pub(super) fn conductor_mut(&mut self) -> Option<&mut ConductorSpec> {
        match &mut self.base {
            LayeredBase::Conductor { spec, .. } => Some(spec),
            LayeredBase::Diffuse(_) => None,
        }
    }

    /// The BSDF at a hit, boxed ([`crate::bsdf::Bsdf::Layered`]). Out of line and cold:
    /// inlined into [`super::Material::bsdf`], the allocation's code cost every diffuse
    /// hit 11 instructions (cachegrind, cornell-box).
    #[cold]
    #[inline(never)]
    pub fn boxed_bsdf(
        &self,
        ctx: &TextureCtx,
        textures: &[Texture],
        ch: &Channels,
    ) -> Box<Layered> {
        Box::new(self.bsdf(ctx, textures, ch))
    }

    /// The BSDF at a hit, in the lanes `ch`.
    pub fn bsdf(&self, ctx: &TextureCtx, textures: &[Texture], ch: &Channels) -> Layered {
        let coat = Coat::new(self.eta, self.coat.at(ctx, textures));
        let albedo = |t: &RgbTexture| ch.albedo(eval(t, ctx, textures).clamp(Rgb::ZERO, Rgb::ONE));
        let base = match &self.base {
            LayeredBase::Diffuse(r) => Base::Diffuse { r: albedo(r) },
            // pbrt-v4: the conductor lies under the coat, so relative to its index.
            LayeredBase::Conductor { spec, alphas } => {
                let (eta, k, _) = conductor_constants(spec, ctx, textures, ch);
                Base::Conductor {
                    eta: eta / coat.eta,
                    k: k / coat.eta,
                    distrib: alphas.at(ctx, textures),
                }
            }
        };
        Layered {
            coat,
            base,
            // pbrt-v4 keeps the slab from vanishing, so that walks stay well defined.
            thickness: eval_float(&self.thickness, ctx, textures).max(f32::MIN_POSITIVE),
            albedo: albedo(&self.albedo),
            g: eval_float(&self.g, ctx, textures).clamp(-1.0, 1.0),
            max_depth: self.max_depth,
            n_samples: self.n_samples,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::description::TextureDesc;
    use crate::parse::parse_pbrt_str;

    /// `thickness` and `g` may be float textures (pbrt-v4's): a constant texture gives the
    /// BSDF its constant gives, and a different value a different BSDF.
    #[test]
    fn a_textured_thickness_and_g_are_read_per_hit() {
        let src = |thickness: &str, g: &str| {
            format!(
                "WorldBegin\nTexture \"t\" \"float\" \"constant\" \"float value\" 0.4\n\
                 Texture \"g\" \"float\" \"constant\" \"float value\" 0.6\n\
                 Material \"coateddiffuse\" \"rgb albedo\" [0.5 0.5 0.5] {thickness} {g}\n\
                 Shape \"sphere\""
            )
        };
        let bsdf = |thickness: &str, g: &str| {
            let p = parse_pbrt_str(&src(thickness, g), std::path::Path::new("t.pbrt")).unwrap();
            let textures: Vec<_> = p
                .description
                .textures
                .iter()
                .map(|t: &TextureDesc| crate::texture::Texture::Plain(t.clone()))
                .collect();
            let m = LayeredMaterial::new(&p.description.materials[0]);
            let ctx = TextureCtx::at_uv(glam::Vec2::ZERO);
            m.bsdf(&ctx, &textures, &Channels::Rgb)
        };
        let textured = bsdf("\"texture thickness\" \"t\"", "\"texture g\" \"g\"");
        let constant = bsdf("\"float thickness\" 0.4", "\"float g\" 0.6");
        assert_eq!((textured.thickness, textured.g), (0.4, 0.6));
        assert_eq!((constant.thickness, constant.g), (0.4, 0.6));
        let other = bsdf("\"float thickness\" 0.1", "\"float g\" -0.2");
        assert_eq!((other.thickness, other.g), (0.1, -0.2));
    }
}
