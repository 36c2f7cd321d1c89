//! One ray through the kd-tree, front to back (Havran 2000, the
//! recursive traversal with an explicit stack of `(node, t_entry, t_exit)`;
//! Wald 2004, §7.2).
//!
//! At an inner node the ray's distance to the split plane `t_p` (one
//! subtraction and one multiplication by the stored reciprocal) against its
//! interval `[t₀, t₁]` in the node decides: the near child alone when
//! `t_p > t₁`, the far child alone when `t_p < t₀`, else the near child over
//! `[t₀, t_p]` with the far one pushed over `[t_p, t₁]`. Near is the child
//! the ray's direction sign on the split axis enters first: the notes'
//! sign order, which in a kd-tree is exact front-to-back order. A NaN `t_p`
//! (origin in the plane, direction parallel to it) fails both tests, and
//! `min`/`max` ignore it: both children, over the same interval. The stop
//! rule and why it is exact are in the module docs of [`super`].

use super::{KdTree, MAX_DEPTH};
use crate::bvh::{LeafTest, TraversalCounters};
use crate::count::{Count, NoCount};
use crate::geometry::{Intersector, Primitive};
use crate::ray::{Hit, Ray};

/// Entries of the traversal stack: one per level at most.
const STACK: usize = MAX_DEPTH as usize + 4;

impl<P: Primitive, I: Intersector<P>> KdTree<P, I> {
    /// The ray's interval in the root voxel `[t₀, t₁]`, or `None` if it
    /// misses ([`Aabb::span`](crate::aabb::Aabb::span)).
    #[inline(always)]
    pub(super) fn root_span(&self, ray: &Ray) -> Option<(f32, f32)> {
        self.bounds.span(ray)
    }

    /// The query kernel over the leaf test `leaves` (the tree's own
    /// primitives, or another leaf test over the same leaf order).
    #[inline(always)]
    pub(crate) fn query<T: LeafTest, const ANY: bool, C: Count>(
        &self,
        leaves: &T,
        ray: &Ray,
        counter: &mut C,
    ) -> Option<Hit> {
        if ray.validate().is_err() {
            return None;
        }
        let (mut t0, mut t1) = self.root_span(ray)?;
        let pre = leaves.prepare(ray);
        let mut best = None;
        let mut tmax = ray.tmax;
        let mut stack = [(0u32, 0.0f32, 0.0f32); STACK];
        let mut sp = 0;
        let mut node = 0u32;
        let (o, inv) = (ray.origin.to_array(), ray.inv_dir.to_array());
        loop {
            let n = self.nodes[node as usize];
            counter.node();
            if !n.is_leaf() {
                let a = n.axis();
                let tp = (n.split() - o[a]) * inv[a];
                let c = n.first_child();
                let below_first = ray.sign[a] == 0;
                let (near, far) = if below_first { (c, c + 1) } else { (c + 1, c) };
                if tp > t1 {
                    node = near;
                } else if tp < t0 {
                    node = far;
                } else {
                    stack[sp] = (far, tp.max(t0), t1);
                    sp += 1;
                    node = near;
                    t1 = tp.min(t1);
                }
                continue;
            }
            let items = n.items();
            counter.prims(items.len() as u64);
            if leaves.test::<ANY>(&pre, ray, items, &mut best, &mut tmax) {
                return best;
            }
            // Done when the candidate lies before the next leaf starts.
            if tmax <= t1 {
                return best;
            }
            if sp == 0 {
                return best;
            }
            sp -= 1;
            (node, t0, t1) = stack[sp];
            // Everything left on the stack starts at or beyond this entry.
            if !(t0 <= tmax) {
                return best;
            }
        }
    }

    /// The closest hit along `ray` in `(tmin, tmax]`.
    #[inline]
    pub fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        self.query::<_, false, _>(&self.leaves, ray, &mut NoCount)
    }

    /// Whether anything is hit in `(tmin, tmax]` (occlusion / shadow rays).
    #[inline]
    pub fn any_hit(&self, ray: &Ray) -> bool {
        self.query::<_, true, _>(&self.leaves, ray, &mut NoCount)
            .is_some()
    }

    /// The closest (with `ANY`, any) hit.
    #[inline(always)]
    pub fn trace<const ANY: bool>(&self, ray: &Ray) -> Option<Hit> {
        self.query::<_, ANY, _>(&self.leaves, ray, &mut NoCount)
    }

    /// [`KdTree::closest_hit`], also counting nodes (inner and leaf) and
    /// primitive tests.
    pub fn closest_hit_counted(&self, ray: &Ray, counters: &mut TraversalCounters) -> Option<Hit> {
        self.query::<_, false, _>(&self.leaves, ray, counters)
    }
}

/// A kd-tree as an object of a two-level scene.
impl<P: Primitive, I: Intersector<P>> crate::bvh::instance::Object for KdTree<P, I> {
    fn bounds(&self) -> crate::aabb::Aabb {
        self.bounds
    }

    #[inline(always)]
    fn trace<const ANY: bool>(&self, ray: &Ray) -> Option<Hit> {
        KdTree::trace::<ANY>(self, ray)
    }

    fn trace_counted(&self, ray: &Ray) -> (Option<Hit>, u64, u64) {
        let mut c = TraversalCounters::default();
        let h = self.closest_hit_counted(ray, &mut c);
        (h, c.nodes, c.prims)
    }
}
