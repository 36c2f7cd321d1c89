//! A scene of objects as an accelerator ([`ObjectsAccelerator`]): a
//! top-level BVH over the scene's objects, each under the structure chosen
//! for it ([`crate::objects`]), traced one ray at a time or in packets
//! ([`crate::bvh::instance::PacketObject`]).

use super::Accelerator;
use super::spec::{AccelSpec, ObjectStructure, ObjectsSpec, ObjectsTraversal};
use crate::bvh::instance::{Instance, Object, PacketObject, TwoLevel};
use crate::bvh::wide::BlockTest;
use crate::bvh::{BuildParams, SignOrdered};
use crate::bvh::{DEFAULT_SINGLE_BELOW, DEFAULT_STREAM_RAYS};
use crate::geometry::Triangle;
use crate::objects::choose::{CostModel, ObjectsError, build_objects};
use crate::objects::{ObjectChoice, ObjectsBuild, PACKET_LANES, Partition, SceneObject};
use crate::packet::RayStream;
use crate::ray::{Hit, NO_INSTANCE, Ray};
use crate::scene::ObjectSpan;
use crate::simd::Lanes;
use crate::work::{Figure, RayWork, WorkBasis, WorkSummary};

/// A two-level scene over a scene's objects, its hits the scene's (ids in
/// the scene's order, no instance).
pub struct ObjectsAccelerator<I: BlockTest> {
    pub build: ObjectsBuild<I>,
    /// Whether rays that start inside a proven dielectric are traced
    /// against it alone.
    pub shortcut: bool,
    /// Whether the scene is instanced: hits keep their instance.
    instanced: bool,
    /// The batch kernels, for a name that traces packets or streams.
    batches: Option<Batches<I>>,
    name: String,
}

/// A scene of objects under its top level.
type Scene<I> = TwoLevel<SceneObject<I>>;
/// A packet kernel's closest-hit call: rays, one hit each, image width.
type TraceCall<I> = fn(&Scene<I>, &RayStream, &mut [Option<Hit>], Option<usize>);
/// A packet kernel's occlusion call: rays, one answer each, image width.
type OccludedCall<I> = fn(&Scene<I>, &RayStream, &mut [bool], Option<usize>);

/// The two-level scene's batch kernels (packets or streams) at one shape,
/// chosen when the accelerator is built: a batch makes one call through
/// them.
pub struct Batches<I: BlockTest> {
    pub traversal: ObjectsTraversal,
    /// Closest hits: [`TwoLevel::trace_packets`] or
    /// [`TwoLevel::trace_streams`] at that shape.
    pub trace: TraceCall<I>,
    /// Occlusion: [`TwoLevel::occluded_packets`] or
    /// [`TwoLevel::occluded_streams`].
    pub occluded: OccludedCall<I>,
}

impl<I: BlockTest> Batches<I> {
    /// Packets of `R` registers of `K`.
    pub fn packets<K: Lanes, const R: usize>() -> Self {
        Batches {
            traversal: ObjectsTraversal::Packet {
                rays: R * K::LANES,
                lanes: K::LANES,
            },
            trace: |s, rays, hits, w| s.trace_packets::<K, R>(rays, hits, w),
            occluded: |s, rays, occluded, w| s.occluded_packets::<K, R>(rays, occluded, w),
        }
    }

    /// Streams of [`DEFAULT_STREAM_RAYS`] rays, leaf tests `K::LANES` at a
    /// time, streams below [`DEFAULT_SINGLE_BELOW`] rays one ray at a time.
    pub fn streams<K: Lanes>() -> Self {
        const BELOW: usize = DEFAULT_SINGLE_BELOW as usize;
        Batches {
            traversal: ObjectsTraversal::Stream {
                rays: DEFAULT_STREAM_RAYS,
                lanes: K::LANES,
            },
            trace: |s, rays, hits, _| {
                s.trace_streams::<K>(rays.rays, hits, DEFAULT_STREAM_RAYS, BELOW)
            },
            occluded: |s, rays, occluded, _| {
                s.occluded_streams::<K>(rays.rays, occluded, DEFAULT_STREAM_RAYS, BELOW)
            },
        }
    }
}

