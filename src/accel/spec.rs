//! Accelerator names as typed values: parsed once, printed back by
//! [`Display`](std::fmt::Display), and the same in every place that reads
//! a name (the registry, the report, the plots, the tests).
//!
//! The grammar, one structure per form:
//! - `bvh2-{builder}-{order}-{traversal}-{test}`: a binary BVH
//!   ([`BvhSpec`]); traversal `scalar`, `packet{K}` (one register of K
//!   lanes), `packet{K}h{T}` (with hybrid threshold T) or
//!   `packet{R}x{K}[p]` (large packets of R rays in registers of K lanes,
//!   `p` for packed leaves);
//! - `bvh{N}-{builder}-{order}-{scalar|soa|soaq}[-packet{K}[h{T}]]-{test}`,
//!   `N` 4, 8 or 16: a wide BVH collapsed from the binary one
//!   ([`WideSpec`]), its leaves tested one primitive at a time or as SoA
//!   triangle blocks, `soaq` with the nodes' boxes quantized to 8 bits a
//!   plane; order `sign` is the octant order that generalizes the notes'
//!   sign order; `packet{K}` traces packets of one register of K rays,
//!   `h{T}` handing nodes that fewer than T lanes reach to single rays
//!   ([`WidePacket`]);
//! - `grid-{insertion}-{layout}-{flat|nested}-{traversal}-{test}[-mbox]`: a
//!   uniform grid ([`GridSpec`]); traversal `scalar`, `packet{K}`,
//!   `packet{K}u`, `cgt{K}` or `cgt{R}x{K}`;
//! - `kd-sah-{scalar|packet{K}}-{test}`: the SAH kd-tree with 8-byte nodes,
//!   one ray at a time or in packets of K lanes ([`KdSpec`],
//!   [`crate::kd`]);
//! - `list-scalar-{test}`: every primitive against every ray ([`ListSpec`]);
//! - `objects-{auto|bvh2|wide|wide16|kd|grid|nested|adaptive}[-full][-{packet|stream}{R}x{K}]-{test}`:
//!   a two-level scene over the scene's objects, each object's structure
//!   chosen from measured figures or forced, `full` for no dielectric
//!   shortcut, `packet{R}x{K}` traced in packets of R rays in registers of
//!   K lanes, `stream{R}x{K}` as ray streams of R rays
//!   ([`ObjectsSpec`], [`ObjectsTraversal`], [`crate::objects`]);
//! - `obvhs-{bvh2|cwbvh}-{preset}` and `embree-{quality}[-robust]-{call}`:
//!   the comparison rows.
//!
//! Test `wt` (watertight) or `mt` (Möller–Trumbore) on triangles, `sphere`
//! on spheres. A name may leave the test out ([`AccelSpec::parse`] then
//! takes the scene kind's default); [`Display`](std::fmt::Display) always
//! writes it. Which of the names a build can construct is the registry's
//! answer ([`super::registry`](mod@super::registry)), not the grammar's.

use crate::bvh::Builder;
use crate::grid::Insertion;
use std::fmt;

