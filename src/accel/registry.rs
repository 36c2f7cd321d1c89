//! The one table from accelerator specs to constructors.
//!
//! Every accelerator volley names is an [`Entry`]: its [`AccelSpec`], the
//! [`Set`] it belongs to, and the constructor that builds exactly it. The
//! entries are made from the types they build (the spec's order, test,
//! layout and widths are the type parameters' constants), so an entry
//! cannot name one thing and build another. Name lists, the parser's
//! validation ([`Registry::lookup`]), the factory ([`build_accelerator`]),
//! the report's default set and the tests all read this table.
//!
//! A default build compiles every kernel at every width once, on the
//! watertight test (and the sphere test), and the combinations the report's
//! default set and [`crate::stress`] use: a third of the accelerator types
//! of the full matrix. The other combinations (other orders, tests and
//! layouts for every packet shape) are [`Set::Full`]: they are listed, and
//! built with the cargo feature `full-matrix`.
//!
//! Adding a structure: implement [`Accelerator`] for it, give it a form in
//! [`super::spec`], and register its constructor here.

use super::Accelerator;
use super::bvh::{BvhAccelerator, BvhPacketAccelerator, BvhStreamAccelerator};
use super::objects::{Batches, ObjectsAccelerator};
use super::spec::{
    AccelSpec, BvhSpec, BvhTraversal, GridSpec, GridTraversal, KdSpec, KdTraversal, Layout,
    ListSpec, ObjectStructure, ObjectsSpec, ObjectsTraversal, Order, PrimKind, Test, WidePacket,
    WideSpec, WideTraversal,
};
use super::wide::{WideAccelerator, WideBlockAccelerator, WidePacketAccelerator};
use crate::bvh::PrimLeaves;
use crate::bvh::wide::blocks::TriangleBlocks;
use crate::bvh::wide::{BlockTest, NodeFormat, QuantLanes, QuantNode, WideLanes, WideNode};
use crate::bvh::{
    BuildParams, Builder, ChildOrder, DistanceOrdered, LeftFirst, PacketOrder, ReversedSign,
    SignOrdered,
};
use crate::geometry::{
    GeometryError, MollerTrumbore, PacketIntersector, Plucker, Primitive, Sphere,
    SphereIntersector, Triangle, Watertight,
};
use crate::grid::{
    Bricked, CellLayout, GridAccelerator, GridLanes, GridPacketAccelerator, GridParams, Insertion,
    Linear, PacketWalk,
};
use crate::kd::{KdAccelerator, KdClip, KdPacketAccelerator, KdParams};
use crate::list::ListAccelerator;
use crate::scene::Scene;
use crate::simd::Lanes;
use std::sync::OnceLock;
use wide::{f32x4, f32x8, f32x16};

/// Whether this build has the cargo feature `full-matrix`.
pub const FULL_MATRIX: bool = cfg!(feature = "full-matrix");

/// Builds the accelerator of a spec over a scene; the other build
/// parameters come from the [`BuildParams`].
pub type Constructor =
    fn(&AccelSpec, &Scene, BuildParams) -> Result<Box<dyn Accelerator>, AccelError>;

/// Which builds have an entry, and where it is run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Set {
    /// In the report's default set (`volley report` without `--accel`).
    Report,
    /// Built by default, run when named.
    Core,
    /// Built with the cargo feature `full-matrix` only.
    Full,
}

/// One named accelerator.
#[derive(Clone, Copy, Debug)]
pub struct Entry {
    pub spec: AccelSpec,
    pub set: Set,
    build: Option<Constructor>,
}

impl Entry {
    /// Whether this build can construct it.
    pub fn is_built(&self) -> bool {
        self.build.is_some()
    }
}

/// The table of every accelerator.
#[derive(Debug)]
pub struct Registry {
    entries: Vec<Entry>,
}

/// The registry, made on first use.
pub fn registry() -> &'static Registry {
    static REGISTRY: OnceLock<Registry> = OnceLock::new();
    REGISTRY.get_or_init(Registry::new)
}

/// Why an accelerator could not be made.
#[derive(Debug, thiserror::Error)]
pub enum AccelError {
    #[error(
        "unknown accelerator '{name}'; closest valid names: {} (`volley report --list` prints all)",
        closest_names(name, valid).join(", ")
    )]
    Unknown { name: String, valid: Vec<String> },
    #[error(
        "'{name}' is left out of this build: rebuild with `--features full-matrix` for the full matrix of accelerators"
    )]
    LeftOut { name: String },
    #[error("'{name}' is for {needs} scenes, not {kind} scenes")]
    WrongKind {
        name: String,
        needs: PrimKind,
        kind: PrimKind,
    },
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// A scene of objects could not be built (a bad object span, or an
    /// object's geometry).
    #[error("{name}: {reason}")]
    Objects { name: String, reason: String },
    /// A one-level structure asked for an instanced scene, whose world is
    /// never made into one list of triangles.
    #[error(
        "'{name}' builds over one list of triangles, but scene {scene} places its meshes by {instances} instances ({triangles} triangles in all); use an objects-… accelerator"
    )]
    NeedsFlatScene {
        name: String,
        scene: String,
        instances: usize,
        triangles: u64,
    },
    /// A comparison library (Embree) failed to build the named structure.
    #[error("{name}: {reason}")]
    Comparison { name: String, reason: String },
}

impl Registry {
    fn new() -> Self {
        let mut r = Vec::new();
        bvh::<Triangle, Watertight>(&mut r);
        bvh::<Triangle, MollerTrumbore>(&mut r);
        bvh::<Sphere, SphereIntersector>(&mut r);
        wide::<Triangle, Watertight>(&mut r);
        wide::<Triangle, MollerTrumbore>(&mut r);
        wide::<Sphere, SphereIntersector>(&mut r);
        wide_blocks::<f32x4>(&mut r);
        wide_blocks::<f32x8>(&mut r);
        wide_blocks::<f32x16>(&mut r);
        wide_packets::<f32x4>(&mut r);
        wide_packets::<f32x8>(&mut r);
        plucker_bvh(&mut r);
        quantized_blocks::<f32x8>(&mut r);
        quantized_blocks::<f32x16>(&mut r);
        grids::<Triangle, Watertight>(&mut r);
        grids::<Triangle, MollerTrumbore>(&mut r);
        grids::<Sphere, SphereIntersector>(&mut r);
        kd::<Triangle, Watertight>(&mut r);
        kd::<Triangle, MollerTrumbore>(&mut r);
        kd::<Sphere, SphereIntersector>(&mut r);
        list::<Triangle, Watertight>(&mut r);
        list::<Triangle, MollerTrumbore>(&mut r);
        list::<Sphere, SphereIntersector>(&mut r);
        list::<Triangle, Plucker>(&mut r);
        objects::<Watertight>(&mut r);
        objects::<MollerTrumbore>(&mut r);
        #[cfg(feature = "compare")]
        comparison::obvhs(&mut r);
        #[cfg(feature = "embree")]
        comparison::embree(&mut r);
        Registry { entries: r }
    }

