//! Packets on wide nodes: one register of rays walks a wide tree together,
//! each of a node's children tested against every lane at once, and the
//! packet hands its lanes to the one-ray wide walk when few are left: the
//! hybrid traversal of Benthin, Wald, Woop, Ernst and Mark 2012 ("Combining
//! single and packet ray tracing for arbitrary ray distributions on the
//! Intel MIC architecture"), on the 4- and 8-wide nodes of Embree's
//! packet kernels (Wald, Woop, Benthin, Johnson and Ernst 2014).
//!
//! - **Nodes.** At an inner node each occupied slot's box is broadcast to
//!   the lanes and tested by the packets' slab test
//!   ([`RayChunk::box_entry`], the scalar test's arithmetic lane by lane),
//!   against each lane's current closest hit. A node of `N` children costs
//!   the packet one box test per occupied slot, where `N` one-ray walks
//!   would each pay a test of all `N` slots.
//! - **Order.** The hit children are entered in the order of the node's
//!   precomputed octant ranks for the packet's octant (the sign of its
//!   summed directions on each axis, [`PacketInfo::order_neg`]), the sign
//!   order the one-ray walk takes; the first is entered, the others are
//!   stacked with their lanes and each lane's entry distance, and a popped
//!   child keeps only the lanes whose closest hit does not lie before their
//!   entry (the one-ray walk's cull, lane by lane).
//! - **Leaves** are tested one lane at a time with the tree's own one-ray
//!   leaf test: a block of 8 triangles against one ray is one register
//!   test, as a triangle against 8 rays would be, and the hit is the
//!   one-ray walk's.
//! - **Hybrid.** A node reached by fewer than `threshold` lanes is finished
//!   by each of them alone, with the one-ray walk ([`walk`]) from that node.
//!
//! Every decision is the one-ray walk's test lane by lane, and the tie rule
//! makes the closest hit independent of the visit order, so a packet's hits
//! are the one-ray walk's, bit for bit.

use super::blocks::{BlockTest, TriangleBlocks};
use super::node::{Handle, RankWord, WideLanes, WideNode};
use super::{WideBlockBvh, WideBvh};
use crate::bvh::BvhStats;
use crate::bvh::SignOrdered;
use crate::bvh::build::MAX_DEPTH;
use crate::bvh::leaf::{LeafTest, PrimLeaves};
use crate::bvh::packet::{lane_ray, load_packet};
use crate::bvh::packet_box::{BoxPlanes, PacketInfo};
use crate::bvh::packet_leaf::PacketLeafTest;
use crate::bvh::traverse::walk;
use crate::bvh::traverse::{TraversalCounters, traverse};
use crate::count::NoCount;
use crate::geometry::{PacketIntersector, Primitive};
use crate::hits::{HitSink, NO_HIT};
use crate::packet::{RayChunk, RayStream, for_each_packet};
use crate::ray::{Hit, Ray};
use crate::simd::{Lanes, Mask};
use glam::Vec3;
use std::ops::Range;

/// A stacked child: its handle, the lanes that hit its box, and each
/// lane's entry distance.
#[derive(Clone, Copy)]
struct Entry<K> {
    handle: u32,
    lanes: u32,
    near: K,
}

/// What one packet's traversal reuses from packet to packet: the stack,
/// and each lane's scalar ray and one-ray leaf constants, made the first
/// time the lane needs them.
pub struct WideScratch<K, P> {
    stack: Vec<Entry<K>>,
    rays: [Ray; 16],
    pre: [P; 16],
    /// Lanes whose `rays` and `pre` are this packet's.
    made: u32,
}

impl<K: Lanes, P: Copy> WideScratch<K, P> {
    /// Scratch for the trees of `leaves` with nodes of `arity` children.
    pub(crate) fn new<L: LeafTest<Prepared = P>>(leaves: &L, arity: usize) -> Self {
        let ray = Ray::new(Vec3::ZERO, Vec3::X, 0.0, 1.0);
        WideScratch {
            stack: Vec::with_capacity((arity - 1) * MAX_DEPTH + 1),
            rays: [ray; 16],
            pre: [leaves.prepare(&ray); 16],
            made: 0,
        }
    }

    /// Lane `i`'s ray (its interval as loaded) and leaf constants.
    #[inline(always)]
    fn lane<L: LeafTest<Prepared = P>>(
        &mut self,
        leaves: &L,
        c: &RayChunk<K>,
        tmax0: K,
        i: usize,
    ) -> (&Ray, &P) {
        if self.made >> i & 1 == 0 {
            let mut ray = lane_ray(c, i);
            ray.tmax = tmax0.lane(i);
            self.pre[i] = leaves.prepare(&ray);
            self.rays[i] = ray;
            self.made |= 1 << i;
        }
        (&self.rays[i], &self.pre[i])
    }
}

