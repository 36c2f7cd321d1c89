//! Rays and hits.
//!
//! A [`Ray`] carries, besides origin, direction and its `(tmin, tmax]`
//! interval, the per-ray constants of the Williams et al. 2005 box test: the
//! reciprocal direction and one sign bit per axis (the Utah notes' `posneg`).
//! The sign is taken from the *sign bit* of the reciprocal, so a direction
//! component of `-0.0` (reciprocal `-inf`) counts as negative, consistently
//! with the slab bounds it selects.

use crate::geometry::PrimHit;
use crate::simd::Lanes;
use glam::Vec3;

/// A ray `origin + t * dir` for `tmin < t <= tmax` (tmin exclusive, tmax
/// inclusive, as in Embree and the benchmark protocol).
///
/// The fields are laid out in this order (`repr(C)`), so that the 8 values a
/// packet lane loads (origin, direction, interval) are the first 32 bytes
/// and a chunk's lanes gather them with one load per ray
/// ([`Ray::soa_row`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
    pub tmin: f32,
    pub tmax: f32,
    /// `1 / dir` per component; `±inf` for a `±0` component.
    pub inv_dir: Vec3,
    /// `sign[a] == 1` when the ray travels towards `-a` (sign bit of `inv_dir[a]` set).
    pub sign: [u8; 3],
}

/// Why a ray cannot be traced. Returned by [`Ray::checked`]; the unchecked
/// constructor accepts anything and such rays simply never hit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum InvalidRay {
    #[error("ray origin is NaN or infinite")]
    NonFiniteOrigin,
    #[error("ray direction is NaN or infinite")]
    NonFiniteDirection,
    #[error("ray direction is zero")]
    ZeroDirection,
    #[error("ray interval is empty or NaN (need tmin <= tmax, tmax >= 0)")]
    EmptyInterval,
}

impl Ray {
    /// A ray with the given interval. The direction need not be normalized;
    /// `t` is measured in units of `dir`.
    #[inline]
    pub fn new(origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Self {
        Self::with_reciprocal(origin, dir, dir.recip(), tmin, tmax)
    }

    /// [`Ray::new`] with `inv_dir = 1 / dir` already computed (by the same
    /// IEEE division, as packet lanes hold it), so it is not divided again.
    #[inline]
    pub(crate) fn with_reciprocal(
        origin: Vec3,
        dir: Vec3,
        inv_dir: Vec3,
        tmin: f32,
        tmax: f32,
    ) -> Self {
        let sign = [
            inv_dir.x.is_sign_negative() as u8,
            inv_dir.y.is_sign_negative() as u8,
            inv_dir.z.is_sign_negative() as u8,
        ];
        Ray {
            origin,
            dir,
            inv_dir,
            tmin,
            tmax,
            sign,
        }
    }

    /// A ray over `(0, +inf]`.
    #[inline]
    pub fn infinite(origin: Vec3, dir: Vec3) -> Self {
        Self::new(origin, dir, 0.0, f32::INFINITY)
    }

    /// Like [`Ray::new`], but rejects rays that could never be traced
    /// meaningfully: NaN or infinite origin or direction, zero direction,
    /// an empty or NaN interval.
    pub fn checked(origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Result<Self, InvalidRay> {
        let ray = Self::new(origin, dir, tmin, tmax);
        ray.validate()?;
        Ok(ray)
    }

    /// Checks the conditions of [`Ray::checked`] on an existing ray.
    pub fn validate(&self) -> Result<(), InvalidRay> {
        if !self.origin.is_finite() {
            return Err(InvalidRay::NonFiniteOrigin);
        }
        if !self.dir.is_finite() {
            return Err(InvalidRay::NonFiniteDirection);
        }
        if self.dir == Vec3::ZERO {
            return Err(InvalidRay::ZeroDirection);
        }
        // Written so that NaN bounds fail.
        if !(self.tmin <= self.tmax && self.tmax >= 0.0) || self.tmin.is_nan() {
            return Err(InvalidRay::EmptyInterval);
        }
        Ok(())
    }

    /// Origin, direction and interval, in the order of the SoA columns
    /// ([`crate::packet::RaySoA`]): the ray's first 32 bytes.
    #[inline(always)]
    pub(crate) fn soa_row(&self) -> [f32; 8] {
        let (o, d) = (self.origin, self.dir);
        [o.x, o.y, o.z, d.x, d.y, d.z, self.tmin, self.tmax]
    }

    /// The point at distance `t`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }

    /// The direction octant, 0..8: bit `a` set when the ray travels towards `-a`.
    #[inline]
    pub fn octant(&self) -> usize {
        (self.sign[0] | (self.sign[1] << 1) | (self.sign[2] << 2)) as usize
    }
}

/// The closest (or any) intersection of a ray with a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// The primitive's id: its index in the input order of its object.
    pub prim: u32,
    /// The instance the primitive was reached through, in a two-level scene
    /// ([`crate::bvh::instance`]); [`NO_INSTANCE`] in a one-level scene.
    pub instance: u32,
    /// Distance along the ray, in units of its direction.
    pub t: f32,
    /// Barycentric weight of the second vertex (triangles) or the surface
    /// parameter `u` (spheres: longitude in [0, 1)).
    pub u: f32,
    /// Barycentric weight of the third vertex (triangles) or `v` (spheres: latitude in [0, 1]).
    pub v: f32,
}

/// The primitive id that stands for "no hit" in lanes and hit columns.
pub const NO_HIT: u32 = u32::MAX;

/// The instance id of a hit in a one-level scene, where no instance leads
/// to the primitive (Embree's `RTC_INVALID_GEOMETRY_ID` plays this part).
pub const NO_INSTANCE: u32 = u32::MAX;

impl Hit {
    /// A hit of primitive `prim` in a one-level scene.
    #[inline(always)]
    pub fn new(prim: u32, t: f32, u: f32, v: f32) -> Hit {
        Hit {
            prim,
            instance: NO_INSTANCE,
            t,
            u,
            v,
        }
    }

