//! The lane-parallel 3D-DDA: every lane of a register walks its own cells
//! of the root grid (Amanatides and Woo 1987) under an active mask.
//!
//! Per lane the walk starts from the scalar walk's own per-ray constants
//! ([`start_axes`](super::super::dda), computed lane by lane with the scalar
//! code: the slab clip, the start cell, `t₀`, `Δt`, the first plane
//! distances), then steps in SIMD with the scalar arithmetic: the same
//! choice of axis at equal plane distances (x over y over z as written in
//! the scalar walk), the plane distance recomputed as `t₀ + k·Δt` with the
//! same fused multiply-add ([`GridLanes::dda_mul_add`]), and the same stop
//! rule (`next entry < candidate t` and `≤ span end` to go on). So a lane
//! visits exactly the scalar walk's cells, in order.
//!
//! Per step the lanes are grouped by cell: each distinct non-empty cell's
//! primitives are tested once, against the mask of lanes in it, each lane
//! with its current `tmax`, in the cell's order: what the scalar walk of
//! each of those lanes tests, with the same bounds. The alternative, each
//! cell's primitives against every active lane (`packet{4,8,16}u`), tests
//! more pairs in fuller registers; its hits are still the scalar ones, but
//! by the argument of coherent traversal (every extra test is a hit of the
//! ray or none, see [`cgt`](super::cgt)), not by construction. A lane whose cell is refined walks
//! that cell's child grid on the scalar path over its span in the cell, as
//! the scalar walk does. Hence every lane ends with the scalar grid's hit,
//! bit for bit (tests/grid_packets.rs).

use super::super::dda::{MAILBOX, State, root_span, start_axes};
use super::super::layout::CellLayout;
use super::super::{CHILD, Grid};
use super::{Candidates, GridLanes, GridPacketCount};
use crate::geometry::{PacketIntersector, Primitive};
use crate::packet::MAX_LANES;
use crate::ray::Ray;
use crate::simd::{Lanes, Mask};

/// One axis of every lane's walk: the scalar [`Axis`](super::super::dda)
/// fields in lanes (indices as exact floats).
#[derive(Clone, Copy)]
struct AxisLanes<K> {
    cell: K,
    step: K,
    out: K,
    k: K,
    base: K,
    delta: K,
    t_next: K,
}

impl<K: GridLanes> AxisLanes<K> {
    /// Steps the lanes of `m` one cell; returns the lanes that left the grid.
    #[inline(always)]
    fn advance(&mut self, m: K::Mask) -> K::Mask {
        let next = self.cell + self.step;
        let left = m & next.eq(self.out);
        let stay = m & !left;
        self.cell = K::select(m, next, self.cell);
        self.k = K::select(stay, self.k + self.step, self.k);
        self.t_next = K::select(stay, self.k.dda_mul_add(self.delta, self.base), self.t_next);
        left
    }
}

/// Per-lane scalars gathered before loading them into lanes.
struct AxisInit {
    v: [[f32; MAX_LANES]; 7],
}

impl AxisInit {
    fn new() -> Self {
        let mut v = [[0.0; MAX_LANES]; 7];
        // Inactive lanes never step (t_next = +inf).
        v[6] = [f32::INFINITY; MAX_LANES];
        AxisInit { v }
    }
    fn set(&mut self, i: usize, a: &super::super::dda::Axis) {
        let v = &mut self.v;
        v[0][i] = a.cell as f32;
        v[1][i] = a.step as f32;
        v[2][i] = a.out as f32;
        v[3][i] = a.k;
        v[4][i] = a.base;
        v[5][i] = a.delta;
        v[6][i] = a.t_next;
    }
    fn load<K: Lanes>(&self) -> AxisLanes<K> {
        let l = |j: usize| K::load(&self.v[j]);
        AxisLanes {
            cell: l(0),
            step: l(1),
            out: l(2),
            k: l(3),
            base: l(4),
            delta: l(5),
            t_next: l(6),
        }
    }
}

