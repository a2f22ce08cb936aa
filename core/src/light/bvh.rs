//! pbrt-v4's `"bvh"` light sampler: a binary tree over the lights that have a position
//! (area, point, spot, goniometric, projection), each node bounding its lights' box, the
//! cone of their emission directions and their power, so that a shading point picks a
//! light by descending the tree in proportion to each child's *importance* from that
//! point (power over squared distance, cut by the angles the cones allow). Lights at
//! infinity take 1 / (n + 1) each, as pbrt-v4 gives them.
//!
//! Owns the light bounds ([`LightBounds`], [`Light::light_bounds`]), the tree's build
//! (pbrt-v4's surface-area-orientation heuristic over 12 buckets) and its sampling and
//! pmf. It must not sample points on lights or trace rays; which sampler a scene uses is
//! [`super::chooser::LightSampler`]'s business.

use std::f32::consts::PI;

use glam::Vec3A;

use super::Light;

/// Where a light's emission can come from and go: a box, the cone (axis `w`, half-angle
/// cosine `cos_o`) of its surface normals or emission axes, how far beyond that cone light
/// leaves (`cos_e`, from the normals: π/2 for diffuse emitters), and its power bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightBounds {
    /// Box corner (min).
    pub lo: Vec3A,
    /// Box corner (max).
    pub hi: Vec3A,
    /// Cone axis (unit).
    pub w: Vec3A,
    /// Power bound (≥ 0; 0: an empty bound).
    pub phi: f32,
    /// cos of the normals' cone half-angle.
    pub cos_o: f32,
    /// cos of the emission's spread beyond the normals.
    pub cos_e: f32,
    /// Emits on both sides of its normals.
    pub two_sided: bool,
}

/// cos(max(0, a − b)) from the sines and cosines of a and b.
#[inline]
fn cos_sub_clamped(sin_a: f32, cos_a: f32, sin_b: f32, cos_b: f32) -> f32 {
    if cos_a > cos_b {
        1.0
    } else {
        cos_a * cos_b + sin_a * sin_b
    }
}

/// sin(max(0, a − b)) from the sines and cosines of a and b.
#[inline]
fn sin_sub_clamped(sin_a: f32, cos_a: f32, sin_b: f32, cos_b: f32) -> f32 {
    if cos_a > cos_b {
        0.0
    } else {
        sin_a * cos_b - cos_a * sin_b
    }
}

#[inline]
fn safe_sqrt(x: f32) -> f32 {
    x.max(0.0).sqrt()
}

impl LightBounds {
    /// A bound with nothing in it (the identity of [`LightBounds::union`]).
    pub const EMPTY: LightBounds = LightBounds {
        lo: Vec3A::splat(f32::INFINITY),
        hi: Vec3A::splat(f32::NEG_INFINITY),
        w: Vec3A::Z,
        phi: 0.0,
        cos_o: 1.0,
        cos_e: 1.0,
        two_sided: false,
    };

    fn centroid(&self) -> Vec3A {
        (self.lo + self.hi) * 0.5
    }

