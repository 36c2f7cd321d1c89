//! The wide node: `N = K::LANES` children whose boxes are stored in SoA
//! form, so that one ray tests all of them in one pass of the Williams et
//! al. 2005 slab test, its near and far planes picked by the ray's stored
//! sign bits.
//!
//! Layout (asserted at compile time: 32 bytes per child, as the binary
//! node):
//!
//! | field    | what                                                         |
//! |----------|--------------------------------------------------------------|
//! | `planes` | `planes[0][a]`: the children's minima on axis `a`, one lane each; `planes[1][a]` their maxima |
//! | `child`  | per slot, a [`Handle`]: an inner node's index, a leaf's range, or empty |
//! | `ranks`  | per ray-direction octant, each slot's place in the visiting order (4 bits a slot) |
//!
//! An empty slot has the inverted box `[+inf, -inf]`, which no ray with a
//! finite origin hits, so the kernel needs no mask of valid slots.

use crate::aabb::{Aabb, FAR_SCALE};
use crate::bvh::build::MAX_DEPTH;
use crate::bvh::order::{ChildKey, ChildOrder, sort_children};
use crate::bvh::tree::NodeStack;
use crate::ray::Ray;
use crate::simd::{Lanes, Mask};
use std::ops::Range;
use wide::{f32x4, f32x8, f32x16};

/// A reference to what a slot holds, in 32 bits: an inner node's index
/// (bit 31 clear), a leaf (bit 31 set; bits 4..31 the first primitive,
/// bits 0..4 the count less one), or [`Handle::EMPTY`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Handle(pub u32);

impl Handle {
    const LEAF: u32 = 1 << 31;
    /// No child: the slot's box is inverted and never hit.
    pub const EMPTY: Handle = Handle(u32::MAX);
    /// The most primitives a wide leaf holds.
    pub const MAX_LEAF: usize = 16;
    /// Leaves start below this primitive index (27 bits).
    pub const MAX_FIRST: usize = 1 << 27;

    pub fn node(index: usize) -> Handle {
        debug_assert!(index < Self::LEAF as usize);
        Handle(index as u32)
    }

    /// The leaf of primitives `first..first + count`, `1 <= count <= 16`,
    /// `first < MAX_FIRST` (the collapse checks both).
    pub fn leaf(first: usize, count: usize) -> Handle {
        debug_assert!((1..=Self::MAX_LEAF).contains(&count) && first < Self::MAX_FIRST);
        Handle(Self::LEAF | (first as u32) << 4 | (count as u32 - 1))
    }

    /// The primitive range of a leaf, `None` for an inner node.
    #[inline(always)]
    pub fn leaf_range(self) -> Option<Range<usize>> {
        (self.0 & Self::LEAF != 0).then(|| {
            let first = ((self.0 & !Self::LEAF) >> 4) as usize;
            first..first + (self.0 & 15) as usize + 1
        })
    }
}

/// Per octant, the visiting rank of every slot, 4 bits each: `u16`, `u32`
/// or `u64` for 4, 8 or 16 slots.
pub trait RankWord: Copy + Send + Sync + PartialEq + std::fmt::Debug + 'static {
    const ZERO: Self;
    /// The word with `rank` written in `slot`'s nibble (which must be 0).
    fn with(self, slot: usize, rank: usize) -> Self;
    fn rank(self, slot: usize) -> usize;
}

macro_rules! rank_word {
    ($($t:ty),*) => {$(
        impl RankWord for $t {
            const ZERO: Self = 0;
            #[inline(always)]
            fn with(self, slot: usize, rank: usize) -> Self {
                self | (rank as $t) << (4 * slot)
            }
            #[inline(always)]
            fn rank(self, slot: usize) -> usize {
                ((self >> (4 * slot)) & 15) as usize
            }
        }
    )*};
}
rank_word!(u16, u32, u64);

/// A lane width that is also a node arity: its rank word and a stack deep
/// enough for its deepest tree.
pub trait WideLanes: Lanes {
    type Ranks: RankWord;
    /// `ARITY - 1` entries per level of the deepest tree, and one spare.
    type Stack: Default + WideStack;
    /// The lanes of the triangle blocks under nodes of this arity: the
    /// arity, but 8 under 16-wide nodes, whose leaves average about four
    /// triangles and would leave most of 16 lanes empty (papers.md, "SoA
    /// triangle blocks").
    type BlockLanes: Lanes;
}

