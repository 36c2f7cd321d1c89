//! Ray streams: dynamic ray stream traversal of the binary BVH, after
//! Barringer and Akenine-Möller 2014 ("Dynamic ray stream traversal", ACM
//! TOG 33(4)).
//!
//! A batch of rays enters the root as one stream of ray indices. At an inner
//! node every ray of the stream is tested against both children, and the
//! stream splits into the rays that enter each child. The split keeps each
//! ray's own child order, as the paper's does: the rays that visit the left
//! child first and the rays that visit the right child first can both be
//! served by one stack of streams, three entries a node.
//!
//! - top: the child `b` for the rays that enter `b` first, or only `b`;
//! - middle: the child `a` for every ray that enters `a`;
//! - bottom: `b` again for the rays that enter both and `a` first.
//!
//! Popped in that order, every ray sees its near child's subtree before its
//! far child, and its own visits come in the order of the one-ray walk
//! ([`super::traverse::walk`]). `a` is the child more rays enter, so the
//! larger stream stays whole. A stream entry carries each ray's entry
//! distance, and a ray whose closest hit has moved in front of it is dropped
//! when the entry is popped, as the one-ray walk drops a popped node. So
//! each ray tests the same boxes and primitives, in the same order, as the
//! one-ray walk in the same child order: the same hits, bit for bit, and
//! the same work counts.
//!
//! Streams shorter than a threshold finish one ray at a time with the
//! one-ray walk from the stream's node, as the hybrid packet kernels
//! switch to single rays; leaves test short streams one ray at a time.

use super::node::Node;
use super::order::{ChildOrder, binary_keys};
use super::packet_leaf::PacketLeafTest;
use super::traverse::{TraversalCounters, walk};
use crate::aabb::FAR_SCALE;
use crate::count::{Count, NoCount};
use crate::packet::{MAX_LANES, RayChunk};
use crate::ray::{Hit, NO_HIT, Ray};
use crate::simd::{Lanes, Mask, V3};

/// Leaves test streams of at least this many rays in lanes, shorter ones
/// one ray at a time (papers.md, "Ray streams").
const LEAF_LANES_FROM: usize = 5;

/// The row of a padding lane: an empty interval, so it hits no box.
const PAD_ROW: [f32; 8] = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, f32::INFINITY, 0.0];

/// Which lanes enter the box of `node` and where: the Williams et al. slab
/// test of [`crate::aabb::Aabb::intersect`] on the lanes `cols` (origin,
/// reciprocal direction, `tmin`) with bounds `tmax`, each lane picking its
/// planes by its direction's signs, every operation in the scalar test's
/// order so each lane's answer is the scalar one, bit for bit.
#[inline(always)]
fn lane_entry<K: Lanes>(cols: &[K; 8], tmax: K, node: &Node) -> (K::Mask, K) {
    let slab = |a: usize| {
        let inv = cols[3 + a];
        let neg = inv.sign_negative();
        let (lo, hi) = (K::splat(node.min[a]), K::splat(node.max[a]));
        let o = cols[a];
        let near = (K::select(neg, hi, lo) - o) * inv;
        let far = (K::select(neg, lo, hi) - o) * inv;
        (near, far)
    };
    let (x0, x1) = slab(0);
    let (y0, y1) = slab(1);
    let (z0, z1) = slab(2);
    let near = K::splat(f32::NEG_INFINITY).max(x0).max(y0).max(z0);
    let far = K::splat(f32::INFINITY).min(x1).min(y1).min(z1);
    let t0 = near.max(cols[6]);
    let t1 = far.min(tmax) * K::splat(FAR_SCALE);
    (t0.le(t1), t0)
}

/// Per-ray work counters of a stream, or none.
pub(crate) trait RayCounts {
    type One: Count;
    fn of(&mut self, ray: usize) -> &mut Self::One;
}

impl RayCounts for NoCount {
    type One = NoCount;
    #[inline(always)]
    fn of(&mut self, _: usize) -> &mut NoCount {
        self
    }
}

