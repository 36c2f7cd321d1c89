//! Binned SAH builder (Wald 2007, "On fast construction of SAH-based bounding
//! volume hierarchies"; the cost model of Goldsmith and Salmon 1987 and
//! MacDonald and Booth 1990).
//!
//! For each axis with a non-zero centroid extent, centres are binned into
//! `sah_bins` equal bins; a sweep evaluates the cost of every bin boundary
//! `C_trav + (A_L N_L + A_R N_R) / A` and the cheapest wins. All three axes
//! are binned in one pass over the range's primitive references, which are
//! then partitioned in place; the winning side's bins give each child's box,
//! so no pass recomputes it. A range becomes a leaf when it is small enough
//! and a leaf is no more expensive than the best split, or when its
//! centroids all coincide and it is small enough. Leaves never hold more
//! than `max_leaf_size` primitives.

use super::prim_ref::{Bounds4, PrimRef};
use super::{BuildParams, Decision, Range, Side, median_split};
use crate::aabb::Aabb;
use glam::Vec4;
use wide::{f32x4, i32x4};

/// The most bins per axis (`BuildParams::sah_bins` is clamped to this).
pub const MAX_BINS: usize = 64;

/// The binned SAH builder's scratch, made once per build: per axis, the
/// primitives whose centres fall in each bin (their box and their count),
/// which bins hold any, and the sweep's running sums. Between calls every
/// bin is empty.
pub(crate) struct Bins {
    boxes: [[Bounds4; MAX_BINS]; 3],
    counts: [[u32; MAX_BINS]; 3],
    filled: [[usize; MAX_BINS]; 3],
    filled_len: [usize; 3],
    right_area: [f32; MAX_BINS],
    right_count: [u32; MAX_BINS],
}

impl Bins {
    pub fn new() -> Box<Bins> {
        Box::new(Bins {
            boxes: [[Bounds4::EMPTY; MAX_BINS]; 3],
            counts: [[0; MAX_BINS]; 3],
            filled: [[0; MAX_BINS]; 3],
            filled_len: [0; 3],
            right_area: [0.0; MAX_BINS],
            right_count: [0; MAX_BINS],
        })
    }

    /// Bins every axis of `refs` in one pass and lists the filled bins.
    fn fill(&mut self, refs: &[PrimRef], lo: Vec4, scale: Vec4, bins: usize) {
        for r in refs {
            let q = bin_indices((r.center() - lo) * scale, bins);
            for (axis, &bin) in q[..3].iter().enumerate() {
                let bin = bin as usize;
                self.boxes[axis][bin].grow_box(r);
                self.counts[axis][bin] += 1;
            }
        }
        for axis in 0..3 {
            let mut m = 0;
            for (i, &c) in self.counts[axis][..bins].iter().enumerate() {
                self.filled[axis][m] = i;
                m += (c > 0) as usize;
            }
            self.filled_len[axis] = m;
        }
    }

    /// Empties the bins that [`Bins::fill`] filled.
    pub(super) fn empty(&mut self) {
        for axis in 0..3 {
            for &i in &self.filled[axis][..self.filled_len[axis]] {
                self.boxes[axis][i] = Bounds4::EMPTY;
                self.counts[axis][i] = 0;
            }
        }
    }

    /// The cheapest bin boundary over the axes in `axes`, as `(cost, axis,
    /// boundary)` with cost `A_L B(N_L) + A_R B(N_R)`, `B(n)` the leaf
    /// tests of `n` primitives ([`BuildParams::leaf_tests`]), or `None`
    /// when no axis has two filled bins.
    ///
    /// Each axis is swept over its filled bins only. A boundary right after
    /// an empty bin costs exactly what the boundary before that bin costs
    /// (the same primitives on each side), and only a strictly cheaper
    /// boundary replaces the best, so skipping them picks the boundary that
    /// sweeping every bin would.
    fn cheapest(&mut self, axes: [bool; 3], params: &BuildParams) -> Option<(f32, usize, usize)> {
        let mut best: Option<(f32, usize, usize)> = None;
        for axis in (0..3).filter(|&a| axes[a]) {
            let (boxes, counts) = (&self.boxes[axis], &self.counts[axis]);
            let filled = &self.filled[axis][..self.filled_len[axis]];
            let m = filled.len();
            // From the right: area and count of the filled bins k.. (k >= 1).
            let mut acc = Bounds4::EMPTY;
            let mut n = 0;
            for k in (1..m).rev() {
                acc = acc.union(&boxes[filled[k]]);
                n += counts[filled[k]];
                self.right_area[k] = acc.half_area_of_filled();
                self.right_count[k] = n;
            }
            // From the left: the boundary after filled bin k.
            let mut acc = Bounds4::EMPTY;
            let mut n = 0;
            for k in 0..m.saturating_sub(1) {
                acc = acc.union(&boxes[filled[k]]);
                n += counts[filled[k]];
                let cost = acc.half_area_of_filled() * params.leaf_tests(n as usize)
                    + self.right_area[k + 1] * params.leaf_tests(self.right_count[k + 1] as usize);
                if best.is_none_or(|(c, _, _)| cost < c) {
                    best = Some((cost, axis, filled[k] + 1));
                }
            }
        }
        best
    }

