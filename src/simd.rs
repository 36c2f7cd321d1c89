//! One lane trait over `f32` and `wide`'s `f32x4`, `f32x8`, `f32x16`.
//!
//! `wide` has no trait shared across widths, so this module defines the few
//! operations the kernels need. `f32` implements it too: the scalar path is
//! the one-lane case of the same kernel source, so scalar and SIMD results
//! cannot drift apart. Only IEEE-exact lane operations are used (add, sub,
//! mul, div, sqrt, min, max, compare, select; never a fused multiply-add), so
//! a lane computes bit for bit what the scalar code computes.
//!
//! NaN: [`Lanes::max`] and [`Lanes::min`] return `self` when `other` is NaN
//! (and `other` when only `self` is), like `f32::max`; comparisons with NaN
//! are false.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};
use wide::{f32x4, f32x8, f32x16, u32x4, u32x8, u32x16};

/// A lane mask: one bool per lane.
pub trait Mask: Copy + BitAnd<Output = Self> + BitOr<Output = Self> + Not<Output = Self> {
    /// Lane `i` in bit `i`.
    fn bits(self) -> u32;
    #[inline(always)]
    fn any(self) -> bool {
        self.bits() != 0
    }
    #[inline(always)]
    fn none(self) -> bool {
        self.bits() == 0
    }
}

/// `K::LANES` f32 lanes.
pub trait Lanes:
    Copy
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    const LANES: usize;
    type Mask: Mask;
    /// `LANES` u32 lanes (primitive ids).
    type Ids: Copy + Send + Sync;

    fn splat(x: f32) -> Self;
    fn from_fn(f: impl FnMut(usize) -> f32) -> Self;
    fn lane(self, i: usize) -> f32;
    fn set_lane(&mut self, i: usize, v: f32);
    fn min(self, other: Self) -> Self;
    fn max(self, other: Self) -> Self;
    fn abs(self) -> Self;
    fn sqrt(self) -> Self;
    fn lt(self, o: Self) -> Self::Mask;
    fn le(self, o: Self) -> Self::Mask;
    fn gt(self, o: Self) -> Self::Mask;
    fn ge(self, o: Self) -> Self::Mask;
    fn eq(self, o: Self) -> Self::Mask;
    /// Lanes whose sign bit is set (so `-0.0` and `-inf` count).
    fn sign_negative(self) -> Self::Mask;
    fn is_nan(self) -> Self::Mask;
    fn mask_splat(b: bool) -> Self::Mask;
    fn mask_from_bits(bits: u32) -> Self::Mask;
    /// `a` where `m`, else `b`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;

    /// Builds lanes from the first `LANES` values of `v`.
    fn load(v: &[f32]) -> Self;
    /// Writes the lanes to the first `LANES` values of `out`.
    fn store(self, out: &mut [f32]);
    /// Smallest and largest lane.
    fn reduce_min(self) -> f32;
    fn reduce_max(self) -> f32;
    fn reduce_add(self) -> f32;
    /// `max`/`min` for operands known not to be NaN (one instruction on x86).
    fn fast_max(self, other: Self) -> Self;
    fn fast_min(self, other: Self) -> Self;
    fn ids_store(ids: Self::Ids, out: &mut [u32]);

    fn ids_splat(id: u32) -> Self::Ids;
    /// Writes the lanes whose bit is set in `bits`, in lane order, to the
    /// first values of `out` (ray compaction). `out` has room for `LANES`
    /// values; those after the written ones may be overwritten.
    #[inline(always)]
    fn compress(self, bits: u32, out: &mut [f32]) {
        compress::by_lane(bits, out, |i| self.lane(i))
    }
    /// [`Lanes::compress`] for ids.
    #[inline(always)]
    fn ids_compress(ids: Self::Ids, bits: u32, out: &mut [u32]) {
        compress::by_lane(bits, out, |i| Self::ids_lane(ids, i))
    }
    /// Ids from the first `LANES` values of `v`.
    /// The 8 columns of `Self::LANES` rows of 8 values (`row(k)[c]` becomes
    /// lane `k` of column `c`): the transpose of rays held one by one into
    /// SoA lanes, done in registers (`wide`'s 4 × 4 and 8 × 8 transposes) so
    /// no column is written to memory lane by lane and read back.
    fn transpose_rows(row: impl FnMut(usize) -> [f32; 8]) -> [Self; 8];
    fn ids_load(v: &[u32]) -> Self::Ids;
    fn ids_lane(ids: Self::Ids, i: usize) -> u32;
    fn ids_set_lane(ids: &mut Self::Ids, i: usize, v: u32);
    fn ids_select(m: Self::Mask, a: Self::Ids, b: Self::Ids) -> Self::Ids;
    /// Unsigned `a < b` per lane.
    fn ids_lt(a: Self::Ids, b: Self::Ids) -> Self::Mask;
}

