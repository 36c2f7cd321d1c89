//! Traversal throughput in rays (criterion `Throughput::Elements`) on
//! primary rays (the protocol camera at 320 × 180) and diffuse bounce rays
//! of the default procedural scene and, when the data is found, the bunny
//! and the kitchen. Single thread. Two groups per scene and ray set:
//! - `user/...`: the call a user makes, rays as held (`&[Ray]`) in and one
//!   `Option<Hit>` per ray in ray order out (`Accelerator::trace_image` for
//!   primary rays, `trace` for bounce rays), for volley's fastest kernels
//!   against obvhs's BVH2 and CWBVH and, with feature `embree`, Embree's
//!   query calls: the report's headline comparison;
//! - `kernel/...`: volley's scalar BVHs in every child order, its packet
//!   kernels at each width and the bricked nested grid's traversals from a
//!   SoA made beforehand into SoA hit columns (the report's kernel-only
//!   column).

mod common;

use common::*;
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use volley::hits::HitSoA;
use volley::packet::{RaySoA, RayStream};
use volley::ray::Ray;
use volley::scene::Scene;

const WIDTH: u32 = 320;

/// A 320×180 subsample of the protocol camera keeps each iteration short.
fn primary_rays(scene: &Scene) -> Vec<Ray> {
    scene.camera.basis(WIDTH, 180).rays()
}

/// One diffuse bounce per primary hit, exactly as the protocol's bounce rays.
fn bounce_rays(scene: &Scene, primary: &[Ray]) -> Vec<Ray> {
    let reference = volley::report::SceneReference::new(scene);
    volley::protocol::bounce_rays(scene, primary, &reference.hits(primary))
}

/// volley's accelerators for the kernel-only group (obvhs and Embree have
/// no SoA kernel of their own: they are in the user-path group).
const ACCELERATORS: [&str; 15] = [
    "bvh2-sah-sign-scalar-wt",
    "bvh2-sah-left-scalar-wt",
    "bvh2-sah-rsign-scalar-wt",
    "bvh2-sah-dist-scalar-wt",
    "bvh2-sah-sign-scalar-mt",
    "bvh2-mid-sign-scalar-wt",
    "bvh2-sah-sign-packet8-wt",
    "bvh2-sah-sign-packet16-wt",
    "bvh2-sah-sign-packet64x8-wt",
    "bvh2-sah-sign-packet256x8-wt",
    "bvh2-sah-sign-packet256x16-wt",
    "bvh2-sah-sign-packet256x16p-wt",
    "grid-exact-brick-nested-scalar-wt",
    "grid-exact-brick-nested-packet16-wt",
    "grid-exact-brick-nested-cgt64x16-wt",
];

/// The user-path comparison: volley's fastest kernels per ISA and ray kind,
/// obvhs's presets, and Embree's calls when built with it.
fn user_path_accelerators() -> Vec<&'static str> {
    #[allow(unused_mut)]
    let mut names = vec![
        "bvh2-sah-sign-packet16-wt",
        "bvh2-sah-sign-packet256x8-wt",
        "bvh2-sah-sign-packet256x16-wt",
        "bvh2-sah-sign-packet256x16p-wt",
        "obvhs-bvh2-fast",
        "obvhs-cwbvh-fast",
    ];
    #[cfg(feature = "embree")]
    names.extend([
        "embree-high-1",
        "embree-high-8",
        "embree-high-16",
        "embree-high-1m",
    ]);
    names
}

/// obvhs's BVH2 at its fast preset, built and traced through obvhs's own
/// API with nothing of volley's in between.
struct ObvhsDirect {
    bvh: obvhs::bvh2::Bvh2,
    tris: Vec<obvhs::triangle::Triangle>,
}

