//! The scene registry, the procedural scenes and the protocol's mesh scenes.

use glam::Vec3;
use std::path::Path;
use volley::aabb::Aabb;
use volley::geometry::{Primitive, Triangle};
use volley::scene::{
    DEFAULT_SCENE, Geometry, STADIUM_RATIO, SceneError, find_mesh, icosphere, load_obj,
    load_obj_bytes, load_scene, scenes, sphere_flake, stadium, stadium_parts, triangle_soup,
    write_obj,
};

fn bounds(tris: &[Triangle]) -> Aabb {
    tris.iter()
        .fold(Aabb::EMPTY, |acc, t| acc.union(&t.bounds()))
}

fn bits(tris: &[Triangle]) -> Vec<[[u32; 3]; 3]> {
    tris.iter()
        .map(|t| t.vertices().map(|v| v.to_array().map(f32::to_bits)))
        .collect()
}

#[test]
fn registry_names_are_unique_and_hold_the_default() {
    let all = scenes();
    let mut names: Vec<&str> = all.iter().map(|s| s.name).collect();
    assert!(names.contains(&DEFAULT_SCENE));
    names.sort();
    names.dedup();
    assert_eq!(names.len(), all.len());
    for s in &all {
        assert_eq!(s.procedural, s.source == "procedural", "{}", s.name);
        assert!(!s.description.is_empty());
    }
}

#[test]
fn protocol_cameras_are_the_table_of_protocol_md() {
    let table = [
        (
            "bunny",
            "stanford-bunny.obj",
            [-0.02, 0.12, 0.26],
            [-0.017, 0.11, 0.0],
            45.0,
        ),
        (
            "kitchen",
            "kitchen.obj",
            [3.0, 1.5, 1.4],
            [-3.9438584, 1.5, -1.7303504],
            90.0,
        ),
        (
            "cornell",
            "cornell_box.obj",
            [0.0, 1.0, 2.1],
            [0.0, 1.0, 0.0],
            90.0,
        ),
        (
            "teapot",
            "teapot.obj",
            [0.0, 3.4, 6.4],
            [0.2, 1.45, 0.0],
            45.0,
        ),
        (
            "ogre",
            "ogre.obj",
            [0.0, 17.0, 33.0],
            [0.0, 16.0, 0.0],
            60.0,
        ),
    ];
    let all = scenes();
    for (name, file, eye, look_at, fov) in table {
        let s = all.iter().find(|s| s.name == name).expect(name);
        assert_eq!(s.source, file);
        assert!(!s.procedural);
        assert_eq!(s.camera.eye, Vec3::from(eye), "{name}");
        assert_eq!(s.camera.look_at, Vec3::from(look_at), "{name}");
        assert_eq!(s.camera.up, Vec3::Y, "{name}");
        assert_eq!(s.camera.vfov_deg, fov, "{name}");
    }
}

#[test]
fn procedural_scenes_are_deterministic_finite_and_round_trip_through_obj() {
    for info in scenes().into_iter().filter(|s| s.procedural) {
        let a = load_scene(info.name).unwrap();
        let b = load_scene(info.name).unwrap();
        assert_eq!(a.name, info.name);
        assert_eq!(a.camera, info.camera);
        assert_eq!(a, b, "{} differs between two builds", info.name);
        a.validate().unwrap();
        let bb = a.bounds();
        assert!(bb.min.is_finite() && bb.max.is_finite() && !bb.is_empty());
        // The camera looks at something inside the scene.
        assert!(
            bb.contains_box(&Aabb::from_point(a.camera.look_at)),
            "{}",
            info.name
        );

        // OBJ round trip (a sphere scene exports its tessellation).
        let tris = a.to_triangles();
        let mut obj = Vec::new();
        write_obj(&tris, &mut obj).unwrap();
        let back = load_obj_bytes(info.name, &obj).unwrap();
        assert_eq!(bits(&back), bits(&tris), "{} OBJ round trip", info.name);
        println!(
            "{}: {} {} primitives, {} triangles exported, {} bytes of OBJ",
            info.name,
            a.primitive_count(),
            a.kind(),
            tris.len(),
            obj.len()
        );
    }
}

#[test]
fn obj_round_trip_through_a_file() {
    let tris = icosphere(Vec3::new(0.25, -3.0, 1e3), 0.7, 2);
    let path = std::env::temp_dir().join(format!("volley-roundtrip-{}.obj", std::process::id()));
    let mut file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    write_obj(&tris, &mut file).unwrap();
    drop(file);
    let back = load_obj(&path);
    std::fs::remove_file(&path).unwrap();
    assert_eq!(bits(&back.unwrap()), bits(&tris));
}

#[test]
fn flake_has_820_spheres_and_65600_triangles() {
    let spheres = load_scene("flake-spheres").unwrap();
    assert_eq!(spheres.kind(), volley::accel::PrimKind::Sphere);
    assert_eq!(spheres.primitive_count(), 820);
    assert!(spheres.triangles().is_none());
    let flake = load_scene("flake").unwrap();
    assert_eq!(flake.kind(), volley::accel::PrimKind::Triangle);
    assert_eq!(flake.primitive_count(), 820 * 80);
    assert_eq!(flake.triangles().unwrap(), &spheres.to_triangles()[..]);
    for level in 0..4 {
        assert_eq!(sphere_flake(level).len(), (9usize.pow(level + 1) - 1) / 8);
    }
}

