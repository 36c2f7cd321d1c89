//! What packet traversal does at a leaf: the lane form of the leaf test
//! ([`PacketLeafTest`]), for chunks of `K::LANES` rays, chunk by chunk or
//! with the active lanes packed into full registers.

use super::leaf::{LeafTest, PrimLeaves};
use super::packet::TreePacketCount;
use crate::geometry::{MAX_PREPARED_COLUMNS, PacketIntersector, Primitive};
use crate::packet::{MAX_LANES, RayChunk};
use crate::ray::{Hit, Ray, closer_lanes};
use crate::simd::{Lanes, Mask, V3};
use std::ops::Range;

/// The leaf test of packet traversal: what [`LeafTest`] is to one ray, for
/// chunks of rays in lanes. Each lane's answer is the scalar test's, bit for
/// bit, under the same closest-hit rule.
pub(crate) trait PacketLeafTest: LeafTest {
    /// Per-ray constants, per lane.
    type LanePrepared<K: Lanes>: Copy;
    /// `true` when [`PacketLeafTest::finalize`] does work.
    const FINALIZES: bool;
    /// `true` when a lane's `slot` holds its hit's instance (the leaves are
    /// instances, whose hits are final when found), not the item slot
    /// [`PacketLeafTest::finalize`] reads.
    const SLOT_IS_INSTANCE: bool = false;
    fn prepare_lanes<K: Lanes>(&self, origin: &V3<K>, dir: &V3<K>) -> Self::LanePrepared<K>;
    /// Makes the per-ray constants of the chunks `hit` not yet in `pre`
    /// (marked in `prepared`): on a chunk's first leaf, so chunks that
    /// reach none never pay for them.
    #[inline(always)]
    fn prepare_chunks<K: Lanes, const R: usize>(
        &self,
        chunks: &[RayChunk<K>; R],
        pre: &mut [Self::LanePrepared<K>; R],
        hit: u32,
        prepared: &mut u32,
    ) {
        let mut fresh = hit & !*prepared;
        *prepared |= fresh;
        while fresh != 0 {
            let c = fresh.trailing_zeros() as usize;
            fresh &= fresh - 1;
            pre[c] = self.prepare_lanes(&chunks[c].origin, &chunks[c].dir);
        }
    }
    /// Starts fetching the items of a leaf about to be tested.
    fn prefetch(&self, items: Range<usize>);
    /// Tests the items `items` against the lanes `masks` of the chunks
    /// `hit`, chunk by chunk, keeping each lane's closest hit (its item slot
    /// in `slot`). With `ANY`, a lane's first hit empties its interval, and
    /// chunks left with no live lane leave `alive`.
    #[allow(clippy::too_many_arguments)]
    fn test_chunks<K: Lanes, const R: usize, const ANY: bool, C: TreePacketCount>(
        &self,
        chunks: &mut [RayChunk<K>; R],
        pre: &[Self::LanePrepared<K>; R],
        masks: &[K::Mask; R],
        hit: u32,
        items: Range<usize>,
        alive: &mut u32,
        counter: &mut C,
    );
    /// The closest-hit test of [`PacketLeafTest::test_chunks`], with the
    /// active lanes packed into full registers first.
    #[allow(clippy::too_many_arguments)]
    fn test_packed<K: Lanes, const R: usize, C: TreePacketCount>(
        &self,
        chunks: &mut [RayChunk<K>; R],
        pre: &[Self::LanePrepared<K>; R],
        masks: &[K::Mask; R],
        hit: u32,
        items: Range<usize>,
        scratch: &mut PackScratch,
        counter: &mut C,
    );
    /// A lane's final hit, from the item `slot` it was found in
    /// (`u32::MAX`: found by the scalar walk, already final).
    fn finalize(&self, slot: u32, ray: &Ray, hit: Hit) -> Hit;
}

impl<P: Primitive, I: PacketIntersector<P>> PacketLeafTest for PrimLeaves<P, I> {
    type LanePrepared<K: Lanes> = I::LanePrepared<K>;
    const FINALIZES: bool = I::FINALIZES;

    #[inline(always)]
    fn prepare_lanes<K: Lanes>(&self, origin: &V3<K>, dir: &V3<K>) -> I::LanePrepared<K> {
        I::prepare_lanes(origin, dir)
    }

    #[inline(always)]
    fn prefetch(&self, items: Range<usize>) {
        for p in &self.prims[items] {
            crate::simd::prefetch(p);
        }
    }

