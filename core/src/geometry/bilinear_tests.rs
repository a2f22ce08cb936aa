//! Bilinear patches against their analytic answers.

use glam::{Vec2, Vec3A};

use super::*;
use crate::geometry::test_rng::Rng;
use crate::geometry::{Accel, Shape};

fn one(p: [Vec3A; 4]) -> BilinearMesh {
    BilinearMesh {
        positions: p.to_vec(),
        indices: vec![0, 1, 2, 3],
        ..Default::default()
    }
}

/// A saddle: p(u, v) = (u, v, k (u − ½)(v − ½)) scaled, a hyperbolic paraboloid.
fn saddle() -> [Vec3A; 4] {
    [
        Vec3A::new(0.0, 0.0, 0.5),
        Vec3A::new(2.0, 0.0, -0.5),
        Vec3A::new(0.0, 2.0, -0.5),
        Vec3A::new(2.0, 2.0, 0.5),
    ]
}

#[test]
fn rays_at_patch_points_hit_them_with_their_uv() {
    let mut rng = Rng(21);
    let corners = saddle();
    let mesh = one(corners);
    for _ in 0..4000 {
        let (u, v) = (rng.f(), rng.f());
        let (q, du, dv) = eval(&corners, u, v);
        let n = du.cross(dv).normalize();
        // From above (the side +n faces), within 60° of it: nothing lies in front.
        let (s, t) = coordinate_system(n);
        let dir = (n + (s * (rng.f() - 0.5) + t * (rng.f() - 0.5)) * 1.5).normalize();
        let side = if rng.f() < 0.5 { 1.0 } else { -1.0 };
        let o = q + dir * side * (0.2 + 2.0 * rng.f());
        let ray = Ray { o, d: q - o };
        let (th, uh, vh) = intersect_patch(&ray, f32::INFINITY, &corners).expect("hit");
        if (th - 1.0).abs() < 1e-4 {
            assert!((uh as f32 - u).abs() < 1e-3 && (vh as f32 - v).abs() < 1e-3);
            let h = surface_hit(&mesh, 0, 0, th, uh as f32, vh as f32);
            assert!((h.p - q).length() < 1e-4);
            assert!(h.n.dot(n) > 0.9999, "normal {} vs {n}", h.n);
            assert!((h.uv - Vec2::new(u, v)).length() < 1e-3);
            assert!(((h.p - q).abs() - h.p_error).max_element() <= 0.0);
        } else {
            // A saddle can be met twice; the nearer meeting comes first.
            assert!(th < 1.0, "t {th}");
        }
    }
}

#[test]
fn a_ray_through_a_shared_edge_of_a_patch_grid_always_hits() {
    // A 6 × 6 grid of patches on the bumpy height field z = 0.3 sin(3x) cos(2y).
    let n = 6;
    let h = |x: f32, y: f32| 0.3 * (3.0 * x).sin() * (2.0 * y).cos();
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (i as f32 / n as f32 * 2.0, j as f32 / n as f32 * 2.0);
            positions.push(Vec3A::new(x, y, h(x, y)));
        }
    }
    let mut indices = Vec::new();
    let at = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            indices.extend([at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)]);
        }
    }
    let mesh = BilinearMesh {
        positions,
        indices,
        ..Default::default()
    };
    let accel = Accel::build(vec![Shape::Bilinear(mesh.clone())]);
    let mut rng = Rng(4);
    let mut misses = 0;
    for k in 0..20_000 {
        // A point on an interior edge, exactly as both neighbours blend it.
        let (i, j) = (
            1 + (rng.f() * (n - 1) as f32) as u32,
            (rng.f() * n as f32) as u32,
        );
        let s = rng.f();
        let (a, b) = if k % 2 == 0 {
            (
                mesh.positions[at(i, j) as usize],
                mesh.positions[at(i, j + 1) as usize],
            )
        } else {
            (
                mesh.positions[at(j, i) as usize],
                mesh.positions[at(j + 1, i) as usize],
            )
        };
        let q = a * (1.0 - s) + b * s;
        let o = q + Vec3A::new(rng.f() - 0.5, rng.f() - 0.5, 2.0 + rng.f());
        let ray = Ray { o, d: q - o };
        match accel.intersect(&ray, f32::INFINITY) {
            Some(hit) => assert!(hit.t <= 1.0 + 1e-4),
            None => misses += 1,
        }
    }
    assert_eq!(misses, 0, "rays through seams missed");
}