    /// How much light this bound may send to a point `p` whose shading normal is `n`
    /// (zero: none, so the tree never descends there; `n` zero in a medium).
    #[inline]
    pub fn importance(&self, p: Vec3A, n: Vec3A) -> f32 {
        let pc = self.centroid();
        let d2 = p
            .distance_squared(pc)
            .max((self.hi - self.lo).length() * 0.5)
            .max(f32::MIN_POSITIVE);
        let wi = (p - pc).normalize_or_zero();
        let mut cos_w = self.w.dot(wi);
        if self.two_sided {
            cos_w = cos_w.abs();
        }
        let sin_w = safe_sqrt(1.0 - cos_w * cos_w);
        // The cone of directions the box subtends from p, by its bounding sphere.
        let radius = (self.hi - self.lo).length() * 0.5;
        let dc2 = p.distance_squared(pc);
        let cos_b = if dc2 < radius * radius {
            -1.0
        } else {
            safe_sqrt(1.0 - radius * radius / dc2)
        };
        let sin_b = safe_sqrt(1.0 - cos_b * cos_b);
        // The smallest angle between the emission cone and the direction to p.
        let sin_o = safe_sqrt(1.0 - self.cos_o * self.cos_o);
        let cos_x = cos_sub_clamped(sin_w, cos_w, sin_o, self.cos_o);
        let sin_x = sin_sub_clamped(sin_w, cos_w, sin_o, self.cos_o);
        let cos_p = cos_sub_clamped(sin_x, cos_x, sin_b, cos_b);
        if cos_p <= self.cos_e {
            return 0.0;
        }
        let mut imp = self.phi * cos_p / d2;
        if n != Vec3A::ZERO {
            let cos_i = wi.dot(n).abs();
            let sin_i = safe_sqrt(1.0 - cos_i * cos_i);
            imp *= cos_sub_clamped(sin_i, cos_i, sin_b, cos_b);
        }
        imp.max(0.0)
    }

    /// The bound of both.
    pub fn union(a: &LightBounds, b: &LightBounds) -> LightBounds {
        if a.phi == 0.0 {
            return *b;
        }
        if b.phi == 0.0 {
            return *a;
        }
        let (w, cos_o) = cone_union((a.w, a.cos_o), (b.w, b.cos_o));
        LightBounds {
            lo: a.lo.min(b.lo),
            hi: a.hi.max(b.hi),
            w,
            phi: a.phi + b.phi,
            cos_o,
            cos_e: a.cos_e.min(b.cos_e),
            two_sided: a.two_sided || b.two_sided,
        }
    }

    /// pbrt-v4's cost of a bound for the split heuristic: power × the solid-angle measure
    /// of its cones × its surface area.
    fn cost(&self) -> f32 {
        let theta_o = self.cos_o.clamp(-1.0, 1.0).acos();
        let theta_e = self.cos_e.clamp(-1.0, 1.0).acos();
        let theta_w = (theta_o + theta_e).min(PI);
        let sin_o = safe_sqrt(1.0 - self.cos_o * self.cos_o);
        let m_omega = 2.0 * PI * (1.0 - self.cos_o)
            + PI / 2.0
                * (2.0 * theta_w * sin_o - (theta_o - 2.0 * theta_w).cos() - 2.0 * theta_o * sin_o
                    + self.cos_o);
        let d = (self.hi - self.lo).max(Vec3A::ZERO);
        let area = 2.0 * (d.x * d.y + d.y * d.z + d.z * d.x);
        self.phi * m_omega * area
    }
}

/// The smallest cone (axis, cos half-angle) holding both cones.
fn cone_union(a: (Vec3A, f32), b: (Vec3A, f32)) -> (Vec3A, f32) {
    let theta_a = a.1.clamp(-1.0, 1.0).acos();
    let theta_b = b.1.clamp(-1.0, 1.0).acos();
    let theta_d = a.0.dot(b.0).clamp(-1.0, 1.0).acos();
    if (theta_d + theta_b).min(PI) <= theta_a {
        return a;
    }
    if (theta_d + theta_a).min(PI) <= theta_b {
        return b;
    }
    let theta_o = (theta_a + theta_d + theta_b) / 2.0;
    if theta_o >= PI {
        return (Vec3A::Z, -1.0);
    }
    let axis = a.0.cross(b.0);
    if axis.length_squared() == 0.0 {
        return (Vec3A::Z, -1.0);
    }
    let rot = glam::Quat::from_axis_angle(axis.normalize().into(), theta_o - theta_a);
    (
        Vec3A::from(rot * glam::Vec3::from(a.0)).normalize(),
        theta_o.cos(),
    )
}

