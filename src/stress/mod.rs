//! The numerical-stability stress suite: scenes and rays chosen to break
//! floating-point ray tracing, each case a deterministic generator used by
//! the tests (small size) and by `volley report --stress` (large size).
//!
//! Every case carries, besides its triangles and rays, what each ray must do
//! whatever the reference says ([`Expect`]): rays from inside a closed mesh
//! must hit (a miss is a **leak**), invalid rays and rays at degenerate
//! triangles must miss, rays leaving a surface must not hit the triangle
//! they leave (a **self-hit**). [`score`] counts those beside the usual
//! error columns against the f64 reference ([`crate::score`]).
//!
//! One file per family of cases:
//! - [`axis`]: axis-parallel rays with `±0` components, rays along BVH box
//!   faces and along grid cell planes;
//! - [`closed`]: rays aimed exactly at shared vertices and along shared
//!   edges of closed solids, also translated by 10⁶ and 10⁷ and scaled by
//!   10⁻⁶;
//! - [`surface`]: grazing rays, sliver triangles (aspect ratio 10⁶) and
//!   degenerate triangles;
//! - [`scale`]: the teapot-in-a-stadium scene at size ratios 10² to 10⁵;
//! - [`small`]: flat scenes, one, two and identical primitives, the empty
//!   scene;
//! - [`bounce`]: rays starting on a surface, with and without the
//!   protocol's offset;
//! - [`invalid`]: NaN, infinite and zero directions, empty intervals,
//!   interleaved with valid rays in every packet lane;
//! - [`mesh`]: closed solids as indexed meshes, and the errors for bad
//!   indices and vertices.

pub mod axis;
pub mod bounce;
pub mod closed;
pub mod invalid;
pub mod mesh;
pub mod scale;
pub mod small;
pub mod surface;

use crate::geometry::Triangle;
use crate::ray::{Hit, Ray};
use crate::reference::RefHit;
use crate::scene::Pcg32;
use crate::score::ErrorStats;

/// How large the cases are: [`StressSize::Small`] for the tests (a few
/// thousand rays per case), [`StressSize::Large`] for the report (more than
/// 10⁷ rays over all cases).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StressSize {
    Small,
    Large,
}

impl StressSize {
    /// Rays per case.
    pub fn rays(self) -> usize {
        match self {
            StressSize::Small => 1500,
            StressSize::Large => 560_000,
        }
    }

    /// Rays per case for the slow cases (every ray of the stadium at a ratio
    /// of 10⁵, or of a fan of slivers, tests hundreds of triangles).
    pub fn rays_slow(self) -> usize {
        match self {
            StressSize::Small => 1000,
            StressSize::Large => 150_000,
        }
    }

    pub fn is_large(self) -> bool {
        self == StressSize::Large
    }
}

/// What a ray must do, whatever the reference says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Expect {
    /// Nothing beyond agreeing with the reference.
    Any,
    /// Must hit something (it starts inside a closed mesh, or aims at the
    /// interior of a surface that covers its target): a miss is a leak.
    Hit,
    /// Must hit nothing: an invalid ray, or a ray at degenerate triangles.
    Miss,
    /// Leaves the surface of this triangle: a hit on it is a self-hit.
    Leaves(u32),
}

/// One stress case: a scene and its rays.
#[derive(Clone, Debug)]
pub struct StressCase {
    /// Stable name, the report's `scene`.
    pub name: String,
    pub tris: Vec<Triangle>,
    pub rays: Vec<Ray>,
    /// One per ray.
    pub expect: Vec<Expect>,
}

impl StressCase {
    pub fn new(name: impl Into<String>, tris: Vec<Triangle>) -> Self {
        StressCase {
            name: name.into(),
            tris,
            rays: Vec::new(),
            expect: Vec::new(),
        }
    }

    pub fn push(&mut self, ray: Ray, expect: Expect) {
        self.rays.push(ray);
        self.expect.push(expect);
    }

    pub fn count(&self, e: impl Fn(&Expect) -> bool) -> usize {
        self.expect.iter().filter(|x| e(x)).count()
    }
}

/// A case's robustness counts beside its error against the reference.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StressScore {
    pub errors: ErrorStats,
    /// [`Expect::Hit`] rays, and how many of them missed.
    pub must_hit: usize,
    pub leaks: usize,
    /// [`Expect::Miss`] rays, and how many of them hit.
    pub must_miss: usize,
    pub forbidden_hits: usize,
    /// [`Expect::Leaves`] rays, and how many hit the triangle they leave.
    pub leaving: usize,
    pub self_hits: usize,
    /// Hits with a NaN or infinite `t`, `u` or `v`.
    pub non_finite: usize,
}

