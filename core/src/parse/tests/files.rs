//! Files and scene-language details as pbrt-v4 accepts them: TGA/HDR/QOI/BMP textures,
//! gzip-compressed includes and meshes (and a gzip bomb), `Import`, named materials
//! used before their definition, the spot light's `conedeltaangle`, and the film's
//! exposure (`iso`, the shutter, `whitebalance`, `sensor`).

use std::io::Write;

use super::*;
use crate::description::{ColorEncoding, ImageTextureDesc};
use crate::texture::{ImageFile, ImageFormat, Texels};

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

/// A 1×1 uncompressed TGA of one BGR texel.
fn tga(rgb: [u8; 3]) -> Vec<u8> {
    let mut b = vec![0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 1, 0, 24, 0];
    b.extend([rgb[2], rgb[1], rgb[0]]);
    b
}

fn image_texture(p: &Parsed, i: usize) -> &ImageTextureDesc {
    match &p.description.textures[i] {
        TextureDesc::Image(t) => t,
        other => panic!("texture {i} is {other:?}"),
    }
}

fn load_in(dir: &Path, scene: &str) -> Result<Parsed, ParseError> {
    let path = dir.join("scene.pbrt");
    std::fs::write(&path, scene).unwrap();
    load(&path)
}

#[test]
fn a_tga_texture_is_read_as_srgb_whatever_its_encoding_says() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("wood.tga"), tga([200, 100, 50])).unwrap();
    let scene = "WorldBegin\n\
        Texture \"a\" \"spectrum\" \"imagemap\" \"string filename\" \"wood.tga\"\n\
        Texture \"b\" \"spectrum\" \"imagemap\" \"string filename\" \"wood.tga\" \"string encoding\" \"linear\"\n\
        Material \"diffuse\" \"texture reflectance\" \"a\"\nShape \"sphere\"\n";
    let p = load_in(dir.path(), scene).unwrap();
    for i in [0, 1] {
        assert_eq!(image_texture(&p, i).encoding, ColorEncoding::Srgb);
    }
    assert!(has_warning(&p, "a TGA is read as sRGB"), "{:?}", p.warnings);
    let asset = image_texture(&p, 0).asset;
    let file = ImageFile::from_asset(p.assets.get(&asset).unwrap()).unwrap();
    assert_eq!(file.format, ImageFormat::Tga);
    assert_eq!(
        file.decode().unwrap().data.texels,
        Texels::U8(vec![200, 100, 50])
    );
}

#[test]
fn a_lying_tga_is_refused_naming_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let mut bad = tga([1, 2, 3]);
    bad[12..16].copy_from_slice(&[0, 64, 0, 64]);
    std::fs::write(dir.path().join("bad.tga"), bad).unwrap();
    let e = load_in(
        dir.path(),
        "WorldBegin\n\nTexture \"a\" \"spectrum\" \"imagemap\" \"string filename\" \"bad.tga\"\n",
    )
    .unwrap_err();
    assert_eq!((e.line, e.column), (3, 1), "{e}");
    assert!(
        e.message
            .starts_with("imagemap \"bad.tga\": not a valid TGA file"),
        "{e}"
    );
}

#[test]
fn gzip_includes_and_meshes_are_decompressed() {
    let dir = tempfile::tempdir().unwrap();
    let ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
               property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
               0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    std::fs::write(dir.path().join("tri.ply.gz"), gzip(ply.as_bytes())).unwrap();
    let part = "Shape \"plymesh\" \"string filename\" \"tri.ply.gz\"\nShape \"sphere\"\n";
    std::fs::write(dir.path().join("part.pbrt.gz"), gzip(part.as_bytes())).unwrap();
    let p = load_in(dir.path(), "WorldBegin\nInclude \"part.pbrt.gz\"\n").unwrap();
    assert_eq!(p.description.shapes.len(), 2);
    assert_eq!(mesh(&p, 0).triangle_count(), 1);
    // The top-level file may be compressed too.
    let top = dir.path().join("top.pbrt.gz");
    std::fs::write(&top, gzip(b"WorldBegin\nShape \"sphere\"\n")).unwrap();
    assert_eq!(load(&top).unwrap().description.shapes.len(), 1);
    // A file that is not gzip under a .gz name says so.
    std::fs::write(dir.path().join("plain.pbrt.gz"), part).unwrap();
    let e = load_in(dir.path(), "WorldBegin\nInclude \"plain.pbrt.gz\"\n").unwrap_err();
    assert!(e.message.contains("not a valid gzip file"), "{e}");
}

