//! The wide BVH: its invariants over every arity and builder, and its
//! closest hits equal to the binary tree's bit for bit (same primitive,
//! same `t`, `u` and `v`) in every child order, on the stress suite's hard
//! cases and on random and axis-parallel rays.

mod common;

use common::*;
use glam::Vec3;
use volley::bvh::wide::quantized::check_quantized;
use volley::bvh::wide::{BlockTest, QuantLanes, QuantNode, WideBlockBvh, WideBvh, WideLanes};
use volley::bvh::{
    BuildParams, Builder, Bvh, ChildOrder, DistanceOrdered, LeftFirst, ReversedSign, SignOrdered,
};
use volley::geometry::{
    Intersector, MollerTrumbore, Plucker, Primitive, Sphere, SphereIntersector, Triangle,
    Watertight,
};
use volley::ray::Ray;
use volley::stress::{StressSize, cases};
use wide::{f32x4, f32x8, f32x16};

fn params(builder: Builder, leaf: usize) -> BuildParams {
    BuildParams {
        builder,
        max_leaf_size: leaf,
        ..BuildParams::default()
    }
}

/// Every order's closest and any hits on the `K`-wide tree equal the
/// binary sign-ordered tree's.
fn agree<P: Primitive, I: Intersector<P>, K: WideLanes>(
    what: &str,
    prims: &[P],
    rays: &[Ray],
    params: BuildParams,
) {
    let binary = Bvh::<P, I>::build(prims, params).unwrap();
    let wide = WideBvh::<P, I, K>::build(prims, params).unwrap();
    wide.check_invariants()
        .unwrap_or_else(|e| panic!("{what} {}-wide: {e}", K::LANES));
    fn each<P: Primitive, I: Intersector<P>, K: WideLanes, O: ChildOrder>(
        what: &str,
        binary: &Bvh<P, I>,
        wide: &WideBvh<P, I, K>,
        rays: &[Ray],
    ) {
        for (i, r) in rays.iter().enumerate() {
            let (b, w) = (
                binary.closest_hit::<SignOrdered>(r),
                wide.closest_hit::<O>(r),
            );
            let bits = |h: Option<volley::ray::Hit>| {
                h.map(|h| (h.prim, h.t.to_bits(), h.u.to_bits(), h.v.to_bits()))
            };
            assert_eq!(
                bits(w),
                bits(b),
                "{what} {}-wide {}: ray {i} {r:?}",
                K::LANES,
                O::NAME
            );
            if i % 4 == 0 {
                assert_eq!(
                    wide.any_hit::<O>(r),
                    b.is_some(),
                    "{what}: any hit, ray {i}"
                );
            }
        }
    }
    each::<P, I, K, SignOrdered>(what, &binary, &wide, rays);
    each::<P, I, K, LeftFirst>(what, &binary, &wide, rays);
    each::<P, I, K, ReversedSign>(what, &binary, &wide, rays);
    each::<P, I, K, DistanceOrdered>(what, &binary, &wide, rays);
}

fn every_width<P: Primitive, I: Intersector<P>>(
    what: &str,
    prims: &[P],
    rays: &[Ray],
    p: BuildParams,
) {
    agree::<P, I, f32x4>(what, prims, rays, p);
    agree::<P, I, f32x8>(what, prims, rays, p);
    agree::<P, I, f32x16>(what, prims, rays, p);
}

#[test]
fn wide_hits_are_the_binary_trees_on_the_stress_cases() {
    for case in cases(StressSize::Small) {
        let rays: Vec<Ray> = case.rays.iter().copied().step_by(3).collect();
        let p = params(Builder::Sah, 4);
        every_width::<Triangle, Watertight>(&case.name, &case.tris, &rays, p);
    }
}

