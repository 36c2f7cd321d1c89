//! Leaves as SoA blocks of `K::LANES` triangles: one ray tests a whole
//! block in one pass of the watertight or the Möller–Trumbore test, lanes
//! holding triangles (as Embree's `Triangle4`/`Triangle8` leaves and
//! tinybvh's BVH8_CPU do).
//!
//! Each leaf starts a new block; a leaf of `n` triangles takes
//! `ceil(n / K)` blocks, and the lanes past its last triangle are padding
//! that never hits. Every lane computes what the one-triangle test
//! computes, bit for bit, so the hits are those of [`PrimLeaves`] over the
//! same tree.

use super::node::{Handle, WideLanes, WideNode};
use crate::bvh::leaf::{LeafTest, PrimLeaves};
use crate::geometry::{
    LaneHit, MollerTrumbore, PacketIntersector, Plucker, Triangle, Watertight, WatertightLanes,
    moller_trumbore_edge_lanes, plucker_lanes, watertight_lanes,
};
use crate::ray::{Hit, Ray};
use crate::simd::{Lanes, Mask, V3};
use glam::Vec3;
use std::marker::PhantomData;
use std::ops::Range;

/// `K::LANES` triangles: per lane the three vertex columns of the block's
/// test ([`BlockTest::columns`]: the vertices, or a vertex and two edges)
/// and the plane normal ([`Triangle::plane_normal`], from which the
/// watertight test takes `t`), their input ids, and the lanes that can be
/// hit (not padding, not degenerate). Aligned to a cache line, so a block
/// touches no more lines than its size needs (a 4-lane block pads from 224
/// to 256 bytes).
#[repr(C, align(64))]
pub struct Block<K: Lanes> {
    /// The test's three columns of each lane's triangle.
    pub v: [V3<K>; 3],
    pub normal: V3<K>,
    pub ids: K::Ids,
    pub live: u32,
}

impl<K: Lanes> Clone for Block<K> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<K: Lanes> Copy for Block<K> {}

const _: () = assert!(std::mem::size_of::<Block<wide::f32x4>>() == 4 * 64);
const _: () = assert!(std::mem::size_of::<Block<wide::f32x8>>() == 7 * 64);
const _: () = assert!(std::mem::size_of::<Block<wide::f32x16>>() == 14 * 64);

/// A triangle test that tests a whole [`Block`] in one pass, each lane
/// computing bit for bit what the test's one-triangle form computes.
pub trait BlockTest: PacketIntersector<Triangle> + 'static {
    /// The ray's constants in every lane.
    type BlockRay<K: Lanes>: Copy;
    /// What a block stores of a triangle of vertices `v` in its three
    /// columns: what the test reads, computed once at build. The vertices
    /// themselves unless the test says otherwise.
    #[inline(always)]
    fn columns(v: [Vec3; 3]) -> [Vec3; 3] {
        v
    }
    fn block_ray<K: Lanes>(ray: &Ray) -> Self::BlockRay<K>;
    fn test_block<K: Lanes>(
        ray: &Self::BlockRay<K>,
        block: &Block<K>,
        tmin: K,
        tmax: K,
    ) -> LaneHit<K>;
}

/// The ray's origin and direction in every lane, and the watertight
/// test's shear.
#[derive(Clone, Copy)]
pub struct WatertightBlockRay<K: Lanes> {
    shear: WatertightLanes<K>,
    origin: V3<K>,
    dir: V3<K>,
}

impl BlockTest for Watertight {
    type BlockRay<K: Lanes> = WatertightBlockRay<K>;

    #[inline(always)]
    fn block_ray<K: Lanes>(ray: &Ray) -> WatertightBlockRay<K> {
        let dir = V3::splat(ray.dir);
        WatertightBlockRay {
            shear: WatertightLanes::new(&dir),
            origin: V3::splat(ray.origin),
            dir,
        }
    }

