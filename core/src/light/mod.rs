//! Lights: emission, sampling of incident radiance, and the light samplers.
//!
//! Owns the closed set of light kinds (area triangles, spheres, disks, other surfaces
//! sampled by area ([`SurfaceSampler`]); point, spot, goniometric and projection
//! ([`photometric`]), distant, uniform infinite, environment maps in [`environment`]) and
//! their solid-angle pdfs, which the path integrator needs for multiple importance
//! sampling; which light a shading point samples is [`chooser`]'s and [`bvh`]'s; an area
//! light's emission image is [`image`]'s. It must not trace rays: visibility is the
//! integrator's business.

pub mod bvh;
pub mod chooser;
pub mod distribution;
pub mod environment;
pub mod image;
pub mod photometric;
pub mod portal;

use std::f32::consts::PI;
use std::sync::Arc;

pub use chooser::{LightChooser, LightSampler};
pub use environment::EnvironmentMap;
pub use photometric::{GoniometricLight, ProjectionLight};

use glam::{Mat4, Vec2, Vec3A};

use crate::bsdf::Frame;
use crate::description::Rgb;
use crate::geometry::bilinear::PatchSampler;
use crate::geometry::gamma;
use crate::geometry::quadric::QuadricAccel;
use crate::spectrum::Channels;

/// A light's colour: its RGB, for RGB transport, and the index of its dense spectrum in
/// the scene's [`crate::spectrum::SpectralScene::emission`] with a factor on it, for
/// spectral transport.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Emission {
    /// Linear sRGB radiance or intensity.
    pub rgb: Rgb,
    /// Index of its spectrum (unused in RGB transport).
    pub spectrum: u32,
    /// Factor on the spectrum (not on `rgb`, which includes it): 1 but for the triangles
    /// of a mesh that `power` scales one by one.
    pub scale: f32,
}

impl Emission {
    /// No emission.
    pub const BLACK: Emission = Emission {
        rgb: Rgb::ZERO,
        spectrum: 0,
        scale: 1.0,
    };

    /// RGB only (a scene rendered in RGB, tests).
    pub fn rgb(rgb: Rgb) -> Self {
        Self {
            rgb,
            spectrum: 0,
            scale: 1.0,
        }
    }

    /// The same emission times `k`.
    pub fn scaled(self, k: f32) -> Self {
        Self {
            rgb: self.rgb * k,
            spectrum: self.spectrum,
            scale: self.scale * k,
        }
    }

    /// In the lanes `ch`.
    #[inline(always)]
    pub fn at(&self, ch: &Channels) -> Rgb {
        match ch {
            Channels::Rgb => self.rgb,
            _ => ch.emission(self.spectrum, self.rgb) * self.scale,
        }
    }
}

/// One light.
#[derive(Clone, Debug)]
pub enum Light {
    /// One triangle of an emissive mesh.
    Triangle {
        /// Vertices (world).
        p: [Vec3A; 3],
        /// Unit normal oriented like [`crate::geometry::SurfaceHit::n`].
        n: Vec3A,
        /// Area.
        area: f32,
        /// Emitted radiance.
        radiance: Emission,
        /// Emits on both sides.
        two_sided: bool,
    },
    /// Emissive sphere (similarity transforms only).
    Sphere {
        /// World centre.
        center: Vec3A,
        /// World radius.
        radius: f32,
        /// Normals point inwards.
        inward: bool,
        /// Emitted radiance.
        radiance: Emission,
        /// Emits on both sides.
        two_sided: bool,
    },
    /// Emissive disk.
    Disk {
        /// Object → world.
        world_from_object: Mat4,
        /// Unit world normal (oriented).
        n: Vec3A,
        /// z of the disk.
        height: f32,
        /// Outer radius (object space).
        radius: f32,
        /// Inner radius (object space).
        inner_radius: f32,
        /// World-space area.
        area: f32,
        /// Emitted radiance.
        radiance: Emission,
        /// Emits on both sides.
        two_sided: bool,
    },
    /// An emissive partial quadric or bilinear patch, sampled by area.
    Surface {
        /// Its sampler, shared by every clone of the light.
        shape: Arc<SurfaceSampler>,
        /// Emitted radiance.
        radiance: Emission,
        /// Emits on both sides.
        two_sided: bool,
    },
    /// Point light.
    Point {
        /// Position.
        p: Vec3A,
        /// Intensity.
        intensity: Emission,
    },
    /// Spot light.
    Spot {
        /// Position.
        p: Vec3A,
        /// Axis.
        axis: Vec3A,
        /// Intensity on the axis.
        intensity: Emission,
        /// cos of the full cone angle.
        cos_total: f32,
        /// cos of where the falloff starts.
        cos_start: f32,
    },
    /// Directional light.
    Distant {
        /// Unit direction towards the light.
        w: Vec3A,
        /// Radiance.
        radiance: Emission,
        /// Scene bounding-sphere radius (for power).
        scene_radius: f32,
    },
    /// Uniform environment.
    Infinite {
        /// Radiance.
        radiance: Emission,
        /// Scene bounding-sphere radius (for power).
        scene_radius: f32,
    },
    /// Environment map.
    Environment {
        /// The map, shared by every clone of the light.
        map: Arc<EnvironmentMap>,
        /// Scene bounding-sphere radius (for power).
        scene_radius: f32,
    },
    /// Point light shaped by an equal-area image of intensities.
    Goniometric(Arc<GoniometricLight>),
    /// Point light projecting an image.
    Projection(Arc<ProjectionLight>),
}

