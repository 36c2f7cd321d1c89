//! Instanced scenes (`scene::instanced`): meshes placed by transforms, the
//! `.scene` format, the two-level f64 reference, and the two-level
//! accelerators over them. The reference is checked against brute force
//! over every instance and triangle; every structure's hits against each
//! other (bit for bit) and against the reference.

mod common;

use common::{Rng, assert_batch_calls_give, hit_bits};
use glam::{Affine3A, Quat, Vec3};
use volley::accel::{AccelError, build_accelerator};
use volley::bvh::BuildParams;
use volley::bvh::instance::Instance;
use volley::geometry::Triangle;
use volley::ray::{Hit, Ray};
use volley::reference::{InstancedReference, RefHit, RefPrimitive};
use volley::scene::instanced::{field, instanced_scene, load_scene_file, scene_text};
use volley::scene::{Scene, SceneError, find_mesh, icosphere, load_scene, torus_knot, write_obj};
use volley::score::ErrorStats;

fn meshes() -> Vec<(String, Vec<Triangle>)> {
    vec![
        ("ball".into(), icosphere(Vec3::ZERO, 1.0, 2)),
        ("knot".into(), torus_knot(2, 3, 48, 8, 0.15)),
    ]
}

/// 60 instances of the two meshes: turned, scaled (some mirrored), moved;
/// a few with the identity.
fn instances(seed: u64) -> Vec<Instance> {
    let mut rng = Rng::new(seed);
    (0..60u32)
        .map(|k| {
            let to_world = (k % 10 != 3).then(|| {
                let mirror = if k % 7 == 0 { -1.0 } else { 1.0 };
                Affine3A::from_scale_rotation_translation(
                    Vec3::new(mirror, 1.0, 1.0) * rng.range(0.3, 2.0),
                    Quat::from_axis_angle(rng.unit_vector(), rng.range(0.0, std::f32::consts::TAU)),
                    rng.vec3(-12.0, 12.0),
                )
            });
            Instance {
                object: k % 2,
                to_world,
            }
        })
        .collect()
}

fn scene() -> Scene {
    instanced_scene("instanced", meshes(), instances(5), None).unwrap()
}

/// Rays from around the scene, each aimed near one instance's centre, and
/// rays starting inside instances.
fn rays(scene: &Scene, n: usize, seed: u64) -> Vec<Ray> {
    let b = scene.bounds();
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|k| {
            let inst = &scene.instances[k % scene.instances.len()];
            let m = inst.to_world.unwrap_or(Affine3A::IDENTITY);
            let target = m.transform_point3(rng.vec3(-1.0, 1.0));
            let origin = if k % 5 == 0 {
                m.transform_point3(rng.vec3(-0.2, 0.2))
            } else {
                b.center() + rng.unit_vector() * b.diagonal()
            };
            Ray::infinite(origin, target - origin)
        })
        .collect()
}

fn reference_of(scene: &Scene) -> InstancedReference {
    InstancedReference::new(
        scene.triangles().unwrap(),
        &scene.object_spans(),
        &scene.instances,
    )
}

/// Every structure's hit of a ray lies in the mesh its instance places.
fn assert_in_their_instances(name: &str, scene: &Scene, hits: &[Option<Hit>]) {
    for (k, h) in hits.iter().enumerate() {
        if let Some(h) = h {
            let inst = &scene.instances[h.instance as usize];
            let span = &scene.object_spans()[inst.object as usize];
            assert!(
                span.ids.contains(&h.prim),
                "{name}: ray {k} hit {h:?} outside its instance's mesh"
            );
        }
    }
}

