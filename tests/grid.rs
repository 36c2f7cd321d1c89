//! Uniform and nested grids: build invariants against brute force, and every
//! variant (insertion × layout × flat/nested, and the mailbox) against the
//! f64 reference and against the BVH with the same intersector.
//!
//! Against the BVH the grid must agree exactly: both return the smallest
//! `(t, id)` over all primitives the ray hits, computed by the same
//! intersector from the same ray and triangle, so the same primitive and the
//! same `t`, bit for bit. A grid that skipped a cell it should have visited,
//! or lost an object at a cell boundary, shows up here as a different hit.
//!
//! What the grid's choices cost and gain is measured by
//! `cargo bench --bench grid_ablation`, not here.

mod common;

use common::*;
use glam::{DVec3, Vec3};
use volley::aabb::Aabb;
use volley::accel::{Accelerator, Family, PrimKind, build_accelerator, parse_accelerator};
use volley::bvh::{BuildParams, Bvh, SignOrdered};
use volley::geometry::{
    GeometryError, Intersector, MollerTrumbore, Primitive, Sphere, SphereIntersector, Triangle,
    Watertight,
};
use volley::grid::{
    Bricked, CellLayout, CellOverlap, FillStrategy, Grid, GridAccelerator, GridCounters,
    GridHeader, GridParams, Insertion, Linear,
};
use volley::protocol;
use volley::ray::{Hit, Ray};
use volley::reference::{RefHit, Reference};
use volley::scene::{self, Scene, icosphere};

// ---------------------------------------------------------------------------
// Variants

/// One built variant, as an accelerator, with its label.
struct Variant {
    label: String,
    accel: Box<dyn Accelerator>,
}

fn build_checked<P: CellOverlap, I: Intersector<P>, L: CellLayout>(
    prims: &[P],
    params: GridParams,
    mailbox: bool,
) -> GridAccelerator<P, I, L> {
    let a = GridAccelerator::<P, I, L>::build(prims, params, mailbox).unwrap();
    a.grid
        .check_invariants()
        .unwrap_or_else(|e| panic!("{}: {e}", a.name()));
    a
}

/// Every insertion × layout × nesting variant over `prims`, checked.
fn variants<P: CellOverlap, I: Intersector<P>>(prims: &[P], mailbox: bool) -> Vec<Variant> {
    let mut out = Vec::new();
    for insertion in Insertion::ALL {
        for nested in [false, true] {
            let params = GridParams::new(insertion, nested);
            let lin = build_checked::<P, I, Linear>(prims, params, mailbox);
            let brick = build_checked::<P, I, Bricked>(prims, params, mailbox);
            for a in [
                Box::new(lin) as Box<dyn Accelerator>,
                Box::new(brick) as Box<dyn Accelerator>,
            ] {
                out.push(Variant {
                    label: a.name().to_string(),
                    accel: a,
                });
            }
        }
    }
    let two_level = build_checked::<P, I, Bricked>(prims, GridParams::two_level(), mailbox);
    out.push(Variant {
        label: format!("two-level {}", two_level.name()),
        accel: Box::new(two_level),
    });
    out
}

fn closest(accel: &dyn Accelerator, rays: &[Ray]) -> Vec<Option<Hit>> {
    let mut hits = vec![None; rays.len()];
    accel.trace(rays, &mut hits);
    hits
}

/// The grid's hits must equal the BVH's bit for bit (same intersector),
/// with one excuse: the grid reports a closer hit on a primitive whose
/// bounding box the ray misses (within the BVH's closest `t`). The f32
/// intersectors round vertices relative to the ray origin, so a ray passing
/// a few ulps outside a triangle's box can still "hit" it near an edge; the
/// BVH never tests such a triangle (its boxes cull it), the grid does (its
/// cells are padded). That is the intersector's rounding, not a traversal
/// error, and it is rare (a ray must run exactly along a box face, as the
/// boundary rays do by construction). Returns the number of excused rays, at
/// most `cap` of them.
fn assert_same_as_bvh<P: Primitive>(
    what: &str,
    prims: &[P],
    rays: &[Ray],
    grid: &[Option<Hit>],
    bvh: &[Option<Hit>],
    cap: f64,
) -> usize {
    let mut excused = 0;
    for (i, ((r, g), b)) in rays.iter().zip(grid).zip(bvh).enumerate() {
        let same = match (g, b) {
            (None, None) => true,
            (Some(g), Some(b)) => g.prim == b.prim && g.t.to_bits() == b.t.to_bits(),
            _ => false,
        };
        if same {
            continue;
        }
        let outside_box = g.is_some_and(|g| {
            let closer = b.is_none_or(|b| g.closer_than(&b));
            let bvh_t = b.map_or(r.tmax, |b| b.t);
            closer
                && prims[g.prim as usize]
                    .bounds()
                    .intersect(r, bvh_t)
                    .is_none()
        });
        assert!(outside_box, "{what}: ray {i} {r:?}: grid {g:?}, BVH {b:?}");
        excused += 1;
    }
    assert!(
        excused as f64 <= cap * rays.len() as f64,
        "{what}: {excused} of {} rays hit outside their primitive's box",
        rays.len()
    );
    excused
}

// ---------------------------------------------------------------------------
// Ray sets

/// Axis-parallel rays from outside the box, every combination of ±0 in the
/// other components.
fn scene_axis_rays(b: &Aabb, n: usize, seed: u64) -> Vec<Ray> {
    let e = b.max - b.min;
    axis_rays(n, seed)
        .into_iter()
        .map(|r| Ray::infinite(b.min + r.origin * e, r.dir))
        .collect()
}

