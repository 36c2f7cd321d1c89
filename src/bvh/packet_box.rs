//! What the BVH's packets test a node's box with: the box's planes
//! broadcast to lanes ([`BoxPlanes`]), the lanes' slab test
//! ([`RayChunk::box_mask`]), and the whole-packet data of the packet tests
//! ([`PacketInfo`]): whether all valid lanes agree on each axis's direction
//! sign, the order sign per axis, and interval bounds of origins and
//! reciprocal directions for the interval arithmetic rejection of Wald,
//! Boulos and Shirley 2007 ("Ray tracing deformable scenes using dynamic
//! bounding volume hierarchies", ACM TOG).

use crate::packet::RayChunk;
use crate::simd::{Lanes, Mask};

impl<K: Lanes> RayChunk<K> {
    /// The lanes whose `[tmin, tmax]` overlaps the box of `planes`: the
    /// Williams et al. slab test per lane, planes chosen by each lane's sign
    /// bits (or once per box, in [`BoxPlanes::new`], when the packet's lanes
    /// share their signs), far distance padded by `1 + 2γ(3)` (Ize 2013)
    /// exactly as the scalar test.
    ///
    /// `finite_inv` (no lane has a zero direction component, so no plane
    /// distance can be `0 · ∞ = NaN`) selects the one-instruction min/max;
    /// with no NaN about, both give the same values.
    #[inline(always)]
    pub fn box_mask(&self, planes: &BoxPlanes<K>, finite_inv: bool) -> K::Mask {
        self.box_entry(planes, finite_inv).1
    }

    /// [`RayChunk::box_mask`] with each lane's entry distance, the `near`
    /// of the scalar test (the wide packets cull a stacked child by it, as
    /// the one-ray walk does).
    #[inline(always)]
    pub fn box_entry(&self, planes: &BoxPlanes<K>, finite_inv: bool) -> (K, K::Mask) {
        let slab = |a: usize| -> (K, K) {
            let (lo, hi) = (planes.near[a], planes.far[a]);
            if planes.ordered {
                (lo, hi)
            } else {
                (
                    K::select(self.neg[a], hi, lo),
                    K::select(self.neg[a], lo, hi),
                )
            }
        };
        let o = &self.origin;
        let inv = &self.inv_dir;
        let (x0, x1) = slab(0);
        let (y0, y1) = slab(1);
        let (z0, z1) = slab(2);
        let tx0 = (x0 - o.x) * inv.x;
        let tx1 = (x1 - o.x) * inv.x;
        let ty0 = (y0 - o.y) * inv.y;
        let ty1 = (y1 - o.y) * inv.y;
        let tz0 = (z0 - o.z) * inv.z;
        let tz1 = (z1 - o.z) * inv.z;
        let scale = K::splat(crate::aabb::FAR_SCALE);
        if finite_inv {
            let near = tx0.fast_max(ty0).fast_max(tz0).fast_max(self.tmin);
            let far = tx1.fast_min(ty1).fast_min(tz1).fast_min(self.tmax) * scale;
            return (near, near.le(far));
        }
        // Same operand order as the scalar test: NaN plane distances drop out.
        let near = K::splat(f32::NEG_INFINITY).max(tx0).max(ty0).max(tz0);
        let far = K::splat(f32::INFINITY).min(tx1).min(ty1).min(tz1);
        let t0 = near.max(self.tmin);
        let t1 = far.min(self.tmax) * scale;
        (t0, t0.le(t1))
    }
}

/// A box's slab planes broadcast to lanes, made once per node and shared by
/// every chunk tested against it. When the packet's lanes share their
/// direction signs the near and far plane of each axis are chosen here, as
/// the Williams et al. test does with the ray's sign bits; otherwise each
/// chunk picks them per lane.
#[derive(Clone, Copy, Debug)]
pub struct BoxPlanes<K> {
    /// Per axis: the near and far plane (`ordered`), else `min` and `max`.
    near: [K; 3],
    far: [K; 3],
    ordered: bool,
}

