//! Property tests (proptest) over random small scenes and random rays,
//! special values included: `±0`, huge and tiny components, axis-parallel
//! directions, origins on vertices, shared vertices and edges (vertices
//! drawn from a coarse lattice), NaN and infinite components. With each
//! triangle test, the scalar BVH and packets of every lane width (single-
//! register, hybrid, large, packed-leaf) and the grids' traversals give the
//! same hits, bit for bit; with the watertight test they also agree with
//! the f64 reference within the stated tolerances of `tests/common`.

mod common;

use common::{EDGE_EPS, check_agreement, is_watertight, spec_of};
use glam::Vec3;
use proptest::prelude::*;
use volley::accel::{
    AccelSpec, BvhTraversal, Family, PrimKind, build_accelerator, parse_accelerator,
};
use volley::bvh::BuildParams;
use volley::geometry::Triangle;
use volley::ray::{Hit, Ray};
use volley::reference::Reference;
use volley::stress::{Expect, StressCase};

/// The accelerators with the watertight test: wide trees, every lane width (4, 8, 16),
/// single-register, hybrid, large and packed-leaf packets, and the grids'
/// scalar, lane-parallel and coherent traversals on flat and nested, linear
/// and bricked grids. All agree with the reference, and bit for bit with
/// the first.
const WATERTIGHT: [&str; 13] = [
    "bvh2-sah-sign-scalar-wt",
    "bvh8-sah-dist-scalar-wt",
    "bvh16-sah-sign-scalar-wt",
    "bvh2-sah-sign-packet4-wt",
    "bvh2-sah-sign-packet8-wt",
    "bvh2-sah-sign-packet16-wt",
    "bvh2-sah-sign-packet8h2-wt",
    "bvh2-sah-sign-packet64x4-wt",
    "bvh2-sah-sign-packet256x8-wt",
    "bvh2-sah-sign-packet256x16p-wt",
    "grid-exact-linear-flat-scalar-wt",
    "grid-exact-brick-nested-packet8-wt",
    "grid-exact-brick-flat-cgt16-wt",
];

/// The same with the Möller–Trumbore test. It is not watertight, so it is
/// held to agreement with its own scalar BVH (the first), not to the
/// reference: bit for bit on the same tree, and on a grid up to a different
/// triangle or hit/miss where a hit lies within `EDGE_EPS` of an edge.
const MOLLER_TRUMBORE: [&str; 5] = [
    "bvh2-sah-sign-scalar-mt",
    "bvh2-sah-sign-packet4-mt",
    "bvh2-sah-sign-packet16-mt",
    "bvh2-sah-sign-packet256x8-mt",
    "grid-exact-brick-nested-scalar-mt",
];

/// A coordinate: mostly a lattice point k/4 in [-1, 1] (so triangles share
/// vertices and edges), else uniform.
fn coord() -> impl Strategy<Value = f32> {
    prop_oneof![
        3 => (-4i32..=4).prop_map(|k| k as f32 / 4.0),
        1 => -1.0f32..1.0,
    ]
}

