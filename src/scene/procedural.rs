//! Procedural scenes: no files, and deterministic (the same call gives the
//! same primitives, bit for bit). Geometry is computed in f64 and rounded to
//! f32 once per vertex; a vertex shared by several triangles of one mesh is
//! computed once, so neighbouring triangles hold exactly equal vertices and
//! the meshes are closed.

use crate::aabb::Aabb;
use crate::geometry::{Primitive, Sphere, Triangle};
use glam::{DVec3, Vec3};
use std::collections::HashMap;

/// Level of the `flake` and `flake-spheres` scenes: 1 + 9 + 81 + 729 = 820 spheres.
pub const FLAKE_LEVEL: u32 = 3;
/// Icosphere subdivisions of the `flake` scene: 80 triangles per sphere.
pub const FLAKE_SUBDIV: u32 = 1;
/// Size ratio of the `stadium` scene: stadium diagonal / object diagonal.
pub const STADIUM_RATIO: f32 = 2500.0;
/// Triangle count of the `soup` scene.
pub const SOUP_TRIANGLES: usize = 100_000;
/// Seed of the `soup` scene.
pub const SOUP_SEED: u64 = 0x5eed;

/// A small PCG32 generator (O'Neill 2014, XSH-RR output on a 64-bit LCG):
/// deterministic and platform-independent, for procedural scenes.
#[derive(Clone, Debug)]
pub struct Pcg32 {
    state: u64,
    inc: u64,
}

impl Pcg32 {
    const MUL: u64 = 6364136223846793005;

    /// A generator for `seed` on stream `stream` (different streams give
    /// independent sequences for the same seed).
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut rng = Pcg32 {
            state: 0,
            inc: (stream << 1) | 1,
        };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(seed);
        rng.next_u32();
        rng
    }

    /// The next 32 random bits.
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(Self::MUL).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }

    /// Uniform in `[0, 1)`, with 24 random bits (every value exact in f32).
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }

    /// Uniform in `[lo, hi)` (up to rounding).
    pub fn range_f32(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next_f32()
    }
}

// ---------------------------------------------------------------------------
// Icospheres

