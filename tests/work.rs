//! Work per ray (`volley::work`), the numbers behind cost images: every
//! volley accelerator counts it, in ray order, and the per-ray figures add
//! up to the traversal's own totals.

mod common;

use common::*;
use glam::Vec3;
use volley::accel::{accelerator_names, build_accelerator};
use volley::bvh::{BuildParams, Bvh, PacketCounters, PacketOptions, SignOrdered};
use volley::geometry::{Triangle, Watertight};
use volley::packet::{RaySoA, RayStream};
use volley::ray::Ray;
use volley::scene;
use volley::work::WorkBasis;
use wide::f32x8;

/// Every traversal shape of the sign order, every test, every grid.
fn names(kind: &str) -> Vec<String> {
    accelerator_names(kind)
        .into_iter()
        .filter(|n| !n.starts_with("bvh2-") || n.starts_with("bvh2-sah-sign-"))
        .collect()
}

/// Rays that the defined result "no hit" answers without traversal.
fn invalid_rays() -> Vec<Ray> {
    let o = Vec3::new(0.1, 0.2, -3.0);
    vec![
        Ray::new(o, Vec3::ZERO, 0.0, f32::INFINITY),
        Ray::new(o, Vec3::new(f32::NAN, 0.0, 1.0), 0.0, f32::INFINITY),
        Ray::new(Vec3::new(f32::INFINITY, 0.0, 0.0), Vec3::Z, 0.0, 1.0),
        Ray::new(o, Vec3::Z, 2.0, 1.0),
    ]
}

#[test]
fn every_accelerator_counts_work_for_each_ray() {
    for scene_name in ["flake", "flake-spheres"] {
        let scene = scene::load_scene(scene_name).unwrap();
        let (w, h) = (40u32, 36u32);
        let image = scene.camera.basis(w, h).rays();
        let list: Vec<Ray> = random_rays(500, 3)
            .into_iter()
            .chain(axis_rays(60, 4))
            .chain(invalid_rays())
            .collect();
        for name in names(scene.kind()) {
            let a = build_accelerator(&name, &scene, BuildParams::default()).unwrap();
            for (rays, width) in [(&image, Some(w as usize)), (&list, None)] {
                let soa = RaySoA::new(rays, width);
                let stream = RayStream::new(rays, &soa);
                let work = a
                    .work_per_ray(&stream, width)
                    .unwrap_or_else(|| panic!("{name} counts its work"));
                let mut hits = vec![None; rays.len()];
                a.trace_stream(&stream, width, &mut hits);
                assert_eq!(work.len(), rays.len(), "{name}");
                let packets = name.contains("packet") || name.contains("-cgt");
                assert_eq!(work.lanes.is_some(), packets, "{name}");
                let expected_unit = if name.starts_with("grid-") {
                    "cells"
                } else {
                    "box tests"
                };
                assert_eq!(work.steps_unit, expected_unit, "{name}");
                let per_own_ray = work.basis != WorkBasis::PacketMean;
                for (i, (r, hit)) in rays.iter().zip(&hits).enumerate() {
                    let (s, p) = (work.steps[i], work.prims[i]);
                    let what = format!("{name} ({width:?}) ray {i}");
                    assert!(s.is_finite() && s >= 0.0, "{what}: steps {s}");
                    assert!(p.is_finite() && p >= 0.0, "{what}: prims {p}");
                    if let Some(l) = &work.lanes {
                        assert!((0.0..=1.0).contains(&l[i]), "{what}: lanes {}", l[i]);
                    }
                    if !per_own_ray {
                        continue;
                    }
                    if r.validate().is_err() {
                        assert_eq!((s, p), (0.0, 0.0), "{what}: invalid ray");
                    }
                    if hit.is_some() {
                        // It tested at least the primitive it hit, in a box
                        // or cell that held it.
                        assert!(p >= 1.0 && s >= 1.0, "{what}: hit with {s} steps, {p} prims");
                    }
                }
            }
        }
    }
}

/// BVH packets: the lanes' live box tests and primitive tests add up to
/// the counters' totals, the lanes' utilization is that of their register,
/// and counting per ray leaves the hits and the totals as they are.
#[test]
fn packet_lane_work_adds_up_to_the_packet_totals() {
    let tris = soup(400, 0.08, 21);
    let bvh = Bvh::<Triangle, Watertight>::build(&tris, BuildParams::default()).unwrap();
    let rays: Vec<Ray> = random_rays(1000, 8)
        .into_iter()
        .chain(invalid_rays())
        .collect();
    let soa = RaySoA::new(&rays, None);
    let stream = RayStream::new(&rays, &soa);
    for opts in [
        PacketOptions {
            hybrid_threshold: 0,
            packed_leaves: false,
        },
        PacketOptions {
            hybrid_threshold: 0,
            packed_leaves: true,
        },
    ] {
        let mut plain = PacketCounters::default();
        let mut plain_hits = vec![None; rays.len()];
        bvh.trace_packets_counted::<f32x8, SignOrdered, 4>(
            &stream,
            &mut plain_hits,
            None,
            opts,
            &mut plain,
        );
        let mut c = PacketCounters::per_ray(rays.len(), 8);
        let mut hits = vec![None; rays.len()];
        bvh.trace_packets_counted::<f32x8, SignOrdered, 4>(&stream, &mut hits, None, opts, &mut c);
        let work = c.take_work().expect("kept per ray");
        assert_eq!(hits, plain_hits, "{opts:?}");
        assert_eq!(c, plain, "{opts:?}: totals do not depend on the tally");
        let steps: f64 = work.steps.iter().map(|&s| s as f64).sum();
        let prims: f64 = work.prims.iter().map(|&p| p as f64).sum();
        assert_eq!(steps, c.box_live_lanes as f64, "{opts:?}");
        assert_eq!(prims, c.prim_lanes as f64, "{opts:?}");
        assert_eq!(work.basis, WorkBasis::Lane);
    }
    // One register with the hybrid fallback: the lanes handed to the scalar
    // kernel carry its box and primitive tests, so the lanes' figures are at
    // least the packet's own.
    let opts = PacketOptions {
        hybrid_threshold: 4,
        packed_leaves: false,
    };
    let mut c = PacketCounters::per_ray(rays.len(), 8);
    let mut hits = vec![None; rays.len()];
    bvh.trace_packets_counted::<f32x8, SignOrdered, 1>(&stream, &mut hits, None, opts, &mut c);
    let work = c.take_work().expect("kept per ray");
    assert!(c.scalar_lanes > 0, "the fallback ran");
    let prims: f64 = work.prims.iter().map(|&p| p as f64).sum();
    assert!(prims > c.prim_lanes as f64, "{prims} vs {}", c.prim_lanes);
}
