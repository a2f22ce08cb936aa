//! The wide BVH node and the ray–node test of the traversal: one ray against the eight
//! child boxes of a [`WideNode`].
//!
//! Owns the node layout (uncompressed f32 boxes in SoA, so one load fetches a plane of
//! all eight children), the ray's per-query constants ([`NodeRay`]) and three
//! interchangeable child tests (a per-child reference, a portable 2 × 4-lane one, AVX2)
//! behind [`ChildTest`]. It must not walk the tree: [`super::bvh`] does that. Slabs are
//! computed as `(plane − o) · (1/d)` and widened by pbrt's 1 + 2γ(3) on t_far, so that
//! rounding cannot cull a box that the ray grazes.

use glam::{BVec4A, Vec3A, Vec4};

use super::{Ray, gamma};

/// Children per node.
pub(super) const WIDTH: usize = 8;

/// One node of the 8-wide BVH: 256 bytes, the six plane arrays in the first three
/// cache lines and what the children are in the fourth.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug)]
pub(super) struct WideNode {
    /// Child boxes, plane by plane: `planes[2k][i]` is child i's min on axis k and
    /// `planes[2k + 1][i]` its max. Empty slots hold min +∞ and max −∞, which no ray
    /// meets (so the test needs no validity mask).
    pub(super) planes: [[f32; WIDTH]; 6],
    /// Per slot: an inner child's index in the node array, or a [`LeafRef`] code
    /// (bit 31 set); 0 in empty slots.
    pub(super) child: [u32; WIDTH],
}

/// A leaf: `count` (1..=4) consecutive lanes of one block, from lane slot `first`
/// (slot = 4·block + lane), packed into a node's child word as
/// `LEAF | first << 2 | (count − 1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct LeafRef {
    /// The first lane slot.
    pub(super) first: u32,
    /// Lanes, 1..=4, all in the block of `first`.
    pub(super) count: u32,
}

/// Bit 31 of a child word: the slot holds a leaf.
pub(super) const LEAF: u32 = 1 << 31;

impl LeafRef {
    /// The child word. `first` must be below 2²⁹.
    pub(super) fn encode(self) -> u32 {
        debug_assert!(self.first < 1 << 29 && (1..=4).contains(&self.count));
        LEAF | self.first << 2 | (self.count - 1)
    }

    /// The leaf of a child word with bit 31 set.
    #[inline(always)]
    pub(super) fn decode(code: u32) -> Self {
        Self {
            first: (code & !LEAF) >> 2,
            count: (code & 3) + 1,
        }
    }
}

impl WideNode {
    /// A node with every slot empty.
    pub(super) fn empty() -> Self {
        let mut planes = [[f32::INFINITY; WIDTH]; 6];
        for k in 0..3 {
            planes[2 * k + 1] = [f32::NEG_INFINITY; WIDTH];
        }
        Self {
            planes,
            child: [0; WIDTH],
        }
    }

    /// Sets slot `i`'s box.
    pub(super) fn set_box(&mut self, i: usize, lo: Vec3A, hi: Vec3A) {
        for k in 0..3 {
            self.planes[2 * k][i] = lo[k];
            self.planes[2 * k + 1][i] = hi[k];
        }
    }
}

/// The ray as the node test wants it.
#[derive(Clone, Copy, Debug)]
pub(super) struct NodeRay {
    /// Origin.
    o: [f32; 3],
    /// 1 / d, with zero components replaced by ±1e-30 first (no NaN from 0·∞).
    inv_d: [f32; 3],
    /// Per axis, which of the node's six plane arrays holds the near plane: the max one
    /// where d is negative. The far plane is the other one (index ^ 1).
    near: [usize; 3],
}

impl NodeRay {
    /// Per-ray constants.
    #[inline(always)]
    pub(super) fn new(ray: &Ray) -> Self {
        let tiny = |x: f32| {
            if x.abs() < 1e-30 {
                1e-30f32.copysign(x)
            } else {
                x
            }
        };
        let d = Vec3A::new(tiny(ray.d.x), tiny(ray.d.y), tiny(ray.d.z));
        // Signs from the adjusted d, so that −0.0 is consistently negative.
        let inv_d = d.recip().to_array();
        let near = [0, 1, 2].map(|k| 2 * k + usize::from(inv_d[k] < 0.0));
        Self {
            o: ray.o.to_array(),
            inv_d,
            near,
        }
    }
}

