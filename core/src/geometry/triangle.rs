//! Watertight ray–triangle intersection (Woop, Benthin, Wald 2013) and triangle hits.
//!
//! Owns the per-ray shear constants ([`WatertightRay`]), the test itself (one triangle,
//! or four at once from a [`TriangleBlock`] in SoA layout), and turning a hit into a
//! [`SurfaceHit`] per pbrt-v4's `Triangle::InteractionFromIntersection`. It must not
//! know about the BVH. Edge functions are computed as plain `a·b − c·d` (never fused) so
//! that a shared edge seen from its two triangles gives exactly opposite values; when
//! one is exactly zero it is recomputed in f64 (exact for products of f32s), as pbrt-v4
//! does. The four-lane test does per lane exactly the arithmetic of the one-triangle
//! test, so both give bit-identical hits.

use glam::{Vec2, Vec3A, Vec3Swizzles, Vec4};

use super::transform::coordinate_system;
use super::{Ray, SurfaceHit, TriangleMesh, gamma};

/// A ray prepared for the watertight test: its axes permuted so that z is the
/// dominant direction, and the shear that maps the direction to +z.
#[derive(Clone, Copy, Debug)]
pub struct WatertightRay {
    /// Ray origin (world).
    pub o: Vec3A,
    /// Index of the dominant axis of `d`, which becomes z.
    kz: u8,
    /// The world axes that become x, y and z, in that order (cyclic, ending in `kz`).
    axes: [usize; 3],
    /// `o` permuted by `axes`.
    o_perm: [f32; 3],
    /// (Sx, Sy, 0): `x += Sx·z`, `y += Sy·z` after permutation.
    shear_xy: Vec3A,
    /// Sz = 1 / d_z (permuted).
    sz: f32,
}

/// Where a ray crosses a triangle: parameter and barycentrics (of p0, p1, p2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    /// Ray parameter, in (0, t_max).
    pub t: f32,
    /// Barycentric weights of the three corners; non-negative, summing to 1.
    pub b: [f32; 3],
}

impl WatertightRay {
    /// Per-ray constants. A zero direction makes every test miss (Sz is infinite).
    #[inline]
    pub fn new(ray: &Ray) -> Self {
        let ad = ray.d.abs();
        let kz: u8 = if ad.x > ad.y {
            if ad.x > ad.z { 0 } else { 2 }
        } else if ad.y > ad.z {
            1
        } else {
            2
        };
        let d = permute(ray.d, kz);
        let sz = 1.0 / d.z;
        let axes = match kz {
            0 => [1, 2, 0],
            1 => [2, 0, 1],
            _ => [0, 1, 2],
        };
        Self {
            o: ray.o,
            kz,
            axes,
            o_perm: axes.map(|k| ray.o[k]),
            shear_xy: Vec3A::new(-d.x * sz, -d.y * sz, 0.0),
            sz,
        }
    }

    /// Vertex relative to the origin, permuted and sheared in x, y (z unsheared).
    #[inline(always)]
    fn transform(&self, p: Vec3A) -> Vec3A {
        let q = permute(p - self.o, self.kz);
        q + self.shear_xy * Vec3A::splat(q.z)
    }

