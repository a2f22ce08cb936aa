//! Transforms, scoping, instancing, errors and warnings.

use super::*;

// --- Transforms ----------------------------------------------------------------------

#[test]
fn transform_numbers_are_transposed_so_elements_12_to_14_translate() {
    let p = parse("WorldBegin\nTransform [ 1 0 0 0  0 1 0 0  0 0 1 0  3 4 5 1 ]\nShape \"sphere\"");
    assert_eq!(origin_of(&p, 0), Vec3::new(3.0, 4.0, 5.0));
}

#[test]
fn concat_transform_post_multiplies() {
    let p = parse(
        "WorldBegin\nScale 2 2 2\nConcatTransform [ 1 0 0 0  0 1 0 0  0 0 1 0  1 0 0 1 ]\nShape \"sphere\"",
    );
    // ctm = S * T: the translation is scaled.
    assert_eq!(origin_of(&p, 0), Vec3::new(2.0, 0.0, 0.0));
}

#[test]
fn look_at_before_camera_is_camera_from_world() {
    let p =
        parse("LookAt 0 0 5  0 0 0  0 1 0\nCamera \"perspective\" \"float fov\" 45\nWorldBegin");
    let expected = Mat4::from_cols_array_2d(&[
        [-1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, -1.0, 0.0],
        [0.0, 0.0, 5.0, 1.0],
    ]);
    assert!(
        p.description
            .camera
            .camera_from_world
            .abs_diff_eq(expected, 1e-6)
    );
    assert_eq!(p.description.camera.fov_deg, 45.0);
}

#[test]
fn rotate_turns_a_translation() {
    let p = parse("WorldBegin\nRotate 90 0 0 1\nTranslate 1 0 0\nShape \"sphere\"");
    assert!(
        origin_of(&p, 0).abs_diff_eq(Vec3::Y, 1e-6),
        "{}",
        origin_of(&p, 0)
    );
}

#[test]
fn coord_sys_transform_camera_places_shapes_at_the_camera() {
    let p = parse(
        "LookAt 1 2 3  0 0 0  0 1 0\nCamera \"perspective\"\nWorldBegin\n\
         CoordSysTransform \"camera\"\nShape \"sphere\"\n\
         Translate 9 9 9\nCoordinateSystem \"mine\"\nIdentity\nCoordSysTransform \"mine\"\nShape \"sphere\"",
    );
    assert!(
        origin_of(&p, 0).abs_diff_eq(Vec3::new(1.0, 2.0, 3.0), 1e-5),
        "{}",
        origin_of(&p, 0)
    );
    let second = origin_of(&p, 1);
    let expected = p.description.shapes[0]
        .world_from_object
        .transform_point3(Vec3::splat(9.0));
    assert!(second.abs_diff_eq(expected, 1e-4), "{second} vs {expected}");
}

#[test]
fn attribute_end_restores_transform_material_light_and_orientation() {
    let p = parse(
        "WorldBegin\n\
         MakeNamedMaterial \"a\" \"string type\" \"diffuse\"\n\
         MakeNamedMaterial \"b\" \"string type\" \"dielectric\"\n\
         NamedMaterial \"a\"\n\
         AttributeBegin\n  Translate 1 0 0\n  NamedMaterial \"b\"\n  ReverseOrientation\n\
           AreaLightSource \"diffuse\" \"rgb L\" [ 2 2 2 ] \"float scale\" 3\n  Shape \"sphere\"\n\
         AttributeEnd\n\
         Shape \"sphere\"\n\
         TransformBegin\n  Translate 0 5 0\n  NamedMaterial \"b\"\nTransformEnd\n\
         Shape \"sphere\"",
    );
    let s = &p.description.shapes;
    assert_eq!(origin_of(&p, 0), Vec3::X);
    assert_eq!(s[0].material, 1);
    assert!(s[0].reverse_orientation);
    assert_eq!(s[0].area_light.as_ref().unwrap().radiance, Vec3::splat(6.0));
    assert_eq!(origin_of(&p, 1), Vec3::ZERO);
    assert_eq!(s[1].material, 0);
    assert!(!s[1].reverse_orientation);
    assert!(s[1].area_light.is_none());
    // TransformEnd restores only the CTM: the material stays "b".
    assert_eq!(origin_of(&p, 2), Vec3::ZERO);
    assert_eq!(s[2].material, 1);
}

#[test]
fn object_instances_compose_instance_and_definition_transforms() {
    let p = parse(
        "WorldBegin\n\
         ObjectBegin \"thing\"\n  Translate 1 0 0\n  Shape \"sphere\"\n  Translate 0 1 0\n  Shape \"disk\"\nObjectEnd\n\
         Shape \"sphere\" \"float radius\" 7\n\
         AttributeBegin\n  Scale 2 2 2\n  ObjectInstance \"thing\"\nAttributeEnd\n\
         Translate 0 0 10\nObjectInstance \"thing\"",
    );
    let s = &p.description.shapes;
    // The definition alone adds nothing to the world.
    assert_eq!(s.len(), 5);
    assert_eq!(s[0].kind, ShapeKind::Sphere { radius: 7.0 });
    assert_eq!(origin_of(&p, 1), Vec3::new(2.0, 0.0, 0.0));
    assert_eq!(origin_of(&p, 2), Vec3::new(2.0, 2.0, 0.0));
    assert_eq!(origin_of(&p, 3), Vec3::new(1.0, 0.0, 10.0));
    assert_eq!(origin_of(&p, 4), Vec3::new(1.0, 1.0, 10.0));
}

