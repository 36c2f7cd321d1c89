//! The library's promises on arbitrary input, as checks on a byte slice.
//!
//! Each `check_*` function takes any bytes, feeds them to one part of the
//! library and returns a [`Violation`] when a promise is broken; a panic
//! inside the library is a broken promise too. The fuzz targets in `fuzz/`
//! call them on generated inputs, and `tests/fuzz_regressions.rs` replays
//! every input that once failed, so the checks live here, once.
//!
//! - [`check_obj`]: OBJ text loads or fails with a one-line [`SceneError`];
//!   loaded triangles are finite and survive [`write_obj`] bit for bit.
//! - [`check_ray_files`]: `.rays` and `.hits` bytes decode or fail with a
//!   [`ProtocolError`]; decoded records re-encode to the same bytes.
//! - [`check_build_and_trace`]: the bytes are read as a small scene and ray
//!   set ([`decode_case`]). Invalid geometry is rejected by every builder,
//!   valid geometry is accepted by all; every accelerator traces every ray;
//!   invalid rays never hit; the watertight accelerators agree with each
//!   other exactly and with the f64 reference within the stated tolerances.
//!
//! Two excuses are stated where they are used: accelerators that cull
//! different boxes may differ where an f32 hit lies outside its triangle's
//! own box (see `agree_exactly`), and the reference comparison widens
//! the tests' tolerances by forward error bounds of the f32 watertight test,
//! so arbitrary geometry (tiny, far, grazing, near f32's range limits) is
//! judged by what f32 can decide ([`agrees_with_reference`]).

use crate::accel::{Accelerator, build_accelerator};
use crate::bvh::{BuildParams, Builder, Bvh};
use crate::geometry::{MollerTrumbore, Primitive, Triangle, Watertight, validate_all};
use crate::grid::{Bricked, Grid, GridParams, Insertion, Linear};
use crate::protocol::{decode_hits, decode_rays, encode_hits, encode_rays};
use crate::ray::{Hit, Ray};
use crate::reference::{RefHit, Reference, ShearFrame};
use crate::scene::{Camera, Geometry, Scene, load_obj_bytes, write_obj};
use crate::score::{Agreement, classify};
use glam::Vec3;
use std::path::Path;

/// A broken promise: what was checked and what happened instead.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Violation(pub String);

macro_rules! ensure {
    ($cond:expr, $($fmt:tt)+) => {
        if !$cond {
            return Err(Violation(format!($($fmt)+)));
        }
    };
}

/// Error messages are one non-empty line (what `volley` prints before exiting).
fn one_line(what: &str, message: &str) -> Result<(), Violation> {
    ensure!(
        !message.is_empty() && !message.contains('\n'),
        "{what}: error message is not one line: {message:?}"
    );
    Ok(())
}

fn same_bits(a: &[Triangle], b: &[Triangle]) -> bool {
    let bits = |t: &Triangle| t.vertices().map(|v| v.to_array().map(f32::to_bits));
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| bits(x) == bits(y))
}

// ---------------------------------------------------------------------------
// OBJ

/// Any bytes as an OBJ file: `Ok` with finite triangles that write and load
/// back bit-identically, or a [`SceneError`] with a one-line message.
///
/// [`SceneError`]: crate::scene::SceneError
pub fn check_obj(bytes: &[u8]) -> Result<(), Violation> {
    let tris = match load_obj_bytes("input.obj", bytes) {
        Ok(t) => t,
        Err(e) => return one_line("obj", &e.to_string()),
    };
    ensure!(!tris.is_empty(), "obj: loaded an empty triangle list");
    if let Err(e) = validate_all(&tris) {
        return Err(Violation(format!(
            "obj: loaded triangles fail validation: {e}"
        )));
    }
    let mut text = Vec::new();
    write_obj(&tris, &mut text).map_err(|e| Violation(format!("obj: write_obj: {e}")))?;
    let back = load_obj_bytes("written.obj", &text)
        .map_err(|e| Violation(format!("obj: written file does not load: {e}")))?;
    ensure!(
        same_bits(&tris, &back),
        "obj: write_obj then load changed the triangles"
    );
    Ok(())
}

// ---------------------------------------------------------------------------
// .rays and .hits

const HEADER: usize = 16;

