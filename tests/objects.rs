//! Scenes of objects (`objects-*` accelerators, `volley::objects`): a
//! top-level BVH over the scene's objects, each under its own structure,
//! chosen or forced. With the watertight test, their hits are the flat
//! BVH's over the same triangles: same triangle, same `t` bits, ties to the
//! lower id, across objects as within one. The chooser's record is held to
//! what it says: the chosen candidate is the first whose estimate is
//! within the model's error of the lowest, a nested
//! grid is left out exactly when no cell is dense.

mod common;

use common::*;
use glam::Vec3;
use volley::accel::{Accelerator, ObjectStructure, build_accelerator};
use volley::bvh::BuildParams;
use volley::geometry::{Primitive, Triangle, Watertight};
use volley::objects::choose::{CostModel, NEAR_TIE, ObjectsError, build_objects};
use volley::objects::{ObjectChoice, Partition};
use volley::ray::{Hit, NO_INSTANCE, Ray};
use volley::reference::Reference;
use volley::scene::{Camera, Geometry, ObjectSpan, Scene, icosphere, load_obj_objects, torus_knot};

/// A scene of five objects: a sphere, a knot, a dense soup, a large sparse
/// floor, and a second copy of the sphere at the same place (every hit on
/// it ties with the first copy, which has the lower ids).
fn parts() -> Vec<(&'static str, Vec<Triangle>)> {
    let shift = |tris: Vec<Triangle>, d: Vec3| -> Vec<Triangle> {
        tris.into_iter()
            .map(|t| Triangle::new(t.v0 + d, t.v1 + d, t.v2 + d))
            .collect()
    };
    let floor: Vec<Triangle> = flat_grid(6)
        .into_iter()
        .map(|t| {
            let f = |v: Vec3| (v - Vec3::new(0.5, 0.0, 0.5)) * 40.0 - Vec3::Y * 1.5;
            Triangle::new(f(t.v0), f(t.v1), f(t.v2))
        })
        .collect();
    vec![
        ("sphere", icosphere(Vec3::ZERO, 1.0, 3)),
        (
            "knot",
            shift(torus_knot(2, 3, 96, 12, 0.15), Vec3::new(3.0, 0.0, 0.0)),
        ),
        (
            "soup",
            shift(soup(3000, 0.03, 5), Vec3::new(-3.0, -0.5, -0.5)),
        ),
        ("floor", floor),
        ("sphere copy", icosphere(Vec3::ZERO, 1.0, 3)),
    ]
}

fn scene() -> Scene {
    let mut tris = Vec::new();
    let mut objects = Vec::new();
    for (name, part) in parts() {
        let start = tris.len() as u32;
        tris.extend(part);
        objects.push(ObjectSpan::new(name, start..tris.len() as u32));
    }
    Scene {
        name: "objects".into(),
        geometry: Geometry::Triangles(tris),
        camera: Camera::new(Vec3::new(0.0, 2.0, 8.0), Vec3::ZERO, 45.0),
        objects,
        instances: Vec::new(),
    }
}

/// Rays from around the scene's box through it, rays starting inside, and
/// axis-parallel rays with ±0 components through the objects.
fn rays(tris: &[Triangle]) -> Vec<Ray> {
    let b = tris
        .iter()
        .fold(volley::aabb::Aabb::EMPTY, |b, t| b.union(&t.bounds()));
    let (c, r) = (b.center(), (b.max - b.min).length());
    let mut rng = Rng::new(11);
    let mut rays: Vec<Ray> = (0..3000)
        .map(|_| {
            let origin = c + rng.unit_vector() * r;
            let target = Vec3::new(
                rng.range(-4.0, 4.0),
                rng.range(-1.5, 1.0),
                rng.range(-1.0, 1.0),
            );
            Ray::infinite(origin, target - origin)
        })
        .collect();
    rays.extend((0..1000).map(|_| Ray::infinite(rng.vec3(-4.0, 4.0), rng.unit_vector())));
    rays.extend(axis_rays(600, 3).into_iter().map(|r| {
        let o = (r.origin - Vec3::splat(0.5)) * 8.0;
        Ray::infinite(o, r.dir)
    }));
    rays
}