#[test]
fn grazing_rays_in_the_plane_of_a_flat_patch_miss_cleanly() {
    let flat = [Vec3A::ZERO, Vec3A::X, Vec3A::Y, Vec3A::new(1.0, 1.0, 0.0)];
    let ray = Ray {
        o: Vec3A::new(-1.0, 0.5, 0.0),
        d: Vec3A::X,
    };
    assert!(intersect_patch(&ray, f32::INFINITY, &flat).is_none());
    let mut rng = Rng(8);
    for _ in 0..5000 {
        let o = (rng.v() - 0.5) * 6.0;
        let d = (rng.v() - 0.5).normalize();
        if let Some((t, u, v)) = intersect_patch(&Ray { o, d }, f32::INFINITY, &saddle()) {
            assert!(t > 0.0 && (0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v));
            let (q, _, _) = eval(&saddle(), u as f32, v as f32);
            assert!((q - (o + d * t)).length() < 1e-4);
        }
    }
}

#[test]
fn area_sampling_pdf_integrates_to_the_area() {
    let rect = [
        Vec3A::new(0.0, 0.0, 1.0),
        Vec3A::new(3.0, 0.0, 1.0),
        Vec3A::new(0.0, 0.0, 2.0),
        Vec3A::new(3.0, 0.0, 2.0),
    ];
    // A bent quad whose corners' differential areas differ by 3×.
    let skew = [
        Vec3A::new(0.0, 0.0, 0.0),
        Vec3A::new(1.0, 0.0, 0.0),
        Vec3A::new(0.0, 1.0, 0.3),
        Vec3A::new(3.0, 2.0, -0.4),
    ];
    for (corners, rectangle) in [(rect, true), (saddle(), false), (skew, false)] {
        let mesh = one(corners);
        let s = PatchSampler::new(&mesh, 0);
        assert_eq!(s.rectangle, rectangle);
        // Area by quadrature of |∂p/∂u × ∂p/∂v|.
        let n = 500;
        let mut area = 0.0f64;
        for i in 0..n {
            for j in 0..n {
                let (_, du, dv) = eval(
                    &corners,
                    (i as f32 + 0.5) / n as f32,
                    (j as f32 + 0.5) / n as f32,
                );
                area += du.cross(dv).length() as f64 / (n * n) as f64;
            }
        }
        let k = 200;
        let mut inv = 0.0f64;
        for i in 0..k {
            for j in 0..k {
                let u = Vec2::new((i as f32 + 0.5) / k as f32, (j as f32 + 0.5) / k as f32);
                let (q, nrm, _, pdf) = s.sample_area(u).unwrap();
                assert!(
                    (s.pdf_area(q) - pdf).abs() < 2e-3 * pdf,
                    "{} vs {pdf}",
                    s.pdf_area(q)
                );
                let (uu, vv) = invert(&corners, q);
                let (_, du, dv) = eval(&corners, uu, vv);
                assert!(nrm.dot(du.cross(dv).normalize()) > 0.999);
                inv += 1.0 / pdf as f64;
            }
        }
        let est = inv / (k * k) as f64;
        assert!((est - area).abs() < 1e-3 * area, "E[1/pdf] {est} vs {area}");
        assert!(
            (s.area() as f64 - area).abs() < 0.02 * area,
            "{} vs {area}",
            s.area()
        );
    }
}