#[test]
fn wide_hits_are_the_binary_trees_for_every_builder_test_and_leaf_size() {
    let tris = soup(2000, 8.0, 3);
    let mut rays = random_rays(1500, 9);
    rays.extend(axis_rays(600, 10));
    for builder in Builder::ALL {
        for leaf in [1, 4, 16] {
            let p = params(builder, leaf);
            let what = format!("soup {builder:?} leaf {leaf}");
            every_width::<Triangle, Watertight>(&what, &tris, &rays, p);
            every_width::<Triangle, MollerTrumbore>(&what, &tris, &rays, p);
        }
    }
    let mut rng = Rng::new(4);
    let spheres: Vec<Sphere> = (0..500)
        .map(|_| Sphere::new(rng.vec3(0.0, 1.0), 0.01 + 0.03 * rng.f32()))
        .collect();
    every_width::<Sphere, SphereIntersector>("spheres", &spheres, &rays, params(Builder::Sah, 4));
}

#[test]
fn tiny_and_empty_scenes_have_valid_wide_trees() {
    let tris = soup(40, 8.0, 5);
    let rays = random_rays(400, 6);
    for n in [0, 1, 2, 3, 5, 17, 40] {
        every_width::<Triangle, Watertight>(
            &format!("{n} triangles"),
            &tris[..n],
            &rays,
            params(Builder::Sah, 4),
        );
    }
    let empty = WideBvh::<Triangle, Watertight, f32x8>::build(&[], BuildParams::default()).unwrap();
    assert!(empty.nodes.is_empty());
    assert_eq!(empty.closest_hit::<SignOrdered>(&rays[0]), None);
}

#[test]
fn leaves_are_capped_at_16_and_slots_mostly_fill() {
    let tris = soup(5000, 8.0, 7);
    let wide =
        WideBvh::<Triangle, Watertight, f32x8>::build(&tris, params(Builder::Sah, 64)).unwrap();
    wide.check_invariants().unwrap();
    let s = wide.stats();
    assert_eq!(wide.params.max_leaf_size, 16);
    assert!(s.max_leaf_size <= 16, "{s:?}");
    assert_eq!(s.node_bytes, 256);
    // The SAH collapse may leave a slot empty where filling it costs more
    // (the unit tests in `collapse.rs` hold it to the optimum), but most
    // slots hold a child.
    assert!(s.fill > 0.5, "{s:?}");
    assert!(
        s.max_depth < wide.binary.max_depth,
        "{s:?} vs {:?}",
        wide.binary
    );
}

#[test]
fn a_loose_slot_box_is_named_by_the_invariant_check() {
    let tris = soup(300, 8.0, 8);
    let mut wide =
        WideBvh::<Triangle, Watertight, f32x4>::build(&tris, BuildParams::default()).unwrap();
    wide.check_invariants().unwrap();
    let mut b = wide.nodes[0].slot_bounds(0);
    b.max += Vec3::splat(1.0);
    let h = wide.nodes[0].handle(0);
    wide.nodes[0].set(0, &b, h);
    let err = wide.check_invariants().unwrap_err();
    assert!(err.starts_with("node 0 slot 0: box"), "{err}");
}

