//! The binned SAH build of the kd-tree.
//!
//! Each node's primitives are clipped to its (padded) voxel ([`KdClip`]).
//! On each axis the clipped boxes' ends fall into [`KdParams::bins`] bins,
//! and every bin boundary is a candidate plane, priced by the cost function
//! of Wald and Havran 2006: `K_T + K_I (P_L N_L + P_R N_R)`, the
//! probabilities the children's surface areas over the node's, with the
//! empty-space bonus (the cost scaled by `1 − bonus` when a side is empty).
//! Two more candidates per axis cut off the empty space before the first
//! and after the last clipped box, exactly (binned planes would leave up to
//! a bin of it). A node becomes a leaf when no plane costs less than its
//! primitives (`K_I N`, the automatic termination of that paper) or at the
//! depth limit `8 + 1.3 log₂ N` (Havran's thesis). Binning over clipped
//! boxes follows Hunt, Mark and Stoll 2006 and Shevtsov, Soupikov and
//! Kapustin 2007; the exact sweep over sorted events is left for a later
//! comparison.
//!
//! A primitive goes to each child whose padded voxel its clipped box
//! reaches; one that straddles the plane is clipped again to each child,
//! so the exact clip decides (a triangle whose box crosses the plane while
//! the triangle itself stays on one side goes to that side only).

use super::clip::KdClip;
use super::{KdNode, KdStats, KdTree, MAX_DEPTH, MAX_ITEMS};
use crate::aabb::Aabb;
use crate::bvh::PrimLeaves;
use crate::geometry::{GeometryError, Intersector, bounds_of, validate_all};
use crate::grid::build::{MIN_EXTENT, PAD_MAGNITUDE};
use glam::Vec3;
use std::time::Instant;

/// The build's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KdParams {
    /// `K_T`: one traversal step.
    pub traversal_cost: f32,
    /// `K_I`: one primitive test, in traversal steps.
    pub prim_cost: f32,
    /// The share of a split's cost taken off when one child is empty.
    pub empty_bonus: f32,
    /// Bins per axis.
    pub bins: usize,
}

impl Default for KdParams {
    fn default() -> Self {
        KdParams {
            traversal_cost: 1.0,
            prim_cost: 0.5,
            empty_bonus: 0.2,
            bins: 32,
        }
    }
}

/// The pad of the scene box `b` per axis: `2^-20` of the largest extent
/// plus `16 ε` of the coordinates' magnitude, at least [`MIN_EXTENT`].
pub fn pad_for(b: &Aabb) -> Vec3 {
    let mag = b.min.abs().max(b.max.abs());
    let emax = (b.max - b.min).max_element();
    (Vec3::splat(emax / 1_048_576.0) + mag * PAD_MAGNITUDE).max(Vec3::splat(MIN_EXTENT))
}

/// A primitive of a node: its input id and its box clipped to the node's
/// padded voxel.
type Item = (u32, Aabb);

struct Build<'a, P> {
    prims: &'a [P],
    params: KdParams,
    pad: Vec3,
    depth_limit: u32,
    nodes: Vec<KdNode>,
    refs: Vec<u32>,
    stats: KdStats,
}

impl<P: KdClip, I: Intersector<P>> KdTree<P, I> {
    /// Builds the tree over `prims`. Rejects NaN or infinite coordinates
    /// and scenes too large for 30-bit node fields; an empty scene builds
    /// one empty leaf.
    pub fn build(prims: &[P], params: KdParams) -> Result<Self, GeometryError> {
        let start = Instant::now();
        validate_all(prims)?;
        let scene = bounds_of(prims);
        let (pad, bounds) = if prims.is_empty() {
            (Vec3::ZERO, Aabb::EMPTY)
        } else {
            let pad = pad_for(&scene);
            (pad, Aabb::new(scene.min - pad, scene.max + pad))
        };
        let n = prims.len();
        let depth_limit = ((8.0 + 1.3 * (n.max(1) as f64).log2()).round() as u32).min(MAX_DEPTH);
        let mut b = Build {
            prims,
            params,
            pad,
            depth_limit,
            nodes: vec![KdNode::leaf(0, 0)],
            refs: Vec::new(),
            stats: KdStats {
                primitives: n,
                depth_limit,
                ..KdStats::default()
            },
        };
        let items: Vec<Item> = prims
            .iter()
            .enumerate()
            .map(|(i, p)| (i as u32, p.bounds()))
            .collect();
        let cost = b.node(0, bounds, items, 0)?;
        b.stats.sah_cost = cost;
        let leaves = PrimLeaves::new(prims, b.refs);
        Ok(KdTree {
            nodes: b.nodes,
            leaves,
            bounds,
            pad,
            params,
            stats: b.stats,
            build_ms: start.elapsed().as_secs_f64() * 1e3,
        })
    }
}

/// The half area of `b` with its extent on `axis` set to `lo..hi`.
fn half_area_with(b: &Aabb, axis: usize, lo: f32, hi: f32) -> f32 {
    let mut e = b.max - b.min;
    e[axis] = hi - lo;
    e.x * e.y + e.y * e.z + e.z * e.x
}