/// `bytes` behind a valid header of `magic`, version 1 and as many whole
/// records as they hold, so that fuzzed bytes reach the record decoding.
fn framed(magic: &[u8; 4], record: usize, bytes: &[u8]) -> Vec<u8> {
    let n = bytes.len() / record;
    let mut out = Vec::with_capacity(HEADER + n * record);
    out.extend_from_slice(magic);
    out.extend_from_slice(&crate::protocol::VERSION.to_le_bytes());
    out.extend_from_slice(&(n as u64).to_le_bytes());
    out.extend_from_slice(&bytes[..n * record]);
    out
}

fn check_rays_bytes(bytes: &[u8]) -> Result<(), Violation> {
    let path = Path::new("input.rays");
    let rays = match decode_rays(bytes, path) {
        Ok(r) => r,
        Err(e) => return one_line("rays", &e.to_string()),
    };
    let again = encode_rays(&rays);
    ensure!(again == bytes, "rays: decode then encode changed the bytes");
    for (i, r) in rays.iter().enumerate() {
        // The box test's per-ray constants follow the direction.
        let expect = Ray::new(r.origin, r.dir, r.tmin, r.tmax);
        ensure!(
            r.inv_dir.to_array().map(f32::to_bits) == expect.inv_dir.to_array().map(f32::to_bits)
                && r.sign == expect.sign,
            "rays: ray {i} has inconsistent reciprocal or signs"
        );
        ensure!(
            r.origin.is_finite() && r.dir.is_finite() && !r.tmin.is_nan() && !r.tmax.is_nan(),
            "rays: decoded ray {i} has a NaN or infinite field: {r:?}"
        );
    }
    Ok(())
}

fn check_hits_bytes(bytes: &[u8]) -> Result<(), Violation> {
    let path = Path::new("input.hits");
    let hits = match decode_hits(bytes, path) {
        Ok(h) => h,
        Err(e) => return one_line("hits", &e.to_string()),
    };
    let as_hits: Vec<Option<Hit>> = hits
        .iter()
        .map(|h| h.map(|(prim, t)| Hit::new(prim, t, 0.0, 0.0)))
        .collect();
    let again = encode_hits(&as_hits);
    ensure!(
        again.len() == bytes.len() && again[..HEADER] == bytes[..HEADER],
        "hits: re-encoding changed the header or size"
    );
    // A miss is id u32::MAX whatever its t; every other record is kept
    // bit for bit.
    for (i, (a, b)) in again[HEADER..]
        .chunks_exact(8)
        .zip(bytes[HEADER..].chunks_exact(8))
        .enumerate()
    {
        ensure!(
            a[..4] == b[..4] && (hits[i].is_none() || a == b),
            "hits: record {i} changed on re-encoding"
        );
    }
    let back = decode_hits(&again, path)
        .map_err(|e| Violation(format!("hits: re-encoded file does not decode: {e}")))?;
    let bits = |h: &[Option<(u32, f32)>]| -> Vec<Option<(u32, u32)>> {
        h.iter().map(|h| h.map(|(p, t)| (p, t.to_bits()))).collect()
    };
    ensure!(bits(&back) == bits(&hits), "hits: round trip changed a hit");
    Ok(())
}

/// Any bytes as a `.rays` and as a `.hits` file, as they are and behind a
/// valid header: each decodes and re-encodes to the same records, or fails
/// with a [`ProtocolError`] whose message is one line.
///
/// [`ProtocolError`]: crate::protocol::ProtocolError
pub fn check_ray_files(bytes: &[u8]) -> Result<(), Violation> {
    check_rays_bytes(bytes)?;
    check_hits_bytes(bytes)?;
    check_rays_bytes(&framed(b"VRAY", 32, bytes))?;
    check_hits_bytes(&framed(b"VHIT", 8, bytes))?;
    Ok(())
}

// ---------------------------------------------------------------------------
// Build and trace

/// The most triangles and rays [`decode_case`] makes, so that one execution
/// stays fast.
pub const MAX_TRIANGLES: usize = 64;
pub const MAX_RAYS: usize = 64;

/// A small scene and ray set read from bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct Case {
    pub triangles: Vec<Triangle>,
    pub rays: Vec<Ray>,
}

