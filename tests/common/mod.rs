//! Shared helpers of the integration tests: a deterministic RNG, small
//! scenes and ray sets, and the agreement check against the f64 reference.
#![allow(dead_code)]

use glam::Vec3;
use volley::geometry::Triangle;
use volley::ray::{Hit, Ray};
use volley::reference::{RefHit, Reference, ShearFrame};
use volley::score::{Agreement, classify};

/// PCG32 (O'Neill 2014), enough for reproducible test inputs.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        let mut r = Rng(seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407));
        r.next_u32();
        r
    }
    pub fn next_u32(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }
    /// Uniform in [0, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16777216.0)
    }
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }
    pub fn vec3(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }
    pub fn unit_vector(&mut self) -> Vec3 {
        loop {
            let v = self.vec3(-1.0, 1.0);
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }
}

/// `n` random triangles of size up to `size` inside the unit cube.
pub fn soup(n: usize, size: f32, seed: u64) -> Vec<Triangle> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let c = rng.vec3(0.0, 1.0);
            Triangle::new(
                c + rng.vec3(-size, size),
                c + rng.vec3(-size, size),
                c + rng.vec3(-size, size),
            )
        })
        .collect()
}

/// A flat `n × n` grid of quads (2 triangles each) in the plane y = 0 over
/// [0, 1]², vertices shared exactly between neighbours.
pub fn flat_grid(n: usize) -> Vec<Triangle> {
    let p = |i: usize, j: usize| Vec3::new(i as f32 / n as f32, 0.0, j as f32 / n as f32);
    let mut t = Vec::new();
    for i in 0..n {
        for j in 0..n {
            t.push(Triangle::new(p(i, j), p(i + 1, j), p(i + 1, j + 1)));
            t.push(Triangle::new(p(i, j), p(i + 1, j + 1), p(i, j + 1)));
        }
    }
    t
}

/// Rays from random points around the unit cube towards random points in it,
/// plus rays starting inside in random directions.
pub fn random_rays(n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|i| {
            if i % 2 == 0 {
                let o = Vec3::splat(0.5) + rng.unit_vector() * 2.0;
                let target = rng.vec3(0.0, 1.0);
                Ray::infinite(o, (target - o).normalize())
            } else {
                Ray::infinite(rng.vec3(0.0, 1.0), rng.unit_vector())
            }
        })
        .collect()
}

/// Rays that the defined result "no hit" answers without traversal: zero
/// and NaN direction, infinite origin, an empty interval.
pub fn invalid_rays() -> Vec<Ray> {
    let o = Vec3::new(0.1, 0.2, -3.0);
    vec![
        Ray::new(o, Vec3::ZERO, 0.0, f32::INFINITY),
        Ray::new(o, Vec3::new(f32::NAN, 0.0, 1.0), 0.0, f32::INFINITY),
        Ray::new(Vec3::new(f32::INFINITY, 0.0, 0.0), Vec3::Z, 0.0, 1.0),
        Ray::new(o, Vec3::Z, 2.0, 1.0),
    ]
}

/// Axis-parallel rays with every combination of ±0 in the other components.
pub fn axis_rays(n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = Rng::new(seed);
    let mut rays = Vec::new();
    for i in 0..n {
        let axis = i % 3;
        let neg = (i / 3) % 2 == 1;
        let z0 = if (i / 6) % 2 == 0 { 0.0 } else { -0.0 };
        let z1 = if (i / 12) % 2 == 0 { 0.0 } else { -0.0 };
        let mut d = [z0, z1, z0];
        d[axis] = if neg { -1.0 } else { 1.0 };
        let mut o = rng.vec3(0.0, 1.0).to_array();
        o[axis] = if neg { 2.0 } else { -1.0 };
        rays.push(Ray::infinite(Vec3::from_array(o), Vec3::from_array(d)));
    }
    rays
}

/// How far (in barycentric units) from an edge a disagreement may be before
/// it counts as a real error rather than f32-versus-f64 rounding.
pub const EDGE_EPS: f64 = 1e-4;
/// Relative t error accepted against the reference, as `T_TOL · max(1, t)`.
pub const T_TOL: f64 = 1e-5;
/// Further t error accepted per unit of the triangle's extent as seen from
/// the ray origin. The watertight and Möller–Trumbore tests compute t from
/// products of vertex coordinates relative to the origin, so their absolute
/// error scales with `max |v − o|`, not with t: a ray hitting a huge floor
/// quad close to its origin (the stadium) carries the floor's rounding.
/// A few ulps (ε = 6e-8) of that scale are allowed.
pub const SCALE_TOL: f64 = 1e-6;