    /// The same hit, reached through instance `instance`.
    #[inline(always)]
    pub fn in_instance(self, instance: u32) -> Hit {
        Hit { instance, ..self }
    }

    /// Whether `self` should replace `best` under the protocol's rule:
    /// smaller t wins, and on an exact tie the lower instance id, then the
    /// lower primitive id ([`closer_lanes`] on one lane within an instance).
    #[inline]
    pub fn closer_than(&self, best: &Hit) -> bool {
        if self.instance == best.instance {
            closer_lanes::<f32>(self.t, self.prim, best.t, best.prim)
        } else {
            self.t < best.t || (self.t == best.t && self.instance < best.instance)
        }
    }

    /// The hit a lane or a hit column holds: `None` where `prim` is
    /// [`NO_HIT`].
    #[inline(always)]
    pub fn from_parts(prim: u32, t: f32, u: f32, v: f32) -> Option<Hit> {
        (prim != NO_HIT).then_some(Hit::new(prim, t, u, v))
    }

    /// The hit with its `t`, `u`, `v` replaced by `f` of them (a test's
    /// last refinement, as [`crate::geometry::PacketIntersector::finalize`]).
    #[inline(always)]
    pub fn refined(self, f: impl FnOnce(PrimHit) -> PrimHit) -> Hit {
        let h = f(PrimHit {
            t: self.t,
            u: self.u,
            v: self.v,
        });
        Hit {
            t: h.t,
            u: h.u,
            v: h.v,
            ..self
        }
    }

    /// Lane `i` of lane registers of hits ([`Hit::from_parts`]).
    #[inline(always)]
    pub fn from_lane<K: Lanes>(prim: K::Ids, t: K, u: K, v: K, i: usize) -> Option<Hit> {
        Hit::from_parts(K::ids_lane(prim, i), t.lane(i), u.lane(i), v.lane(i))
    }
}

/// The protocol's closest-hit rule, lane by lane: the lanes where a hit at
/// `t` of primitive `id` replaces the closest so far (`best_t`,
/// `best_prim`): smaller t wins, and on an exact tie the lower id. Every
/// kernel, scalar and SIMD, decides by it, which makes the closest hit
/// independent of the order primitives are tested in.
#[inline(always)]
pub fn closer_lanes<K: Lanes>(t: K, id: K::Ids, best_t: K, best_prim: K::Ids) -> K::Mask {
    t.lt(best_t) | (t.eq(best_t) & K::ids_lt(id, best_prim))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn negative_zero_direction_counts_as_negative() {
        let r = Ray::infinite(Vec3::ZERO, Vec3::new(-0.0, 0.0, 1.0));
        assert_eq!(r.sign, [1, 0, 0]);
        assert_eq!(r.inv_dir.x, f32::NEG_INFINITY);
        assert_eq!(r.inv_dir.y, f32::INFINITY);
        assert_eq!(r.octant(), 1);
    }

    #[test]
    fn checked_rejects_each_kind_of_bad_ray() {
        let o = Vec3::ZERO;
        let d = Vec3::X;
        assert_eq!(
            Ray::checked(Vec3::new(f32::NAN, 0.0, 0.0), d, 0.0, 1.0),
            Err(InvalidRay::NonFiniteOrigin)
        );
        assert_eq!(
            Ray::checked(o, Vec3::new(0.0, f32::INFINITY, 0.0), 0.0, 1.0),
            Err(InvalidRay::NonFiniteDirection)
        );
        assert_eq!(
            Ray::checked(o, Vec3::ZERO, 0.0, 1.0),
            Err(InvalidRay::ZeroDirection)
        );
        assert_eq!(Ray::checked(o, d, 2.0, 1.0), Err(InvalidRay::EmptyInterval));
        assert_eq!(
            Ray::checked(o, d, -2.0, -1.0),
            Err(InvalidRay::EmptyInterval)
        );
        assert_eq!(
            Ray::checked(o, d, f32::NAN, 1.0),
            Err(InvalidRay::EmptyInterval)
        );
        assert_eq!(
            Ray::checked(o, d, 0.0, f32::NAN),
            Err(InvalidRay::EmptyInterval)
        );
        assert!(Ray::checked(o, d, 0.0, f32::INFINITY).is_ok());
    }

    #[test]
    fn tie_goes_to_lower_id() {
        let a = Hit::new(3, 1.0, 0.0, 0.0);
        let b = Hit::new(5, 1.0, 0.0, 0.0);
        assert!(a.closer_than(&b));
        assert!(!b.closer_than(&a));
    }

    #[test]
    fn tie_across_instances_goes_to_lower_instance_then_prim() {
        let a = Hit::new(7, 1.0, 0.0, 0.0).in_instance(2);
        let b = Hit::new(3, 1.0, 0.0, 0.0).in_instance(4);
        assert!(
            a.closer_than(&b),
            "lower instance wins a tie whatever the prims"
        );
        assert!(!b.closer_than(&a));
        let c = Hit::new(1, 1.0, 0.0, 0.0).in_instance(2);
        assert!(
            c.closer_than(&a) && !a.closer_than(&c),
            "then the lower prim"
        );
        let nearer = Hit::new(9, 0.5, 0.0, 0.0).in_instance(9);
        assert!(nearer.closer_than(&a) && !a.closer_than(&nearer), "t first");
    }
}
