//! [`Accel`]: one 8-wide BVH over every triangle and analytic shape.
//!
//! obvhs builds the binary tree (PLOC, reinsertion) and decides the SAH-optimal collapse
//! to eight children; everything after is ours: uncompressed wide nodes ([`super::wide`]),
//! the leaf triangles in four-lane SoA blocks, the node test, and a traversal whose stack
//! cannot overflow (a fixed inline part that spills to the heap), so no hit is ever
//! dropped. The traversal is nearest-child-first with entry distances on the stack
//! (Embree's order): popped nodes beyond the closest hit so far are dropped unread. It
//! must not know about materials or lights: a hit names its shape by index.

use glam::{DVec3, Vec3A, uvec2};
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::reinsertion::ReinsertionOptimizer;
use obvhs::ploc::{PlocBuilder, PlocSearchDistance, SortPrecision};

use super::disk::DiskAccel;
use super::huge::HugeArray;
use super::node::{ChildTest, LEAF, LeafRef, NodeRay, WideNode, robust};
use super::quadric::QuadricAccel;
use super::sphere::SphereAccel;
use super::stack::{INLINE_STACK, SpillStack, TraversalStack};
use super::triangle::{TriangleBlock, TriangleHit, WatertightRay, surface_hit};
use super::wide::{LANES, collapse};
use super::{Ray, Shape, SurfaceHit};

/// Marks a [`PrimRef::prim`] that indexes [`Accel::analytic`] rather than a triangle.
pub(super) const ANALYTIC: u32 = 1 << 31;
/// With [`ANALYTIC`]: the rest indexes [`Accel::patches`] instead.
pub(super) const PATCH: u32 = 1 << 30;

/// What a leaf lane refers to.
#[derive(Clone, Copy, Debug)]
pub(super) struct PrimRef {
    /// Index into [`Accel::shapes`].
    pub(super) shape: u32,
    /// Triangle index in the mesh, `ANALYTIC | index into Accel::analytic`, or
    /// `ANALYTIC | PATCH | index into Accel::patches`.
    pub(super) prim: u32,
}

/// An analytic shape prepared for ray queries.
#[derive(Clone, Debug)]
pub(super) enum Analytic {
    Sphere(SphereAccel),
    Disk(DiskAccel),
    Quadric(QuadricAccel),
}

impl Analytic {
    pub(super) fn intersect_t(&self, ray: &Ray, t_max: f32) -> Option<(f32, DVec3)> {
        match self {
            Analytic::Sphere(s) => s.intersect_t(ray, t_max),
            Analytic::Disk(d) => d.intersect_t(ray, t_max),
            Analytic::Quadric(q) => q.intersect_t(ray, t_max),
        }
    }
}

/// One bilinear patch in a leaf: its corners and its index in its mesh.
#[derive(Clone, Debug)]
pub(super) struct PatchRef {
    corners: [Vec3A; 4],
    prim: u32,
}

/// The scene's acceleration structure: answers closest-hit and any-hit queries.
#[derive(Clone, Debug)]
pub struct Accel {
    /// The shapes, as given to [`Accel::build`].
    shapes: Vec<Shape>,
    /// Wide nodes; node 0 is the root. Empty when there is nothing to hit.
    nodes: HugeArray<WideNode>,
    /// Leaf blocks: the triangles of block b's lanes (NaN in lanes that hold an
    /// analytic shape or nothing; the nodes' lane masks say which).
    pub(super) blocks: HugeArray<TriangleBlock>,
    /// Per block lane ("slot" 4·b + lane): what it refers to (`refs[0]`'s value in
    /// lanes that hold nothing, never read).
    pub(super) refs: HugeArray<PrimRef>,
    /// Spheres, disks and partial quadrics, referenced from `refs`.
    pub(super) analytic: Vec<Analytic>,
    /// Bilinear patches, referenced from `refs` (kept apart: they are many and small).
    pub(super) patches: Vec<PatchRef>,
    /// Alpha cutouts, `None` when no shape has one: queries then take the path they
    /// always took ([`super::cutout`]).
    pub(super) cutouts: Option<super::cutout::Cutouts>,
    /// World bounds of everything (min > max when empty).
    bounds: (Vec3A, Vec3A),
    /// The CPU has AVX2 and FMA (detected at build): use the 8-lane node test.
    avx2: bool,
}

