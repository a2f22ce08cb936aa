//! Analytic spheres: intersection in object space and the resulting [`SurfaceHit`].
//!
//! Owns the quadric solve and pbrt-v4's sphere parameterisation (u = φ/2π,
//! v = (θ − π)/(−π)), the reprojection of the hit onto the surface and its error bound.
//! The solve runs in f64 on the object-space ray, which keeps a spawned ray (whose
//! origin sits just off the surface) from finding its own surface again.

use glam::{DVec3, Vec2, Vec3A};

use super::transform::{ShapeTransform, coordinate_system};
use super::{Ray, Sphere, SurfaceHit, gamma};

/// A sphere prepared for ray queries.
#[derive(Clone, Debug)]
pub struct SphereAccel {
    /// Object ↔ world.
    xf: ShapeTransform,
    /// Radius (> 0 for anything to be hit).
    radius: f64,
    /// Normals point inwards.
    flip: bool,
    /// World centre, for the f32 rejection test before the f64 solve.
    center: Vec3A,
    /// Squared radius of a world sphere that contains the (possibly ellipsoidal) shape,
    /// rounded up: rays that pass clearly outside it cannot hit.
    bound_r2: f32,
}

impl SphereAccel {
    /// Precomputes the transforms.
    pub fn new(s: &Sphere) -> Self {
        let m = s.world_from_object.as_dmat4();
        // σ_max² of the linear part is the largest eigenvalue of AᵀA, at most its largest
        // absolute row sum (Gershgorin): exact for a similarity, an upper bound otherwise.
        let a = [
            m.x_axis.truncate(),
            m.y_axis.truncate(),
            m.z_axis.truncate(),
        ];
        let sigma2 = (0..3)
            .map(|i| (0..3).map(|j| a[i].dot(a[j]).abs()).sum::<f64>())
            .fold(0.0, f64::max);
        let r = s.radius as f64;
        Self {
            xf: ShapeTransform::new(s.world_from_object),
            radius: r,
            flip: s.flip_normals,
            center: m.w_axis.truncate().as_vec3a(),
            bound_r2: (r * r * sigma2 * (1.0 + 1e-4)) as f32 * (1.0 + 1e-6),
        }
    }

    /// Whether the ray clearly misses the bounding sphere (or leaves it behind), by a
    /// margin far above the rounding of this f32 test: such rays have no root in the
    /// f64 solve either, and most rays that reach a sphere's leaf miss it. NaN never
    /// rejects.
    #[inline(always)]
    fn clearly_misses(&self, ray: &Ray) -> bool {
        let oc = ray.o - self.center;
        let dd = ray.d.length_squared();
        let b = oc.dot(ray.d);
        let oc2 = oc.length_squared();
        // The components of `v` below err by a few ε·|oc|, so |v|² errs by far less
        // than this slack.
        let limit = self.bound_r2 + 1e-5 * oc2;
        if b > 0.0 && oc2 > limit {
            // Outside and moving away.
            return true;
        }
        if dd == 0.0 {
            return false;
        }
        let v = oc - (b / dd) * ray.d;
        v.length_squared() > limit
    }

    /// World-space bounds.
    pub fn bounds(&self) -> (Vec3A, Vec3A) {
        let r = self.radius as f32;
        let (lo, hi) = self.xf.bounds_to_world(Vec3A::splat(-r), Vec3A::splat(r));
        let pad = (hi - lo) * 1e-6;
        (lo - pad, hi + pad)
    }

    /// The nearest root t in (0, t_max), and the object-space ray.
    #[inline]
    pub fn intersect_t(&self, ray: &Ray, t_max: f32) -> Option<(f32, DVec3)> {
        if self.clearly_misses(ray) {
            return None;
        }
        self.solve(ray, t_max)
    }

