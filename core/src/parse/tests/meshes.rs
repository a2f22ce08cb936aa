//! Meshes, assets, OBJ models, and parsers fed hostile input.

use super::*;

// --- Meshes and assets ---------------------------------------------------------------

#[test]
fn plymesh_ascii_and_binary_quads_give_the_same_patches() {
    let src = format!(
        "WorldBegin\nShape \"plymesh\" \"string filename\" \"{}\"\nShape \"plymesh\" \"string filename\" \"{}\"\n\
         Shape \"plymesh\" \"string filename\" \"{}\"",
        testdata("quad_ascii.ply").display(),
        testdata("quad_binary_be.ply").display(),
        testdata("quad_ascii.ply").display(),
    );
    let p = parse(&src);
    // pbrt-v4 reads a PLY file's quads as bilinear patches (corners 0, 1, 3, 2).
    let patches = |i: usize| {
        let ShapeKind::Bilinear { asset } = p.description.shapes[i].kind else {
            panic!("shape {i} is not a bilinear mesh");
        };
        MeshData::decode(p.assets.get(&asset).expect("asset held")).unwrap()
    };
    let (a, b) = (patches(0), patches(1));
    assert_eq!(a.indices, vec![0, 1, 3, 4, 1, 2, 4, 5]);
    assert_eq!(a.indices, b.indices);
    assert_eq!(a.positions, b.positions);
    assert_eq!(a.uvs.len(), 6);
    assert_eq!(b.normals, vec![Vec3::Z; 6]);
    // The same file twice is the same asset; the description lists it once.
    assert_eq!(p.description.shapes[0].kind, p.description.shapes[2].kind);
    assert_eq!(p.description.assets.len(), 2);
}

#[test]
fn identical_meshes_share_an_asset_id_and_different_ones_do_not() {
    let tri = "Shape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0] \"integer indices\" [0 1 2]";
    let other =
        "Shape \"trianglemesh\" \"point3 P\" [0 0 0 2 0 0 0 1 0] \"integer indices\" [0 1 2]";
    let p = parse(&format!(
        "WorldBegin\n{tri}\nTranslate 1 0 0\n{tri}\n{other}"
    ));
    let s = &p.description.shapes;
    assert_eq!(s[0].kind, s[1].kind);
    assert_ne!(s[0].kind, s[2].kind);
    assert_eq!(p.description.assets.len(), 2);
    // And across separate loads (what worker caches rely on).
    let again = parse(&format!("WorldBegin\n{tri}"));
    assert_eq!(again.description.shapes[0].kind, s[0].kind);
}

#[test]
fn objmesh_shapes_use_the_current_material() {
    let p = parse_pbrt_file(&testdata("objmesh.pbrt")).unwrap();
    let s = &p.description.shapes;
    assert_eq!(s.len(), 2);
    assert_eq!(s[0].kind, s[1].kind);
    let m = mesh(&p, 0);
    // Four tetrahedron faces and one quad (two triangles).
    assert_eq!(m.triangle_count(), 6);
    assert_eq!(origin_of(&p, 1), Vec3::new(5.0, 0.0, 0.0));
    assert!(matches!(
        p.description.materials[s[0].material as usize],
        MaterialDesc::Conductor { .. }
    ));
    assert_eq!(p.description.assets.len(), 1);
}