    #[inline(always)]
    fn test_chunks<K: Lanes, const R: usize, const ANY: bool, C: TreePacketCount>(
        &self,
        chunks: &mut [RayChunk<K>; R],
        pre: &[I::LanePrepared<K>; R],
        masks: &[K::Mask; R],
        hit: u32,
        items: Range<usize>,
        alive: &mut u32,
        counter: &mut C,
    ) {
        // Primitives outer, chunks inner: each primitive's data is
        // loaded and broadcast once for all chunks.
        let first = items.start;
        let (prims, ids) = (&self.prims[items.clone()], &self.ids[items]);
        for (k, (prim, &id)) in prims.iter().zip(ids).enumerate() {
            let id = K::ids_splat(id);
            let slot = K::ids_splat((first + k) as u32);
            let mut rest = hit;
            while rest != 0 {
                let c = rest.trailing_zeros() as usize;
                rest &= rest - 1;
                counter.prim_test(c, masks[c].bits());
                let ch = &mut chunks[c];
                let h = I::intersect_lanes(&pre[c], prim, &ch.origin, &ch.dir, ch.tmin, ch.tmax);
                if h.mask.none() {
                    continue;
                }
                if ANY {
                    // The first hit is enough: record it and empty
                    // the lane's interval.
                    let got = h.mask & masks[c];
                    ch.prim = K::ids_select(got, id, ch.prim);
                    ch.slot = K::ids_select(got, slot, ch.slot);
                    ch.tmin = K::select(got, K::splat(f32::INFINITY), ch.tmin);
                    if ch.tmin.le(ch.tmax).none() {
                        *alive &= !(1 << c);
                    }
                    continue;
                }
                // Only lanes that entered the leaf's box, as on the
                // scalar path (a lane outside it could otherwise take
                // a hit the scalar kernel never tests, where rounding
                // puts a hit outside the box). Smaller t wins; at an
                // exact tie the lower id.
                let better = h.mask & masks[c] & closer_lanes(h.t, id, ch.tmax, ch.prim);
                ch.tmax = K::select(better, h.t, ch.tmax);
                ch.u = K::select(better, h.u, ch.u);
                ch.v = K::select(better, h.v, ch.v);
                ch.prim = K::ids_select(better, id, ch.prim);
                ch.slot = K::ids_select(better, slot, ch.slot);
            }
        }
    }

