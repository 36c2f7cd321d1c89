//! Every input the fuzz targets (`fuzz/`) once failed on, replayed through
//! the same checks (`volley::robustness`), plus hand-made inputs so the
//! checks run on something meaningful even where nothing ever failed.
//!
//! Inputs live in `tests/fuzz-regressions/<target>/`, one file each, named
//! for what went wrong; a new crash input is added by copying the (minimized)
//! file there.

use glam::Vec3;
use std::path::{Path, PathBuf};
use volley::geometry::Triangle;
use volley::protocol::{encode_hits, encode_rays};
use volley::ray::{Hit, Ray};
use volley::robustness::{
    Case, Violation, check_build_and_trace, check_case, check_obj, check_ray_files, decode_case,
    encode_case,
};

type Check = fn(&[u8]) -> Result<(), Violation>;

const TARGETS: [(&str, Check); 3] = [
    ("obj_parse", check_obj),
    ("ray_files", check_ray_files),
    ("build_and_trace", check_build_and_trace),
];

fn inputs(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz-regressions")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    files.retain(|p| p.is_file() && p.file_name().is_some_and(|n| n != ".gitkeep"));
    files.sort();
    files
}

#[test]
fn every_saved_input_passes_its_target() {
    for (target, check) in TARGETS {
        for path in inputs(target) {
            let bytes = std::fs::read(&path).expect("regression input is readable");
            if let Err(v) = check(&bytes) {
                panic!("{target} {}: {v}", path.display());
            }
        }
    }
}

#[test]
fn hand_made_obj_inputs() {
    let cases: &[&[u8]] = &[
        b"",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 4 3\n",
        b"v -0 0 0\nv 1e38 0 0\nv 0 1e-45 0\nf -3 -2 -1\n",
        b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        b"v inf 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        b"v 0 0 0\nf 1 2 3\n",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/-3 2/-3 3/-3\n",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//-4 2//1 3//1\n",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//9223372036854775807 2//1 3//1\n",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/-5 2/-5 3/-5\n",
        b"f\n",
        b"\xff\xfe binary\n",
        b"v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 3\r\n",
        b"o a\nv 0 0 0\nv 1 0 0\nf 1 2 3\no b\nv 0 1 0\n",
        b"v 0 0 0 0\nf 1 1 1\n",
    ];
    for (i, bytes) in cases.iter().enumerate() {
        if let Err(v) = check_obj(bytes) {
            panic!("obj case {i}: {v}");
        }
    }
}

#[test]
fn hand_made_ray_file_inputs() {
    let rays = vec![
        Ray::infinite(Vec3::new(1.0, -2.0, 3.0), Vec3::new(-0.0, 0.0, 1.0)),
        Ray::new(Vec3::ZERO, Vec3::X, 0.5, 7.0),
        Ray::new(Vec3::ZERO, Vec3::ZERO, 5.0, -1.0),
    ];
    let hits = vec![
        Some(Hit::new(4, 1.5, 0.0, 0.0)),
        None,
        Some(Hit::new(0, -0.0, 0.0, 0.0)),
    ];
    let mut truncated = encode_rays(&rays);
    truncated.pop();
    let mut huge_count = encode_hits(&hits);
    huge_count[8..16].copy_from_slice(&u64::MAX.to_le_bytes());
    let mut nan_dir = encode_rays(&rays);
    nan_dir[16 + 16..16 + 20].copy_from_slice(&f32::NAN.to_le_bytes());
    // A miss with a t other than +inf: the id alone makes it a miss.
    let mut odd_miss = encode_hits(&hits);
    odd_miss[16 + 8 + 4..16 + 16].copy_from_slice(&3.0f32.to_le_bytes());
    let cases = [
        Vec::new(),
        encode_rays(&rays),
        encode_rays(&[]),
        encode_hits(&hits),
        truncated,
        huge_count,
        nan_dir,
        odd_miss,
        vec![0xff; 100],
    ];
    for (i, bytes) in cases.iter().enumerate() {
        if let Err(v) = check_ray_files(bytes) {
            panic!("ray file case {i}: {v}");
        }
    }
}

/// A closed unit cube (12 triangles sharing edges exactly) and rays through
/// its vertices, edges and faces, along the axes with ±0 components, from
/// inside, with short and empty intervals, and invalid ones.
fn cube_case() -> Case {
    let c = |i: u32| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32);
    let quads = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    let mut triangles = Vec::new();
    for q in quads {
        triangles.push(Triangle::new(c(q[0]), c(q[1]), c(q[2])));
        triangles.push(Triangle::new(c(q[0]), c(q[2]), c(q[3])));
    }
    let mut rays = vec![
        Ray::infinite(Vec3::new(0.5, 0.5, -1.0), Vec3::Z),
        Ray::infinite(Vec3::new(0.5, 0.5, 2.0), -Vec3::Z),
        Ray::infinite(Vec3::new(-1.0, 0.5, 0.5), Vec3::new(1.0, -0.0, 0.0)),
        Ray::infinite(Vec3::new(0.5, 0.5, 0.5), Vec3::new(0.3, -0.7, 0.1)),
        Ray::infinite(Vec3::new(-1.0, -1.0, -1.0), Vec3::ONE),
        Ray::infinite(Vec3::new(0.0, 0.0, -1.0), Vec3::Z),
        Ray::infinite(Vec3::new(0.5, 0.0, -1.0), Vec3::Z),
        Ray::infinite(Vec3::new(0.5, 0.5, -1.0), Vec3::new(0.0, 0.0, 1e-30)),
        Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::Z, 0.0, 0.5),
        Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::Z, 1.0, 1.0),
        Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::Z, 2.0, 1.0),
        Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::Z, -5.0, 9.0),
        Ray::infinite(Vec3::new(0.5, 0.5, 0.0), Vec3::Z),
        Ray::infinite(Vec3::new(0.5, 0.5, -1.0), Vec3::ZERO),
        Ray::infinite(Vec3::new(f32::NAN, 0.5, -1.0), Vec3::Z),
        Ray::infinite(
            Vec3::new(0.5, 0.5, -1.0),
            Vec3::new(0.0, f32::INFINITY, 1.0),
        ),
        Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::Z, f32::NAN, 1.0),
    ];
    // Axis rays with every sign of zero, through the cube's interior.
    for axis in 0..3 {
        for s in [1.0f32, -1.0] {
            let mut d = [0.0f32, -0.0, 0.0];
            d[axis] = s;
            let mut o = [0.25f32, 0.75, 0.5];
            o[axis] = -2.0 * s;
            rays.push(Ray::infinite(Vec3::from_array(o), Vec3::from_array(d)));
        }
    }
    Case { triangles, rays }
}

