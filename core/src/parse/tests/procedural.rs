//! The texture classes and mappings added with pbrt-v4's procedural textures, float
//! textures as material parameters, `mix` and `diffusetransmission`, as parsed.

use super::*;
use crate::description::{
    FloatTexture, Mapping2D, NoiseKind, Projection, RgbTexture, Roughness, TextureDesc,
};
use glam::Mat4;

#[test]
fn mappings_read_the_texture_s_ctm_and_their_parameters() {
    let p = parse(
        "WorldBegin\nAttributeBegin\nTranslate 1 2 3\n\
         Texture \"a\" \"spectrum\" \"checkerboard\" \"string mapping\" \"planar\" \
         \"vector3 v1\" [ 0 0 2 ] \"float udelta\" [ 0.5 ]\n\
         Texture \"b\" \"float\" \"bilerp\" \"string mapping\" \"spherical\"\n\
         Texture \"c\" \"spectrum\" \"dots\" \"string mapping\" \"cylindrical\"\n\
         Texture \"d\" \"float\" \"checkerboard\" \"integer dimension\" [ 3 ]\n\
         AttributeEnd\nShape \"sphere\"",
    );
    let t = &p.description.textures;
    let inv = Mat4::from_translation(Vec3::new(-1.0, -2.0, -3.0));
    let TextureDesc::Checkerboard {
        projection, udelta, ..
    } = &t[0]
    else {
        panic!("{:?}", t[0]);
    };
    assert_eq!(
        *projection,
        Projection::Planar {
            texture_from_world: inv,
            v1: Vec3::new(0.0, 0.0, 2.0),
            v2: Vec3::Y
        }
    );
    assert_eq!(*udelta, 0.5);
    let TextureDesc::Bilerp { mapping, v } = &t[1] else {
        panic!("{:?}", t[1]);
    };
    assert_eq!(
        mapping.projection,
        Projection::Spherical {
            texture_from_world: inv
        }
    );
    // pbrt-v4's defaults: v00 0, v01 1, v10 0, v11 1.
    assert_eq!(v.map(|c| c.x), [0.0, 1.0, 0.0, 1.0]);
    assert!(matches!(
        &t[2],
        TextureDesc::Dots {
            mapping: Mapping2D {
                projection: Projection::Cylindrical { .. },
                ..
            },
            // pbrt-v4 puts its "outside" (default 0) inside the dots.
            inside: RgbTexture::Constant(i),
            outside: RgbTexture::Constant(o),
        } if *i == Vec3::ZERO && *o == Vec3::ONE
    ));
    assert_eq!(
        t[3],
        TextureDesc::Checkerboard3D {
            tex1: RgbTexture::Constant(Vec3::ONE),
            tex2: RgbTexture::Constant(Vec3::ZERO),
            texture_from_world: inv
        }
    );
    let err = parse_err(
        "WorldBegin Texture \"t\" \"float\" \"fbm\" \"string mapping\" \"uv\" \"integer octaves\" [ 99 ]",
    );
    assert!(
        err.message.contains("octaves must be within 0 and 32"),
        "{err}"
    );
    let err = parse_err(
        "WorldBegin Texture \"t\" \"spectrum\" \"checkerboard\" \"integer dimension\" [ 4 ]",
    );
    assert!(err.message.contains("dimension 2 or 3"), "{err}");
}

#[test]
fn noise_textures_take_pbrt_defaults_and_directionmix_turns_with_the_ctm() {
    let p = parse(
        "WorldBegin\nTexture \"f\" \"float\" \"fbm\"\n\
         Texture \"w\" \"float\" \"wrinkled\" \"integer octaves\" [ 3 ] \"float roughness\" [ 0.7 ]\n\
         Texture \"m\" \"spectrum\" \"marble\"\n\
         Rotate 90 0 0 1\nTexture \"x\" \"spectrum\" \"directionmix\" \"vector3 dir\" [ 2 0 0 ]\n\
         Shape \"sphere\"",
    );
    let t = &p.description.textures;
    let kind = |i: usize| match &t[i] {
        TextureDesc::Noise { kind, .. } => *kind,
        other => panic!("{other:?}"),
    };
    assert_eq!(
        kind(0),
        NoiseKind::Fbm {
            octaves: 8,
            omega: 0.5
        }
    );
    assert_eq!(
        kind(1),
        NoiseKind::Wrinkled {
            octaves: 3,
            omega: 0.7
        }
    );
    assert_eq!(
        kind(2),
        NoiseKind::Marble {
            octaves: 8,
            omega: 0.5,
            scale: 1.0,
            variation: 0.2
        }
    );
    let TextureDesc::DirectionMix { dir, .. } = &t[3] else {
        panic!("{:?}", t[3]);
    };
    assert!((*dir - Vec3::Y).length() < 1e-6, "{dir}");
    let err = parse_err("WorldBegin Texture \"t\" \"float\" \"marble\"");
    assert!(err.message.contains("no float texture \"marble\""), "{err}");
}

#[test]
fn float_textures_are_material_parameters_and_mix_and_diffusetransmission_are_built() {
    let p = parse(
        "WorldBegin\nTexture \"r\" \"float\" \"wrinkled\"\n\
         Texture \"k\" \"float\" \"constant\" \"float value\" [ 0.25 ]\n\
         MakeNamedMaterial \"metal\" \"string type\" \"conductor\" \"texture roughness\" \"r\" \
         \"texture vroughness\" \"k\"\n\
         MakeNamedMaterial \"sheet\" \"string type\" \"diffusetransmission\" \"float scale\" [ 2 ]\n\
         MakeNamedMaterial \"m\" \"string type\" \"mix\" \"string materials\" [ \"metal\" \"sheet\" ] \
         \"texture amount\" \"r\"\nNamedMaterial \"m\"\nShape \"sphere\"",
    );
    let m = &p.description.materials;
    let MaterialDesc::Conductor {
        roughness: Roughness { u, v, .. },
        ..
    } = &m[0]
    else {
        panic!("{:?}", m[0]);
    };
    assert_eq!(
        (*u, *v),
        (FloatTexture::Texture(0), FloatTexture::Constant(0.25))
    );
    assert_eq!(
        m[1],
        MaterialDesc::DiffuseTransmission {
            reflectance: RgbTexture::Constant(Vec3::splat(0.25)),
            transmittance: RgbTexture::Constant(Vec3::splat(0.25)),
            scale: 2.0
        }
    );
    assert_eq!(
        m[2],
        MaterialDesc::Mix {
            materials: [0, 1],
            amount: FloatTexture::Texture(0)
        }
    );
    assert_eq!(p.description.shapes[0].material, 2);
    assert!(!has_warning(&p, "substituted"), "{:?}", p.warnings);
}
