//! Spheres, the primitive of Haines' SPD scenes, with the numerically careful
//! ray–sphere test of Haines, Günther and Akenine-Möller 2019 ("Precision
//! Improvements for Ray/Sphere Intersection", Ray Tracing Gems ch. 7): the
//! discriminant is formed from the distance of the centre to the ray's line
//! rather than from `b² − 4ac`, and the two roots from the stable quadratic
//! formula, so large distances do not cancel catastrophically.

use super::{GeometryError, Intersector, LaneHit, PacketIntersector, PrimHit, Primitive, one_lane};
use crate::aabb::Aabb;
use crate::accel::spec::{PrimKind, Test};
use crate::ray::Ray;
use crate::simd::{Lanes, Mask, V3};
use glam::Vec3;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    pub center: Vec3,
    pub radius: f32,
}

impl Sphere {
    pub fn new(center: Vec3, radius: f32) -> Self {
        Sphere { center, radius }
    }
}

impl Primitive for Sphere {
    const PRIM: PrimKind = PrimKind::Sphere;

    #[inline]
    fn bounds(&self) -> Aabb {
        Aabb::new(self.center - self.radius, self.center + self.radius)
    }

    fn validate(&self, index: usize) -> Result<(), GeometryError> {
        if !self.center.is_finite() {
            return Err(GeometryError::NonFinite { index });
        }
        if !(self.radius > 0.0 && self.radius.is_finite()) {
            return Err(GeometryError::BadRadius {
                index,
                radius: self.radius,
            });
        }
        Ok(())
    }
}

/// The Ray Tracing Gems ray–sphere test. Hits from inside count (the far root).
#[derive(Clone, Copy, Debug, Default)]
pub struct SphereIntersector;

impl Intersector<Sphere> for SphereIntersector {
    const TEST: Test = Test::Sphere;
    type Prepared = ();

    #[inline(always)]
    fn prepare(_ray: &Ray) {}

    /// The one-lane case of [`PacketIntersector::intersect_lanes`], then
    /// [`PacketIntersector::finalize`] for the surface parameters.
    #[inline(always)]
    fn intersect(_: &(), s: &Sphere, ray: &Ray, tmax: f32) -> Option<PrimHit> {
        one_lane::<Sphere, Self>(&(), s, ray, tmax)
    }
}

impl PacketIntersector<Sphere> for SphereIntersector {
    const FINALIZES: bool = true;
    type LanePrepared<K: Lanes> = ();

    #[inline(always)]
    fn prepare_lanes<K: Lanes>(_: &V3<K>, _: &V3<K>) {}

    /// Returns `t` only; `u`, `v` come from [`Self::finalize`].
    #[inline(always)]
    fn intersect_lanes<K: Lanes>(
        _: &(),
        s: &Sphere,
        o: &V3<K>,
        d: &V3<K>,
        tmin: K,
        tmax: K,
    ) -> LaneHit<K> {
        let zero = K::splat(0.0);
        let f = *o - V3::splat(s.center);
        let a = d.dot(*d);
        let b = -f.dot(*d);
        // Vector from the centre to the point of the line closest to it.
        let ba = b / a;
        let l = V3::new(f.x + d.x * ba, f.y + d.y * ba, f.z + d.z * ba);
        let r2 = K::splat(s.radius * s.radius);
        let disc = r2 - l.dot(l);
        let ok = disc.ge(zero);
        if ok.none() {
            return LaneHit {
                mask: ok,
                t: tmax,
                u: zero,
                v: zero,
            };
        }
        let c = f.dot(f) - r2;
        // b + signum(b)·sqrt(a·disc), signum from the sign bit as f32::signum.
        let root = (a * disc).sqrt();
        let q = b + K::select(b.sign_negative(), -root, root);
        let (x, y) = (c / q, q / a);
        let swap = x.gt(y);
        let (t0, t1) = (K::select(swap, y, x), K::select(swap, x, y));
        let in0 = t0.gt(tmin) & t0.le(tmax);
        let in1 = t1.gt(tmin) & t1.le(tmax);
        LaneHit {
            mask: ok & (in0 | in1),
            t: K::select(in0, t0, t1),
            u: zero,
            v: zero,
        }
    }

    /// Longitude and latitude of the hit point, in [0, 1).
    #[inline]
    fn finalize(s: &Sphere, ray: &Ray, hit: PrimHit) -> PrimHit {
        let n = (ray.at(hit.t) - s.center) / s.radius;
        let u = 0.5 + n.z.atan2(n.x) * (0.5 / std::f32::consts::PI);
        let v = n.y.clamp(-1.0, 1.0).acos() / std::f32::consts::PI;
        PrimHit {
            t: hit.t,
            u: if u >= 1.0 { 0.0 } else { u },
            v,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outside_inside_and_miss() {
        let s = Sphere::new(Vec3::ZERO, 1.0);
        let r = Ray::infinite(Vec3::new(0.0, 0.0, 5.0), -Vec3::Z);
        let h = SphereIntersector::intersect(&(), &s, &r, r.tmax).unwrap();
        assert!((h.t - 4.0).abs() < 1e-6);
        let r = Ray::infinite(Vec3::ZERO, Vec3::X * 2.0);
        let h = SphereIntersector::intersect(&(), &s, &r, r.tmax).unwrap();
        assert!((h.t - 0.5).abs() < 1e-6);
        let r = Ray::infinite(Vec3::new(0.0, 1.5, 5.0), -Vec3::Z);
        assert!(SphereIntersector::intersect(&(), &s, &r, r.tmax).is_none());
    }

    #[test]
    fn far_away_sphere_keeps_precision() {
        let s = Sphere::new(Vec3::new(0.0, 0.0, -1.0e5), 1.0);
        let r = Ray::infinite(Vec3::ZERO, -Vec3::Z);
        let h = SphereIntersector::intersect(&(), &s, &r, r.tmax).unwrap();
        assert!((h.t - (1.0e5 - 1.0)).abs() <= 1.0e-2, "{}", h.t);
    }

    #[test]
    fn bad_radius_is_an_error() {
        assert_eq!(
            Sphere::new(Vec3::ZERO, -1.0).validate(3),
            Err(GeometryError::BadRadius {
                index: 3,
                radius: -1.0
            })
        );
        assert!(Sphere::new(Vec3::ZERO, f32::NAN).validate(0).is_err());
    }
}
