//! The SAH kd-tree: its invariants against the primitives, its closest hits
//! against the binary BVH's (same triangle, same `t` bits) and the f64
//! reference, its packets against its single rays bit for bit (image tiles
//! whose lanes span several octants, and octant groups), rays lying in its
//! split planes, and its errors.

mod common;

use common::*;
use glam::Vec3;
use volley::accel::{Accelerator, build_accelerator};
use volley::bvh::{BuildParams, Bvh, SignOrdered};
use volley::geometry::{
    GeometryError, Intersector, MollerTrumbore, PacketIntersector, Sphere, SphereIntersector,
    Triangle, Watertight,
};
use volley::kd::{KdClip, KdParams, KdTree};
use volley::packet::RayStream;
use volley::protocol;
use volley::ray::{Hit, Ray};
use volley::reference::Reference;
use volley::scene::{self, Geometry, Scene};

fn soup_scene(tris: Vec<Triangle>) -> Scene {
    let camera = scene::auto_camera(&volley::aabb::Aabb::new(Vec3::ZERO, Vec3::ONE));
    Scene::new("soup", Geometry::Triangles(tris), camera)
}
use wide::{f32x4, f32x8, f32x16};

fn bits(h: &Option<Hit>) -> Option<(u32, u32, u32, u32)> {
    h.map(|h| (h.prim, h.t.to_bits(), h.u.to_bits(), h.v.to_bits()))
}

fn key(h: &Option<Hit>) -> Option<(u32, u32)> {
    h.map(|h| (h.prim, h.t.to_bits()))
}

/// A soup with large and tiny triangles, axis-aligned ones lying in likely
/// split planes, and exact duplicates (ties).
fn hard_soup() -> Vec<Triangle> {
    let mut t = soup(400, 0.05, 3);
    t.extend(soup(20, 0.6, 4));
    for k in 0..8 {
        let z = k as f32 / 8.0;
        t.push(Triangle::new(
            Vec3::new(0.0, 0.0, z),
            Vec3::new(1.0, 0.0, z),
            Vec3::new(0.0, 1.0, z),
        ));
    }
    let dup = t[7];
    t.push(dup);
    t
}

#[test]
fn every_leaf_lists_what_meets_its_padded_voxel() {
    let tris = hard_soup();
    for params in [
        KdParams::default(),
        KdParams {
            prim_cost: 4.0,
            bins: 8,
            ..KdParams::default()
        },
    ] {
        let kd = KdTree::<Triangle, Watertight>::build(&tris, params).unwrap();
        kd.check_invariants(&tris).unwrap();
        assert!(kd.stats.inner > 10, "{:?}", kd.stats);
        assert!(kd.stats.duplication() >= 1.0);
    }
    let spheres: Vec<Sphere> = soup(300, 0.02, 9)
        .iter()
        .map(|t| Sphere::new(t.v0, 0.01 + t.v1.x * 0.02))
        .collect();
    let kd = KdTree::<Sphere, SphereIntersector>::build(&spheres, KdParams::default()).unwrap();
    kd.check_invariants(&spheres).unwrap();
    assert_eq!(std::mem::size_of::<volley::kd::KdNode>(), 8);
}

/// The check fails on a tree with a leaf entry removed (the invariant can
/// fail).
#[test]
fn the_invariant_check_sees_a_missing_entry() {
    let tris = hard_soup();
    let mut kd = KdTree::<Triangle, Watertight>::build(&tris, KdParams::default()).unwrap();
    let slot = kd.leaves.ids.iter().position(|&id| id == 5).unwrap();
    kd.leaves.ids[slot] = 6;
    let err = kd.check_invariants(&tris).unwrap_err();
    assert!(err.contains("primitive 5"), "{err}");
}

fn same_as_bvh2<P: KdClip, I: Intersector<P>>(prims: &[P], rays: &[Ray], what: &str) {
    let kd = KdTree::<P, I>::build(prims, KdParams::default()).unwrap();
    let bvh = Bvh::<P, I>::build(prims, BuildParams::default()).unwrap();
    let mut hits = 0;
    for (i, r) in rays.iter().enumerate() {
        let (k, b) = (kd.closest_hit(r), bvh.closest_hit::<SignOrdered>(r));
        assert_eq!(key(&k), key(&b), "{what}: ray {i} {r:?}");
        assert_eq!(kd.any_hit(r), b.is_some(), "{what}: any hit, ray {i}");
        hits += b.is_some() as usize;
    }
    assert!(hits > rays.len() / 10, "{what}: {hits} hits");
}

