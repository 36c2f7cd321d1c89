//! Closest hits in structure-of-arrays form: the output side of a ray
//! stream.
//!
//! A packet kernel holds each chunk's hits as four vectors (primitive id,
//! `t`, `u`, `v`). Where hits go is a [`HitSink`]: one `Option<Hit>` per
//! ray in ray order (the user's call, scattered from the chunk's
//! registers to rows of the caller's list), or SoA columns. Packet APIs
//! also return SoA hits (Embree's
//! `rtcIntersect16` fills the caller's `RTCRayHit16` columns), so that is
//! what [`HitSoA`] is: one column per field, each hit at the same position
//! as its ray in the stream's SoA columns ([`RayStream::position`]; for an
//! image, the tile layout of [`crate::packet::RaySoA`]). A whole chunk of a
//! tile is then a contiguous run and stores with four vector stores.
//!
//! [`HitSoA::to_hits`] gives the per-ray `Option<Hit>` list of SoA columns;
//! the report's kernel-only column leaves it, like the transpose of the
//! rays into SoA form, out of the clock.

use crate::packet::RayStream;
use crate::ray::Hit;
use crate::simd::Lanes;

/// The primitive id of a position with no hit.
pub use crate::ray::NO_HIT;

/// Closest hits by SoA position (see the module docs). `t`, `u` and `v` mean
/// something only where `prim` is not [`NO_HIT`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HitSoA {
    prim: Vec<u32>,
    t: Vec<f32>,
    u: Vec<f32>,
    v: Vec<f32>,
}

impl HitSoA {
    /// Columns for `len` rays, all without a hit.
    pub fn new(len: usize) -> Self {
        HitSoA {
            prim: vec![NO_HIT; len],
            t: vec![0.0; len],
            u: vec![0.0; len],
            v: vec![0.0; len],
        }
    }

    pub fn len(&self) -> usize {
        self.prim.len()
    }

    pub fn is_empty(&self) -> bool {
        self.prim.is_empty()
    }

    /// Grows or shrinks to `len` positions (new ones without a hit).
    pub fn resize(&mut self, len: usize) {
        self.prim.resize(len, NO_HIT);
        self.t.resize(len, 0.0);
        self.u.resize(len, 0.0);
        self.v.resize(len, 0.0);
    }

    /// The hit at SoA position `pos`.
    #[inline]
    pub fn at(&self, pos: usize) -> Option<Hit> {
        hit_at(&self.prim, &self.t, &self.u, &self.v, pos)
    }

    /// The hit of ray `i` of `stream` (the stream these columns were traced
    /// for).
    pub fn of_ray(&self, stream: &RayStream, i: usize) -> Option<Hit> {
        self.at(stream.position(i))
    }

    /// The columns, writable, for tracing into.
    pub fn columns(&mut self) -> HitColumns<'_> {
        HitColumns {
            prim: &mut self.prim,
            t: &mut self.t,
            u: &mut self.u,
            v: &mut self.v,
        }
    }

    /// Every ray's hit of `stream`, in ray order.
    pub fn to_hits(&self, stream: &RayStream) -> Vec<Option<Hit>> {
        let mut out = vec![None; stream.len()];
        self.write_hits(stream, &mut out);
        out
    }

    /// [`HitSoA::to_hits`] into `out` (one entry per ray of `stream`).
    pub fn write_hits(&self, stream: &RayStream, out: &mut [Option<Hit>]) {
        assert_eq!(out.len(), stream.len(), "one entry per ray");
        assert!(self.len() >= stream.len(), "columns for every ray");
        match stream.image_width {
            Some(w) => {
                for (y, row) in out.chunks_mut(w).enumerate() {
                    for (x, h) in row.iter_mut().enumerate() {
                        *h = self.at(stream.image_position(x, y, w));
                    }
                }
            }
            None => {
                for (h, pos) in out.iter_mut().zip(0..) {
                    *h = self.at(pos);
                }
            }
        }
    }
}

/// Runs a kernel that writes one `Option<Hit>` per ray of `stream` (into a
/// reused per-thread buffer) and stores each hit at its ray's position in
/// `hits`: the SoA output of accelerators whose kernels give hits by ray.
pub fn trace_via_aos(
    stream: &RayStream,
    hits: &mut HitColumns<'_>,
    trace: impl FnOnce(&mut [Option<Hit>]),
) {
    thread_local! {
        static AOS_SCRATCH: std::cell::RefCell<Vec<Option<Hit>>> =
            const { std::cell::RefCell::new(Vec::new()) };
    }
    AOS_SCRATCH.with_borrow_mut(|buf| {
        buf.resize(stream.len(), None);
        trace(&mut buf[..]);
        for (i, h) in buf.iter().enumerate() {
            hits.set(stream.position(i), *h);
        }
    });
}