    /// Watertight test against the triangle (p0, p1, p2); a hit has t in (0, t_max).
    #[inline(always)]
    pub fn intersect(&self, p0: Vec3A, p1: Vec3A, p2: Vec3A, t_max: f32) -> Option<TriangleHit> {
        let a = self.transform(p0);
        let b = self.transform(p1);
        let c = self.transform(p2);
        let mut e0 = b.x * c.y - b.y * c.x;
        let mut e1 = c.x * a.y - c.y * a.x;
        let mut e2 = a.x * b.y - a.y * b.x;
        if e0 == 0.0 || e1 == 0.0 || e2 == 0.0 {
            let dp =
                |p: Vec3A, q: Vec3A| (p.x as f64 * q.y as f64 - p.y as f64 * q.x as f64) as f32;
            e0 = dp(b, c);
            e1 = dp(c, a);
            e2 = dp(a, b);
        }
        if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
            return None;
        }
        let det = e0 + e1 + e2;
        if det == 0.0 {
            return None;
        }
        let (az, bz, cz) = (a.z * self.sz, b.z * self.sz, c.z * self.sz);
        let t_scaled = e0 * az + e1 * bz + e2 * cz;
        if det < 0.0 && (t_scaled >= 0.0 || t_scaled < t_max * det) {
            return None;
        }
        if det > 0.0 && (t_scaled <= 0.0 || t_scaled > t_max * det) {
            return None;
        }
        finish(
            [a.x, b.x, c.x],
            [a.y, b.y, c.y],
            [az, bz, cz],
            [e0, e1, e2],
            t_scaled,
            det,
            t_max,
        )
    }

    /// Watertight test against the triangles of `block` in the lanes of `mask`
    /// (bits 0..4): the nearest hit with t in (0, t_max) and its lane; on equal t the
    /// lowest lane.
    #[inline(always)]
    pub fn intersect_block(
        &self,
        block: &TriangleBlock,
        mask: u32,
        t_max: f32,
    ) -> Option<(u32, TriangleHit)> {
        let [kx, ky, kz] = self.axes;
        let [ox, oy, oz] = self.o_perm.map(Vec4::splat);
        let (sx, sy) = (Vec4::splat(self.shear_xy.x), Vec4::splat(self.shear_xy.y));
        // Corner c relative to the origin, permuted (free in SoA: pick the arrays) and
        // sheared, as `transform` does.
        let corner = |c: usize| {
            let v = &block.v[c];
            let (x, y, z) = (v[kx] - ox, v[ky] - oy, v[kz] - oz);
            (x + sx * z, y + sy * z, z)
        };
        let (a, b, c) = (corner(0), corner(1), corner(2));
        let mut e0 = b.0 * c.1 - b.1 * c.0;
        let mut e1 = c.0 * a.1 - c.1 * a.0;
        let mut e2 = a.0 * b.1 - a.1 * b.0;
        let zero = Vec4::ZERO;
        let on_edge = (e0.cmpeq(zero) | e1.cmpeq(zero) | e2.cmpeq(zero)).bitmask() & mask;
        if on_edge != 0 {
            let (ax, ay, bx, by, cx, cy) = (
                a.0.to_array(),
                a.1.to_array(),
                b.0.to_array(),
                b.1.to_array(),
                c.0.to_array(),
                c.1.to_array(),
            );
            let (mut f0, mut f1, mut f2) = (e0.to_array(), e1.to_array(), e2.to_array());
            let dp = |px: f32, py: f32, qx: f32, qy: f32| {
                (px as f64 * qy as f64 - py as f64 * qx as f64) as f32
            };
            let mut m = on_edge;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                f0[l] = dp(bx[l], by[l], cx[l], cy[l]);
                f1[l] = dp(cx[l], cy[l], ax[l], ay[l]);
                f2[l] = dp(ax[l], ay[l], bx[l], by[l]);
            }
            (e0, e1, e2) = (
                Vec4::from_array(f0),
                Vec4::from_array(f1),
                Vec4::from_array(f2),
            );
        }
        let neg = e0.cmplt(zero) | e1.cmplt(zero) | e2.cmplt(zero);
        let pos = e0.cmpgt(zero) | e1.cmpgt(zero) | e2.cmpgt(zero);
        let det = e0 + e1 + e2;
        let sz = Vec4::splat(self.sz);
        let (az, bz, cz) = (a.2 * sz, b.2 * sz, c.2 * sz);
        let t_scaled = e0 * az + e1 * bz + e2 * cz;
        let t_det = Vec4::splat(t_max) * det;
        let in_range = (det.cmplt(zero) & t_scaled.cmplt(zero) & t_scaled.cmpge(t_det))
            | (det.cmpgt(zero) & t_scaled.cmpgt(zero) & t_scaled.cmple(t_det));
        let mut m = (in_range & !(neg & pos)).bitmask() & mask;
        if m == 0 {
            return None;
        }
        let arr = |v: Vec4| v.to_array();
        let (ax, bx, cx, ay, by, cy) = (arr(a.0), arr(b.0), arr(c.0), arr(a.1), arr(b.1), arr(c.1));
        let (az, bz, cz, e0, e1, e2) = (arr(az), arr(bz), arr(cz), arr(e0), arr(e1), arr(e2));
        let (t_scaled, det) = (arr(t_scaled), arr(det));
        let mut t_max = t_max;
        let mut best = None;
        while m != 0 {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            if let Some(h) = finish(
                [ax[l], bx[l], cx[l]],
                [ay[l], by[l], cy[l]],
                [az[l], bz[l], cz[l]],
                [e0[l], e1[l], e2[l]],
                t_scaled[l],
                det[l],
                t_max,
            ) {
                t_max = h.t;
                best = Some((l as u32, h));
            }
        }
        best
    }
}