#[test]
fn a_gzip_bomb_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    // 8 MiB of blanks in about 8 KiB.
    let bomb = gzip(&vec![b' '; 8 << 20]);
    assert!(bomb.len() < 64 << 10);
    let path = dir.path().join("bomb.pbrt.gz");
    std::fs::write(&path, &bomb).unwrap();
    std::fs::write(dir.path().join("bomb.ply.gz"), &bomb).unwrap();
    let mut b = directives::Builder::new(dir.path().to_path_buf());
    b.max_gunzipped = 1 << 20;
    let e = b
        .parse_source(
            "WorldBegin\nInclude \"bomb.pbrt.gz\"\n",
            Path::new("scene.pbrt"),
        )
        .unwrap_err();
    assert_eq!((e.line, e.column), (2, 1), "{e}");
    assert!(
        e.message.contains("bomb.pbrt.gz")
            && e.message
                .contains("decompresses to more than 1 MiB, the most a compressed file may hold"),
        "{e}"
    );
    let mut b = directives::Builder::new(dir.path().to_path_buf());
    b.max_gunzipped = 1 << 20;
    let e = b
        .parse_source(
            "WorldBegin\nShape \"plymesh\" \"string filename\" \"bomb.ply.gz\"\n",
            Path::new("scene.pbrt"),
        )
        .unwrap_err();
    assert!(
        e.message.contains("bomb.ply.gz") && e.message.contains("more than 1 MiB"),
        "{e}"
    );
}

#[test]
fn import_keeps_definitions_and_not_the_graphics_state() {
    let dir = tempfile::tempdir().unwrap();
    let lib = "MakeNamedMaterial \"red\" \"string type\" \"diffuse\" \"rgb reflectance\" [0.8 0 0]\n\
               Translate 5 0 0\nMaterial \"conductor\"\nShape \"sphere\"\n";
    std::fs::write(dir.path().join("lib.pbrt"), lib).unwrap();
    let p = load_in(
        dir.path(),
        "WorldBegin\nImport \"lib.pbrt\"\nShape \"disk\"\nNamedMaterial \"red\"\nShape \"disk\"\n",
    )
    .unwrap();
    let s = &p.description.shapes;
    assert_eq!(s.len(), 3);
    // The imported sphere moved and is a conductor; what follows the Import is not.
    assert_eq!(origin_of(&p, 0), Vec3::new(5.0, 0.0, 0.0));
    assert_eq!(origin_of(&p, 1), Vec3::ZERO);
    let m = |i: usize| &p.description.materials[s[i].material as usize];
    assert!(matches!(m(0), MaterialDesc::Conductor { .. }));
    assert!(matches!(m(1), MaterialDesc::Diffuse { .. }) && m(1) != m(2));
    // Before the world, and with a scope left open, it is refused at its line.
    let e = load_in(dir.path(), "Import \"lib.pbrt\"\nWorldBegin\n").unwrap_err();
    assert_eq!(e.line, 1);
    assert_eq!(e.message, "Import is only allowed after WorldBegin");
    std::fs::write(dir.path().join("open.pbrt"), "AttributeBegin\n").unwrap();
    let e = load_in(dir.path(), "WorldBegin\nImport \"open.pbrt\"\n").unwrap_err();
    assert!(e.file.ends_with("open.pbrt"), "{e}");
    assert!(
        e.message
            .contains("AttributeBegin is not closed by the end of the file Import'ed at"),
        "{e}"
    );
}

#[test]
fn a_named_material_may_be_used_before_its_definition() {
    let p = parse(
        "WorldBegin\nNamedMaterial \"gold\"\nShape \"sphere\"\n\
         MakeNamedMaterial \"gold\" \"string type\" \"conductor\"\nShape \"disk\"\n\
         NamedMaterial \"gold\"\nShape \"disk\"\n",
    );
    let s = &p.description.shapes;
    let m = |i: usize| &p.description.materials[s[i].material as usize];
    assert!(matches!(m(0), MaterialDesc::Conductor { .. }), "{:?}", m(0));
    assert_eq!((m(0), m(1)), (m(2), m(2)));
    // One never defined is refused where it was first used.
    let e = parse_err("WorldBegin\nShape \"sphere\"\n  NamedMaterial \"nope\"\nShape \"disk\"\n");
    assert_eq!((e.line, e.column), (3, 17), "{e}");
    assert_eq!(
        e.message,
        "named material \"nope\" is not defined (no MakeNamedMaterial \"nope\" in the scene)"
    );
}

