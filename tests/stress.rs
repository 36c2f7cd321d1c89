//! The stress suite at the size CI affords: every case through a
//! representative set of accelerators (scalar with both triangle tests,
//! single-register and large packets, flat and nested grids, the kd-tree
//! one ray at a time and in packets), checked
//! against the f64 reference within the stated tolerances of
//! `tests/common`, and against each case's own expectations: no leaks with
//! the watertight test, no hit and no NaN from degenerate triangles or
//! invalid rays, no self-hit with the protocol's offset, invalid rays not
//! disturbing the other lanes of their packet, exact errors for invalid
//! geometry.

mod common;

use common::{
    SCALE_TOL, T_TOL, check_agreement, is_watertight, scale_from, spec_of, watertight_bounds,
};
use glam::Vec3;
use std::sync::OnceLock;
use volley::accel::{AccelError, build_accelerator};
use volley::bvh::BuildParams;
use volley::geometry::{GeometryError, Triangle};
use volley::measure;
use volley::protocol::encode_rays;
use volley::ray::{Hit, Ray};
use volley::reference::{RefHit, Reference};
use volley::stress::mesh::{IndexedMesh, MeshError};
use volley::stress::{Expect, StressCase, StressScore, StressSize, cases, invalid, score};

const ACCELS: [&str; 15] = [
    "bvh2-sah-sign-scalar-wt",
    "bvh2-sah-sign-scalar-mt",
    "bvh2-mid-dist-scalar-wt",
    "bvh2-sah-sign-packet8-wt",
    "bvh2-sah-sign-packet256x16-mt",
    "grid-exact-linear-flat-scalar-wt",
    "grid-exact-brick-nested-scalar-mt",
    "kd-sah-scalar-wt",
    "kd-sah-packet8-wt",
    "bvh2-sah-sign-stream16384x8-wt",
    "bvh2-sah-dist-stream64x16h0-wt",
    "bvh8-sah-sign-soaq-wt",
    "bvh2-sah-sign-scalar-pl",
    "bvh8-sah-sign-soa-pl",
    "bvh8-sbvh-sign-soa-wt",
];

struct Traced {
    case: StressCase,
    refs: Vec<Option<RefHit>>,
    /// Per accelerator of [`ACCELS`]: hits and score.
    runs: Vec<(Vec<Option<Hit>>, StressScore)>,
}

/// Every small case traced once by every accelerator (shared by the tests).
fn traced() -> &'static [Traced] {
    static T: OnceLock<Vec<Traced>> = OnceLock::new();
    T.get_or_init(|| {
        cases(StressSize::Small)
            .into_iter()
            .map(|case| {
                let reference = Reference::new(&case.tris);
                let refs = measure::reference_hits(&reference, &case.rays);
                let scene = case.scene();
                let runs = ACCELS
                    .iter()
                    .map(|name| {
                        let a = build_accelerator(name, &scene, BuildParams::default()).unwrap();
                        let m = measure::measure(a.as_ref(), &case.rays, &refs, 1, 1, None);
                        let s = score(&case, &m.hits, &refs);
                        (m.hits, s)
                    })
                    .collect();
                Traced { case, refs, runs }
            })
            .collect()
    })
}

/// Cases whose t is ill-conditioned by construction: grazing rays (t moves
/// by the plane's rounding over `sin α`, down to 10⁻⁷) and slivers (the
/// barycentrics of a triangle 10⁻⁶ wide carry relative errors of order
/// `ε / 10⁻⁶`; Möller–Trumbore's t inherits them, the watertight test takes
/// its t from the plane). There the watertight accelerators' hit or miss must match
/// the reference, and t on the same triangle must lie within
/// [`common::WatertightBounds`], which follows that conditioning.
const ILL_CONDITIONED: [&str; 2] = ["grazing", "slivers"];

/// Both hit, different triangles, and t agrees within the tolerance of
/// `common::check_agreement` for the farther of the two triangles.
fn same_t_within_tolerance(
    case: &StressCase,
    i: usize,
    hit: Option<Hit>,
    reference: Option<RefHit>,
) -> bool {
    let (Some(h), Some(r)) = (hit, reference) else {
        return false;
    };
    let o = case.rays[i].origin;
    let scale =
        scale_from(&case.tris[h.prim as usize], o).max(scale_from(&case.tris[r.prim as usize], o));
    h.prim != r.prim && (h.t as f64 - r.t).abs() <= T_TOL * r.t.max(1.0) + SCALE_TOL * scale
}