    /// Every entry, built or not, in table order.
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// The built entries for scenes of `kind`.
    pub fn built(&self, kind: PrimKind) -> impl Iterator<Item = &Entry> + '_ {
        self.entries
            .iter()
            .filter(move |e| e.is_built() && e.spec.prim() == kind)
    }

    /// The specs this build can construct for scenes of `kind`.
    pub fn specs(&self, kind: PrimKind) -> impl Iterator<Item = AccelSpec> + '_ {
        self.built(kind).map(|e| e.spec)
    }

    /// The names this build can construct for scenes of `kind`.
    pub fn names(&self, kind: PrimKind) -> Vec<String> {
        self.specs(kind).map(|s| s.to_string()).collect()
    }

    /// How many names for `kind` this build leaves out (feature
    /// `full-matrix`).
    pub fn left_out(&self, kind: PrimKind) -> usize {
        self.entries
            .iter()
            .filter(|e| !e.is_built() && e.spec.prim() == kind)
            .count()
    }

    /// The report's default set for scenes of `kind` ([`Set::Report`]).
    pub fn report_default(&self, kind: PrimKind) -> Vec<String> {
        self.built(kind)
            .filter(|e| e.set == Set::Report)
            .map(|e| e.spec.to_string())
            .collect()
    }

    /// The spec of `name` and its constructor, for a scene of `kind`. A
    /// name may give any hybrid threshold (`packet{K}h{T}`, `T <= K`), not
    /// only the listed ones.
    pub fn lookup(
        &self,
        name: &str,
        kind: PrimKind,
    ) -> Result<(AccelSpec, Constructor), AccelError> {
        let unknown = || AccelError::Unknown {
            name: name.to_string(),
            valid: self.names(kind),
        };
        let spec = AccelSpec::parse(name, kind).ok_or_else(unknown)?;
        let key = spec.code_key();
        let entry = self
            .entries
            .iter()
            .find(|e| e.spec.code_key() == key)
            .ok_or_else(unknown)?;
        let build = entry.build.ok_or_else(|| AccelError::LeftOut {
            name: name.to_string(),
        })?;
        Ok((spec, build))
    }
}

/// Parses and checks a name for a scene of `kind`, building nothing, so a
/// typo fails before long work.
pub fn parse_accelerator(name: &str, kind: PrimKind) -> Result<AccelSpec, AccelError> {
    registry().lookup(name, kind).map(|(spec, _)| spec)
}

/// Builds the named accelerator over a scene; `params` gives the build
/// parameters a name does not (a BVH's leaf size, for example).
pub fn build_accelerator(
    name: &str,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let (spec, build) = registry().lookup(name, scene.kind())?;
    if scene.is_instanced() && !takes_instances(&spec) {
        return Err(AccelError::NeedsFlatScene {
            name: name.to_string(),
            scene: scene.name.clone(),
            instances: scene.instances.len(),
            triangles: scene.world_primitive_count(),
        });
    }
    build(&spec, scene, params)
}

/// Whether the accelerator of `spec` can trace an instanced scene: the
/// two-level scenes of objects, and Embree's instances.
pub fn takes_instances(spec: &AccelSpec) -> bool {
    matches!(spec, AccelSpec::Objects(_) | AccelSpec::Embree(_))
}

/// The names of `names` that can be built over `scene` (all of them, but
/// for an instanced scene only those that [`takes_instances`]).
pub fn names_for(scene: &Scene, names: Vec<String>) -> Vec<String> {
    if !scene.is_instanced() {
        return names;
    }
    names
        .into_iter()
        .filter(|n| AccelSpec::parse_full(n).is_some_and(|s| takes_instances(&s)))
        .collect()
}

/// Builds the accelerator of a spec over a scene.
pub fn build_spec(
    spec: &AccelSpec,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    build_accelerator(&spec.to_string(), scene, params)
}

