//! The start cost of a ray that begins inside the scene, the notes' open
//! question: constant in a grid, growing with depth in a hierarchy.
//!
//! For triangle soups of 10³ to 10⁶ triangles in the unit cube, rays start
//! at uniform points of the cube in uniform directions with a segment of
//! 10⁻⁶ (so a structure does only what locating the origin takes: the tree
//! nodes whose boxes hold it, the grid's set-up and first cell), one
//! thread. Printed per structure: nodes, grids and cells per ray (counted)
//! and nanoseconds per ray (median of 5 passes), and beside them the same
//! for rays of unbounded length.
//!
//! `cargo bench --bench start_cost` (`-- 1000 10000` for other sizes).

#[path = "common/object_runs.rs"]
mod object_runs;

use object_runs::measure;
use volley::accel::ObjectStructure;
use volley::bvh::BuildParams;
use volley::geometry::Watertight;
use volley::objects::ObjectAccel;
use volley::ray::Ray;
use volley::scene::{Pcg32, triangle_soup};

const RAYS: usize = 100_000;

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        vec![1_000, 10_000, 100_000, 1_000_000]
    } else {
        sizes
    };
    println!(
        "isa {}; {RAYS} rays per row, one thread; start: segment 1e-6; full: unbounded",
        volley::isa()
    );
    println!(
        "triangles,structure,start_ns,start_nodes,start_grids,start_cells,full_ns,full_nodes,full_cells,full_prims"
    );
    let mut rng = Pcg32::new(0x57a27, 3);
    let mut dir = || loop {
        let d = glam::Vec3::new(
            rng.range_f32(-1.0, 1.0),
            rng.range_f32(-1.0, 1.0),
            rng.range_f32(-1.0, 1.0),
        );
        if (0.01..=1.0).contains(&d.length_squared()) {
            return d.normalize();
        }
    };
    let mut origins = Pcg32::new(0x57a27, 4);
    let rays: Vec<Ray> = (0..RAYS)
        .map(|_| {
            let o = glam::Vec3::new(origins.next_f32(), origins.next_f32(), origins.next_f32());
            Ray::new(o, dir(), 0.0, 1e-6)
        })
        .collect();
    let unbounded: Vec<Ray> = rays
        .iter()
        .map(|r| Ray::infinite(r.origin, r.dir))
        .collect();
    for &n in &sizes {
        let tris = triangle_soup(n, 0x5eed);
        for &s in ObjectStructure::ALL {
            let a = ObjectAccel::<Watertight>::build(s, &tris, BuildParams::default())
                .expect("a soup builds");
            let (start_ns, start) = measure(&a, &rays);
            let (full_ns, full) = measure(&a, &unbounded);
            println!(
                "{n},{s},{start_ns:.1},{:.2},{:.2},{:.2},{full_ns:.1},{:.2},{:.2},{:.2}",
                start[0], start[1], start[2], full[0], full[2], full[3]
            );
        }
    }
}