/// An enum of keywords: `ALL`, `name()`, `from_name()` and `Display`.
macro_rules! keywords {
    ($(#[$m:meta])* pub enum $name:ident { $($(#[$vm:meta])* $var:ident = $kw:literal,)+ }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum $name { $($(#[$vm])* $var,)+ }

        impl $name {
            /// Every value, in name order.
            pub const ALL: &'static [$name] = &[$($name::$var,)+];

            /// The keyword in accelerator names.
            pub const fn name(self) -> &'static str {
                match self { $($name::$var => $kw,)+ }
            }

            pub fn from_name(s: &str) -> Option<Self> {
                Self::ALL.iter().copied().find(|k| k.name() == s)
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

keywords! {
    /// What a scene is made of.
    pub enum PrimKind {
        Triangle = "tri",
        Sphere = "sphere",
    }
}

keywords! {
    /// The ray–primitive test.
    pub enum Test {
        /// Woop, Benthin and Wald 2013.
        Watertight = "wt",
        /// Möller and Trumbore 1997.
        MollerTrumbore = "mt",
        /// The Plücker-coordinate test ([`crate::geometry::Plucker`]).
        Plucker = "pl",
        Sphere = "sphere",
    }
}

keywords! {
    /// Which child a BVH traversal enters first ([`crate::bvh::order`]).
    pub enum Order {
        Left = "left",
        /// The notes' order, by the ray's direction sign on the split axis.
        Sign = "sign",
        ReversedSign = "rsign",
        Distance = "dist",
    }
}

keywords! {
    /// How grid cells are laid out in memory ([`crate::grid::layout`]).
    pub enum Layout {
        Linear = "linear",
        Brick = "brick",
    }
}

keywords! {
    /// The structure of one object of a two-level scene
    /// ([`crate::objects`]).
    pub enum ObjectStructure {
        /// The binary SAH BVH, sign-ordered, one primitive at a time.
        Bvh2 = "bvh2",
        /// The wide SAH BVH over SoA triangle blocks (8 children per node,
        /// 16 on AVX-512 builds), octant-ordered.
        Wide = "wide",
        /// The same with 16 children per node whatever the ISA, over blocks
        /// of 8 (on AVX-512 builds, the `wide` tree itself).
        Wide16 = "wide16",
        /// The `wide` tree over the split BVH (spatial splits, Stich et al.
        /// 2009): a triangle may sit in several leaves.
        Sbvh = "sbvh",
        /// The SAH kd-tree with 8-byte nodes, one primitive at a time.
        Kd = "kd",
        /// A uniform grid with exact insertion, bricked.
        Grid = "grid",
        /// The same grid with nested grids in cells of more than 16 objects.
        Nested = "nested",
        /// The two-level grid of Kalojanov et al. 2011: a coarse top grid,
        /// each top cell with its own resolution
        /// ([`GridParams::two_level`](crate::grid::GridParams::two_level)).
        Adaptive = "adaptive",
    }
}

keywords! {
    /// The tree of an obvhs comparison row.
    pub enum ObvhsTree {
        Bvh2 = "bvh2",
        Cwbvh = "cwbvh",
    }
}

keywords! {
    /// obvhs's build presets.
    pub enum ObvhsPreset {
        Fastest = "fastest",
        VeryFast = "veryfast",
        Fast = "fast",
        Medium = "medium",
        Slow = "slow",
        VerySlow = "veryslow",
    }
}

keywords! {
    /// Embree's build quality (`RTC_BUILD_QUALITY_*`).
    pub enum EmbreeQuality {
        Medium = "medium",
        High = "high",
    }
}

keywords! {
    /// The Embree ray query call that traces the rays.
    pub enum EmbreeCall {
        /// `rtcIntersect1`.
        One = "1",
        /// `rtcIntersect8`.
        Packet8 = "8",
        /// `rtcIntersect16`.
        Packet16 = "16",
        /// `rtcIntersect1M`.
        Stream = "1m",
    }
}

impl Test {
    /// The primitive kind the test is for.
    pub const fn prim(self) -> PrimKind {
        match self {
            Test::Watertight | Test::MollerTrumbore | Test::Plucker => PrimKind::Triangle,
            Test::Sphere => PrimKind::Sphere,
        }
    }
}

impl PrimKind {
    /// The tests for this kind, the default first.
    pub const fn tests(self) -> &'static [Test] {
        match self {
            PrimKind::Triangle => &[Test::Watertight, Test::MollerTrumbore, Test::Plucker],
            PrimKind::Sphere => &[Test::Sphere],
        }
    }

    /// The test a name without one means.
    pub const fn default_test(self) -> Test {
        self.tests()[0]
    }
}

/// How a BVH is traversed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BvhTraversal {
    Scalar,
    /// One register of `lanes` rays; `threshold`: the hybrid fallback to
    /// single rays at that many active lanes (`None`: the default).
    Packet {
        lanes: usize,
        threshold: Option<u32>,
    },
    /// `rays` rays in registers of `lanes`; `packed`: leaves test the
    /// registers' active lanes packed into full registers, on a tree built
    /// for it.
    LargePacket {
        rays: usize,
        lanes: usize,
        packed: bool,
    },
    /// Dynamic ray stream traversal of batches of `rays` rays, their box
    /// and leaf tests `lanes` rays at a time; `threshold`: streams of fewer
    /// rays finish one ray at a time (`None`: the default). Both are read
    /// at run time.
    Stream {
        rays: usize,
        lanes: usize,
        threshold: Option<u32>,
    },
}

/// How a grid is traversed: one ray at a time, or packets of `lanes` rays
/// by the lane-parallel DDA or by coherent grid traversal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GridTraversal {
    Scalar,
    Packet {
        lanes: usize,
    },
    /// The lane DDA testing each cell against every active lane.
    PacketUnion {
        lanes: usize,
    },
    /// Coherent grid traversal of packets of `rays` rays in registers of
    /// `lanes`.
    Coherent {
        rays: usize,
        lanes: usize,
    },
}

/// A binary BVH: `bvh2-{builder}-{order}-{traversal}-{test}`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BvhSpec {
    pub builder: Builder,
    pub order: Order,
    pub traversal: BvhTraversal,
    pub test: Test,
}

