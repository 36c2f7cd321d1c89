//! Accelerators behind one object-safe interface, and their stable names.
//!
//! Kernels are generic (primitive, intersector, child order are type
//! parameters), so each named accelerator is its own monomorphized code. This
//! module is the single place that maps a runtime name to one of them; a
//! dynamic call happens once per batch of rays ([`Accelerator::trace`]), never
//! per node or per primitive.
//!
//! Names: `bvh2-{builder}-{order}-{traversal}-{test}`, for example
//! `bvh2-sah-sign-scalar-wt` or `bvh2-sah-sign-packet256x16-wt`, with
//! builder `mid` | `sah`; order `left` | `sign` | `rsign` | `dist` (scalar
//! only); traversal `scalar`, `packet{4,8,16}` (one SIMD register of that many
//! lanes, hybrid fallback to scalar at the default threshold, or `h{T}` for
//! threshold T), `packet{rays}x{lanes}` (large coherent packets); and test `wt`
//! (watertight) | `mt` (Möller–Trumbore) for triangles or `sphere` for
//! spheres. A name without the test suffix means `wt` (or `sphere`).

use crate::bvh::{
    BuildParams, Builder, Bvh, ChildOrder, DistanceOrdered, LeftFirst, PacketOptions, PacketOrder,
    ReversedSign, SignOrdered, order::ORDER_NAMES,
};
use crate::geometry::{
    GeometryError, Intersector, MollerTrumbore, PacketIntersector, Primitive, Sphere,
    SphereIntersector, Watertight,
};
use crate::hits::HitColumns;
use crate::packet::RayStream;
use crate::ray::{Hit, Ray};
use crate::scene::{CameraBasis, Geometry, Scene};
use crate::simd::Lanes;
use rayon::prelude::*;
use std::marker::PhantomData;
use wide::{f32x4, f32x8, f32x16};

