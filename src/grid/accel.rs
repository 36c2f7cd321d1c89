//! Grids behind the [`Accelerator`] interface, and their stable names.
//!
//! Names: `grid-{insertion}-{layout}-{nesting}-{traversal}-{test}[-mbox]`,
//! for example `grid-exact-brick-nested-scalar-wt`, with insertion `exact` |
//! `bbox`, layout `linear` | `brick`, nesting `flat` | `nested`, traversal
//! `scalar` | `packet{4,8,16}` (the lane-parallel DDA, one SIMD register of
//! that many rays) | `packet{4,8,16}u` (the same, each cell tested against
//! every active lane) | `cgt{4,8,16}` (coherent grid traversal of such
//! packets) | `cgt64x16`, `cgt256x16` (of 8 × 8 and 16 × 16 tiles in
//! 16-lane registers; see [`super::packet`]), test `wt` | `mt` for triangles or
//! `sphere` for spheres, and, for `scalar` only, the optional suffix `-mbox`
//! for the per-ray mailbox (coherent grid traversal always mailboxes, per
//! packet). Other build parameters are the
//! [`GridParams`] defaults (λ = [`DEFAULT_LAMBDA`](super::DEFAULT_LAMBDA),
//! K = 16, two nested levels).

use super::layout::{Bricked, CellLayout, Linear};
use super::overlap::CellOverlap;
use super::packet::{GridLanes, GridPacketCounters, PacketWalk};
use super::{Grid, GridCounters, GridParams, Insertion};
use crate::accel::Accelerator;
use crate::geometry::{
    GeometryError, Intersector, MollerTrumbore, PacketIntersector, Primitive, Sphere,
    SphereIntersector, Triangle, Watertight,
};
use crate::hits::HitColumns;
use crate::packet::RayStream;
use crate::ray::{Hit, Ray};
use crate::scene::{Geometry, Scene};
use std::marker::PhantomData;
use wide::{f32x4, f32x8, f32x16};

/// A grid (or grid hierarchy) as an accelerator.
pub struct GridAccelerator<P: Primitive, I: Intersector<P>, L: CellLayout> {
    pub grid: Grid<P, I, L>,
    pub mailbox: bool,
    name: String,
}

impl<P: CellOverlap, I: Intersector<P>, L: CellLayout> GridAccelerator<P, I, L> {
    pub fn build(prims: &[P], params: GridParams, mailbox: bool) -> Result<Self, GeometryError> {
        let grid = Grid::build(prims, params)?;
        let name = GridSpec {
            insertion: params.insertion,
            layout: L::NAME,
            nested: params.nested,
            traversal: GridTraversal::Scalar,
            test: I::NAME,
            mailbox,
        }
        .name();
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

    fn work(&self, stream: &RayStream, _: Option<usize>) -> Vec<(&'static str, String)> {
        let mut c = GridCounters::default();
        for r in stream.rays {
            self.grid.closest_hit_counted(r, self.mailbox, &mut c);
        }
        let n = stream.len().max(1) as f64;
        vec![
            ("grids per ray", format!("{:.2}", c.grids as f64 / n)),
            ("cells per ray", format!("{:.2}", c.cells as f64 / n)),
            ("prim tests per ray", format!("{:.2}", c.prims as f64 / n)),
        ]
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
                    "cells over K={} objects, depth <= {}",
                    p.max_cell_objects, p.max_nested_depth
                )
            } else {
                "flat".to_string()
            },
        ),
        ("mailbox", mailbox.to_string()),
        ("lambda", format!("{}", p.lambda)),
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

/// A parsed grid accelerator name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridSpec {
    pub insertion: Insertion,
    /// `"linear"` or `"brick"`.
    pub layout: &'static str,
    pub nested: bool,
    pub traversal: GridTraversal,
    /// `"wt"`, `"mt"` or `"sphere"`.
    pub test: &'static str,
    /// The per-ray mailbox (scalar traversal only).
    pub mailbox: bool,
}

/// How a grid accelerator traverses: one ray at a time, or packets of
/// `lanes` rays by the lane-parallel DDA or by coherent grid traversal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GridTraversal {
    Scalar,
    Packet {
        lanes: usize,
    },
    /// The lane DDA testing each cell against every active lane.
    PacketUnion {
        lanes: usize,
    },
    /// Packets of `rays` rays in registers of `lanes`.
    Coherent {
        rays: usize,
        lanes: usize,
    },
}

impl GridTraversal {
    /// Every traversal, in name order.
    pub const ALL: [GridTraversal; 12] = [
        GridTraversal::Scalar,
        GridTraversal::Packet { lanes: 4 },
        GridTraversal::Packet { lanes: 8 },
        GridTraversal::Packet { lanes: 16 },
        GridTraversal::PacketUnion { lanes: 4 },
        GridTraversal::PacketUnion { lanes: 8 },
        GridTraversal::PacketUnion { lanes: 16 },
        GridTraversal::Coherent { rays: 4, lanes: 4 },
        GridTraversal::Coherent { rays: 8, lanes: 8 },
        GridTraversal::Coherent {
            rays: 16,
            lanes: 16,
        },
        GridTraversal::Coherent {
            rays: 64,
            lanes: 16,
        },
        GridTraversal::Coherent {
            rays: 256,
            lanes: 16,
        },
    ];