/// A chunk's hit lanes as arrays, for storing lane by lane.
type LaneArrays = (
    [u32; crate::packet::MAX_LANES],
    [f32; crate::packet::MAX_LANES],
    [f32; crate::packet::MAX_LANES],
    [f32; crate::packet::MAX_LANES],
);

#[inline(always)]
fn lane_arrays<K: Lanes>(prim: K::Ids, t: K, u: K, v: K) -> LaneArrays {
    use crate::packet::MAX_LANES;
    let mut out: LaneArrays = (
        [0; MAX_LANES],
        [0.0; MAX_LANES],
        [0.0; MAX_LANES],
        [0.0; MAX_LANES],
    );
    K::ids_store(prim, &mut out.0);
    t.store(&mut out.1);
    u.store(&mut out.2);
    v.store(&mut out.3);
    out
}

#[inline(always)]
fn hit_at(prim: &[u32], t: &[f32], u: &[f32], v: &[f32], pos: usize) -> Option<Hit> {
    Hit::from_parts(prim[pos], t[pos], u[pos], v[pos])
}

/// A writable view of hit columns (all of a [`HitSoA`] or a range of it),
/// indexed by SoA position like the stream traced into it.
#[derive(Debug)]
pub struct HitColumns<'a> {
    prim: &'a mut [u32],
    t: &'a mut [f32],
    u: &'a mut [f32],
    v: &'a mut [f32],
}

impl<'a> HitColumns<'a> {
    pub fn len(&self) -> usize {
        self.prim.len()
    }

    pub fn is_empty(&self) -> bool {
        self.prim.is_empty()
    }

    /// Positions `..mid` and `mid..`, as two views (for parallel work items:
    /// a stream sliced at `mid` has its SoA positions shifted the same way).
    pub fn split_at(self, mid: usize) -> (HitColumns<'a>, HitColumns<'a>) {
        let (p0, p1) = self.prim.split_at_mut(mid);
        let (t0, t1) = self.t.split_at_mut(mid);
        let (u0, u1) = self.u.split_at_mut(mid);
        let (v0, v1) = self.v.split_at_mut(mid);
        (
            HitColumns {
                prim: p0,
                t: t0,
                u: u0,
                v: v0,
            },
            HitColumns {
                prim: p1,
                t: t1,
                u: u1,
                v: v1,
            },
        )
    }

    /// Consecutive views of `step` positions each (the last may be shorter).
    pub fn chunks(self, step: usize) -> Vec<HitColumns<'a>> {
        let step = step.max(1);
        let mut parts = Vec::with_capacity(self.len().div_ceil(step));
        let mut rest = self;
        while !rest.is_empty() {
            let mid = step.min(rest.len());
            let (head, tail) = rest.split_at(mid);
            parts.push(head);
            rest = tail;
        }
        parts
    }

    /// The hit at position `pos`.
    #[inline]
    pub fn at(&self, pos: usize) -> Option<Hit> {
        hit_at(self.prim, self.t, self.u, self.v, pos)
    }

    /// Prefetches the columns at positions `start..start + n` (clipped), one
    /// cache line at a time, ahead of storing hits there.
    #[inline(always)]
    pub fn prefetch_run(&self, start: usize, n: usize) {
        const PER_LINE: usize = 64 / size_of::<f32>();
        let end = (start + n).min(self.len());
        for p in (start..end).step_by(PER_LINE) {
            crate::simd::prefetch(&self.prim[p]);
            crate::simd::prefetch(&self.t[p]);
            crate::simd::prefetch(&self.u[p]);
            crate::simd::prefetch(&self.v[p]);
        }
    }

    /// Sets the hit at position `pos`.
    #[inline(always)]
    pub fn set(&mut self, pos: usize, hit: Option<Hit>) {
        match hit {
            Some(h) => {
                self.prim[pos] = h.prim;
                self.t[pos] = h.t;
                self.u[pos] = h.u;
                self.v[pos] = h.v;
            }
            None => self.prim[pos] = NO_HIT,
        }
    }

    /// Sets the hits at SoA `positions` from a chunk's lanes (lane `k` holds
    /// the ray at `positions[k]`; `prim` is [`NO_HIT`] for a miss). The
    /// positions strictly increase, as [`crate::packet::for_each_packet`]
    /// makes them. A full chunk of consecutive positions (a whole tile's
    /// block) is four vector stores; any other is stored lane by lane.
    #[inline(always)]
    pub fn store_lanes<K: Lanes>(&mut self, positions: &[u32], prim: K::Ids, t: K, u: K, v: K) {
        let n = positions.len();
        if n == 0 {
            return;
        }
        debug_assert!(positions.is_sorted_by(|a, b| a < b));
        let first = positions[0] as usize;
        if n == K::LANES && positions[n - 1] as usize == first + n - 1 {
            // Strictly increasing positions with equal ends are a run.
            let run = first..first + n;
            K::ids_store(prim, &mut self.prim[run.clone()]);
            t.store(&mut self.t[run.clone()]);
            u.store(&mut self.u[run.clone()]);
            v.store(&mut self.v[run]);
            return;
        }
        let (p, tt, uu, vv) = lane_arrays::<K>(prim, t, u, v);
        for (k, &pos) in positions.iter().enumerate() {
            let pos = pos as usize;
            self.prim[pos] = p[k];
            self.t[pos] = tt[k];
            self.u[pos] = uu[k];
            self.v[pos] = vv[k];
        }
    }
}