/// What a wide walk asks of its stack.
pub trait WideStack {
    fn push(&mut self, handle: u32, t_entry: f32);
    fn pop(&mut self) -> Option<(u32, f32)>;
}

impl<const CAP: usize> WideStack for NodeStack<CAP> {
    #[inline(always)]
    fn push(&mut self, handle: u32, t_entry: f32) {
        NodeStack::push(self, handle, t_entry)
    }
    #[inline(always)]
    fn pop(&mut self) -> Option<(u32, f32)> {
        NodeStack::pop(self)
    }
}

impl WideLanes for f32x4 {
    type Ranks = u16;
    type Stack = NodeStack<{ 3 * MAX_DEPTH + 1 }>;
    type BlockLanes = f32x4;
}
impl WideLanes for f32x8 {
    type Ranks = u32;
    type Stack = NodeStack<{ 7 * MAX_DEPTH + 1 }>;
    type BlockLanes = f32x8;
}
impl WideLanes for f32x16 {
    type Ranks = u64;
    type Stack = NodeStack<{ 15 * MAX_DEPTH + 1 }>;
    type BlockLanes = f32x8;
}

/// A node of `K::LANES` children.
/// Aligned to a cache line: a node is a whole number of lines (asserted
/// below), so one starting off a line boundary would touch one line more.
#[repr(C, align(64))]
pub struct WideNode<K: WideLanes> {
    /// `[minima, maxima]`, per axis one register of the children's planes.
    pub planes: [[K; 3]; 2],
    /// Per slot, a [`Handle`].
    pub child: K::Ids,
    /// Per octant (`sign[0] | sign[1] << 1 | sign[2] << 2` of the ray), each
    /// slot's rank in the visiting order.
    pub ranks: [K::Ranks; 8],
}

impl<K: WideLanes> Clone for WideNode<K> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<K: WideLanes> Copy for WideNode<K> {}

const _: () = assert!(std::mem::size_of::<WideNode<f32x4>>() == 4 * 32);
const _: () = assert!(std::mem::size_of::<WideNode<f32x8>>() == 8 * 32);
const _: () = assert!(std::mem::size_of::<WideNode<f32x16>>() == 16 * 32);

impl<K: WideLanes> WideNode<K> {
    /// A node whose slots are all empty.
    pub fn empty() -> Self {
        WideNode {
            planes: [
                [K::splat(f32::INFINITY); 3],
                [K::splat(f32::NEG_INFINITY); 3],
            ],
            child: K::ids_splat(Handle::EMPTY.0),
            ranks: [K::Ranks::ZERO; 8],
        }
    }

    /// Fills `slot` with a child of box `bounds`.
    pub fn set(&mut self, slot: usize, bounds: &Aabb, handle: Handle) {
        for a in 0..3 {
            self.planes[0][a].set_lane(slot, bounds.min[a]);
            self.planes[1][a].set_lane(slot, bounds.max[a]);
        }
        K::ids_set_lane(&mut self.child, slot, handle.0);
    }

    pub fn handle(&self, slot: usize) -> Handle {
        Handle(K::ids_lane(self.child, slot))
    }

    /// The box of `slot` (inverted for an empty slot).
    pub fn slot_bounds(&self, slot: usize) -> Aabb {
        let p = |side: usize| {
            glam::Vec3::from_array(std::array::from_fn(|a| self.planes[side][a].lane(slot)))
        };
        Aabb::new(p(0), p(1))
    }

    /// The occupied slots, in slot order.
    pub fn slots(&self) -> impl Iterator<Item = usize> + '_ {
        (0..K::LANES).filter(|&s| self.handle(s) != Handle::EMPTY)
    }

    /// The entry distances of all slots along `ray` within `(tmin, tmax]`
    /// and the mask of those it hits: per lane, the computation of
    /// [`Aabb::intersect`], bit for bit.
    #[inline(always)]
    pub fn intersect(&self, ray: &Ray, tmax: f32) -> (K, u32) {
        slab_test(|a, side| self.planes[side][a], ray, tmax)
    }
}

