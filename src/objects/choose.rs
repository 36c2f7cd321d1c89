//! Choosing each object's structure, and whether to keep the objects apart.
//!
//! Every candidate structure is built over the object and traced by the
//! same deterministic sample of rays: isotropic random lines through the
//! object's box, the distribution under which the surface-area heuristic
//! (Goldsmith and Salmon 1987; MacDonald and Booth 1990) weighs a node by
//! its area (for convex bodies, Cauchy's formula: a random line meeting a
//! box meets a convex part of it with probability the ratio of their
//! surface areas). The work each ray did in the candidate's own units
//! (nodes, grids, cells, primitive tests) is counted and weighed by the
//! [`CostModel`], per-unit times of the kernels measured on the protocol
//! scenes. The lowest estimate wins, but the model cannot order candidates
//! closer than its own error: every candidate within [`NEAR_TIE`] of the
//! lowest estimate is a tie, and ties go to the earliest of them in
//! [`CANDIDATES`] (the wide tree first: the quickest to build of the
//! trees). Counting rather than timing keeps the choice the same
//! from run to run and machine load to machine load; unlike an SAH cost,
//! the count includes where each kernel stops (a grid's walk ends at its
//! first hit's cell, which no expected-cost formula without termination
//! sees).
//!
//! The sample is half rays that start inside the object's box (as bounce
//! rays start inside the scene) and half lines from outside: lines alone
//! price a closed room as its walls, met first from outside, and miss what
//! a grid costs a ray that starts inside it.
//!
//! A candidate is left out, and `stats` says so, where it cannot differ
//! from another: a nested grid where no cell of the flat grid holds more
//! than [`GridParams::max_cell_objects`] triangles is the flat grid, and a
//! split BVH in which no spatial split paid (every triangle in one leaf) is
//! the wide tree.
//!
//! With more than one object, the same choice is made for the whole scene
//! as one object, and compared with keeping the objects apart, estimated as
//! the top level's expected node visits plus each object's estimate
//! weighted by the chance that a line through the scene's box meets the
//! object's box (the ratio of their areas): the objects stay apart when
//! that is lower.

use super::dielectric::{Refusal, Shortcut, prove};
use super::{ObjectAccel, SceneObject, Work};
use crate::aabb::Aabb;
use crate::accel::spec::ObjectStructure;
use crate::bvh::BuildParams;
use crate::bvh::instance::{Instance, InstanceError, TwoLevel};
use crate::bvh::wide::BlockTest;
use crate::geometry::{GeometryError, Triangle, bounds_of};
use crate::grid::GridParams;
use crate::ray::Ray;
use crate::scene::{ObjectSpan, Pcg32};
use glam::Vec3;
use rayon::prelude::*;
use std::time::Instant;

/// The candidates, in the order ties are broken.
pub const CANDIDATES: [ObjectStructure; 8] = [
    ObjectStructure::Wide,
    ObjectStructure::Wide16,
    ObjectStructure::Sbvh,
    ObjectStructure::Bvh2,
    ObjectStructure::Kd,
    ObjectStructure::Grid,
    ObjectStructure::Nested,
    ObjectStructure::Adaptive,
];

/// How far above the lowest estimate a candidate still ties with it: less
/// than the model's error on held-out rows, so that estimates the model
/// cannot tell apart go to the earlier candidate (papers.md, "On an AVX-512
/// build: one loop, and near-ties to the wide tree").
pub const NEAR_TIE: f64 = 0.10;

/// Whether the `wide` candidate is itself 16 wide (AVX-512 builds), so
/// that `wide16` would build the same tree again.
const WIDE16_IS_WIDE: bool = cfg!(target_feature = "avx512f");
/// The wide tree's fitted costs per node and per block triangle.
const WIDE_NODE: f64 = 17.7;
const WIDE_PRIM: f64 = 3.7;
/// The 16-wide tree's: on AVX-512 builds those of the wide tree, which it
/// is.
const WIDE16_NODE: f64 = if WIDE16_IS_WIDE { WIDE_NODE } else { 20.3 };
const WIDE16_PRIM: f64 = if WIDE16_IS_WIDE { WIDE_PRIM } else { 4.2 };