impl Light {
    /// This light's bound for the light tree, or `None` for a light at infinity (the
    /// tree cannot bound it).
    pub fn light_bounds(&self) -> Option<LightBounds> {
        let point = |p: Vec3A, w: Vec3A, phi: f32, cos_o: f32, cos_e: f32| LightBounds {
            lo: p,
            hi: p,
            w,
            phi,
            cos_o,
            cos_e,
            two_sided: false,
        };
        let max = |e: super::Emission| e.rgb.max_element().max(0.0);
        Some(match *self {
            Light::Triangle {
                p,
                n,
                area,
                radiance,
                two_sided,
            } => LightBounds {
                lo: p[0].min(p[1]).min(p[2]),
                hi: p[0].max(p[1]).max(p[2]),
                w: n,
                phi: max(radiance) * area * PI,
                cos_o: 1.0,
                cos_e: 0.0,
                two_sided,
            },
            Light::Sphere {
                center,
                radius,
                radiance,
                two_sided,
                ..
            } => LightBounds {
                lo: center - Vec3A::splat(radius),
                hi: center + Vec3A::splat(radius),
                w: Vec3A::Z,
                phi: max(radiance) * 4.0 * PI * radius * radius * PI,
                cos_o: -1.0,
                cos_e: 0.0,
                two_sided,
            },
            Light::Disk {
                world_from_object,
                n,
                height,
                radius,
                area,
                radiance,
                two_sided,
                ..
            } => {
                let corner = |x: f32, y: f32| {
                    Vec3A::from(world_from_object.transform_point3(glam::Vec3::new(x, y, height)))
                };
                let c = [
                    corner(-radius, -radius),
                    corner(radius, -radius),
                    corner(-radius, radius),
                    corner(radius, radius),
                ];
                LightBounds {
                    lo: c[0].min(c[1]).min(c[2]).min(c[3]),
                    hi: c[0].max(c[1]).max(c[2]).max(c[3]),
                    w: n,
                    phi: max(radiance) * area * PI,
                    cos_o: 1.0,
                    cos_e: 0.0,
                    two_sided,
                }
            }
            Light::Point { p, intensity } => {
                point(p, Vec3A::Z, 4.0 * PI * max(intensity), -1.0, 0.0)
            }
            // A partial quadric or a patch: its box, emitting every way (a curved surface's
            // normals span more than one cone worth bounding here).
            Light::Surface {
                ref shape,
                radiance,
                two_sided,
            } => {
                let (lo, hi) = shape.bounds();
                LightBounds {
                    lo,
                    hi,
                    w: Vec3A::Z,
                    phi: max(radiance) * shape.area() * PI,
                    cos_o: -1.0,
                    cos_e: 0.0,
                    two_sided,
                }
            }
            Light::Spot {
                p,
                axis,
                intensity,
                cos_total,
                cos_start,
            } => {
                let mut cos_e =
                    (cos_total.clamp(-1.0, 1.0).acos() - cos_start.clamp(-1.0, 1.0).acos()).cos();
                // Room for round-off in the importance's cos θ' (pbrt-v4 does the same).
                if cos_e == 1.0 && cos_total != cos_start {
                    cos_e = 0.999;
                }
                point(p, axis, 4.0 * PI * max(intensity), cos_start, cos_e)
            }
            Light::Goniometric(ref g) => point(g.position, Vec3A::Z, g.bound_power(), -1.0, 0.0),
            Light::Projection(ref pr) => point(
                pr.position,
                pr.axis(),
                pr.bound_power(),
                1.0,
                pr.cos_total_width(),
            ),
            Light::Distant { .. } | Light::Infinite { .. } | Light::Environment { .. } => {
                return None;
            }
        })
    }
}

/// One node: a leaf holds a light, an interior node its second child (its first
/// follows it).
#[derive(Clone, Debug)]
struct Node {
    bounds: LightBounds,
    /// Leaf: the light's index; interior: the second child's node index.
    child_or_light: u32,
    leaf: bool,
}

/// The tree and the lights at infinity beside it.
#[derive(Clone, Debug, Default)]
pub struct BvhLightSampler {
    nodes: Vec<Node>,
    /// Lights at infinity, by index.
    infinite: Vec<u32>,
    /// Per light: the path from the root to its leaf (bit d: second child at depth d),
    /// `None` for lights at infinity and lights without power.
    trail: Vec<Option<u64>>,
}