impl ObvhsDirect {
    fn new(tris: &[volley::geometry::Triangle]) -> Self {
        use glam::Vec3A;
        let input: Vec<obvhs::triangle::Triangle> = tris
            .iter()
            .map(|t| obvhs::triangle::Triangle {
                v0: Vec3A::from(t.v0),
                v1: Vec3A::from(t.v1),
                v2: Vec3A::from(t.v2),
            })
            .collect();
        let mut d = std::time::Duration::default();
        let bvh = obvhs::bvh2::builder::build_bvh2_from_tris(
            &input,
            obvhs::BvhBuildParams::fast_build(),
            &mut d,
        );
        let tris = bvh
            .primitive_indices
            .iter()
            .map(|&i| input[i as usize])
            .collect();
        ObvhsDirect { bvh, tris }
    }

    /// Leaf-order primitive id and t per ray (`u32::MAX` for a miss).
    fn trace(&self, rays: &[Ray], hits: &mut [(u32, f32)]) {
        use glam::Vec3A;
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            let ray =
                obvhs::ray::Ray::new(Vec3A::from(r.origin), Vec3A::from(r.dir), r.tmin, r.tmax);
            let mut hit = obvhs::ray::RayHit::none();
            let found = self
                .bvh
                .ray_traverse(ray, &mut hit, |ray, id| self.tris[id].intersect(ray));
            *h = if found {
                (hit.primitive_id, hit.t)
            } else {
                (u32::MAX, f32::INFINITY)
            };
        }
    }
}

fn user_path(c: &mut Criterion) {
    for scene in bench_scenes() {
        let primary = primary_rays(&scene);
        let bounce = bounce_rays(&scene, &primary);
        for (set, rays, width) in [
            ("primary", &primary, Some(WIDTH as usize)),
            ("bounce", &bounce, None),
        ] {
            let mut group = c.benchmark_group(format!("user/{set}/{}", scene.name));
            group.throughput(Throughput::Elements(rays.len() as u64));
            group.sample_size(10);
            // obvhs called directly, as its own examples do (triangles in
            // its leaf order, `ray_traverse` per ray), beside the report's
            // obvhs row, to show the adapter adds nothing to the timed loop.
            let tris = scene.triangles().expect("a triangle scene");
            let direct = ObvhsDirect::new(tris);
            let mut hits = vec![(u32::MAX, f32::INFINITY); rays.len()];
            group.bench_function(BenchmarkId::from_parameter("obvhs-bvh2-fast-direct"), |b| {
                b.iter(|| direct.trace(black_box(rays), &mut hits))
            });
            for name in user_path_accelerators() {
                let accel = volley::accel::build_accelerator(
                    name,
                    &scene,
                    volley::bvh::BuildParams::default(),
                )
                .unwrap();
                let mut hits = vec![None; rays.len()];
                group.bench_function(BenchmarkId::from_parameter(name), |b| {
                    b.iter(|| match width {
                        Some(w) => accel.trace_image(black_box(rays), w, &mut hits),
                        None => accel.trace(black_box(rays), &mut hits),
                    })
                });
            }
            group.finish();
        }
    }
}

fn traverse(c: &mut Criterion) {
    for scene in bench_scenes() {
        let primary = primary_rays(&scene);
        let bounce = bounce_rays(&scene, &primary);
        for (set, rays, width) in [
            ("primary", &primary, Some(WIDTH as usize)),
            ("bounce", &bounce, None),
        ] {
            // The SoA form is made once, outside the timing, and the hits are
            // traced into SoA columns, as in the report.
            let soa = RaySoA::new(rays, width);
            let stream = RayStream::new(rays, &soa);
            let mut group = c.benchmark_group(format!("kernel/{set}/{}", scene.name));
            group.throughput(Throughput::Elements(rays.len() as u64));
            group.sample_size(10);
            for name in ACCELERATORS {
                let accel = volley::accel::build_accelerator(
                    name,
                    &scene,
                    volley::bvh::BuildParams::default(),
                )
                .unwrap();
                let mut hits = HitSoA::new(rays.len());
                group.bench_function(BenchmarkId::from_parameter(name), |b| {
                    b.iter(|| {
                        accel.trace_stream_soa(black_box(&stream), width, &mut hits.columns())
                    })
                });
            }
            group.finish();
        }
    }
}

criterion_group!(benches, user_path, traverse);
criterion_main!(benches);