/// The kd-tree's fitted costs per node and per triangle test.
const KD_NODE: f64 = 4.0;
const KD_PRIM: f64 = 24.0;

/// Sample rays per estimate.
pub const SAMPLE_RAYS: usize = 1024;

/// Nanoseconds per unit of counted work, per kernel. Fitted by least
/// squares to the single-thread time per ray and the counted work per ray
/// of each kernel on the protocol meshes' primary and bounce rays
/// (`cargo bench --bench object_costs`; papers.md, "Scenes of objects: a
/// structure per object"); only their ratios matter to a choice.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostModel {
    /// A node of the binary BVH (a leaf or an inner node and its two boxes).
    pub bvh2_node: f64,
    /// A triangle test in a binary BVH leaf.
    pub bvh2_prim: f64,
    /// A wide node (all its children's boxes at once).
    pub wide_node: f64,
    /// A triangle of an SoA block tested.
    pub wide_prim: f64,
    /// A 16-wide node.
    pub wide16_node: f64,
    /// A triangle of a block under 16-wide nodes tested.
    pub wide16_prim: f64,
    /// A kd-tree node (inner or leaf).
    pub kd_node: f64,
    /// A triangle test in a kd-tree leaf.
    pub kd_prim: f64,
    /// Entering a grid (its box and the DDA's set-up).
    pub grid_enter: f64,
    /// One DDA step.
    pub grid_cell: f64,
    /// A triangle test in a grid cell.
    pub grid_prim: f64,
    /// Entering an object from the top level (the ray's move to it).
    pub instance: f64,
}

impl CostModel {
    /// The fitted model.
    pub const FITTED: CostModel = CostModel {
        bvh2_node: 15.4,
        // The fit puts the binary tree's triangle tests inside its node
        // cost (each leaf visit is a node and about one test).
        bvh2_prim: 0.0,
        wide_node: WIDE_NODE,
        wide_prim: WIDE_PRIM,
        wide16_node: WIDE16_NODE,
        wide16_prim: WIDE16_PRIM,
        kd_node: KD_NODE,
        kd_prim: KD_PRIM,
        grid_enter: 16.8,
        grid_cell: 7.7,
        grid_prim: 23.7,
        // The top level's cost per object entered: the two-level scene of
        // the stadium at ratio 10⁴ (two objects) against one wide BVH over
        // it, on bounce rays (papers.md).
        instance: 35.0,
    };

    /// The time `work` costs in `structure`'s kernel, in nanoseconds.
    pub fn cost(&self, structure: ObjectStructure, w: &Work) -> f64 {
        let (nodes, grids, cells, prims) = (
            w.nodes as f64,
            w.grids as f64,
            w.cells as f64,
            w.prims as f64,
        );
        match structure {
            ObjectStructure::Bvh2 => nodes * self.bvh2_node + prims * self.bvh2_prim,
            // The split BVH's wide tree runs the wide tree's kernel.
            ObjectStructure::Wide | ObjectStructure::Sbvh => {
                nodes * self.wide_node + prims * self.wide_prim
            }
            ObjectStructure::Wide16 => nodes * self.wide16_node + prims * self.wide16_prim,
            ObjectStructure::Kd => nodes * self.kd_node + prims * self.kd_prim,
            ObjectStructure::Grid | ObjectStructure::Nested | ObjectStructure::Adaptive => {
                grids * self.grid_enter + cells * self.grid_cell + prims * self.grid_prim
            }
        }
    }
}

