//! SoA hit output (`volley::hits`), the form the report times: for every kind
//! of accelerator (scalar BVH, BVH packets of every shape, grids and grid
//! packets), tracing into hit columns and turning them back into one hit per
//! ray gives exactly the hits of `trace_stream`, on an image (whole and
//! clipped tiles, band layout) and on a plain ray list, on one thread and
//! split over a pool.

mod common;

use common::*;
use volley::accel::{Accelerator, PrimKind, build_accelerator};
use volley::bvh::BuildParams;
use volley::hits::HitSoA;
use volley::packet::{RaySoA, RayStream};
use volley::ray::Ray;
use volley::scene;

/// The accelerators to sweep: the sign order of every BVH traversal shape
/// and test, every grid, and the list.
fn names(kind: PrimKind) -> Vec<String> {
    volley_names(kind, one_of_each_kernel)
}

fn check(a: &dyn Accelerator, rays: &[Ray], image_width: Option<usize>, pool: &rayon::ThreadPool) {
    let soa = RaySoA::new(rays, image_width);
    let stream = RayStream::new(rays, &soa);
    let mut by_ray = vec![None; rays.len()];
    a.trace_stream(&stream, image_width, &mut by_ray);
    let mut columns = HitSoA::new(rays.len());
    a.trace_stream_soa(&stream, image_width, &mut columns.columns());
    let what = format!("{} ({image_width:?})", a.name());
    assert_eq!(columns.to_hits(&stream), by_ray, "{what}: SoA output");
    for (i, h) in by_ray.iter().enumerate() {
        assert_eq!(columns.of_ray(&stream, i), *h, "{what}: ray {i}");
    }
    // The user's call from the rays as held, on one thread and split over
    // two (no SoA made): the same hits in ray order.
    let mut user = vec![None; rays.len()];
    match image_width {
        Some(w) => a.trace_image(rays, w, &mut user),
        None => a.trace(rays, &mut user),
    }
    assert_eq!(user, by_ray, "{what}: user path");
    let mut user_parallel = vec![None; rays.len()];
    let held = RayStream::of_rays(rays);
    pool.install(|| a.trace_parallel(&held, &mut user_parallel, 97, image_width));
    assert_eq!(user_parallel, by_ray, "{what}: parallel user path");
    // Split over two threads in small work items: the same columns.
    let mut parallel = HitSoA::new(rays.len());
    pool.install(|| a.trace_parallel_soa(&stream, parallel.columns(), 97, image_width));
    assert_eq!(
        parallel.to_hits(&stream),
        by_ray,
        "{what}: parallel SoA output"
    );
}

#[test]
fn every_accelerator_writes_the_same_hits_as_columns() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    for scene_name in ["flake", "flake-spheres"] {
        let scene = scene::load_scene(scene_name).unwrap();
        // 40 × 36: two bands, clipped tiles on the right and at the bottom.
        let (w, h) = (40u32, 36u32);
        let image = scene.camera.basis(w, h).rays();
        let list: Vec<Ray> = random_rays(700, 5)
            .into_iter()
            .chain(axis_rays(100, 6))
            .collect();
        for name in names(scene.kind()) {
            let a = build_accelerator(&name, &scene, BuildParams::default()).unwrap();
            check(a.as_ref(), &image, Some(w as usize), &pool);
            check(a.as_ref(), &image, None, &pool);
            check(a.as_ref(), &list, None, &pool);
        }
    }
}

/// The report's measurement: the hits of a contender are those of
/// `trace_stream` whatever its thread count and however its clock starts
/// (the running-pool schedule hands out the same work items dynamically),
/// and every run is timed.
#[test]
fn measured_hits_do_not_depend_on_threads_or_pool_start() {
    use std::time::Duration;
    use volley::measure::{self, Contender, PoolStart};
    use volley::reference::Reference;
    let scene = scene::load_scene("flake").unwrap();
    let (w, h) = (40u32, 36u32);
    let image = scene.camera.basis(w, h).rays();
    let list: Vec<Ray> = random_rays(900, 11);
    let reference = Reference::new(&scene.to_triangles());
    for name in [
        "bvh2-sah-sign-scalar-wt",
        "bvh2-sah-sign-packet256x16-wt",
        "grid-exact-brick-nested-packet8-wt",
    ] {
        let a = build_accelerator(name, &scene, BuildParams::default()).unwrap();
        for (rays, image_width) in [(&image, Some(w as usize)), (&list, None)] {
            let soa = RaySoA::new(rays, image_width);
            let stream = RayStream::new(rays, &soa);
            let mut expected = vec![None; rays.len()];
            a.trace_stream(&stream, image_width, &mut expected);
            let refs = measure::reference_hits(&reference, rays);
            let contenders: Vec<Contender> = [
                (1, PoolStart::Hot, measure::RAMP_UP),
                (2, PoolStart::Hot, measure::RAMP_UP),
                (2, PoolStart::Hot, Duration::ZERO),
                (2, PoolStart::Cold, measure::RAMP_UP),
                (3, PoolStart::Hot, Duration::from_micros(100)),
            ]
            .into_iter()
            .map(|(threads, pool_start, ramp_up)| Contender {
                accel: a.as_ref(),
                threads,
                pool_start,
                ramp_up,
            })
            .collect();
            let runs = 3;
            let ms = measure::measure_side_by_side(&contenders, rays, &refs, runs, image_width);
            for (c, m) in contenders.iter().zip(&ms) {
                let what = format!(
                    "{name} ({image_width:?}), {} threads, {:?} after {:?}",
                    c.threads, c.pool_start, c.ramp_up
                );
                assert_eq!(m.hits, expected, "{what}");
                // The kernel-only path, timed for packet accelerators alone,
                // gave the same hits.
                assert!(m.kernel_agrees, "{what}");
                assert_eq!(
                    m.kernel.as_ref().map(|k| k.runs.len()),
                    a.has_soa_kernel().then_some(runs),
                    "{what}"
                );
                assert_eq!(m.throughput.runs.len(), runs, "{what}");
                assert!(
                    m.throughput.runs.iter().all(|r| r.is_finite() && *r > 0.0),
                    "{what}"
                );
            }
        }
    }
}
