//! Wide BVHs: nodes of 4, 8 or 16 children (`N = K::LANES` for the lane
//! type `K`), one ray testing all of a node's children at once, as in
//! Embree's BVH4/BVH8 kernels and Wald et al. 2008, "Getting rid of
//! packets".
//!
//! - [`node`]: the SoA node, its handles and its octant ranks, and the
//!   layout the one walk ([`super::traverse`]) traverses;
//! - [`collapse`]: the wide tree from the binary SAH (or midpoint) tree,
//!   whose leaves it keeps;
//! - [`blocks`]: leaves as SoA blocks of triangles (as many as the node
//!   has children, at most 8), one ray against a whole block
//!   ([`WideBlockBvh`]);
//! - [`packet`]: one register of rays walking the tree together, each
//!   child against every lane, handing its lanes to the one-ray walk when
//!   few are left ([`PacketWide`]);
//! - [`quantized`]: the node with its children's boxes in 8-bit steps,
//!   half the bytes ([`QuantNode`]), a [`NodeFormat`] of the block BVH.
//!
//! The leaves are the binary tree's [`PrimLeaves`] (or the same triangles
//! in blocks), so with the same primitive test the wide tree's closest hit
//! is the binary tree's: the same primitive and the same `t`, ties to the
//! lower id.

pub mod blocks;
pub mod collapse;
pub mod node;
pub mod packet;
pub mod quantized;

pub use blocks::BlockTest;
pub use node::{Handle, WideLanes, WideNode};
pub use packet::PacketWide;
pub use quantized::{QuantLanes, QuantNode};

use super::leaf::PrimLeaves;
use super::order::ChildOrder;
use super::traverse::{TraversalCounters, traverse};
use super::tree::NodeLayout;
use super::{BuildParams, Bvh, BvhStats};
use crate::aabb::Aabb;
use crate::count::NoCount;
use crate::geometry::{GeometryError, Intersector, Primitive};
use crate::ray::{Hit, Ray};
use crate::simd::Lanes;
use collapse::CollapseError;
use std::time::Instant;

/// A BVH of `K::LANES`-wide nodes over primitives `P`, tested with `I`.
pub struct WideBvh<P: Primitive, I: Intersector<P>, K: WideLanes> {
    /// Depth-first: node 0 is the root, a node's inner children follow it.
    pub nodes: Vec<WideNode<K>>,
    /// The binary tree's leaves: primitives in leaf order, with their ids.
    pub leaves: PrimLeaves<P, I>,
    pub params: BuildParams,
    /// The binary tree it was collapsed from (its nodes dropped).
    pub binary: BvhStats,
    /// The binary build and the collapse, in milliseconds.
    pub build_ms: f64,
    pub collapse_ms: f64,
}

/// The box of a wide tree: the union of its root's slots.
fn root_bounds<K: WideLanes>(nodes: &[WideNode<K>]) -> Aabb {
    nodes.first().map_or(Aabb::EMPTY, |n| {
        n.slots()
            .fold(Aabb::EMPTY, |b, s| b.union(&n.slot_bounds(s)))
    })
}

/// Shape of a wide BVH.
#[derive(Clone, Debug, PartialEq)]
pub struct WideStats {
    pub arity: usize,
    pub nodes: usize,
    pub leaves: usize,
    /// Occupied child slots over all slots.
    pub fill: f64,
    pub max_depth: usize,
    pub max_leaf_size: usize,
    pub mean_leaf_size: f64,
    pub node_bytes: usize,
    pub bytes: usize,
}

