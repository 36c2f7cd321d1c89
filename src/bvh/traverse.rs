//! Scalar BVH traversal: closest hit and any hit, child order as a
//! compile-time policy, the query kind as a const parameter so each
//! combination compiles to its own straight-line kernel.

use super::Bvh;
use super::build::MAX_DEPTH;
use super::order::ChildOrder;
use crate::geometry::{Intersector, Primitive};
use crate::ray::{Hit, Ray};

/// Counters one traversal can fill (used by stats, off in the fast path).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraversalCounters {
    pub nodes: u64,
    pub boxes: u64,
    pub prims: u64,
}

pub(crate) trait Counter {
    fn node(&mut self) {}
    fn boxes(&mut self, _n: u64) {}
    fn prims(&mut self, _n: u64) {}
}

/// Counting compiled out.
pub(crate) struct NoCount;
impl Counter for NoCount {}

impl Counter for TraversalCounters {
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

impl<P: Primitive, I: Intersector<P>> Bvh<P, I> {
    /// The traversal kernel. `ANY_HIT` returns at the first hit found.
    #[inline(always)]
    pub(crate) fn traverse<O: ChildOrder, const ANY_HIT: bool, C: Counter>(
        &self,
        ray: &Ray,
        counter: &mut C,
    ) -> Option<Hit> {
        let root = self.nodes.first()?;
        // Invalid rays (NaN or infinite origin or direction, zero direction,
        // empty or NaN interval) get the defined result "no hit".
        if ray.validate().is_err() {
            return None;
        }
        root.bounds().intersect(ray, ray.tmax)?;
        counter.boxes(1);
        self.walk::<O, ANY_HIT, C>(ray, &I::prepare(ray), 0, None, counter)
    }

    /// Walks the subtree of node `start`, whose box the ray is known to hit,
    /// improving on `best` (the closest hit so far, which bounds the ray).
    #[inline(always)]
    pub(crate) fn walk<O: ChildOrder, const ANY_HIT: bool, C: Counter>(
        &self,
        ray: &Ray,
        pre: &I::Prepared,
        start: usize,
        mut best: Option<Hit>,
        counter: &mut C,
    ) -> Option<Hit> {
        let nodes = &self.nodes[..];
        let mut tmax = best.map_or(ray.tmax, |h| h.t);
        // Far children still to visit, with their entry distances.
        let mut stack = [(0u32, 0.0f32); MAX_DEPTH];
        let mut sp = 0usize;
        let mut current = start;
        loop {
            let node = &nodes[current];
            counter.node();
            if node.is_leaf() {
                let first = node.index as usize;
                let count = node.count() as usize;
                counter.prims(count as u64);
                for i in first..first + count {
                    if let Some(h) = I::intersect(pre, &self.prims[i], ray, tmax) {
                        let hit = h.of(self.prim_ids[i]);
                        if ANY_HIT {
                            return Some(hit);
                        }
                        if best.is_none_or(|b| hit.closer_than(&b)) {
                            best = Some(hit);
                            tmax = hit.t;
                        }
                    }
                }
            } else {
                // Test both children; enter the one the policy picks, push the other.
                let left = current + 1;
                let right = node.index as usize;
                counter.boxes(2);
                let tl = nodes[left].bounds().intersect(ray, tmax);
                let tr = nodes[right].bounds().intersect(ray, tmax);
                match (tl, tr) {
                    (Some(a), Some(b)) => {
                        let (near, far, t_far) = if O::left_first(ray, node.axis(), a, b) {
                            (left, right, b)
                        } else {
                            (right, left, a)
                        };
                        stack[sp] = (far as u32, t_far);
                        sp += 1;
                        current = near;
                        continue;
                    }
                    (Some(_), None) => {
                        current = left;
                        continue;
                    }
                    (None, Some(_)) => {
                        current = right;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            // Pop the next node, culling those that start behind the closest hit.
            loop {
                if sp == 0 {
                    return best;
                }
                sp -= 1;
                let (n, t_entry) = stack[sp];
                // Padded like the box test, so tied primitives are never culled.
                if t_entry <= tmax * crate::aabb::FAR_SCALE {
                    current = n as usize;
                    break;
                }
            }
        }
    }

    /// The closest hit along `ray` in `(tmin, tmax]`, children visited in order `O`.
    #[inline]
    pub fn closest_hit<O: ChildOrder>(&self, ray: &Ray) -> Option<Hit> {
        self.traverse::<O, false, NoCount>(ray, &mut NoCount)
    }

    /// Whether anything is hit in `(tmin, tmax]` (occlusion / shadow rays).
    #[inline]
    pub fn any_hit<O: ChildOrder>(&self, ray: &Ray) -> bool {
        self.traverse::<O, true, NoCount>(ray, &mut NoCount)
            .is_some()
    }

    /// [`Bvh::closest_hit`], also counting the work done.
    pub fn closest_hit_counted<O: ChildOrder>(
        &self,
        ray: &Ray,
        counters: &mut TraversalCounters,
    ) -> Option<Hit> {
        self.traverse::<O, false, TraversalCounters>(ray, counters)
    }
}