/// Float tags of the case format. A tag below [`TAG_RAW`] is a small value
/// on a 1/8 grid (zigzag: 0, -1/8, 1/8, -2/8, ...), so shared vertices,
/// shared edges, axis-parallel rays and exact edge hits are common; the
/// others are special values, or the next four bytes as raw f32 bits.
const TAG_RAW: u8 = 0xF0;
const GRID_STEP: f32 = 8.0;

struct Reader<'a> {
    bytes: &'a [u8],
}

impl Reader<'_> {
    /// The next byte; 0 once the input is used up.
    fn byte(&mut self) -> u8 {
        match self.bytes.split_first() {
            Some((&b, rest)) => {
                self.bytes = rest;
                b
            }
            None => 0,
        }
    }

    fn float(&mut self) -> f32 {
        let tag = self.byte();
        if tag < TAG_RAW {
            let k = tag as i32;
            let z = if k % 2 == 0 { k / 2 } else { -(k + 1) / 2 };
            return z as f32 / GRID_STEP;
        }
        match tag - TAG_RAW {
            0 => f32::from_bits(u32::from_le_bytes(std::array::from_fn(|_| self.byte()))),
            1 => -0.0,
            2 => f32::NAN,
            3 => f32::INFINITY,
            4 => f32::NEG_INFINITY,
            5 => f32::MAX,
            6 => -f32::MAX,
            7 => f32::MIN_POSITIVE,
            8 => f32::from_bits(1), // the smallest subnormal
            // Large coordinates, where f32 spacing is coarse.
            9 => (self.byte() as i8) as f32 * 1e15,
            // Tiny coordinates.
            10 => (self.byte() as i8) as f32 * 1e-20,
            // A fine grid, for slivers and near-misses.
            11 => i16::from_le_bytes([self.byte(), self.byte()]) as f32 / 4096.0,
            // One plus a few ulps: nearly coincident vertices.
            12 => f32::from_bits(1.0f32.to_bits() + self.byte() as u32),
            13 => 1e30,
            14 => -1e30,
            _ => 3.0e38,
        }
    }

    fn vec3(&mut self) -> Vec3 {
        Vec3::new(self.float(), self.float(), self.float())
    }
}

/// Reads a case: one byte for the triangle count and one for the ray count
/// (each modulo 65), then each triangle as nine floats, then each ray as
/// origin, direction and an interval byte (low two bits: bit 0 reads `tmin`,
/// else 0; bit 1 reads `tmax`, else +inf). Floats are tagged (see
/// [`encode_case`]). Missing bytes read as 0, so every input is a case.
pub fn decode_case(bytes: &[u8]) -> Case {
    let mut r = Reader { bytes };
    let n_tris = r.byte() as usize % (MAX_TRIANGLES + 1);
    let n_rays = r.byte() as usize % (MAX_RAYS + 1);
    let triangles = (0..n_tris)
        .map(|_| Triangle::new(r.vec3(), r.vec3(), r.vec3()))
        .collect();
    let rays = (0..n_rays)
        .map(|_| {
            let origin = r.vec3();
            let dir = r.vec3();
            let mode = r.byte();
            let tmin = if mode & 1 != 0 { r.float() } else { 0.0 };
            let tmax = if mode & 2 != 0 {
                r.float()
            } else {
                f32::INFINITY
            };
            Ray::new(origin, dir, tmin, tmax)
        })
        .collect();
    Case { triangles, rays }
}

fn put_float(out: &mut Vec<u8>, x: f32) {
    let z = x * GRID_STEP;
    let on_grid = x.to_bits() != (-0.0f32).to_bits() && z == z.round() && z.abs() <= 119.0;
    if on_grid && (-120.0..=119.0).contains(&z) {
        let z = z as i32;
        let tag = if z >= 0 { 2 * z } else { -2 * z - 1 };
        if tag < TAG_RAW as i32 {
            out.push(tag as u8);
            return;
        }
    }
    out.push(TAG_RAW);
    out.extend_from_slice(&x.to_bits().to_le_bytes());
}