/// The coordinate of cell plane `i` on axis `a`, as the build computes it.
fn plane(h: &GridHeader, a: usize, i: u32) -> f32 {
    if i >= h.res[a] {
        h.bounds.max[a]
    } else {
        h.bounds.min[a] + i as f32 * h.cell_size[a]
    }
}

fn zero(rng: &mut Rng) -> f32 {
    if rng.next_u32() & 1 == 0 { 0.0 } else { -0.0 }
}

/// Rays that stress cell boundaries of the root grid `h`:
/// - along cell edges (two coordinates on cell planes, axis-parallel,
///   ±0 in the other components), from outside and from inside;
/// - inside one cell plane (that component ±0), any direction in the plane;
/// - through lattice points (origin on a cell corner, direction a small
///   integer multiple of the cell size per axis);
/// - inside a face of the grid box (coordinate exactly `min` or `max`).
fn boundary_rays(h: &GridHeader, n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = Rng::new(seed);
    let b = h.bounds;
    let e = b.max - b.min;
    let mut rays = Vec::with_capacity(n);
    for k in 0..n {
        let a = k % 3;
        let (u, w) = ((a + 1) % 3, (a + 2) % 3);
        let lattice = |rng: &mut Rng, ax: usize| plane(h, ax, rng.next_u32() % (h.res[ax] + 1));
        let mut o = [0.0f32; 3];
        let mut d = [0.0f32; 3];
        match (k / 3) % 5 {
            0 | 1 => {
                // Along a cell edge.
                o[u] = lattice(&mut rng, u);
                o[w] = lattice(&mut rng, w);
                let neg = rng.next_u32() & 1 == 1;
                o[a] = if (k / 3) % 5 == 0 {
                    if neg {
                        b.max[a] + e[a]
                    } else {
                        b.min[a] - e[a]
                    }
                } else {
                    b.min[a] + e[a] * rng.f32()
                };
                d[a] = if neg { -1.0 } else { 1.0 };
                d[u] = zero(&mut rng);
                d[w] = zero(&mut rng);
            }
            2 => {
                // Inside a cell plane of axis a.
                o[a] = lattice(&mut rng, a);
                o[u] = b.min[u] + e[u] * rng.range(-0.2, 1.2);
                o[w] = b.min[w] + e[w] * rng.range(-0.2, 1.2);
                let dir = rng.unit_vector();
                d[a] = zero(&mut rng);
                d[u] = dir.x;
                d[w] = dir.y;
            }
            3 => {
                // Through lattice points.
                for ax in 0..3 {
                    o[ax] = lattice(&mut rng, ax);
                    let m = (rng.next_u32() % 5) as f32 - 2.0;
                    d[ax] = m * h.cell_size[ax];
                }
                if d == [0.0; 3] {
                    d[a] = h.cell_size[a];
                }
                // Start a few steps back so the ray enters from outside too.
                let back = (rng.next_u32() % 3) as f32 * 40.0;
                for ax in 0..3 {
                    o[ax] -= back * d[ax];
                }
            }
            _ => {
                // Inside a face of the grid box.
                o[a] = if rng.next_u32() & 1 == 0 {
                    b.min[a]
                } else {
                    b.max[a]
                };
                o[u] = b.min[u] + e[u] * rng.range(-0.5, 1.5);
                o[w] = b.min[w] + e[w] * rng.range(-0.5, 1.5);
                let dir = rng.unit_vector();
                d[a] = zero(&mut rng);
                d[u] = dir.x;
                d[w] = dir.y;
            }
        }
        let d = Vec3::from(d);
        if d != Vec3::ZERO {
            rays.push(Ray::infinite(Vec3::from(o), d));
        }
    }
    rays
}