/// The surface of a [`Light::Surface`].
#[derive(Clone, Debug)]
pub enum SurfaceSampler {
    /// A partial sphere or disk, or a cylinder (boxed: its transforms are large).
    Quadric(Box<QuadricAccel>),
    /// One bilinear patch.
    Patch(PatchSampler),
}

impl SurfaceSampler {
    /// A point by area: (point, oriented unit normal, error bound, pdf per unit area).
    pub fn sample_area(&self, u: Vec2) -> Option<(Vec3A, Vec3A, Vec3A, f32)> {
        match self {
            SurfaceSampler::Quadric(q) => Some(q.sample_area(u)),
            SurfaceSampler::Patch(p) => p.sample_area(u),
        }
    }

    /// The pdf per unit area of [`SurfaceSampler::sample_area`] at `q` on the surface.
    pub fn pdf_area(&self, q: Vec3A) -> f32 {
        match self {
            SurfaceSampler::Quadric(s) => s.pdf_area(q),
            SurfaceSampler::Patch(p) => p.pdf_area(q),
        }
    }

    /// Area (world).
    pub fn area(&self) -> f32 {
        match self {
            SurfaceSampler::Quadric(q) => q.area(),
            SurfaceSampler::Patch(p) => p.area(),
        }
    }

    /// World bounding box (low, high corners), for the light tree.
    pub fn bounds(&self) -> (Vec3A, Vec3A) {
        match self {
            SurfaceSampler::Quadric(q) => q.bounds(),
            SurfaceSampler::Patch(p) => p.bounds(),
        }
    }
}

/// Incident radiance sampled from a light.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Radiance arriving along `-wi`.
    pub li: Rgb,
    /// Unit direction from the shading point towards the light.
    pub wi: Vec3A,
    /// Solid-angle pdf (1 for delta lights).
    pub pdf: f32,
    /// Point on the light (unused for directional and infinite lights).
    pub p: Vec3A,
    /// Light normal at `p` (zero for point-like lights).
    pub n: Vec3A,
    /// Error bound on `p`.
    pub p_error: Vec3A,
    /// The light sits at infinity: shadow rays are unbounded.
    pub at_infinity: bool,
}

impl Light {
    /// Delta position or direction: no MIS against BSDF sampling.
    pub fn is_delta(&self) -> bool {
        matches!(
            self,
            Light::Point { .. }
                | Light::Spot { .. }
                | Light::Distant { .. }
                | Light::Goniometric(_)
                | Light::Projection(_)
        )
    }

