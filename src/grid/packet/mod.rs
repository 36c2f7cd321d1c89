//! Packet traversal of the grids: SIMD registers of 4, 8 or 16 rays.
//!
//! Two traversals, one file each:
//! - [`lanes`]: the lane-parallel 3D-DDA. Each lane walks its own cells
//!   (Amanatides and Woo 1987) under an active mask, with the scalar walk's
//!   per-ray constants, plane distances, tie rule between axes and stop rule,
//!   so every lane visits exactly the cells the scalar walk visits and tests
//!   exactly its primitives: the hits are the scalar grid's, bit for bit.
//! - [`cgt`]: the coherent grid traversal of Wald, Ize, Kensler, Knoll and
//!   Parker 2006 ("Ray tracing animated scenes using coherent grid
//!   traversal", ACM TOG 25(3)) for packets whose lanes share the sign of
//!   one dominant direction axis: slice by slice along that axis, the cells
//!   the packet's rays overlap in the slice, each primitive tested once per
//!   packet against all lanes still running.
//!
//! Both use the lane-generic triangle and sphere kernels of
//! [`crate::geometry`] (a lane computes what the scalar test computes) and
//! the closest-hit rule of [`Hit::closer_than`] (smaller `t`, at a tie the
//! lower id), which makes the result independent of the order in which
//! candidates are tested.

mod cgt;
mod lanes;

use super::Grid;
use super::dda::GridCounters;
use super::layout::CellLayout;
use crate::count::{Count, NoCount, lane_share};
use crate::geometry::{PacketIntersector, Primitive};
use crate::packet::{MAX_LANES, RayChunk, RayStream, group_rays};
use crate::ray::{Hit, Ray, closer_lanes};
use crate::simd::{Lanes, Mask};
use crate::work::{RayWork, WorkBasis};
use wide::{f32x4, f32x8, f32x16};

/// Lane types the grid packet kernels run on: [`Lanes`] plus the fused
/// multiply-add the scalar DDA recomputes plane distances with.
pub trait GridLanes: Lanes {
    /// `self·b + c`, fused exactly when the scalar DDA's `mul_add` is (the
    /// target has FMA), so a lane's plane distance is the scalar one, bit
    /// for bit.
    fn dda_mul_add(self, b: Self, c: Self) -> Self;
    /// Writes lanes holding exact integers (cell indices) as `i32`s.
    fn store_int(self, out: &mut [i32; MAX_LANES]);
}

macro_rules! grid_lanes {
    ($t:ident) => {
        impl GridLanes for $t {
            #[inline(always)]
            fn dda_mul_add(self, b: Self, c: Self) -> Self {
                // `wide` fuses exactly when `target_feature = "fma"` is on,
                // the condition of the scalar `mul_add`.
                self.mul_add(b, c)
            }
            #[inline(always)]
            fn store_int(self, out: &mut [i32; MAX_LANES]) {
                let n = <$t as Lanes>::LANES;
                out[..n].copy_from_slice(self.trunc_int().as_array());
            }
        }
    };
}
grid_lanes!(f32x4);
grid_lanes!(f32x8);
grid_lanes!(f32x16);

/// How a packet accelerator walks the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PacketWalk {
    /// The lane-parallel DDA ([`lanes`]).
    Lanes,
    /// The lane DDA testing each visited cell against every active lane.
    LanesUnion,
    /// Coherent grid traversal ([`cgt`]), the lane DDA for packets it
    /// cannot take.
    Coherent,
}

/// Work counters of grid packet traversal (SIMD utilization).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GridPacketCounters {
    /// Packets traced, and those the coherent traversal handed to the lane DDA.
    pub packets: u64,
    pub fallback_packets: u64,
    /// Lane-DDA steps (one cell per active lane) or CGT slices, and the
    /// lanes active in them.
    pub steps: u64,
    pub step_lanes: u64,
    /// Non-empty cells whose contents a packet read (a cell shared by
    /// several lanes counts once), and lane-cells: in the lane DDA every
    /// lane's cell, empty or not (the scalar walk's cell count); in coherent
    /// traversal every cell of a slice's rectangle once per lane whose
    /// segment lies in the slice.
    pub cells: u64,
    pub lane_cells: u64,
    /// Register-wide primitive tests and the lanes that took part.
    pub prim_tests: u64,
    pub prim_lanes: u64,
    /// Nested-cell walks done on the scalar path (lane DDA) and their work.
    pub scalar_walks: u64,
    pub scalar: GridCounters,
}

impl GridPacketCounters {
    /// Share of active lanes per step, for `lanes`-wide registers.
    pub fn step_utilization(&self, lanes: usize) -> f64 {
        lane_share(self.step_lanes, self.steps, lanes)
    }
    /// Share of active lanes per primitive test.
    pub fn prim_utilization(&self, lanes: usize) -> f64 {
        lane_share(self.prim_lanes, self.prim_tests, lanes)
    }
}