/// Where a packet kernel puts a traced chunk's hits: SoA columns by the
/// rays' positions ([`HitColumns`]), or one `Option<Hit>` per ray in ray
/// order (`[Option<Hit>]`), scattered straight from the chunk's registers.
pub trait HitSink {
    /// Stores a chunk's lanes: lane `k` is ray `ids[k]`, at SoA position
    /// `positions[k]` (`prim` is [`NO_HIT`] for a miss).
    fn store_lanes<K: Lanes>(
        &mut self,
        ids: &[u32],
        positions: &[u32],
        prim: K::Ids,
        t: K,
        u: K,
        v: K,
    );
    /// Stores the hit of ray `id`, at SoA position `position`.
    fn set_hit(&mut self, id: usize, position: usize, hit: Option<Hit>);
    /// Starts fetching where the `n` hits after SoA position `last` will go
    /// (the next image tile's, in the tile layout).
    #[inline(always)]
    fn prefetch_after(&self, _last: usize, _n: usize) {}
    /// Starts fetching the hits of the pixels `from..to` (corners, exclusive
    /// end) of a row-major image `width` wide, stored by ray index.
    #[inline(always)]
    fn prefetch_pixels(&self, _width: usize, _from: (usize, usize), _to: (usize, usize)) {}
}

impl HitSink for HitColumns<'_> {
    #[inline(always)]
    fn store_lanes<K: Lanes>(
        &mut self,
        _: &[u32],
        positions: &[u32],
        prim: K::Ids,
        t: K,
        u: K,
        v: K,
    ) {
        HitColumns::store_lanes::<K>(self, positions, prim, t, u, v)
    }
    #[inline(always)]
    fn set_hit(&mut self, _: usize, position: usize, hit: Option<Hit>) {
        self.set(position, hit)
    }
    #[inline(always)]
    fn prefetch_after(&self, last: usize, n: usize) {
        self.prefetch_run(last + 1, n)
    }
}