impl<P: Primitive, I: Intersector<P>, K: WideLanes> WideBvh<P, I, K> {
    /// Builds the binary tree with `params` (leaves of at most 16
    /// primitives: `max_leaf_size` is capped there) and widens it. Fails
    /// as [`Bvh::build`] does, and on more primitives than a wide leaf's
    /// handle addresses.
    pub fn build(prims: &[P], params: BuildParams) -> Result<Self, GeometryError> {
        let params = BuildParams {
            max_leaf_size: params.max_leaf_size.min(Handle::MAX_LEAF),
            ..params
        };
        if prims.len() > Handle::MAX_FIRST {
            return Err(GeometryError::TooManyForWide {
                count: prims.len(),
                limit: Handle::MAX_FIRST,
            });
        }
        let bvh = Bvh::<P, I>::build(prims, params)?;
        Self::from_binary(bvh)
    }

    /// Widens a built binary tree, keeping its leaves.
    pub fn from_binary(bvh: Bvh<P, I>) -> Result<Self, GeometryError> {
        let start = Instant::now();
        // The binary SAH's own costs: a node step and a leaf's tests.
        let nodes =
            collapse::collapse_by_sah::<K>(&bvh.nodes, &bvh.params).map_err(|e| match e {
                CollapseError::LeafTooLarge { count } => GeometryError::WideLeafTooLarge {
                    count,
                    limit: Handle::MAX_LEAF,
                },
                CollapseError::TooManyPrimitives { .. } => GeometryError::TooManyForWide {
                    count: bvh.leaves.len(),
                    limit: Handle::MAX_FIRST,
                },
            })?;
        let collapse_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(WideBvh {
            nodes,
            binary: bvh.stats(),
            leaves: bvh.leaves,
            params: bvh.params,
            build_ms: bvh.build_ms,
            collapse_ms,
        })
    }

    /// The closest hit along `ray` in `(tmin, tmax]`, children visited in
    /// order `O`.
    #[inline]
    pub fn closest_hit<O: ChildOrder>(&self, ray: &Ray) -> Option<Hit> {
        traverse::<_, _, O, false, _>(&self.nodes, &self.leaves, ray, &mut NoCount)
    }

    /// Whether anything is hit in `(tmin, tmax]`.
    #[inline]
    pub fn any_hit<O: ChildOrder>(&self, ray: &Ray) -> bool {
        traverse::<_, _, O, true, _>(&self.nodes, &self.leaves, ray, &mut NoCount).is_some()
    }

    /// [`WideBvh::closest_hit`], also counting the work done (a node is a
    /// visited inner node or leaf, a box one child slot tested).
    pub fn closest_hit_counted<O: ChildOrder>(
        &self,
        ray: &Ray,
        counters: &mut TraversalCounters,
    ) -> Option<Hit> {
        traverse::<_, _, O, false, _>(&self.nodes, &self.leaves, ray, counters)
    }

