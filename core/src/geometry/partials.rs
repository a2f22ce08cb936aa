//! A hit's shading partial derivatives: ∂p/∂u, ∂p/∂v, ∂n/∂u, ∂n/∂v, by pbrt-v4's rules
//! for each shape (`SurfaceInteraction::shading`), in render space.
//!
//! Owns only what bump and normal mapping read ([`crate::surface::bump`]); hits do not
//! carry these, so a scene without such maps never computes them. It must not evaluate
//! textures.

use glam::{DVec3, Mat3, Vec3A};

use super::transform::coordinate_system;
use super::{Accel, Shape, SurfaceHit, TriangleMesh};

/// pbrt-v4's shading geometry at a hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Partials {
    /// ∂p/∂u (shading).
    pub dpdu: Vec3A,
    /// ∂p/∂v (shading).
    pub dpdv: Vec3A,
    /// ∂n/∂u.
    pub dndu: Vec3A,
    /// ∂n/∂v.
    pub dndv: Vec3A,
}

impl Accel {
    /// The shading partials at `hit` (found by this accel's queries or
    /// [`Accel::hit_at`]).
    pub fn partials(&self, hit: &SurfaceHit) -> Partials {
        let fallback = || {
            let (s, t) = coordinate_system(hit.ns);
            Partials {
                dpdu: s,
                dpdv: t,
                dndu: Vec3A::ZERO,
                dndv: Vec3A::ZERO,
            }
        };
        let p = match self.shapes().get(hit.shape as usize) {
            Some(Shape::Mesh(m)) if hit.prim < m.triangle_count() => triangle(m, hit),
            Some(Shape::Sphere(s)) => sphere(&s.world_from_object, s.radius, hit.p),
            Some(Shape::Disk(d)) => disk(&d.world_from_object, d.radius, d.inner_radius, hit.p),
            Some(Shape::Quadric(q)) => super::quadric::QuadricAccel::new(q).partials(hit.p),
            Some(Shape::Bilinear(m)) if hit.prim < m.patch_count() => {
                super::bilinear::partials(m, hit.prim, hit.p)
            }
            _ => return fallback(),
        };
        let finite = [p.dpdu, p.dpdv, p.dndu, p.dndv]
            .iter()
            .all(|v| v.is_finite());
        if finite && p.dpdu.cross(p.dpdv).length_squared() > 0.0 {
            p
        } else {
            fallback()
        }
    }
}

/// pbrt-v4's triangle: ∂p from the uvs (pbrt's default uvs without them); with vertex
/// normals, the shading ∂p/∂u is the geometric one made orthogonal to the interpolated
/// normal, ∂p/∂v = ns × ∂p/∂u, and ∂n from the normals' differences.
fn triangle(m: &TriangleMesh, hit: &SurfaceHit) -> Partials {
    let k = 3 * hit.prim as usize;
    let vi = [0, 1, 2].map(|j| m.indices[k + j] as usize);
    let p = vi.map(|i| m.positions[i]);
    let uv = if !m.uvs.is_empty() && m.uvs.len() == m.positions.len() {
        vi.map(|i| m.uvs[i])
    } else {
        [glam::Vec2::ZERO, glam::Vec2::X, glam::Vec2::ONE]
    };
    let (duv02, duv12) = (uv[0] - uv[2], uv[1] - uv[2]);
    let (dp02, dp12) = (p[0] - p[2], p[1] - p[2]);
    let det = duv02.x * duv12.y - duv02.y * duv12.x;
    let degenerate = det.abs() < 1e-9;
    let inv = 1.0 / det;
    let (mut dpdu, mut dpdv) = if degenerate {
        (Vec3A::ZERO, Vec3A::ZERO)
    } else {
        (
            (duv12.y * dp02 - duv02.y * dp12) * inv,
            (duv02.x * dp12 - duv12.x * dp02) * inv,
        )
    };
    if degenerate || dpdu.cross(dpdv).length_squared() == 0.0 {
        let ng = (p[2] - p[0]).cross(p[1] - p[0]).normalize_or_zero();
        (dpdu, dpdv) = coordinate_system(if ng == Vec3A::ZERO { hit.n } else { ng });
    }
    if m.normals.is_empty() || m.normals.len() != m.positions.len() {
        return Partials {
            dpdu,
            dpdv,
            dndu: Vec3A::ZERO,
            dndv: Vec3A::ZERO,
        };
    }
    let ns = hit.ns;
    let ts = ns.cross(dpdu);
    let (ss, ts) = if ts.length_squared() > 0.0 {
        (ts.cross(ns), ts)
    } else {
        coordinate_system(ns)
    };
    let n = vi.map(|i| m.normals[i]);
    let (dn1, dn2) = (n[0] - n[2], n[1] - n[2]);
    let (dndu, dndv) = if degenerate {
        let dn = (n[2] - n[0]).cross(n[1] - n[0]);
        if dn.length_squared() == 0.0 {
            (Vec3A::ZERO, Vec3A::ZERO)
        } else {
            coordinate_system(dn.normalize())
        }
    } else {
        (
            (duv12.y * dn1 - duv02.y * dn2) * inv,
            (duv02.x * dn2 - duv12.x * dn1) * inv,
        )
    };
    Partials {
        dpdu: ss,
        dpdv: ts,
        dndu,
        dndv,
    }
}

