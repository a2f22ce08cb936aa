//! pbrt-v4's partial quadrics: spheres clipped in z and φ, cylinders, and sectors of
//! annuli ([`Quadric`]), intersected in object space in f64 like [`super::sphere`].
//!
//! Owns their intersection (the nearer root, else the farther one when the nearer lies
//! outside the clipped part), pbrt-v4's (u, v) parameterisation with its ∂p and ∂n
//! (Weingarten equations), and sampling by area: uniform over the *clipped* surface in
//! object space, with the world-space pdf divided by the transform's local area scale,
//! so it is exact under any affine transform. Full spheres and disks keep their own
//! modules (and the sphere its cone sampling). It must not know about lights or
//! materials.
//!
//! Where it differs from pbrt-v4: pbrt-v4 samples a partial sphere or disk as if it were
//! full (points off the surface, with the clipped area's pdf); here samples lie on it.

use std::f64::consts::TAU;

use glam::{DVec3, Mat3, Mat4, Vec2, Vec3A};

use super::partials::Partials;
use super::transform::{ShapeTransform, coordinate_system};
use super::{Ray, SurfaceHit, gamma};
use crate::description::Quadric;

/// A partial quadric placed in the world.
#[derive(Clone, Debug)]
pub struct QuadricShape {
    /// Object → world.
    pub world_from_object: Mat4,
    /// Which quadric, in object space.
    pub kind: Quadric,
    /// `ReverseOrientation` XOR handedness swap: normals point inwards (−z for a disk).
    pub flip_normals: bool,
}

/// A quadric prepared for ray queries and sampling.
#[derive(Clone, Debug)]
pub struct QuadricAccel {
    xf: ShapeTransform,
    kind: Quadric,
    flip: bool,
    /// Linear part of object → world (vectors), and its inverse transpose (normals).
    vector: Mat3,
    normal: Mat3,
    /// World → object, for points given in world space.
    object_from_world: glam::DMat4,
}

/// θ of the sphere's z limits, as pbrt-v4 parameterises v from θ(z_min) to θ(z_max).
fn theta_range(radius: f64, z_min: f64, z_max: f64) -> (f64, f64) {
    (
        (z_min / radius).clamp(-1.0, 1.0).acos(),
        (z_max / radius).clamp(-1.0, 1.0).acos(),
    )
}

/// φ of an object-space point in [0, 2π).
fn phi_of(p: DVec3) -> f64 {
    let phi = p.y.atan2(p.x);
    if phi < 0.0 { phi + TAU } else { phi }
}

impl QuadricAccel {
    /// Precomputes the transforms.
    pub fn new(q: &QuadricShape) -> Self {
        let vector = Mat3::from_mat4(q.world_from_object);
        Self {
            xf: ShapeTransform::new(q.world_from_object),
            kind: q.kind,
            flip: q.flip_normals,
            vector,
            normal: vector.inverse().transpose(),
            object_from_world: q.world_from_object.as_dmat4().inverse(),
        }
    }

    /// World-space bounds.
    pub fn bounds(&self) -> (Vec3A, Vec3A) {
        let (lo, hi) = match self.kind {
            Quadric::Sphere {
                radius,
                z_min,
                z_max,
                ..
            }
            | Quadric::Cylinder {
                radius,
                z_min,
                z_max,
                ..
            } => (
                Vec3A::new(-radius, -radius, z_min),
                Vec3A::new(radius, radius, z_max),
            ),
            Quadric::Disk { height, radius, .. } => (
                Vec3A::new(-radius, -radius, height),
                Vec3A::new(radius, radius, height),
            ),
        };
        let (lo, hi) = self.xf.bounds_to_world(lo, hi);
        let pad = (hi - lo).max_element() * 1e-6;
        (lo - pad, hi + pad)
    }