/// The Williams et al. 2005 slab test of `K::LANES` boxes against one ray,
/// `plane(a, side)` giving the boxes' minima (`side` 0) or maxima (1) on
/// axis `a`: the entry distances and the mask of the boxes hit within
/// `(tmin, tmax]`. Each lane computes what [`Aabb::intersect`] computes,
/// bit for bit (NaN plane distances, `0 · ∞`, drop out of the max and min
/// as there).
#[inline(always)]
pub fn slab_test<K: Lanes>(plane: impl Fn(usize, usize) -> K, ray: &Ray, tmax: f32) -> (K, u32) {
    let s = ray.sign.map(usize::from);
    let o = ray.origin;
    let inv = ray.inv_dir;
    let slab = |a: usize, side: usize| (plane(a, side) - K::splat(o[a])) * K::splat(inv[a]);
    // `x.fast_max(acc)` is `acc` where `x` is NaN, as `f32::max` drops it.
    let near =
        slab(2, s[2]).fast_max(slab(1, s[1]).fast_max(slab(0, s[0]).fast_max(K::splat(ray.tmin))));
    let far = slab(2, 1 - s[2])
        .fast_min(slab(1, 1 - s[1]).fast_min(slab(0, 1 - s[0]).fast_min(K::splat(tmax))))
        * K::splat(FAR_SCALE);
    (near, near.le(far).bits())
}

/// Enters the children a ray hits (`hits`, entry distances `near`) of a
/// node whose slots hold `child` and whose octant ranks are `ranks`:
/// returns the first in the order `O`, and pushes the others so that they
/// pop in that order. Shared by every wide node format.
#[inline(always)]
pub fn enter_hit_children<O: ChildOrder, K: WideLanes>(
    near: K,
    mut hits: u32,
    child: K::Ids,
    ranks: K::Ranks,
    stack: &mut K::Stack,
) -> Option<u32> {
    if hits == 0 {
        return None;
    }
    let first = hits.trailing_zeros() as usize;
    if hits & (hits - 1) == 0 {
        return Some(K::ids_lane(child, first));
    }
    if O::BY_OCTANT_RANK {
        return enter_by_rank::<K>(near, hits, child, ranks, stack);
    }
    let mut keys = [(
        ChildKey {
            slot: 0,
            octant_rank: 0,
            t: 0.0,
        },
        0u32,
    ); 16];
    let mut n = 0;
    while hits != 0 {
        let slot = hits.trailing_zeros() as usize;
        hits &= hits - 1;
        let key = ChildKey {
            slot: slot as u8,
            octant_rank: ranks.rank(slot) as u8,
            t: near.lane(slot),
        };
        keys[n] = (key, K::ids_lane(child, slot));
        n += 1;
    }
    sort_children::<O>(&mut keys[..n]);
    for &(key, child) in keys[1..n].iter().rev() {
        stack.push(child, key.t);
    }
    Some(keys[0].1)
}

/// [`enter_hit_children`] for the octant-rank order
/// ([`crate::bvh::SignOrdered`]), `hits` holding at least two children:
/// each hit child is filed under its rank, so the hit ranks read in order
/// from a bit mask and no sort runs. A node's ranks for an octant are a
/// permutation of its occupied slots (`WideBvh::check_invariants` holds
/// the collapse to it), and an empty slot is never hit.
#[inline(always)]
fn enter_by_rank<K: WideLanes>(
    near: K,
    mut hits: u32,
    child: K::Ids,
    ranks: K::Ranks,
    stack: &mut K::Stack,
) -> Option<u32> {
    let mut by_rank = 0u32;
    let mut slot_of = [0u8; 16];
    while hits != 0 {
        let slot = hits.trailing_zeros() as usize;
        hits &= hits - 1;
        let rank = ranks.rank(slot);
        debug_assert!(by_rank & 1 << rank == 0, "two children of one rank");
        by_rank |= 1 << rank;
        slot_of[rank] = slot as u8;
    }
    let first = slot_of[by_rank.trailing_zeros() as usize] as usize;
    by_rank &= by_rank - 1;
    // The last in order is pushed first, so that they pop in order.
    while by_rank != 0 {
        let rank = 31 - by_rank.leading_zeros() as usize;
        by_rank ^= 1 << rank;
        let slot = slot_of[rank] as usize;
        stack.push(K::ids_lane(child, slot), near.lane(slot));
    }
    Some(K::ids_lane(child, first))
}