/// The point `p` (render space) in the object space of `world_from_object`, with the
/// maps of vectors and normals back to render space.
fn object_space(world_from_object: &glam::Mat4, p: Vec3A) -> (DVec3, Mat3, Mat3) {
    let m = world_from_object.as_dmat4();
    let obj = m.inverse().transform_point3(p.as_dvec3());
    let linear = Mat3::from_mat4(*world_from_object);
    (obj, linear, linear.inverse().transpose())
}

/// pbrt-v4's full sphere (φ_max = 2π, θ from π to 0): ∂p from its parameterisation,
/// ∂n by the Weingarten equations.
fn sphere(world_from_object: &glam::Mat4, radius: f32, p: Vec3A) -> Partials {
    let (o, vector, normal) = object_space(world_from_object, p);
    let r = f64::from(radius);
    let o = if o.length() > 0.0 {
        o * (r / o.length())
    } else {
        DVec3::new(0.0, 0.0, r)
    };
    let phi_max = std::f64::consts::TAU;
    let theta_span = -std::f64::consts::PI;
    let z_radius = (o.x * o.x + o.y * o.y).sqrt();
    let (cos_phi, sin_phi) = if z_radius > 0.0 {
        (o.x / z_radius, o.y / z_radius)
    } else {
        (1.0, 0.0)
    };
    let cos_theta = (o.z / r).clamp(-1.0, 1.0);
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let dpdu = DVec3::new(-phi_max * o.y, phi_max * o.x, 0.0);
    let dpdv = theta_span * DVec3::new(o.z * cos_phi, o.z * sin_phi, -r * sin_theta);
    let d2u = -phi_max * phi_max * DVec3::new(o.x, o.y, 0.0);
    let d2uv = theta_span * o.z * phi_max * DVec3::new(-sin_phi, cos_phi, 0.0);
    let d2v = -theta_span * theta_span * o;
    let (e1, f1, g1) = (dpdu.dot(dpdu), dpdu.dot(dpdv), dpdv.dot(dpdv));
    let n = dpdu.cross(dpdv).normalize_or_zero();
    let (e2, f2, g2) = (n.dot(d2u), n.dot(d2uv), n.dot(d2v));
    let egf2 = e1 * g1 - f1 * f1;
    let inv = if egf2 == 0.0 { 0.0 } else { 1.0 / egf2 };
    let dndu = ((f2 * f1 - e2 * g1) * inv) * dpdu + ((e2 * f1 - f2 * e1) * inv) * dpdv;
    let dndv = ((g2 * f1 - f2 * g1) * inv) * dpdu + ((f2 * f1 - g2 * e1) * inv) * dpdv;
    let v = |x: DVec3| Vec3A::from(vector * x.as_vec3());
    let nn = |x: DVec3| Vec3A::from(normal * x.as_vec3());
    Partials {
        dpdu: v(dpdu),
        dpdv: v(dpdv),
        dndu: nn(dndu),
        dndv: nn(dndv),
    }
}

/// pbrt-v4's full disk: ∂p/∂u around it, ∂p/∂v from the rim inwards; flat.
fn disk(world_from_object: &glam::Mat4, radius: f32, inner: f32, p: Vec3A) -> Partials {
    let (o, vector, _) = object_space(world_from_object, p);
    let r_hit = (o.x * o.x + o.y * o.y).sqrt();
    let phi_max = std::f64::consts::TAU;
    let dpdu = DVec3::new(-phi_max * o.y, phi_max * o.x, 0.0);
    let dpdv = if r_hit > 0.0 {
        DVec3::new(o.x, o.y, 0.0) * (f64::from(inner) - f64::from(radius)) / r_hit
    } else {
        DVec3::ZERO
    };
    Partials {
        dpdu: Vec3A::from(vector * dpdu.as_vec3()),
        dpdv: Vec3A::from(vector * dpdv.as_vec3()),
        dndu: Vec3A::ZERO,
        dndv: Vec3A::ZERO,
    }
}
