//! Every Embree accelerator (feature `embree`) against the f64 reference on
//! a small scene: an icosphere over a floor grid, with rays aimed at
//! triangle centroids and an image of ragged tiles. Rays whose reference hit
//! lies near a triangle edge or grazes its triangle, or that miss only
//! narrowly, are left out, so that Embree must agree on the triangle exactly;
//! invalid rays are mixed in and must miss.

use glam::Vec3;
use volley::accel::Accelerator;
use volley::accel::spec::{EmbreeCall, EmbreeQuality};
use volley::accel::{AccelSpec, Family, PrimKind, registry};
use volley::embree::Embree;
use volley::geometry::Triangle;
use volley::hits::HitSoA;
use volley::packet::{RaySoA, RayStream};
use volley::ray::{Hit, Ray};
use volley::reference::{RefHit, Reference};

/// PCG32 (O'Neill 2014): reproducible test inputs.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(6364136223846793005) ^ 0x853c49e6748fea9b)
    }
    fn next_u32(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let x = (((old >> 18) ^ old) >> 27) as u32;
        x.rotate_right((old >> 59) as u32)
    }
    fn f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 / 16777216.0
    }
    fn below(&mut self, n: usize) -> usize {
        self.next_u32() as usize % n
    }
    fn unit_vector(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.f32(), self.f32(), self.f32()) * 2.0 - 1.0;
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }
}

/// An icosphere of radius 1 at the origin (`levels` subdivisions), then a
/// floor of `n × n` quads at `y = -2` over `[-10, 10]²`.
fn scene(levels: usize, n: usize) -> Vec<Triangle> {
    let mut tris = volley::scene::icosphere(Vec3::ZERO, 1.0, levels as u32);
    let s = 20.0 / n as f32;
    for i in 0..n {
        for j in 0..n {
            let (x, z) = (-10.0 + i as f32 * s, -10.0 + j as f32 * s);
            let q = |dx: f32, dz: f32| Vec3::new(x + dx, -2.0, z + dz);
            tris.push(Triangle::new(q(0.0, 0.0), q(s, 0.0), q(s, s)));
            tris.push(Triangle::new(q(0.0, 0.0), q(s, s), q(0.0, s)));
        }
    }
    tris
}

fn centroid(t: &Triangle) -> Vec3 {
    (t.v0 + t.v1 + t.v2) / 3.0
}

/// Whether the reference answer for `ray` is unambiguous: a hit at least
/// `1e-3` (barycentric) from its triangle's edges by a ray at least 3° off
/// the triangle's plane (grazing hits have ill-conditioned distances), or a
/// miss that stays a miss when the direction is tilted by `1e-3` along any
/// axis.
fn clean(tris: &[Triangle], reference: &Reference<Triangle>, ray: &Ray) -> bool {
    if ray.validate().is_err() {
        return true;
    }
    match reference.closest_hit(ray) {
        Some(h) => {
            let t = &tris[h.prim as usize];
            let n = (t.v1 - t.v0).cross(t.v2 - t.v0).normalize();
            h.edge_distance() > 1e-3 && n.dot(ray.dir.normalize()).abs() > 0.05
        }
        None => {
            let e = 1e-3 * ray.dir.length();
            [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z]
                .iter()
                .all(|&a| {
                    let tilted = Ray::new(ray.origin, ray.dir + a * e, ray.tmin, ray.tmax);
                    reference.closest_hit(&tilted).is_none()
                })
        }
    }
}

