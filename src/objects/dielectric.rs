//! The notes' shortcut for rays inside a closed dielectric with nothing in
//! it: such a ray is traced against the dielectric alone, where that is
//! proven to give the hit a full traversal gives, without the user saying
//! that nothing is inside.
//!
//! What is proven, once, at build time ([`prove`]):
//! - the object is **closed and consistently oriented**: every directed
//!   edge (vertices compared by bit pattern) appears once, and its reverse
//!   once; its signed volume gives which side is inside;
//! - **nothing else is inside or near it**: every triangle of every other
//!   object whose box comes within the margin of the dielectric's box lies
//!   beyond one of the dielectric's face planes by more than the margin,
//!   which for a convex dielectric means outside it (convexity is checked:
//!   every vertex lies behind every face plane). A dielectric that is not
//!   convex is proven empty only when no other triangle comes near its box.
//!
//! Per ray ([`Shortcut::exit`]): a ray whose origin lies in the dielectric's
//! box (and, where the proof took the face planes, behind every one of
//! them) is traced against the dielectric; if its closest hit there is on a
//! face's back (the ray leaves through it), the origin was inside, since
//! along a ray from outside a closed surface the first crossing enters. With
//! nothing else within the margin of the dielectric, no other triangle lies
//! between the origin and that exit, so the exit is the scene's closest
//! hit. Otherwise (a front face, no hit, or a grazing hit whose side the
//! f64 normal cannot tell) the ray is traced through the whole scene, as
//! it would be without the shortcut.

use super::SceneObject;
use crate::aabb::Aabb;
use crate::bvh::instance::Object;
use crate::bvh::wide::BlockTest;
use crate::geometry::{Primitive, Triangle};
use crate::ray::{Hit, Ray};
use glam::DVec3;
use std::collections::HashMap;

/// Relative gap the emptiness proof demands between the dielectric and
/// every other triangle, in units of the dielectric's box diagonal: far
/// above the f32 rounding of a ray–triangle distance (about 10⁻⁷ of the
/// coordinates' magnitude), so no other triangle can be reported between
/// an origin inside and the exit.
pub const MARGIN: f64 = 1e-5;

/// Most face planes the convexity check and the emptiness proof take on
/// (their cost is planes × vertices and planes × nearby triangles).
pub const MAX_PLANES: usize = 256;

/// Why a dielectric gets no shortcut.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("triangle {triangle} is degenerate (no normal)")]
    Degenerate { triangle: u32 },
    #[error(
        "not closed: the edge of triangle {triangle} from vertex {from} is used {count} times in its direction and {reverse} in the other (a closed, consistently oriented mesh has 1 and 1)"
    )]
    NotClosed {
        triangle: u32,
        from: usize,
        count: u32,
        reverse: u32,
    },
    #[error("encloses no volume (signed volume {volume:e})")]
    NoVolume { volume: f64 },
    #[error(
        "not convex (a vertex of triangle {triangle} lies {by:e} beyond another face's plane), and triangle {other} of object {object:?} comes within the margin of its box"
    )]
    NotConvex {
        triangle: u32,
        by: f64,
        object: String,
        other: u32,
    },
    #[error(
        "{planes} face planes, more than the {MAX_PLANES} the emptiness proof takes on, and triangle {other} of object {object:?} comes within the margin of its box"
    )]
    TooManyPlanes {
        planes: usize,
        object: String,
        other: u32,
    },
    #[error(
        "not proven empty: triangle {other} of object {object:?} is not beyond any face plane by the margin ({margin:e})"
    )]
    NotEmpty {
        object: String,
        other: u32,
        margin: f64,
    },
}

/// A face plane: `n · x = d`, `n` pointing out of the dielectric.
#[derive(Clone, Copy, Debug)]
struct Plane {
    n: DVec3,
    d: f64,
}

impl Plane {
    fn distance(&self, p: DVec3) -> f64 {
        self.n.dot(p) - self.d
    }
}

