//! Uniform grids and nested (hierarchical) grids, traversed by the 3D-DDA of
//! Amanatides and Woo 1987, after the grid section of the Utah notes.
//!
//! One idea per file:
//! - [`overlap`]: which cells an object goes into: the exact triangle–box
//!   test of Akenine-Möller 2001 and the sphere–box test of Arvo 1990
//!   ([`CellOverlap`]), or plain bounding-box overlap ([`Insertion`]).
//! - [`layout`]: where a cell lives in memory: [`Linear`] (x fastest) or
//!   [`Bricked`] (4 × 4 × 4 bricks), a compile-time [`CellLayout`].
//! - [`build`]: the resolution (`cells ≈ λ·N`) and the notes' two-pass fill
//!   (count, one prefix sum, one allocation, fill), beside the notes'
//!   literal two passes (re-testing overlaps) and the naive per-cell-`Vec`
//!   fill, both kept only for the build-time ablation ([`FillStrategy`]).
//! - [`nested`]: the notes' nested grids (a grid per cell with more than K
//!   objects, recursively, depth-limited) and the flat storage of all grids.
//! - [`dda`]: traversal, closest hit and any hit, optional mailboxing.
//! - [`packet`]: SIMD packets of rays: the lane-parallel DDA and the
//!   coherent grid traversal of Wald, Ize, Kensler, Knoll and Parker 2006,
//!   both with the scalar walk's hits, bit for bit.
//! - [`check`]: structural invariants and the brute-force cell contents the
//!   tests compare against.
//! - [`accel`]: the [`Accelerator`](crate::accel::Accelerator) wrappers,
//!   named by [`GridSpec`](crate::accel::GridSpec)s (the grammar is in
//!   [`crate::accel::spec`], the names a build has in
//!   [`crate::accel::registry`](mod@crate::accel::registry)).
//!
//! The storage, and the robustness rules with the argument for each, are in
//! `storage_and_robustness.md` beside this file (included below).
#![doc = include_str!("storage_and_robustness.md")]

pub mod accel;
pub mod build;
pub mod check;
pub mod dda;
pub mod layout;
pub mod nested;
pub mod overlap;
pub mod packet;

pub use accel::{GridAccelerator, GridPacketAccelerator};
pub use dda::GridCounters;
pub use layout::{Bricked, CellLayout, LayoutDims, Linear};
pub use nested::FillStrategy;
pub use overlap::CellOverlap;
pub use packet::{GridLanes, GridPacketCounters, PacketWalk};

use crate::aabb::Aabb;
use crate::geometry::{Intersector, Primitive};
use glam::Vec3;
use std::marker::PhantomData;

/// The largest resolution on one axis. The insertion pad (`2^-10` of a
/// cell) is chosen to cover the index rounding of grids up to this size.
pub const MAX_RESOLUTION: u32 = 1024;

/// The bit that marks an item as a child grid index instead of a primitive.
/// Builds reject more than `CHILD - 1` primitives.
pub const CHILD: u32 = 1 << 31;

/// The default grid density λ (cells per object). Ize, Shirley and Parker
/// 2007 ("Grid creation strategies for efficient ray tracing", IEEE RT'07)
/// show that for well-behaved meshes of N compact triangles the lowest trace
/// time comes from `Θ(N)` cells; pbrt's grid (Pharr and Humphreys 2004) uses
/// `3·∛N` cells along the longest axis, 27 N cells for a cube; the densities
/// in common use lie between about 1 and 8. The constant is the best of the
/// ablation's sweep over λ ∈ {1, 2, 4, 8} (papers.md, "Grid choices,
/// measured").
pub const DEFAULT_LAMBDA: f32 = 4.0;

/// How objects are assigned to cells at build time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Insertion {
    /// Into a cell only when the object itself overlaps the (padded) cell
    /// box: [`CellOverlap::overlaps_box`]. The notes' recommendation; it
    /// costs about twice the build time of `BoundingBox` (its gain: papers.md,
    /// "Grid choices, measured").
    Exact,
    /// Into every cell its bounding box overlaps.
    BoundingBox,
}

impl Insertion {
    pub const ALL: [Insertion; 2] = [Insertion::Exact, Insertion::BoundingBox];

    /// Stable short name in accelerator names (`exact`, `bbox`).
    pub fn name(self) -> &'static str {
        match self {
            Insertion::Exact => "exact",
            Insertion::BoundingBox => "bbox",
        }
    }

    pub fn from_name(s: &str) -> Option<Insertion> {
        Self::ALL.into_iter().find(|i| i.name() == s)
    }
}