    /// The name slot: `scalar`, `packet{lanes}`, `packet{lanes}u`, `cgt{lanes}` (one
    /// register) or `cgt{rays}x{lanes}`.
    pub fn name(&self) -> String {
        match self {
            GridTraversal::Scalar => "scalar".to_string(),
            GridTraversal::Packet { lanes } => format!("packet{lanes}"),
            GridTraversal::PacketUnion { lanes } => format!("packet{lanes}u"),
            GridTraversal::Coherent { rays, lanes } if rays == lanes => format!("cgt{lanes}"),
            GridTraversal::Coherent { rays, lanes } => format!("cgt{rays}x{lanes}"),
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }
}

impl GridSpec {
    /// The stable name.
    pub fn name(&self) -> String {
        format!(
            "grid-{}-{}-{}-{}-{}{}",
            self.insertion.name(),
            self.layout,
            if self.nested { "nested" } else { "flat" },
            self.traversal.name(),
            self.test,
            if self.mailbox { "-mbox" } else { "" }
        )
    }

    /// The build parameters of this name.
    pub fn params(&self) -> GridParams {
        GridParams::new(self.insertion, self.nested)
    }
}

fn tests_for(kind: &str) -> &'static [&'static str] {
    if kind == Sphere::KIND {
        &["sphere"]
    } else if kind == Triangle::KIND {
        &["wt", "mt"]
    } else {
        &[]
    }
}

/// Every grid accelerator name valid for a scene of the given primitive kind
/// (`"tri"` or `"sphere"`): the scalar ones first without mailbox, then
/// with, then the packet traversals ([`GridTraversal::ALL`] order).
pub fn grid_accelerator_names(kind: &str) -> Vec<String> {
    let mut names = Vec::new();
    let shapes = [
        (GridTraversal::Scalar, false),
        (GridTraversal::Scalar, true),
    ]
    .into_iter()
    .chain(GridTraversal::ALL[1..].iter().map(|&t| (t, false)));
    for (traversal, mailbox) in shapes {
        for insertion in Insertion::ALL {
            for layout in [Linear::NAME, Bricked::NAME] {
                for nested in [false, true] {
                    for &test in tests_for(kind) {
                        let spec = GridSpec {
                            insertion,
                            layout,
                            nested,
                            traversal,
                            test,
                            mailbox,
                        };
                        names.push(spec.name());
                    }
                }
            }
        }
    }
    names
}

/// Parses a grid name for a scene of primitive kind `kind`; `None` if it is
/// not one of [`grid_accelerator_names`]`(kind)`.
pub fn parse_grid_name(name: &str, kind: &str) -> Option<GridSpec> {
    let (body, mailbox) = match name.strip_suffix("-mbox") {
        Some(b) => (b, true),
        None => (name, false),
    };
    let parts: Vec<&str> = body.split('-').collect();
    let ["grid", ins, layout, nest, traversal, test] = parts.as_slice() else {
        return None;
    };
    let traversal = GridTraversal::from_name(traversal)?;
    if mailbox && traversal != GridTraversal::Scalar {
        return None;
    }
    let insertion = Insertion::from_name(ins)?;
    let layout = [Linear::NAME, Bricked::NAME]
        .into_iter()
        .find(|l| l == layout)?;
    let nested = match *nest {
        "flat" => false,
        "nested" => true,
        _ => return None,
    };
    let test = tests_for(kind).iter().copied().find(|t| t == test)?;
    Some(GridSpec {
        insertion,
        layout,
        nested,
        traversal,
        test,
        mailbox,
    })
}

fn boxed<P: CellOverlap, I: PacketIntersector<P>>(
    prims: &[P],
    spec: &GridSpec,
) -> Result<Box<dyn Accelerator>, GeometryError> {
    match spec.layout {
        "linear" => with_layout::<P, I, Linear>(prims, spec),
        _ => with_layout::<P, I, Bricked>(prims, spec),
    }
}

fn with_layout<P: CellOverlap, I: PacketIntersector<P>, L: CellLayout>(
    prims: &[P],
    spec: &GridSpec,
) -> Result<Box<dyn Accelerator>, GeometryError> {
    fn packet<
        P: CellOverlap,
        I: PacketIntersector<P>,
        L: CellLayout,
        W: GridLanes,
        const N: usize,
    >(
        prims: &[P],
        params: GridParams,
        walk: PacketWalk,
    ) -> Result<Box<dyn Accelerator>, GeometryError> {
        Ok(Box::new(GridPacketAccelerator::<P, I, L, W, N>::build(
            prims, params, walk,
        )?))
    }
    let params = spec.params();
    let (walk, rays, lanes) = match spec.traversal {
        GridTraversal::Scalar => {
            return Ok(Box::new(GridAccelerator::<P, I, L>::build(
                prims,
                params,
                spec.mailbox,
            )?));
        }
        GridTraversal::Packet { lanes } => (PacketWalk::Lanes, lanes, lanes),
        GridTraversal::PacketUnion { lanes } => (PacketWalk::LanesUnion, lanes, lanes),
        GridTraversal::Coherent { rays, lanes } => (PacketWalk::Coherent, rays, lanes),
    };
    match (rays, lanes) {
        (4, _) => packet::<P, I, L, f32x4, 1>(prims, params, walk),
        (8, _) => packet::<P, I, L, f32x8, 1>(prims, params, walk),
        (16, _) => packet::<P, I, L, f32x16, 1>(prims, params, walk),
        (64, _) => packet::<P, I, L, f32x16, 4>(prims, params, walk),
        _ => packet::<P, I, L, f32x16, 16>(prims, params, walk),
    }
}

