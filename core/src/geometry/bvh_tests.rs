//! The BVH against brute force, deep trees and degenerate scenes.

use super::*;
use crate::geometry::node::{Lanes4, Scalar};
use crate::geometry::{Disk, Sphere, TriangleMesh};
use glam::UVec2;
use glam::{Mat4, Quat, Vec3};
use obvhs::bvh2::node::Bvh2Node;

use crate::geometry::test_rng::Rng;

/// A stack that records how deep it got.
struct CountingStack {
    inner: SpillStack<INLINE_STACK>,
    len: usize,
    high_water: usize,
}
impl TraversalStack for CountingStack {
    fn push(&mut self, v: UVec2) {
        self.len += 1;
        self.high_water = self.high_water.max(self.len);
        self.inner.push(v);
    }
    fn pop(&mut self) -> Option<UVec2> {
        self.len = self.len.saturating_sub(1);
        self.inner.pop()
    }
}

fn soup(rng: &mut Rng, n: usize) -> TriangleMesh {
    let mut positions = Vec::new();
    for _ in 0..n {
        let c = rng.v() * 10.0 - 5.0;
        let s = 0.05 + 1.5 * rng.f() * rng.f();
        for _ in 0..3 {
            positions.push(c + (rng.v() - 0.5) * s);
        }
    }
    TriangleMesh {
        indices: (0..3 * n as u32).collect(),
        positions,
        ..Default::default()
    }
}

fn quadrics(rng: &mut Rng) -> Vec<Shape> {
    let mut out = Vec::new();
    for i in 0..24 {
        let m = Mat4::from_scale_rotation_translation(
            Vec3::new(0.2 + rng.f(), 0.2 + 2.0 * rng.f(), 0.1 + rng.f()),
            Quat::from_euler(
                glam::EulerRot::XYZ,
                rng.f() * 6.0,
                rng.f() * 6.0,
                rng.f() * 6.0,
            ),
            Vec3::from(rng.v() * 10.0 - 5.0),
        );
        if i % 6 == 5 {
            // Partial quadrics and a bent patch mesh share the tree.
            out.push(Shape::Quadric(crate::geometry::QuadricShape {
                world_from_object: m,
                kind: crate::description::Quadric::Cylinder {
                    radius: 0.5 + rng.f(),
                    z_min: -0.5,
                    z_max: rng.f(),
                    phi_max: 1.0 + 5.0 * rng.f(),
                },
                flip_normals: false,
            }));
            let c = rng.v() * 10.0 - 5.0;
            out.push(Shape::Bilinear(crate::geometry::BilinearMesh {
                positions: (0..6).map(|_| c + rng.v() * 2.0).collect(),
                indices: vec![0, 1, 2, 3, 2, 3, 4, 5],
                ..Default::default()
            }));
            continue;
        }
        out.push(if i % 2 == 0 {
            Shape::Sphere(Sphere {
                world_from_object: m,
                radius: 0.3 + rng.f(),
                flip_normals: i % 4 == 0,
            })
        } else {
            Shape::Disk(Disk {
                world_from_object: m,
                height: rng.f() - 0.5,
                radius: 0.5 + rng.f(),
                inner_radius: 0.3 * rng.f(),
                flip_normals: i % 3 == 0,
            })
        });
    }
    out
}

fn random_ray(rng: &mut Rng) -> Ray {
    let o = rng.v() * 16.0 - 8.0;
    let d = (rng.v() - 0.5) * (0.1 + 3.0 * rng.f());
    Ray { o, d }
}

fn same_hit(a: &Option<SurfaceHit>, b: &Option<SurfaceHit>) -> bool {
    match (a, b) {
        (None, None) => true,
        // Equal t: the same primitive, or a genuine tie (then either is right).
        (Some(a), Some(b)) => a.t == b.t,
        _ => false,
    }
}