fn vertex() -> impl Strategy<Value = Vec3> {
    (coord(), coord(), coord()).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn scene() -> impl Strategy<Value = Vec<Triangle>> {
    prop::collection::vec(
        (vertex(), vertex(), vertex()).prop_map(|(a, b, c)| Triangle::new(a, b, c)),
        0..24,
    )
}

/// A direction component: special values or uniform.
fn dir_component() -> impl Strategy<Value = f32> {
    prop_oneof![
        2 => Just(0.0f32),
        2 => Just(-0.0f32),
        1 => Just(1e-30f32),
        1 => Just(-1e30f32),
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        8 => -1.0f32..1.0,
    ]
}

fn origin_component() -> impl Strategy<Value = f32> {
    prop_oneof![
        1 => Just(-0.0f32),
        1 => Just(1e7f32),
        1 => Just(f32::NEG_INFINITY),
        4 => coord(),
        4 => -3.0f32..3.0,
    ]
}

/// A ray: from a random origin or from one of the scene's vertices, in a
/// random direction or at a vertex of the scene.
fn rays(tris: Vec<Triangle>) -> impl Strategy<Value = (Vec<Triangle>, Vec<Ray>)> {
    let n = tris.len().max(1);
    let one = (
        (origin_component(), origin_component(), origin_component()),
        (dir_component(), dir_component(), dir_component()),
        0..3 * n,
        0..3 * n,
        0u8..4,
    );
    prop::collection::vec(one, 1..40).prop_map(move |rs| {
        let verts: Vec<Vec3> = tris.iter().flat_map(|t| t.vertices()).collect();
        let rays = rs
            .into_iter()
            .map(|((ox, oy, oz), (dx, dy, dz), a, b, mode)| {
                let mut o = Vec3::new(ox, oy, oz);
                let mut d = Vec3::new(dx, dy, dz);
                if !verts.is_empty() {
                    match mode {
                        // From a vertex.
                        1 => o = verts[a % verts.len()],
                        // At a vertex.
                        2 => d = verts[b % verts.len()] - o,
                        // From a vertex at another.
                        3 => {
                            o = verts[a % verts.len()];
                            d = verts[b % verts.len()] - o;
                        }
                        _ => {}
                    }
                }
                Ray::infinite(o, d)
            })
            .collect();
        (tris.clone(), rays)
    })
}

/// Whether `name` traverses another structure than the first accelerator's
/// BVH: a grid, or the larger-leaf BVH of packed-leaf packets
/// (`volley::bvh::PACKED_LEAF_SIZE`). Hits it finds may differ where f32
/// cannot decide.
fn other_structure(name: &str) -> bool {
    match parse_accelerator(name, PrimKind::Triangle) {
        Ok(AccelSpec::Bvh(b)) => {
            matches!(b.traversal, BvhTraversal::LargePacket { packed: true, .. })
        }
        Ok(spec) => spec.family() == Family::Grid,
        Err(_) => false,
    }
}

fn key(h: &Option<Hit>) -> Option<(u32, u32)> {
    h.map(|h| (h.prim, h.t.to_bits()))
}

/// The largest share of the watertight rows' rays, over all cases of a
/// run, that may need an excuse (see `check_agreement`). A case of one or
/// two rays aimed at a shared edge may need it for all of them, so the cap
/// is on the run's total. Three runs of 400 cases measured 10.2%, 11.2% and
/// 10.5%: most rays are aimed at the lattice's vertices.
const MAX_EXCUSED_SHARE: f64 = 0.2;

#[test]
fn scalar_packet_and_grid_agree_with_each_other_and_the_reference() {
    // The saved cases are read (and new failures written) by path, as
    // proptest cannot find a source root for an integration test.
    // `PROPTEST_CASES` searches longer (README).
    let config = ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(96),
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::Direct(
                "tests/properties.proptest-regressions",
            ),
        )),
        ..ProptestConfig::default()
    };
    // (excused, checked) over the watertight rows of every case.
    let totals = std::cell::Cell::new((0usize, 0usize));
    let mut runner = proptest::test_runner::TestRunner::new(config);
    let result = runner.run(&scene().prop_flat_map(rays), |(tris, rays)| {
        let mut case = StressCase::new("property", tris.clone());
        for r in &rays {
            case.push(*r, Expect::Any);
        }
        let scene = case.scene();
        let reference = Reference::new(&tris);
        let refs: Vec<_> = rays.iter().map(|r| reference.closest_hit(r)).collect();
        // Rays whose origin or direction has huge components leave the
        // range the stated tolerances are argued for; they must agree
        // between accelerators, not with the reference.
        let tame: Vec<usize> = (0..rays.len())
            .filter(|&i| {
                rays[i].origin.abs().max_element() < 1e6
                    && rays[i].dir.abs().max_element() < 1e6
                    && rays[i].dir.abs().max_element() > 1e-6
            })
            .collect();
        for accels in [&WATERTIGHT[..], &MOLLER_TRUMBORE[..]] {
            let mut all = Vec::new();
            for &name in accels {
                let a = build_accelerator(name, &scene, BuildParams::default()).unwrap();
                let mut hits = vec![None; rays.len()];
                a.trace(&rays, &mut hits);
                for (r, h) in rays.iter().zip(&hits) {
                    if r.validate().is_err() {
                        prop_assert!(h.is_none(), "{name}: invalid ray {r:?} hit {h:?}");
                    }
                    if let Some(h) = h {
                        prop_assert!(
                            h.t.is_finite() && h.u.is_finite() && h.v.is_finite(),
                            "{name}: {h:?}"
                        );
                        prop_assert!(
                            !tris[h.prim as usize].is_degenerate(),
                            "{name}: degenerate hit"
                        );
                    }
                }
                let pick_rays: Vec<Ray> = tame.iter().map(|&i| rays[i]).collect();
                let pick_hits: Vec<_> = tame.iter().map(|&i| hits[i]).collect();
                let pick_refs: Vec<_> = tame.iter().map(|&i| refs[i]).collect();
                if is_watertight(name) {
                    // No cap within one case: these rays are aimed at the
                    // lattice's shared edges and vertices, and a set of two such
                    // rays may need the excuse for both (seen in 1,500 cases).
                    // Each excuse is itself bounded (within EDGE_EPS plus the
                    // watertight bound of an edge, or at the origin), and the
                    // run's total is capped by MAX_EXCUSED_SHARE.
                    let excused =
                        check_agreement(name, &tris, &pick_rays, &pick_hits, &pick_refs, 1.0);
                    let (e, n) = totals.get();
                    totals.set((e + excused, n + pick_rays.len()));
                }
                all.push(hits);
            }
            for (name, hits) in accels.iter().zip(&all).skip(1) {
                for (i, (a, b)) in all[0].iter().zip(hits).enumerate() {
                    // The grid's insertion pad covers rays starting within about
                    // 5000 cells of the grid (src/grid/mod.rs); a ray from 10⁷
                    // away can lose a hit exactly on a vertex there.
                    let far = rays[i].origin.abs().max_element() > 1e3;
                    if spec_of(name).family() == Family::Grid && far {
                        continue;
                    }
                    // Outside the tame range, the f32 test can round a near miss
                    // onto an edge (a barycentric exactly 0): a BVH's box test may
                    // then cull it while the grid, which tests a cell's triangles
                    // without their boxes, or the packed-leaf BVH, whose larger
                    // leaves have larger boxes, takes it (found with d = (-1e30,
                    // 0, 1e-30) along an edge; the f64 reference misses it too).
                    // The third barycentric is not stored: `1 − u − v` from the
                    // rounded u and v is zero only to within their ulps (found
                    // with u = 0.6666667, v = 0.33333334).
                    // Möller–Trumbore rounds near misses onto edges at any
                    // scale, and its three barycentrics are not computed as one
                    // partition of unity: there `EDGE_EPS` of `tests/common`
                    // counts as the edge (found: a ray 10⁻³⁰ above the plane of
                    // a triangle's edge, which the BVH's box culls and the grid
                    // hits with 1 − u − v = 3.5e-7).
                    let mt = spec_of(name).test() == Some(volley::accel::Test::MollerTrumbore);
                    let edge = if mt {
                        EDGE_EPS
                    } else {
                        2.0 * f32::EPSILON as f64
                    };
                    let on_edge = |h: &Option<Hit>| {
                        h.is_some_and(|h| {
                            let (u, v) = (h.u as f64, h.v as f64);
                            u.min(v).min(1.0 - u - v) <= edge
                        })
                    };
                    // Only a different triangle or hit/miss is excused: two
                    // hits on one triangle must have the same t bits.
                    let rounds = !tame.contains(&i) || mt;
                    let other_prim = a.map(|h| h.prim) != b.map(|h| h.prim);
                    if other_structure(name) && rounds && other_prim && (on_edge(a) || on_edge(b)) {
                        continue;
                    }
                    prop_assert_eq!(
                        key(a),
                        key(b),
                        "{} vs {}: ray {} {:?}: {:?} vs {:?}",
                        accels[0],
                        name,
                        i,
                        rays[i],
                        a,
                        b
                    );
                }
            }
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    let (excused, checked) = totals.get();
    assert!(
        excused as f64 <= MAX_EXCUSED_SHARE * checked as f64,
        "{excused} of {checked} watertight hits needed an excuse"
    );
}

/// The case a fresh-clone run found: the origin on a vertex of triangle 3,
/// d = (-1e30, 0, 1e-30) running along an edge of triangle 9 at z = 0.75.
/// The f32 watertight test rounds the near miss of triangle 9 onto its edge
/// (w = 0); the BVH's box test culls it and gives the reference's hit, the
/// grid (no per-triangle box) and the packed-leaf BVH (larger leaf boxes)
/// may take the edge hit.
#[test]
fn huge_direction_along_an_edge() {
    const TRIS: [[[f32; 3]; 3]; 11] = [
        [
            [0.7893665, -0.12074623, -1.0],
            [-0.75, 0.8725828, 0.7750252],
            [0.25, 0.0, 0.75],
        ],
        [
            [0.75, -0.64741606, 0.0],
            [0.0, 0.0, 1.0],
            [-0.75, -0.058093227, 0.25],
        ],
        [
            [-0.5, 0.5, 0.25],
            [0.75, -1.0, -0.5],
            [-0.34697303, 0.75, -0.33269152],
        ],
        [
            [0.75, -0.25, 0.9681473],
            [1.0, 0.25, 0.75],
            [-0.5, -0.5, 1.0],
        ],
        [
            [-0.5, 0.6383236, 0.5],
            [0.0, -0.25, -0.25],
            [-1.0, -0.67176634, -0.17838039],
        ],
        [
            [-0.57925606, -0.7935585, 1.0],
            [1.0, 0.75, 0.0],
            [0.25, 1.0, -0.25],
        ],
        [
            [1.0, -0.08574529, 0.75],
            [-1.0, -0.75, 0.10072448],
            [0.9124334, 0.42060736, -0.25],
        ],
        [
            [0.5, 0.75, -0.25],
            [0.11864378, -0.25, -0.25],
            [0.75, -0.25, -0.75],
        ],
        [
            [-0.16358376, -0.9686369, -0.5],
            [-0.25, 0.75, -0.25],
            [-0.75, 0.11119382, 0.25],
        ],
        [
            [-0.25, 0.0, -0.5],
            [0.5, 1.0, 0.75],
            [0.5, -0.44698876, 0.75],
        ],
        [
            [0.0, 0.75, 0.35694373],
            [0.15669774, 0.94240695, -0.5],
            [0.28213778, -0.5, -0.80664974],
        ],
    ];
    let tris: Vec<Triangle> = TRIS
        .iter()
        .map(|t| Triangle::new(t[0].into(), t[1].into(), t[2].into()))
        .collect();
    let ray = Ray::infinite(Vec3::new(1.0, 0.25, 0.75), Vec3::new(-1e30, 0.0, 1e-30));
    let want = Reference::new(&tris).closest_hit(&ray).map(|h| h.prim);
    let scene = StressCase::new("edge", tris.clone()).scene();
    for name in WATERTIGHT {
        let a = build_accelerator(name, &scene, BuildParams::default()).unwrap();
        let mut hits = vec![None; 1];
        a.trace(&[ray], &mut hits);
        let h = hits[0].expect("the ray crosses triangle 0");
        let on_edge = h.u == 0.0 || h.v == 0.0 || 1.0 - h.u - h.v == 0.0;
        if !other_structure(name) {
            assert_eq!(Some(h.prim), want, "{name}");
        } else {
            assert!(Some(h.prim) == want || on_edge, "{name}: {h:?}");
        }
    }
}