/// A wide BVH:
/// `bvh{arity}-{builder}-{order}-{traversal}[-packet{K}[h{T}]]-{test}`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct WideSpec {
    /// 4, 8 or 16 children per node.
    pub arity: usize,
    pub builder: Builder,
    pub order: Order,
    /// The leaves (and node format) the tree is made of.
    pub traversal: WideTraversal,
    /// `None`: one ray at a time; else packets of one register of rays.
    pub packet: Option<WidePacket>,
    pub test: Test,
}

/// Packets on a wide tree (`packet{lanes}[h{threshold}]`): one register
/// of `lanes` rays, each child tested against every lane, handing its
/// lanes to the one-ray walk at nodes that fewer than `threshold` reach
/// ([`crate::bvh::wide::packet`](mod@crate::bvh::wide)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct WidePacket {
    pub lanes: usize,
    /// `None`: the default ([`crate::accel::wide::DEFAULT_WIDE_THRESHOLD`]).
    pub threshold: Option<u32>,
}

impl WidePacket {
    fn parse(s: &str) -> Option<Self> {
        let body = s.strip_prefix("packet")?;
        let (lanes, threshold) = match body.split_once('h') {
            Some((l, t)) => (number(l)?, Some(number(t)?)),
            None => (number(body)?, None),
        };
        (threshold.unwrap_or(0) as usize <= lanes).then_some(WidePacket { lanes, threshold })
    }
}

impl fmt::Display for WidePacket {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "packet{}", self.lanes)?;
        match self.threshold {
            Some(t) => write!(f, "h{t}"),
            None => Ok(()),
        }
    }
}

keywords! {
    /// How a wide BVH is traversed.
    pub enum WideTraversal {
        /// One ray at a time, testing all of a node's children at once.
        Scalar = "scalar",
        /// The same, with leaves as SoA blocks of as many triangles as the
        /// node has children, one ray against a whole block.
        Soa = "soa",
        /// The same, with the nodes' child boxes quantized to 8 bits a
        /// plane ([`crate::bvh::wide::QuantNode`]).
        SoaQuantized = "soaq",
    }
}

/// The arities a wide BVH has.
pub const WIDE_ARITIES: [usize; 3] = [4, 8, 16];

/// A uniform grid or grid hierarchy:
/// `grid-{insertion}-{layout}-{flat|nested}-{traversal}-{test}[-mbox]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct GridSpec {
    pub insertion: Insertion,
    pub layout: Layout,
    pub nested: bool,
    pub traversal: GridTraversal,
    pub test: Test,
    /// The per-ray mailbox (scalar traversal only).
    pub mailbox: bool,
}

/// How a kd-tree is traversed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum KdTraversal {
    Scalar,
    /// Registers of `lanes` rays, one direction octant at a time.
    Packet {
        lanes: usize,
    },
}

/// The SAH kd-tree: `kd-sah-{traversal}-{test}`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct KdSpec {
    pub traversal: KdTraversal,
    pub test: Test,
}

/// Every primitive tested against every ray: `list-scalar-{test}`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ListSpec {
    pub test: Test,
}

/// A two-level scene over the scene's objects:
/// `objects-{auto|structure}[-full][-{packet|stream}{R}x{K}]-{test}`. `auto` chooses each object's
/// structure, and whether to keep the objects apart at all, from figures
/// measured at build time; a structure name forces it for every object.
/// Rays that start inside a proven dielectric are traced against it alone
/// ([`crate::objects::dielectric`]) unless the name says `full`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ObjectsSpec {
    /// `None`: chosen per object.
    pub forced: Option<ObjectStructure>,
    /// The dielectric shortcut.
    pub shortcut: bool,
    pub traversal: ObjectsTraversal,
    pub test: Test,
}

/// How a scene of objects is traced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ObjectsTraversal {
    /// One ray at a time (no word in the name).
    Scalar,
    /// `packet{R}x{K}`: packets of `rays` rays in registers of `lanes`,
    /// through the top level and into each object
    /// ([`crate::bvh::instance::PacketObject`]).
    Packet { rays: usize, lanes: usize },
    /// `stream{R}x{K}`: ray streams of `rays` rays through the top level,
    /// whose leaf tests enter the instances `lanes` rays at a time.
    Stream { rays: usize, lanes: usize },
}

