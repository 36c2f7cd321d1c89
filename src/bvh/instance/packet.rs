//! Packets and ray streams through two-level scenes.
//!
//! The top level is walked by the binary tree's packet kernel
//! ([`trace_chunks`], the "first active ray" traversal of Wald, Boulos
//! and Shirley 2007), or by dynamic ray stream traversal
//! ([`crate::bvh::stream`]), with the instances as its leaf test. At an
//! instance leaf, a chunk whose entering lanes reach the object's
//! [`PacketObject::packet_lanes`] is taken into the instance's frame and
//! traced through its object as one packet, as Embree's instance
//! intersector hands the active lanes of a packet to the instanced scene's
//! packet kernel; the lanes of a sparser chunk are traced one by one by the
//! scalar leaf test (the hybrid of Benthin, Wald, Woop, Ernst and Mark
//! 2012, at the object's entry).
//!
//! Each lane's local ray is the scalar path's, bit for bit: an untransformed
//! instance takes the lane as it is, a transformed one makes the lane's
//! local ray by the same f64 map and rebasing ([`InstanceLeaves::local_ray`])
//! one lane at a time, then loads the local rays back into registers (the
//! reciprocals by the same IEEE division as [`Ray::new`]). The object's
//! packet kernel gives each lane the hit its scalar kernel gives, and the
//! hits are merged lane by lane under the scalar rule ([`Hit::closer_than`]:
//! smaller `t`, then the lower instance, then the lower primitive), which
//! does not depend on the order instances are visited in. So packets
//! return exactly the scalar path's hits, whatever the top level's order.

use super::{InstanceLeaves, Object, TwoLevel};
use crate::bvh::Bvh;
use crate::bvh::leaf::PrimLeaves;
use crate::bvh::order::SignOrdered;
use crate::bvh::packet::{PacketOptions, TreePacketCount, lane_ray, load_packet, trace_chunks};
use crate::bvh::packet_leaf::{PackScratch, PacketLeafTest};
use crate::bvh::stream::{occluded_in_streams, trace_in_streams};
use crate::count::NoCount;
use crate::geometry::{PacketIntersector, Primitive};
use crate::hits::NO_HIT;
use crate::packet::{MAX_LANES, RayChunk, RayStream};
use crate::ray::{Hit, Ray};
use crate::simd::{Lanes, Mask, V3};
use std::ops::Range;

/// An object that traces packets of rays in its own frame.
pub trait PacketObject: Object {
    /// The fewest entering lanes of a chunk that
    /// [`PacketObject::trace_chunks`] traces; chunks with fewer trace each
    /// lane alone by [`Object::trace`]. `u32::MAX` (the default): the
    /// object has no packet kernel.
    fn packet_lanes(&self) -> u32 {
        u32::MAX
    }

    /// Traces the valid lanes of `chunks` (rays in the object's frame, with
    /// no hit yet), in place: each valid lane ends with the hit
    /// [`Object::trace`] gives its ray, final, in `prim` ([`NO_HIT`]: none),
    /// `tmax`, `u` and `v`. With `ANY`, `prim` says whether a hit was found
    /// and `tmax` is not its distance. By default each lane is traced
    /// alone.
    fn trace_chunks<K: Lanes, const R: usize, const ANY: bool>(
        &self,
        chunks: &mut [RayChunk<K>; R],
    ) {
        lane_by_lane::<K, R>(chunks, |ray| self.trace::<ANY>(ray));
    }
}

/// Each valid lane of `chunks` traced alone by `trace`, its hit written
/// back into the lanes.
pub(crate) fn lane_by_lane<K: Lanes, const R: usize>(
    chunks: &mut [RayChunk<K>; R],
    trace: impl Fn(&Ray) -> Option<Hit>,
) {
    for c in chunks.iter_mut() {
        let mut bits = c.valid.bits();
        while bits != 0 {
            let i = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            if let Some(h) = trace(&lane_ray(c, i)) {
                set_hit(c, i, &h);
            }
        }
    }
}

/// Lane `i`'s hit set to `h` (its instance, if any, in `slot`).
#[inline(always)]
fn set_hit<K: Lanes>(c: &mut RayChunk<K>, i: usize, h: &Hit) {
    c.tmax.set_lane(i, h.t);
    c.u.set_lane(i, h.u);
    c.v.set_lane(i, h.v);
    K::ids_set_lane(&mut c.prim, i, h.prim);
    K::ids_set_lane(&mut c.slot, i, h.instance);
}

/// A one-level BVH traces an object's packets by its packet kernel, in the
/// notes' sign order.
impl<P: Primitive, I: PacketIntersector<P>> PacketObject for Bvh<P, I> {
    /// Every chunk a lane enters.
    fn packet_lanes(&self) -> u32 {
        1
    }

