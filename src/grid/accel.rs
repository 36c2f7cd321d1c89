//! Grids behind the [`Accelerator`] interface: one ray at a time
//! ([`GridAccelerator`]) and in packets ([`GridPacketAccelerator`]). Their
//! names are [`GridSpec`]s ([`crate::accel::spec`]); other build parameters
//! are the [`GridParams`] defaults (λ = [`DEFAULT_LAMBDA`](super::DEFAULT_LAMBDA),
//! nesting cells of more than 16 objects, two nested levels).

use super::layout::CellLayout;
use super::overlap::CellOverlap;
use super::packet::{GridLanes, GridPacketCounters, PacketWalk};
use super::{Grid, GridCounters, GridParams};
use crate::accel::Accelerator;
use crate::accel::spec::{AccelSpec, GridSpec, GridTraversal};
use crate::geometry::{GeometryError, Intersector, PacketIntersector, Primitive};
use crate::hits::HitColumns;
use crate::packet::RayStream;
use crate::ray::{Hit, Ray};
use crate::work::{Figure, WorkSummary};
use std::marker::PhantomData;

/// A grid (or grid hierarchy) as an accelerator.
pub struct GridAccelerator<P: Primitive, I: Intersector<P>, L: CellLayout> {
    pub grid: Grid<P, I, L>,
    pub mailbox: bool,
    name: String,
}

impl<P: CellOverlap, I: Intersector<P>, L: CellLayout> GridAccelerator<P, I, L> {
    pub fn build(prims: &[P], params: GridParams, mailbox: bool) -> Result<Self, GeometryError> {
        let grid = Grid::build(prims, params)?;
        let name = AccelSpec::Grid(GridSpec {
            insertion: params.insertion,
            layout: L::LAYOUT,
            nested: params.nested,
            traversal: GridTraversal::Scalar,
            test: I::TEST,
            mailbox,
        })
        .to_string();
        Ok(GridAccelerator {
            grid,
            mailbox,
            name,
        })
    }
}

impl<P: Primitive, I: Intersector<P>, L: CellLayout> Accelerator for GridAccelerator<P, I, L> {
    fn name(&self) -> &str {
        &self.name
    }

    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        if self.mailbox {
            self.grid.closest_hit_mailboxed(ray)
        } else {
            self.grid.closest_hit(ray)
        }
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        if self.mailbox {
            self.grid.any_hit_mailboxed(ray)
        } else {
            self.grid.any_hit(ray)
        }
    }

    fn trace(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        let pairs = rays.iter().zip(hits.iter_mut());
        if self.mailbox {
            pairs.for_each(|(r, h)| *h = self.grid.closest_hit_mailboxed(r));
        } else {
            pairs.for_each(|(r, h)| *h = self.grid.closest_hit(r));
        }
    }

    fn build_ms(&self) -> f64 {
        self.grid.build_ms
    }

    fn bytes(&self) -> usize {
        self.grid.bytes()
    }

    fn work_per_ray(&self, stream: &RayStream, _: Option<usize>) -> Option<crate::work::RayWork> {
        use crate::work::{RayWork, WorkBasis};
        let mut work = RayWork::zeros(stream.len(), "cells", WorkBasis::Ray, false);
        for (k, r) in stream.rays.iter().enumerate() {
            let mut c = GridCounters::default();
            self.grid.closest_hit_counted(r, self.mailbox, &mut c);
            work.steps[k] = c.cells as f32;
            work.prims[k] = c.prims as f32;
        }
        Some(work)
    }

    fn work(&self, stream: &RayStream, _: Option<usize>) -> WorkSummary {
        let mut c = GridCounters::default();
        for r in stream.rays {
            self.grid.closest_hit_counted(r, self.mailbox, &mut c);
        }
        let n = stream.len().max(1) as f64;
        let per_ray = |v: u64| Figure::PerRay(v as f64 / n);
        WorkSummary {
            figures: vec![
                ("grids per ray", per_ray(c.grids)),
                ("cells per ray", per_ray(c.cells)),
                ("prim tests per ray", per_ray(c.prims)),
            ],
        }
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        grid_stat_rows(&self.grid, self.mailbox)
    }
}

fn grid_stat_rows<P: Primitive, I: Intersector<P>, L: CellLayout>(
    grid: &Grid<P, I, L>,
    mailbox: bool,
) -> Vec<(&'static str, String)> {
    let s = grid.stats();
    let p = &grid.params;
    let [x, y, z] = s.resolution;
    vec![
        ("insertion", s.insertion.to_string()),
        ("layout", s.layout.to_string()),
        (
            "nesting",
            if p.nested {
                format!(
                    "cells over {} objects, depth <= {}",
                    p.max_cell_objects, p.max_nested_depth
                )
            } else {
                "flat".to_string()
            },
        ),
        ("mailbox", mailbox.to_string()),
        ("lambda", format!("{}", p.lambda)),
        (
            "leaf lambda",
            p.leaf_lambda
                .map_or("as the root's".into(), |l| l.to_string()),
        ),
        ("primitives", s.primitives.to_string()),
        ("resolution", format!("{x}x{y}x{z}")),
        ("cells", s.cells.to_string()),
        ("cells, all grids", s.cells_all.to_string()),
        ("empty cells", format!("{:.1}%", 100.0 * s.empty_share)),
        ("mean cell", format!("{:.2}", s.mean_cell)),
        ("largest cell", s.max_cell.to_string()),
        ("references", s.references.to_string()),
        ("nested grids", s.nested_grids.to_string()),
        ("nested depth", s.nested_depth.to_string()),
        ("bytes", s.bytes.to_string()),
        ("build ms", format!("{:.1}", s.build_ms)),
    ]
}