/// The bytes [`decode_case`] reads back as `case` (bit for bit), for
/// hand-made inputs. At most [`MAX_TRIANGLES`] triangles and [`MAX_RAYS`]
/// rays are written.
pub fn encode_case(case: &Case) -> Vec<u8> {
    let tris = &case.triangles[..case.triangles.len().min(MAX_TRIANGLES)];
    let rays = &case.rays[..case.rays.len().min(MAX_RAYS)];
    let mut out = vec![tris.len() as u8, rays.len() as u8];
    for t in tris {
        for v in t.vertices() {
            v.to_array()
                .into_iter()
                .for_each(|x| put_float(&mut out, x));
        }
    }
    for r in rays {
        for v in [r.origin, r.dir] {
            v.to_array()
                .into_iter()
                .for_each(|x| put_float(&mut out, x));
        }
        let read_tmin = r.tmin.to_bits() != 0.0f32.to_bits();
        let read_tmax = r.tmax != f32::INFINITY;
        out.push(read_tmin as u8 | (read_tmax as u8) << 1);
        if read_tmin {
            put_float(&mut out, r.tmin);
        }
        if read_tmax {
            put_float(&mut out, r.tmax);
        }
    }
    out
}

/// The watertight accelerators [`check_build_and_trace`] runs. The first is
/// the one compared with the reference; all must agree with it exactly.
pub const WATERTIGHT: [&str; 7] = [
    "bvh2-sah-sign-scalar-wt",
    "bvh2-mid-sign-scalar-wt",
    "bvh2-mid-dist-scalar-wt",
    "bvh2-sah-sign-packet16-wt",
    "bvh2-mid-rsign-packet256x16-wt",
    "grid-exact-linear-flat-scalar-wt",
    "grid-bbox-brick-nested-scalar-wt-mbox",
];

/// The Möller–Trumbore accelerators; they must agree with each other exactly
/// (not with the reference: Möller–Trumbore is not watertight).
pub const MOLLER_TRUMBORE: [&str; 4] = [
    "bvh2-sah-sign-scalar-mt",
    "bvh2-mid-sign-packet4-mt",
    "bvh2-sah-sign-packet256x8-mt",
    "grid-exact-brick-nested-scalar-mt",
];

/// How far (in barycentric units) from an edge a hit may be before a
/// disagreement with the reference counts as an error rather than f32
/// against f64 rounding (the tests' tolerance).
pub const EDGE_EPS: f64 = 1e-4;
/// Relative t error accepted against the reference, as `T_TOL · max(1, t)`.
pub const T_TOL: f64 = 1e-5;
/// Further t error accepted per unit of the triangle's extent seen from the
/// ray origin (`max |v − o|`): the f32 tests round products of coordinates
/// relative to the origin.
pub const SCALE_TOL: f64 = 1e-6;

fn scale_from(tri: &Triangle, origin: Vec3) -> f64 {
    tri.vertices()
        .iter()
        .map(|v| (*v - origin).abs().max_element() as f64)
        .fold(0.0, f64::max)
}

/// Relative rounding the f32 watertight test may accumulate in one edge
/// function or in t: about 16 ulps (shear, products, sum).
const F32_GAMMA: f64 = 1e-6;

/// What f32 arithmetic can decide about one ray and one triangle, from the
/// watertight test's own quantities computed in f64 (the reference's
/// shear, so the same u, v, w, det and t).
struct Conditioning {
    /// An edge function or the determinant is within its f32 rounding bound
    /// of zero (so f32 may take either side), or an intermediate leaves the
    /// range of normal f32 numbers (overflow, or underflow into subnormals):
    /// f32 cannot decide hit or miss.
    undecidable: bool,
    /// The f64 t, whether or not it lies in the ray's interval.
    t: f64,
    /// Forward error bound of the f32 t.
    t_err: f64,
}