/// Asks the CPU to bring the cache line holding `*value` into its caches
/// ahead of use (PREFETCHT0 on x86-64; nothing elsewhere). A hint only: it
/// changes no result, just when a later load finds the line.
#[inline(always)]
pub fn prefetch<T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is not an architectural memory access: it cannot
    // fault, reads nothing into the program and writes nothing, whatever the
    // address (and this one comes from a live reference).
    unsafe {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        _mm_prefetch::<_MM_HINT_T0>((value as *const T).cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
}

/// Starts fetching every cache line of `values` into the second-level
/// cache, each once: for data wanted a whole packet later, which the
/// traversal in between may evict from the first level (the next tile's
/// rays and hits).
#[inline(always)]
pub fn prefetch_slice<T>(values: &[T]) {
    const LINE: usize = 64;
    let start = values.as_ptr() as usize & !(LINE - 1);
    let end = values.as_ptr() as usize + size_of_val(values);
    #[cfg(target_arch = "x86_64")]
    for line in (start..end).step_by(LINE) {
        // SAFETY: as in `prefetch`: a prefetch cannot fault and accesses
        // nothing architecturally, so any address is sound (these are the
        // lines of a live slice).
        unsafe {
            use std::arch::x86_64::{_MM_HINT_T1, _mm_prefetch};
            _mm_prefetch::<_MM_HINT_T1>(line as *const i8);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (start, end);
}

/// Reduction of `K` lanes (4, 8 or 16) by halves: the upper half is
/// combined with the lower half, lane by lane, in `f32x4` quarters until
/// four lanes are left, which are combined as `(a0 ∘ a2) ∘ (a1 ∘ a3)`.
/// `log2 K` steps of vector operations instead of the `K - 1` dependent
/// scalar operations of a left-to-right fold.
#[inline(always)]
fn halving_reduce<const K: usize>(
    a: &[f32; K],
    vector: impl Fn(f32x4, f32x4) -> f32x4,
    f: impl Fn(f32, f32) -> f32,
) -> f32 {
    const { assert!(K == 4 || K == 8 || K == 16) };
    let mut quarters = [f32x4::ZERO; 4];
    let mut n = K / 4;
    for (i, q) in quarters.iter_mut().enumerate().take(n) {
        *q = f32x4::from([a[4 * i], a[4 * i + 1], a[4 * i + 2], a[4 * i + 3]]);
    }
    while n > 1 {
        n /= 2;
        for i in 0..n {
            quarters[i] = vector(quarters[i], quarters[i + n]);
        }
    }
    let q = quarters[0].to_array();
    f(f(q[0], q[2]), f(q[1], q[3]))
}

impl Mask for bool {
    #[inline(always)]
    fn bits(self) -> u32 {
        self as u32
    }
}

impl Lanes for f32 {
    const LANES: usize = 1;
    type Mask = bool;
    type Ids = u32;

    #[inline(always)]
    fn transpose_rows(mut row: impl FnMut(usize) -> [f32; 8]) -> [Self; 8] {
        row(0)
    }
    #[inline(always)]
    fn splat(x: f32) -> Self {
        x
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f32) -> Self {
        f(0)
    }
    #[inline(always)]
    fn lane(self, _: usize) -> f32 {
        self
    }
    #[inline(always)]
    fn set_lane(&mut self, _: usize, v: f32) {
        *self = v;
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        f32::min(self, o)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        f32::max(self, o)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f32::abs(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f32::sqrt(self)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> bool {
        self < o
    }
    #[inline(always)]
    fn le(self, o: Self) -> bool {
        self <= o
    }
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
    #[inline(always)]
    fn eq(self, o: Self) -> bool {
        self == o
    }
    #[inline(always)]
    fn sign_negative(self) -> bool {
        self.is_sign_negative()
    }
    #[inline(always)]
    fn is_nan(self) -> bool {
        f32::is_nan(self)
    }
    #[inline(always)]
    fn mask_splat(b: bool) -> bool {
        b
    }
    #[inline(always)]
    fn mask_from_bits(bits: u32) -> bool {
        bits & 1 != 0
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m { a } else { b }
    }
    #[inline(always)]
    fn load(v: &[f32]) -> Self {
        v[0]
    }
    #[inline(always)]
    fn store(self, out: &mut [f32]) {
        out[0] = self;
    }
    #[inline(always)]
    fn reduce_min(self) -> f32 {
        self
    }
    #[inline(always)]
    fn reduce_max(self) -> f32 {
        self
    }
    #[inline(always)]
    fn reduce_add(self) -> f32 {
        self
    }
    #[inline(always)]
    fn fast_max(self, o: Self) -> Self {
        if self > o { self } else { o }
    }
    #[inline(always)]
    fn fast_min(self, o: Self) -> Self {
        if self < o { self } else { o }
    }
    #[inline(always)]
    fn ids_store(ids: u32, out: &mut [u32]) {
        out[0] = ids;
    }
    #[inline(always)]
    fn ids_splat(id: u32) -> u32 {
        id
    }
    #[inline(always)]
    fn ids_lane(ids: u32, _: usize) -> u32 {
        ids
    }
    #[inline(always)]
    fn ids_load(v: &[u32]) -> u32 {
        v[0]
    }
    #[inline(always)]
    fn ids_set_lane(ids: &mut u32, _: usize, v: u32) {
        *ids = v;
    }
    #[inline(always)]
    fn ids_select(m: bool, a: u32, b: u32) -> u32 {
        if m { a } else { b }
    }
    #[inline(always)]
    fn ids_lt(a: u32, b: u32) -> bool {
        a < b
    }
}

macro_rules! wide_lanes {
    ($f:ident, $u:ident, $n:literal $(, compress: $compress:ident)?) => {
        impl Mask for $f {
            #[inline(always)]
            fn bits(self) -> u32 {
                self.to_bitmask()
            }
        }

        impl Lanes for $f {
            const LANES: usize = $n;
            type Mask = $f;
            type Ids = $u;

            #[inline(always)]
            fn splat(x: f32) -> Self {
                $f::splat(x)
            }
            #[inline(always)]
            fn from_fn(f: impl FnMut(usize) -> f32) -> Self {
                $f::from(std::array::from_fn(f))
            }
            #[inline(always)]
            fn lane(self, i: usize) -> f32 {
                self.as_array()[i]
            }
            #[inline(always)]
            fn set_lane(&mut self, i: usize, v: f32) {
                self.as_mut_array()[i] = v;
            }
            #[inline(always)]
            fn min(self, o: Self) -> Self {
                $f::min(self, o)
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                $f::max(self, o)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                $f::abs(self)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                $f::sqrt(self)
            }
            #[inline(always)]
            fn lt(self, o: Self) -> Self {
                self.simd_lt(o)
            }
            #[inline(always)]
            fn le(self, o: Self) -> Self {
                self.simd_le(o)
            }
            #[inline(always)]
            fn gt(self, o: Self) -> Self {
                self.simd_gt(o)
            }
            #[inline(always)]
            fn ge(self, o: Self) -> Self {
                self.simd_ge(o)
            }
            #[inline(always)]
            fn eq(self, o: Self) -> Self {
                self.simd_eq(o)
            }
            #[inline(always)]
            fn sign_negative(self) -> Self {
                self.is_sign_negative()
            }
            #[inline(always)]
            fn is_nan(self) -> Self {
                $f::is_nan(self)
            }
            #[inline(always)]
            fn mask_splat(b: bool) -> Self {
                $f::from_bits($u::splat(if b { u32::MAX } else { 0 }))
            }
            #[inline(always)]
            fn mask_from_bits(bits: u32) -> Self {
                // Each lane's bit picked out and compared with itself: a
                // broadcast, an `and` and a compare, not a loop over the
                // lanes.
                let lane_bits = $u::from(std::array::from_fn(|i| 1u32 << i));
                $f::from_bits(($u::splat(bits) & lane_bits).simd_eq(lane_bits))
            }
            #[inline(always)]
            fn select(m: Self, a: Self, b: Self) -> Self {
                m.select(a, b)
            }
            #[inline(always)]
            fn load(v: &[f32]) -> Self {
                let a: [f32; $n] = v[..$n].try_into().expect("enough lanes");
                $f::from(a)
            }
            #[inline(always)]
            fn store(self, out: &mut [f32]) {
                out[..$n].copy_from_slice(self.as_array());
            }
            #[inline(always)]
            fn reduce_min(self) -> f32 {
                halving_reduce(self.as_array(), |a, b| a.min(b), f32::min)
            }
            #[inline(always)]
            fn reduce_max(self) -> f32 {
                halving_reduce(self.as_array(), |a, b| a.max(b), f32::max)
            }
            #[inline(always)]
            fn reduce_add(self) -> f32 {
                halving_reduce(self.as_array(), |a, b| a + b, |a, b| a + b)
            }
            #[inline(always)]
            fn fast_max(self, o: Self) -> Self {
                $f::fast_max(self, o)
            }
            #[inline(always)]
            fn fast_min(self, o: Self) -> Self {
                $f::fast_min(self, o)
            }
            #[inline(always)]
            fn ids_store(ids: $u, out: &mut [u32]) {
                out[..$n].copy_from_slice(ids.as_array());
            }
            #[inline(always)]
            fn ids_splat(id: u32) -> $u {
                $u::splat(id)
            }
            #[inline(always)]
            fn ids_lane(ids: $u, i: usize) -> u32 {
                ids.as_array()[i]
            }
            $(
                #[inline(always)]
                fn compress(self, bits: u32, out: &mut [f32]) {
                    compress::$compress::$f(self, bits, out)
                }
                #[inline(always)]
                fn ids_compress(ids: $u, bits: u32, out: &mut [u32]) {
                    compress::$compress::$u(ids, bits, out)
                }
            )?
            #[inline(always)]
            fn transpose_rows(row: impl FnMut(usize) -> [f32; 8]) -> [Self; 8] {
                transpose::$f(std::array::from_fn(row))
            }
            #[inline(always)]
            fn ids_load(v: &[u32]) -> $u {
                let lanes: [u32; $n] = v[..$n].try_into().expect("at least LANES ids");
                $u::from(lanes)
            }
            #[inline(always)]
            fn ids_set_lane(ids: &mut $u, i: usize, v: u32) {
                ids.as_mut_array()[i] = v;
            }
            #[inline(always)]
            fn ids_select(m: Self, a: $u, b: $u) -> $u {
                m.select(a, b)
            }
            #[inline(always)]
            fn ids_lt(a: $u, b: $u) -> Self {
                $f::from_bits(a.simd_lt(b))
            }
        }
    };
}

/// [`Lanes::compress`]: lane by lane (the trait's default), and AVX-512's
/// `VCOMPRESSPS` / `VPCOMPRESSD` for 16 lanes when the build targets AVX-512
/// (the results are the same).
mod compress {
    #[inline(always)]
    pub fn by_lane<T>(bits: u32, out: &mut [T], lane: impl Fn(usize) -> T) {
        let mut rest = bits;
        let mut n = 0;
        while rest != 0 {
            out[n] = lane(rest.trailing_zeros() as usize);
            rest &= rest - 1;
            n += 1;
        }
    }

    #[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
    pub mod avx512 {
        use std::arch::x86_64::{__mmask16, _mm512_maskz_compress_epi32, _mm512_maskz_compress_ps};
        use wide::{f32x16, u32x16};

        #[inline(always)]
        pub fn f32x16(v: f32x16, bits: u32, out: &mut [f32]) {
            // SAFETY: this module is compiled only when the whole build
            // targets AVX-512F (`cfg(target_feature = "avx512f")`), so every
            // CPU that runs it has the instruction; the intrinsic reads and
            // writes registers only.
            let packed = unsafe { _mm512_maskz_compress_ps(bits as __mmask16, v.into()) };
            out[..16].copy_from_slice(f32x16::from(packed).as_array());
        }

        #[inline(always)]
        pub fn u32x16(v: u32x16, bits: u32, out: &mut [u32]) {
            // SAFETY: as for `f32x16` above.
            let packed = unsafe { _mm512_maskz_compress_epi32(bits as __mmask16, v.into()) };
            out[..16].copy_from_slice(u32x16::from(packed).as_array());
        }
    }
}

/// [`Lanes::transpose_rows`] for each width.
mod transpose {
    use wide::{f32x4, f32x8, f32x16};

    #[inline(always)]
    pub(super) fn f32x4(rows: [[f32; 8]; 4]) -> [f32x4; 8] {
        let half = |h: usize| {
            f32x4::transpose(std::array::from_fn(|k| {
                f32x4::from(<[f32; 4]>::try_from(&rows[k][4 * h..4 * h + 4]).expect("4 values"))
            }))
        };
        let (a, b) = (half(0), half(1));
        [a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]]
    }

    #[inline(always)]
    pub(super) fn f32x8(rows: [[f32; 8]; 8]) -> [f32x8; 8] {
        f32x8::transpose(rows.map(f32x8::from))
    }

    #[inline(always)]
    pub(super) fn f32x16(rows: [[f32; 8]; 16]) -> [f32x16; 8] {
        let half = |h: usize| f32x8(std::array::from_fn(|k| rows[8 * h + k]));
        let (lo, hi) = (half(0), half(1));
        std::array::from_fn(|c| {
            let mut lanes = [0.0f32; 16];
            lanes[..8].copy_from_slice(lo[c].as_array());
            lanes[8..].copy_from_slice(hi[c].as_array());
            f32x16::from(lanes)
        })
    }
}

wide_lanes!(f32x4, u32x4, 4);
wide_lanes!(f32x8, u32x8, 8);
#[cfg(all(target_arch = "x86_64", target_feature = "avx512f"))]
wide_lanes!(f32x16, u32x16, 16, compress: avx512);
#[cfg(not(all(target_arch = "x86_64", target_feature = "avx512f")))]
wide_lanes!(f32x16, u32x16, 16);

/// Three lane vectors: a 3-vector per lane.
#[derive(Clone, Copy, Debug)]
pub struct V3<K> {
    pub x: K,
    pub y: K,
    pub z: K,
}

impl<K: Lanes> Sub for V3<K> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        V3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl<K: Lanes> std::ops::Add for V3<K> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        V3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl<K: Lanes> V3<K> {
    #[inline(always)]
    pub fn new(x: K, y: K, z: K) -> Self {
        V3 { x, y, z }
    }
    #[inline(always)]
    pub fn splat(v: glam::Vec3) -> Self {
        V3::new(K::splat(v.x), K::splat(v.y), K::splat(v.z))
    }
    /// `x·x' + y·y' + z·z'`, summed left to right.
    #[inline(always)]
    pub fn dot(self, o: Self) -> K {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    #[inline(always)]
    pub fn cross(self, o: Self) -> Self {
        V3::new(
            self.y * o.z - o.y * self.z,
            self.z * o.x - o.z * self.x,
            self.x * o.y - o.x * self.y,
        )
    }
    #[inline(always)]
    pub fn get(self, axis: usize) -> K {
        match axis {
            0 => self.x,
            1 => self.y,
            _ => self.z,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check<K: Lanes>() {
        let a = K::from_fn(|i| i as f32 - 1.5);
        let nan = K::splat(f32::NAN);
        for i in 0..K::LANES {
            assert_eq!(a.max(nan).lane(i), a.lane(i), "max drops NaN other");
            assert_eq!(nan.max(a).lane(i), a.lane(i), "max drops NaN self");
            assert_eq!(a.min(nan).lane(i), a.lane(i), "min drops NaN other");
            assert_eq!(nan.min(a).lane(i), a.lane(i), "min drops NaN self");
        }
        assert!(nan.lt(a).none() && nan.ge(a).none(), "NaN compares false");
        let all = ((1u64 << K::LANES) - 1) as u32;
        for bits in [
            0,
            1,
            0b1010_1010_1010_1010,
            0x8000_0001,
            0xffff_0f0f,
            u32::MAX,
        ] {
            let m = K::mask_from_bits(bits);
            assert_eq!(m.bits(), bits & all, "bits {bits:#x} on {} lanes", K::LANES);
            // Every lane all ones or all zeros, as a comparison's.
            let picked = K::select(m, K::splat(1.0), K::splat(2.0));
            for i in 0..K::LANES {
                let want = if bits >> i & 1 != 0 { 1.0 } else { 2.0 };
                assert_eq!(picked.lane(i), want);
            }
        }
        let m = K::mask_from_bits(0b1010_1010_1010_1010);
        assert_eq!(
            K::sign_negative(K::splat(-0.0)).bits().count_ones() as usize,
            K::LANES
        );
        let ids = K::ids_select(m, K::ids_splat(7), K::ids_splat(u32::MAX));
        for i in 0..K::LANES {
            let expect = if m.bits() >> i & 1 != 0 { 7 } else { u32::MAX };
            assert_eq!(K::ids_lane(ids, i), expect);
        }
        assert_eq!(
            K::ids_lt(K::ids_splat(3), K::ids_splat(u32::MAX))
                .bits()
                .count_ones() as usize,
            K::LANES
        );
        // Reductions see every lane: the smallest and largest lane wherever
        // it is, NaN lanes dropped like `f32::min`/`max`, and sums of small
        // integers (exact in any order) equal to the left-to-right fold.
        for at in 0..K::LANES {
            let v = K::from_fn(|i| if i == at { -100.0 } else { (i * 7 % 5) as f32 });
            assert_eq!(v.reduce_min(), -100.0, "min at lane {at}");
            assert_eq!((-v).reduce_max(), 100.0, "max at lane {at}");
            let with_nan = K::from_fn(|i| if i == at { f32::NAN } else { i as f32 });
            let finite = (0..K::LANES).filter(|&i| i != at);
            let (lo, hi) = (finite.clone().min(), finite.max());
            // With no other lane (one-lane `f32`) the NaN itself is left.
            let (min, max) = (with_nan.reduce_min(), with_nan.reduce_max());
            assert_eq!(lo.map(|i| i as f32), (!min.is_nan()).then_some(min));
            assert_eq!(hi.map(|i| i as f32), (!max.is_nan()).then_some(max));
        }
        let ints = K::from_fn(|i| (i * i) as f32 - 3.0);
        let fold: f32 = (0..K::LANES).map(|i| ints.lane(i)).sum();
        assert_eq!(ints.reduce_add(), fold);
        // Compaction keeps the chosen lanes in lane order (for 16 lanes on
        // AVX-512, the compress instructions), for every mask of a sweep.
        let ids = K::ids_load(&std::array::from_fn::<u32, 16, _>(|i| 100 + i as u32));
        // Every mask up to 8 lanes; for 16, an odd stride (both ends of
        // each lane's bit are hit) and the full mask.
        let stride = if K::LANES > 8 { 97 } else { 1 };
        let masks = (0u32..1 << K::LANES).step_by(stride);
        for bits in masks.chain([((1u64 << K::LANES) - 1) as u32]) {
            let chosen: Vec<usize> = (0..K::LANES).filter(|i| bits >> i & 1 != 0).collect();
            let (mut vals, mut got_ids) = ([f32::NAN; 16], [0u32; 16]);
            ints.compress(bits, &mut vals);
            K::ids_compress(ids, bits, &mut got_ids);
            for (k, &i) in chosen.iter().enumerate() {
                assert_eq!(vals[k], ints.lane(i), "mask {bits:#b}, value {k}");
                assert_eq!(got_ids[k], 100 + i as u32, "mask {bits:#b}, id {k}");
            }
        }
    }

    #[test]
    fn every_width_behaves_like_f32() {
        check::<f32>();
        check::<f32x4>();
        check::<f32x8>();
        check::<f32x16>();
    }
}