impl ObjectsTraversal {
    /// `packet{R}x{K}` (`R` a whole number of registers of `K`) or
    /// `stream{R}x{K}`.
    fn parse(s: &str) -> Option<Self> {
        let (packet, body) = match (s.strip_prefix("packet"), s.strip_prefix("stream")) {
            (Some(b), _) => (true, b),
            (_, Some(b)) => (false, b),
            _ => return None,
        };
        let (rays, lanes) = body.split_once('x')?;
        let (rays, lanes): (usize, usize) = (number(rays)?, number(lanes)?);
        if lanes == 0 || rays == 0 {
            return None;
        }
        Some(if packet {
            rays.is_multiple_of(lanes)
                .then_some(ObjectsTraversal::Packet { rays, lanes })?
        } else {
            ObjectsTraversal::Stream { rays, lanes }
        })
    }
}

impl fmt::Display for ObjectsTraversal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ObjectsTraversal::Scalar => Ok(()),
            ObjectsTraversal::Packet { rays, lanes } => write!(f, "-packet{rays}x{lanes}"),
            ObjectsTraversal::Stream { rays, lanes } => write!(f, "-stream{rays}x{lanes}"),
        }
    }
}

/// obvhs's BVH2 or CWBVH: `obvhs-{tree}-{preset}`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ObvhsSpec {
    pub tree: ObvhsTree,
    pub preset: ObvhsPreset,
}

/// An Embree 3 scene and call: `embree-{quality}[-robust]-{call}`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct EmbreeSpec {
    pub quality: EmbreeQuality,
    /// The robust scene flag (`RTC_SCENE_FLAG_ROBUST`).
    pub robust: bool,
    pub call: EmbreeCall,
}

/// Any accelerator name, parsed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AccelSpec {
    Bvh(BvhSpec),
    Wide(WideSpec),
    Grid(GridSpec),
    Kd(KdSpec),
    List(ListSpec),
    Objects(ObjectsSpec),
    Obvhs(ObvhsSpec),
    Embree(EmbreeSpec),
}

/// The families the report's figures colour by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Family {
    ScalarBvh,
    PacketBvh,
    WideBvh,
    Grid,
    KdTree,
    List,
    TwoLevel,
    Obvhs,
    Embree,
}

impl Family {
    /// Every family, in legend order.
    pub const ALL: [Family; 9] = [
        Family::ScalarBvh,
        Family::PacketBvh,
        Family::WideBvh,
        Family::Grid,
        Family::KdTree,
        Family::List,
        Family::TwoLevel,
        Family::Obvhs,
        Family::Embree,
    ];

    /// The legend label.
    pub const fn label(self) -> &'static str {
        match self {
            Family::ScalarBvh => "scalar BVH",
            Family::PacketBvh => "packet BVH",
            Family::WideBvh => "wide BVH",
            Family::Grid => "grid",
            Family::KdTree => "kd-tree",
            Family::List => "list",
            Family::TwoLevel => "two-level",
            Family::Obvhs => "obvhs",
            Family::Embree => "Embree",
        }
    }

    /// A comparison library's row, not one of volley's accelerators.
    pub const fn is_comparison(self) -> bool {
        matches!(self, Family::Obvhs | Family::Embree)
    }
}

impl AccelSpec {
    /// The primitive kind the accelerator is built over (the comparison
    /// rows take triangles).
    pub const fn prim(&self) -> PrimKind {
        match self.test() {
            Some(t) => t.prim(),
            None => PrimKind::Triangle,
        }
    }

    /// Volley's ray–primitive test; `None` for the comparison rows.
    pub const fn test(&self) -> Option<Test> {
        match self {
            AccelSpec::Bvh(s) => Some(s.test),
            AccelSpec::Wide(s) => Some(s.test),
            AccelSpec::Grid(s) => Some(s.test),
            AccelSpec::Kd(s) => Some(s.test),
            AccelSpec::List(s) => Some(s.test),
            AccelSpec::Objects(s) => Some(s.test),
            AccelSpec::Obvhs(_) | AccelSpec::Embree(_) => None,
        }
    }

    pub const fn family(&self) -> Family {
        match self {
            AccelSpec::Bvh(BvhSpec {
                traversal: BvhTraversal::Scalar,
                ..
            }) => Family::ScalarBvh,
            AccelSpec::Bvh(_) => Family::PacketBvh,
            AccelSpec::Wide(_) => Family::WideBvh,
            AccelSpec::Grid(_) => Family::Grid,
            AccelSpec::Kd(_) => Family::KdTree,
            AccelSpec::List(_) => Family::List,
            AccelSpec::Objects(_) => Family::TwoLevel,
            AccelSpec::Obvhs(_) => Family::Obvhs,
            AccelSpec::Embree(_) => Family::Embree,
        }
    }