/// How a packet on wide nodes tests a leaf: lane by lane with the one-ray
/// test (SoA triangle blocks, one ray against a whole block), or each
/// primitive against every lane at once (primitive leaves, the lane form
/// of their test, as Embree's packet kernels test their leaves).
pub trait WidePacketLeaves: LeafTest + Sized {
    /// Per-packet constants of the lane test, made on the packet's first
    /// leaf.
    type PacketPre<K: Lanes>: Copy;
    /// Whether a hit found in lanes needs [`WidePacketLeaves::finalize`].
    const FINALIZES: bool;
    fn packet_pre<K: Lanes>(&self, c: &RayChunk<K>) -> Self::PacketPre<K>;
    /// Tests the leaf `items` against the lanes `lanes` of `c`, keeping
    /// each lane's closest hit; with `ANY`, a lane that finds a hit leaves
    /// `alive` and its interval is emptied.
    #[allow(clippy::too_many_arguments)]
    fn test_leaf<K: Lanes, const ANY: bool>(
        &self,
        c: &mut RayChunk<K>,
        lanes: u32,
        items: Range<usize>,
        pre: &Self::PacketPre<K>,
        one: &mut WideScratch<K, Self::Prepared>,
        tmax0: K,
        alive: &mut u32,
    );
    /// A lane's final hit from the item `slot` it was found in (`u32::MAX`:
    /// found by a one-ray test, final).
    fn finalize(&self, slot: u32, ray: &Ray, hit: Hit) -> Hit;
    fn bytes(&self) -> usize;
    /// `volley stats` rows describing the leaves.
    fn stat_rows(&self) -> Vec<(&'static str, String)>;
}

impl<BK: Lanes, T: BlockTest> WidePacketLeaves for TriangleBlocks<BK, T> {
    type PacketPre<K: Lanes> = ();
    const FINALIZES: bool = false;

    #[inline(always)]
    fn packet_pre<K: Lanes>(&self, _: &RayChunk<K>) {}

    #[inline(always)]
    fn test_leaf<K: Lanes, const ANY: bool>(
        &self,
        c: &mut RayChunk<K>,
        lanes: u32,
        items: Range<usize>,
        _: &(),
        one: &mut WideScratch<K, Self::Prepared>,
        tmax0: K,
        alive: &mut u32,
    ) {
        let mut rest = lanes;
        while rest != 0 {
            let i = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let old = Hit::from_lane(c.prim, c.tmax, c.u, c.v, i);
            let (mut best, mut tmax) = (old, c.tmax.lane(i));
            let (ray, pre) = one.lane(self, c, tmax0, i);
            self.test::<ANY>(pre, ray, items.clone(), &mut best, &mut tmax);
            if let Some(h) = best.filter(|_| best != old) {
                set_lane(c, i, h);
                if ANY {
                    c.tmax.set_lane(i, f32::NEG_INFINITY);
                    *alive &= !(1 << i);
                }
            }
        }
    }

    fn finalize(&self, _: u32, _: &Ray, hit: Hit) -> Hit {
        hit
    }

    fn bytes(&self) -> usize {
        TriangleBlocks::bytes(self)
    }

    fn stat_rows(&self) -> Vec<(&'static str, String)> {
        vec![
            ("leaves", "SoA triangle blocks, tested lane by lane".into()),
            ("triangle blocks", self.blocks.len().to_string()),
            ("block lanes", BK::LANES.to_string()),
            ("block lane fill", format!("{:.1}%", 100.0 * self.fill())),
        ]
    }
}

impl<P: Primitive, I: PacketIntersector<P>> WidePacketLeaves for PrimLeaves<P, I> {
    type PacketPre<K: Lanes> = I::LanePrepared<K>;
    const FINALIZES: bool = I::FINALIZES;

    #[inline(always)]
    fn packet_pre<K: Lanes>(&self, c: &RayChunk<K>) -> I::LanePrepared<K> {
        I::prepare_lanes(&c.origin, &c.dir)
    }

