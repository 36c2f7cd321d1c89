//! Rays that start on a surface: one diffuse bounce per primary hit,
//! generated exactly as the protocol's bounce rays ([`crate::protocol`]),
//! once with the protocol's offset along the normal (`1e-4 · L`, L the
//! scene's diagonal) and once from the hit point itself. With the offset no
//! ray may hit the triangle it leaves; without it, the share that does is
//! the self-hit rate the offset exists to remove.

use super::closed::solids;
use super::{Expect, StressCase, StressSize};
use crate::geometry::Triangle;
use crate::protocol;
use crate::ray::Ray;
use crate::reference::Reference;
use crate::scene::Camera;
use glam::{DVec3, Vec3};
use rayon::prelude::*;

pub fn cases(size: StressSize) -> Vec<StressCase> {
    let tris: Vec<Triangle> = solids(DVec3::ZERO, 1.0)
        .iter()
        .flat_map(|s| s.triangles())
        .collect();
    let n = size.rays();
    // About a third of the view is covered: 3n primary rays give n hits.
    let w = ((3 * n) as f64 * 16.0 / 9.0).sqrt().ceil() as u32;
    let h = (w * 9).div_ceil(16);
    let camera = Camera::new(Vec3::new(0.3, 2.0, 6.0), Vec3::new(0.25, 0.0, 0.0), 60.0);
    let primary = camera.basis(w, h).rays();
    let reference = Reference::new(&tris);
    let hits: Vec<_> = primary
        .par_iter()
        .map(|r| reference.closest_hit(r))
        .collect();
    let diagonal = tris
        .iter()
        .fold(crate::aabb::Aabb::EMPTY, |a, t| {
            a.union(&<Triangle as crate::geometry::Primitive>::bounds(t))
        })
        .diagonal();
    let seeds: Vec<(usize, u32, f32)> = hits
        .iter()
        .enumerate()
        .filter_map(|(i, h)| h.map(|h| (i, h.prim, h.t as f32)))
        .collect();
    let stride = (seeds.len() as f64 / n as f64).max(1.0);
    let picked: Vec<(usize, u32, f32)> = (0..n.min(seeds.len()))
        .map(|k| seeds[(k as f64 * stride) as usize])
        .collect();
    let mut with = StressCase::new("bounce-offset", tris.clone());
    let mut without = StressCase::new("bounce-no-offset", tris);
    for &(i, prim, t) in &picked {
        let p = &primary[i];
        let tri = &with.tris[prim as usize];
        let r = protocol::bounce_ray(p, i as u32, t, tri, diagonal);
        if !r.dir.is_finite() {
            continue;
        }
        with.push(r, Expect::Leaves(prim));
        // The same direction from the hit point itself.
        let on_surface = p.origin + t * p.dir;
        without.push(Ray::infinite(on_surface, r.dir), Expect::Leaves(prim));
    }
    vec![with, without]
}
