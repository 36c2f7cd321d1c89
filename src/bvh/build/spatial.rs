//! The split BVH (SBVH) of Stich, Friedrich and Dietrich 2009, "Spatial
//! splits in bounding volume hierarchies": the binned SAH builder that may
//! also split a node by a plane, putting a primitive that straddles it in
//! both children, each with its part's box.
//!
//! At every range the binned object split ([`super::sah`]) is found first.
//! Where its two sides' boxes overlap by more than [`OVERLAP_THRESHOLD`] of
//! the root's surface area, a spatial split is tried too: the range's box is
//! cut into [`SPATIAL_BINS`] equal slabs per axis, each reference is chopped
//! into the slabs it spans by [`Primitive::slab_bounds`] (a triangle is
//! clipped, so each part's box is as tight as the part), and a sweep costs
//! every slab boundary with the references entering on its left and leaving
//! on its right. The cheaper of the two splits wins. When a spatial split is
//! made, each straddling reference is either split or, where that is
//! cheaper, kept whole on one side (the paper's reference unsplitting).
//!
//! The references a build may add are bounded ([`SPLIT_BUDGET`]); a spatial
//! split that would not make both sides smaller than the range is not made,
//! so the build ends on any input. Leaves index the primitives in leaf
//! order, a primitive in as many leaves as it has parts; a leaf's box is
//! its parts' union, within the union of its primitives' boxes.
//!
//! A spatial split's partition cuts each straddling reference at the plane
//! by [`Primitive::split_bounds`].
//!
//! [`Primitive::split_bounds`]: crate::geometry::Primitive::split_bounds
//! [`Primitive::slab_bounds`]: crate::geometry::Primitive::slab_bounds

use super::prim_ref::{Bounds4, PrimRef};
use super::sah::{self, Bins, ObjectSplit, split_cost};
use super::{BuildParams, BuiltTree, Side, Step, emit_depth_first, median_split, near_depth_limit};
use crate::aabb::Aabb;
use crate::geometry::Primitive;
use glam::Vec3;

/// Slabs per axis of the spatial split's binning.
pub const SPATIAL_BINS: usize = 16;

/// A spatial split is tried where the object split's sides overlap by more
/// than this fraction of the root's half area (the paper's α, which it
/// sets to 10⁻⁵; a larger α tries fewer spatial splits, and α = 1 none).
/// The choice here is measured in papers.md ("Spatial splits").
pub const OVERLAP_THRESHOLD: f32 = 1e-3;

/// References a build may add by spatial splits, as a fraction of the
/// primitives.
pub const SPLIT_BUDGET: f32 = 1.0;

/// How the builder cuts primitive `id`: the part boxes inside `clip` on
/// either side of a plane, and in consecutive slabs, as
/// [`Primitive::split_bounds`] and [`Primitive::slab_bounds`] give them.
///
/// [`Primitive::split_bounds`]: crate::geometry::Primitive::split_bounds
/// [`Primitive::slab_bounds`]: crate::geometry::Primitive::slab_bounds
pub(crate) trait SplitPrimitive {
    fn split(&self, id: u32, clip: &Aabb, axis: usize, pos: f32) -> (Aabb, Aabb);
    fn slabs(
        &self,
        id: u32,
        clip: &Aabb,
        axis: usize,
        planes: &[f32],
        part: impl FnMut(usize, Aabb),
    );
}

/// Primitives cut as they say ([`Primitive::split_bounds`],
/// [`Primitive::slab_bounds`]).
///
/// [`Primitive::split_bounds`]: crate::geometry::Primitive::split_bounds
/// [`Primitive::slab_bounds`]: crate::geometry::Primitive::slab_bounds
pub(crate) struct Prims<'a, P>(pub &'a [P]);

impl<P: Primitive> SplitPrimitive for Prims<'_, P> {
    #[inline]
    fn split(&self, id: u32, clip: &Aabb, axis: usize, pos: f32) -> (Aabb, Aabb) {
        self.0[id as usize].split_bounds(clip, axis, pos)
    }

    #[inline]
    fn slabs(
        &self,
        id: u32,
        clip: &Aabb,
        axis: usize,
        planes: &[f32],
        part: impl FnMut(usize, Aabb),
    ) {
        self.0[id as usize].slab_bounds(clip, axis, planes, part)
    }
}

