//! Partial quadrics against their analytic answers.

use std::f64::consts::TAU;

use glam::{DVec3, Mat4, Quat, Vec2, Vec3, Vec3A};

use super::*;
use crate::geometry::test_rng::Rng;

fn placed(kind: Quadric, scale: Vec3) -> (QuadricShape, QuadricAccel) {
    let q = QuadricShape {
        world_from_object: Mat4::from_scale_rotation_translation(
            scale,
            Quat::from_euler(glam::EulerRot::XYZ, 0.4, -0.7, 1.2),
            Vec3::new(1.0, -2.0, 3.0),
        ),
        kind,
        flip_normals: false,
    };
    let a = QuadricAccel::new(&q);
    (q, a)
}

fn kinds() -> Vec<Quadric> {
    vec![
        Quadric::Sphere {
            radius: 1.5,
            z_min: -0.6,
            z_max: 1.1,
            phi_max: 4.0,
        },
        Quadric::Cylinder {
            radius: 0.8,
            z_min: -0.5,
            z_max: 1.5,
            phi_max: 5.0,
        },
        Quadric::Disk {
            height: 0.3,
            radius: 1.2,
            inner_radius: 0.4,
            phi_max: 2.5,
        },
    ]
}

/// The object-space point at parameters (u, v) as pbrt-v4 defines them, and its
/// outward normal.
fn at(kind: Quadric, u: f64, v: f64) -> (DVec3, DVec3) {
    match kind {
        Quadric::Sphere {
            radius,
            z_min,
            z_max,
            phi_max,
        } => {
            let r = radius as f64;
            let t0 = (z_min as f64 / r).acos();
            let t1 = (z_max as f64 / r).acos();
            let theta = t0 + v * (t1 - t0);
            let phi = u * phi_max as f64;
            let p = r * DVec3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            );
            (p, p / r)
        }
        Quadric::Cylinder {
            radius,
            z_min,
            z_max,
            phi_max,
        } => {
            let phi = u * phi_max as f64;
            let z = z_min as f64 + v * (z_max as f64 - z_min as f64);
            let n = DVec3::new(phi.cos(), phi.sin(), 0.0);
            (radius as f64 * n + DVec3::Z * z, n)
        }
        Quadric::Disk {
            height,
            radius,
            inner_radius,
            phi_max,
        } => {
            let phi = u * phi_max as f64;
            let rho = radius as f64 - v * (radius as f64 - inner_radius as f64);
            (
                DVec3::new(rho * phi.cos(), rho * phi.sin(), height as f64),
                DVec3::Z,
            )
        }
    }
}

#[test]
fn rays_at_front_facing_points_hit_them_with_pbrt_v4_uv_and_normals() {
    let mut rng = Rng(3);
    for kind in kinds() {
        let (q, a) = placed(kind, Vec3::new(1.3, 0.7, 2.0));
        let m = q.world_from_object.as_dmat4();
        let nm = m.inverse().transpose();
        let mut hits = 0;
        for _ in 0..3000 {
            let (u, v) = (0.01 + 0.98 * rng.f() as f64, 0.01 + 0.98 * rng.f() as f64);
            let (p, n) = at(kind, u, v);
            let target = m.transform_point3(p);
            let nw = nm.transform_vector3(n).normalize();
            // From the front side, within 80° of the normal.
            let (s, t) = coordinate_system(nw.as_vec3a());
            let tilt = (rng.f() as f64 - 0.5) * 2.5;
            let dir =
                (nw + s.as_dvec3() * tilt + t.as_dvec3() * (rng.f() as f64 - 0.5)).normalize();
            let o = target + dir * (0.5 + 3.0 * rng.f() as f64);
            let ray = Ray {
                o: o.as_vec3a(),
                d: (target - o).as_vec3a(),
            };
            let h = a
                .intersect(&ray, f32::INFINITY, 5)
                .unwrap_or_else(|| panic!("{kind:?}: missed (u, v) = ({u}, {v})"));
            hits += 1;
            assert!((h.t - 1.0).abs() < 1e-4, "{kind:?}: t {}", h.t);
            assert!((h.p.as_dvec3() - target).length() < 1e-4);
            assert!(
                (h.n.as_dvec3() - nw).length() < 1e-4,
                "{kind:?}: n {} vs {nw}",
                h.n
            );
            assert!(
                (h.uv.x as f64 - u).abs() < 1e-4 && (h.uv.y as f64 - v).abs() < 1e-4,
                "{kind:?}: uv {} vs ({u}, {v})",
                h.uv
            );
            assert!(h.dpdu.dot(h.n).abs() < 1e-3 * h.dpdu.length());
            // The error box straddles the exact point.
            assert!(
                ((h.p.as_dvec3() - target).abs() - h.p_error.as_dvec3() * 1.01).max_element()
                    < 1e-6
            );
            assert!(
                a.intersect(&ray, 0.999, 5).is_none(),
                "{kind:?}: hit before t_max"
            );
        }
        assert_eq!(hits, 3000);
    }
}