impl<K: Lanes> BoxPlanes<K> {
    /// The planes of the box `min`–`max`; `uniform_neg`: the packet's shared
    /// direction signs ([`PacketInfo::uniform_neg`]).
    #[inline(always)]
    pub fn new(min: [f32; 3], max: [f32; 3], uniform_neg: Option<[bool; 3]>) -> Self {
        match uniform_neg {
            Some(neg) => {
                let pick =
                    |a: usize, near: bool| K::splat(if neg[a] == near { max[a] } else { min[a] });
                BoxPlanes {
                    near: std::array::from_fn(|a| pick(a, true)),
                    far: std::array::from_fn(|a| pick(a, false)),
                    ordered: true,
                }
            }
            None => BoxPlanes {
                near: min.map(K::splat),
                far: max.map(K::splat),
                ordered: false,
            },
        }
    }
}

/// Whole-packet data for the packet tests.
#[derive(Clone, Copy, Debug)]
pub struct PacketInfo {
    /// `Some(signs)` when all valid lanes agree on all three direction signs.
    pub uniform_neg: Option<[bool; 3]>,
    /// The sign used to order children per axis: the shared sign when the
    /// lanes agree; otherwise the sign of the sum of the lanes' direction
    /// components on that axis (the majority by magnitude).
    pub order_neg: [bool; 3],
    /// Interval bounds for the whole-packet rejection, per axis; used only on
    /// the axes of `ia_axis`, where the reciprocal directions are all finite
    /// and of one sign.
    pub origin_lo: [f32; 3],
    pub origin_hi: [f32; 3],
    pub inv_lo: [f32; 3],
    pub inv_hi: [f32; 3],
    pub ia_axis: [bool; 3],
    /// Smallest tmin and largest initial tmax over valid lanes.
    pub tmin_lo: f32,
    pub tmax_hi: f32,
    /// Number of valid rays.
    pub valid: usize,
    /// Every valid lane's reciprocal direction is finite (no zero direction
    /// component), so box tests cannot meet `0 · ∞` and may use the
    /// NaN-oblivious min/max.
    pub finite_inv: bool,
}

impl PacketInfo {
    pub fn of<K: Lanes>(chunks: &[RayChunk<K>]) -> Self {
        let inf = K::splat(f32::INFINITY);
        let ninf = K::splat(f32::NEG_INFINITY);
        let zero = K::splat(0.0);
        let mut lo = [inf; 3];
        let mut hi = [ninf; 3];
        let mut ilo = [inf; 3];
        let mut ihi = [ninf; 3];
        // Per axis, lane by lane over the chunks: some valid lane negative,
        // every valid lane negative, every valid reciprocal finite. Kept as
        // masks and read once at the end.
        let mut some_neg = [K::mask_splat(false); 3];
        let mut all_neg = [K::mask_splat(true); 3];
        let mut finite = [K::mask_splat(true); 3];
        let mut tmin_lo = inf;
        let mut tmax_hi = ninf;
        let mut valid = 0u32;
        for c in chunks {
            let m = c.valid;
            valid += m.bits().count_ones();
            let o = [c.origin.x, c.origin.y, c.origin.z];
            let inv = [c.inv_dir.x, c.inv_dir.y, c.inv_dir.z];
            if (!m).none() {
                // Every lane valid (a whole tile's chunk): the same values
                // without the selects.
                for a in 0..3 {
                    lo[a] = lo[a].min(o[a]);
                    hi[a] = hi[a].max(o[a]);
                    ilo[a] = ilo[a].min(inv[a]);
                    ihi[a] = ihi[a].max(inv[a]);
                    some_neg[a] = some_neg[a] | c.neg[a];
                    all_neg[a] = all_neg[a] & c.neg[a];
                    finite[a] = finite[a] & inv[a].abs().lt(inf);
                }
                tmin_lo = tmin_lo.min(c.tmin);
                tmax_hi = tmax_hi.max(c.tmax);
                continue;
            }
            for a in 0..3 {
                lo[a] = lo[a].min(K::select(m, o[a], inf));
                hi[a] = hi[a].max(K::select(m, o[a], ninf));
                ilo[a] = ilo[a].min(K::select(m, inv[a], inf));
                ihi[a] = ihi[a].max(K::select(m, inv[a], ninf));
                some_neg[a] = some_neg[a] | (c.neg[a] & m);
                all_neg[a] = all_neg[a] & (c.neg[a] | !m);
                finite[a] = finite[a] & (inv[a].abs().lt(inf) | !m);
            }
            tmin_lo = tmin_lo.min(K::select(m, c.tmin, inf));
            tmax_hi = tmax_hi.max(K::select(m, c.tmax, ninf));
        }
        let valid = valid as usize;
        let every = |m: K::Mask| (!m).none();
        let agree = |a: usize| some_neg[a].none() || every(all_neg[a]);
        let finite = finite.map(every);
        let uniform_neg =
            (valid > 0 && (0..3).all(agree)).then(|| std::array::from_fn(|a| some_neg[a].any()));
        // Only where the lanes disagree: the sign of the summed directions.
        let summed_negative = |a: usize| {
            let sum = chunks.iter().fold(zero, |sum, c| {
                sum + K::select(c.valid, [c.dir.x, c.dir.y, c.dir.z][a], zero)
            });
            sum.reduce_add() < 0.0
        };
        let order_neg = std::array::from_fn(|a| {
            if agree(a) {
                some_neg[a].any()
            } else {
                summed_negative(a)
            }
        });
        PacketInfo {
            uniform_neg,
            order_neg,
            origin_lo: lo.map(K::reduce_min),
            origin_hi: hi.map(K::reduce_max),
            inv_lo: ilo.map(K::reduce_min),
            inv_hi: ihi.map(K::reduce_max),
            ia_axis: std::array::from_fn(|a| finite[a] && agree(a) && valid > 0),
            tmin_lo: tmin_lo.reduce_min(),
            tmax_hi: tmax_hi.reduce_max(),
            valid,
            finite_inv: finite.iter().all(|&f| f),
        }
    }