/// Equal hits: the same triangle and the same `t`, `u`, `v` bits; with
/// grids, one excuse, as the grid's own tests allow: a closer hit on a
/// triangle whose box the ray misses, which the BVH's boxes cull and the
/// grid's padded cells do not.
fn assert_same(
    what: &str,
    tris: &[Triangle],
    rays: &[Ray],
    got: &dyn Accelerator,
    want: &dyn Accelerator,
    grid: bool,
) {
    let mut excused = 0;
    for (i, r) in rays.iter().enumerate() {
        let (g, w) = (got.closest_hit(r), want.closest_hit(r));
        if let Some(h) = g {
            assert_eq!(
                h.instance, NO_INSTANCE,
                "{what}: ray {i}: a scene hit names no instance"
            );
        }
        let same = match (g, w) {
            (None, None) => true,
            (Some(g), Some(w)) => {
                g.prim == w.prim
                    && g.t.to_bits() == w.t.to_bits()
                    && g.u.to_bits() == w.u.to_bits()
                    && g.v.to_bits() == w.v.to_bits()
            }
            _ => false,
        };
        if !same {
            let outside_box = g.is_some_and(|g: Hit| {
                let closer = w.is_none_or(|w| g.closer_than(&w));
                closer
                    && tris[g.prim as usize]
                        .bounds()
                        .intersect(r, w.map_or(r.tmax, |w| w.t))
                        .is_none()
            });
            assert!(
                grid && outside_box,
                "{what}: ray {i} {r:?}: got {g:?}, want {w:?}"
            );
            excused += 1;
        }
        assert_eq!(got.any_hit(r), w.is_some(), "{what}: ray {i}: any hit");
    }
    assert!(
        excused * 1000 <= rays.len(),
        "{what}: {excused} excused rays"
    );
}

#[test]
fn every_choice_hits_what_the_flat_bvh_hits() {
    let scene = scene();
    let tris = scene.triangles().unwrap();
    let rays = rays(tris);
    let flat =
        build_accelerator("bvh2-sah-sign-scalar-wt", &scene, BuildParams::default()).unwrap();
    let hits = rays
        .iter()
        .filter(|r| flat.closest_hit(r).is_some())
        .count();
    assert!(hits > rays.len() / 3, "the rays hit the objects: {hits}");
    // Hits on the sphere: the copy ties every one and must lose.
    let sphere = scene.objects[0].ids.clone();
    assert!(
        rays.iter()
            .filter_map(|r| flat.closest_hit(r))
            .any(|h| sphere.contains(&h.prim))
    );
    for name in [
        "objects-auto-wt",
        "objects-bvh2-wt",
        "objects-wide-wt",
        "objects-wide16-wt",
        "objects-kd-wt",
        "objects-grid-wt",
        "objects-nested-wt",
        "objects-adaptive-wt",
    ] {
        let a = build_accelerator(name, &scene, BuildParams::default()).unwrap();
        assert_eq!(a.name(), name);
        // Packets through the objects give the one-ray hits, bit for bit.
        let want: Vec<Option<Hit>> = rays.iter().map(|r| a.closest_hit(r)).collect();
        for shape in ["packet64x8", "packet256x16", "stream16384x8"] {
            let packets = name.replace("-wt", &format!("-{shape}-wt"));
            let p = build_accelerator(&packets, &scene, BuildParams::default()).unwrap();
            assert_eq!(p.name(), packets);
            assert_batch_calls_give(&packets, p.as_ref(), &rays, &want);
        }
        assert_same(
            name,
            tris,
            &rays,
            a.as_ref(),
            flat.as_ref(),
            ["grid", "nested", "adaptive", "auto"]
                .iter()
                .any(|k| name.contains(k)),
        );
    }
}

