//! The tree that traversal walks, apart from what its leaves hold.
//!
//! A traversal kernel is generic over two things, as in madmann91's `bvh`
//! (v2) and obvhs: the **node layout** ([`NodeLayout`]: how a node stores its
//! box, its children and its leaf range, and in which order a ray visits
//! its children), and the **leaf test** ([`super::leaf::LeafTest`]: a value
//! that tests the items of a leaf range against a ray, with whatever
//! context it carries). The same walk serves a BVH over triangles or
//! spheres and a top-level tree whose leaves are instances of other
//! structures ([`super::instance`]).

use super::build::MAX_DEPTH;
use super::node::Node;
use super::order::{ChildOrder, binary_keys};
use crate::ray::Ray;
use std::mem::MaybeUninit;
use std::ops::Range;

/// A fixed-capacity stack of nodes still to visit, with their entry
/// distances: deep enough for the deepest tree its layout allows. Its
/// slots start uninitialized, so making one per ray costs nothing however
/// deep it is.
#[derive(Clone, Copy, Debug)]
pub struct NodeStack<const CAP: usize> {
    items: [MaybeUninit<(u32, f32)>; CAP],
    len: usize,
}

impl<const CAP: usize> Default for NodeStack<CAP> {
    #[inline(always)]
    fn default() -> Self {
        NodeStack {
            items: [MaybeUninit::uninit(); CAP],
            len: 0,
        }
    }
}

impl<const CAP: usize> NodeStack<CAP> {
    /// Pushes a node; panics past `CAP` (which the layouts' depth bounds
    /// rule out).
    #[inline(always)]
    pub fn push(&mut self, node: u32, t_entry: f32) {
        self.items[self.len].write((node, t_entry));
        self.len += 1;
    }

    #[inline(always)]
    pub fn pop(&mut self) -> Option<(u32, f32)> {
        self.len = self.len.checked_sub(1)?;
        // SAFETY: every slot below `len` was written by `push` (which is
        // the only way `len` grows), and `(u32, f32)` is `Copy`, so reading
        // it leaves the slot as valid as before.
        Some(unsafe { self.items[self.len].assume_init() })
    }
}

/// How a tree's nodes are stored and entered. The walk names what it
/// visits by a 32-bit handle, which the layout interprets: the binary
/// layout's handles are node indices (its leaves are nodes), a wide
/// layout's also encode leaf ranges (its leaves live in their parent's
/// slots).
pub trait NodeLayout: Copy + Send + Sync + 'static {
    /// The most children an inner node has (the tree's arity, `N`).
    const ARITY: usize;
    /// A stack deep enough for this layout's deepest tree: `ARITY - 1`
    /// entries per level.
    type Stack: Default;
    /// Boxes [`NodeLayout::root`] tests.
    const ROOT_BOXES: u64;
    /// Where the walk of `ray` starts, `None` when it misses the tree.
    fn root(nodes: &[Self], ray: &Ray) -> Option<u32>;
    /// The item range of the leaf `handle`, `None` for an inner node.
    fn leaf(nodes: &[Self], handle: u32) -> Option<Range<usize>>;
    /// Tests the children of inner node `handle` against `ray` within
    /// `tmax`. Returns the child to enter next, the first of the hit ones in
    /// the order `O` gives them, and pushes the other hit ones so that they
    /// pop in that order.
    fn enter<O: ChildOrder>(
        nodes: &[Self],
        handle: u32,
        ray: &Ray,
        tmax: f32,
        stack: &mut Self::Stack,
    ) -> Option<u32>;
    /// Pops the next node to visit with its entry distance.
    fn pop(stack: &mut Self::Stack) -> Option<(u32, f32)>;
}

/// The binary node: the left child is the next node, the right one is
/// `index`; the octant rank is the ray's sign bit on the split axis.
impl NodeLayout for Node {
    const ARITY: usize = 2;
    type Stack = NodeStack<MAX_DEPTH>;

    const ROOT_BOXES: u64 = 1;

    #[inline(always)]
    fn root(nodes: &[Self], ray: &Ray) -> Option<u32> {
        nodes.first()?.bounds().intersect(ray, ray.tmax)?;
        Some(0)
    }

    #[inline(always)]
    fn leaf(nodes: &[Self], handle: u32) -> Option<Range<usize>> {
        nodes[handle as usize].leaf_range()
    }

    #[inline(always)]
    fn enter<O: ChildOrder>(
        nodes: &[Self],
        handle: u32,
        ray: &Ray,
        tmax: f32,
        stack: &mut Self::Stack,
    ) -> Option<u32> {
        let index = handle as usize;
        let node = &nodes[index];
        let left = index + 1;
        let right = node.index as usize;
        let tl = nodes[left].bounds().intersect(ray, tmax);
        let tr = nodes[right].bounds().intersect(ray, tmax);
        match (tl, tr) {
            (Some(a), Some(b)) => {
                // As a 0/1 value the compiler can fold `O::before` on.
                let negative = ray.sign[node.axis()] != 0;
                let (kl, kr) = binary_keys(negative, a, b);
                let (near, far, t_far) = if O::before(kl, kr) {
                    (left, right, b)
                } else {
                    (right, left, a)
                };
                stack.push(far as u32, t_far);
                Some(near as u32)
            }
            (Some(_), None) => Some(left as u32),
            (None, Some(_)) => Some(right as u32),
            (None, None) => None,
        }
    }

    #[inline(always)]
    fn pop(stack: &mut Self::Stack) -> Option<(u32, f32)> {
        stack.pop()
    }
}
