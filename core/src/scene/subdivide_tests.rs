//! Loop subdivision: limit points that do not depend on the level, smoothness, the
//! boundary rules, the normals' orientation, and refusals.

use glam::Vec3;

use super::*;

/// An octahedron wound anticlockwise seen from outside.
fn octahedron() -> MeshData {
    let positions = vec![Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
    let indices = vec![
        0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5,
    ];
    MeshData {
        positions,
        normals: Vec::new(),
        uvs: Vec::new(),
        indices,
    }
}

#[test]
fn limit_points_and_normals_of_kept_vertices_do_not_depend_on_the_level() {
    let m = octahedron();
    let a = loop_subdivide(&m, 2).unwrap();
    let b = loop_subdivide(&m, 5).unwrap();
    assert_eq!(a.triangle_count(), 8 * 16);
    assert_eq!(b.triangle_count(), 8 * 1024);
    // The first vertices of every level are the control vertices' descendants.
    for v in 0..a.positions.len() {
        assert!(
            (a.positions[v] - b.positions[v]).length() < 1e-5,
            "vertex {v}: {} vs {}",
            a.positions[v],
            b.positions[v]
        );
        assert!((a.normals[v] - b.normals[v]).length() < 1e-4);
    }
    // The limit surface is smooth and round-ish: every normal is close to the
    // direction from the centre, on pbrt-v4's side (against the face winding), and
    // the surface shrinks inside the control hull.
    for (p, n) in b.positions.iter().zip(&b.normals) {
        assert!(n.dot(-p.normalize()) > 0.9, "{p} {n}");
        assert!(p.length() < 1.0 && p.length() > 0.4);
    }
    let wound = {
        let i = &b.indices;
        let (p0, p1, p2) = (
            b.positions[i[0] as usize],
            b.positions[i[1] as usize],
            b.positions[i[2] as usize],
        );
        (p1 - p0).cross(p2 - p0)
    };
    assert!(wound.dot(b.normals[b.indices[0] as usize]) < 0.0);
}

#[test]
fn a_flat_open_sheet_stays_flat_with_its_boundary_fixed_by_the_boundary_rules() {
    // Two triangles making the unit square.
    let m = MeshData {
        positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
        normals: Vec::new(),
        uvs: Vec::new(),
        indices: vec![0, 1, 2, 0, 2, 3],
    };
    let s = loop_subdivide(&m, 3).unwrap();
    assert_eq!(s.triangle_count(), 2 * 64);
    for (p, n) in s.positions.iter().zip(&s.normals) {
        assert!(
            p.z.abs() < 1e-7 && (n.z.abs() - 1.0).abs() < 1e-6,
            "{p} {n}"
        );
        assert!(p.x >= -1e-6 && p.x <= 1.0 + 1e-6 && p.y >= -1e-6 && p.y <= 1.0 + 1e-6);
    }
    // pbrt-v4's boundary rules: a corner moves to ¾ of itself and ⅛ of each boundary
    // neighbour, then to its limit with pbrt-v4's ⅕ mask: (0.175, 0.175) after one level.
    let one = loop_subdivide(&m, 1).unwrap();
    assert!((one.positions[0] - Vec3::new(0.175, 0.175, 0.0)).length() < 1e-6);
}

#[test]
fn bad_topology_and_too_many_levels_are_refused() {
    let mut m = octahedron();
    m.indices.swap(0, 1);
    let e = loop_subdivide(&m, 1).unwrap_err();
    assert!(e.contains("same direction"), "{e}");
    let e = loop_subdivide(&octahedron(), 12).unwrap_err();
    assert!(e.contains("more than"), "{e}");
    // A bowtie: two fans meeting at one vertex.
    let bow = MeshData {
        positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, -Vec3::X, -Vec3::Y],
        normals: Vec::new(),
        uvs: Vec::new(),
        indices: vec![0, 1, 2, 0, 3, 4],
    };
    let e = loop_subdivide(&bow, 1).unwrap_err();
    assert!(e.contains("one fan"), "{e}");
}