/// The reference's answer by brute force: every instance, every triangle,
/// the ray taken into each instance's frame by the exact f64 inverse.
fn brute(scene: &Scene, ray: &Ray) -> Option<RefHit> {
    let tris = scene.triangles().unwrap();
    let spans = scene.object_spans();
    let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
    let mut best: Option<RefHit> = None;
    for (i, inst) in scene.instances.iter().enumerate() {
        let (lo, ld) = match inst.to_world {
            None => (o, d),
            Some(m) => {
                let m = glam::DAffine3::from_mat3_translation(
                    glam::DMat3::from_cols_array(&m.matrix3.to_cols_array().map(f64::from)),
                    m.translation.as_dvec3(),
                )
                .inverse();
                (m.transform_point3(o), m.transform_vector3(d))
            }
        };
        let span = &spans[inst.object as usize];
        for id in span.ids.clone() {
            let tmax = best.map_or(ray.tmax as f64, |b| b.t);
            let Some((t, b1, b2)) = tris[id as usize].intersect_f64(lo, ld, ray.tmin as f64, tmax)
            else {
                continue;
            };
            let h = RefHit {
                prim: id,
                instance: i as u32,
                t,
                b1,
                b2,
            };
            if best.is_none_or(|b| (h.t, h.instance, h.prim) < (b.t, b.instance, b.prim)) {
                best = Some(h);
            }
        }
    }
    best
}

#[test]
fn the_instanced_reference_is_brute_force_over_every_instance() {
    let scene = scene();
    let reference = reference_of(&scene);
    let rays = rays(&scene, 600, 1);
    let mut hits = 0;
    for (k, ray) in rays.iter().enumerate() {
        let (tree, all) = (reference.closest_hit(ray), brute(&scene, ray));
        assert_eq!(tree, all, "ray {k}");
        hits += usize::from(all.is_some());
    }
    assert!(hits > rays.len() / 3, "the rays hit the instances: {hits}");
}

#[test]
fn every_structure_traces_instances_as_the_reference_does() {
    let scene = scene();
    let reference = reference_of(&scene);
    let rays = rays(&scene, 6000, 2);
    let refs: Vec<Option<RefHit>> = rays.iter().map(|r| reference.closest_hit(r)).collect();
    let names = [
        "objects-auto-wt",
        "objects-bvh2-wt",
        "objects-wide-wt",
        "objects-wide16-wt",
        "objects-kd-wt",
        "objects-grid-wt",
        "objects-nested-wt",
        "objects-adaptive-wt",
    ];
    let mut first: Option<Vec<Option<Hit>>> = None;
    for name in names {
        let accel = build_accelerator(name, &scene, BuildParams::default()).unwrap();
        let hits: Vec<Option<Hit>> = rays.iter().map(|r| accel.closest_hit(r)).collect();
        let mut batch = vec![None; rays.len()];
        accel.trace(&rays, &mut batch);
        assert_eq!(
            batch, hits,
            "{name}: the batch call gives the single-ray hits"
        );
        for shape in ["packet64x8", "packet256x16", "stream16384x8"] {
            let packets = name.replace("-wt", &format!("-{shape}-wt"));
            let p = build_accelerator(&packets, &scene, BuildParams::default()).unwrap();
            assert_batch_calls_give(&packets, p.as_ref(), &rays, &hits);
        }
        for (k, (ray, h)) in rays.iter().zip(&hits).enumerate() {
            assert_eq!(
                accel.any_hit(ray),
                h.is_some(),
                "{name}: any-hit of ray {k}"
            );
        }
        assert_in_their_instances(name, &scene, &hits);
        // With the same triangle test, every structure finds the same
        // closest hit: same instance, triangle and t, u, v bits.
        match &first {
            None => first = Some(hits.clone()),
            Some(f) => {
                for (k, (a, b)) in f.iter().zip(&hits).enumerate() {
                    let bits = hit_bits;
                    assert_eq!(bits(a), bits(b), "{name} against {}: ray {k}", names[0]);
                }
            }
        }
        // Against the exact transforms of the f64 reference: each ray
        // enters an instance correctly rounded from its exact image, moved
        // up to the instance's box first, so its rounding is the object's
        // size's, not the distance it came from.
        let s = ErrorStats::compare(&hits, &refs);
        assert!(s.both_hit > rays.len() / 3, "{name}: {s:?}");
        assert!(
            s.hitmiss + s.wrong_triangle == 0,
            "{name}: {} hit/miss and {} wrong triangles in {} rays",
            s.hitmiss,
            s.wrong_triangle,
            rays.len()
        );
        assert!(s.t_err_max < 1e-5, "{name}: {s:?}");
    }
}