/// Scores one accelerator's hits on a case against the reference hits and
/// the case's expectations.
pub fn score(case: &StressCase, hits: &[Option<Hit>], reference: &[Option<RefHit>]) -> StressScore {
    assert_eq!(hits.len(), case.rays.len(), "one hit per ray");
    let mut s = StressScore {
        errors: ErrorStats::compare(hits, reference),
        ..Default::default()
    };
    for (h, e) in hits.iter().zip(&case.expect) {
        if let Some(h) = h
            && !(h.t.is_finite() && h.u.is_finite() && h.v.is_finite())
        {
            s.non_finite += 1;
        }
        match *e {
            Expect::Any => {}
            Expect::Hit => {
                s.must_hit += 1;
                s.leaks += h.is_none() as usize;
            }
            Expect::Miss => {
                s.must_miss += 1;
                s.forbidden_hits += h.is_some() as usize;
            }
            Expect::Leaves(prim) => {
                s.leaving += 1;
                s.self_hits += h.is_some_and(|h| h.prim == prim) as usize;
            }
        }
    }
    s
}

/// Every case at the given size, in a fixed order. Deterministic: the same
/// size gives the same triangles and rays, bit for bit.
pub fn cases(size: StressSize) -> Vec<StressCase> {
    let mut out = Vec::new();
    out.extend(axis::cases(size));
    out.extend(closed::cases(size));
    out.extend(surface::cases(size));
    out.extend(scale::cases(size));
    out.extend(small::cases(size));
    out.extend(bounce::cases(size));
    out.extend(invalid::cases(size));
    out
}

/// The names of [`cases`], without generating them.
pub fn case_names() -> Vec<String> {
    cases_by_name(StressSize::Small, None)
        .into_iter()
        .map(|c| c.name)
        .collect()
}

/// The cases whose name starts with `prefix` (all when `None`).
pub fn cases_by_name(size: StressSize, prefix: Option<&str>) -> Vec<StressCase> {
    cases(size)
        .into_iter()
        .filter(|c| prefix.is_none_or(|p| c.name.starts_with(p)))
        .collect()
}

/// A seeded generator for one case.
pub(crate) fn rng(case: &str) -> Pcg32 {
    let seed = case.bytes().fold(0xcbf29ce484222325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    });
    Pcg32::new(seed, 0x57)
}

/// A uniformly random unit vector.
pub(crate) fn unit_vector(rng: &mut Pcg32) -> glam::Vec3 {
    loop {
        let v = glam::Vec3::new(
            rng.range_f32(-1.0, 1.0),
            rng.range_f32(-1.0, 1.0),
            rng.range_f32(-1.0, 1.0),
        );
        let l = v.length_squared();
        if l > 1e-4 && l <= 1.0 {
            return v / l.sqrt();
        }
    }
}

impl StressCase {
    /// The case as a scene (for building accelerators by name), with a
    /// camera looking at its box.
    pub fn scene(&self) -> crate::scene::Scene {
        let b = self.tris.iter().fold(crate::aabb::Aabb::EMPTY, |a, t| {
            a.union(&<Triangle as crate::geometry::Primitive>::bounds(t))
        });
        let (center, diag) = if b.is_empty() {
            (glam::Vec3::ZERO, 1.0)
        } else {
            (b.center(), b.diagonal().max(1e-30))
        };
        crate::scene::Scene {
            name: self.name.clone(),
            geometry: crate::scene::Geometry::Triangles(self.tris.clone()),
            camera: crate::scene::Camera::new(
                center + glam::Vec3::new(0.0, 0.0, 2.0 * diag),
                center,
                45.0,
            ),
            objects: Vec::new(),
            instances: Vec::new(),
        }
    }
}

/// The accelerators the stress report runs when none are named: both
/// triangle tests on the scalar sign-ordered SAH BVH, the midpoint builder,
/// both tests on a 16-lane packet, the large 256-ray packet, and the exact
/// bricked nested grid with both tests (a flat grid is left out: it takes
/// minutes on the stadium at ratio 10⁵), and the watertight kd-tree, one
/// ray at a time and in 8-lane packets.
pub fn default_accelerators() -> Vec<String> {
    [
        "bvh2-sah-sign-scalar-wt",
        "bvh2-sah-sign-scalar-mt",
        "bvh2-mid-sign-scalar-wt",
        "bvh2-sah-sign-packet16-wt",
        "bvh2-sah-sign-packet16-mt",
        "bvh2-sah-sign-packet256x16-wt",
        "grid-exact-brick-nested-scalar-wt",
        "grid-exact-brick-nested-scalar-mt",
        "kd-sah-scalar-wt",
        "kd-sah-packet8-wt",
    ]
    .map(String::from)
    .to_vec()
}
