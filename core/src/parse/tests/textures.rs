//! `Texture "imagemap"`: files read once, pbrt-v4's defaults, and clear errors.

use super::*;
use crate::description::{ColorEncoding, ImageTextureDesc, TexelFilter, WrapMode};
use crate::texture::{ImageData, ImageFile, ImageFormat, Texels};

/// Writes an 8-bit RGB PNG of `w × h` texels, all `rgb`.
fn write_png(path: &Path, w: u32, h: u32, rgb: [u8; 3]) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let data: Vec<u8> = (0..w * h).flat_map(|_| rgb).collect();
    enc.write_header().unwrap().write_image_data(&data).unwrap();
}

/// Parses `world` (after `WorldBegin`) as a scene file in `dir`.
fn parse_in(dir: &Path, world: &str) -> Result<Parsed, ParseError> {
    let path = dir.join("scene.pbrt");
    std::fs::write(&path, format!("WorldBegin\n{world}\nShape \"sphere\"\n")).unwrap();
    parse_pbrt_file(&path)
}

fn image_desc(p: &Parsed, i: usize) -> ImageTextureDesc {
    match &p.description.textures[i] {
        TextureDesc::Image(d) => *d,
        other => panic!("texture {i} is {other:?}"),
    }
}

fn image_file(p: &Parsed, i: usize) -> ImageFile {
    ImageFile::from_asset(p.assets.get(&image_desc(p, i).asset).expect("asset held")).unwrap()
}

fn image_data(p: &Parsed, i: usize) -> ImageData {
    image_file(p, i).decode().unwrap().data
}

#[test]
fn an_imagemap_reads_its_file_once_with_pbrt_defaults() {
    let dir = tempfile::tempdir().unwrap();
    write_png(&dir.path().join("wood.png"), 3, 2, [10, 20, 30]);
    let p = parse_in(
        dir.path(),
        "Texture \"a\" \"spectrum\" \"imagemap\" \"string filename\" \"wood.png\"\n\
         Texture \"b\" \"float\" \"imagemap\" \"string filename\" \"wood.png\" \"string wrap\" \"clamp\"\n\
           \"string filter\" \"point\" \"float scale\" 2 \"bool invert\" true \"float uscale\" 4\n\
           \"float vdelta\" 0.5 \"string encoding\" \"gamma 2.2\"\n\
         Material \"diffuse\" \"texture reflectance\" \"a\"",
    )
    .unwrap();
    let (a, b) = (image_desc(&p, 0), image_desc(&p, 1));
    assert_eq!(
        a,
        ImageTextureDesc {
            asset: a.asset,
            encoding: ColorEncoding::Srgb,
            wrap: WrapMode::Repeat,
            filter: TexelFilter::Bilinear,
            scale: 1.0,
            invert: false,
            float: false,
            uscale: 1.0,
            vscale: 1.0,
            udelta: 0.0,
            vdelta: 0.0,
            projection: Default::default(),
        }
    );
    assert_eq!(
        b,
        ImageTextureDesc {
            encoding: ColorEncoding::Gamma(2.2),
            wrap: WrapMode::Clamp,
            filter: TexelFilter::Point,
            scale: 2.0,
            invert: true,
            float: true,
            uscale: 4.0,
            vdelta: 0.5,
            ..a
        }
    );
    // One file, one asset, listed once and travelling with the scene as saved.
    assert_eq!(p.description.assets, vec![a.asset]);
    let file = image_file(&p, 0);
    assert_eq!(file.format, ImageFormat::Png);
    assert_eq!(
        file.bytes,
        std::fs::read(dir.path().join("wood.png")).unwrap()
    );
    let data = image_data(&p, 0);
    assert_eq!((data.width, data.height, data.channels), (3, 2, 3));
    assert_eq!(data.texels, Texels::U8([10, 20, 30].repeat(6)));
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
}

