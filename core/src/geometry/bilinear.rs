//! Bilinear patches (pbrt-v4's `bilinearmesh`, and the quads of PLY files): the
//! ray–patch intersection, the hit's geometry, and sampling by area.
//!
//! Owns pbrt-v4's patch conventions: corners (p00, p10, p01, p11), p(u, v) the bilinear
//! blend, (u, v) the texture coordinates unless the mesh has `uv`s (then ∂p/∂u, ∂p/∂v
//! are re-expressed per texture coordinate), shading normals blended from `N`, and the
//! area sampling with a bilinear warp towards the corners' differential areas (uniform
//! for rectangles), and for a rectangle that subtends more than 10⁻⁴ sr, sampling
//! uniform in solid angle (Ureña et al.'s spherical rectangles; pbrt-v4 also warps that
//! sample by the receiver's cosine, which rayfarm's light interface, given no normal,
//! leaves out: the same expectation, a little more noise). The intersection is pbrt-v4's (Reshetov's), in f64 and with the
//! (u, v) range widened by 1e-9, so that a ray through the shared edge of two patches
//! finds one of them. It must not know about lights or materials.

use glam::{DVec3, Vec2, Vec3A};

use super::partials::Partials;
use super::quadric::weingarten;
use super::transform::coordinate_system;
use super::{Ray, SurfaceHit, gamma};

/// Slack on the (u, v) range of a hit, against rounding at shared edges.
const EDGE_SLACK: f64 = 1e-9;

/// A world-space bilinear patch mesh.
#[derive(Clone, Debug, Default)]
pub struct BilinearMesh {
    /// World-space positions.
    pub positions: Vec<Vec3A>,
    /// World-space unit shading normals per vertex, or empty.
    pub normals: Vec<Vec3A>,
    /// Per-vertex texture coordinates, or empty.
    pub uvs: Vec<Vec2>,
    /// Four indices a patch: p00, p10, p01, p11.
    pub indices: Vec<u32>,
    /// `ReverseOrientation` XOR handedness swap (used when there are no normals).
    pub flip_normals: bool,
}

impl BilinearMesh {
    /// Number of patches.
    pub fn patch_count(&self) -> u32 {
        (self.indices.len() / 4) as u32
    }

    /// Vertex indices of patch `i`.
    fn vertices(&self, i: u32) -> [usize; 4] {
        let k = 4 * i as usize;
        [0, 1, 2, 3].map(|j| self.indices[k + j] as usize)
    }

    /// Corners (p00, p10, p01, p11) of patch `i`.
    pub fn patch(&self, i: u32) -> [Vec3A; 4] {
        self.vertices(i).map(|v| self.positions[v])
    }

    /// Vertex normals of patch `i`, if the mesh has them.
    pub fn patch_normals(&self, i: u32) -> Option<[Vec3A; 4]> {
        (self.normals.len() == self.positions.len() && !self.normals.is_empty())
            .then(|| self.vertices(i).map(|v| self.normals[v]))
    }

    fn patch_uvs(&self, i: u32) -> Option<[Vec2; 4]> {
        (self.uvs.len() == self.positions.len() && !self.uvs.is_empty())
            .then(|| self.vertices(i).map(|v| self.uvs[v]))
    }
}

fn lerp<T: std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>>(t: f64, a: T, b: T) -> T {
    a * (1.0 - t) + b * t
}

fn lerp32<T: std::ops::Mul<f32, Output = T> + std::ops::Add<Output = T>>(t: f32, a: T, b: T) -> T {
    a * (1.0 - t) + b * t
}

