//! Child-visit orders, a compile-time policy of the traversal kernels.
//!
//! Both children of an inner node are tested against the ray before either is
//! entered; the policy picks which to enter first (the other is pushed with its
//! entry distance and skipped later if that lies beyond the closest hit).
//! The left child always holds the primitives whose centres lie below the
//! split on the node's axis, so "left first" means "lower side first".

use crate::accel::spec::Order;
use crate::ray::Ray;

/// Which child an inner node enters first.
pub trait ChildOrder: Copy + Send + Sync + Default + 'static {
    /// The order's keyword in accelerator names.
    const ORDER: Order;
    /// Its name, `ORDER`'s keyword.
    const NAME: &'static str = Self::ORDER.name();
    /// `true` to enter the left child first. `t_left`/`t_right` are the
    /// children's entry distances (both children were hit).
    fn left_first(ray: &Ray, axis: usize, t_left: f32, t_right: f32) -> bool;
}

/// Always the left child first: a static order.
#[derive(Clone, Copy, Debug, Default)]
pub struct LeftFirst;

/// The Utah notes' order: the child on the near side of the split axis
/// first, from the ray's stored sign bit (`posneg`). A ray moving towards
/// `+axis` meets the lower (left) child first.
#[derive(Clone, Copy, Debug, Default)]
pub struct SignOrdered;

/// The reverse of [`SignOrdered`]: the far side first. The notes report it
/// as worse than either static order; kept to measure that claim.
#[derive(Clone, Copy, Debug, Default)]
pub struct ReversedSign;

/// The child with the smaller entry distance first (ties go left).
#[derive(Clone, Copy, Debug, Default)]
pub struct DistanceOrdered;

impl ChildOrder for LeftFirst {
    const ORDER: Order = Order::Left;
    #[inline(always)]
    fn left_first(_: &Ray, _: usize, _: f32, _: f32) -> bool {
        true
    }
}

impl ChildOrder for SignOrdered {
    const ORDER: Order = Order::Sign;
    #[inline(always)]
    fn left_first(ray: &Ray, axis: usize, _: f32, _: f32) -> bool {
        ray.sign[axis] == 0
    }
}

impl ChildOrder for ReversedSign {
    const ORDER: Order = Order::ReversedSign;
    #[inline(always)]
    fn left_first(ray: &Ray, axis: usize, _: f32, _: f32) -> bool {
        ray.sign[axis] != 0
    }
}

impl ChildOrder for DistanceOrdered {
    const ORDER: Order = Order::Distance;
    #[inline(always)]
    fn left_first(_: &Ray, _: usize, t_left: f32, t_right: f32) -> bool {
        t_left <= t_right
    }
}