fn conditioning(tri: &Triangle, ray: &Ray) -> Conditioning {
    let o = ray.origin.as_dvec3();
    let frame = ShearFrame::new(ray.dir.as_dvec3());
    let [kx, ky, kz] = frame.axes;
    let sz = frame.sz;
    let rel = |v: Vec3| v.as_dvec3() - o;
    let (a, b, c) = (rel(tri.v0), rel(tri.v1), rel(tri.v2));
    let mag = |p: glam::DVec3| p[kx].abs() + p[ky].abs() + p[kz].abs();
    let ((ax, ay), (bx, by), (cx, cy)) = (frame.shear(a), frame.shear(b), frame.shear(c));
    let (ma, mb, mc) = (mag(a), mag(b), mag(c));
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    // Magnitudes bounding each edge function's terms (shear included).
    let (eu, ev, ew) = (mb * mc, ma * mc, ma * mb);
    let det = u + v + w;
    let unsure = |x: f64, m: f64| x.abs() <= F32_GAMMA * m;
    let num_mag = (eu * a[kz].abs() + ev * b[kz].abs() + ew * c[kz].abs()) * sz.abs();
    let t = (u * sz * a[kz] + v * sz * b[kz] + w * sz * c[kz]) / det;
    let t_err = F32_GAMMA * (num_mag + t.abs() * (eu + ev + ew)) / det.abs();
    // f32 keeps about 24 bits only between these.
    let lo = f32::MIN_POSITIVE as f64 / F32_GAMMA;
    let hi = f32::MAX as f64 * F32_GAMMA;
    let out_of_range = |x: f64| x != 0.0 && !(lo..=hi).contains(&x);
    let undecidable = unsure(u, eu)
        || unsure(v, ev)
        || unsure(w, ew)
        || unsure(det, eu + ev + ew)
        || [eu, ev, ew, num_mag, sz.abs(), ma, mb, mc]
            .into_iter()
            .any(out_of_range)
        || !t_err.is_finite();
    Conditioning {
        undecidable,
        t,
        t_err: if t_err.is_finite() {
            t_err
        } else {
            f64::INFINITY
        },
    }
}

/// Whether f32 may rightly disagree with f64 about triangle `prim` on this
/// ray: it cannot decide the hit ([`Conditioning::undecidable`]), or the
/// hit's t lies within rounding of an end of the ray's interval (`tmin`
/// exclusive, `tmax` inclusive: f32 may round to either side).
fn f32_may_differ(tris: &[Triangle], ray: &Ray, prim: u32) -> bool {
    let c = conditioning(&tris[prim as usize], ray);
    // The bound, plus the rounding of t itself.
    let tol = c.t_err + 4.0 * f32::EPSILON as f64 * c.t.abs();
    c.undecidable || (c.t - ray.tmin as f64).abs() <= tol || (c.t - ray.tmax as f64).abs() <= tol
}

/// One ray's watertight hit against the reference, with the tests'
/// excuses, widened to arbitrary geometry by the f32 error bounds:
/// - where both hit the same triangle (or tie), t agrees within
///   `T_TOL · max(1, t) + SCALE_TOL · scale` (the tests) or within the f32
///   forward error bound of t (grazing rays, tiny or far triangles);
/// - a hit/miss or triangle disagreement is rounding only where the ray
///   passes within [`EDGE_EPS`] of an edge of either triangle, the contested
///   hit lies at the origin (the tests), f32 cannot decide the contested
///   triangle, its t lies within rounding of `tmin` or `tmax`, or two
///   different triangles are hit at distances within their t error bounds.
pub fn agrees_with_reference(
    tris: &[Triangle],
    ray: &Ray,
    hit: Option<&Hit>,
    reference: Option<&RefHit>,
) -> Result<(), String> {
    let near_edge = |h: &Hit| {
        let (u, v) = (h.u as f64, h.v as f64);
        (1.0 - u - v).min(u).min(v) < EDGE_EPS
    };
    let at_origin =
        |prim: u32, t: f64| t <= SCALE_TOL * scale_from(&tris[prim as usize], ray.origin).max(1.0);
    let t_allowed = |prim: u32, t: f64| {
        let tests = T_TOL * t.max(1.0) + SCALE_TOL * scale_from(&tris[prim as usize], ray.origin);
        tests.max(conditioning(&tris[prim as usize], ray).t_err)
    };
    let may_differ = |prim: u32| f32_may_differ(tris, ray, prim);
    match (classify(hit, reference), hit, reference) {
        (Agreement::BothMiss, _, _) => Ok(()),
        (Agreement::Agree { .. }, Some(h), Some(r)) => {
            let err = (h.t as f64 - r.t).abs();
            let allowed = t_allowed(r.prim, r.t);
            if err <= allowed {
                Ok(())
            } else {
                Err(format!(
                    "t error {err:e} > {allowed:e}: {h:?} against {r:?}"
                ))
            }
        }
        (Agreement::WrongTriangle { .. }, Some(h), Some(r)) => {
            let close =
                (h.t as f64 - r.t).abs() <= t_allowed(h.prim, h.t as f64) + t_allowed(r.prim, r.t);
            if near_edge(h)
                || r.edge_distance() < EDGE_EPS
                || at_origin(h.prim, h.t as f64)
                || at_origin(r.prim, r.t)
                || close
                || may_differ(h.prim)
                || may_differ(r.prim)
            {
                Ok(())
            } else {
                Err(format!("hit {h:?}, reference {r:?}"))
            }
        }
        (Agreement::ExtraHit, Some(h), None) => {
            if near_edge(h) || at_origin(h.prim, h.t as f64) || may_differ(h.prim) {
                Ok(())
            } else {
                Err(format!("extra hit {h:?}"))
            }
        }
        (Agreement::MissedHit, None, Some(r)) => {
            if r.edge_distance() < EDGE_EPS || at_origin(r.prim, r.t) || may_differ(r.prim) {
                Ok(())
            } else {
                Err(format!("missed reference hit {r:?}"))
            }
        }
        (a, h, r) => Err(format!("inconsistent classification {a:?} of {h:?}, {r:?}")),
    }
}

