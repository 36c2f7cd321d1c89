//! Axis-aligned boxes and the ray–box slab test of Williams, Barrus, Morley
//! and Shirley 2005 ("An efficient and robust ray-box intersection
//! algorithm"), which picks each slab's near and far plane from the ray's
//! stored sign bits instead of comparing and swapping.
//!
//! Robustness, decided on purpose:
//! - The box is **closed**. A ray whose direction component is `±0` and whose
//!   origin lies exactly on that slab's plane computes `0 · ∞ = NaN` for the
//!   plane distance. `f32::max`/`f32::min` return the non-NaN operand, so such
//!   an axis drops out of the interval: the ray counts as inside the slab,
//!   which is right for a closed box. An origin strictly outside the slab gives
//!   `±∞` and a miss, strictly inside gives `(-∞, +∞)`. No NaN reaches the
//!   result.
//! - The far distance is scaled by `1 + 2γ(3)` (Ize 2013, "Robust BVH Ray
//!   Traversal"; pbrt-v4 does the same), which covers the rounding of the
//!   subtraction and the multiplication, so the test is conservative: a ray
//!   that touches the box in exact arithmetic is never rejected by rounding.
//!   The scale is applied after clipping to `tmax`, so a box whose entry
//!   rounds a hair beyond the closest hit so far is still visited: a
//!   primitive tied with that hit (same t, on a shared edge) is always
//!   tested, and the tie rule (lower id) decides, whatever the visit order.

use crate::ray::Ray;
use glam::Vec3;

/// `γ(n) = nε / (1 − nε)` with `ε = 2^-24`, the bound on the relative error of
/// `n` rounded f32 operations (Higham; pbrt-v4 §6.8).
pub const fn gamma(n: u32) -> f32 {
    let e = f32::EPSILON * 0.5;
    (n as f32 * e) / (1.0 - n as f32 * e)
}

/// The factor applied to the far slab distance: `1 + 2γ(3)`.
pub const FAR_SCALE: f32 = 1.0 + 2.0 * gamma(3);

