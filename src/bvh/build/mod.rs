//! BVH construction shared by every builder.
//!
//! A builder only sees primitive boxes and their centres (as in madmann91's
//! bvh v2): it decides, for a range of primitive indices, whether to make a
//! leaf or where to split. This module owns the rest: emitting nodes in
//! depth-first order (the left child right after its parent), reordering
//! primitives into leaf order, and the guarantees every builder inherits:
//! no empty node, termination on any input, and a depth of at most
//! [`MAX_DEPTH`] so traversal can use a fixed-size stack.

pub(crate) mod midpoint;
pub(crate) mod sah;

use super::node::{MAX_LEAF_COUNT, Node};
use crate::aabb::Aabb;
use glam::Vec3;

/// The deepest a built tree can be (root at depth 0). Traversal stacks have
/// this many entries. A builder whose splits would need more is overridden
/// by median splits near the limit; see [`build_tree`].
pub const MAX_DEPTH: usize = 64;

/// Which builder makes the tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Builder {
    /// The Utah notes' builder: split at the midpoint of the node's box on
    /// an axis cycling x → y → z, partitioning in place like `qsplit`.
    Midpoint,
    /// Binned surface-area heuristic (Wald 2007, "On fast construction of
    /// SAH-based bounding volume hierarchies").
    Sah,
}

impl Builder {
    pub const ALL: [Builder; 2] = [Builder::Midpoint, Builder::Sah];

    /// Stable short name used in accelerator names (`mid`, `sah`).
    pub fn name(self) -> &'static str {
        match self {
            Builder::Midpoint => "mid",
            Builder::Sah => "sah",
        }
    }

    pub fn from_name(s: &str) -> Option<Builder> {
        Self::ALL.into_iter().find(|b| b.name() == s)
    }
}

/// Build parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BuildParams {
    pub builder: Builder,
    /// Largest number of primitives in one leaf (at least 1). The midpoint
    /// builder makes every range this small a leaf; the SAH builder may split
    /// it further when that is cheaper. With 1, the midpoint builder is the
    /// notes' builder exactly (one surface per leaf).
    pub max_leaf_size: usize,
    /// Number of bins per axis of the SAH builder.
    pub sah_bins: usize,
    /// Cost of one node traversal step relative to one primitive test.
    pub traversal_cost: f32,
}

impl Default for BuildParams {
    fn default() -> Self {
        BuildParams {
            builder: Builder::Sah,
            max_leaf_size: 4,
            sah_bins: 16,
            traversal_cost: 1.0,
        }
    }
}

/// Largest leaf of a tree for packed leaves ([`BuildParams::for_packed_leaves`]).
pub const PACKED_LEAF_SIZE: usize = 16;
/// Traversal cost of a tree for packed leaves, relative to one primitive test.
pub const PACKED_TRAVERSAL_COST: f32 = 3.0;

impl BuildParams {
    /// These parameters with larger leaves for packets whose leaves test
    /// packed lanes (`PacketOptions::packed_leaves`): leaves of up to
    /// [`PACKED_LEAF_SIZE`] primitives and a traversal cost of
    /// [`PACKED_TRAVERSAL_COST`] primitive tests. Packing lanes at a leaf
    /// makes its primitive tests cheaper per lane, so the SAH should buy
    /// fewer, larger leaves; larger leaf boxes also gather more of a chunk's
    /// lanes (papers.md, "Packed leaves").
    pub fn for_packed_leaves(self) -> Self {
        BuildParams {
            max_leaf_size: PACKED_LEAF_SIZE,
            traversal_cost: PACKED_TRAVERSAL_COST,
            ..self
        }
    }

    pub fn with_builder(builder: Builder) -> Self {
        BuildParams {
            builder,
            ..Self::default()
        }
    }
}

/// A range of primitives, in the builder's index array, to make one node of.
pub(crate) struct Range<'a> {
    pub indices: &'a mut [u32],
    pub bounds: Aabb,
    /// The midpoint builder's cycling axis for this node.
    pub axis: usize,
}

/// What a builder decides for one range.
pub(crate) enum Decision {
    Leaf,
    /// Split: the first `mid` indices (after the builder partitioned them)
    /// go left, along `axis`, which traversal uses for the child order.
    Split {
        mid: usize,
        axis: usize,
    },
}

/// The input a builder sees: one box and one centre per primitive.
pub(crate) struct BuildInput<'a> {
    pub boxes: &'a [Aabb],
    pub centers: &'a [Vec3],
    pub params: &'a BuildParams,
}

/// A binary tree over `boxes` (one per item), by `params.builder`: the
/// nodes and the item order its leaves index.
pub(crate) fn build_over_boxes(boxes: &[Aabb], params: &BuildParams) -> BuiltTree {
    let centers: Vec<Vec3> = boxes.iter().map(|b| b.center()).collect();
    let input = BuildInput {
        boxes,
        centers: &centers,
        params,
    };
    match params.builder {
        Builder::Midpoint => build_tree(&input, midpoint::decide),
        Builder::Sah => build_tree(&input, sah::decide),
    }
}