/// Whether a spec is in the report's default set, chosen to answer the
/// project's questions in well under a minute on the default scene:
/// - the midpoint and SAH builders in every child order with the
///   watertight test, the split BVH in the sign order, and the
///   Möller–Trumbore variant of the sign-ordered SAH BVH (the two tests on
///   one tree);
/// - packets on the sign-ordered SAH BVH at every width and shape, the
///   hybrid thresholds, the large packet in the other orders, on the
///   midpoint tree and with Möller–Trumbore;
/// - three uniform grids: exact and bounding-box insertion, and a bricked
///   nested grid, the latter also by coherent grid traversal of 64-ray
///   tiles (its best packet shape on primary rays);
/// - the kd-tree one ray at a time and in 8-lane packets;
/// - the scene of objects with each structure chosen, one ray at a time
///   and in packets of 64 rays in registers of 8;
/// - obvhs's BVH2 and CWBVH at its fast, medium and slow presets;
/// - with feature `embree`, Embree's four query calls at build quality
///   high, its 16-ray packets at medium and with the robust scene flag, and
///   its single rays with the robust flag.
fn in_report_default(spec: &AccelSpec) -> bool {
    use super::spec::{EmbreeCall, EmbreeQuality, ObvhsPreset};
    const PACKET256X16: BvhTraversal = BvhTraversal::LargePacket {
        rays: 256,
        lanes: 16,
        packed: false,
    };
    match *spec {
        AccelSpec::Bvh(BvhSpec {
            builder,
            order,
            traversal,
            test,
        }) => {
            let sah_sign = builder == Builder::Sah && order == Order::Sign;
            match traversal {
                _ if test == Test::Plucker => false,
                _ if builder == Builder::Sbvh => {
                    traversal == BvhTraversal::Scalar
                        && order == Order::Sign
                        && test == Test::Watertight
                }
                BvhTraversal::Scalar => test != Test::MollerTrumbore || sah_sign,
                _ if test == Test::MollerTrumbore => sah_sign && traversal == PACKET256X16,
                _ if sah_sign => true,
                _ => {
                    traversal == PACKET256X16
                        && match builder {
                            Builder::Sah => order != Order::Distance,
                            Builder::Midpoint => order == Order::Sign,
                            Builder::Sbvh => false,
                        }
                }
            }
        }
        AccelSpec::Wide(WideSpec {
            packet: Some(p),
            arity,
            builder,
            traversal,
            test,
            ..
        }) => {
            arity == 4
                && builder == Builder::Sah
                && traversal == WideTraversal::Scalar
                && test == Test::Watertight
                && p.lanes == 8
        }
        AccelSpec::Wide(w) => {
            w.builder == Builder::Sah
                && matches!(w.test, Test::Watertight | Test::Sphere)
                && match w.traversal {
                    WideTraversal::Scalar => w.order == Order::Sign || w.arity == 8,
                    WideTraversal::Soa => w.order == Order::Sign || w.arity == 16,
                    WideTraversal::SoaQuantized => w.order == Order::Sign,
                }
        }
        AccelSpec::Grid(g) => {
            let shape = (g.insertion, g.layout, g.nested);
            let scalar = [
                (Insertion::Exact, Layout::Linear, false),
                (Insertion::BoundingBox, Layout::Linear, false),
                (Insertion::Exact, Layout::Brick, true),
            ];
            g.test != Test::MollerTrumbore
                && !g.mailbox
                && match g.traversal {
                    GridTraversal::Scalar => scalar.contains(&shape),
                    GridTraversal::Coherent {
                        rays: 64,
                        lanes: 16,
                    } => shape == scalar[2],
                    _ => false,
                }
        }
        AccelSpec::Kd(k) => {
            k.test != Test::MollerTrumbore
                && matches!(
                    k.traversal,
                    KdTraversal::Scalar | KdTraversal::Packet { lanes: 8 }
                )
        }
        AccelSpec::List(_) => false,
        AccelSpec::Objects(o) => {
            o.forced.is_none()
                && o.shortcut
                && o.test == Test::Watertight
                && matches!(
                    o.traversal,
                    ObjectsTraversal::Scalar | ObjectsTraversal::Packet { rays: 64, lanes: 8 }
                )
        }
        AccelSpec::Obvhs(o) => matches!(
            o.preset,
            ObvhsPreset::Fast | ObvhsPreset::Medium | ObvhsPreset::Slow
        ),
        AccelSpec::Embree(e) => matches!(
            (e.quality, e.robust, e.call),
            (EmbreeQuality::High, false, _)
                | (EmbreeQuality::Medium, false, EmbreeCall::Packet16)
                | (
                    EmbreeQuality::High,
                    true,
                    EmbreeCall::Packet16 | EmbreeCall::One
                )
        ),
    }
}

/// What a default build compiles, by the types an accelerator is made of
/// (evaluated at compile time, so the constructors of the rest are never
/// instantiated).
mod codegen {
    use super::{Layout, Order, Test};

    /// Every scalar BVH, but Möller–Trumbore and Plücker in the sign order
    /// only.
    pub const fn bvh_scalar(test: Test, order: Order) -> bool {
        matches!(test, Test::Watertight | Test::Sphere) || matches!(order, Order::Sign)
    }

    /// Every packet shape in the sign order with the watertight and the
    /// sphere test; 256 × 16 also in the other orders; Möller–Trumbore in
    /// the sign order at each lane width: 4- and 16-lane registers, 256 ×
    /// 8 and 256 × 16.
    pub const fn bvh_packet(test: Test, order: Order, rays: usize, lanes: usize) -> bool {
        let large16 = rays == 256 && lanes == 16;
        match (test, order) {
            (Test::MollerTrumbore, Order::Sign) => {
                rays == lanes && lanes != 8 || rays == 256 && lanes != 4
            }
            (Test::MollerTrumbore, _) => false,
            (_, Order::Sign) => true,
            _ => large16,
        }
    }

    /// Ray streams in the sign order with the watertight and the sphere
    /// test, and in the distance order with the watertight test.
    pub const fn bvh_stream(test: Test, order: Order) -> bool {
        match test {
            Test::Watertight => matches!(order, Order::Sign | Order::Distance),
            Test::Sphere => matches!(order, Order::Sign),
            Test::MollerTrumbore | Test::Plucker => false,
        }
    }

    /// Every wide BVH in the sign order, and in every order at 8 wide; the
    /// watertight and the sphere test.
    pub const fn wide(test: Test, order: Order, arity: usize) -> bool {
        !matches!(test, Test::MollerTrumbore) && (matches!(order, Order::Sign) || arity == 8)
    }

    /// Triangle-block leaves: the sign and distance orders with the
    /// watertight test; the sign order with Möller–Trumbore and Plücker.
    pub const fn wide_blocks(order: Order, test: Test) -> bool {
        match test {
            Test::Watertight => matches!(order, Order::Sign | Order::Distance),
            _ => matches!(order, Order::Sign),
        }
    }

    /// Every grid packet shape on the bricked layout with the watertight
    /// test; with spheres, coherent grid traversal of 64-ray tiles.
    pub const fn grid_packet(test: Test, layout: Layout, rays: usize) -> bool {
        matches!(layout, Layout::Brick)
            && match test {
                Test::Watertight => true,
                Test::Sphere => rays == 64,
                Test::MollerTrumbore | Test::Plucker => false,
            }
    }
}

/// A primitive kind a scene can hold.
trait ScenePrimitive: Primitive + KdClip {
    fn of(scene: &Scene) -> Option<&[Self]>;
}

impl ScenePrimitive for Triangle {
    fn of(scene: &Scene) -> Option<&[Self]> {
        scene.triangles()
    }
}

impl ScenePrimitive for Sphere {
    fn of(scene: &Scene) -> Option<&[Self]> {
        scene.spheres()
    }
}

