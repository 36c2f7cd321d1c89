//! Grid packet traversal against the scalar grid: the lane-parallel DDA and
//! coherent grid traversal, at 4, 8 and 16 lanes, with both triangle tests
//! and spheres, on flat, nested and bricked grids, must return for every ray
//! the scalar grid's hit on the same structure: the same primitive and the
//! same `t`, `u`, `v`, bit for bit. Ray sets: camera tiles (and the same rays
//! as a plain list), diffuse bounces, rays starting inside, axis-parallel
//! rays with ±0 components, with invalid rays mixed into the packets; and
//! results independent of the thread count.

mod common;

use common::*;
use glam::Vec3;
use volley::accel::spec::Layout;
use volley::accel::{AccelSpec, GridTraversal, PrimKind, Test, build_accelerator};
use volley::bvh::BuildParams;
use volley::geometry::{
    MollerTrumbore, PacketIntersector, Sphere, SphereIntersector, Triangle, Watertight,
};
use volley::grid::{
    Bricked, CellLayout, CellOverlap, Grid, GridCounters, GridPacketCounters, GridParams,
    Insertion, Linear, PacketWalk,
};
use volley::packet::{RaySoA, RayStream};
use volley::protocol;
use volley::ray::{Hit, Ray};
use volley::reference::Reference;
use volley::scene::{self, Geometry, Scene};
use volley::work::Figure;
use wide::{f32x4, f32x8, f32x16};

fn assert_identical(what: &str, rays: &[Ray], scalar: &[Option<Hit>], packet: &[Option<Hit>]) {
    assert_eq!(scalar.len(), packet.len());
    for (i, (s, p)) in scalar.iter().zip(packet).enumerate() {
        let same = match (s, p) {
            (None, None) => true,
            (Some(a), Some(b)) => {
                a.prim == b.prim
                    && a.t.to_bits() == b.t.to_bits()
                    && a.u.to_bits() == b.u.to_bits()
                    && a.v.to_bits() == b.v.to_bits()
            }
            _ => false,
        };
        assert!(
            same,
            "{what}: ray {i} {:?}: scalar {s:?}, packet {p:?}",
            rays[i]
        );
    }
}