/// A built acceleration structure that answers ray queries.
pub trait Accelerator: Send + Sync {
    /// The stable name (see the module docs).
    fn name(&self) -> &str;
    fn closest_hit(&self, ray: &Ray) -> Option<Hit>;
    fn any_hit(&self, ray: &Ray) -> bool;
    /// Closest hits for a batch of rays, on the calling thread.
    fn trace(&self, rays: &[Ray], hits: &mut [Option<Hit>]);
    fn build_ms(&self) -> f64;
    fn bytes(&self) -> usize;
    /// Structure statistics as `(name, value)` rows, for `volley stats`.
    fn stats(&self) -> Vec<(&'static str, String)>;

    /// Work per ray on a stream: `(name, value)` rows such as nodes per ray
    /// and, for packets, the share of active lanes per box and primitive
    /// test (SIMD utilization). Traces the rays once, with counters on.
    fn work(
        &self,
        _stream: &RayStream,
        _image_width: Option<usize>,
    ) -> Vec<(&'static str, String)> {
        Vec::new()
    }

    /// The work of tracing `stream` (an image of `image_width` when given)
    /// for each ray, as this accelerator's fast path traces it, with
    /// counters on ([`crate::work`]). `None` for accelerators that do not
    /// count their work (the comparison rows).
    fn work_per_ray(
        &self,
        _stream: &RayStream,
        _image_width: Option<usize>,
    ) -> Option<crate::work::RayWork> {
        None
    }

    /// Closest hits for rays that form a row-major image `width` pixels
    /// wide (primary rays), so packet accelerators can trace image tiles.
    /// Others trace the list as it is.
    fn trace_image(&self, rays: &[Ray], _width: usize, hits: &mut [Option<Hit>]) {
        self.trace(rays, hits)
    }

    /// Closest hits for a stream (rays with their SoA form, made before
    /// tracing), an image of `image_width` when given. Packet accelerators
    /// read the SoA form; the others trace the rays.
    fn trace_stream(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut [Option<Hit>],
    ) {
        match image_width {
            Some(w) => self.trace_image(stream.rays, w, hits),
            None => self.trace(stream.rays, hits),
        }
    }

    /// Closest hits for a stream into SoA hit columns, each at its ray's SoA
    /// position ([`crate::hits`]): the output a packet API gives, and the
    /// report's kernel-only column. Packet accelerators store each chunk's hits with
    /// vector stores; the others trace blocks of rays with
    /// [`Accelerator::trace`] and store each hit at its position.
    fn trace_stream_soa(
        &self,
        stream: &RayStream,
        _image_width: Option<usize>,
        hits: &mut HitColumns<'_>,
    ) {
        const BLOCK: usize = 64;
        let mut buf = [None; BLOCK];
        for (b, rays) in stream.rays.chunks(BLOCK).enumerate() {
            let out = &mut buf[..rays.len()];
            self.trace(rays, out);
            for (k, h) in out.iter().enumerate() {
                hits.set(stream.position(b * BLOCK + k), *h);
            }
        }
    }

    /// Closest hits of the primary rays of `camera` (its image's rows from
    /// `first_row` on, as many whole rows as `hits` holds), in ray order
    /// (`(y - first_row) · width + x`): the same hits as tracing
    /// [`CameraBasis::rays`] with [`Accelerator::trace_image`]. BVH packet
    /// accelerators make each chunk's rays in registers from the camera
    /// basis and never store a ray; the others make one band of
    /// [`IMAGE_BAND_ROWS`] rows of rays at a time, in a buffer the thread
    /// reuses.
    fn trace_camera(&self, camera: &CameraBasis, first_row: u32, hits: &mut [Option<Hit>]) {
        let w = camera.width as usize;
        assert!(
            w > 0 && hits.len().is_multiple_of(w),
            "whole rows of the camera's image"
        );
        thread_local! {
            static BAND: std::cell::Cell<Vec<Ray>> = const { std::cell::Cell::new(Vec::new()) };
        }
        let mut band = BAND.take();
        for (b, out) in hits.chunks_mut(w * IMAGE_BAND_ROWS).enumerate() {
            let y0 = first_row + (b * IMAGE_BAND_ROWS) as u32;
            band.clear();
            band.extend((0..out.len()).map(|i| camera.ray((i % w) as u32, y0 + (i / w) as u32)));
            self.trace_image(&band, w, out);
        }
        BAND.set(band);
    }

    /// [`Accelerator::trace_camera`] for the camera's whole image, over the
    /// current rayon pool in bands of [`IMAGE_BAND_ROWS`] rows: the same
    /// hits whatever the thread count.
    fn trace_camera_parallel(&self, camera: &CameraBasis, hits: &mut [Option<Hit>]) {
        let w = camera.width as usize;
        hits.par_chunks_mut((w * IMAGE_BAND_ROWS).max(1))
            .enumerate()
            .for_each(|(b, h)| self.trace_camera(camera, (b * IMAGE_BAND_ROWS) as u32, h));
    }

    /// Whether [`Accelerator::trace_stream_soa`] is a kernel of its own that
    /// reads prepared SoA columns and writes SoA hits, so that its
    /// kernel-only figure differs from the user's call
    /// ([`Accelerator::trace`]); for the others the two are the same work.
    fn has_soa_kernel(&self) -> bool {
        false
    }

    /// Occlusion for a stream: `occluded[i]` is whether ray `i` hits
    /// anything in its interval ([`Accelerator::any_hit`] per ray; packet
    /// accelerators trace any-hit packets).
    fn occluded_stream(
        &self,
        stream: &RayStream,
        _image_width: Option<usize>,
        occluded: &mut [bool],
    ) {
        for (o, r) in occluded.iter_mut().zip(stream.rays) {
            *o = self.any_hit(r);
        }
    }

    /// [`Accelerator::trace_stream`] split over the current rayon pool:
    /// bands of [`IMAGE_BAND_ROWS`] rows for an image, else chunks of `chunk`
    /// rays. The hits do not depend on the thread count. For the rays as the
    /// caller holds them, pass [`RayStream::of_rays`]: nothing of the size
    /// of the ray list is made.
    fn trace_parallel(
        &self,
        stream: &RayStream,
        hits: &mut [Option<Hit>],
        chunk: usize,
        image_width: Option<usize>,
    ) {
        let (step, width) = parallel_step(stream, chunk, image_width);
        hits.par_chunks_mut(step).enumerate().for_each(|(i, h)| {
            let start = i * step;
            self.trace_stream(&stream.slice(start, start + h.len()), width, h)
        });
    }

    /// [`Accelerator::trace_stream_soa`] split over the current rayon pool,
    /// in the work items of [`Accelerator::trace_parallel`] (a stream sliced
    /// at a work item's start has its SoA positions shifted by the same
    /// amount, so each item writes its own range of the columns).
    fn trace_parallel_soa(
        &self,
        stream: &RayStream,
        hits: HitColumns<'_>,
        chunk: usize,
        image_width: Option<usize>,
    ) {
        let (step, width) = parallel_step(stream, chunk, image_width);
        let (hits, _) = hits.split_at(stream.len());
        hits.chunks(step)
            .into_par_iter()
            .enumerate()
            .for_each(|(i, mut h)| {
                let start = i * step;
                self.trace_stream_soa(&stream.slice(start, start + h.len()), width, &mut h)
            });
    }
}

/// Rays per parallel work item and the image width the items keep: bands
/// of [`IMAGE_BAND_ROWS`] rows for an image, else chunks of `chunk` rays.
pub(crate) fn parallel_step(
    stream: &RayStream,
    chunk: usize,
    image_width: Option<usize>,
) -> (usize, Option<usize>) {
    match image_width {
        Some(w) if w > 0 && stream.len().is_multiple_of(w) => (w * IMAGE_BAND_ROWS, Some(w)),
        _ => (chunk.max(1), None),
    }
}

pub use crate::packet::IMAGE_BAND_ROWS;

/// The hybrid threshold of a single-register packet when the name gives
/// none: 0, no fallback. Embree drops to single rays early (at 3 of 4, 5–7 of
/// 8, 14 of 16 active lanes), but measured here on AVX-512, where a 16-lane
/// box or triangle test costs about what one scalar test costs, the fallback
/// never paid: on the six protocol and default scenes' bounce rays
/// `packet16h0` beat `packet16h2` and the scalar BVH every time (for example
/// kitchen bounce 3.10 against 2.68 and 1.50 Mrays/s; `volley report --scene
/// all`). The `packet{4,8,16}h{T}` names keep the fallback measurable.
pub const fn default_hybrid_threshold(_lanes: usize) -> u32 {
    0
}

/// A BVH traced with packets of `N` chunks of `L` lanes, child order `O`.
pub struct BvhPacketAccelerator<
    P: Primitive,
    I: PacketIntersector<P>,
    O: PacketOrder,
    L: Lanes,
    const N: usize,
> {
    pub bvh: Bvh<P, I>,
    name: String,
    /// The hybrid threshold (single-register packets) and packed leaves
    /// (packets of several chunks).
    pub options: PacketOptions,
    _order: PhantomData<(O, L)>,
}

impl<P: Primitive, I: PacketIntersector<P>, O: PacketOrder, L: Lanes, const N: usize>
    BvhPacketAccelerator<P, I, O, L, N>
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
        Self::build_with(prims, params.for_packed_leaves(), None, N > 1)
    }

    fn build_with(
        prims: &[P],
        params: BuildParams,
        hybrid_threshold: Option<u32>,
        packed_leaves: bool,
    ) -> Result<Self, GeometryError> {
        let bvh = Bvh::build(prims, params)?;
        let rays = N * L::LANES;
        let (shape, threshold) = if N == 1 {
            let t = hybrid_threshold.unwrap_or(default_hybrid_threshold(L::LANES));
            let h = if hybrid_threshold.is_some() {
                format!("h{t}")
            } else {
                String::new()
            };
            (format!("packet{rays}{h}"), t)
        } else {
            let p = if packed_leaves { "p" } else { "" };
            (format!("packet{rays}x{}{p}", L::LANES), 0)
        };
        let name = format!(
            "bvh2-{}-{}-{shape}-{}",
            params.builder.name(),
            O::NAME,
            I::NAME
        );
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

impl<P: Primitive, I: PacketIntersector<P>, O: PacketOrder, L: Lanes, const N: usize> Accelerator
    for BvhPacketAccelerator<P, I, O, L, N>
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
            .trace_packets::<L, O, N>(stream, hits, image_width, self.options);
    }

    fn trace_stream_soa(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        hits: &mut HitColumns<'_>,
    ) {
        self.bvh
            .trace_packets_soa::<L, O, N>(stream, hits, image_width, self.options);
    }

    fn has_soa_kernel(&self) -> bool {
        true
    }

    fn trace_camera(&self, camera: &CameraBasis, first_row: u32, hits: &mut [Option<Hit>]) {
        self.bvh
            .trace_camera::<L, O, N>(camera, first_row, hits, self.options);
    }

    fn occluded_stream(
        &self,
        stream: &RayStream,
        image_width: Option<usize>,
        occluded: &mut [bool],
    ) {
        self.bvh
            .occluded_packets::<L, O, N>(stream, occluded, image_width);
    }

    fn build_ms(&self) -> f64 {
        self.bvh.build_ms
    }

    fn bytes(&self) -> usize {
        self.bvh.bytes()
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        let mut rows = bvh_stat_rows(&self.bvh);
        rows.push(("packet rays", (N * L::LANES).to_string()));
        rows.push(("lanes", L::LANES.to_string()));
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
        let mut c = crate::bvh::PacketCounters::per_ray(stream.len(), L::LANES);
        let mut hits = vec![None; stream.len()];
        self.bvh.trace_packets_counted::<L, O, N>(
            stream,
            &mut hits,
            image_width,
            self.options,
            &mut c,
        );
        c.take_work()
    }

    fn work(&self, stream: &RayStream, image_width: Option<usize>) -> Vec<(&'static str, String)> {
        let mut c = crate::bvh::PacketCounters::default();
        let mut hits = vec![None; stream.len()];
        self.bvh.trace_packets_counted::<L, O, N>(
            stream,
            &mut hits,
            image_width,
            self.options,
            &mut c,
        );
        let n = stream.len().max(1) as f64;
        let lanes = L::LANES as f64;
        vec![
            ("packet nodes per ray", format!("{:.2}", c.nodes as f64 / n)),
            (
                "box tests per ray",
                format!("{:.2}", c.box_tests as f64 * lanes / n),
            ),
            (
                "prim tests per ray",
                format!("{:.2}", c.prim_tests as f64 * lanes / n),
            ),
            (
                "box SIMD utilization",
                format!("{:.1}%", 100.0 * c.box_utilization(L::LANES)),
            ),
            (
                "box lanes that hit",
                format!("{:.1}%", 100.0 * c.box_hit_share(L::LANES)),
            ),
            (
                "prim SIMD utilization",
                format!("{:.1}%", 100.0 * c.prim_utilization(L::LANES)),
            ),
            (
                "lanes to scalar",
                format!("{:.2}%", 100.0 * c.scalar_lanes as f64 / n),
            ),
        ]
    }
}