    /// Interval-arithmetic rejection: `true` only when no ray of the packet
    /// can hit the box. Each axis's entry and exit distance is bounded below
    /// and above by the four corner products of the origin and reciprocal
    /// intervals; the bounds are widened by 1e-6 relative (far more than the
    /// f32 rounding of one subtraction and one multiplication), so the test
    /// never rejects a box that a ray hits.
    #[inline]
    pub fn rejects(&self, min: [f32; 3], max: [f32; 3]) -> bool {
        if self.valid == 0 {
            return true;
        }
        let mut near_lo = self.tmin_lo;
        let mut far_hi = self.tmax_hi;
        for a in 0..3 {
            if !self.ia_axis[a] {
                continue;
            }
            // Entry plane: min for positive directions, max for negative.
            let neg = self.inv_lo[a] < 0.0;
            let (pe, px) = if neg {
                (max[a], min[a])
            } else {
                (min[a], max[a])
            };
            let bounds = |plane: f32| {
                let (d0, d1) = (plane - self.origin_hi[a], plane - self.origin_lo[a]);
                let c = [
                    d0 * self.inv_lo[a],
                    d0 * self.inv_hi[a],
                    d1 * self.inv_lo[a],
                    d1 * self.inv_hi[a],
                ];
                (
                    c.iter().copied().fold(f32::INFINITY, f32::min),
                    c.iter().copied().fold(f32::NEG_INFINITY, f32::max),
                )
            };
            let (enter_lo, _) = bounds(pe);
            let (_, exit_hi) = bounds(px);
            near_lo = near_lo.max(enter_lo - 1e-6 * enter_lo.abs());
            far_hi = far_hi.min(exit_hi + 1e-6 * exit_hi.abs());
        }
        near_lo > far_hi
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packet::{RaySoA, RayStream};
    use crate::ray::Ray;
    use glam::Vec3;

    /// `PacketInfo::of` as it was first written (per-chunk popcounts and an
    /// unconditional direction sum): the oracle for the mask form.
    fn reference_info<K: Lanes>(chunks: &[RayChunk<K>]) -> PacketInfo {
        let inf = K::splat(f32::INFINITY);
        let ninf = K::splat(f32::NEG_INFINITY);
        let zero = K::splat(0.0);
        let mut lo = [inf; 3];
        let mut hi = [ninf; 3];
        let mut ilo = [inf; 3];
        let mut ihi = [ninf; 3];
        let mut sum = [zero; 3];
        let mut negs = [0u32; 3];
        let mut finite = [true; 3];
        let mut tmin_lo = inf;
        let mut tmax_hi = ninf;
        let mut valid = 0u32;
        for c in chunks {
            let m = c.valid;
            valid += m.bits().count_ones();
            let o = [c.origin.x, c.origin.y, c.origin.z];
            let d = [c.dir.x, c.dir.y, c.dir.z];
            let inv = [c.inv_dir.x, c.inv_dir.y, c.inv_dir.z];
            for a in 0..3 {
                lo[a] = lo[a].min(K::select(m, o[a], inf));
                hi[a] = hi[a].max(K::select(m, o[a], ninf));
                ilo[a] = ilo[a].min(K::select(m, inv[a], inf));
                ihi[a] = ihi[a].max(K::select(m, inv[a], ninf));
                sum[a] = sum[a] + K::select(m, d[a], zero);
                negs[a] += (c.neg[a] & m).bits().count_ones();
                finite[a] &= (inv[a].abs().lt(inf) | !m).bits().count_ones() as usize == K::LANES;
            }
            tmin_lo = tmin_lo.min(K::select(m, c.tmin, inf));
            tmax_hi = tmax_hi.max(K::select(m, c.tmax, ninf));
        }
        let valid = valid as usize;
        let agree = |a: usize| negs[a] == 0 || negs[a] as usize == valid;
        let uniform_neg =
            (valid > 0 && (0..3).all(agree)).then(|| [negs[0] > 0, negs[1] > 0, negs[2] > 0]);
        let order_neg = std::array::from_fn(|a| {
            if agree(a) {
                negs[a] > 0
            } else {
                sum[a].reduce_add() < 0.0
            }
        });
        PacketInfo {
            uniform_neg,
            order_neg,
            origin_lo: lo.map(K::reduce_min),
            origin_hi: hi.map(K::reduce_max),
            inv_lo: ilo.map(K::reduce_min),
            inv_hi: ihi.map(K::reduce_max),
            ia_axis: std::array::from_fn(|a| finite[a] && agree(a) && valid > 0),
            tmin_lo: tmin_lo.reduce_min(),
            tmax_hi: tmax_hi.reduce_max(),
            valid,
            finite_inv: finite.iter().all(|&f| f),
        }
    }

    #[test]
    fn packet_info_matches_the_popcount_form() {
        use wide::{f32x4, f32x8, f32x16};
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        let pick = |choices: &[f32], r: u32| choices[r as usize % choices.len()];
        fn check<K: Lanes>(rays: &[Ray]) {
            let soa = RaySoA::new(rays, None);
            let stream = RayStream::new(rays, &soa);
            let positions: Vec<u32> = (0..rays.len() as u32).collect();
            let chunks: Vec<RayChunk<K>> = positions
                .chunks(K::LANES)
                .map(|p| RayChunk::load(&stream, p))
                .collect();
            assert_eq!(
                format!("{:?}", PacketInfo::of(&chunks)),
                format!("{:?}", reference_info(&chunks)),
                "{} lanes, rays {rays:?}",
                K::LANES
            );
        }
        for trial in 0..400 {
            let n = 1 + next() as usize % 64;
            // Mostly one octant (as packets are grouped), sometimes mixed.
            let mixed = trial % 3 == 0;
            let rays: Vec<Ray> = (0..n)
                .map(|_| {
                    let mut c = || {
                        let r = next();
                        pick(&[0.5, -0.5, 0.0, -0.0, 1e-30, 3.0, -2.0], r)
                    };
                    let o = Vec3::new(c(), c(), c());
                    let mut d = Vec3::new(c(), c(), c());
                    if !mixed {
                        d = d.abs();
                    }
                    let (tmin, tmax) = if next() % 7 == 0 {
                        (1.0, 0.5)
                    } else {
                        (0.0, 10.0)
                    };
                    Ray::new(o, d, tmin, tmax)
                })
                .collect();
            check::<f32x4>(&rays);
            check::<f32x8>(&rays);
            check::<f32x16>(&rays);
        }
    }
}