    #[inline(always)]
    fn test_leaf<K: Lanes, const ANY: bool>(
        &self,
        c: &mut RayChunk<K>,
        lanes: u32,
        items: Range<usize>,
        pre: &I::LanePrepared<K>,
        _: &mut WideScratch<K, Self::Prepared>,
        _: K,
        alive: &mut u32,
    ) {
        let mut chunk_alive = 1;
        self.test_chunks::<K, 1, ANY, NoCount>(
            std::array::from_mut(c),
            std::array::from_ref(pre),
            &[K::mask_from_bits(lanes)],
            1,
            items,
            &mut chunk_alive,
            &mut NoCount,
        );
        if ANY {
            // A lane that found a hit has its interval emptied.
            *alive &= c.tmin.le(c.tmax).bits();
        }
    }

    fn finalize(&self, slot: u32, ray: &Ray, hit: Hit) -> Hit {
        PacketLeafTest::finalize(self, slot, ray, hit)
    }

    fn bytes(&self) -> usize {
        PrimLeaves::bytes(self)
    }

    fn stat_rows(&self) -> Vec<(&'static str, String)> {
        vec![
            (
                "leaves",
                "primitives, each tested against every lane".into(),
            ),
            ("leaf primitives", self.len().to_string()),
        ]
    }
}

/// Writes `hit` as lane `i`'s closest hit.
#[inline(always)]
fn set_lane<K: Lanes>(c: &mut RayChunk<K>, i: usize, hit: Hit) {
    c.tmax.set_lane(i, hit.t);
    c.u.set_lane(i, hit.u);
    c.v.set_lane(i, hit.v);
    K::ids_set_lane(&mut c.prim, i, hit.prim);
}

/// Traces one register of rays in place through the wide tree `nodes`
/// with leaves `leaves`: each valid lane ends with its closest hit in
/// `prim` ([`NO_HIT`] for none), `tmax`, `u` and `v`, final. With `ANY` a
/// lane stops at its first hit (kept in `prim`) and its interval is
/// emptied; the packet stops when every lane has stopped. Nodes reached by
/// fewer than `threshold` lanes are finished one lane at a time.
#[inline(always)]
pub(crate) fn trace_wide_chunk<M: WideLanes, L: WidePacketLeaves, K: Lanes, const ANY: bool>(
    nodes: &[WideNode<M>],
    leaves: &L,
    c: &mut RayChunk<K>,
    info: &PacketInfo,
    threshold: u32,
    scratch: &mut WideScratch<K, L::Prepared>,
) {
    if nodes.is_empty() || info.valid == 0 {
        return;
    }
    scratch.made = 0;
    scratch.stack.clear();
    let tmax0 = c.tmax;
    let octant = info.order_neg[0] as usize
        | (info.order_neg[1] as usize) << 1
        | (info.order_neg[2] as usize) << 2;
    let far_scale = K::splat(crate::aabb::FAR_SCALE);
    // Lanes still looking for a hit: every valid one (closest hit), those
    // with none yet (any hit).
    let mut alive = c.valid.bits();
    // The lane test's constants, made on the first leaf.
    let mut packet_pre = None;
    let (mut handle, mut lanes) = (0u32, alive);
    'walk: loop {
        'visit: {
            if lanes.count_ones() < threshold {
                // Hybrid: the few lanes finish this subtree alone.
                let mut rest = lanes;
                while rest != 0 {
                    let i = rest.trailing_zeros() as usize;
                    rest &= rest - 1;
                    let best = Hit::from_lane(c.prim, c.tmax, c.u, c.v, i);
                    let (ray, pre) = scratch.lane(leaves, c, tmax0, i);
                    let found = walk::<_, _, SignOrdered, ANY, _>(
                        nodes,
                        leaves,
                        ray,
                        pre,
                        handle,
                        best,
                        &mut NoCount,
                    );
                    if let Some(h) = found.filter(|h| Some(*h) != best) {
                        set_lane(c, i, h);
                        // The one-ray test's hit is already final.
                        K::ids_set_lane(&mut c.slot, i, u32::MAX);
                        if ANY {
                            c.tmax.set_lane(i, f32::NEG_INFINITY);
                            alive &= !(1 << i);
                        }
                    }
                }
                break 'visit;
            }
            if let Some(items) = Handle(handle).leaf_range() {
                let pre = packet_pre.get_or_insert_with(|| leaves.packet_pre(c));
                leaves.test_leaf::<K, ANY>(c, lanes, items, pre, scratch, tmax0, &mut alive);
                break 'visit;
            }
            // An inner node: every occupied slot against every lane, the
            // hit ones filed under their rank for the packet's octant.
            let node = &nodes[handle as usize];
            let ranks = node.ranks[octant];
            let mut by_rank = 0u32;
            let mut slot_of = [0u8; 16];
            let mut hit_lanes = [0u32; 16];
            let mut nears = [K::splat(0.0); 16];
            for slot in 0..M::LANES {
                let child = M::ids_lane(node.child, slot);
                if child == Handle::EMPTY.0 {
                    continue;
                }
                let plane = |side: usize| std::array::from_fn(|a| node.planes[side][a].lane(slot));
                let planes = BoxPlanes::<K>::new(plane(0), plane(1), info.uniform_neg);
                let (near, hit) = c.box_entry(&planes, info.finite_inv);
                let hit = hit.bits() & lanes;
                if hit != 0 {
                    let rank = ranks.rank(slot);
                    by_rank |= 1 << rank;
                    slot_of[rank] = slot as u8;
                    hit_lanes[rank] = hit;
                    nears[rank] = near;
                }
            }
            if by_rank == 0 {
                break 'visit;
            }
            let first = by_rank.trailing_zeros() as usize;
            by_rank &= by_rank - 1;
            // The last in order is pushed first, so that they pop in order.
            while by_rank != 0 {
                let rank = 31 - by_rank.leading_zeros() as usize;
                by_rank ^= 1 << rank;
                scratch.stack.push(Entry {
                    handle: M::ids_lane(node.child, slot_of[rank] as usize),
                    lanes: hit_lanes[rank],
                    near: nears[rank],
                });
            }
            handle = M::ids_lane(node.child, slot_of[first] as usize);
            lanes = hit_lanes[first];
            continue 'walk;
        }
        // Pop the next child, keeping the lanes that still look for a hit
        // and whose closest hit does not lie before their entry (padded as
        // the box test's far distance, so tied hits are never culled).
        loop {
            if ANY && alive == 0 {
                return;
            }
            let Some(e) = scratch.stack.pop() else {
                return;
            };
            let lanes_left = e.lanes & alive & e.near.le(c.tmax * far_scale).bits();
            if lanes_left != 0 {
                (handle, lanes) = (e.handle, lanes_left);
                break;
            }
        }
    }
}