fn bvh_stat_rows<P: Primitive, I: Intersector<P>>(bvh: &Bvh<P, I>) -> Vec<(&'static str, String)> {
    let s = bvh.stats();
    vec![
        ("builder", s.builder.to_string()),
        ("primitives", s.primitives.to_string()),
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
        let name = format!(
            "bvh2-{}-{}-scalar-{}",
            params.builder.name(),
            O::NAME,
            I::NAME
        );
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
        use crate::work::{RayWork, WorkBasis};
        let mut work = RayWork::zeros(stream.len(), "nodes", WorkBasis::Ray, false);
        for (k, r) in stream.rays.iter().enumerate() {
            let mut c = crate::bvh::TraversalCounters::default();
            self.bvh.closest_hit_counted::<O>(r, &mut c);
            work.steps[k] = c.nodes as f32;
            work.prims[k] = c.prims as f32;
        }
        Some(work)
    }

    fn work(&self, stream: &RayStream, _: Option<usize>) -> Vec<(&'static str, String)> {
        let mut c = crate::bvh::TraversalCounters::default();
        for r in stream.rays {
            self.bvh.closest_hit_counted::<O>(r, &mut c);
        }
        let n = stream.len().max(1) as f64;
        vec![
            ("nodes per ray", format!("{:.1}", c.nodes as f64 / n)),
            ("boxes per ray", format!("{:.1}", c.boxes as f64 / n)),
            ("prims per ray", format!("{:.1}", c.prims as f64 / n)),
        ]
    }
}

