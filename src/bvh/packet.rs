//! BVH traversal for ray packets.
//!
//! One kernel for every lane width and packet size:
//! - **Large coherent packets** (several SIMD registers, e.g. 16 × f32x16 =
//!   256 rays): the "first active ray" traversal of Wald, Boulos and Shirley
//!   2007, over chunks of `K::LANES` rays. The packet carries the set of
//!   chunks that hit the node's ancestors. At an interior node the chunks of
//!   the set are tested in order until one hits the box, which makes the
//!   packet descend; the chunks that missed before it leave the set for the
//!   whole subtree, the untested ones stay. When the first chunk tested
//!   misses, an interval-arithmetic bound of the whole packet (the same
//!   paper; Reshetov, Soupikov and Hurley 2005 use a frustum to the same
//!   end) may reject the node before the other chunks are tested. Leaves
//!   test every chunk of the set, and primitives only against the chunks
//!   whose box test passed, each lane's hit masked by its own box test;
//!   with [`PacketOptions::packed_leaves`] the lanes that passed are first
//!   compacted into full registers (`PacketLeafTest::test_packed`).
//! - **Single-register packets** (4, 8 or 16 lanes) with the hybrid fallback
//!   of Benthin, Wald, Woop, Ernst and Mark 2012 ("Combining single and packet
//!   ray tracing for arbitrary ray distributions on the Intel MIC
//!   architecture"): when fewer than `threshold` lanes hit an interior
//!   node, each of them finishes that subtree on the scalar kernel.
//!
//! The kernel is a function of the binary tree's nodes and a leaf test in
//! lane form ([`PacketLeafTest`], `bvh/packet_leaf.rs`), whose scalar form
//! the hybrid fallback's walk takes.
//!
//! Children are entered in the packet's order along the node's split axis
//! ([`PacketOrder`]); there is no per-ray distance culling on the stack, as
//! each node's box is tested against every lane's current `tmax` on entry.
//! Every lane test is the scalar test's arithmetic, lane by lane, and the
//! tie rule (lower id at equal t) makes the closest hit independent of the
//! visit order, so packets return exactly the scalar hits.

use super::Bvh;
use super::build::MAX_DEPTH;
use super::leaf::PrimLeaves;
use super::node::Node;
use super::order::{ChildOrder, LeftFirst, ReversedSign, SignOrdered};
use super::packet_box::{BoxPlanes, PacketInfo};
use super::packet_leaf::{PackScratch, PacketLeafTest};
use super::traverse::TraversalCounters;
use super::traverse::walk;
use crate::count::{NoCount, lane_share};
use crate::geometry::{PacketIntersector, Primitive};
use crate::hits::{HitColumns, HitSink, NO_HIT};
use crate::packet::{RayChunk, RayStream};
use crate::ray::{Hit, Ray};
use crate::scene::CameraBasis;
use crate::simd::{Lanes, Mask, V3};
use crate::work::{RayWork, WorkBasis};
use glam::Vec3;

/// How packets are traced, beyond their shape.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PacketOptions {
    /// Single-register packets only: hand subtrees to the scalar kernel when
    /// fewer lanes than this hit an interior node (Benthin et al. 2012; 0:
    /// never).
    pub hybrid_threshold: u32,
    /// Packets of several chunks only: at a leaf, pack the chunks' active
    /// lanes into full registers before the primitive tests when that saves
    /// register tests (`PacketLeafTest::test_packed`, ray compaction).
    pub packed_leaves: bool,
}

/// A child order that packets can follow.
pub trait PacketOrder: ChildOrder {
    /// `true` to enter the left child first.
    fn left_first_packet(info: &PacketInfo, axis: usize) -> bool;
}

impl PacketOrder for LeftFirst {
    #[inline(always)]
    fn left_first_packet(_: &PacketInfo, _: usize) -> bool {
        true
    }
}

impl PacketOrder for SignOrdered {
    /// The packet's order sign (see [`PacketInfo::order_neg`]): the shared
    /// sign when the lanes agree on the axis, else the sign of their summed
    /// direction.
    #[inline(always)]
    fn left_first_packet(info: &PacketInfo, axis: usize) -> bool {
        !info.order_neg[axis]
    }
}

impl PacketOrder for ReversedSign {
    #[inline(always)]
    fn left_first_packet(info: &PacketInfo, axis: usize) -> bool {
        info.order_neg[axis]
    }
}

