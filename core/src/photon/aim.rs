//! Aiming caustic photons: emission directions drawn towards the shapes that can start a
//! caustic, instead of over the light's whole hemisphere (Jensen's projection maps).
//!
//! Owns the targets (a bounding sphere per shape whose material can scatter by a delta
//! lobe, or lets rays through) and the cone mixture that samples a direction from a point
//! towards them, with its pdf. A caustic photon's first scattering is a delta sample on
//! such a shape, so every direction that can make one lies in some target's cone: leaving
//! the rest out changes no caustic's expectation, only how many photons are wasted on
//! diffuse surfaces (in the bench's glass Cornell box, 92% of them unaimed). It must not
//! trace rays or know about lights beyond a point.

use std::f32::consts::PI;

use glam::{Vec2, Vec3A};

use crate::bsdf::Frame;
use crate::geometry::Shape;
use crate::light::{uniform_cone, uniform_sphere};
use crate::material::Material;

/// Most targets aimed at one by one; a scene with more aims at one sphere round them all.
pub const MAX_TARGETS: usize = 32;

/// A bounding sphere of shapes that can start a caustic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Centre.
    pub center: Vec3A,
    /// Radius.
    pub radius: f32,
}

/// The targets of a scene: a bounding sphere per shape whose material
/// [`Material::can_scatter_specularly`] (exact for spheres), or one round all of them
/// beyond [`MAX_TARGETS`]; none when no caustic can form.
pub fn targets(shapes: &[Shape], shape_material: &[u32], materials: &[Material]) -> Vec<Target> {
    let spheres: Vec<Target> = shapes
        .iter()
        .zip(shape_material)
        .filter(|(_, m)| materials[**m as usize].can_scatter_specularly())
        .filter_map(|(s, _)| bounding_sphere(s))
        .collect();
    if spheres.len() <= MAX_TARGETS {
        return spheres;
    }
    let (lo, hi) = spheres.iter().fold(
        (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
        |(lo, hi), t| {
            (
                lo.min(t.center - Vec3A::splat(t.radius)),
                hi.max(t.center + Vec3A::splat(t.radius)),
            )
        },
    );
    let center = (lo + hi) * 0.5;
    let radius = spheres
        .iter()
        .map(|t| (t.center - center).length() + t.radius)
        .fold(0.0, f32::max);
    vec![padded(center, radius)]
}

/// A sphere round every point of `shape`, or `None` if it has no finite point.
fn bounding_sphere(shape: &Shape) -> Option<Target> {
    // A bound on the largest stretch of a transform's linear part, which bounds the
    // radius of the ellipsoid it makes of a sphere: the longest column when the columns
    // are orthogonal (rotation and scale), else the Frobenius norm.
    let stretch = |m: &glam::Mat4| {
        let c = [m.x_axis, m.y_axis, m.z_axis].map(|c| c.truncate());
        let longest = c.iter().map(|c| c.length()).fold(0.0, f32::max);
        let skew = [(0, 1), (0, 2), (1, 2)]
            .iter()
            .map(|&(i, j)| c[i].dot(c[j]).abs())
            .fold(0.0, f32::max);
        if skew <= 1e-6 * longest * longest {
            longest
        } else {
            c.iter().map(|c| c.length_squared()).sum::<f32>().sqrt()
        }
    };
    let t = match shape {
        Shape::Sphere(s) => Target {
            center: s
                .world_from_object
                .transform_point3(glam::Vec3::ZERO)
                .into(),
            radius: s.radius.abs() * stretch(&s.world_from_object),
        },
        Shape::Disk(d) => Target {
            center: d
                .world_from_object
                .transform_point3(glam::Vec3::new(0.0, 0.0, d.height))
                .into(),
            radius: d.radius.abs() * stretch(&d.world_from_object),
        },
        Shape::Quadric(q) => {
            let (lo, hi) = crate::geometry::quadric::QuadricAccel::new(q).bounds();
            Target {
                center: (lo + hi) * 0.5,
                radius: (hi - lo).length() * 0.5,
            }
        }
        Shape::Bilinear(m) => {
            let finite = || m.positions.iter().filter(|p| p.is_finite());
            let (lo, hi) = finite().fold(
                (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
                |(lo, hi), &p| (lo.min(p), hi.max(p)),
            );
            let center = (lo + hi) * 0.5;
            let radius = finite().map(|&p| (p - center).length()).fold(0.0, f32::max);
            Target { center, radius }
        }
        Shape::Mesh(m) => {
            let finite = || m.positions.iter().filter(|p| p.is_finite());
            let (lo, hi) = finite().fold(
                (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
                |(lo, hi), &p| (lo.min(p), hi.max(p)),
            );
            let center = (lo + hi) * 0.5;
            let radius = finite().map(|&p| (p - center).length()).fold(0.0, f32::max);
            Target { center, radius }
        }
    };
    (t.center.is_finite() && t.radius.is_finite()).then(|| padded(t.center, t.radius))
}

/// The sphere grown so that rounding never puts a point of the shape outside it.
fn padded(center: Vec3A, radius: f32) -> Target {
    Target {
        center,
        radius: radius * (1.0 + 1e-4) + 1e-6 * center.abs().max_element(),
    }
}

/// The cone of directions from a point to a target.
#[derive(Clone, Copy)]
struct Cone {
    /// Unit axis (any unit vector for a target round the point).
    axis: Vec3A,
    /// Cosine of the half angle (−1: every direction).
    cos_max: f32,
    /// Solid angle.
    solid_angle: f32,
}

fn cone(p: Vec3A, t: &Target) -> Cone {
    let a = t.center - p;
    let d2 = a.length_squared();
    let r2 = t.radius * t.radius;
    if d2 <= r2 {
        return Cone {
            axis: Vec3A::Z,
            cos_max: -1.0,
            solid_angle: 4.0 * PI,
        };
    }
    let sin2 = r2 / d2;
    let cos_max = (1.0 - sin2).max(0.0).sqrt();
    Cone {
        axis: a / d2.sqrt(),
        cos_max,
        // 2π(1 − cos) without the cancellation of a narrow cone.
        solid_angle: 2.0 * PI * sin2 / (1.0 + cos_max),
    }
}

fn contains(c: &Cone, d: Vec3A) -> bool {
    c.cos_max <= -1.0 || d.dot(c.axis) >= c.cos_max
}

/// A direction from `p` towards `targets` (at most [`MAX_TARGETS`], as [`targets`]
/// gives): a target picked by `u_pick` with probability proportional to its cone's solid
/// angle, a direction uniform in that cone by `u`. Returns the direction and its
/// solid-angle pdf under the whole mixture (cones overlap), or `None` without targets.
pub fn sample(p: Vec3A, targets: &[Target], u_pick: f32, u: Vec2) -> Option<(Vec3A, f32)> {
    assert!(targets.len() <= MAX_TARGETS, "{} targets", targets.len());
    // Each cone once: this runs for every photon shot.
    let mut cones = [Cone {
        axis: Vec3A::Z,
        cos_max: 1.0,
        solid_angle: 0.0,
    }; MAX_TARGETS];
    for (c, t) in cones.iter_mut().zip(targets) {
        *c = cone(p, t);
    }
    let cones = &cones[..targets.len()];
    let total: f32 = cones.iter().map(|c| c.solid_angle).sum();
    if !(total > 0.0 && total.is_finite()) {
        return None;
    }
    let mut at = u_pick * total;
    let mut pick = cones.len() - 1;
    for (i, c) in cones.iter().enumerate() {
        if at < c.solid_angle {
            pick = i;
            break;
        }
        at -= c.solid_angle;
    }
    let c = cones[pick];
    let d = if c.cos_max <= -1.0 {
        uniform_sphere(u)
    } else {
        Frame::around(c.axis).to_world(uniform_cone(u, c.cos_max))
    };
    // The picked cone holds d (rounding aside); every other cone that holds it adds to its pdf.
    let count = 1 + cones
        .iter()
        .enumerate()
        .filter(|&(i, c)| i != pick && contains(c, d))
        .count();
    Some((d, count as f32 / total))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mean_of(n: u32, mut f: impl FnMut(Vec2, f32) -> f32) -> f64 {
        let mut sum = 0.0f64;
        for i in 0..n {
            let h = crate::sampler::mix64(i as u64 ^ 0x9e37);
            let g = |k: u32| ((h >> (k * 21)) & 0x1f_ffff) as f32 / 2_097_152.0;
            sum += f(Vec2::new(g(0), g(1)), g(2)) as f64;
        }
        sum / n as f64
    }

    #[test]
    fn aimed_directions_estimate_the_solid_angle_of_the_targets_union() {
        // Two overlapping spheres and one apart, seen from the origin: E[1/pdf · 1] over
        // the mixture is the solid angle of the union of the cones, which a brute-force
        // count over uniform directions gives too.
        let targets = [
            Target {
                center: Vec3A::new(0.0, 0.0, 4.0),
                radius: 1.0,
            },
            Target {
                center: Vec3A::new(0.5, 0.0, 4.0),
                radius: 1.0,
            },
            Target {
                center: Vec3A::new(0.0, -3.0, 0.0),
                radius: 0.5,
            },
        ];
        let n = 400_000;
        let aimed = mean_of(n, |u, pick| {
            let (d, pdf) = sample(Vec3A::ZERO, &targets, pick, u).unwrap();
            assert!((d.length() - 1.0).abs() < 1e-5);
            assert!(targets.iter().any(|t| contains(&cone(Vec3A::ZERO, t), d)));
            1.0 / pdf
        });
        // Counted over a Fibonacci lattice of 2^21 directions (error ~1e-5 here).
        let m = 1u32 << 21;
        let hits = (0..m)
            .filter(|&i| {
                let z = 1.0 - (2.0 * i as f64 + 1.0) / m as f64;
                let phi = i as f64 * PI as f64 * (3.0 - 5f64.sqrt());
                let r = (1.0 - z * z).sqrt();
                let d = Vec3A::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32);
                targets.iter().any(|t| contains(&cone(Vec3A::ZERO, t), d))
            })
            .count();
        let brute = 4.0 * PI as f64 * hits as f64 / m as f64;
        assert!(
            (aimed / brute - 1.0).abs() < 0.005,
            "aimed {aimed} against counted {brute}"
        );
    }

    #[test]
    fn targets_bound_every_glass_or_mirror_shape_and_no_diffuse_one() {
        use crate::geometry::{Sphere, TriangleMesh};
        use glam::{Mat4, Vec3};
        let sphere = |m: Mat4| {
            Shape::Sphere(Sphere {
                world_from_object: m,
                radius: 2.0,
                flip_normals: false,
            })
        };
        let sheared = Mat4::from_cols_array(&[
            1.0, 0.0, 0.0, 0.0, 3.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ]);
        let shapes = vec![
            sphere(
                Mat4::from_translation(Vec3::new(5.0, 0.0, 0.0))
                    * Mat4::from_scale(Vec3::splat(3.0)),
            ),
            sphere(sheared),
            Shape::Mesh(TriangleMesh {
                positions: vec![Vec3A::ZERO, Vec3A::X * 4.0, Vec3A::Y * 4.0],
                indices: vec![0, 1, 2],
                ..Default::default()
            }),
            sphere(Mat4::IDENTITY),
        ];
        let glass = Material::Dielectric {
            dispersion: None,
            eta: 1.5,
        };
        let white = Material::Diffuse {
            reflectance: crate::description::RgbTexture::Constant(Vec3::ONE),
        };
        let t = targets(&shapes, &[0, 0, 0, 1], &[glass.clone(), white]);
        assert_eq!(t.len(), 3, "the diffuse sphere is no target");
        // Exact for a scaled sphere (radius 6, padded by 1e-4).
        assert!((t[0].center - Vec3A::new(5.0, 0.0, 0.0)).length() < 1e-6);
        assert!(t[0].radius >= 6.0 && t[0].radius < 6.001, "{:?}", t[0]);
        // Sheared: every point of the ellipsoid lies inside.
        for k in 0..1000 {
            let d = uniform_sphere(Vec2::new((k % 37) as f32 / 37.0, (k / 37) as f32 / 28.0));
            let p = sheared.transform_point3((d * 2.0).into());
            assert!(
                (Vec3A::from(p) - t[1].center).length() <= t[1].radius,
                "{p}"
            );
        }
        // A mesh: its vertices inside.
        for p in [Vec3A::ZERO, Vec3A::X * 4.0, Vec3A::Y * 4.0] {
            assert!((p - t[2].center).length() <= t[2].radius);
        }
        // Beyond MAX_TARGETS, one sphere round all.
        let many: Vec<Shape> = (0..40)
            .map(|i| sphere(Mat4::from_translation(Vec3::new(i as f32 * 10.0, 0.0, 0.0))))
            .collect();
        let one = targets(&many, &[0; 40], &[glass]);
        assert_eq!(one.len(), 1);
        assert!(
            one[0].radius >= 197.0 && one[0].radius < 198.0,
            "{:?}",
            one[0]
        );
    }

    #[test]
    fn a_point_inside_a_target_aims_everywhere_and_no_target_aims_nowhere() {
        let t = [Target {
            center: Vec3A::ZERO,
            radius: 2.0,
        }];
        let (_, pdf) = sample(Vec3A::new(1.0, 0.0, 0.0), &t, 0.3, Vec2::new(0.2, 0.7)).unwrap();
        assert!((pdf - 1.0 / (4.0 * PI)).abs() < 1e-7);
        assert!(sample(Vec3A::ZERO, &[], 0.5, Vec2::splat(0.5)).is_none());
        // A narrow cone keeps its solid angle (no cancellation in 1 − cos).
        let far = cone(
            Vec3A::ZERO,
            &Target {
                center: Vec3A::new(0.0, 0.0, 1e4),
                radius: 1e-2,
            },
        );
        let exact = PI * 1e-12;
        assert!(
            (far.solid_angle / exact - 1.0).abs() < 1e-3,
            "{}",
            far.solid_angle
        );
    }
}
