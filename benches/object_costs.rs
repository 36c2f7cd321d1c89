//! The per-unit costs of the chooser's [`CostModel`]: for each candidate
//! structure of a scene object, the single-thread time per ray beside the
//! counted work per ray (nodes, grids, cells, primitive tests) on the
//! protocol's primary and bounce rays of each scene named, then a
//! least-squares fit of time to work per kernel, relative errors weighted
//! equally, coefficients kept non-negative (a negative one is set to zero
//! and the rest refitted).
//!
//! `cargo bench --bench object_costs -- bunny kitchen teapot cornell ogre flake soup`
//! (scenes by name or OBJ path; meshes are found as `volley` finds them).

use volley::accel::ObjectStructure;
use volley::bvh::BuildParams;
use volley::geometry::Watertight;
use volley::objects::ObjectAccel;
use volley::objects::choose::CostModel;
use volley::protocol;
use volley::reference::Reference;
use volley::scene::load_scene;

/// One measured row: seconds per ray and the work per ray.
struct Row {
    structure: ObjectStructure,
    ns: f64,
    work: [f64; 4],
}

fn main() {
    let scenes: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if scenes.is_empty() {
        eprintln!("usage: cargo bench --bench object_costs -- SCENE...");
        std::process::exit(2);
    }
    println!(
        "isa {}; median of 5 timed passes per row, one thread",
        volley::isa()
    );
    println!("scene,rays,structure,ns_per_ray,nodes,grids,cells,prims");
    let mut rows = Vec::new();
    for name in &scenes {
        let scene = match load_scene(name) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("object_costs: {e}");
                std::process::exit(1);
            }
        };
        let Some(tris) = scene.triangles() else {
            eprintln!("object_costs: {name}: not a triangle scene");
            std::process::exit(1);
        };
        let primary = protocol::primary_rays(&scene);
        let reference = Reference::new(tris);
        let ref_hits: Vec<_> = primary.iter().map(|r| reference.closest_hit(r)).collect();
        let bounce = protocol::bounce_rays(&scene, &primary, &ref_hits);
        for (kind, rays) in [("primary", &primary), ("bounce", &bounce)] {
            for &s in ObjectStructure::ALL {
                let a = ObjectAccel::<Watertight>::build(s, tris, BuildParams::default())
                    .expect("the scene loaded, so it builds");
                let (ns, work) = a.time_and_work(rays, 5);
                println!(
                    "{name},{kind},{s},{:.1},{:.3},{:.3},{:.3},{:.3}",
                    ns, work[0], work[1], work[2], work[3]
                );
                rows.push(Row {
                    structure: s,
                    ns,
                    work,
                });
            }
        }
    }
    let m = CostModel::FITTED;
    println!("\nkernel: fitted ns per unit (in the model) [mean |relative error|]");
    for (label, kernels, units, model) in [
        (
            "bvh2 node, prim",
            &[ObjectStructure::Bvh2][..],
            &[0usize, 3][..],
            vec![m.bvh2_node, m.bvh2_prim],
        ),
        (
            "wide node, prim",
            &[ObjectStructure::Wide],
            &[0, 3],
            vec![m.wide_node, m.wide_prim],
        ),
        (
            "wide16 node, prim",
            &[ObjectStructure::Wide16],
            &[0, 3],
            vec![m.wide16_node, m.wide16_prim],
        ),
        (
            "kd node, prim",
            &[ObjectStructure::Kd],
            &[0, 3],
            vec![m.kd_node, m.kd_prim],
        ),
        (
            "grid enter, cell, prim",
            &[ObjectStructure::Grid, ObjectStructure::Nested],
            &[1, 2, 3],
            vec![m.grid_enter, m.grid_cell, m.grid_prim],
        ),
    ] {
        let pick: Vec<&Row> = rows
            .iter()
            .filter(|r| kernels.contains(&r.structure))
            .collect();
        let x: Vec<Vec<f64>> = pick
            .iter()
            .map(|r| units.iter().map(|&u| r.work[u]).collect())
            .collect();
        let y: Vec<f64> = pick.iter().map(|r| r.ns).collect();
        let c = fit_non_negative(&x, &y);
        let err = |c: &[f64]| {
            x.iter()
                .zip(&y)
                .map(|(xi, yi)| (dot(xi, c) - yi).abs() / yi)
                .sum::<f64>()
                / y.len().max(1) as f64
        };
        println!(
            "{label}: {:.1?} [{:.2}] (in the model {:.1?} [{:.2}])",
            c,
            err(&c),
            model,
            err(&model)
        );
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Least squares of `y ≈ x·c` with each row weighted by `1 / y²` (relative
/// errors), coefficients kept non-negative by zeroing the most negative one
/// and refitting the others until none is negative.
fn fit_non_negative(x: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
    let k = x.first().map_or(0, Vec::len);
    let mut active: Vec<usize> = (0..k).collect();
    loop {
        let mut a = vec![vec![0.0; active.len() + 1]; active.len()];
        for (xi, &yi) in x.iter().zip(y) {
            let w = 1.0 / (yi * yi).max(f64::MIN_POSITIVE);
            for (r, &p) in active.iter().enumerate() {
                for (s, &q) in active.iter().enumerate() {
                    a[r][s] += w * xi[p] * xi[q];
                }
                a[r][active.len()] += w * xi[p] * yi;
            }
        }
        let sol = gauss(a);
        let mut c = vec![0.0; k];
        for (&p, v) in active.iter().zip(&sol) {
            c[p] = *v;
        }
        match active
            .iter()
            .copied()
            .filter(|&p| c[p] < 0.0)
            .min_by(|&p, &q| c[p].total_cmp(&c[q]))
        {
            Some(worst) => active.retain(|&p| p != worst),
            None => return c,
        }
    }
}

/// Solves the augmented system `a` (n rows of n + 1) by Gaussian
/// elimination with partial pivoting; a singular column gets 0.
fn gauss(mut a: Vec<Vec<f64>>) -> Vec<f64> {
    let n = a.len();
    for i in 0..n {
        let p = (i..n)
            .max_by(|&r, &s| a[r][i].abs().total_cmp(&a[s][i].abs()))
            .unwrap_or(i);
        a.swap(i, p);
        if a[i][i].abs() < 1e-300 {
            continue;
        }
        for r in 0..n {
            if r != i {
                let f = a[r][i] / a[i][i];
                let pivot = a[i].clone();
                for (x, p) in a[r][i..].iter_mut().zip(&pivot[i..]) {
                    *x -= f * p;
                }
            }
        }
    }
    (0..n)
        .map(|i| {
            if a[i][i].abs() < 1e-300 {
                0.0
            } else {
                a[i][n] / a[i][i]
            }
        })
        .collect()
}
