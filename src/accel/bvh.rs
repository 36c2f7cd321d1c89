//! The BVH as accelerators: one ray at a time ([`BvhAccelerator`]) and in
//! packets ([`BvhPacketAccelerator`]).

use super::spec::{AccelSpec, BvhSpec, BvhTraversal};
use super::{Accelerator, default_hybrid_threshold};
use crate::bvh::{BuildParams, Bvh, ChildOrder, PacketOptions, PacketOrder, TraversalCounters};
use crate::geometry::{GeometryError, Intersector, PacketIntersector, Primitive};
use crate::hits::HitColumns;
use crate::packet::RayStream;
use crate::ray::{Hit, Ray};
use crate::scene::CameraBasis;
use crate::simd::Lanes;
use crate::work::{Figure, WorkSummary};
use std::marker::PhantomData;

/// A BVH traced with packets of `R` chunks of `K` lanes, child order `O`.
pub struct BvhPacketAccelerator<
    P: Primitive,
    I: PacketIntersector<P>,
    O: PacketOrder,
    K: Lanes,
    const R: usize,
> {
    pub bvh: Bvh<P, I>,
    name: String,
    /// The hybrid threshold (single-register packets) and packed leaves
    /// (packets of several chunks).
    pub options: PacketOptions,
    _order: PhantomData<(O, K)>,
}

impl<P: Primitive, I: PacketIntersector<P>, O: PacketOrder, K: Lanes, const R: usize>
    BvhPacketAccelerator<P, I, O, K, R>
{
    pub fn build(
        prims: &[P],
        params: BuildParams,
        hybrid_threshold: Option<u32>,
    ) -> Result<Self, GeometryError> {
        Self::build_with(prims, params, hybrid_threshold, false)
    }

    /// Packets of several chunks whose leaves test packed lanes
    /// ([`PacketOptions::packed_leaves`]), on a tree built for them
    /// ([`BuildParams::for_packed_leaves`]); named `packet{rays}x{lanes}p`.
    pub fn build_packed_leaves(prims: &[P], params: BuildParams) -> Result<Self, GeometryError> {
        Self::build_with(prims, params.for_packed_leaves(), None, R > 1)
    }

    fn build_with(
        prims: &[P],
        params: BuildParams,
        hybrid_threshold: Option<u32>,
        packed_leaves: bool,
    ) -> Result<Self, GeometryError> {
        let bvh = Bvh::build(prims, params)?;
        let lanes = K::LANES;
        let (traversal, threshold) = if R == 1 {
            let t = hybrid_threshold.unwrap_or(default_hybrid_threshold(lanes));
            let traversal = BvhTraversal::Packet {
                lanes,
                threshold: hybrid_threshold,
            };
            (traversal, t)
        } else {
            let traversal = BvhTraversal::LargePacket {
                rays: R * lanes,
                lanes,
                packed: packed_leaves,
            };
            (traversal, 0)
        };
        let name = AccelSpec::Bvh(BvhSpec {
            builder: params.builder,
            order: O::ORDER,
            traversal,
            test: I::TEST,
        })
        .to_string();
        Ok(BvhPacketAccelerator {
            bvh,
            name,
            options: PacketOptions {
                hybrid_threshold: threshold,
                packed_leaves,
            },
            _order: PhantomData,
        })
    }
}