/// A named ray set with its reference hits.
type RaySet = (&'static str, Vec<Ray>, Vec<Option<RefHit>>);

/// The ray sets for a scene: camera (160 × 90, as tests/agreement.rs)
/// plus one diffuse bounce per hit, rays starting inside, axis-parallel
/// rays, rays along cell boundaries of the root grid.
fn ray_sets(
    scene: &Scene,
    root: &GridHeader,
    refs: impl Fn(&[Ray]) -> Vec<Option<RefHit>>,
) -> Vec<(&'static str, Vec<Ray>)> {
    let b = scene.bounds();
    let primary = scene.camera.basis(160, 90).rays();
    let primary_refs = refs(&primary);
    let bounce = protocol::bounce_rays(scene, &primary, &primary_refs);
    vec![
        ("camera", primary),
        ("bounce", bounce),
        ("inside", inside_rays(&b, 2000, 11)),
        ("axis", scene_axis_rays(&b, 600, 12)),
        ("boundary", boundary_rays(root, 1500, 13)),
    ]
}

fn root_header(prims: &[Triangle]) -> GridHeader {
    Grid::<Triangle, Watertight, Linear>::build(prims, GridParams::default())
        .unwrap()
        .grids[0]
}

/// Every variant with intersector `I` against the BVH (exactly) and, for
/// each ray set, against the reference (within the documented tolerances).
///
/// `flat_stride`: flat grids are traced on every `flat_stride`-th ray only.
/// On the stadium the whole knot lies in a handful of root cells of tens of
/// thousands of triangles each (the teapot-in-a-stadium problem, the very
/// reason for nested grids), so a flat grid tests ~65,000 triangles per ray.
fn check_triangle_variants<I: Intersector<Triangle>>(
    scene_name: &str,
    tris: &[Triangle],
    sets: &[RaySet],
    against_reference: bool,
    flat_stride: usize,
) -> usize {
    let mut excused = 0;
    let bvh = Bvh::<Triangle, I>::build(tris, BuildParams::default()).unwrap();
    let bvh_hits: Vec<Vec<Option<Hit>>> = sets
        .iter()
        .map(|(_, rays, _)| {
            rays.iter()
                .map(|r| bvh.closest_hit::<SignOrdered>(r))
                .collect()
        })
        .collect();
    for v in variants::<Triangle, I>(tris, false) {
        let stride = if v.label.contains("-flat-") {
            flat_stride
        } else {
            1
        };
        for ((set, rays, refs), bvh_hits) in sets.iter().zip(&bvh_hits) {
            let what = format!("{scene_name} {set} {}", v.label);
            let rays: Vec<Ray> = rays.iter().step_by(stride).copied().collect();
            let refs: Vec<_> = refs.iter().step_by(stride).copied().collect();
            let bvh_hits: Vec<_> = bvh_hits.iter().step_by(stride).copied().collect();
            let (rays, refs, bvh_hits) = (&rays, &refs, &bvh_hits);
            let hits = closest(v.accel.as_ref(), rays);
            let cap = if *set == "boundary" { 1e-2 } else { 1e-3 };
            excused += assert_same_as_bvh(&what, tris, rays, &hits, bvh_hits, cap);
            if against_reference {
                // Boundary rays run along shared edges by construction: most
                // disagreements there are edge cases of the triangle tests,
                // which the BVH comparison above already pins down exactly.
                let share = if *set == "boundary" { 1.0 } else { 5e-4 };
                check_agreement(&what, tris, rays, &hits, refs, share);
            }
        }
    }
    excused
}

fn check_triangle_scene(scene: &Scene) {
    let tris = scene.triangles().unwrap();
    let reference = Reference::new(tris);
    let root = root_header(tris);
    let sets: Vec<_> = ray_sets(scene, &root, |r| reference_hits(&reference, r))
        .into_iter()
        .map(|(n, rays)| {
            let refs = reference_hits(&reference, &rays);
            (n, rays, refs)
        })
        .collect();
    let hits = sets[0].2.iter().filter(|h| h.is_some()).count();
    assert!(
        hits > sets[0].1.len() / 10,
        "{}: the camera sees the scene",
        scene.name
    );
    let flat_stride = if scene.name == "stadium" { 16 } else { 1 };
    let wt = check_triangle_variants::<Watertight>(&scene.name, tris, &sets, true, flat_stride);
    // Möller–Trumbore against its own BVH; the reference check of MT is
    // tests/agreement.rs's business.
    let mt =
        check_triangle_variants::<MollerTrumbore>(&scene.name, tris, &sets, false, flat_stride);
    eprintln!(
        "{}: {} rays in {} sets, every grid variant agrees with the BVH \
         (hits outside the primitive's box: {wt} wt, {mt} mt, over all variants)",
        scene.name,
        sets.iter().map(|s| s.1.len()).sum::<usize>(),
        sets.len()
    );
}

// ---------------------------------------------------------------------------
// Agreement

#[test]
fn procedural_scenes_every_variant_agrees_with_reference_and_bvh() {
    for name in ["flake", "stadium", "soup"] {
        check_triangle_scene(&scene::load_scene(name).unwrap());
    }
}

#[test]
fn protocol_meshes_every_variant_agrees_with_reference_and_bvh() {
    for name in ["bunny", "kitchen", "cornell", "teapot", "ogre"] {
        match scene::load_scene(name) {
            Ok(s) => check_triangle_scene(&s),
            Err(e) => eprintln!("skipped {name}: {e}"),
        }
    }
}

#[test]
fn sphere_flake_every_variant_agrees_with_reference_and_bvh() {
    let scene = scene::load_scene("flake-spheres").unwrap();
    let spheres: &[Sphere] = scene.spheres().unwrap();
    let reference = Reference::new(spheres);
    let root = Grid::<Sphere, SphereIntersector, Linear>::build(spheres, GridParams::default())
        .unwrap()
        .grids[0];
    let b = scene.bounds();
    let mut rays = scene.camera.basis(160, 90).rays();
    rays.extend(inside_rays(&b, 2000, 21));
    rays.extend(scene_axis_rays(&b, 600, 22));
    rays.extend(boundary_rays(&root, 1500, 23));
    let refs: Vec<_> = rays.iter().map(|r| reference.closest_hit(r)).collect();
    let bvh = Bvh::<Sphere, SphereIntersector>::build(spheres, BuildParams::default()).unwrap();
    let bvh_hits: Vec<_> = rays
        .iter()
        .map(|r| bvh.closest_hit::<SignOrdered>(r))
        .collect();
    let mut nested_grids = 0;
    let mut all = variants::<Sphere, SphereIntersector>(spheres, false);
    // The flake's cells hold at most 16 spheres: force nesting with K = 4.
    for insertion in Insertion::ALL {
        let params = GridParams {
            max_cell_objects: 4,
            ..GridParams::new(insertion, true)
        };
        let a = build_checked::<Sphere, SphereIntersector, Bricked>(spheres, params, false);
        all.push(Variant {
            label: format!("{} K=4", a.name()),
            accel: Box::new(a),
        });
    }
    for v in all {
        let hits = closest(v.accel.as_ref(), &rays);
        assert_same_as_bvh(&v.label, spheres, &rays, &hits, &bvh_hits, 1e-3);
        let mut grazing = 0;
        for (i, (h, rf)) in hits.iter().zip(&refs).enumerate() {
            match (h, rf) {
                (Some(h), Some(rf)) => {
                    let err = (h.t as f64 - rf.t).abs() / rf.t.max(1.0);
                    assert!(err <= T_TOL, "{}: ray {i}: t error {err:e}", v.label);
                }
                (None, None) => {}
                _ => grazing += 1,
            }
        }
        assert!(
            grazing * 1000 <= rays.len(),
            "{}: {grazing} grazing",
            v.label
        );
        let stats = v.accel.stats();
        let nested: usize = stats
            .iter()
            .find(|(k, _)| *k == "nested grids")
            .unwrap()
            .1
            .parse()
            .unwrap();
        nested_grids += nested;
    }
    assert!(nested_grids > 0, "K = 4 nests the flake");
}

#[test]
fn mailbox_and_any_hit_agree_with_closest_hit() {
    let scene = scene::load_scene("flake").unwrap();
    let tris = scene.triangles().unwrap();
    let root = root_header(tris);
    let b = scene.bounds();
    let mut rays = scene.camera.basis(80, 45).rays();
    rays.extend(inside_rays(&b, 1000, 31));
    rays.extend(boundary_rays(&root, 600, 32));
    // Short rays too, so any-hit sees both outcomes.
    rays.extend(
        inside_rays(&b, 1000, 33)
            .into_iter()
            .map(|r| Ray::new(r.origin, r.dir, 0.0, 0.05)),
    );
    let plain = variants::<Triangle, Watertight>(tris, false);
    let mboxed = variants::<Triangle, Watertight>(tris, true);
    for (p, m) in plain.iter().zip(&mboxed) {
        assert_eq!(format!("{}-mbox", p.label), m.label);
        let hp = closest(p.accel.as_ref(), &rays);
        let hm = closest(m.accel.as_ref(), &rays);
        // The mailbox changes nothing at all.
        assert_eq!(hm, hp, "{}", m.label);
        for (i, (r, h)) in rays.iter().zip(&hp).enumerate() {
            assert_eq!(p.accel.any_hit(r), h.is_some(), "{} ray {i}", p.label);
            assert_eq!(m.accel.any_hit(r), h.is_some(), "{} ray {i}", m.label);
            assert_eq!(p.accel.closest_hit(r), *h, "{} ray {i}", p.label);
        }
    }
}

#[test]
fn mailbox_tests_each_object_at_most_once() {
    // Long triangles spanning many cells: without the mailbox they are
    // tested in every cell a ray crosses.
    let mut tris = soup(500, 0.01, 41);
    tris.push(Triangle::new(
        Vec3::new(0.0, 0.5, 0.0),
        Vec3::new(1.0, 0.5, 0.0),
        Vec3::new(1.0, 0.51, 1.0),
    ));
    let g = Grid::<Triangle, Watertight, Linear>::build(&tris, GridParams::default()).unwrap();
    let rays = random_rays(2000, 42);
    let (mut plain, mut mbox) = (GridCounters::default(), GridCounters::default());
    for r in &rays {
        let a = g.closest_hit_counted(r, false, &mut plain);
        let b = g.closest_hit_counted(r, true, &mut mbox);
        assert_eq!(a, b);
    }
    assert!(mbox.prims < plain.prims, "{mbox:?} vs {plain:?}");
    assert_eq!(mbox.cells, plain.cells);
}

// ---------------------------------------------------------------------------
// Build invariants

/// Small scenes with the builders' corner cases.
fn small_triangle_scenes() -> Vec<(&'static str, Vec<Triangle>)> {
    let t = Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y);
    vec![
        ("one", vec![t]),
        ("identical", vec![t; 37]),
        ("flat", flat_grid(12)),
        ("soup", soup(1500, 0.05, 1)),
        ("sphere", icosphere(Vec3::new(0.3, -0.2, 0.1), 0.7, 3)),
        (
            "one big and many small",
            std::iter::once(Triangle::new(
                Vec3::splat(-100.0),
                Vec3::new(100.0, -100.0, 0.0),
                Vec3::splat(100.0),
            ))
            .chain(soup(300, 0.001, 2))
            .collect(),
        ),
        (
            "degenerate",
            vec![
                Triangle::new(Vec3::ZERO, Vec3::ZERO, Vec3::ZERO),
                Triangle::new(Vec3::ZERO, Vec3::X, Vec3::X * 2.0),
                t,
            ],
        ),
    ]
}

