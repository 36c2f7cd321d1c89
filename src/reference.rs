//! The f64 reference: what every accelerator's error is measured against
//! (PROTOCOL.md, "Reference").
//!
//! Plain on purpose and never optimized beyond an f64 BVH to make large scenes
//! affordable: the closest hit in f64 with the watertight test of Woop,
//! Benthin and Wald 2013, over every primitive (brute force) or through a
//! median-split f64 BVH whose box test is padded so that it can only visit
//! more nodes, never fewer. The tests check the BVH path against brute force.

use crate::geometry::{Sphere, Triangle};
use crate::ray::{NO_INSTANCE, Ray};
use glam::{DAffine3, DVec3};

/// A reference hit: primitive id, distance and the barycentric weights of the
/// second and third vertex (for spheres, 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefHit {
    pub prim: u32,
    /// The instance of an instanced scene ([`InstancedReference`]);
    /// [`crate::ray::NO_INSTANCE`] otherwise.
    pub instance: u32,
    pub t: f64,
    pub b1: f64,
    pub b2: f64,
}

impl RefHit {
    /// Smallest barycentric weight: how close the hit is to an edge of its
    /// triangle (0 on an edge).
    pub fn edge_distance(&self) -> f64 {
        (1.0 - self.b1 - self.b2).min(self.b1).min(self.b2)
    }
}

/// A primitive the reference can intersect in f64.
pub trait RefPrimitive: Copy + Send + Sync {
    fn bounds_f64(&self) -> (DVec3, DVec3);
    /// `(t, b1, b2)` with `tmin < t <= tmax`.
    fn intersect_f64(&self, o: DVec3, d: DVec3, tmin: f64, tmax: f64) -> Option<(f64, f64, f64)>;
}

/// The ray frame of the watertight test (Woop, Benthin and Wald 2013) in
/// f64: the axis permutation that makes `z` the dominant axis of the
/// direction, and the shear and scale that map the ray to `+z`. The
/// reference intersects in it, and the tests' and the fuzz checks' rounding
/// analyses of the f32 test work in it.
#[derive(Clone, Copy, Debug)]
pub struct ShearFrame {
    /// `[kx, ky, kz]`: `kz` the dominant axis (ties towards the higher
    /// axis), then the next two cyclically.
    pub axes: [usize; 3],
    /// `d[kx] / d[kz]`, `d[ky] / d[kz]` and `1 / d[kz]`.
    pub sx: f64,
    pub sy: f64,
    pub sz: f64,
}

impl ShearFrame {
    pub fn new(d: DVec3) -> Self {
        let ad = d.abs();
        let kz = if ad.x > ad.y && ad.x > ad.z {
            0
        } else if ad.y > ad.z {
            1
        } else {
            2
        };
        let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
        ShearFrame {
            axes: [kx, ky, kz],
            sx: d[kx] / d[kz],
            sy: d[ky] / d[kz],
            sz: 1.0 / d[kz],
        }
    }

    /// The sheared `(x, y)` of a point given relative to the ray origin.
    pub fn shear(&self, p: DVec3) -> (f64, f64) {
        let [kx, ky, kz] = self.axes;
        (p[kx] - self.sx * p[kz], p[ky] - self.sy * p[kz])
    }

    /// The point's coordinate along the dominant axis (`p[kz]`, unscaled).
    pub fn depth(&self, p: DVec3) -> f64 {
        p[self.axes[2]]
    }
}

fn dv(v: glam::Vec3) -> DVec3 {
    v.as_dvec3()
}

impl RefPrimitive for Triangle {
    fn bounds_f64(&self) -> (DVec3, DVec3) {
        let (a, b, c) = (dv(self.v0), dv(self.v1), dv(self.v2));
        (a.min(b).min(c), a.max(b).max(c))
    }

