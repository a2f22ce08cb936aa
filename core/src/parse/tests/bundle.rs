//! A submitted scene is a bundle: it may name only files inside its own directory.

use super::*;

/// A scene directory holding `scene.pbrt` with `src`, a mesh beside it and one in a
/// subdirectory, and a secret one level up (outside the bundle).
fn bundle(src: &str) -> (tempfile::TempDir, PathBuf) {
    let outer = tempfile::tempdir().unwrap();
    let dir = outer.path().join("scene");
    std::fs::create_dir_all(dir.join("models")).unwrap();
    let ply = std::fs::read(testdata("quad_ascii.ply")).unwrap();
    std::fs::write(dir.join("models/quad.ply"), &ply).unwrap();
    std::fs::write(outer.path().join("secret.ply"), &ply).unwrap();
    std::fs::write(
        dir.join("inc.pbrt"),
        "Shape \"plymesh\" \"string filename\" \"models/quad.ply\"\n",
    )
    .unwrap();
    let path = dir.join("scene.pbrt");
    std::fs::write(&path, src).unwrap();
    (outer, path)
}

fn refusal(src: &str) -> ParseError {
    let (_keep, path) = bundle(src);
    load_bundle(&path).expect_err("a file outside the bundle was read")
}

#[test]
fn files_inside_the_bundle_load_including_through_dot_dot_that_stays_inside() {
    let (_keep, path) = bundle(
        "WorldBegin\nInclude \"inc.pbrt\"\n\
         Shape \"plymesh\" \"string filename\" \"models/../models/./quad.ply\"\n",
    );
    let p = load_bundle(&path).unwrap();
    assert_eq!(p.description.shapes.len(), 2);
}

#[test]
fn a_dot_dot_escape_is_refused_naming_file_line_and_name() {
    let e = refusal("WorldBegin\n\nShape \"plymesh\" \"string filename\" \"../secret.ply\"\n");
    assert!(e.file.ends_with("scene.pbrt"), "{e}");
    assert_eq!(e.line, 3, "{e}");
    assert!(e.message.contains("\"../secret.ply\": climbs out"), "{e}");
    let e = refusal("Include \"models/../../../../etc/passwd\"\n");
    assert!(
        e.message
            .starts_with("Include \"models/../../../../etc/passwd\": climbs out"),
        "{e}"
    );
}

#[test]
fn absolute_names_are_refused_in_a_bundle_but_not_in_a_local_render() {
    let (_keep, path) = bundle("");
    let secret = path.parent().unwrap().parent().unwrap().join("secret.ply");
    let src = format!(
        "WorldBegin\nShape \"plymesh\" \"string filename\" \"{}\"\n",
        secret.display()
    );
    std::fs::write(&path, &src).unwrap();
    let e = load_bundle(&path).unwrap_err();
    assert!(
        e.message.contains("is an absolute path") && e.line == 2,
        "{e}"
    );
    // `rayfarm render` of one's own files may name any file.
    assert_eq!(load(&path).unwrap().description.shapes.len(), 1);
}

#[test]
fn a_link_out_of_the_bundle_is_refused() {
    #[cfg(unix)]
    {
        let (_keep, path) =
            bundle("WorldBegin\nShape \"plymesh\" \"string filename\" \"models/link.ply\"\n");
        let dir = path.parent().unwrap();
        std::os::unix::fs::symlink(dir.join("../secret.ply"), dir.join("models/link.ply")).unwrap();
        let e = load_bundle(&path).unwrap_err();
        assert!(e.message.contains("a link to a file outside"), "{e}");
    }
}

#[test]
fn an_included_file_is_held_to_the_same_bundle() {
    let (_keep, path) = bundle("Include \"inc.pbrt\"\n");
    let dir = path.parent().unwrap();
    std::fs::write(
        dir.join("inc.pbrt"),
        "WorldBegin\nShape \"plymesh\" \"string filename\" \"../secret.ply\"\n",
    )
    .unwrap();
    let e = load_bundle(&path).unwrap_err();
    assert!(e.file.ends_with("inc.pbrt") && e.line == 2, "{e}");
}

#[test]
fn an_obj_models_mtllib_must_stay_inside_too() {
    let outer = tempfile::tempdir().unwrap();
    let dir = outer.path().join("m");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(outer.path().join("x.mtl"), "newmtl a\nKd 1 0 0\n").unwrap();
    let obj = dir.join("model.obj");
    std::fs::write(
        &obj,
        "mtllib ../x.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n",
    )
    .unwrap();
    let e = load_bundle(&obj).unwrap_err();
    assert!(
        e.message.starts_with("mtllib \"../x.mtl\": climbs out"),
        "{e}"
    );
    assert!(load(&obj).is_ok(), "a local render may");
}