/// The octant of a ray's direction: its three sign bits.
#[inline(always)]
pub fn octant(ray: &Ray) -> usize {
    (ray.sign[0] | ray.sign[1] << 1 | ray.sign[2] << 2) as usize
}

/// A wide node format as a traversal layout: handles name nodes and
/// leaves, the root is node 0 (its children tested when it is entered), and
/// the hit children are ranked by the order `O` from their slot, their
/// precomputed rank for the ray's octant and their entry distance. The
/// format gives `intersect`, `child` and `ranks`; every wide format shares
/// the rest.
macro_rules! wide_node_layout {
    ($node:ident, $lanes:ident) => {
        impl<K: $lanes> $crate::bvh::tree::NodeLayout for $node<K> {
            const ARITY: usize = K::LANES;
            type Stack = K::Stack;

            const ROOT_BOXES: u64 = 0;

            #[inline(always)]
            fn root(nodes: &[Self], _: &$crate::ray::Ray) -> Option<u32> {
                (!nodes.is_empty()).then_some(0)
            }

            #[inline(always)]
            fn leaf(_: &[Self], handle: u32) -> Option<std::ops::Range<usize>> {
                $crate::bvh::wide::Handle(handle).leaf_range()
            }

            #[inline(always)]
            fn enter<O: $crate::bvh::order::ChildOrder>(
                nodes: &[Self],
                handle: u32,
                ray: &$crate::ray::Ray,
                tmax: f32,
                stack: &mut Self::Stack,
            ) -> Option<u32> {
                use $crate::bvh::wide::node::{enter_hit_children, octant};
                let node = &nodes[handle as usize];
                let (near, hits) = node.intersect(ray, tmax);
                enter_hit_children::<O, K>(near, hits, node.child, node.ranks[octant(ray)], stack)
            }

            #[inline(always)]
            fn pop(stack: &mut Self::Stack) -> Option<(u32, f32)> {
                $crate::bvh::wide::node::WideStack::pop(stack)
            }
        }
    };
}
pub(crate) use wide_node_layout;

wide_node_layout!(WideNode, WideLanes);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::SignOrdered;
    use wide::{f32x8, u32x8};

    /// Without a sort, the sign order's path enters the hit child of the
    /// lowest rank and stacks the others to pop in rank order, each with
    /// its entry distance, for random rank permutations and hit masks.
    #[test]
    fn the_rank_path_enters_and_stacks_children_in_rank_order() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for _ in 0..5000 {
            let occupied = 2 + (next() % 7) as usize;
            let mut rank_of: Vec<usize> = (0..occupied).collect();
            for i in (1..occupied).rev() {
                rank_of.swap(i, (next() % (i as u64 + 1)) as usize);
            }
            let ranks = (0..occupied).fold(0u32, |w, s| w.with(s, rank_of[s]));
            let hits = next() as u32 & ((1 << occupied) - 1);
            let near = f32x8::from(std::array::from_fn::<f32, 8, _>(|i| i as f32 * 0.5));
            let child = u32x8::from(std::array::from_fn::<u32, 8, _>(|i| 100 + i as u32));
            let mut stack = <f32x8 as WideLanes>::Stack::default();
            let first =
                enter_hit_children::<SignOrdered, f32x8>(near, hits, child, ranks, &mut stack);
            let mut got: Vec<u32> = first.into_iter().collect();
            while let Some((c, t)) = WideStack::pop(&mut stack) {
                assert_eq!(t, (c - 100) as f32 * 0.5, "child {c}'s entry distance");
                got.push(c);
            }
            let mut want: Vec<usize> = (0..occupied).filter(|s| hits >> s & 1 == 1).collect();
            want.sort_by_key(|&s| rank_of[s]);
            let want: Vec<u32> = want.iter().map(|&s| 100 + s as u32).collect();
            assert_eq!(got, want, "ranks {rank_of:?}, hits {hits:#b}");
        }
    }
}
