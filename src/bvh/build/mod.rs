//! BVH construction shared by every builder.
//!
//! A builder only sees primitive boxes and their centres (as in madmann91's
//! bvh v2), held as primitive references (`prim_ref::PrimRef`) that it
//! partitions in place: it decides, for a range of them, whether to make a
//! leaf or where to split. This module owns the rest: emitting nodes in
//! depth-first order (the left child right after its parent), reordering
//! primitives into leaf order, and the guarantees every builder inherits:
//! no empty node, termination on any input, and a depth of at most
//! [`MAX_DEPTH`] so traversal can use a fixed-size stack.

pub(crate) mod midpoint;
mod prim_ref;
pub(crate) mod sah;
pub(crate) mod spatial;

use super::node::{MAX_LEAF_COUNT, Node};
use crate::aabb::Aabb;
use crate::geometry::Primitive;
use prim_ref::{PrimRef, bounds_of};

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
    /// The binned SAH with spatial splits (Stich, Friedrich and Dietrich
    /// 2009, "Spatial splits in bounding volume hierarchies"): a primitive
    /// may be referenced by more than one leaf, each with its part's box.
    Sbvh,
}

impl Builder {
    pub const ALL: [Builder; 3] = [Builder::Midpoint, Builder::Sah, Builder::Sbvh];

    /// Stable short name used in accelerator names (`mid`, `sah`, `sbvh`).
    pub fn name(self) -> &'static str {
        match self {
            Builder::Midpoint => "mid",
            Builder::Sah => "sah",
            Builder::Sbvh => "sbvh",
        }
    }

    /// Whether the builder may put one primitive in more than one leaf.
    pub fn splits_primitives(self) -> bool {
        self == Builder::Sbvh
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
    /// Primitives a leaf tests in one pass (its SoA block's lanes): a
    /// leaf of `n` costs `ceil(n / leaf_block)` tests in the SAH, and so
    /// does each side of a split, as Embree's builders count their
    /// `Triangle4` blocks. 1: each primitive is a test of its own.
    pub leaf_block: usize,
}

impl Default for BuildParams {
    fn default() -> Self {
        BuildParams {
            builder: Builder::Sah,
            max_leaf_size: 4,
            sah_bins: 16,
            traversal_cost: 1.0,
            leaf_block: 1,
        }
    }
}

/// Largest leaf of a tree for packed leaves ([`BuildParams::for_packed_leaves`]).
pub const PACKED_LEAF_SIZE: usize = 16;
/// Traversal cost of a tree for packed leaves, relative to one primitive test.
pub const PACKED_TRAVERSAL_COST: f32 = 3.0;

impl BuildParams {
    /// What `count` primitives cost in a leaf: the blocks they fill.
    #[inline(always)]
    pub fn leaf_tests(&self, count: usize) -> f32 {
        // The sweep calls this twice per bin boundary: no division when
        // every primitive is a test of its own.
        if self.leaf_block <= 1 {
            count as f32
        } else {
            count.div_ceil(self.leaf_block) as f32
        }
    }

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

/// A range of primitives, in the builder's array, to make one node of.
pub(crate) struct Range<'a> {
    pub refs: &'a mut [PrimRef],
    pub bounds: Aabb,
    /// The box of the primitives' centres.
    pub centers: Aabb,
    /// The midpoint builder's cycling axis for this node.
    pub axis: usize,
}

/// The box and the centroid box of one side of a split.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Side {
    pub bounds: Aabb,
    pub centers: Aabb,
}

impl Side {
    /// The box and the centroid box of `refs`.
    fn of(refs: &[PrimRef]) -> Side {
        let (bounds, centers) = bounds_of(refs);
        Side { bounds, centers }
    }
}

/// What a builder decides for one range.
pub(crate) enum Decision {
    Leaf,
    /// Split: the first `mid` primitives (after the builder partitioned
    /// them) go left, along `axis`, which traversal uses for the child
    /// order. A builder that already knows both sides' boxes (the SAH's
    /// bins do) passes them on; otherwise they are computed.
    Split {
        mid: usize,
        axis: usize,
        sides: Option<[Side; 2]>,
    },
}

/// A binary tree over `boxes` (one per item), by `params.builder`: the
/// nodes and the item order its leaves index. Spatial splits cut an item's
/// box, as they would any primitive's ([`Primitive::split_bounds`]).
pub(crate) fn build_over_boxes(
    boxes: impl Iterator<Item = Aabb>,
    params: &BuildParams,
) -> BuiltTree {
    build_refs(refs_of(boxes), params, spatial::Boxes)
}

/// A binary tree over `prims`, by `params.builder`: the nodes and the
/// primitive order its leaves index (with repeats where spatial splits put
/// a primitive in several leaves).
pub(crate) fn build_over_prims<P: Primitive>(prims: &[P], params: &BuildParams) -> BuiltTree {
    build_refs(
        refs_of(prims.iter().map(P::bounds)),
        params,
        spatial::Prims(prims),
    )
}

fn refs_of(boxes: impl Iterator<Item = Aabb>) -> Vec<PrimRef> {
    boxes
        .enumerate()
        .map(|(i, b)| PrimRef::new(&b, i as u32))
        .collect()
}

fn build_refs(
    refs: Vec<PrimRef>,
    params: &BuildParams,
    split: impl spatial::SplitPrimitive,
) -> BuiltTree {
    match params.builder {
        Builder::Midpoint => build_tree(refs, params, midpoint::decide),
        Builder::Sah => {
            let mut bins = sah::Bins::new();
            build_tree(refs, params, |range, params| {
                sah::decide(&mut bins, range, params)
            })
        }
        Builder::Sbvh => spatial::build_spatial(refs, params, split),
    }
}

