//! What traversal does at a leaf: a leaf-test value ([`LeafTest`]) that a
//! tree's walk hands each leaf's item range.
//!
//! The test is a value with `&self`, not a static function, so it may carry
//! context: the primitives in leaf order ([`PrimLeaves`]), or the objects
//! and transforms of a two-level scene's instances
//! ([`super::instance::InstanceLeaves`]), whose leaf test descends into
//! another structure.

use crate::geometry::{Intersector, Primitive};
use crate::ray::{Hit, Ray};
use std::marker::PhantomData;
use std::ops::Range;

/// A test of a leaf's items against one ray.
pub trait LeafTest: Send + Sync {
    /// Per-ray constants made once before traversal.
    type Prepared: Copy;
    fn prepare(&self, ray: &Ray) -> Self::Prepared;
    /// Tests the items `items` against `ray` in `(ray.tmin, tmax]`, where
    /// `tmax` is `best`'s distance (or `ray.tmax` with no hit yet), and
    /// replaces `best` with every closer hit under [`Hit::closer_than`],
    /// `tmax` with its distance. With `ANY`, returns `true` at the first hit
    /// (left in `best`), which ends the traversal.
    fn test<const ANY: bool>(
        &self,
        pre: &Self::Prepared,
        ray: &Ray,
        items: Range<usize>,
        best: &mut Option<Hit>,
        tmax: &mut f32,
    ) -> bool;
}

/// Primitives in a tree's leaf order with their input ids, tested by the
/// intersector `I`: the leaves of a one-level BVH.
#[derive(Clone, Debug)]
pub struct PrimLeaves<P: Primitive, I: Intersector<P>> {
    /// Primitives in leaf order.
    pub prims: Vec<P>,
    /// `ids[i]` is the input index of `prims[i]`.
    pub ids: Vec<u32>,
    /// The number of input primitives: `prims.len()`, or fewer where
    /// spatial splits put a primitive in several leaves.
    pub inputs: usize,
    _intersector: PhantomData<I>,
}

impl<P: Primitive, I: Intersector<P>> PrimLeaves<P, I> {
    /// The primitives `prims` in the leaf order `order` (input indices).
    pub fn new(prims: &[P], order: Vec<u32>) -> Self {
        PrimLeaves {
            prims: order.iter().map(|&i| prims[i as usize]).collect(),
            ids: order,
            inputs: prims.len(),
            _intersector: PhantomData,
        }
    }

    pub fn len(&self) -> usize {
        self.prims.len()
    }

    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    /// Bytes of the primitives and their ids.
    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(&self.prims[..]) + std::mem::size_of_val(&self.ids[..])
    }
}

impl<P: Primitive, I: Intersector<P>> LeafTest for PrimLeaves<P, I> {
    type Prepared = I::Prepared;

    #[inline(always)]
    fn prepare(&self, ray: &Ray) -> I::Prepared {
        I::prepare(ray)
    }

    #[inline(always)]
    fn test<const ANY: bool>(
        &self,
        pre: &I::Prepared,
        ray: &Ray,
        items: Range<usize>,
        best: &mut Option<Hit>,
        tmax: &mut f32,
    ) -> bool {
        let (prims, ids) = (&self.prims[items.clone()], &self.ids[items]);
        for (prim, &id) in prims.iter().zip(ids) {
            if let Some(h) = I::intersect(pre, prim, ray, *tmax) {
                let hit = h.of(id);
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