    /// [`SphereAccel::intersect_t`]'s f64 solve. Kept out of line: the traversal that
    /// inlines the rejection test stays small.
    #[inline(never)]
    fn solve(&self, ray: &Ray, t_max: f32) -> Option<(f32, DVec3)> {
        let r = self.xf.ray_to_object(ray);
        let a = r.d.length_squared();
        if a == 0.0 || !a.is_finite() {
            return None;
        }
        let b = 2.0 * r.d.dot(r.o);
        let c = r.o.length_squared() - self.radius * self.radius;
        // Discriminant via the distance of the closest approach (pbrt-v4 §6.8.4).
        let v = r.o - (b / (2.0 * a)) * r.d;
        let len = v.length();
        let disc = 4.0 * a * (self.radius + len) * (self.radius - len);
        if disc < 0.0 {
            return None;
        }
        let root = disc.sqrt();
        let q = if b < 0.0 {
            -0.5 * (b - root)
        } else {
            -0.5 * (b + root)
        };
        let (mut t0, mut t1) = (q / a, c / q);
        if t0 > t1 {
            std::mem::swap(&mut t0, &mut t1);
        }
        let t_max = t_max as f64;
        let t = if t0 > 0.0 && t0 < t_max {
            t0
        } else if t1 > 0.0 && t1 < t_max {
            t1
        } else {
            return None;
        };
        let tf = t as f32;
        if !(tf > 0.0 && (tf as f64) < t_max) {
            return None;
        }
        Some((tf, r.o + t * r.d))
    }

    /// The hit at object-space point `p_obj` (on or near the sphere).
    pub fn surface_hit(&self, t: f32, p_obj: DVec3, shape: u32) -> SurfaceHit {
        let len = p_obj.length();
        let p64 = if len > 0.0 {
            p_obj * (self.radius / len)
        } else {
            DVec3::new(0.0, 0.0, self.radius)
        };
        let p = p64.as_vec3a();
        let p_err = gamma(5) * p.abs();
        let r = self.radius as f32;
        let mut phi = p.y.atan2(p.x);
        if phi < 0.0 {
            phi += std::f32::consts::TAU;
        }
        let cos_theta = (p.z / r).clamp(-1.0, 1.0);
        let theta = cos_theta.acos();
        let u = phi / std::f32::consts::TAU;
        let v = (theta - std::f32::consts::PI) / -std::f32::consts::PI;
        let dpdu_obj = Vec3A::new(
            -std::f32::consts::TAU * p.y,
            std::f32::consts::TAU * p.x,
            0.0,
        );
        let mut n_obj = (p64 / self.radius).as_vec3a();
        if self.flip {
            n_obj = -n_obj;
        }
        let (wp, we) = self.xf.point_to_world(p, p_err);
        let n = self.xf.normal_to_world(n_obj).normalize();
        let mut dpdu = self.xf.vector_to_world(dpdu_obj);
        if dpdu.length_squared() == 0.0 || !dpdu.is_finite() {
            dpdu = coordinate_system(n).0;
        }
        SurfaceHit {
            t,
            p: wp,
            p_error: we,
            n,
            ns: n,
            uv: Vec2::new(u, v),
            dpdu,
            shape,
            prim: 0,
        }
    }

    /// Closest hit in (0, t_max).
    pub fn intersect(&self, ray: &Ray, t_max: f32, shape: u32) -> Option<SurfaceHit> {
        let (t, p) = self.intersect_t(ray, t_max)?;
        Some(self.surface_hit(t, p, shape))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Mat4, Quat, Vec3};

    fn ellipsoid() -> (Sphere, SphereAccel) {
        let s = Sphere {
            world_from_object: Mat4::from_scale_rotation_translation(
                Vec3::new(2.0, 0.5, 1.2),
                Quat::from_euler(glam::EulerRot::XYZ, 0.3, -0.8, 1.1),
                Vec3::new(3.0, -1.0, 7.5),
            ),
            radius: 1.3,
            flip_normals: false,
        };
        let a = SphereAccel::new(&s);
        (s, a)
    }

