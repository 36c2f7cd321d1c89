//! Child-visit orders, a compile-time policy of the traversal kernels.
//!
//! Every child of an inner node is tested against the ray before any is
//! entered; the policy ranks the children that were hit, the traversal
//! enters the first and pushes the others with their entry distances
//! (skipped later if those lie beyond the closest hit).
//!
//! An order sees each hit child as a [`ChildKey`]: its slot among the
//! node's children as stored, its rank in the node's order for the ray's
//! direction octant, and its entry distance. The node layout supplies the
//! octant rank ([`super::tree::NodeLayout`]). For the binary node it is the
//! Utah notes' sign order: the left child holds the primitives whose
//! centres lie below the split on the node's axis, so for a ray whose
//! direction is positive on that axis (its stored sign bit, `posneg`, is
//! 0) the left child ranks first, and for a negative one the right. That is
//! the two-child case of the octant order of wide trees, which precompute,
//! per node, a visiting order for each of the 8 octants (as Embree's BVH4/8
//! kernels and the CWBVH of Ylitie, Karras and Laine 2017 do), so the ray's
//! three sign bits pick it with no sorting at run time.

use crate::accel::spec::Order;

/// A child that the ray hit, as an order sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChildKey {
    /// Its place among the node's children as stored (0 = left).
    pub slot: u8,
    /// Its place in the node's visiting order for the ray's octant.
    pub octant_rank: u8,
    /// Where the ray enters its box.
    pub t: f32,
}

/// Which of a node's hit children is entered first.
pub trait ChildOrder: Copy + Send + Sync + Default + 'static {
    /// The order's keyword in accelerator names.
    const ORDER: Order;
    /// Its name, `ORDER`'s keyword.
    const NAME: &'static str = Self::ORDER.name();
    /// `true` when child `a` is visited before child `b` (a strict order on
    /// the children of one node: never both ways).
    fn before(a: ChildKey, b: ChildKey) -> bool;
    /// `true` when the order is the octant rank alone, ascending: the
    /// order of [`SignOrdered`], which needs no sort where a node's ranks
    /// are distinct.
    const BY_OCTANT_RANK: bool = false;
}

/// Always the lower slot (the left child) first: a static order.
#[derive(Clone, Copy, Debug, Default)]
pub struct LeftFirst;

/// The Utah notes' order, generalized: the node's order for the ray's
/// octant. On a binary node, the child on the near side of the split axis
/// first, from the ray's stored sign bit.
#[derive(Clone, Copy, Debug, Default)]
pub struct SignOrdered;

/// The reverse of [`SignOrdered`]: the far side first. The notes report it
/// as worse than either static order; kept to measure that claim.
#[derive(Clone, Copy, Debug, Default)]
pub struct ReversedSign;

/// The child with the smaller entry distance first (ties to the lower slot).
#[derive(Clone, Copy, Debug, Default)]
pub struct DistanceOrdered;

impl ChildOrder for LeftFirst {
    const ORDER: Order = Order::Left;
    #[inline(always)]
    fn before(a: ChildKey, b: ChildKey) -> bool {
        a.slot < b.slot
    }
}

impl ChildOrder for SignOrdered {
    const ORDER: Order = Order::Sign;
    const BY_OCTANT_RANK: bool = true;
    #[inline(always)]
    fn before(a: ChildKey, b: ChildKey) -> bool {
        a.octant_rank < b.octant_rank
    }
}

impl ChildOrder for ReversedSign {
    const ORDER: Order = Order::ReversedSign;
    #[inline(always)]
    fn before(a: ChildKey, b: ChildKey) -> bool {
        a.octant_rank > b.octant_rank
    }
}

impl ChildOrder for DistanceOrdered {
    const ORDER: Order = Order::Distance;
    #[inline(always)]
    fn before(a: ChildKey, b: ChildKey) -> bool {
        a.t < b.t || (a.t == b.t && a.slot < b.slot)
    }
}

/// Sorts the hit children `hits` (key and node index) into visiting order
/// under `O`: an insertion sort, the fastest for the at most 16 children of
/// a wide node. Layouts that precompute their octant orders visit children
/// in that order instead and need no sort for [`SignOrdered`].
#[inline(always)]
pub fn sort_children<O: ChildOrder>(hits: &mut [(ChildKey, u32)]) {
    for i in 1..hits.len() {
        let mut j = i;
        while j > 0 && O::before(hits[j].0, hits[j - 1].0) {
            hits.swap(j, j - 1);
            j -= 1;
        }
    }
}

/// The binary node's keys of its left and right child, hit at `t_left` and
/// `t_right` by a ray whose direction is `negative` on the split axis (its
/// sign bit is set): the near child, the left one for a positive direction,
/// ranks first.
#[inline(always)]
pub fn binary_keys(negative: bool, t_left: f32, t_right: f32) -> (ChildKey, ChildKey) {
    (
        ChildKey {
            slot: 0,
            octant_rank: negative as u8,
            t: t_left,
        },
        ChildKey {
            slot: 1,
            octant_rank: !negative as u8,
            t: t_right,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The binary decision of each order, as the notes define them.
    fn notes_left_first(order: Order, sign: u8, tl: f32, tr: f32) -> bool {
        match order {
            Order::Left => true,
            Order::Sign => sign == 0,
            Order::ReversedSign => sign != 0,
            Order::Distance => tl <= tr,
        }
    }

    fn check<O: ChildOrder>() {
        for sign in [0u8, 1] {
            for (tl, tr) in [(1.0, 2.0), (2.0, 1.0), (1.5, 1.5), (0.0, -0.0)] {
                let (l, r) = binary_keys(sign != 0, tl, tr);
                let want = notes_left_first(O::ORDER, sign, tl, tr);
                assert_eq!(O::before(l, r), want, "{} sign {sign} {tl} {tr}", O::NAME);
                assert_ne!(O::before(l, r), O::before(r, l), "strict and total on two");
                // The M-child sort on two children decides the same.
                let mut hits = [(r, 1), (l, 0)];
                sort_children::<O>(&mut hits);
                assert_eq!(hits[0].1 == 0, want, "{} sorted", O::NAME);
            }
        }
    }

    #[test]
    fn every_order_is_the_notes_order_on_two_children() {
        check::<LeftFirst>();
        check::<SignOrdered>();
        check::<ReversedSign>();
        check::<DistanceOrdered>();
    }

    #[test]
    fn the_sort_orders_many_children_by_rank_slot_or_distance() {
        let keys: Vec<(ChildKey, u32)> = (0..8u8)
            .map(|s| {
                let key = ChildKey {
                    slot: s,
                    octant_rank: (s * 5) % 8,
                    t: ((s * 3) % 8) as f32,
                };
                (key, s as u32)
            })
            .collect();
        let sorted = |f: fn(&mut [(ChildKey, u32)])| {
            let mut k = keys.clone();
            f(&mut k);
            k
        };
        let by_rank = sorted(sort_children::<SignOrdered>);
        assert!(
            by_rank
                .windows(2)
                .all(|w| w[0].0.octant_rank < w[1].0.octant_rank)
        );
        let reversed = sorted(sort_children::<ReversedSign>);
        assert!(
            reversed
                .windows(2)
                .all(|w| w[0].0.octant_rank > w[1].0.octant_rank)
        );
        let by_slot = sorted(sort_children::<LeftFirst>);
        assert!(by_slot.iter().enumerate().all(|(i, k)| k.1 == i as u32));
        let by_t = sorted(sort_children::<DistanceOrdered>);
        assert!(by_t.windows(2).all(|w| w[0].0.t <= w[1].0.t));
    }
}
