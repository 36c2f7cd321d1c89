//! Coherent grid traversal: Wald, Ize, Kensler, Knoll and Parker 2006, "Ray
//! tracing animated scenes using coherent grid traversal" (ACM TOG 25(3),
//! SIGGRAPH 2006).
//!
//! A packet whose lanes all travel the same way along one axis `K` (the
//! dominant axis of their summed direction) walks the grid slice by slice
//! along `K`. In each slice it takes the rectangle of cells, in the other two
//! axes `U` and `V`, that the lanes' segments inside the slice overlap, and
//! visits every cell of it: each primitive is tested once per packet (a
//! packet mailbox, as in the paper) against every lane still running. The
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
//! # Exactness
//!
//! The result of a lane is the closest hit, under [`Hit::closer_than`](crate::ray::Hit::closer_than)'s
//! tie rule, over the primitives tested against it, so it does not depend
//! on the order of the tests, and it equals the scalar grid's hit as soon as
//! the tested set contains the primitive of the ray's closest hit over the
//! whole scene (the scalar grid returns that hit: see the robustness notes
//! of [`grid`](super::super), tested against the BVH in tests/grid.rs).
//! Extra tests are harmless: every hit is a hit of the ray. So the walk
//! must only be conservative:
//! - every slice interval is widened by [`MARGIN`] of a cell on both sides,
//!   in `K` (the planes at `k − m` and `k + 1 + m`) and in `U`, `V` (before
//!   rounding down to cell indices). The rounding of a plane distance or of
//!   a point `o + t·d` is a few ε of `|o| + |t·d|`, below `2^-12` of a cell
//!   for rays within thousands of cells of the grid, far below the margin;
//!   the margin is beside the insertion pad, which alone already covers the
//!   scalar walk's rounding;
//! - a lane's segment ends at its candidate's `t` (inclusive, so a tie at
//!   equal `t` with a lower id is still found), and a lane stops only when
//!   its candidate `t` is at or before the next slice's widened start: every
//!   closer or tying hit point then lies in a visited slice;
//! - each primitive is tested once per packet against every lane still
//!   running, whether or not the lane's segment passes the cell, with that
//!   lane's current candidate as `tmax`: a later test could only find hits
//!   at or beyond `tmax`, which `tmax` only shrinking keeps irrelevant, so
//!   the packet mailbox skips nothing a lane needs (also for lanes that had
//!   not yet reached the cell; a lane is never dropped before it stops).
//!
//! A packet qualifies when every valid lane has the same sign of the `K`
//! component and a finite reciprocal of it, and the lanes' slopes across
//! the slices (`d_U / d_K`, `d_V / d_K`) spread by at most
//! [`MAX_SPREAD`] cells per slice, so the rectangles stay small; others are
//! traced by the lane DDA (incoherent bounce packets, mostly).

use super::super::dda::root_span;
use super::super::layout::CellLayout;
use super::super::{CHILD, Grid};
use super::{Candidates, GridLanes, PacketCount};
use crate::geometry::{PacketIntersector, Primitive};
use crate::packet::MAX_LANES;
use crate::ray::Ray;
use crate::simd::{Lanes, Mask};

/// Widening of every slice interval, in cells (see the module docs).
pub const MARGIN: f32 = 1.0 / 256.0;

/// Largest spread of the lanes' slopes, in cells of `U` plus cells of `V`
/// per slice along `K`, for a packet to be traced slice by slice.
pub const MAX_SPREAD: f32 = 1.0;

/// Entries of the per-packet mailbox (direct-mapped by `id mod MBOX`).
const MBOX: usize = 128;

/// What a slice walk reads: the packet's lanes by axis.
struct Frame<W: Lanes> {
    o: [W; 3],
    d: [W; 3],
    inv_k: W,
    /// The dominant axis and the other two.
    k: usize,
    u: usize,
    v: usize,
}