#[test]
fn unknown_object_instance_is_an_error() {
    let err = parse_err("WorldBegin\nObjectInstance \"nope\"");
    assert!(err.message.contains("\"nope\" is not defined"), "{err}");
    assert_eq!((err.line, err.column), (2, 16));
}

// --- Errors and warnings -------------------------------------------------------------

#[test]
fn errors_name_file_line_and_column() {
    let err =
        parse_err("Film \"rgb\"\n  \"integer xresolution\" [ 10 ]\n    \"float fov\"\nWorldBegin");
    assert_eq!(err.file, Path::new("inline.pbrt"));
    assert_eq!((err.line, err.column), (4, 1));
    assert_eq!(
        err.to_string(),
        "inline.pbrt:4:1: expected '[' or a value after \"float fov\", found 'WorldBegin'"
    );
}

#[test]
fn errors_inside_an_included_file_name_that_file() {
    let err = parse_pbrt_file(&testdata("include_main.pbrt")).unwrap_err();
    assert!(err.file.ends_with("include_child.pbrt"), "{err}");
    assert_eq!((err.line, err.column), (3, 16), "{err}");
    assert!(err.message.contains("expected numbers"), "{err}");
}

#[test]
fn include_shares_the_graphics_state() {
    let p = parse_pbrt_file(&testdata("include_ok.pbrt")).unwrap();
    let s = &p.description.shapes;
    assert_eq!(s.len(), 2);
    assert!(matches!(s[0].kind, ShapeKind::Disk { radius, .. } if radius == 2.0));
    // The material chosen inside the included file stays in effect after it.
    assert_eq!(s[1].material, s[0].material);
    let MaterialDesc::Diffuse { reflectance } = &p.description.materials[s[1].material as usize]
    else {
        panic!()
    };
    assert_eq!(*reflectance, RgbTexture::Constant(Vec3::new(0.8, 0.1, 0.1)));
}

#[test]
fn unknown_directive_shape_and_material_are_errors() {
    let err = parse_err("WorldBegin\n  Frobnicate 3");
    assert_eq!(
        (err.line, err.column, err.message.as_str()),
        (2, 3, "unknown directive 'Frobnicate'")
    );
    assert!(
        parse_err("WorldBegin Shape \"teapot\"")
            .message
            .contains("unknown shape \"teapot\"")
    );
    assert!(
        parse_err("WorldBegin Material \"velvet\"")
            .message
            .contains("\"velvet\"")
    );
    assert!(
        parse_err("WorldBegin LightSource \"laser\"")
            .message
            .contains("\"laser\"")
    );
}

#[test]
fn unused_parameters_warn_with_location() {
    let p = parse("WorldBegin\nShape \"sphere\" \"float radius\" 1\n   \"float bogus\" 2");
    assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
    assert!(
        p.warnings[0].starts_with("inline.pbrt:3:4: unused parameter \"float bogus\""),
        "{}",
        p.warnings[0]
    );
}

#[test]
fn shapes_before_world_begin_and_options_after_are_errors() {
    assert!(
        parse_err("Shape \"sphere\"")
            .message
            .contains("only allowed after WorldBegin")
    );
    assert!(
        parse_err("WorldBegin Camera \"perspective\"")
            .message
            .contains("before WorldBegin")
    );
}

#[test]
fn unclosed_attribute_is_an_error_at_its_begin() {
    let err = parse_err("WorldBegin\n AttributeBegin\nShape \"sphere\"");
    assert_eq!((err.line, err.column), (2, 2));
}

#[test]
fn invalid_meshes_are_errors_at_the_shape() {
    let err = parse_err(
        "WorldBegin\n  Shape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0] \"integer indices\" [0 1 3]",
    );
    assert_eq!((err.line, err.column), (2, 3));
    assert!(err.message.contains("out of range"), "{err}");
    let err = parse_err(
        "WorldBegin Shape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0] \"integer indices\" [0 1 2] \"normal N\" [0 0 1]",
    );
    assert!(err.message.contains("1 normals for 3 vertices"), "{err}");
}

#[test]
fn trianglemesh_with_three_vertices_needs_no_indices() {
    let p = parse("WorldBegin Shape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0]");
    assert_eq!(mesh(&p, 0).indices, vec![0, 1, 2]);
}

/// Motion is not rendered: each `ActiveTransform` that would make a shape move says so
/// (the start-time one as well as the end-time one), and the shape stays where its
/// start-time transform puts it.
#[test]
fn active_transform_that_would_move_a_shape_warns() {
    let p = parse(
        "WorldBegin\nActiveTransform StartTime\nTranslate 1 0 0\nActiveTransform All\nShape \"sphere\"\n",
    );
    assert!(
        has_warning(&p, "start-time transforms are used"),
        "{:?}",
        p.warnings
    );
    assert_eq!(origin_of(&p, 0), glam::Vec3::new(1.0, 0.0, 0.0));
    let p = parse(
        "WorldBegin\nActiveTransform EndTime\nTranslate 1 0 0\nActiveTransform All\nShape \"sphere\"\n",
    );
    assert!(
        has_warning(&p, "end-time transforms are ignored"),
        "{:?}",
        p.warnings
    );
    assert_eq!(origin_of(&p, 0), glam::Vec3::ZERO);
    assert!(
        parse("WorldBegin\nActiveTransform All\nShape \"sphere\"\n")
            .warnings
            .is_empty()
    );
}