#[test]
fn every_case_agrees_with_the_reference() {
    for t in traced() {
        for (name, (hits, _)) in ACCELS.iter().zip(&t.runs) {
            let what = format!("{} {name}", t.case.name);
            if ILL_CONDITIONED.contains(&t.case.name.as_str()) {
                if is_watertight(name) {
                    for (i, (h, r)) in hits.iter().zip(&t.refs).enumerate() {
                        assert_eq!(h.is_some(), r.is_some(), "{what}: ray {i} hit/miss");
                        if let (Some(h), Some(r)) = (h, r)
                            && h.prim == r.prim
                        {
                            let (tri, ray) = (&t.case.tris[r.prim as usize], &t.case.rays[i]);
                            let allowed = T_TOL * r.t.max(1.0)
                                + SCALE_TOL * scale_from(tri, ray.origin)
                                + watertight_bounds(tri, ray).t;
                            let err = (h.t as f64 - r.t).abs();
                            assert!(
                                err <= allowed,
                                "{what}: ray {i} t error {err:e} > {allowed:e}"
                            );
                        }
                    }
                }
                continue;
            }
            // A different triangle at the same distance within the stated t
            // tolerance agrees within tolerance (the stadium seen from 10⁴
            // units away: f32 resolves 10⁻³ there, and the knot's tube
            // passes that close to itself).
            let keep: Vec<usize> = (0..hits.len())
                .filter(|&i| !same_t_within_tolerance(&t.case, i, hits[i], t.refs[i]))
                .collect();
            let pick = |v: &[Option<Hit>]| keep.iter().map(|&i| v[i]).collect::<Vec<_>>();
            let rays: Vec<Ray> = keep.iter().map(|&i| t.case.rays[i]).collect();
            let refs: Vec<_> = keep.iter().map(|&i| t.refs[i]).collect();
            // Rays aimed exactly at vertices and edges need the edge excuse
            // often (a third of the rays of the small scenes aim at vertices).
            check_agreement(&what, &t.case.tris, &rays, &pick(hits), &refs, 0.35);
        }
    }
}

/// The watertight test takes t from the triangle's plane, so on slivers
/// of aspect 10⁶ it picks the reference's triangle (or one at its t within
/// 10⁻⁶), as Embree's robust mode does; the paper's t picked another on
/// about one ray in sixteen.
#[test]
fn watertight_slivers_pick_the_reference_triangle() {
    let slivers = traced().iter().find(|t| t.case.name == "slivers");
    let slivers = slivers.expect("the stress suite has the slivers case");
    for (name, (_, s)) in ACCELS.iter().zip(&slivers.runs) {
        if is_watertight(name) {
            assert_eq!(s.errors.wrong_triangle, 0, "slivers {name}");
            assert!(s.errors.both_hit > 0, "slivers {name}: no hits");
        }
    }
}

/// The watertight test never leaks; Möller–Trumbore does. The Plücker
/// test's edge values are exact negatives across a shared edge, so it can
/// leak only near vertices (where its edges' values are rounded apart): at
/// most a tenth of Möller–Trumbore's leaks over the same cases.
#[test]
fn watertight_never_leaks_and_moller_trumbore_does() {
    let (mut mt_closed, mut mt_all) = (0, 0);
    let mut pl: Vec<(&str, usize)> = Vec::new();
    for t in traced() {
        for (name, (_, s)) in ACCELS.iter().zip(&t.runs) {
            let test = spec_of(name).test();
            if is_watertight(name) {
                assert_eq!(s.leaks, 0, "{} {name}: {} leaks", t.case.name, s.leaks);
            } else if test == Some(volley::accel::Test::Plucker) {
                match pl.iter_mut().find(|(n, _)| n == name) {
                    Some((_, l)) => *l += s.leaks,
                    None => pl.push((name, s.leaks)),
                }
            } else if name.ends_with("scalar-mt") {
                mt_all += s.leaks;
                if t.case.name.starts_with("closed-") {
                    mt_closed += s.leaks;
                }
            }
        }
    }
    // The shared-vertex and shared-edge rays are hard enough to show the
    // difference the watertight test makes.
    assert!(mt_closed > 0, "Möller–Trumbore leaked on no closed mesh");
    assert!(!pl.is_empty());
    for (name, leaks) in pl {
        assert!(
            10 * leaks <= mt_all,
            "{name}: {leaks} leaks against Möller–Trumbore's {mt_all}"
        );
    }
}