/// First-order bounds on the rounding errors of what the f32 watertight
/// test (Woop, Benthin and Wald 2013) computes for one ray on one triangle,
/// evaluated in f64 on the f32 inputs by [`watertight_bounds`].
///
/// The test computes the edge functions `eᵢ`, `det = Σ eᵢ`, the
/// barycentrics `bᵢ = eᵢ / det` and `t = Σ eᵢ zᵢ / det` from the vertices'
/// sheared coordinates `(xᵢ, yᵢ)` and depths `zᵢ` in ray space. Let each
/// `eᵢ` carry an error of at most `δE` (the form of the bound of Pharr,
/// Jakob and Humphreys, PBRT 3rd ed., §3.9.6). Then, exactly,
/// `b'ᵢ − bᵢ = (δeᵢ − b'ᵢ Σ δeⱼ) / det` and `t' − t = Σ δeᵢ (zᵢ − t') / det`.
///
/// The sheared `x = p[kx] − sx p[kz]` is rounded in the translation, the
/// shear's quotient, its product and the difference: `δx = γ₅ max (|p[kx]| +
/// |sx p[kz]|)` over the vertices, with the *unscaled* `p[kz]`. (PBRT's
/// `γ₅ (max |x| + max |z|)` takes the scaled depth there, which matches only
/// for unit directions; the bound here does not change with the
/// direction's length, as the f32 error does not.)
///
/// `det` is twice the triangle's area projected along the ray, so both
/// bounds grow as a ray grazes the triangle: there f32 cannot pin the hit
/// down, however the test is written. Property runs found a ray 1.1° off a
/// triangle's plane hitting at a vertex with a t error of 1.8e-5, and a
/// near miss 2.3e-4 inside an edge. For a head-on ray at distance 1 on a
/// unit right triangle the bounds are about 1e-6 (t) and 3e-6 (barycentric),
/// well inside `T_TOL` and `EDGE_EPS` (`tests/stress.rs` checks this).
#[derive(Clone, Copy, Debug)]
pub struct WatertightBounds {
    /// `δE · Σ |zᵢ − t| / |det|`, plus the depths' own rounding
    /// `(γ₃ max |z| + δz) Σ |eᵢ| / |det|`, the rounding of `det`'s sum
    /// `γ₂ |t| Σ |eᵢ| / |det|` and of `t = T · (1 / det)`, `γ₂ |t|`.
    pub t: f64,
    /// `4 δE / |det|`: the bound on each barycentric, for `|b'ᵢ| ≤ 1`.
    pub barycentric: f64,
}

/// `γ(n) = nε / (1 − nε)` with ε = 2⁻²⁴, the f32 unit roundoff: the bound
/// on the relative error of `n` rounded operations (Higham 2002, §3.1).
fn gamma(n: f64) -> f64 {
    let eps = f32::EPSILON as f64 / 2.0;
    n * eps / (1.0 - n * eps)
}

/// The [`WatertightBounds`] of `ray` on `tri`. In the reference's
/// [`ShearFrame`], so `det` is the reference's own: non-zero wherever the
/// reference hits. Where it is zero (a ray exactly in the triangle's plane)
/// the bounds are infinite or NaN; NaN makes no excuse.
pub fn watertight_bounds(tri: &Triangle, ray: &Ray) -> WatertightBounds {
    let frame = ShearFrame::new(ray.dir.as_dvec3());
    let [kx, ky, kz] = frame.axes;
    let rel = tri.vertices().map(|v| v.as_dvec3() - ray.origin.as_dvec3());
    let max_of = |f: &dyn Fn(&glam::DVec3) -> f64| rel.iter().map(f).fold(0.0, f64::max);
    // Magnitudes of the shear's two terms, per axis.
    let shear_x = max_of(&|p| p[kx].abs() + (frame.sx * p[kz]).abs());
    let shear_y = max_of(&|p| p[ky].abs() + (frame.sy * p[kz]).abs());
    let sheared = rel.map(|p| {
        let (x, y) = frame.shear(p);
        glam::DVec3::new(x, y, frame.sz * frame.depth(p))
    });
    let max_sheared = |f: fn(&glam::DVec3) -> f64| sheared.iter().map(f).fold(0.0, f64::max);
    let max_x = max_sheared(|p| p.x.abs());
    let max_y = max_sheared(|p| p.y.abs());
    let max_z = max_sheared(|p| p.z.abs());
    let [a, b, c] = sheared;
    let e = [
        c.x * b.y - c.y * b.x,
        a.x * c.y - a.y * c.x,
        b.x * a.y - b.y * a.x,
    ];
    let det = e[0] + e[1] + e[2];
    let delta_z = gamma(3.0) * max_z;
    let delta_x = gamma(5.0) * shear_x;
    let delta_y = gamma(5.0) * shear_y;
    let delta_e = 2.0 * (gamma(2.0) * max_x * max_y + delta_y * max_x + delta_x * max_y);
    let t = (e[0] * a.z + e[1] * b.z + e[2] * c.z) / det;
    let spread = (a.z - t).abs() + (b.z - t).abs() + (c.z - t).abs();
    let sum_e = e.iter().map(|x| x.abs()).sum::<f64>();
    WatertightBounds {
        t: (delta_e * spread + (gamma(3.0) * max_z + delta_z + gamma(2.0) * t.abs()) * sum_e)
            / det.abs()
            + gamma(2.0) * t.abs(),
        barycentric: 4.0 * delta_e / det.abs(),
    }
}

