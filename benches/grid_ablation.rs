//! The grid ablation: every grid choice of the notes measured against its
//! alternative (exact against bounding-box insertion, bricks against the
//! linear layout, nested against flat, the mailbox, the density λ, the
//! two-pass fill against its alternatives), on the bunny, the flake and the
//! stadium, primary, bounce and inside rays. Its figures are in papers.md
//! ("Grid choices, measured", and the claims table).
//!
//! `cargo bench --bench grid_ablation` (a plain program: it prints its
//! tables, no criterion statistics).

#[path = "../tests/common/mod.rs"]
mod common;

use common::*;
use glam::Vec3;
use std::time::Instant;
use volley::aabb::Aabb;
use volley::accel::{Accelerator, build_accelerator};
use volley::bvh::BuildParams;
use volley::geometry::{Intersector, Primitive, Triangle, Watertight};
use volley::grid::{
    Bricked, CellLayout, FillStrategy, Grid, GridAccelerator, GridCounters, GridParams, Insertion,
    Linear,
};
use volley::measure::Throughput;
use volley::protocol;
use volley::ray::Ray;
use volley::scene;

/// Mrays/s of each accelerator on one ray set, `runs` samples each
/// (`result[k][run]`), after one warm-up run each. The machine is shared
/// (2 cores, other work running), so the accelerators are interleaved
/// finely: each run walks the rays in chunks of 8192 and traces every chunk
/// with every accelerator in turn (rotating who goes first), summing each
/// one's time. Load that comes and goes then hits all of them alike.
fn throughput(accels: &[&dyn Accelerator], rays: &[Ray], runs: usize) -> Vec<Vec<f64>> {
    const CHUNK: usize = 8192;
    let mut samples = vec![Vec::new(); accels.len()];
    let mut hits = vec![None; rays.len()];
    for a in accels {
        a.trace(rays, &mut hits);
    }
    let n = accels.len();
    for _ in 0..runs {
        let mut secs = vec![0.0f64; n];
        for (c, (chunk, out)) in rays.chunks(CHUNK).zip(hits.chunks_mut(CHUNK)).enumerate() {
            for j in 0..n {
                let k = (c + j) % n;
                let start = Instant::now();
                accels[k].trace(chunk, out);
                secs[k] += start.elapsed().as_secs_f64();
            }
        }
        for k in 0..n {
            samples[k].push(rays.len() as f64 / secs[k] / 1e6);
        }
    }
    samples
}

/// The median of `a / b` over paired runs: robust against load that
/// drifts between runs (both runs of a pair are adjacent in time).
fn paired(a: &[f64], b: &[f64]) -> f64 {
    let runs = |v: &[f64]| Throughput { runs: v.to_vec() };
    runs(a).median_ratio_to(&runs(b))
}

fn med(v: &[f64]) -> f64 {
    Throughput { runs: v.to_vec() }.median()
}

/// Cells visited and primitive tests per ray.
fn work<P: Primitive, I: Intersector<P>, L: CellLayout>(
    a: &GridAccelerator<P, I, L>,
    rays: &[Ray],
) -> (f64, f64) {
    let mut c = GridCounters::default();
    for r in rays {
        a.grid.closest_hit_counted(r, a.mailbox, &mut c);
    }
    let n = rays.len().max(1) as f64;
    (c.cells as f64 / n, c.prims as f64 / n)
}

/// One row of the ablation table.
struct Row<'a> {
    accel: &'a dyn Accelerator,
    /// (cells, tests) per bounce ray, for grids.
    work: Option<(f64, f64)>,
}

fn stat(a: &dyn Accelerator, key: &str) -> String {
    a.stats()
        .into_iter()
        .find(|(k, _)| *k == key)
        .map_or("-".into(), |(_, v)| v)
}