fn prims<'a, P: ScenePrimitive>(spec: &AccelSpec, scene: &'a Scene) -> Result<&'a [P], AccelError> {
    P::of(scene).ok_or_else(|| AccelError::WrongKind {
        name: spec.to_string(),
        needs: spec.prim(),
        kind: scene.kind(),
    })
}

/// A constructor called with a spec of another form: only a caller of a
/// constructor outside [`Registry::lookup`] can cause it.
fn mismatch(spec: &AccelSpec) -> AccelError {
    AccelError::Unknown {
        name: spec.to_string(),
        valid: registry().names(spec.prim()),
    }
}

/// Adds `specs` with one constructor: `build` when `compiled`, and in the
/// set that [`in_report_default`] and `by_default` give.
fn add(
    r: &mut Vec<Entry>,
    specs: impl IntoIterator<Item = AccelSpec>,
    by_default: bool,
    build: Option<Constructor>,
) {
    for spec in specs {
        let set = if !by_default {
            Set::Full
        } else if in_report_default(&spec) {
            Set::Report
        } else {
            Set::Core
        };
        r.push(Entry { spec, set, build });
    }
}

fn bvh<P: ScenePrimitive, I: PacketIntersector<P>>(r: &mut Vec<Entry>) {
    bvh_scalar::<P, I, LeftFirst>(r);
    bvh_scalar::<P, I, SignOrdered>(r);
    bvh_scalar::<P, I, ReversedSign>(r);
    bvh_scalar::<P, I, DistanceOrdered>(r);
    // Distance order needs per-ray child distances, which packet traversal
    // does not compute.
    bvh_packets::<P, I, LeftFirst>(r);
    bvh_packets::<P, I, SignOrdered>(r);
    bvh_packets::<P, I, ReversedSign>(r);
    bvh_streams::<P, I, SignOrdered>(r);
    bvh_streams::<P, I, DistanceOrdered>(r);
}

/// Ray streams in registers of 8 and 16 lanes, one name each (the batch
/// size and threshold are read at run time).
fn bvh_streams<P: ScenePrimitive, I: PacketIntersector<P>, O: ChildOrder>(r: &mut Vec<Entry>) {
    bvh_stream::<P, I, O, f32x8>(r);
    bvh_stream::<P, I, O, f32x16>(r);
}

fn bvh_stream<P: ScenePrimitive, I: PacketIntersector<P>, O: ChildOrder, K: Lanes>(
    r: &mut Vec<Entry>,
) {
    let by_default = const { codegen::bvh_stream(I::TEST, O::ORDER) };
    let build: Option<Constructor> = if const { FULL_MATRIX || codegen::bvh_stream(I::TEST, O::ORDER) }
    {
        Some(build_bvh_stream::<P, I, O, K>)
    } else {
        None
    };
    let traversal = BvhTraversal::Stream {
        rays: crate::bvh::DEFAULT_STREAM_RAYS,
        lanes: K::LANES,
        threshold: None,
    };
    add(r, bvh_specs::<I, P, O>(&[traversal]), by_default, build);
}

fn build_bvh_stream<P: ScenePrimitive, I: PacketIntersector<P>, O: ChildOrder, K: Lanes>(
    spec: &AccelSpec,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let (s, params, prims) = bvh_parts::<P>(spec, scene, params)?;
    let BvhTraversal::Stream {
        rays, threshold, ..
    } = s.traversal
    else {
        return Err(mismatch(spec));
    };
    Ok(Box::new(BvhStreamAccelerator::<P, I, O, K>::build(
        prims, params, rays, threshold,
    )?))
}

fn bvh_specs<I: PacketIntersector<P>, P: Primitive, O: ChildOrder>(
    traversals: &[BvhTraversal],
) -> impl Iterator<Item = AccelSpec> + '_ {
    Builder::ALL.into_iter().flat_map(move |builder| {
        traversals.iter().map(move |&traversal| {
            AccelSpec::Bvh(BvhSpec {
                builder,
                order: O::ORDER,
                traversal,
                test: I::TEST,
            })
        })
    })
}

fn bvh_scalar<P: ScenePrimitive, I: PacketIntersector<P>, O: ChildOrder>(r: &mut Vec<Entry>) {
    let by_default = const { codegen::bvh_scalar(I::TEST, O::ORDER) };
    let build: Option<Constructor> = if const { FULL_MATRIX || codegen::bvh_scalar(I::TEST, O::ORDER) }
    {
        Some(build_bvh_scalar::<P, I, O>)
    } else {
        None
    };
    let specs = bvh_specs::<I, P, O>(&[BvhTraversal::Scalar]);
    add(r, specs, by_default, build);
}

fn bvh_packets<P: ScenePrimitive, I: PacketIntersector<P>, O: PacketOrder>(r: &mut Vec<Entry>) {
    bvh_packet::<P, I, O, f32x4, 1>(r, &[]);
    bvh_packet::<P, I, O, f32x8, 1>(r, &[2, 4]);
    bvh_packet::<P, I, O, f32x16, 1>(r, &[2, 6, 14]);
    bvh_packet::<P, I, O, f32x4, 16>(r, &[]);
    bvh_packet::<P, I, O, f32x8, 8>(r, &[]);
    bvh_packet::<P, I, O, f32x8, 32>(r, &[]);
    bvh_packet::<P, I, O, f32x16, 16>(r, &[]);
}

/// Packets of `R` registers of `K`: one register with the default and the
/// listed hybrid `thresholds`, or large packets (packed leaves too, for
/// 256 rays).
fn bvh_packet<
    P: ScenePrimitive,
    I: PacketIntersector<P>,
    O: PacketOrder,
    K: Lanes,
    const R: usize,
>(
    r: &mut Vec<Entry>,
    thresholds: &[u32],
) {
    let (rays, lanes) = (R * K::LANES, K::LANES);
    let traversals: Vec<BvhTraversal> = if R == 1 {
        let named = thresholds.iter().map(|&t| Some(t));
        std::iter::once(None)
            .chain(named)
            .map(|threshold| BvhTraversal::Packet { lanes, threshold })
            .collect()
    } else {
        let packed: &[bool] = if rays == 256 {
            &[false, true]
        } else {
            &[false]
        };
        packed
            .iter()
            .map(|&packed| BvhTraversal::LargePacket {
                rays,
                lanes,
                packed,
            })
            .collect()
    };
    let by_default = const { codegen::bvh_packet(I::TEST, O::ORDER, R * K::LANES, K::LANES) };
    let build: Option<Constructor> = if const {
        FULL_MATRIX || codegen::bvh_packet(I::TEST, O::ORDER, R * K::LANES, K::LANES)
    } {
        Some(build_bvh_packet::<P, I, O, K, R>)
    } else {
        None
    };
    add(r, bvh_specs::<I, P, O>(&traversals), by_default, build);
}

