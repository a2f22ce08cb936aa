//! Hard cases for ray queries, through the public [`Accel`] API (the BVH and every shape
//! behind it, not one intersection routine alone): rays aimed exactly at the shared edges
//! and vertices of closed meshes, degenerate BVHs (thousands of coincident or stacked
//! triangles), grazing and tangent rays, zero-area and duplicate-vertex triangles.

use glam::{Mat4, Vec3A};
use rayfarm_core::geometry::{Accel, Ray, Shape, Sphere, TriangleMesh, spawn_ray};

/// A deterministic generator (64-bit LCG), uniform in [0, 1).
struct Rng(u64);

impl Rng {
    fn f(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }

    fn unit(&mut self) -> Vec3A {
        loop {
            let v = Vec3A::new(self.f(), self.f(), self.f()) * 2.0 - Vec3A::ONE;
            if v.length_squared() > 1e-4 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }
}

/// An icosphere of radius 1: the icosahedron with each triangle split into four,
/// `levels` times, vertices shared (indexed) and pushed onto the sphere.
fn icosphere(levels: u32) -> TriangleMesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut p: Vec<Vec3A> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3A::new(x, y, z).normalize())
    .collect();
    let mut tris: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut midpoint = |a: u32, b: u32, p: &mut Vec<Vec3A>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                p.push(((p[a as usize] + p[b as usize]) * 0.5).normalize());
                (p.len() - 1) as u32
            })
        };
        let mut next = Vec::new();
        for [a, b, c] in tris {
            let ab = midpoint(a, b, &mut p);
            let bc = midpoint(b, c, &mut p);
            let ca = midpoint(c, a, &mut p);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        tris = next;
    }
    TriangleMesh {
        positions: p,
        indices: tris.into_iter().flatten().collect(),
        ..Default::default()
    }
}

/// The cube [−1, 1]³, each face an `n × n` grid of quads split into two triangles, with
/// vertices shared between faces (so up to six triangles meet at a vertex).
fn grid_cube(n: u32) -> TriangleMesh {
    let mut index = std::collections::HashMap::new();
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    let mut vertex = |p: Vec3A| -> u32 {
        let key = (p * n as f32).round().as_ivec3().to_array();
        *index.entry(key).or_insert_with(|| {
            positions.push(p);
            (positions.len() - 1) as u32
        })
    };
    for axis in 0..3 {
        for side in [-1.0f32, 1.0] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let at = |i: u32, j: u32| {
                let mut p = Vec3A::ZERO;
                p[axis] = side;
                p[u] = -1.0 + 2.0 * i as f32 / n as f32;
                p[v] = -1.0 + 2.0 * j as f32 / n as f32;
                p
            };
            for i in 0..n {
                for j in 0..n {
                    let q = [
                        vertex(at(i, j)),
                        vertex(at(i + 1, j)),
                        vertex(at(i + 1, j + 1)),
                        vertex(at(i, j + 1)),
                    ];
                    indices.extend([q[0], q[1], q[2], q[0], q[2], q[3]]);
                }
            }
        }
    }
    TriangleMesh {
        positions,
        indices,
        ..Default::default()
    }
}

/// Every vertex and every edge midpoint of `mesh`: the points where triangles meet.
fn shared_points(mesh: &TriangleMesh) -> Vec<Vec3A> {
    let mut out = mesh.positions.clone();
    let mut edges = std::collections::HashSet::new();
    for t in mesh.indices.chunks(3) {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            if edges.insert((a.min(b), a.max(b))) {
                out.push((mesh.positions[a as usize] + mesh.positions[b as usize]) * 0.5);
            }
        }
    }
    out
}