    pub fn bounds(&self) -> Aabb {
        root_bounds(&self.nodes)
    }

    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(&self.nodes[..]) + self.leaves.bytes()
    }

    pub fn stats(&self) -> WideStats {
        let (mut leaves, mut slots, mut max_depth, mut max_leaf) = (0, 0, 0, 0);
        let mut stack = vec![(0usize, 1usize)];
        while let Some((i, depth)) = stack.pop() {
            let Some(n) = self.nodes.get(i) else { break };
            max_depth = max_depth.max(depth);
            for s in n.slots() {
                slots += 1;
                match n.handle(s).leaf_range() {
                    Some(r) => {
                        leaves += 1;
                        max_leaf = max_leaf.max(r.len());
                    }
                    None => stack.push((n.handle(s).0 as usize, depth + 1)),
                }
            }
        }
        WideStats {
            arity: K::LANES,
            nodes: self.nodes.len(),
            leaves,
            fill: slots as f64 / (self.nodes.len() * K::LANES).max(1) as f64,
            max_depth,
            max_leaf_size: max_leaf,
            mean_leaf_size: self.leaves.len() as f64 / leaves.max(1) as f64,
            node_bytes: size_of::<WideNode<K>>(),
            bytes: self.bytes(),
        }
    }

    /// Checks the tree's invariants, returning the first violation found:
    /// - nodes are in depth-first order (a node's inner children follow it
    ///   in slot order, each after the whole subtree of the one before),
    ///   every node reached once;
    /// - boxes are tight: a slot's box is the union of its node's slots or
    ///   of its leaf's primitives (within that union for a builder that
    ///   splits primitives); empty slots have the inverted box;
    /// - leaves are non-empty, hold at most 16 primitives and tile the
    ///   primitive array;
    /// - occupied slots come first, and every octant's ranks order them:
    ///   a permutation of `0..occupied`.
    pub fn check_invariants(&self) -> Result<(), String> {
        let n = self.leaves.len();
        // A spatial split's leaf box is its parts' union, within its
        // primitives' union.
        let splits = self.params.builder.splits_primitives();
        if self.nodes.is_empty() {
            return if n == 0 {
                Ok(())
            } else {
                Err(format!("no nodes over {n} primitives"))
            };
        }
        let mut visited = 0usize;
        let mut ranges = Vec::new();
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            if i != visited {
                return Err(format!(
                    "node {i} visited where {visited} expected: not depth-first"
                ));
            }
            visited += 1;
            let node = &self.nodes[i];
            let occupied = node.slots().count();
            if occupied == 0 || node.slots().any(|s| s >= occupied) {
                return Err(format!("node {i}: occupied slots are not 0..{occupied}"));
            }
            for s in occupied..K::LANES {
                let b = node.slot_bounds(s);
                if b.min.min_element() != f32::INFINITY || b.max.max_element() != f32::NEG_INFINITY
                {
                    return Err(format!("node {i} slot {s}: empty slot with box {b:?}"));
                }
            }
            for (octant, word) in node.ranks.iter().enumerate() {
                let mut seen = vec![false; occupied];
                for s in 0..occupied {
                    let r = node::RankWord::rank(*word, s);
                    if r >= occupied || std::mem::replace(&mut seen[r], true) {
                        return Err(format!(
                            "node {i} octant {octant}: ranks are not a permutation"
                        ));
                    }
                }
            }
            let mut inner = Vec::new();
            for s in 0..occupied {
                let b = node.slot_bounds(s);
                let h = node.handle(s);
                let mut split_leaf = false;
                let union = match h.leaf_range() {
                    Some(r) => {
                        if r.end > n {
                            return Err(format!("node {i} slot {s}: leaf {r:?} past {n}"));
                        }
                        ranges.push(r.clone());
                        split_leaf = splits;
                        self.leaves.prims[r]
                            .iter()
                            .fold(Aabb::EMPTY, |u, p| u.union(&p.bounds()))
                    }
                    None => {
                        let c = h.0 as usize;
                        if c >= self.nodes.len() {
                            return Err(format!("node {i} slot {s}: child {c} out of range"));
                        }
                        inner.push(c);
                        let child = &self.nodes[c];
                        child
                            .slots()
                            .fold(Aabb::EMPTY, |u, t| u.union(&child.slot_bounds(t)))
                    }
                };
                if (split_leaf && (b.is_empty() || !union.contains_box(&b)))
                    || (!split_leaf && union != b)
                {
                    return Err(format!(
                        "node {i} slot {s}: box {b:?} is not its contents' union {union:?}"
                    ));
                }
            }
            for &c in inner.iter().rev() {
                stack.push(c);
            }
        }
        if visited != self.nodes.len() {
            return Err(format!("{} nodes unreachable", self.nodes.len() - visited));
        }
        ranges.sort_by_key(|r| r.start);
        let mut next_prim = 0;
        for r in ranges {
            if r.start != next_prim {
                return Err(format!("leaf {r:?} where {next_prim} expected"));
            }
            next_prim = r.end;
        }
        if next_prim != n {
            return Err(format!("leaves cover {next_prim} of {n} primitives"));
        }
        Ok(())
    }
}

