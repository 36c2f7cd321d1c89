//! Scenes of objects, each under the structure that suits it: the notes'
//! open question of putting the dense teapot in a grid and the sparse
//! stadium in a BVH automatically.
//!
//! A scene's objects ([`crate::scene::ObjectSpan`]: an OBJ file's `o`/`g`
//! groups, or a procedural scene's parts) each get a structure of
//! [`ObjectStructure`], and a top-level BVH over the objects' boxes
//! ([`crate::bvh::instance::TwoLevel`]) holds them. [`choose`] picks each
//! object's structure from figures measured at build time, and whether to
//! keep the objects apart at all or to put the whole scene under one
//! structure. Every decision and the figures behind it are kept
//! ([`ObjectsBuild::choices`]) for `volley stats`.
//!
//! Hits are the scene's: an object's primitive ids are offset by the first
//! id of its span, and objects are placed in id order, so the two-level
//! rule "smaller `t`, then the lower instance, then the lower primitive"
//! ([`Hit::closer_than`]) is the one-level rule "smaller `t`, then the
//! lower id". With the same triangle test, every structure finds the same
//! closest hit, so the scene's hits are those of a single BVH over all
//! triangles, bit for bit.

pub mod choose;
pub mod dielectric;

pub use choose::{Candidate, CostModel, ObjectChoice, ObjectsBuild, Partition};

use crate::aabb::Aabb;
use crate::accel::spec::ObjectStructure;
use crate::bvh::instance::{Object, PacketObject, lane_by_lane};
use crate::bvh::wide::{BlockTest, WideLanes};
use crate::bvh::{BuildParams, Builder, Bvh, SignOrdered, TraversalCounters, WideBlockBvh};
use crate::geometry::{GeometryError, Triangle};
use crate::grid::{Bricked, Grid, GridCounters, GridParams, Insertion};
use crate::hits::NO_HIT;
use crate::kd::{KdParams, KdTree};
use crate::packet::RayChunk;
use crate::ray::{Hit, Ray};
use crate::simd::{Lanes, Mask};
use std::time::Instant;

/// The lanes of an object's wide BVH: 16 children per node where the build
/// has AVX-512, else 8 (the widths the wide rows measure best on each).
#[cfg(target_feature = "avx512f")]
pub type ObjectLanes = wide::f32x16;
#[cfg(not(target_feature = "avx512f"))]
pub type ObjectLanes = wide::f32x8;

/// One object's structure, built.
pub enum ObjectAccel<I: BlockTest> {
    Bvh2(Bvh<Triangle, I>),
    Wide(WideBlockBvh<ObjectLanes, I>),
    /// The wide tree over the split BVH's binary tree (spatial splits).
    Sbvh(WideBlockBvh<ObjectLanes, I>),
    /// 16 children per node, blocks of 8.
    Wide16(WideBlockBvh<wide::f32x16, I>),
    Kd(KdTree<Triangle, I>),
    /// A flat, a nested or a two-level grid (its [`GridParams`]).
    Grid(Grid<Triangle, I, Bricked>),
}

/// The work one ray did in an object's structure, in the units its kernel
/// has: nodes and primitive tests in a tree; grids, cells and primitive
/// tests in a grid.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Work {
    pub nodes: u64,
    pub grids: u64,
    pub cells: u64,
    pub prims: u64,
}

impl std::ops::Add for Work {
    type Output = Work;
    fn add(self, o: Work) -> Work {
        Work {
            nodes: self.nodes + o.nodes,
            grids: self.grids + o.grids,
            cells: self.cells + o.cells,
            prims: self.prims + o.prims,
        }
    }
}

impl Work {
    /// The mean over `rays` rays: nodes, grids, cells, primitive tests.
    pub fn per_ray(&self, rays: usize) -> [f64; 4] {
        let n = rays.max(1) as f64;
        [self.nodes, self.grids, self.cells, self.prims].map(|v| v as f64 / n)
    }
}

