//! Image textures rendered: an 8-bit sRGB image of one colour is that colour's linear
//! reflectance, an image lies upright and unmirrored on a quad with pbrt-v4's `uv`, and
//! a description whose image is missing or broken fails to build with the texture named.

use std::path::Path;

use rayfarm_core::description::{RgbTexture, TextureDesc};
use rayfarm_core::parse::{Parsed, parse_pbrt_file};
use rayfarm_core::render::render_film;
use rayfarm_core::texture::decode_value;
use rayfarm_core::{Bucket, BuildError, Film, SampleRange, Scene};

/// A 2 × 2 quad at z = 0 facing a camera at z = −2 (a 45° view: the quad fills the
/// frame, +x to the right, +y up), under a uniform white sky, so that each pixel's
/// value is the quad's reflectance there.
fn quad_scene(dir: &Path, material: &str, spp: u32) -> Parsed {
    let src = format!(
        "LookAt 0 0 -2  0 0 0  0 1 0\nCamera \"perspective\" \"float fov\" [ 45 ]\n\
         Film \"rgb\" \"integer xresolution\" [ 16 ] \"integer yresolution\" [ 16 ]\n\
         Sampler \"sobol\" \"integer pixelsamples\" [ {spp} ]\n\
         Integrator \"path\" \"integer maxdepth\" [ 5 ]\n\
         WorldBegin\nLightSource \"infinite\" \"rgb L\" [ 1 1 1 ]\n{material}\n\
         Shape \"trianglemesh\" \"point3 P\" [ -1 -1 0  1 -1 0  1 1 0  -1 1 0 ]\n\
           \"point2 uv\" [ 0 0  1 0  1 1  0 1 ] \"integer indices\" [ 0 1 2  0 2 3 ]\n"
    );
    let path = dir.join("quad.pbrt");
    std::fs::write(&path, src).unwrap();
    parse_pbrt_file(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn render(p: &Parsed) -> Film {
    // RGB transport: these compare texels with the reflectances they decode to, exactly.
    let mut desc = p.description.clone();
    desc.integrator.colour = rayfarm_core::description::ColourMode::Rgb;
    let scene = Scene::build(&desc, &p.assets).expect("builds");
    let (w, h) = scene.resolution();
    render_film(
        &scene,
        &Bucket::tiled(w, h, 8, SampleRange::all(scene.spp())),
        2,
        &|_| {},
    )
}

fn write_png(path: &Path, w: u32, h: u32, texels: &[[u8; 3]]) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let data: Vec<u8> = texels.iter().flatten().copied().collect();
    enc.write_header().unwrap().write_image_data(&data).unwrap();
}

#[test]
fn an_srgb_image_of_one_colour_renders_as_its_linear_reflectance() {
    let dir = tempfile::tempdir().unwrap();
    let texel = [188u8, 64, 250];
    write_png(&dir.path().join("flat.png"), 4, 3, &[texel; 12]);
    let textured = render(&quad_scene(
        dir.path(),
        "Texture \"t\" \"spectrum\" \"imagemap\" \"string filename\" \"flat.png\"\n\
         Material \"diffuse\" \"texture reflectance\" \"t\"",
        16,
    ));
    let linear = texel.map(|v| {
        decode_value(
            rayfarm_core::description::ColorEncoding::Srgb,
            v as f32 / 255.0,
        )
    });
    let constant = render(&quad_scene(
        dir.path(),
        &format!(
            "Material \"diffuse\" \"rgb reflectance\" [ {} {} {} ]",
            linear[0], linear[1], linear[2]
        ),
        16,
    ));
    // Same paths; the reflectances differ by bilinear rounding only (an ulp or two).
    for (a, b) in textured.pixels().iter().zip(constant.pixels()) {
        let (a, b) = (a.value(), b.value());
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() <= 1e-5 * b[c].max(1e-3), "{a:?} {b:?}");
        }
    }
    // And that is the reflectance itself, to the noise of 16 samples of a white sky.
    let mean = textured.mean_rgb();
    for c in 0..3 {
        let rel = (mean[c] / linear[c] as f64 - 1.0).abs();
        assert!(rel < 0.02, "channel {c}: {mean:?} against {linear:?}");
    }
}

#[test]
fn an_image_lies_upright_and_unmirrored_on_its_uvs() {
    let dir = tempfile::tempdir().unwrap();
    // Top row red, green; bottom row blue, white.
    let (r, g, b, w) = ([255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]);
    write_png(&dir.path().join("quads.png"), 2, 2, &[r, g, b, w]);
    let film = render(&quad_scene(
        dir.path(),
        "Texture \"t\" \"spectrum\" \"imagemap\" \"string filename\" \"quads.png\" \"string filter\" \"point\"\n\
         Material \"diffuse\" \"texture reflectance\" \"t\"",
        16,
    ));
    let at = |x: u32, y: u32| film.pixel(x, y).value();
    // Within a sixteen-sample pixel's noise of the texel (no channel confused).
    let near = |v: [f64; 3], e: [f64; 3]| v.iter().zip(e).all(|(a, b)| (a - b).abs() < 0.25);
    // Pixel rows run down the image, as image rows do.
    assert!(near(at(3, 3), [1.0, 0.0, 0.0]), "top left {:?}", at(3, 3));
    assert!(
        near(at(12, 3), [0.0, 1.0, 0.0]),
        "top right {:?}",
        at(12, 3)
    );
    assert!(
        near(at(3, 12), [0.0, 0.0, 1.0]),
        "bottom left {:?}",
        at(3, 12)
    );
    assert!(
        near(at(12, 12), [1.0, 1.0, 1.0]),
        "bottom right {:?}",
        at(12, 12)
    );
}

#[test]
fn a_missing_or_broken_image_fails_the_build_naming_its_texture() {
    let dir = tempfile::tempdir().unwrap();
    write_png(&dir.path().join("one.png"), 1, 1, &[[9, 9, 9]]);
    let p = quad_scene(
        dir.path(),
        "Texture \"c\" \"spectrum\" \"constant\" \"rgb value\" [ 1 1 1 ]\n\
         Texture \"t\" \"spectrum\" \"imagemap\" \"string filename\" \"one.png\"\n\
         Material \"diffuse\" \"texture reflectance\" \"t\"",
        1,
    );
    assert!(matches!(
        &p.description.materials[0],
        rayfarm_core::description::MaterialDesc::Diffuse {
            reflectance: RgbTexture::Texture(1)
        }
    ));
    let TextureDesc::Image(image) = p.description.textures[1] else {
        panic!("texture 1 is the image");
    };
    let mut without = p.assets.clone();
    without.remove(&image.asset);
    let missing = Scene::build(&p.description, &without).err();
    assert!(
        matches!(missing, Some(BuildError::MissingImage(id, 1)) if id == image.asset),
        "{missing:?}"
    );
    let mut broken = without;
    let mut bytes = p.assets.get(&image.asset).unwrap().to_vec();
    bytes.pop();
    let id = broken.insert(bytes);
    let mut desc = p.description.clone();
    if let TextureDesc::Image(i) = &mut desc.textures[1] {
        i.asset = id;
    }
    let err = Scene::build(&desc, &broken).err().expect("refused");
    assert!(
        err.to_string().contains("(texture 1) is not a valid image"),
        "{err}"
    );
}