#[test]
fn clipped_away_parts_are_not_hit_and_the_far_side_shows_through() {
    let mut rng = Rng(5);
    for kind in kinds() {
        let (q, a) = placed(kind, Vec3::ONE);
        let m = q.world_from_object.as_dmat4();
        let (mut through, mut far) = (0, 0);
        for _ in 0..2000 {
            // A point of the full quadric beyond φ_max (u in (1, 2π/φ_max)).
            let phi_max = match kind {
                Quadric::Sphere { phi_max, .. }
                | Quadric::Cylinder { phi_max, .. }
                | Quadric::Disk { phi_max, .. } => phi_max as f64,
            };
            let u = 1.0 + 1e-3 + rng.f() as f64 * (TAU / phi_max - 1.0 - 2e-3);
            let (p, n) = at(kind, u, 0.05 + 0.9 * rng.f() as f64);
            let target = m.transform_point3(p);
            let o = target + m.transform_vector3(n) * 2.0;
            let ray = Ray {
                o: o.as_vec3a(),
                d: (target - o).as_vec3a(),
            };
            match a.intersect(&ray, f32::INFINITY, 0) {
                None => through += 1,
                Some(h) => {
                    assert!(
                        h.t > 1.0 + 1e-4,
                        "{kind:?}: hit the clipped part at t {}",
                        h.t
                    );
                    far += 1;
                }
            }
        }
        assert_eq!(through + far, 2000, "{kind:?}");
    }
}

#[test]
fn grazing_and_parallel_rays_are_harmless() {
    let (_, sphere) = placed(kinds()[0], Vec3::ONE);
    let (_, cyl) = placed(kinds()[1], Vec3::ONE);
    let flat = QuadricAccel::new(&QuadricShape {
        world_from_object: Mat4::IDENTITY,
        kind: kinds()[2],
        flip_normals: false,
    });
    // In the disk's plane: never a hit.
    let par = Ray {
        o: Vec3A::new(-3.0, 0.5, 0.3),
        d: Vec3A::X,
    };
    assert!(flat.intersect(&par, f32::INFINITY, 0).is_none());
    // Along the cylinder's axis (a = 0) and tangent to the sphere: no panic, no NaN.
    let axis = Ray {
        o: Vec3A::new(0.0, 0.0, -5.0),
        d: Vec3A::Z,
    };
    let cyl_id = QuadricAccel::new(&QuadricShape {
        world_from_object: Mat4::IDENTITY,
        kind: kinds()[1],
        flip_normals: false,
    });
    assert!(cyl_id.intersect(&axis, f32::INFINITY, 0).is_none());
    let mut rng = Rng(9);
    for _ in 0..2000 {
        let o = (rng.v() - 0.5) * 10.0;
        let d = (rng.v() - 0.5).normalize();
        for a in [&sphere, &cyl] {
            if let Some(h) = a.intersect(&Ray { o, d }, f32::INFINITY, 0) {
                assert!(h.t > 0.0 && h.p.is_finite() && h.n.is_finite() && h.uv.is_finite());
            }
        }
    }
}