/// An axis-aligned box. The empty box has `min = +inf`, `max = -inf`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Default for Aabb {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    #[inline]
    pub fn new(min: Vec3, max: Vec3) -> Self {
        Aabb { min, max }
    }

    #[inline]
    pub fn from_point(p: Vec3) -> Self {
        Aabb { min: p, max: p }
    }

    #[inline]
    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    #[inline]
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// The box both boxes hold; [`Aabb::EMPTY`] when they do not overlap
    /// (touching faces overlap in a flat box).
    #[inline]
    pub fn intersection(&self, o: &Aabb) -> Aabb {
        let b = Aabb {
            min: self.min.max(o.min),
            max: self.max.min(o.max),
        };
        if b.is_empty() { Aabb::EMPTY } else { b }
    }

    /// This box cut by the increasing `planes` on `axis` into consecutive
    /// slabs: `part(k, box)` for each slab `k` in `0..=planes.len()`, slab
    /// `k` between `planes[k - 1]` and `planes[k]` (this box's own faces at
    /// the ends).
    pub fn cut_slabs(&self, axis: usize, planes: &[f32], mut part: impl FnMut(usize, Aabb)) {
        let mut rest = *self;
        for (k, &pos) in planes.iter().enumerate() {
            let (below, above) = rest.cut(axis, pos);
            part(k, below);
            rest = above;
        }
        part(planes.len(), rest);
    }

    /// This box cut by the plane `x[axis] = pos`: the part at or below the
    /// plane and the part at or above it, each [`Aabb::EMPTY`] where the
    /// box does not reach that side.
    #[inline]
    pub fn cut(&self, axis: usize, pos: f32) -> (Aabb, Aabb) {
        let (mut below, mut above) = (*self, *self);
        below.max[axis] = below.max[axis].min(pos);
        above.min[axis] = above.min[axis].max(pos);
        let empty_if = |b: Aabb| if b.is_empty() { Aabb::EMPTY } else { b };
        (empty_if(below), empty_if(above))
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x || self.min.y > self.max.y || self.min.z > self.max.z
    }

    #[inline]
    pub fn extent(&self) -> Vec3 {
        if self.is_empty() {
            Vec3::ZERO
        } else {
            self.max - self.min
        }
    }

    #[inline]
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Half the surface area (enough for SAH ratios); 0 for an empty box.
    #[inline]
    pub fn half_area(&self) -> f32 {
        let e = self.extent();
        e.x * e.y + e.y * e.z + e.z * e.x
    }

    /// Length of the diagonal; 0 for an empty box.
    #[inline]
    pub fn diagonal(&self) -> f32 {
        self.extent().length()
    }

    /// The axis (0, 1, 2) of largest extent.
    #[inline]
    pub fn largest_axis(&self) -> usize {
        let e = self.extent();
        if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        }
    }

    #[inline]
    pub fn contains_box(&self, o: &Aabb) -> bool {
        o.is_empty() || (self.min.cmple(o.min).all() && self.max.cmpge(o.max).all())
    }

    /// Corner `0` is `min`, corner `1` is `max` (indexable by a sign bit).
    #[inline]
    pub fn corner(&self, i: u8) -> Vec3 {
        if i == 0 { self.min } else { self.max }
    }

    /// Williams et al. slab test. Returns the entry distance when the ray's
    /// `[tmin, tmax]` overlaps the box (both ends closed, see module docs).
    #[inline(always)]
    pub fn intersect(&self, ray: &Ray, tmax: f32) -> Option<f32> {
        let (near, far) = self.slab_interval(ray);
        let t0 = near.max(ray.tmin);
        let t1 = far.min(tmax) * FAR_SCALE;
        if t0 <= t1 { Some(t0) } else { None }
    }

    /// The ray's span in the box, `[t₀, t₁]`, or `None` if it misses it:
    /// the slab interval clipped to the ray's interval, its far end padded
    /// relative to its magnitude (also right for a negative far distance)
    /// and kept finite, so a ray that never leaves the box (every moving
    /// component denormal) still ends a walk. Where grids and kd-trees
    /// start their walks.
    #[inline(always)]
    pub fn span(&self, ray: &Ray) -> Option<(f32, f32)> {
        let (near, far) = self.slab_interval(ray);
        let t0 = near.max(ray.tmin);
        let t1 = (far + far.abs() * (FAR_SCALE - 1.0))
            .min(ray.tmax)
            .min(f32::MAX);
        (t0 <= t1).then_some((t0, t1))
    }

    /// The unclipped slab interval `(t_near, t_far)`, planes chosen by sign
    /// bits. NaN plane distances (`0 · ∞`) drop out of the max/min.
    #[inline(always)]
    pub fn slab_interval(&self, ray: &Ray) -> (f32, f32) {
        let b = [self.min, self.max];
        let s = ray.sign;
        let o = ray.origin;
        let inv = ray.inv_dir;
        let tx0 = (b[s[0] as usize].x - o.x) * inv.x;
        let tx1 = (b[1 - s[0] as usize].x - o.x) * inv.x;
        let ty0 = (b[s[1] as usize].y - o.y) * inv.y;
        let ty1 = (b[1 - s[1] as usize].y - o.y) * inv.y;
        let tz0 = (b[s[2] as usize].z - o.z) * inv.z;
        let tz1 = (b[1 - s[2] as usize].z - o.z) * inv.z;
        let near = f32::NEG_INFINITY.max(tx0).max(ty0).max(tz0);
        let far = f32::INFINITY.min(tx1).min(ty1).min(tz1);
        (near, far)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit() -> Aabb {
        Aabb::new(Vec3::ZERO, Vec3::ONE)
    }

    #[test]
    fn hits_and_misses() {
        let r = Ray::infinite(Vec3::new(0.5, 0.5, -1.0), Vec3::Z);
        assert_eq!(unit().intersect(&r, r.tmax), Some(1.0));
        let r = Ray::infinite(Vec3::new(1.5, 0.5, -1.0), Vec3::Z);
        assert_eq!(unit().intersect(&r, r.tmax), None);
        // Behind the origin.
        let r = Ray::infinite(Vec3::new(0.5, 0.5, 2.0), Vec3::Z);
        assert_eq!(unit().intersect(&r, r.tmax), None);
        // Inside: entry clipped to tmin.
        let r = Ray::infinite(Vec3::splat(0.5), Vec3::new(1.0, -2.0, 0.3));
        assert_eq!(unit().intersect(&r, r.tmax), Some(0.0));
    }

    #[test]
    fn zero_components_of_both_signs_lying_in_a_face_hit() {
        // The ray travels inside the x = 1 face plane (closed box): hit.
        for dx in [0.0f32, -0.0] {
            for dy in [0.0f32, -0.0] {
                let r = Ray::infinite(Vec3::new(1.0, 0.5, -3.0), Vec3::new(dx, dy, 1.0));
                assert_eq!(
                    unit().intersect(&r, r.tmax),
                    Some(3.0),
                    "dx={dx:?} dy={dy:?}"
                );
                // Just outside the face plane: miss, no NaN.
                let r = Ray::infinite(Vec3::new(1.000001, 0.5, -3.0), Vec3::new(dx, dy, 1.0));
                assert_eq!(unit().intersect(&r, r.tmax), None);
                // Along an edge of the box (x = 1, y = 0).
                let r = Ray::infinite(Vec3::new(1.0, 0.0, -3.0), Vec3::new(dx, dy, 1.0));
                assert_eq!(unit().intersect(&r, r.tmax), Some(3.0));
            }
        }
    }

    #[test]
    fn flat_box_is_hit_across_and_along() {
        let flat = Aabb::new(Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 1.0));
        let r = Ray::infinite(Vec3::new(0.5, 1.0, 0.5), -Vec3::Y);
        assert_eq!(flat.intersect(&r, r.tmax), Some(1.0));
        let r = Ray::infinite(Vec3::new(-1.0, 0.0, 0.5), Vec3::X);
        assert_eq!(flat.intersect(&r, r.tmax), Some(1.0));
    }

    #[test]
    fn respects_tmax_inclusive() {
        let r = Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::Z, 0.0, 1.0);
        assert_eq!(unit().intersect(&r, r.tmax), Some(1.0));
        let r = Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::Z, 0.0, 0.99);
        assert_eq!(unit().intersect(&r, r.tmax), None);
    }

    #[test]
    fn far_padding_keeps_grazing_exit_conservative() {
        // A long ray that exits through a corner: the padded far distance must
        // not fall below the exact near distance.
        let b = Aabb::new(Vec3::splat(1.0e6), Vec3::splat(1.0e6 + 1.0));
        let o = Vec3::new(0.0, 0.0, 0.0);
        let d = (b.max - o).normalize();
        let r = Ray::infinite(o, d);
        assert!(b.intersect(&r, r.tmax).is_some());
    }
}