#[test]
fn flake_spheres_touch_their_parent_and_overlap_nothing() {
    let s = sphere_flake(3);
    for (i, a) in s.iter().enumerate() {
        for b in &s[i + 1..] {
            let gap = (a.center - b.center).length() - (a.radius + b.radius);
            // Children touch their parent (gap 0 up to rounding); no pair
            // overlaps.
            assert!(
                gap > -1e-5 * a.radius.max(b.radius),
                "spheres overlap by {gap}"
            );
        }
    }
}

#[test]
fn stadium_ratio_is_at_least_1000_and_follows_the_parameter() {
    for ratio in [STADIUM_RATIO, 1e5] {
        let (object, stands) = stadium_parts(ratio);
        let (ob, sb) = (bounds(&object), bounds(&stands));
        let got = sb.diagonal() / ob.diagonal();
        println!(
            "stadium({ratio}): object {} triangles, diagonal {}; stadium {} triangles, diagonal {}; ratio {got}",
            object.len(),
            ob.diagonal(),
            stands.len(),
            sb.diagonal()
        );
        assert!(got >= 1000.0);
        assert!((got / ratio - 1.0).abs() < 1e-3, "ratio {got} for {ratio}");
        // The object is in the middle of the stadium, above its floor.
        assert!(sb.contains_box(&ob));
        assert!(ob.min.y > sb.min.y);
        assert!((0.5..2.0).contains(&ob.diagonal()));
    }
    let (object, stands) = stadium_parts(STADIUM_RATIO);
    let all = stadium(STADIUM_RATIO);
    assert_eq!(all.len(), object.len() + stands.len());
    assert_eq!(&all[..object.len()], &object[..]);
    assert!(stands.len() < 10_000 && object.len() >= 50_000);
}

#[test]
fn soup_is_in_the_unit_cube_and_seeded() {
    let a = triangle_soup(1000, 1);
    assert_eq!(a.len(), 1000);
    assert_eq!(a, triangle_soup(1000, 1));
    assert_ne!(a, triangle_soup(1000, 2));
    let unit = Aabb::new(Vec3::ZERO, Vec3::ONE);
    assert!(a.iter().all(|t| unit.contains_box(&t.bounds())));
    assert_eq!(load_scene("soup").unwrap().primitive_count(), 100_000);
}

#[test]
fn unknown_scene_lists_the_valid_names() {
    let err = load_scene("bunnny").unwrap_err();
    match &err {
        SceneError::UnknownScene { name, valid } => {
            assert_eq!(name, "bunnny");
            assert!(valid.iter().any(|v| v == "bunny"));
            assert_eq!(valid.len(), scenes().len());
        }
        other => panic!("expected UnknownScene, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("bunny") && msg.contains("flake"), "{msg}");
}

#[test]
fn find_mesh_error_says_where_it_looked() {
    let err = find_mesh("no-such-mesh.obj").unwrap_err();
    assert!(matches!(&err, SceneError::MeshNotFound { file, searched }
        if file == "no-such-mesh.obj" && !searched.is_empty()));
    let msg = err.to_string();
    assert!(
        msg.contains("VOLLEY_DATA") && msg.contains("no-such-mesh.obj"),
        "{msg}"
    );
}

#[test]
fn an_obj_path_loads_with_an_automatic_camera() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/tiny.obj");
    let scene = load_scene(path.to_str().unwrap()).unwrap();
    assert_eq!(scene.name, "tiny");
    assert_eq!(scene.primitive_count(), 5);
    let b = scene.bounds();
    assert_eq!(scene.camera.look_at, b.center());
    assert_eq!(scene.camera.vfov_deg, 45.0);
    assert!(matches!(scene.geometry, Geometry::Triangles(_)));
    // A missing .obj path is an I/O error naming it, not an unknown scene.
    let err = load_scene("does/not/exist.obj").unwrap_err();
    assert!(matches!(err, SceneError::Io { .. }), "{err:?}");
}

#[test]
fn protocol_mesh_scenes_load_with_the_expected_triangle_counts() {
    let expected = [
        ("bunny", 69_451),
        ("kitchen", 56_939),
        ("cornell", 3_968),
        ("teapot", 6_320),
        ("ogre", 124_008),
    ];
    for (name, count) in expected {
        let info = scenes().into_iter().find(|s| s.name == name).unwrap();
        if let Err(e) = find_mesh(info.source) {
            eprintln!(
                "skipped: {name}: {} not found (set VOLLEY_DATA): {e}",
                info.source
            );
            continue;
        }
        let scene = load_scene(name).unwrap();
        println!(
            "{name}: {} triangles, bounds {:?}",
            scene.primitive_count(),
            scene.bounds()
        );
        assert_eq!(scene.primitive_count(), count, "{name}");
        scene.validate().unwrap();
    }
}