/// The end of the watertight test, once the ray is known to cross the triangle's
/// plane inside its edges with scaled t of the right sign and below t_max·det: divides
/// out det, and rejects t ≥ t_max and t that could be ≤ 0 given rounding (pbrt-v4
/// §6.8.7). `x`, `y` are the transformed corners' coordinates, `z` their z·Sz.
#[inline(always)]
fn finish(
    x: [f32; 3],
    y: [f32; 3],
    z: [f32; 3],
    e: [f32; 3],
    t_scaled: f32,
    det: f32,
    t_max: f32,
) -> Option<TriangleHit> {
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
    if t >= t_max {
        return None;
    }
    let max_zt = z[0].abs().max(z[1].abs()).max(z[2].abs());
    let max_xt = x[0].abs().max(x[1].abs()).max(x[2].abs());
    let max_yt = y[0].abs().max(y[1].abs()).max(y[2].abs());
    let delta_z = gamma(3) * max_zt;
    let delta_x = gamma(5) * (max_xt + max_zt);
    let delta_y = gamma(5) * (max_yt + max_zt);
    let delta_e = 2.0 * (gamma(2) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
    let max_e = e[0].abs().max(e[1].abs()).max(e[2].abs());
    let delta_t =
        3.0 * (gamma(3) * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * inv_det.abs();
    if t <= delta_t {
        return None;
    }
    Some(TriangleHit {
        t,
        b: [e[0] * inv_det, e[1] * inv_det, e[2] * inv_det],
    })
}

/// Four triangles in SoA layout, for [`WatertightRay::intersect_block`]: 144 bytes.
#[derive(Clone, Copy, Debug)]
pub struct TriangleBlock {
    /// `v[c][k]`: corner c's coordinate on world axis k, one lane per triangle. Lanes
    /// without a triangle hold NaN (callers mask them anyway).
    v: [[Vec4; 3]; 3],
}

impl Default for TriangleBlock {
    fn default() -> Self {
        Self {
            v: [[Vec4::NAN; 3]; 3],
        }
    }
}

impl TriangleBlock {
    /// Puts triangle `p` in lane `lane` (< 4).
    pub fn set(&mut self, lane: usize, p: [Vec3A; 3]) {
        for (c, corner) in p.iter().enumerate() {
            for k in 0..3 {
                self.v[c][k][lane] = corner[k];
            }
        }
    }

    /// Bit l set when lane l holds no triangle (its corners are NaN).
    #[inline(always)]
    pub fn empty_lanes(&self) -> u32 {
        self.v[0][0].is_nan_mask().bitmask()
    }

    /// The triangle in lane `lane` (< 4); NaN corners where there is none.
    pub fn get(&self, lane: usize) -> [Vec3A; 3] {
        self.v
            .map(|c| Vec3A::new(c[0][lane], c[1][lane], c[2][lane]))
    }
}

/// Axis permutation that moves axis `kz` to z, keeping the cyclic order.
#[inline(always)]
fn permute(v: Vec3A, kz: u8) -> Vec3A {
    match kz {
        0 => v.yzx(),
        1 => v.zxy(),
        _ => v,
    }
}

/// The [`SurfaceHit`] for a hit on triangle `prim` of `mesh` (pbrt-v4's rules for
/// partial derivatives, error bounds and normal orientation).
pub fn surface_hit(mesh: &TriangleMesh, shape: u32, prim: u32, hit: &TriangleHit) -> SurfaceHit {
    let k = 3 * prim as usize;
    let vi = [
        mesh.indices[k] as usize,
        mesh.indices[k + 1] as usize,
        mesh.indices[k + 2] as usize,
    ];
    let p = vi.map(|i| mesh.positions[i]);
    let has_uv = mesh.uvs.len() == mesh.positions.len() && !mesh.uvs.is_empty();
    let uv = if has_uv {
        vi.map(|i| mesh.uvs[i])
    } else {
        [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
        ]
    };
    let [b0, b1, b2] = hit.b;

    let duv02 = uv[0] - uv[2];
    let duv12 = uv[1] - uv[2];
    let dp02 = p[0] - p[2];
    let dp12 = p[1] - p[2];
    let det = duv02.x * duv12.y - duv02.y * duv12.x;
    let mut dpdu = Vec3A::ZERO;
    let mut dpdv = Vec3A::ZERO;
    if det.abs() >= 1e-9 {
        let inv = 1.0 / det;
        dpdu = (duv12.y * dp02 - duv02.y * dp12) * inv;
        dpdv = (duv02.x * dp12 - duv12.x * dp02) * inv;
    }
    let mut n = dp02.cross(dp12).normalize_or_zero();
    if n == Vec3A::ZERO {
        // Degenerate in f32 (a hit is still possible on a sliver): f64 cross product.
        let n64 = dp02.as_dvec3().cross(dp12.as_dvec3()).normalize_or_zero();
        n = if n64 == glam::DVec3::ZERO {
            Vec3A::Z
        } else {
            n64.as_vec3a()
        };
    }
    if !dpdu.is_finite() || !dpdv.is_finite() || dpdu.cross(dpdv).length_squared() == 0.0 {
        (dpdu, _) = coordinate_system(n);
    }
    if mesh.flip_normals {
        n = -n;
    }

    let p_hit = b0 * p[0] + b1 * p[1] + b2 * p[2];
    let p_abs = (b0 * p[0]).abs() + (b1 * p[1]).abs() + (b2 * p[2]).abs();
    let uv_hit = b0 * uv[0] + b1 * uv[1] + b2 * uv[2];

    let mut ns = n;
    if mesh.normals.len() == mesh.positions.len() && !mesh.normals.is_empty() {
        let interp = b0 * mesh.normals[vi[0]] + b1 * mesh.normals[vi[1]] + b2 * mesh.normals[vi[2]];
        let interp = interp.normalize_or_zero();
        if interp != Vec3A::ZERO && interp.is_finite() {
            ns = interp;
            if n.dot(ns) < 0.0 {
                n = -n;
            }
            // Shading dpdu orthogonal to ns (pbrt-v4's Gram–Schmidt step).
            let ts = ns.cross(dpdu);
            dpdu = if ts.length_squared() > 0.0 {
                ts.cross(ns).normalize()
            } else {
                coordinate_system(ns).0
            };
        }
    }

    SurfaceHit {
        t: hit.t,
        p: p_hit,
        p_error: gamma(7) * p_abs,
        n,
        ns,
        uv: uv_hit,
        dpdu,
        shape,
        prim,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Möller–Trumbore, as commonly written (no watertightness): the control.
    fn moller_trumbore(ray: &Ray, p0: Vec3A, p1: Vec3A, p2: Vec3A) -> Option<f32> {
        let e1 = p1 - p0;
        let e2 = p2 - p0;
        let pv = ray.d.cross(e2);
        let det = e1.dot(pv);
        if det == 0.0 {
            return None;
        }
        let inv = 1.0 / det;
        let tv = ray.o - p0;
        let u = tv.dot(pv) * inv;
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let qv = tv.cross(e1);
        let v = ray.d.dot(qv) * inv;
        if v < 0.0 || u + v > 1.0 {
            return None;
        }
        let t = e2.dot(qv) * inv;
        (t > 0.0).then_some(t)
    }

    /// A closed fan of `n` triangles around `centre`, rim on an irregular, non-planar
    /// loop so that edge directions are not round numbers.
    fn fan(centre: Vec3A, n: usize) -> Vec<[Vec3A; 3]> {
        let rim: Vec<Vec3A> = (0..n)
            .map(|i| {
                let a = i as f32 / n as f32 * std::f32::consts::TAU + 0.1 * (i as f32 * 1.7).sin();
                centre + Vec3A::new(a.cos() * 1.3, a.sin() * 0.9, 0.2 * (i as f32 * 2.3).cos())
            })
            .collect();
        (0..n).map(|i| [centre, rim[i], rim[(i + 1) % n]]).collect()
    }

    #[test]
    fn closed_fan_has_no_cracks_at_edges_or_vertex_from_either_side() {
        let centre = Vec3A::new(0.137, -0.291, 0.05);
        let tris = fan(centre, 13);
        let (mut watertight_misses, mut naive_misses, mut total) = (0, 0, 0);
        let mut seed = 0x1234_5678_u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        for side in [1.0f32, -1.0] {
            for k in 0..tris.len() {
                // Targets exactly on a shared edge (centre → rim[k]), and the vertex itself.
                let rim = tris[k][1];
                for j in 0..200 {
                    let s = (j as f32 + 0.5) / 200.0;
                    let target = if j == 0 {
                        centre
                    } else {
                        centre + (rim - centre) * s
                    };
                    let o = Vec3A::new(
                        target.x + (rnd() - 0.5) * 2.0,
                        target.y + (rnd() - 0.5) * 2.0,
                        target.z + side * (1.0 + 3.0 * rnd()),
                    );
                    let ray = Ray { o, d: target - o };
                    let wr = WatertightRay::new(&ray);
                    total += 1;
                    if !tris
                        .iter()
                        .any(|t| wr.intersect(t[0], t[1], t[2], f32::INFINITY).is_some())
                    {
                        watertight_misses += 1;
                    }
                    if !tris
                        .iter()
                        .any(|t| moller_trumbore(&ray, t[0], t[1], t[2]).is_some())
                    {
                        naive_misses += 1;
                    }
                }
            }
        }
        assert_eq!(
            watertight_misses, 0,
            "watertight test missed {watertight_misses} of {total}"
        );
        assert!(
            naive_misses > 0,
            "the naive control should miss some of {total} edge rays"
        );
    }

    /// The nearest of the one-triangle tests over the lanes of `mask`, lowest lane on ties.
    fn nearest_one_by_one(
        wr: &WatertightRay,
        tris: &[[Vec3A; 3]],
        mask: u32,
        t_max: f32,
    ) -> Option<(u32, TriangleHit)> {
        let mut best: Option<(u32, TriangleHit)> = None;
        for (l, t) in tris.iter().enumerate() {
            let limit = best.map_or(t_max, |b| b.1.t);
            if mask >> l & 1 == 1
                && let Some(h) = wr.intersect(t[0], t[1], t[2], limit)
            {
                best = Some((l as u32, h));
            }
        }
        best
    }

    #[test]
    fn four_lane_test_is_bit_identical_to_one_by_one_on_fans_and_random_triangles() {
        let mut rng = crate::geometry::test_rng::Rng(5);
        // Blocks of four fan triangles (rays aimed at shared edges and the centre), and
        // of four random overlapping ones.
        let centre = Vec3A::new(0.137, -0.291, 0.05);
        let fan = fan(centre, 12);
        let (mut hits, mut edge_hits) = (0, 0);
        for round in 0..4000 {
            let tris: Vec<[Vec3A; 3]> = if round % 2 == 0 {
                let k = 4 * (round / 2 % 3);
                fan[k..k + 4].to_vec()
            } else {
                (0..4)
                    .map(|_| {
                        let c = rng.v() - 0.5;
                        [0, 1, 2].map(|_| c + (rng.v() - 0.5) * 0.8)
                    })
                    .collect()
            };
            let mut block = TriangleBlock::default();
            for (l, t) in tris.iter().enumerate() {
                block.set(l, *t);
                assert_eq!(block.get(l), *t);
            }
            let target = if round % 2 == 0 {
                let rim = tris[round % 4][1];
                centre + (rim - centre) * rng.f()
            } else {
                // Inside lane (round % 4)'s triangle, masked out when round % 4 == 3.
                let [p0, p1, p2] = tris[round % 4];
                let (u, v) = (rng.f(), rng.f());
                let (u, v) = if u + v > 1.0 {
                    (1.0 - u, 1.0 - v)
                } else {
                    (u, v)
                };
                p0 + (p1 - p0) * u + (p2 - p0) * v
            };
            let o = target + (rng.v() - 0.5) * 4.0;
            let ray = Ray { o, d: target - o };
            let wr = WatertightRay::new(&ray);
            let mask = [0b1111, 0b0110, 0b1001, 0b0001][round % 4];
            let t_max = if round % 3 == 0 { 0.9 } else { f32::INFINITY };
            let got = wr.intersect_block(&block, mask, t_max);
            let want = nearest_one_by_one(&wr, &tris, mask, t_max);
            assert_eq!(got, want, "round {round}");
            if got.is_some() {
                hits += 1;
                edge_hits += usize::from(round % 2 == 0);
            }
        }
        assert!(
            hits > 1000 && edge_hits > 300,
            "{hits} hits, {edge_hits} on fan edges"
        );
        let empty = TriangleBlock::default();
        assert_eq!(empty.empty_lanes(), 0b1111);
        let ray = Ray {
            o: Vec3A::Z,
            d: -Vec3A::Z,
        };
        assert_eq!(
            WatertightRay::new(&ray).intersect_block(&empty, 0b1111, f32::INFINITY),
            None
        );
    }

    #[test]
    fn hit_parameter_and_barycentrics_match_the_point() {
        let (p0, p1, p2) = (
            Vec3A::new(0.0, 0.0, 0.0),
            Vec3A::new(2.0, 0.0, 0.0),
            Vec3A::new(0.0, 2.0, 0.0),
        );
        let ray = Ray {
            o: Vec3A::new(0.5, 0.25, 4.0),
            d: Vec3A::new(0.0, 0.0, -2.0),
        };
        let h = WatertightRay::new(&ray)
            .intersect(p0, p1, p2, f32::INFINITY)
            .unwrap();
        assert!((h.t - 2.0).abs() < 1e-6);
        let p = h.b[0] * p0 + h.b[1] * p1 + h.b[2] * p2;
        assert!((p - ray.at(h.t)).length() < 1e-6);
        assert!(
            WatertightRay::new(&ray)
                .intersect(p0, p1, p2, 1.999)
                .is_none()
        );
        let away = Ray {
            o: ray.o,
            d: -ray.d,
        };
        assert!(
            WatertightRay::new(&away)
                .intersect(p0, p1, p2, f32::INFINITY)
                .is_none()
        );
    }

    #[test]
    fn surface_hit_orients_normals_by_pbrt_rules() {
        let mut mesh = TriangleMesh {
            positions: vec![Vec3A::ZERO, Vec3A::X, Vec3A::Y],
            indices: vec![0, 1, 2],
            ..Default::default()
        };
        let ray = Ray {
            o: Vec3A::new(0.2, 0.2, 1.0),
            d: -Vec3A::Z,
        };
        let h = WatertightRay::new(&ray)
            .intersect(Vec3A::ZERO, Vec3A::X, Vec3A::Y, 10.0)
            .unwrap();
        // cross(p0 − p2, p1 − p2) for this winding is +z.
        let s = surface_hit(&mesh, 0, 0, &h);
        assert!((s.n - Vec3A::Z).length() < 1e-6 && s.ns == s.n);
        assert!(s.dpdu.length() > 0.0 && s.dpdu.dot(s.n).abs() < 1e-6);
        mesh.flip_normals = true;
        assert!((surface_hit(&mesh, 0, 0, &h).n + Vec3A::Z).length() < 1e-6);
        // With shading normals, n follows ns whatever flip_normals says.
        mesh.normals = vec![-Vec3A::Z; 3];
        mesh.flip_normals = false;
        let s = surface_hit(&mesh, 0, 0, &h);
        assert!((s.n + Vec3A::Z).length() < 1e-6 && (s.ns + Vec3A::Z).length() < 1e-6);
        assert!(s.dpdu.dot(s.ns).abs() < 1e-6);
        // Degenerate uvs still give a usable dpdu.
        mesh.uvs = vec![Vec2::ONE; 3];
        assert!(surface_hit(&mesh, 0, 0, &h).dpdu.length() > 0.5);
    }

    #[test]
    fn p_error_brackets_the_triangle_plane() {
        let p = [
            Vec3A::new(1000.1, -3.7, 52.0),
            Vec3A::new(1001.3, -2.2, 51.0),
            Vec3A::new(999.4, -1.9, 53.3),
        ];
        let mesh = TriangleMesh {
            positions: p.to_vec(),
            indices: vec![0, 1, 2],
            ..Default::default()
        };
        let n64 = (p[0] - p[2])
            .as_dvec3()
            .cross((p[1] - p[2]).as_dvec3())
            .normalize();
        let plane = |x: glam::DVec3| (x - p[2].as_dvec3()).dot(n64);
        for i in 0..2000 {
            let f = i as f32 / 2000.0;
            let target = p[0] * (0.1 + 0.5 * f) + p[1] * (0.6 - 0.4 * f) + p[2] * (0.3 - 0.1 * f);
            let o = target + Vec3A::new(3.0 * f - 1.0, 2.0, 5.0 + f);
            let ray = Ray { o, d: target - o };
            let h = WatertightRay::new(&ray)
                .intersect(p[0], p[1], p[2], f32::INFINITY)
                .unwrap();
            let s = surface_hit(&mesh, 0, 0, &h);
            let c = (s.n.signum() * s.p_error).as_dvec3();
            let (hi, lo) = (plane(s.p.as_dvec3() + c), plane(s.p.as_dvec3() - c));
            assert!(
                hi >= 0.0 && lo <= 0.0,
                "error box misses the plane: {hi} {lo}"
            );
        }
    }
}