/// With triangle blocks, closest and any hits equal those of the binary
/// tree with the same leaves and test, lane for triangle, bit for bit. With
/// the watertight test every order gives the binary sign order's hits: its
/// t lies in the triangle's box interval, so which of two hits wins does
/// not depend on the order leaves are visited in. Möller–Trumbore's t can
/// lie outside it on grazing rays, where a box culled after a farther hit
/// held a nearer one; its blocks are held to the binary tree visiting the
/// leaves in the same order (sign and left-first).
fn blocks_agree<K: WideLanes, T: BlockTest>(
    what: &str,
    tris: &[Triangle],
    rays: &[Ray],
    params: BuildParams,
) {
    let binary =
        Bvh::<Triangle, T>::build(tris, WideBlockBvh::<K, T>::binary_params(params)).unwrap();
    let wide = WideBlockBvh::<K, T>::build(tris, params).unwrap();
    let (w, b) = (&wide.binary, binary.stats());
    let shape = |s: &volley::bvh::BvhStats| (s.nodes, s.leaves, s.max_leaf_size, s.sah_cost);
    assert_eq!(shape(w), shape(&b), "{what}: the same binary tree");
    fn each<K: WideLanes, T: BlockTest, O: ChildOrder, BinaryOrder: ChildOrder>(
        what: &str,
        binary: &Bvh<Triangle, T>,
        wide: &WideBlockBvh<K, T>,
        rays: &[Ray],
    ) {
        for (i, r) in rays.iter().enumerate() {
            let (b, w) = (
                binary.closest_hit::<BinaryOrder>(r),
                wide.closest_hit::<O>(r),
            );
            let bits = |h: Option<volley::ray::Hit>| {
                h.map(|h| (h.prim, h.t.to_bits(), h.u.to_bits(), h.v.to_bits()))
            };
            assert_eq!(
                bits(w),
                bits(b),
                "{what} {}-wide blocks {} {:?}: ray {i} {r:?}",
                K::LANES,
                O::NAME,
                T::TEST
            );
            if i % 4 == 0 {
                assert_eq!(
                    wide.any_hit::<O>(r),
                    b.is_some(),
                    "{what}: any hit, ray {i}"
                );
            }
        }
    }
    use volley::accel::spec::Test;
    if matches!(T::TEST, Test::Watertight | Test::Plucker) {
        each::<K, T, SignOrdered, SignOrdered>(what, &binary, &wide, rays);
        each::<K, T, DistanceOrdered, SignOrdered>(what, &binary, &wide, rays);
        each::<K, T, LeftFirst, SignOrdered>(what, &binary, &wide, rays);
    } else {
        each::<K, T, SignOrdered, SignOrdered>(what, &binary, &wide, rays);
        each::<K, T, LeftFirst, LeftFirst>(what, &binary, &wide, rays);
    }
}

#[test]
fn triangle_block_hits_are_the_binary_trees_bit_for_bit() {
    let mut scenes: Vec<(String, Vec<Triangle>, Vec<Ray>)> = cases(StressSize::Small)
        .into_iter()
        .map(|c| (c.name, c.tris, c.rays.into_iter().step_by(3).collect()))
        .collect();
    let mut rays = random_rays(1500, 19);
    rays.extend(axis_rays(600, 20));
    scenes.push(("soup".into(), soup(3000, 8.0, 21), rays.clone()));
    scenes.push(("tiny".into(), soup(3, 8.0, 22), rays));
    for (what, tris, rays) in &scenes {
        for builder in Builder::ALL {
            let p = params(builder, 4);
            blocks_agree::<f32x4, Watertight>(what, tris, rays, p);
            blocks_agree::<f32x8, Watertight>(what, tris, rays, p);
            blocks_agree::<f32x16, Watertight>(what, tris, rays, p);
            blocks_agree::<f32x4, MollerTrumbore>(what, tris, rays, p);
            blocks_agree::<f32x8, MollerTrumbore>(what, tris, rays, p);
            blocks_agree::<f32x16, MollerTrumbore>(what, tris, rays, p);
            blocks_agree::<f32x4, Plucker>(what, tris, rays, p);
            blocks_agree::<f32x8, Plucker>(what, tris, rays, p);
            blocks_agree::<f32x16, Plucker>(what, tris, rays, p);
        }
    }
    let empty = WideBlockBvh::<f32x8>::build(&[], BuildParams::default()).unwrap();
    assert_eq!(
        empty.closest_hit::<SignOrdered>(&random_rays(1, 1)[0]),
        None
    );
}