/// Work counters of packet traversal (SIMD utilization).
///
/// A lane is *live* at a box test when it passed the chunk's previous box
/// test on the path from the root (or is a valid ray, at the root): the
/// lanes whose answer the test can change, as a packet tracer's active mask
/// holds them (Benthin et al. 2012 count SIMD utilization this way). A lane
/// that missed an ancestor's box still takes part in the arithmetic but
/// cannot hit a box inside it, so it is idle.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PacketCounters {
    /// Chunk-against-box tests, the live lanes in them, and the lanes that
    /// hit.
    pub box_tests: u64,
    pub box_live_lanes: u64,
    pub box_lanes: u64,
    /// Chunk-against-primitive tests and the lanes that took part.
    pub prim_tests: u64,
    pub prim_lanes: u64,
    /// Lanes handed to the scalar kernel by the hybrid fallback.
    pub scalar_lanes: u64,
    /// Nodes entered by the packet.
    pub nodes: u64,
    /// Each chunk's live lanes as they were when each stack entry of the
    /// current packet was pushed (lane bits per chunk).
    live_stack: Vec<[u32; 32]>,
    /// Work per lane, kept only when made by [`PacketCounters::per_ray`].
    tally: Option<LaneTally>,
}

/// The current packet's work per lane and per chunk, and every traced
/// ray's work. A register does the arithmetic of all its lanes, so a lane
/// is charged every node its chunk visits and every primitive test of a
/// register it sits in.
#[derive(Clone, Debug, PartialEq)]
struct LaneTally {
    lanes: usize,
    /// Per chunk: nodes visited and primitive tests.
    chunk_nodes: Vec<u32>,
    chunk_prims: Vec<u32>,
    /// Per lane of the packet (chunk-major): its chunk's primitive tests in
    /// which it was active; tests in registers packed from active lanes;
    /// nodes and primitive tests of the scalar fallback.
    active_prims: Vec<u32>,
    packed_prims: Vec<u32>,
    scalar_nodes: Vec<u32>,
    scalar_prims: Vec<u32>,
    work: RayWork,
}

impl LaneTally {
    /// Makes room for chunk `chunk`'s lanes.
    fn reach(&mut self, chunk: usize) {
        if self.chunk_nodes.len() <= chunk {
            self.chunk_nodes.resize(chunk + 1, 0);
            self.chunk_prims.resize(chunk + 1, 0);
            for v in [
                &mut self.active_prims,
                &mut self.packed_prims,
                &mut self.scalar_nodes,
                &mut self.scalar_prims,
            ] {
                v.resize((chunk + 1) * self.lanes, 0);
            }
        }
    }
}

impl PacketCounters {
    /// Counters that also keep the work of each of `rays` rays traced in
    /// `lanes`-wide chunks ([`crate::work`]; taken by
    /// [`PacketCounters::take_work`]).
    pub fn per_ray(rays: usize, lanes: usize) -> Self {
        PacketCounters {
            tally: Some(LaneTally {
                lanes,
                chunk_nodes: Vec::new(),
                chunk_prims: Vec::new(),
                active_prims: Vec::new(),
                packed_prims: Vec::new(),
                scalar_nodes: Vec::new(),
                scalar_prims: Vec::new(),
                work: RayWork::zeros(rays, "nodes", WorkBasis::Lane, true),
            }),
            ..Default::default()
        }
    }

    /// The work per ray kept since [`PacketCounters::per_ray`].
    pub fn take_work(&mut self) -> Option<RayWork> {
        self.tally.take().map(|t| t.work)
    }

    /// Share of live lanes per box test, for `lanes`-wide chunks: the SIMD
    /// utilization of the box tests.
    pub fn box_utilization(&self, lanes: usize) -> f64 {
        lane_share(self.box_live_lanes, self.box_tests, lanes)
    }
    /// Share of lanes that hit per box test (at most the utilization).
    pub fn box_hit_share(&self, lanes: usize) -> f64 {
        lane_share(self.box_lanes, self.box_tests, lanes)
    }
    /// Share of active lanes per primitive test.
    pub fn prim_utilization(&self, lanes: usize) -> f64 {
        lane_share(self.prim_lanes, self.prim_tests, lanes)
    }
}

/// Lane bits, lowest first.
fn bits_of(mut mask: u32) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        (mask != 0).then(|| {
            let i = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            i
        })
    })
}