/// How an accelerator traverses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Traversal {
    Scalar,
    /// One register of `lanes` lanes, hybrid threshold (`None`: default).
    Packet {
        lanes: usize,
        threshold: Option<u32>,
    },
    /// `rays` rays in chunks of `lanes` lanes; `packed`: leaves test the
    /// chunks' active lanes packed into full registers, on a tree built for
    /// it ([`BuildParams::for_packed_leaves`]).
    LargePacket {
        rays: usize,
        lanes: usize,
        packed: bool,
    },
}

/// The packet shapes volley builds: `(name, traversal)`.
pub const PACKET_SHAPES: [(&str, Traversal); 12] = [
    (
        "packet4",
        Traversal::Packet {
            lanes: 4,
            threshold: None,
        },
    ),
    (
        "packet8",
        Traversal::Packet {
            lanes: 8,
            threshold: None,
        },
    ),
    (
        "packet16",
        Traversal::Packet {
            lanes: 16,
            threshold: None,
        },
    ),
    (
        "packet16h2",
        Traversal::Packet {
            lanes: 16,
            threshold: Some(2),
        },
    ),
    (
        "packet16h6",
        Traversal::Packet {
            lanes: 16,
            threshold: Some(6),
        },
    ),
    (
        "packet16h14",
        Traversal::Packet {
            lanes: 16,
            threshold: Some(14),
        },
    ),
    (
        "packet64x4",
        Traversal::LargePacket {
            rays: 64,
            lanes: 4,
            packed: false,
        },
    ),
    (
        "packet64x8",
        Traversal::LargePacket {
            rays: 64,
            lanes: 8,
            packed: false,
        },
    ),
    (
        "packet256x8",
        Traversal::LargePacket {
            rays: 256,
            lanes: 8,
            packed: false,
        },
    ),
    (
        "packet256x8p",
        Traversal::LargePacket {
            rays: 256,
            lanes: 8,
            packed: true,
        },
    ),
    (
        "packet256x16",
        Traversal::LargePacket {
            rays: 256,
            lanes: 16,
            packed: false,
        },
    ),
    (
        "packet256x16p",
        Traversal::LargePacket {
            rays: 256,
            lanes: 16,
            packed: true,
        },
    ),
];

