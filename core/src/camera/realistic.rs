//! pbrt-v4's `realistic` camera: a lens system of spherical elements and an aperture stop
//! (a lens file's rows of curvature radius, thickness, index of refraction and aperture
//! diameter, in mm), focused by the thick-lens approximation, rays traced from the film
//! through the elements towards the scene, sampled over the exit pupil's bounds.
//!
//! Owns the lens system, its focusing, exit pupil bounds and the camera ray's weight
//! (cos⁴θ over the pupil's pdf and the rear distance², pbrt-v4's). It must not know about
//! films beyond their diagonal and aspect, nor about samplers.
//!
//! Lens space is camera space with z negated: the film at z = 0, the elements at negative z.

use glam::{Vec2, Vec3};

use crate::description::{ApertureShape, RealisticDesc};

/// Radial bins of the exit pupil's bounds over the film's half diagonal (pbrt-v4's 64).
const PUPIL_BINS: usize = 64;
/// Sample points per bin for its bounds (pbrt-v4 takes 2²⁰; the bounds are widened by the
/// sample spacing, so fewer keep them conservative while building in a fraction of a second).
const PUPIL_SAMPLES: usize = 1 << 14;

/// One lens interface, in metres.
#[derive(Clone, Copy, Debug)]
struct Element {
    /// Signed radius of the spherical interface; 0 for the aperture stop.
    curvature: f32,
    /// Distance to the next interface towards the film.
    thickness: f32,
    /// Index of refraction behind it (towards the film); 0 reads as 1.
    eta: f32,
    aperture_radius: f32,
}

/// A 2D box; empty when `min > max`.
#[derive(Clone, Copy, Debug)]
struct Bounds2 {
    min: Vec2,
    max: Vec2,
}

impl Bounds2 {
    const EMPTY: Self = Self {
        min: Vec2::splat(f32::INFINITY),
        max: Vec2::splat(f32::NEG_INFINITY),
    };
    fn is_degenerate(&self) -> bool {
        self.min.x >= self.max.x || self.min.y >= self.max.y
    }
    fn contains(&self, p: Vec2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }
}

/// A lens system ready to trace camera rays.
#[derive(Clone, Debug)]
pub struct LensSystem {
    elements: Vec<Element>,
    /// Film extent in metres: half width and half height.
    half_extent: Vec2,
    half_diagonal: f32,
    pupils: Vec<Bounds2>,
    aperture: ApertureShape,
}

/// Radical inverse of `i` in `base`.
fn radical_inverse(base: u32, mut i: u32) -> f32 {
    let inv = 1.0 / base as f64;
    let (mut f, mut r) = (inv, 0.0f64);
    while i > 0 {
        r += (i % base) as f64 * f;
        i /= base;
        f *= inv;
    }
    r.min(1.0 - f64::EPSILON) as f32
}

/// Refraction of `wi` (pointing away from the surface) about normal `n` with relative
/// index `eta` (transmitted over incident); `None` at total internal reflection.
fn refract(wi: Vec3, mut n: Vec3, mut eta: f32) -> Option<Vec3> {
    let mut cos_i = n.dot(wi);
    if cos_i < 0.0 {
        eta = 1.0 / eta;
        cos_i = -cos_i;
        n = -n;
    }
    let sin2_t = (1.0 - cos_i * cos_i).max(0.0) / (eta * eta);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some(-wi / eta + (cos_i / eta - cos_t) * n)
}

/// The ray (origin, direction) meeting the sphere of signed `radius` centred on the axis at
/// `z_centre`: the hit on the element's side and the normal facing the ray.
fn hit_element(radius: f32, z_centre: f32, o: Vec3, d: Vec3) -> Option<(f32, Vec3)> {
    let oc = o - Vec3::new(0.0, 0.0, z_centre);
    let (a, b, c) = (d.dot(d), 2.0 * d.dot(oc), oc.dot(oc) - radius * radius);
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return None;
    }
    let root = disc.sqrt();
    let q = if b < 0.0 {
        -0.5 * (b - root)
    } else {
        -0.5 * (b + root)
    };
    let (t0, t1) = {
        let (x, y) = (q / a, c / q);
        if x <= y { (x, y) } else { (y, x) }
    };
    let closer = (d.z > 0.0) ^ (radius < 0.0);
    let t = if closer { t0 } else { t1 };
    if t.is_nan() || t < 0.0 {
        return None;
    }
    let n = (oc + t * d).normalize();
    let n = if n.dot(-d) < 0.0 { -n } else { n };
    Some((t, n))
}