/// Quantized nodes over the same tree: each node holds the full node's
/// handles and ranks, its decoded boxes contain the full boxes and are a
/// step tight, and, the watertight test's hits depending on no visiting
/// order, every order's closest and any hits are the full-precision tree's
/// bit for bit.
fn quantized_agree<K: QuantLanes>(
    what: &str,
    tris: &[Triangle],
    rays: &[Ray],
    params: BuildParams,
) {
    let full = WideBlockBvh::<K, Watertight>::build(tris, params).unwrap();
    let quant = WideBlockBvh::<K, Watertight, QuantNode<K>>::build(tris, params).unwrap();
    assert_eq!(full.nodes.len(), quant.nodes.len(), "{what}: node count");
    for (i, (f, q)) in full.nodes.iter().zip(&quant.nodes).enumerate() {
        check_quantized(f, q).unwrap_or_else(|e| panic!("{what} {}-wide node {i}: {e}", K::LANES));
    }
    let loose = quant
        .looseness
        .expect("quantized nodes report their looseness");
    assert!(loose < 1.0 / 255.0, "{what}: mean looseness {loose}");
    assert_eq!(full.looseness, None);
    fn each<K: QuantLanes, O: ChildOrder>(
        what: &str,
        full: &WideBlockBvh<K, Watertight>,
        quant: &WideBlockBvh<K, Watertight, QuantNode<K>>,
        rays: &[Ray],
    ) {
        let bits = |h: Option<volley::ray::Hit>| {
            h.map(|h| (h.prim, h.t.to_bits(), h.u.to_bits(), h.v.to_bits()))
        };
        for (i, r) in rays.iter().enumerate() {
            let expect = full.closest_hit::<SignOrdered>(r);
            assert_eq!(
                bits(quant.closest_hit::<O>(r)),
                bits(expect),
                "{what} {}-wide quantized {}: ray {i} {r:?}",
                K::LANES,
                O::NAME
            );
            assert_eq!(
                quant.any_hit::<O>(r),
                expect.is_some(),
                "{what}: any hit, ray {i}"
            );
        }
    }
    each::<K, SignOrdered>(what, &full, &quant, rays);
    each::<K, DistanceOrdered>(what, &full, &quant, rays);
    each::<K, LeftFirst>(what, &full, &quant, rays);
    each::<K, ReversedSign>(what, &full, &quant, rays);
}

#[test]
fn quantized_node_hits_are_the_full_precision_trees_bit_for_bit() {
    let mut scenes: Vec<(String, Vec<Triangle>, Vec<Ray>)> = cases(StressSize::Small)
        .into_iter()
        .map(|c| (c.name, c.tris, c.rays.into_iter().step_by(2).collect()))
        .collect();
    let mut rays = random_rays(1500, 23);
    rays.extend(axis_rays(600, 24));
    rays.extend(invalid_rays());
    scenes.push(("soup".into(), soup(3000, 8.0, 25), rays.clone()));
    scenes.push(("tiny".into(), soup(3, 8.0, 26), rays.clone()));
    scenes.push(("one".into(), soup(1, 8.0, 27), rays));
    for (what, tris, rays) in &scenes {
        for builder in Builder::ALL {
            quantized_agree::<f32x8>(what, tris, rays, params(builder, 4));
            quantized_agree::<f32x16>(what, tris, rays, params(builder, 4));
        }
    }
    let empty =
        WideBlockBvh::<f32x8, Watertight, QuantNode<f32x8>>::build(&[], BuildParams::default())
            .unwrap();
    assert!(empty.nodes.is_empty());
    assert_eq!(
        empty.closest_hit::<SignOrdered>(&random_rays(1, 1)[0]),
        None
    );
}