/// A ray set: the rays and, for an image, its width.
type Set = (&'static str, Vec<Ray>, Option<usize>);

/// Every packet walk and width on one grid equals the grid's scalar walk.
/// Returns how many rays hit (so callers can check the sets are not trivial).
fn check_grid<P: CellOverlap, I: PacketIntersector<P>, L: CellLayout>(
    label: &str,
    prims: &[P],
    params: GridParams,
    sets: &[Set],
) -> usize {
    let grid = Grid::<P, I, L>::build(prims, params).unwrap();
    let mut hit = 0;
    for (set, rays, width) in sets {
        let scalar: Vec<_> = rays.iter().map(|r| grid.closest_hit(r)).collect();
        hit += scalar.iter().filter(|h| h.is_some()).count();
        let soa = RaySoA::new(rays, *width);
        let stream = RayStream::new(rays, &soa);
        // (walk, rays per packet, lanes)
        let shapes = [
            (PacketWalk::Lanes, 4, 4),
            (PacketWalk::Lanes, 8, 8),
            (PacketWalk::Lanes, 16, 16),
            (PacketWalk::LanesUnion, 4, 4),
            (PacketWalk::LanesUnion, 16, 16),
            (PacketWalk::Coherent, 4, 4),
            (PacketWalk::Coherent, 8, 8),
            (PacketWalk::Coherent, 16, 16),
            (PacketWalk::Coherent, 64, 16),
            (PacketWalk::Coherent, 256, 16),
        ];
        for (walk, size, lanes) in shapes {
            let mut hits = vec![None; rays.len()];
            match (size, lanes) {
                (4, _) => grid.trace_packets::<f32x4, 1>(&stream, &mut hits, *width, walk),
                (8, _) => grid.trace_packets::<f32x8, 1>(&stream, &mut hits, *width, walk),
                (16, _) => grid.trace_packets::<f32x16, 1>(&stream, &mut hits, *width, walk),
                (64, _) => grid.trace_packets::<f32x16, 4>(&stream, &mut hits, *width, walk),
                _ => grid.trace_packets::<f32x16, 16>(&stream, &mut hits, *width, walk),
            }
            let what = format!(
                "{label} {}-{} {walk:?} {size}x{lanes} {set}",
                params.insertion.name(),
                L::NAME,
            );
            assert_identical(&what, rays, &scalar, &hits);
        }
    }
    hit
}

/// Flat and nested grids in both insertions and layouts, and a coarse
/// nested grid (λ = 0.5, K = 4) so that many lanes meet refined cells.
fn check_variants<P: CellOverlap, I: PacketIntersector<P>>(label: &str, prims: &[P], sets: &[Set]) {
    let mut hits = 0;
    for insertion in Insertion::ALL {
        for nested in [false, true] {
            let params = GridParams::new(insertion, nested);
            hits += check_grid::<P, I, Linear>(label, prims, params, sets);
            hits += check_grid::<P, I, Bricked>(label, prims, params, sets);
        }
        let coarse = GridParams {
            lambda: 0.5,
            max_cell_objects: 4,
            ..GridParams::new(insertion, true)
        };
        let g = Grid::<P, I, Linear>::build(prims, coarse).unwrap();
        assert!(g.stats().nested_grids > 0, "{label}: coarse grid nests");
        hits += check_grid::<P, I, Linear>(label, prims, coarse, sets);
    }
    assert!(hits > 0, "{label}: some rays hit");
}

fn with_invalid_rays(mut rays: Vec<Ray>) -> Vec<Ray> {
    let o = Vec3::splat(0.5);
    let bad = [
        Ray::infinite(Vec3::new(f32::NAN, 0.5, 0.5), Vec3::X),
        Ray::infinite(o, Vec3::ZERO),
        Ray::new(o, Vec3::X, 1.0, 0.5),
        Ray::infinite(o, Vec3::new(f32::INFINITY, 0.0, 0.0)),
    ];
    for (k, r) in bad.iter().cycle().take(rays.len() / 37).enumerate() {
        let at = (k * 37 + 5) % rays.len();
        rays[at] = *r;
    }
    rays
}

/// Camera tiles (as an image and as a plain list), bounces, inside and axis
/// rays for a triangle scene, invalid rays mixed into the non-image sets.
fn triangle_sets(scene: &Scene, tris: &[Triangle], w: u32, h: u32) -> Vec<Set> {
    let primary = scene.camera.basis(w, h).rays();
    let reference = Reference::new(tris);
    let refs = reference_hits(&reference, &primary);
    let bounce = protocol::bounce_rays(scene, &primary, &refs);
    let b = scene.bounds();
    let e = b.max - b.min;
    let inside: Vec<Ray> = random_rays(600, 31)
        .into_iter()
        .map(|r| Ray::infinite(b.min + r.origin * e, r.dir))
        .collect();
    let axis: Vec<Ray> = axis_rays(300, 32)
        .into_iter()
        .map(|r| Ray::infinite(b.min + r.origin * e, r.dir))
        .collect();
    vec![
        ("camera", primary.clone(), Some(w as usize)),
        ("camera-list", with_invalid_rays(primary), None),
        ("bounce", with_invalid_rays(bounce), None),
        ("inside", with_invalid_rays(inside), None),
        ("axis", with_invalid_rays(axis), None),
    ]
}

fn triangle_scene(scene: &Scene, w: u32, h: u32) {
    let tris = scene.triangles().unwrap();
    let sets = triangle_sets(scene, tris, w, h);
    check_variants::<Triangle, Watertight>(&scene.name, tris, &sets);
    check_variants::<Triangle, MollerTrumbore>(&scene.name, tris, &sets);
}

#[test]
fn soup_packets_equal_scalar_grid() {
    let scene = Scene {
        name: "soup".into(),
        geometry: Geometry::Triangles(soup(2000, 0.05, 41)),
        camera: scene::Camera::new(Vec3::new(0.5, 0.5, 3.0), Vec3::splat(0.5), 45.0),
        objects: Vec::new(),
        instances: Vec::new(),
    };
    triangle_scene(&scene, 48, 32);
}

#[test]
fn flake_packets_equal_scalar_grid() {
    let scene = scene::load_scene("flake").unwrap();
    triangle_scene(&scene, 64, 40);
}

#[test]
fn protocol_meshes_packets_equal_scalar_grid() {
    for name in ["bunny", "cornell"] {
        let Ok(scene) = scene::load_scene(name) else {
            eprintln!("skipped {name}: mesh not found (set VOLLEY_DATA)");
            continue;
        };
        let tris = scene.triangles().unwrap();
        let sets = triangle_sets(&scene, tris, 64, 36);
        for nested in [false, true] {
            let params = GridParams::new(Insertion::Exact, nested);
            check_grid::<Triangle, Watertight, Bricked>(name, tris, params, &sets);
        }
    }
}

#[test]
fn sphere_flake_packets_equal_scalar_grid() {
    let scene = scene::load_scene("flake-spheres").unwrap();
    let spheres: &[Sphere] = scene.spheres().unwrap();
    let b = scene.bounds();
    let e = b.max - b.min;
    let w = 48;
    let primary = scene.camera.basis(w, 32).rays();
    let inside: Vec<Ray> = random_rays(600, 51)
        .into_iter()
        .map(|r| Ray::infinite(b.min + r.origin * e, r.dir))
        .collect();
    let axis: Vec<Ray> = axis_rays(300, 52)
        .into_iter()
        .map(|r| Ray::infinite(b.min + r.origin * e, r.dir))
        .collect();
    let sets: Vec<Set> = vec![
        ("camera", primary.clone(), Some(w as usize)),
        ("camera-list", with_invalid_rays(primary), None),
        ("inside", with_invalid_rays(inside), None),
        ("axis", with_invalid_rays(axis), None),
    ];
    check_variants::<Sphere, SphereIntersector>("flake-spheres", spheres, &sets);
}

/// Packet names build and trace through the accelerator interface, equal
/// their scalar names, do not depend on the thread count, and report work
/// with utilization shares in [0, 1].
#[test]
fn packet_names_trace_report_work_and_ignore_thread_count() {
    let scene = scene::load_scene("flake").unwrap();
    let (w, h) = (96usize, 64usize);
    let rays = scene.camera.basis(w as u32, h as u32).rays();
    let soa = RaySoA::new(&rays, Some(w));
    let stream = RayStream::new(&rays, &soa);
    // Every packet traversal of the bricked nested grid this build has.
    let names = volley_names(PrimKind::Triangle, |s| {
        let AccelSpec::Grid(g) = s else { return false };
        let shape = (g.insertion, g.layout, g.nested, g.test);
        shape == (Insertion::Exact, Layout::Brick, true, Test::Watertight)
            && g.traversal != GridTraversal::Scalar
    });
    assert_eq!(names.len(), 11, "{names:?}");
    let scalar = build_accelerator(
        "grid-exact-brick-nested-scalar-wt",
        &scene,
        BuildParams::default(),
    )
    .unwrap();
    let mut expect = vec![None; rays.len()];
    scalar.trace(&rays, &mut expect);
    for name in &names {
        let a = build_accelerator(name, &scene, BuildParams::default()).unwrap();
        assert_eq!(a.name(), name);
        let mut one = vec![None; rays.len()];
        a.trace_stream(&stream, Some(w), &mut one);
        assert_identical(name, &rays, &expect, &one);
        let mut listed = vec![None; rays.len()];
        a.trace(&rays, &mut listed);
        assert_identical(name, &rays, &expect, &listed);
        for threads in [2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut many = vec![None; rays.len()];
            pool.install(|| a.trace_parallel(&stream, &mut many, 1000, Some(w)));
            assert_identical(&format!("{name} {threads} threads"), &rays, &one, &many);
        }
        let work = a.work(&stream, Some(w));
        for key in ["step SIMD utilization", "prim SIMD utilization"] {
            let Some(Figure::Share(share)) = work.get(key) else {
                panic!("{name}: no share {key}")
            };
            assert!(share > 0.0 && share <= 1.0, "{name}: {key} = {share}");
        }
        let Some(Figure::PerRay(cells)) = work.get("lane cells per ray") else {
            panic!("{name}: no lane cells per ray")
        };
        assert!(cells > 0.0, "{name}: cells per ray {cells}");
    }
}

/// The lane DDA does the scalar walk's work, lane by lane: the same number
/// of cells visited and of primitive tests (lane tests plus those of nested
/// walks on the scalar path), on flat and coarse nested grids.
#[test]
fn lane_dda_visits_the_scalar_cells_and_tests() {
    let scene = scene::load_scene("flake").unwrap();
    let tris = scene.triangles().unwrap();
    let sets = triangle_sets(&scene, tris, 48, 32);
    let coarse = GridParams {
        lambda: 0.5,
        max_cell_objects: 4,
        ..GridParams::new(Insertion::Exact, true)
    };
    for params in [GridParams::new(Insertion::Exact, false), coarse] {
        let grid = Grid::<Triangle, Watertight, Bricked>::build(tris, params).unwrap();
        for (set, rays, width) in &sets {
            let mut scalar = GridCounters::default();
            for r in rays {
                grid.closest_hit_counted(r, false, &mut scalar);
            }
            let soa = RaySoA::new(rays, *width);
            let stream = RayStream::new(rays, &soa);
            let mut c = GridPacketCounters::default();
            let mut hits = vec![None; rays.len()];
            grid.trace_packets_counted::<f32x8, 1>(
                &stream,
                &mut hits,
                *width,
                PacketWalk::Lanes,
                &mut c,
            );
            assert_eq!(c.lane_cells + c.scalar.cells, scalar.cells, "{set}: cells");
            assert_eq!(c.prim_lanes + c.scalar.prims, scalar.prims, "{set}: tests");
            assert!(c.step_lanes <= c.steps * 8 && c.prim_lanes <= c.prim_tests * 8);
            if params.nested {
                assert!(c.scalar_walks > 0, "{set}: coarse grid has nested walks");
            }
        }
    }
}