    /// Emitted radiance leaving an area light's surface with normal `n` in direction `w`,
    /// in the lanes `ch`.
    #[inline]
    pub fn emitted(&self, n: Vec3A, w: Vec3A, ch: &Channels) -> Rgb {
        match *self {
            Light::Triangle {
                radiance,
                two_sided,
                ..
            }
            | Light::Sphere {
                radiance,
                two_sided,
                ..
            }
            | Light::Disk {
                radiance,
                two_sided,
                ..
            }
            | Light::Surface {
                radiance,
                two_sided,
                ..
            } => {
                if two_sided || n.dot(w) > 0.0 {
                    radiance.at(ch)
                } else {
                    Rgb::ZERO
                }
            }
            _ => Rgb::ZERO,
        }
    }

    /// Radiance a ray from `o` along unit `d` that leaves the scene receives from this
    /// light (lights at infinity; zero for the others), in the lanes `ch`.
    #[inline]
    pub fn escaped(&self, o: Vec3A, d: Vec3A, ch: &Channels) -> Rgb {
        match self {
            Light::Infinite { radiance, .. } => radiance.at(ch),
            Light::Environment { map, .. } => map.le(o, d, ch),
            _ => Rgb::ZERO,
        }
    }

    /// Rough total power, for choosing lights in proportion to it.
    pub fn power(&self) -> f32 {
        let lum = |e: Emission| (0.2126 * e.rgb.x + 0.7152 * e.rgb.y + 0.0722 * e.rgb.z).max(0.0);
        match *self {
            Light::Triangle {
                area,
                radiance,
                two_sided,
                ..
            }
            | Light::Disk {
                area,
                radiance,
                two_sided,
                ..
            } => lum(radiance) * area * PI * if two_sided { 2.0 } else { 1.0 },
            Light::Sphere {
                radius,
                radiance,
                two_sided,
                ..
            } => {
                lum(radiance) * 4.0 * PI * radius * radius * PI * if two_sided { 2.0 } else { 1.0 }
            }
            Light::Surface {
                ref shape,
                radiance,
                two_sided,
            } => lum(radiance) * shape.area() * PI * if two_sided { 2.0 } else { 1.0 },
            Light::Point { intensity, .. } => 4.0 * PI * lum(intensity),
            Light::Spot {
                intensity,
                cos_total,
                cos_start,
                ..
            } => 2.0 * PI * lum(intensity) * (1.0 - 0.5 * (cos_start + cos_total)),
            Light::Distant {
                radiance,
                scene_radius,
                ..
            } => PI * scene_radius * scene_radius * lum(radiance),
            Light::Infinite {
                radiance,
                scene_radius,
            } => 4.0 * PI * PI * scene_radius * scene_radius * lum(radiance),
            Light::Environment {
                ref map,
                scene_radius,
            } => map.power(scene_radius),
            Light::Goniometric(ref g) => g.power(),
            Light::Projection(ref p) => p.power(),
        }
    }