/// The nearest hit of `ray` with patch `p` in (0, t_max): (t, u, v).
pub fn intersect_patch(ray: &Ray, t_max: f32, p: &[Vec3A; 4]) -> Option<(f32, f64, f64)> {
    let [p00, p10, p01, p11] = p.map(|c| c.as_dvec3());
    let (o, d) = (ray.o.as_dvec3(), ray.d.as_dvec3());
    // Quadratic in u for the distance from the ray to the line v ↦ p(u, v).
    let qn = (p10 - p00).cross(p01 - p11);
    let (e11, e00) = (p11 - p10, p01 - p00);
    let (q00, q10) = (p00 - o, p10 - o);
    let a = qn.dot(d);
    let c = q00.cross(d).dot(e00);
    let b = q10.cross(d).dot(e11) - (a + c);
    let roots = if a == 0.0 {
        if b == 0.0 {
            return None;
        }
        let u = -c / b;
        [u, f64::NAN]
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return None;
        }
        let q = -0.5 * (b + disc.sqrt().copysign(b));
        if q == 0.0 {
            [0.0, f64::NAN]
        } else {
            [q / a, c / q]
        }
    };
    let t_max = t_max as f64;
    let mut best: Option<(f64, f64, f64)> = None;
    for u in roots {
        if !(-EDGE_SLACK..=1.0 + EDGE_SLACK).contains(&u) {
            continue;
        }
        let pa = lerp(u, q00, q10);
        let pb = lerp(u, e00, e11);
        let n = d.cross(pb);
        let det = n.dot(n);
        if det == 0.0 {
            continue;
        }
        let n = n.cross(pa);
        let t = n.dot(pb) / det;
        let v = n.dot(d) / det;
        if t > 0.0
            && t < t_max
            && (-EDGE_SLACK..=1.0 + EDGE_SLACK).contains(&v)
            && best.is_none_or(|b| t < b.0)
        {
            best = Some((t, u.clamp(0.0, 1.0), v.clamp(0.0, 1.0)));
        }
    }
    let (t, u, v) = best?;
    let tf = t as f32;
    (tf > 0.0 && (tf as f64) < t_max).then_some((tf, u, v))
}

/// p, ∂p/∂u, ∂p/∂v at (u, v).
fn eval(p: &[Vec3A; 4], u: f32, v: f32) -> (Vec3A, Vec3A, Vec3A) {
    let [p00, p10, p01, p11] = *p;
    let pu0 = lerp32(v, p00, p01);
    let pu1 = lerp32(v, p10, p11);
    (
        lerp32(u, pu0, pu1),
        pu1 - pu0,
        lerp32(u, p01, p11) - lerp32(u, p00, p10),
    )
}

/// pbrt-v4's geometry at patch (u, v): (point, texture uv, ∂p/∂u, ∂p/∂v per texture
/// coordinate, unit geometric normal oriented, shading normal, shading ∂n/∂u, ∂n/∂v).
struct Local {
    p: Vec3A,
    uv: Vec2,
    dpdu: Vec3A,
    dpdv: Vec3A,
    n: Vec3A,
    ns: Option<Vec3A>,
    dndu: Vec3A,
    dndv: Vec3A,
}

fn local(mesh: &BilinearMesh, prim: u32, u: f32, v: f32) -> Local {
    let corners = mesh.patch(prim);
    let (p, mut dpdu, mut dpdv) = eval(&corners, u, v);
    let mut uv = Vec2::new(u, v);
    if let Some([t00, t10, t01, t11]) = mesh.patch_uvs(prim) {
        uv = lerp32(u, lerp32(v, t00, t01), lerp32(v, t10, t11));
        // ∂(s, t)/∂(u, v), and p's partials per texture coordinate.
        let k = t00 - t01 - t10 + t11;
        let dsdu = -t00.x + t10.x + v * k.x;
        let dsdv = -t00.x + t01.x + u * k.x;
        let dtdu = -t00.y + t10.y + v * k.y;
        let dtdv = -t00.y + t01.y + u * k.y;
        let inv = |x: f32| if x.abs() < 1e-8 { 0.0 } else { 1.0 / x };
        let dpds = dpdu * inv(dsdu) + dpdv * inv(dsdv);
        let mut dpdt = dpdu * inv(dtdu) + dpdv * inv(dtdv);
        let c = dpds.cross(dpdt);
        if c != Vec3A::ZERO && c.is_finite() {
            if dpdu.cross(dpdv).dot(c) < 0.0 {
                dpdt = -dpdt;
            }
            dpdu = dpds;
            dpdv = dpdt;
        }
    }
    let mut n = dpdu.cross(dpdv).normalize_or_zero();
    if n == Vec3A::ZERO {
        // A degenerate corner: the normal of the patch's two triangles.
        let [p00, p10, p01, p11] = corners;
        n = (p10 - p00)
            .cross(p01 - p00)
            .normalize_or((p11 - p10).cross(p11 - p01).normalize_or(Vec3A::Z));
    }
    if mesh.flip_normals {
        n = -n;
    }
    let [p00, p10, p01, p11] = corners.map(|c| c.as_dvec3());
    let (dndu, dndv) = weingarten(
        dpdu.as_dvec3(),
        dpdv.as_dvec3(),
        DVec3::ZERO,
        p00 - p01 - p10 + p11,
        DVec3::ZERO,
    );
    let mut l = Local {
        p,
        uv,
        dpdu,
        dpdv,
        n,
        ns: None,
        dndu: dndu.as_vec3a(),
        dndv: dndv.as_vec3a(),
    };
    if let Some([n00, n10, n01, n11]) = mesh.patch_normals(prim) {
        let ns = lerp32(u, lerp32(v, n00, n01), lerp32(v, n10, n11)).normalize_or_zero();
        if ns != Vec3A::ZERO && ns.is_finite() {
            if l.n.dot(ns) < 0.0 {
                l.n = -l.n;
            }
            l.ns = Some(ns);
            l.dndu = lerp32(v, n10, n11) - lerp32(v, n00, n01);
            l.dndv = lerp32(u, n01, n11) - lerp32(u, n00, n10);
        }
    }
    l
}

