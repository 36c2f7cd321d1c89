//! The SoA layout, the gathered lanes and the packet schedule.

use super::*;
use glam::Vec3;

#[test]
fn camera_lanes_are_the_camera_rays_bit_for_bit() {
    use crate::scene::Camera;
    use wide::{f32x4, f32x8, f32x16};
    let cam = Camera::new(Vec3::new(0.3, 1.7, -4.0), Vec3::new(-0.2, 0.9, 1.0), 61.0);
    let basis = cam.basis(37, 23);
    let bits = |v: Vec3| v.to_array().map(f32::to_bits);
    fn check<K: Lanes>(basis: &CameraBasis, first_row: u32, bits: impl Fn(Vec3) -> [u32; 3]) {
        let rows = basis.height - first_row;
        let ids: Vec<(u32, u32)> = (0..basis.width * rows)
            .map(|i| (i % basis.width, i / basis.width))
            .collect();
        for lane_ids in ids.chunks(K::LANES) {
            let c = RayChunk::<K>::primary(basis, first_row, lane_ids);
            assert_eq!(c.valid.bits().count_ones() as usize, lane_ids.len());
            for (k, &(x, y)) in lane_ids.iter().enumerate() {
                let (i, r) = ((x, y), basis.ray(x, first_row + y));
                let lane = |v: &V3<K>| Vec3::new(v.x.lane(k), v.y.lane(k), v.z.lane(k));
                assert_eq!(bits(lane(&c.origin)), bits(r.origin), "ray {i:?}");
                assert_eq!(bits(lane(&c.dir)), bits(r.dir), "ray {i:?}");
                assert_eq!(bits(lane(&c.inv_dir)), bits(r.inv_dir), "ray {i:?}");
                assert_eq!((c.tmin.lane(k), c.tmax.lane(k)), (r.tmin, r.tmax));
            }
        }
    }
    for first_row in [0, 7] {
        check::<f32>(&basis, first_row, bits);
        check::<f32x4>(&basis, first_row, bits);
        check::<f32x8>(&basis, first_row, bits);
        check::<f32x16>(&basis, first_row, bits);
    }
}

#[test]
fn gathered_lanes_are_the_soa_lanes_bit_for_bit() {
    use wide::f32x16;
    // Valid rays, and invalid ones of every kind, which both forms pad.
    let mut rays: Vec<Ray> = (0..61)
        .map(|i| {
            let f = i as f32;
            Ray::new(
                Vec3::new(f, -f * 0.5, 2.0),
                Vec3::new(1.0 - f * 0.03, -0.0, f * 0.1 - 2.0),
                f * 0.01,
                100.0 + f,
            )
        })
        .collect();
    rays[3].origin.x = f32::NAN;
    rays[8].dir = Vec3::ZERO;
    rays[9].dir.y = f32::INFINITY;
    rays[15].tmin = 5.0;
    rays[15].tmax = 1.0;
    rays[20].tmax = f32::NAN;
    rays[33].tmax = -1.0;
    rays[40].origin.z = f32::NEG_INFINITY;
    let soa = RaySoA::new(&rays, None);
    let stream = RayStream::new(&rays, &soa);
    let held = RayStream::of_rays(&rays);
    let ids: Vec<u32> = (0..rays.len() as u32).collect();
    for lane_ids in ids.chunks(16) {
        let a = RayChunk::<f32x16>::load(&stream, lane_ids);
        let b = RayChunk::<f32x16>::load(&held, lane_ids);
        assert_eq!(a.valid.bits(), b.valid.bits(), "{lane_ids:?}");
        let cols = |c: &RayChunk<f32x16>| {
            [
                c.origin.x, c.origin.y, c.origin.z, c.dir.x, c.dir.y, c.dir.z, c.tmin, c.tmax,
            ]
            .map(|v| v.to_array().map(f32::to_bits))
        };
        assert_eq!(cols(&a), cols(&b), "{lane_ids:?}");
    }
}

#[test]
fn image_layout_is_a_bijection_and_packets_follow_it() {
    for (w, h) in [(1, 1), (3, 5), (16, 16), (17, 33), (100, 37), (64, 48)] {
        let n = w * h;
        let mut seen = vec![false; n];
        for i in 0..n {
            let p = band_position(i, w, h);
            assert!(p < n && !seen[p], "{w}x{h}: pixel {i} at {p}");
            seen[p] = true;
        }
        // Directions in every octant, so octant packets span the layout.
        let sign = |k: usize| if k.is_multiple_of(2) { 1.0 } else { -1.0 };
        let rays: Vec<Ray> = (0..n)
            .map(|i| {
                Ray::new(
                    Vec3::ZERO,
                    Vec3::new(sign(i), sign(i / 3), sign(i / 7)),
                    0.0,
                    1.0,
                )
            })
            .collect();
        let laid_out = RaySoA::new(&rays, Some(w));
        let plain = RaySoA::new(&rays, None);
        // Tiles over the image layout, tiles over a plain stream, and
        // octant groups over the image layout.
        let cases = [(&laid_out, Some(w)), (&plain, Some(w)), (&laid_out, None)];
        for ((soa, tiles), size) in cases
            .into_iter()
            .flat_map(|c| [1, 2, 4, 8, 16, 64, 256, 7, 32].map(|s| (c, s)))
        {
            let stream = RayStream::new(&rays, soa);
            let mut count = 0;
            let mut traced = vec![false; n];
            for_each_packet(&stream, size, tiles, |ids, positions| {
                assert!(!ids.is_empty() && ids.len() <= size);
                for &i in ids {
                    assert!(!traced[i as usize], "{w}x{h} size {size}: ray {i} twice");
                    traced[i as usize] = true;
                }
                let pos: Vec<u32> = ids
                    .iter()
                    .map(|&i| stream.position(i as usize) as u32)
                    .collect();
                assert_eq!(positions, pos, "{w}x{h} size {size} tiles {tiles:?}");
                assert!(
                    pos.windows(2).all(|p| p[0] < p[1]),
                    "{w}x{h} size {size}: {pos:?}"
                );
                count += ids.len();
            });
            assert_eq!(count, n);
        }
        let soa = RaySoA::new(&rays, Some(w));
        let stream = RayStream::new(&rays, &soa);
        for i in 0..n {
            assert_eq!(stream.position(i), band_position(i, w, h), "{w}x{h}: {i}");
        }
    }
}
