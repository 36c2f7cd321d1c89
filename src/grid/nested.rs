//! Nested grids and the flat storage of a grid hierarchy.
//!
//! The notes' recipe: build the grid, then "do a pass over the grid after
//! you've built it and check for lists that are say longer than 16
//! elements. In any such cell, you could take that list of objects and turn
//! it into a new grid." That is the hierarchical grid of Jevans and Wyvill
//! 1989 ("Adaptive voxel subdivision for ray tracing", Graphics Interface)
//! in its simplest form, over the uniform grid whose cost Cleary and Wyvill
//! 1988 analyse ("Analysis of an algorithm for fast ray tracing using
//! uniform space subdivision"); Devillers 1989 ("The macro-regions", EG) is
//! another adaptive refinement of it. Ize, Shirley and Parker 2007 show a
//! nested grid wants a coarser top level than a flat one; the notes' recipe,
//! kept here, does not change the top level. Here:
//!
//! - a cell with more than `K` = [`GridParams::max_cell_objects`] objects
//!   gets a child grid over those objects, whose box is exactly the cell's
//!   box (objects are clipped to it: only the child cells an object
//!   overlaps receive it), with `λ·n` cells for its `n` objects;
//! - recursively, down to [`GridParams::max_nested_depth`] levels below the
//!   root;
//! - a child whose largest cell still holds all `n` objects separated
//!   nothing (`n` copies of one triangle, say) and is dropped, so the
//!   recursion cannot build useless grids down to the depth limit;
//! - a scene without a dense cell builds no nested grid at all.
//!
//! What nesting gains, by density and scene: papers.md, "Grid choices,
//! measured".
//!
//! The hierarchy is built as a tree of per-grid cell arrays, then flattened
//! breadth-first into the three flat arrays of [`Grid`]: child grids get
//! consecutive indices after their parents, and a refined cell's single item
//! is [`CHILD`]` | child`.

use super::build::{self, Fill, LevelCells};
use super::layout::CellLayout;
use super::overlap::CellOverlap;
use super::{CHILD, Grid, GridHeader, GridParams, for_each_cell};
use crate::aabb::Aabb;
use crate::geometry::{GeometryError, Intersector, validate_all};
use std::collections::VecDeque;
use std::marker::PhantomData;
use std::time::Instant;

/// One grid of the hierarchy under construction.
struct Level {
    header: GridHeader,
    cells: LevelCells,
    /// Refined cells: storage index and child, ascending by storage index.
    children: Vec<(usize, Level)>,
}

/// Fills one grid over objects `ids` (no refinement yet).
#[allow(clippy::too_many_arguments)]
fn fill_level<P: CellOverlap, L: CellLayout>(
    prims: &[P],
    boxes: &[Aabb],
    ids: &[u32],
    bounds: Aabb,
    depth: u32,
    parent_cell: [u32; 3],
    params: &GridParams,
    fill: Fill<P>,
) -> Level {
    let header = build::header::<L>(bounds, ids.len(), params, depth, parent_cell);
    let cells = fill(prims, boxes, ids, &header, params.insertion);
    Level {
        header,
        cells,
        children: Vec::new(),
    }
}

/// Gives every dense cell of `level` a child grid, recursively. A child is
/// kept (and refined further) only if it separates its objects, which is
/// decided before recursing into it, so inseparable objects cost one child
/// fill per dense cell, not one per level.
fn refine<P: CellOverlap, L: CellLayout>(
    level: &mut Level,
    prims: &[P],
    boxes: &[Aabb],
    params: &GridParams,
    fill: Fill<P>,
) {
    let header = level.header;
    if !params.nested || header.depth >= params.max_nested_depth {
        return;
    }
    let mut dense = Vec::new();
    for_each_cell(header.res, |c| {
        let s = L::index(&header.dims, c[0], c[1], c[2]);
        if level.cells.cell(s).len() > params.max_cell_objects {
            dense.push((s, c));
        }
    });
    for (s, c) in dense {
        let objects = level.cells.cell(s);
        let mut child = fill_level::<P, L>(
            prims,
            boxes,
            objects,
            build::cell_box(&header, c),
            header.depth + 1,
            c,
            params,
            fill,
        );
        if child.cells.max_cell() < objects.len() {
            refine::<P, L>(&mut child, prims, boxes, params, fill);
            level.children.push((s, child));
        }
    }
    level.children.sort_by_key(|(s, _)| *s);
}

/// The flat arrays of a hierarchy.
struct Flat {
    grids: Vec<GridHeader>,
    offsets: Vec<u32>,
    items: Vec<u32>,
}

