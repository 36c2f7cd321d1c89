//! # volley
//!
//! Ray-packet traversal of ray-sign-ordered BVHs and 3D-DDA uniform grids,
//! after the Utah notes on making BVHs and grids faster, with every fast path
//! measured against an f64 reference.
//!
//! The pieces, each in its own module:
//! - [`ray`]: rays with the precomputed reciprocal direction and sign bits of
//!   Williams et al. 2005, and hits.
//! - [`aabb`]: boxes and the Williams slab test, conservative by Ize 2013.
//! - [`geometry`]: triangles (Möller–Trumbore and the watertight test of
//!   Woop, Benthin and Wald 2013) and spheres, as type parameters of the
//!   accelerators.
//! - [`bvh`]: flat 32-byte nodes in depth-first order, the notes' midpoint
//!   builder and binned SAH, traversal with a compile-time child order
//!   (left-first, sign-ordered, reversed-sign, distance-ordered), a walk
//!   generic over the node layout and the leaf test, and two-level scenes
//!   of transformed instances.
//! - [`kd`]: the SAH kd-tree with Wald's 8-byte nodes, exact clipped
//!   splits, and single-ray and packet traversal.
//! - [`reference`]: the f64 watertight closest hit every accelerator is
//!   scored against, and [`score`]: the protocol's error columns.
//! - [`scene`]: OBJ loading, the protocol's scenes and cameras, procedural
//!   scenes; [`accel`]: accelerators by stable name.
//! - [`stress`]: the numerical-stability stress cases (stiff and extreme
//!   scenes and rays) and their leak and self-hit counts.
//! - [`robustness`]: the promises on arbitrary input (no panic, clear
//!   errors, agreement) as checks, for the fuzz targets and their
//!   regression tests.
//!
//! ```
//! use glam::Vec3;
//! use volley::bvh::{BuildParams, Bvh, SignOrdered};
//! use volley::geometry::{Triangle, Watertight};
//! use volley::ray::Ray;
//!
//! let tris = vec![
//!     Triangle::new(Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)),
//!     Triangle::new(Vec3::new(-1.0, -1.0, 2.0), Vec3::new(1.0, -1.0, 2.0), Vec3::new(0.0, 1.0, 2.0)),
//! ];
//! let bvh = Bvh::<Triangle, Watertight>::build(&tris, BuildParams::default())?;
//! let ray = Ray::infinite(Vec3::new(0.0, 0.0, -5.0), Vec3::Z);
//! let hit = bvh.closest_hit::<SignOrdered>(&ray).expect("the ray hits");
//! assert_eq!(hit.prim, 0);
//! assert_eq!(hit.t, 5.0);
//! assert!(bvh.any_hit::<SignOrdered>(&ray));
//! println!("built for {}", volley::isa());
//! # Ok::<(), volley::geometry::GeometryError>(())
//! ```
//!
//! Widths have one name each in type parameters: `N` is a tree node's
//! arity, `K` a lane type (a register of `K::LANES` rays, [`simd::Lanes`]),
//! `R` the registers in a packet (`R · K::LANES` rays). In the grids, `L` is
//! the cell layout.
//!
//! Comparisons on floats are often written negated (`!(x >= 0.0)`) on
//! purpose: that form is true for NaN, which must reject.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod aabb;
pub mod accel;
pub mod bvh;
pub mod count;
#[cfg(feature = "embree")]
pub mod embree;
#[cfg(feature = "cli")]
pub mod figure;
pub mod geometry;
pub mod grid;
pub mod hits;
mod isa;
pub mod kd;
pub mod list;
pub mod measure;
pub mod objects;
#[cfg(feature = "compare")]
pub mod obvhs_compare;
pub mod packet;
pub mod protocol;
pub mod ray;
pub mod reference;
#[cfg(feature = "cli")]
pub mod render;
#[cfg(feature = "cli")]
pub mod report;
pub mod robustness;
pub mod scene;
pub mod score;
pub mod simd;
pub mod stress;
pub mod work;

pub use isa::{RELEASE_PROFILE, build_profile, isa};

// Compile the README's Rust example as a doctest, so it cannot rot.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