#[test]
fn the_spot_light_reads_conedeltaangle_and_not_conedelta() {
    let p = parse(
        "WorldBegin\nLightSource \"spot\" \"float coneangle\" 40 \"float conedeltaangle\" 10\n\
         LightSource \"spot\" \"float conedelta\" 10\n",
    );
    let deltas: Vec<f32> = p
        .description
        .lights
        .iter()
        .map(|l| match l {
            LightDesc::Spot { cone_delta_deg, .. } => *cone_delta_deg,
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(deltas, [10.0, 5.0]);
    assert!(
        has_warning(&p, "inline.pbrt:3:20: unused parameter \"float conedelta\""),
        "{:?}",
        p.warnings
    );
}

#[test]
fn iso_and_the_shutter_interval_scale_the_image_as_pbrt_v4_does() {
    let sensor = |src: &str| parse(src).description.film.sensor;
    let d = sensor("WorldBegin");
    assert_eq!((d.imaging_ratio, d.white_balance), (1.0, None));
    // pbrt-v4 on a uniform grey environment: iso 200 doubles it, a shutter open from
    // 0.25 to 0.75 halves it (its own renders: 0.978 and 0.245 over 0.489 in red).
    let d = sensor(
        "Camera \"perspective\" \"float shutteropen\" 0.25 \"float shutterclose\" 0.75\n\
         Film \"rgb\" \"float iso\" 200 \"float whitebalance\" 5000\nWorldBegin",
    );
    assert_eq!((d.imaging_ratio, d.white_balance), (1.0, Some(5000.0)));
    let d = sensor("Film \"rgb\" \"float iso\" 400\nWorldBegin");
    assert_eq!(d.imaging_ratio, 4.0);
    // A camera sensor other than cie1931 is read as it, white-balanced to 6500 K.
    let p = parse("Film \"rgb\" \"string sensor\" \"canon_eos_100d\"\nWorldBegin");
    assert_eq!(p.description.film.sensor.white_balance, Some(6500.0));
    assert!(has_warning(&p, "read as \"cie1931\""), "{:?}", p.warnings);
    // pbrt-v4 has no Film "exposuretime": an unknown parameter, as it is there.
    let p = parse("Film \"rgb\" \"float exposuretime\" 2\nWorldBegin");
    assert!(has_warning(&p, "unused parameter \"float exposuretime\""));
    assert_eq!(p.description.film.sensor.imaging_ratio, 1.0);
    let e = parse_err("Film \"rgb\" \"float whitebalance\" 100\nWorldBegin");
    assert!(e.message.contains("found 100"), "{e}");
    let e = parse_err("Film \"rgb\" \"float iso\" -1\nWorldBegin");
    assert!(e.message.ends_with("iso must be positive, found -1"), "{e}");
    let e = parse_err("Camera \"perspective\" \"float shutterclose\" 0\nWorldBegin");
    assert!(
        e.message.contains("shutter interval 0 to 0 is empty"),
        "{e}"
    );
}

#[test]
fn a_measured_material_reads_its_file_once_into_an_asset_and_refuses_a_bad_one() {
    use crate::bsdf::measured::{MeasuredTable, synth};
    let dir = tempfile::tempdir().unwrap();
    let table = synth::lambertian(
        &[(400.0, 0.5), (700.0, 0.5)],
        synth::Resolution {
            theta: 3,
            vndf: 8,
            values: 6,
        },
    );
    std::fs::write(dir.path().join("grey.bsdf"), table.to_tensor_file()).unwrap();
    let p = load_in(
        dir.path(),
        "WorldBegin\nMaterial \"measured\" \"string filename\" \"grey.bsdf\"\nShape \"sphere\"\n\
         Material \"measured\" \"string filename\" \"grey.bsdf\"\nShape \"sphere\"",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let MaterialDesc::Measured { asset } = p.description.materials[0] else {
        panic!("{:?}", p.description.materials[0]);
    };
    assert_eq!(p.description.materials[1], p.description.materials[0]);
    assert_eq!(p.description.assets, vec![asset]);
    assert_eq!(
        MeasuredTable::decode(p.assets.get(&asset).unwrap()).unwrap(),
        table
    );
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    let mut cut = table.to_tensor_file();
    cut.truncate(cut.len() / 2);
    std::fs::write(dir.path().join("cut.bsdf"), cut).unwrap();
    let e = load_in(
        dir.path(),
        "WorldBegin\nMaterial \"measured\" \"string filename\" \"cut.bsdf\"",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("scene.pbrt:2:") && e.contains("\"cut.bsdf\": truncated"),
        "{e}"
    );
}

/// pbrt-v4 splices an included file's tokens into the includer's stream: the directive
/// that ends the included file takes the parameters written after the `Include` (as
/// pbrt-v4's smoke-plume gives its grid's `sigma_a` and `sigma_s`), and the includer's
/// directives go on after them.
#[test]
fn an_included_files_last_directive_takes_the_parameters_after_the_include() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("part.pbrt"),
        "Shape \"sphere\"\n# ends here\n",
    )
    .unwrap();
    let p = load_in(
        dir.path(),
        "WorldBegin\nInclude \"part.pbrt\"\n  \"float radius\" 3\nShape \"sphere\"\n",
    )
    .unwrap();
    let kinds: Vec<_> = p.description.shapes.iter().map(|s| &s.kind).collect();
    assert_eq!(
        kinds,
        [
            &ShapeKind::Sphere { radius: 3.0 },
            &ShapeKind::Sphere { radius: 1.0 }
        ]
    );
    // A bad parameter after the Include is reported in the includer, at its own line.
    let e = load_in(
        dir.path(),
        "WorldBegin\nInclude \"part.pbrt\"\n  \"float radius\" \"big\"\n",
    )
    .unwrap_err();
    assert!(e.file.ends_with("scene.pbrt"), "{e}");
    assert_eq!(e.line, 3, "{e}");
    // Nested: the innermost file's last directive reads through both includers.
    std::fs::write(dir.path().join("outer.pbrt"), "Include \"part.pbrt\"\n").unwrap();
    let p = load_in(
        dir.path(),
        "WorldBegin\nInclude \"outer.pbrt\" \"float radius\" 2\n",
    )
    .unwrap();
    assert_eq!(
        p.description.shapes[0].kind,
        ShapeKind::Sphere { radius: 2.0 }
    );
}
