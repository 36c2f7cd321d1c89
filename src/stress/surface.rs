//! Hard surfaces: grazing rays nearly parallel to a triangle's plane,
//! sliver triangles of aspect ratio 10⁶, and degenerate triangles (zero
//! area: a point, a repeated vertex, three exactly collinear vertices),
//! which must never produce a hit or a NaN.

use super::{Expect, StressCase, StressSize, rng, unit_vector};
use crate::geometry::Triangle;
use crate::ray::Ray;
use glam::{DMat3, DVec3, Vec3};

pub fn cases(size: StressSize) -> Vec<StressCase> {
    vec![grazing(size), slivers(size), degenerate(size)]
}

/// A fixed rotation, so that planes are not axis-aligned.
fn tilt() -> DMat3 {
    DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7)
}

/// An `n × n` grid of quads over `[0, 1]²` in the rotated plane `z = 0`,
/// vertices computed once in f64 and shared.
fn tilted_grid(n: usize) -> Vec<Triangle> {
    let r = tilt();
    let p = |i: usize, j: usize| {
        (r * DVec3::new(i as f64 / n as f64, j as f64 / n as f64, 0.0)).as_vec3()
    };
    let mut t = Vec::with_capacity(2 * n * n);
    for i in 0..n {
        for j in 0..n {
            t.push(Triangle::new(p(i, j), p(i + 1, j), p(i + 1, j + 1)));
            t.push(Triangle::new(p(i, j), p(i + 1, j + 1), p(i, j + 1)));
        }
    }
    t
}

/// Rays crossing a tilted plane of 2048 triangles at angles `10^-u` for `u`
/// uniform in `[1, 7]`, starting at most 0.25 from where they cross. At
/// angles of 10⁻⁵ and more the start lies clearly above the surface and the
/// continuation clearly below, inside the grid: such a ray must hit.
fn grazing(size: StressSize) -> StressCase {
    let mut c = StressCase::new("grazing", tilted_grid(32));
    let mut rng = rng(&c.name);
    let r = tilt();
    for _ in 0..size.rays() {
        let target = DVec3::new(
            0.3 + 0.4 * rng.next_f32() as f64,
            0.3 + 0.4 * rng.next_f32() as f64,
            0.0,
        );
        let alpha = 10f64.powf(-(1.0 + 6.0 * rng.next_f32() as f64));
        let phi = std::f64::consts::TAU * rng.next_f32() as f64;
        let below = if rng.next_u32() & 1 == 0 { 1.0 } else { -1.0 };
        let d = DVec3::new(
            phi.cos() * alpha.cos(),
            phi.sin() * alpha.cos(),
            -below * alpha.sin(),
        );
        let len = 0.1 + 0.15 * rng.next_f32() as f64;
        let o = r * (target - d * len);
        let expect = if alpha >= 1e-5 {
            Expect::Hit
        } else {
            Expect::Any
        };
        c.push(Ray::infinite(o.as_vec3(), (r * d).as_vec3()), expect);
    }
    c
}

/// A fan of 1000 slivers in a tilted plane: one apex, far vertices 10⁻⁶
/// apart at distance 1 (aspect ratio 10⁶). Rays from above aimed at points
/// of the shared long edges and inside slivers, away from the fan's
/// border, must hit.
fn slivers(size: StressSize) -> StressCase {
    const M: usize = 1000;
    let r = tilt();
    let apex = DVec3::ZERO;
    let far = |i: usize| DVec3::new(1.0, i as f64 * 1e-6, 0.0);
    let place = |p: DVec3| (r * p).as_vec3();
    let verts: Vec<Vec3> = (0..=M).map(|i| place(far(i))).collect();
    let a = place(apex);
    let tris: Vec<Triangle> = (0..M)
        .map(|i| Triangle::new(a, verts[i], verts[i + 1]))
        .collect();
    let mut c = StressCase::new("slivers", tris);
    let mut rng = rng(&c.name);
    let normal = r * DVec3::Z;
    for _ in 0..size.rays_slow() / 4 {
        let s = 0.05 + 0.95 * rng.next_f32() as f64;
        let i = 100 + rng.next_u32() as usize % (M - 200);
        let target = if rng.next_u32() & 1 == 0 {
            // On the shared edge apex–far(i).
            let (p, q) = (a.as_dvec3(), verts[i].as_dvec3());
            (p + (q - p) * s).as_vec3()
        } else {
            // Inside sliver i.
            let w = rng.next_f32() as f64;
            place(far(i) * s + (far(i + 1) - far(i)) * s * w)
        };
        let side = if rng.next_u32() & 1 == 0 { 1.0 } else { -1.0 };
        let off =
            normal * side * (0.1 + rng.next_f32() as f64) + unit_vector(&mut rng).as_dvec3() * 0.05;
        let o = (target.as_dvec3() + off).as_vec3();
        c.push(Ray::infinite(o, target - o), Expect::Hit);
    }
    c
}

/// Only degenerate triangles: single points, repeated vertices, and
/// exactly collinear vertices (dyadic coordinates, so the middle vertex lies
/// exactly on the line in f32). Rays aimed at their vertices, at points of
/// their lines, along their lines, and at random: none may hit.
fn degenerate(size: StressSize) -> StressCase {
    let mut rng = rng("degenerate");
    let mut tris = Vec::new();
    let dy = |rng: &mut crate::scene::Pcg32, k: u32| {
        (rng.next_u32() % (2 * k + 1)) as f32 / k as f32 - 1.0
    };
    for i in 0..400 {
        let a = Vec3::new(dy(&mut rng, 8), dy(&mut rng, 8), dy(&mut rng, 8));
        let d = Vec3::new(dy(&mut rng, 16), dy(&mut rng, 16), dy(&mut rng, 16)) * 0.5;
        let b = a + d;
        let t = match i % 5 {
            0 => Triangle::new(a, a, a),
            1 => Triangle::new(a, a, b),
            2 => Triangle::new(a, b, a),
            3 => Triangle::new(a, b, b + d),
            _ => Triangle::new(b + d, a, b),
        };
        tris.push(t);
    }
    let mut c = StressCase::new("degenerate", tris);
    for _ in 0..size.rays() {
        let t = c.tris[rng.next_u32() as usize % c.tris.len()];
        let v = t.vertices();
        let (p, q) = (v[0], v[1 + (rng.next_u32() % 2) as usize]);
        let ray = match rng.next_u32() % 4 {
            // At a vertex.
            0 => {
                let o = p + unit_vector(&mut rng) * 2.0;
                Ray::infinite(o, p - o)
            }
            // At a point of the line (an exact dyadic lerp).
            1 => {
                let target = p + (q - p) * 0.25 * (rng.next_u32() % 5) as f32;
                let o = target + unit_vector(&mut rng) * 2.0;
                Ray::infinite(o, target - o)
            }
            // Along the line.
            2 if q != p => Ray::infinite(p - (q - p) * 2.0, q - p),
            _ => Ray::infinite(unit_vector(&mut rng) * 3.0, unit_vector(&mut rng)),
        };
        c.push(ray, Expect::Miss);
    }
    c
}