/// A unit icosphere as shared vertices and counter-clockwise (outward) faces:
/// the icosahedron, each face split into four `subdiv` times, one shared
/// vertex per edge midpoint.
pub fn unit_icosphere(subdiv: u32) -> (Vec<DVec3>, Vec<[usize; 3]>) {
    let phi = (1.0 + 5f64.sqrt()) / 2.0;
    let mut verts: Vec<DVec3> = [
        (-1.0, phi, 0.0),
        (1.0, phi, 0.0),
        (-1.0, -phi, 0.0),
        (1.0, -phi, 0.0),
        (0.0, -1.0, phi),
        (0.0, 1.0, phi),
        (0.0, -1.0, -phi),
        (0.0, 1.0, -phi),
        (phi, 0.0, -1.0),
        (phi, 0.0, 1.0),
        (-phi, 0.0, -1.0),
        (-phi, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut faces = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdiv {
        // One midpoint per edge, shared by the edge's two triangles.
        let mut midpoints: HashMap<(usize, usize), usize> = HashMap::new();
        let mut mid = |a: usize, b: usize, verts: &mut Vec<DVec3>| {
            *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
                verts.push(((verts[a] + verts[b]) * 0.5).normalize());
                verts.len() - 1
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let ab = mid(a, b, &mut verts);
            let bc = mid(b, c, &mut verts);
            let ca = mid(c, a, &mut verts);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    (verts, faces)
}

fn emit_sphere(
    out: &mut Vec<Triangle>,
    unit: &(Vec<DVec3>, Vec<[usize; 3]>),
    center: DVec3,
    radius: f64,
) {
    let (verts, faces) = unit;
    let placed: Vec<Vec3> = verts
        .iter()
        .map(|&u| (center + radius * u).as_vec3())
        .collect();
    out.extend(
        faces
            .iter()
            .map(|&[a, b, c]| Triangle::new(placed[a], placed[b], placed[c])),
    );
}

/// A sphere as a closed icosphere: the icosahedron with each triangle split
/// into four `subdiv` times (20·4^subdiv triangles: 20, 80, 320, ...),
/// vertices on the sphere, faces counter-clockwise seen from outside.
pub fn icosphere(center: Vec3, radius: f32, subdiv: u32) -> Vec<Triangle> {
    let unit = unit_icosphere(subdiv);
    let mut out = Vec::with_capacity(unit.1.len());
    emit_sphere(&mut out, &unit, center.as_dvec3(), radius as f64);
    out
}

/// Each sphere as an [`icosphere`] of `subdiv` subdivisions, in sphere order.
pub fn tessellate_spheres(spheres: &[Sphere], subdiv: u32) -> Vec<Triangle> {
    let unit = unit_icosphere(subdiv);
    let mut out = Vec::with_capacity(unit.1.len() * spheres.len());
    for s in spheres {
        emit_sphere(&mut out, &unit, s.center.as_dvec3(), s.radius as f64);
    }
    out
}

// ---------------------------------------------------------------------------
// Sphere flake

/// An orthonormal pair perpendicular to unit `n` (Duff et al. 2017).
fn perpendiculars(n: DVec3) -> (DVec3, DVec3) {
    let sign = 1f64.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        DVec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        DVec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// Haines' SPD sphere flake ("balls"): a sphere of radius 1 at the origin
/// whose axis is +Y; each sphere has 9 children of a third of its radius
/// touching it, 6 around its equator (every 60°) and 3 at 60° elevation
/// towards its axis (every 120°, between the equator ones), each child's axis
/// pointing away from its parent; recursively `level` times. Depth-first
/// order, parent before children: (9^(level+1) − 1) / 8 spheres (820 for
/// level 3). At level 3 the flake spans x ∈ ±1.90, y ∈ [−1, 1.76],
/// z ∈ ±1.76.
pub fn sphere_flake(level: u32) -> Vec<Sphere> {
    fn grow(out: &mut Vec<Sphere>, center: DVec3, radius: f64, axis: DVec3, level: u32) {
        out.push(Sphere::new(center.as_vec3(), radius as f32));
        if level == 0 {
            return;
        }
        let (t, b) = perpendiculars(axis);
        let child = radius / 3.0;
        let ring = |azimuth_deg: f64, elevation_deg: f64| {
            let (sa, ca) = azimuth_deg.to_radians().sin_cos();
            let (se, ce) = elevation_deg.to_radians().sin_cos();
            ce * (ca * t + sa * b) + se * axis
        };
        let dirs = (0..6)
            .map(|k| ring(60.0 * k as f64, 0.0))
            .chain((0..3).map(|k| ring(30.0 + 120.0 * k as f64, 60.0)));
        for d in dirs {
            let d = d.normalize();
            grow(out, center + d * (radius + child), child, d, level - 1);
        }
    }
    let mut out = Vec::with_capacity(((9usize.pow(level + 1)) - 1) / 8);
    grow(&mut out, DVec3::ZERO, 1.0, DVec3::Y, level);
    out
}

// ---------------------------------------------------------------------------
// Teapot in a stadium

/// A closed tube of radius `tube` around the (p, q) torus knot
/// `((2 + cos qt) cos pt, (2 + cos qt) sin pt, sin qt)` (p = 2, q = 3 is the
/// trefoil), lying in the XY plane around the Z axis, `segments` rings of
/// `sides` vertices: 2·segments·sides triangles, outward facing. The tube
/// frame is `side = T × Z`, never degenerate for a torus knot.
pub fn torus_knot(p: u32, q: u32, segments: u32, sides: u32, tube: f32) -> Vec<Triangle> {
    let (p, q) = (p as f64, q as f64);
    let (nu, nv) = (segments.max(3) as usize, sides.max(3) as usize);
    let curve = |t: f64| {
        let r = 2.0 + (q * t).cos();
        DVec3::new(r * (p * t).cos(), r * (p * t).sin(), (q * t).sin())
    };
    let tangent = |t: f64| {
        let r = 2.0 + (q * t).cos();
        let dr = -q * (q * t).sin();
        DVec3::new(
            dr * (p * t).cos() - r * p * (p * t).sin(),
            dr * (p * t).sin() + r * p * (p * t).cos(),
            q * (q * t).cos(),
        )
        .normalize()
    };
    let mut grid = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        let t = std::f64::consts::TAU * i as f64 / nu as f64;
        let (c, tan) = (curve(t), tangent(t));
        let side = tan.cross(DVec3::Z).normalize();
        let normal = side.cross(tan);
        for j in 0..nv {
            let phi = std::f64::consts::TAU * j as f64 / nv as f64;
            let offset = phi.cos() * side + phi.sin() * normal;
            grid.push((c + tube as f64 * offset).as_vec3());
        }
    }
    let at = |i: usize, j: usize| grid[(i % nu) * nv + (j % nv)];
    let mut out = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            out.push(Triangle::new(a, b, c));
            out.push(Triangle::new(a, c, d));
        }
    }
    out
}

/// Twelve outward triangles of a convex hexahedron from its four bottom and
/// four top corners (matching order around the side).
fn hexahedron(out: &mut Vec<Triangle>, bottom: [Vec3; 4], top: [Vec3; 4]) {
    let center = bottom.iter().chain(&top).copied().sum::<Vec3>() / 8.0;
    let mut quad = |a: Vec3, b: Vec3, c: Vec3, d: Vec3| {
        for t in [Triangle::new(a, b, c), Triangle::new(a, c, d)] {
            // Orient away from the centre (the box is convex).
            if t.normal().dot(centroid(&t) - center) < 0.0 {
                out.push(Triangle::new(t.v0, t.v2, t.v1));
            } else {
                out.push(t);
            }
        }
    };
    quad(bottom[0], bottom[1], bottom[2], bottom[3]);
    quad(top[0], top[1], top[2], top[3]);
    for k in 0..4 {
        let n = (k + 1) % 4;
        quad(bottom[k], bottom[n], top[n], top[k]);
    }
}

fn centroid(t: &Triangle) -> Vec3 {
    (t.v0 + t.v1 + t.v2) / 3.0
}

fn bounds(tris: &[Triangle]) -> Aabb {
    tris.iter()
        .fold(Aabb::EMPTY, |acc, t| acc.union(&t.bounds()))
}

/// The two parts of [`stadium`]: `(object, stadium)`.
///
/// The object is a trefoil-knot tube ([`torus_knot`] (2, 3), 1024 × 40,
/// tube radius 0.7, scaled by 0.1: 81,920 triangles, bounding-box diagonal
/// about 1) standing in the XY plane at the origin, facing +Z. The stadium
/// is a floor quad just below the object and, around an elliptical field, 8
/// tiers of 48 long thin bleacher boxes each plus 4 light towers (4,658
/// triangles), laid out on a base of 2000 × 150 × 1400 units and scaled so
/// that the stadium's bounding-box diagonal is `ratio` times the object's
/// (up to f32 rounding). The floor stays just below the object for every
/// ratio.
pub fn stadium_parts(ratio: f32) -> (Vec<Triangle>, Vec<Triangle>) {
    let object: Vec<Triangle> = torus_knot(2, 3, 1024, 40, 0.7)
        .into_iter()
        .map(|t| Triangle::new(t.v0 * 0.1, t.v1 * 0.1, t.v2 * 0.1))
        .collect();
    let ob = bounds(&object);
    let y0 = (ob.min.y - 0.01 * ob.diagonal()) as f64;

    // Base layout, scaled by s. Its bounding box is the floor in x and z and
    // floor to tower top in y: 2000 × 150 × 1400.
    let (half_x, half_z, height) = (1000.0f64, 700.0f64, 150.0f64);
    let base_diag = (4.0 * half_x * half_x + height * height + 4.0 * half_z * half_z).sqrt();
    let s = ratio as f64 * ob.diagonal() as f64 / base_diag;
    let at =
        |x: f64, y: f64, z: f64| Vec3::new((x * s) as f32, (y0 + y * s) as f32, (z * s) as f32);

    let mut stands = Vec::with_capacity(4658);
    // Floor, facing up.
    let (f0, f1, f2, f3) = (
        at(-half_x, 0.0, -half_z),
        at(half_x, 0.0, -half_z),
        at(half_x, 0.0, half_z),
        at(-half_x, 0.0, half_z),
    );
    stands.push(Triangle::new(f0, f3, f2));
    stands.push(Triangle::new(f0, f2, f1));

    // Bleachers: tier k is a ring of boxes between the ellipses with
    // semi-axes (900 + 10k, 600 + 10k) and 8 units further out, 1.5 thick, at
    // height 2 + 6k.
    const TIERS: usize = 8;
    const SEGMENTS: usize = 48;
    for k in 0..TIERS {
        let (a, b) = (900.0 + 10.0 * k as f64, 600.0 + 10.0 * k as f64);
        let (y_lo, y_hi) = (2.0 + 6.0 * k as f64, 3.5 + 6.0 * k as f64);
        for j in 0..SEGMENTS {
            let th0 = std::f64::consts::TAU * j as f64 / SEGMENTS as f64;
            let th1 = std::f64::consts::TAU * (j + 1) as f64 / SEGMENTS as f64;
            let ring = |th: f64, d: f64, y: f64| at((a + d) * th.cos(), y, (b + d) * th.sin());
            let corners = |y: f64| {
                [
                    ring(th0, 0.0, y),
                    ring(th1, 0.0, y),
                    ring(th1, 8.0, y),
                    ring(th0, 8.0, y),
                ]
            };
            hexahedron(&mut stands, corners(y_lo), corners(y_hi));
        }
    }
    // Light towers: 4 × 4 poles from the floor to the top of the box.
    for (sx, sz) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
        let (cx, cz) = (sx * 707.0, sz * 495.0);
        let corners = |y: f64| {
            [
                at(cx - 2.0, y, cz - 2.0),
                at(cx + 2.0, y, cz - 2.0),
                at(cx + 2.0, y, cz + 2.0),
                at(cx - 2.0, y, cz + 2.0),
            ]
        };
        hexahedron(&mut stands, corners(0.0), corners(height));
    }
    (object, stands)
}

/// The "teapot in a stadium" (Haines): a small dense object inside a large
/// sparse stadium whose bounding-box diagonal is `ratio` times the object's.
/// The object's triangles come first, then the stadium's; see
/// [`stadium_parts`] for the layout.
pub fn stadium(ratio: f32) -> Vec<Triangle> {
    let (mut object, stands) = stadium_parts(ratio);
    object.extend(stands);
    object
}

// ---------------------------------------------------------------------------
// A glass table in a cluttered room

/// An axis-aligned box as 12 outward triangles.
fn cuboid(out: &mut Vec<Triangle>, min: Vec3, max: Vec3) {
    let corner = |x: f32, z: f32, y: f32| Vec3::new(x, y, z);
    let ring = |y: f32| {
        [
            corner(min.x, min.z, y),
            corner(max.x, min.z, y),
            corner(max.x, max.z, y),
            corner(min.x, max.z, y),
        ]
    };
    hexahedron(out, ring(min.y), ring(max.y));
}

/// The height of the glass table's top surface.
pub const GLASS_TOP: f32 = 0.78;

/// The parts of the `glass-table` scene, in id order, as `(name, is
/// dielectric, triangles)`: a closed glass slab (1.6 × 0.04 × 1, its top at
/// [`GLASS_TOP`]) on four legs that stop 1 mm below it, in a closed 8 × 3 ×
/// 6 room with a bookshelf of 150 books, four chairs, 24 balls on the
/// floor, three knots on the shelf and a ball resting 1 mm above the glass:
/// 62,636 triangles. Only the slab is a dielectric; nothing touches it.
/// Deterministic.
pub fn glass_table_parts() -> Vec<(&'static str, bool, Vec<Triangle>)> {
    let mut parts = Vec::new();
    let mut glass = Vec::new();
    cuboid(
        &mut glass,
        Vec3::new(-0.8, GLASS_TOP - 0.04, -0.5),
        Vec3::new(0.8, GLASS_TOP, 0.5),
    );
    parts.push(("glass", true, glass));
    let mut legs = Vec::new();
    for (x, z) in [(-0.7, -0.4), (0.7, -0.4), (0.7, 0.4), (-0.7, 0.4)] {
        cuboid(
            &mut legs,
            Vec3::new(x - 0.025, 0.0, z - 0.025),
            Vec3::new(x + 0.025, GLASS_TOP - 0.041, z + 0.025),
        );
    }
    parts.push(("legs", false, legs));
    let mut room = Vec::new();
    cuboid(
        &mut room,
        Vec3::new(-4.0, 0.0, -3.0),
        Vec3::new(4.0, 3.0, 3.0),
    );
    parts.push(("room", false, room));
    // A bookshelf along the back wall: 5 boards, 30 books on each.
    let mut shelf = Vec::new();
    let mut rng = Pcg32::new(0x91a55, 1);
    for k in 0..5 {
        let y = 0.3 + 0.45 * k as f32;
        cuboid(
            &mut shelf,
            Vec3::new(-2.0, y - 0.03, -2.95),
            Vec3::new(2.0, y, -2.6),
        );
        let mut x = -1.95;
        for _ in 0..30 {
            let w = rng.range_f32(0.04, 0.09);
            let h = rng.range_f32(0.2, 0.38);
            cuboid(
                &mut shelf,
                Vec3::new(x, y + 0.001, -2.93),
                Vec3::new(x + w, y + 0.001 + h, rng.range_f32(-2.75, -2.65)),
            );
            x += w + 0.035;
        }
    }
    parts.push(("bookshelf", false, shelf));
    let mut chairs = Vec::new();
    for (x, z) in [(-1.3, 0.0), (1.3, 0.0), (0.0, -1.0), (0.0, 1.0)] {
        let c = Vec3::new(x, 0.0, z);
        cuboid(
            &mut chairs,
            c + Vec3::new(-0.22, 0.42, -0.22),
            c + Vec3::new(0.22, 0.46, 0.22),
        );
        for (dx, dz) in [(-0.2, -0.2), (0.18, -0.2), (0.18, 0.18), (-0.2, 0.18)] {
            let f = c + Vec3::new(dx, 0.0, dz);
            cuboid(&mut chairs, f, f + Vec3::new(0.02, 0.42, 0.02));
        }
        // The back: a thin board along the edge away from the table.
        let (lo, hi) = if x != 0.0 {
            let bx = x + x.signum() * 0.21;
            (
                Vec3::new(bx - 0.01, 0.46, z - 0.22),
                Vec3::new(bx + 0.01, 0.95, z + 0.22),
            )
        } else {
            let bz = z + z.signum() * 0.21;
            (
                Vec3::new(x - 0.22, 0.46, bz - 0.01),
                Vec3::new(x + 0.22, 0.95, bz + 0.01),
            )
        };
        cuboid(&mut chairs, lo, hi);
    }
    parts.push(("chairs", false, chairs));
    let mut balls = Vec::new();
    for _ in 0..24 {
        let r = rng.range_f32(0.1, 0.25);
        let (x, z) = loop {
            let (x, z) = (rng.range_f32(-3.6, 3.6), rng.range_f32(-2.2, 2.7));
            if x.abs() > 1.7 || z.abs() > 1.4 {
                break (x, z);
            }
        };
        balls.extend(icosphere(Vec3::new(x, r + 0.001, z), r, 3));
    }
    parts.push(("balls", false, balls));
    let mut knots = Vec::new();
    for k in 0..3 {
        let at = Vec3::new(-1.0 + k as f32, 2.4, -2.75);
        knots.extend(
            torus_knot(2, 3, 256, 16, 0.35)
                .into_iter()
                .map(|t| Triangle::new(t.v0 * 0.12 + at, t.v1 * 0.12 + at, t.v2 * 0.12 + at)),
        );
    }
    parts.push(("knots", false, knots));
    let r = 0.12;
    parts.push((
        "ball on the glass",
        false,
        icosphere(Vec3::new(0.2, GLASS_TOP + 0.001 + r, 0.1), r, 4),
    ));
    parts
}

// ---------------------------------------------------------------------------
// Triangle soup

/// `n` random triangles in the unit cube `[0, 1]³`: each has a uniform
/// random centre and half-size `h` uniform in `[0.002, 0.02)`, its vertices
/// uniform in the cube of half-size `h` around the centre, clamped to the
/// unit cube. Deterministic for a given `seed`.
pub fn triangle_soup(n: usize, seed: u64) -> Vec<Triangle> {
    let mut rng = Pcg32::new(seed, 0x50u64);
    let point = |rng: &mut Pcg32| Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
    (0..n)
        .map(|_| {
            let c = point(&mut rng);
            let h = rng.range_f32(0.002, 0.02);
            let mut vertex =
                || (c + (point(&mut rng) * 2.0 - 1.0) * h).clamp(Vec3::ZERO, Vec3::ONE);
            let (v0, v1, v2) = (vertex(), vertex(), vertex());
            Triangle::new(v0, v1, v2)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every directed edge appears once and its reverse once: closed and
    /// consistently oriented.
    fn assert_closed(tris: &[Triangle]) {
        let key = |v: Vec3| v.to_array().map(f32::to_bits);
        let mut edges: HashMap<([u32; 3], [u32; 3]), i32> = HashMap::new();
        for t in tris {
            let v = t.vertices();
            for k in 0..3 {
                *edges.entry((key(v[k]), key(v[(k + 1) % 3]))).or_default() += 1;
            }
        }
        for (&(a, b), &n) in &edges {
            assert_eq!(n, 1, "directed edge used {n} times");
            assert_eq!(edges.get(&(b, a)), Some(&1), "edge without its twin");
        }
    }

    fn signed_volume(tris: &[Triangle]) -> f64 {
        tris.iter()
            .map(|t| {
                let [a, b, c] = t.vertices().map(|v| v.as_dvec3());
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn pcg32_reference_values() {
        // First outputs of the PCG32 reference (pcg32-demo: seed 42, stream 54).
        let mut rng = Pcg32::new(42, 54);
        let got: Vec<u32> = (0..6).map(|_| rng.next_u32()).collect();
        assert_eq!(
            got,
            [
                0xa15c02b7, 0x7b47f409, 0xba1d3330, 0x83d2f293, 0xbfa4784b, 0xcbed606e
            ]
        );
    }

    #[test]
    fn icospheres_are_closed_and_outward() {
        for subdiv in 0..3 {
            let tris = icosphere(Vec3::new(1.0, 2.0, 3.0), 0.5, subdiv);
            assert_eq!(tris.len(), 20 * 4usize.pow(subdiv));
            assert_closed(&tris);
            let c = Vec3::new(1.0, 2.0, 3.0);
            for t in &tris {
                assert!(t.normal().dot(centroid(t) - c) > 0.0);
            }
        }
    }

    #[test]
    fn knot_and_boxes_are_closed_and_outward() {
        let knot = torus_knot(2, 3, 64, 8, 0.45);
        assert_closed(&knot);
        assert!(signed_volume(&knot) > 0.0);
        let mut boxes = Vec::new();
        let b = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 0.0, 2.0), Vec3::Z * 2.0];
        hexahedron(&mut boxes, b, b.map(|v| v + Vec3::Y));
        assert_closed(&boxes);
        assert!((signed_volume(&boxes) - 2.0).abs() < 1e-6);
    }

    #[test]
    fn flake_children_touch_and_do_not_overlap_siblings() {
        let s = sphere_flake(1);
        assert_eq!(s.len(), 10);
        for c in &s[1..] {
            let d = (c.center - s[0].center).length();
            assert!((d - (s[0].radius + c.radius)).abs() < 1e-5);
        }
        for (i, a) in s.iter().enumerate().skip(1) {
            for b in &s[i + 1..] {
                assert!((a.center - b.center).length() > a.radius + b.radius);
            }
        }
    }
}