/// Build parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridParams {
    pub insertion: Insertion,
    /// Cells per object, λ: a grid over `N` objects gets about `λ·N` cells.
    pub lambda: f32,
    /// Largest resolution per axis (at most [`MAX_RESOLUTION`]).
    pub max_resolution: u32,
    /// Build nested grids for dense cells (the notes' hierarchy).
    pub nested: bool,
    /// K: a cell with more than this many objects gets its own grid (the
    /// notes' "longer than 16 elements").
    pub max_cell_objects: usize,
    /// How many levels of grids may lie below the root (root = depth 0).
    pub max_nested_depth: u32,
    /// λ of the grids below the root, where it differs from the root's:
    /// the two-level grid's leaf density ([`GridParams::two_level`]).
    pub leaf_lambda: Option<f32>,
}

impl Default for GridParams {
    fn default() -> Self {
        GridParams {
            insertion: Insertion::Exact,
            lambda: DEFAULT_LAMBDA,
            max_resolution: MAX_RESOLUTION,
            nested: false,
            max_cell_objects: 16,
            max_nested_depth: 2,
            leaf_lambda: None,
        }
    }
}

/// The two-level grid's top density: a top cell per 16 objects.
pub const TWO_LEVEL_TOP_LAMBDA: f32 = 1.0 / 16.0;
/// Its leaf density, per object of a top cell.
pub const TWO_LEVEL_LEAF_LAMBDA: f32 = 2.0;

impl GridParams {
    /// The two-level grid of Kalojanov, Billeter and Slusallek 2011
    /// ("Two-level grids for ray tracing on GPUs", EG): a coarse top grid
    /// ([`TWO_LEVEL_TOP_LAMBDA`] cells per object), and in every top cell
    /// with more than one object a leaf grid of its own resolution from
    /// that cell's object count ([`TWO_LEVEL_LEAF_LAMBDA`] cells per
    /// object), one level deep. Empty regions cost one empty top cell, and
    /// dense ones get fine cells, without the notes' threshold of 16.
    pub fn two_level() -> Self {
        GridParams {
            insertion: Insertion::Exact,
            lambda: TWO_LEVEL_TOP_LAMBDA,
            nested: true,
            max_cell_objects: 1,
            max_nested_depth: 1,
            leaf_lambda: Some(TWO_LEVEL_LEAF_LAMBDA),
            ..Self::default()
        }
    }

    /// Whether these are [`GridParams::two_level`]'s kind: leaf grids of
    /// their own density.
    pub fn is_two_level(&self) -> bool {
        self.nested && self.leaf_lambda.is_some()
    }

    /// λ of a grid at `depth` (the root at 0).
    pub fn lambda_at(&self, depth: u32) -> f32 {
        match self.leaf_lambda {
            Some(l) if depth > 0 => l,
            _ => self.lambda,
        }
    }

    /// Defaults with the given insertion and nesting.
    pub fn new(insertion: Insertion, nested: bool) -> Self {
        GridParams {
            insertion,
            nested,
            ..Self::default()
        }
    }
}

/// One grid of the hierarchy: its box, resolution and where its cells are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridHeader {
    /// The grid's box. For a child grid, exactly its parent cell's box.
    pub bounds: Aabb,
    /// `extent / res` per axis.
    pub cell_size: Vec3,
    /// `1 / cell_size` per axis.
    pub inv_cell_size: Vec3,
    /// Insertion pad per axis (see the module docs), in world units.
    pub pad: Vec3,
    /// Cells per axis, each in `1..=MAX_RESOLUTION`.
    pub res: [u32; 3],
    /// The layout's precomputed strides and brick shape for `res`.
    pub dims: LayoutDims,
    /// Index of this grid's first entry in [`Grid::offsets`]; the grid owns
    /// `storage + 1` entries from there.
    pub offsets_base: u32,
    /// Cells in storage (at least `res[0]·res[1]·res[2]`; bricks pad).
    pub storage: u32,
    /// 0 for the root.
    pub depth: u32,
    /// The parent grid (`u32::MAX` for the root) and the parent's cell.
    pub parent: u32,
    pub parent_cell: [u32; 3],
}

impl GridHeader {
    /// Number of real cells, `res[0]·res[1]·res[2]`.
    pub fn cells(&self) -> usize {
        self.res.iter().map(|&n| n as usize).product()
    }
}

/// A uniform grid, or a hierarchy of them, over primitives `P`, tested with
/// intersector `I`, cells stored in layout `L`.
#[derive(Clone, Debug)]
pub struct Grid<P: Primitive, I: Intersector<P>, L: CellLayout> {
    /// All grids; grid 0 is the root. Empty for an empty scene.
    pub grids: Vec<GridHeader>,
    /// Per-cell start offsets into `items`, `storage + 1` per grid.
    pub offsets: Vec<u32>,
    /// Primitive ids (indices into `prims`), or [`CHILD`]`|grid` for a
    /// refined cell. Within a cell, ids are strictly increasing.
    pub items: Vec<u32>,
    /// The primitives in input order (ids are input indices).
    pub prims: Vec<P>,
    pub params: GridParams,
    pub build_ms: f64,
    pub(crate) _types: PhantomData<(I, L)>,
}