/// One line of what was chosen for an object, and why: for `volley stats`.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    pub object: String,
    pub chosen: String,
    pub reason: String,
    /// The figures measured, as `(name, value)`.
    pub figures: Vec<(&'static str, String)>,
}

impl<I: BlockTest> ObjectsAccelerator<I> {
    /// Builds the scene `spec` names (its test must be `I`'s).
    ///
    /// `instances` places the objects of an instanced scene (empty: each
    /// object once, where it lies); its hits then name their instance.
    ///
    /// `batches` are the kernels of the traversal `spec` names, if it names
    /// packets or streams.
    pub fn build(
        tris: &[Triangle],
        spans: &[ObjectSpan],
        instances: &[Instance],
        spec: ObjectsSpec,
        batches: Option<Batches<I>>,
        params: BuildParams,
    ) -> Result<Self, ObjectsError> {
        assert_eq!(
            spec.traversal,
            batches
                .as_ref()
                .map_or(ObjectsTraversal::Scalar, |b| b.traversal),
            "the batch kernels of the named traversal"
        );
        let mut build = build_objects::<I>(
            tris,
            spans,
            instances,
            spec.forced,
            params,
            &CostModel::FITTED,
        )?;
        if batches.is_some() {
            let start = std::time::Instant::now();
            for (k, o) in build.scene.leaves.objects.iter_mut().enumerate() {
                o.keep_packet_tree(tris, params)
                    .map_err(|source| ObjectsError::Geometry {
                        object: format!("structure {k}'s tree for packets"),
                        source,
                    })?;
            }
            build.build_ms += start.elapsed().as_secs_f64() * 1e3;
        }
        let name = AccelSpec::Objects(ObjectsSpec {
            test: I::TEST,
            ..spec
        })
        .to_string();
        Ok(ObjectsAccelerator {
            instanced: !instances.is_empty(),
            batches,
            build,
            shortcut: spec.shortcut,
            name,
        })
    }

    /// The one structure of a scene held as one object (one object, or
    /// merged), traced without the top level: the same hits, since an
    /// identity instance is the object itself.
    #[inline]
    fn single(&self) -> Option<&SceneObject<I>> {
        match &self.build.scene.leaves.objects[..] {
            [o] if !self.instanced => Some(o),
            _ => None,
        }
    }

    /// A two-level hit as the scene names it: with its instance in an
    /// instanced scene, else with none (objects are the scene's own parts).
    #[inline(always)]
    fn scene_hit(&self, h: Hit) -> Hit {
        if self.instanced {
            h
        } else {
            Hit {
                instance: NO_INSTANCE,
                ..h
            }
        }
    }

    /// The steps and primitive tests of [`Accelerator::closest_hit`] on
    /// `ray`, along the path it takes (a shortcut tried and not taken, for
    /// a ray in a dielectric's box that does not start inside it, is not
    /// counted).
    fn ray_work(&self, ray: &Ray) -> (u64, u64) {
        if self.shortcut {
            for s in &self.build.shortcuts {
                if s.exit(ray).is_some() {
                    let (_, steps, prims) = s.object.trace_counted(ray);
                    return (steps, prims);
                }
            }
        }
        match self.single() {
            Some(o) => {
                let (_, steps, prims) = o.trace_counted(ray);
                (steps, prims)
            }
            None => {
                let (_, top, steps, prims) = self.build.scene.closest_hit_work::<SignOrdered>(ray);
                (top.nodes + steps, prims)
            }
        }
    }

