//! Triangles and two double-sided ray–triangle tests:
//! - [`MollerTrumbore`]: Möller and Trumbore 1997, "Fast, minimum storage
//!   ray/triangle intersection". Fast; can leak rays through shared edges and
//!   vertices because neighbouring triangles round the edge differently.
//! - [`Watertight`]: Woop, Benthin and Wald 2013, "Watertight ray/triangle
//!   intersection". Shears the triangle into ray space so that an edge's
//!   edge function is computed identically from both triangles sharing it:
//!   no ray passes between two triangles of a closed mesh.
//!
//! Both report `t` with `tmin < t <= tmax` and the barycentric weights `(u,
//! v)` of the second and third vertex. Comparisons are written so that a NaN
//! anywhere rejects the hit; degenerate (zero-area) triangles never hit.

use super::{
    GeometryError, Intersector, LaneHit, MAX_PREPARED_COLUMNS, PacketIntersector, PrimHit,
    Primitive, one_lane,
};
use crate::aabb::Aabb;
use crate::accel::spec::{PrimKind, Test};
use crate::ray::Ray;
use crate::simd::{Lanes, Mask, V3};
use glam::Vec3;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    pub v0: Vec3,
    pub v1: Vec3,
    pub v2: Vec3,
}

impl Triangle {
    pub fn new(v0: Vec3, v1: Vec3, v2: Vec3) -> Self {
        Triangle { v0, v1, v2 }
    }

    /// Unnormalized geometric normal `(v1 - v0) × (v2 - v0)`.
    pub fn normal(&self) -> Vec3 {
        (self.v1 - self.v0).cross(self.v2 - self.v0)
    }

    pub fn vertices(&self) -> [Vec3; 3] {
        [self.v0, self.v1, self.v2]
    }

    /// Whether the triangle has zero area: a repeated vertex or three
    /// collinear vertices. Decided in f64, where the vertex differences and
    /// the cross product's terms of f32 coordinates of similar magnitude are
    /// exact, so exactly collinear f32 vertices give exactly zero.
    ///
    /// Both triangle tests need this. Their edge functions (watertight) or
    /// determinant (Möller–Trumbore) are computed from rounded sheared or
    /// crossed coordinates, so for a zero-area triangle they are rounding
    /// noise rather than zero, and can agree in sign: the stress suite's
    /// `degenerate` case found the watertight test (and the f64 reference)
    /// hitting exactly collinear triangles on about one ray in ten aimed at
    /// them.
    #[inline]
    pub fn is_degenerate(&self) -> bool {
        self.normal_f64() == glam::DVec3::ZERO
    }

    /// The normal of the triangle's plane, computed in f64 (where the
    /// cross product of f32 vertex differences is nearly exact, however
    /// thin the triangle), scaled by a power of two so that its largest
    /// component lies in `[1, 2)` (exactly, and so neither overflowing nor
    /// underflowing f32), and rounded to f32; `None` for a zero-area
    /// triangle ([`Triangle::is_degenerate`]). The watertight test takes
    /// its `t` from this plane.
    #[inline]
    pub fn plane_normal(&self) -> Option<Vec3> {
        let n = self.normal_f64();
        let largest = n.abs().max_element();
        // NaN vertices give a NaN normal, which `validate` rejects earlier.
        if largest == 0.0 || !largest.is_finite() {
            return (largest != 0.0).then_some(Vec3::NAN);
        }
        // 2^-e with e the exponent of `largest`: exact in f64 (the
        // normal's components of f32 inputs stay within its range).
        let exponent = ((largest.to_bits() >> 52) & 0x7ff) as i64 - 1023;
        let scale = f64::from_bits(((1023 - exponent) as u64) << 52);
        Some((n * scale).as_vec3())
    }

    /// The plane normal in every lane, and whether the triangle has zero
    /// area (then the normal is NaN), as the lane tests ask for it.
    #[inline]
    pub(crate) fn plane_lanes<K: Lanes>(&self) -> (V3<K>, K::Mask) {
        match self.plane_normal() {
            Some(n) => (V3::splat(n), K::mask_splat(false)),
            None => (V3::splat(Vec3::NAN), K::mask_splat(true)),
        }
    }

    #[inline]
    fn normal_f64(&self) -> glam::DVec3 {
        let a = self.v0.as_dvec3();
        (self.v1.as_dvec3() - a).cross(self.v2.as_dvec3() - a)
    }
}

impl Primitive for Triangle {
    const PRIM: PrimKind = PrimKind::Triangle;

    #[inline]
    fn bounds(&self) -> Aabb {
        Aabb::new(
            self.v0.min(self.v1).min(self.v2),
            self.v0.max(self.v1).max(self.v2),
        )
    }