#[test]
fn jpeg_is_srgb_and_float_files_are_linear_whatever_the_scene_says() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["orange_16x8.jpg", "grey_8x8.jpg"] {
        std::fs::copy(testdata(name), dir.path().join(name)).unwrap();
    }
    let pfm = dir.path().join("sky.pfm");
    let mut bytes = b"PF\n1 1\n-1\n".to_vec();
    for v in [0.5f32, 2.0, 8.0] {
        bytes.extend(v.to_le_bytes());
    }
    std::fs::write(&pfm, bytes).unwrap();
    let p = parse_in(
        dir.path(),
        "Texture \"j\" \"spectrum\" \"imagemap\" \"string filename\" \"orange_16x8.jpg\" \"string encoding\" \"linear\"\n\
         Texture \"g\" \"spectrum\" \"imagemap\" \"string filename\" \"grey_8x8.jpg\"\n\
         Texture \"f\" \"spectrum\" \"imagemap\" \"string filename\" \"sky.pfm\" \"string filter\" \"ewa\" \"float maxanisotropy\" 4",
    )
    .unwrap();
    assert_eq!(image_desc(&p, 0).encoding, ColorEncoding::Srgb);
    assert_eq!(image_desc(&p, 2).encoding, ColorEncoding::Linear);
    let jpeg = image_data(&p, 0);
    assert_eq!((jpeg.width, jpeg.height, jpeg.channels), (16, 8, 3));
    let Texels::U8(t) = &jpeg.texels else {
        panic!("8-bit texels expected");
    };
    // Written at quality 100 from (200, 100, 50): within JPEG's rounding.
    for px in t.chunks(3) {
        assert!(
            (px[0] as i32 - 200).abs() <= 2
                && (px[1] as i32 - 100).abs() <= 2
                && (px[2] as i32 - 50).abs() <= 2,
            "{px:?}"
        );
    }
    assert_eq!(image_data(&p, 1).channels, 1);
    assert_eq!(image_data(&p, 2).texels, Texels::F32(vec![0.5, 2.0, 8.0]));
    let w = p.warnings.join("\n");
    assert!(w.contains("a JPEG is read as sRGB"), "{w}");
    assert!(!w.contains("filter"), "{w}");
    assert_eq!(
        image_desc(&p, 2).filter,
        TexelFilter::Ewa {
            max_anisotropy: 4.0
        }
    );
}

#[test]
fn a_bad_imagemap_is_refused_naming_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    write_png(&dir.path().join("ok.png"), 1, 1, [0, 0, 0]);
    std::fs::write(dir.path().join("broken.png"), b"\x89PNG\r\n\x1a\ntruncated").unwrap();
    let cases = [
        (
            "\"string filename\" \"missing.png\"",
            "imagemap \"missing.png\": cannot read",
        ),
        (
            "\"string filename\" \"broken.png\"",
            "imagemap \"broken.png\": not a valid PNG",
        ),
        (
            "\"string filename\" \"ok.tif\"",
            "\".tif\" image format is not supported",
        ),
        ("", "imagemap needs \"string filename\""),
        (
            "\"string filename\" \"ok.png\" \"string wrap\" \"octahedralsphere\"",
            "wrap \"octahedralsphere\" is not supported",
        ),
        (
            "\"string filename\" \"ok.png\" \"string filter\" \"cubic\"",
            "unknown filter \"cubic\"",
        ),
        (
            "\"string filename\" \"ok.png\" \"string encoding\" \"log\"",
            "unknown encoding \"log\"",
        ),
        (
            "\"string filename\" \"ok.png\" \"string mapping\" \"cubic\"",
            "unknown texture mapping \"cubic\"",
        ),
    ];
    for (params, expected) in cases {
        let err = parse_in(
            dir.path(),
            &format!("Texture \"t\" \"spectrum\" \"imagemap\" {params}"),
        )
        .expect_err(params);
        let text = err.to_string();
        assert!(text.contains(expected), "{params}: {text}");
        assert!(text.contains("scene.pbrt:2:"), "{params}: {text}");
    }
}

#[test]
fn a_bundle_may_not_read_a_texture_outside_its_directory() {
    let outer = tempfile::tempdir().unwrap();
    write_png(&outer.path().join("secret.png"), 1, 1, [1, 2, 3]);
    let dir = outer.path().join("scene");
    std::fs::create_dir(&dir).unwrap();
    let path = dir.join("scene.pbrt");
    std::fs::write(
        &path,
        "WorldBegin\nTexture \"t\" \"spectrum\" \"imagemap\" \"string filename\" \"../secret.png\"\n",
    )
    .unwrap();
    let err = load_bundle(&path).expect_err("refused");
    assert!(err.to_string().contains("imagemap"), "{err}");
    // Read as a plain file (rayfarm render), the same scene may.
    assert!(parse_pbrt_file(&path).is_ok());
}