impl RayCounts for [TraversalCounters] {
    type One = TraversalCounters;
    #[inline(always)]
    fn of(&mut self, ray: usize) -> &mut TraversalCounters {
        &mut self[ray]
    }
}

/// A ray of a stream and the distance at which it enters the stream's node.
#[derive(Clone, Copy, Debug)]
struct Entry {
    ray: u32,
    t: f32,
}

/// A ray that enters both children, with both entry distances.
#[derive(Clone, Copy, Debug)]
struct Both {
    ray: u32,
    t_left: f32,
    t_right: f32,
}

impl Both {
    fn at_left(&self) -> Entry {
        Entry {
            ray: self.ray,
            t: self.t_left,
        }
    }

    fn at_right(&self) -> Entry {
        Entry {
            ray: self.ray,
            t: self.t_right,
        }
    }
}

/// Where the streams of one batch live, reused from batch to batch.
pub(crate) struct StreamScratch<Pre> {
    /// The stack of streams: `(node, first entry)`; an entry's stream runs
    /// to the next entry's first entry, the top's to the end of `entries`.
    stack: Vec<(u32, u32)>,
    entries: Vec<Entry>,
    /// The split of one node's stream: rays entering one child only, and
    /// rays entering both with the left (right) child first.
    left_only: Vec<Entry>,
    right_only: Vec<Entry>,
    left_first: Vec<Both>,
    right_first: Vec<Both>,
    /// Per ray: what the box tests read (origin, reciprocal direction,
    /// `tmin`, in one 32-byte row), its distance bound (the closest hit's,
    /// else `tmax`) and its leaf-test constants.
    rows: Vec<[f32; 8]>,
    tmax: Vec<f32>,
    pre: Vec<Pre>,
    /// Per ray: the leaf slot its closest hit was found in by a lane test
    /// (`u32::MAX`: by a one-ray test, already final).
    slot: Vec<u32>,
}

impl<Pre> Default for StreamScratch<Pre> {
    fn default() -> Self {
        StreamScratch {
            stack: Vec::new(),
            entries: Vec::new(),
            left_only: Vec::new(),
            right_only: Vec::new(),
            left_first: Vec::new(),
            right_first: Vec::new(),
            rows: Vec::new(),
            tmax: Vec::new(),
            pre: Vec::new(),
            slot: Vec::new(),
        }
    }
}

/// The closest hits of `rays` in the binary tree `nodes` with leaves
/// `leaves`, children in order `O`, traced as one stream: `hits[i]` is ray
/// `i`'s, the one-ray walk's hit bit for bit. With `ANY`, `hits[i]` is a
/// hit whenever the one-ray walk finds any (occlusion), and a ray leaves
/// every stream at its first hit. Streams of fewer than `single_below`
/// rays finish one ray at a time. Invalid rays get "no hit".
pub(crate) fn trace_stream<
    T: PacketLeafTest,
    O: ChildOrder,
    K: Lanes,
    C: RayCounts + ?Sized,
    const ANY: bool,