pub(crate) trait GridPacketCount {
    type Scalar: Count;
    fn scalar(&mut self) -> &mut Self::Scalar;
    #[inline(always)]
    fn packet(&mut self) {}
    #[inline(always)]
    fn fallback(&mut self) {}
    #[inline(always)]
    fn step(&mut self, _active: u32) {}
    #[inline(always)]
    fn cell(&mut self) {}
    /// Lane-cells visited (every lane's cell counts).
    #[inline(always)]
    fn cell_lanes(&mut self, _lanes: u32) {}
    #[inline(always)]
    fn prim(&mut self, _active: u32) {}
    #[inline(always)]
    fn scalar_walk(&mut self) {}
}

impl GridPacketCount for NoCount {
    type Scalar = NoCount;
    #[inline(always)]
    fn scalar(&mut self) -> &mut NoCount {
        self
    }
}

impl GridPacketCount for GridPacketCounters {
    type Scalar = GridCounters;
    #[inline(always)]
    fn scalar(&mut self) -> &mut GridCounters {
        &mut self.scalar
    }
    fn packet(&mut self) {
        self.packets += 1;
    }
    fn fallback(&mut self) {
        self.fallback_packets += 1;
    }
    fn step(&mut self, active: u32) {
        self.steps += 1;
        self.step_lanes += active as u64;
    }
    fn cell(&mut self) {
        self.cells += 1;
    }
    fn cell_lanes(&mut self, lanes: u32) {
        self.lane_cells += lanes as u64;
    }
    fn prim(&mut self, active: u32) {
        self.prim_tests += 1;
        self.prim_lanes += active as u64;
    }
    fn scalar_walk(&mut self) {
        self.scalar_walks += 1;
    }
}

/// The per-lane result state of a packet: the chunk's `tmax`, `prim`, `u`,
/// `v`, plus which lanes' hits came from the scalar kernel (already final).
pub(super) struct Candidates<'a, K: Lanes> {
    pub chunk: &'a mut RayChunk<K>,
    /// Bit `i`: lane `i`'s hit was found by the scalar walk.
    pub scalar_found: u32,
}

impl<K: Lanes> Candidates<'_, K> {
    /// Tests primitive `id` against the lanes of `mask` (their current
    /// `tmax`) and keeps the closer hits.
    #[inline(always)]
    pub fn test<P: Primitive, I: PacketIntersector<P>>(
        &mut self,
        pre: &I::LanePrepared<K>,
        prim: &P,
        id: u32,
        mask: K::Mask,
    ) {
        let c = &mut *self.chunk;
        let tmax = K::select(mask, c.tmax, K::splat(f32::NEG_INFINITY));
        let h = I::intersect_lanes(pre, prim, &c.origin, &c.dir, c.tmin, tmax);
        if h.mask.none() {
            return;
        }
        let idv = K::ids_splat(id);
        let better = h.mask & closer_lanes(h.t, idv, c.tmax, c.prim);
        c.tmax = K::select(better, h.t, c.tmax);
        c.u = K::select(better, h.u, c.u);
        c.v = K::select(better, h.v, c.v);
        c.prim = K::ids_select(better, idv, c.prim);
        self.scalar_found &= !better.bits();
    }

    /// Lane `i`'s candidate as a hit.
    #[inline]
    pub fn best(&self, i: usize) -> Option<Hit> {
        let c = &*self.chunk;
        Hit::from_lane(c.prim, c.tmax, c.u, c.v, i)
    }

    /// Makes `hit` lane `i`'s candidate (a hit of the scalar kernel).
    #[inline]
    pub fn set_scalar(&mut self, i: usize, hit: Hit) {
        let c = &mut *self.chunk;
        c.tmax.set_lane(i, hit.t);
        c.u.set_lane(i, hit.u);
        c.v.set_lane(i, hit.v);
        let m = K::mask_from_bits(1 << i);
        c.prim = K::ids_select(m, K::ids_splat(hit.prim), c.prim);
        self.scalar_found |= 1 << i;
    }
}

impl<P: Primitive, I: PacketIntersector<P>, L: CellLayout> Grid<P, I, L> {
    /// Closest hits of `rays` traced in packets of `R` registers of
    /// `K::LANES` rays (image tiles when `image_width` is given, else octant
    /// groups), by `walk`. The lane DDA walks each register on its own.
    pub fn trace_packets<K: GridLanes, const R: usize>(
        &self,
        rays: &RayStream,
        hits: &mut [Option<Hit>],
        image_width: Option<usize>,
        walk: PacketWalk,
    ) {
        let mut c = NoCount;
        self.trace_packets_impl::<K, R, _>(rays, hits, image_width, walk, &mut c, |_, _| {})
    }

    /// [`Grid::trace_packets`], also counting the work and SIMD utilization.
    pub fn trace_packets_counted<K: GridLanes, const R: usize>(
        &self,
        rays: &RayStream,
        hits: &mut [Option<Hit>],
        image_width: Option<usize>,
        walk: PacketWalk,
        counters: &mut GridPacketCounters,
    ) {
        self.trace_packets_impl::<K, R, _>(rays, hits, image_width, walk, counters, |_, _| {})
    }