#[test]
fn case_encoding_round_trips() {
    let mut case = cube_case();
    case.triangles.push(Triangle::new(
        Vec3::new(-0.0, f32::MAX, 1e-45),
        Vec3::new(0.1, 3.0e38, -1e30),
        Vec3::new(f32::NAN, f32::INFINITY, 7.125),
    ));
    let bytes = encode_case(&case);
    let back = decode_case(&bytes);
    let bits = |v: Vec3| v.to_array().map(f32::to_bits);
    assert_eq!(back.triangles.len(), case.triangles.len());
    assert_eq!(back.rays.len(), case.rays.len());
    for (a, b) in case.triangles.iter().zip(&back.triangles) {
        assert_eq!(a.vertices().map(bits), b.vertices().map(bits));
    }
    for (a, b) in case.rays.iter().zip(&back.rays) {
        assert_eq!((bits(a.origin), bits(a.dir)), (bits(b.origin), bits(b.dir)));
        assert_eq!(
            (a.tmin.to_bits(), a.tmax.to_bits()),
            (b.tmin.to_bits(), b.tmax.to_bits())
        );
    }
    // Every input is a case, the empty one included; counts stay small.
    assert_eq!(
        decode_case(&[]),
        Case {
            triangles: vec![],
            rays: vec![]
        }
    );
    let big = decode_case(&[255, 255]);
    assert!(big.triangles.len() <= 64 && big.rays.len() <= 64);
}

#[test]
fn hand_made_scenes() {
    let cube = cube_case();
    check_case(&cube).unwrap();
    // The same through the byte format.
    check_build_and_trace(&encode_case(&cube)).unwrap();

    // Invalid geometry: every builder must reject it.
    let mut bad = cube.clone();
    bad.triangles[3].v1.y = f32::NAN;
    check_case(&bad).unwrap();
    let mut bad = cube.clone();
    bad.triangles[0].v2.x = f32::NEG_INFINITY;
    check_case(&bad).unwrap();

    // Coordinates spanning more than f32::MAX: a clear error, no build.
    let wide = vec![
        Triangle::new(Vec3::splat(-3e38), Vec3::new(-3e38, 0.0, 0.0), Vec3::ZERO),
        Triangle::new(Vec3::splat(3e38), Vec3::new(3e38, 0.0, 0.0), Vec3::ZERO),
    ];
    assert!(matches!(
        volley::geometry::validate_all(&wide),
        Err(volley::geometry::GeometryError::ExtentOverflow { .. })
    ));
    check_case(&Case {
        triangles: wide,
        rays: cube.rays.clone(),
    })
    .unwrap();

    // Empty scene; one degenerate triangle; coincident triangles (ties go to
    // the lower id); huge and tiny coordinates.
    let rays = cube.rays.clone();
    let degenerate = Triangle::new(Vec3::ZERO, Vec3::X, Vec3::X * 2.0);
    let t = Triangle::new(Vec3::new(0.0, 0.0, 0.5), Vec3::new(1.0, 0.0, 0.5), Vec3::Y);
    let scenes = [
        vec![],
        vec![degenerate],
        vec![t, t, degenerate, t],
        cube.triangles
            .iter()
            .map(|t| Triangle::new(t.v0 * 1e30, t.v1 * 1e30, t.v2 * 1e30))
            .collect(),
        cube.triangles
            .iter()
            .map(|t| Triangle::new(t.v0 * 1e-30, t.v1 * 1e-30, t.v2 * 1e-30))
            .collect(),
    ];
    for (i, triangles) in scenes.into_iter().enumerate() {
        let case = Case {
            triangles,
            rays: rays.clone(),
        };
        if let Err(v) = check_case(&case) {
            panic!("scene {i}: {v}");
        }
    }
}

#[test]
fn the_checks_can_fail() {
    // A case whose claimed agreement is broken on purpose must be reported:
    // the reference comparison is not vacuous.
    use volley::reference::Reference;
    use volley::robustness::agrees_with_reference;
    let cube = cube_case();
    let reference = Reference::new(&cube.triangles);
    // Through the bottom face away from its diagonal (edge distance 1/4).
    let ray = Ray::infinite(Vec3::new(0.25, 0.75, -2.0), Vec3::Z);
    let r = reference.closest_hit(&ray).expect("the ray hits the cube");
    let wrong_t = Hit::new(r.prim, r.t as f32 * 1.01, r.b1 as f32, r.b2 as f32);
    assert!(agrees_with_reference(&cube.triangles, &ray, Some(&wrong_t), Some(&r)).is_err());
    assert!(agrees_with_reference(&cube.triangles, &ray, None, Some(&r)).is_err());
    let right = Hit {
        t: r.t as f32,
        ..wrong_t
    };
    assert!(agrees_with_reference(&cube.triangles, &ray, Some(&right), Some(&r)).is_ok());
}
