//! Primitives and their ray intersectors.
//!
//! An accelerator is generic over a [`Primitive`] (what is stored) and an
//! [`Intersector`] for it (how a ray is tested against one), so a
//! triangle-only scene compiles to triangle-only code: the leaf loop calls one
//! statically known function and never branches on a runtime kind.

mod plucker;
mod sphere;
mod triangle;

pub use plucker::Plucker;
pub(crate) use plucker::plucker_lanes;
pub use sphere::{Sphere, SphereIntersector};
pub use triangle::{MollerTrumbore, Triangle, Watertight, WatertightLanes};
pub(crate) use triangle::{moller_trumbore_edge_lanes, watertight_lanes};

use crate::aabb::Aabb;
use crate::accel::spec::{PrimKind, Test};
use crate::ray::Ray;
use crate::simd::{Lanes, V3};

/// Why a primitive cannot be built into an accelerator.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GeometryError {
    #[error("primitive {index}: coordinate is NaN or infinite")]
    NonFinite { index: usize },
    #[error("primitive {index}: sphere radius {radius} is not positive and finite")]
    BadRadius { index: usize, radius: f32 },
    #[error(
        "scene has {count} primitives, more than the 32-bit index limit of {}",
        u32::MAX
    )]
    TooMany { count: usize },
    #[error("scene has {count} primitives, more than a wide BVH's leaf handles address ({limit})")]
    TooManyForWide { count: usize, limit: usize },
    #[error("a leaf of {count} primitives is more than a wide BVH's leaf holds ({limit})")]
    WideLeafTooLarge { count: usize, limit: usize },
    #[error(
        "a kd-tree over these primitives needs {items} nodes or leaf entries, more than its 8-byte nodes address (2^30)"
    )]
    KdTooLarge { items: usize },
    /// The primitives' bounding box is wider than f32 can represent on some
    /// axis (`max - min` overflows): box extents, cell sizes and vertices
    /// relative to a ray origin would be infinite.
    #[error(
        "scene spans {min} to {max}: its extent overflows f32 (coordinates must span less than {})",
        f32::MAX
    )]
    ExtentOverflow { min: glam::Vec3, max: glam::Vec3 },
}

/// Something an accelerator can be built over: builders only see its box
/// (and the box's centre).
pub trait Primitive: Copy + Send + Sync + 'static {
    /// The primitive kind.
    const PRIM: PrimKind;
    /// Its short name for stats ("tri", "sphere").
    const KIND: &'static str = Self::PRIM.name();
    fn bounds(&self) -> Aabb;
    /// Rejects primitives no build should accept (NaN or infinite
    /// coordinates, bad radii). `index` is the primitive's input index, named
    /// in the error. Degenerate triangles are accepted: they never hit.
    fn validate(&self, index: usize) -> Result<(), GeometryError>;

    /// The boxes of the primitive's parts inside `clip` on either side of
    /// the plane `x[axis] = pos`, for the spatial-split builder: each box
    /// holds every point of the primitive that lies in `clip` on its side
    /// (the plane counts as both), or is [`Aabb::EMPTY`] where there is
    /// none. By default `clip` itself cut by the plane, which is
    /// conservative for any primitive; triangles clip their edges
    /// ([`Triangle::split_bounds`]).
    #[inline]
    fn split_bounds(&self, clip: &Aabb, axis: usize, pos: f32) -> (Aabb, Aabb) {
        clip.cut(axis, pos)
    }

    /// The boxes of the primitive's parts inside `clip` in the slabs that
    /// the increasing `planes` on `axis` cut: `part(k, box)` for slab `k`
    /// in `0..=planes.len()`, between `planes[k - 1]` and `planes[k]`
    /// (`clip`'s faces at the ends), each box as [`Primitive::split_bounds`]
    /// bounds a side. By default the slabs of `clip` itself; triangles
    /// clip each slab once ([`Triangle::slab_bounds`]).
    #[inline]
    fn slab_bounds(&self, clip: &Aabb, axis: usize, planes: &[f32], part: impl FnMut(usize, Aabb)) {
        clip.cut_slabs(axis, planes, part)
    }
}

/// The intersection of one ray with one primitive, before the primitive id is known.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrimHit {
    pub t: f32,
    pub u: f32,
    pub v: f32,
}

impl PrimHit {
    /// The hit of primitive `prim`.
    #[inline(always)]
    pub fn of(self, prim: u32) -> crate::ray::Hit {
        crate::ray::Hit::new(prim, self.t, self.u, self.v)
    }
}

/// A ray–primitive test. `Prepared` holds per-ray constants computed once
/// before traversal (the watertight test's shear, for example).
pub trait Intersector<P: Primitive>: Copy + Send + Sync + Default + 'static {
    /// The test's keyword in accelerator names.
    const TEST: Test;
    /// Its name ("mt", "wt", "sphere").
    const NAME: &'static str = Self::TEST.name();
    type Prepared: Copy;
    fn prepare(ray: &Ray) -> Self::Prepared;
    /// The hit with `ray.tmin < t <= tmax`, if any. Never returns NaN.
    fn intersect(pre: &Self::Prepared, prim: &P, ray: &Ray, tmax: f32) -> Option<PrimHit>;
}