    /// Whether the object-space point `p` (on the full quadric) lies in the clipped part.
    fn inside(&self, p: DVec3) -> bool {
        match self.kind {
            Quadric::Sphere {
                radius,
                z_min,
                z_max,
                phi_max,
            } => {
                let (r, z0, z1) = (radius as f64, z_min as f64, z_max as f64);
                !((z0 > -r && p.z < z0) || (z1 < r && p.z > z1) || phi_of(p) > phi_max as f64)
            }
            Quadric::Cylinder {
                z_min,
                z_max,
                phi_max,
                ..
            } => p.z >= z_min as f64 && p.z <= z_max as f64 && phi_of(p) <= phi_max as f64,
            Quadric::Disk { phi_max, .. } => phi_of(p) <= phi_max as f64,
        }
    }

    /// The point at `t` on the object ray, pushed back onto the surface.
    fn refine(&self, o: DVec3, d: DVec3, t: f64) -> DVec3 {
        let mut p = o + t * d;
        match self.kind {
            Quadric::Sphere { radius, .. } => {
                let r = radius as f64;
                let len = p.length();
                if len > 0.0 {
                    p *= r / len;
                }
                if p.x == 0.0 && p.y == 0.0 {
                    p.x = 1e-5 * r;
                }
            }
            Quadric::Cylinder { radius, .. } => {
                let rho = (p.x * p.x + p.y * p.y).sqrt();
                if rho > 0.0 {
                    let k = radius as f64 / rho;
                    p.x *= k;
                    p.y *= k;
                }
            }
            Quadric::Disk { height, .. } => p.z = height as f64,
        }
        p
    }

    /// The nearest hit t in (0, t_max) on the clipped surface, and the object-space point.
    pub fn intersect_t(&self, ray: &Ray, t_max: f32) -> Option<(f32, DVec3)> {
        let r = self.xf.ray_to_object(ray);
        let (o, d) = (r.o, r.d);
        let roots = match self.kind {
            Quadric::Disk {
                height,
                radius,
                inner_radius,
                ..
            } => {
                if d.z == 0.0 {
                    return None;
                }
                let t = (height as f64 - o.z) / d.z;
                let p = o + t * d;
                let dist2 = p.x * p.x + p.y * p.y;
                let (ro, ri) = (radius as f64, inner_radius as f64);
                if dist2 > ro * ro || dist2 < ri * ri {
                    return None;
                }
                [t, f64::NAN]
            }
            Quadric::Sphere { radius, .. } => {
                let rr = radius as f64;
                let a = d.length_squared();
                let b = 2.0 * d.dot(o);
                let c = o.length_squared() - rr * rr;
                let closest = (o - (b / (2.0 * a)) * d).length();
                solve(a, b, c, 4.0 * a * (rr + closest) * (rr - closest))?
            }
            Quadric::Cylinder { radius, .. } => {
                let rr = radius as f64;
                let a = d.x * d.x + d.y * d.y;
                let b = 2.0 * (d.x * o.x + d.y * o.y);
                let c = o.x * o.x + o.y * o.y - rr * rr;
                let f = b / (2.0 * a);
                let (fx, fy) = (o.x - f * d.x, o.y - f * d.y);
                let closest = (fx * fx + fy * fy).sqrt();
                solve(a, b, c, 4.0 * a * (rr + closest) * (rr - closest))?
            }
        };
        let t_max64 = t_max as f64;
        for t in roots {
            if !(t > 0.0 && t < t_max64) {
                continue;
            }
            let tf = t as f32;
            if !(tf > 0.0 && tf < t_max) {
                continue;
            }
            let p = self.refine(o, d, t);
            if self.inside(p) {
                return Some((tf, p));
            }
        }
        None
    }

    /// Closest hit in (0, t_max).
    pub fn intersect(&self, ray: &Ray, t_max: f32, shape: u32) -> Option<SurfaceHit> {
        let (t, p) = self.intersect_t(ray, t_max)?;
        Some(self.surface_hit(t, p, shape))
    }

