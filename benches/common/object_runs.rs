//! What the object-structure benches share: one structure's time and work
//! per ray over a ray list.

use std::time::Instant;
use volley::geometry::Watertight;
use volley::objects::{ObjectAccel, Work};
use volley::ray::Ray;

/// Median nanoseconds per ray over 5 passes on one thread, and the mean
/// work per ray (nodes, grids, cells, primitive tests).
pub fn measure(a: &ObjectAccel<Watertight>, rays: &[Ray]) -> (f64, [f64; 4]) {
    let work = rays
        .iter()
        .fold(Work::default(), |w, r| w + a.closest_hit_counted(r).1);
    let mut times: Vec<f64> = (0..5)
        .map(|_| {
            let start = Instant::now();
            let hits = rays.iter().filter(|r| a.closest_hit(r).is_some()).count();
            std::hint::black_box(hits);
            start.elapsed().as_secs_f64() * 1e9 / rays.len().max(1) as f64
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (times[2], work.per_ray(rays.len()))
}