fn same_hit(a: Option<&Hit>, b: Option<&Hit>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => a.prim == b.prim && a.t.to_bits() == b.t.to_bits(),
        _ => false,
    }
}

/// Two accelerators with the same intersector agree exactly (same triangle,
/// same t) with one excuse, the one the grid tests state: the closer hit is
/// on a triangle whose bounding box the ray misses within the other's t. The
/// f32 tests round vertices relative to the ray origin, so a ray running
/// along a box face can "hit" a triangle a few ulps outside its box; a
/// structure whose boxes cull that triangle never tests it.
fn agree_exactly(tris: &[Triangle], ray: &Ray, a: Option<&Hit>, b: Option<&Hit>) -> bool {
    if same_hit(a, b) {
        return true;
    }
    let outside_box = |c: &Hit, other: Option<&Hit>| {
        let closer = other.is_none_or(|o| c.closer_than(o));
        let limit = other.map_or(ray.tmax, |o| o.t);
        closer
            && tris[c.prim as usize]
                .bounds()
                .intersect(ray, limit)
                .is_none()
    };
    a.is_some_and(|h| outside_box(h, b)) || b.is_some_and(|h| outside_box(h, a))
}

/// Every hit an accelerator returns: a real triangle, `tmin < t <= tmax`.
fn check_hit(name: &str, i: usize, ray: &Ray, n: usize, h: &Hit) -> Result<(), Violation> {
    ensure!(
        (h.prim as usize) < n,
        "{name}: ray {i}: hit names triangle {} of {n}",
        h.prim
    );
    ensure!(
        h.t > ray.tmin && h.t <= ray.tmax,
        "{name}: ray {i}: hit t {} outside ({}, {}]",
        h.t,
        ray.tmin,
        ray.tmax
    );
    Ok(())
}

/// Builds and traces every accelerator of `names`; returns each one's hits.
fn trace_all(
    scene: &Scene,
    rays: &[Ray],
    names: &[&str],
    valid_scene: bool,
) -> Result<Vec<Vec<Option<Hit>>>, Violation> {
    let n = scene.primitive_count();
    let tris = scene.triangles().unwrap_or_default();
    let mut all = Vec::new();
    for &name in names {
        let accel: Box<dyn Accelerator> =
            match build_accelerator(name, scene, BuildParams::default()) {
                Ok(a) => a,
                Err(e) if !valid_scene => {
                    one_line(name, &e.to_string())?;
                    continue;
                }
                Err(e) => return Err(Violation(format!("{name}: valid scene rejected: {e}"))),
            };
        ensure!(
            valid_scene,
            "{name}: built over a scene that fails validation"
        );
        let mut hits = vec![None; rays.len()];
        accel.trace(rays, &mut hits);
        for (i, (ray, h)) in rays.iter().zip(&hits).enumerate() {
            // Packets and single rays cull different boxes, so the same
            // excuse as between structures applies (found by fuzzing: a
            // direction of -f32::MAX in z, reciprocal subnormal, where the
            // box test's far padding vanishes).
            let single = accel.closest_hit(ray);
            ensure!(
                agree_exactly(tris, ray, single.as_ref(), h.as_ref()),
                "{name}: ray {i} {ray:?}: batch {h:?}, single ray {single:?}"
            );
            ensure!(
                accel.any_hit(ray) == single.is_some(),
                "{name}: ray {i} {ray:?}: any_hit disagrees with closest hit {single:?}"
            );
            if let Some(h) = h {
                ensure!(
                    ray.validate().is_ok(),
                    "{name}: invalid ray {i} {ray:?} hit {h:?}"
                );
                check_hit(name, i, ray, n, h)?;
            }
        }
        all.push(hits);
    }
    Ok(all)
}

