//! The inputs the fuzz targets (`fuzz/`) kept, seeds and crashes found and fixed, in
//! `core/testdata/fuzz/<target>/`, through the targets' own entry points again.

use std::path::Path;

use crate::parse::fuzzing;

fn replay(target: &str, run: impl Fn(&[u8])) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("testdata/fuzz")
        .join(target);
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap().path();
        run(&std::fs::read(&path).unwrap());
        n += 1;
    }
    assert!(n > 0, "no inputs in {}", dir.display());
}

#[test]
fn kept_scene_inputs_parse_or_fail_cleanly() {
    replay("scene", |b| {
        let _ = fuzzing::pbrt(&String::from_utf8_lossy(b));
    });
}

#[test]
fn kept_ply_inputs_load_or_fail_cleanly() {
    replay("ply", |b| {
        let _ = fuzzing::ply(b);
    });
}

#[test]
fn kept_obj_inputs_load_or_fail_cleanly() {
    replay("obj", |b| {
        let _ = fuzzing::obj(b);
    });
}

#[test]
fn kept_image_inputs_decode_or_fail_cleanly() {
    replay("image", |b| {
        let _ = fuzzing::image(b);
    });
}

#[test]
fn the_seeds_load_so_the_entry_points_reach_the_parsers() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/fuzz");
    let read = |p: &str| std::fs::read(dir.join(p)).unwrap();
    assert_eq!(
        fuzzing::ply(&read("ply/seed-quad-ascii.ply"))
            .unwrap()
            .triangle_count(),
        4
    );
    assert!(
        fuzzing::obj(&read("obj/seed-tetra.obj"))
            .unwrap()
            .triangle_count()
            >= 4
    );
    let scene = fuzzing::pbrt(&String::from_utf8_lossy(&read(
        "scene/seed-cornell-box.pbrt",
    )));
    assert!(scene.unwrap().description.shapes.len() > 3);
    let image = |p: &str| fuzzing::image(&read(p)).unwrap();
    assert_eq!(image("image/seed-uv-grid.png.bin").width, 128);
    assert_eq!(image("image/seed-grey.jpg.bin").channels, 1);
    assert_eq!(image("image/seed-rgb.pfm.bin").channels, 3);
}