/// What packet traversal reports to its counter. Lane sets are bit masks
/// of one chunk's lanes; `chunk` is the chunk's place in the packet.
pub(crate) trait TreePacketCount {
    /// Whether the counts are kept (the live-lane bookkeeping is skipped
    /// otherwise).
    const COUNTS: bool = false;
    #[inline(always)]
    fn box_test(&mut self, _chunk: usize, _live: u32, _hit: u32) {}
    #[inline(always)]
    fn prim_test(&mut self, _chunk: usize, _active: u32) {}
    /// One register test of lanes packed from several chunks: each entry is
    /// a lane's `(chunk, lane)`.
    #[inline(always)]
    fn packed_prim_test(&mut self, _lanes: &[(u8, u8)]) {}
    /// Lane `lane` of chunk `chunk` finished a subtree on the scalar kernel
    /// with the work `work`.
    #[inline(always)]
    fn scalar(&mut self, _chunk: usize, _lane: usize, _work: TraversalCounters) {}
    /// The packet enters a node with the chunks `active`.
    #[inline(always)]
    fn node(&mut self, _active: u32) {}
    /// Keeps the chunks' live lanes for the stack entry at `depth`.
    #[inline(always)]
    fn push_live(&mut self, _depth: usize, _live: &[u32]) {}
    /// The chunks' live lanes kept for the stack entry at `depth`.
    #[inline(always)]
    fn pop_live(&mut self, _depth: usize, _live: &mut [u32]) {}
    /// The packet whose lanes are the rays `ids` (chunk-major) is done.
    #[inline(always)]
    fn packet_done(&mut self, _ids: &[u32]) {}
}

impl TreePacketCount for NoCount {}

impl TreePacketCount for PacketCounters {
    const COUNTS: bool = true;
    fn box_test(&mut self, _chunk: usize, live: u32, hit: u32) {
        self.box_tests += 1;
        self.box_live_lanes += live.count_ones() as u64;
        self.box_lanes += hit.count_ones() as u64;
    }
    fn prim_test(&mut self, chunk: usize, active: u32) {
        self.prim_tests += 1;
        self.prim_lanes += active.count_ones() as u64;
        if let Some(t) = &mut self.tally {
            t.reach(chunk);
            t.chunk_prims[chunk] += 1;
            for i in bits_of(active) {
                t.active_prims[chunk * t.lanes + i] += 1;
            }
        }
    }
    fn packed_prim_test(&mut self, lanes: &[(u8, u8)]) {
        self.prim_tests += 1;
        self.prim_lanes += lanes.len() as u64;
        if let Some(t) = &mut self.tally {
            for &(c, i) in lanes {
                t.reach(c as usize);
                t.packed_prims[c as usize * t.lanes + i as usize] += 1;
            }
        }
    }
    fn scalar(&mut self, chunk: usize, lane: usize, work: TraversalCounters) {
        self.scalar_lanes += 1;
        if let Some(t) = &mut self.tally {
            t.reach(chunk);
            t.scalar_nodes[chunk * t.lanes + lane] += work.nodes as u32;
            t.scalar_prims[chunk * t.lanes + lane] += work.prims as u32;
        }
    }
    fn node(&mut self, active: u32) {
        self.nodes += 1;
        if let Some(t) = &mut self.tally {
            for c in bits_of(active) {
                t.reach(c);
                t.chunk_nodes[c] += 1;
            }
        }
    }
    fn push_live(&mut self, depth: usize, live: &[u32]) {
        if self.live_stack.len() <= depth {
            self.live_stack.resize(depth + 1, [0; 32]);
        }
        self.live_stack[depth][..live.len()].copy_from_slice(live);
    }
    fn pop_live(&mut self, depth: usize, live: &mut [u32]) {
        live.copy_from_slice(&self.live_stack[depth][..live.len()]);
    }
    fn packet_done(&mut self, ids: &[u32]) {
        let Some(t) = &mut self.tally else { return };
        for (j, &ray) in ids.iter().enumerate() {
            let c = j / t.lanes;
            let ray = ray as usize;
            t.reach(c);
            let (packed, chunk_prims) = (t.packed_prims[j], t.chunk_prims[c]);
            t.work.steps[ray] = (t.chunk_nodes[c] + t.scalar_nodes[j]) as f32;
            t.work.prims[ray] = (chunk_prims + packed + t.scalar_prims[j]) as f32;
            if let Some(l) = &mut t.work.lanes {
                // No primitive test in a register with this lane: no share.
                l[ray] = match chunk_prims + packed {
                    0 => f32::NAN,
                    tests => (t.active_prims[j] + packed) as f32 / tests as f32,
                };
            }
        }
        for v in [&mut t.chunk_nodes, &mut t.chunk_prims] {
            v.fill(0);
        }
        for v in [
            &mut t.active_prims,
            &mut t.packed_prims,
            &mut t.scalar_nodes,
            &mut t.scalar_prims,
        ] {
            v.fill(0);
        }
    }
}