/// A grid traced with packets of `R` registers of `K::LANES` rays by the
/// lane-parallel DDA or by coherent grid traversal ([`PacketWalk`]).
pub struct GridPacketAccelerator<
    P: Primitive,
    I: PacketIntersector<P>,
    L: CellLayout,
    K: GridLanes,
    const R: usize,
> {
    pub grid: Grid<P, I, L>,
    pub walk: PacketWalk,
    name: String,
    _lanes: PhantomData<K>,
}

impl<P: CellOverlap, I: PacketIntersector<P>, L: CellLayout, K: GridLanes, const R: usize>
    GridPacketAccelerator<P, I, L, K, R>
{
    pub fn build(prims: &[P], params: GridParams, walk: PacketWalk) -> Result<Self, GeometryError> {
        let grid = Grid::build(prims, params)?;
        let lanes = K::LANES;
        let traversal = match walk {
            PacketWalk::Lanes => GridTraversal::Packet { lanes },
            PacketWalk::LanesUnion => GridTraversal::PacketUnion { lanes },
            PacketWalk::Coherent => GridTraversal::Coherent {
                rays: R * lanes,
                lanes,
            },
        };
        let name = AccelSpec::Grid(GridSpec {
            insertion: params.insertion,
            layout: L::LAYOUT,
            nested: params.nested,
            traversal,
            test: I::TEST,
            mailbox: false,
        })
        .to_string();
        Ok(GridPacketAccelerator {
            grid,
            walk,
            name,
            _lanes: PhantomData,
        })
    }
}

impl<P: Primitive, I: PacketIntersector<P>, L: CellLayout, K: GridLanes, const R: usize> Accelerator
    for GridPacketAccelerator<P, I, L, K, R>
{
    fn name(&self) -> &str {
        &self.name
    }

    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        self.grid.closest_hit(ray)
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        self.grid.any_hit(ray)
    }

    /// Traces packets straight from the caller's rays: each chunk gathers
    /// its lanes from them and scatters its hits back ([`RayStream::of_rays`]).
    fn trace(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        self.trace_stream(&RayStream::of_rays(rays), None, hits);
    }

    fn trace_image(&self, rays: &[Ray], width: usize, hits: &mut [Option<Hit>]) {
        self.trace_stream(&RayStream::of_rays(rays), Some(width), hits);
    }

    fn trace_stream(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut [Option<Hit>],
    ) {
        self.grid
            .trace_packets::<K, R>(stream, hits, image_width, self.walk);
    }

    /// The grid packet kernels give hits by ray; they are stored at their
    /// SoA positions afterwards (timed, unlike the BVH packets' vector stores).
    fn trace_stream_soa(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut HitColumns<'_>,
    ) {
        crate::hits::trace_via_aos(stream, hits, |out| {
            self.trace_stream(stream, image_width, out)
        });
    }

    fn has_soa_kernel(&self) -> bool {
        true
    }

    fn build_ms(&self) -> f64 {
        self.grid.build_ms
    }

    fn bytes(&self) -> usize {
        self.grid.bytes()
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        let mut rows = grid_stat_rows(&self.grid, false);
        rows.push(("packet rays", (R * K::LANES).to_string()));
        rows.push(("lanes", K::LANES.to_string()));
        rows.push((
            "walk",
            match self.walk {
                PacketWalk::Lanes => "lane-parallel DDA",
                PacketWalk::LanesUnion => "lane-parallel DDA, cells against all active lanes",
                PacketWalk::Coherent => "coherent grid traversal",
            }
            .to_string(),
        ));
        rows
    }

    fn work_per_ray(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
    ) -> Option<crate::work::RayWork> {
        let mut hits = vec![None; stream.len()];
        Some(
            self.grid
                .trace_packets_work::<K, R>(stream, &mut hits, image_width, self.walk),
        )
    }

    fn work(&self, stream: &RayStream, image_width: Option<usize>) -> WorkSummary {
        let mut c = GridPacketCounters::default();
        let mut hits = vec![None; stream.len()];
        self.grid
            .trace_packets_counted::<K, R>(stream, &mut hits, image_width, self.walk, &mut c);
        let n = stream.len().max(1) as f64;
        let per_ray = |v: u64| Figure::PerRay(v as f64 / n);
        let lanes = K::LANES;
        let fallback = c.fallback_packets as f64 / (c.packets as f64).max(1.0);
        WorkSummary {
            figures: vec![
                ("lane cells per ray", per_ray(c.lane_cells + c.scalar.cells)),
                ("packet cells per ray", per_ray(c.cells)),
                ("prim tests per ray", per_ray(c.prim_lanes + c.scalar.prims)),
                (
                    "register prim tests per ray",
                    per_ray(c.prim_tests * lanes as u64),
                ),
                (
                    "step SIMD utilization",
                    Figure::Share(c.step_utilization(lanes)),
                ),
                (
                    "prim SIMD utilization",
                    Figure::Share(c.prim_utilization(lanes)),
                ),
                ("packets to lane DDA", Figure::Share(fallback)),
                ("nested walks per ray (scalar)", per_ray(c.scalar_walks)),
            ],
        }
    }
}
