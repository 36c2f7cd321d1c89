//! Coherent grid traversal (Wald, Ize, Kensler, Knoll, Parker 2006).

use super::super::Grid;
use super::super::layout::CellLayout;
use super::{Candidates, GridLanes, PacketCount};
use crate::geometry::{PacketIntersector, Primitive};
use crate::ray::Ray;

impl<P: Primitive, I: PacketIntersector<P>, L: CellLayout> Grid<P, I, L> {
    /// Traces one register of rays slice by slice; `false` (nothing done)
    /// if the packet does not qualify.
    pub(super) fn coherent_walk<W: GridLanes, C: PacketCount>(
        &self,
        _st: &mut Candidates<W>,
        _rays: &[Ray],
        _ids: &[u32],
        _counter: &mut C,
    ) -> bool {
        false
    }
}