impl Element {
    /// The index of refraction behind the interface (towards the film; 0 reads as air).
    fn eta_behind(&self) -> f32 {
        if self.eta == 0.0 { 1.0 } else { self.eta }
    }
}

/// Where the lens-space ray (o, d) meets element `e` whose vertex lies at `z`: the point
/// and the normal facing the ray (zero on the aperture stop's plane), or `None`.
fn meet_element(e: &Element, z: f32, o: Vec3, d: Vec3) -> Option<(Vec3, Vec3)> {
    let (t, n) = if e.curvature == 0.0 {
        let t = (z - o.z) / d.z;
        if t.is_nan() || t < 0.0 {
            return None;
        }
        (t, Vec3::ZERO)
    } else {
        hit_element(e.curvature, z + e.curvature, o, d)?
    };
    Some((o + d * t, n))
}

impl LensSystem {
    /// The index of refraction in front of element `i` (towards the scene): its
    /// predecessor's, air in front of the first.
    fn eta_before(&self, i: usize) -> f32 {
        match i {
            0 => 1.0,
            _ => self.elements[i - 1].eta_behind(),
        }
    }

    /// The lens system of `desc` for a film of `width × height` pixels, focused at its
    /// focus distance; `Err` when it cannot focus there or lets no light through.
    pub fn new(desc: &RealisticDesc, width: u32, height: u32) -> Result<Self, String> {
        let mut elements: Vec<Element> = desc
            .elements
            .iter()
            .map(|&[curvature, thickness, eta, diameter]| {
                let mut diameter = diameter / 1000.0;
                if curvature == 0.0 {
                    diameter = diameter.min(desc.aperture_diameter_mm / 1000.0);
                }
                Element {
                    curvature: curvature / 1000.0,
                    thickness: thickness / 1000.0,
                    eta,
                    aperture_radius: diameter / 2.0,
                }
            })
            .collect();
        if elements.is_empty() {
            return Err("the lens file has no elements".into());
        }
        let aspect = height as f32 / width as f32;
        let diagonal = desc.film_diagonal_mm / 1000.0;
        let x = (diagonal * diagonal / (1.0 + aspect * aspect)).sqrt();
        let mut lens = Self {
            elements: Vec::new(),
            half_extent: Vec2::new(x / 2.0, aspect * x / 2.0),
            half_diagonal: diagonal / 2.0,
            pupils: Vec::new(),
            aperture: desc.aperture,
        };
        lens.elements = std::mem::take(&mut elements);
        let rear = lens.focus_thick_lens(desc.focus_distance)?;
        lens.elements.last_mut().expect("not empty").thickness = rear;
        lens.pupils = (0..PUPIL_BINS)
            .map(|i| {
                let r0 = i as f32 / PUPIL_BINS as f32 * lens.half_diagonal;
                let r1 = (i + 1) as f32 / PUPIL_BINS as f32 * lens.half_diagonal;
                lens.bound_exit_pupil(r0, r1)
            })
            .collect();
        if lens.pupils.iter().all(Bounds2::is_degenerate) {
            return Err("no ray from the film passes through the lens system".into());
        }
        Ok(lens)
    }

    fn rear_z(&self) -> f32 {
        self.elements.last().expect("not empty").thickness
    }
    fn front_z(&self) -> f32 {
        self.elements.iter().map(|e| e.thickness).sum()
    }
    fn rear_radius(&self) -> f32 {
        self.elements.last().expect("not empty").aperture_radius
    }

    /// The aperture's transmission at `p` on the stop of radius `r` (1 inside a circle).
    fn stop_weight(&self, p: Vec3, r: f32) -> f32 {
        let uv = Vec2::new(p.x, p.y) / r;
        match self.aperture {
            ApertureShape::Circle => f32::from(uv.length_squared() <= 1.0),
            shape => shape.weight(uv),
        }
    }