    /// The triangle clipped at the plane (Stich, Friedrich and Dietrich
    /// 2009, "Spatial splits in bounding volume hierarchies"): each side's
    /// box holds the vertices on that side and the points where edges cross
    /// the plane, intersected with `clip`. A crossing point is widened by a
    /// bound on its rounding off the plane (on the plane it is `pos`
    /// exactly), so the boxes hold the exact clipped triangle whatever the
    /// rounding.
    fn split_bounds(&self, clip: &Aabb, axis: usize, pos: f32) -> (Aabb, Aabb) {
        let v = self.vertices();
        let (mut below, mut above) = (Aabb::EMPTY, Aabb::EMPTY);
        for i in 0..3 {
            let (a, b) = (v[i], v[(i + 1) % 3]);
            if a[axis] <= pos {
                below.grow(a);
            }
            if a[axis] >= pos {
                above.grow(a);
            }
            if (a[axis] < pos && b[axis] > pos) || (a[axis] > pos && b[axis] < pos) {
                let crossing = edge_crossing(a, b, axis, pos);
                below = below.union(&crossing);
                above = above.union(&crossing);
            }
        }
        let (below, _) = below.intersection(clip).cut(axis, pos);
        let (_, above) = above.intersection(clip).cut(axis, pos);
        (below, above)
    }

    /// The triangle clipped to each slab in one pass: the part in a slab
    /// is the polygon of the vertices inside it and the points where edges
    /// cross its two planes, so each plane's crossings (at most two, with
    /// the vertices sorted along the axis) are computed once for the slabs
    /// on both sides. Crossings are widened as [`Triangle::split_bounds`]
    /// widens them.
    fn slab_bounds(
        &self,
        clip: &Aabb,
        axis: usize,
        planes: &[f32],
        mut part: impl FnMut(usize, Aabb),
    ) {
        // The vertices sorted along the axis, by three compare-exchanges.
        let [mut a, mut b, mut c] = self.vertices();
        if a[axis] > b[axis] {
            (a, b) = (b, a);
        }
        if b[axis] > c[axis] {
            (b, c) = (c, b);
        }
        if a[axis] > b[axis] {
            (a, b) = (b, a);
        }
        // The cross-section at x: crossings strictly inside edges; vertices
        // on the plane are counted with the slabs.
        let section = |x: f32| {
            let mut s = Aabb::EMPTY;
            for (p, q) in [(a, c), (a, b), (b, c)] {
                if p[axis] < x && x < q[axis] {
                    s = s.union(&edge_crossing(p, q, axis, x));
                }
            }
            s
        };
        let (mut lo, mut below) = (f32::NEG_INFINITY, Aabb::EMPTY);
        for k in 0..=planes.len() {
            let hi = planes.get(k).copied().unwrap_or(f32::INFINITY);
            let above = if k < planes.len() {
                section(hi)
            } else {
                Aabb::EMPTY
            };
            let mut polygon = below.union(&above);
            for p in [a, b, c] {
                if lo <= p[axis] && p[axis] <= hi {
                    polygon.grow(p);
                }
            }
            let (_, in_slab) = polygon.intersection(clip).cut(axis, lo);
            part(k, in_slab.cut(axis, hi).0);
            (lo, below) = (hi, above);
        }
    }

    fn validate(&self, index: usize) -> Result<(), GeometryError> {
        if self.v0.is_finite() && self.v1.is_finite() && self.v2.is_finite() {
            Ok(())
        } else {
            Err(GeometryError::NonFinite { index })
        }
    }
}

/// A box holding the point where the edge from `a` to `b` (on strictly
/// opposite sides of the plane `x[axis] = pos`) crosses it: `pos` on the
/// axis, and on the others the crossing `a + (b − a) s` widened by a bound
/// on its rounding, kept within the edge's own extent.
///
/// The bound: `s = (pos − a) / (b − a)` on the axis and the products and
/// sums after it leave each coordinate within `γ(5) (|a| + |b|)` of the
/// exact crossing (Higham's `γ(n) = nu / (1 − nu)`, `u = 2⁻²⁴`), and the
/// widening's own rounding adds at most `u (|a| + |b|)`; eight units of
/// roundoff, `4 ε` with `ε = 2⁻²³`, cover both. The smallest normal added
/// covers the absolute rounding of subnormal results.
#[inline]
fn edge_crossing(a: Vec3, b: Vec3, axis: usize, pos: f32) -> Aabb {
    let s = (pos - a[axis]) / (b[axis] - a[axis]);
    let p = a + (b - a) * s;
    let slack = (a.abs() + b.abs()) * (4.0 * f32::EPSILON) + f32::MIN_POSITIVE;
    let mut crossing = Aabb::new((p - slack).max(a.min(b)), (p + slack).min(a.max(b)));
    crossing.min[axis] = pos;
    crossing.max[axis] = pos;
    crossing
}

/// Möller–Trumbore, double-sided.
#[derive(Clone, Copy, Debug, Default)]
pub struct MollerTrumbore;

impl Intersector<Triangle> for MollerTrumbore {
    const TEST: Test = Test::MollerTrumbore;
    type Prepared = ();

    #[inline(always)]
    fn prepare(_ray: &Ray) {}

    /// The one-lane case of [`PacketIntersector::intersect_lanes`].
    #[inline(always)]
    fn intersect(_: &(), tri: &Triangle, ray: &Ray, tmax: f32) -> Option<PrimHit> {
        one_lane::<Triangle, Self>(&(), tri, ray, tmax)
    }
}

impl PacketIntersector<Triangle> for MollerTrumbore {
    type LanePrepared<K: Lanes> = ();

    #[inline(always)]
    fn prepare_lanes<K: Lanes>(_: &V3<K>, _: &V3<K>) {}