    /// Object-space outward normal (before `flip`) at `p`.
    fn normal_obj(&self, p: DVec3) -> DVec3 {
        match self.kind {
            Quadric::Sphere { .. } => p.normalize_or(DVec3::Z),
            Quadric::Cylinder { .. } => DVec3::new(p.x, p.y, 0.0).normalize_or(DVec3::X),
            Quadric::Disk { .. } => DVec3::Z,
        }
    }

    /// pbrt-v4's (u, v), ∂p/∂u, ∂p/∂v, ∂n/∂u, ∂n/∂v at the object-space point `p`, all
    /// in object space.
    fn parameterisation(&self, p: DVec3) -> (Vec2, [DVec3; 4]) {
        let phi = phi_of(p);
        match self.kind {
            Quadric::Sphere {
                radius,
                z_min,
                z_max,
                phi_max,
            } => {
                let (r, pm) = (radius as f64, phi_max as f64);
                let (t0, t1) = theta_range(r, z_min as f64, z_max as f64);
                let span = t1 - t0;
                let cos_theta = (p.z / r).clamp(-1.0, 1.0);
                let theta = cos_theta.acos();
                let v = if span != 0.0 {
                    (theta - t0) / span
                } else {
                    0.0
                };
                let rho = (p.x * p.x + p.y * p.y).sqrt();
                let (cos_phi, sin_phi) = if rho > 0.0 {
                    (p.x / rho, p.y / rho)
                } else {
                    (1.0, 0.0)
                };
                let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
                let dpdu = DVec3::new(-pm * p.y, pm * p.x, 0.0);
                let dpdv = span * DVec3::new(p.z * cos_phi, p.z * sin_phi, -r * sin_theta);
                let d2u = -pm * pm * DVec3::new(p.x, p.y, 0.0);
                let d2uv = span * p.z * pm * DVec3::new(-sin_phi, cos_phi, 0.0);
                let d2v = -span * span * p;
                let (dndu, dndv) = weingarten(dpdu, dpdv, d2u, d2uv, d2v);
                (
                    Vec2::new((phi / pm) as f32, v as f32),
                    [dpdu, dpdv, dndu, dndv],
                )
            }
            Quadric::Cylinder {
                z_min,
                z_max,
                phi_max,
                ..
            } => {
                let (pm, z0, z1) = (phi_max as f64, z_min as f64, z_max as f64);
                let v = if z1 > z0 { (p.z - z0) / (z1 - z0) } else { 0.0 };
                let dpdu = DVec3::new(-pm * p.y, pm * p.x, 0.0);
                let dpdv = DVec3::new(0.0, 0.0, z1 - z0);
                let d2u = -pm * pm * DVec3::new(p.x, p.y, 0.0);
                let (dndu, dndv) = weingarten(dpdu, dpdv, d2u, DVec3::ZERO, DVec3::ZERO);
                (
                    Vec2::new((phi / pm) as f32, v as f32),
                    [dpdu, dpdv, dndu, dndv],
                )
            }
            Quadric::Disk {
                radius,
                inner_radius,
                phi_max,
                ..
            } => {
                let (pm, ro, ri) = (phi_max as f64, radius as f64, inner_radius as f64);
                let rho = (p.x * p.x + p.y * p.y).sqrt();
                let v = if ro > ri { (ro - rho) / (ro - ri) } else { 0.0 };
                let dpdu = DVec3::new(-pm * p.y, pm * p.x, 0.0);
                let dpdv = if rho > 0.0 {
                    DVec3::new(p.x, p.y, 0.0) * ((ri - ro) / rho)
                } else {
                    DVec3::ZERO
                };
                (
                    Vec2::new((phi / pm) as f32, v as f32),
                    [dpdu, dpdv, DVec3::ZERO, DVec3::ZERO],
                )
            }
        }
    }

    /// Object-space error bound of a refined point.
    fn error_obj(&self, p: Vec3A) -> Vec3A {
        match self.kind {
            Quadric::Sphere { .. } => gamma(5) * p.abs(),
            Quadric::Cylinder { .. } => gamma(3) * Vec3A::new(p.x.abs(), p.y.abs(), 0.0),
            Quadric::Disk { .. } => Vec3A::new(gamma(1) * p.x.abs(), gamma(1) * p.y.abs(), 0.0),
        }
    }