impl<P: Primitive, I: PacketIntersector<P>, O: PacketOrder, K: Lanes, const R: usize> Accelerator
    for BvhPacketAccelerator<P, I, O, K, R>
{
    fn name(&self) -> &str {
        &self.name
    }

    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        self.bvh.closest_hit::<O>(ray)
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        self.bvh.any_hit::<O>(ray)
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
        self.bvh
            .trace_packets::<K, O, R>(stream, hits, image_width, self.options);
    }

    fn trace_stream_soa(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut HitColumns<'_>,
    ) {
        self.bvh
            .trace_packets_soa::<K, O, R>(stream, hits, image_width, self.options);
    }

    fn has_soa_kernel(&self) -> bool {
        true
    }

    fn trace_camera(&self, camera: &CameraBasis, first_row: u32, hits: &mut [Option<Hit>]) {
        self.bvh
            .trace_camera::<K, O, R>(camera, first_row, hits, self.options);
    }

    fn occluded_stream(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        occluded: &mut [bool],
    ) {
        self.bvh
            .occluded_packets::<K, O, R>(stream, occluded, image_width);
    }

    fn build_ms(&self) -> f64 {
        self.bvh.build_ms
    }

    fn bytes(&self) -> usize {
        self.bvh.bytes()
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        let mut rows = bvh_stat_rows(&self.bvh);
        rows.push(("packet rays", (R * K::LANES).to_string()));
        rows.push(("lanes", K::LANES.to_string()));
        rows.push((
            "hybrid threshold",
            self.options.hybrid_threshold.to_string(),
        ));
        rows.push((
            "packed leaves",
            if self.options.packed_leaves {
                "yes"
            } else {
                "no"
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
        let mut c = crate::bvh::PacketCounters::per_ray(stream.len(), K::LANES);
        let mut hits = vec![None; stream.len()];
        self.bvh.trace_packets_counted::<K, O, R>(
            stream,
            &mut hits,
            image_width,
            self.options,
            &mut c,
        );
        c.take_work()
    }

    fn work(&self, stream: &RayStream, image_width: Option<usize>) -> WorkSummary {
        let mut c = crate::bvh::PacketCounters::default();
        let mut hits = vec![None; stream.len()];
        self.bvh.trace_packets_counted::<K, O, R>(
            stream,
            &mut hits,
            image_width,
            self.options,
            &mut c,
        );
        let n = stream.len().max(1) as f64;
        let per_ray = |v: u64| Figure::PerRay(v as f64 / n);
        let lanes = K::LANES as u64;
        WorkSummary {
            figures: vec![
                ("packet nodes per ray", per_ray(c.nodes)),
                ("box tests per ray", per_ray(c.box_tests * lanes)),
                ("prim tests per ray", per_ray(c.prim_tests * lanes)),
                (
                    "box SIMD utilization",
                    Figure::Share(c.box_utilization(K::LANES)),
                ),
                (
                    "box lanes that hit",
                    Figure::Share(c.box_hit_share(K::LANES)),
                ),
                (
                    "prim SIMD utilization",
                    Figure::Share(c.prim_utilization(K::LANES)),
                ),
                ("lanes to scalar", Figure::Share(c.scalar_lanes as f64 / n)),
            ],
        }
    }
}

fn bvh_stat_rows<P: Primitive, I: Intersector<P>>(bvh: &Bvh<P, I>) -> Vec<(&'static str, String)> {
    let s = bvh.stats();
    vec![
        ("builder", s.builder.to_string()),
        ("primitives", s.primitives.to_string()),
        ("references", s.references.to_string()),
        ("nodes", s.nodes.to_string()),
        ("leaves", s.leaves.to_string()),
        ("max depth", s.max_depth.to_string()),
        ("max leaf size", s.max_leaf_size.to_string()),
        ("mean leaf size", format!("{:.2}", s.mean_leaf_size)),
        ("SAH cost", format!("{:.2}", s.sah_cost)),
        ("bytes", s.bytes.to_string()),
        ("build ms", format!("{:.1}", s.build_ms)),
    ]
}

/// A scalar BVH with child order `O`.
pub struct BvhAccelerator<P: Primitive, I: Intersector<P>, O: ChildOrder> {
    pub bvh: Bvh<P, I>,
    name: String,
    _order: PhantomData<O>,
}

impl<P: Primitive, I: Intersector<P>, O: ChildOrder> BvhAccelerator<P, I, O> {
    pub fn build(prims: &[P], params: BuildParams) -> Result<Self, GeometryError> {
        let bvh = Bvh::build(prims, params)?;
        let name = AccelSpec::Bvh(BvhSpec {
            builder: params.builder,
            order: O::ORDER,
            traversal: BvhTraversal::Scalar,
            test: I::TEST,
        })
        .to_string();
        Ok(BvhAccelerator {
            bvh,
            name,
            _order: PhantomData,
        })
    }
}

impl<P: Primitive, I: Intersector<P>, O: ChildOrder> Accelerator for BvhAccelerator<P, I, O> {
    fn name(&self) -> &str {
        &self.name
    }

    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        self.bvh.closest_hit::<O>(ray)
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        self.bvh.any_hit::<O>(ray)
    }

    fn trace(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.bvh.closest_hit::<O>(r);
        }
    }

    fn build_ms(&self) -> f64 {
        self.bvh.build_ms
    }

    fn bytes(&self) -> usize {
        self.bvh.bytes()
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        bvh_stat_rows(&self.bvh)
    }

    fn work_per_ray(&self, stream: &RayStream, _: Option<usize>) -> Option<crate::work::RayWork> {
        Some(scalar_ray_work(stream, |r, c| {
            self.bvh.closest_hit_counted::<O>(r, c);
        }))
    }

    fn work(&self, stream: &RayStream, _: Option<usize>) -> WorkSummary {
        scalar_work(stream, |r, c| {
            self.bvh.closest_hit_counted::<O>(r, c);
        })
    }
}

/// Per ray, the nodes and primitives a one-ray kernel (`trace`, filling
/// its counters) visits.
pub(crate) fn scalar_ray_work(
    stream: &RayStream,
    mut trace: impl FnMut(&Ray, &mut TraversalCounters),
) -> crate::work::RayWork {
    use crate::work::{RayWork, WorkBasis};
    let mut work = RayWork::zeros(stream.len(), "nodes", WorkBasis::Ray, false);
    for (k, r) in stream.rays.iter().enumerate() {
        let mut c = TraversalCounters::default();
        trace(r, &mut c);
        work.steps[k] = c.nodes as f32;
        work.prims[k] = c.prims as f32;
    }
    work
}