    /// Closest-hit tests of the leaf primitives `prims` against the active
    /// lanes (`masks`) of the chunks `hit`, with those lanes packed into full
    /// registers: the stream compaction of Wald, Gribble, Boulos and Kensler
    /// 2007 ("SIMD ray stream tracing"; also Tsakok 2009), at the leaf, where
    /// small primitives leave most lanes of a coherent chunk idle. Lanes are
    /// copied in chunk order, `K::LANES` at a time (AVX-512 compress
    /// instructions where the build has them, [`Lanes::compress`]), with
    /// their per-ray constants, tested against every primitive in order, and
    /// copied back where they found a closer hit. Every lane sees the same
    /// primitives in the same order with the same arithmetic as in its own
    /// chunk, so the hits are bit-identical.
    #[inline(always)]
    fn test_packed<K: Lanes, const R: usize, C: TreePacketCount>(
        &self,
        chunks: &mut [RayChunk<K>; R],
        pre: &[I::LanePrepared<K>; R],
        masks: &[K::Mask; R],
        hit: u32,
        items: Range<usize>,
        scratch: &mut PackScratch,
        counter: &mut C,
    ) {
        const { assert!(K::LANES <= MAX_LANES && R <= 256) };
        let first = items.start;
        let (prims, ids) = (&self.prims[items.clone()], &self.ids[items]);
        let mut rest = hit;
        let mut bits = 0u32;
        let mut chunk = 0usize;
        loop {
            // Fill one register's worth of lanes, a chunk's run of lanes at
            // a time.
            let mut n = 0;
            while n < K::LANES {
                if bits == 0 {
                    if rest == 0 {
                        break;
                    }
                    chunk = rest.trailing_zeros() as usize;
                    rest &= rest - 1;
                    bits = masks[chunk].bits();
                }
                let take = lowest_bits(bits, K::LANES - n);
                bits &= !take;
                let ch = &chunks[chunk];
                let columns = [
                    ch.origin.x,
                    ch.origin.y,
                    ch.origin.z,
                    ch.dir.x,
                    ch.dir.y,
                    ch.dir.z,
                    ch.tmin,
                    ch.tmax,
                ];
                for (v, out) in columns.iter().zip(scratch.rays.iter_mut()) {
                    v.compress(take, &mut out[n..]);
                }
                for k in 0..I::PREPARED_COLUMNS {
                    I::prepared_column(&pre[chunk], k)
                        .compress(take, &mut scratch.prepared[k][n..]);
                }
                K::ids_compress(ch.prim, take, &mut scratch.prim[n..]);
                let mut t = take;
                while t != 0 {
                    scratch.source[n] = (chunk as u8, t.trailing_zeros() as u8);
                    t &= t - 1;
                    n += 1;
                }
            }
            if n == 0 {
                return;
            }
            // Lanes past `n` hold stale values: an empty interval keeps them
            // from hitting.
            let valid = K::mask_from_bits((1u32 << n) - 1);
            let load = |k: usize| K::load(&scratch.rays[k][..K::LANES]);
            let o = V3::new(load(0), load(1), load(2));
            let d = V3::new(load(3), load(4), load(5));
            let tmin = load(6);
            let mut tmax = K::select(valid, load(7), K::splat(f32::NEG_INFINITY));
            let (mut u, mut v) = (K::splat(0.0), K::splat(0.0));
            let mut best = K::ids_load(&scratch.prim);
            // Read back only where `found`, so no lane needs its old slot.
            let mut best_slot = K::ids_splat(u32::MAX);
            let mut found = K::mask_splat(false);
            let columns = std::array::from_fn(|k| K::load(&scratch.prepared[k][..K::LANES]));
            let packed = I::prepare_packed(&o, &d, &columns);
            for (k, (prim, &id)) in prims.iter().zip(ids).enumerate() {
                counter.packed_prim_test(&scratch.source[..n]);
                let h = I::intersect_lanes(&packed, prim, &o, &d, tmin, tmax);
                if h.mask.none() {
                    continue;
                }
                let id = K::ids_splat(id);
                let better = h.mask & valid & closer_lanes(h.t, id, tmax, best);
                tmax = K::select(better, h.t, tmax);
                u = K::select(better, h.u, u);
                v = K::select(better, h.v, v);
                best = K::ids_select(better, id, best);
                best_slot = K::ids_select(better, K::ids_splat((first + k) as u32), best_slot);
                found = found | better;
            }
            let mut changed = found.bits();
            while changed != 0 {
                let j = changed.trailing_zeros() as usize;
                changed &= changed - 1;
                let (c, i) = scratch.source[j];
                let (c, i) = (c as usize, i as usize);
                let ch = &mut chunks[c];
                ch.tmax.set_lane(i, tmax.lane(j));
                ch.u.set_lane(i, u.lane(j));
                ch.v.set_lane(i, v.lane(j));
                K::ids_set_lane(&mut ch.prim, i, K::ids_lane(best, j));
                K::ids_set_lane(&mut ch.slot, i, K::ids_lane(best_slot, j));
            }
            if rest == 0 && bits == 0 {
                return;
            }
        }
    }

    #[inline(always)]
    fn finalize(&self, slot: u32, ray: &Ray, hit: Hit) -> Hit {
        match self.prims.get(slot as usize) {
            Some(p) => hit.refined(|h| I::finalize(p, ray, h)),
            None => hit,
        }
    }
}

/// The lowest `k` set bits of `bits`.
#[inline(always)]
fn lowest_bits(bits: u32, k: usize) -> u32 {
    if bits.count_ones() as usize <= k {
        return bits;
    }
    let mut rest = bits;
    for _ in 0..k {
        rest &= rest - 1;
    }
    bits & !rest
}

/// Column buffers of [`PacketLeafTest::test_packed`], made once per call of
/// `trace_each_packet` and reused by every packet: each has
/// room for a whole register written at any lane of a pack.
pub(crate) struct PackScratch {
    /// Origin, direction, tmin, tmax.
    rays: [[f32; 2 * MAX_LANES]; 8],
    prepared: [[f32; 2 * MAX_LANES]; MAX_PREPARED_COLUMNS],
    prim: [u32; 2 * MAX_LANES],
    /// Each packed lane's (chunk, lane).
    source: [(u8, u8); MAX_LANES],
}

impl PackScratch {
    pub(crate) fn new() -> Self {
        PackScratch {
            rays: [[0.0; 2 * MAX_LANES]; 8],
            prepared: [[0.0; 2 * MAX_LANES]; MAX_PREPARED_COLUMNS],
            prim: [0; 2 * MAX_LANES],
            source: [(0, 0); MAX_LANES],
        }
    }
}