fn print_table(
    rows: &[Row],
    sets: &[(&str, &[Ray])],
    runs: usize,
    tris: usize,
) -> Vec<Vec<Vec<f64>>> {
    let accels: Vec<&dyn Accelerator> = rows.iter().map(|r| r.accel).collect();
    let mr: Vec<Vec<Vec<f64>>> = sets
        .iter()
        .map(|(_, rays)| throughput(&accels, rays, runs))
        .collect();
    print!("| accelerator | build ms | MB | refs/tri | grids | largest cell |");
    for (name, _) in sets {
        print!(" {name} Mrays/s |");
    }
    println!(" cells/ray | tests/ray |");
    print!("|---|---:|---:|---:|---:|---:|");
    for _ in sets {
        print!("---:|");
    }
    println!("---:|---:|");
    for (k, r) in rows.iter().enumerate() {
        let refs = stat(r.accel, "references")
            .parse::<f64>()
            .map_or("-".into(), |x| format!("{:.2}", x / tris as f64));
        print!(
            "| {} | {:.1} | {:.1} | {refs} | {} | {} |",
            r.accel.name(),
            r.accel.build_ms(),
            r.accel.bytes() as f64 / 1e6,
            stat(r.accel, "nested grids"),
            stat(r.accel, "largest cell"),
        );
        for m in &mr {
            print!(" {:.2} |", med(&m[k]));
        }
        match r.work {
            Some((c, t)) => println!(" {c:.1} | {t:.1} |"),
            None => println!(" - | - |"),
        }
    }
    mr
}

/// Throughput ratios of rows `a` and `b` (median of paired runs).
fn ratios(label: &str, mr: &[Vec<Vec<f64>>], sets: &[(&str, &[Ray])], a: usize, b: usize) {
    let parts: Vec<String> = sets
        .iter()
        .zip(mr)
        .map(|((n, _), m)| format!("{n} {:.3}", paired(&m[a], &m[b])))
        .collect();
    println!("- {label}: {}", parts.join(", "));
}

/// Every stride-th element.
fn every(rays: &[Ray], stride: usize) -> Vec<Ray> {
    rays.iter().step_by(stride).copied().collect()
}