    #[inline]
    fn trace_chunks<K: Lanes, const R: usize, const ANY: bool>(
        &self,
        chunks: &mut [RayChunk<K>; R],
    ) {
        let info = crate::bvh::packet_box::PacketInfo::of(chunks);
        // Made on each chunk's first leaf (`prepare_chunks`); this only
        // fills the array.
        let mut pre = [I::prepare_lanes(&chunks[0].origin, &chunks[0].dir); R];
        // Read only by packed leaves, which this kernel does not use.
        let mut scratch = PackScratch::new();
        trace_chunks::<_, K, SignOrdered, R, ANY, _>(
            &self.nodes,
            &self.leaves,
            chunks,
            &mut pre,
            &mut scratch,
            &info,
            PacketOptions::default(),
            &mut NoCount,
        );
        if <PrimLeaves<P, I> as PacketLeafTest>::FINALIZES && !ANY {
            for c in chunks.iter_mut() {
                let mut bits = c.valid.bits();
                while bits != 0 {
                    let i = bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    if let Some(h) = Hit::from_lane(c.prim, c.tmax, c.u, c.v, i) {
                        let slot = K::ids_lane(c.slot, i);
                        let h = self.leaves.finalize(slot, &lane_ray(c, i), h);
                        set_hit(c, i, &h);
                    }
                }
            }
        }
    }
}

impl<S: PacketObject> InstanceLeaves<S> {
    /// Instance `k` tested against the lanes `masks` of the chunks `hit`
    /// (lanes that entered the leaf's box), each lane keeping the closer of
    /// its hit there and the one it held (its instance in `slot`). Chunks
    /// that at least [`PacketObject::packet_lanes`] lanes enter are traced
    /// through the object as one packet, the lanes of the others one by one
    /// by the scalar leaf test. With `ANY`, a lane's hit empties its
    /// interval, and chunks left with no live lane leave `alive`.
    #[inline(always)]
    fn enter_packet<K: Lanes, const R: usize, const ANY: bool>(
        &self,
        k: usize,
        chunks: &mut [RayChunk<K>; R],
        masks: &[K::Mask; R],
        hit: u32,
        alive: &mut u32,
    ) {
        let object = &self.objects[self.placed[k].object as usize];
        let threshold = object.packet_lanes();
        let mut dense = 0u32;
        let mut rest = hit;
        while rest != 0 {
            let c = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let lanes = masks[c] & chunks[c].valid;
            if lanes.bits().count_ones() >= threshold {
                dense |= 1 << c;
            } else {
                self.enter_lanes::<K, ANY>(k, &mut chunks[c], lanes.bits());
            }
        }
        if dense != 0 {
            self.enter_chunks::<K, R, ANY>(k, chunks, masks, dense);
        }
        if ANY {
            let mut rest = hit;
            while rest != 0 {
                let c = rest.trailing_zeros() as usize;
                rest &= rest - 1;
                if chunks[c].tmin.le(chunks[c].tmax).none() {
                    *alive &= !(1 << c);
                }
            }
        }
    }

    /// The lanes `bits` of a chunk tested against instance `k` one at a
    /// time, by the scalar leaf test.
    #[inline(always)]
    fn enter_lanes<K: Lanes, const ANY: bool>(&self, k: usize, ch: &mut RayChunk<K>, bits: u32) {
        let mut bits = bits;
        while bits != 0 {
            let i = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            let ray = lane_ray(ch, i);
            let held = Hit::from_lane(ch.prim, ch.tmax, ch.u, ch.v, i)
                .map(|b| b.in_instance(K::ids_lane(ch.slot, i)));
            let (mut best, mut tmax) = (held, ray.tmax);
            let found = self.test_with::<ANY>(&ray, k..k + 1, &mut best, &mut tmax, |o, r| {
                o.trace::<ANY>(r)
            });
            if ANY && found {
                ch.tmin.set_lane(i, f32::INFINITY);
            }
            if let Some(h) = best.filter(|_| best != held) {
                set_hit(ch, i, &h);
            }
        }
    }