/// A parsed accelerator name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AccelSpec {
    pub builder: Builder,
    pub order: &'static str,
    pub traversal: Traversal,
    /// `"wt"`, `"mt"` or `"sphere"`.
    pub test: &'static str,
}

/// Why an accelerator could not be made.
#[derive(Debug, thiserror::Error)]
pub enum AccelError {
    #[error(
        "unknown accelerator '{name}'; closest valid names: {} (`volley report --list` prints all)",
        closest_names(name, valid).join(", ")
    )]
    Unknown { name: String, valid: Vec<String> },
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// A comparison library (Embree) failed to build the named structure.
    #[error("{name}: {reason}")]
    Comparison { name: String, reason: String },
}

/// The (at most three) valid names sharing the longest prefix with `name`,
/// ties broken by the fewest edits.
fn closest_names<'a>(name: &str, valid: &'a [String]) -> Vec<&'a str> {
    let shared = |v: &str| {
        name.bytes()
            .zip(v.bytes())
            .take_while(|(a, b)| a == b)
            .count()
    };
    let mut ranked: Vec<&str> = valid.iter().map(String::as_str).collect();
    // The longest shared prefix first, then the fewest edits.
    ranked.sort_by_cached_key(|v| (std::cmp::Reverse(shared(v)), edit_distance(name, v)));
    ranked.truncate(3);
    ranked
}

/// Levenshtein distance between `a` and `b` (insertions, deletions and
/// substitutions of bytes).
fn edit_distance(a: &str, b: &str) -> usize {
    let b = b.as_bytes();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.bytes().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitute = diagonal + usize::from(ca != cb);
            diagonal = row[j + 1];
            row[j + 1] = substitute.min(row[j] + 1).min(diagonal + 1);
        }
    }
    row[b.len()]
}