    /// Traces the camera-space ray from the film out through the elements: the ray leaving
    /// the front element (camera space) and the aperture's weight, or `None` if blocked.
    pub(crate) fn trace_from_film(&self, o: Vec3, d: Vec3) -> Option<(Vec3, Vec3, f32)> {
        let (mut o, mut d) = (Vec3::new(o.x, o.y, -o.z), Vec3::new(d.x, d.y, -d.z));
        let mut z = 0.0;
        let mut weight = 1.0;
        for i in (0..self.elements.len()).rev() {
            let e = self.elements[i];
            z -= e.thickness;
            let (p, n) = meet_element(&e, z, o, d)?;
            if e.curvature == 0.0 {
                weight = self.stop_weight(p, e.aperture_radius);
                if weight == 0.0 {
                    return None;
                }
            } else if p.x * p.x + p.y * p.y > e.aperture_radius * e.aperture_radius {
                return None;
            }
            o = p;
            if e.curvature != 0.0 {
                d = refract((-d).normalize(), n, self.eta_before(i) / e.eta_behind())?;
            }
        }
        Some((Vec3::new(o.x, o.y, -o.z), Vec3::new(d.x, d.y, -d.z), weight))
    }

    /// Traces a camera-space ray from the scene in through the elements (the aperture stop
    /// as a circle): the ray leaving the rear element.
    fn trace_from_scene(&self, o: Vec3, d: Vec3) -> Option<(Vec3, Vec3)> {
        let (mut o, mut d) = (Vec3::new(o.x, o.y, -o.z), Vec3::new(d.x, d.y, -d.z));
        let mut z = -self.front_z();
        for (i, e) in self.elements.iter().enumerate() {
            let (p, n) = meet_element(e, z, o, d)?;
            if p.x * p.x + p.y * p.y > e.aperture_radius * e.aperture_radius {
                return None;
            }
            o = p;
            if e.curvature != 0.0 {
                d = refract((-d).normalize(), n, e.eta_behind() / self.eta_before(i))?;
            }
            z += e.thickness;
        }
        Some((Vec3::new(o.x, o.y, -o.z), Vec3::new(d.x, d.y, -d.z)))
    }

    /// The principal plane and focal point (z) of rays entering parallel at (o, d) and
    /// leaving at (o2, d2).
    fn cardinal_points(o_in: Vec3, o_out: Vec3, d_out: Vec3) -> (f32, f32) {
        let tf = -o_out.x / d_out.x;
        let fz = -(o_out + d_out * tf).z;
        let tp = (o_in.x - o_out.x) / d_out.x;
        let pz = -(o_out + d_out * tp).z;
        (pz, fz)
    }

    /// The film distance behind the rear element that focuses at `focus_distance` (m),
    /// by the thick-lens approximation (pbrt-v4's).
    fn focus_thick_lens(&self, focus_distance: f32) -> Result<f32, String> {
        let x = 0.001 * 2.0 * self.half_diagonal;
        let blocked = || "the lens system lets no paraxial ray through (is its stop tiny?)";
        let o = Vec3::new(x, 0.0, self.front_z() + 1.0);
        let (o2, d2) = self.trace_from_scene(o, -Vec3::Z).ok_or_else(blocked)?;
        let (pz0, fz0) = Self::cardinal_points(o, o2, d2);
        let o = Vec3::new(x, 0.0, self.rear_z() - 1.0);
        let (o2, d2, _) = self.trace_from_film(o, Vec3::Z).ok_or_else(blocked)?;
        let (pz1, _) = Self::cardinal_points(o, o2, d2);
        let f = fz0 - pz0;
        let z = -focus_distance;
        let c = (pz1 - z - pz0) * (pz1 - z - 4.0 * f - pz0);
        if c.is_nan() || c <= 0.0 {
            return Err(format!(
                "focusdistance {focus_distance} is too short for this lens system"
            ));
        }
        let delta = (pz1 - z + pz0 - c.sqrt()) / 2.0;
        Ok(self.rear_z() + delta)
    }

