//! Grid construction for one grid of the hierarchy: the resolution, the cell
//! boxes, and the two ways of filling cells.
//!
//! - [`fill_two_pass`] is the notes' construction: a first pass counts the
//!   objects of each cell, one prefix sum turns the counts into offsets, one
//!   allocation holds every reference, and a second pass fills it. Nothing is
//!   allocated per cell or per object (Lagae and Dutré 2008, "Compact, fast
//!   and robust grids for ray tracing", build the same "compact grid").
//! - [`fill_two_pass_recompute`] is the same with pass 2 recomputing the
//!   overlaps, as the notes literally describe it; for the ablation only.
//! - [`fill_naive`] is the "3D array of lists" the notes start from, one
//!   `Vec` per cell, pushed to as objects arrive, then copied into the same
//!   flat arrays. It exists **only for the build-time ablation** (and the test
//!   that both fills give identical cells); nothing else should use it.

use super::layout::CellLayout;
use super::overlap::{CellOverlap, boxes_overlap};
use super::{GridHeader, GridParams, Insertion, MAX_RESOLUTION};
use crate::aabb::Aabb;
use glam::Vec3;

/// The insertion pad as a share of the cell size (see the module docs of
/// [`grid`](super)).
pub const PAD_CELL: f32 = 1.0 / 1024.0;
/// The insertion pad as a share of the coordinates' magnitude: `16 ε`.
pub const PAD_MAGNITUDE: f32 = 1.0 / 1048576.0;

/// The resolution of a grid over `n` objects in a box of the given extent:
/// cubic cells (as near as whole numbers allow) such that the grid has about
/// `λ·n` cells, each axis in `1..=max_res`. This is the standard heuristic
/// of the grid literature, `n_a = e_a · ∛(λ n / V)` (as in Wald et al. 2006,
/// "Ray tracing animated scenes using coherent grid traversal", and Ize et
/// al. 2007), generalized to flat boxes: an axis thinner than one cell (or
/// of zero extent) gets one cell and the others share the `λ·n` cells, so a
/// plane of triangles gets a 2D grid of `λ·n` cells rather than a degenerate
/// volume formula.
pub fn resolution(extent: Vec3, n: usize, lambda: f32, max_res: u32) -> [u32; 3] {
    let max_res = max_res.clamp(1, MAX_RESOLUTION);
    let e = extent.as_dvec3();
    let emax = e.max_element();
    if n == 0 || !(emax > 0.0) || !emax.is_finite() {
        return [1; 3];
    }
    let target = (lambda.max(0.0) as f64 * n as f64).max(1.0);
    // Axes thinner than a millionth of the largest are flat.
    let mut active = [0, 1, 2].map(|a| e[a] > emax * 1e-6);
    let side = loop {
        let k = active.iter().filter(|&&x| x).count() as f64;
        let volume: f64 = (0..3).filter(|&a| active[a]).map(|a| e[a]).product();
        let side = (volume / target).powf(1.0 / k);
        let mut changed = false;
        for a in 0..3 {
            // The largest axis always keeps e/side >= 1, so one stays active.
            if active[a] && e[a] < side {
                active[a] = false;
                changed = true;
            }
        }
        if !changed {
            break side;
        }
    };
    [0, 1, 2].map(|a| {
        if active[a] {
            ((e[a] / side).round() as u32).clamp(1, max_res)
        } else {
            1
        }
    })
}

/// Axes of the scene box thinner than this count as flat and are padded:
/// cells of a thinner axis divided by the resolution (and again in nested
/// grids) would have zero or subnormal size and an infinite inverse (found
/// by fuzzing: a scene 1e-45 wide got cells of size 0).
pub const MIN_EXTENT: f32 = 1e-20;

/// The root grid's box: the scene box, with every axis thinner than
/// [`MIN_EXTENT`] (zero-extent ones included) padded by `2^-10` of the
/// largest extent (or `16 ε` of the coordinate, or [`MIN_EXTENT`] if the
/// whole scene is that small) on both sides, so cells have positive, normal
/// size.
pub fn root_bounds(scene: &Aabb) -> Aabb {
    let e = scene.max - scene.min;
    let emax = e.max_element();
    let mut b = *scene;
    for a in 0..3 {
        if !(e[a] >= MIN_EXTENT) {
            let mag = scene.min[a].abs().max(scene.max[a].abs());
            let p = (emax * PAD_CELL).max(mag * PAD_MAGNITUDE).max(MIN_EXTENT);
            b.min[a] -= p;
            b.max[a] += p;
        }
    }
    b
}