/// A grid traced with packets of `N` registers of `W::LANES` rays by the
/// lane-parallel DDA or by coherent grid traversal ([`PacketWalk`]).
pub struct GridPacketAccelerator<
    P: Primitive,
    I: PacketIntersector<P>,
    L: CellLayout,
    W: GridLanes,
    const N: usize,
> {
    pub grid: Grid<P, I, L>,
    pub walk: PacketWalk,
    name: String,
    _lanes: PhantomData<W>,
}

impl<P: CellOverlap, I: PacketIntersector<P>, L: CellLayout, W: GridLanes, const N: usize>
    GridPacketAccelerator<P, I, L, W, N>
{
    pub fn build(prims: &[P], params: GridParams, walk: PacketWalk) -> Result<Self, GeometryError> {
        let grid = Grid::build(prims, params)?;
        let lanes = W::LANES;
        let traversal = match walk {
            PacketWalk::Lanes => GridTraversal::Packet { lanes },
            PacketWalk::LanesUnion => GridTraversal::PacketUnion { lanes },
            PacketWalk::Coherent => GridTraversal::Coherent {
                rays: N * lanes,
                lanes,
            },
        };
        let name = GridSpec {
            insertion: params.insertion,
            layout: L::NAME,
            nested: params.nested,
            traversal,
            test: I::NAME,
            mailbox: false,
        }
        .name();
        Ok(GridPacketAccelerator {
            grid,
            walk,
            name,
            _lanes: PhantomData,
        })
    }
}

impl<P: Primitive, I: PacketIntersector<P>, L: CellLayout, W: GridLanes, const N: usize> Accelerator
    for GridPacketAccelerator<P, I, L, W, N>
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
            .trace_packets::<W, N>(stream, hits, image_width, self.walk);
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
        rows.push(("packet rays", (N * W::LANES).to_string()));
        rows.push(("lanes", W::LANES.to_string()));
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
                .trace_packets_work::<W, N>(stream, &mut hits, image_width, self.walk),
        )
    }

    fn work(&self, stream: &RayStream, image_width: Option<usize>) -> Vec<(&'static str, String)> {
        let mut c = GridPacketCounters::default();
        let mut hits = vec![None; stream.len()];
        self.grid
            .trace_packets_counted::<W, N>(stream, &mut hits, image_width, self.walk, &mut c);
        let n = stream.len().max(1) as f64;
        let lanes = W::LANES;
        let lane_cells = c.lane_cells + c.scalar.cells;
        let prim_lanes = c.prim_lanes + c.scalar.prims;
        vec![
            (
                "lane cells per ray",
                format!("{:.2}", lane_cells as f64 / n),
            ),
            ("packet cells per ray", format!("{:.2}", c.cells as f64 / n)),
            (
                "prim tests per ray",
                format!("{:.2}", prim_lanes as f64 / n),
            ),
            (
                "register prim tests per ray",
                format!("{:.2}", c.prim_tests as f64 * lanes as f64 / n),
            ),
            (
                "step SIMD utilization",
                format!("{:.1}%", 100.0 * c.step_utilization(lanes)),
            ),
            (
                "prim SIMD utilization",
                format!("{:.1}%", 100.0 * c.prim_utilization(lanes)),
            ),
            (
                "packets to lane DDA",
                format!(
                    "{:.1}%",
                    100.0 * c.fallback_packets as f64 / (c.packets as f64).max(1.0)
                ),
            ),
            (
                "nested walks per ray (scalar)",
                format!("{:.3}", c.scalar_walks as f64 / n),
            ),
        ]
    }
}

/// Builds the named grid accelerator over a scene; `None` if `name` is not a
/// grid name valid for the scene's primitive kind.
pub fn build_grid_accelerator(
    name: &str,
    scene: &Scene,
) -> Option<Result<Box<dyn Accelerator>, GeometryError>> {
    let spec = parse_grid_name(name, scene.kind())?;
    Some(match (&scene.geometry, spec.test) {
        (Geometry::Triangles(t), "wt") => boxed::<_, Watertight>(t, &spec),
        (Geometry::Triangles(t), "mt") => boxed::<_, MollerTrumbore>(t, &spec),
        (Geometry::Spheres(s), _) => boxed::<_, SphereIntersector>(s, &spec),
        _ => return None,
    })
}
