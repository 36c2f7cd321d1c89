//! Two-level scenes (`bvh::instance`): a top-level tree whose leaf test
//! descends into instances of other BVHs. The same walk as a one-level BVH
//! with another leaf test, checked against the one-level BVH over the
//! flattened scene (bit for bit where the transforms are the identity) and
//! against the f64 reference (transformed instances).

mod common;

use common::*;
use glam::{Affine3A, Quat, Vec3};
use volley::bvh::instance::{Instance, InstanceError, TwoLevel};
use volley::bvh::{BuildParams, Bvh, DistanceOrdered, LeftFirst, SignOrdered};
use volley::geometry::{Triangle, Watertight};
use volley::ray::{Hit, NO_INSTANCE, Ray};
use volley::reference::Reference;
use volley::scene::{icosphere, torus_knot};

type Mesh = Bvh<Triangle, Watertight>;

fn meshes() -> Vec<Vec<Triangle>> {
    vec![icosphere(Vec3::ZERO, 1.0, 2), torus_knot(2, 3, 48, 8, 0.15)]
}

fn built(meshes: &[Vec<Triangle>]) -> Vec<Mesh> {
    meshes
        .iter()
        .map(|m| Mesh::build(m, BuildParams::default()).unwrap())
        .collect()
}

/// The instances' triangles in the scene's frame, instance by instance
/// (transformed in f64, then rounded), and each instance's first index.
fn flatten(meshes: &[Vec<Triangle>], instances: &[Instance]) -> (Vec<Triangle>, Vec<u32>) {
    let mut tris = Vec::new();
    let mut first = Vec::new();
    for inst in instances {
        first.push(tris.len() as u32);
        for t in &meshes[inst.object as usize] {
            let map = |v: Vec3| match inst.to_world {
                None => v,
                Some(m) => {
                    let m = glam::DAffine3::from_cols_array(&m.to_cols_array().map(f64::from));
                    m.transform_point3(v.as_dvec3()).as_vec3()
                }
            };
            tris.push(Triangle::new(map(t.v0), map(t.v1), map(t.v2)));
        }
    }
    (tris, first)
}

/// The two-level hit as a hit of the flattened scene.
fn flat(h: Option<Hit>, first: &[u32]) -> Option<Hit> {
    h.map(|h| {
        assert_ne!(
            h.instance, NO_INSTANCE,
            "a two-level hit names its instance"
        );
        Hit::new(first[h.instance as usize] + h.prim, h.t, h.u, h.v)
    })
}

/// Rays from around the scene's box through it.
fn rays_through(tris: &[Triangle], n: usize, seed: u64) -> Vec<Ray> {
    let b = tris.iter().fold(volley::aabb::Aabb::EMPTY, |b, t| {
        b.union(&volley::geometry::Primitive::bounds(t))
    });
    let (c, r) = (b.center(), (b.max - b.min).length());
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let origin = c + rng.unit_vector() * r;
            let target = c + rng.vec3(-0.5, 0.5) * (b.max - b.min);
            Ray::infinite(origin, target - origin)
        })
        .collect()
}

#[test]
fn identity_instances_hit_exactly_what_the_flat_bvh_hits() {
    let meshes = meshes();
    // Identity instances of translated copies, one object each, some
    // overlapping: the flat BVH holds the same triangles at the same
    // coordinates, and cross-instance ties go to the lower instance as the
    // flat scene's go to the lower (instance-major) index.
    let moved: Vec<Vec<Triangle>> = (0..6)
        .map(|k| {
            let offset = Vec3::new((k % 3) as f32 * 3.0, (k / 3) as f32 * 3.0, 0.0);
            meshes[k % 2]
                .iter()
                .map(|t| Triangle::new(t.v0 + offset, t.v1 + offset, t.v2 + offset))
                .collect()
        })
        .collect();
    // Two instances of object 0: ties between them go to the lower id.
    let mut instances: Vec<Instance> = (0..6)
        .map(|k| Instance {
            object: k,
            to_world: None,
        })
        .collect();
    instances.push(Instance {
        object: 0,
        to_world: None,
    });
    let scene = TwoLevel::build(built(&moved), &instances, BuildParams::default()).unwrap();
    assert_eq!(scene.instances(), 7);
    let (tris, first) = flatten(&moved, &instances[..6]);
    let flat_bvh = Mesh::build(&tris, BuildParams::default()).unwrap();
    let rays = rays_through(&tris, 4000, 7);
    let mut hits = 0;
    for (i, ray) in rays.iter().enumerate() {
        let want = flat_bvh.closest_hit::<SignOrdered>(ray);
        let got = scene.closest_hit::<SignOrdered>(ray);
        if let Some(g) = got {
            assert!(
                g.instance < 6,
                "ray {i}: the duplicate loses every tie: {g:?}"
            );
        }
        // Same triangle, same t, u and v bits.
        assert_eq!(flat(got, &first), want, "ray {i}");
        assert_eq!(scene.closest_hit::<LeftFirst>(ray), got, "ray {i}: order");
        assert_eq!(
            scene.closest_hit::<DistanceOrdered>(ray),
            got,
            "ray {i}: order"
        );
        assert_eq!(scene.any_hit::<SignOrdered>(ray), want.is_some(), "ray {i}");
        hits += want.is_some() as usize;
    }
    assert!(hits > rays.len() / 4, "the rays hit the scene ({hits})");
}