    /// The lanes `masks` of the chunks `dense` taken into instance `k`'s
    /// frame and traced through its object as one packet.
    #[inline(always)]
    fn enter_chunks<K: Lanes, const R: usize, const ANY: bool>(
        &self,
        k: usize,
        chunks: &mut [RayChunk<K>; R],
        masks: &[K::Mask; R],
        dense: u32,
    ) {
        let placed = &self.placed[k];
        let object = &self.objects[placed.object as usize];
        let id = self.ids[k];
        // Each entering lane's ray in the object's frame, and the distance
        // its origin was moved (0: not moved).
        let mut offsets = [[0.0f64; MAX_LANES]; R];
        let mut local: [RayChunk<K>; R] = std::array::from_fn(|c| {
            let ch = &chunks[c];
            let m = if dense >> c & 1 != 0 {
                masks[c] & ch.valid
            } else {
                K::mask_splat(false)
            };
            match placed.to_local {
                None => RayChunk {
                    valid: m,
                    tmin: K::select(m, ch.tmin, K::splat(f32::INFINITY)),
                    tmax: K::select(m, ch.tmax, K::splat(f32::NEG_INFINITY)),
                    prim: K::ids_splat(NO_HIT),
                    slot: K::ids_splat(u32::MAX),
                    ..*ch
                },
                Some(_) => {
                    let mut columns = crate::packet::PAD.map(|p| [p; MAX_LANES]);
                    let mut bits = m.bits();
                    while bits != 0 {
                        let i = bits.trailing_zeros() as usize;
                        bits &= bits - 1;
                        let ray = lane_ray(ch, i);
                        let (lr, offset) = self.local_ray(k, &ray, ray.tmax);
                        // A transformed direction can underflow to zero or
                        // overflow: such a ray meets nothing here.
                        if lr.validate().is_err() {
                            continue;
                        }
                        for (col, v) in columns.iter_mut().zip(lr.soa_row()) {
                            col[i] = v;
                        }
                        offsets[c][i] = offset;
                    }
                    RayChunk::from_columns(columns.map(|col| K::load(&col[..K::LANES])))
                }
            }
        });
        object.trace_chunks::<K, R, ANY>(&mut local);
        let mut rest = dense;
        while rest != 0 {
            let c = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let (ch, lc) = (&mut chunks[c], &local[c]);
            let mut bits = lc.valid.bits();
            while bits != 0 {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let Some(mut h) = Hit::from_lane(lc.prim, lc.tmax, lc.u, lc.v, i) else {
                    continue;
                };
                let offset = offsets[c][i];
                if ANY {
                    // The packet's first hit has no distance to check
                    // against the scene's interval: a moved ray's verdict
                    // is its scalar leaf test's.
                    if offset > 0.0 {
                        self.enter_lanes::<K, true>(k, ch, 1 << i);
                    } else {
                        set_hit(ch, i, &h.in_instance(id));
                        ch.tmin.set_lane(i, f32::INFINITY);
                    }
                    continue;
                }
                if offset > 0.0 {
                    h.t = (offset + h.t as f64) as f32;
                    if h.t > ch.tmax.lane(i) {
                        continue;
                    }
                }
                let h = h.in_instance(id);
                let best = Hit::from_lane(ch.prim, ch.tmax, ch.u, ch.v, i)
                    .map(|b| b.in_instance(K::ids_lane(ch.slot, i)));
                if best.is_none_or(|b| h.closer_than(&b)) {
                    set_hit(ch, i, &h);
                }
            }
        }
    }
}

/// The instances as the top level's packet leaf test, for packets and for
/// ray streams ([`crate::bvh::stream`]). Hits are final when found (the
/// instance in `slot`), so nothing is finalized.
impl<S: PacketObject> PacketLeafTest for InstanceLeaves<S> {
    type LanePrepared<K: Lanes> = ();
    const FINALIZES: bool = false;
    const SLOT_IS_INSTANCE: bool = true;

    #[inline(always)]
    fn prepare_lanes<K: Lanes>(&self, _: &V3<K>, _: &V3<K>) {}

    #[inline(always)]
    fn prefetch(&self, _: Range<usize>) {}

    #[inline]
    fn test_chunks<K: Lanes, const R: usize, const ANY: bool, C: TreePacketCount>(
        &self,
        chunks: &mut [RayChunk<K>; R],
        _: &[(); R],
        masks: &[K::Mask; R],
        hit: u32,
        items: Range<usize>,
        alive: &mut u32,
        counter: &mut C,
    ) {
        for k in items {
            let mut rest = hit;
            while rest != 0 {
                let c = rest.trailing_zeros() as usize;
                rest &= rest - 1;
                counter.prim_test(c, masks[c].bits());
            }
            self.enter_packet::<K, R, ANY>(k, chunks, masks, hit, alive);
        }
    }