#[test]
fn an_obj_material_s_map_kd_becomes_an_image_texture() {
    let dir = tempfile::tempdir().unwrap();
    write_png(&dir.path().join("albedo.png"), 2, 2, [40, 80, 120]);
    std::fs::write(
        dir.path().join("m.mtl"),
        "newmtl painted\nKd 0.8 0.8 0.8\nmap_Kd albedo.png\nnewmtl plain\nKd 0.2 0.3 0.4\n",
    )
    .unwrap();
    let obj = dir.path().join("m.obj");
    std::fs::write(
        &obj,
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
         usemtl painted\nf 1/1 2/2 3/3\nusemtl plain\nf 1/1 3/3 4/4\n",
    )
    .unwrap();
    for p in [load_obj_model(&obj).unwrap(), load_bundle(&obj).unwrap()] {
        let d = &p.description;
        assert_eq!(d.textures.len(), 1);
        let TextureDesc::Image(image) = d.textures[0] else {
            panic!("{:?}", d.textures[0]);
        };
        assert_eq!(image.encoding, ColorEncoding::Srgb);
        assert!(d.assets.contains(&image.asset));
        let reflectances: Vec<_> = d
            .materials
            .iter()
            .map(|m| match m {
                MaterialDesc::Diffuse { reflectance } => *reflectance,
                other => panic!("{other:?}"),
            })
            .collect();
        assert!(
            reflectances.contains(&RgbTexture::Texture(0)),
            "{reflectances:?}"
        );
        assert!(
            reflectances.contains(&RgbTexture::Constant(Vec3::new(0.2, 0.3, 0.4))),
            "{reflectances:?}"
        );
    }
    // A bundle's MTL may not name a texture outside it either.
    let inner = dir.path().join("inner");
    std::fs::create_dir(&inner).unwrap();
    std::fs::write(
        inner.join("m.mtl"),
        "newmtl painted\nmap_Kd ../albedo.png\n",
    )
    .unwrap();
    std::fs::copy(&obj, inner.join("m.obj")).unwrap();
    assert!(load_obj_model(&inner.join("m.obj")).is_ok());
    let err = load_bundle(&inner.join("m.obj")).expect_err("refused");
    assert!(err.to_string().contains("imagemap"), "{err}");
}

#[test]
fn scale_and_mix_textures_read_pbrt_s_parameters() {
    let p = parse(
        "WorldBegin\n\
         Texture \"base\" \"spectrum\" \"constant\" \"rgb value\" [ 0.2 0.4 0.6 ]\n\
         Texture \"mask\" \"float\" \"checkerboard\" \"float tex1\" 0 \"float tex2\" 1\n\
         Texture \"tinted\" \"spectrum\" \"scale\" \"texture tex\" \"base\" \"float scale\" 0.5\n\
         Texture \"blend\" \"spectrum\" \"mix\" \"texture tex1\" \"tinted\" \"rgb tex2\" [ 1 0 0 ]\n\
           \"texture amount\" \"mask\"\n\
         Texture \"plain\" \"spectrum\" \"mix\"\n\
         Material \"diffuse\" \"texture reflectance\" \"blend\"\nShape \"sphere\"",
    );
    let t = &p.description.textures;
    assert_eq!(
        t[2],
        TextureDesc::Scale {
            tex: RgbTexture::Texture(0),
            scale: RgbTexture::Constant(Vec3::splat(0.5)),
        }
    );
    assert_eq!(
        t[3],
        TextureDesc::Mix {
            tex1: RgbTexture::Texture(2),
            tex2: RgbTexture::Constant(Vec3::X),
            amount: RgbTexture::Texture(1),
        }
    );
    // pbrt-v4's defaults: tex1 0, tex2 1, amount 0.5.
    assert_eq!(
        t[4],
        TextureDesc::Mix {
            tex1: RgbTexture::Constant(Vec3::ZERO),
            tex2: RgbTexture::Constant(Vec3::ONE),
            amount: RgbTexture::Constant(Vec3::splat(0.5)),
        }
    );
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
}