/// Depth below which a subtree must split at its median so that a trail fits 64 bits.
const MAX_TRAIL: u32 = 63;

impl BvhLightSampler {
    /// Builds the tree over `lights`' bounded lights with power.
    pub fn new(lights: &[Light]) -> Self {
        let mut s = Self {
            trail: vec![None; lights.len()],
            ..Self::default()
        };
        let mut bounded = Vec::new();
        for (i, l) in lights.iter().enumerate() {
            match l.light_bounds() {
                None => s.infinite.push(i as u32),
                Some(b) if b.phi > 0.0 && b.phi.is_finite() => bounded.push((i as u32, b)),
                Some(_) => {}
            }
        }
        if !bounded.is_empty() {
            let n = bounded.len();
            s.build(&mut bounded, 0, n, 0, 0);
        }
        s
    }

    /// Whether the tree holds lights.
    pub fn has_tree(&self) -> bool {
        !self.nodes.is_empty()
    }

    /// Number of lights in the tree.
    pub fn bounded_count(&self) -> usize {
        self.trail.iter().filter(|t| t.is_some()).count()
    }

    fn build(
        &mut self,
        lights: &mut [(u32, LightBounds)],
        start: usize,
        end: usize,
        trail: u64,
        depth: u32,
    ) -> (usize, LightBounds) {
        if end - start == 1 {
            let (light, b) = lights[start];
            self.nodes.push(Node {
                bounds: b,
                child_or_light: light,
                leaf: true,
            });
            self.trail[light as usize] = Some(trail);
            return (self.nodes.len() - 1, b);
        }
        let mid = split(&mut lights[start..end], depth).map_or((start + end) / 2, |m| start + m);
        let index = self.nodes.len();
        self.nodes.push(Node {
            bounds: LightBounds::EMPTY,
            child_or_light: 0,
            leaf: false,
        });
        let (_, b0) = self.build(lights, start, mid, trail, depth + 1);
        let (c1, b1) = self.build(lights, mid, end, trail | (1 << depth), depth + 1);
        let b = LightBounds::union(&b0, &b1);
        self.nodes[index] = Node {
            bounds: b,
            child_or_light: c1 as u32,
            leaf: false,
        };
        (index, b)
    }

    /// Probability of choosing a light at infinity, each.
    #[inline]
    fn p_each_infinite(&self) -> f32 {
        1.0 / (self.infinite.len() + usize::from(self.has_tree())) as f32
    }

    /// Chooses a light for the point `p` with shading normal `n` (zero in a medium):
    /// (index, probability), or `None` where no light can reach it.
    #[inline]
    pub fn sample(&self, p: Vec3A, n: Vec3A, u: f32) -> Option<(u32, f32)> {
        let n_inf = self.infinite.len();
        let p_inf = n_inf as f32 * self.p_each_infinite();
        if u < p_inf {
            let i = ((u / p_inf * n_inf as f32) as usize).min(n_inf - 1);
            return Some((self.infinite[i], self.p_each_infinite()));
        }
        if !self.has_tree() {
            return None;
        }
        let mut u = ((u - p_inf) / (1.0 - p_inf)).min(1.0 - f32::EPSILON / 2.0);
        let mut pmf = 1.0 - p_inf;
        let mut i = 0usize;
        loop {
            let node = &self.nodes[i];
            if node.leaf {
                if i > 0 || node.bounds.importance(p, n) > 0.0 {
                    return Some((node.child_or_light, pmf));
                }
                return None;
            }
            let second = node.child_or_light as usize;
            let c0 = self.nodes[i + 1].bounds.importance(p, n);
            let c1 = self.nodes[second].bounds.importance(p, n);
            let sum = c0 + c1;
            if sum <= 0.0 {
                return None;
            }
            let p0 = c0 / sum;
            if u < p0 {
                u = (u / p0).min(1.0 - f32::EPSILON / 2.0);
                pmf *= p0;
                i += 1;
            } else {
                u = ((u - p0) / (1.0 - p0)).min(1.0 - f32::EPSILON / 2.0);
                pmf *= c1 / sum;
                i = second;
            }
        }
    }