/// Fires rays at every shared point of `mesh` (a convex body about the origin, scaled by
/// `scale`, moved by `offset`): from interior points to the target, and from outside
/// along the same lines (beyond the target, looking back in). Either way the line runs
/// through the interior just past the target, so the first crossing is exactly at the
/// target (t = 1 with `d = target − o`): a miss or a later hit is a hole between the
/// triangles that meet there. Returns the rays fired and the failures, described.
fn misses_at_shared_points(mesh: TriangleMesh, scale: f32, offset: Vec3A) -> (usize, Vec<String>) {
    let mut mesh = mesh;
    for p in &mut mesh.positions {
        *p = *p * scale + offset;
    }
    let targets = shared_points(&mesh);
    let accel = Accel::build(vec![Shape::Mesh(mesh)]);
    let mut rng = Rng(7);
    let mut fired = 0;
    let mut misses = Vec::new();
    for &target in &targets {
        let mut interior = vec![offset];
        for _ in 0..3 {
            interior.push(offset + rng.unit() * (0.5 * rng.f()) * scale);
        }
        for q in interior {
            for (o, from_inside) in [
                (q, true),
                (target + (target - q) * (0.5 + 3.0 * rng.f()), false),
            ] {
                let ray = Ray { o, d: target - o };
                fired += 1;
                match accel.intersect(&ray, f32::INFINITY) {
                    Some(h) if (h.t - 1.0).abs() < 1e-4 => {}
                    Some(h) => misses.push(format!(
                        "ray {o} → {target} (from inside: {from_inside}): hit at t = {}",
                        h.t
                    )),
                    None => misses.push(format!(
                        "ray {o} → {target} (from inside: {from_inside}): missed"
                    )),
                }
            }
        }
    }
    (fired, misses)
}

#[test]
fn rays_at_shared_vertices_and_edges_of_an_icosphere_never_miss() {
    for (scale, offset) in [
        (1.0, Vec3A::ZERO),
        (1e-3, Vec3A::ZERO),
        (1e3, Vec3A::new(-2e3, 5e2, 1e3)),
    ] {
        let (fired, misses) = misses_at_shared_points(icosphere(3), scale, offset);
        assert!(
            misses.is_empty(),
            "scale {scale}, offset {offset}: {} of {fired} rays missed, e.g. {:?}",
            misses.len(),
            &misses[..misses.len().min(5)]
        );
    }
}

#[test]
fn rays_at_shared_vertices_and_edges_of_a_triangulated_cube_never_miss() {
    for n in [1, 4] {
        let (fired, misses) = misses_at_shared_points(grid_cube(n), 1.0, Vec3A::ZERO);
        assert!(
            misses.is_empty(),
            "{n}×{n} cube: {} of {fired} rays missed, e.g. {:?}",
            misses.len(),
            &misses[..misses.len().min(5)]
        );
    }
}

#[test]
fn axis_aligned_rays_through_a_cubes_grid_vertices_hit_the_entry_face() {
    // Rays along the axes exactly through the grid's vertices and edges, where four
    // triangles (and, inside the BVH, several zero-thickness boxes) meet at the ray.
    let accel = Accel::build(vec![Shape::Mesh(grid_cube(4))]);
    let mut missed = Vec::new();
    for i in 0..=8 {
        for j in 0..=8 {
            let (x, y) = (-1.0 + 0.25 * i as f32, -1.0 + 0.25 * j as f32);
            for (o, d) in [
                (Vec3A::new(x, y, -10.0), Vec3A::Z),
                (Vec3A::new(x, -10.0, y), Vec3A::Y),
                (Vec3A::new(10.0, x, y), -Vec3A::X),
            ] {
                // Along the cube's own edges a ray grazes two faces: hit or miss are both
                // consistent, but a hit must still be at the entry.
                let on_boundary = x.abs() == 1.0 || y.abs() == 1.0;
                match accel.intersect(&Ray { o, d }, f32::INFINITY) {
                    Some(h) => assert!((h.t - 9.0).abs() < 1e-4, "{o} {d}: t = {}", h.t),
                    None if on_boundary => {}
                    None => missed.push(format!("{o} {d}")),
                }
            }
        }
    }
    assert!(missed.is_empty(), "axis rays missed the cube: {missed:?}");
}

/// `count` copies of one triangle, or (`spacing` > 0) a stack of parallel ones `spacing` apart in z.
fn stacked_triangles(count: u32, spacing: f32) -> TriangleMesh {
    let mut positions = Vec::new();
    for i in 0..count {
        let z = i as f32 * spacing;
        positions.extend([
            Vec3A::new(-1.0, -1.0, z),
            Vec3A::new(1.0, -1.0, z),
            Vec3A::new(0.0, 1.0, z),
        ]);
    }
    TriangleMesh {
        indices: (0..3 * count).collect(),
        positions,
        ..Default::default()
    }
}