    /// Closest hits of `stream` by the packet kernels `p`. Rays that start
    /// inside a proven dielectric take the shortcut, and the others are
    /// traced in packets: as the stream holds them (image tiles for an
    /// image) when no ray took it, else gathered into a list of their own
    /// (nothing is copied when every ray or none takes it).
    fn trace_packets(
        &self,
        p: &Batches<I>,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut [Option<Hit>],
    ) {
        assert_eq!(stream.len(), hits.len(), "one hit per ray");
        if self.shortcut && !self.build.shortcuts.is_empty() {
            // The rays that take the shortcut, in order.
            let mut taken = Vec::new();
            for (k, r) in stream.rays.iter().enumerate() {
                if let Some(h) = self.shortcut_hit(r) {
                    hits[k] = Some(h);
                    taken.push(k);
                }
            }
            if !taken.is_empty() {
                let mut next = taken.iter().copied().peekable();
                let mut at = Vec::with_capacity(stream.len() - taken.len());
                for k in 0..stream.len() {
                    if next.next_if_eq(&k).is_none() {
                        at.push(k);
                    }
                }
                let rest: Vec<Ray> = at.iter().map(|&k| stream.rays[k]).collect();
                let mut traced = vec![None; rest.len()];
                (p.trace)(
                    &self.build.scene,
                    &RayStream::of_rays(&rest),
                    &mut traced,
                    None,
                );
                for (k, h) in at.into_iter().zip(traced) {
                    hits[k] = h;
                }
                self.name_hits(hits);
                return;
            }
        }
        (p.trace)(&self.build.scene, stream, hits, image_width);
        self.name_hits(hits);
    }

    /// Two-level hits as the scene names them ([`ObjectsAccelerator::scene_hit`]).
    fn name_hits(&self, hits: &mut [Option<Hit>]) {
        if !self.instanced {
            for h in hits.iter_mut().flatten() {
                *h = self.scene_hit(*h);
            }
        }
    }

    /// The exit of `ray` from a proven dielectric it starts inside, when
    /// the shortcut is on.
    #[inline]
    fn shortcut_hit(&self, ray: &Ray) -> Option<Hit> {
        if !self.shortcut {
            return None;
        }
        self.build.shortcuts.iter().find_map(|s| s.exit(ray))
    }
}

/// What was chosen for each object, and for the scene as a whole.
fn decisions<I: BlockTest>(b: &ObjectsBuild<I>) -> Vec<Decision> {
    let mut out: Vec<Decision> = b.choices.iter().map(decision).collect();
    for (name, proof) in &b.dielectrics {
        if let Some(d) = out.iter_mut().find(|d| d.object == *name) {
            let text = match proof {
                Ok(how) => format!("taken: {how}"),
                Err(why) => format!("refused: {why}"),
            };
            d.figures.insert(0, ("dielectric shortcut", text));
        }
    }
    if let (Some(whole), Some(split), Some(merged)) = (&b.merged, b.split_ns, b.merged_ns) {
        let mut d = decision(whole);
        d.reason = match b.partition {
            Partition::Merged => format!(
                "the objects are merged: one structure over the scene, {merged:.1} ns per ray, against {split:.1} ns kept apart; {}",
                d.reason
            ),
            _ => format!(
                "not used: kept apart the objects cost {split:.1} ns per ray, one structure over the scene {merged:.1}; {}",
                d.reason
            ),
        };
        out.push(d);
    }
    out
}

fn decision(c: &ObjectChoice) -> Decision {
    let mut figures = vec![
        ("triangles", c.primitives.to_string()),
        ("empty cells", format!("{:.3}", c.empty_cells)),
        ("densest cell", c.densest_cell.to_string()),
        ("cells per triangle", format!("{:.2}", c.cells_per_triangle)),
        ("bvh2 SAH cost", format!("{:.1}", c.sah_cost)),
        ("sample rays", c.samples.to_string()),
    ];
    for k in &c.candidates {
        let text = match &k.left_out {
            Some(why) => format!("left out: {why}"),
            None => format!(
                "{:.1} ns per ray ({:.1} nodes, {:.1} grids, {:.1} cells, {:.1} triangles; built in {:.1} ms, {} bytes)",
                k.estimate_ns, k.work[0], k.work[1], k.work[2], k.work[3], k.build_ms, k.bytes
            ),
        };
        figures.push((k.structure.name(), text));
    }
    Decision {
        object: c.name.clone(),
        chosen: c.chosen.to_string(),
        reason: c.reason.clone(),
        figures,
    }
}