    /// The watertight test in f64, double-sided. Zero-area triangles never
    /// hit ([`Triangle::is_degenerate`]): their edge functions are rounding
    /// noise, in f64 as in f32.
    fn intersect_f64(&self, o: DVec3, d: DVec3, tmin: f64, tmax: f64) -> Option<(f64, f64, f64)> {
        if self.is_degenerate() {
            return None;
        }
        let frame = ShearFrame::new(d);
        let a = dv(self.v0) - o;
        let b = dv(self.v1) - o;
        let c = dv(self.v2) - o;
        let ((ax, ay), (bx, by), (cx, cy)) = (frame.shear(a), frame.shear(b), frame.shear(c));
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 || det.is_nan() {
            return None;
        }
        let (sz, z) = (frame.sz, |p| frame.depth(p));
        let t = (u * sz * z(a) + v * sz * z(b) + w * sz * z(c)) / det;
        if t > tmin && t <= tmax {
            Some((t, v / det, w / det))
        } else {
            None
        }
    }
}

impl RefPrimitive for Sphere {
    fn bounds_f64(&self) -> (DVec3, DVec3) {
        let c = dv(self.center);
        let r = self.radius as f64;
        (c - r, c + r)
    }

    fn intersect_f64(&self, o: DVec3, d: DVec3, tmin: f64, tmax: f64) -> Option<(f64, f64, f64)> {
        let f = o - dv(self.center);
        let r = self.radius as f64;
        let a = d.dot(d);
        let b = -f.dot(d);
        let l = f + d * (b / a);
        let disc = r * r - l.dot(l);
        if !(disc >= 0.0) {
            return None;
        }
        let c = f.dot(f) - r * r;
        let q = b + b.signum() * (a * disc).sqrt();
        let (t0, t1) = {
            let (x, y) = (c / q, q / a);
            if x <= y { (x, y) } else { (y, x) }
        };
        [t0, t1]
            .into_iter()
            .find(|&t| t > tmin && t <= tmax)
            .map(|t| (t, 0.0, 0.0))
    }
}

#[derive(Clone, Copy, Debug)]
struct RefNode {
    lo: DVec3,
    hi: DVec3,
    /// Leaf: first primitive (in `order`); inner: right child (left is next).
    index: u32,
    /// Leaf: primitive count; inner: 0.
    count: u32,
}

/// The reference tracer over one scene's primitives.
pub struct Reference<P: RefPrimitive> {
    prims: Vec<P>,
    tree: RefTree,
}

/// Relative padding of the reference box test, far above f64 rounding of a
/// slab distance: the padded test can only accept more boxes.
const PAD: f64 = 1e-9;

/// A median-split f64 tree over boxes (4 per leaf), depth-first, and its
/// conservative walk.
struct RefTree {
    nodes: Vec<RefNode>,
    order: Vec<u32>,
}

impl RefTree {
    fn build(boxes: &[(DVec3, DVec3)]) -> RefTree {
        let mut order: Vec<u32> = (0..boxes.len() as u32).collect();
        let mut nodes = Vec::new();
        if !boxes.is_empty() {
            let mut stack = vec![(0usize, boxes.len(), None::<usize>)];
            while let Some((s, e, parent)) = stack.pop() {
                let me = nodes.len();
                if let Some(p) = parent {
                    let n: &mut RefNode = &mut nodes[p];
                    n.index = me as u32;
                }
                let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
                let (mut clo, mut chi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
                for &i in &order[s..e] {
                    let (a, b) = boxes[i as usize];
                    lo = lo.min(a);
                    hi = hi.max(b);
                    clo = clo.min((a + b) * 0.5);
                    chi = chi.max((a + b) * 0.5);
                }
                if e - s <= 4 {
                    nodes.push(RefNode {
                        lo,
                        hi,
                        index: s as u32,
                        count: (e - s) as u32,
                    });
                    continue;
                }
                let ext = chi - clo;
                let axis = if ext.x >= ext.y && ext.x >= ext.z {
                    0
                } else if ext.y >= ext.z {
                    1
                } else {
                    2
                };
                let mid = (e - s) / 2;
                order[s..e].select_nth_unstable_by(mid, |&a, &b| {
                    let ca = boxes[a as usize].0[axis] + boxes[a as usize].1[axis];
                    let cb = boxes[b as usize].0[axis] + boxes[b as usize].1[axis];
                    ca.total_cmp(&cb)
                });
                nodes.push(RefNode {
                    lo,
                    hi,
                    index: 0,
                    count: 0,
                });
                stack.push((s + mid, e, Some(me)));
                stack.push((s, s + mid, None));
            }
        }
        RefTree { nodes, order }
    }

    /// The closest of the hits `test(id, tmax)` gives over every item whose
    /// box the ray `o + t d`, `t` in `(tmin, tmax]`, may meet; `tmax`
    /// shrinks to each hit taken. `closer(new, best)` breaks ties.
    fn closest(
        &self,
        o: DVec3,
        d: DVec3,
        tmin: f64,
        mut tmax: f64,
        mut test: impl FnMut(u32, f64) -> Option<RefHit>,
    ) -> Option<RefHit> {
        let mut best: Option<RefHit> = None;
        if self.nodes.is_empty() {
            return None;
        }
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            let n = &self.nodes[i];
            if !box_hit(n.lo, n.hi, o, d, tmin, tmax) {
                continue;
            }
            if n.count > 0 {
                for k in n.index as usize..(n.index + n.count) as usize {
                    if let Some(h) = test(self.order[k], tmax)
                        && best.is_none_or(|b| closer(&h, &b))
                    {
                        tmax = h.t;
                        best = Some(h);
                    }
                }
            } else {
                stack.push(n.index as usize);
                stack.push(i + 1);
            }
        }
        best
    }
}