/// The builder's output: nodes in depth-first order and the primitive order.
pub(crate) struct BuiltTree {
    pub nodes: Vec<Node>,
    pub order: Vec<u32>,
}

fn bounds_of(indices: &[u32], boxes: &[Aabb]) -> Aabb {
    indices
        .iter()
        .fold(Aabb::EMPTY, |b, &i| b.union(&boxes[i as usize]))
}

/// Centroid bounds of a range.
pub(crate) fn center_bounds(indices: &[u32], centers: &[Vec3]) -> Aabb {
    let mut b = Aabb::EMPTY;
    for &i in indices {
        b.grow(centers[i as usize]);
    }
    b
}

/// Splits a range in half by count along the largest centroid axis. Used
/// when centroids coincide, when a builder cannot separate a range, and near
/// [`MAX_DEPTH`]. Always gives two non-empty halves for `len >= 2`.
pub(crate) fn median_split(indices: &mut [u32], centers: &[Vec3]) -> Decision {
    let axis = center_bounds(indices, centers).largest_axis();
    let mid = indices.len() / 2;
    indices.select_nth_unstable_by(mid, |&a, &b| {
        centers[a as usize][axis].total_cmp(&centers[b as usize][axis])
    });
    Decision::Split { mid, axis }
}

/// The number of levels a median-split subtree of `count` primitives needs.
fn median_depth(count: usize, max_leaf: usize) -> usize {
    let mut levels = 0;
    let mut n = count;
    while n > max_leaf {
        n = n.div_ceil(2);
        levels += 1;
    }
    levels
}

/// Builds the tree with `decide` choosing each split. Depth-first order is
/// produced by an explicit stack (no recursion, so any input size is safe):
/// the left child is always taken next, so it lands right after its parent,
/// and the parent's right index is patched when the right child is emitted.
pub(crate) fn build_tree(
    input: &BuildInput,
    mut decide: impl FnMut(&mut Range, &BuildInput) -> Decision,
) -> BuiltTree {
    let n = input.boxes.len();
    let mut order: Vec<u32> = (0..n as u32).collect();
    let mut nodes: Vec<Node> = Vec::with_capacity((2 * n).saturating_sub(1).max(1));
    if n == 0 {
        return BuiltTree { nodes, order };
    }
    let max_leaf = input.params.max_leaf_size.max(1);

    // (start, end, depth, cycling axis, parent node to patch with our index).
    let mut stack: Vec<(usize, usize, usize, usize, Option<usize>)> = vec![(0, n, 0, 0, None)];
    while let Some((start, end, depth, axis, parent)) = stack.pop() {
        let me = nodes.len();
        if let Some(p) = parent {
            nodes[p].index = me as u32;
        }
        let indices = &mut order[start..end];
        let bounds = bounds_of(indices, input.boxes);
        let count = end - start;
        // Guard the depth: if the builder's splits might not finish within
        // MAX_DEPTH, finish this subtree with balanced median splits.
        let near_limit = depth + median_depth(count, max_leaf) + 1 >= MAX_DEPTH;
        let decision = if count == 1 {
            Decision::Leaf
        } else if near_limit {
            if count <= max_leaf {
                Decision::Leaf
            } else {
                median_split(indices, input.centers)
            }
        } else {
            let mut range = Range {
                indices,
                bounds,
                axis,
            };
            decide(&mut range, input)
        };
        match decision {
            Decision::Split {
                mid,
                axis: split_axis,
            } if mid > 0 && mid < count => {
                nodes.push(Node::inner(bounds, u32::MAX, split_axis));
                let next_axis = (split_axis + 1) % 3;
                // Right pushed first so the left child is emitted next.
                stack.push((start + mid, end, depth + 1, next_axis, Some(me)));
                stack.push((start, start + mid, depth + 1, next_axis, None));
            }
            Decision::Split { .. } => {
                // A builder must never produce an empty child; treat as a
                // bug-proof fallback rather than build an empty node.
                debug_assert!(false, "builder produced an empty side");
                let Decision::Split { mid, axis } = median_split(indices, input.centers) else {
                    unreachable!()
                };
                nodes.push(Node::inner(bounds, u32::MAX, axis));
                stack.push((start + mid, end, depth + 1, (axis + 1) % 3, Some(me)));
                stack.push((start, start + mid, depth + 1, (axis + 1) % 3, None));
            }
            Decision::Leaf => {
                debug_assert!(count as u32 <= MAX_LEAF_COUNT);
                nodes.push(Node::leaf(bounds, start as u32, count as u32));
            }
        }
    }
    BuiltTree { nodes, order }
}