/// The rays an estimate traces: half of them rays from uniform points
/// inside `bounds` in uniform directions (the rays that start inside the
/// scene, as bounce rays do: they pay each structure's start cost, the
/// notes' open question), then half isotropic lines through it
/// ([`lines_through`]). Deterministic for a `seed`.
pub fn sample_rays(bounds: &Aabb, n: usize, seed: u64) -> Vec<Ray> {
    let mut rays = Vec::with_capacity(n);
    if bounds.is_empty() {
        return rays;
    }
    let mut rng = Pcg32::new(seed, 0x1a51de);
    let inside = n / 2;
    while rays.len() < inside {
        let u = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let origin = bounds.min + (bounds.max - bounds.min) * u;
        let ray = Ray::infinite(origin, uniform_direction(&mut rng));
        if ray.validate().is_ok() {
            rays.push(ray);
        }
    }
    rays.extend(lines_through(bounds, n - inside, seed));
    rays
}

fn uniform_direction(rng: &mut Pcg32) -> Vec3 {
    let z = rng.range_f32(-1.0, 1.0);
    let phi = rng.range_f32(0.0, std::f32::consts::TAU);
    let s = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(s * phi.cos(), s * phi.sin(), z)
}

/// Isotropic random lines through `bounds`, as rays from outside its
/// bounding sphere: a uniform direction, and a uniform point of the disk
/// across the sphere perpendicular to it, kept if the line meets the box.
/// Deterministic for a `seed`. Fewer than `n` (none for an empty box) when
/// the box is so thin that few lines meet it.
pub fn lines_through(bounds: &Aabb, n: usize, seed: u64) -> Vec<Ray> {
    let mut rays = Vec::with_capacity(n);
    if bounds.is_empty() {
        return rays;
    }
    let center = bounds.center();
    let radius = (0.5 * bounds.diagonal()).max(f32::MIN_POSITIVE);
    let mut rng = Pcg32::new(seed, 0x0b1ec7);
    for _ in 0..64 * n {
        if rays.len() == n {
            break;
        }
        let dir = uniform_direction(&mut rng);
        let (e1, e2) = dir.any_orthonormal_pair();
        let (r, a) = (
            radius * rng.next_f32().sqrt(),
            rng.range_f32(0.0, std::f32::consts::TAU),
        );
        let origin = center + (e1 * a.cos() + e2 * a.sin()) * r - dir * (2.0 * radius);
        let ray = Ray::infinite(origin, dir);
        if bounds.intersect(&ray, f32::INFINITY).is_some() {
            rays.push(ray);
        }
    }
    rays
}

/// One candidate structure for one object.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    pub structure: ObjectStructure,
    /// `Some(why)`: not built, since it would be another candidate.
    pub left_out: Option<String>,
    /// The mean estimated time per sample ray, in nanoseconds.
    pub estimate_ns: f64,
    /// The mean counted work per sample ray.
    pub work: [f64; 4],
    pub build_ms: f64,
    pub bytes: usize,
}

impl Candidate {
    /// A candidate not built, for the reason `why`.
    fn left_out(structure: ObjectStructure, why: String) -> Candidate {
        Candidate {
            structure,
            left_out: Some(why),
            estimate_ns: f64::INFINITY,
            work: [0.0; 4],
            build_ms: 0.0,
            bytes: 0,
        }
    }
}

/// What was measured about one object, and what was chosen for it.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectChoice {
    pub name: String,
    pub primitives: usize,
    pub bounds: Aabb,
    /// Of the flat grid's cells, the share that holds nothing.
    pub empty_cells: f64,
    /// The most triangles in one cell of the flat grid.
    pub densest_cell: usize,
    /// Cells per triangle of the flat grid: how far triangles spread
    /// across cells, the grid's own measure of overlap.
    pub cells_per_triangle: f64,
    /// The binary BVH's SAH cost, relative to its root's area.
    pub sah_cost: f64,
    /// Sample rays that met the object's box.
    pub samples: usize,
    pub candidates: Vec<Candidate>,
    pub chosen: ObjectStructure,
    /// Why, in one line.
    pub reason: String,
}