/// pbrt-v4's error bound of a point on patch `p`.
fn error(p: &[Vec3A; 4]) -> Vec3A {
    gamma(6) * p[0].abs().max(p[1].abs()).max(p[2].abs().max(p[3].abs()))
}

/// The hit on patch `prim` at parameters (u, v).
pub fn surface_hit(
    mesh: &BilinearMesh,
    shape: u32,
    prim: u32,
    t: f32,
    u: f32,
    v: f32,
) -> SurfaceHit {
    let l = local(mesh, prim, u, v);
    let ns = l.ns.unwrap_or(l.n);
    let mut dpdu = l.dpdu - ns * l.dpdu.dot(ns);
    if dpdu.length_squared() == 0.0 || !dpdu.is_finite() {
        dpdu = coordinate_system(ns).0;
    }
    SurfaceHit {
        t,
        p: l.p,
        p_error: error(&mesh.patch(prim)),
        n: l.n,
        ns,
        uv: l.uv,
        dpdu,
        shape,
        prim,
    }
}

/// Patch (u, v) of a point `q` on (or near) patch `p`: exact projections on a
/// parallelogram, Newton's method on the least-squares problem otherwise.
pub fn invert(p: &[Vec3A; 4], q: Vec3A) -> (f32, f32) {
    let mut uv = Vec2::splat(0.5);
    for _ in 0..12 {
        let (x, du, dv) = eval(p, uv.x, uv.y);
        let r = q - x;
        let (a, b, c) = (du.dot(du), du.dot(dv), dv.dot(dv));
        let det = a * c - b * b;
        if det.abs() < 1e-30 {
            break;
        }
        let (ru, rv) = (du.dot(r), dv.dot(r));
        let step = Vec2::new(c * ru - b * rv, a * rv - b * ru) / det;
        uv = (uv + step).clamp(Vec2::ZERO, Vec2::ONE);
        if step.length_squared() < 1e-14 {
            break;
        }
    }
    (uv.x, uv.y)
}

/// The hit data at world point `q` on patch `prim` (for textures at light samples).
pub fn hit_at(mesh: &BilinearMesh, shape: u32, prim: u32, q: Vec3A) -> SurfaceHit {
    let (u, v) = invert(&mesh.patch(prim), q);
    let mut h = surface_hit(mesh, shape, prim, 0.0, u, v);
    h.p = q;
    h
}