/// What a BVH constructor reads: the spec's BVH form, the build parameters
/// with its builder, and the scene's primitives.
fn bvh_parts<'a, P: ScenePrimitive>(
    spec: &AccelSpec,
    scene: &'a Scene,
    params: BuildParams,
) -> Result<(BvhSpec, BuildParams, &'a [P]), AccelError> {
    let AccelSpec::Bvh(s) = *spec else {
        return Err(mismatch(spec));
    };
    let params = BuildParams {
        builder: s.builder,
        ..params
    };
    Ok((s, params, prims::<P>(spec, scene)?))
}

/// What a grid constructor reads: the spec's grid form, its build
/// parameters, and the scene's primitives.
fn grid_parts<'a, P: ScenePrimitive>(
    spec: &AccelSpec,
    scene: &'a Scene,
) -> Result<(GridSpec, GridParams, &'a [P]), AccelError> {
    let AccelSpec::Grid(s) = *spec else {
        return Err(mismatch(spec));
    };
    let params = GridParams::new(s.insertion, s.nested);
    Ok((s, params, prims::<P>(spec, scene)?))
}

fn build_bvh_scalar<P: ScenePrimitive, I: PacketIntersector<P>, O: ChildOrder>(
    spec: &AccelSpec,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let (_, params, prims) = bvh_parts::<P>(spec, scene, params)?;
    Ok(Box::new(BvhAccelerator::<P, I, O>::build(prims, params)?))
}

fn build_bvh_packet<
    P: ScenePrimitive,
    I: PacketIntersector<P>,
    O: PacketOrder,
    K: Lanes,
    const R: usize,
>(
    spec: &AccelSpec,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let (s, params, prims) = bvh_parts::<P>(spec, scene, params)?;
    type Packets<P, I, O, K, const R: usize> = BvhPacketAccelerator<P, I, O, K, R>;
    Ok(Box::new(match s.traversal {
        BvhTraversal::Packet { threshold, .. } => {
            Packets::<P, I, O, K, R>::build(prims, params, threshold)?
        }
        BvhTraversal::LargePacket { packed: true, .. } => {
            Packets::<P, I, O, K, R>::build_packed_leaves(prims, params)?
        }
        BvhTraversal::LargePacket { packed: false, .. } => {
            Packets::<P, I, O, K, R>::build(prims, params, None)?
        }
        BvhTraversal::Scalar | BvhTraversal::Stream { .. } => return Err(mismatch(spec)),
    }))
}

fn wide<P: ScenePrimitive, I: PacketIntersector<P>>(r: &mut Vec<Entry>) {
    wide_orders::<P, I, f32x4>(r);
    wide_orders::<P, I, f32x8>(r);
    wide_orders::<P, I, f32x16>(r);
}

fn wide_orders<P: ScenePrimitive, I: PacketIntersector<P>, K: WideLanes>(r: &mut Vec<Entry>) {
    wide_order::<P, I, LeftFirst, K>(r);
    wide_order::<P, I, SignOrdered, K>(r);
    wide_order::<P, I, ReversedSign, K>(r);
    wide_order::<P, I, DistanceOrdered, K>(r);
}

/// A wide BVH of `K::LANES` children in order `O`, over either builder's
/// binary tree.
fn wide_order<P: ScenePrimitive, I: PacketIntersector<P>, O: ChildOrder, K: WideLanes>(
    r: &mut Vec<Entry>,
) {
    let by_default = const { codegen::wide(I::TEST, O::ORDER, K::LANES) };
    let build: Option<Constructor> =
        if const { FULL_MATRIX || codegen::wide(I::TEST, O::ORDER, K::LANES) } {
            Some(build_wide::<P, I, O, K>)
        } else {
            None
        };
    let specs = Builder::ALL.into_iter().map(|builder| {
        AccelSpec::Wide(WideSpec {
            arity: K::LANES,
            builder,
            order: O::ORDER,
            traversal: WideTraversal::Scalar,
            packet: None,
            test: I::TEST,
        })
    });
    add(r, specs, by_default, build);
}

/// Wide BVHs with SoA triangle-block leaves: the watertight test in the
/// sign and the distance order by default, Möller–Trumbore and Plücker in
/// the sign order, the others with `full-matrix`.
fn wide_blocks<K: WideLanes>(r: &mut Vec<Entry>) {
    wide_blocks_tested::<K, Watertight>(r);
    wide_blocks_tested::<K, MollerTrumbore>(r);
    wide_blocks_tested::<K, Plucker>(r);
}

fn wide_blocks_tested<K: WideLanes, T: BlockTest>(r: &mut Vec<Entry>) {
    wide_block::<LeftFirst, K, T, WideNode<K>>(r);
    wide_block::<SignOrdered, K, T, WideNode<K>>(r);
    wide_block::<ReversedSign, K, T, WideNode<K>>(r);
    wide_block::<DistanceOrdered, K, T, WideNode<K>>(r);
}

/// Triangle-block trees of node format `N` (full precision or quantized,
/// its traversal keyword `soa` or `soaq`) in order `O`, over every builder.
fn wide_block<O: ChildOrder, K: WideLanes, T: BlockTest, N: NodeFormat<K>>(r: &mut Vec<Entry>) {
    let by_default = const { codegen::wide_blocks(O::ORDER, T::TEST) };
    let build: Option<Constructor> = if const { FULL_MATRIX || codegen::wide_blocks(O::ORDER, T::TEST) }
    {
        Some(build_wide_blocks::<O, K, T, N>)
    } else {
        None
    };
    let traversal = if N::QUANTIZED {
        WideTraversal::SoaQuantized
    } else {
        WideTraversal::Soa
    };
    let specs = Builder::ALL.into_iter().map(|builder| {
        AccelSpec::Wide(WideSpec {
            arity: K::LANES,
            builder,
            order: O::ORDER,
            traversal,
            packet: None,
            test: T::TEST,
        })
    });
    add(r, specs, by_default, build);
}