/// pbrt's conservative slab factor: a box is hit if t_near ≤ t_far·(1 + 2γ(3)).
#[inline(always)]
pub(super) fn robust() -> f32 {
    1.0 + 2.0 * gamma(3)
}

/// One way of testing a ray against a node's eight child boxes.
pub(super) trait ChildTest {
    /// Bit i set when slot i holds a child whose box meets the ray in
    /// [0, t_max·(1 + 2γ(3))], and each child's entry t (meaningful where the bit is set;
    /// never negative, never NaN there).
    fn child_hits(node: &WideNode, r: &NodeRay, t_max: f32) -> (u32, [f32; WIDTH]);
}

/// The reference: one child at a time (in tests).
#[cfg(test)]
pub(super) struct Scalar;

#[cfg(test)]
impl ChildTest for Scalar {
    fn child_hits(node: &WideNode, r: &NodeRay, t_max: f32) -> (u32, [f32; WIDTH]) {
        let mut mask = 0;
        let mut t_near = [0.0; WIDTH];
        for (i, t) in t_near.iter_mut().enumerate() {
            let mut near = 0.0f32;
            let mut far = t_max;
            for k in 0..3 {
                let n = r.near[k];
                near = near.max((node.planes[n][i] - r.o[k]) * r.inv_d[k]);
                far = far.min((node.planes[n ^ 1][i] - r.o[k]) * r.inv_d[k]);
            }
            if near <= far * robust() {
                mask |= 1 << i;
            }
            *t = near;
        }
        (mask, t_near)
    }
}

/// Portable: two groups of four children with glam's 4-lane vectors (SSE2 on x86_64,
/// NEON on aarch64, scalar elsewhere).
pub(super) struct Lanes4;

impl ChildTest for Lanes4 {
    #[inline(always)]
    fn child_hits(node: &WideNode, r: &NodeRay, t_max: f32) -> (u32, [f32; WIDTH]) {
        let half = |h: usize| -> (BVec4A, Vec4) {
            let plane = |p: usize| Vec4::from_slice(&node.planes[p][4 * h..4 * h + 4]);
            let mut near = Vec4::ZERO;
            let mut far = Vec4::splat(t_max);
            for k in 0..3 {
                let (o, inv) = (Vec4::splat(r.o[k]), Vec4::splat(r.inv_d[k]));
                near = near.max((plane(r.near[k]) - o) * inv);
                far = far.min((plane(r.near[k] ^ 1) - o) * inv);
            }
            (near.cmple(far * robust()), near)
        };
        let (m0, n0) = half(0);
        let (m1, n1) = half(1);
        let mut t_near = [0.0; WIDTH];
        t_near[..4].copy_from_slice(&n0.to_array());
        t_near[4..].copy_from_slice(&n1.to_array());
        (m0.bitmask() | (m1.bitmask() << 4), t_near)
    }
}

/// AVX2: all eight children at once. Only inline this into code compiled with AVX2
/// (see `Accel`'s dispatch), after detecting it at run time.
#[cfg(target_arch = "x86_64")]
pub(super) struct Avx2;

#[cfg(target_arch = "x86_64")]
impl ChildTest for Avx2 {
    #[inline(always)]
    fn child_hits(node: &WideNode, r: &NodeRay, t_max: f32) -> (u32, [f32; WIDTH]) {
        use std::arch::x86_64::*;
        // SAFETY: only reached from a `#[target_feature(enable = "avx2,fma")]` function
        // that runs after run-time detection; each plane array is 32 bytes at a
        // 32-aligned offset of a 64-aligned node (aligned loads), the store writes the
        // 8 floats of `t_near`.
        unsafe {
            let plane = |p: usize| _mm256_load_ps(node.planes[p].as_ptr());
            let mut near = _mm256_setzero_ps();
            let mut far = _mm256_set1_ps(t_max);
            for k in 0..3 {
                let (o, inv) = (_mm256_set1_ps(r.o[k]), _mm256_set1_ps(r.inv_d[k]));
                let n = r.near[k];
                near = _mm256_max_ps(near, _mm256_mul_ps(_mm256_sub_ps(plane(n), o), inv));
                far = _mm256_min_ps(far, _mm256_mul_ps(_mm256_sub_ps(plane(n ^ 1), o), inv));
            }
            let far = _mm256_mul_ps(far, _mm256_set1_ps(robust()));
            let hit = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(near, far));
            let mut t_near = [0.0f32; WIDTH];
            _mm256_storeu_ps(t_near.as_mut_ptr(), near);
            (hit as u32, t_near)
        }
    }
}