    /// The box of the primitives in bins `range` of `axis`.
    fn union(&self, axis: usize, range: std::ops::Range<usize>) -> Aabb {
        self.boxes[axis][range]
            .iter()
            .fold(Bounds4::EMPTY, |a, b| a.union(b))
            .aabb()
    }
}

/// The cheapest binned object split of a range, found by
/// [`Bins::object_split`]: its cost `A_L B(N_L) + A_R B(N_R)` (not yet
/// divided by the range's area), its axis and bin boundary, and the
/// binning it was found with.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ObjectSplit {
    pub cost: f32,
    pub axis: usize,
    boundary: usize,
    lo: Vec4,
    scale: Vec4,
    bins: usize,
}

impl Bins {
    /// Bins `refs` (whose centres lie in `centers`) on every axis with
    /// centroid extent and finds the cheapest boundary; `None` when the
    /// centres coincide. The bins stay filled, for [`Bins::side_bounds`],
    /// until [`Bins::empty`].
    pub(super) fn object_split(
        &mut self,
        refs: &[PrimRef],
        centers: &Aabb,
        params: &BuildParams,
    ) -> Option<ObjectSplit> {
        let bins = params.sah_bins.clamp(2, MAX_BINS);
        let extent = centers.extent();
        // An axis without extent puts every centre in bin 0 and is not swept.
        let binned = [0, 1, 2].map(|axis| extent[axis] > 0.0);
        let scale = Vec4::new(
            axis_scale(bins, extent.x),
            axis_scale(bins, extent.y),
            axis_scale(bins, extent.z),
            0.0,
        );
        let lo = centers.min.extend(0.0);
        self.fill(refs, lo, scale, bins);
        let (cost, axis, boundary) = self.cheapest(binned, params)?;
        Some(ObjectSplit {
            cost,
            axis,
            boundary,
            lo,
            scale,
            bins,
        })
    }

    /// The boxes of the two sides of `split`, from its filled bins.
    pub(super) fn side_bounds(&self, split: &ObjectSplit) -> [Aabb; 2] {
        [
            self.union(split.axis, 0..split.boundary),
            self.union(split.axis, split.boundary..split.bins),
        ]
    }
}

/// Partitions `refs` by `split`'s bin boundary, in place, and returns the
/// number on the left and each side's centroid box. The swap is
/// unconditional (with itself for the right side) so that the loop does not
/// branch on the side.
pub(super) fn partition(refs: &mut [PrimRef], split: &ObjectSplit) -> (usize, [Aabb; 2]) {
    let mut centers = [Bounds4::EMPTY; 2];
    let mut mid = 0;
    for i in 0..refs.len() {
        let c = refs[i].center();
        let bin = bin_indices((c - split.lo) * split.scale, split.bins)[split.axis] as usize;
        let left = bin < split.boundary;
        refs.swap(i, if left { mid } else { i });
        mid += left as usize;
        centers[!left as usize].grow_point(c);
    }
    (mid, centers.map(|c| c.aabb()))
}

pub(crate) fn decide(b: &mut Bins, range: &mut Range, params: &BuildParams) -> Decision {
    let count = range.refs.len();
    if count <= 1 {
        return Decision::Leaf;
    }
    let split = b.object_split(range.refs, &range.centers, params);
    let decision = split_or_leaf(b, range, params, split);
    b.empty();
    decision
}