/// Packets of one register of 8 rays on the wide trees of `K::LANES`
/// children, in the sign order: over SoA triangle blocks with the
/// watertight test and Möller–Trumbore, and over primitive leaves with the
/// watertight test and spheres. The threshold the name gives is read at
/// run time.
fn wide_packets<K: WideLanes>(r: &mut Vec<Entry>) {
    use WideTraversal::{Scalar, Soa};
    let blocks_wt = build_wide_block_packets::<K, f32x8, Watertight>;
    let blocks_mt = build_wide_block_packets::<K, f32x8, MollerTrumbore>;
    let prims_wt = build_wide_prim_packets::<Triangle, Watertight, K, f32x8>;
    let spheres = build_wide_prim_packets::<Sphere, SphereIntersector, K, f32x8>;
    wide_packet::<K, f32x8>(r, Soa, Test::Watertight, blocks_wt);
    wide_packet::<K, f32x8>(r, Soa, Test::MollerTrumbore, blocks_mt);
    wide_packet::<K, f32x8>(r, Scalar, Test::Watertight, prims_wt);
    wide_packet::<K, f32x8>(r, Scalar, Test::Sphere, spheres);
}

fn wide_packet<K: WideLanes, L: Lanes>(
    r: &mut Vec<Entry>,
    leaves: WideTraversal,
    test: Test,
    build: Constructor,
) {
    let specs = Builder::ALL.into_iter().map(|builder| {
        AccelSpec::Wide(WideSpec {
            arity: K::LANES,
            builder,
            order: Order::Sign,
            traversal: leaves,
            packet: Some(WidePacket {
                lanes: L::LANES,
                threshold: None,
            }),
            test,
        })
    });
    add(r, specs, true, Some(build));
}

/// The threshold a wide packet name gives.
fn wide_threshold(spec: &AccelSpec) -> Option<u32> {
    match *spec {
        AccelSpec::Wide(WideSpec { packet, .. }) => packet.and_then(|p| p.threshold),
        _ => None,
    }
}

fn build_wide_block_packets<K: WideLanes, L: Lanes, T: BlockTest>(
    spec: &AccelSpec,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let (params, tris) = wide_parts::<Triangle>(spec, scene, params)?;
    Ok(Box::new(WidePacketAccelerator::<
        K,
        L,
        TriangleBlocks<K::BlockLanes, T>,
    >::build_blocks(
        tris, params, wide_threshold(spec)
    )?))
}

fn build_wide_prim_packets<P: ScenePrimitive, I: PacketIntersector<P>, K: WideLanes, L: Lanes>(
    spec: &AccelSpec,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let (params, prims) = wide_parts::<P>(spec, scene, params)?;
    Ok(Box::new(
        WidePacketAccelerator::<K, L, PrimLeaves<P, I>>::build_prims(
            prims,
            params,
            wide_threshold(spec),
        )?,
    ))
}

/// The Plücker test's one-ray binary BVH in every order (the sign order by
/// default); its triangle blocks are registered with the other tests'.
fn plucker_bvh(r: &mut Vec<Entry>) {
    bvh_scalar::<Triangle, Plucker, LeftFirst>(r);
    bvh_scalar::<Triangle, Plucker, SignOrdered>(r);
    bvh_scalar::<Triangle, Plucker, ReversedSign>(r);
    bvh_scalar::<Triangle, Plucker, DistanceOrdered>(r);
}

/// Wide BVHs of 8 and 16 children with quantized child boxes and SoA
/// triangle-block leaves, the watertight test (whose hits a looser box
/// cannot change): the sign and the distance order by default, the others
/// with `full-matrix`.
fn quantized_blocks<K: QuantLanes>(r: &mut Vec<Entry>) {
    wide_block::<LeftFirst, K, Watertight, QuantNode<K>>(r);
    wide_block::<SignOrdered, K, Watertight, QuantNode<K>>(r);
    wide_block::<ReversedSign, K, Watertight, QuantNode<K>>(r);
    wide_block::<DistanceOrdered, K, Watertight, QuantNode<K>>(r);
}

fn build_wide_blocks<O: ChildOrder, K: WideLanes, T: BlockTest, N: NodeFormat<K>>(
    spec: &AccelSpec,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let (params, tris) = wide_parts::<Triangle>(spec, scene, params)?;
    Ok(Box::new(WideBlockAccelerator::<O, K, T, N>::build(
        tris, params,
    )?))
}

fn build_wide<P: ScenePrimitive, I: PacketIntersector<P>, O: ChildOrder, K: WideLanes>(
    spec: &AccelSpec,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let (params, prims) = wide_parts::<P>(spec, scene, params)?;
    Ok(Box::new(WideAccelerator::<P, I, O, K>::build(
        prims, params,
    )?))
}

/// What a wide BVH constructor reads: the build parameters with the
/// spec's builder, and the scene's primitives.
fn wide_parts<'a, P: ScenePrimitive>(
    spec: &AccelSpec,
    scene: &'a Scene,
    params: BuildParams,
) -> Result<(BuildParams, &'a [P]), AccelError> {
    let AccelSpec::Wide(s) = *spec else {
        return Err(mismatch(spec));
    };
    let params = BuildParams {
        builder: s.builder,
        ..params
    };
    Ok((params, prims::<P>(spec, scene)?))
}

fn grids<P: ScenePrimitive, I: PacketIntersector<P>>(r: &mut Vec<Entry>) {
    grid_scalar::<P, I, Linear>(r);
    grid_scalar::<P, I, Bricked>(r);
    for_grid_packets::<P, I, Linear>(r);
    for_grid_packets::<P, I, Bricked>(r);
}

fn for_grid_packets<P: ScenePrimitive, I: PacketIntersector<P>, L: CellLayout>(r: &mut Vec<Entry>) {
    grid_packet::<P, I, L, f32x4, 1>(r);
    grid_packet::<P, I, L, f32x8, 1>(r);
    grid_packet::<P, I, L, f32x16, 1>(r);
    grid_packet::<P, I, L, f32x16, 4>(r);
    grid_packet::<P, I, L, f32x16, 16>(r);
}

