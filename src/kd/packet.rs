//! Packets of rays through the kd-tree (Wald 2001, "Interactive rendering
//! with coherent ray tracing", and Wald's thesis 2004, §7.3).
//!
//! A register of `K::LANES` rays walks the tree together under a lane mask.
//! At an inner node every active lane computes its plane distance and makes
//! the scalar walk's decision ([`super::traverse`]); the packet goes to the
//! near child when some lane needs it, pushes the far child with the lanes
//! that need it, and visits a child no lane needs never. That needs one
//! near child for all lanes, so all lanes must share the direction's sign
//! on the split axis: a packet's lanes are taken one direction octant at a
//! time, each octant a walk of its own over the same candidates (Wald's
//! packets share all three signs; mixed packets split by octant, as Wald
//! splits them into single rays, but keeping the SIMD width where an
//! octant has several lanes).
//!
//! Each lane's walk is the scalar walk: same intervals (the same
//! arithmetic), same children in the same order, same leaves, same stop
//! rule, and the primitives tested by the lane kernel of the same test,
//! which computes what the scalar test computes. So the hits are the scalar
//! kd-tree's, bit for bit.

use super::KdTree;
use crate::count::NoCount;
use crate::geometry::{PacketIntersector, Primitive};
use crate::packet::{MAX_LANES, RayChunk, RayStream, for_each_packet};
use crate::ray::{Hit, Ray, closer_lanes};
use crate::simd::{Lanes, Mask};
use crate::work::{RayWork, WorkBasis};

/// What packet traversal did, for the work figures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct KdPacketCounters {
    pub packets: u64,
    /// Octant walks (at least one per packet with an active lane).
    pub walks: u64,
    /// Node visits of a walk, and the active lanes over them.
    pub steps: u64,
    pub step_lanes: u64,
    /// Primitive tests against a register, and the active lanes over them.
    pub prim_tests: u64,
    pub prim_lanes: u64,
}

/// What a packet walk reports (compiled out with [`NoCount`]).
pub(crate) trait KdPacketCount {
    #[inline(always)]
    fn packet(&mut self) {}
    #[inline(always)]
    fn walk(&mut self) {}
    #[inline(always)]
    fn step(&mut self, _lanes: u32) {}
    #[inline(always)]
    fn prim(&mut self, _lanes: u32) {}
}

impl KdPacketCount for NoCount {}

impl KdPacketCount for KdPacketCounters {
    fn packet(&mut self) {
        self.packets += 1;
    }
    fn walk(&mut self) {
        self.walks += 1;
    }
    fn step(&mut self, lanes: u32) {
        self.steps += 1;
        self.step_lanes += lanes.count_ones() as u64;
    }
    fn prim(&mut self, lanes: u32) {
        self.prim_tests += 1;
        self.prim_lanes += lanes.count_ones() as u64;
    }
}

/// One packet's work lane by lane, for [`KdTree::trace_packets_work`].
#[derive(Clone, Copy, Debug, Default)]
struct LaneWork {
    packet: KdPacketCounters,
    steps: [u32; MAX_LANES],
    prims: [u32; MAX_LANES],
}

impl KdPacketCount for LaneWork {
    fn packet(&mut self) {
        self.packet.packet();
    }
    fn walk(&mut self) {
        self.packet.walk();
    }
    fn step(&mut self, lanes: u32) {
        self.packet.step(lanes);
        for_each_lane(lanes, |i| self.steps[i] += 1);
    }
    fn prim(&mut self, lanes: u32) {
        self.packet.prim(lanes);
        for_each_lane(lanes, |i| self.prims[i] += 1);
    }
}

fn for_each_lane(mut bits: u32, mut f: impl FnMut(usize)) {
    while bits != 0 {
        f(bits.trailing_zeros() as usize);
        bits &= bits - 1;
    }
}

/// A pushed far child: node, the lanes' interval, the lanes.
type Entry<K> = (u32, K, K, u32);