fn small_params() -> Vec<GridParams> {
    let mut out = Vec::new();
    for insertion in Insertion::ALL {
        out.push(GridParams::new(insertion, false));
        out.push(GridParams::new(insertion, true));
        // Force deep nesting on small scenes.
        out.push(GridParams {
            max_cell_objects: 4,
            max_nested_depth: 3,
            ..GridParams::new(insertion, true)
        });
    }
    out.push(GridParams::two_level());
    out
}

fn check_brute_force<P: CellOverlap, I: Intersector<P>, L: CellLayout>(
    what: &str,
    prims: &[P],
    params: GridParams,
) {
    let g = Grid::<P, I, L>::build(prims, params).unwrap();
    let label = format!("{what} {} {} {params:?}", L::NAME, params.insertion.name());
    g.check_invariants()
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    g.check_cells_brute_force()
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    let naive = Grid::<P, I, L>::build_naive_for_ablation(prims, params).unwrap();
    assert_eq!(naive.grids, g.grids, "{label}: naive headers");
    assert_eq!(naive.offsets, g.offsets, "{label}: naive offsets");
    assert_eq!(naive.items, g.items, "{label}: naive items");
    let literal =
        Grid::<P, I, L>::build_with_fill(prims, params, FillStrategy::TwoPassRecompute).unwrap();
    assert_eq!(literal.grids, g.grids, "{label}: recompute headers");
    assert_eq!(literal.offsets, g.offsets, "{label}: recompute offsets");
    assert_eq!(literal.items, g.items, "{label}: recompute items");
}

