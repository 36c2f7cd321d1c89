//! The box of the part of a primitive inside a voxel: what the kd-tree's
//! SAH counts and how its build decides which children a primitive goes
//! to, the "perfect splits" of Wald and Havran 2006 (after Havran's split
//! clipping): a triangle's box shrinks to the box of the polygon it leaves
//! inside the voxel, so a long, thin triangle across many voxels does not
//! count in the children it only passes by in its box.

use crate::aabb::Aabb;
use crate::geometry::{Sphere, Triangle};
use crate::grid::CellOverlap;
use glam::{DVec3, Vec3};

/// A primitive the kd-tree can clip to a voxel.
pub trait KdClip: CellOverlap {
    /// The box of the primitive's points inside the closed box `b`, or
    /// `None` when the primitive misses `b`. May err only towards a larger
    /// box (or `Some` for a miss): a primitive left out of a leaf it meets
    /// would lose its hits there.
    fn clipped_bounds(&self, b: &Aabb) -> Option<Aabb>;
}

impl KdClip for Triangle {
    /// Sutherland and Hodgman 1974 ("Reentrant polygon clipping"), against
    /// the box's six planes in f64, closed (points on a plane are kept), so
    /// a triangle that only touches the box keeps the touching point. The
    /// polygon's box is rounded outwards to f32 and cut to `b`.
    fn clipped_bounds(&self, b: &Aabb) -> Option<Aabb> {
        let mut poly = Polygon::triangle([self.v0, self.v1, self.v2]);
        let (lo, hi) = (b.min.as_dvec3(), b.max.as_dvec3());
        for a in 0..3 {
            poly = poly.keep(a, lo[a], true);
            poly = poly.keep(a, hi[a], false);
            if poly.n == 0 {
                return None;
            }
        }
        let pts = &poly.p[..poly.n];
        let mn = pts.iter().fold(DVec3::INFINITY, |m, p| m.min(*p));
        let mx = pts.iter().fold(DVec3::NEG_INFINITY, |m, p| m.max(*p));
        let out = Aabb::new(
            Vec3::new(down(mn.x), down(mn.y), down(mn.z)).max(b.min),
            Vec3::new(up(mx.x), up(mx.y), up(mx.z)).min(b.max),
        );
        Some(out)
    }
}

impl KdClip for Sphere {
    /// The sphere's box cut by `b`, where the sphere meets `b` (Arvo 1990).
    fn clipped_bounds(&self, b: &Aabb) -> Option<Aabb> {
        if !self.overlaps_box(b) {
            return None;
        }
        let s = crate::geometry::Primitive::bounds(self);
        Some(Aabb::new(s.min.max(b.min), s.max.min(b.max)))
    }
}

/// The nearest f32 at or below `x`.
fn down(x: f64) -> f32 {
    let f = x as f32;
    if f as f64 > x { f.next_down() } else { f }
}

/// The nearest f32 at or above `x`.
fn up(x: f64) -> f32 {
    let f = x as f32;
    if (f as f64) < x { f.next_up() } else { f }
}

/// A convex polygon of at most 9 points: a triangle clipped by six planes
/// gains at most one point per plane.
#[derive(Clone, Copy)]
struct Polygon {
    p: [DVec3; 9],
    n: usize,
}

impl Polygon {
    fn triangle(v: [Vec3; 3]) -> Self {
        let mut p = [DVec3::ZERO; 9];
        for (q, v) in p.iter_mut().zip(v) {
            *q = v.as_dvec3();
        }
        Polygon { p, n: 3 }
    }