#[test]
fn thousands_of_identical_triangles_build_and_every_ray_hits_one() {
    let accel = Accel::build(vec![Shape::Mesh(stacked_triangles(8192, 0.0))]);
    let mut rng = Rng(3);
    for _ in 0..2000 {
        let (u, v) = (rng.f(), rng.f());
        let (u, v) = if u + v > 1.0 {
            (1.0 - u, 1.0 - v)
        } else {
            (u, v)
        };
        let target = Vec3A::new(-1.0, -1.0, 0.0) * (1.0 - u - v)
            + Vec3A::new(1.0, -1.0, 0.0) * u
            + Vec3A::new(0.0, 1.0, 0.0) * v;
        let o = target + Vec3A::new(rng.f() - 0.5, rng.f() - 0.5, 1.0) * 2.0;
        let h = accel
            .intersect(&Ray { o, d: target - o }, f32::INFINITY)
            .unwrap_or_else(|| panic!("ray {o} → {target} missed 8192 coincident triangles"));
        assert!((h.t - 1.0).abs() < 1e-4, "t = {}", h.t);
        assert!(accel.occluded(&Ray { o, d: target - o }, 2.0));
    }
}

#[test]
fn a_stack_of_parallel_triangles_a_micron_apart_yields_the_nearest_from_either_side() {
    let n = 4096;
    let spacing = 1e-6;
    let accel = Accel::build(vec![Shape::Mesh(stacked_triangles(n, spacing))]);
    let mut rng = Rng(11);
    let mut wrong = Vec::new();
    for k in 0..3000 {
        let (x, y) = (rng.f() - 0.5, rng.f() * 0.5 - 0.5);
        // From above, from below, and from inside the stack between layers i and i + 1.
        let (o, d, want) = match k % 3 {
            0 => (Vec3A::new(x, y, 1.0), -Vec3A::Z, n - 1),
            1 => (Vec3A::new(x, y, -1.0), Vec3A::Z, 0),
            _ => {
                let i = (rng.f() * (n - 1) as f32) as u32;
                let z = (i as f32 + 0.5) * spacing;
                (Vec3A::new(x, y, z), Vec3A::Z, i + 1)
            }
        };
        match accel.intersect(&Ray { o, d }, f32::INFINITY) {
            Some(h) if h.prim == want => {}
            Some(h) => wrong.push(format!("{o} {d}: hit layer {} instead of {want}", h.prim)),
            None => wrong.push(format!("{o} {d}: missed the stack")),
        }
    }
    assert!(
        wrong.is_empty(),
        "{} of 3000 rays found the wrong layer: {:?}",
        wrong.len(),
        &wrong[..wrong.len().min(5)]
    );
}

fn big_plane() -> Accel {
    let plane = TriangleMesh {
        positions: vec![
            Vec3A::new(-100.0, -100.0, 0.0),
            Vec3A::new(100.0, -100.0, 0.0),
            Vec3A::new(100.0, 100.0, 0.0),
            Vec3A::new(-100.0, 100.0, 0.0),
        ],
        indices: vec![0, 1, 2, 0, 2, 3],
        ..Default::default()
    };
    Accel::build(vec![Shape::Mesh(plane)])
}

/// A ray descending at `angle` to the plane z = 0 that meets it 10 units along.
fn grazing_ray(angle: f32, y: f32) -> Ray {
    Ray {
        o: Vec3A::new(-50.0, y, 10.0 * angle.sin()),
        d: Vec3A::new(angle.cos(), 0.0, -angle.sin()),
    }
}

#[test]
#[ignore = "open: pbrt-v4's conservative `t <= deltaT` rejection, whose bound grows as 1/det, drops every hit \
            below ~3e-5 rad on a 200-unit quad met 10 units along (1e-5 rad misses, 3e-5 hits)"]
fn a_ray_at_1e_7_radians_to_a_plane_hits_it() {
    let accel = big_plane();
    for angle in [1e-7f32, 1e-6, 1e-5] {
        let h = accel.intersect(&grazing_ray(angle, -3.0), f32::INFINITY);
        assert!(
            h.is_some(),
            "a ray descending at {angle} rad missed the plane"
        );
    }
}

