//! Where a cell lives in memory: a compile-time policy of the grid.
//!
//! The notes' point: with a plain 3D array, stepping along the fastest axis
//! touches neighbouring memory, stepping along the slowest jumps a whole
//! slice, and rays go every way. [`Linear`] is that array (x fastest);
//! [`Bricked`] stores 4 × 4 × 4 bricks of cells contiguously (64 cells, one
//! `u32` offset each: four cache lines), bricks in linear order, so a step
//! along any axis stays inside the brick three times out of four. The
//! offsets *and* the object lists follow the storage order (the prefix sum
//! runs over it), so both benefit.
//!
//! An axis with fewer than 4 cells gets a brick of 2 or 1 cell on that axis,
//! so a flat grid (one cell thick) does not waste 3/4 of its storage.
//!
//! What bricks cost and gain, by grid size and direction: papers.md, "Grid
//! choices, measured".

use crate::accel::spec::Layout;

/// Per-grid constants of a layout, computed once at build time from the
/// resolution.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LayoutDims {
    /// Linear: `[1, nx, nx·ny]`. Bricked: the same for the brick grid.
    pub strides: [u32; 3],
    /// Bricked: log2 of the brick size per axis (0, 1 or 2). Linear: 0.
    pub bits: [u32; 3],
}

/// A mapping from cell `(x, y, z)` to a storage index.
pub trait CellLayout: Copy + Send + Sync + Default + 'static {
    /// The layout's keyword in accelerator names.
    const LAYOUT: Layout;
    /// Its name (`linear`, `brick`).
    const NAME: &'static str = Self::LAYOUT.name();
    fn dims(res: [u32; 3]) -> LayoutDims;
    /// Storage cells for a resolution (at least the real cells).
    fn storage(res: [u32; 3]) -> usize;
    /// Storage index of a cell; a bijection from real cells into `0..storage`.
    fn index(d: &LayoutDims, x: u32, y: u32, z: u32) -> usize;
}

/// Row-major, x fastest: `x + nx·(y + ny·z)`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Linear;

impl CellLayout for Linear {
    const LAYOUT: Layout = Layout::Linear;

    fn dims(res: [u32; 3]) -> LayoutDims {
        LayoutDims {
            strides: [1, res[0], res[0] * res[1]],
            bits: [0; 3],
        }
    }

    fn storage(res: [u32; 3]) -> usize {
        res.iter().map(|&n| n as usize).product()
    }

    #[inline(always)]
    fn index(d: &LayoutDims, x: u32, y: u32, z: u32) -> usize {
        (x + y * d.strides[1] + z * d.strides[2]) as usize
    }
}

/// Bricks of up to 4 × 4 × 4 cells, cells inside a brick x fastest, bricks
/// in row-major order.
#[derive(Clone, Copy, Debug, Default)]
pub struct Bricked;

impl Bricked {
    /// log2 of the brick size on an axis of `n` cells.
    fn axis_bits(n: u32) -> u32 {
        match n {
            0 | 1 => 0,
            2 | 3 => 1,
            _ => 2,
        }
    }

    fn bricks(res: [u32; 3]) -> [u32; 3] {
        let mut b = [0; 3];
        for a in 0..3 {
            let size = 1 << Self::axis_bits(res[a]);
            b[a] = res[a].div_ceil(size);
        }
        b
    }
}

impl CellLayout for Bricked {
    const LAYOUT: Layout = Layout::Brick;

    fn dims(res: [u32; 3]) -> LayoutDims {
        let b = Self::bricks(res);
        LayoutDims {
            strides: [1, b[0], b[0] * b[1]],
            bits: res.map(Self::axis_bits),
        }
    }

    fn storage(res: [u32; 3]) -> usize {
        let b = Self::bricks(res);
        let per_brick: u32 = res.map(Self::axis_bits).iter().sum();
        b.iter().map(|&n| n as usize).product::<usize>() << per_brick
    }

    #[inline(always)]
    fn index(d: &LayoutDims, x: u32, y: u32, z: u32) -> usize {
        let [bx, by, bz] = d.bits;
        let brick = (x >> bx) + (y >> by) * d.strides[1] + (z >> bz) * d.strides[2];
        let inner = (x & ((1 << bx) - 1))
            | ((y & ((1 << by) - 1)) << bx)
            | ((z & ((1 << bz) - 1)) << (bx + by));
        ((brick << (bx + by + bz)) | inner) as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_bijection<L: CellLayout>(res: [u32; 3]) {
        let d = L::dims(res);
        let n = L::storage(res);
        let mut seen = vec![false; n];
        for z in 0..res[2] {
            for y in 0..res[1] {
                for x in 0..res[0] {
                    let i = L::index(&d, x, y, z);
                    assert!(i < n, "{} {res:?}: ({x},{y},{z}) -> {i} >= {n}", L::NAME);
                    assert!(!seen[i], "{} {res:?}: index {i} twice", L::NAME);
                    seen[i] = true;
                }
            }
        }
    }

    #[test]
    fn layouts_are_bijections() {
        for res in [
            [1, 1, 1],
            [4, 4, 4],
            [5, 3, 2],
            [1, 17, 9],
            [8, 1, 1],
            [13, 7, 22],
        ] {
            check_bijection::<Linear>(res);
            check_bijection::<Bricked>(res);
        }
    }

    #[test]
    fn bricks_keep_neighbours_close_and_flat_grids_small() {
        let d = Bricked::dims([16, 16, 16]);
        assert_eq!(Bricked::index(&d, 0, 0, 0), 0);
        assert_eq!(Bricked::index(&d, 1, 0, 0), 1);
        assert_eq!(Bricked::index(&d, 0, 1, 0), 4);
        assert_eq!(Bricked::index(&d, 0, 0, 1), 16);
        assert_eq!(Bricked::index(&d, 4, 0, 0), 64);
        // A flat grid: bricks 1 cell thick, no padding.
        assert_eq!(Bricked::storage([1, 16, 16]), 256);
    }
}