#[test]
fn transformed_instances_agree_with_the_f64_reference() {
    let meshes = meshes();
    let mut rng = Rng::new(11);
    let instances: Vec<Instance> = (0..40)
        .map(|k| {
            let axis = rng.unit_vector();
            let m = Affine3A::from_scale_rotation_translation(
                Vec3::splat(rng.range(0.3, 2.0)),
                Quat::from_axis_angle(axis, rng.range(0.0, std::f32::consts::TAU)),
                rng.vec3(-20.0, 20.0),
            );
            Instance {
                object: k % 2,
                to_world: Some(m),
            }
        })
        .collect();
    let scene = TwoLevel::build(built(&meshes), &instances, BuildParams::default()).unwrap();
    let (tris, first) = flatten(&meshes, &instances);
    let reference = Reference::new(&tris);
    // Rays from around the scene, each aimed near one instance's centre.
    let mut rays = rays_through(&tris, 4000, 12);
    for (k, ray) in rays.iter_mut().enumerate() {
        let m = instances[k % instances.len()].to_world.unwrap();
        let target = m.transform_point3(rng.vec3(-1.0, 1.0));
        *ray = Ray::infinite(ray.origin, target - ray.origin);
    }
    let refs = reference_hits(&reference, &rays);
    let hits: Vec<Option<Hit>> = rays
        .iter()
        .map(|r| flat(scene.closest_hit::<SignOrdered>(r), &first))
        .collect();
    let hit_count = hits.iter().filter(|h| h.is_some()).count();
    assert!(
        hit_count > rays.len() / 4,
        "the rays hit the scene ({hit_count})"
    );
    // The instances' triangles are the reference's only up to the rounding
    // of the transform, so a few rays near edges may differ; the cap says
    // how few.
    check_agreement("two-level", &tris, &rays, &hits, &refs, 2e-3);
    for (i, (ray, h)) in rays.iter().zip(&hits).enumerate() {
        assert_eq!(scene.any_hit::<SignOrdered>(ray), h.is_some(), "ray {i}");
        // The wide top level rays walk finds the binary one's hit, bits and all.
        let (wide, binary) = (
            scene.closest_hit::<SignOrdered>(ray),
            scene.closest_hit_binary::<SignOrdered>(ray),
        );
        let bits = |h: Option<Hit>| h.map(|h| (h.instance, h.prim, h.t.to_bits(), h.u.to_bits()));
        assert_eq!(
            bits(wide),
            bits(binary),
            "ray {i}: wide and binary top levels"
        );
    }
}