    /// Whether the accelerator traces packets (of a BVH, a grid or a
    /// kd-tree), whose work is counted per lane. Ray streams count each
    /// ray's work, as single rays do.
    pub const fn is_packet(&self) -> bool {
        match self {
            AccelSpec::Bvh(s) => matches!(
                s.traversal,
                BvhTraversal::Packet { .. } | BvhTraversal::LargePacket { .. }
            ),
            AccelSpec::Grid(s) => !matches!(s.traversal, GridTraversal::Scalar),
            AccelSpec::Kd(s) => !matches!(s.traversal, KdTraversal::Scalar),
            _ => false,
        }
    }

    /// The spec with what a constructor reads at run time and not from its
    /// type cleared: the key of the registry's table. Today that is the
    /// hybrid threshold, and a stream's batch size and threshold, any of
    /// which one constructor builds.
    pub const fn code_key(&self) -> AccelSpec {
        match *self {
            AccelSpec::Bvh(
                s @ BvhSpec {
                    traversal: BvhTraversal::Packet { lanes, .. },
                    ..
                },
            ) => AccelSpec::Bvh(BvhSpec {
                traversal: BvhTraversal::Packet {
                    lanes,
                    threshold: None,
                },
                ..s
            }),
            AccelSpec::Bvh(
                s @ BvhSpec {
                    traversal: BvhTraversal::Stream { lanes, .. },
                    ..
                },
            ) => AccelSpec::Bvh(BvhSpec {
                traversal: BvhTraversal::Stream {
                    rays: crate::bvh::DEFAULT_STREAM_RAYS,
                    lanes,
                    threshold: None,
                },
                ..s
            }),
            AccelSpec::Wide(
                s @ WideSpec {
                    packet: Some(WidePacket { lanes, .. }),
                    ..
                },
            ) => AccelSpec::Wide(WideSpec {
                packet: Some(WidePacket {
                    lanes,
                    threshold: None,
                }),
                ..s
            }),
            s => s,
        }
    }

    /// Parses a name; a volley name may leave its test out, which then is
    /// `kind`'s default. `None` if `name` is not in the grammar (see the
    /// module docs) or its test is not for `kind`.
    pub fn parse(name: &str, kind: PrimKind) -> Option<AccelSpec> {
        let spec = parse_name(name, Some(kind))?;
        (spec.prim() == kind).then_some(spec)
    }

    /// Parses a complete name (test included), of any primitive kind.
    pub fn parse_full(name: &str) -> Option<AccelSpec> {
        parse_name(name, None)
    }
}

/// A number written as [`Display`](std::fmt::Display) writes it (no sign,
/// no leading zero), so that parsing and printing round-trip.
fn number<T: std::str::FromStr + ToString>(s: &str) -> Option<T> {
    let n: T = s.parse().ok()?;
    (n.to_string() == s).then_some(n)
}

/// `{rays}x{lanes}` or `{lanes}`, the latter as `(lanes, lanes)`.
fn shape(s: &str) -> Option<(usize, usize)> {
    match s.split_once('x') {
        Some((r, k)) => Some((number(r)?, number(k)?)),
        None => number(s).map(|k| (k, k)),
    }
}

impl BvhTraversal {
    fn parse(s: &str) -> Option<Self> {
        if s == "scalar" {
            return Some(BvhTraversal::Scalar);
        }
        if let Some(body) = s.strip_prefix("stream") {
            let (rays, rest) = body.split_once('x')?;
            let rays: usize = number(rays)?;
            let (lanes, threshold) = match rest.split_once('h') {
                Some((l, t)) => (number(l)?, Some(number(t)?)),
                None => (number(rest)?, None),
            };
            return (rays > 0).then_some(BvhTraversal::Stream {
                rays,
                lanes,
                threshold,
            });
        }
        let body = s.strip_prefix("packet")?;
        if let Some((rays, rest)) = body.split_once('x') {
            let (lanes, packed) = match rest.strip_suffix('p') {
                Some(l) => (l, true),
                None => (rest, false),
            };
            return Some(BvhTraversal::LargePacket {
                rays: number(rays)?,
                lanes: number(lanes)?,
                packed,
            });
        }
        let (lanes, threshold) = match body.split_once('h') {
            Some((l, t)) => (number(l)?, Some(number(t)?)),
            None => (number(body)?, None),
        };
        (threshold.unwrap_or(0) as usize <= lanes)
            .then_some(BvhTraversal::Packet { lanes, threshold })
    }
}

