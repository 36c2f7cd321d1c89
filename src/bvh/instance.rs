//! Two-level scenes: a top-level tree whose leaves are instances of other
//! structures, each with an optional affine transform.
//!
//! The top level is a binary SAH tree over the instances' boxes, widened
//! to [`TopLanes`] children per node, and walked by the same walk as a
//! one-level wide BVH ([`super::traverse`]); only its leaf test differs.
//! [`InstanceLeaves`] takes the ray into an instance's local frame by the
//! exact f64 inverse of its transform, rounding the local origin and
//! direction once (the direction not renormalized, so `t` means the same
//! distance in both frames), and descends into the instance's object,
//! bounded by the closest hit so far. Instances share objects by index, as Embree's
//! instanced scenes and pbrt-v4's `TransformedPrimitive` do.
//!
//! Hits carry the instance's id ([`Hit::instance`]). The closest-hit rule
//! across instances is the protocol's, extended: smaller `t`, then the lower
//! instance id, then the lower primitive id ([`Hit::closer_than`]), so the
//! answer does not depend on the order instances are visited in.

use super::build::{BuildParams, build_over_boxes};
use super::leaf::{LeafTest, PrimLeaves};
use super::node::Node;
use super::order::{ChildOrder, SignOrdered};
use super::traverse::traverse;
use super::wide::collapse::collapse;
use super::wide::{Handle, WideNode};
use super::{Bvh, TraversalCounters};
use crate::aabb::Aabb;
use crate::count::NoCount;
use crate::geometry::{Intersector, Primitive};
use crate::ray::{Hit, Ray};
use glam::{Affine3A, DAffine3, DVec3, Vec3};
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};

mod packet;
pub use packet::PacketObject;
pub(crate) use packet::lane_by_lane;

/// The lanes of the top level's wide nodes: 16 children where the build
/// has AVX-512, else 8.
#[cfg(target_feature = "avx512f")]
pub type TopLanes = wide::f32x16;
#[cfg(not(target_feature = "avx512f"))]
pub type TopLanes = wide::f32x8;

/// A structure an instance can place: traced in its own frame.
pub trait Object: Send + Sync {
    /// Its box, in its own frame.
    fn bounds(&self) -> Aabb;
    /// The closest hit of `ray` in `(tmin, tmax]` (with `ANY`, any hit).
    /// The structures' implementations are `#[inline(always)]`: a scene
    /// held as one object traces its rays in a loop over this call, which
    /// must not stay a call per ray.
    fn trace<const ANY: bool>(&self, ray: &Ray) -> Option<Hit>;

    /// The closest hit with the work it took: traversal steps (nodes, or
    /// cells of a grid) and primitive tests. Objects that do not count
    /// report none.
    fn trace_counted(&self, ray: &Ray) -> (Option<Hit>, u64, u64) {
        (self.trace::<false>(ray), 0, 0)
    }
}

/// A one-level BVH as an object, traversed in the notes' sign order.
impl<P: Primitive, I: Intersector<P>> Object for Bvh<P, I> {
    fn bounds(&self) -> Aabb {
        Bvh::bounds(self)
    }

    #[inline(always)]
    fn trace<const ANY: bool>(&self, ray: &Ray) -> Option<Hit> {
        traverse::<Node, PrimLeaves<P, I>, SignOrdered, ANY, _>(
            &self.nodes,
            &self.leaves,
            ray,
            &mut NoCount,
        )
    }
}

/// An object placed in the scene: `to_world` maps its frame to the
/// scene's (`None`: the identity, and the ray is used as it is, bit for bit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Instance {
    /// Index into the scene's objects.
    pub object: u32,
    pub to_world: Option<Affine3A>,
}

/// Why a two-level scene cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InstanceError {
    #[error("instance {instance}: object {object} does not exist ({objects} objects)")]
    NoSuchObject {
        instance: usize,
        object: u32,
        objects: usize,
    },
    #[error("instance {instance}: transform has a NaN or infinite entry")]
    NonFiniteTransform { instance: usize },
    #[error("instance {instance}: transform is singular (determinant {determinant})")]
    SingularTransform { instance: usize, determinant: f32 },
    #[error("instance {instance}: its box in the scene's frame overflows f32")]
    WorldBoundsOverflow { instance: usize },
    #[error("scene has {count} instances, more than the {limit} a top level indexes")]
    TooMany { count: usize, limit: usize },
}