#[test]
fn closest_hit_matches_brute_force_on_a_soup_with_quadrics() {
    let mut rng = Rng(7);
    let mut shapes = vec![Shape::Mesh(soup(&mut rng, 3000))];
    shapes.extend(quadrics(&mut rng));
    shapes.push(Shape::Mesh(soup(&mut rng, 500)));
    let accel = Accel::build(shapes);
    let (mut hits, mut analytic) = (0, 0);
    for i in 0..6000 {
        let ray = random_ray(&mut rng);
        let t_max = if i % 3 == 0 {
            f32::INFINITY
        } else {
            20.0 * rng.f()
        };
        let fast = accel.intersect(&ray, t_max);
        let slow = accel.intersect_brute(&ray, t_max);
        assert!(same_hit(&fast, &slow), "ray {i}: {fast:?} vs {slow:?}");
        // Every node-test variant finds the same closest t.
        let t = |h: Option<(u32, Candidate)>| h.map(|(_, c)| c.t());
        let mut st = SpillStack::<INLINE_STACK>::new();
        assert_eq!(
            t(accel.traverse::<false, _, Scalar>(&ray, t_max, &mut st)),
            fast.map(|h| h.t)
        );
        assert_eq!(
            t(accel.traverse::<false, _, Lanes4>(&ray, t_max, &mut st)),
            fast.map(|h| h.t)
        );
        assert_eq!(accel.occluded(&ray, t_max), fast.is_some(), "ray {i}");
        if let Some(h) = fast {
            hits += 1;
            assert!(h.t > 0.0 && h.t < t_max);
            if !matches!(accel.shapes()[h.shape as usize], Shape::Mesh(_)) {
                analytic += 1;
            }
        }
    }
    assert!(
        hits > 600 && analytic > 200,
        "{hits} hits, {analytic} on quadrics"
    );
}

#[test]
fn spilling_stack_gives_the_same_answers_as_the_inline_one() {
    let mut rng = Rng(11);
    let accel = Accel::build(vec![Shape::Mesh(soup(&mut rng, 5000))]);
    for _ in 0..3000 {
        let ray = random_ray(&mut rng);
        let a =
            accel.traverse::<false, _, Scalar>(&ray, f32::INFINITY, &mut SpillStack::<1>::new());
        let b = accel.traverse::<false, _, Scalar>(
            &ray,
            f32::INFINITY,
            &mut SpillStack::<INLINE_STACK>::new(),
        );
        assert_eq!(a.map(|(s, c)| (s, c.t())), b.map(|(s, c)| (s, c.t())));
    }
}

/// A chain of `levels` inner nodes, each with a 32-leaf balanced subtree beside the
/// rest of the chain: after CWBVH collapse every wide level has several inner
/// children on the ray, so the stack grows with depth.
fn deep_chain(levels: usize) -> Accel {
    const PER: usize = 32;
    let mut tris = Vec::new();
    for k in 0..levels {
        for j in 0..PER {
            let z = -(k as f32) - j as f32 / PER as f32;
            let w = 1.0 + 0.01 * j as f32;
            tris.push([
                Vec3A::new(-w, -w, z),
                Vec3A::new(w, -w, z),
                Vec3A::new(0.0, w, z),
            ]);
        }
    }
    let aabbs: Vec<Aabb> = tris
        .iter()
        .map(|t| Aabb::new(t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2])))
        .collect();
    let mut nodes = vec![Bvh2Node::default()];
    let mut prims = Vec::new();
    fn balanced(
        nodes: &mut Vec<Bvh2Node>,
        prims: &mut Vec<u32>,
        aabbs: &[Aabb],
        at: usize,
        lo: usize,
        hi: usize,
    ) -> Aabb {
        if hi - lo == 1 {
            prims.push(lo as u32);
            nodes[at] = Bvh2Node::new(aabbs[lo], 1, prims.len() as u32 - 1);
            return aabbs[lo];
        }
        let first = nodes.len();
        nodes.extend([Bvh2Node::default(); 2]);
        let mid = (lo + hi) / 2;
        let a = balanced(nodes, prims, aabbs, first, lo, mid);
        let b = balanced(nodes, prims, aabbs, first + 1, mid, hi);
        let u = a.union(&b);
        nodes[at] = Bvh2Node::new(u, 0, first as u32);
        u
    }
    let mut at = 0;
    for k in 0..levels {
        let sub = (k * PER, (k + 1) * PER);
        if k + 1 == levels {
            balanced(&mut nodes, &mut prims, &aabbs, at, sub.0, sub.1);
            break;
        }
        let first = nodes.len();
        nodes.extend([Bvh2Node::default(); 2]);
        balanced(&mut nodes, &mut prims, &aabbs, first, sub.0, sub.1);
        // The chain node's box: everything from this level down.
        let rest = aabbs[sub.0..].iter().fold(Aabb::INVALID, |a, b| a.union(b));
        nodes[at] = Bvh2Node::new(rest, 0, first as u32);
        at = first + 1;
    }
    let bvh2 = Bvh2 {
        nodes,
        primitive_indices: prims,
        ..Default::default()
    };
    let mesh = TriangleMesh {
        positions: tris.iter().flatten().copied().collect(),
        indices: (0..3 * tris.len() as u32).collect(),
        ..Default::default()
    };
    let refs: Vec<PrimRef> = (0..tris.len() as u32)
        .map(|i| PrimRef { shape: 0, prim: i })
        .collect();
    let bounds = (Vec3A::splat(-1e3), Vec3A::splat(1e3));
    Accel::assemble(
        vec![Shape::Mesh(mesh)],
        &bvh2,
        &tris,
        &refs,
        Vec::new(),
        bounds,
    )
}

