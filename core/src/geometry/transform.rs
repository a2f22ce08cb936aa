//! Object ↔ world for analytic shapes, with pbrt-v4's floating-point error bounds.
//!
//! Owns the precomputed transform pair of one shape and nothing else: no intersection
//! logic. Rays go to object space in f64 (so an offset origin stays on the side of the
//! surface it was pushed to); points come back in f32 with a conservative error bound.

use glam::{DMat4, DVec3, Mat4, Vec3A};

use super::{Ray, gamma};

/// A shape's object → world transform with everything a ray query needs precomputed.
#[derive(Clone, Debug)]
pub struct ShapeTransform {
    /// Object → world.
    world_from_object: Mat4,
    /// `|world_from_object|` element-wise, for error bounds.
    abs_world_from_object: Mat4,
    /// World → object, inverted in f64.
    object_from_world: DMat4,
    /// Inverse transpose of the upper 3×3 (normals object → world).
    normal_to_world: Mat4,
}

/// A ray in a shape's object space, in f64.
#[derive(Clone, Copy, Debug)]
pub struct ObjectRay {
    /// Origin.
    pub o: DVec3,
    /// Direction (same parameterisation as the world ray: t is unchanged).
    pub d: DVec3,
}

impl ShapeTransform {
    /// Precomputes the inverse and its friends. A singular matrix yields non-finite
    /// values, which make every intersection test miss.
    pub fn new(world_from_object: Mat4) -> Self {
        let m = world_from_object;
        let abs = Mat4::from_cols(
            m.x_axis.abs(),
            m.y_axis.abs(),
            m.z_axis.abs(),
            m.w_axis.abs(),
        );
        let inv = m.as_dmat4().inverse();
        let n = inv.transpose().as_mat4();
        Self {
            world_from_object: m,
            abs_world_from_object: abs,
            object_from_world: inv,
            normal_to_world: n,
        }
    }

    /// The world ray in object space.
    #[inline]
    pub fn ray_to_object(&self, ray: &Ray) -> ObjectRay {
        let o = DVec3::new(ray.o.x as f64, ray.o.y as f64, ray.o.z as f64);
        let d = DVec3::new(ray.d.x as f64, ray.d.y as f64, ray.d.z as f64);
        ObjectRay {
            o: self.object_from_world.transform_point3(o),
            d: self.object_from_world.transform_vector3(d),
        }
    }

    /// An object-space point with error bound `e` → world point with error bound
    /// (pbrt-v4's `Transform::operator()(Point3fi)` for an affine matrix).
    #[inline]
    pub fn point_to_world(&self, p: Vec3A, e: Vec3A) -> (Vec3A, Vec3A) {
        let wp = self.world_from_object.transform_point3a(p);
        let abs_p = self.abs_world_from_object.transform_point3a(p.abs());
        let abs_e = self.abs_world_from_object.transform_vector3a(e);
        let g3 = gamma(3);
        (wp, (g3 + 1.0) * abs_e + g3 * abs_p)
    }

    /// An object-space vector → world.
    #[inline]
    pub fn vector_to_world(&self, v: Vec3A) -> Vec3A {
        self.world_from_object.transform_vector3a(v)
    }

    /// An object-space normal → world (unnormalised).
    #[inline]
    pub fn normal_to_world(&self, n: Vec3A) -> Vec3A {
        self.normal_to_world.transform_vector3a(n)
    }

    /// World-space bounds of an object-space box (its eight corners, transformed),
    /// widened by the transform's rounding error.
    pub fn bounds_to_world(&self, lo: Vec3A, hi: Vec3A) -> (Vec3A, Vec3A) {
        let mut bmin = Vec3A::splat(f32::INFINITY);
        let mut bmax = Vec3A::splat(f32::NEG_INFINITY);
        for i in 0..8 {
            let c = Vec3A::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            let (p, e) = self.point_to_world(c, Vec3A::ZERO);
            bmin = bmin.min(p - e);
            bmax = bmax.max(p + e);
        }
        (bmin, bmax)
    }
}