/// With `b` filled for `range` and its cheapest object split: a leaf, or
/// the split, partitioned in place.
fn split_or_leaf(
    b: &Bins,
    range: &mut Range,
    params: &BuildParams,
    split: Option<ObjectSplit>,
) -> Decision {
    let count = range.refs.len();
    let max_leaf = params.max_leaf_size.max(1);
    let Some(split) = split else {
        // Identical centroids: no binned split exists.
        return if count <= max_leaf {
            Decision::Leaf
        } else {
            median_split(range.refs, &range.centers)
        };
    };
    if count <= max_leaf
        && params.leaf_tests(count) <= split_cost(split.cost, &range.bounds, params)
    {
        return Decision::Leaf;
    }
    // Each side's box is the union of its bins.
    let (mid, centers) = partition(range.refs, &split);
    let bounds = b.side_bounds(&split);
    Decision::Split {
        mid,
        axis: split.axis,
        sides: Some([0, 1].map(|i| Side {
            bounds: bounds[i],
            centers: centers[i],
        })),
    }
}

/// The SAH cost of a split of cost `cost` (`A_L B(N_L) + A_R B(N_R)`) in a
/// range of box `bounds`, in the units of a leaf's tests. A zero-area range
/// (all primitives in a point or a line) has no better or worse split:
/// infinity, so a leaf is preferred where allowed.
pub(super) fn split_cost(cost: f32, bounds: &Aabb, params: &BuildParams) -> f32 {
    let parent_area = bounds.half_area();
    if parent_area > 0.0 {
        params.traversal_cost + cost / parent_area
    } else {
        f32::INFINITY
    }
}

/// Bins per unit of centroid extent on one axis; 0 for an axis without
/// extent.
fn axis_scale(bins: usize, extent: f32) -> f32 {
    if extent > 0.0 {
        bins as f32 / extent
    } else {
        0.0
    }
}