/// The structures' own invariants, on a valid scene.
fn check_structures(tris: &[Triangle]) -> Result<(), Violation> {
    for builder in Builder::ALL {
        let params = BuildParams::with_builder(builder);
        let bvh = Bvh::<Triangle, Watertight>::build(tris, params)
            .map_err(|e| Violation(format!("{} BVH: {e}", builder.name())))?;
        bvh.check_invariants()
            .map_err(|e| Violation(format!("{} BVH invariant: {e}", builder.name())))?;
    }
    for insertion in Insertion::ALL {
        for nested in [false, true] {
            let params = GridParams::new(insertion, nested);
            let what = format!("{} grid (nested {nested})", insertion.name());
            let g = Grid::<Triangle, MollerTrumbore, Linear>::build(tris, params)
                .map_err(|e| Violation(format!("{what}: {e}")))?;
            g.check_invariants()
                .and_then(|_| g.check_cells_brute_force())
                .map_err(|e| Violation(format!("{what}: {e}")))?;
            let g = Grid::<Triangle, Watertight, Bricked>::build(tris, params)
                .map_err(|e| Violation(format!("{what}, bricked: {e}")))?;
            g.check_invariants()
                .map_err(|e| Violation(format!("{what}, bricked: {e}")))?;
        }
    }
    Ok(())
}

/// Any bytes as a small scene and rays ([`decode_case`]): see the module
/// docs for what is checked.
pub fn check_build_and_trace(bytes: &[u8]) -> Result<(), Violation> {
    check_case(&decode_case(bytes))
}

/// [`check_build_and_trace`] on a decoded case.
pub fn check_case(case: &Case) -> Result<(), Violation> {
    let tris = &case.triangles;
    let rays = &case.rays;
    let valid_scene = validate_all(tris).is_ok();
    let scene = Scene {
        name: "case".into(),
        geometry: Geometry::Triangles(tris.clone()),
        camera: Camera::new(Vec3::ZERO, Vec3::Z, 45.0),
        objects: Vec::new(),
        instances: Vec::new(),
    };
    if valid_scene {
        check_structures(tris)?;
    } else {
        let bvh = Bvh::<Triangle, Watertight>::build(tris, BuildParams::default());
        ensure!(bvh.is_err(), "BVH built over a scene that fails validation");
    }
    let wt = trace_all(&scene, rays, &WATERTIGHT, valid_scene)?;
    let mt = trace_all(&scene, rays, &MOLLER_TRUMBORE, valid_scene)?;
    if !valid_scene {
        return Ok(());
    }
    for (group, names) in [(&wt, &WATERTIGHT[..]), (&mt, &MOLLER_TRUMBORE[..])] {
        let first = &group[0];
        for (hits, name) in group.iter().zip(names).skip(1) {
            for (i, ray) in rays.iter().enumerate() {
                ensure!(
                    agree_exactly(tris, ray, first[i].as_ref(), hits[i].as_ref()),
                    "ray {i} {ray:?}: {} hit {:?}, {name} hit {:?}",
                    names[0],
                    first[i],
                    hits[i]
                );
            }
        }
    }
    let reference = Reference::new(tris);
    for (i, (ray, hit)) in rays.iter().zip(&wt[0]).enumerate() {
        if ray.validate().is_err() {
            continue;
        }
        let r = reference.closest_hit(ray);
        agrees_with_reference(tris, ray, hit.as_ref(), r.as_ref()).map_err(|e| {
            Violation(format!(
                "{} against the reference, ray {i} {ray:?}: {e}",
                WATERTIGHT[0]
            ))
        })?;
    }
    Ok(())
}