/// Whether this CPU can run the [`Avx2`] test.
pub(super) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A node with children at the given boxes.
    fn node(boxes: &[([f32; 3], [f32; 3])]) -> WideNode {
        let mut n = WideNode::empty();
        for (i, (lo, hi)) in boxes.iter().enumerate() {
            n.set_box(i, Vec3A::from(*lo), Vec3A::from(*hi));
        }
        n
    }

    fn masks(n: &WideNode, ray: &Ray, t_max: f32) -> Vec<u32> {
        let r = NodeRay::new(ray);
        let mut out = vec![
            Scalar::child_hits(n, &r, t_max).0,
            Lanes4::child_hits(n, &r, t_max).0,
        ];
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            #[target_feature(enable = "avx2,fma")]
            fn avx(n: &WideNode, r: &NodeRay, t_max: f32) -> u32 {
                Avx2::child_hits(n, r, t_max).0
            }
            // SAFETY: features detected just above.
            out.push(unsafe { avx(n, &r, t_max) });
        }
        out
    }

    #[test]
    fn children_on_the_ray_are_hit_by_every_variant_and_others_are_not() {
        // Eight boxes along x at y, z ∈ [10, 20]; every other one offset in y.
        let boxes: Vec<_> = (0..8)
            .map(|i| {
                let (x, y) = (i as f32 * 30.0, if i % 2 == 0 { 10.0 } else { 100.0 });
                ([x, y, 10.0], [x + 20.0, y + 10.0, 20.0])
            })
            .collect();
        let n = node(&boxes);
        let even = 0b0101_0101u32;
        for (o, d, t_max, want) in [
            (Vec3A::new(-5.0, 15.0, 15.0), Vec3A::X, f32::INFINITY, even),
            (
                Vec3A::new(300.0, 15.0, 15.0),
                -Vec3A::X,
                f32::INFINITY,
                even,
            ),
            // t_max cuts after the second even box (x ≤ 65 reached at t = 70).
            (Vec3A::new(-5.0, 15.0, 15.0), Vec3A::X, 70.0, 0b0101),
            // Starting inside box 2: boxes behind the origin are not hit.
            (
                Vec3A::new(65.0, 15.0, 15.0),
                Vec3A::X,
                f32::INFINITY,
                0b0101_0100,
            ),
            // Axis-aligned with −0.0 components, grazing the face y = 20.
            (
                Vec3A::new(-5.0, 20.0, 15.0),
                Vec3A::new(1.0, -0.0, -0.0),
                f32::INFINITY,
                even,
            ),
        ] {
            for m in masks(&n, &Ray { o, d }, t_max) {
                assert_eq!(m, want, "ray {o} {d} t_max {t_max}: {m:#b}");
            }
        }
    }

    #[test]
    fn empty_slots_are_never_reported() {
        let n = node(&[([0.0; 3], [255.0; 3])]);
        for d in [
            Vec3A::ONE,
            -Vec3A::ONE,
            Vec3A::X,
            Vec3A::new(-0.0, 1.0, -0.0),
        ] {
            let ray = Ray {
                o: Vec3A::splat(1.0),
                d,
            };
            for m in masks(&n, &ray, f32::INFINITY) {
                assert_eq!(m, 1, "d {d}");
            }
        }
    }

    #[test]
    fn a_flat_box_is_hit_by_rays_through_it_and_not_before_them() {
        // Zero thickness in z (one flat triangle's box), crossed at t = 0.7 / |d.z|.
        let n = node(&[([0.1, 0.2, 0.3], [0.4, 0.5, 0.3])]);
        for (o, d) in [
            (Vec3A::new(0.25, 0.35, 1.0), -Vec3A::Z),
            (Vec3A::new(0.0, 0.0, 1.0), Vec3A::new(0.3, 0.4, -0.7)),
            (Vec3A::new(0.25, 0.35, -0.3), Vec3A::new(0.01, 0.0, 0.3)),
        ] {
            let ray = Ray { o, d };
            let t = (0.3 - o.z) / d.z;
            for m in masks(&n, &ray, f32::INFINITY) {
                assert_eq!(m, 1, "{o} {d}");
            }
            for m in masks(&n, &ray, t * 0.99) {
                assert_eq!(m, 0, "{o} {d} stopped short");
            }
        }
    }
}