/// An orthonormal pair perpendicular to unit `n` (Duff et al. 2017, as pbrt-v4's
/// `CoordinateSystem`).
#[inline]
pub fn coordinate_system(n: Vec3A) -> (Vec3A, Vec3A) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3A::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3A::new(b, sign + n.y * n.y * a, -n.y),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Normals where orthonormal-basis constructions break: ±z exactly (Frisvad's 1/(1 + z)
    /// divides by zero at −z), a hair from −z (where a branch on z = −1 misses and the
    /// cancellation in 1 + z is total), the axes, signed zeros, and a generic one.
    fn hard_normals() -> Vec<Vec3A> {
        vec![
            Vec3A::Z,
            -Vec3A::Z,
            Vec3A::new(0.0, 0.0, -1.0),
            Vec3A::new(1e-7, 1e-7, -1.0).normalize(),
            Vec3A::new(-1e-7, 1e-7, -1.0).normalize(),
            Vec3A::new(1e-7, -1e-7, 1.0).normalize(),
            Vec3A::new(1e-20, 0.0, -1.0).normalize(),
            Vec3A::new(-0.0, -0.0, -1.0),
            Vec3A::new(0.3, -0.4, 0.5).normalize(),
            Vec3A::X,
            -Vec3A::X,
            Vec3A::Y,
            -Vec3A::Y,
            Vec3A::new(1.0, -0.0, 0.0),
            Vec3A::new(0.0, 1.0, -0.0),
        ]
    }

    /// Orthonormality of (a, b, n) to `tol`, and right-handedness.
    fn assert_orthonormal(a: Vec3A, b: Vec3A, n: Vec3A, tol: f32) {
        assert!(a.is_finite() && b.is_finite(), "n {n}: a {a}, b {b}");
        for (name, v) in [("|a|", a.length()), ("|b|", b.length())] {
            assert!((v - 1.0).abs() < tol, "n {n}: {name} = {v}");
        }
        for (name, v) in [("a·n", a.dot(n)), ("b·n", b.dot(n)), ("a·b", a.dot(b))] {
            assert!(v.abs() < tol, "n {n}: {name} = {v}");
        }
        assert!(
            (a.cross(b).dot(n) - 1.0).abs() < tol,
            "n {n}: not right-handed"
        );
    }

    #[test]
    fn coordinate_system_is_orthonormal_to_1e_minus_6_even_at_and_near_minus_z() {
        for n in hard_normals() {
            let (a, b) = coordinate_system(n);
            assert_orthonormal(a, b, n, 1e-6);
        }
    }

    #[test]
    fn shading_frames_are_orthonormal_to_1e_minus_6_at_and_near_minus_z() {
        // The BSDFs' frame (bsdf::Frame), from a normal and a ∂p/∂u that may be anything:
        // usable, parallel to n, zero, or NaN (a degenerate uv parameterisation).
        for n in hard_normals() {
            for dpdu in [
                Vec3A::X,
                Vec3A::new(0.3, 0.9, -0.2),
                n,
                -n * 1e-30,
                Vec3A::ZERO,
                Vec3A::NAN,
            ] {
                let f = crate::bsdf::Frame::new(n, dpdu);
                assert_orthonormal(f.x, f.y, n, 1e-6);
                // to_local and to_world stay inverses.
                let v = Vec3A::new(0.2, -0.7, 0.4).normalize();
                assert!(
                    (f.to_world(f.to_local(v)) - v).length() < 1e-6,
                    "n {n}, dpdu {dpdu}"
                );
            }
        }
    }

    #[test]
    fn point_error_bound_covers_f64_transform() {
        let m = Mat4::from_scale_rotation_translation(
            glam::Vec3::new(3.0, 0.2, 1.7),
            glam::Quat::from_rotation_y(0.7),
            glam::Vec3::new(10.0, -3.0, 0.25),
        );
        let t = ShapeTransform::new(m);
        for i in 0..1000 {
            let p = Vec3A::new(
                i as f32 * 0.37 - 100.0,
                (i as f32).sin() * 7.0,
                0.1 * i as f32,
            );
            let (wp, e) = t.point_to_world(p, Vec3A::ZERO);
            let exact = m.as_dmat4().transform_point3(p.as_dvec3());
            let diff = (wp.as_dvec3() - exact).abs();
            assert!(diff.cmple(e.as_dvec3()).all(), "{diff} > {e}");
        }
    }
}