/// Items known only by their boxes, cut as boxes.
pub(crate) struct Boxes;

impl SplitPrimitive for Boxes {
    #[inline]
    fn split(&self, _: u32, clip: &Aabb, axis: usize, pos: f32) -> (Aabb, Aabb) {
        clip.cut(axis, pos)
    }

    #[inline]
    fn slabs(
        &self,
        _: u32,
        clip: &Aabb,
        axis: usize,
        planes: &[f32],
        part: impl FnMut(usize, Aabb),
    ) {
        clip.cut_slabs(axis, planes, part)
    }
}

/// Builds the split BVH over `refs`, the primitives' boxes with their ids,
/// chopping primitives with `split`.
pub(crate) fn build_spatial(
    refs: Vec<PrimRef>,
    params: &BuildParams,
    split: impl SplitPrimitive,
) -> BuiltTree {
    build_with_threshold(refs, params, split, OVERLAP_THRESHOLD)
}

/// [`build_spatial`] with the overlap threshold `alpha`.
fn build_with_threshold(
    refs: Vec<PrimRef>,
    params: &BuildParams,
    split: impl SplitPrimitive,
    alpha: f32,
) -> BuiltTree {
    let n = refs.len();
    if n == 0 {
        return BuiltTree::EMPTY;
    }
    let max_leaf = params.max_leaf_size.max(1);
    let root = Side::of(&refs);
    let mut builder = SpatialBuilder {
        bins: Bins::new(),
        slabs: Slabs::new(),
        params,
        min_overlap: alpha * root.bounds.half_area(),
        budget: (n as f32 * SPLIT_BUDGET) as usize,
        split,
    };
    let mut order: Vec<u32> = Vec::with_capacity(n);
    let nodes = emit_depth_first(n, refs, root, |refs, side, depth| {
        let count = refs.len();
        // The depth guard of `build_tree`: near MAX_DEPTH, median splits.
        let near_limit = near_depth_limit(depth, count, max_leaf);
        let children = if count == 1 || (near_limit && count <= max_leaf) {
            Err(refs)
        } else if near_limit {
            Ok(median_children(refs, &side.centers))
        } else {
            builder.decide(refs, &side.bounds, &side.centers)
        };
        match children {
            Ok((axis, left, right)) => {
                let (left_side, right_side) = (Side::of(&left), Side::of(&right));
                Step::Split {
                    axis,
                    children: [(left, left_side), (right, right_side)],
                }
            }
            Err(refs) => {
                let first = order.len();
                order.extend(refs.iter().map(PrimRef::id));
                Step::Leaf { first, count }
            }
        }
    });
    BuiltTree { nodes, order }
}

/// The builder's scratch and the state one build shares.
struct SpatialBuilder<'a, S> {
    bins: Box<Bins>,
    slabs: Box<Slabs>,
    params: &'a BuildParams,
    /// The overlap of an object split's sides above which a spatial split
    /// is tried: the threshold times the root's half area.
    min_overlap: f32,
    /// References spatial splits may still add.
    budget: usize,
    split: S,
}

type Children = (usize, Vec<PrimRef>, Vec<PrimRef>);

