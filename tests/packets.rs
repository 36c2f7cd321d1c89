//! Packet traversal against the scalar path and the f64 reference: for every
//! lane width, packet shape, child order and intersector, the same triangle
//! and bit-identical t, u, v for every ray (the lane kernels are the scalar
//! kernels' arithmetic), on fixed scenes and random ones, with invalid rays
//! mixed into packets; any-hit packets give the scalar occlusion answer;
//! and results independent of the thread count.

mod common;

use common::*;
use glam::Vec3;
use volley::accel::spec::Order;
use volley::accel::{
    AccelSpec, Accelerator, BvhAccelerator, BvhSpec, BvhTraversal, PrimKind, build_accelerator,
    registry,
};
use volley::bvh::{BuildParams, Builder, PacketOptions, SignOrdered};
use volley::geometry::{Triangle, Watertight};
use volley::hits::HitSoA;
use volley::packet::{RaySoA, RayStream};
use volley::ray::{Hit, Ray};
use volley::reference::Reference;
use volley::scene::{self, Geometry, Scene};

/// Scalar and packet hits must be identical, bit for bit; a different
/// primitive is accepted only for an exact tie (bit-identical t) where both
/// hits lie on an edge of their triangle (a barycentric of exactly 0), which
/// is a shared edge hit from both sides.
fn assert_same(what: &str, rays: &[Ray], scalar: &[Option<Hit>], packet: &[Option<Hit>]) {
    let on_edge = |h: &Hit| h.u == 0.0 || h.v == 0.0 || 1.0 - h.u - h.v == 0.0;
    for (i, (s, p)) in scalar.iter().zip(packet).enumerate() {
        let same = match (s, p) {
            (None, None) => true,
            (Some(a), Some(b)) if a.prim == b.prim => {
                a.t.to_bits() == b.t.to_bits()
                    && a.u.to_bits() == b.u.to_bits()
                    && a.v.to_bits() == b.v.to_bits()
            }
            (Some(a), Some(b)) => a.t.to_bits() == b.t.to_bits() && on_edge(a) && on_edge(b),
            _ => false,
        };
        assert!(
            same,
            "{what}: ray {i} {:?}: scalar {s:?}, packet {p:?}",
            rays[i]
        );
    }
}

/// The packet accelerators to sweep: every shape and test with the sign
/// order, the static orders on one single-register and one large shape
/// (those this build constructs), and hybrid thresholds at 4 and 8 lanes
/// (named, not listed).
fn packet_specs(kind: PrimKind) -> Vec<BvhSpec> {
    let sixteen = |t: BvhTraversal| {
        matches!(
            t,
            BvhTraversal::Packet {
                lanes: 16,
                threshold: None
            } | BvhTraversal::LargePacket {
                rays: 256,
                lanes: 16,
                packed: false
            }
        )
    };
    let mut specs: Vec<BvhSpec> = registry()
        .specs(kind)
        .filter_map(|s| match s {
            AccelSpec::Bvh(b)
                if b.builder == Builder::Sah && b.traversal != BvhTraversal::Scalar =>
            {
                Some(b)
            }
            _ => None,
        })
        .filter(|b| b.order == Order::Sign || sixteen(b.traversal))
        .collect();
    for (lanes, t) in [(4, 2), (8, 2), (8, 4), (8, 8)] {
        specs.push(BvhSpec {
            builder: Builder::Sah,
            order: Order::Sign,
            traversal: BvhTraversal::Packet {
                lanes,
                threshold: Some(t),
            },
            test: kind.default_test(),
        });
    }
    specs
}

