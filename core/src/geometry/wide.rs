//! Collapsing a binary BVH into the 8-wide one the traversal walks.
//!
//! Owns [`WideBvh`] and [`collapse`]: the SAH-optimal collapse (the dynamic programme
//! of Ylitie, Karras and Laine's wide-BVH paper: per binary node and per number of
//! slots 1..=8, the cheapest way to represent its subtree) under a CPU cost model in
//! which testing a leaf block costs the same whether it holds one triangle or four
//! (the four-lane test), then uncompressed [`WideNode`]s with the binary tree's exact
//! boxes, and the leaf primitives packed into four-lane blocks. It must not know what
//! a primitive is: the caller fills the blocks.

use obvhs::bvh2::Bvh2;

use super::node::{LeafRef, WIDTH, WideNode};

/// Lanes per leaf block.
pub(super) const LANES: usize = 4;

/// Most primitives in one leaf (one block's lanes).
const MAX_LEAF: u32 = LANES as u32;

/// SAH cost of a ray meeting a wide node (its eight-box test), per unit half area.
const NODE_COST: f32 = 1.0;

/// SAH cost of a ray meeting a leaf (its block test), per unit half area.
const LEAF_COST: f32 = 1.0;

/// The wide tree's shape: nodes, and which primitive sits in each block lane.
#[derive(Clone, Debug, Default)]
pub(super) struct WideBvh {
    /// Node 0 is the root; empty when there is nothing to hit. A node's leaf children
    /// live in consecutive blocks, in slot order.
    pub(super) nodes: Vec<WideNode>,
    /// Per block lane (`LANES` per block): the caller's primitive index, or `None` for
    /// an unused lane.
    pub(super) lanes: Vec<Option<u32>>,
}

/// How a binary node's subtree fills `k` slots of a wide node.
#[derive(Clone, Copy, Debug, Default)]
struct Plan {
    /// SAH cost, per slot count k = 1..=8 (index k − 1).
    cost: [f32; WIDTH],
    /// Per k: 0 when the node takes one slot itself (as a leaf or a wide node of its
    /// own); j > 0 when its left subtree fills j slots and its right one k − j.
    split: [u8; WIDTH],
    /// Taking one slot, the node is a leaf (else a wide node).
    leaf: bool,
}

/// The optimal plans of every binary node (post-order, no recursion: binary trees of
/// degenerate input can be very deep).
fn plan(bvh2: &Bvh2) -> Vec<Plan> {
    let n = bvh2.nodes.len();
    let mut plans = vec![Plan::default(); n];
    let mut prims = vec![0u32; n];
    // Post-order: a node is finished after both children.
    let mut todo = vec![(0usize, false)];
    while let Some((at, ready)) = todo.pop() {
        let node = &bvh2.nodes[at];
        let area = node.aabb().half_area().max(0.0);
        if node.is_leaf() {
            prims[at] = node.prim_count;
            let cost = if node.prim_count <= MAX_LEAF {
                area * LEAF_COST
            } else {
                f32::INFINITY
            };
            plans[at] = Plan {
                cost: [cost; WIDTH],
                split: [0; WIDTH],
                leaf: true,
            };
            continue;
        }
        let (l, r) = (node.first_index as usize, node.first_index as usize + 1);
        if !ready {
            todo.extend([(at, true), (l, false), (r, false)]);
            continue;
        }
        prims[at] = prims[l] + prims[r];
        // Best split of k slots between the two subtrees, k = 2..=8.
        let mut dist = [(f32::INFINITY, 0u8); WIDTH];
        for k in 2..=WIDTH {
            for j in 1..k {
                let c = plans[l].cost[j - 1] + plans[r].cost[k - j - 1];
                if c < dist[k - 1].0 {
                    dist[k - 1] = (c, j as u8);
                }
            }
        }
        let leaf_cost = if prims[at] <= MAX_LEAF {
            area * LEAF_COST
        } else {
            f32::INFINITY
        };
        let wide_cost = area * NODE_COST + dist[WIDTH - 1].0;
        let mut p = Plan {
            leaf: leaf_cost <= wide_cost,
            ..Plan::default()
        };
        p.cost[0] = leaf_cost.min(wide_cost);
        for k in 2..=WIDTH {
            (p.cost[k - 1], p.split[k - 1]) = if dist[k - 1].0 < p.cost[k - 2] {
                dist[k - 1]
            } else {
                (p.cost[k - 2], p.split[k - 2])
            };
        }
        plans[at] = p;
    }
    plans
}

/// The binary nodes that fill the `k` slots planned for `at`.
fn slots(bvh2: &Bvh2, plans: &[Plan], at: usize, k: usize, out: &mut Vec<usize>) {
    match plans[at].split[k - 1] as usize {
        0 => out.push(at),
        j => {
            let l = bvh2.nodes[at].first_index as usize;
            slots(bvh2, plans, l, j, out);
            slots(bvh2, plans, l + 1, k - j, out);
        }
    }
}