impl HitSink for [Option<Hit>] {
    #[inline(always)]
    fn store_lanes<K: Lanes>(&mut self, ids: &[u32], _: &[u32], prim: K::Ids, t: K, u: K, v: K) {
        let (p, tt, uu, vv) = lane_arrays::<K>(prim, t, u, v);
        let mut put = |k: usize| {
            self[ids[k] as usize] = Hit::from_parts(p[k], tt[k], uu[k], vv[k]);
        };
        // A whole chunk of an image tile holds columns of 4 pixels
        // (`crate::packet::for_each_tile`): store it row by row, so that
        // consecutive stores fill one row's run of hits in the caller's
        // row-major list instead of four rows in turn.
        let n = ids.len();
        if n == K::LANES && n >= 8 && n.is_multiple_of(4) && ids[4] == ids[0] + 1 {
            for r in 0..4 {
                for c in 0..n / 4 {
                    put(4 * c + r);
                }
            }
        } else {
            (0..n).for_each(put);
        }
    }
    #[inline(always)]
    fn set_hit(&mut self, id: usize, _: usize, hit: Option<Hit>) {
        self[id] = hit;
    }
    #[inline(always)]
    fn prefetch_pixels(&self, width: usize, from: (usize, usize), to: (usize, usize)) {
        crate::packet::prefetch_rows(self, width, from, to)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packet::RaySoA;
    use crate::ray::Ray;
    use glam::Vec3;

    fn image_rays(w: usize, h: usize) -> Vec<Ray> {
        (0..w * h)
            .map(|i| Ray::infinite(Vec3::new(i as f32, 0.0, 0.0), Vec3::Z))
            .collect()
    }

    #[test]
    fn hits_land_at_their_rays_positions() {
        for (w, h) in [(1, 1), (5, 3), (16, 16), (37, 21)] {
            let rays = image_rays(w, h);
            for width in [None, Some(w)] {
                let soa = RaySoA::new(&rays, width);
                let stream = RayStream::new(&rays, &soa);
                let mut hits = HitSoA::new(rays.len());
                let mut cols = hits.columns();
                for i in (0..rays.len()).filter(|i| i % 3 != 0) {
                    let hit = Hit::new(i as u32, i as f32, 0.25, 0.5);
                    cols.set(stream.position(i), Some(hit));
                }
                let aos = hits.to_hits(&stream);
                for (i, hit) in aos.iter().enumerate() {
                    assert_eq!(hit.is_some(), i % 3 != 0, "ray {i} of {w}x{h}");
                    if let Some(h) = hit {
                        assert_eq!((h.prim, h.t), (i as u32, i as f32));
                        assert_eq!(Some(*h), hits.of_ray(&stream, i));
                    }
                }
            }
        }
    }

    #[test]
    fn chunk_stores_match_lane_by_lane_stores() {
        use wide::{f32x16, u32x16};
        let (w, h) = (20, 16);
        let rays = image_rays(w, h);
        let soa = RaySoA::new(&rays, Some(w));
        let stream = RayStream::new(&rays, &soa);
        // A whole block (contiguous) and a scattered set of rays.
        let block: Vec<u32> = {
            let mut ids: Vec<u32> = (0..rays.len() as u32).collect();
            ids.sort_by_key(|&i| stream.position(i as usize));
            ids[16..32].to_vec()
        };
        let scattered: Vec<u32> = vec![0, 21, 45, 300];
        for mut ids in [block, scattered] {
            ids.sort_by_key(|&i| stream.position(i as usize));
            let positions: Vec<u32> = ids
                .iter()
                .map(|&i| stream.position(i as usize) as u32)
                .collect();
            let prim = u32x16::from(std::array::from_fn(|k| {
                if k % 4 == 1 { NO_HIT } else { 100 + k as u32 }
            }));
            let t = f32x16::from(std::array::from_fn(|k| k as f32 + 0.5));
            let u = f32x16::splat(0.125);
            let v = f32x16::splat(0.375);
            let mut vector = HitSoA::new(rays.len());
            vector
                .columns()
                .store_lanes::<f32x16>(&positions, prim, t, u, v);
            let mut lanes = HitSoA::new(rays.len());
            let mut cols = lanes.columns();
            for (k, &i) in ids.iter().enumerate() {
                let p = prim.as_array()[k];
                let hit = (p != NO_HIT).then_some(Hit::new(p, k as f32 + 0.5, 0.125, 0.375));
                cols.set(stream.position(i as usize), hit);
            }
            assert_eq!(vector.to_hits(&stream), lanes.to_hits(&stream));
        }
    }

    #[test]
    fn split_views_cover_the_columns_in_order() {
        let mut hits = HitSoA::new(10);
        let parts = hits.columns().chunks(4);
        assert_eq!(parts.iter().map(|p| p.len()).collect::<Vec<_>>(), [4, 4, 2]);
        for (k, mut p) in parts.into_iter().enumerate() {
            let hit = Hit::new(k as u32, 1.0, 0.0, 0.0);
            p.set(0, Some(hit));
        }
        let prims: Vec<_> = (0..10).map(|i| hits.at(i).map(|h| h.prim)).collect();
        assert_eq!(prims[0], Some(0));
        assert_eq!(prims[4], Some(1));
        assert_eq!(prims[8], Some(2));
        assert_eq!(prims.iter().filter(|p| p.is_some()).count(), 3);
    }
}