#[test]
fn closest_hits_are_the_bvh2s_on_soups_and_axis_rays() {
    let tris = hard_soup();
    let mut rays = random_rays(4000, 21);
    rays.extend(axis_rays(600, 22));
    same_as_bvh2::<Triangle, Watertight>(&tris, &rays, "soup wt");
    same_as_bvh2::<Triangle, MollerTrumbore>(&tris, &rays, "soup mt");
    // A flat scene, and the flat grid's shared edges and vertices hit head
    // on by axis rays.
    let flat = flat_grid(24);
    let mut rng = Rng::new(5);
    let mut rays: Vec<Ray> = (0..3000)
        .map(|_| {
            let o = Vec3::new(rng.f32(), 1.0, rng.f32());
            Ray::infinite(o, Vec3::new(rng.f32() - 0.5, -1.0, rng.f32() - 0.5))
        })
        .collect();
    for i in 0..=24 {
        for j in 0..=24 {
            let p = Vec3::new(i as f32 / 24.0, 2.0, j as f32 / 24.0);
            rays.push(Ray::infinite(p, Vec3::new(0.0, -1.0, -0.0)));
        }
    }
    same_as_bvh2::<Triangle, Watertight>(&flat, &rays, "flat grid");
}

/// Rays whose origin lies exactly in a split plane, travelling inside it
/// (both children, NaN plane distance) or across it, with `±0`
/// components: the hits are the list's.
#[test]
fn rays_in_split_planes_hit_what_the_list_hits() {
    let tris = hard_soup();
    let kd = KdTree::<Triangle, Watertight>::build(&tris, KdParams::default()).unwrap();
    let planes: Vec<(usize, f32)> = kd
        .nodes
        .iter()
        .filter(|n| !n.is_leaf())
        .map(|n| (n.axis(), n.split()))
        .take(300)
        .collect();
    assert!(planes.len() >= 100);
    let mut rng = Rng::new(8);
    let mut rays = Vec::new();
    for &(a, s) in &planes {
        let mut o = rng.vec3(0.0, 1.0).to_array();
        o[a] = s;
        let mut d = rng.unit_vector().to_array();
        let mut inside = d;
        inside[a] = if rng.f32() < 0.5 { 0.0 } else { -0.0 };
        d[(a + 1) % 3] = 0.0;
        for dir in [d, inside] {
            rays.push(Ray::infinite(Vec3::from_array(o), Vec3::from_array(dir)));
        }
    }
    let scene = soup_scene(tris.clone());
    let list = build_accelerator("list-scalar-wt", &scene, BuildParams::default()).unwrap();
    for name in ["kd-sah-scalar-wt", "kd-sah-packet8-wt"] {
        let a = build_accelerator(name, &scene, BuildParams::default()).unwrap();
        let (mut got, mut want) = (vec![None; rays.len()], vec![None; rays.len()]);
        a.trace(&rays, &mut got);
        list.trace(&rays, &mut want);
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(key(g), key(w), "{name}: ray {i} {:?}", rays[i]);
        }
    }
}

fn packets_match<P: KdClip, I: PacketIntersector<P>>(
    prims: &[P],
    rays: &[Ray],
    width: Option<usize>,
    what: &str,
) {
    let kd = KdTree::<P, I>::build(prims, KdParams::default()).unwrap();
    let scalar: Vec<_> = rays.iter().map(|r| kd.closest_hit(r)).collect();
    let stream = RayStream::of_rays(rays);
    let check = |hits: Vec<Option<Hit>>, lanes: usize| {
        for (i, (h, s)) in hits.iter().zip(&scalar).enumerate() {
            assert_eq!(bits(h), bits(s), "{what}, {lanes} lanes: ray {i}");
        }
    };
    let mut h = vec![None; rays.len()];
    kd.trace_packets::<f32x4>(&stream, width, &mut h);
    check(h.clone(), 4);
    kd.trace_packets::<f32x8>(&stream, width, &mut h);
    check(h.clone(), 8);
    kd.trace_packets::<f32x16>(&stream, width, &mut h);
    check(h, 16);
}