impl fmt::Display for BvhTraversal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            BvhTraversal::Scalar => f.write_str("scalar"),
            BvhTraversal::Packet { lanes, threshold } => {
                write!(f, "packet{lanes}")?;
                match threshold {
                    Some(t) => write!(f, "h{t}"),
                    None => Ok(()),
                }
            }
            BvhTraversal::LargePacket {
                rays,
                lanes,
                packed,
            } => write!(f, "packet{rays}x{lanes}{}", if packed { "p" } else { "" }),
            BvhTraversal::Stream {
                rays,
                lanes,
                threshold,
            } => {
                write!(f, "stream{rays}x{lanes}")?;
                match threshold {
                    Some(t) => write!(f, "h{t}"),
                    None => Ok(()),
                }
            }
        }
    }
}

impl GridTraversal {
    fn parse(s: &str) -> Option<Self> {
        if s == "scalar" {
            return Some(GridTraversal::Scalar);
        }
        if let Some(body) = s.strip_prefix("cgt") {
            let (rays, lanes) = shape(body)?;
            return Some(GridTraversal::Coherent { rays, lanes });
        }
        let body = s.strip_prefix("packet")?;
        Some(match body.strip_suffix('u') {
            Some(l) => GridTraversal::PacketUnion { lanes: number(l)? },
            None => GridTraversal::Packet {
                lanes: number(body)?,
            },
        })
    }

    /// Rays per packet (1 for scalar).
    pub const fn rays(&self) -> usize {
        match *self {
            GridTraversal::Scalar => 1,
            GridTraversal::Packet { lanes } | GridTraversal::PacketUnion { lanes } => lanes,
            GridTraversal::Coherent { rays, .. } => rays,
        }
    }
}

impl fmt::Display for GridTraversal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            GridTraversal::Scalar => f.write_str("scalar"),
            GridTraversal::Packet { lanes } => write!(f, "packet{lanes}"),
            GridTraversal::PacketUnion { lanes } => write!(f, "packet{lanes}u"),
            GridTraversal::Coherent { rays, lanes } if rays == lanes => write!(f, "cgt{lanes}"),
            GridTraversal::Coherent { rays, lanes } => write!(f, "cgt{rays}x{lanes}"),
        }
    }
}