#[test]
fn must_hit_rays_exist_in_the_leak_cases() {
    for t in traced() {
        let n = t.case.count(|e| *e == Expect::Hit);
        if t.case.name.starts_with("closed-")
            || t.case.name.starts_with("offset-")
            || t.case.name.starts_with("scale-")
        {
            assert_eq!(n, t.case.rays.len(), "{}: every ray must hit", t.case.name);
        }
    }
}

#[test]
fn degenerate_triangles_and_invalid_rays_never_hit_and_no_hit_is_nan() {
    for t in traced() {
        for (name, (hits, s)) in ACCELS.iter().zip(&t.runs) {
            assert_eq!(s.forbidden_hits, 0, "{} {name}", t.case.name);
            assert_eq!(s.non_finite, 0, "{} {name}", t.case.name);
            for h in hits.iter().flatten() {
                assert!(h.t > 0.0, "{} {name}: {h:?}", t.case.name);
            }
        }
        if t.case.name == "degenerate" {
            assert_eq!(
                t.refs.iter().flatten().count(),
                0,
                "the reference hits none"
            );
            assert!(t.case.tris.iter().all(Triangle::is_degenerate));
        }
    }
}

#[test]
fn the_offset_removes_self_hits() {
    for t in traced() {
        for (name, (_, s)) in ACCELS.iter().zip(&t.runs) {
            match t.case.name.as_str() {
                "bounce-offset" => {
                    assert!(s.leaving > 0);
                    assert_eq!(s.self_hits, 0, "{name}: self-hits with the offset");
                }
                // Without it, rays leaving the surface from the rounded hit
                // point do hit their own triangle (the rate is the report's).
                "bounce-no-offset" => assert!(s.self_hits > 0, "{name}"),
                _ => {}
            }
        }
    }
}

#[test]
fn identical_triangles_tie_to_the_lowest_id() {
    let t = traced()
        .iter()
        .find(|t| t.case.name == "identical")
        .unwrap();
    for (name, (hits, _)) in ACCELS.iter().zip(&t.runs) {
        for h in hits.iter().flatten() {
            assert_eq!(h.prim, 0, "{name}");
        }
    }
}

#[test]
fn invalid_rays_are_named_and_do_not_disturb_other_lanes() {
    for (ray, err) in invalid::invalid_rays() {
        assert_eq!(ray.validate(), Err(err), "{ray:?}");
        assert_eq!(
            Ray::checked(ray.origin, ray.dir, ray.tmin, ray.tmax),
            Err(err)
        );
    }
    let t = traced()
        .iter()
        .find(|t| t.case.name == "invalid-rays")
        .unwrap();
    let valid: Vec<usize> = (0..t.case.rays.len())
        .filter(|&i| t.case.expect[i] != Expect::Miss)
        .collect();
    let alone: Vec<Ray> = valid.iter().map(|&i| t.case.rays[i]).collect();
    let scene = t.case.scene();
    for (name, (hits, s)) in ACCELS.iter().zip(&t.runs) {
        assert!(s.must_miss > 0 && s.forbidden_hits == 0, "{name}");
        // The valid rays traced without their invalid neighbours: the same
        // hits, bit for bit.
        let a = build_accelerator(name, &scene, BuildParams::default()).unwrap();
        let mut hits_alone = vec![None; alone.len()];
        a.trace(&alone, &mut hits_alone);
        for (k, &i) in valid.iter().enumerate() {
            assert_eq!(
                hits[i].map(|h| (h.prim, h.t.to_bits())),
                hits_alone[k].map(|h| (h.prim, h.t.to_bits())),
                "{name}: ray {i}"
            );
        }
    }
}