/// pbrt-v4's shading partials at world point `q` on patch `prim`.
pub fn partials(mesh: &BilinearMesh, prim: u32, q: Vec3A) -> Partials {
    let (u, v) = invert(&mesh.patch(prim), q);
    let l = local(mesh, prim, u, v);
    let Some(ns) = l.ns else {
        return Partials {
            dpdu: l.dpdu,
            dpdv: l.dpdv,
            dndu: l.dndu,
            dndv: l.dndv,
        };
    };
    // The geometric frame turned onto the shading normal, ∂p/∂u made orthogonal to it.
    let axis = l.n.cross(ns);
    let (dpdu, dpdv) = if axis.length_squared() > 1e-14 {
        let axis = axis.normalize();
        let cos = l.n.dot(ns).clamp(-1.0, 1.0);
        let sin = (1.0 - cos * cos).max(0.0).sqrt();
        let rot = |x: Vec3A| x * cos + axis.cross(x) * sin + axis * axis.dot(x) * (1.0 - cos);
        (rot(l.dpdu), rot(l.dpdv))
    } else {
        (l.dpdu, l.dpdv)
    };
    Partials {
        dpdu: dpdu - ns * dpdu.dot(ns),
        dpdv,
        dndu: l.dndu,
        dndv: l.dndv,
    }
}

/// One emissive patch, prepared for sampling by area.
#[derive(Clone, Debug)]
pub struct PatchSampler {
    /// Corners p00, p10, p01, p11.
    p: [Vec3A; 4],
    /// Vertex normals, which orient the sampled normal.
    normals: Option<[Vec3A; 4]>,
    flip: bool,
    /// Planar with equal diagonals: sampled uniformly in (u, v).
    rectangle: bool,
    /// The corners' differential areas |∂p/∂u × ∂p/∂v|, the bilinear warp's weights.
    w: [f32; 4],
    /// pbrt-v4's area (exact for rectangles, a 3 × 3 quadrature otherwise).
    area: f32,
}

impl PatchSampler {
    /// World bounding box of the four corners (a bilinear patch lies in their hull).
    pub fn bounds(&self) -> (Vec3A, Vec3A) {
        let lo = self.p[0].min(self.p[1]).min(self.p[2]).min(self.p[3]);
        let hi = self.p[0].max(self.p[1]).max(self.p[2]).max(self.p[3]);
        (lo, hi)
    }

    /// Patch `prim` of `mesh`.
    pub fn new(mesh: &BilinearMesh, prim: u32) -> Self {
        let p = mesh.patch(prim);
        let [p00, p10, p01, p11] = p;
        let rectangle = is_rectangle(&p);
        let area = if rectangle {
            p00.distance(p01) * p00.distance(p10)
        } else {
            let mut a = 0.0;
            const N: usize = 3;
            let at = |i: usize, j: usize| eval(&p, i as f32 / N as f32, j as f32 / N as f32).0;
            for i in 0..N {
                for j in 0..N {
                    a += 0.5
                        * (at(i + 1, j + 1) - at(i, j))
                            .cross(at(i + 1, j) - at(i, j + 1))
                            .length();
                }
            }
            a
        };
        Self {
            p,
            normals: mesh.patch_normals(prim),
            flip: mesh.flip_normals,
            rectangle,
            w: [
                (p10 - p00).cross(p01 - p00).length(),
                (p10 - p00).cross(p11 - p10).length(),
                (p01 - p00).cross(p11 - p01).length(),
                (p11 - p10).cross(p11 - p01).length(),
            ],
            area,
        }
    }

    /// pbrt-v4's area of the patch.
    pub fn area(&self) -> f32 {
        self.area
    }

    fn oriented_normal(&self, u: f32, v: f32, du: Vec3A, dv: Vec3A) -> Vec3A {
        let mut n = du.cross(dv).normalize_or(Vec3A::Z);
        if let Some([n00, n10, n01, n11]) = self.normals {
            let ns = lerp32(u, lerp32(v, n00, n01), lerp32(v, n10, n11));
            if n.dot(ns) < 0.0 {
                n = -n;
            }
        } else if self.flip {
            n = -n;
        }
        n
    }

    /// A point on the patch: (point, oriented unit normal, error bound, pdf per unit
    /// area there); `None` where the patch is degenerate at the sample.
    pub fn sample_area(&self, u: Vec2) -> Option<(Vec3A, Vec3A, Vec3A, f32)> {
        let (uv, pdf) = if self.rectangle {
            (u, 1.0)
        } else {
            let uv = sample_bilinear(u, self.w);
            (uv, bilinear_pdf(uv, self.w))
        };
        let (q, du, dv) = eval(&self.p, uv.x, uv.y);
        let jac = du.cross(dv).length();
        if jac == 0.0 || !jac.is_finite() {
            return None;
        }
        let n = self.oriented_normal(uv.x, uv.y, du, dv);
        let err =
            gamma(6) * (self.p[0].abs() + self.p[1].abs() + self.p[2].abs() + self.p[3].abs());
        Some((q, n, err, pdf / jac))
    }