/// Lane results of one primitive test against `K::LANES` rays.
#[derive(Clone, Copy, Debug)]
pub struct LaneHit<K: Lanes> {
    /// Lanes with a hit in `(tmin, tmax]`.
    pub mask: K::Mask,
    pub t: K,
    pub u: K,
    pub v: K,
}

/// The most per-ray constant columns ray compaction carries
/// ([`PacketIntersector::PREPARED_COLUMNS`]).
pub const MAX_PREPARED_COLUMNS: usize = 6;

/// An [`Intersector`] that also tests `K::LANES` rays at once, for any lane
/// type. Implementations run one kernel source for every width, and their
/// scalar [`Intersector::intersect`] is its one-lane case, so a SIMD lane
/// computes bit for bit the scalar result.
pub trait PacketIntersector<P: Primitive>: Intersector<P> {
    /// Per-ray constants, per lane.
    type LanePrepared<K: Lanes>: Copy;
    fn prepare_lanes<K: Lanes>(origin: &V3<K>, dir: &V3<K>) -> Self::LanePrepared<K>;
    fn intersect_lanes<K: Lanes>(
        pre: &Self::LanePrepared<K>,
        prim: &P,
        origin: &V3<K>,
        dir: &V3<K>,
        tmin: K,
        tmax: K,
    ) -> LaneHit<K>;
    /// How many `K` columns of [`PacketIntersector::LanePrepared`] ray
    /// compaction copies along with a lane's ray (at most
    /// [`MAX_PREPARED_COLUMNS`]); the rest is remade from the packed rays by
    /// [`PacketIntersector::prepare_packed`]. Copying is for constants that
    /// cost more to remake than to copy (divisions).
    const PREPARED_COLUMNS: usize = 0;
    /// Column `k < PREPARED_COLUMNS` of a chunk's per-ray constants.
    #[inline(always)]
    fn prepared_column<K: Lanes>(_pre: &Self::LanePrepared<K>, _k: usize) -> K {
        K::splat(0.0)
    }
    /// Per-ray constants of packed lanes, from their rays and their copied
    /// columns: the same values [`PacketIntersector::prepare_lanes`] gives.
    #[inline(always)]
    fn prepare_packed<K: Lanes>(
        origin: &V3<K>,
        dir: &V3<K>,
        _columns: &[K; MAX_PREPARED_COLUMNS],
    ) -> Self::LanePrepared<K> {
        Self::prepare_lanes(origin, dir)
    }
    /// `true` when [`PacketIntersector::finalize`] does work, so traversal
    /// must look the hit primitive up again before reporting the hit.
    const FINALIZES: bool = false;
    /// Surface parameters of a final hit, when the lane kernel leaves them
    /// out (spheres compute theirs from the hit point). Identity by default.
    #[inline(always)]
    fn finalize(_prim: &P, _ray: &Ray, hit: PrimHit) -> PrimHit {
        hit
    }
}

/// The scalar test as the one-lane case of the lane kernel, then
/// [`PacketIntersector::finalize`]: what every scalar `Intersector::intersect`
/// of a packet-capable intersector is.
#[inline(always)]
pub(crate) fn one_lane<P: Primitive, I: PacketIntersector<P>>(
    pre: &I::LanePrepared<f32>,
    prim: &P,
    ray: &Ray,
    tmax: f32,
) -> Option<PrimHit> {
    let (o, d) = (V3::splat(ray.origin), V3::splat(ray.dir));
    let h = I::intersect_lanes::<f32>(pre, prim, &o, &d, ray.tmin, tmax);
    h.mask.then(|| {
        I::finalize(
            prim,
            ray,
            PrimHit {
                t: h.t,
                u: h.u,
                v: h.v,
            },
        )
    })
}

/// The box around every primitive of `prims` (empty for none).
pub fn bounds_of<P: Primitive>(prims: &[P]) -> crate::aabb::Aabb {
    prims
        .iter()
        .fold(crate::aabb::Aabb::EMPTY, |acc, p| acc.union(&p.bounds()))
}

/// Validates every primitive, the 32-bit index limit and the scene's extent
/// (see [`GeometryError::ExtentOverflow`]; found by fuzzing: a triangle
/// soup spanning -3.4e38 to 3e38 made grids with infinite cells that missed
/// hits).
pub fn validate_all<P: Primitive>(prims: &[P]) -> Result<(), GeometryError> {
    if prims.len() > u32::MAX as usize {
        return Err(GeometryError::TooMany { count: prims.len() });
    }
    prims
        .iter()
        .enumerate()
        .try_for_each(|(i, p)| p.validate(i))?;
    let b = prims
        .iter()
        .fold(Aabb::EMPTY, |acc, p| acc.union(&p.bounds()));
    if !prims.is_empty() && !(b.max - b.min).is_finite() {
        return Err(GeometryError::ExtentOverflow {
            min: b.min,
            max: b.max,
        });
    }
    Ok(())
}
