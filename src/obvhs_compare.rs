//! obvhs's BVH2 and CWBVH behind volley's [`Accelerator`] interface, so the
//! report measures them beside volley's own structures on the same rays.
//!
//! Only for comparison (feature `compare`): the tracing library never calls
//! obvhs. Each is built from the same triangles at one of obvhs's documented
//! build presets and traced with obvhs's own traversal and triangle test
//! (its Möller–Trumbore variant). Triangles are reordered into obvhs's leaf
//! order, as its examples recommend, so no indirection handicaps it; the
//! original id is recovered for scoring.

use crate::accel::Accelerator;
use crate::accel::spec::{AccelSpec, ObvhsPreset, ObvhsSpec, ObvhsTree};
use crate::geometry::Triangle;
use crate::ray::{Hit, Ray};
use glam::Vec3A;
use obvhs::{BvhBuildParams, bvh2::Bvh2, cwbvh::CwBvh, ray::RayHit};
use std::time::{Duration, Instant};

/// obvhs's build parameters of a preset.
fn preset(preset: ObvhsPreset) -> BvhBuildParams {
    match preset {
        ObvhsPreset::Fastest => BvhBuildParams::fastest_build(),
        ObvhsPreset::VeryFast => BvhBuildParams::very_fast_build(),
        ObvhsPreset::Fast => BvhBuildParams::fast_build(),
        ObvhsPreset::Medium => BvhBuildParams::medium_build(),
        ObvhsPreset::Slow => BvhBuildParams::slow_build(),
        ObvhsPreset::VerySlow => BvhBuildParams::very_slow_build(),
    }
}

enum Tree {
    Bvh2(Bvh2),
    CwBvh(CwBvh),
}

/// An obvhs BVH over triangles in its leaf order.
pub struct Obvhs {
    name: String,
    tree: Tree,
    /// Triangles in obvhs leaf order.
    tris: Vec<obvhs::triangle::Triangle>,
    /// Original id of each triangle in `tris`.
    ids: Vec<u32>,
    build_ms: f64,
}

fn to_obvhs(t: &Triangle) -> obvhs::triangle::Triangle {
    obvhs::triangle::Triangle {
        v0: Vec3A::from(t.v0),
        v1: Vec3A::from(t.v1),
        v2: Vec3A::from(t.v2),
    }
}

impl Obvhs {
    /// Builds `obvhs-{bvh2|cwbvh}-{preset}`. The build time includes the
    /// conversion to obvhs's triangle type.
    pub fn build(spec: ObvhsSpec, tris: &[Triangle]) -> Self {
        let params = preset(spec.preset);
        let start = Instant::now();
        let input: Vec<_> = tris.iter().map(to_obvhs).collect();
        let mut d = Duration::default();
        let (tree, order) = match spec.tree {
            ObvhsTree::Bvh2 => {
                let b = obvhs::bvh2::builder::build_bvh2_from_tris(&input, params, &mut d);
                let order = b.primitive_indices.clone();
                (Tree::Bvh2(b), order)
            }
            ObvhsTree::Cwbvh => {
                let b = obvhs::cwbvh::builder::build_cwbvh_from_tris(&input, params, &mut d);
                let order = b.primitive_indices.clone();
                (Tree::CwBvh(b), order)
            }
        };
        let reordered = order.iter().map(|&i| input[i as usize]).collect();
        let build_ms = start.elapsed().as_secs_f64() * 1e3;
        Obvhs {
            name: AccelSpec::Obvhs(spec).to_string(),
            tree,
            tris: reordered,
            ids: order,
            build_ms,
        }
    }

    #[inline]
    fn hit(&self, r: &Ray) -> Option<Hit> {
        let ray = obvhs::ray::Ray::new(Vec3A::from(r.origin), Vec3A::from(r.dir), r.tmin, r.tmax);
        let mut hit = RayHit::none();
        let tris = &self.tris;
        let found = match &self.tree {
            Tree::Bvh2(b) => b.ray_traverse(ray, &mut hit, |ray, id| tris[id].intersect(ray)),
            Tree::CwBvh(b) => b.ray_traverse(ray, &mut hit, |ray, id| tris[id].intersect(ray)),
        };
        found.then(|| Hit::new(self.ids[hit.primitive_id as usize], hit.t, 0.0, 0.0))
    }
}

impl Accelerator for Obvhs {
    fn name(&self) -> &str {
        &self.name
    }

    fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        if ray.validate().is_err() {
            return None;
        }
        self.hit(ray)
    }

    fn any_hit(&self, ray: &Ray) -> bool {
        self.closest_hit(ray).is_some()
    }

    fn trace(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.hit(r);
        }
    }

    fn build_ms(&self) -> f64 {
        self.build_ms
    }

    fn bytes(&self) -> usize {
        let tree = match &self.tree {
            Tree::Bvh2(b) => {
                b.nodes.len() * size_of::<obvhs::bvh2::node::Bvh2Node>()
                    + b.primitive_indices.len() * 4
            }
            Tree::CwBvh(b) => {
                b.nodes.len() * size_of::<obvhs::cwbvh::node::CwBvhNode>()
                    + b.primitive_indices.len() * 4
            }
        };
        tree + self.tris.len() * size_of::<obvhs::triangle::Triangle>() + self.ids.len() * 4
    }

    fn stats(&self) -> Vec<(&'static str, String)> {
        let nodes = match &self.tree {
            Tree::Bvh2(b) => b.nodes.len(),
            Tree::CwBvh(b) => b.nodes.len(),
        };
        vec![
            ("primitives", self.tris.len().to_string()),
            ("nodes", nodes.to_string()),
            ("bytes", self.bytes().to_string()),
            ("build ms", format!("{:.1}", self.build_ms)),
        ]
    }
}