/// Every packet accelerator on a scene equals its scalar counterpart, on
/// each ray set (`image_width: Some` for an image).
fn check_scene(scene: &Scene, sets: &[(Vec<Ray>, Option<usize>)]) {
    for spec in packet_specs(scene.kind()) {
        let name = AccelSpec::Bvh(spec).to_string();
        let packet = build_accelerator(&name, scene, BuildParams::default()).unwrap();
        // The scalar accelerator on the same tree.
        let scalar_name = AccelSpec::Bvh(BvhSpec {
            traversal: BvhTraversal::Scalar,
            ..spec
        })
        .to_string();
        let scalar = build_accelerator(&scalar_name, scene, BuildParams::default()).unwrap();
        for (rays, image_width) in sets {
            let soa = RaySoA::new(rays, *image_width);
            let stream = RayStream::new(rays, &soa);
            let mut s_hits = vec![None; rays.len()];
            let mut p_hits = vec![None; rays.len()];
            scalar.trace(rays, &mut s_hits);
            packet.trace_stream(&stream, *image_width, &mut p_hits);
            assert_same(&format!("{} {name}", scene.name), rays, &s_hits, &p_hits);
            // The SoA output (vector stores by position) holds the same hits.
            let mut columns = HitSoA::new(rays.len());
            packet.trace_stream_soa(&stream, *image_width, &mut columns.columns());
            let soa_hits = columns.to_hits(&stream);
            assert_same(
                &format!("{} {name} SoA", scene.name),
                rays,
                &s_hits,
                &soa_hits,
            );
            // The user's call, from the rays as held (chunks gather their
            // lanes from the `Ray`s, hits scattered in ray order): the same.
            let mut user = vec![None; rays.len()];
            match image_width {
                Some(w) => packet.trace_image(rays, *w, &mut user),
                None => packet.trace(rays, &mut user),
            }
            assert_same(
                &format!("{} {name} user path", scene.name),
                rays,
                &s_hits,
                &user,
            );
            // Any-hit packets answer exactly the scalar any-hit query.
            let mut occluded = vec![false; rays.len()];
            packet.occluded_stream(&stream, *image_width, &mut occluded);
            for (i, (r, o)) in rays.iter().zip(&occluded).enumerate() {
                assert_eq!(
                    *o,
                    scalar.any_hit(r),
                    "{} {name}: occlusion of ray {i} {r:?}",
                    scene.name
                );
            }
        }
    }
}

fn with_invalid_rays(mut rays: Vec<Ray>) -> Vec<Ray> {
    let o = Vec3::splat(0.5);
    let bad = [
        Ray::infinite(Vec3::new(f32::NAN, 0.5, 0.5), Vec3::X),
        Ray::infinite(o, Vec3::ZERO),
        Ray::new(o, Vec3::X, 1.0, 0.5),
        Ray::infinite(o, Vec3::new(f32::INFINITY, 0.0, 0.0)),
    ];
    for (k, r) in bad.iter().cycle().take(rays.len() / 37).enumerate() {
        let at = (k * 37 + 5) % rays.len();
        rays[at] = *r;
    }
    rays
}

#[test]
fn packets_equal_scalar_on_a_soup_with_axis_and_invalid_rays() {
    let tris = soup(3000, 0.05, 21);
    let scene = Scene {
        name: "soup3000".into(),
        geometry: Geometry::Triangles(tris),
        camera: scene::Camera::new(Vec3::new(0.5, 0.5, 3.0), Vec3::splat(0.5), 45.0),
        objects: Vec::new(),
        instances: Vec::new(),
    };
    let rays: Vec<Ray> = random_rays(2500, 22)
        .into_iter()
        .chain(axis_rays(500, 23))
        .collect();
    check_scene(&scene, &[(with_invalid_rays(rays), None)]);
}

#[test]
fn packets_equal_scalar_on_camera_tiles_and_bounces() {
    for name in ["flake", "stadium", "flake-spheres"] {
        let scene = scene::load_scene(name).unwrap();
        // Whole tiles for every shape (96 × 64), and partial edge tiles (100 × 37).
        let mut sets = Vec::new();
        for (w, h) in [(96u32, 64u32), (100, 37)] {
            let rays = scene.camera.basis(w, h).rays();
            sets.push((rays.clone(), Some(w as usize)));
            sets.push((rays, None));
        }
        if let Some(tris) = scene.triangles() {
            let primary = scene.camera.basis(80, 45).rays();
            let reference = Reference::new(tris);
            let refs = reference_hits(&reference, &primary);
            sets.push((volley::protocol::bounce_rays(&scene, &primary, &refs), None));
        }
        check_scene(&scene, &sets);
    }
}

#[test]
fn protocol_meshes_packets_equal_scalar() {
    for name in ["bunny", "cornell"] {
        let Ok(scene) = scene::load_scene(name) else {
            eprintln!("skipped {name}: mesh not found (set VOLLEY_DATA)");
            continue;
        };
        let rays = scene.camera.basis(128, 72).rays();
        check_scene(&scene, &[(rays, Some(128))]);
    }
}