/// A candidate hit found during traversal.
#[derive(Clone, Copy, Debug)]
pub(super) enum Candidate {
    Triangle(TriangleHit),
    /// An analytic shape's t and object-space point, or a patch's t and (u, v, 0).
    Analytic(f32, DVec3),
}

impl Candidate {
    pub(super) fn t(&self) -> f32 {
        match self {
            Candidate::Triangle(h) => h.t,
            Candidate::Analytic(t, _) => *t,
        }
    }
}

impl Accel {
    /// Builds one BVH over every triangle and analytic shape. Triangles and shapes with
    /// non-finite bounds are left out (they could never be hit sensibly).
    pub fn build(shapes: Vec<Shape>) -> Accel {
        let mut aabbs = Vec::new();
        let mut refs = Vec::new();
        let mut tris = Vec::new();
        let mut analytic = Vec::new();
        let mut patches = Vec::new();
        for (si, shape) in shapes.iter().enumerate() {
            let si = si as u32;
            match shape {
                Shape::Mesh(mesh) => {
                    for i in 0..mesh.triangle_count() {
                        let k = 3 * i as usize;
                        if mesh.indices[k..k + 3]
                            .iter()
                            .any(|&v| v as usize >= mesh.positions.len())
                        {
                            continue;
                        }
                        let t = mesh.triangle(i);
                        if !t.iter().all(|p| p.is_finite()) {
                            continue;
                        }
                        aabbs.push(Aabb::new(
                            t[0].min(t[1]).min(t[2]),
                            t[0].max(t[1]).max(t[2]),
                        ));
                        refs.push(PrimRef { shape: si, prim: i });
                        tris.push(t);
                    }
                }
                Shape::Sphere(s) => {
                    let a = SphereAccel::new(s);
                    push_analytic(
                        &mut aabbs,
                        &mut refs,
                        &mut tris,
                        &mut analytic,
                        si,
                        a.bounds(),
                        Analytic::Sphere(a),
                    );
                }
                Shape::Disk(d) => {
                    let a = DiskAccel::new(d);
                    push_analytic(
                        &mut aabbs,
                        &mut refs,
                        &mut tris,
                        &mut analytic,
                        si,
                        a.bounds(),
                        Analytic::Disk(a),
                    );
                }
                Shape::Quadric(q) => {
                    let a = QuadricAccel::new(q);
                    push_analytic(
                        &mut aabbs,
                        &mut refs,
                        &mut tris,
                        &mut analytic,
                        si,
                        a.bounds(),
                        Analytic::Quadric(a),
                    );
                }
                Shape::Bilinear(m) => {
                    for i in 0..m.patch_count() {
                        if m.indices[4 * i as usize..4 * i as usize + 4]
                            .iter()
                            .any(|&v| v as usize >= m.positions.len())
                        {
                            continue;
                        }
                        let c = m.patch(i);
                        if !c.iter().all(|p| p.is_finite()) {
                            continue;
                        }
                        let lo = c[0].min(c[1]).min(c[2].min(c[3]));
                        let hi = c[0].max(c[1]).max(c[2].max(c[3]));
                        let pad = (hi - lo).max_element() * 1e-6;
                        aabbs.push(Aabb::new(lo - pad, hi + pad));
                        refs.push(PrimRef {
                            shape: si,
                            prim: ANALYTIC | PATCH | patches.len() as u32,
                        });
                        tris.push([Vec3A::splat(f32::NAN); 3]);
                        patches.push(PatchRef {
                            corners: c,
                            prim: i,
                        });
                    }
                }
            }
        }
        let mut bounds = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
        for b in &aabbs {
            bounds = (bounds.0.min(b.min), bounds.1.max(b.max));
        }
        let bvh2 = build_bvh2(&aabbs);
        let mut accel = Self::assemble(shapes, &bvh2, &tris, &refs, analytic, bounds);
        accel.patches = patches;
        accel
    }