/// The mean work per ray of a one-ray kernel over `stream`.
pub(crate) fn scalar_work(
    stream: &RayStream,
    mut trace: impl FnMut(&Ray, &mut TraversalCounters),
) -> WorkSummary {
    let mut c = TraversalCounters::default();
    for r in stream.rays {
        trace(r, &mut c);
    }
    let n = stream.len().max(1) as f64;
    let per_ray = |v: u64| Figure::PerRay(v as f64 / n);
    WorkSummary {
        figures: vec![
            ("nodes per ray", per_ray(c.nodes)),
            ("boxes per ray", per_ray(c.boxes)),
            ("prims per ray", per_ray(c.prims)),
        ],
    }
}

/// A BVH traced as ray streams (dynamic ray stream traversal,
/// [`crate::bvh::stream`](mod@crate::bvh::stream)): batches of `rays` rays,
/// box and leaf tests `K::LANES` rays at a time, children in order `O`.
pub struct BvhStreamAccelerator<P: Primitive, I: PacketIntersector<P>, O: ChildOrder, K: Lanes> {
    pub bvh: Bvh<P, I>,
    name: String,
    /// Rays per stream.
    pub rays: usize,
    /// Streams of fewer rays finish one ray at a time.
    pub single_below: u32,
    _order: PhantomData<(O, K)>,
}

impl<P: Primitive, I: PacketIntersector<P>, O: ChildOrder, K: Lanes>
    BvhStreamAccelerator<P, I, O, K>
{
    /// Streams of `rays` rays (at least 1) with the switch to single rays
    /// at `threshold` (`None`: [`crate::bvh::DEFAULT_SINGLE_BELOW`]).
    pub fn build(
        prims: &[P],
        params: BuildParams,
        rays: usize,
        threshold: Option<u32>,
    ) -> Result<Self, GeometryError> {
        let bvh = Bvh::build(prims, params)?;
        let name = AccelSpec::Bvh(BvhSpec {
            builder: params.builder,
            order: O::ORDER,
            traversal: BvhTraversal::Stream {
                rays,
                lanes: K::LANES,
                threshold,
            },
            test: I::TEST,
        })
        .to_string();
        Ok(BvhStreamAccelerator {
            bvh,
            name,
            rays: rays.max(1),
            single_below: threshold.unwrap_or(crate::bvh::DEFAULT_SINGLE_BELOW),
            _order: PhantomData,
        })
    }

    /// Each ray's work, traced as the fast path traces it.
    fn counted(&self, rays: &[Ray]) -> Vec<TraversalCounters> {
        let mut counters = vec![TraversalCounters::default(); rays.len()];
        let mut hits = vec![None; rays.len()];
        self.bvh.trace_streams_counted::<O, K>(
            rays,
            &mut hits,
            self.rays,
            self.single_below as usize,
            &mut counters,
        );
        counters
    }
}

impl<P: Primitive, I: PacketIntersector<P>, O: ChildOrder, K: Lanes> Accelerator
    for BvhStreamAccelerator<P, I, O, K>
{
    fn name(&self) -> &str {
        &self.name
    }

    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        self.bvh.closest_hit::<O>(ray)
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        self.bvh.any_hit::<O>(ray)
    }

    fn trace(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        self.bvh
            .trace_streams::<O, K>(rays, hits, self.rays, self.single_below as usize);
    }

    /// Occlusion traced as streams: each ray leaves them at its first hit.
    fn occluded_stream(&self, stream: &RayStream, _: Option<usize>, occluded: &mut [bool]) {
        let single_below = self.single_below as usize;
        self.bvh
            .occluded_streams::<O, K>(stream.rays, occluded, self.rays, single_below);
    }

    fn build_ms(&self) -> f64 {
        self.bvh.build_ms
    }

    fn bytes(&self) -> usize {
        self.bvh.bytes()
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        let mut rows = bvh_stat_rows(&self.bvh);
        rows.push(("rays per stream", self.rays.to_string()));
        rows.push(("stream lanes", K::LANES.to_string()));
        rows.push(("single rays below", self.single_below.to_string()));
        rows
    }

    fn work_per_ray(&self, stream: &RayStream, _: Option<usize>) -> Option<crate::work::RayWork> {
        let counters = self.counted(stream.rays);
        let mut next = counters.iter();
        Some(scalar_ray_work(stream, |_, c| {
            *c = *next.next().expect("one counter per ray");
        }))
    }

    fn work(&self, stream: &RayStream, _: Option<usize>) -> WorkSummary {
        let counters = self.counted(stream.rays);
        let mut next = counters.iter();
        scalar_work(stream, |_, c| {
            let n = next.next().expect("one counter per ray");
            c.nodes += n.nodes;
            c.boxes += n.boxes;
            c.prims += n.prims;
        })
    }
}
