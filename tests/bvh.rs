//! The scalar BVH: builder invariants and agreement of every builder, child
//! order and triangle test with the f64 reference.

mod common;

use common::*;
use glam::Vec3;
use volley::aabb::Aabb;
use volley::accel::{PrimKind, Test};
use volley::bvh::{
    BuildParams, Builder, Bvh, ChildOrder, DistanceOrdered, LeftFirst, MAX_DEPTH, ReversedSign,
    SignOrdered,
};
use volley::geometry::{
    GeometryError, Intersector, MollerTrumbore, Plucker, Primitive, Triangle, Watertight,
};
use volley::ray::Ray;
use volley::reference::Reference;

fn params(builder: Builder, leaf: usize) -> BuildParams {
    BuildParams {
        builder,
        max_leaf_size: leaf,
        ..BuildParams::default()
    }
}

/// Scenes that stress the builders' corner cases.
fn builder_scenes() -> Vec<(&'static str, Vec<Triangle>)> {
    let t = Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y);
    vec![
        ("one", vec![t]),
        (
            "two",
            vec![
                t,
                Triangle::new(Vec3::Z, Vec3::Z + Vec3::X, Vec3::Z + Vec3::Y),
            ],
        ),
        ("identical", vec![t; 37]),
        ("flat", flat_grid(12)),
        ("soup", soup(3000, 0.05, 1)),
        (
            "one big and many small",
            std::iter::once(Triangle::new(
                Vec3::splat(-100.0),
                Vec3::new(100.0, -100.0, 0.0),
                Vec3::splat(100.0),
            ))
            .chain(soup(200, 0.001, 2))
            .collect(),
        ),
        (
            "exponential spacing",
            (0..200)
                .map(|i| {
                    let x = 2f32.powi(-i / 2);
                    Triangle::new(
                        Vec3::new(x, 0.0, 0.0),
                        Vec3::new(x, 1.0, 0.0),
                        Vec3::new(x, 0.0, 1.0),
                    )
                })
                .collect(),
        ),
    ]
}

#[test]
fn every_builder_keeps_the_invariants() {
    for (name, tris) in builder_scenes() {
        for builder in Builder::ALL {
            for leaf in [1, 2, 4, 8] {
                let bvh = Bvh::<Triangle, Watertight>::build(&tris, params(builder, leaf)).unwrap();
                bvh.check_invariants()
                    .unwrap_or_else(|e| panic!("{name} {builder:?} leaf {leaf}: {e}"));
                let s = bvh.stats();
                assert!(s.max_depth < MAX_DEPTH);
                assert_eq!(s.primitives, tris.len());
                assert_eq!(s.nodes, 2 * s.leaves - 1, "{name}: a binary tree");
                if builder == Builder::Midpoint {
                    assert!(
                        s.max_leaf_size <= leaf,
                        "{name}: midpoint leaf {} > {leaf}",
                        s.max_leaf_size
                    );
                } else {
                    assert!(
                        s.max_leaf_size <= leaf.max(1),
                        "{name}: SAH leaf {} > {leaf}",
                        s.max_leaf_size
                    );
                }
            }
        }
    }
}

#[test]
fn midpoint_builder_splits_on_cycling_axes_at_the_box_midpoint() {
    // Eight unit-spaced triangles along a diagonal: the root box midpoint on
    // x separates the first four from the last four.
    let tris: Vec<Triangle> = (0..8)
        .map(|i| {
            let c = Vec3::splat(i as f32);
            Triangle::new(c, c + Vec3::X * 0.1, c + Vec3::Y * 0.1)
        })
        .collect();
    let bvh = Bvh::<Triangle, Watertight>::build(&tris, params(Builder::Midpoint, 1)).unwrap();
    let root = bvh.nodes[0];
    assert!(!root.is_leaf());
    assert_eq!(root.axis(), 0, "root splits x");
    assert_eq!(bvh.nodes[1].axis(), 1, "then y");
    assert_eq!(bvh.nodes[2].axis(), 2, "then z");
    // Left subtree of the root holds the four lower triangles.
    let right = root.index as usize;
    assert!(bvh.nodes[right].bounds().min.x >= 4.0);
    assert!(bvh.nodes[1].bounds().max.x < 4.0);
    assert_eq!(bvh.stats().leaves, 8);
}

#[test]
fn sah_beats_midpoint_on_sah_cost_for_a_clustered_scene() {
    let mut tris = soup(2000, 0.01, 3);
    for t in &mut tris {
        // Squeeze into two far-apart clusters.
        let shift = if t.v0.x < 0.5 {
            Vec3::ZERO
        } else {
            Vec3::splat(10.0)
        };
        t.v0 += shift;
        t.v1 += shift;
        t.v2 += shift;
    }
    let mid = Bvh::<Triangle, Watertight>::build(&tris, params(Builder::Midpoint, 4)).unwrap();
    let sah = Bvh::<Triangle, Watertight>::build(&tris, params(Builder::Sah, 4)).unwrap();
    assert!(
        sah.stats().sah_cost < mid.stats().sah_cost,
        "SAH {} vs midpoint {}",
        sah.stats().sah_cost,
        mid.stats().sah_cost
    );
}