#[test]
fn pathological_deep_tree_needs_a_deep_stack_and_loses_no_hit() {
    let levels = 700;
    let accel = deep_chain(levels);
    let mut deepest = 0;
    for (i, (o, d)) in [
        (Vec3A::new(0.1, 0.1, 5.0), -Vec3A::Z),
        (Vec3A::new(0.1, 0.1, -(levels as f32) - 5.0), Vec3A::Z),
        (
            Vec3A::new(-0.2, 0.3, -(levels as f32) - 5.0),
            Vec3A::new(0.0001, 0.0, 1.0),
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let ray = Ray { o, d };
        let mut st = CountingStack {
            inner: SpillStack::new(),
            len: 0,
            high_water: 0,
        };
        let got = accel
            .traverse::<false, _, Scalar>(&ray, f32::INFINITY, &mut st)
            .map(|(_, c)| c.t());
        let want = accel.intersect_brute(&ray, f32::INFINITY).map(|h| h.t);
        assert_eq!(got, want, "ray {i}");
        assert!(got.is_some());
        deepest = deepest.max(st.high_water);
        // Any-hit must also find something whatever the order.
        assert!(accel.occluded(&ray, f32::INFINITY));
    }
    assert!(
        deepest > 32,
        "the tree should need more than 32 stack entries, got {deepest}"
    );
    assert!(
        deepest > INLINE_STACK,
        "and spill past the inline part, got {deepest}"
    );
}

#[test]
fn empty_and_single_shape_scenes_work() {
    let empty = Accel::build(Vec::new());
    let ray = Ray {
        o: Vec3A::ZERO,
        d: Vec3A::X,
    };
    assert!(empty.intersect(&ray, f32::INFINITY).is_none() && !empty.occluded(&ray, f32::INFINITY));
    let one = Accel::build(vec![Shape::Sphere(Sphere {
        world_from_object: Mat4::from_translation(Vec3::new(5.0, 0.0, 0.0)),
        radius: 1.0,
        flip_normals: false,
    })]);
    let h = one.intersect(&ray, f32::INFINITY).unwrap();
    assert!((h.t - 4.0).abs() < 1e-5 && h.shape == 0);
    assert!(
        (one.bounds().0 - Vec3A::new(4.0, -1.0, -1.0))
            .abs()
            .max_element()
            < 1e-3
    );
    // A degenerate triangle and a NaN one are harmless.
    let bad = TriangleMesh {
        positions: vec![
            Vec3A::ZERO,
            Vec3A::X,
            Vec3A::X * 2.0,
            Vec3A::splat(f32::NAN),
        ],
        indices: vec![0, 1, 2, 0, 1, 3, 0, 1, 9],
        ..Default::default()
    };
    let a = Accel::build(vec![Shape::Mesh(bad)]);
    assert!(
        a.intersect(
            &Ray {
                o: Vec3A::new(0.5, 0.0, 1.0),
                d: -Vec3A::Z
            },
            f32::INFINITY
        )
        .is_none()
    );
}