    /// The pdf per unit area of [`PatchSampler::sample_area`] at `q` on the patch.
    pub fn pdf_area(&self, q: Vec3A) -> f32 {
        let (u, v) = invert(&self.p, q);
        let pdf = if self.rectangle {
            1.0
        } else {
            bilinear_pdf(Vec2::new(u, v), self.w)
        };
        let (_, du, dv) = eval(&self.p, u, v);
        let jac = du.cross(dv).length();
        if jac > 0.0 { pdf / jac } else { 0.0 }
    }
}

/// Below this solid angle a rectangle is sampled by area (pbrt-v4's threshold).
const MIN_SPHERICAL_AREA: f32 = 1e-4;

/// A rectangular patch as seen from one point: the frame and constants of Ureña et
/// al.'s spherical rectangle sampling (2013).
struct SphericalRect {
    o: Vec3A,
    x: Vec3A,
    y: Vec3A,
    z: Vec3A,
    x0: f32,
    x1: f32,
    y0: f32,
    y1: f32,
    z0: f32,
    b0: f32,
    b1: f32,
    k: f32,
    /// The solid angle.
    area: f32,
}

impl SphericalRect {
    fn new(o: Vec3A, corner: Vec3A, ex: Vec3A, ey: Vec3A) -> Option<Self> {
        let (lx, ly) = (ex.length(), ey.length());
        let (x, y) = (ex / lx, ey / ly);
        let mut z = x.cross(y);
        let d = corner - o;
        let (x0, y0, mut z0) = (d.dot(x), d.dot(y), d.dot(z));
        if z0 > 0.0 {
            z = -z;
            z0 = -z0;
        }
        let (x1, y1) = (x0 + lx, y0 + ly);
        let v = [
            Vec3A::new(x0, y0, z0),
            Vec3A::new(x1, y0, z0),
            Vec3A::new(x1, y1, z0),
            Vec3A::new(x0, y1, z0),
        ];
        let n = [0, 1, 2, 3].map(|i| v[i].cross(v[(i + 1) % 4]).normalize_or_zero());
        let g = [0, 1, 2, 3].map(|i| (-n[i].dot(n[(i + 1) % 4])).clamp(-1.0, 1.0).acos());
        let k = std::f32::consts::TAU - g[2] - g[3];
        let area = g[0] + g[1] - k;
        (area > MIN_SPHERICAL_AREA && area.is_finite()).then_some(Self {
            o,
            x,
            y,
            z,
            x0,
            x1,
            y0,
            y1,
            z0,
            b0: n[0].z,
            b1: n[2].z,
            k,
            area,
        })
    }

    /// The point of the rectangle in the direction `u` picks uniformly by solid angle.
    fn sample(&self, u: Vec2) -> Vec3A {
        let au = u.x * self.area + self.k;
        let fu = (au.cos() * self.b0 - self.b1) / au.sin();
        let cu = (1.0 / (fu * fu + self.b0 * self.b0).sqrt())
            .copysign(fu)
            .clamp(-1.0, 1.0);
        let xu = (-(cu * self.z0) / (1.0 - cu * cu).max(0.0).sqrt()).clamp(self.x0, self.x1);
        let xu = if xu.is_finite() { xu } else { self.x1 };
        let d = (xu * xu + self.z0 * self.z0).sqrt();
        let h0 = self.y0 / (d * d + self.y0 * self.y0).sqrt();
        let h1 = self.y1 / (d * d + self.y1 * self.y1).sqrt();
        let hv = h0 + u.y * (h1 - h0);
        let hv2 = hv * hv;
        let yv = if hv2 < 1.0 - 1e-6 {
            hv * d / (1.0 - hv2).sqrt()
        } else {
            self.y1
        };
        self.o + self.x * xu + self.y * yv.clamp(self.y0, self.y1) + self.z * self.z0
    }
}

