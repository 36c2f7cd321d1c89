//! The start cost of a ray that begins inside the scene, the notes' open
//! question: constant in a grid, growing with depth in a hierarchy.
//! The measurement is `volley report --start-cost`'s
//! ([`volley::report::start`]); this prints its rows as CSV for soups
//! only, one thread.
//!
//! `cargo bench --bench start_cost` (`-- 1000 10000` for other sizes).

use volley::report::start;

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        start::DEFAULT_SIZES.to_vec()
    } else {
        sizes
    };
    println!(
        "isa {}; {} rays per row, one thread; start: segment {:e}; full: unbounded",
        volley::isa(),
        start::SOUP_RAYS,
        start::SEGMENT
    );
    println!(
        "triangles,structure,start_ns,start_nodes,start_grids,start_cells,start_prims,full_ns,full_nodes,full_cells,full_prims"
    );
    let rows = start::run(&sizes, &[], 5, |_| {}).expect("soups build");
    for r in rows {
        let (s, f) = (r.start_work, r.full_work);
        println!(
            "{},{},{:.1},{:.2},{:.2},{:.2},{:.2},{:.1},{:.2},{:.2},{:.2}",
            r.triangles,
            r.structure,
            r.start_ns,
            s[0],
            s[1],
            s[2],
            s[3],
            r.full_ns,
            f[0],
            f[2],
            f[3]
        );
    }
}