#[test]
fn cells_hold_exactly_the_overlapping_objects_and_naive_build_is_identical() {
    for (name, tris) in small_triangle_scenes() {
        for params in small_params() {
            check_brute_force::<_, Watertight, Linear>(name, &tris, params);
            check_brute_force::<_, Watertight, Bricked>(name, &tris, params);
        }
    }
    let spheres: Vec<Sphere> = scene::sphere_flake(2);
    for params in small_params() {
        check_brute_force::<_, SphereIntersector, Linear>("flake-2", &spheres, params);
        check_brute_force::<_, SphereIntersector, Bricked>("flake-2", &spheres, params);
    }
}

/// An independent overlap oracle: clip the triangle against the box's six
/// planes in f64 (Sutherland–Hodgman); it overlaps iff something is left.
fn clip_overlaps(t: &Triangle, b: &Aabb) -> bool {
    let mut poly: Vec<DVec3> = t.vertices().iter().map(|v| v.as_dvec3()).collect();
    for a in 0..3 {
        for (bound, keep_above) in [(b.min[a] as f64, true), (b.max[a] as f64, false)] {
            let inside = |p: &DVec3| {
                if keep_above {
                    p[a] >= bound
                } else {
                    p[a] <= bound
                }
            };
            let mut out = Vec::new();
            for i in 0..poly.len() {
                let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
                match (inside(&p), inside(&q)) {
                    (true, true) => out.push(q),
                    (true, false) | (false, true) => {
                        let s = (bound - p[a]) / (q[a] - p[a]);
                        let mut x = p + (q - p) * s;
                        x[a] = bound;
                        out.push(x);
                        if inside(&q) {
                            out.push(q);
                        }
                    }
                    (false, false) => {}
                }
            }
            poly = out;
            if poly.is_empty() {
                return false;
            }
        }
    }
    true
}

#[test]
fn exact_insertion_matches_an_independent_clipping_oracle() {
    for (name, tris) in [
        ("soup", soup(800, 0.08, 3)),
        ("sphere", icosphere(Vec3::ZERO, 1.0, 2)),
    ] {
        for nested in [false, true] {
            let exact = Grid::<Triangle, Watertight, Bricked>::build(
                &tris,
                GridParams::new(Insertion::Exact, nested),
            )
            .unwrap();
            let bbox = Grid::<Triangle, Watertight, Bricked>::build(
                &tris,
                GridParams::new(Insertion::BoundingBox, nested),
            )
            .unwrap();
            let h = exact.grids[0];
            let mut cells = 0;
            let (mut exact_refs, mut bbox_refs) = (0, 0);
            volley::grid::for_each_cell(h.res, |c| {
                if exact.cell_child(0, c).is_some() || bbox.cell_child(0, c).is_some() {
                    return;
                }
                cells += 1;
                let cell = exact.cell_box(0, c);
                let padded = exact.insertion_box(0, c);
                let got = exact.cell_items(0, c);
                let got_bbox = bbox.cell_items(0, c);
                exact_refs += got.len();
                bbox_refs += got_bbox.len();
                for (id, t) in tris.iter().enumerate() {
                    let id = id as u32;
                    if clip_overlaps(t, &cell) {
                        assert!(got.contains(&id), "{name}: cell {c:?} lost {id}");
                    }
                    if got.contains(&id) {
                        assert!(
                            clip_overlaps(t, &padded),
                            "{name}: cell {c:?} holds {id}, which misses its padded box"
                        );
                        assert!(got_bbox.contains(&id), "{name}: exact ⊄ bbox");
                    }
                }
            });
            assert!(cells > 0);
            assert!(
                exact_refs < bbox_refs,
                "{name}: {exact_refs} vs {bbox_refs}"
            );
        }
    }
}

#[test]
fn sphere_insertion_is_exact() {
    let spheres = scene::sphere_flake(2);
    let g =
        Grid::<Sphere, SphereIntersector, Linear>::build(&spheres, GridParams::default()).unwrap();
    let h = g.grids[0];
    volley::grid::for_each_cell(h.res, |c| {
        let cell = g.cell_box(0, c);
        let got = g.cell_items(0, c);
        for (id, s) in spheres.iter().enumerate() {
            // Distance from the centre to the box, in f64.
            let p = s.center.as_dvec3();
            let q = p.clamp(cell.min.as_dvec3(), cell.max.as_dvec3());
            if (p - q).length() < s.radius as f64 * (1.0 - 1e-9) {
                assert!(got.contains(&(id as u32)), "cell {c:?} lost sphere {id}");
            }
        }
    });
}

/// Kalojanov et al.'s two-level grid: one level of leaf grids, one in every
/// top cell of more than one object that it separates, each of the
/// resolution its own object count gives at the leaf density; cells of one
/// object stay single.
#[test]
fn two_level_grids_refine_every_shared_top_cell_at_its_own_density() {
    let mut tris = icosphere(Vec3::splat(0.5), 0.01, 4);
    tris.extend(soup(300, 0.02, 5));
    let p = GridParams::two_level();
    let g = Grid::<Triangle, Watertight, Bricked>::build(&tris, p).unwrap();
    g.check_invariants().unwrap();
    g.check_cells_brute_force().unwrap();
    let root = g.grids[0];
    let top = volley::grid::build::resolution(
        root.bounds.max - root.bounds.min,
        tris.len(),
        p.lambda,
        p.max_resolution,
    );
    assert_eq!(root.res, top);
    assert!(g.grids.len() > 10, "{} grids", g.grids.len());
    let mut singles = 0;
    volley::grid::for_each_cell(root.res, |c| match g.cell_child(0, c) {
        Some(child) => {
            let h = g.grids[child];
            assert_eq!(h.depth, 1);
            let n = (0..h.res[0] * h.res[1] * h.res[2])
                .map(|k| {
                    [
                        k % h.res[0],
                        k / h.res[0] % h.res[1],
                        k / (h.res[0] * h.res[1]),
                    ]
                })
                .flat_map(|cc| g.cell_items(child, cc).to_vec())
                .collect::<std::collections::HashSet<u32>>()
                .len();
            let want = volley::grid::build::resolution(
                h.bounds.max - h.bounds.min,
                n,
                volley::grid::TWO_LEVEL_LEAF_LAMBDA,
                p.max_resolution,
            );
            assert_eq!(h.res, want, "cell {c:?}: {n} objects");
        }
        None => singles += (g.cell_items(0, c).len() <= 1) as usize,
    });
    assert!(singles > 0);
}

