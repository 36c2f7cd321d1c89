//! The registry (`volley::accel::registry`): every name round-trips
//! through its typed spec, every entry this build has builds the
//! accelerator it names, the report's and the stress suite's defaults are
//! built, left-out names say how to get them, and the brute-force list,
//! the slow reference, gives the closest hits of every structure bit for
//! bit.

mod common;

use common::*;
use glam::Vec3;
use std::collections::HashSet;
use volley::accel::registry::FULL_MATRIX;
use volley::accel::{
    AccelError, AccelSpec, Family, PrimKind, Set, build_accelerator, parse_accelerator, registry,
};
use volley::bvh::BuildParams;
use volley::geometry::Triangle;
use volley::ray::{Hit, Ray};
use volley::reference::Reference;
use volley::scene::{self, Geometry, Scene};

fn soup_scene(n: usize, seed: u64) -> Scene {
    let tris = soup(n, 0.1, seed);
    Scene {
        name: "soup".into(),
        camera: scene::auto_camera(&volley::aabb::Aabb::new(Vec3::ZERO, Vec3::ONE)),
        geometry: Geometry::Triangles(tris),
        objects: Vec::new(),
        instances: Vec::new(),
    }
}

fn sphere_scene() -> Scene {
    let spheres = scene::sphere_flake(2);
    Scene {
        name: "spheres".into(),
        camera: scene::auto_camera(&volley::aabb::Aabb::new(-Vec3::ONE, Vec3::ONE)),
        geometry: Geometry::Spheres(spheres),
        objects: Vec::new(),
        instances: Vec::new(),
    }
}

#[test]
fn every_name_round_trips_through_its_spec_and_is_unique() {
    let entries = registry().entries();
    let mut seen = HashSet::new();
    for e in entries {
        let name = e.spec.to_string();
        assert!(seen.insert(name.clone()), "{name} twice");
        assert_eq!(AccelSpec::parse_full(&name), Some(e.spec), "{name}");
        assert_eq!(
            AccelSpec::parse(&name, e.spec.prim()),
            Some(e.spec),
            "{name}"
        );
        let other = match e.spec.prim() {
            PrimKind::Triangle => PrimKind::Sphere,
            PrimKind::Sphere => PrimKind::Triangle,
        };
        assert_eq!(AccelSpec::parse(&name, other), None, "{name} for {other}");
        match parse_accelerator(&name, e.spec.prim()) {
            Ok(spec) => assert!(e.is_built() && spec == e.spec, "{name}"),
            Err(AccelError::LeftOut { .. }) => assert!(!e.is_built(), "{name}"),
            Err(err) => panic!("{name}: {err}"),
        }
        assert_eq!(e.is_built(), FULL_MATRIX || e.set != Set::Full, "{name}");
    }
    // The grammar's full matrix, with 3 builders (midpoint, SAH, SBVH): 3
    // scalar (test, primitive) pairs × 4 orders × 3 builders; packets in 3
    // orders × 3 builders × (1 + 3 + 4 single-register names + 6 large
    // ones); ray streams in 2 orders × 3 builders × 2 lane widths × 3
    // tests; the Plücker test's scalar BVH in 4 orders × 3 builders;
    // grids: 2 layouts × 2 insertions × 2 nestings × (2 scalar + 11 packet
    // names); wide BVHs in 3 arities × 4 orders × 3 builders × (3 tests +
    // triangle blocks with 3 tests), and quantized nodes over triangle
    // blocks in 2 arities × 4 orders × 3 builders with the watertight test,
    // and packets of 8 rays on 2 arities × 3 builders in the sign order
    // (blocks with 2 tests, primitive leaves with 2); kd-trees: 3 tests × (1 scalar + 3 packet
    // names); 4 lists; scenes of objects: 2 tests × 9 choices (auto and
    // eight structures) × with and without the dielectric shortcut × one
    // ray at a time, 3 packet shapes and 2 stream widths.
    let bvh = 3 * 4 * 3 + 3 * 3 * 3 * (8 + 6) + 2 * 3 * 2 * 3 + 4 * 3;
    let wide = 3 * 4 * 3 * (3 + 3) + 2 * 4 * 3 + 2 * 3 * 4;
    let grid = 3 * 2 * 2 * 2 * (2 + 11);
    let volley = entries.iter().filter(|e| !e.spec.family().is_comparison());
    let kd = 3 * (1 + 3);
    let objects = 2 * 9 * 2 * 6;
    assert_eq!(volley.count(), bvh + wide + grid + kd + 4 + objects);
}

