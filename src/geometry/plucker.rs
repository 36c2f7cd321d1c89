//! The Plücker-coordinate ray–triangle test, double-sided: each edge's
//! side of the ray is the sign of the permuted inner product of the ray's
//! and the edge's Plücker coordinates (Shoemake 1998, "Plücker coordinate
//! tutorial"), the test of Embree's robust triangle kernels.
//!
//! With the vertices taken relative to the ray's origin, the ray's moment
//! is zero and the product of the ray with the edge from `p` to `q` is
//! `d · ((q − p) × (q + p))`, as Embree's kernels write it. Sums commute
//! and differences negate exactly, so the edge's value seen from the
//! neighbouring triangle, `d · ((p − q) × (p + q))`, is its exact
//! negation: a ray passes on one definite side of every shared edge (or
//! exactly on it, zero for both), and no ray slips between two triangles
//! through the inside of their common edge. At a shared vertex the edges'
//! values are rounded apart, so a ray aimed within rounding of a vertex can
//! still pass between the triangles around it (measured in papers.md);
//! the watertight test, whose 2D edge functions have exact signs, has no
//! such gap. The distance is the plane's, as the watertight test takes it
//! ([`super::triangle::watertight_lanes`]).

use super::triangle::box_interval;
use super::{Intersector, LaneHit, MAX_PREPARED_COLUMNS, PacketIntersector, PrimHit, Triangle};
use crate::aabb::FAR_SCALE;
use crate::accel::spec::Test;
use crate::ray::Ray;
use crate::simd::{Lanes, Mask, V3};

/// The Plücker test, double-sided.
#[derive(Clone, Copy, Debug, Default)]
pub struct Plucker;

/// The test of `K::LANES` lanes: lane `i` tests the triangle `v[0..3]`
/// lane `i` against the ray `o`, `d` lane `i` (`inv` its reciprocal
/// direction, for the box interval), so lanes may hold several rays or
/// several triangles. Every lane computes what the one-lane test computes,
/// bit for bit. `plane` gives each lane's plane normal and its zero-area
/// lanes (asked only when some lane passed the edge tests).
///
/// Hit or miss: the three edge values `U`, `V`, `W` of the edges from `a`
/// to `c`, `b` to `a` and `c` to `b` (`a`, `b`, `c` the vertices less the
/// origin), each `d · ((q − p) × (q + p))`, all of one sign, zeros allowed on edges, and their sum not zero. `u = U /
/// (U + V + W)` and `v = V / (U + V + W)` are the weights of `v[1]` and
/// `v[2]`. A ray that misses the triangle's box is no hit. `t` is where
/// the ray meets the plane, `n · a / (n · d)`, held in the ray's interval
/// through the triangle's box; where it falls
/// outside (a grazing ray), the barycentric blend of the vertices'
/// distances along the ray is taken, clamped into that interval.
#[inline(always)]
pub(crate) fn plucker_lanes<K: Lanes>(
    inv: &V3<K>,
    v: [V3<K>; 3],
    o: &V3<K>,
    d: &V3<K>,
    tmin: K,
    tmax: K,
    plane: impl FnOnce() -> (V3<K>, K::Mask),
) -> LaneHit<K> {
    let zero = K::splat(0.0);
    let miss = LaneHit {
        mask: K::mask_splat(false),
        t: tmax,
        u: zero,
        v: zero,
    };
    let rel = [v[0] - *o, v[1] - *o, v[2] - *o];
    let [a, b, c] = rel;
    // `(q − p) × (q + p)` is twice `q × p`, but as the product of the
    // short edge and the long sum it keeps its relative precision when the
    // origin is far from a small triangle (where `q × p` cancels).
    let edge = |p: V3<K>, q: V3<K>| d.dot((q - p).cross(q + p));
    let u = edge(a, c);
    let vv = edge(b, a);
    let w = edge(c, b);
    let any_neg = u.lt(zero) | vv.lt(zero) | w.lt(zero);
    let any_pos = u.gt(zero) | vv.gt(zero) | w.gt(zero);
    let det = u + vv + w;
    // Zero: the ray lies in the triangle's plane, or the triangle is
    // degenerate. NaN: bad input.
    let mut m = !(any_neg & any_pos) & !det.eq(zero) & !det.is_nan();
    if m.none() {
        return miss;
    }
    let (n, degenerate) = plane();
    m = m & !degenerate;
    if m.none() {
        return miss;
    }
    // A hit lies in the triangle's box. Near a vertex, or on a ray in the
    // triangle's plane, the rounded edge values can pass a triangle that
    // the ray does not come near: the box interval rejects it (with the
    // slab test's tolerance, so a hit on the box's boundary stays).
    let (near, far) = box_interval(&rel, inv);
    m = m & (near.le(far) | near.le(far * K::splat(FAR_SCALE)));
    if m.none() {
        return miss;
    }
    let t = n.dot(a) / n.dot(*d);
    let off_triangle = m & !(t.ge(near) & t.le(far));
    let inv_det = K::splat(1.0) / det;
    let t = if off_triangle.any() {
        let along = |p: V3<K>| p.dot(*d);
        let t_blend = (u * along(b) + vv * along(c) + w * along(a)) * inv_det / d.dot(*d);
        K::select(off_triangle, t_blend.max(near).min(far), t)
    } else {
        t
    };
    // `t < inf`: an overflowed t is no hit.
    m = m & t.gt(tmin) & t.le(tmax) & t.lt(K::splat(f32::INFINITY));
    LaneHit {
        mask: m,
        t,
        u: u * inv_det,
        v: vv * inv_det,
    }
}

