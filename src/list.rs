//! The brute-force accelerator: every primitive tested against every ray.
//!
//! No structure at all, so nothing to get wrong but the test itself: the
//! slow reference that the tests hold every structure to (with the same
//! ray–primitive test, a structure's closest hit is the list's, triangle
//! and `t` bit for bit), and the smallest example of an entry in the
//! registry ([`crate::accel::registry`](mod@crate::accel::registry)). Its cost is linear in the scene,
//! so it is never in the report's default set.

use crate::accel::Accelerator;
use crate::accel::spec::{AccelSpec, ListSpec};
use crate::geometry::{GeometryError, Intersector, Primitive, validate_all};
use crate::packet::RayStream;
use crate::ray::{Hit, Ray};
use crate::work::{RayWork, WorkBasis};
use std::marker::PhantomData;
use std::time::Instant;

/// The primitives in input order, tested one after another with `I`.
pub struct ListAccelerator<P: Primitive, I: Intersector<P>> {
    prims: Vec<P>,
    name: String,
    build_ms: f64,
    _test: PhantomData<I>,
}

impl<P: Primitive, I: Intersector<P>> ListAccelerator<P, I> {
    /// Copies the primitives after the checks every structure makes
    /// ([`validate_all`]).
    pub fn build(prims: &[P]) -> Result<Self, GeometryError> {
        let start = Instant::now();
        validate_all(prims)?;
        let prims = prims.to_vec();
        Ok(ListAccelerator {
            prims,
            name: AccelSpec::List(ListSpec { test: I::TEST }).to_string(),
            build_ms: start.elapsed().as_secs_f64() * 1e3,
            _test: PhantomData,
        })
    }

    /// The closest hit (ties to the lower id, as [`Hit::closer_than`]
    /// decides), or with `ANY_HIT` the first hit in id order.
    fn first_or_closest<const ANY_HIT: bool>(&self, ray: &Ray) -> Option<Hit> {
        if ray.validate().is_err() {
            return None;
        }
        let pre = I::prepare(ray);
        let mut best: Option<Hit> = None;
        for (id, prim) in self.prims.iter().enumerate() {
            let tmax = best.map_or(ray.tmax, |b| b.t);
            if let Some(h) = I::intersect(&pre, prim, ray, tmax) {
                let hit = h.of(id as u32);
                if ANY_HIT {
                    return Some(hit);
                }
                if best.is_none_or(|b| hit.closer_than(&b)) {
                    best = Some(hit);
                }
            }
        }
        best
    }
}

impl<P: Primitive, I: Intersector<P>> Accelerator for ListAccelerator<P, I> {
    fn name(&self) -> &str {
        &self.name
    }

    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        self.first_or_closest::<false>(ray)
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        self.first_or_closest::<true>(ray).is_some()
    }

    fn trace(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.closest_hit(r);
        }
    }

    fn build_ms(&self) -> f64 {
        self.build_ms
    }

    fn bytes(&self) -> usize {
        std::mem::size_of_val(&self.prims[..])
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        vec![
            ("primitives", self.prims.len().to_string()),
            ("bytes", self.bytes().to_string()),
            ("build ms", format!("{:.1}", self.build_ms)),
        ]
    }

    /// Every valid ray visits one node, the list as one leaf, and tests
    /// every primitive.
    fn work_per_ray(&self, stream: &RayStream, _: Option<usize>) -> Option<RayWork> {
        let mut work = RayWork::zeros(stream.len(), "nodes", WorkBasis::Ray, false);
        for (k, r) in stream.rays.iter().enumerate() {
            if r.validate().is_ok() {
                work.steps[k] = 1.0;
                work.prims[k] = self.prims.len() as f32;
            }
        }
        Some(work)
    }
}