#[test]
fn grazing_rays_at_a_plane_hit_where_expected_or_miss_and_their_spawned_rays_leave() {
    let accel = big_plane();
    for angle in [1e-7f32, 1e-6, 1e-5, 3e-5, 1e-4, 1e-3, 1e-2] {
        for y in [-3.0f32, 0.0, 0.25, 7.5] {
            let ray = grazing_ray(angle, y);
            // Parallel to the plane, just above it: never a hit.
            let parallel = Ray {
                o: ray.o + Vec3A::Z * 1e-3,
                d: Vec3A::X,
            };
            assert!(accel.intersect(&parallel, f32::INFINITY).is_none());
            let Some(h) = accel.intersect(&ray, f32::INFINITY) else {
                // Below ~3e-5 rad the triangle test rejects the hit (see the ignored test).
                assert!(angle < 3e-5, "a ray at {angle} rad missed the plane");
                continue;
            };
            // The plane's z = 0 is exact, so t is off only by rounding of the direction.
            assert!((h.t - 10.0).abs() < 1e-3, "{angle} rad: t = {}", h.t);
            assert!(h.p.is_finite() && h.n.is_finite() && h.p_error.is_finite());
            assert!(
                h.p.z.abs() <= h.p_error.z,
                "p {} off the plane by more than {}",
                h.p,
                h.p_error
            );
            // The mirror direction rises at the same angle: spawned from the hit, it must
            // not find the plane again.
            let r = Vec3A::new(ray.d.x, ray.d.y, -ray.d.z);
            let spawned = spawn_ray(h.p, h.p_error, h.n, r);
            assert!(
                accel.intersect(&spawned, f32::INFINITY).is_none(),
                "the reflected ray at {angle} rad re-hit the plane"
            );
        }
    }
}

#[test]
fn rays_tangent_to_a_sphere_hit_at_the_tangent_point_or_miss_and_never_return_garbage() {
    for (radius, c) in [
        (1.0f32, Vec3A::ZERO),
        (1e-3, Vec3A::new(0.5, 0.0, 0.0)),
        (1e3, Vec3A::new(1e4, -2e4, 3e3)),
    ] {
        let accel = Accel::build(vec![Shape::Sphere(Sphere {
            world_from_object: Mat4::from_translation(c.into()),
            radius,
            flip_normals: false,
        })]);
        let mut rng = Rng(17);
        let (mut hits, mut total) = (0, 0);
        for _ in 0..4000 {
            // A tangent line: a point on the sphere and a direction perpendicular to the
            // radius there; start 3 radii back along it.
            let n = rng.unit();
            let t = n.cross(rng.unit()).normalize();
            let touch = c + n * radius;
            let o = touch - t * 3.0 * radius;
            total += 1;
            if let Some(h) = accel.intersect(&Ray { o, d: t }, f32::INFINITY) {
                hits += 1;
                assert!(
                    h.p.is_finite() && h.n.is_finite() && h.ns.is_finite() && h.dpdu.is_finite(),
                    "non-finite tangent hit {h:?}"
                );
                assert!(
                    ((h.p - c).length() - radius).abs() <= 1e-3 * radius,
                    "tangent hit {} is off the sphere",
                    h.p
                );
                // Close to the tangent point (a chord of a nearly tangent line is short:
                // 1e-3 r of grazing depth spans ±0.045 r).
                assert!(
                    (h.p - touch).length() < 0.1 * radius,
                    "tangent hit {} far from {touch}",
                    h.p
                );
                assert!((h.n.length() - 1.0).abs() < 1e-4);
            }
        }
        // Tangency sits exactly on the decision boundary: f32 rounding makes about half
        // the rays hit. Both outcomes are fine; the test is that none is garbage.
        eprintln!("radius {radius}: {hits} of {total} tangent rays hit");
    }
}

