//! Grid traversal: the 3D-DDA of Amanatides and Woo 1987 ("A fast voxel
//! traversal algorithm for ray tracing", Eurographics '87), closest hit and
//! any hit, descending into nested grids, with optional mailboxing.
//!
//! Per grid the walk computes, once, before its loop: the start cell, and per
//! axis the step direction, the index at which the ray leaves the grid, the
//! distance `t₀` to the grid's first plane, the distance `Δt` between planes
//! and the distance to the next plane. The loop then only compares three
//! distances, steps one index and recomputes one plane distance.
//!
//! The plane distance is recomputed as `t₀ + k·Δt` (one fused
//! multiply-add where the target has FMA) from the plane's index `k`,
//! instead of being accumulated as `t += Δt` (the paper's form): the
//! accumulated sum drifts by up to `n·ε·t` after `n` steps, which the
//! insertion pad would have to cover for every resolution; the recomputed
//! one stays within a few ε of `|t₀| + |t|` (a few ε times the distance from
//! the origin plus the grid's extent).
//!
//! The three axes live in three named locals, not in an array indexed by
//! the stepping axis: with the array, every step went through stack memory
//! (store-to-load forwarding on the critical path) and the walk ran at
//! about half the speed (papers.md, "Grid choices, measured").
//!
//! The walk's rules (see the module docs of [`grid`](super) for the proofs):
//! - a ray that starts inside finds its first cell from its origin (at
//!   `tmin`) in constant time; one that starts outside is first clipped to
//!   the grid box by the slab test of Williams et al. 2005, its far end
//!   padded by `2γ(3)` as in [`Aabb::intersect`](crate::aabb::Aabb::intersect);
//!   the start cell index is clamped into the grid, which absorbs rounding;
//! - every hit found becomes the candidate and shrinks the ray's `tmax`; the
//!   walk stops when the next cell would start at or beyond the candidate;
//! - an axis with a `±0` direction component (or one cell) never steps;
//! - a refined cell descends into its child grid over the ray's span in the
//!   cell, `[entry, exit]`; the child's start index is clamped into its
//!   range, and it walks until it leaves its box or passes `exit`.
//!
//! Mailboxing (Arnaldi, Priol and Bouatouch 1987; Amanatides and Woo 1987)
//! remembers which objects a ray has already tested, so an object spanning
//! several cells is tested once. The classic form writes a ray id into every
//! object, a shared write that parallel tracing cannot afford (the notes:
//! "we haven't spent any time considering optimizations that only work on a
//! single processor (e.g. mailboxing)"); here it is a small per-ray
//! direct-mapped table of the last [`MAILBOX`] ids by `id mod 16`, on the
//! stack. Skipping a re-test is exact: an object tested once with bound
//! `tmax` reported its hit, or has none in `(tmin, tmax]`, and `tmax` only
//! shrinks. The table lookup costs about what the skipped tests would
//! (papers.md, "Grid choices, measured").

use super::layout::CellLayout;
use super::{CHILD, Grid, GridHeader};
use crate::count::{Count, NoCount};
use crate::geometry::{Intersector, Primitive};
use crate::ray::{Hit, Ray};

/// Entries of the per-ray mailbox.
pub const MAILBOX: usize = 16;

/// Counters one traversal can fill (for the ablation; off in the fast path).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GridCounters {
    /// Grids entered (1 per ray that hits the root box, plus nested ones).
    pub grids: u64,
    /// Cells visited.
    pub cells: u64,
    /// Primitive tests.
    pub prims: u64,
}

impl Count for GridCounters {
    #[inline(always)]
    fn grid(&mut self) {
        self.grids += 1;
    }
    #[inline(always)]
    fn cell(&mut self) {
        self.cells += 1;
    }
    #[inline(always)]
    fn prims(&mut self, n: u64) {
        self.prims += n;
    }
}

/// The state of one ray's query, shared by the walks of all grids it enters.
pub(super) struct State {
    pub(super) best: Option<Hit>,
    /// The ray's `tmax`, shrunk to the candidate's `t`.
    pub(super) tmax: f32,
    pub(super) mailbox: [u32; MAILBOX],
}