impl<I: BlockTest> Accelerator for ObjectsAccelerator<I> {
    fn name(&self) -> &str {
        &self.name
    }

    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        if let Some(h) = self.shortcut_hit(ray) {
            return Some(self.scene_hit(h));
        }
        match self.single() {
            Some(o) => o.trace::<false>(ray),
            None => self.build.scene.closest_hit::<SignOrdered>(ray),
        }
        .map(|h| self.scene_hit(h))
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        self.shortcut_hit(ray).is_some()
            || match self.single() {
                Some(o) => o.trace::<true>(ray).is_some(),
                None => self.build.scene.any_hit::<SignOrdered>(ray),
            }
    }

    fn trace(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        if let Some(p) = &self.batches {
            return self.trace_packets(p, &RayStream::of_rays(rays), None, hits);
        }
        let shortcuts = self.shortcut && !self.build.shortcuts.is_empty();
        match self.single() {
            // One structure: its kernel, matched once per batch.
            Some(o) if shortcuts => o.trace_batch(rays, hits, |r| self.shortcut_hit(r)),
            Some(o) => o.trace_batch(rays, hits, |_| None),
            None => {
                for (r, h) in rays.iter().zip(hits.iter_mut()) {
                    *h = self.closest_hit(r);
                }
            }
        }
    }

    fn trace_image(&self, rays: &[Ray], width: usize, hits: &mut [Option<Hit>]) {
        match &self.batches {
            Some(p) => self.trace_packets(p, &RayStream::of_rays(rays), Some(width), hits),
            None => self.trace(rays, hits),
        }
    }

    fn trace_stream(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut [Option<Hit>],
    ) {
        match (&self.batches, image_width) {
            (Some(p), _) => self.trace_packets(p, stream, image_width, hits),
            (None, Some(w)) => self.trace_image(stream.rays, w, hits),
            (None, None) => self.trace(stream.rays, hits),
        }
    }

    /// Packets trace any-hit packets through every object: a ray inside a
    /// proven dielectric meets its exit, or nothing, either way.
    fn occluded_stream(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        occluded: &mut [bool],
    ) {
        match &self.batches {
            Some(p) => (p.occluded)(&self.build.scene, stream, occluded, image_width),
            None => {
                for (o, r) in occluded.iter_mut().zip(stream.rays) {
                    *o = self.any_hit(r);
                }
            }
        }
    }

    /// Every candidate's build, the sampling and the top level.
    fn build_ms(&self) -> f64 {
        self.build.build_ms
    }

    fn decisions(&self) -> Vec<Decision> {
        decisions(&self.build)
    }

    /// Steps are nodes: the top level's, the objects' tree nodes, and a
    /// grid object's cells.
    /// Each ray's nodes and primitive tests along its one-ray path, also
    /// for a name that traces packets or streams: which lanes a packet
    /// carried idle is not counted.
    fn work_per_ray(&self, stream: &RayStream, _: Option<usize>) -> Option<RayWork> {
        let mut work = RayWork::zeros(stream.len(), "nodes", WorkBasis::Ray, false);
        for (k, r) in stream.rays.iter().enumerate() {
            let (steps, prims) = self.ray_work(r);
            work.steps[k] = steps as f32;
            work.prims[k] = prims as f32;
        }
        Some(work)
    }

    /// As [`Accelerator::work_per_ray`]: the one-ray path's work.
    fn work(&self, stream: &RayStream, _: Option<usize>) -> WorkSummary {
        let (steps, prims) = stream
            .rays
            .iter()
            .map(|r| self.ray_work(r))
            .fold((0, 0), |(s, p), (a, b)| (s + a, p + b));
        let n = stream.len().max(1) as f64;
        WorkSummary {
            figures: vec![
                ("nodes per ray", Figure::PerRay(steps as f64 / n)),
                ("prim tests per ray", Figure::PerRay(prims as f64 / n)),
            ],
        }
    }

    fn bytes(&self) -> usize {
        let s = &self.build.scene;
        std::mem::size_of_val(&s.nodes[..])
            + std::mem::size_of_val(&s.wide[..])
            + s.leaves
                .objects
                .iter()
                .chain(self.build.shortcuts.iter().map(|c| &c.object))
                .map(|o| o.bytes())
                .sum::<usize>()
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        let b = &self.build;
        let objects = &b.scene.leaves.objects;
        let mut chosen: Vec<(ObjectStructure, usize)> = Vec::new();
        for o in objects {
            let s = o.accel.structure();
            match chosen.iter_mut().find(|(k, _)| *k == s) {
                Some((_, n)) => *n += 1,
                None => chosen.push((s, 1)),
            }
        }
        let left_out = b
            .choices
            .iter()
            .filter(|c| {
                c.candidates
                    .iter()
                    .any(|k| k.structure == ObjectStructure::Nested && k.left_out.is_some())
            })
            .count();
        let mut rows = vec![
            ("scene objects", b.choices.len().to_string()),
            (
                "partition",
                match b.partition {
                    Partition::Single => "one object",
                    Partition::Split => "objects apart",
                    Partition::Merged => "merged into one",
                    Partition::Instanced => "instanced",
                }
                .to_string(),
            ),
            ("structures", objects.len().to_string()),
            (
                "chosen",
                chosen
                    .iter()
                    .map(|(s, n)| format!("{s} ×{n}"))
                    .collect::<Vec<_>>()
                    .join(", "),
            ),
            ("nested left out", format!("{left_out} objects")),
            ("instances", b.scene.instances().to_string()),
            ("top nodes", b.scene.nodes.len().to_string()),
            ("top wide nodes", b.scene.wide.len().to_string()),
            (
                "traversal",
                match self.batches.as_ref().map(|b| b.traversal) {
                    None | Some(ObjectsTraversal::Scalar) => "one ray at a time".to_string(),
                    Some(t) => format!(
                        "{}; {} of {} structures trace chunks that {} or more lanes enter by a binary tree's packets ({} kept beside another tree), the others each lane alone",
                        match t {
                            ObjectsTraversal::Stream { rays, lanes } =>
                                format!("streams of {rays} rays, leaves {lanes} rays at a time"),
                            ObjectsTraversal::Packet { rays, lanes } =>
                                format!("packets of {rays} rays in registers of {lanes}"),
                            ObjectsTraversal::Scalar => unreachable!(),
                        },
                        objects
                            .iter()
                            .filter(|o| o.packet_lanes() != u32::MAX)
                            .count(),
                        objects.len(),
                        PACKET_LANES,
                        objects.iter().filter(|o| o.packet_tree.is_some()).count(),
                    ),
                },
            ),
        ];
        rows.push((
            "dielectric shortcuts",
            if b.dielectrics.is_empty() {
                "no object is marked as a dielectric".to_string()
            } else {
                format!(
                    "{} of {} dielectrics{}",
                    b.shortcuts.len(),
                    b.dielectrics.len(),
                    if self.shortcut { "" } else { " (off: full)" }
                )
            },
        ));
        if let (Some(split), Some(merged)) = (b.split_ns, b.merged_ns) {
            rows.push(("apart ns/ray", format!("{split:.1}")));
            rows.push(("merged ns/ray", format!("{merged:.1}")));
        }
        rows.push(("bytes", self.bytes().to_string()));
        rows.push(("build ms", format!("{:.1}", b.build_ms)));
        rows
    }
}