#[test]
fn an_empty_scene_misses_and_bad_instances_are_named() {
    let objects = built(&meshes());
    let empty = TwoLevel::build(built(&meshes()), &[], BuildParams::default()).unwrap();
    let ray = Ray::infinite(Vec3::new(0.0, 0.0, -5.0), Vec3::Z);
    assert_eq!(empty.closest_hit::<SignOrdered>(&ray), None);
    assert!(!empty.any_hit::<SignOrdered>(&ray));

    let ok = Instance {
        object: 1,
        to_world: None,
    };
    let missing = Instance {
        object: 2,
        to_world: None,
    };
    let err = TwoLevel::build(objects, &[ok, missing], BuildParams::default()).err();
    assert_eq!(
        err,
        Some(InstanceError::NoSuchObject {
            instance: 1,
            object: 2,
            objects: 2
        })
    );
    let flat_scale = Instance {
        object: 0,
        to_world: Some(Affine3A::from_scale(Vec3::new(1.0, 0.0, 1.0))),
    };
    let err = TwoLevel::build(built(&meshes()), &[flat_scale], BuildParams::default()).err();
    assert_eq!(
        err.map(|e| e.to_string()),
        Some("instance 0: transform is singular (determinant 0)".into())
    );
    let nan = Instance {
        object: 0,
        to_world: Some(Affine3A::from_translation(Vec3::new(f32::NAN, 0.0, 0.0))),
    };
    let err = TwoLevel::build(built(&meshes()), &[ok, nan], BuildParams::default()).err();
    assert_eq!(err, Some(InstanceError::NonFiniteTransform { instance: 1 }));
}

#[test]
fn one_level_hits_name_no_instance() {
    let mesh = &built(&meshes())[0];
    let ray = Ray::infinite(Vec3::new(0.1, 0.2, -5.0), Vec3::Z);
    let h = mesh
        .closest_hit::<SignOrdered>(&ray)
        .expect("the ray hits the sphere");
    assert_eq!(h.instance, NO_INSTANCE);
}

/// Every ray's two-level packet and stream hit against its scalar hit,
/// bits and all, and its packet and stream occlusion against its scalar
/// any-hit: packets of one and of several registers, from a ray list and
/// as image tiles, and streams of several sizes.
fn check_packets_against_scalar(label: &str, scene: &TwoLevel<Mesh>, rays: &[Ray]) {
    use volley::packet::{RaySoA, RayStream};
    use wide::{f32x4, f32x8, f32x16};
    let bits = hit_bits;
    let want: Vec<_> = rays
        .iter()
        .map(|r| scene.closest_hit::<SignOrdered>(r))
        .collect();
    let any: Vec<bool> = rays
        .iter()
        .map(|r| scene.any_hit::<SignOrdered>(r))
        .collect();
    let soa = RaySoA::new(rays, None);
    let streams = [RayStream::of_rays(rays), RayStream::new(rays, &soa)];
    let width = Some(rays.len() / 40).filter(|w| rays.len().is_multiple_of(*w));
    type Tracer = fn(&TwoLevel<Mesh>, &RayStream, &mut [Option<Hit>], Option<usize>);
    type Occluder = fn(&TwoLevel<Mesh>, &RayStream, &mut [bool], Option<usize>);
    let shapes: [(&str, Tracer, Occluder); 4] = [
        (
            "8x1",
            |s, r, h, w| s.trace_packets::<f32x8, 1>(r, h, w),
            |s, r, o, w| s.occluded_packets::<f32x8, 1>(r, o, w),
        ),
        (
            "4x4",
            |s, r, h, w| s.trace_packets::<f32x4, 4>(r, h, w),
            |s, r, o, w| s.occluded_packets::<f32x4, 4>(r, o, w),
        ),
        (
            "8x8",
            |s, r, h, w| s.trace_packets::<f32x8, 8>(r, h, w),
            |s, r, o, w| s.occluded_packets::<f32x8, 8>(r, o, w),
        ),
        (
            "16x16",
            |s, r, h, w| s.trace_packets::<f32x16, 16>(r, h, w),
            |s, r, o, w| s.occluded_packets::<f32x16, 16>(r, o, w),
        ),
    ];
    // Streams: of the whole list and of short streams, thinned to one
    // ray at a time early and late, their leaf tests 8 and 16 lanes wide.
    for (stream_rays, single_below) in [(rays.len(), 8), (100, 1), (1000, 64)] {
        let mut got = vec![None; rays.len()];
        let mut occ = vec![false; rays.len()];
        for lanes in [8, 16] {
            if lanes == 8 {
                scene.trace_streams::<f32x8>(rays, &mut got, stream_rays, single_below);
                scene.occluded_streams::<f32x8>(rays, &mut occ, stream_rays, single_below);
            } else {
                scene.trace_streams::<f32x16>(rays, &mut got, stream_rays, single_below);
                scene.occluded_streams::<f32x16>(rays, &mut occ, stream_rays, single_below);
            }
            for i in 0..rays.len() {
                let what = format!(
                    "{label}, streams of {stream_rays} ({single_below}, {lanes} lanes): ray {i}"
                );
                assert_eq!(bits(&got[i]), bits(&want[i]), "{what}");
                assert_eq!(occ[i], any[i], "{what} occlusion");
            }
        }
    }
    for (shape, trace, occluded) in shapes {
        for (s, stream) in streams.iter().enumerate() {
            for image_width in [None, width] {
                let mut got = vec![None; rays.len()];
                trace(scene, stream, &mut got, image_width);
                let mut occ = vec![false; rays.len()];
                occluded(scene, stream, &mut occ, image_width);
                for i in 0..rays.len() {
                    assert_eq!(
                        bits(&got[i]),
                        bits(&want[i]),
                        "{label}, packets {shape}, stream {s}, width {image_width:?}: ray {i}"
                    );
                    assert_eq!(
                        occ[i], any[i],
                        "{label}, packets {shape}, stream {s}, width {image_width:?}: ray {i} occlusion"
                    );
                }
            }
        }
    }
}

