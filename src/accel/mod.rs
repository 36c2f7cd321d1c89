//! Accelerators behind one object-safe interface, and their names.
//!
//! - [`spec`]: a name as a typed value ([`AccelSpec`]), parsed once and
//!   printed back by `Display`.
//! - [`registry`](mod@registry): the one table from specs to constructors, which every
//!   name list, the factory ([`build_accelerator`]), the report's default
//!   set and the tests read.
//! - this module: the [`Accelerator`] trait and its parallel scheduling;
//!   `bvh`: the binary BVH's accelerators, `wide`: the wide BVH's.
//!
//! Kernels are generic (primitive, intersector, child order, lanes are
//! type parameters), so each accelerator type is its own monomorphized
//! code. A dynamic call happens once per batch of rays
//! ([`Accelerator::trace`]), never per node or per primitive.

pub(crate) mod bvh;
mod objects;
pub mod registry;
pub mod spec;
mod wide;

pub use bvh::{BvhAccelerator, BvhPacketAccelerator, BvhStreamAccelerator};
pub use objects::{Batches, Decision, ObjectsAccelerator};
pub use registry::{
    AccelError, Entry, Registry, Set, build_accelerator, build_spec, names_for, parse_accelerator,
    registry, takes_instances,
};
pub use spec::{
    AccelSpec, BvhSpec, BvhTraversal, Family, GridSpec, GridTraversal, ObjectStructure,
    ObjectsSpec, ObjectsTraversal, PrimKind, Test,
};
pub use wide::{WideAccelerator, WideBlockAccelerator};

use crate::hits::HitColumns;
use crate::packet::RayStream;
use crate::ray::{Hit, Ray};
use crate::scene::CameraBasis;
use rayon::prelude::*;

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

    /// For a scene of objects, what was chosen for each object and why
    /// ([`crate::objects`]); empty for one-structure accelerators.
    fn decisions(&self) -> Vec<Decision> {
        Vec::new()
    }

    /// The work of tracing a stream, over all its rays: figures such as
    /// nodes per ray and, for packets, the share of active lanes per box and
    /// primitive test (SIMD utilization). Traces the rays once, with
    /// counters on; empty for accelerators that do not count.
    fn work(&self, _stream: &RayStream, _image_width: Option<usize>) -> crate::work::WorkSummary {
        crate::work::WorkSummary::default()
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
/// 8, 14 of 16 active lanes); here, where a 16-lane box or triangle test
/// costs about what one scalar test costs, the fallback did not pay on any
/// protocol scene's bounce rays (papers.md, "Packets, measured"). The
/// `packet{4,8,16}h{T}` names keep the fallback measurable.
pub const fn default_hybrid_threshold(_lanes: usize) -> u32 {
    0
}