>(
    nodes: &[Node],
    leaves: &T,
    rays: &[Ray],
    hits: &mut [Option<Hit>],
    single_below: usize,
    scratch: &mut StreamScratch<T::Prepared>,
    counts: &mut C,
) {
    assert_eq!(rays.len(), hits.len(), "one hit per ray");
    assert!(rays.len() <= u32::MAX as usize, "stream indices are 32-bit");
    hits.fill(None);
    let Some(root) = nodes.first() else { return };
    let s = scratch;
    s.stack.clear();
    s.entries.clear();
    s.rows.clear();
    s.tmax.clear();
    s.pre.clear();
    s.slot.clear();
    s.slot.resize(rays.len(), u32::MAX);
    let root_box = root.bounds();
    for (i, ray) in rays.iter().enumerate() {
        let (o, inv) = (ray.origin, ray.inv_dir);
        s.rows
            .push([o.x, o.y, o.z, inv.x, inv.y, inv.z, ray.tmin, 0.0]);
        s.tmax.push(ray.tmax);
        s.pre.push(leaves.prepare(ray));
        if ray.validate().is_err() {
            continue;
        }
        if let Some(t) = root_box.intersect(ray, ray.tmax) {
            // Counted as the one-ray walk counts it: the root's box once
            // it is hit.
            counts.of(i).boxes(1);
            s.entries.push(Entry { ray: i as u32, t });
        }
    }
    if !s.entries.is_empty() {
        s.stack.push((0, 0));
    }
    while let Some((node, first)) = s.stack.pop() {
        let first = first as usize;
        let index = node as usize;
        let n = &nodes[index];
        if !n.is_leaf() && s.entries.len() - first >= single_below {
            // Drops the rays that their closest hits cull as it tests them.
            split::<O, K, C>(nodes, index, rays, s, first, counts);
            continue;
        }
        // The stream's rays that the closest hits so far leave in it.
        let mut live = first;
        for k in first..s.entries.len() {
            let e = s.entries[k];
            if e.t <= s.tmax[e.ray as usize] * FAR_SCALE {
                s.entries[live] = e;
                live += 1;
            }
        }
        s.entries.truncate(live);
        if let Some(items) = n.leaf_range() {
            for e in &s.entries[first..] {
                let c = counts.of(e.ray as usize);
                c.node();
                c.prims(items.len() as u64);
            }
            if s.entries.len() - first >= LEAF_LANES_FROM {
                test_leaf::<T, K, ANY>(leaves, items, rays, s, first, hits);
                s.entries.truncate(first);
                continue;
            }
            for e in s.entries.drain(first..) {
                let r = e.ray as usize;
                let before = hits[r].map(|h| (h.prim, h.t.to_bits()));
                let (pre, ray) = (&s.pre[r], &rays[r]);
                let found =
                    leaves.test::<ANY>(pre, ray, items.clone(), &mut hits[r], &mut s.tmax[r]);
                if ANY && found {
                    // Occluded: out of every stream.
                    s.tmax[r] = f32::NEG_INFINITY;
                } else if hits[r].map(|h| (h.prim, h.t.to_bits())) != before {
                    // Found by the one-ray test: final already.
                    s.slot[r] = u32::MAX;
                }
            }
            continue;
        }
        // An inner node whose stream has thinned out: one ray at a time.
        for e in s.entries.drain(first..) {
            let r = e.ray as usize;
            let before = hits[r].map(|h| (h.prim, h.t.to_bits()));
            hits[r] = walk::<Node, T, O, ANY, _>(
                nodes,
                leaves,
                &rays[r],
                &s.pre[r],
                node,
                hits[r],
                counts.of(r),
            );
            if ANY && hits[r].is_some() {
                s.tmax[r] = f32::NEG_INFINITY;
            } else if let Some(h) = hits[r]
                && before != Some((h.prim, h.t.to_bits()))
            {
                // Found by the one-ray test: final already.
                s.tmax[r] = h.t;
                s.slot[r] = u32::MAX;
            }
        }
    }
    if T::FINALIZES && !ANY {
        for (r, h) in hits.iter_mut().enumerate() {
            if let Some(hit) = *h {
                *h = Some(leaves.finalize(s.slot[r], &rays[r], hit));
            }
        }
    }
}