impl<P: KdClip> Build<'_, P> {
    /// Makes node `at` over `items` in the padded voxel `voxel`; returns
    /// its subtree's SAH cost (without the empty-space bonus).
    fn node(
        &mut self,
        at: usize,
        voxel: Aabb,
        items: Vec<Item>,
        depth: u32,
    ) -> Result<f64, GeometryError> {
        self.stats.max_depth = self.stats.max_depth.max(depth);
        let split = if items.len() <= 1 || depth >= self.depth_limit {
            None
        } else {
            self.best_split(&voxel, &items)
        };
        let Some((axis, plane)) = split else {
            return self.leaf(at, &items);
        };
        let pad = self.pad[axis];
        let (mut wl, mut wr) = (voxel, voxel);
        wl.max[axis] = plane + pad;
        wr.min[axis] = plane - pad;
        let (mut left, mut right) = (Vec::new(), Vec::new());
        for (id, cb) in items {
            let (l, r) = (cb.min[axis] <= wl.max[axis], cb.max[axis] >= wr.min[axis]);
            if l && r {
                let p = &self.prims[id as usize];
                if let Some(c) = p.clipped_bounds(&wl) {
                    left.push((id, c));
                }
                if let Some(c) = p.clipped_bounds(&wr) {
                    right.push((id, c));
                }
            } else if l {
                left.push((id, cb));
            } else {
                right.push((id, cb));
            }
        }
        let first = self.nodes.len();
        if first + 2 > MAX_ITEMS {
            return Err(GeometryError::KdTooLarge { items: first + 2 });
        }
        self.nodes.push(KdNode::leaf(0, 0));
        self.nodes.push(KdNode::leaf(0, 0));
        self.nodes[at] = KdNode::inner(axis, plane, first as u32);
        self.stats.inner += 1;
        let area = voxel.half_area().max(f32::MIN_POSITIVE) as f64;
        let (al, ar) = (wl.half_area() as f64, wr.half_area() as f64);
        let cl = self.node(first, wl, left, depth + 1)?;
        let cr = self.node(first + 1, wr, right, depth + 1)?;
        Ok(self.params.traversal_cost as f64 + (al * cl + ar * cr) / area)
    }

    fn leaf(&mut self, at: usize, items: &[Item]) -> Result<f64, GeometryError> {
        let first = self.refs.len();
        if first + items.len() > MAX_ITEMS {
            return Err(GeometryError::KdTooLarge {
                items: first + items.len(),
            });
        }
        self.refs.extend(items.iter().map(|&(id, _)| id));
        self.nodes[at] = KdNode::leaf(first as u32, items.len() as u32);
        let s = &mut self.stats;
        s.leaves += 1;
        s.empty_leaves += items.is_empty() as usize;
        s.references += items.len();
        s.max_leaf = s.max_leaf.max(items.len());
        Ok(self.params.prim_cost as f64 * items.len() as f64)
    }

    /// The cheapest plane `(axis, position)` of the voxel, if it costs less
    /// than a leaf.
    fn best_split(&self, voxel: &Aabb, items: &[Item]) -> Option<(usize, f32)> {
        let KdParams {
            traversal_cost: kt,
            prim_cost: ki,
            empty_bonus,
            bins,
        } = self.params;
        let n = items.len();
        let area = voxel.half_area();
        if !(area > 0.0) {
            return None;
        }
        let mut best: Option<(f32, usize, f32)> = None;
        let mut consider = |axis: usize, plane: f32, nl: usize, nr: usize| {
            let al = half_area_with(voxel, axis, voxel.min[axis], plane);
            let ar = half_area_with(voxel, axis, plane, voxel.max[axis]);
            let mut c = kt + ki * (al * nl as f32 + ar * nr as f32) / area;
            if nl == 0 || nr == 0 {
                c *= 1.0 - empty_bonus;
            }
            if best.is_none_or(|(b, _, _)| c < b) {
                best = Some((c, axis, plane));
            }
        };
        let mut min_count = vec![0usize; bins];
        let mut max_count = vec![0usize; bins];
        for axis in 0..3 {
            let (lo, hi) = (voxel.min[axis], voxel.max[axis]);
            let ext = hi - lo;
            let pad = self.pad[axis];
            // A voxel no thicker than its pads is not split on this axis.
            if !(ext > 8.0 * pad) {
                continue;
            }
            min_count.fill(0);
            max_count.fill(0);
            let scale = bins as f32 / ext;
            let bin = |x: f32| (((x - lo) * scale) as usize).min(bins - 1);
            let (mut tight_lo, mut tight_hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for (_, cb) in items {
                min_count[bin(cb.min[axis])] += 1;
                max_count[bin(cb.max[axis])] += 1;
                tight_lo = tight_lo.min(cb.min[axis]);
                tight_hi = tight_hi.max(cb.max[axis]);
            }
            // Plane k at the start of bin k: left are the boxes starting in
            // an earlier bin, right those not ending in one.
            let (mut starts, mut ends) = (0, 0);
            for k in 1..bins {
                starts += min_count[k - 1];
                ends += max_count[k - 1];
                let plane = lo + ext * k as f32 / bins as f32;
                if plane - 2.0 * pad > lo && plane + 2.0 * pad < hi {
                    consider(axis, plane, starts, n - ends);
                }
            }
            // The empty space before the first and after the last box, cut
            // off two pads away from it so no box reaches across; only a
            // gap of at least a quarter bin, so the cuts cannot shave ever
            // thinner slivers.
            let gap = ext / (4 * bins) as f32;
            let cut_lo = tight_lo - 2.0 * pad;
            if cut_lo - lo > gap.max(2.0 * pad) {
                consider(axis, cut_lo, 0, n);
            }
            let cut_hi = tight_hi + 2.0 * pad;
            if hi - cut_hi > gap.max(2.0 * pad) {
                consider(axis, cut_hi, n, 0);
            }
        }
        let (cost, axis, plane) = best?;
        (cost < ki * n as f32).then_some((axis, plane))
    }
}