    /// Probability that [`BvhLightSampler::sample`] at (`p`, `n`) chooses light `light`.
    #[inline]
    pub fn pmf(&self, p: Vec3A, n: Vec3A, light: u32) -> f32 {
        let Some(&trail) = self.trail.get(light as usize) else {
            return 0.0;
        };
        let Some(mut trail) = trail else {
            return if self.infinite.contains(&light) {
                self.p_each_infinite()
            } else {
                0.0
            };
        };
        let p_inf = self.infinite.len() as f32 * self.p_each_infinite();
        let mut pmf = 1.0 - p_inf;
        let mut i = 0usize;
        loop {
            let node = &self.nodes[i];
            if node.leaf {
                if i == 0 && node.bounds.importance(p, n) <= 0.0 {
                    return 0.0;
                }
                return pmf;
            }
            let second = node.child_or_light as usize;
            let c0 = self.nodes[i + 1].bounds.importance(p, n);
            let c1 = self.nodes[second].bounds.importance(p, n);
            let sum = c0 + c1;
            if sum <= 0.0 {
                return 0.0;
            }
            if trail & 1 == 0 {
                pmf *= c0 / sum;
                i += 1;
            } else {
                pmf *= c1 / sum;
                i = second;
            }
            trail >>= 1;
        }
    }
}