    /// Samples incident radiance at `p`, in the lanes `ch`. With `mis` the sample will
    /// be weighted against BSDF sampling, which lets an environment map leave its dim
    /// parts to the BSDF (pbrt-v4's `allowIncompletePDF`); [`Light::pdf_li`] assumes it.
    pub fn sample_li(&self, p: Vec3A, u: Vec2, mis: bool, ch: &Channels) -> Option<LightSample> {
        let area_sample = |q: Vec3A, n: Vec3A, err: Vec3A, pdf_area: f32| -> Option<LightSample> {
            let d = q - p;
            let dist2 = d.length_squared();
            if dist2 == 0.0 {
                return None;
            }
            let wi = d / dist2.sqrt();
            let cos = n.dot(-wi).abs();
            if cos == 0.0 {
                return None;
            }
            let li = self.emitted(n, -wi, ch);
            Some(LightSample {
                li,
                wi,
                pdf: pdf_area * dist2 / cos,
                p: q,
                n,
                p_error: err,
                at_infinity: false,
            })
        };
        match *self {
            Light::Triangle { p: v, n, area, .. } => {
                let (b0, b1) = uniform_triangle(u);
                let q = v[0] * b0 + v[1] * b1 + v[2] * (1.0 - b0 - b1);
                let err =
                    (v[0].abs() * b0 + v[1].abs() * b1 + v[2].abs() * (1.0 - b0 - b1)) * gamma(6);
                area_sample(q, n, err, 1.0 / area)
            }
            Light::Disk {
                world_from_object,
                n,
                height,
                radius,
                inner_radius,
                area,
                ..
            } => {
                let q = disk_point(&world_from_object, height, radius, inner_radius, u);
                area_sample(q, n, q.abs() * gamma(6), 1.0 / area)
            }
            Light::Surface { ref shape, .. } => {
                if let SurfaceSampler::Patch(patch) = &**shape {
                    let (q, n, err, pdf, solid) = patch.sample_from(p, u)?;
                    if solid {
                        let wi = (q - p).normalize_or_zero();
                        if wi == Vec3A::ZERO || n.dot(wi) == 0.0 {
                            return None;
                        }
                        return Some(LightSample {
                            li: self.emitted(n, -wi, ch),
                            wi,
                            pdf,
                            p: q,
                            n,
                            p_error: err,
                            at_infinity: false,
                        });
                    }
                    return area_sample(q, n, err, pdf);
                }
                let (q, n, err, pdf) = shape.sample_area(u)?;
                area_sample(q, n, err, pdf)
            }
            Light::Sphere {
                center,
                radius,
                inward,
                ..
            } => {
                let dc2 = (p - center).length_squared();
                if dc2 <= radius * radius * 1.0001 {
                    // Inside (or on) the sphere: sample by area.
                    let w = uniform_sphere(u);
                    let q = center + w * radius;
                    let n = if inward { -w } else { w };
                    return area_sample(
                        q,
                        n,
                        q.abs() * gamma(5),
                        1.0 / (4.0 * PI * radius * radius),
                    );
                }
                // Outside: sample the cone of directions the sphere subtends.
                let sin2_max = radius * radius / dc2;
                let cos_max = (1.0 - sin2_max).max(0.0).sqrt();
                let one_minus_cos_max = one_minus_cos_from_sin2(sin2_max);
                let (cos_theta, sin2_theta) = if sin2_max < 0.00068523 {
                    // Small cones: 1 - cos would cancel; use the Taylor expansion.
                    let s2 = sin2_max * u.x;
                    ((1.0 - s2).sqrt(), s2)
                } else {
                    let c = (cos_max - 1.0) * u.x + 1.0;
                    (c, (1.0 - c * c).max(0.0))
                };
                let sin_max = sin2_max.sqrt();
                let cos_alpha = sin2_theta / sin_max
                    + cos_theta * (1.0 - sin2_theta / sin2_max).max(0.0).sqrt();
                let sin_alpha = (1.0 - cos_alpha * cos_alpha).max(0.0).sqrt();
                let phi = u.y * 2.0 * PI;
                let frame = Frame::new((center - p).normalize(), Vec3A::X);
                let w = Vec3A::new(sin_alpha * phi.cos(), sin_alpha * phi.sin(), cos_alpha);
                let outward = frame.to_world(-w);
                let q = center + outward * radius;
                let wi = (q - p).normalize();
                let n = if inward { -outward } else { outward };
                let li = self.emitted(n, -wi, ch);
                Some(LightSample {
                    li,
                    wi,
                    pdf: 1.0 / (2.0 * PI * one_minus_cos_max),
                    p: q,
                    n,
                    p_error: q.abs() * gamma(5),
                    at_infinity: false,
                })
            }
            Light::Point { p: lp, intensity } => {
                let d = lp - p;
                let dist2 = d.length_squared();
                (dist2 > 0.0).then(|| LightSample {
                    li: intensity.at(ch) / dist2,
                    wi: d / dist2.sqrt(),
                    pdf: 1.0,
                    p: lp,
                    n: Vec3A::ZERO,
                    p_error: Vec3A::ZERO,
                    at_infinity: false,
                })
            }
            Light::Spot {
                p: lp,
                axis,
                intensity,
                cos_total,
                cos_start,
            } => {
                let d = lp - p;
                let dist2 = d.length_squared();
                if dist2 == 0.0 {
                    return None;
                }
                let wi = d / dist2.sqrt();
                let cos = (-wi).dot(axis);
                let falloff = smooth_step(cos_total, cos_start, cos);
                (falloff > 0.0).then(|| LightSample {
                    li: intensity.at(ch) * falloff / dist2,
                    wi,
                    pdf: 1.0,
                    p: lp,
                    n: Vec3A::ZERO,
                    p_error: Vec3A::ZERO,
                    at_infinity: false,
                })
            }
            Light::Goniometric(ref g) => {
                point_sample(p, g.position, |w| g.intensity_towards(w, ch))
            }
            Light::Projection(ref pr) => {
                point_sample(p, pr.position, |w| pr.intensity_towards(w, ch))
            }
            Light::Distant { w, radiance, .. } => Some(LightSample {
                li: radiance.at(ch),
                wi: w,
                pdf: 1.0,
                p: Vec3A::ZERO,
                n: Vec3A::ZERO,
                p_error: Vec3A::ZERO,
                at_infinity: true,
            }),
            Light::Infinite { radiance, .. } => Some(LightSample {
                li: radiance.at(ch),
                wi: uniform_sphere(u),
                pdf: 1.0 / (4.0 * PI),
                p: Vec3A::ZERO,
                n: Vec3A::ZERO,
                p_error: Vec3A::ZERO,
                at_infinity: true,
            }),
            Light::Environment { ref map, .. } => {
                let (wi, pdf, li) = map.sample(p, u, mis, ch)?;
                Some(LightSample {
                    li,
                    wi,
                    pdf,
                    p: Vec3A::ZERO,
                    n: Vec3A::ZERO,
                    p_error: Vec3A::ZERO,
                    at_infinity: true,
                })
            }
        }
    }