/// An instance as the leaves keep it: its object and the map into the
/// object's frame.
#[derive(Clone, Copy, Debug)]
struct Placed {
    object: u32,
    /// The exact f64 inverse of the f32 transform: a ray enters the
    /// instance correctly rounded from its exact image, as the f64
    /// reference takes it, so that transforms add one rounding and no more.
    to_local: Option<DAffine3>,
}

/// The leaves of a two-level tree: instances in leaf order with their ids,
/// and the objects they place.
pub struct InstanceLeaves<S: Object> {
    pub objects: Vec<S>,
    /// Each object's box in its own frame, in f64.
    object_boxes: Vec<(DVec3, DVec3)>,
    placed: Vec<Placed>,
    /// `ids[i]` is the input index of the `i`-th instance in leaf order.
    pub ids: Vec<u32>,
}

impl<S: Object> InstanceLeaves<S> {
    /// `ray` in instance `k`'s frame, with the interval `(tmin, tmax]`, and
    /// the distance its origin was moved along it (0: not moved).
    ///
    /// A transformed ray starting outside the object's box is moved, in
    /// f64, to just before the box ([`rebase_distance`]) before it is
    /// rounded to f32: the rounding of its origin is then relative to the
    /// object's size, not to the distance the ray came from, and the
    /// rounding of its direction is multiplied by the short way through
    /// the box, not the whole way from the origin. A hit at local `t'` is
    /// at `offset + t'` in the scene, summed in f64 and rounded once.
    #[inline(always)]
    fn local_ray(&self, k: usize, ray: &Ray, tmax: f32) -> (Ray, f64) {
        let placed = &self.placed[k];
        match placed.to_local {
            None => (Ray { tmax, ..*ray }, 0.0),
            Some(m) => {
                let o = m.transform_point3(ray.origin.as_dvec3());
                let d = m.transform_vector3(ray.dir.as_dvec3());
                let (lo, hi) = self.object_boxes[placed.object as usize];
                let offset = rebase_distance(lo, hi, o, d, ray.tmin as f64, tmax as f64);
                if offset > 0.0 {
                    // Every local `t'` whose distance in the scene,
                    // `offset + t'` rounded to f32, is at most `tmax`: up to
                    // half an ulp of `tmax` past it, rounded up; hits past
                    // `tmax` are dropped. Less would lose, where `offset`
                    // is large, a hit at exactly the `tmax` another
                    // instance's hit set, and make ties between instances
                    // depend on the order they are entered in.
                    let slack = if tmax.is_finite() {
                        0.5 * (tmax.next_up() - tmax) as f64
                    } else {
                        0.0
                    };
                    let local_tmax = ((tmax as f64 - offset + slack) as f32).next_up();
                    let origin = (o + d * offset).as_vec3();
                    (Ray::new(origin, d.as_vec3(), 0.0, local_tmax), offset)
                } else {
                    (Ray::new(o.as_vec3(), d.as_vec3(), ray.tmin, tmax), 0.0)
                }
            }
        }
    }
}

/// How far along `o + t d` to move a ray's origin before it enters the box
/// `[lo, hi]`: the entry distance less 2⁻¹⁰ of the box's diagonal (in `t`
/// units), so the moved origin stays outside the box. 0 when the ray starts
/// inside or near it (the entry is not beyond `tmin`), misses it in
/// `(tmin, tmax]`, or the box is empty.
#[inline(always)]
fn rebase_distance(lo: DVec3, hi: DVec3, o: DVec3, d: DVec3, tmin: f64, tmax: f64) -> f64 {
    let inv = d.recip();
    let (a, b) = ((lo - o) * inv, (hi - o) * inv);
    // An axis the ray is parallel to gives ±inf or NaN (0 · inf): NaN is
    // dropped by max/min, which keeps the other axes' bounds.
    let near = a.min(b).max_element();
    let far = a.max(b).min_element();
    let margin = (hi - lo).length() * (1.0 / 1024.0) / d.length();
    let offset = near - margin;
    if offset > tmin && near <= far && near <= tmax && offset.is_finite() {
        offset
    } else {
        0.0
    }
}