/// How the scene's objects are held.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Partition {
    /// The scene has one object.
    Single,
    /// Each object under its own structure, below a top-level BVH.
    Split,
    /// The whole scene as one object: keeping the objects apart was
    /// estimated to cost more.
    Merged,
    /// An instanced scene: each mesh under its own structure, placed by
    /// every instance of it below a top-level BVH over the instances.
    Instanced,
}

/// Why a scene of objects cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ObjectsError {
    #[error(
        "object {object:?}: primitive ids {start}..{end} do not continue the objects before it at id {expected} ({primitives} primitives)"
    )]
    Span {
        object: String,
        start: u32,
        end: u32,
        expected: u32,
        primitives: usize,
    },
    #[error("object {object:?}: {source}")]
    Geometry {
        object: String,
        source: GeometryError,
    },
    #[error(transparent)]
    Instances(#[from] InstanceError),
}

/// A built scene of objects and the record of how it was chosen.
pub struct ObjectsBuild<I: BlockTest> {
    pub scene: TwoLevel<SceneObject<I>>,
    /// The dielectrics proven to hold nothing, each with its own structure
    /// for the rays that start inside it.
    pub shortcuts: Vec<Shortcut<I>>,
    /// Every object marked as a dielectric: its name, and how its shortcut
    /// was proven or why it was refused.
    pub dielectrics: Vec<(String, Result<String, Refusal>)>,
    pub partition: Partition,
    /// One per object of the scene, in id order (for [`Partition::Merged`],
    /// the split that was estimated and not built).
    pub choices: Vec<ObjectChoice>,
    /// The whole scene as one object, when it was weighed.
    pub merged: Option<ObjectChoice>,
    /// The estimates per ray through the scene's box of keeping the
    /// objects apart and of merging them, when both were weighed.
    pub split_ns: Option<f64>,
    pub merged_ns: Option<f64>,
    /// Everything: each candidate's build, the sampling and the top level.
    pub build_ms: f64,
}

