//! Work per ray: what a traversal spent on each ray of a batch, the numbers
//! behind cost images (`volley render --shade cost-*`).
//!
//! Each accelerator family counts in its own unit and states it in
//! [`RayWork::steps_unit`] and [`RayWork::basis`]:
//! - the scalar BVH: nodes its ray visited and primitives it tested;
//! - BVH packets, per lane: a register does the arithmetic of all its
//!   lanes, so a lane is charged every node its chunk visited and every
//!   primitive test of a register it sat in (its chunk's, or a register
//!   packed from several chunks' active lanes), plus the nodes and tests of
//!   the scalar kernel when the hybrid fallback handed it over. Its lane
//!   share is the share of the primitive tests of registers it sat in
//!   where its lane was active (its ray had entered the leaf's box): the
//!   SIMD utilization of the leaf tests as this ray saw it, which packing
//!   active lanes into full registers raises. NaN where no register with
//!   this lane tested a primitive;
//! - grids: cells visited and primitive tests; grid packets give each ray
//!   its packet's lane-cells and lane primitive tests divided by the
//!   packet's rays, and the packet's step utilization (NaN for no step).

/// A figure of a [`WorkSummary`]: a count per ray, or a share in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Figure {
    PerRay(f64),
    Share(f64),
}

impl Figure {
    /// The number: a count per ray, or a share in [0, 1].
    pub fn value(self) -> f64 {
        match self {
            Figure::PerRay(v) | Figure::Share(v) => v,
        }
    }

    /// As `volley stats --work` prints it: a count with two decimals, a
    /// share as a percentage.
    pub fn text(self) -> String {
        match self {
            Figure::PerRay(v) => format!("{v:.2}"),
            Figure::Share(s) => format!("{:.1}%", 100.0 * s),
        }
    }
}

/// The work of tracing a stream with counters on, over all its rays: named
/// figures (`volley stats --work`), such as nodes per ray and the SIMD
/// utilization of packets.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WorkSummary {
    pub figures: Vec<(&'static str, Figure)>,
}

impl WorkSummary {
    /// The figure called `name`.
    pub fn get(&self, name: &str) -> Option<Figure> {
        self.figures.iter().find(|(k, _)| *k == name).map(|f| f.1)
    }
}

/// How [`RayWork`]'s figures relate to one ray.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WorkBasis {
    /// The ray's own traversal.
    Ray,
    /// The ray's lane in a packet traversal.
    Lane,
    /// The mean over the rays of the ray's packet.
    PacketMean,
}

impl WorkBasis {
    pub fn describe(self) -> &'static str {
        match self {
            WorkBasis::Ray => "per ray",
            WorkBasis::Lane => "per lane of its packet",
            WorkBasis::PacketMean => "per ray, mean over its packet",
        }
    }
}

/// Work per ray, in ray order.
#[derive(Clone, Debug, PartialEq)]
pub struct RayWork {
    /// What [`RayWork::steps`] counts: `"nodes"` or `"cells"`.
    pub steps_unit: &'static str,
    pub basis: WorkBasis,
    /// Traversal steps (nodes or cells visited) per ray.
    pub steps: Vec<f32>,
    /// Primitive tests per ray.
    pub prims: Vec<f32>,
    /// Packets only: the lane share (0 to 1, NaN for none; see the module
    /// docs) of each ray.
    pub lanes: Option<Vec<f32>>,
}

impl RayWork {
    /// Zero work for `n` rays.
    pub fn zeros(n: usize, steps_unit: &'static str, basis: WorkBasis, lanes: bool) -> Self {
        RayWork {
            steps_unit,
            basis,
            steps: vec![0.0; n],
            prims: vec![0.0; n],
            lanes: lanes.then(|| vec![0.0; n]),
        }
    }

    pub fn len(&self) -> usize {
        self.steps.len()
    }

    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }
}