impl<P: Primitive, I: PacketIntersector<P>> KdTree<P, I> {
    /// Closest hits of `stream` in packets of `K::LANES` rays: image tiles
    /// when `image_width` is given, else groups of one direction octant.
    pub fn trace_packets<K: Lanes>(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut [Option<Hit>],
    ) {
        self.trace_packets_impl::<K, _>(stream, image_width, hits, &mut NoCount, |_, _| {});
    }

    /// [`KdTree::trace_packets`], also giving each ray its lane's work:
    /// the nodes its register visited while the lane was active, its
    /// primitive tests, and its packet's step utilization
    /// ([`crate::work`]).
    pub fn trace_packets_work<K: Lanes>(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut [Option<Hit>],
    ) -> RayWork {
        let mut work = RayWork::zeros(stream.len(), "nodes", WorkBasis::Lane, true);
        let mut lanes = LaneWork::default();
        self.trace_packets_impl::<K, _>(stream, image_width, hits, &mut lanes, |c, ids| {
            let p = c.packet;
            let share = if p.steps == 0 {
                f32::NAN
            } else {
                p.step_lanes as f32 / (p.steps as f32 * K::LANES as f32)
            };
            for (i, &r) in ids.iter().enumerate() {
                work.steps[r as usize] = c.steps[i] as f32;
                work.prims[r as usize] = c.prims[i] as f32;
                if let Some(l) = &mut work.lanes {
                    l[r as usize] = share;
                }
            }
            *c = LaneWork::default();
        });
        work
    }

    /// [`KdTree::trace_packets`], also counting the work.
    pub fn trace_packets_counted<K: Lanes>(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut [Option<Hit>],
        counters: &mut KdPacketCounters,
    ) {
        self.trace_packets_impl::<K, _>(stream, image_width, hits, counters, |_, _| {});
    }

    /// The packets' loop; `after_packet` sees the counter and the packet's
    /// ray indices after each packet.
    fn trace_packets_impl<K: Lanes, C: KdPacketCount>(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut [Option<Hit>],
        counter: &mut C,
        mut after_packet: impl FnMut(&mut C, &[u32]),
    ) {
        let mut stack: Vec<Entry<K>> = Vec::with_capacity(super::MAX_DEPTH as usize + 4);
        for_each_packet(stream, K::LANES, image_width, |ids, positions| {
            let mut c = RayChunk::<K>::load(stream, positions);
            counter.packet();
            self.packet(&mut c, stream.rays, ids, &mut stack, counter);
            self.store_hits(&c, stream.rays, ids, hits);
            after_packet(counter, ids);
        });
    }

    /// Traces one chunk (lane `i` is the ray `rays[ids[i]]`).
    fn packet<K: Lanes, C: KdPacketCount>(
        &self,
        c: &mut RayChunk<K>,
        rays: &[Ray],
        ids: &[u32],
        stack: &mut Vec<Entry<K>>,
        counter: &mut C,
    ) {
        // The root interval per lane, by the scalar code (once a packet).
        let (mut t0, mut t1) = ([0.0f32; MAX_LANES], [0.0f32; MAX_LANES]);
        let mut active = 0u32;
        for (i, &r) in ids.iter().enumerate() {
            let ray = &rays[r as usize];
            if ray.validate().is_ok()
                && let Some((a, b)) = self.root_span(ray)
            {
                (t0[i], t1[i]) = (a, b);
                active |= 1 << i;
            }
        }
        active &= c.valid.bits();
        if active == 0 {
            return;
        }
        let (t0, t1) = (K::load(&t0), K::load(&t1));
        let pre = I::prepare_lanes::<K>(&c.origin, &c.dir);
        let neg = c.neg.map(|m| m.bits());
        for octant in 0..8u32 {
            let sign = [octant & 1 != 0, octant & 2 != 0, octant & 4 != 0];
            let mut m = active;
            for (a, &s) in sign.iter().enumerate() {
                m &= if s { neg[a] } else { !neg[a] };
            }
            if m != 0 {
                counter.walk();
                self.walk(c, &pre, m, sign, t0, t1, stack, counter);
            }
        }
    }