/// The insertion pad of a grid with this box and cell size, per axis.
pub fn pad_for(bounds: &Aabb, cell_size: Vec3) -> Vec3 {
    let mag = bounds.min.abs().max(bounds.max.abs());
    cell_size * PAD_CELL + mag * PAD_MAGNITUDE
}

/// The header of a grid over `n` objects in `bounds` (not yet placed in the
/// flat arrays: `offsets_base` and `parent` are set when flattening).
pub fn header<L: CellLayout>(
    bounds: Aabb,
    n: usize,
    params: &GridParams,
    depth: u32,
    parent_cell: [u32; 3],
) -> GridHeader {
    let extent = bounds.max - bounds.min;
    let res = resolution(extent, n, params.lambda_at(depth), params.max_resolution);
    let cell_size = extent / Vec3::from(res.map(|r| r as f32));
    GridHeader {
        bounds,
        cell_size,
        inv_cell_size: cell_size.recip(),
        pad: pad_for(&bounds, cell_size),
        res,
        dims: L::dims(res),
        offsets_base: 0,
        storage: L::storage(res) as u32,
        depth,
        parent: u32::MAX,
        parent_cell,
    }
}

/// The box of cell `(x, y, z)`: `min + i·size` to `min + (i + 1)·size`, the
/// last cell ending exactly on the grid's `max`. The traversal computes its
/// plane distances from the same `i·size` products.
#[inline]
pub fn cell_box(h: &GridHeader, cell: [u32; 3]) -> Aabb {
    let mut b = Aabb::EMPTY;
    for (a, &i) in cell.iter().enumerate() {
        b.min[a] = h.bounds.min[a] + i as f32 * h.cell_size[a];
        b.max[a] = if i + 1 >= h.res[a] {
            h.bounds.max[a]
        } else {
            h.bounds.min[a] + (i + 1) as f32 * h.cell_size[a]
        };
    }
    b
}

/// A cell box grown by the grid's insertion pad.
#[inline]
pub fn padded(h: &GridHeader, b: Aabb) -> Aabb {
    Aabb::new(b.min - h.pad, b.max + h.pad)
}

/// The cells whose padded boxes the box `b` may overlap, as inclusive index
/// ranges, or `None` if it lies outside the grid. Computed with twice the
/// pad, so the range is a superset despite rounding (the second pad covers
/// the rounding of the index arithmetic against that of [`cell_box`]);
/// [`accepts`] then decides each cell exactly.
pub fn cell_range(h: &GridHeader, b: &Aabb) -> Option<([u32; 3], [u32; 3])> {
    let mut lo = [0u32; 3];
    let mut hi = [0u32; 3];
    for a in 0..3 {
        let n = h.res[a] as i64;
        let p2 = 2.0 * h.pad[a];
        let l = ((b.min[a] - p2 - h.bounds.min[a]) * h.inv_cell_size[a]).floor();
        let u = ((b.max[a] + p2 - h.bounds.min[a]) * h.inv_cell_size[a]).floor();
        // Written so that NaN rejects.
        if !(u >= 0.0 && l < n as f32) {
            return None;
        }
        lo[a] = (l as i64).clamp(0, n - 1) as u32;
        hi[a] = (u as i64).clamp(0, n - 1) as u32;
    }
    Some((lo, hi))
}

/// Whether an object goes into the cell whose padded box is `cell`: its
/// bounding box must overlap the cell's, and with [`Insertion::Exact`] the
/// object itself too (a bounding box inside the cell box settles that
/// without the full test).
#[inline]
pub fn accepts<P: CellOverlap>(prim: &P, prim_box: &Aabb, cell: &Aabb, ins: Insertion) -> bool {
    if !boxes_overlap(prim_box, cell) {
        return false;
    }
    match ins {
        Insertion::BoundingBox => true,
        Insertion::Exact => cell.contains_box(prim_box) || prim.overlaps_box(cell),
    }
}