/// The closest-hit rule: smaller `t`, then the lower instance, then the
/// lower primitive id.
fn closer(a: &RefHit, b: &RefHit) -> bool {
    (a.t, a.instance, a.prim) < (b.t, b.instance, b.prim)
}

impl<P: RefPrimitive> Reference<P> {
    /// Builds the f64 BVH (median splits on the largest axis, 4 per leaf).
    pub fn new(prims: &[P]) -> Self {
        let boxes: Vec<(DVec3, DVec3)> = prims.iter().map(|p| p.bounds_f64()).collect();
        Reference {
            prims: prims.to_vec(),
            tree: RefTree::build(&boxes),
        }
    }

    pub fn len(&self) -> usize {
        self.prims.len()
    }

    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    /// Closest hit by testing every primitive.
    pub fn closest_hit_brute(&self, ray: &Ray) -> Option<RefHit> {
        let (o, d) = (dv(ray.origin), dv(ray.dir));
        let (tmin, mut tmax) = (ray.tmin as f64, ray.tmax as f64);
        let mut best: Option<RefHit> = None;
        for (i, p) in self.prims.iter().enumerate() {
            if let Some((t, b1, b2)) = p.intersect_f64(o, d, tmin, tmax) {
                // Equal t keeps the earlier (lower) id.
                if best.is_none_or(|b| t < b.t) {
                    best = Some(RefHit {
                        prim: i as u32,
                        instance: NO_INSTANCE,
                        t,
                        b1,
                        b2,
                    });
                    tmax = t;
                }
            }
        }
        best
    }

    /// Closest hit through the f64 BVH: the same answer as brute force.
    pub fn closest_hit(&self, ray: &Ray) -> Option<RefHit> {
        if !ray_is_traceable(ray) {
            return None;
        }
        self.closest_hit_f64(
            dv(ray.origin),
            dv(ray.dir),
            ray.tmin as f64,
            ray.tmax as f64,
        )
    }

    /// The closest hit of the f64 ray `o + t d`, `t` in `(tmin, tmax]`.
    pub fn closest_hit_f64(&self, o: DVec3, d: DVec3, tmin: f64, tmax: f64) -> Option<RefHit> {
        self.tree.closest(o, d, tmin, tmax, |id, tmax| {
            let (t, b1, b2) = self.prims[id as usize].intersect_f64(o, d, tmin, tmax)?;
            Some(RefHit {
                prim: id,
                instance: NO_INSTANCE,
                t,
                b1,
                b2,
            })
        })
    }
}