/// Rays that must miss without being traced, each aimed at the sphere so
/// that it would hit if it were traced.
fn invalid_rays() -> Vec<Ray> {
    let o = Vec3::new(0.1, 0.2, 5.0);
    let d = Vec3::new(0.0, 0.0, -1.0);
    vec![
        Ray::new(Vec3::new(f32::NAN, 0.2, 5.0), d, 0.0, f32::INFINITY),
        Ray::new(Vec3::new(0.1, f32::INFINITY, 5.0), d, 0.0, f32::INFINITY),
        Ray::new(o, Vec3::ZERO, 0.0, f32::INFINITY),
        Ray::new(o, Vec3::new(0.0, f32::NAN, -1.0), 0.0, f32::INFINITY),
        Ray::new(o, d, 10.0, 2.0),
        Ray::new(o, d, -3.0, -1.0),
        Ray::new(o, d, f32::NAN, 10.0),
        Ray::new(o, d, 0.0, f32::NAN),
    ]
}

/// About `n` clean rays: from random points around the scene towards
/// triangle centroids, some with `tmax` before the first hit, some with
/// `tmin` past it, some pointing up into the empty sky; with an invalid ray
/// after every 50.
fn rays(tris: &[Triangle], reference: &Reference<Triangle>, n: usize) -> Vec<Ray> {
    let mut rng = Rng::new(7);
    let bad = invalid_rays();
    let mut out = Vec::new();
    let mut tried = 0;
    while out.len() < n {
        tried += 1;
        let origin = rng.unit_vector() * 6.0 + Vec3::new(0.0, 1.5, 0.0);
        let target = centroid(&tris[rng.below(tris.len())]);
        let dir = (target - origin) * (0.5 + rng.f32());
        let mut ray = Ray::infinite(origin, dir);
        match rng.below(5) {
            0 | 1 => {}
            2 => {
                if let Some(h) = reference.closest_hit(&ray) {
                    ray.tmax = (h.t * 0.5) as f32;
                }
            }
            3 => {
                if let Some(h) = reference.closest_hit(&ray) {
                    ray.tmin = (h.t * 1.001) as f32;
                }
            }
            _ => {
                ray = Ray::infinite(
                    Vec3::new(origin.x, 2.0 + rng.f32(), origin.z),
                    rng.unit_vector().abs(),
                );
            }
        }
        if clean(tris, reference, &ray) {
            out.push(ray);
            if out.len() % 50 == 0 {
                out.push(bad[out.len() / 50 % bad.len()]);
            }
        }
    }
    assert!(
        tried < 2 * n,
        "too many rays near edges: {tried} tried for {n}"
    );
    out
}

/// A `w × h` camera image from above and in front, looking at the sphere:
/// the top rows see sky, the rest sphere and floor; every 97th pixel is an
/// invalid ray.
fn image(w: usize, h: usize) -> Vec<Ray> {
    let eye = Vec3::new(0.3, 2.5, 5.0);
    let fwd = (Vec3::new(0.0, -0.5, 0.0) - eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let bad = invalid_rays();
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if i % 97 == 13 {
                out.push(bad[i / 97 % bad.len()]);
                continue;
            }
            let sx = (x as f32 + 0.5) / w as f32 * 2.0 - 1.0;
            let sy = 1.0 - (y as f32 + 0.5) / h as f32 * 2.0;
            let d = fwd + right * sx * 0.5 + up * (sy * 0.4 + 0.15);
            out.push(Ray::infinite(eye, d));
        }
    }
    out
}

/// `hit` agrees with the reference `r`: both miss, or the same triangle at a
/// relative distance within `1e-5` and barycentrics within `1e-4`.
fn assert_matches(what: &str, i: usize, ray: &Ray, hit: Option<Hit>, r: Option<RefHit>) {
    match (hit, r) {
        (None, None) => {}
        (Some(h), Some(r)) => {
            assert_eq!(
                h.prim, r.prim,
                "{what}: ray {i} {ray:?}: hit {h:?}, reference {r:?}"
            );
            let tol = 1e-5 * r.t.max(1.0);
            assert!(
                (h.t as f64 - r.t).abs() <= tol,
                "{what}: ray {i}: t {} vs reference {}",
                h.t,
                r.t
            );
            assert!(
                (h.u as f64 - r.b1).abs() <= 1e-4 && (h.v as f64 - r.b2).abs() <= 1e-4,
                "{what}: ray {i}: barycentrics ({}, {}) vs reference ({}, {})",
                h.u,
                h.v,
                r.b1,
                r.b2
            );
        }
        _ => panic!("{what}: ray {i} {ray:?}: hit {hit:?}, reference {r:?}"),
    }
}