fn grid_specs<I: PacketIntersector<P>, P: Primitive, L: CellLayout>(
    shapes: &[(GridTraversal, bool)],
) -> Vec<AccelSpec> {
    let mut specs = Vec::new();
    for &(traversal, mailbox) in shapes {
        for insertion in Insertion::ALL {
            for nested in [false, true] {
                specs.push(AccelSpec::Grid(GridSpec {
                    insertion,
                    layout: L::LAYOUT,
                    nested,
                    traversal,
                    test: I::TEST,
                    mailbox,
                }));
            }
        }
    }
    specs
}

fn grid_scalar<P: ScenePrimitive, I: PacketIntersector<P>, L: CellLayout>(r: &mut Vec<Entry>) {
    let shapes = [
        (GridTraversal::Scalar, false),
        (GridTraversal::Scalar, true),
    ];
    let build: Constructor = build_grid_scalar::<P, I, L>;
    add(r, grid_specs::<I, P, L>(&shapes), true, Some(build));
}

/// Packets of `R` registers of `K`: one register by the lane DDA (each ray
/// its cells, or each cell against all lanes) and by coherent grid
/// traversal, or coherent grid traversal of larger tiles.
fn grid_packet<
    P: ScenePrimitive,
    I: PacketIntersector<P>,
    L: CellLayout,
    K: GridLanes,
    const R: usize,
>(
    r: &mut Vec<Entry>,
) {
    let (rays, lanes) = (R * K::LANES, K::LANES);
    let coherent = GridTraversal::Coherent { rays, lanes };
    let shapes: Vec<(GridTraversal, bool)> = if R == 1 {
        vec![
            (GridTraversal::Packet { lanes }, false),
            (GridTraversal::PacketUnion { lanes }, false),
            (coherent, false),
        ]
    } else {
        vec![(coherent, false)]
    };
    let by_default = const { codegen::grid_packet(I::TEST, L::LAYOUT, R * K::LANES) };
    let build: Option<Constructor> =
        if const { FULL_MATRIX || codegen::grid_packet(I::TEST, L::LAYOUT, R * K::LANES) } {
            Some(build_grid_packet::<P, I, L, K, R>)
        } else {
            None
        };
    add(r, grid_specs::<I, P, L>(&shapes), by_default, build);
}

fn build_grid_scalar<P: ScenePrimitive, I: PacketIntersector<P>, L: CellLayout>(
    spec: &AccelSpec,
    scene: &Scene,
    _: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let (s, params, prims) = grid_parts::<P>(spec, scene)?;
    Ok(Box::new(GridAccelerator::<P, I, L>::build(
        prims, params, s.mailbox,
    )?))
}

fn build_grid_packet<
    P: ScenePrimitive,
    I: PacketIntersector<P>,
    L: CellLayout,
    K: GridLanes,
    const R: usize,
>(
    spec: &AccelSpec,
    scene: &Scene,
    _: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let (s, params, prims) = grid_parts::<P>(spec, scene)?;
    let walk = match s.traversal {
        GridTraversal::Packet { .. } => PacketWalk::Lanes,
        GridTraversal::PacketUnion { .. } => PacketWalk::LanesUnion,
        GridTraversal::Coherent { .. } => PacketWalk::Coherent,
        GridTraversal::Scalar => return Err(mismatch(spec)),
    };
    Ok(Box::new(GridPacketAccelerator::<P, I, L, K, R>::build(
        prims, params, walk,
    )?))
}

/// Two-level scenes over the scene's objects: `auto` and each forced
/// structure, one ray at a time, in packets of 64 rays in registers of 8
/// and 256 rays in registers of 8 and 16, and as ray streams with leaf
/// tests of 8 and 16 lanes; Möller–Trumbore with the full matrix only.
fn objects<I: BlockTest>(r: &mut Vec<Entry>) {
    use ObjectsTraversal::{Packet, Scalar};
    objects_traced::<I>(r, Scalar, build_objects::<I>);
    let packets = |rays, lanes| Packet { rays, lanes };
    objects_traced::<I>(r, packets(64, 8), build_objects_batches::<I, f32x8, 8>);
    objects_traced::<I>(r, packets(256, 8), build_objects_batches::<I, f32x8, 32>);
    objects_traced::<I>(r, packets(256, 16), build_objects_batches::<I, f32x16, 16>);
    for lanes in [8, 16] {
        let stream = ObjectsTraversal::Stream {
            rays: crate::bvh::DEFAULT_STREAM_RAYS,
            lanes,
        };
        let build: Constructor = match lanes {
            8 => build_objects_batches::<I, f32x8, 0>,
            _ => build_objects_batches::<I, f32x16, 0>,
        };
        objects_traced::<I>(r, stream, build);
    }
}

/// The objects names traced as `traversal` says, built by `build`.
fn objects_traced<I: BlockTest>(
    r: &mut Vec<Entry>,
    traversal: ObjectsTraversal,
    build: Constructor,
) {
    let by_default = I::TEST == Test::Watertight;
    let build = (FULL_MATRIX || by_default).then_some(build);
    let forced = std::iter::once(None).chain(ObjectStructure::ALL.iter().copied().map(Some));
    let specs = forced.flat_map(|forced| {
        [true, false].map(|shortcut| {
            AccelSpec::Objects(ObjectsSpec {
                forced,
                shortcut,
                traversal,
                test: I::TEST,
            })
        })
    });
    add(r, specs, by_default, build);
}

fn build_objects<I: BlockTest>(
    spec: &AccelSpec,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    build_objects_with::<I>(spec, scene, params, None)
}

/// Packets of `R` registers of `K`, or (`R` = 0) streams with leaf tests
/// of `K`.
fn build_objects_batches<I: BlockTest, K: Lanes, const R: usize>(
    spec: &AccelSpec,
    scene: &Scene,
    params: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let batches = if R == 0 {
        Batches::streams::<K>()
    } else {
        Batches::packets::<K, R>()
    };
    build_objects_with::<I>(spec, scene, params, Some(batches))
}