    /// Collapses `bvh2` (over the primitives described by `tris` and `refs`) to the
    /// wide tree and lays the primitive data out in its leaf blocks.
    fn assemble(
        shapes: Vec<Shape>,
        bvh2: &Bvh2,
        tris: &[[Vec3A; 3]],
        refs: &[PrimRef],
        analytic: Vec<Analytic>,
        bounds: (Vec3A, Vec3A),
    ) -> Accel {
        let wide = collapse(bvh2);
        let mut blocks = vec![TriangleBlock::default(); wide.lanes.len() / LANES];
        let filler = refs
            .first()
            .copied()
            .unwrap_or(PrimRef { shape: 0, prim: 0 });
        let mut lane_refs = Vec::with_capacity(wide.lanes.len());
        for (slot, p) in wide.lanes.iter().enumerate() {
            let Some(p) = p.map(|p| p as usize) else {
                lane_refs.push(filler);
                continue;
            };
            if refs[p].prim & ANALYTIC == 0 {
                blocks[slot / LANES].set(slot % LANES, tris[p]);
            }
            lane_refs.push(refs[p]);
        }
        Accel {
            shapes,
            nodes: HugeArray::new(&wide.nodes),
            blocks: HugeArray::new(&blocks),
            refs: HugeArray::new(&lane_refs),
            analytic,
            patches: Vec::new(),
            cutouts: None,
            bounds,
            avx2: super::node::has_avx2(),
        }
    }

    /// The shapes, as given to [`Accel::build`].
    pub fn shapes(&self) -> &[Shape] {
        &self.shapes
    }

    /// World AABB (min, max) of everything; min > max when there is nothing.
    pub fn bounds(&self) -> (Vec3A, Vec3A) {
        self.bounds
    }

    /// Closest hit with t in (0, t_max) (that an alpha cutout keeps).
    pub fn intersect(&self, ray: &Ray, t_max: f32) -> Option<SurfaceHit> {
        let (slot, c) = if self.cutouts.is_some() {
            self.query::<false, true>(ray, t_max)?
        } else {
            self.query::<false, false>(ray, t_max)?
        };
        Some(self.surface_hit(slot, &c))
    }