#[test]
fn invalid_geometry_is_an_error_naming_the_primitive() {
    let good = || {
        (0..20)
            .map(|i| {
                let x = i as f32;
                Triangle::new(
                    Vec3::new(x, 0.0, 0.0),
                    Vec3::new(x + 1.0, 0.0, 0.0),
                    Vec3::Y,
                )
            })
            .collect::<Vec<_>>()
    };
    for name in ACCELS {
        for (k, bad) in [(3, f32::NAN), (11, f32::INFINITY), (19, f32::NEG_INFINITY)] {
            let mut tris = good();
            tris[k].v2.z = bad;
            let mut case = StressCase::new("bad", tris);
            case.push(Ray::infinite(Vec3::Z, -Vec3::Z), Expect::Any);
            match build_accelerator(name, &case.scene(), BuildParams::default()) {
                Err(AccelError::Geometry(e)) => {
                    assert_eq!(e, GeometryError::NonFinite { index: k }, "{name}")
                }
                Err(e) => panic!("{name}: unexpected error {e}"),
                Ok(_) => panic!("{name}: built over a non-finite vertex"),
            }
        }
    }
    let mesh = IndexedMesh {
        vertices: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
        faces: vec![[0, 1, 2], [2, 1, 0], [1, 7, 0]],
    };
    assert_eq!(
        mesh.triangles(),
        Err(MeshError::IndexOutOfRange {
            triangle: 2,
            index: 7,
            vertex_count: 3
        })
    );
}

#[test]
fn cases_are_deterministic_and_named_uniquely() {
    let a = cases(StressSize::Small);
    let b = cases(StressSize::Small);
    assert_eq!(a.len(), b.len());
    let mut names: Vec<&str> = a.iter().map(|c| c.name.as_str()).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), a.len(), "unique names");
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.name, y.name);
        assert_eq!(x.tris, y.tris, "{}", x.name);
        assert_eq!(encode_rays(&x.rays), encode_rays(&y.rays), "{}", x.name);
        assert_eq!(x.expect, y.expect, "{}", x.name);
        assert_eq!(x.rays.len(), x.expect.len());
    }
}

/// The large size the report runs holds more than 10⁷ rays in all.
#[test]
#[ignore = "generates the large cases (about 11 million rays)"]
fn large_size_has_ten_million_rays() {
    let n: usize = cases(StressSize::Large).iter().map(|c| c.rays.len()).sum();
    assert!(n >= 10_000_000, "{n} rays");
}

/// The rounding bounds of the watertight test that widen the agreement
/// check stay well inside the fixed tolerances for a head-on ray, grow as
/// `1 / det` for a grazing one, and do not depend on the direction's length
/// (f32's error does not).
#[test]
fn watertight_bounds_are_tight_head_on_and_follow_conditioning() {
    use common::EDGE_EPS;
    // The unit right triangle turned off the axes (in an axis plane the
    // shear's terms are as small as the result, and f32 stays exact).
    let turn = glam::Quat::from_axis_angle(Vec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
    let tri = Triangle::new(turn * Vec3::ZERO, turn * Vec3::X, turn * Vec3::Y);
    let (target, normal) = (turn * Vec3::new(0.25, 0.25, 0.0), turn * Vec3::Z);
    let head_on_ray = Ray::infinite(target + normal, -normal);
    let head_on = watertight_bounds(&tri, &head_on_ray);
    assert!(head_on.t < T_TOL / 4.0, "{head_on:?}");
    assert!(head_on.barycentric < EDGE_EPS / 10.0, "{head_on:?}");
    // 10⁻³ rad off the plane, aimed at the same point from 1 away.
    let d = -(turn * Vec3::X) - 1e-3 * normal;
    let grazing_ray = Ray::infinite(target - d, d);
    let grazing = watertight_bounds(&tri, &grazing_ray);
    assert!(grazing.t > 100.0 * head_on.t, "{grazing:?} vs {head_on:?}");
    assert!(
        grazing.barycentric > 100.0 * head_on.barycentric,
        "{grazing:?} vs {head_on:?}"
    );
    for scale in [1e-5f32, 1e-3, 1e3, 1e5] {
        for (ray, b) in [(head_on_ray, head_on), (grazing_ray, grazing)] {
            let scaled = watertight_bounds(&tri, &Ray::infinite(ray.origin, ray.dir * scale));
            // t is in units of the direction's length.
            let t = scaled.t * scale as f64;
            assert!(
                (t / b.t - 1.0).abs() < 1e-2,
                "scale {scale}: {scaled:?} vs {b:?}"
            );
            assert!(
                (scaled.barycentric / b.barycentric - 1.0).abs() < 1e-2,
                "scale {scale}: {scaled:?} vs {b:?}"
            );
        }
    }
}
