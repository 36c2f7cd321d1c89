//! The wide BVH as an accelerator: one ray at a time, all of a node's
//! children tested at once, over primitive leaves ([`WideAccelerator`]) or
//! SoA triangle blocks ([`WideBlockAccelerator`]); or in packets of one
//! register of rays over the blocks ([`WidePacketAccelerator`]).

use super::Accelerator;
use super::bvh::{scalar_ray_work, scalar_work};
use super::spec::{AccelSpec, WidePacket, WideSpec, WideTraversal};
use crate::bvh::PrimLeaves;
use crate::bvh::wide::blocks::TriangleBlocks;
use crate::bvh::wide::packet::WidePacketLeaves;
use crate::bvh::wide::{
    BlockTest, NodeFormat, PacketWide, WideBlockBvh, WideBvh, WideLanes, WideNode,
};
use crate::bvh::{BuildParams, ChildOrder, SignOrdered};
use crate::geometry::{GeometryError, Intersector, PacketIntersector, Primitive, Triangle};
use crate::hits::HitColumns;
use crate::packet::RayStream;
use crate::ray::{Hit, Ray};
use crate::simd::Lanes;
use crate::work::{RayWork, WorkSummary};
use std::marker::PhantomData;

/// A wide BVH of `K::LANES` children per node, traced one ray at a time in
/// child order `O`.
pub struct WideAccelerator<P: Primitive, I: Intersector<P>, O: ChildOrder, K: WideLanes> {
    pub bvh: WideBvh<P, I, K>,
    name: String,
    _order: PhantomData<O>,
}

impl<P: Primitive, I: Intersector<P>, O: ChildOrder, K: WideLanes> WideAccelerator<P, I, O, K> {
    pub fn build(prims: &[P], params: BuildParams) -> Result<Self, GeometryError> {
        let bvh = WideBvh::build(prims, params)?;
        let name = AccelSpec::Wide(WideSpec {
            arity: K::LANES,
            builder: params.builder,
            order: O::ORDER,
            traversal: WideTraversal::Scalar,
            packet: None,
            test: I::TEST,
        })
        .to_string();
        Ok(WideAccelerator {
            bvh,
            name,
            _order: PhantomData,
        })
    }
}