/// The f64 reference of an instanced scene: each mesh's [`Reference`] in
/// its own frame, and a tree over the instances' boxes in the scene's
/// frame. A ray enters an instance through the f64 inverse of its
/// transform (the transform itself exact from f32), so that `t` is the
/// scene's distance; hits name the instance and the mesh triangle's scene
/// id. Closest hit: smaller `t`, then the lower instance, then the lower
/// triangle id, as [`crate::ray::Hit::closer_than`].
pub struct InstancedReference {
    meshes: Vec<Reference<Triangle>>,
    /// The scene id of each mesh's first triangle.
    first: Vec<u32>,
    /// Per instance: its mesh and the map into the mesh's frame (`None`:
    /// the identity).
    placed: Vec<(u32, Option<DAffine3>)>,
    tree: RefTree,
}

impl InstancedReference {
    /// Over an instanced scene's meshes (`spans` of `tris`) and instances,
    /// which must be valid ([`crate::scene::Scene::validate`]).
    pub fn new(
        tris: &[Triangle],
        spans: &[crate::scene::ObjectSpan],
        instances: &[crate::bvh::instance::Instance],
    ) -> Self {
        let meshes: Vec<Reference<Triangle>> = spans
            .iter()
            .map(|s| Reference::new(&tris[s.ids.start as usize..s.ids.end as usize]))
            .collect();
        let mesh_box = |m: &Reference<Triangle>| {
            m.prims
                .iter()
                .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), t| {
                    let (a, b) = t.bounds_f64();
                    (lo.min(a), hi.max(b))
                })
        };
        let local_boxes: Vec<(DVec3, DVec3)> = meshes.iter().map(mesh_box).collect();
        let mut boxes = Vec::with_capacity(instances.len());
        let mut placed = Vec::with_capacity(instances.len());
        for inst in instances {
            let (lo, hi) = local_boxes[inst.object as usize];
            match inst.to_world {
                None => {
                    boxes.push((lo, hi));
                    placed.push((inst.object, None));
                }
                Some(m) => {
                    let m = crate::bvh::instance::exact(&m);
                    let (mut wlo, mut whi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
                    for k in 0..8 {
                        let pick =
                            |bit: usize, a: f64, b: f64| if k >> bit & 1 == 0 { a } else { b };
                        let c = m.transform_point3(DVec3::new(
                            pick(0, lo.x, hi.x),
                            pick(1, lo.y, hi.y),
                            pick(2, lo.z, hi.z),
                        ));
                        wlo = wlo.min(c);
                        whi = whi.max(c);
                    }
                    boxes.push((wlo, whi));
                    placed.push((inst.object, Some(m.inverse())));
                }
            }
        }
        InstancedReference {
            meshes,
            first: spans.iter().map(|s| s.ids.start).collect(),
            placed,
            tree: RefTree::build(&boxes),
        }
    }

    /// The closest hit of `ray` over every instance.
    pub fn closest_hit(&self, ray: &Ray) -> Option<RefHit> {
        if !ray_is_traceable(ray) {
            return None;
        }
        let (o, d) = (dv(ray.origin), dv(ray.dir));
        let tmin = ray.tmin as f64;
        self.tree
            .closest(o, d, tmin, ray.tmax as f64, |instance, tmax| {
                let (mesh, to_local) = self.placed[instance as usize];
                let (lo, ld) = match to_local {
                    None => (o, d),
                    Some(m) => (m.transform_point3(o), m.transform_vector3(d)),
                };
                let h = self.meshes[mesh as usize].closest_hit_f64(lo, ld, tmin, tmax)?;
                Some(RefHit {
                    prim: h.prim + self.first[mesh as usize],
                    instance,
                    ..h
                })
            })
    }
}

fn ray_is_traceable(ray: &Ray) -> bool {
    ray.validate().is_ok()
}

/// Padded f64 slab test with explicit handling of zero direction components.
fn box_hit(lo: DVec3, hi: DVec3, o: DVec3, d: DVec3, tmin: f64, tmax: f64) -> bool {
    let mut near = tmin;
    let mut far = tmax;
    for a in 0..3 {
        if d[a] == 0.0 {
            if o[a] < lo[a] || o[a] > hi[a] {
                return false;
            }
            continue;
        }
        let (mut t0, mut t1) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
        if t0 > t1 {
            std::mem::swap(&mut t0, &mut t1);
        }
        near = near.max(t0 - PAD * t0.abs());
        far = far.min(t1 + PAD * t1.abs());
    }
    near <= far + PAD * far.abs()
}
