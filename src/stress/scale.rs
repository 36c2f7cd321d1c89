//! Scale disparity: the teapot in a stadium (Haines), here the procedural
//! trefoil-knot object inside the procedural stadium
//! ([`crate::scene::stadium_parts`]), at stadium-to-object size ratios from
//! 10² to 10⁵. Rays from far up in the stands aimed at the object, and from
//! near the object out into the stadium.

use super::{Expect, StressCase, StressSize, rng, unit_vector};
use crate::aabb::Aabb;
use crate::geometry::{Primitive, Triangle};
use crate::ray::Ray;
use crate::scene::stadium_parts;
use glam::Vec3;

pub fn cases(size: StressSize) -> Vec<StressCase> {
    let ratios: &[(f32, &str)] = if size.is_large() {
        &[(1e2, "1e2"), (1e3, "1e3"), (1e4, "1e4"), (1e5, "1e5")]
    } else {
        &[(1e2, "1e2"), (1e5, "1e5")]
    };
    ratios
        .iter()
        .map(|&(ratio, label)| stadium(ratio, label, size.rays_slow()))
        .collect()
}

fn bounds(tris: &[Triangle]) -> Aabb {
    tris.iter()
        .fold(Aabb::EMPTY, |acc, t| acc.union(&t.bounds()))
}

fn stadium(ratio: f32, label: &str, n: usize) -> StressCase {
    let (object, stands) = stadium_parts(ratio);
    let ob = bounds(&object);
    let sb = bounds(&stands);
    let mut tris = object.clone();
    tris.extend(stands);
    let mut c = StressCase::new(format!("stadium-{label}"), tris);
    let mut rng = rng(&c.name);
    for i in 0..n {
        // A point inside an object triangle (barycentrics at least 0.05).
        let t = object[rng.next_u32() as usize % object.len()];
        let (u, v) = (0.05 + 0.9 * rng.next_f32(), 0.05 + 0.9 * rng.next_f32());
        let (u, v) = if u + v > 0.95 {
            (0.95 - v, 0.95 - u)
        } else {
            (u, v)
        };
        let target = t.v0 + (t.v1 - t.v0) * u + (t.v2 - t.v0) * v;
        let ray = if i % 2 == 0 {
            // From anywhere above the floor in the stadium's box.
            let o = sb.min
                + (sb.max - sb.min)
                    * Vec3::new(rng.next_f32(), 0.01 + 0.99 * rng.next_f32(), rng.next_f32());
            Ray::infinite(o, target - o)
        } else {
            // From near the object, outwards in a random direction.
            let o = ob.center() + unit_vector(&mut rng) * (ob.diagonal() * 2.0);
            let mut d = unit_vector(&mut rng);
            if i % 4 == 1 {
                d.y = -d.y.abs();
            }
            Ray::infinite(o, d)
        };
        c.push(ray, Expect::Any);
    }
    c
}