fn tests_for(kind: &str) -> &'static [&'static str] {
    if kind == Sphere::KIND {
        &["sphere"]
    } else {
        &["wt", "mt"]
    }
}

/// Every accelerator name valid for a scene of the given primitive kind:
/// scalar BVHs in every order, packet BVHs (orders left, sign, rsign), then
/// the uniform grids (see [`crate::grid`]).
pub fn accelerator_names(kind: &str) -> Vec<String> {
    let mut names = Vec::new();
    for b in Builder::ALL {
        for o in ORDER_NAMES {
            for t in tests_for(kind) {
                names.push(format!("bvh2-{}-{o}-scalar-{t}", b.name()));
            }
        }
    }
    for b in Builder::ALL {
        for o in PACKET_ORDER_NAMES {
            for (shape, _) in PACKET_SHAPES {
                for t in tests_for(kind) {
                    names.push(format!("bvh2-{}-{o}-{shape}-{t}", b.name()));
                }
            }
        }
    }
    names.extend(crate::grid::grid_accelerator_names(kind));
    names
}

/// The child orders packets support (distance order needs per-ray child
/// distances, which packet traversal does not compute).
pub const PACKET_ORDER_NAMES: [&str; 3] = ["left", "sign", "rsign"];

/// Parses a name for a scene of primitive kind `kind` ("tri" or "sphere").
pub fn parse_accelerator(name: &str, kind: &str) -> Result<AccelSpec, AccelError> {
    let unknown = || AccelError::Unknown {
        name: name.to_string(),
        valid: accelerator_names(kind),
    };
    let parts: Vec<&str> = name.split('-').collect();
    let default_test = if kind == Sphere::KIND { "sphere" } else { "wt" };
    let (builder, order, shape, test) = match parts.as_slice() {
        ["bvh2", b, o, shape, t] => (*b, *o, *shape, *t),
        ["bvh2", b, o, shape] => (*b, *o, *shape, default_test),
        _ => return Err(unknown()),
    };
    let builder = Builder::from_name(builder).ok_or_else(unknown)?;
    let traversal = if shape == "scalar" {
        Traversal::Scalar
    } else if let Some(t) = PACKET_SHAPES
        .iter()
        .find(|(n, _)| *n == shape)
        .map(|(_, t)| *t)
    {
        t
    } else {
        // Any hybrid threshold: `packet{4,8,16}h{T}`.
        let (lanes, threshold) = shape
            .strip_prefix("packet")
            .and_then(|r| r.split_once('h'))
            .ok_or_else(unknown)?;
        let lanes: usize = lanes.parse().map_err(|_| unknown())?;
        let threshold: u32 = threshold.parse().map_err(|_| unknown())?;
        if ![4, 8, 16].contains(&lanes) || threshold > lanes as u32 {
            return Err(unknown());
        }
        Traversal::Packet {
            lanes,
            threshold: Some(threshold),
        }
    };
    let valid_orders: &[&'static str] = if traversal == Traversal::Scalar {
        &ORDER_NAMES
    } else {
        &PACKET_ORDER_NAMES
    };
    let order = valid_orders
        .iter()
        .copied()
        .find(|&n| n == order)
        .ok_or_else(unknown)?;
    let test = tests_for(kind)
        .iter()
        .copied()
        .find(|&t| t == test)
        .ok_or_else(unknown)?;
    Ok(AccelSpec {
        builder,
        order,
        traversal,
        test,
    })
}

fn with_order<P: Primitive, I: PacketIntersector<P>>(
    prims: &[P],
    params: BuildParams,
    order: &str,
) -> Result<Box<dyn Accelerator>, GeometryError> {
    Ok(match order {
        "left" => Box::new(BvhAccelerator::<P, I, LeftFirst>::build(prims, params)?),
        "sign" => Box::new(BvhAccelerator::<P, I, SignOrdered>::build(prims, params)?),
        "rsign" => Box::new(BvhAccelerator::<P, I, ReversedSign>::build(prims, params)?),
        "dist" => Box::new(BvhAccelerator::<P, I, DistanceOrdered>::build(
            prims, params,
        )?),
        _ => unreachable!("order names are validated by parse_accelerator"),
    })
}