#[test]
fn nested_grids_cover_their_cells_and_respect_k_and_depth() {
    // A dense cluster in a sparse scene: nesting must happen.
    let mut tris = icosphere(Vec3::splat(0.5), 0.01, 4); // 5120 tiny triangles
    tris.extend(soup(200, 0.02, 5));
    for params in small_params().into_iter().filter(|p| p.nested) {
        let g = Grid::<Triangle, Watertight, Bricked>::build(&tris, params).unwrap();
        g.check_invariants().unwrap();
        g.check_cells_brute_force().unwrap();
        let s = g.stats();
        assert!(s.nested_grids > 0, "{params:?}");
        assert!(s.nested_depth >= 1 && s.nested_depth <= params.max_nested_depth);
        for (i, h) in g.grids.iter().enumerate().skip(1) {
            let parent = h.parent as usize;
            assert!(parent < i);
            assert_eq!(h.bounds, g.cell_box(parent, h.parent_cell));
            assert_eq!(g.cell_child(parent, h.parent_cell), Some(i));
        }
    }
    // No dense cell: no nested grid.
    let sparse = soup(300, 0.002, 6);
    let g = Grid::<Triangle, Watertight, Linear>::build(
        &sparse,
        GridParams::new(Insertion::Exact, true),
    )
    .unwrap();
    assert!(g.stats().max_cell <= 16);
    assert_eq!(g.grids.len(), 1, "no dense cell, no nested grid");
    // Copies of one triangle cannot be separated: no useless child.
    let t = Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y);
    let mut same = vec![t; 40];
    same.extend(soup(50, 0.01, 7));
    let g =
        Grid::<Triangle, Watertight, Linear>::build(&same, GridParams::new(Insertion::Exact, true))
            .unwrap();
    g.check_invariants().unwrap();
    for h in &g.grids[1..] {
        let cells = h.cells();
        assert!(cells > 0);
    }
    assert!(g.stats().max_cell >= 40);
}

#[test]
fn resolution_and_stats_are_consistent() {
    let tris = soup(4000, 0.01, 8);
    let g = Grid::<Triangle, Watertight, Bricked>::build(&tris, GridParams::default()).unwrap();
    let s = g.stats();
    let lambda_n = GridParams::default().lambda as f64 * tris.len() as f64;
    assert!(
        (s.cells as f64) > 0.5 * lambda_n && (s.cells as f64) < 2.0 * lambda_n,
        "{s:?}"
    );
    let r = s.resolution;
    assert!(
        r.iter().max().unwrap() - r.iter().min().unwrap() <= 2,
        "{r:?}"
    );
    assert_eq!(s.cells_all, s.cells);
    assert_eq!(s.references, g.items.len());
    assert!(s.empty_share > 0.0 && s.empty_share < 1.0);
    assert!(s.max_cell as f64 >= s.mean_cell);
    assert_eq!(s.nested_grids, 0);
    assert_eq!(s.bytes, g.bytes());
    assert!(s.build_ms > 0.0);
    // Clamp.
    let p = GridParams {
        max_resolution: 8,
        ..GridParams::default()
    };
    let g = Grid::<Triangle, Watertight, Linear>::build(&tris, p).unwrap();
    assert_eq!(g.grids[0].res, [8, 8, 8]);
    // A flat scene: one cell thick, about λ·N cells in the plane.
    let flat = flat_grid(20);
    let g = Grid::<Triangle, Watertight, Bricked>::build(&flat, GridParams::default()).unwrap();
    let h = g.grids[0];
    assert_eq!(h.res[1], 1);
    assert!(h.bounds.min.y < 0.0 && h.bounds.max.y > 0.0);
    // One brick thick: no storage wasted on the flat axis.
    assert_eq!(
        h.storage,
        h.res[0].div_ceil(4) * 4 * h.res[2].div_ceil(4) * 4
    );
}

// ---------------------------------------------------------------------------
// Robustness

/// Every variant against the BVH on the given rays, plus the reference.
fn check_rays_all_variants(what: &str, tris: &[Triangle], rays: &[Ray]) {
    let bvh = Bvh::<Triangle, Watertight>::build(tris, BuildParams::default()).unwrap();
    let bvh_hits: Vec<_> = rays
        .iter()
        .map(|r| bvh.closest_hit::<SignOrdered>(r))
        .collect();
    let reference = Reference::new(tris);
    let refs = reference_hits(&reference, rays);
    for mailbox in [false, true] {
        for v in variants::<Triangle, Watertight>(tris, mailbox) {
            let label = format!("{what} {}", v.label);
            let hits = closest(v.accel.as_ref(), rays);
            assert_same_as_bvh(&label, tris, rays, &hits, &bvh_hits, 1e-2);
            check_agreement(&label, tris, rays, &hits, &refs, 1e-3);
            for (r, h) in rays.iter().zip(&hits) {
                assert_eq!(v.accel.any_hit(r), h.is_some(), "{label} {r:?}");
                if let Some(h) = h {
                    assert!(h.t.is_finite() && h.u.is_finite() && h.v.is_finite());
                }
            }
        }
    }
}