#[test]
fn one_level_structures_refuse_an_instanced_scene() {
    let scene = scene();
    let world: u64 = scene
        .instances
        .iter()
        .map(|i| scene.object_spans()[i.object as usize].ids.len() as u64)
        .sum();
    for name in ["bvh2-sah-sign-scalar-wt", "grid-exact-brick-flat-scalar-wt"] {
        match build_accelerator(name, &scene, BuildParams::default()) {
            Err(AccelError::NeedsFlatScene {
                name: n,
                scene: s,
                instances,
                triangles,
            }) => {
                assert_eq!((n.as_str(), s.as_str()), (name, "instanced"));
                assert_eq!((instances, triangles), (60, world));
            }
            Err(e) => panic!("{name}: {e}"),
            Ok(_) => panic!("{name} built over an instanced scene's meshes alone"),
        }
    }
}

#[test]
fn bounds_and_world_triangles_follow_the_transforms() {
    let scene = scene();
    let b = scene.bounds();
    let tris = scene.triangles().unwrap();
    let spans = scene.object_spans();
    for (i, inst) in scene.instances.iter().enumerate() {
        for id in spans[inst.object as usize].ids.clone().step_by(37) {
            let w = scene.world_triangle(i as u32, id).unwrap();
            let exact = |v: Vec3| match inst.to_world {
                None => v.as_dvec3(),
                Some(m) => glam::DAffine3::from_cols_array(&m.to_cols_array().map(f64::from))
                    .transform_point3(v.as_dvec3()),
            };
            let t = tris[id as usize];
            for (got, want) in [(w.v0, t.v0), (w.v1, t.v1), (w.v2, t.v2)] {
                assert_eq!(got, exact(want).as_vec3(), "instance {i}, triangle {id}");
                assert!(
                    b.contains_box(&volley::aabb::Aabb::new(got, got)),
                    "instance {i}, triangle {id}: {got} outside {b:?}"
                );
            }
        }
    }
    assert_eq!(scene.world_triangle(60, 0), None, "no instance 60");
}

#[test]
fn scene_files_round_trip_bit_for_bit() {
    let dir = scratch_dir();
    let scene = scene();
    let mut files = Vec::new();
    for span in scene.object_spans() {
        let file = format!("{}.obj", span.name);
        let tris = &scene.triangles().unwrap()[span.ids.start as usize..span.ids.end as usize];
        write_obj(tris, &mut std::fs::File::create(dir.join(&file)).unwrap()).unwrap();
        files.push(file);
    }
    let path = dir.join("round.scene");
    std::fs::write(&path, scene_text(&scene, &files)).unwrap();
    let back = load_scene_file(&path).unwrap();
    assert_eq!(back.instances, scene.instances);
    assert_eq!(back.triangles(), scene.triangles());
    assert_eq!(back.object_spans(), scene.object_spans());
    assert_eq!(back.camera, scene.camera);
    // A path ending in .scene is a scene wherever a scene name is taken.
    assert_eq!(
        load_scene(path.to_str().unwrap()).unwrap().instances,
        scene.instances
    );
}

/// The tests' scratch directory, holding `one.obj`: one triangle.
fn dir_with_one_triangle() -> std::path::PathBuf {
    let dir = scratch_dir();
    let one = [Triangle::new(Vec3::X, Vec3::Y, Vec3::Z)];
    write_obj(
        &one,
        &mut std::fs::File::create(dir.join("one.obj")).unwrap(),
    )
    .unwrap();
    dir
}

