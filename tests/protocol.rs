//! The protocol implementation against the independent test vectors in
//! `../shared/bench/vectors` (or `$VOLLEY_VECTORS`): primary rays within a
//! few ulps, bounce rays within 1e-5 relative where the seeding hit agrees.

use std::path::PathBuf;
use volley::geometry::Triangle;
use volley::protocol::{self, RaySet};
use volley::ray::Ray;
use volley::reference::Reference;
use volley::scene;

fn vectors_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("VOLLEY_VECTORS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/bench/vectors"));
    dir.is_dir().then_some(dir)
}

fn ulps(a: f32, b: f32) -> u32 {
    if a == b {
        return 0;
    }
    let (ia, ib) = (a.to_bits() as i32, b.to_bits() as i32);
    if (ia < 0) != (ib < 0) {
        return ia.unsigned_abs().saturating_add(ib.unsigned_abs());
    }
    ia.abs_diff(ib)
}

fn rel(a: f32, b: f32) -> f32 {
    (a - b).abs() / a.abs().max(b.abs()).max(1.0)
}

/// First `n` bounce rays of a scene, computing reference hits only as far as needed.
fn first_bounces(scene: &scene::Scene, primary: &[Ray], n: usize) -> Vec<Ray> {
    let tris: &[Triangle] = scene.triangles().unwrap();
    let reference = Reference::new(tris);
    let mut out = Vec::new();
    for chunk in primary.chunks(4096).enumerate() {
        let (c, rays) = chunk;
        let refs: Vec<_> = rays.iter().map(|r| reference.closest_hit(r)).collect();
        let diag = scene.bounds().diagonal();
        for (k, (r, h)) in rays.iter().zip(&refs).enumerate() {
            if let Some(h) = h {
                let i = (c * 4096 + k) as u32;
                out.push(protocol::bounce_ray(
                    r,
                    i,
                    h.t as f32,
                    &tris[h.prim as usize],
                    diag,
                ));
                if out.len() == n {
                    return out;
                }
            }
        }
    }
    out
}

#[test]
fn rays_match_the_test_vectors() {
    let Some(dir) = vectors_dir() else {
        eprintln!("skipped: protocol test vectors not found (set VOLLEY_VECTORS)");
        return;
    };
    let mut checked = 0;
    for name in ["bunny", "kitchen", "cornell", "teapot", "ogre"] {
        let scene = match scene::load_scene(name) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("skipped {name}: {e}");
                continue;
            }
        };
        let primary = protocol::primary_rays(&scene);
        for set in RaySet::ALL {
            let path = dir.join(format!("{name}-{}-first4096.rays", set.name()));
            let expected = protocol::read_rays(&path).unwrap();
            let ours: Vec<Ray> = match set {
                RaySet::Primary => primary[..expected.len()].to_vec(),
                RaySet::Bounce => first_bounces(&scene, &primary, expected.len()),
                RaySet::Refract => unreachable!("not a protocol ray set"),
            };
            assert_eq!(ours.len(), expected.len(), "{name} {}", set.name());
            let mut differing = 0;
            for (i, (a, b)) in ours.iter().zip(&expected).enumerate() {
                match set {
                    RaySet::Primary => {
                        for k in 0..3 {
                            assert!(
                                ulps(a.origin[k], b.origin[k]) <= 4,
                                "{name} primary {i} origin"
                            );
                            assert!(
                                ulps(a.dir[k], b.dir[k]) <= 4 || (a.dir[k] - b.dir[k]).abs() < 1e-7,
                                "{name} primary {i} dir {:?} vs {:?}",
                                a.dir,
                                b.dir
                            );
                        }
                        assert_eq!((a.tmin, a.tmax), (b.tmin, b.tmax));
                    }
                    RaySet::Bounce | RaySet::Refract => {
                        let close = (0..3).all(|k| {
                            rel(a.origin[k], b.origin[k]) <= 1e-5
                                && (a.dir[k] - b.dir[k]).abs() <= 1e-5
                        });
                        if !close {
                            differing += 1;
                        }
                    }
                }
            }
            // The vectors were seeded by an f32 tracer: a rare seeding tie on
            // a shared edge may differ entirely (the vectors' README).
            assert!(
                differing as f64 <= 0.001 * expected.len() as f64,
                "{name} {}: {differing} of {} rays differ",
                set.name(),
                expected.len()
            );
            eprintln!(
                "{name} {}: {} rays, {differing} differ",
                set.name(),
                expected.len()
            );
            checked += 1;
        }
    }
    eprintln!("checked {checked} ray sets");
}