/// Tests the leaf `items` against the stream's rays (the entries from
/// `first` on), `K::LANES` at a time with the packet form of the leaf test,
/// whose lanes answer as the one-ray test does, bit for bit.
#[inline(always)]
fn test_leaf<T: PacketLeafTest, K: Lanes, const ANY: bool>(
    leaves: &T,
    items: std::ops::Range<usize>,
    rays: &[Ray],
    s: &mut StreamScratch<T::Prepared>,
    first: usize,
    hits: &mut [Option<Hit>],
) {
    for group in s.entries[first..].chunks(K::LANES) {
        let n = group.len();
        let row = |k: usize| group.get(k).map_or(PAD_ROW, |e| s.rows[e.ray as usize]);
        let cols = K::transpose_rows(row);
        let ray_of = |k: usize| group.get(k).map(|e| &rays[e.ray as usize]);
        let dir = |a: usize| K::from_fn(|k| ray_of(k).map_or(1.0, |r| r.dir[a]));
        let dir = V3::new(dir(0), dir(1), dir(2));
        let lane = |k: usize| group.get(k).map(|e| e.ray as usize);
        let best = |k: usize| lane(k).and_then(|r| hits[r]);
        let valid = K::mask_from_bits(((1u64 << n) - 1) as u32);
        let inv_dir = V3::new(cols[3], cols[4], cols[5]);
        let origin = V3::new(cols[0], cols[1], cols[2]);
        let mut chunk = [RayChunk {
            origin,
            dir,
            inv_dir,
            tmin: cols[6],
            tmax: K::from_fn(|k| lane(k).map_or(f32::NEG_INFINITY, |r| s.tmax[r])),
            valid,
            neg: [
                inv_dir.x.sign_negative(),
                inv_dir.y.sign_negative(),
                inv_dir.z.sign_negative(),
            ],
            prim: ids_from_fn::<K>(|k| best(k).map_or(NO_HIT, |h| h.prim)),
            slot: ids_from_fn::<K>(|k| match lane(k) {
                Some(r) if T::SLOT_IS_INSTANCE => hits[r].map_or(u32::MAX, |h| h.instance),
                Some(r) => s.slot[r],
                None => u32::MAX,
            }),
            u: K::from_fn(|k| best(k).map_or(0.0, |h| h.u)),
            v: K::from_fn(|k| best(k).map_or(0.0, |h| h.v)),
        }];
        let pre = [leaves.prepare_lanes(&origin, &dir)];
        let mut alive = 1;
        leaves.test_chunks::<K, 1, ANY, NoCount>(
            &mut chunk,
            &pre,
            &[valid],
            1,
            items.clone(),
            &mut alive,
            &mut NoCount,
        );
        let c = &chunk[0];
        for (k, e) in group.iter().enumerate() {
            let r = e.ray as usize;
            let prim = K::ids_lane(c.prim, k);
            if ANY && prim != NO_HIT {
                // Occluded: out of every stream.
                hits[r] = Some(Hit::new(prim, c.tmax.lane(k), 0.0, 0.0));
                s.tmax[r] = f32::NEG_INFINITY;
            } else if prim != NO_HIT {
                let t = c.tmax.lane(k);
                let hit = Hit::new(prim, t, c.u.lane(k), c.v.lane(k));
                let slot = K::ids_lane(c.slot, k);
                hits[r] = Some(if T::SLOT_IS_INSTANCE {
                    hit.in_instance(slot)
                } else {
                    hit
                });
                s.tmax[r] = t;
                s.slot[r] = slot;
            }
        }
    }
}

/// Id lanes from a function of the lane.
#[inline(always)]
fn ids_from_fn<K: Lanes>(f: impl Fn(usize) -> u32) -> K::Ids {
    let mut ids = K::ids_splat(0);
    for k in 0..K::LANES {
        K::ids_set_lane(&mut ids, k, f(k));
    }
    ids
}