    /// The world normal at object point `p`, oriented.
    fn normal_world(&self, p: DVec3) -> Vec3A {
        let mut n = self.normal_obj(p).as_vec3a();
        if self.flip {
            n = -n;
        }
        self.xf.normal_to_world(n).normalize()
    }

    /// The hit at object-space point `p_obj` (on the surface).
    pub fn surface_hit(&self, t: f32, p_obj: DVec3, shape: u32) -> SurfaceHit {
        let p = p_obj.as_vec3a();
        let (wp, we) = self.xf.point_to_world(p, self.error_obj(p));
        let n = self.normal_world(p_obj);
        let (uv, [dpdu, ..]) = self.parameterisation(p_obj);
        let mut dpdu = self.xf.vector_to_world(dpdu.as_vec3a());
        if dpdu.length_squared() == 0.0 || !dpdu.is_finite() {
            dpdu = coordinate_system(n).0;
        }
        SurfaceHit {
            t,
            p: wp,
            p_error: we,
            n,
            ns: n,
            uv,
            dpdu,
            shape,
            prim: 0,
        }
    }

    /// The world point `p` (on or near the surface) in object space, pushed onto it.
    fn to_object(&self, p: Vec3A) -> DVec3 {
        let o = self.object_from_world.transform_point3(p.as_dvec3());
        self.refine(o, DVec3::ZERO, 0.0)
    }

    /// The hit data at world point `p` on the surface (for textures at light samples).
    pub fn hit_at(&self, p: Vec3A, shape: u32) -> SurfaceHit {
        self.surface_hit(0.0, self.to_object(p), shape)
    }

    /// pbrt-v4's shading partials at world point `p`, in world space.
    pub fn partials(&self, p: Vec3A) -> Partials {
        let (_, [dpdu, dpdv, dndu, dndv]) = self.parameterisation(self.to_object(p));
        let v = |x: DVec3| Vec3A::from(self.vector * x.as_vec3());
        let nn = |x: DVec3| Vec3A::from(self.normal * x.as_vec3());
        Partials {
            dpdu: v(dpdu),
            dpdv: v(dpdv),
            dndu: nn(dndu),
            dndv: nn(dndv),
        }
    }

    /// Object-space area of the clipped surface.
    pub fn object_area(&self) -> f64 {
        match self.kind {
            Quadric::Sphere {
                radius,
                z_min,
                z_max,
                phi_max,
            }
            | Quadric::Cylinder {
                radius,
                z_min,
                z_max,
                phi_max,
            } => phi_max as f64 * radius as f64 * (z_max as f64 - z_min as f64),
            Quadric::Disk {
                radius,
                inner_radius,
                phi_max,
                ..
            } => {
                let (ro, ri) = (radius as f64, inner_radius as f64);
                0.5 * phi_max as f64 * (ro * ro - ri * ri)
            }
        }
    }

    /// World area / object area about object point `p`: the transform's area scale in
    /// the tangent plane (constant for a similarity).
    fn area_scale(&self, p: DVec3) -> f64 {
        let n = self.normal_obj(p);
        let (s, t) = coordinate_system(n.as_vec3a());
        (self.vector * glam::Vec3::from(s))
            .cross(self.vector * glam::Vec3::from(t))
            .length() as f64
    }

    /// World-space area (exact for a similarity, the scale at the surface's middle
    /// otherwise): for choosing lights by power.
    pub fn area(&self) -> f32 {
        let mid = self.sample_object(Vec2::splat(0.5));
        (self.object_area() * self.area_scale(mid)) as f32
    }

