//! Coherent grid traversal: Wald, Ize, Kensler, Knoll and Parker 2006, "Ray
//! tracing animated scenes using coherent grid traversal" (ACM TOG 25(3),
//! SIGGRAPH 2006).
//!
//! A packet of `R` registers of rays (one register, or a 64- or 256-ray
//! image tile as in the paper) whose lanes all travel the same way along one
//! axis `k` (the dominant axis of their summed direction) walks the grid
//! slice by slice
//! along `k`. In each slice it takes the rectangle of cells, in the other two
//! axes `u` and `v`, that the lanes' segments inside the slice overlap, and
//! visits every cell of it: each primitive is tested once per packet (a
//! packet mailbox, as in the paper) against every register with a lane still running. The
//! walk ends when every lane's candidate is closer than the next slice's
//! start, or the slices run out. A refined cell is walked the same way: its
//! child grid's slices over the lanes' segments in the parent slice.
//!
//! The paper bounds the slice's rectangle by the packet's frustum (four
//! corner rays); here it is the exact extent of the lanes themselves (their
//! entry and exit points in the slice, `min` and `max` over the lanes),
//! which is never larger for a tile of camera rays and needs no frustum
//! construction. The paper's SIMD frustum culling of triangles is not done.
//!
//! A packet qualifies when every valid lane has the same sign of the `k`
//! component and a finite reciprocal of it, and the lanes' slopes across
//! the slices (`d_U / d_K`, `d_V / d_K`) spread by at most
//! [`MAX_SPREAD`] cells per slice, so the rectangles stay small; others are
//! traced by the lane DDA (incoherent bounce packets, mostly).
//!
//! Why the walk finds every lane's scalar hit, rule by rule, is in
//! `cgt_exactness.md` beside this file (included below).
#![doc = include_str!("cgt_exactness.md")]

use super::super::dda::root_span;
use super::super::layout::CellLayout;
use super::super::{CHILD, Grid};
use super::{Candidates, GridLanes, GridPacketCount};
use crate::geometry::{PacketIntersector, Primitive};
use crate::packet::MAX_LANES;
use crate::ray::Ray;
use crate::simd::{Lanes, Mask};

/// Widening of every slice interval, in cells (see the module docs).
pub const MARGIN: f32 = 1.0 / 256.0;

/// Largest spread of the lanes' slopes, in cells of `u` plus cells of `v`
/// per slice along `k`, for a packet to be traced slice by slice.
pub const MAX_SPREAD: f32 = 1.0;

/// Entries of the per-packet mailbox (direct-mapped by `id mod MBOX`).
const MBOX: usize = 256;

/// One register's lanes by axis.
struct Reg<K: Lanes> {
    o: [K; 3],
    d: [K; 3],
    inv_k: K,
    /// Each lane's span in the root grid (empty for lanes that miss it).
    t0: K,
    t1: K,
}

/// What a slice walk reads: the packet's registers and its axes.
struct Frame<K: Lanes, const R: usize> {
    regs: [Reg<K>; R],
    /// The dominant axis and the other two.
    k: usize,
    u: usize,
    v: usize,
    backwards: bool,
}

/// The packet's shared state: the lanes still running per register.
struct Run<'a, 'b, K: Lanes, P, I: PacketIntersector<P>, const R: usize>
where
    P: Primitive,
{
    cands: &'a mut [Candidates<'b, K>; R],
    pre: [I::LanePrepared<K>; R],
    live: [u32; R],
    mbox: [u32; MBOX],
}

