//! The flat BVH node: 32 bytes, 32-bit indices, depth-first order.
//!
//! Layout (asserted at compile time):
//!
//! | bytes  | field     | inner node                  | leaf                  |
//! |--------|-----------|-----------------------------|-----------------------|
//! | 0..12  | `min`     | box minimum                 | box minimum           |
//! | 12..24 | `max`     | box maximum                 | box maximum           |
//! | 24..28 | `index`   | right child's node index    | first primitive index |
//! | 28..32 | `meta`    | `axis` (count bits are 0)   | `count << 2`          |
//!
//! The left child of an inner node is always the next node (Smits 1998,
//! "Efficiency issues for ray tracing": depth-first order), so only the right
//! child's index is stored. The Utah notes' compact-node advice: 32-bit
//! indices instead of 64-bit pointers, and two nodes per 64-byte cache line.

use crate::aabb::Aabb;
use glam::Vec3;

#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct Node {
    pub min: [f32; 3],
    pub max: [f32; 3],
    /// Inner: right child. Leaf: first primitive in the BVH's primitive order.
    pub index: u32,
    /// `count << 2 | axis`: `count == 0` marks an inner node.
    pub meta: u32,
}

const _: () = assert!(std::mem::size_of::<Node>() == 32);
const _: () = assert!(std::mem::align_of::<Node>() == 32);

/// The largest primitive count one leaf can hold.
pub const MAX_LEAF_COUNT: u32 = u32::MAX >> 2;

impl Node {
    pub fn inner(bounds: Aabb, right: u32, axis: usize) -> Self {
        debug_assert!(axis < 3);
        Node {
            min: bounds.min.to_array(),
            max: bounds.max.to_array(),
            index: right,
            meta: axis as u32,
        }
    }

    pub fn leaf(bounds: Aabb, first: u32, count: u32) -> Self {
        debug_assert!(count > 0 && count <= MAX_LEAF_COUNT);
        Node {
            min: bounds.min.to_array(),
            max: bounds.max.to_array(),
            index: first,
            meta: count << 2,
        }
    }

    #[inline(always)]
    pub fn is_leaf(&self) -> bool {
        self.meta >= 4
    }

    /// Primitive count of a leaf (0 for inner nodes).
    #[inline(always)]
    pub fn count(&self) -> u32 {
        self.meta >> 2
    }

    /// The primitive range of a leaf, `None` for an inner node.
    #[inline(always)]
    pub fn leaf_range(&self) -> Option<std::ops::Range<usize>> {
        self.is_leaf().then(|| {
            let first = self.index as usize;
            first..first + self.count() as usize
        })
    }

    /// Split axis of an inner node.
    #[inline(always)]
    pub fn axis(&self) -> usize {
        (self.meta & 3) as usize
    }

    #[inline(always)]
    pub fn bounds(&self) -> Aabb {
        Aabb::new(Vec3::from_array(self.min), Vec3::from_array(self.max))
    }
}