#[test]
fn a_scene_of_objects_agrees_with_the_f64_reference() {
    let scene = scene();
    let tris = scene.triangles().unwrap();
    let reference = Reference::new(tris);
    let a = build_accelerator("objects-auto-wt", &scene, BuildParams::default()).unwrap();
    let rays = rays(tris);
    let mut wrong = 0;
    for r in &rays {
        let (got, want) = (a.closest_hit(r), reference.closest_hit(r));
        match (got, want) {
            (Some(g), Some(w)) => {
                let t_ok = (g.t as f64 - w.t).abs() <= T_TOL * w.t.max(1.0);
                if g.prim != w.prim && w.edge_distance() > EDGE_EPS || !t_ok {
                    wrong += 1;
                }
            }
            (None, None) => {}
            (_, w) => {
                if w.is_none_or(|w| w.edge_distance() > EDGE_EPS) {
                    wrong += 1;
                }
            }
        }
    }
    assert_eq!(wrong, 0, "disagreements with the f64 reference");
}

fn built_candidates(c: &ObjectChoice) -> impl Iterator<Item = &volley::objects::Candidate> {
    c.candidates.iter().filter(|k| k.left_out.is_none())
}

#[test]
fn the_record_holds_the_choice_to_its_estimates() {
    let scene = scene();
    let tris = scene.triangles().unwrap();
    let b = build_objects::<Watertight>(
        tris,
        &scene.objects,
        &[],
        None,
        BuildParams::default(),
        &CostModel::FITTED,
    )
    .unwrap();
    assert_eq!(b.choices.len(), 5);
    let mut records: Vec<&ObjectChoice> = b.choices.iter().collect();
    records.extend(&b.merged);
    for c in records {
        let best = built_candidates(c)
            .map(|k| k.estimate_ns)
            .fold(f64::INFINITY, f64::min);
        let chosen = c
            .candidates
            .iter()
            .find(|k| k.structure == c.chosen)
            .unwrap();
        // Estimates within the model's error of the lowest tie, and ties
        // go to the earliest candidate.
        let tie = best * (1.0 + NEAR_TIE);
        let first_tied = built_candidates(c).find(|k| k.estimate_ns <= tie).unwrap();
        assert_eq!(
            c.chosen, first_tied.structure,
            "{}: the chosen is the first candidate within {NEAR_TIE} of the lowest estimate",
            c.name
        );
        assert!(chosen.estimate_ns <= tie);
        assert!(chosen.left_out.is_none());
        assert!(
            c.samples > 0 && best.is_finite() && best > 0.0,
            "{}",
            c.name
        );
        let nested = c
            .candidates
            .iter()
            .find(|k| k.structure == ObjectStructure::Nested)
            .unwrap();
        assert_eq!(
            nested.left_out.is_some(),
            c.densest_cell <= 16,
            "{}: nested left out iff no cell is dense ({})",
            c.name,
            c.densest_cell
        );
    }
    // Both sides of the rule are seen: the whole scene's coarse grid has
    // dense cells where the sphere and its copy lie; a lone sphere does not.
    assert!(b.merged.as_ref().unwrap().densest_cell > 16);
    assert!(b.choices[0].densest_cell <= 16);
    // The partition follows the two estimates.
    let (split, merged) = (b.split_ns.unwrap(), b.merged_ns.unwrap());
    let expect = if merged < split {
        Partition::Merged
    } else {
        Partition::Split
    };
    assert_eq!(b.partition, expect);
    let structures = b.scene.leaves.objects.len();
    assert_eq!(structures, if expect == Partition::Merged { 1 } else { 5 });
}

#[test]
fn a_forced_structure_is_every_objects_structure_and_keeps_them_apart() {
    let scene = scene();
    let tris = scene.triangles().unwrap();
    for s in ObjectStructure::ALL {
        let b = build_objects::<Watertight>(
            tris,
            &scene.objects,
            &[],
            Some(*s),
            BuildParams::default(),
            &CostModel::FITTED,
        )
        .unwrap();
        assert_eq!(b.partition, Partition::Split);
        assert!(b.merged.is_none());
        assert_eq!(b.scene.leaves.objects.len(), 5);
        for (o, c) in b.scene.leaves.objects.iter().zip(&b.choices) {
            assert_eq!(o.accel.structure(), *s);
            assert_eq!(c.chosen, *s);
            assert_eq!(c.candidates.len(), 1);
        }
    }
}