/// `max |v − o|` over a triangle's vertices (max norm).
pub fn scale_from(tri: &Triangle, origin: Vec3) -> f64 {
    tri.vertices()
        .iter()
        .map(|v| (*v - origin).abs().max_element() as f64)
        .fold(0.0, f64::max)
}

/// Checks one accelerator's hits against the reference, ray by ray.
/// - Where both hit the same triangle (or tie), t must agree within
///   `T_TOL · max(1, t) + SCALE_TOL · scale` plus the
///   [`WatertightBounds`] t bound, which matters only for grazing rays.
/// - A hit/miss disagreement or a different triangle is accepted only as
///   rounding: where the ray passes within `EDGE_EPS` plus the
///   [`WatertightBounds`] barycentric bound of an edge (of the
///   reference triangle, or of the accelerator's), or where the contested hit
///   lies at the ray's origin (`t ≤ SCALE_TOL · scale` plus the t bound: a
///   ray starting on a surface, where `tmin = 0` is exclusive and f32 and
///   f64 round t to either side of 0). At most `max_excused_share` of the
///   rays may need an excuse.
///
/// Returns the number of excused rays.
pub fn check_agreement(
    what: &str,
    tris: &[Triangle],
    rays: &[Ray],
    hits: &[Option<Hit>],
    refs: &[Option<RefHit>],
    max_excused_share: f64,
) -> usize {
    let edge_eps =
        |prim: u32, ray: &Ray| EDGE_EPS + watertight_bounds(&tris[prim as usize], ray).barycentric;
    let near_edge_f32 = |h: &Hit, ray: &Ray| {
        let (u, v) = (h.u as f64, h.v as f64);
        (1.0 - u - v).min(u).min(v) < edge_eps(h.prim, ray)
    };
    let near_edge_ref = |r: &RefHit, ray: &Ray| r.edge_distance() < edge_eps(r.prim, ray);
    let at_origin = |prim: u32, t: f64, ray: &Ray| {
        let tri = &tris[prim as usize];
        t <= SCALE_TOL * scale_from(tri, ray.origin).max(1.0) + watertight_bounds(tri, ray).t
    };
    let mut excused = 0;
    for (i, ((ray, h), r)) in rays.iter().zip(hits).zip(refs).enumerate() {
        match classify(h.as_ref(), r.as_ref()) {
            Agreement::BothMiss => {}
            Agreement::Agree { .. } => {
                let (h, r) = (h.unwrap(), r.unwrap());
                let err = (h.t as f64 - r.t).abs();
                let scale = scale_from(&tris[r.prim as usize], ray.origin);
                let allowed = T_TOL * r.t.max(1.0)
                    + SCALE_TOL * scale
                    + watertight_bounds(&tris[r.prim as usize], ray).t;
                assert!(
                    err <= allowed,
                    "{what}: ray {i} t error {err:e} > {allowed:e} ({h:?} vs {r:?})"
                );
            }
            Agreement::WrongTriangle { t_err } => {
                let (h, r) = (h.unwrap(), r.unwrap());
                assert!(
                    near_edge_f32(&h, ray)
                        || near_edge_ref(&r, ray)
                        || at_origin(h.prim, h.t as f64, ray)
                        || at_origin(r.prim, r.t, ray),
                    "{what}: ray {i} {ray:?} hit {h:?}, reference {r:?} (t error {t_err:e})"
                );
                excused += 1;
            }
            Agreement::ExtraHit => {
                let h = h.unwrap();
                assert!(
                    near_edge_f32(&h, ray) || at_origin(h.prim, h.t as f64, ray),
                    "{what}: ray {i} {ray:?} extra hit {h:?} on {:?}",
                    tris[h.prim as usize]
                );
                excused += 1;
            }
            Agreement::MissedHit => {
                let r = r.unwrap();
                assert!(
                    near_edge_ref(&r, ray) || at_origin(r.prim, r.t, ray),
                    "{what}: ray {i} {ray:?} missed reference hit {r:?} on {:?}",
                    tris[r.prim as usize]
                );
                excused += 1;
            }
        }
    }
    assert!(
        excused as f64 <= max_excused_share * rays.len() as f64,
        "{what}: {excused} of {} rays needed an excuse",
        rays.len()
    );
    excused
}