#[test]
fn obj_model_gets_materials_emitters_and_a_framing_camera() {
    let p = load(&testdata("tetra.obj")).unwrap();
    let d = &p.description;
    assert_eq!((d.film.width, d.film.height), (800, 600));
    assert_eq!(d.sampler.samples_per_pixel, 64);
    assert_eq!(d.integrator.max_depth, 8);
    assert_eq!(d.camera.fov_deg, 40.0);
    assert!(matches!(d.filter.kind, FilterKind::Gaussian { .. }));
    let emitters: Vec<_> = d
        .shapes
        .iter()
        .filter_map(|s| s.area_light.clone())
        .collect();
    assert_eq!(emitters.len(), 1);
    assert_eq!(emitters[0].radiance, Vec3::new(4.0, 4.0, 3.0));
    assert!(
        d.lights.is_empty(),
        "an emitter means no added environment light"
    );
    let kinds: Vec<&MaterialDesc> = d
        .shapes
        .iter()
        .map(|s| &d.materials[s.material as usize])
        .collect();
    assert!(kinds.iter().any(|m| matches!(m, MaterialDesc::Diffuse { reflectance: RgbTexture::Constant(c) } if *c == Vec3::new(0.7, 0.5, 0.3))));
    assert!(kinds.iter().any(|m| matches!(
        m,
        MaterialDesc::Conductor {
            spec: ConductorSpec::Reflectance(_),
            ..
        }
    )));
    // The camera looks at the bounding-box centre from +z and slightly above.
    let world_from_camera = d.camera.camera_from_world.inverse();
    let eye = world_from_camera.transform_point3(Vec3::ZERO);
    let forward = world_from_camera.transform_vector3(Vec3::Z).normalize();
    let (lo, hi) = (Vec3::new(-1.0, 0.0, -1.0), Vec3::new(1.0, 3.0, 1.0));
    let centre = 0.5 * (lo + hi);
    assert!(eye.z > centre.z && eye.y > centre.y, "{eye}");
    assert!(forward.abs_diff_eq((centre - eye).normalize(), 1e-5));
    // Bounding sphere fills the vertical fov: distance = r / sin(20°).
    let r = 0.5 * (hi - lo).length();
    assert!(((eye - centre).length() - r / 20f32.to_radians().sin()).abs() < 1e-3);
    // +x of the world is on the right of the image (camera +x).
    assert!(d.camera.camera_from_world.transform_vector3(Vec3::X).x > 0.0);
}

#[test]
fn obj_model_without_emitters_gets_an_environment_light() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tri.obj");
    std::fs::write(&path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let p = load_obj_model(&path).unwrap();
    assert_eq!(
        p.description.lights,
        vec![LightDesc::Infinite {
            spectrum: None,
            radiance: Vec3::ONE
        }]
    );
    assert!(has_warning(&p, "no emitters"), "{:?}", p.warnings);
    assert_eq!(p.description.materials.len(), 1);
}

#[test]
fn load_refuses_other_extensions() {
    let err = load(Path::new("scene.blend")).unwrap_err();
    assert!(err.message.contains(".pbrt"), "{err}");
}

// --- Robustness ----------------------------------------------------------------------

proptest::proptest! {
    #[test]
    fn arbitrary_unicode_never_panics(src in "\\PC{0,120}") {
        let _ = parse_pbrt_str(&src, Path::new("fuzz.pbrt"));
    }

    #[test]
    fn arbitrary_scene_text_never_panics(src in "[A-Za-z\"\\[\\] 0-9.#\\n-]{0,200}") {
        let _ = parse_pbrt_str(&src, Path::new("fuzz.pbrt"));
    }

    #[test]
    fn scene_like_token_soup_never_panics(words in proptest::collection::vec(proptest::sample::select(vec![
        "WorldBegin", "AttributeBegin", "AttributeEnd", "Shape", "\"sphere\"", "\"trianglemesh\"",
        "\"point3 P\"", "\"integer indices\"", "\"float radius\"", "[", "]", "0", "1", "-2.5", "3",
        "ObjectBegin", "ObjectEnd", "ObjectInstance", "\"o\"", "Translate", "LookAt", "Camera",
        "\"perspective\"", "Material", "\"diffuse\"", "\"rgb reflectance\"", "Texture", "\"t\"",
        "\"spectrum\"", "\"checkerboard\"", "\"texture tex1\"", "TransformEnd", "TransformBegin",
    ]), 0..60)) {
        let _ = parse_pbrt_str(&words.join(" "), Path::new("fuzz.pbrt"));
    }

    #[test]
    fn arbitrary_ply_bodies_never_panic(body in proptest::collection::vec(proptest::num::u8::ANY, 0..300), ascii in proptest::bool::ANY) {
        let format = if ascii { "ascii" } else { "binary_little_endian" };
        let mut bytes = format!(
            "ply\nformat {format} 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
             property float z\nelement face 3\nproperty list uchar int vertex_indices\nend_header\n"
        ).into_bytes();
        bytes.extend(body);
        let _ = super::ply::parse_ply(&bytes);
    }
}