#[test]
fn both_builders_packets_agree_with_the_reference() {
    let scene = scene::load_scene("flake").unwrap();
    let tris = scene.triangles().unwrap();
    let rays = scene.camera.basis(64, 48).rays();
    let reference = Reference::new(tris);
    let refs = reference_hits(&reference, &rays);
    for b in Builder::ALL {
        for shape in ["packet16", "packet256x16", "packet64x8"] {
            let name = format!("bvh2-{}-sign-{shape}-wt", b.name());
            let a = build_accelerator(&name, &scene, BuildParams::default()).unwrap();
            let mut hits = vec![None; rays.len()];
            a.trace_image(&rays, 64, &mut hits);
            check_agreement(&name, tris, &rays, &hits, &refs, 5e-4);
        }
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let scene = scene::load_scene("flake").unwrap();
    let (w, h) = (160, 96);
    let rays = scene.camera.basis(w, h).rays();
    let soa = RaySoA::new(&rays, Some(w as usize));
    let stream = RayStream::new(&rays, &soa);
    let a = build_accelerator(
        "bvh2-sah-sign-packet256x16-wt",
        &scene,
        BuildParams::default(),
    )
    .unwrap();
    let mut one = vec![None; rays.len()];
    a.trace_stream(&stream, Some(w as usize), &mut one);
    for threads in [2, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut many = vec![None; rays.len()];
        pool.install(|| a.trace_parallel(&stream, &mut many, 1000, Some(w as usize)));
        assert_same(&format!("{threads} threads"), &rays, &one, &many);
        let mut columns = HitSoA::new(rays.len());
        pool.install(|| a.trace_parallel_soa(&stream, columns.columns(), 1000, Some(w as usize)));
        let soa_hits = columns.to_hits(&stream);
        assert_same(&format!("{threads} threads, SoA"), &rays, &one, &soa_hits);
    }
    // And the scalar BVH on the same rays.
    let tris = scene.triangles().unwrap();
    let s =
        BvhAccelerator::<Triangle, Watertight, SignOrdered>::build(tris, BuildParams::default())
            .unwrap();
    let mut scalar = vec![None; rays.len()];
    s.trace(&rays, &mut scalar);
    assert_same("scalar", &rays, &scalar, &one);
}

/// SIMD utilization counts the lanes still live at each test (valid and
/// inside every earlier box of the chunk's path): a chunk of 16 copies of
/// one ray is fully live at every test, one with 8 valid lanes half live,
/// while the lanes that hit are a smaller share whenever a box is missed.
#[test]
fn utilization_counts_live_lanes() {
    use volley::bvh::{Bvh, PacketCounters};
    use wide::f32x16;
    let tris = soup(400, 0.1, 7);
    let bvh = Bvh::<Triangle, Watertight>::build(&tris, BuildParams::default()).unwrap();
    let ray = Ray::new(
        Vec3::new(-2.0, 0.5, 0.5),
        Vec3::new(1.0, 0.01, 0.02),
        0.0,
        f32::INFINITY,
    );
    let invalid = Ray::new(ray.origin, ray.dir, 1.0, 0.0);
    for (valid, want) in [(16, 1.0), (8, 0.5)] {
        let rays: Vec<Ray> = (0..16)
            .map(|i| if i < valid { ray } else { invalid })
            .collect();
        let soa = RaySoA::new(&rays, None);
        let stream = RayStream::new(&rays, &soa);
        let mut hits = vec![None; rays.len()];
        let mut c = PacketCounters::default();
        bvh.trace_packets_counted::<f32x16, SignOrdered, 1>(
            &stream,
            &mut hits,
            None,
            PacketOptions::default(),
            &mut c,
        );
        assert!(hits[0].is_some(), "the ray crosses the soup");
        assert!(c.box_tests > 0 && c.prim_tests > 0);
        assert_eq!(c.box_utilization(16), want, "{valid} valid lanes");
        assert!(c.box_hit_share(16) < want, "some boxes are missed");
        assert_eq!(c.prim_utilization(16), want, "{valid} valid lanes");
    }
}

/// Packed leaves (ray compaction at the leaf) change no hit, bit for bit, on
/// the same tree, leave the traversal alone (the same box tests), and fill
/// the primitive tests' lanes: fewer tests, a higher share of live lanes.
#[test]
fn packed_leaves_change_no_hit_and_fill_lanes() {
    use volley::bvh::{Bvh, PacketCounters};
    use wide::f32x16;
    for scene_name in ["flake", "stadium"] {
        let scene = scene::load_scene(scene_name).unwrap();
        let tris = scene.triangles().unwrap();
        let (w, h) = (160u32, 96u32);
        let rays = scene.camera.basis(w, h).rays();
        let soa = RaySoA::new(&rays, Some(w as usize));
        let stream = RayStream::new(&rays, &soa);
        let params = BuildParams::default().for_packed_leaves();
        let bvh = Bvh::<Triangle, Watertight>::build(tris, params).unwrap();
        let run = |packed_leaves: bool| {
            let mut hits = vec![None; rays.len()];
            let mut c = PacketCounters::default();
            let opts = PacketOptions {
                hybrid_threshold: 0,
                packed_leaves,
            };
            bvh.trace_packets_counted::<f32x16, SignOrdered, 16>(
                &stream,
                &mut hits,
                Some(w as usize),
                opts,
                &mut c,
            );
            (hits, c)
        };
        let (plain, c_plain) = run(false);
        let (packed, c_packed) = run(true);
        assert_same(scene_name, &rays, &plain, &packed);
        assert_eq!(plain, packed, "{scene_name}: bit-identical hits");
        assert_eq!(c_plain.box_tests, c_packed.box_tests, "{scene_name}");
        assert!(c_packed.prim_tests < c_plain.prim_tests, "{scene_name}");
        assert!(
            c_packed.prim_utilization(16) > c_plain.prim_utilization(16),
            "{scene_name}: {} vs {}",
            c_packed.prim_utilization(16),
            c_plain.prim_utilization(16)
        );
        // And the named accelerator is the same kernel on the same tree.
        let a = build_accelerator(
            "bvh2-sah-sign-packet256x16p-wt",
            &scene,
            BuildParams::default(),
        )
        .unwrap();
        assert_eq!(a.name(), "bvh2-sah-sign-packet256x16p-wt");
        let mut named = vec![None; rays.len()];
        a.trace_stream(&stream, Some(w as usize), &mut named);
        assert_eq!(named, packed, "{scene_name}: the named accelerator");
    }
}

/// Tracing a camera's rays made in registers (`trace_camera`) gives the hits
/// of tracing the camera's materialized rays, bit for bit, for every packet
/// shape, for the scalar BVH (which makes them a band at a time), for a
/// sphere scene, on ragged image sizes, from a row offset and over a pool.
#[test]
fn camera_rays_made_in_registers_trace_as_the_stored_rays() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    for scene_name in ["flake", "flake-spheres"] {
        let scene = scene::load_scene(scene_name).unwrap();
        let test = scene.kind().default_test();
        let mut names: Vec<String> = packet_specs(scene.kind())
            .into_iter()
            .filter(|b| b.order == Order::Sign)
            .map(|b| AccelSpec::Bvh(b).to_string())
            .collect();
        names.push(format!("bvh2-sah-sign-scalar-{test}"));
        for name in names {
            let a = build_accelerator(&name, &scene, BuildParams::default()).unwrap();
            for (w, h) in [(37u32, 23u32), (64, 48)] {
                let basis = scene.camera.basis(w, h);
                let rays = basis.rays();
                let mut expected = vec![None; rays.len()];
                a.trace_image(&rays, w as usize, &mut expected);
                let mut made = vec![None; rays.len()];
                a.trace_camera(&basis, 0, &mut made);
                assert_same(&format!("{name} {w}x{h} camera"), &rays, &expected, &made);
                // Rows 5.. alone.
                let skip = 5 * w as usize;
                let mut tail = vec![None; rays.len() - skip];
                a.trace_camera(&basis, 5, &mut tail);
                assert_same(
                    &format!("{name} {w}x{h} camera from row 5"),
                    &rays[skip..],
                    &expected[skip..],
                    &tail,
                );
                let mut parallel = vec![None; rays.len()];
                pool.install(|| a.trace_camera_parallel(&basis, &mut parallel));
                assert_same(
                    &format!("{name} {w}x{h} camera, 2 threads"),
                    &rays,
                    &expected,
                    &parallel,
                );
            }
        }
    }
}