    /// Whether anything is hit with t in (0, t_max) (that an alpha cutout keeps); stops
    /// at the first hit found.
    pub fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        if self.cutouts.is_some() {
            return self.query::<true, true>(ray, t_max).is_some();
        }
        self.query::<true, false>(ray, t_max).is_some()
    }

    /// Closest hit t and triangle-or-shape identity only, for the benchmark: returns
    /// (t, shape, prim).
    pub fn intersect_t(&self, ray: &Ray, t_max: f32) -> Option<(f32, u32, u32)> {
        let (slot, c) = self.query::<false, false>(ray, t_max)?;
        let r = self.refs[slot as usize];
        Some((
            c.t(),
            r.shape,
            if r.prim & ANALYTIC != 0 { 0 } else { r.prim },
        ))
    }

    pub(super) fn surface_hit(&self, slot: u32, c: &Candidate) -> SurfaceHit {
        let r = self.refs[slot as usize];
        match (c, &self.shapes[r.shape as usize]) {
            (Candidate::Triangle(h), Shape::Mesh(mesh)) => surface_hit(mesh, r.shape, r.prim, h),
            (Candidate::Analytic(t, p), Shape::Bilinear(mesh)) if r.prim & PATCH != 0 => {
                let prim = self.patches[(r.prim & !(ANALYTIC | PATCH)) as usize].prim;
                super::bilinear::surface_hit(mesh, r.shape, prim, *t, p.x as f32, p.y as f32)
            }
            (Candidate::Analytic(t, p), _) => match &self.analytic[(r.prim & !ANALYTIC) as usize] {
                Analytic::Sphere(s) => s.surface_hit(*t, *p, r.shape),
                Analytic::Disk(d) => d.surface_hit(*t, *p, r.shape),
                Analytic::Quadric(q) => q.surface_hit(*t, *p, r.shape),
            },
            _ => unreachable!("leaf slot kind matches its shape"),
        }
    }

    /// Tests a leaf's lanes: the nearest hit below t_max, as (slot, hit). With `CUT`,
    /// lanes of shapes with an alpha cutout are tested one by one and a hit counts
    /// only where the cutout keeps it ([`super::cutout`]).
    #[inline(always)]
    fn test_leaf<const CUT: bool>(
        &self,
        leaf: LeafRef,
        ray: &Ray,
        wr: &WatertightRay,
        t_max: f32,
    ) -> Option<(u32, Candidate)> {
        let block_index = leaf.first / LANES as u32;
        let base = block_index * LANES as u32;
        let block = &self.blocks[block_index as usize];
        let mut lanes = ((1 << leaf.count) - 1) << (leaf.first - base);
        let mut best = None;
        let mut t_max = t_max;
        if CUT && let Some(cut) = &self.cutouts {
            let cut_lanes = cut.lanes(block_index) & lanes;
            if cut_lanes != 0 {
                lanes &= !cut_lanes;
                best = self.test_cut_lanes(cut, base, cut_lanes, ray, wr, &mut t_max);
            }
        }
        // Lanes without a triangle in a leaf hold analytic shapes.
        let analytic = block.empty_lanes() & lanes;
        if lanes & !analytic != 0
            && let Some((l, h)) = wr.intersect_block(block, lanes & !analytic, t_max)
        {
            t_max = h.t;
            best = Some((base + l, Candidate::Triangle(h)));
        }
        let mut m = analytic;
        while m != 0 {
            let slot = base + m.trailing_zeros();
            m &= m - 1;
            if let Some((t, p)) = self.analytic_t(self.refs[slot as usize].prim, ray, t_max) {
                t_max = t;
                best = Some((slot, Candidate::Analytic(t, p)));
            }
        }
        best
    }

    /// The nearest hit below `t_max` of the analytic shape or patch that `prim` (a
    /// [`PrimRef::prim`] with [`ANALYTIC`]) names.
    #[inline(always)]
    pub(super) fn analytic_t(&self, prim: u32, ray: &Ray, t_max: f32) -> Option<(f32, DVec3)> {
        if prim & PATCH != 0 {
            let p = &self.patches[(prim & !(ANALYTIC | PATCH)) as usize];
            let (t, u, v) = super::bilinear::intersect_patch(ray, t_max, &p.corners)?;
            return Some((t, DVec3::new(u, v, 0.0)));
        }
        self.analytic[(prim & !ANALYTIC) as usize].intersect_t(ray, t_max)
    }

    /// Runs [`Accel::traverse`] with the fastest node test this CPU has.
    #[inline(always)]
    fn query<const ANY: bool, const CUT: bool>(
        &self,
        ray: &Ray,
        t_max: f32,
    ) -> Option<(u32, Candidate)> {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only after run-time detection of AVX2 and FMA.
            return unsafe { self.traverse_avx2::<ANY, CUT>(ray, t_max) };
        }
        self.traverse_cut::<ANY, CUT, _, super::node::Lanes4>(
            ray,
            t_max,
            &mut SpillStack::<INLINE_STACK>::new(),
        )
    }

    /// The traversal compiled for AVX2 + FMA, so that [`super::node::Avx2`] inlines.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn traverse_avx2<const ANY: bool, const CUT: bool>(
        &self,
        ray: &Ray,
        t_max: f32,
    ) -> Option<(u32, Candidate)> {
        self.traverse_cut::<ANY, CUT, _, super::node::Avx2>(
            ray,
            t_max,
            &mut SpillStack::<INLINE_STACK>::new(),
        )
    }

    /// Walks the tree; `ANY` stops at the first hit. Returns the leaf slot and the hit.
    ///
    /// Inner nodes and leaves are visited alike, nearest entry t first: of the children
    /// a node's test meets, the nearest is visited next and the others wait on the
    /// stack with their entry t, nearest on top, so that an entry beyond the closest
    /// hit found by the time it is popped is dropped without loading its node or block.
    #[cfg(test)]
    fn traverse<const ANY: bool, S: TraversalStack, T: ChildTest>(
        &self,
        ray: &Ray,
        t_max: f32,
        stack: &mut S,
    ) -> Option<(u32, Candidate)> {
        self.traverse_cut::<ANY, false, S, T>(ray, t_max, stack)
    }

    /// [`Accel::traverse`]; with `CUT`, leaves honour the alpha cutouts.
    #[inline(always)]
    fn traverse_cut<const ANY: bool, const CUT: bool, S: TraversalStack, T: ChildTest>(
        &self,
        ray: &Ray,
        t_max: f32,
        stack: &mut S,
    ) -> Option<(u32, Candidate)> {
        if self.nodes.is_empty() || t_max.is_nan() || t_max <= 0.0 {
            return None;
        }
        let wr = WatertightRay::new(ray);
        let nr = NodeRay::new(ray);
        let mut t_max = t_max;
        // Boxes entered beyond this cannot hold a hit nearer than t_max.
        let mut t_cull = t_max * robust();
        let mut best: Option<(u32, Candidate)> = None;
        // Stack entries, and `next`: x = a child word (node index, or leaf code with
        // bit 31 set), y = the bits of the t at which the ray enters its box
        // (non-negative, so the bits order like the floats).
        let mut next = Some(uvec2(0, 0));
        loop {
            let e = match next.take() {
                Some(e) => e,
                None => match stack.pop() {
                    Some(e) => e,
                    None => break,
                },
            };
            if f32::from_bits(e.y) > t_cull {
                continue;
            }
            if e.x & LEAF != 0 {
                if let Some((slot, c)) =
                    self.test_leaf::<CUT>(LeafRef::decode(e.x), ray, &wr, t_max)
                {
                    if ANY {
                        return Some((slot, c));
                    }
                    t_max = c.t();
                    t_cull = t_max * robust();
                    best = Some((slot, c));
                }
                continue;
            }
            let node = &self.nodes[e.x as usize];
            let (mut hits, t_near) = T::child_hits(node, &nr, t_max);
            if hits & hits.wrapping_sub(1) == 0 {
                // None or one.
                if hits != 0 {
                    let i = hits.trailing_zeros() as usize;
                    next = Some(uvec2(node.child[i], t_near[i].to_bits()));
                }
            } else if hits.count_ones() == 2 {
                // Two (the common case): the nearer next, the other waits.
                let key = |i: u32| {
                    let i = i as usize;
                    ((t_near[i].to_bits() as u64) << 32) | node.child[i] as u64
                };
                let a = key(hits.trailing_zeros());
                let b = key(31 - hits.leading_zeros());
                let (near, far) = if a <= b { (a, b) } else { (b, a) };
                stack.push(uvec2(far as u32, (far >> 32) as u32));
                self.prefetch_child(far as u32);
                next = Some(uvec2(near as u32, (near >> 32) as u32));
            } else {
                // Several: visit the nearest next; the others wait on the stack, nearest
                // on top. Keys sort by entry t, then by child word.
                let mut keys = [0u64; 8];
                let mut n = 0;
                while hits != 0 {
                    let i = hits.trailing_zeros() as usize;
                    hits &= hits - 1;
                    keys[n] = ((t_near[i].to_bits() as u64) << 32) | node.child[i] as u64;
                    n += 1;
                }
                let keys = &mut keys[..n];
                for j in 1..keys.len() {
                    let k = keys[j];
                    let mut at = j;
                    while at > 0 && keys[at - 1] < k {
                        keys[at] = keys[at - 1];
                        at -= 1;
                    }
                    keys[at] = k;
                }
                // Now descending: push all but the last (nearest).
                let (nearest, rest) = keys.split_last().expect("two or more");
                for &k in rest {
                    stack.push(uvec2(k as u32, (k >> 32) as u32));
                    // Most of what waits is visited (incoherent rays especially): start
                    // fetching it now, while it is cheap to overlap.
                    self.prefetch_child(k as u32);
                }
                next = Some(uvec2(*nearest as u32, (*nearest >> 32) as u32));
            }
            // Start fetching what comes next, so that its miss overlaps the work here.
            if let Some(n) = next {
                self.prefetch_child(n.x);
            }
        }
        if let Some((slot, _)) = best {
            prefetch(&self.refs, slot as usize);
        }
        best
    }

    /// Starts fetching the node or leaf block of child word `code`.
    #[inline(always)]
    fn prefetch_child(&self, code: u32) {
        if code & LEAF != 0 {
            prefetch(
                &self.blocks,
                (LeafRef::decode(code).first / LANES as u32) as usize,
            );
        } else {
            prefetch(&self.nodes, code as usize);
        }
    }

    /// Tests one leaf slot with the one-triangle (or analytic) test.
    #[cfg(test)]
    fn test_slot(&self, slot: u32, ray: &Ray, wr: &WatertightRay, t_max: f32) -> Option<Candidate> {
        let r = self.refs[slot as usize];
        if r.prim & ANALYTIC == 0 {
            let [a, b, c] = self.blocks[slot as usize / LANES].get(slot as usize % LANES);
            wr.intersect(a, b, c, t_max).map(Candidate::Triangle)
        } else {
            let (t, p) = self.analytic_t(r.prim, ray, t_max)?;
            Some(Candidate::Analytic(t, p))
        }
    }

    /// Brute force over every slot: the reference the tests compare with.
    #[cfg(test)]
    pub(crate) fn intersect_brute(&self, ray: &Ray, t_max: f32) -> Option<SurfaceHit> {
        let wr = WatertightRay::new(ray);
        let mut t_max = t_max;
        let mut best = None;
        // Slots a leaf owns (lanes that hold nothing are skipped).
        let mut owned = vec![false; self.refs.len()];
        for n in self.nodes.iter() {
            for &c in n.child.iter().filter(|&&c| c & LEAF != 0) {
                let leaf = LeafRef::decode(c);
                for s in leaf.first..leaf.first + leaf.count {
                    owned[s as usize] = true;
                }
            }
        }
        for slot in 0..self.refs.len() as u32 {
            if !owned[slot as usize] {
                continue;
            }
            if let Some(c) = self.test_slot(slot, ray, &wr, t_max) {
                t_max = c.t();
                best = Some((slot, c));
            }
        }
        best.map(|(s, c)| self.surface_hit(s, &c))
    }
}

