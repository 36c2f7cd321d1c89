//! The wide BVH as an accelerator: one ray at a time, all of a node's
//! children tested at once, over primitive leaves ([`WideAccelerator`]) or
//! SoA triangle blocks ([`WideBlockAccelerator`]).

use super::Accelerator;
use super::bvh::{scalar_ray_work, scalar_work};
use super::spec::{AccelSpec, WideSpec, WideTraversal};
use crate::bvh::wide::{BlockTest, NodeFormat, WideBlockBvh, WideBvh, WideLanes, WideNode};
use crate::bvh::{BuildParams, ChildOrder};
use crate::geometry::{GeometryError, Intersector, Primitive, Triangle};
use crate::packet::RayStream;
use crate::ray::{Hit, Ray};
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