    #[inline(always)]
    fn intersect_lanes<K: Lanes>(
        _: &(),
        tri: &Triangle,
        o: &V3<K>,
        d: &V3<K>,
        tmin: K,
        tmax: K,
    ) -> LaneHit<K> {
        let v = [tri.v0, tri.v1, tri.v2].map(V3::<K>::splat);
        moller_trumbore_lanes(v, o, d, tmin, tmax, || K::mask_splat(tri.is_degenerate()))
    }
}

/// The Möller–Trumbore test in `K` lanes: lane `i` tests the triangle of
/// vertices `v[0..3]` lane `i` against the ray `o`, `d` lane `i`, so lanes
/// may hold several rays (a packet against one triangle) or several
/// triangles (one ray against a leaf's SoA block), every lane computing
/// what the one-lane test computes, bit for bit. `degenerate` gives the
/// lanes whose triangle has zero area (asked only when some lane passed the
/// barycentric tests).
#[inline(always)]
pub(crate) fn moller_trumbore_lanes<K: Lanes>(
    v: [V3<K>; 3],
    o: &V3<K>,
    d: &V3<K>,
    tmin: K,
    tmax: K,
    degenerate: impl FnOnce() -> K::Mask,
) -> LaneHit<K> {
    moller_trumbore_edge_lanes(
        [v[0], v[1] - v[0], v[2] - v[0]],
        o,
        d,
        tmin,
        tmax,
        degenerate,
    )
}

/// [`moller_trumbore_lanes`] from a vertex and the two edges from it,
/// `[v0, v1 - v0, v2 - v0]`, as a triangle block precomputes them: the
/// same operations after the edges' subtractions, so the same bits.
#[inline(always)]
pub(crate) fn moller_trumbore_edge_lanes<K: Lanes>(
    [v0, e1, e2]: [V3<K>; 3],
    o: &V3<K>,
    d: &V3<K>,
    tmin: K,
    tmax: K,
    degenerate: impl FnOnce() -> K::Mask,
) -> LaneHit<K> {
    let miss = LaneHit {
        mask: K::mask_splat(false),
        t: tmax,
        u: tmin,
        v: tmin,
    };
    let p = d.cross(e2);
    let det = e1.dot(p);
    let s = *o - v0;
    let q = s.cross(e1);
    let (u_det, v_det) = (s.dot(p), d.dot(q));
    // The barycentric tests on `u · det` and `v · det` with the sign of
    // `det` folded in (`0 <= u, v` and `u + v <= 1` as `0 <= u_s, v_s` and
    // `u_s + v_s <= |det|`), as Embree's Möller–Trumbore kernels decide
    // them: no reciprocal before a lane has passed, so the block's usual
    // outcome, a miss, does not wait on a division. Exactly parallel (or
    // degenerate) only: a fixed epsilon would drop every hit on small
    // triangles. Comparisons are false for NaN, so NaN rejects.
    let zero = K::splat(0.0);
    let negative = det.sign_negative();
    let folded = |x: K| K::select(negative, zero - x, x);
    let (u_s, v_s) = (folded(u_det), folded(v_det));
    let mut m = !det.eq(zero) & u_s.ge(zero) & v_s.ge(zero) & (u_s + v_s).le(det.abs());
    if m.none() {
        return miss;
    }
    // Zero-area triangles never hit (see `Triangle::is_degenerate`);
    // tested only here, once per triangle for lanes that passed so far.
    m = m & !degenerate();
    if m.none() {
        return miss;
    }
    let inv_det = K::splat(1.0) / det;
    let (u, v) = (u_det * inv_det, v_det * inv_det);
    let t = e2.dot(q) * inv_det;
    // `t < inf`: with `tmax = inf`, an overflowed t is no hit (found by
    // fuzzing: coordinates near f32::MAX gave hits at t = inf).
    m = m & t.gt(tmin) & t.le(tmax) & t.lt(K::splat(f32::INFINITY));
    LaneHit { mask: m, t, u, v }
}

/// Woop–Benthin–Wald watertight test, double-sided.
#[derive(Clone, Copy, Debug, Default)]
pub struct Watertight;

/// Per-ray constants of the watertight test, per lane: the axis permutation
/// that makes `z` the dominant direction axis (`kz`, then `kx`, `ky`, swapped
/// when `d[kz] < 0`), the shear that maps the ray to `+z`, and the
/// reciprocal direction (the slab test's, for [`box_interval`]).
///
/// The permutation is applied lane by lane with two selects per
/// coordinate, even where every lane has the same one (always for one ray
/// against a block of triangles): taking the coordinates by a run-time
/// axis index instead, from registers or from the block's memory, was
/// slower in the wide trees' watertight blocks (papers.md, "The watertight
/// permutation by selects").
#[derive(Clone, Copy, Debug)]
pub struct WatertightLanes<K: Lanes> {
    pub sx: K,
    pub sy: K,
    pub sz: K,
    /// `1 / d`; `sz` is its `kz` component.
    pub inv: V3<K>,
    /// Per-lane masks: `k?_is0`, `k?_is1` (else axis 2), for kx, ky, kz.
    pub is0: [K::Mask; 3],
    pub is1: [K::Mask; 3],
}