/// A proven dielectric: its box, its triangles' outward normals and, when
/// emptiness took the face planes, the planes.
#[derive(Clone, Debug)]
pub struct Proof {
    bounds: Aabb,
    /// Outward unit normals, by local triangle id.
    normals: Vec<DVec3>,
    /// The face planes, when other triangles lie in the box outside the
    /// dielectric: a ray must start behind all of them.
    planes: Vec<Plane>,
    /// How the emptiness was shown, for `stats`.
    pub how: String,
}

/// Proves that rays starting inside `tris` (a dielectric, the scene's ids
/// `first_id..`) may be traced against it alone, given the scene's other
/// objects `others` (`(name, triangles, first id)`).
pub fn prove<'a>(
    tris: &[Triangle],
    first_id: u32,
    others: impl Iterator<Item = (&'a str, &'a [Triangle], u32)> + Clone,
) -> Result<Proof, Refusal> {
    let dv = |t: &Triangle| [t.v0.as_dvec3(), t.v1.as_dvec3(), t.v2.as_dvec3()];
    let id = |k: usize| first_id + k as u32;
    // Closed and consistently oriented.
    let key = |v: glam::Vec3| v.to_array().map(f32::to_bits);
    let mut edges: HashMap<([u32; 3], [u32; 3]), u32> = HashMap::new();
    for t in tris {
        let v = t.vertices();
        for e in 0..3 {
            *edges.entry((key(v[e]), key(v[(e + 1) % 3]))).or_default() += 1;
        }
    }
    let mut normals = Vec::with_capacity(tris.len());
    let mut volume = 0.0;
    for (k, t) in tris.iter().enumerate() {
        let v = t.vertices();
        for e in 0..3 {
            let (a, b) = (key(v[e]), key(v[(e + 1) % 3]));
            let count = edges.get(&(a, b)).copied().unwrap_or(0);
            let reverse = edges.get(&(b, a)).copied().unwrap_or(0);
            if count != 1 || reverse != 1 {
                return Err(Refusal::NotClosed {
                    triangle: id(k),
                    from: e,
                    count,
                    reverse,
                });
            }
        }
        let [a, b, c] = dv(t);
        let n = (b - a).cross(c - a);
        if !(n.length() > 0.0) {
            return Err(Refusal::Degenerate { triangle: id(k) });
        }
        volume += a.dot(b.cross(c)) / 6.0;
        normals.push(n.normalize());
    }
    if !(volume.abs() > 0.0) {
        return Err(Refusal::NoVolume { volume });
    }
    if volume < 0.0 {
        normals.iter_mut().for_each(|n| *n = -*n);
    }
    let bounds = crate::geometry::bounds_of(tris);
    let margin = MARGIN * bounds.diagonal() as f64;
    let pad = glam::Vec3::splat(2.0 * margin as f32);
    let near = Aabb::new(bounds.min - pad, bounds.max + pad);
    let mut nearby = others.clone().flat_map(|(name, ts, first)| {
        ts.iter()
            .enumerate()
            .filter(move |(_, t)| overlaps(&t.bounds(), &near))
            .map(move |(k, t)| (name, first + k as u32, t))
    });
    let Some((object, other, _)) = nearby.next() else {
        return Ok(Proof {
            bounds,
            normals,
            planes: Vec::new(),
            how: "closed; no other triangle comes near its box".into(),
        });
    };

    // Someone is near: prove each nearby triangle outside a face plane.
    let mut planes: Vec<Plane> = Vec::new();
    for (t, n) in tris.iter().zip(&normals) {
        let p = Plane {
            n: *n,
            d: n.dot(t.v0.as_dvec3()),
        };
        let same = |q: &Plane| q.n.dot(p.n) > 1.0 - 1e-12 && (q.d - p.d).abs() <= margin * 1e-3;
        if !planes.iter().any(same) {
            planes.push(p);
        }
        if planes.len() > MAX_PLANES {
            return Err(Refusal::TooManyPlanes {
                planes: planes.len(),
                object: object.to_string(),
                other,
            });
        }
    }
    let tolerance = margin * 1e-3;
    for (k, t) in tris.iter().enumerate() {
        for v in dv(t) {
            let by = planes
                .iter()
                .map(|p| p.distance(v))
                .fold(f64::NEG_INFINITY, f64::max);
            if by > tolerance {
                return Err(Refusal::NotConvex {
                    triangle: id(k),
                    by,
                    object: object.to_string(),
                    other,
                });
            }
        }
    }
    let nearby = others.flat_map(|(name, ts, first)| {
        ts.iter()
            .enumerate()
            .filter(move |(_, t)| overlaps(&t.bounds(), &near))
            .map(move |(k, t)| (name, first + k as u32, t))
    });
    let mut count = 0usize;
    for (name, other, t) in nearby {
        count += 1;
        let vs = dv(t);
        let separated = planes
            .iter()
            .any(|p| vs.iter().all(|&v| p.distance(v) > margin));
        if !separated {
            return Err(Refusal::NotEmpty {
                object: name.to_string(),
                other,
                margin,
            });
        }
    }
    let faces = planes.len();
    Ok(Proof {
        bounds,
        normals,
        planes,
        how: format!(
            "closed and convex ({faces} face planes); the {count} other triangles near its box lie beyond a face plane by more than {margin:.2e}"
        ),
    })
}