#[test]
fn packets_and_streams_through_two_level_scenes_hit_exactly_the_scalar_hits() {
    let meshes = meshes();
    let mut rng = Rng::new(23);
    // Transformed instances of both objects, some overlapping, and exact
    // duplicates of two of them (ties go to the lower instance).
    let mut instances: Vec<Instance> = (0..30)
        .map(|k| {
            let m = Affine3A::from_scale_rotation_translation(
                Vec3::splat(rng.range(0.3, 2.0)),
                Quat::from_axis_angle(rng.unit_vector(), rng.range(0.0, std::f32::consts::TAU)),
                rng.vec3(-8.0, 8.0),
            );
            Instance {
                object: k % 2,
                to_world: Some(m),
            }
        })
        .collect();
    instances.push(instances[3]);
    instances.push(instances[4]);
    // Identity instances beside them: the lanes taken as they are.
    instances.push(Instance {
        object: 0,
        to_world: None,
    });
    instances.push(Instance {
        object: 1,
        to_world: None,
    });
    let scene = TwoLevel::build(built(&meshes), &instances, BuildParams::default()).unwrap();
    let (tris, _) = flatten(&meshes, &instances);
    let b = tris.iter().fold(volley::aabb::Aabb::EMPTY, |b, t| {
        b.union(&volley::geometry::Primitive::bounds(t))
    });
    // Lines from outside (moved to the instances' boxes before rounding),
    // rays from inside in every direction, short rays, axis-parallel rays
    // with ±0 components, and rays the defined result "no hit" answers.
    let mut rays = rays_through(&tris, 1200, 24);
    rays.extend(inside_rays(&b, 1200, 25));
    for (k, r) in rays.iter_mut().enumerate().filter(|(k, _)| k % 7 == 3) {
        *r = Ray::new(r.origin, r.dir, 0.0, 2.0 + (k % 5) as f32);
    }
    for r in axis_rays(360, 26) {
        let size = b.max - b.min;
        rays.push(Ray::infinite(b.min + r.origin * size, r.dir));
    }
    rays.extend(invalid_rays());
    rays.truncate(2760);
    let hits = rays
        .iter()
        .filter(|r| scene.closest_hit::<SignOrdered>(r).is_some())
        .count();
    assert!(hits > rays.len() / 4, "the rays hit the scene ({hits})");
    check_packets_against_scalar("transformed", &scene, &rays);
    // One instance per top-level leaf: the duplicates sit in leaves of
    // their own, entered in either order, so their ties are decided by the
    // rule and not by the order of a leaf's instances.
    let one_per_leaf = BuildParams {
        max_leaf_size: 1,
        ..BuildParams::default()
    };
    let scene = TwoLevel::build(built(&meshes), &instances, one_per_leaf).unwrap();
    check_packets_against_scalar("one instance per leaf", &scene, &rays);

    // An empty scene: every packet misses.
    let empty = TwoLevel::build(built(&meshes), &[], BuildParams::default()).unwrap();
    check_packets_against_scalar("empty", &empty, &rays);
}