fn scratch_dir() -> std::path::PathBuf {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("instanced");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn transform_operations_compose_left_to_right() {
    let dir = dir_with_one_triangle();
    let path = dir.join("ops.scene");
    std::fs::write(
        &path,
        "# ops\nmesh t one.obj\ninstance t scale 2 translate 1 0 0\ninstance t rotate 0 0 1 90 scale 1 2 3\ninstance t matrix 1 0 0 5  0 1 0 6  0 0 1 7\ninstance t\n",
    )
    .unwrap();
    let s = load_scene_file(&path).unwrap();
    let apply = |i: usize, p: Vec3| s.instances[i].to_world.unwrap().transform_point3(p);
    assert_eq!(apply(0, Vec3::X), Vec3::new(3.0, 0.0, 0.0));
    let turned = apply(1, Vec3::X);
    assert!(
        (turned - Vec3::new(0.0, 2.0, 0.0)).length() < 1e-6,
        "{turned}"
    );
    assert_eq!(apply(2, Vec3::ZERO), Vec3::new(5.0, 6.0, 7.0));
    assert_eq!(s.instances[3].to_world, None);
}

#[test]
fn bad_scene_files_name_the_line() {
    let dir = dir_with_one_triangle();
    let cases = [
        (
            "mesh t one.obj\nwobble\n",
            Some(2),
            "unknown statement \"wobble\"",
        ),
        (
            "mesh t one.obj\ninstance u\n",
            Some(2),
            "mesh \"u\", which is not defined",
        ),
        (
            "mesh t one.obj\ninstance t translate 1 2\n",
            Some(2),
            "`translate` takes 3 numbers",
        ),
        (
            "mesh t one.obj\ninstance t scale nan\n",
            Some(2),
            "not a finite number",
        ),
        (
            "mesh t one.obj\ninstance t rotate 0 0 0 5\n",
            Some(2),
            "axis is zero",
        ),
        (
            "mesh t one.obj\ninstance t shear 1\n",
            Some(2),
            "unknown transform \"shear\"",
        ),
        ("mesh t one.obj\nmesh t one.obj\n", Some(2), "defined twice"),
        (
            "mesh t one.obj\ncamera 0 0 0 0 0 0 45\n",
            Some(2),
            "the same",
        ),
        (
            "mesh t one.obj\ncamera 0 0 1 0 0 0 200\n",
            Some(2),
            "field of view",
        ),
        ("# nothing\n", None, "no `mesh` statement"),
    ];
    for (k, (text, line, message)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{k}.scene"));
        std::fs::write(&path, text).unwrap();
        match load_scene_file(&path) {
            Err(SceneError::Parse {
                line: l,
                message: m,
                ..
            }) => {
                assert_eq!(l, *line, "{text:?}: {m}");
                assert!(m.contains(message), "{text:?}: {m}");
            }
            other => panic!("{text:?}: {other:?}"),
        }
    }
    // A transform that cannot be inverted, and a missing mesh file.
    let path = dir.join("singular.scene");
    std::fs::write(&path, "mesh t one.obj\ninstance t\ninstance t scale 0\n").unwrap();
    match load_scene_file(&path) {
        Err(e @ SceneError::Instances { .. }) => {
            assert!(
                e.to_string().contains("instance 1: transform is singular"),
                "{e}"
            );
        }
        other => panic!("{other:?}"),
    }
    let path = dir.join("missing.scene");
    std::fs::write(&path, "mesh t no/such/mesh.obj\n").unwrap();
    assert!(matches!(load_scene_file(&path), Err(SceneError::Io { .. })));
}

#[test]
fn a_field_stands_every_instance_on_the_ground_in_its_cell() {
    let knot = torus_knot(2, 3, 48, 8, 0.15);
    let b = volley::geometry::bounds_of(&knot);
    let placed = field(&b, 50, 2.0, 9);
    assert_eq!(placed.len(), 50);
    let scene = instanced_scene("field", vec![("knot".into(), knot)], placed, None).unwrap();
    let side = 8; // ⌈√50⌉ cells a side
    for (i, inst) in scene.instances.iter().enumerate() {
        let m = inst.to_world.unwrap();
        let cell = Vec3::new((i % side) as f32, 0.0, (i / side) as f32) * 2.0;
        let base = m.transform_point3(Vec3::new(b.center().x, b.min.y, b.center().z));
        assert!(base.y.abs() < 1e-5, "instance {i} stands on Y = 0: {base}");
        let inside = base.x >= cell.x
            && base.x <= cell.x + 2.0
            && base.z >= cell.z
            && base.z <= cell.z + 2.0;
        assert!(inside, "instance {i} at {base} is in its cell {cell}");
    }
}

/// The built-in instanced scene of 10⁴ bunnies: its size, and its protocol
/// rays (a sample) traced clean against the two-level reference.
#[test]
fn ten_thousand_bunnies_trace_as_the_reference_does() {
    if find_mesh("stanford-bunny.obj").is_err() {
        eprintln!("skipped: stanford-bunny.obj not found (set VOLLEY_DATA)");
        return;
    }
    let scene = load_scene("bunnies-1e4").unwrap();
    assert_eq!(scene.instances.len(), 10_000);
    assert_eq!(scene.world_primitive_count(), 10_000 * 69_451);
    let accel = build_accelerator("objects-auto-wt", &scene, BuildParams::default()).unwrap();
    let reference = volley::report::SceneReference::new(&scene);
    let primary: Vec<Ray> = volley::protocol::primary_rays(&scene)
        .into_iter()
        .step_by(23)
        .collect();
    let primary_ref = reference.hits(&primary);
    let bounce = volley::protocol::bounce_rays(&scene, &primary, &primary_ref);
    let bounce_ref = reference.hits(&bounce);
    for (set, rays, refs) in [
        ("primary", &primary, &primary_ref),
        ("bounce", &bounce, &bounce_ref),
    ] {
        let mut hits = vec![None; rays.len()];
        accel.trace(rays, &mut hits);
        let s = ErrorStats::compare(&hits, refs);
        assert!(s.both_hit > rays.len() / 5, "{set}: {s:?}");
        assert!(
            s.hitmiss + s.wrong_triangle == 0,
            "{set}: {} hit/miss and {} wrong triangles in {} rays",
            s.hitmiss,
            s.wrong_triangle,
            rays.len()
        );
    }
}

/// Embree's instances (feature `embree`): every call and quality traces the
/// instanced scene as the reference does, hits naming their instance and
/// the scene's triangle id.
#[cfg(feature = "embree")]
#[test]
fn embree_instances_trace_as_the_reference_does() {
    use volley::accel::{Family, PrimKind, registry};
    let scene = scene();
    let reference = reference_of(&scene);
    let rays = rays(&scene, 4000, 3);
    let refs: Vec<Option<RefHit>> = rays.iter().map(|r| reference.closest_hit(r)).collect();
    let names: Vec<String> = registry()
        .specs(PrimKind::Triangle)
        .filter(|s| s.family() == Family::Embree)
        .map(|s| s.to_string())
        .collect();
    assert!(!names.is_empty());
    for name in &names {
        let accel = build_accelerator(name, &scene, BuildParams::default()).unwrap();
        let mut hits = vec![None; rays.len()];
        accel.trace(&rays, &mut hits);
        assert_in_their_instances(name, &scene, &hits);
        let s = ErrorStats::compare(&hits, &refs);
        assert!(s.both_hit > rays.len() / 3, "{name}: {s:?}");
        assert!(
            s.hitmiss + s.wrong_triangle <= rays.len() / 200,
            "{name}: {} hit/miss and {} wrong triangles in {} rays",
            s.hitmiss,
            s.wrong_triangle,
            rays.len()
        );
    }
}

#[test]
fn hits_files_name_the_triangle_of_the_world_as_one_list() {
    let scene = scene();
    let spans = scene.object_spans();
    let sizes: Vec<u64> = scene
        .instances
        .iter()
        .map(|i| spans[i.object as usize].ids.len() as u64)
        .collect();
    // Instance 3 places mesh 1: its 5th triangle.
    assert_eq!(scene.instances[3].object, 1);
    let local = 5;
    let hit = Hit {
        instance: 3,
        ..Hit::new(spans[1].ids.start + local, 2.0, 0.25, 0.5)
    };
    let out = volley::scene::instanced::world_ids(&scene, &[Some(hit), None]).unwrap();
    let want = sizes[..3].iter().sum::<u64>() as u32 + local;
    assert_eq!(out[0], Some(Hit::new(want, 2.0, 0.25, 0.5)));
    assert_eq!(out[1], None);
}