impl<I: BlockTest> ObjectAccel<I> {
    /// Builds `structure` over `tris` (ids local to them).
    pub fn build(
        structure: ObjectStructure,
        tris: &[Triangle],
        params: BuildParams,
    ) -> Result<Self, GeometryError> {
        Ok(match structure {
            ObjectStructure::Bvh2 => ObjectAccel::Bvh2(Bvh::build(tris, params)?),
            ObjectStructure::Wide => ObjectAccel::Wide(WideBlockBvh::build(tris, params)?),
            ObjectStructure::Wide16 => ObjectAccel::Wide16(WideBlockBvh::build(tris, params)?),
            ObjectStructure::Sbvh => ObjectAccel::Sbvh(WideBlockBvh::build(
                tris,
                BuildParams {
                    builder: Builder::Sbvh,
                    ..params
                },
            )?),
            ObjectStructure::Kd => ObjectAccel::Kd(KdTree::build(tris, KdParams::default())?),
            ObjectStructure::Grid | ObjectStructure::Nested => {
                let nested = structure == ObjectStructure::Nested;
                ObjectAccel::Grid(Grid::build(
                    tris,
                    GridParams::new(Insertion::Exact, nested),
                )?)
            }
            ObjectStructure::Adaptive => {
                ObjectAccel::Grid(Grid::build(tris, GridParams::two_level())?)
            }
        })
    }

    pub fn structure(&self) -> ObjectStructure {
        match self {
            ObjectAccel::Bvh2(_) => ObjectStructure::Bvh2,
            ObjectAccel::Wide(_) => ObjectStructure::Wide,
            ObjectAccel::Sbvh(_) => ObjectStructure::Sbvh,
            ObjectAccel::Wide16(_) => ObjectStructure::Wide16,
            ObjectAccel::Kd(_) => ObjectStructure::Kd,
            ObjectAccel::Grid(g) if g.params.is_two_level() => ObjectStructure::Adaptive,
            ObjectAccel::Grid(g) if g.params.nested => ObjectStructure::Nested,
            ObjectAccel::Grid(_) => ObjectStructure::Grid,
        }
    }

    pub fn bytes(&self) -> usize {
        match self {
            ObjectAccel::Bvh2(b) => b.bytes(),
            ObjectAccel::Wide(w) | ObjectAccel::Sbvh(w) => w.bytes(),
            ObjectAccel::Wide16(w) => w.bytes(),
            ObjectAccel::Kd(k) => k.bytes(),
            ObjectAccel::Grid(g) => g.bytes(),
        }
    }

    /// The closest (with `ANY`, any) hit of `ray`, ids the object's own.
    #[inline(always)]
    pub fn trace<const ANY: bool>(&self, ray: &Ray) -> Option<Hit> {
        match self {
            ObjectAccel::Bvh2(b) => b.trace::<ANY>(ray),
            ObjectAccel::Wide(w) | ObjectAccel::Sbvh(w) => w.trace::<ANY>(ray),
            ObjectAccel::Wide16(w) => w.trace::<ANY>(ray),
            ObjectAccel::Kd(k) => k.trace::<ANY>(ray),
            ObjectAccel::Grid(g) => g.trace::<ANY>(ray),
        }
    }

    /// The closest hit of `ray`, ids the object's own.
    pub fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        self.trace::<false>(ray)
    }

    /// The median nanoseconds per ray of [`ObjectAccel::closest_hit`] over
    /// `runs` passes over `rays` on the calling thread, and the mean work
    /// per ray (nodes, grids, cells, primitive tests): what the object
    /// benches and `volley report --start-cost` measure.
    pub fn time_and_work(&self, rays: &[Ray], runs: usize) -> (f64, [f64; 4]) {
        let work = rays
            .iter()
            .fold(Work::default(), |w, r| w + self.closest_hit_counted(r).1);
        let mut times: Vec<f64> = (0..runs.max(1))
            .map(|_| {
                let start = Instant::now();
                let hits = rays
                    .iter()
                    .filter(|r| self.closest_hit(r).is_some())
                    .count();
                std::hint::black_box(hits);
                start.elapsed().as_secs_f64() * 1e9 / rays.len().max(1) as f64
            })
            .collect();
        times.sort_by(f64::total_cmp);
        (times[times.len() / 2], work.per_ray(rays.len()))
    }

    /// The closest hit of `ray` with the work it took.
    pub fn closest_hit_counted(&self, ray: &Ray) -> (Option<Hit>, Work) {
        match self {
            ObjectAccel::Bvh2(b) => {
                let mut c = TraversalCounters::default();
                let h = b.closest_hit_counted::<SignOrdered>(ray, &mut c);
                (h, tree_work(c))
            }
            ObjectAccel::Wide(w) | ObjectAccel::Sbvh(w) => wide_counted(w, ray),
            ObjectAccel::Wide16(w) => wide_counted(w, ray),
            ObjectAccel::Kd(k) => {
                let mut c = TraversalCounters::default();
                let h = k.closest_hit_counted(ray, &mut c);
                (h, tree_work(c))
            }
            ObjectAccel::Grid(g) => {
                let mut c = GridCounters::default();
                let h = g.closest_hit_counted(ray, false, &mut c);
                let work = Work {
                    nodes: 0,
                    grids: c.grids,
                    cells: c.cells,
                    prims: c.prims,
                };
                (h, work)
            }
        }
    }
}