/// Packets on the wide trees (`bvh{4,8}-…-soa-packet8[h{T}]`): with the
/// watertight test, every batch call (rays as a list and as an image, a
/// stream, occlusion) gives the one-ray walk's hits bit for bit, whatever
/// the hybrid threshold: 0 (packets to the leaves), 8 (any packet short of
/// a lane goes to single rays), and between. Möller–Trumbore's closest hit
/// may depend on the visit order (see `blocks_agree`), so its packets are
/// held to the one-ray walk where the packet's octant is each lane's own:
/// the list and stream calls, which group rays by octant.
#[test]
fn wide_packets_hit_exactly_the_one_ray_walk() {
    use volley::accel::build_accelerator;
    use volley::packet::{RaySoA, RayStream};
    use volley::scene::{Geometry, Scene, auto_camera};
    let mut scenes: Vec<(String, Vec<Triangle>, Vec<Ray>)> = cases(StressSize::Small)
        .into_iter()
        .map(|c| (c.name, c.tris, c.rays))
        .collect();
    let tris = soup(4000, 8.0, 31);
    let bounds = tris
        .iter()
        .fold(volley::aabb::Aabb::EMPTY, |b, t| b.union(&t.bounds()));
    let mut rays = auto_camera(&bounds).basis(48, 32).rays();
    rays.extend(random_rays(1024, 32));
    rays.extend(axis_rays(512, 33));
    rays.extend(invalid_rays());
    scenes.push(("soup".into(), tris, rays));
    let names = [
        "bvh8-sah-sign-soa-packet8-wt",
        "bvh8-sah-sign-soa-packet8h0-wt",
        "bvh8-sah-sign-soa-packet8h5-wt",
        "bvh8-sah-sign-soa-packet8h8-wt",
        "bvh4-sah-sign-soa-packet8-wt",
        "bvh4-sah-sign-soa-packet8h0-wt",
        "bvh8-sbvh-sign-soa-packet8h2-wt",
        "bvh4-mid-sign-soa-packet8h1-wt",
        "bvh4-sah-sign-scalar-packet8-wt",
        "bvh4-sah-sign-scalar-packet8h0-wt",
        "bvh8-sah-sign-scalar-packet8h0-wt",
        "bvh8-sbvh-sign-scalar-packet8h6-wt",
    ];
    for (what, tris, rays) in &scenes {
        let scene = Scene::new(
            what.clone(),
            Geometry::Triangles(tris.clone()),
            auto_camera(&bounds),
        );
        for name in names {
            let accel = build_accelerator(name, &scene, BuildParams::default()).unwrap();
            assert_eq!(accel.name(), name);
            let want: Vec<_> = rays.iter().map(|r| accel.closest_hit(r)).collect();
            assert_batch_calls_give(&format!("{what}, {name}"), accel.as_ref(), rays, &want);
        }
        for name in [
            "bvh8-sah-sign-soa-packet8h0-mt",
            "bvh4-sah-sign-soa-packet8-mt",
        ] {
            let accel = build_accelerator(name, &scene, BuildParams::default()).unwrap();
            let want: Vec<_> = rays.iter().map(|r| accel.closest_hit(r)).collect();
            let check = |call: &str, got: &[Option<volley::ray::Hit>]| {
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert_eq!(hit_bits(g), hit_bits(w), "{what}, {name}, {call}: ray {i}");
                }
            };
            let mut got = vec![None; rays.len()];
            accel.trace(rays, &mut got);
            check("trace", &got);
            let soa = RaySoA::new(rays, None);
            accel.trace_stream(&RayStream::new(rays, &soa), None, &mut got);
            check("trace_stream", &got);
        }
    }
}

/// Packets on wide trees of spheres (primitive leaves, each sphere against
/// every lane, hits finalized from their lanes): every batch call gives the
/// one-ray walk's hits bit for bit.
#[test]
fn wide_sphere_packets_hit_exactly_the_one_ray_walk() {
    use volley::accel::build_accelerator;
    use volley::scene::{Geometry, Scene, auto_camera, sphere_flake};
    let spheres = sphere_flake(2);
    let bounds = spheres
        .iter()
        .fold(volley::aabb::Aabb::EMPTY, |b, s| b.union(&s.bounds()));
    let mut rays = auto_camera(&bounds).basis(40, 24).rays();
    rays.extend(random_rays(800, 41));
    rays.extend(axis_rays(400, 42));
    let scene = Scene::new("flake", Geometry::Spheres(spheres), auto_camera(&bounds));
    for name in [
        "bvh4-sah-sign-scalar-packet8-sphere",
        "bvh8-sah-sign-scalar-packet8h0-sphere",
        "bvh4-mid-sign-scalar-packet8h8-sphere",
    ] {
        let accel = build_accelerator(name, &scene, BuildParams::default()).unwrap();
        let want: Vec<_> = rays.iter().map(|r| accel.closest_hit(r)).collect();
        assert!(want.iter().filter(|h| h.is_some()).count() > rays.len() / 10);
        assert_batch_calls_give(name, accel.as_ref(), &rays, &want);
    }
}
