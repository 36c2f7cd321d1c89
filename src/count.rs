//! Work counting, compiled in or out.
//!
//! Kernels take a counter as a type parameter and report what they do to
//! it; with [`NoCount`], every report is an empty inline function and the
//! counting compiles away. One-ray walks report through [`Count`]; packet
//! kernels through their own trait, which says what a lane set did
//! (`bvh::packet::TreePacketCount`, `grid::packet::GridPacketCount`).
//! [`NoCount`] implements all of them.

/// What a one-ray walk reports: nodes and box tests in a tree, grids and
/// cells in a grid, primitive tests in both.
pub(crate) trait Count {
    #[inline(always)]
    fn node(&mut self) {}
    #[inline(always)]
    fn boxes(&mut self, _n: u64) {}
    #[inline(always)]
    fn grid(&mut self) {}
    #[inline(always)]
    fn cell(&mut self) {}
    #[inline(always)]
    fn prims(&mut self, _n: u64) {}
}

/// Counting compiled out, for every kernel.
pub(crate) struct NoCount;
impl Count for NoCount {}

/// The share of `width`-wide register operations' lanes that did useful
/// work: `lanes` busy lanes over `tests` operations (0 when there were
/// none). The SIMD utilization of Benthin et al. 2012.
pub fn lane_share(lanes: u64, tests: u64, width: usize) -> f64 {
    lanes as f64 / (tests as f64 * width as f64).max(1.0)
}