impl<S: Object> InstanceLeaves<S> {
    /// The leaf test over instances `items`, each object traced by `trace`.
    #[inline(always)]
    fn test_with<const ANY: bool>(
        &self,
        ray: &Ray,
        items: Range<usize>,
        best: &mut Option<Hit>,
        tmax: &mut f32,
        mut trace: impl FnMut(&S, &Ray) -> Option<Hit>,
    ) -> bool {
        for k in items {
            let (local, offset) = self.local_ray(k, ray, *tmax);
            // A transformed direction can underflow to zero or overflow:
            // such a ray meets nothing in the instance.
            if local.validate().is_err() {
                continue;
            }
            let object = &self.objects[self.placed[k].object as usize];
            let Some(mut h) = trace(object, &local) else {
                continue;
            };
            if offset > 0.0 {
                h.t = (offset + h.t as f64) as f32;
                if h.t > *tmax {
                    continue;
                }
            }
            let hit = h.in_instance(self.ids[k]);
            if ANY {
                *best = Some(hit);
                return true;
            }
            if best.is_none_or(|b| hit.closer_than(&b)) {
                *best = Some(hit);
                *tmax = hit.t;
            }
        }
        false
    }
}

impl<S: Object> LeafTest for InstanceLeaves<S> {
    type Prepared = ();

    #[inline(always)]
    fn prepare(&self, _: &Ray) {}

    #[inline]
    fn test<const ANY: bool>(
        &self,
        _: &(),
        ray: &Ray,
        items: Range<usize>,
        best: &mut Option<Hit>,
        tmax: &mut f32,
    ) -> bool {
        self.test_with::<ANY>(ray, items, best, tmax, |o, r| o.trace::<ANY>(r))
    }
}

/// The leaves of a two-level tree, adding up the work of every object
/// traced ([`Object::trace_counted`]): steps and primitive tests.
struct CountedLeaves<'a, S: Object> {
    leaves: &'a InstanceLeaves<S>,
    /// Steps and primitive tests (atomics: a leaf test is `Sync`; one
    /// thread counts).
    steps: AtomicU64,
    prims: AtomicU64,
}

impl<S: Object> LeafTest for CountedLeaves<'_, S> {
    type Prepared = ();

    #[inline(always)]
    fn prepare(&self, _: &Ray) {}

    fn test<const ANY: bool>(
        &self,
        _: &(),
        ray: &Ray,
        items: Range<usize>,
        best: &mut Option<Hit>,
        tmax: &mut f32,
    ) -> bool {
        self.leaves
            .test_with::<ANY>(ray, items, best, tmax, |o, r| {
                let (h, steps, prims) = o.trace_counted(r);
                self.steps.fetch_add(steps, Ordering::Relaxed);
                self.prims.fetch_add(prims, Ordering::Relaxed);
                h
            })
    }
}

/// A two-level scene: a binary tree over instances of objects `S`.
pub struct TwoLevel<S: Object> {
    /// The top-level binary tree, depth-first, over the instances' boxes in
    /// the scene's frame (kept for its figures: the SAH areas, the stats).
    pub nodes: Vec<Node>,
    /// The same tree widened to [`TopLanes`] children per node, with its
    /// leaves: the tree rays walk, one SIMD pass per node over all of its
    /// children's boxes, as Embree's top level is its wide BVH.
    pub wide: Vec<WideNode<TopLanes>>,
    pub leaves: InstanceLeaves<S>,
}