/// Lane `i` of a chunk as a scalar ray with the lane's current `tmax`: the
/// chunk's reciprocals are the same IEEE divisions as [`Ray::new`]'s, so
/// they are taken as they are, bit for bit.
#[inline]
pub(crate) fn lane_ray<K: Lanes>(c: &RayChunk<K>, i: usize) -> Ray {
    let lane = |v: &V3<K>| Vec3::new(v.x.lane(i), v.y.lane(i), v.z.lane(i));
    Ray::with_reciprocal(
        lane(&c.origin),
        lane(&c.dir),
        lane(&c.inv_dir),
        c.tmin.lane(i),
        c.tmax.lane(i),
    )
}

/// Traces a packet of `R` chunks in place through the binary tree `nodes`
/// with the leaf test `leaves`: each valid lane ends with its closest hit
/// in `prim` ([`NO_HIT`] for none), `tmax`, `u`, `v` (before
/// [`PacketLeafTest::finalize`]). `opts.hybrid_threshold > 0`
/// (single-chunk packets only) hands subtrees to the scalar walk, with the
/// same leaf test, when fewer lanes than that hit an interior node.
///
/// With `ANY` (occlusion), a lane stops at its first hit: it keeps that
/// primitive in `prim` and its interval is emptied, so no later box or
/// primitive test accepts it; chunks whose lanes are all done leave the
/// traversal, and the packet stops when none is left.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn trace_chunks<
    T: PacketLeafTest,
    K: Lanes,
    O: PacketOrder,
    const R: usize,
    const ANY: bool,
    C: TreePacketCount,