impl<K: Lanes> WatertightLanes<K> {
    #[inline(always)]
    pub fn new(d: &V3<K>) -> Self {
        let axes = Self::axes(d);
        let one = K::splat(1.0);
        let inv = V3::new(one / d.x, one / d.y, one / d.z);
        let pick =
            |v: &V3<K>, i: usize| K::select(axes.is0[i], v.x, K::select(axes.is1[i], v.y, v.z));
        let (dx, dy, dz) = (pick(d, 0), pick(d, 1), pick(d, 2));
        WatertightLanes {
            sx: dx / dz,
            sy: dy / dz,
            sz: pick(&inv, 2),
            inv,
            ..axes
        }
    }

    /// The permutation of `new` with the given shear, scale and reciprocal
    /// direction (copied from the lanes' own `new`, as ray compaction does).
    #[inline(always)]
    pub fn with_shear(d: &V3<K>, [sx, sy, sz, ix, iy, iz]: [K; 6]) -> Self {
        WatertightLanes {
            sx,
            sy,
            sz,
            inv: V3::new(ix, iy, iz),
            ..Self::axes(d)
        }
    }

    /// The lanes' axis permutation; the shear and scale are left zero.
    #[inline(always)]
    fn axes(d: &V3<K>) -> Self {
        let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
        // Dominant axis; ties broken towards the higher axis like the paper's max_dim.
        let kz0 = ax.gt(ay) & ax.gt(az);
        let kz1 = !kz0 & ay.gt(az);
        let kz2 = !kz0 & !kz1;
        let dkz = K::select(kz0, d.x, K::select(kz1, d.y, d.z));
        // Keep winding consistent (irrelevant for a double-sided test, kept for fidelity).
        let neg = dkz.lt(K::splat(0.0));
        let pos = !neg;
        let kx0 = (kz1 & neg) | (kz2 & pos);
        let kx1 = (kz0 & pos) | (kz2 & neg);
        let ky0 = (kz1 & pos) | (kz2 & neg);
        let ky1 = (kz2 & pos) | (kz0 & neg);
        let is0 = [kx0, ky0, kz0];
        let is1 = [kx1, ky1, kz1];
        let zero = K::splat(0.0);
        WatertightLanes {
            sx: zero,
            sy: zero,
            sz: zero,
            inv: V3::new(zero, zero, zero),
            is0,
            is1,
        }
    }

    /// `(v[kx], v[ky], v[kz])` per lane.
    #[inline(always)]
    pub fn permute(&self, v: V3<K>) -> (K, K, K) {
        let pick = |i: usize| K::select(self.is0[i], v.x, K::select(self.is1[i], v.y, v.z));
        (pick(0), pick(1), pick(2))
    }
}

impl Intersector<Triangle> for Watertight {
    const TEST: Test = Test::Watertight;
    type Prepared = WatertightLanes<f32>;

    #[inline(always)]
    fn prepare(ray: &Ray) -> WatertightLanes<f32> {
        WatertightLanes::new(&V3::splat(ray.dir))
    }

    /// The one-lane case of [`PacketIntersector::intersect_lanes`].
    #[inline(always)]
    fn intersect(
        w: &WatertightLanes<f32>,
        tri: &Triangle,
        ray: &Ray,
        tmax: f32,
    ) -> Option<PrimHit> {
        one_lane::<Triangle, Self>(w, tri, ray, tmax)
    }
}

impl PacketIntersector<Triangle> for Watertight {
    type LanePrepared<K: Lanes> = WatertightLanes<K>;

    #[inline(always)]
    fn prepare_lanes<K: Lanes>(_: &V3<K>, d: &V3<K>) -> WatertightLanes<K> {
        WatertightLanes::new(d)
    }

    /// The shear, scale and reciprocal direction: five divisions per lane.
    const PREPARED_COLUMNS: usize = 6;

    #[inline(always)]
    fn prepared_column<K: Lanes>(pre: &WatertightLanes<K>, k: usize) -> K {
        [pre.sx, pre.sy, pre.sz, pre.inv.x, pre.inv.y, pre.inv.z][k]
    }

    #[inline(always)]
    fn prepare_packed<K: Lanes>(
        _: &V3<K>,
        d: &V3<K>,
        columns: &[K; MAX_PREPARED_COLUMNS],
    ) -> WatertightLanes<K> {
        WatertightLanes::with_shear(d, *columns)
    }

    #[inline(always)]
    fn intersect_lanes<K: Lanes>(
        w: &WatertightLanes<K>,
        tri: &Triangle,
        o: &V3<K>,
        d: &V3<K>,
        tmin: K,
        tmax: K,
    ) -> LaneHit<K> {
        let v = [tri.v0, tri.v1, tri.v2].map(V3::<K>::splat);
        watertight_lanes(w, v, o, d, tmin, tmax, || tri.plane_lanes())
    }
}