/// Primary rays in image tiles (the tiles on the image's centre lines mix
/// octants) and bounce rays in octant groups, on a procedural scene and the
/// bunny when the data is there.
#[test]
fn packets_give_the_single_rays_hits_bit_for_bit() {
    let mut scenes = vec![scene::load_scene("stadium").unwrap()];
    match scene::load_scene("bunny") {
        Ok(s) => scenes.push(s),
        Err(e) => eprintln!("skipped bunny: {e}"),
    }
    for scene in &scenes {
        let tris = scene.triangles().unwrap();
        let basis = scene.camera.basis(96, 64);
        let primary = basis.rays();
        let reference = Reference::new(tris);
        let refs = reference_hits(&reference, &primary);
        let bounce = protocol::bounce_rays(scene, &primary, &refs);
        packets_match::<Triangle, Watertight>(tris, &primary, Some(96), &scene.name);
        packets_match::<Triangle, Watertight>(tris, &bounce, None, &scene.name);
        packets_match::<Triangle, MollerTrumbore>(tris, &bounce, None, &scene.name);
    }
    let spheres = scene::load_scene("flake-spheres").unwrap();
    let s = spheres.spheres().unwrap();
    let rays = spheres.camera.basis(64, 48).rays();
    packets_match::<Sphere, SphereIntersector>(s, &rays, Some(64), "flake spheres");
}

/// On the protocol's camera and bounce rays the kd-tree agrees with the
/// f64 reference as the BVH does (the tolerances of `tests/common`), and
/// with the BVH2 exactly.
#[test]
fn protocol_meshes_agree_with_the_reference_and_the_bvh2() {
    for name in ["stadium", "bunny", "cornell"] {
        let scene = match scene::load_scene(name) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("skipped {name}: {e}");
                continue;
            }
        };
        let tris = scene.triangles().unwrap();
        let reference = Reference::new(tris);
        let mut rays = scene.camera.basis(160, 90).rays();
        let refs = reference_hits(&reference, &rays);
        rays.extend(protocol::bounce_rays(&scene, &rays.clone(), &refs));
        let refs = reference_hits(&reference, &rays);
        let kd = KdTree::<Triangle, Watertight>::build(tris, KdParams::default()).unwrap();
        let hits: Vec<_> = rays.iter().map(|r| kd.closest_hit(r)).collect();
        check_agreement(&format!("{name} kd"), tris, &rays, &hits, &refs, 5e-4);
        same_as_bvh2::<Triangle, Watertight>(tris, &rays, name);
    }
}

#[test]
fn bad_input_is_an_error_and_empty_scenes_miss() {
    let bad = vec![
        Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y),
        Triangle::new(Vec3::ZERO, Vec3::X, Vec3::new(0.0, f32::INFINITY, 0.0)),
    ];
    let err = KdTree::<Triangle, Watertight>::build(&bad, KdParams::default()).unwrap_err();
    assert!(
        matches!(err, GeometryError::NonFinite { index: 1 }),
        "{err}"
    );
    let empty = KdTree::<Triangle, Watertight>::build(&[], KdParams::default()).unwrap();
    empty.check_invariants(&[]).unwrap();
    let r = Ray::infinite(Vec3::ZERO, Vec3::Z);
    assert_eq!(empty.closest_hit(&r), None);
    let mut h = vec![Some(Hit::new(0, 1.0, 0.0, 0.0))];
    empty.trace_packets::<f32x8>(&RayStream::of_rays(&[r]), None, &mut h);
    assert_eq!(h, vec![None]);
    // Invalid rays miss, in a packet too, without disturbing valid lanes.
    let one = KdTree::<Triangle, Watertight>::build(&bad[..1], KdParams::default()).unwrap();
    let good = Ray::infinite(Vec3::new(0.2, 0.2, -1.0), Vec3::Z);
    let rays = [
        good,
        Ray::infinite(Vec3::new(0.2, 0.2, -1.0), Vec3::ZERO),
        Ray::new(Vec3::new(0.2, 0.2, -1.0), Vec3::Z, 2.0, 1.0),
        Ray::infinite(Vec3::new(f32::NAN, 0.2, -1.0), Vec3::Z),
    ];
    let mut h = vec![None; rays.len()];
    one.trace_packets::<f32x4>(&RayStream::of_rays(&rays), None, &mut h);
    assert_eq!(key(&h[0]), key(&one.closest_hit(&good)));
    assert!(
        h[0].is_some() && h[1..].iter().all(|h| h.is_none()),
        "{h:?}"
    );
    assert!(rays[1..].iter().all(|r| one.closest_hit(r).is_none()));
}

/// The accelerator's stats name the structure's figures.
#[test]
fn stats_show_the_tree() {
    let scene = soup_scene(hard_soup());
    let a: Box<dyn Accelerator> =
        build_accelerator("kd-sah-packet16-wt", &scene, BuildParams::default()).unwrap();
    let rows = a.stats();
    let get = |k: &str| rows.iter().find(|(n, _)| *n == k).map(|(_, v)| v.clone());
    assert_eq!(get("node bytes").as_deref(), Some("8"));
    assert_eq!(get("lanes").as_deref(), Some("16"));
    assert!(get("entries per primitive").is_some() && get("depth (limit)").is_some());
}