/// Calls `f` with the storage index of every cell of `h` the object goes into.
#[inline]
fn visit_cells<P: CellOverlap, L: CellLayout>(
    h: &GridHeader,
    prim: &P,
    prim_box: &Aabb,
    ins: Insertion,
    mut f: impl FnMut(usize),
) {
    let Some((lo, hi)) = cell_range(h, prim_box) else {
        return;
    };
    for z in lo[2]..=hi[2] {
        for y in lo[1]..=hi[1] {
            for x in lo[0]..=hi[0] {
                let cell = padded(h, cell_box(h, [x, y, z]));
                if accepts(prim, prim_box, &cell, ins) {
                    f(L::index(&h.dims, x, y, z));
                }
            }
        }
    }
}

/// The filled cells of one grid: `offsets` (`storage + 1` entries, from 0)
/// into `items`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LevelCells {
    pub offsets: Vec<u32>,
    pub items: Vec<u32>,
}

impl LevelCells {
    /// The objects of the cell at storage index `s`.
    pub fn cell(&self, s: usize) -> &[u32] {
        &self.items[self.offsets[s] as usize..self.offsets[s + 1] as usize]
    }

    /// The largest cell.
    pub fn max_cell(&self) -> usize {
        self.offsets
            .windows(2)
            .map(|w| (w[1] - w[0]) as usize)
            .max()
            .unwrap_or(0)
    }
}

/// A cell filler: objects `ids` (ascending) of `prims` into the cells of `h`.
pub type Fill<P> = fn(&[P], &[Aabb], &[u32], &GridHeader, Insertion) -> LevelCells;

/// The notes' two-pass fill, with pass 1's decisions remembered. Pass 1
/// decides every (object, cell) pair once, counts it into `offsets[s]` and
/// appends the cell's storage index to a flat list (object by object); an
/// inclusive prefix sum makes `offsets[s]` the end of cell `s`; pass 2 replays
/// the list backwards, decrementing `offsets[s]` before writing, which
/// leaves each cell's objects ascending and `offsets[s]` at the cell's start
/// (a counting sort). Allocations: `offsets`, `items`, and the one flat list
/// (no per-cell or per-object allocation). Replaying the list instead of
/// re-testing is what makes two passes cheaper than one pass into per-cell
/// `Vec`s with exact insertion, whose overlap test dominates the build (see
/// [`fill_two_pass_recompute`] and the ablation).
pub fn fill_two_pass<P: CellOverlap, L: CellLayout>(
    prims: &[P],
    boxes: &[Aabb],
    ids: &[u32],
    h: &GridHeader,
    ins: Insertion,
) -> LevelCells {
    let storage = h.storage as usize;
    let mut offsets = vec![0u32; storage + 1];
    // Pass 1: decide, count, remember. `ends[k]`: end of object k's cells.
    let mut cells = Vec::with_capacity(ids.len() * 4);
    let mut ends = Vec::with_capacity(ids.len());
    for &id in ids {
        let i = id as usize;
        visit_cells::<P, L>(h, &prims[i], &boxes[i], ins, |s| {
            offsets[s] += 1;
            cells.push(s as u32);
        });
        ends.push(cells.len() as u32);
    }
    // One prefix sum (inclusive), one allocation.
    let total = inclusive_prefix_sum(&mut offsets);
    let mut items = vec![0u32; total as usize];
    // Pass 2: fill, back to front.
    for (k, &id) in ids.iter().enumerate().rev() {
        let start = if k == 0 { 0 } else { ends[k - 1] as usize };
        for &s in &cells[start..ends[k] as usize] {
            let s = s as usize;
            offsets[s] -= 1;
            items[offsets[s] as usize] = id;
        }
    }
    LevelCells { offsets, items }
}

/// The two-pass fill exactly as the notes describe it: pass 2 loops over the
/// objects again and recomputes which cells each goes into. Identical cells
/// to [`fill_two_pass`]; **for the build-time ablation only** (with exact
/// insertion it runs the overlap test twice).
pub fn fill_two_pass_recompute<P: CellOverlap, L: CellLayout>(
    prims: &[P],
    boxes: &[Aabb],
    ids: &[u32],
    h: &GridHeader,
    ins: Insertion,
) -> LevelCells {
    let storage = h.storage as usize;
    let mut offsets = vec![0u32; storage + 1];
    // Pass 1: count the objects of each cell.
    for &id in ids {
        let i = id as usize;
        visit_cells::<P, L>(h, &prims[i], &boxes[i], ins, |s| offsets[s] += 1);
    }
    let total = inclusive_prefix_sum(&mut offsets);
    let mut items = vec![0u32; total as usize];
    // Pass 2: decide again and fill, back to front.
    for &id in ids.iter().rev() {
        let i = id as usize;
        visit_cells::<P, L>(h, &prims[i], &boxes[i], ins, |s| {
            offsets[s] -= 1;
            items[offsets[s] as usize] = id;
        });
    }
    LevelCells { offsets, items }
}

