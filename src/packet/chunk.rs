//! One register of rays in SoA form with their running closest hits.

use super::*;

/// `K::LANES` rays in SoA form, with their running closest hits.
#[derive(Clone, Copy, Debug)]
pub struct RayChunk<K: Lanes> {
    pub origin: V3<K>,
    pub dir: V3<K>,
    pub inv_dir: V3<K>,
    pub tmin: K,
    /// Shrinks to the closest hit found so far.
    pub tmax: K,
    /// Lanes holding a valid ray.
    pub valid: K::Mask,
    /// Sign bit of `inv_dir` per axis.
    pub neg: [K::Mask; 3],
    /// Closest primitive so far ([`NO_HIT`]: none).
    pub prim: K::Ids,
    /// Its position in the accelerator's primitive order.
    pub slot: K::Ids,
    pub u: K,
    pub v: K,
}

impl<K: Lanes> RayChunk<K> {
    /// A chunk of the rays at `positions` in a stream's SoA columns (at most
    /// `K::LANES`; missing lanes are padding). The positions must strictly
    /// increase, as [`for_each_packet`] makes them. A contiguous run loads
    /// with one vector load per column; others are gathered lane by lane.
    #[inline(always)]
    pub fn load(stream: &RayStream, positions: &[u32]) -> Self {
        debug_assert!(positions.len() <= K::LANES && K::LANES <= MAX_LANES);
        debug_assert!(!stream.has_soa() || positions.is_sorted_by(|a, b| a < b));
        let n = positions.len();
        let first = positions.first().map_or(0, |&p| p as usize);
        // Strictly increasing positions with equal end points are one
        // contiguous run.
        let contiguous = n == K::LANES && positions[n - 1] as usize == first + n - 1;
        let col: [K; 8] = if !stream.has_soa() {
            gather_rays(stream.rays, positions)
        } else if contiguous {
            std::array::from_fn(|c| K::load(&stream.cols[c][first..first + n]))
        } else {
            let mut buf = [[0.0f32; MAX_LANES]; 8];
            for (c, row) in buf.iter_mut().enumerate() {
                row.fill(PAD[c]);
            }
            for (k, &p) in positions.iter().enumerate() {
                for (c, row) in buf.iter_mut().enumerate() {
                    row[k] = stream.cols[c][p as usize];
                }
            }
            std::array::from_fn(|c| K::load(&buf[c]))
        };
        Self::from_columns(col)
    }

    /// The primary rays of `camera` through the pixels `(x, y)` (at most
    /// `K::LANES`; missing lanes are padding) of the rows from `first_row`
    /// on (`y` counted from `first_row`), made in registers: the arithmetic
    /// of [`CameraBasis::ray`], lane by lane in the same order, so each lane
    /// is that ray bit for bit.
    #[inline(always)]
    pub fn primary(camera: &CameraBasis, first_row: u32, pixels: &[(u32, u32)]) -> Self {
        debug_assert!(pixels.len() <= K::LANES && K::LANES <= MAX_LANES);
        let ids = pixels;
        let xs = K::from_fn(|k| ids.get(k).map_or(0.0, |&(x, _)| x as f32));
        let ys = K::from_fn(|k| ids.get(k).map_or(0.0, |&(_, y)| (first_row + y) as f32));
        let (w, h) = (camera.width as f32, camera.height as f32);
        let (sw, sh, half) = (K::splat(w), K::splat(h), K::splat(0.5));
        let (one, two) = (K::splat(1.0), K::splat(2.0));
        let u = ((xs + half) / sw * two - one) * K::splat(camera.h) * K::splat(w / h);
        let v = (one - (ys + half) / sh * two) * K::splat(camera.h);
        let axis = |f: f32, r: f32, up: f32| K::splat(f) + u * K::splat(r) + v * K::splat(up);
        let (f, r, up) = (camera.forward, camera.right, camera.up_cam);
        let d = [
            axis(f.x, r.x, up.x),
            axis(f.y, r.y, up.y),
            axis(f.z, r.z, up.z),
        ];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let e = camera.eye;
        let valid = K::mask_from_bits(((1u64 << ids.len()) - 1) as u32);
        let col = [
            K::splat(e.x),
            K::splat(e.y),
            K::splat(e.z),
            d[0] / len,
            d[1] / len,
            d[2] / len,
            K::select(valid, K::splat(0.0), K::splat(PAD[6])),
            K::select(valid, K::splat(f32::INFINITY), K::splat(PAD[7])),
        ];
        Self::from_columns(col)
    }

    /// A chunk of rays from their SoA columns (origin, direction, `tmin`,
    /// `tmax`; invalid lanes already padding), with their per-ray constants
    /// and no hit yet.
    #[inline(always)]
    pub(crate) fn from_columns(col: [K; 8]) -> Self {
        // A valid ray has `tmin <= tmax` (`Ray::validate`); invalid rays and
        // padding hold the empty interval `+inf > -inf`.
        let valid = col[6].le(col[7]);
        let dir = V3::new(col[3], col[4], col[5]);
        // The same IEEE division as `Ray::new`'s `recip`: bit-identical.
        let one = K::splat(1.0);
        let inv_dir = V3::new(one / dir.x, one / dir.y, one / dir.z);
        RayChunk {
            origin: V3::new(col[0], col[1], col[2]),
            dir,
            inv_dir,
            tmin: col[6],
            tmax: col[7],
            valid,
            neg: [
                inv_dir.x.sign_negative(),
                inv_dir.y.sign_negative(),
                inv_dir.z.sign_negative(),
            ],
            prim: K::ids_splat(NO_HIT),
            slot: K::ids_splat(u32::MAX),
            u: K::splat(0.0),
            v: K::splat(0.0),
        }
    }
}