#[test]
fn node_is_32_bytes_and_depth_first() {
    assert_eq!(std::mem::size_of::<volley::bvh::Node>(), 32);
    let bvh =
        Bvh::<Triangle, Watertight>::build(&soup(100, 0.05, 4), BuildParams::default()).unwrap();
    for (i, n) in bvh.nodes.iter().enumerate() {
        if !n.is_leaf() {
            assert!(
                n.index as usize > i + 1,
                "right child after the left subtree"
            );
        }
    }
}

#[test]
fn bad_geometry_is_an_error_naming_the_primitive() {
    let mut tris = soup(10, 0.1, 5);
    tris[7].v1.y = f32::NAN;
    let err = Bvh::<Triangle, Watertight>::build(&tris, BuildParams::default()).unwrap_err();
    assert_eq!(err, GeometryError::NonFinite { index: 7 });
    tris[7].v1.y = f32::NEG_INFINITY;
    let err = Bvh::<Triangle, MollerTrumbore>::build(&tris, BuildParams::default()).unwrap_err();
    assert_eq!(err, GeometryError::NonFinite { index: 7 });
}

/// A zero-sized primitive, so a slice longer than `u32::MAX` costs no memory.
#[derive(Clone, Copy, Debug)]
struct Nothing;
impl Primitive for Nothing {
    const PRIM: PrimKind = PrimKind::Triangle;
    fn bounds(&self) -> Aabb {
        Aabb::from_point(Vec3::ZERO)
    }
    fn validate(&self, _: usize) -> Result<(), GeometryError> {
        Ok(())
    }
}
#[derive(Clone, Copy, Debug, Default)]
struct NeverHits;
impl Intersector<Nothing> for NeverHits {
    const TEST: Test = Test::Watertight;
    type Prepared = ();
    fn prepare(_: &Ray) {}
    fn intersect(_: &(), _: &Nothing, _: &Ray, _: f32) -> Option<volley::geometry::PrimHit> {
        None
    }
}

#[test]
fn more_primitives_than_u32_indices_is_an_error() {
    let too_many = vec![Nothing; u32::MAX as usize + 1];
    let err = Bvh::<Nothing, NeverHits>::build(&too_many, BuildParams::default()).unwrap_err();
    assert_eq!(
        err,
        GeometryError::TooMany {
            count: u32::MAX as usize + 1
        }
    );
}

#[test]
fn empty_scene_builds_and_every_ray_misses() {
    let bvh = Bvh::<Triangle, Watertight>::build(&[], BuildParams::default()).unwrap();
    bvh.check_invariants().unwrap();
    for r in random_rays(10, 6) {
        assert_eq!(bvh.closest_hit::<SignOrdered>(&r), None);
        assert!(!bvh.any_hit::<SignOrdered>(&r));
    }
}

#[test]
fn reference_bvh_equals_brute_force() {
    for (name, tris) in builder_scenes() {
        let reference = Reference::new(&tris);
        let rays: Vec<Ray> = random_rays(1500, 7)
            .into_iter()
            .chain(axis_rays(300, 8))
            .collect();
        for (i, r) in rays.iter().enumerate() {
            assert_eq!(
                reference.closest_hit(r),
                reference.closest_hit_brute(r),
                "{name}: ray {i} {r:?}"
            );
        }
    }
}

fn agreement_for<I: Intersector<Triangle>, O: ChildOrder>(
    tris: &[Triangle],
    rays: &[Ray],
    refs: &[Option<volley::reference::RefHit>],
    what: &str,
) {
    for builder in Builder::ALL {
        for leaf in [1, 4] {
            let bvh = Bvh::<Triangle, I>::build(tris, params(builder, leaf)).unwrap();
            let hits: Vec<_> = rays.iter().map(|r| bvh.closest_hit::<O>(r)).collect();
            let label = format!(
                "{what} {}-{}-{} leaf {leaf}",
                builder.name(),
                O::NAME,
                I::NAME
            );
            check_agreement(&label, tris, rays, &hits, refs, 0.002);
            // Any hit agrees with closest hit on whether something is hit.
            for (r, h) in rays.iter().zip(&hits) {
                assert_eq!(
                    bvh.any_hit::<O>(r),
                    h.is_some(),
                    "{label}: any-hit vs closest-hit"
                );
            }
        }
    }
}

fn agreement_all_orders<I: Intersector<Triangle>>(tris: &[Triangle], rays: &[Ray], what: &str) {
    let reference = Reference::new(tris);
    let refs = reference_hits(&reference, rays);
    agreement_for::<I, LeftFirst>(tris, rays, &refs, what);
    agreement_for::<I, SignOrdered>(tris, rays, &refs, what);
    agreement_for::<I, ReversedSign>(tris, rays, &refs, what);
    agreement_for::<I, DistanceOrdered>(tris, rays, &refs, what);
}

