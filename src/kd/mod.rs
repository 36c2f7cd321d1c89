//! The SAH kd-tree with 8-byte nodes: the notes' example of compact nodes
//! ("a kd-tree node fits in 8 bytes"), after Wald's thesis (2004,
//! "Realtime ray tracing and interactive global illumination", §7) for the
//! node layout and the packet traversal, Havran's thesis (2000, "Heuristic
//! ray shooting algorithms") for the front-to-back traversal with its
//! interval stack and the depth bound, and Wald and Havran 2006 ("On
//! building fast kd-trees for ray tracing, and on doing that in
//! O(N log N)") for the cost function with its empty-space bonus and the
//! "perfect splits" of primitives clipped to their voxel.
//!
//! One idea per file:
//! - [`clip`]: the box of the part of a primitive inside a voxel
//!   ([`KdClip`]): the exact clipped triangle (Sutherland–Hodgman in f64),
//!   the sphere's box cut by the voxel;
//! - [`build`]: the binned SAH build over clipped boxes, with the tight
//!   empty-space cuts and the automatic termination of Wald and Havran;
//! - [`traverse`]: one ray, front to back by the ray's direction sign on the
//!   split axis (the notes' sign order, which a kd-tree's near/far choice
//!   is), closest hit and any hit, counted or not;
//! - [`packet`]: packets of `K::LANES` rays (Wald 2001, "Interactive
//!   rendering with coherent ray tracing"), each direction octant of the
//!   packet traversed with its own lane mask, so every lane makes the
//!   scalar traversal's decisions and gets its hits bit for bit;
//! - [`check`]: the invariants, against the primitives by brute force;
//! - [`accel`]: the [`Accelerator`](crate::accel::Accelerator) wrappers,
//!   `kd-sah-{scalar|packet{K}}-{test}`.
//!
//! # Robustness, decided on purpose
//!
//! The argument is the grid's (see [`crate::grid`], "Robustness"):
//! - **Conservative insertion.** A primitive is in every leaf whose voxel,
//!   *padded* by [`KdTree::pad`] on every side, it meets (clipped exactly in
//!   f64, rounded outwards). The pad is `2^-20` of the scene's largest
//!   extent plus `16 ε` of the coordinates' magnitude: more than the
//!   rounding of a plane distance `(split − o)·(1/d)`, whose point lies
//!   within a few `ε·(|o| + |split|)` of the plane across it, for rays that
//!   start within a few scene extents of the scene.
//! - **Stopping.** Every hit found becomes the candidate and bounds the
//!   ray; the walk stops when the candidate lies at or before the end of
//!   the leaf's interval (where the next leaf would start). A closer hit,
//!   or one at the same `t` with a lower id, lies on the ray within the
//!   visited leaves' intervals, so within their padded voxels, so its
//!   primitive was tested. No hit is discarded for lying outside the leaf.
//! - **`±0` directions and rays in a split plane.** The near child is the
//!   one the direction's sign bit gives; a `±0` component makes the plane
//!   distance `±∞` (one child) or, for an origin in the plane, NaN: then
//!   both children are visited over the same interval.
//! - **Empty scenes** build one empty leaf that every ray misses; invalid
//!   rays ([`Ray::validate`](crate::ray::Ray::validate)) miss.

pub mod accel;
pub mod build;
pub mod check;
pub mod clip;
pub mod packet;
pub mod traverse;

pub use accel::{KdAccelerator, KdPacketAccelerator};
pub use build::KdParams;
pub use clip::KdClip;

use crate::aabb::Aabb;
use crate::bvh::PrimLeaves;
use crate::geometry::{Intersector, Primitive};
use glam::Vec3;

/// The most nodes (and leaf references) the 30-bit fields address.
pub const MAX_ITEMS: usize = 1 << 30;

/// The deepest tree the traversal stack holds.
pub const MAX_DEPTH: u32 = 60;

/// An 8-byte kd-tree node (Wald 2004): the low two bits of `word` are the
/// split axis (0, 1, 2) or [`KdNode::LEAF`]; its upper 30 bits are, for an
/// inner node, the index of its first child (the two children are
/// adjacent: below the plane at `child`, above it at `child + 1`), and for
/// a leaf its number of primitives. `data` holds the split plane's bits, or
/// the leaf's first entry in the leaf order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C)]
pub struct KdNode {
    word: u32,
    data: u32,
}

const _: () = assert!(std::mem::size_of::<KdNode>() == 8);

impl KdNode {
    /// The axis bits of a leaf.
    pub const LEAF: u32 = 3;

    pub fn inner(axis: usize, split: f32, first_child: u32) -> Self {
        debug_assert!(axis < 3 && (first_child as usize) < MAX_ITEMS);
        KdNode {
            word: first_child << 2 | axis as u32,
            data: split.to_bits(),
        }
    }

    pub fn leaf(first: u32, count: u32) -> Self {
        debug_assert!((count as usize) < MAX_ITEMS);
        KdNode {
            word: count << 2 | Self::LEAF,
            data: first,
        }
    }

    #[inline(always)]
    pub fn is_leaf(self) -> bool {
        self.word & 3 == Self::LEAF
    }

    /// The split axis of an inner node.
    #[inline(always)]
    pub fn axis(self) -> usize {
        (self.word & 3) as usize
    }

    #[inline(always)]
    pub fn split(self) -> f32 {
        f32::from_bits(self.data)
    }

    /// The index of the child below the plane (the one above is next).
    #[inline(always)]
    pub fn first_child(self) -> u32 {
        self.word >> 2
    }

    /// A leaf's entries in the leaf order.
    #[inline(always)]
    pub fn items(self) -> std::ops::Range<usize> {
        let first = self.data as usize;
        first..first + (self.word >> 2) as usize
    }
}

/// What a build made, for `volley stats` and the tests.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct KdStats {
    pub inner: usize,
    pub leaves: usize,
    pub empty_leaves: usize,
    /// Leaf entries (a primitive is listed in every leaf it meets).
    pub references: usize,
    pub primitives: usize,
    pub max_depth: u32,
    /// The depth the build stops at for this many primitives.
    pub depth_limit: u32,
    /// The largest leaf.
    pub max_leaf: usize,
    /// The build's cost estimate of the tree, in units of one traversal
    /// step, per ray that meets the root.
    pub sah_cost: f64,
}

impl KdStats {
    /// Leaf entries per primitive.
    pub fn duplication(&self) -> f64 {
        self.references as f64 / self.primitives.max(1) as f64
    }

    /// Primitives per non-empty leaf.
    pub fn mean_leaf(&self) -> f64 {
        self.references as f64 / (self.leaves - self.empty_leaves).max(1) as f64
    }
}

/// A kd-tree over primitives `P`, tested by `I`.
#[derive(Clone, Debug)]
pub struct KdTree<P: Primitive, I: Intersector<P>> {
    /// The root at 0, every inner node's children adjacent.
    pub nodes: Vec<KdNode>,
    /// Leaf entries: the primitives in leaf order with their input ids.
    pub leaves: PrimLeaves<P, I>,
    /// The root voxel: the primitives' box, padded.
    pub bounds: Aabb,
    /// The insertion pad per axis (see the module docs).
    pub pad: Vec3,
    pub params: KdParams,
    pub stats: KdStats,
    pub build_ms: f64,
}

impl<P: Primitive, I: Intersector<P>> KdTree<P, I> {
    /// Bytes of the nodes and the leaf entries.
    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(&self.nodes[..]) + self.leaves.bytes()
    }

    /// The insertion pad (see the module docs).
    pub fn pad(&self) -> Vec3 {
        self.pad
    }
}
