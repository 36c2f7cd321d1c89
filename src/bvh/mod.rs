//! The binary BVH: flat 32-byte nodes in depth-first order over primitives
//! reordered into leaf order, built by the notes' midpoint builder or binned
//! SAH, traversed with a compile-time child order.
//!
//! Traversal is apart from what the leaves hold: the walk is generic over
//! the node layout ([`tree::NodeLayout`]) and takes a leaf-test value
//! ([`leaf::LeafTest`]); [`Bvh`] is the binary tree with primitive leaves,
//! and [`instance::TwoLevel`] the same tree over instances of other
//! structures.

pub mod build;
pub mod instance;
pub mod leaf;
pub mod node;
pub mod order;
pub mod packet;
pub mod packet_box;
mod packet_leaf;
pub(crate) mod stream;
mod traverse;
pub mod tree;
pub mod wide;

pub use build::{BuildParams, Builder, MAX_DEPTH, PACKED_LEAF_SIZE};
pub use leaf::{LeafTest, PrimLeaves};
pub use node::Node;
pub use order::{ChildKey, ChildOrder, DistanceOrdered, LeftFirst, ReversedSign, SignOrdered};
pub use packet::{PacketCounters, PacketOptions, PacketOrder};
pub use stream::{DEFAULT_SINGLE_BELOW, DEFAULT_STREAM_RAYS};
pub use traverse::TraversalCounters;
pub use wide::{WideBlockBvh, WideBvh, WideStats};

use crate::aabb::Aabb;
use crate::geometry::{GeometryError, Intersector, Primitive, validate_all};
use std::time::Instant;

/// A BVH over primitives `P`, tested with intersector `I`: the binary tree
/// and its primitive leaves.
#[derive(Clone, Debug)]
pub struct Bvh<P: Primitive, I: Intersector<P>> {
    /// Depth-first: node 0 is the root, an inner node's left child follows it.
    pub nodes: Vec<Node>,
    /// The primitives in leaf order, with their input ids.
    pub leaves: PrimLeaves<P, I>,
    pub params: BuildParams,
    pub build_ms: f64,
}

/// Shape and cost of a built BVH.
#[derive(Clone, Debug, PartialEq)]
pub struct BvhStats {
    pub builder: &'static str,
    pub primitives: usize,
    /// Leaf entries: `primitives`, or more where spatial splits put a
    /// primitive in several leaves.
    pub references: usize,
    pub nodes: usize,
    pub leaves: usize,
    pub max_depth: usize,
    pub max_leaf_size: usize,
    pub mean_leaf_size: f64,
    /// SAH cost with traversal cost `params.traversal_cost` and a leaf's
    /// cost its tests ([`BuildParams::leaf_tests`]), relative to the root's
    /// area.
    pub sah_cost: f64,
    pub bytes: usize,
    pub build_ms: f64,
}

impl<P: Primitive, I: Intersector<P>> Bvh<P, I> {
    /// Builds a BVH. Fails on NaN or infinite coordinates (naming the
    /// primitive) and on more primitives than 32-bit indices can address.
    /// An empty input gives an empty BVH that every ray misses.
    pub fn build(prims: &[P], params: BuildParams) -> Result<Self, GeometryError> {
        validate_all(prims)?;
        let start = Instant::now();
        let tree = build::build_over_prims(prims, &params);
        let leaves = PrimLeaves::new(prims, tree.order);
        let build_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(Bvh {
            nodes: tree.nodes,
            leaves,
            params,
            build_ms,
        })
    }

    pub fn bounds(&self) -> Aabb {
        self.nodes.first().map_or(Aabb::EMPTY, |n| n.bounds())
    }

    /// Bytes of the nodes, the reordered primitives and their ids.
    pub fn bytes(&self) -> usize {
        self.nodes.len() * size_of::<Node>() + self.leaves.bytes()
    }

    pub fn stats(&self) -> BvhStats {
        let mut leaves = 0;
        let mut max_depth = 0;
        let mut max_leaf = 0;
        let mut sah = 0.0f64;
        let root_area = self.bounds().half_area() as f64;
        let mut stack = vec![(0usize, 0usize)];
        while let Some((i, depth)) = stack.pop() {
            let Some(n) = self.nodes.get(i) else { break };
            max_depth = max_depth.max(depth);
            let rel = if root_area > 0.0 {
                n.bounds().half_area() as f64 / root_area
            } else {
                1.0
            };
            if n.is_leaf() {
                leaves += 1;
                max_leaf = max_leaf.max(n.count() as usize);
                sah += rel * self.params.leaf_tests(n.count() as usize) as f64;
            } else {
                sah += rel * self.params.traversal_cost as f64;
                stack.push((i + 1, depth + 1));
                stack.push((n.index as usize, depth + 1));
            }
        }
        BvhStats {
            builder: self.params.builder.name(),
            primitives: self.leaves.inputs,
            references: self.leaves.len(),
            nodes: self.nodes.len(),
            leaves,
            max_depth,
            max_leaf_size: max_leaf,
            mean_leaf_size: if leaves > 0 {
                self.leaves.len() as f64 / leaves as f64
            } else {
                0.0
            },
            sah_cost: sah,
            bytes: self.bytes(),
            build_ms: self.build_ms,
        }
    }