impl<S: Object> TwoLevel<S> {
    /// Builds the top level over `instances` of `objects`. Fails, naming
    /// the instance, on an object index out of range and on a transform
    /// that is not finite or not invertible. Objects no instance places are
    /// kept but never traced; no instances give a scene every ray misses.
    pub fn build(
        objects: Vec<S>,
        instances: &[Instance],
        params: BuildParams,
    ) -> Result<Self, InstanceError> {
        if instances.len() >= Handle::MAX_FIRST {
            return Err(InstanceError::TooMany {
                count: instances.len(),
                limit: Handle::MAX_FIRST - 1,
            });
        }
        let mut boxes = Vec::with_capacity(instances.len());
        let mut placed = Vec::with_capacity(instances.len());
        for (i, inst) in instances.iter().enumerate() {
            let object = objects
                .get(inst.object as usize)
                .ok_or(InstanceError::NoSuchObject {
                    instance: i,
                    object: inst.object,
                    objects: objects.len(),
                })?;
            let local = object.bounds();
            let (world, to_local) = match inst.to_world {
                None => (local, None),
                Some(m) => {
                    let to_local = check_transform(i, &m)?;
                    (world_box(&m, &local), Some(to_local))
                }
            };
            if !local.is_empty() && !(world.max - world.min).is_finite() {
                return Err(InstanceError::WorldBoundsOverflow { instance: i });
            }
            boxes.push(world);
            placed.push(Placed {
                object: inst.object,
                to_local,
            });
        }
        let params = BuildParams {
            max_leaf_size: params.max_leaf_size.clamp(1, Handle::MAX_LEAF),
            ..params
        };
        let tree = build_over_boxes(boxes.iter().copied(), &params);
        let placed = tree.order.iter().map(|&i| placed[i as usize]).collect();
        // The limits the collapse checks were checked above.
        let wide = collapse::<TopLanes>(&tree.nodes).expect("leaves and ids within a wide handle");
        Ok(TwoLevel {
            wide,
            nodes: tree.nodes,
            leaves: InstanceLeaves {
                object_boxes: objects
                    .iter()
                    .map(|o| {
                        let b = o.bounds();
                        (b.min.as_dvec3(), b.max.as_dvec3())
                    })
                    .collect(),
                objects,
                placed,
                ids: tree.order,
            },
        })
    }

    /// The closest hit along `ray`, top-level children in order `O`.
    pub fn closest_hit<O: ChildOrder>(&self, ray: &Ray) -> Option<Hit> {
        traverse::<_, _, O, false, _>(&self.wide, &self.leaves, ray, &mut NoCount)
    }

    /// Whether anything is hit in `(tmin, tmax]`.
    pub fn any_hit<O: ChildOrder>(&self, ray: &Ray) -> bool {
        traverse::<_, _, O, true, _>(&self.wide, &self.leaves, ray, &mut NoCount).is_some()
    }

    /// [`TwoLevel::closest_hit`] through the binary top level instead of
    /// the wide one: the same hits, for comparing the two walks.
    pub fn closest_hit_binary<O: ChildOrder>(&self, ray: &Ray) -> Option<Hit> {
        traverse::<_, _, O, false, _>(&self.nodes, &self.leaves, ray, &mut NoCount)
    }

    /// [`TwoLevel::closest_hit`], counting top-level work (`prims` counts
    /// instances entered).
    pub fn closest_hit_counted<O: ChildOrder>(
        &self,
        ray: &Ray,
        counters: &mut TraversalCounters,
    ) -> Option<Hit> {
        traverse::<_, _, O, false, _>(&self.wide, &self.leaves, ray, counters)
    }

    /// The closest hit with all the work it took: the top level's nodes
    /// (`prims` counting instances entered), and the steps and primitive
    /// tests of the objects traced ([`Object::trace_counted`]).
    pub fn closest_hit_work<O: ChildOrder>(
        &self,
        ray: &Ray,
    ) -> (Option<Hit>, TraversalCounters, u64, u64) {
        let counted = CountedLeaves {
            leaves: &self.leaves,
            steps: AtomicU64::new(0),
            prims: AtomicU64::new(0),
        };
        let mut top = TraversalCounters::default();
        let hit = traverse::<_, _, O, false, _>(&self.wide, &counted, ray, &mut top);
        let (steps, prims) = (counted.steps.into_inner(), counted.prims.into_inner());
        (hit, top, steps, prims)
    }

    /// Gives the instances new ids: the one built from input index `i`
    /// gets `ids[i]`. The ids must rise with `i`, so that the lower id
    /// still wins a tie.
    pub fn renumber(&mut self, ids: &[u32]) {
        debug_assert!(ids.windows(2).all(|w| w[0] < w[1]));
        for id in &mut self.leaves.ids {
            *id = ids[*id as usize];
        }
    }

    pub fn instances(&self) -> usize {
        self.leaves.ids.len()
    }
}