/// Splits the stream of `nodes[index]` (the entries from `first` on) into
/// its children's streams, pushed in the order the module docs give. The
/// rays are tested `K::LANES` at a time against each child's box.
#[inline(always)]
fn split<O: ChildOrder, K: Lanes, C: RayCounts + ?Sized>(
    nodes: &[Node],
    index: usize,
    rays: &[Ray],
    s: &mut StreamScratch<impl Copy>,
    first: usize,
    counts: &mut C,
) {
    let node = &nodes[index];
    let (left, right) = (index + 1, node.index as usize);
    let (left_box, right_box) = (&nodes[left], &nodes[right]);
    let axis = node.axis();
    s.left_only.clear();
    s.right_only.clear();
    s.left_first.clear();
    s.right_first.clear();
    let mut t_left = [0.0f32; MAX_LANES];
    let mut t_right = [0.0f32; MAX_LANES];
    for group in s.entries[first..].chunks(K::LANES) {
        let row = |k: usize| group.get(k).map_or(PAD_ROW, |e| s.rows[e.ray as usize]);
        let cols = K::transpose_rows(row);
        let tmax = K::from_fn(|k| {
            group
                .get(k)
                .map_or(f32::NEG_INFINITY, |e| s.tmax[e.ray as usize])
        });
        // The rays that their closest hits so far leave in the stream, as
        // the one-ray walk drops a popped node.
        let entry = K::from_fn(|k| group.get(k).map_or(f32::INFINITY, |e| e.t));
        let live = entry.le(tmax * K::splat(FAR_SCALE)).bits();
        let (hit_left, tl) = lane_entry(&cols, tmax, left_box);
        let (hit_right, tr) = lane_entry(&cols, tmax, right_box);
        tl.store(&mut t_left);
        tr.store(&mut t_right);
        let (hit_left, hit_right) = (hit_left.bits() & live, hit_right.bits() & live);
        for (k, e) in group.iter().enumerate() {
            if (live >> k) & 1 == 0 {
                continue;
            }
            let c = counts.of(e.ray as usize);
            c.node();
            c.boxes(2);
            let (a, b) = (t_left[k], t_right[k]);
            match ((hit_left >> k) & 1 != 0, (hit_right >> k) & 1 != 0) {
                (true, true) => {
                    let negative = rays[e.ray as usize].sign[axis] != 0;
                    let (kl, kr) = binary_keys(negative, a, b);
                    let both = Both {
                        ray: e.ray,
                        t_left: a,
                        t_right: b,
                    };
                    if O::before(kl, kr) {
                        s.left_first.push(both);
                    } else {
                        s.right_first.push(both);
                    }
                }
                (true, false) => s.left_only.push(Entry { ray: e.ray, t: a }),
                (false, true) => s.right_only.push(Entry { ray: e.ray, t: b }),
                (false, false) => {}
            }
        }
    }
    s.entries.truncate(first);
    let both = s.left_first.len() + s.right_first.len();
    let entering_left = s.left_only.len() + both;
    let entering_right = s.right_only.len() + both;
    let (stack, entries) = (&mut s.stack, &mut s.entries);
    if entering_left >= entering_right {
        // a = left, b = right.
        push(
            stack,
            entries,
            right,
            s.left_first.iter().map(Both::at_right),
        );
        let all_left = s.left_only.iter().copied();
        let all_left = all_left
            .chain(s.left_first.iter().map(Both::at_left))
            .chain(s.right_first.iter().map(Both::at_left));
        push(stack, entries, left, all_left);
        let near_right = s.right_only.iter().copied();
        let near_right = near_right.chain(s.right_first.iter().map(Both::at_right));
        push(stack, entries, right, near_right);
    } else {
        // a = right, b = left.
        push(
            stack,
            entries,
            left,
            s.right_first.iter().map(Both::at_left),
        );
        let all_right = s.right_only.iter().copied();
        let all_right = all_right
            .chain(s.right_first.iter().map(Both::at_right))
            .chain(s.left_first.iter().map(Both::at_right));
        push(stack, entries, right, all_right);
        let near_left = s.left_only.iter().copied();
        let near_left = near_left.chain(s.left_first.iter().map(Both::at_left));
        push(stack, entries, left, near_left);
    }
}

/// Pushes the stream `rays` for `node`, unless it is empty.
#[inline(always)]
fn push(
    stack: &mut Vec<(u32, u32)>,
    entries: &mut Vec<Entry>,
    node: usize,
    rays: impl Iterator<Item = Entry>,
) {
    let start = entries.len();
    entries.extend(rays);
    if entries.len() > start {
        stack.push((node as u32, start as u32));
    }
}

/// Rays per stream in the registry's names: the batch size that traced
/// fastest in a sweep (papers.md, "Ray streams").
pub const DEFAULT_STREAM_RAYS: usize = 16384;

/// The switch to single rays when a name gives none: streams of fewer
/// rays finish one ray at a time (papers.md, "Ray streams").
pub const DEFAULT_SINGLE_BELOW: u32 = 8;