/// Asks the CPU to start loading `v[i]` (every cache line it touches) into cache; no
/// effect where it cannot, or when `i` is out of range.
#[inline(always)]
fn prefetch<T>(v: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(x) = v.get(i) {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let p = (x as *const T).cast::<i8>();
        let size = std::mem::size_of::<T>();
        let mut at = 0;
        while at < size {
            // SAFETY: prefetching is a hint that never faults; the addresses lie within
            // `x`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(at)) };
            at += 64;
        }
        // The last line, where `x` may not start on a line boundary.
        if !size.is_multiple_of(64) || std::mem::align_of::<T>() < 64 {
            // SAFETY: as above.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(size - 1)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (v, i);
}

#[allow(clippy::too_many_arguments)]
fn push_analytic(
    aabbs: &mut Vec<Aabb>,
    refs: &mut Vec<PrimRef>,
    tris: &mut Vec<[Vec3A; 3]>,
    analytic: &mut Vec<Analytic>,
    shape: u32,
    (lo, hi): (Vec3A, Vec3A),
    a: Analytic,
) {
    if !(lo.is_finite() && hi.is_finite()) {
        return;
    }
    aabbs.push(Aabb::new(lo, hi));
    refs.push(PrimRef {
        shape,
        prim: ANALYTIC | analytic.len() as u32,
    });
    tris.push([Vec3A::splat(f32::NAN); 3]);
    analytic.push(a);
}

/// PLOC + reinsertion (obvhs); one primitive per leaf, as the collapse wants.
fn build_bvh2(aabbs: &[Aabb]) -> Bvh2 {
    if aabbs.is_empty() {
        return Bvh2::default();
    }
    let mut bvh2 = PlocBuilder::with_capacity(aabbs.len()).build(
        PlocSearchDistance::Medium,
        aabbs,
        (0..aabbs.len() as u32).collect(),
        SortPrecision::U64,
        2,
    );
    ReinsertionOptimizer::default().run(&mut bvh2, 0.05, None);
    bvh2
}

#[cfg(test)]
#[path = "bvh_tests.rs"]
mod tests;