/// Builds a scene of objects over `tris`, the objects `spans` (which must
/// tile the ids in order). `forced` gives every object that structure and
/// keeps the objects apart; `None` chooses. Empty objects are dropped.
///
/// `instances` places the objects (indices into `spans`) in an instanced
/// scene, each object's structure built once and shared by its
/// instances; empty: each object once where it lies, and the whole scene
/// may be merged into one structure. Instances of empty objects are
/// dropped, as they hit nothing. Dielectrics are not proven empty across
/// instances, so an instanced scene takes no shortcut.
pub fn build_objects<I: BlockTest>(
    tris: &[Triangle],
    spans: &[ObjectSpan],
    instances: &[Instance],
    forced: Option<ObjectStructure>,
    params: BuildParams,
    model: &CostModel,
) -> Result<ObjectsBuild<I>, ObjectsError> {
    let start = Instant::now();
    check_spans(spans, tris.len())?;
    if !instances.is_empty() {
        return build_instanced(tris, spans, instances, forced, params, model, start);
    }
    let spans: Vec<&ObjectSpan> = spans.iter().filter(|s| !s.ids.is_empty()).collect();
    let mut objects = Vec::with_capacity(spans.len());
    let mut choices = Vec::with_capacity(spans.len());
    for (k, span) in spans.iter().enumerate() {
        let (object, choice) = choose::<I>(span, tris, forced, params, model, k as u64)?;
        objects.push(object);
        choices.push(choice);
    }
    let (mut partition, mut merged, mut split_ns, mut merged_ns) =
        (Partition::Split, None, None, None);
    let (shortcuts, dielectrics) = prove_dielectrics::<I>(tris, &spans, params)?;
    let count = objects.len();
    let mut scene = TwoLevel::build(objects, &identities(count), params)?;
    if count <= 1 {
        partition = Partition::Single;
    } else if forced.is_none() {
        let all = ObjectSpan::new("(the whole scene)", 0..tris.len() as u32);
        let (whole, choice) = choose::<I>(&all, tris, None, params, model, u64::MAX)?;
        let scene_area = choice.bounds.half_area() as f64;
        let top_nodes: f64 = scene
            .nodes
            .iter()
            .map(|n| n.bounds().half_area() as f64 / scene_area)
            .sum();
        let split = top_nodes * model.bvh2_node
            + choices
                .iter()
                .map(|c| {
                    let p = c.bounds.half_area() as f64 / scene_area;
                    p * (model.instance + chosen_estimate(c))
                })
                .sum::<f64>();
        // One structure is traced without the top level.
        let whole_ns = chosen_estimate(&choice);
        split_ns = Some(split);
        merged_ns = Some(whole_ns);
        merged = Some(choice);
        if whole_ns < split {
            partition = Partition::Merged;
            scene = TwoLevel::build(vec![whole], &identities(1), params)?;
        }
    }
    Ok(ObjectsBuild {
        scene,
        shortcuts,
        dielectrics,
        partition,
        choices,
        merged,
        split_ns,
        merged_ns,
        build_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

/// [`build_objects`] for an instanced scene.
fn build_instanced<I: BlockTest>(
    tris: &[Triangle],
    spans: &[ObjectSpan],
    instances: &[Instance],
    forced: Option<ObjectStructure>,
    params: BuildParams,
    model: &CostModel,
    start: Instant,
) -> Result<ObjectsBuild<I>, ObjectsError> {
    // The built objects, and each span's index among them (none if empty).
    let mut index = vec![None; spans.len()];
    let (mut objects, mut choices) = (Vec::new(), Vec::new());
    for (k, span) in spans.iter().enumerate() {
        if span.ids.is_empty() || !instances.iter().any(|i| i.object as usize == k) {
            continue;
        }
        let (object, choice) = choose::<I>(span, tris, forced, params, model, k as u64)?;
        index[k] = Some(objects.len() as u32);
        objects.push(object);
        choices.push(choice);
    }
    // An instance of an empty mesh hits nothing and is dropped; the others
    // keep their ids, so hits name the scene's instances.
    let mut placed = Vec::with_capacity(instances.len());
    let mut ids = Vec::with_capacity(instances.len());
    for (i, inst) in instances.iter().enumerate() {
        let object = *index
            .get(inst.object as usize)
            .ok_or(InstanceError::NoSuchObject {
                instance: i,
                object: inst.object,
                objects: spans.len(),
            })?;
        if let Some(object) = object {
            placed.push(Instance { object, ..*inst });
            ids.push(i as u32);
        }
    }
    let mut scene = TwoLevel::build(objects, &placed, params)?;
    scene.renumber(&ids);
    Ok(ObjectsBuild {
        scene,
        shortcuts: Vec::new(),
        dielectrics: Vec::new(),
        partition: Partition::Instanced,
        choices,
        merged: None,
        split_ns: None,
        merged_ns: None,
        build_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

/// The shortcut of each object marked as a dielectric, where it is proven
/// ([`super::dielectric`]), under a wide BVH of its own.
#[allow(clippy::type_complexity)]
fn prove_dielectrics<I: BlockTest>(
    tris: &[Triangle],
    spans: &[&ObjectSpan],
    params: BuildParams,
) -> Result<(Vec<Shortcut<I>>, Vec<(String, Result<String, Refusal>)>), ObjectsError> {
    let own = |s: &ObjectSpan| &tris[s.ids.start as usize..s.ids.end as usize];
    let (mut shortcuts, mut record) = (Vec::new(), Vec::new());
    for (k, span) in spans.iter().enumerate().filter(|(_, s)| s.dielectric) {
        let others = spans
            .iter()
            .enumerate()
            .filter(move |&(j, _)| j != k)
            .map(|(_, s)| (s.name.as_str(), own(s), s.ids.start));
        match prove(own(span), span.ids.start, others) {
            Ok(proof) => {
                // The wide BVH for the rays inside: a dielectric is small
                // and its rays start inside it, where a block of triangles
                // per leaf does best whatever the whole-box sample weighs.
                let object = SceneObject::<I>::build(
                    ObjectStructure::Wide,
                    own(span),
                    span.ids.start,
                    params,
                )
                .map_err(|source| ObjectsError::Geometry {
                    object: span.name.clone(),
                    source,
                })?;
                record.push((span.name.clone(), Ok(proof.how.clone())));
                shortcuts.push(Shortcut {
                    object,
                    proof,
                    name: span.name.clone(),
                });
            }
            Err(why) => record.push((span.name.clone(), Err(why))),
        }
    }
    Ok((shortcuts, record))
}

fn identities(n: usize) -> Vec<Instance> {
    (0..n as u32)
        .map(|object| Instance {
            object,
            to_world: None,
        })
        .collect()
}

fn chosen_estimate(c: &ObjectChoice) -> f64 {
    c.candidates
        .iter()
        .find(|k| k.structure == c.chosen)
        .map_or(0.0, |k| k.estimate_ns)
}

fn check_spans(spans: &[ObjectSpan], primitives: usize) -> Result<(), ObjectsError> {
    let mut expected = 0u32;
    for s in spans {
        if s.ids.start != expected || s.ids.end < s.ids.start || s.ids.end as usize > primitives {
            return Err(ObjectsError::Span {
                object: s.name.clone(),
                start: s.ids.start,
                end: s.ids.end,
                expected,
                primitives,
            });
        }
        expected = s.ids.end;
    }
    if expected as usize != primitives {
        return Err(ObjectsError::Span {
            object: "(after the last object)".into(),
            start: expected,
            end: primitives as u32,
            expected,
            primitives,
        });
    }
    Ok(())
}

/// Why a split-BVH candidate is the wide tree, where it is: no spatial
/// split paid, so every triangle is in one leaf and the trees are the same.
fn split_nothing<I: BlockTest>(object: &SceneObject<I>) -> Option<String> {
    match &object.accel {
        ObjectAccel::Sbvh(w) if w.binary.references == w.binary.primitives => Some(format!(
            "no spatial split paid (every one of the {} triangles is in one leaf), so it is the wide tree",
            w.binary.primitives
        )),
        _ => None,
    }
}

/// A candidate's figures, with its structure where it was built.
type Estimated<I> = (Candidate, Option<SceneObject<I>>);

/// A candidate to estimate: left out (`Err`, why), or built already
/// (`Ok(Some)`) or still to build (`Ok(None)`).
type Job<I> = (ObjectStructure, Result<Option<SceneObject<I>>, String>);

/// Builds the candidates for one object, estimates each over the same
/// sample rays, and keeps the cheapest (or the forced one).
fn choose<I: BlockTest>(
    span: &ObjectSpan,
    tris: &[Triangle],
    forced: Option<ObjectStructure>,
    params: BuildParams,
    model: &CostModel,
    seed: u64,
) -> Result<(SceneObject<I>, ObjectChoice), ObjectsError> {
    let own = &tris[span.ids.start as usize..span.ids.end as usize];
    let geometry = |source| ObjectsError::Geometry {
        object: span.name.clone(),
        source,
    };
    let build = |s| SceneObject::<I>::build(s, own, span.ids.start, params).map_err(geometry);
    let bounds = bounds_of(own);
    let rays = sample_rays(&bounds, SAMPLE_RAYS, seed);

    // The figures every choice prints, from the flat grid and the BVH2.
    let flat = build(ObjectStructure::Grid)?;
    let ObjectAccel::Grid(grid) = &flat.accel else {
        unreachable!("a grid was built")
    };
    let g = grid.stats();
    let dense_limit = GridParams::default().max_cell_objects;
    let bvh2 = build(ObjectStructure::Bvh2)?;
    let ObjectAccel::Bvh2(tree) = &bvh2.accel else {
        unreachable!("a BVH2 was built")
    };
    let sah_cost = tree.stats().sah_cost;

    let candidates: Vec<ObjectStructure> = match forced {
        Some(s) => vec![s],
        None => CANDIDATES.to_vec(),
    };
    // The estimate of one built candidate over the sample rays.
    let estimate = |s: ObjectStructure, object: SceneObject<I>| {
        let mut total = Work::default();
        let mut ns = 0.0;
        for r in &rays {
            let (_, w) = object.accel.closest_hit_counted(r);
            ns += model.cost(s, &w);
            total = total + w;
        }
        let n = rays.len().max(1) as f64;
        let candidate = Candidate {
            structure: s,
            left_out: None,
            estimate_ns: ns / n,
            work: total.per_ray(rays.len()),
            build_ms: object.build_ms,
            bytes: object.accel.bytes(),
        };
        (candidate, Some(object))
    };
    let (mut flat, mut bvh2) = (Some(flat), Some(bvh2));
    // Each candidate is built and estimated on its own, in parallel (the
    // kd-tree's build alone takes as long as all the others'); the order
    // of `CANDIDATES` is kept for the ties.
    let jobs: Vec<Job<I>> = candidates
        .into_iter()
        .map(|s| {
            // A candidate that would be another one is left out, with why.
            let same_as_another = match s {
                _ if forced.is_some() => None,
                ObjectStructure::Wide16 if WIDE16_IS_WIDE => {
                    Some("on this ISA (AVX-512) the wide tree is 16 wide already".to_string())
                }
                ObjectStructure::Nested if g.max_cell <= dense_limit => Some(format!(
                    "no cell holds more than {dense_limit} triangles (the densest holds {}), so it is the flat grid",
                    g.max_cell
                )),
                _ => None,
            };
            let prebuilt = match s {
                ObjectStructure::Grid => flat.take(),
                ObjectStructure::Bvh2 => bvh2.take(),
                _ => None,
            };
            (s, same_as_another.map_or(Ok(prebuilt), Err))
        })
        .collect();
    let built: Vec<Result<Estimated<I>, ObjectsError>> = jobs
        .into_par_iter()
        .map(|(s, job)| match job {
            Err(why) => Ok((Candidate::left_out(s, why), None)),
            Ok(Some(object)) => Ok(estimate(s, object)),
            Ok(None) => {
                let object = build(s)?;
                match split_nothing(&object) {
                    Some(why) if forced.is_none() => Ok((Candidate::left_out(s, why), None)),
                    _ => Ok(estimate(s, object)),
                }
            }
        })
        .collect();
    let mut built = built.into_iter().collect::<Result<Vec<_>, _>>()?;
    let lowest = (0..built.len())
        .filter(|&i| built[i].1.is_some())
        .fold(None::<usize>, |b, i| match b {
            Some(j) if built[j].0.estimate_ns <= built[i].0.estimate_ns => Some(j),
            _ => Some(i),
        })
        .expect("at least one candidate is built");
    let tie = built[lowest].0.estimate_ns * (1.0 + NEAR_TIE);
    let best = (0..built.len())
        .find(|&i| built[i].1.is_some() && built[i].0.estimate_ns <= tie)
        .unwrap_or(lowest);
    let chosen = built[best].0.structure;
    let reason = match forced {
        Some(_) => "forced by the accelerator's name".to_string(),
        None => {
            let others: Vec<String> = built
                .iter()
                .filter(|(c, o)| o.is_some() && c.structure != chosen)
                .map(|(c, _)| format!("{} {:.1}", c.structure, c.estimate_ns))
                .collect();
            let why = if best == lowest {
                "lowest estimate".to_string()
            } else {
                format!(
                    "the first candidate within {:.0}% of the lowest estimate ({} {:.1})",
                    100.0 * NEAR_TIE,
                    built[lowest].0.structure,
                    built[lowest].0.estimate_ns
                )
            };
            format!(
                "{why}, {:.1} ns per ray (others: {})",
                built[best].0.estimate_ns,
                others.join(", ")
            )
        }
    };
    let object = built[best].1.take().expect("the best was built");
    let choice = ObjectChoice {
        name: span.name.clone(),
        primitives: own.len(),
        bounds,
        empty_cells: g.empty_share,
        densest_cell: g.max_cell,
        cells_per_triangle: g.references as f64 / own.len().max(1) as f64,
        sah_cost,
        samples: rays.len(),
        candidates: built.into_iter().map(|(c, _)| c).collect(),
        chosen,
        reason,
    };
    Ok((object, choice))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_rays_start_inside_or_meet_the_box() {
        let b = Aabb::new(Vec3::new(-1.0, 0.0, 2.0), Vec3::new(3.0, 0.5, 2.25));
        let rays = sample_rays(&b, 100, 7);
        assert_eq!(rays.len(), 100);
        let inside = |r: &Ray| r.origin.cmpge(b.min).all() && r.origin.cmple(b.max).all();
        assert!(rays[..50].iter().all(inside));
        assert!(
            rays[50..]
                .iter()
                .all(|r| !inside(r) && b.intersect(r, f32::INFINITY).is_some())
        );
        assert_eq!(sample_rays(&Aabb::EMPTY, 10, 1).len(), 0);
    }

    #[test]
    fn lines_meet_the_box_and_come_from_every_side() {
        let b = Aabb::new(Vec3::new(-1.0, 0.0, 2.0), Vec3::new(3.0, 0.5, 2.25));
        let rays = lines_through(&b, 2000, 7);
        assert_eq!(rays.len(), 2000);
        assert!(rays.iter().all(|r| b.intersect(r, f32::INFINITY).is_some()));
        for axis in 0..3 {
            let pos = rays.iter().filter(|r| r.dir[axis] > 0.0).count();
            assert!(
                (800..1200).contains(&pos),
                "axis {axis}: {pos} of 2000 positive"
            );
        }
        // Isotropic lines enter through a face in proportion to its area:
        // the z faces are 4 × 0.5 = 2, the x faces 0.5 × 0.25 = 0.125, a
        // ratio of 16.
        let entered = |axis: usize| {
            rays.iter()
                .filter(|r| {
                    let (t0, _) = b.slab_interval(r);
                    let p = r.origin + r.dir * t0;
                    (p[axis] - b.min[axis]).abs() < 1e-4 || (p[axis] - b.max[axis]).abs() < 1e-4
                })
                .count() as f64
        };
        let (x, z) = (entered(0), entered(2));
        assert!(z > 8.0 * x, "entered through z faces {z}, x faces {x}");
        assert_eq!(lines_through(&Aabb::EMPTY, 10, 1).len(), 0);
        assert_eq!(lines_through(&b, 50, 3), lines_through(&b, 50, 3));
    }

    #[test]
    fn spans_must_tile_the_ids_in_order() {
        let span = |s: u32, e: u32| ObjectSpan::new(format!("o{s}"), s..e);
        assert!(check_spans(&[span(0, 3), span(3, 5)], 5).is_ok());
        assert_eq!(
            check_spans(&[span(0, 3), span(4, 5)], 5),
            Err(ObjectsError::Span {
                object: "o4".into(),
                start: 4,
                end: 5,
                expected: 3,
                primitives: 5
            })
        );
        assert!(check_spans(&[span(0, 3)], 5).is_err());
        assert!(check_spans(&[span(0, 6)], 5).is_err());
    }
}