    /// The walk of the lanes `m`, all of direction signs `sign`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn walk<K: Lanes, C: KdPacketCount>(
        &self,
        c: &mut RayChunk<K>,
        pre: &I::LanePrepared<K>,
        mut m: u32,
        sign: [bool; 3],
        mut t0: K,
        mut t1: K,
        stack: &mut Vec<Entry<K>>,
        counter: &mut C,
    ) {
        stack.clear();
        let o = [c.origin.x, c.origin.y, c.origin.z];
        let inv = [c.inv_dir.x, c.inv_dir.y, c.inv_dir.z];
        let mut done = 0u32;
        let mut node = 0u32;
        loop {
            let n = self.nodes[node as usize];
            counter.step(m);
            if !n.is_leaf() {
                let a = n.axis();
                let tp = (K::splat(n.split()) - o[a]) * inv[a];
                let first = n.first_child();
                let (near, far) = if sign[a] {
                    (first + 1, first)
                } else {
                    (first, first + 1)
                };
                // The scalar decisions, lane by lane: near unless t_p < t₀,
                // far unless t_p > t₁ (both for NaN).
                let need_near = m & !tp.lt(t0).bits();
                let need_far = m & !tp.gt(t1).bits();
                let far_t0 = K::select(tp.gt(t0), tp, t0);
                if need_near == 0 {
                    (node, m, t0) = (far, need_far, far_t0);
                    continue;
                }
                if need_far != 0 {
                    stack.push((far, far_t0, t1, need_far));
                }
                t1 = K::select(tp.lt(t1), tp, t1);
                (node, m) = (near, need_near);
                continue;
            }
            let mask = K::mask_from_bits(m);
            for slot in n.items() {
                counter.prim(m);
                self.test_lanes(c, pre, slot, mask);
            }
            // Lanes whose candidate lies before the next leaf are done.
            done |= m & c.tmax.le(t1).bits();
            loop {
                let Some((next, a0, a1, lanes)) = stack.pop() else {
                    return;
                };
                // A lane whose next entry lies beyond its candidate is done.
                let lanes = lanes & !done & a0.le(c.tmax).bits();
                if lanes != 0 {
                    (node, t0, t1, m) = (next, a0, a1, lanes);
                    break;
                }
            }
        }
    }

    /// Tests the leaf entry `slot` against the lanes of `mask`, keeping the
    /// closer hits.
    #[inline(always)]
    fn test_lanes<K: Lanes>(
        &self,
        c: &mut RayChunk<K>,
        pre: &I::LanePrepared<K>,
        slot: usize,
        mask: K::Mask,
    ) {
        let prim = &self.leaves.prims[slot];
        let tmax = K::select(mask, c.tmax, K::splat(f32::NEG_INFINITY));
        let h = I::intersect_lanes(pre, prim, &c.origin, &c.dir, c.tmin, tmax);
        if h.mask.none() {
            return;
        }
        let id = K::ids_splat(self.leaves.ids[slot]);
        let better = h.mask & closer_lanes(h.t, id, c.tmax, c.prim);
        c.tmax = K::select(better, h.t, c.tmax);
        c.u = K::select(better, h.u, c.u);
        c.v = K::select(better, h.v, c.v);
        c.prim = K::ids_select(better, id, c.prim);
        c.slot = K::ids_select(better, K::ids_splat(slot as u32), c.slot);
    }

    /// Writes a chunk's hits by ray index, finalized by the test.
    fn store_hits<K: Lanes>(
        &self,
        c: &RayChunk<K>,
        rays: &[Ray],
        ids: &[u32],
        hits: &mut [Option<Hit>],
    ) {
        for (i, &r) in ids.iter().enumerate() {
            hits[r as usize] = Hit::from_lane(c.prim, c.tmax, c.u, c.v, i).map(|hit| {
                if I::FINALIZES {
                    let p = &self.leaves.prims[K::ids_lane(c.slot, i) as usize];
                    hit.refined(|h| I::finalize(p, &rays[r as usize], h))
                } else {
                    hit
                }
            });
        }
    }
}