#[test]
fn area_sampling_pdf_integrates_to_the_area_under_a_non_uniform_scale() {
    for kind in kinds() {
        let (q, a) = placed(kind, Vec3::new(1.3, 0.7, 2.0));
        let m = q.world_from_object.as_dmat4();
        // World area by quadrature of |∂p/∂u × ∂p/∂v| on a fine (u, v) grid.
        let n = 400;
        let mut area = 0.0;
        for i in 0..n {
            for j in 0..n {
                let (u, v) = ((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64);
                let h = 1e-5;
                let p = |u: f64, v: f64| m.transform_point3(at(kind, u, v).0);
                let du = (p(u + h, v) - p(u - h, v)) / (2.0 * h);
                let dv = (p(u, v + h) - p(u, v - h)) / (2.0 * h);
                area += du.cross(dv).length() / (n * n) as f64;
            }
        }
        let mut inv_pdf = 0.0;
        let k = 200;
        for i in 0..k {
            for j in 0..k {
                let u = Vec2::new((i as f32 + 0.5) / k as f32, (j as f32 + 0.5) / k as f32);
                let (p, nrm, _, pdf) = a.sample_area(u);
                // On the surface, facing out, pdf consistent with the lookup.
                let h = a.hit_at(p, 0);
                assert!((h.n - nrm).length() < 1e-4);
                assert!((a.pdf_area(p) - pdf).abs() < 1e-4 * pdf);
                inv_pdf += 1.0 / pdf as f64;
            }
        }
        let est = inv_pdf / (k * k) as f64;
        assert!(
            (est - area).abs() < 2e-3 * area,
            "{kind:?}: E[1/pdf] {est} vs area {area}"
        );
        // The rough area for power is within 30% even under this skew.
        assert!((a.area() as f64 - area).abs() < 0.3 * area);
    }
}

#[test]
fn sphere_partials_follow_the_weingarten_equations() {
    let a = QuadricAccel::new(&QuadricShape {
        world_from_object: Mat4::IDENTITY,
        kind: kinds()[0],
        flip_normals: false,
    });
    let (p, _) = at(kinds()[0], 0.3, 0.6);
    let d = a.partials(p.as_vec3a());
    // n = p / r on a sphere, so ∂n/∂u = (∂p/∂u) / r and likewise for v.
    assert!((d.dndu - d.dpdu / 1.5).length() < 1e-4 * d.dpdu.length());
    assert!((d.dndv - d.dpdv / 1.5).length() < 1e-4 * d.dpdv.length());
    // ∂p/∂u and ∂p/∂v match finite differences of pbrt-v4's parameterisation.
    let h = 1e-6;
    let du = (at(kinds()[0], 0.3 + h, 0.6).0 - at(kinds()[0], 0.3 - h, 0.6).0) / (2.0 * h);
    let dv = (at(kinds()[0], 0.3, 0.6 + h).0 - at(kinds()[0], 0.3, 0.6 - h).0) / (2.0 * h);
    assert!(
        (d.dpdu.as_dvec3() - du).length() < 1e-3 * du.length(),
        "{} {du}",
        d.dpdu
    );
    assert!(
        (d.dpdv.as_dvec3() - dv).length() < 1e-3 * dv.length(),
        "{} {dv}",
        d.dpdv
    );
    // A cylinder bends in u only.
    let c = QuadricAccel::new(&QuadricShape {
        world_from_object: Mat4::IDENTITY,
        kind: kinds()[1],
        flip_normals: true,
    });
    let (p, _) = at(kinds()[1], 0.5, 0.5);
    let d = c.partials(p.as_vec3a());
    assert!((d.dndu - d.dpdu / 0.8).length() < 1e-4 * d.dpdu.length());
    assert!(d.dndv.length() < 1e-6);
    assert!(
        c.hit_at(p.as_vec3a(), 0).n.dot(p.as_vec3a()) < 0.0,
        "flipped: inwards"
    );
}