/// Per axis, the bin of a centre at `q = (c - lo) * scale` bins from the
/// low end (`q >= 0`, truncated, at most the last bin), four lanes in one
/// conversion; the fourth is meaningless.
#[inline]
pub(super) fn bin_indices(q: Vec4, bins: usize) -> [i32; 4] {
    f32x4::from(q.to_array())
        .trunc_int()
        .min(i32x4::splat(bins as i32 - 1))
        .to_array()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::build::{BuildParams, build_over_boxes};
    use crate::bvh::node::Node;
    use glam::Vec3;

    /// The binned SAH as Wald 2007 states it, over an index array: every
    /// axis binned in a pass of its own, every bin boundary swept, each
    /// node's box a pass over its primitives, each side costing its leaf
    /// tests. The builder must make this very tree.
    fn reference(boxes: &[Aabb], params: &BuildParams) -> (Vec<Node>, Vec<u32>) {
        fn node(
            boxes: &[Aabb],
            centers: &[Vec3],
            params: &BuildParams,
            idx: &mut [u32],
            first: usize,
            nodes: &mut Vec<Node>,
        ) {
            let bounds = idx
                .iter()
                .fold(Aabb::EMPTY, |b, &i| b.union(&boxes[i as usize]));
            let mut cb = Aabb::EMPTY;
            for &i in idx.iter() {
                cb.grow(centers[i as usize]);
            }
            let count = idx.len();
            let bins = params.sah_bins;
            let bin_of = |c: f32, lo: f32, scale: f32| (((c - lo) * scale) as usize).min(bins - 1);
            let mut best: Option<(f32, usize, usize)> = None;
            for (axis, extent) in cb.extent().to_array().into_iter().enumerate() {
                if count < 2 || !(extent > 0.0) {
                    continue;
                }
                let scale = bins as f32 / extent;
                let mut bb = vec![Aabb::EMPTY; bins];
                let mut bc = vec![0usize; bins];
                for &i in idx.iter() {
                    let b = bin_of(centers[i as usize][axis], cb.min[axis], scale);
                    bb[b] = bb[b].union(&boxes[i as usize]);
                    bc[b] += 1;
                }
                for boundary in 1..bins {
                    let (l, r) = (&bb[..boundary], &bb[boundary..]);
                    let nl: usize = bc[..boundary].iter().sum();
                    let nr: usize = bc[boundary..].iter().sum();
                    if nl == 0 || nr == 0 {
                        continue;
                    }
                    let area =
                        |s: &[Aabb]| s.iter().fold(Aabb::EMPTY, |a, b| a.union(b)).half_area();
                    let cost = area(l) * params.leaf_tests(nl) + area(r) * params.leaf_tests(nr);
                    if best.is_none_or(|(c, _, _)| cost < c) {
                        best = Some((cost, axis, boundary));
                    }
                }
            }
            let me = nodes.len();
            let split = best.filter(|&(cost, _, _)| {
                let split_cost = params.traversal_cost + cost / bounds.half_area();
                !(count <= params.max_leaf_size && params.leaf_tests(count) <= split_cost)
            });
            let Some((_, axis, boundary)) = split else {
                assert!(count <= params.max_leaf_size, "no split for {count}");
                nodes.push(Node::leaf(bounds, first as u32, count as u32));
                return;
            };
            let scale = bins as f32 / cb.extent()[axis];
            let mut mid = 0;
            for i in 0..count {
                if bin_of(centers[idx[i] as usize][axis], cb.min[axis], scale) < boundary {
                    idx.swap(i, mid);
                    mid += 1;
                }
            }
            nodes.push(Node::inner(bounds, u32::MAX, axis));
            let (left, right) = idx.split_at_mut(mid);
            node(boxes, centers, params, left, first, nodes);
            nodes[me].index = nodes.len() as u32;
            node(boxes, centers, params, right, first + mid, nodes);
        }
        let centers: Vec<Vec3> = boxes.iter().map(|b| b.center()).collect();
        let mut idx: Vec<u32> = (0..boxes.len() as u32).collect();
        let mut nodes = Vec::new();
        node(boxes, &centers, params, &mut idx, 0, &mut nodes);
        (nodes, idx)
    }

    /// Boxes of random small triangles in a cube, from a fixed seed.
    fn soup(n: usize, seed: u64) -> Vec<Aabb> {
        let mut s = seed;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        (0..n)
            .map(|_| {
                let c = Vec3::new(next(), next(), next()) * 10.0 - 5.0;
                let e = Vec3::new(next(), next(), next()) * 0.2;
                Aabb::new(c - e, c + e)
            })
            .collect()
    }

    #[test]
    fn builds_the_tree_of_the_textbook_binned_sah() {
        // (boxes, seed, largest leaf, primitives a leaf test takes, node cost)
        let cases = [
            (1000, 1, 4, 1, 1.0),
            (3000, 7, 4, 1, 1.0),
            (2000, 3, 16, 1, 1.0),
            (17, 5, 1, 1, 1.0),
            (3000, 11, 8, 8, 1.0),
            (2000, 13, 16, 8, 3.0),
            (1500, 17, 4, 4, 0.5),
        ];
        for (n, seed, leaf, leaf_block, traversal_cost) in cases {
            let boxes = soup(n, seed);
            let params = BuildParams {
                max_leaf_size: leaf,
                leaf_block,
                traversal_cost,
                ..BuildParams::default()
            };
            let (nodes, order) = reference(&boxes, &params);
            let tree = build_over_boxes(boxes.iter().copied(), &params);
            assert_eq!(tree.order, order, "leaf order, {n} boxes");
            assert_eq!(tree.nodes.len(), nodes.len(), "node count, {n} boxes");
            for (i, (a, b)) in tree.nodes.iter().zip(&nodes).enumerate() {
                assert_eq!(a, b, "node {i} of {n} boxes");
            }
        }
    }

    /// With a leaf test taking a block of `B` primitives, leaves of at most
    /// `B` and a node step costing a block test, a range of at most `B`
    /// primitives is one block as a leaf and at least one more test split,
    /// so it is never split: every inner node has more than `B` below it.
    #[test]
    fn block_costs_never_split_a_range_that_fits_one_block() {
        fn below(nodes: &[Node], i: usize) -> usize {
            let n = &nodes[i];
            if n.is_leaf() {
                n.count() as usize
            } else {
                below(nodes, i + 1) + below(nodes, n.index as usize)
            }
        }
        for block in [4, 8] {
            let params = BuildParams {
                max_leaf_size: block,
                leaf_block: block,
                traversal_cost: 1.0,
                ..BuildParams::default()
            };
            let tree = build_over_boxes(soup(3000, 19).into_iter(), &params);
            let mut leaves = 0;
            for (i, n) in tree.nodes.iter().enumerate() {
                if n.is_leaf() {
                    leaves += 1;
                    assert!(n.count() as usize <= block, "leaf {i} over a block");
                } else {
                    assert!(
                        below(&tree.nodes, i) > block,
                        "node {i} split {block} or fewer"
                    );
                }
            }
            // Per-primitive costs split the same soup into more leaves.
            let plain = BuildParams {
                leaf_block: 1,
                ..params
            };
            let plain_leaves = build_over_boxes(soup(3000, 19).into_iter(), &plain)
                .nodes
                .iter()
                .filter(|n| n.is_leaf())
                .count();
            assert!(leaves < plain_leaves, "{leaves} against {plain_leaves}");
        }
    }
}