    /// Solid-angle pdf that [`Light::sample_li`] from `p` yields direction `wi` (unit),
    /// which meets this light at `q` with normal `n` after distance `dist`.
    pub fn pdf_li(&self, p: Vec3A, wi: Vec3A, n: Vec3A, dist: f32) -> f32 {
        let by_area = |area: f32| {
            let cos = n.dot(-wi).abs();
            if cos == 0.0 {
                0.0
            } else {
                dist * dist / (cos * area)
            }
        };
        match *self {
            Light::Triangle { area, .. } | Light::Disk { area, .. } => by_area(area),
            Light::Sphere { center, radius, .. } => {
                let dc2 = (p - center).length_squared();
                if dc2 <= radius * radius * 1.0001 {
                    by_area(4.0 * PI * radius * radius)
                } else {
                    1.0 / (2.0 * PI * one_minus_cos_from_sin2(radius * radius / dc2))
                }
            }
            Light::Surface { ref shape, .. } => {
                let q = p + wi * dist;
                let (pdf, solid) = match &**shape {
                    SurfaceSampler::Patch(patch) => patch.pdf_from(p, q),
                    s => (s.pdf_area(q), false),
                };
                let cos = n.dot(-wi).abs();
                if solid {
                    pdf
                } else if cos == 0.0 {
                    0.0
                } else {
                    pdf * dist * dist / cos
                }
            }
            Light::Infinite { .. } => 1.0 / (4.0 * PI),
            Light::Environment { ref map, .. } => map.pdf(p, wi, true),
            _ => 0.0,
        }
    }
}

/// A delta light's sample at `p` from a point light at `lp` whose intensity towards a
/// unit direction is `intensity`.
#[inline]
fn point_sample(p: Vec3A, lp: Vec3A, intensity: impl Fn(Vec3A) -> Rgb) -> Option<LightSample> {
    let d = lp - p;
    let dist2 = d.length_squared();
    if dist2 == 0.0 {
        return None;
    }
    let wi = d / dist2.sqrt();
    let i = intensity(-wi);
    (i != Rgb::ZERO).then(|| LightSample {
        li: i / dist2,
        wi,
        pdf: 1.0,
        p: lp,
        n: Vec3A::ZERO,
        p_error: Vec3A::ZERO,
        at_infinity: false,
    })
}

/// 1 − cos θ from sin² θ without cancellation for small angles.
fn one_minus_cos_from_sin2(sin2: f32) -> f32 {
    if sin2 < 0.00068523 {
        sin2 / 2.0
    } else {
        1.0 - (1.0 - sin2).max(0.0).sqrt()
    }
}

