//! Every builder, child order and triangle test against the f64 reference on
//! the procedural scenes and, when the data is there, the protocol meshes:
//! the protocol's camera (subsampled to 160 × 90) and one diffuse bounce per
//! hit, generated exactly as PROTOCOL.md's bounce rays.

mod common;

use common::*;
use volley::bvh::{
    BuildParams, Builder, Bvh, ChildOrder, DistanceOrdered, LeftFirst, ReversedSign, SignOrdered,
};
use volley::geometry::{
    Intersector, MollerTrumbore, Plucker, Sphere, SphereIntersector, Triangle, Watertight,
};
use volley::protocol;
use volley::ray::Ray;
use volley::reference::{RefHit, Reference};
use volley::scene::{self, Scene};

fn camera_and_bounce_rays(
    scene: &Scene,
    reference_hits: impl Fn(&[Ray]) -> Vec<Option<RefHit>>,
) -> Vec<Ray> {
    let primary = scene.camera.basis(160, 90).rays();
    let refs = reference_hits(&primary);
    let mut rays = primary.clone();
    rays.extend(protocol::bounce_rays(scene, &primary, &refs));
    rays
}

fn check_orders<I: Intersector<Triangle>>(scene: &Scene, rays: &[Ray], refs: &[Option<RefHit>]) {
    let tris = scene.triangles().unwrap();
    for builder in Builder::ALL {
        let bvh = Bvh::<Triangle, I>::build(tris, BuildParams::with_builder(builder)).unwrap();
        bvh.check_invariants().unwrap();
        fn run<I: Intersector<Triangle>, O: ChildOrder>(
            bvh: &Bvh<Triangle, I>,
            what: &str,
            tris: &[Triangle],
            rays: &[Ray],
            refs: &[Option<RefHit>],
        ) {
            let hits: Vec<_> = rays.iter().map(|r| bvh.closest_hit::<O>(r)).collect();
            let label = format!("{what}-{}-{}", O::NAME, I::NAME);
            check_agreement(&label, tris, rays, &hits, refs, 5e-4);
        }
        let what = format!("{} {}", scene.name, builder.name());
        run::<I, LeftFirst>(&bvh, &what, tris, rays, refs);
        run::<I, SignOrdered>(&bvh, &what, tris, rays, refs);
        run::<I, ReversedSign>(&bvh, &what, tris, rays, refs);
        run::<I, DistanceOrdered>(&bvh, &what, tris, rays, refs);
    }
}

fn check_triangle_scene(scene: &Scene) {
    let tris = scene.triangles().unwrap();
    let reference = Reference::new(tris);
    let rays = camera_and_bounce_rays(scene, |r| reference_hits(&reference, r));
    let refs = reference_hits(&reference, &rays);
    let hits = refs.iter().filter(|h| h.is_some()).count();
    assert!(
        hits > rays.len() / 10,
        "{}: the camera sees the scene ({hits} hits)",
        scene.name
    );
    check_orders::<Watertight>(scene, &rays, &refs);
    check_orders::<MollerTrumbore>(scene, &rays, &refs);
    check_orders::<Plucker>(scene, &rays, &refs);
    eprintln!(
        "{}: {} rays, {hits} reference hits, all orders agree",
        scene.name,
        rays.len()
    );
}

#[test]
fn procedural_triangle_scenes_agree_with_the_reference() {
    for name in ["flake", "stadium", "soup"] {
        check_triangle_scene(&scene::load_scene(name).unwrap());
    }
}

#[test]
fn protocol_meshes_agree_with_the_reference() {
    for name in ["bunny", "kitchen", "cornell", "teapot", "ogre"] {
        match scene::load_scene(name) {
            Ok(s) => check_triangle_scene(&s),
            Err(e) => eprintln!("skipped {name}: {e}"),
        }
    }
}

#[test]
fn sphere_flake_agrees_with_the_reference() {
    let scene = scene::load_scene("flake-spheres").unwrap();
    let spheres: &[Sphere] = scene.spheres().unwrap();
    let reference = Reference::new(spheres);
    let rays = scene.camera.basis(160, 90).rays();
    let refs: Vec<_> = rays.iter().map(|r| reference.closest_hit(r)).collect();
    assert!(refs.iter().filter(|h| h.is_some()).count() > rays.len() / 10);
    for builder in Builder::ALL {
        let bvh =
            Bvh::<Sphere, SphereIntersector>::build(spheres, BuildParams::with_builder(builder))
                .unwrap();
        bvh.check_invariants().unwrap();
        let mut grazing = 0;
        for (i, (r, reference)) in rays.iter().zip(&refs).enumerate() {
            let hit = bvh.closest_hit::<SignOrdered>(r);
            match (hit, reference) {
                (Some(h), Some(rf)) => {
                    let err = (h.t as f64 - rf.t).abs() / rf.t.max(1.0);
                    assert!(h.prim == rf.prim || err <= 1e-6, "ray {i}: {h:?} vs {rf:?}");
                    assert!(err <= T_TOL, "ray {i}: t error {err:e}");
                }
                (None, None) => {}
                // Only tangent rays may differ between f32 and f64.
                _ => grazing += 1,
            }
        }
        assert!(
            grazing * 1000 <= rays.len(),
            "{grazing} hit/miss disagreements"
        );
    }
}