/// The watertight test of Woop, Benthin and Wald 2013 in `K` lanes: lane
/// `i` tests the triangle of vertices `v[0..3]` lane `i` against the ray of
/// origin `o` and direction `d` lane `i`, sheared by `w` lane `i`, so lanes
/// may hold several rays (a packet against one triangle) or several
/// triangles (one ray against a leaf's SoA block). Every lane computes what
/// the one-lane test computes, bit for bit.
///
/// Hit or miss is the paper's: the signs of the three edge functions in ray
/// space, so shared edges stay watertight. The distance is not the paper's
/// `(u·z₀ + v·z₁ + w·z₂) / (u + v + w)`: on a thin triangle the edge
/// functions are small differences of rounded products, their relative
/// error grows as the triangle's width shrinks, and `t` inherits it through
/// the vertices' depths (on the stress suite's slivers of aspect 10⁶, t off
/// by up to 10⁻¹). `t` is instead where the ray meets the triangle's plane,
/// `n · (v₀ − o) / (n · d)`, with the normal `n` computed in f64
/// ([`Triangle::plane_normal`]), as the Plücker test of Embree's robust mode
/// takes it from its plane. The hit lies in the triangle's box, so the
/// true `t` lies in the ray's interval through that box. Where the plane's
/// `t` does not (a grazing ray: `n · d` is tiny and the plane's `t` is
/// rounding amplified by `1 / sin α`; or not finite), the paper's `t` is
/// taken instead, clamped into the interval. That interval is computed as
/// the slab test computes it ([`box_interval`]), so a box test with
/// `tmax = t` never culls a node holding the hit, and ties still go to the
/// lower id; and a grazing hit is neither lost nor moved behind the origin.
///
/// `plane` gives each lane's plane normal and the lanes whose triangle has
/// zero area (asked only when some lane passed the edge tests).
#[inline(always)]
pub(crate) fn watertight_lanes<K: Lanes>(
    w: &WatertightLanes<K>,
    v: [V3<K>; 3],
    o: &V3<K>,
    d: &V3<K>,
    tmin: K,
    tmax: K,
    plane: impl FnOnce() -> (V3<K>, K::Mask),
) -> LaneHit<K> {
    let zero = K::splat(0.0);
    // Vertices relative to the origin, permuted to (kx, ky, kz).
    let rel = [v[0] - *o, v[1] - *o, v[2] - *o];
    let (a0, a1, a2) = w.permute(rel[0]);
    let (b0, b1, b2) = w.permute(rel[1]);
    let (c0, c1, c2) = w.permute(rel[2]);
    // Shear and scale into ray space.
    let ax = a0 - w.sx * a2;
    let ay = a1 - w.sy * a2;
    let bx = b0 - w.sx * b2;
    let by = b1 - w.sy * b2;
    let cx = c0 - w.sx * c2;
    let cy = c1 - w.sy * c2;
    // Scaled barycentric edge functions.
    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut ww = bx * ay - by * ax;
    // An edge function of exactly zero is ambiguous in f32: redo the
    // three in f64 for those lanes, as the paper does, so shared edges
    // stay watertight.
    let exact_zero = u.eq(zero) | v.eq(zero) | ww.eq(zero);
    if exact_zero.any() {
        let bits = exact_zero.bits();
        for i in (0..K::LANES).filter(|i| bits >> i & 1 != 0) {
            let f = |x: K| x.lane(i) as f64;
            let (ax, ay, bx, by, cx, cy) = (f(ax), f(ay), f(bx), f(by), f(cx), f(cy));
            u.set_lane(i, (cx * by - cy * bx) as f32);
            v.set_lane(i, (ax * cy - ay * cx) as f32);
            ww.set_lane(i, (bx * ay - by * ax) as f32);
        }
    }
    // Double-sided: all three of one sign (zeros allowed on edges).
    let any_neg = u.lt(zero) | v.lt(zero) | ww.lt(zero);
    let any_pos = u.gt(zero) | v.gt(zero) | ww.gt(zero);
    let det = u + v + ww;
    // Zero: ray parallel to the triangle or triangle degenerate. NaN: bad input.
    let mut m = !(any_neg & any_pos) & !det.eq(zero) & !det.is_nan();
    let miss = || LaneHit {
        mask: K::mask_splat(false),
        t: tmax,
        u: zero,
        v: zero,
    };
    if m.none() {
        return miss();
    }
    // Zero-area triangles never hit (see `Triangle::is_degenerate`).
    let (n, degenerate) = plane();
    m = m & !degenerate;
    if m.none() {
        return miss();
    }
    // The hit lies in the triangle's box, so its t in the ray's interval
    // through the box. Every t below ends in that interval (or, where it
    // is empty by rounding, at its `far` end): a lane whose interval lies
    // wholly outside `(tmin, tmax]` cannot hit, and when no passing lane's
    // does, the divisions are not taken. Lines that cross a triangle
    // behind the origin, or beyond the closest hit so far, end here.
    let (near, far) = box_interval(&rel, &w.inv);
    m = m & near.min(far).le(tmax) & far.gt(tmin);
    if m.none() {
        return miss();
    }
    let t = n.dot(rel[0]) / n.dot(*d);
    let off_triangle = m & !(t.ge(near) & t.le(far));
    let inv_det = K::splat(1.0) / det;
    let t_paper = (u * (w.sz * a2) + v * (w.sz * b2) + ww * (w.sz * c2)) * inv_det;
    let t = K::select(off_triangle, t_paper.max(near).min(far), t);
    // `t < inf`: with `tmax = inf`, an overflowed t is no hit (found by
    // fuzzing: coordinates near f32::MAX gave hits at t = inf).
    m = m & t.gt(tmin) & t.le(tmax) & t.lt(K::splat(f32::INFINITY));
    LaneHit {
        mask: m,
        t,
        u: v * inv_det,
        v: ww * inv_det,
    }
}