    /// A point of the clipped surface, uniform by object-space area.
    fn sample_object(&self, u: Vec2) -> DVec3 {
        let (u0, u1) = (u.x as f64, u.y as f64);
        match self.kind {
            Quadric::Sphere {
                radius,
                z_min,
                z_max,
                phi_max,
            } => {
                // Archimedes: uniform in z is uniform in area on a sphere zone.
                let r = radius as f64;
                let z = z_min as f64 + u0 * (z_max as f64 - z_min as f64);
                let phi = u1 * phi_max as f64;
                let rho = (r * r - z * z).max(0.0).sqrt();
                self.refine(
                    DVec3::new(rho * phi.cos(), rho * phi.sin(), z),
                    DVec3::ZERO,
                    0.0,
                )
            }
            Quadric::Cylinder {
                radius,
                z_min,
                z_max,
                phi_max,
            } => {
                let z = z_min as f64 + u0 * (z_max as f64 - z_min as f64);
                let phi = u1 * phi_max as f64;
                let r = radius as f64;
                DVec3::new(r * phi.cos(), r * phi.sin(), z)
            }
            Quadric::Disk {
                height,
                radius,
                inner_radius,
                phi_max,
            } => {
                let (ro, ri) = (radius as f64, inner_radius as f64);
                let rho = (ri * ri + u0 * (ro * ro - ri * ri)).sqrt();
                let phi = u1 * phi_max as f64;
                DVec3::new(rho * phi.cos(), rho * phi.sin(), height as f64)
            }
        }
    }

    /// A point uniform by area on the surface: (world point, oriented unit normal,
    /// error bound, pdf per unit world area there).
    pub fn sample_area(&self, u: Vec2) -> (Vec3A, Vec3A, Vec3A, f32) {
        let p = self.sample_object(u);
        let pf = p.as_vec3a();
        let (wp, we) = self.xf.point_to_world(pf, self.error_obj(pf));
        let pdf = 1.0 / (self.object_area() * self.area_scale(p));
        (wp, self.normal_world(p), we, pdf as f32)
    }

    /// The pdf per unit world area of [`QuadricAccel::sample_area`] at world point `p`
    /// on the surface.
    pub fn pdf_area(&self, p: Vec3A) -> f32 {
        let o = self.to_object(p);
        (1.0 / (self.object_area() * self.area_scale(o))) as f32
    }
}

/// The roots of a t² + b t + c (discriminant `disc`, computed stably by the caller),
/// nearer first; `None` when there are none.
fn solve(a: f64, b: f64, c: f64, disc: f64) -> Option<[f64; 2]> {
    if a == 0.0 || !a.is_finite() || disc < 0.0 {
        return None;
    }
    let root = disc.sqrt();
    let q = if b < 0.0 {
        -0.5 * (b - root)
    } else {
        -0.5 * (b + root)
    };
    let (t0, t1) = (q / a, c / q);
    Some(if t0 <= t1 { [t0, t1] } else { [t1, t0] })
}

/// ∂n/∂u and ∂n/∂v from the first and second fundamental forms.
pub(super) fn weingarten(
    dpdu: DVec3,
    dpdv: DVec3,
    d2u: DVec3,
    d2uv: DVec3,
    d2v: DVec3,
) -> (DVec3, DVec3) {
    let (e1, f1, g1) = (dpdu.dot(dpdu), dpdu.dot(dpdv), dpdv.dot(dpdv));
    let n = dpdu.cross(dpdv).normalize_or_zero();
    let (e2, f2, g2) = (n.dot(d2u), n.dot(d2uv), n.dot(d2v));
    let egf2 = e1 * g1 - f1 * f1;
    let inv = if egf2 == 0.0 { 0.0 } else { 1.0 / egf2 };
    (
        ((f2 * f1 - e2 * g1) * inv) * dpdu + ((e2 * f1 - f2 * e1) * inv) * dpdv,
        ((g2 * f1 - f2 * g1) * inv) * dpdu + ((f2 * f1 - g2 * e1) * inv) * dpdv,
    )
}

#[cfg(test)]
#[path = "quadric_tests.rs"]
mod tests;
