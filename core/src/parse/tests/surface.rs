//! A shape's `alpha`, a material's `displacement` and `normalmap`: pbrt-v4's defaults and
//! clear refusals.

use super::*;
use crate::description::{ColorEncoding, FloatTexture};

/// Writes an 8-bit PNG of `w × h` texels, all `px` (1 or 3 channels).
fn write_png(path: &Path, w: u32, h: u32, px: &[u8]) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(if px.len() == 3 {
        png::ColorType::Rgb
    } else {
        png::ColorType::Grayscale
    });
    enc.set_depth(png::BitDepth::Eight);
    let data: Vec<u8> = (0..w * h).flat_map(|_| px.iter().copied()).collect();
    enc.write_header().unwrap().write_image_data(&data).unwrap();
}

/// Parses `world` (after `WorldBegin`) as a scene file in `dir`.
fn parse_in(dir: &Path, world: &str) -> Result<Parsed, ParseError> {
    let path = dir.join("scene.pbrt");
    std::fs::write(&path, format!("WorldBegin\n{world}\n")).unwrap();
    parse_pbrt_file(&path)
}

#[test]
fn alpha_is_read_as_pbrt_v4_reads_it() {
    let p = parse(
        "WorldBegin
         Texture \"a\" \"float\" \"checkerboard\"
         Shape \"sphere\"
         Shape \"sphere\" \"float alpha\" 1
         Shape \"sphere\" \"float alpha\" 0.25
         Shape \"sphere\" \"texture alpha\" \"a\"",
    );
    let alpha: Vec<_> = p.description.shapes.iter().map(|s| s.alpha).collect();
    assert_eq!(alpha[..3], [None, None, Some(FloatTexture::Constant(0.25))]);
    assert!(
        matches!(alpha[3], Some(FloatTexture::Texture(0))),
        "{alpha:?}"
    );
    let e = parse_err("WorldBegin\nShape \"sphere\" \"texture alpha\" \"nope\"").to_string();
    assert!(
        e.contains("inline.pbrt:2:") && e.contains("\"nope\""),
        "{e}"
    );
}

#[test]
fn displacement_and_normalmap_wrap_the_material() {
    let dir = tempfile::tempdir().unwrap();
    write_png(&dir.path().join("n.png"), 2, 2, &[128, 128, 255]);
    let p = parse_in(
        dir.path(),
        "Texture \"d\" \"float\" \"checkerboard\"
         Material \"diffuse\" \"texture displacement\" \"d\"
         Shape \"sphere\"
         Material \"conductor\" \"string normalmap\" \"n.png\" \"texture displacement\" \"d\"
         Shape \"sphere\"
         Material \"diffuse\"
         Shape \"sphere\"",
    )
    .unwrap();
    let m = &p.description.materials;
    let bumped = |shape: usize| &m[p.description.shapes[shape].material as usize];
    assert!(matches!(
        bumped(0),
        MaterialDesc::Bumped {
            material: 0,
            displacement: Some(FloatTexture::Texture(0)),
            normal_map: None
        }
    ));
    // A normal map wins over a displacement, and is a linear image texture.
    let MaterialDesc::Bumped {
        material,
        displacement: None,
        normal_map: Some(t),
    } = bumped(1)
    else {
        panic!("{:?}", bumped(1))
    };
    assert!(matches!(
        m[*material as usize],
        MaterialDesc::Conductor { .. }
    ));
    match &p.description.textures[*t as usize] {
        TextureDesc::Image(d) => assert_eq!(d.encoding, ColorEncoding::Linear),
        other => panic!("{other:?}"),
    }
    assert!(matches!(bumped(2), MaterialDesc::Diffuse { .. }));
}

#[test]
fn a_bad_normalmap_is_refused_naming_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    write_png(&dir.path().join("grey.png"), 2, 2, &[128]);
    std::fs::write(dir.path().join("broken.png"), b"\x89PNG\r\n\x1a\ntruncated").unwrap();
    for (file, expected) in [
        ("missing.png", "normalmap \"missing.png\": cannot read"),
        ("broken.png", "normalmap \"broken.png\": not a valid PNG"),
        (
            "grey.png",
            "normalmap \"grey.png\": the image must have R, G and B channels",
        ),
        ("n.tif", "\".tif\" image format is not supported"),
    ] {
        let err = parse_in(
            dir.path(),
            &format!("Material \"diffuse\" \"string normalmap\" \"{file}\""),
        )
        .expect_err(file);
        let text = err.to_string();
        assert!(text.contains(expected), "{file}: {text}");
        assert!(text.contains("scene.pbrt:2:"), "{file}: {text}");
    }
}