fn main() {
    const RUNS: usize = 9;
    println!(
        "# volley grid ablation: ISA {}, 1 thread, median of {RUNS} runs, accelerators interleaved per 8192-ray chunk (Mrays/s; ratios: median of paired runs)",
        volley::isa()
    );
    type Lin = GridAccelerator<Triangle, Watertight, Linear>;
    type Brk = GridAccelerator<Triangle, Watertight, Bricked>;
    let p = GridParams::new;
    for name in ["bunny", "flake", "stadium"] {
        let scene = match scene::load_scene(name) {
            Ok(s) => s,
            Err(e) => {
                println!("skipped {name}: {e}");
                continue;
            }
        };
        let tris = scene.triangles().unwrap();
        let reference = volley::report::SceneReference::new(&scene);
        let prepared = volley::report::protocol_rays(&scene, &reference, &protocol::RaySet::ALL);
        // The stadium's flat grids test ~65,000 triangles per knot ray: trace
        // a 1/64 subsample there, and compare only flat, nested and the BVH.
        let stadium = name == "stadium";
        let stride = if stadium { 64 } else { 1 };
        let primary = every(&prepared[0].rays, stride);
        let bounce = every(&prepared[1].rays, stride);
        let inside = inside_rays(&scene.bounds(), 300_000 / stride, 101);
        let sets: Vec<(&str, &[Ray])> = vec![
            ("primary", &primary),
            ("bounce", &bounce),
            ("inside", &inside),
        ];
        println!(
            "\n## {name}: {} triangles; {} primary, {} bounce, {} inside rays (random origin in the box, uniform directions)",
            tris.len(),
            primary.len(),
            bounce.len(),
            inside.len()
        );
        let bvh =
            build_accelerator("bvh2-sah-sign-scalar-wt", &scene, BuildParams::default()).unwrap();
        let exact_lin = Lin::build(tris, p(Insertion::Exact, false), false).unwrap();
        let nested_lin = Lin::build(tris, p(Insertion::Exact, true), false).unwrap();
        if stadium {
            let rows = vec![
                Row {
                    work: Some(work(&exact_lin, &bounce)),
                    accel: &exact_lin,
                },
                Row {
                    work: Some(work(&nested_lin, &bounce)),
                    accel: &nested_lin,
                },
                Row {
                    accel: bvh.as_ref(),
                    work: None,
                },
            ];
            let mr = print_table(&rows, &sets, 3, tris.len());
            ratios("nested / flat (exact, linear)", &mr, &sets, 1, 0);
            ratios("nested grid / BVH", &mr, &sets, 1, 2);
            continue;
        }
        let bbox_lin = Lin::build(tris, p(Insertion::BoundingBox, false), false).unwrap();
        let exact_brk = Brk::build(tris, p(Insertion::Exact, false), false).unwrap();
        let bbox_brk = Brk::build(tris, p(Insertion::BoundingBox, false), false).unwrap();
        let nested_brk = Brk::build(tris, p(Insertion::Exact, true), false).unwrap();
        let nested_bbox_lin = Lin::build(tris, p(Insertion::BoundingBox, true), false).unwrap();
        let mbox_lin = Lin::build(tris, p(Insertion::Exact, false), true).unwrap();
        let mbox_bbox = Lin::build(tris, p(Insertion::BoundingBox, false), true).unwrap();
        let mbox_nested = Lin::build(tris, p(Insertion::Exact, true), true).unwrap();
        let rows = vec![
            Row {
                work: Some(work(&exact_lin, &bounce)),
                accel: &exact_lin,
            },
            Row {
                work: Some(work(&bbox_lin, &bounce)),
                accel: &bbox_lin,
            },
            Row {
                work: Some(work(&exact_brk, &bounce)),
                accel: &exact_brk,
            },
            Row {
                work: Some(work(&bbox_brk, &bounce)),
                accel: &bbox_brk,
            },
            Row {
                work: Some(work(&nested_lin, &bounce)),
                accel: &nested_lin,
            },
            Row {
                work: Some(work(&nested_brk, &bounce)),
                accel: &nested_brk,
            },
            Row {
                work: Some(work(&nested_bbox_lin, &bounce)),
                accel: &nested_bbox_lin,
            },
            Row {
                work: Some(work(&mbox_lin, &bounce)),
                accel: &mbox_lin,
            },
            Row {
                work: Some(work(&mbox_bbox, &bounce)),
                accel: &mbox_bbox,
            },
            Row {
                work: Some(work(&mbox_nested, &bounce)),
                accel: &mbox_nested,
            },
            Row {
                accel: bvh.as_ref(),
                work: None,
            },
        ];
        let mr = print_table(&rows, &sets, RUNS, tris.len());
        ratios("exact / bbox (flat, linear)", &mr, &sets, 0, 1);
        ratios("exact / bbox (flat, brick)", &mr, &sets, 2, 3);
        ratios("exact / bbox (nested, linear)", &mr, &sets, 4, 6);
        ratios("nested / flat (exact, linear)", &mr, &sets, 4, 0);
        ratios("nested / flat (exact, brick)", &mr, &sets, 5, 2);
        ratios("brick / linear (exact, flat)", &mr, &sets, 2, 0);
        ratios("brick / linear (bbox, flat)", &mr, &sets, 3, 1);
        ratios("brick / linear (exact, nested)", &mr, &sets, 5, 4);
        ratios("mailbox / none (exact, flat)", &mr, &sets, 7, 0);
        ratios("mailbox / none (bbox, flat)", &mr, &sets, 8, 1);
        ratios("mailbox / none (exact, nested)", &mr, &sets, 9, 4);
        ratios("best grid (exact linear flat) / BVH", &mr, &sets, 0, 10);
        ratios("nested exact linear / BVH", &mr, &sets, 4, 10);

        // Build time: the notes' two-pass fill against per-cell Vecs.
        let configs = [
            ("exact flat", Insertion::Exact, false),
            ("bbox flat", Insertion::BoundingBox, false),
            ("exact nested", Insertion::Exact, true),
            ("bbox nested", Insertion::BoundingBox, true),
        ];
        let mut samples = vec![vec![Vec::new(); FillStrategy::ALL.len()]; configs.len()];
        for _ in 0..RUNS {
            for (c, &(_, ins, nested)) in configs.iter().enumerate() {
                for (f, &fill) in FillStrategy::ALL.iter().enumerate() {
                    let g = Grid::<Triangle, Watertight, Linear>::build_with_fill(
                        tris,
                        p(ins, nested),
                        fill,
                    );
                    samples[c][f].push(g.unwrap().build_ms);
                }
            }
        }
        println!(
            "- build ms (linear layout), two-pass / two-pass recomputing overlaps (the notes' literal form) / naive per-cell Vec:"
        );
        for (c, (label, _, _)) in configs.iter().enumerate() {
            let t: Vec<f64> = samples[c].iter().map(|s| med(s)).collect();
            println!(
                "  - {label}: {:.1} / {:.1} / {:.1} (two-pass saves {:.0}% against naive)",
                t[0],
                t[1],
                t[2],
                100.0 * (1.0 - t[0] / t[2])
            );
        }

        // Density: λ sweep (exact, linear, flat).
        let lambdas = [1.0f32, 2.0, 4.0, 8.0];
        let sweep: Vec<Lin> = lambdas
            .iter()
            .map(|&lambda| {
                let params = GridParams {
                    lambda,
                    ..p(Insertion::Exact, false)
                };
                Lin::build(tris, params, false).unwrap()
            })
            .collect();
        let accels: Vec<&dyn Accelerator> = sweep.iter().map(|g| g as &dyn Accelerator).collect();
        let mr: Vec<Vec<Vec<f64>>> = sets
            .iter()
            .map(|(_, r)| throughput(&accels, r, RUNS))
            .collect();
        println!(
            "- density λ (exact, linear, flat); Mrays/s and, in brackets, the ratio to λ = 4:"
        );
        for (k, lambda) in lambdas.iter().enumerate() {
            let cell = |set: usize| {
                format!(
                    "{:.2} ({:.3})",
                    med(&mr[set][k]),
                    paired(&mr[set][k], &mr[set][2])
                )
            };
            println!(
                "  - λ = {lambda}: primary {}, bounce {}, inside {}; build {:.1} ms, {:.1} MB",
                cell(0),
                cell(1),
                cell(2),
                accels[k].build_ms(),
                accels[k].bytes() as f64 / 1e6
            );
        }
        // Nesting at a coarse top level, where cells are denser.
        let coarse = |nested| GridParams {
            lambda: 1.0,
            ..p(Insertion::Exact, nested)
        };
        let flat1 = Lin::build(tris, coarse(false), false).unwrap();
        let nested1 = Lin::build(tris, coarse(true), false).unwrap();
        let mr: Vec<Vec<Vec<f64>>> = sets
            .iter()
            .map(|(_, r)| throughput(&[&flat1, &nested1], r, RUNS))
            .collect();
        println!(
            "- nested / flat at λ = 1 (exact, linear; largest cell {} flat): primary {:.3}, bounce {:.3}, inside {:.3}",
            stat(&flat1, "largest cell"),
            paired(&mr[0][1], &mr[0][0]),
            paired(&mr[1][1], &mr[1][0]),
            paired(&mr[2][1], &mr[2][0]),
        );
    }

    // Layout on a grid larger than the L2 cache: a soup of 10^6 triangles
    // (λ = 4: 4·10^6 cells, 16 MB of offsets). Rays along each axis from
    // random points inside, and in random directions.
    let soup = volley::scene::triangle_soup(1_000_000, 0x5eed);
    let b = soup.iter().fold(Aabb::EMPTY, |a, t| a.union(&t.bounds()));
    let lin = Lin::build(&soup, p(Insertion::Exact, false), false).unwrap();
    let brk = Brk::build(&soup, p(Insertion::Exact, false), false).unwrap();
    let [nx, ny, nz] = lin.grid.grids[0].res;
    println!(
        "\n## layout: soup of {} triangles, grid {nx}x{ny}x{nz}, {:.1} MB (linear) / {:.1} MB (brick)",
        soup.len(),
        lin.bytes() as f64 / 1e6,
        brk.bytes() as f64 / 1e6
    );
    let mut rng = Rng::new(202);
    let mut sets: Vec<(String, Vec<Ray>)> = Vec::new();
    for (a, axis) in ["x", "y", "z"].iter().enumerate() {
        for sign in [1.0f32, -1.0] {
            let mut d = [0.0f32; 3];
            d[a] = sign;
            let rays = (0..100_000)
                .map(|_| {
                    let o = b.min + (b.max - b.min) * Vec3::new(rng.f32(), rng.f32(), rng.f32());
                    Ray::infinite(o, Vec3::from(d))
                })
                .collect();
            sets.push((
                format!("{}{axis}", if sign > 0.0 { "+" } else { "-" }),
                rays,
            ));
        }
    }
    sets.push(("random".into(), inside_rays(&b, 200_000, 203)));
    println!("| rays | linear Mrays/s | brick Mrays/s | brick / linear |");
    println!("|---|---:|---:|---:|");
    let mut per = [Vec::new(), Vec::new()];
    for (name, rays) in &sets {
        let m = throughput(&[&lin, &brk], rays, RUNS);
        let (l, b) = (med(&m[0]), med(&m[1]));
        println!("| {name} | {l:.2} | {b:.2} | {:.3} |", paired(&m[1], &m[0]));
        if name != "random" {
            per[0].push(l);
            per[1].push(b);
        }
    }
    let spread = |v: &Vec<f64>| {
        v.iter().copied().fold(0.0, f64::max) / v.iter().copied().fold(f64::INFINITY, f64::min)
    };
    println!(
        "- fastest / slowest axis direction: linear {:.2}, brick {:.2}",
        spread(&per[0]),
        spread(&per[1])
    );
}