impl<P: Primitive, I: PacketIntersector<P>, L: CellLayout> Grid<P, I, L> {
    /// Traces a packet of `R` registers of rays (lane `i` of register `r` is
    /// `rays[ids[r · K::LANES + i]]`) slice by slice, updating the candidates
    /// in place; `false` (nothing done) if the packet does not qualify.
    pub(super) fn coherent_walk<K: GridLanes, const R: usize, C: GridPacketCount>(
        &self,
        cands: &mut [Candidates<K>; R],
        rays: &[Ray],
        ids: &[u32],
        counter: &mut C,
    ) -> bool {
        let Some(root) = self.grids.first() else {
            return true;
        };
        let inf = K::splat(f32::INFINITY);
        let ninf = K::splat(f32::NEG_INFINITY);
        let zero = K::splat(0.0);
        let mut valid = [0u32; R];
        let mut sum = [0.0f32; 3];
        for (r, c) in cands.iter().enumerate() {
            valid[r] = c.chunk.valid.bits();
            let d = [c.chunk.dir.x, c.chunk.dir.y, c.chunk.dir.z];
            for a in 0..3 {
                sum[a] += K::select(c.chunk.valid, d[a], zero).reduce_add();
            }
        }
        if valid.iter().all(|&v| v == 0) {
            return true;
        }
        let [sx, sy, sz] = sum.map(f32::abs);
        let k = if sx >= sy && sx >= sz {
            0
        } else if sy >= sz {
            1
        } else {
            2
        };
        let (u, v) = ((k + 1) % 3, (k + 2) % 3);
        // Every valid lane: the same sign along k and a finite reciprocal;
        // and the slopes' spread, in cells per slice, small.
        let (mut negs, mut count) = (0u32, 0u32);
        let mut slope_lo = [f32::INFINITY; 3];
        let mut slope_hi = [f32::NEG_INFINITY; 3];
        for (r, c) in cands.iter().enumerate() {
            let ch = &*c.chunk;
            let vm = ch.valid;
            let inv_k = ch.inv_dir.get(k);
            if (inv_k.abs().lt(inf) & vm).bits() != valid[r] {
                return false;
            }
            negs += (ch.neg[k] & vm).bits().count_ones();
            count += valid[r].count_ones();
            for a in [u, v] {
                let slope = ch.dir.get(a) * inv_k;
                slope_lo[a] = slope_lo[a].min(K::select(vm, slope, inf).reduce_min());
                slope_hi[a] = slope_hi[a].max(K::select(vm, slope, ninf).reduce_max());
            }
        }
        if negs != 0 && negs != count {
            return false;
        }
        let spread =
            |a: usize| (slope_hi[a] - slope_lo[a]) * root.cell_size[k] * root.inv_cell_size[a];
        if !(spread(u) + spread(v) <= MAX_SPREAD) {
            return false;
        }
        // Each lane's span in the root grid, as the scalar walk clips it.
        let mut live = [0u32; R];
        let regs: [Reg<K>; R] = std::array::from_fn(|r| {
            let ch = &*cands[r].chunk;
            let mut t0 = [f32::INFINITY; MAX_LANES];
            let mut t1 = [f32::NEG_INFINITY; MAX_LANES];
            let lo = (r * K::LANES).min(ids.len());
            let hi = ((r + 1) * K::LANES).min(ids.len());
            for (i, &id) in ids[lo..hi].iter().enumerate() {
                if valid[r] >> i & 1 == 0 {
                    continue;
                }
                if let Some((a, b)) = root_span(root, &rays[id as usize]) {
                    t0[i] = a;
                    t1[i] = b;
                    live[r] |= 1 << i;
                }
            }
            Reg {
                o: [ch.origin.x, ch.origin.y, ch.origin.z],
                d: [ch.dir.x, ch.dir.y, ch.dir.z],
                inv_k: ch.inv_dir.get(k),
                t0: K::load(&t0),
                t1: K::load(&t1),
            }
        });
        if live.iter().all(|&l| l == 0) {
            return true;
        }
        let frame = Frame {
            regs,
            k,
            u,
            v,
            backwards: negs != 0,
        };
        let pre = std::array::from_fn(|r| {
            let ch = &*cands[r].chunk;
            I::prepare_lanes(&ch.origin, &ch.dir)
        });
        let mut run = Run::<K, P, I, R> {
            cands,
            pre,
            live,
            mbox: [u32::MAX; MBOX],
        };
        let spans: [(K, K); R] = std::array::from_fn(|r| (frame.regs[r].t0, frame.regs[r].t1));
        self.slices::<K, R, C>(0, &frame, &spans, true, &mut run, counter);
        true
    }