/// Turns counts in `offsets[..storage]` into inclusive prefix sums and sets
/// `offsets[storage]` to the total, which it returns.
fn inclusive_prefix_sum(offsets: &mut [u32]) -> u32 {
    let storage = offsets.len() - 1;
    let mut total = 0u32;
    for o in offsets[..storage].iter_mut() {
        total += *o;
        *o = total;
    }
    offsets[storage] = total;
    total
}

/// The naive fill: one `Vec` per cell, then copied into flat arrays. For
/// the build-time ablation only (see the module docs).
pub fn fill_naive<P: CellOverlap, L: CellLayout>(
    prims: &[P],
    boxes: &[Aabb],
    ids: &[u32],
    h: &GridHeader,
    ins: Insertion,
) -> LevelCells {
    let lists = naive_lists::<P, L>(prims, boxes, ids, h, ins);
    let total: usize = lists.iter().map(Vec::len).sum();
    let mut offsets = Vec::with_capacity(lists.len() + 1);
    let mut items = Vec::with_capacity(total);
    for l in &lists {
        offsets.push(items.len() as u32);
        items.extend_from_slice(l);
    }
    offsets.push(items.len() as u32);
    LevelCells { offsets, items }
}

/// The naive per-cell lists themselves (the "3D array of lists of object
/// pointers" of the notes, indexed by storage index). For the ablation.
pub fn naive_lists<P: CellOverlap, L: CellLayout>(
    prims: &[P],
    boxes: &[Aabb],
    ids: &[u32],
    h: &GridHeader,
    ins: Insertion,
) -> Vec<Vec<u32>> {
    let mut lists: Vec<Vec<u32>> = vec![Vec::new(); h.storage as usize];
    for &id in ids {
        let i = id as usize;
        visit_cells::<P, L>(h, &prims[i], &boxes[i], ins, |s| lists[s].push(id));
    }
    lists
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolution_is_about_lambda_n_and_cubic() {
        let r = resolution(Vec3::ONE, 1000, 4.0, 1024);
        assert_eq!(r, [16, 16, 16]); // ∛4000 = 15.9
        let r = resolution(Vec3::new(4.0, 1.0, 1.0), 1000, 4.0, 1024);
        let cells: u32 = r.iter().product();
        assert!((2000..8000).contains(&cells), "{r:?}");
        assert!(r[0] > 3 * r[1], "{r:?}");
        // Flat: a 2D grid of about λ·n cells.
        let r = resolution(Vec3::new(1.0, 0.0, 1.0), 1000, 4.0, 1024);
        assert_eq!(r, [63, 1, 63]);
        // Thinner than one cell: one cell on that axis.
        let r = resolution(Vec3::new(1.0, 0.001, 1.0), 1000, 4.0, 1024);
        assert_eq!(r[1], 1);
        // Clamped.
        let r = resolution(Vec3::new(1.0e6, 1.0, 1.0), 100_000, 4.0, 1024);
        assert_eq!(r[0], 1024);
        assert_eq!(resolution(Vec3::ONE, 0, 4.0, 1024), [1, 1, 1]);
        assert_eq!(resolution(Vec3::ZERO, 10, 4.0, 1024), [1, 1, 1]);
    }

    #[test]
    fn root_bounds_pads_flat_axes_only() {
        let b = Aabb::new(Vec3::new(0.0, 2.0, 0.0), Vec3::new(1.0, 2.0, 1.0));
        let r = root_bounds(&b);
        assert_eq!((r.min.x, r.max.x, r.min.z, r.max.z), (0.0, 1.0, 0.0, 1.0));
        assert!(r.min.y < 2.0 && r.max.y > 2.0);
        let p = root_bounds(&Aabb::from_point(Vec3::ZERO));
        assert!(p.min.cmplt(p.max).all());
    }
}
