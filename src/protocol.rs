//! The benchmark protocol, version 1 (PROTOCOL.md): primary and bounce ray
//! sets, the `.rays` and `.hits` files.
//!
//! Every tracer in a comparison traces the same files, so everything here
//! follows the protocol's formulas literally, in f32, in its order of
//! operations. The bounce rays are seeded by the f64 reference hit, so they
//! do not depend on the tracer under test.

use crate::geometry::Triangle;
use crate::ray::{Hit, Ray};
use crate::reference::RefHit;
use crate::scene::Scene;
use glam::Vec3;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The protocol version implemented here.
pub const VERSION: u32 = 1;
/// Image size of the primary rays.
pub const WIDTH: u32 = 1280;
pub const HEIGHT: u32 = 720;
/// Bounce origins are offset along the normal by this times the scene diagonal.
pub const BOUNCE_OFFSET: f32 = 1e-4;

const RAYS_MAGIC: &[u8; 4] = b"VRAY";
const HITS_MAGIC: &[u8; 4] = b"VHIT";
const HEADER: usize = 16;
const RAY_BYTES: usize = 32;
const HIT_BYTES: usize = 8;

/// Which ray set of a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RaySet {
    Primary,
    Bounce,
    /// Not the protocol's: the primary rays that hit a dielectric object,
    /// refracted into it ([`refracted_rays`]); only scenes with
    /// dielectrics have them.
    Refract,
}

impl RaySet {
    /// The protocol's ray sets.
    pub const ALL: [RaySet; 2] = [RaySet::Primary, RaySet::Bounce];
    pub fn name(self) -> &'static str {
        match self {
            RaySet::Primary => "primary",
            RaySet::Bounce => "bounce",
            RaySet::Refract => "refract",
        }
    }
    /// Coherent rays share an origin and nearby directions; incoherent do not.
    pub fn coherent(self) -> bool {
        self == RaySet::Primary
    }
}

/// Why a ray or hit file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },
    #[error("{}: not a {kind} file (magic {found:?}, expected {expected:?})", path.display())]
    BadMagic {
        path: PathBuf,
        kind: &'static str,
        found: [u8; 4],
        expected: [u8; 4],
    },
    #[error("{}: {kind} file version {found}, this build reads version {VERSION}", path.display())]
    BadVersion {
        path: PathBuf,
        kind: &'static str,
        found: u32,
    },
    #[error("{}: truncated: header says {count} records ({expected} bytes), file has {actual} bytes", path.display())]
    Truncated {
        path: PathBuf,
        count: u64,
        expected: u64,
        actual: u64,
    },
    #[error("{}: ray {index}: {what} is NaN or infinite", path.display())]
    NonFinite {
        path: PathBuf,
        index: u64,
        what: &'static str,
    },
}

/// The protocol's primary rays of a scene: 1280 × 720, row-major.
pub fn primary_rays(scene: &Scene) -> Vec<Ray> {
    scene.camera.basis(WIDTH, HEIGHT).rays()
}

/// The PCG RXS-M-XS hash on u32 with wrapping arithmetic (O'Neill 2014, as
/// PROTOCOL.md gives it).
#[inline]
pub fn pcg(v: u32) -> u32 {
    let s = v.wrapping_mul(747796405).wrapping_add(2891336453);
    let w = ((s >> ((s >> 28) + 4)) ^ s).wrapping_mul(277803737);
    (w >> 22) ^ w
}