    /// Bounds on the rear element's plane of the points film points at distance r0..r1 from
    /// the axis (on +x) see through the whole system.
    fn bound_exit_pupil(&self, r0: f32, r1: f32) -> Bounds2 {
        let rear = 1.5 * self.rear_radius();
        let mut b = Bounds2::EMPTY;
        for i in 0..PUPIL_SAMPLES {
            let x = r0 + (i as f32 + 0.5) / PUPIL_SAMPLES as f32 * (r1 - r0);
            let film = Vec3::new(x, 0.0, 0.0);
            let u = Vec2::new(radical_inverse(2, i as u32), radical_inverse(3, i as u32));
            let p = Vec2::splat(-rear) + u * 2.0 * rear;
            if b.contains(p) {
                continue;
            }
            let on_rear = Vec3::new(p.x, p.y, self.rear_z());
            if self.trace_from_film(film, on_rear - film).is_some() {
                b.min = b.min.min(p);
                b.max = b.max.max(p);
            }
        }
        if b.is_degenerate() {
            return b;
        }
        let pad = 2.0 * (2.0 * rear * std::f32::consts::SQRT_2) / (PUPIL_SAMPLES as f32).sqrt();
        Bounds2 {
            min: b.min - Vec2::splat(pad),
            max: b.max + Vec2::splat(pad),
        }
    }

    /// The camera-space ray for raster point `film` of a `size` frame and lens sample
    /// `u_lens`, with its weight; `None` where the lens system blocks it.
    pub fn ray(&self, film: Vec2, size: Vec2, u_lens: Vec2) -> Option<(Vec3, Vec3, f32)> {
        let s = film / size;
        let p2 = -self.half_extent + s * 2.0 * self.half_extent;
        let p_film = Vec3::new(-p2.x, p2.y, 0.0);
        let r = Vec2::new(p_film.x, p_film.y).length();
        let bin = ((r / self.half_diagonal * PUPIL_BINS as f32) as usize).min(PUPIL_BINS - 1);
        let b = self.pupils[bin];
        if b.is_degenerate() {
            return None;
        }
        let lens = b.min + u_lens * (b.max - b.min);
        let area = (b.max.x - b.min.x) * (b.max.y - b.min.y);
        let (sin, cos) = if r != 0.0 {
            (p_film.y / r, p_film.x / r)
        } else {
            (0.0, 1.0)
        };
        let pupil = Vec3::new(
            cos * lens.x - sin * lens.y,
            sin * lens.x + cos * lens.y,
            self.rear_z(),
        );
        let d_film = pupil - p_film;
        let (o, d, w) = self.trace_from_film(p_film, d_film)?;
        let cos_theta = d_film.normalize().z;
        let rz = self.rear_z();
        Some((o, d, w * cos_theta.powi(4) * area / (rz * rz)))
    }
}

impl ApertureShape {
    /// The stop's transmission at `uv` ∈ [-1, 1]² of the stop's radius, normalised as
    /// pbrt-v4 normalises its aperture images: the mean over the square is that of the
    /// circle (π/4), so that every shape passes as much light as the circle. As pbrt-v4
    /// flips its images in y, the polygons are read at (u, −v).
    fn weight(self, uv: Vec2) -> f32 {
        use std::f32::consts::PI;
        let p = Vec2::new(uv.x, -uv.y);
        match self {
            ApertureShape::Circle => f32::from(uv.length_squared() <= 1.0),
            ApertureShape::Gaussian => {
                let e = (-1.0f32).exp();
                ((-uv.length_squared()).exp() - e).max(0.0) / (1.0 - 2.0 * e)
            }
            ApertureShape::Square => {
                if uv.x.abs() < 0.5 && uv.y.abs() < 0.5 {
                    PI
                } else {
                    0.0
                }
            }
            ApertureShape::Pentagon | ApertureShape::Star => {
                let poly = polygon(self);
                if inside(&poly, p) {
                    PI / area(&poly)
                } else {
                    0.0
                }
            }
        }
    }
}

/// pbrt-v4's pentagon (circumradius 0.8, a vertex up) or five-pointed star (outer radius 1).
fn polygon(shape: ApertureShape) -> Vec<Vec2> {
    use std::f32::consts::PI;
    if shape == ApertureShape::Pentagon {
        (0..5)
            .map(|i| {
                let a = PI / 2.0 - i as f32 * 2.0 * PI / 5.0;
                Vec2::new(a.cos(), a.sin()) * 0.8
            })
            .collect()
    } else {
        let inner = (72f32.to_radians()).cos() / (36f32.to_radians()).cos();
        (0..10)
            .map(|i| {
                let r = if i % 2 == 1 { 1.0 } else { inner };
                let a = PI * i as f32 / 5.0;
                Vec2::new(a.cos(), a.sin()) * r
            })
            .collect()
    }
}