#[test]
fn one_object_is_one_structure_and_empty_objects_are_dropped() {
    let tris = icosphere(Vec3::ZERO, 1.0, 2);
    let n = tris.len() as u32;
    let spans = [
        ObjectSpan::new("empty", 0..0),
        ObjectSpan::new("all", 0..n),
        ObjectSpan::new("empty too", n..n),
    ];
    let b = build_objects::<Watertight>(
        &tris,
        &spans,
        &[],
        None,
        BuildParams::default(),
        &CostModel::FITTED,
    )
    .unwrap();
    assert_eq!(b.partition, Partition::Single);
    assert_eq!(b.choices.len(), 1);
    assert_eq!(b.scene.leaves.objects.len(), 1);
    let none = build_objects::<Watertight>(
        &[],
        &[],
        &[],
        None,
        BuildParams::default(),
        &CostModel::FITTED,
    )
    .unwrap();
    assert!(
        none.scene
            .closest_hit::<volley::bvh::SignOrdered>(&Ray::infinite(Vec3::Z, -Vec3::Z))
            .is_none()
    );
}

#[test]
fn bad_objects_are_named() {
    let tris = icosphere(Vec3::ZERO, 1.0, 1);
    let n = tris.len() as u32;
    let gap = [ObjectSpan::new("a", 0..10), ObjectSpan::new("b", 12..n)];
    let err = build_objects::<Watertight>(
        &tris,
        &gap,
        &[],
        None,
        BuildParams::default(),
        &CostModel::FITTED,
    )
    .err();
    assert_eq!(
        err,
        Some(ObjectsError::Span {
            object: "b".into(),
            start: 12,
            end: n,
            expected: 10,
            primitives: n as usize
        })
    );
    let mut bad = tris.clone();
    bad[15].v1.y = f32::NAN;
    let spans = [ObjectSpan::new("a", 0..10), ObjectSpan::new("b", 10..n)];
    match build_objects::<Watertight>(
        &bad,
        &spans,
        &[],
        None,
        BuildParams::default(),
        &CostModel::FITTED,
    ) {
        Err(ObjectsError::Geometry { object, source }) => {
            assert_eq!(object, "b");
            assert!(
                source.to_string().contains("5"),
                "names the object's triangle: {source}"
            );
        }
        other => panic!(
            "expected a geometry error naming object b, got {:?}",
            other.err()
        ),
    }
    // Through the registry, a sphere scene is the wrong kind.
    let spheres = Scene::new(
        "spheres",
        Geometry::Spheres(volley::scene::sphere_flake(1)),
        Camera::new(Vec3::Z * 5.0, Vec3::ZERO, 45.0),
    );
    assert!(build_accelerator("objects-auto-wt", &spheres, BuildParams::default()).is_err());
}