impl<P: Primitive, I: PacketIntersector<P>, L: CellLayout> Grid<P, I, L> {
    /// Traces one register of rays (lane `i` is `rays[ids[i]]`) slice by
    /// slice, updating the candidates in place; `false` (nothing done) if
    /// the packet does not qualify.
    pub(super) fn coherent_walk<W: GridLanes, C: PacketCount>(
        &self,
        st: &mut Candidates<W>,
        rays: &[Ray],
        ids: &[u32],
        counter: &mut C,
    ) -> bool {
        let Some(root) = self.grids.first() else {
            return true;
        };
        let c = &*st.chunk;
        let valid = c.valid.bits();
        if valid == 0 {
            return true;
        }
        let vm = c.valid;
        let o = [c.origin.x, c.origin.y, c.origin.z];
        let d = [c.dir.x, c.dir.y, c.dir.z];
        let zero = W::splat(0.0);
        let sum = |a: usize| W::select(vm, d[a], zero).reduce_add().abs();
        let (sx, sy, sz) = (sum(0), sum(1), sum(2));
        let k = if sx >= sy && sx >= sz {
            0
        } else if sy >= sz {
            1
        } else {
            2
        };
        let (u, v) = ((k + 1) % 3, (k + 2) % 3);
        let neg = c.neg[k].bits() & valid;
        let inv_k = c.inv_dir.get(k);
        let finite = (inv_k.abs().lt(W::splat(f32::INFINITY)) & vm).bits();
        if (neg != 0 && neg != valid) || finite != valid {
            return false;
        }
        // The slopes' spread, in cells per slice.
        let spread = |a: usize| {
            let slope = d[a] * inv_k;
            let hi = W::select(vm, slope, W::splat(f32::NEG_INFINITY)).reduce_max();
            let lo = W::select(vm, slope, W::splat(f32::INFINITY)).reduce_min();
            (hi - lo) * root.cell_size[k] * root.inv_cell_size[a]
        };
        if !(spread(u) + spread(v) <= MAX_SPREAD) {
            return false;
        }
        // Each lane's span in the root grid, as the scalar walk clips it.
        let mut t0 = [f32::INFINITY; MAX_LANES];
        let mut t1 = [f32::NEG_INFINITY; MAX_LANES];
        let mut live = 0u32;
        for (i, &r) in ids.iter().enumerate() {
            if valid >> i & 1 == 0 {
                continue;
            }
            if let Some((a, b)) = root_span(root, &rays[r as usize]) {
                t0[i] = a;
                t1[i] = b;
                live |= 1 << i;
            }
        }
        if live == 0 {
            return true;
        }
        let frame = Frame {
            o,
            d,
            inv_k,
            k,
            u,
            v,
        };
        let pre = I::prepare_lanes(&c.origin, &c.dir);
        let mut mbox = [u32::MAX; MBOX];
        let mut live = live;
        self.slices::<W, C>(
            0,
            &frame,
            W::load(&t0),
            W::load(&t1),
            &mut live,
            true,
            st,
            &pre,
            &mut mbox,
            counter,
        );
        true
    }

