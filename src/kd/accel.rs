//! Kd-trees behind the [`Accelerator`] interface: one ray at a time
//! ([`KdAccelerator`], `kd-sah-scalar-{test}`) and in packets of
//! `K::LANES` rays ([`KdPacketAccelerator`], `kd-sah-packet{K}-{test}`),
//! both built with the [`KdParams`] defaults.

use super::packet::KdPacketCounters;
use super::{KdClip, KdParams, KdTree};
use crate::accel::Accelerator;
use crate::accel::bvh::{scalar_ray_work, scalar_work};
use crate::accel::spec::{AccelSpec, KdSpec, KdTraversal};
use crate::geometry::{GeometryError, Intersector, PacketIntersector, Primitive};
use crate::hits::HitColumns;
use crate::packet::RayStream;
use crate::ray::{Hit, Ray};
use crate::simd::Lanes;
use crate::work::{Figure, WorkSummary};
use std::marker::PhantomData;

/// A kd-tree traced one ray at a time.
pub struct KdAccelerator<P: Primitive, I: Intersector<P>> {
    pub tree: KdTree<P, I>,
    name: String,
}

impl<P: KdClip, I: Intersector<P>> KdAccelerator<P, I> {
    pub fn build(prims: &[P], params: KdParams) -> Result<Self, GeometryError> {
        let tree = KdTree::build(prims, params)?;
        let name = AccelSpec::Kd(KdSpec {
            traversal: KdTraversal::Scalar,
            test: I::TEST,
        })
        .to_string();
        Ok(KdAccelerator { tree, name })
    }
}

/// The stats rows of a kd-tree.
fn kd_stat_rows<P: Primitive, I: Intersector<P>>(t: &KdTree<P, I>) -> Vec<(&'static str, String)> {
    let s = &t.stats;
    vec![
        ("primitive", P::KIND.to_string()),
        ("test", I::NAME.to_string()),
        (
            "node bytes",
            std::mem::size_of::<super::KdNode>().to_string(),
        ),
        ("nodes", t.nodes.len().to_string()),
        ("inner nodes", s.inner.to_string()),
        ("leaves", s.leaves.to_string()),
        ("empty leaves", s.empty_leaves.to_string()),
        ("leaf entries", s.references.to_string()),
        ("entries per primitive", format!("{:.2}", s.duplication())),
        (
            "primitives per non-empty leaf",
            format!("{:.2}", s.mean_leaf()),
        ),
        ("largest leaf", s.max_leaf.to_string()),
        (
            "depth (limit)",
            format!("{} ({})", s.max_depth, s.depth_limit),
        ),
        ("SAH cost", format!("{:.2}", s.sah_cost)),
        (
            "costs K_T / K_I / empty bonus",
            format!(
                "{} / {} / {}",
                t.params.traversal_cost, t.params.prim_cost, t.params.empty_bonus
            ),
        ),
        ("bins", t.params.bins.to_string()),
    ]
}

impl<P: Primitive, I: Intersector<P>> Accelerator for KdAccelerator<P, I> {
    fn name(&self) -> &str {
        &self.name
    }

    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        self.tree.closest_hit(ray)
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        self.tree.any_hit(ray)
    }

    fn trace(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.tree.closest_hit(r);
        }
    }

    fn build_ms(&self) -> f64 {
        self.tree.build_ms
    }

    fn bytes(&self) -> usize {
        self.tree.bytes()
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        kd_stat_rows(&self.tree)
    }

    fn work_per_ray(&self, stream: &RayStream, _: Option<usize>) -> Option<crate::work::RayWork> {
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

/// A kd-tree traced in packets of `K::LANES` rays.
pub struct KdPacketAccelerator<P: Primitive, I: PacketIntersector<P>, K: Lanes> {
    pub tree: KdTree<P, I>,
    name: String,
    _lanes: PhantomData<K>,
}

impl<P: KdClip, I: PacketIntersector<P>, K: Lanes> KdPacketAccelerator<P, I, K> {
    pub fn build(prims: &[P], params: KdParams) -> Result<Self, GeometryError> {
        let tree = KdTree::build(prims, params)?;
        let name = AccelSpec::Kd(KdSpec {
            traversal: KdTraversal::Packet { lanes: K::LANES },
            test: I::TEST,
        })
        .to_string();
        Ok(KdPacketAccelerator {
            tree,
            name,
            _lanes: PhantomData,
        })
    }
}

impl<P: Primitive, I: PacketIntersector<P>, K: Lanes> Accelerator for KdPacketAccelerator<P, I, K> {
    fn name(&self) -> &str {
        &self.name
    }

    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        self.tree.closest_hit(ray)
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        self.tree.any_hit(ray)
    }

    /// Packets gathered straight from the caller's rays, in octant groups.
    fn trace(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        self.tree
            .trace_packets::<K>(&RayStream::of_rays(rays), None, hits);
    }

    fn trace_image(&self, rays: &[Ray], width: usize, hits: &mut [Option<Hit>]) {
        self.tree
            .trace_packets::<K>(&RayStream::of_rays(rays), Some(width), hits);
    }

    fn trace_stream(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut [Option<Hit>],
    ) {
        self.tree.trace_packets::<K>(stream, image_width, hits);
    }

    /// Hits by ray, stored at their SoA positions afterwards (timed).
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
        self.tree.build_ms
    }

    fn bytes(&self) -> usize {
        self.tree.bytes()
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        let mut rows = kd_stat_rows(&self.tree);
        rows.push(("lanes", K::LANES.to_string()));
        rows
    }

    fn work_per_ray(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
    ) -> Option<crate::work::RayWork> {
        let mut hits = vec![None; stream.len()];
        Some(
            self.tree
                .trace_packets_work::<K>(stream, image_width, &mut hits),
        )
    }

    fn work(&self, stream: &RayStream, image_width: Option<usize>) -> WorkSummary {
        let mut c = KdPacketCounters::default();
        let mut hits = vec![None; stream.len()];
        self.tree
            .trace_packets_counted::<K>(stream, image_width, &mut hits, &mut c);
        let n = stream.len().max(1) as f64;
        let per_ray = |v: u64| Figure::PerRay(v as f64 / n);
        let share = |lanes: u64, tests: u64| {
            Figure::Share(crate::count::lane_share(lanes, tests, K::LANES))
        };
        WorkSummary {
            figures: vec![
                ("lane nodes per ray", per_ray(c.step_lanes)),
                ("packet nodes per ray", per_ray(c.steps)),
                ("prim tests per ray", per_ray(c.prim_lanes)),
                (
                    "octant walks per packet",
                    Figure::PerRay(c.walks as f64 / (c.packets as f64).max(1.0)),
                ),
                ("step SIMD utilization", share(c.step_lanes, c.steps)),
                ("prim SIMD utilization", share(c.prim_lanes, c.prim_tests)),
            ],
        }
    }
}