#[test]
fn obj_objects_and_groups_are_objects() {
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n\
                o first\nf 1 2 3\nusemtl red\nf 2 4 3\n\
                g second\nf 1 2 4\nf 1 4 3\nf 1 2 3\n\
                o empty\n\
                o third\nf 1 2 3 4\n";
    let dir = std::env::temp_dir().join(format!("volley-objects-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("objects.obj");
    std::fs::write(&path, text).unwrap();
    let (tris, spans) = load_obj_objects(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(tris.len(), 7);
    let got: Vec<(&str, std::ops::Range<u32>)> = spans
        .iter()
        .map(|s| (s.name.as_str(), s.ids.clone()))
        .collect();
    assert_eq!(
        got,
        vec![("first", 0..2), ("second", 2..5), ("third", 5..7)]
    );
}

#[test]
fn the_stadium_scenes_have_the_knot_and_the_stadium_as_objects() {
    for name in ["stadium", "stadium-1e2", "stadium-1e3", "stadium-1e4"] {
        let s = volley::scene::load_scene(name).unwrap();
        let spans = s.object_spans();
        assert_eq!(spans.len(), 2, "{name}");
        assert_eq!(spans[0].name, "knot");
        assert_eq!(spans[0].ids, 0..81_920);
        assert_eq!(spans[1].ids.end as usize, s.primitive_count());
    }
}

#[test]
fn the_dielectric_shortcut_gives_the_full_traversals_hits() {
    let scene = volley::scene::load_scene("glass-table").unwrap();
    let tris = scene.triangles().unwrap();
    let spans = scene.object_spans();
    assert_eq!(spans.iter().filter(|s| s.dielectric).count(), 1);
    let b = build_objects::<Watertight>(
        tris,
        &spans,
        &[],
        None,
        BuildParams::default(),
        &CostModel::FITTED,
    )
    .unwrap();
    assert_eq!(
        b.shortcuts.len(),
        1,
        "the slab is proven: {:?}",
        b.dielectrics
    );
    let shortcut = &b.shortcuts[0];
    let glass = spans[0].ids.clone();

    let reference = Reference::new(tris);
    let primary = volley::protocol::primary_rays(&scene);
    let sample: Vec<Ray> = primary.iter().step_by(7).copied().collect();
    let ref_hits: Vec<_> = sample.iter().map(|r| reference.closest_hit(r)).collect();
    let mut rays = volley::protocol::refracted_rays(&scene, &sample, &ref_hits);
    assert!(
        rays.len() > 10_000,
        "the slab fills much of the view: {}",
        rays.len()
    );
    let refracted = rays.len();
    // Rays from inside the slab in every direction, and from just outside
    // it, going in and going out.
    let mut rng = Rng::new(5);
    for _ in 0..4000 {
        let o = Vec3::new(
            rng.range(-0.79, 0.79),
            rng.range(0.741, 0.779),
            rng.range(-0.49, 0.49),
        );
        rays.push(Ray::infinite(o, rng.unit_vector()));
        let above = Vec3::new(o.x, 0.78 + rng.range(0.0, 1e-5), o.z);
        rays.push(Ray::infinite(above, rng.unit_vector()));
    }
    let with = build_accelerator("objects-auto-wt", &scene, BuildParams::default()).unwrap();
    let without =
        build_accelerator("objects-auto-full-wt", &scene, BuildParams::default()).unwrap();
    let flat =
        build_accelerator("bvh2-sah-sign-scalar-wt", &scene, BuildParams::default()).unwrap();
    // Packets: the shortcut's rays are taken out of the packets, and the
    // others traced in packets, all with the one-ray hits.
    let want: Vec<Option<Hit>> = rays.iter().map(|r| with.closest_hit(r)).collect();
    for name in [
        "objects-auto-packet64x8-wt",
        "objects-auto-full-packet256x8-wt",
        "objects-auto-stream16384x16-wt",
    ] {
        let p = build_accelerator(name, &scene, BuildParams::default()).unwrap();
        assert_batch_calls_give(name, p.as_ref(), &rays, &want);
        // Half the batch starts inside the slab, the other half does not.
        let mixed: Vec<Ray> = rays
            .iter()
            .skip(refracted - 500)
            .take(1000)
            .copied()
            .collect();
        let mixed_want: Vec<Option<Hit>> = mixed.iter().map(|r| with.closest_hit(r)).collect();
        assert_batch_calls_give(name, p.as_ref(), &mixed, &mixed_want);
    }
    let mut exits = 0;
    for (i, r) in rays.iter().enumerate() {
        let (a, full, f) = (
            with.closest_hit(r),
            without.closest_hit(r),
            flat.closest_hit(r),
        );
        let bits =
            |h: Option<Hit>| h.map(|h| (h.prim, h.t.to_bits(), h.u.to_bits(), h.v.to_bits()));
        assert_eq!(
            bits(a),
            bits(full),
            "ray {i} {r:?}: shortcut against full traversal"
        );
        assert_eq!(bits(a), bits(f), "ray {i} {r:?}: against the flat BVH");
        assert_eq!(with.any_hit(r), f.is_some(), "ray {i}: any hit");
        if let Some(h) = shortcut.exit(r) {
            assert!(glass.contains(&h.prim));
            exits += 1;
        }
    }
    assert!(
        exits >= refracted * 99 / 100,
        "{exits} of {refracted} refracted rays take the shortcut"
    );
}

#[test]
fn a_dielectric_with_something_inside_gets_no_shortcut() {
    let mut tris = icosphere(Vec3::ZERO, 1.0, 1);
    let n = tris.len() as u32;
    tris.extend(icosphere(Vec3::ZERO, 0.3, 1));
    let spans = [
        ObjectSpan {
            dielectric: true,
            ..ObjectSpan::new("glass ball", 0..n)
        },
        ObjectSpan::new("inside", n..tris.len() as u32),
    ];
    let b = build_objects::<Watertight>(
        &tris,
        &spans,
        &[],
        None,
        BuildParams::default(),
        &CostModel::FITTED,
    )
    .unwrap();
    assert!(b.shortcuts.is_empty());
    let (name, why) = &b.dielectrics[0];
    assert_eq!(name, "glass ball");
    let why = why.as_ref().unwrap_err().to_string();
    assert!(
        why.contains("not proven empty") && why.contains("\"inside\""),
        "{why}"
    );
}

#[test]
fn exported_objects_load_back_as_the_same_objects() {
    let scene = volley::scene::load_scene("glass-table").unwrap();
    let tris = scene.triangles().unwrap();
    let mut text = Vec::new();
    volley::scene::write_obj_objects(tris, &scene.objects, Some("glass-table.mtl"), &mut text)
        .unwrap();
    let mut mtl = Vec::new();
    volley::scene::write_materials(&mut mtl).unwrap();
    let dir = std::env::temp_dir().join(format!("volley-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("glass-table.obj");
    std::fs::write(&path, &text).unwrap();
    std::fs::write(dir.join("glass-table.mtl"), &mtl).unwrap();
    let (back, spans) = load_obj_objects(&path).unwrap();
    // Without its material library the file loads the same objects, none
    // of them a dielectric.
    std::fs::remove_file(dir.join("glass-table.mtl")).unwrap();
    let (_, unmarked) = load_obj_objects(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(back, tris);
    let objects = |s: &[ObjectSpan]| {
        s.iter()
            .map(|o| (o.name.clone(), o.ids.clone(), o.dielectric))
            .collect::<Vec<_>>()
    };
    assert_eq!(objects(&spans), objects(&scene.objects));
    assert!(scene.objects.iter().any(|o| o.dielectric));
    let plain: Vec<ObjectSpan> = scene
        .objects
        .iter()
        .map(|o| ObjectSpan::new(o.name.clone(), o.ids.clone()))
        .collect();
    assert_eq!(unmarked, plain);
}

#[test]
fn mtl_glass_marks_an_object_a_dielectric_only_when_all_its_faces_are_glass() {
    let obj = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\n\
               o clear\nusemtl glass\nf 1 2 3\n\
               o mixed\nusemtl glass\nf 1 2 3\nusemtl paint\nf 1 3 2\n\
               o painted\nusemtl paint\nf 1 2 3\n\
               o bare\nf 1 2 3\n\
               o refracting\nusemtl water\nf 1 2 3\n";
    // Illumination models 4, 6, 7 and 9 turn glass or refraction on; 2 and
    // 3 do not, whatever the dissolve.
    let mtl = "newmtl glass\nillum 9\nd 0.5\n\
               newmtl paint\nillum 2\nd 0.5\n\
               newmtl water\nillum 7\nNi 1.33\n";
    let dir = std::env::temp_dir().join(format!("volley-mtl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("m.obj"), obj).unwrap();
    std::fs::write(dir.join("m.mtl"), mtl).unwrap();
    let (_, spans) = load_obj_objects(&dir.join("m.obj")).unwrap();
    std::fs::write(dir.join("m.mtl"), "newmtl glass\nillum nine\n").unwrap();
    let (_, malformed) = load_obj_objects(&dir.join("m.obj")).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    let marks: Vec<(&str, bool)> = spans
        .iter()
        .map(|s| (s.name.as_str(), s.dielectric))
        .collect();
    assert_eq!(
        marks,
        vec![
            ("clear", true),
            ("mixed", false),
            ("painted", false),
            ("bare", false),
            ("refracting", true)
        ]
    );
    assert!(malformed.iter().all(|s| !s.dielectric), "{malformed:?}");
    assert_eq!(malformed.len(), spans.len());
}

#[test]
fn a_convex_dielectric_with_neighbours_in_its_box_keeps_the_full_hits() {
    // A glass ball with a small ball in its box's corner, outside it: rays
    // from anywhere in the box, in every direction, including those from
    // the corner that graze the ball.
    let ball = icosphere(Vec3::ZERO, 1.0, 1);
    let n = ball.len() as u32;
    let mut tris = ball;
    tris.extend(icosphere(Vec3::splat(0.8), 0.07, 1));
    let spans = vec![
        ObjectSpan {
            dielectric: true,
            ..ObjectSpan::new("glass ball", 0..n)
        },
        ObjectSpan::new("corner", n..tris.len() as u32),
    ];
    let scene = Scene {
        name: "ball".into(),
        geometry: Geometry::Triangles(tris.clone()),
        camera: Camera::new(Vec3::Z * 4.0, Vec3::ZERO, 45.0),
        objects: spans.clone(),
        instances: Vec::new(),
    };
    let b = build_objects::<Watertight>(
        &tris,
        &spans,
        &[],
        None,
        BuildParams::default(),
        &CostModel::FITTED,
    )
    .unwrap();
    assert_eq!(b.shortcuts.len(), 1, "{:?}", b.dielectrics);
    let how = b.dielectrics[0].1.as_ref().unwrap();
    assert!(how.contains("convex"), "the corner ball is near: {how}");
    let with = build_accelerator("objects-auto-wt", &scene, BuildParams::default()).unwrap();
    let flat =
        build_accelerator("bvh2-sah-sign-scalar-wt", &scene, BuildParams::default()).unwrap();
    let mut rng = Rng::new(9);
    let mut exits = 0;
    for i in 0..20_000 {
        let o = if i % 2 == 0 {
            rng.vec3(-1.0, 1.0)
        } else {
            // The corner region, between the ball and the cube.
            rng.vec3(0.55, 1.0)
        };
        let r = Ray::infinite(o, rng.unit_vector());
        let bits = |h: Option<Hit>| h.map(|h| (h.prim, h.t.to_bits()));
        assert_eq!(
            bits(with.closest_hit(&r)),
            bits(flat.closest_hit(&r)),
            "ray {i} {r:?}"
        );
        if b.shortcuts[0].exit(&r).is_some() {
            exits += 1;
        }
    }
    assert!(exits > 3_000, "{exits} rays take the shortcut");
}

#[test]
fn work_per_ray_follows_the_path_each_ray_takes() {
    let scene = scene();
    let tris = scene.triangles().unwrap();
    let rays = rays(tris);
    let soa = volley::packet::RaySoA::new(&rays, None);
    let stream = volley::packet::RayStream::new(&rays, &soa);
    for name in ["objects-auto-wt", "objects-wide-wt", "objects-nested-wt"] {
        let a = build_accelerator(name, &scene, BuildParams::default()).unwrap();
        let work = a.work_per_ray(&stream, None).unwrap();
        assert_eq!(work.steps_unit, "nodes");
        for (i, r) in rays.iter().enumerate() {
            let (s, p) = (work.steps[i], work.prims[i]);
            if a.closest_hit(r).is_some() {
                assert!(
                    s >= 1.0 && p >= 1.0,
                    "{name}: ray {i} hit with {s} steps, {p} tests"
                );
            }
        }
        let total: f64 = work.steps.iter().map(|&s| s as f64).sum();
        let summary = a.work(&stream, None);
        let (_, per_ray) = summary.figures[0];
        assert!(
            (per_ray.value() - total / rays.len() as f64).abs() < 1e-6,
            "{name}"
        );
    }
}
