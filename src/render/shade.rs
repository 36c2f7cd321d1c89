//! Shaded images of a scene's camera: the geometric normal as colour, or
//! ambient occlusion by cosine-weighted any-hit rays.

use crate::accel::Accelerator;
use crate::ray::{Hit, Ray};
use crate::scene::{Geometry, Scene};
use glam::Vec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// What a pixel shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shade {
    /// The geometric normal, facing the camera, mapped from [-1, 1] to [0, 1].
    Normals,
    /// The share of `samples` cosine-weighted directions around the normal
    /// that leave a fifth of the scene's diagonal unoccluded.
    AmbientOcclusion { samples: u32 },
}

/// An 8-bit RGB image, row-major, and how many of its primary rays hit.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadedImage {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
    pub hits: u64,
}

/// The background colour of pixels whose ray hits nothing.
pub const BACKGROUND: [f32; 3] = [0.1, 0.1, 0.12];

/// Renders the scene's camera at `width` × `height` with `accel`, rows
/// over the current rayon pool; `on_row` is called once per finished row
/// (a progress bar). The image does not depend on the thread count.
pub fn render(
    scene: &Scene,
    accel: &dyn Accelerator,
    (width, height): (u32, u32),
    shade: Shade,
    on_row: impl Fn() + Sync,
) -> ShadedImage {
    let basis = scene.camera.basis(width, height);
    let diag = scene.bounds().diagonal().max(f32::MIN_POSITIVE);
    let hits = AtomicU64::new(0);
    let rows: Vec<Vec<u8>> = (0..height)
        .into_par_iter()
        .map(|y| {
            let mut row = Vec::with_capacity(width as usize * 3);
            for x in 0..width {
                let ray = basis.ray(x, y);
                let rgb = match accel.closest_hit(&ray) {
                    None => BACKGROUND,
                    Some(h) => {
                        hits.fetch_add(1, Ordering::Relaxed);
                        let p = ray.at(h.t);
                        let mut n = normal_at(scene, &h, p);
                        if n.dot(ray.dir) > 0.0 {
                            n = -n;
                        }
                        match shade {
                            Shade::Normals => (n * 0.5 + 0.5).to_array(),
                            Shade::AmbientOcclusion { samples } => {
                                let origin = p + n * (1e-4 * diag);
                                let pixel = y * width + x;
                                [ambient_occlusion(accel, origin, n, 0.2 * diag, samples, pixel); 3]
                            }
                        }
                    }
                };
                row.extend(rgb.map(|c| (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8));
            }
            on_row();
            row
        })
        .collect();
    ShadedImage {
        width,
        height,
        rgb: rows.concat(),
        hits: hits.into_inner(),
    }
}

/// Geometric unit normal of a hit's primitive at a point, in the scene's
/// frame (an instanced scene's triangle as its instance places it).
pub fn normal_at(scene: &Scene, hit: &Hit, p: Vec3) -> Vec3 {
    let prim = hit.prim;
    match &scene.geometry {
        Geometry::Triangles(_) => scene
            .world_triangle(hit.instance, prim)
            .map_or(Vec3::ZERO, |t| t.normal().normalize_or_zero()),
        Geometry::Spheres(s) => {
            let s = &s[prim as usize];
            ((p - s.center) / s.radius).normalize_or_zero()
        }
    }
}

/// A small integer hash (PCG RXS-M-XS) for sample directions.
fn hash(v: u32) -> u32 {
    let s = v.wrapping_mul(747796405).wrapping_add(2891336453);
    let w = ((s >> ((s >> 28) + 4)) ^ s).wrapping_mul(277803737);
    (w >> 22) ^ w
}

/// Share of `samples` cosine-weighted directions around the unit normal
/// `n` that reach `radius` from `origin` unoccluded; `pixel` seeds the
/// directions, so an image is the same on any thread count.
pub fn ambient_occlusion(
    accel: &dyn Accelerator,
    origin: Vec3,
    n: Vec3,
    radius: f32,
    samples: u32,
    pixel: u32,
) -> f32 {
    let samples = samples.max(1);
    // Orthonormal basis (Duff et al. 2017).
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    let t = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
    let bi = Vec3::new(b, sign + n.y * n.y * a, -n.y);
    let mut open = 0;
    for s in 0..samples {
        let k = pixel.wrapping_mul(samples).wrapping_add(s);
        let u1 = (hash(2 * k) >> 8) as f32 * (1.0 / 16777216.0);
        let u2 = (hash(2 * k + 1) >> 8) as f32 * (1.0 / 16777216.0);
        let r = u1.sqrt();
        let phi = std::f32::consts::TAU * u2;
        let d = t * (r * phi.cos()) + bi * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt();
        if !accel.any_hit(&Ray::new(origin, d, 0.0, radius)) {
            open += 1;
        }
    }
    open as f32 / samples as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::build_accelerator;
    use crate::bvh::BuildParams;
    use crate::geometry::Triangle;
    use crate::scene::Camera;

    /// A quad in the plane z = 0 facing a camera on -z, and optionally a
    /// second quad just above it (a lid at z = -0.01).
    fn quads(lid: bool) -> Scene {
        let quad = |z: f32, s: f32| {
            let (a, b, c, d) = (
                Vec3::new(-s, -s, z),
                Vec3::new(s, -s, z),
                Vec3::new(s, s, z),
                Vec3::new(-s, s, z),
            );
            [Triangle::new(a, b, c), Triangle::new(a, c, d)]
        };
        let mut tris = quad(0.0, 1.0).to_vec();
        if lid {
            tris.extend(quad(-0.01, 100.0));
        }
        Scene {
            name: "quads".into(),
            geometry: Geometry::Triangles(tris),
            camera: Camera::new(Vec3::new(0.0, 0.0, -3.0), Vec3::ZERO, 40.0),
            objects: Vec::new(),
            instances: Vec::new(),
        }
    }

    #[test]
    fn normals_face_the_camera_and_misses_are_background() {
        let scene = quads(false);
        let accel =
            build_accelerator("bvh2-sah-sign-scalar-wt", &scene, BuildParams::default()).unwrap();
        let img = render(&scene, accel.as_ref(), (33, 21), Shade::Normals, || ());
        assert_eq!(img.rgb.len(), 33 * 21 * 3);
        let px = |x: usize, y: usize| &img.rgb[(y * 33 + x) * 3..][..3];
        // The normal facing the camera is -z: colour (0.5, 0.5, 0).
        assert_eq!(px(16, 10), [128, 128, 0]);
        let bg = BACKGROUND.map(|c| (c * 255.0 + 0.5) as u8);
        assert_eq!(px(0, 0), bg);
        assert!(img.hits > 0 && img.hits < 33 * 21);
    }

    #[test]
    fn an_open_plane_is_unoccluded_and_a_lid_occludes_it() {
        for (lid, expect) in [(false, 255u8), (true, 0)] {
            let scene = quads(lid);
            let name = "bvh2-sah-sign-scalar-wt";
            let accel = build_accelerator(name, &scene, BuildParams::default()).unwrap();
            let shade = Shade::AmbientOcclusion { samples: 8 };
            // Behind the lid the camera sees the lid itself (also a plane
            // under nothing): shade the quad from below instead.
            let n = Vec3::NEG_Z;
            let ao = ambient_occlusion(accel.as_ref(), Vec3::new(0.0, 0.0, -1e-4), n, 1.0, 8, 3);
            assert_eq!((ao * 255.0).round() as u8, expect, "lid {lid}");
            let img = render(&scene, accel.as_ref(), (9, 9), shade, || ());
            assert_eq!(img.rgb.len(), 9 * 9 * 3);
        }
    }
}