fn overlaps(a: &Aabb, b: &Aabb) -> bool {
    a.min.cmple(b.max).all() && b.min.cmple(a.max).all()
}

/// A proven dielectric with its own structure, for rays that start inside.
pub struct Shortcut<I: BlockTest> {
    pub object: SceneObject<I>,
    pub proof: Proof,
    /// The scene's name of the object.
    pub name: String,
}

impl<I: BlockTest> Shortcut<I> {
    /// The scene's closest hit of `ray` if the ray starts inside the
    /// dielectric (its exit); `None`: trace the whole scene.
    #[inline]
    pub fn exit(&self, ray: &Ray) -> Option<Hit> {
        let b = &self.proof.bounds;
        if !(ray.origin.cmpge(b.min).all() && ray.origin.cmple(b.max).all()) {
            return None;
        }
        // Where other triangles lie in the box (outside the dielectric), a
        // ray that starts outside could graze the dielectric's silhouette
        // and tie there on a back face: the origin must be behind every
        // face plane, so the ray starts inside.
        let o = ray.origin.as_dvec3();
        if self.proof.planes.iter().any(|p| p.distance(o) > 0.0) {
            return None;
        }
        let hit = self.object.trace::<false>(ray)?;
        let n = self.proof.normals[(hit.prim - self.object.first_id) as usize];
        let d = ray.dir.as_dvec3();
        // Leaves through a back face, by a margin the f64 normal is sure of.
        (n.dot(d) > 1e-9 * d.length()).then_some(hit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn cube(min: Vec3, max: Vec3) -> Vec<Triangle> {
        let c = |x: bool, y: bool, z: bool| {
            Vec3::new(
                if x { max.x } else { min.x },
                if y { max.y } else { min.y },
                if z { max.z } else { min.z },
            )
        };
        let quads = [
            [
                c(false, false, false),
                c(false, true, false),
                c(true, true, false),
                c(true, false, false),
            ],
            [
                c(false, false, true),
                c(true, false, true),
                c(true, true, true),
                c(false, true, true),
            ],
            [
                c(false, false, false),
                c(true, false, false),
                c(true, false, true),
                c(false, false, true),
            ],
            [
                c(false, true, false),
                c(false, true, true),
                c(true, true, true),
                c(true, true, false),
            ],
            [
                c(false, false, false),
                c(false, false, true),
                c(false, true, true),
                c(false, true, false),
            ],
            [
                c(true, false, false),
                c(true, true, false),
                c(true, true, true),
                c(true, false, true),
            ],
        ];
        quads
            .iter()
            .flat_map(|[a, b, c, d]| [Triangle::new(*a, *b, *c), Triangle::new(*a, *c, *d)])
            .collect()
    }

    fn glass() -> Vec<Triangle> {
        cube(Vec3::ZERO, Vec3::new(2.0, 0.1, 1.0))
    }

    #[test]
    fn a_closed_box_alone_or_with_separated_neighbours_is_proven() {
        let g = glass();
        assert!(prove(&g, 0, std::iter::empty()).is_ok());
        let below = cube(Vec3::new(0.1, -1.0, 0.1), Vec3::new(0.2, -0.001, 0.2));
        let room = cube(Vec3::splat(-5.0), Vec3::splat(5.0));
        let others = [("leg", &below[..], 12), ("room", &room[..], 24)];
        let proof = prove(&g, 0, others.iter().copied()).unwrap();
        assert!(
            proof.how.contains("no other triangle comes near"),
            "{}",
            proof.how
        );
        // A ball with a cube in its box's corner, outside the ball: the
        // face planes separate them.
        let ball = crate::scene::icosphere(Vec3::ZERO, 1.0, 1);
        let corner = cube(Vec3::splat(0.75), Vec3::splat(0.85));
        let proof = prove(&ball, 0, [("corner", &corner[..], 80)].into_iter()).unwrap();
        assert!(
            proof.how.contains("convex (80 face planes)"),
            "{}",
            proof.how
        );
        assert!(
            proof.how.contains("the 12 other triangles"),
            "{}",
            proof.how
        );
        let touching = cube(Vec3::splat(0.5), Vec3::splat(0.85));
        assert!(prove(&ball, 0, [("corner", &touching[..], 80)].into_iter()).is_err());
        // Either orientation: the signed volume says which side is out.
        let flipped: Vec<Triangle> = g.iter().map(|t| Triangle::new(t.v0, t.v2, t.v1)).collect();
        assert!(prove(&flipped, 0, others.iter().copied()).is_ok());
    }

    #[test]
    fn an_open_mesh_is_refused_naming_the_edge() {
        let mut g = glass();
        g.remove(3);
        let err = prove(&g, 100, std::iter::empty()).unwrap_err();
        assert!(
            matches!(
                err,
                Refusal::NotClosed {
                    triangle: 100..=111,
                    count: 1,
                    reverse: 0,
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn something_inside_or_touching_is_refused_naming_it() {
        let g = glass();
        let inside = cube(Vec3::new(0.5, 0.02, 0.5), Vec3::new(0.6, 0.08, 0.6));
        let err = prove(&g, 0, [("pebble", &inside[..], 12)].into_iter()).unwrap_err();
        assert!(
            matches!(&err, Refusal::NotEmpty { object, other: 12, .. } if object == "pebble"),
            "{err}"
        );
        // Touching the bottom face: within the margin.
        let touching = cube(Vec3::new(0.1, -1.0, 0.1), Vec3::new(0.2, 0.0, 0.2));
        assert!(matches!(
            prove(&g, 0, [("leg", &touching[..], 12)].into_iter()),
            Err(Refusal::NotEmpty { .. })
        ));
    }

    #[test]
    fn a_concave_dielectric_is_proven_only_with_nothing_near() {
        // Two boxes sharing no vertex make a closed, non-convex mesh.
        let mut g = glass();
        g.extend(cube(Vec3::new(3.0, 0.0, 0.0), Vec3::new(4.0, 1.0, 1.0)));
        assert!(prove(&g, 0, std::iter::empty()).is_ok());
        let between = cube(Vec3::new(2.4, 0.0, 0.0), Vec3::new(2.6, 0.05, 0.1));
        let err = prove(&g, 0, [("between", &between[..], 24)].into_iter()).unwrap_err();
        assert!(matches!(err, Refusal::NotConvex { .. }), "{err}");
    }

    #[test]
    fn a_flat_closed_mesh_has_no_volume() {
        let a = Vec3::ZERO;
        let (b, c) = (Vec3::X, Vec3::Y);
        let flat = vec![Triangle::new(a, b, c), Triangle::new(a, c, b)];
        assert!(matches!(
            prove(&flat, 0, std::iter::empty()),
            Err(Refusal::NoVolume { .. })
        ));
    }
}