    /// Walks grid `g` slice by slice over the lanes' spans `[t0, t1]` (per
    /// register). At the root (`root`), lanes that stop are removed from
    /// `run.live`; primitives are always tested against all live lanes.
    fn slices<K: GridLanes, const R: usize, C: GridPacketCount>(
        &self,
        g: usize,
        f: &Frame<K, R>,
        spans: &[(K, K); R],
        root: bool,
        run: &mut Run<K, P, I, R>,
        counter: &mut C,
    ) {
        let h = &self.grids[g];
        let base = h.offsets_base as usize;
        let (k, u, v) = (f.k, f.u, f.v);
        let n = h.res[k] as i32;
        let (kmin, cs, ics) = (h.bounds.min[k], h.cell_size[k], h.inv_cell_size[k]);
        let inf = K::splat(f32::INFINITY);
        let ninf = K::splat(f32::NEG_INFINITY);
        // Lanes with a non-empty span here; the others only take part in tests.
        let mut walking = [0u32; R];
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for r in 0..R {
            let (t0, t1) = spans[r];
            walking[r] = run.live[r] & t0.le(t1).bits();
            if walking[r] == 0 {
                continue;
            }
            // First and last slice: the k coordinate at the spans' ends.
            let reg = &f.regs[r];
            let kc = |t: K| (reg.o[k] + t * reg.d[k] - K::splat(kmin)) * K::splat(ics);
            let (ka, kb) = (kc(t0), kc(t1));
            let wm = K::mask_from_bits(walking[r]);
            lo = lo.min(K::select(wm, ka.min(kb), inf).reduce_min());
            hi = hi.max(K::select(wm, ka.max(kb), ninf).reduce_max());
        }
        if walking.iter().all(|&w| w == 0) {
            return;
        }
        let (first, last) = (
            ((lo - MARGIN).floor() as i32).clamp(0, n - 1),
            ((hi + MARGIN).floor() as i32).clamp(0, n - 1),
        );
        let (mut s, end, step) = if f.backwards {
            (last, first, -1)
        } else {
            (first, last, 1)
        };
        // Slice `s`'s widened entry and exit distances in register `r`.
        let bounds = |r: usize, s: i32| {
            let reg = &f.regs[r];
            let ta = (K::splat(kmin + (s as f32 - MARGIN) * cs) - reg.o[k]) * reg.inv_k;
            let tb = (K::splat(kmin + (s as f32 + 1.0 + MARGIN) * cs) - reg.o[k]) * reg.inv_k;
            (ta.min(tb), ta.max(tb))
        };
        let (umin, uics, un) = (h.bounds.min[u], h.inv_cell_size[u], h.res[u] as i32);
        let (vmin, vics, vn) = (h.bounds.min[v], h.inv_cell_size[v], h.res[v] as i32);
        let idx = |x: f32, min: f32, ics: f32, n: i32, w: f32| {
            (((x - min) * ics + w).floor() as i32).clamp(0, n - 1)
        };
        // The lanes' segments in the current slice, ending at their candidates.
        let mut seg: [(K, K); R] = [(inf, ninf); R];
        let mut in_slice = [0u32; R];
        loop {
            let (mut ulo, mut uhi) = (f32::INFINITY, f32::NEG_INFINITY);
            let (mut vlo, mut vhi) = (f32::INFINITY, f32::NEG_INFINITY);
            let mut lanes = 0;
            for r in 0..R {
                in_slice[r] = 0;
                if walking[r] == 0 {
                    continue;
                }
                counter.step(walking[r].count_ones());
                let (t_in, t_out) = bounds(r, s);
                let (t0, t1) = spans[r];
                let a = t0.max(t_in);
                // Never ending before the span starts: a candidate found
                // there (another lane's cell; rounding puts the hit just
                // outside the padded box) leaves the span's first cell,
                // where a tie of lower id may be, as in the scalar walk.
                let b = t1.min(run.cands[r].chunk.tmax.max(t0)).min(t_out);
                let m = K::mask_from_bits(walking[r]) & a.le(b);
                in_slice[r] = m.bits();
                if m.none() {
                    continue;
                }
                seg[r] = (a, b);
                lanes += in_slice[r].count_ones();
                let reg = &f.regs[r];
                let at = |t: K, ax: usize| reg.o[ax] + t * reg.d[ax];
                let (ua, ub, va, vb) = (at(a, u), at(b, u), at(a, v), at(b, v));
                ulo = ulo.min(K::select(m, ua.min(ub), inf).reduce_min());
                uhi = uhi.max(K::select(m, ua.max(ub), ninf).reduce_max());
                vlo = vlo.min(K::select(m, va.min(vb), inf).reduce_min());
                vhi = vhi.max(K::select(m, va.max(vb), ninf).reduce_max());
            }
            if lanes > 0 {
                let (u0, u1) = (
                    idx(ulo, umin, uics, un, -MARGIN),
                    idx(uhi, umin, uics, un, MARGIN),
                );
                let (v0, v1) = (
                    idx(vlo, vmin, vics, vn, -MARGIN),
                    idx(vhi, vmin, vics, vn, MARGIN),
                );
                for cv in v0..=v1 {
                    for cu in u0..=u1 {
                        let mut cell = [0u32; 3];
                        cell[k] = s as u32;
                        cell[u] = cu as u32;
                        cell[v] = cv as u32;
                        counter.cell_lanes(lanes);
                        let slot = base + L::index(&h.dims, cell[0], cell[1], cell[2]);
                        let (first, end) =
                            (self.offsets[slot] as usize, self.offsets[slot + 1] as usize);
                        if first == end {
                            continue;
                        }
                        counter.cell();
                        let head = self.items[first];
                        if head & CHILD != 0 {
                            // The child grid over the lanes' segments in this slice.
                            let child = (head & !CHILD) as usize;
                            let sub: [(K, K); R] = std::array::from_fn(|r| {
                                let m = K::mask_from_bits(in_slice[r]);
                                (K::select(m, seg[r].0, inf), K::select(m, seg[r].1, ninf))
                            });
                            self.slices::<K, R, C>(child, f, &sub, false, run, counter);
                            continue;
                        }
                        for &id in &self.items[first..end] {
                            let e = &mut run.mbox[id as usize % MBOX];
                            if *e == id {
                                continue;
                            }
                            *e = id;
                            let prim = &self.prims[id as usize];
                            for r in 0..R {
                                let live = run.live[r];
                                if live == 0 {
                                    continue;
                                }
                                counter.prim(live.count_ones());
                                run.cands[r].test::<P, I>(
                                    &run.pre[r],
                                    prim,
                                    id,
                                    K::mask_from_bits(live),
                                );
                            }
                        }
                    }
                }
            }
            if s == end {
                return;
            }
            s += step;
            // Lanes go on while the next slice starts before their candidate
            // and within their span (NaN stops), as in the scalar walk.
            let mut any = false;
            for r in 0..R {
                if walking[r] == 0 {
                    continue;
                }
                let (t_in, _) = bounds(r, s);
                let go = (t_in.lt(run.cands[r].chunk.tmax) & t_in.le(spans[r].1)).bits();
                if root {
                    run.live[r] &= go;
                }
                walking[r] &= go & run.live[r];
                any |= walking[r] != 0;
            }
            if !any {
                return;
            }
        }
    }
}