impl<P: Primitive, I: Intersector<P>, O: ChildOrder, K: WideLanes> Accelerator
    for WideAccelerator<P, I, O, K>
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
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.bvh.closest_hit::<O>(r);
        }
    }

    /// The binary build and the collapse.
    fn build_ms(&self) -> f64 {
        self.bvh.build_ms + self.bvh.collapse_ms
    }

    fn bytes(&self) -> usize {
        self.bvh.bytes()
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        let s = self.bvh.stats();
        let b = &self.bvh.binary;
        vec![
            ("builder", b.builder.to_string()),
            ("primitives", b.primitives.to_string()),
            ("references", b.references.to_string()),
            ("arity", s.arity.to_string()),
            ("nodes", s.nodes.to_string()),
            ("binary nodes", b.nodes.to_string()),
            ("leaves", s.leaves.to_string()),
            ("slot fill", format!("{:.1}%", 100.0 * s.fill)),
            ("max depth", s.max_depth.to_string()),
            ("max leaf size", s.max_leaf_size.to_string()),
            ("mean leaf size", format!("{:.2}", s.mean_leaf_size)),
            ("binary SAH cost", format!("{:.2}", b.sah_cost)),
            ("node bytes", s.node_bytes.to_string()),
            ("bytes", s.bytes.to_string()),
            ("build ms", format!("{:.1}", self.bvh.build_ms)),
            ("collapse ms", format!("{:.1}", self.bvh.collapse_ms)),
        ]
    }

    fn work_per_ray(&self, stream: &RayStream, _: Option<usize>) -> Option<RayWork> {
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

/// A wide BVH with SoA triangle-block leaves tested with `T`, its nodes
/// stored as `N` (full precision or quantized), traced one ray at a time in
/// child order `O`.
pub struct WideBlockAccelerator<
    O: ChildOrder,
    K: WideLanes,
    T: BlockTest,
    N: NodeFormat<K> = WideNode<K>,
> {
    pub bvh: WideBlockBvh<K, T, N>,
    name: String,
    _order: PhantomData<O>,
}

impl<O: ChildOrder, K: WideLanes, T: BlockTest, N: NodeFormat<K>> WideBlockAccelerator<O, K, T, N> {
    pub fn build(tris: &[Triangle], params: BuildParams) -> Result<Self, GeometryError> {
        let bvh = WideBlockBvh::build(tris, params)?;
        let name = AccelSpec::Wide(WideSpec {
            arity: K::LANES,
            builder: params.builder,
            order: O::ORDER,
            traversal: if N::QUANTIZED {
                WideTraversal::SoaQuantized
            } else {
                WideTraversal::Soa
            },
            packet: None,
            test: T::TEST,
        })
        .to_string();
        Ok(WideBlockAccelerator {
            bvh,
            name,
            _order: PhantomData,
        })
    }
}

impl<O: ChildOrder, K: WideLanes, T: BlockTest, N: NodeFormat<K>> Accelerator
    for WideBlockAccelerator<O, K, T, N>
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
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.bvh.closest_hit::<O>(r);
        }
    }

    fn build_ms(&self) -> f64 {
        self.bvh.build_ms + self.bvh.collapse_ms
    }

    fn bytes(&self) -> usize {
        self.bvh.bytes()
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        let b = &self.bvh.binary;
        let blocks = &self.bvh.blocks;
        vec![
            ("builder", b.builder.to_string()),
            ("primitives", b.primitives.to_string()),
            ("references", b.references.to_string()),
            ("arity", K::LANES.to_string()),
            ("nodes", self.bvh.nodes.len().to_string()),
            ("binary nodes", b.nodes.to_string()),
            ("leaves", b.leaves.to_string()),
            ("max leaf size", b.max_leaf_size.to_string()),
            ("mean leaf size", format!("{:.2}", b.mean_leaf_size)),
            ("triangle blocks", blocks.blocks.len().to_string()),
            (
                "block lanes",
                <K::BlockLanes as crate::simd::Lanes>::LANES.to_string(),
            ),
            ("block lane fill", format!("{:.1}%", 100.0 * blocks.fill())),
            ("node bytes", size_of::<N>().to_string()),
            (
                "node boxes",
                match self.bvh.looseness {
                    Some(l) => format!(
                        "quantized, 8 bits a plane, a plane {:.2}% of its node's extent outside the exact one on average",
                        100.0 * l
                    ),
                    None => "full precision".into(),
                },
            ),
            ("bytes", self.bvh.bytes().to_string()),
            ("build ms", format!("{:.1}", self.bvh.build_ms)),
            ("collapse ms", format!("{:.1}", self.bvh.collapse_ms)),
        ]
    }

    fn work_per_ray(&self, stream: &RayStream, _: Option<usize>) -> Option<RayWork> {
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

/// The hybrid threshold of the wide packets when the name gives none:
/// nodes that fewer lanes reach are finished one ray at a time.
pub const DEFAULT_WIDE_THRESHOLD: u32 = 4;

/// A wide BVH of `K::LANES` children traced in packets of one register of
/// `L::LANES` rays in the sign (octant-rank) order, with the hybrid switch
/// to single rays ([`crate::bvh::wide::packet`]); its leaves `Lv` are SoA
/// triangle blocks (`soa`) or primitives (`scalar`).
pub struct WidePacketAccelerator<K: WideLanes, L: Lanes, Lv: WidePacketLeaves> {
    pub tree: PacketWide<K, Lv>,
    /// Nodes that fewer lanes reach are finished one ray at a time.
    pub threshold: u32,
    name: String,
    _lanes: PhantomData<L>,
}

impl<K: WideLanes, L: Lanes, Lv: WidePacketLeaves> WidePacketAccelerator<K, L, Lv> {
    fn new(
        tree: PacketWide<K, Lv>,
        builder: crate::bvh::Builder,
        leaves: WideTraversal,
        test: crate::accel::spec::Test,
        threshold: Option<u32>,
    ) -> Self {
        let name = AccelSpec::Wide(WideSpec {
            arity: K::LANES,
            builder,
            order: SignOrdered::ORDER,
            traversal: leaves,
            packet: Some(WidePacket {
                lanes: L::LANES,
                threshold,
            }),
            test,
        })
        .to_string();
        WidePacketAccelerator {
            tree,
            threshold: threshold.unwrap_or(DEFAULT_WIDE_THRESHOLD),
            name,
            _lanes: PhantomData,
        }
    }
}

impl<K: WideLanes, L: Lanes, T: BlockTest>
    WidePacketAccelerator<K, L, TriangleBlocks<K::BlockLanes, T>>
{
    /// Over SoA triangle blocks (`bvh{N}-…-soa-packet{L}`).
    pub fn build_blocks(
        tris: &[Triangle],
        params: BuildParams,
        threshold: Option<u32>,
    ) -> Result<Self, GeometryError> {
        let tree = WideBlockBvh::<K, T>::build(tris, params)?.into();
        Ok(Self::new(
            tree,
            params.builder,
            WideTraversal::Soa,
            T::TEST,
            threshold,
        ))
    }
}

impl<P: Primitive, I: PacketIntersector<P>, K: WideLanes, L: Lanes>
    WidePacketAccelerator<K, L, PrimLeaves<P, I>>
{
    /// Over primitive leaves (`bvh{N}-…-scalar-packet{L}`).
    pub fn build_prims(
        prims: &[P],
        params: BuildParams,
        threshold: Option<u32>,
    ) -> Result<Self, GeometryError> {
        let tree = WideBvh::<P, I, K>::build(prims, params)?.into();
        Ok(Self::new(
            tree,
            params.builder,
            WideTraversal::Scalar,
            I::TEST,
            threshold,
        ))
    }
}

impl<K: WideLanes, L: Lanes, Lv: WidePacketLeaves> Accelerator for WidePacketAccelerator<K, L, Lv> {
    fn name(&self) -> &str {
        &self.name
    }

    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        self.tree.closest_hit(ray)
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        self.tree.any_hit(ray)
    }

    /// Packets gathered straight from the caller's rays, hits scattered
    /// back ([`RayStream::of_rays`]).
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
        assert_eq!(stream.len(), hits.len(), "one hit per ray");
        self.tree
            .trace_packets::<L, _>(stream, hits, image_width, self.threshold);
    }

    fn trace_stream_soa(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut HitColumns<'_>,
    ) {
        assert!(hits.len() >= stream.len(), "a hit position per ray");
        self.tree
            .trace_packets::<L, _>(stream, hits, image_width, self.threshold);
    }

    fn has_soa_kernel(&self) -> bool {
        true
    }

    fn occluded_stream(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        occluded: &mut [bool],
    ) {
        self.tree
            .occluded_packets::<L>(stream, occluded, image_width, self.threshold);
    }

    fn build_ms(&self) -> f64 {
        self.tree.build_ms + self.tree.collapse_ms
    }

    fn bytes(&self) -> usize {
        self.tree.bytes()
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        let b = &self.tree.binary;
        let mut rows = vec![
            ("builder", b.builder.to_string()),
            ("primitives", b.primitives.to_string()),
            ("arity", K::LANES.to_string()),
            ("nodes", self.tree.nodes.len().to_string()),
            ("binary leaves", b.leaves.to_string()),
            ("mean leaf size", format!("{:.2}", b.mean_leaf_size)),
        ];
        rows.extend(self.tree.leaves.stat_rows());
        rows.extend([
            ("packet rays", L::LANES.to_string()),
            ("hybrid threshold", self.threshold.to_string()),
            ("bytes", self.bytes().to_string()),
            ("build ms", format!("{:.1}", self.tree.build_ms)),
            ("collapse ms", format!("{:.1}", self.tree.collapse_ms)),
        ]);
        rows
    }

    /// Each ray's one-ray walk: the work a packet does for a lane is not
    /// counted lane by lane.
    fn work_per_ray(&self, stream: &RayStream, _: Option<usize>) -> Option<RayWork> {
        Some(scalar_ray_work(stream, |r, c| {
            self.tree.closest_hit_counted(r, c);
        }))
    }

    fn work(&self, stream: &RayStream, _: Option<usize>) -> WorkSummary {
        scalar_work(stream, |r, c| {
            self.tree.closest_hit_counted(r, c);
        })
    }
}