/// Loads and traces every packet of `K::LANES` rays of `stream` (image
/// tiles when `image_width` is given, else octant groups) through the wide
/// tree `nodes` with leaves `leaves`, then hands its chunk, ray ids and SoA
/// positions to `done`.
fn each_wide_packet<M: WideLanes, L: WidePacketLeaves, K: Lanes, const ANY: bool>(
    nodes: &[WideNode<M>],
    leaves: &L,
    stream: &RayStream,
    image_width: Option<usize>,
    threshold: u32,
    mut done: impl FnMut(&RayChunk<K>, &[u32], &[u32]),
) {
    let mut chunk = [RayChunk::<K>::load(stream, &[])];
    let mut scratch = WideScratch::new(leaves, M::LANES);
    for_each_packet(stream, K::LANES, image_width, |ids, positions| {
        let info = load_packet(&mut chunk, stream, positions);
        trace_wide_chunk::<M, L, K, ANY>(
            nodes,
            leaves,
            &mut chunk[0],
            &info,
            threshold,
            &mut scratch,
        );
        done(&chunk[0], ids, positions);
    });
}

/// Closest hits of every packet of `stream` ([`each_wide_packet`]), each
/// stored in `hits` at its ray's SoA position.
pub(crate) fn trace_wide_packets<
    M: WideLanes,
    L: WidePacketLeaves,
    K: Lanes,
    S: HitSink + ?Sized,
>(
    nodes: &[WideNode<M>],
    leaves: &L,
    stream: &RayStream,
    hits: &mut S,
    image_width: Option<usize>,
    threshold: u32,
) {
    let done = |c: &RayChunk<K>, ids: &[u32], positions: &[u32]| {
        if !L::FINALIZES {
            hits.store_lanes::<K>(ids, positions, c.prim, c.tmax, c.u, c.v);
            return;
        }
        for (i, (&ray, &position)) in ids.iter().zip(positions).enumerate() {
            let hit = Hit::from_lane(c.prim, c.tmax, c.u, c.v, i)
                .map(|h| leaves.finalize(K::ids_lane(c.slot, i), &stream.rays[ray as usize], h));
            hits.set_hit(ray as usize, position as usize, hit);
        }
    };
    each_wide_packet::<M, L, K, false>(nodes, leaves, stream, image_width, threshold, done);
}