    /// The part on the kept side of the plane `x[axis] = plane`: at or
    /// above it for `above`, at or below it otherwise.
    fn keep(&self, axis: usize, plane: f64, above: bool) -> Polygon {
        let inside = |q: &DVec3| {
            if above {
                q[axis] >= plane
            } else {
                q[axis] <= plane
            }
        };
        let mut out = Polygon {
            p: [DVec3::ZERO; 9],
            n: 0,
        };
        let mut push = |q: DVec3| {
            // Cannot overflow: each plane adds at most one point to a
            // convex polygon; guard anyway against degenerate input.
            if out.n < out.p.len() {
                out.p[out.n] = q;
                out.n += 1;
            }
        };
        for i in 0..self.n {
            let (a, b) = (self.p[i], self.p[(i + 1) % self.n]);
            let (ia, ib) = (inside(&a), inside(&b));
            if ia {
                push(a);
            }
            if ia != ib {
                let s = (plane - a[axis]) / (b[axis] - a[axis]);
                let mut q = a + (b - a) * s;
                q[axis] = plane;
                push(q);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit() -> Aabb {
        Aabb::new(Vec3::ZERO, Vec3::ONE)
    }

    #[test]
    fn a_triangle_inside_keeps_its_box_and_one_outside_is_none() {
        let t = Triangle::new(
            Vec3::new(0.1, 0.2, 0.3),
            Vec3::new(0.9, 0.2, 0.3),
            Vec3::new(0.5, 0.8, 0.6),
        );
        assert_eq!(t.clipped_bounds(&unit()), Some(t_bounds(&t)));
        let far = Triangle::new(
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(3.0, 0.0, 0.0),
            Vec3::new(2.0, 1.0, 0.0),
        );
        assert_eq!(far.clipped_bounds(&unit()), None);
    }

    fn t_bounds(t: &Triangle) -> Aabb {
        crate::geometry::Primitive::bounds(t)
    }

    #[test]
    fn a_long_diagonal_triangle_clips_to_the_part_inside() {
        // From (−1, −1) to (3, 3) in the plane z = 0.5, thin across the
        // diagonal: its box is [−1, 3]², the part in the unit box [0, 1]²
        // on the diagonal.
        let t = Triangle::new(
            Vec3::new(-1.0, -1.0, 0.5),
            Vec3::new(3.0, 3.0, 0.5),
            Vec3::new(3.0, 3.01, 0.5),
        );
        let c = t.clipped_bounds(&unit()).unwrap();
        assert!(c.min.x >= 0.0 && c.max.x <= 1.0 && c.min.z == 0.5 && c.max.z == 0.5);
        // A thin triangle along x + y = 0.6 misses the box [0, 0.25]³,
        // where x + y ≤ 0.5, though its own box overlaps it.
        let miss = Triangle::new(
            Vec3::new(0.6, 0.0, 0.1),
            Vec3::new(0.0, 0.6, 0.1),
            Vec3::new(0.6, 0.01, 0.1),
        );
        let half = Aabb::new(Vec3::ZERO, Vec3::splat(0.25));
        assert!(crate::grid::overlap::boxes_overlap(&t_bounds(&miss), &half));
        assert_eq!(miss.clipped_bounds(&half), None);
    }

    #[test]
    fn a_triangle_touching_a_face_keeps_the_touching_part() {
        let t = Triangle::new(
            Vec3::new(1.0, 0.2, 0.2),
            Vec3::new(2.0, 0.2, 0.2),
            Vec3::new(1.0, 0.8, 0.8),
        );
        let c = t.clipped_bounds(&unit()).unwrap();
        assert_eq!((c.min.x, c.max.x), (1.0, 1.0));
        assert_eq!((c.min.y, c.max.y), (0.2, 0.8));
    }

    #[test]
    fn a_sphere_is_its_box_cut_by_the_voxel() {
        let s = Sphere::new(Vec3::new(1.0, 0.5, 0.5), 0.25);
        let c = s.clipped_bounds(&unit()).unwrap();
        assert_eq!(
            c,
            Aabb::new(Vec3::new(0.75, 0.25, 0.25), Vec3::new(1.0, 0.75, 0.75))
        );
        let outside = Sphere::new(Vec3::new(1.9, 1.9, 1.9), 1.0);
        assert_eq!(outside.clipped_bounds(&unit()), None);
    }
}