    /// Instances are not packed: the object's packet kernel takes the
    /// chunks as they are.
    #[inline]
    fn test_packed<K: Lanes, const R: usize, C: TreePacketCount>(
        &self,
        chunks: &mut [RayChunk<K>; R],
        pre: &[(); R],
        masks: &[K::Mask; R],
        hit: u32,
        items: Range<usize>,
        _: &mut PackScratch,
        counter: &mut C,
    ) {
        let mut alive = hit;
        self.test_chunks::<K, R, false, C>(chunks, pre, masks, hit, items, &mut alive, counter);
    }

    #[inline(always)]
    fn finalize(&self, _: u32, _: &Ray, hit: Hit) -> Hit {
        hit
    }
}

impl<S: PacketObject> TwoLevel<S> {
    /// Closest hits of `rays` traced in packets of `R · K::LANES` rays
    /// (image tiles when `image_width` is given, else octant groups), one
    /// `Option<Hit>` per ray in ray order: exactly
    /// [`TwoLevel::closest_hit`]'s hits.
    pub fn trace_packets<K: Lanes, const R: usize>(
        &self,
        rays: &RayStream,
        hits: &mut [Option<Hit>],
        image_width: Option<usize>,
    ) {
        assert_eq!(rays.len(), hits.len(), "one hit per ray");
        self.each_packet::<K, R, false>(rays, image_width, |chunks, ids| {
            for (c, lane_ids) in chunks.iter().zip(ids.chunks(K::LANES)) {
                for (i, &ray) in lane_ids.iter().enumerate() {
                    hits[ray as usize] = Hit::from_lane(c.prim, c.tmax, c.u, c.v, i)
                        .map(|h| h.in_instance(K::ids_lane(c.slot, i)));
                }
            }
        });
    }

    /// Occlusion of `rays` in packets as in [`TwoLevel::trace_packets`]:
    /// exactly [`TwoLevel::any_hit`] per ray.
    pub fn occluded_packets<K: Lanes, const R: usize>(
        &self,
        rays: &RayStream,
        occluded: &mut [bool],
        image_width: Option<usize>,
    ) {
        assert_eq!(rays.len(), occluded.len(), "one answer per ray");
        self.each_packet::<K, R, true>(rays, image_width, |chunks, ids| {
            for (c, lane_ids) in chunks.iter().zip(ids.chunks(K::LANES)) {
                for (i, &ray) in lane_ids.iter().enumerate() {
                    occluded[ray as usize] = K::ids_lane(c.prim, i) != NO_HIT;
                }
            }
        });
    }

    /// Loads and traces every packet of `rays`, then hands its chunks and
    /// ray ids to `done`.
    fn each_packet<K: Lanes, const R: usize, const ANY: bool>(
        &self,
        rays: &RayStream,
        image_width: Option<usize>,
        mut done: impl FnMut(&[RayChunk<K>; R], &[u32]),
    ) {
        let mut chunks: [RayChunk<K>; R] = std::array::from_fn(|_| RayChunk::load(rays, &[]));
        let mut pre = [(); R];
        let mut scratch = PackScratch::new();
        crate::packet::for_each_packet(rays, R * K::LANES, image_width, |ids, positions| {
            let info = load_packet(&mut chunks, rays, positions);
            trace_chunks::<_, K, SignOrdered, R, ANY, _>(
                &self.nodes,
                &self.leaves,
                &mut chunks,
                &mut pre,
                &mut scratch,
                &info,
                PacketOptions::default(),
                &mut NoCount,
            );
            done(&chunks, ids);
        });
    }
}

impl<S: PacketObject> TwoLevel<S> {
    /// Closest hits of `rays` traced as streams of `stream_rays` rays
    /// through the binary top level (dynamic ray stream traversal,
    /// [`crate::bvh::stream`]), their leaf tests `K::LANES` rays at a time
    /// into each instance: exactly [`TwoLevel::closest_hit`]'s hits.
    /// Streams thinned below `single_below` rays finish one ray at a time.
    pub fn trace_streams<K: Lanes>(
        &self,
        rays: &[Ray],
        hits: &mut [Option<Hit>],
        stream_rays: usize,
        single_below: usize,
    ) {
        trace_in_streams::<_, SignOrdered, K>(
            &self.nodes,
            &self.leaves,
            rays,
            hits,
            stream_rays,
            single_below,
        )
    }

    /// Occlusion of `rays` traced as streams, as in
    /// [`TwoLevel::trace_streams`]: exactly [`TwoLevel::any_hit`] per ray.
    pub fn occluded_streams<K: Lanes>(
        &self,
        rays: &[Ray],
        occluded: &mut [bool],
        stream_rays: usize,
        single_below: usize,
    ) {
        occluded_in_streams::<_, SignOrdered, K>(
            &self.nodes,
            &self.leaves,
            rays,
            occluded,
            stream_rays,
            single_below,
        )
    }
}