    #[test]
    fn sphere_hit_lies_on_the_ray_and_its_error_box_straddles_the_surface() {
        let (s, a) = ellipsoid();
        let m = s.world_from_object.as_dmat4();
        let inv = m.inverse();
        // Implicit function of the world ellipsoid, in f64.
        let f = |x: DVec3| inv.transform_point3(x).length() - s.radius as f64;
        let centre = Vec3A::new(3.0, -1.0, 7.5);
        let mut hits = 0;
        for i in 0..4000 {
            let fi = i as f32;
            let dir = Vec3A::new(
                (fi * 0.71).sin(),
                (fi * 1.33).cos(),
                (fi * 0.19).sin() + 0.1,
            )
            .normalize();
            let o = centre + dir * 6.0;
            let target =
                centre + Vec3A::new((fi * 2.1).sin(), (fi * 0.37).cos(), (fi * 1.9).sin()) * 0.9;
            let ray = Ray { o, d: target - o };
            let Some(h) = a.intersect(&ray, f32::INFINITY, 4) else {
                continue;
            };
            hits += 1;
            assert_eq!(h.shape, 4);
            assert!((h.p - ray.at(h.t)).length() < 1e-4 * (1.0 + h.t * ray.d.length()));
            let c = (h.n.signum() * h.p_error).as_dvec3();
            let (hi, lo) = (f(h.p.as_dvec3() + c), f(h.p.as_dvec3() - c));
            assert!(
                hi >= 0.0 && lo <= 0.0,
                "error box misses the surface: {hi} {lo}"
            );
            // Outward normal: the ray enters from outside, so it faces against d.
            assert!(h.n.dot(ray.d) < 0.0);
            // Normal is the gradient direction of the implicit function.
            let g = (f(h.p.as_dvec3() + h.n.as_dvec3() * 1e-4)
                - f(h.p.as_dvec3() - h.n.as_dvec3() * 1e-4))
                / 2e-4;
            assert!(g > 0.0);
            assert!(h.dpdu.length() > 0.0 && h.dpdu.dot(h.n).abs() < 1e-3 * h.dpdu.length());
            assert!((0.0..=1.0).contains(&h.uv.x) && (0.0..=1.0).contains(&h.uv.y));
        }
        assert!(hits > 3000, "{hits}");
    }

    #[test]
    fn the_f32_rejection_never_drops_a_ray_the_f64_solve_hits() {
        let (_, a) = ellipsoid();
        let mut rng = crate::geometry::test_rng::Rng(17);
        let (mut hits, mut rejected) = (0, 0);
        for i in 0..200_000 {
            // Origins near, on and far from the surface; aimed near its silhouette.
            let scale = [0.5f32, 3.0, 40.0, 1e4][i % 4];
            let o = a.center + (rng.v() * 2.0 - Vec3A::ONE) * scale;
            let target = a.center + (rng.v() * 2.0 - Vec3A::ONE) * 3.0;
            let ray = Ray { o, d: target - o };
            if a.clearly_misses(&ray) {
                rejected += 1;
                let mut solve = a.clone();
                solve.bound_r2 = f32::INFINITY;
                assert!(solve.intersect_t(&ray, f32::INFINITY).is_none(), "{ray:?}");
            } else if a.intersect_t(&ray, f32::INFINITY).is_some() {
                hits += 1;
            }
        }
        assert!(
            hits > 10_000 && rejected > 10_000,
            "{hits} hits, {rejected} rejected"
        );
    }

    #[test]
    fn ray_from_inside_hits_the_far_side_and_flip_turns_normals_inwards() {
        let s = Sphere {
            world_from_object: Mat4::IDENTITY,
            radius: 2.0,
            flip_normals: true,
        };
        let a = SphereAccel::new(&s);
        let ray = Ray {
            o: Vec3A::ZERO,
            d: Vec3A::new(0.0, 0.0, 0.5),
        };
        let h = a.intersect(&ray, f32::INFINITY, 0).unwrap();
        assert!((h.t - 4.0).abs() < 1e-5 && (h.p - Vec3A::new(0.0, 0.0, 2.0)).length() < 1e-6);
        assert!((h.n + Vec3A::Z).length() < 1e-6);
        assert!(h.dpdu.length() > 0.5, "pole: dpdu from a frame");
        assert!(a.intersect(&ray, 3.9, 0).is_none());
    }
}