    /// Checks the structural invariants every builder must keep, returning
    /// the first violation found:
    /// - nodes are in depth-first order (left child right after its parent,
    ///   right child after the whole left subtree), every node reached once;
    /// - boxes are tight: a leaf's box is exactly the union of its
    ///   primitives' boxes, an inner node's the union of its children's;
    /// - leaves are non-empty and tile the primitive array: every primitive
    ///   is in exactly one leaf, and the leaves' ids are a permutation;
    /// - the depth is below [`MAX_DEPTH`].
    ///
    /// A builder that splits primitives ([`Builder::splits_primitives`])
    /// puts every primitive in at least one leaf and in no leaf twice, and
    /// a leaf's box (its parts' union) lies within its primitives' union.
    pub fn check_invariants(&self) -> Result<(), String> {
        let n = self.leaves.len();
        let splits = self.params.builder.splits_primitives();
        if n == 0 {
            return if self.nodes.is_empty() {
                Ok(())
            } else {
                Err("empty BVH has nodes".into())
            };
        }
        let inputs = self.leaves.inputs;
        if inputs > n || (inputs < n && !splits) {
            return Err(format!("{n} leaf entries for {inputs} primitives"));
        }
        let mut seen_ids = vec![false; inputs];
        for &id in &self.leaves.ids {
            let slot = seen_ids
                .get_mut(id as usize)
                .ok_or(format!("prim id {id} out of range"))?;
            if std::mem::replace(slot, true) && !splits {
                return Err(format!("prim id {id} appears twice"));
            }
        }
        if let Some(id) = seen_ids.iter().position(|&seen| !seen) {
            return Err(format!("prim id {id} is in no leaf"));
        }
        // Walk in preorder; the next expected node index and primitive start
        // must match exactly, which proves depth-first order and tiling.
        let mut next_node = 0usize;
        let mut next_prim = 0usize;
        // (node, depth, parent bounds)
        let mut stack = vec![(0usize, 0usize, self.nodes[0].bounds())];
        while let Some((i, depth, parent)) = stack.pop() {
            if i != next_node {
                return Err(format!("node {i} visited where {next_node} expected"));
            }
            next_node += 1;
            let node = self.nodes.get(i).ok_or(format!("node {i} out of range"))?;
            if depth >= MAX_DEPTH {
                return Err(format!("node {i} at depth {depth}"));
            }
            let b = node.bounds();
            if !parent.contains_box(&b) {
                return Err(format!("node {i} box {b:?} not inside parent {parent:?}"));
            }
            if node.is_leaf() {
                let (first, count) = (node.index as usize, node.count() as usize);
                if first != next_prim || count == 0 {
                    return Err(format!(
                        "leaf {i} holds [{first}, +{count}) where {next_prim} expected"
                    ));
                }
                let ids = &self.leaves.ids[first..first + count];
                if splits && (1..count).any(|k| ids[k..].contains(&ids[k - 1])) {
                    return Err(format!("leaf {i} holds a primitive twice"));
                }
                let union = self.leaves.prims[first..first + count]
                    .iter()
                    .fold(Aabb::EMPTY, |u, p| u.union(&p.bounds()));
                if (splits && (b.is_empty() || !union.contains_box(&b))) || (!splits && union != b)
                {
                    return Err(format!(
                        "leaf {i} box {b:?} is not its primitives' union {union:?}{}",
                        if splits { " or within it" } else { "" }
                    ));
                }
                next_prim += count;
            } else {
                let right = node.index as usize;
                if right <= i + 1 || right >= self.nodes.len() {
                    return Err(format!("inner node {i} has right child {right}"));
                }
                let union = self.nodes[i + 1]
                    .bounds()
                    .union(&self.nodes[right].bounds());
                if union != b {
                    return Err(format!(
                        "inner node {i} box {b:?} is not its children's union {union:?}"
                    ));
                }
                stack.push((right, depth + 1, b));
                stack.push((i + 1, depth + 1, b));
            }
        }
        if next_node != self.nodes.len() {
            return Err(format!(
                "{} nodes unreachable",
                self.nodes.len() - next_node
            ));
        }
        if next_prim != n {
            return Err(format!("leaves cover {next_prim} of {n} primitives"));
        }
        Ok(())
    }
}
