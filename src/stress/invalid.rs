//! Invalid rays: NaN or infinite origin or direction, zero direction (of
//! either sign), `tmin > tmax`, negative `tmax`, NaN bounds. Each gets the
//! defined result "no hit" (and [`Ray::checked`] names what is wrong); they
//! are interleaved with valid rays so that every lane of a packet, in every
//! pattern, holds invalid rays beside valid ones, which must not be
//! disturbed: the valid rays aim at triangle interiors and must hit.

use super::{Expect, StressCase, StressSize, rng, unit_vector};
use crate::ray::{InvalidRay, Ray};
use crate::scene::triangle_soup;
use glam::Vec3;

/// The invalid rays and the error [`Ray::checked`] gives for each.
pub fn invalid_rays() -> Vec<(Ray, InvalidRay)> {
    let o = Vec3::splat(0.5);
    let d = Vec3::new(0.3, -0.5, 0.8);
    let (nan, inf) = (f32::NAN, f32::INFINITY);
    vec![
        (
            Ray::infinite(Vec3::new(nan, 0.5, 0.5), d),
            InvalidRay::NonFiniteOrigin,
        ),
        (
            Ray::infinite(Vec3::new(0.5, inf, 0.5), d),
            InvalidRay::NonFiniteOrigin,
        ),
        (
            Ray::infinite(Vec3::new(0.5, 0.5, -inf), d),
            InvalidRay::NonFiniteOrigin,
        ),
        (
            Ray::infinite(o, Vec3::new(nan, 1.0, 0.0)),
            InvalidRay::NonFiniteDirection,
        ),
        (
            Ray::infinite(o, Vec3::new(0.0, 0.0, inf)),
            InvalidRay::NonFiniteDirection,
        ),
        (
            Ray::infinite(o, Vec3::new(-inf, 1.0, 1.0)),
            InvalidRay::NonFiniteDirection,
        ),
        (Ray::infinite(o, Vec3::ZERO), InvalidRay::ZeroDirection),
        (
            Ray::infinite(o, Vec3::new(-0.0, 0.0, -0.0)),
            InvalidRay::ZeroDirection,
        ),
        (Ray::infinite(o, -Vec3::ZERO), InvalidRay::ZeroDirection),
        (Ray::new(o, d, 2.0, 1.0), InvalidRay::EmptyInterval),
        (Ray::new(o, d, -2.0, -1.0), InvalidRay::EmptyInterval),
        (Ray::new(o, d, nan, 1.0), InvalidRay::EmptyInterval),
        (Ray::new(o, d, 0.0, nan), InvalidRay::EmptyInterval),
        (Ray::new(o, d, 0.0, -inf), InvalidRay::EmptyInterval),
    ]
}

pub fn cases(size: StressSize) -> Vec<StressCase> {
    let bad = invalid_rays();
    let mut c = StressCase::new("invalid-rays", triangle_soup(2000, 21));
    let mut rng = rng(&c.name);
    let n = size.rays();
    let mut block = 0u32;
    while c.rays.len() < n {
        // One pattern per block of 16 rays: all invalid, all valid, one
        // valid, one invalid, or random lanes.
        let mask: u32 = match block % 5 {
            0 => 0xffff,
            1 => 0,
            2 => !(1 << (block / 5 % 16)) & 0xffff,
            3 => 1 << (block / 5 % 16),
            _ => rng.next_u32() & 0xffff,
        };
        for lane in 0..16 {
            if c.rays.len() == n {
                break;
            }
            if mask >> lane & 1 != 0 {
                let (r, _) = bad[rng.next_u32() as usize % bad.len()];
                c.push(r, Expect::Miss);
            } else {
                // A well-shaped triangle (no sliver: this case is about
                // lanes, not conditioning), seen at more than 3 degrees.
                let (o, p) = loop {
                    let t = c.tris[rng.next_u32() as usize % c.tris.len()];
                    let p = (t.v0 + t.v1 + t.v2) / 3.0;
                    let o = p + unit_vector(&mut rng) * 1.5;
                    let n = t.normal();
                    let longest = [t.v1 - t.v0, t.v2 - t.v1, t.v0 - t.v2]
                        .iter()
                        .map(|e| e.length_squared())
                        .fold(0.0, f32::max);
                    let shaped = n.length() > 0.1 * longest;
                    let facing = (o - p).dot(n).abs() > 0.05 * (o - p).length() * n.length();
                    if shaped && facing {
                        break (o, p);
                    }
                };
                let e = Expect::Hit;
                c.push(Ray::infinite(o, p - o), e);
            }
        }
        block += 1;
    }
    vec![c]
}