    #[inline(always)]
    fn test_block<K: Lanes>(
        ray: &WatertightBlockRay<K>,
        block: &Block<K>,
        tmin: K,
        tmax: K,
    ) -> LaneHit<K> {
        watertight_lanes(
            &ray.shear,
            block.v,
            &ray.origin,
            &ray.dir,
            tmin,
            tmax,
            || (block.normal, !K::mask_from_bits(block.live)),
        )
    }
}

impl BlockTest for MollerTrumbore {
    /// Origin and direction.
    type BlockRay<K: Lanes> = (V3<K>, V3<K>);

    /// The first vertex and the edges from it to the others, `v1 - v0`
    /// and `v2 - v0`, rounded as the one-triangle test rounds them, so no
    /// block test subtracts them again.
    #[inline(always)]
    fn columns([v0, v1, v2]: [Vec3; 3]) -> [Vec3; 3] {
        [v0, v1 - v0, v2 - v0]
    }

    #[inline(always)]
    fn block_ray<K: Lanes>(ray: &Ray) -> (V3<K>, V3<K>) {
        (V3::splat(ray.origin), V3::splat(ray.dir))
    }

    #[inline(always)]
    fn test_block<K: Lanes>(
        (origin, dir): &(V3<K>, V3<K>),
        block: &Block<K>,
        tmin: K,
        tmax: K,
    ) -> LaneHit<K> {
        moller_trumbore_edge_lanes(block.v, origin, dir, tmin, tmax, || {
            !K::mask_from_bits(block.live)
        })
    }
}

/// The ray's origin, direction and reciprocal direction in every lane.
#[derive(Clone, Copy)]
pub struct PluckerBlockRay<K: Lanes> {
    origin: V3<K>,
    dir: V3<K>,
    inv: V3<K>,
}

impl BlockTest for Plucker {
    type BlockRay<K: Lanes> = PluckerBlockRay<K>;

    #[inline(always)]
    fn block_ray<K: Lanes>(ray: &Ray) -> PluckerBlockRay<K> {
        let (origin, dir) = (V3::splat(ray.origin), V3::splat(ray.dir));
        PluckerBlockRay {
            inv: <Plucker as PacketIntersector<Triangle>>::prepare_lanes(&origin, &dir),
            origin,
            dir,
        }
    }

    #[inline(always)]
    fn test_block<K: Lanes>(
        ray: &PluckerBlockRay<K>,
        block: &Block<K>,
        tmin: K,
        tmax: K,
    ) -> LaneHit<K> {
        plucker_lanes(&ray.inv, block.v, &ray.origin, &ray.dir, tmin, tmax, || {
            (block.normal, !K::mask_from_bits(block.live))
        })
    }
}

/// A tree's leaves as triangle blocks, in leaf order, tested with `T`.
pub struct TriangleBlocks<K: Lanes, T> {
    pub blocks: Vec<Block<K>>,
    /// Triangles held (padding excluded).
    pub triangles: usize,
    _test: PhantomData<T>,
}

impl<K: Lanes, T: BlockTest> TriangleBlocks<K, T> {
    /// The blocks of `leaves` in the leaf order of `nodes`, whose leaf
    /// handles are rewritten to name their blocks' lanes (the handle's
    /// first primitive becomes the first lane, `block * K`). `None` when a
    /// lane index would pass the handle's 27 bits.
    pub fn from_leaves<N: WideLanes>(
        nodes: &mut [WideNode<N>],
        leaves: &PrimLeaves<Triangle, T>,
    ) -> Option<Self> {
        let blocks_of = |node: &WideNode<N>| -> usize {
            node.slots()
                .filter_map(|slot| node.handle(slot).leaf_range())
                .map(|r| r.len().div_ceil(K::LANES))
                .sum()
        };
        let count: usize = nodes.iter().map(blocks_of).sum();
        let mut blocks = Vec::with_capacity(count);
        for node in nodes.iter_mut() {
            let mut occupied = [0usize; 16];
            let mut len = 0;
            for slot in node.slots() {
                occupied[len] = slot;
                len += 1;
            }
            for &slot in &occupied[..len] {
                let Some(range) = node.handle(slot).leaf_range() else {
                    continue;
                };
                let first_lane = blocks.len() * K::LANES;
                if first_lane >= Handle::MAX_FIRST {
                    return None;
                }
                for start in range.clone().step_by(K::LANES) {
                    let lanes = start..(start + K::LANES).min(range.end);
                    blocks.push(Self::block(&leaves.prims, &leaves.ids, lanes));
                }
                let bounds = node.slot_bounds(slot);
                node.set(slot, &bounds, Handle::leaf(first_lane, range.len()));
            }
        }
        Some(TriangleBlocks {
            blocks,
            triangles: leaves.len(),
            _test: PhantomData,
        })
    }