/// The builder's output: nodes in depth-first order and the primitive order.
pub(crate) struct BuiltTree {
    pub nodes: Vec<Node>,
    pub order: Vec<u32>,
}

impl BuiltTree {
    /// The tree over no primitives: no nodes.
    const EMPTY: BuiltTree = BuiltTree {
        nodes: Vec::new(),
        order: Vec::new(),
    };
}

/// Splits a range in half by count along the largest centroid axis. Used
/// when centroids coincide, when a builder cannot separate a range, and near
/// [`MAX_DEPTH`]. Always gives two non-empty halves for `len >= 2`.
pub(crate) fn median_split(refs: &mut [PrimRef], centers: &Aabb) -> Decision {
    let axis = centers.largest_axis();
    let mid = refs.len() / 2;
    refs.select_nth_unstable_by(mid, |a, b| a.center()[axis].total_cmp(&b.center()[axis]));
    Decision::Split {
        mid,
        axis,
        sides: None,
    }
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

/// What a builder makes of one range for [`emit_depth_first`]: a leaf of
/// `count` primitives from `first` in leaf order, or two child ranges
/// (left, right) with their boxes, split along `axis`.
pub(crate) enum Step<R> {
    Leaf {
        first: usize,
        count: usize,
    },
    Split {
        axis: usize,
        children: [(R, Side); 2],
    },
}

/// A range waiting on the build stack.
struct Pending<R> {
    range: R,
    side: Side,
    depth: usize,
    /// The parent whose right-child index is this node's.
    parent: Option<usize>,
}

/// Emits the nodes of a tree in depth-first order, `step` deciding each
/// range (given its box and depth), from `root` of box `side` over `n`
/// primitives. An explicit stack (no recursion, so any input size is safe)
/// takes the left child next, so it lands right after its parent, and the
/// parent's right index is patched when the right child is emitted.
fn emit_depth_first<R>(
    n: usize,
    root: R,
    side: Side,
    mut step: impl FnMut(R, &Side, usize) -> Step<R>,
) -> Vec<Node> {
    let mut nodes: Vec<Node> = Vec::with_capacity((2 * n).saturating_sub(1).max(1));
    let mut stack = vec![Pending {
        range: root,
        side,
        depth: 0,
        parent: None,
    }];
    while let Some(p) = stack.pop() {
        let me = nodes.len();
        if let Some(parent) = p.parent {
            nodes[parent].index = me as u32;
        }
        let bounds = p.side.bounds;
        match step(p.range, &p.side, p.depth) {
            Step::Split {
                axis,
                children: [(left, left_side), (right, right_side)],
            } => {
                nodes.push(Node::inner(bounds, u32::MAX, axis));
                // Right pushed first so the left child is emitted next.
                stack.push(Pending {
                    range: right,
                    side: right_side,
                    depth: p.depth + 1,
                    parent: Some(me),
                });
                stack.push(Pending {
                    range: left,
                    side: left_side,
                    depth: p.depth + 1,
                    parent: None,
                });
            }
            Step::Leaf { first, count } => {
                debug_assert!(count as u32 <= MAX_LEAF_COUNT);
                nodes.push(Node::leaf(bounds, first as u32, count as u32));
            }
        }
    }
    nodes
}

/// Whether a subtree of `count` primitives at `depth` might not finish
/// within [`MAX_DEPTH`] by the builder's splits, so that balanced median
/// splits must finish it.
fn near_depth_limit(depth: usize, count: usize, max_leaf: usize) -> bool {
    depth + median_depth(count, max_leaf) + 1 >= MAX_DEPTH
}

/// Builds the tree with `decide` choosing each split of a range of the
/// references, partitioned in place, in depth-first order
/// ([`emit_depth_first`]).
pub(crate) fn build_tree(
    mut refs: Vec<PrimRef>,
    params: &BuildParams,
    mut decide: impl FnMut(&mut Range, &BuildParams) -> Decision,
) -> BuiltTree {
    let n = refs.len();
    if n == 0 {
        return BuiltTree::EMPTY;
    }
    let max_leaf = params.max_leaf_size.max(1);
    // A range: its start, end and the midpoint builder's cycling axis.
    let nodes = emit_depth_first(
        n,
        (0, n, 0),
        Side::of(&refs),
        |(start, end, axis), side, depth| {
            let range_refs = &mut refs[start..end];
            let Side { bounds, centers } = *side;
            let count = end - start;
            let mut decision = if count == 1 {
                Decision::Leaf
            } else if near_depth_limit(depth, count, max_leaf) {
                if count <= max_leaf {
                    Decision::Leaf
                } else {
                    median_split(range_refs, &centers)
                }
            } else {
                let mut range = Range {
                    refs: range_refs,
                    bounds,
                    centers,
                    axis,
                };
                decide(&mut range, params)
            };
            if let Decision::Split { mid, .. } = decision
                && (mid == 0 || mid >= count)
            {
                // A builder must never produce an empty child; fall back rather
                // than build an empty node.
                debug_assert!(false, "builder produced an empty side");
                decision = median_split(&mut refs[start..end], &centers);
            }
            match decision {
                Decision::Split { mid, axis, sides } => {
                    let [left, right] = sides.unwrap_or_else(|| {
                        [
                            Side::of(&refs[start..start + mid]),
                            Side::of(&refs[start + mid..end]),
                        ]
                    });
                    let next_axis = (axis + 1) % 3;
                    Step::Split {
                        axis,
                        children: [
                            ((start, start + mid, next_axis), left),
                            ((start + mid, end, next_axis), right),
                        ],
                    }
                }
                Decision::Leaf => Step::Leaf {
                    first: start,
                    count,
                },
            }
        },
    );
    BuiltTree {
        nodes,
        order: refs.iter().map(PrimRef::id).collect(),
    }
}