#[test]
fn flat_scenes_work() {
    // A plane of triangles at y = 0: zero thickness on one axis.
    let tris = flat_grid(16);
    let h = root_header(&tris);
    assert_eq!(h.res[1], 1);
    let mut rays = boundary_rays(&h, 1500, 51);
    rays.extend(random_rays(1000, 52));
    rays.extend(axis_rays(300, 53));
    // Straight down through every vertex and edge midpoint of the mesh.
    for i in 0..=32 {
        for j in 0..=32 {
            let (x, z) = (i as f32 / 32.0, j as f32 / 32.0);
            for dy in [-1.0f32, 1.0] {
                for (dx, dz) in [(0.0f32, 0.0f32), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0)] {
                    let o = Vec3::new(x, -dy, z);
                    rays.push(Ray::infinite(o, Vec3::new(dx, dy, dz)));
                }
            }
        }
    }
    // Grazing: in the plane (never hits a parallel triangle), just above it.
    for k in 0..200 {
        let a = k as f32 * 0.031;
        let d = Vec3::new(a.cos(), 0.0, a.sin());
        rays.push(Ray::infinite(Vec3::new(0.5, 0.0, 0.5) - d * 2.0, d));
        rays.push(Ray::infinite(Vec3::new(0.5, 1e-7, 0.5) - d * 2.0, d));
        rays.push(Ray::infinite(
            Vec3::new(0.5, 0.0, 0.5),
            d + Vec3::new(0.0, -1e-3, 0.0),
        ));
    }
    check_rays_all_variants("flat y=0", &tris, &rays);
    // Planes along the other axes, and a tilted one.
    type Map = fn(Vec3) -> Vec3;
    let maps: [(&str, Map); 3] = [
        ("flat x", |v: Vec3| Vec3::new(v.y, v.x, v.z)),
        ("flat z", |v: Vec3| Vec3::new(v.x, v.z, v.y)),
        ("tilted", |v: Vec3| {
            Vec3::new(v.x, v.x * 0.25 + v.z * 0.5, v.z)
        }),
    ];
    for (name, m) in maps {
        let t: Vec<Triangle> = tris
            .iter()
            .map(|t| Triangle::new(m(t.v0), m(t.v1), m(t.v2)))
            .collect();
        let h = root_header(&t);
        let mut rays = boundary_rays(&h, 900, 54);
        rays.extend(random_rays(600, 55));
        rays.extend(axis_rays(300, 56));
        check_rays_all_variants(name, &t, &rays);
    }
}

#[test]
fn rays_along_cell_boundaries_and_box_faces() {
    for (name, tris) in [
        ("soup", soup(2000, 0.03, 61)),
        ("sphere", icosphere(Vec3::new(0.1, 0.2, 0.3), 1.0, 3)),
        // Axis-aligned triangles lying exactly on cell planes.
        ("lattice", {
            let mut t = Vec::new();
            for i in 0..=8 {
                let x = i as f32 / 8.0;
                t.push(Triangle::new(
                    Vec3::new(x, 0.0, 0.0),
                    Vec3::new(x, 1.0, 0.0),
                    Vec3::new(x, 0.0, 1.0),
                ));
                t.push(Triangle::new(
                    Vec3::new(0.0, x, 0.0),
                    Vec3::new(1.0, x, 1.0),
                    Vec3::new(1.0, x, 0.0),
                ));
            }
            t
        }),
    ] {
        let h = root_header(&tris);
        let mut rays = boundary_rays(&h, 3000, 62);
        rays.extend(axis_rays(600, 63));
        check_rays_all_variants(name, &tris, &rays);
    }
}

#[test]
fn tiny_empty_and_degenerate_inputs() {
    // Empty scene: every ray misses.
    let g = Grid::<Triangle, Watertight, Bricked>::build(&[], GridParams::default()).unwrap();
    g.check_invariants().unwrap();
    assert_eq!(g.bounds(), Aabb::EMPTY);
    for r in random_rays(100, 71) {
        assert_eq!(g.closest_hit(&r), None);
        assert!(!g.any_hit(&r));
    }
    // One triangle; one point-sized degenerate triangle; a single sphere.
    let one = [Triangle::new(Vec3::ZERO, Vec3::X, Vec3::Y)];
    check_rays_all_variants("one", &one, &axis_rays(300, 72));
    let point = [Triangle::new(Vec3::ONE, Vec3::ONE, Vec3::ONE)];
    check_rays_all_variants("point", &point, &random_rays(300, 73));
    let s = [Sphere::new(Vec3::new(1.0, 2.0, 3.0), 0.5)];
    let g = Grid::<Sphere, SphereIntersector, Linear>::build(&s, GridParams::default()).unwrap();
    let h = g
        .closest_hit(&Ray::infinite(Vec3::new(1.0, 2.0, 0.0), Vec3::Z))
        .unwrap();
    assert!((h.t - 2.5).abs() < 1e-6);
    // Invalid inputs are errors.
    let bad = [Triangle::new(
        Vec3::new(f32::NAN, 0.0, 0.0),
        Vec3::X,
        Vec3::Y,
    )];
    assert_eq!(
        Grid::<Triangle, Watertight, Linear>::build(&bad, GridParams::default()).unwrap_err(),
        GeometryError::NonFinite { index: 0 }
    );
}