impl<P: Primitive, I: PacketIntersector<P>, L: CellLayout> Grid<P, I, L> {
    /// Traces one register of rays (lane `i` is `rays[ids[i]]`) by the lane
    /// DDA, updating the candidates in place. `UNION`: each cell's
    /// primitives are tested against every active lane, not only the lanes
    /// in the cell (the ablation of the module docs).
    pub(super) fn lane_walk<K: GridLanes, const UNION: bool, C: GridPacketCount>(
        &self,
        st: &mut Candidates<K>,
        rays: &[Ray],
        ids: &[u32],
        counter: &mut C,
    ) {
        let Some(root) = self.grids.first() else {
            return;
        };
        let valid = st.chunk.valid.bits();
        let (mut ix, mut iy, mut iz) = (AxisInit::new(), AxisInit::new(), AxisInit::new());
        let mut entry = [0.0f32; MAX_LANES];
        let mut span_end = [f32::NEG_INFINITY; MAX_LANES];
        let mut active = 0u32;
        for (i, &r) in ids.iter().enumerate() {
            if valid >> i & 1 == 0 {
                continue;
            }
            let ray = &rays[r as usize];
            let Some((t0, t1)) = root_span(root, ray) else {
                continue;
            };
            let (x, y, z) = start_axes(root, ray, t0);
            ix.set(i, &x);
            iy.set(i, &y);
            iz.set(i, &z);
            entry[i] = t0;
            span_end[i] = t1;
            active |= 1 << i;
        }
        if active == 0 {
            return;
        }
        let (mut x, mut y, mut z) = (ix.load::<K>(), iy.load::<K>(), iz.load::<K>());
        let mut t_entry = K::load(&entry);
        let t1 = K::load(&span_end);
        let pre = I::prepare_lanes(&st.chunk.origin, &st.chunk.dir);
        let mut lane_pre: [Option<I::Prepared>; MAX_LANES] = [None; MAX_LANES];
        let base = root.offsets_base as usize;
        let max_cells = (root.res[0] + root.res[1] + root.res[2]) as usize;
        let mut act = K::mask_from_bits(active);
        let (mut cx, mut cy, mut cz) = ([0i32; MAX_LANES], [0; MAX_LANES], [0; MAX_LANES]);
        let mut slot = [0usize; MAX_LANES];
        let (mut tn_a, mut te_a, mut t1_a) =
            ([0.0f32; MAX_LANES], [0.0; MAX_LANES], [0.0; MAX_LANES]);
        t1.store(&mut t1_a);
        for _ in 0..max_cells {
            let bits = act.bits();
            if bits == 0 {
                return;
            }
            counter.step(bits.count_ones());
            // The scalar walk's choice of axis, lane by lane.
            let x_lt_y = x.t_next.lt(y.t_next);
            let pick_x = x_lt_y & x.t_next.lt(z.t_next);
            let pick_y = !x_lt_y & y.t_next.lt(z.t_next);
            let pick_z = !(pick_x | pick_y);
            let tn = K::select(pick_x, x.t_next, K::select(pick_y, y.t_next, z.t_next));

            // Storage slots of the lanes' cells; lanes in empty cells have
            // nothing to test.
            x.cell.store_int(&mut cx);
            y.cell.store_int(&mut cy);
            z.cell.store_int(&mut cz);
            let mut todo = bits;
            let mut full = 0u32;
            while todo != 0 {
                let i = todo.trailing_zeros() as usize;
                todo &= todo - 1;
                let s = base + L::index(&root.dims, cx[i] as u32, cy[i] as u32, cz[i] as u32);
                slot[i] = s;
                if self.offsets[s] != self.offsets[s + 1] {
                    full |= 1 << i;
                }
            }
            counter.cell_lanes(bits.count_ones());
            let mut have_lane_state = false;
            // Distinct non-empty cells, each with the mask of its lanes.
            let mut todo = full;
            while todo != 0 {
                let i = todo.trailing_zeros() as usize;
                let s = slot[i];
                let mut m = 0u32;
                let mut rest = todo;
                while rest != 0 {
                    let j = rest.trailing_zeros() as usize;
                    rest &= rest - 1;
                    if slot[j] == s {
                        m |= 1 << j;
                    }
                }
                todo &= !m;
                counter.cell();
                let (first, end) = (self.offsets[s] as usize, self.offsets[s + 1] as usize);
                let head = self.items[first];
                if head & CHILD != 0 {
                    // Refined cell: each of its lanes walks the child grid on
                    // the scalar path over its span in the cell, as the
                    // scalar walk does.
                    let child = (head & !CHILD) as usize;
                    if !have_lane_state {
                        tn.store(&mut tn_a);
                        t_entry.store(&mut te_a);
                        have_lane_state = true;
                    }
                    let mut lanes = m;
                    while lanes != 0 {
                        let j = lanes.trailing_zeros() as usize;
                        lanes &= lanes - 1;
                        counter.scalar_walk();
                        let ray = &rays[ids[j] as usize];
                        let pre_j = *lane_pre[j].get_or_insert_with(|| I::prepare(ray));
                        let best = st.best(j);
                        let mut s = State {
                            best,
                            tmax: st.chunk.tmax.lane(j),
                            mailbox: [u32::MAX; MAILBOX],
                        };
                        let t_exit = if tn_a[j] < t1_a[j] { tn_a[j] } else { t1_a[j] };
                        self.walk::<false, false, _>(
                            child,
                            ray,
                            &pre_j,
                            te_a[j],
                            t_exit,
                            &mut s,
                            counter.scalar(),
                        );
                        if let Some(h) = s.best.filter(|h| Some(*h) != best) {
                            st.set_scalar(j, h);
                        }
                    }
                } else {
                    let mask = if UNION { act } else { K::mask_from_bits(m) };
                    for &id in &self.items[first..end] {
                        counter.prim(mask.bits().count_ones());
                        st.test::<P, I>(&pre, &self.prims[id as usize], id, mask);
                    }
                }
            }
            // Go on where the next cell starts before the candidate and
            // within the span (NaN stops), then step along the chosen axis.
            let go = act & tn.lt(st.chunk.tmax) & tn.le(t1);
            let left = x.advance(go & pick_x) | y.advance(go & pick_y) | z.advance(go & pick_z);
            act = go & !left;
            t_entry = tn;
        }
    }
}