/// Checks instance `instance`'s transform: finite and invertible (in f32,
/// so that its f32 inverse is finite too). Gives the exact f64 inverse of
/// it, the map a ray enters the instance by.
pub fn check_transform(instance: usize, m: &Affine3A) -> Result<DAffine3, InstanceError> {
    let finite =
        m.matrix3.to_cols_array().iter().all(|x| x.is_finite()) && m.translation.is_finite();
    if !finite {
        return Err(InstanceError::NonFiniteTransform { instance });
    }
    let determinant = m.matrix3.determinant();
    let inverse = m.inverse();
    let inverse_finite = inverse
        .matrix3
        .to_cols_array()
        .iter()
        .all(|x| x.is_finite())
        && inverse.translation.is_finite();
    if determinant == 0.0 || !determinant.is_finite() || !inverse_finite {
        return Err(InstanceError::SingularTransform {
            instance,
            determinant,
        });
    }
    Ok(exact(m).inverse())
}

/// An f32 affine map exactly in f64.
pub fn exact(m: &Affine3A) -> DAffine3 {
    DAffine3::from_mat3_translation(
        glam::DMat3::from_cols_array(&m.matrix3.to_cols_array().map(f64::from)),
        m.translation.as_dvec3(),
    )
}

/// The box in the scene's frame of an object box `local` under `m`: the
/// box of its 8 transformed corners, widened by a few ulps of its
/// magnitude so that rounding in the corners' transform cannot shrink it
/// below the exact image.
pub(crate) fn world_box(m: &Affine3A, local: &Aabb) -> Aabb {
    if local.is_empty() {
        return *local;
    }
    let mut b = Aabb::EMPTY;
    for k in 0..8 {
        let pick = |bit: usize, lo: f32, hi: f32| if k >> bit & 1 == 0 { lo } else { hi };
        let corner = Vec3::new(
            pick(0, local.min.x, local.max.x),
            pick(1, local.min.y, local.max.y),
            pick(2, local.min.z, local.max.z),
        );
        b = b.union(&Aabb::new(
            m.transform_point3(corner),
            m.transform_point3(corner),
        ));
    }
    let magnitude = b.min.abs().max(b.max.abs()) + (b.max - b.min);
    let pad = magnitude * (8.0 * f32::EPSILON);
    Aabb::new(b.min - pad, b.max + pad)
}

#[cfg(test)]
mod tests {
    use super::rebase_distance;
    use glam::DVec3;

    const LO: DVec3 = DVec3::new(-1.0, -1.0, -1.0);
    const HI: DVec3 = DVec3::new(1.0, 1.0, 1.0);

    #[test]
    fn a_far_ray_is_moved_to_just_before_the_box() {
        let (o, d) = (DVec3::new(-100.0, 0.5, 0.0), DVec3::new(2.0, 0.0, 0.0));
        let t = rebase_distance(LO, HI, o, d, 0.0, f64::INFINITY);
        // Entry at x = -1, t = 49.5; the margin is 2⁻¹⁰ of the diagonal.
        let margin = (HI - LO).length() / 1024.0 / 2.0;
        assert!((t - (49.5 - margin)).abs() < 1e-12, "{t}");
        assert!((o + d * t).x < LO.x, "the moved origin is outside the box");
    }

    #[test]
    fn rays_inside_near_parallel_outside_or_short_are_not_moved() {
        let inf = f64::INFINITY;
        let inside = rebase_distance(LO, HI, DVec3::ZERO, DVec3::X, 0.0, inf);
        let near = rebase_distance(LO, HI, DVec3::new(-1.001, 0.0, 0.0), DVec3::X, 0.0, inf);
        let beside = rebase_distance(LO, HI, DVec3::new(-9.0, 3.0, 0.0), DVec3::X, 0.0, inf);
        let short = rebase_distance(LO, HI, DVec3::new(-9.0, 0.0, 0.0), DVec3::X, 0.0, 5.0);
        let started = rebase_distance(LO, HI, DVec3::new(-9.0, 0.0, 0.0), DVec3::X, 8.5, inf);
        let empty = rebase_distance(
            DVec3::INFINITY,
            DVec3::NEG_INFINITY,
            DVec3::new(-9.0, 0.0, 0.0),
            DVec3::X,
            0.0,
            inf,
        );
        assert_eq!([inside, near, beside, short, started, empty], [0.0; 6]);
    }
}