/// Even-odd test of `p` against the closed polygon `poly`.
fn inside(poly: &[Vec2], p: Vec2) -> bool {
    let mut odd = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            odd = !odd;
        }
    }
    odd
}

/// The polygon's area (shoelace).
fn area(poly: &[Vec2]) -> f32 {
    let mut a = 0.0;
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        a += p.x * q.y - q.x * p.y;
    }
    (a / 2.0).abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A thin biconvex singlet (f ≈ 50 mm) with a stop in front of it.
    fn singlet() -> RealisticDesc {
        RealisticDesc {
            elements: vec![
                [0.0, 2.0, 0.0, 20.0],
                [51.7, 4.0, 1.5, 24.0],
                [-51.7, 48.0, 1.0, 24.0],
            ],
            aperture_diameter_mm: 20.0,
            focus_distance: 10.0,
            film_diagonal_mm: 35.0,
            aperture: ApertureShape::Circle,
        }
    }

    #[test]
    fn rays_from_the_film_centre_meet_again_on_the_plane_in_focus() {
        // Stopped down to f/13, so that the singlet's spherical aberration stays small.
        let lens = LensSystem::new(
            &RealisticDesc {
                aperture_diameter_mm: 4.0,
                ..singlet()
            },
            64,
            64,
        )
        .unwrap();
        let size = Vec2::splat(64.0);
        // On the axis: off it, a singlet's field curvature moves the sharpest plane by
        // metres at this distance (0.1 mm behind the lens is 3 m in front of it).
        let spread_at = |z: f32| {
            let mut hits = Vec::new();
            for i in 1..32 {
                let u = Vec2::new(radical_inverse(2, i), radical_inverse(3, i));
                if let Some((o, d, w)) = lens.ray(Vec2::splat(32.0), size, u) {
                    assert!(w > 0.0 && d.z > 0.0, "{o} {d} {w}");
                    hits.push(o + d * ((z - o.z) / d.z));
                }
            }
            assert!(hits.len() >= 8, "vignetted: {hits:?}");
            hits.iter()
                .map(|h| (*h - hits[0]).length())
                .fold(0.0, f32::max)
        };
        let focused = spread_at(10.0);
        // Elsewhere the blur circle is the ~4 mm aperture scaled by |z − 10| / 10.
        for z in [1.5, 3.0, 30.0] {
            let blur = spread_at(z);
            assert!(
                focused < 0.5 * blur,
                "spread {focused} m at 10 m, {blur} m at {z} m"
            );
        }
    }

    #[test]
    fn every_aperture_passes_the_circles_light() {
        let n = 400;
        for shape in [
            ApertureShape::Gaussian,
            ApertureShape::Square,
            ApertureShape::Pentagon,
            ApertureShape::Star,
        ] {
            let mut sum = 0.0f64;
            for i in 0..n {
                for j in 0..n {
                    let uv = Vec2::new(
                        -1.0 + 2.0 * (i as f32 + 0.5) / n as f32,
                        -1.0 + 2.0 * (j as f32 + 0.5) / n as f32,
                    );
                    sum += shape.weight(uv) as f64;
                }
            }
            let mean = sum / (n * n) as f64;
            assert!(
                (mean - std::f64::consts::FRAC_PI_4).abs() < 0.01,
                "{shape:?}: {mean}"
            );
        }
        // The pentagon points down on the stop (pbrt-v4 flips its image).
        assert!(ApertureShape::Pentagon.weight(Vec2::new(0.0, -0.75)) > 0.0);
        assert_eq!(ApertureShape::Pentagon.weight(Vec2::new(0.0, 0.75)), 0.0);
    }

    #[test]
    fn a_focus_distance_the_lens_cannot_reach_is_an_error() {
        let mut d = singlet();
        d.focus_distance = 0.01;
        assert!(LensSystem::new(&d, 64, 64).is_err());
    }
}
