//! Small and flat scenes: all triangles in one plane (zero-thickness boxes
//! and grid axes), one primitive, two primitives, every primitive the same
//! triangle (ties: the lowest id must win), and the empty scene.

use super::{Expect, StressCase, StressSize, rng, unit_vector};
use crate::geometry::Triangle;
use crate::ray::Ray;
use crate::scene::Pcg32;
use glam::Vec3;

pub fn cases(size: StressSize) -> Vec<StressCase> {
    let one = vec![Triangle::new(
        Vec3::new(-0.5, -0.5, 0.0),
        Vec3::new(0.5, -0.5, 0.0),
        Vec3::new(0.0, 0.5, 0.3),
    )];
    let two = vec![
        one[0],
        Triangle::new(
            Vec3::new(-0.5, -0.5, 0.0),
            Vec3::new(0.0, 0.5, 0.3),
            Vec3::new(-0.7, 0.4, -0.2),
        ),
    ];
    vec![
        flat(size),
        around("one-prim", one.clone(), size),
        around("two-prims", two, size),
        around("identical", vec![one[0]; 64], size),
        around("empty", Vec::new(), size),
    ]
}

/// A 16 × 16 grid of quads in the plane y = 0 over `[0, 1]²`: rays across
/// it (straight down, and at random) and rays lying in its plane (along the
/// shared edges x = i/16, and at random angles).
fn flat(size: StressSize) -> StressCase {
    const N: usize = 16;
    let p = |i: usize, j: usize| Vec3::new(i as f32 / N as f32, 0.0, j as f32 / N as f32);
    let mut tris = Vec::new();
    for i in 0..N {
        for j in 0..N {
            tris.push(Triangle::new(p(i, j), p(i + 1, j), p(i + 1, j + 1)));
            tris.push(Triangle::new(p(i, j), p(i + 1, j + 1), p(i, j + 1)));
        }
    }
    let mut c = StressCase::new("flat", tris);
    let mut rng = rng(&c.name);
    for k in 0..size.rays() {
        let (x, z) = (0.02 + 0.96 * rng.next_f32(), 0.02 + 0.96 * rng.next_f32());
        let ray = match k % 4 {
            // Straight down through the interior (±0 in x and z): must hit.
            0 => {
                let zx = if rng.next_u32() & 1 == 0 { 0.0 } else { -0.0 };
                let zz = if rng.next_u32() & 1 == 0 { 0.0 } else { -0.0 };
                c.push(
                    Ray::infinite(Vec3::new(x, 1.0, z), Vec3::new(zx, -1.0, zz)),
                    Expect::Hit,
                );
                continue;
            }
            // In the plane, along a shared edge line x = i/16.
            1 => {
                let i = rng.next_u32() as usize % (N + 1);
                Ray::infinite(Vec3::new(i as f32 / N as f32, 0.0, -0.5), Vec3::Z)
            }
            // In the plane at a random angle.
            2 => {
                let a = std::f32::consts::TAU * rng.next_f32();
                Ray::infinite(Vec3::new(x, 0.0, z), Vec3::new(a.cos(), 0.0, a.sin()))
            }
            // Anywhere, aimed at the plane's interior: must hit.
            _ => {
                let target = Vec3::new(x, 0.0, z);
                let o = target + unit_vector(&mut rng) * 2.0;
                if (o.y).abs() < 1e-3 {
                    Ray::infinite(o, target - o)
                } else {
                    c.push(Ray::infinite(o, target - o), Expect::Hit);
                    continue;
                }
            }
        };
        c.push(ray, Expect::Any);
    }
    c
}

/// Random rays around a small scene: aimed at vertices, at interior points
/// (must hit, unless the scene is empty: then every ray must miss), and in
/// random directions.
fn around(name: &str, tris: Vec<Triangle>, size: StressSize) -> StressCase {
    let mut c = StressCase::new(name, tris);
    let mut rng: Pcg32 = rng(name);
    let n = size.rays();
    for k in 0..n {
        let o = unit_vector(&mut rng) * (0.5 + 2.0 * rng.next_f32());
        if c.tris.is_empty() {
            c.push(Ray::infinite(o, unit_vector(&mut rng)), Expect::Miss);
            continue;
        }
        let t = c.tris[rng.next_u32() as usize % c.tris.len()];
        let (ray, e) = match k % 3 {
            0 => {
                let v = t.vertices()[rng.next_u32() as usize % 3];
                (Ray::infinite(o, v - o), Expect::Any)
            }
            1 => {
                let (u, v) = (0.1 + 0.4 * rng.next_f32(), 0.1 + 0.4 * rng.next_f32());
                let p = t.v0 + (t.v1 - t.v0) * u + (t.v2 - t.v0) * v;
                // An origin (nearly) in the triangle's plane sees it edge-on.
                let n = t.normal().normalize();
                let e = if (o - t.v0).dot(n).abs() > 1e-3 {
                    Expect::Hit
                } else {
                    Expect::Any
                };
                (Ray::infinite(o, p - o), e)
            }
            _ => (Ray::infinite(o, unit_vector(&mut rng)), Expect::Any),
        };
        c.push(ray, e);
    }
    c
}