fn build_objects_with<I: BlockTest>(
    spec: &AccelSpec,
    scene: &Scene,
    params: BuildParams,
    batches: Option<Batches<I>>,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let AccelSpec::Objects(s) = *spec else {
        return Err(mismatch(spec));
    };
    let tris = prims::<Triangle>(spec, scene)?;
    let spans = scene.object_spans();
    let built = ObjectsAccelerator::<I>::build(tris, &spans, &scene.instances, s, batches, params)
        .map_err(|e| AccelError::Objects {
            name: spec.to_string(),
            reason: e.to_string(),
        })?;
    Ok(Box::new(built))
}

/// The kd-tree of each test: one ray at a time, and packets of 4, 8 and
/// 16 lanes (Möller–Trumbore at 8 lanes only, but with `full-matrix`).
fn kd<P: ScenePrimitive, I: PacketIntersector<P>>(r: &mut Vec<Entry>) {
    let spec = |traversal| {
        AccelSpec::Kd(KdSpec {
            traversal,
            test: I::TEST,
        })
    };
    let scalar: Constructor = build_kd::<P, I>;
    add(r, [spec(KdTraversal::Scalar)], true, Some(scalar));
    kd_packet::<P, I, f32x4>(r);
    kd_packet::<P, I, f32x8>(r);
    kd_packet::<P, I, f32x16>(r);
}

fn kd_packet<P: ScenePrimitive, I: PacketIntersector<P>, K: Lanes>(r: &mut Vec<Entry>) {
    let spec = AccelSpec::Kd(KdSpec {
        traversal: KdTraversal::Packet { lanes: K::LANES },
        test: I::TEST,
    });
    let by_default = I::TEST != Test::MollerTrumbore || K::LANES == 8;
    let build: Option<Constructor> =
        (by_default || FULL_MATRIX).then_some(build_kd_packet::<P, I, K> as Constructor);
    add(r, [spec], by_default, build);
}

fn build_kd<P: ScenePrimitive, I: PacketIntersector<P>>(
    spec: &AccelSpec,
    scene: &Scene,
    _: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let prims = prims::<P>(spec, scene)?;
    Ok(Box::new(KdAccelerator::<P, I>::build(
        prims,
        KdParams::default(),
    )?))
}

fn build_kd_packet<P: ScenePrimitive, I: PacketIntersector<P>, K: Lanes>(
    spec: &AccelSpec,
    scene: &Scene,
    _: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let prims = prims::<P>(spec, scene)?;
    Ok(Box::new(KdPacketAccelerator::<P, I, K>::build(
        prims,
        KdParams::default(),
    )?))
}

fn list<P: ScenePrimitive, I: PacketIntersector<P>>(r: &mut Vec<Entry>) {
    let spec = AccelSpec::List(ListSpec { test: I::TEST });
    let build: Constructor = build_list::<P, I>;
    add(r, [spec], true, Some(build));
}

fn build_list<P: ScenePrimitive, I: PacketIntersector<P>>(
    spec: &AccelSpec,
    scene: &Scene,
    _: BuildParams,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let prims = prims::<P>(spec, scene)?;
    Ok(Box::new(ListAccelerator::<P, I>::build(prims)?))
}

/// The comparison libraries' rows (triangle scenes).
#[cfg(any(feature = "compare", feature = "embree"))]
mod comparison {
    use super::*;

    #[cfg(feature = "compare")]
    pub fn obvhs(r: &mut Vec<Entry>) {
        use crate::accel::spec::{ObvhsPreset, ObvhsSpec, ObvhsTree};
        let specs = ObvhsTree::ALL.iter().flat_map(|&tree| {
            ObvhsPreset::ALL
                .iter()
                .map(move |&preset| AccelSpec::Obvhs(ObvhsSpec { tree, preset }))
        });
        let build: Constructor = |spec, scene, _| {
            let AccelSpec::Obvhs(s) = spec else {
                return Err(mismatch(spec));
            };
            let tris = prims::<Triangle>(spec, scene)?;
            Ok(Box::new(crate::obvhs_compare::Obvhs::build(*s, tris)))
        };
        add(r, specs, true, Some(build));
    }

    #[cfg(feature = "embree")]
    pub fn embree(r: &mut Vec<Entry>) {
        use crate::accel::spec::{EmbreeCall, EmbreeQuality, EmbreeSpec};
        let mut specs = Vec::new();
        for &quality in EmbreeQuality::ALL {
            for robust in [false, true] {
                for &call in EmbreeCall::ALL {
                    specs.push(AccelSpec::Embree(EmbreeSpec {
                        quality,
                        robust,
                        call,
                    }));
                }
            }
        }
        let build: Constructor = |spec, scene, _| {
            let AccelSpec::Embree(s) = spec else {
                return Err(mismatch(spec));
            };
            let tris = prims::<Triangle>(spec, scene)?;
            let built = crate::embree::Embree::build_placed(
                *s,
                tris,
                &scene.object_spans(),
                &scene.instances,
            );
            built
                .map(|e| Box::new(e) as Box<dyn Accelerator>)
                .map_err(|reason| AccelError::Comparison {
                    name: spec.to_string(),
                    reason,
                })
        };
        add(r, specs, true, Some(build));
    }
}
/// The (at most three) valid names sharing the longest prefix with `name`,
/// ties broken by the fewest edits.
fn closest_names<'a>(name: &str, valid: &'a [String]) -> Vec<&'a str> {
    let shared = |v: &str| {
        name.bytes()
            .zip(v.bytes())
            .take_while(|(a, b)| a == b)
            .count()
    };
    let mut ranked: Vec<&str> = valid.iter().map(String::as_str).collect();
    // The longest shared prefix first, then the fewest edits.
    ranked.sort_by_cached_key(|v| (std::cmp::Reverse(shared(v)), edit_distance(name, v)));
    ranked.truncate(3);
    ranked
}

/// Levenshtein distance between `a` and `b` (insertions, deletions and
/// substitutions of bytes).
fn edit_distance(a: &str, b: &str) -> usize {
    let b = b.as_bytes();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.bytes().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitute = diagonal + usize::from(ca != cb);
            diagonal = row[j + 1];
            row[j + 1] = substitute.min(row[j] + 1).min(diagonal + 1);
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_single_byte_edits() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("abc", ""), 3);
        assert_eq!(edit_distance("packet256x16", "packet256x16"), 0);
        assert_eq!(edit_distance("packet265x16", "packet256x16"), 2);
        assert_eq!(edit_distance("packet265x16", "packet256x8"), 4);
    }
}