/// The orthonormal basis `(T, B)` around a unit normal of Duff et al. 2017,
/// "Building an orthonormal basis, revisited".
#[inline]
pub fn orthonormal_basis(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// One diffuse bounce from primary ray `index` with closest hit at `t` on `tri`.
pub fn bounce_ray(primary: &Ray, index: u32, t: f32, tri: &Triangle, diagonal: f32) -> Ray {
    let p = primary.origin + t * primary.dir;
    let c = (tri.v1 - tri.v0).cross(tri.v2 - tri.v0);
    let mut n = c / c.length();
    if n.dot(primary.dir) > 0.0 {
        n = -n;
    }
    let origin = p + n * (BOUNCE_OFFSET * diagonal);
    let scale = 1.0 / 16777216.0; // 2^-24
    let u1 = (pcg(index.wrapping_mul(2)) >> 8) as f32 * scale;
    let u2 = (pcg(index.wrapping_mul(2).wrapping_add(1)) >> 8) as f32 * scale;
    let r = u1.sqrt();
    let phi = 2.0 * std::f32::consts::PI * u2;
    let local = Vec3::new(r * phi.cos(), r * phi.sin(), (1.0 - u1).max(0.0).sqrt());
    let (tb, bb) = orthonormal_basis(n);
    let d = local.x * tb + local.y * bb + local.z * n;
    Ray::infinite(origin, d / d.length())
}

/// The bounce rays of a scene from its primary rays and their reference
/// hits, in primary order (misses make no bounce ray). Degenerate seeding
/// triangles (no normal) make no bounce ray either, as their direction would
/// be NaN; the protocol's scenes have none that a primary ray hits. In an
/// instanced scene the seeding triangle is the one the hit's instance
/// places ([`Scene::world_triangle`]).
pub fn bounce_rays(scene: &Scene, primary: &[Ray], reference: &[Option<RefHit>]) -> Vec<Ray> {
    if scene.triangles().is_none() {
        return Vec::new();
    }
    let diagonal = scene.bounds().diagonal();
    primary
        .iter()
        .zip(reference)
        .enumerate()
        .filter_map(|(i, (ray, hit))| {
            let hit = hit.as_ref()?;
            let tri = scene.world_triangle(hit.instance, hit.prim)?;
            let r = bounce_ray(ray, i as u32, hit.t as f32, &tri, diagonal);
            r.dir.is_finite().then_some(r)
        })
        .collect()
}

/// The refractive index of the dielectrics of [`refracted_rays`] (glass).
pub const GLASS_INDEX: f32 = 1.5;

/// The primary rays whose reference hit is on a dielectric object of the
/// scene ([`crate::scene::ObjectSpan::dielectric`]), refracted into it
/// (Snell's law, index [`GLASS_INDEX`] against air), in primary order. The
/// origin is the hit point moved [`BOUNCE_OFFSET`] times the scene's
/// diagonal into the object along the geometric normal, as the bounce rays
/// are moved off their surface.
pub fn refracted_rays(scene: &Scene, primary: &[Ray], reference: &[Option<RefHit>]) -> Vec<Ray> {
    if scene.triangles().is_none() {
        return Vec::new();
    }
    let glass: Vec<std::ops::Range<u32>> = scene
        .objects
        .iter()
        .filter(|o| o.dielectric)
        .map(|o| o.ids.clone())
        .collect();
    let diagonal = scene.bounds().diagonal();
    primary
        .iter()
        .zip(reference)
        .filter_map(|(ray, hit)| {
            let hit = hit.as_ref()?;
            glass.iter().any(|g| g.contains(&hit.prim)).then_some(())?;
            let tri = scene.world_triangle(hit.instance, hit.prim)?;
            let p = ray.origin + hit.t as f32 * ray.dir;
            let c = (tri.v1 - tri.v0).cross(tri.v2 - tri.v0);
            let mut n = c / c.length();
            let d = ray.dir / ray.dir.length();
            if n.dot(d) > 0.0 {
                n = -n;
            }
            let eta = 1.0 / GLASS_INDEX;
            let cos_i = -n.dot(d);
            let k = 1.0 - eta * eta * (1.0 - cos_i * cos_i);
            let t = eta * d + (eta * cos_i - k.max(0.0).sqrt()) * n;
            let r = Ray::infinite(p - n * (BOUNCE_OFFSET * diagonal), t / t.length());
            (r.dir.is_finite() && r.origin.is_finite()).then_some(r)
        })
        .collect()
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> ProtocolError {
    ProtocolError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn header(magic: &[u8; 4], count: u64) -> [u8; HEADER] {
    let mut h = [0u8; HEADER];
    h[..4].copy_from_slice(magic);
    h[4..8].copy_from_slice(&VERSION.to_le_bytes());
    h[8..16].copy_from_slice(&count.to_le_bytes());
    h
}

/// Encodes rays in the `.rays` format.
pub fn encode_rays(rays: &[Ray]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER + RAY_BYTES * rays.len());
    out.extend_from_slice(&header(RAYS_MAGIC, rays.len() as u64));
    for r in rays {
        for v in [
            r.origin.x, r.origin.y, r.origin.z, r.tmin, r.dir.x, r.dir.y, r.dir.z, r.tmax,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Encodes hits in the `.hits` format.
pub fn encode_hits(hits: &[Option<Hit>]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER + HIT_BYTES * hits.len());
    out.extend_from_slice(&header(HITS_MAGIC, hits.len() as u64));
    for h in hits {
        let (id, t) = h.map_or((u32::MAX, f32::INFINITY), |h| (h.prim, h.t));
        out.extend_from_slice(&id.to_le_bytes());
        out.extend_from_slice(&t.to_le_bytes());
    }
    out
}

/// Checks a header and returns the record count. `path` is only named in errors.
fn parse_header(
    bytes: &[u8],
    magic: &[u8; 4],
    kind: &'static str,
    record: usize,
    path: &Path,
) -> Result<u64, ProtocolError> {
    if bytes.len() < HEADER {
        return Err(ProtocolError::Truncated {
            path: path.into(),
            count: 0,
            expected: HEADER as u64,
            actual: bytes.len() as u64,
        });
    }
    let found: [u8; 4] = bytes[..4].try_into().expect("4 bytes");
    if &found != magic {
        return Err(ProtocolError::BadMagic {
            path: path.into(),
            kind,
            found,
            expected: *magic,
        });
    }
    let version = u32::from_le_bytes(bytes[4..8].try_into().expect("4 bytes"));
    if version != VERSION {
        return Err(ProtocolError::BadVersion {
            path: path.into(),
            kind,
            found: version,
        });
    }
    let count = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
    let expected = count
        .checked_mul(record as u64)
        .and_then(|b| b.checked_add(HEADER as u64));
    if expected != Some(bytes.len() as u64) {
        return Err(ProtocolError::Truncated {
            path: path.into(),
            count,
            expected: expected.unwrap_or(u64::MAX),
            actual: bytes.len() as u64,
        });
    }
    Ok(count)
}

fn f32_at(b: &[u8], i: usize) -> f32 {
    f32::from_le_bytes(b[4 * i..4 * i + 4].try_into().expect("4 bytes"))
}

/// Decodes a `.rays` file's bytes. Rejects a bad header, a size that does not
/// match the count, and NaN or infinite origins and directions or NaN
/// interval ends (`tmax = +inf` is allowed).
pub fn decode_rays(bytes: &[u8], path: &Path) -> Result<Vec<Ray>, ProtocolError> {
    let count = parse_header(bytes, RAYS_MAGIC, "rays", RAY_BYTES, path)?;
    let mut rays = Vec::with_capacity(count as usize);
    for (i, rec) in bytes[HEADER..].chunks_exact(RAY_BYTES).enumerate() {
        let v: [f32; 8] = std::array::from_fn(|k| f32_at(rec, k));
        let origin = Vec3::new(v[0], v[1], v[2]);
        let dir = Vec3::new(v[4], v[5], v[6]);
        let bad = |what| ProtocolError::NonFinite {
            path: path.into(),
            index: i as u64,
            what,
        };
        if !origin.is_finite() {
            return Err(bad("origin"));
        }
        if !dir.is_finite() {
            return Err(bad("direction"));
        }
        if v[3].is_nan() || v[7].is_nan() {
            return Err(bad("tmin or tmax"));
        }
        rays.push(Ray::new(origin, dir, v[3], v[7]));
    }
    Ok(rays)
}

/// Decodes a `.hits` file's bytes (`None` for a miss).
pub fn decode_hits(bytes: &[u8], path: &Path) -> Result<Vec<Option<(u32, f32)>>, ProtocolError> {
    parse_header(bytes, HITS_MAGIC, "hits", HIT_BYTES, path)?;
    Ok(bytes[HEADER..]
        .chunks_exact(HIT_BYTES)
        .map(|rec| {
            let id = u32::from_le_bytes(rec[..4].try_into().expect("4 bytes"));
            let t = f32_at(rec, 1);
            (id != u32::MAX).then_some((id, t))
        })
        .collect())
}

fn read_file(path: &Path) -> Result<Vec<u8>, ProtocolError> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| io_err(path, e))?;
    Ok(bytes)
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ProtocolError> {
    std::fs::File::create(path)
        .and_then(|mut f| f.write_all(bytes))
        .map_err(|e| io_err(path, e))
}

pub fn read_rays(path: &Path) -> Result<Vec<Ray>, ProtocolError> {
    decode_rays(&read_file(path)?, path)
}

pub fn write_rays(path: &Path, rays: &[Ray]) -> Result<(), ProtocolError> {
    write_file(path, &encode_rays(rays))
}

pub fn read_hits(path: &Path) -> Result<Vec<Option<(u32, f32)>>, ProtocolError> {
    decode_hits(&read_file(path)?, path)
}

pub fn write_hits(path: &Path, hits: &[Option<Hit>]) -> Result<(), ProtocolError> {
    write_file(path, &encode_hits(hits))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pcg_matches_the_protocol_formula() {
        // Worked by hand from the formula for v = 0:
        // s = 2891336453; s >> 28 = 10; w = ((s >> 14) ^ s) * 277803737.
        let s: u32 = 2891336453;
        let w = ((s >> 14) ^ s).wrapping_mul(277803737);
        assert_eq!(pcg(0), (w >> 22) ^ w);
        assert_ne!(pcg(1), pcg(2));
    }

    #[test]
    fn basis_is_orthonormal() {
        for n in [
            Vec3::Z,
            -Vec3::Z,
            Vec3::X,
            Vec3::new(0.3, -0.5, 0.8).normalize(),
        ] {
            let (t, b) = orthonormal_basis(n);
            assert!((t.length() - 1.0).abs() < 1e-6 && (b.length() - 1.0).abs() < 1e-6);
            assert!(t.dot(b).abs() < 1e-6 && t.dot(n).abs() < 1e-6 && b.dot(n).abs() < 1e-6);
        }
    }

    #[test]
    fn rays_round_trip_and_bad_files_are_rejected() {
        let p = Path::new("test.rays");
        let rays = vec![
            Ray::infinite(Vec3::new(1.0, 2.0, 3.0), Vec3::new(-0.0, 0.0, 1.0)),
            Ray::new(Vec3::ZERO, Vec3::X, 0.5, 7.0),
        ];
        let bytes = encode_rays(&rays);
        assert_eq!(bytes.len(), 16 + 64);
        let back = decode_rays(&bytes, p).unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in rays.iter().zip(&back) {
            assert_eq!(a.origin, b.origin);
            assert_eq!(a.dir.x.to_bits(), b.dir.x.to_bits(), "-0.0 survives");
            assert_eq!((a.tmin, a.tmax), (b.tmin, b.tmax));
        }
        let mut bad = bytes.clone();
        bad[0] = b'X';
        assert!(matches!(
            decode_rays(&bad, p),
            Err(ProtocolError::BadMagic { .. })
        ));
        let mut bad = bytes.clone();
        bad[4] = 2;
        assert!(matches!(
            decode_rays(&bad, p),
            Err(ProtocolError::BadVersion { found: 2, .. })
        ));
        assert!(matches!(
            decode_rays(&bytes[..bytes.len() - 1], p),
            Err(ProtocolError::Truncated {
                count: 2,
                expected: 80,
                actual: 79,
                ..
            })
        ));
        assert!(matches!(
            decode_rays(&bytes[..5], p),
            Err(ProtocolError::Truncated { .. })
        ));
        let mut bad = bytes.clone();
        bad[16 + 32 + 16..16 + 32 + 20].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(matches!(
            decode_rays(&bad, p),
            Err(ProtocolError::NonFinite {
                index: 1,
                what: "direction",
                ..
            })
        ));
        // A count so large its byte size overflows u64 is truncation, not a panic.
        let mut bad = bytes.clone();
        bad[8..16].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(matches!(
            decode_rays(&bad, p),
            Err(ProtocolError::Truncated { .. })
        ));
    }

    #[test]
    fn hits_round_trip() {
        let hits = vec![Some(Hit::new(4, 1.5, 0.0, 0.0)), None];
        let back = decode_hits(&encode_hits(&hits), Path::new("x.hits")).unwrap();
        assert_eq!(back, vec![Some((4, 1.5)), None]);
        assert!(matches!(
            decode_hits(&encode_rays(&[]), Path::new("x.hits")),
            Err(ProtocolError::BadMagic { kind: "hits", .. })
        ));
    }
}