/// Reference hits for a ray set.
pub fn reference_hits(reference: &Reference<Triangle>, rays: &[Ray]) -> Vec<Option<RefHit>> {
    rays.iter().map(|r| reference.closest_hit(r)).collect()
}

/// Volley's own accelerators (not the comparison rows) that this build
/// constructs for scenes of `kind`, whose spec passes `keep`, as names.
pub fn volley_names(
    kind: volley::accel::PrimKind,
    keep: impl Fn(&volley::accel::AccelSpec) -> bool,
) -> Vec<String> {
    volley::accel::registry()
        .specs(kind)
        .filter(|s| !s.family().is_comparison() && keep(s))
        .map(|s| s.to_string())
        .collect()
}

/// One of each kernel: the sign-ordered SAH BVH of every traversal shape
/// and test, every grid, and the list.
pub fn one_of_each_kernel(spec: &volley::accel::AccelSpec) -> bool {
    use volley::accel::{AccelSpec, spec::Order};
    match spec {
        AccelSpec::Bvh(b) => b.builder == volley::bvh::Builder::Sah && b.order == Order::Sign,
        _ => true,
    }
}

/// The parsed spec of a complete accelerator name.
pub fn spec_of(name: &str) -> volley::accel::AccelSpec {
    volley::accel::AccelSpec::parse_full(name).unwrap_or_else(|| panic!("{name}: not a name"))
}

/// Whether the named accelerator uses the watertight test.
pub fn is_watertight(name: &str) -> bool {
    spec_of(name).test() == Some(volley::accel::Test::Watertight)
}

/// Rays from uniform points inside the box `b`, in uniform directions.
pub fn inside_rays(b: &volley::aabb::Aabb, n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let o = b.min + (b.max - b.min) * Vec3::new(rng.f32(), rng.f32(), rng.f32());
            Ray::infinite(o, rng.unit_vector())
        })
        .collect()
}

/// A hit as the bits that must agree: instance, triangle, and `t`, `u`,
/// `v` bit for bit.
pub fn hit_bits(h: &Option<volley::ray::Hit>) -> Option<(u32, u32, u32, u32, u32)> {
    h.map(|h| {
        (
            h.instance,
            h.prim,
            h.t.to_bits(),
            h.u.to_bits(),
            h.v.to_bits(),
        )
    })
}

/// Every batch call of `accel` (its rays as a list, as an image, as a
/// stream with its SoA form, and occlusion) gives `want`, the single-ray
/// hits: same instance, triangle and `t`, `u`, `v` bits.
pub fn assert_batch_calls_give(
    what: &str,
    accel: &dyn volley::accel::Accelerator,
    rays: &[Ray],
    want: &[Option<volley::ray::Hit>],
) {
    use volley::packet::{RaySoA, RayStream};
    let bits = hit_bits;
    let check = |call: &str, got: &[Option<volley::ray::Hit>]| {
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert_eq!(bits(g), bits(w), "{what}, {call}: ray {i}");
        }
    };
    let mut got = vec![None; rays.len()];
    accel.trace(rays, &mut got);
    check("trace", &got);
    let width = (2..=64)
        .rev()
        .find(|w| rays.len().is_multiple_of(*w))
        .unwrap_or(1);
    accel.trace_image(rays, width, &mut got);
    check("trace_image", &got);
    let soa = RaySoA::new(rays, None);
    let stream = RayStream::new(rays, &soa);
    accel.trace_stream(&stream, None, &mut got);
    check("trace_stream", &got);
    let mut occluded = vec![false; rays.len()];
    accel.occluded_stream(&stream, None, &mut occluded);
    for (i, (o, w)) in occluded.iter().zip(want).enumerate() {
        assert_eq!(*o, w.is_some(), "{what}, occluded_stream: ray {i}");
    }
}