/// Collapses `bvh2` into 8-wide nodes whose leaves hold up to four primitives,
/// consecutive lanes of one block. Binary leaves must hold at most four primitives.
pub(super) fn collapse(bvh2: &Bvh2) -> WideBvh {
    let mut out = WideBvh::default();
    if bvh2.nodes.is_empty() {
        return out;
    }
    let plans = plan(bvh2);
    out.nodes.push(WideNode::empty());
    let mut todo = vec![(0usize, 0usize)];
    let mut children = Vec::with_capacity(WIDTH);
    while let Some((wide, node2)) = todo.pop() {
        // A wide node's children: its binary children's plans for eight slots between
        // them (the root may be a lone leaf).
        children.clear();
        if bvh2.nodes[node2].is_leaf() {
            children.push(node2);
        } else {
            let l = bvh2.nodes[node2].first_index as usize;
            let mut best = (f32::INFINITY, 1);
            for j in 1..WIDTH {
                let c = plans[l].cost[j - 1] + plans[l + 1].cost[WIDTH - j - 1];
                if c < best.0 {
                    best = (c, j);
                }
            }
            slots(bvh2, &plans, l, best.1, &mut children);
            slots(bvh2, &plans, l + 1, WIDTH - best.1, &mut children);
        }
        let mut node = WideNode::empty();
        // The block being filled with this node's leaves, and its lanes used so far.
        let mut fill = LANES;
        for (i, &c) in children.iter().enumerate() {
            let b = bvh2.nodes[c].aabb();
            node.set_box(i, b.min, b.max);
            if !plans[c].leaf {
                node.child[i] = out.nodes.len() as u32;
                todo.push((out.nodes.len(), c));
                out.nodes.push(WideNode::empty());
                continue;
            }
            let mut prims = Vec::with_capacity(LANES);
            leaf_prims(bvh2, c, &mut prims);
            debug_assert!(!prims.is_empty() && prims.len() <= LANES);
            if fill + prims.len() > LANES {
                out.lanes.extend([None; LANES]);
                fill = 0;
            }
            let first = out.lanes.len() - LANES + fill;
            node.child[i] = LeafRef {
                first: first as u32,
                count: prims.len() as u32,
            }
            .encode();
            fill += prims.len();
            for (k, p) in prims.into_iter().enumerate() {
                out.lanes[first + k] = Some(p);
            }
        }
        out.nodes[wide] = node;
    }
    out
}

/// The primitives under binary node `at`, in tree order.
fn leaf_prims(bvh2: &Bvh2, at: usize, out: &mut Vec<u32>) {
    let n = &bvh2.nodes[at];
    if n.is_leaf() {
        let first = n.first_index as usize;
        out.extend(&bvh2.primitive_indices[first..first + n.prim_count as usize]);
    } else {
        leaf_prims(bvh2, n.first_index as usize, out);
        leaf_prims(bvh2, n.first_index as usize + 1, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use obvhs::aabb::Aabb;
    use obvhs::ploc::{PlocBuilder, PlocSearchDistance, SortPrecision};

    use crate::geometry::node::LEAF;
    use crate::geometry::test_rng::Rng;
    use glam::Vec3A;

    #[test]
    fn every_primitive_lands_in_exactly_one_lane_inside_its_boxes() {
        let mut rng = Rng(3);
        let aabbs: Vec<Aabb> = (0..5000)
            .map(|_| {
                let lo = rng.v() * 10.0;
                Aabb::new(lo, lo + rng.v() * 0.5)
            })
            .collect();
        let bvh2 = PlocBuilder::with_capacity(aabbs.len()).build(
            PlocSearchDistance::Medium,
            &aabbs,
            (0..aabbs.len() as u32).collect(),
            SortPrecision::U64,
            2,
        );
        let w = collapse(&bvh2);
        let mut seen = vec![0; aabbs.len()];
        // Walk from the root, checking each leaf's lanes lie in its slot's box.
        let mut todo = vec![0usize];
        let mut reached = vec![false; w.nodes.len()];
        let (mut leaves, mut lanes) = (0, 0);
        while let Some(n) = todo.pop() {
            reached[n] = true;
            let node = &w.nodes[n];
            for i in 0..WIDTH {
                let lo = Vec3A::new(node.planes[0][i], node.planes[2][i], node.planes[4][i]);
                let hi = Vec3A::new(node.planes[1][i], node.planes[3][i], node.planes[5][i]);
                if lo.cmpgt(hi).any() {
                    assert_eq!(node.child[i], 0, "an empty slot");
                    continue;
                }
                if node.child[i] & LEAF == 0 {
                    todo.push(node.child[i] as usize);
                    continue;
                }
                let leaf = LeafRef::decode(node.child[i]);
                assert_eq!(leaf.encode(), node.child[i]);
                let block = leaf.first as usize / LANES;
                leaves += 1;
                for s in leaf.first..leaf.first + leaf.count {
                    let s = s as usize;
                    assert_eq!(s / LANES, block, "a leaf stays in one block");
                    let p = w.lanes[s].expect("owned lane") as usize;
                    assert!(aabbs[p].min.cmpge(lo).all() && aabbs[p].max.cmple(hi).all());
                    seen[p] += 1;
                    lanes += 1;
                }
            }
        }
        assert!(seen.iter().all(|&s| s == 1), "each primitive once");
        assert!(reached.iter().all(|&r| r), "no orphan nodes");
        assert!(leaves > 5000 / 4 && leaves < 5000, "{leaves} leaves");
        // Leaves share blocks: most lanes are used.
        assert!(
            lanes * 10 > w.lanes.len() * 7,
            "{lanes} of {}",
            w.lanes.len()
        );
    }
}