/// Closest hits of `rays` in the binary tree `nodes` with leaves `leaves`,
/// traced as streams of `stream_rays` rays ([`trace_stream`] on each
/// batch, one scratch for all).
pub(crate) fn trace_in_streams<T: PacketLeafTest, O: ChildOrder, K: Lanes>(
    nodes: &[Node],
    leaves: &T,
    rays: &[Ray],
    hits: &mut [Option<Hit>],
    stream_rays: usize,
    single_below: usize,
) {
    assert_eq!(rays.len(), hits.len(), "one hit per ray");
    let mut scratch = StreamScratch::default();
    let n = stream_rays.max(1);
    for (r, h) in rays.chunks(n).zip(hits.chunks_mut(n)) {
        trace_stream::<_, O, K, _, false>(
            nodes,
            leaves,
            r,
            h,
            single_below,
            &mut scratch,
            &mut NoCount,
        );
    }
}

/// Occlusion of `rays` in `nodes` with `leaves`, traced as streams as in
/// [`trace_in_streams`]: `occluded[i]` is whether ray `i` hits anything.
pub(crate) fn occluded_in_streams<T: PacketLeafTest, O: ChildOrder, K: Lanes>(
    nodes: &[Node],
    leaves: &T,
    rays: &[Ray],
    occluded: &mut [bool],
    stream_rays: usize,
    single_below: usize,
) {
    assert_eq!(rays.len(), occluded.len(), "one answer per ray");
    let mut scratch = StreamScratch::default();
    let n = stream_rays.max(1);
    let mut hits = vec![None; n.min(rays.len())];
    for (r, o) in rays.chunks(n).zip(occluded.chunks_mut(n)) {
        let h = &mut hits[..r.len()];
        trace_stream::<_, O, K, _, true>(
            nodes,
            leaves,
            r,
            h,
            single_below,
            &mut scratch,
            &mut NoCount,
        );
        for (o, h) in o.iter_mut().zip(h.iter()) {
            *o = h.is_some();
        }
    }
}

impl<P: crate::geometry::Primitive, I: crate::geometry::PacketIntersector<P>> super::Bvh<P, I> {
    /// Closest hits of `rays` traced as streams of `stream_rays` rays
    /// (dynamic ray stream traversal, [`self`](mod@self)), children in order
    /// `O`: the hits of [`super::Bvh::closest_hit`], bit for bit. Streams
    /// thinned below `single_below` rays finish one ray at a time.
    pub fn trace_streams<O: ChildOrder, K: Lanes>(
        &self,
        rays: &[Ray],
        hits: &mut [Option<Hit>],
        stream_rays: usize,
        single_below: usize,
    ) {
        trace_in_streams::<_, O, K>(
            &self.nodes,
            &self.leaves,
            rays,
            hits,
            stream_rays,
            single_below,
        )
    }

    /// Occlusion of `rays` traced as streams: `occluded[i]` is
    /// [`super::Bvh::any_hit`] of ray `i`.
    pub fn occluded_streams<O: ChildOrder, K: Lanes>(
        &self,
        rays: &[Ray],
        occluded: &mut [bool],
        stream_rays: usize,
        single_below: usize,
    ) {
        occluded_in_streams::<_, O, K>(
            &self.nodes,
            &self.leaves,
            rays,
            occluded,
            stream_rays,
            single_below,
        )
    }

    /// [`super::Bvh::trace_streams`], also counting each ray's work into
    /// `counters` (one per ray).
    pub fn trace_streams_counted<O: ChildOrder, K: Lanes>(
        &self,
        rays: &[Ray],
        hits: &mut [Option<Hit>],
        stream_rays: usize,
        single_below: usize,
        counters: &mut [TraversalCounters],
    ) {
        assert_eq!(rays.len(), counters.len(), "one counter per ray");
        let mut scratch = StreamScratch::default();
        let n = stream_rays.max(1);
        let chunks = rays.chunks(n).zip(hits.chunks_mut(n));
        for ((r, h), c) in chunks.zip(counters.chunks_mut(n)) {
            trace_stream::<_, O, K, _, false>(
                &self.nodes,
                &self.leaves,
                r,
                h,
                single_below,
                &mut scratch,
                c,
            );
        }
    }
}