>(
    nodes: &[Node],
    leaves: &T,
    chunks: &mut [RayChunk<K>; R],
    pre: &mut [T::LanePrepared<K>; R],
    scratch: &mut PackScratch,
    info: &PacketInfo,
    opts: PacketOptions,
    counter: &mut C,
) {
    if nodes.is_empty() || info.valid == 0 {
        return;
    }
    // Chunks whose per-ray constants are in `pre`: prepared on their
    // first leaf, so chunks that reach none (background) never are.
    let mut prepared = 0u32;
    const { assert!(R <= 32, "chunk sets are u32 bit masks") };
    // Chunks with a valid lane: the others can never hit anything.
    let mut active = 0u32;
    for (c, chunk) in chunks.iter().enumerate() {
        active |= (chunk.valid.any() as u32) << c;
    }
    // Chunks with a lane still looking for a hit (any-hit only).
    let mut alive = active;
    // Counting only: each chunk's live lanes on the current path (the
    // counter keeps them per stack entry).
    let mut live = [0u32; R];
    if C::COUNTS {
        for (l, chunk) in live.iter_mut().zip(chunks.iter()) {
            *l = chunk.valid.bits();
        }
    }
    // Each chunk's box-test lanes at the current node, written for the
    // chunks that hit it and read for no other (so it is not cleared from
    // node to node: that was a 1 KB memset per node for 32 × 8 lanes).
    let mut masks = [K::mask_splat(false); R];
    // (node, chunks whose rays hit its parent) still to visit.
    let mut stack = [(0u32, 0u32); MAX_DEPTH];
    let mut sp = 0usize;
    let mut node = 0usize;
    loop {
        let nd = &nodes[node];
        counter.node(active);
        // Start fetching what comes after the box tests: a leaf's
        // primitives, or an interior node's children (the left one is
        // the next node, the right one anywhere).
        if let Some(items) = nd.leaf_range() {
            leaves.prefetch(items);
        } else {
            crate::simd::prefetch(&nodes[nd.index as usize]);
            crate::simd::prefetch(&nodes[node + 1]);
        }
        // Box test the chunks of the set in order: at an interior node
        // until one hits, at a leaf all of them. Chunks that miss leave
        // the set for the node's subtree. When the first of several
        // misses, the interval bound may reject the whole packet first.
        let planes = BoxPlanes::<K>::new(nd.min, nd.max, info.uniform_neg);
        let mut hit = 0u32;
        let mut rest = active;
        let mut first = true;
        while rest != 0 {
            let c = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let m = chunks[c].box_mask(&planes, info.finite_inv);
            counter.box_test(c, live[c], m.bits());
            if C::COUNTS {
                live[c] &= m.bits();
            }
            if !first && nd.is_leaf() {
                // A leaf tests every chunk: no branch on each answer.
                masks[c] = m;
                hit |= (m.any() as u32) << c;
                continue;
            }
            if m.any() {
                hit |= 1 << c;
                masks[c] = m;
                if !nd.is_leaf() {
                    // First-active-ray traversal: one hitting chunk is
                    // enough to descend; the untested ones stay in the set.
                    hit |= rest;
                    break;
                }
            } else if first && rest.count_ones() >= IA_MIN_CHUNKS && info.rejects(nd.min, nd.max) {
                hit = 0;
                break;
            }
            first = false;
        }
        if hit != 0 {
            if R == 1 && !nd.is_leaf() && masks[0].bits().count_ones() < opts.hybrid_threshold {
                // Hybrid: the few active lanes finish this subtree alone.
                // Not at a leaf, whose few primitive tests cost the packet
                // less than handing its lanes over.
                let bits = masks[0].bits();
                let c = &mut chunks[0];
                for i in (0..K::LANES).filter(|i| bits >> i & 1 != 0) {
                    let ray = lane_ray(c, i);
                    let best = Hit::from_lane(c.prim, c.tmax, c.u, c.v, i);
                    let pre = leaves.prepare(&ray);
                    let found = if C::COUNTS {
                        let mut work = TraversalCounters::default();
                        let found = walk::<_, _, O, ANY, _>(
                            nodes,
                            leaves,
                            &ray,
                            &pre,
                            node as u32,
                            best,
                            &mut work,
                        );
                        counter.scalar(0, i, work);
                        found
                    } else {
                        walk::<_, _, O, ANY, _>(
                            nodes,
                            leaves,
                            &ray,
                            &pre,
                            node as u32,
                            best,
                            &mut NoCount,
                        )
                    };
                    if let Some(h) = found.filter(|h| Some(*h) != best) {
                        c.tmax.set_lane(i, h.t);
                        c.u.set_lane(i, h.u);
                        c.v.set_lane(i, h.v);
                        K::ids_set_lane(&mut c.prim, i, h.prim);
                        // The scalar kernel's hit is already final.
                        K::ids_set_lane(&mut c.slot, i, u32::MAX);
                    }
                }
            } else if nd.is_leaf()
                && !ANY
                && R > 1
                && opts.packed_leaves
                && packs_pay(&masks, hit, nd.count() as usize, K::LANES)
            {
                leaves.prepare_chunks(chunks, pre, hit, &mut prepared);
                let items = nd.index as usize..(nd.index + nd.count()) as usize;
                leaves.test_packed(chunks, pre, &masks, hit, items, scratch, counter);
            } else if let Some(items) = nd.leaf_range() {
                leaves.prepare_chunks(chunks, pre, hit, &mut prepared);
                leaves.test_chunks::<K, R, ANY, C>(
                    chunks, pre, &masks, hit, items, &mut alive, counter,
                );
            } else {
                let (left, right) = (node + 1, nd.index as usize);
                let (near, far) = if O::left_first_packet(info, nd.axis()) {
                    (left, right)
                } else {
                    (right, left)
                };
                stack[sp] = (far as u32, hit);
                counter.push_live(sp, &live);
                sp += 1;
                node = near;
                active = hit;
                continue;
            }
        }
        loop {
            if sp == 0 || (ANY && alive == 0) {
                return;
            }
            sp -= 1;
            (node, active) = (stack[sp].0 as usize, stack[sp].1 & alive);
            counter.pop_live(sp, &mut live);
            if active != 0 {
                break;
            }
        }
    }
}

/// Whether a leaf of `prims` primitives is cheaper tested with the active
/// lanes of the chunks `hit` packed into full registers
/// (`PacketLeafTest::test_packed`) than chunk by chunk: when packing saves at least
/// one register test per primitive for every [`PACK_LANES_PER_TEST`] lanes
/// it copies.
#[inline(always)]
fn packs_pay<M: Mask>(masks: &[M], hit: u32, prims: usize, lanes: usize) -> bool {
    let mut active = 0usize;
    let mut rest = hit;
    while rest != 0 {
        let c = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        active += masks[c].bits().count_ones() as usize;
    }
    let saved = hit.count_ones() as usize - active.div_ceil(lanes);
    saved * prims * PACK_LANES_PER_TEST > active
}