impl PatchSampler {
    fn spherical(&self, p: Vec3A) -> Option<SphericalRect> {
        if !self.rectangle {
            return None;
        }
        let [p00, p10, p01, _] = self.p;
        SphericalRect::new(p, p00, p10 - p00, p01 - p00)
    }

    /// pbrt-v4's sampling from `p`: uniform in solid angle over a rectangle that
    /// subtends more than 10⁻⁴ sr, else [`PatchSampler::sample_area`]. Returns (point,
    /// oriented unit normal, error bound, pdf) with the pdf per steradian for the first
    /// and per unit area for the second, and which it is (`true`: solid angle).
    pub fn sample_from(&self, p: Vec3A, u: Vec2) -> Option<(Vec3A, Vec3A, Vec3A, f32, bool)> {
        let Some(rect) = self.spherical(p) else {
            let (q, n, err, pdf) = self.sample_area(u)?;
            return Some((q, n, err, pdf, false));
        };
        let q = rect.sample(u);
        let [p00, p10, p01, _] = self.p;
        let (e1, e2) = (p10 - p00, p01 - p00);
        let uv = Vec2::new(
            ((q - p00).dot(e1) / e1.length_squared()).clamp(0.0, 1.0),
            ((q - p00).dot(e2) / e2.length_squared()).clamp(0.0, 1.0),
        );
        let n = self.oriented_normal(uv.x, uv.y, e1, e2);
        let err =
            gamma(6) * (self.p[0].abs() + self.p[1].abs() + self.p[2].abs() + self.p[3].abs());
        Some((q, n, err, 1.0 / rect.area, true))
    }

    /// The pdf of [`PatchSampler::sample_from`] from `p` for the point `q` of the patch:
    /// per steradian (`true`) or per unit area (`false`).
    pub fn pdf_from(&self, p: Vec3A, q: Vec3A) -> (f32, bool) {
        match self.spherical(p) {
            Some(rect) => (1.0 / rect.area, true),
            None => (self.pdf_area(q), false),
        }
    }
}

/// pbrt-v4's test: no repeated corners, coplanar, corners equidistant from the centre.
fn is_rectangle(p: &[Vec3A; 4]) -> bool {
    let [p00, p10, p01, p11] = *p;
    if p00 == p01 || p01 == p11 || p11 == p10 || p10 == p00 {
        return false;
    }
    let n = (p10 - p00).cross(p01 - p00).normalize_or_zero();
    if (p11 - p00).normalize_or_zero().dot(n).abs() > 1e-5 {
        return false;
    }
    let c = (p00 + p01 + p10 + p11) * 0.25;
    let d = [p00, p01, p10, p11].map(|q| q.distance_squared(c));
    d[1..].iter().all(|&x| (x - d[0]).abs() / d[0] <= 1e-4)
}

/// A sample of the density a + (b − a)x on [0, 1] (pbrt-v4's `SampleLinear`).
fn sample_linear(u: f32, a: f32, b: f32) -> f32 {
    if u == 0.0 && a == 0.0 {
        return 0.0;
    }
    let x = u * (a + b) / (a + lerp32(u, a * a, b * b).sqrt());
    x.min(1.0 - f32::EPSILON / 2.0)
}

/// A sample of the bilinear density with corner weights `w` (00, 10, 01, 11).
fn sample_bilinear(u: Vec2, w: [f32; 4]) -> Vec2 {
    let y = sample_linear(u.y, w[0] + w[1], w[2] + w[3]);
    let x = sample_linear(u.x, lerp32(y, w[0], w[2]), lerp32(y, w[1], w[3]));
    Vec2::new(x, y)
}

/// The density of [`sample_bilinear`] at `p`.
fn bilinear_pdf(p: Vec2, w: [f32; 4]) -> f32 {
    let sum = w[0] + w[1] + w[2] + w[3];
    if sum == 0.0 {
        return 1.0;
    }
    4.0 * ((1.0 - p.x) * (1.0 - p.y) * w[0]
        + p.x * (1.0 - p.y) * w[1]
        + (1.0 - p.x) * p.y * w[2]
        + p.x * p.y * w[3])
        / sum
}

#[cfg(test)]
#[path = "bilinear_tests.rs"]
mod tests;