/// A wide tree's closest hit of `ray`, with its work.
fn wide_counted<K: WideLanes, I: BlockTest>(
    w: &WideBlockBvh<K, I>,
    ray: &Ray,
) -> (Option<Hit>, Work) {
    let mut c = TraversalCounters::default();
    let h = w.closest_hit_counted::<SignOrdered>(ray, &mut c);
    (h, tree_work(c))
}

fn tree_work(c: TraversalCounters) -> Work {
    Work {
        nodes: c.nodes,
        grids: 0,
        cells: 0,
        prims: c.prims,
    }
}

/// An object of a two-level scene: its structure, and the first scene id
/// of its primitives.
pub struct SceneObject<I: BlockTest> {
    pub accel: ObjectAccel<I>,
    /// Added to the structure's primitive ids to make the scene's.
    pub first_id: u32,
    /// Its triangles: the scene's `first_id..first_id + primitives`.
    pub primitives: u32,
    /// For packets, where the structure has no packet kernel: the binary
    /// SAH BVH over the same triangles, which traces the chunks that enough
    /// lanes enter ([`SceneObject::keep_packet_tree`]).
    pub packet_tree: Option<Bvh<Triangle, I>>,
    bounds: Aabb,
    /// Building this object's structure, in milliseconds.
    pub build_ms: f64,
}

/// The fewest lanes of a chunk entering an object that its packet kernel
/// traces; chunks with fewer trace each lane alone by the object's own
/// structure: the hybrid of Benthin, Wald, Woop, Ernst and Mark 2012, at
/// an object's entry.
pub const PACKET_LANES: u32 = 3;

impl<I: BlockTest> SceneObject<I> {
    /// `structure` over the scene's triangles `tris[first_id..]`, `tris`
    /// being exactly the object's.
    pub fn build(
        structure: ObjectStructure,
        tris: &[Triangle],
        first_id: u32,
        params: BuildParams,
    ) -> Result<Self, GeometryError> {
        let start = Instant::now();
        let accel = ObjectAccel::build(structure, tris, params)?;
        Ok(SceneObject {
            accel,
            first_id,
            primitives: tris.len() as u32,
            packet_tree: None,
            bounds: crate::geometry::bounds_of(tris),
            build_ms: start.elapsed().as_secs_f64() * 1e3,
        })
    }

    /// Builds the binary tree packets trace, where the structure is
    /// another tree: `tris` are the scene's triangles (the object's from
    /// `first_id`). Every tree finds the binary tree's closest hits, bit
    /// for bit, with the same triangle test; a grid may not (a closer hit
    /// on a triangle whose box the ray misses, which the grid's padded
    /// cells reach), so a grid object keeps none and traces each lane
    /// alone.
    pub fn keep_packet_tree(
        &mut self,
        tris: &[Triangle],
        params: BuildParams,
    ) -> Result<(), GeometryError> {
        if matches!(
            self.accel,
            ObjectAccel::Wide(_)
                | ObjectAccel::Sbvh(_)
                | ObjectAccel::Wide16(_)
                | ObjectAccel::Kd(_)
        ) {
            let (lo, n) = (self.first_id as usize, self.primitives as usize);
            self.packet_tree = Some(Bvh::build(&tris[lo..lo + n], params)?);
        }
        Ok(())
    }