    /// The block of the leaf-order triangles `items` (at most `K`), its
    /// other lanes padding.
    fn block(prims: &[Triangle], ids: &[u32], items: Range<usize>) -> Block<K> {
        let (prims, ids) = (&prims[items.clone()], &ids[items]);
        // Per lane: the test's columns as 9 coordinates, then the plane normal;
        // padding lanes NaN. A lane is live unless its triangle has zero
        // area (no plane normal).
        let mut live = 0;
        let lanes: [[f32; 12]; 16] = std::array::from_fn(|lane| match prims.get(lane) {
            Some(t) => {
                let normal = t.plane_normal();
                live |= (normal.is_some() as u32) << lane;
                let n = normal.unwrap_or(glam::Vec3::NAN);
                let [a, b, c] = T::columns(t.vertices());
                [a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z, n.x, n.y, n.z]
            }
            None => [f32::NAN; 12],
        });
        let coord = |k: usize| K::from_fn(|lane| lanes[lane][k]);
        let v = std::array::from_fn(|k| V3::new(coord(3 * k), coord(3 * k + 1), coord(3 * k + 2)));
        let normal = V3::new(coord(9), coord(10), coord(11));
        let mut id_lanes = K::ids_splat(u32::MAX);
        for (lane, &id) in ids.iter().enumerate() {
            K::ids_set_lane(&mut id_lanes, lane, id);
        }
        Block {
            v,
            normal,
            ids: id_lanes,
            live,
        }
    }

    /// Lanes holding a triangle over all lanes.
    pub fn fill(&self) -> f64 {
        self.triangles as f64 / (self.blocks.len() * K::LANES).max(1) as f64
    }

    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(&self.blocks[..])
    }
}

impl<K: Lanes, T: BlockTest> LeafTest for TriangleBlocks<K, T> {
    type Prepared = T::BlockRay<K>;

    #[inline(always)]
    fn prepare(&self, ray: &Ray) -> T::BlockRay<K> {
        T::block_ray(ray)
    }

    /// `items` are the leaf's lanes: its first block's first lane and its
    /// triangle count.
    #[inline(always)]
    fn test<const ANY: bool>(
        &self,
        pre: &T::BlockRay<K>,
        ray: &Ray,
        items: Range<usize>,
        best: &mut Option<Hit>,
        tmax: &mut f32,
    ) -> bool {
        let first = items.start / K::LANES;
        let count = items.len().div_ceil(K::LANES);
        for block in &self.blocks[first..first + count] {
            let h = T::test_block(pre, block, K::splat(ray.tmin), K::splat(*tmax));
            let mut bits = h.mask.bits();
            while bits != 0 {
                let lane = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let hit = Hit::new(
                    K::ids_lane(block.ids, lane),
                    h.t.lane(lane),
                    h.u.lane(lane),
                    h.v.lane(lane),
                );
                if ANY {
                    *best = Some(hit);
                    return true;
                }
                if best.is_none_or(|b| hit.closer_than(&b)) {
                    *best = Some(hit);
                    *tmax = hit.t;
                }
            }
        }
        false
    }
}