impl<S: SplitPrimitive> SpatialBuilder<'_, S> {
    /// The children of a range (`Ok((axis, left, right))`), or `Err` with
    /// the references back for a leaf.
    fn decide(
        &mut self,
        refs: Vec<PrimRef>,
        bounds: &Aabb,
        centers: &Aabb,
    ) -> Result<Children, Vec<PrimRef>> {
        let params = self.params;
        let count = refs.len();
        let max_leaf = params.max_leaf_size.max(1);
        let object = self.bins.object_split(&refs, centers, params);
        let Some(object) = object else {
            // Identical centroids: no object split, and no slab to cut.
            self.bins.empty();
            if count <= max_leaf {
                return Err(refs);
            }
            return Ok(median_children(refs, centers));
        };
        let [left, right] = self.bins.side_bounds(&object);
        let overlap = left.intersection(&right).half_area();
        let spatial = (overlap > self.min_overlap)
            .then(|| self.slabs.cheapest(&refs, bounds, params, &self.split))
            .flatten()
            .filter(|s| s.cost < object.cost && s.added(count) <= self.budget);
        let best = spatial.map_or(object.cost, |s| s.cost);
        if count <= max_leaf && params.leaf_tests(count) <= split_cost(best, bounds, params) {
            self.bins.empty();
            return Err(refs);
        }
        let children = match spatial.and_then(|s| self.partition_spatial(&refs, &s)) {
            Some(children) => children,
            None => object_children(refs, &object),
        };
        self.bins.empty();
        Ok(children)
    }

    /// The spatial split's two sides, straddling references split or kept
    /// whole on the side where that costs less (Stich et al. 2009's
    /// reference unsplitting, with plain reference counts); `None` if a side
    /// would be empty or hold every reference.
    fn partition_spatial(&mut self, refs: &[PrimRef], s: &SpatialSplit) -> Option<Children> {
        let (axis, pos) = (s.axis, s.pos);
        let (mut left, mut right) = (Vec::with_capacity(s.left_count), Vec::new());
        right.reserve(s.right_count);
        let (mut left_box, mut right_box) = (s.left, s.right);
        let (mut nl, mut nr) = (s.left_count as f32, s.right_count as f32);
        for r in refs {
            let b = r.bounds();
            if b.max[axis] <= pos {
                left.push(*r);
            } else if b.min[axis] >= pos {
                right.push(*r);
            } else {
                let (al, ar) = (left_box.half_area(), right_box.half_area());
                let whole_left = left_box.union(&b);
                let whole_right = right_box.union(&b);
                let split = al * nl + ar * nr;
                let keep_left = whole_left.half_area() * nl + ar * (nr - 1.0);
                let keep_right = al * (nl - 1.0) + whole_right.half_area() * nr;
                if keep_left < split && keep_left <= keep_right {
                    left.push(*r);
                    left_box = whole_left;
                    nr -= 1.0;
                } else if keep_right < split {
                    right.push(*r);
                    right_box = whole_right;
                    nl -= 1.0;
                } else {
                    let (below, above) = self.split.split(r.id(), &b, axis, pos);
                    if !below.is_empty() {
                        left.push(PrimRef::new(&below, r.id()));
                    }
                    if !above.is_empty() {
                        right.push(PrimRef::new(&above, r.id()));
                    }
                }
            }
        }
        let count = refs.len();
        if left.is_empty() || right.is_empty() || left.len() >= count || right.len() >= count {
            return None;
        }
        self.budget = self.budget.saturating_sub(left.len() + right.len() - count);
        Some((axis, left, right))
    }
}

/// Halves by count along the largest centroid axis ([`median_split`]).
fn median_children(mut refs: Vec<PrimRef>, centers: &Aabb) -> Children {
    let super::Decision::Split { mid, axis, .. } = median_split(&mut refs, centers) else {
        unreachable!("a median split of two or more references splits")
    };
    let right = refs.split_off(mid);
    (axis, refs, right)
}

/// The object split's two sides, as the binned SAH partitions them.
fn object_children(mut refs: Vec<PrimRef>, split: &ObjectSplit) -> Children {
    let (mid, _) = sah::partition(&mut refs, split);
    let right = refs.split_off(mid);
    (split.axis, refs, right)
}

/// The cheapest slab boundary of a range: its cost (as an object split's),
/// axis and plane, the boxes of the chopped references on each side, and
/// how many references enter on the left and leave on the right.
#[derive(Clone, Copy, Debug)]
struct SpatialSplit {
    cost: f32,
    axis: usize,
    pos: f32,
    left: Aabb,
    right: Aabb,
    left_count: usize,
    right_count: usize,
}

impl SpatialSplit {
    /// References the split would add to a range of `count`, before
    /// unsplitting.
    fn added(&self, count: usize) -> usize {
        (self.left_count + self.right_count).saturating_sub(count)
    }
}

/// The spatial split's scratch: per axis and slab, the box of the parts in
/// it and the references that enter (start) and exit (end) in it.
struct Slabs {
    boxes: [[Bounds4; SPATIAL_BINS]; 3],
    entries: [[u32; SPATIAL_BINS]; 3],
    exits: [[u32; SPATIAL_BINS]; 3],
    right_box: [Bounds4; SPATIAL_BINS],
    right_count: [u32; SPATIAL_BINS],
}