    /// [`Grid::trace_packets_counted`], also giving each ray its packet's
    /// work: lane-cells and lane primitive tests (scalar nested walks
    /// included) over the packet's rays, and the packet's step utilization
    /// ([`crate::work`]).
    pub fn trace_packets_work<K: GridLanes, const R: usize>(
        &self,
        rays: &RayStream,
        hits: &mut [Option<Hit>],
        image_width: Option<usize>,
        walk: PacketWalk,
    ) -> RayWork {
        let mut work = RayWork::zeros(rays.len(), "cells", WorkBasis::PacketMean, true);
        let mut before = GridPacketCounters::default();
        let mut counters = GridPacketCounters::default();
        self.trace_packets_impl::<K, R, _>(
            rays,
            hits,
            image_width,
            walk,
            &mut counters,
            |c: &GridPacketCounters, ids: &[u32]| {
                let n = ids.len().max(1) as f32;
                let cells =
                    (c.lane_cells + c.scalar.cells) - (before.lane_cells + before.scalar.cells);
                let prims =
                    (c.prim_lanes + c.scalar.prims) - (before.prim_lanes + before.scalar.prims);
                let steps = c.steps - before.steps;
                let step_lanes = c.step_lanes - before.step_lanes;
                let share = if steps == 0 {
                    f32::NAN
                } else {
                    step_lanes as f32 / (steps as f32 * K::LANES as f32)
                };
                for &r in ids {
                    work.steps[r as usize] = cells as f32 / n;
                    work.prims[r as usize] = prims as f32 / n;
                    if let Some(l) = &mut work.lanes {
                        l[r as usize] = share;
                    }
                }
                before = *c;
            },
        );
        work
    }

    fn trace_packets_impl<K: GridLanes, const R: usize, C: GridPacketCount>(
        &self,
        rays: &RayStream,
        hits: &mut [Option<Hit>],
        image_width: Option<usize>,
        walk: PacketWalk,
        counter: &mut C,
        mut after_packet: impl FnMut(&C, &[u32]),
    ) {
        let packets = group_rays(rays, R * K::LANES, image_width);
        for &(start, len) in &packets.groups {
            let range = start as usize..(start + len) as usize;
            let (ids, positions) = (&packets.order[range.clone()], &packets.positions[range]);
            let lanes =
                |r: usize| (r * K::LANES).min(ids.len())..((r + 1) * K::LANES).min(ids.len());
            let lane_ids = |r: usize| &ids[lanes(r)];
            let mut chunks: [RayChunk<K>; R] =
                std::array::from_fn(|r| RayChunk::load(rays, &positions[lanes(r)]));
            let mut found = [0u32; R];
            {
                let mut cands = chunks.each_mut().map(|chunk| Candidates {
                    chunk,
                    scalar_found: 0,
                });
                counter.packet();
                let coherent = walk == PacketWalk::Coherent
                    && self.coherent_walk::<K, R, C>(&mut cands, rays.rays, ids, counter);
                if !coherent {
                    if walk == PacketWalk::Coherent {
                        counter.fallback();
                    }
                    for (r, c) in cands.iter_mut().enumerate() {
                        if walk == PacketWalk::LanesUnion {
                            self.lane_walk::<K, true, C>(c, rays.rays, lane_ids(r), counter);
                        } else {
                            self.lane_walk::<K, false, C>(c, rays.rays, lane_ids(r), counter);
                        }
                    }
                }
                for (f, c) in found.iter_mut().zip(&cands) {
                    *f = c.scalar_found;
                }
            }
            for (r, c) in chunks.iter().enumerate() {
                self.store_lane_hits(c, found[r], rays.rays, lane_ids(r), hits);
            }
            after_packet(counter, ids);
        }
    }

    /// Writes a traced packet's hits by ray index, finalizing those found by
    /// the lane kernels.
    fn store_lane_hits<K: Lanes>(
        &self,
        c: &RayChunk<K>,
        scalar_found: u32,
        rays: &[Ray],
        ids: &[u32],
        hits: &mut [Option<Hit>],
    ) {
        let mut prim = [0u32; MAX_LANES];
        let (mut t, mut u, mut v) = ([0.0f32; MAX_LANES], [0.0; MAX_LANES], [0.0; MAX_LANES]);
        K::ids_store(c.prim, &mut prim);
        c.tmax.store(&mut t);
        c.u.store(&mut u);
        c.v.store(&mut v);
        for (i, &r) in ids.iter().enumerate() {
            hits[r as usize] = Hit::from_parts(prim[i], t[i], u[i], v[i]).map(|hit| {
                if scalar_found >> i & 1 != 0 {
                    hit
                } else {
                    let p = &self.prims[hit.prim as usize];
                    hit.refined(|h| I::finalize(p, &rays[r as usize], h))
                }
            });
        }
    }
}