/// Lanes copied into a packed register that cost about one register-wide
/// primitive test: chosen among 2 to 16 by timing the bunny's primary rays
/// on AVX-512.
const PACK_LANES_PER_TEST: usize = 8;

/// Loads the rays at SoA `positions` of a stream into a packet's chunks, in
/// place (a packet's chunks are reused from packet to packet), and returns
/// its whole-packet data.
#[inline(always)]
pub(crate) fn load_packet<K: Lanes, const R: usize>(
    chunks: &mut [RayChunk<K>; R],
    rays: &RayStream,
    positions: &[u32],
) -> PacketInfo {
    for (c, chunk) in chunks.iter_mut().enumerate() {
        let lo = (c * K::LANES).min(positions.len());
        let hi = ((c + 1) * K::LANES).min(positions.len());
        *chunk = RayChunk::load(rays, &positions[lo..hi]);
    }
    // Image tiles follow each other in the SoA columns: start fetching the
    // next packet's rays while this one is traced.
    if let Some(&last) = positions.last()
        && rays.image_width.is_some()
    {
        rays.prefetch_run(last as usize + 1, positions.len());
    }
    PacketInfo::of(chunks)
}

/// Chunks still to test, after the first one missed, for which the
/// whole-packet interval bound is tried before testing them one by one.
const IA_MIN_CHUNKS: u32 = 2;

impl<P: Primitive, I: PacketIntersector<P>> Bvh<P, I> {
    /// Closest hits of `rays` traced in packets of `R · K::LANES` rays:
    /// image tiles when `image_width` is given (the rays are a row-major
    /// image), else octant groups, with `opts` ([`PacketOptions`]).
    /// Each hit is written at its ray's SoA position in `hits` (see
    /// [`crate::hits`]), a whole chunk with vector stores.
    pub fn trace_packets_soa<K: Lanes, O: PacketOrder, const R: usize>(
        &self,
        rays: &RayStream,
        hits: &mut HitColumns<'_>,
        image_width: Option<usize>,
        opts: PacketOptions,
    ) {
        assert!(hits.len() >= rays.len(), "a hit position per ray");
        self.trace_packets_impl::<K, O, R, _, _>(rays, hits, image_width, opts, &mut NoCount)
    }

    /// [`Bvh::trace_packets_soa`] with one `Option<Hit>` per ray, in ray
    /// order: each chunk's hits are scattered from its registers to their
    /// rays' entries, with no buffer in between.
    pub fn trace_packets<K: Lanes, O: PacketOrder, const R: usize>(
        &self,
        rays: &RayStream,
        hits: &mut [Option<Hit>],
        image_width: Option<usize>,
        opts: PacketOptions,
    ) {
        assert_eq!(rays.len(), hits.len(), "one hit per ray");
        self.trace_packets_impl::<K, O, R, _, _>(rays, hits, image_width, opts, &mut NoCount)
    }

    /// [`Bvh::trace_packets`], also counting SIMD utilization.
    pub fn trace_packets_counted<K: Lanes, O: PacketOrder, const R: usize>(
        &self,
        rays: &RayStream,
        hits: &mut [Option<Hit>],
        image_width: Option<usize>,
        opts: PacketOptions,
        counters: &mut PacketCounters,
    ) {
        assert_eq!(rays.len(), hits.len(), "one hit per ray");
        self.trace_packets_impl::<K, O, R, _, _>(rays, hits, image_width, opts, counters)
    }

    /// Occlusion for `rays` in packets of `R · K::LANES` rays: `occluded[i]`
    /// is whether ray `i` hits anything in its interval, exactly
    /// [`Bvh::any_hit`] per ray. Packets as in [`Bvh::trace_packets`].
    pub fn occluded_packets<K: Lanes, O: PacketOrder, const R: usize>(
        &self,
        rays: &RayStream,
        occluded: &mut [bool],
        image_width: Option<usize>,
    ) {
        assert_eq!(rays.len(), occluded.len(), "one answer per ray");
        self.trace_each_packet::<K, O, R, true, _>(
            rays,
            image_width,
            PacketOptions::default(),
            &mut NoCount,
            |chunks, ids, _| {
                for (c, lane_ids) in chunks.iter().zip(ids.chunks(K::LANES)) {
                    for (i, &ray) in lane_ids.iter().enumerate() {
                        occluded[ray as usize] = K::ids_lane(c.prim, i) != NO_HIT;
                    }
                }
            },
        );
    }

