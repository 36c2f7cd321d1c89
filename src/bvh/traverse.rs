//! Scalar traversal: closest hit and any hit of one ray, over any node
//! layout and any leaf test, the child order a compile-time policy and the
//! query kind a const parameter, so each combination compiles to its own
//! straight-line kernel.

use super::Bvh;
use super::leaf::LeafTest;
use super::order::ChildOrder;
use super::tree::NodeLayout;
use crate::count::{Count, NoCount};
use crate::geometry::Intersector;
use crate::geometry::Primitive;
use crate::ray::{Hit, Ray};

/// Counters one traversal can fill (used by stats, off in the fast path).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraversalCounters {
    pub nodes: u64,
    pub boxes: u64,
    pub prims: u64,
}

impl Count for TraversalCounters {
    #[inline(always)]
    fn node(&mut self) {
        self.nodes += 1;
    }
    #[inline(always)]
    fn boxes(&mut self, n: u64) {
        self.boxes += n;
    }
    #[inline(always)]
    fn prims(&mut self, n: u64) {
        self.prims += n;
    }
}

/// Walks the subtree of the handle `start`, whose box the ray is known to hit,
/// testing leaves with `leaves` and improving on `best` (the closest hit
/// so far, which bounds the ray). `ANY` returns at the first hit found.
#[inline(always)]
pub(crate) fn walk<N: NodeLayout, T: LeafTest, O: ChildOrder, const ANY: bool, C: Count>(
    nodes: &[N],
    leaves: &T,
    ray: &Ray,
    pre: &T::Prepared,
    start: u32,
    mut best: Option<Hit>,
    counter: &mut C,
) -> Option<Hit> {
    let mut tmax = best.map_or(ray.tmax, |h| h.t);
    // Nodes still to visit, with their entry distances.
    let mut stack = N::Stack::default();
    let mut current = start;
    loop {
        counter.node();
        if let Some(items) = N::leaf(nodes, current) {
            counter.prims(items.len() as u64);
            if leaves.test::<ANY>(pre, ray, items, &mut best, &mut tmax) {
                return best;
            }
        } else {
            counter.boxes(N::ARITY as u64);
            if let Some(next) = N::enter::<O>(nodes, current, ray, tmax, &mut stack) {
                current = next;
                continue;
            }
        }
        // Pop the next node, culling those that start behind the closest hit.
        loop {
            let Some((n, t_entry)) = N::pop(&mut stack) else {
                return best;
            };
            // Padded like the box test, so tied primitives are never culled.
            if t_entry <= tmax * crate::aabb::FAR_SCALE {
                current = n;
                break;
            }
        }
    }
}

/// The closest (or with `ANY`, any) hit of `ray` in the tree `nodes` with
/// leaves `leaves`: the root's box first, then [`walk`]. Invalid rays (NaN
/// or infinite origin or direction, zero direction, empty or NaN interval)
/// get the defined result "no hit".
#[inline(always)]
pub(crate) fn traverse<N: NodeLayout, T: LeafTest, O: ChildOrder, const ANY: bool, C: Count>(
    nodes: &[N],
    leaves: &T,
    ray: &Ray,
    counter: &mut C,
) -> Option<Hit> {
    if ray.validate().is_err() {
        return None;
    }
    let root = N::root(nodes, ray)?;
    counter.boxes(N::ROOT_BOXES);
    walk::<N, T, O, ANY, C>(
        nodes,
        leaves,
        ray,
        &leaves.prepare(ray),
        root,
        None,
        counter,
    )
}

impl<P: Primitive, I: Intersector<P>> Bvh<P, I> {
    /// The closest hit along `ray` in `(tmin, tmax]`, children visited in order `O`.
    #[inline]
    pub fn closest_hit<O: ChildOrder>(&self, ray: &Ray) -> Option<Hit> {
        traverse::<_, _, O, false, _>(&self.nodes, &self.leaves, ray, &mut NoCount)
    }

    /// Whether anything is hit in `(tmin, tmax]` (occlusion / shadow rays).
    #[inline]
    pub fn any_hit<O: ChildOrder>(&self, ray: &Ray) -> bool {
        traverse::<_, _, O, true, _>(&self.nodes, &self.leaves, ray, &mut NoCount).is_some()
    }

    /// [`Bvh::closest_hit`], also counting the work done.
    pub fn closest_hit_counted<O: ChildOrder>(
        &self,
        ray: &Ray,
        counters: &mut TraversalCounters,
    ) -> Option<Hit> {
        traverse::<_, _, O, false, _>(&self.nodes, &self.leaves, ray, counters)
    }
}
