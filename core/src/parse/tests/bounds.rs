//! Every parameter that sizes an allocation or a loop is refused past its bound, with
//! file:line and the parameter's name ([`crate::bounds`]); so are empty scenes.

use super::*;

#[test]
fn a_filter_radius_past_the_bound_is_refused_naming_the_parameter_and_line() {
    for r in ["1e8", "1e30", "inf", "0", "-2"] {
        let src = format!(
            "Camera \"perspective\"\nPixelFilter \"gaussian\" \"float xradius\" {r}\n  \"float yradius\" 1\nWorldBegin"
        );
        let e = parse_err(&src).to_string();
        assert!(
            e.starts_with("inline.pbrt:2:")
                && e.contains("\"float xradius\": must be positive and at most 32 pixels"),
            "{r}: {e}"
        );
    }
    let e = parse_err("PixelFilter \"mitchell\" \"float yradius\" 1e30\nWorldBegin").to_string();
    assert!(e.contains("\"float yradius\""), "{e}");
    let e = parse_err("PixelFilter \"gaussian\" \"float sigma\" 0\nWorldBegin").to_string();
    assert!(
        e.starts_with("inline.pbrt:1:") && e.contains("sigma 0"),
        "{e}"
    );
    let p = parse("PixelFilter \"gaussian\" \"float xradius\" 32\nWorldBegin");
    assert_eq!(p.description.filter.radius, [32.0, 1.5]);
}

#[test]
fn maxdepth_and_photons_past_their_bounds_are_refused() {
    let e = parse_err("Integrator \"path\" \"integer maxdepth\" 100000\nWorldBegin").to_string();
    assert!(
        e.contains("\"integer maxdepth\": must be at most 1024"),
        "{e}"
    );
    let e = parse_err("Integrator \"sppm\" \"integer photonsperiteration\" 2000000000\nWorldBegin")
        .to_string();
    assert!(e.contains("1..=16777216, found 2000000000"), "{e}");
}

#[test]
fn a_texture_whose_lookup_doubles_per_level_is_refused_at_its_line() {
    let mut src = String::from(
        "WorldBegin\nTexture \"t0\" \"spectrum\" \"constant\" \"rgb value\" [1 1 1]\n",
    );
    for i in 1..=40 {
        src += &format!(
            "Texture \"t{i}\" \"spectrum\" \"mix\" \"texture tex1\" \"t{}\" \"texture tex2\" \"t{}\"\n",
            i - 1,
            i - 1
        );
    }
    let e = parse_err(&src).to_string();
    // t10 is the eleventh texture, on line 12: 2^11 - 1 evaluations.
    assert!(
        e.starts_with("inline.pbrt:12:")
            && e.contains("texture \"t10\": texture 10 evaluates 2047"),
        "{e}"
    );
}

#[test]
fn an_empty_scene_or_one_without_world_begin_is_refused_at_a_line() {
    for src in ["", "\n\n", "# only a comment\n"] {
        let e = parse_err(src);
        assert_eq!((e.line, e.column), (1, 1), "{src:?}");
        assert!(e.message.starts_with("the scene is empty"), "{e}");
    }
    let e = parse_err("Camera \"perspective\"\nFilm \"rgb\"\n");
    assert_eq!(e.line, 2);
    assert!(e.message.contains("without WorldBegin"), "{e}");
}

#[test]
fn includes_are_bounded_in_number_not_only_in_depth() {
    // Each file includes the next twice: 2^17 includes, 17 deep.
    let dir = tempfile::tempdir().unwrap();
    for i in 0..17 {
        let next = format!("Include \"f{}.pbrt\"\n", i + 1);
        std::fs::write(dir.path().join(format!("f{i}.pbrt")), next.repeat(2)).unwrap();
    }
    std::fs::write(dir.path().join("f17.pbrt"), "").unwrap();
    let top = dir.path().join("scene.pbrt");
    std::fs::write(&top, "Include \"f0.pbrt\"\nWorldBegin\n").unwrap();
    let e = parse_pbrt_file(&top).unwrap_err().to_string();
    assert!(
        e.contains("more than 65536 Include and Import directives"),
        "{e}"
    );
}

#[test]
fn instancing_cannot_place_more_shapes_than_the_bound() {
    let src = "WorldBegin\nObjectBegin \"o\"\nShape \"sphere\"\nShape \"sphere\"\nShape \"sphere\"\nObjectEnd\n\
               ObjectInstance \"o\"\nObjectInstance \"o\"\nObjectInstance \"o\"\n";
    let mut b = directives::Builder::new(PathBuf::new());
    b.max_shapes = 7;
    let e = b.parse_source(src, Path::new("inline.pbrt")).unwrap_err();
    assert_eq!(e.line, 9, "{e}");
    assert!(e.message.contains("more than 7 shapes"), "{e}");
}