impl Intersector<Triangle> for Plucker {
    const TEST: Test = Test::Plucker;
    /// The reciprocal direction.
    type Prepared = V3<f32>;

    #[inline(always)]
    fn prepare(ray: &Ray) -> V3<f32> {
        Self::prepare_lanes(&V3::splat(ray.origin), &V3::splat(ray.dir))
    }

    #[inline(always)]
    fn intersect(inv: &V3<f32>, tri: &Triangle, ray: &Ray, tmax: f32) -> Option<PrimHit> {
        super::one_lane::<Triangle, Self>(inv, tri, ray, tmax)
    }
}

impl PacketIntersector<Triangle> for Plucker {
    type LanePrepared<K: Lanes> = V3<K>;

    #[inline(always)]
    fn prepare_lanes<K: Lanes>(_: &V3<K>, d: &V3<K>) -> V3<K> {
        let one = K::splat(1.0);
        V3::new(one / d.x, one / d.y, one / d.z)
    }

    /// The reciprocal direction.
    const PREPARED_COLUMNS: usize = 3;

    #[inline(always)]
    fn prepared_column<K: Lanes>(inv: &V3<K>, k: usize) -> K {
        inv.get(k)
    }

    #[inline(always)]
    fn prepare_packed<K: Lanes>(
        _: &V3<K>,
        _: &V3<K>,
        columns: &[K; MAX_PREPARED_COLUMNS],
    ) -> V3<K> {
        V3::new(columns[0], columns[1], columns[2])
    }

