//! The builders' view of one primitive: its box and its input id in 32
//! bytes, held in one array that the builders partition in place, so every
//! pass over a range reads memory in order instead of gathering through an
//! index array (the primitive references of Wald 2007, "On fast
//! construction of SAH-based bounding volume hierarchies", laid out as
//! Embree's builders lay them out, Wald et al. 2014).

use crate::aabb::Aabb;
use glam::{Vec4, Vec4Swizzles};

/// A primitive's box with its id in the fourth lane of the lower corner.
/// The fourth lanes are never read as numbers: every box operation uses the
/// first three, so the id's bits ride along untouched.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(crate) struct PrimRef {
    lower: Vec4,
    upper: Vec4,
}

const _: () = assert!(size_of::<PrimRef>() == 32);

impl PrimRef {
    #[inline]
    pub fn new(bounds: &Aabb, id: u32) -> Self {
        PrimRef {
            lower: bounds.min.extend(f32::from_bits(id)),
            upper: bounds.max.extend(0.0),
        }
    }

    #[inline]
    pub fn id(&self) -> u32 {
        self.lower.w.to_bits()
    }

    /// The box.
    #[inline]
    pub fn bounds(&self) -> Aabb {
        Aabb::new(self.lower.truncate(), self.upper.truncate())
    }

    /// The box's centre, `(min + max) * 0.5` lane by lane, so it has the
    /// same bits as [`Aabb::center`]. The fourth lane is meaningless.
    #[inline]
    pub fn center(&self) -> Vec4 {
        (self.lower + self.upper) * 0.5
    }
}

/// A box grown four lanes at a time, for the builders' inner loops; the
/// fourth lane is meaningless.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Bounds4 {
    lower: Vec4,
    upper: Vec4,
}

impl Bounds4 {
    pub const EMPTY: Bounds4 = Bounds4 {
        lower: Vec4::splat(f32::INFINITY),
        upper: Vec4::splat(f32::NEG_INFINITY),
    };

    #[inline]
    pub fn grow_box(&mut self, r: &PrimRef) {
        self.lower = self.lower.min(r.lower);
        self.upper = self.upper.max(r.upper);
    }

    #[inline]
    pub fn grow_aabb(&mut self, b: &Aabb) {
        self.lower = self.lower.min(b.min.extend(0.0));
        self.upper = self.upper.max(b.max.extend(0.0));
    }

    #[inline]
    pub fn grow_point(&mut self, p: Vec4) {
        self.lower = self.lower.min(p);
        self.upper = self.upper.max(p);
    }

    #[inline]
    pub fn union(&self, o: &Bounds4) -> Bounds4 {
        Bounds4 {
            lower: self.lower.min(o.lower),
            upper: self.upper.max(o.upper),
        }
    }

    /// Half the surface area of a box that holds at least one primitive:
    /// the bits [`Aabb::half_area`] gives, `(xy + yz) + zx` in that order.
    #[inline]
    pub fn half_area_of_filled(&self) -> f32 {
        let e = self.upper - self.lower;
        let p = e * e.yzxw();
        (p.x + p.y) + p.z
    }

    #[inline]
    pub fn aabb(&self) -> Aabb {
        Aabb::new(self.lower.truncate(), self.upper.truncate())
    }
}

/// The box and the centroid box of `refs`.
pub(crate) fn bounds_of(refs: &[PrimRef]) -> (Aabb, Aabb) {
    let mut boxes = Bounds4::EMPTY;
    let mut centers = Bounds4::EMPTY;
    for r in refs {
        boxes.grow_box(r);
        centers.grow_point(r.center());
    }
    (boxes.aabb(), centers.aabb())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn ids_and_centres_survive_the_packing() {
        let b = Aabb::new(Vec3::new(-1.0, 0.5, 2.0), Vec3::new(3.0, 0.75, 2.0));
        for id in [0, 1, 0x7f80_0001, u32::MAX] {
            let r = PrimRef::new(&b, id);
            assert_eq!(r.id(), id);
            assert_eq!(r.center().truncate(), b.center());
            let mut grown = Bounds4::EMPTY;
            grown.grow_box(&r);
            assert_eq!(grown.aabb(), b);
            assert_eq!(
                grown.half_area_of_filled().to_bits(),
                b.half_area().to_bits()
            );
        }
    }

    #[test]
    fn bounds_of_is_the_union_of_boxes_and_of_centres() {
        let boxes = [
            Aabb::new(Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 1.0)),
            Aabb::new(Vec3::new(-2.0, 3.0, 0.5), Vec3::new(-1.0, 4.0, 0.5)),
        ];
        let refs: Vec<PrimRef> = (0..2).map(|i| PrimRef::new(&boxes[i], i as u32)).collect();
        let (all, centers) = bounds_of(&refs);
        assert_eq!(all, boxes[0].union(&boxes[1]));
        let mut c = Aabb::from_point(boxes[0].center());
        c.grow(boxes[1].center());
        assert_eq!(centers, c);
    }
}