fn packet_shape<P: Primitive, I: PacketIntersector<P>, O: PacketOrder>(
    prims: &[P],
    params: BuildParams,
    traversal: Traversal,
) -> Result<Box<dyn Accelerator>, GeometryError> {
    fn b<P: Primitive, I: PacketIntersector<P>, O: PacketOrder, L: Lanes, const N: usize>(
        prims: &[P],
        params: BuildParams,
        threshold: Option<u32>,
    ) -> Result<Box<dyn Accelerator>, GeometryError> {
        Ok(Box::new(BvhPacketAccelerator::<P, I, O, L, N>::build(
            prims, params, threshold,
        )?))
    }
    fn large<P: Primitive, I: PacketIntersector<P>, O: PacketOrder, L: Lanes, const N: usize>(
        prims: &[P],
        params: BuildParams,
        packed: bool,
    ) -> Result<Box<dyn Accelerator>, GeometryError> {
        Ok(Box::new(if packed {
            BvhPacketAccelerator::<P, I, O, L, N>::build_packed_leaves(prims, params)?
        } else {
            BvhPacketAccelerator::<P, I, O, L, N>::build(prims, params, None)?
        }))
    }
    match traversal {
        Traversal::Packet {
            lanes: 4,
            threshold,
        } => b::<P, I, O, f32x4, 1>(prims, params, threshold),
        Traversal::Packet {
            lanes: 8,
            threshold,
        } => b::<P, I, O, f32x8, 1>(prims, params, threshold),
        Traversal::Packet { threshold, .. } => b::<P, I, O, f32x16, 1>(prims, params, threshold),
        Traversal::LargePacket {
            lanes: 4, packed, ..
        } => large::<P, I, O, f32x4, 16>(prims, params, packed),
        Traversal::LargePacket {
            rays: 256,
            lanes: 8,
            packed,
        } => large::<P, I, O, f32x8, 32>(prims, params, packed),
        Traversal::LargePacket {
            lanes: 8, packed, ..
        } => large::<P, I, O, f32x8, 8>(prims, params, packed),
        Traversal::LargePacket { packed, .. } => {
            large::<P, I, O, f32x16, 16>(prims, params, packed)
        }
        Traversal::Scalar => unreachable!("scalar handled by with_order"),
    }
}

fn build_spec<P: Primitive, I: PacketIntersector<P>>(
    prims: &[P],
    params: BuildParams,
    spec: &AccelSpec,
) -> Result<Box<dyn Accelerator>, GeometryError> {
    match (spec.traversal, spec.order) {
        (Traversal::Scalar, order) => with_order::<P, I>(prims, params, order),
        (t, "left") => packet_shape::<P, I, LeftFirst>(prims, params, t),
        (t, "rsign") => packet_shape::<P, I, ReversedSign>(prims, params, t),
        (t, _) => packet_shape::<P, I, SignOrdered>(prims, params, t),
    }
}

/// Builds the named accelerator over a scene. `params.builder` is taken from
/// the name; the other build parameters from `params`.
pub fn build_accelerator(
    name: &str,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    if let Some(grid) = crate::grid::build_grid_accelerator(name, scene) {
        return Ok(grid?);
    }
    let spec = parse_accelerator(name, scene.kind())?;
    let params = BuildParams {
        builder: spec.builder,
        ..params
    };
    Ok(match (&scene.geometry, spec.test) {
        (Geometry::Triangles(t), "wt") => build_spec::<_, Watertight>(t, params, &spec)?,
        (Geometry::Triangles(t), "mt") => build_spec::<_, MollerTrumbore>(t, params, &spec)?,
        (Geometry::Spheres(s), _) => build_spec::<_, SphereIntersector>(s, params, &spec)?,
        _ => unreachable!("test names are validated against the scene kind"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_single_byte_edits() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("abc", ""), 3);
        assert_eq!(edit_distance("packet256x16", "packet256x16"), 0);
        assert_eq!(edit_distance("packet265x16", "packet256x16"), 2);
        assert_eq!(edit_distance("packet265x16", "packet256x8"), 4);
    }
}