#[test]
fn texture_uvs_reparameterise_and_normals_orient_the_patch() {
    let mut mesh = one(saddle());
    mesh.uvs = vec![
        Vec2::new(0.0, 0.0),
        Vec2::new(2.0, 0.0),
        Vec2::new(0.0, 4.0),
        Vec2::new(2.0, 4.0),
    ];
    let h = surface_hit(&mesh, 0, 0, 1.0, 0.25, 0.5);
    assert!((h.uv - Vec2::new(0.5, 2.0)).length() < 1e-6);
    // s = 2u, t = 4v: ∂p/∂s = ½ ∂p/∂u.
    let (_, du, dv) = eval(&saddle(), 0.25, 0.5);
    let p = partials(&mesh, 0, h.p);
    assert!((p.dpdu - du * 0.5).length() < 1e-5 && (p.dpdv - dv * 0.25).length() < 1e-5);
    // Vertex normals pointing down turn the geometric normal down too.
    mesh.normals = vec![-Vec3A::Z; 4];
    let h = surface_hit(&mesh, 0, 0, 1.0, 0.25, 0.5);
    assert!(h.n.z < 0.0 && h.ns == -Vec3A::Z);
    mesh.normals.clear();
    mesh.flip_normals = true;
    assert!(surface_hit(&mesh, 0, 0, 1.0, 0.25, 0.5).n.z < 0.0);
}

#[test]
fn rectangles_seen_from_near_are_sampled_uniformly_in_solid_angle() {
    let rect = [
        Vec3A::new(-1.0, -0.5, 2.0),
        Vec3A::new(1.5, -0.5, 2.0),
        Vec3A::new(-1.0, 0.5, 2.5),
        Vec3A::new(1.5, 0.5, 2.5),
    ];
    let s = PatchSampler::new(&one(rect), 0);
    let mut rng = Rng(2);
    for o in [
        Vec3A::new(0.1, 0.2, 0.0),
        Vec3A::new(3.0, -2.0, 4.0),
        Vec3A::new(0.0, 0.0, 2.2),
    ] {
        // The solid angle by area sampling: E[cos / (d² pdf_area)].
        let k = 300;
        let mut omega = 0.0f64;
        for i in 0..k {
            for j in 0..k {
                let u = Vec2::new((i as f32 + 0.5) / k as f32, (j as f32 + 0.5) / k as f32);
                let (q, n, _, pdf) = s.sample_area(u).unwrap();
                let d = q - o;
                omega += (n.dot(d).abs() / d.length().powi(3) / pdf) as f64 / (k * k) as f64;
            }
        }
        let (pdf, solid) = s.pdf_from(o, rect[0]);
        assert!(solid);
        assert!(
            ((1.0 / pdf) as f64 - omega).abs() < 2e-3 * omega,
            "{} vs {omega}",
            1.0 / pdf
        );
        // Samples lie on the rectangle, and the ray towards each meets it there.
        for _ in 0..2000 {
            let (q, _, _, _, _) = s.sample_from(o, Vec2::new(rng.f(), rng.f())).unwrap();
            let ray = Ray { o, d: q - o };
            let (t, _, _) = intersect_patch(&ray, 2.0, &rect).expect("sample on the patch");
            assert!((t - 1.0).abs() < 1e-3, "t {t}");
        }
    }
    // Uniform in solid angle: the mean of a function of the direction over the samples
    // is its integral over the rectangle's solid angle (by area sampling) over Ω.
    let o = Vec3A::new(0.1, 0.2, 0.0);
    let f = |w: Vec3A| w.x * w.x + 0.5 * w.y;
    let k = 300;
    let (mut omega, mut integral) = (0.0f64, 0.0f64);
    for i in 0..k {
        for j in 0..k {
            let u = Vec2::new((i as f32 + 0.5) / k as f32, (j as f32 + 0.5) / k as f32);
            let (q, n, _, pdf) = s.sample_area(u).unwrap();
            let d = q - o;
            let dw = (n.dot(d).abs() / d.length().powi(3) / pdf) as f64;
            omega += dw;
            integral += f(d.normalize()) as f64 * dw;
        }
    }
    let mut mean = 0.0f64;
    for i in 0..k {
        for j in 0..k {
            let u = Vec2::new((i as f32 + 0.5) / k as f32, (j as f32 + 0.5) / k as f32);
            let q = s.sample_from(o, u).unwrap().0;
            mean += f((q - o).normalize()) as f64 / (k * k) as f64;
        }
    }
    assert!(
        (mean - integral / omega).abs() < 1e-3 * (integral / omega).abs(),
        "{mean} vs {}",
        integral / omega
    );
}