fn flatten(root: Level, total_prims: usize) -> Result<Flat, GeometryError> {
    let mut flat = Flat {
        grids: Vec::new(),
        offsets: Vec::new(),
        items: Vec::new(),
    };
    let mut queue = VecDeque::from([(root, u32::MAX)]);
    let mut next = 1usize;
    while let Some((level, parent)) = queue.pop_front() {
        let g = flat.grids.len();
        let mut header = level.header;
        header.parent = parent;
        header.offsets_base = offset(flat.offsets.len(), total_prims)?;
        let storage = header.storage as usize;
        // Children are numbered in the order they are queued, which is the
        // order they are popped and pushed to `grids`.
        let mut refined = Vec::with_capacity(level.children.len());
        for (s, child) in level.children {
            if next >= CHILD as usize {
                return Err(GeometryError::TooMany { count: next });
            }
            refined.push((s, next as u32));
            next += 1;
            queue.push_back((child, g as u32));
        }
        let mut r = refined.iter().peekable();
        for s in 0..storage {
            flat.offsets.push(offset(flat.items.len(), total_prims)?);
            match r.peek() {
                Some(&&(rs, child)) if rs == s => {
                    flat.items.push(CHILD | child);
                    r.next();
                }
                _ => flat.items.extend_from_slice(level.cells.cell(s)),
            }
        }
        flat.offsets.push(offset(flat.items.len(), total_prims)?);
        flat.grids.push(header);
    }
    Ok(flat)
}

/// Offsets are 32-bit: more references than that is an error.
fn offset(n: usize, prims: usize) -> Result<u32, GeometryError> {
    u32::try_from(n).map_err(|_| GeometryError::TooMany {
        count: n.max(prims),
    })
}

/// How cells are filled (see [`super::build`]); every strategy makes
/// the same grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FillStrategy {
    /// Count, one prefix sum, one allocation, fill from the remembered
    /// decisions of the count pass. What [`Grid::build`] uses.
    TwoPass,
    /// The notes' literal two passes: the fill pass tests overlaps again.
    TwoPassRecompute,
    /// One `Vec` per cell, then flattened: the naive baseline.
    NaivePerCellVec,
}

impl FillStrategy {
    pub const ALL: [FillStrategy; 3] = [
        FillStrategy::TwoPass,
        FillStrategy::TwoPassRecompute,
        FillStrategy::NaivePerCellVec,
    ];
}

impl<P: CellOverlap, I: Intersector<P>, L: CellLayout> Grid<P, I, L> {
    /// Builds a grid (nested if `params.nested`) with the notes' two-pass
    /// fill. Fails on NaN or infinite coordinates (naming the primitive) and
    /// on more primitives or references than 31-bit indices address. An
    /// empty input gives an empty grid that every ray misses.
    pub fn build(prims: &[P], params: GridParams) -> Result<Self, GeometryError> {
        Self::build_with(prims, params, build::fill_two_pass::<P, L>)
    }

    /// The same grid built with the naive per-cell-`Vec` fill. **For the
    /// build-time ablation only**: the result is identical to
    /// [`Grid::build`]'s (tested), only slower to make.
    pub fn build_naive_for_ablation(
        prims: &[P],
        params: GridParams,
    ) -> Result<Self, GeometryError> {
        Self::build_with_fill(prims, params, FillStrategy::NaivePerCellVec)
    }

    /// The same grid built with the given cell fill (all give identical
    /// grids, tested; only build time differs). For the ablation.
    pub fn build_with_fill(
        prims: &[P],
        params: GridParams,
        strategy: FillStrategy,
    ) -> Result<Self, GeometryError> {
        let fill: Fill<P> = match strategy {
            FillStrategy::TwoPass => build::fill_two_pass::<P, L>,
            FillStrategy::TwoPassRecompute => build::fill_two_pass_recompute::<P, L>,
            FillStrategy::NaivePerCellVec => build::fill_naive::<P, L>,
        };
        Self::build_with(prims, params, fill)
    }

    fn build_with(prims: &[P], params: GridParams, fill: Fill<P>) -> Result<Self, GeometryError> {
        validate_all(prims)?;
        if prims.len() >= CHILD as usize {
            return Err(GeometryError::TooMany { count: prims.len() });
        }
        let start = Instant::now();
        let mut grid = Grid {
            grids: Vec::new(),
            offsets: Vec::new(),
            items: Vec::new(),
            prims: prims.to_vec(),
            params,
            build_ms: 0.0,
            _types: PhantomData,
        };
        if !prims.is_empty() {
            let boxes: Vec<Aabb> = prims.iter().map(|p| p.bounds()).collect();
            let scene = boxes.iter().fold(Aabb::EMPTY, |a, b| a.union(b));
            let ids: Vec<u32> = (0..prims.len() as u32).collect();
            let mut root = fill_level::<P, L>(
                prims,
                &boxes,
                &ids,
                build::root_bounds(&scene),
                0,
                [0; 3],
                &params,
                fill,
            );
            refine::<P, L>(&mut root, prims, &boxes, &params, fill);
            let flat = flatten(root, prims.len())?;
            grid.grids = flat.grids;
            grid.offsets = flat.offsets;
            grid.items = flat.items;
        }
        grid.build_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(grid)
    }
}