/// How a block BVH stores its nodes: the full-precision [`WideNode`] or
/// the quantized [`QuantNode`], made from the full one after the collapse.
pub trait NodeFormat<K: WideLanes>: NodeLayout + Copy + Send + Sync + 'static {
    /// Whether the children's boxes are quantized (conservatively: a
    /// decoded box contains the full one).
    const QUANTIZED: bool;
    /// The nodes in this format, in the same order.
    fn from_full(nodes: &[WideNode<K>]) -> Vec<Self>;
    /// [`NodeFormat::from_full`], reusing `nodes` where the format is theirs.
    fn from_full_owned(nodes: Vec<WideNode<K>>) -> Vec<Self> {
        Self::from_full(&nodes)
    }
    fn handle(&self, slot: usize) -> Handle;
    /// The box a ray is tested against (empty for an empty slot).
    fn slot_bounds(&self, slot: usize) -> Aabb;
}

impl<K: WideLanes> NodeFormat<K> for WideNode<K> {
    const QUANTIZED: bool = false;
    fn from_full(nodes: &[WideNode<K>]) -> Vec<Self> {
        nodes.to_vec()
    }
    fn from_full_owned(nodes: Vec<WideNode<K>>) -> Vec<Self> {
        nodes
    }
    fn handle(&self, slot: usize) -> Handle {
        WideNode::handle(self, slot)
    }
    fn slot_bounds(&self, slot: usize) -> Aabb {
        let b = WideNode::slot_bounds(self, slot);
        if b.is_empty() { Aabb::EMPTY } else { b }
    }
}

impl<K: QuantLanes> NodeFormat<K> for QuantNode<K> {
    const QUANTIZED: bool = true;
    fn from_full(nodes: &[WideNode<K>]) -> Vec<Self> {
        nodes.iter().map(QuantNode::quantize).collect()
    }
    fn handle(&self, slot: usize) -> Handle {
        QuantNode::handle(self, slot)
    }
    fn slot_bounds(&self, slot: usize) -> Aabb {
        QuantNode::slot_bounds(self, slot)
    }
}

/// A wide BVH whose leaves are SoA blocks of `K::BlockLanes` triangles,
/// tested with `T` (watertight or Möller–Trumbore), its nodes stored as
/// `N` (full precision by default, or quantized). The binary tree under
/// it is built for blocks ([`WideBlockBvh::binary_params`]): a leaf is one
/// block, and the SAH counts block tests, not triangles.
pub struct WideBlockBvh<
    K: WideLanes,
    T: blocks::BlockTest = crate::geometry::Watertight,
    N: NodeFormat<K> = WideNode<K>,
> {
    pub nodes: Vec<N>,
    pub blocks: blocks::TriangleBlocks<K::BlockLanes, T>,
    pub binary: BvhStats,
    pub build_ms: f64,
    /// The collapse, the blocks' making and, for quantized nodes, the
    /// quantization.
    pub collapse_ms: f64,
    /// For quantized nodes, the mean gap between a decoded plane and the
    /// plane it stands for, as a fraction of the node's extent.
    pub looseness: Option<f64>,
}

impl<K: WideLanes, T: blocks::BlockTest, N: NodeFormat<K>> WideBlockBvh<K, T, N> {
    /// The largest leaf: one block.
    pub const fn leaf_size() -> usize {
        <K::BlockLanes as Lanes>::LANES
    }

    /// The build parameters of the binary tree under it: leaves of at most
    /// one block, each leaf and each side of a split costing its block
    /// tests ([`BuildParams::leaf_block`]: a block of one triangle costs
    /// what a full one does), and a node step costing one block test, so
    /// the SAH fills blocks instead of splitting them, as Embree's builders
    /// count their `Triangle4` leaves (papers.md, "Leaves that fill their
    /// blocks").
    pub fn binary_params(params: BuildParams) -> BuildParams {
        BuildParams {
            max_leaf_size: Self::leaf_size(),
            leaf_block: Self::leaf_size(),
            traversal_cost: 1.0,
            ..params
        }
    }