/// Occlusion for `stream` in packets ([`each_wide_packet`]): `occluded[i]`
/// is whether ray `i` hits anything in its interval.
pub(crate) fn occluded_wide_packets<M: WideLanes, L: WidePacketLeaves, K: Lanes>(
    nodes: &[WideNode<M>],
    leaves: &L,
    stream: &RayStream,
    occluded: &mut [bool],
    image_width: Option<usize>,
    threshold: u32,
) {
    assert_eq!(stream.len(), occluded.len(), "one answer per ray");
    let done = |c: &RayChunk<K>, ids: &[u32], _: &[u32]| {
        for (i, &ray) in ids.iter().enumerate() {
            occluded[ray as usize] = K::ids_lane(c.prim, i) != NO_HIT;
        }
    };
    each_wide_packet::<M, L, K, true>(nodes, leaves, stream, image_width, threshold, done);
}

/// A wide tree's full-precision nodes and its leaves, as packets walk
/// them: the nodes and leaves of a [`WideBlockBvh`] (SoA triangle blocks,
/// tested lane by lane) or of a [`WideBvh`] (primitive leaves, each
/// primitive against every lane).
pub struct PacketWide<K: WideLanes, Lv> {
    pub nodes: Vec<WideNode<K>>,
    pub leaves: Lv,
    /// The binary tree it was collapsed from.
    pub binary: BvhStats,
    pub build_ms: f64,
    /// The collapse (and the blocks' making).
    pub collapse_ms: f64,
}

impl<K: WideLanes, T: BlockTest> From<WideBlockBvh<K, T, WideNode<K>>>
    for PacketWide<K, TriangleBlocks<K::BlockLanes, T>>
{
    fn from(t: WideBlockBvh<K, T, WideNode<K>>) -> Self {
        PacketWide {
            nodes: t.nodes,
            leaves: t.blocks,
            binary: t.binary,
            build_ms: t.build_ms,
            collapse_ms: t.collapse_ms,
        }
    }
}

impl<P: Primitive, I: PacketIntersector<P>, K: WideLanes> From<WideBvh<P, I, K>>
    for PacketWide<K, PrimLeaves<P, I>>
{
    fn from(t: WideBvh<P, I, K>) -> Self {
        PacketWide {
            nodes: t.nodes,
            leaves: t.leaves,
            binary: t.binary,
            build_ms: t.build_ms,
            collapse_ms: t.collapse_ms,
        }
    }
}

impl<K: WideLanes, Lv: WidePacketLeaves> PacketWide<K, Lv> {
    /// The one-ray walk's closest hit (sign order), which the packets give.
    #[inline]
    pub fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        traverse::<_, _, SignOrdered, false, _>(&self.nodes, &self.leaves, ray, &mut NoCount)
    }

    #[inline]
    pub fn any_hit(&self, ray: &Ray) -> bool {
        traverse::<_, _, SignOrdered, true, _>(&self.nodes, &self.leaves, ray, &mut NoCount)
            .is_some()
    }

    /// [`PacketWide::closest_hit`], counting the work done.
    pub fn closest_hit_counted(&self, ray: &Ray, counters: &mut TraversalCounters) -> Option<Hit> {
        traverse::<_, _, SignOrdered, false, _>(&self.nodes, &self.leaves, ray, counters)
    }

    /// Closest hits of `stream` traced in packets of `L::LANES` rays (image
    /// tiles when `image_width` is given, else octant groups), each stored
    /// at its ray's SoA position in `hits`; nodes reached by fewer than
    /// `threshold` lanes are finished one ray at a time. The hits are
    /// [`PacketWide::closest_hit`]'s, bit for bit.
    pub fn trace_packets<L: Lanes, S: HitSink + ?Sized>(
        &self,
        stream: &RayStream,
        hits: &mut S,
        image_width: Option<usize>,
        threshold: u32,
    ) {
        trace_wide_packets::<K, Lv, L, S>(
            &self.nodes,
            &self.leaves,
            stream,
            hits,
            image_width,
            threshold,
        );
    }

    /// Occlusion in packets as [`PacketWide::trace_packets`] makes them:
    /// [`PacketWide::any_hit`]'s answer per ray.
    pub fn occluded_packets<L: Lanes>(
        &self,
        stream: &RayStream,
        occluded: &mut [bool],
        image_width: Option<usize>,
        threshold: u32,
    ) {
        occluded_wide_packets::<K, Lv, L>(
            &self.nodes,
            &self.leaves,
            stream,
            occluded,
            image_width,
            threshold,
        );
    }

    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(&self.nodes[..]) + self.leaves.bytes()
    }
}