    #[inline(always)]
    fn intersect_lanes<K: Lanes>(
        inv: &V3<K>,
        tri: &Triangle,
        o: &V3<K>,
        d: &V3<K>,
        tmin: K,
        tmax: K,
    ) -> LaneHit<K> {
        let v = [tri.v0, tri.v1, tri.v2].map(V3::<K>::splat);
        plucker_lanes(inv, v, o, d, tmin, tmax, || tri.plane_lanes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Pcg32;
    use glam::Vec3;
    use wide::{f32x8, f32x16};

    fn point(rng: &mut Pcg32, scale: f32) -> Vec3 {
        Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * scale
    }

    fn test_one(tri: &Triangle, ray: &Ray) -> Option<PrimHit> {
        Plucker::intersect(&Plucker::prepare(ray), tri, ray, ray.tmax)
    }

    /// Lanes holding different rays answer as one lane does, bit for bit.
    fn lanes_match_one_lane<K: Lanes>(tri: &Triangle, rays: &[Ray]) {
        for group in rays.chunks(K::LANES) {
            let at = |k: usize| group[k.min(group.len() - 1)];
            let o = V3::new(
                K::from_fn(|k| at(k).origin.x),
                K::from_fn(|k| at(k).origin.y),
                K::from_fn(|k| at(k).origin.z),
            );
            let d = V3::new(
                K::from_fn(|k| at(k).dir.x),
                K::from_fn(|k| at(k).dir.y),
                K::from_fn(|k| at(k).dir.z),
            );
            let pre = Plucker::prepare_lanes(&o, &d);
            let tmin = K::from_fn(|k| at(k).tmin);
            let tmax = K::from_fn(|k| at(k).tmax);
            let h = Plucker::intersect_lanes(&pre, tri, &o, &d, tmin, tmax);
            for (k, ray) in group.iter().enumerate() {
                let one = test_one(tri, ray).map(|h| (h.t.to_bits(), h.u.to_bits(), h.v.to_bits()));
                let lane = (h.mask.bits() >> k & 1 == 1).then(|| {
                    (
                        h.t.lane(k).to_bits(),
                        h.u.lane(k).to_bits(),
                        h.v.lane(k).to_bits(),
                    )
                });
                assert_eq!(lane, one, "{}-lane, ray {ray:?}", K::LANES);
            }
        }
    }

    #[test]
    fn lanes_answer_as_one_lane_does() {
        let mut rng = Pcg32::new(5, 7);
        for _ in 0..200 {
            let tri = Triangle::new(
                point(&mut rng, 2.0),
                point(&mut rng, 2.0),
                point(&mut rng, 2.0),
            );
            let rays: Vec<Ray> = (0..48)
                .map(|_| {
                    let target = point(&mut rng, 2.0);
                    let o = point(&mut rng, 4.0) - 1.0;
                    Ray::infinite(o, target - o)
                })
                .collect();
            lanes_match_one_lane::<f32x8>(&tri, &rays);
            lanes_match_one_lane::<f32x16>(&tri, &rays);
        }
    }

    /// Across an edge shared by two triangles the edge values are exact
    /// negatives, so a ray through a point of the edge hits one of them
    /// (or both, at the same point) whatever the rounding: no gap.
    #[test]
    fn a_shared_edge_has_no_gap() {
        let mut rng = Pcg32::new(11, 3);
        let mut checked = 0;
        for _ in 0..5000 {
            let (p, q) = (point(&mut rng, 10.0), point(&mut rng, 10.0));
            let (a, b) = (point(&mut rng, 10.0), point(&mut rng, 10.0));
            let (left, right) = (Triangle::new(p, q, a), Triangle::new(q, p, b));
            let s = rng.next_f32();
            let on_edge = p + (q - p) * s;
            let o = point(&mut rng, 30.0) - 15.0;
            let ray = Ray::infinite(o, on_edge - o);
            if left.plane_normal().is_none() || right.plane_normal().is_none() {
                continue;
            }
            // Only where the two triangles lie on opposite sides of the
            // ray's view of the edge can the ray pass between them.
            let side = |c: Vec3| (c - o).cross(q - o).dot(ray.dir).signum();
            let (l, r) = (test_one(&left, &ray), test_one(&right, &ray));
            if side(a) != side(b) {
                assert!(
                    l.is_some() || r.is_some(),
                    "gap: {left:?} {right:?} {ray:?}"
                );
                checked += 1;
            }
        }
        assert!(checked > 1000, "{checked} rays between two triangles");
    }

    #[test]
    fn edge_values_are_exact_negatives() {
        let mut rng = Pcg32::new(2, 2);
        for _ in 0..10_000 {
            let (p, q, d) = (
                V3::<f32>::splat(point(&mut rng, 1e3)),
                V3::<f32>::splat(point(&mut rng, 1e-3)),
                V3::<f32>::splat(point(&mut rng, 1.0) - 0.5),
            );
            assert_eq!(d.dot(p.cross(q)).to_bits(), (-d.dot(q.cross(p))).to_bits());
        }
    }
}