#[test]
fn zero_area_and_duplicate_vertex_triangles_are_never_hit_and_do_not_hide_their_neighbours() {
    // A unit quad (two triangles) plus degenerate triangles lying in it: repeated
    // vertices, collinear vertices, and a needle of width zero along the diagonal.
    let positions = vec![
        Vec3A::new(0.0, 0.0, 0.0),
        Vec3A::new(1.0, 0.0, 0.0),
        Vec3A::new(1.0, 1.0, 0.0),
        Vec3A::new(0.0, 1.0, 0.0),
        Vec3A::new(0.5, 0.5, 0.0),
        Vec3A::new(0.25, 0.25, 0.0),
    ];
    let indices = vec![
        0, 1, 2, 0, 2, 3, // the quad
        0, 0, 1, // duplicate vertex
        4, 4, 4, // a point
        0, 5, 2, // collinear (along the diagonal)
        0, 4, 2, // collinear again
        1, 1, 3, // duplicate across the other diagonal
    ];
    let accel = Accel::build(vec![Shape::Mesh(TriangleMesh {
        positions,
        indices,
        ..Default::default()
    })]);
    let mut rng = Rng(23);
    for k in 0..5000 {
        // Half the rays aim exactly at the degenerate triangles' points and lines.
        let target = match k % 4 {
            0 => Vec3A::new(0.5, 0.5, 0.0),
            1 => {
                let s = rng.f();
                Vec3A::new(s, s, 0.0)
            }
            _ => Vec3A::new(rng.f(), rng.f(), 0.0),
        };
        let o = target + Vec3A::new(rng.f() - 0.5, rng.f() - 0.5, 1.0);
        let h = accel
            .intersect(&Ray { o, d: target - o }, f32::INFINITY)
            .unwrap_or_else(|| panic!("ray at {target} missed the quad"));
        assert!(
            h.prim < 2,
            "ray at {target} hit degenerate triangle {}",
            h.prim
        );
        assert!(h.n.is_finite() && h.dpdu.is_finite() && h.dpdu != Vec3A::ZERO);
    }
}

#[test]
fn at_1e5_from_the_origin_spawned_rays_never_rehit_their_surface_nor_escape_a_closed_cube() {
    // Hit points 1e5 away carry error bounds of ~0.04 (γ(7)·|p|): the spawn offset must
    // use them (a fixed epsilon of 1e-4 is a hundredth of the f32 spacing there, 1/128).
    // What error bounds cannot do is place a point whose error box straddles an edge:
    // within ~0.04 of one, the rounded hit may lie on (or past) the neighbouring face,
    // and a ray leaving towards that face escapes (pbrt-v4's method shares this; the
    // renderer's camera-world space keeps such errors at the camera's scale). Away from
    // edges by more than twice the bound, nothing may escape.
    let offset = Vec3A::new(1e5, -1e5, 1e5);
    let mut cube = grid_cube(2);
    for p in &mut cube.positions {
        *p += offset;
    }
    let accel = Accel::build(vec![Shape::Mesh(cube)]);
    let mut rng = Rng(29);
    let (mut rehits, mut escapes, mut near_edge_escapes) = (0, 0, 0);
    for k in 0..20_000 {
        let o = offset + (Vec3A::new(rng.f(), rng.f(), rng.f()) * 1.6 - Vec3A::splat(0.8));
        let h = accel
            .intersect(&Ray { o, d: rng.unit() }, f32::INFINITY)
            .expect("a ray from inside a closed cube hits it");
        // Back into the cube, grazing every other time.
        let inward = h.n * h.n.dot(o - h.p).signum();
        let mut d = rng.unit();
        if d.dot(inward) < 0.0 {
            d = -d;
        }
        if k % 2 == 0 {
            d = (d - inward * d.dot(inward) + inward * 1e-3).normalize();
        }
        let r = spawn_ray(h.p, h.p_error, h.n, d);
        match accel.intersect(&r, f32::INFINITY) {
            Some(h2) if h2.t < 1e-3 => rehits += 1,
            Some(_) => {}
            None => {
                // Distance of the hit from the nearest edge of its face.
                let q = (h.p - offset).abs();
                let tangential = q - (q * h.n.abs());
                let from_edge = 1.0 - tangential.max_element();
                if from_edge > 2.0 * h.p_error.max_element() {
                    escapes += 1;
                } else {
                    near_edge_escapes += 1;
                }
            }
        }
    }
    eprintln!(
        "{near_edge_escapes} of 20000 spawned rays escaped within the error bound of an edge"
    );
    assert_eq!(
        (rehits, escapes),
        (0, 0),
        "re-hits, and escapes away from edges, at 1e5"
    );
}