/// `a·b + c`, fused where the target has FMA (one rounding), else two.
#[inline(always)]
pub(super) fn mul_add(a: f32, b: f32, c: f32) -> f32 {
    if cfg!(target_feature = "fma") {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// One axis of a walk: the per-ray constants and the DDA state.
#[derive(Clone, Copy)]
pub(super) struct Axis {
    /// Current cell index.
    pub(super) cell: i32,
    /// +1 or −1 (0: never steps).
    pub(super) step: i32,
    /// The index that means "left the grid": `n` or −1.
    pub(super) out: i32,
    /// Index of the next cell plane, as a float (exact: at most 1024).
    pub(super) k: f32,
    /// `(min − o) / d`: the distance to plane 0.
    pub(super) base: f32,
    /// `size / d`: the distance between planes (negative for `d < 0`).
    pub(super) delta: f32,
    /// Distance to the next plane, `base + k·delta`; `+∞` if never stepping.
    pub(super) t_next: f32,
}

impl Axis {
    /// The start cell from the start point `p` (clamped into the grid: `as`
    /// saturates and maps NaN to 0, the clamp absorbs rounding) and the
    /// per-ray constants. An axis steps only if it has more than one cell
    /// and a direction component that is neither ±0 nor denormal (whose
    /// reciprocal is ±∞).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) fn new(
        n: u32,
        p: f32,
        min: f32,
        inv_size: f32,
        size: f32,
        o: f32,
        d: f32,
        inv_d: f32,
    ) -> Self {
        let n = n as i32;
        let cell = (((p - min) * inv_size).floor() as i32).clamp(0, n - 1);
        if n > 1 && d != 0.0 && inv_d.is_finite() {
            let (step, out, k) = if d > 0.0 {
                (1, n, (cell + 1) as f32)
            } else {
                (-1, -1, cell as f32)
            };
            let base = (min - o) * inv_d;
            let delta = size * inv_d;
            Axis {
                cell,
                step,
                out,
                k,
                base,
                delta,
                t_next: mul_add(k, delta, base),
            }
        } else {
            Axis {
                cell,
                step: 0,
                out: -1,
                k: 0.0,
                base: 0.0,
                delta: 0.0,
                t_next: f32::INFINITY,
            }
        }
    }

    /// Steps one cell; `false` if that leaves the grid.
    #[inline(always)]
    fn advance(&mut self) -> bool {
        self.cell += self.step;
        if self.cell == self.out {
            return false;
        }
        self.k += self.step as f32;
        self.t_next = mul_add(self.k, self.delta, self.base);
        true
    }
}

/// The ray's span in the root grid `[t0, t1]`, or `None` if it misses it
/// ([`Aabb::span`](crate::aabb::Aabb::span) of the grid box).
#[inline(always)]
pub(super) fn root_span(root: &GridHeader, ray: &Ray) -> Option<(f32, f32)> {
    root.bounds.span(ray)
}

/// The three axes of a walk of grid `h` starting at distance `t0`. The start
/// point is the origin itself for a ray starting inside with tmin = 0
/// (o + 0·d = o exactly). An infinite `t0` (tmin = −∞ and no moving axis)
/// means the ray does not move in f32: the origin is used.
#[inline(always)]
pub(super) fn start_axes(h: &GridHeader, ray: &Ray, t0: f32) -> (Axis, Axis, Axis) {
    let p = if t0.is_finite() {
        ray.at(t0)
    } else {
        ray.origin
    };
    let b = &h.bounds;
    let (o, d, inv) = (ray.origin, ray.dir, ray.inv_dir);
    let (ci, cs) = (h.inv_cell_size, h.cell_size);
    (
        Axis::new(h.res[0], p.x, b.min.x, ci.x, cs.x, o.x, d.x, inv.x),
        Axis::new(h.res[1], p.y, b.min.y, ci.y, cs.y, o.y, d.y, inv.y),
        Axis::new(h.res[2], p.z, b.min.z, ci.z, cs.z, o.z, d.z, inv.z),
    )
}

impl<P: Primitive, I: Intersector<P>, L: CellLayout> Grid<P, I, L> {
    /// The query kernel. `ANY_HIT` returns at the first hit found, `MAILBOX`
    /// turns the mailbox on.
    #[inline(always)]
    pub(crate) fn query<const ANY_HIT: bool, const MBOX: bool, C: Count>(
        &self,
        ray: &Ray,
        counter: &mut C,
    ) -> Option<Hit> {
        let root = self.grids.first()?;
        // Invalid rays (NaN or infinite origin or direction, zero direction,
        // empty or NaN interval) get the defined result "no hit".
        if ray.validate().is_err() {
            return None;
        }
        // Clip the ray to the grid box.
        let (t0, t1) = root_span(root, ray)?;
        let pre = I::prepare(ray);
        let mut st = State {
            best: None,
            tmax: ray.tmax,
            mailbox: [u32::MAX; MAILBOX],
        };
        self.walk::<ANY_HIT, MBOX, C>(0, ray, &pre, t0, t1, &mut st, counter);
        st.best
    }

    /// Walks grid `g` over `[t0, t1]`. Returns `true` when the query is
    /// finished (an any-hit query found a hit).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn walk<const ANY_HIT: bool, const MBOX: bool, C: Count>(
        &self,
        g: usize,
        ray: &Ray,
        pre: &I::Prepared,
        t0: f32,
        t1: f32,
        st: &mut State,
        counter: &mut C,
    ) -> bool {
        counter.grid();
        let h = &self.grids[g];
        let base = h.offsets_base as usize;
        // Per-ray constants of this grid, one axis each; three named locals
        // (not an array indexed by the stepping axis) so they stay in
        // registers through the loop.
        let (mut x, mut y, mut z) = start_axes(h, ray, t0);

        // At most one cell per step plus the first: a hard bound on the loop.
        let max_cells = (h.res[0] + h.res[1] + h.res[2]) as usize;
        let mut t_entry = t0;
        for _ in 0..max_cells {
            // The axis whose next plane comes first; its distance is where
            // the ray leaves this cell. (No t_next is NaN, so plain
            // comparisons suffice.)
            let (axis, tn) = if x.t_next < y.t_next {
                if x.t_next < z.t_next {
                    (0, x.t_next)
                } else {
                    (2, z.t_next)
                }
            } else if y.t_next < z.t_next {
                (1, y.t_next)
            } else {
                (2, z.t_next)
            };
            counter.cell();
            let s = base + L::index(&h.dims, x.cell as u32, y.cell as u32, z.cell as u32);
            let (first, end) = (self.offsets[s] as usize, self.offsets[s + 1] as usize);
            if first != end {
                let head = self.items[first];
                if head & CHILD != 0 {
                    // A refined cell: walk its grid over this cell's span.
                    let child = (head & !CHILD) as usize;
                    let t_exit = if tn < t1 { tn } else { t1 };
                    if self.walk::<ANY_HIT, MBOX, C>(child, ray, pre, t_entry, t_exit, st, counter)
                    {
                        return true;
                    }
                } else {
                    for &id in &self.items[first..end] {
                        if MBOX {
                            let slot = id as usize % MAILBOX;
                            if st.mailbox[slot] == id {
                                continue;
                            }
                            st.mailbox[slot] = id;
                        }
                        counter.prims(1);
                        if let Some(ph) = I::intersect(pre, &self.prims[id as usize], ray, st.tmax)
                        {
                            let hit = ph.of(id);
                            if ANY_HIT {
                                st.best = Some(hit);
                                return true;
                            }
                            if st.best.is_none_or(|b| hit.closer_than(&b)) {
                                st.best = Some(hit);
                                st.tmax = hit.t;
                            }
                        }
                    }
                }
            }
            // Done when the next cell starts at or beyond the candidate
            // (every object with a hit before it lies in a visited cell), or
            // beyond the span. Written so that NaN stops.
            if !(tn < st.tmax && tn <= t1) {
                return false;
            }
            // Step to the next cell along that axis; done if it leaves the grid.
            let inside = match axis {
                0 => x.advance(),
                1 => y.advance(),
                _ => z.advance(),
            };
            if !inside {
                return false;
            }
            t_entry = tn;
        }
        false
    }

    /// The closest hit along `ray` in `(tmin, tmax]`.
    #[inline]
    pub fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        self.query::<false, false, NoCount>(ray, &mut NoCount)
    }

    /// [`Grid::closest_hit`] with the per-ray mailbox.
    #[inline]
    pub fn closest_hit_mailboxed(&self, ray: &Ray) -> Option<Hit> {
        self.query::<false, true, NoCount>(ray, &mut NoCount)
    }

    /// Whether anything is hit in `(tmin, tmax]` (occlusion / shadow rays).
    #[inline]
    pub fn any_hit(&self, ray: &Ray) -> bool {
        self.query::<true, false, NoCount>(ray, &mut NoCount)
            .is_some()
    }

    /// [`Grid::any_hit`] with the per-ray mailbox.
    #[inline]
    pub fn any_hit_mailboxed(&self, ray: &Ray) -> bool {
        self.query::<true, true, NoCount>(ray, &mut NoCount)
            .is_some()
    }

    /// [`Grid::closest_hit`] (mailboxed or not), also counting the work done.
    pub fn closest_hit_counted(
        &self,
        ray: &Ray,
        mailbox: bool,
        counters: &mut GridCounters,
    ) -> Option<Hit> {
        if mailbox {
            self.query::<false, true, GridCounters>(ray, counters)
        } else {
            self.query::<false, false, GridCounters>(ray, counters)
        }
    }
}

/// A grid (or grid hierarchy) as an object of a two-level scene, walked
/// without the mailbox.
impl<P: Primitive, I: Intersector<P>, L: CellLayout> crate::bvh::instance::Object
    for Grid<P, I, L>
{
    fn bounds(&self) -> crate::aabb::Aabb {
        Grid::bounds(self)
    }

    #[inline(always)]
    fn trace<const ANY: bool>(&self, ray: &Ray) -> Option<Hit> {
        self.query::<ANY, false, NoCount>(ray, &mut NoCount)
    }
}