/// Every built entry over a small triangle or sphere scene: the
/// accelerator's own name (made from its type parameters) is the entry's.
#[test]
fn every_built_entry_builds_the_accelerator_it_names() {
    for scene in [soup_scene(120, 3), sphere_scene()] {
        let names = registry().names(scene.kind());
        assert!(!names.is_empty());
        for name in names {
            let a = build_accelerator(&name, &scene, BuildParams::default())
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(a.name(), name);
        }
    }
}

#[test]
fn the_defaults_are_built_and_left_out_names_say_how_to_get_them() {
    for kind in [PrimKind::Triangle, PrimKind::Sphere] {
        let default = registry().report_default(kind);
        assert!(default.len() >= 20, "{kind}: {default:?}");
        for name in &default {
            parse_accelerator(name, kind).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        // The report's default holds every family of volley's own but the
        // list, whose cost is linear in the scene.
        let families: HashSet<Family> = default
            .iter()
            .map(|n| AccelSpec::parse(n, kind).unwrap().family())
            .collect();
        for f in [Family::ScalarBvh, Family::PacketBvh, Family::Grid] {
            assert!(families.contains(&f), "{kind}: no {f:?}");
        }
        assert!(!families.contains(&Family::List));
    }
    for name in volley::stress::default_accelerators() {
        parse_accelerator(&name, PrimKind::Triangle).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    for coherent in [true, false] {
        let (name, _) = volley::report::auto_default(coherent);
        parse_accelerator(name, PrimKind::Triangle).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    let left_out = registry().entries().iter().find(|e| !e.is_built());
    assert_eq!(left_out.is_none(), FULL_MATRIX);
    if let Some(e) = left_out {
        let name = e.spec.to_string();
        let scene = soup_scene(10, 1);
        let err = match build_accelerator(&name, &scene, BuildParams::default()) {
            Err(err) => err.to_string(),
            Ok(_) => panic!("{name} is left out but built"),
        };
        assert_eq!(
            err,
            format!(
                "'{name}' is left out of this build: rebuild with `--features full-matrix` for the full matrix of accelerators"
            )
        );
    }
}

#[test]
fn any_hybrid_threshold_up_to_the_lanes_builds() {
    let scene = soup_scene(50, 2);
    let name = "bvh2-sah-sign-packet16h9-wt";
    let a = build_accelerator(name, &scene, BuildParams::default()).unwrap();
    assert_eq!(a.name(), name);
    for bad in ["bvh2-sah-sign-packet16h17-wt", "bvh2-sah-sign-packet12-wt"] {
        let r = build_accelerator(bad, &scene, BuildParams::default());
        assert!(matches!(r, Err(AccelError::Unknown { .. })), "{bad}");
    }
    let r = build_accelerator(
        "bvh2-sah-sign-scalar-sphere",
        &scene,
        BuildParams::default(),
    );
    assert!(matches!(r, Err(AccelError::Unknown { .. })));
}

fn key(h: &Option<Hit>) -> Option<(u32, u32)> {
    h.map(|h| (h.prim, h.t.to_bits()))
}

/// With the same test, every structure's closest hit is the list's: the
/// same primitive and the same `t` bits (ties to the lower id), on random
/// rays through a soup with shared edges and on a sphere scene; and the
/// watertight list agrees with the f64 reference.
#[test]
fn the_list_is_the_closest_hit_of_every_structure() {
    for scene in [soup_scene(300, 11), sphere_scene()] {
        let rays: Vec<Ray> = match scene.triangles() {
            Some(_) => random_rays(3000, 17),
            None => {
                let mut rng = Rng::new(5);
                (0..3000)
                    .map(|_| {
                        let o = Vec3::new(rng.f32() - 0.5, rng.f32() - 0.5, -4.0);
                        let d = Vec3::new(rng.f32() - 0.5, rng.f32() - 0.5, 4.0);
                        Ray::infinite(o * 2.0, d)
                    })
                    .collect()
            }
        };
        for test in scene.kind().tests() {
            let list_name = format!("list-scalar-{test}");
            let list = build_accelerator(&list_name, &scene, BuildParams::default()).unwrap();
            let mut expected = vec![None; rays.len()];
            list.trace(&rays, &mut expected);
            let hits = expected.iter().filter(|h| h.is_some()).count();
            assert!(hits > rays.len() / 10, "{list_name}: {hits} hits");
            if let (Some(tris), "wt") = (scene.triangles(), test.name()) {
                let reference = Reference::new(tris);
                let refs: Vec<_> = rays.iter().map(|r| reference.closest_hit(r)).collect();
                check_agreement(&list_name, tris, &rays, &expected, &refs, 0.01);
            }
            let names = volley_names(scene.kind(), |s| {
                one_of_each_kernel(s) && s.test() == Some(*test) && s.family() != Family::List
            });
            for name in names {
                let a = build_accelerator(&name, &scene, BuildParams::default()).unwrap();
                let mut got = vec![None; rays.len()];
                a.trace(&rays, &mut got);
                for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
                    assert_eq!(key(g), key(e), "{name}: ray {i} {:?}", rays[i]);
                }
                for r in rays.iter().take(500) {
                    assert_eq!(a.any_hit(r), list.any_hit(r), "{name}: any hit {r:?}");
                }
            }
        }
    }
}

#[test]
fn the_list_refuses_what_every_structure_refuses() {
    let bad = vec![Triangle::new(
        Vec3::ZERO,
        Vec3::X,
        Vec3::new(f32::NAN, 0.0, 0.0),
    )];
    let scene = Scene {
        name: "bad".into(),
        camera: scene::auto_camera(&volley::aabb::Aabb::new(Vec3::ZERO, Vec3::ONE)),
        geometry: Geometry::Triangles(bad),
        objects: Vec::new(),
        instances: Vec::new(),
    };
    let list = build_accelerator("list-scalar-wt", &scene, BuildParams::default());
    let bvh = build_accelerator("bvh2-sah-sign-scalar-wt", &scene, BuildParams::default());
    let (Err(a), Err(b)) = (list, bvh) else {
        panic!("a NaN vertex must not build")
    };
    assert_eq!(a.to_string(), b.to_string());
}

/// What a constructor's type is made of: the spec without what the
/// constructor reads at run time (builder, hybrid threshold, packed leaves,
/// insertion, nesting, mailbox, walk).
fn type_key(spec: &AccelSpec) -> String {
    use volley::accel::{BvhTraversal, GridTraversal};
    match spec {
        AccelSpec::Bvh(b) => {
            let shape = match b.traversal {
                BvhTraversal::Stream { lanes, .. } => {
                    return format!("bvh stream {} {} {lanes}", b.order, b.test);
                }
                BvhTraversal::Scalar => (1, 1),
                BvhTraversal::Packet { lanes, .. } => (lanes, lanes),
                BvhTraversal::LargePacket { rays, lanes, .. } => (rays, lanes),
            };
            format!("bvh {} {} {shape:?}", b.order, b.test)
        }
        AccelSpec::Wide(w) => format!("wide {} {} {} {}", w.arity, w.order, w.traversal, w.test),
        AccelSpec::Grid(g) => {
            let shape = match g.traversal {
                GridTraversal::Scalar => (1, 1),
                GridTraversal::Packet { lanes } | GridTraversal::PacketUnion { lanes } => {
                    (lanes, lanes)
                }
                GridTraversal::Coherent { rays, lanes } => (rays, lanes),
            };
            format!("grid {} {} {shape:?}", g.layout, g.test)
        }
        // One type per test: the choice and the shortcut are read at run
        // time.
        AccelSpec::Objects(o) => format!("objects {}", o.test),
        other => other.to_string(),
    }
}

/// The full matrix has 115 accelerator types of binary BVHs and grids (4
/// of them the Plücker test's), 80 of wide BVHs (each its own
/// monomorphized kernels; 8 with quantized nodes, 12 with Plücker blocks),
/// 12 kd-trees (three tests, one ray or 4, 8, 16 lanes), 4 lists, 2 scenes
/// of objects and 12 ray streams (2 orders, 3 tests, 8 or 16 lanes); a
/// default build compiles 44 of the 115, 28 of the 80 (the quantized ones
/// in the sign and the distance order, the Plücker blocks in the sign
/// order), 10 of the kd-trees (Möller–Trumbore only one ray at a time and
/// at 8 lanes), the watertight scene of objects and 6 streams (the sign
/// order with the watertight and the sphere test, the distance order with
/// the watertight test).
#[test]
fn a_default_build_compiles_93_of_the_225_accelerator_types() {
    let volley: Vec<_> = registry()
        .entries()
        .iter()
        .filter(|e| !e.spec.family().is_comparison())
        .collect();
    let types = |built_only: bool| {
        let keys = volley.iter().filter(|e| e.is_built() || !built_only);
        keys.map(|e| type_key(&e.spec))
            .collect::<HashSet<_>>()
            .len()
    };
    assert_eq!(types(false), 115 + 80 + 12 + 4 + 2 + 12);
    assert_eq!(
        types(true),
        if FULL_MATRIX {
            115 + 80 + 12 + 4 + 2 + 12
        } else {
            44 + 28 + 10 + 4 + 1 + 6
        }
    );
}