/// The ray's interval through the box of the triangle whose vertices
/// relative to its origin are `rel`, computed as the slab test
/// ([`Aabb::slab_interval`]) computes it: `(v − o) · (1 / d)` per axis
/// (`inv` is `1 / d`), an axis the ray is parallel to giving no bound. A
/// `t` in it passes the box test of every node holding the triangle, with
/// `tmax = t`.
#[inline(always)]
pub(crate) fn box_interval<K: Lanes>(rel: &[V3<K>; 3], inv: &V3<K>) -> (K, K) {
    let inf = K::splat(f32::INFINITY);
    let (mut near, mut far) = (-inf, inf);
    for axis in 0..3 {
        let inv = inv.get(axis);
        let [p, q, r] = rel.map(|v| v.get(axis) * inv);
        let bounded = inv.abs().lt(inf);
        near = near.max(K::select(bounded, p.min(q).min(r), -inf));
        far = far.min(K::select(bounded, p.max(q).max(r), inf));
    }
    (near, far)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri() -> Triangle {
        Triangle::new(
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        )
    }

    fn both(ray: &Ray) -> (Option<PrimHit>, Option<PrimHit>) {
        let t = tri();
        (
            MollerTrumbore::intersect(&(), &t, ray, ray.tmax),
            Watertight::intersect(&Watertight::prepare(ray), &t, ray, ray.tmax),
        )
    }

    #[test]
    fn front_and_back_hits_agree() {
        for (o, d) in [
            (Vec3::new(0.25, 0.25, 1.0), -Vec3::Z),
            (Vec3::new(0.25, 0.25, -1.0), Vec3::Z),
        ] {
            let r = Ray::infinite(o, d);
            let (m, w) = both(&r);
            let (m, w) = (m.unwrap(), w.unwrap());
            assert!((m.t - 1.0).abs() < 1e-6 && (w.t - 1.0).abs() < 1e-6);
            assert!((m.u - 0.25).abs() < 1e-6 && (w.u - 0.25).abs() < 1e-6);
            assert!((m.v - 0.25).abs() < 1e-6 && (w.v - 0.25).abs() < 1e-6);
        }
    }

    #[test]
    fn misses_outside_and_behind() {
        let r = Ray::infinite(Vec3::new(0.75, 0.75, 1.0), -Vec3::Z);
        assert_eq!(both(&r), (None, None));
        let r = Ray::infinite(Vec3::new(0.25, 0.25, 1.0), Vec3::Z);
        assert_eq!(both(&r), (None, None));
    }

    #[test]
    fn tmin_exclusive_tmax_inclusive() {
        let r = Ray::new(Vec3::new(0.25, 0.25, 1.0), -Vec3::Z, 0.0, 1.0);
        let (m, w) = both(&r);
        assert!(m.is_some() && w.is_some());
        let r = Ray::new(Vec3::new(0.25, 0.25, 1.0), -Vec3::Z, 1.0, 2.0);
        assert_eq!(both(&r), (None, None));
    }

    #[test]
    fn watertight_hits_exact_vertex_and_edge() {
        // Through the vertex v0 and through the middle of edge v0-v1.
        for o in [Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.5, 0.0, 1.0)] {
            let r = Ray::infinite(o, -Vec3::Z);
            let t = tri();
            assert!(Watertight::intersect(&Watertight::prepare(&r), &t, &r, r.tmax).is_some());
        }
    }

    /// The distance along `r` to the plane of `tri`'s (f32) vertices, in f64.
    fn plane_t_f64(tri: &Triangle, r: &Ray) -> f64 {
        let n = tri.normal_f64();
        let (o, d) = (r.origin.as_dvec3(), r.dir.as_dvec3());
        n.dot(tri.v0.as_dvec3() - o) / n.dot(d)
    }

    fn tilt() -> glam::Mat3 {
        glam::Mat3::from_axis_angle(Vec3::new(1.0, 2.0, 3.0).normalize(), 0.7)
    }

    #[test]
    fn watertight_t_on_slivers_is_the_planes() {
        // Slivers of aspect 10⁴ to 10⁶ in a tilted plane, hit from above
        // at points inside them: t within 10⁻⁶ (relative) of the f64
        // plane's, where the paper's t is off by up to 10⁻¹.
        let mut rng = crate::scene::Pcg32::new(11, 5);
        let r = tilt();
        let mut hits = 0;
        for _ in 0..400 {
            let width = 10f32.powf(-4.0 - 2.0 * rng.next_f32());
            let tri = Triangle::new(
                Vec3::ZERO,
                r * Vec3::new(1.0, 0.0, 0.0),
                r * Vec3::new(1.0, width, 0.0),
            );
            let (s, w) = (rng.range_f32(0.1, 0.9), rng.range_f32(0.2, 0.8));
            let target = r * Vec3::new(s, s * w * width, 0.0);
            let lean = Vec3::new(rng.range_f32(-0.3, 0.3), rng.range_f32(-0.3, 0.3), 1.0);
            let o = target + r * lean;
            let ray = Ray::infinite(o, target - o);
            if let Some(h) = Watertight::intersect(&Watertight::prepare(&ray), &tri, &ray, ray.tmax)
            {
                hits += 1;
                let t_ref = plane_t_f64(&tri, &ray);
                let err = (h.t as f64 - t_ref).abs() / t_ref;
                assert!(err <= 1e-6, "width {width}: t {} against {t_ref}", h.t);
            }
        }
        // Targets are rounded to f32, so the thinnest slivers may be missed.
        assert!(hits >= 300, "only {hits} of 400 rays hit");
    }

    #[test]
    fn watertight_grazing_t_lies_in_the_triangles_box() {
        // Rays at 10⁻⁷ to 10⁻⁵ to a small triangle wholly ahead of them.
        // The plane's t is rounding over `sin α` there (off by up to 10⁻¹,
        // in front of the origin or behind it); the test's t must lie in
        // the ray's interval through the triangle's box, as the slab test
        // computes it, bit for bit. At these angles the projected
        // triangle is as thin as the rounding of its coordinates, so hit or
        // miss is the paper's coin flip: only hits are checked, and most
        // rays must hit.
        let mut rng = crate::scene::Pcg32::new(12, 5);
        let r = tilt();
        let size = 0.03;
        let tri = Triangle::new(
            r * Vec3::ZERO,
            r * Vec3::new(size, 0.0, 0.0),
            r * Vec3::new(0.0, size, 0.0),
        );
        let mut hits = 0;
        for _ in 0..400 {
            let alpha = 10f32.powf(-5.0 - 2.0 * rng.next_f32());
            let phi = rng.range_f32(0.0, std::f32::consts::TAU);
            let d = r * Vec3::new(phi.cos(), phi.sin(), -alpha.tan()).normalize();
            // The origin from the rounded direction, in f64, so the ray
            // passes within rounding of the centroid.
            let target = r * Vec3::new(size / 3.0, size / 3.0, 0.0);
            let o = (target.as_dvec3() - d.as_dvec3() * 0.2).as_vec3();
            let ray = Ray::infinite(o, d);
            let (near, far) = tri.bounds().slab_interval(&ray);
            if let Some(h) = Watertight::intersect(&Watertight::prepare(&ray), &tri, &ray, ray.tmax)
            {
                hits += 1;
                assert!(
                    near <= h.t && h.t <= far,
                    "alpha {alpha}: t {} outside the box's interval {near}..{far}",
                    h.t
                );
            }
        }
        assert!(hits >= 200, "only {hits} of 400 rays hit");
    }

    #[test]
    fn degenerate_and_nan_never_hit() {
        let degenerate = [
            Triangle::new(Vec3::ZERO, Vec3::ZERO, Vec3::ZERO),
            Triangle::new(Vec3::ZERO, Vec3::X, Vec3::X * 2.0),
            Triangle::new(Vec3::ZERO, Vec3::X, Vec3::X),
            Triangle::new(Vec3::new(f32::NAN, 0.0, 0.0), Vec3::X, Vec3::Y),
        ];
        let rays = [
            Ray::infinite(Vec3::new(0.0, 0.0, 1.0), -Vec3::Z),
            Ray::infinite(Vec3::new(0.5, 0.0, 1.0), -Vec3::Z),
            Ray::infinite(Vec3::new(-1.0, 0.0, 0.0), Vec3::X),
        ];
        for t in &degenerate {
            for r in &rays {
                assert_eq!(
                    MollerTrumbore::intersect(&(), t, r, r.tmax),
                    None,
                    "{t:?} {r:?}"
                );
                assert_eq!(
                    Watertight::intersect(&Watertight::prepare(r), t, r, r.tmax),
                    None,
                    "{t:?} {r:?}"
                );
            }
        }
    }

    #[test]
    fn validate_names_the_primitive() {
        let bad = Triangle::new(Vec3::new(0.0, f32::INFINITY, 0.0), Vec3::X, Vec3::Y);
        assert_eq!(bad.validate(7), Err(GeometryError::NonFinite { index: 7 }));
        assert_eq!(tri().validate(0), Ok(()));
    }

    /// Points of `t` from a barycentric lattice of 16 steps, corners and
    /// edges included, exact in f64 (the steps are powers of two).
    fn lattice(t: &Triangle) -> Vec<glam::DVec3> {
        let [a, b, c] = t.vertices().map(|v| v.as_dvec3());
        let mut points = Vec::new();
        for i in 0..=16 {
            for j in 0..=16 - i {
                let (u, v) = (i as f64 / 16.0, j as f64 / 16.0);
                points.push(a + (b - a) * u + (c - a) * v);
            }
        }
        points
    }

    fn holds(b: &Aabb, p: glam::DVec3) -> bool {
        b.min.as_dvec3().cmple(p).all() && b.max.as_dvec3().cmpge(p).all()
    }

    #[test]
    fn a_cut_triangle_gives_each_side_its_part_box() {
        let t = Triangle::new(
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 2.0, 1.0),
        );
        let (below, above) = t.split_bounds(&t.bounds(), 0, 1.0);
        // Left of x = 1: the vertices at x = 0 and the crossings (1, 0, 0)
        // and (1, 1, 0.5); right: the vertex at x = 2 and the crossings.
        assert_eq!(below.min, Vec3::ZERO);
        assert_eq!((below.max.x, below.max.y, below.max.z), (1.0, 2.0, 1.0));
        assert_eq!(above.min.x, 1.0);
        assert_eq!(above.max.x, 2.0);
        // The crossing (1, 1, 0.5), widened by its rounding bound.
        assert!(above.max.y >= 1.0 && above.max.y <= 1.0 + 1e-5, "{above:?}");
        assert!(above.max.z >= 0.5 && above.max.z <= 0.5 + 1e-5, "{above:?}");
        assert_eq!((above.min.y, above.min.z), (0.0, 0.0));
        // A plane past the triangle leaves one side empty; a vertex on the
        // plane is on both sides.
        assert_eq!(t.split_bounds(&t.bounds(), 0, 3.0).1, Aabb::EMPTY);
        let (b, a) = t.split_bounds(&t.bounds(), 0, 2.0);
        assert_eq!(b, t.bounds());
        assert_eq!(
            a,
            Aabb::new(Vec3::new(2.0, 0.0, 0.0), Vec3::new(2.0, 0.0, 0.0))
        );
    }

    /// The property the spatial-split builder needs: every point of the
    /// triangle inside the clip box lies in the box of its side, and each
    /// side's box lies within the clip box on that side, for random
    /// triangles (slivers and far offsets among them), clip boxes and planes.
    #[test]
    fn split_bounds_hold_every_clipped_point() {
        let mut rng = crate::scene::Pcg32::new(41, 3);
        for case in 0..3000 {
            let (offset, scale) = match case % 3 {
                0 => (0.0, 1.0),
                1 => (1.0e5, 1.0),
                _ => (-3.0, 1.0e-3),
            };
            let mut v = || {
                Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 4.0 * scale
                    + Vec3::splat(offset)
            };
            let mut t = Triangle::new(v(), v(), v());
            if case % 7 == 0 {
                t.v2 = t.v0 + (t.v1 - t.v0) * 0.5 + Vec3::splat(1e-4 * scale);
            }
            let b = t.bounds();
            let (c0, c1) = (v(), v());
            let clip = Aabb::new(c0.min(c1), c0.max(c1)).union(&Aabb::from_point(b.center()));
            let clip = clip.intersection(&b);
            let axis = case % 3;
            let pos = b.min[axis] + (b.max[axis] - b.min[axis]) * rng.next_f32();
            let (below, above) = t.split_bounds(&clip, axis, pos);
            for (side, part) in [(0, below), (1, above)] {
                assert!(
                    clip.contains_box(&part),
                    "case {case}: {part:?} outside {clip:?}"
                );
                let wrong = if side == 0 {
                    part.max[axis] > pos
                } else {
                    part.min[axis] < pos
                };
                assert!(
                    part.is_empty() || !wrong,
                    "case {case}: side {side} crosses the plane"
                );
            }
            for p in lattice(&t) {
                if !holds(&clip, p) {
                    continue;
                }
                let pos = pos as f64;
                if p[axis] <= pos {
                    assert!(
                        holds(&below, p),
                        "case {case}: {p:?} not below in {below:?}"
                    );
                }
                if p[axis] >= pos {
                    assert!(
                        holds(&above, p),
                        "case {case}: {p:?} not above in {above:?}"
                    );
                }
            }
        }
    }

    /// The one-pass slab parts hold every clipped point of their slab and
    /// stay within the clip box and the slab, for random triangles, clip
    /// boxes and 1 to 15 planes.
    #[test]
    fn slab_bounds_hold_every_point_of_their_slab() {
        let mut rng = crate::scene::Pcg32::new(43, 5);
        for case in 0..2000 {
            let (offset, scale) = [(0.0, 1.0), (1.0e5, 1.0), (-3.0, 1.0e-3)][case % 3];
            let mut v = || {
                Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 4.0 * scale
                    + Vec3::splat(offset)
            };
            let t = Triangle::new(v(), v(), v());
            let b = t.bounds();
            let (c0, c1) = (v(), v());
            let clip = Aabb::new(c0.min(c1), c0.max(c1))
                .union(&Aabb::from_point(b.center()))
                .intersection(&b);
            let axis = (case / 3) % 3;
            let count = 1 + case % 15;
            let (lo, extent) = (clip.min[axis], clip.max[axis] - clip.min[axis]);
            let planes: Vec<f32> = (1..=count)
                .map(|k| lo + extent * k as f32 / (count + 1) as f32)
                .collect();
            let mut parts = vec![None; count + 1];
            t.slab_bounds(&clip, axis, &planes, |k, part| {
                assert!(
                    parts[k].replace(part).is_none(),
                    "case {case}: slab {k} twice"
                );
            });
            let parts: Vec<Aabb> = parts.into_iter().map(|p| p.unwrap()).collect();
            for (k, part) in parts.iter().enumerate() {
                let slab_lo = if k == 0 {
                    f32::NEG_INFINITY
                } else {
                    planes[k - 1]
                };
                let slab_hi = planes.get(k).copied().unwrap_or(f32::INFINITY);
                assert!(
                    clip.contains_box(part),
                    "case {case}: slab {k} outside the clip"
                );
                assert!(
                    part.is_empty() || (part.min[axis] >= slab_lo && part.max[axis] <= slab_hi),
                    "case {case}: slab {k} leaves its slab"
                );
                for p in lattice(&t) {
                    let x = p[axis];
                    if holds(&clip, p) && slab_lo as f64 <= x && x <= slab_hi as f64 {
                        assert!(holds(part, p), "case {case}: {p:?} not in slab {k}");
                    }
                }
            }
        }
    }
}