#[test]
fn every_order_builder_and_test_agrees_with_the_reference_on_a_soup() {
    let tris = soup(4000, 0.04, 9);
    let rays: Vec<Ray> = random_rays(3000, 10)
        .into_iter()
        .chain(axis_rays(600, 11))
        .collect();
    agreement_all_orders::<Watertight>(&tris, &rays, "soup");
    agreement_all_orders::<MollerTrumbore>(&tris, &rays, "soup");
    agreement_all_orders::<Plucker>(&tris, &rays, "soup");
}

#[test]
fn every_order_agrees_on_a_flat_scene_with_rays_in_its_plane() {
    let tris = flat_grid(20);
    let mut rays = random_rays(1000, 12);
    // Rays lying in the plane of the grid (zero-thickness boxes).
    let mut rng = Rng::new(13);
    for _ in 0..200 {
        let o = Vec3::new(-0.5, 0.0, rng.f32());
        let d = Vec3::new(1.0, 0.0, rng.range(-0.5, 0.5)).normalize();
        rays.push(Ray::infinite(o, Vec3::new(d.x, 0.0, d.z)));
    }
    agreement_all_orders::<Watertight>(&tris, &rays, "flat");
    agreement_all_orders::<MollerTrumbore>(&tris, &rays, "flat");
    agreement_all_orders::<Plucker>(&tris, &rays, "flat");
}

#[test]
fn ties_go_to_the_lower_primitive_id() {
    // The same triangle three times: every order must report id 0.
    let t = Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y);
    let tris = vec![t; 3];
    for builder in Builder::ALL {
        let bvh = Bvh::<Triangle, Watertight>::build(&tris, params(builder, 1)).unwrap();
        let r = Ray::infinite(Vec3::new(0.2, 0.2, 1.0), -Vec3::Z);
        assert_eq!(bvh.closest_hit::<LeftFirst>(&r).unwrap().prim, 0);
        assert_eq!(bvh.closest_hit::<ReversedSign>(&r).unwrap().prim, 0);
        assert_eq!(bvh.closest_hit::<DistanceOrdered>(&r).unwrap().prim, 0);
    }
}

#[test]
fn invalid_rays_never_hit() {
    let tris = soup(500, 0.1, 14);
    let bvh = Bvh::<Triangle, Watertight>::build(&tris, BuildParams::default()).unwrap();
    let o = Vec3::splat(0.5);
    let bad = [
        Ray::infinite(Vec3::new(f32::NAN, 0.5, 0.5), Vec3::X),
        Ray::infinite(o, Vec3::new(f32::NAN, 1.0, 0.0)),
        Ray::infinite(Vec3::new(f32::INFINITY, 0.5, 0.5), -Vec3::X),
        Ray::infinite(o, Vec3::ZERO),
        Ray::new(o, Vec3::X, 1.0, 0.5),
        Ray::new(o, Vec3::X, -2.0, -1.0),
        Ray::new(o, Vec3::X, f32::NAN, 1.0),
        Ray::new(o, Vec3::X, 0.0, f32::NAN),
    ];
    for r in &bad {
        assert_eq!(bvh.closest_hit::<SignOrdered>(r), None, "{r:?}");
        assert!(!bvh.any_hit::<SignOrdered>(r), "{r:?}");
    }
}

#[test]
fn an_unknown_accelerator_name_suggests_the_closest_valid_ones() {
    let scene = volley::scene::load_scene(volley::scene::DEFAULT_SCENE).unwrap();
    let params = BuildParams::default();
    let err =
        match volley::accel::build_accelerator("bvh2-sah-sign-packet265x16-wt", &scene, params) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("a misspelt name must not build"),
        };
    assert_eq!(
        err,
        "unknown accelerator 'bvh2-sah-sign-packet265x16-wt'; closest valid names: \
         bvh2-sah-sign-packet256x16-wt, bvh2-sah-sign-packet256x16p-wt, bvh2-sah-sign-packet256x16-mt \
         (`volley report --list` prints all)"
    );
}

#[test]
fn node_boxes_are_tight_and_a_loose_one_is_named() {
    let tris = soup(300, 10.0, 21);
    for builder in [Builder::Midpoint, Builder::Sah] {
        let mut bvh = Bvh::<Triangle, Watertight>::build(&tris, params(builder, 4)).unwrap();
        bvh.check_invariants().unwrap();
        // A root box wider than its children's union is no longer tight.
        bvh.nodes[0].max[0] += 1.0;
        let err = bvh.check_invariants().unwrap_err();
        assert!(
            err.starts_with("inner node 0 box") && err.contains("is not its children's union"),
            "{builder:?}: {err}"
        );
    }
}
