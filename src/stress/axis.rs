//! Axis-parallel rays: direction components of `+0` and `−0` (one or two of
//! them; three make the zero direction, an invalid ray), and rays lying
//! exactly in the planes where boxes and cells have faces: BVH boxes have
//! their faces at vertex coordinates, the grid's cells at `min + i · size`.

use super::{Expect, StressCase, StressSize, rng};
use crate::aabb::Aabb;
use crate::geometry::Primitive;
use crate::grid::{GridParams, Linear, build};
use crate::ray::Ray;
use crate::scene::{Pcg32, triangle_soup};
use glam::Vec3;

const SOUP: usize = 3000;

pub fn cases(size: StressSize) -> Vec<StressCase> {
    vec![zeros(size), box_faces(size), cell_planes(size)]
}

fn signed_zero(rng: &mut Pcg32) -> f32 {
    if rng.next_u32() & 1 == 0 { 0.0 } else { -0.0 }
}

fn unit(rng: &mut Pcg32) -> f32 {
    if rng.next_u32() & 1 == 0 { 1.0 } else { -1.0 }
}

/// A direction with `zeros` components of `±0` (random signs, random axes)
/// and the others random non-zero.
fn direction(rng: &mut Pcg32, zeros: usize) -> Vec3 {
    let mut d = [0f32; 3];
    let skip = (rng.next_u32() % 3) as usize;
    for (a, c) in d.iter_mut().enumerate() {
        let zero = match zeros {
            0 => false,
            1 => a == skip,
            2 => a != skip,
            _ => true,
        };
        *c = if zero {
            signed_zero(rng)
        } else {
            unit(rng) * rng.range_f32(0.05, 1.0)
        };
    }
    Vec3::from_array(d)
}

/// Rays with `±0` components on a triangle soup, from outside and inside
/// the unit cube; every 16th direction is `(±0, ±0, ±0)` and must miss.
fn zeros(size: StressSize) -> StressCase {
    let mut c = StressCase::new("axis-zeros", triangle_soup(SOUP, 11));
    let mut rng = rng(&c.name);
    for i in 0..size.rays() {
        let zeros = if i % 16 == 15 { 3 } else { 1 + i % 2 };
        let d = direction(&mut rng, zeros);
        let mut o = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        // Half the rays start outside: step back along the ray.
        if i % 4 < 2 && zeros < 3 {
            o -= d.normalize() * 2.0;
        }
        let expect = if zeros == 3 {
            Expect::Miss
        } else {
            Expect::Any
        };
        c.push(Ray::infinite(o, d), expect);
    }
    c
}

/// Rays lying in the planes of triangles' box faces (a vertex coordinate on
/// each `±0` axis), aimed across the triangle's box; with two `±0`
/// components the ray runs along a box edge, or through a vertex.
fn box_faces(size: StressSize) -> StressCase {
    let tris = triangle_soup(SOUP, 12);
    let mut c = StressCase::new("box-faces", tris);
    let mut rng = rng(&c.name);
    for _ in 0..size.rays() {
        let t = c.tris[(rng.next_u32() as usize) % c.tris.len()];
        let b = t.bounds();
        let verts = t.vertices();
        let zeros = 1 + (rng.next_u32() % 2) as usize;
        let d = direction(&mut rng, zeros);
        // A point of the box, then the zero axes moved onto a face plane
        // (box min or max, or the coordinate of one vertex).
        let mut o =
            b.min + (b.max - b.min) * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let vertex = verts[(rng.next_u32() % 3) as usize];
        let pick = rng.next_u32() % 3;
        for a in 0..3 {
            if d[a] == 0.0 {
                o[a] = match pick {
                    0 => b.min[a],
                    1 => b.max[a],
                    _ => vertex[a],
                };
            }
        }
        // Step back out of the box along the ray.
        let o = o - d.normalize() * (1.0 + b.diagonal());
        // Stepping back does not move the zero axes: they stay on the plane.
        c.push(Ray::infinite(o, d), Expect::Any);
    }
    c
}

/// Rays in the cell planes of the grid the default parameters build over
/// the scene (the root grid; nested grids have planes of their own), along
/// a plane (one `±0` component) or along a cell edge (two).
fn cell_planes(size: StressSize) -> StressCase {
    let tris = triangle_soup(SOUP, 13);
    let scene = tris
        .iter()
        .fold(Aabb::EMPTY, |acc, t| acc.union(&t.bounds()));
    let h = build::header::<Linear>(
        build::root_bounds(&scene),
        tris.len(),
        &GridParams::default(),
        0,
        [0; 3],
    );
    let mut c = StressCase::new("cell-planes", tris);
    let mut rng = rng(&c.name);
    for _ in 0..size.rays() {
        let zeros = 1 + (rng.next_u32() % 2) as usize;
        let d = direction(&mut rng, zeros);
        let mut o = [0f32; 3];
        for (a, x) in o.iter_mut().enumerate() {
            let n = h.res[a];
            if d[a] == 0.0 {
                // Plane i = 0..=n, the same product the traversal uses.
                let i = rng.next_u32() % (n + 1);
                *x = if i == n {
                    h.bounds.max[a]
                } else {
                    h.bounds.min[a] + i as f32 * h.cell_size[a]
                };
            } else {
                // Start outside the grid on this axis.
                *x = if d[a] > 0.0 {
                    h.bounds.min[a] - 0.5
                } else {
                    h.bounds.max[a] + 0.5
                } + rng.range_f32(-0.2, 0.2);
            }
        }
        c.push(Ray::infinite(Vec3::from_array(o), d), Expect::Any);
    }
    c
}