    /// Bytes of its structure and of the packets' tree.
    pub fn bytes(&self) -> usize {
        self.accel.bytes() + self.packet_tree.as_ref().map_or(0, |b| b.bytes())
    }

    #[inline(always)]
    fn to_scene(&self, h: Hit) -> Hit {
        to_scene(h, self.first_id)
    }
}

impl<I: BlockTest> SceneObject<I> {
    /// The closest hit of each ray, ids the scene's, where `first` (tried
    /// first, for each ray) gives none: the structure is matched once for
    /// the batch, and its kernel runs in the loop.
    pub fn trace_batch(
        &self,
        rays: &[Ray],
        hits: &mut [Option<Hit>],
        first: impl Fn(&Ray) -> Option<Hit>,
    ) {
        #[inline(always)]
        fn each<S: Object>(
            s: &S,
            base: u32,
            rays: &[Ray],
            hits: &mut [Option<Hit>],
            first: impl Fn(&Ray) -> Option<Hit>,
        ) {
            for (r, h) in rays.iter().zip(hits.iter_mut()) {
                // A `match`, not `Option::or_else`, which the compiler kept
                // as a call per ray around the whole traversal.
                *h = match first(r) {
                    Some(hit) => Some(hit),
                    None => s.trace::<false>(r).map(|h| to_scene(h, base)),
                };
            }
        }
        match &self.accel {
            ObjectAccel::Bvh2(b) => each(b, self.first_id, rays, hits, first),
            ObjectAccel::Wide(w) | ObjectAccel::Sbvh(w) => {
                each(w, self.first_id, rays, hits, first)
            }
            ObjectAccel::Wide16(w) => each(w, self.first_id, rays, hits, first),
            ObjectAccel::Kd(k) => each(k, self.first_id, rays, hits, first),
            ObjectAccel::Grid(g) => each(g, self.first_id, rays, hits, first),
        }
    }
}

/// Packets are traced by the binary BVH's packet kernel: the object's own
/// structure, or the tree kept for packets. Without either, each lane is
/// traced alone.
impl<I: BlockTest> PacketObject for SceneObject<I> {
    fn packet_lanes(&self) -> u32 {
        match (&self.accel, &self.packet_tree) {
            (ObjectAccel::Bvh2(_), _) | (_, Some(_)) => PACKET_LANES,
            _ => u32::MAX,
        }
    }

    #[inline]
    fn trace_chunks<K: Lanes, const R: usize, const ANY: bool>(
        &self,
        chunks: &mut [RayChunk<K>; R],
    ) {
        let tree = match (&self.accel, &self.packet_tree) {
            (ObjectAccel::Bvh2(b), _) | (_, Some(b)) => b,
            _ => return lane_by_lane(chunks, |r| self.trace::<ANY>(r)),
        };
        tree.trace_chunks::<K, R, ANY>(chunks);
        for c in chunks.iter_mut() {
            let mut bits = c.valid.bits();
            while bits != 0 {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let prim = K::ids_lane(c.prim, i);
                if prim != NO_HIT {
                    K::ids_set_lane(&mut c.prim, i, prim + self.first_id);
                }
            }
        }
    }
}

impl<I: BlockTest> Object for SceneObject<I> {
    fn bounds(&self) -> Aabb {
        self.bounds
    }

    #[inline]
    fn trace<const ANY: bool>(&self, ray: &Ray) -> Option<Hit> {
        self.accel.trace::<ANY>(ray).map(|h| self.to_scene(h))
    }

    /// Steps are nodes in a tree and cells in a grid.
    fn trace_counted(&self, ray: &Ray) -> (Option<Hit>, u64, u64) {
        let (h, w) = self.accel.closest_hit_counted(ray);
        (h.map(|h| self.to_scene(h)), w.nodes + w.cells, w.prims)
    }
}

/// A hit of an object's structure as the scene's: its primitive id offset
/// by the object's first id.
#[inline(always)]
fn to_scene(h: Hit, first_id: u32) -> Hit {
    Hit {
        prim: h.prim + first_id,
        ..h
    }
}
