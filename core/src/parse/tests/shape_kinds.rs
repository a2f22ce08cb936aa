//! pbrt-v4's quadrics, bilinear meshes, PLY quads and `loopsubdiv` as the loader reads
//! them: parameters, defaults, what stays a full sphere or disk, and errors.

use std::f32::consts::{FRAC_PI_2, TAU};

use super::*;
use crate::description::Quadric;

fn kind(src: &str) -> ShapeKind {
    parse(&format!("WorldBegin\n{src}")).description.shapes[0]
        .kind
        .clone()
}

#[test]
fn partial_spheres_clamp_order_and_convert_like_pbrt_v4() {
    assert_eq!(
        kind("Shape \"sphere\" \"float radius\" 2"),
        ShapeKind::Sphere { radius: 2.0 }
    );
    // zmin/zmax swapped and beyond the radius are ordered and clamped; phimax in degrees.
    assert_eq!(
        kind(
            "Shape \"sphere\" \"float radius\" 2 \"float zmin\" 5 \"float zmax\" -1 \"float phimax\" 90"
        ),
        ShapeKind::Quadric(Quadric::Sphere {
            radius: 2.0,
            z_min: -1.0,
            z_max: 2.0,
            phi_max: FRAC_PI_2,
        })
    );
    assert_eq!(
        kind("Shape \"disk\" \"float phimax\" 400 \"float innerradius\" 0.5"),
        ShapeKind::Disk {
            height: 0.0,
            radius: 1.0,
            inner_radius: 0.5
        }
    );
    assert_eq!(
        kind("Shape \"disk\" \"float phimax\" 90 \"float height\" 3"),
        ShapeKind::Quadric(Quadric::Disk {
            height: 3.0,
            radius: 1.0,
            inner_radius: 0.0,
            phi_max: FRAC_PI_2,
        })
    );
}

#[test]
fn cylinders_take_pbrt_v4_defaults() {
    assert_eq!(
        kind("Shape \"cylinder\""),
        ShapeKind::Quadric(Quadric::Cylinder {
            radius: 1.0,
            z_min: -1.0,
            z_max: 1.0,
            phi_max: TAU,
        })
    );
    let err = parse_err("WorldBegin\nShape \"cylinder\" \"float radius\" -1");
    assert_eq!((err.line, err.column), (2, 18));
    assert!(err.message.contains("positive"), "{err}");
}

fn patches(parsed: &Parsed, shape: usize) -> MeshData {
    let ShapeKind::Bilinear { asset } = parsed.description.shapes[shape].kind else {
        panic!("shape {shape} is not a bilinear mesh");
    };
    MeshData::decode(parsed.assets.get(&asset).expect("asset held")).unwrap()
}

#[test]
fn bilinear_meshes_read_p_indices_uv_and_n() {
    let p = parse(
        "WorldBegin\nShape \"bilinearmesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0 1 1 0] \
         \"point2 uv\" [0 0 1 0 0 1 1 1] \"normal N\" [0 0 1 0 0 1 0 0 1 0 0 1]",
    );
    let m = patches(&p, 0);
    assert_eq!(m.indices, vec![0, 1, 2, 3]);
    assert_eq!((m.uvs.len(), m.normals.len()), (4, 4));
    let err = parse_err(
        "WorldBegin\n  Shape \"bilinearmesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0 1 1 0 2 2 2] \"integer indices\" [0 1 2]",
    );
    assert_eq!((err.line, err.column), (2, 3));
    assert!(err.message.contains("multiple of 4"), "{err}");
    let err = parse_err("WorldBegin\nShape \"bilinearmesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0]");
    assert!(err.message.contains("indices"), "{err}");
}

#[test]
fn ply_quads_become_patches_beside_the_triangles() {
    let dir = std::env::temp_dir().join(format!("rayfarm-plyquads-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ply = "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n\
               property float z\nelement face 2\nproperty list uchar int vertex_indices\n\
               end_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 2 0\n4 0 1 2 3\n3 1 4 2\n";
    std::fs::write(dir.join("m.ply"), ply).unwrap();
    let scene = dir.join("s.pbrt");
    std::fs::write(
        &scene,
        "WorldBegin\nShape \"plymesh\" \"string filename\" \"m.ply\"\n",
    )
    .unwrap();
    let p = parse_pbrt_file(&scene).unwrap();
    assert_eq!(p.description.shapes.len(), 2);
    assert_eq!(mesh(&p, 0).indices, vec![1, 4, 2]);
    assert_eq!(patches(&p, 1).indices, vec![0, 1, 3, 2]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn loopsubdiv_keeps_the_control_mesh_and_bounds_its_levels() {
    let tet =
        "\"point3 P\" [0 0 0 1 0 0 0 1 0 0 0 1] \"integer indices\" [0 2 1 0 1 3 0 3 2 1 2 3]";
    assert!(matches!(
        kind(&format!("Shape \"loopsubdiv\" {tet}")),
        ShapeKind::LoopSubdiv { levels: 3, .. }
    ));
    let err = parse_err(&format!(
        "WorldBegin\nShape \"loopsubdiv\" \"integer levels\" 12 {tet}"
    ));
    assert_eq!((err.line, err.column), (2, 20));
    assert!(err.message.contains("more than"), "{err}");
    // Two faces wound against each other over one edge: not a consistent manifold.
    let err = parse_err(
        "WorldBegin\nShape \"loopsubdiv\" \"point3 P\" [0 0 0 1 0 0 0 1 0 1 1 0] \"integer indices\" [0 1 2 0 1 3]",
    );
    assert!(err.message.contains("same direction"), "{err}");
}