    pub fn build(
        tris: &[crate::geometry::Triangle],
        params: BuildParams,
    ) -> Result<Self, GeometryError> {
        let wide = WideBvh::<_, T, K>::build(tris, Self::binary_params(params))?;
        let start = Instant::now();
        let mut full = wide.nodes;
        let blocks = blocks::TriangleBlocks::from_leaves(&mut full, &wide.leaves).ok_or(
            GeometryError::TooManyForWide {
                count: tris.len(),
                limit: Handle::MAX_FIRST,
            },
        )?;
        let (nodes, looseness) = if N::QUANTIZED {
            let quantized = N::from_full(&full);
            let ms = start.elapsed().as_secs_f64() * 1e3;
            let looseness = mean_looseness(&full, &quantized);
            (quantized, Some((ms, looseness)))
        } else {
            (N::from_full_owned(full), None)
        };
        let collapse_ms = match looseness {
            Some((ms, _)) => ms,
            None => start.elapsed().as_secs_f64() * 1e3,
        };
        Ok(WideBlockBvh {
            nodes,
            blocks,
            binary: wide.binary,
            build_ms: wide.build_ms,
            collapse_ms: wide.collapse_ms + collapse_ms,
            looseness: looseness.map(|(_, l)| l),
        })
    }

    #[inline]
    pub fn closest_hit<O: ChildOrder>(&self, ray: &Ray) -> Option<Hit> {
        traverse::<_, _, O, false, _>(&self.nodes, &self.blocks, ray, &mut NoCount)
    }

    #[inline]
    pub fn any_hit<O: ChildOrder>(&self, ray: &Ray) -> bool {
        traverse::<_, _, O, true, _>(&self.nodes, &self.blocks, ray, &mut NoCount).is_some()
    }

    /// [`WideBlockBvh::closest_hit`], also counting the work done (`prims`
    /// counts the triangles of the leaves tested).
    pub fn closest_hit_counted<O: ChildOrder>(
        &self,
        ray: &Ray,
        counters: &mut TraversalCounters,
    ) -> Option<Hit> {
        traverse::<_, _, O, false, _>(&self.nodes, &self.blocks, ray, counters)
    }

    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(&self.nodes[..]) + self.blocks.bytes()
    }

    pub fn bounds(&self) -> Aabb {
        self.nodes.first().map_or(Aabb::EMPTY, |n| {
            (0..K::LANES).fold(Aabb::EMPTY, |b, s| b.union(&n.slot_bounds(s)))
        })
    }
}

/// The mean gap between each decoded plane of `quantized` and the plane of
/// `full` it stands for, as a fraction of its node's extent on that axis
/// (axes of no extent left out).
fn mean_looseness<K: WideLanes, N: NodeFormat<K>>(full: &[WideNode<K>], quantized: &[N]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (f, q) in full.iter().zip(quantized) {
        let node_box = f
            .slots()
            .fold(Aabb::EMPTY, |b, s| b.union(&f.slot_bounds(s)));
        for s in f.slots() {
            let (b, d) = (f.slot_bounds(s), q.slot_bounds(s));
            for a in 0..3 {
                let extent = f64::from(node_box.max[a]) - f64::from(node_box.min[a]);
                if extent > 0.0 {
                    sum += (f64::from(b.min[a]) - f64::from(d.min[a])) / extent;
                    sum += (f64::from(d.max[a]) - f64::from(b.max[a])) / extent;
                    n += 2;
                }
            }
        }
    }
    sum / n.max(1) as f64
}