/// Every Embree name in the registry.
fn names() -> Vec<String> {
    registry()
        .specs(PrimKind::Triangle)
        .filter(|s| s.family() == Family::Embree)
        .map(|s| s.to_string())
        .collect()
}

fn build(name: &str, tris: &[Triangle]) -> Embree {
    let Some(AccelSpec::Embree(spec)) = AccelSpec::parse_full(name) else {
        panic!("{name} is not an Embree name")
    };
    Embree::build(spec, tris).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn names_are_the_sixteen_combinations_and_parse() {
    let names = names();
    assert_eq!(names.len(), 16);
    let unique: std::collections::HashSet<_> = names.iter().collect();
    assert_eq!(unique.len(), 16);
    for q in EmbreeQuality::ALL {
        for c in EmbreeCall::ALL {
            assert!(names.contains(&format!("embree-{q}-{c}")));
            assert!(names.contains(&format!("embree-{q}-robust-{c}")));
        }
    }
    for bad in [
        "embree-low-1",
        "embree-medium-4",
        "embree-medium-robust",
        "embree-medium-robust-robust-1",
        "embree-high-1m-x",
        "embree--1",
        "embree",
        "obvhs-bvh2-fast",
        "bvh2-sah-sign-scalar-wt",
    ] {
        let spec = AccelSpec::parse_full(bad);
        assert!(
            spec.is_none_or(|s| s.family() != Family::Embree),
            "{bad} parsed"
        );
    }
}

#[test]
fn every_name_agrees_with_the_reference() {
    let tris = scene(2, 8);
    assert_eq!(tris.len(), 320 + 128);
    let reference = Reference::new(&tris);
    let rays = rays(&tris, &reference, 3000);
    let refs: Vec<_> = rays.iter().map(|r| reference.closest_hit(r)).collect();
    let hits = refs.iter().filter(|r| r.is_some()).count();
    assert!(
        hits > 1500 && rays.len() - hits > 400,
        "{hits} hits of {}",
        rays.len()
    );
    let bad = invalid_rays();
    for name in names() {
        let e = build(&name, &tris);
        assert_eq!(e.name(), name);
        assert!(e.bytes() > tris.len() * 36, "{name}: {} bytes", e.bytes());
        assert!(e.build_ms() >= 0.0);
        let stats = e.stats();
        let call = stats.iter().find(|(k, _)| *k == "call").unwrap();
        let expected = match name.rsplit('-').next().unwrap() {
            "1" => "rtcIntersect1",
            "8" => "rtcIntersect8",
            "16" => "rtcIntersect16",
            _ => "rtcIntersect1M",
        };
        assert_eq!(call.1, expected, "{name}");
        assert!(
            stats
                .iter()
                .any(|(k, v)| *k == "embree" && v.starts_with("3."))
        );

        let mut traced = vec![None; rays.len()];
        e.trace(&rays, &mut traced);
        for (i, (r, (h, rf))) in rays.iter().zip(traced.iter().zip(&refs)).enumerate() {
            assert_matches(&name, i, r, *h, *rf);
            assert_eq!(e.closest_hit(r), *h, "{name}: closest_hit of ray {i}");
            assert_eq!(e.any_hit(r), h.is_some(), "{name}: any_hit of ray {i}");
        }
        for r in &bad {
            assert_eq!(e.closest_hit(r), None, "{name}: {r:?}");
        }
        // Uneven batch sizes: partial packets and stream blocks.
        for len in [1, 7, 9, 17, 255, 257, 600] {
            let mut part = vec![Some(Hit::new(9999, 0.0, 0.0, 0.0)); len];
            e.trace(&rays[..len], &mut part);
            assert_eq!(part, traced[..len], "{name}: batch of {len}");
        }
    }
}

#[test]
fn image_tiles_agree_with_single_rays_and_the_reference() {
    let tris = scene(2, 8);
    let reference = Reference::new(&tris);
    let (w, h) = (37, 23);
    let rays = image(w, h);
    let refs: Vec<_> = rays.iter().map(|r| reference.closest_hit(r)).collect();
    let clean_px: Vec<bool> = rays.iter().map(|r| clean(&tris, &reference, r)).collect();
    let n_clean = clean_px.iter().filter(|&&c| c).count();
    assert!(
        n_clean * 100 >= rays.len() * 90,
        "{n_clean} of {} clean",
        rays.len()
    );
    let sky = refs
        .iter()
        .zip(&clean_px)
        .filter(|(r, c)| r.is_none() && **c)
        .count();
    assert!(
        sky > 50 && n_clean - sky > 400,
        "{sky} sky pixels of {n_clean}"
    );
    for name in names() {
        let e = build(&name, &tris);
        let mut tiled = vec![None; rays.len()];
        e.trace_image(&rays, w, &mut tiled);
        let mut listed = vec![None; rays.len()];
        e.trace(&rays, &mut listed);
        for i in 0..rays.len() {
            if rays[i].validate().is_err() {
                assert_eq!(tiled[i], None, "{name}: invalid pixel {i}");
                assert_eq!(listed[i], None, "{name}: invalid pixel {i}");
            }
            if clean_px[i] {
                assert_matches(&name, i, &rays[i], tiled[i], refs[i]);
                assert_eq!(tiled[i], listed[i], "{name}: pixel {i} tiled vs listed");
                assert_eq!(tiled[i], e.closest_hit(&rays[i]), "{name}: pixel {i}");
            } else {
                // Near an edge: the same hit/miss and distance either way.
                assert_eq!(tiled[i].is_some(), listed[i].is_some(), "{name}: pixel {i}");
            }
        }
        // The SoA stream paths give the same hits, for the image and as a
        // plain list.
        for width in [Some(w), None] {
            let soa = RaySoA::new(&rays, width);
            let stream = RayStream::new(&rays, &soa);
            let mut cols = HitSoA::new(rays.len());
            e.trace_stream_soa(&stream, width, &mut cols.columns());
            assert_eq!(
                cols.to_hits(&stream),
                if width.is_some() { &tiled } else { &listed }[..],
                "{name}: SoA, width {width:?}"
            );
            let mut aos = vec![None; rays.len()];
            e.trace_stream(&stream, width, &mut aos);
            assert_eq!(
                cols.to_hits(&stream),
                aos,
                "{name}: stream, width {width:?}"
            );
        }
        // An image that ends in a partial row.
        let cut = rays.len() - 5;
        let mut part = vec![None; cut];
        e.trace_image(&rays[..cut], w, &mut part);
        assert_eq!(part, tiled[..cut], "{name}: image ending in a partial row");
    }
}

#[test]
fn empty_scene_and_non_finite_triangles() {
    let rays: Vec<Ray> = (0..40)
        .map(|i| Ray::infinite(Vec3::new(i as f32 * 0.1, 0.0, -3.0), Vec3::Z))
        .collect();
    let nan = f32::NAN;
    let good = Triangle::new(
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(5.0, -1.0, 0.0),
        Vec3::new(-1.0, 1.0, 0.0),
    );
    let tris = [
        Triangle::new(
            Vec3::new(nan, 0.0, -2.0),
            Vec3::new(5.0, -1.0, -2.0),
            Vec3::new(-1.0, 1.0, -2.0),
        ),
        good,
        Triangle::new(
            Vec3::new(-1.0, -1.0, -1.0),
            Vec3::new(f32::INFINITY, -1.0, -1.0),
            Vec3::new(-1.0, 1.0, -1.0),
        ),
    ];
    for name in names() {
        let empty = build(&name, &[]);
        let mut hits = vec![Some(Hit::new(0, 0.0, 0.0, 0.0)); rays.len()];
        empty.trace(&rays, &mut hits);
        assert!(hits.iter().all(|h| h.is_none()), "{name}: empty scene hit");
        empty.trace_image(&rays, 8, &mut hits);
        assert!(hits.iter().all(|h| h.is_none()), "{name}: empty scene hit");

        let e = build(&name, &tris);
        e.trace(&rays, &mut hits);
        for (r, h) in rays.iter().zip(&hits) {
            // Only the finite triangle (id 1, at z = 0, covering x < 2 at
            // y = 0) can be hit.
            let x = r.origin.x;
            if (x - 2.0).abs() < 0.05 {
                continue;
            }
            match h {
                Some(h) => {
                    assert!(x < 2.0, "{name}: {r:?} hit {h:?}");
                    assert_eq!(h.prim, 1, "{name}");
                    assert!((h.t - 3.0).abs() < 1e-5, "{name}: {h:?}");
                }
                None => assert!(x > 2.0, "{name}: {r:?} missed"),
            }
        }
    }
}

#[test]
fn traces_from_many_threads_at_once() {
    let tris = scene(2, 8);
    let reference = Reference::new(&tris);
    let rays = rays(&tris, &reference, 2000);
    for name in ["embree-high-robust-16", "embree-medium-1m"] {
        let e = build(name, &tris);
        let mut expected = vec![None; rays.len()];
        e.trace(&rays, &mut expected);
        std::thread::scope(|s| {
            for _ in 0..4 {
                s.spawn(|| {
                    let mut hits = vec![None; rays.len()];
                    e.trace(&rays, &mut hits);
                    assert_eq!(hits, expected, "{name}");
                });
            }
        });
    }
}

#[test]
fn rays_beyond_embree_limits_do_not_abort() {
    let tris = [Triangle::new(
        Vec3::new(-5.0, -5.0, 0.0),
        Vec3::new(5.0, -5.0, 0.0),
        Vec3::new(0.0, 5.0, 0.0),
    )];
    let o = Vec3::new(0.1, 0.2, -1.0);
    let huge = 1.844e18f32.next_up();
    // Valid for volley, but past Embree's FLT_LARGE: never traced, so a miss.
    let untraceable = [
        Ray::infinite(Vec3::new(0.1, 0.2, -huge), Vec3::Z),
        Ray::infinite(Vec3::new(-1e30, 0.2, -1.0), Vec3::Z),
        Ray::infinite(o, Vec3::new(0.0, 0.0, huge)),
        Ray::infinite(o, Vec3::new(0.0, 1.0, f32::MAX)),
    ];
    // A negative tmin is raised to 0: the hit ahead counts, the one behind
    // the origin does not.
    let ahead = Ray::new(o, Vec3::Z, f32::NEG_INFINITY, 2.0);
    let behind = Ray::new(Vec3::new(0.1, 0.2, 1.0), Vec3::Z, -2.0, 2.0);
    let mut rays = vec![ahead, behind];
    rays.extend(untraceable);
    for name in names() {
        let e = build(&name, &tris);
        let mut listed = vec![None; rays.len()];
        e.trace(&rays, &mut listed);
        let mut tiled = vec![None; rays.len()];
        e.trace_image(&rays, 3, &mut tiled);
        for (i, r) in rays.iter().enumerate() {
            let single = e.closest_hit(r);
            assert_eq!(listed[i], single, "{name}: ray {i}");
            assert_eq!(tiled[i], single, "{name}: ray {i}");
            if i == 0 {
                assert!(
                    single.is_some_and(|h| h.prim == 0 && h.t == 1.0),
                    "{name}: {single:?}"
                );
            } else {
                assert_eq!(single, None, "{name}: ray {i}");
            }
        }
    }
}