/// Shape and cost of a built grid hierarchy.
#[derive(Clone, Debug, PartialEq)]
pub struct GridStats {
    pub insertion: &'static str,
    pub layout: &'static str,
    pub primitives: usize,
    /// The root's resolution.
    pub resolution: [u32; 3],
    /// The root's cells.
    pub cells: usize,
    /// Cells of every grid, root and nested.
    pub cells_all: usize,
    /// Share of empty cells among the leaf cells (cells of every grid that
    /// are not refined).
    pub empty_share: f64,
    /// Mean number of objects of a non-empty leaf cell.
    pub mean_cell: f64,
    /// Largest number of objects in one leaf cell.
    pub max_cell: usize,
    /// Object references in leaf cells (an object counts once per cell).
    pub references: usize,
    /// Grids below the root.
    pub nested_grids: usize,
    /// Deepest grid (0: no nesting).
    pub nested_depth: u32,
    pub bytes: usize,
    pub build_ms: f64,
}

impl<P: Primitive, I: Intersector<P>, L: CellLayout> Grid<P, I, L> {
    /// The scene box (the root's box), empty for an empty grid.
    pub fn bounds(&self) -> Aabb {
        self.grids.first().map_or(Aabb::EMPTY, |g| g.bounds)
    }

    /// Bytes of the headers, offsets, items and the primitives.
    pub fn bytes(&self) -> usize {
        self.grids.len() * size_of::<GridHeader>()
            + self.offsets.len() * size_of::<u32>()
            + self.items.len() * size_of::<u32>()
            + self.prims.len() * size_of::<P>()
    }

    /// The storage index of cell `(x, y, z)` of grid `g` in [`Grid::offsets`].
    #[inline(always)]
    pub fn cell_slot(&self, g: usize, cell: [u32; 3]) -> usize {
        let h = &self.grids[g];
        h.offsets_base as usize + L::index(&h.dims, cell[0], cell[1], cell[2])
    }

    /// The items of cell `(x, y, z)` of grid `g`.
    pub fn cell_items(&self, g: usize, cell: [u32; 3]) -> &[u32] {
        let s = self.cell_slot(g, cell);
        &self.items[self.offsets[s] as usize..self.offsets[s + 1] as usize]
    }

    /// The child grid of a refined cell, if it is one.
    pub fn cell_child(&self, g: usize, cell: [u32; 3]) -> Option<usize> {
        match self.cell_items(g, cell) {
            [first] if first & CHILD != 0 => Some((first & !CHILD) as usize),
            _ => None,
        }
    }

    /// The exact box of cell `(x, y, z)` of grid `g` (see [`build::cell_box`]).
    pub fn cell_box(&self, g: usize, cell: [u32; 3]) -> Aabb {
        build::cell_box(&self.grids[g], cell)
    }

    /// The padded box an object must overlap to be inserted into the cell.
    pub fn insertion_box(&self, g: usize, cell: [u32; 3]) -> Aabb {
        build::padded(&self.grids[g], build::cell_box(&self.grids[g], cell))
    }

    /// The insertion pad of grid `g`, per axis.
    pub fn pad(&self, g: usize) -> Vec3 {
        self.grids[g].pad
    }

    pub fn stats(&self) -> GridStats {
        let mut cells_all = 0;
        let mut leaf_cells = 0usize;
        let mut empty = 0usize;
        let mut refs = 0usize;
        let mut max_cell = 0usize;
        let mut depth = 0;
        for (g, h) in self.grids.iter().enumerate() {
            cells_all += h.cells();
            depth = depth.max(h.depth);
            for_each_cell(h.res, |c| {
                if self.cell_child(g, c).is_some() {
                    return;
                }
                let n = self.cell_items(g, c).len();
                leaf_cells += 1;
                empty += (n == 0) as usize;
                refs += n;
                max_cell = max_cell.max(n);
            });
        }
        let non_empty = leaf_cells - empty;
        GridStats {
            insertion: self.params.insertion.name(),
            layout: L::NAME,
            primitives: self.prims.len(),
            resolution: self.grids.first().map_or([0; 3], |h| h.res),
            cells: self.grids.first().map_or(0, |h| h.cells()),
            cells_all,
            empty_share: if leaf_cells > 0 {
                empty as f64 / leaf_cells as f64
            } else {
                0.0
            },
            mean_cell: if non_empty > 0 {
                refs as f64 / non_empty as f64
            } else {
                0.0
            },
            max_cell,
            references: refs,
            nested_grids: self.grids.len().saturating_sub(1),
            nested_depth: depth,
            bytes: self.bytes(),
            build_ms: self.build_ms,
        }
    }
}

/// Calls `f` for every cell `(x, y, z)` of a resolution, x fastest.
pub fn for_each_cell(res: [u32; 3], mut f: impl FnMut([u32; 3])) {
    for z in 0..res[2] {
        for y in 0..res[1] {
            for x in 0..res[0] {
                f([x, y, z]);
            }
        }
    }
}