/// A wide block BVH as an object of a two-level scene, traversed in the
/// octant order.
impl<K: WideLanes, T: blocks::BlockTest, N: NodeFormat<K>> super::instance::Object
    for WideBlockBvh<K, T, N>
{
    fn bounds(&self) -> Aabb {
        WideBlockBvh::bounds(self)
    }

    #[inline(always)]
    fn trace<const ANY: bool>(&self, ray: &Ray) -> Option<Hit> {
        traverse::<_, _, super::SignOrdered, ANY, _>(&self.nodes, &self.blocks, ray, &mut NoCount)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::leaf::LeafTest;
    use crate::bvh::order::{LeftFirst, ReversedSign, SignOrdered};
    use crate::bvh::{Builder, Node};
    use crate::geometry::{Triangle, Watertight};
    use crate::scene::Pcg32;
    use glam::Vec3;
    use std::ops::Range;
    use std::sync::Mutex;
    use wide::{f32x4, f32x8, f32x16};

    /// A leaf test that hits nothing and logs the leaves it is handed.
    struct Log(Mutex<Vec<usize>>);

    impl LeafTest for Log {
        type Prepared = ();
        fn prepare(&self, _: &Ray) {}
        fn test<const ANY: bool>(
            &self,
            _: &(),
            _: &Ray,
            items: Range<usize>,
            _: &mut Option<Hit>,
            _: &mut f32,
        ) -> bool {
            self.0.lock().unwrap().push(items.start);
            false
        }
    }

    fn visits<N: crate::bvh::tree::NodeLayout, O: ChildOrder>(
        nodes: &[N],
        ray: &Ray,
    ) -> Vec<usize> {
        let log = Log(Mutex::new(Vec::new()));
        traverse::<N, Log, O, false, _>(nodes, &log, ray, &mut NoCount);
        log.0.into_inner().unwrap()
    }

    fn soup(n: usize, rng: &mut Pcg32) -> Vec<Triangle> {
        let mut v = || Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        (0..n)
            .map(|_| {
                let c = v() * 8.0;
                Triangle::new(c, c + v() - 0.5, c + v() - 0.5)
            })
            .collect()
    }

    /// With nothing hit, every traversal visits every leaf whose box the
    /// ray hits; the wide tree visits them in the binary tree's order for
    /// the sign order (the octant ranks), the left-first and the reversed
    /// sign order.
    fn same_leaf_order<K: WideLanes>(bin: &[Node], rays: &[Ray]) {
        let params = BuildParams {
            traversal_cost: 1.0,
            leaf_block: 1,
            ..BuildParams::default()
        };
        for wide in [
            collapse::collapse::<K>(bin).unwrap(),
            collapse::collapse_by_sah::<K>(bin, &params).unwrap(),
        ] {
            same_leaf_order_of(bin, &wide, rays);
        }
    }

    fn same_leaf_order_of<K: WideLanes>(bin: &[Node], wide: &[WideNode<K>], rays: &[Ray]) {
        for r in rays {
            let expect = visits::<Node, SignOrdered>(bin, r);
            assert_eq!(visits::<_, SignOrdered>(wide, r), expect, "sign, {r:?}");
            let left = visits::<Node, LeftFirst>(bin, r);
            assert_eq!(visits::<_, LeftFirst>(wide, r), left, "left, {r:?}");
            let rsign = visits::<Node, ReversedSign>(bin, r);
            assert_eq!(visits::<_, ReversedSign>(wide, r), rsign, "rsign, {r:?}");
        }
    }

    #[test]
    fn wide_trees_visit_leaves_in_the_binary_sign_order() {
        let mut rng = Pcg32::new(7, 1);
        let tris = soup(3000, &mut rng);
        let rays: Vec<Ray> = (0..300)
            .map(|_| {
                let o = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 8.0;
                let d = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - 0.5;
                Ray::infinite(o, d)
            })
            .collect();
        for builder in Builder::ALL {
            let params = BuildParams {
                builder,
                ..BuildParams::default()
            };
            let bin = Bvh::<Triangle, Watertight>::build(&tris, params).unwrap();
            same_leaf_order::<f32x4>(&bin.nodes, &rays);
            same_leaf_order::<f32x8>(&bin.nodes, &rays);
            same_leaf_order::<f32x16>(&bin.nodes, &rays);
        }
    }
}