    /// Loads and traces every packet of `rays` (grouped as in
    /// [`Bvh::trace_packets`]), then hands its chunks, ray ids and SoA
    /// positions to `done`.
    /// One packet's chunks and per-ray constants are reused, in place, for
    /// every packet.
    fn trace_each_packet<
        K: Lanes,
        O: PacketOrder,
        const R: usize,
        const ANY: bool,
        C: TreePacketCount,
    >(
        &self,
        rays: &RayStream,
        image_width: Option<usize>,
        opts: PacketOptions,
        counter: &mut C,
        mut done: impl FnMut(&[RayChunk<K>; R], &[u32], &[u32]),
    ) {
        let mut chunks: [RayChunk<K>; R] = std::array::from_fn(|_| RayChunk::load(rays, &[]));
        let mut pre: [I::LanePrepared<K>; R] =
            std::array::from_fn(|c| I::prepare_lanes(&chunks[c].origin, &chunks[c].dir));
        let mut scratch = PackScratch::new();
        crate::packet::for_each_packet(rays, R * K::LANES, image_width, |ids, positions| {
            let info = load_packet(&mut chunks, rays, positions);
            trace_chunks::<_, K, O, R, ANY, C>(
                &self.nodes,
                &self.leaves,
                &mut chunks,
                &mut pre,
                &mut scratch,
                &info,
                opts,
                counter,
            );
            counter.packet_done(ids);
            done(&chunks, ids, positions);
        });
    }

    fn trace_packets_impl<
        K: Lanes,
        O: PacketOrder,
        const R: usize,
        S: HitSink + ?Sized,
        C: TreePacketCount,
    >(
        &self,
        rays: &RayStream,
        hits: &mut S,
        image_width: Option<usize>,
        opts: PacketOptions,
        counter: &mut C,
    ) {
        self.trace_each_packet::<K, O, R, false, C>(
            rays,
            image_width,
            opts,
            counter,
            |chunks, ids, positions| {
                self.store_hits(chunks, |i| rays.rays[i], ids, positions, hits);
                if let Some(&last) = positions.last()
                    && rays.image_width.is_some()
                {
                    // The next tile's hits go right after this one's.
                    hits.prefetch_after(last as usize, positions.len());
                } else if let (Some(w), Some(&first), false) =
                    (image_width, ids.first(), rays.has_soa())
                {
                    // Rays alone: the hits of the tile to the right (the next
                    // one, or close), a row each in the caller's list.
                    let (tw, th) = crate::packet::tile_shape(R * K::LANES);
                    let (x, y) = (first as usize % w + tw, first as usize / w);
                    let h = rays.len() / w;
                    hits.prefetch_pixels(w, (x, y), ((x + tw).min(w), (y + th).min(h)));
                }
            },
        );
    }

    /// Closest hits of the primary rays of `camera` for its rows from
    /// `first_row` on (as many as `hits` holds, `width` hits a row), in
    /// image tiles of `R · K::LANES` rays whose lanes are made in registers
    /// from the camera basis ([`RayChunk::primary`]): no ray is ever stored.
    /// Hits land in ray order (`(y - first_row) · width + x`), the same,
    /// bit for bit, as tracing [`CameraBasis::rays`].
    pub fn trace_camera<K: Lanes, O: PacketOrder, const R: usize>(
        &self,
        camera: &CameraBasis,
        first_row: u32,
        hits: &mut [Option<Hit>],
        opts: PacketOptions,
    ) {
        let w = camera.width as usize;
        assert!(
            w > 0 && hits.len().is_multiple_of(w),
            "whole rows of the camera's image"
        );
        let rows = hits.len() / w;
        let mut chunks: [RayChunk<K>; R] =
            std::array::from_fn(|_| RayChunk::primary(camera, first_row, &[]));
        let mut pre: [I::LanePrepared<K>; R] =
            std::array::from_fn(|c| I::prepare_lanes(&chunks[c].origin, &chunks[c].dir));
        let mut scratch = PackScratch::new();
        let (tw, _) = crate::packet::tile_shape(R * K::LANES);
        let ray_of = |i: usize| camera.ray((i % w) as u32, first_row + (i / w) as u32);
        let size = R * K::LANES;
        crate::packet::for_each_tile_pixels(
            w,
            rows,
            size,
            true,
            |ids, pixels, (_, ty), (x1, y1)| {
                for (c, chunk) in chunks.iter_mut().enumerate() {
                    let lo = (c * K::LANES).min(ids.len());
                    let hi = ((c + 1) * K::LANES).min(ids.len());
                    *chunk = RayChunk::primary(camera, first_row, &pixels[lo..hi]);
                }
                let info = PacketInfo::of(&chunks);
                trace_chunks::<_, K, O, R, false, _>(
                    &self.nodes,
                    &self.leaves,
                    &mut chunks,
                    &mut pre,
                    &mut scratch,
                    &info,
                    opts,
                    &mut NoCount,
                );
                self.store_hits(&chunks, ray_of, ids, ids, hits);
                hits.prefetch_pixels(w, (x1, ty), ((x1 + tw).min(w), y1));
            },
        );
    }