/// Where to split `lights` (an index in 1..len), by pbrt-v4's heuristic over 12 buckets
/// of centroids along each axis; `None` for the median.
fn split(lights: &mut [(u32, LightBounds)], depth: u32) -> Option<usize> {
    const BUCKETS: usize = 12;
    let n = lights.len();
    // Deep subtrees split at the median, which keeps every trail within 64 bits.
    if depth + usize::BITS - (n - 1).leading_zeros() >= MAX_TRAIL {
        return None;
    }
    let (mut lo, mut hi) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
    let (mut clo, mut chi) = (lo, hi);
    for (_, b) in lights.iter() {
        lo = lo.min(b.lo);
        hi = hi.max(b.hi);
        clo = clo.min(b.centroid());
        chi = chi.max(b.centroid());
    }
    let diag = hi - lo;
    let bucket = |c: Vec3A, dim: usize| -> usize {
        let t = (c[dim] - clo[dim]) / (chi[dim] - clo[dim]);
        ((BUCKETS as f32 * t) as usize).min(BUCKETS - 1)
    };
    let mut best: Option<(f32, usize, usize)> = None;
    for dim in 0..3 {
        if chi[dim] == clo[dim] {
            continue;
        }
        let mut buckets = [LightBounds::EMPTY; BUCKETS];
        for (_, b) in lights.iter() {
            let k = bucket(b.centroid(), dim);
            buckets[k] = LightBounds::union(&buckets[k], b);
        }
        let kr = diag.max_element() / diag[dim].max(f32::MIN_POSITIVE);
        for k in 0..BUCKETS - 1 {
            let below = buckets[..=k]
                .iter()
                .fold(LightBounds::EMPTY, |a, b| LightBounds::union(&a, b));
            let above = buckets[k + 1..]
                .iter()
                .fold(LightBounds::EMPTY, |a, b| LightBounds::union(&a, b));
            let cost = kr * (below.cost() + above.cost());
            if cost > 0.0 && best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, k, dim));
            }
        }
    }
    let (_, k, dim) = best?;
    // Partition: lights at or below bucket k first (stable, so builds are reproducible).
    let (mut left, mut right): (Vec<_>, Vec<_>) = lights
        .iter()
        .copied()
        .partition(|(_, b)| bucket(b.centroid(), dim) <= k);
    let mid = left.len();
    if mid == 0 || mid == n {
        return None;
    }
    left.append(&mut right);
    lights.copy_from_slice(&left);
    Some(mid)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::description::Rgb;
    use crate::light::{Emission, LightChooser};

    /// A scene of many small lights: triangles facing different ways, points, spots.
    fn lights() -> Vec<Light> {
        let mut v = Vec::new();
        let mut h = 0x9e3779b9u32;
        let mut rnd = || {
            h ^= h << 13;
            h ^= h >> 17;
            h ^= h << 5;
            h as f32 / u32::MAX as f32
        };
        for i in 0..40 {
            let c = Vec3A::new(rnd() * 10.0 - 5.0, rnd() * 4.0, rnd() * 10.0 - 5.0);
            let e = Emission::rgb(Rgb::new(rnd() + 0.1, rnd() + 0.1, rnd() + 0.1) * 5.0);
            match i % 3 {
                0 => {
                    let a = c + Vec3A::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5);
                    let b = c + Vec3A::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5);
                    let cr = (a - c).cross(b - c);
                    v.push(Light::Triangle {
                        p: [c, a, b],
                        n: cr.normalize(),
                        area: cr.length() / 2.0,
                        radiance: e,
                        two_sided: i % 2 == 0,
                    });
                }
                1 => v.push(Light::Point { p: c, intensity: e }),
                _ => v.push(Light::Spot {
                    p: c,
                    axis: Vec3A::new(rnd() - 0.5, -1.0, rnd() - 0.5).normalize(),
                    intensity: e,
                    cos_total: 0.6,
                    cos_start: 0.8,
                }),
            }
        }
        v.push(Light::Infinite {
            radiance: Emission::rgb(Rgb::ONE),
            scene_radius: 10.0,
        });
        v
    }

    fn points() -> Vec<(Vec3A, Vec3A)> {
        (0..12)
            .map(|i| {
                let t = i as f32;
                let p = Vec3A::new((t * 1.7).sin() * 4.0, (t * 0.9).cos() * 2.0 + 1.0, t - 6.0);
                let n = Vec3A::new((t * 2.3).cos(), 1.0, (t * 0.4).sin()).normalize();
                (p, if i % 4 == 3 { Vec3A::ZERO } else { n })
            })
            .collect()
    }

    #[test]
    fn pmf_sums_to_one_and_matches_what_sampling_reports() {
        let l = lights();
        let s = BvhLightSampler::new(&l);
        assert_eq!(s.bounded_count(), 40);
        let m = 20_000;
        for (p, n) in points() {
            // Where a node's children can both not reach p the descent stops there with
            // no light (pbrt-v4's too): the pmf sums to 1 less that share.
            let mut none = 0;
            for k in 0..m {
                let u = (k as f32 + 0.5) / m as f32;
                match s.sample(p, n, u) {
                    Some((i, pmf)) => {
                        let again = s.pmf(p, n, i);
                        assert!((pmf - again).abs() <= 1e-5 * again, "{pmf} vs {again}");
                    }
                    None => none += 1,
                }
            }
            let sum: f64 = (0..l.len() as u32).map(|i| s.pmf(p, n, i) as f64).sum();
            let lost = none as f64 / m as f64;
            assert!(
                (sum + lost - 1.0).abs() < 1e-3,
                "at {p}: Σ pmf = {sum}, lost {lost}"
            );
        }
        // Point lights reach everywhere: nothing is lost, the pmf sums to 1.
        let points: Vec<Light> = l
            .iter()
            .filter(|l| matches!(l, Light::Point { .. } | Light::Infinite { .. }))
            .cloned()
            .collect();
        let s = BvhLightSampler::new(&points);
        for (p, n) in self::points() {
            let sum: f64 = (0..points.len() as u32)
                .map(|i| s.pmf(p, n, i) as f64)
                .sum();
            assert!((sum - 1.0).abs() < 1e-5, "at {p}: Σ pmf = {sum}");
        }
    }

    /// Unoccluded irradiance each light sends to the point (p, n): what a light
    /// sampler's estimate f(l) / pmf(l) must average to, whatever it chooses.
    fn contribution(l: &Light, p: Vec3A, n: Vec3A) -> f64 {
        let cos = |wi: Vec3A| {
            if n == Vec3A::ZERO {
                1.0
            } else {
                wi.dot(n).abs()
            }
        };
        match *l {
            Light::Triangle { .. } => {
                // A fixed set of points on the triangle: deterministic, positive.
                (0..16)
                    .map(|k| {
                        let u = glam::Vec2::new(
                            (k % 4) as f32 / 4.0 + 0.125,
                            (k / 4) as f32 / 4.0 + 0.125,
                        );
                        let s = l.sample_li(p, u, false, &crate::spectrum::Channels::Rgb);
                        s.map_or(0.0, |s| (s.li.x * cos(s.wi) / s.pdf) as f64)
                    })
                    .sum::<f64>()
                    / 16.0
            }
            Light::Infinite { .. } => 1.0,
            _ => {
                let s = l.sample_li(p, glam::Vec2::ZERO, false, &crate::spectrum::Channels::Rgb);
                s.map_or(0.0, |s| (s.li.x * cos(s.wi)) as f64)
            }
        }
    }

    #[test]
    fn its_estimate_is_unbiased_and_agrees_with_the_power_sampler() {
        let l = lights();
        let bvh = BvhLightSampler::new(&l);
        let power =
            LightChooser::from_weights(&l.iter().map(|l| l.power() as f64).collect::<Vec<_>>());
        let m = 400_000;
        for (p, n) in points() {
            let f: Vec<f64> = l.iter().map(|l| contribution(l, p, n)).collect();
            let exact: f64 = f.iter().sum();
            let (mut e_bvh, mut e_pow) = (0.0, 0.0);
            for k in 0..m {
                let u = (k as f32 + 0.5) / m as f32;
                if let Some((i, pmf)) = bvh.sample(p, n, u) {
                    e_bvh += f[i as usize] / pmf as f64;
                }
                let (i, pmf) = power.sample(u).unwrap();
                e_pow += f[i as usize] / pmf as f64;
            }
            let (e_bvh, e_pow) = (e_bvh / m as f64, e_pow / m as f64);
            assert!(
                (e_bvh - exact).abs() < 1e-3 * exact,
                "bvh {e_bvh} vs {exact}"
            );
            assert!(
                (e_pow - exact).abs() < 1e-3 * exact,
                "power {e_pow} vs {exact}"
            );
        }
    }

    #[test]
    fn a_light_that_cannot_reach_a_point_is_never_chosen_there() {
        // A one-sided triangle facing up, seen from below, beside a point light.
        let tri = Light::Triangle {
            p: [Vec3A::ZERO, Vec3A::X, Vec3A::Z],
            n: Vec3A::Y,
            area: 0.5,
            radiance: Emission::rgb(Rgb::ONE),
            two_sided: false,
        };
        let point = Light::Point {
            p: Vec3A::new(5.0, 0.0, 0.0),
            intensity: Emission::rgb(Rgb::ONE),
        };
        let s = BvhLightSampler::new(&[tri, point]);
        let below = Vec3A::new(0.3, -2.0, 0.3);
        assert_eq!(s.pmf(below, Vec3A::Y, 0), 0.0);
        assert!((s.pmf(below, Vec3A::Y, 1) - 1.0).abs() < 1e-6);
        assert!(s.pmf(Vec3A::new(0.3, 2.0, 0.3), Vec3A::Y, 0) > 0.5);
    }

    #[test]
    fn cone_union_holds_both_cones() {
        let (w, c) = cone_union((Vec3A::X, 1.0), (Vec3A::Y, 1.0));
        assert!((c - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-5);
        assert!((w.dot(Vec3A::X) - c).abs() < 1e-5 && (w.dot(Vec3A::Y) - c).abs() < 1e-5);
        assert_eq!(cone_union((Vec3A::X, 1.0), (-Vec3A::X, 1.0)).1, -1.0);
    }
}