    /// Walks grid `g` slice by slice over the lanes' spans `[t0, t1]`.
    /// `live`: the lanes still running (primitives are tested against all
    /// of them); at the root (`root`), lanes that stop are removed from it.
    #[allow(clippy::too_many_arguments)]
    fn slices<W: GridLanes, C: PacketCount>(
        &self,
        g: usize,
        f: &Frame<W>,
        t0: W,
        t1: W,
        live: &mut u32,
        root: bool,
        st: &mut Candidates<W>,
        pre: &I::LanePrepared<W>,
        mbox: &mut [u32; MBOX],
        counter: &mut C,
    ) {
        let h = &self.grids[g];
        let base = h.offsets_base as usize;
        let (k, u, v) = (f.k, f.u, f.v);
        let n = h.res[k] as i32;
        let (kmin, cs, ics) = (h.bounds.min[k], h.cell_size[k], h.inv_cell_size[k]);
        let inf = W::splat(f32::INFINITY);
        let ninf = W::splat(f32::NEG_INFINITY);
        // Lanes with a non-empty span here; the others only take part in tests.
        let mut walking = *live & t0.le(t1).bits();
        if walking == 0 {
            return;
        }
        let wm = W::mask_from_bits(walking);
        // First and last slice: the K coordinate at the spans' ends, widened.
        let kc = |t: W| (f.o[k] + t * f.d[k] - W::splat(kmin)) * W::splat(ics);
        let (ka, kb) = (kc(t0), kc(t1));
        let lo = W::select(wm, ka.min(kb), inf).reduce_min() - MARGIN;
        let hi = W::select(wm, ka.max(kb), ninf).reduce_max() + MARGIN;
        let (first, last) = (
            (lo.floor() as i32).clamp(0, n - 1),
            (hi.floor() as i32).clamp(0, n - 1),
        );
        let backwards = f.inv_k.lane(walking.trailing_zeros() as usize) < 0.0;
        let (mut s, end, step) = if backwards {
            (last, first, -1)
        } else {
            (first, last, 1)
        };
        // Slice `s`'s widened entry and exit distances, per lane.
        let plane = |i: f32| W::splat(kmin + i * cs);
        let bounds = |s: i32| {
            let ta = (plane(s as f32 - MARGIN) - f.o[k]) * f.inv_k;
            let tb = (plane(s as f32 + 1.0 + MARGIN) - f.o[k]) * f.inv_k;
            (ta.min(tb), ta.max(tb))
        };
        let (umin, uics, un) = (h.bounds.min[u], h.inv_cell_size[u], h.res[u] as i32);
        let (vmin, vics, vn) = (h.bounds.min[v], h.inv_cell_size[v], h.res[v] as i32);
        let (mut t_in, mut t_out) = bounds(s);
        loop {
            counter.step(walking.count_ones());
            // The lanes' segments in this slice, ending at their candidates.
            let a = t0.max(t_in);
            let b = t1.min(st.chunk.tmax).min(t_out);
            let m = W::mask_from_bits(walking) & a.le(b);
            if m.any() {
                let at = |t: W, ax: usize| f.o[ax] + t * f.d[ax];
                let (ua, ub, va, vb) = (at(a, u), at(b, u), at(a, v), at(b, v));
                let ulo = W::select(m, ua.min(ub), inf).reduce_min();
                let uhi = W::select(m, ua.max(ub), ninf).reduce_max();
                let vlo = W::select(m, va.min(vb), inf).reduce_min();
                let vhi = W::select(m, va.max(vb), ninf).reduce_max();
                let idx = |x: f32, min: f32, ics: f32, n: i32, w: f32| {
                    (((x - min) * ics + w).floor() as i32).clamp(0, n - 1)
                };
                let (u0, u1) = (
                    idx(ulo, umin, uics, un, -MARGIN),
                    idx(uhi, umin, uics, un, MARGIN),
                );
                let (v0, v1) = (
                    idx(vlo, vmin, vics, vn, -MARGIN),
                    idx(vhi, vmin, vics, vn, MARGIN),
                );
                let lanes = m.bits().count_ones();
                for cv in v0..=v1 {
                    for cu in u0..=u1 {
                        let mut cell = [0u32; 3];
                        cell[k] = s as u32;
                        cell[u] = cu as u32;
                        cell[v] = cv as u32;
                        counter.cell(lanes);
                        let slot = base + L::index(&h.dims, cell[0], cell[1], cell[2]);
                        let (lo, hi) =
                            (self.offsets[slot] as usize, self.offsets[slot + 1] as usize);
                        if lo == hi {
                            continue;
                        }
                        let head = self.items[lo];
                        if head & CHILD != 0 {
                            let child = (head & !CHILD) as usize;
                            let (ca, cb) = (W::select(m, a, inf), W::select(m, b, ninf));
                            self.slices::<W, C>(
                                child, f, ca, cb, live, false, st, pre, mbox, counter,
                            );
                            continue;
                        }
                        for &id in &self.items[lo..hi] {
                            let e = &mut mbox[id as usize % MBOX];
                            if *e == id {
                                continue;
                            }
                            *e = id;
                            counter.prim(live.count_ones());
                            st.test::<P, I>(
                                pre,
                                &self.prims[id as usize],
                                id,
                                W::mask_from_bits(*live),
                            );
                        }
                    }
                }
            }
            if s == end {
                return;
            }
            s += step;
            (t_in, t_out) = bounds(s);
            // Lanes go on while the next slice starts before their candidate
            // and within their span (NaN stops), as in the scalar walk.
            let go = (t_in.lt(st.chunk.tmax) & t_in.le(t1)).bits();
            if root {
                *live &= go;
            }
            walking &= go & *live;
            if walking == 0 {
                return;
            }
        }
    }
}