fn smooth_step(a: f32, b: f32, x: f32) -> f32 {
    if a == b {
        return if x < a { 0.0 } else { 1.0 };
    }
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// A point of a disk light (an annulus at `height` on its object's z axis), uniform by
/// area for `u` uniform in the unit square, in world space.
pub(crate) fn disk_point(
    world_from_object: &Mat4,
    height: f32,
    radius: f32,
    inner_radius: f32,
    u: Vec2,
) -> Vec3A {
    let d = crate::camera::concentric_disk(u);
    let r2 = inner_radius * inner_radius
        + d.length_squared() * (radius * radius - inner_radius * inner_radius);
    let dir = if d.length_squared() > 0.0 {
        d.normalize()
    } else {
        Vec2::X
    };
    let local = glam::Vec3::new(dir.x * r2.sqrt(), dir.y * r2.sqrt(), height);
    Vec3A::from(world_from_object.transform_point3(local))
}

/// Uniform barycentrics (b0, b1) on a triangle (Heitz's low-distortion map).
pub fn uniform_triangle(u: Vec2) -> (f32, f32) {
    let (b0, b1);
    if u.x < u.y {
        b0 = u.x / 2.0;
        b1 = u.y - b0;
    } else {
        b1 = u.y / 2.0;
        b0 = u.x - b1;
    }
    (b0, b1)
}

/// Uniform direction in the cone of half-angle cosine `cos_max` about +z.
pub fn uniform_cone(u: Vec2, cos_max: f32) -> Vec3A {
    let cos = 1.0 - u.x * (1.0 - cos_max);
    let sin = (1.0 - cos * cos).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3A::new(sin * phi.cos(), sin * phi.sin(), cos)
}

/// Uniform direction on the unit sphere.
pub fn uniform_sphere(u: Vec2) -> Vec3A {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3A::new(r * phi.cos(), r * phi.sin(), z)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere() -> Light {
        Light::Sphere {
            center: Vec3A::new(0.0, 0.0, 5.0),
            radius: 1.0,
            inward: false,
            radiance: Emission::rgb(Rgb::ONE),
            two_sided: false,
        }
    }

    #[test]
    fn sphere_cone_samples_hit_the_visible_cap_with_consistent_pdf() {
        let l = sphere();
        for i in 0..100 {
            let u = Vec2::new((i as f32 + 0.5) / 100.0, (i * 37 % 100) as f32 / 100.0);
            let s = l.sample_li(Vec3A::ZERO, u, true, &Channels::Rgb).unwrap();
            assert!(((s.p - Vec3A::new(0.0, 0.0, 5.0)).length() - 1.0).abs() < 1e-4);
            assert!(s.n.dot(-s.wi) > -1e-4, "sample on the far side");
            let pdf = l.pdf_li(Vec3A::ZERO, s.wi, s.n, (s.p).length());
            assert!((pdf - s.pdf).abs() < 1e-3 * s.pdf);
        }
    }

    #[test]
    fn triangle_light_integrates_to_its_solid_angle() {
        // A small triangle far away subtends area·cos/d² steradians: E[1/pdf] must match.
        let l = Light::Triangle {
            p: [
                Vec3A::new(-0.1, -0.1, 10.0),
                Vec3A::new(0.1, -0.1, 10.0),
                Vec3A::new(0.0, 0.1, 10.0),
            ],
            n: Vec3A::new(0.0, 0.0, -1.0),
            area: 0.02,
            radiance: Emission::rgb(Rgb::ONE),
            two_sided: false,
        };
        let mut sum = 0.0;
        for i in 0..400 {
            let u = Vec2::new(
                (i % 20) as f32 / 20.0 + 0.025,
                (i / 20) as f32 / 20.0 + 0.025,
            );
            sum += 1.0
                / l.sample_li(Vec3A::ZERO, u, true, &Channels::Rgb)
                    .unwrap()
                    .pdf;
        }
        assert!((sum / 400.0 - 0.02 / 100.0).abs() < 1e-6);
    }

    #[test]
    fn one_sided_emission_only_leaves_the_front() {
        let l = sphere();
        assert_eq!(l.emitted(Vec3A::Z, Vec3A::Z, &Channels::Rgb), Rgb::ONE);
        assert_eq!(l.emitted(Vec3A::Z, -Vec3A::Z, &Channels::Rgb), Rgb::ZERO);
    }
}