/// The test at the end of `parts`, or `kind`'s default when it is left out
/// (a test keyword is never a valid token in the slot before it).
fn split_test<'a>(parts: &'a [&'a str], kind: Option<PrimKind>) -> Option<(&'a [&'a str], Test)> {
    match parts.split_last() {
        Some((last, rest)) if Test::from_name(last).is_some() => {
            Some((rest, Test::from_name(last)?))
        }
        _ => Some((parts, kind?.default_test())),
    }
}

fn parse_name(name: &str, kind: Option<PrimKind>) -> Option<AccelSpec> {
    let parts: Vec<&str> = name.split('-').collect();
    let (&structure, rest) = parts.split_first()?;
    Some(match structure {
        "bvh2" => {
            let (body, test) = split_test(rest, kind)?;
            let [builder, order, traversal] = body else {
                return None;
            };
            AccelSpec::Bvh(BvhSpec {
                builder: Builder::from_name(builder)?,
                order: Order::from_name(order)?,
                traversal: BvhTraversal::parse(traversal)?,
                test,
            })
        }
        "bvh4" | "bvh8" | "bvh16" => {
            let (body, test) = split_test(rest, kind)?;
            let (builder, order, traversal, packet) = match body {
                [b, o, t] => (b, o, t, None),
                [b, o, t, p] => (b, o, t, Some(WidePacket::parse(p)?)),
                _ => return None,
            };
            AccelSpec::Wide(WideSpec {
                arity: number(&structure[3..])?,
                builder: Builder::from_name(builder)?,
                order: Order::from_name(order)?,
                traversal: WideTraversal::from_name(traversal)?,
                packet,
                test,
            })
        }
        "grid" => {
            let (rest, mailbox) = match rest.split_last() {
                Some((&"mbox", r)) => (r, true),
                _ => (rest, false),
            };
            let (body, test) = split_test(rest, kind)?;
            let [insertion, layout, nesting, traversal] = body else {
                return None;
            };
            AccelSpec::Grid(GridSpec {
                insertion: Insertion::from_name(insertion)?,
                layout: Layout::from_name(layout)?,
                nested: match *nesting {
                    "flat" => false,
                    "nested" => true,
                    _ => return None,
                },
                traversal: GridTraversal::parse(traversal)?,
                test,
                mailbox,
            })
        }
        "kd" => {
            let (body, test) = split_test(rest, kind)?;
            let ["sah", traversal] = body else {
                return None;
            };
            let traversal = match *traversal {
                "scalar" => KdTraversal::Scalar,
                t => KdTraversal::Packet {
                    lanes: number(t.strip_prefix("packet")?)?,
                },
            };
            AccelSpec::Kd(KdSpec { traversal, test })
        }
        "list" => {
            let (body, test) = split_test(rest, kind)?;
            let ["scalar"] = body else {
                return None;
            };
            AccelSpec::List(ListSpec { test })
        }
        "objects" => {
            let (body, test) = split_test(rest, kind)?;
            let scalar = ObjectsTraversal::Scalar;
            let (choice, shortcut, traversal) = match body {
                [choice] => (choice, true, scalar),
                [choice, "full"] => (choice, false, scalar),
                [choice, t] => (choice, true, ObjectsTraversal::parse(t)?),
                [choice, "full", t] => (choice, false, ObjectsTraversal::parse(t)?),
                _ => return None,
            };
            AccelSpec::Objects(ObjectsSpec {
                traversal,
                forced: match *choice {
                    "auto" => None,
                    s => Some(ObjectStructure::from_name(s)?),
                },
                shortcut,
                test,
            })
        }
        "obvhs" => {
            let [tree, preset] = rest else {
                return None;
            };
            AccelSpec::Obvhs(ObvhsSpec {
                tree: ObvhsTree::from_name(tree)?,
                preset: ObvhsPreset::from_name(preset)?,
            })
        }
        "embree" => {
            let (quality, robust, call) = match rest {
                [q, "robust", c] => (q, true, c),
                [q, c] => (q, false, c),
                _ => return None,
            };
            AccelSpec::Embree(EmbreeSpec {
                quality: EmbreeQuality::from_name(quality)?,
                robust,
                call: EmbreeCall::from_name(call)?,
            })
        }
        _ => return None,
    })
}

impl fmt::Display for AccelSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AccelSpec::Bvh(s) => write!(
                f,
                "bvh2-{}-{}-{}-{}",
                s.builder.name(),
                s.order,
                s.traversal,
                s.test
            ),
            AccelSpec::Wide(s) => {
                write!(
                    f,
                    "bvh{}-{}-{}-{}",
                    s.arity,
                    s.builder.name(),
                    s.order,
                    s.traversal,
                )?;
                if let Some(p) = s.packet {
                    write!(f, "-{p}")?;
                }
                write!(f, "-{}", s.test)
            }
            AccelSpec::Grid(s) => write!(
                f,
                "grid-{}-{}-{}-{}-{}{}",
                s.insertion.name(),
                s.layout,
                if s.nested { "nested" } else { "flat" },
                s.traversal,
                s.test,
                if s.mailbox { "-mbox" } else { "" }
            ),
            AccelSpec::Kd(s) => match s.traversal {
                KdTraversal::Scalar => write!(f, "kd-sah-scalar-{}", s.test),
                KdTraversal::Packet { lanes } => write!(f, "kd-sah-packet{lanes}-{}", s.test),
            },
            AccelSpec::List(s) => write!(f, "list-scalar-{}", s.test),
            AccelSpec::Objects(s) => {
                write!(
                    f,
                    "objects-{}{}",
                    s.forced.map_or("auto", |k| k.name()),
                    if s.shortcut { "" } else { "-full" },
                )?;
                write!(f, "{}-{}", s.traversal, s.test)
            }
            AccelSpec::Obvhs(s) => write!(f, "obvhs-{}-{}", s.tree, s.preset),
            AccelSpec::Embree(s) => write!(
                f,
                "embree-{}{}-{}",
                s.quality,
                if s.robust { "-robust" } else { "" },
                s.call
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_names_take_a_traversal_after_the_shortcut() {
        let parse = |n: &str| match AccelSpec::parse(n, PrimKind::Triangle) {
            Some(AccelSpec::Objects(s)) => Some((s.shortcut, s.traversal)),
            _ => None,
        };
        use ObjectsTraversal::{Packet, Scalar, Stream};
        assert_eq!(parse("objects-auto-wt"), Some((true, Scalar)));
        assert_eq!(
            parse("objects-wide-full-packet64x8-wt"),
            Some((false, Packet { rays: 64, lanes: 8 }))
        );
        assert_eq!(
            parse("objects-auto-stream16384x16-wt"),
            Some((
                true,
                Stream {
                    rays: 16384,
                    lanes: 16
                }
            ))
        );
        // Packets are whole registers; no empty shapes; the shortcut word
        // comes first.
        for bad in [
            "objects-auto-packet63x8-wt",
            "objects-auto-packet0x8-wt",
            "objects-auto-stream64x0-wt",
            "objects-auto-packet64x8-full-wt",
            "objects-auto-packet64-wt",
            "objects-auto-packet64x8-stream64x8-wt",
        ] {
            assert_eq!(parse(bad), None, "{bad}");
        }
        let name = "objects-kd-full-stream16384x8-wt";
        let spec = AccelSpec::parse(name, PrimKind::Triangle).unwrap();
        assert_eq!(spec.to_string(), name);
    }

    #[test]
    fn wide_names_take_a_packet_after_the_leaves() {
        let parse = |n: &str| match AccelSpec::parse(n, PrimKind::Triangle) {
            Some(AccelSpec::Wide(s)) => Some((s.traversal, s.packet)),
            _ => None,
        };
        let packet = |lanes, threshold| Some(WidePacket { lanes, threshold });
        assert_eq!(
            parse("bvh8-sah-sign-soa-wt"),
            Some((WideTraversal::Soa, None))
        );
        assert_eq!(
            parse("bvh4-sah-sign-scalar-packet8-wt"),
            Some((WideTraversal::Scalar, packet(8, None)))
        );
        assert_eq!(
            parse("bvh8-sah-sign-soa-packet8h8-wt"),
            Some((WideTraversal::Soa, packet(8, Some(8))))
        );
        // The threshold is at most the lanes, numbers are canonical, and
        // the packet comes after the leaves.
        for bad in [
            "bvh8-sah-sign-soa-packet8h9-wt",
            "bvh8-sah-sign-soa-packet08-wt",
            "bvh8-sah-sign-packet8-soa-wt",
            "bvh8-sah-sign-soa-packet8x8-wt",
            "bvh8-sah-sign-soa-packet8-packet8-wt",
        ] {
            assert_eq!(parse(bad), None, "{bad}");
        }
        let spec = AccelSpec::parse("bvh8-sah-sign-soa-packet8h5", PrimKind::Triangle).unwrap();
        assert_eq!(spec.to_string(), "bvh8-sah-sign-soa-packet8h5-wt");
        assert_eq!(
            spec.code_key().to_string(),
            "bvh8-sah-sign-soa-packet8-wt",
            "the threshold is read at run time"
        );
    }

    #[test]
    fn names_without_a_test_take_the_kinds_default() {
        let tri = AccelSpec::parse("bvh2-sah-sign-packet16", PrimKind::Triangle).unwrap();
        assert_eq!(tri.to_string(), "bvh2-sah-sign-packet16-wt");
        let sph = AccelSpec::parse("grid-exact-brick-nested-scalar-mbox", PrimKind::Sphere);
        assert_eq!(
            sph.unwrap().to_string(),
            "grid-exact-brick-nested-scalar-sphere-mbox"
        );
        assert_eq!(AccelSpec::parse_full("bvh2-sah-sign-packet16"), None);
    }

    #[test]
    fn a_test_for_another_kind_or_a_non_canonical_number_does_not_parse() {
        let k = PrimKind::Sphere;
        assert_eq!(AccelSpec::parse("bvh2-sah-sign-scalar-wt", k), None);
        for bad in [
            "bvh2-sah-sign-packet016-wt",
            "bvh2-sah-sign-packet+16-wt",
            "bvh2-sah-sign-packet16h17-wt",
            "bvh2-sah-sign-scalar-wt-wt",
            "bvh2-sah-sign-wt",
            "grid-exact-brick-nested-cgt64x16-wt-mbox-mbox",
            "list-packet16-wt",
            "embree-high-robust",
            "obvhs-bvh2",
            "",
        ] {
            assert_eq!(AccelSpec::parse(bad, PrimKind::Triangle), None, "{bad}");
        }
    }

    #[test]
    fn comparison_names_round_trip() {
        for name in [
            "obvhs-cwbvh-veryfast",
            "embree-high-robust-1m",
            "embree-medium-16",
        ] {
            let spec = AccelSpec::parse(name, PrimKind::Triangle).unwrap();
            assert!(spec.family().is_comparison());
            assert_eq!(spec.to_string(), name);
        }
    }
}