#[test]
fn invalid_and_extreme_rays_miss_or_terminate() {
    let tris = soup(500, 0.05, 81);
    for v in variants::<Triangle, Watertight>(&tris, false) {
        let a = v.accel.as_ref();
        let o = Vec3::splat(0.5);
        for r in [
            Ray::new(Vec3::new(f32::NAN, 0.5, 0.5), Vec3::X, 0.0, f32::INFINITY),
            Ray::new(o, Vec3::new(f32::INFINITY, 0.0, 0.0), 0.0, f32::INFINITY),
            Ray::new(o, Vec3::new(f32::NAN, 1.0, 0.0), 0.0, f32::INFINITY),
            Ray::new(o, Vec3::ZERO, 0.0, f32::INFINITY),
            Ray::new(o, -Vec3::ZERO, 0.0, f32::INFINITY),
            Ray::new(o, Vec3::X, 2.0, 1.0),
            Ray::new(o, Vec3::X, f32::NAN, 1.0),
            Ray::new(o, Vec3::X, 0.0, f32::NAN),
            Ray::new(o, Vec3::X, -2.0, -1.0),
        ] {
            assert_eq!(a.closest_hit(&r), None, "{} {r:?}", v.label);
            assert!(!a.any_hit(&r), "{} {r:?}", v.label);
        }
        // Directions with denormal components (1/d = ±∞; the BVH returns
        // a "hit" at t = ∞ for some of these, so only termination and NaN
        // freedom are checked).
        let tiny = f32::from_bits(1);
        for r in [
            Ray::infinite(o, Vec3::new(tiny, tiny, tiny)),
            Ray::infinite(o, Vec3::new(-tiny, tiny, -tiny)),
            Ray::new(
                o,
                Vec3::new(tiny, -tiny, tiny),
                f32::NEG_INFINITY,
                f32::INFINITY,
            ),
            Ray::new(o, Vec3::new(tiny, 0.0, -0.0), f32::NEG_INFINITY, 1.0),
        ] {
            if let Some(h) = a.closest_hit(&r) {
                assert!(!h.t.is_nan() && !h.u.is_nan() && !h.v.is_nan(), "{r:?}");
            }
            a.any_hit(&r);
        }
        // A whole-line ray, huge origins, huge and tiny components, a
        // zero-length interval: the same hits as the BVH.
        let bvh = Bvh::<Triangle, Watertight>::build(&tris, BuildParams::default()).unwrap();
        let rays = [
            Ray::infinite(o, Vec3::new(1.0, tiny, -tiny)),
            Ray::new(
                o,
                Vec3::new(0.3, -0.4, 0.5),
                f32::NEG_INFINITY,
                f32::INFINITY,
            ),
            Ray::new(Vec3::splat(-1e30), Vec3::ONE, 0.0, f32::INFINITY),
            Ray::new(Vec3::new(-1e6, 0.5, 0.5), Vec3::X, 0.0, f32::INFINITY),
            Ray::new(o, Vec3::new(1e-30, 1.0, 1e30), 0.0, f32::INFINITY),
            Ray::new(o, Vec3::X, 0.1, 0.1),
        ];
        let grid: Vec<_> = rays.iter().map(|r| a.closest_hit(r)).collect();
        let bvh: Vec<_> = rays
            .iter()
            .map(|r| bvh.closest_hit::<SignOrdered>(r))
            .collect();
        assert_same_as_bvh(&v.label, &tris, &rays, &grid, &bvh, 0.0);
    }
}

// ---------------------------------------------------------------------------
// Names

/// Every grid name this build constructs builds, over a triangle and a
/// sphere scene, into the accelerator it names, with the stats rows
/// `volley stats` prints; names of the wrong kind or outside the grammar
/// are refused.
#[test]
fn grid_names_parse_and_build() {
    let grids = |kind| volley_names(kind, |s| s.family() == Family::Grid);
    let tri_names = grids(PrimKind::Triangle);
    assert!(tri_names.contains(&"grid-exact-brick-nested-scalar-wt".to_string()));
    assert!(tri_names.contains(&"grid-bbox-linear-flat-scalar-mt-mbox".to_string()));
    for bad in [
        "grid-exact-brick-nested-scalar-sphere",
        "grid-fuzzy-brick-nested-scalar-wt",
        "grid-exact-brick-nested-scalar-wt-mbox-mbox",
        "grid-exact-brick-nested-packet16-wt-mbox",
        "grid-exact-brick-nested-cgt32x16-wt",
        "grid",
        "",
    ] {
        assert!(parse_accelerator(bad, PrimKind::Triangle).is_err(), "{bad}");
    }
    let tris = soup(300, 0.05, 91);
    let scene = Scene {
        name: "soup".into(),
        geometry: volley::scene::Geometry::Triangles(tris),
        camera: volley::scene::auto_camera(&Aabb::new(Vec3::ZERO, Vec3::ONE)),
        objects: Vec::new(),
        instances: Vec::new(),
    };
    for n in &tri_names {
        let a = build_accelerator(n, &scene, BuildParams::default()).unwrap();
        assert_eq!(a.name(), n);
        assert!(a.bytes() > 0);
        let stats = a.stats();
        for key in [
            "resolution",
            "cells",
            "empty cells",
            "mean cell",
            "largest cell",
            "nested grids",
            "nested depth",
            "bytes",
            "build ms",
        ] {
            assert!(stats.iter().any(|(k, _)| *k == key), "{n}: no {key} row");
        }
    }
    let spheres = Scene {
        name: "s".into(),
        geometry: volley::scene::Geometry::Spheres(scene::sphere_flake(1)),
        camera: scene.camera,
        objects: Vec::new(),
        instances: Vec::new(),
    };
    for n in &grids(PrimKind::Sphere) {
        let a = build_accelerator(n, &spheres, BuildParams::default()).unwrap();
        assert_eq!(a.name(), n);
    }
}