    /// Writes a traced packet's hits at their rays' SoA `positions` (the
    /// rays `ids`, of which `ray_of` gives the ray).
    #[inline(always)]
    fn store_hits<K: Lanes, const R: usize, S: HitSink + ?Sized>(
        &self,
        chunks: &[RayChunk<K>; R],
        ray_of: impl Fn(usize) -> Ray,
        ids: &[u32],
        positions: &[u32],
        hits: &mut S,
    ) {
        let lanes = ids.chunks(K::LANES).zip(positions.chunks(K::LANES));
        for (c, (lane_ids, lane_positions)) in chunks.iter().zip(lanes) {
            if !<PrimLeaves<P, I> as PacketLeafTest>::FINALIZES {
                hits.store_lanes::<K>(lane_ids, lane_positions, c.prim, c.tmax, c.u, c.v);
                continue;
            }
            for (i, (&ray_index, &position)) in lane_ids.iter().zip(lane_positions).enumerate() {
                let hit = Hit::from_lane(c.prim, c.tmax, c.u, c.v, i).map(|hit| {
                    let slot = K::ids_lane(c.slot, i);
                    self.leaves.finalize(slot, &ray_of(ray_index as usize), hit)
                });
                hits.set_hit(ray_index as usize, position as usize, hit);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packet::RaySoA;
    use wide::f32x8;

    #[test]
    fn lane_rays_are_the_scalar_rays_bit_for_bit() {
        let comps = [1.5, -0.25, 0.0, -0.0, 3e38, -3e38, 1e-39];
        let rays: Vec<Ray> = (0..comps.len().pow(3))
            .map(|k| {
                let c = |j: usize| comps[k / comps.len().pow(j as u32) % comps.len()];
                Ray::new(
                    Vec3::new(c(1), -2.0, 0.5),
                    Vec3::new(c(0), c(1), c(2)),
                    0.0,
                    5.0,
                )
            })
            // The SoA holds valid rays only (others are inert padding); a
            // huge component has a subnormal reciprocal, a subnormal or zero
            // one an infinite.
            .filter(|r| r.validate().is_ok())
            .collect();
        assert!(rays.len() > 100);
        let soa = RaySoA::new(&rays, None);
        let stream = RayStream::new(&rays, &soa);
        let bits = |v: Vec3| v.to_array().map(f32::to_bits);
        for (start, chunk_rays) in (0..rays.len()).step_by(8).zip(rays.chunks(8)) {
            let positions: Vec<u32> = (start as u32..(start + chunk_rays.len()) as u32).collect();
            let chunk = RayChunk::<f32x8>::load(&stream, &positions);
            for (i, r) in chunk_rays.iter().enumerate() {
                let lane = lane_ray(&chunk, i);
                assert_eq!(bits(lane.origin), bits(r.origin), "{r:?}");
                assert_eq!(bits(lane.dir), bits(r.dir), "{r:?}");
                assert_eq!(bits(lane.inv_dir), bits(r.inv_dir), "{r:?}");
                assert_eq!(lane.sign, r.sign, "{r:?}");
                assert_eq!(lane.tmin.to_bits(), r.tmin.to_bits());
                assert_eq!(lane.tmax.to_bits(), r.tmax.to_bits());
            }
        }
    }
}