impl Slabs {
    fn new() -> Box<Slabs> {
        Box::new(Slabs {
            boxes: [[Bounds4::EMPTY; SPATIAL_BINS]; 3],
            entries: [[0; SPATIAL_BINS]; 3],
            exits: [[0; SPATIAL_BINS]; 3],
            right_box: [Bounds4::EMPTY; SPATIAL_BINS],
            right_count: [0; SPATIAL_BINS],
        })
    }

    /// Chops `refs` into the slabs of `bounds` and sweeps every axis with
    /// extent; `None` when no boundary has references on both sides.
    fn cheapest(
        &mut self,
        refs: &[PrimRef],
        bounds: &Aabb,
        params: &BuildParams,
        split: &impl SplitPrimitive,
    ) -> Option<SpatialSplit> {
        let mut best: Option<SpatialSplit> = None;
        let extent = bounds.max - bounds.min;
        let axes = [0, 1, 2].map(|axis| extent[axis] > 0.0);
        let scale = Vec3::select(
            extent.cmpgt(Vec3::ZERO),
            SPATIAL_BINS as f32 / extent,
            Vec3::ZERO,
        );
        let width = extent / SPATIAL_BINS as f32;
        let lo = bounds.min.extend(0.0);
        let scale4 = scale.extend(0.0);
        // Per axis, the slab boundaries: plane k is the low face of slab k.
        let planes: [[f32; SPATIAL_BINS + 1]; 3] = std::array::from_fn(|axis| {
            std::array::from_fn(|k| bounds.min[axis] + k as f32 * width[axis])
        });
        self.boxes = [[Bounds4::EMPTY; SPATIAL_BINS]; 3];
        self.entries = [[0; SPATIAL_BINS]; 3];
        self.exits = [[0; SPATIAL_BINS]; 3];
        for r in refs {
            let b = r.bounds();
            let first = sah::bin_indices((b.min.extend(0.0) - lo) * scale4, SPATIAL_BINS);
            let last = sah::bin_indices((b.max.extend(0.0) - lo) * scale4, SPATIAL_BINS);
            for axis in (0..3).filter(|&a| axes[a]) {
                let (first, last) = (first[axis].max(0) as usize, last[axis].max(0) as usize);
                self.entries[axis][first] += 1;
                self.exits[axis][last] += 1;
                if first == last {
                    self.boxes[axis][first].grow_aabb(&b);
                    continue;
                }
                let boxes = &mut self.boxes[axis][first..=last];
                let cuts = &planes[axis][first + 1..=last];
                split.slabs(r.id(), &b, axis, cuts, |k, part| boxes[k].grow_aabb(&part));
            }
        }
        for axis in (0..3).filter(|&a| axes[a]) {
            let plane = |k: usize| planes[axis][k];
            // From the right: the box and exits of slabs k.. (k >= 1).
            let (boxes, entries, exits) =
                (&self.boxes[axis], &self.entries[axis], &self.exits[axis]);
            let mut acc = Bounds4::EMPTY;
            let mut n = 0;
            for k in (1..SPATIAL_BINS).rev() {
                acc = acc.union(&boxes[k]);
                n += exits[k];
                self.right_box[k] = acc;
                self.right_count[k] = n;
            }
            let mut acc = Bounds4::EMPTY;
            let mut n = 0;
            for k in 1..SPATIAL_BINS {
                acc = acc.union(&boxes[k - 1]);
                n += entries[k - 1];
                let nr = self.right_count[k];
                if n == 0 || nr == 0 {
                    continue;
                }
                let (left, right) = (acc.aabb(), self.right_box[k].aabb());
                let cost = left.half_area() * params.leaf_tests(n as usize)
                    + right.half_area() * params.leaf_tests(nr as usize);
                if best.is_none_or(|b| cost < b.cost) {
                    best = Some(SpatialSplit {
                        cost,
                        axis,
                        pos: plane(k),
                        left,
                        right,
                        left_count: n as usize,
                        right_count: nr as usize,
                    });
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::build::{Builder, build_over_prims};
    use crate::geometry::{Primitive, Triangle};
    use crate::scene::Pcg32;
    use glam::Vec3;

    fn params(leaf: usize) -> BuildParams {
        BuildParams {
            builder: Builder::Sbvh,
            max_leaf_size: leaf,
            ..BuildParams::default()
        }
    }

    /// Small random triangles and long thin ones across the whole cube: the
    /// long ones make every object split overlap.
    fn scene(seed: u64) -> Vec<Triangle> {
        let mut rng = Pcg32::new(seed, 9);
        let mut v = || Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let mut tris: Vec<Triangle> = (0..1500)
            .map(|_| {
                let c = v() * 10.0;
                Triangle::new(c, c + v() * 0.3, c + v() * 0.3)
            })
            .collect();
        for _ in 0..150 {
            let (a, b) = (v() * 10.0, v() * 10.0);
            tris.push(Triangle::new(a, b, b + v() * 0.2));
        }
        tris
    }

    /// The SAH cost of a tree: traversal steps and leaf tests weighted by
    /// area relative to the root.
    fn sah(tree: &BuiltTree, params: &BuildParams) -> f64 {
        let root = tree.nodes[0].bounds().half_area() as f64;
        tree.nodes
            .iter()
            .map(|n| {
                let cost = if n.is_leaf() {
                    params.leaf_tests(n.count() as usize)
                } else {
                    params.traversal_cost
                };
                cost as f64 * n.bounds().half_area() as f64 / root
            })
            .sum()
    }

    /// Every point of every triangle lies in a leaf that lists it: the
    /// parts' boxes cover the triangle, so no ray can miss it.
    #[test]
    fn leaves_cover_every_triangle_and_splits_pay() {
        for (seed, leaf) in [(1, 4), (2, 1), (3, 8)] {
            let tris = scene(seed);
            let p = params(leaf);
            let tree = build_over_prims(&tris, &p);
            let mut parts = vec![Vec::new(); tris.len()];
            for n in tree.nodes.iter().filter(|n| n.is_leaf()) {
                let first = n.index as usize;
                for &id in &tree.order[first..first + n.count() as usize] {
                    parts[id as usize].push(n.bounds());
                }
            }
            for (id, t) in tris.iter().enumerate() {
                let [a, b, c] = t.vertices().map(|v| v.as_dvec3());
                for i in 0..=8 {
                    for j in 0..=8 - i {
                        // Exact in f64: the steps are powers of two.
                        let (u, v) = (i as f64 / 8.0, j as f64 / 8.0);
                        let q = a + (b - a) * u + (c - a) * v;
                        let inside = |b: &Aabb| {
                            b.min.as_dvec3().cmple(q).all() && b.max.as_dvec3().cmpge(q).all()
                        };
                        assert!(
                            parts[id].iter().any(inside),
                            "seed {seed}: triangle {id} point {q:?} in no leaf of its"
                        );
                    }
                }
            }
            let n = tris.len();
            let added = tree.order.len() - n;
            assert!(added > 0, "seed {seed}: no spatial split");
            assert!(
                added as f32 <= SPLIT_BUDGET * n as f32,
                "seed {seed}: {added} added"
            );
            let object = BuildParams {
                builder: Builder::Sah,
                ..p
            };
            let plain = build_over_prims(&tris, &object);
            let (with, without) = (sah(&tree, &p), sah(&plain, &object));
            assert!(
                with < 0.9 * without,
                "seed {seed}: SAH {with} against {without}"
            );
        }
    }

    /// Where no spatial split is tried (an infinite overlap threshold), the
    /// builder makes the binned SAH builder's tree, node for node.
    #[test]
    fn without_spatial_splits_it_is_the_binned_sah_tree() {
        for leaf in [1, 4, 16] {
            let tris = scene(leaf as u64);
            let p = params(leaf);
            let refs = tris
                .iter()
                .enumerate()
                .map(|(i, t)| PrimRef::new(&t.bounds(), i as u32))
                .collect();
            let tree = build_with_threshold(refs, &p, Prims(&tris), f32::INFINITY);
            let sah = build_over_prims(
                &tris,
                &BuildParams {
                    builder: Builder::Sah,
                    ..p
                },
            );
            assert_eq!(tree.order, sah.order, "leaf {leaf}");
            assert_eq!(tree.nodes, sah.nodes, "leaf {leaf}");
        }
    }
}
